"""What the training CLIs share: env and model construction, the training loop, run directories, and the loader
that gives the leaderboard a trained policy.

``python -m train.ppo CONFIG [--seed N] [--out DIR] [--timesteps N] [--set k=v ...] [--resume RUN_DIR]
[--device cpu]`` (likewise ``train.sac``, ``train.recurrent_ppo``) runs :func:`main`:

1. ``torch.set_num_threads(config.torch_threads)`` and ``numba.set_num_threads(config.numba_threads)`` before
   anything else (one thread each by default: torch's, numba's and other processes' threads would otherwise
   compete for the same few cores, and the env's parallel kernels stall when they do);
2. training env: ``gymnasium.make_vec(env.id, num_envs=n_envs, autoreset_mode=SAME_STEP, **env.kwargs)`` (the
   native vector env; with ``env.suite``, one per suite task with its task and env arguments, joined by
   :class:`train.envs.TaskMixVectorEnv`), then over all its rows: with ``reward.paired``
   :class:`train.envs.BaseShadow` (a twin of the env flown by the base alone), with ``env.stagger``
   :class:`train.envs.StaggeredStarts`, :class:`quad_env.wrappers.ResidualActionWrapper` with the base built by
   ``Base.from_env(venv, **base_kwargs)`` (per-env nominal parameters over a mix, or a
   :class:`baselines.base.ControllerBlocks`; no wrapper without a ``residual`` section), with ``privileged_critic``
   :class:`train.envs.CriticFeatures`, with a ``reward`` section :class:`train.envs.TrainingReward` (``relative``
   per task); then :class:`train.sb3_vec.SB3VecEnv`, ``VecMonitor`` and ``VecNormalize``;
3. the model (``policy_kwargs``, ``log_std_init``, ``zero_init_residual``; with ``privileged_critic``
   :class:`train.policies.AsymmetricActorCriticPolicy`), trained with SB3's progress bar; :class:`TrainingMonitor`
   evaluates (with ``env.suite``: the leaderboard's score on the suite's tasks, validation seeds, and the base's),
   keeps the best model, checkpoints and handles the critic warm-up.

Evaluation runs :func:`quad_env.evaluation.rollout` on a native env of ``eval.episodes`` envs (validation seeds)
with :class:`ResidualPolicy` -- base action, observation extension, normalization (frozen statistics), the
model's deterministic action, combination and clipping -- the same object :func:`load_policy` returns, so the
learning curve measures exactly what the leaderboard will.

Run directory (``runs/<name>-<algo>-seed<seed>-<YYYYmmdd-HHMMSS>/`` or ``--out``)::

    config.yaml              resolved config (every field)
    policy.json              {"loader": "train.common:load_policy", "algo": ..., "residual": ..., ...}
    model.zip                final model          vecnormalize.npz       its VecNormalize statistics
    best_model.zip           best evaluation      best_vecnormalize.npz  its statistics
    evaluations.json         learning curve: steps, IQM IAE, mean IAE, mean reward, failure rate, wall time
    learning_curve.png
    checkpoints/             model_<steps>.zip, vecnormalize_<steps>.npz every checkpoint_freq steps and at the
                             end, the latest replay buffer (SAC, replay_buffer.npz), a copy of the best model so
                             far, latest.json
                             (what --resume starts from)
    tb/                      TensorBoard logs (SB3's, plus eval/*)

Every file is written atomically (a temporary file in the same directory, then ``os.replace``), and a new run
directory appears atomically with its config.yaml and policy.json. Bad input is refused before anything is
written: the config (:mod:`train.config`; ``env.id`` must be a quad_env id) and ``--device``
(:func:`check_device`). ``n_timesteps`` is rounded up to whole rollouts (:func:`whole_rollouts`; SB3 would run
them anyway) and config.yaml records the count that runs. A directory whose run stopped before its first
checkpoint holds nothing to resume: a re-run with the same ``--out``, or ``--resume``, trains it afresh there.

Checkpoints are taken at the start of a rollout (after the previous update), so ``--resume RUN_DIR`` continues
from the latest one -- model weights, optimizer state, VecNormalize statistics, replay buffer, ``num_timesteps``,
evaluations so far -- with ``reset_num_timesteps=False`` and the same total step target: the step count and the
schedules equal an uninterrupted run's, but the result is not bit-identical (the env episodes and random streams
after the checkpoint are fresh: SB3 does not save them).
"""

from __future__ import annotations

import argparse
import io
import json
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pydantic
import torch
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.utils import set_random_seed

from quad_env import seeds
from quad_env.files import write_atomic, write_atomic_many
from quad_env.sim.jit import set_num_threads
from train.artifacts import (
    NORMALIZER_SUFFIX,
    Normalizer,
    UntrustedFileError,
    inside,
    load_model,
    load_replay_buffer,
    read_json,
    save_replay_buffer,
    stored_shape,
)
from train.config import (
    ALGORITHMS,
    Config,
    algorithm_class,
    dump_config,
    load_config,
    sb3_algo_kwargs,
    sb3_policy_kwargs,
)

__all__ = [
    "POLICY_LOADER",
    "BaseOnlyPolicy",
    "ResidualPolicy",
    "UntrustedFileError",
    "TrainingMonitor",
    "atomic_write",
    "load_policy",
    "main",
    "make_native_env",
    "make_residual_transform",
    "make_training_env",
    "build_model",
    "check_device",
    "critic_dim",
    "resume",
    "rollout_size",
    "selected",
    "set_threads",
    "summary",
    "train",
    "validation_objective",
    "whole_rollouts",
]

POLICY_LOADER = "train.common:load_policy"
_CKPT = "checkpoints"
_BEST_STATS = f"best_vecnormalize{NORMALIZER_SUFFIX}"


# -- atomic files -----------------------------------------------------------------------------------------------


atomic_write = write_atomic  # every file of a run directory is written atomically


def _save_model(model: Any, path: Path) -> None:
    buf = io.BytesIO()
    model.save(buf)
    atomic_write(path, buf.getvalue())


def _save_normalizer(vecnorm: Any, path: Path) -> None:
    """A VecNormalize's statistics as ``.npz`` (:class:`train.artifacts.Normalizer`; no pickle)."""
    Normalizer.of(vecnorm).save(path)


def _write_json(path: Path, data: Any) -> None:
    atomic_write(path, json.dumps(data, indent=2) + "\n")


# -- envs -------------------------------------------------------------------------------------------------------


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
    if privileged:
        kwargs["privileged"] = True
    return gym.make_vec(
        config.env.id,
        num_envs=num_envs,
        vectorization_mode="vector_entry_point",
        autoreset_mode=autoreset_mode or AutoresetMode.NEXT_STEP,
        **kwargs,
    )


