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

The package, a module a job: :mod:`~baselines.tune.gains` (what is tuned, :data:`CONTROLLERS`),
:mod:`~baselines.tune.objective` (the seeds and the objective), :mod:`~baselines.tune.search` (Nelder-Mead),
:mod:`~baselines.tune.tuning` (one controller), :mod:`~baselines.tune.output` (the output file) and
:mod:`~baselines.tune.cli`; :class:`TuneError` is in :mod:`~baselines.tune.errors`. Its ``__all__`` is the tuner's
API.
"""

from __future__ import annotations

from baselines.tune.cli import DEFAULT_OUT, main
from baselines.tune.errors import TuneError
from baselines.tune.gains import (
    CONTROLLERS,
    FILTER_GAINS,
    GEOMETRIC_GAINS,
    INTEGRAL_GAINS,
    OBSERVER_GAINS,
    PD_GAINS,
    ROLL_PITCH,
    YAW,
    ControllerSpec,
    Gain,
)
from baselines.tune.objective import DEFAULT_EPISODES, DEFAULT_STEPS, TUNING_SEEDS, TuningObjective, tuning_seeds
from baselines.tune.output import read_metadata, write_tuned
from baselines.tune.search import FAILED_SCORE, SearchResult, nelder_mead
from baselines.tune.tuning import DEFAULT_BUDGET, TuneResult, tune

__all__ = [
    "CONTROLLERS",
    "DEFAULT_BUDGET",
    "DEFAULT_EPISODES",
    "DEFAULT_OUT",
    "DEFAULT_STEPS",
    "FAILED_SCORE",
    "FILTER_GAINS",
    "GEOMETRIC_GAINS",
    "INTEGRAL_GAINS",
    "OBSERVER_GAINS",
    "PD_GAINS",
    "ROLL_PITCH",
    "TUNING_SEEDS",
    "YAW",
    "ControllerSpec",
    "Gain",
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
