"""``python -m quad_env.leaderboard``: evaluate controllers and trained policies on the held-out task suite.

Usage::

    python -m quad_env.leaderboard                                   # every entrant of the suite, every task
    python -m quad_env.leaderboard --controller geometric pd_paper   # some of the suite's entrants
    python -m quad_env.leaderboard --model runs/ppo/0                # a trained model (run dir or .zip)
    python -m quad_env.leaderboard --policy mypkg.ctrl:MyController  # any class with from_env, or factory(env)
    python -m quad_env.leaderboard --tasks nominal pitch90 --episodes 8 --out /tmp/lb   # a reduced run
    python -m quad_env.leaderboard --backend ray                     # the pairs in parallel, a local Ray instance
    python -m quad_env.leaderboard --backend ray --address auto      # ... on a running Ray cluster
    python -m quad_env.leaderboard --merge machine_a/ machine_b/results.json --out results/leaderboard

Options: ``--suite FILE`` (default: the packaged suite, :data:`~quad_env.benchmark.DEFAULT_SUITE`),
``--controller NAME ...``, ``--model PATH ...``, ``--policy module:callable ...``, ``--tasks NAME ...``,
``--episodes N``, ``--out DIR`` (default ``results/leaderboard``), ``--replace``, ``--trust-pickle`` (``--model``'s
files may be unpickled, or a C export compiled: only for files from someone you trust), ``--merge PATH ...``,
``--backend {local,ray}`` and ``--address ADDR``. Without ``--controller``, ``--model`` or ``--policy`` every
entrant of the suite is evaluated; with any of them, only those (plus the reference entrant when ``--out`` has no
result for it). An entrant whose ``kwargs_file`` does not exist is skipped with a note.

``--backend ray`` runs every (entrant, task) pair as a Ray task of 1 CPU (:mod:`~quad_env.benchmark.backends`) on a
local Ray instance with this machine's CPUs, or on the cluster at ``--address`` (``auto``, ``host:6379``,
``ray://host:10001``; only with ``--backend ray``); it needs the ``scale`` extra (``pip install -e ".[scale]" -c
constraints.txt``). The results are those of the default ``--backend local`` (in this process, one pair after the
other) apart from timing fields; the workers must import the entrants' modules and see the model files.

Outputs in ``--out``: ``results.json`` (everything, see :func:`~quad_env.benchmark.evaluate`), ``leaderboard.md``
and a self-contained ``leaderboard.html`` (tables and plots as inline PNGs), all written atomically; the terminal
gets the ranking in short (:func:`~quad_env.benchmark.tables.terminal_ranking`). An existing ``results.json`` is
merged when suite name, version, task digest and run settings agree; otherwise the CLI refuses. Re-evaluating an
entrant replaces its row; a row of another origin under the same name (another model, or a suite entrant where a
model is now) is replaced only with ``--replace``.

Runs into one ``--out`` at the same time are safe: a run merges its results into ``--out`` under a file lock
(``.results.json.lock`` there, :func:`~quad_env.benchmark.store.commit`), re-reading the results.json that is there
*then*, so entrants another run wrote meanwhile are kept (an entrant both evaluated: the later commit wins; a row of
another origin that appeared meanwhile: refused without ``--replace``, the run's results saved to a temporary file
named in the error, as when ``--out`` cannot be written).

``--merge PATH ...`` evaluates nothing: it combines the results.json files given (each a file or a directory with
one, e.g. from other machines) and ``--out``'s own, if any, and writes the outputs into ``--out`` under the same lock
(:func:`~quad_env.benchmark.store.merge_files`). Every file must merge with the others (same results format, suite
name, version, task digest, run settings: the error names the file and what differs); an entrant in several files
keeps its record that finished last (with a note); records of one name but different origins are refused unless
``--replace`` (then too, the record that finished last is kept). Runs keep where they came from (``merged_from``),
the scores are recomputed, and the reference entrant must be among the entrants. It cannot be combined with
``--controller``, ``--model``, ``--policy``, ``--tasks`` or ``--episodes`` (and does not read ``--suite``: the files
name their suite). Merging the same file again adds nothing.

Everything that can be checked is checked before the first rollout: the suite, the names, that ``--out`` is a
writable directory, the merge, every entrant's policy. Ctrl-C keeps the entrants finished so far (written, status
130); if ``--out`` cannot be written after all (or its lock stays held, or its results no longer merge), the run's
results go to a temporary file, named in the error with the ``--merge`` command that adds them. Exit status 0, or 1
if an entrant raised during its rollouts (the others are still written) or the outputs could not be written; usage,
suite, merge and output-directory errors exit with status 2 and a one-line message.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

from quad_env.benchmark.backends import add_backend_options, check_backend_options, make_backend
from quad_env.benchmark.entrants import effective_kwargs, model_entrant
from quad_env.benchmark.runner import (
    HTML_FILE,
    MARKDOWN_FILE,
    RESULTS_FILE,
    EvaluationInterrupted,
    check_mergeable,
    cold_cache_note,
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
    ModelEntrant,
    PolicyEntrant,
    Suite,
    TaskSpec,
    load_suite,
    unknown_names,
)
from quad_env.benchmark.store import check_replacements, commit, merge_files
from quad_env.benchmark.tables import terminal_ranking
from quad_env.files import check_writable_dir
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
    p.add_argument(
        "--replace",
        action="store_true",
        help="replace a row of --out's results that has an entrant's name but another origin (another model); "
        "with --merge: keep the record that finished last",
    )
    p.add_argument(
        "--trust-pickle",
        action="store_true",
        help="let --model's loader run code the files hold: unpickle a run's files (an older run's .pkl, a model zip "
        "whose pickled parts its config cannot rebuild) or compile a C export; only for files from someone you trust",
    )
    p.add_argument(
        "--merge",
        nargs="+",
        default=None,
        type=Path,
        metavar="PATH",
        help="evaluate nothing: merge these results.json files (or directories with one) and --out's into --out",
    )
    add_backend_options(p, "the (entrant, task) pairs")
    return p


def _select(suite: Suite, args: argparse.Namespace) -> tuple[list[Entrant], list[TaskSpec]]:
    by_name = {e.name: e for e in suite.entrants}
    unknown = unknown_names("controller", args.controller, list(by_name), "the suite's entrants")
    if unknown:
        raise LeaderboardError(unknown)
    if args.controller or args.model or args.policy:
        entrants = [by_name[n] for n in dict.fromkeys(args.controller)]
    else:
        entrants = list(suite.entrants)
    suite_names = set(by_name)
    for target in dict.fromkeys(args.policy):
        entrants.append(validate(PolicyEntrant, {"name": target, "policy": target}, f"--policy {target}"))
    for path in args.model:
        entrants.append(model_entrant(path, trust_pickle=args.trust_pickle))
    clash = [e.name for e in entrants if e.source != "suite" and e.name in suite_names]
    if clash:
        raise LeaderboardError(
            f"--policy/--model entrant name(s) {', '.join(clash)} clash with the suite's entrants; give the model "
            'another "name" in its policy.json'
        )
    names = [e.name for e in entrants]
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise LeaderboardError(
            f"entrant name(s) given twice: {', '.join(dupes)} (a model's name comes from policy.json's \"name\" or "
            "its directory)"
        )
    unknown = unknown_names("task", args.tasks, [t.name for t in suite.tasks], "the suite's tasks")
    if unknown:
        raise LeaderboardError(unknown)
    tasks = [t for t in suite.tasks if not args.tasks or t.name in args.tasks]  # suite order keeps the seeds
    return entrants, tasks


def _check_replacements(entrants: Sequence[Entrant], existing: dict | None, path: Path, replace: bool) -> None:
    """Refuse (unless ``replace``) to put an entrant into the row of an existing one of another origin (the early
    check; :func:`~quad_env.benchmark.store.commit` checks again against the results there when the run ends)."""
    records = {
        e.name: {"source": e.source, "policy": e.policy, "model": e.model if isinstance(e, ModelEntrant) else None}
        for e in entrants
    }
    check_replacements(existing["entrants"] if existing else {}, records, path, replace)


def _note(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def _write(out: Path, run_doc: dict, replace: bool) -> dict:
    """Merge this run's own document into --out's results and write the outputs, under --out's lock
    (:func:`~quad_env.benchmark.store.commit` with :func:`write_outputs`); returns the merged document. If that fails
    (--out not writable, its lock held too long, its results no longer mergeable or holding a row of another origin
    by now), this run's results go to a temporary file, named in the error: nothing evaluated is lost."""
    try:
        return commit(out, run_doc, replace=replace, note=_note, write=write_outputs)
    except (OSError, LeaderboardError) as err:
        fd, spare = tempfile.mkstemp(prefix="leaderboard-results-", suffix=".json")
        with open(fd, "w", encoding="utf-8") as f:
            json.dump(run_doc, f, indent=1, allow_nan=False)
        raise OSError(
            f"this run's results were not written into --out {out}: {err}; the results are saved in {spare} (add "
            f"them with: python -m quad_env.leaderboard --merge {spare} --out {out})"
        ) from None


