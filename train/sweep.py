"""Hyperparameter and seed sweeps of a training config on Ray Tune, with a per-point summary and the best point's
leaderboard evaluation.

Usage::

    python -m train.sweep configs/sweeps/residual.yaml                  # local Ray, all of this machine's CPUs
    python -m train.sweep SWEEP.yaml --num-cpus 2                        # at most 2 CPUs
    python -m train.sweep SWEEP.yaml --address auto                      # join a cluster (``ray start --head``)
    python -m train.sweep SWEEP.yaml --set n_timesteps=737280 --samples 4 --out /tmp/sweep
    python -m train.sweep SWEEP.yaml --leaderboard-tasks nominal gust --leaderboard-episodes 8
    python -m train.sweep SWEEP.yaml --no-leaderboard
    python -m train.sweep SWEEP.yaml --dry-run                           # validate, list the trials, run nothing

Without ``--address`` the sweep starts a Ray instance of its own (never one that ``ray start`` left running on the
machine), dashboard off, and shuts it down at the end; trials run as many at a time as the CPUs allow
(``cpus_per_trial`` each).

The sweep file (every key checked, strict types, errors name the dotted key; relative paths: ``config`` from the
sweep file's directory, ``out`` from the working directory, like a training config's ``output``)::

    name: residual                      # optional; default: the file's stem
    config: ../residual.yaml            # the base training config
    algo: ppo                           # ppo (default), sac or recurrent_ppo
    seeds: [100000, 200000, 300000]     # training seeds (100000-899999); every point runs with each
    search: grid                        # grid (default), random or optuna
    samples: 8                          # random and optuna: how many points
    search_seed: 0                      # random and optuna: the sampler's seed (tuning seeds, 0-99999)
    space:                              # dotted training-config keys, as for --set
      algo.learning_rate: {grid: [1.0e-4, 3.0e-4]}     # search grid: {grid: [values]} only
      residual.gain_range: {uniform: [1.5, 3.0]}        # random, optuna: {choice: [values]},
      algo.n_epochs: {randint: [2, 6]}                  #   {uniform: [lo, hi]}, {loguniform: [lo, hi]},
                                                        #   {randint: [lo, hi]} (hi excluded, as tune.randint)
    set: {eval.episodes: 8}             # fixed overrides of every trial (a mapping of dotted keys)
    scheduler: {asha: {grace_period: 3686400, reduction_factor: 3}}   # optional early stopping, in env steps
    cpus_per_trial: 1                   # Ray CPUs per trial; the trial's torch_threads and numba_threads
    metric: best_score                  # best_score (default: the best validation score so far, what the run
                                        # ships) or score (the latest evaluation's); lower is better
    out: runs/sweeps/residual           # default: runs/sweeps/<name>

The validation score is the one the training run selects its model by (:class:`train.common.TrainingMonitor`):
with ``env.suite``, the leaderboard's score on the suite's tasks with validation seeds (1 = the suite's reference);
without, the IQM of the IAE. ``seed``, ``torch_threads``, ``numba_threads`` and ``output`` cannot be swept or set
(``seeds``, ``cpus_per_trial`` and ``out`` give them). Before Ray starts, every trial's config is built and
validated (:func:`train.config.load_config` with the overrides; no side effects): each value of each ``space`` key
(for random and optuna: each choice and both bounds), then every point with every seed (grid and random), so a bad
key or value fails at once with the key's name. Seeds whose env seeds (``seed + i``, ``i < env.n_envs``) overlap
are refused: their runs would share episodes.

Trials: a trial is (point, seed), trained by :func:`train.common.train` into an ordinary run directory::

    <out>/sweep.json                           the resolved sweep (a re-run must match it)
    <out>/trials/<point-id>/point.json         the point's values; <point-id>: 8 hex digits of their SHA-256
    <out>/trials/<point-id>/seed<seed>/        the run (config.yaml, model.zip, evaluations.json, ...): usable
                                               with python -m quad_env.leaderboard --model and train.ppo --resume
    <out>/tune/                                Ray Tune's experiment state and per-trial logs
    <out>/summary.md, <out>/summary.json       the summary
    <out>/leaderboard/                         results.json, leaderboard.md, leaderboard.html of the best point

A trial's config: the base config, then ``set``, then ``--set``, then the point, then ``seed`` and
``torch_threads = numba_threads = cpus_per_trial``. Every evaluation is reported to Tune (``steps``, ``score``,
``best_score``, ``base_score``, ``failure_rate``, ``tasks/<task>``), so ASHA (``time_attr`` = env steps, max_t = the
trials' ``n_timesteps``) can stop a trial early; a stopped trial keeps its run directory (best model, checkpoints).

Search: grid is the product of the grid values; random draws ``samples`` points before Ray starts (numpy, seeded
by ``search_seed``: every point is validated, and the trial list is fixed); both run on Tune's
``BasicVariantGenerator`` as a grid of points x seeds, so every seed of a point trains the same values. optuna
(``OptunaSearch``, seeded by ``search_seed``) proposes ``samples`` points, each run with every seed as separate
trials by Tune's ``Repeater`` (``__trial_index__`` picks the seed), which tells Optuna the mean over the seeds.

Resume: the same command again continues the sweep. With ``<out>/tune`` present the experiment is restored
(``Tuner.restore``: unfinished and errored trials run again, finished ones are not re-run); a trial whose run
directory has a checkpoint continues from it (:func:`train.common.resume`), and one with a final model only
reports its evaluations. A sweep file, ``--set`` or ``--samples`` that differs from ``<out>/sweep.json`` is refused.
With ``--address`` the trials run on the cluster's nodes: ``out`` must be on a file system they all see, and the
project importable there.

Summary: per point the mean of the metric over its seeds (and each seed's value, status, steps), the best point
(lowest mean among points with every seed scored; equal means, to 1e-9, as when every run kept its base's score,
rank by the mean of their latest evaluations' scores, ``latest_mean``), then -- once no trial is left to run, unless
``--no-leaderboard`` -- the held-out leaderboard evaluation (:func:`quad_env.benchmark.evaluate`) on the training
config's suite (default :data:`quad_env.benchmark.DEFAULT_SUITE`): the suite's reference, the residual's base if
it is a suite entrant, and each seed's run of the best point as a model entrant, with each one's overall score and
bootstrap 95% CI, and each seed's paired ratio to the base with its CI (:func:`quad_env.benchmark.compute_scores`).
``--leaderboard-tasks`` and ``--leaderboard-episodes`` reduce it. Written atomically to ``summary.md`` and
``summary.json`` and printed. Exit status 0; 1 if a trial failed, the sweep is unfinished or the leaderboard
failed; 2 for a bad sweep file or option (nothing started).
"""

