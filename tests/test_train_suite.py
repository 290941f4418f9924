"""Training on a suite's task mix: the config's suite, residual, reward and critic options, the training env they
build, model selection by the leaderboard's score on validation seeds, and what a run ships.

Everything runs tiny (2 tasks, a few envs, short episodes); the trainings are smoke runs, not learning runs.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
torch = pytest.importorskip("torch")

from quad_env.benchmark import Entrant, Prepared, SuiteObjective, load_suite  # noqa: E402
from quad_env.evaluation import rollout  # noqa: E402
from quad_env.schema import ConfigError  # noqa: E402
from quad_env.tasks import get_task  # noqa: E402
from quad_env.vector_env import QuadSO3TrackVectorEnv  # noqa: E402
from quad_env.wrappers import make_base  # noqa: E402
from train import env_stack, training  # noqa: E402
from train.config import load_config, parse_config  # noqa: E402
from train.critic import CRITIC_DIM  # noqa: E402
from train.loader import load_policy  # noqa: E402
from train.monitor import time_to_beat, validation_objective  # noqa: E402
from train.runs import POLICY_LOADER, summary  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
SUITE = load_suite("v2")
ENTRANT = next(e for e in SUITE.entrants if e.name == "pd_observer_tuned")

# Rollouts of 128 env steps (4 envs), one epoch, tiny nets; evaluations and checkpoints every rollout, 2 rollouts.
SMOKE_SCHEDULE = [
    "algo.n_steps=32",
    "algo.batch_size=64",
    "algo.n_epochs=1",
    "policy_kwargs.net_arch={pi: [16], vf: [16]}",
    "critic_warmup_steps=0",
    "eval.episodes=2",
    "eval.freq=128",
    "checkpoint_freq=128",
    "n_timesteps=256",
]

# Two tasks of suite v2, 4 envs (2 per task), 40-step episodes, evaluations on 2 episodes per task.
TINY = [
    "env.id=QuadSO3Track-v0",
    "env.suite=v2",
    "env.tasks=[nominal, gust]",
    "env.n_envs=4",
    "env.kwargs={max_episode_steps: 40}",
    "env.stagger=true",
    "residual.entrant=pd_observer_tuned",
    "residual.scale=0.5",
    "residual.history=0",
    "residual.include_base_action=false",
    "residual.include_base_state=false",
    "residual.observer_range=1.0",
    "critic_twin=false",
    *SMOKE_SCHEDULE,
    "torch_threads=1",
]


def tiny(tmp: Path, *extra: str):
    return load_config(REPO / "configs" / "residual.yaml", algo="ppo", overrides=[*TINY, *extra, f"output={tmp}"])


# -- config ---------------------------------------------------------------------------------------------------------


def test_an_entrant_gives_the_base_and_its_kwargs():
    cfg = tiny(Path("runs"))
    assert cfg.residual.base == ENTRANT.policy
    kwargs = {"eta": 12.22, "xi": 2.317, "observer_bandwidth": 1.413, "observer_bound": [0.1, 0.1, 0.01]}
    assert cfg.residual.base_kwargs == kwargs  # (the entrant's kwargs_file, suites/tuned_v2/pd_observer.yaml)
    assert parse_config(cfg.to_dict()) == cfg  # the resolved config (entrant, base and kwargs) reads back equal
    assert [t.name for t in cfg.env.suite_tasks()] == ["nominal", "gust"]


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("env.tasks=[nominal, nope]", r"^env\.tasks: unknown task 'nope'; the suite's tasks: nominal, payload, "),
        ("env.suite=nope", r"^env\.suite: not a readable suite"),
        ("env.n_envs=1", r"^env\.n_envs: must be >= the number of suite tasks, 2"),
        ("residual.entrant=nope", r"^residual\.entrant: not an entrant of suite 'v2'; its entrants: pd_paper, "),
        ("residual.base_kwargs={eta: 3.0}", r"^residual\.base_kwargs: differs from entrant 'pd_observer_tuned'"),
        ("residual.mode=bogus", r"^residual\.mode: Input should be 'torque' or 'structured'"),
        ("residual.gain_range=1.0", r"^residual\.gain_range: must lie in \(1, 10\]"),
        ("reward.tracking=iae", r"^reward\.tracking: Input should be 'error', 'log', 'relative' or 'episode'"),
        ("reward.e0=0", r"^reward\.e0: must be > 0"),
        ("reward={tracking: episode}", r"^reward: tracking 'episode' needs paired: true"),
        ("residual.observer_range=0.5", r"^residual\.observer_range: must lie in \[1, 10\]"),
        ("residual.history_actions=true", r"^residual: history_actions needs history >= 1"),
        ("reward.effort_weight=-1", r"^reward\.effort_weight: must be >= 0"),
        ("env.kwargs.privileged=true", r"^privileged_critic|^env\.kwargs\.privileged: the actor must not see"),
        ("eval.seed=999000", r"^eval\.seed: must lie in \[900000, 998998\].*task k uses seed \+ 1000 k \+ i"),
        ("eval.episodes=1001", r"^eval\.seed: must lie in \[1, 1000\]"),
    ],
)
def test_config_errors_name_the_key(override, message):
    extra = ["privileged_critic=true"] if "privileged" in override else []
    with pytest.raises(ConfigError) as err:
        tiny(Path("runs"), *extra, override)
    text = str(err.value).split(": ", 1)[1].strip()
    assert any(re.search(message, line.strip()) for line in text.splitlines() or [text]), str(err.value)


def test_options_that_need_another_are_refused():
    with pytest.raises(ConfigError, match=r"reward\.effort: 'residual' needs a residual section"):
        tiny(Path("runs"), "residual=null", "reward={effort: residual}")
    with pytest.raises(ConfigError, match=r"residual\.include_base_action: the structured residual calls the base"):
        tiny(Path("runs"), "residual.mode=structured", "residual.include_base_action=true")
    with pytest.raises(ConfigError, match=r"critic_twin: needs privileged_critic and a paired reward \(reward\.pa"):
        tiny(Path("runs"), "critic_twin=true", "reward={tracking: log}")
    with pytest.raises(ConfigError, match=r"critic_twin: needs privileged_critic and a paired reward"):
        tiny(Path("runs"), "critic_twin=true", "privileged_critic=false")
    with pytest.raises(ConfigError, match=r"env\.tasks: needs env\.suite"):
        tiny(Path("runs"), "env.suite=null", "env.tasks=[nominal]")


# -- the training env -----------------------------------------------------------------------------------------------


def test_the_training_env_is_the_task_mix_with_the_critics_entries():
    cfg = tiny(Path("runs"), "privileged_critic=true", "reward={tracking: log, e0: 0.001}")
    env = env_stack.make_training_env(cfg)
    try:
        mix = env.venv.venv.venv.unwrapped  # VecNormalize(VecMonitor(SB3VecEnv(wrappers over the mix)))
        assert [part.num_envs for part in mix.envs] == [2, 2]
        tasks = [part.unwrapped.core.task for part in mix.envs]
        assert tasks == [get_task(t.task) for t in cfg.env.suite_tasks()]
        dim = env.observation_space.shape[0]
        assert dim == 15 + env_stack.critic_dim(cfg)  # the actor's 15 raw entries, then the critic's
        env.seed(cfg.seed)
        obs = env.reset()
        assert obs.shape == (4, dim)
    finally:
        env.close()


def test_the_base_state_reaches_the_actor_before_the_critics_entries():
    cfg = tiny(Path("runs"), "privileged_critic=true", "residual.include_base_state=true")
    env = env_stack.make_training_env(cfg)
    try:
        top = env.venv.venv.venv  # the gymnasium vector stack under SB3VecEnv
        base = top.env.env.transform.base  # TrainingReward(CriticFeatures(ResidualActionWrapper(...)))
        assert base.state_dim == 3  # pd_observer_tuned: the disturbance observer's estimate
        assert top.observation_space.shape[1] == 15 + 3 + env_stack.critic_dim(cfg)
        obs, _ = top.reset(seed=3)
        np.testing.assert_array_equal(obs[:, 15:18], 0.0)
        rng = np.random.default_rng(1)
        for _ in range(25):
            obs, _, terminated, truncated, _ = top.step(rng.uniform(-1, 1, (4, 9)).astype(np.float32))
            state = base.state_features()
            np.testing.assert_array_equal(obs[:, 15:18], state)
        assert np.any(state != 0.0)
    finally:
        env.close()


def _per_task_stacks(cfg):
    """The training env built the long way, for comparison: each task's own native env and wrappers (its own
    controller, critic features and reward level), joined by the task mix; no staggering."""
    from gymnasium.vector import AutoresetMode

    from quad_env.wrappers import ResidualActionWrapper
    from train.envs import CriticFeatures, TaskMixVectorEnv, TrainingReward, split_envs

    parts = []
    tasks = cfg.env.suite_tasks()
    for task, n in zip(tasks, split_envs(cfg.env.n_envs, len(tasks)), strict=True):
        venv = env_stack.make_native_env(cfg, n, AutoresetMode.SAME_STEP, task, privileged=True)
        core = venv.unwrapped.core
        venv = CriticFeatures(ResidualActionWrapper(venv, **env_stack.residual_args(cfg, venv)), move_privileged=True)
        rw = cfg.reward
        parts.append(TrainingReward(venv, tracking=rw.tracking, effort=rw.effort, weights=core.reward_weights))
    return TaskMixVectorEnv(parts)


@pytest.mark.parametrize("entrant", ["pd_observer_tuned", "geometric_integral_tuned"])
def test_the_training_env_runs_each_wrapper_once_and_equals_the_per_task_stacks(entrant):
    # slosh: a nominal inertia 0.8 x the vehicle's; torque_limited: max_torque 0.5 N m; rotor_fault: critic entries.
    # pd_observer_tuned: one controller with per-env nominal parameters; geometric_integral_tuned: one per task.
    cfg = tiny(Path("runs"), "env.tasks=[slosh, torque_limited, rotor_fault]", "env.n_envs=7", "algo.batch_size=32",
               "env.stagger=false", f"residual.entrant={entrant}", "residual.history=2", "privileged_critic=true",
               "reward={tracking: relative, effort: residual}")  # fmt: skip
    env = env_stack.make_training_env(cfg)
    fast = env.venv.venv.venv  # the gymnasium vector env under SB3VecEnv
    slow = _per_task_stacks(cfg)
    assert fast.unwrapped.sizes == [3, 2, 2] and fast.observation_space == slow.observation_space
    base = fast.env.env.transform.base  # TrainingReward(CriticFeatures(ResidualActionWrapper(mix)))
    assert type(base).__name__ == ("PDCompensator" if entrant == "pd_observer_tuned" else "ControllerBlocks")
    a, _ = fast.reset(seed=11)
    b, _ = slow.reset(seed=11)
    np.testing.assert_array_equal(a, b)
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(55):  # 40-step episodes: every env ends one and starts the next
        act = rng.uniform(-1, 1, (7, 9)).astype(np.float32)
        fa, fb = fast.step(act), slow.step(act)
        for x, y in zip(fa[:4:2], fb[:4:2], strict=True):  # observations, terminations
            np.testing.assert_array_equal(x, y)
        np.testing.assert_array_equal(fa[3], fb[3])
        np.testing.assert_allclose(fa[1], fb[1], rtol=1e-12)  # (the relative level's mean, summed another way)
        done = np.flatnonzero(fa[2] | fa[3])
        ends += done.size
        for i in done:
            np.testing.assert_array_equal(fa[4]["final_obs"][i], fb[4]["final_obs"][i])
    assert ends >= 7
    env.close()
    slow.close()


def test_a_paired_reward_is_zero_for_the_base_on_every_episode():
    # The twin flies each episode with the base alone, on the same draws: with a zero residual (the base itself)
    # the two fly the same, through staggered cuts, time limits and events, and the paired term is exactly 0.
    cfg = tiny(Path("runs"), "env.tasks=[rotor_fault, gust, slosh]", "env.n_envs=6", "algo.batch_size=32",
               "privileged_critic=true", "reward={tracking: relative, effort: residual, paired: true}")  # fmt: skip
    env = env_stack.make_training_env(cfg)
    top = env.venv.venv.venv  # TrainingReward(CriticFeatures(ResidualActionWrapper(StaggeredStarts(BaseShadow))))
    shadow = top.env.env.env.env
    assert type(shadow).__name__ == "BaseShadow" and top.paired
    top.reset(seed=5)
    cores = shadow.env.unwrapped.cores
    ends = 0
    for _ in range(60):
        _, _, terminated, truncated, info = top.step(np.zeros((6, 9), np.float32))
        np.testing.assert_array_equal(info["train_reward_tracking"], 0.0)
        np.testing.assert_array_equal(info["base_error_function"], info["error_function"])
        np.testing.assert_array_equal(shadow.twin_observation, np.concatenate([c.last_observation for c in cores]))
        ends += int(np.sum(terminated | truncated))
    assert ends >= 6  # (every env's first episode is cut, then 40-step episodes)
    _, _, _, _, info = top.step(np.full((6, 9), 0.8, np.float32))  # gains x 1.7: the policy's own effect
    assert np.all(info["train_reward_tracking"] != 0.0)
    e, e_base = info["error_function"], info["base_error_function"]
    np.testing.assert_allclose(info["train_reward_tracking"], -50.0 * (e - e_base) / np.repeat(top.error_level, 2))
    env.close()


def test_the_critic_sees_the_twins_error_against_the_envs():
    # With critic_twin the critic's last 6 entries are the base twin's tracking errors minus the env's: 0 while the
    # policy is the base (the two fly alike), else those of the twin's observation minus those of the env's, by
    # hand, also in the final observations of episodes that end, and 0 in a new episode's first observation.
    cfg = tiny(Path("runs"), "env.tasks=[rotor_fault, gust, slosh]", "env.n_envs=6", "algo.batch_size=32",
               "privileged_critic=true", "critic_twin=true",
               "reward={tracking: relative, effort: residual, paired: true}")  # fmt: skip
    env = env_stack.make_training_env(cfg)
    top = env.venv.venv.venv  # TrainingReward(CriticFeatures(ResidualActionWrapper(StaggeredStarts(BaseShadow))))
    critic, shadow = top.env, top.env.env.env.env
    assert critic.twin is shadow and critic.critic_dim == CRITIC_DIM + 6
    assert top.observation_space.shape[1] == 15 + env_stack.critic_dim(cfg)

    def errors(o):  # zeta - zeta_d, Omega - Omega_d of the actor's first 15 entries, the raw observation's
        o = np.asarray(o, np.float32)
        return np.concatenate([o[:, 0:3] - o[:, 6:9], o[:, 3:6] - o[:, 9:12]], axis=1)

    obs, _ = top.reset(seed=5)
    np.testing.assert_array_equal(obs[:, -6:], 0.0)
    for _ in range(45):  # staggered cuts and 40-step episodes: every env ends one
        obs, *_ = top.step(np.zeros((6, 9), np.float32))
        np.testing.assert_array_equal(obs[:, -6:], 0.0)
    ends = 0
    for _ in range(45):
        obs, _, terminated, truncated, info = top.step(np.full((6, 9), 0.8, np.float32))  # gains x 1.7
        done = terminated | truncated
        twin = shadow.stepped_observation
        expected = np.where(done[:, None], 0.0, errors(twin) - errors(obs))
        np.testing.assert_array_equal(obs[:, -6:], expected.astype(np.float32))
        for i in np.flatnonzero(done):
            final = info["final_obs"][i][None]
            np.testing.assert_array_equal(final[:, -6:], (errors(twin[i : i + 1]) - errors(final)).astype(np.float32))
        ends += int(done.sum())
    assert ends >= 6 and np.any(obs[:, -6:] != 0.0)
    env.close()


def _shadow(cfg, overlap):
    from gymnasium.vector import AutoresetMode

    from train.envs import BaseShadow, TaskMixVectorEnv

    def mix():
        parts = [env_stack.make_native_env(cfg, 2, AutoresetMode.SAME_STEP, t) for t in cfg.env.suite_tasks()]
        return TaskMixVectorEnv(parts, info_keys=env_stack.TRAINING_INFO_KEYS)

    twin = mix()
    return BaseShadow(mix(), twin, env_stack.make_residual_base(cfg, twin), overlap=overlap)


def test_the_twin_in_a_second_thread_flies_as_in_one():
    # The threaded twin does its queued resets at the start of its next step: the same episodes, through the env's
    # own ends, resets from above with a mask, and a step that raises (then the pairing is off until new episodes).
    cfg = tiny(Path("runs"), "env.tasks=[rotor_fault, gust, slosh]")
    threaded, serial = _shadow(cfg, True), _shadow(cfg, None)
    assert threaded._thread is not None and serial._thread is not None  # 2 envs per block: serial kernels
    serial._thread.shutdown()
    serial._thread = None
    rng = np.random.default_rng(3)
    for env in (threaded, serial):
        env.reset(seed=5)
    ends = 0
    for k in range(70):
        act = rng.uniform(-1, 1, (6, 3))
        a, b = threaded.step(act), serial.step(act)
        for x, y in zip(a[:4], b[:4], strict=True):
            np.testing.assert_array_equal(x, y)
        for key in ("base_error_function", "_base_error_function"):
            np.testing.assert_array_equal(a[4][key], b[4][key])
        np.testing.assert_array_equal(threaded.twin_observation, serial.twin_observation)
        ends += int(np.sum(a[2] | a[3]))
        if k % 40 == 10:
            mask = rng.random(6) < 0.5
            for env in (threaded, serial):
                env.reset(options={"reset_mask": mask})
    assert ends >= 6
    bad = np.zeros((6, 3))
    bad[4, 1] = np.nan
    for env in (threaded, serial):
        with pytest.raises(ValueError, match="env 0, axis 1 is nan"):
            env.step(bad)
    assert not threaded.valid.any() and serial.valid.all()  # the threaded twin stepped; the serial one did not
    info = threaded.step(np.zeros((6, 3)))[4]
    assert not info["_base_error_function"].any()
    threaded.close()
    serial.close()


def test_a_paired_reward_needs_a_residual():
    with pytest.raises(ConfigError, match=r"reward\.paired: needs a residual section"):
        tiny(Path("runs"), "residual=null", "reward={effort: none, paired: true}")


def test_validation_objective_uses_validation_seeds_per_task():
    cfg = tiny(Path("runs"))
    objective = validation_objective(cfg)
    assert isinstance(objective, SuiteObjective)
    k = {t.name: t.index for t in SUITE.tasks}
    assert objective.seeds == {
        "nominal": [900_000 + 1000 * k["nominal"], 900_001 + 1000 * k["nominal"]],
        "gust": [900_000 + 1000 * k["gust"], 900_001 + 1000 * k["gust"]],
    }


# -- runs -----------------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def suite_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("suite-run")
    cfg = tiny(tmp, "privileged_critic=true", "reward={tracking: log}")
    return training.train(cfg, tmp / "run", progress_bar=False)


def test_a_suite_run_records_scores_and_its_base(suite_run):
    evals = json.loads((suite_run / "evaluations.json").read_text())
    assert [e["steps"] for e in evals["evaluations"]] == [0, 128, 256]
    first = evals["evaluations"][0]
    assert set(first["tasks"]) == {"nominal", "gust"}
    # zero-initialized residual at step 0: the base controller, so the same score as the base's own evaluation
    assert first["score"] == pytest.approx(first["base_score"], rel=1e-12)
    assert evals["base"]["score"] == first["base_score"]
    assert evals["selected"] in ("model", "base")
    beat = [e for e in evals["evaluations"] if e["vs_base"]["ci"][1] < 1]  # the best has the lowest ratio of these
    best_record = min(beat or evals["evaluations"], key=lambda e: e["vs_base"]["ratio"])
    assert evals["best"] == {"steps": best_record["steps"], "score": best_record["score"],
                             "paired_ratio": best_record["vs_base"]["ratio"]}  # fmt: skip
    assert evals["selected"] == ("model" if best_record["vs_base"]["ci"][1] < 1 else "base")
    # the paired comparison with the base on the same episodes: at step 0 the agent is the base, ratio 1 exactly
    assert first["vs_base"]["ratio"] == pytest.approx(1.0, abs=1e-12) and first["vs_base"]["ci"] is not None
    assert evals["time_to_beat_base"] == time_to_beat(evals["evaluations"])


def test_a_run_ships_its_model_only_where_validation_tells_it_from_the_base():
    from types import SimpleNamespace

    from train.monitor import TrainingMonitor

    def selected(ci, score=0.6, base=0.62, paired=True):
        record = {"steps": 10, "score": score, **({"vs_base": {"ratio": 0.99, "ci": ci}} if paired else {})}
        run = SimpleNamespace(best={"steps": 10, "score": score}, base_score={"score": base},
                              records=[{"steps": 0, "score": base}, record])  # fmt: skip
        return TrainingMonitor.selection(run)

    assert selected([0.98, 0.999]) == "model"
    assert selected([0.98, 1.001]) == "base"  # a lower score, but the paired CI contains 1
    assert selected(None, paired=False) == "model"  # an older run's record: the score decides
    assert selected(None, score=0.63, paired=False) == "base"


def test_the_best_model_has_the_lowest_paired_ratio_among_the_evaluations_that_beat_the_base(tmp_path, monkeypatch):
    from types import SimpleNamespace

    from train import monitor

    def record(steps, score, ratio, upper):
        return {"steps": steps, "score": score, "vs_base": {"ratio": ratio, "ci": [0.9, upper]}}

    evaluations = iter([
        record(0, 0.62, 1.0, 1.0),
        record(10, 0.60, 0.995, 1.01),  # the lowest score; it does not beat the base (its CI reaches 1.01)
        record(20, 0.61, 0.99, 0.999),  # beats the base
        record(30, 0.605, 0.98, 1.02),  # a lower ratio, but it does not beat the base
        record(40, 0.607, 0.992, 0.995),  # a lower score than step 20's, a higher ratio
        record(50, 0.615, 0.985, 0.998),  # the lowest ratio of those that beat the base, the highest score of them
    ])  # fmt: skip
    saved = []
    monkeypatch.setattr(monitor, "save_model", lambda model, path: saved.append(path))
    monkeypatch.setattr(monitor, "save_normalizer", lambda *_: None)
    model = SimpleNamespace(get_vec_normalize_env=lambda: None, logger=SimpleNamespace(record=lambda *_: None))
    run = monitor.TrainingMonitor.__new__(monitor.TrainingMonitor)
    run.__dict__.update(config=None, records=[], best=None, run_dir=tmp_path, on_evaluation=None, wall_start=0.0,
                        base_score={"score": 0.62}, model=model)  # fmt: skip
    monkeypatch.setattr(run, "_evaluate_suite", lambda: next(evaluations), raising=False)
    monkeypatch.setattr(run, "write_curve", lambda: None, raising=False)
    run.objective = object()
    chosen = []
    for _ in range(6):
        run.evaluate()
        chosen.append(run.best["steps"])
    assert chosen == [0, 10, 20, 20, 20, 50]
    assert len(saved) == 4 and run.selection() == "model"
    assert run.best == {"steps": 50, "score": 0.615, "paired_ratio": 0.985}


def test_time_to_beat_is_the_first_evaluation_whose_ci_lies_below_one():
    records = [
        {"steps": 0, "wall_time": 5.0, "vs_base": {"ratio": 1.0, "ci": [1.0, 1.0]}},
        {"steps": 10, "wall_time": 60.0, "vs_base": {"ratio": 0.97, "ci": [0.95, 1.001]}},  # undecided
        {"steps": 20, "wall_time": 120.0, "vs_base": {"ratio": 0.96, "ci": [0.94, 0.99]}},
        {"steps": 30, "wall_time": 180.0, "vs_base": {"ratio": 0.95, "ci": [0.93, 0.98]}},
    ]
    assert time_to_beat(records) == {"steps": 20, "wall_time": 120.0, "ratio": 0.96, "ci": [0.94, 0.99]}
    assert time_to_beat(records[:2]) is None
    assert time_to_beat([{"steps": 0, "wall_time": 1.0, "score": 0.5}]) is None  # no base


def test_the_validation_in_lockstep_scores_as_the_per_task_batches(suite_run):
    """A run's validation runs every task's episodes in lockstep (one policy call per step); the leaderboard's
    per-task batches give the last evaluation's scores for the final model."""
    objective = validation_objective(load_config(suite_run / "config.yaml"))
    prepared = Prepared(Entrant(name="final", policy=POLICY_LOADER), {},
                        lambda env: load_policy(suite_run / "model.zip", env))  # fmt: skip
    overall, tasks = objective.score(objective.run_prepared(prepared))
    last = json.loads((suite_run / "evaluations.json").read_text())["evaluations"][-1]
    assert last["score"] == pytest.approx(overall, rel=1e-6)  # (batched matrix products: round-off at most)
    assert last["tasks"] == pytest.approx(tasks, rel=1e-6)


