"""Tune the classical controllers' gains against the leaderboard's objective, on the tuning seeds.

Usage::

    python -m baselines.tune                                  # every controller of the suite, default settings
    python -m baselines.tune --controller geometric --budget 30
    python -m baselines.tune --tasks nominal liquid --episodes 4 --steps 200 --budget 10 --out /tmp/tuned
    python -m baselines.tune --backend ray                    # each evaluation's tasks in parallel (local Ray)

Options: ``--suite FILE`` (default: the packaged suite, :data:`quad_env.benchmark.DEFAULT_SUITE`), ``--controller
NAME ...`` (a key of :data:`CONTROLLERS`: ``pd_compensator``, ``geometric``, ``adaptive``, ``pd_integral``,
``pd_observer``, ``pd_observer_filtered``, ``geometric_integral``, ``geometric_observer``, ``indi``, ``mpc``,
``pd_scheduled``;
default every one whose untuned entrant the suite has, tuned one after the other in one process), ``--tasks NAME
...`` (default every task of the suite), ``--episodes N`` (default 8), ``--steps N`` (default 500), ``--budget
EVALS`` (default 60), ``--seed-offset S`` (default 0), ``--out DIR`` (default ``results/tuned`` of the working
directory: tuning never writes into the package), ``--backend {local,ray}`` and ``--address ADDR``.

``--backend ray`` runs the task batches of each objective evaluation (and the reference's, once) as Ray tasks of
1 CPU in parallel, on a local Ray instance with this machine's CPUs or on the cluster at ``--address`` (``auto``,
``host:6379``, ``ray://host:10001``; only with ``--backend ray``); it needs the ``scale`` extra (``pip install -e
".[scale]" -c constraints.txt``). Nelder-Mead still evaluates one candidate at a time, so the speed-up is at most the
number of tasks; the scores, hence the search and the tuned gains, are those of the default ``--backend local`` bit
for bit.

Objective
---------
Exactly the leaderboard's overall score: the geometric mean over the suite's tasks of the paired per-task ratio
``exp(IQM over episodes of log(IAE (candidate) / IAE (reference)))`` on the same episodes, the reference being the
suite's ``reference`` entrant (``pd_paper``, the published gains).
Every (controller, task) pair is run by :func:`quad_env.benchmark.evaluate_pair` (the leaderboard's env, rollout,
``episode_metrics`` with the suite's transient and ``aggregate``) and scored by
:func:`quad_env.benchmark.compute_scores`, through :class:`quad_env.benchmark.SuiteObjective` (the leaderboard's
score on other seeds; :class:`TuningObjective` adds the tuning-seed check); nothing of the scoring is
re-implemented here. Lower is better; the
reference scores 1. The reference is evaluated once per process (and shared by all controllers) on the same seeds,
episodes and steps as the candidates. Three things differ from the leaderboard run, for speed and to keep the
held-out seeds untouched:

* Seeds: task ``k`` (0-based position in the suite file, as on the leaderboard) is reset with seed
  ``seed_offset + 1000 k``, so env ``i`` of its batch gets ``seed_offset + 1000 k + i``. With the default offset 0 and
  8 episodes: task k uses seeds ``1000 k .. 1000 k + 7``, i.e. 0-7, 1000-1007, ..., 11000-11007 for the 12 tasks. Every
  seed must lie in the project's tuning range 0-99,999 (:data:`TUNING_SEEDS`); anything else is a :class:`TuneError`,
  so the leaderboard's held-out seeds (>= 10,000,000) are never used. The output file lists the seeds.
* Episodes: 8 per task (the leaderboard: 32), run as one vector-env batch.
* Steps: 500 control steps, 5 s (the leaderboard: 1000, 10 s). The suite's transient (1 s) stays, so the score
  weighs the recovery from the initial error somewhat more than the leaderboard does.

So the tuned objective is an in-sample number on 96 episodes; expect the held-out improvement to be smaller.

Search
------
Nelder-Mead (:func:`scipy.optimize.minimize`, ``method="Nelder-Mead"``) in log-parameter space ``x = log(gains)``,
starting from the published gains (the ``kwargs`` of the suite's untuned entrant: ``pd_paper``, ``geometric``,
``adaptive``; a gain it does not set takes the constructor's default). The initial simplex is the start plus one
vertex per gain at ``+35 %`` (``log 1.35`` in ``x``; ``x4`` for a roll-pitch bound, ``x2`` for a yaw bound and a
filter cutoff, whose good values may lie a decade from the published ones); scipy's default 5 % simplex is too small
to find anything with a budget of tens of evaluations on a noisy objective. Details:

* Budget: a hard cap on the number of objective evaluations, the start included (each is one run of all tasks). The
  search stops when it is spent (or when Nelder-Mead converges, ``xatol = 1e-3`` in ``x``, ``fatol = 1e-4``) and
  returns the best point it evaluated, so the result is never worse than the published gains on the tuning seeds.
  Default 60: enough for Nelder-Mead to settle on 2-3 gains; the wall time of a run is in its output file.
* Bounds (table below): scipy's Nelder-Mead bounds, which clip the simplex into the box in ``x``; the objective clips
  again, so no gain outside its bounds is ever evaluated. The published gains must lie inside.
* Every candidate is rounded to 4 significant digits before it is evaluated, so the values written are exactly the
  values scored; repeated points are answered from a cache and do not count against the budget.
* A candidate whose evaluation raises (a numerical failure at extreme gains) scores :data:`FAILED_SCORE`; at the
  start point it is an error.

Why not differential evolution: with 2-3 gains and ~60 evaluations, even a tiny population gets only a handful of
generations spread over the whole box, and spends most of them on poor, often unstable corners. The published gains
are known to be good, so a local search from them uses the budget better.

========================  =====================  ==========  =============  =====================================
controller (file name)    gain                   published   bounds         meaning
========================  =====================  ==========  =============  =====================================
``pd_compensator``        ``eta`` (rad/s)        8           [2, 40]        natural frequency of eq 53
                          ``xi``                 1           [0.3, 3]       damping ratio of eq 53
``geometric``             ``k_R`` (N m)          8.81        [1, 100]       Lee's kR (scaled with trace J)
                          ``k_Omega`` (N m s)    2.54        [0.3, 30]      Lee's kW (scaled with trace J)
``adaptive``              ``c`` (1/s)            8 (default) [1, 40]        sliding variable s = e_W + c e_R
                          ``k_s`` (1/s)          8 (default) [1, 40]        feedback -k_s J s
                          ``gamma`` (kg m^2 s^2) 1 (default) [0.05, 20]     tracking adaptation gain, Gamma = gamma M
``pd_integral``           ``eta``, ``xi``        8, 1        as above       as ``pd_compensator``
                          ``ki`` (1/s)           4           [0.5, 40]      integral action's pole (baselines.integral)
                          ``..._roll_pitch``     0.1         [0.02, 2]      ``integral_bound[0, 1]`` (N m)
                          ``..._yaw``            0.01        [0.001, 0.1]   ``integral_bound[2]`` (N m)
``pd_observer``           ``eta``, ``xi``        8, 1        as above       as ``pd_compensator``
                          ``observer_bandwidth`` 4           [0.5, 50]      disturbance observer (rad/s)
                          ``..._roll_pitch``     0.1         [0.02, 2]      ``observer_bound[0, 1]`` (N m)
                          ``..._yaw``            0.01        [0.001, 0.1]   ``observer_bound[2]`` (N m)
``pd_observer_filtered``  as ``pd_observer``     as above    as above       as ``pd_observer``
                          ``attitude_cutoff``    10          [1, 100]       the filter's ``w_R`` (rad/s)
                          ``rate_cutoff``        40          [4, 400]       the filter's ``w_W`` (rad/s)
``geometric_integral``    ``k_R``, ``k_Omega``   8.81, 2.54  as above       as ``geometric``
                          ``ki`` (1/s)           4           [0.5, 40]      integral action's pole
                          bounds                 0.1, 0.01   as above       as ``pd_integral``
``geometric_observer``    ``k_R``, ``k_Omega``   8.81, 2.54  as above       as ``geometric``
                          ``observer_bandwidth`` 4           [0.5, 50]      disturbance observer (rad/s)
                          bounds                 0.1, 0.01   as above       as ``pd_observer``
``indi``                  ``eta`` (rad/s)        8           [2, 40]        the attitude loop's natural frequency
                          ``xi``                 1           [0.3, 3]       its damping
                          ``filter_cutoff``      40          [4, 150]       the increment's low-pass (rad/s)
                          ``actuator_...``       0.02        [0.002, 0.1]   ``actuator_time_constant`` (s)
                          ``yaw_authority``      0.03        [0.005, 0.1]   the command's yaw clip (N m)
``mpc``                   ``eta`` (rad/s)        8           [2, 40]        the weights' natural frequency
                          ``xi``                 1           [0.71, 3]      their damping (>= 1/sqrt 2)
                          observer               4, bounds   as above       as ``pd_observer``
``pd_scheduled``          ``eta_high`` (rad/s)   24          [8, 60]        gain at no measured noise
                          ``eta_low`` (rad/s)    6           [2, 16]        gain at high noise
                          ``xi``                 1           [0.3, 3]       damping ratio
                          ``attitude_noise_ref`` 1e-3        [1e-4, 1e-2]   rad, noise level of the switch-over
                          ``rate_noise_ref``     4e-3        [4e-4, 4e-2]   rad/s, likewise
========================  =====================  ==========  =============  =====================================

A bound is searched per axis group (:data:`ROLL_PITCH`, :data:`YAW`): one value for roll and pitch, one for yaw,
written into the per-axis keyword (``observer_bound: [b, b, b_yaw]``); the rotors' yaw authority (about 0.034 N m)
is about 60 times below their roll and pitch authority. The filter's cutoffs are options inside ``attitude_filter``
(:data:`FILTER_GAINS`), searched where the untuned entrant sets that mapping. The metadata's ``sets`` says which
keyword each such gain writes.

Other constructor arguments keep the untuned entrant's ``kwargs`` (``scale_with_inertia: true`` for the geometric
controller) or the constructor defaults (the adaptive controller's ``kappa``, ``window``, ``w0``, ``s0``,
``eig_bounds``).

Output
------
``<out>/<controller>.yaml`` (``pd_compensator.yaml``, ``geometric.yaml``, ``adaptive.yaml``), written atomically
(temporary file in the same directory, fsync, ``os.replace``): the controller's keyword arguments as a YAML mapping,
usable as the leaderboard's ``kwargs_file`` (entrants ``pd_tuned``, ``geometric_tuned``, ``adaptive_tuned``), after a
comment header. The header's block between ``# --- metadata`` and ``# --- end metadata`` is itself YAML (strip the
``"# "``; :func:`read_metadata`): objective of the published and of the tuned gains on the tuning seeds (overall and
per task), gains, bounds, method, budget and evaluations used, tasks, episodes, steps, the exact seeds, suite
version and digest, a hash of the controller's source file as tuned (``policy_source_sha256``: a controller edited
since is due for re-tuning), date, command and wall time. Metadata stays in comments because every key of a
``kwargs_file`` is passed to the controller. Read the per-task scores too: the geometric mean can reward a gain set
that is much better on most tasks and worse on a few.

Adopting tuned gains: a suite's ``kwargs_file`` entries are relative to the suite file's directory (suite v3 reads
``tuned_v3/<controller>.yaml``). To score new gains on the leaderboard, copy the suite file
(:data:`quad_env.benchmark.DEFAULT_SUITE`) to ``results/`` and the output files to ``results/tuned_v3/`` (the default
``--out`` is ``results/tuned``), and run ``python -m quad_env.leaderboard --suite results/v3.yaml``. To ship them as
the package's tuned gains, copy the files into ``quad_env/benchmark/suites/tuned_v3/`` of a checkout and commit them.
The suite's tasks and digest stay the same either way, so the results merge with earlier runs.

Exit status: 0; 1 when a requested controller could not be tuned, or its file not written (the error then shows its
tuned kwargs; the others are still written); 2 for usage errors, reported in one line before anything is evaluated
(``--out`` must be a writable directory, or creatable); 130 after Ctrl-C, with the files of the controllers finished
before it written. The first run on a cold numba cache says that it compiles the simulator's kernels first.
"""

