"""The Gymnasium environments: API conformance, determinism, vector env = N single envs, autoreset, rewards."""

import copy
import pickle
import re
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode

import quad_env
from quad_env import dynamics, inertia, so3, vector_env
from quad_env.core import OBS_LAYOUT, PRIVILEGED_LAYOUT
from quad_env.env import QuadSO3TrackEnv
from quad_env.metrics import error_function, geodesic_angle
from quad_env.sim import layout
from quad_env.vector_env import QuadSO3TrackVectorEnv


def _actions(seed, steps, n=None):
    rng = np.random.default_rng(seed)
    shape = (steps, 3) if n is None else (steps, n, 3)
    return rng.uniform(-0.3, 0.3, size=shape)


@pytest.mark.parametrize("env_id", list(quad_env.ENV_IDS))
def test_gymnasium_check_env_passes_without_warnings(env_id):
    env = gym.make(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
    assert env.spec.max_episode_steps == quad_env.MAX_EPISODE_STEPS


def test_module_prefixed_id_and_make_vec():
    env = gym.make("quad_env:QuadSO3Track-v0")
    assert isinstance(env.unwrapped, QuadSO3TrackEnv)
    envs = gym.make_vec("QuadSO3Track-Payload-v0", num_envs=3)
    assert isinstance(envs, QuadSO3TrackVectorEnv)
    assert envs.core.max_episode_steps == quad_env.MAX_EPISODE_STEPS
    assert envs.observation_space.shape == (3, 15)


def _run_single(seed, actions, **kwargs):
    env = QuadSO3TrackEnv(**kwargs)
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for a in actions:
        obs, *_ = env.step(a)
        out.append(obs)
    return np.array(out)


def test_same_seed_same_episode_single():
    actions = _actions(0, 30)
    a = _run_single(3, actions)
    b = _run_single(3, actions)
    c = _run_single(4, actions)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


def test_vector_env_equals_n_single_envs():
    n, steps = 4, 25
    actions = _actions(1, steps, n)
    venv = QuadSO3TrackVectorEnv(num_envs=n, task="full")
    obs, _ = venv.reset(seed=10)
    vec = [obs]
    for a in actions:
        obs, *_ = venv.step(a)
        vec.append(obs)
    vec = np.array(vec)
    for i in range(n):
        single = _run_single(10 + i, actions[:, i], task="full")
        np.testing.assert_allclose(vec[:, i], single, rtol=0, atol=1e-6)


def test_same_seed_same_episodes_vector():
    actions = _actions(2, 10, 3)
    runs = []
    for _ in range(2):
        venv = QuadSO3TrackVectorEnv(num_envs=3, task="payload")
        obs, _ = venv.reset(seed=5)
        seq = [obs] + [venv.step(a)[0] for a in actions]
        runs.append(np.array(seq))
    np.testing.assert_array_equal(runs[0], runs[1])


def test_next_step_autoreset():
    venv = QuadSO3TrackVectorEnv(num_envs=2, task="nominal", max_episode_steps=5)
    single = QuadSO3TrackEnv(task="nominal")
    venv.reset(seed=0)
    single.reset(seed=0)
    zero = np.zeros((2, 3))
    for k in range(5):
        obs, reward, term, trunc, info = venv.step(zero)
        assert not term.any()
        assert trunc.all() == (k == 4)
    # The next step resets: first observation of the next episode, reward 0, no flags, action ignored.
    obs, reward, term, trunc, info = venv.step(np.ones((2, 3)))
    np.testing.assert_array_equal(reward, 0.0)
    assert not term.any() and not trunc.any()
    assert not info["_error_function"].any()
    second_episode_obs, _ = single.reset()  # the single env's generator continues like env 0's
    np.testing.assert_allclose(obs[0], second_episode_obs, atol=1e-7)
    # And the step after that is a normal step again.
    _, reward, *_ = venv.step(zero)
    assert np.all(reward < 0)


def test_same_step_autoreset():
    venv = QuadSO3TrackVectorEnv(
        num_envs=2, task="nominal", max_episode_steps=5, autoreset_mode=AutoresetMode.SAME_STEP
    )
    assert venv.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    venv.reset(seed=0)
    for _ in range(4):
        obs, _, _, trunc, info = venv.step(np.zeros((2, 3)))
        assert "final_obs" not in info
    last_core_obs = venv.core.observe()
    obs, reward, term, trunc, info = venv.step(np.zeros((2, 3)))
    assert trunc.all() and not term.any()
    assert info["_final_obs"].all() and info["_final_info"].all()
    final = np.stack(info["final_obs"])
    assert not np.allclose(final, last_core_obs)  # it is the observation after the last step...
    assert np.all(reward < 0)
    np.testing.assert_allclose(obs, venv.core.observe())  # ...and the returned one is the reset observation
    assert venv.core.time[0] == 0.0
    assert "error_function" in info["final_info"]


def test_partial_reset_mask():
    venv = QuadSO3TrackVectorEnv(num_envs=3, task="nominal")
    obs0, _ = venv.reset(seed=0)
    for _ in range(3):
        venv.step(np.zeros((3, 3)))
    obs, _ = venv.reset(options={"reset_mask": np.array([False, True, False])})
    assert venv.core.time[1] == 0.0 and venv.core.time[0] > 0.0


def test_observations_stay_in_space_over_long_random_rollouts():
    venv = QuadSO3TrackVectorEnv(num_envs=16, task="full", max_episode_steps=300)
    obs, _ = venv.reset(seed=123)
    rng = np.random.default_rng(0)
    space = venv.single_observation_space
    ends = 0
    for _ in range(700):
        obs, _, term, trunc, _ = venv.step(rng.uniform(-1, 1, size=(16, 3)))
        assert all(space.contains(o) for o in obs)
        ends += int(term.sum() + trunc.sum())
    assert ends > 16  # episodes ended and were reset along the way


def test_reward_is_the_sum_of_its_terms_and_error_matches_metrics():
    env = QuadSO3TrackEnv(task="payload")
    env.reset(seed=1)
    for a in _actions(3, 20):
        _, reward, _, _, info = env.step(a)
        terms = [v for k, v in info.items() if k.startswith("reward_")]
        assert len(terms) == 4
        assert reward == pytest.approx(sum(terms), abs=1e-12)
        R_d = so3.exp(env.core.reference()[0][0])
        assert info["error_function"] == pytest.approx(float(error_function(R_d, env.core.R[0])), abs=1e-15)
        assert info["geodesic_angle"] == pytest.approx(float(geodesic_angle(R_d, env.core.R[0])), abs=1e-15)
        assert info["reward_tracking"] == pytest.approx(-50.0 * info["error_function"])


def test_observation_contents():
    env = QuadSO3TrackEnv(task="through_pi", privileged=True)
    obs, _ = env.reset(seed=2)
    core = env.core
    zeta_d, Omega_d, Omega_d_dot = (x[0] for x in core.reference())
    np.testing.assert_allclose(obs[OBS_LAYOUT["zeta_d"]], zeta_d, atol=1e-6)
    np.testing.assert_allclose(obs[OBS_LAYOUT["Omega_d"]], Omega_d, atol=1e-6)
    np.testing.assert_allclose(obs[OBS_LAYOUT["Omega_d_dot"]], Omega_d_dot, atol=1e-5)
    zeta = obs[OBS_LAYOUT["zeta"]].astype(np.float64)
    np.testing.assert_allclose(so3.exp(zeta), core.R[0], atol=1e-6)
    assert np.linalg.norm(zeta - zeta_d) <= np.pi + 1e-6  # the branch nearest the reference
    J = core.J_static[0]
    np.testing.assert_allclose(
        obs[PRIVILEGED_LAYOUT["J"]], [J[0, 0], J[1, 1], J[2, 2], J[0, 1], J[0, 2], J[1, 2]], rtol=1e-6
    )
    assert QuadSO3TrackEnv().observation_space.shape == (15,)  # privileged is off by default


def test_the_privileged_external_torque_is_the_disturbance_acting_now():
    """``disturbance``: the task's external torque at the observation's time (``quad_env.dynamics``' reference
    formula, float32), from the reset on; 0 where the task has none."""
    env = QuadSO3TrackVectorEnv(num_envs=4, task="real", privileged=True)
    obs, _ = env.reset(seed=3)
    core, sl = env.core, PRIVILEGED_LAYOUT["disturbance"]
    for step in range(40):
        expected = dynamics.disturbance_torque(core.time, core.disturbance, core.task.disturbance.impulse_duration)
        np.testing.assert_allclose(obs[:, sl], expected, rtol=1e-6, atol=1e-9)
        if step == 0:
            assert np.abs(expected).min() > 0  # (the task has a disturbance)
        obs, *_ = env.step(np.zeros((4, 3), dtype=np.float32))
    quiet = QuadSO3TrackVectorEnv(num_envs=2, task="nominal", privileged=True)
    obs, _ = quiet.reset(seed=3)
    assert np.array_equal(quiet.step(np.zeros((2, 3), dtype=np.float32))[0][:, sl], np.zeros((2, 3)))


def test_action_is_clipped_and_scaled_and_nan_rejected():
    env = QuadSO3TrackEnv(task="nominal", max_torque=(1.0, 2.0, 3.0))
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([5.0, -5.0, 0.5]))
    np.testing.assert_allclose(info["torque"], [1.0, -2.0, 1.5])
    with pytest.raises(ValueError, match="action must be finite"):
        env.step(np.array([np.nan, 0.0, 0.0]))
    with pytest.raises(ValueError, match=r"action must have shape \(3,\)"):
        env.step(np.zeros(4))


