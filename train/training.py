"""Training a config into a run directory, and resuming one: :func:`train`, :func:`resume`.

:func:`train` sets the threads first (:func:`set_threads`: one torch and one numba thread by default, since
torch's, numba's and other processes' threads would otherwise compete for the same few cores, and the env's
parallel kernels stall when they do), claims the run directory (:func:`train.runs.claim_run_dir`), builds the
training env (:func:`train.env_stack.make_training_env`) and the model (:func:`train.model.build_model`), and
learns with SB3's progress bar and :class:`train.monitor.TrainingMonitor`. Bad input is refused before anything is
written: the config (:mod:`train.config`; ``env.id`` must be a quad_env id) and the device
(:func:`train.model.check_device`). ``n_timesteps`` is rounded up to whole rollouts (:func:`whole_rollouts`; SB3
would run them anyway) and config.yaml records the count that runs. A directory whose run stopped before its first
checkpoint holds nothing to resume: a re-run with the same directory, or :func:`resume`, trains it afresh there.

Checkpoints are taken at the start of a rollout (after the previous update), so :func:`resume` continues from the
latest one -- model weights, optimizer state, VecNormalize statistics, replay buffer, ``num_timesteps``,
evaluations so far -- with ``reset_num_timesteps=False`` and the same total step target: the step count and the
schedules equal an uninterrupted run's, but the result is not bit-identical (the env episodes and random streams
after the checkpoint are fresh: SB3 does not save them).
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.callbacks import CallbackList
from stable_baselines3.common.utils import set_random_seed

from quad_env.files import write_atomic
from quad_env.sim.jit import set_num_threads
from train.artifacts import NORMALIZER_SUFFIX, Normalizer, load_replay_buffer
from train.config import Config, dump_config, load_config
from train.env_stack import make_training_env
from train.model import build_model, check_device, load_run_model
from train.monitor import TrainingMonitor
from train.runs import (
    BEST_STATS,
    CHECKPOINTS,
    claim_run_dir,
    new_run_dir,
    read_latest,
    resumable,
    save_model,
    save_normalizer,
)

__all__ = ["resume", "rollout_size", "set_threads", "train", "whole_rollouts"]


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


def set_threads(config: Config) -> None:
    """``torch.set_num_threads(torch_threads)`` and the env kernels' threads (``numba_threads``)."""
    torch.set_num_threads(config.torch_threads)
    set_num_threads(config.numba_threads)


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
    save_model(model, run_dir / "model.zip")
    save_normalizer(model.get_vec_normalize_env(), run_dir / f"vecnormalize{NORMALIZER_SUFFIX}")
    if monitor.last_checkpoint != model.num_timesteps or not (run_dir / CHECKPOINTS / "latest.json").exists():
        monitor.checkpoint()
    if model.num_timesteps != config.n_timesteps:
        write_atomic(run_dir / "config.yaml", dump_config(config.replace(n_timesteps=int(model.num_timesteps))))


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
    run_dir = Path(run_dir) if run_dir is not None else new_run_dir(config)
    reused = claim_run_dir(run_dir, config)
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
    ckpt = run_dir / CHECKPOINTS
    if not resumable(run_dir):
        return train(config, run_dir, device=device, progress_bar=progress_bar, callbacks=callbacks, note=note,
                     on_evaluation=on_evaluation)  # fmt: skip
    latest = read_latest(ckpt)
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
    model = load_run_model(config, model_path, env.observation_space, env.action_space, trust_pickle=trust_pickle,
                            env=env, device=device, tensorboard_log=str(run_dir / "tb"))  # fmt: skip
    if latest.replay_buffer:
        load_replay_buffer(model, ckpt / latest.replay_buffer, trust_pickle)
    if model.num_timesteps != steps:
        raise ValueError(f"{model_path}: num_timesteps {model.num_timesteps} != checkpoint {steps}")
    write_atomic(run_dir / "config.yaml", dump_config(config))
    # Fresh episodes after the checkpoint (SB3 does not save the env state); seeded, in the training range.
    set_random_seed(config.seed + steps)
    env.seed(config.seed)
    model._last_obs = None
    model._last_episode_starts = np.ones(config.env.n_envs, dtype=bool)
    # Back to the checkpoint's best model (a later one came from the lost part of the run).
    for name in ("best_model.zip", BEST_STATS, "best_vecnormalize.pkl"):
        if (ckpt / name).exists():
            write_atomic(run_dir / name, (ckpt / name).read_bytes())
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
