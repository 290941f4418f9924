"""The benchmark leaderboard: evaluate controllers and trained policies on the held-out task suite.

Usage::

    python -m quad_env.leaderboard                                   # every entrant of the suite, every task
    python -m quad_env.leaderboard --controller geometric pd_paper   # some of the suite's entrants
    python -m quad_env.leaderboard --model runs/ppo/0                # a trained model (run dir or .zip)
    python -m quad_env.leaderboard --policy mypkg.ctrl:MyController  # any class with from_env, or factory(env)
    python -m quad_env.leaderboard --tasks nominal pitch90 --episodes 8 --out /tmp/lb   # a reduced run

Options: ``--suite FILE`` (default: ``configs/leaderboard.yaml`` of the repository), ``--controller NAME ...``,
``--model PATH ...``, ``--policy module:callable ...``, ``--tasks NAME ...``, ``--episodes N``, ``--out DIR``
(default ``results/leaderboard``). Without ``--controller``, ``--model`` or ``--policy`` every entrant of the suite
is evaluated; with any of them, only those (plus the reference entrant when ``--out`` has no result for it).

Suite file (YAML; :func:`load_suite` validates it, unknown keys anywhere are errors): ``version`` (string),
``suite`` (name), ``description``, ``episode_steps``, ``episodes``, ``transient`` (s), ``heldout_seed``,
``reference`` (the entrant that normalizes scores), ``tasks`` (``name``, ``task``: what
:func:`quad_env.tasks.get_task` takes, optional ``env``: env keyword arguments, ``description``) and ``entrants``
(``name``, ``policy``: ``"module:attr"``, ``kwargs``, optional ``kwargs_file``, ``privileged``, ``description``).
Entrants are named by strings and imported only when the CLI runs, so ``quad_env`` never imports ``baselines`` or
``train``. A ``policy`` is a class with ``from_env(env, **kwargs)`` (the ``baselines`` controllers) or a factory
``f(env, **kwargs)`` returning a policy (anything :func:`quad_env.evaluation.rollout` runs). A ``kwargs_file`` (a YAML
mapping laid over ``kwargs``; relative paths are relative to the repository root) that does not exist makes the
CLI skip that entrant with a note. A trained model is a run directory holding ``policy.json`` with
``{"loader": "module:attr"}``, or a ``.zip`` in it or in its ``checkpoints/``; the CLI calls ``loader(path, env)``
with the path given (the run directory or the ``.zip``) for the policy
(optional keys: ``"name"``, the entrant's name, default the directory's name; ``"privileged": true`` for a model
trained on privileged observations).

Seeds: task ``k`` (0-based, in suite order) is reset with ``heldout_seed + 1000 k``, so env ``i`` of its batch gets
``heldout_seed + 1000 k + i``; held-out seeds are ``>= 10,000,000`` (:data:`HELDOUT_MIN`), disjoint from the
tuning, training and validation seeds (all below 1,000,000).

Per entrant and task: one :class:`~quad_env.vector_env.QuadSO3TrackVectorEnv` with ``num_envs = episodes``,
:func:`~quad_env.evaluation.rollout`, :func:`~quad_env.evaluation.episode_metrics` and
:func:`~quad_env.evaluation.aggregate`. Score per task: ``IQM IAE (entrant) / IQM IAE (reference)`` (lower is
better, 1 = the reference); overall score: the geometric mean over the tasks. Non-privileged entrants are ranked
by the overall score; privileged ones (env built with ``privileged=True``) are shown apart, never ranked.

Outputs in ``--out``: ``results.json`` (everything, see :func:`evaluate`), ``leaderboard.md`` and a self-contained
``leaderboard.html`` (tables and plots as inline PNGs), all written atomically. An existing ``results.json`` is
merged: entrants not evaluated now are kept, re-evaluated ones replaced, provided suite name, version, task digest
and run settings (episodes, steps, transient, seeds, task subset) are the same; otherwise the CLI refuses.
"""

from __future__ import annotations

import argparse
import base64
import datetime
import hashlib
import html
import importlib
import importlib.metadata
import inspect
import io
import json
import math
import os
import platform
import shlex
import sys
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

import quad_env
from quad_env.core import TrackingCore
from quad_env.env import make_core
from quad_env.evaluation import METRICS, aggregate, episode_metrics, rollout
from quad_env.files import write_atomic_many
from quad_env.tasks import get_task
from quad_env.vector_env import QuadSO3TrackVectorEnv

__all__ = [
    "DEFAULT_SUITE",
    "DEFAULT_OUT",
    "HELDOUT_MIN",
    "SEED_STRIDE",
    "LeaderboardError",
    "TaskSpec",
    "Entrant",
    "Suite",
    "load_suite",
    "parse_suite",
    "model_entrant",
    "resolve",
    "evaluate",
    "compute_scores",
    "render_markdown",
    "render_html",
    "write_outputs",
    "main",
]

REPO_ROOT = Path(quad_env.__file__).resolve().parents[1]
"""The repository root: relative ``kwargs_file`` paths start here."""

DEFAULT_SUITE = REPO_ROOT / "configs" / "leaderboard.yaml"
DEFAULT_OUT = Path("results") / "leaderboard"

HELDOUT_MIN = 10_000_000
"""Seeds at or above this are held out for the leaderboard. Tuning 0-99,999, training 100,000-899,999 and
validation 900,000-999,999 all lie below 1,000,000."""

SEED_STRIDE = 1000
"""Task ``k`` uses seeds ``heldout_seed + SEED_STRIDE k + i``, ``i < episodes <= SEED_STRIDE``."""

RESULTS_FORMAT = 1
"""Layout version of results.json (not the suite's version)."""

_RESULTS, _MARKDOWN, _HTML = "results.json", "leaderboard.md", "leaderboard.html"

_SUITE_KEYS = {
    "version": True,
    "suite": True,
    "description": False,
    "episode_steps": True,
    "episodes": True,
    "transient": True,
    "heldout_seed": True,
    "reference": True,
    "tasks": True,
    "entrants": True,
}  # key -> required
_TASK_KEYS = {"name": True, "task": True, "env": False, "description": False}
_ENTRANT_KEYS = {
    "name": True,
    "policy": True,
    "kwargs": False,
    "kwargs_file": False,
    "privileged": False,
    "description": False,
}
_RESERVED_ENV_KEYS = ("num_envs", "task", "privileged", "max_episode_steps")  # set by the leaderboard itself


class LeaderboardError(ValueError):
    """A problem with the suite, the command line or the output directory, reported without a traceback."""