def _residual_args(config: Config, env: Any) -> dict[str, Any]:
    """Arguments of ResidualActionWrapper / ResidualTransform for ``config``: the base built for ``env``, its reset
    hook if it keeps state, and the residual section's options; without a residual section, no base and
    ``scale = 1`` (the env action is the policy's, clipped)."""
    from quad_env.wrappers import base_reset_hook

    res = config.residual
    if res is None:
        return {"base": None, "scale": 1.0}
    base = _make_base(config, env)
    reset_envs = base_reset_hook(base) if _is_stateful(base) else None
    return {"base": base, "reset_envs": reset_envs, **res.option_values()}


def _make_base(config: Config, env: Any) -> Any:
    """The residual's base for ``env``; for a task mix (``env.unwrapped`` is a :class:`train.envs.TaskMixVectorEnv`)
    one controller with per-env nominal parameters when its class has them, else
    :class:`baselines.base.ControllerBlocks` of one controller per task."""
    from baselines.base import ControllerBlocks
    from quad_env.wrappers import make_base, resolve_name
    from train.envs import TaskMixVectorEnv

    res = config.residual
    mix = env.unwrapped
    if not isinstance(mix, TaskMixVectorEnv):
        return make_base(res.base, env, res.base_kwargs)
    cls = resolve_name(res.base) if isinstance(res.base, str) else res.base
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

    return ResidualTransform(**_residual_args(config, env))


def critic_dim(config: Config) -> int:
    """Critic-only entries at the end of the training observation (0 without ``privileged_critic``)."""
    if not config.privileged_critic:
        return 0
    from quad_env.core import PRIVILEGED_LAYOUT
    from train.envs import CRITIC_DIM

    return sum(s.stop - s.start for s in PRIVILEGED_LAYOUT.values()) + CRITIC_DIM  # (moved, then the features)


def _training_stack(config: Config, venv: Any, twin: Any = None) -> Any:
    """The training env over ``venv`` (native SAME_STEP envs: one, or a task mix of them): with ``twin`` (an env
    built as ``venv``, for ``reward.paired``) the base's shadow -> staggered starts -> residual -> critic's entries
    -> training reward, as the config asks, each wrapper once over all rows."""
    from quad_env.wrappers import ResidualActionWrapper
    from train.envs import BaseShadow, CriticFeatures, StaggeredStarts, TaskMixVectorEnv, TrainingReward, cores_of

    mix = venv if isinstance(venv, TaskMixVectorEnv) else None
    cores = cores_of(venv)
    if twin is not None:
        venv = BaseShadow(venv, twin, _make_base(config, twin))
    if config.env.stagger:
        venv = StaggeredStarts(venv, max_steps=max(c.max_episode_steps or 0 for c in cores), seed=config.seed)
    if config.residual is not None:
        venv = ResidualActionWrapper(venv, **_residual_args(config, venv))
    if config.privileged_critic:
        venv = CriticFeatures(venv, cores, move_privileged=True)
    if config.reward is not None:
        rw = config.reward  # (the residual penalty's scale is the residual wrapper's)
        venv = TrainingReward(venv, tracking=rw.tracking, e0=rw.e0, effort=rw.effort, effort_weight=rw.effort_weight,
                              weights=cores[0].reward_weights, dt=cores[0].control_dt,
                              groups=None if mix is None else mix.sizes, paired=rw.paired)  # fmt: skip
    return venv


