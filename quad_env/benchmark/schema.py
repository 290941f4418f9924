"""The suite schema: what a suite file may say, as strict pydantic models (:mod:`quad_env.schema`).

A suite file (YAML, read by :func:`load_suite`) has ``version`` (a string), ``suite`` (its name), ``description``,
``episode_steps``, ``episodes`` (per task), ``transient`` (s), ``heldout_seed``, ``tasks``, ``entrants``,
``reference`` (the entrant that normalizes the scores) and optionally ``physics_dt`` (s, every task env's physics
step; default the env's 1 ms, in the digest only when another) and ``oracle`` (:class:`OracleSpec`). A task is
``name``, ``task`` (what :func:`quad_env.tasks.get_task` takes: a preset name, or a mapping with ``preset`` plus
overrides), optional ``env`` (keyword arguments of :class:`~quad_env.core.TrackingCore` but ``physics_dt``, the
suite's) and ``description``. An entrant is ``name``, ``policy`` (``"module:attr"``), ``kwargs``, optional
``kwargs_file`` (a YAML mapping laid over ``kwargs``; a relative path is relative to the suite file's
directory), ``privileged`` and ``description``. Unknown keys anywhere are errors, types are strict, and every error
names its key by dotted path (``tasks[2].env``), as :func:`quad_env.schema.validate` reports them.

Seeds: task ``k`` (0-based, in suite order) is reset with ``heldout_seed + SEED_STRIDE k``, so env ``i`` of its
batch gets ``heldout_seed + SEED_STRIDE k + i``; every one of them is a held-out seed (:mod:`quad_env.seeds`).

The suites shipped with the package are package data in ``suites/`` beside this module (:data:`SUITES`), loadable
by name (``load_suite("v1")``); the default one is :data:`DEFAULT_SUITE` (version 3), with its tuned gains in
``suites/tuned_v3/`` and its oracle's data in ``suites/oracle_v3.json``. A suite with ``ranked: false`` (version 1,
the ideal track; version 2, the tasks of version 3 on other seeds, kept for its results) is scored, and its report
lists the entrants by score without ranking them.
"""

from __future__ import annotations

import hashlib
import importlib.resources
import itertools
import json
import os
from pathlib import Path
from typing import Annotated, Any, ClassVar

import pydantic
from pydantic_core import PydanticCustomError

from quad_env.core import DEFAULT_PHYSICS_DT, check_options, check_task, default_options
from quad_env.schema import TARGET_FORMAT, ConfigError, StrictModel, load_yaml, split_target, unknown_names, validate
from quad_env.seeds import HELDOUT_MIN, seed_problem
from quad_env.tasks import get_task

__all__ = [
    "DEFAULT_SUITE",
    "HELDOUT_MIN",
    "SEED_STRIDE",
    "SUITES",
    "Entrant",
    "KwargsFile",
    "LeaderboardError",
    "ModelEntrant",
    "OracleSpec",
    "PolicyEntrant",
    "RunPolicy",
    "Suite",
    "TaskSpec",
    "check_seeds",
    "load_suite",
    "parse_suite",
    "split_target",
    "unknown_names",
]

SUITES = Path(os.fspath(importlib.resources.files(__package__) / "suites"))
"""The suite files shipped with the package (package data, installed as files beside the modules)."""

DEFAULT_SUITE = SUITES / "v3.yaml"
"""The ranked benchmark suite ``quad_so3_track`` version 3 (real sensing and actuation, events within the episode,
the oracle's row); its ``kwargs_file`` entries point into ``tuned_v3/`` beside it. ``v2.yaml`` and ``v1.yaml``
(``load_suite("v2")``, ``load_suite("v1")``) are unranked."""


SEED_STRIDE = 1000
"""Task ``k`` uses seeds ``heldout_seed + SEED_STRIDE k + i``, ``i < episodes <= SEED_STRIDE``."""

LeaderboardError = ConfigError
"""A problem with the suite, the command line or the output directory, reported without a traceback; suite
validation raises the same class (:func:`quad_env.schema.validate`), so one ``except`` catches every such error."""

_RESERVED_ENV_KEYS = ("num_envs", "task", "privileged", "max_episode_steps", "physics_dt")  # set by the leaderboard


