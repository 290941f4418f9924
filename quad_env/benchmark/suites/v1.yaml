# The quad_env benchmark suite, version 1: the ideal / paper track, held-out tasks under ideal sensing and
# actuation (plus three realistic ones). Scored, not ranked: the ranked suite is version 2 (v2.yaml).
#
#   python -m quad_env.leaderboard --suite v1                      # every entrant below, every task
#   python -m quad_env.leaderboard --suite v1 --controller geometric --model runs/ppo_residual/0
#
# The suite is versioned. Any change to the tasks, the episode length, the transient or the seeds is a new suite
# and must come with a new `version`. results.json stores a digest of the resolved tasks (quad_env.tasks.Task
# objects, not just this text, so editing a preset in code also counts as a change). The CLI will not merge
# results across versions, digests or run settings. Adding or editing entrants does not change the suite.
# Unknown keys are errors anywhere in this file.

version: "1"
suite: quad_so3_track  # name of the suite; results.json files merge only within one name and version
ranked: false  # the ideal / paper track: scored, not ranked (the ranked suite is v2.yaml, under real conditions)
description: >-
  Attitude tracking on SO(3) with payloads, modelling error and realism options; 12 held-out tasks, 32 episodes
  each, 10 s per episode.

# --- Episodes --------------------------------------------------------------------------------------------------------
episode_steps: 1000  # control steps per episode: 10 s at the default 10 ms control step (10 physics steps of 1 ms)
episodes: 32  # episodes per task, run as one QuadSO3TrackVectorEnv batch. 32 gives bootstrap CIs of the IQM that
              # separate the baselines; --episodes N gives a smaller run (never merged with this one)
transient: 1.0  # s. IAE is split into a transient part (t <= 1 s, recovery from the initial error) and a
                # tracking part (the rest); quad_env.evaluation.episode_metrics does the split

# --- Held-out seeds --------------------------------------------------------------------------------------------------
# Task k (0-based, in the order of `tasks` below) is reset with seed = heldout_seed + 1000 k, and env i of its
# batch gets heldout_seed + 1000 k + i (QuadSO3TrackVectorEnv seeds env i with s + i). So each task has its own
# block of 1000 seeds (episodes <= 1000 is enforced), and a --tasks subset uses the same seeds as the full run.
# Seed splits of the project (disjoint):
#   tuning (controller gains):  0 - 99,999
#   training (RL):              100,000 - 899,999
#   validation (model choice):  900,000 - 999,999
#   held out (this leaderboard): >= 10,000,000; nothing else may use them
# quad_env.leaderboard rejects a suite whose seeds would go below 10,000,000 (a ConfigError, a ValueError).
heldout_seed: 10000000

# --- Scores ----------------------------------------------------------------------------------------------------------
# Per task: score = IQM IAE (entrant) / IQM IAE (reference), so lower is better and 1 is the paper's controller;
# overall score = geometric mean over the tasks (every task weighs the same, whatever its IAE scale). Entrants are
# ranked by the overall score; privileged entrants are scored but shown apart and never ranked.
reference: pd_paper

# --- Tasks -----------------------------------------------------------------------------------------------------------
# Each task: `name`, `task` (a preset name of quad_env.tasks.PRESETS, or a mapping with "preset" plus overrides,
# exactly what quad_env.tasks.get_task takes) and optional `env` (keyword arguments of the env, e.g. max_torque in
# N m). The env defaults hold otherwise: max_torque 2 N m per axis, physics_dt 1 ms, control_dt 10 ms, termination at
# |Omega| > 30 rad/s or an attitude error above max_error_angle = pi/2 rad.
tasks:
  # No payload, exact model: random smooth references (|zeta| up to 0.8 rad per axis, rates up to 1.5 rad/s) and
  # an initial error up to 0.3 rad and 0.5 rad/s. How well a controller tracks when its model is right.
  - name: nominal
    task: nominal

  # The paper's Sim 3 boxes (Table I, eqs 24-30), fixed payloads with off-diagonal inertia the controller is not
  # told, here under random references and initial errors instead of the paper's single trajectory.
  - name: scenario1
    task: {preset: payload, payload: {kind: scenario, scenario: scenario1}}
  - name: scenario2
    task: {preset: payload, payload: {kind: scenario, scenario: scenario2}}
  - name: scenario3
    # scenario3_printed: the box behind the paper's printed DeltaJ3 (Table I's scenario-3 row disagrees with it;
    # see quad_env.inertia)
    task: {preset: payload, payload: {kind: scenario, scenario: scenario3_printed}}

  # A random 0.2 m box of 0-0.5 kg anywhere within 0.5 m of the centre, a new one per episode.
  - name: random_payload
    task: payload

  # Sloshing liquid whose centre of gravity spirals outwards (time-varying J, Jdot); the controller is told 0.8 J0
  # (the paper's modelling error, eq 71). The preset already has nominal_factor 0.8; it is written out here so
  # the suite says it.
  - name: liquid
    task: {preset: liquid, nominal_factor: 0.8}

  # The paper's Sim 2: pitch oscillating through 90 deg (gimbal lock of roll-pitch-yaw angles), random phase.
  - name: pitch90
    task: singular

  # |zeta_d| oscillating through pi, where the principal logarithm flips: any branch mistake shows up here.
  - name: through_pi
    task: through_pi

  # The hardest mix of the idealized plant: random box or liquid payload, plant inertia 0.9-1.3 x nominal (the
  # model can be off either way), faster and larger references, and large initial errors. The initial angle stays
  # at most 0.8 rad, well below the env's termination at max_error_angle = pi/2, so no episode starts lost.
  - name: hard_mix
    task:
      preset: full
      initial: {angle: [0.0, 0.8], rate: [0.0, 1.5]}  # rad, rad/s
      reference: {params: {max_angle: 1.2, max_rate: 2.5}}  # rad per axis, rad/s
      inertia_scale: [0.9, 1.3]

  # Rotor model (speed limits, 20 ms lag, small yaw authority), sensor noise and bias, 5 ms latency and
  # disturbance torques on top of random payloads (see the README's realism table).
  - name: realistic
    task: realistic
  # The same with a quarter of the default torque limit, 0.5 N m per axis: saturation becomes routine, and a
  # controller's behaviour at the limit counts.
  - name: realistic_torque_limited
    task: realistic
    env: {max_torque: 0.5}  # N m per axis
  # The realistic plant with the sloshing liquid (random mass, spiral, drift and slosh rate) and the 0.8 J0 model.
  - name: realistic_liquid
    task: {preset: realistic, payload: {kind: random_liquid}, nominal_factor: 0.8}

