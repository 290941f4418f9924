"""The noise-scheduled PD (baselines.scheduled): the noise estimates on synthetic data, the schedule, and what it
does in closed loop (high gain without noise, low gain on the realistic task).

Seeds from 80,000 on (development range, disjoint from the leaderboard's held-out seeds >= 10,000,000).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import trim_mean

from baselines import PDCompensator
from baselines.scheduled import NoiseEstimator, ScheduledPD, robust_std
from quad_env import inertia, so3
from quad_env.evaluation import episode_metrics, rollout
from quad_env.vector_env import QuadSO3TrackVectorEnv

SEED = 80_000
DT = 0.01


def test_robust_std():
    rng = np.random.default_rng(SEED)
    x = 0.3 * rng.standard_normal((4, 20_000))
    np.testing.assert_allclose(robust_std(x), 0.3, rtol=0.03)
    x[:, :2000] = 50.0  # 10% outliers move it by about 14%, not by a factor of 20
    assert np.all(robust_std(x) < 0.36)
    y = np.full((3, 5), np.nan)
    y[1, :3] = [1.0, -3.0, 2.0]
    y[2, :4] = [1.0, -3.0, 2.0, 4.0]
    np.testing.assert_allclose(robust_std(y), [0.0, 2.0 / 0.6744897501960817, 2.5 / 0.6744897501960817])


def synthetic(T, n, sigma_R, sigma_W, rng, bias=True):
    """A rotation at a constant rate about the principal z axis (no torque, no gyroscopic term) measured with
    white noise of the given std per axis (rad, rad/s) and constant biases; returns (zeta, Omega), (T, n, 3)."""
    Omega = np.array([0.0, 0.0, 0.8])
    t = np.arange(T)[:, None, None] * DT
    R = so3.exp(np.broadcast_to(Omega * t, (T, n, 3)))
    b_R, b_W = (0.005, 0.01) if bias else (0.0, 0.0)
    n_R = b_R + sigma_R * rng.standard_normal((T, n, 3))
    n_W = b_W + sigma_W * rng.standard_normal((T, n, 3))
    return so3.log(R @ so3.exp(n_R)), Omega + n_W


def estimate(sigma_R, sigma_W, T=400, n=8, window=200):
    est = NoiseEstimator(inertia.J0, DT, window)
    est.reset(n)
    zeta, Omega = synthetic(T, n, sigma_R, sigma_W, np.random.default_rng(SEED + 1))
    for t in range(T):
        sR, sW = est.update(zeta[t], Omega[t])
        est.record(np.zeros((n, 3)))
    return sR, sW


@pytest.mark.parametrize(
    ("sigma_R", "sigma_W"), [(0.005, 0.02), (0.001, 0.004), (0.02, 0.1), (0.005, 0.0), (0.0, 0.02)]
)
def test_noise_estimates_converge_to_the_true_std(sigma_R, sigma_W):
    sR, sW = estimate(sigma_R, sigma_W)
    # The estimates are unbiased with a relative std of 4.7% (sigma_R) and 5.8% (sigma_W) per env for a window of
    # 200 steps (6.4% and 7.5% for the default 100; measured over 64 envs). Here 8 envs: the mean within 8%, every env
    # within 25%, plus a floor for zero noise (what is left of the rate noise's share of the attitude increments).
    for est, true, floor in ((sR, sigma_R, 5e-3 * sigma_W), (sW, sigma_W, 1e-6)):
        assert abs(est.mean() - true) <= 0.08 * true + floor
        assert np.all(np.abs(est - true) <= 0.25 * true + floor)


def test_noise_free_estimates_are_zero_and_eta_is_high():
    sR, sW = estimate(0.0, 0.0)
    assert np.all(sR < 1e-9) and np.all(sW < 1e-9)
    ctrl = ScheduledPD(inertia.J0)
    np.testing.assert_allclose(ctrl.schedule(sR, sW), ctrl.eta_high, rtol=1e-9)


def test_schedule_moves_eta_down_as_the_noise_grows():
    ctrl = ScheduledPD(inertia.J0, eta_high=24.0, eta_low=8.0, attitude_noise_ref=1e-3, rate_noise_ref=4e-3)
    levels = np.array([0.0, 0.1, 0.3, 1.0, 3.0, 10.0])  # in units of the reference levels
    eta = ctrl.schedule(levels * 1e-3, levels * 4e-3)
    assert eta[0] == 24.0 and np.all(np.diff(eta) < 0) and np.all(eta > 8.0)
    np.testing.assert_allclose(ctrl.schedule(1e-3, 0.0), 16.0)  # halfway at n = 1
    np.testing.assert_allclose(ctrl.schedule(0.0, 4e-3), 16.0)
    assert ctrl.schedule(1.0, 10.0) < 8.001


def test_options():
    with pytest.raises(ValueError, match="eta_low must lie in"):
        ScheduledPD(inertia.J0, eta_high=10.0, eta_low=12.0)
    with pytest.raises(ValueError, match="not eta"):
        ScheduledPD(inertia.J0, eta=10.0)
    with pytest.raises(ValueError, match="rate_noise_ref"):
        ScheduledPD(inertia.J0, rate_noise_ref=0.0)
    with pytest.raises(ValueError, match="noise_window must be at least 3 control steps"):
        ScheduledPD(inertia.J0, noise_window=0.02)
    ctrl = ScheduledPD(inertia.J0, ki=2.0, attitude_filter={})  # PDCompensator's options pass through
    assert ctrl.integral is not None and ctrl.attitude_filter is not None and ctrl.stateful


# -- closed loop ----------------------------------------------------------------------------------------------------


def run(cls, task, seed, n=16, steps=1000, **kwargs):
    env = QuadSO3TrackVectorEnv(num_envs=n, task=task, max_episode_steps=steps)
    ctrl = cls.from_env(env, **kwargs)
    r = rollout(env, ctrl, seed=seed)
    return ctrl, episode_metrics(r)["iae"]


def test_eta_is_high_without_noise_and_low_with_the_realistic_noise():
    ctrl, _ = run(ScheduledPD, "full", SEED + 2, steps=300)  # payloads, inertia errors, no noise
    assert np.all(ctrl.eta_now > ctrl.eta_high - 0.5)  # measured: > 23.9
    ctrl, _ = run(ScheduledPD, "realistic", SEED + 3, steps=300)
    assert np.all(ctrl.eta_now < ctrl.eta_low + 1.0)  # measured: 6.3-6.5
    assert np.all(ctrl.noise.sigma_R > 0.004) and np.all(ctrl.noise.sigma_R < 0.006)  # rad (true 0.005)
    assert np.all(ctrl.noise.sigma_W > 0.015) and np.all(ctrl.noise.sigma_W < 0.025)  # rad/s (true 0.02)


def test_it_behaves_like_the_better_fixed_gain_on_each_task():
    """IQM of the IAE (the leaderboard's statistic) against the PD compensator at its two ends, eta = 24 and
    eta = 6 rad/s (xi = 1). Measured: nominal 3.12e-4 (= eta 24; eta 6: 1.03e-3); realistic with the mixer's yaw
    low-pass off 4.74e-3 (eta 6: 4.64e-3, eta 24: 2.87e-2). With the preset's 2 Hz yaw low-pass the IAE rises
    steeply with the gain near eta = 6 (6.0: 5.36e-3, 6.5: 5.68e-3, 7.0: 6.25e-3: the filter's delay on the
    yaw axis), so the scheduled gain (6.3-6.5 once the noise is estimated, 24 before) scores 6.24e-3: within
    1.2 x of the better fixed gain, a ninth of the worse one (5.33e-2)."""
    unfiltered = {"preset": "realistic", "actuator": {"yaw_cutoff": 0.0}}
    for task, seed, within in (("nominal", SEED + 4, 1.05), (unfiltered, SEED + 5, 1.05), ("realistic", SEED + 5, 1.2)):
        sched, high, low = (
            trim_mean(iae, 0.25)
            for iae in (
                run(ScheduledPD, task, seed)[1],
                run(PDCompensator, task, seed, eta=24.0)[1],
                run(PDCompensator, task, seed, eta=6.0)[1],
            )
        )
        assert sched < within * min(high, low), f"{task}: scheduled {sched:.4g}, eta=24 {high:.4g}, eta=6 {low:.4g}"
        assert sched < 0.5 * max(high, low)  # (far from the worse one)