from __future__ import annotations

import argparse
import datetime
import hashlib
import inspect
import math
import shlex
import sys
import textwrap
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from scipy.optimize import minimize

from quad_env.benchmark import (
    DEFAULT_SUITE,
    SEED_STRIDE,
    Backend,
    LeaderboardError,
    Prepared,
    Suite,
    SuiteObjective,
    TaskSpec,
    add_backend_options,
    check_backend_options,
    cold_cache_note,
    effective_kwargs,
    evaluate_pair,
    load_suite,
    make_backend,
    resolve,
    unknown_names,
)
from quad_env.files import check_writable_dir, write_atomic

__all__ = [
    "CONTROLLERS",
    "DEFAULT_BUDGET",
    "DEFAULT_EPISODES",
    "DEFAULT_OUT",
    "DEFAULT_STEPS",
    "FAILED_SCORE",
    "TUNING_SEEDS",
    "ControllerSpec",
    "FILTER_GAINS",
    "Gain",
    "ROLL_PITCH",
    "YAW",
    "SearchResult",
    "TuneError",
    "TuneResult",
    "TuningObjective",
    "main",
    "nelder_mead",
    "read_metadata",
    "tune",
    "tuning_seeds",
    "write_tuned",
]

TUNING_SEEDS = range(0, 100_000)
"""The project's seed range for tuning controller gains (the suite file's seed splits: tuning 0 - 99,999)."""

