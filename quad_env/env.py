"""QuadSO3TrackEnv: the single Gymnasium environment (the N = 1 case of :class:`quad_env.core.TrackingCore`)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.error import ResetNeeded

from quad_env import so3
from quad_env.core import RewardWeights, TrackingCore, as_action, step_info
from quad_env.sim.layout import FLAGS, STEP_OUT, TORQUES
from quad_env.tasks import Task, get_task

__all__ = ["QuadSO3TrackEnv", "CoreShell", "make_core", "apply_reset_options"]


def make_core(
    num_envs: int,
    task: str | Task | Mapping[str, Any] = "full",
    reward_weights: RewardWeights | Mapping[str, float] | None = None,
    **kwargs: Any,
) -> TrackingCore:
    """Build the batched core from env keyword arguments (shared by the single and the vector env)."""
    return TrackingCore(num_envs, get_task(task), reward_weights=reward_weights, **kwargs)


def apply_reset_options(core: TrackingCore, options: Mapping[str, Any] | None, allowed: tuple[str, ...]) -> None:
    """Handle ``reset(options=...)``: ``{"task": preset name | Task | overrides of the current task}``."""
    if not options:
        return
    unknown = set(options) - set(allowed)
    if unknown:
        raise ValueError(f"unknown reset option {sorted(unknown)[0]!r}; valid options: {', '.join(allowed)}")
    if "task" in options:
        task = options["task"]
        core.set_task(core.task.replace(task) if isinstance(task, Mapping) and "preset" not in task else get_task(task))


class CoreShell:
    """What the single and the vector env expose of their :class:`quad_env.core.TrackingCore`."""

    core: TrackingCore

    @property
    def nominal_inertia(self) -> np.ndarray:
        """The inertia (kg m^2) that controllers are told: ``nominal_factor * J0`` of the current task."""
        return self.core.nominal_inertia

    @property
    def task(self) -> Task:
        """The task episodes are drawn from."""
        return self.core.task

    @property
    def dt(self) -> float:
        """Control step (s)."""
        return self.core.control_dt


class QuadSO3TrackEnv(CoreShell, gym.Env):
    r"""Quadrotor attitude tracking on SO(3) with payloads that perturb the inertia.

    ## Description
    The plant is the rigid-body attitude dynamics ``J dOmega/dt = tau - Omega x J Omega - Jdot Omega``,
    ``dR/dt = R hat(Omega)`` with the full, possibly time-varying inertia ``J = s J0 + DeltaJ(t)`` of the seed
    paper (eqs 12-16, 24-30), integrated on SO(3) by a fourth-order Runge-Kutta-Munthe-Kaas step. The agent
    applies a body torque and must track a reference attitude ``R_d(t) = exp(hat(zeta_d(t)))``. What is randomized
    per episode (payload, modelling error, reference, initial error) is a :class:`quad_env.tasks.Task`.

    ## Action Space
    ``Box(-1, 1, (3,), float32)``, the body torque normalized by ``max_torque`` (default 2 N m per axis, about 15
    times what the paper's controller needs on its simulations). Out-of-range actions are clipped to [-1, 1]; an
    action containing NaN or inf raises ``ValueError``.

    | index | action          | min | max | unit             |
    |-------|-----------------|-----|-----|------------------|
    | 0-2   | torque x, y, z  | -1  | 1   | max_torque N m   |

    ## Observation Space
    ``Box(low, high, (15,), float32)`` (30 with ``privileged=True``); everything a model-based controller needs.
    Values are clipped to the bounds, which only a diverging episode (terminated) can reach.

    | index | observation                                                       | bound (abs)   | unit     |
    |-------|-------------------------------------------------------------------|---------------|----------|
    | 0-2   | ``zeta``: exponential coordinates of ``R``, branch nearest ``zeta_d`` | 3 pi      | rad      |
    | 3-5   | ``Omega``: body rates                                             | max_rate      | rad/s    |
    | 6-8   | ``zeta_d``: reference attitude                                    | 3 pi          | rad      |
    | 9-11  | ``Omega_d = Jr(zeta_d) dzeta_d/dt`` (eq 41)                       | max_rate      | rad/s    |
    | 12-14 | ``dOmega_d/dt`` (exact, the feedforward of eq 57)                 | 100           | rad/s^2  |
    | 15-20 | privileged only: true ``J`` (xx, yy, zz, xy, xz, yz)              | 2             | kg m^2   |
    | 21-26 | privileged only: true ``dJ/dt`` (same order)                      | 10            | kg m^2/s |
    | 27-29 | privileged only: the external torque acting now                   | 200           | N m      |

    The inertia that controllers may use is ``env.unwrapped.nominal_inertia`` (``nominal_factor * J0``; see
    :mod:`quad_env.tasks`), never the plant's.

    ## Rewards
    ``reward = tracking + rate + effort + termination``, each term in ``info`` (``reward_<term>``):

    * ``tracking = -w_tracking * e(R_d, R)``, ``e = 2 - sqrt(1 + tr(R_d^T R))`` (eq 69), in [-2 w, 0];
    * ``rate = -w_rate * |Omega - Omega_d|^2``, in [-w (2 max_rate)^2, 0];
    * ``effort = -w_effort * |action|^2`` (clipped action), in [-3 w, 0];
    * ``termination = -w_termination`` on the step that terminates, else 0.

    Default weights (``reward_weights``): tracking 50, rate 0.01, effort 0.01, termination 100.

    ## Starting State
    Drawn from the task: ``R(0) = R_d(0) exp(hat(angle * axis))``, ``Omega(0)`` a random rate error (plus
    ``Omega_d(0)`` unless the task starts at rest, as the paper does). The reset's ``info`` gives the times (s) of
    the episode's in-episode events (the keys of ``quad_env.events.EVENT_KEYS``; inf: none).
    There is no episode before the first ``reset()``: ``step()`` then raises Gymnasium's ``ResetNeeded``.

    ## Episode End
    * Termination: a non-finite state, ``|Omega| > max_rate`` (default 30 rad/s), or a geodesic attitude error above
      ``max_error_angle`` (default pi/2 rad; ``None`` disables it).
    * Truncation: ``max_episode_steps`` (registered: 1000 steps = 10 s at the default 10 ms control step).

    ## Information
    ``info``: the reward terms, ``error_function`` (eq 69), ``geodesic_angle`` (rad), ``rate_error``
    (``|Omega - Omega_d|``, rad/s), ``torque`` (N m, the control torque applied to the plant, mean over the step),
    ``torque_command`` (N m), ``disturbance_torque`` (N m), ``actuator_saturated`` and ``time`` (s), all at the end
    of the step.

    ## Arguments
    * ``task``: preset name (see ``quad_env.tasks.PRESETS``), a ``Task``, or a mapping of overrides (default
      ``"full"``); ``reset(options={"task": ...})`` changes it for the following episodes (a mapping without
      ``"preset"`` overrides fields of the current task).
    * ``physics_dt`` (1e-3 s), ``control_dt`` (1e-2 s, a whole multiple of ``physics_dt``; the action is held over
      it; ``control_dt = physics_dt`` runs the controller at the physics rate, as the paper does).
    * ``max_torque`` (N m, scalar or per axis), ``max_rate`` (rad/s), ``max_error_angle`` (rad or None),
      ``reward_weights`` (mapping), ``privileged`` (bool, off), ``render_mode`` (``"rgb_array"`` or None).

    ## Version History
    * v0: initial release.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 100}  # 1 / control_dt (set per instance)

    def __init__(self, task: str | Task | Mapping[str, Any] = "full", render_mode: str | None = None, **kwargs: Any):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.render_mode = render_mode
        self.core = make_core(1, task, **kwargs)
        self.metadata = {**self.metadata, "render_fps": 1.0 / self.core.control_dt}  # one frame per control step
        self.action_space = spaces.Box(-1.0, 1.0, (3,), np.float32)
        self.observation_space = spaces.Box(self.core.obs_low, self.core.obs_high, dtype=np.float32)
        self._last_error = 0.0
        self._has_episode = False

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        apply_reset_options(self.core, options, ("task",))
        self.core.rngs[0] = self.np_random
        self.core.reset_envs(np.array([0]))
        self._last_error = 0.0
        self._has_episode = True
        return self.core.observe()[0], {name: float(times[0]) for name, times in self.core.event_times().items()}

    def step(self, action: np.ndarray):
        if not self._has_episode:
            raise ResetNeeded("call reset() before step() (the episodes are drawn at reset)")
        action = as_action(action, (3,))  # (the core checks finiteness)
        out, torques, flags = self.core.step_results(action[None])
        values, switches = out.ravel().tolist(), flags.ravel().tolist()  # (one env's: scalars, and (3,) torques)
        T = TORQUES  # (the rows in their order; three indexings cost less than iterating torques[:, 0])
        info = step_info(values, (torques[T.torque_command, 0], torques[T.torque, 0], torques[T.disturbance_torque, 0]),
                         switches)  # fmt: skip
        self._last_error = info["error_function"]
        return self.core.last_observation[0], values[STEP_OUT.reward], switches[FLAGS.terminated], False, info

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        from quad_env.rendering import render_frame

        zeta_d = self.core.reference()[0][0]
        core = self.core
        return render_frame(core.R[0], so3.exp(zeta_d), core.payload_centre[0], float(core.time[0]), self._last_error)