def test_a_suite_run_loads_as_the_leaderboard_would(suite_run):
    env = QuadSO3TrackVectorEnv(3, task="nominal", max_episode_steps=30)
    policy = load_policy(suite_run / "best_model.zip", env)  # the model itself, whatever was selected
    assert policy.critic_dim == env_stack.critic_dim(load_config(suite_run / "config.yaml"))
    r = rollout(env, policy, seed=910_000)
    assert np.isfinite(r.error_function).all()


def test_a_run_loads_where_the_critics_entries_have_changed_since(suite_run, monkeypatch):
    # A run trained when the critic read other entries (fewer or more) still loads and acts as it did: the actor
    # never reads them, so the loader pads with as many zeros as the model was trained with.
    import train.critic

    env = QuadSO3TrackVectorEnv(3, task="nominal", max_episode_steps=30)
    trained = env_stack.critic_dim(load_config(suite_run / "config.yaml"))
    before = rollout(env, load_policy(suite_run / "best_model.zip", env), seed=930_000)
    for change in (4, -3):
        monkeypatch.setattr(train.critic, "CRITIC_DIM", train.critic.CRITIC_DIM + change)
        policy = load_policy(suite_run / "best_model.zip", env)
        assert policy.critic_dim == trained != env_stack.critic_dim(load_config(suite_run / "config.yaml"))
        np.testing.assert_array_equal(rollout(env, policy, seed=930_000).action, before.action)
        monkeypatch.undo()


