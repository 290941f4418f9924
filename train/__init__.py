"""Training utilities for quad_env (optional ``train`` extra: Stable-Baselines3, sb3-contrib, torch).

``train.load_policy(path, env)`` (:func:`train.common.load_policy`) gives a trained agent as a policy with SB3's
``predict`` on a single or a vector env; it is imported on first use, so ``import train.config`` stays light.

Importing ``train`` sets ``OMP_WAIT_POLICY=PASSIVE`` unless it is set already (it acts only if torch is imported
after it): torch's OpenMP threads then sleep between parallel regions instead of spinning for a while on a core.
During collection the env's compiled steps run on both cores (``train.envs.BaseShadow``'s twin in a second thread),
and a spinning torch thread would take one of them after every forward pass of the policy.
"""

from __future__ import annotations

import os
from typing import Any

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

__all__ = ["load_policy"]


def __getattr__(name: str) -> Any:
    if name == "load_policy":
        from train.common import load_policy

        return load_policy
    raise AttributeError(f"module 'train' has no attribute {name!r}")
