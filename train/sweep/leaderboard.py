"""The held-out leaderboard evaluation of a sweep's best point (:func:`quad_env.benchmark.evaluate`): planned and
checked before anything runs (:func:`plan_leaderboard`), run once every trial has run (:func:`run_leaderboard`).

It evaluates the suite's reference, the residual's base when it is an entrant of the suite, and each seed's run of
the best point as a model entrant; the summary's section keeps each one's overall score with its 95% CI and each
run's paired ratio to the base.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from train.sweep.points import Sweep


@dataclass(frozen=True)
class LeaderboardPlan:
    """What the held-out evaluation runs: the suite, its tasks and episodes, the reference and the base."""

    suite: Any  # quad_env.benchmark.Suite
    tasks: list[Any]
    episodes: int
    reference: Any  # Entrant
    base: Any | None  # Entrant: the residual's base, when it is an entrant of the suite


def plan_leaderboard(sweep: Sweep, tasks: Sequence[str] = (), episodes: int | None = None) -> LeaderboardPlan:
    """The leaderboard evaluation of the sweep (checked before anything runs: task names, episodes): the training
    config's suite (default: the packaged default suite), ``tasks`` (default all) and ``episodes`` (default the
    suite's)."""
    from quad_env.benchmark import DEFAULT_SUITE, LeaderboardError, check_seeds, load_suite, unknown_names

    config = sweep.base_config
    suite = config.env.loaded_suite() or load_suite(DEFAULT_SUITE)
    unknown = unknown_names("task", list(tasks), [t.name for t in suite.tasks], "the suite's tasks")
    if unknown:
        raise LeaderboardError(f"--leaderboard-tasks: {unknown}")
    chosen = [t for t in suite.tasks if not tasks or t.name in tasks]  # suite order keeps the seeds
    episodes = suite.episodes if episodes is None else episodes
    try:
        check_seeds(suite.heldout_seed, len(chosen), episodes)
    except LeaderboardError as err:
        raise LeaderboardError(f"--leaderboard-episodes: {err}") from None
    res = config.residual
    base = None
    if res is not None and res.entrant is not None and res.entrant in {e.name for e in suite.entrants}:
        if load_suite(res.suite).name == suite.name:
            base = suite.entrant(res.entrant)
    return LeaderboardPlan(suite, chosen, episodes, suite.entrant(suite.reference), base)


def run_leaderboard(plan: LeaderboardPlan, summary: Mapping[str, Any], out: Path, command: str) -> dict[str, Any]:
    """Evaluate the reference, the base and each seed's run of the best point on the held-out seeds; write the
    leaderboard's outputs into ``out`` and return the summary's leaderboard section."""
    from quad_env.benchmark import evaluate, model_entrant, write_outputs

    best = summary["best"]
    runs = [r for r in summary["trials"] if r["point"] == best["point"]]
    models = {}
    for r in runs:
        run_dir = Path(r["run_dir"])
        if (run_dir / "best_model.zip").is_file() or (run_dir / "model.zip").is_file():
            name = f"{best['point']}-seed{r['seed']}"
            models[name] = (r, model_entrant(run_dir).model_copy(update={"name": name}))
    entrants = [plan.reference]
    if plan.base is not None and plan.base.name != plan.reference.name:
        entrants.append(plan.base)
    entrants += [e for _, e in models.values()]
    doc, errors = evaluate(plan.suite, entrants, plan.tasks, plan.episodes, command=command, note=print)
    write_outputs(out, doc)
    scores, wins = doc["scores"], doc.get("wins") or {}

    def entry(name: str) -> dict[str, Any]:
        s = scores.get(name) or {}
        return {"name": name, "overall": s.get("overall"), "overall_ci": s.get("overall_ci")}

    section: dict[str, Any] = {
        "suite": plan.suite.name,
        "version": plan.suite.version,
        "tasks": [t.name for t in plan.tasks],
        "episodes": plan.episodes,
        "reduced": len(plan.tasks) < len(plan.suite.tasks) or plan.episodes != plan.suite.episodes,
        "results": str(out / "results.json"),
        "reference": entry(plan.reference.name),
        "base": entry(plan.base.name) if plan.base is not None else None,
        "models": [],
        "errors": errors,
    }
    for name, (r, _) in models.items():
        row = {**entry(name), "seed": r["seed"], "run_dir": r["run_dir"], "selected": r["selected"]}
        vs = wins.get(name, {}).get(plan.base.name) if plan.base is not None else None
        row["vs_base"] = None if vs is None else {"ratio": vs["ratio"], "ci": vs["ci"], "verdict": vs["overall"]}
        section["models"].append(row)
    return section
