"""train.envs: the task mix equals its parts, staggered starts cut first episodes where drawn, critic features
match the core's state, the training reward matches its formulas, and the stack runs under SB3VecEnv."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.vector import AutoresetMode

from quad_env.benchmark.schema import load_suite
from quad_env.core import OBS_LAYOUT, PRIVILEGED_LAYOUT
from quad_env.events import EVENT_KEYS
from quad_env.vector_env import QuadSO3TrackVectorEnv
from quad_env.wrappers import ResidualActionWrapper
from train.envs import (
    CRITIC_DIM,
    CRITIC_FEATURES,
    CRITIC_LAYOUT,
    RELATIVE_DECAY,
    CriticFeatures,
    StaggeredStarts,
    TaskMixVectorEnv,
    TrainingReward,
    merge_infos,
    split_envs,
)

SUITE = {spec.name: spec for spec in load_suite("v2").tasks}
DT = 0.01  # the default control step (s)
RAW = OBS_LAYOUT["Omega_d_dot"].stop  # entries of the raw observation without privileged ones


def native(n: int, task="nominal", steps: int | None = 40, mode=AutoresetMode.SAME_STEP, **kwargs):
    return QuadSO3TrackVectorEnv(n, task=task, max_episode_steps=steps, autoreset_mode=mode, **kwargs)


def suite_env(name: str, n: int, steps: int | None = 40, **overrides) -> QuadSO3TrackVectorEnv:
    spec = SUITE[name]
    return native(n, task=spec.task, steps=steps, **{**spec.env, **overrides})


def fault_task(fault_time=(0.1, 0.3)) -> dict:
    """The suite's rotor_fault task with the fault early in the episode."""
    task = dict(SUITE["rotor_fault"].task)
    return {**task, "actuator": {**task["actuator"], "fault_time": list(fault_time)}}


def gust_task(gust_time=(0.1, 0.3)) -> dict:
    task = dict(SUITE["gust"].task)
    return {**task, "disturbance": {**task["disturbance"], "gust_time": list(gust_time)}}


def actions(n_steps: int, n: int, seed: int = 0, high: float = 0.3, width: int = 3) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-high, high, (n_steps, n, width)).astype(np.float32)


# -- split_envs ----------------------------------------------------------------------------------------------------


def test_split_envs():
    assert split_envs(8, 3) == [3, 3, 2]
    assert split_envs(9, 9) == [1] * 9
    assert split_envs(5, 1) == [5]
    assert sum(split_envs(37, 9)) == 37 and max(split_envs(37, 9)) - min(split_envs(37, 9)) == 1
    with pytest.raises(ValueError, match="n_envs"):
        split_envs(2, 3)
    with pytest.raises(ValueError, match="k must"):
        split_envs(4, 0)


# -- TaskMixVectorEnv ----------------------------------------------------------------------------------------------


def _parts():
    return [suite_env("nominal", 2, steps=25), suite_env("rotor_fault", 3, steps=17), suite_env("torque_limited", 1)]


def test_mix_equals_parts():
    mix, alone = TaskMixVectorEnv(_parts()), _parts()
    assert mix.num_envs == 6 and mix.sizes == [2, 3, 1]
    assert mix.slices == [slice(0, 2), slice(2, 5), slice(5, 6)]
    assert mix.metadata["autoreset_mode"] == alone[0].metadata["autoreset_mode"]
    obs, _ = mix.reset(seed=7)
    parts = [env.reset(seed=7 + off)[0] for env, off in zip(alone, (0, 2, 5), strict=True)]
    np.testing.assert_array_equal(obs, np.concatenate(parts))
    dones = 0
    for a in actions(45, 6):
        obs, reward, term, trunc, info = mix.step(a)
        results = [env.step(a[sl]) for env, sl in zip(alone, mix.slices, strict=True)]
        np.testing.assert_array_equal(obs, np.concatenate([r[0] for r in results]))
        np.testing.assert_array_equal(reward, np.concatenate([r[1] for r in results]))
        np.testing.assert_array_equal(term, np.concatenate([r[2] for r in results]))
        np.testing.assert_array_equal(trunc, np.concatenate([r[3] for r in results]))
        np.testing.assert_array_equal(info["torque"], np.concatenate([r[4]["torque"] for r in results]))
        assert info["_torque"].all()
        done = term | trunc
        dones += done.sum()
        assert np.array_equal(info.get("_final_obs", np.zeros(6, bool)), done)
        for j, (r, sl) in enumerate(zip(results, mix.slices, strict=True)):
            for k in range(sl.stop - sl.start):
                if done[sl.start + k]:
                    np.testing.assert_array_equal(info["final_obs"][sl.start + k], r[4]["final_obs"][k])
                    assert info["final_info"]["_time"][sl.start + k]
                    assert info["final_info"]["time"][sl.start + k] == r[4]["final_info"]["time"][k]
                elif "final_obs" in info:
                    assert info["final_obs"][sl.start + k] is None, j
    assert dones >= 6  # every sub-env ended episodes (25, 17 steps), at different steps


def test_mix_seeds_env_i_with_s_plus_i():
    mix = TaskMixVectorEnv([native(2), native(3)])
    obs, _ = mix.reset(seed=11)
    single = native(5).reset(seed=11)[0]  # one native env of 5 seeds env i with 11 + i
    np.testing.assert_array_equal(obs, single)
    obs, _ = mix.reset(seed=[20, 21, 22, 23, 24])
    np.testing.assert_array_equal(obs, native(5).reset(seed=20)[0])