def _problem(text: str) -> PydanticCustomError:
    """A validation error with this text as its message (no ``Value error,`` prefix, no template fields)."""
    return PydanticCustomError("suite", text)


def _held_out(heldout_seed: int) -> str | None:
    """Why ``heldout_seed`` is not allowed (:func:`quad_env.seeds.seed_problem`), or None."""
    return seed_problem(heldout_seed, 1, "heldout")


def check_seeds(heldout_seed: int, num_tasks: int, episodes: int) -> None:
    """Raise :data:`LeaderboardError` unless every seed of a run lies in the held-out range and its tasks do not
    share seeds (``1 <= episodes <= SEED_STRIDE``)."""
    problem = _held_out(heldout_seed)
    if problem is not None:
        raise LeaderboardError(f"heldout_seed {problem}")
    if not 1 <= episodes <= SEED_STRIDE:
        raise LeaderboardError(f"episodes must lie in [1, {SEED_STRIDE}] (each task has {SEED_STRIDE} seeds)")
    if num_tasks < 1:
        raise LeaderboardError("a suite needs at least one task")


def _non_empty(value: str) -> str:
    if not value.strip():
        raise _problem("must be a non-empty string")
    return value


def _target(value: str) -> str:
    try:
        split_target(value)
    except ValueError:
        raise _problem(TARGET_FORMAT) from None
    return value


def _identifier_keys(value: dict[str, Any]) -> dict[str, Any]:
    bad = [k for k in value if not k.isidentifier()]
    if bad:
        raise _problem(f"keyword argument names must be identifiers, got {', '.join(map(repr, bad))}")
    return value


Name = Annotated[str, pydantic.AfterValidator(_non_empty)]
Text = Annotated[str, pydantic.StringConstraints(strip_whitespace=True)]
Target = Annotated[str, pydantic.AfterValidator(_target)]
"""``"module:attr"``, resolved with importlib only when the CLI runs (:func:`quad_env.benchmark.resolve`)."""
Kwargs = Annotated[
    dict[str, Any],
    pydantic.BeforeValidator(lambda v: {} if v is None else v),  # an empty YAML value: no kwargs
    pydantic.AfterValidator(_identifier_keys),
]


def _preset_or_mapping(value: Any) -> Any:
    if not isinstance(value, str | dict):
        raise _problem("must be a preset name of quad_env.tasks.PRESETS or a mapping with 'preset' plus overrides")
    return value


TaskValue = Annotated[str | dict[str, Any], pydantic.BeforeValidator(_preset_or_mapping)]


def _unique(names: list[str], what: str) -> None:
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise _problem(f"duplicate {what} name {', '.join(map(repr, dupes))}")


def _valid_env_keys() -> tuple[str, ...]:
    return tuple(p for p in default_options() if p not in _RESERVED_ENV_KEYS)


# -- tasks ------------------------------------------------------------------------------------------------------


class TaskSpec(StrictModel):
    """One task of the suite: ``task`` as written (preset name or mapping for ``get_task``) and env kwargs.

    Validating a task resolves its task and checks its env options (:func:`quad_env.core.check_options`), so a bad
    preset, override or env argument fails when the suite is read, not an hour into a run; it builds no env."""

    name: Name
    task: TaskValue  # what quad_env.tasks.get_task takes
    env: Kwargs = {}  # keyword arguments of the env, e.g. max_torque (N m per axis)
    description: Text = ""

    _index: int = pydantic.PrivateAttr(0)
    _control_dt: float = pydantic.PrivateAttr(0.0)

    @property
    def index(self) -> int:
        """Position in the suite file: fixes the task's seeds (:meth:`Suite.task_seed`)."""
        return self._index

    @property
    def control_dt(self) -> float:
        """The task env's control step (s)."""
        return self._control_dt

    @pydantic.field_validator("env")
    @classmethod
    def _known_env_keys(cls, env: dict[str, Any]) -> dict[str, Any]:
        if "physics_dt" in env:
            raise _problem("physics_dt is the suite's, one for every task: set it at the suite's top level")
        valid = _valid_env_keys()
        unknown = [k for k in env if k not in valid]
        if unknown:
            raise _problem(f"unknown key {', '.join(map(repr, unknown))}; valid keys: {', '.join(valid)}")
        return env

    @pydantic.model_validator(mode="after")
    def _builds(self) -> TaskSpec:
        try:
            task = get_task(self.task if isinstance(self.task, str) else dict(self.task))
            options = check_options(**{**default_options(), **self.env})
            check_task(task, options["max_error_angle"])
        except (ValueError, TypeError) as err:
            raise _problem(f"task {self.name!r}: {err}") from None
        self._control_dt = float(options["control_dt"])
        return self


