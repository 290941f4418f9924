r"""Incremental nonlinear dynamic inversion (INDI) for attitude tracking on SO(3).

INDI (Smeur, Chu & de Croon, "Adaptive incremental nonlinear dynamic inversion for attitude control of micro air
vehicles", JGCD 39(3), 2016; Sun et al., T-RO 2020 and 2022) inverts only the *increment* of the dynamics: the
torque that produced the angular acceleration measured a moment ago is known, so the torque for the acceleration
wanted now is that torque plus ``J0`` times the difference of the two accelerations. Whatever else acts on the body
(an external torque, a weak rotor, the gyroscopic term, an inertia error) is in the measured acceleration and cancels,
without a model of it. Per control step ``k`` (``dt`` s), one row per env::

    alpha_cmd = -eta^2 e_R - 2 xi eta e_W + R^T R_d dOmega_d/dt - Omega x (R^T R_d Omega_d)      (attitude loop)
    Omega_f   = H(Omega_m)                                  (the measured rate, low-passed; rad/s)
    alpha_f   = (Omega_f[k] - Omega_f[k-1]) / dt            (its derivative: the filtered angular acceleration)
    tau_0     = A(u[k-1])                                   (the torque produced over the last step; actuator model)
    tau_f     = H(tau_0)                                    (the same filter: synchronization)
    tau       = tau_f + J0 (alpha_cmd - alpha_f)            (N m)

with ``e_R = 1/2 vee(R_d^T R - R^T R_d)`` and ``e_W = Omega - R^T R_d Omega_d``, Lee, Leok & McClamroch's errors
(:mod:`baselines.geometric`), and the exact feedforward of the reference's acceleration: the closed loop wants the
error dynamics ``de_W/dt = -eta^2 e_R - 2 xi eta e_W``, a second-order system of natural frequency ``eta`` (rad/s)
and damping ``xi`` about every axis, whatever the inertia. ``u[k-1]`` is the torque commanded on the previous step
as the env applies it (clipped to ``max_torque``).

* ``H`` is a Butterworth low-pass of order ``filter_order`` (1 or 2) and cutoff ``filter_cutoff`` (rad/s), designed
  by :func:`scipy.signal.butter` for the control rate (bilinear transform, the cutoff pre-warped), run per env and
  axis in transposed direct form II (:class:`ButterworthLowPass`). It is started at rest on its first input, so an
  episode begins without a filter transient. The derivative of the filtered rate is the filtered derivative of the
  rate (the filter is linear and time-invariant): the noise of the differentiated gyro, about ``sqrt(2) sigma / dt``,
  is what the cutoff trades against the delay it adds.
* Synchronization. The increment is only right if ``tau_f`` is the torque that produced ``alpha_f``: both pass the
  same filter, so they carry the same delay. The difference ``Omega[k] - Omega[k-1]`` is the rate's change over the
  last step, produced by the torque applied during it: ``tau_0[k] = A(u[k-1])``.
* ``A`` is the actuator model: with ``actuator_time_constant = T > 0`` a first-order lag of the command,
  ``tau_0[k] = tau_0[k-1] + (1 - exp(-dt / T)) (u[k-1] - tau_0[k-1])`` (the env's rotors lag by 10-40 ms); ``T = 0``:
  the command itself (an ideal actuator: the torque is held over the step). About yaw the model is the slower of
  that lag and the mixer's yaw low-pass (``yaw_cutoff`` Hz, 2 as the ``real`` preset's mixer; 0: none), and the
  command is clipped to ``yaw_authority`` (N m, 0.03: below the rotors' 0.034 N m at hover; None: the torque limit):
  beyond what the rotors can produce, the modelled torque would exceed the produced one every step and the
  increment would wind up, as the measured acceleration never reaches the command. The law never sees the rotors'
  state, nor a fault: a rotor that lost thrust makes ``tau_0`` an over-estimate, which the increment corrects
  only through ``J0 alpha_f`` (INDI's known sensitivity to the control effectiveness).
* ``J0`` is the nominal inertia the law is told; only the increment uses it, so an inertia error scales the
  increment's gain and leaves no steady error. ``use_true_inertia=True`` (privileged observations) uses the
  plant's ``J``: the control effectiveness ``J^-1`` of a torque exact, the suite's unranked reference for this law.
* ``use_true_effectiveness=True`` (privileged observations) knows the rotors' efficiencies (a fault's loss, from
  its time on) and with them the torque that a commanded torque produces, ``G u`` (:func:`effectiveness`: the
  env's mixer, eq 11 and its inverse at hover, with each rotor's thrust and drag scaled by its efficiency; ``G = I``
  for intact rotors). It divides the increment by each axis's own authority, ``tau = tau_f + diag(G)^-1 J0
  (alpha_cmd - alpha_f)``: the other unranked reference, INDI with the true control effectiveness. The cross terms
  of ``G`` are left to the increment, which measures them: a weak rotor turns a yaw command into roll or pitch
  ``arm_to_drag / 4`` times its loss as large (``d / (k / b)``, m / m; the default vehicle's 0.315 / 8.004e-4 =
  394), but through the mixer's yaw low-pass and priority, which ``G`` does not model, and inverting them at the
  command made the law diverge (about 13 times ``indi_tuned``'s IAE on rotor_fault).

Defaults: ``eta = 8`` rad/s and ``xi = 1`` (the paper's PD), ``filter_order = 2``, ``filter_cutoff = 40`` rad/s,
``actuator_time_constant = 0.02`` s (the ``realistic`` preset's rotor lag), ``yaw_cutoff = 2`` Hz,
``yaw_authority = 0.03`` N m. On an ideal plant (no actuator, no noise, ``J0 = J``, ``actuator_time_constant = 0``,
``yaw_cutoff = 0``, ``yaw_authority = None``) the law tracks as the ideal inversion ``tau = J alpha_cmd +
Omega x J Omega`` does, a step late in its knowledge of the acceleration (``tests/test_indi.py``).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from scipy import signal

from baselines.base import Controller, split_obs
from baselines.pd_compensator import inertia_from_obs
from quad_env.core import DEFAULT_MAX_TORQUE, PRIVILEGED_LAYOUT
from quad_env.schema import non_negative, positive
from quad_env.so3 import exp, hat, vee
from quad_env.tasks import ActuatorModel

__all__ = ["DEFAULT_ARM_TO_DRAG", "INDI", "ButterworthLowPass", "effectiveness"]

FILTER_ORDERS = (1, 2)


class ButterworthLowPass:
    """A Butterworth low-pass of ``order`` (1 or 2) and ``cutoff`` (rad/s, below the Nyquist rate ``pi / dt``) at
    the control step ``dt`` (s), run on ``(N, 3)`` signals, one state per env and axis.

    Coefficients ``b``, ``a`` of :func:`scipy.signal.butter` (``fs = 1 / dt``, the cutoff in Hz ``cutoff / 2 pi``);
    per sample, transposed direct form II: ``y = b0 x + z0``, ``z_i = b_{i+1} x - a_{i+1} y + z_{i+1}``. A row's
    first sample after :meth:`reset` or :meth:`reset_envs` starts its state at rest on that sample (``y = x``,
    :func:`scipy.signal.lfilter_zi`)."""

    def __init__(self, order: int, cutoff: float, dt: float):
        if isinstance(order, bool) or order not in FILTER_ORDERS:
            raise ValueError(f"filter_order must be one of {FILTER_ORDERS}, got {order!r}")
        nyquist = np.pi / dt
        if not (np.isfinite(cutoff) and 0.0 < cutoff < nyquist):
            raise ValueError(
                f"filter_cutoff must lie in (0, {nyquist:.4g}) rad/s (the Nyquist rate pi / dt), got {cutoff}"
            )
        self.order, self.cutoff, self.dt = int(order), float(cutoff), float(dt)
        self.b, self.a = signal.butter(self.order, self.cutoff / (2 * np.pi), fs=1.0 / self.dt)
        self.zi = signal.lfilter_zi(self.b, self.a)  # the state at rest on a unit input
        self.z = np.zeros((0, 3, self.order))
        self.fresh = np.zeros(0, dtype=bool)

    def reset(self, n: int) -> None:
        self.z = np.zeros((n, 3, self.order))
        self.fresh = np.ones(n, dtype=bool)

    def reset_envs(self, mask: np.ndarray) -> None:
        self.fresh[mask] = True

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """The filter's output ``(N, 3)`` for this step's input ``x`` ``(N, 3)`` (advances the state)."""
        if self.fresh.any():
            self.z[self.fresh] = x[self.fresh][:, :, None] * self.zi
            self.fresh[:] = False
        y = self.b[0] * x + self.z[:, :, 0]
        for i in range(self.order):
            following = self.z[:, :, i + 1] if i + 1 < self.order else 0.0
            self.z[:, :, i] = self.b[i + 1] * x - self.a[i + 1] * y + following
        return y


class _Increments:
    """INDI's per-env memory: the filters of the rate and of the produced torque, the last filtered rate, the
    actuator model's torque and the last command (N m)."""

    def __init__(self, order: int, cutoff: float, dt: float, lag: float):
        self.rate_filter = ButterworthLowPass(order, cutoff, dt)
        self.torque_filter = ButterworthLowPass(order, cutoff, dt)
        self.lag = lag  # the actuator model's per-step gain (1: none)
        self.reset(0)

    def reset(self, n: int) -> None:
        self.rate_filter.reset(n)
        self.torque_filter.reset(n)
        self.Omega_f = np.zeros((n, 3))
        self.tau_0 = np.zeros((n, 3))
        self.command = np.zeros((n, 3))
        self.started = np.zeros(n, dtype=bool)

    def reset_envs(self, mask: np.ndarray) -> None:
        self.rate_filter.reset_envs(mask)
        self.torque_filter.reset_envs(mask)
        self.tau_0[mask] = 0.0
        self.command[mask] = 0.0  # (the env starts each episode with no torque commanded)
        self.started[mask] = False

    def update(self, Omega: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """``(alpha_f, tau_f)`` of this step from the measured rate ``Omega`` ``(N, 3)``; on an episode's first step
        the acceleration is unknown: ``alpha_f = 0``, ``tau_f = 0`` (the law is then ``J0 alpha_cmd``)."""
        self.tau_0 = self.tau_0 + self.lag * (self.command - self.tau_0)
        first = ~self.started
        Omega_f = self.rate_filter(Omega)
        tau_f = self.torque_filter(self.tau_0)
        alpha_f = (Omega_f - self.Omega_f) / dt
        alpha_f[first] = 0.0
        tau_f[first] = 0.0
        self.Omega_f = Omega_f
        self.started[:] = True
        return alpha_f, tau_f

    def record(self, applied: np.ndarray) -> None:
        self.command = applied


DEFAULT_ARM_TO_DRAG = ActuatorModel.arm / ActuatorModel.drag_ratio
"""``d / (k / b)`` of the default vehicle's mixer (m / m), :func:`effectiveness`'s default."""


def effectiveness(efficiency: np.ndarray, arm_to_drag: float = DEFAULT_ARM_TO_DRAG) -> np.ndarray:
    """The torque ``G u`` ``(N, 3, 3)`` that a commanded torque ``u`` produces through the env's mixer when the rotors
    have the efficiencies ``efficiency`` ``(N, 4)``: thrusts ``T = F / 4 + A u`` (the inverse of eq 11 at the total
    thrust ``F``), scaled per rotor, mixed back by eq 11. With ``r = arm_to_drag`` (``d / (k / b)``) and
    ``e = efficiency``::

        G = [[(e1 + e3) / 2,        0,                    r (e1 - e3) / 4  ],
             [0,                    (e2 + e4) / 2,        -r (e2 - e4) / 4 ],
             [(e1 - e3) / (2 r),    -(e2 - e4) / (2 r),   (e1 + e2 + e3 + e4) / 4]]

    ``I`` for intact rotors. (The fault's constant torque at hover, ``F d (e1 - e3) / 4`` about roll, is no part of
    ``G``: INDI's increment rejects it as it rejects any other steady torque.)"""
    e = np.asarray(efficiency, dtype=np.float64)
    r = float(arm_to_drag)
    G = np.zeros((e.shape[0], 3, 3))
    G[:, 0, 0], G[:, 0, 2] = 0.5 * (e[:, 0] + e[:, 2]), 0.25 * r * (e[:, 0] - e[:, 2])
    G[:, 1, 1], G[:, 1, 2] = 0.5 * (e[:, 1] + e[:, 3]), -0.25 * r * (e[:, 1] - e[:, 3])
    G[:, 2, 0], G[:, 2, 1] = 0.5 * (e[:, 0] - e[:, 2]) / r, -0.5 * (e[:, 1] - e[:, 3]) / r
    G[:, 2, 2] = 0.25 * np.sum(e, axis=1)
    return G


class INDI(Controller):
    """Incremental nonlinear dynamic inversion (module docstring).

    Gains: ``eta`` (rad/s, > 0) and ``xi`` (> 0), the attitude loop's natural frequency and damping; the filter's
    ``filter_order`` (1 or 2) and ``filter_cutoff`` (rad/s, below ``pi / dt``); the actuator model's
    ``actuator_time_constant`` (s, >= 0; 0: ideal), ``yaw_cutoff`` (Hz, >= 0; 0: none) and ``yaw_authority`` (N m,
    > 0, or None); ``use_true_inertia`` (privileged observations): the increment's inertia is the plant's ``J``.
    ``attitude_filter``: the base class's option (a complementary
    filter before the law). Stateful: call once per step and reset on new episodes (the evaluator and
    :meth:`predict` do)."""

    def __init__(
        self,
        nominal_inertia: np.ndarray,
        max_torque: float | np.ndarray = DEFAULT_MAX_TORQUE,
        dt: float = 0.01,
        eta: float = 8.0,
        xi: float = 1.0,
        filter_order: int = 2,
        filter_cutoff: float = 40.0,
        actuator_time_constant: float = 0.02,
        yaw_cutoff: float = 2.0,
        yaw_authority: float | None = 0.03,
        use_true_inertia: bool = False,
        use_true_effectiveness: bool = False,
        arm_to_drag: float = DEFAULT_ARM_TO_DRAG,
        attitude_filter: Mapping[str, Any] | None = None,
    ):
        super().__init__(nominal_inertia, max_torque=max_torque, dt=dt, attitude_filter=attitude_filter)
        if not isinstance(use_true_inertia, bool | np.bool_):
            raise ValueError(f"use_true_inertia must be True or False, got {use_true_inertia!r}")
        self.use_true_inertia = bool(use_true_inertia)
        if not isinstance(use_true_effectiveness, bool | np.bool_):
            raise ValueError(f"use_true_effectiveness must be True or False, got {use_true_effectiveness!r}")
        self.use_true_effectiveness = bool(use_true_effectiveness)
        self.arm_to_drag = positive("arm_to_drag", arm_to_drag, "m / m")
        self.eta, self.xi = positive("eta", eta, "rad/s"), positive("xi", xi)
        self.actuator_time_constant = non_negative("actuator_time_constant", actuator_time_constant, "s")
        self.yaw_cutoff = non_negative("yaw_cutoff", yaw_cutoff, "Hz")
        self.yaw_authority = (
            None if yaw_authority is None else positive("yaw_authority", yaw_authority, "N m (or None)")
        )
        lag = np.full(3, 1.0 if self.actuator_time_constant == 0 else -np.expm1(-self.dt / self.actuator_time_constant))
        if self.yaw_cutoff > 0:  # the mixer's yaw low-pass in series with the rotors' lag: the slower of the two
            lag[2] = min(lag[2], -np.expm1(-2 * np.pi * self.yaw_cutoff * self.dt))
        self.limit = self.max_torque.copy()
        if self.yaw_authority is not None:
            self.limit[..., 2] = np.minimum(self.limit[..., 2], self.yaw_authority)
        self.increments = _Increments(filter_order, float(filter_cutoff), self.dt, lag)
        self._add_state(self.increments)

    def alpha_cmd(self, obs: np.ndarray) -> np.ndarray:
        """The attitude loop's angular acceleration ``(N, 3)`` rad/s^2 (module docstring); no state."""
        o = split_obs(obs)
        R, R_d, Omega = exp(o["zeta"]), exp(o["zeta_d"]), o["Omega"]
        R_e = np.swapaxes(R, -1, -2) @ R_d  # R^T R_d
        e_R = 0.5 * vee(np.swapaxes(R_e, -1, -2) - R_e)
        Omega_d_body = np.einsum("nij,nj->ni", R_e, o["Omega_d"])
        Omega_d_dot_body = np.einsum("nij,nj->ni", R_e, o["Omega_d_dot"])
        e_W = Omega - Omega_d_body
        ff = Omega_d_dot_body - np.einsum("nij,nj->ni", hat(Omega), Omega_d_body)
        return -(self.eta**2) * e_R - 2.0 * self.xi * self.eta * e_W + ff

    def _effectiveness(self, obs: np.ndarray) -> np.ndarray:
        need = PRIVILEGED_LAYOUT["rotor_efficiency"].stop
        if np.shape(obs)[1] < need:
            raise ValueError(
                f"use_true_effectiveness=True needs privileged observations (dim >= {need}), got dim {np.shape(obs)[1]}"
            )
        G = effectiveness(np.asarray(obs, np.float64)[:, PRIVILEGED_LAYOUT["rotor_efficiency"]], self.arm_to_drag)
        return np.diagonal(G, axis1=1, axis2=2)  # each axis's own authority (module docstring: not the cross terms)

    def torque(self, obs: np.ndarray) -> np.ndarray:
        """Body torque ``(N, 3)`` N m: one step of the increment (call once per step)."""
        # (the true inertia first: without privileged observations that is the error, before any state changes)
        J, spec = (inertia_from_obs(obs), "nij,nj->ni") if self.use_true_inertia else (self.J, "ij,nj->ni")
        authority = self._effectiveness(obs) if self.use_true_effectiveness else None
        alpha = self.alpha_cmd(obs)
        alpha_f, tau_f = self.increments.update(split_obs(obs)["Omega"], self.dt)
        increment = np.einsum(spec, J, alpha - alpha_f)
        if authority is not None:  # the command whose produced torque is the increment, axis by axis
            increment = increment / authority
        tau = np.clip(tau_f + increment, -self.limit, self.limit)
        self.increments.record(self.applied(tau))
        return tau
