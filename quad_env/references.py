"""Reference attitude trajectories and the desired body rates they imply (paper Sec. IV, eq 41).

Every reference is a sum of sinusoids per axis of the exponential coordinates (eqs 5, 6, 9), batched
over ``N`` environments with ``K`` terms per axis::

    zeta_d_i(t) = offset_i + sum_k amplitude_ik * sin(omega_ik * t + phase_ik)

so ``zeta_d`` and its first two time derivatives are exact, and so are ``Omega_d`` (eq 41) and the
feedforward ``dOmega_d/dt`` (:func:`desired_body_rates`). The paper's figures with its references are
missing; the constructors below are our documented choices. Angles in rad, rates in rad/s, times in s.
"""

from __future__ import annotations

import inspect
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from quad_env.schema import positive
from quad_env.sim.references import desired_body_rates_batch, smooth_from_uniforms, sum_of_sines_batch

__all__ = [
    "SumOfSines",
    "sum_of_sines",
    "sinusoid",
    "paper_tracking",
    "pitch_through_90",
    "through_pi",
    "random_smooth",
    "random_smooth_many",
    "random_smooth_arguments",
    "desired_body_rates",
]

_Vec = float | Sequence[float] | np.ndarray
_FIELDS = ("offset", "amplitude", "omega", "phase")


