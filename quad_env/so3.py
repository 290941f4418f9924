"""The rotation group SO(3) in exponential coordinates.

Public functions are pure, float64 and batched over leading axes: vectors are ``(..., 3)``, matrices
``(..., 3, 3)``. Conventions (seed paper, Sec. II): ``R`` maps body to inertial coordinates,
``R = exp(hat(zeta))`` with ``zeta = theta * axis`` (eqs 5, 6, 9), ``dR/dt = R hat(Omega)`` with ``Omega`` in the
body frame (eq 13).

Each map is written once, as a compiled kernel on one vector or matrix (the ``_``-prefixed functions, which the
compiled simulator in :mod:`quad_env.dynamics` and :mod:`quad_env.core` calls directly); the public functions
loop it over the batch. Coefficient functions of ``theta = |zeta|`` switch to their Taylor series below a fixed
threshold, where the closed forms lose digits to cancellation; each threshold is chosen so that the series'
truncation error is below float64 round-off and the closed form's cancellation error above it is below 1e-13
relative.
"""

from __future__ import annotations

import types
from math import factorial

import numba as nb
import numpy as np

__all__ = [
    "hat",
    "vee",
    "exp",
    "log",
    "angle",
    "right_jacobian",
    "right_jacobian_inv",
    "right_jacobian_dot",
    "SERIES_THRESHOLD",
    "LOG_SYMMETRIC_THRESHOLD",
]

kernel = nb.njit(cache=True, error_model="numpy")
"""Decorator of the compiled kernels: cached on disk, numpy semantics for division by zero."""


_inline_kernel = nb.njit(cache=True, error_model="numpy", inline="always")
"""Decorator of small kernels inlined where they are called: a kernel that takes arrays and calls another that the
compiler does not inline pays a reference count on each array it takes, which costs more than these."""


def kernel_twin(fn, suffix: str, *, parallel: bool = False, inline: bool = False, **names):
    """A second compilation of a kernel's Python function, cached under its own name (``<name>_<suffix>``): numba's
    disk cache keys on the function's name, so compiling the same function object twice would load one variant's
    machine code for the other. ``parallel``: multi-threaded (``prange``); ``inline``: IR-inlined where it is
    called, like :data:`_inline_kernel`; ``names`` rebinds global names of ``fn`` for this variant: the compiled
    functions it calls, or constants (numba reads a global as a constant when it compiles, and prunes a branch on
    one before typing what the branch calls)."""
    namespace = {**fn.__globals__, **names} if names else fn.__globals__
    twin = types.FunctionType(fn.__code__, namespace, f"{fn.__name__}_{suffix}", fn.__defaults__, fn.__closure__)
    twin.__qualname__ = f"{fn.__qualname__}_{suffix}"
    twin.__doc__ = fn.__doc__
    return nb.njit(cache=True, error_model="numpy", parallel=parallel, inline="always" if inline else "never")(twin)


def compiled_entry(dispatcher, args: tuple):
    """The compiled code ``dispatcher`` runs for arguments of the types of ``args`` (compiled, or loaded from the
    cache, if need be), as a callable that skips the dispatcher's type resolution of every argument on each call
    (about 30 ns per argument). It does not check the arguments: call it only with arguments of those types."""
    return dispatcher.compile(tuple(dispatcher.typeof_pyval(a) for a in args))


def parallel_kernel(fn):
    """The multi-threaded (``prange``) compilation of a kernel's Python function (see :func:`kernel_twin`)."""
    return kernel_twin(fn, "parallel", parallel=True)


SERIES_THRESHOLD = 1.0
"""Below this angle (rad) the coefficients of exp and Jr (and its derivative) use Taylor series (10 terms)."""

_JR_INV_THRESHOLD = 0.1
"""Below this angle (rad) the coefficient of Jr^-1 uses its Taylor series (5 terms, Bernoulli numbers)."""

LOG_SYMMETRIC_THRESHOLD = np.pi / 2
"""Above this angle (rad) log takes the axis from the symmetric part of R (accurate near pi)."""

_N_TERMS = 10  # (_series10 evaluates them)


# Coefficient tuples (not arrays): compiled code keeps them in registers, with no reference counting in hot loops.


def _coeffs(offset: int) -> tuple[float, ...]:
    """Taylor coefficients in theta^2 of sum_k (-1)^k theta^(2k) / (2k + offset)!."""
    return tuple((-1) ** k / factorial(2 * k + offset) for k in range(_N_TERMS))


