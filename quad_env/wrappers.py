"""Residual actions on top of any base controller, with optional memory in the observation.

:class:`ResidualActionWrapper` turns a :class:`quad_env.vector_env.QuadSO3TrackVectorEnv` into the env a residual
RL agent sees, and :class:`ResidualWrapper` does the same for a single env (``gymnasium.make(id)``, e.g. as
rl-zoo3's ``env_wrapper``); both run one :class:`ResidualTransform`. The agent outputs a *residual* ``r`` in
``[-1, 1]^3`` and the env applies

    ``action = clip(base(obs) + scale * clip(r, -1, 1), -1, 1)``

where ``base`` is any callable ``base(obs (N, d)) -> normalized action (N, 3)`` on the raw observation (for example
a ``baselines`` controller; this module imports neither ``baselines`` nor ``train``: the base is passed in, or
named by a ``"module:attr"`` string that :func:`make_base` imports when the wrapper is built). A stateful base may
come with a ``reset_envs(mask (N,) bool)`` hook, called with the envs whose episode starts.

Observation of the wrapped env (float32), the raw observation followed by the optional extensions:

| entries      | what                                                                   | bounds                |
|--------------|------------------------------------------------------------------------|-----------------------|
| ``0 .. d-1`` | the raw observation (``quad_env.core.OBS_LAYOUT``)                     | the env's             |
| next 3       | ``include_base_action``: the base action for this observation         | [-1, 1]               |
| next ``6 H`` | ``history = H``: ``zeta - zeta_d`` (3, rad), ``Omega - Omega_d`` (3,   | differences of the    |
|              | rad/s) of the observations 1, 2, ..., H steps ago; zero before the     | env's bounds          |
|              | episode's start                                                        |                       |

The history is a fixed-length memory (a frame stack of the tracking errors) for feed-forward policies; a recurrent
policy (RecurrentPPO) needs none. The current error is not repeated: it is in the raw observation.

Autoreset. Both modes of the native vector env are handled; the base action and the history of the next step
always come from the observation the step returns:

* ``NEXT_STEP``: on the step after an episode ended the env returns the new episode's first observation; that
  env's state (history, base hook) starts afresh then.
* ``SAME_STEP``: the returned observation of a finished env is already the next episode's, so its state starts
  afresh in the same step; ``info["final_obs"]`` is extended too (its history is the finished episode's; its base
  action is ``base(final_obs)`` for a stateless base, and for a stateful one, which must not be called twice on a
  step, the base action applied on the episode's last step).

``reset(options={"reset_mask": mask})`` starts episodes in the masked envs only (history cleared, base hook
called for them); the base action of every env is recomputed from its current observation.

:class:`ResidualTransform` is that bookkeeping on its own, acting on raw observations, so a trained residual policy
can run on the unwrapped env (e.g. in :func:`quad_env.evaluation.rollout`) with exactly the training-time inputs.
"""

from __future__ import annotations

import importlib
import re
from collections.abc import Callable, Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv, VectorWrapper
from gymnasium.vector.utils import batch_space

from quad_env.core import OBS_LAYOUT

__all__ = [
    "BasePolicy",
    "ResidualActionWrapper",
    "ResidualTransform",
    "ResidualWrapper",
    "base_reset_hook",
    "make_base",
    "resolve_name",
]

BasePolicy = Callable[[np.ndarray], np.ndarray]
"""``base(obs (N, d)) -> normalized action (N, 3)`` in [-1, 1]."""

_ERR = 6  # entries per history step: zeta - zeta_d (3), Omega - Omega_d (3)