# -- entrants ---------------------------------------------------------------------------------------------------


class Entrant(StrictModel):
    """A controller to evaluate, as a suite file names it: ``policy`` is ``"module:attr"``, a class with
    ``from_env(env, **kwargs)`` or a factory ``f(env, **kwargs)`` returning a policy."""

    name: Name
    policy: Target
    kwargs: Kwargs = {}
    kwargs_file: Name | None = None  # YAML mapping laid over kwargs; relative to the suite file's directory
    privileged: bool = False  # the env is built with privileged=True (true inertia observed); never ranked
    description: Text = ""

    source: ClassVar[str] = "suite"
    """Where the entrant comes from: ``"suite"``, ``"policy"`` (``--policy``) or ``"model"`` (``--model``)."""


class PolicyEntrant(Entrant):
    """An ad-hoc entrant of the command line (``--policy module:attr``), named by its target."""

    source: ClassVar[str] = "policy"


class ModelEntrant(Entrant):
    """A trained model (``--model PATH``): ``policy`` is the loader named by the run's ``policy.json``, called as
    ``loader(model, env)``."""

    source: ClassVar[str] = "model"
    model: str  # the path given (run directory or .zip), passed to the loader
    run_dir: str  # the run directory (holds policy.json)


class RunPolicy(StrictModel):
    """The keys of a run directory's ``policy.json`` that the leaderboard reads (the others are the trainer's)."""

    model_config = pydantic.ConfigDict(extra="ignore")

    loader: Target
    name: Name | None = None  # the entrant's name; default the run directory's name
    privileged: bool = False  # trained on privileged observations


class KwargsFile(pydantic.RootModel[Kwargs]):
    """The content of an entrant's ``kwargs_file``: a mapping of keyword arguments."""

    model_config = pydantic.ConfigDict(strict=True, frozen=True)


# -- the oracle -------------------------------------------------------------------------------------------------


class OracleSpec(StrictModel):
    """The suite's clairvoyant oracle (:mod:`quad_env.benchmark.oracle`): per episode, the best IAE of ``policy``
    over a family of constant settings, each flown on every episode, the best picked afterwards knowing the IAE.

    ``grid`` declares the family as a product: one value per key, every combination (in the grid's order, the last
    key fastest). A value that is a mapping is laid over the keyword arguments (``observer: [{}, {observer_bandwidth:
    1.5}]``: off or on); any other value sets the keyword of the key's name (``eta: [8.0, 12.0]``). ``kwargs`` are
    common to every setting. ``settings`` is the cost, written out: the number of settings, hence of times each
    episode is flown; it must equal the grid's product. ``data`` is the file of its results, relative to the suite
    file's directory, computed by ``python -m quad_env.benchmark.oracle``."""

    name: Name = "oracle"
    policy: Target
    kwargs: Kwargs = {}
    grid: Annotated[dict[str, Annotated[list[Any], pydantic.Field(min_length=1)]], pydantic.Field(min_length=1)]
    settings: Annotated[int, pydantic.Field(ge=1)]
    data: Name
    description: Text = ""

    @pydantic.field_validator("grid")
    @classmethod
    def _keys(cls, grid: dict[str, list[Any]]) -> dict[str, list[Any]]:
        bad = [k for k in grid if not k.isidentifier()]
        if bad:
            raise _problem(f"grid keys must be identifiers, got {', '.join(map(repr, bad))}")
        return grid

    @pydantic.model_validator(mode="after")
    def _cost(self) -> OracleSpec:
        count = len(self.combinations())
        if self.settings != count:
            raise _problem(f"settings must be the number of the grid's combinations, {count}; got {self.settings}")
        return self

    def combinations(self) -> list[dict[str, Any]]:
        """The keyword arguments of every setting, in order."""
        out = []
        for values in itertools.product(*self.grid.values()):
            kwargs = json.loads(json.dumps(self.kwargs))  # (a deep copy)
            for key, value in zip(self.grid, values, strict=True):
                if isinstance(value, dict):
                    kwargs.update(json.loads(json.dumps(value)))
                else:
                    kwargs[key] = value
            out.append(kwargs)
        return out

    def digest(self) -> str:
        """Hash of what the oracle's results depend on beside the suite's tasks: policy, kwargs, grid."""
        content = {"policy": self.policy, "kwargs": self.kwargs, "grid": self.grid}
        return hashlib.sha256(json.dumps(content, sort_keys=True).encode()).hexdigest()[:16]


