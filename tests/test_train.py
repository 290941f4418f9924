"""Training stack: the residual wrapper, config validation, the CLIs end to end, loading a run for evaluation.

Everything runs tiny (4 envs, 50-step episodes, ~1-2k env steps per training) so that the file stays a smoke test,
not a training run. The trainings use the shipped configs, shrunk with ``--set`` overrides.
"""

from __future__ import annotations

import copy
import functools
import json
import re
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("sb3_contrib")
torch = pytest.importorskip("torch")

from gymnasium.vector import AutoresetMode  # noqa: E402
from stable_baselines3 import PPO, SAC  # noqa: E402
from stable_baselines3.common.callbacks import BaseCallback  # noqa: E402

from baselines.pd_compensator import PDCompensator  # noqa: E402
from quad_env import seeds  # noqa: E402
from quad_env.evaluation import rollout  # noqa: E402
from quad_env.schema import ConfigError, parse_yaml, resolve_target  # noqa: E402
from quad_env.vector_env import QuadSO3TrackVectorEnv  # noqa: E402
from quad_env.wrappers import ResidualActionWrapper, ResidualWrapper, make_base  # noqa: E402
from train import cli, training  # noqa: E402
from train.artifacts import Normalizer  # noqa: E402
from train.config import apply_overrides, dump_config, load_config, parse_config  # noqa: E402
from train.env_stack import make_training_env  # noqa: E402
from train.loader import BaseOnlyPolicy, ResidualPolicy, load_policy  # noqa: E402
from train.model import build_model, sb3_algo_kwargs  # noqa: E402
from train.runs import model_files  # noqa: E402
from train.sb3_vec import SB3VecEnv  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
CONFIGS = sorted((REPO / "configs").glob("*.yaml"))
TRAIN_CONFIGS = {
    "residual": "ppo",
    "residual_v1": "ppo",
    "residual_recurrent": "recurrent_ppo",
    "direct": "ppo",
    "sac_residual": "sac",
}
REALISTIC = "QuadSO3Track-Realistic-v0"

# Shrinks any shipped config to a smoke run: 4 envs, 50-step episodes, evaluations on 4 episodes.
TINY = [
    "env.n_envs=4",
    "env.kwargs.max_episode_steps=50",
    "eval.episodes=4",
    "torch_threads=1",
]
PPO_TINY = [
    *TINY,
    "algo.n_steps=64",  # rollouts of 256 env steps
    "algo.batch_size=128",
    "algo.n_epochs=2",
    "policy_kwargs.net_arch=[32, 32]",
    "residual.history=2",
    "critic_warmup_steps=256",
    "eval.freq=512",
    "checkpoint_freq=512",
    "n_timesteps=1536",
]
SAC_TINY = [
    *TINY,
    "algo.learning_starts=200",
    "algo.buffer_size=5000",
    "algo.batch_size=64",
    "algo.gradient_steps=1",
    "policy_kwargs.net_arch=[32, 32]",
    "critic_warmup_steps=300",
    "eval.freq=500",
    "checkpoint_freq=500",
    "n_timesteps=1000",
]
RECURRENT_TINY = [
    *TINY,
    "algo.n_steps=32",
    "algo.batch_size=64",
    "algo.n_epochs=2",
    "policy_kwargs.lstm_hidden_size=16",
    "policy_kwargs.net_arch={pi: [16], vf: [16]}",
    "critic_warmup_steps=0",
    "eval.freq=512",
    "checkpoint_freq=512",
    "n_timesteps=1024",
]
RUN_FILES = (
    "config.yaml",
    "policy.json",
    "model.zip",
    "vecnormalize.npz",
    "best_model.zip",
    "best_vecnormalize.npz",
    "evaluations.json",
    "learning_curve.png",
    "checkpoints/latest.json",
)


def tiny_config(name: str, overrides: list[str], tmp: Path):
    return load_config(REPO / "configs" / f"{name}.yaml", overrides=[*overrides, f"output={tmp}"])


class Crash(Exception):
    pass


class Interrupt(BaseCallback):
    """Raises (as a crash would) once ``num_timesteps`` reaches ``at``."""

    def __init__(self, at: int):
        super().__init__()
        self.at = at

    def _on_step(self) -> bool:
        if self.num_timesteps >= self.at:
            raise Crash
        return True


@pytest.fixture(scope="module", autouse=True)
def single_threaded():
    """The trainer sets 1 torch and 1 numba thread (config defaults); restore the process's settings afterwards."""
    import numba

    saved = torch.get_num_threads(), numba.get_num_threads()
    torch.set_num_threads(1)
    numba.set_num_threads(1)
    yield
    torch.set_num_threads(saved[0])
    numba.set_num_threads(saved[1])


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    return tmp_path_factory.mktemp("runs")


@pytest.fixture(scope="module")
def ppo_run(runs):
    """A PPO residual smoke run through the CLI (history and base action in the observation)."""
    out = runs / "ppo"
    argv = [str(REPO / "configs/residual_v1.yaml"), "--out", str(out), "--no-progress-bar", "--seed", "100000"]
    for item in PPO_TINY:
        argv += ["--set", item]
    assert cli.main("ppo", argv) == 0
    return out


# -- the residual wrapper ----------------------------------------------------------------------------------------


def native(n: int, mode: AutoresetMode, steps: int = 30, task: str = "realistic") -> QuadSO3TrackVectorEnv:
    return QuadSO3TrackVectorEnv(n, task=task, max_episode_steps=steps, autoreset_mode=mode, max_error_angle=None)


def test_wrapper_imports_no_baselines_or_train():
    code = (
        "import sys, quad_env.wrappers; "
        "bad = [m for m in sys.modules if m.split('.')[0] in ('baselines', 'train', 'stable_baselines3')]; "
        "assert not bad, bad"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=REPO)


def test_wrapper_spaces_and_action_combination():
    env = native(3, AutoresetMode.SAME_STEP)
    base_value = np.array([0.9, -0.5, 0.0])
    w = ResidualActionWrapper(env, lambda obs: np.tile(base_value, (len(obs), 1)), scale=0.2, include_base_action=True,
                              history=2)  # fmt: skip
    assert w.single_observation_space.shape == (15 + 3 + 12,) and w.observation_space.shape == (3, 30)
    assert w.single_action_space == gym.spaces.Box(-1, 1, (3,), np.float32)
    space = w.single_observation_space
    np.testing.assert_array_equal(space.low[15:18], -1.0)
    np.testing.assert_allclose(space.high[18:21], 6 * np.pi, rtol=1e-6)  # zeta - zeta_d: obs bounds 3 pi each
    np.testing.assert_array_equal(space.high[21:24], 60.0)  # rates: 2 max_rate
    obs, _ = w.reset(seed=5)
    np.testing.assert_array_equal(obs[:, 15:18], np.tile(base_value, (3, 1)).astype(np.float32))
    np.testing.assert_array_equal(obs[:, 18:], 0.0)  # no history at the episode start
    residual = np.array([[1.0, 1.0, 1.0], [-1.0, -1.0, -1.0], [5.0, -7.0, 0.5]])  # residuals clipped to [-1, 1]
    obs, *_, info = w.step(residual)
    expected = np.clip(base_value + 0.2 * np.clip(residual, -1, 1), -1, 1)
    np.testing.assert_allclose(w.last_action, expected, rtol=0, atol=1e-15)
    np.testing.assert_allclose(info["torque_command"], expected * 2.0, rtol=1e-12)  # max_torque 2 N m
    assert np.all(w.last_action[0] <= 1.0) and w.last_action[0, 0] == 1.0
    assert all(space.contains(o) for o in obs)