from __future__ import annotations

import argparse
import hashlib
import itertools
import json
import math
import os
import shlex
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import pydantic
from pydantic_core import PydanticCustomError

from quad_env.files import write_atomic, write_atomic_many
from quad_env.schema import ConfigError, StrictModel, load_yaml, validate
from train.artifacts import read_json
from train.config import ALGORITHMS, SEED_RANGES, Config, load_config

__all__ = [
    "Distribution",
    "Sweep",
    "SweepFile",
    "Trial",
    "TrialSettings",
    "load_sweep",
    "main",
    "point_id",
    "run_trial",
    "summarize",
]

KINDS = ("grid", "choice", "uniform", "loguniform", "randint")
"""The distributions of a ``space`` key."""

RESERVED = {
    "seed": "the sweep's seeds give it",
    "torch_threads": "cpus_per_trial gives it",
    "numba_threads": "cpus_per_trial gives it",
    "output": "the trials' run directories are under the sweep's out",
}
"""Training-config keys a sweep cannot sweep or set, and why."""

FORMAT = 1
"""Version of sweep.json and summary.json."""


# -- the sweep file ---------------------------------------------------------------------------------------------


def _error(message: str) -> PydanticCustomError:
    return PydanticCustomError("sweep", message)


def _errors_at(title: str, errors: Sequence[tuple[tuple[Any, ...], str, Any]]) -> pydantic.ValidationError:
    """A validation error of the keys below the value being validated (their path joins its dotted key)."""
    details = [{"type": _error(message), "loc": loc, "input": value} for loc, message, value in errors]
    return pydantic.ValidationError.from_exception_data(title, details)


_EXPECTED = (
    "expected one of {grid: [values]}, {choice: [values]}, {uniform: [lo, hi]}, {loguniform: [lo, hi]}, "
    "{randint: [lo, hi]}"
)

_SCALAR = (type(None), bool, int, float, str)


class Distribution(StrictModel):
    """The values of one ``space`` key: exactly one of ``grid`` (every value, search grid only), ``choice`` (one
    of the values), ``uniform`` / ``loguniform`` (a float in ``[lo, hi]``; loguniform: ``0 < lo``) and ``randint``
    (an int in ``[lo, hi)``, as ``tune.randint``)."""

    grid: Annotated[list[Any], pydantic.Field(min_length=1)] | None = None
    choice: Annotated[list[Any], pydantic.Field(min_length=1)] | None = None
    uniform: Annotated[list[pydantic.FiniteFloat], pydantic.Field(min_length=2, max_length=2)] | None = None
    loguniform: Annotated[list[pydantic.FiniteFloat], pydantic.Field(min_length=2, max_length=2)] | None = None
    randint: Annotated[list[int], pydantic.Field(min_length=2, max_length=2)] | None = None

    @pydantic.model_validator(mode="before")
    @classmethod
    def _one_kind(cls, data: Any) -> Any:
        if not isinstance(data, dict) or len(data) != 1 or next(iter(data)) not in KINDS:
            raise _error(_EXPECTED)
        return data

    @pydantic.model_validator(mode="after")
    def _bounds(self) -> Distribution:
        lo, hi = self.bounds() if self.kind in ("uniform", "loguniform", "randint") else (None, None)
        if lo is not None and not lo < hi:
            raise _errors_at("space", [((self.kind,), "must be [lo, hi] with lo < hi", [lo, hi])])
        if self.kind == "loguniform" and lo <= 0:
            raise _errors_at("space", [((self.kind,), "must be [lo, hi] with 0 < lo < hi", [lo, hi])])
        return self

    @property
    def kind(self) -> str:
        return next(k for k in KINDS if getattr(self, k) is not None)

    @property
    def args(self) -> list[Any]:
        return list(getattr(self, self.kind))

    def bounds(self) -> tuple[Any, Any]:
        lo, hi = self.args
        return lo, hi

    def candidates(self) -> list[Any]:
        """Values that stand for the distribution in the validation: every value of a grid or choice, the bounds
        of the others (``randint``: ``lo`` and ``hi - 1``)."""
        if self.kind in ("grid", "choice"):
            return self.args
        lo, hi = self.bounds()
        return [lo, hi - 1] if self.kind == "randint" else [float(lo), float(hi)]

    def sample(self, rng: np.random.Generator) -> Any:
        """One value (random search): a choice, or uniform in ``[lo, hi]`` (of the log for loguniform)."""
        if self.kind in ("grid", "choice"):
            return self.args[int(rng.integers(len(self.args)))]
        lo, hi = self.bounds()
        if self.kind == "randint":
            return int(rng.integers(lo, hi))
        if self.kind == "loguniform":
            return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
        return float(rng.uniform(lo, hi))

    def domain(self) -> Any:
        """The Ray Tune domain (optuna search)."""
        from ray import tune

        if self.kind == "choice":
            return tune.choice(self.args)
        lo, hi = self.bounds()
        return {"uniform": tune.uniform, "loguniform": tune.loguniform, "randint": tune.randint}[self.kind](lo, hi)


def _training_seed(seed: int) -> int:
    lo, hi = SEED_RANGES["training"]
    if not lo <= seed <= hi:
        raise _error(f"must lie in [{lo}, {hi}] (the training seeds)")
    return seed


def _search_seed(seed: int) -> int:
    lo, hi = SEED_RANGES["tuning"]
    if not lo <= seed <= hi:
        raise _error(f"must lie in [{lo}, {hi}] (the tuning seeds)")
    return seed


def _name(name: str) -> str:
    if not name or not all(c.isalnum() or c in "_.+-" for c in name):
        raise _error("only letters, digits and _ . + - are allowed (it names the out directory)")
    return name


def _dotted_key(key: str) -> str | None:
    """Why ``key`` cannot be a swept or set training-config key, or None."""
    parts = key.split(".")
    if not all(p.strip() == p and p for p in parts):
        return "expected a dotted training-config key (section.key), as for --set"
    if key in RESERVED:
        return f"cannot be swept or set: {RESERVED[key]}"
    return None