# -- suite ----------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TaskSpec:
    """One task of the suite: ``task`` as written (preset name or mapping for ``get_task``) and env kwargs."""

    name: str
    task: str | dict[str, Any]
    env: dict[str, Any]
    index: int  # position in the suite file (fixes the seeds)
    description: str = ""


@dataclass(frozen=True)
class Entrant:
    """A controller or model to evaluate. ``policy`` is ``"module:attr"`` (for a model: its loader)."""

    name: str
    policy: str
    kwargs: dict[str, Any] = field(default_factory=dict)
    kwargs_file: str | None = None
    privileged: bool = False
    description: str = ""
    source: str = "suite"  # "suite", "policy" (--policy) or "model" (--model)
    model: str | None = None  # --model: the path given (run dir or .zip), passed to the loader
    run_dir: str | None = None  # --model: the run directory (holds policy.json)


@dataclass(frozen=True)
class Suite:
    """A validated suite file (see the module docstring)."""

    version: str
    name: str
    description: str
    episode_steps: int
    episodes: int
    transient: float  # s
    heldout_seed: int
    reference: str
    tasks: tuple[TaskSpec, ...]
    entrants: tuple[Entrant, ...]
    path: str | None = None

    def task_seed(self, task: TaskSpec) -> int:
        """The ``reset(seed=...)`` of a task's batch: env ``i`` gets this plus ``i``."""
        return self.heldout_seed + SEED_STRIDE * task.index

    def digest(self) -> str:
        """Hash of what makes results comparable: the resolved tasks (``repr`` of each ``Task``, so a preset
        edited in code counts), their env kwargs, the episode length, transient and seeds."""
        content = {
            "episode_steps": self.episode_steps,
            "transient": self.transient,
            "heldout_seed": self.heldout_seed,
            "seed_stride": SEED_STRIDE,
            "tasks": [[t.name, t.index, repr(get_task(t.task)), t.env] for t in self.tasks],
        }
        text = json.dumps(content, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


class _StrictLoader(yaml.SafeLoader):
    """yaml.SafeLoader that rejects duplicate keys in a mapping (PyYAML silently keeps the last one)."""


def _construct_mapping(loader: _StrictLoader, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
    seen = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        if key in seen:
            raise yaml.constructor.ConstructorError(
                "while constructing a mapping", node.start_mark, f"found duplicate key {key!r}", key_node.start_mark
            )
        seen.add(key)
    return yaml.SafeLoader.construct_mapping(loader, node, deep=deep)


_StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def _read_yaml(path: Path, what: str) -> Any:
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as err:
        raise LeaderboardError(f"cannot read {what} {path}: {err.strerror or err}") from None
    try:
        return yaml.load(text, Loader=_StrictLoader)  # noqa: S506 (a SafeLoader subclass)
    except yaml.YAMLError as err:
        raise LeaderboardError(f"{what} {path} is not valid YAML: {err}") from None


def _mapping(value: Any, where: str, keys: Mapping[str, bool]) -> dict[str, Any]:
    """A mapping with only ``keys`` (True: required); unknown keys name themselves and the valid ones."""
    if not isinstance(value, Mapping):
        raise LeaderboardError(f"{where} must be a mapping, got {type(value).__name__}")
    for key in value:
        if key not in keys:
            raise LeaderboardError(f"unknown key {where}.{key}; valid keys: {', '.join(keys)}")
    missing = [k for k, required in keys.items() if required and k not in value]
    if missing:
        raise LeaderboardError(f"{where} is missing the key(s) {', '.join(missing)}")
    return dict(value)


def _str(value: Any, where: str) -> str:
    if not isinstance(value, str) or not value.strip():
        raise LeaderboardError(f"{where} must be a non-empty string, got {value!r}")
    return value


def _int(value: Any, where: str, low: int, high: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise LeaderboardError(f"{where} must be an integer, got {value!r}")
    if value < low or (high is not None and value > high):
        bound = f"in [{low}, {high}]" if high is not None else f">= {low}"
        raise LeaderboardError(f"{where} must be {bound}, got {value}")
    return int(value)


def _kwargs(value: Any, where: str) -> dict[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, Mapping) or not all(isinstance(k, str) and k.isidentifier() for k in value):
        raise LeaderboardError(f"{where} must be a mapping of keyword arguments (identifier keys), got {value!r}")
    return dict(value)


def _valid_env_keys() -> tuple[str, ...]:
    params = inspect.signature(TrackingCore.__init__).parameters
    return tuple(p for p in params if p not in ("self", *_RESERVED_ENV_KEYS))


def check_seeds(heldout_seed: int, num_tasks: int, episodes: int) -> None:
    """Raise ValueError unless every seed of the suite lies in the held-out range and tasks do not share seeds."""
    if heldout_seed < HELDOUT_MIN:
        raise LeaderboardError(
            f"heldout_seed {heldout_seed} would give seeds below {HELDOUT_MIN:,}: seeds >= 10,000,000 are held out "
            "for the leaderboard; tuning, training and validation use seeds < 1,000,000"
        )
    if not 1 <= episodes <= SEED_STRIDE:
        raise LeaderboardError(f"episodes must lie in [1, {SEED_STRIDE}] (each task has {SEED_STRIDE} seeds)")
    if num_tasks < 1:
        raise LeaderboardError("a suite needs at least one task")


def parse_suite(data: Any, path: str | Path | None = None) -> Suite:
    """Validate a suite mapping (as loaded from YAML); every problem raises :class:`LeaderboardError`."""
    where = f"suite {path}" if path is not None else "suite"
    top = _mapping(data, "suite", _SUITE_KEYS)
    if not isinstance(top["version"], str) or not top["version"].strip():
        raise LeaderboardError(f'{where}: version must be a non-empty string (quote it: version: "1")')
    name = _str(top["suite"], "suite.suite")
    description = str(top.get("description") or "").strip()
    steps = _int(top["episode_steps"], "suite.episode_steps", 1)
    episodes = _int(top["episodes"], "suite.episodes", 1, SEED_STRIDE)
    transient = top["transient"]
    if isinstance(transient, bool) or not isinstance(transient, int | float) or not math.isfinite(transient):
        raise LeaderboardError(f"suite.transient must be a number of seconds, got {transient!r}")
    seed = _int(top["heldout_seed"], "suite.heldout_seed", 0)
    if not isinstance(top["tasks"], list) or not top["tasks"]:
        raise LeaderboardError("suite.tasks must be a non-empty list")
    if not isinstance(top["entrants"], list) or not top["entrants"]:
        raise LeaderboardError("suite.entrants must be a non-empty list")
    check_seeds(seed, len(top["tasks"]), episodes)

    env_keys = _valid_env_keys()
    tasks: list[TaskSpec] = []
    for k, raw in enumerate(top["tasks"]):
        t = _mapping(raw, f"tasks[{k}]", _TASK_KEYS)
        tname = _str(t["name"], f"tasks[{k}].name")
        if any(tname == other.name for other in tasks):
            raise LeaderboardError(f"duplicate task name {tname!r} in suite.tasks")
        spec = t["task"]
        if not isinstance(spec, str | Mapping):
            raise LeaderboardError(f"task {tname!r}: task must be a preset name or a mapping, got {spec!r}")
        env = _kwargs(t.get("env"), f"task {tname!r}: env")
        for key in env:
            if key not in env_keys:
                raise LeaderboardError(
                    f"unknown key tasks[{k}].env.{key} (task {tname!r}); valid keys: {', '.join(env_keys)}"
                )
        try:
            core = make_core(1, spec if isinstance(spec, str) else dict(spec), **env)
        except (ValueError, TypeError) as err:
            raise LeaderboardError(f"task {tname!r}: {err}") from None
        length = steps * core.control_dt
        if not 0.0 < transient < length:
            raise LeaderboardError(
                f"suite.transient must lie in (0, {length:g}) s (episode_steps x control_dt of task {tname!r}), "
                f"got {transient}"
            )
        spec = spec if isinstance(spec, str) else dict(spec)
        tasks.append(TaskSpec(tname, spec, env, k, str(t.get("description") or "").strip()))

    entrants: list[Entrant] = []
    for j, raw in enumerate(top["entrants"]):
        e = _mapping(raw, f"entrants[{j}]", _ENTRANT_KEYS)
        ename = _str(e["name"], f"entrants[{j}].name")
        if any(ename == other.name for other in entrants):
            raise LeaderboardError(f"duplicate entrant name {ename!r} in suite.entrants")
        policy = _str(e["policy"], f"entrant {ename!r}: policy")
        _split_target(policy, f"entrant {ename!r}")
        kwargs_file = e.get("kwargs_file")
        if kwargs_file is not None:
            kwargs_file = _str(kwargs_file, f"entrant {ename!r}: kwargs_file")
        privileged = e.get("privileged", False)
        if not isinstance(privileged, bool):
            raise LeaderboardError(f"entrant {ename!r}: privileged must be true or false, got {privileged!r}")
        entrants.append(
            Entrant(
                ename,
                policy,
                _kwargs(e.get("kwargs"), f"entrant {ename!r}: kwargs"),
                kwargs_file,
                privileged,
                str(e.get("description") or "").strip(),
            )
        )

    reference = _str(top["reference"], "suite.reference")
    by_name = {e.name: e for e in entrants}
    if reference not in by_name:
        raise LeaderboardError(f"suite.reference {reference!r} is not an entrant; entrants: {', '.join(by_name)}")
    if by_name[reference].privileged or by_name[reference].kwargs_file is not None:
        raise LeaderboardError(f"suite.reference {reference!r} must be a non-privileged entrant without kwargs_file")
    return Suite(
        version=top["version"],
        name=name,
        description=description,
        episode_steps=steps,
        episodes=episodes,
        transient=float(transient),
        heldout_seed=seed,
        reference=reference,
        tasks=tuple(tasks),
        entrants=tuple(entrants),
        path=str(path) if path is not None else None,
    )


def load_suite(path: str | Path = DEFAULT_SUITE) -> Suite:
    """Read and validate a suite file (:class:`LeaderboardError`, a ValueError, on any problem)."""
    path = Path(path)
    return parse_suite(_read_yaml(path, "suite file"), path)


# -- entrants -------------------------------------------------------------------------------------------------------


def _split_target(target: str, who: str) -> tuple[str, str]:
    module, sep, attr = target.partition(":")
    parts = [*module.split("."), *attr.split(".")]
    if not sep or not all(p.isidentifier() for p in parts):
        raise LeaderboardError(f"{who}: expected 'module:attr' (e.g. baselines.geometric:GeometricLee), got {target!r}")
    return module, attr


def resolve(target: str, who: str) -> Any:
    """Import ``"module:attr"`` (attr may be dotted); errors name ``who`` and what the module offers."""
    module_name, attr = _split_target(target, who)
    try:
        module = importlib.import_module(module_name)
    except Exception as err:  # any failure while importing the entrant's module
        raise LeaderboardError(f"{who}: cannot import module {module_name!r} ({type(err).__name__}: {err})") from None
    obj: Any = module
    for part in attr.split("."):
        if not hasattr(obj, part):
            names = sorted(n for n in vars(module) if not n.startswith("_") and callable(vars(module)[n]))
            raise LeaderboardError(
                f"{who}: module {module_name!r} has no attribute {attr!r}; its public callables: "
                f"{', '.join(names) or '(none)'}"
            )
        obj = getattr(obj, part)
    if not callable(obj):
        raise LeaderboardError(f"{who}: {target!r} is not callable (need a class with from_env or a factory)")
    return obj


def model_entrant(path: str | Path) -> Entrant:
    """The entrant for ``--model PATH`` (a run directory, or a ``.zip`` in one or in its ``checkpoints/``), from
    the run's ``policy.json``."""
    given = Path(path)
    if given.is_dir():
        run_dir = given
    elif given.is_file() and given.suffix == ".zip":
        run_dir = next((d for d in given.parents[:2] if (d / "policy.json").is_file()), given.parent)
    elif not given.exists():
        raise LeaderboardError(f"--model {given}: no such file or directory")
    else:
        raise LeaderboardError(f"--model {given}: expected a run directory or a .zip model file")
    meta_path = run_dir / "policy.json"
    if not meta_path.is_file():
        raise LeaderboardError(
            f"--model {given}: {meta_path} not found (a run directory names its loader there: "
            '{"loader": "module:attr"})'
        )
    try:
        meta = json.loads(meta_path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise LeaderboardError(f"--model {given}: cannot read {meta_path}: {err}") from None
    if not isinstance(meta, dict) or not isinstance(meta.get("loader"), str):
        raise LeaderboardError(f'--model {given}: {meta_path} must be a JSON object with "loader": "module:attr"')
    name = meta.get("name", run_dir.resolve().name)
    if not isinstance(name, str) or not name.strip():
        raise LeaderboardError(f'--model {given}: "name" in {meta_path} must be a non-empty string')
    privileged = meta.get("privileged", False)
    if not isinstance(privileged, bool):
        raise LeaderboardError(f'--model {given}: "privileged" in {meta_path} must be true or false')
    _split_target(meta["loader"], f"--model {given} ({meta_path})")
    return Entrant(
        name=name,
        policy=meta["loader"],
        privileged=privileged,
        source="model",
        model=str(given.resolve()),
        run_dir=str(run_dir.resolve()),
    )


def _effective_kwargs(entrant: Entrant) -> dict[str, Any] | None:
    """``kwargs`` with ``kwargs_file`` laid over them; None if the file does not exist (entrant skipped)."""
    if entrant.kwargs_file is None:
        return dict(entrant.kwargs)
    path = Path(entrant.kwargs_file)
    path = path if path.is_absolute() else REPO_ROOT / path
    if not path.exists():
        return None
    extra = _read_yaml(path, f"kwargs_file of entrant {entrant.name!r}")
    return {**entrant.kwargs, **_kwargs(extra, f"kwargs_file {path} of entrant {entrant.name!r}")}


@dataclass
class _Prepared:
    """An entrant ready to run: ``make(env)`` builds its policy for an env."""

    entrant: Entrant
    kwargs: dict[str, Any]
    make: Callable[[QuadSO3TrackVectorEnv], Any]


def _prepare(entrant: Entrant, kwargs: dict[str, Any]) -> _Prepared:
    if entrant.source == "model":
        loader = resolve(entrant.policy, f"model {entrant.model} (loader in policy.json)")
        model = Path(entrant.model or ".")
        return _Prepared(entrant, kwargs, lambda env: loader(model, env))
    obj = resolve(entrant.policy, f"entrant {entrant.name!r}")
    if hasattr(obj, "from_env"):
        return _Prepared(entrant, kwargs, lambda env: obj.from_env(env, **kwargs))
    return _Prepared(entrant, kwargs, lambda env: obj(env, **kwargs))


def _make_env(suite: Suite, task: TaskSpec, entrant: Entrant, episodes: int) -> QuadSO3TrackVectorEnv:
    return QuadSO3TrackVectorEnv(
        num_envs=episodes,
        task=task.task,
        max_episode_steps=suite.episode_steps,
        privileged=entrant.privileged,
        **task.env,
    )


# -- evaluation -----------------------------------------------------------------------------------------------------


def _now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


def machine_info() -> dict[str, Any]:
    """Where the numbers were produced: platform, CPU count, load, library versions."""
    info: dict[str, Any] = {
        "platform": platform.platform(),
        "machine": platform.machine(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
    }
    if hasattr(os, "getloadavg"):
        info["load_average"] = [round(x, 2) for x in os.getloadavg()]
    for dist in ("quad-env", "numpy", "scipy", "gymnasium", "numba"):
        try:
            info[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            pass
    return info


def _jsonable(x: Any) -> Any:
    """Plain JSON types; non-finite floats become None (results.json is strict JSON)."""
    if isinstance(x, Mapping):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, bool | np.bool_):
        return bool(x)
    if isinstance(x, int | np.integer):
        return int(x)
    if isinstance(x, float | np.floating):
        return float(x) if math.isfinite(x) else None
    return x


def evaluate_pair(suite: Suite, task: TaskSpec, prepared: _Prepared, episodes: int) -> dict[str, Any]:
    """Run one entrant on one task: aggregates, per-episode metrics, the mean error function over time."""
    start = time.perf_counter()
    env = _make_env(suite, task, prepared.entrant, episodes)
    try:
        policy = prepared.make(env)
        seed = suite.task_seed(task)
        r = rollout(env, policy, seed=seed)
    finally:
        env.close()
    metrics = episode_metrics(r, transient=suite.transient)
    # The curve uses episode_metrics' convention: e = 2 (its maximum) after an episode has failed.
    e = np.where(r.alive, r.error_function, 2.0)
    curve = [float(f"{v:.6g}") for v in np.mean(e, axis=1)]
    return {
        "seed": seed,
        "dt": r.dt,
        "aggregate": aggregate(metrics),
        "episodes": {name: metrics[name].tolist() for name in METRICS},
        "mean_error": curve,
        "wall_time_s": round(time.perf_counter() - start, 3),
    }


def run_settings(suite: Suite, tasks: Sequence[TaskSpec], episodes: int) -> dict[str, Any]:
    """What a run's numbers depend on besides the suite's tasks; results merge only with equal settings."""
    return {
        "episodes": episodes,
        "episode_steps": suite.episode_steps,
        "transient": suite.transient,
        "heldout_seed": suite.heldout_seed,
        "seed_stride": SEED_STRIDE,
        "tasks": [t.name for t in tasks],
        "reduced": episodes != suite.episodes or len(tasks) != len(suite.tasks),
    }


class _Progress:
    """tqdm over (entrant, task) pairs when importable, else one printed line per pair."""

    def __init__(self, total: int):
        self.total, self.done = total, 0
        try:
            from tqdm import tqdm
        except ImportError:
            self.bar = None
        else:
            self.bar = tqdm(total=total, desc="leaderboard", unit="pair", dynamic_ncols=True)

    def note(self, text: str) -> None:
        """Print to stderr without breaking the bar."""
        if self.bar is not None:
            self.bar.write(text, file=sys.stderr)
        else:
            print(text, file=sys.stderr, flush=True)

    def start(self, entrant: str, task: str) -> None:
        if self.bar is not None:
            self.bar.set_postfix_str(f"{entrant} / {task}")

    def step(self, entrant: str, task: str, result: dict[str, Any] | None, n: int = 1) -> None:
        self.done += n
        if self.bar is not None:
            self.bar.update(n)
        elif result is not None:
            agg = result["aggregate"]
            print(
                f"[{self.done}/{self.total}] {entrant} / {task}: IQM IAE {agg['iae_iqm']:.4g} s, failures "
                f"{agg['failure_rate']:.0%} ({result['wall_time_s']:.1f} s)",
                flush=True,
            )

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _header(suite: Suite, settings: dict[str, Any], tasks: Sequence[TaskSpec]) -> dict[str, Any]:
    return {
        "format": RESULTS_FORMAT,
        "suite": {
            "name": suite.name,
            "version": suite.version,
            "digest": suite.digest(),
            "description": suite.description,
            "file": suite.path,
        },
        "settings": settings,
        "reference": suite.reference,
        "tasks": [
            {
                "name": t.name,
                "task": t.task,
                "env": t.env,
                "index": t.index,
                "seed": suite.task_seed(t),
                "description": t.description,
            }
            for t in tasks
        ],
    }


def read_results(out_dir: Path) -> dict[str, Any] | None:
    """The results.json in ``out_dir``, or None if there is none."""
    path = out_dir / _RESULTS
    if not path.exists():
        return None
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise LeaderboardError(f"cannot read the existing {path}: {err}; remove it or use another --out") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("entrants"), dict):
        raise LeaderboardError(f"the existing {path} is not a leaderboard results file; use another --out")
    return doc


def check_mergeable(existing: Mapping[str, Any], header: Mapping[str, Any], path: Path) -> None:
    """Refuse (LeaderboardError) to merge into results of another suite, version, task digest or settings."""
    hint = "results are only merged within one suite version and identical run settings; use another --out"
    if existing.get("format") != RESULTS_FORMAT:
        raise LeaderboardError(f"{path} has results format {existing.get('format')!r}, not {RESULTS_FORMAT}; {hint}")
    old, new = existing.get("suite", {}), header["suite"]
    if old.get("name") != new["name"]:
        raise LeaderboardError(f"{path} holds suite {old.get('name')!r}, this run is suite {new['name']!r}; {hint}")
    if old.get("version") != new["version"]:
        raise LeaderboardError(
            f"{path} holds suite {new['name']!r} version {old.get('version')!r}, this run is version "
            f"{new['version']!r}; {hint}"
        )
    if old.get("digest") != new["digest"]:
        raise LeaderboardError(
            f"the tasks of suite {new['name']!r} version {new['version']!r} changed since {path} was written "
            f"(digest {old.get('digest')} -> {new['digest']}): give the changed suite a new version; {hint}"
        )
    old_s, new_s = existing.get("settings", {}), header["settings"]
    diff = [k for k in sorted(set(old_s) | set(new_s)) if old_s.get(k) != new_s.get(k)]
    if diff:
        changes = "; ".join(f"{k}: {old_s.get(k)!r} there, {new_s.get(k)!r} now" for k in diff)
        raise LeaderboardError(f"{path} was produced with other run settings ({changes}); {hint}")


def evaluate(
    suite: Suite,
    entrants: Sequence[Entrant],
    tasks: Sequence[TaskSpec] | None = None,
    episodes: int | None = None,
    existing: Mapping[str, Any] | None = None,
    command: str = "",
    note: Callable[[str], None] = print,
) -> tuple[dict[str, Any], list[str]]:
    """Evaluate ``entrants`` on ``tasks`` (default: all) and merge into ``existing`` results (already checked
    with :func:`check_mergeable`). Returns the results document and the names of entrants that raised.

    Document: ``format``, ``suite`` (name, version, digest, description, file), ``settings``, ``reference``,
    ``tasks`` (spec and seed of each), ``machine`` (of the latest run), ``runs`` (command, start, end, wall time,
    machine, evaluated entrants, per run), ``entrants`` (per name: policy, kwargs, kwargs_file, privileged,
    source, timestamps, wall time, run index, and per task: ``seed``, ``dt``, ``aggregate`` (of
    :func:`quad_env.evaluation.aggregate`), ``episodes`` (per-episode lists of every metric in
    :data:`quad_env.evaluation.METRICS`), ``mean_error`` (error function per step, mean over episodes) and
    ``wall_time_s``), ``scores`` and ``ranking`` (:func:`compute_scores`).
    """
    tasks = list(suite.tasks if tasks is None else tasks)
    episodes = suite.episodes if episodes is None else episodes
    check_seeds(suite.heldout_seed, len(tasks), episodes)
    settings = run_settings(suite, tasks, episodes)
    doc = _header(suite, settings, tasks)
    old_entrants = dict(existing["entrants"]) if existing else {}
    runs = list(existing.get("runs", [])) if existing else []
    run_index = len(runs)
    started, t0 = _now(), time.perf_counter()

    prepared = []
    for entrant in entrants:
        kwargs = _effective_kwargs(entrant)
        if kwargs is None:
            note(f"note: skipping entrant {entrant.name!r}: its kwargs_file {entrant.kwargs_file} does not exist yet")
            continue
        prepared.append(_prepare(entrant, kwargs))
    # Build every policy once before any rollout, so a bad kwarg or model fails in seconds, not after an hour.
    for p in prepared:
        env = _make_env(suite, tasks[0], p.entrant, 1)
        try:
            p.make(env)
        except Exception as err:  # the entrant's own code
            what = f"model {p.entrant.model}" if p.entrant.source == "model" else f"entrant {p.entrant.name!r}"
            raise LeaderboardError(f"{what}: building the policy failed: {type(err).__name__}: {err}") from None
        finally:
            env.close()

    new_entrants: dict[str, Any] = {}
    errors: list[str] = []
    progress = _Progress(len(prepared) * len(tasks))
    try:
        for p in prepared:
            e = p.entrant
            record: dict[str, Any] = {
                "policy": e.policy,
                "kwargs": p.kwargs,
                "kwargs_file": e.kwargs_file,
                "privileged": e.privileged,
                "source": e.source,
                "model": e.model,
                "description": e.description,
                "run": run_index,
                "started": _now(),
                "tasks": {},
            }
            start = time.perf_counter()
            for i, task in enumerate(tasks):
                progress.start(e.name, task.name)
                try:
                    result = evaluate_pair(suite, task, p, episodes)
                except Exception as err:  # the entrant's code failed mid-run: keep the others
                    progress.note(f"error: entrant {e.name!r} on task {task.name!r}: {type(err).__name__}: {err}")
                    progress.step(e.name, task.name, None, len(tasks) - i)
                    errors.append(e.name)
                    break
                record["tasks"][task.name] = result
                progress.step(e.name, task.name, result)
            else:
                record["finished"] = _now()
                record["wall_time_s"] = round(time.perf_counter() - start, 3)
                new_entrants[e.name] = record
    finally:
        progress.close()

    merged = {name: rec for name, rec in old_entrants.items() if name not in new_entrants}
    merged.update(new_entrants)
    machine = machine_info()
    runs.append(
        {
            "command": command,
            "started": started,
            "finished": _now(),
            "wall_time_s": round(time.perf_counter() - t0, 3),
            "machine": machine,
            "evaluated": list(new_entrants),
            "errors": errors,
        }
    )
    doc.update(machine=machine, runs=runs, entrants=merged)
    doc.update(compute_scores(doc))
    doc["written"] = _now()
    return _jsonable(doc), errors


# -- scores and tables ----------------------------------------------------------------------------------------------


def compute_scores(doc: Mapping[str, Any]) -> dict[str, Any]:
    """``{"scores": {name: {"overall", "tasks": {task: score}}}, "ranking": [names]}`` from stored aggregates.

    Score = IQM IAE / IQM IAE of the reference per task, overall = geometric mean over the run's tasks (None where
    the reference or the entrant lacks a task). Ranking: non-privileged entrants by overall score."""
    tasks = [t["name"] for t in doc["tasks"]]
    ref = doc["entrants"].get(doc["reference"])
    scores: dict[str, Any] = {}
    for name, rec in doc["entrants"].items():
        per: dict[str, float | None] = {}
        for t in tasks:
            mine, theirs = rec["tasks"].get(t), ref["tasks"].get(t) if ref else None
            if mine is None or theirs is None or not theirs["aggregate"]["iae_iqm"] > 0:
                per[t] = None
            else:
                per[t] = mine["aggregate"]["iae_iqm"] / theirs["aggregate"]["iae_iqm"]
        values = list(per.values())
        overall = None
        if values and all(v is not None for v in values):
            overall = float(np.exp(np.mean(np.log(np.maximum(values, 1e-300)))))
        scores[name] = {"overall": overall, "tasks": per}
    ranked = [n for n, rec in doc["entrants"].items() if not rec.get("privileged")]
    ranked.sort(key=lambda n: (scores[n]["overall"] is None, scores[n]["overall"] or 0.0, n))
    return {"scores": scores, "ranking": ranked}


def _g(x: float | None, digits: int = 3) -> str:
    return "—" if x is None else f"{x:.{digits}g}"


def _privileged_names(doc: Mapping[str, Any]) -> list[str]:
    names = [n for n, rec in doc["entrants"].items() if rec.get("privileged")]
    return sorted(names, key=lambda n: (doc["scores"][n]["overall"] is None, doc["scores"][n]["overall"] or 0.0, n))


def _iae_cell(agg: Mapping[str, Any]) -> str:
    lo, hi = agg["iae_iqm_ci"]
    cell = f"{_g(agg['iae_iqm'])} [{_g(lo)}, {_g(hi)}]"
    return cell + (f" ✗{agg['failure_rate']:.0%}" if agg["failure_rate"] > 0 else "")


def _failure_rate(rec: Mapping[str, Any], tasks: Sequence[str]) -> float:
    return float(np.mean([rec["tasks"][t]["aggregate"]["failure_rate"] for t in tasks]))


def _tables(doc: Mapping[str, Any]) -> list[tuple[str, str, list[str], list[list[str]]]]:
    """(title, explanation, header, rows) of every table, shared by the Markdown and HTML renderers."""
    tasks = [t["name"] for t in doc["tasks"]]
    ents, scores, ref = doc["entrants"], doc["scores"], doc["reference"]
    n_ep = doc["settings"]["episodes"]

    def main_rows(names: Sequence[str], ranked: bool) -> list[list[str]]:
        rows = []
        for i, n in enumerate(names):
            rec = ents[n]
            cells = [_iae_cell(rec["tasks"][t]["aggregate"]) for t in tasks]
            row = [n, _g(scores[n]["overall"]), *cells, f"{_failure_rate(rec, tasks):.1%}"]
            rows.append([str(i + 1), *row] if ranked else row)
        return rows

    task_head = [f"{t} IQM IAE [95% CI]" for t in tasks]
    explain_main = (
        f"Overall score: geometric mean over the {len(tasks)} tasks of IQM IAE / IQM IAE of `{ref}` (lower is "
        f"better; 1 = `{ref}`). Per task: interquartile mean of the IAE of the error function (eq 70, s) over "
        f"{n_ep} episodes, [95% bootstrap CI]; ✗: share of episodes that failed (terminated), counted with e = 2 "
        "after the failure. Failure rate: over all episodes."
    )
    out = [
        (
            "Ranking",
            explain_main,
            ["rank", "entrant", "overall score", *task_head, "failure rate"],
            main_rows(doc["ranking"], ranked=True),
        ),
        (
            "Scores per task",
            f"IQM IAE relative to `{ref}` (lower is better).",
            ["entrant", "overall", *tasks],
            [[n, _g(scores[n]["overall"]), *(_g(scores[n]["tasks"][t]) for t in tasks)] for n in doc["ranking"]],
        ),
        (
            "Transient and tracking",
            f"IQM of the IAE over the first {_g(doc['settings']['transient'])} s (transient) / over the rest of the "
            "episode (tracking), s.",
            ["entrant", *tasks],
            [
                [
                    n,
                    *(
                        f"{_g(ents[n]['tasks'][t]['aggregate']['iae_transient_iqm'])} / "
                        f"{_g(ents[n]['tasks'][t]['aggregate']['iae_tracking_iqm'])}"
                        for t in tasks
                    ),
                ]
                for n in [*doc["ranking"], *_privileged_names(doc)]
            ],
        ),
    ]
    privileged = _privileged_names(doc)
    if privileged:
        out.append(
            (
                "Privileged entrants (not ranked)",
                "These observe the plant's true inertia (privileged=True); scored like the others, never ranked.",
                ["entrant", "overall score", *task_head, "failure rate"],
                main_rows(privileged, ranked=False),
            )
        )
    return out


def _footnote(doc: Mapping[str, Any]) -> list[str]:
    s, st, run = doc["suite"], doc["settings"], doc["runs"][-1]
    per_task = ", ".join(f"{t['name']}: {t['seed']}" for t in doc["tasks"])
    seeds = (
        f"task k (0-based in suite order) resets with seed {st['heldout_seed']} + {st['seed_stride']} k, env i "
        f"with that + i ({per_task})"
    )
    m = doc["machine"]
    lines = [
        f"Suite `{s['name']}` version {s['version']} (task digest {s['digest']}, file {s['file']}).",
        f"{st['episodes']} episodes of {st['episode_steps']} steps per task; seeds: {seeds}.",
        f"Command: `{run['command']}`; wall time of this run {run['wall_time_s']:.1f} s "
        f"(finished {run['finished']}); entrants evaluated in this run: {', '.join(run['evaluated']) or 'none'}.",
        f"Machine: {m.get('platform')}, {m.get('cpu_count')} CPUs, load average {m.get('load_average')}, "
        f"Python {m.get('python')}, numpy {m.get('numpy')}, quad-env {m.get('quad-env')}.",
    ]
    if st["reduced"]:
        lines.insert(0, _reduced_note(doc))
    return lines


def _reduced_note(doc: Mapping[str, Any]) -> str:
    st = doc["settings"]
    return (
        f"Reduced run (tasks: {', '.join(st['tasks'])}; {st['episodes']} episodes per task): not the full "
        "leaderboard, and never merged with it."
    )


def _markdown_table(header: Sequence[str], rows: Iterable[Sequence[str]]) -> list[str]:
    align = ["---:" if h in ("rank", "overall score", "overall", "failure rate") else "---" for h in header]
    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join(align) + " |"]
    return lines + ["| " + " | ".join(c.replace("|", "\\|") for c in row) + " |" for row in rows]


def render_markdown(doc: Mapping[str, Any]) -> str:
    """leaderboard.md: the tables, then a footnote with suite version, seeds, command and wall time."""
    s = doc["suite"]
    lines = [f"# Leaderboard: {s['name']}, version {s['version']}", ""]
    if s.get("description"):
        lines += [s["description"], ""]
    if doc["settings"]["reduced"]:
        lines += [f"> **{_reduced_note(doc)}**", ""]
    for title, explain, header, rows in _tables(doc):
        lines += [f"## {title}", "", explain, "", *_markdown_table(header, rows), ""]
    lines += ["---", ""] + [f"{i + 1}. {line}" for i, line in enumerate(_footnote(doc))]
    return "\n".join(lines) + "\n"


def _png(fig: Any) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=80)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _plots(doc: Mapping[str, Any]) -> list[tuple[str, str]]:
    """(caption, base64 PNG): mean error function over time per task (log y), IQM IAE bars with CI whiskers."""
    from matplotlib import colormaps
    from matplotlib.figure import Figure  # no pyplot: no global backend state

    tasks = [t["name"] for t in doc["tasks"]]
    names = [*doc["ranking"], *_privileged_names(doc)]
    if not names:
        return []
    cmap = colormaps["tab10" if len(names) <= 10 else "tab20"]
    colors = {n: cmap(i % cmap.N) for i, n in enumerate(names)}
    ents = doc["entrants"]
    cols = min(3, len(tasks))
    rows = math.ceil(len(tasks) / cols)

    fig = Figure(figsize=(4.4 * cols, 3.0 * rows + 0.8), layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False).ravel()
    for ax, t in zip(axes, tasks, strict=False):
        for n in names:
            res = ents[n]["tasks"][t]
            curve = np.maximum(np.asarray(res["mean_error"], dtype=float), 1e-12)
            time_s = res["dt"] * np.arange(1, len(curve) + 1)
            style = "--" if ents[n].get("privileged") else "-"
            ax.semilogy(time_s, curve, style, color=colors[n], lw=1.2, label=n)
        ax.set_title(t, fontsize=10)
        ax.set_xlabel("t (s)", fontsize=8)
        ax.set_ylabel("mean e(R_d, R)", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(True, which="major", alpha=0.3)
    for ax in axes[len(tasks) :]:
        ax.set_axis_off()
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=min(len(names), 6), fontsize=8)
    curves = _png(fig)

    fig = Figure(figsize=(4.4 * cols, 3.4 * rows), layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False).ravel()
    x = np.arange(len(names))
    for ax, t in zip(axes, tasks, strict=False):
        aggs = [ents[n]["tasks"][t]["aggregate"] for n in names]
        iqm = np.array([a["iae_iqm"] for a in aggs])
        lo = np.array([a["iae_iqm_ci"][0] for a in aggs])
        hi = np.array([a["iae_iqm_ci"][1] for a in aggs])
        err = np.vstack([np.maximum(iqm - lo, 0.0), np.maximum(hi - iqm, 0.0)])
        hatch = ["//" if ents[n].get("privileged") else "" for n in names]
        ax.bar(x, iqm, color=[colors[n] for n in names], yerr=err, capsize=3, ecolor="black", log=True, hatch=hatch)
        ax.set_xticks(x, names, rotation=60, ha="right", fontsize=7)
        ax.set_title(t, fontsize=10)
        ax.set_ylabel("IQM IAE (s)", fontsize=8)
        ax.tick_params(axis="y", labelsize=7)
        ax.grid(True, axis="y", alpha=0.3)
    for ax in axes[len(tasks) :]:
        ax.set_axis_off()
    bars = _png(fig)
    return [
        (
            "Error function over time: mean over episodes (a failed episode counts e = 2 after its end); dashed: "
            "privileged.",
            curves,
        ),
        ("IQM IAE per task with 95% bootstrap CI whiskers (log scale); hatched: privileged.", bars),
    ]


_CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; margin: 2em auto; max-width: 1500px;
       padding: 0 1em; color: #222; }
h1 { font-size: 1.6em; } h2 { font-size: 1.2em; margin-top: 1.8em; }
table { border-collapse: collapse; font-size: 0.85em; margin: 0.5em 0 1em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.5em; text-align: right; white-space: nowrap; }
th { background: #f0f0f0; } td:first-child, th:first-child { text-align: left; }
tr:nth-child(even) td { background: #fafafa; }
.note { background: #fff4d6; border-left: 4px solid #e0a800; padding: 0.5em 1em; }
.explain, footer { color: #555; font-size: 0.9em; } .scroll { overflow-x: auto; }
img { max-width: 100%; } code { background: #f3f3f3; padding: 0 0.2em; }
"""


def render_html(doc: Mapping[str, Any]) -> str:
    """leaderboard.html: self-contained (inline CSS, plots as base64 PNG)."""
    s = doc["suite"]
    esc = html.escape
    title = f"Leaderboard: {s['name']}, version {s['version']}"
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{esc(title)}</title><style>{_CSS}</style></head><body>",
        f"<h1>{esc(title)}</h1>",
    ]
    if s.get("description"):
        parts.append(f"<p>{esc(s['description'])}</p>")
    if doc["settings"]["reduced"]:
        parts.append(f'<p class="note">{esc(_reduced_note(doc))}</p>')
    for table_title, explain, header, rows in _tables(doc):
        parts.append(f'<h2>{esc(table_title)}</h2><p class="explain">{esc(explain)}</p>')
        parts.append('<div class="scroll"><table><thead><tr>')
        parts.append("".join(f"<th>{esc(h)}</th>" for h in header) + "</tr></thead><tbody>")
        parts += ["<tr>" + "".join(f"<td>{esc(c)}</td>" for c in row) + "</tr>" for row in rows]
        parts.append("</tbody></table></div>")
    plots = _plots(doc)
    if plots:
        parts.append("<h2>Plots</h2>")
    for caption, png in plots:
        parts.append(f'<figure><img alt="{esc(caption)}" src="data:image/png;base64,{png}">')
        parts.append(f'<figcaption class="explain">{esc(caption)}</figcaption></figure>')
    parts.append("<footer><ol>" + "".join(f"<li>{esc(line)}</li>" for line in _footnote(doc)) + "</ol></footer>")
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"


# -- output ---------------------------------------------------------------------------------------------------------


def write_outputs(out_dir: Path, doc: Mapping[str, Any]) -> list[Path]:
    """Write results.json, leaderboard.md and leaderboard.html into ``out_dir``, atomically and together: all
    three are rendered and staged before any replaces its old version (:func:`quad_env.files.write_atomic_many`),
    so a failure leaves the previous outputs untouched."""
    markdown, page = render_markdown(doc), render_html(doc)
    return write_atomic_many(
        [
            (out_dir / _RESULTS, lambda fh: json.dump(doc, fh, indent=1, allow_nan=False)),
            (out_dir / _MARKDOWN, markdown),
            (out_dir / _HTML, page),
        ]
    )


# -- command line ---------------------------------------------------------------------------------------------------


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m quad_env.leaderboard",
        description="Evaluate controllers and trained models on the held-out benchmark suite; write results.json, "
        "leaderboard.md and leaderboard.html.",
    )
    p.add_argument("--suite", type=Path, default=DEFAULT_SUITE, help="suite file (default: %(default)s)")
    p.add_argument(
        "--controller",
        nargs="+",
        action="extend",
        default=[],
        metavar="NAME",
        help="evaluate these entrants of the suite (default: all, unless --model/--policy is given)",
    )
    p.add_argument(
        "--model",
        nargs="+",
        action="extend",
        default=[],
        metavar="RUN_DIR_OR_ZIP",
        help="a trained model: a run directory (or a .zip in one) with policy.json naming its loader",
    )
    p.add_argument(
        "--policy",
        nargs="+",
        action="extend",
        default=[],
        metavar="MODULE:CALLABLE",
        help="an ad-hoc entrant: a class with from_env(env) or a factory callable(env) -> policy",
    )
    p.add_argument(
        "--tasks",
        nargs="+",
        action="extend",
        default=[],
        metavar="NAME",
        help="only these tasks (a reduced run, never merged with the full one)",
    )
    p.add_argument(
        "--episodes",
        type=int,
        default=None,
        metavar="N",
        help="episodes per task (default: the suite's; a different N is a reduced run)",
    )
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output directory (default: %(default)s)")
    return p


def _select(
    parser: argparse.ArgumentParser, suite: Suite, args: argparse.Namespace
) -> tuple[list[Entrant], list[TaskSpec]]:
    by_name = {e.name: e for e in suite.entrants}
    unknown = [n for n in args.controller if n not in by_name]
    if unknown:
        parser.error(f"unknown controller {', '.join(map(repr, unknown))}; the suite's entrants: {', '.join(by_name)}")
    if args.controller or args.model or args.policy:
        entrants = [by_name[n] for n in dict.fromkeys(args.controller)]
    else:
        entrants = list(suite.entrants)
    suite_names = set(by_name)
    for target in dict.fromkeys(args.policy):
        _split_target(target, f"--policy {target}")
        entrants.append(Entrant(name=target, policy=target, source="policy"))
    for path in args.model:
        entrants.append(model_entrant(path))
    clash = [e.name for e in entrants if e.source != "suite" and e.name in suite_names]
    if clash:
        parser.error(
            f"--policy/--model entrant name(s) {', '.join(clash)} clash with the suite's entrants; give the model "
            'another "name" in its policy.json'
        )
    names = [e.name for e in entrants]
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        parser.error(
            f"entrant name(s) given twice: {', '.join(dupes)} (a model's name comes from policy.json's \"name\" or "
            "its directory)"
        )
    task_names = [t.name for t in suite.tasks]
    unknown = [n for n in args.tasks if n not in task_names]
    if unknown:
        parser.error(f"unknown task {', '.join(map(repr, unknown))}; the suite's tasks: {', '.join(task_names)}")
    tasks = [t for t in suite.tasks if not args.tasks or t.name in args.tasks]  # suite order keeps the seeds
    return entrants, tasks


def main(argv: Sequence[str] | None = None) -> int:
    """The CLI (see the module docstring). Returns 0, or 1 if an entrant raised during its rollouts (the others
    are still written); usage and suite errors exit with status 2 and a message."""
    t0 = time.perf_counter()
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = _parser()
    args = parser.parse_args(argv)
    command = shlex.join(["python", "-m", "quad_env.leaderboard", *argv])
    try:
        suite = load_suite(args.suite)
        if args.episodes is not None and not 1 <= args.episodes <= SEED_STRIDE:
            parser.error(f"--episodes must lie in [1, {SEED_STRIDE}], got {args.episodes}")
        entrants, tasks = _select(parser, suite, args)
        episodes = suite.episodes if args.episodes is None else args.episodes
        header = _header(suite, run_settings(suite, tasks, episodes), tasks)
        existing = read_results(args.out)
        if existing is not None:
            check_mergeable(existing, header, args.out / _RESULTS)
        have = set(existing["entrants"]) if existing else set()
        runnable = [e for e in entrants if _effective_kwargs(e) is not None]
        for e in entrants:
            if e not in runnable:
                print(f"note: skipping entrant {e.name!r}: its kwargs_file {e.kwargs_file} does not exist yet")
        if not runnable:
            parser.error("no entrant left to evaluate")
        if suite.reference not in have and all(e.name != suite.reference for e in runnable):
            print(f"note: also evaluating the reference entrant {suite.reference!r} (scores are relative to it)")
            runnable.insert(0, next(e for e in suite.entrants if e.name == suite.reference))
        doc, errors = evaluate(suite, runnable, tasks, episodes, existing, command, note=lambda _: None)
        write_outputs(args.out, doc)
    except LeaderboardError as err:
        parser.error(str(err))
    for title, _, header, rows in _tables(doc):
        if title != "Scores per task" and title != "Transient and tracking":
            print(f"\n{title}:", *_markdown_table(header, rows), sep="\n")
    print(f"\nwrote {args.out / _RESULTS}, {args.out / _MARKDOWN}, {args.out / _HTML}")
    if errors:
        print(f"entrants that failed (not written): {', '.join(errors)}", file=sys.stderr)
    print(f"wall time: {time.perf_counter() - t0:.1f} s")
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())
