# Gains of baselines.pd_compensator:PDCompensator, tuned by baselines.tune on the tuning seeds:
# the kwargs_file of the leaderboard entrant pd_integral_tuned. Objective (leaderboard score vs pd_paper):
# published 0.968438 -> tuned 0.540061. Regenerate with the command below.
#
# --- metadata (YAML after stripping '# '; baselines.tune.read_metadata) ---
# tuned_by: baselines.tune
# controller: pd_integral
# policy: baselines.pd_compensator:PDCompensator
# policy_source_sha256: f36af799c2551c57
# kwargs_file_of: pd_integral_tuned
# published_entrant: pd_integral
# objective: 'leaderboard overall score: geometric mean over the tasks of exp(IQM of the per-episode log(IAE / IAE
#   of pd_paper)) (lower is better; 1 = the reference), on the tuning seeds below'
# objective_published: 0.968438
# objective_tuned: 0.540061
# gains_published: {eta: 8.0, xi: 1.0, ki: 4.0, integral_bound_roll_pitch: 0.1, integral_bound_yaw: 0.01}
# gains_tuned: {eta: 7.727, xi: 1.869, ki: 9.424, integral_bound_roll_pitch: 1.612, integral_bound_yaw: 0.009327}
# scores_published: {nominal: 0.998557, payload: 1.00554, pickup: 0.989988, drop: 1.0, slosh: 1.00141, rotor_fault: 0.875369,
#   gust: 0.875875, torque_limited: 1.00193, transport: 0.979857}
# scores_tuned: {nominal: 0.601623, payload: 0.413306, pickup: 0.938165, drop: 0.998309, slosh: 0.503555, rotor_fault: 0.111378,
#   gust: 0.541359, torque_limited: 0.877313, transport: 0.630026}
# bounds:
#   eta: [2.0, 40.0]
#   xi: [0.3, 3.0]
#   ki: [0.5, 40.0]
#   integral_bound_roll_pitch: [0.02, 2.0]
#   integral_bound_yaw: [0.001, 0.1]
# units: {eta: rad/s, ki: 1/s, integral_bound_roll_pitch: N m, integral_bound_yaw: N m}
# sets: {integral_bound_roll_pitch: 'integral_bound[0, 1]', integral_bound_yaw: 'integral_bound[2]'}
# method: scipy.optimize.minimize Nelder-Mead in log-gain space from the published gains, initial simplex +35 % per
#   gain, x4 on integral_bound_roll_pitch, x2 on integral_bound_yaw, bounds clipped, gains rounded to 4 significant
#   digits, best evaluated point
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
# date: '2026-12-25T00:41:10+00:00'
# command: python -m baselines.tune --suite v3 --controller pd_observer pd_observer_filtered pd_integral geometric_observer
#   geometric_integral --episodes 8 --steps 1000 --budget 80 --out results/tuned_v3
# wall_time_s: 313.3
# --- end metadata ---

eta: 7.727
xi: 1.869
ki: 9.424
integral_bound:
- 1.612
- 1.612
- 0.009327