def test_mix_reset_mask_and_infos():
    plain = native(2, steps=30)
    rewarded = TrainingReward(native(3, steps=12))
    mix = TaskMixVectorEnv([plain, rewarded])
    obs0, info = mix.reset(seed=1)
    assert info["gust_time"].shape == (5,) and info["_gust_time"].all()
    for a in actions(5, 5):
        obs, *_, info = mix.step(a)
    # a key of one sub-env only: its rows hold values, the others zeros masked False
    assert np.array_equal(info["_train_reward_tracking"], [False, False, True, True, True])
    np.testing.assert_array_equal(info["train_reward_tracking"][:2], 0.0)
    np.testing.assert_allclose(info["train_reward_tracking"][2:], -50.0 * info["error_function"][2:])
    # reset only env 3: sub-env 0 is not reset and keeps its last observation
    mask = np.array([False, False, False, True, False])
    obs2, info2 = mix.reset(options={"reset_mask": mask})
    np.testing.assert_array_equal(obs2[:3], obs[:3])
    np.testing.assert_array_equal(obs2[4], obs[4])
    assert not np.array_equal(obs2[3], obs[3])
    assert np.array_equal(info2["_gust_time"], mask)  # the reset envs only
    # final_obs of one sub-env: object rows, None and False elsewhere
    for a in actions(10, 5, seed=1):
        *_, term, trunc, info = mix.step(a)
        if (term | trunc).any():
            break
    done = term | trunc
    assert done[:2].sum() == 0 and done[2:].any()
    assert info["final_obs"].dtype == object and np.array_equal(info["_final_obs"], done)
    assert all(info["final_obs"][i] is None for i in np.flatnonzero(~done))
    assert np.array_equal(info["final_info"]["_train_reward_tracking"], done)
    with pytest.raises(ValueError, match="reset_mask"):
        mix.reset(options={"reset_mask": np.ones(4, bool)})


def test_mix_observation_bounds_union():
    a, b = native(1, max_rate=20.0), native(2, max_rate=30.0)
    mix = TaskMixVectorEnv([a, b])
    w = OBS_LAYOUT["Omega"]
    np.testing.assert_array_equal(mix.single_observation_space.high[w], 30.0)
    np.testing.assert_array_equal(mix.single_observation_space.low[w], -30.0)
    assert mix.observation_space.shape == (3, RAW)
    obs, _ = mix.reset(seed=0)
    assert mix.observation_space.contains(obs)


def test_mix_refuses_mismatches():
    with pytest.raises(ValueError, match="autoreset"):
        TaskMixVectorEnv([native(1), native(1, mode=AutoresetMode.NEXT_STEP)])
    with pytest.raises(ValueError, match="observation space"):
        TaskMixVectorEnv([native(1), native(1, privileged=True)])
    with pytest.raises(ValueError, match="envs must hold"):
        TaskMixVectorEnv([])
    mix = TaskMixVectorEnv([native(1), native(1)])
    with pytest.raises(ValueError, match="options"):
        mix.reset(options={"task": "payload"})
    mix.close()
    assert mix.closed and all(env.closed for env in mix.envs)


def test_merge_infos_fills_missing_keys():
    a = {"x": np.array([1.0, 2.0]), "_x": np.array([True, False])}
    b = {"y": np.array([[1, 2, 3]]), "final_obs": np.array([None], dtype=object), "_final_obs": np.array([False])}
    out = merge_infos([a, b], [2, 1])
    np.testing.assert_array_equal(out["x"], [1.0, 2.0, 0.0])
    np.testing.assert_array_equal(out["_x"], [True, False, False])
    np.testing.assert_array_equal(out["y"], [[0, 0, 0], [0, 0, 0], [1, 2, 3]])
    np.testing.assert_array_equal(out["_y"], [False, False, True])
    assert out["final_obs"].dtype == object and list(out["final_obs"]) == [None, None, None]


# -- StaggeredStarts -----------------------------------------------------------------------------------------------


def test_staggered_first_episodes_cut_where_drawn():
    n, limit, max_steps = 6, 30, 30
    env = StaggeredStarts(native(n, steps=limit), max_steps=max_steps)
    ref = native(n, steps=limit)  # the same episodes, not cut
    obs, _ = env.reset(seed=5)
    np.testing.assert_array_equal(obs, ref.reset(seed=5)[0])
    lengths = env.lengths.copy()
    assert lengths.min() >= 1 and lengths.max() <= max_steps
    assert len(set(lengths.tolist())) > 1  # desynchronized
    env2 = StaggeredStarts(native(n, steps=limit), max_steps=max_steps)
    env2.reset(seed=5)
    np.testing.assert_array_equal(env2.lengths, lengths)  # the reset seed draws them
    env2.reset(seed=6)
    assert not np.array_equal(env2.lengths, lengths)

    ends: list[list[int]] = [[] for _ in range(n)]
    zero = np.zeros((n, 3), np.float32)
    for t in range(1, 2 * limit + max_steps + 1):
        obs, _, term, trunc, info = env.step(zero)
        ref_obs, _, ref_term, _, _ = ref.step(zero)
        assert not term.any() and not ref_term.any()
        for i in np.flatnonzero(trunc):
            ends[i].append(t)
            assert info["_final_obs"][i] and info["_final_info"][i]
            if t == lengths[i]:  # the cut: the final obs is the one the uncut env returns
                np.testing.assert_array_equal(info["final_obs"][i], ref_obs[i])
                assert info["final_info"]["time"][i] == pytest.approx(lengths[i] * DT)
                assert not np.array_equal(obs[i], ref_obs[i])  # a new episode starts
        assert np.array_equal(info.get("_final_obs", np.zeros(n, bool)), trunc)
        if trunc.any():
            assert info["final_info"]["_torque"].sum() == trunc.sum()
    for i in range(n):  # first episode: the drawn length; later ones: full length
        assert ends[i] == [lengths[i], lengths[i] + limit, lengths[i] + 2 * limit]