def _errors(obs):
    return np.concatenate([obs[:, 0:3] - obs[:, 6:9], obs[:, 3:6] - obs[:, 9:12]], axis=1)


def test_wrapper_autoreset_modes_agree_and_history_restarts():
    """SAME_STEP and NEXT_STEP see the same extended observations (NEXT_STEP has one extra reset step per episode);
    the history holds the previous errors and is zero at every episode start."""
    steps, n, H = 12, 2, 3
    same = ResidualActionWrapper(native(n, AutoresetMode.SAME_STEP, steps, "payload"), None, scale=1.0, history=H)
    nxt = ResidualActionWrapper(native(n, AutoresetMode.NEXT_STEP, steps, "payload"), None, scale=1.0, history=H)
    rng = np.random.default_rng(0)
    o_same, _ = same.reset(seed=7)
    o_next, _ = nxt.reset(seed=7)
    np.testing.assert_array_equal(o_same, o_next)
    prev = o_same
    for t in range(2 * steps):
        a = rng.uniform(-0.2, 0.2, (n, 3))
        o_same, _, term, trunc, info = same.step(a)
        o_next, *_ = nxt.step(a)
        if t % steps == steps - 1:  # episodes end together (time limit)
            assert trunc.all() and not term.any()
            final = np.stack(info["final_obs"])
            np.testing.assert_array_equal(final, o_next)  # NEXT_STEP returns the final obs now ...
            np.testing.assert_array_equal(final[:, 15:21], _errors(prev))  # ... with the history continued
            o_reset, r, term2, trunc2, _ = nxt.step(np.zeros((n, 3)))  # ... and the new episode's first next
            assert not (term2 | trunc2).any() and np.all(r == 0)
            np.testing.assert_array_equal(o_same, o_reset)
            np.testing.assert_array_equal(o_same[:, 15:], 0.0)
        else:
            np.testing.assert_array_equal(o_same, o_next)
            k = min(t % steps + 1, H)  # history entries filled so far in this episode
            np.testing.assert_array_equal(o_same[:, 15:21], _errors(prev))
            np.testing.assert_array_equal(o_same[:, 15 + 6 * k :], 0.0)
        prev = o_same


def test_wrapper_stateful_base_reset_hook_called_on_episode_starts():
    class Counter:
        """A stateful base: counts its calls per env since the episode start."""

        def __init__(self):
            self.count = np.zeros(0)
            self.resets = []

        def __call__(self, obs):
            self.count += 1
            return np.zeros((len(obs), 3))

        def reset_envs(self, mask):
            if len(self.count) != len(mask):
                self.count = np.zeros(len(mask))
            self.resets.append(mask.copy())
            self.count[mask] = 0

    for mode in (AutoresetMode.SAME_STEP, AutoresetMode.NEXT_STEP):
        base = Counter()
        w = ResidualActionWrapper(native(2, mode, 5), base, scale=0.5, reset_envs=base.reset_envs)
        w.reset(seed=0)
        assert len(base.resets) == 1 and base.resets[0].all() and np.all(base.count == 1)
        for _ in range(5):
            w.step(np.zeros((2, 3)))
        assert len(base.resets) == (2 if mode == AutoresetMode.SAME_STEP else 1)  # once per step, never twice
        np.testing.assert_array_equal(base.count, 1 if mode == AutoresetMode.SAME_STEP else 6)
        w.step(np.zeros((2, 3)))
        assert len(base.resets) == 2 and base.resets[-1].all()


def test_sb3_adapter_over_the_wrapper_extends_terminal_observation():
    venv = native(3, AutoresetMode.SAME_STEP, 4)
    w = ResidualActionWrapper(venv, PDCompensator.from_env(venv), scale=0.2, include_base_action=True, history=1)
    env = SB3VecEnv(w)
    assert env.observation_space.shape == (15 + 3 + 6,)
    env.seed(1)
    env.reset()
    for _ in range(4):
        obs, _, dones, infos = env.step(np.zeros((3, 3), np.float32))
    assert dones.all() and all(info["terminal_observation"].shape == (24,) for info in infos)
    assert obs.shape == (3, 24) and np.all(obs[:, 18:] == 0)


def test_single_env_wrapper_is_the_vector_wrapper_for_one_env():
    """ResidualWrapper on gymnasium.make(id) sees and applies exactly what ResidualActionWrapper does on a vector env
    of one (same seed, same residuals), with the base named by a "module:attr" string; episodes restart at reset."""
    kwargs = {"task": "realistic", "max_episode_steps": 20}
    single = ResidualWrapper(
        gym.make(REALISTIC, **kwargs),
        "baselines.pd_compensator:PDCompensator",
        {"eta": 8.0},
        scale=0.3,
        include_base_action=True,
        history=2,
    )
    venv = QuadSO3TrackVectorEnv(1, autoreset_mode=AutoresetMode.SAME_STEP, **kwargs)
    base = PDCompensator.from_env(venv, eta=8.0)
    vector = ResidualActionWrapper(venv, base, scale=0.3, include_base_action=True, history=2)
    assert single.observation_space == vector.single_observation_space and single.observation_space.shape == (30,)
    assert single.action_space == vector.single_action_space
    rng = np.random.default_rng(3)
    for seed in (11, 12):  # two episodes: the history starts afresh at reset
        o1, _ = single.reset(seed=seed)
        o2, _ = vector.reset(seed=seed)
        np.testing.assert_array_equal(o1, o2[0])
        assert np.all(o1[18:] == 0) and np.any(o1[15:18] != 0)
        done = False
        while not done:
            residual = rng.uniform(-1.5, 1.5, 3).astype(np.float32)
            o1, r1, term, trunc, _ = single.step(residual)
            o2, r2, *_ = vector.step(residual[None])
            np.testing.assert_array_equal(single.last_action, vector.last_action[0])
            assert r1 == r2[0]
            done = term or trunc
            if not done:
                np.testing.assert_array_equal(o1, o2[0])
                assert single.observation_space.contains(o1)
    assert trunc


def test_single_env_wrapper_passes_sb3_env_checks_and_names_bad_bases():
    from stable_baselines3.common.env_checker import check_env

    env = gym.make(REALISTIC, max_episode_steps=20)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(ResidualWrapper(env, PDCompensator, include_base_action=True, history=1))
    calls = []
    w = ResidualWrapper(env, lambda obs: calls.append(obs.shape) or np.full((len(obs), 3), 0.5), scale=0.1)
    w.reset(seed=0)
    w.step(np.ones(3))
    np.testing.assert_allclose(w.last_action, 0.6)
    assert calls == [(1, 15), (1, 15)]  # one call per observation, on a batch of one
    with pytest.raises(ValueError, match=r"cannot import module 'baselines\.nope'"):
        make_base("baselines.nope:Thing", env)
    with pytest.raises(ValueError, match=r"expected 'module:attr' \(e.g. [a-z.]+:\w+\), got 'PDCompensator'"):
        make_base("PDCompensator", env)
    with pytest.raises(ValueError, match=r"base_kwargs \['eta'\] need a base class with from_env"):
        make_base(np.zeros_like, env, {"eta": 1.0})
    with pytest.raises(TypeError, match=r"base class int has no from_env"):
        make_base("builtins:int", env)
    built = PDCompensator.from_env(env)
    assert make_base(built, env) is built  # a controller already built is used as it is
    assert isinstance(make_base("baselines.pd_compensator:PDCompensator", env, {"eta": 3.0}), PDCompensator)
    with pytest.raises(RuntimeError, match="call reset"):
        ResidualWrapper(gym.make(REALISTIC)).step(np.zeros(3))
    assert resolve_target("baselines.pd_compensator:PDCompensator") is PDCompensator


