# The quad_env benchmark suite, version 3: held-out tasks under real sensing and actuation, with changes within the
# episode. The ranked suite (the default of python -m quad_env.leaderboard); version 2 (v2.yaml) is the same tasks
# on other held-out seeds, unranked, and version 1 (v1.yaml) the unranked ideal / paper track.
#
#   python -m quad_env.leaderboard                      # every entrant below, every task
#   python -m quad_env.leaderboard --controller geometric --model runs/ppo_residual/0
#
# Any change to the tasks, the episode length, the transient or the seeds is a new suite and must come with a new
# `version`; results.json stores a digest of the resolved tasks, and the CLI never merges results across versions,
# digests or run settings. Adding or editing entrants does not change the suite. Unknown keys are errors.

version: "3"
suite: quad_so3_track  # results.json files merge only within one name and version
description: >-
  Attitude tracking on SO(3) under real sensing and actuation (rotor lag and limits, sensor noise and bias,
  latency, external torques, each drawn per episode), with payloads picked up or dropped, liquid that starts to
  slosh, a rotor that loses efficiency and a gust within the episode; 9 held-out tasks, 32 episodes each, 10 s per episode.
ranked: true

# --- Episodes --------------------------------------------------------------------------------------------------------
episode_steps: 1000  # control steps per episode: 10 s at the default 10 ms control step (10 physics steps of 1 ms)
episodes: 32  # episodes per task, one QuadSO3TrackVectorEnv batch; --episodes N gives a smaller run (never merged)
physics_dt: 0.001  # s, every task's physics step: RKMK4 substeps of 1 ms (the env's default; a suite's own choice)
transient: 1.0  # s. The IAE is split into a transient part (the first second after the reset and the first second
                # after each event within the episode) and a tracking part (the rest)

# --- Held-out seeds --------------------------------------------------------------------------------------------------
# Task k (0-based, in the order of `tasks`) is reset with seed = heldout_seed + 1000 k; env i of its batch gets that
# + i. Seed splits of the project (disjoint): tuning 0 - 99,999; training 100,000 - 899,999; validation
# 900,000 - 999,999; held out >= 10,000,000 (version 1 uses 10,000,000 - 10,011,999, version 2 20,000,000 -
# 20,008,031; this version starts at 30,000,000).
heldout_seed: 30000000

# --- Scores ----------------------------------------------------------------------------------------------------------
# Paired: every entrant runs the same episodes. Per task, the score is exp(IQM over episodes of log(IAE / IAE of the
# reference on the same episode)), with a bootstrap 95% CI; overall, exp(mean over tasks of those), with a stratified
# bootstrap CI; the same for the transient and the tracking IAE. An entrant beats another where the CI of their
# paired ratio excludes 1.
reference: pd_paper

