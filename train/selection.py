"""Model selection: which of a run's evaluation records is its best model, and whether it beat the run's base.

An evaluation record is what :class:`train.monitor.TrainingMonitor` writes to ``evaluations.json`` (``steps``,
``score`` or ``iae_iqm``, and for a residual run on a suite ``vs_base``: the paired ratio to the base with its 95%
CI). The training monitor keeps its best model by :func:`selection_rank`, and a sweep replays a finished run's
evaluations by the same rule. Nothing here imports more than the standard library.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

__all__ = ["beats_base", "has_paired_ci", "selection_key", "selection_rank", "time_to_beat"]


def selection_key(record: Mapping[str, Any]) -> str:
    """The figure model selection minimizes without a base: the suite score if the evaluation has one, else the
    IQM of the IAE."""
    return "score" if "score" in record else "iae_iqm"


def has_paired_ci(record: Mapping[str, Any]) -> bool:
    """Whether an evaluation ``record`` holds a paired comparison with the run's base (``vs_base`` with a CI)."""
    return (record.get("vs_base") or {}).get("ci") is not None


def beats_base(record: Mapping[str, Any]) -> bool:
    """Whether an evaluation ``record`` beat the run's base: its paired ratio's 95% CI (``vs_base``) lies below 1."""
    ci = (record.get("vs_base") or {}).get("ci")
    return ci is not None and ci[1] < 1.0


def selection_rank(record: Mapping[str, Any]) -> tuple[bool, float]:
    """Model selection's order, lowest first. With a paired comparison to the base (a residual run on a suite): an
    evaluation that beat the base (:func:`beats_base`) before one that did not, then the lower paired ratio to the
    base, the statistic a learned entrant is judged by (the overall score, an IQM of log-ratios to the suite's
    reference per task, may rank two evaluations the other way). Otherwise the lower :func:`selection_key`."""
    if has_paired_ci(record):
        return not beats_base(record), record["vs_base"]["ratio"]
    return False, record[selection_key(record)]


def time_to_beat(records: list[dict[str, Any]]) -> dict[str, Any] | None:
    """The first of the evaluation ``records`` that beat the base (:func:`beats_base`): ``{"steps", "wall_time",
    "ratio", "ci"}``, or None (none did, or no base)."""
    for r in records:
        if beats_base(r):
            return {"steps": r["steps"], "wall_time": r["wall_time"], "ratio": r["vs_base"]["ratio"],
                    "ci": r["vs_base"]["ci"]}  # fmt: skip
    return None
