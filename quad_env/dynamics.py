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

The compiled kernels are in :mod:`quad_env.sim.integrator` (the RKMK4 step, written once, and the simulator's
hot loop, :func:`advance`) and :mod:`quad_env.sim.actuators` (rotors, disturbances); the functions here are their
numpy interface.
"""

from __future__ import annotations

import numpy as np

from quad_env.sim import layout
from quad_env.sim.actuators import allocate_into, disturbance_into, mix_into, unmix_into
from quad_env.sim.integrator import advance, step_batch, uses_optional_models
from quad_env.sim.jit import PARALLEL_THRESHOLD

__all__ = [
    "step",
    "advance",
    "kinetic_energy",
    "angular_momentum",
    "mix",
    "unmix",
    "allocate",
    "disturbance_torque",
    "uses_optional_models",
    "PARALLEL_THRESHOLD",
]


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
    return step_batch(*f64, Js, Ds, float(dt))


def kinetic_energy(J: np.ndarray, Omega: np.ndarray) -> np.ndarray:
    """Rotational kinetic energy ``Omega . J Omega / 2`` in J, ``(N,)``."""
    return 0.5 * np.einsum("ni,nij,nj->n", Omega, J, Omega)


def angular_momentum(R: np.ndarray, J: np.ndarray, Omega: np.ndarray) -> np.ndarray:
    """Angular momentum in the inertial frame, ``R J Omega`` in kg m^2/s, ``(N, 3)``."""
    return np.einsum("nij,njk,nk->ni", R, J, Omega)


# -- actuators and disturbances (plant-side inputs) ----------------------------------------------------------------


def mix(speed_sq: np.ndarray, thrust_coeff: float, arm: float, drag_ratio: float) -> np.ndarray:
    """Body torque (N m) of four rotors with squared speeds ``speed_sq`` ``(N, 4)`` (rad/s)^2, eq 11:
    ``tau = [d b (v1^2 - v3^2), d b (v2^2 - v4^2), k (v1^2 + v3^2 - v2^2 - v4^2)]`` with ``k = drag_ratio * b``."""
    speed_sq = np.asarray(speed_sq, dtype=np.float64)
    out = np.empty((speed_sq.shape[0], 3))
    for n in range(speed_sq.shape[0]):
        mix_into(speed_sq[n], thrust_coeff, arm, drag_ratio, out[n])
    return out


def unmix(torque: np.ndarray, thrust: float, thrust_coeff: float, arm: float, drag_ratio: float) -> np.ndarray:
    """Squared rotor speeds ``(N, 4)`` that give ``torque`` ``(N, 3)`` and total thrust ``thrust`` (N): the
    inverse of :func:`mix` with ``b sum v_i^2 = thrust``. Entries may be negative or too large: clip them."""
    torque = np.asarray(torque, dtype=np.float64)
    out = np.empty((torque.shape[0], 4))
    for n, t in enumerate(torque):
        unmix_into(t[0], t[1], t[2], thrust, thrust_coeff, arm, drag_ratio, out[n])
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
        altered[n] = allocate_into(t[0], t[1], t[2], thrust, thrust_coeff, arm, drag_ratio, lo2, hi2, out[n], yaw)
    return out, altered


def disturbance_torque(t: np.ndarray, params: np.ndarray, impulse_duration: float) -> np.ndarray:
    """External torque (N m) ``(N, 3)`` at times ``t`` ``(N,)`` from per-episode ``params``
    (``(N, size(DISTURBANCE))``, :data:`quad_env.sim.layout.DISTURBANCE`: constant (3), sine amplitude (3), angular
    frequency (3), phase (3), pulse start times, pulse torques; see ``quad_env.tasks.Disturbance``)."""
    params = np.asarray(params, dtype=np.float64)
    width = layout.size(layout.DISTURBANCE)
    if params.ndim != 2 or params.shape[1] != width:
        raise ValueError(f"params must have shape (N, {width}) (quad_env.sim.layout.DISTURBANCE), got {params.shape}")
    out = np.empty((params.shape[0], 3))
    for n in range(params.shape[0]):
        disturbance_into(float(t[n]), params[n], impulse_duration, out[n])
    return out