# -- the suite --------------------------------------------------------------------------------------------------


class Suite(StrictModel):
    """A validated suite file (see the module docstring). Fields are in validation order: a field's checks may
    use the fields above it (``transient`` needs the tasks' control steps, ``reference`` the entrants)."""

    version: str  # a change of tasks, episode length, transient or seeds is a new version
    suite: Name  # the suite's name; results merge only within one name and version
    description: Text = ""
    ranked: bool = True  # False: a track whose scores are reported without a ranking (version 1, the ideal track)
    episode_steps: Annotated[int, pydantic.Field(ge=1)]  # control steps per episode
    episodes: Annotated[int, pydantic.Field(ge=1, le=SEED_STRIDE)]  # per task, one vector env batch
    heldout_seed: int
    # s, the physics step of every task's env (the simulator's fidelity: RKMK4 substeps of this length)
    physics_dt: Annotated[float, pydantic.Field(gt=0, le=0.01, allow_inf_nan=False)] = DEFAULT_PHYSICS_DT
    tasks: Annotated[list[TaskSpec], pydantic.Field(min_length=1)]
    transient: Annotated[float, pydantic.Field(allow_inf_nan=False)]  # s: IAE splits into transient and tracking
    entrants: Annotated[list[Entrant], pydantic.Field(min_length=1)]
    reference: Name  # the entrant that normalizes the scores
    oracle: OracleSpec | None = None  # the clairvoyant oracle's unranked row

    _path: str | None = pydantic.PrivateAttr(None)

    @property
    def name(self) -> str:
        """The suite's name (key ``suite`` of the file)."""
        return self.suite

    @property
    def path(self) -> str | None:
        """The file the suite was read from, as given."""
        return self._path

    @property
    def directory(self) -> Path | None:
        """The suite file's directory: relative ``kwargs_file`` paths start here."""
        return None if self._path is None else Path(self._path).parent

    @pydantic.field_validator("version", mode="before")
    @classmethod
    def _quoted(cls, version: Any) -> Any:
        if not isinstance(version, str) or not version.strip():
            raise _problem('must be a non-empty string (quote it: version: "1")')
        return version

    @pydantic.field_validator("heldout_seed")
    @classmethod
    def _held_out_seed(cls, seed: int) -> int:
        problem = _held_out(seed)
        if problem is not None:
            raise _problem(problem)
        return seed

    @pydantic.field_validator("tasks")
    @classmethod
    def _number_tasks(cls, tasks: list[TaskSpec], info: pydantic.ValidationInfo) -> list[TaskSpec]:
        _unique([t.name for t in tasks], "task")
        for k, t in enumerate(tasks):
            t._index = k
        physics_dt = info.data.get("physics_dt", DEFAULT_PHYSICS_DT)
        for t in tasks:
            try:
                check_options(**{**default_options(), **t.env, "physics_dt": physics_dt})
            except ValueError as err:
                raise _problem(f"task {t.name!r} with the suite's physics_dt {physics_dt:g} s: {err}") from None
        if "episode_steps" in info.data:
            for t in tasks:
                length = info.data["episode_steps"] * t.control_dt
                for key, (low, high) in get_task(t.task).event_windows.items():
                    if not high < length:
                        raise _problem(
                            f"task {t.name!r}: {key} [{low:g}, {high:g}] s must lie within the episode, "
                            f"[0, {length:g}) s (episode_steps x control_dt)"
                        )
        return tasks

    @pydantic.field_validator("transient")
    @classmethod
    def _within_episodes(cls, transient: float, info: pydantic.ValidationInfo) -> float:
        if "episode_steps" not in info.data or "tasks" not in info.data:
            return float(transient)  # the fields it depends on are invalid (and reported)
        for t in info.data["tasks"]:
            length = info.data["episode_steps"] * t.control_dt
            if not 0.0 < transient < length:
                raise _problem(f"must lie in (0, {length:g}) s (episode_steps x control_dt of task {t.name!r})")
        return float(transient)

    @pydantic.field_validator("entrants")
    @classmethod
    def _unique_entrants(cls, entrants: list[Entrant]) -> list[Entrant]:
        _unique([e.name for e in entrants], "entrant")
        return entrants

    @pydantic.field_validator("reference")
    @classmethod
    def _an_entrant(cls, reference: str, info: pydantic.ValidationInfo) -> str:
        if "entrants" not in info.data:
            return reference  # the entrants are invalid (and reported)
        by_name = {e.name: e for e in info.data["entrants"]}
        if reference not in by_name:
            raise _problem(f"{reference!r} is not an entrant; entrants: {', '.join(by_name)}")
        if by_name[reference].privileged or by_name[reference].kwargs_file is not None:
            raise _problem(f"{reference!r} must be a non-privileged entrant without kwargs_file")
        return reference

    @pydantic.field_validator("oracle")
    @classmethod
    def _not_an_entrant(cls, oracle: OracleSpec | None, info: pydantic.ValidationInfo) -> OracleSpec | None:
        if oracle is not None and oracle.name in {e.name for e in info.data.get("entrants", [])}:
            raise _problem(f"name {oracle.name!r} is an entrant's; the oracle's row needs a name of its own")
        return oracle

    def entrant(self, name: str) -> Entrant:
        """The entrant called ``name``; else a :data:`LeaderboardError` naming it and listing the suite's
        entrants."""
        for e in self.entrants:
            if e.name == name:
                return e
        names = ", ".join(e.name for e in self.entrants)
        raise LeaderboardError(f"{name!r} is not an entrant of suite {self.name!r}; entrants: {names}")

    def task_seed(self, task: TaskSpec) -> int:
        """The ``reset(seed=...)`` of a task's batch: env ``i`` gets this plus ``i``."""
        return self.heldout_seed + SEED_STRIDE * task.index

    def digest(self) -> str:
        """Hash of what makes results comparable: the resolved tasks (``repr`` of each ``Task``, so a preset
        edited in code counts), their env kwargs, the episode length, transient and seeds, and the physics step when
        it is not :data:`DEFAULT_PHYSICS_DT`."""
        content: dict[str, Any] = {
            "episode_steps": self.episode_steps,
            "transient": self.transient,
            "heldout_seed": self.heldout_seed,
            "seed_stride": SEED_STRIDE,
            "tasks": [[t.name, t.index, repr(get_task(t.task)), t.env] for t in self.tasks],
        }
        if self.physics_dt != DEFAULT_PHYSICS_DT:
            content["physics_dt"] = self.physics_dt
        text = json.dumps(content, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def parse_suite(data: Any, path: str | Path | None = None) -> Suite:
    """Validate a suite mapping (as loaded from YAML); every problem raises :data:`LeaderboardError`."""
    if not isinstance(data, dict):  # (not a suite file at all: no need to quote its content back)
        got = "an empty file" if data is None else f"a YAML {type(data).__name__}"
        raise LeaderboardError(
            f"suite {path}: expected a mapping of the suite's keys ({', '.join(Suite.model_fields)}), got {got}"
        )
    suite = validate(Suite, data, f"suite {path}" if path is not None else "suite")
    suite._path = str(path) if path is not None else None
    return suite


def load_suite(path: str | Path = DEFAULT_SUITE) -> Suite:
    """Read and validate a suite file (:data:`LeaderboardError`, a ValueError, on any problem). A name without a
    file of that name, such as ``v1``, is a suite of the package (:data:`SUITES`)."""
    packaged = SUITES / f"{path}.yaml"
    if not Path(path).exists() and Path(path).name == str(path) and packaged.exists():
        path = packaged
    return parse_suite(load_yaml(path, "suite file"), path)
