"""One entrant on one suite task: its env, its rollout and the result the leaderboard stores.

The leaf of the benchmark's evaluation: :mod:`~quad_env.benchmark.runner` (the leaderboard's run), the backends
(:mod:`~quad_env.benchmark.backends`, whose workers rebuild a policy and call :func:`evaluate_pair`) and the
objective (:mod:`~quad_env.benchmark.objective`) all import it, and it imports none of them.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from quad_env.benchmark.entrants import Prepared, prepare
from quad_env.benchmark.schema import Entrant, Suite, TaskSpec
from quad_env.evaluation import METRICS, Rollout, aggregate, episode_metrics, rollout, rollouts
from quad_env.vector_env import QuadSO3TrackVectorEnv

__all__ = ["task_env", "evaluate_pair", "evaluate_together", "evaluate_rebuilt"]


def task_env(suite: Suite, task: TaskSpec, privileged: bool, episodes: int) -> QuadSO3TrackVectorEnv:
    """The vector env of a suite task as every entrant flies it: ``episodes`` envs, the suite's episode length and
    physics step, the task's env kwargs, the privileged observation if ``privileged``."""
    return QuadSO3TrackVectorEnv(
        num_envs=episodes,
        task=task.task,
        max_episode_steps=suite.episode_steps,
        physics_dt=suite.physics_dt,
        privileged=privileged,
        **task.env,
    )


def evaluate_pair(suite: Suite, task: TaskSpec, prepared: Prepared, episodes: int) -> dict[str, Any]:
    """Run one entrant on one task: aggregates, per-episode metrics, the mean error function over time."""
    start = time.perf_counter()
    env = task_env(suite, task, prepared.entrant.privileged, episodes)
    try:
        policy = prepared.make(env)
        seed = suite.task_seed(task)
        r = rollout(env, policy, seed=seed)
    finally:
        env.close()
    return _pair_result(suite, r, seed, time.perf_counter() - start)


def evaluate_together(
    suite: Suite, tasks: Sequence[TaskSpec], make: Callable[[list[QuadSO3TrackVectorEnv]], Any], episodes: int,
    privileged: bool = False,
) -> dict[str, dict[str, Any]]:  # fmt: skip
    """:func:`evaluate_pair` of one entrant on several tasks at once, ``{task name: result}``: the tasks' envs (as
    :func:`evaluate_pair` builds them, with the privileged observation if ``privileged``) run in lockstep
    (:func:`~quad_env.evaluation.rollouts`) under one policy, ``make(envs)``, that acts on all their rows. For a
    policy that acts on each row alone, the results are :func:`evaluate_pair`'s up to the round-off of batched
    matrix products, in a fraction of the time on small batches. Each result's ``wall_time_s`` is its share of the
    whole (the time over the number of tasks)."""
    start = time.perf_counter()
    envs = [task_env(suite, task, privileged, episodes) for task in tasks]
    try:
        seeds = [suite.task_seed(task) for task in tasks]
        runs = rollouts(envs, make(envs), seeds)
    finally:
        for env in envs:
            env.close()
    share = (time.perf_counter() - start) / max(len(tasks), 1)
    return {task.name: _pair_result(suite, r, seed, share) for task, r, seed in zip(tasks, runs, seeds, strict=True)}


def _pair_result(suite: Suite, r: Rollout, seed: int, wall_time: float) -> dict[str, Any]:
    """A pair's result from its rollout: aggregates, per-episode metrics, the mean error function over time."""
    metrics = episode_metrics(r, transient=suite.transient)
    # The curve uses episode_metrics' convention: e = 2 (its maximum) after an episode has failed.
    e = np.where(r.alive, r.error_function, 2.0)
    curve = [float(f"{v:.6g}") for v in np.mean(e, axis=1)]
    return {
        "seed": seed,
        "dt": r.dt,
        "aggregate": aggregate(metrics),
        "episodes": {name: metrics[name].tolist() for name in METRICS},
        "mean_error": curve,
        "wall_time_s": round(wall_time, 3),
    }


def evaluate_rebuilt(suite: Suite, task: TaskSpec, entrant: Entrant, kwargs: dict[str, Any], episodes: int) -> Any:
    """What a remote worker runs for one pair: :func:`~quad_env.benchmark.prepare` the entrant there, then
    :func:`evaluate_pair`."""
    return evaluate_pair(suite, task, prepare(entrant, kwargs), episodes)