# -- configs ------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(TRAIN_CONFIGS))
def test_every_shipped_config_loads(name):
    path = REPO / "configs" / f"{name}.yaml"
    cfg = load_config(path)
    assert cfg.algo.name == TRAIN_CONFIGS[path.stem] and cfg.name == path.stem
    assert seeds.seed_problem(cfg.seed, cfg.env.n_envs, "training") is None
    assert cfg.eval.seed in seeds.RANGES["validation"]
    assert cfg.torch_threads <= 2  # (the machine this is made for has 2 cores)
    assert parse_config(parse_yaml(dump_config(cfg))) == cfg  # the resolved config round-trips


def test_every_training_config_is_tested():
    """Every YAML in configs/ except the leaderboard suite is a training config loaded above."""
    assert {p.stem for p in CONFIGS} - {"leaderboard"} == set(TRAIN_CONFIGS)


@pytest.mark.parametrize(
    ("override", "message"),
    [
        # unknown keys, each with the valid keys of its section
        ("algo.learning_rat=1.0e-4", r"^algo\.learning_rat: unknown key; valid keys: .*learning_rate"),
        ("env.kwargs.max_episode_step=10", r"^env\.kwargs\.max_episode_step: unknown key; valid keys: .*max_e"),
        ("eval.episode=3", r"^eval\.episode: unknown key; valid keys: freq, episodes, seed$"),
        ("policy_kwargs.net_arc=[64]", r"^policy_kwargs\.net_arc: unknown key; valid keys: net_arch, "),
        ("residual.base_kwargs.etta=3", r"^residual\.base_kwargs\.etta: unknown key; valid keys: eta, "),
        ("policy_kwargs.net_arch={pi: [64], qf: [64]}", r"^policy_kwargs\.net_arch\.qf: unknown key; valid keys: pi, "),
        ("bogus=1", r"^bogus: unknown key; valid keys: name, env, algo, "),
        ("algo.kwargs={learning_rate: 1.0e-4}", r"^algo\.kwargs: not an SB3 argument: .* in the algo section itself"),
        # wrong types: strict, no strings for numbers or bools
        ("algo.n_steps=12.5", r"^algo\.n_steps: Input should be a valid integer \(got 12\.5\)"),
        ("algo.n_steps=true", r"^algo\.n_steps: Input should be a valid integer \(got True\)"),
        ("algo.n_steps='3'", r"^algo\.n_steps: Input should be a valid integer \(got '3'\)"),
        ("algo.learning_rate=lin_3e-4", r"^algo\.learning_rate: expected a number \(.*schedules cannot be given"),
        ("residual.include_base_action=1", r"^residual\.include_base_action: Input should be a valid boolean"),
        ("normalize.obs='no'", r"^normalize\.obs: Input should be a valid boolean \(got 'no'\)"),
        ("normalize.obs=yes please", r"^normalize\.obs: Input should be a valid boolean"),
        ("residual.base_kwargs.eta='8'", r"^residual\.base_kwargs\.eta: Input should be a valid number"),
        ("env.kwargs.max_episode_steps='50'", r"^env\.kwargs\.max_episode_steps: Input should be a valid integer"),
        ("log_std_init=small", r"^log_std_init: Input should be a valid number"),
        ("policy_kwargs.activation_fn=torch.nn.Tanh", r"^policy_kwargs\.activation_fn: Input should be 'tanh', 'relu'"),
        ("policy_kwargs.features_extractor_class=Flatten", r"^policy_kwargs\.features_extractor_class: needs a Python"),
        # bad values, with the allowed range
        ("residual.scale=1.5", r"^residual\.scale: must lie in \(0, 1\] \(got 1\.5\)"),
        ("residual.scale=0", r"^residual\.scale: must lie in \(0, 1\] \(got 0"),
        ("residual.history=-1", r"^residual\.history: must lie in \[0, 100\]"),
        ("policy_kwargs.net_arch=[64, 0]", r"^policy_kwargs\.net_arch\[1\]: must be >= 1"),
        ("algo.gamma=1.2", r"^algo\.gamma: must lie in \(0, 1\]"),
        ("n_timesteps=-5", r"^n_timesteps: must be >= 0"),
        ("algo.batch_size=1000", r"^algo\.batch_size: must divide the rollout size n_steps \* env\.n_envs = 256 \* 64"),
        ("residual.base=baselines.nope:Thing", r"^residual\.base: cannot import module 'baselines\.nope'"),
        ("env.kwargs.task=nope", r"^env\.kwargs\.task: unknown task 'nope'; presets: "),
        ("policy_kwargs.log_std_init=-1.0", r"^log_std_init: given twice"),
        # what the trainer sets
        ("algo.seed=3", r"^algo\.seed: set by the trainer; use the top-level seed"),
        ("algo.policy_kwargs={}", r"^algo\.policy_kwargs: set by the trainer"),
        ("env.kwargs.num_envs=3", r"^env\.kwargs\.num_envs: set by the trainer"),
        ("algo.name=sac", r"^algo\.name: the config is for 'sac' but the trainer is 'ppo'"),
        # seed ranges (64 envs: seeds seed .. seed + 63)
        (
            "seed=42",
            r"^seed: must lie in \[100000, 899936\]: seeds 42 to 105 are not all in the training seeds "
            r"100,000-899,999; 42 is one of the tuning seeds 0-99,999 \(env i gets seed \+ i\)",
        ),
        ("seed=950000", r"^seed: must lie in \[100000, 899936\].*; 950,000 is one of the validation seeds"),
        ("seed=10000000", r"^seed: must lie in .*; 10,000,000 is one of the held-out seeds .* only the leaderboard"),
        ("eval.seed=100000", r"^eval\.seed: must lie in \[900000, 999968\]"),
        ("eval.seed=999990", r"^eval\.seed: must lie in \[900000, 999968\]"),
        # env ids: registered quad_env ones only
        ("env.id=QuadSO3Track-Nope-v0", r"^env\.id: not a registered environment; quad_env ids: QuadSO3Track-v0, "),
        ("env.id=Nope-v0", r"^env\.id: not a registered environment; quad_env ids: "),
        ("env.id=CartPole-v1", r"^env\.id: not a quad_env environment; quad_env ids: .*QuadSO3Track-Realistic-v0"),
    ],
)
def test_config_errors_name_the_key(override, message):
    path = REPO / "configs/residual_v1.yaml"
    with pytest.raises(ConfigError) as err:
        load_config(path, algo="ppo", overrides=[override])
    head = f"config {path}: "
    assert str(err.value).startswith(head)
    assert re.search(message, str(err.value)[len(head) :]), str(err.value)


