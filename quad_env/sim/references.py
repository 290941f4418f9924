"""Reference trajectories, compiled: sums of sines with exact derivatives, the desired body rates (eq 41 and its
derivative) and the episode's initial state; the kernels behind :mod:`quad_env.references` and the simulator."""

from __future__ import annotations

import numpy as np

from quad_env.sim.jit import kernel
from quad_env.sim.so3 import exp_into, jr_dot_into

__all__ = [
    "sum_of_sines_into",
    "sum_of_sines_batch",
    "smooth_from_uniforms",
    "desired_body_rates_into",
    "desired_body_rates_batch",
    "initial_state",
]


@kernel
def sum_of_sines_into(
    t: float,
    offset: np.ndarray,
    amplitude: np.ndarray,
    omega: np.ndarray,
    phase: np.ndarray,
    e: int,
    terms: int,
    z: np.ndarray,
    zd: np.ndarray,
    zdd: np.ndarray,
) -> None:
    """Reference ``e`` of ``(N, 3)``, ``(N, 3, K)`` parameters at time t: zeta, zeta_dot, zeta_ddot into (3,)
    outputs, summing the first `terms` terms. (The whole arrays and a row: rows passed as arrays cost a
    reference count each, more than the arithmetic.)"""
    for i in range(3):
        a, b, c = 0.0, 0.0, 0.0
        for k in range(terms):
            w = omega[e, i, k]
            arg = w * t + phase[e, i, k]
            a_sin, a_cos = amplitude[e, i, k] * np.sin(arg), amplitude[e, i, k] * np.cos(arg)
            a += a_sin
            b += a_cos * w
            c += a_sin * w * w
        z[i], zd[i], zdd[i] = offset[e, i] + a, b, -c


@kernel
def sum_of_sines_batch(t, offset, amplitude, omega, phase):
    n = offset.shape[0]
    z, zd, zdd = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3))
    for k in range(n):
        sum_of_sines_into(t[k], offset, amplitude, omega, phase, k, amplitude.shape[2], z[k], zd[k], zdd[k])
    return z, zd, zdd


@kernel
def smooth_from_uniforms(
    u, max_angle, max_rate, lo, hi, scale_axis, t0_low, t0_span, offset, omega, phase, amplitude
) -> None:
    """The references of ``quad_env.references.random_smooth`` from its uniform draws ``u`` in [0, 1), one row per
    generator (``n = offset.shape[0] // u.shape[0]`` references each; a last column, if any, is the draw of ``t0``).

    Raw amplitudes are scaled by ``s`` per env, the largest scale with ``max_rate()`` <= max_rate and
    ``|offset_i| + sum_k |amplitude_ik|`` <= max_angle (see ``quad_env.references.random_smooth``); a zero rate or a
    zero axis allows any scale (inf) for that bound. ``t0 = t0_low + t0_span u_t0 != 0`` shifts the phases by
    ``omega t0``."""
    rows, width = u.shape
    _, _, terms = omega.shape
    n = offset.shape[0] // rows
    low = -max_angle / 2
    span = max_angle / 2 - low
    first = 3 * n  # in a row: offsets, then frequencies, phases, raw amplitudes (into amplitude), t0
    size = 3 * n * terms
    for r in range(rows):
        t0 = t0_low + t0_span * u[r, width - 1] if width > first + 3 * size else 0.0
        for e in range(n):
            g = r * n + e  # the reference's index in the batch
            for i in range(3):
                offset[g, i] = (low + span * u[r, 3 * e + i]) * scale_axis[i]
            for i in range(3):
                for k in range(terms):
                    j = first + (e * 3 + i) * terms + k
                    omega[g, i, k] = lo + (hi - lo) * u[r, j]
                    phase[g, i, k] = 0.0 + 2.0 * np.pi * u[r, j + size]
                    amplitude[g, i, k] = (-1.0 + 2.0 * u[r, j + 2 * size]) * scale_axis[i]
            rate2, angle_scale = 0.0, np.inf
            for i in range(3):
                axis_rate, axis_sum = 0.0, 0.0
                for k in range(terms):
                    axis_rate += abs(amplitude[g, i, k] * omega[g, i, k])
                    axis_sum += abs(amplitude[g, i, k])
                rate2 += axis_rate * axis_rate
                angle_scale = min(angle_scale, (max_angle - abs(offset[g, i])) / axis_sum)
            scale = min(angle_scale, max_rate / np.sqrt(rate2))
            for i in range(3):
                for k in range(terms):
                    amplitude[g, i, k] = amplitude[g, i, k] * scale
                    if t0 != 0.0:
                        phase[g, i, k] = phase[g, i, k] + omega[g, i, k] * t0


@kernel
def desired_body_rates_into(
    z: np.ndarray, zd: np.ndarray, zdd: np.ndarray, W: np.ndarray, Wd: np.ndarray, jr: np.ndarray, jr_dot: np.ndarray
) -> None:
    """Omega_d = Jr zd (eq 41) and dOmega_d/dt = Jr_dot zd + Jr zdd into (3,) outputs; jr, jr_dot: (3, 3) scratch."""
    jr_dot_into(z, zd, jr_dot, jr)
    for i in range(3):
        W[i] = jr[i, 0] * zd[0] + jr[i, 1] * zd[1] + jr[i, 2] * zd[2]
        Wd[i] = (jr_dot[i, 0] * zd[0] + jr_dot[i, 1] * zd[1] + jr_dot[i, 2] * zd[2]) + (
            jr[i, 0] * zdd[0] + jr[i, 1] * zdd[1] + jr[i, 2] * zdd[2]
        )


@kernel
def desired_body_rates_batch(z, zd, zdd):
    n = z.shape[0]
    W, Wd = np.empty((n, 3)), np.empty((n, 3))
    jr, jr_dot = np.empty((3, 3)), np.empty((3, 3))
    for k in range(n):
        desired_body_rates_into(z[k], zd[k], zdd[k], W[k], Wd[k], jr, jr_dot)
    return W, Wd


@kernel
def initial_state(offset, amplitude, omega, phase, rotation, rate, at_rest, R0, Omega0) -> None:
    """R0 = R_d(0) exp(hat(rotation)) and Omega0 = rate (+ Omega_d(0) unless at_rest) of each of N references
    (``rotation``, ``rate``, ``Omega0``: ``(N, 3)``; ``R0``: ``(N, 3, 3)``)."""
    z, zd, zdd, Wd, Wdd = np.empty(3), np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    Rd, E, jr, jr_dot = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
    for e in range(offset.shape[0]):
        sum_of_sines_into(0.0, offset, amplitude, omega, phase, e, amplitude.shape[2], z, zd, zdd)
        exp_into(z, Rd)
        exp_into(rotation[e], E)
        for a in range(3):
            for b in range(3):
                R0[e, a, b] = Rd[a, 0] * E[0, b] + Rd[a, 1] * E[1, b] + Rd[a, 2] * E[2, b]
        desired_body_rates_into(z, zd, zdd, Wd, Wdd, jr, jr_dot)
        for k in range(3):
            Omega0[e, k] = rate[e, k] if at_rest else rate[e, k] + Wd[k]
