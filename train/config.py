"""Training configuration: YAML -> validated, frozen pydantic models (:mod:`quad_env.schema`; no ``eval`` of strings).

A config file has these sections (each key is a field of the models below, which document it)::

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

The sections that hold keyword arguments of other code are checked against that code's signature (``inspect``) and
type annotations, without calling it: ``algo`` against the SB3 algorithm's constructor, ``policy_kwargs`` against
its policy class (``activation_fn`` and ``optimizer_class`` by name, ``net_arch`` a list or a mapping of layer
sizes), ``residual.base_kwargs`` against the base controller's constructor, and ``env.kwargs`` against the env's
(``QuadSO3TrackVectorEnv`` forwards its other arguments to :func:`quad_env.env.make_core` and
:class:`quad_env.core.TrackingCore`). ``env.id`` must be a quad_env id of Gymnasium's registry. Arguments that the
trainer sets (``env``, ``seed``, ``policy_kwargs``, ``device``, ...) and those that need Python objects (schedules,
classes, action noise) are rejected. Parsing builds no env and no model: it has no side effects beyond imports.

Seeds follow the project's seed policy (:mod:`quad_env.seeds`): ``seed`` starts a block of training seeds, one per
env; ``eval.seed`` a block of validation seeds; the leaderboard's held-out seeds are never used here.

Overrides: ``--set section.key=value`` (:func:`apply_overrides`), the value read as YAML and validated as if it
were in the file (``--set algo.learning_rate=1e-4 --set residual=null``).
"""

from __future__ import annotations

import collections.abc
import copy
import functools
import importlib
import inspect
import re
import types
import typing
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal

import gymnasium as gym
import pydantic
import yaml
from pydantic_core import PydanticCustomError

import quad_env  # noqa: F401  (registers the env ids)
from quad_env import seeds
from quad_env.benchmark import SEED_STRIDE  # (with a suite, task k is evaluated on seeds eval.seed + SEED_STRIDE k + i)
from quad_env.residual import ResidualOptions
from quad_env.schema import ConfigError, StrictModel, load_yaml, parse_yaml, validate
from quad_env.wrappers import resolve_name  # ("module:attr", shared with the residual wrappers)

__all__ = [
    "ALGORITHMS",
    "AlgoConfig",
    "BaseController",
    "Config",
    "ConfigError",
    "EnvConfig",
    "EvalConfig",
    "NormalizeConfig",
    "ResidualConfig",
    "RewardConfig",
    "algorithm_class",
    "apply_overrides",
    "dump_config",
    "load_config",
    "parse_config",
    "quad_env_ids",
    "resolve_name",
    "sb3_algo_kwargs",
    "sb3_policy_kwargs",
]

ALGORITHMS: dict[str, tuple[str, str, str]] = {
    "ppo": ("stable_baselines3", "PPO", "MlpPolicy"),
    "sac": ("stable_baselines3", "SAC", "MlpPolicy"),
    "recurrent_ppo": ("sb3_contrib", "RecurrentPPO", "MlpLstmPolicy"),
}
"""Algorithm name -> (module, class, default policy)."""

ACTIVATIONS = {"tanh": "Tanh", "relu": "ReLU", "elu": "ELU", "leaky_relu": "LeakyReLU", "gelu": "GELU"}
OPTIMIZERS = {"adam": "Adam", "adamw": "AdamW", "rmsprop": "RMSprop", "sgd": "SGD"}


# -- errors and ranges ------------------------------------------------------------------------------------------


def _error(message: str) -> PydanticCustomError:
    """An error of the value being validated (:func:`quad_env.schema.validate` puts its dotted key in front)."""
    return PydanticCustomError("config", message)


def _invalid(title: str, errors: Iterable[tuple[tuple[str, ...], str, Any]]) -> pydantic.ValidationError:
    """Errors ``(location, message, value)`` below the value being validated (their keys join its dotted key)."""
    details = [{"type": _error(message), "loc": loc, "input": value} for loc, message, value in errors]
    return pydantic.ValidationError.from_exception_data(title, details)


