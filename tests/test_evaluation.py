"""The evaluator: determinism, metric definitions against metrics.py, aggregation against hand computations."""

from dataclasses import replace

import numpy as np
import pytest
from scipy import stats

from baselines.base import ControllerBlocks
from baselines.pd_compensator import PDCompensator
from quad_env import metrics, so3
from quad_env.evaluation import (
    CVAR_ALPHA,
    EVENTS,
    Rollout,
    action_rate,
    aggregate,
    episode_metrics,
    rollout,
    rollouts,
    transient_steps,
)
from quad_env.vector_env import QuadSO3TrackVectorEnv


@pytest.fixture(scope="module")
def pd_rollout():
    env = QuadSO3TrackVectorEnv(num_envs=6, task="payload", max_episode_steps=300)
    return rollout(env, PDCompensator.from_env(env), seed=100), env


def test_rollout_is_deterministic(pd_rollout):
    first, env = pd_rollout
    again = rollout(env, PDCompensator.from_env(env), seed=100)
    np.testing.assert_array_equal(first.error_function, again.error_function)
    np.testing.assert_array_equal(first.torque, again.torque)


def test_rollouts_in_lockstep_equal_one_rollout_per_env():
    """Two tasks' batches under one policy over all their rows: each env's rollout is its own rollout's."""
    envs = [QuadSO3TrackVectorEnv(num_envs=3, task="realistic", max_episode_steps=200),
            QuadSO3TrackVectorEnv(num_envs=2, task="liquid", max_episode_steps=200)]  # fmt: skip
    alone = [rollout(env, PDCompensator.from_env(env), seed=seed) for env, seed in zip(envs, (7, 70), strict=True)]
    policy = ControllerBlocks([PDCompensator.from_env(env) for env in envs], [3, 2])
    together = rollouts(envs, policy, seeds=[7, 70])
    for a, b in zip(alone, together, strict=True):
        for name in ("time", "error_function", "torque", "action", "reward", "alive", "terminated", "observations"):
            np.testing.assert_array_equal(getattr(b, name), getattr(a, name), err_msg=name)
        assert b.dt == a.dt and b.events.keys() == a.events.keys()
        for name in a.events:
            np.testing.assert_array_equal(b.events[name], a.events[name])
    assert together[1].events["slosh_time"].shape == (2,)
    with pytest.raises(ValueError, match=r"seeds must have one entry per env \(2\), got 1"):
        rollouts(envs, policy, seeds=[7])
    envs[1].core.max_episode_steps = 100
    with pytest.raises(ValueError, match="num_steps must be given .* different ones"):
        rollouts(envs, policy, seeds=[7, 70])
    assert rollouts(envs, policy, seeds=[7, 70], num_steps=5)[1].error_function.shape == (5, 2)


def test_metrics_follow_their_definitions(pd_rollout):
    r, env = pd_rollout
    m = episode_metrics(r)
    e = r.error_function
    np.testing.assert_array_equal(m["iae"], metrics.iae(e, r.dt, axis=0))  # the same function, bitwise
    np.testing.assert_allclose(m["iae_transient"] + m["iae_tracking"], m["iae"], rtol=1e-12)
    np.testing.assert_allclose(m["iae_transient"], metrics.iae(e[:100], r.dt, axis=0))  # first second: 100 steps
    np.testing.assert_allclose(m["max_error"], e.max(axis=0))
    np.testing.assert_allclose(m["final_error"], e[-100:].mean(axis=0))
    np.testing.assert_allclose(m["rms_angle_deg"], np.degrees(np.sqrt((r.geodesic_angle**2).mean(axis=0))))
    np.testing.assert_allclose(m["rms_torque"], np.sqrt((np.linalg.norm(r.torque, axis=-1) ** 2).mean(axis=0)))
    np.testing.assert_allclose(m["action_rate"], np.abs(np.diff(r.action, axis=0)).mean(axis=(0, 2)))
    assert not m["failed"].any()
    # The recorded error function is eq 69 of the observed reference and the plant's attitude.
    zeta_d = r.observations[1:, :, 6:9].astype(np.float64)
    R = so3.exp(r.observations[1:, :, 0:3].astype(np.float64))
    np.testing.assert_allclose(metrics.error_function(so3.exp(zeta_d), R), e, atol=2e-6)


def test_action_rate_is_the_mean_change_per_step():
    action = np.zeros((4, 2, 3))
    action[:, 0] = [[0, 0, 0], [0.3, 0, 0], [0.3, -0.3, 0.6], [0, 0, 0]]  # changes 0.1, 0.3, 0.4 per axis mean
    action[:, 1] = [[0.5, 0.5, 0.5]] * 4
    alive = np.ones((4, 2), bool)
    np.testing.assert_allclose(action_rate(action, alive), [(0.1 + 0.3 + 0.4) / 3, 0.0])
    alive[3, 0] = False  # the episode ended after 3 steps: its changes are 0.1 and 0.3
    np.testing.assert_allclose(action_rate(action, alive), [0.2, 0.0])
    np.testing.assert_array_equal(action_rate(action[:1], alive[:1]), [0.0, 0.0])


