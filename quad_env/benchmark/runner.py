"""Running the benchmark: every entrant on every task, and the results.json that holds the outcome.

Per entrant and task: one :class:`~quad_env.vector_env.QuadSO3TrackVectorEnv` with ``num_envs = episodes``,
:func:`~quad_env.evaluation.rollout`, :func:`~quad_env.evaluation.episode_metrics` (with the suite's transient) and
:func:`~quad_env.evaluation.aggregate` (:func:`evaluate_pair`); the pairs run in this process or as Ray tasks
(:mod:`~quad_env.benchmark.backends`). An existing ``results.json`` is merged: entrants not evaluated now are kept,
re-evaluated ones replaced, provided suite name, version, task digest and run settings (episodes, steps, transient,
seeds, task subset) are the same (:func:`check_mergeable`).
"""

from __future__ import annotations

import datetime
import importlib.metadata
import math
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from quad_env.benchmark.backends import Backend, LocalBackend, evaluate_pairs
from quad_env.benchmark.entrants import Prepared, effective_kwargs, prepare
from quad_env.benchmark.pairs import evaluate_pair, task_env
from quad_env.benchmark.schema import SEED_STRIDE, Entrant, LeaderboardError, ModelEntrant, Suite, TaskSpec, check_seeds
from quad_env.benchmark.store import (
    HTML_FILE,
    MARKDOWN_FILE,
    RESULTS_FILE,
    RESULTS_FORMAT,
    check_mergeable,
    merge_documents,
    read_results,
    write_outputs,
)
from quad_env.sim.step import cache_is_warm

__all__ = [
    "COLD_CACHE_NOTE",
    "HTML_FILE",
    "MARKDOWN_FILE",
    "RESULTS_FILE",
    "RESULTS_FORMAT",
    "EvaluationInterrupted",
    "check_mergeable",
    "cold_cache_note",
    "evaluate",
    "machine_info",
    "read_results",
    "results_header",
    "run_settings",
    "write_outputs",
]

COLD_CACHE_NOTE = "compiling the simulator's kernels (first run only, about 1-2 min on 2 cores)..."
"""Printed before the first evaluation when numba's disk cache lacks the simulator's kernels."""


def cold_cache_note() -> str | None:
    """:data:`COLD_CACHE_NOTE` if numba's disk cache lacks the compiled control steps
    (:func:`quad_env.sim.step.cache_is_warm`), else None."""
    return None if cache_is_warm() else COLD_CACHE_NOTE


class EvaluationInterrupted(KeyboardInterrupt):
    """Ctrl-C during :func:`evaluate`: ``doc`` is the results document of the entrants finished before it (merged
    with ``existing``, if given, as a complete run's), ``errors`` the entrants that raised."""

    def __init__(self, doc: dict[str, Any], errors: list[str]):
        super().__init__("interrupted")
        self.doc, self.errors = doc, errors


def _now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


