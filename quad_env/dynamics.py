"""Rigid-body attitude dynamics for N bodies, integrated on SO(3), and the plant-side inputs (rotors, disturbances).

Plant (seed paper eqs 12-13 with the full, possibly time-varying inertia ``J = J0 + DeltaJ``, eq 16)::

    dR/dt     = R hat(Omega)                                  (eq 13; R: body -> inertial)
    d(J Omega)/dt = tau - Omega x J Omega,  i.e.
    J dOmega/dt   = tau - Omega x J Omega - Jdot Omega        (Jdot = 0 for a static payload)

One step is a fourth-order Runge-Kutta-Munthe-Kaas step: classical RK4 on ``(u, Omega)`` in the local chart
``R(t_k + s) = R_k exp(hat(u(s)))``, ``du/ds = Jr^-1(u) Omega`` (eq 14 in the chart), then
``R_{k+1} = R_k exp(u)``. ``R`` stays a rotation to round-off without re-projection; the error is O(dt^4).

Shapes: ``R (N, 3, 3)``, ``Omega (N, 3)`` rad/s in the body frame, ``torque (N, 3)`` N m held over the step,
``J (N, 3, 3)`` kg m^2 held over the step, or ``(3, N, 3, 3)`` giving J at the step's start, midpoint and end
(the RK4 stage times) when it varies in time; ``J_dot`` (kg m^2/s) likewise.

Everything is written once as compiled per-body kernels (``_``-prefixed); :func:`advance` is the simulator's hot
loop (substeps of one control step for all bodies, in parallel for large batches) and the public functions
loop the same kernels over a batch.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from quad_env.inertia import _liquid_inertia_at, _liquid_inertia_terms, _liquid_phase, _liquid_phase_shift
from quad_env.so3 import (
    _A_SERIES,
    _B_SERIES,
    _D_SERIES,
    _JR_INV_THRESHOLD,
    SERIES_THRESHOLD,
    _exp_ab,
    _inline_kernel,
    _jr_inv_coefficient,
    _series5,
    _series10,
    kernel,
    kernel_twin,
    parallel_kernel,
)

__all__ = [
    "step",
    "advance",
    "kinetic_energy",
    "angular_momentum",
    "mix",
    "unmix",
    "allocate",
    "disturbance_torque",
    "PARALLEL_THRESHOLD",
]

PARALLEL_THRESHOLD = 256
"""Batches at least this large are advanced on all cores; smaller ones on one (thread start-up costs more)."""


# -- rigid body ----------------------------------------------------------------------------------------------------


@_inline_kernel
def _inv3_terms(a, b, c, d, e, f, g, h, i) -> tuple:
    """The inverse (a 9-tuple, row-major) of the 3 x 3 matrix with rows (a, b, c), (d, e, f), (g, h, i), by the
    adjugate."""
    A, B, C = e * i - f * h, f * g - d * i, d * h - e * g
    s = 1.0 / (a * A + b * B + c * C)
    return (A * s, (c * h - b * i) * s, (b * f - c * e) * s,
            B * s, (a * i - c * g) * s, (c * d - a * f) * s,
            C * s, (b * g - a * h) * s, (a * e - b * d) * s)  # fmt: skip


@kernel
def _inv3(J: np.ndarray, out: np.ndarray) -> None:
    """out = J^-1 of a 3 x 3 matrix by the adjugate."""
    v = _inv3_terms(J[0, 0], J[0, 1], J[0, 2], J[1, 0], J[1, 1], J[1, 2], J[2, 0], J[2, 1], J[2, 2])
    out[0, 0], out[0, 1], out[0, 2], out[1, 0], out[1, 1], out[1, 2] = v[0], v[1], v[2], v[3], v[4], v[5]
    out[2, 0], out[2, 1], out[2, 2] = v[6], v[7], v[8]


_fast = nb.njit(cache=True, error_model="numpy", fastmath={"contract"})  # fused multiply-adds allowed
_inline = nb.njit(cache=True, error_model="numpy", fastmath={"contract"}, inline="always")

# The integrator works on blocks of up to BLOCK bodies in a flat workspace ``ws``: row r of body j is
# ``ws[r * BLOCK + j]``. A row stride known at compile time, and array accesses only in the loop itself or in
# small plain kernels that LLVM inlines (an IR-inlined function that takes an array brings reference counting
# into the loop), are what let the compiler vectorize the step over the bodies.
BLOCK = 64
"""Bodies advanced together by one call of the vectorized integrator (and the unit of parallel work)."""

_R, _W, _TAU, _J, _J_INV, _J_DOT, _R_OLD, _W_OLD, _WORST = 0, 9, 12, 15, 42, 69, 96, 105, 108
"""Rows of the workspace: R (9, row-major), Omega (3), torque (3); J, J^-1 and Jdot (9 each at the step's
start, midpoint and end: row ``_J + 9 s + 3 a + b``); R and Omega before the step; the step's |u|^2 /
threshold^2 (see :func:`_rkmk4_step`)."""
_ROWS = 109


@_inline
def _at(row: int, j: int) -> int:
    """Flat index of row ``row`` of body j. The helpers below take it, not the row: a row constant passed to a
    compiled function would compile it once more for each value."""
    return row * BLOCK + j


@_fast
def _load3(ws: np.ndarray, o: int) -> tuple[float, float, float]:
    """Three rows of a workspace from flat index ``o`` (see :func:`_at`)."""
    return ws[o], ws[o + BLOCK], ws[o + 2 * BLOCK]


@_fast
def _load9(ws: np.ndarray, o: int) -> tuple:
    return (ws[o], ws[o + BLOCK], ws[o + 2 * BLOCK], ws[o + 3 * BLOCK], ws[o + 4 * BLOCK], ws[o + 5 * BLOCK],
            ws[o + 6 * BLOCK], ws[o + 7 * BLOCK], ws[o + 8 * BLOCK])  # fmt: skip


@_fast
def _store3(ws: np.ndarray, o: int, v: tuple) -> None:
    ws[o], ws[o + BLOCK], ws[o + 2 * BLOCK] = v[0], v[1], v[2]


@_fast
def _store9(ws: np.ndarray, o: int, v: tuple) -> None:
    ws[o], ws[o + BLOCK], ws[o + 2 * BLOCK], ws[o + 3 * BLOCK], ws[o + 4 * BLOCK] = v[0], v[1], v[2], v[3], v[4]
    ws[o + 5 * BLOCK], ws[o + 6 * BLOCK], ws[o + 7 * BLOCK], ws[o + 8 * BLOCK] = v[5], v[6], v[7], v[8]


@_fast
def _store9_where(ws: np.ndarray, o: int, v: tuple, on: bool) -> None:
    """:func:`_store9` where ``on``; else the rows keep their values (a select, not a branch around the stores)."""
    w = _load9(ws, o)
    _store9(ws, o, (v[0] if on else w[0], v[1] if on else w[1], v[2] if on else w[2], v[3] if on else w[3],
                    v[4] if on else w[4], v[5] if on else w[5], v[6] if on else w[6], v[7] if on else w[7],
                    v[8] if on else w[8]))  # fmt: skip


@_inline
def _accel(J, J_inv, J_dot, x0, x1, x2, t) -> tuple[float, float, float]:
    """dOmega/dt = J^-1 (tau - Omega x J Omega - Jdot Omega) at Omega = x; J, J_inv, J_dot: 9-tuples, t = tau."""
    h0 = J[0] * x0 + J[1] * x1 + J[2] * x2
    h1 = J[3] * x0 + J[4] * x1 + J[5] * x2
    h2 = J[6] * x0 + J[7] * x1 + J[8] * x2
    d0 = J_dot[0] * x0 + J_dot[1] * x1 + J_dot[2] * x2
    d1 = J_dot[3] * x0 + J_dot[4] * x1 + J_dot[5] * x2
    d2 = J_dot[6] * x0 + J_dot[7] * x1 + J_dot[8] * x2
    r0, r1, r2 = t[0] - (x1 * h2 - x2 * h1) - d0, t[1] - (x2 * h0 - x0 * h2) - d1, t[2] - (x0 * h1 - x1 * h0) - d2
    a0 = J_inv[0] * r0 + J_inv[1] * r1 + J_inv[2] * r2
    a1 = J_inv[3] * r0 + J_inv[4] * r1 + J_inv[5] * r2
    a2 = J_inv[6] * r0 + J_inv[7] * r1 + J_inv[8] * r2
    return a0, a1, a2


@_inline
def _chart_rate(c, k0, k1, k2, x0, x1, x2, series_only) -> tuple[float, float, float, float]:
    """du/ds = Jr^-1(u) x at the chart coordinate u = c k; also returns |u|^2."""
    u0, u1, u2 = c * k0, c * k1, c * k2
    uu = u0 * u0 + u1 * u1 + u2 * u2
    D = _series5(uu, _D_SERIES) if series_only else _jr_inv_coefficient(uu)
    p0, p1, p2 = u1 * x2 - u2 * x1, u2 * x0 - u0 * x2, u0 * x1 - u1 * x0
    q0, q1, q2 = u1 * p2 - u2 * p1, u2 * p0 - u0 * p2, u0 * p1 - u1 * p0
    return x0 + 0.5 * p0 + D * q0, x1 + 0.5 * p1 + D * q1, x2 + 0.5 * p2 + D * q2, uu


@_inline
def _rkmk4_step(R, W, tau, J, J_inv, J_dot, h, series_only) -> tuple:
    """One RKMK4 step of one body: ``(R_next, W_next, worst)`` from R (9-tuple, row-major), W (3-tuple), the
    torque tau (3-tuple) and J, J_inv, J_dot (3-tuples of 9-tuples: values at the step's start, midpoint and end).

    With ``series_only`` the coefficients of Jr^-1 and exp are their Taylor series (no branch, no call);
    otherwise :mod:`quad_env.so3`'s coefficient functions, which are the same series below their thresholds.
    ``worst`` is the largest ``|u|^2 / threshold^2`` met by the chart coordinate ``u``: below 1 both ways give the
    same step.
    """
    w0, w1, w2 = W
    half = 0.5 * h
    # Stage 1 at u = 0, where Jr^-1(0) = I; stages 2 and 3 at the midpoint, 4 at the end. Sums: k1 + 2 k2 + ...
    a0, a1, a2 = _accel(J[0], J_inv[0], J_dot[0], w0, w1, w2, tau)
    k0, k1, k2 = w0, w1, w2
    su0, su1, su2, sw0, sw1, sw2 = k0, k1, k2, a0, a1, a2
    x0, x1, x2 = w0 + half * a0, w1 + half * a1, w2 + half * a2
    k0, k1, k2, uu2 = _chart_rate(half, k0, k1, k2, x0, x1, x2, series_only)
    a0, a1, a2 = _accel(J[1], J_inv[1], J_dot[1], x0, x1, x2, tau)
    su0, su1, su2, sw0, sw1, sw2 = su0 + 2 * k0, su1 + 2 * k1, su2 + 2 * k2, sw0 + 2 * a0, sw1 + 2 * a1, sw2 + 2 * a2
    x0, x1, x2 = w0 + half * a0, w1 + half * a1, w2 + half * a2
    k0, k1, k2, uu3 = _chart_rate(half, k0, k1, k2, x0, x1, x2, series_only)
    a0, a1, a2 = _accel(J[1], J_inv[1], J_dot[1], x0, x1, x2, tau)
    su0, su1, su2, sw0, sw1, sw2 = su0 + 2 * k0, su1 + 2 * k1, su2 + 2 * k2, sw0 + 2 * a0, sw1 + 2 * a1, sw2 + 2 * a2
    x0, x1, x2 = w0 + h * a0, w1 + h * a1, w2 + h * a2
    k0, k1, k2, uu4 = _chart_rate(h, k0, k1, k2, x0, x1, x2, series_only)
    a0, a1, a2 = _accel(J[2], J_inv[2], J_dot[2], x0, x1, x2, tau)
    su0, su1, su2, sw0, sw1, sw2 = su0 + k0, su1 + k1, su2 + k2, sw0 + a0, sw1 + a1, sw2 + a2
    u0, u1, u2 = (h / 6.0) * su0, (h / 6.0) * su1, (h / 6.0) * su2
    W_next = (w0 + (h / 6.0) * sw0, w1 + (h / 6.0) * sw1, w2 + (h / 6.0) * sw2)
    uu = u0 * u0 + u1 * u1 + u2 * u2
    worst = max(max(uu2, uu3, uu4) * (1.0 / _JR_INV_THRESHOLD**2), uu * (1.0 / SERIES_THRESHOLD**2))
    # R <- R exp(hat(u)), exp = I + A hat(u) + B (u u^T - |u|^2 I) (see so3._quadratic_form)
    if series_only:
        a, b = _series10(uu, _A_SERIES), _series10(uu, _B_SERIES)
    else:
        a, b = _exp_ab(uu)
    e00, e11, e22 = b * u0 * u0 + (1.0 - b * uu), b * u1 * u1 + (1.0 - b * uu), b * u2 * u2 + (1.0 - b * uu)
    e01, e10 = b * u0 * u1 - a * u2, b * u1 * u0 + a * u2
    e02, e20 = b * u0 * u2 + a * u1, b * u2 * u0 - a * u1
    e12, e21 = b * u1 * u2 - a * u0, b * u2 * u1 + a * u0
    R_next = (  # R times exp, row by row
        R[0] * e00 + R[1] * e10 + R[2] * e20, R[0] * e01 + R[1] * e11 + R[2] * e21,
        R[0] * e02 + R[1] * e12 + R[2] * e22,
        R[3] * e00 + R[4] * e10 + R[5] * e20, R[3] * e01 + R[4] * e11 + R[5] * e21,
        R[3] * e02 + R[4] * e12 + R[5] * e22,
        R[6] * e00 + R[7] * e10 + R[8] * e20, R[6] * e01 + R[7] * e11 + R[8] * e21,
        R[6] * e02 + R[7] * e12 + R[8] * e22,
    )  # fmt: skip
    return R_next, W_next, worst


@_fast
def _rkmk4(ws: np.ndarray, n: int, h: float) -> bool:
    """One RKMK4 step of bodies 0 ... n - 1 of a workspace, in place, with the series coefficients, in one
    branch-free (vectorized) loop; R and Omega before the step go to their ``_OLD`` rows. Returns whether a body's
    chart coordinate left the series' range (``|Omega| h`` large: never at the env's defaults); then finish with
    :func:`_rkmk4_redo`."""
    for j in range(n):  # (the loads are written out here: a helper that makes them all would not be inlined)
        R, W, tau = _load9(ws, _at(_R, j)), _load3(ws, _at(_W, j)), _load3(ws, _at(_TAU, j))
        J = _load9(ws, _at(_J, j)), _load9(ws, _at(_J + 9, j)), _load9(ws, _at(_J + 18, j))
        J_inv = _load9(ws, _at(_J_INV, j)), _load9(ws, _at(_J_INV + 9, j)), _load9(ws, _at(_J_INV + 18, j))
        J_dot = _load9(ws, _at(_J_DOT, j)), _load9(ws, _at(_J_DOT + 9, j)), _load9(ws, _at(_J_DOT + 18, j))
        R_next, W_next, worst = _rkmk4_step(R, W, tau, J, J_inv, J_dot, h, True)
        _store9(ws, _at(_R_OLD, j), R)
        _store3(ws, _at(_W_OLD, j), W)
        _store9(ws, _at(_R, j), R_next)
        _store3(ws, _at(_W, j), W_next)
        ws[_WORST * BLOCK + j] = worst
    worst = 0.0
    for j in range(n):
        worst = max(worst, ws[_WORST * BLOCK + j])
    return worst >= 1.0


@_fast
def _rkmk4_redo(ws: np.ndarray, n: int, h: float) -> bool:
    """Redo the bodies that :func:`_rkmk4` flagged, from their ``_OLD`` rows, with the closed-form coefficients:
    the RKMK4 step either way. Returns True (the step is done)."""
    for j in range(n):
        if ws[_WORST * BLOCK + j] >= 1.0:
            R, W, tau = _load9(ws, _at(_R_OLD, j)), _load3(ws, _at(_W_OLD, j)), _load3(ws, _at(_TAU, j))
            J = _load9(ws, _at(_J, j)), _load9(ws, _at(_J + 9, j)), _load9(ws, _at(_J + 18, j))
            J_inv = _load9(ws, _at(_J_INV, j)), _load9(ws, _at(_J_INV + 9, j)), _load9(ws, _at(_J_INV + 18, j))
            J_dot = _load9(ws, _at(_J_DOT, j)), _load9(ws, _at(_J_DOT + 9, j)), _load9(ws, _at(_J_DOT + 18, j))
            R_next, W_next, _ = _rkmk4_step(R, W, tau, J, J_inv, J_dot, h, False)
            _store9(ws, _at(_R, j), R_next)
            _store3(ws, _at(_W, j), W_next)
    return True


@_inline
def _no_redo(ws: np.ndarray, n: int, h: float) -> bool:
    """What :func:`_advance_block` has in place of :func:`_rkmk4_redo`: the step cannot be finished here."""
    return False


# The control step's copies, inlined where they are called: compiled once with it, not once more on their own.
_rkmk4_inlined, _rkmk4_redo_inlined = _inline(_rkmk4.py_func), _inline(_rkmk4_redo.py_func)


@kernel
def _put(M: np.ndarray, ws: np.ndarray, o: int) -> None:
    """Nine rows of a workspace from flat index ``o`` (see :func:`_at`) <- the entries of the (3, 3) matrix M."""
    for a in range(3):
        for b in range(3):
            ws[o + (3 * a + b) * BLOCK] = M[a, b]


@kernel
def _step_batch(R, W, torque, J, J_dot, h):
    """A step of every body; J, J_dot: (3, N, 3, 3) stage values. Returns new arrays."""
    n = R.shape[0]
    R_out, W_out = np.empty_like(R), np.empty_like(W)
    ws, inv = np.empty(_ROWS * BLOCK), np.empty((3, 3))
    for lo in range(0, n, BLOCK):
        B = min(n, lo + BLOCK) - lo
        for j in range(B):
            i = lo + j
            _put(R[i], ws, _at(_R, j))
            for a in range(3):
                ws[(_W + a) * BLOCK + j], ws[(_TAU + a) * BLOCK + j] = W[i, a], torque[i, a]
            for s in range(3):
                _inv3(J[s, i], inv)
                _put(J[s, i], ws, _at(_J + 9 * s, j))
                _put(inv, ws, _at(_J_INV + 9 * s, j))
                _put(J_dot[s, i], ws, _at(_J_DOT + 9 * s, j))
        if _rkmk4(ws, B, h):
            _rkmk4_redo(ws, B, h)
        for j in range(B):
            i = lo + j
            for a in range(3):
                W_out[i, a] = ws[(_W + a) * BLOCK + j]
                for b in range(3):
                    R_out[i, a, b] = ws[(_R + 3 * a + b) * BLOCK + j]
    return R_out, W_out


def _stages(M: np.ndarray | None, n: int, name: str) -> np.ndarray:
    """(3, N, 3, 3) start, mid, end values of an inertia-like array given as (N, 3, 3) or (3, N, 3, 3)."""
    if M is None:
        return np.zeros((3, n, 3, 3))
    M = np.asarray(M, dtype=np.float64)
    if M.shape == (n, 3, 3):
        return np.ascontiguousarray(np.broadcast_to(M, (3, n, 3, 3)))
    if M.shape == (3, n, 3, 3):
        return np.ascontiguousarray(M)
    raise ValueError(f"{name} must have shape ({n}, 3, 3) or (3, {n}, 3, 3), got {M.shape}")


def step(
    R: np.ndarray,
    Omega: np.ndarray,
    torque: np.ndarray,
    J: np.ndarray,
    dt: float,
    J_dot: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Advance N bodies by ``dt`` seconds with the torque held constant; returns ``(R, Omega)`` after the step.

    ``J`` and ``J_dot`` are either ``(N, 3, 3)`` (constant over the step) or ``(3, N, 3, 3)`` (values at
    ``t``, ``t + dt/2``, ``t + dt``). See the module docstring for the scheme.
    """
    n = np.shape(Omega)[0]
    Js, Ds = _stages(J, n, "J"), _stages(J_dot, n, "J_dot")
    f64 = (np.ascontiguousarray(a, dtype=np.float64) for a in (R, Omega, torque))
    return _step_batch(*f64, Js, Ds, float(dt))


