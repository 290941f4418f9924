"""Tuning one controller: its start point (the published entrant's kwargs, else the constructor's defaults), the
search on the objective, and the outcome (:class:`TuneResult`) that the output file records.
"""

from __future__ import annotations

import hashlib
import inspect
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from baselines.tune.errors import TuneError
from baselines.tune.gains import CONTROLLERS, ControllerSpec
from baselines.tune.objective import TuningObjective
from baselines.tune.search import FAILED_SCORE, SearchResult, nelder_mead
from quad_env.benchmark import LeaderboardError, Suite, effective_kwargs, resolve

DEFAULT_BUDGET = 60  # objective evaluations per controller, the start included


@dataclass
class TuneResult:
    """Outcome of :func:`tune` for one controller."""

    controller: str
    policy: str
    kwargs: dict[str, Any]  # what the output file holds: the published entrant's kwargs with the tuned gains
    gains_published: dict[str, float]
    gains_tuned: dict[str, float]
    objective_published: float
    objective_tuned: float
    scores_published: dict[str, float]
    scores_tuned: dict[str, float]
    search: SearchResult
    budget: int
    seeds: dict[str, list[int]]
    tasks: list[str]
    episodes: int
    steps: int
    seed_offset: int
    wall_time_s: float
    source_sha256: str | None = None  # of the controller's module file when it was tuned


def start_kwargs(spec: ControllerSpec, suite: Suite) -> tuple[dict[str, Any], dict[str, float]]:
    """The published entrant's kwargs (or {}) and the start gains (its kwargs, else the constructor defaults)."""
    try:
        entrant = suite.entrant(spec.published_entrant)
    except LeaderboardError:  # not an entrant of this suite: the start is the constructor's defaults
        entrant = None
    if entrant is not None and entrant.policy != spec.policy:
        raise TuneError(
            f"suite entrant {spec.published_entrant!r} runs {entrant.policy}, not {spec.policy} as "
            f"controller {spec.name!r} needs"
        )
    base = (effective_kwargs(entrant, suite.directory) or {}) if entrant is not None else {}
    try:
        cls = resolve(spec.policy, f"controller {spec.name!r}")
    except LeaderboardError as err:
        raise TuneError(str(err)) from None
    params = inspect.signature(cls).parameters
    start: dict[str, float] = {}
    for g in spec.gains:
        value = g.read(base)
        keyword = g.path[0]
        if value is not None:
            start[g.name] = value
        elif len(g.path) == 1 and not g.axes and keyword in params and isinstance(params[keyword].default, float):
            start[g.name] = float(params[keyword].default)
        else:
            raise TuneError(
                f"controller {spec.name!r}: entrant {spec.published_entrant!r} does not set {'.'.join(g.path)} "
                f"(gain {g.name!r}) and {spec.policy} has no float default for it"
            )
    return base, start


def _source_digest(policy: str) -> str | None:
    """sha256 (16 hex digits) of the source file of the policy's class as imported, to tell a stale tuning."""
    try:
        cls = resolve(policy, policy)
        source = inspect.getsourcefile(cls)
        return hashlib.sha256(Path(source).read_bytes()).hexdigest()[:16] if source else None
    except (LeaderboardError, OSError, TypeError):
        return None


def tune(
    controller: str,
    objective: TuningObjective,
    budget: int = DEFAULT_BUDGET,
    log: Callable[[str], None] = print,
) -> TuneResult:
    """Tune one controller of :data:`CONTROLLERS` on ``objective`` with at most ``budget`` evaluations."""
    if controller not in CONTROLLERS:
        raise TuneError(f"unknown controller {controller!r}; choose from {', '.join(CONTROLLERS)}")
    if isinstance(budget, bool) or not isinstance(budget, int) or budget < 1:
        raise TuneError(f"budget must be an integer >= 1, got {budget!r}")
    spec = CONTROLLERS[controller]
    t0 = time.perf_counter()
    base, start = start_kwargs(spec, objective.suite)
    source = _source_digest(spec.policy)
    names = [g.name for g in spec.gains]
    scores: dict[tuple[float, ...], dict[str, float]] = {}

    def kwargs_of(x: np.ndarray) -> dict[str, Any]:
        kwargs = dict(base)
        for g, v in zip(spec.gains, x, strict=True):
            g.write(kwargs, float(v))
        return kwargs

    def fun(x: np.ndarray) -> float:
        first = not scores
        try:
            overall, per_task = objective(spec.policy, kwargs_of(x))
        except TuneError:
            raise
        except Exception as err:  # the controller's own numerics at extreme gains
            if first:
                raise TuneError(
                    f"controller {controller!r} failed at its published gains {start}: {type(err).__name__}: {err}"
                ) from None
            log(f"  [{controller}] evaluation failed at {_fmt(names, x)}: {type(err).__name__}: {err}")
            overall, per_task = FAILED_SCORE, {}
        scores[tuple(x)] = per_task
        return overall

    def on_eval(i: int, x: np.ndarray, value: float, best: float) -> None:
        log(
            f"  [{controller}] {i:3d}/{budget}  {_fmt(names, x)}  ->  {value:.4f}  (best {best:.4f}, "
            f"{time.perf_counter() - t0:.0f} s)"
        )

    log(f"[{controller}] {spec.policy}: tuning {', '.join(names)} from {_fmt(names, list(start.values()))}")
    log(
        f"[{controller}] budget {budget} evaluations, each {len(objective.tasks)} tasks x {objective.episodes} "
        f"episodes x {objective.steps} steps"
    )
    result = nelder_mead(
        fun, [start[n] for n in names], [(g.low, g.high) for g in spec.gains], budget,
        step=[math.log(g.factor) for g in spec.gains], on_eval=on_eval,
    )  # fmt: skip
    wall = time.perf_counter() - t0
    log(f"[{controller}] {result.message}; {result.nfev} evaluations, {wall:.0f} s")
    log(
        f"[{controller}] objective {result.fun0:.4f} (published) -> {result.fun:.4f} (tuned) at {_fmt(names, result.x)}"
    )
    return TuneResult(
        controller=controller,
        policy=spec.policy,
        kwargs=kwargs_of(result.x),
        gains_published=dict(start),
        gains_tuned={n: float(v) for n, v in zip(names, result.x, strict=True)},
        objective_published=result.fun0,
        objective_tuned=result.fun,
        scores_published=scores[tuple(result.x0)],
        scores_tuned=scores[tuple(result.x)],
        search=result,
        budget=budget,
        seeds=dict(objective.seeds),
        tasks=[t.name for t in objective.tasks],
        episodes=objective.episodes,
        steps=objective.steps,
        seed_offset=objective.seed_offset,
        wall_time_s=wall,
        source_sha256=source,
    )


def _fmt(names: Sequence[str], x: Sequence[float]) -> str:
    return ", ".join(f"{n}={v:.4g}" for n, v in zip(names, x, strict=True))
