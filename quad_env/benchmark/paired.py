"""Paired comparisons of two entrants on the same episodes: per-episode IAE ratios, aggregated with stratified
bootstrap confidence intervals.

Every entrant of a suite runs the same seeds, so episode ``k`` of a task is the same episode (payload, reference,
initial error, noise) for all of them. The per-episode log-ratio ``log(IAE_a / IAE_b)`` cancels what the episodes
themselves spread (a large initial error is large for both), which an unpaired comparison of two IQMs cannot.

- **Per task**: the ratio is ``exp(IQM of the log-ratios)`` (the interquartile mean, scipy's 25% trimmed mean:
  robust to a few outlying episodes), with a percentile-bootstrap CI over the task's episodes.
- **Overall**: ``exp(mean over tasks of the per-task IQM log-ratio)`` (a geometric mean over tasks: each task
  weighs the same whatever its IAE scale), with a *stratified* bootstrap CI: each resample draws episodes with
  replacement within each task, independently across tasks (as rliable does for runs of several tasks).
- **A win**: ``a`` beats ``b`` where the whole CI of their ratio lies below 1 (and loses where it lies above).

IAEs are floored at :data:`IAE_FLOOR` before the logarithm, so an episode with zero error on both sides gives a
ratio of 1, not NaN.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats

__all__ = ["IAE_FLOOR", "RESAMPLES", "CONFIDENCE", "PairedRatio", "log_ratios", "task_ratio", "overall_ratio"]

IAE_FLOOR = 1e-12
"""Smallest IAE (s) taken in a ratio: far below any episode's (the error function is sampled in float64)."""

RESAMPLES = 2000
"""Bootstrap resamples of every CI."""

CONFIDENCE = 0.95
"""Confidence level of every CI."""


@dataclass(frozen=True)
class PairedRatio:
    """``a / b`` as a ratio (1: no difference, below 1: ``a`` has the smaller IAE) with its CI."""

    ratio: float
    low: float
    high: float

    @property
    def verdict(self) -> int:
        """-1 where ``a`` beats ``b`` (the CI lies below 1), +1 where it loses (above 1), else 0."""
        return -1 if self.high < 1.0 else (1 if self.low > 1.0 else 0)


def log_ratios(iae_a: Sequence[float], iae_b: Sequence[float]) -> np.ndarray:
    """Per-episode ``log(max(a, floor) / max(b, floor))`` of two entrants' IAEs on the same episodes."""
    a, b = np.asarray(iae_a, dtype=np.float64), np.asarray(iae_b, dtype=np.float64)
    if a.shape != b.shape or a.ndim != 1 or a.size == 0:
        raise ValueError(f"paired IAEs must be two equal, non-empty 1-d sequences, got shapes {a.shape}, {b.shape}")
    return np.log(np.maximum(a, IAE_FLOOR)) - np.log(np.maximum(b, IAE_FLOOR))


def _iqm(x: np.ndarray, axis: int = -1) -> np.ndarray:
    return stats.trim_mean(x, 0.25, axis=axis)


def _mean_of_iqms(*samples: np.ndarray, axis: int = -1) -> np.ndarray:
    """Mean over tasks of each task's IQM (the overall statistic; vectorized over bootstrap resamples)."""
    return np.mean([_iqm(s, axis=axis) for s in samples], axis=0)


def _ratio(samples: Sequence[np.ndarray], statistic, seed: int) -> PairedRatio:
    estimate = float(statistic(*samples))
    if all(np.ptp(s) == 0.0 for s in samples):  # no spread to resample: the CI is the estimate
        return PairedRatio(float(np.exp(estimate)), float(np.exp(estimate)), float(np.exp(estimate)))
    res = stats.bootstrap(
        tuple(samples), statistic, n_resamples=RESAMPLES, confidence_level=CONFIDENCE, method="percentile",
        random_state=np.random.default_rng(seed), vectorized=True,
    )  # fmt: skip
    low, high = res.confidence_interval
    return PairedRatio(float(np.exp(estimate)), float(np.exp(low)), float(np.exp(high)))


def task_ratio(iae_a: Sequence[float], iae_b: Sequence[float], seed: int = 0) -> PairedRatio:
    """``exp(IQM of the per-episode log-ratios)`` of one task, with its bootstrap CI (deterministic for ``seed``)."""
    return _ratio([log_ratios(iae_a, iae_b)], _iqm, seed)


def overall_ratio(per_task: Mapping[str, tuple[Sequence[float], Sequence[float]]], seed: int = 0) -> PairedRatio:
    """The geometric mean over tasks of the per-task ratios, with the stratified bootstrap CI; ``per_task`` maps a
    task to ``(IAEs of a, IAEs of b)`` on its episodes."""
    if not per_task:
        raise ValueError("an overall ratio needs at least one task")
    return _ratio([log_ratios(a, b) for a, b in per_task.values()], _mean_of_iqms, seed)
