"""The sweep file's schema: its keys, their types and checks, and the distributions of a ``space`` key.

:class:`SweepFile` validates a sweep file (every key checked, strict types, errors name the dotted key; the format
is in :mod:`train.sweep`). :class:`Distribution` is one ``space`` key's values: random search samples them, and
the trials' validation stands for them by their candidates.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Annotated, Any, Literal

import numpy as np
import pydantic
from pydantic_core import PydanticCustomError

from quad_env.schema import StrictModel
from quad_env.seeds import seed_problem
from train.config import ALGORITHMS

KINDS = ("grid", "choice", "uniform", "loguniform", "randint")
"""The distributions of a ``space`` key."""

RESERVED = {
    "seed": "the sweep's seeds give it",
    "torch_threads": "cpus_per_trial gives it",
    "numba_threads": "cpus_per_trial gives it",
    "output": "the trials' run directories are under the sweep's out",
}
"""Training-config keys a sweep cannot sweep or set, and why."""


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


def _seed_of(kind: str) -> pydantic.AfterValidator:
    """The validator of a seed of ``kind`` (a key of :data:`quad_env.seeds.RANGES`)."""

    def check(seed: int) -> int:
        problem = seed_problem(seed, 1, kind)
        if problem is not None:
            raise _error(problem)
        return seed

    return pydantic.AfterValidator(check)


def _name(name: str) -> str:
    if not name or not all(c.isalnum() or c in "_.+-" for c in name):
        raise _error("only letters, digits and _ . + - are allowed (it names the out directory)")
    return name


def dotted_key_problem(key: str) -> str | None:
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
    """A validated sweep file (the format: :mod:`train.sweep`)."""

    name: Annotated[str, pydantic.AfterValidator(_name)] = "sweep"
    config: str  # the base training config, relative to the sweep file's directory
    algo: Literal[tuple(ALGORITHMS)] = "ppo"  # type: ignore[valid-type]
    seeds: Annotated[list[Annotated[int, _seed_of("training")]], pydantic.Field(min_length=1)]
    search: Literal["grid", "random", "optuna"] = "grid"
    samples: Annotated[int, pydantic.Field(ge=1)] | None = None
    search_seed: Annotated[int, _seed_of("tuning")] = 0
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
                problem = dotted_key_problem(key)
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
