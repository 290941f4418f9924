"""Inertia kernels: the liquid payload's DeltaJ(t) and its derivative, and the 3 x 3 inverse.

The liquid is a solid sphere whose centre of gravity moves on an outward spiral (``quad_env.inertia`` documents
the model). Its inertia is written once, as :func:`liquid_inertia_terms` on the *phase* of the motion (the
transcendental part, :func:`liquid_phase`), which the integrator advances by the addition formulas
(:func:`liquid_phase_shift`) so that its stage times need no trigonometry; every other entry point evaluates the
phase and calls that form.
"""

from __future__ import annotations

import numpy as np

from quad_env.sim.jit import inline_kernel, kernel
from quad_env.sim.layout import LIQUID

__all__ = [
    "inv3",
    "inv3_into",
    "liquid_phase",
    "liquid_phase_shift",
    "liquid_position",
    "liquid_inertia_terms",
    "liquid_inertia_into",
    "liquid_phase_of",
    "liquid_moving",
    "START_TOLERANCE",
    "liquid_inertia_batch",
    "liquid_position_batch",
]


@inline_kernel
def inv3(a, b, c, d, e, f, g, h, i) -> tuple:
    """The inverse (a 9-tuple, row-major) of the 3 x 3 matrix with rows (a, b, c), (d, e, f), (g, h, i), by the
    adjugate."""
    A, B, C = e * i - f * h, f * g - d * i, d * h - e * g
    s = 1.0 / (a * A + b * B + c * C)
    return (A * s, (c * h - b * i) * s, (b * f - c * e) * s,
            B * s, (a * i - c * g) * s, (c * d - a * f) * s,
            C * s, (b * g - a * h) * s, (a * e - b * d) * s)  # fmt: skip


@kernel
def inv3_into(J: np.ndarray, out: np.ndarray) -> None:
    """out = J^-1 of a 3 x 3 matrix by the adjugate."""
    v = inv3(J[0, 0], J[0, 1], J[0, 2], J[1, 0], J[1, 1], J[1, 2], J[2, 0], J[2, 1], J[2, 2])
    out[0, 0], out[0, 1], out[0, 2], out[1, 0], out[1, 1], out[1, 2] = v[0], v[1], v[2], v[3], v[4], v[5]
    out[2, 0], out[2, 1], out[2, 2] = v[6], v[7], v[8]


@kernel
def liquid_phase(t: float, tau: float, omega: float, phase: float) -> tuple[float, float, float]:
    """The transcendental part of the liquid's motion at time t: ``(tanh(t / tau), cos(th), sin(th))``,
    ``th = omega t + phase``."""
    ang = omega * t + phase  # rad
    return np.tanh(t / tau), np.cos(ang), np.sin(ang)


@inline_kernel
def liquid_phase_shift(th, cos, sin, th_d, cos_d, sin_d) -> tuple[float, float, float]:
    """The phase at ``t + d`` from the phase at ``t`` and ``liquid_phase(d, tau, omega, 0)``, by the addition
    formulas of tanh, cos and sin: arithmetic only, for the integrator's stage times."""
    return (th + th_d) / (1.0 + th * th_d), cos * cos_d - sin * sin_d, sin * cos_d + cos * sin_d


@inline_kernel
def _liquid_state(th, cos, sin, r_max, tau, omega, height) -> tuple:
    """p = [r cos(th), r sin(th), height] and its derivative, r = r_max tanh(t / tau), from the phase at t."""
    r, r_dot = r_max * th, r_max / tau * (1.0 - th * th)  # m, m/s
    return r * cos, r * sin, height, r_dot * cos - r * omega * sin, r_dot * sin + r * omega * cos, 0.0


@kernel
def liquid_position(t, r_max, tau, omega, phase, height) -> tuple:
    """p = [r cos(th), r sin(th), height] and its derivative, r = r_max tanh(t / tau), th = omega t + phase."""
    th, cos, sin = liquid_phase(t, tau, omega, phase)
    return _liquid_state(th, cos, sin, r_max, tau, omega, height)


