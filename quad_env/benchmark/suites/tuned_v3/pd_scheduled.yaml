# Gains of baselines.scheduled:ScheduledPD, tuned by baselines.tune on the tuning seeds:
# the kwargs_file of the leaderboard entrant pd_scheduled_tuned. Objective (leaderboard score vs pd_paper):
# published 0.969996 -> tuned 0.602598. Regenerate with the command below.
#
# --- metadata (YAML after stripping '# '; baselines.tune.read_metadata) ---
# tuned_by: baselines.tune
# controller: pd_scheduled
# policy: baselines.scheduled:ScheduledPD
# policy_source_sha256: 66e50b04445c3f04
# kwargs_file_of: pd_scheduled_tuned
# published_entrant: pd_scheduled
# objective: 'leaderboard overall score: geometric mean over the tasks of exp(IQM of the per-episode log(IAE / IAE
#   of pd_paper)) (lower is better; 1 = the reference), on the tuning seeds below'
# objective_published: 0.969996
# objective_tuned: 0.602598
# gains_published: {eta_high: 24.0, eta_low: 6.0, xi: 1.0, attitude_noise_ref: 0.001, rate_noise_ref: 0.004}
# gains_tuned: {eta_high: 16.03, eta_low: 13.46, xi: 3.0, attitude_noise_ref: 0.0001977, rate_noise_ref: 0.005757}
# scores_published: {nominal: 0.702348, payload: 0.765807, pickup: 0.782741, drop: 0.918098, slosh: 0.82474, rotor_fault: 2.07972,
#   gust: 1.05619, torque_limited: 0.910285, transport: 1.19263}
# scores_tuned: {nominal: 0.615351, payload: 0.472625, pickup: 1.06268, drop: 1.00258, slosh: 0.537423, rotor_fault: 0.183032,
#   gust: 0.596697, torque_limited: 0.895283, transport: 0.643475}
# bounds:
#   eta_high: [8.0, 60.0]
#   eta_low: [2.0, 16.0]
#   xi: [0.3, 3.0]
#   attitude_noise_ref: [0.0001, 0.01]
#   rate_noise_ref: [0.0004, 0.04]
# units: {eta_high: rad/s, eta_low: rad/s, attitude_noise_ref: rad, rate_noise_ref: rad/s}
# sets: {}
# method: scipy.optimize.minimize Nelder-Mead in log-gain space from the published gains, initial simplex +35 % per
#   gain, bounds clipped, gains rounded to 4 significant digits, best evaluated point
# budget: 60
# evaluations: 60
# stopped: budget of 60 evaluations spent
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
# date: '2026-12-25T00:45:45+00:00'
# command: python -m baselines.tune --suite v3 --controller pd_compensator geometric adaptive pd_scheduled --episodes
#   8 --steps 1000 --budget 60 --out results/tuned_v3
# wall_time_s: 597.7
# --- end metadata ---

eta_high: 16.03
eta_low: 13.46
xi: 3.0
attitude_noise_ref: 0.0001977
rate_noise_ref: 0.005757
