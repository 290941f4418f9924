"""The SO(3) integrator tested as physics: invariants, agreement with solve_ivp, convergence order."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from quad_env import dynamics, inertia, so3
from quad_env.metrics import geodesic_angle
from quad_env.sim import integrator, layout

J3 = inertia.J0 + inertia.SCENARIOS["scenario3_printed"].inertia()
LIQUID = inertia.SIM4_LIQUID


def _liquid_J(t):
    dJ, dJ_dot = LIQUID.inertia(np.asarray(t, dtype=np.float64))
    return inertia.J0 + dJ, dJ_dot


def _reference(R0, W0, torques, segment, J_fn):
    """High-accuracy solution (DOP853, rtol 1e-12) with the torque held piecewise constant over segments.

    J_fn(t) -> (J, J_dot) for one body. Returns R, Omega at the end of every segment.
    """

    def rhs(t, y, tau):
        R, W = y[:9].reshape(3, 3), y[9:]
        J, J_dot = J_fn(t)
        Wdot = np.linalg.solve(J, tau - np.cross(W, J @ W) - J_dot @ W)
        return np.concatenate([(R @ so3.hat(W)).ravel(), Wdot])

    y = np.concatenate([R0.ravel(), W0])
    out = []
    for k, tau in enumerate(torques):
        sol = solve_ivp(rhs, (k * segment, (k + 1) * segment), y, method="DOP853", rtol=1e-12, atol=1e-12, args=(tau,))
        y = sol.y[:, -1]
        out.append(y.copy())
    out = np.array(out)
    return out[:, :9].reshape(-1, 3, 3), out[:, 9:]


def _simulate(R0, W0, torques, segment, dt, J_fn=None, J=None):
    """Our integrator, one body, torque held over segments of `segment` seconds split into steps of dt."""
    n_sub = round(segment / dt)
    R, W = R0[None], W0[None]
    Rs, Ws = [], []
    t = 0.0
    for tau in torques:
        for _ in range(n_sub):
            if J_fn is not None:
                Js, Js_dot = _liquid_stages(J_fn, t, dt)
                R, W = dynamics.step(R, W, tau[None], Js, dt, J_dot=Js_dot)
            else:
                R, W = dynamics.step(R, W, tau[None], J[None], dt)
            t += dt
        Rs.append(R[0])
        Ws.append(W[0])
    return np.array(Rs), np.array(Ws)


def _liquid_stages(J_fn, t, dt):
    J, J_dot = J_fn(np.array([t, t + 0.5 * dt, t + dt]))
    return J[:, None], J_dot[:, None]  # (3, N=1, 3, 3)


def _random_torques(rng, n):
    """A smooth random torque profile sampled at segment starts, N m (tens of percent of the peak torque)."""
    s = np.arange(n) / n
    a = rng.normal(size=(3, 3))
    return 0.3 * np.stack([a[i, 0] * np.sin(2 * np.pi * (s + a[i, 1])) + 0.5 * a[i, 2] for i in range(3)], axis=1)


@pytest.fixture(scope="module")
def free_rotation():
    """100 s at dt = 1e-3 with zero torque, four bodies in one batch (J0 and J0 + DeltaJ3)."""
    rng = np.random.default_rng(7)
    J = np.stack([inertia.J0, inertia.J0, J3, J3])
    R = so3.exp(rng.normal(size=(4, 3)))
    W = rng.normal(size=(4, 3)) * np.array([[1.0], [2.0], [1.0], [2.0]])  # rad/s, near each axis' rate
    E0, L0 = dynamics.kinetic_energy(J, W), dynamics.angular_momentum(R, J, W)
    zero = np.zeros((4, 3))
    for _ in range(100_000):
        R, W = dynamics.step(R, W, zero, J, 1e-3)
    return R, W, J, E0, L0


def test_free_rotation_conserves_energy(free_rotation):
    R, W, J, E0, _ = free_rotation
    assert np.max(np.abs(dynamics.kinetic_energy(J, W) / E0 - 1.0)) < 1e-10


def test_free_rotation_conserves_inertial_angular_momentum(free_rotation):
    R, W, J, _, L0 = free_rotation
    drift = np.linalg.norm(dynamics.angular_momentum(R, J, W) - L0, axis=1) / np.linalg.norm(L0, axis=1)
    assert np.max(drift) < 1e-10


def test_attitude_stays_on_so3_without_reprojection(free_rotation):
    R = free_rotation[0]
    assert np.max(np.abs(np.swapaxes(R, 1, 2) @ R - np.eye(3))) < 1e-12
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)


def test_free_rotation_precesses():
    """Sanity: a non-principal spin really moves the body rates (the invariants above are not trivial)."""
    J = J3[None]
    R, W = np.eye(3)[None], np.array([[1.0, 0.5, -0.8]])
    W0 = W.copy()
    for _ in range(1000):
        R, W = dynamics.step(R, W, np.zeros((1, 3)), J, 1e-3)
    assert np.linalg.norm(W - W0) > 0.1


@pytest.mark.parametrize("J", [inertia.J0, J3], ids=["J0", "J0+DeltaJ3"])
def test_agrees_with_solve_ivp_on_random_torque(J):
    rng = np.random.default_rng(3)
    R0, W0 = so3.exp(rng.normal(size=3)), rng.normal(size=3)
    torques, segment = _random_torques(rng, 50), 0.04
    R_ref, W_ref = _reference(R0, W0, torques, segment, lambda t: (J, np.zeros((3, 3))))
    R, W = _simulate(R0, W0, torques, segment, 1e-3, J=J)
    assert np.max(geodesic_angle(R_ref, R)) < 1e-9
    assert np.max(np.abs(W - W_ref)) < 1e-8


def test_time_varying_inertia_agrees_with_solve_ivp():
    rng = np.random.default_rng(4)
    R0, W0 = so3.exp(rng.normal(size=3)), rng.normal(size=3)
    torques, segment = _random_torques(rng, 50), 0.04
    R_ref, W_ref = _reference(R0, W0, torques, segment, _liquid_J)
    R, W = _simulate(R0, W0, torques, segment, 1e-3, J_fn=_liquid_J)
    assert np.max(geodesic_angle(R_ref, R)) < 1e-9
    assert np.max(np.abs(W - W_ref)) < 1e-8
    # Without the Jdot term the answer is measurably different: the term matters.
    R_bad, _ = _reference(R0, W0, torques, segment, lambda t: (_liquid_J(t)[0], np.zeros((3, 3))))
    assert np.max(geodesic_angle(R_ref, R_bad)) > 1e-6


def test_time_varying_inertia_conserves_inertial_angular_momentum():
    """d(R J Omega)/dt = R (tau) = 0 even while the liquid moves (kinetic energy is not conserved)."""
    R, W, t, dt = np.eye(3)[None], np.array([[0.8, -1.1, 2.0]]), 0.0, 1e-3
    J_start = _liquid_J(0.0)[0][None]
    L0, E0 = dynamics.angular_momentum(R, J_start, W), dynamics.kinetic_energy(J_start, W)
    for _ in range(10_000):
        Js, Js_dot = _liquid_stages(_liquid_J, t, dt)
        R, W = dynamics.step(R, W, np.zeros((1, 3)), Js, dt, J_dot=Js_dot)
        t += dt
    J_end = _liquid_J(t)[0][None]
    assert np.linalg.norm(dynamics.angular_momentum(R, J_end, W) - L0) / np.linalg.norm(L0) < 1e-11
    assert abs(dynamics.kinetic_energy(J_end, W)[0] / E0[0] - 1.0) > 1e-4


@pytest.mark.parametrize("time_varying", [False, True], ids=["constant J", "liquid J(t)"])
def test_fourth_order_convergence(time_varying):
    rng = np.random.default_rng(5)
    R0, W0 = so3.exp(rng.normal(size=3)), 2.0 * rng.normal(size=3)
    torques, segment = _random_torques(rng, 50), 0.04
    J_fn = _liquid_J if time_varying else (lambda t: (J3, np.zeros((3, 3))))
    R_ref, W_ref = _reference(R0, W0, torques, segment, J_fn)
    errors = []
    dts = [0.04, 0.02, 0.01, 0.005]
    for dt in dts:
        kw = {"J_fn": _liquid_J} if time_varying else {"J": J3}
        R, W = _simulate(R0, W0, torques, segment, dt, **kw)
        errors.append(geodesic_angle(R_ref[-1], R[-1]) + np.linalg.norm(W[-1] - W_ref[-1]))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all((orders > 3.5) & (orders < 4.5)), orders


def test_batched_step_equals_loop_of_single_steps():
    rng = np.random.default_rng(6)
    n = 5
    R, W, tau = so3.exp(rng.normal(size=(n, 3))), rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    J = inertia.J0 + np.stack(
        [inertia.box_inertia((a, a + 0.1), (-0.1, 0.1), (0, 0.2), 0.4) for a in np.linspace(-0.4, 0.3, n)]
    )
    Rb, Wb = dynamics.step(R, W, tau, J, 1e-3)
    for i in range(n):
        Ri, Wi = dynamics.step(R[i : i + 1], W[i : i + 1], tau[i : i + 1], J[i : i + 1], 1e-3)
        np.testing.assert_array_equal(Rb[i], Ri[0])
        np.testing.assert_array_equal(Wb[i], Wi[0])


def test_bad_inertia_shape_raises():
    with pytest.raises(ValueError, match="J must have shape"):
        dynamics.step(np.eye(3)[None], np.zeros((1, 3)), np.zeros((1, 3)), np.eye(3), 1e-3)
    with pytest.raises(ValueError, match="J_dot must have shape"):
        dynamics.step(
            np.eye(3)[None], np.zeros((1, 3)), np.zeros((1, 3)), np.eye(3)[None], 1e-3, J_dot=np.zeros((2, 3, 3))
        )


def _advance_args(n, n_sub, h, rates, latency=0, actuator_on=False):
    """Arguments of dynamics.advance for n bodies with constant inertia J3 and a held torque command: ``(action,
    state, params, has_liquid, queue, head, config, torques, flags)``, and named views of the state."""
    rng = np.random.default_rng(3)
    state = np.zeros(layout.size(layout.STATE) * n)
    bodies = layout.views(state, n, layout.STATE)
    bodies["R"][:] = so3.exp(rng.normal(size=(n, 3)))
    bodies["Omega"][:] = rates * so3.exp(rng.normal(size=(n, 3)))[:, 0]
    bodies["J_static"][:], bodies["rotor_speed"][:] = J3, 515.0
    bodies["lag_decay"][:], bodies["latency"][:] = np.exp(-h / 0.02), max(latency - 1, 0)  # (a queue of latency slots)
    action = rng.uniform(-1.0, 1.0, size=(n, 3))
    params = np.zeros(layout.size(layout.PARAMS))
    P = layout.PARAMS
    params[P.max_torque.start : P.max_torque.stop] = 2.0
    actuator = [4.34 * 9.81, 4.0e-5, 0.315, 8.004e-4, 100.0**2, 730.0**2, 0.0]  # layout.ACTUATOR (no yaw low-pass)
    params[P.actuator.start : P.actuator.stop] = actuator
    config = layout.StepConfig.plant_only(n_sub, h)._replace(actuator_on=actuator_on)
    torques, flags = np.empty((3, n, 3)), np.zeros((4, n), dtype=bool)
    queue = rng.normal(size=(latency, n, 3))
    return (action, state, params, np.zeros(n, dtype=bool), queue, 0, config, torques, flags), bodies


@pytest.mark.parametrize("n", [5, 300])  # one block on one core; several blocks in parallel
def test_advance_takes_the_closed_forms_where_the_series_do_not_hold(n):
    """|Omega| h up to 0.3 rad: most steps leave the series' range (0.1 rad). The drivers leave their blocks
    pending and advance_exact (compiled only then) takes them: the steps of dynamics.step, to rounding (it lets the
    compiler fuse multiply-adds)."""
    args, bodies = _advance_args(n, n_sub=4, h=1e-2, rates=30.0)
    R, W, J = bodies["R"].copy(), bodies["Omega"].copy(), bodies["J_static"].copy()
    torque = np.clip(args[0], -1.0, 1.0) * 2.0
    assert np.mean(np.linalg.norm(W, axis=1) * 1e-2 > 0.1) > 0.5
    driver = integrator.advance_parallel if n >= dynamics.PARALLEL_THRESHOLD else integrator.advance_serial
    assert driver(*args) == 2
    flags = args[-1]
    assert flags[layout.FLAGS.pending].all()  # every block has a fast body
    integrator.advance_exact(*args[1:])
    for _ in range(4):
        R, W = dynamics.step(R, W, torque, J, 1e-2)
    np.testing.assert_allclose(bodies["R"], R, rtol=0, atol=1e-14)
    np.testing.assert_allclose(bodies["Omega"], W, rtol=1e-14, atol=1e-14)
    np.testing.assert_array_equal(args[7][layout.TORQUES.torque_command], torque)  # the command
    again, again_bodies = _advance_args(n, n_sub=4, h=1e-2, rates=30.0)
    assert dynamics.advance(*again)  # the public entry does both
    np.testing.assert_array_equal(again_bodies["R"], bodies["R"])


def test_a_block_given_back_is_unchanged():
    """Without the closed forms, a block whose step leaves the series' range is left as it was found, rotor
    speeds and latency queue included, for integrator.advance_exact."""
    args, bodies = _advance_args(8, n_sub=3, h=1e-2, rates=30.0, latency=5, actuator_on=True)
    action, state, params, has_liquid, queue, head, config, torques, flags = args
    np.copyto(torques[layout.TORQUES.torque_command], np.clip(action, -1.0, 1.0) * 2.0)  # as the driver does first
    moved = [bodies["R"], bodies["Omega"], bodies["rotor_speed"], queue]
    before = [a.copy() for a in moved]
    block_args = (0, integrator._plant_views(state, 8), *args[2:])
    assert not integrator._advance_block(*block_args)
    for a, b in zip(moved, before, strict=True):
        np.testing.assert_array_equal(a, b)
    assert integrator._advance_block_exact(*block_args)  # the exact build finishes it
    assert not np.array_equal(bodies["R"], before[0]) and not np.array_equal(queue, before[3])
