"""``python -m train.ppo CONFIG [--seed N] [--out DIR] [--timesteps N] [--set key=value ...] [--resume RUN_DIR]
[--device cpu]``: train PPO from a YAML config (see :mod:`train.config` and :mod:`train.cli`)."""

from __future__ import annotations

import sys

from train.cli import main

if __name__ == "__main__":
    sys.exit(main("ppo"))