def test_staggered_masked_reset_keeps_other_counters():
    env = StaggeredStarts(native(4, steps=None), max_steps=50, seed=3)
    env.reset()
    first = env.lengths.copy()
    env2 = StaggeredStarts(native(4, steps=None), max_steps=50, seed=3)
    env2.reset()
    np.testing.assert_array_equal(env2.lengths, first)  # the constructor's seed without a reset seed
    for _ in range(3):
        env.step(np.zeros((4, 3)))
    env.lengths[:] = [100, 100, 100, 100]
    env.reset(options={"reset_mask": np.array([True, False, False, False])})
    assert 1 <= env.lengths[0] <= 50
    np.testing.assert_array_equal(env.lengths[1:], 100)
    np.testing.assert_array_equal(env.elapsed, [0, 3, 3, 3])


def test_staggered_refuses_bad_arguments():
    with pytest.raises(ValueError, match="SAME_STEP"):
        StaggeredStarts(native(2, mode=AutoresetMode.NEXT_STEP), max_steps=10)
    with pytest.raises(ValueError, match="max_steps"):
        StaggeredStarts(native(2), max_steps=0)
    with pytest.raises(ValueError, match="seed"):
        StaggeredStarts(native(2), max_steps=5, seed=-1)


def test_staggered_under_residual_wrapper_extends_final_obs():
    env = ResidualActionWrapper(StaggeredStarts(native(3, steps=20), max_steps=10), include_base_action=True)
    env.reset(seed=0)
    lengths = env.env.lengths.copy()
    for t in range(1, 11):
        obs, _, _, trunc, info = env.step(np.zeros((3, 3)))
        for i in np.flatnonzero(trunc):
            assert t == lengths[i]
            assert info["final_obs"][i].shape == (RAW + 3,)


# -- CriticFeatures ------------------------------------------------------------------------------------------------


def test_critic_layout_from_list():
    assert CRITIC_DIM == sum(size for _, size in CRITIC_FEATURES) == 17
    assert [name for name, _ in CRITIC_FEATURES] == list(CRITIC_LAYOUT)
    stops = [s.stop for s in CRITIC_LAYOUT.values()]
    assert stops == list(np.cumsum([size for _, size in CRITIC_FEATURES]))


def _critic(obs: np.ndarray, name: str) -> np.ndarray:
    return obs[:, -CRITIC_DIM:][:, CRITIC_LAYOUT[name]]


def test_critic_rotor_fault_efficiency_and_elapsed():
    steps = 60
    env = CriticFeatures(ResidualActionWrapper(native(3, task=fault_task(), steps=steps)))
    core = env.core
    assert env.critic_dim == CRITIC_DIM and env.actor_dim == RAW and env.privileged_dim == 0
    obs, _ = env.reset(seed=2)
    assert obs.shape == (3, RAW + CRITIC_DIM) and env.observation_space.contains(obs)
    fault, eff = core.fault_time.copy(), core.rotor_efficiency.copy()
    assert np.all((fault >= 0.1) & (fault <= 0.3)) and np.all(eff.min(axis=1) < 0.85)
    hover = core.task.actuator.hover_speed
    np.testing.assert_allclose(_critic(obs, "rotor_speed"), 1.0)  # at hover after a reset
    np.testing.assert_array_equal(_critic(obs, "rotor_efficiency"), 1.0)
    np.testing.assert_array_equal(_critic(obs, "elapsed"), 0.0)
    np.testing.assert_array_equal(_critic(obs, "time_since_event"), 2.0)
    seen_before = seen_after = False
    for t, a in enumerate(actions(steps - 1, 3), start=1):
        obs, _, term, trunc, info = env.step(a)
        assert not (term | trunc).any()
        assert env.observation_space.contains(obs)
        time = t * DT
        np.testing.assert_allclose(core.time, time)
        np.testing.assert_allclose(_critic(obs, "elapsed")[:, 0], t / steps, rtol=1e-6)
        np.testing.assert_allclose(_critic(obs, "rotor_speed"), core.rotor_speed / hover, rtol=1e-6)
        after = core.time >= fault
        seen_before, seen_after = seen_before or (~after).any(), seen_after or after.any()
        for i in range(3):
            want = eff[i] if after[i] else np.ones(4)
            np.testing.assert_allclose(_critic(obs, "rotor_efficiency")[i], want, rtol=1e-6)
            flags = _critic(obs, "event_flags")[i]
            np.testing.assert_array_equal(flags, [0.0, float(after[i]), 0.0, 0.0])  # no gust, payload change, liquid
            since = min(time - fault[i], 2.0) if after[i] else 2.0
            assert _critic(obs, "time_since_event")[i, 0] == pytest.approx(since, abs=1e-6)
        np.testing.assert_allclose(
            _critic(obs, "disturbance_torque"), info["disturbance_torque"] / core.max_torque, rtol=1e-6, atol=1e-9
        )
    assert seen_before and seen_after
    assert np.any(np.abs(_critic(obs, "rotor_speed") - 1.0) > 1e-3)  # the rotors moved off hover