def test_config_errors_are_all_reported():
    with pytest.raises(ConfigError) as err:
        load_config(
            REPO / "configs/residual_v1.yaml", overrides=["residual.scale=2", "eval.episode=3", "algo.gamma='x'"]
        )
    lines = str(err.value).splitlines()[1:]
    assert [line.split(":")[0].strip() for line in lines] == ["algo.gamma", "residual.scale", "eval.episode"]


def test_config_set_overrides_and_yaml_floats():
    cfg = load_config(
        REPO / "configs/residual_v1.yaml",
        algo="ppo",
        overrides=["algo.learning_rate=1e-4", "env.kwargs.max_episode_steps=200", "residual.scale=0.1"],
    )
    assert cfg.algo.kwargs["learning_rate"] == 1e-4 and isinstance(cfg.algo.kwargs["learning_rate"], float)
    assert cfg.env.kwargs["max_episode_steps"] == 200 and cfg.residual.scale == 0.1
    plain = load_config(REPO / "configs/residual_v1.yaml", overrides=["residual=null", "policy_kwargs.net_arch=[8]"])
    assert plain.residual is None and list(plain.policy_kwargs["net_arch"]) == [8]
    with pytest.raises(ConfigError, match=r"expected section\.key=value"):
        apply_overrides({}, ["no_equals_sign"])
    with pytest.raises(ConfigError, match=r"^residual\.scale: is not a mapping"):
        apply_overrides({"residual": {"scale": 0.2}}, ["residual.scale.x=1"])
    with pytest.raises(ConfigError, match=r"--set algo\.gamma is not valid YAML"):
        apply_overrides({}, ["algo.gamma=[0.9"])
    sac = load_config(REPO / "configs/sac_residual.yaml")
    assert sb3_algo_kwargs(sac)["train_freq"] == (1, "step")  # a tuple for SB3, a list in YAML
    assert "train_freq: [1, step]" in dump_config(sac)


MINIMAL = "env: {id: QuadSO3Track-Nominal-v0, n_envs: 4}\nalgo: {name: ppo}\nn_timesteps: 1000\n"


def test_config_file_rules(tmp_path):
    """YAML 1.2 floats, duplicate keys, and strict types in a config file (not only in --set values)."""
    path = tmp_path / "mini.yaml"
    path.write_text(MINIMAL.replace("{name: ppo}", "{name: ppo, learning_rate: 1e-4, n_steps: 8, batch_size: 32}"))
    cfg = load_config(path)
    assert cfg.name == "mini" and cfg.algo.kwargs["learning_rate"] == 1e-4
    assert isinstance(cfg.algo.kwargs["learning_rate"], float)
    path.write_text(MINIMAL + "seed: 100000\nseed: 200000\n")
    with pytest.raises(ConfigError, match=r"duplicate key 'seed'"):
        load_config(path)
    for text, message in [
        ("normalize: {obs: 'no'}", r"normalize\.obs: Input should be a valid boolean \(got 'no'\)"),
        ("residual: {history: '3'}", r"residual\.history: Input should be a valid integer \(got '3'\)"),
        ("eval: {episodes: 3.0}", r"eval\.episodes: Input should be a valid integer \(got 3\.0\)"),
    ]:
        path.write_text(MINIMAL + text + "\n")
        with pytest.raises(ConfigError, match=message):
            load_config(path)
    path.write_text(MINIMAL + "residual: {scale: 1}\nnormalize: {obs: false}\n")  # an int where a float is wanted
    cfg = load_config(path)
    assert cfg.residual.scale == 1.0 and isinstance(cfg.residual.scale, float) and cfg.normalize.obs is False
    with pytest.raises(ConfigError, match=r"mini\.yaml: algo: required key is missing"):
        parse_config(parse_yaml(MINIMAL.replace("algo: {name: ppo}\n", "")), what=f"config {path}")
    assert parse_config(parse_yaml(MINIMAL.replace("algo: {name: ppo}\n", "")), algo="sac").algo.name == "sac"


def test_parsing_builds_no_env_and_no_model(monkeypatch):
    """Validation reads signatures and the registry; it never calls gymnasium.make, an env, its core, a base
    controller or an SB3 constructor (each is replaced by one that fails, keeping its signature)."""
    from sb3_contrib import RecurrentPPO

    import quad_env.core
    import quad_env.env
    from train import callees

    def refuse(original):
        @functools.wraps(original)
        def built(*args, **kwargs):
            raise AssertionError(f"parsing a config called {original.__qualname__}")

        return built

    owners = [(gym, "make"), (gym, "make_vec"), (gym.vector, "SyncVectorEnv")]
    owners += [(cls, "__init__") for cls in (QuadSO3TrackVectorEnv, quad_env.env.QuadSO3TrackEnv)]
    owners += [(cls, "__init__") for cls in (quad_env.core.TrackingCore, PDCompensator, PPO, SAC, RecurrentPPO)]
    for owner, name in owners:
        monkeypatch.setattr(owner, name, refuse(getattr(owner, name)))
    for cached in (callees.env_arguments, callees.algo_arguments, callees.policy_arguments, callees.base_arguments):
        cached.cache_clear()  # (so that these are read afresh, under the patches)
    for name, algo in TRAIN_CONFIGS.items():
        cfg = load_config(REPO / "configs" / f"{name}.yaml", algo=algo, overrides=["env.kwargs={task: payload}"])
        assert cfg.env.kwargs == {"task": "payload"}
    with pytest.raises(ConfigError, match=r"env\.kwargs\.max_rate: Input should be a valid number"):
        load_config(REPO / "configs/residual_v1.yaml", overrides=["env.kwargs.max_rate=fast"])
    with pytest.raises(AssertionError, match="parsing a config called"):
        gym.make_vec(REALISTIC, num_envs=1, vectorization_mode="vector_entry_point")


def test_cli_reports_config_errors(capsys, tmp_path):
    argv = [str(REPO / "configs/residual_v1.yaml"), "--out", str(tmp_path / "x"), "--set", "algo.n_step=3"]
    assert cli.main("ppo", argv) == 2
    assert "algo.n_step: unknown key; valid keys: policy, learning_rate, n_steps" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_dumped_config_reads_back_equal(tmp_path):
    """What a run directory's config.yaml holds reads back as the same config, including strings that look like
    numbers, tuples for SB3 and every default."""
    cfg = load_config(
        REPO / "configs/sac_residual.yaml", overrides=["output='1e3'", "env.kwargs={max_torque: [1, 2, 3]}"]
    )
    assert cfg.output == "1e3" and cfg.env.kwargs["max_torque"] == (1.0, 2.0, 3.0)
    path = tmp_path / "config.yaml"
    path.write_text(dump_config(cfg))
    again = load_config(path)
    assert again == cfg and dump_config(again) == path.read_text()
    assert cfg.replace(**{"residual.scale": 0.5}).residual.scale == 0.5


# -- bad input: refused before anything is written; nothing left that blocks a re-run ------------------------------


def tiny_argv(out: Path, *overrides: str) -> list[str]:
    argv = [str(REPO / "configs/residual_v1.yaml"), "--out", str(out), "--no-progress-bar"]
    for item in [*PPO_TINY, *overrides]:
        argv += ["--set", item]
    return argv