def _check_range(value: Any, lo: float | None, hi: float | None, lo_open: bool = False, hi_open: bool = False) -> Any:
    """``value`` if it is no number or lies in the range (``None``: unbounded); else an error stating the range."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return value  # (null, strings, lists: the type's business)
    above_lo = lo is None or (value > lo if lo_open else value >= lo)
    if above_lo and (hi is None or (value < hi if hi_open else value <= hi)):
        return value
    if hi is None:
        raise _error(f"must be {'>' if lo_open else '>='} {lo}")
    if lo is None:
        raise _error(f"must be {'<' if hi_open else '<='} {hi}")
    raise _error(f"must lie in {'(' if lo_open else '['}{lo}, {hi}{')' if hi_open else ']'}")


def _range(lo: float | None = None, hi: float | None = None, *, lo_open: bool = False, hi_open: bool = False) -> Any:
    """Field metadata: a number in the range (null and other types pass to the type check)."""
    return pydantic.AfterValidator(lambda value: _check_range(value, lo, hi, lo_open, hi_open))


def _check_seeds(first: int, count: int, kind: str, note: str = "") -> int:
    """``first`` if the seeds ``first, ..., first + count - 1`` may be used as ``kind`` seeds
    (:func:`quad_env.seeds.seed_problem`); else an error that gives the first seeds allowed for ``count``, then
    ``seed_problem``'s message and the ``note``."""
    problem = seeds.seed_problem(first, count, kind)
    if problem is None:
        return first
    allowed = seeds.RANGES[kind]
    raise _error(f"must lie in [{allowed.start}, {allowed.stop - count}]: {problem}{f' ({note})' if note else ''}")


PositiveFloat = Annotated[pydantic.FiniteFloat, _range(0, lo_open=True)]
UnitFloat = Annotated[pydantic.FiniteFloat, _range(0, 1, lo_open=True)]  # (0, 1]: discounts
Layers = list[Annotated[int, _range(1)]]


# -- keyword arguments of other code, checked against its signature ---------------------------------------------

_PYTHON_ONLY = "classes, callables and schedules cannot be given in YAML"


def _python_object(value: Any) -> Any:
    raise _error(f"needs a Python object; {_PYTHON_ONLY}")


def _one_error(message: str) -> Callable[[Any, Any], Any]:
    """A wrap validator that reports a failed union as one error (not one per member, keyed by member type)."""

    def check(value: Any, handler: Any) -> Any:
        try:
            return handler(value)
        except pydantic.ValidationError:
            raise _error(message) from None

    return check


def _describe(ann: Any) -> str:
    names = {bool: "a bool", int: "an int", float: "a number", str: "a string", type(None): "null"}
    if ann in names:
        return names[ann]
    origin, args = typing.get_origin(ann) or ann, typing.get_args(ann)
    if origin is tuple and args and args[-1] is not Ellipsis:
        return f"a list of {len(args)}"
    if origin is Literal:
        return "one of " + ", ".join(map(repr, args))
    if origin in (dict, collections.abc.Mapping):
        return "a mapping"
    return "a list" if origin in (list, tuple) else "a YAML value"


def _yaml_type(ann: Any) -> Any:
    """The part of a parameter's annotation that a YAML value can satisfy, as a strict pydantic type (YAML lists
    for tuples); None if no YAML value can (a class, a callable, another object)."""
    if ann is inspect.Parameter.empty or ann is Any or isinstance(ann, str | typing.ForwardRef):
        return Any  # not annotated or not resolvable: the callee checks it
    if ann in (bool, int, str, type(None)):
        return ann
    if getattr(ann, "__module__", None) == "numpy" and getattr(ann, "__name__", None) == "ndarray":
        return list  # an array: a YAML list (of numbers, or of lists)
    if ann is float:
        return pydantic.FiniteFloat
    origin, args = typing.get_origin(ann), typing.get_args(ann)
    if origin is Literal:
        return ann
    if origin in (typing.Union, types.UnionType):
        kept = [a for a in args if _yaml_type(a) is not None]
        if not kept:
            return None
        union = typing.Union[tuple(_yaml_type(a) for a in kept)]  # noqa: UP007 (built at runtime)
        if len(kept) == len(args) and len(kept) - (type(None) in kept) == 1:
            return union  # X or X | None: pydantic's own error says what X is
        note = f" ({_PYTHON_ONLY})" if len(kept) < len(args) else ""
        message = f"expected {' or '.join(map(_describe, kept))}{note}"
        return Annotated[union, pydantic.WrapValidator(_one_error(message))]
    container = origin or ann
    if container not in (list, tuple, dict, collections.abc.Mapping):
        return None
    inner = [_yaml_type(a) for a in args if a is not Ellipsis]
    if None in inner:
        return None
    if container is list:
        return list[inner[0]] if inner else list
    if container is tuple:
        items = (inner[0], ...) if args and args[-1] is Ellipsis else tuple(inner)
        tuple_type = tuple[items] if inner else tuple
        return Annotated[tuple_type, pydantic.BeforeValidator(lambda v: tuple(v) if isinstance(v, list) else v)]
    return dict[inner[0], inner[1]] if inner else dict