def _summary(out: Path, doc: dict) -> None:
    print("", *terminal_ranking(doc), sep="\n")
    print(f"\nwrote {out}: {RESULTS_FILE}, {MARKDOWN_FILE} (per-task tables), {HTML_FILE} (tables and plots)")


def _merge(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    """``--merge``: combine the given results files and --out's into --out
    (:func:`~quad_env.benchmark.store.merge_files`), print the ranking. Returns 0, or 1 if the outputs could not be
    written; exits with status 2 on a usage, merge or output-directory error."""
    given = [f"--{o}" for o in ("controller", "model", "policy", "tasks") if getattr(args, o)]
    if args.episodes is not None:
        given.append("--episodes")
    if given:
        parser.error(f"--merge evaluates nothing: it cannot be combined with {', '.join(given)}")
    try:
        check_writable_dir(args.out)
    except OSError as err:
        parser.exit(2, f"{parser.prog}: error: --out {err}\n")
    try:
        doc = merge_files(args.merge, args.out, replace=args.replace, note=print, write=write_outputs)
    except LeaderboardError as err:
        parser.exit(2, f"{parser.prog}: error: {err}\n")
    except OSError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    _summary(args.out, doc)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """The CLI (see the module docstring). Returns 0, or 1 if an entrant raised during its rollouts (the others
    are still written) or the outputs could not be written, 130 after Ctrl-C; usage, suite and output-directory
    errors exit with status 2 and a one-line message."""
    t0 = time.perf_counter()
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = _parser()
    args = parser.parse_args(argv)
    check_backend_options(parser, args)
    command = shlex.join(["python", "-m", "quad_env.leaderboard", *argv])
    if args.trust_pickle and not args.model:
        parser.error("--trust-pickle applies to --model only (the files of the run directories given)")
    if args.merge is not None:
        return _merge(parser, args)
    try:
        check_writable_dir(args.out)
    except OSError as err:
        parser.exit(2, f"{parser.prog}: error: --out {err}\n")
    try:
        suite = load_suite(args.suite)
        if args.episodes is not None and not 1 <= args.episodes <= SEED_STRIDE:
            raise LeaderboardError(f"--episodes must lie in [1, {SEED_STRIDE}], got {args.episodes}")
        entrants, tasks = _select(suite, args)
        episodes = suite.episodes if args.episodes is None else args.episodes
        header = results_header(suite, run_settings(suite, tasks, episodes), tasks)
        existing = read_results(args.out)
        if existing is not None:
            check_mergeable(existing, header, args.out / RESULTS_FILE)
        _check_replacements(entrants, existing, args.out / RESULTS_FILE, args.replace)
        have = set(existing["entrants"]) if existing else set()
        runnable = [e for e in entrants if effective_kwargs(e, suite.directory) is not None]
        for e in entrants:
            if e not in runnable:
                print(f"note: skipping entrant {e.name!r}: its kwargs_file {e.kwargs_file} does not exist yet")
        if not runnable:
            raise LeaderboardError("no entrant left to evaluate")
        if suite.reference not in have and all(e.name != suite.reference for e in runnable):
            print(f"note: also evaluating the reference entrant {suite.reference!r} (scores are relative to it)")
            runnable.insert(0, suite.entrant(suite.reference))
        note = cold_cache_note()
        if note:
            print(note, file=sys.stderr, flush=True)
        backend = make_backend(args.backend, args.address)
        try:
            if backend.remote:
                print(f"backend: {backend}", file=sys.stderr, flush=True)
            doc, errors = evaluate(
                suite, runnable, tasks, episodes, None, command, note=lambda _: None, backend=backend
            )
        finally:
            backend.close()
    except LeaderboardError as err:
        parser.exit(2, f"{parser.prog}: error: {err}\n")
    except EvaluationInterrupted as stop:
        finished = stop.doc["runs"][-1]["evaluated"]
        if not finished:
            print("interrupted before an entrant finished: nothing written", file=sys.stderr)
            return 130
        try:
            doc = _write(args.out, stop.doc, args.replace)
        except OSError as err:
            print(f"error: {err}", file=sys.stderr)
            return 130
        _summary(args.out, doc)
        print(f"interrupted: kept the entrants finished before it ({', '.join(finished)})", file=sys.stderr)
        return 130
    try:
        doc = _write(args.out, doc, args.replace)
    except OSError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    _summary(args.out, doc)
    if errors:
        print(f"entrants that failed (not written): {', '.join(errors)}", file=sys.stderr)
    print(f"wall time: {time.perf_counter() - t0:.1f} s")
    return 1 if errors else 0
