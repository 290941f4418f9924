"""The batched tracking simulator that both environments wrap: N episodes, one code path.

:class:`TrackingCore` holds the plant state and the sampled episode parameters of N environments as arrays with a
leading batch axis, advances them by one control step (the action held over ``control_dt / physics_dt`` physics
substeps), and computes observations, reward terms and terminations. ``QuadSO3TrackEnv`` is the N = 1 case and
``QuadSO3TrackVectorEnv`` the general one; neither repeats any of this.

Each environment ``i`` draws its episodes from its own ``numpy.random.Generator``, seeded with ``seed + i``, which
is what makes a vector env equal to N single envs seeded ``seed, seed + 1, ...``.
"""

from __future__ import annotations

import dataclasses
import inspect
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from quad_env import inertia
from quad_env.events import EVENTS
from quad_env.references import desired_body_rates, sum_of_sines
from quad_env.schema import flag, real
from quad_env.sim import layout, step
from quad_env.sim.integrator import advance_exact
from quad_env.sim.layout import COUNTERS, FLAGS, OBS, PARAMS, STATE, STEP_OUT, TORQUES, StepConfig
from quad_env.tasks import GRAVITY, MAX_TERMS, Task

__all__ = [
    "TrackingCore",
    "RewardWeights",
    "DEFAULT_MAX_TORQUE",
    "DEFAULT_PHYSICS_DT",
    "check_options",
    "check_task",
    "default_options",
    "as_action",
    "step_info",
    "OBS_LAYOUT",
    "PRIVILEGED_LAYOUT",
]

ZETA_BOUND = 3 * np.pi
"""Bound (rad) on each component of zeta and zeta_d in the observation (|zeta_d| < 2 pi, |zeta - zeta_d| <= pi)."""

OMEGA_D_DOT_BOUND = 100.0
"""Bound (rad/s^2) on each component of dOmega_d/dt in the observation."""

J_BOUND, J_DOT_BOUND = 2.0, 10.0
"""Bounds (kg m^2, kg m^2/s) of the privileged inertia entries: J0 * 2 + any payload stays below."""

_PRIVILEGED = tuple(name for name, f in OBS._asdict().items() if f.start >= OBS.J.start)  # (from J on)

OBS_LAYOUT: dict[str, slice] = {
    name: slice(f.start, f.stop) for name, f in OBS._asdict().items() if name not in _PRIVILEGED
}
"""Where each quantity sits in the observation vector (``quad_env.sim.layout.OBS``): ``zeta`` (rad, the attitude's
branch nearest zeta_d), ``Omega`` (rad/s), ``zeta_d`` (rad), ``Omega_d`` (rad/s, eq 41), ``Omega_d_dot``
(rad/s^2)."""

PRIVILEGED_LAYOUT: dict[str, slice] = {
    name: slice(f.start, f.stop) for name, f in OBS._asdict().items() if name in _PRIVILEGED
}
"""Extra observation entries with ``privileged=True``: ``J`` (kg m^2, true plant inertia, xx yy zz xy xz yz),
``J_dot`` (kg m^2/s), ``disturbance`` (N m, the external torque, ``quad_env.tasks.Disturbance``, acting at
the observation's time) and ``rotor_efficiency`` (each rotor's efficiency over the next step: 1, or less for the
rotor of a fault once it has happened, ``quad_env.tasks.ActuatorModel.fault_loss``)."""

NOISE_CHUNK = 128
"""White sensor noise is drawn per env in chunks of this many control steps (same draws for any batch size)."""


DEFAULT_MAX_TORQUE = 2.0
"""The torque limit (N m per axis) of an env that sets none, and of a controller that is told none."""

DEFAULT_PHYSICS_DT = 1e-3
"""The physics step (s) of an env that sets none: RKMK4 substeps of 1 ms (a suite's too, unless it declares one)."""

MAX_TORQUE = 100.0
"""Largest torque limit (N m per axis) an env accepts: far above any quadrotor's (the default is 2 N m)."""

EXTERNAL_TORQUE_BOUND = 2 * MAX_TORQUE
"""Bound (N m) on each component of the privileged external torque in the observation."""

