"""Training-time vector envs: a mix of tasks in one batch, staggered episode starts, the base on the same
episodes, critic-only features and the training reward, one module a piece; this module names them all.

The benchmark scores a policy on a suite of tasks (``quad_env.benchmark.schema.Suite``); a policy trained on one
task's episodes, all started together, sees a narrow slice of them. The pieces shape what the learner sees, each a
Gymnasium ``VectorEnv`` over batched arrays (per-env Python work only for the few envs whose episode ends):

* ``train.task_mix``: :class:`TaskMixVectorEnv` concatenates several vector envs (one per suite task) into one
  batch, so that every rollout holds every task; :func:`split_envs` shares ``n_envs`` among them, :func:`cores_of`
  reads the TrackingCores under an env;
* ``train.shadow``: :class:`BaseShadow` flies a twin of the env with the base controller alone, on the same
  episodes and random numbers, for a reward paired with the base's error (:class:`TrainingReward`'s ``paired``);
* ``train.stagger``: :class:`StaggeredStarts` truncates the first episode of each env after a random number of
  steps, so that envs reset together drift apart and every rollout holds the same mix of episode phases;
* ``train.critic``: :class:`CriticFeatures` appends privileged, critic-only entries (rotor speeds, efficiencies,
  disturbance, event flags, episode phase) after the actor's inputs, and optionally moves the privileged inertia
  entries there;
* ``train.reward``: :class:`TrainingReward` replaces the env's reward by a training reward built from the step's
  reward terms.

The training stack, innermost first: ``QuadSO3TrackVectorEnv(..., autoreset_mode="same_step")`` (one per task,
in a :class:`TaskMixVectorEnv`) -> :class:`BaseShadow` (paired reward) -> :class:`StaggeredStarts` ->
``quad_env.wrappers.ResidualActionWrapper`` -> :class:`CriticFeatures` -> :class:`TrainingReward` ->
``train.sb3_vec.SB3VecEnv`` (built by ``train.env_stack``).
"""

from __future__ import annotations

from train.critic import CRITIC_DIM, CRITIC_FEATURES, CRITIC_LAYOUT, DISTURBANCE_BOUND, EVENT_HORIZON, CriticFeatures
from train.reward import RELATIVE_DECAY, REWARD_TERMS, TrainingReward
from train.shadow import BaseShadow
from train.stagger import StaggeredStarts
from train.task_mix import TaskMixVectorEnv, cores_of, merge_infos, split_envs

__all__ = [
    "CRITIC_DIM",
    "CRITIC_FEATURES",
    "CRITIC_LAYOUT",
    "DISTURBANCE_BOUND",
    "EVENT_HORIZON",
    "BaseShadow",
    "CriticFeatures",
    "StaggeredStarts",
    "TaskMixVectorEnv",
    "cores_of",
    "TrainingReward",
    "RELATIVE_DECAY",
    "REWARD_TERMS",
    "merge_infos",
    "split_envs",
]
