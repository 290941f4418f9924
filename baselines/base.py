"""The controller protocol: batched, told only the env's nominal parameters, usable wherever an SB3 model is.

A controller maps a batch of observations ``(N, obs_dim)`` (layout ``quad_env.core.OBS_LAYOUT``) to body torques
``(N, 3)`` in N m (:meth:`Controller.torque`); calling it returns the env's normalized action
``clip(torque / max_torque, -1, 1)``. Controllers with internal state (adaptive estimates, filters) keep one row
per env, allocated by :meth:`Controller.reset` and re-initialized per row by :meth:`Controller.reset_envs`.
:meth:`Controller.predict` has stable-baselines3's signature, so ``evaluate_policy`` and our evaluator treat
controllers and trained models alike.

Options every controller accepts (base-class keywords, forwarded by each subclass):

* ``attitude_filter`` (default None: off): a complementary filter on SO(3) between the sensors and the control law,
  ``{"kind": "complementary", "attitude_cutoff": 10.0, "rate_cutoff": 40.0, "rate_filter": "alpha_beta"}``
  (cutoffs in rad/s; :mod:`baselines.filters`). :meth:`Controller.__call__` (and so :meth:`Controller.predict`)
  passes each raw observation through it and :meth:`Controller.torque` sees the estimates; calling
  :meth:`Controller.torque` directly bypasses it.

Per-env state. Options that keep state (the filter; the integral action and disturbance observer of
:mod:`baselines.integral`, where a controller has them) are registered with :meth:`Controller._add_state`;
:meth:`Controller.reset` and :meth:`Controller.reset_envs` reset them with the controller, and
:attr:`Controller.stateful` tells a caller (a residual wrapper, for one) that the controller must be called exactly
once per step and told of new episodes. Subclasses that override :meth:`Controller.reset_envs` call
``super().reset_envs(mask)``. :meth:`Controller.state_features` gives the integral's and the observer's state over
their bounds, for a policy beside the controller to observe.

Structured control steps. A controller with :attr:`Controller.supports_structured` (the PD compensator, the
geometric controller) also runs a step with per-env, per-axis multipliers on its gains and its inertia model,
:meth:`Controller.structured` (``obs (N, d)``, ``gain_scale (N, 6)``, ``inertia_scale (N, 3)`` -> normalized action
``(N, 3)``; :meth:`Controller.structured_torque` returns the torque, bypassing the filter as :meth:`torque` does):
``gain_scale[:, :3]`` multiplies the rows of the attitude gain, ``gain_scale[:, 3:]`` those of the rate gain, and the
law's inertia ``J0`` becomes ``S J0 S`` with ``S = diag(sqrt(inertia_scale))`` (symmetric positive definite again)
wherever the law uses it. It is one control step like ``__call__`` (same filter, same state, call once per step);
with every multiplier 1 its action equals ``__call__``'s bit for bit. :func:`scaled_inertia` is that ``S J0 S``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from baselines.filters import AttitudeFilter
from quad_env.core import DEFAULT_MAX_TORQUE, OBS_LAYOUT
from quad_env.schema import positive
from quad_env.wrappers import base_reset_hook

__all__ = ["Controller", "ControllerBlocks", "split_obs", "scaled_inertia", "check_multipliers", "nominal_parameters"]


def split_obs(obs: np.ndarray) -> dict[str, np.ndarray]:
    """The named parts of a batch of observations, as float64 arrays ``(N, 3)``."""
    obs = np.asarray(obs, dtype=np.float64)
    return {name: obs[:, sl] for name, sl in OBS_LAYOUT.items()}


def scaled_inertia(J0: np.ndarray, inertia_scale: np.ndarray) -> np.ndarray:
    """``S J0 S`` with ``S = diag(sqrt(inertia_scale))``, ``(N, 3, 3)``: ``J0`` (3, 3) or (N, 3, 3) kg m^2,
    ``inertia_scale`` (N, 3) > 0. Entry ``(i, j)`` is ``sqrt(s_i) J0_ij sqrt(s_j)``: the diagonal is multiplied by
    ``s_i``, symmetry (exactly, in floating point: ``(sqrt(s_i) sqrt(s_j)) J0_ij``) and positive definiteness are
    kept, and ``s = 1`` gives ``J0`` exactly."""
    root = np.sqrt(np.asarray(inertia_scale, dtype=np.float64))
    return (root[:, :, None] * root[:, None, :]) * np.asarray(J0, dtype=np.float64)


def _cores(env: Any) -> tuple[list[Any], list[int] | None]:
    """The env's TrackingCore (one, sizes None) or, for a task mix, its cores and their row counts."""
    unwrapped = env.unwrapped if hasattr(env, "unwrapped") else env
    if hasattr(unwrapped, "core"):
        return [unwrapped.core], None
    if hasattr(unwrapped, "cores") and hasattr(unwrapped, "sizes"):
        return list(unwrapped.cores), [int(n) for n in unwrapped.sizes]
    if hasattr(env, "core"):
        return [env.core], None
    raise ValueError(f"env {env!r} has no TrackingCore 'core' (nor 'cores' and 'sizes' of a task mix)")


