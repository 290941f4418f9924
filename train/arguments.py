"""Keyword arguments of other code as a YAML mapping, validated against that code's signature without calling it.

A config section that holds keyword arguments of a callable (an SB3 algorithm's constructor, its policy's, the
env's, a base controller's: :mod:`train.callees`) gets a pydantic model built from the callable's signature
(``inspect``) by :func:`arguments_model`: one field per parameter that a YAML value can give, typed by the
parameter's annotation read as a strict YAML type (a tuple is a YAML list, an ``ndarray`` a list, ``float`` a
finite number; a union keeps its YAML-able members and fails as one error). A parameter that only a Python object
can fill (a class, a callable, a schedule) is an error that says so; the callable's own defaults are never
validated nor dumped, so a section holds what the config gives and nothing else. A chain of callables that
forward ``**kwargs`` (a vector env to the core it builds) is one model; keys the last one would take as
``**kwargs`` pass unchecked.

The errors are pydantic errors of the value being validated, which :func:`quad_env.schema.validate` reports by
their dotted keys: :func:`field_error` (one message), :func:`invalid` (messages at keys below the value), and the
field metadata :func:`in_range` (a number in a range, stated in the message).
"""

from __future__ import annotations

import collections.abc
import inspect
import types
import typing
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Annotated, Any, ClassVar, Literal

import pydantic
from pydantic_core import PydanticCustomError

from quad_env.schema import StrictModel

__all__ = [
    "Arguments",
    "arguments_model",
    "arguments_of",
    "check_range",
    "field_error",
    "in_range",
    "invalid",
    "signature",
    "validate_arguments",
]


# -- errors and ranges -------------------------------------------------------------------------------------------------


def field_error(message: str) -> PydanticCustomError:
    """An error of the value being validated (:func:`quad_env.schema.validate` puts its dotted key in front)."""
    return PydanticCustomError("config", message)


def invalid(title: str, errors: Iterable[tuple[tuple[str, ...], str, Any]]) -> pydantic.ValidationError:
    """Errors ``(location, message, value)`` below the value being validated (their keys join its dotted key)."""
    details = [{"type": field_error(message), "loc": loc, "input": value} for loc, message, value in errors]
    return pydantic.ValidationError.from_exception_data(title, details)


def check_range(value: Any, lo: float | None, hi: float | None, lo_open: bool = False, hi_open: bool = False) -> Any:
    """``value`` if it is no number or lies in the range (``None``: unbounded); else an error stating the range."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return value  # (null, strings, lists: the type's business)
    above_lo = lo is None or (value > lo if lo_open else value >= lo)
    if above_lo and (hi is None or (value < hi if hi_open else value <= hi)):
        return value
    if hi is None:
        raise field_error(f"must be {'>' if lo_open else '>='} {lo}")
    if lo is None:
        raise field_error(f"must be {'<' if hi_open else '<='} {hi}")
    raise field_error(f"must lie in {'(' if lo_open else '['}{lo}, {hi}{')' if hi_open else ']'}")


def in_range(lo: float | None = None, hi: float | None = None, *, lo_open: bool = False, hi_open: bool = False) -> Any:
    """Field metadata: a number in the range (null and other types pass to the type check)."""
    return pydantic.AfterValidator(lambda value: check_range(value, lo, hi, lo_open, hi_open))


# -- keyword arguments of other code, checked against its signature ----------------------------------------------------

_PYTHON_ONLY = "classes, callables and schedules cannot be given in YAML"


def _python_object(value: Any) -> Any:
    raise field_error(f"needs a Python object; {_PYTHON_ONLY}")


def _one_error(message: str) -> Callable[[Any, Any], Any]:
    """A wrap validator that reports a failed union as one error (not one per member, keyed by member type)."""

    def check(value: Any, handler: Any) -> Any:
        try:
            return handler(value)
        except pydantic.ValidationError:
            raise field_error(message) from None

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


def signature(fn: Callable[..., Any]) -> inspect.Signature:
    """``fn``'s signature with its annotations evaluated where they can be (else as written)."""
    try:
        return inspect.signature(fn, eval_str=True)
    except (NameError, SyntaxError, TypeError):  # an annotation that does not evaluate: read it as unannotated
        return inspect.signature(fn)


class Arguments(StrictModel):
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
            raise invalid(cls.__name__, errors)
        return data


class _OpenArguments(Arguments):
    """Arguments of a callable that also takes ``**kwargs``: other keys pass unchecked."""

    model_config = pydantic.ConfigDict(extra="allow")


def arguments_model(
    title: str,
    fns: Sequence[Callable[..., Any]],
    *,
    refused: Mapping[str, str],
    overrides: Mapping[str, Any] | None = None,
    checks: Mapping[str, Any] | None = None,
) -> type[Arguments]:
    """The model of the keyword arguments of ``fns``, a chain of callables where each one forwards its
    ``**kwargs`` to the next (the first annotation of a name wins). ``overrides`` replace annotations; ``checks``
    (validators) are added to them; ``refused`` arguments are errors with the reason given."""
    overrides, checks = overrides or {}, checks or {}
    fields: dict[str, Any] = {}
    for fn in fns:
        for p in signature(fn).parameters.values():
            if p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD) or p.name in ("self", *fields, *refused):
                continue
            ann = overrides[p.name] if p.name in overrides else _yaml_type(p.annotation)
            ann = Annotated[Any, pydantic.AfterValidator(_python_object)] if ann is None else ann
            if p.name in checks:
                ann = Annotated[ann, checks[p.name]]
            fields[p.name] = (ann, None if p.default is p.empty else p.default)
    takes_more = not fns or any(p.kind is p.VAR_KEYWORD for p in signature(fns[-1]).parameters.values())
    model = pydantic.create_model(title, __base__=_OpenArguments if takes_more else Arguments, **fields)
    model.refused = dict(refused)
    return model


def validate_arguments(model: type[Arguments], data: dict[str, Any]) -> dict[str, Any]:
    """The given arguments, validated (YAML lists converted to tuples where the callee wants tuples)."""
    return model.model_validate(data).model_dump(exclude_unset=True)


def arguments_of(field: str, model: Callable[[Any], type[Arguments]]) -> Any:
    """Field metadata: keyword arguments validated by ``model(value of the earlier field)`` (unchecked if that
    field is invalid: its own error says why)."""

    def check(kwargs: dict[str, Any], info: pydantic.ValidationInfo) -> dict[str, Any]:
        return validate_arguments(model(info.data[field]), kwargs) if field in info.data else kwargs

    return pydantic.AfterValidator(check)
