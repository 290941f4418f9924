"""The rigid-body integrator and the plant's control step, compiled: the hot loop of the simulator.

Plant (seed paper eqs 12-13 with the full, possibly time-varying inertia ``J = J0 + DeltaJ``, eq 16)::

    dR/dt         = R hat(Omega)                              (eq 13; R: body -> inertial)
    J dOmega/dt   = tau - Omega x J Omega - Jdot Omega        (Jdot = 0 for a static payload)

One step is a fourth-order Runge-Kutta-Munthe-Kaas step: classical RK4 on ``(u, Omega)`` in the local chart
``R(t_k + s) = R_k exp(hat(u(s)))``, ``du/ds = Jr^-1(u) Omega`` (eq 14 in the chart), then
``R_{k+1} = R_k exp(u)``. ``R`` stays a rotation to round-off without re-projection; the error is O(dt^4).
:func:`rkmk4_step` is that step for one body, on tuples; everything else here moves data in and out of it.

The integrator works on blocks of up to :data:`BLOCK` bodies in a flat workspace (:data:`WORKSPACE`): row r of
body j is ``ws[r * BLOCK + j]``. A row stride known at compile time, and array accesses only in the loop itself or
in small plain kernels that LLVM inlines (an IR-inlined function that takes an array brings reference counting
into the loop), are what let the compiler vectorize the step over the bodies.

:func:`advance` is one control step of every body: the plant's inputs (latency queue, rotor model, disturbance)
and ``n_sub`` RKMK4 steps, reading and writing the per-env buffer ``state`` (:data:`~quad_env.sim.layout.STATE`)
by named fields.
"""

from __future__ import annotations

import numpy as np

from quad_env.sim.actuators import allocate_into, disturbance_into, mix_into
from quad_env.sim.inertia import (
    inv3,
    inv3_into,
    liquid_inertia_into,
    liquid_inertia_terms,
    liquid_moving,
    liquid_phase,
    liquid_phase_of,
    liquid_phase_shift,
)
from quad_env.sim.jit import (
    PARALLEL_THRESHOLD,
    fast_inline,
    fast_kernel,
    inline_kernel,
    kernel,
    kernel_twin,
    parallel_kernel,
    prange,
)
from quad_env.sim.layout import ACTUATOR, FLAGS, LIQUID, PARAMS, STATE, TORQUES, fields, size, view
from quad_env.sim.so3 import (
    JR_INV_THRESHOLD,
    SERIES_THRESHOLD,
    exp_ab,
    exp_ab_series,
    jr_inv_coefficient,
    jr_inv_coefficient_series,
    matmul3,
    quadratic_form,
)

__all__ = [
    "BLOCK",
    "WORKSPACE",
    "LIQUID_WORKSPACE",
    "rkmk4_step",
    "step_batch",
    "advance",
    "advance_exact",
    "advance_parallel",
    "advance_parallel_lean",
    "advance_inline",
    "advance_inline_lean",
    "uses_optional_models",
]

BLOCK = 64
"""Bodies advanced together by one call of the vectorized integrator (and the unit of parallel work)."""

WORKSPACE = fields(
    "Workspace",
    [
        ("R", (9,)),  # row-major
        ("Omega", (3,)),
        ("torque", (3,)),
        ("J", (3, 9)),  # at the step's start, midpoint and end: row J.start + 9 s + 3 a + b
        ("J_inv", (3, 9)),
        ("J_dot", (3, 9)),
        ("R_old", (9,)),  # R and Omega before the step
        ("Omega_old", (3,)),
        ("worst", ()),  # the step's |u|^2 / threshold^2 (see rkmk4_step)
    ],
)
"""Rows of the integrator's workspace (each row holds :data:`BLOCK` bodies)."""

LIQUID_WORKSPACE = fields(
    "LiquidWorkspace",
    [
        ("phase", (3,)),  # the liquid's phase at the last stage time (liquid_phase: tanh, cos, sin)
        ("phase_step", (3,)),  # and over h / 2
        ("liquid", (6,)),  # mass, r_max, tau, omega, height, radius
        ("J_static", (9,)),
    ],
)
"""Rows of a block's liquid workspace. Bodies without a liquid hold a constant phase and zero mass."""

_WS, _WS_ROWS = WORKSPACE, size(WORKSPACE)
_LWS, _LWS_ROWS = LIQUID_WORKSPACE, size(LIQUID_WORKSPACE)


