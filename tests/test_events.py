"""In-episode events: the physics across a payload grasp or release and the motion on either side, a slosh's
start, and the events' one declaration (``quad_env.events``) against what derives from it."""

import operator
import re
from pathlib import Path

import numpy as np
import pytest

from quad_env import dynamics, events, inertia, tasks
from quad_env.env import QuadSO3TrackEnv


def _env(change: str, at: float = 0.5, payload: dict | None = None) -> QuadSO3TrackEnv:
    """Zero control torque: the plant is a free rigid body, and the payload change is internal to it."""
    payload = payload or {"kind": "scenario", "scenario": "scenario3_printed"}
    task = tasks.Task(
        payload={**payload, "change": change, "change_time": (at, at)},
        initial={"rate": (2.0, 2.0), "at_rest": True},
    )
    return QuadSO3TrackEnv(task=task, max_error_angle=None)


# A 0.5 kg box x, y in [-0.1, 0.1] m, z in [0.3, 0.5] m, symmetric about the body's z axis: by eqs 24-29 with
# <x> = <y> = 0, <z> = 0.4 m, <x^2> = <y^2> = 0.01 / 3 m^2 and <z^2> = 0.49 / 3 m^2, DeltaJ = diag(1/12, 1/12, 1/300)
# kg m^2. Spinning at 2 rad/s about the body's x axis, a principal axis before and after: Omega stays constant.
_SYMMETRIC_BOX = {"kind": "box", "box": ((-0.1, 0.1), (-0.1, 0.1), (0.3, 0.5), 0.5)}
_J_BOX = np.diag([0.082 + 1 / 12, 0.0845 + 1 / 12, 0.1377 + 1 / 300])  # kg m^2, J0 + DeltaJ
_J_BARE = inertia.J0


