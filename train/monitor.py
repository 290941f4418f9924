"""The training monitor: periodic evaluation on validation seeds, the best model, checkpoints, the critic warm-up.

:class:`TrainingMonitor` is an SB3 callback. Evaluation runs :func:`quad_env.evaluation.rollout` on a native env of
``eval.episodes`` envs (validation seeds) with :class:`train.loader.ResidualPolicy`, the object
:func:`train.loader.load_policy` returns, so the learning curve measures exactly what the leaderboard will; with
``env.suite`` it is the leaderboard's score on the suite's tasks (:func:`validation_objective`), and the residual
base's once. The best evaluation's model and statistics are kept, the curve is written (evaluations.json,
learning_curve.png) and checkpoints are taken, all at the start of a rollout (right after a policy update).
"""

from __future__ import annotations

import io
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from quad_env import seeds
from quad_env.files import write_atomic
from train.artifacts import NORMALIZER_SUFFIX, save_replay_buffer
from train.config import Config
from train.env_stack import critic_dim, make_native_env, make_residual_transform
from train.loader import ResidualPolicy
from train.model import actor_parameters
from train.runs import BEST_STATS, CHECKPOINTS, save_model, save_normalizer, write_json
from train.selection import beats_base, has_paired_ci, selection_key, selection_rank, time_to_beat

__all__ = ["TrainingMonitor", "beats_base", "time_to_beat", "validation_objective"]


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
            for p in actor_parameters(self.model):
                p.requires_grad_(not freeze)
            self.frozen = freeze

    # evaluation

    def evaluate(self) -> dict[str, Any]:
        """Evaluate the current policy on the validation episodes; record, log, save the best model.

        With a suite (``env.suite``), the policy runs on every training task with validation seeds, all tasks in
        lockstep (:meth:`quad_env.benchmark.SuiteObjective.run_together`, one policy over a
        :class:`train.envs.TaskMixVectorEnv` of the tasks' envs), and is scored by the leaderboard's score
        (:class:`quad_env.benchmark.SuiteObjective`), and so is the residual's base once; the best model is the
        lowest paired ratio to the base among the evaluations that beat it, or the lowest ratio if none did; without
        a base, the lowest score (:func:`train.selection.selection_rank`). Without a suite, the lowest IQM of the
        IAE on the training task."""
        record = self._evaluate_suite() if self.objective is not None else self._evaluate_task()
        record["wall_time"] = time.time() - self.wall_start
        self.records.append(record)
        self.last_eval = record["steps"]
        key = selection_key(record)
        for name, value in record.items():
            if isinstance(value, float):
                self.logger.record(f"eval/{name}", value)
        if record.get("vs_base", {}).get("ratio") is not None:
            self.logger.record("eval/vs_base", record["vs_base"]["ratio"])
        best = self._best_record()
        if best is None or selection_rank(record) < selection_rank(best):
            self.best = {"steps": record["steps"], key: record[key]}
            if "vs_base" in record:
                self.best["paired_ratio"] = record["vs_base"]["ratio"]
            save_model(self.model, self.run_dir / "best_model.zip")
            save_normalizer(self.model.get_vec_normalize_env(), self.run_dir / BEST_STATS)
        self.write_curve()
        if self.on_evaluation is not None:
            self.on_evaluation(record, self.best)
        return record

    def _best_record(self) -> dict[str, Any] | None:
        """The evaluation record of :attr:`best` (None before the first)."""
        if self.best is None:
            return None
        return next((r for r in reversed(self.records) if r.get("steps") == self.best["steps"]), self.best)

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
        from train.task_mix import TaskMixVectorEnv

        objective = self.objective
        results = {"agent": objective.run_together(lambda envs: self._policy_for(TaskMixVectorEnv(envs)))}
        res = self.config.residual
        if res is not None:
            if self._base_results is None:
                self._base_results = objective.run(res.base, res.base_kwargs, "base")
            results["base"] = self._base_results
        computed = objective.scores(results, intervals=res is not None)
        scores = computed["scores"]
        record = {
            "steps": int(self.num_timesteps),
            "score": float(scores["agent"]["overall"]),
            "tasks": {t: float(v) for t, v in scores["agent"]["tasks"].items()},
            "failure_rate": float(np.mean([r["aggregate"]["failure_rate"] for r in results["agent"].values()])),
        }
        if res is not None:
            record["base_score"] = float(scores["base"]["overall"])
            self.base_score = {"score": record["base_score"], "tasks": scores["base"]["tasks"]}
            paired = computed["wins"]["agent"]["base"]  # the agent's IAE over the base's, on the same episodes
            record["vs_base"] = {k: paired[k] for k in ("ratio", "ci", "tasks_won", "tasks_lost")}
        return record

    def write_curve(self) -> None:
        write_json(self.run_dir / "evaluations.json", self.evaluations())
        _plot_curve(self.records, self.run_dir / "learning_curve.png", self.config)

    def evaluations(self) -> dict[str, Any]:
        ev = self.config.eval
        out = {"seed": ev.seed, "episodes": ev.episodes, "best": self.best, "evaluations": self.records}
        if self.objective is not None:
            out["suite"] = self.objective.suite.suite
            out["reference"] = self.objective.suite.reference
            out["base"] = self.base_score
            out["selected"] = self.selection()
            out["time_to_beat_base"] = time_to_beat(self.records)
        return out

    def selection(self) -> str:
        """``"base"`` when a residual run's best evaluation does not beat its base (then the run's policy is the
        base controller: :func:`train.loader.load_policy`), else ``"model"``. Beating the base means the paired
        ratio's 95% CI on the validation episodes lies below 1 (``vs_base``; a record without one, from an older
        run: a lower score than the base's), so that a run never ships a model that validation cannot tell from
        its base."""
        if self.best is None or self.base_score is None or "score" not in self.best:
            return "model"
        best = [r for r in self.records if r.get("steps") == self.best["steps"] and "score" in r]
        if best and has_paired_ci(best[-1]):
            return "model" if beats_base(best[-1]) else "base"
        return "model" if self.best["score"] < self.base_score["score"] else "base"

    # checkpoints

    def checkpoint(self) -> None:
        steps = int(self.num_timesteps)
        ckpt = self.run_dir / CHECKPOINTS
        model, stats = f"model_{steps}.zip", f"vecnormalize_{steps}{NORMALIZER_SUFFIX}"
        save_model(self.model, ckpt / model)
        save_normalizer(self.model.get_vec_normalize_env(), ckpt / stats)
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
            for name in ("best_model.zip", BEST_STATS):
                write_atomic(ckpt / name, (self.run_dir / name).read_bytes())
        self.last_checkpoint = steps
        write_json(ckpt / "latest.json", latest)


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
    write_atomic(path, buf.getvalue())