def _signature(fn: Callable[..., Any]) -> inspect.Signature:
    try:
        return inspect.signature(fn, eval_str=True)
    except (NameError, SyntaxError, TypeError):  # an annotation that does not evaluate: read it as unannotated
        return inspect.signature(fn)


class _Arguments(StrictModel):
    """Keyword arguments of a callable, as a YAML mapping: one field per argument that YAML can give. The defaults
    are the callable's own: never validated and never dumped (``model_dump(exclude_unset=True)``)."""

    model_config = pydantic.ConfigDict(validate_default=False)
    refused: ClassVar[Mapping[str, str]] = {}  # argument -> why it cannot be given here

    @pydantic.model_validator(mode="before")
    @classmethod
    def _known_keys(cls, data: Any) -> Any:
        if not isinstance(data, dict):
            return data
        closed = cls.model_config.get("extra") == "forbid"
        unknown = f"unknown key; valid keys: {', '.join(cls.model_fields)}"
        errors = [
            ((key,), cls.refused.get(key, unknown), value)
            for key, value in data.items()
            if key in cls.refused or (closed and key not in cls.model_fields)
        ]
        if errors:
            raise _invalid(cls.__name__, errors)
        return data


class _OpenArguments(_Arguments):
    """Arguments of a callable that also takes ``**kwargs``: other keys pass unchecked."""

    model_config = pydantic.ConfigDict(extra="allow")


def _arguments_model(
    title: str,
    fns: Sequence[Callable[..., Any]],
    *,
    refused: Mapping[str, str],
    overrides: Mapping[str, Any] | None = None,
    checks: Mapping[str, Any] | None = None,
) -> type[_Arguments]:
    """The model of the keyword arguments of ``fns``, a chain of callables where each one forwards its
    ``**kwargs`` to the next (the first annotation of a name wins). ``overrides`` replace annotations; ``checks``
    (validators) are added to them; ``refused`` arguments are errors with the reason given."""
    overrides, checks = overrides or {}, checks or {}
    fields: dict[str, Any] = {}
    for fn in fns:
        for p in _signature(fn).parameters.values():
            if p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD) or p.name in ("self", *fields, *refused):
                continue
            ann = overrides[p.name] if p.name in overrides else _yaml_type(p.annotation)
            ann = Annotated[Any, pydantic.AfterValidator(_python_object)] if ann is None else ann
            if p.name in checks:
                ann = Annotated[ann, checks[p.name]]
            fields[p.name] = (ann, None if p.default is p.empty else p.default)
    takes_more = not fns or any(p.kind is p.VAR_KEYWORD for p in _signature(fns[-1]).parameters.values())
    model = pydantic.create_model(title, __base__=_OpenArguments if takes_more else _Arguments, **fields)
    model.refused = dict(refused)
    return model


def _arguments(model: type[_Arguments], data: dict[str, Any]) -> dict[str, Any]:
    """The given arguments, validated (YAML lists converted to tuples where the callee wants tuples)."""
    return model.model_validate(data).model_dump(exclude_unset=True)


def _arguments_of(field: str, model: Callable[[Any], type[_Arguments]]) -> Any:
    """Field metadata: keyword arguments validated by ``model(value of the earlier field)`` (unchecked if that
    field is invalid: its own error says why)."""

    def check(kwargs: dict[str, Any], info: pydantic.ValidationInfo) -> dict[str, Any]:
        return _arguments(model(info.data[field]), kwargs) if field in info.data else kwargs

    return pydantic.AfterValidator(check)


def algorithm_class(name: str) -> type:
    """The SB3 algorithm class of ``name`` (ppo, sac, recurrent_ppo)."""
    if name not in ALGORITHMS:
        raise ValueError(f"algo.name: unknown algorithm {name!r}; valid: {', '.join(ALGORITHMS)}")
    module, cls, _ = ALGORITHMS[name]
    return getattr(importlib.import_module(module), cls)