DEFAULT_EPISODES = 8
DEFAULT_STEPS = 500  # 5 s at the default 10 ms control step
DEFAULT_BUDGET = 60  # objective evaluations per controller, the start included
DEFAULT_OUT = Path("results") / "tuned"
"""Relative to the working directory, like the leaderboard's ``results/leaderboard`` (see "Adopting tuned gains")."""
INITIAL_STEP = math.log(1.35)  # initial simplex: +35 % on each gain
SIGNIFICANT_DIGITS = 4
FAILED_SCORE = 1e3
"""Objective of a candidate whose evaluation raised (the reference scores 1; a controller that fails every episode
of every task scores a few hundred at most)."""

_META_BEGIN = "# --- metadata (YAML after stripping '# '; baselines.tune.read_metadata) ---"
_META_END = "# --- end metadata ---"


class TuneError(ValueError):
    """A problem with the arguments, the suite or a controller, reported without a traceback."""


@dataclass(frozen=True)
class Gain:
    """A tuned value: searched in log space within ``[low, high]``, the initial simplex ``factor`` times the start.

    ``name`` is its name in the output's metadata; ``target`` the keyword argument it sets (default ``name``), a
    dotted path for an option inside a mapping (``"attitude_filter.rate_cutoff"``); ``axes`` the components of a
    per-axis keyword (N m per axis, ``(x, y, z)``) that take the value, e.g. ``(0, 1)`` for roll and pitch: the other
    components keep the start's."""

    name: str
    low: float
    high: float
    unit: str = ""
    target: str = ""
    axes: tuple[int, ...] = ()
    factor: float = 1.35  # the initial simplex's step from the start: x factor (log factor in x)

    @property
    def path(self) -> list[str]:
        return (self.target or self.name).split(".")

    def read(self, kwargs: Mapping[str, Any]) -> float | None:
        """The value of this gain in ``kwargs`` (the first of its axes), or None where ``kwargs`` does not set it."""
        value: Any = kwargs
        for key in self.path:
            if not isinstance(value, Mapping) or key not in value:
                return None
            value = value[key]
        if self.axes:
            value = np.broadcast_to(np.asarray(value, dtype=float), (3,))[self.axes[0]]
        return float(value)

    def write(self, kwargs: dict[str, Any], value: float) -> None:
        """Set this gain to ``value`` in ``kwargs`` (in place; nested mappings and per-axis lists are copied)."""
        *outer, last = self.path
        node = kwargs
        for key in outer:
            node[key] = dict(node.get(key) or {})
            node = node[key]
        if self.axes:
            current = node.get(last)
            if current is None:
                raise TuneError(f"gain {self.name!r}: the start kwargs set no {'.'.join(self.path)} to take axes from")
            vector = [float(v) for v in np.broadcast_to(np.asarray(current, dtype=float), (3,))]
            for axis in self.axes:
                vector[axis] = float(value)
            node[last] = vector
        else:
            node[last] = float(value)