def _dcoeffs(offset: int) -> tuple[float, ...]:
    """Taylor coefficients of (1/theta) d/dtheta of the series _coeffs(offset)."""
    return tuple((-1) ** k * 2 * k / factorial(2 * k + offset) for k in range(1, _N_TERMS + 1))


_A_SERIES = _coeffs(1)  # sin(t)/t
_B_SERIES = _coeffs(2)  # (1 - cos t)/t^2
_C_SERIES = _coeffs(3)  # (t - sin t)/t^3
_DB_SERIES = _dcoeffs(2)  # B'(t)/t
_DC_SERIES = _dcoeffs(3)  # C'(t)/t
# (1 - (t/2) cot(t/2)) / t^2 = 1/12 + t^2/720 + t^4/30240 + t^6/1209600 + t^8/47900160 + ...
_D_SERIES = (1 / 12, 1 / 720, 1 / 30240, 1 / 1209600, 1 / 47900160)


# -- scalar coefficients --------------------------------------------------------------------------------------


# The series by Horner's rule, written out: a loop over a tuple can raise (IndexError, as far as the compiler
# knows), and a kernel that calls one keeps reference counts of its array arguments that cost more than the
# series; inlined, they also let the integrator's step vectorize.


@_inline_kernel
def _series5(x: float, c: tuple[float, ...]) -> float:
    """sum_k c[k] x^k of a 5-term series."""
    return (((c[4] * x + c[3]) * x + c[2]) * x + c[1]) * x + c[0]


@_inline_kernel
def _series10(x: float, c: tuple[float, ...]) -> float:
    """sum_k c[k] x^k of a 10-term series."""
    inner = (((c[9] * x + c[8]) * x + c[7]) * x + c[6]) * x + c[5]
    return ((((inner * x + c[4]) * x + c[3]) * x + c[2]) * x + c[1]) * x + c[0]


@_inline_kernel
def _exp_coefficients(t2: float) -> tuple[float, float, float]:
    """A = sin t / t, B = (1 - cos t)/t^2, C = (t - sin t)/t^3 of t^2 = t2."""
    if t2 < SERIES_THRESHOLD * SERIES_THRESHOLD:
        return _series10(t2, _A_SERIES), _series10(t2, _B_SERIES), _series10(t2, _C_SERIES)
    t = np.sqrt(t2)
    s = np.sin(t)
    half = np.sin(0.5 * t) / (0.5 * t)
    return s / t, 0.5 * half * half, (t - s) / (t2 * t)


@_inline_kernel
def _exp_coefficient_rates(t2: float) -> tuple[float, float]:
    """B'(t)/t and C'(t)/t, smooth at 0."""
    if t2 < SERIES_THRESHOLD * SERIES_THRESHOLD:
        return _series10(t2, _DB_SERIES), _series10(t2, _DC_SERIES)
    t = np.sqrt(t2)
    s, c = np.sin(t), np.cos(t)
    return (t * s - 2.0 * (1.0 - c)) / (t2 * t2), ((1.0 - c) * t - 3.0 * (t - s)) / (t2 * t2 * t)


@kernel
def _jr_inv_coefficient(t2: float) -> float:
    """D = (1 - (t/2) cot(t/2)) / t^2."""
    if t2 < _JR_INV_THRESHOLD * _JR_INV_THRESHOLD:
        return _series5(t2, _D_SERIES)
    t = np.sqrt(t2)
    half = 0.5 * t
    return (1.0 - half * np.cos(half) / np.sin(half)) / t2


# -- kernels on one vector / matrix -----------------------------------------------------------------------------


@kernel
def _quadratic_form(z: np.ndarray, a: float, b: float, out: np.ndarray) -> None:
    """out = I + a hat(z) + b hat(z)^2, with hat(z)^2 = z z^T - |z|^2 I."""
    t2 = z[0] * z[0] + z[1] * z[1] + z[2] * z[2]
    for i in range(3):
        for j in range(3):
            out[i, j] = b * z[i] * z[j]
        out[i, i] += 1.0 - b * t2
    out[0, 1] -= a * z[2]
    out[1, 0] += a * z[2]
    out[0, 2] += a * z[1]
    out[2, 0] -= a * z[1]
    out[1, 2] -= a * z[0]
    out[2, 1] += a * z[0]


@kernel
def _exp_ab(t2: float) -> tuple[float, float]:
    """A and B of _exp_coefficients only (all that exp needs)."""
    if t2 < SERIES_THRESHOLD * SERIES_THRESHOLD:
        return _series10(t2, _A_SERIES), _series10(t2, _B_SERIES)
    t = np.sqrt(t2)
    half = np.sin(0.5 * t) / (0.5 * t)
    return np.sin(t) / t, 0.5 * half * half