def nominal_parameters(env: Any) -> dict[str, Any]:
    """What a controller is told of ``env``: ``{"nominal_inertia", "max_torque", "dt", "privileged"}``.

    ``env`` is a single or vector env, possibly wrapped, whose ``unwrapped`` has a TrackingCore ``core``: its
    ``nominal_inertia`` (3, 3), ``max_torque`` (3,), ``control_dt`` and ``privileged``. Or a task mix, whose
    ``unwrapped`` has ``cores`` (one per consecutive block of rows) and ``sizes`` (the blocks' row counts;
    ``train.envs.TaskMixVectorEnv``): then ``nominal_inertia`` is ``(N, 3, 3)`` and ``max_torque`` ``(N, 3)``, row
    ``i`` its block's, ``dt`` the blocks' common control step (a ValueError if they differ) and ``privileged``
    whether every block has privileged observations."""
    cores, sizes = _cores(env)
    if sizes is None:
        (core,) = cores
        return {"nominal_inertia": core.nominal_inertia, "max_torque": core.max_torque, "dt": core.control_dt,
                "privileged": bool(core.privileged)}  # fmt: skip
    steps = sorted({float(core.control_dt) for core in cores})
    if len(steps) != 1:
        raise ValueError(f"the task mix's blocks have different control steps {steps} s; a controller has one dt")
    return {
        "nominal_inertia": np.concatenate(
            [
                np.broadcast_to(np.asarray(c.nominal_inertia, np.float64), (n, 3, 3))
                for c, n in zip(cores, sizes, strict=True)
            ]
        ),
        "max_torque": np.concatenate(
            [np.broadcast_to(np.asarray(c.max_torque, np.float64), (n, 3)) for c, n in zip(cores, sizes, strict=True)]
        ),
        "dt": steps[0],
        "privileged": all(bool(c.privileged) for c in cores),
    }


def check_multipliers(name: str, value: Any, shape: tuple[int, int]) -> np.ndarray:
    """``value`` as a float64 array of ``shape`` (broadcast from e.g. ``(shape[1],)``), finite and > 0; else a
    ValueError naming ``name``."""
    try:
        out = np.broadcast_to(np.asarray(value, dtype=np.float64), shape)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an array of shape {shape} (or broadcastable to it), got {value!r}") from None
    if not np.all(np.isfinite(out) & (out > 0)):
        raise ValueError(f"{name} must be finite and > 0, got {value!r}")
    return out


