"""``python -m train.sweep``: the command line (options in :mod:`train.sweep`). It loads and checks the sweep and
the leaderboard plan, runs the sweep on Ray, then writes and prints the summary and the leaderboard evaluation.

Exit status 0; 1 if a trial failed, the sweep is unfinished or the leaderboard failed; 2 for a bad sweep file or
option (nothing started); 130 after Ctrl-C, with one line saying how to continue.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from collections.abc import Mapping, Sequence
from typing import Any

from train.sweep.leaderboard import LeaderboardPlan, plan_leaderboard, run_leaderboard
from train.sweep.markdown import value_text, write_summary
from train.sweep.points import Sweep, check_state, load_sweep
from train.sweep.summary import summarize
from train.sweep.tuner import run_sweep


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m train.sweep",
        description="Sweep hyperparameters and seeds of a training config on Ray Tune (see train.sweep).",
    )
    p.add_argument("sweep", help="the sweep file (YAML)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override of every trial")
    p.add_argument("--samples", type=int, help="points of a random or optuna search (overrides the file's)")
    p.add_argument("--out", help="the sweep's directory (overrides the file's out)")
    p.add_argument("--num-cpus", type=int, help="CPUs of the local Ray instance (default: this machine's)")
    p.add_argument("--address", help="join this Ray cluster (auto, or host:6379) instead of starting one")
    p.add_argument("--leaderboard-episodes", type=int, metavar="N", help="episodes per task of the leaderboard")
    p.add_argument("--leaderboard-tasks", nargs="+", default=[], metavar="NAME", help="only these suite tasks")
    p.add_argument("--no-leaderboard", action="store_true", help="skip the leaderboard evaluation")
    p.add_argument("--dry-run", action="store_true", help="validate and list the trials; run nothing")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """The CLI (see :mod:`train.sweep`)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    try:
        if args.num_cpus is not None and args.num_cpus < 1:
            raise ValueError(f"--num-cpus must be >= 1, got {args.num_cpus}")
        if args.num_cpus is not None and args.address is not None:
            raise ValueError("--num-cpus is for a local Ray instance; a cluster (--address) has its own CPUs")
        sweep = load_sweep(args.sweep, args.set, args.samples, args.out)
        plan = None
        if not args.no_leaderboard:
            plan = plan_leaderboard(sweep, args.leaderboard_tasks, args.leaderboard_episodes)
        if args.dry_run:
            print(_trial_list(sweep))
            return 0
        check_state(sweep)
        statuses = run_sweep(sweep, args.num_cpus, args.address)
    except (ValueError, FileNotFoundError) as exc:  # (ConfigError and LeaderboardError are ValueErrors)
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return _interrupted(argv)
    try:
        return _summarize_and_evaluate(sweep, statuses, plan, argv)
    except KeyboardInterrupt:
        return _interrupted(argv)


def _interrupted(argv: Sequence[str]) -> int:
    """Ctrl-C: one line saying how to continue (the trials' checkpoints and Tune's state are kept); exit 130."""
    command = shlex.join(["python", "-m", "train.sweep", *argv])
    print(f"interrupted: {command} continues the sweep", file=sys.stderr)
    return 130


def _summarize_and_evaluate(
    sweep: Sweep, statuses: Mapping[tuple[str, int], Any], plan: LeaderboardPlan | None, argv: Sequence[str]
) -> int:
    """The summary, then (if every trial ran) the leaderboard evaluation; written and printed; the exit status."""
    summary = summarize(sweep, statuses)
    for row in summary["trials"]:
        if row["status"] == "unreadable":
            print(f"note: skipped trial {row['point']} seed {row['seed']}: {row['note']}", file=sys.stderr)
    status = 0 if summary["done"] else 1
    if plan is not None and not summary["counts"]["unfinished"] and summary["best"] is not None:
        command = shlex.join(["python", "-m", "train.sweep", *argv])
        try:
            summary["leaderboard"] = run_leaderboard(plan, summary, sweep.out / "leaderboard", command)
        except (ValueError, OSError) as exc:
            print(f"error: leaderboard evaluation: {exc}", file=sys.stderr)
            status = 1
        else:
            status = 1 if summary["leaderboard"]["errors"] else status
    print(write_summary(sweep.out, summary))
    print(f"wrote {sweep.out / 'summary.md'} and {sweep.out / 'summary.json'}")
    return status


def _trial_list(sweep: Sweep) -> str:
    spec = sweep.file
    if sweep.points is None:
        return (
            f"{sweep.name}: optuna search of {spec.samples} points x {len(sweep.seeds)} seeds over "
            f"{', '.join(spec.space)}; the points are proposed during the sweep; out {sweep.out}"
        )
    lines = [f"{sweep.name}: {len(sweep.trials())} trials ({len(sweep.points)} points x {len(sweep.seeds)} seeds)"]
    for t in sweep.trials():
        values = " ".join(f"{k}={value_text(v)}" for k, v in t.point.items())
        lines.append(f"  {t.run_dir(sweep.out)}  {values}")
    return "\n".join(lines)