MAX_REWARD_WEIGHT = 1e6
"""Largest reward weight accepted."""


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the reward terms (see the env docstring for the formula)."""

    tracking: float = 50.0  # per unit of the error function e (eq 69)
    rate: float = 0.01  # per (rad/s)^2 of |Omega - Omega_d|^2
    effort: float = 0.01  # per unit of |action|^2 (normalized action)
    termination: float = 100.0  # once, on the step that terminates

    @classmethod
    def from_mapping(cls, weights: Mapping[str, Any]) -> RewardWeights:
        """Weights from a mapping of some of the names (the others keep their defaults); unknown names raise."""
        names = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(weights) - set(names))
        if unknown:
            raise ValueError(f"unknown reward weight {unknown[0]!r}; valid: {', '.join(names)}")
        return cls(**weights)

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):  # (the order of quad_env.sim.layout.REWARD_WEIGHTS)
            weight = real(f"reward_weights.{field.name}", getattr(self, field.name), 0.0, MAX_REWARD_WEIGHT)
            object.__setattr__(self, field.name, weight)


def as_action(action: Any, shape: tuple[int, ...]) -> np.ndarray:
    """``action`` as the C-contiguous float64 array of ``shape`` that the control step takes; a ValueError for
    another shape or a complex action (its imaginary part would be dropped). Non-finite entries are the control
    step's to refuse."""
    if action.dtype.kind == "c" if isinstance(action, np.ndarray) else np.iscomplexobj(action):  # (an array: cheap)
        raise ValueError(f"action must be real, got complex values {np.asarray(action).ravel()[:3]}")
    action = np.ascontiguousarray(action, dtype=np.float64)
    if action.shape != shape:
        raise ValueError(f"action must have shape {shape}, got {action.shape}")
    return action


def _make_step_info():
    """``step_info``, written from the layouts as one dict display (``{"reward_tracking": out[0], ...}``): the single
    env builds an info on every step, and a display costs a fraction of a loop over the names."""
    entries = [f"{name!r}: out[{row}]" for name, row in STEP_OUT._asdict().items() if name != "reward"]
    entries += [f"{name!r}: torques[{row}]" for name, row in TORQUES._asdict().items()]
    entries.append(f"'actuator_saturated': flags[{FLAGS.actuator_saturated}]")
    namespace: dict[str, Any] = {}
    exec(f"def step_info(out, torques, flags):\n    return {{{', '.join(entries)}}}\n", namespace)  # noqa: S102
    return namespace["step_info"]


step_info = _make_step_info()
step_info.__doc__ = """step_info(out, torques, flags) -> dict: the info of a step, named as the rows of its results
(``STEP_OUT`` but the total reward, ``TORQUES``, and ``FLAGS.actuator_saturated``): arrays over the batch, or one
env's values."""


def latency_steps(latency_ms: Any, physics_dt: float) -> np.ndarray:
    """A latency in ms (``quad_env.tasks.Task.latency``, scalar or per env) as physics steps of ``physics_dt`` s:
    the nearest whole number (exact at the default 1 ms step)."""
    return np.rint(np.asarray(latency_ms, dtype=np.float64) * 1e-3 / physics_dt)


def _queue_slots(task: Task, physics_dt: float) -> int:
    """Slots of the latency queue for ``task``: one more than its largest latency in physics steps (each physics
    step writes its command in before it takes out the one of ``latency`` steps before), none without latency."""
    steps = int(latency_steps(task.max_latency, physics_dt))
    return steps + 1 if steps > 0 else 0


_OUT_ROWS, _TORQUE_ROWS, _FLAG_ROWS = len(STEP_OUT), len(TORQUES), len(FLAGS)


