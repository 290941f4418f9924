"""Integral action and disturbance observer (baselines.integral) on the PD compensator and the geometric controller:
zero steady error under a constant disturbance torque (against an error proportional to it without), anti-windup
(clamp, freeze under saturation), unchanged nominal IAE, options and resets.

Seeds from 70,000 on (development range, disjoint from the leaderboard's held-out seeds >= 10,000,000).
"""

from __future__ import annotations

import numpy as np
import pytest

from baselines import GeometricLee, PDCompensator
from baselines.integral import SUGGESTED_KI, SUGGESTED_OBSERVER_BANDWIDTH
from quad_env import inertia
from quad_env.evaluation import episode_metrics, rollout
from quad_env.vector_env import QuadSO3TrackVectorEnv

SEED = 70_000
STEPS = 500  # 5 s at the default 10 ms control step
CONTROLLERS = {"pd": PDCompensator, "geometric": GeometricLee}
OPTIONS = {"integral": {"ki": SUGGESTED_KI}, "observer": {"observer_bandwidth": SUGGESTED_OBSERVER_BANDWIDTH}}


def hold_task(bias):
    """A constant attitude at the identity from rest, no noise, a constant disturbance of ``bias`` N m."""
    return {
        "preset": "nominal",
        "initial": {"angle": [0.0, 0.0], "rate": [0.0, 0.0]},
        "reference": {"kind": "hold", "params": {}},
        "disturbance": {"constant": [bias, bias]},
    }


def final_angle(cls, bias, seed=SEED, steps=STEPS, **kwargs):
    """Geodesic error angle (rad) of 4 envs after ``steps`` control steps, ``(4,)``."""
    env = QuadSO3TrackVectorEnv(num_envs=4, task=hold_task(bias), max_episode_steps=steps)
    r = rollout(env, cls.from_env(env, **kwargs), seed=seed)
    assert not r.terminated.any()
    return r.geodesic_angle[-1]


# -- steady error under a constant disturbance ---------------------------------------------------------------------


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_without_the_options_the_steady_error_is_proportional_to_the_bias(name):
    cls = CONTROLLERS[name]
    small, large = final_angle(cls, 0.05), final_angle(cls, 0.1)
    print(f"{name}: steady error {small.mean():.4g} rad (0.05 N m), {large.mean():.4g} rad (0.1 N m)")
    assert np.all(small > 1e-3)  # measured (mean of 4): PD 7.16e-3 rad at 0.05 N m, geometric 5.68e-3
    np.testing.assert_allclose(large / small, 2.0, rtol=2e-3)


@pytest.mark.parametrize("option", list(OPTIONS))
@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_with_the_option_the_steady_error_goes_to_zero(name, option):
    """Measured after 5 s (max of 4): PD 1.0e-10 rad (integral), 1.2e-10 (observer); geometric 2.1e-10, 2.3e-10; still
    decaying with the time constant 1 / 4 s (the error left by the disturbance falls like exp(-4 t))."""
    angle = final_angle(CONTROLLERS[name], 0.05, **OPTIONS[option])
    print(f"{name} + {option}: error after 5 s {angle.max():.3g} rad")
    assert np.all(angle < 1e-8)


def test_the_integral_also_removes_a_model_error():
    """A plant 25% heavier than the controller is told, holding against a disturbance: still no steady error."""
    task = hold_task(0.05)
    task["inertia_scale"] = [1.25, 1.25]
    env = QuadSO3TrackVectorEnv(num_envs=4, task=task, max_episode_steps=800)
    for kwargs in OPTIONS.values():
        r = rollout(env, PDCompensator.from_env(env, **kwargs), seed=SEED)
        assert r.geodesic_angle[-1].max() < 1e-8


# -- anti-windup ----------------------------------------------------------------------------------------------------


