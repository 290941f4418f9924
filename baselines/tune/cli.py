"""``python -m baselines.tune``: the command line (options in :mod:`baselines.tune`). It checks the options, the
suite and the seeds before anything is evaluated, evaluates the reference once, tunes each controller in turn and
writes its file, then prints the summary.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import textwrap
import time
from collections.abc import Sequence
from pathlib import Path

from baselines.tune.errors import TuneError
from baselines.tune.gains import CONTROLLERS
from baselines.tune.objective import DEFAULT_EPISODES, DEFAULT_STEPS, TUNING_SEEDS, TuningObjective
from baselines.tune.output import metadata, write_tuned
from baselines.tune.tuning import DEFAULT_BUDGET, TuneResult, tune
from quad_env.benchmark import (
    DEFAULT_SUITE,
    SEED_STRIDE,
    LeaderboardError,
    Suite,
    TaskSpec,
    add_backend_options,
    check_backend_options,
    cold_cache_note,
    load_suite,
    make_backend,
    unknown_names,
)
from quad_env.files import check_writable_dir

DEFAULT_OUT = Path("results") / "tuned"
"""Relative to the working directory, like the leaderboard's ``results/leaderboard`` (see "Adopting tuned gains")."""


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m baselines.tune",
        description="Tune controller gains (Nelder-Mead in log space from the published gains, fixed evaluation "
        "budget) against the leaderboard's objective on the tuning seeds; write <out>/<controller>.yaml.",
    )
    p.add_argument("--suite", type=Path, default=DEFAULT_SUITE, help="suite file (default: %(default)s)")
    p.add_argument(
        "--controller",
        nargs="+",
        action="extend",
        default=[],
        choices=list(CONTROLLERS),
        metavar="NAME",
        help=f"controllers to tune, one after the other: {', '.join(CONTROLLERS)} (default: those the suite has)",
    )
    p.add_argument("--tasks", nargs="+", action="extend", default=[], metavar="NAME", help="default: every task")
    p.add_argument(
        "--episodes", type=_positive_int, default=DEFAULT_EPISODES, metavar="N", help="per task (default: %(default)s)"
    )
    p.add_argument(
        "--steps", type=_positive_int, default=DEFAULT_STEPS, metavar="N", help="per episode (default: %(default)s)"
    )
    p.add_argument(
        "--budget",
        type=_positive_int,
        default=DEFAULT_BUDGET,
        metavar="EVALS",
        help="objective evaluations per controller, the start included (default: %(default)s)",
    )
    p.add_argument(
        "--seed-offset",
        type=int,
        default=0,
        metavar="S",
        help=f"task k uses seeds S + {SEED_STRIDE} k + i, all within {TUNING_SEEDS.start}-{TUNING_SEEDS.stop - 1:,} "
        "(default: %(default)s)",
    )
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output directory (default: %(default)s)")
    add_backend_options(p, "each evaluation's task batches")
    return p


def _write(path: Path, result: TuneResult, suite: Suite, command: str) -> bool:
    """Write one controller's file; on failure print the tuned kwargs (so the search is not lost) and False."""
    try:
        write_tuned(path, result.kwargs, metadata(result, suite, command))
    except OSError as err:
        print(
            f"error: cannot write {path}: {err}; the tuned kwargs of {result.controller!r} were {result.kwargs}",
            file=sys.stderr,
            flush=True,
        )
        return False
    print(f"wrote {path}", flush=True)
    return True


def main(argv: Sequence[str] | None = None) -> int:
    """The CLI (see :mod:`baselines.tune`). 0 on success, 1 if a controller could not be tuned or written, 2 on
    usage errors (one line, before any evaluation), 130 after Ctrl-C (the controllers tuned before it are written)."""
    t0 = time.perf_counter()
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    check_backend_options(parser, args)
    command = shlex.join(["python", "-m", "baselines.tune", *argv])
    try:
        check_writable_dir(args.out)
    except OSError as err:
        parser.exit(2, f"{parser.prog}: error: --out {err}\n")
    try:
        suite = load_suite(args.suite)
        entrants = {e.name for e in suite.entrants}
        controllers = list(dict.fromkeys(args.controller)) or [
            name for name, spec in CONTROLLERS.items() if spec.published_entrant in entrants
        ]  # (by default, those the suite has entrants for)
        unknown = unknown_names("task", args.tasks, [t.name for t in suite.tasks], "the suite's tasks")
        if unknown:
            raise TuneError(unknown)
        tasks = [t for t in suite.tasks if not args.tasks or t.name in args.tasks]
        objective = TuningObjective(suite, tasks, args.episodes, args.steps, args.seed_offset)
        objective.backend = make_backend(args.backend, args.address)  # (after the checks: Ray takes seconds to start)
    except (TuneError, LeaderboardError) as err:
        parser.exit(2, f"{parser.prog}: error: {err}\n")
    try:
        return _tune_all(args, suite, controllers, tasks, objective, command, t0)
    finally:
        objective.backend.close()


def _tune_all(
    args: argparse.Namespace,
    suite: Suite,
    controllers: Sequence[str],
    tasks: Sequence[TaskSpec],
    objective: TuningObjective,
    command: str,
    t0: float,
) -> int:
    """:func:`main` after its checks: tune and write each controller, print the summary; returns the exit status."""
    seeds = ", ".join(f"{t}: {a}-{b}" for t, (a, b) in objective.seeds.items())
    intro = (
        f"tuning {', '.join(controllers)} on suite {suite.name!r} v{suite.version}: {len(tasks)} tasks x "
        f"{args.episodes} episodes x {args.steps} steps, budget {args.budget}; seeds (task: first-last) {seeds}"
    )
    print(*textwrap.wrap(intro, 100, subsequent_indent="  "), sep="\n", flush=True)
    if objective.backend.remote:
        print(f"backend: {objective.backend}", flush=True)
    failed, summary = [], []
    try:
        note = cold_cache_note()
        if note:
            print(note, file=sys.stderr, flush=True)
        t_ref = time.perf_counter()
        objective.reference_results()
        print(f"reference {suite.reference!r} evaluated once on these seeds ({time.perf_counter() - t_ref:.1f} s)")
        for name in controllers:
            try:
                result = tune(name, objective, args.budget, log=lambda s: print(s, flush=True))
            except (TuneError, LeaderboardError) as err:
                print(f"error: controller {name!r} not tuned: {err}", file=sys.stderr, flush=True)
                failed.append(name)
                continue
            summary.append(result)
            if not _write(args.out / f"{name}.yaml", result, suite, command):
                failed.append(name)
    except KeyboardInterrupt:
        done = [r.controller for r in summary if r.controller not in failed]
        print(f"\ninterrupted; written before it: {', '.join(done) or 'none'}", file=sys.stderr)
        return 130
    print("\nsummary (objective on the tuning seeds; lower is better, 1 = the reference):")
    print(f"  {'controller':15s} {'published':>9s} {'tuned':>7s}  {'tuned gains (published)':44s} {'evals':>5s}  time")
    for r in summary:
        gains = ", ".join(f"{n}={v:.4g} ({r.gains_published[n]:.4g})" for n, v in r.gains_tuned.items())
        print(
            f"  {r.controller:15s} {r.objective_published:9.4f} {r.objective_tuned:7.4f}  {gains:44s} "
            f"{r.search.nfev:5d}  {r.wall_time_s:.0f} s"
        )
    if failed:
        print(f"not tuned or not written: {', '.join(failed)}", file=sys.stderr)
    print(f"wall time: {time.perf_counter() - t0:.1f} s")
    return 1 if failed else 0
