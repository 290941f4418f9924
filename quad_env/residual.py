"""The options of a residual policy, declared once: :class:`ResidualOptions`.

The residual wrappers (:mod:`quad_env.wrappers`: ``ResidualTransform``, ``ResidualActionWrapper``,
``ResidualWrapper``) take these options as keyword arguments and validate them with this model; a training
config's ``residual`` section (``train.config.ResidualConfig``) is this model plus the base controller's fields.
So each option has one default and one allowed range, both written in its field below, and a bad value is an
error naming the option and the range: from a wrapper a ``ValueError`` (:class:`quad_env.schema.ConfigError`,
headed ``residual options``), from a config a config error naming ``residual.<option>``.
"""

from __future__ import annotations

import typing
from collections.abc import Mapping
from typing import Annotated, Any, Literal

import numpy as np
import pydantic
from pydantic_core import PydanticCustomError

from quad_env.schema import StrictModel, validate

__all__ = ["MODES", "ResidualOptions", "STRUCTURED_LAYOUT", "STRUCTURED_DIM"]

Mode = Literal["torque", "structured"]
MODES: tuple[str, ...] = typing.get_args(Mode)
"""The residual modes (:mod:`quad_env.wrappers`)."""

STRUCTURED_LAYOUT: dict[str, slice] = {"gain_scale": slice(0, 6), "inertia_scale": slice(6, 9)}
"""Where each multiplier sits in a structured residual: the gains' (6: the attitude gain's rows, then the rate
gain's) and the inertia model's (3), as ``baselines.base.Controller.structured`` takes them."""

STRUCTURED_DIM = STRUCTURED_LAYOUT["inertia_scale"].stop
"""Entries of a structured residual."""


def _python_scalar(value: Any) -> Any:
    """A numpy scalar as the Python scalar it holds (the strict types then judge it: ``np.bool_`` is no number)."""
    return value.item() if isinstance(value, np.generic) else value


def _within(lo: float, hi: float, *, lo_open: bool = False) -> Any:
    """Field metadata: a number in ``[lo, hi]`` (``(lo, hi]`` if ``lo_open``); else an error stating the range."""
    interval = f"{'(' if lo_open else '['}{lo}, {hi}]"

    def check(value: Any) -> Any:
        if (value > lo if lo_open else value >= lo) and value <= hi:
            return value
        raise PydanticCustomError("range", f"must lie in {interval}")

    return pydantic.AfterValidator(check)


_SCALAR = pydantic.BeforeValidator(_python_scalar)
Multiplier = Annotated[pydantic.FiniteFloat, _SCALAR, _within(1, 10, lo_open=True)]


class ResidualOptions(StrictModel):
    """How a residual policy's output becomes the env action, and what its observation holds (the modes and the
    observation's layout: :mod:`quad_env.wrappers`). Immutable once validated."""

    # torque mode: the env action is clip(base + scale * clip(r, -1, 1), -1, 1), so the residual moves each
    # normalized torque by at most `scale` (unused in structured mode)
    scale: Annotated[pydantic.FiniteFloat, _SCALAR, _within(0, 1, lo_open=True)] = 0.5
    include_base_action: Annotated[bool, _SCALAR] = False  # append the base action to the observation
    # append the last `history` (zeta - zeta_d, Omega - Omega_d) vectors
    history: Annotated[int, _SCALAR, _within(0, 100)] = 0
    include_base_state: Annotated[bool, _SCALAR] = False  # append the base's own state (observer, integral)
    # "torque": the policy adds scale * r (3) to the base's normalized torque; "structured": it outputs 9 numbers,
    # per-axis multipliers of the base's Kp and Kd (in [1/gain_range, gain_range]) and of its inertia estimate's
    # axes (in [1/inertia_range, inertia_range]); the base must support it
    mode: Mode = "torque"
    gain_range: Multiplier = 2.0
    inertia_range: Multiplier = 1.5

    @classmethod
    def of(cls, options: Mapping[str, Any]) -> ResidualOptions:
        """``options`` (keyword arguments of a residual wrapper) validated; a :class:`quad_env.schema.ConfigError`
        (a ``ValueError``) headed ``residual options`` names each bad or unknown one, with the allowed range."""
        return validate(cls, dict(options), "residual options")

    def option_values(self) -> dict[str, Any]:
        """The options as keyword arguments of the residual wrappers (a subclass's other fields left out)."""
        return {name: getattr(self, name) for name in ResidualOptions.model_fields}