TRAINING_INFO_KEYS = (
    "error_function",
    "reward_effort",
    "reward_rate",
    "reward_termination",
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

    from train.envs import TaskMixVectorEnv, split_envs
    from train.sb3_vec import SB3VecEnv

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


# -- model ------------------------------------------------------------------------------------------------------


def build_model(config: Config, env: Any, tensorboard_log: str | None = None, device: str = "cpu") -> Any:
    """The SB3 model of ``config`` on ``env``, with the initialization options applied."""
    kwargs = sb3_algo_kwargs(config)
    policy: Any = config.algo.policy
    policy_kwargs = sb3_policy_kwargs(config)
    if config.privileged_critic:
        from train.policies import AsymmetricActorCriticPolicy

        policy = AsymmetricActorCriticPolicy
        policy_kwargs["actor_dim"] = env.observation_space.shape[0] - critic_dim(config)
    model = algorithm_class(config.algo.name)(
        policy,
        env,
        seed=config.seed,
        device=device,
        tensorboard_log=tensorboard_log,
        policy_kwargs=policy_kwargs,
        **kwargs,
    )
    _initialize(model, config)
    return model


def _initialize(model: Any, config: Config) -> None:
    policy = model.policy
    with torch.no_grad():
        if config.algo.name == "sac":
            actor = policy.actor
            if config.zero_init_residual:
                actor.mu.weight.zero_()
                actor.mu.bias.zero_()
            if config.log_std_init is not None and not actor.use_sde:  # state-dependent std: start at exp(init)
                actor.log_std.weight.zero_()
                actor.log_std.bias.fill_(config.log_std_init)
        elif config.zero_init_residual:
            policy.action_net.weight.zero_()
            policy.action_net.bias.zero_()


def _actor_parameters(model: Any) -> list[Any]:
    """Parameters of the actor only (frozen during the critic warm-up)."""
    policy = model.policy
    if hasattr(policy, "actor"):  # SAC
        return list(policy.actor.parameters())
    modules = [policy.mlp_extractor.policy_net, policy.action_net]
    if hasattr(policy, "lstm_actor") and not getattr(policy, "shared_lstm", False):
        modules.append(policy.lstm_actor)
    if not getattr(policy, "share_features_extractor", True):
        modules.append(policy.pi_features_extractor)
    params = [p for m in modules for p in m.parameters()]
    if isinstance(getattr(policy, "log_std", None), torch.nn.Parameter):
        params.append(policy.log_std)
    return params


def _is_recurrent(model: Any) -> bool:
    return hasattr(model.policy, "lstm_actor")


# -- the policy on raw observations -----------------------------------------------------------------------------


def _observations(observation: Any, dim: int | None) -> tuple[np.ndarray, bool]:
    """``(obs (N, d) float32, single)`` of a policy's input: one observation ``(d,)`` or a batch ``(N, d)``; a
    ValueError naming the shape (or the non-finite rows) otherwise."""
    try:
        obs = np.asarray(observation, dtype=np.float32)
    except (TypeError, ValueError) as err:
        raise ValueError(f"predict: observation is not an array of numbers ({err})") from None
    shape = f"({dim},) or (N, {dim})" if dim is not None else "(d,) or (N, d)"
    if obs.ndim not in (1, 2) or (dim is not None and obs.shape[-1] != dim) or obs.size == 0:
        raise ValueError(f"predict: observation must have shape {shape}, got {obs.shape}")
    single = obs.ndim == 1
    if single:
        obs = obs[None]
    finite = np.isfinite(obs).all(axis=1)
    if not finite.all():
        raise ValueError(f"predict: observation rows {np.flatnonzero(~finite)[:10].tolist()} are not finite")
    return obs, single


def _episode_starts(episode_start: Any, n: int) -> np.ndarray:
    if episode_start is None:
        return np.zeros(n, dtype=bool)
    starts = np.asarray(episode_start, dtype=bool)
    if starts.size != n:
        raise ValueError(f"predict: episode_start must have one entry per observation ({n}), got {starts.shape}")
    return starts.reshape(n)


class ResidualPolicy:
    """A trained model acting on the raw env: what the training env stack did, as one ``predict``.

    ``predict(obs, state, episode_start, deterministic)`` -> ``(action, state)``, for a batch ``(N, d)`` of raw
    observations (actions ``(N, 3)``) or a single one ``(d,)`` (action ``(3,)``; ``episode_start`` a bool): the
    residual transform (base action, observation extension) -> obs normalization (frozen VecNormalize statistics)
    -> ``model.predict`` -> the env action (:meth:`quad_env.wrappers.ResidualTransform.combine`); an asymmetric
    critic's inputs (``critic_dim`` entries after the actor's) are zeros, which the actor never reads. Episode
    starts reset the history, the
    recurrent state and any base state; the first call and a new batch size start every env afresh.
    ``episode_start`` None means no env starts a new episode. ``policy(obs)`` is ``predict(obs)[0]``.
    Observations of another width than ``obs_dim`` (the env's), or with NaN or inf, are a ValueError.
    """

    def __init__(self, model: Any, normalizer: Any, transform: Any, critic_dim: int = 0, obs_dim: int | None = None):
        self.model = model
        self.normalizer = normalizer
        self.transform = transform
        self.critic_dim = int(critic_dim)  # critic-only entries the model takes after the actor's (zeros here)
        self.obs_dim = obs_dim  # the raw observation's width (None: not checked)

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        obs, single = _observations(observation, self.obs_dim)
        n = obs.shape[0]
        starts = _episode_starts(episode_start, n)
        if self.transform.num_envs != n:
            ext = self.transform.start(obs)
            starts, state = np.ones(n, dtype=bool), None
        else:
            ext, _ = self.transform.advance(obs, starts)
        if self.critic_dim:  # (the actor masks them out: any value gives the same action)
            ext = np.concatenate([ext, np.zeros((n, self.critic_dim), ext.dtype)], axis=1)
        if self.normalizer is not None:
            ext = self.normalizer.normalize_obs(ext)
        residual, state = self.model.predict(ext, state=state, episode_start=starts, deterministic=deterministic)
        action = self.transform.combine(residual)
        return (action[0] if single else action), state

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        return self.predict(observation)[0]


class BaseOnlyPolicy:
    """The policy of a run whose model selection kept its base controller (:func:`selected`): the base itself,
    with :class:`ResidualPolicy`'s interface (``predict`` and ``policy(obs)``, single observations or batches, the
    same checks). ``base`` is the controller."""

    model = normalizer = None
    critic_dim = 0

    def __init__(self, base: Any, obs_dim: int | None = None):
        self.base = base
        self.obs_dim = obs_dim

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        obs, single = _observations(observation, self.obs_dim)
        starts = None if episode_start is None else _episode_starts(episode_start, obs.shape[0])
        action, state = self.base.predict(obs, state=state, episode_start=starts, deterministic=deterministic)
        action = np.asarray(action)
        return (action[0] if single else action), state

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        return self.predict(observation)[0]


def _check_env(env: Any, path: Any) -> Any:
    """The env's single observation space (a 1-d Box); a ValueError if ``env`` is not an env."""
    from gymnasium import spaces

    space = getattr(env, "single_observation_space", None) or getattr(env, "observation_space", None)
    if not isinstance(space, spaces.Box) or len(space.shape) != 1:
        raise ValueError(
            f"load_policy({str(path)!r}, env): env must be a quad_env env (gymnasium.make or make_vec of a "
            f"QuadSO3Track id), got {type(env).__name__}"
        )
    return space


def load_policy(path: str | Path, env: Any, *, trust_pickle: bool = False) -> ResidualPolicy | BaseOnlyPolicy:
    """The trained agent of a run as a policy on ``env``'s raw observations (also ``train.load_policy``; the
    leaderboard's loader, named in policy.json).

    ``path`` is a run directory, which loads ``best_model.zip`` with ``best_vecnormalize.npz`` if present, else
    ``model.zip`` with ``vecnormalize.npz`` -- or the base controller itself if the run's model selection kept it
    (:func:`selected`; a :class:`BaseOnlyPolicy`, with the same interface); or one of the run's models, with its
    statistics: ``model.zip``, ``best_model.zip`` or ``checkpoints/model_<steps>.zip``
    (``vecnormalize_<steps>.npz``). The statistics are for observation normalization only, never updated. ``env``
    is a single env (``gymnasium.make(id)``, possibly wrapped: ``predict`` takes one observation ``(d,)``) or a
    vector env (``gymnasium.make_vec(id, num_envs=N)``, :class:`quad_env.vector_env.QuadSO3TrackVectorEnv`:
    observations ``(N, d)``); either way the policy takes single observations and batches. The env gives the raw
    observations the model was trained on (not wrapped in a residual wrapper: the policy adds the base action and
    history itself). The residual base is built from the saved config for ``env`` (``Base.from_env(env,
    **base_kwargs)``: the nominal inertia of that env's task), so build one policy per env.

    Nothing in the run directory is unpickled (:mod:`train.artifacts`): the model's pickled entries are rebuilt
    from ``config.yaml``. ``trust_pickle=True`` is needed for what only unpickling can read -- an older run's
    ``.pkl`` statistics, a model whose pickled entries the config cannot rebuild -- and runs any code those files
    hold: only for files from someone you trust. Errors are ValueErrors or FileNotFoundErrors naming the file.

    Side effect: lowers ``torch.get_num_threads()`` to the run's ``torch_threads`` (default 1): these networks are
    tiny, so intra-op threads cost more in synchronization than they save, and they compete with the env's.
    """
    space = _check_env(env, path)
    run_dir, model_path, stats_path = _model_files(path)
    config = load_config(run_dir / "config.yaml")
    if torch.get_num_threads() > config.torch_threads:
        torch.set_num_threads(config.torch_threads)
    if Path(path).suffix != ".zip" and selected(run_dir) == "base":
        from quad_env.wrappers import make_base

        return BaseOnlyPolicy(make_base(config.residual.base, env, config.residual.base_kwargs), space.shape[0])
    if not model_path.exists():
        raise FileNotFoundError(f"{model_path}: no such model (training not finished?)")
    transform = make_residual_transform(config, env)
    raw_dim, extra = space.shape[0], critic_dim(config)
    obs_space, action_space = _model_spaces(transform, space, extra)

    def check_inputs(shape: tuple[int, ...] | None) -> None:
        if shape is not None and (raw_dim + transform.extra_dim + extra,) != shape:
            raise ValueError(
                f"{run_dir}: the model takes {shape[0]} inputs, the env gives {raw_dim} (+ {transform.extra_dim} "
                f"from the residual options, + {extra} critic-only); was it trained with other env options "
                "(privileged), or is the env already wrapped in a residual wrapper?"
            )

    check_inputs(stored_shape(model_path, "observation_space"))  # (before loading: the clearer message)
    model = _load_run_model(config, model_path, obs_space, action_space, trust_pickle=trust_pickle, device="cpu")
    check_inputs(tuple(model.observation_space.shape))
    normalizer = Normalizer.load(stats_path, trust_pickle) if stats_path.exists() else None
    if normalizer is None and (config.normalize.obs or config.normalize.reward):
        raise FileNotFoundError(f"{run_dir}: {stats_path.name} is missing")
    return ResidualPolicy(model, normalizer, transform, extra, raw_dim)


def _model_spaces(transform: Any, raw_space: Any, extra: int) -> tuple[Any, Any]:
    """The observation and action spaces the model of a run was trained on, for a raw env of ``raw_space``: the
    residual transform's (the critic-only entries unbounded: the actor never reads them)."""
    from gymnasium import spaces

    obs = transform.observation_space(raw_space)
    if extra:
        low = np.concatenate([obs.low, np.full(extra, -np.inf, np.float32)])
        high = np.concatenate([obs.high, np.full(extra, np.inf, np.float32)])
        obs = spaces.Box(low, high, dtype=np.float32)
    return obs, spaces.Box(-1.0, 1.0, (transform.action_dim,), np.float32)


def _load_run_model(
    config: Config, path: Path, obs_space: Any, action_space: Any, *, trust_pickle: bool, **kwargs: Any
) -> Any:
    """The run's SB3 model in ``path``, its pickled entries rebuilt from ``config`` (:func:`train.artifacts.
    load_model`)."""
    cls = algorithm_class(config.algo.name)
    policy_kwargs = sb3_policy_kwargs(config)
    if config.privileged_critic:
        from train.policies import AsymmetricActorCriticPolicy

        policy_class: Any = AsymmetricActorCriticPolicy
        policy_kwargs["actor_dim"] = obs_space.shape[0] - critic_dim(config)
    else:
        policy_class = cls.policy_aliases.get(config.algo.policy, None)
        if policy_class is None:
            raise ValueError(f"{path}: algo.policy {config.algo.policy!r} is not a policy of {cls.__name__}")
    algo_kwargs = sb3_algo_kwargs(config)
    if config.algo.name == "sac":  # (SB3's off-policy constructor adds it)
        policy_kwargs["use_sde"] = bool(algo_kwargs.get("use_sde", False))
    return load_model(cls, path, policy_class=policy_class, policy_kwargs=policy_kwargs, algo_kwargs=algo_kwargs,
                      observation_space=obs_space, action_space=action_space, trust_pickle=trust_pickle,
                      **kwargs)  # fmt: skip


def selected(run_dir: str | Path) -> str:
    """What a run ships: ``"model"`` (its best model) or ``"base"`` (no evaluation of a residual run beat its base
    controller on the validation seeds, so the run's policy is the base itself); from evaluations.json."""
    path = Path(run_dir) / "evaluations.json"
    try:
        evaluations = read_json(path)
    except FileNotFoundError:
        return "model"
    choice = evaluations.get("selected", "model") if isinstance(evaluations, dict) else None
    if choice not in ("model", "base"):
        raise ValueError(f"{path}: 'selected' must be 'model' or 'base', got {choice!r}")
    return choice


def _stats_for(model: Path) -> Path:
    """The normalization statistics of a model file: ``.npz``, or an older run's ``.pkl`` if only that exists."""
    stem = model.stem.replace("model", "vecnormalize", 1)
    npz = model.with_name(stem + NORMALIZER_SUFFIX)
    pkl = model.with_name(stem + ".pkl")
    return pkl if not npz.exists() and pkl.exists() else npz


def _model_files(path: str | Path) -> tuple[Path, Path, Path]:
    """``(run directory, model, its normalization statistics)`` that :func:`load_policy` loads for ``path``."""
    given = path = Path(path)
    if path.suffix != ".zip":  # a run directory: its best model if it has one, else its final model
        if not path.is_dir():
            what = "no such file or directory" if not path.exists() else "neither a run directory nor a model .zip"
            raise FileNotFoundError(
                f"{given}: {what}; load_policy takes a run directory or its model.zip, best_model.zip or "
                "checkpoints/model_<steps>.zip"
            )
        path = path / "best_model.zip" if (path / "best_model.zip").exists() else path / "model.zip"
    if "model" not in path.stem:
        raise ValueError(f"{path}: a run's models are model.zip, best_model.zip and checkpoints/model_<steps>.zip")
    run_dir = path.parent.parent if path.parent.name == "checkpoints" else path.parent
    if not (run_dir / "config.yaml").is_file():
        raise FileNotFoundError(f"{given}: not in a run directory ({run_dir / 'config.yaml'} not found)")
    return run_dir, path, _stats_for(path)


# -- evaluation, checkpoints, warm-up ---------------------------------------------------------------------------


class TrainingMonitor(BaseCallback):
    """Evaluates every ``eval.freq`` env steps (and at the start and the end), saves the best model, writes
    checkpoints every ``checkpoint_freq`` steps, and freezes the actor for the first ``critic_warmup_steps``.

    Evaluations and checkpoints happen at the start of a rollout, i.e. right after a policy update.
    ``on_evaluation(record, best)``, if given, is called after each evaluation is recorded and written (the new
    record, and the best so far, restored ones included): how a sweep reports to its scheduler.
    """

    def __init__(
        self,
        config: Config,
        run_dir: Path,
        state: dict[str, Any] | None = None,
        on_evaluation: Callable[[dict[str, Any], dict[str, Any] | None], None] | None = None,
    ):
        super().__init__(verbose=0)
        self.config = config
        self.run_dir = run_dir
        self.on_evaluation = on_evaluation  # (record, best so far), after each evaluation is recorded
        state = state or {}
        self.records: list[dict[str, Any]] = list(state.get("records", []))
        self.best: dict[str, Any] | None = state.get("best")
        self.last_eval = int(state.get("last_eval", -1))
        self.last_checkpoint = int(state.get("last_checkpoint", 0))
        self.frozen = False
        self.base_score: dict[str, Any] | None = state.get("base")
        self._base_results: dict[str, Any] | None = None  # the base's validation results (evaluated once)
        self.objective = validation_objective(config)
        self.eval_env = None if self.objective is not None else make_native_env(config, config.eval.episodes)
        self.wall_start = time.time() - float(state.get("wall_time", 0.0))

    # callbacks

    def _on_training_start(self) -> None:
        self._update_warmup()

    def _on_rollout_start(self) -> None:
        self._update_warmup()
        steps = self.num_timesteps
        if steps // self.config.eval.freq > self.last_eval // self.config.eval.freq:
            self.evaluate()
        if steps > 0 and steps // self.config.checkpoint_freq > self.last_checkpoint // self.config.checkpoint_freq:
            self.checkpoint()

    def _on_step(self) -> bool:
        return True

    def _on_training_end(self) -> None:
        if self.last_eval != self.num_timesteps:
            self.evaluate()

    # warm-up

    def _update_warmup(self) -> None:
        freeze = self.num_timesteps < self.config.critic_warmup_steps
        if freeze != self.frozen:
            for p in _actor_parameters(self.model):
                p.requires_grad_(not freeze)
            self.frozen = freeze

    # evaluation

    def evaluate(self) -> dict[str, Any]:
        """Evaluate the current policy on the validation episodes; record, log, save the best model.

        With a suite (``env.suite``), the policy runs on every training task with validation seeds, all tasks in
        lockstep (:meth:`quad_env.benchmark.SuiteObjective.run_together`, one policy over a
        :class:`train.envs.TaskMixVectorEnv` of the tasks' envs), and is scored by the leaderboard's score
        (:class:`quad_env.benchmark.SuiteObjective`), and so is the residual's base once; the best model is the
        lowest score. Without one, the lowest IQM of the IAE on the training task."""
        record = self._evaluate_suite() if self.objective is not None else self._evaluate_task()
        record["wall_time"] = time.time() - self.wall_start
        self.records.append(record)
        self.last_eval = record["steps"]
        key = _selection_key(record)
        for name, value in record.items():
            if isinstance(value, float):
                self.logger.record(f"eval/{name}", value)
        if self.best is None or record[key] < self.best[key]:
            self.best = {"steps": record["steps"], key: record[key]}
            _save_model(self.model, self.run_dir / "best_model.zip")
            _save_normalizer(self.model.get_vec_normalize_env(), self.run_dir / _BEST_STATS)
        self.write_curve()
        if self.on_evaluation is not None:
            self.on_evaluation(record, self.best)
        return record

    def _policy_for(self, env: Any) -> ResidualPolicy:
        transform = make_residual_transform(self.config, env)
        return ResidualPolicy(self.model, self.model.get_vec_normalize_env(), transform, critic_dim(self.config))

    def _evaluate_task(self) -> dict[str, Any]:
        from quad_env.evaluation import aggregate, episode_metrics, rollout

        r = rollout(self.eval_env, self._policy_for(self.eval_env), seed=self.config.eval.seed)
        summary = aggregate(episode_metrics(r, transient=min(1.0, 0.5 * float(r.time[-1]))))
        return {
            "steps": int(self.num_timesteps),
            "iae_iqm": summary["iae_iqm"],
            "iae_mean": summary["iae_mean"],
            "mean_reward": float(np.mean(np.sum(np.where(r.alive, r.reward, 0.0), axis=0))),
            "failure_rate": summary["failure_rate"],
        }

    def _evaluate_suite(self) -> dict[str, Any]:
        from train.envs import TaskMixVectorEnv

        objective = self.objective
        results = {"agent": objective.run_together(lambda envs: self._policy_for(TaskMixVectorEnv(envs)))}
        res = self.config.residual
        if res is not None:
            if self._base_results is None:
                self._base_results = objective.run(res.base, res.base_kwargs, "base")
            results["base"] = self._base_results
        scores = objective.scores(results, intervals=False)["scores"]
        record = {
            "steps": int(self.num_timesteps),
            "score": float(scores["agent"]["overall"]),
            "tasks": {t: float(v) for t, v in scores["agent"]["tasks"].items()},
            "failure_rate": float(np.mean([r["aggregate"]["failure_rate"] for r in results["agent"].values()])),
        }
        if res is not None:
            record["base_score"] = float(scores["base"]["overall"])
            self.base_score = {"score": record["base_score"], "tasks": scores["base"]["tasks"]}
        return record

    def write_curve(self) -> None:
        _write_json(self.run_dir / "evaluations.json", self.evaluations())
        _plot_curve(self.records, self.run_dir / "learning_curve.png", self.config)

    def evaluations(self) -> dict[str, Any]:
        ev = self.config.eval
        out = {"seed": ev.seed, "episodes": ev.episodes, "best": self.best, "evaluations": self.records}
        if self.objective is not None:
            out["suite"] = self.objective.suite.suite
            out["reference"] = self.objective.suite.reference
            out["base"] = self.base_score
            out["selected"] = self.selection()
        return out

    def selection(self) -> str:
        """``"base"`` when a residual run's best evaluation does not beat its base's score (then the run's
        policy is the base controller: :func:`load_policy`), else ``"model"``."""
        if self.best is None or self.base_score is None or "score" not in self.best:
            return "model"
        return "model" if self.best["score"] < self.base_score["score"] else "base"

    # checkpoints

    def checkpoint(self) -> None:
        steps = int(self.num_timesteps)
        ckpt = self.run_dir / _CKPT
        model, stats = f"model_{steps}.zip", f"vecnormalize_{steps}{NORMALIZER_SUFFIX}"
        _save_model(self.model, ckpt / model)
        _save_normalizer(self.model.get_vec_normalize_env(), ckpt / stats)
        latest: dict[str, Any] = {
            "steps": steps,
            "model": model,
            "vecnormalize": stats,
            "replay_buffer": None,
            "records": self.records,
            "best": self.best,
            "base": self.base_score,
            "last_eval": self.last_eval,
            "wall_time": time.time() - self.wall_start,
        }
        if getattr(self.model, "replay_buffer", None) is not None:
            latest["replay_buffer"] = "replay_buffer.npz"
            save_replay_buffer(self.model.replay_buffer, ckpt / "replay_buffer.npz")
        if self.best is not None:
            for name in ("best_model.zip", _BEST_STATS):
                atomic_write(ckpt / name, (self.run_dir / name).read_bytes())
        self.last_checkpoint = steps
        _write_json(ckpt / "latest.json", latest)


def _selection_key(record: Mapping[str, Any]) -> str:
    """What model selection minimizes: the suite score if the evaluation has one, else the IQM of the IAE."""
    return "score" if "score" in record else "iae_iqm"


def validation_objective(config: Config) -> Any:
    """The leaderboard's score on the training suite's tasks with the validation seeds (None without a suite):
    :class:`quad_env.benchmark.SuiteObjective` with ``eval.episodes`` per task, task ``k`` seeded
    ``eval.seed + SEED_STRIDE k + i``."""
    suite = config.env.loaded_suite()
    if suite is None:
        return None
    from quad_env.benchmark import SuiteObjective

    return SuiteObjective(suite, config.env.suite_tasks(), episodes=config.eval.episodes, seed_offset=config.eval.seed,
                          allowed_seeds=seeds.RANGES["validation"])  # fmt: skip


def _plot_curve(records: list[dict[str, Any]], path: Path, config: Config) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    steps = [r["steps"] for r in records]
    fig = Figure(figsize=(8, 3.2), layout="constrained")
    FigureCanvasAgg(fig)
    ax1, ax2 = fig.subplots(1, 2)
    if records and "score" in records[0]:
        ax1.plot(steps, [r["score"] for r in records], "o-", label="agent")
        if "base_score" in records[-1]:
            ax1.axhline(records[-1]["base_score"], color="k", ls="--", lw=1, label="base")
        ax1.set(xlabel="env steps", ylabel="score (reference = 1)", title=f"{config.name}: validation score")
        ax1.legend()
        for task in records[0]["tasks"]:
            ax2.plot(steps, [r["tasks"][task] for r in records], ".-", label=task)
        ax2.set(xlabel="env steps", ylabel="task score", title=f"{config.eval.episodes} episodes per task")
        ax2.set_yscale("log")
        ax2.legend(fontsize=6, ncol=2)
    else:
        ax1.plot(steps, [r["iae_iqm"] for r in records], "o-", label="IQM")
        ax1.plot(steps, [r["iae_mean"] for r in records], "s--", alpha=0.6, label="mean")
        if all(r["iae_iqm"] > 0 and r["iae_mean"] > 0 for r in records):
            ax1.set_yscale("log")
        ax1.set(xlabel="env steps", ylabel="IAE of e(R_d, R) (s)", title=f"{config.name} ({config.algo.name})")
        ax1.legend()
        ax2.plot(steps, [r["mean_reward"] for r in records], "o-")
        ax2.set(xlabel="env steps", ylabel="mean episode reward", title=f"{config.eval.episodes} validation episodes")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    atomic_write(path, buf.getvalue())


# -- training ---------------------------------------------------------------------------------------------------


def check_device(device: str) -> str:
    """``device`` if torch can use it here (``auto``, ``cpu``, ``cuda``, ``cuda:N``, ``mps``); else a ValueError
    naming it (SB3 itself would fail late, or fall back to the CPU without a word)."""
    if device == "auto":
        return device
    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError, ValueError):
        raise ValueError(f"--device {device!r}: not a torch device; use cpu, cuda, cuda:N, mps or auto") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"--device {device!r}: CUDA is not available here (torch.cuda.is_available() is False)")
    if dev.type == "cuda" and dev.index is not None and dev.index >= torch.cuda.device_count():
        raise ValueError(f"--device {device!r}: there are {torch.cuda.device_count()} CUDA devices")
    if dev.type == "mps" and not torch.backends.mps.is_available():
        raise ValueError(f"--device {device!r}: MPS is not available here")
    if dev.type not in ("cpu", "cuda", "mps"):
        raise ValueError(f"--device {device!r}: the trainer runs on cpu, cuda or mps")
    return device