def test_critic_payload_flag_stays_on_after_the_change():
    """A drop at 0.1-0.3 s: the payload flag (the declaration's third event) turns on at the change and stays on,
    and ``time_since_event`` counts from it."""
    task = {
        "payload": {"kind": "scenario", "scenario": "scenario3_printed", "change": "drop", "change_time": [0.1, 0.3]}
    }
    env = CriticFeatures(ResidualActionWrapper(native(3, task=task, steps=None)))
    env.reset(seed=4)
    change = env.core.event_times()["payload_time"].copy()
    slot = EVENT_KEYS.index("payload_time")
    for t in range(1, 40):
        obs, *_ = env.step(np.zeros((3, 3)))
        on = t * DT >= change - 1e-12
        np.testing.assert_array_equal(_critic(obs, "event_flags")[:, slot], on.astype(np.float32))
        since = np.where(on, np.minimum(t * DT - change, 2.0), 2.0)
        np.testing.assert_allclose(_critic(obs, "time_since_event")[:, 0], since, atol=1e-6)
    assert np.all(np.isinf(env.core.payload_time))  # (every change done, the drawn time still read)


def test_critic_gust_flag_and_disturbance():
    env = CriticFeatures(ResidualActionWrapper(native(3, task=gust_task(), steps=None)))
    env.reset(seed=4)
    gust = env.core.event_times()["gust_time"].copy()
    assert np.all((gust >= 0.1) & (gust <= 0.3))
    before = None
    for t in range(1, 40):
        obs, *_, info = env.step(np.zeros((3, 3)))
        flag = _critic(obs, "event_flags")[:, 0]
        np.testing.assert_array_equal(flag, (t * DT >= gust - 1e-12).astype(np.float32))
        np.testing.assert_array_equal(_critic(obs, "elapsed"), 0.0)  # no time limit
        dist = _critic(obs, "disturbance_torque")
        np.testing.assert_allclose(dist, info["disturbance_torque"] / 2.0, rtol=1e-6, atol=1e-9)
        if t == 5:
            before = dist.copy()
    assert np.all(np.abs(dist - before).max(axis=1) > 0.01)  # the gust stepped the torque (>= 0.05 N m)


def test_critic_final_obs_is_the_finished_episode():
    steps = 25
    inner = ResidualActionWrapper(StaggeredStarts(native(4, task=fault_task((0.05, 0.1)), steps=steps), 15))
    env = CriticFeatures(inner)
    env.reset(seed=9)
    lengths = inner.env.lengths.copy()
    prev_speed = env.core.rotor_speed.copy()
    fault = env.core.fault_time.copy()
    eff = env.core.rotor_efficiency.copy()
    hover = env.core.task.actuator.hover_speed
    checked = 0
    for t in range(1, steps + 1):
        obs, _, term, trunc, info = env.step(np.zeros((4, 3)))
        done = term | trunc
        for i in np.flatnonzero(done):
            final = info["final_obs"][i]
            assert final.shape == (RAW + CRITIC_DIM,)
            assert env.single_observation_space.contains(final)
            feat = final[-CRITIC_DIM:]
            assert feat[CRITIC_LAYOUT["elapsed"]][0] == pytest.approx(t / steps)
            np.testing.assert_allclose(feat[CRITIC_LAYOUT["rotor_efficiency"]], eff[i] if t * DT >= fault[i] else 1)
            np.testing.assert_allclose(feat[CRITIC_LAYOUT["rotor_speed"]], prev_speed[i] / hover, rtol=1e-6)
            torque = info["final_info"]["disturbance_torque"][i] / 2.0
            np.testing.assert_allclose(feat[CRITIC_LAYOUT["disturbance_torque"]], torque, rtol=1e-6, atol=1e-9)
            # the new episode's first observation
            assert obs[i, -CRITIC_DIM:][CRITIC_LAYOUT["elapsed"]][0] == 0.0
            np.testing.assert_array_equal(obs[i, -CRITIC_DIM:][CRITIC_LAYOUT["disturbance_torque"]], 0.0)
            assert t == lengths[i] or t == steps
            checked += 1
        prev_speed = env.core.rotor_speed.copy()
        fault[done], eff[done] = env.core.fault_time[done], env.core.rotor_efficiency[done]
    assert checked >= 4


