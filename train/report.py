"""``python -m train.report [RESULTS_JSON] [--out FILE]``: the trained agents of a leaderboard results file next to
the classical controllers, as Markdown.

Trained agents are the entrants evaluated with ``--model RUN_DIR``; their runs are grouped into configs by name
(``<config>-seed<S>``, the default run-directory name). The report has

* per config: the overall score of every seed, their mean and the best seed;
* per phase (whole episode, transient, tracking) and task: the IQM IAE [95% bootstrap CI] of the reference
  controller, the tuned classical controllers (entrants named ``*_tuned``, best overall score first), the adaptive
  baseline, every privileged entrant and the best seed of every config;
* per trained run (every seed), the learning target against the best classical entrant (the ranked entrant, not a
  model, with the lowest overall score): the paired overall ratio with its 95% CI and the tasks won and lost
  (``wins`` of the results), the worst task's score ratio, the share of the oracle's headroom (with an oracle row)
  and the mean action rate (``action_rate``: mean ``|a(t) - a(t-1)|`` per axis and step, over every episode)
  against that entrant's; the target is met with a ratio of at most :data:`TARGET_RATIO`, its CI below 1, and no
  task's score ratio above :data:`TASK_TOLERANCE`.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from quad_env.benchmark.markdown import markdown_table
from quad_env.files import write_atomic

__all__ = ["TARGET_RATIO", "TASK_TOLERANCE", "report", "main"]

PHASES = {"whole": "iae_iqm", "transient": "iae_transient_iqm", "tracking": "iae_tracking_iqm"}
TARGET_RATIO = 0.90
"""The learning target: a paired overall ratio to the best classical entrant of at most this."""

TASK_TOLERANCE = 1.02
"""... and no task's score ratio to that entrant above this (no task lost by more than 2%)."""


def _config_of(name: str) -> tuple[str, str]:
    """``("<config>", "<seed>")`` of a run name ``<config>-seed<S>`` (the name itself and ``""`` otherwise)."""
    match = re.fullmatch(r"(.+)-seed(\d+)", name)
    return (match[1], match[2]) if match else (name, "")


def _cell(agg: Mapping[str, Any], key: str) -> str:
    lo, hi = agg[f"{key}_ci"]
    return f"{agg[key]:.3g} [{lo:.3g}, {hi:.3g}]"


def _action_rate(entrant: Mapping[str, Any]) -> float | None:
    """The mean over tasks of an entrant's mean action rate, None where a task lacks it."""
    rates = [t["aggregate"].get("action_rate_mean") for t in entrant["tasks"].values()]
    return None if not rates or any(r is None for r in rates) else sum(rates) / len(rates)


def _target(results: Mapping[str, Any], best: str, runs: list[str]) -> list[str]:
    """The target section: every trained run against the best classical entrant ``best``."""
    scores, wins = results["scores"], results.get("wins") or {}
    base_rate = _action_rate(results["entrants"][best])
    header = ["run", "overall", f"paired ratio to `{best}` [95% CI]", "tasks won / lost", "worst task ratio",
              "headroom share", f"action rate (`{best}`: {'-' if base_rate is None else f'{base_rate:.3g}'})",
              f"target met (<= {TARGET_RATIO}, CI below 1, no task above {TASK_TOLERANCE})"]  # fmt: skip
    rows = []
    for name in runs:
        pair = (wins.get(name) or {}).get(best)
        tasks = scores[name].get("tasks") or {}
        worst = max((tasks[t] / scores[best]["tasks"][t] for t in tasks), default=None)
        share = (scores[name].get("headroom") or {}).get("overall")
        rate = _action_rate(results["entrants"][name])
        met = (pair is not None and pair["ratio"] <= TARGET_RATIO and pair["ci"][1] < 1 and worst is not None
               and worst <= TASK_TOLERANCE)  # fmt: skip
        rows.append([
            name,
            f"{scores[name]['overall']:.3g}",
            "-" if pair is None else f"{pair['ratio']:.4f} [{pair['ci'][0]:.4f}, {pair['ci'][1]:.4f}]",
            "-" if pair is None else f"{pair['tasks_won']} / {pair['tasks_lost']}",
            "-" if worst is None else f"{worst:.3f}",
            "-" if share is None else f"{share:.0%}",
            "-" if rate is None else f"{rate:.3g}",
            "yes" if met else "no",
        ])  # fmt: skip
    return [f"## Target: every run against `{best}` (the best classical entrant)", "", *markdown_table(header, rows)]


def report(results: Mapping[str, Any]) -> str:
    """The Markdown report of a leaderboard ``results.json`` (see the module docstring)."""
    entrants, scores, tasks = results["entrants"], results["scores"], results["settings"]["tasks"]
    overall = {name: scores[name]["overall"] for name in scores}
    trained: dict[str, list[tuple[str, str]]] = {}
    for name, entrant in entrants.items():
        if entrant.get("model") and name in overall:
            config, seed = _config_of(name)
            trained.setdefault(config, []).append((seed, name))
    if not trained:
        raise ValueError("the results hold no trained agents (entrants evaluated with --model)")
    classical = [n for n, e in entrants.items() if not e.get("model") and not e.get("privileged") and n in overall]
    tuned = [n for n in classical if n.endswith("_tuned")]
    best = {c: min((n for _, n in runs), key=overall.__getitem__) for c, runs in sorted(trained.items())}
    shown = [
        results["reference"],
        *sorted(tuned, key=overall.__getitem__),
        "adaptive" if "adaptive" in classical else None,
    ]
    shown += [n for n, e in entrants.items() if e.get("privileged") and n in overall] + list(best.values())
    shown = list(dict.fromkeys(n for n in shown if n))

    def agg(name: str, task: str) -> Mapping[str, Any]:
        return entrants[name]["tasks"][task]["aggregate"]

    rows = []
    for config, runs in sorted(trained.items()):
        seeds = ", ".join(f"{seed or name}: {overall[name]:.3g}" for seed, name in sorted(runs))
        mean = sum(overall[n] for _, n in runs) / len(runs)
        rows.append([config, seeds, f"{mean:.3g}", f"{best[config]} ({overall[best[config]]:.3g})"])
    header = ["config", "seeds: overall score", "mean", "best seed"]
    lines = ["## Trained agents by config", "", *markdown_table(header, rows)]
    header = ["task", *(f"`{n}`" for n in shown)]
    for phase, key in PHASES.items():
        rows = [[task, *(_cell(agg(n, task), key) for n in shown)] for task in tasks]
        lines += ["", f"## IQM IAE [95% CI], {phase}", "", *markdown_table(header, rows)]
    if classical:
        best_classical = min(classical, key=overall.__getitem__)
        runs = [n for _, seeds in sorted(trained.items()) for _, n in sorted(seeds)]
        lines += ["", *_target(results, best_classical, runs)]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m train.report", description=__doc__.split("\n")[0])
    parser.add_argument("results", nargs="?", default="results/leaderboard/results.json", help="leaderboard results")
    parser.add_argument("--out", help="also write the report to this file (atomically)")
    args = parser.parse_args(argv)
    try:
        results = json.loads(Path(args.results).read_text())
        text = report(results)
    except (OSError, ValueError, KeyError) as err:
        parser.exit(2, f"python -m train.report: error: {args.results}: {type(err).__name__}: {err}\n")
    sys.stdout.write(text)
    if args.out:
        write_atomic(args.out, text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