def check_options(
    *,
    physics_dt: Any,
    control_dt: Any,
    max_torque: Any,
    max_rate: Any,
    max_error_angle: Any,
    reward_weights: Any,
    privileged: Any,
    max_episode_steps: Any,
) -> dict[str, Any]:
    """:class:`TrackingCore`'s keyword arguments validated: a ``ValueError`` naming the option and its range, else
    the values it uses (``max_torque`` per axis, ``reward_weights`` a :class:`RewardWeights`) and ``n_substeps``.
    Builds nothing: a suite checks its env options with it (``check_options(**{**default_options(), **env})``)."""
    physics_dt = real("physics_dt", physics_dt, 1e-5, 1e-2, "s")
    control_dt = real("control_dt", control_dt, physics_dt, 1.0, "s")
    n_sub = round(control_dt / physics_dt)
    if abs(n_sub * physics_dt - control_dt) > 1e-9 * control_dt:
        raise ValueError(f"control_dt must be a whole multiple (>= 1) of physics_dt = {physics_dt} s, got {control_dt}")
    per_axis = list(np.ravel(np.asarray(max_torque, dtype=object))) if np.ndim(max_torque) else [max_torque] * 3
    if len(per_axis) != 3:
        raise ValueError(f"max_torque must be one number or three (N m per axis), got {max_torque!r}")
    torque = np.array([real(f"max_torque[{k}]", t, 1e-6, MAX_TORQUE, "N m") for k, t in enumerate(per_axis)])
    max_rate = real("max_rate", max_rate, 1e-3, 1e4, "rad/s")
    if max_error_angle is not None:
        max_error_angle = real("max_error_angle", max_error_angle, 1e-6, np.pi, "rad (or None)")
    if max_episode_steps is not None and (
        isinstance(max_episode_steps, bool) or not isinstance(max_episode_steps, int | np.integer)
        or max_episode_steps < 1
    ):  # fmt: skip
        raise ValueError(f"max_episode_steps must be an integer >= 1 or None, got {max_episode_steps!r}")
    if isinstance(reward_weights, Mapping):
        reward_weights = RewardWeights.from_mapping(reward_weights)
    if not isinstance(reward_weights, RewardWeights | None):
        raise ValueError(f"reward_weights must be a RewardWeights or a mapping, got {type(reward_weights).__name__}")
    return {
        "physics_dt": physics_dt,
        "control_dt": control_dt,
        "n_substeps": n_sub,
        "max_torque": torque,
        "max_rate": max_rate,
        "max_error_angle": max_error_angle,
        "reward_weights": reward_weights if reward_weights is not None else RewardWeights(),
        "privileged": flag("privileged", privileged),
        "max_episode_steps": max_episode_steps,
    }


def default_options() -> dict[str, Any]:
    """:class:`TrackingCore`'s keyword arguments and their defaults (from its signature)."""
    params = inspect.signature(TrackingCore.__init__).parameters.values()
    return {p.name: p.default for p in params if p.kind is inspect.Parameter.KEYWORD_ONLY}


def check_task(task: Task, max_error_angle: float | None) -> None:
    """A ``ValueError`` if ``task``'s initial errors reach ``max_error_angle`` (rad; None: no such termination)."""
    if max_error_angle is not None and task.initial.angle[1] >= max_error_angle:
        raise ValueError(
            f"task {task.name!r}: initial.angle up to {task.initial.angle[1]:.3g} rad reaches max_error_angle "
            f"= {max_error_angle:.3g} rad; lower it or raise max_error_angle"
        )


