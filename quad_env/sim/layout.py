"""The simulator's memory layout: every packed buffer the kernels read or write, as named fields.

Each layout is generated from one field list, here, and nowhere else: a layout of :func:`fields` is a namedtuple
of :class:`Field` (where a named array starts in a flat buffer, its shape), one of :func:`rows` a namedtuple of
row indices. Compiled code reads them as constants (numba freezes global namedtuples), so ``STATE.Omega`` costs
nothing at run time, and no code inside or outside this package indexes a buffer by a written-out number.

Per-env buffers hold field by field ``(N, *shape)`` C-contiguous arrays: field ``f`` of ``n`` envs is
``buf[f.start * n : f.stop * n].reshape((n, *f.shape))`` (:func:`view` in compiled code, :func:`views` in numpy).
One buffer is one kernel argument instead of many (each array argument costs about 70 ns to pass).

Adding a plant feature's data: a field in the list of its layout (:data:`STATE` for per-env state, :data:`PARAMS`
for per-task constants, :data:`STEP_OUT` for per-step results), then the kernel that uses it by name.
"""

from __future__ import annotations

import math
from collections import namedtuple
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from quad_env.sim.jit import inline_kernel

__all__ = [
    "Field",
    "fields",
    "rows",
    "size",
    "view",
    "views",
    "MAX_TERMS",
    "MAX_IMPULSES",
    "LIQUID",
    "ACTUATOR",
    "DISTURBANCE",
    "STATE",
    "COUNTERS",
    "PARAMS",
    "REWARD_WEIGHTS",
    "OBS",
    "SYM_ROWS",
    "SYM_COLS",
    "STEP_OUT",
    "TORQUES",
    "FLAGS",
    "StepConfig",
]


class Field(NamedTuple):
    """A named array inside a flat buffer: entries ``start ... stop - 1`` (per env), of shape ``shape``."""

    start: int
    stop: int
    shape: tuple


def fields(name: str, spec: Sequence[tuple[str, tuple[int, ...]]]):
    """A namedtuple ``name`` of :class:`Field`, one per ``(field, shape)`` of ``spec``, packed in that order."""
    out, start = {}, 0
    for field, shape in spec:
        stop = start + math.prod(shape)
        out[field] = Field(start, stop, tuple(shape))
        start = stop
    return namedtuple(name, list(out))(**out)


def rows(name: str, names: Sequence[str]):
    """A namedtuple ``name`` of the indices ``0, 1, ...`` of ``names``: rows of a ``(len(names), N)`` array."""
    return namedtuple(name, list(names))(*range(len(names)))


def size(layout) -> int:
    """Entries per env of a :func:`fields` layout (or rows of a :func:`rows` one)."""
    last = layout[-1]
    return last.stop if isinstance(last, Field) else len(layout)


@inline_kernel
def view(buf, n, field):
    """Field ``field`` of ``n`` envs in the flat buffer ``buf``, as an ``(n, *field.shape)`` view (compiled)."""
    return buf[field.start * n : field.stop * n].reshape((n,) + field.shape)


def views(buf: np.ndarray, n: int, layout) -> dict[str, np.ndarray]:
    """Every field of ``layout`` in ``buf`` for ``n`` envs, as named ``(n, *shape)`` views (numpy)."""
    return {name: buf[f.start * n : f.stop * n].reshape((n, *f.shape)) for name, f in layout._asdict().items()}


# -- per-episode parameters ----------------------------------------------------------------------------------------

MAX_TERMS = 6
"""Sine terms per axis a reference may have (the state holds this many; ``COUNTERS.ref_terms`` are in use)."""

MAX_IMPULSES = 8
"""Random impulses an episode's disturbance may have (the state holds this many start times and torques)."""

LIQUID = rows("Liquid", ["mass", "r_max", "tau", "omega", "phase", "height", "radius", "start"])
"""A liquid payload's parameters (kg, m, s, rad/s, rad, m, m, s; see ``quad_env.inertia.liquid_inertia``)."""

