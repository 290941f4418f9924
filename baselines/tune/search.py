"""The search: Nelder-Mead in log-gain space within bounds, on a hard budget of distinct evaluations, candidates
rounded to :data:`SIGNIFICANT_DIGITS` digits and repeats answered from a cache (:func:`nelder_mead`; the details
in :mod:`baselines.tune`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize

from baselines.tune.errors import TuneError

INITIAL_STEP = math.log(1.35)  # initial simplex: +35 % on each gain
SIGNIFICANT_DIGITS = 4
FAILED_SCORE = 1e3
"""Objective of a candidate whose evaluation raised (the reference scores 1; a controller that fails every episode
of every task scores a few hundred at most)."""


@dataclass
class SearchResult:
    """Outcome of :func:`nelder_mead`: the best evaluated point and every evaluation in order."""

    x: np.ndarray  # the best gains (not logs)
    fun: float
    x0: np.ndarray
    fun0: float
    history: list[tuple[np.ndarray, float]] = field(default_factory=list)  # (gains, value) per evaluation
    message: str = ""

    @property
    def nfev(self) -> int:
        return len(self.history)


class _BudgetSpent(Exception):
    pass


def _round_sig(x: np.ndarray, digits: int = SIGNIFICANT_DIGITS) -> np.ndarray:
    return np.array([float(f"{v:.{digits}g}") for v in x])


def nelder_mead(
    fun: Callable[[np.ndarray], float],
    x0: Sequence[float],
    bounds: Sequence[tuple[float, float]],
    budget: int,
    step: float | Sequence[float] = INITIAL_STEP,
    on_eval: Callable[[int, np.ndarray, float, float], None] | None = None,
) -> SearchResult:
    """Minimize ``fun(gains)`` by Nelder-Mead in log space from ``x0`` within ``bounds`` (see :mod:`baselines.tune`).

    At most ``budget`` evaluations of ``fun`` (the start first); candidates are clipped into the bounds and rounded
    to :data:`SIGNIFICANT_DIGITS` digits, repeats come from a cache. Returns the best evaluated point (the earliest
    on ties, so the start unless something is strictly better). ``on_eval(i, gains, value, best)`` is called after
    evaluation ``i`` (1-based)."""
    if isinstance(budget, bool) or not isinstance(budget, int | np.integer) or budget < 1:
        raise TuneError(f"budget must be an integer >= 1, got {budget!r}")
    lo = np.log(np.array([b[0] for b in bounds], dtype=float))
    hi = np.log(np.array([b[1] for b in bounds], dtype=float))
    x0 = np.asarray(x0, dtype=float)
    if x0.shape != lo.shape or not np.all(lo < hi):
        raise TuneError(f"x0 {x0} and bounds {list(bounds)} do not match (or a bound is empty)")
    if not np.all((x0 >= np.exp(lo)) & (x0 <= np.exp(hi))):
        raise TuneError(f"the start point {x0.tolist()} lies outside the bounds {list(bounds)}")
    cache: dict[tuple[float, ...], float] = {}
    history: list[tuple[np.ndarray, float]] = []

    def gains(z: np.ndarray) -> np.ndarray:
        return _round_sig(np.exp(np.clip(z, lo, hi)))

    def f(z: np.ndarray) -> float:
        g = gains(np.asarray(z, dtype=float))
        key = tuple(g)
        if key in cache:
            return cache[key]
        if len(history) >= budget:
            raise _BudgetSpent
        value = float(fun(g.copy()))
        value = value if math.isfinite(value) else FAILED_SCORE
        cache[key] = value
        history.append((g, value))
        if on_eval is not None:
            on_eval(len(history), g, value, min(v for _, v in history))
        return value

    z0 = np.log(x0)
    n = len(z0)
    steps = np.diag(np.broadcast_to(np.asarray(step, dtype=float), (n,)))
    simplex = np.vstack([z0, z0 + steps])
    simplex = np.where(simplex > hi, simplex - 2 * np.vstack([np.zeros(n), steps]), simplex)  # inward at a bound
    try:
        res = minimize(
            f,
            z0,
            method="Nelder-Mead",
            bounds=list(zip(lo, hi, strict=True)),
            options={
                "initial_simplex": np.clip(simplex, lo, hi),
                "maxfev": 1000 * budget,  # the budget counts distinct evaluations (f raises when it is spent)
                "maxiter": 200 * budget,
                "xatol": 1e-3,
                "fatol": 1e-4,
            },
        )
        message = f"Nelder-Mead stopped: {res.message}"
    except _BudgetSpent:
        message = f"budget of {budget} evaluations spent"
    if not history:  # only possible if minimize never called f
        f(z0)
    best = min(range(len(history)), key=lambda i: (history[i][1], i))
    return SearchResult(
        x=history[best][0], fun=history[best][1], x0=history[0][0], fun0=history[0][1], history=history, message=message
    )
