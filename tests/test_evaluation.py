"""The evaluator: determinism, metric definitions against metrics.py, aggregation against hand computations."""

import numpy as np
import pytest
from scipy import stats

from baselines.pd_compensator import PDCompensator
from quad_env import metrics, so3
from quad_env.evaluation import CVAR_ALPHA, aggregate, episode_metrics, rollout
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
    assert not m["failed"].any()
    # The recorded error function is eq 69 of the observed reference and the plant's attitude.
    zeta_d = r.observations[1:, :, 6:9].astype(np.float64)
    R = so3.exp(r.observations[1:, :, 0:3].astype(np.float64))
    np.testing.assert_allclose(metrics.error_function(so3.exp(zeta_d), R), e, atol=2e-6)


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