class AshaConfig(StrictModel):
    """Tune's ASHA scheduler, in env steps: a trial can be stopped from ``grace_period`` steps on; at each rung
    (``grace_period * reduction_factor ** k``) only the best ``1 / reduction_factor`` go on."""

    grace_period: Annotated[int, pydantic.Field(ge=1)]
    reduction_factor: Annotated[pydantic.FiniteFloat, pydantic.Field(gt=1)] = 3.0


class SchedulerConfig(StrictModel):
    """Early stopping (absent: every trial trains to its ``n_timesteps``)."""

    asha: AshaConfig


class SweepFile(StrictModel):
    """A validated sweep file (see the module docstring)."""

    name: Annotated[str, pydantic.AfterValidator(_name)] = "sweep"
    config: str  # the base training config, relative to the sweep file's directory
    algo: Literal[tuple(ALGORITHMS)] = "ppo"  # type: ignore[valid-type]
    seeds: Annotated[list[Annotated[int, pydantic.AfterValidator(_training_seed)]], pydantic.Field(min_length=1)]
    search: Literal["grid", "random", "optuna"] = "grid"
    samples: Annotated[int, pydantic.Field(ge=1)] | None = None
    search_seed: Annotated[int, pydantic.AfterValidator(_search_seed)] = 0
    space: dict[str, Distribution] = {}
    set: dict[str, Any] = {}
    scheduler: SchedulerConfig | None = None
    cpus_per_trial: Annotated[int, pydantic.Field(ge=1, le=256)] = 1
    metric: Literal["best_score", "score"] = "best_score"
    out: str | None = None  # default runs/sweeps/<name>, relative to the working directory

    @pydantic.model_validator(mode="after")
    def _consistent(self) -> SweepFile:
        errors: list[tuple[tuple[Any, ...], str, Any]] = []
        for i, seed in enumerate(self.seeds):
            if seed in self.seeds[:i]:
                errors.append((("seeds", i), "given twice", seed))
        for section, keys in (("space", self.space), ("set", self.set)):
            for key in keys:
                problem = _dotted_key(key)
                if problem:
                    errors.append(((section, key), problem, key))
        for key in self.space.keys() & self.set.keys():
            errors.append((("set", key), "also in space; give it in one of them", self.set[key]))
        for key, dist in self.space.items():
            if self.search == "grid" and dist.kind != "grid":
                errors.append((("space", key), "search grid takes {grid: [values]} only", {dist.kind: dist.args}))
            if self.search != "grid" and dist.kind == "grid":
                message = f"{{grid: ...}} is for search grid; search {self.search} takes choice, uniform, ..."
                errors.append((("space", key), message, {dist.kind: dist.args}))
            if self.search == "optuna" and dist.kind == "choice" and not all(isinstance(v, _SCALAR) for v in dist.args):
                message = "optuna takes choices of null, bools, numbers and strings only"
                errors.append((("space", key, "choice"), message, dist.args))
        if self.search == "grid" and self.samples is not None:
            errors.append((("samples",), "is for search random and optuna (a grid runs every point)", self.samples))
        if self.search != "grid" and self.samples is None:
            errors.append((("samples",), f"search {self.search} needs samples (or --samples)", None))
        if self.search != "grid" and not self.space:
            errors.append((("space",), f"search {self.search} needs a space to search", {}))
        if errors:
            raise _errors_at("sweep", errors)
        return self


# -- points and trials ------------------------------------------------------------------------------------------


def _canonical(point: Mapping[str, Any]) -> str:
    return json.dumps(dict(point), sort_keys=True, separators=(",", ":"), allow_nan=False)


def point_id(point: Mapping[str, Any]) -> str:
    """The point's directory name: 8 hex digits of the SHA-256 of its values (canonical JSON, sorted keys)."""
    return hashlib.sha256(_canonical(point).encode()).hexdigest()[:8]


def _override(key: str, value: Any) -> str:
    """``key=value`` for :func:`train.config.load_config` (the value as JSON, which its YAML reader reads back)."""
    return f"{key}={json.dumps(value, allow_nan=False)}"


@dataclass(frozen=True)
class Trial:
    """One trial: a point of the space and a seed."""

    point: Mapping[str, Any]
    seed: int

    @property
    def point_id(self) -> str:
        return point_id(self.point)

    def run_dir(self, out: str | Path) -> Path:
        return Path(out) / "trials" / self.point_id / f"seed{self.seed}"


@dataclass(frozen=True)
class TrialSettings:
    """What a trial needs to build its config and find its run directory (sent to the Ray workers)."""

    base: str  # the base training config (absolute)
    algo: str
    overrides: tuple[str, ...]  # the sweep file's set, then --set
    seeds: tuple[int, ...]
    cpus: int
    out: str  # the sweep's out directory (absolute)
    cwd: str  # the driver's working directory (the trials run there)

    def overrides_for(self, point: Mapping[str, Any], seed: int) -> list[str]:
        """Every override of the trial's config: set, --set, the point, the seed and the thread counts."""
        threads = [f"torch_threads={self.cpus}", f"numba_threads={self.cpus}"]
        return [*self.overrides, *(_override(k, v) for k, v in point.items()), f"seed={seed}", *threads]

    def config_for(self, point: Mapping[str, Any], seed: int) -> Config:
        return load_config(self.base, algo=self.algo, overrides=self.overrides_for(point, seed))


@dataclass(frozen=True)
class Sweep:
    """A loaded sweep: the file, the resolved paths and overrides, and (grid, random) every point."""

    file: SweepFile
    path: Path
    settings: TrialSettings
    base_config: Config  # the base with set and --set (and the first seed)
    points: list[dict[str, Any]] | None  # grid and random: every point; optuna: None (proposed during the sweep)
    max_steps: int  # the most env steps of a trial (ASHA's max_t)

    @property
    def name(self) -> str:
        return self.file.name

    @property
    def out(self) -> Path:
        return Path(self.settings.out)

    @property
    def seeds(self) -> tuple[int, ...]:
        return self.settings.seeds

    def trials(self) -> list[Trial]:
        """Every trial, point by point (grid, random; optuna: none before the sweep runs)."""
        return [Trial(p, s) for p in self.points or [] for s in self.seeds]

    def state(self) -> dict[str, Any]:
        """What sweep.json records: a re-run into the same out must give the same (JSON) data."""
        data = {
            "format": FORMAT,
            "sweep": self.file.model_dump(mode="json", exclude={"out"}),
            "overrides": list(self.settings.overrides),
            "base_config": self.base_config.to_dict(),
            "points": self.points,
        }
        return json.loads(json.dumps(data))


