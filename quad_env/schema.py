"""Validated YAML files: one loader and one model base for every config and suite file of the project.

Training configs (``train.config``) and benchmark suites (``quad_env.benchmark``) are pydantic models derived from
:class:`StrictModel` and read with :func:`load_yaml`, so that both follow the same rules:

- YAML 1.2 numbers: ``1e-4`` is a float (PyYAML's YAML 1.1 resolver reads it as the string ``"1e-4"``);
- a key given twice in one mapping is an error (PyYAML keeps the last one silently);
- unknown keys are errors, and types are strict: no ``"no"`` read as ``True``, no ``"3"`` read as ``3``
  (an integer is accepted where a float is expected);
- every error is one :class:`ConfigError` (a ``ValueError``) whose lines name each bad key by its dotted path.
"""

from __future__ import annotations

import difflib
import importlib
import math
import numbers
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import pydantic
import yaml

__all__ = [
    "ConfigError",
    "StrictModel",
    "load_yaml",
    "parse_yaml",
    "validate",
    "number",
    "real",
    "positive",
    "non_negative",
    "flag",
    "TARGET_FORMAT",
    "split_target",
    "unknown_names",
    "resolve_target",
    "build_from_env",
]


class ConfigError(ValueError):
    """A config or suite file (or mapping) that does not validate; the message names every bad key."""


class StrictModel(pydantic.BaseModel):
    """Base of every config model: unknown keys rejected, strict types, immutable after validation."""

    model_config = pydantic.ConfigDict(extra="forbid", strict=True, frozen=True, validate_default=True)


Model = TypeVar("Model", bound=pydantic.BaseModel)


def _dotted(loc: tuple[Any, ...]) -> str:
    """``("algo", "kwargs", 0)`` -> ``"algo.kwargs[0]"``."""
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out or "(top level)"


def _message(error: Mapping[str, Any]) -> str:
    where = _dotted(tuple(error["loc"]))
    if error["type"] == "extra_forbidden":
        return f"{where}: unknown key"
    if error["type"] == "missing":
        return f"{where}: required key is missing"
    return f"{where}: {error['msg']} (got {error['input']!r})"


def validate(model: type[Model], data: Any, what: str) -> Model:
    """``model`` validated from ``data``; a :class:`ConfigError` headed by ``what`` lists every problem by its
    dotted key (and, for an unknown key, the valid keys of its section)."""
    try:
        return model.model_validate(data)
    except pydantic.ValidationError as err:
        lines = []
        for e in err.errors(include_url=False):
            line = _message(e)
            if e["type"] == "extra_forbidden":
                section = _section(model, tuple(e["loc"])[:-1])
                if section is not None:
                    line += f"; valid keys: {', '.join(section.model_fields)}"
            lines.append(line)
        text = "; ".join(lines) if len(lines) == 1 else "\n  " + "\n  ".join(lines)
        raise ConfigError(f"{what}: {text}") from None
    except ValueError as err:  # a model's own check that ran outside pydantic's error collection
        raise ConfigError(f"{what}: {err}") from None


def _section(model: type[pydantic.BaseModel], loc: tuple[Any, ...]) -> type[pydantic.BaseModel] | None:
    """The model class at ``loc`` inside ``model`` (for naming the valid keys), if it can be told."""
    for part in loc:
        if isinstance(part, int):  # an item of a list (or tuple) field: its model is the item type's, found below
            continue
        field = model.model_fields.get(part)
        if field is None:
            return None
        annotation = field.annotation
        candidates = [annotation, *getattr(annotation, "__args__", ())]
        candidates += [arg for c in candidates for arg in getattr(c, "__args__", ())]  # list[Model] | None
        found = [c for c in candidates if isinstance(c, type) and issubclass(c, pydantic.BaseModel)]
        if not found:
            return None
        model = found[0]
    return model


# -- checked scalars (constructor arguments of the envs, tasks and payloads) -------------------------------------


def number(name: str, value: Any, where: str = "") -> float:
    """``value`` as a float if it is a real number (possibly not finite); else a ValueError naming ``name``.
    Strings, booleans, complex numbers and None are refused, not converted."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Real):
        raise ValueError(
            f"{name} must be a number{' ' + where if where else ''}, got {value!r} ({type(value).__name__})"
        )
    return float(value)


def real(name: str, value: Any, low: float = -math.inf, high: float = math.inf, unit: str = "") -> float:
    """``value`` as a float if it is a finite real number in ``[low, high]`` (see :func:`number`); else a
    ValueError naming ``name`` and the range."""
    where = f"in [{low:g}, {high:g}]{' ' + unit if unit else ''}"
    value = number(name, value, where)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value}")
    if not low <= value <= high:
        raise ValueError(f"{name} must lie {where}, got {value}")
    return value


def positive(name: str, value: Any, unit: str = "", high: float = math.inf) -> float:
    """``value`` as a float if it is a finite real number in ``(0, high]`` (``(0, inf)`` by default; see
    :func:`number`); else a ValueError naming ``name`` and the range: ``positive("eta", -1, "rad/s")`` raises
    ``eta must lie in (0, inf) rad/s, got -1.0``."""
    return _from_zero(name, value, unit, high, zero=False)


def non_negative(name: str, value: Any, unit: str = "", high: float = math.inf) -> float:
    """``value`` as a float if it is a finite real number in ``[0, high]`` (``[0, inf)`` by default; see
    :func:`number`); else a ValueError naming ``name`` and the range."""
    return _from_zero(name, value, unit, high, zero=True)


def _from_zero(name: str, value: Any, unit: str, high: float, zero: bool) -> float:
    """:func:`positive` (``zero`` False) and :func:`non_negative` (``zero`` True)."""
    low, top = "[" if zero else "(", f"{high:g}]" if math.isfinite(high) else "inf)"
    where = f"in {low}0, {top}{' ' + unit if unit else ''}"
    value = number(name, value, where)
    if not (math.isfinite(value) and (value >= 0 if zero else value > 0) and value <= high):
        raise ValueError(f"{name} must lie {where}, got {value}")
    return value


def flag(name: str, value: Any) -> bool:
    """``value`` if it is a boolean (Python's or numpy's); else a ValueError naming ``name`` (``"no"`` is not
    False)."""
    if not isinstance(value, bool | np.bool_):
        raise ValueError(f"{name} must be True or False, got {value!r} ({type(value).__name__})")
    return bool(value)


# -- YAML -------------------------------------------------------------------------------------------------------


class _Loader(yaml.SafeLoader):
    """SafeLoader with YAML 1.2 floats and duplicate keys rejected."""


_FLOAT = re.compile(
    r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
    |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$""",
    re.X,
)
_Loader.yaml_implicit_resolvers = {k: list(v) for k, v in yaml.SafeLoader.yaml_implicit_resolvers.items()}
for _first in "-+0123456789.":
    _Loader.yaml_implicit_resolvers[_first] = [
        r for r in _Loader.yaml_implicit_resolvers.get(_first, []) if r[0] != "tag:yaml.org,2002:float"
    ]
    _Loader.yaml_implicit_resolvers[_first].insert(0, ("tag:yaml.org,2002:float", _FLOAT))