@inline_kernel
def liquid_inertia_terms(th, cos, sin, m, r_max, tau, omega, height, radius) -> tuple:
    """DeltaJ and DeltaJdot (9-tuples, row-major) of a liquid (mass m, spiral r_max, tau, omega, CoG height,
    sphere radius) at the time whose phase (see :func:`liquid_phase`) is (th, cos, sin): DeltaJ = 2/5 m radius^2 I
    + m (|p|^2 I - p p^T) (the parallel-axis theorem, as eqs 24-30 for a box) and its derivative. Arithmetic only:
    the integrator evaluates it for a block of bodies in one vectorized loop."""
    p0, p1, p2, v0, v1, v2 = _liquid_state(th, cos, sin, r_max, tau, omega, height)
    pp = p0 * p0 + p1 * p1 + p2 * p2
    pv = p0 * v0 + p1 * v1 + p2 * v2
    sphere = 0.4 * m * radius * radius
    d, d_dot = sphere + m * pp, 2.0 * m * pv
    dJ = (-m * p0 * p0 + d, -m * p0 * p1, -m * p0 * p2,
          -m * p1 * p0, -m * p1 * p1 + d, -m * p1 * p2,
          -m * p2 * p0, -m * p2 * p1, -m * p2 * p2 + d)  # fmt: skip
    dJ_dot = (-m * (v0 * p0 + p0 * v0) + d_dot, -m * (v0 * p1 + p0 * v1), -m * (v0 * p2 + p0 * v2),
              -m * (v1 * p0 + p1 * v0), -m * (v1 * p1 + p1 * v1) + d_dot, -m * (v1 * p2 + p1 * v2),
              -m * (v2 * p0 + p2 * v0), -m * (v2 * p1 + p2 * v1), -m * (v2 * p2 + p2 * v2) + d_dot)  # fmt: skip
    return dJ, dJ_dot


START_TOLERANCE = 1e-9
"""s: a time this close below a liquid's ``start`` counts as the start (times accumulate physics steps)."""


@inline_kernel
def liquid_moving(params: np.ndarray, k, t: float) -> bool:
    """Whether the liquid ``params[k]`` sloshes at time t: from its ``start`` on; before, it rests with its CoG on
    the body's z axis (the spiral's radius is zero, and so is its rate)."""
    return t >= params[k, LIQUID.start] - START_TOLERANCE


@kernel
def liquid_inertia_into(th, cos, sin, moving, params: np.ndarray, k, dJ: np.ndarray, dJ_dot: np.ndarray) -> None:
    """DeltaJ, DeltaJdot of the liquid ``params[k]`` (:data:`~quad_env.sim.layout.LIQUID`) into (3, 3) outputs at
    the time whose phase (:func:`liquid_phase_of`) is (th, cos, sin), and (``moving``) after its start."""
    q, L = params, LIQUID
    r_max = q[k, L.r_max] if moving else 0.0
    v, v_dot = liquid_inertia_terms(
        th, cos, sin, q[k, L.mass], r_max, q[k, L.tau], q[k, L.omega], q[k, L.height], q[k, L.radius]
    )
    dJ[0, 0], dJ[0, 1], dJ[0, 2], dJ[1, 0], dJ[1, 1], dJ[1, 2] = v[0], v[1], v[2], v[3], v[4], v[5]
    dJ[2, 0], dJ[2, 1], dJ[2, 2] = v[6], v[7], v[8]
    dJ_dot[0, 0], dJ_dot[0, 1], dJ_dot[0, 2] = v_dot[0], v_dot[1], v_dot[2]
    dJ_dot[1, 0], dJ_dot[1, 1], dJ_dot[1, 2] = v_dot[3], v_dot[4], v_dot[5]
    dJ_dot[2, 0], dJ_dot[2, 1], dJ_dot[2, 2] = v_dot[6], v_dot[7], v_dot[8]


@inline_kernel
def liquid_phase_of(params: np.ndarray, k, t: float) -> tuple[float, float, float]:
    """:func:`liquid_phase` of the liquid ``params[k]`` at time t: its motion runs from its ``start`` on, as the
    motion of a liquid started at 0 would, ``t - start`` later."""
    q = params
    return liquid_phase(t - q[k, LIQUID.start], q[k, LIQUID.tau], q[k, LIQUID.omega], q[k, LIQUID.phase])


@kernel
def liquid_inertia_batch(t: np.ndarray, params: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """DeltaJ(t_k), DeltaJdot(t_k) of the liquids ``params[k]``, each (M, 3, 3)."""
    n = t.shape[0]
    dJ, dJ_dot = np.empty((n, 3, 3)), np.empty((n, 3, 3))
    for k in range(n):
        th, cos, sin = liquid_phase_of(params, k, t[k])
        liquid_inertia_into(th, cos, sin, liquid_moving(params, k, t[k]), params, k, dJ[k], dJ_dot[k])
    return dJ, dJ_dot


@kernel
def liquid_position_batch(t: np.ndarray, params: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """p(t_k) and its derivative of the CoG paths ``params[k] = (r_max, tau, omega, phase, height, start)``, each
    (M, 3)."""
    n = t.shape[0]
    p, p_dot = np.empty((n, 3)), np.empty((n, 3))
    for k in range(n):
        q = params[k]
        r_max = q[0] if t[k] >= q[5] - START_TOLERANCE else 0.0
        p[k, 0], p[k, 1], p[k, 2], p_dot[k, 0], p_dot[k, 1], p_dot[k, 2] = liquid_position(
            t[k] - q[5], r_max, q[1], q[2], q[3], q[4]
        )
    return p, p_dot
