"""The report's tables and notes, shared by the Markdown page, the HTML page and the CLI's printout.

Every table is ``(title, explanation, header, rows)`` of text cells: the ranking (overall score, IQM IAE with its
95% bootstrap CI and failure share per task), scores per task, transient and tracking IAE, and the privileged
entrants apart. The footnote says which suite, seeds, command and machine produced the numbers.
:func:`terminal_ranking` is the short form the CLI prints: rank, entrant, overall score, worst task, failure rate.
"""

from __future__ import annotations

import textwrap
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from quad_env.benchmark.scores import privileged_names

__all__ = ["footnote", "reduced_note", "tables", "terminal_ranking"]


def _g(x: float | None, digits: int = 3) -> str:
    return "—" if x is None else f"{x:.{digits}g}"


def _iae_cell(agg: Mapping[str, Any]) -> str:
    lo, hi = agg["iae_iqm_ci"]
    cell = f"{_g(agg['iae_iqm'])} [{_g(lo)}, {_g(hi)}]"
    return cell + (f" ✗{agg['failure_rate']:.0%}" if agg["failure_rate"] > 0 else "")


def _failure_rate(rec: Mapping[str, Any], tasks: Sequence[str]) -> float:
    return float(np.mean([rec["tasks"][t]["aggregate"]["failure_rate"] for t in tasks]))


def tables(doc: Mapping[str, Any]) -> list[tuple[str, str, list[str], list[list[str]]]]:
    """(title, explanation, header, rows) of every table, shared by the Markdown and HTML renderers."""
    tasks = [t["name"] for t in doc["tasks"]]
    ents, scores, ref = doc["entrants"], doc["scores"], doc["reference"]
    n_ep = doc["settings"]["episodes"]

    def main_rows(names: Sequence[str], ranked: bool) -> list[list[str]]:
        rows = []
        for i, n in enumerate(names):
            rec = ents[n]
            cells = [_iae_cell(rec["tasks"][t]["aggregate"]) for t in tasks]
            row = [n, _g(scores[n]["overall"]), *cells, f"{_failure_rate(rec, tasks):.1%}"]
            rows.append([str(i + 1), *row] if ranked else row)
        return rows

    task_head = [f"{t} IQM IAE [95% CI]" for t in tasks]
    explain_main = (
        f"Overall score: geometric mean over the {len(tasks)} tasks of IQM IAE / IQM IAE of `{ref}` (lower is "
        f"better; 1 = `{ref}`). Per task: interquartile mean of the IAE of the error function (eq 70, s) over "
        f"{n_ep} episodes, [95% bootstrap CI]; ✗: share of episodes that failed (terminated), counted with e = 2 "
        "after the failure. Failure rate: over all episodes."
    )
    out = [
        (
            "Ranking",
            explain_main,
            ["rank", "entrant", "overall score", *task_head, "failure rate"],
            main_rows(doc["ranking"], ranked=True),
        ),
        (
            "Scores per task",
            f"IQM IAE relative to `{ref}` (lower is better).",
            ["entrant", "overall", *tasks],
            [[n, _g(scores[n]["overall"]), *(_g(scores[n]["tasks"][t]) for t in tasks)] for n in doc["ranking"]],
        ),
        (
            "Transient and tracking",
            f"IQM of the IAE over the first {_g(doc['settings']['transient'])} s (transient) / over the rest of the "
            "episode (tracking), s.",
            ["entrant", *tasks],
            [
                [
                    n,
                    *(
                        f"{_g(ents[n]['tasks'][t]['aggregate']['iae_transient_iqm'])} / "
                        f"{_g(ents[n]['tasks'][t]['aggregate']['iae_tracking_iqm'])}"
                        for t in tasks
                    ),
                ]
                for n in [*doc["ranking"], *privileged_names(doc)]
            ],
        ),
    ]
    privileged = privileged_names(doc)
    if privileged:
        out.append(
            (
                "Privileged entrants (not ranked)",
                "These observe the plant's true inertia (privileged=True); scored like the others, never ranked.",
                ["entrant", "overall score", *task_head, "failure rate"],
                main_rows(privileged, ranked=False),
            )
        )
    return out


