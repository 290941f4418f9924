"""Tasks: distributions over episodes (payload, modelling error, reference, initial error), and named presets.

A :class:`Task` is a frozen description; :meth:`Task.sample` draws one :class:`Episode` from a
``numpy.random.Generator``, always in the same order, so a seed fixes the episode (:meth:`Task.sample_many` draws
one from each of several generators at once, the same episodes). Nested overrides come as plain
mappings (from ``reset(options=...)`` or YAML): :meth:`Task.replace` rejects unknown keys by name.

Modelling error (eq 71, ``P_control = 0.8 P_quadrotor``) is split in two fields:

* ``nominal_factor``: the inertia that controllers are told is ``nominal_factor * J0`` (fixed for a task; the
  paper's Sim 4 uses 0.8), exposed by the env as ``nominal_inertia``;
* ``inertia_scale``: the plant's own inertia without payload is ``s * J0`` with ``s`` drawn per episode from this
  range, so the controller's model is off by a random factor it is not told.
"""

from __future__ import annotations

import dataclasses
import operator
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from quad_env import inertia, references
from quad_env.events import EVENTS
from quad_env.schema import flag, number, real
from quad_env.sim import layout
from quad_env.sim.layout import MAX_IMPULSES, MAX_TERMS
from quad_env.sim.references import initial_state

__all__ = [
    "GRAVITY",
    "PayloadDist",
    "ReferenceDist",
    "InitialDist",
    "Task",
    "YAW_CUTOFF",
    "Episode",
    "ActuatorModel",
    "SensorNoise",
    "Disturbance",
    "PRESETS",
    "get_task",
    "MAX_TERMS",
    "MAX_REFERENCE_RATE",
]

GRAVITY = 9.81
"""m/s^2: the weight the rotors carry at hover is ``mass * GRAVITY``."""

MAX_REFERENCE_RATE = 10.0
"""Upper bound on |dzeta_d/dt| (rad/s) that a task's reference may have."""

MAX_REFERENCE_ANGLE = 1.5 * np.pi
"""Upper bound on |zeta_d| (rad) of every task's reference. Exponential coordinates stretch a rotation error
perpendicular to zeta_d by ``|Jr^-1(zeta_d)| = (t/2) / |sin(t/2)|``, ``t = |zeta_d|`` (eq 14), which grows without
bound towards 2 pi, where Jr^-1 is singular. A controller that works in these coordinates, as the paper's does, then
sees a small attitude error as a large ``zeta_e`` outside its linearization: at t = 5.78 rad the paper's PD loses a
constant hold from a 0.3 rad initial error, while a controller on SO(3) (Lee et al.'s) holds it. At 3 pi / 2 the
stretch is at most 3.3 and the paper's PD holds a constant reference from initial errors up to 1 rad
(``tests/test_tasks.py``)."""

PAYLOAD_KINDS = ("none", "scenario", "box", "random_box", "liquid", "random_liquid", "random")
PAYLOAD_CHANGES = ("none", "pickup", "drop")
REFERENCE_KINDS = ("paper", "pitch90", "through_pi", "sinusoid", "hold", "random_smooth")


def _range(name: str, value: Any, low: float, high: float, unit: str) -> tuple[float, float]:
    """Validate a (lo, hi) range inside [low, high]."""
    try:
        lo, hi = value
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a pair (low, high), got {value!r}") from None
    lo, hi = number(f"{name}[0]", lo), number(f"{name}[1]", hi)
    if not (np.isfinite(lo) and np.isfinite(hi) and low <= lo <= hi <= high):
        raise ValueError(f"{name} must satisfy {low} <= low <= high <= {high} {unit}, got ({lo}, {hi})")
    return lo, hi


def _level(name: str, value: Any, low: float, high: float, unit: str = "") -> float | tuple[float, float]:
    """A level that is either one value or a range ``(low, high)`` drawn from per episode, validated inside
    ``[low, high]``: a number stays a number (so a task's description, and the suite digest, stay as they were)."""
    if isinstance(value, Sequence | np.ndarray) and not isinstance(value, str):
        return _range(name, value, low, high, unit)
    return real(name, value, low, high, unit)


def _bounds(level: float | tuple[float, float]) -> tuple[float, float]:
    """``(low, high)`` of a :func:`_level` (a single value is ``(value, value)``)."""
    return level if isinstance(level, tuple) else (level, level)


def _draw_level(bounds: tuple[float, float], rngs: Sequence[np.random.Generator]) -> float | np.ndarray:
    """One value of a level with these bounds per generator: a uniform draw from each if the range has a positive
    width, else the value itself (no draw; it broadcasts where it is stored)."""
    lo, hi = bounds
    if hi == lo:
        return lo
    return _within(bounds, np.array([rng.random() for rng in rngs]))


def _within(pair: tuple[float, float], u: float | np.ndarray) -> float | np.ndarray:
    """Uniform draws ``u`` in [0, 1) mapped into ``pair = (low, high)`` as numpy's ``uniform`` maps them:
    ``low + (high - low) * u``, the same numbers."""
    lo, hi = pair
    return lo + (hi - lo) * u


def _choice(name: str, value: Any, options: tuple[str, ...]) -> str:
    if value not in options:
        raise ValueError(f"{name} must be one of {options}, got {value!r}")
    return value


_CHECKS = {"range": _range, "real": real, "level": _level, "flag": flag, "choice": _choice}
"""The validations a field can declare (:func:`checked`): each takes the field's dotted name, its value and the
declared arguments, and returns the value to keep (or raises a ValueError naming the field and its range)."""


def checked(default: Any, kind: str, *args: Any) -> Any:
    """A dataclass field with its validation: ``kind`` (a key of :data:`_CHECKS`: ``"range"`` a pair in ``[low,
    high]``, ``"real"`` a number in ``[low, high]``, ``"level"`` either, ``"flag"`` a boolean, ``"choice"`` one
    of ``options``) and its arguments (``low, high, unit`` or ``options``), run by :func:`_check_fields`."""
    return field(default=default, metadata={"check": (kind, args)})


def _check_fields(obj: Any, prefix: str) -> None:
    """Validate every :func:`checked` field of the dataclass ``obj``, in declaration order, and keep the validated
    values; the fields are named ``<prefix>.<field>`` in errors (``prefix`` empty: the field's name)."""
    for f in dataclasses.fields(obj):
        if "check" in f.metadata:
            kind, args = f.metadata["check"]
            name = f"{prefix}.{f.name}" if prefix else f.name
            object.__setattr__(obj, f.name, _CHECKS[kind](name, getattr(obj, f.name), *args))