def test_critic_moves_privileged_entries():
    def stack(move: bool) -> CriticFeatures:
        venv = native(3, task="payload", steps=30, privileged=True)
        return CriticFeatures(ResidualActionWrapper(venv, include_base_action=True, history=1), move_privileged=move)

    moved, kept = stack(True), stack(False)
    P = 19  # J, J_dot, the external torque and the rotors' efficiencies
    assert moved.actor_dim == RAW + 3 + 6 and moved.privileged_dim == P
    assert kept.actor_dim == RAW + P + 3 + 6 and kept.privileged_dim == 0
    priv = np.r_[PRIVILEGED_LAYOUT["J"], PRIVILEGED_LAYOUT["J_dot"], PRIVILEGED_LAYOUT["disturbance"],
                 PRIVILEGED_LAYOUT["rotor_efficiency"]]  # fmt: skip
    assert priv.tolist() == list(range(RAW, RAW + P))
    a, _ = moved.reset(seed=3)
    b, _ = kept.reset(seed=3)
    finals = 0
    for t in range(32):
        actor = np.concatenate([b[:, :RAW], b[:, RAW + P : kept.actor_dim]], axis=1)
        np.testing.assert_array_equal(a[:, : moved.actor_dim], actor)
        np.testing.assert_array_equal(a[:, moved.actor_dim : moved.actor_dim + P], b[:, priv])
        np.testing.assert_array_equal(a[:, -CRITIC_DIM:], b[:, -CRITIC_DIM:])
        assert moved.observation_space.contains(a)
        act = actions(1, 3, seed=t)[0]
        a, *_, info_a = moved.step(act)
        b, *_, info_b = kept.step(act)
        for i in np.flatnonzero(info_a.get("_final_obs", np.zeros(3, bool))):
            fa, fb = info_a["final_obs"][i], info_b["final_obs"][i]
            np.testing.assert_array_equal(fa[:RAW], fb[:RAW])
            np.testing.assert_array_equal(fa[moved.actor_dim : moved.actor_dim + P], fb[priv])
            np.testing.assert_array_equal(fa[-CRITIC_DIM:], fb[-CRITIC_DIM:])
            finals += 1
    assert finals == 3  # the time limit


def test_critic_refuses_bad_arguments():
    with pytest.raises(ValueError, match="privileged"):
        CriticFeatures(native(2), move_privileged=True)
    with pytest.raises(ValueError, match="move_privileged"):
        CriticFeatures(native(2, privileged=True), move_privileged=1)


def test_critic_bounds_contain_values_on_a_hard_task():
    env = CriticFeatures(ResidualActionWrapper(suite_env("transport", 3, steps=30)))
    obs, _ = env.reset(seed=0)
    assert isinstance(env.single_observation_space, spaces.Box)
    for a in actions(40, 3, high=1.0):
        obs, *_, info = env.step(a)
        assert env.observation_space.contains(obs)
        for i in np.flatnonzero(info.get("_final_obs", np.zeros(3, bool))):
            assert env.single_observation_space.contains(info["final_obs"][i])


# -- TrainingReward ------------------------------------------------------------------------------------------------


def _reward_steps(env: TrainingReward, n: int, n_steps: int = 12, high: float = 1.5):
    env.reset(seed=1)
    for a in actions(n_steps, n, seed=2, high=high):
        yield a, env.step(a)


def test_reward_error_action():
    env = TrainingReward(ResidualActionWrapper(native(3), scale=0.2))
    for _, (_, reward, _, _, info) in _reward_steps(env, 3):
        e = info["error_function"]
        np.testing.assert_allclose(info["train_reward_tracking"], -50.0 * e)
        np.testing.assert_array_equal(info["train_reward_tracking"], info["reward_tracking"])
        np.testing.assert_array_equal(info["train_reward_effort"], info["reward_effort"])
        np.testing.assert_allclose(info["train_iae"], e * DT)
        want = info["reward_tracking"] + info["reward_rate"] + info["reward_effort"] + info["reward_termination"]
        np.testing.assert_allclose(reward, want)
        assert info["_train_reward_rate"].all()


def test_reward_log_tracking():
    e0 = 1e-2
    env = TrainingReward(ResidualActionWrapper(native(3)), tracking="log", e0=e0, effort="none")
    for _, (_, reward, _, _, info) in _reward_steps(env, 3):
        e = info["error_function"]
        tracking = -50.0 * e0 * np.log(1.0 + e / e0)
        np.testing.assert_allclose(info["train_reward_tracking"], tracking, rtol=1e-12)
        assert np.all(np.abs(tracking) <= 50.0 * e + 1e-15)
        np.testing.assert_array_equal(info["train_reward_effort"], 0.0)
        np.testing.assert_allclose(reward, tracking + info["reward_rate"] + info["reward_termination"])
    # near e = 0 the slope is the error's
    small = {"error_function": np.full(3, 1e-7), "reward_rate": np.zeros(3), "reward_termination": np.zeros(3)}
    np.testing.assert_allclose(env.terms(small, np.zeros((3, 3)))["tracking"], -50.0 * 1e-7, rtol=1e-4)


def test_reward_relative_tracking():
    env = TrainingReward(ResidualActionWrapper(native(3)), tracking="relative", effort="none")
    level = None
    for _, (_, reward, _, _, info) in _reward_steps(env, 3):
        e = info["error_function"]
        level = e.mean() if level is None else (1 - RELATIVE_DECAY) * level + RELATIVE_DECAY * e.mean()
        np.testing.assert_allclose(info["train_reward_tracking"], -50.0 * e / level, rtol=1e-12)
        np.testing.assert_allclose(reward, -50.0 * e / level + info["reward_rate"] + info["reward_termination"])
    assert env.error_level == pytest.approx(level, rel=1e-12)
    # the first step's mean error is the level: the batch's mean tracking term is then -w
    fresh = TrainingReward(native(3), tracking="relative")
    first = {
        "error_function": np.array([1e-3, 2e-3, 6e-3]),
        "reward_rate": np.zeros(3),
        "reward_termination": 0 * np.ones(3),
    }
    first["reward_effort"] = np.zeros(3)
    np.testing.assert_allclose(fresh.terms(first, np.zeros((3, 3)))["tracking"], -50.0 * np.array([1, 2, 6]) / 3)


