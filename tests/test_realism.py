"""Realism options: actuator model, sensor noise and bias, latency, disturbance torques."""

import numpy as np
import pytest

from quad_env import dynamics, tasks
from quad_env.env import QuadSO3TrackEnv
from quad_env.sim import layout
from quad_env.vector_env import QuadSO3TrackVectorEnv

ACTUATOR = tasks.ActuatorModel(enabled=True)
NOISE = tasks.SensorNoise(attitude_std=0.01, rate_std=0.05, attitude_bias=0.02, rate_bias=0.03)


def _task(**fields):
    return tasks.PRESETS["payload"].replace(fields)


def _run(env, actions, seed=0):
    obs, _ = env.reset(seed=seed)
    out, infos, states = [obs], [], [(env.core.R.copy(), env.core.Omega.copy())]
    for a in actions:
        obs, _, _, _, info = env.step(a)
        out.append(obs)
        infos.append(info)
        states.append((env.core.R.copy(), env.core.Omega.copy()))
    return np.array(out), infos, states


def test_realism_off_gives_identical_episodes():
    """Disabled options, whatever their other settings, change nothing (and draw nothing from the generator)."""
    actions = np.random.default_rng(0).uniform(-0.2, 0.2, size=(30, 3))
    plain, _, _ = _run(QuadSO3TrackEnv(task=_task()), actions)
    off = _task(actuator={"enabled": False, "time_constant": 0.5}, disturbance={"sine_omega": (1.0, 2.0)})
    same, _, _ = _run(QuadSO3TrackEnv(task=off), actions)
    np.testing.assert_array_equal(plain, same)


def test_mixing_round_trip_and_yaw_priority():
    rng = np.random.default_rng(1)
    torque = rng.uniform(-1, 1, size=(50, 3)) * [2.0, 2.0, 0.02]
    a = ACTUATOR
    speed_sq = dynamics.unmix(torque, a.mass * 9.81, a.thrust_coeff, a.arm, a.drag_ratio)
    np.testing.assert_allclose(dynamics.mix(speed_sq, a.thrust_coeff, a.arm, a.drag_ratio), torque, atol=1e-12)
    np.testing.assert_allclose(a.thrust_coeff * speed_sq.sum(axis=1), a.mass * 9.81)
    # A yaw command beyond the rotors' authority is scaled down; roll and pitch survive.
    big_yaw = np.array([[1.0, -0.5, 5.0]])
    sq, altered = dynamics.allocate(big_yaw, a.mass * 9.81, a.thrust_coeff, a.arm, a.drag_ratio, a.speed_range)
    applied = dynamics.mix(sq, a.thrust_coeff, a.arm, a.drag_ratio)[0]
    assert altered[0]
    np.testing.assert_allclose(applied[:2], [1.0, -0.5], atol=1e-9)
    assert 0 < applied[2] < 0.05  # about c_tf m g: the yaw authority of this vehicle
    lo, hi = a.speed_range
    assert np.all((sq >= lo**2 - 1e-6) & (sq <= hi**2 + 1e-6))


def test_applied_torque_is_the_mixing_of_the_rotor_speeds_and_speeds_stay_in_range():
    env = QuadSO3TrackEnv(task=_task(actuator=ACTUATOR), control_dt=1e-3)
    env.reset(seed=2)
    rng = np.random.default_rng(2)
    lo, hi = ACTUATOR.speed_range
    saturated = 0
    for _ in range(300):
        _, _, term, _, info = env.step(rng.uniform(-1, 1, size=3))
        speed = env.core.rotor_speed[0]
        mixed = dynamics.mix(speed[None] ** 2, ACTUATOR.thrust_coeff, ACTUATOR.arm, ACTUATOR.drag_ratio)[0]
        np.testing.assert_allclose(info["torque"], mixed, atol=1e-12)
        assert np.all((speed >= lo - 1e-9) & (speed <= hi + 1e-9))
        saturated += bool(info["actuator_saturated"])
        if term:
            break
    assert saturated > 0  # full random commands do saturate the yaw axis