def test_termination_on_large_attitude_error():
    env = QuadSO3TrackEnv(task="nominal", max_error_angle=0.5)
    env.reset(seed=0)
    for _ in range(200):
        _, reward, terminated, _, info = env.step(np.ones(3))
        if terminated:
            assert info["geodesic_angle"] > 0.5
            assert info["reward_termination"] == -100.0
            break
    else:
        pytest.fail("full torque never drove the attitude error past max_error_angle")


def test_termination_on_rate_limit():
    env = QuadSO3TrackEnv(task="nominal", max_rate=3.0, max_error_angle=None)
    env.reset(seed=0)
    terminated = False
    for _ in range(300):
        _, _, terminated, _, _ = env.step(np.ones(3))
        if terminated:
            break
    assert terminated and np.linalg.norm(env.core.Omega[0]) > 3.0


def test_presets_reproduce_the_paper_configurations():
    env = QuadSO3TrackEnv(task="sim3_scenario2")
    env.reset(seed=0)
    np.testing.assert_allclose(env.core.J_static[0] - inertia.J0, inertia.PRINTED_DELTA_J["scenario2"], atol=5e-5)
    env.reset(options={"task": "sim3_scenario3"})
    np.testing.assert_allclose(env.core.J_static[0] - inertia.J0, inertia.PRINTED_DELTA_J["scenario3"], atol=5e-5)
    env.reset(options={"task": "sim4_liquid"})
    np.testing.assert_allclose(env.unwrapped.nominal_inertia, 0.8 * inertia.J0)
    np.testing.assert_allclose(env.core.J_static[0], inertia.J0)  # the plant keeps J0; the controller is told 0.8 J0
    liq = inertia.SIM4_LIQUID
    np.testing.assert_allclose(
        env.core.liquid[0], [liq.mass, liq.r_max, liq.tau, liq.omega, liq.phase, liq.height, liq.radius, 0.0]
    )
    obs, _ = env.reset(options={"task": "sim1_nominal"})
    np.testing.assert_allclose(obs[OBS_LAYOUT["zeta"]], 0.0, atol=1e-7)  # the paper starts at rest at zeta = 0
    np.testing.assert_allclose(obs[OBS_LAYOUT["Omega"]], 0.0)


