"""summary.md: the points (mean over seeds), the best point, the trials and the leaderboard evaluation as
Markdown; :func:`write_summary` writes it with summary.json.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from quad_env.benchmark.markdown import markdown_table
from quad_env.files import write_atomic_many


def value_text(value: Any) -> str:
    """A point's value as text: a float to 4 significant digits, anything else as JSON."""
    if isinstance(value, float):
        return f"{value:.4g}"
    return json.dumps(value)


def _score(value: float | None, ci: Sequence[float] | None = None) -> str:
    from quad_env.benchmark.tables import score_cell

    return score_cell(value, ci)


def render_markdown(summary: Mapping[str, Any]) -> str:
    """summary.md: the points (mean over seeds), the best point, the trials, the leaderboard evaluation."""
    seeds = [str(s) for s in summary["seeds"]]
    metric = summary["metric"]
    n_points = len(summary["points"])
    lines = [
        f"# Sweep {summary['sweep']}",
        "",
        f"{summary['search']} search of {n_points} point{'s' * (n_points != 1)} x {len(seeds)} seed"
        f"{'s' * (len(seeds) != 1)} ({summary['algo']}, base config {summary['config']}); metric: {metric} "
        "(the validation score of the run's evaluations, lower is better).",
        "",
        "## Points, by their mean over seeds",
        "",
    ]
    keys = summary["space"]
    header = ["rank", "point", *keys, "mean", *(f"seed {s}" for s in seeds)]
    rows = []
    for i, p in enumerate(summary["points"], 1):
        cells = [str(i), p["point"], *(value_text(p["values"].get(k)) for k in keys), _score(p["mean"])]
        rows.append(cells + [_score(p["seeds"].get(s)) for s in seeds])
    lines += [*markdown_table(header, rows), ""]
    best = summary["best"]
    if best is None:
        lines += ["No point has a score for every seed yet.", ""]
    else:
        values = ", ".join(f"{k}={value_text(v)}" for k, v in best["values"].items()) or "the base config"
        lines += [f"Best point: {best['point']} ({values}), mean {metric} {_score(best['mean'])}.", ""]
    counts = summary["counts"]
    if counts["unfinished"]:
        lines += [f"The sweep is unfinished ({_trials(counts['unfinished'])} to run): run the same command again to "
                  "continue it.", ""]  # fmt: skip
    if counts.get("unreadable"):
        skipped = [r["note"] for r in summary["trials"] if r["status"] == "unreadable"]
        lines += [f"{_trials(counts['unreadable'])} skipped: {'; '.join(skipped)}.", ""]
    if counts["error"]:
        where = Path(summary["out"]) / "tune"
        lines += [f"{_trials(counts['error'])} failed (see error.txt in {where}/<point>-seed<seed>/); the same "
                  "command again retries them.", ""]  # fmt: skip
    lines += ["## Trials", ""]
    header = ["point", "seed", "status", "steps", "best_score", "score", "base", "selected", "run directory"]
    rows = [_trial_cells(r) for r in summary["trials"]]
    lines += [*markdown_table(header, rows), ""]
    lb = summary["leaderboard"]
    if lb is not None:
        reduced = " (a reduced evaluation)" if lb["reduced"] else ""
        lines += [
            "## Leaderboard, held-out seeds",
            "",
            f"Suite {lb['suite']} version {lb['version']}, tasks {', '.join(lb['tasks'])}, {lb['episodes']} episodes "
            f"per task{reduced}; overall score with its bootstrap 95% CI (1 = the reference); vs base: the paired "
            f"ratio of IAEs to the base's with its 95% CI. Results: {lb['results']}.",
            "",
        ]
        header = ["entrant", "seed", "overall [95% CI]", "vs base [95% CI]", "selected"]
        rows = [[f"{lb['reference']['name']} (reference)", "", _score(lb["reference"]["overall"]), "", ""]]
        if lb["base"] is not None:
            base = lb["base"]
            rows.append([f"{base['name']} (base)", "", _score(base["overall"], base["overall_ci"]), "", ""])
        for m in lb["models"]:
            vs = m["vs_base"]
            mark = {-1: " ▲", 1: " ▼", 0: ""}.get(vs["verdict"], "") if vs else ""
            rows.append([m["name"], str(m["seed"]), _score(m["overall"], m["overall_ci"]),
                         (_score(vs["ratio"], vs["ci"]) + mark) if vs else "—", str(m["selected"])])  # fmt: skip
        lines += [*markdown_table(header, rows), ""]
        if lb["errors"]:
            lines += [f"Entrants that failed: {', '.join(lb['errors'])}.", ""]
    return "\n".join(lines)


def _trials(n: int) -> str:
    return f"{n} trial{'s' * (n != 1)}"


def _trial_cells(r: Mapping[str, Any]) -> list[str]:
    steps = "—" if r["steps"] is None else str(r["steps"])
    scores = [_score(r[k]) for k in ("best_score", "score", "base_score")]
    return [r["point"], str(r["seed"]), r["status"], steps, *scores, str(r["selected"] or "—"), r["run_dir"]]


def write_summary(out: Path, summary: Mapping[str, Any]) -> str:
    """Write summary.json and summary.md together, atomically; returns the Markdown."""
    text = render_markdown(summary)
    write_atomic_many(
        [(out / "summary.json", json.dumps(summary, indent=2, allow_nan=False) + "\n"), (out / "summary.md", text)]
    )
    return text
