"""The attitude filter option (baselines.filters): options, exactness without noise, noise reduction on the
realistic task, the rate filters' steady-state behaviour, branch of zeta, per-env state and resets.

Seeds from 60,000 on (development range, disjoint from the leaderboard's held-out seeds >= 10,000,000).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import solve_discrete_lyapunov

from baselines import AdaptiveGeometric, EulerPD, GeometricLee, PDCompensator
from baselines.filters import AttitudeFilter
from quad_env import inertia, so3
from quad_env.core import OBS_LAYOUT
from quad_env.vector_env import QuadSO3TrackVectorEnv

SEED = 60_000
DT = 0.01
ZETA, OMEGA, ZETA_D, OMEGA_D = (OBS_LAYOUT[k] for k in ("zeta", "Omega", "zeta_d", "Omega_d"))
LAWS = [PDCompensator, GeometricLee, EulerPD]  # stateless laws: the same instance can be evaluated twice
J_ISO = 0.1 * np.eye(3)  # kg m^2: no gyroscopic torque at any rate, for the synthetic runs


def synthetic_obs(zeta, Omega, zeta_d=None):
    """Observations (N, 15) with the given attitude and rate and a reference at rest (or at zeta_d)."""
    zeta = np.atleast_2d(zeta)
    obs = np.zeros((zeta.shape[0], 15))
    obs[:, ZETA], obs[:, OMEGA] = zeta, np.atleast_2d(Omega)
    if zeta_d is not None:
        obs[:, ZETA_D] = zeta_d
    return obs


# -- options -----------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"kind": "kalman"}, "attitude_filter.kind"),
        ({"attitude_cuttoff": 5.0}, "unknown key attitude_filter.attitude_cuttoff"),
        ({"attitude_cutoff": 0.0}, r"attitude_filter.attitude_cutoff must lie in \(0, 10000\] rad/s"),
        ({"attitude_cutoff": -1.0}, "attitude_filter.attitude_cutoff"),
        ({"rate_cutoff": 2e4}, r"attitude_filter.rate_cutoff must lie in \(0, 10000\] rad/s"),
        ({"rate_cutoff": np.inf}, "attitude_filter.rate_cutoff"),
        ({"rate_cutoff": "fast"}, "attitude_filter.rate_cutoff must be a number"),
        ({"rate_filter": "kalman"}, "attitude_filter.rate_filter must be one of"),
        ("complementary", "attitude_filter must be None or a mapping"),
    ],
)
@pytest.mark.parametrize("cls", [*LAWS, AdaptiveGeometric])
def test_bad_options_raise_naming_the_field(cls, options, match):
    with pytest.raises(ValueError, match=match):
        cls(inertia.J0, attitude_filter=options)


def test_options_defaults_and_off():
    ctrl = PDCompensator(inertia.J0, attitude_filter={})
    assert ctrl.attitude_filter.options == AttitudeFilter.DEFAULTS
    assert ctrl.stateful
    assert PDCompensator(inertia.J0).attitude_filter is None
    assert not PDCompensator(inertia.J0).stateful
    f = PDCompensator(inertia.J0, dt=DT, attitude_filter={"attitude_cutoff": 5.0, "rate_cutoff": 20.0}).attitude_filter
    np.testing.assert_allclose(f.k_R, 1 - np.exp(-5.0 * DT))
    theta = np.exp(-20.0 * DT)
    np.testing.assert_allclose((f.alpha, f.beta), (1 - theta**2, (1 - theta) ** 2))


# -- exactness without noise -------------------------------------------------------------------------------------


def closed_loop(cls, task, n, steps, seed, options, **env_kwargs):
    """Run ``cls`` with the filter in closed loop; per step the raw observation, the filtered one, the truth."""
    env = QuadSO3TrackVectorEnv(num_envs=n, task=task, **env_kwargs)
    ctrl = cls.from_env(env, attitude_filter=options)
    obs, _ = env.reset(seed=seed)
    raw, filtered, R_true, W_true, R_hat = [], [], [], [], []
    for _ in range(steps):
        R_true.append(env.core.R.copy())
        W_true.append(env.core.Omega.copy())
        action, _ = ctrl.predict(obs)
        raw.append(obs.astype(np.float64))
        f = ctrl.attitude_filter
        R_hat.append(f.R_hat.copy())
        out = obs.astype(np.float64).copy()
        out[:, ZETA], out[:, OMEGA] = so3.log(f.R_hat, near=out[:, ZETA_D]), f.Omega_hat
        filtered.append(out)
        obs, _, terminated, _, _ = env.step(action)
        assert not terminated.any()
    return env, ctrl, *(np.array(x) for x in (raw, filtered, R_true, W_true, R_hat))


@pytest.mark.parametrize("rate_filter", ["alpha_beta", "model"])
@pytest.mark.parametrize("cls", LAWS)
def test_without_noise_the_filtered_output_equals_the_unfiltered(cls, rate_filter):
    """Nominal task (J = J0, no actuator model, no latency, no noise): the model-based filters' estimates equal the
    measurements up to the discretization within a step and the float32 observation, and so do the torques.

    Measured (4 envs, 3 s): after the first second |zeta_hat - zeta| <= 6.6e-7 rad, |Omega_hat - Omega| <= 6.4e-8
    rad/s (alpha_beta; 8.0e-7 model), |tau_hat - tau| <= 7.1e-6 N m of torques up to 0.22 N m; during the first
    second (saturated recovery from the initial error, accelerations up to 25 rad/s^2) up to 1.8e-4 N m."""
    env, ctrl, raw, filtered, *_ = closed_loop(cls, "nominal", 4, 300, SEED, {"rate_filter": rate_filter})
    law = cls.from_env(env)  # the same law without the filter
    zeta_err = np.abs(filtered[..., ZETA] - raw[..., ZETA]).max(axis=(1, 2))
    rate_err = np.abs(filtered[..., OMEGA] - raw[..., OMEGA]).max(axis=(1, 2))
    tau_err = np.array([np.abs(law.torque(f) - law.torque(r)).max() for f, r in zip(filtered, raw, strict=True)])
    settled = slice(100, None)  # after 1 s
    assert zeta_err[settled].max() < 1.5e-6  # rad
    assert rate_err[settled].max() < 2e-6  # rad/s
    assert tau_err[settled].max() < 1.5e-5  # N m
    assert tau_err.max() < 4e-4


def test_gain_one_passes_the_measurement_through():
    env, ctrl, raw, filtered, *_ = closed_loop(
        PDCompensator, "realistic", 4, 100, SEED + 1, {"attitude_cutoff": 1e4, "rate_cutoff": 1e4}
    )
    assert ctrl.attitude_filter.k_R == 1.0 and ctrl.attitude_filter.alpha == 1.0
    np.testing.assert_allclose(filtered[..., ZETA], raw[..., ZETA], rtol=0, atol=1e-12)
    np.testing.assert_allclose(filtered[..., OMEGA], raw[..., OMEGA], rtol=0, atol=1e-12)


# -- noise reduction ---------------------------------------------------------------------------------------------


def test_realistic_noise_is_reduced():
    """Realistic task (bias + white noise, rotor lag, latency, disturbances, unknown payload): the filtered attitude
    and rate are closer to the plant's than the measurement (the biases remain: the filter cannot see them)."""
    _, _, raw, filtered, R_true, W_true, R_hat = closed_loop(PDCompensator, "realistic", 16, 500, SEED + 2, {})
    k = 20  # after the first 0.2 s (the filter starts from the first measurement)
    RT = np.swapaxes(R_true[k:], -1, -2)
    att_raw = so3.angle(RT @ so3.exp(raw[k:, :, ZETA]))
    att_hat = so3.angle(RT @ R_hat[k:])
    rate_raw = np.linalg.norm(raw[k:, :, OMEGA] - W_true[k:], axis=-1)
    rate_hat = np.linalg.norm(filtered[k:, :, OMEGA] - W_true[k:], axis=-1)
    rms = lambda x: float(np.sqrt(np.mean(x**2)))  # noqa: E731
    # measured (default options): attitude 9.96 -> 5.24 mrad rms, rate 0.0360 -> 0.0241 rad/s rms
    assert rms(att_hat) < 0.7 * rms(att_raw)
    assert rms(rate_hat) < 0.8 * rms(rate_raw)


