# RecurrentPPO (sb3-contrib, MlpLstmPolicy) residual on the PD compensator, realistic task: the LSTM can infer the
# payload's inertia, the actuator lag and the sensor biases from the closed-loop response within an episode.
#   python -m train.recurrent_ppo configs/residual_recurrent.yaml
algo:
  name: recurrent_ppo
  policy: MlpLstmPolicy
  learning_rate: 3.0e-4
  n_steps: 128              # sequences of 1.28 s per env per rollout (8192 transitions)
  batch_size: 2048          # 4 minibatches per epoch
  n_epochs: 5
  gamma: 0.985
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  target_kl: 0.03
env:
  id: QuadSO3Track-Realistic-v0
  n_envs: 64
residual:
  base: baselines.pd_compensator:PDCompensator
  base_kwargs: {eta: 8.0, xi: 1.0}
  scale: 0.25
  include_base_action: true
  history: 0                  # the LSTM is the memory
policy_kwargs:
  lstm_hidden_size: 64
  n_lstm_layers: 1
  shared_lstm: false
  enable_critic_lstm: true
  net_arch: {pi: [64], vf: [128]}
  activation_fn: tanh
log_std_init: -2.0
zero_init_residual: true
critic_warmup_steps: 163840
normalize: {obs: true, reward: true, clip_obs: 10.0, clip_reward: 10.0}
# Budget: 440 rollouts of 8192 env steps (3.6 M), an evaluation every 20 rollouts.
n_timesteps: 3604480
seed: 100000
torch_threads: 1
numba_threads: 1
eval: {freq: 163840, episodes: 32, seed: 900000}
checkpoint_freq: 655360
output: runs
