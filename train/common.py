"""The names by which run directories and other modules reach the trainer.

Every run's policy.json names the leaderboard's loader ``train.common:load_policy``
(:data:`train.runs.POLICY_LOADER`; ``quad_env.benchmark.entrants`` allows that name), so
:func:`train.loader.load_policy` is importable here; so are the names that the sweep (:mod:`train.sweep`), the
bench (:mod:`train.bench`) and their tests take from here. The trainer itself is one module a job:

========================  ======================================================================
 module                    job
========================  ======================================================================
 :mod:`train.config`       the YAML config: :class:`train.config.Config`
 :mod:`train.sections`     the config's sections
 :mod:`train.callees`      the sections that are keyword arguments of other code
 :mod:`train.arguments`    keyword arguments as models built from a signature
 :mod:`train.env_stack`    the training env stack of a config; a run's residual transform
 :mod:`train.model`        the SB3 model: its arguments, building, loading a run's, the device
 :mod:`train.loader`       a run as a policy on the raw env (:func:`load_policy`)
 :mod:`train.monitor`      evaluation during training, the best model, checkpoints, the warm-up
 :mod:`train.selection`    model selection: which evaluation is the best model, beating the base
 :mod:`train.runs`         a run directory: its files, claiming one, reading it back
 :mod:`train.training`     training and resuming a run
 :mod:`train.cli`          ``python -m train.ppo`` (``train.sac``, ``train.recurrent_ppo``)
========================  ======================================================================
"""

from __future__ import annotations

from train.cli import main
from train.env_stack import make_training_env
from train.loader import ResidualPolicy, load_policy
from train.model import build_model
from train.monitor import TrainingMonitor
from train.runs import summary
from train.training import resume, rollout_size, set_threads, train, whole_rollouts

__all__ = [
    "ResidualPolicy",
    "TrainingMonitor",
    "build_model",
    "load_policy",
    "main",
    "make_training_env",
    "resume",
    "rollout_size",
    "set_threads",
    "summary",
    "train",
    "whole_rollouts",
]
