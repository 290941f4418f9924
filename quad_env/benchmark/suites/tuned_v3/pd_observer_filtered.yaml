# Gains of baselines.pd_compensator:PDCompensator, tuned by baselines.tune on the tuning seeds:
# the kwargs_file of the leaderboard entrant pd_observer_filtered_tuned. Objective (leaderboard score vs pd_paper):
# published 1.04071 -> tuned 0.538893. Regenerate with the command below.
#
# --- metadata (YAML after stripping '# '; baselines.tune.read_metadata) ---
# tuned_by: baselines.tune
# controller: pd_observer_filtered
# policy: baselines.pd_compensator:PDCompensator
# policy_source_sha256: f36af799c2551c57
# kwargs_file_of: pd_observer_filtered_tuned
# published_entrant: pd_observer_filtered
# objective: 'leaderboard overall score: geometric mean over the tasks of exp(IQM of the per-episode log(IAE / IAE
#   of pd_paper)) (lower is better; 1 = the reference), on the tuning seeds below'
# objective_published: 1.04071
# objective_tuned: 0.538893
# gains_published: {eta: 8.0, xi: 1.0, observer_bandwidth: 4.0, observer_bound_roll_pitch: 0.1, observer_bound_yaw: 0.01,
#   attitude_cutoff: 10.0, rate_cutoff: 40.0}
# gains_tuned: {eta: 11.58, xi: 2.683, observer_bandwidth: 1.44, observer_bound_roll_pitch: 1.527, observer_bound_yaw: 0.001392,
#   attitude_cutoff: 13.93, rate_cutoff: 259.9}
# scores_published: {nominal: 1.09507, payload: 1.08038, pickup: 1.05512, drop: 1.03859, slosh: 1.06238, rotor_fault: 1.01383,
#   gust: 0.988825, torque_limited: 1.04485, transport: 0.992672}
# scores_tuned: {nominal: 0.605056, payload: 0.437737, pickup: 1.03815, drop: 0.993375, slosh: 0.509765, rotor_fault: 0.0945533,
#   gust: 0.534855, torque_limited: 0.887726, transport: 0.613168}
# bounds:
#   eta: [2.0, 40.0]
#   xi: [0.3, 3.0]
#   observer_bandwidth: [0.5, 50.0]
#   observer_bound_roll_pitch: [0.02, 2.0]
#   observer_bound_yaw: [0.001, 0.1]
#   attitude_cutoff: [1.0, 100.0]
#   rate_cutoff: [4.0, 400.0]
# units: {eta: rad/s, observer_bandwidth: rad/s, observer_bound_roll_pitch: N m, observer_bound_yaw: N m, attitude_cutoff: rad/s,
#   rate_cutoff: rad/s}
# sets: {observer_bound_roll_pitch: 'observer_bound[0, 1]', observer_bound_yaw: 'observer_bound[2]', attitude_cutoff: attitude_filter.attitude_cutoff,
#   rate_cutoff: attitude_filter.rate_cutoff}
# method: scipy.optimize.minimize Nelder-Mead in log-gain space from the published gains, initial simplex +35 % per
#   gain, x4 on observer_bound_roll_pitch, x2 on observer_bound_yaw, x2 on attitude_cutoff, x2 on rate_cutoff, bounds
#   clipped, gains rounded to 4 significant digits, best evaluated point
# budget: 80
# evaluations: 80
# stopped: budget of 80 evaluations spent
# suite: {name: quad_so3_track, version: '3', digest: 40626d330df7a8e2, file: /work/main/quad_env/benchmark/suites/v3.yaml}
# reference: pd_paper
# tasks: [nominal, payload, pickup, drop, slosh, rotor_fault, gust, torque_limited, transport]
# episodes: 8
# steps: 1000
# transient_s: 1.0
# seed_offset: 0
# seed_rule: task k (suite index) resets with seed_offset + 1000 k; env i gets that + i
# seeds:
#   nominal: [0, 7]
#   payload: [1000, 1007]
#   pickup: [2000, 2007]
#   drop: [3000, 3007]
#   slosh: [4000, 4007]
#   rotor_fault: [5000, 5007]
#   gust: [6000, 6007]
#   torque_limited: [7000, 7007]
#   transport: [8000, 8007]
# date: '2026-12-25T00:35:57+00:00'
# command: python -m baselines.tune --suite v3 --controller pd_observer pd_observer_filtered pd_integral geometric_observer
#   geometric_integral --episodes 8 --steps 1000 --budget 80 --out results/tuned_v3
# wall_time_s: 479.3
# --- end metadata ---

eta: 11.58
xi: 2.683
observer_bandwidth: 1.44
observer_bound:
- 1.527
- 1.527
- 0.001392
attitude_filter:
  attitude_cutoff: 13.93
  rate_cutoff: 259.9
