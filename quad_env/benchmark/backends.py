"""Where independent evaluations run: in this process, in order (:class:`LocalBackend`, the default), or as Ray
tasks in parallel (:class:`RayBackend`).

The leaderboard's (entrant, task) pairs and the tuner's task batches do not depend on each other: each builds its
own env and policy and returns plain data. A backend runs a list of calls and yields each :class:`Outcome` as it
finishes (:meth:`Backend.map`, a :class:`Batch`); the caller puts the results back in its own order, so what it
writes does not depend on the backend, only its timing fields do.

A policy's ``make`` (:class:`~quad_env.benchmark.Prepared`) is a closure that cannot be sent to another process, so
:func:`evaluate_pairs` sends what rebuilds it instead: suite, task, entrant, kwargs and episodes, all picklable; the
worker calls :func:`~quad_env.benchmark.prepare` and :func:`~quad_env.benchmark.evaluate_pair`
(:func:`~quad_env.benchmark.pairs.evaluate_rebuilt`). The in-process backend calls the caller's function on the
prepared entrant, exactly as without a backend.

Ray is imported by :class:`RayBackend` only: ``import quad_env`` and the local backend work without it.
"""

from __future__ import annotations

import os
import sys
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

from quad_env.benchmark.entrants import Prepared
from quad_env.benchmark.pairs import evaluate_rebuilt
from quad_env.benchmark.schema import LeaderboardError, Suite, TaskSpec

__all__ = [
    "BACKENDS",
    "RAY_MISSING",
    "Backend",
    "Batch",
    "LocalBackend",
    "Outcome",
    "RayBackend",
    "evaluate_pairs",
    "add_backend_options",
    "check_backend_options",
    "make_backend",
]

BACKENDS = ("local", "ray")
"""The names :func:`make_backend` (and the CLIs' ``--backend``) accept."""

RAY_MISSING = '--backend ray needs Ray: pip install -e ".[scale]" -c constraints.txt'
"""The error when Ray is not importable."""

Pair = tuple[Suite, TaskSpec, Prepared, int]
"""``(suite, task, prepared entrant, episodes)``: the arguments of :func:`~quad_env.benchmark.evaluate_pair`."""


@dataclass(frozen=True)
class Outcome:
    """The end of call ``index`` of a batch: its ``result``, or the ``error`` it raised (the original exception,
    also when it was raised in a Ray worker)."""

    index: int
    result: Any = None
    error: Exception | None = None


class Batch(ABC):
    """Calls submitted to a backend. Iterating yields an :class:`Outcome` per call as it finishes (in order on the
    local backend); a cancelled call yields none. Use it as a context manager: leaving it (also by an exception or
    Ctrl-C) cancels the calls still outstanding."""

    @abstractmethod
    def __iter__(self) -> Iterator[Outcome]: ...

    @abstractmethod
    def cancel(self, indices: Iterable[int]) -> int:
        """Do not run (or stop) these calls; returns how many of them were still outstanding."""

    @abstractmethod
    def close(self) -> None:
        """Cancel every call still outstanding."""

    def __enter__(self) -> Batch:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class Backend(ABC):
    """Runs independent calls ``fn(*args)``; a context manager that :meth:`close` s on exit."""

    name: str = ""
    remote: bool = False
    """Whether calls run in other processes (their functions and arguments must then be picklable)."""

    @property
    def workers(self) -> int:
        """How many calls run at once."""
        return 1

    @abstractmethod
    def map(
        self, fn: Callable[..., Any], calls: Sequence[tuple[Any, ...]], on_start: Callable[[int], None] | None = None
    ) -> Batch:
        """Submit ``fn(*args)`` for each ``args`` of ``calls``. ``on_start(index)`` is called just before a call
        starts where the backend knows it (in this process); a remote backend does not call it."""

    @abstractmethod
    def close(self) -> None:
        """Release what the backend started."""

    def __str__(self) -> str:
        return self.name

    def __enter__(self) -> Backend:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class _LocalBatch(Batch):
    def __init__(
        self, fn: Callable[..., Any], calls: Sequence[tuple[Any, ...]], on_start: Callable[[int], None] | None
    ):
        self._fn, self._calls, self._on_start = fn, list(calls), on_start
        self._next = 0
        self._skip: set[int] = set()

    def __iter__(self) -> Iterator[Outcome]:
        while self._next < len(self._calls):
            i = self._next
            self._next += 1
            if i in self._skip:
                continue
            if self._on_start is not None:
                self._on_start(i)
            try:
                outcome = Outcome(i, self._fn(*self._calls[i]))
            except Exception as err:  # the caller decides; KeyboardInterrupt propagates
                outcome = Outcome(i, error=err)
            yield outcome

    def cancel(self, indices: Iterable[int]) -> int:
        new = {i for i in indices if self._next <= i < len(self._calls)} - self._skip
        self._skip |= new
        return len(new)

    def close(self) -> None:
        self.cancel(range(self._next, len(self._calls)))


