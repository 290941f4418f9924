# Plain PPO without a base controller (no `residual` section): the policy's action is the normalized torque.
# Same task and budget as configs/residual_v1.yaml, for comparison with the residual agent.
#   python -m train.ppo configs/direct.yaml
algo:
  name: ppo
  learning_rate: 3.0e-4
  n_steps: 256
  batch_size: 4096
  n_epochs: 5
  gamma: 0.985
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  target_kl: 0.03
env:
  id: QuadSO3Track-Realistic-v0
  n_envs: 64
residual: null
policy_kwargs:
  net_arch: {pi: [128, 128], vf: [256, 256]}
  activation_fn: tanh
log_std_init: -1.0            # std 0.37 of max torque: enough to explore from scratch, little enough not to tumble
zero_init_residual: false     # SB3's orthogonal init (gain 0.01 on the action layer)
critic_warmup_steps: 0
normalize: {obs: true, reward: true, clip_obs: 10.0, clip_reward: 10.0}
# Budget: as configs/residual_v1.yaml (400 rollouts of 16384 env steps, an evaluation every 10 rollouts).
n_timesteps: 6553600
seed: 100000
torch_threads: 1
numba_threads: 1
eval: {freq: 163840, episodes: 32, seed: 900000}
checkpoint_freq: 655360
output: runs
