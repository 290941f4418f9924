"""The training reward: :class:`TrainingReward` replaces the env's reward by one built from the step's reward
terms (:data:`REWARD_TERMS`), each computed the training's way (:data:`TRACKING_MODES`, :data:`EFFORT_MODES`)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium.vector import VectorEnv, VectorWrapper

from quad_env.core import MAX_REWARD_WEIGHT, RewardWeights
from quad_env.schema import positive, real
from quad_env.sim.layout import REWARD_WEIGHTS
from train.vector import integer

__all__ = ["EFFORT_MODES", "EPISODE_FLOOR", "RELATIVE_DECAY", "REWARD_TERMS", "TRACKING_MODES", "TrainingReward"]

REWARD_TERMS = REWARD_WEIGHTS._fields
"""The terms of :class:`TrainingReward`, each in ``info["train_reward_<term>"]``: the env's reward terms
(``quad_env.sim.layout.REWARD_WEIGHTS``), each computed the training's way."""

TRACKING_MODES = ("error", "log", "relative", "episode")
"""The forms of :class:`TrainingReward`'s ``tracking`` term."""

EFFORT_MODES = ("action", "residual", "none")
"""The forms of :class:`TrainingReward`'s ``effort`` term."""


def _residual_scale(env: Any) -> float:
    """The ``scale`` of the first residual transform in the wrapper chain of ``env`` (1.0 if there is none)."""
    while env is not None:
        scale = getattr(getattr(env, "transform", None), "scale", None)
        if scale is not None:
            return float(scale)
        env = getattr(env, "env", None)
    return 1.0


RELATIVE_DECAY = 1e-3
"""Weight of a step's mean error in the running level of ``tracking="relative"`` (about 1000 steps' memory)."""

EPISODE_FLOOR = 1e-7
"""The least level of ``tracking="episode"``: the base's mean error so far, floored (an error of 0.05 degrees)."""