def run_recording(ctrl, env, steps, seed):
    """Closed loop; per step the integral state after the step's update and whether the command saturated."""
    obs, _ = env.reset(seed=seed)
    states, saturated = [], []
    for _ in range(steps):
        action, _ = ctrl.predict(obs)
        states.append(ctrl.integral.state.copy())
        saturated.append(ctrl.integral._prev_saturated.copy())
        obs, *_ = env.step(action)
    return np.array(states), np.array(saturated)


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_integral_is_frozen_while_saturated_and_stays_within_its_bound(name):
    # A large initial error with a small torque limit: the first steps saturate. The disturbance (0.08 N m) exceeds
    # the integral's bound (0.03 N m), which is then reached and held.
    task = hold_task(0.08)
    task["initial"] = {"angle": [0.6, 0.6], "rate": [0.0, 0.0]}
    env = QuadSO3TrackVectorEnv(num_envs=4, task=task, max_torque=0.3)
    ctrl = CONTROLLERS[name].from_env(env, ki=SUGGESTED_KI, integral_bound=0.03)
    states, saturated = run_recording(ctrl, env, 400, SEED + 1)
    bound = ctrl.integral.bound
    np.testing.assert_array_equal(bound, 0.03)
    assert np.all(np.abs(states) <= bound)
    frozen = saturated[:-1]  # the update of step k + 1 is skipped when the command of step k saturated
    assert frozen.sum() >= 20, "the command did not saturate: the test does not exercise the freeze"
    np.testing.assert_array_equal(states[1:][frozen], states[:-1][frozen])
    assert np.any(np.isclose(np.abs(states[-1]), 0.03)), "the bound was never reached"
    # on the steps that were not frozen it did move
    assert np.any(states[1:][~frozen] != states[:-1][~frozen])


def test_default_bounds_are_a_twentieth_of_the_torque_limit():
    ctrl = PDCompensator(inertia.J0, max_torque=(1.0, 2.0, 0.5), ki=2.0, observer_bandwidth=3.0)
    np.testing.assert_allclose(ctrl.integral.bound, [0.05, 0.1, 0.025])
    np.testing.assert_allclose(ctrl.observer.bound, [0.05, 0.1, 0.025])


def test_observer_is_bounded():
    env = QuadSO3TrackVectorEnv(num_envs=4, task=hold_task(0.08))
    ctrl = GeometricLee.from_env(env, observer_bandwidth=SUGGESTED_OBSERVER_BANDWIDTH, observer_bound=0.03)
    obs, _ = env.reset(seed=SEED + 2)
    for _ in range(200):
        obs, *_ = env.step(ctrl(obs))
        assert np.all(np.abs(ctrl.observer.estimate) <= 0.03)
    assert np.any(np.isclose(np.abs(ctrl.observer.estimate), 0.03))


@pytest.mark.parametrize("bandwidth", [SUGGESTED_OBSERVER_BANDWIDTH, 20.0])
def test_observer_step_response_has_time_constant_one_over_bandwidth(bandwidth):
    """A body at rest, no torque applied, a step of the external torque d about its y axis (a principal axis of J0:
    no gyroscopic torque) from step 0 on: Omega_k = k dt d / J_yy, so each step's momentum balance is exactly d, and
    the estimate, 0 on the episode's first step, is the low-pass's step response d (1 - (1 - a)^k) with
    1 - a = exp(-bandwidth dt): d (1 - exp(-t / tau)) at t = k dt, tau = 1 / bandwidth."""
    dt, d = 0.01, np.array([0.0, 0.02, 0.0])
    ctrl = PDCompensator(inertia.J0, dt=dt, observer_bandwidth=bandwidth, observer_bound=1.0)
    observer = ctrl.observer
    assert observer.a == pytest.approx(1.0 - np.exp(-bandwidth * dt), rel=1e-13)
    observer.reset(1)
    estimates = []
    for k in range(60):
        estimates.append(observer.update(inertia.J0, (k * dt * d / np.diag(inertia.J0))[None])[0].copy())
        observer.record(np.zeros((1, 3)))
    t = dt * np.arange(60)
    np.testing.assert_allclose(np.array(estimates)[:, 1], d[1] * (1.0 - np.exp(-bandwidth * t)), rtol=1e-9, atol=0)
    assert not np.any(np.array(estimates)[:, [0, 2]])
    # the time constant from the decay of the remaining error d - d_hat, step to step
    remaining = d[1] - np.array(estimates)[:, 1]
    tau = -dt / np.log(remaining[1:] / remaining[:-1])
    np.testing.assert_allclose(tau, 1.0 / bandwidth, rtol=1e-6)