# --- Tasks -----------------------------------------------------------------------------------------------------------
# Every task builds on the preset `real` (quad_env.tasks.PRESETS): the rotor model (speed limits, a lag of
# 10-40 ms drawn per episode), sensor noise (attitude 0.0005-0.01 rad, rates 0.002-0.04 rad/s per axis, drawn per
# episode) and biases (up to 0.01 rad and 0.02 rad/s), 0-8 ms of latency (per episode), a constant torque up to
# 0.02 N m, sines up to 0.01 N m and random pulses up to 0.2 N m (a tenth of each about yaw), plant inertia
# 1-1.25 x nominal, smooth random references (mostly roll and pitch) and an initial error up to 0.3 rad, 0.5 rad/s.
# The mixer is a flight controller's: thrust per rotor, yaw low-passed at 2 Hz and given the lowest priority
# (quad_env.tasks.ActuatorModel).
# So no single fixed gain is right for every episode. Events happen at a time uniform in the range given.
tasks:
  # The real conditions alone.
  - name: nominal
    task: real

  # A random 0.2 m box of 0-0.5 kg within 0.5 m of the centre, carried the whole episode.
  - name: payload
    task: {preset: real, payload: {kind: random_box}}

  # The box is grasped at 2-8 s: the inertia steps up, the angular momentum is conserved and the rates jump.
  - name: pickup
    task: {preset: real, payload: {kind: random_box, change: pickup, change_time: [2.0, 8.0]}}

  # The box is let go at 2-8 s: the rates stay, the box leaves with its share of the angular momentum and the
  # inertia steps down to the body's own.
  - name: drop
    task: {preset: real, payload: {kind: random_box, change: drop, change_time: [2.0, 8.0]}}

  # A liquid at rest starts to slosh at 2-6 s (its centre of gravity spirals out: J and its rate change); the
  # controller is told 0.8 J0 (the paper's modelling error, eq 71).
  - name: slosh
    task: {preset: real, payload: {kind: random_liquid, slosh_start: [2.0, 6.0]}, nominal_factor: 0.8}

  # One rotor loses 20-30% of its efficiency at 2-8 s. The mixer does not know, so holding the attitude takes a
  # roll or pitch command of 0.8-1.2 N m (about d (1 - e) m g / 2 / (1 + e) for efficiency e); from a loss of
  # about 35% on the published controllers lose episodes, and above 45% it would take more than the 2 N m limit.
  - name: rotor_fault
    task: {preset: real, actuator: {fault_loss: [0.2, 0.3], fault_time: [2.0, 8.0]}}

  # A gust: the external torque steps by 0.05-0.2 N m at 2-8 s and stays (its direction drawn with a tenth of the
  # weight about yaw, its magnitude as drawn).
  - name: gust
    task: {preset: real, disturbance: {gust_magnitude: [0.05, 0.2], gust_time: [2.0, 8.0]}}

  # A quarter of the default torque limit, 0.5 N m per axis, with random box or liquid payloads: saturation is
  # routine, and a controller's behaviour at the limit counts.
  - name: torque_limited
    task: {preset: real, payload: {kind: random, mass: [0.0, 0.3]}}
    env: {max_torque: 0.5}  # N m per axis

  # Transport: a box picked up at 2-5 s, a rotor fault at 4-8 s and a gust at 3-8 s in one episode, with faster,
  # larger references.
  - name: transport
    task:
      preset: real
      payload: {kind: random_box, change: pickup, change_time: [2.0, 5.0]}
      actuator: {fault_loss: [0.2, 0.3], fault_time: [4.0, 8.0]}
      disturbance: {gust_magnitude: [0.05, 0.2], gust_time: [3.0, 8.0]}
      reference: {params: {max_angle: 0.8, max_rate: 1.5}}  # rad per axis, rad/s