def machine_info() -> dict[str, Any]:
    """Where the numbers were produced: platform, CPU count, load, library versions."""
    info: dict[str, Any] = {
        "platform": platform.platform(),
        "machine": platform.machine(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
    }
    if hasattr(os, "getloadavg"):
        info["load_average"] = [round(x, 2) for x in os.getloadavg()]
    for dist in ("quad-env", "numpy", "scipy", "gymnasium", "numba"):
        try:
            info[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            pass
    return info


def _jsonable(x: Any) -> Any:
    """Plain JSON types; non-finite floats become None (results.json is strict JSON)."""
    if isinstance(x, Mapping):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, bool | np.bool_):
        return bool(x)
    if isinstance(x, int | np.integer):
        return int(x)
    if isinstance(x, float | np.floating):
        return float(x) if math.isfinite(x) else None
    return x


def run_settings(suite: Suite, tasks: Sequence[TaskSpec], episodes: int) -> dict[str, Any]:
    """What a run's numbers depend on besides the suite's tasks; results merge only with equal settings."""
    return {
        "episodes": episodes,
        "episode_steps": suite.episode_steps,
        "transient": suite.transient,
        "heldout_seed": suite.heldout_seed,
        "seed_stride": SEED_STRIDE,
        "tasks": [t.name for t in tasks],
        "reduced": episodes != suite.episodes or len(tasks) != len(suite.tasks),
    }


def _time_left(durations: Sequence[float], pairs_left: int, workers: int = 1) -> float | None:
    """Estimated seconds for the pairs left, ``workers`` at a time: the (low) median time of the finished pairs after
    the first, so compiling the kernels (in the first pair, and in the first of a task that needs the other build)
    does not count; None until two pairs are done."""
    if len(durations) < 2:
        return None
    return statistics.median_low(durations[1:]) * math.ceil(pairs_left / max(1, workers))


def _clock(seconds: float) -> str:
    if seconds < 90:
        return f"{max(seconds, 1):.0f} s"
    return f"{seconds / 60:.0f} min" if seconds < 5400 else f"{seconds / 3600:.1f} h"


class _Progress:
    """tqdm over (entrant, task) pairs when importable, else one printed line per pair. The time left is
    :func:`_time_left`'s, not tqdm's (whose rate would count the compilation). With pairs running in parallel
    (``workers > 1``, a remote backend) each finished pair says its own ``duration`` and the bar names the last one
    finished."""

    _FORMAT = "{desc}: {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} [{elapsed}{postfix}]"

    def __init__(self, total: int, workers: int = 1):
        self.total, self.done, self.workers = total, 0, workers
        self.durations: list[float] = []
        self.started = time.perf_counter()
        try:
            from tqdm import tqdm
        except ImportError:
            self.bar = None
        else:
            self.bar = tqdm(total=total, desc="leaderboard", unit="pair", dynamic_ncols=True, bar_format=self._FORMAT)

    def note(self, text: str) -> None:
        """Print to stderr without breaking the bar."""
        if self.bar is not None:
            self.bar.write(text, file=sys.stderr)
        else:
            print(text, file=sys.stderr, flush=True)

    def _left(self) -> str:
        left = _time_left(self.durations, self.total - self.done, self.workers)
        return "" if left is None else f", about {_clock(left)} left"

    def start(self, entrant: str, task: str) -> None:
        self.started = time.perf_counter()
        if self.bar is not None:
            self.bar.set_postfix_str(f"{entrant} / {task}{self._left()}")

    def step(
        self, entrant: str, task: str, result: dict[str, Any] | None, n: int = 1, duration: float | None = None
    ) -> None:
        """``n`` pairs done (the last one's ``result``, None if it raised); ``duration`` defaults to the time since
        :meth:`start`."""
        self.done += n
        if result is not None:
            self.durations.append(time.perf_counter() - self.started if duration is None else duration)
        if self.bar is not None:
            if self.done >= self.total:
                self.bar.set_postfix_str("done", refresh=False)
            elif duration is not None:
                self.bar.set_postfix_str(f"finished {entrant} / {task}{self._left()}", refresh=False)
            self.bar.update(n)
        elif result is not None:
            agg = result["aggregate"]
            print(
                f"[{self.done}/{self.total}] {entrant} / {task}: IQM IAE {agg['iae_iqm']:.4g} s, failures "
                f"{agg['failure_rate']:.0%} ({result['wall_time_s']:.1f} s{self._left()})",
                flush=True,
            )

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def results_header(suite: Suite, settings: dict[str, Any], tasks: Sequence[TaskSpec]) -> dict[str, Any]:
    """The part of results.json that says what was run: format, suite, settings, reference, tasks and seeds."""
    return {
        "format": RESULTS_FORMAT,
        "suite": {
            "name": suite.name,
            "version": suite.version,
            "ranked": suite.ranked,
            "digest": suite.digest(),
            "description": suite.description,
            "file": suite.path,
        },
        "settings": settings,
        "reference": suite.reference,
        "tasks": [
            {
                "name": t.name,
                "task": t.task,
                "env": t.env,
                "index": t.index,
                "seed": suite.task_seed(t),
                "description": t.description,
            }
            for t in tasks
        ],
    }


def _record(entrant: Entrant, kwargs: dict[str, Any], run_index: int) -> dict[str, Any]:
    """An entrant's row of results.json before its tasks are in."""
    return {
        "policy": entrant.policy,
        "kwargs": kwargs,
        "kwargs_file": entrant.kwargs_file,
        "privileged": entrant.privileged,
        "source": entrant.source,
        "model": entrant.model if isinstance(entrant, ModelEntrant) else None,
        "description": entrant.description,
        "run": run_index,
        "started": _now(),
        "tasks": {},
    }


def _run_pairs(
    suite: Suite,
    prepared: Sequence[Prepared],
    tasks: Sequence[TaskSpec],
    episodes: int,
    run_index: int,
    backend: Backend,
    progress: _Progress,
    done: dict[str, Any],
    errors: list[str],
) -> None:
    """Evaluate every (entrant, task) pair on ``backend``; put each entrant whose tasks all succeeded into ``done``
    (also when interrupted: the entrants finished so far), in the order of ``prepared`` and with its tasks in the
    order of ``tasks`` whatever order the pairs finished in. An entrant whose pair raises goes to ``errors`` (in the
    order of ``prepared``) and its outstanding pairs are cancelled.

    In this process (the local backend) the pairs run entrant after entrant, as :func:`evaluate_pair` calls (the
    policy built by ``prepared.make``); an entrant's ``started``, ``finished`` and ``wall_time_s`` span its pairs.
    On a remote backend every pair is submitted at once and rebuilds its policy in the worker
    (:func:`~quad_env.benchmark.backends.evaluate_pairs`); ``started`` is then the submission, ``wall_time_s`` the
    sum of its pairs' wall times."""
    n = len(tasks)
    records = [_record(p.entrant, p.kwargs, run_index) for p in prepared]
    began: list[float | None] = [None] * len(prepared)  # perf_counter at an entrant's first pair (in this process)
    results: list[Any] = [None] * (len(prepared) * n)
    left = [n] * len(prepared)
    complete: dict[int, dict[str, Any]] = {}
    failed: set[int] = set()

    def on_start(k: int) -> None:
        e, j = divmod(k, n)
        if began[e] is None:
            records[e]["started"] = _now()
            began[e] = time.perf_counter()
        progress.start(prepared[e].entrant.name, tasks[j].name)

    pairs = [(suite, task, p, episodes) for p in prepared for task in tasks]
    try:
        with evaluate_pairs(backend, pairs, evaluate_pair, on_start) as batch:
            for outcome in batch:
                e, j = divmod(outcome.index, n)
                name, task = prepared[e].entrant.name, tasks[j].name
                if outcome.error is not None:  # the entrant's code failed mid-run: keep the others
                    err = outcome.error
                    failed.add(e)
                    skipped = batch.cancel(range(e * n, (e + 1) * n))
                    progress.note(f"error: entrant {name!r} on task {task!r}: {type(err).__name__}: {err}")
                    progress.step(name, task, None, 1 + skipped)
                    continue
                result = results[outcome.index] = outcome.result
                left[e] -= 1
                if left[e] == 0:
                    record = records[e]
                    record["tasks"] = {t.name: results[e * n + i] for i, t in enumerate(tasks)}
                    record["finished"] = _now()
                    if began[e] is not None:
                        wall = time.perf_counter() - began[e]
                    else:
                        wall = sum(results[e * n + i]["wall_time_s"] for i in range(n))
                    record["wall_time_s"] = round(wall, 3)
                    complete[e] = record
                progress.step(name, task, result, duration=result["wall_time_s"] if backend.remote else None)
    finally:
        done.update((prepared[e].entrant.name, complete[e]) for e in sorted(complete))
        errors.extend(prepared[e].entrant.name for e in sorted(failed))


def _oracle_row(
    suite: Suite, tasks: Sequence[TaskSpec], episodes: int, note: Callable[[str], None]
) -> dict[str, Any] | None:
    """The oracle's row of the suite (:mod:`~quad_env.benchmark.oracle`), or None with a note when the suite has
    one but its data file is missing or is not this suite's."""
    if suite.oracle is None:
        return None
    from quad_env.benchmark import oracle  # (here: the oracle module imports this one)

    path = oracle.data_path(suite)
    try:
        data = oracle.load(path)
    except FileNotFoundError:
        note(f"note: no oracle row: {path} does not exist (python -m quad_env.benchmark.oracle computes it)")
        return None
    except LeaderboardError as err:
        note(f"note: no oracle row: {err}")
        return None
    problem = oracle.problem(suite, data)
    if problem is not None:
        note(f"note: no oracle row: {path}: {problem}")
        return None
    return oracle.entrant_record(suite, data, [t.name for t in tasks], episodes)


def evaluate(
    suite: Suite,
    entrants: Sequence[Entrant],
    tasks: Sequence[TaskSpec] | None = None,
    episodes: int | None = None,
    existing: Mapping[str, Any] | None = None,
    command: str = "",
    note: Callable[[str], None] = print,
    backend: Backend | None = None,
) -> tuple[dict[str, Any], list[str]]:
    """Evaluate ``entrants`` on ``tasks`` (default: all). Returns the results document and the names of entrants
    that raised; Ctrl-C raises :class:`EvaluationInterrupted` with the document of the entrants finished before it.

    Without ``existing`` the document is this run's own (one run record, the entrants evaluated now): what
    :func:`~quad_env.benchmark.store.commit` merges into an output directory under its lock, so that runs into one
    directory at the same time lose nothing. With ``existing`` (results already checked with
    :func:`check_mergeable`) it is merged into those (:func:`~quad_env.benchmark.store.merge_documents`: entrants
    not evaluated now are kept, re-evaluated ones replaced, the run appended).

    Document: ``format``, ``suite`` (name, version, digest, description, file), ``settings``, ``reference``,
    ``tasks`` (spec and seed of each), ``machine`` (of the latest run), ``runs`` (command, start, end, wall time,
    machine, evaluated entrants, per run), ``entrants`` (per name: policy, kwargs, kwargs_file, privileged,
    source, timestamps, wall time, run index, and per task: ``seed``, ``dt``, ``aggregate`` (of
    :func:`quad_env.evaluation.aggregate`), ``episodes`` (per-episode lists of every metric in
    :data:`quad_env.evaluation.METRICS`), ``mean_error`` (error function per step, mean over episodes) and
    ``wall_time_s``), ``scores``, ``ranking`` and ``wins`` (:func:`~quad_env.benchmark.compute_scores`). A run's
    record says whether it was ``interrupted``. A suite with an oracle adds its row (privileged, ``oracle: true``,
    from the suite's data file, not evaluated: :mod:`~quad_env.benchmark.oracle`) to every run.

    ``backend`` runs the pairs (:mod:`~quad_env.benchmark.backends`; default in this process, in order); every
    policy is built here once before any of them. The document does not depend on the backend apart from its
    timing fields (wall times, timestamps, machine).
    """
    tasks = list(suite.tasks if tasks is None else tasks)
    episodes = suite.episodes if episodes is None else episodes
    check_seeds(suite.heldout_seed, len(tasks), episodes)
    settings = run_settings(suite, tasks, episodes)
    doc = results_header(suite, settings, tasks)
    run_index = 0  # in this run's own document; merge_documents renumbers it where the run is appended
    started, t0 = _now(), time.perf_counter()

    prepared = []
    for entrant in entrants:
        kwargs = effective_kwargs(entrant, suite.directory)
        if kwargs is None:
            note(f"note: skipping entrant {entrant.name!r}: its kwargs_file {entrant.kwargs_file} does not exist yet")
            continue
        prepared.append(prepare(entrant, kwargs))
    # Build every policy once before any rollout, so a bad kwarg or model fails in seconds, not after an hour.
    for p in prepared:
        env = task_env(suite, tasks[0], p.entrant.privileged, 1)
        e = p.entrant
        what = f"model {e.model}" if isinstance(e, ModelEntrant) else f"entrant {e.name!r}"
        try:
            policy = p.make(env)
        except Exception as err:  # the entrant's own code
            raise LeaderboardError(f"{what}: building the policy failed: {type(err).__name__}: {err}") from None
        else:
            if not (hasattr(policy, "predict") or callable(policy)):
                raise LeaderboardError(
                    f"{what}: {e.policy} built {type(policy).__name__}, not a policy: expected a callable "
                    "policy(obs) -> actions or an object with predict(obs, state, episode_start, deterministic)"
                )
        finally:
            env.close()

    new_entrants: dict[str, Any] = {}
    errors: list[str] = []
    interrupted = False
    backend = LocalBackend() if backend is None else backend
    progress = _Progress(len(prepared) * len(tasks), backend.workers)
    try:
        _run_pairs(suite, prepared, tasks, episodes, run_index, backend, progress, new_entrants, errors)
    except KeyboardInterrupt:  # keep what is done: the entrants finished so far
        interrupted = True
    finally:
        progress.close()

    machine = machine_info()
    run = {
        "command": command,
        "started": started,
        "finished": _now(),
        "wall_time_s": round(time.perf_counter() - t0, 3),
        "machine": machine,
        "evaluated": list(new_entrants),
        "errors": errors,
        "interrupted": interrupted,
    }
    oracle = _oracle_row(suite, tasks, episodes, note) if not interrupted else None
    if oracle is not None:  # (not in the run's `evaluated`: its data comes with the suite)
        new_entrants[suite.oracle.name] = oracle
    doc.update(machine=machine, runs=[run], entrants=new_entrants)
    doc = merge_documents(existing, _jsonable(doc))
    if interrupted:
        raise EvaluationInterrupted(doc, errors)
    return doc, errors