def _construct_mapping(loader: _Loader, node: yaml.MappingNode, deep: bool = False) -> dict:
    seen = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        if key in seen:
            raise yaml.constructor.ConstructorError(None, None, f"duplicate key {key!r}", key_node.start_mark)
        seen.add(key)
    return loader.construct_mapping(node, deep=deep)


_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def parse_yaml(text: str, what: str = "YAML") -> Any:
    """The data of YAML ``text`` (safe loader, YAML 1.2 floats, duplicate keys are errors)."""
    try:
        return yaml.load(text, Loader=_Loader)  # noqa: S506 (a SafeLoader subclass)
    except yaml.YAMLError as err:
        raise ConfigError(f"{what} is not valid YAML: {err}") from None


def load_yaml(path: str | Path, what: str = "file") -> Any:
    """The data of the YAML file at ``path``; an unreadable or invalid file is a :class:`ConfigError`."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as err:
        raise ConfigError(f"cannot read {what} {path}: {err.strerror or err}") from None
    return parse_yaml(text, f"{what} {path}")


# -- "module:attr" names -------------------------------------------------------------------------------------------

TARGET_FORMAT = "expected 'module:attr' (e.g. baselines.geometric:GeometricLee)"


def split_target(target: str) -> tuple[str, str]:
    """``"module:attr"`` -> ``("module", "attr")`` (both dotted identifiers), else a ValueError."""
    module, sep, attr = target.partition(":") if isinstance(target, str) else ("", "", "")
    if not sep or not all(p.isidentifier() for p in [*module.split("."), *attr.split(".")]):
        raise ValueError(f"{TARGET_FORMAT}, got {target!r}")
    return module, attr


def unknown_names(what: str, given: Sequence[str], valid: Sequence[str], valid_are: str) -> str | None:
    """The message for the names of ``given`` not in ``valid``, with the nearest valid name of each typo and the
    valid ones (the first 20), or None if all are valid: ``unknown_names("task", ["nominl"], names, "the suite's
    tasks")`` is ``unknown task 'nominl' (did you mean 'nominal'?); the suite's tasks: nominal, ...``."""
    unknown = [n for n in dict.fromkeys(given) if n not in valid]
    if not unknown:
        return None
    guesses = [m for n in unknown for m in difflib.get_close_matches(n, valid, n=1)]
    guess = f" (did you mean {', '.join(map(repr, guesses))}?)" if guesses else ""
    listing = ", ".join(valid[:20]) + (f" and {len(valid) - 20} more" if len(valid) > 20 else "")
    return f"unknown {what} {', '.join(map(repr, unknown))}{guess}; {valid_are}: {listing or '(none)'}"


def resolve_target(target: str) -> Any:
    """Import ``"module:attr"`` (``attr`` may be dotted), as Gymnasium resolves entry points; a ValueError names
    what failed: the format, the module's import (with its error), or the attribute (with the module's public
    callables, the nearest first)."""
    module_name, attr = split_target(target)
    try:
        module = importlib.import_module(module_name)
    except Exception as err:  # any failure while importing the named module
        raise ValueError(f"cannot import module {module_name!r} ({type(err).__name__}: {err})") from None
    obj: Any = module
    for part in attr.split("."):
        if not hasattr(obj, part):
            names = sorted(n for n in vars(module) if not n.startswith("_") and callable(vars(module)[n]))
            valid_are = f"the public callables of module {module_name!r}"
            raise ValueError(unknown_names("attribute", [attr], names, valid_are))
        obj = getattr(obj, part)
    return obj


def build_from_env(obj: Any, env: Any, kwargs: Mapping[str, Any] | None = None) -> Any:
    """The policy that ``obj`` (e.g. what :func:`resolve_target` returned) builds for ``env``: an object with
    ``from_env`` (a ``baselines`` controller class) is built by ``obj.from_env(env, **kwargs)``, else ``obj`` is a
    factory, called ``obj(env, **kwargs)``. The one rule of the leaderboard's entrants
    (:func:`quad_env.benchmark.prepare`) and the residual's base (:func:`quad_env.wrappers.make_base`)."""
    kwargs = dict(kwargs or {})
    if hasattr(obj, "from_env"):
        return obj.from_env(env, **kwargs)
    return obj(env, **kwargs)
