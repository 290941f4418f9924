"""The env's control step, compiled: the plant's step (:mod:`quad_env.sim.integrator`), then the observation,
the reward terms, the scores and the termination of every env, in one call.

Everything is read and written by name: the per-env state (``STATE``), the per-task constants (``PARAMS``), the
observation (``OBS``), the step's results (``STEP_OUT``, ``TORQUES``, ``FLAGS``) of :mod:`quad_env.sim.layout`.
``quad_env.core.TrackingCore`` owns the buffers and calls :func:`control_step_kernel` and :func:`observe`.

Observation (measured; see ``quad_env.env`` for the spec): ``zeta`` (the attitude's branch nearest zeta_d),
``Omega``, the reference ``zeta_d``, ``Omega_d`` and ``dOmega_d/dt`` (eq 41 and its derivative), and with
``privileged`` the true inertia, its derivative and the external torque acting now. With sensor noise the measured
attitude is ``R exp(b_R + s_R n_R)`` and the measured rate ``Omega + b_W + s_W n_W``. Reward terms (from the true
state): ``-w_tracking e`` (eq 69), ``-w_rate min(|Omega - Omega_d|^2, (2 max_rate)^2)``, ``-w_effort
|clip(action)|^2``, ``-w_termination`` on the step that terminates.
"""

from __future__ import annotations

import numpy as np

from quad_env.sim.actuators import disturbance_into
from quad_env.sim.inertia import liquid_inertia_into, liquid_moving, liquid_phase_of
from quad_env.sim.integrator import (
    advance_inline,
    advance_inline_lean,
    advance_parallel,
    advance_parallel_lean,
    uses_optional_models,
)
from quad_env.sim.jit import (
    PARALLEL_THRESHOLD,
    compile_ahead,
    compiled_entry,
    kernel,
    kernel_twin,
    parallel_kernel,
    prange,
)
from quad_env.sim.layout import COUNTERS, FLAGS, OBS, PARAMS, REWARD_WEIGHTS, STATE, STEP_OUT, SYM_COLS, SYM_ROWS, view
from quad_env.sim.metrics import error_function_of, geodesic_angle_of
from quad_env.sim.references import desired_body_rates_into, sum_of_sines_into
from quad_env.sim.so3 import exp_into, log_into

__all__ = [
    "control_step_kernel",
    "prepare_first_step",
    "observe",
    "is_lean",
    "cache_is_warm",
]

_ALL_MODELS = True
"""Whether the evaluation is compiled with sensor noise and privileged observations; False in its ``lean`` twins
(as the integrator's ``_ALL_MODELS`` for the plant models), which the tasks that use no optional model run."""


