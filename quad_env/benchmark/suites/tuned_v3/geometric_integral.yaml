# Gains of baselines.geometric:GeometricLee, tuned by baselines.tune on the tuning seeds:
# the kwargs_file of the leaderboard entrant geometric_integral_tuned. Objective (leaderboard score vs pd_paper):
# published 0.770034 -> tuned 0.538119. Regenerate with the command below.
#
# --- metadata (YAML after stripping '# '; baselines.tune.read_metadata) ---
# tuned_by: baselines.tune
# controller: geometric_integral
# policy: baselines.geometric:GeometricLee
# policy_source_sha256: fee6952d06397106
# kwargs_file_of: geometric_integral_tuned
# published_entrant: geometric_integral
# objective: 'leaderboard overall score: geometric mean over the tasks of exp(IQM of the per-episode log(IAE / IAE
#   of pd_paper)) (lower is better; 1 = the reference), on the tuning seeds below'
# objective_published: 0.770034
# objective_tuned: 0.538119
# gains_published: {k_R: 8.81, k_Omega: 2.54, ki: 4.0, integral_bound_roll_pitch: 0.1, integral_bound_yaw: 0.01}
# gains_tuned: {k_R: 6.576, k_Omega: 3.335, ki: 5.218, integral_bound_roll_pitch: 1.703, integral_bound_yaw: 0.002467}
# scores_published: {nominal: 0.808624, payload: 0.796269, pickup: 0.911485, drop: 0.978104, slosh: 0.802857, rotor_fault: 0.345966,
#   gust: 0.712816, torque_limited: 0.97641, transport: 0.857766}
# scores_tuned: {nominal: 0.598918, payload: 0.371816, pickup: 0.991055, drop: 1.02065, slosh: 0.486852, rotor_fault: 0.107133,
#   gust: 0.559301, torque_limited: 0.908579, transport: 0.633736}
# bounds:
#   k_R: [1.0, 100.0]
#   k_Omega: [0.3, 30.0]
#   ki: [0.5, 40.0]
#   integral_bound_roll_pitch: [0.02, 2.0]
#   integral_bound_yaw: [0.001, 0.1]
# units: {k_R: N m, k_Omega: N m s, ki: 1/s, integral_bound_roll_pitch: N m, integral_bound_yaw: N m}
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
# date: '2026-12-25T00:49:26+00:00'
# command: python -m baselines.tune --suite v3 --controller pd_observer pd_observer_filtered pd_integral geometric_observer
#   geometric_integral --episodes 8 --steps 1000 --budget 80 --out results/tuned_v3
# wall_time_s: 125.1
# --- end metadata ---

k_R: 6.576
k_Omega: 3.335
scale_with_inertia: true
ki: 5.218
integral_bound:
- 1.703
- 1.703
- 0.002467