# -- no cost without a disturbance ----------------------------------------------------------------------------------


@pytest.mark.parametrize("option", list(OPTIONS))
@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_nominal_iae_is_unchanged(name, option):
    cls = CONTROLLERS[name]
    iae = {}
    for key, kwargs in (("without", {}), ("with", OPTIONS[option])):
        env = QuadSO3TrackVectorEnv(num_envs=16, task="nominal", max_episode_steps=1000)
        iae[key] = episode_metrics(rollout(env, cls.from_env(env, **kwargs), seed=SEED + 3))["iae"]
    ratio = iae["with"].mean() / iae["without"].mean()
    print(f"{name} + {option}: nominal IAE ratio {ratio:.4f}")
    assert ratio < 1.05


# -- options, state -------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("cls", list(CONTROLLERS.values()))
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"ki": -1.0}, r"ki must lie in \[0, 100\] 1/s"),
        ({"ki": 101.0}, "ki must lie in"),
        ({"ki": "1"}, "ki must be a number"),
        ({"ki": 1.0, "integral_bound": 0.0}, "integral_bound"),
        ({"ki": 1.0, "integral_bound": (1.0, 2.0)}, "integral_bound must be None, one number or three"),
        ({"observer_bandwidth": np.nan}, r"observer_bandwidth must lie in \[0, 1000\] rad/s"),
        ({"observer_bandwidth": 1.0, "observer_bound": -1.0}, "observer_bound"),
    ],
)
def test_bad_options_raise_naming_the_field(cls, kwargs, match):
    with pytest.raises(ValueError, match=match):
        cls(inertia.J0, dt=0.01, **kwargs)


@pytest.mark.parametrize("cls", list(CONTROLLERS.values()))
def test_off_by_default_and_stateful_when_on(cls):
    off = cls(inertia.J0)
    assert off.integral is None and off.observer is None and not off.stateful
    assert cls(inertia.J0, ki=1.0).stateful and cls(inertia.J0, observer_bandwidth=1.0).stateful


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_reset_envs_restarts_the_masked_rows_only(name):
    cls = CONTROLLERS[name]
    env = QuadSO3TrackVectorEnv(num_envs=4, task=hold_task(0.05))
    kwargs = {"ki": SUGGESTED_KI, "observer_bandwidth": SUGGESTED_OBSERVER_BANDWIDTH}
    ctrl, reference = cls.from_env(env, **kwargs), cls.from_env(env, **kwargs)
    obs, _ = env.reset(seed=SEED + 4)
    for _ in range(50):
        action, _ = ctrl.predict(obs)
        reference.predict(obs)
        obs, *_ = env.step(action)
    assert np.all(np.linalg.norm(ctrl.integral.state, axis=1) > 1e-3)  # N m: both have taken up the disturbance
    assert np.all(np.linalg.norm(ctrl.observer.estimate, axis=1) > 1e-3)
    mask = np.array([False, True, True, False])
    a, _ = ctrl.predict(obs, episode_start=mask)
    b, _ = reference.predict(obs)
    np.testing.assert_array_equal(ctrl.integral.state[mask], 0.0)  # the first step of an episode: no update
    np.testing.assert_array_equal(ctrl.observer.estimate[mask], 0.0)
    np.testing.assert_array_equal(a[~mask], b[~mask])
    fresh = cls.from_env(env, **kwargs)
    np.testing.assert_allclose(a[mask], fresh.predict(obs[mask])[0], rtol=0, atol=1e-7)