def _uniform(rng: np.random.Generator, pair: tuple[float, float]) -> float:
    """``rng.uniform(*pair)``: the same draw, at a third of the cost of its argument handling (episodes are
    sampled at every reset)."""
    return _within(pair, rng.random())


def _replace(obj: Any, overrides: Mapping[str, Any], where: str) -> Any:
    """dataclasses.replace with nested mappings for dataclass fields; unknown keys raise ValueError."""
    if not isinstance(overrides, Mapping):
        raise ValueError(f"{where} overrides must be a mapping, got {type(overrides).__name__}")
    names = {f.name for f in dataclasses.fields(obj)}
    changes = {}
    for key, value in overrides.items():
        if key not in names:
            raise ValueError(f"unknown key {where}.{key}; valid keys: {', '.join(sorted(names))}")
        current = getattr(obj, key)
        if dataclasses.is_dataclass(current) and isinstance(value, Mapping):
            value = _replace(current, value, f"{where}.{key}")
        elif isinstance(current, inertia.LiquidPayload) and isinstance(value, Mapping):
            value = dataclasses.replace(current, **value)
        changes[key] = value
    return dataclasses.replace(obj, **changes)


def _compact_repr(obj: Any) -> str:
    """``Name(field=value, ...)`` of the fields that differ from their defaults. A task's description, and with it
    the benchmark's digest of a suite, then stays the same when a feature is added whose default leaves it off."""
    parts = []
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if f.default is not dataclasses.MISSING:
            default = f.default
        elif f.default_factory is not dataclasses.MISSING:
            default = f.default_factory()
        else:
            default = dataclasses.MISSING
        if default is dataclasses.MISSING or not _same(value, default):
            parts.append(f"{f.name}={value!r}")
    return f"{type(obj).__name__}({', '.join(parts)})"


def _same(a: Any, b: Any) -> bool:
    try:
        return bool(a == b)
    except (TypeError, ValueError):  # (arrays compare elementwise)
        return False


