"""``python -m train.report [RESULTS_JSON] [--out FILE]``: the trained agents of a leaderboard results file next to
the classical controllers, as Markdown.

Trained agents are the entrants evaluated with ``--model RUN_DIR``; their runs are grouped into configs by name
(``<config>-seed<S>``, the default run-directory name). The report has

* per config: the overall score of every seed, their mean and the best seed;
* per phase (whole episode, transient, tracking) and task: the IQM IAE [95% bootstrap CI] of the reference
  controller, the tuned classical controllers (entrants named ``*_tuned``, best overall score first), the adaptive
  baseline, every privileged entrant and the best seed of every config;
* the target of the residual-RL claim, per config (best seed): on how many perturbed tasks (every task but
  ``nominal``) it beats the best tuned classical controller -- the upper end of its CI lies below that
  controller's IQM -- and its nominal IQM relative to that controller's (the target asks for at most 1.1).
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

__all__ = ["report", "main"]

PHASES = {"whole": "iae_iqm", "transient": "iae_transient_iqm", "tracking": "iae_tracking_iqm"}
NOMINAL = "nominal"
NOMINAL_TOLERANCE = 1.1


def _config_of(name: str) -> tuple[str, str]:
    """``("<config>", "<seed>")`` of a run name ``<config>-seed<S>`` (the name itself and ``""`` otherwise)."""
    match = re.fullmatch(r"(.+)-seed(\d+)", name)
    return (match[1], match[2]) if match else (name, "")


def _cell(agg: Mapping[str, Any], key: str) -> str:
    lo, hi = agg[f"{key}_ci"]
    return f"{agg[key]:.3g} [{lo:.3g}, {hi:.3g}]"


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
    best_tuned = min(tuned, key=overall.__getitem__) if tuned else None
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
    if best_tuned is not None:
        perturbed = [t for t in tasks if t != NOMINAL]
        header = [
            "config",
            f"perturbed tasks won (CI below its IQM), of {len(perturbed)}",
            "nominal IQM ratio",
            f"target met (all won, nominal <= {NOMINAL_TOLERANCE})",
        ]
        rows = []
        for config, name in best.items():
            won = [t for t in perturbed if agg(name, t)["iae_iqm_ci"][1] < agg(best_tuned, t)["iae_iqm"]]
            ratio = agg(name, NOMINAL)["iae_iqm"] / agg(best_tuned, NOMINAL)["iae_iqm"] if NOMINAL in tasks else None
            met = len(won) == len(perturbed) and ratio is not None and ratio <= NOMINAL_TOLERANCE
            won_text = f"{len(won)}: {', '.join(won)}" if won else "0"
            rows.append([config, won_text, "-" if ratio is None else f"{ratio:.3g}", "yes" if met else "no"])
        title = f"## Target: the best seed against `{best_tuned}` (best tuned classical controller)"
        lines += ["", title, "", *markdown_table(header, rows)]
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