ROLL_PITCH, YAW = (0, 1), (2,)
"""The axis groups of a per-axis bound: searched as one value for roll and pitch, one for yaw."""


def _bounds(keyword: str) -> tuple[Gain, Gain]:
    """The per-axis-group gains of ``integral_bound`` or ``observer_bound`` (N m): the rotors' roll and pitch
    authority is about 60 times their yaw authority (about 0.034 N m at hover)."""
    return (
        Gain(f"{keyword}_roll_pitch", 0.02, 2.0, "N m", keyword, ROLL_PITCH, factor=4.0),
        Gain(f"{keyword}_yaw", 0.001, 0.1, "N m", keyword, YAW, factor=2.0),
    )


FILTER_GAINS = (
    Gain("attitude_cutoff", 1.0, 100.0, "rad/s", "attitude_filter.attitude_cutoff", factor=2.0),
    Gain("rate_cutoff", 4.0, 400.0, "rad/s", "attitude_filter.rate_cutoff", factor=2.0),
)
"""The complementary filter's cutoffs (baselines.filters), for an entrant whose kwargs set ``attitude_filter``."""


@dataclass(frozen=True)
class ControllerSpec:
    """A tunable controller: its policy, the suite entrants it belongs to and the gains searched."""

    name: str  # also the output file's stem
    policy: str  # "module:attr", as in the suite
    published_entrant: str  # the suite's untuned entrant: its kwargs are the start point
    tuned_entrant: str  # the suite's entrant whose kwargs_file this writes
    gains: tuple[Gain, ...]


PD_GAINS = (Gain("eta", 2.0, 40.0, "rad/s"), Gain("xi", 0.3, 3.0))
GEOMETRIC_GAINS = (Gain("k_R", 1.0, 100.0, "N m"), Gain("k_Omega", 0.3, 30.0, "N m s"))
INTEGRAL_GAINS = (Gain("ki", 0.5, 40.0, "1/s"), *_bounds("integral_bound"))
OBSERVER_GAINS = (Gain("observer_bandwidth", 0.5, 50.0, "rad/s"), *_bounds("observer_bound"))
"""The gains of the laws and of their options (:mod:`baselines.integral`), shared by the controllers below."""

_PD, _GEOMETRIC = "baselines.pd_compensator:PDCompensator", "baselines.geometric:GeometricLee"


def _spec(name: str, policy: str, published: str, tuned: str, *gains: Gain) -> tuple[str, ControllerSpec]:
    return name, ControllerSpec(name, policy, published, tuned, gains)