# -- the rate filters on synthetic data --------------------------------------------------------------------------


def run_filter(f, zeta, Omega, zeta_d=None, tau=None):
    """Feed observations (T, N, 3) to filter ``f`` (torque ``tau`` (T, N, 3) recorded after each, default 0);
    returns the estimates ``(zeta_hat, Omega_hat)``, each (T, N, 3)."""
    T, n = zeta.shape[:2]
    f.reset(n)
    zh, wh = [], []
    for t in range(T):
        out = f.update(synthetic_obs(zeta[t], Omega[t], None if zeta_d is None else zeta_d[t]))
        f.record(np.zeros((n, 3)) if tau is None else tau[t])
        zh.append(out[:, ZETA])
        wh.append(out[:, OMEGA])
    return np.array(zh), np.array(wh)


def test_rate_filters_on_a_constant_unmodelled_acceleration():
    """A rate ramp the model does not explain (no torque recorded): the alpha-beta filter's steady error is zero
    (its a_hat takes up the acceleration), the model filter's and the low-pass's is ``a dt (1 - k) / k``."""
    T, a = 400, np.array([0.5, -0.3, 0.2])  # rad/s^2
    t = np.arange(T)[:, None, None] * DT
    Omega = np.broadcast_to(a * t, (T, 1, 3)).copy()
    zeta = np.zeros((T, 1, 3))  # the attitude is not what matters here (k_R = 1 passes it through)
    for rate_filter in ("alpha_beta", "model", "lowpass"):
        f = AttitudeFilter(J_ISO, DT, attitude_cutoff=1e4, rate_cutoff=20.0, rate_filter=rate_filter)
        _, W = run_filter(f, zeta, Omega)
        err = Omega[-1, 0] - W[-1, 0]
        expected = 0.0 if rate_filter == "alpha_beta" else a * DT * (1 - f.k_W) / f.k_W
        np.testing.assert_allclose(err, expected, rtol=1e-6, atol=1e-9)


