"""Scores, ranking and pairwise wins from the per-episode IAEs of a results document.

Every entrant runs the same seeds, so episode ``k`` of a task is the same episode for all of them, and every
comparison is *paired* (:mod:`quad_env.benchmark.paired`): per episode the log-ratio of two entrants' IAEs.

- **Score per task**: ``exp(IQM over the task's episodes of log(IAE / IAE of the reference))``, lower is better,
  1 = the reference; with its percentile-bootstrap 95% CI.
- **Overall score**: ``exp(mean over the tasks of those IQM log-ratios)`` (the geometric mean of the task scores:
  every task weighs the same whatever its IAE scale), with the stratified bootstrap 95% CI (episodes resampled
  within each task, independently across tasks).
- **Transient and tracking scores**: the overall score of ``iae_transient`` (the IAE over the transient windows:
  the start and the time after each in-episode event, :mod:`quad_env.evaluation`) and of ``iae_tracking`` (the rest
  of the episode), with their CIs.
- **Pairwise wins**: for two entrants ``a``, ``b`` the same statistics of ``log(IAE_a / IAE_b)`` (overall, and per
  task); ``a`` beats ``b`` where the CI lies below 1, loses where it lies above, else undecided. This is not the
  quotient of the two scores (the IQM is not linear), so two entrants close in score can still be told apart, or
  not.

- **Headroom captured**: where the document has the suite's oracle (an entrant flagged ``oracle``,
  :mod:`quad_env.benchmark.oracle`), each other entrant's share of the headroom, per task and overall:
  ``log(score) / log(score of the oracle)`` (the scores being ratios to the reference: 0 is the reference, 1 the
  oracle, negative worse than the reference, above 1 beyond the oracle). None where the oracle leaves no headroom
  (its score is not below 1) or a score is missing.

Non-privileged entrants are ranked by the overall score; privileged ones (env built with ``privileged=True``) are
scored and compared the same way and shown apart, never ranked. Every bootstrap has a fixed seed (:data:`SEED`), so
a document's numbers are reproducible.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from quad_env.benchmark.paired import PairedRatio, compare, log_iae
from quad_env.benchmark.schema import LeaderboardError

__all__ = ["HEADLINES", "SEED", "compute_scores", "headroom_share", "privileged_names"]

HEADLINES = {"overall": "iae", "transient": "iae_transient", "tracking": "iae_tracking"}
"""The headline scores of an entrant and the per-episode metric (of :data:`quad_env.evaluation.METRICS`) of each."""

SEED = 0
"""Seed of every bootstrap of the scores and wins (:func:`quad_env.benchmark.paired.compare`)."""


def _by_overall(names: Iterable[str], scores: Mapping[str, Any]) -> list[str]:
    """Best overall score first; entrants without one last; ties by name."""
    return sorted(names, key=lambda n: (scores[n]["overall"] is None, scores[n]["overall"] or 0.0, n))


def _log_iaes(doc: Mapping[str, Any], names: Sequence[str], tasks: Sequence[str], metric: str) -> list[np.ndarray]:
    """Per task ``(len(names), n_episodes)`` of ``log(max(IAE, floor))``; a row of NaN where the entrant lacks the
    task or one of its IAEs is not finite (stored as null)."""
    out = []
    for t in tasks:
        rows: dict[int, np.ndarray] = {}
        first = None
        for i, name in enumerate(names):
            res = doc["entrants"][name]["tasks"].get(t)
            if res is None:
                continue
            field = f"entrants.{name}.tasks.{t}.episodes.{metric}"
            try:
                values = np.array([np.nan if v is None else v for v in res["episodes"][metric]], dtype=np.float64)
            except (KeyError, TypeError):
                raise LeaderboardError(f"{field}: missing (the per-episode IAEs the scores are made of)") from None
            if first is None:
                first = (field, values.size)
            elif values.size != first[1]:
                raise LeaderboardError(
                    f"{field}: {values.size} episodes, {first[0]}: {first[1]}; paired scores need the same episodes"
                )
            if values.size and np.all(np.isfinite(values)):
                rows[i] = log_iae(values)
        logs = np.full((len(names), max(first[1] if first else 1, 1)), np.nan)
        for i, row in rows.items():
            logs[i] = row
        out.append(logs)
    return out


def _value(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def _interval(low: float, high: float) -> list[float] | None:
    return [float(low), float(high)] if np.isfinite(low) and np.isfinite(high) else None


def _verdict(r: np.ndarray) -> int | None:
    return PairedRatio(*map(float, r)).verdict if np.all(np.isfinite(r)) else None


def _wins(
    logs: Sequence[np.ndarray], names: Sequence[str], tasks: Sequence[str], order: Sequence[str], seed: int
) -> dict[str, dict[str, Any]]:
    """``wins[a][b]`` for every two entrants (see :func:`compute_scores`); ``wins[b][a]`` mirrors ``wins[a][b]``."""
    wins: dict[str, dict[str, Any]] = {a: {} for a in order}
    row = {n: i for i, n in enumerate(names)}
    pairs = [(a, b) for i, a in enumerate(order) for b in order[i + 1 :]]
    if not pairs:
        return wins
    first = np.array([row[a] for a, _ in pairs])
    second = np.array([row[b] for _, b in pairs])
    per_task, overall = compare([m[first] - m[second] for m in logs], seed)
    for p, (a, b) in enumerate(pairs):
        verdicts = [_verdict(per_task[k, p]) for k in range(len(tasks))]
        ratio, low, high = overall[p]
        ab = {
            "overall": _verdict(overall[p]),
            "ratio": _value(ratio),
            "ci": _interval(low, high),
            "tasks_won": verdicts.count(-1),
            "tasks_lost": verdicts.count(1),
            "tasks": dict(zip(tasks, verdicts, strict=True)),
        }
        wins[a][b] = ab
        wins[b][a] = {
            "overall": None if ab["overall"] is None else -ab["overall"],
            "ratio": _value(1.0 / ratio),
            "ci": _interval(1.0 / high, 1.0 / low),
            "tasks_won": ab["tasks_lost"],
            "tasks_lost": ab["tasks_won"],
            "tasks": {t: None if v is None else -v for t, v in ab["tasks"].items()},
        }
    return wins


def compute_scores(doc: Mapping[str, Any], intervals: bool = True, seed: int = SEED) -> dict[str, Any]:
    """Scores, ranking and pairwise wins of a results document from its per-episode IAEs
    (``doc["entrants"][name]["tasks"][task]["episodes"]``: ``iae``, ``iae_transient``, ``iae_tracking``; the
    reference is ``doc["reference"]``, the tasks ``doc["tasks"]``). See the module docstring for the statistics.

    Returns ``{"scores", "ranking", "wins"}``:

    - ``scores[name]``: ``overall``, ``transient``, ``tracking`` (the headline ratios to the reference) and
      ``overall_ci``, ``transient_ci``, ``tracking_ci`` (their 95% CIs ``[low, high]``); ``tasks`` (``{task:
      ratio}``) and ``tasks_ci`` (``{task: [low, high]}``). A ratio is None where the reference or the entrant lacks
      the task (an overall one: lacks any task), or an IAE is not finite (null in the document). With an oracle
      in the document, every other entrant also has ``headroom`` (``{"overall": share, "tasks": {task: share}}``,
      :func:`headroom_share`).
    - ``ranking``: the non-privileged entrants, best overall score first (None last, ties by name).
    - ``wins[a][b]`` for every two entrants ``a != b`` (the ranked ones, then the privileged): ``ratio`` and ``ci``,
      the overall paired ratio of ``a``'s IAE to ``b``'s and its CI; ``overall``, its verdict (-1: ``a`` beats ``b``,
      the CI lies below 1; +1: ``a`` loses, above 1; 0: undecided; None: no ratio); ``tasks``, the verdict of each
      task's own CI; ``tasks_won`` and ``tasks_lost``, how many of those are -1 and +1.

    ``intervals=False`` skips every bootstrap (much faster; what a tuner needs): the CIs are None, ``wins`` is
    None. Raises :data:`~quad_env.benchmark.schema.LeaderboardError` naming the field where an entrant's
    per-episode IAEs are missing or their number differs from another entrant's on the same task."""
    tasks = [t["name"] for t in doc["tasks"]]
    ents = doc["entrants"]
    names = list(ents)
    ref = names.index(doc["reference"]) if doc["reference"] in ents else None
    scores: dict[str, Any] = {n: {} for n in names}
    logs_iae: list[np.ndarray] = []
    for label, metric in HEADLINES.items():
        logs = _log_iaes(doc, names, tasks, metric)
        if metric == "iae":
            logs_iae = logs
        if not tasks:
            per_task, overall = np.full((0, len(names), 3), np.nan), np.full((len(names), 3), np.nan)
        else:
            strata = [m - m[ref] if ref is not None else np.full_like(m, np.nan) for m in logs]
            per_task, overall = compare(strata, seed, intervals)
        for i, n in enumerate(names):
            scores[n][label] = _value(overall[i, 0])
            scores[n][f"{label}_ci"] = _interval(*overall[i, 1:])
            if metric == "iae":
                scores[n]["tasks"] = {t: _value(per_task[k, i, 0]) for k, t in enumerate(tasks)}
                scores[n]["tasks_ci"] = {t: _interval(*per_task[k, i, 1:]) for k, t in enumerate(tasks)}
    oracles = [n for n in names if ents[n].get("oracle")]
    if oracles:
        best = scores[oracles[0]]
        for n in names:
            if n not in oracles:
                scores[n]["headroom"] = {
                    "overall": headroom_share(scores[n]["overall"], best["overall"]),
                    "tasks": {t: headroom_share(scores[n]["tasks"][t], best["tasks"][t]) for t in tasks},
                }
    ranked = _by_overall((n for n in names if not ents[n].get("privileged")), scores)
    order = [*ranked, *_by_overall((n for n in names if ents[n].get("privileged")), scores)]
    wins = _wins(logs_iae, names, tasks, order, seed) if intervals and tasks else None
    return {"scores": scores, "ranking": ranked, "wins": wins}


def headroom_share(score: float | None, oracle: float | None) -> float | None:
    """``log(score) / log(oracle)``: the share of the oracle's headroom (its score below 1, the reference's) that a
    score captures; None if either is missing or the oracle is not below 1."""
    if score is None or oracle is None or not oracle < 1.0 or not score > 0.0:
        return None
    return float(np.log(score) / np.log(oracle))


def privileged_names(doc: Mapping[str, Any]) -> list[str]:
    """The privileged entrants of a scored document, in the order the ranking would give them."""
    return _by_overall((n for n, rec in doc["entrants"].items() if rec.get("privileged")), doc["scores"])