# --- Entrants --------------------------------------------------------------------------------------------------------
# As in v1.yaml: `name`, `policy` ("module:attr"), `kwargs`, optional `kwargs_file` (relative to this file; a
# missing one skips the entrant with a note) and `privileged`. The tuned gains of this version are in tuned_v3/,
# found by python -m baselines.tune --suite <this file> on the tuning seeds.
entrants:
  # The seed paper's controller with its published gains (Sec. V): the reference of every score.
  - name: pd_paper
    policy: baselines.pd_compensator:PDCompensator
    kwargs: {eta: 8.0, xi: 1.0}  # rad/s, damping ratio
  - name: pd_tuned
    policy: baselines.pd_compensator:PDCompensator
    kwargs: {}
    kwargs_file: tuned_v3/pd_compensator.yaml

  # Roll-pitch-yaw PD (the paper's Sim 2 comparison), the paper's natural frequency and damping.
  - name: euler_pd
    policy: baselines.euler_pd:EulerPD
    kwargs: {eta: 8.0, xi: 1.0, reference_branch: small_roll}

  # Lee, Leok & McClamroch (2010), their published gains scaled with the trace of the nominal inertia.
  - name: geometric
    policy: baselines.geometric:GeometricLee
    kwargs: {k_R: 8.81, k_Omega: 2.54, scale_with_inertia: true}
  - name: geometric_tuned
    policy: baselines.geometric:GeometricLee
    kwargs: {}
    kwargs_file: tuned_v3/geometric.yaml

  # Inertia-adaptive geometric controller.
  - name: adaptive
    policy: baselines.adaptive:AdaptiveGeometric
    kwargs: {}
  - name: adaptive_tuned
    policy: baselines.adaptive:AdaptiveGeometric
    kwargs: {}
    kwargs_file: tuned_v3/adaptive.yaml

  # Integral action and a disturbance observer (baselines.integral), which remove a constant torque bias (an
  # off-centre payload, a weak rotor, a gust) that leaves the controllers above with a steady error. The published
  # bounds are low about yaw, where the rotors' authority is only about 0.034 N m; the tuned ones are searched.
  - name: pd_integral
    policy: baselines.pd_compensator:PDCompensator
    kwargs: {eta: 8.0, xi: 1.0, ki: 4.0, integral_bound: [0.1, 0.1, 0.01]}  # rad/s, -, 1/s, N m per axis
  - name: pd_integral_tuned
    policy: baselines.pd_compensator:PDCompensator
    kwargs: {}
    kwargs_file: tuned_v3/pd_integral.yaml
  - name: pd_observer
    policy: baselines.pd_compensator:PDCompensator
    kwargs: {eta: 8.0, xi: 1.0, observer_bandwidth: 4.0, observer_bound: [0.1, 0.1, 0.01]}  # rad/s, N m per axis
  - name: pd_observer_tuned
    policy: baselines.pd_compensator:PDCompensator
    kwargs: {}
    kwargs_file: tuned_v3/pd_observer.yaml
  # The observer with the complementary filter on SO(3) between the sensors and the law (baselines.filters).
  - name: pd_observer_filtered
    policy: baselines.pd_compensator:PDCompensator
    kwargs: {eta: 8.0, xi: 1.0, observer_bandwidth: 4.0, observer_bound: [0.1, 0.1, 0.01],
             attitude_filter: {attitude_cutoff: 10.0, rate_cutoff: 40.0}}  # rad/s
  - name: pd_observer_filtered_tuned
    policy: baselines.pd_compensator:PDCompensator
    kwargs: {}
    kwargs_file: tuned_v3/pd_observer_filtered.yaml
  - name: geometric_integral
    policy: baselines.geometric:GeometricLee
    kwargs: {k_R: 8.81, k_Omega: 2.54, scale_with_inertia: true, ki: 4.0, integral_bound: [0.1, 0.1, 0.01]}
  - name: geometric_integral_tuned
    policy: baselines.geometric:GeometricLee
    kwargs: {}
    kwargs_file: tuned_v3/geometric_integral.yaml
  - name: geometric_observer
    policy: baselines.geometric:GeometricLee
    kwargs: {k_R: 8.81, k_Omega: 2.54, scale_with_inertia: true, observer_bandwidth: 4.0,
             observer_bound: [0.1, 0.1, 0.01]}
  - name: geometric_observer_tuned
    policy: baselines.geometric:GeometricLee
    kwargs: {}
    kwargs_file: tuned_v3/geometric_observer.yaml

  # Incremental nonlinear dynamic inversion (baselines.indi; Smeur, Chu & de Croon 2016): the torque that produced
  # the measured angular acceleration plus J0 times the change wanted, with an attitude loop on SO(3); filter
  # (order, rad/s), actuator model (s, Hz) and yaw clip (N m) as the real preset's vehicle.
  - name: indi
    policy: baselines.indi:INDI
    kwargs: {eta: 8.0, xi: 1.0, filter_order: 2, filter_cutoff: 40.0, actuator_time_constant: 0.02, yaw_cutoff: 2.0,
             yaw_authority: 0.03}
  - name: indi_tuned
    policy: baselines.indi:INDI
    kwargs: {}
    kwargs_file: tuned_v3/indi.yaml

  # Linear MPC on the paper's moving operating point (baselines.mpc): the linearization of eqs 45-50 at each step,
  # a horizon of 10 steps, the torque limit as a constraint (OSQP), the observer's estimate as a known input.
  - name: mpc
    policy: baselines.mpc:MPC
    kwargs: {horizon: 10, eta: 8.0, xi: 1.0, observer_bandwidth: 4.0, observer_bound: [0.1, 0.1, 0.01]}
  - name: mpc_tuned
    policy: baselines.mpc:MPC
    kwargs: {}
    kwargs_file: tuned_v3/mpc.yaml

  # The noise-scheduled PD (baselines.scheduled): the paper's law with its gain moved between eta_high and eta_low
  # on the sensor noise it measures, episode by episode: the hand-written rule a learned controller must beat.
  - name: pd_scheduled
    policy: baselines.scheduled:ScheduledPD
    kwargs: {}
  - name: pd_scheduled_tuned
    policy: baselines.scheduled:ScheduledPD
    kwargs: {}
    kwargs_file: tuned_v3/pd_scheduled.yaml

  # No torque at all: the lower bound. Every controller must beat it everywhere.
  - name: zero_torque
    policy: baselines.trivial:ZeroTorque
    kwargs: {}

  # Privileged, not ranked: the paper's law and the tuned MPC with the plant's true inertia; the tuned MPC that
  # knows the external torque too (its observer then estimates what is left); the tuned INDI with the true inertia,
  # and with the rotors' true efficiencies (the true control effectiveness).
  - name: pd_true_inertia
    policy: baselines.pd_compensator:PDCompensator
    kwargs: {eta: 8.0, xi: 1.0, use_true_inertia: true}
    privileged: true
  - name: mpc_true_inertia
    policy: baselines.mpc:MPC
    kwargs: {use_true_inertia: true}
    kwargs_file: tuned_v3/mpc.yaml
    privileged: true
  - name: mpc_true_plant
    policy: baselines.mpc:MPC
    kwargs: {use_true_inertia: true, known_disturbance: true}
    kwargs_file: tuned_v3/mpc.yaml
    privileged: true
  - name: indi_true_inertia
    policy: baselines.indi:INDI
    kwargs: {use_true_inertia: true}
    kwargs_file: tuned_v3/indi.yaml
    privileged: true
  - name: indi_true_effectiveness  # indi_tuned knowing the rotors' efficiencies: the true control effectiveness
    policy: baselines.indi:INDI
    kwargs: {use_true_effectiveness: true}
    kwargs_file: tuned_v3/indi.yaml
    privileged: true

