"""The project's seed policy: which seeds each job may use, and the one check of it.

Seeds are split by job so that nothing fits to what the leaderboard measures on:

========== ===================== =====================================================
 kind       seeds                 used by
========== ===================== =====================================================
 tuning     0 - 99,999            ``python -m baselines.tune`` (:mod:`baselines.tune`)
 training   100,000 - 899,999     the training envs (``train.config``)
 validation 900,000 - 999,999     validation during training, sweeps
 held out   >= 10,000,000         the leaderboard only (``quad_env.benchmark``)
========== ===================== =====================================================

Every job checks its block of seeds with :func:`seed_problem` (or :func:`check_block`, which raises), so a
seed outside its range fails with one message that names the range and, where it falls in another job's range,
that job.
"""

from __future__ import annotations

__all__ = ["HELDOUT_MIN", "RANGES", "OPEN", "KINDS", "seed_problem", "check_block"]

HELDOUT_MIN = 10_000_000
"""The first of the leaderboard's held-out seeds; every seed from here on is held out."""

RANGES: dict[str, range] = {
    "tuning": range(0, 100_000),
    "training": range(100_000, 900_000),
    "validation": range(900_000, 1_000_000),
}
"""The seeds each job may use (``range``: the last is ``stop - 1``); ``"heldout"`` is every seed >= HELDOUT_MIN."""

OPEN = range(0, HELDOUT_MIN)
"""Every seed but the held-out ones (kind ``"open"``): what an objective on other seeds than a job's may use."""

KINDS = (*RANGES, "open", "heldout")


def _describe(kind: str) -> str:
    if kind == "heldout":
        return f"the held-out seeds >= {HELDOUT_MIN:,}"
    if kind == "open":
        return f"the seeds 0-{HELDOUT_MIN - 1:,} (those >= {HELDOUT_MIN:,} are held out for the leaderboard)"
    r = RANGES[kind]
    return f"the {kind} seeds {r.start:,}-{r.stop - 1:,}"


def _kind_of(seed: int) -> str | None:
    if seed >= HELDOUT_MIN:
        return "heldout"
    return next((k for k, r in RANGES.items() if seed in r), None)


def seed_problem(first: int, count: int, kind: str) -> str | None:
    """Why the seeds ``first, ..., first + count - 1`` may not be used as ``kind`` seeds (one of :data:`KINDS`: a
    key of :data:`RANGES`, ``"open"`` or ``"heldout"``), or None if they may. The message names the allowed range
    and, if ``first`` is another job's seed, that job's."""
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {list(KINDS)}, got {kind!r}")
    last = first + count - 1
    if kind == "heldout":
        inside = first >= HELDOUT_MIN
    else:
        allowed = OPEN if kind == "open" else RANGES[kind]
        inside = first in allowed and last in allowed
    if inside:
        return None
    other = _kind_of(first)
    note = f"; {first:,} is one of {_describe(other)}" if other not in (None, kind) else ""
    if other == "heldout":
        note += ", which only the leaderboard uses"
    span = f"seed {first:,} is not" if count == 1 else f"seeds {first:,} to {last:,} are not all"
    return f"{span} in {_describe(kind)}{note}"


def check_block(first: int, count: int, kind: str) -> None:
    """:func:`seed_problem` as a ``ValueError``."""
    problem = seed_problem(first, count, kind)
    if problem is not None:
        raise ValueError(problem)
