"""Incremental nonlinear dynamic inversion (baselines.indi): its filter and synchronization by hand, the rejection of
a constant torque, and the ideal inversion it reduces to on an ideal plant.

Seeds from 71,000 on (development range, disjoint from the leaderboard's held-out seeds >= 10,000,000).
"""

from __future__ import annotations

import numpy as np
import pytest

from baselines.base import split_obs
from baselines.indi import INDI, ButterworthLowPass
from quad_env import inertia
from quad_env.evaluation import episode_metrics, rollout
from quad_env.vector_env import QuadSO3TrackVectorEnv
from tests.test_integral import hold_task

SEED = 71_000
DT = 0.01
IDEAL = {"actuator_time_constant": 0.0, "yaw_cutoff": 0.0, "yaw_authority": None}
"""An actuator model for a plant without rotors: the command is the torque, held over the step."""


# -- the filter ------------------------------------------------------------------------------------------------------


def test_the_first_order_filter_by_hand():
    """Bilinear transform of 1 / (1 + s / w) with the cutoff pre-warped, K = tan(w dt / 2): b0 = b1 = K / (1 + K),
    a1 = (K - 1) / (K + 1); from rest, a unit step gives y_k = 1 + (b0 - 1) (-a1)^k."""
    w = 20.0
    K = np.tan(w * DT / 2)
    f = ButterworthLowPass(1, w, DT)
    np.testing.assert_allclose(f.b, [K / (1 + K), K / (1 + K)], rtol=1e-13)
    np.testing.assert_allclose(f.a, [1.0, (K - 1) / (K + 1)], rtol=1e-13)
    f.reset(2)
    f(np.zeros((2, 3)))  # (at rest on 0)
    b0, a1 = K / (1 + K), (K - 1) / (K + 1)
    for k in range(30):
        y = f(np.ones((2, 3)))
        np.testing.assert_allclose(y, 1 + (b0 - 1) * (-a1) ** k, rtol=1e-13)


def test_the_second_order_filter_by_hand():
    """Butterworth of order 2: with K = tan(w dt / 2) and n = 1 + sqrt(2) K + K^2, b = K^2 / n (1, 2, 1), a = (1,
    2 (K^2 - 1) / n, (1 - sqrt(2) K + K^2) / n); its DC gain is 1 and a constant input passes unchanged from rest."""
    w = 40.0
    K = np.tan(w * DT / 2)
    n = 1 + np.sqrt(2) * K + K**2
    f = ButterworthLowPass(2, w, DT)
    np.testing.assert_allclose(f.b, np.array([1, 2, 1]) * K**2 / n, rtol=1e-13)
    np.testing.assert_allclose(f.a, [1.0, 2 * (K**2 - 1) / n, (1 - np.sqrt(2) * K + K**2) / n], rtol=1e-13)
    f.reset(1)
    x = np.array([[0.3, -2.0, 7.0]])
    for _ in range(5):
        np.testing.assert_allclose(f(x), x, rtol=1e-13)  # (started at rest on its first input)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"filter_order": 3}, r"filter_order must be one of \(1, 2\)"),
        ({"filter_cutoff": 400.0}, r"filter_cutoff must lie in \(0, 314.2\) rad/s"),
        ({"filter_cutoff": 0.0}, "filter_cutoff must lie in"),
        ({"eta": -1.0}, r"eta must lie in \(0, inf\) rad/s"),
        ({"actuator_time_constant": np.nan}, r"actuator_time_constant must lie in \[0, inf\) s"),
        ({"yaw_cutoff": -2.0}, r"yaw_cutoff must lie in \[0, inf\) Hz"),
        ({"yaw_authority": 0.0}, r"yaw_authority must lie in \(0, inf\) N m \(or None\)"),
    ],
)
def test_bad_options_raise_naming_the_field(kwargs, match):
    with pytest.raises(ValueError, match=match):
        INDI(inertia.J0, **kwargs)


