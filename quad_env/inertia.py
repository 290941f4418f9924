"""Payload inertia perturbations DeltaJ about the body origin (paper Sec. III-B, eqs 16-30).

The total plant inertia is ``J = J0 + DeltaJ`` (eq 16). Two payload models are provided:

* :class:`BoxPayload` -- a uniform-density box ``x in [a, b], y in [c, d], z in [e, f]`` (eqs 17-30).
  Positions must lie in ``[-POSITION_LIMIT, POSITION_LIMIT]`` m and the mass in ``MASS_RANGE`` kg.
* :class:`LiquidPayload` -- our model of the paper's Sim 4 liquid: a lumped solid sphere whose centre
  spirals outward in a horizontal plane, giving a time-varying ``DeltaJ(t)`` and ``DeltaJdot(t)``.

Paper scenarios (Sim 3, Table I, mass 0.5 kg). Table I's rows for scenarios 1 and 2 reproduce the printed
DeltaJ1 and DeltaJ2 to print rounding. Table I's scenario 3 row (``x in [-0.05, 0.05]``) does *not*
reproduce the printed DeltaJ3 (it gives zero xy and xz products); the printed matrix follows from the box
``x in [0.4, 0.5], y in [0.3, 0.5], z in [0, 0.2]``, which also matches the text ("between rotor 1 and
4"). The printed DeltaJ3 is the matrix the paper's Sim 3 results were reported with, so
``SCENARIOS["scenario3_printed"]`` is the one that reproduces the paper's Sim 3; the literal Table I row
is shipped too as ``SCENARIOS["scenario3"]``. ``PRINTED_DELTA_J`` holds the published numbers.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from quad_env.schema import real
from quad_env.sim.inertia import liquid_inertia_batch, liquid_position_batch
from quad_env.sim.layout import SYM_COLS, SYM_ROWS

J0: np.ndarray = np.diag([0.082, 0.0845, 0.1377])  # kg m^2, nominal inertia (Sec. V)
J0.flags.writeable = False

POSITION_LIMIT: float = 0.5  # m, payload coordinates in [-0.5, 0.5] (Sec. III-B)
MASS_RANGE: tuple[float, float] = (0.0, 0.5)  # kg, payload mass (Sec. III-B)

MODELLING_FACTOR_SIM4: float = 0.8
"""Sim 4 modelling error (eq 71): the controller's parameters are 0.8 times the plant's."""

_Pair = Sequence[float] | np.ndarray


def _finite(name: str, value: float) -> float:
    return real(name, value)


def _check_mass(mass: float, name: str = "mass") -> float:
    mass = _finite(name, mass)
    lo, hi = MASS_RANGE
    if not lo <= mass <= hi:
        raise ValueError(f"{name} must lie in [{lo}, {hi}] kg, got {mass}")
    return mass


def _check_interval(name: str, pair: _Pair) -> tuple[float, float]:
    arr = np.asarray(pair, dtype=np.float64)
    if arr.shape != (2,):
        raise ValueError(f"{name} must be a pair ({name}[0], {name}[1]), got shape {arr.shape}")
    lo, hi = (_finite(f"{name}[{i}]", v) for i, v in enumerate(arr))
    for i, v in enumerate((lo, hi)):
        if abs(v) > POSITION_LIMIT:
            raise ValueError(f"{name}[{i}] must lie in [{-POSITION_LIMIT}, {POSITION_LIMIT}] m, got {v}")
    if not lo < hi:
        raise ValueError(f"{name}: need {name}[0] < {name}[1], got ({lo}, {hi})")
    return lo, hi


def _validate_box(
    x: _Pair, y: _Pair, z: _Pair, mass: float
) -> tuple[tuple[float, float], tuple[float, float], tuple[float, float], float]:
    """Shared validator of box_inertia and BoxPayload; returns normalised float values."""
    return _check_interval("x", x), _check_interval("y", y), _check_interval("z", z), _check_mass(mass)


def box_inertia(x: _Pair, y: _Pair, z: _Pair, mass: float) -> np.ndarray:
    """DeltaJ (3, 3) in kg m^2 of a uniform box about the body origin (eqs 24-30).

    x = (a, b), y = (c, d), z = (e, f) in m with a < b etc., mass in kg. Eqs 24-29 are evaluated with
    rho from eq 30 divided through, i.e. per-axis means <x> = (a+b)/2 and <x^2> = (a^2+ab+b^2)/3,
    which is algebraically identical and avoids cancellation for thin boxes.
    """
    (a, b), (c, d), (e, f), m = _validate_box(x, y, z, mass)
    return box_inertia_batch(np.array((a, c, e)), np.array((b, d, f)), m)


def box_inertia_batch(low: np.ndarray, high: np.ndarray, m: float | np.ndarray) -> np.ndarray:
    """:func:`box_inertia` of checked values: boxes ``[low, high]`` (``(..., 3)``, m) of mass ``m`` (``(...)``,
    kg), ``(..., 3, 3)`` kg m^2 (a batch of boxes at each reset of a vector env)."""
    mean = (low + high) / 2  # m
    mean_sq = (low * low + low * high + high * high) / 3  # m^2
    trace = mean_sq[..., 0] + mean_sq[..., 1] + mean_sq[..., 2]
    m = np.asarray(m)[..., None, None]
    # eqs 27-29: -m <x_i x_j> = -m <x_i> <x_j> off the diagonal (independent axes); 24-26: m (<|x|^2> - <x_i^2>)
    J = m * -(mean[..., :, None] * mean[..., None, :])
    J[..., range(3), range(3)] = m[..., 0] * (trace[..., None] - mean_sq)
    return J


@dataclass(frozen=True)
class BoxPayload:
    """Uniform box payload; intervals in m, mass in kg (validated as in box_inertia)."""

    x: tuple[float, float]
    y: tuple[float, float]
    z: tuple[float, float]
    mass: float

    def __post_init__(self) -> None:
        x, y, z, mass = _validate_box(self.x, self.y, self.z, self.mass)
        for name, value in (("x", x), ("y", y), ("z", z), ("mass", mass)):
            object.__setattr__(self, name, value)

    def inertia(self) -> np.ndarray:
        """DeltaJ (3, 3), kg m^2, about the body origin."""
        return box_inertia(self.x, self.y, self.z, self.mass)


SCENARIOS: dict[str, BoxPayload] = {
    "scenario1": BoxPayload((-0.05, 0.05), (-0.1, 0.1), (0.0, 0.2), 0.5),  # Table I, at the CoG
    "scenario2": BoxPayload((0.4, 0.5), (-0.1, 0.1), (0.0, 0.2), 0.5),  # Table I, near rotor 1
    "scenario3": BoxPayload((-0.05, 0.05), (0.3, 0.5), (0.0, 0.2), 0.5),  # Table I row as printed
    "scenario3_printed": BoxPayload((0.4, 0.5), (0.3, 0.5), (0.0, 0.2), 0.5),  # gives printed DeltaJ3
}


def _readonly(a: list[list[float]]) -> np.ndarray:
    arr = np.array(a, dtype=np.float64)
    arr.flags.writeable = False
    return arr


PRINTED_DELTA_J: dict[str, np.ndarray] = {  # kg m^2, as published (4 decimals), Sec. V-C
    "scenario1": _readonly([[0.0083, 0, 0], [0, 0.0071, 0], [0, 0, 0.0021]]),
    "scenario2": _readonly([[0.0083, 0, -0.0225], [0, 0.1083, 0], [-0.0225, 0, 0.1033]]),
    "scenario3": _readonly([[0.0883, -0.0900, -0.0225], [-0.0900, 0.1083, -0.0200], [-0.0225, -0.0200, 0.1833]]),
}


def _broadcast_params(*args: np.ndarray | float) -> tuple[tuple[int, ...], np.ndarray, np.ndarray]:
    """(shape, t (M,), params (M, len(args) - 1)) of broadcast (t, *params)."""
    arrays = np.broadcast_arrays(*(np.asarray(a, dtype=np.float64) for a in args))
    shape = arrays[0].shape
    t = np.ascontiguousarray(arrays[0].reshape(-1))
    params = np.ascontiguousarray(np.stack([a.reshape(-1) for a in arrays[1:]], axis=1))
    return shape, t, params


def liquid_position(
    t: np.ndarray | float,
    r_max: np.ndarray | float,
    tau: np.ndarray | float,
    omega: np.ndarray | float,
    phase: np.ndarray | float,
    height: np.ndarray | float,
    start: np.ndarray | float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Liquid CoG p(t) and its exact derivative, each (..., 3) in m and m/s; inputs broadcast.

    p = [r cos(th), r sin(th), height], r = r_max tanh(s / tau), th = omega s + phase, with s = t - start (s): the
    liquid sloshes from ``start`` on; before, it rests at p = [0, 0, height].
    """
    shape, t, params = _broadcast_params(t, r_max, tau, omega, phase, height, start)
    p, p_dot = liquid_position_batch(t, params)
    return p.reshape(shape + (3,)), p_dot.reshape(shape + (3,))