@kernel
def _exp(z: np.ndarray, out: np.ndarray) -> None:
    """out = exp(hat(z)) (Rodrigues, eq 7)."""
    A, B = _exp_ab(z[0] * z[0] + z[1] * z[1] + z[2] * z[2])
    _quadratic_form(z, A, B, out)


@_inline_kernel
def _jr(z: np.ndarray, out: np.ndarray) -> None:
    """out = Jr(z) = I - B hat(z) + C hat(z)^2."""
    _, B, C = _exp_coefficients(z[0] * z[0] + z[1] * z[1] + z[2] * z[2])
    _quadratic_form(z, -B, C, out)


@kernel
def _jr_inv(z: np.ndarray, out: np.ndarray) -> None:
    """out = Jr^-1(z) = I + hat(z)/2 + D hat(z)^2."""
    _quadratic_form(z, 0.5, _jr_inv_coefficient(z[0] * z[0] + z[1] * z[1] + z[2] * z[2]), out)


@_inline_kernel
def _jr_dot(z: np.ndarray, zd: np.ndarray, out: np.ndarray, jr: np.ndarray) -> None:
    """out = d/dt Jr(z(t)) along dz/dt = zd (see right_jacobian_dot), and jr = Jr(z) (as :func:`_jr`) from the
    same coefficients."""
    t2 = z[0] * z[0] + z[1] * z[1] + z[2] * z[2]
    _, B, C = _exp_coefficients(t2)
    _quadratic_form(z, -B, C, jr)
    dB, dC = _exp_coefficient_rates(t2)
    s = z[0] * zd[0] + z[1] * zd[1] + z[2] * zd[2]
    # -(dB s) Z - B Zd + (dC s) Z^2 + C (Zd Z + Z Zd), with Z^2 = z z^T - |z|^2 I and
    # Zd Z + Z Zd = zd z^T + z zd^T - 2 (z . zd) I.
    a, b = dC * s, C
    for i in range(3):
        for j in range(3):
            out[i, j] = a * z[i] * z[j] + b * (zd[i] * z[j] + z[i] * zd[j])
        out[i, i] -= a * t2 + 2.0 * b * s
    p, q = -dB * s, -B  # skew parts: p Z + q Zd
    out[0, 1] -= p * z[2] + q * zd[2]
    out[1, 0] += p * z[2] + q * zd[2]
    out[0, 2] += p * z[1] + q * zd[1]
    out[2, 0] -= p * z[1] + q * zd[1]
    out[1, 2] -= p * z[0] + q * zd[0]
    out[2, 1] += p * z[0] + q * zd[0]


@kernel
def _angle(R: np.ndarray) -> float:
    """Rotation angle in [0, pi] by atan2 of the skew part's norm and the trace (accurate near 0 and pi)."""
    w0, w1, w2 = R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]
    sin = 0.5 * np.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
    cos = 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)
    return np.arctan2(sin, cos)


@_inline_kernel
def _direction(x0: float, x1: float, x2: float) -> tuple[float, float, float]:
    """x / |x| (x itself if zero). Below 1e-150 the squares would lose digits to underflow (and the branch of
    log nearest another vector, at theta + 2 pi k, its angle): x is scaled up first."""
    n = np.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
    if n < 1e-150:
        s = max(abs(x0), abs(x1), abs(x2))
        if s == 0.0:
            return x0, x1, x2
        x0, x1, x2 = x0 / s, x1 / s, x2 / s
        n = np.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
    return x0 / n, x1 / n, x2 / n