class LocalBackend(Backend):
    """Every call in this process, one after the other, in the order given: the behaviour without a backend."""

    name = "local"

    def map(
        self, fn: Callable[..., Any], calls: Sequence[tuple[Any, ...]], on_start: Callable[[int], None] | None = None
    ) -> Batch:
        return _LocalBatch(fn, calls, on_start)

    def close(self) -> None:
        """Nothing to release."""


def _in_worker(fn: Callable[..., Any], args: tuple[Any, ...]) -> Any:
    """A Ray task's body: one thread for numba's parallel kernels and torch (one task per CPU; more threads would
    fight over the cores), then ``fn(*args)``. Ray also sets ``OMP_NUM_THREADS=1`` for a 1-CPU task, so torch
    imported later by ``fn`` starts with one thread."""
    from quad_env.sim.jit import set_num_threads

    set_num_threads(1)
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(1)
    return fn(*args)


class _RayBatch(Batch):
    def __init__(self, ray: Any, task: Any, fn: Callable[..., Any], calls: Sequence[tuple[Any, ...]]):
        self._ray = ray
        self._pending = {task.remote(fn, args): i for i, args in enumerate(calls)}

    def __iter__(self) -> Iterator[Outcome]:
        ray = self._ray
        while self._pending:
            (ref,), _ = ray.wait(list(self._pending), num_returns=1)
            i = self._pending.pop(ref)
            try:
                outcome = Outcome(i, ray.get(ref))
            except ray.exceptions.RayTaskError as err:  # the worker's exception: report the original
                cause = getattr(err, "cause", None)
                outcome = Outcome(i, error=cause if isinstance(cause, Exception) else err)
            except ray.exceptions.RayError as err:  # the worker died, the object was lost, ...
                outcome = Outcome(i, error=err)
            yield outcome

    def cancel(self, indices: Iterable[int]) -> int:
        wanted = set(indices)
        refs = [ref for ref, i in self._pending.items() if i in wanted]
        for ref in refs:
            del self._pending[ref]
            self._ray.cancel(ref)  # queued: never runs; running: interrupted (KeyboardInterrupt in the worker)
        return len(refs)

    def close(self) -> None:
        self.cancel(list(self._pending.values()))