class Controller:
    """Base class of the classical controllers. Subclasses implement :meth:`torque`; per-env state is kept in
    objects registered with :meth:`_add_state`, or by overriding :meth:`reset` and :meth:`reset_envs` (which then
    call ``super()``'s).

    Arguments: ``nominal_inertia`` (3, 3) kg m^2, the inertia the controller is told (the env's
    ``nominal_inertia``, never the plant's); ``max_torque`` (N m, scalar or per axis) to normalize torques into
    actions; ``dt`` (s) the control step, for controllers that integrate; ``attitude_filter`` (None or a mapping of
    :class:`baselines.filters.AttitudeFilter` options; the module docstring).

    Per-env nominal parameters. A controller with :attr:`per_env_nominal` also takes one set per env:
    ``nominal_inertia`` ``(N, 3, 3)`` and/or ``max_torque`` ``(N, 3)`` (a batch that mixes tasks, e.g. a training
    env over several suite tasks; :func:`nominal_parameters`). It then serves batches of exactly ``N`` envs
    (:attr:`rows`), row ``i`` with the parameters of row ``i``; every other controller refuses them with a
    ValueError, as does the attitude filter (whose model has one inertia).
    """

    per_env_nominal: bool = False
    """Whether the law accepts per-env nominal parameters (the class docstring); False here."""

    def __init__(
        self,
        nominal_inertia: np.ndarray,
        max_torque: float | np.ndarray = DEFAULT_MAX_TORQUE,
        dt: float = 0.01,
        attitude_filter: Mapping[str, Any] | None = None,
    ):
        J = np.asarray(nominal_inertia, dtype=np.float64)
        torque = np.asarray(max_torque, dtype=np.float64)
        if J.ndim not in (2, 3) or J.shape[-2:] != (3, 3) or not np.all(np.isfinite(J)):
            raise ValueError(f"nominal_inertia must be a finite (3, 3) matrix (or (N, 3, 3)), got shape {J.shape}")
        if not (torque.ndim == 0 or (torque.ndim == 1 and torque.size in (1, 3)) or torque.shape[1:] == (3,)):
            raise ValueError(f"max_torque must be one number, three (per axis) or (N, 3), got shape {torque.shape}")
        rows = {a.shape[0] for a, per_env in ((J, J.ndim == 3), (torque, torque.ndim == 2)) if per_env}
        if len(rows) > 1:
            raise ValueError(f"nominal_inertia and max_torque are for different numbers of envs: {sorted(rows)}")
        self.rows: int | None = rows.pop() if rows else None
        """Envs of the per-env nominal parameters (None: one set for any batch)."""
        if self.rows is not None and not type(self).per_env_nominal:
            raise ValueError(
                f"{type(self).__name__} takes one set of nominal parameters (nominal_inertia (3, 3), max_torque "
                f"per axis), got per-env ones for {self.rows} envs"
            )
        self.J = J
        self.max_torque = np.broadcast_to(torque, (3,) if self.rows is None else (self.rows, 3)).copy()
        if not np.all(self.max_torque > 0):
            raise ValueError(f"max_torque must be > 0 N m per axis, got {max_torque}")
        dt = positive("dt", dt, "s")
        if self.rows is not None and attitude_filter is not None:
            raise ValueError("attitude_filter needs one nominal_inertia (3, 3), got per-env nominal parameters")
        self.dt = dt
        self.num_envs = 0
        self._state_parts: list[Any] = []  # per-env state objects with reset(n) and reset_envs(mask)
        self.attitude_filter = AttitudeFilter.from_options(attitude_filter, self.J, self.dt)
        self._add_state(self.attitude_filter)
        self.measured_obs: np.ndarray | None = None  # with a filter: the raw observation of the current step
        self._multipliers: tuple[np.ndarray, np.ndarray] | None = None  # (gain_scale, inertia_scale) in structured
        self._observer_scale: np.ndarray | None = None  # (N, 4) in a structured step that scales the observer

    @classmethod
    def from_env(cls, env: Any, **kwargs: Any) -> Controller:
        """Build for an env (single, vector, or wrapped): its nominal inertia, torque limit and control step
        (:func:`nominal_parameters`; per env for a task mix, which needs :attr:`per_env_nominal`)."""
        p = nominal_parameters(env)
        return cls(p["nominal_inertia"], max_torque=p["max_torque"], dt=p["dt"], **kwargs)

    # -- state ---------------------------------------------------------------------------------------------------

    def _add_state(self, part: Any) -> None:
        """Register a per-env state object (``reset(n)``, ``reset_envs(mask)``; None: nothing)."""
        if part is not None:
            self._state_parts.append(part)

    @property
    def state_dim(self) -> int:
        """Entries of :meth:`state_features`: 3 for each state object that has features (the integral action's, the
        disturbance observer's), 0 for a controller without them."""
        return 3 * sum(callable(getattr(part, "features", None)) for part in self._state_parts)

    def state_features(self) -> np.ndarray:
        """The law's state that its next step starts from, ``(num_envs, state_dim)`` float32, each entry over its
        bound (in [-1, 1]): the integral action's ``s / integral_bound``, then the disturbance observer's
        ``d_hat / observer_bound`` (:mod:`baselines.integral`); zero at an episode's start. Deployable: it is the
        controller's own memory, what a policy beside it may observe (a residual's ``include_base_state``)."""
        parts = [part.features() for part in self._state_parts if callable(getattr(part, "features", None))]
        if not parts:
            return np.zeros((self.num_envs, 0), np.float32)
        return np.concatenate(parts, axis=1).astype(np.float32)

    @property
    def stateful(self) -> bool:
        """Whether the controller keeps per-env state (an option that keeps state, or a subclass's own
        :meth:`reset_envs`): then call it once per step, on the observations the env returned, and reset it."""
        return bool(self._state_parts) or type(self).reset_envs is not Controller.reset_envs

    def reset(self, num_envs: int) -> None:
        """Allocate state for ``num_envs`` envs and start all of them afresh (with per-env nominal parameters,
        ``num_envs`` must be :attr:`rows`)."""
        if self.rows is not None and int(num_envs) != self.rows:
            raise ValueError(
                f"{type(self).__name__} has nominal parameters for {self.rows} envs, got a batch of {int(num_envs)}"
            )
        self.num_envs = int(num_envs)
        for part in self._state_parts:
            part.reset(self.num_envs)
        self.reset_envs(np.ones(self.num_envs, dtype=bool))

    def reset_envs(self, mask: np.ndarray) -> None:
        """Re-initialize the state of the envs where ``mask`` is True (new episodes): the registered state
        objects' rows. Stateless (no option that keeps state): nothing."""
        if self._state_parts:
            mask = np.asarray(mask, dtype=bool).reshape(-1)
            for part in self._state_parts:
                part.reset_envs(mask)

    # -- control -------------------------------------------------------------------------------------------------

    def torque(self, obs: np.ndarray) -> np.ndarray:
        """Body torque ``(N, 3)`` in N m for observations ``(N, obs_dim)``."""
        raise NotImplementedError

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Normalized action ``(N, 3)`` in [-1, 1] for observations ``(N, obs_dim)``: one control step.

        With ``attitude_filter``, the raw observation (kept as :attr:`measured_obs`) goes through the filter first,
        and the filter is told the torque commanded (``clip(action) * max_torque``, what the env applies)."""
        obs = np.asarray(obs)
        if obs.ndim != 2:
            raise ValueError(f"obs must have shape (N, obs_dim), got {obs.shape}")
        if obs.shape[0] != self.num_envs:
            self.reset(obs.shape[0])
        if self.attitude_filter is None:
            return np.clip(self.torque(obs) / self.max_torque, -1.0, 1.0).astype(np.float32)
        self.measured_obs = obs
        action = np.clip(self.torque(self.attitude_filter.update(obs)) / self.max_torque, -1.0, 1.0)
        action = action.astype(np.float32)
        self.attitude_filter.record(action.astype(np.float64) * self.max_torque)
        return action

    # -- structured steps ----------------------------------------------------------------------------------------

    supports_structured: bool = False
    """Whether the law reads the multipliers of :meth:`structured` (the module docstring); False here."""

    def structured(
        self, obs: np.ndarray, gain_scale: np.ndarray, inertia_scale: np.ndarray, observer_scale: Any = None
    ) -> np.ndarray:
        """Normalized action ``(N, 3)``: one control step of :meth:`__call__` (filter and state included) with the law's
        gains and inertia multiplied per env and axis, ``gain_scale`` ``(N, 6)`` (attitude gain rows, then rate gain
        rows) and ``inertia_scale`` ``(N, 3)`` (``J0 -> S J0 S``, ``S = diag(sqrt(inertia_scale))``), both finite
        and > 0. ``observer_scale`` ``(N, 4)`` (or None) multiplies the disturbance observer's bandwidth (entry 0)
        and its per-axis bound (1-3) on this step (:meth:`baselines.integral.DisturbanceObserver.update`); it needs
        a controller with an observer (:attr:`has_observer`). TypeError for a controller without
        :attr:`supports_structured`."""
        obs = np.asarray(obs)
        with self._scaled(obs, gain_scale, inertia_scale, observer_scale):
            return self(obs)

    def structured_torque(
        self, obs: np.ndarray, gain_scale: np.ndarray, inertia_scale: np.ndarray, observer_scale: Any = None
    ) -> np.ndarray:
        """Body torque ``(N, 3)`` N m of :meth:`structured`'s law; like :meth:`torque` it bypasses the filter and
        advances the law's own state (call once per step)."""
        obs = np.asarray(obs)
        if obs.ndim == 2 and obs.shape[0] != self.num_envs:
            self.reset(obs.shape[0])
        with self._scaled(obs, gain_scale, inertia_scale, observer_scale):
            return self.torque(obs)

    @property
    def has_observer(self) -> bool:
        """Whether the law has a disturbance observer (``observer_bandwidth > 0``) that a structured step may scale."""
        return getattr(self, "observer", None) is not None

    def _scaled(self, obs: np.ndarray, gain_scale: Any, inertia_scale: Any, observer_scale: Any) -> _Multipliers:
        if not self.supports_structured:
            raise TypeError(f"{type(self).__name__} does not support structured steps (supports_structured is False)")
        if obs.ndim != 2:
            raise ValueError(f"obs must have shape (N, obs_dim), got {obs.shape}")
        n = obs.shape[0]
        if observer_scale is not None:
            if not self.has_observer:
                raise ValueError(f"observer_scale: {type(self).__name__} has no disturbance observer to scale")
            observer_scale = check_multipliers("observer_scale", observer_scale, (n, 4))
        return _Multipliers(
            self,
            check_multipliers("gain_scale", gain_scale, (n, 6)),
            check_multipliers("inertia_scale", inertia_scale, (n, 3)),
            observer_scale,
        )

    def applied(self, tau: np.ndarray) -> np.ndarray:
        """The torque ``(N, 3)`` N m the env applies for the command ``tau``: ``clip(tau / max_torque, -1, 1)``
        rounded to float32 (the action), times ``max_torque``; for controllers that remember their output."""
        action = np.clip(tau / self.max_torque, -1.0, 1.0).astype(np.float32)
        return action.astype(np.float64) * self.max_torque

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """stable-baselines3's ``predict``: ``(action, state)``; a single ``(obs_dim,)`` observation works too.

        ``episode_start`` (N,) marks envs whose episode just began: their controller state is re-initialized.
        """
        observation = np.asarray(observation)
        single = observation.ndim == 1
        obs = observation[None] if single else observation
        if obs.shape[0] != self.num_envs:
            self.reset(obs.shape[0])
        elif episode_start is not None:
            mask = np.asarray(episode_start, dtype=bool).reshape(-1)
            if mask.any():
                self.reset_envs(mask)
        action = self(obs)
        return (action[0] if single else action), state