def rollout_size(config: Config) -> int | None:
    """Env steps (summed over envs) that SB3 collects between two checks of the step budget: PPO and
    RecurrentPPO ``n_steps * n_envs``, SAC ``train_freq * n_envs`` (None for a ``train_freq`` in episodes). A run
    ends at the first multiple of it at or above ``n_timesteps``."""
    if config.algo.name in ("ppo", "recurrent_ppo"):
        return int(config.algo.get("n_steps")) * config.env.n_envs
    freq = config.algo.get("train_freq")
    count, unit = (freq, "step") if isinstance(freq, int) else freq
    return int(count) * config.env.n_envs if unit == "step" else None


def whole_rollouts(config: Config) -> tuple[Config, str | None]:
    """``config`` with ``n_timesteps`` rounded up to what SB3 will train (whole rollouts, :func:`rollout_size`),
    and a note saying so (None if nothing changed)."""
    size = rollout_size(config)
    if not size or config.n_timesteps % size == 0:
        return config, None
    steps = -(-config.n_timesteps // size) * size
    what = "n_steps" if config.algo.name != "sac" else "train_freq"
    note = (
        f"n_timesteps {config.n_timesteps} rounded up to {steps}: SB3 trains whole rollouts of "
        f"{what} * env.n_envs = {size} env steps"
    )
    return config.replace(n_timesteps=steps), note


def _note(message: str) -> None:
    print(f"note: {message}", file=sys.stderr)


def _run_dir(config: Config) -> Path:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    base = Path(config.output) / f"{config.name}-{config.algo.name}-seed{config.seed}-{stamp}"
    path, i = base, 1
    while path.exists():
        path, i = Path(f"{base}-{i}"), i + 1
    return path


def _policy_json(config: Config) -> dict[str, Any]:
    import quad_env

    return {
        "loader": POLICY_LOADER,
        "algo": config.algo.name,
        "policy": config.algo.policy,
        "residual": None if config.residual is None else config.residual.model_dump(mode="json"),
        "env_id": config.env.id,
        "env_kwargs": config.env.model_dump(mode="json")["kwargs"],
        "quad_env_version": quad_env.__version__,
    }


_BEFORE_CHECKPOINT = ("evaluations.json", "learning_curve.png", "best_model.zip", _BEST_STATS, "best_vecnormalize.pkl")
"""What a run writes before its first checkpoint (besides config.yaml, policy.json and tb/)."""


def _resumable(run_dir: Path) -> bool:
    """Whether ``run_dir`` holds a run that got somewhere: a checkpoint (``--resume``) or a final model."""
    return (run_dir / _CKPT / "latest.json").is_file() or (run_dir / "model.zip").is_file()


def _claim_run_dir(run_dir: Path, config: Config) -> str | None:
    """Give ``run_dir`` its ``config.yaml`` and ``policy.json``; a note if it reuses a stopped run's directory.

    A new directory appears atomically with both files (built under a temporary name, then renamed), so a kill
    leaves either no run directory or a complete start. A directory holding a run that stopped before its first
    checkpoint (nothing to resume) is reused: its partial outputs are removed, but its TensorBoard logs are kept as
    ``tb/stopped-<k>/``. One with a checkpoint or a final model is refused.
    """
    files = {"config.yaml": dump_config(config), "policy.json": json.dumps(_policy_json(config), indent=2) + "\n"}
    if (run_dir / "config.yaml").exists():
        if _resumable(run_dir):
            raise FileExistsError(f"{run_dir} already holds a run; use --resume {run_dir} or another --out")
        for name in _BEFORE_CHECKPOINT:
            (run_dir / name).unlink(missing_ok=True)
        for leftover in run_dir.glob(".*.tmp"):  # an atomic write cut short by a kill
            leftover.unlink()
        shutil.rmtree(run_dir / _CKPT, ignore_errors=True)  # no latest.json: an unfinished first checkpoint
        _set_aside_logs(run_dir / "tb")
        write_atomic_many([(run_dir / name, text) for name, text in files.items()])
        return f"{run_dir} held a run that stopped before its first checkpoint; training it afresh there"
    if run_dir.is_dir() and any(run_dir.iterdir()):  # an existing directory of other files: add the run's
        write_atomic_many([(run_dir / name, text) for name, text in files.items()])
        return None
    run_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=run_dir.parent, prefix=f".{run_dir.name}.", suffix=".tmp"))
    try:
        umask = os.umask(0)
        os.umask(umask)
        tmp.chmod(0o777 & ~umask)  # (mkdtemp makes 0700; mkdir would not)
        for name, text in files.items():
            atomic_write(tmp / name, text)
        os.rename(tmp, run_dir)  # atomic; replaces an empty directory, fails on a non-empty one
    except OSError as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        if run_dir.exists():
            raise FileExistsError(f"{run_dir} appeared while the run was being created; use another --out") from exc
        raise
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return None


