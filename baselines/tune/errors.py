"""The error of :mod:`baselines.tune`: :class:`TuneError`, which the CLI reports in one line."""

from __future__ import annotations


class TuneError(ValueError):
    """A problem with the arguments, the suite or a controller, reported without a traceback."""
