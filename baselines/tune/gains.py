"""What is tuned: a :class:`Gain` (its bounds, unit, the keyword it sets, its axes and initial step), the gain
groups the controllers share, and :data:`CONTROLLERS`, each tunable controller with its policy, its suite entrants
and its gains (the table in :mod:`baselines.tune`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from baselines.tune.errors import TuneError


@dataclass(frozen=True)
class Gain:
    """A tuned value: searched in log space within ``[low, high]``, the initial simplex ``factor`` times the start.

    ``name`` is its name in the output's metadata; ``target`` the keyword argument it sets (default ``name``), a
    dotted path for an option inside a mapping (``"attitude_filter.rate_cutoff"``); ``axes`` the components of a
    per-axis keyword (N m per axis, ``(x, y, z)``) that take the value, e.g. ``(0, 1)`` for roll and pitch: the other
    components keep the start's."""

    name: str
    low: float
    high: float
    unit: str = ""
    target: str = ""
    axes: tuple[int, ...] = ()
    factor: float = 1.35  # the initial simplex's step from the start: x factor (log factor in x)

    @property
    def path(self) -> list[str]:
        return (self.target or self.name).split(".")

    def read(self, kwargs: Mapping[str, Any]) -> float | None:
        """The value of this gain in ``kwargs`` (the first of its axes), or None where ``kwargs`` does not set it."""
        value: Any = kwargs
        for key in self.path:
            if not isinstance(value, Mapping) or key not in value:
                return None
            value = value[key]
        if self.axes:
            value = np.broadcast_to(np.asarray(value, dtype=float), (3,))[self.axes[0]]
        return float(value)

    def write(self, kwargs: dict[str, Any], value: float) -> None:
        """Set this gain to ``value`` in ``kwargs`` (in place; nested mappings and per-axis lists are copied)."""
        *outer, last = self.path
        node = kwargs
        for key in outer:
            node[key] = dict(node.get(key) or {})
            node = node[key]
        if self.axes:
            current = node.get(last)
            if current is None:
                raise TuneError(f"gain {self.name!r}: the start kwargs set no {'.'.join(self.path)} to take axes from")
            vector = [float(v) for v in np.broadcast_to(np.asarray(current, dtype=float), (3,))]
            for axis in self.axes:
                vector[axis] = float(value)
            node[last] = vector
        else:
            node[last] = float(value)


ROLL_PITCH, YAW = (0, 1), (2,)
"""The axis groups of a per-axis bound: searched as one value for roll and pitch, one for yaw."""


def _bounds(keyword: str) -> tuple[Gain, Gain]:
    """The per-axis-group gains of ``integral_bound`` or ``observer_bound`` (N m): the rotors' roll and pitch
    authority is about 60 times their yaw authority (about 0.034 N m at hover)."""
    return (
        Gain(f"{keyword}_roll_pitch", 0.02, 2.0, "N m", keyword, ROLL_PITCH, factor=4.0),
        Gain(f"{keyword}_yaw", 0.001, 0.1, "N m", keyword, YAW, factor=2.0),
    )


FILTER_GAINS = (
    Gain("attitude_cutoff", 1.0, 100.0, "rad/s", "attitude_filter.attitude_cutoff", factor=2.0),
    Gain("rate_cutoff", 4.0, 400.0, "rad/s", "attitude_filter.rate_cutoff", factor=2.0),
)
"""The complementary filter's cutoffs (baselines.filters), for an entrant whose kwargs set ``attitude_filter``."""


@dataclass(frozen=True)
class ControllerSpec:
    """A tunable controller: its policy, the suite entrants it belongs to and the gains searched."""

    name: str  # also the output file's stem
    policy: str  # "module:attr", as in the suite
    published_entrant: str  # the suite's untuned entrant: its kwargs are the start point
    tuned_entrant: str  # the suite's entrant whose kwargs_file this writes
    gains: tuple[Gain, ...]


PD_GAINS = (Gain("eta", 2.0, 40.0, "rad/s"), Gain("xi", 0.3, 3.0))
GEOMETRIC_GAINS = (Gain("k_R", 1.0, 100.0, "N m"), Gain("k_Omega", 0.3, 30.0, "N m s"))
INTEGRAL_GAINS = (Gain("ki", 0.5, 40.0, "1/s"), *_bounds("integral_bound"))
OBSERVER_GAINS = (Gain("observer_bandwidth", 0.5, 50.0, "rad/s"), *_bounds("observer_bound"))
"""The gains of the laws and of their options (:mod:`baselines.integral`), shared by the controllers below."""

_PD, _GEOMETRIC = "baselines.pd_compensator:PDCompensator", "baselines.geometric:GeometricLee"


def _spec(name: str, policy: str, published: str, tuned: str, *gains: Gain) -> tuple[str, ControllerSpec]:
    return name, ControllerSpec(name, policy, published, tuned, gains)


CONTROLLERS: dict[str, ControllerSpec] = dict(
    [
        _spec("pd_compensator", _PD, "pd_paper", "pd_tuned", *PD_GAINS),
        _spec("geometric", _GEOMETRIC, "geometric", "geometric_tuned", *GEOMETRIC_GAINS),
        _spec(
            "adaptive", "baselines.adaptive:AdaptiveGeometric", "adaptive", "adaptive_tuned",
            Gain("c", 1.0, 40.0, "1/s"), Gain("k_s", 1.0, 40.0, "1/s"), Gain("gamma", 0.05, 20.0, "kg m^2 s^2"),
        ),
        # The variants that reject constant disturbances (baselines.integral): their bounds are searched too, per
        # axis group; INDI, MPC and the noise-scheduled PD.
        _spec("pd_integral", _PD, "pd_integral", "pd_integral_tuned", *PD_GAINS, *INTEGRAL_GAINS),
        _spec("pd_observer", _PD, "pd_observer", "pd_observer_tuned", *PD_GAINS, *OBSERVER_GAINS),
        _spec(
            "pd_observer_filtered", _PD, "pd_observer_filtered", "pd_observer_filtered_tuned",
            *PD_GAINS, *OBSERVER_GAINS, *FILTER_GAINS,
        ),
        _spec(
            "geometric_integral", _GEOMETRIC, "geometric_integral", "geometric_integral_tuned",
            *GEOMETRIC_GAINS, *INTEGRAL_GAINS,
        ),
        _spec(
            "geometric_observer", _GEOMETRIC, "geometric_observer", "geometric_observer_tuned",
            *GEOMETRIC_GAINS, *OBSERVER_GAINS,
        ),
        _spec(
            "indi", "baselines.indi:INDI", "indi", "indi_tuned", *PD_GAINS,
            Gain("filter_cutoff", 4.0, 150.0, "rad/s", factor=2.0),
            Gain("actuator_time_constant", 0.002, 0.1, "s", factor=2.0),
            Gain("yaw_authority", 0.005, 0.1, "N m", factor=2.0),
        ),
        _spec("mpc", "baselines.mpc:MPC", "mpc", "mpc_tuned", PD_GAINS[0], Gain("xi", 0.71, 3.0), *OBSERVER_GAINS),
        _spec(
            "pd_scheduled", "baselines.scheduled:ScheduledPD", "pd_scheduled", "pd_scheduled_tuned",
            Gain("eta_high", 8.0, 60.0, "rad/s"), Gain("eta_low", 2.0, 16.0, "rad/s"), Gain("xi", 0.3, 3.0),
            Gain("attitude_noise_ref", 1e-4, 1e-2, "rad"), Gain("rate_noise_ref", 4e-4, 4e-2, "rad/s"),
        ),
    ]
)  # fmt: skip