def _set_aside_logs(tb: Path) -> None:
    """Move the TensorBoard logs of a stopped attempt (``tb/run_*``) to ``tb/stopped-<k>/`` (SB3 would append the
    new run's to them)."""
    logs = sorted(tb.glob("run_*"))
    if not logs:
        return
    k = 1
    while (tb / f"stopped-{k}").exists():
        k += 1
    (tb / f"stopped-{k}").mkdir()
    for path in logs:
        path.rename(tb / f"stopped-{k}" / path.name)


def _learn(model: Any, config: Config, monitor: TrainingMonitor, callbacks: Sequence[Any], progress_bar: bool) -> None:
    remaining = max(config.n_timesteps - model.num_timesteps, 0)
    model.learn(
        total_timesteps=remaining,
        callback=CallbackList([monitor, *callbacks]),
        reset_num_timesteps=False,
        progress_bar=progress_bar,
        tb_log_name="run",
    )


def _finish(model: Any, config: Config, run_dir: Path, monitor: TrainingMonitor) -> None:
    """Final model and statistics, a last checkpoint (so that ``--resume --timesteps`` extends the run), and the
    step count that ran in config.yaml if it differs from ``n_timesteps`` (a SAC ``train_freq`` in episodes, a
    resumed run already past a lowered target)."""
    _save_model(model, run_dir / "model.zip")
    _save_normalizer(model.get_vec_normalize_env(), run_dir / f"vecnormalize{NORMALIZER_SUFFIX}")
    if monitor.last_checkpoint != model.num_timesteps or not (run_dir / _CKPT / "latest.json").exists():
        monitor.checkpoint()
    if model.num_timesteps != config.n_timesteps:
        atomic_write(run_dir / "config.yaml", dump_config(config.replace(n_timesteps=int(model.num_timesteps))))


