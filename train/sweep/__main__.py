"""``python -m train.sweep``: runs :func:`train.sweep.cli.main`."""

import sys

from train.sweep.cli import main

sys.exit(main())