def test_cli_refuses_foreign_env_ids_and_bad_devices_before_writing(ppo_run, tmp_path, capsys):
    foreign = tmp_path / "foreign.yaml"
    text = (REPO / "configs/residual_v1.yaml").read_text()
    foreign.write_text(text.replace("id: QuadSO3Track-Realistic-v0", "id: Pendulum-v1"))
    runs_dir, out = tmp_path / "runs", tmp_path / "out"
    cases = [
        ([str(foreign)], rf"^error: config {foreign}: env\.id: not a quad_env environment; quad_env ids: Quad"),
        (tiny_argv(out, "env.id=CartPole-v1"), r"^error: config .*: env\.id: not a quad_env environment; quad_env"),
        (tiny_argv(out, "env.id=Quad-v9"), r"^error: config .*: env\.id: not a registered environment; quad_env"),
        ([*tiny_argv(out), "--device", "bogus"], r"^error: --device 'bogus': not a torch device; use cpu, cuda, "),
        ([*tiny_argv(out), "--device", "cuda:7"], r"^error: --device 'cuda:7': (CUDA is not available|there are)"),
        ([str(foreign), "--device", "bogus"], r"^error: --device 'bogus': not a torch device"),
    ]
    for argv, message in cases:
        assert cli.main("ppo", [*argv, "--set", f"output={runs_dir}"]) == 2, argv
        err = capsys.readouterr().err
        assert re.search(message, err) and err.count("\n") == 1, err  # one line
        assert sorted(p.name for p in tmp_path.iterdir()) == ["foreign.yaml"]  # no run directory, no output dir
    files = {p: p.read_bytes() for p in ppo_run.rglob("*") if p.is_file()}
    assert cli.main("ppo", ["--resume", str(ppo_run), "--device", "bogus"]) == 2
    assert "--device 'bogus': not a torch device" in capsys.readouterr().err
    assert {p: p.read_bytes() for p in ppo_run.rglob("*") if p.is_file()} == files  # the run untouched
    with pytest.raises(ValueError, match="not a torch device"):
        training.train(tiny_config("residual_v1", PPO_TINY, runs_dir), out, device="bogus")
    assert not out.exists()


def test_a_new_run_directory_appears_complete_or_not_at_all(tmp_path, monkeypatch):
    def broken(config):
        raise OSError("disk full")

    monkeypatch.setattr("train.runs.policy_json", broken)
    with pytest.raises(OSError, match="disk full"):
        training.train(tiny_config("residual_v1", PPO_TINY, tmp_path), tmp_path / "run", progress_bar=False)
    assert list(tmp_path.iterdir()) == []  # neither the run directory nor its temporary twin


def test_a_run_stopped_before_its_first_checkpoint_blocks_nothing(runs, capsys):
    """Killed before its first checkpoint, a run leaves config.yaml and the first evaluation but nothing to resume:
    a re-run with the same --out (here with --timesteps 300: rounded up to whole rollouts, and recorded so) and
    --resume both train it afresh in place. A run with a checkpoint is never trained over."""
    for how in ("rerun", "resume"):
        run_dir = runs / f"stopped-{how}"
        cfg = tiny_config("residual_v1", [*PPO_TINY, "n_timesteps=512"], runs)
        with pytest.raises(Crash):
            training.train(cfg, run_dir, progress_bar=False, callbacks=[Interrupt(300)])  # checkpoint_freq 512
        assert (run_dir / "config.yaml").is_file() and (run_dir / "best_model.zip").is_file()
        assert not (run_dir / "checkpoints/latest.json").exists() and not (run_dir / "model.zip").exists()
        (run_dir / ".evaluations.json.x1y2.tmp").write_text("{")  # what a kill during an atomic write leaves
        capsys.readouterr()
        if how == "rerun":
            argv = [*tiny_argv(run_dir), "--timesteps", "300"]
        else:
            argv = ["--resume", str(run_dir), "--no-progress-bar"]
        assert cli.main("ppo", argv) == 0
        err = capsys.readouterr().err
        assert f"note: {run_dir} held a run that stopped before its first checkpoint; training it afresh" in err
        _check_run(run_dir, "ppo", [512])
        assert load_config(run_dir / "config.yaml").n_timesteps == 512 == PPO.load(run_dir / "model.zip").num_timesteps
        steps = [e["steps"] for e in json.loads((run_dir / "evaluations.json").read_text())["evaluations"]]
        assert steps == [0, 512]
        assert sorted(p.name for p in (run_dir / "tb").iterdir()) == ["run_0", "stopped-1"]  # the stopped logs kept
        assert any((run_dir / "tb/stopped-1/run_0").glob("events.out.tfevents.*"))
        if how == "rerun":
            assert "note: n_timesteps 300 rounded up to 512: SB3 trains whole rollouts of n_steps * env.n_envs" in err
    assert cli.main("ppo", tiny_argv(run_dir)) == 2
    assert capsys.readouterr().err == f"error: {run_dir} already holds a run; use --resume {run_dir} or another --out\n"


def test_whole_rollouts_round_up_to_what_sb3_runs(tmp_path):
    ppo = tiny_config("residual_v1", [*PPO_TINY, "n_timesteps=300"], tmp_path)
    assert training.rollout_size(ppo) == 64 * 4
    rounded, note = training.whole_rollouts(ppo)
    assert rounded.n_timesteps == 512 and rounded.replace(n_timesteps=300) == ppo and "300 rounded up to 512" in note
    assert training.whole_rollouts(rounded) == (rounded, None)
    sac = tiny_config("sac_residual", [*SAC_TINY, "n_timesteps=1001"], tmp_path)
    assert training.rollout_size(sac) == 4 and training.whole_rollouts(sac)[0].n_timesteps == 1004
    sac = sac.replace(**{"algo.train_freq": [2, "step"]})
    assert training.rollout_size(sac) == 8 and training.whole_rollouts(sac)[0].n_timesteps == 1008
    episodes = sac.replace(**{"algo.train_freq": [1, "episode"]})
    assert training.rollout_size(episodes) is None and training.whole_rollouts(episodes) == (episodes, None)
    recurrent = tiny_config("residual_recurrent", [*RECURRENT_TINY, "n_timesteps=1"], tmp_path)
    assert training.whole_rollouts(recurrent)[0].n_timesteps == 32 * 4
    zero = ppo.replace(n_timesteps=0)
    assert training.whole_rollouts(zero) == (zero, None)


def test_config_records_the_steps_that_ran_when_they_cannot_be_known_ahead(runs):
    """SAC with ``train_freq`` in episodes (one env, as SB3 requires): the run stops after whole 50-step episodes,
    and config.yaml records the count that ran."""
    tiny = [*SAC_TINY, "env.n_envs=1", "algo.train_freq=[1, episode]", "algo.learning_starts=50", "n_timesteps=120"]
    cfg = tiny_config("sac_residual", tiny, runs)
    assert training.whole_rollouts(cfg) == (cfg, None)  # not known ahead
    run_dir = training.train(cfg, runs / "sac-episodes", progress_bar=False)
    ran = SAC.load(run_dir / "model.zip").num_timesteps
    assert ran == 150 and load_config(run_dir / "config.yaml").n_timesteps == ran


