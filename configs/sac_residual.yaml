# SAC residual on the PD compensator, realistic task. Fewer envs than PPO (16): each vector step adds 16
# transitions and is followed by `gradient_steps` updates, so the update-to-data ratio is gradient_steps / 16.
#   python -m train.sac configs/sac_residual.yaml
algo:
  name: sac
  learning_rate: 3.0e-4
  buffer_size: 300000       # the whole run (~45 MB with the 18-dim observation)
  learning_starts: 20000    # PD-only transitions (zero residual at init) before the first update
  batch_size: 256
  tau: 0.005
  gamma: 0.985
  train_freq: [1, step]     # one vector step (16 transitions) ...
  gradient_steps: 2         # ... then 2 updates: UTD 1/8, what 2 CPU cores sustain
  ent_coef: auto_0.02
  target_entropy: -3.0
env:
  id: QuadSO3Track-Realistic-v0
  n_envs: 16
residual:
  base: baselines.pd_compensator:PDCompensator
  base_kwargs: {eta: 8.0, xi: 1.0}
  scale: 0.25
  include_base_action: true
  history: 0
policy_kwargs:
  net_arch: {pi: [256, 256], qf: [256, 256]}
  activation_fn: relu
log_std_init: -2.0            # SAC's state-dependent log std starts at -2 everywhere (layer zeroed, bias -2)
zero_init_residual: true      # tanh(0) = 0: the initial mean residual is exactly 0
critic_warmup_steps: 50000
normalize: {obs: true, reward: false, clip_obs: 10.0}   # SB3 normalizes replayed observations with current stats
# Budget: 300 k env steps (the replay buffer holds them all), 35 k gradient steps after learning_starts, 12 evaluations.
n_timesteps: 300000
seed: 100000
torch_threads: 1
numba_threads: 1
eval: {freq: 25000, episodes: 32, seed: 900000}
checkpoint_freq: 50000
output: runs