@fast_inline
def _at(row: int, j: int) -> int:
    """Flat index of row ``row`` of body j. The helpers below take it, not the row: a row constant passed to a
    compiled function would compile it once more for each value."""
    return row * BLOCK + j


@fast_kernel
def _load3(ws: np.ndarray, o: int) -> tuple[float, float, float]:
    """Three rows of a workspace from flat index ``o`` (see :func:`_at`)."""
    return ws[o], ws[o + BLOCK], ws[o + 2 * BLOCK]


@fast_kernel
def _load9(ws: np.ndarray, o: int) -> tuple:
    return (ws[o], ws[o + BLOCK], ws[o + 2 * BLOCK], ws[o + 3 * BLOCK], ws[o + 4 * BLOCK], ws[o + 5 * BLOCK],
            ws[o + 6 * BLOCK], ws[o + 7 * BLOCK], ws[o + 8 * BLOCK])  # fmt: skip


@fast_kernel
def _store3(ws: np.ndarray, o: int, v: tuple) -> None:
    ws[o], ws[o + BLOCK], ws[o + 2 * BLOCK] = v[0], v[1], v[2]


@fast_kernel
def _store9(ws: np.ndarray, o: int, v: tuple) -> None:
    ws[o], ws[o + BLOCK], ws[o + 2 * BLOCK], ws[o + 3 * BLOCK], ws[o + 4 * BLOCK] = v[0], v[1], v[2], v[3], v[4]
    ws[o + 5 * BLOCK], ws[o + 6 * BLOCK], ws[o + 7 * BLOCK], ws[o + 8 * BLOCK] = v[5], v[6], v[7], v[8]


@fast_kernel
def _store9_where(ws: np.ndarray, o: int, v: tuple, on: bool) -> None:
    """:func:`_store9` where ``on``; else the rows keep their values (a select, not a branch around the stores)."""
    w = _load9(ws, o)
    _store9(ws, o, (v[0] if on else w[0], v[1] if on else w[1], v[2] if on else w[2], v[3] if on else w[3],
                    v[4] if on else w[4], v[5] if on else w[5], v[6] if on else w[6], v[7] if on else w[7],
                    v[8] if on else w[8]))  # fmt: skip


# -- one RKMK4 step of one body ------------------------------------------------------------------------------------


@fast_inline
def _accel(J, J_inv, J_dot, x0, x1, x2, t) -> tuple[float, float, float]:
    """dOmega/dt = J^-1 (tau - Omega x J Omega - Jdot Omega) at Omega = x (eq 12 with Jdot); J, J_inv, J_dot:
    9-tuples, t = tau."""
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


@fast_inline
def _chart_rate(c, k0, k1, k2, x0, x1, x2, series_only) -> tuple[float, float, float, float]:
    """du/ds = Jr^-1(u) x (eq 14) at the chart coordinate u = c k; also returns |u|^2."""
    u0, u1, u2 = c * k0, c * k1, c * k2
    uu = u0 * u0 + u1 * u1 + u2 * u2
    D = jr_inv_coefficient_series(uu) if series_only else jr_inv_coefficient(uu)
    p0, p1, p2 = u1 * x2 - u2 * x1, u2 * x0 - u0 * x2, u0 * x1 - u1 * x0
    q0, q1, q2 = u1 * p2 - u2 * p1, u2 * p0 - u0 * p2, u0 * p1 - u1 * p0
    return x0 + 0.5 * p0 + D * q0, x1 + 0.5 * p1 + D * q1, x2 + 0.5 * p2 + D * q2, uu