CONTROLLERS: dict[str, ControllerSpec] = dict(
    [
        _spec("pd_compensator", _PD, "pd_paper", "pd_tuned", *PD_GAINS),
        _spec("geometric", _GEOMETRIC, "geometric", "geometric_tuned", *GEOMETRIC_GAINS),
        _spec(
            "adaptive", "baselines.adaptive:AdaptiveGeometric", "adaptive", "adaptive_tuned",
            Gain("c", 1.0, 40.0, "1/s"), Gain("k_s", 1.0, 40.0, "1/s"), Gain("gamma", 0.05, 20.0, "kg m^2 s^2"),
        ),
        # The variants that reject constant disturbances (baselines.integral): their bounds are searched too, per
        # axis group; INDI, MPC and the noise-scheduled PD.
        _spec("pd_integral", _PD, "pd_integral", "pd_integral_tuned", *PD_GAINS, *INTEGRAL_GAINS),
        _spec("pd_observer", _PD, "pd_observer", "pd_observer_tuned", *PD_GAINS, *OBSERVER_GAINS),
        _spec(
            "pd_observer_filtered", _PD, "pd_observer_filtered", "pd_observer_filtered_tuned",
            *PD_GAINS, *OBSERVER_GAINS, *FILTER_GAINS,
        ),
        _spec(
            "geometric_integral", _GEOMETRIC, "geometric_integral", "geometric_integral_tuned",
            *GEOMETRIC_GAINS, *INTEGRAL_GAINS,
        ),
        _spec(
            "geometric_observer", _GEOMETRIC, "geometric_observer", "geometric_observer_tuned",
            *GEOMETRIC_GAINS, *OBSERVER_GAINS,
        ),
        _spec(
            "indi", "baselines.indi:INDI", "indi", "indi_tuned", *PD_GAINS,
            Gain("filter_cutoff", 4.0, 150.0, "rad/s", factor=2.0),
            Gain("actuator_time_constant", 0.002, 0.1, "s", factor=2.0),
            Gain("yaw_authority", 0.005, 0.1, "N m", factor=2.0),
        ),
        _spec("mpc", "baselines.mpc:MPC", "mpc", "mpc_tuned", PD_GAINS[0], Gain("xi", 0.71, 3.0), *OBSERVER_GAINS),
        _spec(
            "pd_scheduled", "baselines.scheduled:ScheduledPD", "pd_scheduled", "pd_scheduled_tuned",
            Gain("eta_high", 8.0, 60.0, "rad/s"), Gain("eta_low", 2.0, 16.0, "rad/s"), Gain("xi", 0.3, 3.0),
            Gain("attitude_noise_ref", 1e-4, 1e-2, "rad"), Gain("rate_noise_ref", 4e-4, 4e-2, "rad/s"),
        ),
    ]
)  # fmt: skip


# -- seeds and objective ---------------------------------------------------------------------------------------------


def tuning_seeds(tasks: Sequence[TaskSpec], episodes: int, seed_offset: int = 0) -> dict[str, list[int]]:
    """``{task: [first, last]}`` env seeds (inclusive) of every task; the first is its ``reset`` seed.

    Task ``k`` (its index in the suite) uses ``seed_offset + 1000 k + i``, ``i < episodes``. Raises
    :class:`TuneError` unless all of them lie in :data:`TUNING_SEEDS`."""
    if isinstance(episodes, bool) or not isinstance(episodes, int) or not 1 <= episodes <= SEED_STRIDE:
        raise TuneError(f"episodes must be an integer in [1, {SEED_STRIDE}], got {episodes!r}")
    if isinstance(seed_offset, bool) or not isinstance(seed_offset, int):
        raise TuneError(f"seed_offset must be an integer, got {seed_offset!r}")
    if not tasks:
        raise TuneError("no tasks to tune on")
    seeds = {}
    for t in tasks:
        first = seed_offset + SEED_STRIDE * t.index
        last = first + episodes - 1
        if first not in TUNING_SEEDS or last not in TUNING_SEEDS:
            raise TuneError(
                f"task {t.name!r} would use seeds {first}-{last}: tuning seeds must lie in "
                f"{TUNING_SEEDS.start}-{TUNING_SEEDS.stop - 1:,} (held-out seeds >= 10,000,000 are for the leaderboard "
                "only); choose another --seed-offset"
            )
        seeds[t.name] = [first, last]
    return seeds


class TuningObjective(SuiteObjective):
    """The leaderboard's overall score on the tuning seeds, for any ``(policy, kwargs)``: a
    :class:`quad_env.benchmark.SuiteObjective` whose seeds must lie in :data:`TUNING_SEEDS` (:func:`tuning_seeds`)
    and whose errors are :class:`TuneError`.

    ``suite`` is the loaded suite; ``tasks`` a subset of its tasks (default all), ``episodes`` per task, ``steps``
    per episode; ``backend`` runs the task batches (default in this process; see the base class). The reference
    entrant is evaluated on the first call and kept. Calling returns ``(overall, {task: score})``."""

    Error = TuneError

    def __init__(
        self,
        suite: Suite,
        tasks: Sequence[TaskSpec] | None = None,
        episodes: int = DEFAULT_EPISODES,
        steps: int = DEFAULT_STEPS,
        seed_offset: int = 0,
        backend: Backend | None = None,
    ):
        super().__init__(suite, tasks, episodes=episodes, steps=steps, seed_offset=seed_offset, backend=backend)

    def _seeds(
        self, tasks: Sequence[TaskSpec], episodes: Any, seed_offset: Any, allowed: range | None
    ) -> dict[str, list[int]]:
        return tuning_seeds(tasks, episodes, seed_offset)

    def _evaluate(self, task: TaskSpec, prepared: Prepared) -> dict[str, Any]:
        return evaluate_pair(self._run_suite, task, prepared, self.episodes)  # (this module's name: tests spy on it)


# -- search ----------------------------------------------------------------------------------------------------------


@dataclass
class SearchResult:
    """Outcome of :func:`nelder_mead`: the best evaluated point and every evaluation in order."""

    x: np.ndarray  # the best gains (not logs)
    fun: float
    x0: np.ndarray
    fun0: float
    history: list[tuple[np.ndarray, float]] = field(default_factory=list)  # (gains, value) per evaluation
    message: str = ""

    @property
    def nfev(self) -> int:
        return len(self.history)


class _BudgetSpent(Exception):
    pass


def _round_sig(x: np.ndarray, digits: int = SIGNIFICANT_DIGITS) -> np.ndarray:
    return np.array([float(f"{v:.{digits}g}") for v in x])


