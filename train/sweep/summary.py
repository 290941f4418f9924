"""The sweep's summary: each trial's row (status, steps, scores, selection) from its run directory and its Tune
status, the points ranked by the mean of the metric over their seeds, and the best point.

The best point has the lowest mean among the points with every seed scored; equal means (to 1e-9) rank by the
mean of their latest evaluations' scores (``latest_mean``). A trial whose evaluations.json cannot be read is
``unreadable``: skipped, with a note naming the file.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from train.artifacts import read_json
from train.selection import selection_key
from train.sweep.points import FORMAT, Sweep, Trial


def _finite(x: Any) -> float | None:
    """``x`` as a float, None if it is not finite (summary.json has no NaN)."""
    return float(x) if x is not None and math.isfinite(x) else None


_STATUSES = ("finished", "stopped", "error", "unfinished", "unreadable")
"""A trial's status in the summary; ``unreadable``: its evaluations.json cannot be read (the trial is skipped)."""


def _outcome(sweep: Sweep, trial: Trial, tune_status: str | None) -> dict[str, Any]:
    """One trial's row of the summary, from its run directory and its Tune status. A trial whose evaluations.json
    cannot be read is ``unreadable``, without scores, and its row's ``note`` says why (naming the file)."""
    run_dir = trial.run_dir(sweep.out)
    if tune_status == "ERROR":
        status = "error"
    elif (run_dir / "model.zip").is_file():
        status = "finished"
    elif tune_status == "TERMINATED":
        status = "stopped"  # by the scheduler
    else:
        status = "unfinished"
    row: dict[str, Any] = {"point": trial.point_id, "seed": trial.seed, "run_dir": str(run_dir), "status": status}
    try:
        row.update(_scores(run_dir / "evaluations.json", sweep.file.metric))
    except ValueError as err:
        row.update(dict.fromkeys(("steps", "best_score", "score", "value", "base_score", "selected")))
        row.update(status="unreadable", note=str(err))
    return row


def _scores(path: Path, metric: str) -> dict[str, Any]:
    """A trial's steps, scores and selection from its evaluations.json (none yet if the file does not exist); a
    ValueError naming the file if it cannot be read or lacks what the summary reads."""
    try:
        evaluations = read_json(path)
    except FileNotFoundError:
        evaluations = {"evaluations": []}
    try:
        records = evaluations.get("evaluations") or []
        best, base = evaluations.get("best"), evaluations.get("base")
        row: dict[str, Any] = {"steps": int(records[-1]["steps"]) if records else None}
        if records:
            key = selection_key(records[-1])
            row["best_score"] = _finite(best[key]) if best else None
            row["score"] = _finite(records[-1][key])
        else:
            row["best_score"] = row["score"] = None
        row["value"] = row[metric]
        row["base_score"] = _finite(base["score"]) if base else None
        row["selected"] = evaluations.get("selected", "model" if records else None)
    except (AttributeError, KeyError, IndexError, TypeError, ValueError) as err:
        raise ValueError(
            f"{path}: not an evaluations document of a training run ({type(err).__name__}: {err})"
        ) from None
    if row["selected"] not in ("model", "base", None):
        raise ValueError(f"{path}: 'selected' must be 'model' or 'base', got {row['selected']!r}")
    return row


def summarize(sweep: Sweep, statuses: Mapping[tuple[str, int], Any]) -> dict[str, Any]:
    """The summary document (without the leaderboard): trials, points ranked by their mean over seeds, the best
    point. ``statuses``: ``{(point id, seed): (point, Tune status)}`` (:func:`run_sweep`)."""
    trials = sweep.trials()
    if sweep.points is None:  # optuna: the points Tune proposed
        trials = [Trial(point, seed) for (_, seed), (point, _) in statuses.items()]
        trials.sort(key=lambda t: (t.point_id, sweep.seeds.index(t.seed)))
    rows = [_outcome(sweep, t, statuses.get((t.point_id, t.seed), (None, None))[1]) for t in trials]
    points: dict[str, dict[str, Any]] = {}
    latest: dict[str, list[float]] = {}
    for t, row in zip(trials, rows, strict=True):
        p = points.setdefault(t.point_id, {"point": t.point_id, "values": dict(t.point), "seeds": {}})
        p["seeds"][str(t.seed)] = row["value"]
        if row["score"] is not None:
            latest.setdefault(t.point_id, []).append(row["score"])
    for p in points.values():
        values = [v for v in p["seeds"].values() if v is not None]
        p["mean"] = float(np.mean(values)) if values else None
        p["scored"] = len(values)
        p["complete"] = len(values) == len(sweep.seeds)
        scores = latest.get(p["point"])
        p["latest_mean"] = float(np.mean(scores)) if scores else None

    def rank(p: dict[str, Any]) -> tuple:  # equal means (to 1e-9; e.g. every seed kept the base): the latest scores
        tie = p["latest_mean"] if p["latest_mean"] is not None else math.inf
        return (p["mean"] is None, round(p["mean"] or 0.0, 9), tie, p["point"])

    ranked = sorted(points.values(), key=rank)
    complete = [p for p in ranked if p["complete"] and p["mean"] is not None]
    counts = {k: sum(r["status"] == k for r in rows) for k in _STATUSES}
    done = bool(rows) and counts["error"] == counts["unfinished"] == counts["unreadable"] == 0
    spec = sweep.file
    return {
        "format": FORMAT,
        "sweep": sweep.name,
        "file": str(sweep.path),
        "config": sweep.settings.base,
        "algo": spec.algo,
        "search": spec.search,
        "metric": spec.metric,
        "seeds": list(sweep.seeds),
        "space": list(spec.space),
        "scheduler": None if spec.scheduler is None else spec.scheduler.model_dump(),
        "out": str(sweep.out),
        "done": done,
        "counts": counts,
        "trials": rows,
        "points": ranked,
        "best": complete[0] if complete else None,
        "leaderboard": None,
    }
