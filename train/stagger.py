"""Staggered episode starts: :class:`StaggeredStarts` truncates the first episode of each env after a random
number of steps, so that envs reset together drift apart and every rollout holds the same mix of episode phases."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv, VectorWrapper

from train.vector import autoreset_mode, integer, is_mask, reset_mask

__all__ = ["StaggeredStarts"]

_FINAL_KEYS = ("final_obs", "_final_obs", "final_info", "_final_info")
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
        if autoreset_mode(env) != AutoresetMode.SAME_STEP:
            raise ValueError(f"env must be in AutoresetMode.SAME_STEP, got {env.metadata.get('autoreset_mode')!r}")
        self.max_steps = integer("max_steps", max_steps, 1)
        if seed is not None:
            seed = integer("seed", seed, 0)
        self.seed = seed
        self._rng: np.random.Generator | None = None
        self.lengths = np.zeros(self.num_envs, dtype=np.int64)
        self.elapsed = np.zeros(self.num_envs, dtype=np.int64)

    def reset(self, *, seed: Any = None, options: dict[str, Any] | None = None):
        mask = reset_mask(options, self.num_envs)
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
        if key in _FINAL_KEYS or is_mask(info, key):
            continue
        rows = np.array(value)
        if key in old_info and old.any():
            rows[old] = np.asarray(old_info[key])[old]
        final_info[key], final_info[f"_{key}"] = rows, mask.copy()
    info["final_obs"], info["_final_obs"] = final_obs, mask
    info["final_info"], info["_final_info"] = final_info, mask.copy()
    return info