def kinetic_energy(J: np.ndarray, Omega: np.ndarray) -> np.ndarray:
    """Rotational kinetic energy ``Omega . J Omega / 2`` in J, ``(N,)``."""
    return 0.5 * np.einsum("ni,nij,nj->n", Omega, J, Omega)


def angular_momentum(R: np.ndarray, J: np.ndarray, Omega: np.ndarray) -> np.ndarray:
    """Angular momentum in the inertial frame, ``R J Omega`` in kg m^2/s, ``(N, 3)``."""
    return np.einsum("nij,njk,nk->ni", R, J, Omega)


# -- actuators and disturbances (plant-side inputs) ----------------------------------------------------------------


@kernel
def _mix(v: np.ndarray, b: float, d: float, ratio: float, out: np.ndarray) -> None:
    """Body torque of squared rotor speeds v (4,) (eq 11), k = ratio * b."""
    k = ratio * b
    out[0], out[1], out[2] = d * b * (v[0] - v[2]), d * b * (v[1] - v[3]), k * (v[0] + v[2] - v[1] - v[3])


@kernel
def _unmix(t0: float, t1: float, t2: float, thrust: float, b: float, d: float, ratio: float, out: np.ndarray):
    """Squared rotor speeds (4,) for torque (t0, t1, t2) and total thrust: the inverse of _mix."""
    k = ratio * b
    S, X, Y, Z = thrust / b, t0 / (d * b), t1 / (d * b), t2 / k
    odd, even = 0.5 * (S + Z), 0.5 * (S - Z)  # v1^2 + v3^2, v2^2 + v4^2
    out[0], out[1], out[2], out[3] = 0.5 * (odd + X), 0.5 * (even + Y), 0.5 * (odd - X), 0.5 * (even - Y)


