"""Critic-only features: :class:`CriticFeatures` appends privileged entries (rotor speeds, efficiencies,
disturbance, event flags, episode phase) after the actor's inputs, and optionally moves the privileged inertia
entries there; :data:`CRITIC_FEATURES` declares them, :data:`CRITIC_LAYOUT` and :data:`CRITIC_DIM` follow."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv, VectorWrapper
from gymnasium.vector.utils import batch_space

from quad_env.core import PRIVILEGED_LAYOUT
from quad_env.events import EVENT_KEYS, EVENTS
from quad_env.wrappers import tracking_error_bounds, tracking_errors
from train.task_mix import cores_of
from train.vector import autoreset_mode, reset_mask

__all__ = [
    "CRITIC_DIM",
    "CRITIC_FEATURES",
    "CRITIC_LAYOUT",
    "DISTURBANCE_BOUND",
    "EVENT_HORIZON",
    "TWIN_DIM",
    "TWIN_FEATURES",
    "CriticFeatures",
]

CRITIC_FEATURES: list[tuple[str, int]] = [
    ("rotor_speed", 4),  # rad/s / the task's hover speed (1 without the rotor model)
    ("rotor_efficiency", 4),  # the efficiencies in effect now: 1 before the episode's fault_time
    ("disturbance_torque", 3),  # the last step's mean external torque / max_torque (0 after a reset)
    ("event_flags", len(EVENTS)),  # each of quad_env.events.EVENTS has happened (0 or 1), in their order
    ("time_since_event", 1),  # s since the latest of those events, clipped to [0, 2] (2: none yet)
    ("elapsed", 1),  # steps / max_episode_steps (0 without a time limit)
]
"""The critic-only features :class:`CriticFeatures` appends, in order, as ``(name, size)``."""

TWIN_FEATURES: list[tuple[str, int]] = [
    ("twin_error", 6),  # the base twin's tracking errors minus the env's (train.shadow.BaseShadow; with a twin)
]
"""The features :class:`CriticFeatures` appends after :data:`CRITIC_FEATURES` when it is given a twin."""

TWIN_DIM = sum(size for _, size in TWIN_FEATURES)
"""Entries of :data:`TWIN_FEATURES`."""

CRITIC_LAYOUT: dict[str, slice] = {}
_start = 0
for _name, _size in CRITIC_FEATURES:
    CRITIC_LAYOUT[_name] = slice(_start, _start + _size)
    _start += _size
CRITIC_DIM = _start
"""Entries of the features (the sum of the sizes in :data:`CRITIC_FEATURES`)."""
del _start, _name, _size

EVENT_HORIZON = 2.0
"""s: ``time_since_event`` is clipped to ``[0, EVENT_HORIZON]``, and is that before any event."""

DISTURBANCE_BOUND = 10.0
"""``disturbance_torque`` (in units of ``max_torque``) is clipped to ``[-DISTURBANCE_BOUND, DISTURBANCE_BOUND]``."""


class _Rows:
    """One TrackingCore, or several as consecutive blocks of rows (a task mix), as :class:`CriticFeatures` reads
    them: the state of all rows, each row's constants, and what the blocks share."""

    def __init__(self, cores: Sequence[Any]):
        self.cores = list(cores)
        first = self.cores[0]
        for name in ("obs_dim", "privileged", "control_dt"):
            values = {getattr(core, name) for core in self.cores}
            if len(values) > 1:
                raise ValueError(f"core: the cores must share {name}, got {sorted(values)}")
        self.obs_dim, self.privileged, self.control_dt = first.obs_dim, first.privileged, first.control_dt

        def per_row(value: Any, width: int | None = None) -> np.ndarray:
            tail = (width,) if width else ()
            return np.concatenate(
                [np.broadcast_to(np.asarray(value(c), np.float64), (c.num_envs, *tail)) for c in self.cores]
            )

        self.hover_speed = per_row(lambda c: c.task.actuator.hover_speed)[:, None]  # (N, 1) rad/s
        self.speed_high = max(c.task.actuator.speed_range[1] / c.task.actuator.hover_speed for c in self.cores)
        self.max_torque = per_row(lambda c: c.max_torque, 3)  # (N, 3) N m
        self.episode_steps = per_row(lambda c: c.max_episode_steps or 0)  # (N,), 0: no time limit

    def capture(self, disturbance: np.ndarray) -> dict[str, np.ndarray]:
        """The state that the features read, copied (one record per step), with ``disturbance`` (N, 3)."""
        parts = [_capture(core) for core in self.cores]
        record = parts[0] if len(parts) == 1 else {key: np.concatenate([p[key] for p in parts]) for key in parts[0]}
        record["disturbance_torque"] = disturbance
        return record


