"""How much of the oracle's headroom is there to know: the oracle chosen on one half of each episode and scored on
the other.

The clairvoyant oracle (:mod:`quad_env.benchmark.oracle`) keeps, per episode, the setting of its family with the
lowest IAE, knowing it afterwards. Part of what it wins is the episode's own properties (its payload, noise level,
rotor lag, latency, biases: drawn once per episode), which a controller could come to know by flying; part is luck,
the setting that happened to suit this episode's noise and events. The split oracle tells the two apart: per episode
it chooses the setting with the lowest IAE over the **first half** of the episode and is scored by that setting's
IAE over the **second half**, against the clairvoyant choice on the second half, a base entrant and the suite's
reference, all on the second halves of the same held-out episodes::

    python -m quad_env.benchmark.split_oracle --suite v3 --base pd_observer_tuned --episodes 16

Scores are the leaderboard's (:func:`second_half_score`): ``exp(mean over tasks of the IQM over episodes of
log(IAE / IAE of the reference)))``, here of the second-half IAEs. The **known share** is
``log(split / base) / log(clairvoyant / base)``: the part of the oracle's margin over the base that survives
choosing without seeing the scored half (1: all of it is the episodes' properties; 0 or less: all of it is luck).
On a task with in-episode events (:data:`quad_env.events.EVENTS`: a gust, a rotor fault, a payload change, a
slosh's start) the halves differ in kind: a setting chosen before a fault is scored after it, so the known share
there measures the event, not the episode. The table's last rows are the overall scores of every task and of the
tasks without events; the latter is the estimate of what a controller that identifies the episode could win (an
estimate, not a bound). ``--from FILE`` prints the table of data written before by ``--out``.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from quad_env.benchmark.entrants import effective_kwargs
from quad_env.benchmark.oracle import fly
from quad_env.benchmark.schema import DEFAULT_SUITE, LeaderboardError, Suite, load_suite
from quad_env.events import EVENTS
from quad_env.files import write_atomic
from quad_env.tasks import get_task

__all__ = ["compute", "known_share", "main", "second_half_score", "split_choice", "table"]


def halves(e: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The IAE ``(N,)`` of the first ``T // 2`` control steps and of the rest, of the error function ``e (T, N)``."""
    mid = e.shape[0] // 2
    return np.sum(e[:mid], axis=0) * dt, np.sum(e[mid:], axis=0) * dt