def test_a_run_whose_model_selection_kept_the_base_ships_the_base(suite_run, tmp_path):
    evals = json.loads((suite_run / "evaluations.json").read_text())
    (tmp_path / "run").mkdir()
    for name in ("config.yaml", "best_model.zip", "best_vecnormalize.npz"):
        (tmp_path / "run" / name).write_bytes((suite_run / name).read_bytes())
    (tmp_path / "run" / "evaluations.json").write_text(json.dumps({**evals, "selected": "base"}))
    gust = next(t for t in SUITE.tasks if t.name == "gust")
    env = QuadSO3TrackVectorEnv(3, task=gust.task, max_episode_steps=30, **gust.env)
    shipped = load_policy(tmp_path / "run", env)
    base = make_base(ENTRANT.policy, env, load_config(suite_run / "config.yaml").residual.base_kwargs)
    a, b = rollout(env, shipped, seed=920_000), rollout(env, base, seed=920_000)
    np.testing.assert_array_equal(a.action, b.action)
    assert "the run's policy is the base" in summary(tmp_path / "run")


def test_train_bench_times_a_config(capsys, monkeypatch):
    from train import bench

    timings, throughput = [], bench.throughput  # (measure's timings and counts, as throughput() gets them)
    monkeypatch.setattr(bench, "throughput", lambda *args: timings.append(args) or throughput(*args))
    path = REPO / "configs" / "residual.yaml"
    argv = [str(path), "--rollouts", "1", *[f"--set={item}" for item in TINY], "--set=eval.freq=1000"]
    assert bench.main(argv) == 0
    header, row = capsys.readouterr().out.strip().splitlines()
    assert header.split()[:3] == ["config", "algo", "envs"]
    name, algo, envs, rollout, learn, eval_s, first, end_to_end, env, share = row.split()
    assert (name, algo, envs, rollout) == ("residual", "ppo", "4", "128")
    learn, eval_s, first, end_to_end, env = (float(x.replace(",", "")) for x in (learn, eval_s, first, end_to_end, env))
    assert learn > 0 and eval_s > 0 and first > 0 and end_to_end > 0 and env > 0
    assert float(share.rstrip("%")) == pytest.approx(100 * learn / env, abs=0.06 + 100 * 0.5 / env)  # (rounding)
    # one timed rollout of 128 env steps, an evaluation every 1000 steps of a 256-step run
    ((steps, learn_s, first_s, eval_s, eval_freq, n_timesteps, size),) = timings
    assert (steps, eval_freq, n_timesteps, size) == (128, 1000, 256, 128)
    assert learn_s > 0 and first_s > 0 and eval_s > 0
    assert bench.main([str(path), "--rollouts", "0"]) == 2