def _grid_points(space: Mapping[str, Distribution]) -> list[dict[str, Any]]:
    keys = list(space)
    return [dict(zip(keys, values, strict=True)) for values in itertools.product(*(space[k].args for k in keys))]


def _random_points(space: Mapping[str, Distribution], samples: int, seed: int) -> list[dict[str, Any]]:
    """``samples`` points drawn in order (key by key), from ``numpy.random.default_rng(seed)``; a point drawn
    twice is kept once."""
    rng = np.random.default_rng(seed)
    points = [{k: d.sample(rng) for k, d in space.items()} for _ in range(samples)]
    return list({_canonical(p): p for p in points}.values())


def _rejected(what: str, err: ConfigError) -> ConfigError:
    return ConfigError(f"{what}: the training config rejects it: {err}")


def load_sweep(
    path: str | Path,
    overrides: Sequence[str] = (),
    samples: int | None = None,
    out: str | Path | None = None,
    cwd: str | Path | None = None,
) -> Sweep:
    """Read and validate a sweep file, and every trial config it gives (before anything runs); a
    :class:`~quad_env.schema.ConfigError` names the bad key. ``overrides``: ``--set key=value`` for every trial;
    ``samples``, ``out``: the options that override the file's (``out`` and a relative ``out`` in the file start
    at ``cwd``, default the working directory)."""
    path = Path(path)
    what = f"sweep {path}"
    raw = load_yaml(path, "sweep")
    if not isinstance(raw, dict):
        raise ConfigError(f"{what}: expected a mapping of the sweep's keys ({', '.join(SweepFile.model_fields)})")
    raw.setdefault("name", path.stem)
    if samples is not None:
        raw["samples"] = samples
    if out is not None:
        raw["out"] = str(out)
    spec = validate(SweepFile, raw, what)
    for item in overrides:
        key = item.partition("=")[0].strip()
        problem = _dotted_key(key) or (f"{key} is in the sweep's space" if key in spec.space else None)
        if problem:
            raise ConfigError(f"{what}: --set {item}: {problem}")
    cwd = Path(cwd or os.getcwd()).resolve()
    base = (path.parent / spec.config).resolve()
    if not base.is_file():
        raise ConfigError(f"{what}: config: no such file {base} (relative paths start at the sweep file's directory)")
    out_dir = cwd / (spec.out or Path("runs") / "sweeps" / spec.name)
    settings = TrialSettings(
        base=str(base),
        algo=spec.algo,
        overrides=(*(_override(k, v) for k, v in spec.set.items()), *overrides),
        seeds=tuple(spec.seeds),
        cpus=spec.cpus_per_trial,
        out=str(out_dir),
        cwd=str(cwd),
    )
    configs = _validate_trials(spec, settings, what)
    points = None
    if spec.search == "grid":
        points = _grid_points(spec.space)
    elif spec.search == "random":
        points = _random_points(spec.space, spec.samples or 1, spec.search_seed)
    for point in points or []:
        for seed in spec.seeds:
            try:
                configs.append(settings.config_for(point, seed))
            except ConfigError as err:
                raise _rejected(f"{what}: space point {_canonical(point)} with seed {seed}", err) from None
    sweep = Sweep(spec, path, settings, configs[0], points, _max_steps(configs))
    _check_scheduler(sweep, what)
    return sweep


def _validate_trials(spec: SweepFile, settings: TrialSettings, what: str) -> list[Config]:
    """The base with the overrides and each seed, then each candidate of each space key on it; the configs built.
    Refuses seeds whose env seeds overlap."""
    configs = []
    for i, seed in enumerate(spec.seeds):
        try:
            configs.append(settings.config_for({}, seed))
        except ConfigError as err:
            where = "set / --set" if i == 0 else f"seeds[{i}]"
            raise _rejected(f"{what}: {where}", err) from None
    for key, dist in spec.space.items():
        for value in dist.candidates():
            try:
                configs.append(settings.config_for({key: value}, spec.seeds[0]))
            except ConfigError as err:
                raise _rejected(f"{what}: space.{key}: {value!r}", err) from None
    n_envs = max(c.env.n_envs for c in configs)
    for a, b in itertools.pairwise(sorted(spec.seeds)):
        if b - a < n_envs:
            raise ConfigError(
                f"{what}: seeds[{spec.seeds.index(b)}]: {b} is within {n_envs} (env.n_envs) of seed {a}: env i of a "
                "run is seeded seed + i, so the two runs would share episodes; space the seeds at least env.n_envs "
                "apart"
            )
    return configs


def _max_steps(configs: Sequence[Config]) -> int:
    from train.common import whole_rollouts

    return max(whole_rollouts(c)[0].n_timesteps for c in configs)


def _check_scheduler(sweep: Sweep, what: str) -> None:
    if sweep.file.scheduler is None:
        return
    grace = sweep.file.scheduler.asha.grace_period
    if grace >= sweep.max_steps:
        raise ConfigError(
            f"{what}: scheduler.asha.grace_period: must be below the trials' n_timesteps ({sweep.max_steps}), got "
            f"{grace}"
        )


# -- a trial ----------------------------------------------------------------------------------------------------


def _key(record: Mapping[str, Any]) -> str:
    """What a run's model selection minimizes: the suite score if the evaluation has one, else the IQM IAE."""
    return "score" if "score" in record else "iae_iqm"


def _metrics(record: Mapping[str, Any], best: Mapping[str, Any] | None) -> dict[str, Any]:
    """What a trial reports to Tune after an evaluation."""
    key = _key(record)
    out: dict[str, Any] = {
        "steps": int(record["steps"]),
        "score": float(record[key]),
        "best_score": float(best[key]) if best and key in best else float(record[key]),
        "failure_rate": float(record.get("failure_rate", float("nan"))),
    }
    if "base_score" in record:
        out["base_score"] = float(record["base_score"])
    if "tasks" in record:
        out["tasks"] = {t: float(v) for t, v in record["tasks"].items()}
    return out


def _replay(run_dir: Path) -> list[dict[str, Any]]:
    """The metrics of a finished run's evaluations, as its training reported them."""
    path = run_dir / "evaluations.json"
    evaluations = read_json(path)
    records = evaluations.get("evaluations") if isinstance(evaluations, dict) else None
    if not isinstance(records, list):
        raise ValueError(f"{path}: not an evaluations document (no list 'evaluations')")
    out, best = [], None
    for record in records:
        key = _key(record)
        if best is None or record[key] < best[key]:
            best = {"steps": record["steps"], key: record[key]}
        out.append(_metrics(record, best))
    return out


