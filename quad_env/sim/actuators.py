"""Plant-side inputs, compiled: the rotor mixer of eq 11 and its inverse with speed limits, and the external
disturbance torque; the kernels behind the public functions of :mod:`quad_env.dynamics` and the simulator."""

from __future__ import annotations

import numpy as np

from quad_env.sim.jit import kernel
from quad_env.sim.layout import DISTURBANCE

__all__ = ["mix_into", "unmix_into", "allocate_into", "disturbance_into"]


@kernel
def mix_into(v: np.ndarray, b: float, d: float, ratio: float, out: np.ndarray) -> None:
    """Body torque of squared rotor speeds v (4,) (eq 11), k = ratio * b."""
    k = ratio * b
    out[0], out[1], out[2] = d * b * (v[0] - v[2]), d * b * (v[1] - v[3]), k * (v[0] + v[2] - v[1] - v[3])


@kernel
def unmix_into(t0: float, t1: float, t2: float, thrust: float, b: float, d: float, ratio: float, out: np.ndarray):
    """Squared rotor speeds (4,) for torque (t0, t1, t2) and total thrust: the inverse of _mix."""
    k = ratio * b
    S, X, Y, Z = thrust / b, t0 / (d * b), t1 / (d * b), t2 / k
    odd, even = 0.5 * (S + Z), 0.5 * (S - Z)  # v1^2 + v3^2, v2^2 + v4^2
    out[0], out[1], out[2], out[3] = 0.5 * (odd + X), 0.5 * (even + Y), 0.5 * (odd - X), 0.5 * (even - Y)


@kernel
def allocate_into(t0, t1, t2, thrust, b, d, ratio, lo2, hi2, out: np.ndarray, yaw: np.ndarray) -> bool:
    """Squared speeds in [lo2, hi2] for a torque, scaling the yaw torque down first; yaw (4,) is scratch.

    Returns whether the command was altered (see ``quad_env.dynamics.allocate``)."""
    unmix_into(t0, t1, 0.0, thrust, b, d, ratio, out)
    unmix_into(0.0, 0.0, t2, 0.0, b, d, ratio, yaw)
    alpha = np.inf
    for r in range(4):
        if yaw[r] > 0:
            alpha = min(alpha, (hi2 - out[r]) / yaw[r])
        elif yaw[r] < 0:
            alpha = min(alpha, (lo2 - out[r]) / yaw[r])
    alpha = min(max(alpha, 0.0), 1.0)
    altered = alpha < 1.0
    for r in range(4):
        v = out[r] + alpha * yaw[r]
        altered = altered or v < lo2 or v > hi2
        out[r] = min(max(v, lo2), hi2)
    return altered


@kernel
def disturbance_into(t: float, p: np.ndarray, impulse_duration: float, out: np.ndarray) -> None:
    """External torque (N m) at time t from one episode's parameters p (:data:`~quad_env.sim.layout.DISTURBANCE`):
    constant + amplitude sin(frequency t + phase) + the pulses that started less than ``impulse_duration`` ago, and
    from ``gust_start`` on the gust's torque."""
    D = DISTURBANCE
    m = D.pulse_start.stop - D.pulse_start.start
    for i in range(3):
        pulses = 0.0
        for j in range(m):
            start = p[D.pulse_start.start + j]
            if start <= t < start + impulse_duration:
                pulses += p[D.pulse_torque.start + 3 * j + i]
        out[i] = (p[D.constant.start + i] + p[D.amplitude.start + i] * np.sin(p[D.frequency.start + i] * t
                  + p[D.phase.start + i]) + pulses)  # fmt: skip
        if t >= p[D.gust_start.start]:
            out[i] += p[D.gust_torque.start + i]