@kernel
def _evaluate_block(lo, hi, idx, state, counters, params, config, obs, with_score, action, out, flags):
    """Entries ``lo ... hi - 1`` of ``idx`` of :func:`_evaluate` (one unit of its parallel loop)."""
    n, d = counters.shape[1], obs.shape[1]
    time, R, W = view(state, n, STATE.time), view(state, n, STATE.R), view(state, n, STATE.Omega)
    offset, amplitude = view(state, n, STATE.ref_offset), view(state, n, STATE.ref_amplitude)
    omega, phase = view(state, n, STATE.ref_omega), view(state, n, STATE.ref_phase)
    bias, noise = view(state, n, STATE.sensor_bias), view(state, n, STATE.noise)
    noise_std = view(state, n, STATE.noise_std)
    J_static, liquid = view(state, n, STATE.J_static), view(state, n, STATE.liquid)
    disturbance = view(state, n, STATE.disturbance)
    fault_time, efficiency = view(state, n, STATE.fault_time), view(state, n, STATE.rotor_efficiency)
    terms = counters[COUNTERS.ref_terms]
    weights = params[PARAMS.weights.start : PARAMS.weights.stop]
    low, high = params[PARAMS.obs_low.start : PARAMS.obs_low.start + d], params[PARAMS.obs_low.start + d :]
    max_rate, max_error_angle = config.max_rate, config.max_error_angle
    big = 0.0
    for k in range(high.shape[0]):
        big = max(big, high[k])
    z, zd, zdd, Wd, Wdd = np.empty(3), np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    jr, jr_dot, Rd, Rm, E = (np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3)),
                             np.empty((3, 3)))  # fmt: skip
    v, zeta, J, J_dot = np.empty(3), np.empty(3), np.empty((3, 3)), np.empty((3, 3))
    external = np.zeros(3)
    row = np.empty(obs.shape[1])
    O = OBS
    for j in range(lo, hi):
        i = idx[j]
        sum_of_sines_into(time[i], offset, amplitude, omega, phase, i, terms[i], z, zd, zdd)
        desired_body_rates_into(z, zd, zdd, Wd, Wdd, jr, jr_dot)
        if _ALL_MODELS and config.noise_on:
            for k in range(3):
                v[k] = bias[i, k] + noise_std[i, 0] * noise[i, k]
            exp_into(v, E)
            for a in range(3):
                for b in range(3):
                    Rm[a, b] = R[i, a, 0] * E[0, b] + R[i, a, 1] * E[1, b] + R[i, a, 2] * E[2, b]
            for k in range(3):
                row[O.Omega.start + k] = W[i, k] + bias[i, 3 + k] + noise_std[i, 1] * noise[i, 3 + k]
        else:
            for a in range(3):
                row[O.Omega.start + a] = W[i, a]
                for b in range(3):
                    Rm[a, b] = R[i, a, b]
        log_into(Rm, z, True, zeta)
        for k in range(3):
            row[O.zeta.start + k], row[O.zeta_d.start + k] = zeta[k], z[k]
            row[O.Omega_d.start + k], row[O.Omega_d_dot.start + k] = Wd[k], Wdd[k]
        if _ALL_MODELS and config.privileged:
            th, c, s = liquid_phase_of(liquid, i, time[i])
            liquid_inertia_into(th, c, s, liquid_moving(liquid, i, time[i]), liquid, i, J, J_dot)
            for a in range(3):
                for b in range(3):
                    J[a, b] += J_static[i, a, b]
            for k in range(6):
                a, b = SYM_ROWS[k], SYM_COLS[k]
                row[O.J.start + k], row[O.J_dot.start + k] = J[a, b], J_dot[a, b]
            if config.disturbance_on:
                disturbance_into(time[i], disturbance[i], config.impulse_duration, external)
            for k in range(3):
                row[O.disturbance.start + k] = external[k]
            faulted = time[i] >= fault_time[i]  # (the next physics step starts now: it has the fault if this holds)
            for k in range(4):
                row[O.rotor_efficiency.start + k] = efficiency[i, k] if faulted else 1.0
        for k in range(obs.shape[1]):
            x = row[k]
            x = 0.0 if np.isnan(x) else (big if x == np.inf else (-big if x == -np.inf else x))
            obs[i, k] = min(max(x, low[k]), high[k])
        if not with_score:
            continue
        finite = True
        for a in range(3):
            finite = finite and np.isfinite(W[i, a])
            for b in range(3):
                finite = finite and np.isfinite(R[i, a, b])
        exp_into(z, Rd)
        for a in range(3):  # (a copy: a row passed as an array costs a reference count, more than the copy)
            for b in range(3):
                Rm[a, b] = R[i, a, b]
        e = error_function_of(Rd, Rm) if finite else 2.0
        angle = geodesic_angle_of(Rd, Rm, E) if finite else np.inf
        rate2 = 0.0
        rate_norm2 = 0.0
        for k in range(3):
            rate2 += (W[i, k] - Wd[k]) ** 2
            rate_norm2 += W[i, k] * W[i, k]
        done = (not finite) or np.sqrt(rate_norm2) > max_rate or angle > max_error_angle
        effort = 0.0
        for k in range(3):
            a_k = min(max(action[i, k], -1.0), 1.0)
            effort += a_k * a_k
        S, Wt = STEP_OUT, REWARD_WEIGHTS
        out[S.reward_tracking, i] = -weights[Wt.tracking] * e
        out[S.reward_rate, i] = -weights[Wt.rate] * (
            min(rate2, (2.0 * max_rate) ** 2) if finite else (2.0 * max_rate) ** 2
        )
        out[S.reward_effort, i] = -weights[Wt.effort] * effort
        out[S.reward_termination, i] = -weights[Wt.termination] * done
        total = out[0, i]
        for term in range(1, S.reward):  # the reward terms are the rows before the total (STEP_OUT)
            total += out[term, i]
        out[S.reward, i] = total
        flags[FLAGS.terminated, i] = done
        out[S.error_function, i], out[S.geodesic_angle, i], out[S.rate_error, i] = e, angle, np.sqrt(rate2)


def _evaluate(lo, hi, idx, state, counters, params, config, obs, with_score, action, out, flags):
    """Observations (float32, clipped to ``PARAMS.obs_low`` / its high) of the envs ``idx[lo:hi]``;
    ``with_score``: also the error function, geodesic angle, rate error, the reward terms and their sum into
    ``out`` (``STEP_OUT``) and ``flags.terminated``, all from the true state. ``config.max_error_angle = inf``
    disables that termination. The envs go in up to 64 blocks of :func:`_evaluate_block` (which takes the same
    arguments), in parallel: this is the multi-threaded driver.
    """
    n = hi - lo
    blocks = min(n, 64)
    for block in prange(blocks):
        _evaluate_block(
            lo + block * n // blocks, lo + (block + 1) * n // blocks, idx, state, counters, params, config, obs,
            with_score, action, out, flags,
        )  # fmt: skip


_evaluate_parallel = parallel_kernel(_evaluate)
_evaluate_block_lean = kernel_twin(_evaluate_block.py_func, "lean", _ALL_MODELS=False)
_evaluate_parallel_lean = kernel_twin(_evaluate, "parallel_lean", parallel=True, _evaluate_block=_evaluate_block_lean)
_EVALUATE = ((_evaluate_block, _evaluate_parallel), (_evaluate_block_lean, _evaluate_parallel_lean))
"""The evaluations by ``[lean][parallel]``."""