# -- synchronization -------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("order", [1, 2])
def test_the_filtered_acceleration_and_torque_are_synchronized(order):
    """A body at rest, a constant command u from step 0 (an ideal actuator: it acts over the next step), measured
    rates Omega_k = k dt J^-1 u (a principal-axis motion: no gyroscopic torque). The increment's two filtered
    signals are the same filter's step response, both starting at step 1: J0 alpha_f = tau_f at every step, so
    the torque commanded stays u exactly; for order 1 both equal u (1 + (b0 - 1) (-a1)^(k - 1))."""
    u = np.array([[0.2, -0.1, 0.05]])
    J = inertia.J0
    ctrl = INDI(J, dt=DT, filter_order=order, filter_cutoff=15.0, **IDEAL)
    ctrl.reset(1)
    inc = ctrl.increments
    accel = np.linalg.solve(J, u[0])
    f = inc.rate_filter
    b0, a1 = f.b[0], f.a[1]
    for k in range(40):
        alpha_f, tau_f = inc.update(k * DT * accel[None], DT)
        if k == 0:
            assert not alpha_f.any() and not tau_f.any()  # (the first step: nothing measured yet)
        else:
            np.testing.assert_allclose(alpha_f @ J.T, tau_f, rtol=1e-9, atol=1e-15)
            if order == 1:
                np.testing.assert_allclose(tau_f, u * (1 + (b0 - 1) * (-a1) ** (k - 1)), rtol=1e-12)
        inc.record(u)


def test_the_actuator_model_lags_the_command():
    """With a time constant T the modelled torque follows the command u as u (1 - exp(-k dt / T)); the yaw axis
    with the mixer's 2 Hz low-pass, the slower, as u (1 - exp(-2 pi 2 k dt))."""
    ctrl = INDI(inertia.J0, dt=DT, actuator_time_constant=0.02, yaw_cutoff=2.0, yaw_authority=None)
    ctrl.reset(1)
    u = np.array([[0.5, 0.5, 0.02]])
    inc = ctrl.increments
    inc.record(u)
    for k in range(1, 20):
        inc.update(np.zeros((1, 3)), DT)
        expected = u * (1 - np.exp(-k * DT * np.array([1 / 0.02, 1 / 0.02, 2 * np.pi * 2.0])))
        np.testing.assert_allclose(inc.tau_0, expected, rtol=1e-12)


# -- closed loop -----------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("order", [1, 2])
def test_it_rejects_a_constant_torque(order):
    """The constant torque is in the measured acceleration: the steady error goes to round-off, as with the integral
    entrants. Measured after 5 s (max of 4 envs): 1.6e-10 rad for both orders; after 1 s 7-14 micro-rad."""
    env = QuadSO3TrackVectorEnv(num_envs=4, task=hold_task(0.05), max_episode_steps=500)
    r = rollout(env, INDI.from_env(env, filter_order=order, filter_cutoff=20.0, **IDEAL), seed=SEED)
    assert not r.terminated.any()
    assert np.all(r.geodesic_angle[-1] < 1e-9)
    assert np.all(r.geodesic_angle[100] > 1e-6)  # (the disturbance did move it)


