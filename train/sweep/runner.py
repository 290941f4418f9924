"""A trial: one (point, seed) trained by :func:`train.common.train` into its run directory, reporting the metrics
of each evaluation (``steps``, ``score``, ``best_score``, ``base_score``, ``failure_rate``, ``tasks``) to a callback.

A finished run reports its evaluations again without training; a run with a checkpoint continues from it. Nothing
here imports Ray: :mod:`train.sweep.tuner` calls :func:`run_trial` with ``tune.report``.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from quad_env.files import write_atomic
from train.artifacts import read_json
from train.selection import selection_key, selection_rank
from train.sweep.points import Trial, TrialSettings


def _metrics(record: Mapping[str, Any], best: Mapping[str, Any] | None) -> dict[str, Any]:
    """What a trial reports to Tune after an evaluation."""
    key = selection_key(record)
    out: dict[str, Any] = {
        "steps": int(record["steps"]),
        "score": float(record[key]),
        "best_score": float(best[key]) if best and key in best else float(record[key]),
        "failure_rate": float(record.get("failure_rate", float("nan"))),
    }
    if "base_score" in record:
        out["base_score"] = float(record["base_score"])
    if "tasks" in record:
        out["tasks"] = {t: float(v) for t, v in record["tasks"].items()}
    return out


def _replay(run_dir: Path) -> list[dict[str, Any]]:
    """The metrics of a finished run's evaluations, as its training reported them."""
    path = run_dir / "evaluations.json"
    evaluations = read_json(path)
    records = evaluations.get("evaluations") if isinstance(evaluations, dict) else None
    if not isinstance(records, list):
        raise ValueError(f"{path}: not an evaluations document (no list 'evaluations')")
    out, best = [], None
    for record in records:
        if best is None or selection_rank(record) < selection_rank(best):
            best = record
        out.append(_metrics(record, best))
    return out


def run_trial(
    settings: TrialSettings, point: Mapping[str, Any], seed: int, report: Callable[[dict[str, Any]], None]
) -> Path:
    """Train one trial into its run directory, calling ``report(metrics)`` after each evaluation; returns the run
    directory. A finished run (a final model) is not trained again: its evaluations are reported; a run with a
    checkpoint continues from it (:func:`train.common.resume`); otherwise the config is built and trained (a run
    that stopped before its first checkpoint starts over in its directory)."""
    from train import common

    trial = Trial(dict(point), seed)
    run_dir = trial.run_dir(settings.out)
    write_atomic(run_dir.parent / "point.json", json.dumps(dict(point), indent=2) + "\n")
    if (run_dir / "model.zip").is_file():
        for metrics in _replay(run_dir):
            report(metrics)
        return run_dir

    def hook(record: dict[str, Any], best: dict[str, Any] | None) -> None:
        report(_metrics(record, best))

    if (run_dir / "checkpoints" / "latest.json").is_file():
        return common.resume(run_dir, progress_bar=False, on_evaluation=hook)
    config = settings.config_for(point, seed)
    return common.train(config, run_dir, progress_bar=False, on_evaluation=hook)