def liquid_inertia(
    t: np.ndarray | float,
    mass: np.ndarray | float,
    r_max: np.ndarray | float,
    tau: np.ndarray | float,
    omega: np.ndarray | float,
    phase: np.ndarray | float,
    height: np.ndarray | float,
    radius: np.ndarray | float,
    start: np.ndarray | float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """DeltaJ(t) and DeltaJdot(t), each (..., 3, 3) in kg m^2 and kg m^2/s; all inputs broadcast.

    Solid sphere (mass kg, radius m) about its centre p(t) (see liquid_position, which ``start`` delays), shifted to
    the body origin by the parallel-axis theorem: DeltaJ = (2/5) m radius^2 I + m (|p|^2 I - p p^T), and
    DeltaJdot = m (2 (p . pdot) I - pdot p^T - p pdot^T). DeltaJ is continuous at ``start``; DeltaJdot steps.
    """
    shape, t, params = _broadcast_params(t, mass, r_max, tau, omega, phase, height, radius, start)
    dJ, dJ_dot = liquid_inertia_batch(t, params)
    return dJ.reshape(shape + (3, 3)), dJ_dot.reshape(shape + (3, 3))


@dataclass(frozen=True)
class LiquidPayload:
    """Sloshing-liquid payload (our model for Sim 4); see liquid_inertia for the model."""

    mass: float = 0.5  # kg
    r_max: float = 0.15  # m, asymptotic radius of the CoG spiral
    tau: float = 5.0  # s, drift time constant
    omega: float = 2 * math.pi * 0.3  # rad/s, angular rate of the CoG
    phase: float = 0.0  # rad
    height: float = 0.05  # m, plane of the CoG above the body origin
    radius: float = 0.05  # m, lumped sphere radius

    def __post_init__(self) -> None:
        for name in ("mass", "r_max", "tau", "omega", "phase", "height", "radius"):
            object.__setattr__(self, name, _finite(name, getattr(self, name)))
        _check_mass(self.mass)
        lim = POSITION_LIMIT
        if self.tau <= 0:
            raise ValueError(f"tau must be > 0 s, got {self.tau}")
        if self.radius < 0:
            raise ValueError(f"radius must be >= 0 m, got {self.radius}")
        if not 0 <= self.r_max <= lim - self.radius:
            raise ValueError(
                f"r_max must lie in [0, {lim - self.radius}] m (r_max + radius <= {lim}), got {self.r_max}"
            )
        if abs(self.height) > lim - self.radius:
            raise ValueError(
                f"height must lie in [{self.radius - lim}, {lim - self.radius}] m "
                f"(|height| + radius <= {lim}), got {self.height}"
            )

    def position(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """CoG p(t) and pdot(t), each (..., 3), for t of shape (...) in s."""
        return liquid_position(t, self.r_max, self.tau, self.omega, self.phase, self.height)

    def inertia(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """(DeltaJ, DeltaJdot), each (..., 3, 3), for t of shape (...) in s."""
        return liquid_inertia(t, self.mass, self.r_max, self.tau, self.omega, self.phase, self.height, self.radius)


SIM4_LIQUID: LiquidPayload = LiquidPayload()
"""Our choice for the paper's Sim 4 liquid (its Fig. 16 path is missing): CoG starts at the centre and
spirals out towards r_max = 0.15 m (tau = 5 s, 0.3 Hz), 0.05 m above the origin. Use with
MODELLING_FACTOR_SIM4 (eq 71)."""


def check_physical(J: np.ndarray, tol: float = 1e-12) -> None:
    """Raise ValueError unless J (3, 3) in kg m^2 is symmetric, positive definite and its principal
    moments satisfy the triangle inequality (each <= sum of the other two), all within tol."""
    J = np.asarray(J, dtype=np.float64)
    if J.shape != (3, 3):
        raise ValueError(f"J must have shape (3, 3), got {J.shape}")
    if not np.all(np.isfinite(J)):
        raise ValueError("J must be finite")
    if not np.allclose(J, J.T, rtol=0.0, atol=tol):
        raise ValueError(f"J must be symmetric, max |J - J^T| = {np.max(np.abs(J - J.T))}")
    eig = np.linalg.eigvalsh(J)
    if eig[0] <= 0:
        raise ValueError(f"J must be positive definite, eigenvalues {eig}")
    if eig[2] > eig[0] + eig[1] + tol:
        raise ValueError(f"J violates the triangle inequality on principal moments {eig}")


def symmetric_entries(J: np.ndarray) -> np.ndarray:
    """The six entries ``(xx, yy, zz, xy, xz, yz)`` of a symmetric ``J`` (the observation's order,
    ``quad_env.sim.layout.SYM_ROWS``, ``SYM_COLS``). ``(..., 3, 3) -> (..., 6)``."""
    return np.asarray(J, dtype=np.float64)[..., SYM_ROWS, SYM_COLS]


def symmetric_matrix(entries: np.ndarray) -> np.ndarray:
    """The symmetric 3 x 3 matrix of six entries ``(xx, yy, zz, xy, xz, yz)``. ``(..., 6) -> (..., 3, 3)``."""
    entries = np.asarray(entries, dtype=np.float64)
    J = np.zeros(entries.shape[:-1] + (3, 3))
    J[..., SYM_ROWS, SYM_COLS] = entries
    J[..., SYM_COLS, SYM_ROWS] = entries
    return J