class RayBackend(Backend):
    """Every call a Ray task of 1 CPU, on the cluster at ``address`` (``"auto"``, ``"host:6379"``,
    ``"ray://host:10001"``) or, without one, on a new local Ray instance with ``num_cpus`` CPUs (default: the
    machine's).
    If Ray is already initialized in this process, that instance is used and ``address``/``num_cpus`` are ignored.
    :meth:`close` shuts down only what this backend started (the local instance, or the connection to the cluster).

    The workers must be able to import ``quad_env`` and every entrant's module, and see model files at the paths
    the driver names (a local instance inherits the driver's environment, working directory and ``PYTHONPATH``).
    Raises :data:`~quad_env.benchmark.LeaderboardError` (a ValueError) with :data:`RAY_MISSING` without Ray.
    """

    name = "ray"
    remote = True

    def __init__(self, address: str | None = None, num_cpus: int | None = None):
        try:
            import ray
        except ImportError:
            raise LeaderboardError(RAY_MISSING) from None
        self._ray = ray
        self.address = address
        self._started = False
        if not ray.is_initialized():
            if address is None:  # a new instance of its own, never one that `ray start` left running here
                ray.init(address="local", num_cpus=num_cpus or os.cpu_count() or 1, include_dashboard=False)
            else:
                ray.init(address=address)
            self._started = True
        self._task = ray.remote(num_cpus=1)(_in_worker)

    @property
    def workers(self) -> int:
        """The cluster's CPUs (each call takes one)."""
        return max(1, int(self._ray.cluster_resources().get("CPU", 1)))

    def map(
        self, fn: Callable[..., Any], calls: Sequence[tuple[Any, ...]], on_start: Callable[[int], None] | None = None
    ) -> Batch:
        return _RayBatch(self._ray, self._task, fn, calls)

    def close(self) -> None:
        if self._started and self._ray.is_initialized():
            self._ray.shutdown()
        self._started = False

    def __str__(self) -> str:
        return f"ray ({self.workers} CPUs{f' at {self.address}' if self.address else ''})"


def make_backend(name: str = "local", address: str | None = None, num_cpus: int | None = None) -> Backend:
    """The backend called ``name`` (:data:`BACKENDS`); ``address`` and ``num_cpus`` are the Ray backend's only.
    Raises :data:`~quad_env.benchmark.LeaderboardError` on a bad combination or without Ray."""
    if name == "ray":
        return RayBackend(address, num_cpus)
    if name != "local":
        raise LeaderboardError(f"unknown backend {name!r}; choose from {', '.join(BACKENDS)}")
    if address is not None or num_cpus is not None:
        raise LeaderboardError("an address or num_cpus needs the Ray backend (--backend ray)")
    return LocalBackend()


def evaluate_pairs(
    backend: Backend,
    pairs: Sequence[Pair],
    evaluate: Callable[[Suite, TaskSpec, Prepared, int], Any],
    on_start: Callable[[int], None] | None = None,
) -> Batch:
    """Evaluate ``(suite, task, prepared, episodes)`` pairs on ``backend``. In this process: ``evaluate(suite, task,
    prepared, episodes)``; on a remote backend each worker rebuilds the policy from ``prepared.entrant`` and
    ``prepared.kwargs`` and runs :func:`evaluate_rebuilt`, so ``prepared.make`` must be what
    :func:`~quad_env.benchmark.prepare` builds (a ``make`` of one's own, such as a live model, needs the local
    backend)."""
    if not backend.remote:
        return backend.map(evaluate, pairs, on_start)
    calls = [(suite, task, p.entrant, p.kwargs, episodes) for suite, task, p, episodes in pairs]
    return backend.map(evaluate_rebuilt, calls, on_start)


def add_backend_options(parser: Any, runs: str) -> None:
    """The CLIs' ``--backend {local,ray}`` and ``--address ADDR`` (an ``argparse`` parser); ``runs`` says what runs
    where in the help text ("the (entrant, task) pairs")."""
    parser.add_argument(
        "--backend",
        choices=BACKENDS,
        default="local",
        help=f"where {runs} run: in this process, one after the other, or as Ray tasks in parallel "
        "(default: %(default)s)",
    )
    parser.add_argument(
        "--address",
        default=None,
        metavar="ADDR",
        help="with --backend ray: the cluster (auto, host:6379, ray://host:10001; default: a new local Ray instance "
        "with this machine's CPUs)",
    )


def check_backend_options(parser: Any, args: Any) -> None:
    """A usage error (``parser.error``, exit status 2) for ``--address`` without ``--backend ray``."""
    if args.address is not None and args.backend != "ray":
        parser.error("--address needs --backend ray")