def test_a_failed_episode_counts_the_maximum_error_after_it_ends():
    env = QuadSO3TrackVectorEnv(num_envs=2, task="sim1_nominal", max_episode_steps=200, max_error_angle=0.3)
    r = rollout(env, lambda obs: np.ones((obs.shape[0], 3)), seed=0)  # full torque: both fail
    m = episode_metrics(r)
    assert r.terminated.all()
    steps_alive = r.alive.sum(axis=0)
    assert np.all(steps_alive < 200)
    expected = (r.error_function * r.alive).sum(axis=0) * r.dt + 2.0 * (200 - steps_alive) * r.dt
    np.testing.assert_allclose(m["iae"], expected)
    np.testing.assert_array_equal(m["failed"], 1.0)


def test_aggregate_against_hand_computed_values():
    iae = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 100.0])
    agg = aggregate({"iae": iae, "failed": np.array([0, 0, 0, 0, 0, 0, 0, 1.0])}, seed=3)
    assert agg["episodes"] == 8
    assert agg["iae_mean"] == pytest.approx(128 / 8)
    assert agg["iae_iqm"] == pytest.approx(np.mean([3.0, 4.0, 5.0, 6.0]))  # middle half of 8 values
    assert agg["iae_cvar"] == pytest.approx(np.mean([5.0, 6.0, 7.0, 100.0]))  # worst half
    assert CVAR_ALPHA == 0.5
    assert agg["failure_rate"] == pytest.approx(1 / 8)
    lo, hi = agg["iae_iqm_ci"]
    assert lo <= agg["iae_iqm"] <= hi and hi < 100.0  # the outlier barely moves the IQM
    assert agg["iae_mean_ci"][1] > agg["iae_iqm_ci"][1]
    assert aggregate({"iae": iae, "failed": np.zeros(8)}, seed=3)["iae_iqm_ci"] == (lo, hi)  # deterministic
    assert stats.trim_mean(iae, 0.25) == pytest.approx(agg["iae_iqm"])


# -- transient windows after in-episode events ------------------------------------------------------------------


def _hand_rollout(events, steps=10, n=3, dt=0.1):
    """A Rollout of fixed arrays: step k (0-based) of episode i has e = (k + 1) * 10^-i, ends at t = (k + 1) dt."""
    e = np.arange(1, steps + 1)[:, None] * 10.0 ** -np.arange(n)[None, :]
    zeros, zeros3 = np.zeros((steps, n)), np.zeros((steps, n, 3))
    return Rollout(
        time=np.arange(1, steps + 1) * dt, error_function=e, geodesic_angle=zeros, rate_error=zeros, torque=zeros3,
        action=zeros3, actuator_saturated=zeros.astype(bool), reward=zeros, alive=np.ones((steps, n), dtype=bool),
        terminated=np.zeros(n, dtype=bool), observations=np.zeros((steps + 1, n, 4)), dt=dt, events=events,
    )  # fmt: skip


def test_the_transient_windows_follow_each_event():
    """transient 0.2 s: steps ending at 0.1 and 0.2 s, then (t_e, t_e + 0.2] after each finite event time."""
    events = {
        "gust_time": np.array([0.5, np.inf, 0.0]),  # episode 0: 0.6, 0.7
        "payload_time": np.array([0.6, np.inf, np.inf]),  # episode 0: 0.7 (again), 0.8
        "rotor_fault_time": np.array([np.inf, 0.85, np.nan]),  # episode 1: 0.9, 1.0 (NaN: none)
        "slosh_time": np.array([np.inf, np.inf, 0.0]),  # from the start: nothing new (nor the gust at 0)
    }
    r = _hand_rollout(events)
    windows = {0: [0, 1, 5, 6, 7], 1: [0, 1, 8, 9], 2: [0, 1]}  # 0-based steps
    expected = np.zeros((10, 3), dtype=bool)
    for i, steps in windows.items():
        expected[steps, i] = True
    np.testing.assert_array_equal(transient_steps(r, 0.2), expected)
    m = episode_metrics(r, transient=0.2)
    e = r.error_function
    for i, steps in windows.items():
        rest = [k for k in range(10) if k not in steps]
        assert m["iae_transient"][i] == pytest.approx(e[steps, i].sum() * 0.1, rel=1e-14)
        assert m["iae_tracking"][i] == pytest.approx(e[rest, i].sum() * 0.1, rel=1e-14)
    np.testing.assert_allclose(m["iae_transient"] + m["iae_tracking"], m["iae"], rtol=1e-14)
    # by hand, e = (k + 1) 10^-i: episode 0 (1 + 2 + 6 + 7 + 8) 0.1, episode 1 (1 + 2 + 9 + 10) 0.01, episode 2 0.003
    np.testing.assert_allclose(m["iae_transient"], [2.4, 0.22, 0.003], rtol=1e-13)


