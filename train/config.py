"""Training configuration: YAML -> validated, frozen pydantic models (:mod:`quad_env.schema`; no ``eval`` of strings).

A config file has these sections (each key is a field of :class:`Config` or of a section's model in
:mod:`train.sections`, which document it)::

    name: residual                 # optional; default: the file's stem (names the run directory)
    env:
      id: QuadSO3Track-Realistic-v0
      n_envs: 64
      kwargs: {max_episode_steps: 1000}   # env arguments (task, privileged, ...), passed to gymnasium.make_vec
    residual:                      # absent or null: plain RL (the policy's action is the env action)
      base: baselines.pd_compensator:PDCompensator   # "module:attr", built with Base.from_env(venv, **base_kwargs)
      base_kwargs: {eta: 8.0}      # (or entrant: <a suite entrant>; neither base nor entrant: pd_observer_tuned)
      scale: 0.5                   # the residual's options (quad_env.residual.ResidualOptions)
      include_base_action: true
      history: 0
      mode: torque                 # or structured: multipliers of the base's gains and inertia estimate
    algo:
      name: ppo                    # optional; the CLI (train.ppo, train.sac, train.recurrent_ppo) gives it
      learning_rate: 3.0e-4        # every other key is a keyword argument of the SB3 constructor
      n_steps: 128
    policy_kwargs: {net_arch: {pi: [128, 128], vf: [256, 256]}, activation_fn: tanh}
    log_std_init: -2.0
    zero_init_residual: true
    critic_warmup_steps: 0
    normalize: {obs: true, reward: true, clip_obs: 10.0, clip_reward: 10.0, gamma: null}
    n_timesteps: 3000000
    seed: 100000
    torch_threads: 1
    numba_threads: 1
    eval: {freq: 200000, episodes: 32, seed: 900000}
    checkpoint_freq: 500000
    output: runs

Validation follows the project's rules (:mod:`quad_env.schema`): YAML 1.2 floats (``1e-4`` is a float), duplicate
keys rejected, unknown keys rejected (the error lists the section's valid keys), strict types (no ``"no"`` for a
bool, no ``"3"`` for an int; an int is fine where a float is expected), and one :class:`ConfigError` naming every
bad key by its dotted path (``algo.learning_rate``, ``residual.scale``), with the allowed range for numbers.

The sections that hold keyword arguments of other code (``algo``, ``policy_kwargs``, ``residual.base_kwargs``,
``env.kwargs``) are checked against that code's signature and type annotations without calling it
(:mod:`train.callees`, models built by :mod:`train.arguments`); ``env.id`` must be a quad_env id of Gymnasium's
registry. Parsing builds no env and no model: it has no side effects beyond imports.

Seeds follow the project's seed policy (:mod:`quad_env.seeds`): ``seed`` starts a block of training seeds, one per
env; ``eval.seed`` a block of validation seeds; the leaderboard's held-out seeds are never used here.

Overrides: ``--set section.key=value`` (:func:`apply_overrides`), the value read as YAML and validated as if it
were in the file (``--set algo.learning_rate=1e-4 --set residual=null``).
"""

from __future__ import annotations

import copy
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Annotated, Any

import pydantic
import yaml
from pydantic_core import PydanticCustomError

import quad_env  # noqa: F401  (registers the env ids)
from quad_env import seeds
from quad_env.benchmark import SEED_STRIDE  # (with a suite, task k is evaluated on seeds eval.seed + SEED_STRIDE k + i)
from quad_env.schema import ConfigError, StrictModel, load_yaml, parse_yaml, resolve_target, validate
from train.arguments import Arguments, arguments_of, check_range, field_error, in_range, invalid
from train.callees import ALGORITHMS, policy_arguments
from train.sections import (
    AlgoConfig,
    EnvConfig,
    EvalConfig,
    NormalizeConfig,
    ResidualConfig,
    RewardConfig,
    check_seeds,
)

__all__ = [
    "ALGORITHMS",
    "AlgoConfig",
    "Config",
    "ConfigError",
    "EnvConfig",
    "EvalConfig",
    "NormalizeConfig",
    "ResidualConfig",
    "RewardConfig",
    "apply_overrides",
    "dump_config",
    "load_config",
    "parse_config",
]


def _policy_of(algo: AlgoConfig) -> type[Arguments]:
    return policy_arguments(algo.name, algo.policy)


def _run_name(name: str) -> str:
    if not re.fullmatch(r"[\w.+-]+", name):
        raise field_error("only letters, digits and _ . + - are allowed (it names the run directory)")
    return name


