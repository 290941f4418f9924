"""QuadSO3TrackVectorEnv: a native Gymnasium ``VectorEnv`` over the batched core, ``num_envs`` episodes at once."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.error import ResetNeeded
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from quad_env.env import CoreShell, QuadSO3TrackEnv, apply_reset_options, make_core
from quad_env.tasks import Task

__all__ = ["MAX_NUM_ENVS", "QuadSO3TrackVectorEnv"]

MAX_NUM_ENVS = 2**20
"""The largest ``num_envs`` a vector env accepts (1048576): an env's state and random generator take about 1.6 kB,
so the cap is about 1.7 GB, and a mistyped count fails at once instead of filling the memory."""


class QuadSO3TrackVectorEnv(CoreShell, VectorEnv):
    """``num_envs`` copies of :class:`quad_env.env.QuadSO3TrackEnv` simulated as one batch.

    Observation, action, reward and termination are those of the single env (see its docstring), with a leading
    axis of size ``num_envs``; so are the arrays in ``info`` (each key ``k`` comes with the Gymnasium mask ``_k``).
    Episodes are truncated after ``max_episode_steps`` steps (``None``: never; ``gymnasium.make_vec`` passes the
    registered 1000).

    Autoreset follows ``autoreset_mode``:

    * ``NEXT_STEP`` (default): the step after an episode ends resets that env, returns its first observation with
      reward 0 and ``terminated = truncated = False``, and ignores its action;
    * ``SAME_STEP``: a finished env is reset within the step; ``info["final_obs"]`` (object array) and
      ``info["final_info"]`` hold its last observation and info, masked by ``_final_obs`` / ``_final_info``.

    Seeding: ``reset(seed=s)`` seeds env ``i`` with ``s + i`` (a list seeds each env), so the episodes equal those
    of single envs reset with seeds ``s, s + 1, ...``; seeds are integers >= 0 (or None in a list: fresh entropy).
    ``reset(options={"reset_mask": mask})`` resets only the masked envs (a bool array ``(num_envs,)``), except on
    the first reset, which resets every env whatever the mask: an env never reset has no episode to step.
    ``options={"task": ...}`` changes the task as in the single env. ``num_envs`` is an integer in
    ``[1, MAX_NUM_ENVS]`` (a bool is not a count).
    """

    def __init__(
        self,
        num_envs: int = 1,
        task: str | Task | Mapping[str, Any] = "full",
        max_episode_steps: int | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
        **kwargs: Any,
    ):
        mode = AutoresetMode(autoreset_mode) if isinstance(autoreset_mode, str) else autoreset_mode
        if mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise ValueError(f"autoreset_mode must be NEXT_STEP or SAME_STEP, got {autoreset_mode!r}")
        if render_mode is not None:
            raise ValueError("the vector env does not render; render a single QuadSO3TrackEnv instead")
        if not (_is_integer(num_envs) and 1 <= num_envs <= MAX_NUM_ENVS):
            raise ValueError(f"num_envs must be an integer in [1, {MAX_NUM_ENVS}] (MAX_NUM_ENVS), got {num_envs!r}")
        self.core = make_core(int(num_envs), task, max_episode_steps=max_episode_steps, **kwargs)
        self.num_envs = self.core.num_envs
        self.metadata = {"autoreset_mode": mode, "render_modes": []}
        self.autoreset_mode = mode
        self.render_mode = None
        self.single_action_space = spaces.Box(-1.0, 1.0, (3,), np.float32)
        self.single_observation_space = spaces.Box(self.core.obs_low, self.core.obs_high, dtype=np.float32)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._seeded = False

    def reset(self, *, seed: int | Sequence[int | None] | None = None, options: dict[str, Any] | None = None):
        options = dict(options or {})
        mask = np.asarray(options.pop("reset_mask", np.ones(self.num_envs, dtype=bool)), dtype=bool)
        if mask.shape != (self.num_envs,):
            raise ValueError(f"reset_mask must have shape ({self.num_envs},), got {mask.shape}")
        if not self._seeded:  # the first reset: an env never reset has no episode to step
            mask = np.ones(self.num_envs, dtype=bool)
        apply_reset_options(self.core, options, ("task", "reset_mask"))
        if seed is not None or not self._seeded:
            if seed is None:
                seeds: list[int | None] = [None] * self.num_envs
            elif _is_seed(seed):
                seeds = [int(seed) + i for i in range(self.num_envs)]
            elif isinstance(seed, str) or not isinstance(seed, Sequence | np.ndarray):
                raise ValueError(f"seed must be an integer >= 0, a list of them (or None) or None, got {seed!r}")
            else:
                seeds = list(seed)
                if len(seeds) != self.num_envs:
                    raise ValueError(f"seed list must have {self.num_envs} entries, got {len(seeds)}")
                bad = next((i for i, s in enumerate(seeds) if s is not None and not _is_seed(s)), None)
                if bad is not None:
                    raise ValueError(f"seed[{bad}] must be an integer >= 0 or None, got {seeds[bad]!r}")
            rngs = [np.random.default_rng(s) for s in seeds]
            for i in np.flatnonzero(mask):
                self.core.rngs[i] = rngs[i]
            self._np_random = np.random.default_rng(seeds[0])
            self._seeded = True
        self.core.reset_envs(np.flatnonzero(mask))
        self._autoreset[mask] = False
        return self.core.observe(), _with_masks(self.core.event_times(), mask)

    def step(self, actions: np.ndarray):
        if not self._seeded:
            raise ResetNeeded("call reset() before step() (the episodes are drawn at reset)")
        obs, reward, terminated, truncated, info = self.core.step(actions)
        mask = np.ones(self.num_envs, dtype=bool)
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            idx = np.flatnonzero(self._autoreset)
            if idx.size:
                self.core.reset_envs(idx)
                obs = self.core.last_observation  # (new in reset_envs; the core never changes it after)
                reward[idx], terminated[idx], truncated[idx] = 0.0, False, False
                mask[idx] = False
            self._autoreset = terminated | truncated
            return obs, reward, terminated, truncated, _with_masks(info, mask)

        infos = _with_masks(info, mask)
        done = np.flatnonzero(terminated | truncated)
        if done.size:
            final_obs = np.full(self.num_envs, None, dtype=object)
            for i in done:
                final_obs[i] = obs[i]
            done_mask = np.zeros(self.num_envs, dtype=bool)
            done_mask[done] = True
            infos["final_obs"], infos["_final_obs"] = final_obs, done_mask
            infos["final_info"], infos["_final_info"] = _with_masks(info, done_mask), done_mask.copy()
            self.core.reset_envs(done)
            obs = self.core.last_observation
        return obs, reward, terminated, truncated, infos

    def close_extras(self, **kwargs: Any) -> None:
        pass


def _is_integer(x: Any) -> bool:
    """Whether ``x`` is an integer (Python's or numpy's), not a bool."""
    return isinstance(x, int | np.integer) and not isinstance(x, bool | np.bool_)


def _is_seed(seed: Any) -> bool:
    """Whether ``seed`` is a seed numpy takes: an integer >= 0."""
    return _is_integer(seed) and seed >= 0


def _with_masks(info: dict[str, np.ndarray], mask: np.ndarray) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    for key, value in info.items():
        out[key], out[f"_{key}"] = value, mask.copy()
    return out


# The single env's docstring is the specification of both.
QuadSO3TrackVectorEnv.__doc__ = (QuadSO3TrackVectorEnv.__doc__ or "") + "\n" + (QuadSO3TrackEnv.__doc__ or "")
