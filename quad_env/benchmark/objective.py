"""The leaderboard's score on any seeds below the held-out range: :class:`SuiteObjective`.

What the leaderboard computes for an entrant (:func:`~quad_env.benchmark.evaluate_pair` per task: the suite's env,
rollout, ``episode_metrics`` with the suite's transient; then :func:`~quad_env.benchmark.compute_scores` against the
suite's reference entrant on the same episodes), run on other seeds, fewer episodes or shorter episodes. Tuning
gains (``baselines.tune``, on the tuning seeds) and validating a trained agent (on the validation seeds) need exactly
this number without touching the held-out seeds, so it lives here once instead of being re-implemented by each.

Seeds follow the leaderboard's rule with ``seed_offset`` in place of the suite's ``heldout_seed``: task ``k``
(0-based position in the suite file) is reset with ``seed_offset + SEED_STRIDE k``, env ``i`` of its batch gets
that plus ``i`` (:attr:`SuiteObjective.seeds`). Every seed must be ``>= 0`` and below
:data:`~quad_env.seeds.HELDOUT_MIN` (the held-out seeds are the leaderboard's only), and inside
``allowed_seeds`` when given (the project's ranges: tuning 0-99,999, training 100,000-899,999, validation
900,000-999,999).

A run's task batches are independent: with a ``backend`` (:mod:`~quad_env.benchmark.backends`, e.g. Ray) they run
in parallel, and the results are those of the default (in this process, one task after the other) bit for bit. The
reference entrant is evaluated once, on the first call that needs it, and kept. Scores are ratios to it (lower
is better, the reference scores exactly 1): per task ``exp(IQM over the episodes of log(IAE / IAE of the
reference))``, overall their geometric mean.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any, ClassVar

from quad_env.benchmark.backends import Backend, LocalBackend, evaluate_pairs
from quad_env.benchmark.entrants import Prepared, effective_kwargs, prepare
from quad_env.benchmark.pairs import evaluate_pair, evaluate_together
from quad_env.benchmark.schema import SEED_STRIDE, Entrant, LeaderboardError, Suite, TaskSpec
from quad_env.benchmark.scores import compute_scores
from quad_env.seeds import seed_problem

__all__ = ["SuiteObjective"]

Results = Mapping[str, Any]
"""``{task name: evaluate_pair result}`` of one entrant, as :meth:`SuiteObjective.run` returns it."""


def _positive_int(value: Any) -> bool:
    return not isinstance(value, bool) and isinstance(value, int) and value >= 1


class SuiteObjective:
    """The leaderboard's scores of entrants on chosen seeds (see the module docstring).

    :param suite: the loaded suite (:func:`~quad_env.benchmark.load_suite`).
    :param tasks: tasks of the suite to run (default all); each keeps its index in the suite, hence its seeds.
    :param episodes: episodes per task, one vector-env batch, in ``[1, SEED_STRIDE]``.
    :param steps: control steps per episode (default the suite's ``episode_steps``); the episodes must be longer
        than the suite's transient.
    :param seed_offset: task ``k`` is reset with ``seed_offset + SEED_STRIDE k``.
    :param allowed_seeds: when given, every seed must lie in it (e.g. ``range(900_000, 1_000_000)``).
    :param backend: where :meth:`run` evaluates the task batches (default: :class:`LocalBackend`, in this process,
        in order; the attribute :attr:`backend` may be set later). The caller closes it.

    Raises :attr:`Error` (:data:`~quad_env.benchmark.LeaderboardError`, a ValueError) on a bad argument or a seed
    outside ``allowed_seeds``, negative, or in the held-out range (``>= HELDOUT_MIN``).
    """

    Error: ClassVar[type[Exception]] = LeaderboardError
    """The exception class of every problem this raises (subclasses may use their own)."""

    def __init__(
        self,
        suite: Suite,
        tasks: Sequence[TaskSpec] | None = None,
        *,
        episodes: int,
        steps: int | None = None,
        seed_offset: int,
        allowed_seeds: range | None = None,
        backend: Backend | None = None,
    ):
        tasks = list(suite.tasks if tasks is None else tasks)
        steps = suite.episode_steps if steps is None else steps
        self.seeds: dict[str, list[int]] = self._seeds(tasks, episodes, seed_offset, allowed_seeds)
        """``{task: [first, last]}``: the env seeds of each task (inclusive); the first is its ``reset`` seed."""
        if not _positive_int(steps):
            raise self.Error(f"steps must be a positive integer, got {steps!r}")
        for t in tasks:
            dt = t.control_dt
            if not steps * dt > suite.transient:
                raise self.Error(
                    f"steps must give episodes longer than the suite's transient ({suite.transient:g} s): task "
                    f"{t.name!r} has control_dt {dt:g} s, so steps > {math.floor(suite.transient / dt)}"
                )
        self.suite, self.tasks, self.episodes, self.steps = suite, tasks, episodes, steps
        self.seed_offset, self.allowed_seeds = seed_offset, allowed_seeds
        # evaluate_pair resets task k with suite.task_seed(task) = heldout_seed + SEED_STRIDE k and runs
        # suite.episode_steps steps: a copy of the suite with the offset in that field gives these seeds.
        self._run_suite = suite.model_copy(update={"heldout_seed": seed_offset, "episode_steps": steps})
        self._reference: dict[str, Any] | None = None
        self.backend: Backend = LocalBackend() if backend is None else backend
        """Where :meth:`run` evaluates the task batches."""
        self.evaluations = 0
        """Task batches run so far (the reference's included)."""

    def _seeds(
        self, tasks: Sequence[TaskSpec], episodes: Any, seed_offset: Any, allowed: range | None
    ) -> dict[str, list[int]]:
        """The :attr:`seeds` of a run, checked (the class docstring); subclasses may check more."""
        if not _positive_int(episodes) or episodes > SEED_STRIDE:
            raise self.Error(f"episodes must be an integer in [1, {SEED_STRIDE}], got {episodes!r}")
        if isinstance(seed_offset, bool) or not isinstance(seed_offset, int):
            raise self.Error(f"seed_offset must be an integer, got {seed_offset!r}")
        if allowed is not None and (not isinstance(allowed, range) or allowed.step != 1 or not allowed):
            raise self.Error(f"allowed_seeds must be a non-empty range of step 1, got {allowed!r}")
        if not tasks:
            raise self.Error("no tasks to run")
        seeds = {}
        for t in tasks:
            first = seed_offset + SEED_STRIDE * t.index
            last = first + episodes - 1
            problem = seed_problem(first, episodes, "open")
            if problem is not None:
                raise self.Error(f"task {t.name!r}: {problem}; choose another seed_offset")
            if allowed is not None and (first not in allowed or last not in allowed):
                raise self.Error(
                    f"task {t.name!r} would use seeds {first}-{last}: outside the allowed seeds "
                    f"{allowed.start:,}-{allowed.stop - 1:,}; choose another seed_offset"
                )
            seeds[t.name] = [first, last]
        return seeds

    @property
    def reference(self) -> Entrant:
        """The suite's reference entrant (its scores are 1)."""
        return self.suite.entrant(self.suite.reference)

    def _evaluate(self, task: TaskSpec, prepared: Prepared) -> dict[str, Any]:
        """One task batch (the leaderboard's :func:`~quad_env.benchmark.evaluate_pair` on the objective's seeds)."""
        return evaluate_pair(self._run_suite, task, prepared, self.episodes)

    def _run(self, prepared: Prepared, backend: Backend) -> dict[str, Any]:
        """Every task of ``prepared`` on ``backend``: :meth:`_evaluate` in this process; a remote backend rebuilds
        the policy in its workers (:func:`~quad_env.benchmark.backends.evaluate_pairs`). The first error raised is
        raised here (the other batches are cancelled)."""
        pairs = [(self._run_suite, t, prepared, self.episodes) for t in self.tasks]
        results: list[Any] = [None] * len(pairs)
        with evaluate_pairs(backend, pairs, lambda _s, task, p, _n: self._evaluate(task, p)) as batch:
            for outcome in batch:
                if outcome.error is not None:
                    raise outcome.error
                results[outcome.index] = outcome.result
                self.evaluations += 1
        out = {}
        for t, result in zip(self.tasks, results, strict=True):
            if result["seed"] != self.seeds[t.name][0]:  # (the suite copy fixes it; never differs)
                raise AssertionError(f"task {t.name!r} ran with seed {result['seed']}, not {self.seeds[t.name][0]}")
            out[t.name] = result
        return out

    def run_prepared(self, prepared: Prepared) -> dict[str, Any]:
        """``{task: evaluate_pair result}`` of any prepared entrant on every task: ``prepared.make(env)`` builds its
        policy for each task's vector env (``prepared.entrant.privileged`` selects the privileged observation).
        Always in this process, one task after the other: ``make`` may be anything (a model being trained)."""
        return self._run(prepared, LocalBackend())

    def run_together(self, make: Callable[[list[Any]], Any], privileged: bool = False) -> dict[str, Any]:
        """``{task: evaluate_pair result}`` of one policy over every task's rows at once
        (:func:`~quad_env.benchmark.evaluate_together`): ``make(envs)`` builds it for the tasks' vector envs, in
        the order of :attr:`tasks` (with the privileged observation if ``privileged``). For a policy that acts on
        each row alone, :meth:`run_prepared`'s results up to round-off, in a fraction of the time: one policy call
        per step instead of one per task and step. In this process."""
        out = evaluate_together(self._run_suite, self.tasks, make, self.episodes, privileged)
        for t in self.tasks:
            if out[t.name]["seed"] != self.seeds[t.name][0]:  # (the suite copy fixes it; never differs)
                raise AssertionError(
                    f"task {t.name!r} ran with seed {out[t.name]['seed']}, not {self.seeds[t.name][0]}"
                )
        self.evaluations += len(self.tasks)
        return out

    def run(self, policy: str, kwargs: Mapping[str, Any], name: str = "candidate") -> dict[str, Any]:
        """``{task: evaluate_pair result}`` of the entrant ``policy`` (``"module:attr"``, as in a suite file) built
        with these kwargs, on :attr:`backend` (the policy is resolved here first, so a bad name fails here)."""
        prepared = prepare(Entrant(name=name, policy=policy, kwargs=dict(kwargs)), dict(kwargs))
        return self._run(prepared, self.backend)

    def reference_results(self) -> dict[str, Any]:
        """The reference entrant's results on these seeds (run on the first call, then kept)."""
        if self._reference is None:
            ref = self.reference
            kwargs = effective_kwargs(ref, self.suite.directory)
            assert kwargs is not None  # the suite's reference has no kwargs_file (Suite validates it)
            self._reference = self.run(ref.policy, kwargs, ref.name)
        return self._reference

    def document(self, named: Mapping[str, Results]) -> dict[str, Any]:
        """The part of a leaderboard results document that :func:`~quad_env.benchmark.compute_scores` reads: these
        tasks, the reference (its results included) and the named entrants' results."""
        ref = self.suite.reference
        if ref in named and named[ref] is not self._reference:
            raise self.Error(f"{ref!r} is the reference entrant's name; give the results another name")
        names = set(t.name for t in self.tasks)
        for name, results in named.items():
            missing = sorted(names - set(results))
            if missing:
                raise self.Error(f"the results {name!r} lack the task(s) {', '.join(map(repr, missing))}")
        entrants = {ref: {"tasks": self.reference_results()}}
        entrants.update({name: {"tasks": dict(results)} for name, results in named.items() if name != ref})
        return {"tasks": [{"name": t.name} for t in self.tasks], "reference": ref, "entrants": entrants}

    def scores(self, named: Mapping[str, Results], intervals: bool = True) -> dict[str, Any]:
        """:func:`~quad_env.benchmark.compute_scores` of the named result sets and the reference: ``scores`` (per
        entrant: overall, transient and tracking scores, per task, with 95% CIs when ``intervals``), ``ranking``
        and ``wins`` (pairwise paired comparisons among them and the reference; None without ``intervals``)."""
        return compute_scores(self.document(named), intervals=intervals)

    def score(
        self, results: Results, others: Mapping[str, Results] | None = None, intervals: bool = False
    ) -> tuple[float, dict[str, float]]:
        """Overall and per-task scores of one entrant's results (the leaderboard's :func:`compute_scores`, scored
        among ``others`` when given; the point scores do not depend on them). Raises :attr:`Error` when a score is
        undefined (an IAE is missing or not finite)."""
        others = dict(others or {})
        name = "candidate"
        while name in others or name == self.suite.reference:
            name += "_"
        s = self.scores({**others, name: results}, intervals=intervals)["scores"][name]
        if s["overall"] is None:
            raise self.Error(
                f"the scores against the reference {self.suite.reference!r} are undefined on some task (an IAE is "
                "missing)"
            )
        return float(s["overall"]), {t: float(v) for t, v in s["tasks"].items()}

    def __call__(self, policy: str, kwargs: Mapping[str, Any]) -> tuple[float, dict[str, float]]:
        """``score(run(policy, kwargs))``."""
        return self.score(self.run(policy, kwargs))
