"""Geometric attitude tracking on SO(3): Lee, Leok & McClamroch, "Geometric tracking control of a quadrotor UAV on
SE(3)", IEEE CDC 2010 (the attitude part of their controller).

With ``R = exp(zeta)``, ``R_d = exp(zeta_d)`` (``zeta``, ``zeta_d``, ``Omega``, ``Omega_d``, ``dOmega_d/dt`` from the
observation, ``quad_env.core.OBS_LAYOUT``)::

    e_R = 1/2 vee(R_d^T R - R^T R_d)                      attitude error
    e_W = Omega - R^T R_d Omega_d                         rate error
    tau = -kR e_R - kW e_W + Omega x J Omega
          - J (hat(Omega) R^T R_d Omega_d - R^T R_d dOmega_d/dt)     (moment)

``J`` is the controller's nominal inertia (``self.J``), never the plant's. The attitude error ``e_R = sin(phi) a``
for a rotation error of angle ``phi`` about ``a``, so the closed loop is almost globally exponentially stable (the
only other equilibria are the error rotations by pi, which are unstable): it converges from any initial error below
180 deg, slowly near it, where ``|e_R|`` is small. Unlike the paper's controller it uses no coordinates at all, so
there is no branch to choose and no Jacobian singularity.

Gains. Lee et al. use ``kR = 8.81``, ``kW = 2.54`` (N m per unit error) for ``J_L = diag(0.082, 0.0845, 0.1377)``
kg m^2, the same vehicle as the seed paper's ``J0``: per axis a natural frequency ``sqrt(kR / J_ii)`` of 8.0-10.4
rad/s and a damping ratio ``kW / (2 sqrt(kR J_ii))`` of 1.16-1.47. With ``scale_with_inertia=True`` (the default)
both gains are multiplied by ``trace(J) / trace(J_L)``, so a controller told a different inertia (for example
``0.8 J0`` under the paper's modelling error, eq 71) keeps those frequencies and damping ratios; for ``J = J_L`` the
gains are exactly Lee's. The scaling is a scalar, so the gains stay scalar as in the stability proof.

Options, all off by default: ``ki`` (1/s) integral action and ``observer_bandwidth`` (rad/s) disturbance observer
(:mod:`baselines.integral`: with the exact model the law gives ``J de_W/dt = -k_R e_R - k_Omega e_W + d`` globally,
and the integral action integrates that equation's residual, a Lee-style integral of ``e_W + c e_R`` with
``c = k_R / k_Omega``), and the base class's ``attitude_filter`` (:mod:`baselines.filters`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from baselines import integral
from baselines.base import Controller, scaled_inertia, split_obs
from quad_env.core import DEFAULT_MAX_TORQUE
from quad_env.schema import positive
from quad_env.so3 import exp, hat, vee

__all__ = ["GeometricLee", "LEE_INERTIA", "LEE_K_R", "LEE_K_OMEGA"]

LEE_INERTIA: np.ndarray = np.diag([0.082, 0.0845, 0.1377])  # kg m^2, Lee, Leok & McClamroch 2010, Sec. V
LEE_INERTIA.flags.writeable = False
LEE_K_R = 8.81  # N m per unit of e_R
LEE_K_OMEGA = 2.54  # N m per rad/s of e_W


class GeometricLee(Controller):
    """Lee, Leok & McClamroch (2010) geometric attitude tracking controller. Stateless unless an option keeps state.

    ``k_R`` and ``k_Omega`` are Lee's ``kR`` and ``kW``, for the inertia :data:`LEE_INERTIA`; with
    ``scale_with_inertia`` they are multiplied by ``trace(self.J) / trace(LEE_INERTIA)`` (module docstring).

    Options, all off by default (:mod:`baselines.integral`, :mod:`baselines.filters`): ``ki`` (1/s, in
    [0, 1 / dt], default 0) the integral action's bandwidth (a closed-loop pole at ``-ki``; not scaled with the
    inertia), ``integral_bound`` (N m per axis, default ``max_torque / 20``); ``observer_bandwidth`` (rad/s, in
    [0, 1000], default 0), ``observer_bound`` (N m per axis, default ``max_torque / 20``); ``attitude_filter``.

    Structured steps (:meth:`baselines.base.Controller.structured`, ``supports_structured = True``): per env and
    axis ``k_R e_R -> diag(gain_scale[:, :3]) k_R e_R`` and ``k_Omega e_W -> diag(gain_scale[:, 3:]) k_Omega e_W``
    (the gains become diagonal matrices), and ``J -> S J S``, ``S = diag(sqrt(inertia_scale))``, in the gyroscopic
    and feedforward terms and the options' models (not in the gains, which are fixed numbers here, nor in the
    attitude filter). The gain multipliers act on the feedback only: at zero tracking error they change nothing.
    """

    supports_structured = True

    def __init__(
        self,
        nominal_inertia: np.ndarray,
        max_torque: float | np.ndarray = DEFAULT_MAX_TORQUE,
        dt: float = 0.01,
        k_R: float = LEE_K_R,
        k_Omega: float = LEE_K_OMEGA,
        scale_with_inertia: bool = True,
        ki: float = 0.0,
        integral_bound: float | np.ndarray | None = None,
        observer_bandwidth: float = 0.0,
        observer_bound: float | np.ndarray | None = None,
        attitude_filter: Mapping[str, Any] | None = None,
    ):
        super().__init__(nominal_inertia, max_torque=max_torque, dt=dt, attitude_filter=attitude_filter)
        k_R, k_Omega = positive("k_R", k_R), positive("k_Omega", k_Omega)
        scale = float(np.trace(self.J) / np.trace(LEE_INERTIA)) if scale_with_inertia else 1.0
        self.k_R, self.k_Omega = k_R * scale, k_Omega * scale
        integral.attach(self, ki, integral_bound, observer_bandwidth, observer_bound)

    def torque(self, obs: np.ndarray) -> np.ndarray:
        """Body torque ``(N, 3)`` N m; with ``ki`` or ``observer_bandwidth`` it advances their state by one control
        step (call once per step)."""
        o = split_obs(obs)
        R, R_d = exp(o["zeta"]), exp(o["zeta_d"])
        Omega, J = o["Omega"], self.J
        k_R, k_Omega, mv = self.k_R, self.k_Omega, "ij,nj->ni"
        if self._multipliers is not None:  # structured step: per-axis gains, J -> S J S (class docstring)
            gain_scale, inertia_scale = self._multipliers
            k_R, k_Omega = k_R * gain_scale[:, :3], k_Omega * gain_scale[:, 3:]
            J, mv = scaled_inertia(J, inertia_scale), "nij,nj->ni"
        R_e = np.swapaxes(R, -1, -2) @ R_d  # R^T R_d
        e_R = 0.5 * vee(np.swapaxes(R_e, -1, -2) - R_e)  # 1/2 vee(R_d^T R - R^T R_d)
        Omega_d_body = np.einsum("nij,nj->ni", R_e, o["Omega_d"])  # R^T R_d Omega_d
        Omega_d_dot_body = np.einsum("nij,nj->ni", R_e, o["Omega_d_dot"])
        e_W = Omega - Omega_d_body
        J_Omega = np.einsum(mv, J, Omega)
        ff = np.einsum("nij,nj->ni", hat(Omega), Omega_d_body) - Omega_d_dot_body
        tau = -k_R * e_R - k_Omega * e_W + np.cross(Omega, J_Omega) - np.einsum(mv, J, ff)
        return integral.apply(self, tau, J, e_W, lambda: k_R * e_R + k_Omega * e_W, Omega)
