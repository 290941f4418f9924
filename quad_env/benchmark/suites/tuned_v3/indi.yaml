# Gains of baselines.indi:INDI, tuned by baselines.tune on the tuning seeds:
# the kwargs_file of the leaderboard entrant indi_tuned. Objective (leaderboard score vs pd_paper):
# published 0.889913 -> tuned 0.560353. Regenerate with the command below.
#
# --- metadata (YAML after stripping '# '; baselines.tune.read_metadata) ---
# tuned_by: baselines.tune
# controller: indi
# policy: baselines.indi:INDI
# policy_source_sha256: 6e77a78c5978631b
# kwargs_file_of: indi_tuned
# published_entrant: indi
# objective: 'leaderboard overall score: geometric mean over the tasks of exp(IQM of the per-episode log(IAE / IAE
#   of pd_paper)) (lower is better; 1 = the reference), on the tuning seeds below'
# objective_published: 0.889913
# objective_tuned: 0.560353
# gains_published: {eta: 8.0, xi: 1.0, filter_cutoff: 40.0, actuator_time_constant: 0.02, yaw_authority: 0.03}
# gains_tuned: {eta: 6.224, xi: 1.536, filter_cutoff: 40.4, actuator_time_constant: 0.0155, yaw_authority: 0.05728}
# scores_published: {nominal: 1.04343, payload: 1.08034, pickup: 1.12752, drop: 1.43035, slosh: 1.29448, rotor_fault: 0.13008,
#   gust: 1.17913, torque_limited: 1.27911, transport: 0.758162}
# scores_tuned: {nominal: 0.626842, payload: 0.41386, pickup: 0.922437, drop: 1.07003, slosh: 0.526907, rotor_fault: 0.108558,
#   gust: 0.634919, torque_limited: 0.92952, transport: 0.630138}
# bounds:
#   eta: [2.0, 40.0]
#   xi: [0.3, 3.0]
#   filter_cutoff: [4.0, 150.0]
#   actuator_time_constant: [0.002, 0.1]
#   yaw_authority: [0.005, 0.1]
# units: {eta: rad/s, filter_cutoff: rad/s, actuator_time_constant: s, yaw_authority: N m}
# sets: {}
# method: scipy.optimize.minimize Nelder-Mead in log-gain space from the published gains, initial simplex +35 % per
#   gain, x2 on filter_cutoff, x2 on actuator_time_constant, x2 on yaw_authority, bounds clipped, gains rounded to
#   4 significant digits, best evaluated point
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
# date: '2026-12-25T01:04:25+00:00'
# command: python -m baselines.tune --suite v3 --controller indi --episodes 8 --steps 1000 --budget 80 --out results/tuned_v3
# wall_time_s: 115.8
# --- end metadata ---

eta: 6.224
xi: 1.536
filter_order: 2
filter_cutoff: 40.4
actuator_time_constant: 0.0155
yaw_cutoff: 2.0
yaw_authority: 0.05728