def run_trial(
    settings: TrialSettings, point: Mapping[str, Any], seed: int, report: Callable[[dict[str, Any]], None]
) -> Path:
    """Train one trial into its run directory, calling ``report(metrics)`` after each evaluation; returns the run
    directory. A finished run (a final model) is not trained again: its evaluations are reported; a run with a
    checkpoint continues from it (:func:`train.common.resume`); otherwise the config is built and trained (a run
    that stopped before its first checkpoint starts over in its directory)."""
    from train import common

    trial = Trial(dict(point), seed)
    run_dir = trial.run_dir(settings.out)
    write_atomic(run_dir.parent / "point.json", json.dumps(dict(point), indent=2) + "\n")
    if (run_dir / "model.zip").is_file():
        for metrics in _replay(run_dir):
            report(metrics)
        return run_dir

    def hook(record: dict[str, Any], best: dict[str, Any] | None) -> None:
        report(_metrics(record, best))

    if (run_dir / "checkpoints" / "latest.json").is_file():
        return common.resume(run_dir, progress_bar=False, on_evaluation=hook)
    config = settings.config_for(point, seed)
    return common.train(config, run_dir, progress_bar=False, on_evaluation=hook)


def _trial_seed(config: Mapping[str, Any], seeds: Sequence[int]) -> int:
    """The seed of a Tune trial: its ``seed`` (grid, random) or the seed of its repeat index (optuna)."""
    from ray.tune.search.repeater import TRIAL_INDEX

    return int(config["seed"]) if "seed" in config else int(seeds[config[TRIAL_INDEX]])


def _trainable(config: dict[str, Any], settings: TrialSettings) -> None:
    """The Tune function trainable: :func:`run_trial`, reporting with ``tune.report``."""
    from ray import tune

    if os.path.isdir(settings.cwd):  # (Tune starts a trial in its own log directory)
        os.chdir(settings.cwd)
    run_trial(settings, config["point"], _trial_seed(config, settings.seeds), tune.report)


def _trial_name(trial: Any) -> str:
    config = trial.config
    point = point_id(config["point"])
    return f"{point}-seed{config['seed']}" if "seed" in config else f"{point}-repeat{config['__trial_index__']}"


# -- running the sweep on Ray -----------------------------------------------------------------------------------


TUNE_DIR = "tune"


def _tuner(sweep: Sweep) -> Any:
    """A new Tuner of the sweep, or the restored one when ``<out>/tune`` holds its experiment."""
    from ray import tune
    from ray.tune.schedulers import ASHAScheduler
    from ray.tune.search import BasicVariantGenerator, Repeater

    trainable = tune.with_resources(
        tune.with_parameters(_trainable, settings=sweep.settings), {"cpu": sweep.settings.cpus}
    )
    experiment = sweep.out / TUNE_DIR
    if tune.Tuner.can_restore(experiment):
        return tune.Tuner.restore(str(experiment), trainable, resume_unfinished=True, resume_errored=True)
    spec = sweep.file
    scheduler = None
    if spec.scheduler is not None:
        asha = spec.scheduler.asha
        scheduler = ASHAScheduler(time_attr="steps", max_t=sweep.max_steps, grace_period=asha.grace_period,
                                  reduction_factor=asha.reduction_factor, stop_last_trials=False)  # fmt: skip
    if spec.search == "optuna":
        from ray.tune.search.optuna import OptunaSearch

        space: dict[str, Any] = {"point": {k: d.domain() for k, d in spec.space.items()}}
        search = Repeater(OptunaSearch(seed=spec.search_seed), repeat=len(sweep.seeds))
        samples = (spec.samples or 1) * len(sweep.seeds)
    else:
        space = {"point": tune.grid_search(sweep.points), "seed": tune.grid_search(list(sweep.seeds))}
        search, samples = BasicVariantGenerator(), 1
    return tune.Tuner(
        trainable,
        param_space=space,
        tune_config=tune.TuneConfig(
            metric=spec.metric,
            mode="min",
            search_alg=search,
            scheduler=scheduler,
            num_samples=samples,
            trial_name_creator=_trial_name,
            trial_dirname_creator=_trial_name,
        ),
        run_config=tune.RunConfig(name=TUNE_DIR, storage_path=str(sweep.out)),
    )


def _init_ray(num_cpus: int | None, address: str | None, cpus_per_trial: int) -> None:
    import ray

    if address is not None:
        ray.init(address=address)
    else:  # a new instance of our own ("local": never one that someone else started here with ray start)
        ray.init(address="local", num_cpus=num_cpus, include_dashboard=False)
    available = ray.cluster_resources().get("CPU", 0)
    if available < cpus_per_trial:
        ray.shutdown()
        raise ValueError(f"cpus_per_trial is {cpus_per_trial} but the Ray cluster has {available:g} CPUs")


def run_sweep(sweep: Sweep, num_cpus: int | None = None, address: str | None = None) -> dict[tuple[str, int], Any]:
    """Run (or continue) the sweep on Ray; returns ``{(point id, seed): (point, Tune status)}`` of every trial
    Tune knows."""
    import ray
    from ray.tune import ExperimentAnalysis

    _init_ray(num_cpus, address, sweep.settings.cpus)
    try:
        _tuner(sweep).fit()
        analysis = ExperimentAnalysis(str(sweep.out / TUNE_DIR))
        statuses = {}
        for t in analysis.trials:
            point = dict(t.config["point"])
            statuses[(point_id(point), _trial_seed(t.config, sweep.seeds))] = (point, t.status)
        return statuses
    finally:
        ray.shutdown()


def check_state(sweep: Sweep) -> None:
    """Refuse an out directory that holds another sweep (its sweep.json differs); write sweep.json otherwise."""
    path = sweep.out / "sweep.json"
    state = sweep.state()
    if path.is_file():
        old = read_json(path)
        if not isinstance(old, dict):
            raise ValueError(f"{path}: not a sweep state (a JSON object); remove it or give another out / --out")
        diff = [k for k in sorted(set(old) | set(state)) if old.get(k) != state.get(k)]
        if diff:
            inner = [f"{k}.{s}" for k in diff if k in ("sweep", "base_config") for s in _diff(old.get(k), state.get(k))]
            raise ValueError(
                f"{sweep.out} holds a sweep that differs from this one in {', '.join(inner or diff)} (see {path}); "
                "run the same sweep file and options to continue it, or give another out / --out"
            )
        return
    write_atomic(path, json.dumps(state, indent=2) + "\n")