def nelder_mead(
    fun: Callable[[np.ndarray], float],
    x0: Sequence[float],
    bounds: Sequence[tuple[float, float]],
    budget: int,
    step: float | Sequence[float] = INITIAL_STEP,
    on_eval: Callable[[int, np.ndarray, float, float], None] | None = None,
) -> SearchResult:
    """Minimize ``fun(gains)`` by Nelder-Mead in log space from ``x0`` within ``bounds`` (module docstring).

    At most ``budget`` evaluations of ``fun`` (the start first); candidates are clipped into the bounds and rounded
    to :data:`SIGNIFICANT_DIGITS` digits, repeats come from a cache. Returns the best evaluated point (the earliest
    on ties, so the start unless something is strictly better). ``on_eval(i, gains, value, best)`` is called after
    evaluation ``i`` (1-based)."""
    if isinstance(budget, bool) or not isinstance(budget, int | np.integer) or budget < 1:
        raise TuneError(f"budget must be an integer >= 1, got {budget!r}")
    lo = np.log(np.array([b[0] for b in bounds], dtype=float))
    hi = np.log(np.array([b[1] for b in bounds], dtype=float))
    x0 = np.asarray(x0, dtype=float)
    if x0.shape != lo.shape or not np.all(lo < hi):
        raise TuneError(f"x0 {x0} and bounds {list(bounds)} do not match (or a bound is empty)")
    if not np.all((x0 >= np.exp(lo)) & (x0 <= np.exp(hi))):
        raise TuneError(f"the start point {x0.tolist()} lies outside the bounds {list(bounds)}")
    cache: dict[tuple[float, ...], float] = {}
    history: list[tuple[np.ndarray, float]] = []

    def gains(z: np.ndarray) -> np.ndarray:
        return _round_sig(np.exp(np.clip(z, lo, hi)))

    def f(z: np.ndarray) -> float:
        g = gains(np.asarray(z, dtype=float))
        key = tuple(g)
        if key in cache:
            return cache[key]
        if len(history) >= budget:
            raise _BudgetSpent
        value = float(fun(g.copy()))
        value = value if math.isfinite(value) else FAILED_SCORE
        cache[key] = value
        history.append((g, value))
        if on_eval is not None:
            on_eval(len(history), g, value, min(v for _, v in history))
        return value

    z0 = np.log(x0)
    n = len(z0)
    steps = np.diag(np.broadcast_to(np.asarray(step, dtype=float), (n,)))
    simplex = np.vstack([z0, z0 + steps])
    simplex = np.where(simplex > hi, simplex - 2 * np.vstack([np.zeros(n), steps]), simplex)  # inward at a bound
    try:
        res = minimize(
            f,
            z0,
            method="Nelder-Mead",
            bounds=list(zip(lo, hi, strict=True)),
            options={
                "initial_simplex": np.clip(simplex, lo, hi),
                "maxfev": 1000 * budget,  # the budget counts distinct evaluations (f raises when it is spent)
                "maxiter": 200 * budget,
                "xatol": 1e-3,
                "fatol": 1e-4,
            },
        )
        message = f"Nelder-Mead stopped: {res.message}"
    except _BudgetSpent:
        message = f"budget of {budget} evaluations spent"
    if not history:  # only possible if minimize never called f
        f(z0)
    best = min(range(len(history)), key=lambda i: (history[i][1], i))
    return SearchResult(
        x=history[best][0], fun=history[best][1], x0=history[0][0], fun0=history[0][1], history=history, message=message
    )


# -- tuning one controller -------------------------------------------------------------------------------------------


@dataclass
class TuneResult:
    """Outcome of :func:`tune` for one controller."""

    controller: str
    policy: str
    kwargs: dict[str, Any]  # what the output file holds: the published entrant's kwargs with the tuned gains
    gains_published: dict[str, float]
    gains_tuned: dict[str, float]
    objective_published: float
    objective_tuned: float
    scores_published: dict[str, float]
    scores_tuned: dict[str, float]
    search: SearchResult
    budget: int
    seeds: dict[str, list[int]]
    tasks: list[str]
    episodes: int
    steps: int
    seed_offset: int
    wall_time_s: float
    source_sha256: str | None = None  # of the controller's module file when it was tuned


def _start_kwargs(spec: ControllerSpec, suite: Suite) -> tuple[dict[str, Any], dict[str, float]]:
    """The published entrant's kwargs (or {}) and the start gains (its kwargs, else the constructor defaults)."""
    entrant = next((e for e in suite.entrants if e.name == spec.published_entrant), None)
    if entrant is not None and entrant.policy != spec.policy:
        raise TuneError(
            f"suite entrant {spec.published_entrant!r} runs {entrant.policy}, not {spec.policy} as "
            f"controller {spec.name!r} needs"
        )
    base = (effective_kwargs(entrant, suite.directory) or {}) if entrant is not None else {}
    try:
        cls = resolve(spec.policy, f"controller {spec.name!r}")
    except LeaderboardError as err:
        raise TuneError(str(err)) from None
    params = inspect.signature(cls).parameters
    start: dict[str, float] = {}
    for g in spec.gains:
        value = g.read(base)
        keyword = g.path[0]
        if value is not None:
            start[g.name] = value
        elif len(g.path) == 1 and not g.axes and keyword in params and isinstance(params[keyword].default, float):
            start[g.name] = float(params[keyword].default)
        else:
            raise TuneError(
                f"controller {spec.name!r}: entrant {spec.published_entrant!r} does not set {'.'.join(g.path)} "
                f"(gain {g.name!r}) and {spec.policy} has no float default for it"
            )
    return base, start