def train(
    config: Config,
    run_dir: str | Path | None = None,
    *,
    device: str = "cpu",
    progress_bar: bool = True,
    callbacks: Sequence[Any] = (),
    note: Callable[[str], None] = _note,
    on_evaluation: Callable[[dict[str, Any], dict[str, Any] | None], None] | None = None,
) -> Path:
    """Train ``config`` into ``run_dir`` (default: a new dir under ``config.output``); returns the run dir.

    ``device`` is checked (:func:`check_device`) before anything is written; ``n_timesteps`` is rounded up to
    whole rollouts (:func:`whole_rollouts`), and config.yaml records the rounded count. ``callbacks``: extra SB3
    callbacks; ``note``: receives the one-line notes (rounding, a reused directory; default: stderr);
    ``on_evaluation``: see :class:`TrainingMonitor`."""
    check_device(device)
    config, rounded = whole_rollouts(config)
    set_threads(config)
    run_dir = Path(run_dir) if run_dir is not None else _run_dir(config)
    reused = _claim_run_dir(run_dir, config)
    for message in (rounded, reused):
        if message:
            note(message)
    env = make_training_env(config)
    model = build_model(config, env, tensorboard_log=str(run_dir / "tb"), device=device)
    monitor = TrainingMonitor(config, run_dir, on_evaluation=on_evaluation)
    _train_and_close(model, config, monitor, env, run_dir, callbacks, progress_bar)
    return run_dir