@kernel
def _allocate(t0, t1, t2, thrust, b, d, ratio, lo2, hi2, out: np.ndarray, yaw: np.ndarray) -> bool:
    """Squared speeds in [lo2, hi2] for a torque, scaling the yaw torque down first; yaw (4,) is scratch.

    Returns whether the command was altered (see :func:`allocate`)."""
    _unmix(t0, t1, 0.0, thrust, b, d, ratio, out)
    _unmix(0.0, 0.0, t2, 0.0, b, d, ratio, yaw)
    alpha = np.inf
    for r in range(4):
        if yaw[r] > 0:
            alpha = min(alpha, (hi2 - out[r]) / yaw[r])
        elif yaw[r] < 0:
            alpha = min(alpha, (lo2 - out[r]) / yaw[r])
    alpha = min(max(alpha, 0.0), 1.0)
    altered = alpha < 1.0
    for r in range(4):
        v = out[r] + alpha * yaw[r]
        altered = altered or v < lo2 or v > hi2
        out[r] = min(max(v, lo2), hi2)
    return altered


@kernel
def _disturbance(t: float, p: np.ndarray, impulse_duration: float, out: np.ndarray) -> None:
    """External torque at time t from one episode's parameters (see disturbance_torque)."""
    m = (p.shape[0] - 12) // 4
    for i in range(3):
        pulses = 0.0
        for j in range(m):
            start = p[12 + j]
            if start <= t < start + impulse_duration:
                pulses += p[12 + m + 3 * j + i]
        out[i] = p[i] + p[3 + i] * np.sin(p[6 + i] * t + p[9 + i]) + pulses


