"""Suite v3: real sensing and actuation on every ranked task, with levels drawn per episode, and events within the
episode, and the oracle's row; version 2 (the same tasks on other seeds) and version 1 (the ideal track) stay
loadable, unranked."""

import numpy as np
import pytest

from quad_env import benchmark
from quad_env.tasks import _bounds, get_task
from quad_env.vector_env import QuadSO3TrackVectorEnv

V2 = benchmark.load_suite("v2")
V3 = benchmark.load_suite("v3")

EVENTS = {
    "pickup": ("payload_time", (2.0, 8.0)),
    "drop": ("payload_time", (2.0, 8.0)),
    "slosh": ("slosh_time", (2.0, 6.0)),
    "rotor_fault": ("rotor_fault_time", (2.0, 8.0)),
    "gust": ("gust_time", (2.0, 8.0)),
}


def test_suites_by_name_and_tracks():
    v1 = benchmark.load_suite("v1")
    assert benchmark.DEFAULT_SUITE == benchmark.SUITES / "v3.yaml"
    assert [(s.version, s.ranked) for s in (v1, V2, V3)] == [("1", False), ("2", False), ("3", True)]
    assert V3.path.endswith("quad_env/benchmark/suites/v3.yaml")
    assert V3.digest() == "40626d330df7a8e2"  # the tasks of v3 as resolved: a change is a new version
    assert V2.digest() == "41f7ff74d1723373"
    assert v1.digest() == "002235efbbeae4fe"  # v1 as resolved (its tasks with rotors have the yaw low-pass)
    last_v1_seed = v1.heldout_seed + 1000 * (len(v1.tasks) - 1) + v1.episodes - 1
    last_v2_seed = V2.heldout_seed + 1000 * (len(V2.tasks) - 1) + V2.episodes - 1
    assert V2.heldout_seed > last_v1_seed and V2.heldout_seed >= benchmark.HELDOUT_MIN  # disjoint from every split
    assert V3.heldout_seed == 30_000_000 > last_v2_seed
    assert [t.name for t in V3.tasks] == [
        "nominal", "payload", "pickup", "drop", "slosh", "rotor_fault", "gust", "torque_limited", "transport",
    ]  # fmt: skip
    assert [(t.name, t.task, t.env) for t in V3.tasks] == [(t.name, t.task, t.env) for t in V2.tasks]


@pytest.mark.parametrize("spec", V3.tasks, ids=lambda t: t.name)
def test_every_ranked_task_has_real_conditions_drawn_per_episode(spec):
    task = get_task(spec.task)
    assert task.actuator.enabled and task.noise.enabled and task.disturbance.enabled
    for level in (task.noise.attitude_std, task.noise.rate_std, task.actuator.time_constant, task.latency):
        low, high = _bounds(level)
        assert high > low  # a range: each episode its own level
    assert _bounds(task.latency) == (0, 8) and _bounds(task.noise.rate_std) == (0.002, 0.04)


@pytest.mark.parametrize("name", sorted(EVENTS))
def test_event_tasks_have_their_event_in_every_episode(name):
    (spec,) = [t for t in V3.tasks if t.name == name]
    env = QuadSO3TrackVectorEnv(num_envs=16, task=spec.task, max_episode_steps=V3.episode_steps, **spec.env)
    _, info = env.reset(seed=0)
    key, (low, high) = EVENTS[name]
    times = info[key]
    assert np.all((times >= low) & (times <= high + env.core.control_dt)) and np.ptp(times) > 0
    others = [k for k in ("payload_time", "slosh_time", "rotor_fault_time", "gust_time") if k != key]
    for other in others:
        assert np.all(np.isinf(info[other])), other


@pytest.mark.parametrize(("suite", "tuned", "count"), [(V3, "tuned_v3", 11), (V2, "tuned_v2", 8)], ids=["v3", "v2"])
def test_every_entrant_is_shipped(suite, tuned, count):
    """Every entrant's policy imports and every kwargs_file is package data (the suite's tuned directory), so the
    default leaderboard runs every entrant of the suite."""
    files = {e.kwargs_file for e in suite.entrants if e.kwargs_file}
    assert files == {f"{tuned}/{p.name}" for p in (benchmark.SUITES / tuned).glob("*.yaml")} and len(files) == count
    for e in suite.entrants:
        assert callable(benchmark.resolve(e.policy, e.name))
        assert benchmark.effective_kwargs(e, suite.directory) is not None
    v3_privileged = {
        "pd_true_inertia",
        "mpc_true_inertia",
        "mpc_true_plant",
        "indi_true_inertia",
        "indi_true_effectiveness",
    }
    privileged = v3_privileged if suite is V3 else {"pd_true_inertia"}
    assert {e.name for e in suite.entrants if e.privileged} == privileged and suite.reference == "pd_paper"


def test_the_tuned_files_of_v3_are_v3s_with_their_command():
    """Each tuned file of v3 was tuned on v3's tasks (its digest) and the tuning seeds, and says how to regenerate
    it; the bounds of the integral and observer entrants were searched per axis group."""
    from baselines.tune import TUNING_SEEDS, read_metadata

    for e in V3.entrants:
        if e.kwargs_file is None:
            continue
        meta = read_metadata(V3.directory / e.kwargs_file)
        assert meta["suite"]["digest"] == V3.digest(), e.name
        assert meta["kwargs_file_of"] == e.name or e.privileged, e.name  # (a privileged twin shares its file)
        assert meta["command"].startswith("python -m baselines.tune --suite v3"), e.name
        assert all(lo in TUNING_SEEDS and hi in TUNING_SEEDS for lo, hi in meta["seeds"].values()), e.name
        if "integral" in e.name or "observer" in e.name:
            kind = "integral_bound" if "integral" in e.name else "observer_bound"
            assert {f"{kind}_roll_pitch", f"{kind}_yaw"} <= set(meta["gains_tuned"]), e.name


def test_the_shipped_oracle_is_v3s():
    """The oracle's data is keyed by the suite's digest and its family's: recompute it (python -m
    quad_env.benchmark.oracle --suite v3) when either changes. Every episode's record is one of the family's."""
    from quad_env.benchmark import oracle

    data = oracle.load(oracle.data_path(V3))
    assert oracle.problem(V3, data) is None
    assert data["oracle"]["settings"] == V3.oracle.settings == 126
    for t in V3.tasks:
        res = data["tasks"][t.name]
        assert res["seed"] == V3.task_seed(t) and len(res["setting"]) == V3.episodes
        assert all(0 <= k < V3.oracle.settings for k in res["setting"])
        ep = {m: np.asarray(v) for m, v in res["episodes"].items()}
        np.testing.assert_allclose(ep["iae"], ep["iae_transient"] + ep["iae_tracking"], rtol=1e-12)