class Config(StrictModel):
    """A validated training configuration (see the module docstring)."""

    name: Annotated[str, pydantic.AfterValidator(_run_name)] = "config"
    env: EnvConfig
    algo: AlgoConfig
    residual: ResidualConfig | None = None  # None: plain RL, the policy's action is the env action
    policy_kwargs: Annotated[dict[str, Any], arguments_of("algo", _policy_of)] = {}  # the SB3 policy's arguments
    log_std_init: pydantic.FiniteFloat | None = None  # initial log std of the Gaussian policy (None: SB3's default)
    zero_init_residual: bool = True  # zero the last actor layer: the initial mean action is exactly 0
    critic_warmup_steps: Annotated[int, in_range(0)] = 0  # env steps during which only the critic learns
    normalize: NormalizeConfig = pydantic.Field(default_factory=NormalizeConfig)
    n_timesteps: Annotated[int, in_range(0)]
    seed: int = seeds.RANGES["training"].start  # env i of the training env gets seed + i
    torch_threads: Annotated[int, in_range(1, 256)] = 1
    numba_threads: Annotated[int, in_range(1, 256)] = 1  # the env's kernels (capped at NUMBA_NUM_THREADS)
    eval: EvalConfig = pydantic.Field(default_factory=EvalConfig)
    checkpoint_freq: Annotated[int, in_range(1)] = 100_000  # env steps between checkpoints
    output: str = "runs"  # parent of the run directories
    reward: RewardConfig | None = None  # None: the env's reward
    # an asymmetric critic (PPO): the value net also sees privileged entries (true J and dJ/dt, rotor state, event
    # flags, the episode's elapsed fraction; train.envs.CriticFeatures), the actor does not (train.policies)
    privileged_critic: bool = False
    # with a paired reward, the critic also sees the base twin's tracking errors against the env's (the paired
    # return depends on both flights; train.critic.TWIN_FEATURES)
    critic_twin: bool = False

    @pydantic.field_validator("algo")
    @classmethod
    def _batches_divide_the_rollout(cls, algo: AlgoConfig, info: pydantic.ValidationInfo) -> AlgoConfig:
        env = info.data.get("env")
        if env is None or algo.name not in ("ppo", "recurrent_ppo"):
            return algo
        n_steps, batch = algo.get("n_steps"), algo.get("batch_size")
        rollout = n_steps * env.n_envs
        if batch is not None and rollout % batch:
            message = f"must divide the rollout size n_steps * env.n_envs = {n_steps} * {env.n_envs} = {rollout}"
            raise invalid("algo", [(("batch_size",), message, batch)])
        return algo

    @pydantic.field_validator("log_std_init")
    @classmethod
    def _given_once(cls, value: float | None, info: pydantic.ValidationInfo) -> float | None:
        if value is not None and "log_std_init" in info.data.get("policy_kwargs", {}):
            raise field_error("given twice (also as policy_kwargs.log_std_init); keep one")
        return value

    @pydantic.model_validator(mode="before")
    @classmethod
    def _residual_suite_is_the_env_s(cls, data: Any) -> Any:
        """A residual's ``suite`` (whose entrant names the base) is ``env.suite`` unless given: one suite a run."""
        if isinstance(data, dict) and isinstance(data.get("residual"), dict) and "suite" not in data["residual"]:
            env = data.get("env")
            if isinstance(env, dict) and isinstance(env.get("suite"), str):
                return {**data, "residual": {**data["residual"], "suite": env["suite"]}}
        return data

    @pydantic.field_validator("seed")
    @classmethod
    def _training_seeds(cls, seed: int, info: pydantic.ValidationInfo) -> int:
        env = info.data.get("env")
        return check_seeds(seed, env.n_envs if env is not None else 1, "training", "env i gets seed + i")

    @pydantic.model_validator(mode="after")
    def _consistent(self) -> Config:
        errors = []
        if self.privileged_critic and (self.algo.name != "ppo" or self.algo.policy != "MlpPolicy"):
            errors.append((("privileged_critic",), "is for PPO with the MlpPolicy", True))
        if self.privileged_critic and self.env.kwargs.get("privileged"):
            errors.append((("env", "kwargs", "privileged"), "the actor must not see the true inertia", True))
        if self.reward is not None and self.reward.effort == "residual" and self.residual is None:
            errors.append((("reward", "effort"), "'residual' needs a residual section", "residual"))
        if self.critic_twin and not (self.privileged_critic and self.reward is not None and self.reward.paired):
            errors.append((("critic_twin",), "needs privileged_critic and a paired reward (reward.paired)", True))
        if self.reward is not None and self.reward.paired and self.residual is None:
            errors.append((("reward", "paired"), "needs a residual section (the base to pair with)", True))
        if self.residual is not None and self.residual.mode == "structured":
            base = resolve_target(self.residual.base)
            if not getattr(base, "supports_structured", False):
                message = f"'structured' needs a base with structured gains; {self.residual.base} has none"
                errors.append((("residual", "mode"), message, "structured"))
            if self.residual.include_base_action:
                message = "the structured residual calls the base once per step, after the policy"
                errors.append((("residual", "include_base_action"), message, True))
        tasks = self.env.suite_tasks()
        if tasks:
            ev = self.eval
            count = SEED_STRIDE * (len(tasks) - 1) + ev.episodes
            try:
                check_range(ev.episodes, 1, SEED_STRIDE)
                check_seeds(ev.seed, count, "validation")
            except PydanticCustomError as err:
                errors.append((("eval", "seed"), f"{err.message()} (task k uses seed + {SEED_STRIDE} k + i)", ev.seed))
        if errors:
            raise invalid("config", errors)
        return self

    @property
    def gamma(self) -> float:
        """The algorithm's discount factor (as given or SB3's default)."""
        return float(self.algo.get("gamma"))

    def to_dict(self) -> dict[str, Any]:
        """Plain data of every field (defaults included); ``parse_config(config.to_dict())`` gives it back."""
        return self.model_dump()

    def replace(self, **changes: Any) -> Config:
        """A re-validated copy with top-level fields (or ``"section.key"`` paths) changed."""
        raw = self.to_dict()
        for key, value in changes.items():
            _set_path(raw, key.split("."), value, key)
        return parse_config(raw)