# -- zero residual = the base controller ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("name", "tiny"), [("residual_v1", PPO_TINY), ("sac_residual", SAC_TINY), ("residual_recurrent", RECURRENT_TINY)]
)
def test_zero_init_residual_reproduces_the_base_controller(name, tiny, runs):
    cfg = tiny_config(name, [*tiny, "n_timesteps=0", "env.kwargs.max_episode_steps=100"], runs)
    run_dir = training.train(cfg, runs / f"zero-{name}", progress_bar=False)
    env = QuadSO3TrackVectorEnv(4, task="realistic", max_episode_steps=100)
    trained = rollout(env, load_policy(run_dir, env), seed=12_345)
    pd = rollout(env, PDCompensator.from_env(env), seed=12_345)
    np.testing.assert_array_equal(trained.error_function, pd.error_function)
    np.testing.assert_array_equal(trained.action, pd.action)
    assert pd.error_function.std() > 0


# -- end-to-end smoke runs ----------------------------------------------------------------------------------------


def _check_run(run_dir: Path, algo: str, checkpoints: list[int]):
    for name in RUN_FILES:
        assert (run_dir / name).is_file(), name
    assert any((run_dir / "tb").rglob("events.out.tfevents.*"))
    meta = json.loads((run_dir / "policy.json").read_text())
    assert meta["loader"] == "train.common:load_policy" and meta["algo"] == algo
    if meta["residual"] is not None:
        assert meta["residual"]["base"] == "baselines.pd_compensator:PDCompensator"
    for steps in checkpoints:
        assert (run_dir / f"checkpoints/model_{steps}.zip").is_file()
        assert (run_dir / f"checkpoints/vecnormalize_{steps}.npz").is_file()
    assert not list(run_dir.rglob(".*.tmp"))  # no leftovers of atomic writes
    evals = json.loads((run_dir / "evaluations.json").read_text())
    assert evals["evaluations"][0]["steps"] == 0 and evals["best"]["iae_iqm"] > 0
    return evals


def _evaluate_run(run_dir: Path):
    env = QuadSO3TrackVectorEnv(3, task="realistic", max_episode_steps=60)
    r = rollout(env, load_policy(run_dir, env), seed=4_000)
    assert r.error_function.shape == (60, 3) and np.isfinite(r.error_function).all()
    single = gym.make(REALISTIC, max_episode_steps=20)  # a single env: the same actions as the leaderboard's policy
    agent, reference = load_policy(run_dir, single), leaderboard_policy(run_dir, 1)
    obs, _ = single.reset(seed=4_001)
    state = reference_state = None
    for t in range(20):
        action, state = agent.predict(obs, state=state, episode_start=t == 0)
        expected, reference_state = reference.predict(obs[None], reference_state, np.array([t == 0]))
        np.testing.assert_array_equal(action, expected[0])
        obs, *_ = single.step(action)
    try:
        from quad_env import leaderboard
    except ImportError:
        return "quad_env.leaderboard not available"
    suite = leaderboard.load_suite()
    tasks = [t for t in suite.tasks if t.name == "nominal"]
    reference = suite.entrant(suite.reference)
    model = leaderboard.model_entrant(run_dir)
    doc, errors = leaderboard.evaluate(suite, [reference, model], tasks, episodes=4, note=lambda _: None)
    assert not errors
    assert np.isfinite(doc["entrants"][model.name]["tasks"]["nominal"]["aggregate"]["iae_iqm"])
    return None


def test_ppo_smoke_run(ppo_run):
    evals = _check_run(ppo_run, "ppo", [512, 1024])
    assert [e["steps"] for e in evals["evaluations"]] == [0, 512, 1024, 1536]
    assert PPO.load(ppo_run / "model.zip").num_timesteps == 1536
    cfg = load_config(ppo_run / "config.yaml")
    assert cfg.residual.history == 2 and cfg.env.n_envs == 4  # the resolved config holds the overrides
    given = load_config(REPO / "configs/residual_v1.yaml", algo="ppo", overrides=[*PPO_TINY, "seed=100000"])
    assert cfg == given and (ppo_run / "config.yaml").read_text() == dump_config(given)  # it round-trips
    skipped = _evaluate_run(ppo_run)
    if skipped:
        pytest.skip(skipped)


@pytest.mark.parametrize(
    ("name", "algo", "tiny"),
    [
        ("sac_residual", "sac", SAC_TINY),
        ("residual_recurrent", "recurrent_ppo", RECURRENT_TINY),
        ("direct", "ppo", [t for t in PPO_TINY if not t.startswith("residual.")] + ["n_timesteps=1024"]),
    ],
)
def test_other_smoke_runs(name, algo, tiny, runs):
    run_dir = training.train(tiny_config(name, tiny, runs), runs / name, progress_bar=False)
    _check_run(run_dir, algo, [500, 1000] if algo == "sac" else [512, 1024])
    if algo == "sac":
        assert (run_dir / "checkpoints/replay_buffer.npz").is_file()
    skipped = _evaluate_run(run_dir)
    if skipped:
        pytest.skip(skipped)


def test_load_policy_loads_the_model_it_is_given(ppo_run):
    assert (ppo_run / "best_model.zip").is_file()  # what the run directory loads
    assert model_files(ppo_run)[1:] == (ppo_run / "best_model.zip", ppo_run / "best_vecnormalize.npz")
    checkpoint = ppo_run / "checkpoints" / "model_512.zip"
    assert model_files(checkpoint) == (ppo_run, checkpoint, ppo_run / "checkpoints" / "vecnormalize_512.npz")
    env = QuadSO3TrackVectorEnv(2, task="realistic")
    for path in (ppo_run / "model.zip", checkpoint):
        loaded = load_policy(path, env).model.policy.state_dict()
        for key, value in PPO.load(path).policy.state_dict().items():
            torch.testing.assert_close(loaded[key], value, rtol=0, atol=0)
    first, final = PPO.load(checkpoint).policy.state_dict(), PPO.load(ppo_run / "model.zip").policy.state_dict()
    assert any(not torch.equal(first[k], final[k]) for k in first)  # the two are different models
    with pytest.raises(ValueError, match="a run's models are model.zip, best_model.zip"):
        load_policy(ppo_run / "weights.zip", env)


def leaderboard_policy(path: Path, num_envs: int):
    """The policy the leaderboard evaluates for ``--model path``: policy.json's loader on the suite's vector env."""
    run_dir = path if path.is_dir() else next(d for d in path.parents if (d / "policy.json").is_file())
    loader = resolve_target(json.loads((run_dir / "policy.json").read_text())["loader"])
    return loader(path, QuadSO3TrackVectorEnv(num_envs, task="realistic", max_episode_steps=50))


def test_load_policy_on_a_single_env_in_a_plain_loop(ppo_run):
    """``train.load_policy(run, gym.make(id))``: single observations in, single actions out, equal to the
    leaderboard's policy on the same observations -- base action, history (2 steps), normalization, residual."""
    from train import load_policy

    env = gym.make(REALISTIC, max_episode_steps=50)
    with pytest.raises(ValueError, match=r"Unexpected observation shape \(15,\) for Box environment, please use \(30,"):
        PPO.load(ppo_run / "model.zip").predict(env.reset(seed=0)[0])  # what the loader hides
    for path in (ppo_run, ppo_run / "checkpoints" / "model_512.zip"):
        agent, reference = load_policy(path, env), leaderboard_policy(path, 1)
        residual = 0.0
        for seed in (4_000, 4_001):  # two episodes: the history starts afresh where episode_start is set
            obs, _ = env.reset(seed=seed)
            state, start, done, steps = None, True, False, 0
            while not done:
                action, state = agent.predict(obs, state=state, episode_start=start, deterministic=True)
                expected, _ = reference.predict(obs[None], None, np.array([start]), True)
                assert action.shape == (3,) and state is None
                np.testing.assert_array_equal(action, expected[0])
                residual = max(residual, float(np.abs(action - agent.transform.base_action[0]).max()))
                obs, _, terminated, truncated, _ = env.step(action)
                start, done, steps = False, terminated or truncated, steps + 1
            assert steps == 50
        assert residual > 1e-3  # the model acts: not only the base controller