def _train_and_close(
    model: Any, config: Config, monitor: Any, env: Any, run_dir: Path, callbacks: Any, progress_bar: bool
) -> None:
    """Learn, write the final files, and close the training and evaluation envs whatever happens."""
    try:
        _learn(model, config, monitor, callbacks, progress_bar)
        _finish(model, config, run_dir, monitor)
    finally:
        env.close()
        if monitor.eval_env is not None:
            monitor.eval_env.close()


class _Latest(pydantic.BaseModel):
    """``checkpoints/latest.json``: what ``--resume`` starts from (the trainer's other keys are kept as they are)."""

    model_config = pydantic.ConfigDict(extra="allow")

    steps: pydantic.NonNegativeInt
    model: str
    vecnormalize: str
    replay_buffer: str | None = None
    records: list[dict[str, Any]]
    best: dict[str, Any] | None
    base: dict[str, Any] | None = None
    last_eval: int
    wall_time: float = 0.0


def _read_latest(ckpt: Path) -> _Latest:
    path = ckpt / "latest.json"
    try:
        latest = _Latest.model_validate(read_json(path))
    except FileNotFoundError:
        raise FileNotFoundError(f"{ckpt.parent}: no checkpoint to resume from ({path})") from None
    except pydantic.ValidationError as err:
        problems = "; ".join(f"{'.'.join(map(str, e['loc'])) or 'document'}: {e['msg']}" for e in err.errors())
        raise ValueError(f"{path}: {problems}") from None
    for name in ("model", "vecnormalize", "replay_buffer"):
        if getattr(latest, name) is not None:
            inside(ckpt, getattr(latest, name), f"{path}: {name}")
    return latest