def test_alpha_beta_variance_reduction_on_white_rate_noise():
    """White rate noise about a constant rate: the variance of the estimate is the steady state of the filter's
    error dynamics, x_k = A x_k-1 + b n_k (x = (rate error, acceleration error)), from the Lyapunov equation."""
    rng = np.random.default_rng(SEED + 3)
    T, n, sigma = 3000, 8, 0.02
    noise = sigma * rng.standard_normal((T, n, 3))
    Omega = np.array([0.3, -0.2, 0.7]) + noise
    f = AttitudeFilter(J_ISO, DT, attitude_cutoff=10.0, rate_cutoff=30.0, rate_filter="alpha_beta")
    _, W = run_filter(f, np.zeros((T, n, 3)), Omega)  # (attitude: zeros; only the rate is checked)
    alpha, beta = f.alpha, f.beta
    # e = W_hat - Omega, u = a_hat (rad/s^2): e_k = (1 - alpha)(e_k-1 + dt u_k-1) + alpha n_k,
    # u_k = u_k-1 - (beta / dt)(e_k-1 + dt u_k-1) + (beta / dt) n_k
    A = np.array([[1 - alpha, (1 - alpha) * DT], [-beta / DT, 1 - beta]])
    b = np.array([alpha, beta / DT])
    P = solve_discrete_lyapunov(A, np.outer(b, b) * sigma**2)
    measured = np.mean((W[200:] - np.array([0.3, -0.2, 0.7])) ** 2)
    np.testing.assert_allclose(measured, P[0, 0], rtol=0.06)
    assert P[0, 0] < 0.4 * sigma**2  # 30 rad/s at 10 ms: variance 0.33 of the measurement's