ACTUATOR = rows(
    "Actuator", ["thrust", "thrust_coeff", "arm", "drag_ratio", "speed_sq_low", "speed_sq_high", "yaw_decay"]
)
"""The rotor model's constants: hover thrust (N), b, d, k / b (eq 11), squared speed limits ((rad/s)^2) and the
yaw torque low-pass's decay per physics step (0: no filter). The lag is an episode's (``STATE.lag_decay``)."""

DISTURBANCE = fields(
    "Disturbance",
    [
        ("constant", (3,)),  # N m
        ("amplitude", (3,)),  # N m, of the sine
        ("frequency", (3,)),  # rad/s
        ("phase", (3,)),  # rad
        ("pulse_start", (MAX_IMPULSES,)),  # s, inf: no pulse
        ("pulse_torque", (MAX_IMPULSES, 3)),  # N m
        ("gust_start", ()),  # s, when the gust (a step of the external torque) starts; inf: none
        ("gust_torque", (3,)),  # N m, held from gust_start on
    ],
)
"""An episode's external torque parameters (see ``quad_env.tasks.Disturbance``)."""

# -- what the control step reads and writes ------------------------------------------------------------------------

STATE = fields(
    "State",
    [
        ("R", (3, 3)),  # attitude, body -> inertial
        ("Omega", (3,)),  # rad/s, body rates
        ("time", ()),  # s, since the episode began
        ("J_static", (3, 3)),  # kg m^2, plant inertia without the liquid
        ("liquid", (len(LIQUID),)),  # LIQUID
        ("disturbance", (size(DISTURBANCE),)),  # DISTURBANCE
        ("rotor_speed", (4,)),  # rad/s, actuator model state
        ("yaw_torque", ()),  # N m, the low-passed yaw torque command the mixer allocates (ACTUATOR.yaw_decay)
        ("lag_decay", ()),  # the rotors' first-order lag: decay per physics step, exp(-h / time_constant)
        ("latency", ()),  # physics steps between a command and its effect (whole; < the queue's length; from ms)
        ("fault_time", ()),  # s, from when the rotors have rotor_efficiency (inf: never)
        ("rotor_efficiency", (4,)),  # the rotors' efficiencies (thrust and drag per squared speed) after the fault
        ("payload_time", ()),  # s, the payload changes at the first control step from then on (inf: never)
        ("J_after", (3, 3)),  # kg m^2, J_static after the payload change
        ("ref_offset", (3,)),  # rad; zeta_d(t) = offset + sum_k amplitude_k sin(omega_k t + phase_k)
        ("ref_amplitude", (3, MAX_TERMS)),  # rad
        ("ref_omega", (3, MAX_TERMS)),  # rad/s
        ("ref_phase", (3, MAX_TERMS)),  # rad
        ("sensor_bias", (6,)),  # attitude (rad) and rate (rad/s) biases
        ("noise_std", (2,)),  # attitude (rad) and rate (rad/s) white noise standard deviations
        ("noise", (6,)),  # standard-normal draws of the current observation's white noise
    ],
)
"""The per-env float64 state of the control step, one buffer of ``size(STATE) * N`` entries."""

COUNTERS = rows("Counters", ["steps", "env_index", "ref_terms"])
"""The per-env int64 rows of one ``(3, N)`` buffer: control steps taken, ``arange(N)``, sine terms in use."""

REWARD_WEIGHTS = rows("RewardWeights", ["tracking", "rate", "effort", "termination"])
"""The reward terms' weights, in the order of ``quad_env.core.RewardWeights``."""