def test_reward_relative_tracking_per_group():
    env = TrainingReward(native(5), tracking="relative", effort="none", groups=[2, 3])
    step = {"reward_rate": np.zeros(5), "reward_termination": np.zeros(5), "reward_effort": np.zeros(5)}
    e1 = np.array([1e-3, 3e-3, 1e-2, 2e-2, 3e-2])
    np.testing.assert_allclose(
        env.terms({**step, "error_function": e1}, np.zeros((5, 3)))["tracking"],
        -50.0 * e1 / np.repeat([2e-3, 2e-2], [2, 3]),  # the first step's group means
        rtol=1e-12,
    )
    e2 = np.array([np.inf, 1.0, 4e-2, 4e-2, 4e-2])  # group 0's mean is not finite: its level stays
    level = np.array([2e-3, (1 - RELATIVE_DECAY) * 2e-2 + RELATIVE_DECAY * 4e-2])
    env.terms({**step, "error_function": e2}, np.zeros((5, 3)))
    np.testing.assert_allclose(env.error_level, level, rtol=1e-12)
    with pytest.raises(ValueError, match=r"groups must sum to num_envs = 5, got \[2, 2\]"):
        TrainingReward(native(5), tracking="relative", groups=[2, 2])
    with pytest.raises(ValueError, match=r"groups\[\] must be an integer >= 1"):
        TrainingReward(native(5), tracking="relative", groups=[5, 0])


def test_reward_paired_terms_are_the_formulas():
    step = {"reward_rate": np.zeros(3), "reward_termination": np.zeros(3), "reward_effort": np.zeros(3)}
    e, e_base = np.array([1e-3, 4e-3, 2e-2]), np.array([2e-3, 4e-3, 1e-2])
    info = {**step, "error_function": e, "base_error_function": e_base,
            "_base_error_function": np.array([True, True, False])}  # fmt: skip
    paired_base = np.where(info["_base_error_function"], e_base, e)  # masked out: no pairing, term 0
    error = TrainingReward(native(3), tracking="error", paired=True).terms(info, np.zeros((3, 3)))["tracking"]
    np.testing.assert_allclose(error, -50.0 * (e - paired_base), rtol=1e-12)
    log = TrainingReward(native(3), tracking="log", e0=1e-3, paired=True).terms(info, np.zeros((3, 3)))["tracking"]
    np.testing.assert_allclose(log, -50.0 * 1e-3 * (np.log1p(e / 1e-3) - np.log1p(paired_base / 1e-3)), rtol=1e-12)
    relative = TrainingReward(native(3), tracking="relative", paired=True).terms(info, np.zeros((3, 3)))["tracking"]
    np.testing.assert_allclose(relative, -50.0 * (e - paired_base) / e.mean(), rtol=1e-12)
    assert relative[1] == 0.0 and relative[2] == 0.0 and relative[0] > 0  # better than the base: positive
    with pytest.raises(ValueError, match="paired=True needs info\\['base_error_function'\\]"):
        TrainingReward(native(3), paired=True).terms({**step, "error_function": e}, np.zeros((3, 3)))
    with pytest.raises(ValueError, match="paired must be True or False"):
        TrainingReward(native(3), paired=1)


def test_reward_episode_tracking_is_relative_to_the_bases_episode_so_far():
    """tracking="episode": -w (e - e_base) / (the base's mean error over the episode so far), per env, and a new
    episode starts its mean afresh."""
    step = {"reward_rate": np.zeros(2), "reward_termination": np.zeros(2), "reward_effort": np.zeros(2)}
    reward = TrainingReward(native(2), tracking="episode", paired=True, effort="none")
    e_base = [np.array([2e-3, 1e-2]), np.array([4e-3, 1e-2]), np.array([0.0, 3e-2])]
    e = [np.array([1e-3, 2e-2]), np.array([4e-3, 5e-3]), np.array([1e-3, 3e-2])]
    levels = [np.array([2e-3, 1e-2]), np.array([3e-3, 1e-2]), np.array([2e-3, 5e-2 / 3])]
    for k in range(3):
        info = {**step, "error_function": e[k], "base_error_function": e_base[k]}
        got = reward.terms(info, np.zeros((2, 3)))["tracking"]
        np.testing.assert_allclose(got, -50.0 * (e[k] - e_base[k]) / levels[k], rtol=1e-12)
    with pytest.raises(ValueError, match="tracking='episode' needs paired=True"):
        TrainingReward(native(2), tracking="episode")


def test_reward_episode_tracking_restarts_with_each_episode():
    from baselines import PDCompensator
    from train.envs import BaseShadow

    twin = native(2, steps=3)
    env = TrainingReward(BaseShadow(native(2, steps=3), twin, PDCompensator.from_env(twin)), tracking="episode",
                         paired=True, effort="none")  # fmt: skip
    env.reset(seed=0)
    for _ in range(3):
        env.step(np.zeros((2, 3)))
    assert np.all(env._episode_steps == 0)  # the episodes ended on the third step (truncated)
    env.step(np.zeros((2, 3)))
    assert np.all(env._episode_steps <= 1)