def quad_env_ids() -> list[str]:
    """The ids of Gymnasium's registry whose env (and vector env, which the trainer builds) is quad_env's."""

    def in_quad_env(entry: Any) -> bool:
        module = entry.partition(":")[0] if isinstance(entry, str) else getattr(entry, "__module__", "")
        return module.split(".")[0] == "quad_env"

    return [i for i, s in gym.registry.items() if in_quad_env(s.entry_point) and in_quad_env(s.vector_entry_point)]


def _check_task(task: Any) -> Any:
    """A task preset name or a mapping of task fields (:func:`quad_env.tasks.get_task`: builds no env)."""
    from quad_env.tasks import get_task

    try:
        get_task(task)
    except (ValueError, TypeError) as err:
        raise _error(str(err)) from None
    return task


_TRAINER_ENV_ARGS = ("autoreset_mode", "vectorization_mode", "render_mode")


@functools.cache
def _env_arguments(env_id: str) -> type[_Arguments]:
    from quad_env.core import TrackingCore
    from quad_env.env import make_core

    entry = gym.spec(env_id).vector_entry_point
    target = resolve_name(entry) if isinstance(entry, str) else entry
    fns = [target.__init__ if isinstance(target, type) else target]
    if any(p.kind is p.VAR_KEYWORD for p in _signature(fns[0]).parameters.values()):
        fns += [make_core, TrackingCore.__init__]  # where the vector env forwards its other arguments
    trainer = "set by the trainer, not configurable"
    return _arguments_model(
        f"{env_id} arguments",
        fns,
        refused={"num_envs": f"{trainer} (env.n_envs)", **dict.fromkeys(_TRAINER_ENV_ARGS, trainer)},
        checks={"task": pydantic.AfterValidator(_check_task)},
    )


_ALGO_REFUSED = {
    "env": "set by the trainer; use the env section",
    "seed": "set by the trainer; use the top-level seed",
    "policy_kwargs": "set by the trainer; use the top-level policy_kwargs section",
    "tensorboard_log": "set by the trainer (the run directory's tb/)",
    "device": "set by the trainer; use the --device option",
    "_init_setup_model": "set by the trainer",
    "kwargs": "not an SB3 argument: the SB3 arguments go in the algo section itself (algo.learning_rate)",
}


def _check_ent_coef(value: Any) -> Any:
    if isinstance(value, str) and not re.fullmatch(r"auto(_\d+(\.\d*)?([eE][-+]?\d+)?)?", value):
        raise _error("must be a number, 'auto' or 'auto_<initial value>'")
    return value


def _check_train_freq(value: Any) -> Any:
    n, unit = value if isinstance(value, tuple) else (value, "step")
    if n < 1 or unit not in ("step", "episode"):
        raise _error("expected n >= 1 or [n >= 1, 'step' | 'episode']")
    return value


_POSITIVE = _range(0, lo_open=True)
_SB3_CHECKS = {
    **dict.fromkeys(("learning_rate", "n_steps", "batch_size", "n_epochs", "buffer_size", "gradient_steps"), _POSITIVE),
    **dict.fromkeys(("max_grad_norm", "target_kl", "clip_range", "clip_range_vf"), _POSITIVE),
    "gamma": _range(0, 1, lo_open=True),
    "gae_lambda": _range(0, 1),
    "tau": _range(0, 1, lo_open=True),
    "ent_coef": pydantic.AfterValidator(_check_ent_coef),
    "train_freq": pydantic.AfterValidator(_check_train_freq),
}


@functools.cache
def _algo_arguments(name: str) -> type[_Arguments]:
    cls = algorithm_class(name)
    policy = {"policy": Literal[tuple(cls.policy_aliases)]}
    return _arguments_model(
        f"{cls.__name__} arguments", [cls.__init__], refused=_ALGO_REFUSED, overrides=policy, checks=_SB3_CHECKS
    )


class _ActorCriticArch(_Arguments):
    """``net_arch`` as a mapping for PPO and RecurrentPPO: the layer sizes of the actor and of the value net."""

    pi: Layers = []
    vf: Layers = []


class _SACArch(_Arguments):
    """``net_arch`` as a mapping for SAC: the layer sizes of the actor and of the Q networks."""

    pi: Layers
    qf: Layers


