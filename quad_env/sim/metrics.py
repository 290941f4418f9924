"""Tracking metrics of the seed paper (Sec. V), compiled: the error function (eq 69) and the geodesic angle on a
pair of rotations; the kernels behind :mod:`quad_env.metrics` and the simulator's scores."""

from __future__ import annotations

import numpy as np

from quad_env.sim.jit import kernel
from quad_env.sim.so3 import angle_of

__all__ = ["error_function_of", "geodesic_angle_of", "pair_batch"]


@kernel
def error_function_of(R_d: np.ndarray, R: np.ndarray) -> float:
    """2 - sqrt(1 + tr(R_d^T R)) (eq 69) with the root's argument clipped to [0, 4]."""
    trace = 0.0
    for i in range(3):
        for j in range(3):
            trace += R_d[i, j] * R[i, j]
    return 2.0 - np.sqrt(min(max(1.0 + trace, 0.0), 4.0))


@kernel
def geodesic_angle_of(R_d: np.ndarray, R: np.ndarray, scratch: np.ndarray) -> float:
    """Rotation angle of R_d^T R; scratch: (3, 3)."""
    for i in range(3):
        for j in range(3):
            scratch[i, j] = R_d[0, i] * R[0, j] + R_d[1, i] * R[1, j] + R_d[2, i] * R[2, j]
    return angle_of(scratch)


@kernel
def pair_batch(R_d: np.ndarray, R: np.ndarray, which: int) -> np.ndarray:
    """The error function (``which = 0``) or the geodesic angle (1) of each pair of rotations."""
    out = np.empty(R.shape[0])
    scratch = np.empty((3, 3))
    for n in range(R.shape[0]):
        out[n] = error_function_of(R_d[n], R[n]) if which == 0 else geodesic_angle_of(R_d[n], R[n], scratch)
    return out