def test_reset_options_override_task_fields():
    env = QuadSO3TrackEnv(task="nominal")
    env.reset(seed=0, options={"task": {"payload": {"kind": "scenario", "scenario": "scenario2"}}})
    np.testing.assert_allclose(env.core.J_static[0] - inertia.J0, inertia.SCENARIOS["scenario2"].inertia())
    assert env.task.reference.kind == "random_smooth"  # other fields of the current task are kept


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"task": "no_such_task"}, "unknown task 'no_such_task'; presets: sim1_nominal"),
        ({"physics_dt": 0.0}, r"physics_dt must lie in \[1e-05, 0.01\] s"),
        ({"control_dt": 0.0105}, "control_dt must be a whole multiple"),
        ({"max_torque": -1.0}, r"max_torque\[0\] must lie in \[1e-06, 100\] N m"),
        ({"max_torque": 1e30}, r"max_torque\[0\] must lie in \[1e-06, 100\] N m, got 1e\+30"),
        ({"max_torque": float("nan")}, r"max_torque\[0\] must be finite"),
        ({"max_torque": "2"}, r"max_torque\[0\] must be a number in \[1e-06, 100\] N m, got '2' \(str\)"),
        ({"max_torque": (1.0, 2.0)}, "max_torque must be one number or three"),
        ({"max_rate": "30"}, "max_rate must be a number"),
        ({"physics_dt": "0.001"}, "physics_dt must be a number"),
        ({"max_error_angle": "1.0"}, "max_error_angle must be a number"),
        ({"max_episode_steps": 2.5}, "max_episode_steps must be an integer >= 1"),
        ({"privileged": "no"}, r"privileged must be True or False, got 'no' \(str\)"),
        ({"reward_weights": {"tracking": "50"}}, "reward_weights.tracking must be a number"),
        ({"task": {"payload": {"kind": "random", "p_liquid": "0.5"}}}, "payload.p_liquid must be a number in"),
        ({"task": {"actuator": {"enabled": "no"}}}, "actuator.enabled must be True or False"),
        ({"task": {"noise": {"rate_std": "0.1"}}}, "noise.rate_std must be a number"),
        (
            {"task": {"payload": {"kind": "random_box", "mass": (0.0, 0.7)}}},
            r"payload.mass must satisfy 0.0 <= low",
        ),
        ({"task": {"payload": {"kind": "teapot"}}}, "payload.kind must be one of"),
        ({"task": {"nominal_factor": 0.3}}, r"nominal_factor must lie in \[0.5, 1.5\]"),
        ({"task": {"payload": {"colour": "red"}}}, "unknown key task.payload.colour; valid keys:"),
        ({"task": {"reference": {"kind": "paper", "params": {"speed": 2}}}}, "reference.params for kind 'paper'"),
        ({"task": {"initial": {"angle": (0.0, 2.0)}}}, "reaches max_error_angle"),
        ({"reward_weights": {"tracking": -1.0}}, r"reward_weights.tracking must lie in \[0, 1e\+06\]"),
        ({"reward_weights": {"speed": 1.0}}, "unknown reward weight 'speed'"),
        ({"render_mode": "human"}, "render_mode must be one of"),
        ({"task": {"name": 123}}, "task.name must be a non-empty string, got 123"),
        ({"task": {"name": " "}}, "task.name must be a non-empty string, got ' '"),
    ],
)
def test_bad_input_raises_a_named_error(kwargs, match):
    with pytest.raises(ValueError, match=match):
        QuadSO3TrackEnv(**kwargs)