def mix(speed_sq: np.ndarray, thrust_coeff: float, arm: float, drag_ratio: float) -> np.ndarray:
    """Body torque (N m) of four rotors with squared speeds ``speed_sq`` ``(N, 4)`` (rad/s)^2, eq 11:
    ``tau = [d b (v1^2 - v3^2), d b (v2^2 - v4^2), k (v1^2 + v3^2 - v2^2 - v4^2)]`` with ``k = drag_ratio * b``."""
    speed_sq = np.asarray(speed_sq, dtype=np.float64)
    out = np.empty((speed_sq.shape[0], 3))
    for n in range(speed_sq.shape[0]):
        _mix(speed_sq[n], thrust_coeff, arm, drag_ratio, out[n])
    return out


def unmix(torque: np.ndarray, thrust: float, thrust_coeff: float, arm: float, drag_ratio: float) -> np.ndarray:
    """Squared rotor speeds ``(N, 4)`` that give ``torque`` ``(N, 3)`` and total thrust ``thrust`` (N): the
    inverse of :func:`mix` with ``b sum v_i^2 = thrust``. Entries may be negative or too large: clip them."""
    torque = np.asarray(torque, dtype=np.float64)
    out = np.empty((torque.shape[0], 4))
    for n, t in enumerate(torque):
        _unmix(t[0], t[1], t[2], thrust, thrust_coeff, arm, drag_ratio, out[n])
    return out


