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

The bootstrap (:func:`compare`, vectorized over many comparisons at once): task ``k`` (its position in the list of
tasks) draws its :data:`RESAMPLES` x ``n_k`` episode indices, uniformly with replacement, from
``numpy.random.default_rng((seed, k))``, so the tasks' resamples are independent of each other and the same for every
comparison (every pair of entrants sees the same resampled episodes); a task's CI and the overall CI come from the
same resamples. The CI is the percentile interval: the 2.5% and 97.5% quantiles (linear interpolation) of the
statistic over the resamples, as ``scipy.stats.bootstrap(..., method="percentile")`` computes it. A comparison whose
log-ratios do not vary (on a task, or on every task for the overall) has the estimate as its CI.

IAEs are floored at :data:`IAE_FLOOR` before the logarithm, so an episode with zero error on both sides gives a
ratio of 1, not NaN.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

__all__ = [
    "IAE_FLOOR",
    "RESAMPLES",
    "CONFIDENCE",
    "PairedRatio",
    "compare",
    "log_iae",
    "log_ratios",
    "resample_indices",
    "task_ratio",
    "overall_ratio",
]

IAE_FLOOR = 1e-12
"""Smallest IAE (s) taken in a ratio: far below any episode's (the error function is sampled in float64)."""

RESAMPLES = 2000
"""Bootstrap resamples of every CI."""

CONFIDENCE = 0.95
"""Confidence level of every CI."""

_CHUNK = 4_000_000
"""Most resampled log-ratios held at once (float64: 32 MB); comparisons are bootstrapped in chunks below it."""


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


def log_iae(iae: Sequence[float]) -> np.ndarray:
    """``log(max(iae, floor))`` of a sequence of per-episode IAEs (s), float64."""
    return np.log(np.maximum(np.asarray(iae, dtype=np.float64), IAE_FLOOR))


def log_ratios(iae_a: Sequence[float], iae_b: Sequence[float]) -> np.ndarray:
    """Per-episode ``log(max(a, floor) / max(b, floor))`` of two entrants' IAEs on the same episodes."""
    a, b = np.asarray(iae_a, dtype=np.float64), np.asarray(iae_b, dtype=np.float64)
    if a.shape != b.shape or a.ndim != 1 or a.size == 0:
        raise ValueError(f"paired IAEs must be two equal, non-empty 1-d sequences, got shapes {a.shape}, {b.shape}")
    return log_iae(a) - log_iae(b)


def _iqm(x: np.ndarray) -> np.ndarray:
    """The interquartile mean along the last axis: scipy's ``trim_mean(x, 0.25)`` (``int(n / 4)`` values cut at each
    end), by a full sort (several times faster than trim_mean's partition on rows of a few dozen values)."""
    n = x.shape[-1]
    cut = int(0.25 * n)
    return np.mean(np.sort(x, axis=-1)[..., cut : n - cut], axis=-1)


def resample_indices(n: int, task: int, seed: int = 0) -> np.ndarray:
    """The bootstrap's episode indices of task number ``task`` with ``n`` episodes: ``(RESAMPLES, n)``."""
    return np.random.default_rng((seed, task)).integers(0, n, (RESAMPLES, n))


def _bootstrap_iqms(logs: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """The IQM of every resample ``idx`` ``(RESAMPLES, n)`` of every row of ``logs`` ``(P, n)``: ``(P, RESAMPLES)``
    (in chunks of rows, so at most :data:`_CHUNK` resampled values are held at once)."""
    rows = max(1, _CHUNK // idx.size)
    return np.concatenate([_iqm(logs[i : i + rows][:, idx]) for i in range(0, len(logs), rows)])


def _interval(boot: np.ndarray) -> np.ndarray:
    """The percentile CI of every row of bootstrap statistics ``(P, RESAMPLES)``: ``(P, 2)``."""
    alpha = (1.0 - CONFIDENCE) / 2.0
    return np.quantile(boot, [alpha, 1.0 - alpha], axis=-1).T


def compare(strata: Sequence[np.ndarray], seed: int = 0, intervals: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Paired ratios of ``P`` comparisons on ``K`` tasks at once.

    ``strata[k]`` holds the log-ratios ``(P, n_k)`` of the ``P`` comparisons on the ``n_k`` episodes of task ``k``; a
    row with a NaN means that comparison lacks the task. Returns ``(tasks, overall)``: ``tasks`` ``(K, P, 3)`` and
    ``overall`` ``(P, 3)``, each ``(ratio, low, high)`` of the CI; NaN where a comparison lacks the task (for the
    overall: lacks any task), and low and high NaN without ``intervals`` (then nothing is resampled)."""
    if not strata:
        raise ValueError("a paired comparison needs at least one task")
    logs = [np.asarray(s, dtype=np.float64) for s in strata]
    n_pairs = logs[0].shape[0]
    if any(s.ndim != 2 or s.shape[0] != n_pairs or s.shape[1] == 0 for s in logs):
        raise ValueError(f"strata must be (P, n_k) arrays with one P and n_k > 0, got {[s.shape for s in logs]}")
    tasks = np.full((len(logs), n_pairs, 3), np.nan)
    boot_sum = np.zeros((n_pairs, RESAMPLES if intervals else 0))  # over tasks, of the resampled IQMs
    constant = np.ones(n_pairs, dtype=bool)  # no spread on any task
    for k, s in enumerate(logs):
        have = ~np.isnan(s).any(axis=1)
        boot_sum[~have] = np.nan
        if not have.any():
            continue
        tasks[k, have, 0] = _iqm(s[have])
        flat = np.zeros(n_pairs, dtype=bool)
        flat[have] = np.ptp(s[have], axis=1) == 0.0
        constant &= flat
        if intervals:
            boot = _bootstrap_iqms(s[have], resample_indices(s.shape[1], k, seed))
            boot_sum[have] += boot
            tasks[k, have, 1:] = _interval(boot)
            tasks[k, flat, 1:] = tasks[k, flat, :1]
    overall = np.full((n_pairs, 3), np.nan)
    complete = ~np.isnan(tasks[:, :, 0]).any(axis=0)
    overall[complete, 0] = np.mean(tasks[:, complete, 0], axis=0)
    if intervals and complete.any():
        overall[complete, 1:] = _interval(boot_sum[complete] / len(logs))
        fixed = complete & constant
        overall[fixed, 1:] = overall[fixed, :1]
    return np.exp(tasks), np.exp(overall)


def _one(values: np.ndarray) -> PairedRatio:
    return PairedRatio(*(float(v) for v in values))


def task_ratio(iae_a: Sequence[float], iae_b: Sequence[float], seed: int = 0) -> PairedRatio:
    """``exp(IQM of the per-episode log-ratios)`` of one task, with its bootstrap CI (deterministic for ``seed``;
    the task's resamples are those of task number 0 in :func:`compare`)."""
    tasks, _ = compare([log_ratios(iae_a, iae_b)[None]], seed)
    return _one(tasks[0, 0])


def overall_ratio(per_task: Mapping[str, tuple[Sequence[float], Sequence[float]]], seed: int = 0) -> PairedRatio:
    """The geometric mean over tasks of the per-task ratios, with the stratified bootstrap CI; ``per_task`` maps a
    task to ``(IAEs of a, IAEs of b)`` on its episodes (tasks numbered in the mapping's order)."""
    if not per_task:
        raise ValueError("an overall ratio needs at least one task")
    _, overall = compare([log_ratios(a, b)[None] for a, b in per_task.values()], seed)
    return _one(overall[0])
