"""A mix of tasks in one batch: :class:`TaskMixVectorEnv` concatenates several vector envs (one per suite task)
into one, so that every rollout holds every task; :func:`split_envs` shares ``n_envs`` among them.

The benchmark scores a policy on a suite of tasks (``quad_env.benchmark.schema.Suite``); a policy trained on one
task's episodes sees a narrow slice of them. The training wrappers then run once over all the mix's rows, each row
with its own task's constants (its core's, :func:`cores_of`), and a base controller for all of them is one
controller with per-env nominal parameters or a ``baselines.base.ControllerBlocks``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import VectorEnv
from gymnasium.vector.utils import batch_space

from train.vector import autoreset_mode, integer, is_mask, reset_mask

__all__ = ["TaskMixVectorEnv", "cores_of", "merge_infos", "split_envs"]


def split_envs(n_envs: int, k: int) -> list[int]:
    """``n_envs`` envs shared among ``k`` sub-envs as evenly as possible (the first ``n_envs % k`` get one more),
    each at least 1: ``split_envs(8, 3) == [3, 3, 2]``."""
    k = integer("k", k, 1)
    n_envs = integer("n_envs", n_envs, 1)
    if n_envs < k:
        raise ValueError(f"n_envs must be >= k = {k} (one env per sub-env at least), got {n_envs}")
    base, extra = divmod(n_envs, k)
    return [base + (i < extra) for i in range(k)]


def merge_infos(infos: Sequence[Mapping[str, Any]], sizes: Sequence[int]) -> dict[str, Any]:
    """The vector infos of consecutive blocks of envs (``sizes[j]`` rows each) as one info over all rows.

    Every key present in any block becomes an array over all rows with its ``_key`` mask: the block's own mask
    (all True if it has none), False where the block lacks the key (values zero, or None in an object array).
    Numeric arrays are concatenated; object arrays (``final_obs``) and arrays whose row shapes differ become
    object arrays of the rows; nested dicts (``final_info``) are merged the same way.
    """
    total = int(sum(sizes))
    keys: list[str] = []
    for info in infos:
        keys += [k for k in info if not is_mask(info, k) and k not in keys]
    out: dict[str, Any] = {}
    for key in keys:
        present = [key in info for info in infos]
        masks = [
            np.asarray(info.get(f"_{key}", np.ones(n, dtype=bool)), dtype=bool) if has else np.zeros(n, dtype=bool)
            for info, n, has in zip(infos, sizes, present, strict=True)
        ]
        values = [info[key] for info, has in zip(infos, present, strict=True) if has]
        if any(isinstance(v, Mapping) for v in values):
            out[key] = merge_infos([info.get(key, {}) for info in infos], sizes)
        else:
            out[key] = _concat_rows([info.get(key) for info in infos], sizes, total)
        out[f"_{key}"] = np.concatenate(masks)
    return out


def _concat_rows(values: Sequence[Any], sizes: Sequence[int], total: int) -> np.ndarray:
    arrays = [None if v is None else np.asarray(v) for v in values]
    present = [a for a in arrays if a is not None]
    rows = {a.shape[1:] for a in present}
    if len(rows) == 1 and not any(a.dtype == object for a in present):
        (row,) = rows
        dtype = np.result_type(*present)
        parts = [np.zeros((n, *row), dtype) if a is None else a for a, n in zip(arrays, sizes, strict=True)]
        return np.concatenate(parts)
    if all(a.dtype == object and a.ndim == 1 for a in present):  # final_obs: concatenate the object arrays
        parts = [np.full(n, None, object) if a is None else a for a, n in zip(arrays, sizes, strict=True)]
        return np.concatenate(parts)
    out = np.full(total, None, dtype=object)
    start = 0
    for a, n in zip(arrays, sizes, strict=True):
        if a is not None:
            for j in range(n):
                out[start + j] = a[j]
        start += n
    return out


_FINAL = frozenset({"final_obs", "final_info"})


class TaskMixVectorEnv(VectorEnv):
    """Several vector envs (e.g. one per suite task) as one batch: env ``i`` of the mix is row ``i``.

    :param envs: vector envs with the same ``single_action_space``, Box observations of one shape and the same
        autoreset mode (``metadata["autoreset_mode"]``); in training, each a task's wrapped SAME_STEP env. The mix
        owns them: :meth:`close` closes them all.

    :param info_keys: the step infos' keys to merge (None: all; the final observations always): merging is a
        cost on every step, and a trainer that reads none of them passes ``()``.

    ``envs`` (the list), ``sizes`` and ``slices`` (the rows of each) are attributes, and :attr:`cores` the sub-envs'
    TrackingCores (for a mix of native envs): what the wrappers over the whole mix read, one core per block of rows
    (``baselines.base.nominal_parameters``, :class:`train.critic.CriticFeatures`). The observation space is the
    union of theirs (elementwise min of the lows, max of the highs). ``step`` splits the actions by rows, steps
    every sub-env and concatenates observations, rewards, terminations and truncations; the infos are merged with
    :func:`merge_infos` (a key that a sub-env lacks is masked False in its rows).

    ``reset(seed=s)`` seeds sub-env ``k`` with ``s + offset_k`` (its first row), so env ``i`` of the mix gets
    ``s + i``, as in one native vector env; a list of seeds is split by rows. ``options={"reset_mask": mask}``
    is split likewise; a sub-env whose part of the mask is all False is not reset, and its rows of the returned
    observation are its last observation. Other options are refused (a ``task`` option would make every sub-env
    the same task).
    """

    def __init__(self, envs: Sequence[VectorEnv], info_keys: Sequence[str] | None = None):
        envs = list(envs)
        if not envs:
            raise ValueError("envs must hold at least one vector env, got none")
        for j, env in enumerate(envs):
            if not isinstance(env, VectorEnv):
                raise TypeError(f"envs[{j}] must be a gymnasium.vector.VectorEnv, got {type(env).__name__}")
        modes = [autoreset_mode(env) for env in envs]
        if any(m != modes[0] for m in modes):
            raise ValueError(f"envs must share one autoreset mode, got {[getattr(m, 'value', m) for m in modes]}")
        act = envs[0].single_action_space
        obs_spaces = [env.single_observation_space for env in envs]
        for j, env in enumerate(envs):
            if env.single_action_space != act:
                raise ValueError(f"envs[{j}] has action space {env.single_action_space}, envs[0] has {act}")
            space = obs_spaces[j]
            if not isinstance(space, spaces.Box) or space.shape != obs_spaces[0].shape:
                raise ValueError(f"envs[{j}] has observation space {space}; all must be Boxes of one shape")
        self.envs = envs
        self.sizes = [int(env.num_envs) for env in envs]
        self.offsets = [int(o) for o in np.cumsum([0, *self.sizes[:-1]])]
        self.slices = [slice(o, o + n) for o, n in zip(self.offsets, self.sizes, strict=True)]
        self.num_envs = int(sum(self.sizes))
        self.metadata = {"autoreset_mode": modes[0], "render_modes": []}
        self.render_mode = None
        low = np.minimum.reduce([s.low for s in obs_spaces]).astype(np.float32)
        high = np.maximum.reduce([s.high for s in obs_spaces]).astype(np.float32)
        self.single_observation_space = spaces.Box(low, high, dtype=np.float32)
        self.single_action_space = act
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(act, self.num_envs)
        self._last_obs: list[np.ndarray | None] = [None] * len(envs)
        self.info_keys = None if info_keys is None else frozenset(info_keys) | _FINAL

    @property
    def cores(self) -> list[Any]:
        """The TrackingCore of each sub-env (``env.unwrapped.core``), in row order; AttributeError if a sub-env is
        not a quad_env env."""
        cores = [getattr(env.unwrapped, "core", None) for env in self.envs]
        if any(core is None for core in cores):
            raise AttributeError("TaskMixVectorEnv.cores: every sub-env must be a quad_env vector env")
        return cores

    def reset(self, *, seed: int | Sequence[int | None] | None = None, options: dict[str, Any] | None = None):
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if options:
            raise ValueError(f"options: TaskMixVectorEnv accepts only 'reset_mask', got {sorted(options)}")
        if mask is not None:
            mask = reset_mask({"reset_mask": mask}, self.num_envs)
        if seed is None or isinstance(seed, int | np.integer):
            seeds: list[Any] = [None if seed is None else int(seed) + o for o in self.offsets]
        else:
            seed = list(seed)
            if len(seed) != self.num_envs:
                raise ValueError(f"seed list must have {self.num_envs} entries (one per env), got {len(seed)}")
            seeds = [seed[sl] for sl in self.slices]
        infos: list[dict[str, Any]] = []
        for j, (env, sl) in enumerate(zip(self.envs, self.slices, strict=True)):
            part = None if mask is None else mask[sl]
            if part is not None and not part.any() and self._last_obs[j] is not None:
                infos.append({})
                continue
            obs, info = env.reset(seed=seeds[j], options=None if part is None else {"reset_mask": part})
            self._last_obs[j] = np.asarray(obs)
            infos.append(info)
        return np.concatenate(self._last_obs), merge_infos(infos, self.sizes)

    def step(self, actions: np.ndarray):
        actions = np.asarray(actions)
        if actions.shape[:1] != (self.num_envs,):
            raise ValueError(f"actions must have {self.num_envs} rows (one per env), got shape {actions.shape}")
        results = [env.step(actions[sl]) for env, sl in zip(self.envs, self.slices, strict=True)]
        self._last_obs = [np.asarray(r[0]) for r in results]
        obs = np.concatenate(self._last_obs)
        reward, terminated, truncated = (np.concatenate([np.asarray(r[k]) for r in results]) for k in (1, 2, 3))
        infos = [r[4] for r in results]
        if self.info_keys is not None:
            infos = [{k: v for k, v in info.items() if k.lstrip("_") in self.info_keys} for info in infos]
        return obs, reward, terminated, truncated, merge_infos(infos, self.sizes)

    def close_extras(self, **kwargs: Any) -> None:
        for env in self.envs:
            env.close(**kwargs)


def cores_of(env: VectorEnv) -> list[Any]:
    """The TrackingCores under ``env``, in row order: a native quad_env env's one (``env.unwrapped.core``), or a
    :class:`TaskMixVectorEnv`'s, one per block of rows; a ValueError for any other env."""
    unwrapped = env.unwrapped
    if isinstance(unwrapped, TaskMixVectorEnv):
        return unwrapped.cores
    core = getattr(unwrapped, "core", None)
    if core is None:
        raise ValueError(
            "env must be over a native quad_env vector env or a TaskMixVectorEnv of them (or give its cores)"
        )
    return [core]