class TrainingReward(VectorWrapper):
    """The env's reward replaced by ``tracking + rate + effort + termination``, from the step's info and action.

    :param env: a quad_env vector env, normally the residual wrapper (outermost: the action passed to
        :meth:`step` is the policy's output, the residual ``r``), either autoreset mode.
    :param tracking: ``"error"``: ``-w_tracking * e``, the env's own term (``e = info["error_function"]``, eq 69;
        proportional to ``e * dt``, the step's increment of the IAE that the benchmark's score integrates);
        ``"log"``: ``-w_tracking * e0 * log(1 + e / e0)``, the same slope ``-w_tracking`` at ``e = 0`` and never
        larger in magnitude than ``"error"`` (``log(1 + x) <= x``), growing only logarithmically beyond ``e0``:
        robust to the large errors of transients and failures, which would otherwise dominate the returns;
        ``"relative"``: ``-w_tracking * e / e_bar``, with ``e_bar`` a running mean of ``e`` over a group of envs
        (the mean over its envs on each step, averaged with weight :data:`RELATIVE_DECAY` per step; the first
        step's mean to begin with), one per group of ``groups``. The benchmark scores each task by log-ratios of
        IAEs, and ``d log(IAE) = d IAE / IAE``: dividing by the task's own error level makes a relative improvement
        count the same on every task of a mix (one group per task), where ``"error"`` lets the tasks with large
        errors outweigh the others; ``"episode"`` (with ``paired`` only): ``-w_tracking * (e - e_base) / e_ep``,
        ``e_ep`` the base's mean error over the episode so far (this step included; at least
        :data:`EPISODE_FLOOR`), per env: the step's share of the episode's log-ratio of IAEs, the score's own
        per-episode statistic, so that every episode counts alike, as in the score.
    :param e0: scale of the log (> 0, at most 2, the largest ``e``); where the log bends.
    :param effort: ``"action"``: the env's ``reward_effort`` (``-w_effort |a|^2`` of the applied action, base plus
        residual); ``"residual"``: ``-w_effort * (3 / m) * sum_k (scale * clip(r_k, -1, 1))^2`` over the ``m``
        entries of the action -- ``|scale * clip(r, -1, 1)|^2`` for a 3-entry residual, its mean square times 3
        otherwise (the same weight per torque axis) -- a penalty on the residual's share only; ``"none"``: 0.
    :param effort_weight: ``w_effort`` (default ``weights.effort``); with ``"action"`` the env's term is rescaled
        by ``effort_weight / w_env`` (``w_env``: the env core's effort weight, which must be > 0 then).
    :param scale: the residual scale (> 0) of ``"residual"``; default: the ``scale`` of the residual wrapper found
        in ``env`` (``ResidualActionWrapper.transform.scale``), 1.0 without one (the action is then the residual).
    :param weights: :class:`quad_env.core.RewardWeights` (or a mapping) for ``w_tracking`` and ``w_effort``
        (default: the env core's ``reward_weights``). The rate and termination terms are the env's
        (``reward_rate``, ``reward_termination``), with the env's weights.
    :param dt: control step (s; default the core's): ``info["train_iae"] = e * dt``, the IAE increment, for logs.
    :param paired: the tracking term of the policy's error against the base's on the same episode,
        ``info["base_error_function"]`` (:class:`train.shadow.BaseShadow` under this wrapper): ``"error"``
        ``-w_tracking * (e - e_base)``, ``"log"`` ``-w_tracking * e0 * (log(1 + e / e0) - log(1 + e_base / e0))``,
        ``"relative"`` ``-w_tracking * (e - e_base) / e_bar``; 0 where ``e_base`` is masked out. Zero for the base
        itself, positive where the policy does better than the base on that episode.
    :param groups: ``"relative"``'s groups, the row counts of consecutive blocks of envs (summing to ``num_envs``;
        a task mix's ``sizes``, one block per task); default one group of every env. :attr:`error_level` holds
        their ``e_bar`` (``(len(groups),)``; None before the first step).

    ``info`` gets ``train_reward_<term>`` for each of :data:`REWARD_TERMS` and ``train_iae`` (arrays over the envs,
    with ``_`` masks; also in ``final_info`` for done envs). Rows whose step info is masked out (NEXT_STEP's reset
    step) get reward 0.
    """

    def __init__(
        self,
        env: VectorEnv,
        tracking: str = "error",
        e0: float = 1e-3,
        effort: str = "action",
        effort_weight: float | None = None,
        scale: float | None = None,
        weights: RewardWeights | Mapping[str, float] | None = None,
        dt: float | None = None,
        groups: Sequence[int] | None = None,
        paired: bool = False,
    ):
        super().__init__(env)
        if not isinstance(paired, bool):
            raise ValueError(f"paired must be True or False, got {paired!r}")
        self.paired = paired
        sizes = [self.num_envs] if groups is None else [integer("groups[]", g, 1) for g in groups]
        if sum(sizes) != self.num_envs:
            raise ValueError(f"groups must sum to num_envs = {self.num_envs}, got {list(groups or [])}")
        if tracking not in TRACKING_MODES:
            raise ValueError(f"tracking must be one of {', '.join(map(repr, TRACKING_MODES))}, got {tracking!r}")
        if tracking == "episode" and not paired:
            raise ValueError("tracking='episode' needs paired=True: its level is the base's error on the episode")
        if effort not in EFFORT_MODES:
            raise ValueError(f"effort must be one of {', '.join(map(repr, EFFORT_MODES))}, got {effort!r}")
        core = getattr(env.unwrapped, "core", None)
        if weights is None:
            if core is None:
                raise ValueError("weights must be given: env.unwrapped has no core with reward_weights")
            weights = core.reward_weights
        if isinstance(weights, Mapping):
            weights = RewardWeights.from_mapping(weights)
        if not isinstance(weights, RewardWeights):
            raise ValueError(f"weights must be a RewardWeights or a mapping, got {type(weights).__name__}")
        if dt is None:
            if core is None:
                raise ValueError("dt must be given: env.unwrapped has no core with control_dt")
            dt = core.control_dt
        self.tracking = tracking
        self.e0 = positive("e0", e0, high=2.0)
        self.effort = effort
        self.scale = _residual_scale(env) if scale is None else positive("scale", scale, high=1e3)
        self.dt = positive("dt", dt, "s", high=1e3)
        self.weights = weights
        self.effort_weight = (
            weights.effort if effort_weight is None else real("effort_weight", effort_weight, 0.0, MAX_REWARD_WEIGHT)
        )
        self._effort_factor = 1.0
        self.groups = sizes
        self._starts = np.cumsum([0, *sizes[:-1]])
        self._group_sizes = np.asarray(sizes, dtype=np.float64)
        self._row_group = np.repeat(np.arange(len(sizes)), sizes)
        self.error_level: np.ndarray | None = None  # e_bar of "relative", one per group
        self._episode_sum = np.zeros(self.num_envs)  # "episode": the base's errors summed over the episode so far
        self._episode_steps = np.zeros(self.num_envs)
        if effort == "action" and effort_weight is not None:
            env_weight = (core.reward_weights if core is not None else weights).effort
            if env_weight <= 0:
                raise ValueError(
                    "effort_weight with effort='action' rescales the env's reward_effort, whose weight is 0; "
                    "build the env with reward_weights.effort > 0 or use effort='residual'"
                )
            self._effort_factor = self.effort_weight / env_weight

    def _update_level(self, e: np.ndarray) -> np.ndarray:
        """The running mean errors ``e_bar`` of ``"relative"`` per row (its group's), updated with this step's group
        means; a group whose mean is not finite keeps its level."""
        mean = np.add.reduceat(e, self._starts) / self._group_sizes
        if self.error_level is None:
            self.error_level = np.full(mean.shape, np.nan)
        level = self.error_level
        blended = np.where(np.isnan(level), mean, (1.0 - RELATIVE_DECAY) * level + RELATIVE_DECAY * mean)
        self.error_level = np.where(np.isfinite(mean), blended, level)
        return np.maximum(np.nan_to_num(self.error_level, nan=0.0), 1e-12)[self._row_group]

    def terms(self, info: Mapping[str, Any], actions: np.ndarray) -> dict[str, np.ndarray]:
        """The reward terms ``{term: (N,)}`` of a step from its info and the action passed to :meth:`step`."""
        n = self.num_envs
        e = np.asarray(info["error_function"], dtype=np.float64)
        w = self.weights.tracking
        level = self._update_level(e) if self.tracking == "relative" else 1.0

        def term(err: np.ndarray) -> np.ndarray:
            return -w * self.e0 * np.log1p(err / self.e0) if self.tracking == "log" else -w * err / level

        if self.paired:
            if "base_error_function" not in info:
                raise ValueError("paired=True needs info['base_error_function']: wrap the env in BaseShadow")
            valid = np.asarray(info.get("_base_error_function", np.ones(n, dtype=bool)), dtype=bool)
            e_base = np.where(valid, np.asarray(info["base_error_function"], np.float64), e)
            if self.tracking == "episode":
                self._episode_sum += np.where(valid, e_base, 0.0)
                self._episode_steps += valid
                level = np.maximum(self._episode_sum / np.maximum(self._episode_steps, 1), EPISODE_FLOOR)
            tracking = term(e) - term(e_base)
        else:
            tracking = term(e)
        if self.effort == "action":
            effort = self._effort_factor * np.asarray(info["reward_effort"], dtype=np.float64)
        elif self.effort == "residual":
            r = np.asarray(actions, dtype=np.float64).reshape(n, -1)
            share = self.scale * np.clip(r, -1.0, 1.0)
            effort = -self.effort_weight * 3.0 * np.mean(share * share, axis=1)
        else:
            effort = np.zeros(n)
        return {
            "tracking": tracking,
            "rate": np.asarray(info["reward_rate"], dtype=np.float64),
            "effort": effort,
            "termination": np.asarray(info["reward_termination"], dtype=np.float64),
        }

    def step(self, actions: np.ndarray):
        obs, _, terminated, truncated, info = self.env.step(actions)
        n = self.num_envs
        valid = np.asarray(info.get("_error_function", np.ones(n, dtype=bool)), dtype=bool)
        terms = self.terms(info, actions)
        done = np.asarray(terminated, dtype=bool) | np.asarray(truncated, dtype=bool)
        self._episode_sum[done], self._episode_steps[done] = 0.0, 0.0  # (the next step is a new episode's)
        extra = {f"train_reward_{name}": np.where(valid, value, 0.0) for name, value in terms.items()}
        extra["train_iae"] = np.where(valid, np.asarray(info["error_function"], dtype=np.float64) * self.dt, 0.0)
        reward = sum(extra[f"train_reward_{name}"] for name in REWARD_TERMS)
        info = dict(info)
        for key, value in extra.items():
            info[key], info[f"_{key}"] = value, valid.copy()
        if "final_info" in info:
            final_mask = np.asarray(info["_final_info"], dtype=bool)
            final_info = dict(info["final_info"])
            for key, value in extra.items():
                final_info[key], final_info[f"_{key}"] = value, final_mask.copy()
            info["final_info"] = final_info
        return obs, reward, terminated, truncated, info