OBS = fields(
    "Observation",
    [
        ("zeta", (3,)),  # rad, attitude, the branch nearest zeta_d
        ("Omega", (3,)),  # rad/s, body rates
        ("zeta_d", (3,)),  # rad, reference attitude
        ("Omega_d", (3,)),  # rad/s, desired body rates (eq 41)
        ("Omega_d_dot", (3,)),  # rad/s^2, their derivative (feedforward)
        ("J", (6,)),  # kg m^2, privileged: true plant inertia (xx, yy, zz, xy, xz, yz)
        ("J_dot", (6,)),  # kg m^2/s, privileged: its time derivative
        ("disturbance", (3,)),  # N m, privileged: the external torque acting now
        ("rotor_efficiency", (4,)),  # privileged: each rotor's efficiency from now on (1: intact; a fault lowers one)
    ],
)
"""The observation vector; the entries from ``J`` on are there with ``privileged=True`` only."""

SYM_ROWS, SYM_COLS = (0, 1, 2, 0, 0, 1), (0, 1, 2, 1, 2, 2)
"""The entries (xx, yy, zz, xy, xz, yz) of a symmetric 3 x 3 matrix in six numbers (``OBS.J``, ``OBS.J_dot``)."""

PARAMS = fields(
    "Params",
    [
        ("max_torque", (3,)),  # N m per axis: torque = clip(action, -1, 1) * max_torque
        ("actuator", (len(ACTUATOR),)),  # ACTUATOR
        ("weights", (len(REWARD_WEIGHTS),)),  # REWARD_WEIGHTS
        ("obs_low", (0,)),  # then the observation's bounds: low (obs_dim entries), high (obs_dim)
    ],
)
"""The per-task float64 constants of the control step, one buffer: these, then the observation bounds."""

STEP_OUT = rows(
    "StepOut",
    [
        "reward_tracking",
        "reward_rate",
        "reward_effort",
        "reward_termination",
        "reward",  # the sum of the terms: the rows before this one
        "error_function",  # eq 69
        "geodesic_angle",  # rad
        "rate_error",  # rad/s, |Omega - Omega_d|
        "time",  # s, at the step's end
    ],
)
"""The float64 results of a control step, rows of a ``(len(STEP_OUT), N)`` array."""

TORQUES = rows("Torques", ["torque_command", "torque", "disturbance_torque"])
"""The torques of a control step (N m), ``(3, N, 3)``: commanded, applied by the plant (mean over the step) and
external (mean)."""

FLAGS = rows("Flags", ["terminated", "actuator_saturated", "truncated", "pending"])
"""The boolean results of a control step, rows of a ``(4, N)`` array; ``pending``: blocks left for the exact
integrator (see ``quad_env.sim.integrator``)."""


class StepConfig(NamedTuple):
    """The scalar settings of a task's control step (one argument of the compiled step)."""

    n_sub: int  # physics steps per control step
    h: float  # s, physics step
    actuator_on: bool  # the rotor model (PARAMS.actuator) is between the command and the plant
    disturbance_on: bool  # the external torque (STATE.disturbance) acts
    payload_change_on: bool  # the payload changes within the episode (STATE.payload_time, STATE.J_after)
    payload_release: bool  # the change lets the payload go (Omega continuous), else grasps it (J Omega conserved)
    impulse_duration: float  # s, of each disturbance pulse
    noise_on: bool  # the observation is measured with noise and bias (STATE.noise, STATE.sensor_bias)
    privileged: bool  # the observation has the true inertia and the external torque (OBS.J on)
    max_rate: float  # rad/s, |Omega| above it terminates
    max_error_angle: float  # rad, an attitude error above it terminates (inf: never)

    @classmethod
    def plant_only(cls, n_sub: int, h: float) -> StepConfig:
        """The settings of a bare plant: ``n_sub`` steps of ``h`` s, no optional model, no termination bounds."""
        off = dict(actuator_on=False, disturbance_on=False, payload_change_on=False, payload_release=False,
                   noise_on=False, privileged=False)  # fmt: skip
        return cls(n_sub=n_sub, h=h, impulse_duration=0.02, max_rate=np.inf, max_error_angle=np.inf, **off)