def test_load_policy_on_a_vector_env_in_a_plain_loop(ppo_run):
    """``load_policy(run, gymnasium.make_vec(id, num_envs=N))``: batches in, batches out, across autoresets, equal to
    the leaderboard's policy on the same observations."""
    envs = gym.make_vec(
        REALISTIC,
        num_envs=3,
        vectorization_mode="vector_entry_point",
        autoreset_mode=AutoresetMode.SAME_STEP,
        max_episode_steps=50,
    )
    agent, reference = load_policy(ppo_run, envs), leaderboard_policy(ppo_run, 3)
    obs, _ = envs.reset(seed=4_000)
    state, starts, ends = None, np.ones(3, dtype=bool), 0
    for _ in range(120):
        action, state = agent.predict(obs, state=state, episode_start=starts)
        expected, _ = reference.predict(obs, None, starts, True)
        assert action.shape == (3, 3)
        np.testing.assert_array_equal(action, expected)
        obs, _, terminated, truncated, _ = envs.step(action)
        starts = terminated | truncated
        ends += int(starts.sum())
    assert ends == 6
    with pytest.raises(ValueError, match=r"the model takes 30 inputs, the env gives 34 .*privileged"):
        load_policy(ppo_run, gym.make(REALISTIC, privileged=True))


def test_load_policy_acts_exactly_as_the_training_env(ppo_run, tmp_path):
    """With a non-zero residual (random action layer), the loaded policy on raw observations applies the very
    actions the training env stack applied for the model's actions -- across episode boundaries (SAME_STEP)."""
    run = tmp_path / "run"
    run.mkdir()
    for name in ("policy.json", "vecnormalize.npz"):
        shutil.copy(ppo_run / name, run / name)
    cfg = load_config(ppo_run / "config.yaml").replace(**{"residual.scale": 1.0})  # so that clipping happens
    (run / "config.yaml").write_text(dump_config(cfg))
    model = PPO.load(ppo_run / "model.zip")
    with torch.no_grad():
        model.policy.action_net.weight.normal_(0.0, 0.5)
    model.save(run / "model.zip")
    stats = make_training_env(cfg)
    Normalizer.load(run / "vecnormalize.npz").apply_to(stats)
    stats.training = False
    wrapper = stats.venv.venv.venv
    assert isinstance(wrapper, ResidualActionWrapper)
    policy = load_policy(run, QuadSO3TrackVectorEnv(4, task="realistic"))
    stats.seed(123_456)
    norm_obs = stats.reset()
    starts = np.ones(4, dtype=bool)
    clipped = 0
    for _ in range(120):  # 50-step episodes: two autoresets
        raw = stats.get_original_obs()[:, :15]
        expected, _ = policy.predict(raw, None, starts, True)
        action, _ = model.predict(norm_obs, deterministic=True)
        norm_obs, _, starts, _ = stats.step(action)
        np.testing.assert_array_equal(wrapper.last_action, expected)
        clipped += int(np.sum(np.abs(expected) == 1.0))
    assert clipped > 0 and np.abs(model.predict(norm_obs, deterministic=True)[0]).max() > 0.05


def test_same_seed_same_training(ppo_run, runs):
    again = runs / "ppo-again"
    argv = [str(REPO / "configs/residual_v1.yaml"), "--out", str(again), "--no-progress-bar"]
    for item in PPO_TINY:
        argv += ["--set", item]
    assert cli.main("ppo", argv) == 0
    first, second = PPO.load(ppo_run / "model.zip"), PPO.load(again / "model.zip")
    obs = np.random.default_rng(0).normal(size=(64, first.observation_space.shape[0])).astype(np.float32)
    a1, _ = first.predict(obs, deterministic=True)
    a2, _ = second.predict(obs, deterministic=True)
    np.testing.assert_array_equal(a1, a2)
    assert np.abs(a1).max() > 0  # trained away from the zero initialization
    s1, s2 = (Normalizer.load(d / "vecnormalize.npz") for d in (ppo_run, again))
    np.testing.assert_array_equal(s1.obs_mean, s2.obs_mean)
    e1, e2 = (json.loads((d / "evaluations.json").read_text())["evaluations"] for d in (ppo_run, again))
    assert [e["iae_iqm"] for e in e1] == [e["iae_iqm"] for e in e2]


def test_resume_continues_from_the_checkpoint_but_not_bit_for_bit(ppo_run, runs, monkeypatch):
    """What the README claims: a resumed run starts from the checkpoint's weights, optimizer state and
    normalization statistics, reaches the uninterrupted run's step count and evaluation steps, and -- on fresh
    episodes -- ends with other weights than the uninterrupted run."""
    cfg = tiny_config("residual_v1", PPO_TINY, runs)
    run_dir = runs / "ppo-resumed"
    with pytest.raises(Crash):
        training.train(cfg, run_dir, progress_bar=False, callbacks=[Interrupt(1100)])  # after the 1024 checkpoint
    assert not (run_dir / "model.zip").exists()
    assert json.loads((run_dir / "checkpoints/latest.json").read_text())["steps"] == 1024
    seen = {}
    original = training._train_and_close

    def spy(model, config, monitor, env, *rest):
        seen.update(
            policy=copy.deepcopy(model.policy.state_dict()),
            optimizer=copy.deepcopy(model.policy.optimizer.state_dict()),
            stats=copy.deepcopy((env.obs_rms, env.ret_rms)),
            steps=model.num_timesteps,
        )
        return original(model, config, monitor, env, *rest)

    monkeypatch.setattr(training, "_train_and_close", spy)
    assert cli.main("ppo", ["--resume", str(run_dir), "--no-progress-bar"]) == 0
    checkpoint = PPO.load(run_dir / "checkpoints/model_1024.zip")
    same_run = PPO.load(ppo_run / "checkpoints/model_1024.zip")  # up to the checkpoint, the runs are one
    for key, value in checkpoint.policy.state_dict().items():
        torch.testing.assert_close(seen["policy"][key], value, rtol=0, atol=0)
        torch.testing.assert_close(same_run.policy.state_dict()[key], value, rtol=0, atol=0)
    adam = checkpoint.policy.optimizer.state_dict()["state"]
    assert adam and all(float(s["step"]) > 0 for s in adam.values())  # a trained optimizer, not a fresh one
    torch.testing.assert_close(seen["optimizer"]["state"], adam, rtol=0, atol=0)
    stats = Normalizer.load(run_dir / "checkpoints/vecnormalize_1024.npz")
    saved = ((stats.obs_mean, stats.obs_var, stats.obs_count), (stats.ret_mean, stats.ret_var, stats.ret_count))
    for restored, (mean, var, count) in zip(seen["stats"], saved, strict=True):
        np.testing.assert_array_equal(restored.mean, mean)
        np.testing.assert_array_equal(restored.var, var)
        assert restored.count == count
    assert seen["steps"] == 1024
    resumed, uninterrupted = PPO.load(run_dir / "model.zip"), PPO.load(ppo_run / "model.zip")
    assert resumed.num_timesteps == uninterrupted.num_timesteps == cfg.n_timesteps
    steps = [e["steps"] for e in json.loads((run_dir / "evaluations.json").read_text())["evaluations"]]
    assert steps == [0, 512, 1024, 1536]  # continued after the checkpoint's evaluations, none repeated
    _check_run(run_dir, "ppo", [512, 1024])
    final, other = resumed.policy.state_dict(), uninterrupted.policy.state_dict()
    assert any(not torch.equal(final[k], other[k]) for k in final)  # fresh episodes: not bit-identical