def _net_arch(arch: type[_Arguments]) -> Any:
    """``net_arch``: null, a list of layer sizes (shared by the actor and the critic) or an ``arch`` mapping."""
    layers = pydantic.TypeAdapter(Layers, config=pydantic.ConfigDict(strict=True))

    def check(value: Any) -> Any:
        if isinstance(value, dict):
            return _arguments(arch, value)
        return None if value is None else layers.validate_python(value)

    return Annotated[Any, pydantic.PlainValidator(check)]


@functools.cache
def _policy_arguments(algo: str, policy: str) -> type[_Arguments]:
    cls = algorithm_class(algo).policy_aliases[policy]
    return _arguments_model(
        f"{cls.__name__} arguments",
        [cls.__init__],
        refused=dict.fromkeys(("observation_space", "action_space", "lr_schedule"), "supplied by SB3"),
        overrides={
            "activation_fn": Literal[tuple(ACTIVATIONS)],
            "optimizer_class": Literal[tuple(OPTIMIZERS)],
            "net_arch": _net_arch(_SACArch if algo == "sac" else _ActorCriticArch),
        },
    )


@functools.cache
def _base_arguments(base: str) -> type[_Arguments]:
    cls = resolve_name(base)
    return _arguments_model(
        f"{base} arguments",
        [cls.__init__] if isinstance(cls, type) else [],
        refused=dict.fromkeys(("nominal_inertia", "max_torque", "dt"), "supplied by from_env (the env's task)"),
    )


# -- the config -------------------------------------------------------------------------------------------------


@functools.cache
def _suite(name: str) -> Any:
    """A benchmark suite by packaged name or file path (:func:`quad_env.benchmark.load_suite`), read once."""
    from quad_env.benchmark import load_suite

    try:
        return load_suite(name)
    except (ValueError, OSError) as err:
        raise _error(f"not a readable suite ({err})") from None


class EnvConfig(StrictModel):
    """The training env: ``gymnasium.make_vec(id, num_envs=n_envs, vectorization_mode="vector_entry_point",
    **kwargs)`` (quad_env's native vector env)."""

    id: str  # a quad_env id (quad_env_ids())
    n_envs: Annotated[int, _range(1)] = 64
    # env arguments (task, max_episode_steps, privileged, ...), checked against the env's signature
    kwargs: Annotated[dict[str, Any], _arguments_of("id", _env_arguments)] = {}
    # train on a benchmark suite's task mix: a packaged suite name (v2) or a suite file. The envs are split evenly
    # over its tasks (each env gets its task's `task` and `env` arguments on top of `kwargs`), and evaluation scores
    # the agent on the same tasks with validation seeds, by the leaderboard's score
    suite: str | None = None
    tasks: list[str] | None = None  # a subset of the suite's task names (default: all)
    # desynchronize the envs: each env's first episode is cut after a random number of steps in
    # [1, max_episode_steps], so that every rollout holds the same mix of transients, events and tracking
    stagger: bool = False

    @pydantic.field_validator("suite")
    @classmethod
    def _a_suite(cls, suite: str | None) -> str | None:
        if suite is not None:
            _suite(suite)
        return suite

    @pydantic.field_validator("tasks")
    @classmethod
    def _suite_tasks(cls, tasks: list[str] | None, info: pydantic.ValidationInfo) -> list[str] | None:
        if tasks is None or "suite" not in info.data:
            return tasks  # (an invalid suite has its own error)
        if info.data["suite"] is None:
            raise _error("needs env.suite (these are names of the suite's tasks)")
        names = [t.name for t in _suite(info.data["suite"]).tasks]
        unknown = [t for t in tasks if t not in names]
        if unknown or not tasks or len(set(tasks)) != len(tasks):
            what = f"unknown task {unknown[0]!r}" if unknown else "must be a non-empty list of distinct names"
            raise _error(f"{what}; the suite's tasks: {', '.join(names)}")
        return tasks

    @pydantic.model_validator(mode="after")
    def _an_env_per_task(self) -> EnvConfig:
        count = len(self.suite_tasks())
        if count > self.n_envs:
            raise _invalid("env", [(("n_envs",), f"must be >= the number of suite tasks, {count}", self.n_envs)])
        return self

    def suite_tasks(self) -> list[Any]:
        """The suite's tasks to train on (:class:`quad_env.benchmark.TaskSpec`; [] without a suite)."""
        if self.suite is None:
            return []
        return [t for t in _suite(self.suite).tasks if self.tasks is None or t.name in self.tasks]

    def loaded_suite(self) -> Any:
        """The :class:`quad_env.benchmark.Suite` named by ``suite`` (None without one)."""
        return None if self.suite is None else _suite(self.suite)

    @pydantic.field_validator("id")
    @classmethod
    def _a_quad_env_id(cls, env_id: str) -> str:
        ids = quad_env_ids()
        if env_id not in ids:
            what = "not a quad_env environment" if env_id in gym.registry else "not a registered environment"
            raise _error(f"{what}; quad_env ids: {', '.join(ids)}")
        return env_id