def _spin_about_x(change: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rates, energies and inertial angular momenta before each of 100 zero-torque control steps (1 s) and after
    the last, the change at the start of step 50 (t = 0.5 s), from Omega = (2, 0, 0) rad/s."""
    env = _env(change, payload=_SYMMETRIC_BOX)
    env.reset(seed=0)
    core = env.core
    np.testing.assert_allclose(core.J_static[0], _J_BARE if change == "pickup" else _J_BOX, rtol=0, atol=1e-15)
    core.Omega[0] = (2.0, 0.0, 0.0)
    rates, energy, momentum = [], [], []
    for k in range(101):
        rates.append(core.Omega[0].copy())
        energy.append(dynamics.kinetic_energy(core.J_static, core.Omega)[0])
        momentum.append(dynamics.angular_momentum(core.R, core.J_static, core.Omega)[0])
        if k < 100:
            env.step(np.zeros(3))
    return np.array(rates), np.array(energy), np.array(momentum)


def test_a_release_keeps_the_rates_and_the_body_loses_the_box_s_energy():
    """By hand: before, E = (0.082 + 1/12) 4 / 2 = 0.330667 J; the release applies no impulse, so Omega stays
    (2, 0, 0) rad/s and E = 0.082 4 / 2 = 0.164 J (the box leaves with 1/6 kg m^2/s of the angular momentum)."""
    rates, energy, momentum = _spin_about_x("drop")
    np.testing.assert_allclose(rates, np.broadcast_to([2.0, 0.0, 0.0], rates.shape), rtol=0, atol=1e-12)
    np.testing.assert_allclose(energy[:51], 0.5 * (0.082 + 1 / 12) * 4, rtol=1e-12)
    np.testing.assert_allclose(energy[51:], 0.5 * 0.082 * 4, rtol=1e-12)
    assert energy[51] / energy[49] == pytest.approx(0.082 / (0.082 + 1 / 12), rel=1e-12)  # 0.49597
    np.testing.assert_allclose(momentum[51] - momentum[49], [-2 / 12, 0.0, 0.0], rtol=0, atol=1e-12)


def test_a_grasp_keeps_the_angular_momentum_and_loses_energy():
    """By hand: H = 0.082 2 = 0.164 kg m^2/s about x is kept, so Omega jumps to 0.164 / (0.082 + 1/12) = 0.991935
    rad/s and E falls from 0.164 J to 0.164^2 / (2 (0.082 + 1/12)) = 0.081339 J."""
    rates, energy, momentum = _spin_about_x("pickup")
    np.testing.assert_allclose(momentum, np.broadcast_to([0.164, 0.0, 0.0], momentum.shape), rtol=0, atol=1e-12)
    np.testing.assert_allclose(rates[:51, 0], 2.0, rtol=1e-12)
    np.testing.assert_allclose(rates[51:, 0], 0.164 / (0.082 + 1 / 12), rtol=1e-12)
    assert rates[51, 0] == pytest.approx(0.9919354838709677, rel=1e-12)
    np.testing.assert_allclose(energy[:51], 0.164, rtol=1e-12)
    np.testing.assert_allclose(energy[51:], 0.164**2 / (2 * (0.082 + 1 / 12)), rtol=1e-12)


@pytest.mark.parametrize("change", ["pickup", "drop"])
def test_the_energy_and_momentum_over_an_episode_of_a_tumble_with_a_change(change):
    """A whole episode (10 s) of a tumbling free body with the change at 4 s: the kinetic energy and the inertial
    angular momentum are constant on either side of it, and across it follow the rule from the state just before
    it (Omega-, R-): a grasp keeps H = J_before Omega-, so E+ = H . J_after^-1 H / 2, and keeps R J Omega; a release
    keeps Omega-, so E+ = Omega- . J_after Omega- / 2, and the body's R J Omega loses the box's share
    R- (J_before - J_after) Omega-."""
    env = _env(change, at=3.995)  # (the first control step from then on starts at 4 s)
    env.reset(seed=2)
    core = env.core
    J_before, J_after = core.J_static[0].copy(), core.J_after[0].copy()
    energy, momentum = [], []
    for k in range(1000):
        if k == 400:  # t = 4 s: the state the change starts from
            R_minus, W_minus = core.R[0].copy(), core.Omega[0].copy()
        energy.append(dynamics.kinetic_energy(core.J_static, core.Omega)[0])
        momentum.append(dynamics.angular_momentum(core.R, core.J_static, core.Omega)[0])
        env.step(np.zeros(3))
    energy, momentum = np.array(energy), np.array(momentum)
    before, after = slice(0, 401), slice(401, None)  # recorded before steps 0 ... 400, and after step 400
    np.testing.assert_allclose(energy[before], energy[0], rtol=1e-10)
    np.testing.assert_allclose(energy[after], energy[401], rtol=1e-10)
    np.testing.assert_allclose(momentum[before], np.broadcast_to(momentum[0], (401, 3)), rtol=0, atol=1e-12)
    np.testing.assert_allclose(momentum[after], np.broadcast_to(momentum[401], (599, 3)), rtol=0, atol=1e-12)
    if change == "pickup":
        H = J_before @ W_minus
        assert energy[401] == pytest.approx(0.5 * H @ np.linalg.solve(J_after, H), rel=1e-12)
        np.testing.assert_allclose(momentum[401], momentum[400], rtol=0, atol=1e-12)
    else:
        assert energy[401] == pytest.approx(0.5 * W_minus @ J_after @ W_minus, rel=1e-12)
        share = R_minus @ (J_before - J_after) @ W_minus
        np.testing.assert_allclose(momentum[401], momentum[400] - share, rtol=0, atol=1e-12)
    assert energy[401] < energy[400]  # either way the body's energy falls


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


# -- the declaration (quad_env.events) ---------------------------------------------------------------------------


def test_an_event_s_time_is_what_the_reset_drew_all_episode_long():
    """The reset's info and ``event_times`` give the drawn time before and after the change (the state clears
    its own pending change); the keys are the declaration's."""
    env = _env("drop", at=0.3)
    _, info = env.reset(seed=1)
    assert tuple(k for k in info if k.endswith("_time")) == events.EVENT_KEYS
    assert info["payload_time"] == pytest.approx(0.3) and np.isinf(info["gust_time"])
    for _ in range(50):
        env.step(np.zeros(3))
    assert np.isinf(env.core.payload_time[0])  # (done: the kernel will not change it again)
    assert env.core.event_times()["payload_time"][0] == pytest.approx(0.3)


def test_every_task_field_of_an_event_exists_and_a_task_lists_the_events_it_has():
    """Each event's ``window`` is a range field of the task; ``event_windows`` lists exactly the events that are
    on, with their fields' ranges."""
    task = tasks.get_task("real")
    for e in events.EVENTS:
        low, high = operator.attrgetter(e.window)(task)
        assert 0 <= low <= high
    drop = tasks.Task(payload={"kind": "scenario", "scenario": "scenario3_printed", "change": "drop"})
    assert drop.event_windows == {"payload.change_time": (1.0, 9.0)}
    assert tasks.Task().event_windows == {}


def test_the_docs_table_of_events_is_the_declaration():
    """``docs/architecture.md``'s table lists every event with its key, task field and description, in order."""
    text = (Path(__file__).resolve().parents[1] / "docs" / "architecture.md").read_text()
    rows = re.findall(r"^\| `(\w+_time)` \| `([\w.]+)` \| (.+?) \|$", text, flags=re.M)
    assert rows == [(e.key, e.window, e.what) for e in events.EVENTS]
