"""The batched tracking simulator that both environments wrap: N episodes, one code path.

:class:`TrackingCore` holds the plant state and the sampled episode parameters of N environments as arrays with a
leading batch axis, advances them by one control step (the action held over ``control_dt / physics_dt`` physics
substeps), and computes observations, reward terms and terminations. ``QuadSO3TrackEnv`` is the N = 1 case and
``QuadSO3TrackVectorEnv`` the general one; neither repeats any of this.

Each environment ``i`` draws its episodes from its own ``numpy.random.Generator``, seeded with ``seed + i``, which
is what makes a vector env equal to N single envs seeded ``seed, seed + 1, ...``.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from quad_env import dynamics, inertia
from quad_env.inertia import _liquid_inertia
from quad_env.metrics import _error_function, _geodesic_angle
from quad_env.references import _desired_body_rates, _sum_of_sines, desired_body_rates, sum_of_sines
from quad_env.so3 import _exp, _inline_kernel, _log, compiled_entry, kernel, kernel_twin, parallel_kernel
from quad_env.tasks import DIST_DIM, MAX_TERMS, Task

__all__ = ["TrackingCore", "RewardWeights", "OBS_LAYOUT", "PRIVILEGED_LAYOUT"]

ZETA_BOUND = 3 * np.pi
"""Bound (rad) on each component of zeta and zeta_d in the observation (|zeta_d| < 2 pi, |zeta - zeta_d| <= pi)."""

OMEGA_D_DOT_BOUND = 100.0
"""Bound (rad/s^2) on each component of dOmega_d/dt in the observation."""

OBS_LAYOUT: dict[str, slice] = {
    "zeta": slice(0, 3),  # rad, attitude, the branch nearest zeta_d
    "Omega": slice(3, 6),  # rad/s, body rates
    "zeta_d": slice(6, 9),  # rad, reference attitude
    "Omega_d": slice(9, 12),  # rad/s, desired body rates (eq 41)
    "Omega_d_dot": slice(12, 15),  # rad/s^2, their derivative (feedforward)
}
"""Where each quantity sits in the observation vector."""

PRIVILEGED_LAYOUT: dict[str, slice] = {
    "J": slice(15, 21),  # kg m^2, true plant inertia (xx, yy, zz, xy, xz, yz)
    "J_dot": slice(21, 27),  # kg m^2/s, its time derivative
}
"""Extra observation entries with ``privileged=True``."""

_SYM_ROWS, _SYM_COLS = np.array([0, 1, 2, 0, 0, 1]), np.array([0, 1, 2, 1, 2, 2])  # (xx, yy, zz, xy, xz, yz)

NOISE_CHUNK = 128
"""White sensor noise is drawn per env in chunks of this many control steps (same draws for any batch size)."""

GRAVITY = 9.81  # m/s^2


STATE_FIELDS: tuple[tuple[str, tuple[int, ...]], ...] = (
    ("R", (3, 3)),  # attitude, body -> inertial
    ("Omega", (3,)),  # rad/s, body rates
    ("time", ()),  # s, since the episode began
    ("J_static", (3, 3)),  # kg m^2, plant inertia without the liquid
    ("liquid", (7,)),  # liquid parameters (see tasks.Episode)
    ("disturbance", (DIST_DIM,)),  # disturbance parameters (see tasks.Disturbance.sample)
    ("rotor_speed", (4,)),  # rad/s, actuator model state
    ("ref_offset", (3,)),  # reference: zeta_d(t) = offset + sum_k amplitude_k sin(omega_k t + phase_k)
    ("ref_amplitude", (3, MAX_TERMS)),
    ("ref_omega", (3, MAX_TERMS)),
    ("ref_phase", (3, MAX_TERMS)),
    ("sensor_bias", (6,)),  # attitude (rad) and rate (rad/s) biases
    ("noise", (6,)),  # standard-normal draws of the current observation's white noise
)
"""The per-env float64 arrays the control step reads and writes, in the order they sit in one buffer: field by
field, each ``(N, *shape)`` and C-contiguous. One buffer is one kernel argument instead of thirteen (each array
argument costs about 70 ns to pass: a quarter of a single env's step went to passing 36 arguments).
:func:`_state_views` is the same layout in compiled code (a test checks that they agree)."""

COUNTER_FIELDS = ("steps", "_all", "ref_terms")
"""The per-env int64 arrays, rows of one ``(3, N)`` buffer: control steps taken, ``arange(N)``, sine terms in use."""

_STARTS = tuple(itertools.accumulate((math.prod(shape) for _, shape in STATE_FIELDS), initial=0))
"""Where each field of :data:`STATE_FIELDS` starts, in units of N float64; the last entry is the size per env."""


def _field_views(state: np.ndarray, n: int) -> dict[str, np.ndarray]:
    """Named views of the state buffer of ``n`` envs (:data:`STATE_FIELDS`)."""
    return {
        name: state[start * n : end * n].reshape((n, *shape))
        for (name, shape), (start, end) in zip(STATE_FIELDS, itertools.pairwise(_STARTS), strict=True)
    }


@_inline_kernel
def _state_views(state, n):
    """:func:`_field_views` in compiled code, as a tuple in the order of :data:`STATE_FIELDS`."""
    s = _STARTS
    return (
        state[s[0] * n : s[1] * n].reshape((n, 3, 3)), state[s[1] * n : s[2] * n].reshape((n, 3)),
        state[s[2] * n : s[3] * n], state[s[3] * n : s[4] * n].reshape((n, 3, 3)),
        state[s[4] * n : s[5] * n].reshape((n, 7)), state[s[5] * n : s[6] * n].reshape((n, DIST_DIM)),
        state[s[6] * n : s[7] * n].reshape((n, 4)), state[s[7] * n : s[8] * n].reshape((n, 3)),
        state[s[8] * n : s[9] * n].reshape((n, 3, MAX_TERMS)), state[s[9] * n : s[10] * n].reshape((n, 3, MAX_TERMS)),
        state[s[10] * n : s[11] * n].reshape((n, 3, MAX_TERMS)), state[s[11] * n : s[12] * n].reshape((n, 6)),
        state[s[12] * n : s[13] * n].reshape((n, 6)),
    )  # fmt: skip


_ALL_MODELS = True
"""Whether the evaluation is compiled with sensor noise and privileged observations; False in its ``lean`` twins
(as ``dynamics._ALL_MODELS`` for the plant models), which the tasks that use no optional model run."""


@kernel
def _evaluate_block(
    lo, hi, idx, time, offset, amplitude, omega, phase, terms, R, W, noise_on, bias, noise, noise_std, privileged,
    J_static, liquid, low, high, obs, with_score, score, action, weights, max_rate, max_error_angle, reward,
    terminated,
):  # fmt: skip
    """Entries ``lo ... hi - 1`` of ``idx`` of :func:`_evaluate` (one unit of its parallel loop)."""
    big = 0.0
    for k in range(high.shape[0]):
        big = max(big, high[k])
    z, zd, zdd, Wd, Wdd = np.empty(3), np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    jr, jr_dot, Rd, Rm, E = (np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3)),
                             np.empty((3, 3)))  # fmt: skip
    v, zeta, J, J_dot = np.empty(3), np.empty(3), np.empty((3, 3)), np.empty((3, 3))
    row = np.empty(obs.shape[1])
    for j in range(lo, hi):
        i = idx[j]
        _sum_of_sines(time[i], offset, amplitude, omega, phase, i, terms[i], z, zd, zdd)
        _desired_body_rates(z, zd, zdd, Wd, Wdd, jr, jr_dot)
        if _ALL_MODELS and noise_on:
            for k in range(3):
                v[k] = bias[i, k] + noise_std[0] * noise[i, k]
            _exp(v, E)
            for a in range(3):
                for b in range(3):
                    Rm[a, b] = R[i, a, 0] * E[0, b] + R[i, a, 1] * E[1, b] + R[i, a, 2] * E[2, b]
            for k in range(3):
                row[3 + k] = W[i, k] + bias[i, 3 + k] + noise_std[1] * noise[i, 3 + k]
        else:
            for a in range(3):
                row[3 + a] = W[i, a]
                for b in range(3):
                    Rm[a, b] = R[i, a, b]
        _log(Rm, z, True, zeta)
        for k in range(3):
            row[k], row[6 + k], row[9 + k], row[12 + k] = zeta[k], z[k], Wd[k], Wdd[k]
        if _ALL_MODELS and privileged:
            _liquid_inertia(time[i], liquid, i, J, J_dot)
            for a in range(3):
                for b in range(3):
                    J[a, b] += J_static[i, a, b]
            for k in range(6):
                a, b = _SYM_ROWS[k], _SYM_COLS[k]
                row[15 + k], row[21 + k] = J[a, b], J_dot[a, b]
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
        _exp(z, Rd)
        for a in range(3):  # (a copy: a row passed as an array costs a reference count, more than the copy)
            for b in range(3):
                Rm[a, b] = R[i, a, b]
        e = _error_function(Rd, Rm) if finite else 2.0
        angle = _geodesic_angle(Rd, Rm, E) if finite else np.inf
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
        reward[0, i] = -weights[0] * e
        reward[1, i] = -weights[1] * (min(rate2, (2.0 * max_rate) ** 2) if finite else (2.0 * max_rate) ** 2)
        reward[2, i] = -weights[2] * effort
        reward[3, i] = -weights[3] * done
        reward[4, i] = reward[0, i] + reward[1, i] + reward[2, i] + reward[3, i]
        terminated[i] = done
        score[0, i], score[1, i], score[2, i] = e, angle, np.sqrt(rate2)


def _evaluate(
    lo, hi, idx, time, offset, amplitude, omega, phase, terms, R, W, noise_on, bias, noise, noise_std, privileged,
    J_static, liquid, low, high, obs, with_score, score, action, weights, max_rate, max_error_angle, reward,
    terminated,
):  # fmt: skip
    """Observations (float32, clipped to [low, high]) of the envs ``idx[lo:hi]``; ``with_score``: also the error
    function, geodesic angle and rate error into rows 0-2 of ``score``, the reward terms and their sum ``reward
    (5, N)`` (tracking, rate, effort, termination, total) and ``terminated``, all from the true state.

    ``noise_std = (attitude, rate)``: the measured attitude is ``R exp(b_R + s_R n_R)``, the measured rate
    ``Omega + b_W + s_W n_W``. ``max_error_angle = inf`` disables that termination. The envs go in up to 64
    blocks of :func:`_evaluate_block` (which takes the same arguments), in parallel: this is the multi-threaded
    driver.
    """
    n = hi - lo
    blocks = min(n, 64)
    for block in nb.prange(blocks):
        _evaluate_block(
            lo + block * n // blocks, lo + (block + 1) * n // blocks, idx, time, offset, amplitude, omega, phase,
            terms, R, W, noise_on, bias, noise, noise_std, privileged, J_static, liquid, low, high, obs, with_score,
            score, action, weights, max_rate, max_error_angle, reward, terminated,
        )  # fmt: skip


_evaluate_parallel = parallel_kernel(_evaluate)
_evaluate_block_lean = kernel_twin(_evaluate_block.py_func, "lean", _ALL_MODELS=False)
_evaluate_parallel_lean = kernel_twin(_evaluate, "parallel_lean", parallel=True, _evaluate_block=_evaluate_block_lean)
_EVALUATE = ((_evaluate_block, _evaluate_parallel), (_evaluate_block_lean, _evaluate_parallel_lean))
"""The evaluations by ``[lean][parallel]``."""

# What the serial control step runs: the advance driver inlined (it compiles once, with the step) and one block of
# the evaluation. The parallel twins call the multi-threaded drivers instead (an inlined prange loop ran slower).
_advance_batch = _inline_kernel(dynamics._advance)
_evaluate_batch = _evaluate_block


def _control_step(
    action, torques, obs, out, flags, head, max_steps, moved, state, counters, params, has_liquid, queue,
    disturbance_on, impulse_duration, actuator_on, n_sub, h, noise_on, privileged, max_rate, max_error_angle,
):  # fmt: skip
    """One control step of every env in one call: ``dynamics._advance`` (``torques = (command, applied,
    disturbance)``; skipped if ``moved``), then :func:`_evaluate` with scores, the step counters and truncation at
    ``max_steps`` (0: never). Few arguments, as each costs time in the call: ``state`` holds the per-env arrays (see
    :data:`STATE_FIELDS`), ``counters = (steps, arange(N), ref_terms)`` and ``params = (max_torque (3), actuator
    (7), noise_std (2), weights (4), observation low, observation high)``; ``out (9, N) = (reward (5), score (3),
    time)``, ``flags (4, N) = (terminated, saturated, truncated, pending)``.

    Returns 0, having changed nothing, if ``action`` has a non-finite entry; 1 when done; 2 if ``dynamics._advance``
    left bodies pending: then ``dynamics._advance_exact`` moves them, and this call again with ``moved`` completes
    the step (see ``TrackingCore._step_float64``)."""
    n, d = action.shape[0], obs.shape[1]
    (R, W, time, J_static, liquid, disturbance, rotor_speed, offset, amplitude, omega, phase, bias,
     noise) = _state_views(state, n)  # fmt: skip
    steps, idx, terms = counters[0], counters[1], counters[2]
    max_torque, actuator, noise_std, weights = params[0:3], params[3:10], params[10:12], params[12:16]
    low, high = params[16 : 16 + d], params[16 + d : 16 + 2 * d]
    reward, score, terminated, truncated = out[0:5], out[5:9], flags[0], flags[2]
    status = 1
    if not moved:
        status = _advance_batch(
            action, max_torque, R, W, time, J_static, liquid, has_liquid, disturbance, disturbance_on,
            impulse_duration, actuator_on, actuator, rotor_speed, queue, head, n_sub, h, torques[0], torques[1],
            torques[2], flags[1], flags[3],
        )  # fmt: skip
    if status != 1:
        return status
    # with_score = status == 1 (True) and np.int64(0): literal constants would compile _evaluate_block a second time
    _evaluate_batch(
        np.int64(0), n, idx, time, offset, amplitude, omega, phase, terms, R, W, noise_on, bias, noise, noise_std,
        privileged, J_static, liquid, low, high, obs, status == 1, score, action, weights, max_rate, max_error_angle,
        reward, terminated,
    )  # fmt: skip
    for i in range(n):
        steps[i] += 1
        out[8, i] = time[i]
        truncated[i] = max_steps > 0 and steps[i] >= max_steps and not terminated[i]
    return 1


_control_serial = kernel(_control_step)
_control_parallel = kernel_twin(  # (the parallel loops are in the functions it calls)
    _control_step, "parallel", _advance_batch=dynamics._advance_parallel, _evaluate_batch=_evaluate_parallel
)
_control_serial_lean = kernel_twin(
    _control_step,
    "lean",
    _advance_batch=kernel_twin(
        dynamics._advance, "inlined_lean", inline=True, _advance_block=dynamics._advance_block_lean
    ),  # (a name of its own: dynamics._advance_serial_lean is cached as _advance_lean)
    _evaluate_batch=_evaluate_block_lean,
)
_control_parallel_lean = kernel_twin(
    _control_step,
    "parallel_lean",
    _advance_batch=dynamics._advance_parallel_lean,
    _evaluate_batch=_evaluate_parallel_lean,
)
_CONTROL = ((_control_serial, _control_parallel), (_control_serial_lean, _control_parallel_lean))
"""The control steps by ``[lean][parallel]``: a task that uses no optional model (rotor model, latency,
disturbance, sensor noise, privileged observations) runs the lean ones, compiled without them."""


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the reward terms (see the env docstring for the formula)."""

    tracking: float = 50.0  # per unit of the error function e (eq 69)
    rate: float = 0.01  # per (rad/s)^2 of |Omega - Omega_d|^2
    effort: float = 0.01  # per unit of |action|^2 (normalized action)
    termination: float = 100.0  # once, on the step that terminates

    def __post_init__(self) -> None:
        for name in ("tracking", "rate", "effort", "termination"):
            value = float(getattr(self, name))
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"reward weight {name} must be finite and >= 0, got {value}")
            object.__setattr__(self, name, value)