# -- branch of zeta, state, resets -------------------------------------------------------------------------------


def test_filtered_zeta_is_on_the_branch_nearest_zeta_d():
    """A reference beyond pi (|zeta_d| up to 4 rad): the filtered zeta stays next to zeta_d like the env's own."""
    T = 50
    axis = np.array([0.6, 0.0, 0.8])
    angle = np.linspace(2.9, 3.5, T)  # passes pi: the principal value jumps, the branch near zeta_d does not
    zeta_d = (angle[:, None] * axis)[:, None, :]
    zeta_true = so3.log(so3.exp(zeta_d) @ so3.exp(np.array([0.02, -0.01, 0.03])), near=zeta_d)
    Omega = np.broadcast_to(axis * (angle[1] - angle[0]) / DT, (T, 1, 3))
    f = AttitudeFilter(J_ISO, DT, rate_filter="lowpass")
    zeta_hat, _ = run_filter(f, zeta_true, Omega, zeta_d)
    assert np.all(np.linalg.norm(zeta_hat - zeta_d, axis=-1) < 0.1)
    np.testing.assert_allclose(zeta_hat, so3.log(so3.exp(zeta_hat), near=zeta_d), atol=1e-12)


def recorded(task, n, steps, seed):
    env = QuadSO3TrackVectorEnv(num_envs=n, task=task)
    obs, _ = env.reset(seed=seed)
    out, ctrl = [obs], PDCompensator.from_env(env)
    for _ in range(steps):
        obs, *_ = env.step(ctrl(obs))
        out.append(obs)
    return np.array(out), env


def test_batched_equals_row_by_row():
    obs, env = recorded("realistic", 4, 60, SEED + 4)
    batch = GeometricLee.from_env(env, attitude_filter={})
    rows = [GeometricLee.from_env(env, attitude_filter={}) for _ in range(4)]
    for t in range(obs.shape[0]):
        a = batch(obs[t])
        for i, r in enumerate(rows):
            np.testing.assert_allclose(r(obs[t, i : i + 1])[0], a[i], rtol=0, atol=1e-6)


def test_reset_envs_restarts_the_masked_rows_only():
    obs, env = recorded("realistic", 4, 80, SEED + 5)
    ctrl, reference = (PDCompensator.from_env(env, attitude_filter={}) for _ in range(2))
    for t in range(40):
        ctrl.predict(obs[t])
        reference.predict(obs[t])
    mask = np.array([True, False, False, True])
    ctrl.predict(obs[40], episode_start=mask)  # the masked rows' state starts from this observation
    reference.predict(obs[40])
    f = ctrl.attitude_filter
    np.testing.assert_allclose(f.R_hat[mask], so3.exp(obs[40][mask][:, ZETA].astype(np.float64)), atol=1e-15)
    np.testing.assert_array_equal(f.Omega_hat[mask], obs[40][mask][:, OMEGA])
    np.testing.assert_array_equal(f.R_hat[~mask], reference.attitude_filter.R_hat[~mask])
    fresh = PDCompensator.from_env(env, attitude_filter={})
    fresh.predict(obs[40][mask])
    for t in range(41, obs.shape[0]):
        a, _ = ctrl.predict(obs[t])
        np.testing.assert_allclose(a[mask], fresh.predict(obs[t][mask])[0], rtol=1e-6, atol=1e-7)
        np.testing.assert_array_equal(a[~mask], reference.predict(obs[t])[0][~mask])