def test_motor_lag_step_response_has_the_documented_time_constant():
    act = tasks.ActuatorModel(enabled=True, time_constant=0.05)
    env = QuadSO3TrackEnv(task=_task(actuator=act, initial={"angle": (0, 0), "rate": (0, 0)}), control_dt=1e-3)
    env.reset(seed=0)
    hover = act.hover_speed
    command = np.array([0.5, 0.0, 0.0])  # N m, max_torque 2 -> action 0.25
    sq, _ = dynamics.allocate(
        command[None], act.mass * 9.81, act.thrust_coeff, act.arm, act.drag_ratio, act.speed_range
    )
    target = np.sqrt(sq[0])
    for _ in range(50):  # 50 ms = one time constant
        env.step(command / 2.0)
    rolling = [0, 2]  # rotors 1 and 3 make the roll torque; 2 and 4 stay at hover
    fraction = (env.core.rotor_speed[0, rolling] - hover) / (target[rolling] - hover)
    np.testing.assert_allclose(fraction, 1 - np.exp(-1.0), rtol=1e-9)
    np.testing.assert_allclose(env.core.rotor_speed[0, [1, 3]], hover, rtol=1e-12)


def test_the_yaw_command_is_low_passed_at_the_cutoff():
    """One physics step per control step and a yaw command of 0.01 N m (within the authority): the mixer's yaw
    command after k steps is 0.01 (1 - d^k), d = exp(-2 pi 2 Hz 1 ms) (PX4's MC_YAW_TQ_CUTOFF); roll and pitch
    pass unfiltered. With the lag at 0.1 ms the applied torque follows the rotors' commands within 1e-4 N m. The
    field's default is no filter; the presets with rotors set it."""
    assert tasks.ActuatorModel().yaw_cutoff == 0.0
    assert tasks.PRESETS["real"].actuator.yaw_cutoff == tasks.PRESETS["realistic"].actuator.yaw_cutoff == 2.0
    act = tasks.ActuatorModel(enabled=True, time_constant=1e-4, yaw_cutoff=tasks.YAW_CUTOFF)
    env = QuadSO3TrackEnv(task=_task(actuator=act, initial={"angle": (0, 0), "rate": (0, 0)}), control_dt=1e-3)
    env.reset(seed=0)
    assert env.core.yaw_torque[0] == 0.0
    d = np.exp(-2 * np.pi * 2.0 * 1e-3)
    for k in range(1, 301):
        _, _, _, _, info = env.step(np.array([0.2, -0.1, 0.01]) / 2.0)
        assert env.core.yaw_torque[0] == pytest.approx(0.01 * (1 - d**k), rel=1e-12)
        np.testing.assert_allclose(info["torque"], [0.2, -0.1, 0.01 * (1 - d**k)], rtol=0, atol=1e-4)
    unfiltered = QuadSO3TrackEnv(task=_task(actuator={**act.__dict__, "yaw_cutoff": 0.0}), control_dt=1e-3)
    unfiltered.reset(seed=0)
    assert unfiltered.step(np.array([0.2, -0.1, 0.01]) / 2.0)[4]["torque"][2] == pytest.approx(0.01, abs=1e-4)
    with pytest.raises(ValueError, match=r"actuator.yaw_cutoff must lie in \[0, 100\] Hz"):
        tasks.ActuatorModel(yaw_cutoff=-1.0)


@pytest.mark.parametrize(("cutoff", "low", "high"), [(0.0, 1.15, 1.22), (2.0, 0.9, 0.94)])
def test_yaw_noise_raises_the_roll_torque_through_the_lag_unless_low_passed(cutoff, low, high):
    """Open loop, lag 20 ms: a roll command of 0.9 N m with white yaw command noise of 0.09 N m per control step,
    far above the 0.034 N m of yaw authority. Unfiltered, the yaw swings two rotors over their whole range every
    step; the speeds lag and thrust goes as their square, so the mean roll torque rises (about 1.18 N m). The
    2 Hz low-pass keeps it within 4% of the command. Mean over 16 envs x 200 steps."""
    act = tasks.ActuatorModel(enabled=True, time_constant=0.02, yaw_cutoff=cutoff)
    env = QuadSO3TrackVectorEnv(num_envs=16, task=tasks.Task(actuator=act), max_error_angle=None, max_rate=1e3)
    env.reset(seed=0)
    rng, roll = np.random.default_rng(0), []
    for k in range(300):
        action = np.zeros((16, 3))
        action[:, 0], action[:, 2] = 0.45, rng.normal(0.0, 0.045, 16)  # N m / max_torque (2 N m)
        info = env.step(action)[4]
        if k >= 100:
            roll.append(info["torque"][:, 0])
    assert low < np.mean(roll) < high