def step_info(out, torques, saturated) -> dict:
    """The info of a step from the rows of the control step's ``out`` (reward terms 0-3, their sum 4,
    error_function, geodesic_angle, rate_error, time) and ``torques`` (command, applied, disturbance): arrays over
    the batch, or one env's values."""
    return {
        "reward_tracking": out[0],
        "reward_rate": out[1],
        "reward_effort": out[2],
        "reward_termination": out[3],
        "error_function": out[5],
        "geodesic_angle": out[6],
        "rate_error": out[7],
        "torque": torques[1],
        "torque_command": torques[0],
        "disturbance_torque": torques[2],
        "actuator_saturated": saturated,
        "time": out[8],
    }


class TrackingCore:
    """N attitude-tracking episodes advanced in lockstep. Arrays are float64; observations float32."""

    def __init__(
        self,
        num_envs: int,
        task: Task,
        *,
        physics_dt: float = 1e-3,
        control_dt: float = 1e-2,
        max_torque: float | tuple[float, float, float] = 2.0,
        max_rate: float = 30.0,
        max_error_angle: float | None = np.pi / 2,
        reward_weights: RewardWeights | None = None,
        privileged: bool = False,
        max_episode_steps: int | None = None,
    ) -> None:
        if not (isinstance(num_envs, int | np.integer) and num_envs >= 1):
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if not (np.isfinite(physics_dt) and 1e-5 <= physics_dt <= 1e-2):
            raise ValueError(f"physics_dt must lie in [1e-5, 1e-2] s, got {physics_dt}")
        n_sub = round(control_dt / physics_dt) if np.isfinite(control_dt) else 0
        if n_sub < 1 or abs(n_sub * physics_dt - control_dt) > 1e-9 * control_dt:
            raise ValueError(
                f"control_dt must be a whole multiple (>= 1) of physics_dt = {physics_dt} s, got {control_dt}"
            )
        torque = np.broadcast_to(np.asarray(max_torque, dtype=np.float64), (3,)).copy()
        if not np.all(np.isfinite(torque) & (torque > 0)):
            raise ValueError(f"max_torque must be finite and > 0 N m per axis, got {max_torque}")
        if not (np.isfinite(max_rate) and max_rate > 0):
            raise ValueError(f"max_rate must be finite and > 0 rad/s, got {max_rate}")
        if max_error_angle is not None and not 0 < max_error_angle <= np.pi:
            raise ValueError(f"max_error_angle must lie in (0, pi] rad or be None, got {max_error_angle}")
        if max_episode_steps is not None and max_episode_steps < 1:
            raise ValueError(f"max_episode_steps must be >= 1 or None, got {max_episode_steps}")
        self.num_envs = int(num_envs)
        self.physics_dt, self.control_dt, self.n_substeps = float(physics_dt), float(control_dt), n_sub
        self.max_torque = torque
        self.max_rate = float(max_rate)
        self.max_error_angle = max_error_angle
        self._max_error_angle = np.inf if max_error_angle is None else float(max_error_angle)
        self.reward_weights = reward_weights if reward_weights is not None else RewardWeights()
        self.privileged = bool(privileged)
        self.max_episode_steps = max_episode_steps
        self.obs_dim = 27 if privileged else 15
        self.obs_low, self.obs_high = self._obs_bounds()
        w = self.reward_weights
        self._weights = np.array([w.tracking, w.rate, w.effort, w.termination])
        self.set_task(task)

        n = self.num_envs
        self.rngs = [np.random.default_rng() for _ in range(n)]
        self._state = np.zeros(_STARTS[-1] * n)  # the arrays of STATE_FIELDS, as views (_make_views)
        self._counters = np.zeros((len(COUNTER_FIELDS), n), dtype=np.int64)
        self._make_views()
        self.R[:] = np.eye(3)
        self.J_static[:] = inertia.J0
        self._all[:] = np.arange(n)
        self.payload_centre = np.zeros((n, 3))
        self.noise_rngs: list[np.random.Generator | None] = [None] * n
        self.noise_chunk = np.zeros((n, NOISE_CHUNK, 6))
        self.noise_pos = np.zeros(n, dtype=np.int64)
        self.command_queue = np.zeros((self.task.latency, n, 3))
        self.queue_head = 0
        self.has_liquid = np.zeros(n, dtype=np.bool_)
        self._obs = np.zeros((n, self.obs_dim), dtype=np.float32)
        self._no_score = (np.zeros((3, n)), np.zeros((5, n)), np.zeros(n, dtype=np.bool_), np.zeros((n, 3)))

    def _make_views(self) -> None:
        """The attributes ``R``, ``Omega``, ... (:data:`STATE_FIELDS`) and ``steps``, ``ref_terms``: views of the
        two buffers the control step takes."""
        self.__dict__.update(_field_views(self._state, self.num_envs))
        self.__dict__.update(zip(COUNTER_FIELDS, self._counters, strict=True))

    def __getstate__(self) -> dict:
        # (a pickled view would come back as a copy, no longer part of its buffer)
        names = {name for name, _ in STATE_FIELDS} | set(COUNTER_FIELDS) | {"_step_args", "_step_kernel"}
        return {k: v for k, v in self.__dict__.items() if k not in names}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._make_views()
        self._step_args = None  # (rebuilt from the new object's arrays)

    # -- configuration -------------------------------------------------------------------------------------------

    def set_task(self, task: Task) -> None:
        """Use ``task`` for every episode sampled from now on; the nominal inertia follows the task."""
        if self.max_error_angle is not None and task.initial.angle[1] >= self.max_error_angle:
            raise ValueError(
                f"task {task.name!r}: initial.angle up to {task.initial.angle[1]:.3g} rad reaches max_error_angle "
                f"= {self.max_error_angle:.3g} rad; lower it or raise max_error_angle"
            )
        if hasattr(self, "command_queue") and self.command_queue.shape[0] != task.latency:
            self.command_queue = np.zeros((task.latency, self.num_envs, 3))
            self.queue_head = 0
        self.task = task
        self.nominal_inertia = task.nominal_inertia
        # Switches read on every step, resolved once here.
        self._noise_on, self._actuator_on = task.noise.enabled, task.actuator.enabled
        self._disturbance_on, self._impulse_duration = task.disturbance.enabled, task.disturbance.impulse_duration
        self._noise_std = np.array([task.noise.attitude_std, task.noise.rate_std])
        act = task.actuator
        self._actuator = np.array([act.mass * GRAVITY, act.thrust_coeff, act.arm, act.drag_ratio,
                                   act.speed_range[0] ** 2, act.speed_range[1] ** 2,
                                   np.exp(-self.physics_dt / act.time_constant)])  # fmt: skip
        self._params = np.concatenate([self.max_torque, self._actuator, self._noise_std, self._weights,
                                       self.obs_low, self.obs_high])  # fmt: skip
        self._low, self._high = self._params[16 : 16 + self.obs_dim], self._params[16 + self.obs_dim :]
        self._lean = not (
            self._noise_on
            or self.privileged
            or dynamics.uses_optional_models(self._actuator_on, self._disturbance_on, task.latency)
        )
        self._step_args: tuple | None = None  # rebuilt on the next step (arrays are assigned only here and in init)

    def _obs_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        high = np.empty(self.obs_dim, dtype=np.float32)
        high[OBS_LAYOUT["zeta"]] = high[OBS_LAYOUT["zeta_d"]] = ZETA_BOUND
        high[OBS_LAYOUT["Omega"]] = self.max_rate
        high[OBS_LAYOUT["Omega_d"]] = self.max_rate
        high[OBS_LAYOUT["Omega_d_dot"]] = OMEGA_D_DOT_BOUND
        if self.privileged:
            high[PRIVILEGED_LAYOUT["J"]] = 2.0  # kg m^2: J0 * 2 + payload stays below
            high[PRIVILEGED_LAYOUT["J_dot"]] = 10.0
        return -high, high

    def seed(self, seeds: list[int | None]) -> None:
        """Re-seed each environment's generator (``None``: fresh entropy)."""
        self.rngs = [np.random.default_rng(s) for s in seeds]

    # -- episodes ------------------------------------------------------------------------------------------------

    def reset_envs(self, idx: np.ndarray) -> None:
        """Start new episodes in the environments ``idx``, each drawn from its own generator."""
        idx = np.asarray(idx, dtype=np.int64).ravel()
        if idx.size == 0:
            return
        episodes = self.task.sample_many([self.rngs[i] for i in idx])
        ref = episodes.reference
        k = ref.amplitude.shape[-1]  # sine terms: a property of the task
        self.J_static[idx] = episodes.J_static
        self.liquid[idx] = episodes.liquid
        self.payload_centre[idx] = episodes.payload_centre
        self.ref_offset[idx] = ref.offset
        for arr, name in ((self.ref_amplitude, "amplitude"), (self.ref_omega, "omega"), (self.ref_phase, "phase")):
            padded = np.zeros((idx.size, 3, MAX_TERMS))
            padded[:, :, :k] = getattr(ref, name)
            arr[idx] = padded
        self.R[idx] = episodes.R0
        self.Omega[idx] = episodes.Omega0
        self.time[idx] = 0.0
        self.steps[idx] = 0
        self.disturbance[idx] = episodes.disturbance
        self.sensor_bias[idx] = episodes.sensor_bias
        for i, seed in zip(idx, episodes.noise_seed, strict=True):
            self.noise_rngs[i] = None if seed is None else np.random.default_rng(seed)
        self.noise_pos[idx] = NOISE_CHUNK  # the chunk is drawn on first use
        self.rotor_speed[idx] = self.task.actuator.hover_speed
        self.command_queue[:, idx] = 0.0
        self.ref_terms[idx] = k
        self.has_liquid[idx] = self.liquid[idx, 0] > 0
        self._draw_noise(idx)
        self._take_noise(idx)
        self._obs = self._obs.copy()  # never change an observation array already handed out
        self._evaluate(idx)

    def _draw_noise(self, idx: np.ndarray) -> None:
        """Advance the white sensor noise of the environments ``idx`` by one control step.

        Each env draws ``NOISE_CHUNK`` steps at a time from its own generator, so the draws do not depend on the
        batch it runs in."""
        if not self._noise_on:
            return
        idx = idx[self.noise_pos[idx] >= NOISE_CHUNK]  # chunks used up (or never drawn)
        for i in idx:
            rng = self.noise_rngs[i]
            self.noise_chunk[i] = 0.0 if rng is None else rng.standard_normal((NOISE_CHUNK, 6))
            self.noise_pos[i] = 0

    def _take_noise(self, idx: np.ndarray) -> None:
        if self._noise_on:
            self.noise[idx] = self.noise_chunk[idx, self.noise_pos[idx]]
            self.noise_pos[idx] += 1

    def reference(self, t: np.ndarray | None = None) -> tuple[np.ndarray, ...]:
        """``(zeta_d, Omega_d, Omega_d_dot)`` at times ``t`` (default: now), each ``(N, 3)``."""
        t = self.time if t is None else t
        zeta_d, zeta_d_dot, zeta_d_ddot = sum_of_sines(
            t, self.ref_offset, self.ref_amplitude, self.ref_omega, self.ref_phase
        )
        Omega_d, Omega_d_dot = desired_body_rates(zeta_d, zeta_d_dot, zeta_d_ddot)
        return zeta_d, Omega_d, Omega_d_dot

    def inertia(self, t: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The plant's true ``(J, J_dot)`` at times ``t`` (default: now), ``(N, 3, 3)`` or ``(..., N, 3, 3)``."""
        t = self.time if t is None else t
        dJ, dJ_dot = inertia.liquid_inertia(t, *self.liquid.T)
        return self.J_static + dJ, dJ_dot

    def observe(self) -> np.ndarray:
        """Observation ``(N, obs_dim)`` float32 (layout :data:`OBS_LAYOUT`), clipped to its bounds.

        With sensor noise, attitude and rates are the measured ones (bias + the current step's white noise). The
        observation is computed by :meth:`step` and :meth:`reset_envs`; this returns a copy of it.
        """
        return self._obs.copy()

    def _evaluate(self, idx: np.ndarray) -> None:
        """Fill the observations of the envs ``idx`` (no scores: the control step computes those)."""
        score, reward, terminated, action = self._no_score
        args = (
            idx, self.time, self.ref_offset, self.ref_amplitude, self.ref_omega, self.ref_phase, self.ref_terms,
            self.R, self.Omega, self._noise_on, self.sensor_bias, self.noise, self._noise_std, self.privileged,
            self.J_static, self.liquid, self._low, self._high, self._obs, False, score, action, self._weights,
            self.max_rate, self._max_error_angle, reward, terminated,
        )  # fmt: skip
        _EVALUATE[self._lean][idx.shape[0] >= dynamics.PARALLEL_THRESHOLD](0, idx.shape[0], *args)

    # -- dynamics ------------------------------------------------------------------------------------------------

    def torque(self, action: np.ndarray) -> np.ndarray:
        """Body torque (N m) for a normalized action: ``clip(action, -1, 1) * max_torque``."""
        return np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0) * self.max_torque

    def step(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        """Advance every environment one control step. Returns ``(obs, reward, terminated, truncated, info)``.

        ``action``: ``(N, 3)``, normalized; a non-finite entry raises ``ValueError`` and changes nothing.
        ``info`` holds arrays of shape ``(N,)`` or ``(N, 3)``: the reward terms, ``error_function``,
        ``geodesic_angle`` (rad), ``rate_error`` (``|Omega - Omega_d|``, rad/s) and ``time`` (s) at the end of the
        step; ``torque`` (the control torque applied to the plant, mean over the step, N m), ``torque_command``
        (N m), ``disturbance_torque`` (mean, N m) and ``actuator_saturated`` (a rotor speed limit was hit).
        Finished environments are not reset here. Every returned array is new (nothing is reused later).
        """
        out, torques, flags = self._step(action)
        return self._obs, out[4], flags[0], flags[2], step_info(out, torques, flags[1])

    def _step(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`step` without the info dict: new arrays ``out (9, N)`` (the four reward terms, their sum,
        error_function, geodesic_angle, rate_error, time), ``torques (3, N, 3)`` (command, applied, disturbance) and
        ``flags (4, N)`` (terminated, saturated, truncated, pending); the observation is ``self._obs``."""
        action = np.ascontiguousarray(action, dtype=np.float64)
        n = self.num_envs
        if action.shape != (n, 3):
            raise ValueError(f"action must have shape ({n}, 3), got {action.shape}")
        return self._step_float64(action)

    def _step_float64(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`_step` of an action already float64, C-contiguous and of shape ``(N, 3)``."""
        n = self.num_envs
        if self._noise_on:  # the noise of the step's observation, drawn first: only if the step will happen
            if not np.all(np.isfinite(action)):
                self._raise_non_finite(action)
            self._draw_noise(self._all)
            self._take_noise(self._all)
        out, vec = np.empty((9, n)), np.empty((3, n, 3))  # (reward (5), score (4)); torques
        flags = np.empty((4, n), dtype=np.bool_)  # terminated, saturated, truncated, pending
        obs = np.empty((n, self.obs_dim), np.float32)  # new: earlier observations handed out stay as they were
        if self._step_args is None:  # the arguments that stay the same objects from step to step
            self._step_args = (
                self._state, self._counters, self._params, self.has_liquid, self.command_queue, self._disturbance_on,
                self._impulse_duration, self._actuator_on, self.n_substeps, self.physics_dt, self._noise_on,
                self.privileged, self.max_rate, self._max_error_angle,
            )  # fmt: skip
            self._step_kernel = None
        args = (action, vec, obs, out, flags, self.queue_head, self.max_episode_steps or 0, False, *self._step_args)
        if self._step_kernel is None:  # every argument keeps its type until the task changes (set_task)
            self._step_kernel = compiled_entry(_CONTROL[self._lean][n >= dynamics.PARALLEL_THRESHOLD], args)
        status = self._step_kernel(*args)
        if status == 0:
            self._raise_non_finite(action)
        if status == 2:  # a step left the series' range (|Omega| h large): its blocks take the closed forms
            dynamics._advance_exact(
                flags[3], self.R, self.Omega, self.time, self.J_static, self.liquid, self.has_liquid,
                self.disturbance, self._disturbance_on, self._impulse_duration, self._actuator_on, self._actuator,
                self.rotor_speed, self.command_queue, self.queue_head, self.n_substeps, self.physics_dt, vec[0],
                vec[1], vec[2], flags[1],
            )  # fmt: skip
            self._step_kernel(*args[:7], True, *args[8:])
        self._obs = obs
        latency = self.command_queue.shape[0]
        if latency:
            self.queue_head = (self.queue_head + self.n_substeps) % latency
        return out, vec, flags

    @staticmethod
    def _raise_non_finite(action: np.ndarray) -> None:
        bad = np.argwhere(~np.isfinite(action))[0]
        raise ValueError(f"action must be finite; env {bad[0]}, axis {bad[1]} is {action[tuple(bad)]}")
