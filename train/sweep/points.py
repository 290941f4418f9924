"""A sweep's points and trials: the sweep file loaded into every trial's config, each one validated before
anything runs, and the sweep's state (``<out>/sweep.json``) that a re-run into the same out must match.

A trial is a point of the space and a seed; it trains into ``<out>/trials/<point id>/seed<seed>/``
(:func:`point_id`). Grid and random search know every point here; optuna's are proposed while the sweep runs.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from quad_env.files import write_atomic
from quad_env.schema import ConfigError, load_yaml, validate
from train.artifacts import read_json
from train.config import Config, load_config
from train.sweep.schema import Distribution, SweepFile, dotted_key_problem

FORMAT = 1
"""Version of sweep.json and summary.json."""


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
        problem = dotted_key_problem(key) or (f"{key} is in the sweep's space" if key in spec.space else None)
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