# --- Entrants --------------------------------------------------------------------------------------------------------
# Each entrant: `name`, `policy` ("module:attr": a class with from_env(env, **kwargs), or a factory
# callable(env, **kwargs) returning a policy), `kwargs`, optional `kwargs_file` (a YAML mapping of kwargs laid over
# `kwargs`; a relative path is relative to this file's directory; if the file is missing the entrant is skipped with
# a note, so the suite runs before tuning has) and optional `privileged: true` (the env is built with
# privileged=True, observing the plant's true inertia; such entrants are shown in a separate table, never ranked).
# "module:attr" strings are resolved when the CLI runs (quad_env never imports baselines itself).
entrants:
  # The seed paper's controller with its published gains (Sec. V): the reference of every score.
  - name: pd_paper
    policy: baselines.pd_compensator:PDCompensator
    kwargs: {eta: 8.0, xi: 1.0}  # rad/s, damping ratio
  # The same law with gains tuned on the tuning seeds (0-99,999) by baselines.tune (tuned/ beside this file).
  - name: pd_tuned
    policy: baselines.pd_compensator:PDCompensator
    kwargs: {}
    kwargs_file: tuned/pd_compensator.yaml

  # Roll-pitch-yaw PD (the paper's Sim 2 comparison), same natural frequency and damping as the paper's
  # controller. reference_branch small_roll reads the reference as the paper does: Euler angles continuous through
  # 90 deg pitch (see baselines.euler_pd). With the principal branch the exact feedback linearization cancels the
  # 1/cos(theta) terms and this controller ties the paper's on pitch90; with small_roll it cannot follow the
  # reference past 90 deg, which is the paper's point.
  - name: euler_pd
    policy: baselines.euler_pd:EulerPD
    kwargs: {eta: 8.0, xi: 1.0, reference_branch: small_roll}

  # Lee, Leok & McClamroch (2010) geometric controller with their published gains (for their J; scaled with the
  # trace of the nominal inertia, baselines.geometric).
  - name: geometric
    policy: baselines.geometric:GeometricLee
    kwargs: {k_R: 8.81, k_Omega: 2.54, scale_with_inertia: true}
  - name: geometric_tuned
    policy: baselines.geometric:GeometricLee
    kwargs: {}
    kwargs_file: tuned/geometric.yaml

  # Inertia-adaptive geometric controller (robust baseline for the unknown inertia), the module's default gains.
  - name: adaptive
    policy: baselines.adaptive:AdaptiveGeometric
    kwargs: {}
  - name: adaptive_tuned
    policy: baselines.adaptive:AdaptiveGeometric
    kwargs: {}
    kwargs_file: tuned/adaptive.yaml

  # No torque at all: the lower bound (drift with the initial rates). Every controller must beat it everywhere.
  - name: zero_torque
    policy: baselines.trivial:ZeroTorque
    kwargs: {}

  # Privileged: the paper's law with the plant's true inertia instead of the nominal one. An upper bound on what
  # exact inertia knowledge buys this law; not ranked.
  - name: pd_true_inertia
    policy: baselines.pd_compensator:PDCompensator
    kwargs: {eta: 8.0, xi: 1.0, use_true_inertia: true}
    privileged: true
