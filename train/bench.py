"""Training throughput: ``python -m train.bench [CONFIG ...] [--rollouts K] [--set k=v ...]``.

For each config (default: every ``configs/*.yaml`` of the checkout) it builds the training env and the model as
``python -m train.<algo>`` does (threads included), runs one rollout and its update as a warm-up (numba
compilation, torch's first calls), then times ``K`` more rollouts with their updates: env steps per second of
SB3's ``learn`` (collection and gradient steps). It also times two validation evaluations and prints the rate
with evaluations amortized as a run of that config does them: what a run gets end to end. The second evaluation
is a run's every ``eval.freq`` steps; what the first takes beyond it is done once per run (the base's and the
reference's validation episodes, with a suite, and the learning curve's first plot), amortized over
``n_timesteps``. Last, the bare vector env's rate at the same batch size (``quad_env.bench.vector_env``, task
``full``, 1 s) and the learner's share of it: what the learning stack leaves of the simulator's speed. Nothing is
written (no run directory, no TensorBoard logs).

``--to-beat`` instead trains each config as ``python -m train.<algo>`` would, into a temporary directory, until
its validation first beats the residual's base (the paired ratio's 95% CI below 1; :func:`train_until_beaten`), and
prints that wall time (from the start of training, the first evaluations included) or that no evaluation did
within ``n_timesteps``.

A rollout is ``n_steps * n_envs`` env steps for PPO and RecurrentPPO (:func:`train.common.rollout_size`); for
SAC, at least 4096 env steps after ``learning_starts``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback

from quad_env.bench import vector_env
from train.common import TrainingMonitor, build_model, make_training_env, rollout_size, set_threads
from train.config import ALGORITHMS, Config, load_config
from train.monitor import time_to_beat

__all__ = ["StopWhenBeaten", "Throughput", "main", "measure", "throughput", "train_until_beaten"]

CONFIGS = Path(__file__).resolve().parent.parent / "configs"


class Throughput(dict):
    """``{"learn": env steps/s of learn, "eval_s": an evaluation (s), "first_eval_s": the first one, with a run's
    one-time work (s), "end_to_end": env steps/s with an evaluation every eval.freq steps and the one-time work
    once in n_timesteps, "rollout": env steps per rollout}``; from :func:`measure` also ``"env"``, the bare vector
    env's steps/s at the config's ``n_envs``."""


def _algo_of(path: Path) -> str:
    """The algorithm a config file names (``algo.name``), as its CLI would be chosen."""
    from quad_env.schema import load_yaml

    raw = load_yaml(path, "config") or {}
    name = (raw.get("algo") or {}).get("name", "ppo") if isinstance(raw, dict) else "ppo"
    if name not in ALGORITHMS:
        raise ValueError(f"{path}: algo.name {name!r} is not one of {', '.join(ALGORITHMS)}")
    return name


def measure(config: Config, rollouts: int = 3) -> Throughput:
    """Time ``rollouts`` rollouts (after one warm-up rollout) and two evaluations of ``config``.

    For SAC a "rollout" here is at least 4096 env steps (whole ``train_freq * n_envs`` collections), and the
    warm-up also covers ``learning_starts``, so that the timed steps include the gradient steps."""
    size = rollout_size(config)
    if size is None:
        raise ValueError(f"{config.name}: train_freq in episodes has no fixed rollout size to time")
    warmup = size
    if config.algo.name == "sac":
        size *= -(-4096 // size)
        warmup = int(config.algo.get("learning_starts")) + size
    set_threads(config)
    env = make_training_env(config)
    env.seed(config.seed)
    model = build_model(config, env)
    with tempfile.TemporaryDirectory() as tmp:
        monitor = TrainingMonitor(config, Path(tmp))
        try:
            model.learn(total_timesteps=warmup, reset_num_timesteps=False)  # warm-up
            start = time.perf_counter()
            model.learn(total_timesteps=rollouts * size, reset_num_timesteps=False)
            learn = time.perf_counter() - start
            monitor.init_callback(model)
            evaluations = []
            for _ in range(2):
                start = time.perf_counter()
                monitor.evaluate()
                evaluations.append(time.perf_counter() - start)
        finally:
            env.close()
            if monitor.eval_env is not None:
                monitor.eval_env.close()
    first, evaluation = evaluations
    out = throughput(rollouts * size, learn, first, evaluation, config.eval.freq, config.n_timesteps, size)
    out["env"] = vector_env(config.env.n_envs, seconds=1.0)
    return out


def throughput(
    steps: int, learn_s: float, first_eval_s: float, eval_s: float, eval_freq: int, n_timesteps: int, rollout: int
) -> Throughput:
    """The :class:`Throughput` of timings: ``steps`` env steps of ``learn`` in ``learn_s`` s, the first evaluation
    in ``first_eval_s`` s and the next one in ``eval_s`` s, for a run of ``n_timesteps`` env steps with an
    evaluation every ``eval_freq`` of them (``rollout``: env steps per rollout, reported as is).

    A run spends per env step ``learn_s / steps + eval_s / eval_freq + max(first_eval_s - eval_s, 0) /
    n_timesteps``: ``end_to_end`` is its inverse."""
    per_step = learn_s / steps + eval_s / eval_freq + max(first_eval_s - eval_s, 0.0) / n_timesteps
    return Throughput(learn=steps / learn_s, eval_s=eval_s, first_eval_s=first_eval_s, end_to_end=1.0 / per_step,
                      rollout=rollout)  # fmt: skip


class StopWhenBeaten(BaseCallback):
    """Stops training once an evaluation beat the base: give :meth:`record` as the monitor's ``on_evaluation``.
    :attr:`beaten` is :func:`train.monitor.time_to_beat` of the evaluations seen (None until one beat the base)."""

    def __init__(self) -> None:
        super().__init__(verbose=0)
        self.records: list[dict[str, Any]] = []
        self.beaten: dict[str, Any] | None = None

    def record(self, record: dict[str, Any], best: dict[str, Any] | None = None) -> None:
        self.records.append(record)
        self.beaten = time_to_beat(self.records)

    def _on_step(self) -> bool:
        return self.beaten is None


def train_until_beaten(config: Config) -> tuple[dict[str, Any] | None, float]:
    """Train ``config`` (a residual config with a suite) in a temporary directory until its validation first
    beats the base: ``(time_to_beat record or None, wall time of the whole run (s))``."""
    from train.training import train

    if config.residual is None or config.env.suite is None:
        raise ValueError(f"{config.name}: --to-beat needs a residual section and env.suite (a base to beat)")
    stop = StopWhenBeaten()
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        train(config, Path(tmp) / "run", progress_bar=False, callbacks=[stop], on_evaluation=stop.record,
              note=lambda message: None)  # fmt: skip
    return stop.beaten, time.perf_counter() - start


def _print_time_to_beat(paths: Sequence[Path], configs: Sequence[Config]) -> None:
    for path, config in zip(paths, configs, strict=True):
        beaten, wall = train_until_beaten(config)
        if beaten is None:
            print(f"{path.stem}: never beat the base within {config.n_timesteps:,} env steps ({wall:.0f} s)")
        else:
            low, high = beaten["ci"]
            print(f"{path.stem}: first beat the base at {beaten['wall_time']:.0f} s ({beaten['steps']:,} env steps): "
                  f"paired ratio {beaten['ratio']:.4f} [{low:.4f}, {high:.4f}]", flush=True)  # fmt: skip


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m train.bench", description=__doc__.split("\n\n")[0])
    p.add_argument("configs", nargs="*", help="config files (default: configs/*.yaml)")
    p.add_argument("--rollouts", type=int, default=3, help="timed rollouts per config (after one warm-up)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override for every config")
    p.add_argument("--to-beat", action="store_true", help="train until validation beats the base; print the time")
    args = p.parse_args(argv)
    if args.rollouts < 1:
        print("error: --rollouts must be >= 1", file=sys.stderr)
        return 2
    paths = [Path(c) for c in args.configs] or sorted(CONFIGS.glob("*.yaml"))
    try:
        configs = [load_config(path, algo=_algo_of(path), overrides=args.set) for path in paths]
    except (ValueError, FileNotFoundError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.to_beat:
        try:
            _print_time_to_beat(paths, configs)
        except ValueError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        return 0
    print(f"{'config':<28} {'algo':<14} {'envs':>5} {'rollout':>8} {'learn steps/s':>14} {'eval s':>7} "
          f"{'first eval s':>13} {'end-to-end steps/s':>19} {'env steps/s':>12} {'share':>6}")  # fmt: skip
    for path, config in zip(paths, configs, strict=True):
        t: Any = measure(config, args.rollouts)
        print(f"{path.stem:<28} {config.algo.name:<14} {config.env.n_envs:>5} {t['rollout']:>8} "
              f"{t['learn']:>14,.0f} {t['eval_s']:>7.1f} {t['first_eval_s']:>13.1f} {t['end_to_end']:>19,.0f} "
              f"{t['env']:>12,.0f} {t['learn'] / t['env']:>6.1%}", flush=True)  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
