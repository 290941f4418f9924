"""Tracking metrics of the seed paper (Sec. V): the error function (eq 69), its IAE (eq 70), geodesic angle.

As in :mod:`quad_env.so3`, each metric is one compiled kernel on a pair of rotations (:mod:`quad_env.sim.metrics`),
looped over the batch by the public function; the simulator calls the kernels directly.
"""

from __future__ import annotations

import numpy as np

from quad_env.sim.metrics import pair_batch
from quad_env.so3 import flat

__all__ = ["error_function", "iae", "geodesic_angle"]


def _pairwise(R_d: np.ndarray, R: np.ndarray, which: int) -> np.ndarray:
    R_d, R = np.asarray(R_d, dtype=np.float64), np.asarray(R, dtype=np.float64)
    shape = np.broadcast_shapes(R_d.shape[:-2], R.shape[:-2])
    pairs = (flat(np.broadcast_to(a, shape + (3, 3)), (3, 3)) for a in (R_d, R))
    return pair_batch(*pairs, which).reshape(shape)


def error_function(R_d: np.ndarray, R: np.ndarray) -> np.ndarray:
    """``e(R_d, R) = 2 - sqrt(1 + tr(R_d^T R))`` (eq 69), in [0, 2], zero iff ``R == R_d``; batched, broadcast.

    Equals ``2 - 2 |cos(phi / 2)|`` for the rotation angle ``phi`` of ``R_d^T R`` (about ``phi^2 / 4`` when
    small). The square root's argument is clipped to [0, 4] (``-1 <= tr <= 3``) against round-off, so ``e``
    stays in [0, 2]. ``(..., 3, 3) -> (...)``.
    """
    return _pairwise(R_d, R, 0)


def iae(e: np.ndarray, dt: float, axis: int = -1) -> np.ndarray:
    """Integral of the absolute error (eq 70), ``sum |e| dt`` along ``axis`` for samples spaced ``dt`` s.

    The rectangle rule over samples ``e(t_k)``, ``t_k = k dt``, matching a controller scored once per step.
    """
    return np.sum(np.abs(e), axis=axis) * dt


def geodesic_angle(R_d: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Rotation angle of ``R_d^T R`` in [0, pi] rad, the geodesic distance on SO(3). ``(..., 3, 3) -> (...)``."""
    return _pairwise(R_d, R, 1)
