"""``python -m quad_env.leaderboard``: the benchmark's command line, :func:`quad_env.benchmark.cli.main`.

Usage and options are in :mod:`quad_env.benchmark.cli`; the benchmark itself (suite schema, entrants, runner,
scores, reports) is :mod:`quad_env.benchmark`, which is where code should import it from.
"""

from __future__ import annotations

import sys
from typing import Any

from quad_env import benchmark
from quad_env.benchmark.cli import main

__all__ = ["main"]


def __getattr__(name: str) -> Any:
    """The public API of :mod:`quad_env.benchmark` under this module's name, for callers written against it
    (``quad_env.leaderboard.load_suite``); private names are not forwarded."""
    if name in benchmark.__all__:
        return getattr(benchmark, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


if __name__ == "__main__":
    sys.exit(main())