def sum_of_sines(
    t: float | np.ndarray, offset: np.ndarray, amplitude: np.ndarray, omega: np.ndarray, phase: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Evaluate batched sum-of-sines trajectories and their exact first two time derivatives.

    ``t``: ``(N,)`` s or a scalar (``t`` and the parameters broadcast along ``N``); ``offset``: ``(N, 3)``
    rad; ``amplitude``, ``omega``, ``phase``: ``(N, 3, K)`` in rad, rad/s, rad. Returns
    ``(zeta, zeta_dot, zeta_ddot)``, each ``(N, 3)``, in rad, rad/s, rad/s^2.
    """
    t, offset = np.asarray(t, dtype=np.float64), np.asarray(offset, dtype=np.float64)
    amplitude, omega, phase = (np.asarray(a, dtype=np.float64) for a in (amplitude, omega, phase))
    (n,) = np.broadcast_shapes(t.shape, offset.shape[:1])  # times and references broadcast along N
    k = amplitude.shape[-1]
    t = np.ascontiguousarray(np.broadcast_to(t, (n,)))
    offset = np.ascontiguousarray(np.broadcast_to(offset, (n, 3)))
    amplitude, omega, phase = (np.ascontiguousarray(np.broadcast_to(a, (n, 3, k))) for a in (amplitude, omega, phase))
    return sum_of_sines_batch(t, offset, amplitude, omega, phase)


@dataclass(frozen=True)
class SumOfSines:
    """A batch of ``N`` sum-of-sines references with ``K`` terms per axis (see the module docstring).

    Fields (float64, stored as read-only copies): ``offset`` ``(N, 3)`` rad, ``amplitude``
    ``(N, 3, K)`` rad, ``omega`` ``(N, 3, K)`` rad/s (``>= 0``), ``phase`` ``(N, 3, K)`` rad.
    """

    offset: np.ndarray
    amplitude: np.ndarray
    omega: np.ndarray
    phase: np.ndarray

    def __post_init__(self) -> None:
        for name in _FIELDS:
            try:
                arr = np.array(getattr(self, name), dtype=np.float64)  # a copy, never the caller's array
            except (TypeError, ValueError) as err:
                raise ValueError(f"{name} must be convertible to a float64 array: {err}") from err
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"{name} must be finite")
            arr.flags.writeable = False
            object.__setattr__(self, name, arr)
        if self.offset.ndim != 2 or self.offset.shape[1] != 3:
            raise ValueError(f"offset must have shape (N, 3), got {self.offset.shape}")
        n, shape = self.offset.shape[0], self.amplitude.shape
        if len(shape) != 3 or shape[:2] != (n, 3):
            raise ValueError(f"amplitude must have shape (N, 3, K) with N = {n}, got {shape}")
        for name in ("omega", "phase"):
            if getattr(self, name).shape != shape:
                got = getattr(self, name).shape
                raise ValueError(f"{name} must have amplitude's shape {shape}, got {got}")
        if np.any(self.omega < 0.0):
            raise ValueError("omega must be >= 0 rad/s")

    @classmethod
    def _trusted(cls, offset: np.ndarray, amplitude: np.ndarray, omega: np.ndarray, phase: np.ndarray) -> SumOfSines:
        """Construct from float64 arrays of valid shapes and values without checking them (the samplers' fast
        path: their arrays are valid by construction). The arrays are made read-only, not copied."""
        ref = object.__new__(cls)
        for name, arr in zip(_FIELDS, (offset, amplitude, omega, phase), strict=True):
            arr.setflags(write=False)  # (half the cost of flags.writeable = False)
            object.__setattr__(ref, name, arr)
        return ref

    def shifted(self, t0: float) -> SumOfSines:
        """The same references started ``t0`` s later: ``zeta_d(t + t0)``."""
        return SumOfSines._trusted(self.offset, self.amplitude, self.omega, self.phase + self.omega * t0)

    @property
    def num(self) -> int:
        """Batch size ``N``."""
        return self.offset.shape[0]

    def __call__(self, t: float | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(zeta_d, zeta_d_dot, zeta_d_ddot)`` at time ``t`` (scalar or ``(N,)`` s), each ``(N, 3)``."""
        return sum_of_sines(t, self.offset, self.amplitude, self.omega, self.phase)

    def max_rate(self) -> np.ndarray:
        """``(N,)`` rad/s: the 2-norm over axes of ``sum_k |amplitude_ik omega_ik|``, >= ``|zeta_d_dot|``."""
        return np.linalg.norm(np.abs(self.amplitude * self.omega).sum(axis=-1), axis=-1)

    @classmethod
    def stack(cls, refs: Sequence[SumOfSines]) -> SumOfSines:
        """Concatenate along ``N``, padding ``K`` to the largest with zero-amplitude terms."""
        if len(refs) == 0:
            raise ValueError("refs must contain at least one SumOfSines")
        k = max(r.amplitude.shape[2] for r in refs)

        def cat(name: str) -> np.ndarray:
            arrs = [getattr(r, name) for r in refs]
            if name != "offset":
                arrs = [np.pad(a, ((0, 0), (0, 0), (0, k - a.shape[2]))) for a in arrs]
            return np.concatenate(arrs)

        return cls(*(cat(name) for name in _FIELDS))

    def take(self, indices: int | Sequence[int] | np.ndarray) -> SumOfSines:
        """Select rows: ``indices`` is an integer, a 1-D integer array or a boolean mask of length ``N``."""
        idx = np.asarray(indices)
        idx = idx.reshape(1) if idx.ndim == 0 else idx
        return SumOfSines(*(getattr(self, name)[idx] for name in _FIELDS))


def _check_int(name: str, value: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    return int(value)


def _per_env(name: str, value: _Vec, n: int) -> np.ndarray:
    """A scalar or length-3 sequence as an (n, 3) float64 array."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape not in ((), (3,)):
        raise ValueError(f"{name} must be a scalar or a length-3 sequence, got shape {arr.shape}")
    return np.tile(np.broadcast_to(arr, (3,)), (n, 1))


def sinusoid(offset: _Vec, amplitude: _Vec, omega: _Vec, phase: _Vec = 0.0, n: int = 1) -> SumOfSines:
    """One sinusoid per axis, ``zeta_d_i = offset_i + amplitude_i sin(omega_i t + phase_i)``, ``n`` envs.

    Each argument is a scalar (same on all axes) or a length-3 sequence; rad, rad, rad/s, rad.
    """
    n = _check_int("n", n)
    terms = (_per_env(k, v, n)[..., None] for k, v in (("amplitude", amplitude), ("omega", omega), ("phase", phase)))
    return SumOfSines(_per_env("offset", offset, n), *terms)


def paper_tracking(n: int = 1) -> SumOfSines:
    """Our reference for the paper's Sims 1, 3 and 4: ``zeta_d_i = A_i sin(omega_i t)``.

    ``omega = (1.0, 0.8, 1.2)`` rad/s, ``A_i = (0.5 / sqrt(3)) / omega_i`` rad, so
    ``|zeta_d_dot(0)| = 0.5`` rad/s. Reasoning: starting at rest at ``zeta = 0 = zeta_d(0)``, the
    initial rate error is ``-zeta_d_dot(0)``, and the critically damped error dynamics (``xi = 1``,
    ``eta = 8`` rad/s) give ``|zeta_e(t)| = |zeta_d_dot(0)| t exp(-eta t)``, which peaks at
    ``|zeta_d_dot(0)| / (eta e) ~ 0.023`` rad, i.e. an error function (eq 69, ``~ phi^2 / 4``) of
    ``~ 1.3e-4``: the initial error in the paper's Sim 1 figure.
    """
    omega = np.array([1.0, 0.8, 1.2])
    return sinusoid(0.0, (0.5 / np.sqrt(3.0)) / omega, omega, 0.0, n)


def pitch_through_90(n: int = 1, amplitude: float = 0.3, omega: float = 1.0) -> SumOfSines:
    """The paper's Sim 2: ``zeta_d = [0.1 sin(0.7 t), pi/2 + amplitude sin(omega t), 0.1 sin(0.9 t)]``.

    About the body y axis with the other two coordinates zero, the exponential coordinate equals the
    Euler (roll-pitch-yaw) pitch, so the pitch oscillates through 90 deg, where the Euler-rate matrix
    is singular. ``amplitude`` in rad, ``omega`` in rad/s.
    """
    return sinusoid((0.0, np.pi / 2, 0.0), (0.1, amplitude, 0.1), (0.7, omega, 0.9), 0.0, n)


def through_pi(axis: _Vec = (1.0, 1.0, 1.0), amplitude: float = 0.4, omega: float = 1.0, n: int = 1) -> SumOfSines:
    """``zeta_d = unit(axis) (pi + amplitude sin(omega t))``: ``|zeta_d|`` passes pi back and forth.

    The principal log flips sign at pi, so anything comparing exponential coordinates with this
    reference must use the nearest branch (``so3.log(R, near=...)``). Requires
    ``0 < amplitude < pi`` rad (so ``|zeta_d|`` stays in ``(0, 2 pi)``, where ``Jr^-1`` is regular)
    and ``omega > 0`` rad/s.
    """
    u = _per_env("axis", axis, 1)[0]
    norm = float(np.linalg.norm(u))
    if not 0.0 < norm < np.inf:
        raise ValueError(f"axis must be a finite nonzero 3-vector, got {axis!r}")
    if not 0.0 < amplitude < np.pi:
        raise ValueError(f"amplitude must lie in (0, pi) rad, got {amplitude}")
    positive("omega", omega, "rad/s")
    u = u / norm
    return sinusoid(np.pi * u, amplitude * u, omega, 0.0, n)


def random_smooth(
    rng: np.random.Generator,
    n: int,
    num_terms: int = 3,
    max_angle: float = 0.8,
    max_rate: float = 1.5,
    omega_range: tuple[float, float] = (0.2, 3.0),
    axis_scale: _Vec = (1.0, 1.0, 1.0),
) -> SumOfSines:
    """Random smooth references, ``num_terms`` sines per env and axis, drawn only from ``rng``.

    Offsets uniform in ``[-max_angle/2, max_angle/2]`` rad, frequencies uniform in ``omega_range``
    rad/s, phases uniform in ``[0, 2 pi)``. Raw amplitudes uniform in ``(-1, 1)`` are scaled by one
    factor per env, the largest for which both bounds hold: ``max_rate() <= max_rate`` rad/s (hence
    ``|zeta_d_dot(t)| <= max_rate`` for all ``t``) and ``|offset_i| + sum_k |amplitude_ik| <=
    max_angle`` rad (hence ``|zeta_d_i(t)| <= max_angle``). ``axis_scale`` (in [0, 1] per axis) shrinks the
    offsets and raw amplitudes of each axis before that scaling, e.g. ``(1, 1, 0.1)`` for gentle yaw. Same
    generator state, same references.
    """
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    args = _random_smooth_args(n, num_terms, max_angle, max_rate, omega_range, axis_scale)
    return random_smooth_many([rng], *args)


def _random_smooth_args(
    n: int, num_terms: int, max_angle: float, max_rate: float, omega_range: tuple[float, float], axis_scale: _Vec
) -> tuple[int, int, float, float, float, float, np.ndarray]:
    """The checked arguments of :func:`random_smooth`: ``(n, num_terms, max_angle, max_rate, omega_lo, omega_hi,
    axis_scale (3,))``."""
    n, num_terms = _check_int("n", n), _check_int("num_terms", num_terms)
    positive("max_angle", max_angle, "rad")
    positive("max_rate", max_rate, "rad/s")
    lo, hi = (float(w) for w in omega_range)
    if not 0.0 <= lo <= hi < np.inf:
        raise ValueError(f"omega_range must satisfy 0 <= low <= high < inf rad/s, got {omega_range}")
    scale_axis = _per_env("axis_scale", axis_scale, 1)[0]
    if not np.all((scale_axis >= 0.0) & (scale_axis <= 1.0)) or not scale_axis.any():
        raise ValueError(f"axis_scale must lie in [0, 1] per axis and not be all zero, got {axis_scale!r}")
    return n, num_terms, float(max_angle), float(max_rate), lo, hi, scale_axis


def random_smooth_arguments(**params: object) -> tuple:
    """:func:`_random_smooth_args` of one env for keyword arguments of :func:`random_smooth` (its defaults apply)."""
    bound = inspect.signature(random_smooth).bind(None, 1, **params)
    bound.apply_defaults()
    return _random_smooth_args(*tuple(bound.arguments.values())[1:])


def random_smooth_many(
    rngs: Sequence[np.random.Generator],
    n: int,
    num_terms: int,
    max_angle: float,
    max_rate: float,
    lo: float,
    hi: float,
    scale_axis: np.ndarray,
    time_offset: tuple[float, float] | None = None,
) -> SumOfSines:
    """:func:`random_smooth` with checked arguments (see :func:`_random_smooth_args`), ``n`` references from each
    generator of ``rngs`` (``N = n len(rngs)``, in the order of ``rngs``). ``time_offset = (low, high)`` s: also
    draw from each generator, after its references, one time ``t0`` uniform in it and start them ``t0`` later
    (as ``shifted``).

    Each generator's uniform draws come from one call, in the order of the distributions' description: offsets,
    frequencies, phases, raw amplitudes (each C order), ``t0``. They are the draws of separate ``rng.uniform``
    calls, and ``quad_env.sim.references.smooth_from_uniforms`` maps them as ``uniform`` does
    (``low + (high - low) * u``): the references are those of the four calls, at a fraction of their cost (this
    runs at every reset, for all the episodes reset at once).
    """
    u = np.empty((len(rngs), 3 * n * (1 + 3 * num_terms) + (time_offset is not None)))
    for row, rng in zip(u, rngs, strict=True):
        rng.random(out=row)
    t0_low, t0_high = (0.0, 0.0) if time_offset is None else time_offset
    shape = (u.shape[0] * n, 3, num_terms)
    offset, omega, phase, amplitude = np.empty(shape[:2]), np.empty(shape), np.empty(shape), np.empty(shape)
    smooth_from_uniforms(
        u, max_angle, max_rate, lo, hi, scale_axis, t0_low, t0_high - t0_low, offset, omega, phase, amplitude
    )
    return SumOfSines._trusted(offset, amplitude, omega, phase)


def desired_body_rates(
    zeta_d: np.ndarray, zeta_d_dot: np.ndarray, zeta_d_ddot: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Desired body rates (eq 41) and their exact time derivative (the feedforward of eq 57).

    ``Omega_d = Jr(zeta_d) zeta_d_dot`` and ``dOmega_d/dt = Jr_dot(zeta_d, zeta_d_dot) zeta_d_dot +
    Jr(zeta_d) zeta_d_ddot``. Inputs ``(..., 3)`` in rad, rad/s, rad/s^2 (broadcast); returns
    ``(Omega_d, Omega_d_dot)``, each ``(..., 3)``, in rad/s and rad/s^2.
    """
    z, zd, zdd = np.broadcast_arrays(*(np.asarray(a, dtype=np.float64) for a in (zeta_d, zeta_d_dot, zeta_d_ddot)))
    shape = z.shape
    W, Wd = desired_body_rates_batch(*(np.ascontiguousarray(a.reshape(-1, 3)) for a in (z, zd, zdd)))
    return W.reshape(shape), Wd.reshape(shape)
