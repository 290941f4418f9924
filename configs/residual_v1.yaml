# PPO residual on the paper's PD + dynamics-compensator controller, on the realistic task (randomized box or
# sloshing-liquid payload, 1-1.25 x inertia modelling error, rotor model with saturation and 20 ms lag, sensor
# noise and bias, 5 ms latency, disturbance torques).
#   python -m train.ppo configs/residual_v1.yaml         # -> runs/residual_v1-ppo-seed100000-<timestamp>/
# Episodes: 1000 steps of 10 ms. Seeds: training 100000 + i (env i), validation 900000 + i.
algo:
  name: ppo
  learning_rate: 3.0e-4
  n_steps: 256              # 2.56 s of each of the 64 episodes per rollout (16384 transitions)
  batch_size: 4096          # 4 minibatches per epoch
  n_epochs: 5
  gamma: 0.985              # horizon ~ 1 / (1 - gamma) = 67 steps = 0.67 s, several closed-loop time constants
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  target_kl: 0.03
env:
  id: QuadSO3Track-Realistic-v0
  n_envs: 64
residual:
  base: baselines.pd_compensator:PDCompensator
  base_kwargs: {eta: 8.0, xi: 1.0}
  scale: 0.25                 # the residual moves each torque axis by at most 0.5 N m (max_torque 2 N m)
  include_base_action: true
  history: 0
policy_kwargs:
  net_arch: {pi: [128, 128], vf: [256, 256]}
  activation_fn: tanh
log_std_init: -2.0            # exploration std 0.135 (x scale: 0.034 of max torque)
zero_init_residual: true      # at step 0 the policy is exactly the PD compensator
critic_warmup_steps: 163840   # 10 rollouts: fit the value function before the actor moves
normalize: {obs: true, reward: true, clip_obs: 10.0, clip_reward: 10.0}
# Budget: 400 rollouts of 16384 env steps (6.55 M), an evaluation every 10 rollouts.
n_timesteps: 6553600
seed: 100000
torch_threads: 1
numba_threads: 1              # env kernels single-threaded: parallel kernels stall when other work shares the cores
eval: {freq: 163840, episodes: 32, seed: 900000}
checkpoint_freq: 655360
output: runs