def allocate(
    torque: np.ndarray, thrust: float, thrust_coeff: float, arm: float, drag_ratio: float, speed_range: tuple
) -> tuple[np.ndarray, np.ndarray]:
    """Squared rotor speeds ``(N, 4)`` within ``speed_range`` (rad/s) for a commanded torque, yaw last.

    As flight-control mixers do, the yaw torque (the weakest axis, ``k / b`` of the thrust) is scaled down first,
    by the largest factor in [0, 1] that keeps every rotor in range with the full roll/pitch torque and thrust;
    what is still out of range is then clipped. Returns the squared speeds and whether the command was altered.
    """
    torque = np.asarray(torque, dtype=np.float64)
    out, altered, yaw = np.empty((torque.shape[0], 4)), np.empty(torque.shape[0], dtype=bool), np.empty(4)
    lo2, hi2 = speed_range[0] ** 2, speed_range[1] ** 2
    for n, t in enumerate(torque):
        altered[n] = _allocate(t[0], t[1], t[2], thrust, thrust_coeff, arm, drag_ratio, lo2, hi2, out[n], yaw)
    return out, altered


def disturbance_torque(t: np.ndarray, params: np.ndarray, impulse_duration: float) -> np.ndarray:
    """External torque (N m) ``(N, 3)`` at times ``t`` ``(N,)`` from per-episode ``params`` ``(N, 12 + 4 M)``:
    constant (3), sine amplitude (3), angular frequency (3), phase (3), M pulse start times, M x 3 pulse torques
    (see ``quad_env.tasks.Disturbance``)."""
    params = np.asarray(params, dtype=np.float64)
    out = np.empty((params.shape[0], 3))
    for n in range(params.shape[0]):
        _disturbance(float(t[n]), params[n], impulse_duration, out[n])
    return out


