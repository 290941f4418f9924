"""Payload changes within an episode: the physics across the grasp or release, and the motion on either side."""

import numpy as np
import pytest

from quad_env import dynamics, inertia, tasks
from quad_env.env import QuadSO3TrackEnv


def _env(change: str, at: float = 0.5) -> QuadSO3TrackEnv:
    """Zero control torque: the plant is a free rigid body, and the payload change is internal to it."""
    task = tasks.Task(
        payload={"kind": "scenario", "scenario": "scenario3_printed", "change": change, "change_time": (at, at)},
        initial={"rate": (2.0, 2.0), "at_rest": True},
    )
    return QuadSO3TrackEnv(task=task, max_error_angle=None)


@pytest.mark.parametrize("change", ["pickup", "drop"])
def test_angular_momentum_is_conserved_across_the_change_and_the_rates_jump(change):
    env = _env(change)
    _, info = env.reset(seed=2)
    assert info["payload_time"] == 0.5
    core = env.core
    J_before, J_after = core.J_static[0].copy(), core.J_after[0].copy()
    assert not np.allclose(J_before, J_after)
    momentum = [dynamics.angular_momentum(core.R, core.J_static, core.Omega)[0]]
    energy, rates = [], []
    for _ in range(100):  # 1 s: the change at the start of step 50 (t = 0.5 s)
        energy.append(dynamics.kinetic_energy(core.J_static, core.Omega)[0])
        rates.append(core.Omega[0].copy())
        env.step(np.zeros(3))
        momentum.append(dynamics.angular_momentum(core.R, core.J_static, core.Omega)[0])
    momentum = np.array(momentum)
    np.testing.assert_allclose(momentum, np.broadcast_to(momentum[0], momentum.shape), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(core.J_static[0], J_after)
    assert core.payload_time[0] == np.inf  # done
    # the step from 0.5 s starts from Omega+ = J_after^-1 J_before Omega-; the energy follows (1/2) L J^-1 L
    L = J_before @ rates[50]
    assert energy[49] == pytest.approx(0.5 * rates[49] @ J_before @ rates[49], rel=1e-15)
    after = 0.5 * L @ np.linalg.solve(J_after, L)
    assert energy[51] == pytest.approx(after, rel=1e-9)
    if change == "pickup":  # more inertia for the same momentum: an inelastic grasp loses energy
        assert after < 0.5 * L @ np.linalg.solve(J_before, L)


def test_the_motion_on_either_side_is_the_rigid_body_of_that_inertia():
    """Before the grasp the body moves as dynamics.step with J_before; the control step that starts at the grasp
    moves from the jumped rates as dynamics.step with J_after."""
    env = _env("pickup", at=0.2)
    env.reset(seed=4)
    core = env.core
    R, W, J_before, J_after = core.R.copy(), core.Omega.copy(), core.J_static.copy(), core.J_after.copy()
    zero = np.zeros((1, 3))
    for k in range(30):
        if k == 20:  # t = 0.2 s
            W = np.linalg.solve(J_after[0], J_before[0] @ W[0])[None]
        J = J_before if k < 20 else J_after
        for _ in range(10):  # physics steps of 1 ms
            R, W = dynamics.step(R, W, zero, J, 1e-3)
        env.step(np.zeros(3))
        np.testing.assert_allclose(core.R, R, rtol=0, atol=1e-13)
        np.testing.assert_allclose(core.Omega, W, rtol=0, atol=1e-12)


def test_payload_changes_need_a_box_and_a_known_kind():
    with pytest.raises(ValueError, match="payload.change 'pickup' needs a box payload"):
        tasks.PayloadDist("liquid", change="pickup")
    with pytest.raises(ValueError, match="payload.change must be one of"):
        tasks.PayloadDist("box", change="throw")
    assert QuadSO3TrackEnv(task="payload").reset(seed=0)[1]["payload_time"] == np.inf


def test_a_liquid_at_rest_until_its_start_has_a_continuous_inertia():
    """Before its start the liquid rests (no rate of inertia); from it, it moves as a liquid started at 0 does."""
    args = dict(mass=0.5, r_max=0.15, tau=2.0, omega=1.9, phase=0.3, height=0.05, radius=0.05)
    t = np.array([0.0, 0.29, 0.3 - 1e-6, 0.3, 0.3 + 1e-7, 0.8])  # (within 1e-9 s of it counts as the start)
    dJ, dJ_dot = inertia.liquid_inertia(t, **args, start=0.3)
    np.testing.assert_array_equal(dJ[0], dJ[1])
    np.testing.assert_array_equal(dJ_dot[:3], 0.0)
    np.testing.assert_allclose(dJ[4], dJ[3], atol=1e-9)  # continuous at the start
    later, later_dot = inertia.liquid_inertia(0.5, **args)  # the same motion, 0.3 s later
    np.testing.assert_allclose(dJ[5], later, rtol=1e-14)
    np.testing.assert_allclose(dJ_dot[5], later_dot, rtol=1e-14)
    assert np.abs(dJ_dot[3]).max() > 1e-3


def _liquid_env(start: float) -> QuadSO3TrackEnv:
    payload = {"kind": "liquid", "slosh_start": (start, start)}
    return QuadSO3TrackEnv(task=tasks.Task(payload=payload, initial={"rate": (2.0, 2.0), "at_rest": True}))


def test_the_slosh_starts_on_a_control_step_and_moves_the_body_as_its_inertia_says():
    """Zero torque: the body moves as dynamics.step with the liquid's J(t) at the RK4 stage times, the inertial
    angular momentum R J(t) Omega stays as it was across the start, and the start is on the control grid."""
    env = _liquid_env(0.3034)  # starts at the first control step from then on: 0.31 s
    _, info = env.reset(seed=6)
    assert info["slosh_time"] == pytest.approx(0.31, abs=1e-12)
    core = env.core
    liquid = core.liquid[0].copy()

    def J_of(t):
        dJ, dJ_dot = inertia.liquid_inertia(t, *liquid)
        return core.J_static[0] + dJ, dJ_dot

    R, W, t = core.R.copy(), core.Omega.copy(), 0.0
    L0 = dynamics.angular_momentum(R, J_of(0.0)[0][None], W)
    for _ in range(60):
        for _ in range(10):
            J, J_dot = J_of(np.array([t, t + 5e-4, t + 1e-3]))
            if t < liquid[-1] - 1e-9:  # a step before the start, up to it: the liquid rests (the rate's left limit)
                J_dot[:] = 0.0
            R, W = dynamics.step(R, W, np.zeros((1, 3)), J[:, None], 1e-3, J_dot=J_dot[:, None])
            t += 1e-3
        env.step(np.zeros(3))
        np.testing.assert_allclose(core.R, R, rtol=0, atol=1e-12)
        np.testing.assert_allclose(core.Omega, W, rtol=0, atol=1e-11)
        L = dynamics.angular_momentum(core.R, J_of(core.time[0])[0][None], core.Omega)
        np.testing.assert_allclose(L, L0, rtol=0, atol=1e-12)
    assert np.abs(J_of(0.2)[1]).max() == 0.0 and np.abs(J_of(0.5)[1]).max() > 0.0


def test_a_slosh_start_needs_a_liquid():
    with pytest.raises(ValueError, match="payload.slosh_start needs a liquid payload"):
        tasks.PayloadDist("random_box", slosh_start=(1.0, 2.0))
    assert QuadSO3TrackEnv(task="liquid").reset(seed=1)[1]["slosh_time"] == 0.0
