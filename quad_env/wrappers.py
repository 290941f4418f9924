"""Residual actions on top of any base controller, with optional memory in the observation.

:class:`ResidualActionWrapper` turns a :class:`quad_env.vector_env.QuadSO3TrackVectorEnv` into the env a residual
RL agent sees, and :class:`ResidualWrapper` does the same for a single env (``gymnasium.make(id)``, e.g. as
rl-zoo3's ``env_wrapper``); both run one :class:`ResidualTransform`. The base is any callable
``base(obs (N, d)) -> normalized action (N, 3)`` on the raw observation (for example a ``baselines`` controller;
this module imports neither ``baselines`` nor ``train``: the base is passed in, or named by a ``"module:attr"``
string that :func:`make_base` imports when the wrapper is built). A stateful base may come with a
``reset_envs(mask (N,) bool)`` hook, called with the envs whose episode starts. The residual's options (``scale``,
``include_base_action``, ``history``, ``history_actions``, ``include_base_state``, ``mode``, ``gain_range``,
``inertia_range``, ``observer_range``, ``torque_scale``) are
keyword arguments of all three, validated by :class:`quad_env.residual.ResidualOptions`, which declares their
defaults and ranges (a bad or unknown one is a ``ValueError`` naming it). Two kinds of residual (``mode``):

=================  ==============  =====================================================================
``mode``           action space    env action for the policy's output ``r``
=================  ==============  =====================================================================
``"torque"``       ``[-1, 1]^3``   ``clip(base(obs) + scale * clip(r, -1, 1), -1, 1)`` (the default)
``"structured"``   ``[-1, 1]^9``   ``base.structured(obs, gain_scale, inertia_scale)``, with ``r = clip(r, -1, 1)``,
                   (up to 16)      ``gain_scale = exp(ln(gain_range) r[:, :6])``,
                                   ``inertia_scale = exp(ln(inertia_range) r[:, 6:9])``; with
                                   ``observer_range > 1`` also ``observer_scale =
                                   exp(ln(observer_range) r[:, 9:13])`` (the base's observer bandwidth and
                                   bound); with ``torque_scale > 0`` plus ``torque_scale * r[:, -3:]``, clipped
                                   to [-1, 1] (``quad_env.residual.ResidualOptions.structured_layout``)
=================  ==============  =====================================================================

Structured mode: the policy tunes the base's law instead of adding torque. ``gain_scale`` (in ``[1 / gain_range,
gain_range]``) multiplies per axis the rows of the base's attitude gain (entries 0-2) and rate gain (3-5), so it
acts on the error feedback only and changes nothing at zero tracking error; ``inertia_scale`` (in
``[1 / inertia_range, inertia_range]``) changes the base's inertia model
``J0 -> S J0 S``, ``S = diag(sqrt(inertia_scale))``, in its model terms (feedforward, gyroscopic) and gains
(``baselines.base.Controller.structured``). ``r = 0`` gives the base's own action bit for bit. The base must say it
supports this (``supports_structured = True``, a ``structured(obs, gain_scale, inertia_scale)`` method: the PD
compensator and the geometric controller of ``baselines``), else TypeError; ``scale`` is unused. The base is
called in :meth:`ResidualTransform.combine` (once per step, with the multipliers), not on observing, so
``include_base_action`` (the base's action for the observation at unit multipliers) needs a stateless base, which
may be called twice on a step: with a stateful one (say with integral action) it is refused with a ValueError, as
the extra call would advance its state.

Observation of the wrapped env (float32), the raw observation followed by the optional extensions:

| entries      | what                                                                   | bounds                |
|--------------|------------------------------------------------------------------------|-----------------------|
| ``0 .. d-1`` | the raw observation (``quad_env.core.OBS_LAYOUT``)                     | the env's             |
| next 3       | ``include_base_action``: the base action for this observation (unit    | [-1, 1]               |
|              | multipliers in structured mode)                                        |                       |
| next ``6 H`` | ``history = H``: ``zeta - zeta_d`` (3, rad), ``Omega - Omega_d`` (3,   | differences of the    |
|              | rad/s) of the observations 1, 2, ..., H steps ago; zero before the     | env's bounds; [-1, 1] |
|              | episode's start. With ``history_actions`` each step has 9 entries: the | for the actions       |
|              | env action applied after that observation follows its errors           |                       |
| next ``k``   | ``include_base_state``: the base's own state that its next step starts | [-1, 1]               |
|              | from, each entry over its bound (``base.state_features()``, ``k =      |                       |
|              | base.state_dim``: e.g. a disturbance observer's estimate); zero at the |                       |
|              | episode's start                                                        |                       |

The history is a fixed-length memory (a frame stack of the tracking errors) for feed-forward policies; a recurrent
policy (RecurrentPPO) needs none. The current error is not repeated: it is in the raw observation. The base's state
is the memory the base keeps anyway (``baselines.base.Controller.state_features``: its integral action and
disturbance observer); a final observation's is the finished episode's last.

Autoreset. Both modes of the native vector env are handled; the base action and the history of the next step
always come from the observation the step returns:

* ``NEXT_STEP``: on the step after an episode ended the env returns the new episode's first observation; that
  env's state (history, base hook) starts afresh then.
* ``SAME_STEP``: the returned observation of a finished env is already the next episode's, so its state starts
  afresh in the same step; ``info["final_obs"]`` is extended too (its history is the finished episode's; its base
  action is ``base(final_obs)`` for a stateless base, and for a stateful one, which must not be called twice on a
  step, the base action applied on the episode's last step). In structured mode the base is not called on final
  observations unless ``include_base_action`` asks for their (stateless) base action.

``reset(options={"reset_mask": mask})`` starts episodes in the masked envs only (history cleared, base hook
called for them); the base action of every env is recomputed from its current observation.

:class:`ResidualTransform` is that bookkeeping on its own, acting on raw observations, so a trained residual policy
can run on the unwrapped env (e.g. in :func:`quad_env.evaluation.rollout`) with exactly the training-time inputs.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv, VectorWrapper
from gymnasium.vector.utils import batch_space

from quad_env.core import OBS_LAYOUT
from quad_env.residual import ResidualOptions
from quad_env.schema import build_from_env, resolve_target

__all__ = [
    "BasePolicy",
    "ResidualActionWrapper",
    "ResidualTransform",
    "ResidualWrapper",
    "base_reset_hook",
    "make_base",
    "tracking_error_bounds",
    "tracking_errors",
]

BasePolicy = Callable[[np.ndarray], np.ndarray]
"""``base(obs (N, d)) -> normalized action (N, 3)`` in [-1, 1]."""

_ERR = 6  # entries per history step: zeta - zeta_d (3), Omega - Omega_d (3)


def make_base(base: Any, env: Any, base_kwargs: Mapping[str, Any] | None = None) -> BasePolicy | None:
    """The base policy for ``env``: ``base`` is ``None`` (zero base action), a ``"module:attr"`` string (imported
    with :func:`quad_env.schema.resolve_target`) or an object. A class (a ``baselines`` controller), or any other
    non-callable object with ``from_env``, is built ``base.from_env(env, **base_kwargs)`` (the env's nominal
    inertia, torque limit and control step); a callable (e.g. a controller already built) is the base policy itself,
    ``base(obs (N, d)) -> (N, 3)``, and takes no ``base_kwargs``."""
    kwargs = dict(base_kwargs or {})
    if isinstance(base, str):
        base = resolve_target(base)
    builder = getattr(base, "from_env", None)
    if isinstance(base, type) or (callable(builder) and not callable(base)):
        if not callable(builder):
            raise TypeError(f"base class {base.__qualname__} has no from_env(env, **kwargs)")
        return build_from_env(base, env, kwargs)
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
    :param reset_envs: hook ``reset_envs(mask (N,) bool)`` called when episodes start (stateful bases).
    :param stateful: whether ``base`` keeps state (default: in structured mode the base's own ``stateful``
        attribute if it has one, e.g. ``baselines.base.Controller.stateful``; else whether a ``reset_envs`` hook was
        given). A stateful base is called exactly once per step; a stateless one is
        also called on the final observations (SAME_STEP).
    :param options: the residual's options (:class:`quad_env.residual.ResidualOptions`): ``scale`` (torque mode:
        ``action = clip(base + scale * clip(residual, -1, 1), -1, 1)``), ``include_base_action`` (append the base
        action to the observation), ``history`` (the number of past error vectors appended), ``mode``
        (``"torque"`` or ``"structured"``, module docstring; the residual has :attr:`action_dim` entries),
        ``gain_range`` and ``inertia_range`` (structured mode: the multipliers lie in ``[1 / range, range]``),
        ``include_base_state`` (append the base's state, ``base.state_features()``, ``base.state_dim`` entries in
        [-1, 1]; ValueError for a base without any). :attr:`options` holds them, validated.

    In torque mode :attr:`base_action` is the base action for the current observation. In structured mode it is
    that action at unit multipliers when ``include_base_action`` is set, else NaN (not computed: the base runs in
    :meth:`combine`), and :attr:`gain_scale`, :attr:`inertia_scale` hold the multipliers of the last
    :meth:`combine`.
    """

    def __init__(
        self,
        base: BasePolicy | None = None,
        *,
        reset_envs: Callable[[np.ndarray], None] | None = None,
        stateful: bool | None = None,
        **options: Any,
    ):
        self.options = opts = ResidualOptions.of(options)
        self.base, self.mode, self.scale, self.history = base, opts.mode, opts.scale, opts.history
        self.include_base_action = opts.include_base_action
        self.gain_range, self.inertia_range = opts.gain_range, opts.inertia_range
        self.reset_hook = reset_envs
        self.stateful = reset_envs is not None if stateful is None else bool(stateful)
        if self.mode == "structured":
            if (
                base is None
                or not getattr(base, "supports_structured", False)
                or not callable(getattr(base, "structured", None))
            ):
                raise TypeError(
                    "mode='structured' needs a base with supports_structured = True and a method structured(obs, "
                    f"gain_scale, inertia_scale) (baselines' PDCompensator, ScheduledPD, GeometricLee), got {base!r}"
                )
            if stateful is None:
                self.stateful = bool(getattr(base, "stateful", self.stateful))  # a controller knows
            if self.include_base_action and self.stateful:
                raise ValueError(
                    "include_base_action=True with mode='structured' needs a stateless base: the base runs in "
                    "combine() with the multipliers, and the base action at unit multipliers would be a second call "
                    "on the same step, advancing the state of a stateful base (integral action, observer, filter)"
                )
        self.state_dim = 0
        if opts.include_base_state:
            self.state_dim = int(getattr(base, "state_dim", 0))
            if self.state_dim < 1 or not callable(getattr(base, "state_features", None)):
                raise ValueError(
                    "include_base_state=True needs a base with state features (state_dim >= 1 and state_features(), "
                    f"e.g. baselines' controllers with integral action or a disturbance observer), got {base!r}"
                )
        self.layout = opts.structured_layout() if self.mode == "structured" else {}
        if "observer_scale" in self.layout and not getattr(base, "has_observer", False):
            raise ValueError(
                f"observer_range={opts.observer_range} needs a base with a disturbance observer (has_observer, "
                f"e.g. baselines' PDCompensator with observer_bandwidth > 0), got {base!r}"
            )
        self._log_gain, self._log_inertia = np.log(self.gain_range), np.log(self.inertia_range)
        self._log_observer = np.log(opts.observer_range)
        self._entry = _ERR + 3 * opts.history_actions  # entries per history step
        self.num_envs = 0
        self.base_action = np.zeros((0, 3))  # (N, 3) base action for the current observation
        self.gain_scale = np.ones((0, 6))  # structured mode: the multipliers of the last combine()
        self.inertia_scale = np.ones((0, 3))
        self.observer_scale: np.ndarray | None = None  # (N, 4) with observer_range > 1, after combine()
        self._obs: np.ndarray | None = None  # structured mode: the current raw observation
        self._hist = np.zeros((0, self.history, self._entry), dtype=np.float32)  # (N, H, e), most recent first
        self._err = np.zeros((0, _ERR), dtype=np.float32)  # (N, 6), error of the current observation
        self._action = np.zeros((0, 3), dtype=np.float32)  # (N, 3), the env action of the last combine()

    @property
    def action_dim(self) -> int:
        """Entries of the policy's output (the residual): 3 in torque mode; in structured mode 9 (and 4 with the
        observer's multipliers, 3 with the added torque: :meth:`quad_env.residual.ResidualOptions.action_dim`)."""
        return self.options.action_dim

    @property
    def extra_dim(self) -> int:
        """Number of entries appended to the raw observation."""
        return 3 * self.include_base_action + self._entry * self.history + self.state_dim

    def observation_space(self, raw: spaces.Box) -> spaces.Box:
        """The single observation space of the extended observation, given the raw one."""
        low, high = [np.asarray(raw.low, np.float32)], [np.asarray(raw.high, np.float32)]
        if self.include_base_action:
            low.append(-np.ones(3, np.float32))
            high.append(np.ones(3, np.float32))
        if self.history:
            err_low, err_high = tracking_error_bounds(raw)
            if self.options.history_actions:  # the applied action after each error: normalized, in [-1, 1]
                err_low, err_high = np.append(err_low, -np.ones(3)), np.append(err_high, np.ones(3))
            low.append(np.tile(err_low, self.history).astype(np.float32))
            high.append(np.tile(err_high, self.history).astype(np.float32))
        if self.state_dim:
            low.append(-np.ones(self.state_dim, np.float32))
            high.append(np.ones(self.state_dim, np.float32))
        return spaces.Box(np.concatenate(low), np.concatenate(high), dtype=np.float32)

    # -- episode bookkeeping -------------------------------------------------------------------------------------

    def start(self, obs: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
        """Episodes start in the envs ``mask`` (all if None or if the batch size changed); returns the extended
        observation of every env. ``obs`` is the current raw observation of all envs."""
        obs = _batch(obs)
        n = obs.shape[0]
        if n != self.num_envs:
            self.num_envs = n
            self._hist = np.zeros((n, self.history, self._entry), dtype=np.float32)
            self._err = np.zeros((n, _ERR), dtype=np.float32)
            self._action = np.zeros((n, 3), dtype=np.float32)
            self.base_action = np.zeros((n, 3))
            self.gain_scale, self.inertia_scale = np.ones((n, 6)), np.ones((n, 3))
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
            self._hist[:, 0, :_ERR] = self._err
            if self.options.history_actions:
                self._hist[:, 0, _ERR:] = self._action
        final_ext = None
        if final_obs is not None and new.any():
            final_obs = _batch(final_obs)
            if self.stateful or not self._observes_base:
                base_final = self.base_action  # the action applied on the last step (see the module docstring)
            else:
                rows = obs.copy()
                rows[new] = final_obs[new]
                base_final = self._base(rows)
            final_ext = self._extend(final_obs, base_final, self._hist)
        self._new_episodes(new)
        return self._observe(obs), final_ext

    def combine(self, residual: np.ndarray) -> np.ndarray:
        """The env action (float64, ``(N, 3)``) for the policy's output ``residual`` ``(N, action_dim)``: torque mode
        ``clip(base + scale * clip(residual, -1, 1), -1, 1)``; structured mode the base's structured action for the
        current observation with the multipliers of ``residual`` (module docstring), one base step."""
        if self.mode == "torque":
            residual = np.asarray(residual, dtype=np.float64).reshape(self.base_action.shape)
            action = np.clip(self.base_action + self.scale * np.clip(residual, -1.0, 1.0), -1.0, 1.0)
            self._action = action.astype(np.float32)
            return action
        if self._obs is None or self._obs.shape[0] != self.num_envs:
            raise RuntimeError("ResidualTransform: call start() before combine()")
        self.gain_scale, self.inertia_scale = self.multipliers(residual)
        r = self._clipped(residual)
        extra = {}
        if "observer_scale" in self.layout:
            self.observer_scale = np.exp(self._log_observer * r[:, self.layout["observer_scale"]])
            extra["observer_scale"] = self.observer_scale
        action = np.asarray(
            self.base.structured(self._obs, self.gain_scale, self.inertia_scale, **extra), dtype=np.float64
        )
        if action.shape != (self.num_envs, 3):
            raise ValueError(f"base.structured must return shape ({self.num_envs}, 3), got {action.shape}")
        if "torque" in self.layout:
            action = action + self.options.torque_scale * r[:, self.layout["torque"]]
        action = np.clip(action, -1.0, 1.0)
        self._action = action.astype(np.float32)
        return action

    def multipliers(self, residual: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Structured mode: ``(gain_scale (N, 6), inertia_scale (N, 3))`` for ``residual`` ``(N, action_dim)``,
        ``exp(ln(gain_range) r[:, :6])`` and ``exp(ln(inertia_range) r[:, 6:9])`` with ``r = clip(residual, -1, 1)``
        (the observer's multipliers, if any, are ``exp(ln(observer_range) r[:, 9:13])``)."""
        r = self._clipped(residual)
        gains, inertia = r[:, self.layout["gain_scale"]], r[:, self.layout["inertia_scale"]]
        return np.exp(self._log_gain * gains), np.exp(self._log_inertia * inertia)

    def _clipped(self, residual: np.ndarray) -> np.ndarray:
        return np.clip(np.asarray(residual, dtype=np.float64).reshape(self.num_envs, self.action_dim), -1.0, 1.0)

    # -- internals -----------------------------------------------------------------------------------------------

    def _new_episodes(self, mask: np.ndarray) -> None:
        if not mask.any():
            return
        if self.reset_hook is not None:
            self.reset_hook(mask.copy())
        self._hist[mask] = 0.0
        self._action[mask] = 0.0

    def _base(self, obs: np.ndarray) -> np.ndarray:
        if self.base is None:
            return np.zeros((obs.shape[0], 3))
        action = np.asarray(self.base(obs), dtype=np.float64)
        if action.shape != (obs.shape[0], 3):
            raise ValueError(f"base policy must return shape ({obs.shape[0]}, 3), got {action.shape}")
        return action

    @property
    def _observes_base(self) -> bool:
        """Whether the base is called on observing (torque mode; structured mode with ``include_base_action``)."""
        return self.mode == "torque" or self.include_base_action

    def _observe(self, obs: np.ndarray) -> np.ndarray:
        if self._observes_base:
            self.base_action = self._base(obs)
        else:
            self.base_action = np.full((obs.shape[0], 3), np.nan)
        if self.mode == "structured":
            self._obs = np.array(obs)  # the base runs on it in combine()
        if self.history:
            self._err = tracking_errors(obs)
        return self._extend(obs, self.base_action, self._hist)

    def _extend(self, obs: np.ndarray, base_action: np.ndarray, hist: np.ndarray) -> np.ndarray:
        parts = [np.asarray(obs, dtype=np.float32)]
        if self.include_base_action:
            parts.append(base_action.astype(np.float32))
        if self.history:
            parts.append(hist.reshape(hist.shape[0], -1))
        if self.state_dim:
            state = np.asarray(self.base.state_features(), dtype=np.float32)  # type: ignore[union-attr]
            if state.shape != (obs.shape[0], self.state_dim):  # (a base not yet reset for this batch: no state)
                state = np.zeros((obs.shape[0], self.state_dim), np.float32)
            parts.append(state)
        return np.concatenate(parts, axis=1) if len(parts) > 1 else parts[0].copy()


def _batch(obs: np.ndarray) -> np.ndarray:
    obs = np.asarray(obs)
    if obs.ndim != 2:
        raise ValueError(f"observations must have shape (N, obs_dim), got {obs.shape}")
    return obs


def tracking_error_bounds(raw: spaces.Box) -> tuple[np.ndarray, np.ndarray]:
    """The bounds ``(low, high)``, ``(6,)`` each, of :func:`tracking_errors` of observations in the raw space."""
    z, zd, w, wd = (OBS_LAYOUT[k] for k in ("zeta", "zeta_d", "Omega", "Omega_d"))
    low = np.concatenate([raw.low[z] - raw.high[zd], raw.low[w] - raw.high[wd]])
    high = np.concatenate([raw.high[z] - raw.low[zd], raw.high[w] - raw.low[wd]])
    return low, high


def tracking_errors(obs: np.ndarray) -> np.ndarray:
    """``[zeta - zeta_d, Omega - Omega_d]`` per env, ``(N, 6)`` float32, of raw observations ``(N, d)`` (the history's
    entries)."""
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
    :param reset_envs: optional hook ``reset_envs(mask)`` of a stateful base, called on episode starts.
    :param stateful: see :class:`ResidualTransform`.
    :param options: the residual's options (:class:`quad_env.residual.ResidualOptions`; see
        :class:`ResidualTransform` and the module docstring).

    The action space is ``Box(-1, 1, (3,))`` (the residual; ``(9,)`` in structured mode). ``last_action`` holds the
    env action applied on the last step and ``transform.base_action`` the base action for the current observation
    (torque mode).
    """

    def __init__(
        self,
        env: VectorEnv,
        base: BasePolicy | None = None,
        *,
        reset_envs: Callable[[np.ndarray], None] | None = None,
        stateful: bool | None = None,
        **options: Any,
    ):
        super().__init__(env)
        autoreset = env.metadata.get("autoreset_mode", AutoresetMode.NEXT_STEP)
        self._mode = AutoresetMode(autoreset) if isinstance(autoreset, str) else autoreset
        if self._mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise ValueError(f"ResidualActionWrapper supports NEXT_STEP and SAME_STEP autoreset, got {autoreset!r}")
        if not isinstance(env.single_observation_space, spaces.Box):
            raise TypeError("ResidualActionWrapper needs a Box observation space")
        self.transform = ResidualTransform(base, reset_envs=reset_envs, stateful=stateful, **options)
        self.single_observation_space = self.transform.observation_space(env.single_observation_space)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.single_action_space = spaces.Box(-1.0, 1.0, (self.transform.action_dim,), np.float32)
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
    :param options: the residual's options (:class:`quad_env.residual.ResidualOptions`; see
        :class:`ResidualTransform` and the module docstring).

    Episodes start at :meth:`reset` (the history is cleared and a stateful base re-initialized). The action space
    is ``Box(-1, 1, (3,))`` (the residual; ``(9,)`` in structured mode); ``last_action`` holds the env action
    applied on the last step and ``transform.base_action[0]`` the base action for the current observation (torque
    mode).
    """

    def __init__(
        self,
        env: gym.Env,
        base: Any = None,
        base_kwargs: Mapping[str, Any] | None = None,
        **options: Any,
    ):
        super().__init__(env)
        if not isinstance(env.observation_space, spaces.Box) or len(env.observation_space.shape) != 1:
            raise TypeError(f"ResidualWrapper needs a 1-d Box observation space, got {env.observation_space}")
        policy = make_base(base, env, base_kwargs)
        self.base = policy
        self.transform = ResidualTransform(policy, reset_envs=base_reset_hook(policy), **options)
        self.observation_space = self.transform.observation_space(env.observation_space)
        self.action_space = spaces.Box(-1.0, 1.0, (self.transform.action_dim,), np.float32)
        self.last_action: np.ndarray | None = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        return self.transform.start(np.asarray(obs)[None])[0], info

    def step(self, action: np.ndarray):
        if self.transform.num_envs != 1:
            raise RuntimeError("ResidualWrapper: call reset() before step()")
        self.last_action = self.transform.combine(np.asarray(action).reshape(1, self.transform.action_dim))[0]
        obs, reward, terminated, truncated, info = self.env.step(self.last_action)
        ext, _ = self.transform.advance(np.asarray(obs)[None])
        return ext[0], reward, terminated, truncated, info