# -- the simulator's hot loop -------------------------------------------------------------------------------------


@kernel
def _keep(rotor_speed, queue, lo, head, speeds, slots) -> None:
    """Copy what :func:`_advance_block` changes in place, so that it can give a block back unchanged: the rotor
    speeds of bodies ``lo, lo + 1, ...`` into ``speeds`` (``(B, 4)``, or ``(0, 4)`` without the rotor model) and
    their entries of the queue's slots ``head, head + 1, ...`` (mod latency) into ``slots`` (``(count, B, 3)``,
    the slots a control step uses). Element by element: a slice assignment would compile numba's shape-error
    formatting, seconds of a cold start. A kernel of its own: inlined, these loops cost about half a second of
    one."""
    for j in range(speeds.shape[0]):
        for r in range(4):
            speeds[j, r] = rotor_speed[lo + j, r]
    for s in range(slots.shape[0]):
        for j in range(slots.shape[1]):
            for k in range(3):
                slots[s, j, k] = queue[(head + s) % queue.shape[0], lo + j, k]


@kernel
def _give_back(rotor_speed, queue, lo, head, speeds, slots) -> None:
    """Undo what :func:`_keep` copied."""
    for j in range(speeds.shape[0]):
        for r in range(4):
            rotor_speed[lo + j, r] = speeds[j, r]
    for s in range(slots.shape[0]):
        for j in range(slots.shape[1]):
            for k in range(3):
                queue[(head + s) % queue.shape[0], lo + j, k] = slots[s, j, k]


_PHASE, _LIQUID, _J_STATIC, _LIQUID_ROWS = 0, 6, 12, 21
"""Rows of the liquid workspace of a block (row r of body j at ``r * BLOCK + j``): the liquid's phase at the last
stage time (``inertia._liquid_phase``: tanh, cos, sin) and over h / 2, its parameters (mass, r_max, tau, omega,
height, radius) and J_static. Bodies without a liquid hold a constant phase and zero mass."""


@_inline_kernel
def _stage_inertias(lq: np.ndarray, ws: np.ndarray, has_liquid: np.ndarray, lo: int, B: int, stage: int) -> None:
    """J = J_static + DeltaJ_liquid, its inverse and derivative at the RK4 stage time ``stage`` (1, 2) into the
    workspace rows of the bodies of the block that carry a liquid, from the phase half a step before (which it
    moves on: the addition formulas, no trigonometry in the substeps). One loop over the block that the compiler
    vectorizes: the other bodies compute alongside and keep their rows."""
    for j in range(B):
        th, c, s = _load3(lq, _PHASE * BLOCK + j)
        th_d, c_d, s_d = _load3(lq, (_PHASE + 3) * BLOCK + j)
        th, c, s = _liquid_phase_shift(th, c, s, th_d, c_d, s_d)
        _store3(lq, _PHASE * BLOCK + j, (th, c, s))
        m, r_max, tau = _load3(lq, _LIQUID * BLOCK + j)
        omega, height, radius = _load3(lq, (_LIQUID + 3) * BLOCK + j)
        dJ, dJ_dot = _liquid_inertia_terms(th, c, s, m, r_max, tau, omega, height, radius)
        Js = _load9(lq, _J_STATIC * BLOCK + j)
        J = (dJ[0] + Js[0], dJ[1] + Js[1], dJ[2] + Js[2], dJ[3] + Js[3], dJ[4] + Js[4], dJ[5] + Js[5],
             dJ[6] + Js[6], dJ[7] + Js[7], dJ[8] + Js[8])  # fmt: skip
        on = has_liquid[lo + j]
        _store9_where(ws, (_J + 9 * stage) * BLOCK + j, J, on)
        J_inv = _inv3_terms(J[0], J[1], J[2], J[3], J[4], J[5], J[6], J[7], J[8])
        _store9_where(ws, (_J_INV + 9 * stage) * BLOCK + j, J_inv, on)
        _store9_where(ws, (_J_DOT + 9 * stage) * BLOCK + j, dJ_dot, on)


_ALL_MODELS = True
"""Whether the hot loop is compiled with the optional plant models (rotor model, latency, disturbance). The
``lean`` twins set it False: numba prunes the branches on this constant before typing, so that the kernels only
they call are not compiled. A task that uses none of the models runs the lean twins (``uses_optional_models``),
which shortens its cold start by 10-20%."""


