"""The base on the same episodes: :class:`BaseShadow` flies a twin of the env with the base controller alone, on
the same episodes and random numbers, for a reward paired with the base's error
(:class:`train.reward.TrainingReward`'s ``paired``)."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv, VectorWrapper

from quad_env.wrappers import base_reset_hook
from train.task_mix import cores_of
from train.vector import autoreset_mode, reset_mask

__all__ = ["BaseShadow"]


class BaseShadow(VectorWrapper):
    """The base controller alone on a twin of each env, on the same random numbers: the error it makes on the
    episode that the policy flies, for a paired reward (:class:`train.reward.TrainingReward`'s ``paired``).

    Why: the score compares controllers per episode, on the same seeds; in training, one episode's return differs
    from another's mostly by its draw (payload, events, sensor noise), not by the policy. The twin flies every
    episode that the env flies with the base alone -- the same initial state, payload, events and noise, since a
    quad_env env draws an episode and its noise from its own per-env generator -- so ``e - e_base`` is the policy's
    own effect on the episode, and its expectation over episodes the same as ``e``'s up to a constant (the base's
    error does not depend on the policy): an unbiased and much less noisy training signal.

    :param env: a native quad_env vector env in SAME_STEP autoreset mode, or a
        :class:`train.task_mix.TaskMixVectorEnv` of them.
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
        if autoreset_mode(env) != AutoresetMode.SAME_STEP:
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

    @property
    def stepped_observation(self) -> np.ndarray | None:
        """The twin's observation after its last step, before the resets queued since: for a row whose episode
        has just ended, the twin's last observation of that episode (None before the first reset is done)."""
        return self._observation

    def reset(self, *, seed: Any = None, options: dict[str, Any] | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        self._resets.append((seed, options, reset_mask(options, self.num_envs)))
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
