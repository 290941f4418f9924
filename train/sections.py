"""The sections of a training config (:mod:`train.config`), each a validated, frozen pydantic model.

===============  ====================================================================================
 section          model
===============  ====================================================================================
 ``env``          :class:`EnvConfig`: the env id, its arguments, the envs' count, a suite's task mix
 ``residual``     :class:`ResidualConfig`: the base controller and the residual's options
 ``reward``       :class:`RewardConfig`: the training reward (:class:`train.envs.TrainingReward`)
 ``algo``         :class:`AlgoConfig`: the SB3 algorithm and its constructor's arguments
 ``normalize``    :class:`NormalizeConfig`: SB3's ``VecNormalize`` options
 ``eval``         :class:`EvalConfig`: periodic evaluation on validation seeds
===============  ====================================================================================

The sections that hold keyword arguments of other code are checked against its signature
(:mod:`train.callees`). Seeds follow the project's seed policy (:mod:`quad_env.seeds`): :func:`check_seeds`.
"""

from __future__ import annotations

import copy
import functools
import inspect
from typing import Annotated, Any, Literal

import gymnasium as gym
import pydantic
from pydantic_core import PydanticCustomError

from quad_env import seeds
from quad_env.benchmark.schema import DEFAULT_SUITE
from quad_env.residual import ResidualOptions
from quad_env.schema import StrictModel, resolve_target
from train.arguments import arguments_of, field_error, in_range, invalid, validate_arguments
from train.callees import ALGORITHMS, algo_arguments, algorithm_class, base_arguments, env_arguments, quad_env_ids
from train.reward import TRACKING_MODES

__all__ = [
    "DEFAULT_ENTRANT",
    "AlgoConfig",
    "BaseController",
    "EnvConfig",
    "EvalConfig",
    "NormalizeConfig",
    "PositiveFloat",
    "ResidualConfig",
    "RewardConfig",
    "UnitFloat",
    "check_seeds",
    "suite_named",
]

PositiveFloat = Annotated[pydantic.FiniteFloat, in_range(0, lo_open=True)]
UnitFloat = Annotated[pydantic.FiniteFloat, in_range(0, 1, lo_open=True)]  # (0, 1]: discounts


def check_seeds(first: int, count: int, kind: str, note: str = "") -> int:
    """``first`` if the seeds ``first, ..., first + count - 1`` may be used as ``kind`` seeds
    (:func:`quad_env.seeds.seed_problem`); else an error that gives the first seeds allowed for ``count``, then
    ``seed_problem``'s message and the ``note``."""
    problem = seeds.seed_problem(first, count, kind)
    if problem is None:
        return first
    allowed = seeds.RANGES[kind]
    raise field_error(f"must lie in [{allowed.start}, {allowed.stop - count}]: {problem}{f' ({note})' if note else ''}")


@functools.cache
def suite_named(name: str) -> Any:
    """A benchmark suite by packaged name or file path (:func:`quad_env.benchmark.load_suite`), read once."""
    from quad_env.benchmark import load_suite

    try:
        return load_suite(name)
    except (ValueError, OSError) as err:
        raise field_error(f"not a readable suite ({err})") from None


class EnvConfig(StrictModel):
    """The training env: ``gymnasium.make_vec(id, num_envs=n_envs, vectorization_mode="vector_entry_point",
    **kwargs)`` (quad_env's native vector env)."""

    id: str  # a quad_env id (quad_env_ids())
    n_envs: Annotated[int, in_range(1)] = 64
    # env arguments (task, max_episode_steps, privileged, ...), checked against the env's signature
    kwargs: Annotated[dict[str, Any], arguments_of("id", env_arguments)] = {}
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
            suite_named(suite)
        return suite

    @pydantic.field_validator("tasks")
    @classmethod
    def _suite_tasks(cls, tasks: list[str] | None, info: pydantic.ValidationInfo) -> list[str] | None:
        if tasks is None or "suite" not in info.data:
            return tasks  # (an invalid suite has its own error)
        if info.data["suite"] is None:
            raise field_error("needs env.suite (these are names of the suite's tasks)")
        names = [t.name for t in suite_named(info.data["suite"]).tasks]
        unknown = [t for t in tasks if t not in names]
        if unknown or not tasks or len(set(tasks)) != len(tasks):
            what = f"unknown task {unknown[0]!r}" if unknown else "must be a non-empty list of distinct names"
            raise field_error(f"{what}; the suite's tasks: {', '.join(names)}")
        return tasks

    @pydantic.model_validator(mode="after")
    def _an_env_per_task(self) -> EnvConfig:
        count = len(self.suite_tasks())
        if count > self.n_envs:
            raise invalid("env", [(("n_envs",), f"must be >= the number of suite tasks, {count}", self.n_envs)])
        return self

    def suite_tasks(self) -> list[Any]:
        """The suite's tasks to train on (:class:`quad_env.benchmark.TaskSpec`; [] without a suite)."""
        if self.suite is None:
            return []
        return [t for t in suite_named(self.suite).tasks if self.tasks is None or t.name in self.tasks]

    def loaded_suite(self) -> Any:
        """The :class:`quad_env.benchmark.Suite` named by ``suite`` (None without one)."""
        return None if self.suite is None else suite_named(self.suite)

    @pydantic.field_validator("id")
    @classmethod
    def _a_quad_env_id(cls, env_id: str) -> str:
        ids = quad_env_ids()
        if env_id not in ids:
            what = "not a quad_env environment" if env_id in gym.registry else "not a registered environment"
            raise field_error(f"{what}; quad_env ids: {', '.join(ids)}")
        return env_id


