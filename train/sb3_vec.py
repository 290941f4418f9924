"""Stable-Baselines3 adapter for the native vector env: the only place that couples ``quad_env`` to SB3.

``quad_env`` itself depends on Gymnasium only. SB3 2.x does not consume Gymnasium ``VectorEnv`` objects; it has its
own :class:`stable_baselines3.common.vec_env.VecEnv` API. :class:`SB3VecEnv` exposes a
:class:`quad_env.vector_env.QuadSO3TrackVectorEnv` (all ``num_envs`` episodes simulated as one batch) through that
API, so that SB3 algorithms train on it without ``DummyVecEnv``'s per-env Python loop::

    from stable_baselines3 import PPO
    from train.sb3_vec import make_sb3_vec_env

    env = make_sb3_vec_env("QuadSO3Track-Nominal-v0", n_envs=8, seed=0)  # VecMonitor(SB3VecEnv(...))
    model = PPO("MlpPolicy", env).learn(100_000)

Conversion (it matches what ``DummyVecEnv`` produces from N single envs):

* the vector env runs in ``AutoresetMode.SAME_STEP``: a finished env is reset inside the step, and the returned
  observation is the first one of its next episode;
* ``step_wait`` returns ``(obs, rewards, dones, infos)``: ``obs`` float32 ``(N, obs_dim)``, ``rewards`` float32
  ``(N,)``, ``dones = terminated | truncated`` (bool), and ``infos`` a list of ``N`` dicts built from the vector
  env's dict of arrays (entries whose ``_key`` mask is False are left out; 0-d values become Python scalars,
  others stay arrays). For a done env the dict is the info of the episode's last step (``final_info``) plus
  ``"terminal_observation"`` (its last observation, ``final_obs``). Every dict has
  ``"TimeLimit.truncated" = truncated and not terminated``, which SB3 uses to bootstrap at time limits;
* ``reset()`` seeds env ``i`` with the seed that :meth:`seed` stored for it (``seed + i``) and passes the options
  stored by :meth:`set_options`, then clears both, as SB3 2.x specifies. Envs without a stored seed keep their
  generators (a fresh, unseeded vector env draws from OS entropy).

The vector env is *one* object shared by all ``N`` envs, so the per-env accessors read or act on that object:
``get_attr(name, indices)`` returns ``[getattr(venv, name)] * len(indices)`` (the same object repeated);
``set_attr`` and ``env_method`` act on the whole vector env once and therefore accept only ``indices`` covering
every env (``env_method`` returns its one result repeated per env); ``env_is_wrapped`` is all False (there are no
per-env ``gym.Env`` objects to wrap). The vector env does not render: ``render()`` warns and returns None,
``render(mode)`` for a mode raises ``NotImplementedError``, ``get_images()`` is ``[]``; render a single
``QuadSO3TrackEnv(render_mode="rgb_array")`` instead.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from stable_baselines3.common.vec_env import VecEnv, VecMonitor
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvObs, VecEnvStepReturn

import quad_env  # noqa: F401  (registers the environment ids)

__all__ = ["SB3VecEnv", "make_sb3_vec_env"]

_FINAL_KEYS = ("final_obs", "_final_obs", "final_info", "_final_info")


class SB3VecEnv(VecEnv):
    """SB3 ``VecEnv`` view of a Gymnasium ``VectorEnv`` in ``SAME_STEP`` autoreset mode (see the module docstring).

    :param venv: the vector env, normally a :class:`quad_env.vector_env.QuadSO3TrackVectorEnv` built with
        ``autoreset_mode=AutoresetMode.SAME_STEP`` (use :func:`make_sb3_vec_env`). It must report that mode in
        ``venv.metadata["autoreset_mode"]``, have Box spaces, and return ``info`` as a dict of arrays with
        ``_key`` masks. The adapter owns it: :meth:`close` closes it.
    :param info_keys: the info keys copied into SB3's per-env dicts (None: all). The copy is a Python loop over
        envs and keys on every step, the largest cost of a step at a few hundred envs; SB3's learners read only
        ``terminal_observation`` and ``TimeLimit.truncated`` (always there) and the ``episode`` that ``VecMonitor``
        adds, so a trainer passes ``()``. With a selection, a done env's dict holds its final observation but not
        its final info.
    """

    def __init__(self, venv: VectorEnv, info_keys: Sequence[str] | None = None):
        if not isinstance(venv, VectorEnv):
            raise TypeError(f"SB3VecEnv needs a gymnasium.vector.VectorEnv, got {type(venv).__name__}")
        mode = venv.metadata.get("autoreset_mode")
        if isinstance(mode, str):
            mode = AutoresetMode(mode)
        if mode != AutoresetMode.SAME_STEP:
            raise ValueError(
                f"SB3VecEnv needs a vector env in AutoresetMode.SAME_STEP (SB3 expects the reset observation in the "
                f"step that ends an episode), got autoreset_mode={mode!r}; build it with "
                f"gymnasium.make_vec(..., autoreset_mode=AutoresetMode.SAME_STEP) or use make_sb3_vec_env"
            )
        self.venv = venv  # before VecEnv.__init__, which calls get_attr("render_mode")
        self.info_keys = None if info_keys is None else tuple(info_keys)
        self.spec = getattr(venv, "spec", None)  # VecMonitor reads spec.id for its log header
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self._actions: np.ndarray | None = None

    # -- SB3 VecEnv API ------------------------------------------------------------------------------------------

    def reset(self) -> VecEnvObs:
        """Reset every env with the seeds from :meth:`seed` and the options from :meth:`set_options`, then clear them.

        The options must be the same for all envs (the vector env's options, such as ``{"task": ...}``, apply to
        all of them); ``reset_mask`` is not accepted (SB3's ``reset`` resets every env).
        """
        options = self._common_options()
        seeds = list(self._seeds)
        seeded = np.array([s is not None for s in seeds], dtype=bool)
        if seeded.all() or not seeded.any():
            obs, info = self.venv.reset(seed=seeds if seeded.all() else None, options=options or None)
        else:  # seed some envs, keep the generators of the others: two masked resets
            self.venv.reset(seed=seeds, options={**options, "reset_mask": seeded})
            obs, info = self.venv.reset(options={"reset_mask": ~seeded})
        self.reset_infos = _unbatch_info(info, self.num_envs)
        self._reset_seeds()
        self._reset_options()
        self._actions = None
        return np.array(obs, dtype=np.float32)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_wait() called without a pending step_async(actions)")
        actions, self._actions = self._actions, None
        obs, reward, terminated, truncated, info = self.venv.step(actions)
        terminated = np.asarray(terminated, dtype=bool)
        truncated = np.asarray(truncated, dtype=bool)
        dones = terminated | truncated
        keep = self.info_keys
        infos = _unbatch_info(
            {k: v for k, v in info.items() if k not in _FINAL_KEYS and (keep is None or k.lstrip("_") in keep)},
            self.num_envs,
        )
        done_idx = np.flatnonzero(dones)
        if done_idx.size and keep is not None:  # the final observation only (SB3 bootstraps truncations from it)
            for i in done_idx:
                infos[i]["terminal_observation"] = np.array(info["final_obs"][i], dtype=np.float32)
        elif done_idx.size:
            final_mask = np.asarray(info.get("_final_obs", np.zeros(self.num_envs, dtype=bool)), dtype=bool)
            if not final_mask[done_idx].all():
                raise RuntimeError("the vector env ended an episode without info['final_obs'] (not SAME_STEP?)")
            final_infos = _unbatch_info(info.get("final_info", {}), self.num_envs)
            for i in done_idx:
                if final_infos[i]:
                    infos[i] = final_infos[i]
                infos[i]["terminal_observation"] = np.array(info["final_obs"][i], dtype=np.float32)
        for i in range(self.num_envs):
            infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        return np.array(obs, dtype=np.float32), np.asarray(reward, dtype=np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    # -- attribute access: one shared object ---------------------------------------------------------------------

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """``[getattr(venv, attr_name)] * len(indices)``: the same (shared) object for every env."""
        value = getattr(self.venv, attr_name)
        return [value] * len(self._indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """``setattr(venv, attr_name, value)`` once; ``indices`` must cover every env (they share the object)."""
        self._require_all(indices, "set_attr")
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        """Call ``venv.<method_name>(*args, **kwargs)`` once; return the result repeated once per env.

        ``indices`` must cover every env: the call acts on the whole vector env.
        """
        self._require_all(indices, "env_method")
        result = getattr(self.venv, method_name)(*method_args, **method_kwargs)
        return [result] * self.num_envs

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        """All False: the envs are rows of one batched simulation, not ``gym.Env`` objects that could be wrapped."""
        return [False] * len(self._indices(indices))

    # -- rendering: not supported --------------------------------------------------------------------------------

    def render(self, mode: str | None = None) -> np.ndarray | None:
        """Not supported. Without ``mode``: warn and return None (SB3's behaviour for ``render_mode=None``)."""
        if mode is not None:
            raise NotImplementedError(
                f"SB3VecEnv cannot render (mode={mode!r}): the batched vector env has no renderer; "
                "render a single quad_env QuadSO3TrackEnv(render_mode='rgb_array') instead"
            )
        warnings.warn("SB3VecEnv does not render; render a single QuadSO3TrackEnv instead", UserWarning, stacklevel=2)
        return None

    def get_images(self) -> Sequence[np.ndarray | None]:
        """``[]``: there is no renderer (see :meth:`render`)."""
        return []

    # -- helpers -------------------------------------------------------------------------------------------------

    def _indices(self, indices: VecEnvIndices) -> list[int]:
        idx = [int(i) for i in self._get_indices(indices)]
        bad = [i for i in idx if not -self.num_envs <= i < self.num_envs]
        if bad:
            raise IndexError(f"env index {bad[0]} out of range for {self.num_envs} envs")
        return idx

    def _require_all(self, indices: VecEnvIndices, what: str) -> None:
        if {i % self.num_envs for i in self._indices(indices)} != set(range(self.num_envs)):
            raise ValueError(
                f"{what} acts on the whole vector env (one object shared by all {self.num_envs} envs); "
                f"indices must be None or cover every env, got {indices!r}"
            )

    def _common_options(self) -> dict[str, Any]:
        first = self._options[0] if self._options else {}
        for other in self._options[1:]:
            if other.keys() != first.keys() or not all(_same(other[k], first[k]) for k in first):
                raise ValueError(
                    "SB3VecEnv.set_options: the vector env applies one set of reset options to all envs; "
                    "per-env options must be identical"
                )
        if "reset_mask" in first:
            raise ValueError("reset option 'reset_mask' is not supported: SB3's reset() resets every env")
        return dict(first)


def _same(a: Any, b: Any) -> bool:
    try:
        return bool(a == b)
    except ValueError:  # arrays (or objects holding them)
        return bool(np.array_equal(a, b))


def _scalar(value: Any) -> Any:
    """0-d numpy values as Python scalars; arrays copied (so infos do not alias the env's buffers)."""
    if isinstance(value, np.ndarray):
        return value.item() if value.ndim == 0 else value.copy()
    if isinstance(value, np.generic):
        return value.item()
    return value


def _unbatch_info(info: dict[str, Any], num_envs: int) -> list[dict[str, Any]]:
    """Gymnasium vector info (dict of arrays with ``_key`` masks, possibly nested) -> SB3's list of per-env dicts."""
    out: list[dict[str, Any]] = [{} for _ in range(num_envs)]
    for key, value in info.items():
        if key.startswith("_") and key[1:] in info:
            continue  # a mask
        mask = info.get(f"_{key}")
        rows = _unbatch_info(value, num_envs) if isinstance(value, dict) else None
        for i in range(num_envs):
            if mask is None or mask[i]:
                out[i][key] = rows[i] if rows is not None else _scalar(value[i])
    return out


def make_sb3_vec_env(
    env_id: str = "QuadSO3Track-v0",
    n_envs: int = 8,
    seed: int | None = None,
    monitor: bool = True,
    **env_kwargs: Any,
) -> VecEnv:
    """An SB3 ``VecEnv`` of ``n_envs`` episodes of ``env_id`` simulated as one batch.

    Builds the native vector env with ``gymnasium.make_vec(env_id, num_envs=n_envs,
    vectorization_mode="vector_entry_point", autoreset_mode=AutoresetMode.SAME_STEP, **env_kwargs)`` (Gymnasium
    rejects ``vector_kwargs`` in that mode: the vector env's own arguments go in the keyword arguments), wraps it
    in :class:`SB3VecEnv`, stores ``seed`` (env ``i`` gets ``seed + i`` at the next ``reset()``) and, with
    ``monitor``, wraps the result in SB3's ``VecMonitor`` (episode returns and lengths in ``info["episode"]``).

    :param env_kwargs: env arguments (``task``, ``max_episode_steps``, ``max_rate``, ``privileged``, ...), as for
        ``gymnasium.make``; they override the registered ones.
    """
    mode = env_kwargs.pop("autoreset_mode", AutoresetMode.SAME_STEP)
    if (AutoresetMode(mode) if isinstance(mode, str) else mode) != AutoresetMode.SAME_STEP:
        raise ValueError(f"make_sb3_vec_env needs autoreset_mode SAME_STEP, got {mode!r}")
    venv = gym.make_vec(
        env_id,
        num_envs=n_envs,
        vectorization_mode="vector_entry_point",
        autoreset_mode=AutoresetMode.SAME_STEP,
        **env_kwargs,
    )
    env: VecEnv = SB3VecEnv(venv)
    if seed is not None:
        env.seed(seed)
    if monitor:
        env = VecMonitor(env)
    return env