# --- Oracle ----------------------------------------------------------------------------------------------------------
# The headroom: per episode, the best IAE of the paper's law over the constant settings below, chosen knowing the
# outcome (quad_env.benchmark.oracle). Scored like an entrant and shown as a privileged row, never ranked; each
# entrant's share of the headroom, log(entrant / reference) / log(oracle / reference), is reported per task and
# overall. The data is computed by `python -m quad_env.benchmark.oracle --suite v3` and shipped in oracle_v3.json,
# keyed by this suite's digest and the family's.
oracle:
  name: oracle
  policy: baselines.pd_compensator:PDCompensator
  grid:
    eta: [6.0, 8.0, 10.0, 12.5, 15.0, 20.0, 25.0]  # rad/s
    xi: [1.5, 2.3, 3.0]
    observer:  # off; on, slow with a low roll-pitch bound, or fast with the torque limit as its bound (rad/s, N m)
      - {}
      - {observer_bandwidth: 4.0, observer_bound: [0.3, 0.3, 0.005]}
      - {observer_bandwidth: 20.0, observer_bound: [2.0, 2.0, 0.002]}
    filter:  # off; the complementary filter on SO(3) (baselines.filters), its default cutoffs
      - {}
      - {attitude_filter: {attitude_cutoff: 10.0, rate_cutoff: 40.0}}
  settings: 126  # the cost: 7 x 3 x 3 x 2 settings, each flying every episode of every task
  data: oracle_v3.json