class BaseController(StrictModel):
    """The residual's base controller: the fields of a residual section that name it (the section's first)."""

    # "module:attr" of a class with from_env(env, **base_kwargs); neither base nor entrant given: DEFAULT_ENTRANT's
    base: str = "baselines.pd_compensator:PDCompensator"
    # the base's constructor arguments but those that from_env takes from the env (nominal inertia, max torque, dt)
    base_kwargs: Annotated[dict[str, Any], _arguments_of("base", _base_arguments)] = {}

    @pydantic.field_validator("base")
    @classmethod
    def _importable_with_from_env(cls, base: str) -> str:
        try:
            obj = resolve_name(base)
        except ValueError as err:
            raise _error(str(err)) from None
        if not callable(getattr(obj, "from_env", None)):
            raise _error("has no from_env(env, **kwargs) classmethod")
        return base


class ResidualConfig(ResidualOptions, BaseController):
    """Residual RL on a base controller (:class:`quad_env.wrappers.ResidualActionWrapper`): the base (``base``,
    ``base_kwargs``, or a suite ``entrant``) and the residual's options (:class:`quad_env.residual.ResidualOptions`,
    whose defaults and ranges these are); in torque mode the env action is ``clip(base + scale * residual, -1, 1)``."""

    # the base as a suite entrant: its policy and kwargs (kwargs_file included) fill `base` and `base_kwargs`
    entrant: str | None = None
    suite: str = "v2"  # the suite whose entrant `entrant` names

    @pydantic.model_validator(mode="before")
    @classmethod
    def _from_entrant(cls, data: Any) -> Any:
        """``entrant``'s policy and effective kwargs as ``base`` and ``base_kwargs``; given too, they must agree
        (a resolved config, as config.yaml records it, has all three)."""
        if not isinstance(data, dict):
            return data
        if "base" not in data and data.get("entrant") is None:
            data = {**data, "entrant": DEFAULT_ENTRANT}  # the best classical entrant of the default suite
        if data.get("entrant") is None:
            return data
        base, kwargs = _entrant_base(data.get("suite", "v2"), data["entrant"])
        errors = [
            ((key,), f"differs from entrant {data['entrant']!r}'s ({value!r}); give one of them", data[key])
            for key, value in (("base", base), ("base_kwargs", kwargs))
            if key in data and data[key] != value
        ]
        if errors:
            raise _invalid("residual", errors)
        return {**data, "base": base, "base_kwargs": kwargs}


DEFAULT_ENTRANT = "pd_observer_tuned"
"""The residual's base when a config names neither ``base`` nor ``entrant``: suite v2's best classical entrant."""


def _entrant_base(suite: Any, name: Any) -> tuple[str, dict[str, Any]]:
    """``(policy, effective kwargs)`` of the suite's entrant ``name``; a config error naming ``residual.entrant``."""
    from quad_env.benchmark import effective_kwargs

    if not isinstance(suite, str) or not isinstance(name, str):
        raise _invalid("residual", [(("entrant",), "entrant and suite must be strings", name)])
    try:
        loaded = _suite(suite)
    except PydanticCustomError as err:
        raise _invalid("residual", [(("suite",), err.message(), suite)]) from None
    entrants = {e.name: e for e in loaded.entrants}
    if name not in entrants:
        names = ", ".join(e for e in entrants if not entrants[e].privileged)
        raise _invalid("residual", [(("entrant",), f"not an entrant of suite {suite!r}; its entrants: {names}", name)])
    kwargs = effective_kwargs(entrants[name], loaded.directory)
    if kwargs is None:
        raise _invalid("residual", [(("entrant",), f"its kwargs_file {entrants[name].kwargs_file} is missing", name)])
    return entrants[name].policy, kwargs