def resume(
    run_dir: str | Path,
    *,
    n_timesteps: int | None = None,
    device: str = "cpu",
    progress_bar: bool = True,
    callbacks: Sequence[Any] = (),
    note: Callable[[str], None] = _note,
    on_evaluation: Callable[[dict[str, Any], dict[str, Any] | None], None] | None = None,
    trust_pickle: bool = False,
) -> Path:
    """Continue the run in ``run_dir`` from its latest checkpoint up to its ``n_timesteps`` (or the given one,
    rounded up to whole rollouts).

    The model's weights, its optimizer state, the VecNormalize statistics, the replay buffer (SAC), the step count
    and the evaluations so far come from the checkpoint; the episodes after it are fresh (SB3 saves neither the
    env state nor the random streams), so the result is not bit-identical to an uninterrupted run's. A run that
    stopped before its first checkpoint is trained again from step 0 in the same directory. ``callbacks``,
    ``note`` and ``on_evaluation`` as for :func:`train`. The files named in ``latest.json`` must lie inside the
    run; nothing is unpickled unless ``trust_pickle`` (an older run's ``.pkl`` files; see :func:`load_policy`).
    """
    check_device(device)
    run_dir = Path(run_dir)
    config = load_config(run_dir / "config.yaml")
    if n_timesteps is not None and n_timesteps != config.n_timesteps:
        config = config.replace(n_timesteps=n_timesteps)
    ckpt = run_dir / _CKPT
    if not _resumable(run_dir):
        return train(config, run_dir, device=device, progress_bar=progress_bar, callbacks=callbacks, note=note,
                     on_evaluation=on_evaluation)  # fmt: skip
    latest = _read_latest(ckpt)
    config, rounded = whole_rollouts(config)
    if rounded:
        note(rounded)
    set_threads(config)
    steps = latest.steps
    stats = Normalizer.load(ckpt / latest.vecnormalize, trust_pickle)
    env = make_training_env(config)  # the statistics, in a fresh env
    stats.apply_to(env, ckpt / latest.vecnormalize)
    env.training = True
    model_path = ckpt / latest.model
    model = _load_run_model(config, model_path, env.observation_space, env.action_space, trust_pickle=trust_pickle,
                            env=env, device=device, tensorboard_log=str(run_dir / "tb"))  # fmt: skip
    if latest.replay_buffer:
        load_replay_buffer(model, ckpt / latest.replay_buffer, trust_pickle)
    if model.num_timesteps != steps:
        raise ValueError(f"{model_path}: num_timesteps {model.num_timesteps} != checkpoint {steps}")
    atomic_write(run_dir / "config.yaml", dump_config(config))
    # Fresh episodes after the checkpoint (SB3 does not save the env state); seeded, in the training range.
    set_random_seed(config.seed + steps)
    env.seed(config.seed)
    model._last_obs = None
    model._last_episode_starts = np.ones(config.env.n_envs, dtype=bool)
    # Back to the checkpoint's best model (a later one came from the lost part of the run).
    for name in ("best_model.zip", _BEST_STATS, "best_vecnormalize.pkl"):
        if (ckpt / name).exists():
            atomic_write(run_dir / name, (ckpt / name).read_bytes())
        elif latest.best is None or name != "best_model.zip":
            (run_dir / name).unlink(missing_ok=True)
    state = {
        "records": [r for r in latest.records if r.get("steps", 0) <= steps],
        "best": latest.best,
        "base": latest.base,
        "last_eval": latest.last_eval,
        "last_checkpoint": steps,
        "wall_time": latest.wall_time,
    }
    monitor = TrainingMonitor(config, run_dir, state, on_evaluation)
    monitor.write_curve()
    _train_and_close(model, config, monitor, env, run_dir, callbacks, progress_bar)
    return run_dir


# -- CLI --------------------------------------------------------------------------------------------------------


def build_parser(algo: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=f"python -m train.{algo}",
        description=f"Train {ALGORITHMS[algo][1]} on a quad_env task from a YAML config (see train.config).",
    )
    p.add_argument("config", nargs="?", help="YAML config (optional with --resume: the run's config.yaml is used)")
    first, stop = seeds.RANGES["training"].start, seeds.RANGES["training"].stop
    p.add_argument("--seed", type=int, help=f"training seed base ({first}-{stop - 1}); overrides the config's seed")
    p.add_argument("--out", help="run directory (default: <output>/<name>-<algo>-seed<seed>-<timestamp>)")
    p.add_argument("--timesteps", type=int, help="total env steps, rounded up to whole rollouts; overrides n_timesteps")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override, e.g. algo.gamma=0.98")
    p.add_argument("--resume", metavar="RUN_DIR", help="continue RUN_DIR from its latest checkpoint")
    p.add_argument("--device", default="cpu", help="torch device: cpu (default), cuda, cuda:N, mps, auto")
    p.add_argument("--no-progress-bar", action="store_true", help="no progress bar")
    p.add_argument(
        "--trust-pickle",
        action="store_true",
        help="with --resume: also load an older run's pickled files (.pkl), which runs any code they hold; only for "
        "runs from someone you trust",
    )
    return p


def main(algo: str, argv: Sequence[str] | None = None) -> int:
    """The CLI of ``train.<algo>``: 0 on success; 2 and one ``error:`` line on bad input; 130 and one line saying
    how to resume after Ctrl-C."""
    args = build_parser(algo).parse_args(argv)
    run_dir: Path | None = None
    try:
        check_device(args.device)
        if args.resume:
            if args.seed is not None or args.set or args.out:
                raise ValueError("--resume continues a run as configured; --seed, --set and --out do not apply")
            run_dir = Path(args.resume)
            saved = load_config(run_dir / "config.yaml", algo=algo)
            if args.config:
                given = load_config(args.config, algo=algo).to_dict()
                diff = [k for k, v in saved.to_dict().items() if k != "n_timesteps" and given.get(k) != v]
                if diff:
                    raise ValueError(f"CONFIG differs from the run's config.yaml in: {', '.join(diff)}")
            set_threads(saved)
            resume(run_dir, n_timesteps=args.timesteps, device=args.device, progress_bar=not args.no_progress_bar,
                   trust_pickle=args.trust_pickle)  # fmt: skip
        else:
            if not args.config:
                raise ValueError("CONFIG is required (or --resume RUN_DIR)")
            if args.trust_pickle:
                raise ValueError("--trust-pickle applies to --resume only (a new run writes no pickle)")
            overrides = list(args.set)
            if args.seed is not None:
                overrides.append(f"seed={args.seed}")
            if args.timesteps is not None:
                overrides.append(f"n_timesteps={args.timesteps}")
            config = load_config(args.config, algo=algo, overrides=overrides)
            set_threads(config)
            run_dir = Path(args.out) if args.out else _run_dir(config)
            train(config, run_dir, device=args.device, progress_bar=not args.no_progress_bar)
    except (ValueError, FileNotFoundError, FileExistsError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        if run_dir is not None and (run_dir / "config.yaml").is_file():
            resume_cmd = f"python -m train.{algo} --resume {run_dir}"
            print(f"interrupted: {resume_cmd} continues the run from its latest checkpoint", file=sys.stderr)
        else:
            print("interrupted before the run directory was created: nothing to resume", file=sys.stderr)
        return 130
    try:
        print(summary(run_dir))
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


def summary(run_dir: Path) -> str:
    """The run's outcome in one or two lines: its best evaluation, and what model selection ships."""
    evaluations = read_json(run_dir / "evaluations.json")
    if not isinstance(evaluations, dict):
        raise ValueError(f"{run_dir / 'evaluations.json'}: not an evaluations document")
    best = evaluations.get("best") or {}
    if "score" not in best:
        return f"run: {run_dir}  best IQM IAE {best.get('iae_iqm', float('nan')):.4f} at {best.get('steps')} steps"
    line = f"run: {run_dir}  best validation score {best['score']:.4f} at {best['steps']} steps"
    base = evaluations.get("base")
    if base is None:
        return line
    line += f" (base {base['score']:.4f})"
    if evaluations.get("selected") == "base":
        line += "\nno evaluation beat the base controller: the run's policy is the base (load_policy returns it)"
    return line


def set_threads(config: Config) -> None:
    """``torch.set_num_threads(torch_threads)`` and the env kernels' threads (``numba_threads``)."""
    torch.set_num_threads(config.torch_threads)
    set_num_threads(config.numba_threads)