# -- reading, overriding, writing --------------------------------------------------------------------------------------


def _set_path(raw: dict[str, Any], path: list[str], value: Any, text: str) -> None:
    node = raw
    for i, key in enumerate(path[:-1]):
        child = node.get(key)
        if child is None:
            child = node[key] = {}
        elif not isinstance(child, dict):
            raise ConfigError(f"{'.'.join(path[: i + 1])}: is not a mapping, cannot set {text!r}")
        node = child
    node[path[-1]] = value


def apply_overrides(raw: Mapping[str, Any], overrides: Sequence[str]) -> dict[str, Any]:
    """A copy of the raw config with ``"section.key=value"`` overrides applied, each value read as YAML by the
    config loader (``1e-4`` a float, ``null`` None, ``[32, 32]`` a list); validation comes after."""
    if not isinstance(raw, Mapping):
        raise ConfigError(f"config: must be a mapping, got {type(raw).__name__}")
    out = copy.deepcopy(dict(raw))
    for item in overrides:
        key, sep, text = item.partition("=")
        path = [p.strip() for p in key.split(".")]
        if not sep or not all(path):
            raise ConfigError(f"--set {item!r}: expected section.key=value")
        value = parse_yaml(text, f"--set {key.strip()}") if text.strip() else None
        _set_path(out, path, value, item)
    return out


def _with_algo(section: Any, algo: str, what: str) -> Any:
    """The ``algo`` section with the trainer's algorithm as its name (an error if the config names another)."""
    if section is None:
        return {"name": algo}
    if not isinstance(section, Mapping):
        return section  # (the schema's error)
    if section.get("name", algo) != algo:
        raise ConfigError(f"{what}: algo.name: the config is for {section['name']!r} but the trainer is {algo!r}")
    return {**section, "name": algo}


def parse_config(raw: Any, algo: str | None = None, name: str | None = None, what: str = "config") -> Config:
    """Validate a raw config mapping (as read from YAML). ``algo``: the trainer's algorithm (must match
    ``algo.name`` if the config gives one); ``name``: default for the ``name`` key; ``what`` heads the errors."""
    if isinstance(raw, Mapping):
        raw = dict(raw)
        if name is not None:
            raw.setdefault("name", name)
        if algo is not None:
            raw["algo"] = _with_algo(raw.get("algo"), algo, what)
    return validate(Config, raw, what)


def load_config(path: str | Path, algo: str | None = None, overrides: Sequence[str] = ()) -> Config:
    """Read, override (``"section.key=value"``) and validate a YAML config file."""
    path = Path(path)
    raw = load_yaml(path, "config")
    if raw is None:
        raw = {}
    if overrides:
        raw = apply_overrides(raw, overrides)
    return parse_config(raw, algo=algo, name=path.stem, what=f"config {path}")


class _Dumper(yaml.SafeDumper):
    """Writes tuples as lists, and quotes every string that the config loader would not read back as that string
    (``'1e3'``: a float in YAML 1.2, which PyYAML's 1.1 resolver would leave unquoted)."""


def _represent_str(dumper: yaml.SafeDumper, value: str) -> yaml.ScalarNode:
    try:
        plain = parse_yaml(value) == value
    except ConfigError:
        plain = False
    return dumper.represent_scalar("tag:yaml.org,2002:str", value, style=None if plain else "'")


_Dumper.add_representer(str, _represent_str)
_Dumper.add_representer(tuple, yaml.SafeDumper.represent_list)


def dump_config(config: Config) -> str:
    """The resolved config as YAML (every field, defaults included); :func:`load_config` reads it back equal."""
    return yaml.dump(config.to_dict(), Dumper=_Dumper, sort_keys=False, default_flow_style=None, width=120)
