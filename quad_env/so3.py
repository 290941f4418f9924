"""The rotation group SO(3) in exponential coordinates.

Public functions are pure, float64 and batched over leading axes: vectors are ``(..., 3)``, matrices
``(..., 3, 3)``. Conventions (seed paper, Sec. II): ``R`` maps body to inertial coordinates,
``R = exp(hat(zeta))`` with ``zeta = theta * axis`` (eqs 5, 6, 9), ``dR/dt = R hat(Omega)`` with ``Omega`` in the
body frame (eq 13).

Each map is written once, as a compiled kernel on one vector or matrix in :mod:`quad_env.sim.so3` (which the
simulator calls directly); the functions here loop it over the batch. Coefficient functions of
``theta = |zeta|`` switch to their Taylor series below a fixed threshold (:data:`SERIES_THRESHOLD`), where the
closed forms lose digits to cancellation.
"""

from __future__ import annotations

import numpy as np

from quad_env.sim.so3 import (
    LOG_SYMMETRIC_THRESHOLD,
    SERIES_THRESHOLD,
    angle_batch,
    exp_batch,
    jr_batch,
    jr_dot_batch,
    log_batch,
)

__all__ = [
    "hat",
    "vee",
    "exp",
    "log",
    "angle",
    "right_jacobian",
    "right_jacobian_inv",
    "right_jacobian_dot",
    "flat",
    "SERIES_THRESHOLD",
    "LOG_SYMMETRIC_THRESHOLD",
]


def flat(a: np.ndarray, tail: tuple[int, ...]) -> np.ndarray:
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
    return exp_batch(flat(zeta, (3,))).reshape(zeta.shape[:-1] + (3, 3))


def angle(R: np.ndarray) -> np.ndarray:
    """Rotation angle in [0, pi] of ``R`` (the geodesic distance to the identity). ``(..., 3, 3) -> (...)``.

    Uses ``atan2(sin, cos)`` with ``sin`` from the skew part and ``cos`` from the trace, accurate near both 0 and
    pi (``arccos`` of the trace is not).
    """
    R = np.asarray(R, dtype=np.float64)
    return angle_batch(flat(R, (3, 3))).reshape(R.shape[:-2])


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
        return log_batch(flat(R, (3, 3)), np.zeros((1, 3)), False).reshape(R.shape[:-2] + (3,))
    near = np.asarray(near, dtype=np.float64)
    shape = np.broadcast_shapes(R.shape[:-2], near.shape[:-1])
    R_b, near_b = np.broadcast_to(R, shape + (3, 3)), np.broadcast_to(near, shape + (3,))
    return log_batch(flat(R_b, (3, 3)), flat(near_b, (3,)), True).reshape(shape + (3,))


def right_jacobian(zeta: np.ndarray) -> np.ndarray:
    """Right Jacobian ``Jr(zeta) = I - B(t) Z + C(t) Z^2``, ``Z = hat(zeta)``, ``t = |zeta|``.

    ``B = (1 - cos t)/t^2``, ``C = (t - sin t)/t^3``. It is the matrix of eq 41: ``Omega = Jr(zeta) dzeta/dt``,
    equivalently ``R^T dR/dt = hat(Jr(zeta) dzeta/dt)``. ``(..., 3) -> (..., 3, 3)``.
    """
    zeta = np.asarray(zeta, dtype=np.float64)
    return jr_batch(flat(zeta, (3,)), 0).reshape(zeta.shape[:-1] + (3, 3))


def right_jacobian_inv(zeta: np.ndarray) -> np.ndarray:
    """Inverse right Jacobian ``Jr^-1(zeta) = I + Z/2 + D(t) Z^2``, ``D = (1 - (t/2) cot(t/2)) / t^2``.

    The kinematics ``dzeta/dt = Jr^-1(zeta) Omega`` (eq 14, and ``F`` of eq 48). Eq 14 as printed misplaces a
    parenthesis: the factor ``1 - alpha``, ``alpha = (t/2) cot(t/2)``, multiplies ``Z^2 / t^2``. Singular at
    ``|zeta| = 2 pi``. ``(..., 3) -> (..., 3, 3)``.
    """
    zeta = np.asarray(zeta, dtype=np.float64)
    return jr_batch(flat(zeta, (3,)), 1).reshape(zeta.shape[:-1] + (3, 3))


def right_jacobian_dot(zeta: np.ndarray, zeta_dot: np.ndarray) -> np.ndarray:
    """Time derivative of ``Jr(zeta(t))`` along a curve with velocity ``zeta_dot``. ``(..., 3) -> (..., 3, 3)``.

    ``d/dt Jr = -(B'/t) s Z - B Zdot + (C'/t) s Z^2 + C (Zdot Z + Z Zdot)`` with ``s = zeta . zeta_dot``,
    ``Zdot = hat(zeta_dot)``; ``B'/t`` and ``C'/t`` are smooth at 0. Gives the feedforward
    ``dOmega_d/dt = Jr_dot(zeta_d, zeta_d_dot) zeta_d_dot + Jr(zeta_d) zeta_d_ddot`` (derivative of eq 41).
    """
    zeta, zeta_dot = np.broadcast_arrays(np.asarray(zeta, dtype=np.float64), np.asarray(zeta_dot, dtype=np.float64))
    return jr_dot_batch(flat(zeta, (3,)), flat(zeta_dot, (3,))).reshape(zeta.shape[:-1] + (3, 3))