def test_train_bench_trains_until_the_base_is_beaten(capsys):
    from train import bench

    path = REPO / "configs" / "residual.yaml"
    assert bench.main([str(path), "--to-beat", *[f"--set={item}" for item in TINY]]) == 0
    (line,) = capsys.readouterr().out.strip().splitlines()
    assert re.fullmatch(r"residual: (never beat the base within 256 env steps \(\d+ s\)|first beat the base at \d+ s "
                        r"\([\d,]+ env steps\): paired ratio [\d.]+ \[[\d.]+, [\d.]+\])", line), line  # fmt: skip
    assert bench.main([str(REPO / "configs" / "direct.yaml"), "--to-beat"]) == 2
    assert "--to-beat needs a residual section and env.suite" in capsys.readouterr().err


def test_stop_when_beaten_stops_at_the_first_evaluation_with_its_ci_below_one():
    from train.bench import StopWhenBeaten

    stop = StopWhenBeaten()
    stop.record({"steps": 0, "wall_time": 3.0, "vs_base": {"ratio": 1.0, "ci": [1.0, 1.0]}})
    assert stop._on_step() and stop.beaten is None
    stop.record({"steps": 128, "wall_time": 9.0, "vs_base": {"ratio": 0.97, "ci": [0.95, 0.99]}})
    assert not stop._on_step()
    assert stop.beaten == {"steps": 128, "wall_time": 9.0, "ratio": 0.97, "ci": [0.95, 0.99]}