def test_noise_changes_only_observations():
    zero = np.zeros((40, 3))
    clean_obs, _, clean_states = _run(QuadSO3TrackEnv(task=_task()), zero)
    noisy_obs, _, noisy_states = _run(QuadSO3TrackEnv(task=_task(noise=NOISE)), zero)
    for (R0, W0), (R1, W1) in zip(clean_states, noisy_states, strict=True):
        np.testing.assert_array_equal(R0, R1)
        np.testing.assert_array_equal(W0, W1)
    assert np.abs(noisy_obs[:, 3:6] - clean_obs[:, 3:6]).max() > 0.01
    np.testing.assert_array_equal(noisy_obs[:, 6:], clean_obs[:, 6:])  # the reference is known exactly


def test_noise_statistics_and_bias():
    noise = tasks.SensorNoise(rate_std=0.05, rate_bias=0.03)
    env = QuadSO3TrackEnv(task=_task(noise=noise))
    env.reset(seed=3)
    errors = []
    for _ in range(600):
        obs, *_ = env.step(np.zeros(3))
        errors.append(obs[3:6] - env.core.Omega[0])
    errors = np.array(errors)
    bias = env.core.sensor_bias[0, 3:]
    assert np.linalg.norm(bias) == pytest.approx(0.03)
    np.testing.assert_allclose(errors.mean(axis=0), bias, atol=0.012)
    np.testing.assert_allclose(errors.std(axis=0), 0.05, rtol=0.15)
    assert np.array_equal(env.core.observe(), env.core.observe())  # observing does not advance the noise


@pytest.mark.parametrize("latency", [1, 3, 7])
def test_latency_delays_the_applied_torque_by_whole_physics_steps(latency):
    env = QuadSO3TrackEnv(task=_task(latency=latency), control_dt=1e-3)
    env.reset(seed=0)
    commands = np.random.default_rng(4).uniform(-0.5, 0.5, size=(20, 3))
    applied = [env.step(c)[4]["torque"] for c in commands]
    for k in range(20):
        expected = commands[k - latency] * 2.0 if k >= latency else np.zeros(3)
        np.testing.assert_allclose(applied[k], expected, atol=1e-15)


def test_latency_in_control_steps_of_ten_physics_steps():
    env = QuadSO3TrackEnv(task=_task(latency=4))
    env.reset(seed=0)
    info0 = env.step(np.full(3, 0.5))[4]
    info1 = env.step(np.zeros(3))[4]
    np.testing.assert_allclose(info0["torque"], 0.6 * 1.0)  # 6 of 10 substeps see the new command (1 N m)
    np.testing.assert_allclose(info1["torque"], 0.4 * 1.0)  # and 4 of the next ten still do


def test_disturbance_torque_does_work_on_the_plant():
    """Zero control torque: the change of kinetic energy equals the work of the disturbance, int Omega . tau_d."""
    dist = tasks.Disturbance(constant=(0.05, 0.05), sine_amplitude=(0.02, 0.02))
    env = QuadSO3TrackEnv(task=tasks.Task(disturbance=dist, initial={"rate": (1.0, 1.0)}), control_dt=1e-3)
    env.reset(seed=5)
    core = env.core
    J = core.J_static
    energy0 = dynamics.kinetic_energy(J, core.Omega)[0]
    work = 0.0
    for _ in range(2000):
        W0 = core.Omega.copy()
        info = env.step(np.zeros(3))[4]
        work += 0.5 * (W0[0] + core.Omega[0]) @ info["disturbance_torque"] * 1e-3
    energy1 = dynamics.kinetic_energy(J, core.Omega)[0]
    assert abs(energy1 - energy0) > 1e-3
    np.testing.assert_allclose(energy1 - energy0, work, rtol=1e-4)


