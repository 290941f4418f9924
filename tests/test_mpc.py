"""Linear MPC on the moving operating point (baselines.mpc): its discretization, its unconstrained move against the
finite-horizon LQR of the same model, the torque limit in every step, and no steady error under a constant torque.

Seeds from 72,000 on (development range, disjoint from the leaderboard's held-out seeds >= 10,000,000).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm

pytest.importorskip("osqp")

from baselines.mpc import MPC, condensed, discretize  # noqa: E402
from quad_env import inertia  # noqa: E402
from quad_env.evaluation import rollout  # noqa: E402
from quad_env.vector_env import QuadSO3TrackVectorEnv  # noqa: E402
from tests.test_integral import hold_task  # noqa: E402

SEED = 72_000
DT = 0.01


def _operating_points(n=6, seed=0):
    """Observations ``(n, 15)`` of random errors about random operating points (|zeta_d| up to 1.5 rad, |Omega_d|
    up to 2 rad/s)."""
    rng = np.random.default_rng(seed)
    obs = np.zeros((n, 15))
    obs[:, 6:9] = rng.uniform(-0.85, 0.85, (n, 3))  # zeta_d
    obs[:, 0:3] = obs[:, 6:9] + rng.normal(0, 0.05, (n, 3))  # zeta
    obs[:, 9:12] = rng.uniform(-1.1, 1.1, (n, 3))  # Omega_d
    obs[:, 3:6] = obs[:, 9:12] + rng.normal(0, 0.1, (n, 3))  # Omega
    obs[:, 12:15] = rng.normal(0, 0.5, (n, 3))  # dOmega_d/dt
    return obs


def test_the_discretization_is_the_zero_order_hold():
    ctrl = MPC(inertia.J0, dt=DT)
    A, B, _, _ = ctrl.model(_operating_points())
    Ad, Bd = discretize(A, B, DT)
    for i in range(len(A)):
        M = np.zeros((9, 9))
        M[:6, :6], M[:6, 6:] = A[i], B[i]
        E = expm(M * DT)
        np.testing.assert_allclose(Ad[i], E[:6, :6], rtol=0, atol=1e-14)
        np.testing.assert_allclose(Bd[i], E[:6, 6:], rtol=0, atol=1e-14)


def _riccati_first_gain(Ad, Bd, Q, R, P_N, horizon):
    """K_0 of the finite-horizon LQR min sum_{i<N} x_i^T Q x_i + v_i^T R v_i + x_N^T P_N x_N, by the backward Riccati
    recursion (x_0's own term is a constant)."""
    P = P_N
    for _ in range(horizon):
        K = np.linalg.solve(R + Bd.T @ P @ Bd, Bd.T @ P @ Ad)
        P = Q + Ad.T @ P @ (Ad - Bd @ K)
    return K


@pytest.mark.parametrize("horizon", [1, 3, 10, 25])
def test_without_constraints_the_first_move_is_the_finite_horizon_lqr(horizon):
    """Far from the torque limit the QP's first move is -K_0 x_0 of the Riccati recursion of the same
    linearization, weights and terminal cost, to 1e-8 (relative to the move)."""
    ctrl = MPC(inertia.J0, max_torque=1e3, dt=DT, horizon=horizon, eta=9.0, xi=1.3, observer_bandwidth=0.0)
    obs = _operating_points(seed=horizon)
    ctrl.reset(len(obs))
    A, B, x, J0 = ctrl.model(obs)
    Ad, Bd = discretize(A, B, DT)
    Omega = obs[:, 3:6]
    tau_c = obs[:, 12:15] @ inertia.J0.T + np.cross(Omega, Omega @ inertia.J0.T)
    tau = ctrl.torque(obs)
    J0_inv = np.linalg.inv(inertia.J0)
    R = J0_inv.T @ J0_inv
    for i in range(len(obs)):
        K = _riccati_first_gain(Ad[i], Bd[i], ctrl.Q, R, ctrl.terminal, horizon)
        move = -K @ x[i]
        np.testing.assert_allclose(tau[i] - tau_c[i], move, rtol=1e-8, atol=1e-10 * np.abs(move).max())
    assert ctrl.constrained == ctrl.fallbacks == 0


def test_the_condensed_cost_is_the_cost_of_the_predicted_trajectory():
    """1/2 V^T P V + q^T V + (x_0's terms) equals the sum of the stage costs along x_{i+1} = Ad x_i + Bd v_i."""
    ctrl = MPC(inertia.J0, dt=DT, horizon=4)
    obs = _operating_points(n=2, seed=3)
    A, B, x0, J0 = ctrl.model(obs)
    Ad, Bd = discretize(A, B, DT)
    J0_inv = np.linalg.inv(inertia.J0)
    R = J0_inv.T @ J0_inv
    P, S = condensed(Ad, Bd, ctrl.Q, R, 4, ctrl.terminal)
    rng = np.random.default_rng(1)
    costs = []
    for V in (rng.normal(size=(2, 12)), np.zeros((2, 12))):
        q = np.einsum("nij,nj->ni", S, x0)
        quadratic = 0.5 * np.einsum("ni,nij,nj->n", V, P, V) + np.einsum("ni,ni->n", q, V)
        direct = np.zeros(2)
        x = x0.copy()
        for i in range(4):
            v = V[:, 3 * i : 3 * i + 3]
            x = np.einsum("nij,nj->ni", Ad, x) + np.einsum("nij,nj->ni", Bd, v)
            W = ctrl.terminal if i == 3 else ctrl.Q
            direct += np.einsum("ni,ij,nj->n", x, W, x) + np.einsum("ni,ij,nj->n", v, R, v)
        costs.append(direct - quadratic)
    np.testing.assert_allclose(costs[0], costs[1], rtol=1e-10)  # (they differ by x_0's terms only)


class Recording(MPC):
    """MPC that keeps every torque it commands."""

    def torque(self, obs):
        tau = super().torque(obs)
        self.commands.append(tau.copy())
        return tau


def test_the_torque_limit_holds_in_every_step_of_a_torque_limited_episode():
    """0.5 N m per axis, random payloads, the real preset: the bounds are active on many steps (OSQP solves them)
    and no command leaves them (to OSQP's tolerance)."""
    task = {"preset": "real", "payload": {"kind": "random", "mass": [0.0, 0.3]}}
    env = QuadSO3TrackVectorEnv(num_envs=6, task=task, max_episode_steps=300, max_torque=0.5)
    ctrl = Recording.from_env(env, eta=12.0, xi=1.5)
    ctrl.commands = []
    rollout(env, ctrl, seed=SEED)
    commands = np.array(ctrl.commands)
    assert ctrl.constrained > 50 and ctrl.fallbacks == 0
    assert np.abs(commands).max() <= 0.5 + 1e-6
    assert np.isclose(np.abs(commands).max(), 0.5, atol=1e-4)  # (the limit is reached)


def test_no_steady_error_under_a_constant_torque():
    """A constant attitude at the identity, no noise, a constant 0.05 N m disturbance: the observer's estimate as
    a known input removes the steady error (measured after 5 s: below 1e-9 rad); without it, it stays."""
    task = hold_task(0.05)
    finals = {}
    for bandwidth in (4.0, 0.0):
        env = QuadSO3TrackVectorEnv(num_envs=4, task=task, max_episode_steps=500)
        r = rollout(env, MPC.from_env(env, observer_bandwidth=bandwidth, observer_bound=0.1), seed=SEED)
        finals[bandwidth] = r.geodesic_angle[-1]
    assert np.all(finals[4.0] < 1e-8)
    assert np.all(finals[0.0] > 1e-4)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"horizon": 0}, r"horizon must be an integer in \[1, 200\]"),
        ({"horizon": 2.5}, "horizon must be an integer"),
        ({"eta": 0.0}, r"eta must lie in \(0, inf\) rad/s"),
        ({"xi": 0.5}, r"xi must be finite and >= 1/sqrt\(2\)"),
    ],
)
def test_bad_options_raise_naming_the_field(kwargs, match):
    with pytest.raises(ValueError, match=match):
        MPC(inertia.J0, **kwargs)