class IdealInversion(INDI):
    """The ideal inversion of the same attitude loop with the plant's true inertia: tau = J alpha_cmd + Omega x J
    Omega (no filter, no increment)."""

    def __init__(self, true_inertia, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.true_inertia = true_inertia

    def torque(self, obs):
        Omega = split_obs(obs)["Omega"]
        J = self.true_inertia
        return self.alpha_cmd(obs) @ J.T + np.cross(Omega, Omega @ J.T)


@pytest.mark.parametrize("scale", [1.0, 1.25])
def test_on_an_ideal_plant_it_tracks_as_the_ideal_inversion(scale):
    """The paper's tracking task, no noise, no rotors: each episode's IAE within 2% of the ideal inversion's with
    the true inertia (measured: 0.988-1.002) when J0 = J, and within 12% (measured: 0.996-1.063) when the plant is
    25% heavier than J0, which only the increment's gain sees."""
    task = {"preset": "nominal", "inertia_scale": [scale, scale]}
    env = QuadSO3TrackVectorEnv(num_envs=8, task=task, max_episode_steps=1000)
    indi = rollout(env, INDI.from_env(env, **IDEAL), seed=SEED)
    J0 = env.core.nominal_inertia
    ideal = IdealInversion(scale * J0, J0, max_torque=env.core.max_torque, dt=env.core.control_dt, **IDEAL)
    reference = rollout(env, ideal, seed=SEED)
    ratio = episode_metrics(indi)["iae"] / episode_metrics(reference)["iae"]
    assert np.all(np.abs(ratio - 1) < (0.02 if scale == 1.0 else 0.12)), ratio
    assert not indi.terminated.any()


def test_with_the_true_inertia_a_heavier_plant_tracks_as_the_ideal_inversion():
    """``use_true_inertia`` (privileged): the increment's gain is right again on a plant 25% heavier than J0, so
    each episode's IAE is within 2% of the ideal inversion's (as with J0 = J above); without privileged
    observations it raises, naming the option."""
    task = {"preset": "nominal", "inertia_scale": [1.25, 1.25]}
    env = QuadSO3TrackVectorEnv(num_envs=8, task=task, max_episode_steps=1000, privileged=True)
    indi = rollout(env, INDI.from_env(env, use_true_inertia=True, **IDEAL), seed=SEED)
    J0 = env.core.nominal_inertia
    ideal = IdealInversion(1.25 * J0, J0, max_torque=env.core.max_torque, dt=env.core.control_dt, **IDEAL)
    ratio = episode_metrics(indi)["iae"] / episode_metrics(rollout(env, ideal, seed=SEED))["iae"]
    assert np.all(np.abs(ratio - 1) < 0.02), ratio
    with pytest.raises(ValueError, match="use_true_inertia=True needs privileged observations"):
        INDI(inertia.J0, use_true_inertia=True).torque(np.zeros((2, 15)))


def test_yaw_is_limited_to_its_authority_and_the_model_sees_the_limit():
    """The command is clipped to yaw_authority about yaw, so the torque the model records is one the rotors can
    produce (else the increment winds up: the measured acceleration never reaches the command)."""
    ctrl = INDI(inertia.J0, dt=DT, yaw_authority=0.03)
    obs = np.zeros((2, 15), np.float32)
    obs[:, 2] = 0.5  # a large yaw error
    ctrl.reset(2)
    tau = ctrl.torque(obs)
    assert np.all(np.abs(tau[:, 2]) == pytest.approx(0.03))
    np.testing.assert_allclose(ctrl.increments.command[:, 2], ctrl.applied(tau)[:, 2])
    assert ctrl.stateful


# -- the true control effectiveness (privileged) -----------------------------------------------------------------------


def test_the_effectiveness_is_the_mixer_with_weakened_rotors():
    """Column j of G is the torque that a unit command about axis j produces through the mixer (eq 11's inverse at
    hover, wide speed limits) when each rotor's thrust and drag are scaled by its efficiency, less the torque of no
    command (the fault's constant offset); intact rotors give the identity."""
    from baselines.indi import DEFAULT_ARM_TO_DRAG, effectiveness
    from quad_env import dynamics
    from quad_env.tasks import ActuatorModel

    act = ActuatorModel(enabled=True)
    thrust, b, d, ratio = act.mass * 9.81, act.thrust_coeff, act.arm, act.drag_ratio
    e = np.array([[0.7, 1.0, 1.0, 1.0], [1.0, 0.9, 1.0, 0.6], [1.0, 1.0, 1.0, 1.0]])
    wide = (0.0, 1e5)

    def produced(u):
        speed_sq, _ = dynamics.allocate(u, thrust, b, d, ratio, wide)
        return dynamics.mix(e * speed_sq, b, d, ratio)

    zero = produced(np.zeros((3, 3)))
    by_hand = np.stack([produced(np.tile(0.01 * np.eye(3)[j], (3, 1))) - zero for j in range(3)], axis=2) / 0.01
    np.testing.assert_allclose(effectiveness(e, d / ratio), by_hand, rtol=1e-9, atol=1e-9)
    assert DEFAULT_ARM_TO_DRAG == d / ratio
    np.testing.assert_array_equal(effectiveness(e[2:]), np.eye(3)[None])
    G = effectiveness(e[:1])[0]  # rotor 1 at 70%: roll authority 0.85, a yaw command rolls by -394 * 0.3 / 4
    np.testing.assert_allclose(np.diagonal(G), [0.85, 1.0, 0.925], rtol=1e-12)
    assert G[0, 2] == pytest.approx(-0.075 * d / ratio, rel=1e-12)


def test_with_the_true_effectiveness_the_increment_is_divided_by_each_axis_authority():
    """Intact rotors: exactly the plain law; a weak rotor: the increment over diag(G), by hand."""
    from baselines.indi import effectiveness
    from quad_env.core import PRIVILEGED_LAYOUT

    rng = np.random.default_rng(3)
    obs = np.zeros((2, PRIVILEGED_LAYOUT["rotor_efficiency"].stop))
    obs[:, :15] = rng.uniform(-0.3, 0.3, (2, 15))
    obs[:, PRIVILEGED_LAYOUT["J"]] = [inertia.J0[0, 0], inertia.J0[1, 1], inertia.J0[2, 2], 0, 0, 0]
    obs[:, PRIVILEGED_LAYOUT["rotor_efficiency"]] = 1.0
    plain, true = INDI(inertia.J0, dt=DT), INDI(inertia.J0, dt=DT, use_true_effectiveness=True)
    plain.reset(2)
    true.reset(2)
    for _ in range(3):
        obs[:, :15] += rng.uniform(-0.01, 0.01, (2, 15))
        np.testing.assert_array_equal(true.torque(obs), plain.torque(obs))
    weak = obs.copy()
    weak[:, PRIVILEGED_LAYOUT["rotor_efficiency"]] = [0.6, 1.0, 1.0, 1.0]
    alpha = plain.alpha_cmd(weak)
    alpha_f, tau_f = plain.increments.update(weak[:, 3:6], DT)  # the plain law's next step, by its parts
    authority = np.diagonal(effectiveness(weak[:, PRIVILEGED_LAYOUT["rotor_efficiency"]]), axis1=1, axis2=2)
    want = np.clip(tau_f + (alpha - alpha_f) @ inertia.J0.T / authority, -true.limit, true.limit)
    np.testing.assert_allclose(true.torque(weak), want, rtol=1e-12, atol=1e-15)
    with pytest.raises(ValueError, match="use_true_effectiveness=True needs privileged observations"):
        INDI(inertia.J0, use_true_effectiveness=True).torque(np.zeros((2, 15)))


def test_the_privileged_observation_carries_the_rotor_efficiencies_from_the_fault_on():
    from baselines.pd_compensator import PDCompensator
    from quad_env.core import PRIVILEGED_LAYOUT

    task = {"preset": "real", "actuator": {"fault_loss": [0.3, 0.3], "fault_time": [0.5, 0.5]}}
    env = QuadSO3TrackVectorEnv(num_envs=3, task=task, max_episode_steps=100, privileged=True)
    ctrl = PDCompensator.from_env(env)
    obs, info = env.reset(seed=2)
    ctrl.reset(3)
    after = env.core.rotor_efficiency.copy()
    assert np.allclose(np.sort(after, axis=1)[:, 0], 0.7) and np.all(info["rotor_fault_time"] == 0.5)
    for k in range(100):
        obs, *_ = env.step(ctrl(obs))
        t = (k + 1) * env.core.control_dt  # the observation's time
        want = after if t >= 0.5 - 1e-9 else np.ones((3, 4))
        np.testing.assert_allclose(obs[:, PRIVILEGED_LAYOUT["rotor_efficiency"]], want, rtol=1e-6, err_msg=str(k))