def footnote(doc: Mapping[str, Any]) -> list[str]:
    s, st, run = doc["suite"], doc["settings"], doc["runs"][-1]
    per_task = ", ".join(f"{t['name']}: {t['seed']}" for t in doc["tasks"])
    seeds = (
        f"task k (0-based in suite order) resets with seed {st['heldout_seed']} + {st['seed_stride']} k, env i "
        f"with that + i ({per_task})"
    )
    m = doc["machine"]
    lines = [
        f"Suite `{s['name']}` version {s['version']} (task digest {s['digest']}, file {s['file']}).",
        f"{st['episodes']} episodes of {st['episode_steps']} steps per task; seeds: {seeds}.",
        f"Command: `{run['command']}`; wall time of this run {run['wall_time_s']:.1f} s "
        f"(finished {run['finished']}); entrants evaluated in this run: {', '.join(run['evaluated']) or 'none'}.",
        f"Machine: {m.get('platform')}, {m.get('cpu_count')} CPUs, load average {m.get('load_average')}, "
        f"Python {m.get('python')}, numpy {m.get('numpy')}, quad-env {m.get('quad-env')}.",
    ]
    if st["reduced"]:
        lines.insert(0, reduced_note(doc))
    return lines


def reduced_note(doc: Mapping[str, Any]) -> str:
    st = doc["settings"]
    return (
        f"Reduced run (tasks: {', '.join(st['tasks'])}; {st['episodes']} episodes per task): not the full "
        "leaderboard, and never merged with it."
    )


def _shorten(text: str, width: int) -> str:
    """``text`` in at most ``width`` characters, its middle elided (names differ at the end: ``run-steps512``)."""
    if len(text) <= width:
        return text
    head = width // 2
    return text[:head] + "…" + text[len(text) - (width - 1 - head) :]


def _worst_task(doc: Mapping[str, Any], name: str) -> str:
    if name == doc["reference"]:
        return "(the reference)"
    per = {t: v for t, v in doc["scores"][name]["tasks"].items() if v is not None}
    if not per:
        return "—"
    worst = max(per, key=per.__getitem__)
    return f"{worst} {_g(per[worst])}"


def terminal_ranking(doc: Mapping[str, Any], width: int = 100) -> list[str]:
    """The ranking in lines of at most ``width`` characters: rank, entrant, overall score (with its 95% CI where
    the scores have one, ``overall_ci``), the worst task (highest score) and the failure rate over all episodes;
    privileged entrants after the ranked ones, marked ``p``. The per-task tables are in the Markdown and HTML
    pages."""
    tasks = [t["name"] for t in doc["tasks"]]
    scores, ents = doc["scores"], doc["entrants"]
    privileged = privileged_names(doc)
    with_ci = any(scores[n].get("overall_ci") for n in scores)
    header = ["rank", "entrant", "score", *(["95% CI"] if with_ci else []), "worst task (score)", "failures"]
    right = {0, 2, len(header) - 1}  # rank, score, failures
    rows = []
    for rank, n in [*((str(i + 1), n) for i, n in enumerate(doc["ranking"])), *(("p", n) for n in privileged)]:
        ci = scores[n].get("overall_ci")
        ci_cell = [f"[{_g(ci[0])}, {_g(ci[1])}]" if ci else "—"] if with_ci else []
        failures = f"{_failure_rate(ents[n], tasks):.1%}"
        rows.append([rank, n, _g(scores[n]["overall"]), *ci_cell, _worst_task(doc, n), failures])
    widths = [max([len(h), *(len(r[i]) for r in rows)]) for i, h in enumerate(header)]
    over = sum(widths) + 2 * (len(widths) - 1) - width
    for col, least in ((1, 16), (len(header) - 2, 20)):  # shorten the entrant names first, then the worst task
        cut = max(0, min(over, widths[col] - least))
        widths[col] -= cut
        over -= cut

    def line(cells: Sequence[str]) -> str:
        fitted = [(_shorten(c, w), w) for c, w in zip(cells, widths, strict=True)]
        return "  ".join(c.rjust(w) if i in right else c.ljust(w) for i, (c, w) in enumerate(fitted)).rstrip()

    ref = doc["reference"]
    over = f"{len(tasks)} task" + ("s" if len(tasks) != 1 else "")
    intro = f"Ranking (score: IQM IAE relative to {ref}, geometric mean over {over}; lower is better)"
    notes = [intro]
    if doc["settings"]["reduced"]:
        notes.append(reduced_note(doc))
    out = [wrapped for note in notes for wrapped in textwrap.wrap(note, width)] + [line(r) for r in [header, *rows]]
    if privileged:
        out += textwrap.wrap("p: privileged (observes the true inertia), not ranked.", width)
    return out