def _source_digest(policy: str) -> str | None:
    """sha256 (16 hex digits) of the source file of the policy's class as imported, to tell a stale tuning."""
    try:
        cls = resolve(policy, policy)
        source = inspect.getsourcefile(cls)
        return hashlib.sha256(Path(source).read_bytes()).hexdigest()[:16] if source else None
    except (LeaderboardError, OSError, TypeError):
        return None


def tune(
    controller: str,
    objective: TuningObjective,
    budget: int = DEFAULT_BUDGET,
    log: Callable[[str], None] = print,
) -> TuneResult:
    """Tune one controller of :data:`CONTROLLERS` on ``objective`` with at most ``budget`` evaluations."""
    if controller not in CONTROLLERS:
        raise TuneError(f"unknown controller {controller!r}; choose from {', '.join(CONTROLLERS)}")
    if isinstance(budget, bool) or not isinstance(budget, int) or budget < 1:
        raise TuneError(f"budget must be an integer >= 1, got {budget!r}")
    spec = CONTROLLERS[controller]
    t0 = time.perf_counter()
    base, start = _start_kwargs(spec, objective.suite)
    source = _source_digest(spec.policy)
    names = [g.name for g in spec.gains]
    scores: dict[tuple[float, ...], dict[str, float]] = {}

    def kwargs_of(x: np.ndarray) -> dict[str, Any]:
        kwargs = dict(base)
        for g, v in zip(spec.gains, x, strict=True):
            g.write(kwargs, float(v))
        return kwargs

    def fun(x: np.ndarray) -> float:
        first = not scores
        try:
            overall, per_task = objective(spec.policy, kwargs_of(x))
        except TuneError:
            raise
        except Exception as err:  # the controller's own numerics at extreme gains
            if first:
                raise TuneError(
                    f"controller {controller!r} failed at its published gains {start}: {type(err).__name__}: {err}"
                ) from None
            log(f"  [{controller}] evaluation failed at {_fmt(names, x)}: {type(err).__name__}: {err}")
            overall, per_task = FAILED_SCORE, {}
        scores[tuple(x)] = per_task
        return overall

    def on_eval(i: int, x: np.ndarray, value: float, best: float) -> None:
        log(
            f"  [{controller}] {i:3d}/{budget}  {_fmt(names, x)}  ->  {value:.4f}  (best {best:.4f}, "
            f"{time.perf_counter() - t0:.0f} s)"
        )

    log(f"[{controller}] {spec.policy}: tuning {', '.join(names)} from {_fmt(names, list(start.values()))}")
    log(
        f"[{controller}] budget {budget} evaluations, each {len(objective.tasks)} tasks x {objective.episodes} "
        f"episodes x {objective.steps} steps"
    )
    result = nelder_mead(
        fun, [start[n] for n in names], [(g.low, g.high) for g in spec.gains], budget,
        step=[math.log(g.factor) for g in spec.gains], on_eval=on_eval,
    )  # fmt: skip
    wall = time.perf_counter() - t0
    log(f"[{controller}] {result.message}; {result.nfev} evaluations, {wall:.0f} s")
    log(
        f"[{controller}] objective {result.fun0:.4f} (published) -> {result.fun:.4f} (tuned) at {_fmt(names, result.x)}"
    )
    return TuneResult(
        controller=controller,
        policy=spec.policy,
        kwargs=kwargs_of(result.x),
        gains_published=dict(start),
        gains_tuned={n: float(v) for n, v in zip(names, result.x, strict=True)},
        objective_published=result.fun0,
        objective_tuned=result.fun,
        scores_published=scores[tuple(result.x0)],
        scores_tuned=scores[tuple(result.x)],
        search=result,
        budget=budget,
        seeds=dict(objective.seeds),
        tasks=[t.name for t in objective.tasks],
        episodes=objective.episodes,
        steps=objective.steps,
        seed_offset=objective.seed_offset,
        wall_time_s=wall,
        source_sha256=source,
    )


def _fmt(names: Sequence[str], x: Sequence[float]) -> str:
    return ", ".join(f"{n}={v:.4g}" for n, v in zip(names, x, strict=True))


# -- output ----------------------------------------------------------------------------------------------------------


def _r(x: float) -> float:
    return float(f"{x:.6g}")


