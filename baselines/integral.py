r"""Integral action and a disturbance observer for the PD compensator and the geometric controller.

Both remove the steady error that a constant disturbance torque ``d`` (or a constant model error) leaves in a PD
loop, ``|zeta_e| ~ |d| / (eta^2 J0)``; both are off by default, so the controllers' outputs are unchanged.

Integral action (``ki``, 1/s)
-----------------------------
Both controllers make the rate error obey a closed-loop equation of the same form when the model is right
(``J = J0``, applied torque = commanded torque)::

    J0 d(e_W)/dt = -f + d           f: the law's feedback torque (N m), d: the external torque (N m)
    PD compensator (eq 58):  e_W = Omega_e = Omega - Omega_d,        f = Kp zeta_e + Kd Omega_e
    geometric (Lee et al.):  e_W = Omega - R^T R_d Omega_d,          f = k_R e_R + k_Omega e_W

(for the geometric controller this holds globally, not only linearized). The integral action integrates that
equation's residual and subtracts the result from the torque::

    s_k = clip( s_{k-1} + ki [ J0 (e_W,k - e_W,k-1) + dt f_{k-1} ],  -integral_bound, integral_bound )   (N m)
    tau_k = (law) - s_k

skipping the update (``s_k = s_{k-1}``) when the command of step ``k - 1`` saturated (any axis beyond
``max_torque``: the torque applied over that step was not the law's), and starting every episode at ``s = 0``.
Summed up (unsaturated, unclamped) it is a PID::

    s = ki J0 (e_W - e_W(0)) + ki integral(f dt)
      = ki J0 e_W + ki integral(Kp zeta_e + Kd Omega_e) dt + const     (PD: the integral of Kp zeta_e is
                                                                         ki eta^2 J0 integral(Jr(zeta_d) zeta_e))
      = ki J0 e_W + ki k_Omega integral(e_W + (k_R / k_Omega) e_R) dt + const   (geometric: Lee-style integral
                                                                         of e_W + c e_R with c = k_R / k_Omega)

with the constant (``-ki J0 e_W(0)``) that makes the start bumpless (``s = 0`` on the first step). In continuous
time it gives ``ds/dt = ki (J0 de_W/dt + f) = ki (d - s)``: ``s`` is a first-order low-pass of the disturbance with
bandwidth ``ki``, and the closed loop keeps the controller's own poles and gains one more, at ``-ki`` (PD: the
characteristic polynomial ``(s^2 + 2 xi eta s + eta^2)(s + ki)``). Without a disturbance and with ``J = J0``,
``s`` stays near zero (the update's rectangle rule is exact to ``O(dt^2)`` per step), so the option leaves the
nominal response as it was; a constant ``d`` is cancelled with the time constant ``1 / ki`` and the steady error
goes to zero. With ``J != J0`` the equation above is off by the model error, which ``s`` then also integrates;
at a constant attitude the equilibrium still has ``f = 0``, i.e. zero error. Costs: ``ki J0 e_W`` adds
``ki J0`` to the derivative gain (rate noise reaches the torque through it), and ``s`` integrates whatever the
law's model misses (rotor lag, latency) as if it were a disturbance.

Anti-windup: the clamp (``integral_bound``, N m per axis, default ``max_torque / 20``) bounds the torque the
integral can take, and the freeze stops it from integrating while the command saturates ``max_torque``. Limits
the controller is not told are another matter (next section).

Disturbance observer (``observer_bandwidth``, rad/s)
----------------------------------------------------
An estimate of the external torque from the rigid-body model and the measured rates, fed forward::

    r_k   = J0 (Omega_k - Omega_{k-1}) / dt + 1/2 (Omega_k x J0 Omega_k + Omega_{k-1} x J0 Omega_{k-1}) - tau_{k-1}
    d_k   = clip( d_{k-1} + a (r_k - d_{k-1}),  -observer_bound, observer_bound ),   a = 1 - exp(-w_d dt)
    tau_k = (law) - d_k

``r_k`` is the momentum balance ``J dOmega/dt + Omega x J Omega - tau = d`` over the last step (trapezoidal in
the gyroscopic term), with ``tau_{k-1}`` the torque the controller commanded on that step, clipped to
``max_torque`` and rounded to float32 as the env applies it (so saturation does not corrupt the estimate), and
``w_d`` the bandwidth of the first-order low-pass in rad/s. ``observer_bound`` (N m per axis, default
``max_torque / 20``) bounds the estimate. On the first step of an episode ``d = 0``. With ``J = J0`` the loop sees
``d - d_hat``, which decays with the time constant ``1 / w_d`` for a constant ``d``: zero steady error. With
``J != J0`` the estimate also contains ``(J0 - J) dOmega/dt`` and the gyroscopic model error, which it then
cancels as if they were disturbances; at a constant attitude the equilibrium still has zero error. Noise:
``r_k`` differentiates the measured rate, ``J0 sqrt(2) sigma_W / dt`` per sample, of which the low-pass keeps a
fraction ``~ w_d dt``: the same noise as the integral action's ``ki J0 e_W`` term at ``ki = w_d``.

Integral action and observer compared. In the exact model they are the same first-order filter of ``d`` (the
integral's residual is the observer's ``r_k`` with the law's unsaturated output in place of the applied torque);
they differ where the model is not exact: the observer uses the applied (clipped) torque and the gyroscopic model
and needs no freeze, the integral action uses only the law's own error equation and freezes when saturated.

Limits the controller does not know, and the default bounds
-----------------------------------------------------------
Both options take any shortfall of the applied torque against the command for a disturbance, and answer it with
more command: positive feedback, held only by the bound. The controller knows ``max_torque`` (the clip, which the
freeze and the observer's clipped torque handle), not the rotors (``quad_env.tasks.ActuatorModel``), whose yaw
authority at hover is about 0.034 N m while ``max_torque`` is 2 N m: on the realistic tasks the paper's PD
commands more yaw torque than the rotors give whenever its yaw error exceeds a few mrad. Measured (PD, ``ki = 4``
or ``observer_bandwidth = 4``, IQM IAE relative to the PD without the option, 32 episodes; first number with
``ki``, second with the observer):

=================================  ===============  ==============  ==================  ===================
bound (N m per axis)               ``payload``      ``full``        ``realistic``       realistic, 0.5 N m
=================================  ===============  ==============  ==================  ===================
``max_torque / 2``                 0.895 / 0.897    0.849 / 0.852   12.7 / 12.7         2.21 / 2.36
``max_torque / 20`` (the default)  0.895 / 0.897    0.850 / 0.853   1.25 / 1.25         1.03 / 1.03
``(1, 1, 0.01)``                   0.910 / 0.912    0.880 / 0.882   0.996 / 0.997       1.007 / 1.002
=================================  ===============  ==============  ==================  ===================

With the bound at half the torque limit the estimate of the yaw "disturbance" winds up to the bound in the first
steps and holds every rotor at its limit (the vehicle then drifts to 0.9 rad); the tasks' disturbances and model
errors need less than 0.1 N m (the ``payload`` column is the same at 0.1 and at 1 N m), so the default is
``max_torque / 20``, and on a vehicle with a weak axis (the realistic tasks' yaw) the bound of that axis belongs
below its authority, e.g. ``integral_bound=(0.1, 0.1, 0.01)``. On the realistic tasks neither option then gains
anything (their disturbances are small next to the rotor lag, latency and noise); on the tasks with an inertia
error and no actuator model (``payload``, ``liquid``, ``full``) both lower the IAE by 5-15%. The geometric
controller shows the same pattern (0.92-0.97 on those, 1.17 on ``realistic`` with the default bound, 11-14x with
``max_torque / 2``).

Gains (both controllers): ``ki`` (1/s) in [0, 1 / dt], default 0 (off); ``observer_bandwidth`` (rad/s) in
[0, 1000], default 0 (off). A suggested starting value for either is 4 (half the paper's ``eta = 8`` rad/s):
the IAE on the ``nominal`` task stays within 1% of the controller without the option, and a constant 0.05 N m
disturbance is cancelled to below 1e-8 rad within 5 s (``tests/test_integral.py``, numbers there).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from quad_env.schema import non_negative, positive

__all__ = ["IntegralAction", "DisturbanceObserver", "SUGGESTED_KI", "SUGGESTED_OBSERVER_BANDWIDTH", "torque_bound"]

SUGGESTED_KI = 4.0
"""A starting value of ``ki`` (1/s) for the paper's gains (see the module docstring)."""