class ControllerBlocks:
    """Controllers that each serve a consecutive block of rows of one batch: ``controllers[j]`` gets rows
    ``slices[j]`` (``sizes[j]`` of them; default one row each). E.g. a task mix's base when the controller's class
    takes one set of nominal parameters (one controller per task, each built for its task), or several controllers
    side by side on one env.

    It has the controller interface that a residual's base and the evaluator use: calling it (normalized actions),
    :meth:`structured` (if every controller has ``supports_structured``), ``stateful`` (any controller's),
    ``num_envs``, :meth:`reset` (the batch size is fixed: the sum of ``sizes``) and :meth:`reset_envs`; each
    returns the controllers' actions in row order.
    """

    def __init__(self, controllers: Sequence[Any], sizes: Sequence[int] | None = None):
        self.controllers = list(controllers)
        sizes = [1] * len(self.controllers) if sizes is None else list(sizes)
        if not self.controllers or len(sizes) != len(self.controllers):
            raise ValueError(
                f"controllers and sizes must be non-empty and of one length, got {len(self.controllers)}, {len(sizes)}"
            )
        if any(isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1 for n in sizes):
            raise ValueError(f"sizes must be integers >= 1, got {sizes}")
        self.sizes = [int(n) for n in sizes]
        starts = np.cumsum([0, *self.sizes[:-1]])
        self.slices = [slice(int(o), int(o) + n) for o, n in zip(starts, self.sizes, strict=True)]
        self.num_envs = int(sum(self.sizes))
        self.supports_structured = all(bool(getattr(c, "supports_structured", False)) for c in self.controllers)
        self.stateful = any(
            callable(getattr(c, "reset_envs", None)) and bool(getattr(c, "stateful", True)) for c in self.controllers
        )
        self._hooks = [base_reset_hook(c) for c in self.controllers]  # None: a controller without state to reset

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        obs = self._rows(obs)
        return np.concatenate([np.asarray(c(obs[sl])) for c, sl in zip(self.controllers, self.slices, strict=True)])

    def structured(
        self, obs: np.ndarray, gain_scale: np.ndarray, inertia_scale: np.ndarray, observer_scale: Any = None
    ) -> np.ndarray:
        """The controllers' structured steps on their rows (:meth:`Controller.structured`)."""
        if not self.supports_structured:
            raise TypeError("ControllerBlocks.structured: a controller does not support structured steps")
        obs, g, i = self._rows(obs), np.asarray(gain_scale), np.asarray(inertia_scale)
        o = None if observer_scale is None else np.asarray(observer_scale)
        return np.concatenate(
            [
                np.asarray(c.structured(obs[sl], g[sl], i[sl], None if o is None else o[sl]))
                for c, sl in zip(self.controllers, self.slices, strict=True)
            ]
        )

    @property
    def has_observer(self) -> bool:
        """Whether every controller has a disturbance observer (:attr:`Controller.has_observer`)."""
        return all(bool(getattr(c, "has_observer", False)) for c in self.controllers)

    @property
    def state_dim(self) -> int:
        """The controllers' :attr:`Controller.state_dim` (ValueError if they differ; 0 without one)."""
        dims = {int(getattr(c, "state_dim", 0)) for c in self.controllers}
        if len(dims) != 1:
            raise ValueError(f"ControllerBlocks: the controllers have state features of different sizes {sorted(dims)}")
        return dims.pop()

    def state_features(self) -> np.ndarray:
        """The controllers' :meth:`Controller.state_features`, in row order ``(num_envs, state_dim)``."""
        dim = self.state_dim
        if dim == 0:
            return np.zeros((self.num_envs, 0), np.float32)
        parts = [np.asarray(c.state_features(), np.float32) for c in self.controllers]
        return np.concatenate([f if f.shape == (n, dim) else np.zeros((n, dim), np.float32)  # (not yet reset)
                               for f, n in zip(parts, self.sizes, strict=True)])  # fmt: skip

    def reset(self, num_envs: int) -> None:
        """Start every env afresh; ``num_envs`` must be the blocks' total."""
        if int(num_envs) != self.num_envs:
            raise ValueError(f"ControllerBlocks serves {self.num_envs} envs, got a batch of {int(num_envs)}")
        self.reset_envs(np.ones(self.num_envs, dtype=bool))

    def reset_envs(self, mask: np.ndarray) -> None:
        """New episodes in the rows ``mask``: each controller with state resets its rows (allocating them first)."""
        mask = np.asarray(mask, dtype=bool).reshape(self.num_envs)
        for hook, sl in zip(self._hooks, self.slices, strict=True):
            if hook is not None and mask[sl].any():
                hook(mask[sl])

    def _rows(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs)
        if obs.ndim != 2 or obs.shape[0] != self.num_envs:
            raise ValueError(
                f"ControllerBlocks serves {self.num_envs} envs: obs must be ({self.num_envs}, d), got {obs.shape}"
            )
        return obs


class _Multipliers:
    """Context in which ``controller._multipliers`` holds ``(gain_scale, inertia_scale)`` and
    ``controller._observer_scale`` the observer's multipliers or None (both None again on exit)."""

    def __init__(
        self, controller: Controller, gain_scale: np.ndarray, inertia_scale: np.ndarray, observer: np.ndarray | None
    ):
        self.controller, self.value, self.observer = controller, (gain_scale, inertia_scale), observer

    def __enter__(self) -> None:
        self.controller._multipliers, self.controller._observer_scale = self.value, self.observer

    def __exit__(self, *exc: Any) -> None:
        self.controller._multipliers, self.controller._observer_scale = None, None
