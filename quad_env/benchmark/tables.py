"""The report's tables and notes, shared by the Markdown page, the HTML page and the CLI's printout.

Every table is ``(title, explanation, header, rows)`` of text cells: the ranking (overall, transient and tracking
scores with their 95% CIs, failure rate), the pairwise wins, the scores per task, the IQM IAE per task (with its 95%
bootstrap CI and failure share), the transient and tracking IQM IAEs, and the privileged entrants apart. A score is
shown as ``0.842 [0.80, 0.88]`` (3 significant digits, the CI's bounds 2). The footnote says which suite, seeds,
command and machine produced the numbers. :func:`terminal_ranking` is the short form the CLI prints: rank, entrant,
the three headline scores, failure rate.
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from quad_env.benchmark.paired import RESAMPLES
from quad_env.benchmark.scores import HEADLINES, SEED, privileged_names

__all__ = ["WIN_MARKS", "footnote", "reduced_note", "score_cell", "tables", "terminal_ranking"]

WIN_MARKS = {-1: "▲", 1: "▼", 0: "·"}
"""The mark of a verdict in the pairwise-wins table: the row's entrant beats (▲), loses to (▼) the column's, or
neither (·, the CI contains 1)."""


def _g(x: float | None, digits: int = 3) -> str:
    return "—" if x is None else f"{x:.{digits}g}"


def _fixed(x: float, digits: int) -> str:
    """``x`` with ``digits`` significant digits, trailing zeros kept (``0.80``, ``1.00``, ``12.3``, ``1234``), from
    10^4 up and below 10^-3 with a short exponent (``5.66e5``, ``1.2e-4``)."""
    if x == 0 or not math.isfinite(x):
        return f"{x:g}"
    exponent = math.floor(math.log10(abs(x)))
    if abs(round(x, digits - 1 - exponent)) >= 10.0 ** (exponent + 1):  # 0.9996 rounds to 1.0: one decade up
        exponent += 1
    if not -4 < exponent < 4:
        mantissa, power = f"{x:.{digits - 1}e}".split("e")
        return f"{mantissa}e{int(power)}"
    return f"{x:.{max(0, digits - 1 - exponent)}f}"


def score_cell(value: float | None, ci: Sequence[float] | None = None) -> str:
    """A ratio and its CI as text, ``0.842 [0.80, 0.88]`` (``—``: no ratio; no brackets without a CI). A CI that
    excludes 1 gets as many more digits (up to 2) as keep it visibly apart from 1: ``0.99981 [0.9997, 0.9999]``,
    not ``1.00 [1.0, 1.0]``."""
    if value is None:
        return "—"
    if not ci:
        return _fixed(value, 3)
    low, high = ci
    more = 0
    while more < 2 and (
        (high < 1.0 and float(_fixed(high, 2 + more)) >= 1.0) or (low > 1.0 and float(_fixed(low, 2 + more)) <= 1.0)
    ):
        more += 1
    return f"{_fixed(value, 3 + more)} [{_fixed(low, 2 + more)}, {_fixed(high, 2 + more)}]"


def _share_cell(share: float | None) -> str:
    """A headroom share as a percentage, ``42%`` (``—``: none)."""
    return "—" if share is None else f"{round(100 * share)}%"  # (an int: no "-0%")


def _iae_cell(agg: Mapping[str, Any] | None) -> str:
    if agg is None:
        return "—"
    lo, hi = agg["iae_iqm_ci"]
    cell = f"{_g(agg['iae_iqm'])} [{_g(lo)}, {_g(hi)}]"
    return cell + (f" ✗{agg['failure_rate']:.0%}" if agg["failure_rate"] > 0 else "")


def _failure_rate(rec: Mapping[str, Any], tasks: Sequence[str]) -> str:
    """The share of the entrant's episodes that failed, over the tasks it has, as text."""
    rates = [rec["tasks"][t]["aggregate"]["failure_rate"] for t in tasks if t in rec["tasks"]]
    return f"{np.mean(rates):.1%}" if rates else "—"


def _aggregate(rec: Mapping[str, Any], task: str) -> Mapping[str, Any] | None:
    res = rec["tasks"].get(task)
    return None if res is None else res["aggregate"]


def _headline_cells(score: Mapping[str, Any]) -> list[str]:
    return [score_cell(score[h], score.get(f"{h}_ci")) for h in HEADLINES]


def _win_cell(win: Mapping[str, Any] | None) -> str:
    if win is None or win["ratio"] is None:
        return "—"
    mark = WIN_MARKS[win["overall"]] if win["overall"] is not None else ""
    digits = 3  # more where a decided ratio would read 1.00
    while digits < 5 and win["overall"] and (float(_fixed(win["ratio"], digits)) - 1.0) * win["overall"] <= 0.0:
        digits += 1
    return f"{mark} {_fixed(win['ratio'], digits)} ({win['tasks_won']}/{win['tasks_lost']})".strip()