def _capture(core: Any) -> dict[str, np.ndarray]:
    events = core.event_times()
    return {
        "time": core.time.copy(),
        "steps": core.steps.copy(),
        "rotor_speed": core.rotor_speed.copy(),
        "fault_time": core.fault_time.copy(),
        "rotor_efficiency": core.rotor_efficiency.copy(),
        "events": np.stack([events[key] for key in EVENT_KEYS], axis=1),
    }


class CriticFeatures(VectorWrapper):
    """Privileged, critic-only entries appended to the observation, from the core's public state.

    :param env: a vector env over a native quad_env env or a task mix of them (normally the residual wrapper),
        either autoreset mode.
    :param core: the env's :class:`quad_env.core.TrackingCore`, or a sequence of cores, one per consecutive block
        of rows (in row order; their ``num_envs`` sum to the env's), which must share ``obs_dim``, ``privileged``
        and ``control_dt`` (default: ``env.unwrapped.core``, or a task mix's ``env.unwrapped.cores``). Each row's
        features use its own core's constants (hover speed, ``max_torque``, ``max_episode_steps``).
    :param move_privileged: move the privileged entries of the raw observation (``privileged=True``:
        ``quad_env.core.PRIVILEGED_LAYOUT``, the true ``J`` and ``dJ/dt``) from their place to the critic-only
        block, so that the actor's inputs are a prefix of the observation.
    :param twin: the :class:`train.shadow.BaseShadow` under this wrapper, if any: then :data:`TWIN_FEATURES`
        follow the others. With a paired reward, the return is the policy's error against the twin's, so the
        state of the twin is as much the value's input as the env's own.

    Observation: ``[actor inputs (actor_dim) | moved privileged entries (privileged_dim) | features (critic_dim)]``
    where the actor's inputs are the env's observation without the moved entries (the raw observation and the
    wrapper's extensions, in order), and the features are :data:`CRITIC_FEATURES` (float32, within the bounds of
    the observation space):

    * ``rotor_speed``: ``core.rotor_speed / hover_speed`` of the task (the speed that carries the vehicle: 1 at
      hover, and always 1 without the rotor model); bounds ``[0, speed_range[1] / hover_speed]`` (the largest over
      the cores);
    * ``rotor_efficiency``: ``core.rotor_efficiency`` from ``core.fault_time`` on, 1 before; ``[0, 1]``;
    * ``disturbance_torque``: ``info["disturbance_torque"] / max_torque`` of the last step, 0 in an episode's first
      observation; clipped to ``[-DISTURBANCE_BOUND, DISTURBANCE_BOUND]``;
    * ``event_flags``: ``time >= <event>_time`` for each of :data:`quad_env.events.EVENTS` in their order (a gust,
      a rotor fault, a payload change, a slosh: never without a liquid), from ``core.event_times()``;
    * ``time_since_event``: ``time`` minus the latest of those event times that has passed, clipped to ``[0, 2]``
      s; 2 before any;
    * ``elapsed``: ``core.steps / core.max_episode_steps`` (0 without a time limit); ``[0, 1]``;
    * with ``twin``, ``twin_error``: ``quad_env.wrappers.tracking_errors`` of the twin's observation minus those of
      the env's (``zeta - zeta_d``, ``Omega - Omega_d``), within the bounds of a difference of two such errors; 0 in
      an episode's first observation (the twin starts where the env does) and where the twin is masked out
      (``BaseShadow.valid``).

    SAME_STEP final observations (``info["final_obs"]``) are extended with the features of the finished episode's
    last state. The inner env has already reset those envs when the step returns, so they are built from the step's
    info (``final_info``: ``time``, ``disturbance_torque``), the wrapper's record of the previous step (the
    episode's event times, fault and efficiencies, which stay fixed within an episode, and its step count plus one)
    and -- the one approximation -- the rotor speeds at the start of the last step, one control step old (the
    final speeds are overwritten by the reset and are not in the info).
    """

    def __init__(self, env: VectorEnv, core: Any = None, move_privileged: bool = False, twin: Any = None):
        super().__init__(env)
        cores = cores_of(env) if core is None else list(core) if isinstance(core, Sequence) else [core]
        if not cores or sum(c.num_envs for c in cores) != self.num_envs:
            raise ValueError(f"core: the cores' num_envs must sum to the env's {self.num_envs}, got "
                             f"{[c.num_envs for c in cores]}")  # fmt: skip
        self.core = cores[0] if len(cores) == 1 else cores
        self._rows = rows = _Rows(cores)
        space = env.single_observation_space
        if not isinstance(space, spaces.Box) or len(space.shape) != 1 or space.shape[0] < rows.obs_dim:
            raise ValueError(f"env must have a 1-d Box observation starting with the raw one, got {space}")
        if not isinstance(move_privileged, bool):
            raise ValueError(f"move_privileged must be True or False, got {move_privileged!r}")
        if move_privileged and not rows.privileged:
            raise ValueError("move_privileged=True needs an env built with privileged=True")
        self._same_step = autoreset_mode(env) == AutoresetMode.SAME_STEP
        dim = space.shape[0]
        moved = (
            np.concatenate([np.arange(s.start, s.stop) for s in PRIVILEGED_LAYOUT.values()])
            if move_privileged
            else np.zeros(0, dtype=np.int64)
        )
        kept = np.setdiff1d(np.arange(dim), moved)
        self.move_privileged = move_privileged
        self.actor_dim = int(kept.size)
        self.privileged_dim = int(moved.size)
        if twin is not None and not hasattr(twin, "stepped_observation"):
            raise ValueError(f"twin must be the train.shadow.BaseShadow under this wrapper, got {type(twin).__name__}")
        self.twin = twin
        self.critic_dim = CRITIC_DIM + (TWIN_DIM if twin is not None else 0)
        self._order = np.concatenate([kept, moved]).astype(np.int64)
        low = np.zeros(CRITIC_DIM, np.float32)
        high = np.ones(CRITIC_DIM, np.float32)
        high[CRITIC_LAYOUT["rotor_speed"]] = max(1.0, rows.speed_high)
        low[CRITIC_LAYOUT["disturbance_torque"]] = -DISTURBANCE_BOUND
        high[CRITIC_LAYOUT["disturbance_torque"]] = DISTURBANCE_BOUND
        high[CRITIC_LAYOUT["time_since_event"]] = EVENT_HORIZON
        if twin is not None:  # a difference of two errors lies within +-(high - low) of one
            err_low, err_high = tracking_error_bounds(spaces.Box(space.low[: rows.obs_dim], space.high[: rows.obs_dim]))
            span = (err_high - err_low).astype(np.float32)
            low, high = np.concatenate([low, -span]), np.concatenate([high, span])
        self.feature_low, self.feature_high = low, high
        self.single_observation_space = spaces.Box(
            np.concatenate([space.low[self._order], low]).astype(np.float32),
            np.concatenate([space.high[self._order], high]).astype(np.float32),
            dtype=np.float32,
        )
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self._record: dict[str, np.ndarray] | None = None

    # -- features ------------------------------------------------------------------------------------------------

    def features(
        self, record: Mapping[str, np.ndarray], rows: np.ndarray | None = None, twin_error: np.ndarray | None = None
    ) -> np.ndarray:
        """The features ``(n, critic_dim)`` float32 of a record of the cores' state (see the class docstring), for
        every env or, with ``rows`` (indices), for those envs (the record then holds their rows only); with a twin,
        ``twin_error`` ``(n, 6)`` is its ``twin_error`` (:meth:`twin_error`)."""
        const = self._rows
        hover, max_torque, limit = const.hover_speed, const.max_torque, const.episode_steps
        if rows is not None:
            hover, max_torque, limit = hover[rows], max_torque[rows], limit[rows]
        time = record["time"]
        n = time.shape[0]
        out = np.empty((n, CRITIC_DIM), dtype=np.float64)
        out[:, CRITIC_LAYOUT["rotor_speed"]] = record["rotor_speed"] / hover
        faulted = time >= record["fault_time"]
        out[:, CRITIC_LAYOUT["rotor_efficiency"]] = np.where(faulted[:, None], record["rotor_efficiency"], 1.0)
        out[:, CRITIC_LAYOUT["disturbance_torque"]] = record["disturbance_torque"] / max_torque
        events = record["events"]
        happened = time[:, None] >= events
        out[:, CRITIC_LAYOUT["event_flags"]] = happened
        latest = np.max(np.where(happened, events, -np.inf), axis=1)
        since = np.where(np.isfinite(latest), time - latest, EVENT_HORIZON)
        out[:, CRITIC_LAYOUT["time_since_event"]] = since[:, None]
        elapsed = np.divide(record["steps"], limit, out=np.zeros(n), where=limit > 0)
        out[:, CRITIC_LAYOUT["elapsed"]] = elapsed[:, None]
        if self.twin is not None:
            out = np.concatenate([out, twin_error], axis=1)
        return np.clip(out, self.feature_low, self.feature_high).astype(np.float32)

    def twin_error(self, obs: np.ndarray, twin_obs: np.ndarray, paired: np.ndarray) -> np.ndarray:
        """``twin_error`` ``(n, 6)``: the tracking errors of the twin's raw observations ``twin_obs`` minus those of
        the env's ``obs`` (rows beginning with the raw observation), 0 where ``paired`` is False."""
        d = self._rows.obs_dim
        diff = tracking_errors(twin_obs[:, :d]) - tracking_errors(obs[:, :d])
        return np.where(paired[:, None], diff, 0.0)

    def _extend(self, obs: np.ndarray, feats: np.ndarray) -> np.ndarray:
        return np.concatenate([np.asarray(obs, dtype=np.float32)[:, self._order], feats], axis=1)

    # -- gymnasium API -------------------------------------------------------------------------------------------

    def reset(self, *, seed: Any = None, options: dict[str, Any] | None = None):
        mask = reset_mask(options, self.num_envs)
        obs, info = self.env.reset(seed=seed, options=options)
        dist = np.zeros((self.num_envs, 3))
        if self._record is not None:
            dist[~mask] = self._record["disturbance_torque"][~mask]
        self._record = self._rows.capture(dist)
        twin = None
        if self.twin is not None:  # (the twin's observation after its resets: its episodes' first ones)
            twin = self.twin_error(obs, self.twin.twin_observation, self.twin.valid & ~mask)
        return self._extend(obs, self.features(self._record, twin_error=twin)), info

    def step(self, actions: np.ndarray):
        if self._record is None:
            raise RuntimeError("CriticFeatures: call reset() before step()")
        obs, reward, terminated, truncated, info = self.env.step(actions)
        done = np.asarray(terminated, dtype=bool) | np.asarray(truncated, dtype=bool)
        n = self.num_envs
        valid = np.asarray(info.get("_disturbance_torque", np.ones(n, dtype=bool)), dtype=bool)
        if self._same_step:
            valid = valid & ~done  # a new episode's first observation
        dist = np.where(valid[:, None], np.asarray(info.get("disturbance_torque", np.zeros((n, 3)))), 0.0)
        previous, self._record = self._record, self._rows.capture(dist)
        twin_obs = twin = None
        if self.twin is not None:  # (after the step, before its queued resets: an ended episode's last observation)
            twin_obs = self.twin.stepped_observation
            twin = self.twin_error(obs, twin_obs, self.twin.valid & ~done)
        ext = self._extend(obs, self.features(self._record, twin_error=twin))
        final_mask = np.asarray(info.get("_final_obs", np.zeros(n, dtype=bool)), dtype=bool)
        if "final_obs" in info and final_mask.any():
            info = dict(info)
            info["final_obs"] = self._final_obs(info, previous, final_mask, twin_obs)
        return ext, reward, terminated, truncated, info

    def _final_obs(
        self, info: Mapping[str, Any], previous: Mapping[str, np.ndarray], mask: np.ndarray, twin_obs: Any
    ) -> np.ndarray:
        """``info["final_obs"]`` with each masked row extended by the finished episode's last features (with a
        twin, ``twin_obs`` holds the twin's last observations of those episodes)."""
        idx = np.flatnonzero(mask)
        final_info = info.get("final_info", {})

        def last(key: str, default: np.ndarray) -> np.ndarray:
            source = final_info if key in final_info else info
            return np.asarray(source[key])[idx] if key in source else default

        record = {key: value[idx] for key, value in previous.items()}
        record["steps"] = record["steps"] + 1
        record["time"] = last("time", record["time"] + self._rows.control_dt)
        record["disturbance_torque"] = last("disturbance_torque", np.zeros((idx.size, 3)))
        rows = np.stack([np.asarray(info["final_obs"][i], dtype=np.float32) for i in idx])
        twin = None if twin_obs is None else self.twin_error(rows, twin_obs[idx], self.twin.valid[idx])
        extended = self._extend(rows, self.features(record, idx, twin_error=twin))
        out = np.full(self.num_envs, None, dtype=object)
        for j, i in enumerate(idx):
            out[i] = extended[j]
        return out
