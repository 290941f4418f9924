"""``python -m quad_env.leaderboard``: evaluate controllers and trained policies on the held-out task suite.

Usage::

    python -m quad_env.leaderboard                                   # every entrant of the suite, every task
    python -m quad_env.leaderboard --controller geometric pd_paper   # some of the suite's entrants
    python -m quad_env.leaderboard --model runs/ppo/0                # a trained model (run dir or .zip)
    python -m quad_env.leaderboard --policy mypkg.ctrl:MyController  # any class with from_env, or factory(env)
    python -m quad_env.leaderboard --tasks nominal pitch90 --episodes 8 --out /tmp/lb   # a reduced run

Options: ``--suite FILE`` (default: the packaged suite, :data:`~quad_env.benchmark.DEFAULT_SUITE`),
``--controller NAME ...``, ``--model PATH ...``, ``--policy module:callable ...``, ``--tasks NAME ...``,
``--episodes N``, ``--out DIR`` (default ``results/leaderboard``). Without ``--controller``, ``--model`` or
``--policy`` every entrant of the suite is evaluated; with any of them, only those (plus the reference entrant when
``--out`` has no result for it). An entrant whose ``kwargs_file`` does not exist is skipped with a note.

Outputs in ``--out``: ``results.json`` (everything, see :func:`~quad_env.benchmark.evaluate`), ``leaderboard.md``
and a self-contained ``leaderboard.html`` (tables and plots as inline PNGs), all written atomically. An existing
``results.json`` is merged when suite name, version, task digest and run settings agree; otherwise the CLI refuses.
Exit status 0, or 1 if an entrant raised during its rollouts (the others are still written); usage and suite
errors exit with status 2 and a message.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from quad_env.benchmark.entrants import effective_kwargs, model_entrant
from quad_env.benchmark.markdown import markdown_table
from quad_env.benchmark.runner import (
    RESULTS_FILE,
    check_mergeable,
    evaluate,
    read_results,
    results_header,
    run_settings,
    write_outputs,
)
from quad_env.benchmark.schema import (
    DEFAULT_SUITE,
    SEED_STRIDE,
    Entrant,
    LeaderboardError,
    PolicyEntrant,
    Suite,
    TaskSpec,
    load_suite,
)
from quad_env.benchmark.tables import tables
from quad_env.schema import validate

__all__ = ["DEFAULT_OUT", "main"]

DEFAULT_OUT = Path("results") / "leaderboard"


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m quad_env.leaderboard",
        description="Evaluate controllers and trained models on the held-out benchmark suite; write results.json, "
        "leaderboard.md and leaderboard.html.",
    )
    p.add_argument("--suite", type=Path, default=DEFAULT_SUITE, help="suite file (default: %(default)s)")
    names = {"nargs": "+", "action": "extend", "default": []}  # a list of names; the option may repeat
    p.add_argument(
        "--controller",
        **names,
        metavar="NAME",
        help="evaluate these entrants of the suite (default: all, unless --model/--policy is given)",
    )
    p.add_argument(
        "--model",
        **names,
        metavar="RUN_DIR_OR_ZIP",
        help="a trained model: a run directory (or a .zip in one) with policy.json naming its loader",
    )
    p.add_argument(
        "--policy",
        **names,
        metavar="MODULE:CALLABLE",
        help="an ad-hoc entrant: a class with from_env(env) or a factory callable(env) -> policy",
    )
    p.add_argument(
        "--tasks", **names, metavar="NAME", help="only these tasks (a reduced run, never merged with the full one)"
    )
    p.add_argument(
        "--episodes",
        type=int,
        default=None,
        metavar="N",
        help="episodes per task (default: the suite's; a different N is a reduced run)",
    )
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output directory (default: %(default)s)")
    return p


def _select(
    parser: argparse.ArgumentParser, suite: Suite, args: argparse.Namespace
) -> tuple[list[Entrant], list[TaskSpec]]:
    by_name = {e.name: e for e in suite.entrants}
    unknown = [n for n in args.controller if n not in by_name]
    if unknown:
        parser.error(f"unknown controller {', '.join(map(repr, unknown))}; the suite's entrants: {', '.join(by_name)}")
    if args.controller or args.model or args.policy:
        entrants = [by_name[n] for n in dict.fromkeys(args.controller)]
    else:
        entrants = list(suite.entrants)
    suite_names = set(by_name)
    for target in dict.fromkeys(args.policy):
        entrants.append(validate(PolicyEntrant, {"name": target, "policy": target}, f"--policy {target}"))
    for path in args.model:
        entrants.append(model_entrant(path))
    clash = [e.name for e in entrants if e.source != "suite" and e.name in suite_names]
    if clash:
        parser.error(
            f"--policy/--model entrant name(s) {', '.join(clash)} clash with the suite's entrants; give the model "
            'another "name" in its policy.json'
        )
    names = [e.name for e in entrants]
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        parser.error(
            f"entrant name(s) given twice: {', '.join(dupes)} (a model's name comes from policy.json's \"name\" or "
            "its directory)"
        )
    task_names = [t.name for t in suite.tasks]
    unknown = [n for n in args.tasks if n not in task_names]
    if unknown:
        parser.error(f"unknown task {', '.join(map(repr, unknown))}; the suite's tasks: {', '.join(task_names)}")
    tasks = [t for t in suite.tasks if not args.tasks or t.name in args.tasks]  # suite order keeps the seeds
    return entrants, tasks


def main(argv: Sequence[str] | None = None) -> int:
    """The CLI (see the module docstring). Returns 0, or 1 if an entrant raised during its rollouts (the others
    are still written); usage and suite errors exit with status 2 and a message."""
    t0 = time.perf_counter()
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = _parser()
    args = parser.parse_args(argv)
    command = shlex.join(["python", "-m", "quad_env.leaderboard", *argv])
    try:
        suite = load_suite(args.suite)
        if args.episodes is not None and not 1 <= args.episodes <= SEED_STRIDE:
            parser.error(f"--episodes must lie in [1, {SEED_STRIDE}], got {args.episodes}")
        entrants, tasks = _select(parser, suite, args)
        episodes = suite.episodes if args.episodes is None else args.episodes
        header = results_header(suite, run_settings(suite, tasks, episodes), tasks)
        existing = read_results(args.out)
        if existing is not None:
            check_mergeable(existing, header, args.out / RESULTS_FILE)
        have = set(existing["entrants"]) if existing else set()
        runnable = [e for e in entrants if effective_kwargs(e, suite.directory) is not None]
        for e in entrants:
            if e not in runnable:
                print(f"note: skipping entrant {e.name!r}: its kwargs_file {e.kwargs_file} does not exist yet")
        if not runnable:
            parser.error("no entrant left to evaluate")
        if suite.reference not in have and all(e.name != suite.reference for e in runnable):
            print(f"note: also evaluating the reference entrant {suite.reference!r} (scores are relative to it)")
            runnable.insert(0, next(e for e in suite.entrants if e.name == suite.reference))
        doc, errors = evaluate(suite, runnable, tasks, episodes, existing, command, note=lambda _: None)
        written = write_outputs(args.out, doc)
    except LeaderboardError as err:
        parser.error(str(err))
    for title, _, header, rows in tables(doc):
        if title != "Scores per task" and title != "Transient and tracking":
            print(f"\n{title}:", *markdown_table(header, rows), sep="\n")
    print(f"\nwrote {', '.join(map(str, written))}")
    if errors:
        print(f"entrants that failed (not written): {', '.join(errors)}", file=sys.stderr)
    print(f"wall time: {time.perf_counter() - t0:.1f} s")
    return 1 if errors else 0