class RewardConfig(StrictModel):
    """The training reward (:class:`train.envs.TrainingReward`; absent: the env's own reward): ``tracking`` +
    the env's rate term + ``effort`` + the env's termination term."""

    # "error": the env's -w e (e of eq 69, the score's integrand); "log": -w e0 log(1 + e / e0), outlier-robust;
    # "relative": -w e / e_bar, e_bar the running mean error of the env's task (every task counts alike)
    tracking: Literal["error", "log", "relative"] = "error"
    e0: PositiveFloat = 1.0e-3  # of the "log" form
    # "action": the env's penalty on the applied action (base + residual); "residual": on the residual only
    effort: Literal["action", "residual", "none"] = "residual"
    effort_weight: Annotated[pydantic.FiniteFloat, _range(0)] | None = None  # None: the env's effort weight
    # true: the tracking term against the base's error on the same episode (a twin env flies it with the base
    # alone, train.envs.BaseShadow): zero for the base, positive where the policy beats it
    paired: bool = False


class AlgoConfig(StrictModel):
    """The SB3 algorithm: ``name``, and as its other keys the keyword arguments of the algorithm's constructor
    (``policy`` included; default per algorithm in :data:`ALGORITHMS`)."""

    model_config = pydantic.ConfigDict(extra="allow")  # the SB3 arguments, validated by _sb3_arguments

    name: Literal[tuple(ALGORITHMS)]  # type: ignore[valid-type]

    @pydantic.model_validator(mode="before")
    @classmethod
    def _sb3_arguments(cls, data: Any) -> Any:
        name = data.get("name") if isinstance(data, dict) else None
        if not isinstance(name, str) or name not in ALGORITHMS:
            return data  # (the name's own error)
        return {"name": name, **_arguments(_algo_arguments(name), {k: v for k, v in data.items() if k != "name"})}

    @property
    def kwargs(self) -> dict[str, Any]:
        """The SB3 keyword arguments given (a copy)."""
        return copy.deepcopy(self.model_extra or {})

    @property
    def policy(self) -> str:
        """The SB3 policy (alias) name: as given, else the algorithm's default."""
        return (self.model_extra or {}).get("policy", ALGORITHMS[self.name][2])

    def get(self, key: str) -> Any:
        """The SB3 argument ``key``: as given, else the constructor's default."""
        if key in (self.model_extra or {}):
            return self.kwargs[key]
        return inspect.signature(algorithm_class(self.name).__init__).parameters[key].default


class NormalizeConfig(StrictModel):
    """SB3 ``VecNormalize`` options."""

    obs: bool = True
    reward: bool = True
    clip_obs: PositiveFloat = 10.0
    clip_reward: PositiveFloat = 10.0
    gamma: UnitFloat | None = None  # None: the algorithm's discount


class EvalConfig(StrictModel):
    """Periodic evaluation on validation seeds: ``episodes`` episodes, env ``i`` seeded ``seed + i``."""

    freq: Annotated[int, _range(1)] = 100_000  # env steps (summed over envs) between evaluations
    episodes: Annotated[int, _range(1)] = 32
    seed: int = seeds.RANGES["validation"].start

    @pydantic.field_validator("seed")
    @classmethod
    def _validation_seeds(cls, seed: int, info: pydantic.ValidationInfo) -> int:
        return _check_seeds(seed, info.data.get("episodes", 1), "validation", "env i gets seed + i")


def _policy_of(algo: AlgoConfig) -> type[_Arguments]:
    return _policy_arguments(algo.name, algo.policy)


def _run_name(name: str) -> str:
    if not re.fullmatch(r"[\w.+-]+", name):
        raise _error("only letters, digits and _ . + - are allowed (it names the run directory)")
    return name