@kernel
def _log(R: np.ndarray, near: np.ndarray, use_near: bool, out: np.ndarray) -> None:
    """out = log(R), the principal value, or with use_near the branch (theta + 2 pi k) axis nearest `near`."""
    theta = _angle(R)
    w0, w1, w2 = R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]  # 2 sin(theta) axis
    if theta > LOG_SYMMETRIC_THRESHOLD:
        # (R + R^T)/2 - cos(theta) I = (1 - cos theta) axis axis^T: take its largest column.
        c = np.cos(theta)
        i = 0
        for k in range(1, 3):
            if R[k, k] > R[i, i]:
                i = k
        a0 = 0.5 * (R[0, i] + R[i, 0]) - (c if i == 0 else 0.0)
        a1 = 0.5 * (R[1, i] + R[i, 1]) - (c if i == 1 else 0.0)
        a2 = 0.5 * (R[2, i] + R[i, 2]) - (c if i == 2 else 0.0)
        sign = -1.0 if a0 * w0 + a1 * w1 + a2 * w2 < 0.0 else 1.0
        a0, a1, a2 = sign * a0, sign * a1, sign * a2
    elif use_near and theta == 0.0:  # identity: any axis, take near's
        a0, a1, a2 = near[0], near[1], near[2]
    else:
        a0, a1, a2 = w0, w1, w2
    a0, a1, a2 = _direction(a0, a1, a2)  # (one call: it is inlined)
    if use_near:
        k = np.floor((a0 * near[0] + a1 * near[1] + a2 * near[2] - theta) / (2.0 * np.pi) + 0.5)  # nearest
        theta = theta + 2.0 * np.pi * k
    out[0], out[1], out[2] = theta * a0, theta * a1, theta * a2


# -- batch loops --------------------------------------------------------------------------------------------------


@kernel
def _exp_batch(z: np.ndarray) -> np.ndarray:
    out = np.empty((z.shape[0], 3, 3))
    for n in range(z.shape[0]):
        _exp(z[n], out[n])
    return out


@kernel
def _jr_batch(z: np.ndarray, which: int) -> np.ndarray:
    out = np.empty((z.shape[0], 3, 3))
    for n in range(z.shape[0]):
        if which == 0:
            _jr(z[n], out[n])
        else:
            _jr_inv(z[n], out[n])
    return out


@kernel
def _jr_dot_batch(z: np.ndarray, zd: np.ndarray) -> np.ndarray:
    out, jr = np.empty((z.shape[0], 3, 3)), np.empty((3, 3))
    for n in range(z.shape[0]):
        _jr_dot(z[n], zd[n], out[n], jr)
    return out


@kernel
def _angle_batch(R: np.ndarray) -> np.ndarray:
    out = np.empty(R.shape[0])
    for n in range(R.shape[0]):
        out[n] = _angle(R[n])
    return out


@kernel
def _log_batch(R: np.ndarray, near: np.ndarray, use_near: bool) -> np.ndarray:
    out = np.empty((R.shape[0], 3))
    for n in range(R.shape[0]):
        _log(R[n], near[n], use_near, out[n])
    return out


def _flat(a: np.ndarray, tail: tuple[int, ...]) -> np.ndarray:
    """A contiguous float64 (M, *tail) view of a (..., *tail) array."""
    return np.ascontiguousarray(np.asarray(a, dtype=np.float64).reshape((-1, *tail)))


# -- public, batched ----------------------------------------------------------------------------------------------


def hat(w: np.ndarray) -> np.ndarray:
    """Skew-symmetric matrix of ``w`` (eq 4): ``hat(w) @ v == cross(w, v)``. ``(..., 3) -> (..., 3, 3)``."""
    w = np.asarray(w, dtype=np.float64)
    W = np.zeros(w.shape + (3,))
    W[..., 0, 1], W[..., 0, 2] = -w[..., 2], w[..., 1]
    W[..., 1, 0], W[..., 1, 2] = w[..., 2], -w[..., 0]
    W[..., 2, 0], W[..., 2, 1] = -w[..., 1], w[..., 0]
    return W


def vee(W: np.ndarray) -> np.ndarray:
    """Inverse of :func:`hat`: the vector of a skew-symmetric matrix. ``(..., 3, 3) -> (..., 3)``.

    Reads the lower triangle; for a matrix that is not exactly skew use ``vee((W - W^T) / 2)``.
    """
    W = np.asarray(W, dtype=np.float64)
    return np.stack([W[..., 2, 1], W[..., 0, 2], W[..., 1, 0]], axis=-1)


def exp(zeta: np.ndarray) -> np.ndarray:
    """Rotation matrix ``exp(hat(zeta))`` by Rodrigues' formula (eq 7). ``(..., 3) -> (..., 3, 3)``."""
    zeta = np.asarray(zeta, dtype=np.float64)
    return _exp_batch(_flat(zeta, (3,))).reshape(zeta.shape[:-1] + (3, 3))


def angle(R: np.ndarray) -> np.ndarray:
    """Rotation angle in [0, pi] of ``R`` (the geodesic distance to the identity). ``(..., 3, 3) -> (...)``.

    Uses ``atan2(sin, cos)`` with ``sin`` from the skew part and ``cos`` from the trace, accurate near both 0 and
    pi (``arccos`` of the trace is not).
    """
    R = np.asarray(R, dtype=np.float64)
    return _angle_batch(_flat(R, (3, 3))).reshape(R.shape[:-2])