def test_the_privileged_model_needs_the_privileged_observation():
    for option in ("use_true_inertia", "known_disturbance"):
        ctrl = MPC(inertia.J0, **{option: True})
        with pytest.raises(ValueError, match="use_true_inertia and known_disturbance need privileged observations"):
            ctrl.torque(np.zeros((2, 15)))
    with pytest.raises(ValueError, match="known_disturbance must be True or False"):
        MPC(inertia.J0, known_disturbance="yes")


def test_a_known_disturbance_is_cancelled_without_an_observer():
    """The privileged external torque as the known input: no steady error under a constant torque with no
    observer (after 5 s below 1e-9 rad, as the observer's), and the same torques as the nominal MPC without the
    disturbance where there is none (the privileged entries change nothing else)."""
    env = QuadSO3TrackVectorEnv(num_envs=4, task=hold_task(0.05), max_episode_steps=500, privileged=True)
    r = rollout(env, MPC.from_env(env, observer_bandwidth=0.0, known_disturbance=True), seed=SEED)
    assert np.all(r.geodesic_angle[-1] < 1e-9)
    quiet = {"preset": "nominal", "initial": {"angle": [0.1, 0.2], "rate": [0.0, 0.1]}}
    plain = QuadSO3TrackVectorEnv(num_envs=4, task=quiet, max_episode_steps=100)
    privileged = QuadSO3TrackVectorEnv(num_envs=4, task=quiet, max_episode_steps=100, privileged=True)
    a = rollout(plain, MPC.from_env(plain), seed=SEED)
    b = rollout(privileged, MPC.from_env(privileged, known_disturbance=True), seed=SEED)
    np.testing.assert_array_equal(a.torque, b.torque)