class Config(StrictModel):
    """A validated training configuration (see the module docstring)."""

    name: Annotated[str, pydantic.AfterValidator(_run_name)] = "config"
    env: EnvConfig
    algo: AlgoConfig
    residual: ResidualConfig | None = None  # None: plain RL, the policy's action is the env action
    policy_kwargs: Annotated[dict[str, Any], _arguments_of("algo", _policy_of)] = {}  # the SB3 policy's arguments
    log_std_init: pydantic.FiniteFloat | None = None  # initial log std of the Gaussian policy (None: SB3's default)
    zero_init_residual: bool = True  # zero the last actor layer: the initial mean action is exactly 0
    critic_warmup_steps: Annotated[int, _range(0)] = 0  # env steps during which only the critic learns
    normalize: NormalizeConfig = pydantic.Field(default_factory=NormalizeConfig)
    n_timesteps: Annotated[int, _range(0)]
    seed: int = seeds.RANGES["training"].start  # env i of the training env gets seed + i
    torch_threads: Annotated[int, _range(1, 256)] = 1
    numba_threads: Annotated[int, _range(1, 256)] = 1  # the env's kernels (capped at NUMBA_NUM_THREADS)
    eval: EvalConfig = pydantic.Field(default_factory=EvalConfig)
    checkpoint_freq: Annotated[int, _range(1)] = 100_000  # env steps between checkpoints
    output: str = "runs"  # parent of the run directories
    reward: RewardConfig | None = None  # None: the env's reward
    # an asymmetric critic (PPO): the value net also sees privileged entries (true J and dJ/dt, rotor state, event
    # flags, the episode's elapsed fraction; train.envs.CriticFeatures), the actor does not (train.policies)
    privileged_critic: bool = False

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
            raise _invalid("algo", [(("batch_size",), message, batch)])
        return algo

    @pydantic.field_validator("log_std_init")
    @classmethod
    def _given_once(cls, value: float | None, info: pydantic.ValidationInfo) -> float | None:
        if value is not None and "log_std_init" in info.data.get("policy_kwargs", {}):
            raise _error("given twice (also as policy_kwargs.log_std_init); keep one")
        return value

    @pydantic.field_validator("seed")
    @classmethod
    def _training_seeds(cls, seed: int, info: pydantic.ValidationInfo) -> int:
        env = info.data.get("env")
        return _check_seeds(seed, env.n_envs if env is not None else 1, "training", "env i gets seed + i")

    @pydantic.model_validator(mode="after")
    def _consistent(self) -> Config:
        errors = []
        if self.privileged_critic and (self.algo.name != "ppo" or self.algo.policy != "MlpPolicy"):
            errors.append((("privileged_critic",), "is for PPO with the MlpPolicy", True))
        if self.privileged_critic and self.env.kwargs.get("privileged"):
            errors.append((("env", "kwargs", "privileged"), "the actor must not see the true inertia", True))
        if self.reward is not None and self.reward.effort == "residual" and self.residual is None:
            errors.append((("reward", "effort"), "'residual' needs a residual section", "residual"))
        if self.reward is not None and self.reward.paired and self.residual is None:
            errors.append((("reward", "paired"), "needs a residual section (the base to pair with)", True))
        if self.residual is not None and self.residual.mode == "structured":
            base = resolve_name(self.residual.base)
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
                _check_range(ev.episodes, 1, SEED_STRIDE)
                _check_seeds(ev.seed, count, "validation")
            except PydanticCustomError as err:
                errors.append((("eval", "seed"), f"{err.message()} (task k uses seed + {SEED_STRIDE} k + i)", ev.seed))
        if errors:
            raise _invalid("config", errors)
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


# -- reading, overriding, writing -------------------------------------------------------------------------------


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


# -- what SB3 takes ---------------------------------------------------------------------------------------------


def sb3_policy_kwargs(config: Config) -> dict[str, Any]:
    """``policy_kwargs`` for the SB3 constructor: names resolved to torch classes, ``log_std_init`` added (for
    the Gaussian policies of PPO and RecurrentPPO, and for SAC with gSDE; SAC's state-dependent std is
    initialized by the trainer)."""
    import torch

    kw = copy.deepcopy(config.policy_kwargs)
    if "activation_fn" in kw:
        kw["activation_fn"] = getattr(torch.nn, ACTIVATIONS[kw["activation_fn"]])
    if "optimizer_class" in kw:
        kw["optimizer_class"] = getattr(torch.optim, OPTIMIZERS[kw["optimizer_class"]])
    if config.log_std_init is not None and (config.algo.name != "sac" or config.algo.get("use_sde")):
        kw["log_std_init"] = config.log_std_init
    return kw


def sb3_algo_kwargs(config: Config) -> dict[str, Any]:
    """The algorithm's constructor keyword arguments (without ``policy``), as SB3 expects them (tuples kept)."""
    return {key: value for key, value in config.algo.kwargs.items() if key != "policy"}