class BaseController(StrictModel):
    """The residual's base controller: the fields of a residual section that name it (the section's first)."""

    # "module:attr" of a class with from_env(env, **base_kwargs); neither base nor entrant given: DEFAULT_ENTRANT's
    base: str = "baselines.pd_compensator:PDCompensator"
    # the base's constructor arguments but those that from_env takes from the env (nominal inertia, max torque, dt)
    base_kwargs: Annotated[dict[str, Any], arguments_of("base", base_arguments)] = {}

    @pydantic.field_validator("base")
    @classmethod
    def _importable_with_from_env(cls, base: str) -> str:
        try:
            obj = resolve_target(base)
        except ValueError as err:
            raise field_error(str(err)) from None
        if not callable(getattr(obj, "from_env", None)):
            raise field_error("has no from_env(env, **kwargs) classmethod")
        return base


class ResidualConfig(ResidualOptions, BaseController):
    """Residual RL on a base controller (:class:`quad_env.wrappers.ResidualActionWrapper`): the base (``base``,
    ``base_kwargs``, or a suite ``entrant``) and the residual's options (:class:`quad_env.residual.ResidualOptions`,
    whose defaults and ranges these are); in torque mode the env action is ``clip(base + scale * residual, -1, 1)``."""

    # the base as a suite entrant: its policy and kwargs (kwargs_file included) fill `base` and `base_kwargs`
    entrant: str | None = None
    suite: str = DEFAULT_SUITE.stem  # the suite whose entrant `entrant` names (in a config: its env.suite, if any)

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
        base, kwargs = _entrant_base(data.get("suite", cls.model_fields["suite"].default), data["entrant"])
        errors = [
            ((key,), f"differs from entrant {data['entrant']!r}'s ({value!r}); give one of them", data[key])
            for key, value in (("base", base), ("base_kwargs", kwargs))
            if key in data and data[key] != value
        ]
        if errors:
            raise invalid("residual", errors)
        return {**data, "base": base, "base_kwargs": kwargs}


DEFAULT_ENTRANT = "pd_observer_tuned"
"""The residual's base when a config names neither ``base`` nor ``entrant``: one of the default suite's two best
classical entrants (tied with ``mpc_tuned`` in v3; a structured residual needs its structured gains)."""


def _entrant_base(suite: Any, name: Any) -> tuple[str, dict[str, Any]]:
    """``(policy, effective kwargs)`` of the suite's entrant ``name``; a config error naming ``residual.entrant``."""
    from quad_env.benchmark import LeaderboardError, effective_kwargs

    if not isinstance(suite, str) or not isinstance(name, str):
        raise invalid("residual", [(("entrant",), "entrant and suite must be strings", name)])
    try:
        loaded = suite_named(suite)
    except PydanticCustomError as err:
        raise invalid("residual", [(("suite",), err.message(), suite)]) from None
    try:
        entrant = loaded.entrant(name)
    except LeaderboardError:
        names = ", ".join(e.name for e in loaded.entrants if not e.privileged)
        raise invalid(
            "residual", [(("entrant",), f"not an entrant of suite {suite!r}; its entrants: {names}", name)]
        ) from None
    kwargs = effective_kwargs(entrant, loaded.directory)
    if kwargs is None:
        raise invalid("residual", [(("entrant",), f"its kwargs_file {entrant.kwargs_file} is missing", name)])
    return entrant.policy, kwargs


class RewardConfig(StrictModel):
    """The training reward (:class:`train.envs.TrainingReward`; absent: the env's own reward): ``tracking`` +
    the env's rate term + ``effort`` + the env's termination term."""

    # "error": the env's -w e (e of eq 69, the score's integrand); "log": -w e0 log(1 + e / e0), outlier-robust;
    # "relative": -w e / e_bar, e_bar the running mean error of the env's task (every task counts alike);
    # "episode" (paired only): -w (e - e_base) / e_ep, e_ep the base's mean error over the episode so far (every
    # episode counts alike, as in the score's per-episode log-ratios)
    tracking: Literal[TRACKING_MODES] = "error"  # type: ignore[valid-type]
    e0: PositiveFloat = 1.0e-3  # of the "log" form
    # "action": the env's penalty on the applied action (base + residual); "residual": on the residual only
    effort: Literal["action", "residual", "none"] = "residual"
    effort_weight: Annotated[pydantic.FiniteFloat, in_range(0)] | None = None  # None: the env's effort weight
    # true: the tracking term against the base's error on the same episode (a twin env flies it with the base
    # alone, train.envs.BaseShadow): zero for the base, positive where the policy beats it
    paired: bool = False

    @pydantic.model_validator(mode="after")
    def _episode_is_paired(self) -> RewardConfig:
        if self.tracking == "episode" and not self.paired:
            raise PydanticCustomError("episode", "tracking 'episode' needs paired: true (its level: the base's error)")
        return self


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
        given = {k: v for k, v in data.items() if k != "name"}
        return {"name": name, **validate_arguments(algo_arguments(name), given)}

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

    freq: Annotated[int, in_range(1)] = 100_000  # env steps (summed over envs) between evaluations
    episodes: Annotated[int, in_range(1)] = 32
    seed: int = seeds.RANGES["validation"].start

    @pydantic.field_validator("seed")
    @classmethod
    def _validation_seeds(cls, seed: int, info: pydantic.ValidationInfo) -> int:
        return check_seeds(seed, info.data.get("episodes", 1), "validation", "env i gets seed + i")