# What the serial control step runs: the advance driver inlined (it compiles once, with the step) and one block of
# the evaluation. The parallel twins call the multi-threaded drivers instead (an inlined prange loop ran slower).
_advance_batch = advance_inline
_evaluate_batch = _evaluate_block


def _control_step(action, torques, obs, out, flags, head, max_steps, moved, state, counters, params, has_liquid,
                  queue, config):  # fmt: skip
    """One control step of every env in one call: the plant's step (``quad_env.sim.integrator``; skipped if
    ``moved``), then :func:`_evaluate` with scores, the step counters and truncation at ``max_steps`` (0: never).

    Returns 0, having changed nothing, if ``action`` has a non-finite entry; 1 when done; 2 if the plant's step
    left bodies pending: then ``integrator.advance_exact`` moves them, and this call again with ``moved``
    completes the step (see ``quad_env.core.TrackingCore``)."""
    n = action.shape[0]
    time, steps = view(state, n, STATE.time), counters[COUNTERS.steps]
    status = 1
    if not moved:
        status = _advance_batch(action, state, params, has_liquid, queue, head, config, torques, flags)
    if status != 1:
        return status
    # with_score = status == 1 (True) and np.int64(0): literal constants would compile _evaluate_block a second time
    idx = counters[COUNTERS.env_index]
    _evaluate_batch(np.int64(0), n, idx, state, counters, params, config, obs, status == 1, action, out, flags)
    for i in range(n):
        steps[i] += 1
        out[STEP_OUT.time, i] = time[i]
        flags[FLAGS.truncated, i] = max_steps > 0 and steps[i] >= max_steps and not flags[FLAGS.terminated, i]
    return 1


_control_serial = kernel(_control_step)
_control_parallel = kernel_twin(  # (the parallel loops are in the functions it calls)
    _control_step, "parallel", _advance_batch=advance_parallel, _evaluate_batch=_evaluate_parallel
)
_control_serial_lean = kernel_twin(
    _control_step, "lean", _advance_batch=advance_inline_lean, _evaluate_batch=_evaluate_block_lean
)
_control_parallel_lean = kernel_twin(
    _control_step, "parallel_lean", _advance_batch=advance_parallel_lean, _evaluate_batch=_evaluate_parallel_lean
)
_CONTROL = ((_control_serial, _control_parallel), (_control_serial_lean, _control_parallel_lean))
"""The control steps by ``[lean][parallel]``: a task that uses no optional model (rotor model, latency,
disturbance, sensor noise, privileged observations) runs the lean ones, compiled without them."""


def cache_is_warm() -> bool:
    """Whether numba's disk cache holds the serial control steps of :mod:`quad_env.sim.step` (full and lean),
    compiled from their current source by this numba: False on a first run, or after the simulator's source or numba
    changed, when compiling the kernels takes a minute or more. Reads the cache's index files through numba's own
    locator and freshness check (source stamp, numba version); compiles and loads nothing. False, too, if an index
    is unreadable or numba keeps its cache objects elsewhere than numba 0.68 does."""
    for serial, _ in _CONTROL:
        try:
            if not serial._cache._cache_file._load_index():
                return False
        except Exception:  # numba's private cache objects moved, or the index is corrupt
            return False
    return True


def is_lean(config, queue_slots: int) -> bool:
    """Whether a task's control step can run the ``lean`` build (no optional model in use)."""
    return not (config.noise_on or config.privileged or uses_optional_models(config, queue_slots))


def control_step_kernel(args: tuple, lean: bool):
    """The compiled control step for arguments like ``args`` (``_control_step``'s), as a callable that skips
    argument type resolution: serial or multi-threaded by the batch size, full or ``lean``."""
    n = args[0].shape[0]
    return compiled_entry(_CONTROL[lean][n >= PARALLEL_THRESHOLD], args)


def prepare_first_step(step_args: tuple, lean: bool) -> bool:
    """On a first run (the control step for arguments like ``step_args`` neither compiled nor cached), start
    compiling the control step in a helper process (:func:`~quad_env.sim.jit.compile_ahead`), and compile the
    observation here meanwhile, first: the helper's control step, which calls it, then loads it from the cache. The
    first reset compiles the rest (the sampling) while the helper finishes. Returns whether a helper started."""
    action, _, obs, out, flags, *_, state, counters, params, _, _, config = step_args
    n = action.shape[0]
    if not compile_ahead(_CONTROL[lean][n >= PARALLEL_THRESHOLD], step_args):
        return False
    idx = counters[COUNTERS.env_index]
    compiled_entry(_EVALUATE[lean][n >= PARALLEL_THRESHOLD],
                   (0, n, idx, state, counters, params, config, obs, False, action, out, flags))  # fmt: skip
    return True


def observe(idx, state, counters, params, config, obs, lean: bool, scratch: tuple) -> None:
    """The observations of the envs ``idx`` into ``obs`` (no scores; the control step computes those).
    ``scratch = (action (N, 3), out, flags)``: arrays of the step's shapes, which this leaves as they were."""
    action, out, flags = scratch
    _EVALUATE[lean][idx.shape[0] >= PARALLEL_THRESHOLD](
        0, idx.shape[0], idx, state, counters, params, config, obs, False, action, out, flags
    )
