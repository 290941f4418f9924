"""Roll-pitch-yaw (Euler-angle) PD controller: the paper's Sim 2 comparison (Mahmoud [31]).

Euler angles ``e = (phi, theta, psi)`` in the ZYX convention, ``R = Rz(psi) Ry(theta) Rx(phi)``, are extracted from
the measured attitude ``R = exp(zeta)`` and the reference ``R_d = exp(zeta_d)`` (``theta`` in [-pi/2, pi/2],
``phi`` and ``psi`` in (-pi, pi]). Body rates and Euler rates are related by ``Omega = W(phi, theta) de/dt``::

    W = [[1,  0,         -sin(theta)          ],
         [0,  cos(phi),   sin(phi) cos(theta) ],
         [0, -sin(phi),   cos(phi) cos(theta) ]],      det W = cos(theta),

    W^-1 = [[1, sin(phi) tan(theta), cos(phi) tan(theta)],
            [0, cos(phi),            -sin(phi)          ],
            [0, sin(phi)/cos(theta), cos(phi)/cos(theta)]].

``W`` is singular at ``theta = +-90 deg`` (gimbal lock; ``W^-1`` grows like ``1/cos(theta)``), and there the
extracted ``phi`` and ``psi`` are not unique: a pitch passing 90 deg folds ``theta`` back and flips ``phi`` and
``psi`` by pi.

Control law (feedback linearization in Euler angles, the gains of :class:`baselines.pd_compensator.PDCompensator`):

* reference Euler rates and accelerations from the exact ``Omega_d``, ``dOmega_d/dt`` of the observation (no finite
  differences): ``de_d = W(e_d)^-1 Omega_d``, ``dde_d = W(e_d)^-1 (dOmega_d/dt - dW(e_d, de_d) de_d)``, the
  derivative of ``Omega_d = W(e_d) de_d``;
* measured Euler rates ``de = W(e)^-1 Omega``;
* desired Euler accelerations ``a = dde_d - 2 xi eta (de - de_d) - eta^2 wrap(e - e_d)`` (``wrap`` to
  (-pi, pi] per angle);
* torque ``tau = J0 (W(e) a + dW(e, de) de) + Omega x J0 Omega``, which makes ``e - e_d`` obey
  ``s^2 + 2 xi eta s + eta^2`` when ``J = J0`` and away from the singularity.

Nothing guards the singularity: near ``theta = 90 deg`` (the measured or the reference pitch) the terms with
``W^-1`` blow up and the torque saturates at the env's limit (the only clipping, done by the env's action
normalization). The one exception is a non-finite torque (possible only with ``cos(theta)`` exactly 0 or overflow):
``+-inf`` becomes ``+-1e300`` N m (which the env saturates) and NaN becomes 0, because the env rejects non-finite
actions.

Sim 2, measured (``sim2_pitch90``, 10 s at 1 ms; ``python -m baselines.reproduce``). With both triples on the
principal branch (``reference_branch="principal"``, the default) the controller does *not* fail: the exact
feedback linearization cancels the ``1/cos(theta)`` terms algebraically while the measured attitude agrees with the
reference, and the reference (smooth in exponential coordinates) meets the gimbal-lock set, a curve in SO(3), only
at ``t = 0``; afterwards its Euler pitch folds back below 90 deg (roll and yaw jump by pi) and stays about 4 deg
away. What remains is one saturated step at ``t = 0`` and about 6 times the SO(3) controller's IAE. The paper's
failure needs its reading of the reference: ``reference_branch="small_roll"`` takes the reference's triple with
``|phi| <= pi/2`` (:func:`small_roll_branch`), a reference in Euler angles whose pitch oscillates continuously about
90 deg (the paper's Fig. 9), while the measured pitch from the standard extraction is at most 90 deg. Then the
reference is out of reach whenever its pitch exceeds 90 deg: the torque chatters at the limit and the error
function reaches 0.026 (about 19 deg), where the SO(3) controller stays below 6e-5.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from baselines.base import Controller, split_obs
from quad_env.core import DEFAULT_MAX_TORQUE
from quad_env.schema import positive
from quad_env.so3 import exp

REFERENCE_BRANCHES = ("principal", "small_roll")
"""Which Euler triple of the reference the controller tracks (see :class:`EulerPD`)."""

__all__ = [
    "EulerPD",
    "REFERENCE_BRANCHES",
    "small_roll_branch",
    "euler_zyx",
    "euler_rate_matrix",
    "euler_rate_matrix_inv",
    "euler_rate_matrix_dot",
]


def euler_zyx(R: np.ndarray) -> np.ndarray:
    """ZYX Euler angles ``(phi, theta, psi)`` rad of ``R = Rz(psi) Ry(theta) Rx(phi)``. ``(..., 3, 3) -> (..., 3)``."""
    R = np.asarray(R, dtype=np.float64)
    phi = np.arctan2(R[..., 2, 1], R[..., 2, 2])
    theta = np.arctan2(-R[..., 2, 0], np.hypot(R[..., 2, 1], R[..., 2, 2]))
    psi = np.arctan2(R[..., 1, 0], R[..., 0, 0])
    return np.stack([phi, theta, psi], axis=-1)


def euler_rate_matrix(e: np.ndarray) -> np.ndarray:
    """``W(phi, theta)`` with ``Omega = W de/dt`` (see the module docstring). ``(..., 3) -> (..., 3, 3)``."""
    e = np.asarray(e, dtype=np.float64)
    sf, cf = np.sin(e[..., 0]), np.cos(e[..., 0])
    st, ct = np.sin(e[..., 1]), np.cos(e[..., 1])
    W = np.zeros(e.shape + (3,))
    W[..., 0, 0] = 1.0
    W[..., 0, 2] = -st
    W[..., 1, 1], W[..., 1, 2] = cf, sf * ct
    W[..., 2, 1], W[..., 2, 2] = -sf, cf * ct
    return W


def euler_rate_matrix_inv(e: np.ndarray) -> np.ndarray:
    """``W(phi, theta)^-1``; singular at ``cos(theta) = 0`` (not guarded). ``(..., 3) -> (..., 3, 3)``."""
    e = np.asarray(e, dtype=np.float64)
    sf, cf = np.sin(e[..., 0]), np.cos(e[..., 0])
    st, ct = np.sin(e[..., 1]), np.cos(e[..., 1])
    Wi = np.zeros(e.shape + (3,))
    Wi[..., 0, 0] = 1.0
    Wi[..., 0, 1], Wi[..., 0, 2] = sf * st / ct, cf * st / ct
    Wi[..., 1, 1], Wi[..., 1, 2] = cf, -sf
    Wi[..., 2, 1], Wi[..., 2, 2] = sf / ct, cf / ct
    return Wi


def euler_rate_matrix_dot(e: np.ndarray, e_dot: np.ndarray) -> np.ndarray:
    """Time derivative of ``W(phi(t), theta(t))`` for Euler rates ``e_dot``. ``(..., 3) -> (..., 3, 3)``."""
    e, e_dot = np.asarray(e, dtype=np.float64), np.asarray(e_dot, dtype=np.float64)
    sf, cf = np.sin(e[..., 0]), np.cos(e[..., 0])
    st, ct = np.sin(e[..., 1]), np.cos(e[..., 1])
    df, dt = e_dot[..., 0], e_dot[..., 1]
    Wd = np.zeros(e.shape + (3,))
    Wd[..., 0, 2] = -ct * dt
    Wd[..., 1, 1], Wd[..., 1, 2] = -sf * df, cf * ct * df - sf * st * dt
    Wd[..., 2, 1], Wd[..., 2, 2] = -cf * df, -sf * ct * df - cf * st * dt
    return Wd


def small_roll_branch(e: np.ndarray) -> np.ndarray:
    """Of the two ZYX triples of a rotation, ``(phi, theta, psi)`` and ``(phi + pi, pi - theta, psi + pi)``, the one
    with ``|phi| <= pi/2`` (angles wrapped to [-pi, pi)); ``theta`` then ranges over [-3 pi/2, 3 pi/2). ``(..., 3)``.

    This is how a reference given in Euler angles with small roll and a pitch oscillating about 90 deg (the paper's
    Fig. 9) looks: continuous through 90 deg pitch, unlike :func:`euler_zyx`, which folds the pitch back.
    """
    e = np.asarray(e, dtype=np.float64)
    flip = np.abs(e[..., 0]) > 0.5 * np.pi
    alt = np.stack([e[..., 0] + np.pi, np.pi - e[..., 1], e[..., 2] + np.pi], axis=-1)
    out = np.where(flip[..., None], alt, e)
    return np.stack([_wrap(out[..., 0]), out[..., 1], _wrap(out[..., 2])], axis=-1)


def _wrap(a: np.ndarray) -> np.ndarray:
    """Angles wrapped to [-pi, pi)."""
    return np.mod(a + np.pi, 2.0 * np.pi) - np.pi


def _mv(M: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.einsum("...ij,...j->...i", M, v)


class EulerPD(Controller):
    """Feedback-linearized PD in ZYX Euler angles (the paper's RPY-based comparison, Sim 2). Stateless.

    ``eta`` (rad/s) and ``xi`` are the natural frequency and damping of the Euler-angle error dynamics (defaults as
    the paper's controller, 8 rad/s and 1). ``reference_branch``: ``"principal"`` extracts the reference's angles
    like the measured ones (pitch in [-90, 90] deg); ``"small_roll"`` keeps the reference on the triple with small
    roll, continuous through 90 deg pitch (:func:`small_roll_branch`). Singular at 90 deg pitch by design; see the
    module docstring for what each branch does on Sim 2. ``attitude_filter``: the base class's complementary filter
    (:mod:`baselines.filters`; default None, off).
    """

    def __init__(
        self,
        nominal_inertia: np.ndarray,
        max_torque: float | np.ndarray = DEFAULT_MAX_TORQUE,
        dt: float = 0.01,
        eta: float = 8.0,
        xi: float = 1.0,
        reference_branch: str = "principal",
        attitude_filter: Mapping[str, Any] | None = None,
    ):
        super().__init__(nominal_inertia, max_torque=max_torque, dt=dt, attitude_filter=attitude_filter)
        if reference_branch not in REFERENCE_BRANCHES:
            raise ValueError(f"reference_branch must be one of {REFERENCE_BRANCHES}, got {reference_branch!r}")
        self.reference_branch = reference_branch
        self.eta, self.xi = positive("eta", eta, "rad/s"), positive("xi", xi)

    def torque(self, obs: np.ndarray) -> np.ndarray:
        o = split_obs(obs)
        Omega, J0 = o["Omega"], self.J
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            e = euler_zyx(exp(o["zeta"]))
            e_d = euler_zyx(exp(o["zeta_d"]))
            if self.reference_branch == "small_roll":
                e_d = small_roll_branch(e_d)
            ed_d = _mv(euler_rate_matrix_inv(e_d), o["Omega_d"])
            edd_d = _mv(euler_rate_matrix_inv(e_d), o["Omega_d_dot"] - _mv(euler_rate_matrix_dot(e_d, ed_d), ed_d))
            ed = _mv(euler_rate_matrix_inv(e), Omega)
            a = edd_d - 2.0 * self.xi * self.eta * (ed - ed_d) - self.eta**2 * _wrap(e - e_d)
            Omega_dot = _mv(euler_rate_matrix(e), a) + _mv(euler_rate_matrix_dot(e, ed), ed)
            tau = _mv(J0, Omega_dot) + np.cross(Omega, _mv(J0, Omega))
        return np.nan_to_num(tau, nan=0.0, posinf=1e300, neginf=-1e300)  # +-inf saturates in the env