def _diff(a: Any, b: Any) -> list[str]:
    if not isinstance(a, dict) or not isinstance(b, dict):
        return []
    return [k for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)]


# -- the summary ------------------------------------------------------------------------------------------------


def _finite(x: Any) -> float | None:
    """``x`` as a float, None if it is not finite (summary.json has no NaN)."""
    return float(x) if x is not None and math.isfinite(x) else None


_STATUSES = ("finished", "stopped", "error", "unfinished", "unreadable")
"""A trial's status in the summary; ``unreadable``: its evaluations.json cannot be read (the trial is skipped)."""


def _outcome(sweep: Sweep, trial: Trial, tune_status: str | None) -> dict[str, Any]:
    """One trial's row of the summary, from its run directory and its Tune status. A trial whose evaluations.json
    cannot be read is ``unreadable``, without scores, and its row's ``note`` says why (naming the file)."""
    run_dir = trial.run_dir(sweep.out)
    if tune_status == "ERROR":
        status = "error"
    elif (run_dir / "model.zip").is_file():
        status = "finished"
    elif tune_status == "TERMINATED":
        status = "stopped"  # by the scheduler
    else:
        status = "unfinished"
    row: dict[str, Any] = {"point": trial.point_id, "seed": trial.seed, "run_dir": str(run_dir), "status": status}
    try:
        row.update(_scores(run_dir / "evaluations.json", sweep.file.metric))
    except ValueError as err:
        row.update(dict.fromkeys(("steps", "best_score", "score", "value", "base_score", "selected")))
        row.update(status="unreadable", note=str(err))
    return row


def _scores(path: Path, metric: str) -> dict[str, Any]:
    """A trial's steps, scores and selection from its evaluations.json (none yet if the file does not exist); a
    ValueError naming the file if it cannot be read or lacks what the summary reads."""
    try:
        evaluations = read_json(path)
    except FileNotFoundError:
        evaluations = {"evaluations": []}
    try:
        records = evaluations.get("evaluations") or []
        best, base = evaluations.get("best"), evaluations.get("base")
        row: dict[str, Any] = {"steps": int(records[-1]["steps"]) if records else None}
        if records:
            key = _key(records[-1])
            row["best_score"] = _finite(best[key]) if best else None
            row["score"] = _finite(records[-1][key])
        else:
            row["best_score"] = row["score"] = None
        row["value"] = row[metric]
        row["base_score"] = _finite(base["score"]) if base else None
        row["selected"] = evaluations.get("selected", "model" if records else None)
    except (AttributeError, KeyError, IndexError, TypeError, ValueError) as err:
        raise ValueError(
            f"{path}: not an evaluations document of a training run ({type(err).__name__}: {err})"
        ) from None
    if row["selected"] not in ("model", "base", None):
        raise ValueError(f"{path}: 'selected' must be 'model' or 'base', got {row['selected']!r}")
    return row


def summarize(sweep: Sweep, statuses: Mapping[tuple[str, int], Any]) -> dict[str, Any]:
    """The summary document (without the leaderboard): trials, points ranked by their mean over seeds, the best
    point. ``statuses``: ``{(point id, seed): (point, Tune status)}`` (:func:`run_sweep`)."""
    trials = sweep.trials()
    if sweep.points is None:  # optuna: the points Tune proposed
        trials = [Trial(point, seed) for (_, seed), (point, _) in statuses.items()]
        trials.sort(key=lambda t: (t.point_id, sweep.seeds.index(t.seed)))
    rows = [_outcome(sweep, t, statuses.get((t.point_id, t.seed), (None, None))[1]) for t in trials]
    points: dict[str, dict[str, Any]] = {}
    latest: dict[str, list[float]] = {}
    for t, row in zip(trials, rows, strict=True):
        p = points.setdefault(t.point_id, {"point": t.point_id, "values": dict(t.point), "seeds": {}})
        p["seeds"][str(t.seed)] = row["value"]
        if row["score"] is not None:
            latest.setdefault(t.point_id, []).append(row["score"])
    for p in points.values():
        values = [v for v in p["seeds"].values() if v is not None]
        p["mean"] = float(np.mean(values)) if values else None
        p["scored"] = len(values)
        p["complete"] = len(values) == len(sweep.seeds)
        scores = latest.get(p["point"])
        p["latest_mean"] = float(np.mean(scores)) if scores else None

    def rank(p: dict[str, Any]) -> tuple:  # equal means (to 1e-9; e.g. every seed kept the base): the latest scores
        tie = p["latest_mean"] if p["latest_mean"] is not None else math.inf
        return (p["mean"] is None, round(p["mean"] or 0.0, 9), tie, p["point"])

    ranked = sorted(points.values(), key=rank)
    complete = [p for p in ranked if p["complete"] and p["mean"] is not None]
    counts = {k: sum(r["status"] == k for r in rows) for k in _STATUSES}
    done = bool(rows) and counts["error"] == counts["unfinished"] == counts["unreadable"] == 0
    spec = sweep.file
    return {
        "format": FORMAT,
        "sweep": sweep.name,
        "file": str(sweep.path),
        "config": sweep.settings.base,
        "algo": spec.algo,
        "search": spec.search,
        "metric": spec.metric,
        "seeds": list(sweep.seeds),
        "space": list(spec.space),
        "scheduler": None if spec.scheduler is None else spec.scheduler.model_dump(),
        "out": str(sweep.out),
        "done": done,
        "counts": counts,
        "trials": rows,
        "points": ranked,
        "best": complete[0] if complete else None,
        "leaderboard": None,
    }


# -- the leaderboard evaluation ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class LeaderboardPlan:
    """What the held-out evaluation runs: the suite, its tasks and episodes, the reference and the base."""

    suite: Any  # quad_env.benchmark.Suite
    tasks: list[Any]
    episodes: int
    reference: Any  # Entrant
    base: Any | None  # Entrant: the residual's base, when it is an entrant of the suite