@kernel
def _advance_block(
    block, R, W, time, J_static, liquid, has_liquid, disturbance, disturbance_on, impulse_duration, actuator_on,
    actuator, rotor_speed, queue, head, n_sub, h, command, applied, disturbance_mean, saturated,
):  # fmt: skip
    """Bodies ``block * BLOCK ...`` of :func:`_advance` (one unit of its parallel loop). Returns False if a body's
    step left the series' range: this build (``_redo = _no_redo``) then leaves the block as it found it, for
    :func:`_advance_exact` (``_redo = _rkmk4_redo``), which redoes such steps with the closed forms. The closed
    forms are compiled only when first needed: they were a sixth of a cold start."""
    n, latency = R.shape[0], queue.shape[0]
    lo = block * BLOCK
    B = min(n, lo + BLOCK) - lo
    if _ALL_MODELS:  # what the models change in place, kept to give the block back unchanged
        speeds, slots = np.empty((B if actuator_on else 0, 4)), np.empty((min(n_sub, latency), B, 3))
        _keep(rotor_speed, queue, lo, head, speeds, slots)
    ws, tau = np.empty(_ROWS * BLOCK), np.empty((3, B))  # the workspace; the torque of a substep
    J, J_dot, J_inv = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
    speed_sq, yaw, dist = np.empty(4), np.empty(4), np.zeros(3)
    lq = np.empty(_LIQUID_ROWS * BLOCK)  # the liquid workspace
    t = time[lo : lo + B].copy()
    any_liquid = False
    for j in range(B):
        i = lo + j
        _put(R[i], ws, _at(_R, j))
        for k in range(3):
            ws[(_W + k) * BLOCK + j] = W[i, k]
        _put(J_static[i], lq, _at(_J_STATIC, j))
        if has_liquid[i]:
            any_liquid = True
            q = liquid[i]
            ph = _liquid_phase(t[j], q[2], q[3], q[4])
            _store3(lq, _at(_PHASE, j), ph)
            _store3(lq, _at(_PHASE + 3, j), _liquid_phase(0.5 * h, q[2], q[3], 0.0))
            _store3(lq, _at(_LIQUID, j), (q[0], q[1], q[2]))
            _store3(lq, _at(_LIQUID + 3, j), (q[3], q[5], q[6]))
            _liquid_inertia_at(ph[0], ph[1], ph[2], liquid, i, J, J_dot)
            for a in range(3):
                for b in range(3):
                    J[a, b] += J_static[i, a, b]
        else:
            _store3(lq, _at(_PHASE, j), (0.0, 1.0, 0.0))
            _store3(lq, _at(_PHASE + 3, j), (0.0, 1.0, 0.0))
            _store3(lq, _at(_LIQUID, j), (0.0, 0.0, 1.0))
            _store3(lq, _at(_LIQUID + 3, j), (0.0, 0.0, 0.0))
            for a in range(3):
                for b in range(3):
                    J[a, b], J_dot[a, b] = J_static[i, a, b], 0.0
        _inv3(J, J_inv)
        for stage in range(3):
            _put(J, ws, _at(_J + 9 * stage, j))
            _put(J_inv, ws, _at(_J_INV + 9 * stage, j))
            _put(J_dot, ws, _at(_J_DOT + 9 * stage, j))
        for k in range(3):
            applied[i, k], disturbance_mean[i, k] = 0.0, 0.0
        saturated[i] = False
    for s in range(n_sub):
        for j in range(B):
            i = lo + j
            if _ALL_MODELS and latency > 0:
                slot = (head + s) % latency
                for k in range(3):
                    tau[k, j], queue[slot, i, k] = queue[slot, i, k], command[i, k]
            else:
                for k in range(3):
                    tau[k, j] = command[i, k]
            if _ALL_MODELS and actuator_on:
                saturated[i] |= _allocate(
                    tau[0, j],
                    tau[1, j],
                    tau[2, j],
                    actuator[0],
                    actuator[1],
                    actuator[2],
                    actuator[3],
                    actuator[4],
                    actuator[5],
                    speed_sq,
                    yaw,
                )
                for r in range(4):
                    target = np.sqrt(speed_sq[r])
                    rotor_speed[i, r] = target + (rotor_speed[i, r] - target) * actuator[6]
                    speed_sq[r] = rotor_speed[i, r] * rotor_speed[i, r]
                _mix(speed_sq, actuator[1], actuator[2], actuator[3], dist)
                for k in range(3):
                    tau[k, j] = dist[k]
            for k in range(3):
                applied[i, k] += tau[k, j]
            if _ALL_MODELS and disturbance_on:
                _disturbance(t[j], disturbance[i], impulse_duration, dist)
                for k in range(3):
                    disturbance_mean[i, k] += dist[k]
                    tau[k, j] += dist[k]
            for k in range(3):
                ws[(_TAU + k) * BLOCK + j] = tau[k, j]
        if any_liquid:  # the step's start is the previous step's end (stage 2, kept below)
            for stage in range(1, 3):
                _stage_inertias(lq, ws, has_liquid, lo, B, stage)
        if _rkmk4_inlined(ws, B, h) and not _redo(ws, B, h):
            if _ALL_MODELS:
                _give_back(rotor_speed, queue, lo, head, speeds, slots)
            return False
        for j in range(B):
            t[j] += h
        if any_liquid:  # (the stages of the bodies without a liquid are all the same)
            for e in range(9):
                for first, last in ((_J, _J + 18), (_J_INV, _J_INV + 18), (_J_DOT, _J_DOT + 18)):
                    for j in range(B):
                        ws[(first + e) * BLOCK + j] = ws[(last + e) * BLOCK + j]
    for j in range(B):
        i = lo + j
        time[i] = t[j]
        for a in range(3):
            W[i, a] = ws[(_W + a) * BLOCK + j]
            applied[i, a] /= n_sub
            disturbance_mean[i, a] /= n_sub
            for b in range(3):
                R[i, a, b] = ws[(_R + 3 * a + b) * BLOCK + j]
    return True