@fast_inline
def rkmk4_step(R, W, tau, J, J_inv, J_dot, h, series_only) -> tuple:
    """One RKMK4 step of one body: ``(R_next, W_next, worst)`` from R (9-tuple, row-major), W (3-tuple), the
    torque tau (3-tuple) and J, J_inv, J_dot (3-tuples of 9-tuples: values at the step's start, midpoint and end).

    With ``series_only`` the coefficients of Jr^-1 and exp are their Taylor series (no branch, no call);
    otherwise :mod:`quad_env.sim.so3`'s coefficient functions, which are the same series below their thresholds.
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
    worst = max(max(uu2, uu3, uu4) * (1.0 / JR_INV_THRESHOLD**2), uu * (1.0 / SERIES_THRESHOLD**2))
    if series_only:
        a, b = exp_ab_series(uu)
    else:
        a, b = exp_ab(uu)
    return matmul3(R, quadratic_form(u0, u1, u2, a, b)), W_next, worst  # R exp(hat(u)) (eq 7)


# -- a block of bodies ---------------------------------------------------------------------------------------------


@fast_kernel
def _rkmk4(ws: np.ndarray, n: int, h: float) -> bool:
    """One RKMK4 step of bodies 0 ... n - 1 of a workspace, in place, with the series coefficients, in one
    branch-free (vectorized) loop; R and Omega before the step go to their ``_old`` rows. Returns whether a body's
    chart coordinate left the series' range (``|Omega| h`` large: never at the env's defaults); then finish with
    :func:`_rkmk4_redo`."""
    for j in range(n):  # (the loads are written out here: a helper that makes them all would not be inlined)
        R, W = _load9(ws, _at(_WS.R.start, j)), _load3(ws, _at(_WS.Omega.start, j))
        tau = _load3(ws, _at(_WS.torque.start, j))
        J = _load9(ws, _at(_WS.J.start, j)), _load9(ws, _at(_WS.J.start + 9, j)), _load9(ws, _at(_WS.J.start + 18, j))
        J_inv = (_load9(ws, _at(_WS.J_inv.start, j)), _load9(ws, _at(_WS.J_inv.start + 9, j)),
                 _load9(ws, _at(_WS.J_inv.start + 18, j)))  # fmt: skip
        J_dot = (_load9(ws, _at(_WS.J_dot.start, j)), _load9(ws, _at(_WS.J_dot.start + 9, j)),
                 _load9(ws, _at(_WS.J_dot.start + 18, j)))  # fmt: skip
        R_next, W_next, worst = rkmk4_step(R, W, tau, J, J_inv, J_dot, h, True)
        _store9(ws, _at(_WS.R_old.start, j), R)
        _store3(ws, _at(_WS.Omega_old.start, j), W)
        _store9(ws, _at(_WS.R.start, j), R_next)
        _store3(ws, _at(_WS.Omega.start, j), W_next)
        ws[_WS.worst.start * BLOCK + j] = worst
    worst = 0.0
    for j in range(n):
        worst = max(worst, ws[_WS.worst.start * BLOCK + j])
    return worst >= 1.0


@fast_kernel
def _rkmk4_redo(ws: np.ndarray, n: int, h: float) -> bool:
    """Redo the bodies that :func:`_rkmk4` flagged, from their ``_old`` rows, with the closed-form coefficients:
    the RKMK4 step either way. Returns True (the step is done)."""
    for j in range(n):
        if ws[_WS.worst.start * BLOCK + j] >= 1.0:
            R, W = _load9(ws, _at(_WS.R_old.start, j)), _load3(ws, _at(_WS.Omega_old.start, j))
            tau = _load3(ws, _at(_WS.torque.start, j))
            J = (_load9(ws, _at(_WS.J.start, j)), _load9(ws, _at(_WS.J.start + 9, j)),
                 _load9(ws, _at(_WS.J.start + 18, j)))  # fmt: skip
            J_inv = (_load9(ws, _at(_WS.J_inv.start, j)), _load9(ws, _at(_WS.J_inv.start + 9, j)),
                     _load9(ws, _at(_WS.J_inv.start + 18, j)))  # fmt: skip
            J_dot = (_load9(ws, _at(_WS.J_dot.start, j)), _load9(ws, _at(_WS.J_dot.start + 9, j)),
                     _load9(ws, _at(_WS.J_dot.start + 18, j)))  # fmt: skip
            R_next, W_next, _ = rkmk4_step(R, W, tau, J, J_inv, J_dot, h, False)
            _store9(ws, _at(_WS.R.start, j), R_next)
            _store3(ws, _at(_WS.Omega.start, j), W_next)
    return True


@fast_inline
def _no_redo(ws: np.ndarray, n: int, h: float) -> bool:
    """What :func:`_advance_block` has in place of :func:`_rkmk4_redo`: the step cannot be finished here."""
    return False


# The control step's builds: the same loops compiled without fused multiply-adds, as the plant's control step has
# always integrated (dynamics.step, above, may fuse them: the two agree to rounding). Kernels of their own, called
# once per physics step of a block: IR-inlined into the block function, their loop was no longer vectorized.
_rkmk4_plain, _rkmk4_redo_plain = kernel_twin(_rkmk4.py_func, "plain"), kernel_twin(_rkmk4_redo.py_func, "plain")


@kernel
def _put(M: np.ndarray, ws: np.ndarray, o: int) -> None:
    """Nine rows of a workspace from flat index ``o`` (see :func:`_at`) <- the entries of the (3, 3) matrix M."""
    for a in range(3):
        for b in range(3):
            ws[o + (3 * a + b) * BLOCK] = M[a, b]


@kernel
def step_batch(R, W, torque, J, J_dot, h):
    """A step of every body (``quad_env.dynamics.step``); J, J_dot: (3, N, 3, 3) stage values. Returns new
    arrays."""
    n = R.shape[0]
    R_out, W_out = np.empty_like(R), np.empty_like(W)
    ws, inv = np.empty(_WS_ROWS * BLOCK), np.empty((3, 3))
    for lo in range(0, n, BLOCK):
        B = min(n, lo + BLOCK) - lo
        for j in range(B):
            i = lo + j
            _put(R[i], ws, _at(_WS.R.start, j))
            for a in range(3):
                ws[(_WS.Omega.start + a) * BLOCK + j], ws[(_WS.torque.start + a) * BLOCK + j] = W[i, a], torque[i, a]
            for s in range(3):
                inv3_into(J[s, i], inv)
                _put(J[s, i], ws, _at(_WS.J.start + 9 * s, j))
                _put(inv, ws, _at(_WS.J_inv.start + 9 * s, j))
                _put(J_dot[s, i], ws, _at(_WS.J_dot.start + 9 * s, j))
        if _rkmk4(ws, B, h):
            _rkmk4_redo(ws, B, h)
        for j in range(B):
            i = lo + j
            for a in range(3):
                W_out[i, a] = ws[(_WS.Omega.start + a) * BLOCK + j]
                for b in range(3):
                    R_out[i, a, b] = ws[(_WS.R.start + 3 * a + b) * BLOCK + j]
    return R_out, W_out


# -- the control step of the plant -----------------------------------------------------------------------------


@kernel
def _keep(rotor_speed, yaw_torque, queue, lo, head, speeds, slots) -> None:
    """Copy what :func:`_advance_block` changes in place, so that it can give a block back unchanged: the rotor
    speeds and the low-passed yaw command of bodies ``lo, lo + 1, ...`` into ``speeds`` (``(B, 5)``, or ``(0, 5)``
    without the rotor model) and their entries of the queue's slots ``head, head + 1, ...`` (mod its length) into
    ``slots`` (``(count, B, 3)``, the slots a control step uses). Element by element: a slice assignment would
    compile numba's shape-error formatting, seconds of a cold start. A kernel of its own: inlined, these loops cost
    about half a second of one."""
    for j in range(speeds.shape[0]):
        for r in range(4):
            speeds[j, r] = rotor_speed[lo + j, r]
        speeds[j, 4] = yaw_torque[lo + j]
    for s in range(slots.shape[0]):
        for j in range(slots.shape[1]):
            for k in range(3):
                slots[s, j, k] = queue[(head + s) % queue.shape[0], lo + j, k]


@kernel
def _give_back(rotor_speed, yaw_torque, queue, lo, head, speeds, slots) -> None:
    """Undo what :func:`_keep` copied."""
    for j in range(speeds.shape[0]):
        for r in range(4):
            rotor_speed[lo + j, r] = speeds[j, r]
        yaw_torque[lo + j] = speeds[j, 4]
    for s in range(slots.shape[0]):
        for j in range(slots.shape[1]):
            for k in range(3):
                queue[(head + s) % queue.shape[0], lo + j, k] = slots[s, j, k]


@kernel
def _change_payload(i, W, J_static, J_after, payload_time, release) -> None:
    """Body i grasps or lets go of its payload, in an instant (at a control step's start); then ``J_static <-
    J_after``, and the change is done (``payload_time <- inf``). (Payload changes are for box payloads: J_static is
    the whole J.)

    A grasp (``release`` False) is an inelastic collision with a payload at rest, internal to the vehicle and the
    box: the total angular momentum ``J Omega`` is conserved, so ``Omega <- J_after^-1 J_static Omega`` (the energy
    falls). A release applies no impulse to the body: ``Omega`` is continuous, and the box leaves with its own share
    ``(J_static - J_after) Omega`` of the angular momentum (the body's energy falls by the box's)."""
    if not release:
        L0 = J_static[i, 0, 0] * W[i, 0] + J_static[i, 0, 1] * W[i, 1] + J_static[i, 0, 2] * W[i, 2]
        L1 = J_static[i, 1, 0] * W[i, 0] + J_static[i, 1, 1] * W[i, 1] + J_static[i, 1, 2] * W[i, 2]
        L2 = J_static[i, 2, 0] * W[i, 0] + J_static[i, 2, 1] * W[i, 1] + J_static[i, 2, 2] * W[i, 2]
        A = J_after[i]
        v = inv3(A[0, 0], A[0, 1], A[0, 2], A[1, 0], A[1, 1], A[1, 2], A[2, 0], A[2, 1], A[2, 2])
        W[i, 0], W[i, 1], W[i, 2] = (
            v[0] * L0 + v[1] * L1 + v[2] * L2,
            v[3] * L0 + v[4] * L1 + v[5] * L2,
            (v[6] * L0 + v[7] * L1 + v[8] * L2),
        )
    for a in range(3):
        for b in range(3):
            J_static[i, a, b] = J_after[i, a, b]
    payload_time[i] = np.inf


@inline_kernel
def _stage_inertias(lq: np.ndarray, ws: np.ndarray, has_liquid: np.ndarray, lo: int, B: int, stage: int) -> None:
    """J = J_static + DeltaJ_liquid, its inverse and derivative at the RK4 stage time ``stage`` (1, 2) into the
    workspace rows of the bodies of the block that carry a liquid, from the phase half a step before (which it
    moves on: the addition formulas, no trigonometry in the substeps). One loop over the block that the compiler
    vectorizes where it is inlined (the block's own workspaces cannot alias): the other bodies compute alongside and
    keep their rows."""
    for j in range(B):
        th, c, s = _load3(lq, _LWS.phase.start * BLOCK + j)
        th_d, c_d, s_d = _load3(lq, _LWS.phase_step.start * BLOCK + j)
        th, c, s = liquid_phase_shift(th, c, s, th_d, c_d, s_d)
        _store3(lq, _LWS.phase.start * BLOCK + j, (th, c, s))
        m, r_max, tau = _load3(lq, _LWS.liquid.start * BLOCK + j)
        omega, height, radius = _load3(lq, (_LWS.liquid.start + 3) * BLOCK + j)
        dJ, dJ_dot = liquid_inertia_terms(th, c, s, m, r_max, tau, omega, height, radius)
        Js = _load9(lq, _LWS.J_static.start * BLOCK + j)
        J = (dJ[0] + Js[0], dJ[1] + Js[1], dJ[2] + Js[2], dJ[3] + Js[3], dJ[4] + Js[4], dJ[5] + Js[5],
             dJ[6] + Js[6], dJ[7] + Js[7], dJ[8] + Js[8])  # fmt: skip
        on = has_liquid[lo + j]
        _store9_where(ws, (_WS.J.start + 9 * stage) * BLOCK + j, J, on)
        J_inv = inv3(J[0], J[1], J[2], J[3], J[4], J[5], J[6], J[7], J[8])
        _store9_where(ws, (_WS.J_inv.start + 9 * stage) * BLOCK + j, J_inv, on)
        _store9_where(ws, (_WS.J_dot.start + 9 * stage) * BLOCK + j, dJ_dot, on)


_ALL_MODELS = True
"""Whether the hot loop is compiled with the optional plant models (rotor model, latency, disturbance). The
``lean`` twins set it False: numba prunes the branches on this constant before typing, so that the kernels only
they call are not compiled. A task that uses none of the models runs the lean twins (``uses_optional_models``),
which shortens its cold start by 10-20%."""


@inline_kernel
def _plant_views(state, n):
    """The fields of ``STATE`` that the plant reads and writes, as views, in the order :func:`_advance_block` unpacks
    them: made once per control step by the drivers (a view made in each block is a reference count on the one state
    buffer, and the blocks run in parallel)."""
    S = STATE
    return (view(state, n, S.R), view(state, n, S.Omega), view(state, n, S.time), view(state, n, S.J_static),
            view(state, n, S.liquid), view(state, n, S.disturbance), view(state, n, S.rotor_speed),
            view(state, n, S.yaw_torque), view(state, n, S.lag_decay), view(state, n, S.fault_time),
            view(state, n, S.rotor_efficiency),
            view(state, n, S.payload_time), view(state, n, S.J_after), view(state, n, S.latency))  # fmt: skip


@kernel
def _advance_block(block, plant, params, has_liquid, queue, head, config, torques, flags):
    """Bodies ``block * BLOCK ...`` of :func:`_advance` (one unit of its parallel loop). Returns False if a body's
    step left the series' range: this build (``_redo = _no_redo``) then leaves the block as it found it, for
    :func:`advance_exact` (``_redo = _rkmk4_redo``), which redoes such steps with the closed forms. The closed
    forms are compiled only when first needed: they were a sixth of a cold start."""
    n, slots_in_queue = has_liquid.shape[0], queue.shape[0]
    (
        R,
        W,
        time,
        J_static,
        liquid,
        disturbance,
        rotor_speed,
        yaw_torque,
        lag_decay,
        fault_time,
        efficiency,
        payload_time,
        J_after,
        latency,
    ) = plant
    actuator = params[PARAMS.actuator.start : PARAMS.actuator.stop]
    command, applied = torques[TORQUES.torque_command], torques[TORQUES.torque]
    disturbance_mean, saturated = torques[TORQUES.disturbance_torque], flags[FLAGS.actuator_saturated]
    n_sub, h = config.n_sub, config.h
    lo = block * BLOCK
    B = min(n, lo + BLOCK) - lo
    if _ALL_MODELS:  # what the models change in place, kept to give the block back unchanged
        speeds, slots = np.empty((B if config.actuator_on else 0, 5)), np.empty((min(n_sub, slots_in_queue), B, 3))
        _keep(rotor_speed, yaw_torque, queue, lo, head, speeds, slots)
    ws, tau = np.empty(_WS_ROWS * BLOCK), np.empty((3, B))  # the workspace; the torque of a substep
    J, J_dot, J_inv = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
    speed_sq, yaw, dist = np.empty(4), np.empty(4), np.zeros(3)
    lq = np.empty(_LWS_ROWS * BLOCK)  # the liquid workspace
    t = time[lo : lo + B].copy()
    any_liquid = False
    for j in range(B):
        i = lo + j
        if _ALL_MODELS and config.payload_change_on and t[j] >= payload_time[i]:
            _change_payload(i, W, J_static, J_after, payload_time, config.payload_release)
        _put(R[i], ws, _at(_WS.R.start, j))
        for k in range(3):
            ws[(_WS.Omega.start + k) * BLOCK + j] = W[i, k]
        _put(J_static[i], lq, _at(_LWS.J_static.start, j))
        if has_liquid[i]:
            any_liquid = True
            q, L = liquid[i], LIQUID
            ph = liquid_phase_of(liquid, i, t[j])
            # a liquid at rest (before its start, on a control step's start: see core) stays so for the step
            moving = liquid_moving(liquid, i, t[j])
            _store3(lq, _at(_LWS.phase.start, j), ph)
            _store3(lq, _at(_LWS.phase_step.start, j), liquid_phase(0.5 * h, q[L.tau], q[L.omega], 0.0))
            _store3(lq, _at(_LWS.liquid.start, j), (q[L.mass], q[L.r_max] if moving else 0.0, q[L.tau]))
            _store3(lq, _at(_LWS.liquid.start + 3, j), (q[L.omega], q[L.height], q[L.radius]))
            liquid_inertia_into(ph[0], ph[1], ph[2], moving, liquid, i, J, J_dot)
            for a in range(3):
                for b in range(3):
                    J[a, b] += J_static[i, a, b]
        else:
            _store3(lq, _at(_LWS.phase.start, j), (0.0, 1.0, 0.0))
            _store3(lq, _at(_LWS.phase_step.start, j), (0.0, 1.0, 0.0))
            _store3(lq, _at(_LWS.liquid.start, j), (0.0, 0.0, 1.0))
            _store3(lq, _at(_LWS.liquid.start + 3, j), (0.0, 0.0, 0.0))
            for a in range(3):
                for b in range(3):
                    J[a, b], J_dot[a, b] = J_static[i, a, b], 0.0
        inv3_into(J, J_inv)
        for stage in range(3):
            _put(J, ws, _at(_WS.J.start + 9 * stage, j))
            _put(J_inv, ws, _at(_WS.J_inv.start + 9 * stage, j))
            _put(J_dot, ws, _at(_WS.J_dot.start + 9 * stage, j))
        for k in range(3):
            applied[i, k], disturbance_mean[i, k] = 0.0, 0.0
        saturated[i] = False
    A = ACTUATOR
    for s in range(n_sub):
        for j in range(B):
            i = lo + j
            if _ALL_MODELS and slots_in_queue > 0:  # the command in, the one issued latency[i] steps before out
                slot = (head + s) % slots_in_queue
                past = (slot + slots_in_queue - int(latency[i])) % slots_in_queue
                for k in range(3):
                    queue[slot, i, k] = command[i, k]
                for k in range(3):
                    tau[k, j] = queue[past, i, k]
            else:
                for k in range(3):
                    tau[k, j] = command[i, k]
            if _ALL_MODELS and config.actuator_on:  # the yaw command low-passed (as a flight controller does)
                yaw_torque[i] = tau[2, j] + (yaw_torque[i] - tau[2, j]) * actuator[A.yaw_decay]
                saturated[i] |= allocate_into(
                    tau[0, j], tau[1, j], yaw_torque[i], actuator[A.thrust], actuator[A.thrust_coeff], actuator[A.arm],
                    actuator[A.drag_ratio], actuator[A.speed_sq_low], actuator[A.speed_sq_high], speed_sq, yaw,
                )  # fmt: skip
                for r in range(4):
                    target = np.sqrt(speed_sq[r])
                    rotor_speed[i, r] = target + (rotor_speed[i, r] - target) * lag_decay[i]
                    speed_sq[r] = rotor_speed[i, r] * rotor_speed[i, r]
                if t[j] >= fault_time[i]:  # a rotor has lost efficiency: less thrust and drag for its speed
                    for r in range(4):
                        speed_sq[r] *= efficiency[i, r]
                mix_into(speed_sq, actuator[A.thrust_coeff], actuator[A.arm], actuator[A.drag_ratio], dist)
                for k in range(3):
                    tau[k, j] = dist[k]
            for k in range(3):
                applied[i, k] += tau[k, j]
            if _ALL_MODELS and config.disturbance_on:
                disturbance_into(t[j], disturbance[i], config.impulse_duration, dist)
                for k in range(3):
                    disturbance_mean[i, k] += dist[k]
                    tau[k, j] += dist[k]
            for k in range(3):
                ws[(_WS.torque.start + k) * BLOCK + j] = tau[k, j]
        if any_liquid:  # the step's start is the previous step's end (stage 2, kept below)
            for stage in range(1, 3):
                _stage_inertias(lq, ws, has_liquid, lo, B, stage)
        if _rkmk4_plain(ws, B, h) and not _redo(ws, B, h):
            if _ALL_MODELS:
                _give_back(rotor_speed, yaw_torque, queue, lo, head, speeds, slots)
            return False
        for j in range(B):
            t[j] += h
        if any_liquid:  # (the stages of the bodies without a liquid are all the same)
            for e in range(9):
                for first in (_WS.J.start, _WS.J_inv.start, _WS.J_dot.start):
                    for j in range(B):
                        ws[(first + e) * BLOCK + j] = ws[(first + 18 + e) * BLOCK + j]
    for j in range(B):
        i = lo + j
        time[i] = t[j]
        for a in range(3):
            W[i, a] = ws[(_WS.Omega.start + a) * BLOCK + j]
            applied[i, a] /= n_sub
            disturbance_mean[i, a] /= n_sub
            for b in range(3):
                R[i, a, b] = ws[(_WS.R.start + 3 * a + b) * BLOCK + j]
    return True


_redo = _no_redo
_advance_block_exact = kernel_twin(_advance_block.py_func, "exact", _redo=_rkmk4_redo_plain)
_advance_block_lean = kernel_twin(_advance_block.py_func, "lean", _ALL_MODELS=False)


def _advance(action, state, params, has_liquid, queue, head, config, torques, flags):
    """One control step of every body: ``config.n_sub`` physics steps of ``config.h`` s with the command held.

    The command is ``clip(action, -1, 1) * max_torque`` (N m, written to ``torques.torque_command``). Returns 0,
    having changed nothing, if ``action`` has a non-finite entry, else 1; or 2 if some blocks of bodies are left
    for :func:`advance_exact`, which their bodies' ``flags.pending`` mark (a body's step left the series' range,
    ``|Omega| h`` large: never at the env's defaults). Per physics step: the command issued ``STATE.latency``
    steps earlier (the latency queue: a ring buffer at ``head`` whose slots outnumber every body's latency; each
    step writes the command in at ``head + s`` first), through the rotor model (``PARAMS.actuator``, the body's lag
    ``STATE.lag_decay``),
    plus the disturbance torque at the step's start, held over the step; the liquid's inertia at the RK4 stage
    times (its phase exact at the control step's start, then shifted half a physics step at a time by the
    addition formulas, which agree with the direct evaluation to about 1e-15 over a control step). Writes the
    mean applied control torque, mean disturbance and saturation flags. Bodies go through the integrator in
    blocks of :data:`BLOCK` (in parallel when compiled with ``parallel=True``).
    """
    n = action.shape[0]
    plant = _plant_views(state, n)
    max_torque, command = params[PARAMS.max_torque.start : PARAMS.max_torque.stop], torques[TORQUES.torque_command]
    pending = flags[FLAGS.pending]
    for i in range(n):
        for k in range(3):
            if not np.isfinite(action[i, k]):
                return 0
    for i in range(n):
        for k in range(3):
            command[i, k] = min(max(action[i, k], -1.0), 1.0) * max_torque[k]
    for block in prange((n + BLOCK - 1) // BLOCK):
        done = _advance_block(block, plant, params, has_liquid, queue, head, config, torques, flags)
        for i in range(block * BLOCK, min(n, (block + 1) * BLOCK)):
            pending[i] = not done
    for i in range(n):
        if pending[i]:
            return 2
    return 1


@kernel
def advance_exact(state, params, has_liquid, queue, head, config, torques, flags):
    """Finish a control step that :func:`advance`'s drivers left pending (status 2): the blocks whose
    ``flags.pending`` is set, from their start (the same arguments, less the action), redoing the steps that left
    the series' range with the closed forms."""
    pending, plant = flags[FLAGS.pending], _plant_views(state, has_liquid.shape[0])
    for block in range((has_liquid.shape[0] + BLOCK - 1) // BLOCK):
        if pending[block * BLOCK]:
            _advance_block_exact(block, plant, params, has_liquid, queue, head, config, torques, flags)


advance_serial = kernel(_advance)
advance_parallel = parallel_kernel(_advance)
advance_serial_lean = kernel_twin(_advance, "lean", _advance_block=_advance_block_lean)
advance_parallel_lean = kernel_twin(_advance, "parallel_lean", parallel=True, _advance_block=_advance_block_lean)
advance_inline = inline_kernel(_advance)
advance_inline_lean = kernel_twin(_advance, "inlined_lean", inline=True, _advance_block=_advance_block_lean)
"""The drivers of :func:`advance`, and their IR-inlined copies for the env's control step (``quad_env.sim.step``):
serial or multi-threaded, full or ``lean`` (see :data:`_ALL_MODELS`)."""
_ADVANCE = ((advance_serial, advance_parallel), (advance_serial_lean, advance_parallel_lean))
"""The drivers by ``[lean][parallel]``."""


def uses_optional_models(config, queue_slots: int) -> bool:
    """Whether a control step needs the hot loop's full build (the rotor model, the disturbance, a payload change
    or a latency queue), or can run the ``lean`` one (see :data:`_ALL_MODELS`)."""
    return bool(config.actuator_on or config.disturbance_on or config.payload_change_on or queue_slots > 0)


def advance(action, state, params, has_liquid, queue, head, config, torques, flags) -> bool:
    """One control step of the plant for every body (see :func:`_advance`), on one core or, for batches of at
    least :data:`~quad_env.sim.jit.PARALLEL_THRESHOLD`, on all of them, finished by :func:`advance_exact` if need
    be. Returns False, having changed nothing, if the action is not finite."""
    lean = not uses_optional_models(config, queue.shape[0])
    status = _ADVANCE[lean][action.shape[0] >= PARALLEL_THRESHOLD](
        action, state, params, has_liquid, queue, head, config, torques, flags
    )
    if status == 2:
        advance_exact(state, params, has_liquid, queue, head, config, torques, flags)
    return status != 0
