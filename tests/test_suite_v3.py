"""Suite v2: real sensing and actuation on every ranked task, with levels drawn per episode, and events within the
episode; version 1 stays loadable as the unranked ideal track."""

import numpy as np
import pytest

from quad_env import benchmark
from quad_env.tasks import _bounds, get_task
from quad_env.vector_env import QuadSO3TrackVectorEnv

V2 = benchmark.load_suite("v2")

EVENTS = {
    "pickup": ("payload_time", (2.0, 8.0)),
    "drop": ("payload_time", (2.0, 8.0)),
    "slosh": ("slosh_time", (2.0, 6.0)),
    "rotor_fault": ("rotor_fault_time", (2.0, 8.0)),
    "gust": ("gust_time", (2.0, 8.0)),
}


def test_suites_by_name_and_tracks():
    v1 = benchmark.load_suite("v1")
    assert (v1.version, v1.ranked, V2.version, V2.ranked) == ("1", False, "2", True)
    assert V2.path.endswith("quad_env/benchmark/suites/v2.yaml")
    assert V2.digest() == "8f2fe09712751db9"  # the tasks of v2 as resolved: a change is a new version
    assert v1.digest() == "7eca922c6f2d1e09"  # v1 as before: its results.json files still merge
    last_v1_seed = v1.heldout_seed + 1000 * (len(v1.tasks) - 1) + v1.episodes - 1
    assert V2.heldout_seed > last_v1_seed and V2.heldout_seed >= benchmark.HELDOUT_MIN  # disjoint from every split
    assert [t.name for t in V2.tasks] == [
        "nominal", "payload", "pickup", "drop", "slosh", "rotor_fault", "gust", "torque_limited", "transport",
    ]  # fmt: skip


@pytest.mark.parametrize("spec", V2.tasks, ids=lambda t: t.name)
def test_every_ranked_task_has_real_conditions_drawn_per_episode(spec):
    task = get_task(spec.task)
    assert task.actuator.enabled and task.noise.enabled and task.disturbance.enabled
    for level in (task.noise.attitude_std, task.noise.rate_std, task.actuator.time_constant, task.latency):
        low, high = _bounds(level)
        assert high > low  # a range: each episode its own level
    assert _bounds(task.latency) == (0, 8) and _bounds(task.noise.rate_std) == (0.002, 0.04)


@pytest.mark.parametrize("name", sorted(EVENTS))
def test_event_tasks_have_their_event_in_every_episode(name):
    (spec,) = [t for t in V2.tasks if t.name == name]
    env = QuadSO3TrackVectorEnv(num_envs=16, task=spec.task, max_episode_steps=V2.episode_steps, **spec.env)
    _, info = env.reset(seed=0)
    key, (low, high) = EVENTS[name]
    times = info[key]
    assert np.all((times >= low) & (times <= high + env.core.control_dt)) and np.ptp(times) > 0
    others = [k for k in ("payload_time", "slosh_time", "rotor_fault_time", "gust_time") if k != key]
    for other in others:
        assert np.all(np.isinf(info[other])), other


def test_every_entrant_of_v2_is_shipped():
    """Every entrant's policy imports and every kwargs_file is package data (tuned_v2/ beside the suite), so the
    default leaderboard runs every entrant of the suite."""
    tuned = benchmark.SUITES / "tuned_v2"
    files = {e.kwargs_file for e in V2.entrants if e.kwargs_file}
    assert files == {f"tuned_v2/{p.name}" for p in tuned.glob("*.yaml")} and len(files) == 8
    for e in V2.entrants:
        assert callable(benchmark.resolve(e.policy, e.name))
        assert benchmark.effective_kwargs(e, V2.directory) is not None
    assert {e.name for e in V2.entrants if e.privileged} == {"pd_true_inertia"} and V2.reference == "pd_paper"