def test_base_shadow_refuses_a_twin_built_otherwise():
    from baselines import PDCompensator
    from train.envs import BaseShadow

    env = TaskMixVectorEnv([suite_env("gust", 2), suite_env("nominal", 1)])
    with pytest.raises(ValueError, match=r"twin must have env's blocks of envs: \[1, 2\] != \[2, 1\]"):
        BaseShadow(env, TaskMixVectorEnv([suite_env("gust", 1), suite_env("nominal", 2)]), PDCompensator.from_env(env))
    twin = TaskMixVectorEnv([suite_env("gust", 2), suite_env("slosh", 1)])
    with pytest.raises(ValueError, match="twin's block 1 is not built as env's"):
        BaseShadow(env, twin, PDCompensator.from_env(env))
    with pytest.raises(ValueError, match="SAME_STEP"):
        BaseShadow(native(2, mode=AutoresetMode.NEXT_STEP), native(2), PDCompensator.from_env(native(2)))
    shadow = BaseShadow(native(2), native(2), PDCompensator.from_env(native(2)))
    with pytest.raises(RuntimeError, match="call reset"):
        shadow.step(np.zeros((2, 3), np.float32))


@pytest.mark.parametrize("overlap", [False, True])
def test_base_shadow_flies_its_twin_with_the_base_not_the_policy(overlap):
    """The twin's error is that of a third env built alike, reset with the same seed and flown by the base alone
    (a stateful one: with its observer, reset on the twin's new episodes), step for step across an episode's end,
    while the env itself flies the policy's (quite different) actions."""
    from baselines import PDCompensator
    from quad_env.wrappers import base_reset_hook
    from train.envs import BaseShadow

    n, seed = 3, 4321
    env, twin, alone = (suite_env("gust", n, steps=25) for _ in range(3))
    flown = suite_env("gust", n, steps=25)  # the policy's actions alone, for the env's own errors
    shadow = BaseShadow(env, twin, PDCompensator.from_env(twin, observer_bandwidth=4.0), overlap=overlap)
    base = PDCompensator.from_env(alone, observer_bandwidth=4.0)
    reset_base = base_reset_hook(base)
    assert base.stateful and reset_base is not None
    shadow.reset(seed=seed)
    obs, _ = alone.reset(seed=seed)
    flown.reset(seed=seed)
    reset_base(np.ones(n, dtype=bool))
    policy = actions(40, n, seed=5, high=0.8)
    differs = np.zeros(n, dtype=bool)
    for k in range(40):
        _, _, terminated, truncated, info = shadow.step(policy[k])
        obs, _, alone_terminated, alone_truncated, alone_info = alone.step(base(obs))
        flown_info = flown.step(policy[k])[4]
        done = alone_terminated | alone_truncated
        if done.any():
            reset_base(done)
        np.testing.assert_array_equal(info["base_error_function"], alone_info["error_function"], err_msg=f"step {k}")
        assert info["_base_error_function"].all()
        np.testing.assert_array_equal(info["error_function"], flown_info["error_function"])
        np.testing.assert_array_equal(terminated | truncated, done)
        differs |= info["error_function"] != info["base_error_function"]
    assert differs.all()  # (the policy's actions are not the base's)


def test_nominal_parameters_of_a_task_mix_are_per_row():
    from baselines.base import nominal_parameters

    mix = TaskMixVectorEnv([suite_env("slosh", 2), suite_env("torque_limited", 1), suite_env("nominal", 1)])
    p = nominal_parameters(mix)
    cores = mix.cores
    rows = [cores[0].nominal_inertia] * 2 + [cores[1].nominal_inertia, cores[2].nominal_inertia]
    np.testing.assert_array_equal(p["nominal_inertia"], np.stack(rows))
    np.testing.assert_array_equal(p["max_torque"], [cores[0].max_torque] * 2 + [[0.5] * 3, cores[2].max_torque])
    assert p["dt"] == DT and p["privileged"] is False
    assert not np.allclose(cores[0].nominal_inertia, cores[2].nominal_inertia)  # slosh: 0.8 x the vehicle's
    with pytest.raises(ValueError, match="different control steps"):
        nominal_parameters(TaskMixVectorEnv([native(1), native(1, control_dt=0.02, physics_dt=0.002)]))
    with pytest.raises(ValueError, match="has no TrackingCore"):
        nominal_parameters(object())


def test_critic_features_over_a_task_mix_use_each_rows_core():
    mix = TaskMixVectorEnv([suite_env("torque_limited", 2), suite_env("rotor_fault", 1)])
    env = CriticFeatures(mix)
    assert env.core == mix.cores
    obs, _ = env.reset(seed=4)
    for a in actions(5, 3, high=1.0):
        obs, _, _, _, info = env.step(a)
    feats = obs[:, RAW:]
    expected = info["disturbance_torque"] / np.stack([[0.5] * 3] * 2 + [mix.cores[1].max_torque])
    np.testing.assert_allclose(feats[:, CRITIC_LAYOUT["disturbance_torque"]], expected, rtol=1e-6)
    hover = np.array([mix.cores[0].task.actuator.hover_speed] * 2 + [mix.cores[1].task.actuator.hover_speed])
    speeds = np.concatenate([c.rotor_speed for c in mix.cores])
    np.testing.assert_allclose(feats[:, CRITIC_LAYOUT["rotor_speed"]], speeds / hover[:, None], rtol=1e-6)
    with pytest.raises(ValueError, match=r"num_envs must sum to the env's 3, got \[2\]"):
        CriticFeatures(mix, mix.cores[:1])


