"""The sweep on Ray Tune: the Tuner of a sweep (new, or restored from ``<out>/tune``), its trainable and search
(grid and random: a grid of points x seeds; optuna: ``OptunaSearch`` with a ``Repeater`` over the seeds), the
ASHA scheduler, and the Ray instance it runs on. The only module of :mod:`train.sweep` that imports Ray (when
called).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import Any

from train.sweep.points import Sweep, TrialSettings, point_id
from train.sweep.runner import run_trial
from train.sweep.schema import Distribution


def _trial_seed(config: Mapping[str, Any], seeds: Sequence[int]) -> int:
    """The seed of a Tune trial: its ``seed`` (grid, random) or the seed of its repeat index (optuna)."""
    from ray.tune.search.repeater import TRIAL_INDEX

    return int(config["seed"]) if "seed" in config else int(seeds[config[TRIAL_INDEX]])


def _trainable(config: dict[str, Any], settings: TrialSettings) -> None:
    """The Tune function trainable: :func:`run_trial`, reporting with ``tune.report``."""
    from ray import tune

    if os.path.isdir(settings.cwd):  # (Tune starts a trial in its own log directory)
        os.chdir(settings.cwd)
    run_trial(settings, config["point"], _trial_seed(config, settings.seeds), tune.report)


def _domain(dist: Distribution) -> Any:
    """The Ray Tune domain of a ``space`` key (optuna search)."""
    from ray import tune

    if dist.kind == "choice":
        return tune.choice(dist.args)
    lo, hi = dist.bounds()
    return {"uniform": tune.uniform, "loguniform": tune.loguniform, "randint": tune.randint}[dist.kind](lo, hi)


def _trial_name(trial: Any) -> str:
    config = trial.config
    point = point_id(config["point"])
    return f"{point}-seed{config['seed']}" if "seed" in config else f"{point}-repeat{config['__trial_index__']}"


TUNE_DIR = "tune"


def _tuner(sweep: Sweep) -> Any:
    """A new Tuner of the sweep, or the restored one when ``<out>/tune`` holds its experiment."""
    from ray import tune
    from ray.tune.schedulers import ASHAScheduler
    from ray.tune.search import BasicVariantGenerator, Repeater

    trainable = tune.with_resources(
        tune.with_parameters(_trainable, settings=sweep.settings), {"cpu": sweep.settings.cpus}
    )
    experiment = sweep.out / TUNE_DIR
    if tune.Tuner.can_restore(experiment):
        return tune.Tuner.restore(str(experiment), trainable, resume_unfinished=True, resume_errored=True)
    spec = sweep.file
    scheduler = None
    if spec.scheduler is not None:
        asha = spec.scheduler.asha
        scheduler = ASHAScheduler(time_attr="steps", max_t=sweep.max_steps, grace_period=asha.grace_period,
                                  reduction_factor=asha.reduction_factor, stop_last_trials=False)  # fmt: skip
    if spec.search == "optuna":
        from ray.tune.search.optuna import OptunaSearch

        space: dict[str, Any] = {"point": {k: _domain(d) for k, d in spec.space.items()}}
        search = Repeater(OptunaSearch(seed=spec.search_seed), repeat=len(sweep.seeds))
        samples = (spec.samples or 1) * len(sweep.seeds)
    else:
        space = {"point": tune.grid_search(sweep.points), "seed": tune.grid_search(list(sweep.seeds))}
        search, samples = BasicVariantGenerator(), 1
    return tune.Tuner(
        trainable,
        param_space=space,
        tune_config=tune.TuneConfig(
            metric=spec.metric,
            mode="min",
            search_alg=search,
            scheduler=scheduler,
            num_samples=samples,
            trial_name_creator=_trial_name,
            trial_dirname_creator=_trial_name,
        ),
        run_config=tune.RunConfig(name=TUNE_DIR, storage_path=str(sweep.out)),
    )


def _init_ray(num_cpus: int | None, address: str | None, cpus_per_trial: int) -> None:
    import ray

    if address is not None:
        ray.init(address=address)
    else:  # a new instance of our own ("local": never one that someone else started here with ray start)
        ray.init(address="local", num_cpus=num_cpus, include_dashboard=False)
    available = ray.cluster_resources().get("CPU", 0)
    if available < cpus_per_trial:
        ray.shutdown()
        raise ValueError(f"cpus_per_trial is {cpus_per_trial} but the Ray cluster has {available:g} CPUs")


def run_sweep(sweep: Sweep, num_cpus: int | None = None, address: str | None = None) -> dict[tuple[str, int], Any]:
    """Run (or continue) the sweep on Ray; returns ``{(point id, seed): (point, Tune status)}`` of every trial
    Tune knows."""
    import ray
    from ray.tune import ExperimentAnalysis

    _init_ray(num_cpus, address, sweep.settings.cpus)
    try:
        _tuner(sweep).fit()
        analysis = ExperimentAnalysis(str(sweep.out / TUNE_DIR))
        statuses = {}
        for t in analysis.trials:
            point = dict(t.config["point"])
            statuses[(point_id(point), _trial_seed(t.config, sweep.seeds))] = (point, t.status)
        return statuses
    finally:
        ray.shutdown()