def test_impulses_are_pulses_of_the_drawn_magnitude():
    dist = tasks.Disturbance(impulse_rate=2.0, impulse_magnitude=(0.1, 0.1), impulse_duration=0.02)
    env = QuadSO3TrackEnv(task=tasks.Task(disturbance=dist), control_dt=1e-3)
    env.reset(seed=6)
    norms = np.array([np.linalg.norm(env.step(np.zeros(3))[4]["disturbance_torque"]) for _ in range(3000)])
    on = norms > 0
    assert on.any()
    np.testing.assert_allclose(norms[on][norms[on] < 0.15], 0.1, rtol=1e-12)  # single pulses (overlaps add up)
    starts = env.core.disturbance[0, layout.DISTURBANCE.pulse_start.start : layout.DISTURBANCE.pulse_start.stop]
    assert np.sum(on) == pytest.approx(20 * np.sum(starts < 3.0), abs=2 * tasks.MAX_IMPULSES)


def test_same_seed_same_noise_and_disturbances_and_vector_equals_single():
    task = tasks.PRESETS["realistic"]
    actions = np.random.default_rng(7).uniform(-0.2, 0.2, size=(30, 2, 3))
    runs = []
    for _ in range(2):
        venv = QuadSO3TrackVectorEnv(num_envs=2, task=task)
        obs, _ = venv.reset(seed=11)
        runs.append(np.array([obs] + [venv.step(a)[0] for a in actions]))
    np.testing.assert_array_equal(runs[0], runs[1])
    for i in range(2):
        single, _, _ = _run(QuadSO3TrackEnv(task=task), actions[:, i], seed=11 + i)
        np.testing.assert_allclose(runs[0][:, i], single, atol=1e-6)


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: tasks.ActuatorModel(speed_range=(600, 700)), "must contain the hover speed"),
        (lambda: tasks.ActuatorModel(time_constant=0.0), r"actuator.time_constant must lie in \[0.0001, 1\] s"),
        (lambda: tasks.SensorNoise(rate_std=-0.1), r"noise.rate_std must lie in \[0, 5\]"),
        (lambda: tasks.Disturbance(constant=(0.0, 20.0)), "disturbance.constant must satisfy"),
        (lambda: tasks.Disturbance(impulse_rate=-1.0), "disturbance.impulse_rate must lie in"),
        (lambda: tasks.Task(latency=-1), r"latency must be an integer in \[0, 100\]"),
        (lambda: tasks.Task(latency=2.5), "latency must be an integer"),
        (lambda: tasks.Task(latency=(3, 1)), r"or a range \(low, high\) of them, got \(3, 1\)"),
        (lambda: tasks.Task(latency=(0, 101)), "latency must be an integer in"),
        (lambda: tasks.SensorNoise(attitude_std=(0.02, 0.01)), r"noise.attitude_std must satisfy 0.0 <= low <= high"),
        (lambda: tasks.SensorNoise(rate_bias=(0.0, 9.0)), r"noise.rate_bias must satisfy .* <= 5.0 rad/s"),
        (lambda: tasks.ActuatorModel(time_constant=(0.01, 2.0)), r"actuator.time_constant must satisfy"),
    ],
)
def test_invalid_realism_options_raise_named_errors(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_a_gust_steps_the_external_torque_at_its_time():
    """The gust's torque acts from the first physics step that starts at or after its time: the mean disturbance
    over the control step that contains it is the torque times the share of its physics steps from then on."""
    task = tasks.Task(disturbance={"gust_magnitude": (0.1, 0.1), "gust_time": (0.5, 0.5)}, initial={"angle": (0, 0)})
    env = QuadSO3TrackEnv(task=task)  # 10 physics steps of 1 ms per control step
    _, info = env.reset(seed=3)
    assert info["gust_time"] == 0.5
    torque = env.core.disturbance[0, layout.DISTURBANCE.gust_torque.start : layout.DISTURBANCE.gust_torque.stop]
    assert np.linalg.norm(torque) == pytest.approx(0.1, rel=1e-14)
    means = np.array([env.step(np.zeros(3))[4]["disturbance_torque"] for _ in range(60)])
    np.testing.assert_array_equal(means[:50], 0.0)  # steps 0 ... 49 end at 0.5 s
    np.testing.assert_allclose(means[50:], np.broadcast_to(torque, (10, 3)), rtol=1e-15)
    env = QuadSO3TrackEnv(task=task.replace({"disturbance": {"gust_time": (0.5035, 0.5035)}}))
    env.reset(seed=3)
    means = np.array([env.step(np.zeros(3))[4]["disturbance_torque"] for _ in range(51)])
    np.testing.assert_allclose(means[50], 0.6 * torque, rtol=1e-12)  # physics steps from 0.504 s: 6 of 10
    assert QuadSO3TrackEnv(task="full").reset(seed=0)[1]["gust_time"] == np.inf


def test_a_gust_has_the_magnitude_drawn_whatever_the_axis_scale():
    """With yaw scaled by 0.1, the gust's direction leans away from yaw but its magnitude is the one drawn: over
    2000 draws every |torque| is in [0.05, 0.2] N m and the extremes come within 1e-3 N m of its ends. By hand for
    one generator: the torque is ``(0.05 + 0.15 u) n_s / |n_s|`` with ``u`` the gust's second uniform and ``n_s``
    its three normals times (1, 1, 0.1)."""
    dist = tasks.Disturbance(gust_magnitude=(0.05, 0.2), axis_scale=(1.0, 1.0, 0.1))
    params = dist.sample([np.random.default_rng(s) for s in range(2000)])
    gust = params[:, layout.DISTURBANCE.gust_torque.start : layout.DISTURBANCE.gust_torque.stop]
    norms = np.linalg.norm(gust, axis=1)
    assert norms.min() >= 0.05 - 1e-15 and norms.max() <= 0.2 + 1e-15
    assert norms.min() < 0.05 + 1e-3 and norms.max() > 0.2 - 1e-3
    rng = np.random.default_rng(7)  # the draws of Disturbance.sample, in its order, up to the gust's
    rng.random(1), rng.standard_normal(3), rng.random(3), rng.integers(0, 2, size=3), rng.random(6)
    u, n = rng.random(2), rng.standard_normal(3) * (1.0, 1.0, 0.1)
    np.testing.assert_allclose(gust[7], (0.05 + 0.15 * u[1]) * n / np.linalg.norm(n), rtol=1e-14)
    with pytest.raises(ValueError, match="disturbance.gust_magnitude needs an axis_scale"):
        tasks.Disturbance(gust_magnitude=(0.05, 0.2), axis_scale=(0.0, 0.0, 0.0))


def test_a_gust_does_work_on_the_plant_and_vector_resets_report_it():
    """Zero control torque, a gust from a random time: the change of kinetic energy equals the work of the
    disturbance, int Omega . tau_d (as for the other disturbances)."""
    task = tasks.Task(
        disturbance={"gust_magnitude": (0.05, 0.2), "gust_time": (0.02, 0.08)}, initial={"rate": (1.0, 1.0)}
    )
    env = QuadSO3TrackEnv(task=task, control_dt=1e-3)
    _, info = env.reset(seed=5)
    assert 0.02 <= info["gust_time"] <= 0.08
    core = env.core
    energy0 = dynamics.kinetic_energy(core.J_static, core.Omega)[0]
    work = 0.0
    for _ in range(200):
        W0 = core.Omega[0].copy()
        _, _, _, _, step = env.step(np.zeros(3))
        work += 0.5 * (W0 + core.Omega[0]) @ step["disturbance_torque"] * 1e-3
    change = dynamics.kinetic_energy(core.J_static, core.Omega)[0] - energy0
    assert change == pytest.approx(work, rel=1e-4)
    _, infos = QuadSO3TrackVectorEnv(num_envs=3, task=task).reset(seed=5)
    assert infos["gust_time"][0] == info["gust_time"] and infos["_gust_time"].all()


def test_a_rotor_fault_scales_one_rotors_thrust_and_drag_from_its_time():
    """One physics step per control step: before the fault the applied torque is the mixing of the squared rotor
    speeds (eq 11), from the first step that starts at or after the fault time that of the speeds weighted by the
    rotors' efficiencies, one of which is 1 - loss."""
    actuator = {"enabled": True, "fault_loss": (0.3, 0.3), "fault_time": (0.05, 0.05)}
    env = QuadSO3TrackEnv(task=_task(actuator=actuator), control_dt=1e-3)
    _, info = env.reset(seed=4)
    assert info["rotor_fault_time"] == 0.05
    efficiency = env.core.rotor_efficiency[0].copy()
    assert sorted(efficiency.tolist()) == pytest.approx([0.7, 1.0, 1.0, 1.0], abs=1e-15)
    rng, a = np.random.default_rng(4), ACTUATOR
    for k in range(100):
        _, _, _, _, step = env.step(rng.uniform(-0.5, 0.5, size=3))
        speed_sq = env.core.rotor_speed[0] ** 2 * (efficiency if k >= 50 else 1.0)
        mixed = dynamics.mix(speed_sq[None], a.thrust_coeff, a.arm, a.drag_ratio)[0]
        np.testing.assert_allclose(step["torque"], mixed, rtol=0, atol=1e-15)
    with pytest.raises(ValueError, match="actuator.fault_loss needs the rotor model"):
        tasks.ActuatorModel(fault_loss=(0.2, 0.5))
    assert QuadSO3TrackEnv(task="realistic").reset(seed=0)[1]["rotor_fault_time"] == np.inf


# -- levels drawn per episode ----------------------------------------------------------------------------------------

LEVELS = {
    "noise": {"attitude_std": (0.001, 0.02), "rate_std": (0.005, 0.1), "attitude_bias": (0.0, 0.01),
              "rate_bias": (0.0, 0.05)},
    "actuator": {"enabled": True, "time_constant": (0.01, 0.05)},
    "latency": (0, 6),
}  # fmt: skip


def test_a_single_value_and_the_range_of_one_value_give_the_same_episodes():
    """A level given as one value draws nothing; a range of zero width neither: the same episodes, bit for bit."""
    actions = np.random.default_rng(0).uniform(-0.2, 0.2, size=(25, 3))
    fixed = {"noise": {"attitude_std": 0.01, "rate_bias": 0.03}, "actuator": {"enabled": True}, "latency": 3}
    ranges = {"noise": {"attitude_std": (0.01, 0.01), "rate_bias": [0.03, 0.03]},
              "actuator": {"enabled": True, "time_constant": (0.02, 0.02)}, "latency": (3, 3)}  # fmt: skip
    a, _, _ = _run(QuadSO3TrackEnv(task=_task(**fixed)), actions)
    b, _, _ = _run(QuadSO3TrackEnv(task=_task(**ranges)), actions)
    np.testing.assert_array_equal(a, b)
    assert repr(_task(**fixed)).count("latency=3") == 1  # a single value stays a number (the suite digest too)


def test_levels_are_drawn_per_episode_from_their_ranges():
    env = QuadSO3TrackVectorEnv(num_envs=64, task=_task(**LEVELS))
    env.reset(seed=2)
    core = env.core
    std, bias = core.noise_std, core.sensor_bias
    assert np.all((std[:, 0] >= 0.001) & (std[:, 0] <= 0.02)) and np.all((std[:, 1] >= 0.005) & (std[:, 1] <= 0.1))
    assert np.ptp(std[:, 0]) > 0.01 and np.ptp(std[:, 1]) > 0.05  # spread over the range
    assert np.all(np.linalg.norm(bias[:, :3], axis=1) <= 0.01 + 1e-15)
    assert np.all(np.linalg.norm(bias[:, 3:], axis=1) <= 0.05 + 1e-15)
    assert set(core.latency.astype(int)) == set(range(7))  # every whole number of the range, both ends included
    assert core.command_queue.shape[0] == 7  # one slot more than the largest latency
    lag = -core.physics_dt / np.log(core.lag_decay)  # the time constants back
    assert np.all((lag >= 0.01 - 1e-12) & (lag <= 0.05 + 1e-12)) and np.ptp(lag) > 0.02
    again = QuadSO3TrackVectorEnv(num_envs=64, task=_task(**LEVELS))
    again.reset(seed=2)
    np.testing.assert_array_equal(again.core.noise_std, std)  # a seed fixes the levels


def test_each_episode_has_its_own_latency():
    """Envs of one batch with different latencies delay the command by their own number of physics steps."""
    task = _task(latency=(0, 5))
    env = QuadSO3TrackVectorEnv(num_envs=24, task=task, control_dt=1e-3)
    env.reset(seed=1)
    latency = env.core.latency.astype(int)
    assert set(latency) == set(range(6))
    commands = np.random.default_rng(4).uniform(-0.5, 0.5, size=(15, 24, 3))
    applied = np.array([env.step(c)[4]["torque"] for c in commands])
    for i, d in enumerate(latency):
        expected = np.vstack((np.zeros((d, 3)), commands[: 15 - d, i])) * 2.0
        np.testing.assert_allclose(applied[:, i], expected, atol=1e-15)


@pytest.mark.parametrize("physics_dt", [1e-3, 2e-3, 4e-3])
def test_a_latency_is_a_time_whatever_the_physics_step(physics_dt):
    """The task's latency is in ms: 4 ms is 4, 2 or 1 physics steps of 1, 2 or 4 ms, so a command takes effect 4 ms
    after it is issued at each of them."""
    env = QuadSO3TrackVectorEnv(num_envs=2, task=_task(latency=4), physics_dt=physics_dt, control_dt=physics_dt)
    env.reset(seed=1)
    delay = round(4e-3 / physics_dt)
    assert set(env.core.latency.astype(int)) == {delay} and env.core.command_queue.shape[0] == delay + 1
    commands = np.random.default_rng(5).uniform(-0.5, 0.5, size=(12, 2, 3))
    applied = np.array([env.step(c)[4]["torque"] for c in commands])
    expected = np.concatenate((np.zeros((delay, 2, 3)), commands[: 12 - delay])) * 2.0
    np.testing.assert_allclose(applied, expected, atol=1e-15)


def test_each_episode_has_its_own_noise_level_and_rotor_lag():
    """The measured rates' white noise has each episode's standard deviation; each episode's rotors follow a step
    of the command with their own time constant."""
    task = _task(noise={"rate_std": (0.01, 0.2)}, initial={"angle": (0, 0), "rate": (0, 0)})
    env = QuadSO3TrackVectorEnv(num_envs=6, task=task)
    env.reset(seed=3)
    errors = []
    for _ in range(800):
        obs, *_ = env.step(np.zeros((6, 3)))
        errors.append(obs[:, 3:6] - env.core.Omega)
    np.testing.assert_allclose(np.std(errors, axis=(0, 2)), env.core.noise_std[:, 1], rtol=0.06)
    lagged = _task(actuator={"enabled": True, "time_constant": (0.005, 0.1)}, initial={"angle": (0, 0), "rate": (0, 0)})
    env = QuadSO3TrackVectorEnv(num_envs=4, task=lagged, control_dt=1e-3)
    env.reset(seed=0)
    decay = env.core.lag_decay.copy()
    assert np.ptp(-env.core.physics_dt / np.log(decay)) > 0.03  # time constants far apart
    roll = np.array([env.step(np.tile([0.01, 0.0, 0.0], (4, 1)))[4]["torque"][:, 0] for _ in range(200)])
    # the speeds approach their targets as 1 - decay^m after m steps; near hover the torque follows them linearly
    m = np.arange(1, 201)[:, None]
    np.testing.assert_allclose(roll / 0.02, 1 - decay[None, :] ** m, atol=0.01)