def split_choice(first: np.ndarray, second: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per episode, for the half IAEs ``(S settings, N episodes)``: ``(the second-half IAE of the setting with the
    lowest first-half IAE, the lowest second-half IAE)`` (ties: the earlier setting)."""
    chosen = np.argmin(first, axis=0)
    return second[chosen, np.arange(second.shape[1])], np.min(second, axis=0)


def second_half_score(iae: Mapping[str, np.ndarray], reference: Mapping[str, np.ndarray]) -> float:
    """The leaderboard's score of per-task IAEs against the reference's: ``exp(mean over tasks of the IQM of
    log(iae / reference))``."""
    logs = [stats.trim_mean(np.log(iae[t] / reference[t]), 0.25) for t in reference]
    return float(np.exp(np.mean(logs)))


def known_share(split: float, clairvoyant: float, base: float) -> float | None:
    """``log(split / base) / log(clairvoyant / base)``: the share of the clairvoyant oracle's margin over the base
    that the split oracle keeps (None where the clairvoyant oracle does not beat the base)."""
    margin = np.log(clairvoyant / base)
    return float(np.log(split / base) / margin) if margin < 0 else None


def _entrant(suite: Suite, name: str) -> tuple[str, dict[str, Any]]:
    entrant = suite.entrant(name)
    kwargs = effective_kwargs(entrant, suite.directory)
    if kwargs is None:
        raise LeaderboardError(f"entrant {name!r}: its kwargs_file {entrant.kwargs_file} does not exist")
    return entrant.policy, kwargs


def compute(
    suite: Suite, base: str, episodes: int, progress: Callable[[int, int], None] | None = None
) -> dict[str, Any]:
    """The split oracle of ``suite``'s oracle family on the first ``episodes`` held-out episodes of every task,
    with ``base`` (an entrant's name) and the reference: ``{"tasks": {task: {"split", "clairvoyant", "base",
    "reference"}: second-half IAEs per episode}, "scores": {...: second_half_score}, "known_share",
    "settings"}``. ``progress(done, total)`` after each setting."""
    if suite.oracle is None:
        raise LeaderboardError(f"suite {suite.path}: has no oracle section")
    settings = suite.oracle.combinations()
    fixed = {"base": _entrant(suite, base), "reference": _entrant(suite, suite.reference)}
    halves_of: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {t.name: [] for t in suite.tasks}
    named: dict[str, dict[str, np.ndarray]] = {k: {} for k in fixed}
    for task in suite.tasks:
        for key, (policy, kwargs) in fixed.items():
            _, e, dt = fly(suite, task, policy, kwargs, episodes)
            named[key][task.name] = halves(e, dt)[1]
    for k, kwargs in enumerate(settings):
        for task in suite.tasks:
            _, e, dt = fly(suite, task, suite.oracle.policy, kwargs, episodes)
            halves_of[task.name].append(halves(e, dt))
        if progress is not None:
            progress(k + 1, len(settings))
    split, clairvoyant = {}, {}
    for name, pairs in halves_of.items():
        first, second = (np.stack(h) for h in zip(*pairs, strict=True))
        split[name], clairvoyant[name] = split_choice(first, second)
    ref = named["reference"]
    scores = {
        "split": second_half_score(split, ref),
        "clairvoyant": second_half_score(clairvoyant, ref),
        "base": second_half_score(named["base"], ref),
    }
    per_task = {
        t.name: {
            "events": [ev.name for ev in EVENTS if ev.on(get_task(t.task))],
            "split": split[t.name].tolist(),
            "clairvoyant": clairvoyant[t.name].tolist(),
            "base": named["base"][t.name].tolist(),
            "reference": ref[t.name].tolist(),
        }
        for t in suite.tasks
    }
    return {
        "suite": {"name": suite.name, "version": suite.version, "digest": suite.digest()},
        "base": base,
        "episodes": episodes,
        "settings": len(settings),
        "scores": scores,
        "known_share": known_share(scores["split"], scores["clairvoyant"], scores["base"]),
        "tasks": per_task,
    }


def _row(label: str, data: Mapping[str, Any], tasks: Sequence[str]) -> list[str]:
    """A table row: the clairvoyant and split oracles' second-half scores over ``tasks`` relative to the base's,
    and the known share."""
    res = {name: {k: np.asarray(v) for k, v in data["tasks"][name].items() if k != "events"} for name in tasks}
    ref = {name: res[name]["reference"] for name in tasks}
    s = {k: second_half_score({name: res[name][k] for name in tasks}, ref) for k in ("split", "clairvoyant", "base")}
    share = known_share(s["split"], s["clairvoyant"], s["base"])
    return [label, ", ".join(data["tasks"][tasks[0]]["events"]) if len(tasks) == 1 else "",
            f"{s['clairvoyant'] / s['base']:.3f}", f"{s['split'] / s['base']:.3f}",
            "—" if share is None else f"{share:.0%}"]  # fmt: skip


def table(data: Mapping[str, Any]) -> str:
    """The Markdown table of :func:`compute`'s data: per task, over every task and over the tasks without events."""
    from quad_env.benchmark.markdown import markdown_table

    names = list(data["tasks"])
    quiet = [name for name in names if not data["tasks"][name]["events"]]
    rows = [_row(name, data, [name]) for name in names] + [_row("**overall**", data, names)]
    if quiet:
        rows.append(_row(f"**without events** ({', '.join(quiet)})", data, quiet))
    header = ["entrant", "events", f"clairvoyant / {data['base']}", f"split / {data['base']}", "known share"]
    return "\n".join(markdown_table(header, rows)).replace("| entrant |", "| task |", 1)


def main(argv: Sequence[str] | None = None) -> int:
    """The CLI: prints the table (second halves, ratios to the base) and writes the data with ``--out``; 2 for
    usage errors."""
    p = argparse.ArgumentParser(prog="python -m quad_env.benchmark.split_oracle", description=__doc__.split("\n")[0])
    p.add_argument("--suite", default=str(DEFAULT_SUITE), help="suite file or packaged name (default: %(default)s)")
    p.add_argument("--base", help="the entrant the oracles are compared with (needed unless --from)")
    p.add_argument("--episodes", type=int, default=None, help="held-out episodes per task (default: the suite's)")
    p.add_argument("--out", type=Path, default=None, help="also write the data (JSON) here")
    p.add_argument("--from", dest="source", type=Path, default=None, help="print the table of data written by --out")
    args = p.parse_args(argv)
    if args.source is not None:
        try:
            print(table(json.loads(args.source.read_text(encoding="utf-8"))))
        except (OSError, ValueError, KeyError) as err:
            p.exit(2, f"{p.prog}: error: {args.source}: not split-oracle data ({err})\n")
        return 0
    if args.base is None:
        p.exit(2, f"{p.prog}: error: --base is needed (the entrant the oracles are compared with)\n")
    try:
        suite = load_suite(args.suite)
        episodes = suite.episodes if args.episodes is None else args.episodes
        if not 4 <= episodes <= suite.episodes:
            raise LeaderboardError(f"--episodes must lie in [4, {suite.episodes}] (the suite's), got {episodes}")
        _entrant(suite, args.base)
    except LeaderboardError as err:
        p.exit(2, f"{p.prog}: error: {err}\n")
    total = suite.oracle.settings if suite.oracle is not None else 0
    print(f"split oracle of suite {suite.name!r} v{suite.version}: {total} settings x {len(suite.tasks)} tasks x "
          f"{episodes} episodes, against {args.base}", flush=True)  # fmt: skip

    def progress(done: int, total: int) -> None:
        if done % 10 == 0 or done == total:
            print(f"  [{done}/{total}] settings", flush=True)

    data = compute(suite, args.base, episodes, progress)
    if args.out is not None:
        write_atomic(args.out, json.dumps(data, indent=1) + "\n")
    print(table(data))
    return 0


if __name__ == "__main__":
    sys.exit(main())
