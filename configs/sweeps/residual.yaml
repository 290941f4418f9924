# The residual recipe's key hyperparameters: PPO's learning rate and the structured residual's gain range (how far
# the policy may scale the base's Kp and Kd), 2 x 2 points, each trained with 3 seeds (12 runs).
#   python -m train.sweep configs/sweeps/residual.yaml    # -> runs/sweeps/residual/ (summary.md, trials/, ...)
# Two trials at a time on a 2-core machine (cpus_per_trial 1: each trial's torch and numba threads); every run is
# the full recipe (configs/residual.yaml), so the sweep takes about 6 times a single run.
config: ../residual.yaml       # relative to this file
algo: ppo
seeds: [100000, 200000, 300000]   # (2295 envs each: env i of a run gets seed + i)
search: grid
space:
  algo.learning_rate: {grid: [3.0e-4, 1.0e-3]}
  residual.gain_range: {grid: [1.5, 2.0]}
cpus_per_trial: 1
metric: best_score             # the validation score of each run's best model (what it ships), mean over the seeds
# scheduler: {asha: {grace_period: 3672000, reduction_factor: 2}}   # stop weak trials after 100 rollouts