SUGGESTED_OBSERVER_BANDWIDTH = 4.0
"""A starting value of ``observer_bandwidth`` (rad/s) for the paper's gains (see the module docstring)."""

MAX_OBSERVER_BANDWIDTH = 1000.0  # rad/s

DEFAULT_BOUND_FRACTION = 0.05
"""Default ``integral_bound`` and ``observer_bound``: this fraction of ``max_torque`` per axis (module docstring)."""


def _mv(M: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``M @ v`` for ``M`` (3, 3) or (N, 3, 3) and ``v`` (N, 3)."""
    return np.einsum("...ij,...j->...i", M, v)


def torque_bound(name: str, value: Any, max_torque: np.ndarray) -> np.ndarray:
    """A per-axis bound (3,) N m: ``None`` gives ``max_torque / 20``; else one positive finite number or three."""
    if value is None:
        return DEFAULT_BOUND_FRACTION * np.asarray(max_torque, dtype=np.float64)
    values = list(np.ravel(np.asarray(value, dtype=object))) if np.ndim(value) else [value] * 3
    if len(values) != 3:
        raise ValueError(f"{name} must be None, one number or three (N m per axis), got {value!r}")
    return np.array([positive(f"{name}[{k}]", v, "N m") for k, v in enumerate(values)])


class IntegralAction:
    """The integral action ``s`` (N m) of the module docstring, one row per env.

    ``ki`` (1/s, > 0) the bandwidth; ``bound`` (3,) N m the clamp; ``dt`` (s) the control step. Per step the
    controller calls :meth:`update` (which returns ``s_k`` to subtract from its torque) and then
    :meth:`saturated` with whether its command saturated.
    """

    def __init__(self, ki: float, bound: np.ndarray, dt: float):
        self.ki, self.bound, self.dt = float(ki), np.asarray(bound, dtype=np.float64), float(dt)
        self.reset(0)

    @classmethod
    def from_options(cls, ki: Any, bound: Any, max_torque: np.ndarray, dt: float) -> IntegralAction | None:
        """The integral action of a controller's ``ki`` and ``integral_bound`` keywords (None for ``ki = 0``)."""
        ki = non_negative("ki", ki, "1/s (1 / dt at most)", high=1.0 / dt)
        bound = torque_bound("integral_bound", bound, max_torque)
        return cls(ki, bound, dt) if ki > 0 else None

    def reset(self, num_envs: int) -> None:
        n = int(num_envs)
        self.state = np.zeros((n, 3))  # s, N m
        self._prev_rate_error = np.zeros((n, 3))  # rad/s
        self._prev_feedback = np.zeros((n, 3))  # N m
        self._prev_saturated = np.zeros(n, dtype=bool)
        self._started = np.zeros(n, dtype=bool)

    def reset_envs(self, mask: np.ndarray) -> None:
        """New episodes in the rows ``mask``: ``s = 0``, nothing to integrate before their next step."""
        self.state[mask] = 0.0
        self._started[mask] = False

    def update(self, J0: np.ndarray, rate_error: np.ndarray, feedback: np.ndarray) -> np.ndarray:
        """Advance by one step and return ``s_k`` ``(N, 3)`` N m. ``J0`` (3, 3) or (N, 3, 3) kg m^2, the law's
        ``rate_error`` ``e_W`` (N, 3) rad/s and feedback torque ``f`` (N, 3) N m on this step."""
        live = self._started & ~self._prev_saturated
        if live.any():
            step = self.ki * (_mv(J0, rate_error - self._prev_rate_error) + self.dt * self._prev_feedback)
            s = np.clip(self.state + step, -self.bound, self.bound)
            self.state = np.where(live[:, None], s, self.state)
        self._prev_rate_error, self._prev_feedback = rate_error.copy(), feedback.copy()
        self._started[:] = True
        return self.state

    def saturated(self, saturated: np.ndarray) -> None:
        """Whether each env's command on this step saturated ``(N,)``: then the next update is skipped."""
        self._prev_saturated = np.asarray(saturated, dtype=bool).copy()

    def features(self) -> np.ndarray:
        """``s / integral_bound`` ``(N, 3)``, in [-1, 1]: the state the next step starts from, over its clamp."""
        return self.state / self.bound


class DisturbanceObserver:
    """The disturbance observer ``d_hat`` (N m) of the module docstring, one row per env.

    ``bandwidth`` (rad/s, > 0) the low-pass's ``w_d``; ``bound`` (3,) N m; ``dt`` (s). Per step the controller
    calls :meth:`update` (which returns ``d_k`` to subtract from its torque) and then :meth:`record` with the torque
    applied (its command clipped, :meth:`baselines.base.Controller.applied`).
    """

    def __init__(self, bandwidth: float, bound: np.ndarray, dt: float):
        self.bandwidth, self.bound, self.dt = float(bandwidth), np.asarray(bound, dtype=np.float64), float(dt)
        self.a = float(-np.expm1(-self.bandwidth * self.dt))  # per-step gain of the low-pass
        self.reset(0)

    @classmethod
    def from_options(cls, bandwidth: Any, bound: Any, max_torque: np.ndarray, dt: float) -> DisturbanceObserver | None:
        """The observer of a controller's ``observer_bandwidth`` and ``observer_bound`` keywords (None for 0)."""
        bandwidth = non_negative("observer_bandwidth", bandwidth, "rad/s", high=MAX_OBSERVER_BANDWIDTH)
        bound = torque_bound("observer_bound", bound, max_torque)
        return cls(bandwidth, bound, dt) if bandwidth > 0 else None

    def reset(self, num_envs: int) -> None:
        n = int(num_envs)
        self.estimate = np.zeros((n, 3))  # d_hat, N m
        self._prev_Omega = np.zeros((n, 3))  # rad/s
        self._prev_torque = np.zeros((n, 3))  # N m, applied over the last step
        self._started = np.zeros(n, dtype=bool)

    def reset_envs(self, mask: np.ndarray) -> None:
        """New episodes in the rows ``mask``: ``d_hat = 0``, no previous step."""
        self.estimate[mask] = 0.0
        self._started[mask] = False

    def update(self, J0: np.ndarray, Omega: np.ndarray, scale: np.ndarray | None = None) -> np.ndarray:
        """Advance by one step with the rates ``Omega`` (N, 3) rad/s (``J0`` (3, 3) or (N, 3, 3) kg m^2) and
        return ``d_k`` ``(N, 3)`` N m. ``scale`` ``(N, 4)``, if given, multiplies on this step the bandwidth
        (entry 0, so ``a = 1 - exp(-scale_0 w_d dt)``) and the per-axis bound (entries 1-3) per env; 1 is the
        observer as built, bit for bit."""
        prev = self._prev_Omega
        gyro = 0.5 * (np.cross(Omega, _mv(J0, Omega)) + np.cross(prev, _mv(J0, prev)))
        residual = _mv(J0, Omega - prev) / self.dt + gyro - self._prev_torque
        a, bound = self.a, self.bound
        if scale is not None:
            a = -np.expm1(-(self.bandwidth * scale[:, :1]) * self.dt)
            bound = self.bound * scale[:, 1:]
        d = np.clip(self.estimate + a * (residual - self.estimate), -bound, bound)
        self.estimate = np.where(self._started[:, None], d, 0.0)
        self._prev_Omega = Omega.copy()
        self._started[:] = True
        return self.estimate

    def record(self, torque: np.ndarray) -> None:
        """The torque ``(N, 3)`` N m applied over this step (the controller's command, clipped)."""
        self._prev_torque = np.asarray(torque, dtype=np.float64).copy()

    def features(self) -> np.ndarray:
        """``d_hat / observer_bound`` ``(N, 3)``, in [-1, 1]: the estimate the next step starts from, over its bound."""
        return self.estimate / self.bound


def attach(controller: Any, ki: Any, integral_bound: Any, observer_bandwidth: Any, observer_bound: Any) -> None:
    """Give ``controller`` (a :class:`baselines.base.Controller`) the options of this module: ``controller.integral``
    (:class:`IntegralAction`) and ``controller.observer`` (:class:`DisturbanceObserver`), None where off, with
    ``controller.ki`` (1/s) and ``controller.observer_bandwidth`` (rad/s) as used; their state is reset with the
    controller's."""
    controller.integral = IntegralAction.from_options(ki, integral_bound, controller.max_torque, controller.dt)
    controller.observer = DisturbanceObserver.from_options(
        observer_bandwidth, observer_bound, controller.max_torque, controller.dt
    )
    controller.ki = 0.0 if controller.integral is None else controller.integral.ki
    controller.observer_bandwidth = 0.0 if controller.observer is None else controller.observer.bandwidth
    controller._add_state(controller.integral)
    controller._add_state(controller.observer)


def apply(
    controller: Any,
    tau: np.ndarray,
    J0: np.ndarray,
    rate_error: np.ndarray,
    feedback: Callable[[], np.ndarray],
    Omega: np.ndarray,
) -> np.ndarray:
    """The law's torque ``tau`` ``(N, 3)`` (N m) less the integral's and the observer's, advancing their state by one
    control step (nothing without them). ``rate_error``: the law's ``e_W``; ``feedback()``: its feedback torque
    ``f`` (evaluated only with integral action); ``Omega``: the measured rates (rad/s). Then records what the
    observer needs of the command and whether it saturated (the integral freezes after a saturated step)."""
    integral, observer = controller.integral, controller.observer
    if integral is None and observer is None:
        return tau
    if tau.shape[0] != controller.num_envs:
        controller.reset(tau.shape[0])
    if integral is not None:
        tau = tau - integral.update(J0, rate_error, feedback())
    if observer is not None:
        tau = tau - observer.update(J0, Omega, getattr(controller, "_observer_scale", None))
        observer.record(controller.applied(tau))
    if integral is not None:
        integral.saturated(np.any(np.abs(tau) > controller.max_torque, axis=1))
    return tau
