"""SO(3) in exponential coordinates, compiled: the kernels behind :mod:`quad_env.so3` and the simulator.

Each map is written once, on one vector or matrix (or on tuples of floats, the form the integrator's vectorized
loops need); :mod:`quad_env.so3` loops the ``*_batch`` kernels over a batch. Conventions (seed paper, Sec. II):
``R = exp(hat(zeta))``, ``zeta = theta * axis`` (eqs 5, 6, 9), ``dR/dt = R hat(Omega)`` (eq 13).

Coefficient functions of ``theta = |zeta|`` switch to their Taylor series below a fixed threshold, where the
closed forms lose digits to cancellation; each threshold is chosen so that the series' truncation error is below
float64 round-off and the closed form's cancellation error above it is below 1e-13 relative.
"""

from __future__ import annotations

from math import factorial

import numpy as np

from quad_env.sim.jit import inline_kernel, kernel

__all__ = [
    "SERIES_THRESHOLD",
    "JR_INV_THRESHOLD",
    "LOG_SYMMETRIC_THRESHOLD",
    "A_SERIES",
    "B_SERIES",
    "D_SERIES",
    "series5",
    "series10",
    "exp_coefficients",
    "exp_ab",
    "exp_ab_series",
    "jr_inv_coefficient",
    "jr_inv_coefficient_series",
    "quadratic_form",
    "quadratic_form_into",
    "matmul3",
    "exp_into",
    "jr_into",
    "jr_inv_into",
    "jr_dot_into",
    "angle_of",
    "log_into",
    "exp_batch",
    "jr_batch",
    "jr_dot_batch",
    "angle_batch",
    "log_batch",
]

SERIES_THRESHOLD = 1.0
"""Below this angle (rad) the coefficients of exp and Jr (and its derivative) use Taylor series (10 terms)."""

JR_INV_THRESHOLD = 0.1
"""Below this angle (rad) the coefficient of Jr^-1 uses its Taylor series (5 terms, Bernoulli numbers)."""

LOG_SYMMETRIC_THRESHOLD = np.pi / 2
"""Above this angle (rad) log takes the axis from the symmetric part of R (accurate near pi)."""

_N_TERMS = 10  # (series10 evaluates them)


# Coefficient tuples (not arrays): compiled code keeps them in registers, with no reference counting in hot loops.


def _coeffs(offset: int) -> tuple[float, ...]:
    """Taylor coefficients in theta^2 of sum_k (-1)^k theta^(2k) / (2k + offset)!."""
    return tuple((-1) ** k / factorial(2 * k + offset) for k in range(_N_TERMS))


def _dcoeffs(offset: int) -> tuple[float, ...]:
    """Taylor coefficients of (1/theta) d/dtheta of the series _coeffs(offset)."""
    return tuple((-1) ** k * 2 * k / factorial(2 * k + offset) for k in range(1, _N_TERMS + 1))


A_SERIES = _coeffs(1)  # sin(t)/t
B_SERIES = _coeffs(2)  # (1 - cos t)/t^2
C_SERIES = _coeffs(3)  # (t - sin t)/t^3
DB_SERIES = _dcoeffs(2)  # B'(t)/t
DC_SERIES = _dcoeffs(3)  # C'(t)/t
# (1 - (t/2) cot(t/2)) / t^2 = 1/12 + t^2/720 + t^4/30240 + t^6/1209600 + t^8/47900160 + ...
D_SERIES = (1 / 12, 1 / 720, 1 / 30240, 1 / 1209600, 1 / 47900160)


# -- scalar coefficients --------------------------------------------------------------------------------------


# The series by Horner's rule, written out: a loop over a tuple can raise (IndexError, as far as the compiler
# knows), and a kernel that calls one keeps reference counts of its array arguments that cost more than the
# series; inlined, they also let the integrator's step vectorize.


@inline_kernel
def series5(x: float, c: tuple[float, ...]) -> float:
    """sum_k c[k] x^k of a 5-term series."""
    return (((c[4] * x + c[3]) * x + c[2]) * x + c[1]) * x + c[0]


@inline_kernel
def series10(x: float, c: tuple[float, ...]) -> float:
    """sum_k c[k] x^k of a 10-term series."""
    inner = (((c[9] * x + c[8]) * x + c[7]) * x + c[6]) * x + c[5]
    return ((((inner * x + c[4]) * x + c[3]) * x + c[2]) * x + c[1]) * x + c[0]


