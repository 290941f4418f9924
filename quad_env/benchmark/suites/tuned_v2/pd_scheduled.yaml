# Gains of baselines.scheduled:ScheduledPD, tuned by baselines.tune on the tuning seeds:
# the kwargs_file of the leaderboard entrant pd_scheduled_tuned. Objective (leaderboard score vs pd_paper):
# published 1.00001 -> tuned 0.783246. Regenerate with the command below.
#
# --- metadata (YAML after stripping '# '; baselines.tune.read_metadata) ---
# tuned_by: baselines.tune
# controller: pd_scheduled
# policy: baselines.scheduled:ScheduledPD
# policy_source_sha256: 595a858818b079ce
# kwargs_file_of: pd_scheduled_tuned
# published_entrant: pd_scheduled
# objective: 'leaderboard overall score: geometric mean over the tasks of exp(IQM of the per-episode log(IAE / IAE
#   of pd_paper)) (lower is better; 1 = the reference), on the tuning seeds below'
# objective_published: 1.00001
# objective_tuned: 0.783246
# gains_published: {eta_high: 24.0, eta_low: 6.0, xi: 1.0, attitude_noise_ref: 0.001, rate_noise_ref: 0.004}
# gains_tuned: {eta_high: 35.75, eta_low: 13.6, xi: 2.435, attitude_noise_ref: 0.0002695, rate_noise_ref: 0.004252}
# scores_published: {nominal: 0.845743, payload: 0.737865, pickup: 0.797916, drop: 0.953244, slosh: 0.822583, rotor_fault: 2.28423,
#   gust: 1.00477, torque_limited: 0.941037, transport: 1.186}
# scores_tuned: {nominal: 0.926025, payload: 0.701288, pickup: 1.13861, drop: 1.03836, slosh: 0.863094, rotor_fault: 0.233128,
#   gust: 1.01807, torque_limited: 1.00264, transport: 0.703501}
# bounds:
#   eta_high: [8.0, 60.0]
#   eta_low: [2.0, 16.0]
#   xi: [0.3, 3.0]
#   attitude_noise_ref: [0.0001, 0.01]
#   rate_noise_ref: [0.0004, 0.04]
# units: {eta_high: rad/s, eta_low: rad/s, attitude_noise_ref: rad, rate_noise_ref: rad/s}
# method: scipy.optimize.minimize Nelder-Mead in log-gain space from the published gains, initial simplex +35 % per
#   gain, bounds clipped, gains rounded to 4 significant digits, best evaluated point
# budget: 60
# evaluations: 60
# stopped: budget of 60 evaluations spent
# suite: {name: quad_so3_track, version: '2', digest: 8f2fe09712751db9, file: /work/main/quad_env/benchmark/suites/v2.yaml}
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
# date: '2026-12-17T14:15:15+00:00'
# command: python -m baselines.tune --suite v2 --controller pd_integral geometric_integral pd_observer geometric_observer
#   pd_scheduled --episodes 8 --steps 1000 --out results/tuned_v2
# wall_time_s: 514.1
# --- end metadata ---

eta_high: 35.75
eta_low: 13.6
xi: 2.435
attitude_noise_ref: 0.0002695
rate_noise_ref: 0.004252