def test_reward_residual_effort():
    scale, w = 0.2, 0.5
    env = TrainingReward(ResidualActionWrapper(native(3), scale=scale), effort="residual", effort_weight=w)
    assert env.scale == scale  # the residual wrapper's
    explicit = TrainingReward(ResidualActionWrapper(native(3), scale=0.5), effort="residual", scale=scale)
    assert explicit.scale == scale and TrainingReward(native(3)).scale == 1.0
    for a, (_, reward, _, _, info) in _reward_steps(env, 3):
        effort = -w * np.sum((scale * np.clip(a.astype(np.float64), -1, 1)) ** 2, axis=1)
        np.testing.assert_allclose(info["train_reward_effort"], effort, rtol=1e-12)
        want = -50.0 * info["error_function"] + info["reward_rate"] + effort + info["reward_termination"]
        np.testing.assert_allclose(reward, want, rtol=1e-12)
    # a residual with 6 outputs: mean square times 3
    r = np.array([[1.0, -2.0, 0.5, 0.0, 0.25, -0.5]] * 3)
    info = {"error_function": np.zeros(3), "reward_rate": np.zeros(3), "reward_termination": np.zeros(3)}
    want = -w * 3.0 * np.mean((scale * np.clip(r, -1, 1)) ** 2, axis=1)
    np.testing.assert_allclose(env.terms(info, r)["effort"], want)
    assert want[0] == pytest.approx(-w * 3 * scale**2 * (1 + 1 + 0.25 + 0.0625 + 0.25) / 6)


def test_reward_action_effort_weight_and_weights():
    env = TrainingReward(ResidualActionWrapper(native(3)), effort_weight=0.04, weights={"tracking": 10.0})
    for _, (_, _, _, _, info) in _reward_steps(env, 3):
        np.testing.assert_allclose(info["train_reward_effort"], 4.0 * info["reward_effort"])
        np.testing.assert_allclose(info["train_reward_tracking"], -10.0 * info["error_function"])


def test_reward_terms_in_final_info():
    env = TrainingReward(ResidualActionWrapper(native(2, steps=5)))
    env.reset(seed=0)
    for _ in range(5):
        _, reward, _, trunc, info = env.step(np.zeros((2, 3)))
    assert trunc.all()
    np.testing.assert_array_equal(info["final_info"]["_train_reward_tracking"], [True, True])
    np.testing.assert_allclose(info["final_info"]["train_reward_tracking"], -50.0 * info["error_function"])


def test_reward_next_step_reset_rows_are_zero():
    env = TrainingReward(ResidualActionWrapper(native(2, steps=3, mode=AutoresetMode.NEXT_STEP)))
    env.reset(seed=0)
    for _ in range(3):
        env.step(np.zeros((2, 3)))
    _, reward, *_, info = env.step(np.zeros((2, 3)))  # the autoreset step
    np.testing.assert_array_equal(reward, 0.0)
    assert not info["_train_reward_tracking"].any()


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"tracking": "abs"}, "tracking"),
        ({"effort": "l1"}, "effort"),
        ({"e0": 0.0}, "e0"),
        ({"e0": -1.0}, "e0"),
        ({"e0": float("nan")}, "e0"),
        ({"scale": 0.0}, "scale"),
        ({"effort_weight": -0.1}, "effort_weight"),
        ({"dt": 0.0}, "dt"),
        ({"weights": {"trackng": 1.0}}, "trackng"),
        ({"weights": 3}, "weights"),
    ],
)
def test_reward_refuses_bad_arguments(kwargs, name):
    with pytest.raises(ValueError, match=name):
        TrainingReward(native(2), **kwargs)


def test_reward_action_effort_weight_needs_env_weight():
    with pytest.raises(ValueError, match="effort_weight"):
        TrainingReward(native(2, reward_weights={"effort": 0.0}), effort_weight=0.1)


# -- SB3 -----------------------------------------------------------------------------------------------------------


def test_sb3_vec_env_over_the_training_stack():
    pytest.importorskip("stable_baselines3")
    from train.sb3_vec import SB3VecEnv

    def task_stack(name: str, n: int) -> TrainingReward:
        venv = StaggeredStarts(suite_env(name, n, steps=20), max_steps=20)
        return TrainingReward(CriticFeatures(ResidualActionWrapper(venv, scale=0.3)), effort="residual")

    names = ["nominal", "rotor_fault", "gust"]
    mix = TaskMixVectorEnv([task_stack(name, n) for name, n in zip(names, split_envs(5, 3), strict=True)])
    env = SB3VecEnv(mix)
    assert env.num_envs == 5 and env.observation_space.shape == (RAW + CRITIC_DIM,)
    env.seed(3)
    obs = env.reset()
    assert obs.shape == (5, RAW + CRITIC_DIM) and obs.dtype == np.float32
    assert env.observation_space.contains(obs[0])
    dones_seen = 0
    for a in actions(25, 5, high=1.0):
        env.step_async(a)
        obs, rewards, dones, infos = env.step_wait()
        assert obs.shape == (5, RAW + CRITIC_DIM) and rewards.shape == (5,) and dones.shape == (5,)
        assert len(infos) == 5 and all(env.observation_space.contains(o) for o in obs)
        for i in np.flatnonzero(dones):
            terminal = infos[i]["terminal_observation"]
            assert terminal.shape == (RAW + CRITIC_DIM,) and env.observation_space.contains(terminal)
            assert "train_reward_tracking" in infos[i]
            dones_seen += 1
        for i in range(5):
            assert rewards[i] == pytest.approx(sum(infos[i][f"train_reward_{k}"] for k in _TERMS), rel=1e-5)
    assert dones_seen >= 5  # every env's first (cut) episode ended within 20 steps
    env.close()


_TERMS = ("tracking", "rate", "effort", "termination")