@inline_kernel
def exp_coefficients(t2: float) -> tuple[float, float, float]:
    """A = sin t / t, B = (1 - cos t)/t^2, C = (t - sin t)/t^3 of t^2 = t2 (eqs 7, 41)."""
    if t2 < SERIES_THRESHOLD * SERIES_THRESHOLD:
        return series10(t2, A_SERIES), series10(t2, B_SERIES), series10(t2, C_SERIES)
    t = np.sqrt(t2)
    s = np.sin(t)
    half = np.sin(0.5 * t) / (0.5 * t)
    return s / t, 0.5 * half * half, (t - s) / (t2 * t)


@inline_kernel
def exp_coefficient_rates(t2: float) -> tuple[float, float]:
    """B'(t)/t and C'(t)/t, smooth at 0."""
    if t2 < SERIES_THRESHOLD * SERIES_THRESHOLD:
        return series10(t2, DB_SERIES), series10(t2, DC_SERIES)
    t = np.sqrt(t2)
    s, c = np.sin(t), np.cos(t)
    return (t * s - 2.0 * (1.0 - c)) / (t2 * t2), ((1.0 - c) * t - 3.0 * (t - s)) / (t2 * t2 * t)


@inline_kernel
def exp_ab_series(t2: float) -> tuple[float, float]:
    """A and B of :func:`exp_coefficients` by their series alone (below :data:`SERIES_THRESHOLD`), branch-free."""
    return series10(t2, A_SERIES), series10(t2, B_SERIES)


@kernel
def exp_ab(t2: float) -> tuple[float, float]:
    """A and B of :func:`exp_coefficients` only (all that exp needs)."""
    if t2 < SERIES_THRESHOLD * SERIES_THRESHOLD:
        return exp_ab_series(t2)
    t = np.sqrt(t2)
    half = np.sin(0.5 * t) / (0.5 * t)
    return np.sin(t) / t, 0.5 * half * half


@inline_kernel
def jr_inv_coefficient_series(t2: float) -> float:
    """D of :func:`jr_inv_coefficient` by its series alone (below :data:`JR_INV_THRESHOLD`), branch-free."""
    return series5(t2, D_SERIES)


@kernel
def jr_inv_coefficient(t2: float) -> float:
    """D = (1 - (t/2) cot(t/2)) / t^2 (eq 14, with its parenthesis fixed)."""
    if t2 < JR_INV_THRESHOLD * JR_INV_THRESHOLD:
        return jr_inv_coefficient_series(t2)
    t = np.sqrt(t2)
    half = 0.5 * t
    return (1.0 - half * np.cos(half) / np.sin(half)) / t2


# -- kernels on one vector / matrix -----------------------------------------------------------------------------


@inline_kernel
def quadratic_form(z0: float, z1: float, z2: float, a: float, b: float) -> tuple:
    """I + a hat(z) + b hat(z)^2 as a 9-tuple (row-major), with hat(z)^2 = z z^T - |z|^2 I: exp (eq 7), Jr and
    Jr^-1 (eqs 14, 41) are all of this form."""
    t2 = z0 * z0 + z1 * z1 + z2 * z2
    d = 1.0 - b * t2
    return (b * z0 * z0 + d, b * z0 * z1 - a * z2, b * z0 * z2 + a * z1,
            b * z1 * z0 + a * z2, b * z1 * z1 + d, b * z1 * z2 - a * z0,
            b * z2 * z0 - a * z1, b * z2 * z1 + a * z0, b * z2 * z2 + d)  # fmt: skip


@inline_kernel
def matmul3(A: tuple, B: tuple) -> tuple:
    """A B of two 3 x 3 matrices given as 9-tuples (row-major)."""
    return (A[0] * B[0] + A[1] * B[3] + A[2] * B[6], A[0] * B[1] + A[1] * B[4] + A[2] * B[7],
            A[0] * B[2] + A[1] * B[5] + A[2] * B[8],
            A[3] * B[0] + A[4] * B[3] + A[5] * B[6], A[3] * B[1] + A[4] * B[4] + A[5] * B[7],
            A[3] * B[2] + A[4] * B[5] + A[5] * B[8],
            A[6] * B[0] + A[7] * B[3] + A[8] * B[6], A[6] * B[1] + A[7] * B[4] + A[8] * B[7],
            A[6] * B[2] + A[7] * B[5] + A[8] * B[8])  # fmt: skip