def test_bad_reset_option_raises():
    env = QuadSO3TrackEnv()
    with pytest.raises(ValueError, match="unknown reset option 'speed'"):
        env.reset(options={"speed": 1})


def test_vector_env_refuses_a_step_before_reset():
    env = QuadSO3TrackVectorEnv(num_envs=2)
    with pytest.raises(ResetNeeded, match="call reset"):
        env.step(np.zeros((2, 3)))


def test_a_single_env_refuses_a_step_before_reset():
    env = QuadSO3TrackEnv()
    with pytest.raises(ResetNeeded, match=r"call reset\(\) before step\(\)"):
        env.step(np.zeros(3))
    env.reset(seed=0)
    env.step(np.zeros(3))  # (then it steps)


@pytest.mark.parametrize("num_envs", [10**9, vector_env.MAX_NUM_ENVS + 1, 0, -3, True, False, 2.0, "4", None])
def test_num_envs_is_an_integer_up_to_a_cap(num_envs, monkeypatch):
    def build(*args, **kwargs):
        raise AssertionError("the envs were built")  # (instead of filling the memory when the check is gone)

    monkeypatch.setattr(vector_env, "make_core", build)
    message = rf"^num_envs must be an integer in \[1, 1048576\] \(MAX_NUM_ENVS\), got {re.escape(repr(num_envs))}$"
    with pytest.raises(ValueError, match=message):
        gym.make_vec("QuadSO3Track-v0", num_envs=num_envs)


