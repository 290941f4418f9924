# Gains of baselines.pd_compensator:PDCompensator, tuned by baselines.tune on the tuning seeds:
# the kwargs_file of the leaderboard entrant pd_integral_tuned. Objective (leaderboard score vs pd_paper):
# published 0.965252 -> tuned 0.769908. Regenerate with the command below.
#
# --- metadata (YAML after stripping '# '; baselines.tune.read_metadata) ---
# tuned_by: baselines.tune
# controller: pd_integral
# policy: baselines.pd_compensator:PDCompensator
# policy_source_sha256: f5545189fdc5cad1
# kwargs_file_of: pd_integral_tuned
# published_entrant: pd_integral
# objective: 'leaderboard overall score: geometric mean over the tasks of exp(IQM of the per-episode log(IAE / IAE
#   of pd_paper)) (lower is better; 1 = the reference), on the tuning seeds below'
# objective_published: 0.965252
# objective_tuned: 0.769908
# gains_published: {eta: 8.0, xi: 1.0, ki: 4.0}
# gains_tuned: {eta: 12.39, xi: 2.346, ki: 1.72}
# scores_published: {nominal: 0.99915, payload: 1.00173, pickup: 0.994423, drop: 0.999992, slosh: 0.998377, rotor_fault: 0.784951,
#   gust: 0.958603, torque_limited: 1.00055, transport: 0.972315}
# scores_tuned: {nominal: 0.917466, payload: 0.636975, pickup: 1.16252, drop: 1.03279, slosh: 0.82685, rotor_fault: 0.245144,
#   gust: 0.976409, torque_limited: 0.987324, transport: 0.693244}
# bounds:
#   eta: [2.0, 40.0]
#   xi: [0.3, 3.0]
#   ki: [0.5, 40.0]
# units: {eta: rad/s, ki: 1/s}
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
# date: '2026-12-17T13:55:08+00:00'
# command: python -m baselines.tune --suite v2 --controller pd_integral geometric_integral pd_observer geometric_observer
#   pd_scheduled --episodes 8 --steps 1000 --out results/tuned_v2
# wall_time_s: 210.1
# --- end metadata ---

eta: 12.39
xi: 2.346
ki: 1.72
integral_bound:
- 0.1
- 0.1
- 0.01