def tables(doc: Mapping[str, Any]) -> list[tuple[str, str, list[str], list[list[str]]]]:
    """(title, explanation, header, rows) of every table, shared by the Markdown and HTML renderers."""
    tasks = [t["name"] for t in doc["tasks"]]
    ents, scores, ref = doc["entrants"], doc["scores"], doc["reference"]
    st = doc["settings"]
    n_ep, transient = st["episodes"], _g(st["transient"])
    privileged = privileged_names(doc)
    everyone = [*doc["ranking"], *privileged]
    with_ci = any(scores[n].get("overall_ci") for n in everyone)
    ci_head = " [95% CI]" if with_ci else ""

    def label(n: str) -> str:
        return f"{n} (p)" if n in privileged else n

    p_note = " (p): privileged, not ranked." if privileged else ""
    paired = (
        f"Scores are paired ratios to `{ref}` on identical episodes: every entrant runs the same seeds, so episode k "
        f"of a task is the same episode for all. Per task: exp(IQM over its {n_ep} episodes of log(IAE / IAE of "
        f"`{ref}`)), the IQM being the interquartile mean (the mean of the middle half); overall: exp(mean over the "
        f"{len(tasks)} tasks of those IQM log-ratios), the geometric mean of the task scores. Lower is better; 1 = "
        f"`{ref}`."
    )
    bootstrap = (
        f"[95% CI]: percentile bootstrap ({RESAMPLES} resamples, seed {SEED}), stratified for the overall scores: "
        "episodes resampled within each task, independently across tasks."
    )
    ranked = doc["suite"].get("ranked", True)
    unranked_note = "" if ranked else (
        f"Suite version {doc['suite']['version']} is an unranked track: its entrants are listed by overall score, "
        "not ranked. "
    )  # fmt: skip
    out = [
        (
            "Ranking" if ranked else "Scores (unranked track)",
            f"{unranked_note}{paired} Transient: the same overall score of the IAE over the transient windows (the "
            f"first {transient} s, and {transient} s after each in-episode event: gust, rotor fault, payload pick-up "
            f"or drop, start of sloshing); tracking: of the IAE over the rest of the episode. {bootstrap} Failure "
            "rate: share of all episodes that failed (terminated), counted with e = 2 after the failure.",
            ["rank", "entrant", f"overall{ci_head}", f"transient{ci_head}", f"tracking{ci_head}", "failure rate"],
            [
                [str(i + 1) if ranked else "·", n, *_headline_cells(scores[n]), _failure_rate(ents[n], tasks)]
                for i, n in enumerate(doc["ranking"])
            ],
        )
    ]
    wins = doc.get("wins")
    if wins and doc["ranking"]:
        out.append(
            (
                "Pairwise wins",
                "Row entrant a against column entrant b on the same episodes: exp(mean over the tasks of the IQM of "
                "log(IAE of a / IAE of b)), the paired overall ratio (not the quotient of their scores: the IQM is "
                "not linear). ▲: a beats b (its stratified bootstrap 95% CI lies wholly below 1); ▼: a loses (the CI "
                "lies above 1); ·: undecided (the CI contains 1). (w/l): the tasks a wins / loses by the same rule "
                f"with each task's own CI, of {len(tasks)}. The CIs are in results.json (`wins`).{p_note}",
                ["entrant", *doc["ranking"]],
                [[label(a), *("—" if a == b else _win_cell(wins[a].get(b)) for b in doc["ranking"])] for a in everyone],
            )
        )
    out += [
        (
            "Scores per task",
            f"Paired ratio to `{ref}` per task [95% CI]: exp(IQM of the per-episode log(IAE / IAE of `{ref}`)); "
            f"overall: the geometric mean over the tasks.{p_note}",
            ["entrant", f"overall{ci_head}", *tasks],
            [
                [
                    label(n),
                    score_cell(scores[n]["overall"], scores[n].get("overall_ci")),
                    *(score_cell(scores[n]["tasks"].get(t), (scores[n].get("tasks_ci") or {}).get(t)) for t in tasks),
                ]
                for n in everyone
            ],
        ),
    ]
    oracle = next((n for n in privileged if ents[n].get("oracle")), None)
    if oracle is not None:
        others = [n for n in everyone if n != oracle]
        out.append(
            (
                "Headroom captured",
                f"The share of the headroom each entrant captured: log(score) / log(score of `{oracle}`), per task "
                f"and overall, the scores being the paired ratios to `{ref}` above. `{oracle}` "
                f"({ents[oracle].get('description') or 'the suite oracle'}) is a clairvoyant choice, not a "
                f"controller: 0 is `{ref}`, 1 is `{oracle}`, a negative share is worse than `{ref}`; — where "
                f"`{oracle}` leaves no headroom (its score is not below 1).",
                ["entrant", "overall", *tasks],
                [
                    [
                        label(n),
                        _share_cell(scores[n]["headroom"]["overall"]),
                        *(_share_cell(scores[n]["headroom"]["tasks"].get(t)) for t in tasks),
                    ]
                    for n in others
                    if "headroom" in scores[n]
                ],
            )
        )
    out += [
        (
            "IQM IAE per task",
            f"Interquartile mean of the IAE of the error function (eq 70, s) over the {n_ep} episodes of each task, "
            "[95% bootstrap CI]; ✗: share of episodes that failed (terminated), counted with e = 2 after the "
            f"failure.{p_note}",
            ["entrant", *(f"{t} IQM IAE [95% CI]" for t in tasks)],
            [[label(n), *(_iae_cell(_aggregate(ents[n], t)) for t in tasks)] for n in everyone],
        ),
        (
            "Transient and tracking",
            f"IQM of the IAE over the transient windows (the first {transient} s and {transient} s after each "
            f"in-episode event) / over the rest of the episode (tracking), s.{p_note}",
            ["entrant", *tasks],
            [
                [
                    label(n),
                    *(
                        "—" if agg is None else f"{_g(agg['iae_transient_iqm'])} / {_g(agg['iae_tracking_iqm'])}"
                        for agg in (_aggregate(ents[n], t) for t in tasks)
                    ),
                ]
                for n in everyone
            ],
        ),
    ]
    if privileged:
        oracle_note = (
            f" `{oracle}` is the suite's clairvoyant oracle: {ents[oracle].get('description')}, from the suite's data "
            "(python -m quad_env.benchmark.oracle)."
            if oracle is not None
            else ""
        )
        out.append(
            (
                "Privileged entrants (not ranked)",
                "These observe the plant's true inertia and external torque (privileged=True) or, the oracle, the "
                f"outcome of every episode; scored like the others, never ranked.{oracle_note}",
                ["entrant", f"overall{ci_head}", f"transient{ci_head}", f"tracking{ci_head}", "failure rate"],
                [[n, *_headline_cells(scores[n]), _failure_rate(ents[n], tasks)] for n in privileged],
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
    """``text`` in at most ``width`` characters, elided after its first third (names differ at the end:
    ``run-steps512``, so the end keeps the other two thirds)."""
    if len(text) <= width:
        return text
    head = width // 3
    return text[:head] + "…" + text[len(text) - (width - 1 - head) :]


def terminal_ranking(doc: Mapping[str, Any], width: int = 100) -> list[str]:
    """The ranking in lines of at most ``width`` characters (entrant names shortened in the middle to fit): rank,
    entrant, the overall, transient and tracking scores with their 95% CIs (where the scores have them) and the
    failure rate over all episodes; privileged entrants after the ranked ones, marked ``p``. The per-task tables and
    the pairwise wins are in the Markdown and HTML pages."""
    tasks = [t["name"] for t in doc["tasks"]]
    scores, ents = doc["scores"], doc["entrants"]
    privileged = privileged_names(doc)
    with_ci = any(scores[n].get("overall_ci") for n in scores)
    ci_head = " [95% CI]" if with_ci else ""
    headroom = any("headroom" in scores[n] for n in scores)
    header = ["rank", "entrant", *(f"{h}{ci_head}" for h in HEADLINES), "failures", *(["headroom"] * headroom)]
    right = {0, *range(len(HEADLINES) + 2, len(header))}  # rank, failures, headroom
    rows = []
    ranked = doc["suite"].get("ranked", True)
    order = ((str(i + 1) if ranked else "·", n) for i, n in enumerate(doc["ranking"]))
    for rank, n in [*order, *(("p", n) for n in privileged)]:
        share = [_share_cell(scores[n].get("headroom", {}).get("overall"))] if headroom else []
        rows.append([rank, n, *_headline_cells(scores[n]), _failure_rate(ents[n], tasks), *share])
    widths = [max([len(h), *(len(r[i]) for r in rows)]) for i, h in enumerate(header)]
    over = sum(widths) + 2 * (len(widths) - 1) - width
    widths[1] -= max(0, min(over, widths[1] - 16))  # shorten the entrant names, to 16 characters at least

    def line(cells: Sequence[str]) -> str:
        fitted = [(_shorten(c, w), w) for c, w in zip(cells, widths, strict=True)]
        return "  ".join(c.rjust(w) if i in right else c.ljust(w) for i, (c, w) in enumerate(fitted)).rstrip()

    ref = doc["reference"]
    over = f"{len(tasks)} task" + ("s" if len(tasks) != 1 else "")
    intro = (
        f"Ranking (scores: paired per-episode IAE ratios to {ref} on the same episodes, IQM per task, geometric mean "
        f"over {over}; lower is better; transient: after the start and each in-episode event, tracking: the rest)"
    )
    if not ranked:
        intro = f"Not ranked: suite version {doc['suite']['version']} is an unranked track. " + intro.replace(
            "Ranking (", "Scores (", 1
        )
    notes = [intro]
    if doc["settings"]["reduced"]:
        notes.append(reduced_note(doc))
    out = [wrapped for note in notes for wrapped in textwrap.wrap(note, width)] + [line(r) for r in [header, *rows]]
    if privileged:
        out += textwrap.wrap("p: privileged (observes the true plant, or the oracle), not ranked.", width)
    if headroom:
        out += textwrap.wrap(
            "headroom: the share of the oracle's headroom captured overall, log(score) / log(score of the oracle).",
            width,
        )
    return out
