# rl-zoo3 hyperparameters: PPO residual on the paper's PD + dynamics-compensator controller, on single envs
# wrapped in quad_env.wrappers.ResidualWrapper (the single-env twin of the trainer's ResidualActionWrapper).
#   python -m rl_zoo3.train --algo ppo --env QuadSO3Track-v0 --gym-packages quad_env --conf-file configs/zoo/ppo.yml
# -> logs/ppo/QuadSO3Track-v0_<k>/ (model QuadSO3Track-v0.zip, VecNormalize statistics QuadSO3Track-v0/vecnormalize.pkl).
# A small budget to try the zoo out; train.ppo with configs/residual.yaml is the project's trainer (batched envs,
# zero-initialized residual, validation curve, run directories that the leaderboard loads).
QuadSO3Track-v0:
  env_wrapper:
    - quad_env.wrappers.ResidualWrapper:
        base: "baselines.pd_compensator:PDCompensator"   # "module:attr", built with from_env(env, **base_kwargs)
        base_kwargs: {eta: 8.0, xi: 1.0}
        scale: 0.25
        include_base_action: true
        history: 0
  normalize: true            # VecNormalize of observations and rewards (gamma: the algorithm's)
  n_envs: 8
  n_timesteps: 100000
  policy: MlpPolicy
  n_steps: 256
  batch_size: 256
  n_epochs: 5
  gamma: 0.985
  gae_lambda: 0.95
  learning_rate: 0.0003
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  target_kl: 0.03
  policy_kwargs: "dict(log_std_init=-2.0, net_arch=dict(pi=[128, 128], vf=[256, 256]), activation_fn=nn.Tanh)"