@dataclass(frozen=True)
class PayloadDist:
    """What the vehicle carries in an episode.

    ``kind``:

    * ``"none"``: nothing;
    * ``"scenario"``: the paper's box ``inertia.SCENARIOS[scenario]`` (Sim 3);
    * ``"box"``: the fixed box ``box`` (``(x, y, z, mass)``, m and kg);
    * ``"random_box"``: a box of edge lengths ``size`` placed uniformly inside ``region`` with mass uniform in
      ``mass`` (the paper: a 0.2 m cube, laying positions within [-0.5, 0.5] m, mass up to 0.5 kg);
    * ``"liquid"``: the liquid payload ``liquid`` (moving CoG, Sim 4);
    * ``"random_liquid"``: a liquid with mass in ``mass``, spiral radius in ``liquid_r_max`` (m), drift time
      constant in ``liquid_tau`` (s), CoG angular rate in ``liquid_omega`` (rad/s), random phase;
    * ``"random"``: ``random_liquid`` with probability ``p_liquid``, else ``random_box``.

    ``change``: an event within the episode, for the box kinds (``scenario``, ``box``, ``random_box``):
    ``"pickup"`` (the episode starts without the box and grasps it) or ``"drop"`` (it starts with the box and lets
    it go), at a time uniform in ``change_time`` (s), at the first control step that starts at or after it. Both are
    instantaneous. The grasp is an inelastic collision with a box at rest: the angular momentum ``J Omega`` is
    conserved, so the rates jump to ``J_after^-1 J_before Omega`` and the kinetic energy falls. The release applies
    no impulse: the rates are continuous, the box leaves with its share of the angular momentum, and the body's
    kinetic energy falls by the box's.

    ``slosh_start`` (s, a range; default 0: from the start): another event, for the liquid kinds: the liquid rests
    with its CoG on the body's z axis until a time uniform in this range (at the first control step that starts at
    or after it), then sloshes as from t = 0. J is continuous at the start; its rate steps.
    """

    __repr__ = _compact_repr

    kind: str = checked("none", "choice", PAYLOAD_KINDS)
    scenario: str = checked("scenario1", "choice", tuple(inertia.SCENARIOS))
    box: tuple = ((-0.05, 0.05), (-0.1, 0.1), (0.0, 0.2), 0.5)
    mass: tuple[float, float] = checked(inertia.MASS_RANGE, "range", *inertia.MASS_RANGE, "kg")
    size: tuple[float, float, float] = (0.2, 0.2, 0.2)  # m
    region: tuple = ((-0.5, 0.5), (-0.5, 0.5), (0.0, 0.2))  # m, the box lies inside
    liquid: inertia.LiquidPayload = inertia.SIM4_LIQUID
    liquid_r_max: tuple[float, float] = (0.05, 0.2)  # m; at most POSITION_LIMIT - the liquid's radius
    liquid_tau: tuple[float, float] = checked((2.0, 8.0), "range", 1e-3, 1e3, "s")
    liquid_omega: tuple[float, float] = checked((0.6, 3.0), "range", 0, 50, "rad/s")
    p_liquid: float = checked(0.5, "real", 0.0, 1.0)
    change: str = checked("none", "choice", PAYLOAD_CHANGES)
    change_time: tuple[float, float] = checked((1.0, 9.0), "range", 0.0, 1e4, "s")
    slosh_start: tuple[float, float] = checked((0.0, 0.0), "range", 0.0, 1e4, "s")

    def __post_init__(self) -> None:
        _check_fields(self, "payload")
        lim = inertia.POSITION_LIMIT
        region = tuple(_range(f"payload.region[{i}]", r, -lim, lim, "m") for i, r in enumerate(self.region))
        object.__setattr__(self, "region", region)
        size = tuple(real(f"payload.size[{i}]", s, 0.0, 2 * lim, "m") for i, s in enumerate(self.size))
        if len(size) != 3 or not all(0 < s <= hi - lo for s, (lo, hi) in zip(size, region, strict=True)):
            raise ValueError(f"payload.size must be 3 positive edge lengths that fit in payload.region, got {size}")
        object.__setattr__(self, "size", size)
        try:
            x, y, z, m = self.box
        except (TypeError, ValueError):
            raise ValueError(f"payload.box must be (x, y, z, mass), got {self.box!r}") from None
        inertia.BoxPayload(tuple(x), tuple(y), tuple(z), m)  # validates
        if not isinstance(self.liquid, inertia.LiquidPayload):
            object.__setattr__(self, "liquid", inertia.LiquidPayload(**dict(self.liquid)))
        r_hi = lim - self.liquid.radius
        object.__setattr__(self, "liquid_r_max", _range("payload.liquid_r_max", self.liquid_r_max, 0.0, r_hi, "m"))
        if self.change != "none" and self.kind not in ("scenario", "box", "random_box"):
            raise ValueError(f"payload.change {self.change!r} needs a box payload (scenario, box, random_box)")
        if self.slosh_start[1] > 0 and self.kind not in ("liquid", "random_liquid", "random"):
            raise ValueError(
                f"payload.slosh_start needs a liquid payload (liquid, random_liquid, random), not {self.kind!r}"
            )

    def sample_slosh(self, rngs: Sequence[np.random.Generator]) -> np.ndarray:
        """When each episode's liquid starts to slosh (s; 0: from the start), one draw from each generator if a
        range is given."""
        if self.slosh_start[1] == 0:
            return np.zeros(len(rngs))
        return _within(self.slosh_start, np.array([rng.random() for rng in rngs]))

    def sample_change(self, rngs: Sequence[np.random.Generator]) -> np.ndarray:
        """The time (s) of each episode's payload change (inf: none), one draw from each generator if any."""
        if self.change == "none":
            return np.full(len(rngs), np.inf)
        return _within(self.change_time, np.array([rng.random() for rng in rngs]))

    def sample(self, rngs: Sequence[np.random.Generator]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Draw one payload from each generator: ``(DeltaJ_static (N, 3, 3), liquid parameters (N, 8), payload
        centre (N, 3))``, ``N = len(rngs)``.

        Liquid parameters are ``(mass, r_max, tau, omega, phase, height, radius)`` as in
        :func:`inertia.liquid_inertia`; zero mass (and zero inertia) without a liquid. A generator draws the
        kind (``"random"`` only), then the uniforms of its box or liquid in one call.
        """
        n, kind = len(rngs), self.kind
        dJ, centre = np.zeros((n, 3, 3)), np.zeros((n, 3))
        liquid = np.zeros((n, len(layout.LIQUID)))
        liquid[:, layout.LIQUID.tau] = 1.0  # zero mass (tau = 1 s keeps the formula finite)
        if kind in ("scenario", "box"):
            if kind == "scenario":
                box = inertia.SCENARIOS[self.scenario]
            else:
                x, y, z, m = self.box
                box = inertia.BoxPayload(tuple(x), tuple(y), tuple(z), m)
            dJ[:], centre[:] = box.inertia(), (np.mean(box.x), np.mean(box.y), np.mean(box.z))
            return dJ, liquid, centre
        if kind == "none":
            return dJ, liquid, centre
        if kind == "random":
            with_liquid = np.array([rng.random() < self.p_liquid for rng in rngs])
        else:
            with_liquid = np.full(n, kind in ("liquid", "random_liquid"))
        if not with_liquid.all():  # boxes inside the (checked) region, masses in the (checked) range: valid
            u = np.array([rng.random(4) for rng, wet in zip(rngs, with_liquid, strict=True) if not wet])
            (low, high), size = np.array(self.region).T, np.array(self.size)
            low = low + (high - size - low) * u[:, :3]  # (the draws of four _uniform calls, from one)
            mass = _within(self.mass, u[:, 3])
            dJ[~with_liquid] = inertia.box_inertia_batch(low, low + size, mass)
            centre[~with_liquid] = (low + (low + size)) / 2
        if with_liquid.any():
            liq = self.liquid
            if kind == "liquid":
                params = np.array([liq.mass, liq.r_max, liq.tau, liq.omega, liq.phase])
            else:  # random_liquid: ranges checked in __post_init__
                ranges = (self.mass, self.liquid_r_max, self.liquid_tau, self.liquid_omega, (0, 2 * np.pi))
                u = np.array([rng.random(5) for rng, wet in zip(rngs, with_liquid, strict=True) if wet])
                params = _within(np.array(ranges).T, u)
            L = layout.LIQUID
            liquid[with_liquid, L.mass : L.phase + 1] = params
            liquid[with_liquid, L.height : L.radius + 1] = (liq.height, liq.radius)
            centre[with_liquid] = (0.0, 0.0, liq.height)
        return dJ, liquid, centre


@dataclass(frozen=True)
class ReferenceDist:
    """The reference attitude of an episode: a constructor of :mod:`quad_env.references` and its keyword args.

    ``kind``: ``"paper"`` (:func:`references.paper_tracking`, Sims 1, 3, 4), ``"pitch90"``
    (:func:`references.pitch_through_90`, Sim 2), ``"through_pi"`` (:func:`references.through_pi`),
    ``"sinusoid"`` (:func:`references.sinusoid`), ``"hold"`` (constant attitude ``params["offset"]``, default
    identity) and ``"random_smooth"`` (:func:`references.random_smooth`, drawn per episode). ``time_offset``
    (s, a range) shifts the reference in time by a random amount per episode, so deterministic references start
    at different points of their cycle.
    """

    __repr__ = _compact_repr

    kind: str = checked("paper", "choice", REFERENCE_KINDS)
    params: Mapping[str, Any] = field(default_factory=dict)
    time_offset: tuple[float, float] = checked((0.0, 0.0), "range", 0.0, 1e4, "s")

    def __post_init__(self) -> None:
        _check_fields(self, "reference")
        object.__setattr__(self, "params", dict(self.params))
        # What sample() reuses, checked here: random_smooth's arguments, or the deterministic reference itself.
        cache = self._build()
        object.__setattr__(self, "_cache", cache)
        if self.kind == "random_smooth":
            terms, angle, rate = cache[1], cache[2] * np.sqrt(3), cache[3]  # bounds that random_smooth enforces
        else:
            terms, rate = cache.amplitude.shape[-1], float(cache.max_rate()[0])
            angle = float(np.linalg.norm(np.abs(cache.offset) + np.abs(cache.amplitude).sum(-1)))
        if terms > MAX_TERMS:
            raise ValueError(f"reference has {terms} terms per axis; at most {MAX_TERMS}")
        if rate > MAX_REFERENCE_RATE:
            raise ValueError(f"reference rate bound {rate:.3g} rad/s exceeds {MAX_REFERENCE_RATE} rad/s")
        if angle > MAX_REFERENCE_ANGLE:
            raise ValueError(
                f"reference |zeta_d| may reach {angle:.3g} rad; at most {MAX_REFERENCE_ANGLE:.3g} rad (3 pi / 2: "
                "exponential coordinates degenerate towards 2 pi; see quad_env.tasks.MAX_REFERENCE_ANGLE)"
            )

    def _build(self) -> references.SumOfSines | tuple:
        """The deterministic reference, or for ``random_smooth`` its checked arguments (no draw)."""
        p = self.params
        for key, value in p.items():  # every parameter of every kind is a number or a sequence of numbers
            try:
                finite = bool(np.all(np.isfinite(np.asarray(value, dtype=np.float64))))
            except (TypeError, ValueError):
                finite = False
            if not finite or isinstance(value, bool | str):
                raise ValueError(
                    f"reference.params.{key} (kind {self.kind!r}) must be a finite number or a sequence of them, "
                    f"got {value!r}"
                )
        try:
            if self.kind == "paper":
                return references.paper_tracking(**p)
            if self.kind == "pitch90":
                return references.pitch_through_90(**p)
            if self.kind == "through_pi":
                return references.through_pi(**p)
            if self.kind == "sinusoid":
                return references.sinusoid(**p)
            if self.kind == "hold":
                unknown = set(p) - {"offset"}
                if unknown:
                    raise TypeError(f"unexpected keyword argument {sorted(unknown)[0]!r}")
                return references.sinusoid(p.get("offset", 0.0), 0.0, 0.0)
            return references.random_smooth_arguments(**p)
        except TypeError as err:  # unknown or missing keyword arguments
            raise ValueError(f"reference.params for kind {self.kind!r}: {err}") from None

    def sample(self, rngs: Sequence[np.random.Generator]) -> references.SumOfSines:
        """One reference from each generator (``N = len(rngs)``), shifted by a random time offset."""
        cache = self._cache  # type: ignore[attr-defined]  (set in __post_init__)
        if self.kind == "random_smooth":  # (draws the time offset after the reference, as below)
            return references.random_smooth_many(rngs, *cache, time_offset=self.time_offset)
        t0 = np.array([_uniform(rng, self.time_offset) for rng in rngs])[:, None, None]
        offset, amplitude, omega = (
            np.repeat(a, len(rngs), axis=0) for a in (cache.offset, cache.amplitude, cache.omega)
        )
        return references.SumOfSines._trusted(offset, amplitude, omega, cache.phase + cache.omega * t0)  # shifted by t0


@dataclass(frozen=True)
class InitialDist:
    """Initial state: ``R(0) = R_d(0) exp(hat(angle * a))`` for a uniformly random unit axis ``a`` and
    ``Omega(0) = rate * b`` (random unit ``b``), plus ``Omega_d(0)`` unless ``at_rest``. The paper starts at rest
    on its reference (``angle = rate = 0``, ``at_rest = True``). Ranges in rad and rad/s."""

    __repr__ = _compact_repr

    angle: tuple[float, float] = checked((0.0, 0.0), "range", 0.0, np.pi, "rad")
    rate: tuple[float, float] = checked((0.0, 0.0), "range", 0.0, 20.0, "rad/s")
    at_rest: bool = checked(True, "flag")

    def __post_init__(self) -> None:
        _check_fields(self, "initial")

    def sample(self, rngs: Sequence[np.random.Generator]) -> tuple[np.ndarray, np.ndarray]:
        """``(rotation, rate)`` from each generator, each ``(N, 3)``: ``angle * a`` (rad) and ``rate * b`` (rad/s).
        A generator draws the two axes (six normals), then the angle and the rate."""
        normals, uniforms = np.empty((len(rngs), 6)), np.empty((len(rngs), 2))
        for g, u, rng in zip(normals, uniforms, rngs, strict=True):
            rng.standard_normal(out=g)
            rng.random(out=u)
        angle, rate = _within(self.angle, uniforms[:, :1]), _within(self.rate, uniforms[:, 1:])
        return angle * _units(normals[:, :3]), rate * _units(normals[:, 3:])


@dataclass(frozen=True)
class ActuatorModel:
    """Rotors between the commanded torque and the plant (off unless ``enabled``).

    The allocator is a flight controller's (PX4's sequential desaturation with its yaw torque low-pass): it works in
    thrust per rotor (``b v_i^2``), inverting the paper's mixing (eq 11), ``tau = [d b (v1^2 - v3^2), d b (v2^2 -
    v4^2), k (v1^2 + v3^2 - v2^2 - v4^2)]`` at the hover thrust ``mass * GRAVITY`` N (``b sum v_i^2``):

    1. the yaw torque command is low-passed first, a first-order filter of cutoff ``yaw_cutoff`` (Hz; PX4's
       ``MC_YAW_TQ_CUTOFF``, 2 Hz by default, :data:`YAW_CUTOFF`, which the presets ``realistic`` and ``real``
       set; 0, the field's default: none), as flight controllers do because yaw is the axis through
       which sensor noise reaches the motors: at this vehicle's yaw authority a yaw torque of 0.034 N m already
       takes two rotors from hover to their limits;
    2. roll and pitch come first: their thrusts are set at the hover thrust (within the speed limits up to about
       6.4 N m per axis, beyond every torque limit of the suite);
    3. yaw has the lowest priority: it is scaled down until no rotor leaves ``speed_range`` (0.034 N m about hover);
    4. each rotor's thrust is clipped to the speed limits.

    The speeds then follow a first-order lag of ``time_constant`` (the motors' dynamics act on their speed), and the
    applied torque is the mixing of the actual speeds. Defaults: the paper's vehicle (Lee,
    Leok & McClamroch 2010: arm d = 0.315 m, k/b = 8.004e-4 m, 4.34 kg), with b chosen so that hover is at
    515 rad/s and the top speed gives twice the hover thrust. Its yaw authority is small (about 0.034 N m at
    hover): a realistic limit. ``time_constant`` may be a range ``(low, high)``: each episode then draws its own
    lag, uniformly.

    ``fault_loss`` (range, a fraction): a rotor fault, an event within the episode: at a time uniform in
    ``fault_time`` (s) one random rotor loses this fraction of its efficiency (its thrust and drag, ``b`` and ``k``
    of eq 11, for the same speed), from the first physics step that starts at or after that time, to the episode's
    end. The mixer, like a flight controller's, does not know of it.
    """

    __repr__ = _compact_repr

    enabled: bool = checked(False, "flag")
    arm: float = checked(0.315, "real", 0.05, 2.0, "m")  # d
    thrust_coeff: float = checked(4.0e-5, "real", 1e-8, 1e-2, "N/(rad/s)^2")  # b
    drag_ratio: float = checked(8.004e-4, "real", 1e-5, 0.1, "m")  # k / b
    mass: float = checked(4.34, "real", 0.1, 100.0, "kg")  # the hover thrust carries this weight
    speed_range: tuple[float, float] = checked((100.0, 730.0), "range", 0.0, 1e4, "rad/s")  # holds the hover speed
    time_constant: float | tuple[float, float] = checked(0.02, "level", 1e-4, 1.0, "s")  # motor lag (a range: drawn)
    fault_loss: tuple[float, float] = checked((0.0, 0.0), "range", 0.0, 0.9, "")  # one rotor's efficiency lost
    fault_time: tuple[float, float] = checked((1.0, 9.0), "range", 0.0, 1e4, "s")
    yaw_cutoff: float = checked(0.0, "real", 0.0, 100.0, "Hz")  # the yaw command's low-pass (0: none)

    def __post_init__(self) -> None:
        _check_fields(self, "actuator")
        if self.faults and not self.enabled:
            raise ValueError("actuator.fault_loss needs the rotor model: set actuator.enabled")
        speeds, hover = self.speed_range, self.hover_speed
        if not speeds[0] < hover < speeds[1]:
            raise ValueError(f"actuator.speed_range {speeds} rad/s must contain the hover speed {hover:.1f} rad/s")

    @property
    def hover_speed(self) -> float:
        """Rotor speed (rad/s) at which four rotors carry ``mass``."""
        return float(np.sqrt(self.mass * GRAVITY / (4 * self.thrust_coeff)))

    @property
    def faults(self) -> bool:
        return self.fault_loss[1] > 0

    def sample_faults(self, rngs: Sequence[np.random.Generator]) -> tuple[np.ndarray, np.ndarray]:
        """``(fault time (N,) s, the rotors' efficiencies after it (N, 4))``, one from each generator, which draws
        the time, the loss and the rotor; no fault (inf, ones) without ``fault_loss``."""
        n = len(rngs)
        times, efficiency = np.full(n, np.inf), np.ones((n, 4))
        if self.faults:
            for i, rng in enumerate(rngs):
                u = rng.random(2)
                times[i] = _within(self.fault_time, u[0])
                efficiency[i, rng.integers(4)] = 1.0 - _within(self.fault_loss, u[1])
        return times, efficiency


@dataclass(frozen=True)
class SensorNoise:
    """Errors of the attitude and rates that the policy observes (the plant state stays exact).

    The observed attitude is ``R exp(hat(b_R + n_R))`` and the observed rate ``Omega + b_W + n_W``: white Gaussian
    ``n`` with the given per-axis standard deviations, drawn each control step, and biases ``b`` of the given
    magnitudes in a random direction, constant over an episode. Rad and rad/s.

    Each of the four levels is one value or a range ``(low, high)``: then each episode draws its own level,
    uniformly, so the noise an episode has is not known in advance (a controller can only measure it).
    """

    __repr__ = _compact_repr

    attitude_std: float | tuple[float, float] = checked(0.0, "level", 0.0, 0.5, "rad")
    rate_std: float | tuple[float, float] = checked(0.0, "level", 0.0, 5.0, "rad/s")
    attitude_bias: float | tuple[float, float] = checked(0.0, "level", 0.0, 0.5, "rad")
    rate_bias: float | tuple[float, float] = checked(0.0, "level", 0.0, 5.0, "rad/s")

    def __post_init__(self) -> None:
        _check_fields(self, "noise")
        levels = tuple(_bounds(getattr(self, name)) for name in ("attitude_std", "rate_std", "attitude_bias",
                                                                  "rate_bias"))  # fmt: skip
        object.__setattr__(self, "_levels", levels)
        object.__setattr__(self, "_on", any(high > 0 for _, high in levels))

    @property
    def enabled(self) -> bool:
        return self._on  # type: ignore[attr-defined]  (set in __post_init__: episodes are sampled at every reset)


@dataclass(frozen=True)
class Disturbance:
    """External torques on the plant, drawn per episode (N m; each in a uniformly random direction).

    ``constant``: magnitude range of a constant torque; ``sine_amplitude`` / ``sine_omega``: per-axis sinusoids of
    random amplitude (range), angular frequency (range, rad/s) and phase; ``impulse_rate`` (1/s): mean rate of
    rectangular torque pulses of magnitude ``impulse_magnitude`` (range) lasting ``impulse_duration`` s.

    ``gust_magnitude`` (range, N m): a gust, an event within the episode: at a time uniform in ``gust_time`` (s) the
    external torque steps by a torque of this magnitude in a random direction, and keeps it to the episode's end
    (it takes effect from the first physics step that starts at or after that time).

    ``axis_scale``: the constant, the sines and the pulses are multiplied by it per body axis after they are drawn
    (a quadrotor's yaw authority is small, and so are the yaw moments of the air around it: ``(1, 1, 0.1)`` keeps a
    disturbance within what the rotor model can answer about z). The gust's direction is scaled so and made a unit
    vector again: its magnitude is the one drawn, whatever its direction.
    """

    __repr__ = _compact_repr

    constant: tuple[float, float] = checked((0.0, 0.0), "range", 0.0, 10.0, "N m")
    sine_amplitude: tuple[float, float] = checked((0.0, 0.0), "range", 0.0, 10.0, "N m")
    sine_omega: tuple[float, float] = checked((0.5, 5.0), "range", 0.0, 100.0, "rad/s")
    impulse_rate: float = checked(0.0, "real", 0.0, 10.0, "1/s")
    impulse_magnitude: tuple[float, float] = checked((0.0, 0.0), "range", 0.0, 10.0, "N m")
    impulse_duration: float = checked(0.02, "real", 1e-3, 1.0, "s")
    gust_magnitude: tuple[float, float] = checked((0.0, 0.0), "range", 0.0, 10.0, "N m")
    gust_time: tuple[float, float] = checked((1.0, 9.0), "range", 0.0, 1e4, "s")
    axis_scale: tuple[float, float, float] = (1.0, 1.0, 1.0)

    def __post_init__(self) -> None:
        _check_fields(self, "disturbance")
        try:
            scale = tuple(real(f"disturbance.axis_scale[{k}]", v, 0.0, 1.0) for k, v in enumerate(self.axis_scale))
        except TypeError:
            scale = ()
        if len(scale) != 3:
            raise ValueError(f"disturbance.axis_scale must be three factors in [0, 1], got {self.axis_scale!r}")
        object.__setattr__(self, "axis_scale", scale)
        if max(scale) == 0 and self.gust_magnitude[1] > 0:
            raise ValueError("disturbance.gust_magnitude needs an axis_scale with a factor above 0, got (0, 0, 0)")

    @property
    def enabled(self) -> bool:
        return (
            self.constant[1] > 0
            or self.sine_amplitude[1] > 0
            or (self.impulse_rate > 0 and self.impulse_magnitude[1] > 0)
            or self.gust_magnitude[1] > 0
        )

    def sample(self, rngs: Sequence[np.random.Generator]) -> np.ndarray:
        """Parameters ``(N, DIST_DIM)`` (``quad_env.sim.layout.DISTURBANCE``), one row from each generator:
        constant (3), sine amplitude (3), omega (3), phase (3), impulse start times (MAX_IMPULSES, s; inf = none)
        and torques (MAX_IMPULSES x 3), the gust's start (s; inf = none) and torque (3).

        A generator draws, in this order: the constant's magnitude and direction, the sines' amplitudes, signs,
        frequencies and phases, then (impulses only) the gaps between impulses, their magnitudes and directions,
        then (gusts only) the gust's time, magnitude and direction. The torques are then scaled by ``axis_scale``
        (the gust's direction before its magnitude).
        """
        n, m = len(rngs), MAX_IMPULSES
        magnitude, amplitude, sines = np.empty((n, 1)), np.empty((n, 3)), np.empty((n, 6))
        direction, signs = np.empty((n, 3)), np.empty((n, 3), dtype=np.int64)
        gaps, pulse_magnitude, pulse_direction = np.empty((n, m)), np.empty((n, m, 1)), np.empty((n, m, 3))
        gust, gust_direction = np.empty((n, 2)), np.empty((n, 3))
        gusts = self.gust_magnitude[1] > 0
        for i, rng in enumerate(rngs):
            rng.random(out=magnitude[i])
            rng.standard_normal(out=direction[i])
            rng.random(out=amplitude[i])
            signs[i] = rng.integers(0, 2, size=3)  # (the draws of rng.choice([-1.0, 1.0], size=3))
            rng.random(out=sines[i])  # frequencies, then phases
            if self.impulse_rate > 0:
                gaps[i] = rng.exponential(1.0 / self.impulse_rate, size=m)
                rng.random(out=pulse_magnitude[i])
                rng.standard_normal(out=pulse_direction[i])
            if gusts:
                rng.random(out=gust[i])  # time, magnitude
                rng.standard_normal(out=gust_direction[i])
        const = _within(self.constant, magnitude) * _units(direction)
        amplitude = _within(self.sine_amplitude, amplitude) * np.where(signs == 1, 1.0, -1.0)
        omega, phase = _within(self.sine_omega, sines[:, :3]), _within((0.0, 2 * np.pi), sines[:, 3:])
        starts, pulses = np.full((n, m), np.inf), np.zeros((n, m * 3))
        if self.impulse_rate > 0:
            starts = np.cumsum(gaps, axis=1)
            pulses = (_within(self.impulse_magnitude, pulse_magnitude) * _units(pulse_direction)).reshape(n, m * 3)
        gust_start, gust_torque = np.full((n, 1), np.inf), np.zeros((n, 3))
        if gusts:
            gust_start = _within(self.gust_time, gust[:, :1])
            gust_direction = gust_direction * np.array(self.axis_scale)
            gust_torque = _within(self.gust_magnitude, gust[:, 1:]) * _units(gust_direction)
        if self.axis_scale != (1.0, 1.0, 1.0):
            scale = np.array(self.axis_scale)
            const, amplitude = const * scale, amplitude * scale
            pulses = (pulses.reshape(n, m, 3) * scale).reshape(n, m * 3)
        return np.hstack((const, amplitude, omega, phase, starts, pulses, gust_start, gust_torque))


DIST_DIM = layout.size(layout.DISTURBANCE)
"""Disturbance parameters per episode (``quad_env.sim.layout.DISTURBANCE``)."""


def _no_disturbance(n: int) -> np.ndarray:
    """The parameters ``(n, DIST_DIM)`` of no disturbance: zero torques, no pulse, no gust."""
    params = np.zeros((n, DIST_DIM))
    for name in ("pulse_start", "gust_start"):
        field = getattr(layout.DISTURBANCE, name)
        params[:, field.start : field.stop] = np.inf
    return params


def _units(v: np.ndarray) -> np.ndarray:
    """``v / |v|`` along the last axis (of size 3), summing the squares in order: the same on every machine (a
    BLAS dot product may fuse its multiply-adds)."""
    return v / np.sqrt(v[..., 0] * v[..., 0] + v[..., 1] * v[..., 1] + v[..., 2] * v[..., 2])[..., None]


@dataclass(frozen=True)
class Episode:
    """One sampled episode (plant and reference parameters), or with a leading axis ``N`` on every array, ``N``
    of them (:meth:`Task.sample_many`). Arrays in SI units."""

    J_static: np.ndarray  # (3, 3) kg m^2, plant inertia without the liquid: s * J0 + DeltaJ_box
    liquid: np.ndarray  # (8,) liquid parameters (quad_env.sim.layout.LIQUID); mass 0 if none
    reference: references.SumOfSines  # N = 1 (N for N episodes)
    R0: np.ndarray  # (3, 3) initial attitude, body -> inertial
    Omega0: np.ndarray  # (3,) rad/s initial body rates
    payload_centre: np.ndarray  # (3,) m, for rendering
    disturbance: np.ndarray  # (DIST_DIM,) see Disturbance.sample; zeros if off
    sensor_bias: np.ndarray  # (6,) attitude bias (rad) and rate bias (rad/s)
    noise_seed: int | None  # seeds the episode's white-noise generator; None without noise (N episodes: a tuple)
    fault_time: float  # s, the rotor fault (ActuatorModel.sample_faults); inf: none
    rotor_efficiency: np.ndarray  # (4,) the rotors' efficiencies from the fault on
    payload_time: float  # s, the payload change (PayloadDist.change); inf: none
    J_after: np.ndarray  # (3, 3) kg m^2, J_static from the payload change on
    noise_std: np.ndarray  # (2,) white noise standard deviations of the attitude (rad) and rate (rad/s)
    latency: int  # ms between a command and its effect
    lag: float  # s, the rotors' time constant (ActuatorModel.time_constant)

    def __getitem__(self, i: int) -> Episode:
        """Episode ``i`` of ``N``."""
        ref = self.reference
        rows = (getattr(ref, name)[i : i + 1] for name in ("offset", "amplitude", "omega", "phase"))
        return Episode(
            self.J_static[i], self.liquid[i], references.SumOfSines._trusted(*rows), self.R0[i], self.Omega0[i],
            self.payload_centre[i], self.disturbance[i], self.sensor_bias[i], self.noise_seed[i], self.fault_time[i],
            self.rotor_efficiency[i], self.payload_time[i], self.J_after[i], self.noise_std[i], self.latency[i],
            self.lag[i],
        )  # fmt: skip


@dataclass(frozen=True)
class Task:
    """A distribution over episodes. See the module docstring for the two modelling-error fields."""

    __repr__ = _compact_repr

    name: str = "custom"
    payload: PayloadDist = field(default_factory=PayloadDist)
    reference: ReferenceDist = field(default_factory=ReferenceDist)
    initial: InitialDist = field(default_factory=InitialDist)
    nominal_factor: float = checked(1.0, "real", 0.5, 1.5)
    inertia_scale: tuple[float, float] = checked((1.0, 1.0), "range", 0.5, 2.0, "")
    actuator: ActuatorModel = field(default_factory=ActuatorModel)
    noise: SensorNoise = field(default_factory=SensorNoise)
    disturbance: Disturbance = field(default_factory=Disturbance)
    # ms between a command and its effect (a range: drawn per episode); the core rounds it to its physics steps
    latency: int | tuple[int, int] = 0

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.strip():
            raise ValueError(f"task.name must be a non-empty string, got {self.name!r}")
        for name, cls in (
            ("payload", PayloadDist),
            ("reference", ReferenceDist),
            ("initial", InitialDist),
            ("actuator", ActuatorModel),
            ("noise", SensorNoise),
            ("disturbance", Disturbance),
        ):
            value = getattr(self, name)
            if isinstance(value, Mapping):
                object.__setattr__(self, name, _replace(cls(), value, name))
            elif not isinstance(value, cls):
                raise ValueError(f"{name} must be a {cls.__name__} or a mapping, got {type(value).__name__}")
        _check_fields(self, "")
        latency = self.latency
        pair = isinstance(latency, Sequence | np.ndarray) and not isinstance(latency, str)
        values = list(latency) if pair else [latency]
        if not (
            len(values) == (2 if pair else 1) and values[0] <= values[-1]
            and all(isinstance(v, int | np.integer) and not isinstance(v, bool) and 0 <= v <= 100 for v in values)
        ):  # fmt: skip
            raise ValueError(
                f"latency must be an integer in [0, 100] ms, or a range (low, high) of them, got {latency!r}"
            )
        object.__setattr__(self, "latency", (int(values[0]), int(values[1])) if pair else int(latency))

    @property
    def max_latency(self) -> int:
        """The largest latency (ms) an episode of this task may have."""
        return int(_bounds(self.latency)[1])

    @property
    def nominal_inertia(self) -> np.ndarray:
        """The inertia controllers are told, ``nominal_factor * J0`` (kg m^2)."""
        return self.nominal_factor * inertia.J0

    @property
    def event_windows(self) -> dict[str, tuple[float, float]]:
        """The ranges (s) of the in-episode events this task has (:data:`quad_env.events.EVENTS`), by the field that
        sets each (``disturbance.gust_time``, ``actuator.fault_time``, ``payload.change_time``,
        ``payload.slosh_start``)."""
        return {e.window: operator.attrgetter(e.window)(self) for e in EVENTS if e.on(self)}

    def replace(self, overrides: Mapping[str, Any]) -> Task:
        """A copy with (nested) fields overridden, e.g. ``{"payload": {"kind": "liquid"}}``."""
        return _replace(self, overrides, "task")

    def sample(self, rng: np.random.Generator) -> Episode:
        """Draw one episode (see :meth:`sample_many`)."""
        return self.sample_many([rng])[0]

    def sample_many(self, rngs: Sequence[np.random.Generator]) -> Episode:
        """Draw one episode from each generator, ``N = len(rngs)`` in all (they are those of :meth:`sample`).

        A generator's draws come in a fixed order: payload, inertia scale, reference, initial state, then only
        for the realism options that are on: disturbances, sensor biases, the noise generator's seed, the rotor
        fault, the payload change, the slosh's start, then for each level given as a range (a per-episode level):
        the noise's two standard deviations, the two bias magnitudes, the latency, the rotor lag. Each
        distribution draws from every generator in turn, then maps all the draws at once (this runs at every
        reset of a vector env)."""
        n = len(rngs)
        dJ, liquid, centre = self.payload.sample(rngs)
        scale = np.array([_uniform(rng, self.inertia_scale) for rng in rngs])
        ref = self.reference.sample(rngs)
        rotation, rate_error = self.initial.sample(rngs)
        R0, Omega0 = np.empty((n, 3, 3)), np.empty((n, 3))
        # (writable copies of the read-only reference: the kernels are compiled for writable arrays only)
        offset, amplitude, omega, phase = (np.array(a) for a in (ref.offset, ref.amplitude, ref.omega, ref.phase))
        initial_state(offset, amplitude, omega, phase, rotation, rate_error, self.initial.at_rest, R0, Omega0)
        dist = self.disturbance.sample(rngs) if self.disturbance.enabled else _no_disturbance(n)
        bias, noise_seeds = np.zeros((n, 6)), (None,) * n
        if self.noise.enabled:
            normals, seeds = np.empty((n, 6)), []
            for g, rng in zip(normals, rngs, strict=True):
                rng.standard_normal(out=g)  # the directions of the two biases
                seeds.append(int(rng.integers(2**63)))
            noise_seeds = tuple(seeds)
        fault_time, efficiency = self.actuator.sample_faults(rngs)
        change_time = self.payload.sample_change(rngs)
        liquid[:, layout.LIQUID.start] = self.payload.sample_slosh(rngs)
        attitude_std, rate_std, attitude_bias, rate_bias = (_draw_level(b, rngs) for b in self.noise._levels)
        noise_std = np.empty((n, 2))
        noise_std[:, 0], noise_std[:, 1] = attitude_std, rate_std
        if self.noise.enabled:
            attitude_bias, rate_bias = np.reshape(attitude_bias, (-1, 1)), np.reshape(rate_bias, (-1, 1))
            bias = np.hstack((attitude_bias * _units(normals[:, :3]), rate_bias * _units(normals[:, 3:])))
        low, high = _bounds(self.latency)
        latency = np.array([rng.integers(low, high + 1) for rng in rngs]) if high > low else np.full(n, low)
        lag = _draw_level(_bounds(self.actuator.time_constant), rngs)
        lag = np.full(n, lag) if np.isscalar(lag) else lag
        bare = scale[:, None, None] * inertia.J0
        J_static, J_after = bare + dJ, bare + dJ
        if self.payload.change == "pickup":
            J_static = bare
        elif self.payload.change == "drop":
            J_after = bare
        return Episode(
            J_static, liquid, ref, R0, Omega0, centre, dist, bias, noise_seeds, fault_time, efficiency, change_time,
            J_after, noise_std, latency, lag,
        )  # fmt: skip


_RANDOM_REF = ReferenceDist("random_smooth", {"max_angle": 0.8, "max_rate": 1.5})
_SMALL_INITIAL = InitialDist(angle=(0.0, 0.3), rate=(0.0, 0.5))

YAW_CUTOFF = 2.0
"""Hz, the yaw torque low-pass of the presets with rotors (:attr:`ActuatorModel.yaw_cutoff`; PX4's default)."""

PRESETS: dict[str, Task] = {
    # The paper's simulations (Sec. V), references as documented in quad_env.references.
    "sim1_nominal": Task("sim1_nominal"),
    "sim2_pitch90": Task("sim2_pitch90", reference=ReferenceDist("pitch90")),
    "sim3_scenario1": Task("sim3_scenario1", payload=PayloadDist("scenario", scenario="scenario1")),
    "sim3_scenario2": Task("sim3_scenario2", payload=PayloadDist("scenario", scenario="scenario2")),
    # The printed DeltaJ3 (the paper's results) comes from the box "scenario3_printed", not Table I's row.
    "sim3_scenario3": Task("sim3_scenario3", payload=PayloadDist("scenario", scenario="scenario3_printed")),
    "sim3_scenario3_table": Task("sim3_scenario3_table", payload=PayloadDist("scenario", scenario="scenario3")),
    "sim4_liquid": Task("sim4_liquid", payload=PayloadDist("liquid"), nominal_factor=inertia.MODELLING_FACTOR_SIM4),
    # Randomized families of the registered environments.
    "nominal": Task("nominal", reference=_RANDOM_REF, initial=_SMALL_INITIAL),
    "payload": Task("payload", payload=PayloadDist("random_box"), reference=_RANDOM_REF, initial=_SMALL_INITIAL),
    "liquid": Task(
        "liquid",
        payload=PayloadDist("random_liquid"),
        reference=_RANDOM_REF,
        initial=_SMALL_INITIAL,
        nominal_factor=inertia.MODELLING_FACTOR_SIM4,
    ),
    "singular": Task("singular", reference=ReferenceDist("pitch90", time_offset=(0.0, 6.3)), initial=_SMALL_INITIAL),
    "through_pi": Task(
        "through_pi", reference=ReferenceDist("through_pi", time_offset=(0.0, 6.3)), initial=_SMALL_INITIAL
    ),
    "full": Task(
        "full",
        payload=PayloadDist("random"),
        reference=_RANDOM_REF,
        initial=_SMALL_INITIAL,
        inertia_scale=(1.0, 1.25),
    ),
    # All realism options on at moderate levels (see the realistic-task notes in the README).
    "realistic": Task(
        "realistic",
        payload=PayloadDist("random", mass=(0.0, 0.3)),
        reference=ReferenceDist(
            "random_smooth", {"max_angle": 0.5, "max_rate": 0.8, "omega_range": (0.2, 2.0), "axis_scale": (1, 1, 0.1)}
        ),
        initial=_SMALL_INITIAL,
        inertia_scale=(1.0, 1.25),
        actuator=ActuatorModel(enabled=True, yaw_cutoff=YAW_CUTOFF),
        noise=SensorNoise(attitude_std=0.005, rate_std=0.02, attitude_bias=0.005, rate_bias=0.01),
        disturbance=Disturbance(
            constant=(0.0, 0.02), sine_amplitude=(0.0, 0.01), impulse_rate=0.2, impulse_magnitude=(0.0, 0.2)
        ),
        latency=5,
    ),
    # Real sensing and actuation with levels drawn per episode (the benchmark's suite v2 builds on it): the rotor
    # model with a lag of 10-40 ms, sensor noise from a tenth to twice the realistic task's, biases, 0-8 ms of
    # latency and small external torques (weak about yaw, as the rotors are).
    "real": Task(
        "real",
        reference=ReferenceDist(
            "random_smooth", {"max_angle": 0.5, "max_rate": 0.8, "omega_range": (0.2, 2.0), "axis_scale": (1, 1, 0.1)}
        ),
        initial=_SMALL_INITIAL,
        inertia_scale=(1.0, 1.25),
        actuator=ActuatorModel(enabled=True, time_constant=(0.01, 0.04), yaw_cutoff=YAW_CUTOFF),
        noise=SensorNoise(
            attitude_std=(0.0005, 0.01), rate_std=(0.002, 0.04), attitude_bias=(0.0, 0.01), rate_bias=(0.0, 0.02)
        ),
        disturbance=Disturbance(
            constant=(0.0, 0.02),
            sine_amplitude=(0.0, 0.01),
            impulse_rate=0.2,
            impulse_magnitude=(0.0, 0.2),
            axis_scale=(1.0, 1.0, 0.1),
        ),  # fmt: skip
        latency=(0, 8),
    ),
}
"""Named tasks. ``sim*`` reproduce the paper's simulations; ``real`` is the base of the benchmark's ranked tasks;
the others back the registered environments."""


def get_task(task: str | Task | Mapping[str, Any]) -> Task:
    """A preset by name, a :class:`Task`, or a mapping of overrides applied to the default task."""
    if isinstance(task, Task):
        return task
    if isinstance(task, str):
        if task not in PRESETS:
            raise ValueError(f"unknown task {task!r}; presets: {', '.join(PRESETS)}")
        return PRESETS[task]
    if isinstance(task, Mapping):
        base = dict(task)
        preset = base.pop("preset", None)
        return (get_task(preset) if preset is not None else Task()).replace(base)
    raise ValueError(f"task must be a preset name, a Task or a mapping, got {type(task).__name__}")
