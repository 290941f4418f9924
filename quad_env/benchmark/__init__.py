"""The benchmark: evaluate controllers and trained policies on the held-out, versioned task suite.

``python -m quad_env.leaderboard`` is its command line (:mod:`quad_env.benchmark.cli`). The modules, one job each:

- :mod:`~quad_env.benchmark.schema`: the suite file's pydantic models (:class:`Suite`, :class:`TaskSpec`,
  :class:`Entrant`), :func:`load_suite`, the seed rules; the packaged suites (:data:`DEFAULT_SUITE`);
- :mod:`~quad_env.benchmark.entrants`: ``"module:attr"`` names (:func:`resolve`), trained models of run
  directories (:func:`model_entrant`), kwargs with their ``kwargs_file`` (:func:`effective_kwargs`), building
  policies (:func:`prepare`);
- :mod:`~quad_env.benchmark.pairs`: one entrant on one task (:func:`evaluate_pair`, :func:`task_env`), and one
  policy on several tasks in lockstep (:func:`evaluate_together`, for a training run's validation); the leaf that
  the runner, the backends and the objective import;
- :mod:`~quad_env.benchmark.runner`: the leaderboard's run of every entrant x task pair (:func:`evaluate`) into a
  results document;
- :mod:`~quad_env.benchmark.backends`: where the pairs run: in this process, in order (:class:`LocalBackend`, the
  default), or as Ray tasks in parallel (:class:`RayBackend`, the ``scale`` extra); :func:`make_backend`,
  :func:`evaluate_pairs`;
- :mod:`~quad_env.benchmark.store`: results.json in an output directory (:func:`read_results`,
  :func:`check_mergeable`, :func:`write_outputs`): merging documents
  (:func:`merge_documents`, :func:`combine`), a run's results committed under the directory's lock
  (:func:`commit`, :func:`locked`), several results files merged into one (:func:`merge_files`);
- :mod:`~quad_env.benchmark.scores`: scores relative to the reference entrant and the ranking
  (:func:`compute_scores`);
- :mod:`~quad_env.benchmark.objective`: the same scores on other seeds below the held-out range, for tuning and
  validation (:class:`SuiteObjective`);
- :mod:`~quad_env.benchmark.tables`, :mod:`~quad_env.benchmark.markdown`, :mod:`~quad_env.benchmark.html`: the
  report (tables, leaderboard.md, leaderboard.html with plots, the ranking in short for the terminal:
  :func:`terminal_ranking`);
- :mod:`~quad_env.benchmark.cli`: argparse and :func:`main`.

Entrants are named by strings and imported only when the CLI runs, so ``quad_env`` never imports ``baselines``
or ``train``; ``baselines.tune`` and the trainer's validation use :class:`SuiteObjective` to score gains and agents
exactly as the leaderboard does.
"""

from quad_env.benchmark.backends import (
    BACKENDS,
    RAY_MISSING,
    Backend,
    Batch,
    LocalBackend,
    Outcome,
    RayBackend,
    add_backend_options,
    check_backend_options,
    evaluate_pairs,
    make_backend,
)
from quad_env.benchmark.cli import DEFAULT_OUT, main
from quad_env.benchmark.entrants import Prepared, effective_kwargs, model_entrant, prepare, resolve
from quad_env.benchmark.html import render_html
from quad_env.benchmark.markdown import render_markdown
from quad_env.benchmark.objective import SuiteObjective
from quad_env.benchmark.pairs import evaluate_pair, evaluate_rebuilt, evaluate_together, task_env
from quad_env.benchmark.runner import (
    COLD_CACHE_NOTE,
    RESULTS_FILE,
    RESULTS_FORMAT,
    EvaluationInterrupted,
    check_mergeable,
    cold_cache_note,
    evaluate,
    machine_info,
    read_results,
    results_header,
    run_settings,
    write_outputs,
)
from quad_env.benchmark.schema import (
    DEFAULT_SUITE,
    HELDOUT_MIN,
    SEED_STRIDE,
    SUITES,
    Entrant,
    LeaderboardError,
    ModelEntrant,
    PolicyEntrant,
    Suite,
    TaskSpec,
    check_seeds,
    load_suite,
    parse_suite,
    split_target,
    unknown_names,
)
from quad_env.benchmark.scores import compute_scores
from quad_env.benchmark.store import LOCK_FILE, ResultsLocked, combine, commit, locked, merge_documents, merge_files
from quad_env.benchmark.tables import terminal_ranking

__all__ = [
    "BACKENDS",
    "COLD_CACHE_NOTE",
    "DEFAULT_OUT",
    "DEFAULT_SUITE",
    "HELDOUT_MIN",
    "LOCK_FILE",
    "RAY_MISSING",
    "RESULTS_FILE",
    "RESULTS_FORMAT",
    "SEED_STRIDE",
    "SUITES",
    "Backend",
    "Batch",
    "Entrant",
    "EvaluationInterrupted",
    "LeaderboardError",
    "LocalBackend",
    "ModelEntrant",
    "Outcome",
    "PolicyEntrant",
    "Prepared",
    "RayBackend",
    "ResultsLocked",
    "Suite",
    "SuiteObjective",
    "TaskSpec",
    "add_backend_options",
    "check_backend_options",
    "check_mergeable",
    "check_seeds",
    "cold_cache_note",
    "combine",
    "commit",
    "compute_scores",
    "effective_kwargs",
    "evaluate",
    "evaluate_pair",
    "evaluate_pairs",
    "evaluate_together",
    "task_env",
    "evaluate_rebuilt",
    "load_suite",
    "locked",
    "machine_info",
    "main",
    "make_backend",
    "merge_documents",
    "merge_files",
    "model_entrant",
    "parse_suite",
    "prepare",
    "read_results",
    "render_html",
    "render_markdown",
    "resolve",
    "results_header",
    "run_settings",
    "split_target",
    "terminal_ranking",
    "unknown_names",
    "write_outputs",
]