def test_train_bench_throughput_from_timings():
    """The figures of made-up timings, by hand: 4096 steps of learn in 2.048 s are 2000 steps/s, 0.5 ms a step; an
    evaluation of 10 s every 100,000 steps adds 0.1 ms a step, and the first one's extra 50 s once in 10^6 steps
    0.05 ms: 0.65 ms a step end to end."""
    from train.bench import Throughput, throughput

    t = throughput(4096, 2.048, 60.0, 10.0, 100_000, 1_000_000, 512)
    assert isinstance(t, Throughput)
    assert set(t) == {"learn", "eval_s", "first_eval_s", "end_to_end", "rollout"}
    assert t["learn"] == pytest.approx(2000.0, rel=1e-12)
    assert (t["eval_s"], t["first_eval_s"], t["rollout"]) == (10.0, 60.0, 512)
    assert t["end_to_end"] == pytest.approx(1 / 0.65e-3, rel=1e-12)
    # without a first-evaluation overhead (none, or a first evaluation faster than the next): 0.6 ms a step
    for first in (10.0, 4.0):
        assert throughput(4096, 2.048, first, 10.0, 100_000, 1_000_000, 512)["end_to_end"] == pytest.approx(
            1 / 0.6e-3, rel=1e-12
        )
    # the overhead amortized over a run 10 times shorter: 0.5 ms an extra step, 1.1 ms in all
    assert throughput(4096, 2.048, 60.0, 10.0, 100_000, 100_000, 512)["end_to_end"] == pytest.approx(
        1 / 1.1e-3, rel=1e-12
    )


def test_a_suite_run_resumes_with_its_base_score_and_critic(suite_run, tmp_path):
    """--resume of a suite run with the asymmetric critic: the checkpoint's policy class and the base's score come
    back, and the run reaches its new step target with every evaluation scored against the same base."""
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    for path in suite_run.rglob("*"):
        if path.is_file() and "tb" not in path.relative_to(suite_run).parts:
            target = run_dir / path.relative_to(suite_run)
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(path.read_bytes())
    before = json.loads((run_dir / "evaluations.json").read_text())
    training.resume(run_dir, n_timesteps=384, progress_bar=False)
    after = json.loads((run_dir / "evaluations.json").read_text())
    assert [e["steps"] for e in after["evaluations"]] == [0, 128, 256, 384]
    assert {e["base_score"] for e in after["evaluations"]} == {before["base"]["score"]}
    from stable_baselines3 import PPO

    from train.policies import AsymmetricActorCriticPolicy

    assert isinstance(PPO.load(run_dir / "model.zip").policy, AsymmetricActorCriticPolicy)
