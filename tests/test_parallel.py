"""Batches of at least dynamics.PARALLEL_THRESHOLD envs run the multi-threaded compilation of the same kernels, and
tasks that use no optional model their lean compilation: each must give the results of the single-threaded full
build exactly, autoresets included."""

from __future__ import annotations

import numpy as np
import pytest

from quad_env import dynamics
from quad_env.sim import integrator, step
from quad_env.vector_env import QuadSO3TrackVectorEnv

N = dynamics.PARALLEL_THRESHOLD


def _run(task: str | dict, steps: int = 40, num_envs: int = N) -> list[tuple]:
    env = QuadSO3TrackVectorEnv(num_envs=num_envs, task=task, max_episode_steps=25)
    out = [env.reset(seed=7)[0]]
    actions = np.random.default_rng(3).uniform(-0.3, 0.3, size=(steps, num_envs, 3)).astype(np.float32)
    for a in actions:  # every episode truncates at 25 steps: the batch resets in the middle
        obs, reward, terminated, truncated, info = env.step(a)
        out.append((obs, reward, terminated, truncated, info["torque"], info["error_function"]))
    return out


@pytest.mark.parametrize("task", ["full", "realistic"])
def test_parallel_kernels_equal_serial(task, monkeypatch):
    parallel = _run(task)
    for module in (step, integrator):  # the same batch through the serial kernels
        monkeypatch.setattr(module, "PARALLEL_THRESHOLD", 10**9)
    serial = _run(task)
    _assert_equal(parallel, serial)
    assert sum(step[3].sum() for step in parallel[1:]) == N  # each env truncated once


def _assert_equal(run: list[tuple], other: list[tuple]) -> None:
    assert np.array_equal(run[0], other[0])
    for p, s in zip(run[1:], other[1:], strict=True):
        for a, b in zip(p, s, strict=True):
            assert np.array_equal(a, b)


@pytest.mark.parametrize("num_envs", [5, N])
@pytest.mark.parametrize("task", ["full", "liquid"])
def test_lean_kernels_equal_the_full_build(task, num_envs, monkeypatch):
    assert QuadSO3TrackVectorEnv(num_envs=2, task=task).core._lean
    lean = _run(task, num_envs=num_envs)
    monkeypatch.setattr(step, "_CONTROL", (step._CONTROL[0],) * 2)  # the same task through the full build
    monkeypatch.setattr(step, "_EVALUATE", (step._EVALUATE[0],) * 2)
    _assert_equal(lean, _run(task, num_envs=num_envs))


@pytest.mark.parametrize(
    ("task", "kwargs"),
    [
        ({"preset": "full", "latency": 2}, {}),
        ({"preset": "full", "actuator": {"enabled": True}}, {}),
        ({"preset": "full", "disturbance": {"constant": (0.0, 0.02)}}, {}),
        ({"preset": "full", "noise": {"rate_std": 0.01}}, {}),
        ("full", {"privileged": True}),
        ("realistic", {}),
    ],
)
def test_any_optional_model_runs_the_full_build(task, kwargs):
    assert not QuadSO3TrackVectorEnv(num_envs=2, task=task, **kwargs).core._lean