def test_num_envs_up_to_the_cap_are_built(monkeypatch):
    assert vector_env.MAX_NUM_ENVS == 2**20
    monkeypatch.setattr(vector_env, "MAX_NUM_ENVS", 3)  # (a cap that a test can reach)
    assert gym.make_vec("QuadSO3Track-v0", num_envs=np.int64(3)).num_envs == 3
    with pytest.raises(ValueError, match=r"num_envs must be an integer in \[1, 3\]"):
        gym.make_vec("QuadSO3Track-v0", num_envs=4)


def test_a_first_reset_resets_every_env_whatever_its_mask():
    full, partial = QuadSO3TrackVectorEnv(3, task="nominal"), QuadSO3TrackVectorEnv(3, task="nominal")
    expected, _ = full.reset(seed=5)
    obs, info = partial.reset(seed=5, options={"reset_mask": np.array([False, True, False])})
    np.testing.assert_array_equal(obs, expected)  # no env left at a zero state
    assert np.abs(obs).min(axis=1).max() > 0 and info["_gust_time"].all()
    partial.step(np.zeros((3, 3)))
    partial.reset(options={"reset_mask": np.array([False, True, False])})  # later resets follow the mask
    assert list(partial.core.steps) == [1, 0, 1]


@pytest.mark.parametrize(
    ("seed", "message"),
    [
        ([0, -1], r"seed\[1\] must be an integer >= 0 or None, got -1"),
        ([0, "1"], r"seed\[1\] must be an integer >= 0 or None, got '1'"),
        ([True, 1], r"seed\[0\] must be an integer >= 0 or None, got True"),
        (-3, r"seed must be an integer >= 0, a list of them \(or None\) or None, got -3"),
        ("7", r"seed must be an integer >= 0, a list of them \(or None\) or None, got '7'"),
        ([0], r"seed list must have 2 entries, got 1"),
    ],
)
def test_vector_seeds_are_checked_by_name(seed, message):
    with pytest.raises(ValueError, match=message):
        QuadSO3TrackVectorEnv(2).reset(seed=seed)


def test_complex_actions_are_refused():
    env = QuadSO3TrackEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action must be real"):
        env.step(np.array([1j, 0.0, 0.0]))
    envs = QuadSO3TrackVectorEnv(num_envs=2)
    envs.reset(seed=0)
    with pytest.raises(ValueError, match="action must be real"):
        envs.step(np.zeros((2, 3), dtype=complex))


@pytest.mark.parametrize("control_dt", [0.01, 0.02])
def test_render_fps_is_the_control_rate(control_dt):
    env = gym.make("QuadSO3Track-v0", control_dt=control_dt, render_mode="rgb_array")
    assert env.metadata["render_fps"] == pytest.approx(1.0 / control_dt)


def test_render_rgb_array():
    env = QuadSO3TrackEnv(task="payload", render_mode="rgb_array")
    env.reset(seed=0)
    env.step(np.zeros(3))
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.std() > 0  # something is drawn
    assert QuadSO3TrackEnv().render() is None


