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

__all__ = ["MODES", "ResidualOptions", "STRUCTURED_DIM", "STRUCTURED_LAYOUT", "STRUCTURED_PARTS"]

Mode = Literal["torque", "structured"]
MODES: tuple[str, ...] = typing.get_args(Mode)
"""The residual modes (:mod:`quad_env.wrappers`)."""

STRUCTURED_PARTS: dict[str, int] = {"gain_scale": 6, "inertia_scale": 3, "observer_scale": 4, "torque": 3}
"""The parts a structured residual may have, in their order, and their sizes: the gains' multipliers (6: the
attitude gain's rows, then the rate gain's) and the inertia model's (3), as ``baselines.base.Controller.structured``
takes them, always; the disturbance observer's (4: its bandwidth, then its per-axis bound) with
``observer_range > 1``; an added normalized torque (3) with ``torque_scale > 0``."""

STRUCTURED_LAYOUT: dict[str, slice] = {"gain_scale": slice(0, 6), "inertia_scale": slice(6, 9)}
"""Where each multiplier sits in a structured residual without the optional parts
(:meth:`ResidualOptions.structured_layout` gives any residual's)."""

STRUCTURED_DIM = STRUCTURED_LAYOUT["inertia_scale"].stop
"""Entries of a structured residual without the optional parts."""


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
    # structured mode, optional parts: 4 more entries, the base's disturbance observer's bandwidth and per-axis
    # bound multiplied by factors in [1/observer_range, observer_range] (1: not acted on; the base needs an
    # observer); 3 more, a normalized torque torque_scale * clip(r, -1, 1) added to the structured action (0: none)
    observer_range: Annotated[pydantic.FiniteFloat, _SCALAR, _within(1, 10)] = 1.0
    torque_scale: Annotated[pydantic.FiniteFloat, _SCALAR, _within(0, 1)] = 0.0
    # the history also holds the env action applied after each of those observations (3 more entries per step)
    history_actions: Annotated[bool, _SCALAR] = False

    @pydantic.model_validator(mode="after")
    def _structured_parts(self) -> ResidualOptions:
        if self.mode != "structured" and (self.observer_range != 1.0 or self.torque_scale != 0.0):
            raise PydanticCustomError(
                "structured_only", "observer_range and torque_scale act in mode 'structured' only (leave them 1, 0)"
            )
        if self.history_actions and self.history == 0:
            raise PydanticCustomError("history_actions", "history_actions needs history >= 1")
        return self

    def structured_layout(self) -> dict[str, slice]:
        """Where each part of a structured residual sits (:data:`STRUCTURED_PARTS`; the optional ones only if
        on)."""
        on = {"observer_scale": self.observer_range > 1.0, "torque": self.torque_scale > 0.0}
        layout, start = {}, 0
        for name, size in STRUCTURED_PARTS.items():
            if on.get(name, True):
                layout[name] = slice(start, start + size)
                start += size
        return layout

    @property
    def action_dim(self) -> int:
        """Entries of the residual: 3 in torque mode; in structured mode 9, plus 4 with the observer's multipliers,
        plus 3 with the added torque."""
        if self.mode == "torque":
            return 3
        return max(s.stop for s in self.structured_layout().values())

    @classmethod
    def of(cls, options: Mapping[str, Any]) -> ResidualOptions:
        """``options`` (keyword arguments of a residual wrapper) validated; a :class:`quad_env.schema.ConfigError`
        (a ``ValueError``) headed ``residual options`` names each bad or unknown one, with the allowed range."""
        return validate(cls, dict(options), "residual options")

    def option_values(self) -> dict[str, Any]:
        """The options as keyword arguments of the residual wrappers (a subclass's other fields left out)."""
        return {name: getattr(self, name) for name in ResidualOptions.model_fields}
