"""Batches of at least dynamics.PARALLEL_THRESHOLD envs run the multi-threaded compilation of the same kernels:
it must give the single-threaded results exactly, autoresets included."""

from __future__ import annotations

import numpy as np
import pytest

from quad_env import dynamics
from quad_env.vector_env import QuadSO3TrackVectorEnv

N = dynamics.PARALLEL_THRESHOLD


def _run(task: str, steps: int = 40) -> list[tuple]:
    env = QuadSO3TrackVectorEnv(num_envs=N, task=task, max_episode_steps=25)
    out = [env.reset(seed=7)[0]]
    actions = np.random.default_rng(3).uniform(-0.3, 0.3, size=(steps, N, 3)).astype(np.float32)
    for a in actions:  # every episode truncates at 25 steps: the batch resets in the middle
        obs, reward, terminated, truncated, info = env.step(a)
        out.append((obs, reward, terminated, truncated, info["torque"], info["error_function"]))
    return out


@pytest.mark.parametrize("task", ["full", "realistic"])
def test_parallel_kernels_equal_serial(task, monkeypatch):
    parallel = _run(task)
    monkeypatch.setattr(dynamics, "PARALLEL_THRESHOLD", 10**9)  # the same batch through the serial kernels
    serial = _run(task)
    assert np.array_equal(parallel[0], serial[0])
    for p, s in zip(parallel[1:], serial[1:], strict=True):
        for a, b in zip(p, s, strict=True):
            assert np.array_equal(a, b)
    assert sum(step[3].sum() for step in parallel[1:]) == N  # each env truncated once