def plan_leaderboard(sweep: Sweep, tasks: Sequence[str] = (), episodes: int | None = None) -> LeaderboardPlan:
    """The leaderboard evaluation of the sweep (checked before anything runs: task names, episodes): the training
    config's suite (default: the packaged default suite), ``tasks`` (default all) and ``episodes`` (default the
    suite's)."""
    from quad_env.benchmark import DEFAULT_SUITE, LeaderboardError, check_seeds, load_suite, unknown_names

    config = sweep.base_config
    suite = config.env.loaded_suite() or load_suite(DEFAULT_SUITE)
    unknown = unknown_names("task", list(tasks), [t.name for t in suite.tasks], "the suite's tasks")
    if unknown:
        raise LeaderboardError(f"--leaderboard-tasks: {unknown}")
    chosen = [t for t in suite.tasks if not tasks or t.name in tasks]  # suite order keeps the seeds
    episodes = suite.episodes if episodes is None else episodes
    try:
        check_seeds(suite.heldout_seed, len(chosen), episodes)
    except LeaderboardError as err:
        raise LeaderboardError(f"--leaderboard-episodes: {err}") from None
    by_name = {e.name: e for e in suite.entrants}
    res = config.residual
    base = None
    if res is not None and res.entrant is not None and res.entrant in by_name:
        if load_suite(res.suite).name == suite.name:
            base = by_name[res.entrant]
    return LeaderboardPlan(suite, chosen, episodes, by_name[suite.reference], base)


def run_leaderboard(plan: LeaderboardPlan, summary: Mapping[str, Any], out: Path, command: str) -> dict[str, Any]:
    """Evaluate the reference, the base and each seed's run of the best point on the held-out seeds; write the
    leaderboard's outputs into ``out`` and return the summary's leaderboard section."""
    from quad_env.benchmark import evaluate, model_entrant, write_outputs

    best = summary["best"]
    runs = [r for r in summary["trials"] if r["point"] == best["point"]]
    models = {}
    for r in runs:
        run_dir = Path(r["run_dir"])
        if (run_dir / "best_model.zip").is_file() or (run_dir / "model.zip").is_file():
            name = f"{best['point']}-seed{r['seed']}"
            models[name] = (r, model_entrant(run_dir).model_copy(update={"name": name}))
    entrants = [plan.reference]
    if plan.base is not None and plan.base.name != plan.reference.name:
        entrants.append(plan.base)
    entrants += [e for _, e in models.values()]
    doc, errors = evaluate(plan.suite, entrants, plan.tasks, plan.episodes, command=command, note=print)
    write_outputs(out, doc)
    scores, wins = doc["scores"], doc.get("wins") or {}

    def entry(name: str) -> dict[str, Any]:
        s = scores.get(name) or {}
        return {"name": name, "overall": s.get("overall"), "overall_ci": s.get("overall_ci")}

    section: dict[str, Any] = {
        "suite": plan.suite.name,
        "version": plan.suite.version,
        "tasks": [t.name for t in plan.tasks],
        "episodes": plan.episodes,
        "reduced": len(plan.tasks) < len(plan.suite.tasks) or plan.episodes != plan.suite.episodes,
        "results": str(out / "results.json"),
        "reference": entry(plan.reference.name),
        "base": entry(plan.base.name) if plan.base is not None else None,
        "models": [],
        "errors": errors,
    }
    for name, (r, _) in models.items():
        row = {**entry(name), "seed": r["seed"], "run_dir": r["run_dir"], "selected": r["selected"]}
        vs = wins.get(name, {}).get(plan.base.name) if plan.base is not None else None
        row["vs_base"] = None if vs is None else {"ratio": vs["ratio"], "ci": vs["ci"], "verdict": vs["overall"]}
        section["models"].append(row)
    return section


# -- rendering --------------------------------------------------------------------------------------------------


