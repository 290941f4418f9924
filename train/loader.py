"""A trained run as a policy on the raw env: :func:`load_policy`, the leaderboard's loader (named in policy.json as
``train.common:load_policy``), and the policies it returns.

:class:`ResidualPolicy` does what the training env stack did, as one ``predict``: the residual transform (base
action, observation extension), normalization (frozen statistics), the model's deterministic action, combination
and clipping; the training monitor evaluates the same object (:class:`train.monitor.TrainingMonitor`), so the
learning curve measures exactly what the leaderboard will. :class:`BaseOnlyPolicy` is a run whose model selection
kept its base controller. Both have SB3's ``predict`` on single observations and batches, with the same checks
(:class:`RawPolicy`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from train.artifacts import Normalizer, stored_shape
from train.config import load_config
from train.env_stack import critic_dim, make_residual_transform
from train.model import load_run_model
from train.runs import model_files, selected

__all__ = ["BaseOnlyPolicy", "RawPolicy", "ResidualPolicy", "load_policy"]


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
    """``episode_start`` as ``(n,)`` bool; a ValueError unless it has one entry per observation."""
    starts = np.asarray(episode_start, dtype=bool)
    if starts.size != n:
        raise ValueError(f"predict: episode_start must have one entry per observation ({n}), got {starts.shape}")
    return starts.reshape(n)


class RawPolicy:
    """SB3's ``predict(obs, state, episode_start, deterministic) -> (action, state)`` on raw observations, for a
    batch ``(N, d)`` (actions ``(N, 3)``) or a single one ``(d,)`` (action ``(3,)``; ``episode_start`` a bool);
    ``policy(obs)`` is ``predict(obs)[0]``. Observations of another width than ``obs_dim`` (the env's; None: not
    checked), or with NaN or inf, are a ValueError; so is an ``episode_start`` without one entry per observation.
    A subclass acts on the batch in :meth:`act`."""

    obs_dim: int | None = None

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        obs, single = _observations(observation, self.obs_dim)
        starts = None if episode_start is None else _episode_starts(episode_start, obs.shape[0])
        action, state = self.act(obs, state, starts, deterministic)
        return (action[0] if single else action), state

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        return self.predict(observation)[0]

    def act(
        self, obs: np.ndarray, state: Any, episode_start: np.ndarray | None, deterministic: bool
    ) -> tuple[np.ndarray, Any]:
        """``(actions (N, 3), state)`` for the checked batch ``obs`` (N, d) float32; ``episode_start`` (N,) bool
        or None (no env starts a new episode)."""
        raise NotImplementedError


class ResidualPolicy(RawPolicy):
    """A trained model acting on the raw env: what the training env stack did, as one ``predict``
    (:class:`RawPolicy`).

    The residual transform (base action, observation extension) -> obs normalization (frozen VecNormalize
    statistics) -> ``model.predict`` -> the env action (:meth:`quad_env.wrappers.ResidualTransform.combine`); an
    asymmetric critic's inputs (``critic_dim`` entries after the actor's) are zeros, which the actor never reads.
    Episode starts reset the history, the recurrent state and any base state; the first call and a new batch size
    start every env afresh.
    """

    def __init__(self, model: Any, normalizer: Any, transform: Any, critic_dim: int = 0, obs_dim: int | None = None):
        self.model = model
        self.normalizer = normalizer
        self.transform = transform
        self.critic_dim = int(critic_dim)  # critic-only entries the model takes after the actor's (zeros here)
        self.obs_dim = obs_dim  # the raw observation's width (None: not checked)

    def act(
        self, obs: np.ndarray, state: Any, episode_start: np.ndarray | None, deterministic: bool
    ) -> tuple[np.ndarray, Any]:
        n = obs.shape[0]
        starts = np.zeros(n, dtype=bool) if episode_start is None else episode_start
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
        return self.transform.combine(residual), state


class BaseOnlyPolicy(RawPolicy):
    """The policy of a run whose model selection kept its base controller (:func:`train.runs.selected`): the base
    itself, with :class:`ResidualPolicy`'s interface (:class:`RawPolicy`). ``base`` is the controller."""

    model = normalizer = None
    critic_dim = 0

    def __init__(self, base: Any, obs_dim: int | None = None):
        self.base = base
        self.obs_dim = obs_dim

    def act(
        self, obs: np.ndarray, state: Any, episode_start: np.ndarray | None, deterministic: bool
    ) -> tuple[np.ndarray, Any]:
        action, state = self.base.predict(obs, state=state, episode_start=episode_start, deterministic=deterministic)
        return np.asarray(action), state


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
    leaderboard's loader, named in policy.json as ``train.common:load_policy``).

    ``path`` is a run directory, which loads ``best_model.zip`` with ``best_vecnormalize.npz`` if present, else
    ``model.zip`` with ``vecnormalize.npz`` -- or the base controller itself if the run's model selection kept it
    (:func:`train.runs.selected`; a :class:`BaseOnlyPolicy`, with the same interface); or one of the run's models,
    with its statistics: ``model.zip``, ``best_model.zip`` or ``checkpoints/model_<steps>.zip``
    (``vecnormalize_<steps>.npz``). The statistics are for observation normalization only, never updated. ``env``
    is a single env (``gymnasium.make(id)``, possibly wrapped: ``predict`` takes one observation ``(d,)``) or a
    vector env (``gymnasium.make_vec(id, num_envs=N)``, :class:`quad_env.vector_env.QuadSO3TrackVectorEnv`:
    observations ``(N, d)``); either way the policy takes single observations and batches. A run whose critic
    read more or fewer privileged entries than this build's loads too: the actor never reads them. The env gives the raw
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
    run_dir, model_path, stats_path = model_files(path)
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
    stored = stored_shape(model_path, "observation_space")
    if config.privileged_critic and stored is not None and stored[0] > raw_dim + transform.extra_dim:
        # the critic-only entries of the build the run was trained with, which may have had fewer or more: the
        # actor never reads them (the actor's own width is checked by its weights' shapes as the model loads)
        extra = stored[0] - raw_dim - transform.extra_dim
    obs_space, action_space = _model_spaces(transform, space, extra)

    def check_inputs(shape: tuple[int, ...] | None) -> None:
        if shape is not None and (raw_dim + transform.extra_dim + extra,) != shape:
            raise ValueError(
                f"{run_dir}: the model takes {shape[0]} inputs, the env gives {raw_dim} (+ {transform.extra_dim} "
                f"from the residual options, + {extra} critic-only); was it trained with other env options "
                "(privileged), or is the env already wrapped in a residual wrapper?"
            )

    check_inputs(stored)  # (before loading: the clearer message)
    model = load_run_model(config, model_path, obs_space, action_space, trust_pickle=trust_pickle,
                           critic_only=extra, device="cpu")  # fmt: skip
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
