"""The training env stack of a config, and the pieces of it that evaluation and a run's policy share.

:func:`make_training_env` builds, from a config:

1. the native vector env ``gymnasium.make_vec(env.id, num_envs=n_envs, autoreset_mode=SAME_STEP, **env.kwargs)``
   (:func:`make_native_env`); with ``env.suite``, one per suite task with its task and env arguments, joined by
   :class:`train.envs.TaskMixVectorEnv`;
2. then over all its rows: with ``reward.paired`` :class:`train.envs.BaseShadow` (a twin of the env flown by the
   base alone), with ``env.stagger`` :class:`train.envs.StaggeredStarts`,
   :class:`quad_env.wrappers.ResidualActionWrapper` with the base built by ``Base.from_env(venv, **base_kwargs)``
   (:func:`make_residual_base`: per-env nominal parameters over a mix, or a :class:`baselines.base.ControllerBlocks`;
   no wrapper without a ``residual`` section), with ``privileged_critic`` :class:`train.envs.CriticFeatures`, with a
   ``reward`` section :class:`train.envs.TrainingReward` (``relative`` per task);
3. then :class:`train.sb3_vec.SB3VecEnv`, ``VecMonitor`` and ``VecNormalize``.

:func:`make_residual_transform` is the residual wrapper's bookkeeping on its own
(:class:`quad_env.wrappers.ResidualTransform`), which evaluation and a run's policy run on raw observations.
"""

from __future__ import annotations

from typing import Any

from quad_env.sim.layout import REWARD_WEIGHTS
from train.config import Config

__all__ = [
    "TRAINING_INFO_KEYS",
    "critic_dim",
    "make_native_env",
    "make_residual_base",
    "make_residual_transform",
    "make_training_env",
    "residual_args",
]


def make_native_env(
    config: Config, num_envs: int, autoreset_mode: Any = None, task: Any = None, privileged: bool = False
) -> Any:
    """The native vector env ``gymnasium.make_vec(env.id, num_envs, vector_entry_point, **env.kwargs)``; with a
    suite task (:class:`quad_env.benchmark.TaskSpec`), that task and its env arguments on top of ``env.kwargs``;
    ``privileged``: with the true inertia in the observation (the asymmetric critic's training env)."""
    import gymnasium as gym
    from gymnasium.vector import AutoresetMode

    import quad_env  # noqa: F401

    kwargs = dict(config.env.kwargs)
    if task is not None:
        kwargs.update(task=task.task, **task.env)
        suite = config.env.loaded_suite()
        kwargs.setdefault("max_episode_steps", suite.episode_steps)
        kwargs.setdefault("physics_dt", suite.physics_dt)
    if privileged:
        kwargs["privileged"] = True
    return gym.make_vec(
        config.env.id,
        num_envs=num_envs,
        vectorization_mode="vector_entry_point",
        autoreset_mode=autoreset_mode or AutoresetMode.NEXT_STEP,
        **kwargs,
    )


def residual_args(config: Config, env: Any) -> dict[str, Any]:
    """Arguments of ResidualActionWrapper / ResidualTransform for ``config``: the base built for ``env``, its reset
    hook if it keeps state, and the residual section's options; without a residual section, no base and
    ``scale = 1`` (the env action is the policy's, clipped)."""
    from quad_env.wrappers import base_reset_hook

    res = config.residual
    if res is None:
        return {"base": None, "scale": 1.0}
    base = make_residual_base(config, env)
    reset_envs = base_reset_hook(base) if _is_stateful(base) else None
    return {"base": base, "reset_envs": reset_envs, **res.option_values()}


def make_residual_base(config: Config, env: Any) -> Any:
    """The residual's base for ``env``; for a task mix (``env.unwrapped`` is a :class:`train.envs.TaskMixVectorEnv`)
    one controller with per-env nominal parameters when its class has them, else
    :class:`baselines.base.ControllerBlocks` of one controller per task."""
    from baselines.base import ControllerBlocks
    from quad_env.schema import resolve_target
    from quad_env.wrappers import make_base
    from train.task_mix import TaskMixVectorEnv

    res = config.residual
    mix = env.unwrapped
    if not isinstance(mix, TaskMixVectorEnv):
        return make_base(res.base, env, res.base_kwargs)
    cls = resolve_target(res.base) if isinstance(res.base, str) else res.base
    if getattr(cls, "per_env_nominal", False):
        return make_base(cls, env, res.base_kwargs)
    return ControllerBlocks([make_base(cls, sub, res.base_kwargs) for sub in mix.envs], mix.sizes)