def _value_text(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return json.dumps(value)


def _score(value: float | None, ci: Sequence[float] | None = None) -> str:
    from quad_env.benchmark.tables import score_cell

    return score_cell(value, ci)


def render_markdown(summary: Mapping[str, Any]) -> str:
    """summary.md: the points (mean over seeds), the best point, the trials, the leaderboard evaluation."""
    from quad_env.benchmark.markdown import markdown_table

    seeds = [str(s) for s in summary["seeds"]]
    metric = summary["metric"]
    n_points = len(summary["points"])
    lines = [
        f"# Sweep {summary['sweep']}",
        "",
        f"{summary['search']} search of {n_points} point{'s' * (n_points != 1)} x {len(seeds)} seed"
        f"{'s' * (len(seeds) != 1)} ({summary['algo']}, base config {summary['config']}); metric: {metric} "
        "(the validation score of the run's evaluations, lower is better).",
        "",
        "## Points, by their mean over seeds",
        "",
    ]
    keys = summary["space"]
    header = ["rank", "point", *keys, "mean", *(f"seed {s}" for s in seeds)]
    rows = []
    for i, p in enumerate(summary["points"], 1):
        cells = [str(i), p["point"], *(_value_text(p["values"].get(k)) for k in keys), _score(p["mean"])]
        rows.append(cells + [_score(p["seeds"].get(s)) for s in seeds])
    lines += [*markdown_table(header, rows), ""]
    best = summary["best"]
    if best is None:
        lines += ["No point has a score for every seed yet.", ""]
    else:
        values = ", ".join(f"{k}={_value_text(v)}" for k, v in best["values"].items()) or "the base config"
        lines += [f"Best point: {best['point']} ({values}), mean {metric} {_score(best['mean'])}.", ""]
    counts = summary["counts"]
    if counts["unfinished"]:
        lines += [f"The sweep is unfinished ({_trials(counts['unfinished'])} to run): run the same command again to "
                  "continue it.", ""]  # fmt: skip
    if counts.get("unreadable"):
        skipped = [r["note"] for r in summary["trials"] if r["status"] == "unreadable"]
        lines += [f"{_trials(counts['unreadable'])} skipped: {'; '.join(skipped)}.", ""]
    if counts["error"]:
        where = Path(summary["out"]) / "tune"
        lines += [f"{_trials(counts['error'])} failed (see error.txt in {where}/<point>-seed<seed>/); the same "
                  "command again retries them.", ""]  # fmt: skip
    lines += ["## Trials", ""]
    header = ["point", "seed", "status", "steps", "best_score", "score", "base", "selected", "run directory"]
    rows = [_trial_cells(r) for r in summary["trials"]]
    lines += [*markdown_table(header, rows), ""]
    lb = summary["leaderboard"]
    if lb is not None:
        reduced = " (a reduced evaluation)" if lb["reduced"] else ""
        lines += [
            "## Leaderboard, held-out seeds",
            "",
            f"Suite {lb['suite']} version {lb['version']}, tasks {', '.join(lb['tasks'])}, {lb['episodes']} episodes "
            f"per task{reduced}; overall score with its bootstrap 95% CI (1 = the reference); vs base: the paired "
            f"ratio of IAEs to the base's with its 95% CI. Results: {lb['results']}.",
            "",
        ]
        header = ["entrant", "seed", "overall [95% CI]", "vs base [95% CI]", "selected"]
        rows = [[f"{lb['reference']['name']} (reference)", "", _score(lb["reference"]["overall"]), "", ""]]
        if lb["base"] is not None:
            base = lb["base"]
            rows.append([f"{base['name']} (base)", "", _score(base["overall"], base["overall_ci"]), "", ""])
        for m in lb["models"]:
            vs = m["vs_base"]
            mark = {-1: " ▲", 1: " ▼", 0: ""}.get(vs["verdict"], "") if vs else ""
            rows.append([m["name"], str(m["seed"]), _score(m["overall"], m["overall_ci"]),
                         (_score(vs["ratio"], vs["ci"]) + mark) if vs else "—", str(m["selected"])])  # fmt: skip
        lines += [*markdown_table(header, rows), ""]
        if lb["errors"]:
            lines += [f"Entrants that failed: {', '.join(lb['errors'])}.", ""]
    return "\n".join(lines)


def _trials(n: int) -> str:
    return f"{n} trial{'s' * (n != 1)}"


def _trial_cells(r: Mapping[str, Any]) -> list[str]:
    steps = "—" if r["steps"] is None else str(r["steps"])
    scores = [_score(r[k]) for k in ("best_score", "score", "base_score")]
    return [r["point"], str(r["seed"]), r["status"], steps, *scores, str(r["selected"] or "—"), r["run_dir"]]


def write_summary(out: Path, summary: Mapping[str, Any]) -> str:
    """Write summary.json and summary.md together, atomically; returns the Markdown."""
    text = render_markdown(summary)
    write_atomic_many(
        [(out / "summary.json", json.dumps(summary, indent=2, allow_nan=False) + "\n"), (out / "summary.md", text)]
    )
    return text


# -- CLI --------------------------------------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m train.sweep",
        description="Sweep hyperparameters and seeds of a training config on Ray Tune (see train.sweep).",
    )
    p.add_argument("sweep", help="the sweep file (YAML)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override of every trial")
    p.add_argument("--samples", type=int, help="points of a random or optuna search (overrides the file's)")
    p.add_argument("--out", help="the sweep's directory (overrides the file's out)")
    p.add_argument("--num-cpus", type=int, help="CPUs of the local Ray instance (default: this machine's)")
    p.add_argument("--address", help="join this Ray cluster (auto, or host:6379) instead of starting one")
    p.add_argument("--leaderboard-episodes", type=int, metavar="N", help="episodes per task of the leaderboard")
    p.add_argument("--leaderboard-tasks", nargs="+", default=[], metavar="NAME", help="only these suite tasks")
    p.add_argument("--no-leaderboard", action="store_true", help="skip the leaderboard evaluation")
    p.add_argument("--dry-run", action="store_true", help="validate and list the trials; run nothing")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """The CLI (see the module docstring)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    try:
        if args.num_cpus is not None and args.num_cpus < 1:
            raise ValueError(f"--num-cpus must be >= 1, got {args.num_cpus}")
        if args.num_cpus is not None and args.address is not None:
            raise ValueError("--num-cpus is for a local Ray instance; a cluster (--address) has its own CPUs")
        sweep = load_sweep(args.sweep, args.set, args.samples, args.out)
        plan = None
        if not args.no_leaderboard:
            plan = plan_leaderboard(sweep, args.leaderboard_tasks, args.leaderboard_episodes)
        if args.dry_run:
            print(_trial_list(sweep))
            return 0
        check_state(sweep)
        statuses = run_sweep(sweep, args.num_cpus, args.address)
    except (ValueError, FileNotFoundError) as exc:  # (ConfigError and LeaderboardError are ValueErrors)
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return _interrupted(argv)
    try:
        return _summarize_and_evaluate(sweep, statuses, plan, argv)
    except KeyboardInterrupt:
        return _interrupted(argv)


def _interrupted(argv: Sequence[str]) -> int:
    """Ctrl-C: one line saying how to continue (the trials' checkpoints and Tune's state are kept); exit 130."""
    command = shlex.join(["python", "-m", "train.sweep", *argv])
    print(f"interrupted: {command} continues the sweep", file=sys.stderr)
    return 130


def _summarize_and_evaluate(
    sweep: Sweep, statuses: Mapping[tuple[str, int], Any], plan: LeaderboardPlan | None, argv: Sequence[str]
) -> int:
    """The summary, then (if every trial ran) the leaderboard evaluation; written and printed; the exit status."""
    summary = summarize(sweep, statuses)
    for row in summary["trials"]:
        if row["status"] == "unreadable":
            print(f"note: skipped trial {row['point']} seed {row['seed']}: {row['note']}", file=sys.stderr)
    status = 0 if summary["done"] else 1
    if plan is not None and not summary["counts"]["unfinished"] and summary["best"] is not None:
        command = shlex.join(["python", "-m", "train.sweep", *argv])
        try:
            summary["leaderboard"] = run_leaderboard(plan, summary, sweep.out / "leaderboard", command)
        except (ValueError, OSError) as exc:
            print(f"error: leaderboard evaluation: {exc}", file=sys.stderr)
            status = 1
        else:
            status = 1 if summary["leaderboard"]["errors"] else status
    print(write_summary(sweep.out, summary))
    print(f"wrote {sweep.out / 'summary.md'} and {sweep.out / 'summary.json'}")
    return status


def _trial_list(sweep: Sweep) -> str:
    spec = sweep.file
    if sweep.points is None:
        return (
            f"{sweep.name}: optuna search of {spec.samples} points x {len(sweep.seeds)} seeds over "
            f"{', '.join(spec.space)}; the points are proposed during the sweep; out {sweep.out}"
        )
    lines = [f"{sweep.name}: {len(sweep.trials())} trials ({len(sweep.points)} points x {len(sweep.seeds)} seeds)"]
    for t in sweep.trials():
        values = " ".join(f"{k}={_value_text(v)}" for k, v in t.point.items())
        lines.append(f"  {t.run_dir(sweep.out)}  {values}")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
