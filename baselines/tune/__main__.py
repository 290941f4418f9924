"""``python -m baselines.tune``: runs :func:`baselines.tune.cli.main`."""

import sys

from baselines.tune.cli import main

sys.exit(main())
