"""Training-time vector envs: a mix of tasks in one batch, staggered episode starts, critic-only features and the
training reward.

The benchmark scores a policy on a suite of tasks (``quad_env.benchmark.schema.Suite``); a policy trained on one
task's episodes, all started together, sees a narrow slice of them. The pieces here shape what the learner sees,
each a Gymnasium ``VectorEnv`` over batched arrays (per-env Python work only for the few envs whose episode ends):

* :class:`TaskMixVectorEnv` concatenates several vector envs (one per suite task) into one batch, so that every
  rollout holds every task; :func:`split_envs` shares ``n_envs`` among them; the wrappers below then run once
  over all its rows, each row with its own task's constants (its core's), and a base controller for all of them is
  one controller with per-env nominal parameters or a ``baselines.base.ControllerBlocks``;
* :class:`BaseShadow` flies a twin of the env with the base controller alone, on the same episodes and random
  numbers, for a reward paired with the base's error (:class:`TrainingReward`'s ``paired``);
* :class:`StaggeredStarts` truncates the first episode of each env after a random number of steps, so that envs
  reset together drift apart and every rollout holds the same mix of episode phases;
* :class:`CriticFeatures` appends privileged, critic-only entries (rotor speeds, efficiencies, disturbance,
  event flags, episode phase) after the actor's inputs, and optionally moves the privileged inertia entries there;
* :class:`TrainingReward` replaces the env's reward by a training reward built from the step's reward terms.

The training stack, innermost first: ``QuadSO3TrackVectorEnv(..., autoreset_mode="same_step")`` (one per task,
in a :class:`TaskMixVectorEnv`) -> :class:`BaseShadow` (paired reward) -> :class:`StaggeredStarts` ->
``quad_env.wrappers.ResidualActionWrapper`` -> :class:`CriticFeatures` -> :class:`TrainingReward` ->
``train.sb3_vec.SB3VecEnv``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv, VectorWrapper
from gymnasium.vector.utils import batch_space

from quad_env.core import MAX_REWARD_WEIGHT, PRIVILEGED_LAYOUT, RewardWeights
from quad_env.events import EVENT_KEYS, EVENTS
from quad_env.sim.layout import REWARD_WEIGHTS
from quad_env.wrappers import base_reset_hook

__all__ = [
    "CRITIC_DIM",
    "CRITIC_FEATURES",
    "CRITIC_LAYOUT",
    "DISTURBANCE_BOUND",
    "EVENT_HORIZON",
    "BaseShadow",
    "CriticFeatures",
    "StaggeredStarts",
    "TaskMixVectorEnv",
    "cores_of",
    "TrainingReward",
    "RELATIVE_DECAY",
    "REWARD_TERMS",
    "merge_infos",
    "split_envs",
]

_FINAL_KEYS = ("final_obs", "_final_obs", "final_info", "_final_info")


def _autoreset_mode(env: VectorEnv) -> AutoresetMode | None:
    mode = env.metadata.get("autoreset_mode")
    return AutoresetMode(mode) if isinstance(mode, str) else mode


def _int(name: str, value: Any, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
        raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)


def _mask(options: Mapping[str, Any] | None, num_envs: int) -> np.ndarray:
    """The ``reset_mask`` option as a ``(num_envs,)`` bool array (all True without one)."""
    mask = (options or {}).get("reset_mask")
    if mask is None:
        return np.ones(num_envs, dtype=bool)
    mask = np.asarray(mask, dtype=bool)
    if mask.shape != (num_envs,):
        raise ValueError(f"reset_mask must have shape ({num_envs},), got {mask.shape}")
    return mask


def _is_mask(info: Mapping[str, Any], key: str) -> bool:
    return key.startswith("_") and key[1:] in info


# -- a mix of tasks ------------------------------------------------------------------------------------------------


def split_envs(n_envs: int, k: int) -> list[int]:
    """``n_envs`` envs shared among ``k`` sub-envs as evenly as possible (the first ``n_envs % k`` get one more),
    each at least 1: ``split_envs(8, 3) == [3, 3, 2]``."""
    k = _int("k", k, 1)
    n_envs = _int("n_envs", n_envs, 1)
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
        keys += [k for k in info if not _is_mask(info, k) and k not in keys]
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
    (``baselines.base.nominal_parameters``, :class:`CriticFeatures`). The observation space is the union of
    theirs (elementwise min of the lows, max of the highs). ``step`` splits the actions by rows, steps every
    sub-env and concatenates observations, rewards, terminations and truncations; the infos are merged with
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
        modes = [_autoreset_mode(env) for env in envs]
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
            mask = _mask({"reset_mask": mask}, self.num_envs)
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


# -- staggered episode starts --------------------------------------------------------------------------------------

_STAGGER_KEY = 0x5354  # spawn key of the lengths' generator: not the stream of any env seeded with the same seed


def _stagger_rng(seed: Any) -> np.random.Generator:
    if seed is not None and not isinstance(seed, int | np.integer):
        seed = [int(s) for s in seed if s is not None] or None
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(_STAGGER_KEY,)))


class StaggeredStarts(VectorWrapper):
    """The first episode of each env after a reset ends early, after a random number of steps.

    Why: envs reset together stay in lockstep, since every episode runs ``max_episode_steps`` (10 s); a rollout of
    a few hundred steps then holds the same few hundred steps of every episode -- all of them the first second's
    transient, or none of them, and likewise the in-episode events (a gust, a rotor fault, a payload change). With
    the first episodes cut at lengths uniform in ``[1, max_steps]`` (``max_steps`` about the episode's length),
    the envs' phases spread over the episode, and every rollout sees the same mix of transients, events and
    steady tracking. Only the first episode is cut: the later ones run their full length.

    :param env: a native vector env (``QuadSO3TrackVectorEnv``) in ``SAME_STEP`` autoreset mode, possibly wrapped
        by wrappers that keep its observation and accept ``options={"reset_mask": ...}``.
    :param max_steps: the largest first-episode length (>= 1).
    :param seed: seed of the lengths' generator when ``reset`` gets none (``None``: OS entropy); a seed passed to
        ``reset`` (an int or a list) reseeds it, so equal reset seeds give equal lengths.

    Every reset draws new lengths for the envs it resets (a full reset: all of them; ``reset_mask``: those masked,
    the others' counters stay as they were); ``lengths`` holds the drawn length of each env's current episode (0:
    not cut) and ``elapsed`` its steps so far. A cut episode ends as a time limit does in the native env: after
    the inner step, the envs at their length (and not already done) are reset with a masked reset, ``truncated``
    is True, ``info["final_obs"]`` (object array, mask ``_final_obs``) holds the step's observation and
    ``info["final_info"]`` the step's info rows (mask ``_final_info``), and the returned observation is the new
    episode's first. An episode that ends by itself before its length ends the cut: the next one runs in full.
    """

    def __init__(self, env: VectorEnv, max_steps: int, seed: int | None = None):
        super().__init__(env)
        if _autoreset_mode(env) != AutoresetMode.SAME_STEP:
            raise ValueError(f"env must be in AutoresetMode.SAME_STEP, got {env.metadata.get('autoreset_mode')!r}")
        self.max_steps = _int("max_steps", max_steps, 1)
        if seed is not None:
            seed = _int("seed", seed, 0)
        self.seed = seed
        self._rng: np.random.Generator | None = None
        self.lengths = np.zeros(self.num_envs, dtype=np.int64)
        self.elapsed = np.zeros(self.num_envs, dtype=np.int64)

    def reset(self, *, seed: Any = None, options: dict[str, Any] | None = None):
        mask = _mask(options, self.num_envs)
        obs, info = self.env.reset(seed=seed, options=options)
        if seed is not None:
            self._rng = _stagger_rng(seed)
        elif self._rng is None:
            self._rng = _stagger_rng(self.seed)
        self.lengths[mask] = self._rng.integers(1, self.max_steps + 1, size=int(mask.sum()))
        self.elapsed[mask] = 0
        return obs, info

    def step(self, actions: np.ndarray):
        obs, reward, terminated, truncated, info = self.env.step(actions)
        done = np.asarray(terminated, dtype=bool) | np.asarray(truncated, dtype=bool)
        self.elapsed += 1
        self.elapsed[done] = 0
        self.lengths[done] = 0
        cut = (self.lengths > 0) & (self.elapsed >= self.lengths)
        if not cut.any():
            return obs, reward, terminated, truncated, info
        last = np.asarray(obs)
        first, _ = self.env.reset(options={"reset_mask": cut})
        obs = last.copy()
        obs[cut] = np.asarray(first)[cut]
        truncated = np.array(truncated, dtype=bool)
        truncated[cut] = True
        self.elapsed[cut] = 0
        self.lengths[cut] = 0
        return obs, reward, terminated, truncated, _with_final(info, last, cut, self.num_envs)


def _with_final(info: Mapping[str, Any], last_obs: np.ndarray, cut: np.ndarray, n: int) -> dict[str, Any]:
    """``info`` with the rows ``cut`` added to ``final_obs`` (from ``last_obs``) and ``final_info`` (the step's info
    rows), the rows already there kept."""
    info = dict(info)
    old = np.asarray(info.get("_final_obs", np.zeros(n, dtype=bool)), dtype=bool)
    mask = old | cut
    final_obs = np.full(n, None, dtype=object)
    if old.any():
        final_obs[old] = np.asarray(info["final_obs"], dtype=object)[old]
    for i in np.flatnonzero(cut):
        final_obs[i] = last_obs[i]
    old_info = info.get("final_info", {})
    final_info: dict[str, Any] = {}
    for key, value in info.items():
        if key in _FINAL_KEYS or _is_mask(info, key):
            continue
        rows = np.array(value)
        if key in old_info and old.any():
            rows[old] = np.asarray(old_info[key])[old]
        final_info[key], final_info[f"_{key}"] = rows, mask.copy()
    info["final_obs"], info["_final_obs"] = final_obs, mask
    info["final_info"], info["_final_info"] = final_info, mask.copy()
    return info


# -- the base on the same episodes ---------------------------------------------------------------------------------


class BaseShadow(VectorWrapper):
    """The base controller alone on a twin of each env, on the same random numbers: the error it makes on the
    episode that the policy flies, for a paired reward (:class:`TrainingReward`'s ``paired``).

    Why: the score compares controllers per episode, on the same seeds; in training, one episode's return differs
    from another's mostly by its draw (payload, events, sensor noise), not by the policy. The twin flies every
    episode that the env flies with the base alone -- the same initial state, payload, events and noise, since a
    quad_env env draws an episode and its noise from its own per-env generator -- so ``e - e_base`` is the policy's
    own effect on the episode, and its expectation over episodes the same as ``e``'s up to a constant (the base's
    error does not depend on the policy): an unbiased and much less noisy training signal.

    :param env: a native quad_env vector env in SAME_STEP autoreset mode, or a :class:`TaskMixVectorEnv` of them.
    :param twin: an env built exactly as ``env`` (same tasks, env counts and arguments); the wrapper resets it
        whenever ``env`` is reset (same seeds and options) and whenever an episode of ``env`` ends, and steps its
        cores directly (so that it never ends an episode by itself).
    :param base: the base controller over all rows (its own instance: its state is the twin's), e.g.
        ``baselines.base.Controller.from_env(twin)``; called on the twin's observations once per step.
    :param overlap: step the twin in a second thread while ``env`` steps (the compiled steps release the GIL, so
        the two run on two cores). None (default): when every block of both envs runs the serial compiled step
        (fewer than ``quad_env.sim.jit.PARALLEL_THRESHOLD`` envs); two threads must not launch numba's parallel
        kernels at once. The results do not depend on it: the twin touches only its own envs and controller.

    ``info["base_error_function"]`` (``_base_error_function`` mask) holds the twin's ``e`` (eq 69) after the step,
    also in ``final_info`` for the episodes that ended. A row whose twin left the finite range (its base action is
    not finite) is masked out until its episode ends, and so is every row after a step of ``env`` that raised while
    the twin stepped beside it. ``twin_observation`` is the twin's current observation.

    The twin's resets are queued and done at the start of its next step (in the second thread, with ``overlap``):
    the twin's episodes depend only on its own per-env generators, not on when they are drawn.
    """

    def __init__(self, env: VectorEnv, twin: VectorEnv, base: Any, overlap: bool | None = None):
        super().__init__(env)
        if _autoreset_mode(env) != AutoresetMode.SAME_STEP:
            raise ValueError(f"env must be in AutoresetMode.SAME_STEP, got {env.metadata.get('autoreset_mode')!r}")
        mine, theirs = cores_of(env), cores_of(twin)
        if [c.num_envs for c in mine] != [c.num_envs for c in theirs]:
            raise ValueError("twin must have env's blocks of envs: "
                             f"{[c.num_envs for c in theirs]} != {[c.num_envs for c in mine]}")  # fmt: skip
        for j, (a, b) in enumerate(zip(mine, theirs, strict=True)):
            if a.task != b.task or a.max_torque.tolist() != b.max_torque.tolist() or a.control_dt != b.control_dt:
                raise ValueError(f"twin's block {j} is not built as env's (task, max_torque or control_dt differ)")
        if overlap is None:
            from quad_env.sim.jit import PARALLEL_THRESHOLD

            overlap = all(c.num_envs < PARALLEL_THRESHOLD for c in mine)
        self.twin, self.base = twin, base
        self._cores = theirs
        self._rows = np.cumsum([0, *[c.num_envs for c in theirs]])
        self._reset_hook = base_reset_hook(base)
        self.valid = np.ones(self.num_envs, dtype=bool)
        self._observation: np.ndarray | None = None
        self._resets: list[tuple[Any, dict[str, Any] | None, np.ndarray]] = []  # (seed, options, mask), queued
        self._thread = ThreadPoolExecutor(1, thread_name_prefix="BaseShadow") if overlap else None

    @property
    def twin_observation(self) -> np.ndarray | None:
        """The twin's current observation (None before the first reset)."""
        self._do_resets()
        return self._observation

    def reset(self, *, seed: Any = None, options: dict[str, Any] | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        self._resets.append((seed, options, _mask(options, self.num_envs)))
        return obs, info

    def step(self, actions: np.ndarray):
        if self._observation is None and not self._resets:
            raise RuntimeError("BaseShadow: call reset() before step()")
        job = None if self._thread is None else self._thread.submit(self._step_twin)
        try:
            obs, reward, terminated, truncated, info = self.env.step(actions)
        except BaseException:
            if job is not None:
                job.result()
                self.valid[:] = False  # the twin stepped, the env did not: no pairing until the episodes end
            raise
        e_base = self._step_twin() if job is None else job.result()
        info = dict(info)
        info["base_error_function"], info["_base_error_function"] = e_base, self.valid.copy()
        done = np.asarray(terminated, dtype=bool) | np.asarray(truncated, dtype=bool)
        if "final_info" in info:
            final = dict(info["final_info"])
            final["base_error_function"] = e_base
            final["_base_error_function"] = np.asarray(info["_final_info"], dtype=bool) & self.valid
            info["final_info"] = final
        if done.any():
            self._resets.append((None, {"reset_mask": done}, done))
        return obs, reward, terminated, truncated, info

    def _step_twin(self) -> np.ndarray:
        """The twin's queued resets, then one step of the base on it: the twin's ``e`` after the step."""
        self._do_resets()
        base_action = np.asarray(self.base(self._observation), dtype=np.float64)
        finite = np.all(np.isfinite(base_action), axis=1)
        self.valid &= finite
        base_action = np.where(finite[:, None], base_action, 0.0)
        rows = self._rows
        e_base = np.concatenate([core.step(base_action[lo:hi])[4]["error_function"]
                                 for core, lo, hi in zip(self._cores, rows[:-1], rows[1:], strict=True)])  # fmt: skip
        self._observe()
        return e_base

    def _do_resets(self) -> None:
        for seed, options, mask in self._resets:
            self.twin.reset(seed=seed, options=options)
            self._observe()
            self.valid[mask] = True
            if self._reset_hook is not None and mask.any():
                self._reset_hook(mask.copy())
        self._resets.clear()

    def _observe(self) -> None:
        # (the cores' own observations: the twin env's reset returns stale rows for blocks it does not reset, since
        # its cores are stepped here, not through it)
        self._observation = np.concatenate([core.last_observation for core in self._cores])

    def close_extras(self, **kwargs: Any) -> None:
        if self._thread is not None:
            self._thread.shutdown()
        self.twin.close(**kwargs)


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


# -- critic-only features ------------------------------------------------------------------------------------------

CRITIC_FEATURES: list[tuple[str, int]] = [
    ("rotor_speed", 4),  # rad/s / the task's hover speed (1 without the rotor model)
    ("rotor_efficiency", 4),  # the efficiencies in effect now: 1 before the episode's fault_time
    ("disturbance_torque", 3),  # the last step's mean external torque / max_torque (0 after a reset)
    ("event_flags", len(EVENTS)),  # each of quad_env.events.EVENTS has happened (0 or 1), in their order
    ("time_since_event", 1),  # s since the latest of those events, clipped to [0, 2] (2: none yet)
    ("elapsed", 1),  # steps / max_episode_steps (0 without a time limit)
]
"""The critic-only features :class:`CriticFeatures` appends, in order, as ``(name, size)``."""

CRITIC_LAYOUT: dict[str, slice] = {}
_start = 0
for _name, _size in CRITIC_FEATURES:
    CRITIC_LAYOUT[_name] = slice(_start, _start + _size)
    _start += _size
CRITIC_DIM = _start
"""Entries of the features (the sum of the sizes in :data:`CRITIC_FEATURES`)."""
del _start, _name, _size

EVENT_HORIZON = 2.0
"""s: ``time_since_event`` is clipped to ``[0, EVENT_HORIZON]``, and is that before any event."""

DISTURBANCE_BOUND = 10.0
"""``disturbance_torque`` (in units of ``max_torque``) is clipped to ``[-DISTURBANCE_BOUND, DISTURBANCE_BOUND]``."""


class _Rows:
    """One TrackingCore, or several as consecutive blocks of rows (a task mix), as :class:`CriticFeatures` reads
    them: the state of all rows, each row's constants, and what the blocks share."""

    def __init__(self, cores: Sequence[Any]):
        self.cores = list(cores)
        first = self.cores[0]
        for name in ("obs_dim", "privileged", "control_dt"):
            values = {getattr(core, name) for core in self.cores}
            if len(values) > 1:
                raise ValueError(f"core: the cores must share {name}, got {sorted(values)}")
        self.obs_dim, self.privileged, self.control_dt = first.obs_dim, first.privileged, first.control_dt

        def per_row(value: Any, width: int | None = None) -> np.ndarray:
            tail = (width,) if width else ()
            return np.concatenate(
                [np.broadcast_to(np.asarray(value(c), np.float64), (c.num_envs, *tail)) for c in self.cores]
            )

        self.hover_speed = per_row(lambda c: c.task.actuator.hover_speed)[:, None]  # (N, 1) rad/s
        self.speed_high = max(c.task.actuator.speed_range[1] / c.task.actuator.hover_speed for c in self.cores)
        self.max_torque = per_row(lambda c: c.max_torque, 3)  # (N, 3) N m
        self.episode_steps = per_row(lambda c: c.max_episode_steps or 0)  # (N,), 0: no time limit

    def capture(self, disturbance: np.ndarray) -> dict[str, np.ndarray]:
        """The state that the features read, copied (one record per step), with ``disturbance`` (N, 3)."""
        parts = [_capture(core) for core in self.cores]
        record = parts[0] if len(parts) == 1 else {key: np.concatenate([p[key] for p in parts]) for key in parts[0]}
        record["disturbance_torque"] = disturbance
        return record


def _capture(core: Any) -> dict[str, np.ndarray]:
    events = core.event_times()
    return {
        "time": core.time.copy(),
        "steps": core.steps.copy(),
        "rotor_speed": core.rotor_speed.copy(),
        "fault_time": core.fault_time.copy(),
        "rotor_efficiency": core.rotor_efficiency.copy(),
        "events": np.stack([events[key] for key in EVENT_KEYS], axis=1),
    }


class CriticFeatures(VectorWrapper):
    """Privileged, critic-only entries appended to the observation, from the core's public state.

    :param env: a vector env over a native quad_env env or a task mix of them (normally the residual wrapper),
        either autoreset mode.
    :param core: the env's :class:`quad_env.core.TrackingCore`, or a sequence of cores, one per consecutive block
        of rows (in row order; their ``num_envs`` sum to the env's), which must share ``obs_dim``, ``privileged``
        and ``control_dt`` (default: ``env.unwrapped.core``, or a task mix's ``env.unwrapped.cores``). Each row's
        features use its own core's constants (hover speed, ``max_torque``, ``max_episode_steps``).
    :param move_privileged: move the privileged entries of the raw observation (``privileged=True``:
        ``quad_env.core.PRIVILEGED_LAYOUT``, the true ``J`` and ``dJ/dt``) from their place to the critic-only
        block, so that the actor's inputs are a prefix of the observation.

    Observation: ``[actor inputs (actor_dim) | moved privileged entries (privileged_dim) | features (critic_dim)]``
    where the actor's inputs are the env's observation without the moved entries (the raw observation and the
    wrapper's extensions, in order), and the features are :data:`CRITIC_FEATURES` (float32, within the bounds of
    the observation space):

    * ``rotor_speed``: ``core.rotor_speed / hover_speed`` of the task (the speed that carries the vehicle: 1 at
      hover, and always 1 without the rotor model); bounds ``[0, speed_range[1] / hover_speed]`` (the largest over
      the cores);
    * ``rotor_efficiency``: ``core.rotor_efficiency`` from ``core.fault_time`` on, 1 before; ``[0, 1]``;
    * ``disturbance_torque``: ``info["disturbance_torque"] / max_torque`` of the last step, 0 in an episode's first
      observation; clipped to ``[-DISTURBANCE_BOUND, DISTURBANCE_BOUND]``;
    * ``event_flags``: ``time >= <event>_time`` for each of :data:`quad_env.events.EVENTS` in their order (a gust,
      a rotor fault, a payload change, a slosh: never without a liquid), from ``core.event_times()``;
    * ``time_since_event``: ``time`` minus the latest of those event times that has passed, clipped to ``[0, 2]``
      s; 2 before any;
    * ``elapsed``: ``core.steps / core.max_episode_steps`` (0 without a time limit); ``[0, 1]``.

    SAME_STEP final observations (``info["final_obs"]``) are extended with the features of the finished episode's
    last state. The inner env has already reset those envs when the step returns, so they are built from the step's
    info (``final_info``: ``time``, ``disturbance_torque``), the wrapper's record of the previous step (the
    episode's event times, fault and efficiencies, which stay fixed within an episode, and its step count plus one)
    and -- the one approximation -- the rotor speeds at the start of the last step, one control step old (the
    final speeds are overwritten by the reset and are not in the info).
    """

    def __init__(self, env: VectorEnv, core: Any = None, move_privileged: bool = False):
        super().__init__(env)
        cores = cores_of(env) if core is None else list(core) if isinstance(core, Sequence) else [core]
        if not cores or sum(c.num_envs for c in cores) != self.num_envs:
            raise ValueError(f"core: the cores' num_envs must sum to the env's {self.num_envs}, got "
                             f"{[c.num_envs for c in cores]}")  # fmt: skip
        self.core = cores[0] if len(cores) == 1 else cores
        self._rows = rows = _Rows(cores)
        space = env.single_observation_space
        if not isinstance(space, spaces.Box) or len(space.shape) != 1 or space.shape[0] < rows.obs_dim:
            raise ValueError(f"env must have a 1-d Box observation starting with the raw one, got {space}")
        if not isinstance(move_privileged, bool):
            raise ValueError(f"move_privileged must be True or False, got {move_privileged!r}")
        if move_privileged and not rows.privileged:
            raise ValueError("move_privileged=True needs an env built with privileged=True")
        self._same_step = _autoreset_mode(env) == AutoresetMode.SAME_STEP
        dim = space.shape[0]
        moved = (
            np.concatenate([np.arange(s.start, s.stop) for s in PRIVILEGED_LAYOUT.values()])
            if move_privileged
            else np.zeros(0, dtype=np.int64)
        )
        kept = np.setdiff1d(np.arange(dim), moved)
        self.move_privileged = move_privileged
        self.actor_dim = int(kept.size)
        self.privileged_dim = int(moved.size)
        self.critic_dim = CRITIC_DIM
        self._order = np.concatenate([kept, moved]).astype(np.int64)
        low = np.zeros(CRITIC_DIM, np.float32)
        high = np.ones(CRITIC_DIM, np.float32)
        high[CRITIC_LAYOUT["rotor_speed"]] = max(1.0, rows.speed_high)
        low[CRITIC_LAYOUT["disturbance_torque"]] = -DISTURBANCE_BOUND
        high[CRITIC_LAYOUT["disturbance_torque"]] = DISTURBANCE_BOUND
        high[CRITIC_LAYOUT["time_since_event"]] = EVENT_HORIZON
        self.feature_low, self.feature_high = low, high
        self.single_observation_space = spaces.Box(
            np.concatenate([space.low[self._order], low]).astype(np.float32),
            np.concatenate([space.high[self._order], high]).astype(np.float32),
            dtype=np.float32,
        )
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self._record: dict[str, np.ndarray] | None = None

    # -- features ------------------------------------------------------------------------------------------------

    def features(self, record: Mapping[str, np.ndarray], rows: np.ndarray | None = None) -> np.ndarray:
        """The features ``(n, critic_dim)`` float32 of a record of the cores' state (see the class docstring), for
        every env or, with ``rows`` (indices), for those envs (the record then holds their rows only)."""
        const = self._rows
        hover, max_torque, limit = const.hover_speed, const.max_torque, const.episode_steps
        if rows is not None:
            hover, max_torque, limit = hover[rows], max_torque[rows], limit[rows]
        time = record["time"]
        n = time.shape[0]
        out = np.empty((n, CRITIC_DIM), dtype=np.float64)
        out[:, CRITIC_LAYOUT["rotor_speed"]] = record["rotor_speed"] / hover
        faulted = time >= record["fault_time"]
        out[:, CRITIC_LAYOUT["rotor_efficiency"]] = np.where(faulted[:, None], record["rotor_efficiency"], 1.0)
        out[:, CRITIC_LAYOUT["disturbance_torque"]] = record["disturbance_torque"] / max_torque
        events = record["events"]
        happened = time[:, None] >= events
        out[:, CRITIC_LAYOUT["event_flags"]] = happened
        latest = np.max(np.where(happened, events, -np.inf), axis=1)
        since = np.where(np.isfinite(latest), time - latest, EVENT_HORIZON)
        out[:, CRITIC_LAYOUT["time_since_event"]] = since[:, None]
        elapsed = np.divide(record["steps"], limit, out=np.zeros(n), where=limit > 0)
        out[:, CRITIC_LAYOUT["elapsed"]] = elapsed[:, None]
        return np.clip(out, self.feature_low, self.feature_high).astype(np.float32)

    def _extend(self, obs: np.ndarray, feats: np.ndarray) -> np.ndarray:
        return np.concatenate([np.asarray(obs, dtype=np.float32)[:, self._order], feats], axis=1)

    # -- gymnasium API -------------------------------------------------------------------------------------------

    def reset(self, *, seed: Any = None, options: dict[str, Any] | None = None):
        mask = _mask(options, self.num_envs)
        obs, info = self.env.reset(seed=seed, options=options)
        dist = np.zeros((self.num_envs, 3))
        if self._record is not None:
            dist[~mask] = self._record["disturbance_torque"][~mask]
        self._record = self._rows.capture(dist)
        return self._extend(obs, self.features(self._record)), info

    def step(self, actions: np.ndarray):
        if self._record is None:
            raise RuntimeError("CriticFeatures: call reset() before step()")
        obs, reward, terminated, truncated, info = self.env.step(actions)
        done = np.asarray(terminated, dtype=bool) | np.asarray(truncated, dtype=bool)
        n = self.num_envs
        valid = np.asarray(info.get("_disturbance_torque", np.ones(n, dtype=bool)), dtype=bool)
        if self._same_step:
            valid = valid & ~done  # a new episode's first observation
        dist = np.where(valid[:, None], np.asarray(info.get("disturbance_torque", np.zeros((n, 3)))), 0.0)
        previous, self._record = self._record, self._rows.capture(dist)
        ext = self._extend(obs, self.features(self._record))
        final_mask = np.asarray(info.get("_final_obs", np.zeros(n, dtype=bool)), dtype=bool)
        if "final_obs" in info and final_mask.any():
            info = dict(info)
            info["final_obs"] = self._final_obs(info, previous, final_mask)
        return ext, reward, terminated, truncated, info

    def _final_obs(self, info: Mapping[str, Any], previous: Mapping[str, np.ndarray], mask: np.ndarray) -> np.ndarray:
        """``info["final_obs"]`` with each masked row extended by the finished episode's last features."""
        idx = np.flatnonzero(mask)
        final_info = info.get("final_info", {})

        def last(key: str, default: np.ndarray) -> np.ndarray:
            source = final_info if key in final_info else info
            return np.asarray(source[key])[idx] if key in source else default

        record = {key: value[idx] for key, value in previous.items()}
        record["steps"] = record["steps"] + 1
        record["time"] = last("time", record["time"] + self._rows.control_dt)
        record["disturbance_torque"] = last("disturbance_torque", np.zeros((idx.size, 3)))
        feats = self.features(record, idx)
        rows = np.stack([np.asarray(info["final_obs"][i], dtype=np.float32) for i in idx])
        extended = self._extend(rows, feats)
        out = np.full(self.num_envs, None, dtype=object)
        for j, i in enumerate(idx):
            out[i] = extended[j]
        return out


# -- the training reward -------------------------------------------------------------------------------------------

REWARD_TERMS = REWARD_WEIGHTS._fields
"""The terms of :class:`TrainingReward`, each in ``info["train_reward_<term>"]``: the env's reward terms
(``quad_env.sim.layout.REWARD_WEIGHTS``), each computed the training's way."""

TRACKING_MODES = ("error", "log", "relative")
EFFORT_MODES = ("action", "residual", "none")


def _real(name: str, value: Any, low: float, high: float, low_open: bool = False) -> float:
    ok = isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool)
    x = float(value) if ok else np.nan
    if not (np.isfinite(x) and (x > low if low_open else x >= low) and x <= high):
        bracket = "(" if low_open else "["
        raise ValueError(f"{name} must be a number in {bracket}{low:g}, {high:g}], got {value!r}")
    return x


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
        errors outweigh the others.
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
        ``info["base_error_function"]`` (:class:`BaseShadow` under this wrapper): ``"error"``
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
        sizes = [self.num_envs] if groups is None else [_int("groups[]", g, 1) for g in groups]
        if sum(sizes) != self.num_envs:
            raise ValueError(f"groups must sum to num_envs = {self.num_envs}, got {list(groups or [])}")
        if tracking not in TRACKING_MODES:
            raise ValueError(f"tracking must be one of {', '.join(map(repr, TRACKING_MODES))}, got {tracking!r}")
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
        self.e0 = _real("e0", e0, 0.0, 2.0, low_open=True)
        self.effort = effort
        self.scale = _residual_scale(env) if scale is None else _real("scale", scale, 0.0, 1e3, low_open=True)
        self.dt = _real("dt", dt, 0.0, 1e3, low_open=True)
        self.weights = weights
        self.effort_weight = (
            weights.effort if effort_weight is None else _real("effort_weight", effort_weight, 0.0, MAX_REWARD_WEIGHT)
        )
        self._effort_factor = 1.0
        self.groups = sizes
        self._starts = np.cumsum([0, *sizes[:-1]])
        self._group_sizes = np.asarray(sizes, dtype=np.float64)
        self._row_group = np.repeat(np.arange(len(sizes)), sizes)
        self.error_level: np.ndarray | None = None  # e_bar of "relative", one per group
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

        tracking = term(e)
        if self.paired:
            if "base_error_function" not in info:
                raise ValueError("paired=True needs info['base_error_function']: wrap the env in BaseShadow")
            valid = np.asarray(info.get("_base_error_function", np.ones(n, dtype=bool)), dtype=bool)
            tracking = tracking - term(np.where(valid, np.asarray(info["base_error_function"], np.float64), e))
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