def test_resume_sac_restores_the_replay_buffer(runs):
    cfg = tiny_config("sac_residual", [*SAC_TINY, "n_timesteps=800", "checkpoint_freq=400"], runs)
    run_dir = runs / "sac-resumed"
    with pytest.raises(Crash):
        training.train(cfg, run_dir, progress_bar=False, callbacks=[Interrupt(600)])
    sizes = []

    class BufferSize(BaseCallback):
        def _on_step(self) -> bool:
            return True

        def _on_training_end(self) -> None:
            sizes.append(self.model.replay_buffer.size())

    training.resume(run_dir, progress_bar=False, callbacks=[BufferSize()])
    assert SAC.load(run_dir / "model.zip").num_timesteps == 800
    assert sizes == [800 // 4]  # the first 400 steps came back from the checkpoint (4 transitions per step)


def test_critic_warmup_freezes_the_actor(runs):
    cfg = tiny_config("residual_v1", [*PPO_TINY, "critic_warmup_steps=100000", "n_timesteps=512"], runs)
    run_dir = training.train(cfg, runs / "warmup", progress_bar=False)
    trained = PPO.load(run_dir / "model.zip").policy
    fresh = build_model(cfg, make_training_env(cfg)).policy
    actor = ("mlp_extractor.policy_net", "action_net", "log_std")
    for name, p in fresh.state_dict().items():
        same = torch.equal(p, trained.state_dict()[name])
        assert same == name.startswith(actor), name
    assert torch.all(trained.action_net.weight == 0)


def test_a_base_with_a_stateful_option_is_reset_per_episode():
    """A classical base keeps state with integral action or the attitude filter, though its class has no
    reset_envs of its own: the residual wrapper must reset it at episode starts."""
    from baselines.adaptive import AdaptiveGeometric
    from baselines.pd_compensator import PDCompensator
    from quad_env.inertia import J0
    from train.env_stack import _is_stateful

    assert not _is_stateful(PDCompensator(J0))
    assert _is_stateful(PDCompensator(J0, ki=4.0))
    assert _is_stateful(PDCompensator(J0, attitude_filter={"kind": "complementary"}))
    assert _is_stateful(AdaptiveGeometric(J0))


def _kept_base(run: Path, tmp_path: Path) -> Path:
    """A copy of ``run`` whose model selection kept its base controller."""
    copy = Path(shutil.copytree(run, tmp_path / "kept-base"))
    evals = json.loads((copy / "evaluations.json").read_text())
    (copy / "evaluations.json").write_text(json.dumps({**evals, "selected": "base"}))
    return copy


def test_load_policy_has_one_interface_whether_the_run_kept_its_base(ppo_run, tmp_path):
    kept = _kept_base(ppo_run, tmp_path)
    venv = QuadSO3TrackVectorEnv(3, task="realistic", max_episode_steps=50)
    obs, _ = venv.reset(seed=7)
    base = make_base(load_config(kept / "config.yaml").residual.base, venv)
    for run, kind in ((ppo_run, ResidualPolicy), (kept, BaseOnlyPolicy)):
        for env in (venv, gym.make(REALISTIC)):
            policy = load_policy(run, env)
            assert isinstance(policy, kind)
            batch, single = policy(obs), policy(obs[0])
            assert batch.shape == (3, 3) and single.shape == (3,)
            assert policy.predict(obs, episode_start=np.ones(3, bool))[0].shape == (3, 3)
            assert policy.predict(obs[1])[0].shape == (3,)
    shipped = load_policy(kept, venv)
    np.testing.assert_array_equal(shipped(obs), base.predict(obs)[0])
    np.testing.assert_array_equal(shipped(obs[2]), base.predict(obs[2:])[0][0])


def test_load_policy_names_its_bad_arguments(ppo_run, tmp_path):
    venv = QuadSO3TrackVectorEnv(3, task="realistic", max_episode_steps=50)
    with pytest.raises(FileNotFoundError, match=r"config\.yaml: neither a run directory nor a model \.zip; load_"):
        load_policy(ppo_run / "config.yaml", venv)
    with pytest.raises(FileNotFoundError, match=r"nope: no such file or directory; load_policy takes a run dir"):
        load_policy(ppo_run / "nope", venv)
    with pytest.raises(FileNotFoundError, match=r"not in a run directory \(.*config\.yaml not found\)"):
        load_policy(tmp_path, venv)
    with pytest.raises(ValueError, match=r"env must be a quad_env env .*, got NoneType"):
        load_policy(ppo_run, None)
    obs, _ = venv.reset(seed=0)
    for policy in (load_policy(ppo_run, venv), load_policy(_kept_base(ppo_run, tmp_path), venv)):
        with pytest.raises(ValueError, match=r"^predict: observation must have shape \(15,\) or \(N, 15\), got \(4,\)"):
            policy(np.zeros(4))
        with pytest.raises(ValueError, match=r"got \(2, 3, 15\)"):
            policy(np.zeros((2, 3, 15)))
        with pytest.raises(ValueError, match=r"^predict: observation rows \[1\] are not finite"):
            policy(np.where(np.arange(3)[:, None] == 1, np.nan, obs))
        with pytest.raises(ValueError, match=r"^predict: observation is not an array of numbers"):
            policy([[0.0] * 15, [0.0]])
        for batch in (obs, obs[:1]):  # (the same batch size as the last call's, and another one)
            with pytest.raises(ValueError, match=r"episode_start must have one entry per observation \((3|1)\), got"):
                policy.predict(batch, episode_start=np.ones(2, bool))


def test_ctrl_c_in_training_ends_with_one_line_saying_how_to_resume(tmp_path):
    import signal
    import time

    out = tmp_path / "run"
    argv = [sys.executable, "-m", "train.ppo", *tiny_argv(out, "n_timesteps=100000000")]
    proc = subprocess.Popen(argv, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        for _ in range(3000):  # until the first checkpoint is written (or the process ends)
            if (out / "checkpoints" / "latest.json").is_file() or proc.poll() is not None:
                break
            time.sleep(0.1)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=300)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    assert err.strip().splitlines() == [
        f"interrupted: python -m train.ppo --resume {out} continues the run from its latest checkpoint"
    ]
    steps = json.loads((out / "checkpoints" / "latest.json").read_text())["steps"]
    assert cli.main("ppo", ["--resume", str(out), "--timesteps", str(steps + 256), "--no-progress-bar"]) == 0