class TrackingCore:
    """N attitude-tracking episodes advanced in lockstep. Arrays are float64; observations float32."""

    def __init__(
        self,
        num_envs: int,
        task: Task,
        *,
        physics_dt: float = DEFAULT_PHYSICS_DT,
        control_dt: float = 1e-2,
        max_torque: float | tuple[float, float, float] = DEFAULT_MAX_TORQUE,
        max_rate: float = 30.0,
        max_error_angle: float | None = np.pi / 2,
        reward_weights: RewardWeights | None = None,
        privileged: bool = False,
        max_episode_steps: int | None = None,
    ) -> None:
        if not (isinstance(num_envs, int | np.integer) and num_envs >= 1):
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        o = check_options(
            physics_dt=physics_dt, control_dt=control_dt, max_torque=max_torque, max_rate=max_rate,
            max_error_angle=max_error_angle, reward_weights=reward_weights, privileged=privileged,
            max_episode_steps=max_episode_steps,
        )  # fmt: skip
        self.num_envs = int(num_envs)
        self.physics_dt, self.control_dt, self.n_substeps = o["physics_dt"], o["control_dt"], o["n_substeps"]
        self.max_torque = o["max_torque"]
        self.max_rate = o["max_rate"]
        self.max_error_angle = max_error_angle = o["max_error_angle"]
        self._max_error_angle = np.inf if max_error_angle is None else max_error_angle
        self.reward_weights = o["reward_weights"]
        self.privileged = o["privileged"]
        self.max_episode_steps = o["max_episode_steps"]
        self.obs_dim = max(f.stop for f in OBS) if self.privileged else OBS.J.start
        self.obs_low, self.obs_high = self._obs_bounds()
        self._weights = np.array([getattr(self.reward_weights, name) for name in layout.REWARD_WEIGHTS._fields])
        self.set_task(task)

        n = self.num_envs
        self.rngs = [np.random.default_rng() for _ in range(n)]
        self._state = np.zeros(layout.size(STATE) * n)  # the fields of STATE, as attributes (_make_views)
        self._counters = np.zeros((len(COUNTERS), n), dtype=np.int64)
        self._make_views()
        self.R[:] = np.eye(3)
        self.J_static[:] = inertia.J0
        self.env_index[:] = np.arange(n)
        self.payload_centre = np.zeros((n, 3))
        self.noise_rngs: list[np.random.Generator | None] = [None] * n
        self.noise_chunk = np.zeros((n, NOISE_CHUNK, 6))
        self.noise_pos = np.zeros(n, dtype=np.int64)
        self.command_queue = np.zeros((_queue_slots(self.task, self.physics_dt), n, 3))
        self.queue_head = 0
        self.has_liquid = np.zeros(n, dtype=np.bool_)
        self._event_time = np.full((len(EVENTS), n), np.inf)  # as drawn at the reset (the state's may be cleared)
        self._obs = np.zeros((n, self.obs_dim), dtype=np.float32)
        out, _, flags = self._results()
        self._scratch = (np.zeros((n, 3)), out, flags)  # what an observation without scores leaves as it was
        out, torques, flags = self._results()  # a first run (empty numba cache) compiles on two cores
        args = (self._scratch[0], torques, self._obs, out, flags, 0, max_episode_steps or 0, False)
        step.prepare_first_step((*args, *self._fixed_step_args()), self._lean)

    def _results(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """New arrays for a step's results: ``out`` (STEP_OUT rows), ``torques`` (TORQUES), ``flags`` (FLAGS)."""
        n = self.num_envs
        return np.empty((_OUT_ROWS, n)), np.empty((_TORQUE_ROWS, n, 3)), np.empty((_FLAG_ROWS, n), dtype=np.bool_)

    def _make_views(self) -> None:
        """The attributes ``R``, ``Omega``, ... (the fields of ``STATE``) and ``steps``, ``env_index``,
        ``ref_terms`` (the rows of ``COUNTERS``): views of the two buffers the control step takes."""
        self.__dict__.update(layout.views(self._state, self.num_envs, STATE))
        self.__dict__.update(zip(COUNTERS._fields, self._counters, strict=True))

    def __getstate__(self) -> dict:
        # (a pickled view would come back as a copy, no longer part of its buffer)
        names = set(STATE._fields) | set(COUNTERS._fields) | {"_step_args", "_step_kernel"}
        return {k: v for k, v in self.__dict__.items() if k not in names}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._make_views()
        self._step_args = None  # (rebuilt from the new object's arrays)

    # -- configuration -------------------------------------------------------------------------------------------

    def set_task(self, task: Task) -> None:
        """Use ``task`` for every episode sampled from now on; the nominal inertia follows the task."""
        check_task(task, self.max_error_angle)
        if hasattr(self, "command_queue") and self.command_queue.shape[0] != _queue_slots(task, self.physics_dt):
            self.command_queue = np.zeros((_queue_slots(task, self.physics_dt), self.num_envs, 3))
            self.queue_head = 0
        self.task = task
        self.nominal_inertia = task.nominal_inertia
        # Switches read on every step, resolved once here.
        self._noise_on, self._actuator_on = task.noise.enabled, task.actuator.enabled
        self._disturbance_on, self._impulse_duration = task.disturbance.enabled, task.disturbance.impulse_duration
        act = task.actuator
        actuator = {
            "thrust": act.mass * GRAVITY,
            "thrust_coeff": act.thrust_coeff,
            "arm": act.arm,
            "drag_ratio": act.drag_ratio,
            "speed_sq_low": act.speed_range[0] ** 2,
            "speed_sq_high": act.speed_range[1] ** 2,
            "yaw_decay": np.exp(-2 * np.pi * act.yaw_cutoff * self.physics_dt) if act.yaw_cutoff > 0 else 0.0,
        }
        params = {
            "max_torque": self.max_torque,
            "actuator": [actuator[name] for name in layout.ACTUATOR._fields],
            "weights": self._weights,
            "obs_low": [],
        }
        self._params = np.concatenate([*(np.asarray(params[name], np.float64) for name in PARAMS._fields),
                                       self.obs_low, self.obs_high])  # fmt: skip
        self._config = StepConfig(
            n_sub=self.n_substeps,
            h=self.physics_dt,
            actuator_on=bool(self._actuator_on),
            disturbance_on=bool(self._disturbance_on),
            payload_change_on=task.payload.change != "none",
            payload_release=task.payload.change == "drop",
            impulse_duration=float(self._impulse_duration),
            noise_on=bool(self._noise_on),
            privileged=self.privileged,
            max_rate=self.max_rate,
            max_error_angle=self._max_error_angle,
        )
        self._lean = step.is_lean(self._config, _queue_slots(task, self.physics_dt))
        self._step_args: tuple | None = None  # rebuilt on the next step (arrays are assigned only here and in init)

    def _obs_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        high = np.empty(self.obs_dim, dtype=np.float32)
        bounds = {
            "zeta": ZETA_BOUND,
            "Omega": self.max_rate,
            "zeta_d": ZETA_BOUND,
            "Omega_d": self.max_rate,
            "Omega_d_dot": OMEGA_D_DOT_BOUND,
            "J": J_BOUND,
            "J_dot": J_DOT_BOUND,
            "disturbance": EXTERNAL_TORQUE_BOUND,
            "rotor_efficiency": 1.0,
        }
        for name, f in OBS._asdict().items():
            if f.stop <= self.obs_dim:
                high[f.start : f.stop] = bounds[name]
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
        # a run of envs (one env, or all) as a slice: assigning to a slice costs a fraction of an index array
        first, last = int(idx[0]), int(idx[-1])
        run = last - first + 1 == idx.size and (idx.size == 1 or bool(np.all(idx[1:] > idx[:-1])))
        sel = slice(first, last + 1) if run else idx
        ref = episodes.reference
        k = ref.amplitude.shape[-1]  # sine terms: a property of the task
        self.J_static[sel] = episodes.J_static
        self.liquid[sel] = episodes.liquid
        start = self.liquid[sel, layout.LIQUID.start]  # a slosh starts on a control step's start (see PayloadDist)
        self.liquid[sel, layout.LIQUID.start] = np.ceil(start / self.control_dt - 1e-9) * self.control_dt + 0.0
        self.payload_centre[sel] = episodes.payload_centre
        self.ref_offset[sel] = ref.offset
        for arr, name in ((self.ref_amplitude, "amplitude"), (self.ref_omega, "omega"), (self.ref_phase, "phase")):
            padded = np.zeros((idx.size, 3, MAX_TERMS))
            padded[:, :, :k] = getattr(ref, name)
            arr[sel] = padded
        self.R[sel] = episodes.R0
        self.Omega[sel] = episodes.Omega0
        self.time[sel] = 0.0
        self.steps[sel] = 0
        self.disturbance[sel] = episodes.disturbance
        self.sensor_bias[sel] = episodes.sensor_bias
        self.noise_std[sel] = episodes.noise_std
        self.latency[sel] = latency_steps(episodes.latency, self.physics_dt)
        self.lag_decay[sel] = np.exp(-self.physics_dt / episodes.lag)
        for i, seed in zip(idx, episodes.noise_seed, strict=True):
            self.noise_rngs[i] = None if seed is None else np.random.default_rng(seed)
        self.noise_pos[sel] = NOISE_CHUNK  # the chunk is drawn on first use
        self.rotor_speed[sel] = self.task.actuator.hover_speed
        self.yaw_torque[sel] = 0.0
        self.fault_time[sel], self.rotor_efficiency[sel] = episodes.fault_time, episodes.rotor_efficiency
        self.payload_time[sel], self.J_after[sel] = episodes.payload_time, episodes.J_after
        self.command_queue[:, sel] = 0.0
        self.ref_terms[sel] = k
        self.has_liquid[sel] = self.liquid[sel, layout.LIQUID.mass] > 0
        for k, event in enumerate(EVENTS):
            self._event_time[k, sel] = event.time(self)[sel]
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

    def event_times(self) -> dict[str, np.ndarray]:
        """When this episode's in-episode events happen (s; inf: not in this episode), ``(N,)`` each, by the keys
        of :data:`quad_env.events.EVENT_KEYS` (``gust_time``, ``rotor_fault_time``, ``payload_time``,
        ``slosh_time``; 0 for a slosh from the start): the times drawn at the reset, the same all episode long."""
        return {event.key: self._event_time[k].copy() for k, event in enumerate(EVENTS)}

    @property
    def last_observation(self) -> np.ndarray:
        """The observation ``(N, obs_dim)`` of the last step or reset, not copied: each step and reset makes a new
        array, and an array once handed out never changes."""
        return self._obs

    def _evaluate(self, idx: np.ndarray) -> None:
        """Fill the observations of the envs ``idx`` (no scores: the control step computes those)."""
        step.observe(idx, self._state, self._counters, self._params, self._config, self._obs, self._lean,
                     self._scratch)  # fmt: skip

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
        out, torques, flags = self.step_results(as_action(action, (self.num_envs, 3)))
        return (
            self._obs,
            out[STEP_OUT.reward],
            flags[FLAGS.terminated],
            flags[FLAGS.truncated],
            step_info(out, torques, flags),
        )

    def step_results(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`step` of an action already float64, C-contiguous and of shape ``(N, 3)``, without the info dict
        (the single env's fast path): new arrays ``out`` (rows ``quad_env.sim.layout.STEP_OUT``), ``torques``
        (``TORQUES``, ``(3, N, 3)``) and ``flags`` (``FLAGS``); the observation is :attr:`last_observation`."""
        n = self.num_envs
        if self._noise_on:  # the noise of the step's observation, drawn first: only if the step will happen
            if not np.all(np.isfinite(action)):
                self._raise_non_finite(action)
            self._draw_noise(self.env_index)
            self._take_noise(self.env_index)
        out, torques, flags = self._results()
        obs = np.empty((n, self.obs_dim), np.float32)  # new: earlier observations handed out stay as they were
        if self._step_args is None:  # the arguments that stay the same objects from step to step
            self._step_args = self._fixed_step_args()
            self._step_kernel = None
        args = (action, torques, obs, out, flags, self.queue_head, self.max_episode_steps or 0, False, *self._step_args)
        if self._step_kernel is None:  # every argument keeps its type until the task changes (set_task)
            self._step_kernel = step.control_step_kernel(args, self._lean)
        status = self._step_kernel(*args)
        if status == 0:
            self._raise_non_finite(action)
        if status == 2:  # a step left the series' range (|Omega| h large): its blocks take the closed forms
            advance_exact(self._state, self._params, self.has_liquid, self.command_queue, self.queue_head, self._config,
                          torques, flags)  # fmt: skip
            self._step_kernel(*args[:7], True, *args[8:])
        self._obs = obs
        slots = self.command_queue.shape[0]
        if slots:
            self.queue_head = (self.queue_head + self.n_substeps) % slots
        return out, torques, flags

    def _fixed_step_args(self) -> tuple:
        """The control step's (``quad_env.sim.step``) last arguments: the same objects from step to step."""
        return self._state, self._counters, self._params, self.has_liquid, self.command_queue, self._config

    @staticmethod
    def _raise_non_finite(action: np.ndarray) -> None:
        bad = np.argwhere(~np.isfinite(action))[0]
        raise ValueError(f"action must be finite; env {bad[0]}, axis {bad[1]} is {action[tuple(bad)]}")