def test_env_pickles_and_copies():
    env = QuadSO3TrackEnv(task="liquid")
    env.reset(seed=0)
    clone = pickle.loads(pickle.dumps(env))
    twin = copy.deepcopy(env)
    a = np.array([0.1, -0.2, 0.05])
    obs = env.step(a)[0]
    np.testing.assert_array_equal(obs, clone.step(a)[0])
    np.testing.assert_array_equal(obs, twin.step(a)[0])
    for copied in (clone, twin):  # the state arrays are views of the buffers the kernels write, as in the original
        np.testing.assert_array_equal(copied.core.R, env.core.R)
        np.testing.assert_array_equal(copied.core.steps, env.core.steps)
        assert np.shares_memory(copied.core.Omega, copied.core._state)


def test_state_buffer_layout_is_the_kernels():
    """The named state arrays and the views the compiled code takes of the same buffer (``layout.view``) are the
    same memory, and the fields tile the buffer."""
    core = QuadSO3TrackVectorEnv(num_envs=3, task="realistic").core
    end = core._state.__array_interface__["data"][0]
    for name, field in layout.STATE._asdict().items():
        named, view = getattr(core, name), layout.view(core._state, 3, field)
        assert view.shape == named.shape == (3, *field.shape), name
        assert view.__array_interface__["data"][0] == named.__array_interface__["data"][0] == end, name
        assert np.shares_memory(named, core._state), name
        end += named.nbytes
    assert end == core._state.__array_interface__["data"][0] + core._state.nbytes
    for name, row in layout.COUNTERS._asdict().items():
        assert np.shares_memory(getattr(core, name), core._counters[row]), name


@pytest.mark.parametrize("num_envs", [3, 300])
def test_fast_bodies_take_the_closed_forms_through_the_env(num_envs):
    """A physics step of 10 ms at 15-20 rad/s leaves the series' range: the control step hands those blocks to
    the closed-form path and then completes. The bodies move as dynamics.step moves them (zero torque, constant
    inertia), time and counters advance once."""
    task = {"initial": {"rate": (15.0, 20.0), "at_rest": False}}
    env = QuadSO3TrackVectorEnv(
        num_envs, task=task, physics_dt=1e-2, control_dt=5e-2, max_rate=100.0, max_error_angle=None
    )
    env.reset(seed=11)
    core = env.core
    R, W, J = core.R.copy(), core.Omega.copy(), core.J_static.copy()
    for _ in range(3):
        obs, _, _, _, info = env.step(np.zeros((num_envs, 3), dtype=np.float32))
        for _ in range(5):
            R, W = dynamics.step(R, W, np.zeros((num_envs, 3)), J, 1e-2)
    np.testing.assert_allclose(core.R, R, rtol=0, atol=1e-13)
    np.testing.assert_allclose(core.Omega, W, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(info["time"], 0.15, rtol=1e-15)
    assert (core.steps == 3).all() and np.isfinite(obs).all()


@pytest.mark.parametrize("num_envs", [70, 300])  # a partial block; the multi-threaded kernels
def test_liquid_bodies_move_as_the_step_with_the_liquid_inertia(num_envs):
    """About half of the `full` task's bodies carry a liquid, mixed within each block of the integrator. The
    control step's inertia at the RK4 stage times (one loop over a block, the phase moved on by the addition
    formulas) gives the motion of dynamics.step with J(t) and Jdot(t) from the liquid's formulas at those times,
    and the bodies with a box their constant inertia."""
    env = QuadSO3TrackVectorEnv(num_envs, task="full", max_rate=100.0, max_error_angle=None)
    env.reset(seed=5)
    core, h = env.core, env.core.physics_dt
    assert 0 < core.has_liquid.sum() < num_envs
    actions = np.random.default_rng(2).uniform(-0.5, 0.5, size=(3, num_envs, 3)).astype(np.float32)
    R, W = core.R.copy(), core.Omega.copy()
    for action in actions:
        t0, torque = core.time.copy(), core.torque(action)
        env.step(action)
        for k in range(core.n_substeps):
            J, J_dot = core.inertia(t0 + k * h + np.array([0.0, 0.5 * h, h])[:, None])  # (3, N, 3, 3)
            R, W = dynamics.step(R, W, torque, J, h, J_dot)
    np.testing.assert_allclose(core.R, R, rtol=0, atol=1e-12)
    np.testing.assert_allclose(core.Omega, W, rtol=1e-12, atol=1e-12)
