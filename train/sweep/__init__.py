"""Hyperparameter and seed sweeps of a training config on Ray Tune, with a per-point summary and the best point's
leaderboard evaluation.

Usage::

    python -m train.sweep configs/sweeps/residual.yaml                  # local Ray, all of this machine's CPUs
    python -m train.sweep SWEEP.yaml --num-cpus 2                        # at most 2 CPUs
    python -m train.sweep SWEEP.yaml --address auto                      # join a cluster (``ray start --head``)
    python -m train.sweep SWEEP.yaml --set n_timesteps=737280 --samples 4 --out /tmp/sweep
    python -m train.sweep SWEEP.yaml --leaderboard-tasks nominal gust --leaderboard-episodes 8
    python -m train.sweep SWEEP.yaml --no-leaderboard
    python -m train.sweep SWEEP.yaml --dry-run                           # validate, list the trials, run nothing

Without ``--address`` the sweep starts a Ray instance of its own (never one that ``ray start`` left running on the
machine), dashboard off, and shuts it down at the end; trials run as many at a time as the CPUs allow
(``cpus_per_trial`` each).

The sweep file (every key checked, strict types, errors name the dotted key; relative paths: ``config`` from the
sweep file's directory, ``out`` from the working directory, like a training config's ``output``)::

    name: residual                      # optional; default: the file's stem
    config: ../residual.yaml            # the base training config
    algo: ppo                           # ppo (default), sac or recurrent_ppo
    seeds: [100000, 200000, 300000]     # training seeds (100000-899999); every point runs with each
    search: grid                        # grid (default), random or optuna
    samples: 8                          # random and optuna: how many points
    search_seed: 0                      # random and optuna: the sampler's seed (tuning seeds, 0-99999)
    space:                              # dotted training-config keys, as for --set
      algo.learning_rate: {grid: [1.0e-4, 3.0e-4]}     # search grid: {grid: [values]} only
      residual.gain_range: {uniform: [1.5, 3.0]}        # random, optuna: {choice: [values]},
      algo.n_epochs: {randint: [2, 6]}                  #   {uniform: [lo, hi]}, {loguniform: [lo, hi]},
                                                        #   {randint: [lo, hi]} (hi excluded, as tune.randint)
    set: {eval.episodes: 8}             # fixed overrides of every trial (a mapping of dotted keys)
    scheduler: {asha: {grace_period: 3686400, reduction_factor: 3}}   # optional early stopping, in env steps
    cpus_per_trial: 1                   # Ray CPUs per trial; the trial's torch_threads and numba_threads
    metric: best_score                  # best_score (default: the validation score of the run's best model so
                                        # far, what it ships) or score (the latest evaluation's); lower is better
    out: runs/sweeps/residual           # default: runs/sweeps/<name>

The validation score is the training run's (:class:`train.common.TrainingMonitor`): with ``env.suite``, the
leaderboard's score on the suite's tasks with validation seeds (1 = the suite's reference); without, the IQM of the
IAE. The best model is the run's own choice (:func:`train.selection.selection_rank`: with a base, by the paired
ratio to it). ``seed``, ``torch_threads``, ``numba_threads`` and ``output`` cannot be swept or set
(``seeds``, ``cpus_per_trial`` and ``out`` give them). Before Ray starts, every trial's config is built and
validated (:func:`train.config.load_config` with the overrides; no side effects): each value of each ``space`` key
(for random and optuna: each choice and both bounds), then every point with every seed (grid and random), so a bad
key or value fails at once with the key's name. Seeds whose env seeds (``seed + i``, ``i < env.n_envs``) overlap
are refused: their runs would share episodes.

Trials: a trial is (point, seed), trained by :func:`train.common.train` into an ordinary run directory::

    <out>/sweep.json                           the resolved sweep (a re-run must match it)
    <out>/trials/<point-id>/point.json         the point's values; <point-id>: 8 hex digits of their SHA-256
    <out>/trials/<point-id>/seed<seed>/        the run (config.yaml, model.zip, evaluations.json, ...): usable
                                               with python -m quad_env.leaderboard --model and train.ppo --resume
    <out>/tune/                                Ray Tune's experiment state and per-trial logs
    <out>/summary.md, <out>/summary.json       the summary
    <out>/leaderboard/                         results.json, leaderboard.md, leaderboard.html of the best point

A trial's config: the base config, then ``set``, then ``--set``, then the point, then ``seed`` and
``torch_threads = numba_threads = cpus_per_trial``. Every evaluation is reported to Tune (``steps``, ``score``,
``best_score``, ``base_score``, ``failure_rate``, ``tasks/<task>``), so ASHA (``time_attr`` = env steps, max_t = the
trials' ``n_timesteps``) can stop a trial early; a stopped trial keeps its run directory (best model, checkpoints).

Search: grid is the product of the grid values; random draws ``samples`` points before Ray starts (numpy, seeded
by ``search_seed``: every point is validated, and the trial list is fixed); both run on Tune's
``BasicVariantGenerator`` as a grid of points x seeds, so every seed of a point trains the same values. optuna
(``OptunaSearch``, seeded by ``search_seed``) proposes ``samples`` points, each run with every seed as separate
trials by Tune's ``Repeater`` (``__trial_index__`` picks the seed), which tells Optuna the mean over the seeds.

Resume: the same command again continues the sweep. With ``<out>/tune`` present the experiment is restored
(``Tuner.restore``: unfinished and errored trials run again, finished ones are not re-run); a trial whose run
directory has a checkpoint continues from it (:func:`train.common.resume`), and one with a final model only
reports its evaluations. A sweep file, ``--set`` or ``--samples`` that differs from ``<out>/sweep.json`` is refused.
With ``--address`` the trials run on the cluster's nodes: ``out`` must be on a file system they all see, and the
project importable there.

Summary: per point the mean of the metric over its seeds (and each seed's value, status, steps), the best point
(lowest mean among points with every seed scored; equal means, to 1e-9, as when every run kept its base's score,
rank by the mean of their latest evaluations' scores, ``latest_mean``), then -- once no trial is left to run, unless
``--no-leaderboard`` -- the held-out leaderboard evaluation (:func:`quad_env.benchmark.evaluate`) on the training
config's suite (default :data:`quad_env.benchmark.DEFAULT_SUITE`): the suite's reference, the residual's base if
it is a suite entrant, and each seed's run of the best point as a model entrant, with each one's overall score and
bootstrap 95% CI, and each seed's paired ratio to the base with its CI (:func:`quad_env.benchmark.compute_scores`).
``--leaderboard-tasks`` and ``--leaderboard-episodes`` reduce it. Written atomically to ``summary.md`` and
``summary.json`` and printed. Exit status 0; 1 if a trial failed, the sweep is unfinished or the leaderboard
failed; 2 for a bad sweep file or option (nothing started).

The package, a module a job: :mod:`~train.sweep.schema` (the sweep file), :mod:`~train.sweep.points` (points,
trials and their configs; sweep.json), :mod:`~train.sweep.runner` (a trial), :mod:`~train.sweep.tuner` (Ray Tune),
:mod:`~train.sweep.summary`, :mod:`~train.sweep.leaderboard`, :mod:`~train.sweep.markdown` (summary.md) and
:mod:`~train.sweep.cli`. Its ``__all__`` is the sweep's API.
"""

from __future__ import annotations

from train.sweep.cli import main
from train.sweep.markdown import render_markdown, write_summary
from train.sweep.points import Sweep, Trial, TrialSettings, check_state, load_sweep, point_id
from train.sweep.runner import run_trial
from train.sweep.schema import Distribution, SweepFile
from train.sweep.summary import summarize
from train.sweep.tuner import run_sweep

__all__ = [
    "Distribution",
    "Sweep",
    "SweepFile",
    "Trial",
    "TrialSettings",
    "check_state",
    "load_sweep",
    "main",
    "point_id",
    "render_markdown",
    "run_sweep",
    "run_trial",
    "summarize",
    "write_summary",
]
