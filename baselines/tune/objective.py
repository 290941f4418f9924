"""The tuning objective: the leaderboard's overall score on the tuning seeds (:class:`TuningObjective`, a
:class:`quad_env.benchmark.SuiteObjective`), and the seeds it runs (:func:`tuning_seeds`: task ``k`` from
``seed_offset + 1000 k``, every one a tuning seed).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from baselines.tune.errors import TuneError
from quad_env.benchmark import SEED_STRIDE, Backend, Prepared, Suite, SuiteObjective, TaskSpec, evaluate_pair
from quad_env.seeds import RANGES, seed_problem

TUNING_SEEDS = RANGES["tuning"]
"""The project's seeds for tuning controller gains (:data:`quad_env.seeds.RANGES`)."""

DEFAULT_EPISODES = 8
DEFAULT_STEPS = 500  # 5 s at the default 10 ms control step


def tuning_seeds(tasks: Sequence[TaskSpec], episodes: int, seed_offset: int = 0) -> dict[str, list[int]]:
    """``{task: [first, last]}`` env seeds (inclusive) of every task; the first is its ``reset`` seed.

    Task ``k`` (its index in the suite) uses ``seed_offset + 1000 k + i``, ``i < episodes``. Raises
    :class:`TuneError` unless all of them lie in :data:`TUNING_SEEDS`."""
    if isinstance(episodes, bool) or not isinstance(episodes, int) or not 1 <= episodes <= SEED_STRIDE:
        raise TuneError(f"episodes must be an integer in [1, {SEED_STRIDE}], got {episodes!r}")
    if isinstance(seed_offset, bool) or not isinstance(seed_offset, int):
        raise TuneError(f"seed_offset must be an integer, got {seed_offset!r}")
    if not tasks:
        raise TuneError("no tasks to tune on")
    seeds = {}
    for t in tasks:
        first = seed_offset + SEED_STRIDE * t.index
        problem = seed_problem(first, episodes, "tuning")
        if problem is not None:
            raise TuneError(f"task {t.name!r}: {problem}; choose another --seed-offset")
        seeds[t.name] = [first, first + episodes - 1]
    return seeds


class TuningObjective(SuiteObjective):
    """The leaderboard's overall score on the tuning seeds, for any ``(policy, kwargs)``: a
    :class:`quad_env.benchmark.SuiteObjective` whose seeds must lie in :data:`TUNING_SEEDS` (:func:`tuning_seeds`)
    and whose errors are :class:`TuneError`.

    ``suite`` is the loaded suite; ``tasks`` a subset of its tasks (default all), ``episodes`` per task, ``steps``
    per episode; ``backend`` runs the task batches (default in this process; see the base class). The reference
    entrant is evaluated on the first call and kept. Calling returns ``(overall, {task: score})``."""

    Error = TuneError

    def __init__(
        self,
        suite: Suite,
        tasks: Sequence[TaskSpec] | None = None,
        episodes: int = DEFAULT_EPISODES,
        steps: int = DEFAULT_STEPS,
        seed_offset: int = 0,
        backend: Backend | None = None,
    ):
        super().__init__(suite, tasks, episodes=episodes, steps=steps, seed_offset=seed_offset, backend=backend)

    def _seeds(
        self, tasks: Sequence[TaskSpec], episodes: Any, seed_offset: Any, allowed: range | None
    ) -> dict[str, list[int]]:
        return tuning_seeds(tasks, episodes, seed_offset)

    def _evaluate(self, task: TaskSpec, prepared: Prepared) -> dict[str, Any]:
        return evaluate_pair(self._run_suite, task, prepared, self.episodes)  # (looked up here: tests spy on it)