@kernel
def quadratic_form_into(z: np.ndarray, a: float, b: float, out: np.ndarray) -> None:
    """out = :func:`quadratic_form` of z, as a (3, 3) array."""
    m = quadratic_form(z[0], z[1], z[2], a, b)
    out[0, 0], out[0, 1], out[0, 2], out[1, 0], out[1, 1], out[1, 2] = m[0], m[1], m[2], m[3], m[4], m[5]
    out[2, 0], out[2, 1], out[2, 2] = m[6], m[7], m[8]


@kernel
def exp_into(z: np.ndarray, out: np.ndarray) -> None:
    """out = exp(hat(z)) (Rodrigues, eq 7)."""
    A, B = exp_ab(z[0] * z[0] + z[1] * z[1] + z[2] * z[2])
    quadratic_form_into(z, A, B, out)


@inline_kernel
def jr_into(z: np.ndarray, out: np.ndarray) -> None:
    """out = Jr(z) = I - B hat(z) + C hat(z)^2 (eq 41)."""
    _, B, C = exp_coefficients(z[0] * z[0] + z[1] * z[1] + z[2] * z[2])
    quadratic_form_into(z, -B, C, out)


@kernel
def jr_inv_into(z: np.ndarray, out: np.ndarray) -> None:
    """out = Jr^-1(z) = I + hat(z)/2 + D hat(z)^2 (eq 14)."""
    quadratic_form_into(z, 0.5, jr_inv_coefficient(z[0] * z[0] + z[1] * z[1] + z[2] * z[2]), out)


@inline_kernel
def jr_dot_into(z: np.ndarray, zd: np.ndarray, out: np.ndarray, jr: np.ndarray) -> None:
    """out = d/dt Jr(z(t)) along dz/dt = zd (see ``quad_env.so3.right_jacobian_dot``), and jr = Jr(z) (as
    :func:`jr_into`) from the same coefficients."""
    t2 = z[0] * z[0] + z[1] * z[1] + z[2] * z[2]
    _, B, C = exp_coefficients(t2)
    quadratic_form_into(z, -B, C, jr)
    dB, dC = exp_coefficient_rates(t2)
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
def angle_of(R: np.ndarray) -> float:
    """Rotation angle in [0, pi] by atan2 of the skew part's norm and the trace (accurate near 0 and pi)."""
    w0, w1, w2 = R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]
    sin = 0.5 * np.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
    cos = 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)
    return np.arctan2(sin, cos)


@inline_kernel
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
def log_into(R: np.ndarray, near: np.ndarray, use_near: bool, out: np.ndarray) -> None:
    """out = log(R), the principal value, or with use_near the branch (theta + 2 pi k) axis nearest `near`."""
    theta = angle_of(R)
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


# -- batch loops (what quad_env.so3 calls) ------------------------------------------------------------------------


@kernel
def exp_batch(z: np.ndarray) -> np.ndarray:
    out = np.empty((z.shape[0], 3, 3))
    for n in range(z.shape[0]):
        exp_into(z[n], out[n])
    return out


@kernel
def jr_batch(z: np.ndarray, which: int) -> np.ndarray:
    """Jr (``which = 0``) or Jr^-1 (1) of each row of z."""
    out = np.empty((z.shape[0], 3, 3))
    for n in range(z.shape[0]):
        if which == 0:
            jr_into(z[n], out[n])
        else:
            jr_inv_into(z[n], out[n])
    return out


@kernel
def jr_dot_batch(z: np.ndarray, zd: np.ndarray) -> np.ndarray:
    out, jr = np.empty((z.shape[0], 3, 3)), np.empty((3, 3))
    for n in range(z.shape[0]):
        jr_dot_into(z[n], zd[n], out[n], jr)
    return out


@kernel
def angle_batch(R: np.ndarray) -> np.ndarray:
    out = np.empty(R.shape[0])
    for n in range(R.shape[0]):
        out[n] = angle_of(R[n])
    return out


@kernel
def log_batch(R: np.ndarray, near: np.ndarray, use_near: bool) -> np.ndarray:
    out = np.empty((R.shape[0], 3))
    for n in range(R.shape[0]):
        log_into(R[n], near[n], use_near, out[n])
    return out