def resolve_name(spec: str) -> Any:
    """Import ``"module:attr"`` (``attr`` may be dotted), as Gymnasium resolves entry points."""
    if not isinstance(spec, str) or not re.fullmatch(r"[A-Za-z_][\w.]*:[A-Za-z_][\w.]*", spec):
        raise ValueError(f"expected 'module:attr', got {spec!r}")
    module_name, attr = spec.split(":")
    try:
        obj: Any = importlib.import_module(module_name)
    except ImportError as exc:
        raise ValueError(f"cannot import module {module_name!r}: {exc}") from None
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ValueError(f"module {module_name!r} has no attribute {attr!r}")
        obj = getattr(obj, part)
    return obj


def make_base(base: Any, env: Any, base_kwargs: Mapping[str, Any] | None = None) -> BasePolicy | None:
    """The base policy for ``env``: ``base`` is ``None`` (zero base action), a ``"module:attr"`` string (imported
    with :func:`resolve_name`) or an object. A class (a ``baselines`` controller), or any other non-callable object
    with ``from_env``, is built ``base.from_env(env, **base_kwargs)`` (the env's nominal inertia, torque limit and
    control step); a callable (e.g. a controller already built) is the base policy itself,
    ``base(obs (N, d)) -> (N, 3)``, and takes no ``base_kwargs``."""
    kwargs = dict(base_kwargs or {})
    if isinstance(base, str):
        base = resolve_name(base)
    builder = getattr(base, "from_env", None)
    if isinstance(base, type) or (callable(builder) and not callable(base)):
        if not callable(builder):
            raise TypeError(f"base class {base.__qualname__} has no from_env(env, **kwargs)")
        return builder(env, **kwargs)
    if kwargs:
        raise ValueError(f"base_kwargs {sorted(kwargs)} need a base class with from_env(env, **kwargs), got {base!r}")
    if base is not None and not callable(base):
        raise TypeError(f"base must be a class with from_env or a callable obs (N, d) -> (N, 3), got {base!r}")
    return base


def base_reset_hook(base: Any) -> Callable[[np.ndarray], None] | None:
    """The ``reset_envs(mask)`` hook of a base with a ``reset_envs`` method (None otherwise): on a new batch size
    it calls ``base.reset(len(mask))`` when the base has one (allocating the state of every env), else
    ``base.reset_envs(mask)``."""
    if not callable(getattr(base, "reset_envs", None)):
        return None

    def hook(mask: np.ndarray) -> None:
        if hasattr(base, "reset") and getattr(base, "num_envs", len(mask)) != len(mask):
            base.reset(len(mask))
        else:
            base.reset_envs(mask)

    return hook


