# PPO structured residual on one of suite v3's two best classical entrants (pd_observer_tuned: the PD compensator
# with a disturbance observer, tuned gains, bounds and bandwidth), trained on v3's task mix with training seeds and
# selected on validation seeds by its paired ratio to the base (train.selection).
#   python -m train.ppo configs/residual.yaml            # -> runs/residual-ppo-seed100000-<timestamp>/
# The policy outputs per-axis multipliers of the base's Kp, Kd (in [1/2, 2]), of its inertia estimate (in
# [1/1.5, 1.5]) and of its disturbance observer's bandwidth and per-axis bound (in [1/10, 10]: from nearly off to
# faster and wider): zero output is the base, and the gain part acts on the tracking error only. The actor also
# sees the observer's estimate over its bound. The critic also sees privileged entries (true J and dJ/dt, rotor
# state, events, elapsed time) and the base twin's tracking errors against the env's; the actor, which ships, does
# not. The reward is paired: a twin of every env flies the same episode with the base alone, and the tracking term
# is -w e0 [log(1 + e / e0) - log(1 + e_base / e0)] (e0 = 1e-3): the policy's error against the base's, a
# log-ratio where the errors are large, as the score's per-episode log-ratios of IAE.
algo:
  name: ppo
  learning_rate: 1.0e-3
  n_steps: 16               # 0.16 s of each of the 2295 envs per rollout (36720 transitions)
  batch_size: 12240         # 3 minibatches per epoch
  n_epochs: 2               # 6 gradient steps per rollout: updates are a third of the time
  gamma: 0.985              # horizon ~ 1 / (1 - gamma) = 67 steps = 0.67 s
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  target_kl: 0.03
env:
  id: QuadSO3Track-v0
  n_envs: 2295              # 255 per task of suite v3: the per-step Python cost is shared by more envs, and each
                            # task's block stays under quad_env.sim.jit.PARALLEL_THRESHOLD (serial compiled steps,
                            # so that the paired reward's twin steps in a second thread, on the second core)
  suite: v3
  stagger: true             # the envs' episodes desynchronized: every rollout sees transients and events
residual:
  entrant: pd_observer_tuned
  mode: structured
  gain_range: 2.0
  inertia_range: 1.5
  observer_range: 10.0        # the observer's bandwidth and bound: where most of the oracle's choices differ
  include_base_state: true    # the observer's estimate (over its bound) in the actor's observation
  history: 2
policy_kwargs:
  net_arch: {pi: [64, 64], vf: [64, 64]}
  activation_fn: tanh
log_std_init: -2.5             # multipliers' exploration: about +-6% of the gains (gain_range 2), +-21% of the observer's
zero_init_residual: true      # at step 0 the policy is exactly the base
critic_warmup_steps: 734400   # 20 rollouts: fit the value function before the actor moves
normalize: {obs: true, reward: true, clip_obs: 10.0, clip_reward: 10.0}
reward: {tracking: log, effort: residual, paired: true}   # -w e0 [log(1 + e / e0) - log(1 + e_base / e0)]
privileged_critic: true
critic_twin: true             # the critic also sees the twin's tracking errors minus the env's
n_timesteps: 55080000         # 1500 rollouts
seed: 100000
torch_threads: 2              # the updates use both cores (the env is idle during them)
numba_threads: 1
eval: {freq: 3672000, episodes: 16, seed: 900000}   # every 100 rollouts, 16 episodes per task
checkpoint_freq: 3672000
output: runs