def test_no_events_leave_the_start_only_and_bad_events_are_refused():
    plain = episode_metrics(_hand_rollout({}), transient=0.2)
    none = episode_metrics(_hand_rollout({"gust_time": np.full(3, np.inf)}), transient=0.2)
    np.testing.assert_array_equal(plain["iae_transient"], none["iae_transient"])
    np.testing.assert_allclose(plain["iae_transient"], 0.3 * 10.0 ** -np.arange(3), rtol=1e-13)  # (1 + 2) 0.1
    with pytest.raises(ValueError, match=r"events\['gust_time'\] must have one time per episode, shape \(3,\)"):
        episode_metrics(_hand_rollout({"gust_time": np.zeros(2)}), transient=0.2)


def test_a_gust_puts_the_second_after_it_into_the_transient():
    task = {"preset": "nominal", "disturbance": {"gust_magnitude": [0.1, 0.1], "gust_time": [3.0, 3.0]}}
    env = QuadSO3TrackVectorEnv(num_envs=3, task=task, max_episode_steps=500)
    r = rollout(env, PDCompensator.from_env(env), seed=7)
    assert set(r.events) == set(EVENTS)
    np.testing.assert_array_equal(r.events["gust_time"], [3.0, 3.0, 3.0])
    assert np.all(np.isinf(r.events["rotor_fault_time"]))
    m = episode_metrics(r, transient=1.0)
    window = (r.time <= 1.0 + 1e-9) | ((r.time > 3.0 + 1e-9) & (r.time <= 4.0 + 1e-9))
    assert window.sum() == 200  # steps 1-100 and 301-400 (dt = 10 ms)
    e = r.error_function
    np.testing.assert_allclose(m["iae_transient"], metrics.iae(e[window], r.dt, axis=0), rtol=1e-12)
    np.testing.assert_allclose(m["iae_tracking"], metrics.iae(e[~window], r.dt, axis=0), rtol=1e-12)
    after, before = e[(r.time > 3.0) & (r.time <= 3.5)], e[(r.time > 2.5) & (r.time <= 3.0)]
    assert np.all(after.mean(axis=0) > before.mean(axis=0))  # the gust does disturb: it is a transient
    plain = episode_metrics(replace(r, events={}), transient=1.0)  # the start only, as before the events counted
    np.testing.assert_allclose(plain["iae_transient"], metrics.iae(e[:100], r.dt, axis=0), rtol=1e-12)
    assert np.all(m["iae_transient"] > plain["iae_transient"])


class _Rows:
    """A policy with ``predict`` that returns what it is given, whatever the batch."""

    def __init__(self, action):
        self.action = action

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return self.action, state


@pytest.mark.parametrize(
    ("action", "got"),
    [
        (np.zeros((7, 3)), r"must have shape \(2, 3\) \(one row per env\), got \(7, 3\)"),  # 5 rows too many
        (np.zeros((1, 3)), r"must have shape \(2, 3\) \(one row per env\), got \(1, 3\)"),
        (np.zeros(6), r"must have shape \(2, 3\) \(one row per env\), got \(6,\)"),
        (np.zeros((3, 2)), r"must have shape \(2, 3\) \(one row per env\), got \(3, 2\)"),
        (np.zeros((2, 3, 1)), r"must have shape \(2, 3\) \(one row per env\), got \(2, 3, 1\)"),
        (None, r"must have shape \(2, 3\) \(one row per env\), got \(\)"),
        ([[0.0, 0.0, 0.0], [0.0, 0.0]], r"must be numbers of shape \(2, 3\) \(one row per env\), got a ragged list"),
        ("up", r"must be numbers of shape \(2, 3\) \(one row per env\), got a str"),
    ],
)
def test_the_action_shape_is_checked_before_the_envs_take_their_rows(action, got):
    env = QuadSO3TrackVectorEnv(num_envs=2, task="nominal", max_episode_steps=5)
    for policy in (lambda obs: action, _Rows(action)):
        with pytest.raises(ValueError, match=r"^the policy's action " + got):
            rollout(env, policy, seed=0)


def test_lockstep_rollouts_check_the_action_of_all_their_rows():
    envs = [QuadSO3TrackVectorEnv(num_envs=n, task="nominal", max_episode_steps=5) for n in (2, 3)]
    with pytest.raises(ValueError, match=r"must have shape \(5, 3\) \(one row per env\), got \(10, 3\)"):
        rollouts(envs, lambda obs: np.zeros((10, 3)), [0, 100])
    with pytest.raises(ValueError, match=r"must have shape \(5, 3\) \(one row per env\), got \(2, 3\)"):
        rollouts(envs, lambda obs: np.zeros((2, 3)), [0, 100])  # (the first env's rows only)