def log(R: np.ndarray, near: np.ndarray | None = None) -> np.ndarray:
    """Exponential coordinates of a rotation: the inverse of :func:`exp`. ``(..., 3, 3) -> (..., 3)``.

    Without ``near``, returns the principal value, ``|zeta| <= pi``. The axis comes from the skew part of ``R``
    below :data:`LOG_SYMMETRIC_THRESHOLD` and from its symmetric part above it, so the result is accurate to
    round-off near 0 and near pi. At exactly pi the sign of the axis is arbitrary.

    With ``near`` (``(..., 3)``, broadcast against ``R``), returns among all coordinates of the same rotation,
    ``(theta + 2 pi k) * axis`` for integer ``k``, the one closest to ``near``. Pass the previous value along a
    trajectory, or the reference ``zeta_d``, to get coordinates that stay continuous through ``|zeta| = pi``
    (the principal value jumps from ``+pi*axis`` to ``-pi*axis`` there). At the identity, where the axis is
    undefined, the axis of ``near`` is used.
    """
    R = np.asarray(R, dtype=np.float64)
    if near is None:
        return _log_batch(_flat(R, (3, 3)), np.zeros((1, 3)), False).reshape(R.shape[:-2] + (3,))
    near = np.asarray(near, dtype=np.float64)
    shape = np.broadcast_shapes(R.shape[:-2], near.shape[:-1])
    R_b, near_b = np.broadcast_to(R, shape + (3, 3)), np.broadcast_to(near, shape + (3,))
    return _log_batch(_flat(R_b, (3, 3)), _flat(near_b, (3,)), True).reshape(shape + (3,))


def right_jacobian(zeta: np.ndarray) -> np.ndarray:
    """Right Jacobian ``Jr(zeta) = I - B(t) Z + C(t) Z^2``, ``Z = hat(zeta)``, ``t = |zeta|``.

    ``B = (1 - cos t)/t^2``, ``C = (t - sin t)/t^3``. It is the matrix of eq 41: ``Omega = Jr(zeta) dzeta/dt``,
    equivalently ``R^T dR/dt = hat(Jr(zeta) dzeta/dt)``. ``(..., 3) -> (..., 3, 3)``.
    """
    zeta = np.asarray(zeta, dtype=np.float64)
    return _jr_batch(_flat(zeta, (3,)), 0).reshape(zeta.shape[:-1] + (3, 3))


def right_jacobian_inv(zeta: np.ndarray) -> np.ndarray:
    """Inverse right Jacobian ``Jr^-1(zeta) = I + Z/2 + D(t) Z^2``, ``D = (1 - (t/2) cot(t/2)) / t^2``.

    The kinematics ``dzeta/dt = Jr^-1(zeta) Omega`` (eq 14, and ``F`` of eq 48). Eq 14 as printed misplaces a
    parenthesis: the factor ``1 - alpha``, ``alpha = (t/2) cot(t/2)``, multiplies ``Z^2 / t^2``. Singular at
    ``|zeta| = 2 pi``. ``(..., 3) -> (..., 3, 3)``.
    """
    zeta = np.asarray(zeta, dtype=np.float64)
    return _jr_batch(_flat(zeta, (3,)), 1).reshape(zeta.shape[:-1] + (3, 3))


def right_jacobian_dot(zeta: np.ndarray, zeta_dot: np.ndarray) -> np.ndarray:
    """Time derivative of ``Jr(zeta(t))`` along a curve with velocity ``zeta_dot``. ``(..., 3) -> (..., 3, 3)``.

    ``d/dt Jr = -(B'/t) s Z - B Zdot + (C'/t) s Z^2 + C (Zdot Z + Z Zdot)`` with ``s = zeta . zeta_dot``,
    ``Zdot = hat(zeta_dot)``; ``B'/t`` and ``C'/t`` are smooth at 0. Gives the feedforward
    ``dOmega_d/dt = Jr_dot(zeta_d, zeta_d_dot) zeta_d_dot + Jr(zeta_d) zeta_d_ddot`` (derivative of eq 41).
    """
    zeta, zeta_dot = np.broadcast_arrays(np.asarray(zeta, dtype=np.float64), np.asarray(zeta_dot, dtype=np.float64))
    return _jr_dot_batch(_flat(zeta, (3,)), _flat(zeta_dot, (3,))).reshape(zeta.shape[:-1] + (3, 3))