def _is_stateful(base: Any) -> bool:
    """A base that keeps per-env state: a ``baselines`` controller says so (``Controller.stateful``: its own
    ``reset_envs``, or an option with state such as the attitude filter or integral action); any other base with a
    ``reset_envs`` counts as stateful."""
    if not callable(getattr(base, "reset_envs", None)):
        return False
    return bool(getattr(base, "stateful", True))


def make_residual_transform(config: Config, env: Any) -> Any:
    """The :class:`quad_env.wrappers.ResidualTransform` of ``config`` for ``env`` (identity without residual)."""
    from quad_env.wrappers import ResidualTransform

    return ResidualTransform(**residual_args(config, env))


def critic_dim(config: Config) -> int:
    """Critic-only entries at the end of the training observation (0 without ``privileged_critic``)."""
    if not config.privileged_critic:
        return 0
    from quad_env.core import PRIVILEGED_LAYOUT
    from train.critic import CRITIC_DIM, TWIN_DIM

    features = CRITIC_DIM + (TWIN_DIM if config.critic_twin else 0)
    return sum(s.stop - s.start for s in PRIVILEGED_LAYOUT.values()) + features  # (moved, then the features)


def _training_stack(config: Config, venv: Any, twin: Any = None) -> Any:
    """The training env over ``venv`` (native SAME_STEP envs: one, or a task mix of them): with ``twin`` (an env
    built as ``venv``, for ``reward.paired``) the base's shadow -> staggered starts -> residual -> critic's entries
    -> training reward, as the config asks, each wrapper once over all rows."""
    from quad_env.wrappers import ResidualActionWrapper
    from train.critic import CriticFeatures
    from train.reward import TrainingReward
    from train.shadow import BaseShadow
    from train.stagger import StaggeredStarts
    from train.task_mix import TaskMixVectorEnv, cores_of

    mix = venv if isinstance(venv, TaskMixVectorEnv) else None
    cores = cores_of(venv)
    shadow = None
    if twin is not None:
        venv = shadow = BaseShadow(venv, twin, make_residual_base(config, twin))
    if config.env.stagger:
        venv = StaggeredStarts(venv, max_steps=max(c.max_episode_steps or 0 for c in cores), seed=config.seed)
    if config.residual is not None:
        venv = ResidualActionWrapper(venv, **residual_args(config, venv))
    if config.privileged_critic:
        venv = CriticFeatures(venv, cores, move_privileged=True, twin=shadow if config.critic_twin else None)
    if config.reward is not None:
        rw = config.reward  # (the residual penalty's scale is the residual wrapper's)
        venv = TrainingReward(venv, tracking=rw.tracking, e0=rw.e0, effort=rw.effort, effort_weight=rw.effort_weight,
                              weights=cores[0].reward_weights, dt=cores[0].control_dt,
                              groups=None if mix is None else mix.sizes, paired=rw.paired)  # fmt: skip
    return venv


TRAINING_INFO_KEYS = (
    "error_function",
    *(f"reward_{term}" for term in REWARD_WEIGHTS._fields if term != "tracking"),  # (tracking: from the error)
    "disturbance_torque",
    "time",
)
"""The natives' step infos that the training wrappers read (a task mix merges only these, and the final ones)."""


def make_training_env(config: Config, num_envs: int | None = None) -> Any:
    """``VecNormalize(VecMonitor(SB3VecEnv(env)))`` (not yet seeded), ``env`` the :func:`_training_stack` over one
    native env or, with a suite, over a :class:`train.envs.TaskMixVectorEnv` of one native env per task (the envs
    split evenly)."""
    from gymnasium.vector import AutoresetMode
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from train.sb3_vec import SB3VecEnv
    from train.task_mix import TaskMixVectorEnv, split_envs

    n = num_envs or config.env.n_envs
    tasks = config.env.suite_tasks()
    same_step, privileged = AutoresetMode.SAME_STEP, config.privileged_critic

    def natives() -> Any:
        if not tasks:
            return make_native_env(config, n, same_step, None, privileged=privileged)
        parts = [make_native_env(config, k, same_step, t, privileged=privileged)
                 for t, k in zip(tasks, split_envs(n, len(tasks)), strict=True)]  # fmt: skip
        return TaskMixVectorEnv(parts, info_keys=TRAINING_INFO_KEYS)

    paired = config.reward is not None and config.reward.paired
    stack = _training_stack(config, natives(), twin=natives() if paired else None)
    norm = config.normalize
    return VecNormalize(
        VecMonitor(SB3VecEnv(stack, info_keys=())),  # (SB3 reads no info of ours)
        norm_obs=norm.obs,
        norm_reward=norm.reward,
        clip_obs=norm.clip_obs,
        clip_reward=norm.clip_reward,
        gamma=norm.gamma if norm.gamma is not None else config.gamma,
    )