class ResidualTransform:
    """Per-env state of a residual policy on raw observations: base actions, history, action combination.

    :param base: ``base(obs (N, d)) -> (N, 3)`` normalized actions; ``None`` means a zero base action.
    :param scale: residual scale (> 0): ``action = clip(base + scale * clip(residual, -1, 1), -1, 1)``.
    :param include_base_action: append the base action to the observation.
    :param history: number of past error vectors appended (0: none; see the module docstring).
    :param reset_envs: hook ``reset_envs(mask (N,) bool)`` called when episodes start (stateful bases).
    :param stateful: whether ``base`` keeps state (default: a ``reset_envs`` hook was given). A stateful base is
        called exactly once per step; a stateless one is also called on the final observations (SAME_STEP).
    """

    def __init__(
        self,
        base: BasePolicy | None = None,
        scale: float = 1.0,
        include_base_action: bool = False,
        history: int = 0,
        reset_envs: Callable[[np.ndarray], None] | None = None,
        stateful: bool | None = None,
    ):
        scale = float(scale)
        if not (np.isfinite(scale) and scale > 0):
            raise ValueError(f"scale must be finite and > 0, got {scale}")
        if isinstance(history, bool) or not isinstance(history, int | np.integer) or history < 0:
            raise ValueError(f"history must be an int >= 0, got {history!r}")
        self.base = base
        self.scale = scale
        self.include_base_action = bool(include_base_action)
        self.history = int(history)
        self.reset_hook = reset_envs
        self.stateful = reset_envs is not None if stateful is None else bool(stateful)
        self.num_envs = 0
        self.base_action = np.zeros((0, 3))  # (N, 3) base action for the current observation
        self._hist = np.zeros((0, self.history, _ERR), dtype=np.float32)  # (N, H, 6), most recent first
        self._err = np.zeros((0, _ERR), dtype=np.float32)  # (N, 6), error of the current observation

    @property
    def extra_dim(self) -> int:
        """Number of entries appended to the raw observation."""
        return 3 * self.include_base_action + _ERR * self.history

    def observation_space(self, raw: spaces.Box) -> spaces.Box:
        """The single observation space of the extended observation, given the raw one."""
        low, high = [np.asarray(raw.low, np.float32)], [np.asarray(raw.high, np.float32)]
        if self.include_base_action:
            low.append(-np.ones(3, np.float32))
            high.append(np.ones(3, np.float32))
        if self.history:
            z, zd, w, wd = (OBS_LAYOUT[k] for k in ("zeta", "zeta_d", "Omega", "Omega_d"))
            err_low = np.concatenate([raw.low[z] - raw.high[zd], raw.low[w] - raw.high[wd]])
            err_high = np.concatenate([raw.high[z] - raw.low[zd], raw.high[w] - raw.low[wd]])
            low.append(np.tile(err_low, self.history).astype(np.float32))
            high.append(np.tile(err_high, self.history).astype(np.float32))
        return spaces.Box(np.concatenate(low), np.concatenate(high), dtype=np.float32)

    # -- episode bookkeeping -------------------------------------------------------------------------------------

    def start(self, obs: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
        """Episodes start in the envs ``mask`` (all if None or if the batch size changed); returns the extended
        observation of every env. ``obs`` is the current raw observation of all envs."""
        obs = _batch(obs)
        n = obs.shape[0]
        if n != self.num_envs:
            self.num_envs = n
            self._hist = np.zeros((n, self.history, _ERR), dtype=np.float32)
            self._err = np.zeros((n, _ERR), dtype=np.float32)
            self.base_action = np.zeros((n, 3))
            mask = None
        mask = np.ones(n, dtype=bool) if mask is None else np.asarray(mask, dtype=bool).reshape(n)
        self._new_episodes(mask)
        return self._observe(obs)

    def advance(
        self, obs: np.ndarray, new_episode: np.ndarray | None = None, final_obs: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """The next raw observation ``obs`` of every env; rows ``new_episode`` are first observations of new
        episodes. Returns the extended observation and, if ``final_obs`` (``(N, d)``, meaningful in the rows
        ``new_episode``) is given, the extended final observations (same rows)."""
        obs = _batch(obs)
        if obs.shape[0] != self.num_envs:
            return self.start(obs), None
        new = np.zeros(self.num_envs, dtype=bool) if new_episode is None else np.asarray(new_episode, bool)
        if self.history:
            self._hist = np.roll(self._hist, 1, axis=1)
            self._hist[:, 0] = self._err
        final_ext = None
        if final_obs is not None and new.any():
            final_obs = _batch(final_obs)
            if self.stateful:
                base_final = self.base_action  # the action applied on the last step (see the module docstring)
            else:
                rows = obs.copy()
                rows[new] = final_obs[new]
                base_final = self._base(rows)
            final_ext = self._extend(final_obs, base_final, self._hist)
        self._new_episodes(new)
        return self._observe(obs), final_ext

    def combine(self, residual: np.ndarray) -> np.ndarray:
        """The env action ``clip(base + scale * clip(residual, -1, 1), -1, 1)`` (float64, ``(N, 3)``)."""
        residual = np.asarray(residual, dtype=np.float64).reshape(self.base_action.shape)
        return np.clip(self.base_action + self.scale * np.clip(residual, -1.0, 1.0), -1.0, 1.0)

    # -- internals -----------------------------------------------------------------------------------------------

    def _new_episodes(self, mask: np.ndarray) -> None:
        if not mask.any():
            return
        if self.reset_hook is not None:
            self.reset_hook(mask.copy())
        self._hist[mask] = 0.0

    def _base(self, obs: np.ndarray) -> np.ndarray:
        if self.base is None:
            return np.zeros((obs.shape[0], 3))
        action = np.asarray(self.base(obs), dtype=np.float64)
        if action.shape != (obs.shape[0], 3):
            raise ValueError(f"base policy must return shape ({obs.shape[0]}, 3), got {action.shape}")
        return action

    def _observe(self, obs: np.ndarray) -> np.ndarray:
        self.base_action = self._base(obs)
        if self.history:
            self._err = _errors(obs)
        return self._extend(obs, self.base_action, self._hist)

    def _extend(self, obs: np.ndarray, base_action: np.ndarray, hist: np.ndarray) -> np.ndarray:
        parts = [np.asarray(obs, dtype=np.float32)]
        if self.include_base_action:
            parts.append(base_action.astype(np.float32))
        if self.history:
            parts.append(hist.reshape(hist.shape[0], -1))
        return np.concatenate(parts, axis=1) if len(parts) > 1 else parts[0].copy()


def _batch(obs: np.ndarray) -> np.ndarray:
    obs = np.asarray(obs)
    if obs.ndim != 2:
        raise ValueError(f"observations must have shape (N, obs_dim), got {obs.shape}")
    return obs


def _errors(obs: np.ndarray) -> np.ndarray:
    """``[zeta - zeta_d, Omega - Omega_d]`` per env, ``(N, 6)`` float32."""
    o = np.asarray(obs, dtype=np.float32)
    return np.concatenate(
        [
            o[:, OBS_LAYOUT["zeta"]] - o[:, OBS_LAYOUT["zeta_d"]],
            o[:, OBS_LAYOUT["Omega"]] - o[:, OBS_LAYOUT["Omega_d"]],
        ],
        axis=1,
    )


class ResidualActionWrapper(VectorWrapper):
    """Residual actions over a native quad_env vector env (see the module docstring).

    :param env: a :class:`quad_env.vector_env.QuadSO3TrackVectorEnv` (either autoreset mode).
    :param base: ``base(obs (N, d)) -> normalized action (N, 3)``; ``None``: zero (the residual is the action).
    :param scale: residual scale (> 0).
    :param include_base_action: append the base action to the observation (bounds [-1, 1]).
    :param history: number of past ``(zeta - zeta_d, Omega - Omega_d)`` vectors appended (0: none).
    :param reset_envs: optional hook ``reset_envs(mask)`` of a stateful base, called on episode starts.
    :param stateful: see :class:`ResidualTransform`.

    The action space is ``Box(-1, 1, (3,))`` (the residual). ``last_action`` holds the env action applied on the
    last step and ``transform.base_action`` the base action for the current observation.
    """

    def __init__(
        self,
        env: VectorEnv,
        base: BasePolicy | None = None,
        scale: float = 0.2,
        include_base_action: bool = False,
        history: int = 0,
        reset_envs: Callable[[np.ndarray], None] | None = None,
        stateful: bool | None = None,
    ):
        super().__init__(env)
        mode = env.metadata.get("autoreset_mode", AutoresetMode.NEXT_STEP)
        self._mode = AutoresetMode(mode) if isinstance(mode, str) else mode
        if self._mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise ValueError(f"ResidualActionWrapper supports NEXT_STEP and SAME_STEP autoreset, got {mode!r}")
        if not isinstance(env.single_observation_space, spaces.Box):
            raise TypeError("ResidualActionWrapper needs a Box observation space")
        self.transform = ResidualTransform(base, scale, include_base_action, history, reset_envs, stateful)
        self.single_observation_space = self.transform.observation_space(env.single_observation_space)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.single_action_space = spaces.Box(-1.0, 1.0, (3,), np.float32)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self.last_action: np.ndarray | None = None

    def reset(self, *, seed: Any = None, options: dict[str, Any] | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        mask = (options or {}).get("reset_mask")
        if mask is not None:
            mask = np.asarray(mask, dtype=bool)
            self._autoreset[mask] = False
        else:
            self._autoreset[:] = False
        return self.transform.start(obs, mask), info

    def step(self, actions: np.ndarray):
        if self.transform.num_envs != self.num_envs:
            raise RuntimeError("ResidualActionWrapper: call reset() before step()")
        action = self.transform.combine(actions)
        self.last_action = action
        obs, reward, terminated, truncated, info = self.env.step(action)
        done = np.asarray(terminated, dtype=bool) | np.asarray(truncated, dtype=bool)
        if self._mode == AutoresetMode.NEXT_STEP:
            new, self._autoreset = self._autoreset, done
            ext, _ = self.transform.advance(obs, new)
            return ext, reward, terminated, truncated, info
        final_obs = None
        if done.any() and "final_obs" in info:
            final_obs = np.array(obs, dtype=np.float32)
            for i in np.flatnonzero(done):
                final_obs[i] = info["final_obs"][i]
        ext, final_ext = self.transform.advance(obs, done, final_obs)
        if final_ext is not None:
            info = dict(info)
            extended = np.full(self.num_envs, None, dtype=object)
            for i in np.flatnonzero(done):
                extended[i] = final_ext[i]
            info["final_obs"] = extended
        return ext, reward, terminated, truncated, info


class ResidualWrapper(gym.Wrapper):
    """Residual actions over a single quad_env env: :class:`ResidualActionWrapper` for one env (the same
    :class:`ResidualTransform` with N = 1), e.g. rl-zoo3's ``env_wrapper``.

    :param env: a quad_env env (``gymnasium.make(id)``, possibly wrapped).
    :param base: the base controller: ``None`` (zero), a ``"module:attr"`` string, a class with
        ``from_env(env, **base_kwargs)`` (built for ``env``) or a base policy ``base(obs (N, d)) -> (N, 3)``; see
        :func:`make_base`.
    :param base_kwargs: keyword arguments of ``from_env``.
    :param scale: residual scale (> 0).
    :param include_base_action: append the base action to the observation.
    :param history: number of past ``(zeta - zeta_d, Omega - Omega_d)`` vectors appended (0: none).

    Episodes start at :meth:`reset` (the history is cleared and a stateful base re-initialized). The action space
    is ``Box(-1, 1, (3,))`` (the residual); ``last_action`` holds the env action applied on the last step and
    ``transform.base_action[0]`` the base action for the current observation.
    """

    def __init__(
        self,
        env: gym.Env,
        base: Any = None,
        base_kwargs: Mapping[str, Any] | None = None,
        scale: float = 0.2,
        include_base_action: bool = False,
        history: int = 0,
    ):
        super().__init__(env)
        if not isinstance(env.observation_space, spaces.Box) or len(env.observation_space.shape) != 1:
            raise TypeError(f"ResidualWrapper needs a 1-d Box observation space, got {env.observation_space}")
        policy = make_base(base, env, base_kwargs)
        self.base = policy
        self.transform = ResidualTransform(policy, scale, include_base_action, history, base_reset_hook(policy))
        self.observation_space = self.transform.observation_space(env.observation_space)
        self.action_space = spaces.Box(-1.0, 1.0, (3,), np.float32)
        self.last_action: np.ndarray | None = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        return self.transform.start(np.asarray(obs)[None])[0], info

    def step(self, action: np.ndarray):
        if self.transform.num_envs != 1:
            raise RuntimeError("ResidualWrapper: call reset() before step()")
        self.last_action = self.transform.combine(np.asarray(action).reshape(1, 3))[0]
        obs, reward, terminated, truncated, info = self.env.step(self.last_action)
        ext, _ = self.transform.advance(np.asarray(obs)[None])
        return ext[0], reward, terminated, truncated, info
