"""Scores and ranking from the stored aggregates of a results document.

Score per task: ``IQM IAE (entrant) / IQM IAE (reference)`` (lower is better, 1 = the reference); overall score:
the geometric mean over the tasks, so every task weighs the same whatever its IAE scale. Non-privileged entrants
are ranked by the overall score; privileged ones (env built with ``privileged=True``) are scored the same way and
shown apart, never ranked.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

__all__ = ["compute_scores", "privileged_names"]


def _by_overall(names: Iterable[str], scores: Mapping[str, Any]) -> list[str]:
    """Best overall score first; entrants without one last; ties by name."""
    return sorted(names, key=lambda n: (scores[n]["overall"] is None, scores[n]["overall"] or 0.0, n))


def compute_scores(doc: Mapping[str, Any]) -> dict[str, Any]:
    """``{"scores": {name: {"overall", "tasks": {task: score}}}, "ranking": [names]}`` from stored aggregates.

    Score = IQM IAE / IQM IAE of the reference per task, overall = geometric mean over the run's tasks (None where
    the reference or the entrant lacks a task). Ranking: non-privileged entrants by overall score."""
    tasks = [t["name"] for t in doc["tasks"]]
    ref = doc["entrants"].get(doc["reference"])
    scores: dict[str, Any] = {}
    for name, rec in doc["entrants"].items():
        per: dict[str, float | None] = {}
        for t in tasks:
            mine, theirs = rec["tasks"].get(t), ref["tasks"].get(t) if ref else None
            if mine is None or theirs is None or not theirs["aggregate"]["iae_iqm"] > 0:
                per[t] = None
            else:
                per[t] = mine["aggregate"]["iae_iqm"] / theirs["aggregate"]["iae_iqm"]
        values = list(per.values())
        overall = None
        if values and all(v is not None for v in values):
            overall = float(np.exp(np.mean(np.log(np.maximum(values, 1e-300)))))
        scores[name] = {"overall": overall, "tasks": per}
    ranked = _by_overall((n for n, rec in doc["entrants"].items() if not rec.get("privileged")), scores)
    return {"scores": scores, "ranking": ranked}


def privileged_names(doc: Mapping[str, Any]) -> list[str]:
    """The privileged entrants of a scored document, in the order the ranking would give them."""
    return _by_overall((n for n, rec in doc["entrants"].items() if rec.get("privileged")), doc["scores"])
