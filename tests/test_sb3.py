"""Stable-Baselines3 integration: env checker, the SB3VecEnv adapter, VecNormalize on top, a PPO smoke run."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
torch = pytest.importorskip("torch")

from gymnasium.vector import AutoresetMode  # noqa: E402
from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.env_checker import check_env  # noqa: E402
from stable_baselines3.common.vec_env import VecEnv, VecMonitor, VecNormalize  # noqa: E402

import quad_env  # noqa: E402
from quad_env.env import QuadSO3TrackEnv  # noqa: E402
from quad_env.vector_env import QuadSO3TrackVectorEnv  # noqa: E402
from train.sb3_vec import SB3VecEnv, make_sb3_vec_env  # noqa: E402

NOMINAL = "QuadSO3Track-Nominal-v0"


def native(env_id: str, n: int, **kwargs) -> QuadSO3TrackVectorEnv:
    return gym.make_vec(
        env_id, num_envs=n, vectorization_mode="vector_entry_point", autoreset_mode=AutoresetMode.SAME_STEP, **kwargs
    )


def actions_seq(n_steps: int, n_envs: int, seed: int = 123) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1, 1, (n_steps, n_envs, 3)).astype(np.float32)


# -- SB3's env checker ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("wrapped", [False, True], ids=["unwrapped", "make"])
@pytest.mark.parametrize("env_id", list(quad_env.ENV_IDS))
def test_check_env_no_warnings(env_id, wrapped):
    env = gym.make(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env if wrapped else env.unwrapped)
    env.close()


# -- the adapter ---------------------------------------------------------------------------------------------------


def test_spaces_shapes_dtypes():
    env = make_sb3_vec_env(NOMINAL, n_envs=3, seed=0, monitor=False)
    assert isinstance(env, SB3VecEnv) and isinstance(env, VecEnv) and env.num_envs == 3
    assert env.observation_space == env.venv.single_observation_space and env.observation_space.shape == (15,)
    assert env.action_space.shape == (3,) and env.render_mode is None
    obs = env.reset()
    assert obs.shape == (3, 15) and obs.dtype == np.float32
    assert all(env.observation_space.contains(o) for o in obs)
    obs, rewards, dones, infos = env.step(np.zeros((3, 3), dtype=np.float32))
    assert obs.shape == (3, 15) and obs.dtype == np.float32
    assert rewards.shape == (3,) and rewards.dtype == np.float32
    assert dones.shape == (3,) and dones.dtype == np.bool_ and not dones.any()
    assert isinstance(infos, list) and len(infos) == 3
    for info in infos:
        assert isinstance(info["error_function"], float) and isinstance(info["time"], float)
        assert info["torque"].shape == (3,)
        assert info["TimeLimit.truncated"] is False and "terminal_observation" not in info
        assert not any(k.startswith("_") for k in info)
    env.close()

    privileged = make_sb3_vec_env(NOMINAL, n_envs=2, monitor=False, privileged=True)
    assert privileged.reset().shape == (2, 34) and privileged.observation_space.shape == (34,)


def test_requires_same_step():
    with pytest.raises(ValueError, match="SAME_STEP"):
        SB3VecEnv(QuadSO3TrackVectorEnv(2))
    with pytest.raises(ValueError, match="SAME_STEP"):
        make_sb3_vec_env(NOMINAL, n_envs=2, autoreset_mode=AutoresetMode.NEXT_STEP)
    with pytest.raises(TypeError, match="VectorEnv"):
        SB3VecEnv(QuadSO3TrackEnv())
    SB3VecEnv(QuadSO3TrackVectorEnv(2, autoreset_mode="SameStep"))  # an existing SAME_STEP env is accepted


def test_truncation_terminal_observation_and_reset_obs():
    n, seed, limit = 2, 7, 5
    env = make_sb3_vec_env(NOMINAL, n_envs=n, seed=seed, monitor=False, max_episode_steps=limit)
    ref = native(NOMINAL, n, max_episode_steps=limit)
    singles = [QuadSO3TrackEnv(task="nominal") for _ in range(n)]
    np.testing.assert_array_equal(env.reset(), ref.reset(seed=seed)[0])
    for i, single in enumerate(singles):
        single.reset(seed=seed + i)
    for t, action in enumerate(actions_seq(limit, n)):
        obs, _, dones, infos = env.step(action)
        ref_obs, _, ref_term, ref_trunc, ref_info = ref.step(action)
        np.testing.assert_array_equal(obs, ref_obs)
        if t < limit - 1:
            assert not dones.any() and not any(info["TimeLimit.truncated"] for info in infos)
    assert dones.all() and ref_trunc.all() and not ref_term.any()
    for i, info in enumerate(infos):
        assert info["TimeLimit.truncated"] is True
        terminal = info["terminal_observation"]
        assert terminal.dtype == np.float32 and terminal.shape == (15,)
        np.testing.assert_array_equal(terminal, ref_info["final_obs"][i])
        assert info["time"] == pytest.approx(limit * 0.01)  # the last step's info, not the new episode's
        assert not np.array_equal(terminal, obs[i])
        # the returned observation is the first one of the next episode: a single env's second reset
        np.testing.assert_array_equal(obs[i], singles[i].reset()[0])


def test_termination_is_not_truncation():
    n = 3
    env = make_sb3_vec_env(NOMINAL, n_envs=n, seed=0, monitor=False, max_rate=5.0, max_episode_steps=200)
    env.reset()
    seen = np.zeros(n, dtype=bool)
    for _ in range(100):
        _, rewards, dones, infos = env.step(np.ones((n, 3), dtype=np.float32))  # full torque: spins past max_rate
        for i in np.flatnonzero(dones):
            assert infos[i]["TimeLimit.truncated"] is False
            assert infos[i]["reward_termination"] == -100.0 and rewards[i] < -100.0
            assert np.abs(infos[i]["terminal_observation"][3:6]).max() > 0.0
            seen[i] = True
        if seen.all():
            break
    assert seen.all()


def test_termination_at_the_time_limit_is_not_truncation():
    env = make_sb3_vec_env(NOMINAL, n_envs=2, seed=0, monitor=False, max_rate=0.05, max_episode_steps=1)
    env.reset()
    _, _, dones, infos = env.step(np.ones((2, 3), dtype=np.float32))
    assert dones.all() and all(info["TimeLimit.truncated"] is False for info in infos)


def test_seeding_reproducible_and_equal_to_native():
    n, seed, steps = 3, 11, 16
    actions = actions_seq(steps, n)

    def rollout(env) -> np.ndarray:
        out = [env.reset()]
        out += [env.step(a)[0] for a in actions]
        return np.stack(out)

    a = rollout(make_sb3_vec_env(NOMINAL, n_envs=n, seed=seed, max_episode_steps=6))
    b = rollout(make_sb3_vec_env(NOMINAL, n_envs=n, seed=seed, max_episode_steps=6))
    np.testing.assert_array_equal(a, b)
    ref = native(NOMINAL, n, max_episode_steps=6)
    expected = [ref.reset(seed=seed)[0]] + [ref.step(act)[0] for act in actions]
    np.testing.assert_array_equal(a, np.stack(expected))
    c = rollout(make_sb3_vec_env(NOMINAL, n_envs=n, seed=seed + 100, max_episode_steps=6))
    assert not np.array_equal(a, c)


def test_seed_is_used_once_and_partial_seeds():
    env = make_sb3_vec_env(NOMINAL, n_envs=2, monitor=False)
    assert env.seed(5) == [5, 6]
    first = env.reset()
    assert env._seeds == [None, None]
    second = env.reset()  # no new seed: the generators continue, next episodes differ
    assert not np.array_equal(first, second)
    env.seed(5)
    np.testing.assert_array_equal(env.reset(), first)
    env._seeds = [5, None]  # seed env 0 only; env 1 keeps its generator (seeded 6, one episode drawn)
    obs = env.reset()
    np.testing.assert_array_equal(obs[0], first[0])
    np.testing.assert_array_equal(obs[1], second[1])


def test_set_options():
    env = make_sb3_vec_env(NOMINAL, n_envs=2, seed=0, monitor=False)
    env.reset()
    assert env.get_attr("task")[0].name == "nominal"
    env.set_options({"task": "payload"})
    env.reset()
    assert env.get_attr("task") == [quad_env.tasks.PRESETS["payload"]] * 2
    assert env._options == [{}, {}]
    env.set_options([{"task": "nominal"}, {"task": "liquid"}])
    with pytest.raises(ValueError, match="identical"):
        env.reset()
    env.set_options({"reset_mask": np.array([True, False])})
    with pytest.raises(ValueError, match="reset_mask"):
        env.reset()


def test_attribute_access_semantics():
    env = make_sb3_vec_env(NOMINAL, n_envs=3, seed=0)  # through VecMonitor
    inertia = env.get_attr("nominal_inertia")
    assert len(inertia) == 3
    for value in inertia:
        np.testing.assert_array_equal(value, env.unwrapped.venv.nominal_inertia)
    assert len(env.get_attr("dt", indices=[0, 2])) == 2 and env.get_attr("dt", indices=1) == [0.01]
    assert env.has_attr("nominal_inertia") and not env.has_attr("no_such_attribute")
    with pytest.raises(AttributeError):
        env.get_attr("no_such_attribute")
    with pytest.raises(IndexError):
        env.get_attr("dt", indices=[3])

    env.set_attr("probe", 1)
    assert env.get_attr("probe") == [1, 1, 1]
    with pytest.raises(ValueError, match="whole vector env"):
        env.set_attr("probe", 2, indices=[0])

    calls = []
    env.set_attr("double", lambda x: calls.append(x) or 2 * x)
    assert env.env_method("double", 4) == [8, 8, 8] and calls == [4]  # called once, result per env
    with pytest.raises(ValueError, match="whole vector env"):
        env.env_method("double", 4, indices=[1])
    assert env.env_is_wrapped(gym.Wrapper) == [False] * 3 and env.env_is_wrapped(gym.Wrapper, indices=0) == [False]


def test_render_not_supported():
    env = make_sb3_vec_env(NOMINAL, n_envs=2, monitor=False)
    assert env.get_images() == []
    with pytest.warns(UserWarning, match="does not render"):
        assert env.render() is None
    with pytest.raises(NotImplementedError, match="render"):
        env.render("rgb_array")


def test_vec_monitor_episode_stats():
    n, limit = 2, 5
    env = make_sb3_vec_env(NOMINAL, n_envs=n, seed=3, max_episode_steps=limit)
    assert isinstance(env, VecMonitor) and isinstance(env.venv, SB3VecEnv)
    env.reset()
    total = np.zeros(n)
    for t, action in enumerate(actions_seq(limit, n)):
        _, rewards, dones, infos = env.step(action)
        total += rewards
        assert all(("episode" in info) == (t == limit - 1) for info in infos)
    for i, info in enumerate(infos):
        assert info["episode"]["l"] == limit
        assert info["episode"]["r"] == pytest.approx(total[i], rel=1e-5)
        assert "terminal_observation" in info


# -- SB3 wrappers and algorithms on top ----------------------------------------------------------------------------


def test_vec_normalize_on_top():
    n, limit = 4, 10
    env = VecNormalize(make_sb3_vec_env(NOMINAL, n_envs=n, seed=0, max_episode_steps=limit), gamma=0.99)
    ref = native(NOMINAL, n, max_episode_steps=limit)
    obs = env.reset()
    np.testing.assert_allclose(env.get_original_obs(), ref.reset(seed=0)[0])
    assert obs.shape == (n, 15) and np.all(np.isfinite(obs))
    for t, action in enumerate(actions_seq(3 * limit, n)):
        obs, rewards, dones, infos = env.step(action)
        ref_obs, ref_rewards, _, _, ref_info = ref.step(action)
        assert np.all(np.isfinite(obs)) and np.all(np.abs(obs) <= env.clip_obs) and np.all(np.isfinite(rewards))
        np.testing.assert_array_equal(env.get_original_obs(), ref_obs)
        np.testing.assert_allclose(env.get_original_reward(), ref_rewards, rtol=1e-6)
        assert dones.all() == ((t + 1) % limit == 0)
        if dones.all():
            for i, info in enumerate(infos):
                assert info["TimeLimit.truncated"]
                # VecNormalize normalizes the terminal observation too (for PPO's time-limit bootstrap)
                raw = env.unnormalize_obs(info["terminal_observation"])
                np.testing.assert_allclose(raw, ref_info["final_obs"][i], rtol=1e-4, atol=1e-4)
    assert env.obs_rms.count > 3 * limit * n


def test_ppo_smoke():
    torch.set_num_threads(1)
    env = make_sb3_vec_env("QuadSO3Track-Nominal-v0", n_envs=4, seed=0)
    model = PPO("MlpPolicy", env, n_steps=125, batch_size=100, n_epochs=1, device="cpu", seed=0)
    model.learn(500)
    assert model.num_timesteps == 500
    obs = env.reset()
    actions, _ = model.predict(obs, deterministic=True)
    assert actions.shape == (4, 3)
    assert all(env.action_space.contains(a.astype(np.float32)) for a in actions)
    action, _ = model.predict(obs[0], deterministic=False)
    assert env.action_space.contains(np.asarray(action, dtype=np.float32))