def metadata(result: TuneResult, suite: Suite, command: str) -> dict[str, Any]:
    """The header block of the output file (see the module docstring)."""
    spec = CONTROLLERS[result.controller]
    return {
        "tuned_by": "baselines.tune",
        "controller": result.controller,
        "policy": result.policy,
        "policy_source_sha256": result.source_sha256,
        "kwargs_file_of": spec.tuned_entrant,
        "published_entrant": spec.published_entrant,
        "objective": (
            "leaderboard overall score: geometric mean over the tasks of exp(IQM of the per-episode log(IAE / IAE of "
            f"{suite.reference})) (lower is better; 1 = the reference), on the tuning seeds below"
        ),
        "objective_published": _r(result.objective_published),
        "objective_tuned": _r(result.objective_tuned),
        "gains_published": result.gains_published,
        "gains_tuned": result.gains_tuned,
        "scores_published": {t: _r(v) for t, v in result.scores_published.items()},
        "scores_tuned": {t: _r(v) for t, v in result.scores_tuned.items()},
        "bounds": {g.name: [g.low, g.high] for g in spec.gains},
        "units": {g.name: g.unit for g in spec.gains if g.unit},
        "sets": {g.name: _setting(g) for g in spec.gains if g.target or g.axes},
        "method": (
            "scipy.optimize.minimize Nelder-Mead in log-gain space from the published gains, initial simplex "
            f"{_factors(spec.gains)}, bounds clipped, gains rounded to {SIGNIFICANT_DIGITS} significant digits, best "
            "evaluated point"
        ),
        "budget": result.budget,
        "evaluations": result.search.nfev,
        "stopped": result.search.message,
        "suite": {"name": suite.name, "version": suite.version, "digest": suite.digest(), "file": suite.path},
        "reference": suite.reference,
        "tasks": result.tasks,
        "episodes": result.episodes,
        "steps": result.steps,
        "transient_s": suite.transient,
        "seed_offset": result.seed_offset,
        "seed_rule": f"task k (suite index) resets with seed_offset + {SEED_STRIDE} k; env i gets that + i",
        "seeds": result.seeds,
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "command": command,
        "wall_time_s": round(result.wall_time_s, 1),
    }


def _factors(gains: Sequence[Gain]) -> str:
    """The initial simplex's steps in words: ``+35 % per gain`` or ``+35 % per gain, x4 on observer_bound_...``."""
    other = [f"x{g.factor:g} on {g.name}" for g in gains if g.factor != 1.35]
    return ", ".join(["+35 % per gain", *other])


def _setting(g: Gain) -> str:
    """What a gain sets, for the metadata: ``observer_bound[0, 1]``, ``attitude_filter.rate_cutoff``."""
    axes = f"[{', '.join(map(str, g.axes))}]" if g.axes else ""
    return ".".join(g.path) + axes


def render(kwargs: Mapping[str, Any], meta: Mapping[str, Any]) -> str:
    """The output file's text: comment header with the metadata block, then the kwargs mapping."""
    header = [
        f"# Gains of {meta.get('policy', '?')}, tuned by baselines.tune on the tuning seeds:",
        f"# the kwargs_file of the leaderboard entrant {meta.get('kwargs_file_of', '?')}. Objective (leaderboard score "
        f"vs {meta.get('reference', '?')}):",
        f"# published {meta.get('objective_published', '?')} -> tuned {meta.get('objective_tuned', '?')}. "
        "Regenerate with the command below.",
    ]
    block = yaml.safe_dump(dict(meta), sort_keys=False, default_flow_style=None, width=110, allow_unicode=True)
    lines = [*header, "#", _META_BEGIN, *(f"# {line}".rstrip() for line in block.splitlines()), _META_END, ""]
    body = yaml.safe_dump(dict(kwargs), sort_keys=False, default_flow_style=False)
    return "\n".join(lines) + "\n" + body


def write_tuned(path: str | Path, kwargs: Mapping[str, Any], meta: Mapping[str, Any]) -> Path:
    """Write the kwargs file atomically: temporary file in the same directory, fsync, ``os.replace``. On any failure
    the temporary file is removed and an existing file stays as it was."""
    path = Path(path)
    text = render(kwargs, meta)
    loaded = yaml.safe_load(text)
    if loaded != dict(kwargs):  # the header must stay comments: the file is exactly the kwargs
        raise TuneError(f"internal error: {path} would not load as the kwargs mapping")
    write_atomic(path, text)
    return path


def read_metadata(path: str | Path) -> dict[str, Any]:
    """The metadata block of a file written by :func:`write_tuned`."""
    lines = Path(path).read_text(encoding="utf-8").splitlines()
    try:
        begin, end = lines.index(_META_BEGIN), lines.index(_META_END)
    except ValueError:
        raise TuneError(f"{path} has no baselines.tune metadata block") from None
    block = [line[2:] if line.startswith("# ") else line[1:] for line in lines[begin + 1 : end]]
    return yaml.safe_load("\n".join(block)) or {}


# -- command line ----------------------------------------------------------------------------------------------------


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def _parser() -> argparse.ArgumentParser:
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
        help="task k uses seeds S + 1000 k + i, all within 0-99,999 (default: %(default)s)",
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
    """The CLI (module docstring). 0 on success, 1 if a controller could not be tuned or written, 2 on usage errors
    (one line, before any evaluation), 130 after Ctrl-C (the controllers tuned before it are written)."""
    t0 = time.perf_counter()
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = _parser()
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


if __name__ == "__main__":
    sys.exit(main())