_redo = _no_redo
_advance_block_exact = kernel_twin(_advance_block.py_func, "exact", _redo=_rkmk4_redo_inlined)
_advance_block_lean = kernel_twin(_advance_block.py_func, "lean", _ALL_MODELS=False)


def _advance(
    action, max_torque, R, W, time, J_static, liquid, has_liquid, disturbance, disturbance_on, impulse_duration,
    actuator_on, actuator, rotor_speed, queue, head, n_sub, h, command, applied, disturbance_mean, saturated, pending,
):  # fmt: skip
    """One control step of every body: ``n_sub`` physics steps of ``h`` s with the command held.

    The command is ``clip(action, -1, 1) * max_torque`` (N m, written to ``command``). Returns 0, having changed
    nothing, if ``action`` has a non-finite entry, else 1; or 2 if some blocks of bodies are left for
    :func:`_advance_exact`, which their bodies' entries of ``pending`` mark (a body's step left the series'
    range, ``|Omega| h`` large: never at the env's defaults). Per physics step: the command issued
    ``queue.shape[0]`` steps earlier (the latency queue, a ring buffer at ``head``), through the rotor model
    (``actuator = (thrust, b, d, k/b, lo^2, hi^2, lag decay per step)``), plus the disturbance torque at the step's
    start, held over the step; the liquid's inertia at the RK4 stage times (its phase exact at the control step's
    start, then shifted half a physics step at a time by the addition formulas, which agree with the direct
    evaluation to about 1e-15 over a control step). Writes the mean applied control torque, mean disturbance and
    saturation flags. Bodies go through the integrator in blocks of :data:`BLOCK` (in parallel when compiled
    with ``parallel=True``).
    """
    n = R.shape[0]
    for i in range(n):
        for k in range(3):
            if not np.isfinite(action[i, k]):
                return 0
    for i in range(n):
        for k in range(3):
            command[i, k] = min(max(action[i, k], -1.0), 1.0) * max_torque[k]
    for block in nb.prange((n + BLOCK - 1) // BLOCK):
        done = _advance_block(
            block, R, W, time, J_static, liquid, has_liquid, disturbance, disturbance_on, impulse_duration,
            actuator_on, actuator, rotor_speed, queue, head, n_sub, h, command, applied, disturbance_mean, saturated,
        )  # fmt: skip
        for i in range(block * BLOCK, min(n, (block + 1) * BLOCK)):
            pending[i] = not done
    for i in range(n):
        if pending[i]:
            return 2
    return 1


@kernel
def _advance_exact(
    pending, R, W, time, J_static, liquid, has_liquid, disturbance, disturbance_on, impulse_duration, actuator_on,
    actuator, rotor_speed, queue, head, n_sub, h, command, applied, disturbance_mean, saturated,
):  # fmt: skip
    """The blocks that :func:`_advance` left ``pending`` (the same arguments, less its first two), from their
    start, redoing the steps that left the series' range with the closed forms."""
    for block in range((R.shape[0] + BLOCK - 1) // BLOCK):
        if pending[block * BLOCK]:
            _advance_block_exact(
                block, R, W, time, J_static, liquid, has_liquid, disturbance, disturbance_on, impulse_duration,
                actuator_on, actuator, rotor_speed, queue, head, n_sub, h, command, applied, disturbance_mean,
                saturated,
            )  # fmt: skip


_advance_serial = kernel(_advance)
_advance_parallel = parallel_kernel(_advance)
_advance_serial_lean = kernel_twin(_advance, "lean", _advance_block=_advance_block_lean)
_advance_parallel_lean = kernel_twin(_advance, "parallel_lean", parallel=True, _advance_block=_advance_block_lean)
_ADVANCE = ((_advance_serial, _advance_parallel), (_advance_serial_lean, _advance_parallel_lean))
"""The drivers by ``[lean][parallel]``."""


def uses_optional_models(actuator_on: bool, disturbance_on: bool, latency: int) -> bool:
    """Whether a control step needs the hot loop's full build (the rotor model, the disturbance or a latency
    queue), or can run the ``lean`` one (see :data:`_ALL_MODELS`)."""
    return bool(actuator_on or disturbance_on or latency > 0)


def advance(*args) -> bool:
    """Run the compiled control step (see ``_advance``, its arguments but ``pending``) on one core or, for large
    batches, on all of them, and :func:`_advance_exact` if need be. Returns False if the action is not finite."""
    n, disturbance_on, actuator_on, queue = args[0].shape[0], args[9], args[11], args[14]  # (_advance's order)
    lean = not uses_optional_models(actuator_on, disturbance_on, queue.shape[0])
    pending = np.empty(n, dtype=np.bool_)
    status = _ADVANCE[lean][n >= PARALLEL_THRESHOLD](*args, pending)
    if status == 2:
        _advance_exact(pending, *args[2:])
    return status != 0
