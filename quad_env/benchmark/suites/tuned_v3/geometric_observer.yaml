# Gains of baselines.geometric:GeometricLee, tuned by baselines.tune on the tuning seeds:
# the kwargs_file of the leaderboard entrant geometric_observer_tuned. Objective (leaderboard score vs pd_paper):
# published 0.770632 -> tuned 0.531576. Regenerate with the command below.
#
# --- metadata (YAML after stripping '# '; baselines.tune.read_metadata) ---
# tuned_by: baselines.tune
# controller: geometric_observer
# policy: baselines.geometric:GeometricLee
# policy_source_sha256: fee6952d06397106
# kwargs_file_of: geometric_observer_tuned
# published_entrant: geometric_observer
# objective: 'leaderboard overall score: geometric mean over the tasks of exp(IQM of the per-episode log(IAE / IAE
#   of pd_paper)) (lower is better; 1 = the reference), on the tuning seeds below'
# objective_published: 0.770632
# objective_tuned: 0.531576
# gains_published: {k_R: 8.81, k_Omega: 2.54, observer_bandwidth: 4.0, observer_bound_roll_pitch: 0.1, observer_bound_yaw: 0.01}
# gains_tuned: {k_R: 6.845, k_Omega: 3.562, observer_bandwidth: 3.298, observer_bound_roll_pitch: 1.765, observer_bound_yaw: 0.002653}
# scores_published: {nominal: 0.806637, payload: 0.796581, pickup: 0.912173, drop: 0.979528, slosh: 0.802872, rotor_fault: 0.347988,
#   gust: 0.712898, torque_limited: 0.978367, transport: 0.856808}
# scores_tuned: {nominal: 0.600015, payload: 0.359875, pickup: 1.0141, drop: 1.02454, slosh: 0.485798, rotor_fault: 0.0976902,
#   gust: 0.559168, torque_limited: 0.911152, transport: 0.624774}
# bounds:
#   k_R: [1.0, 100.0]
#   k_Omega: [0.3, 30.0]
#   observer_bandwidth: [0.5, 50.0]
#   observer_bound_roll_pitch: [0.02, 2.0]
#   observer_bound_yaw: [0.001, 0.1]
# units: {k_R: N m, k_Omega: N m s, observer_bandwidth: rad/s, observer_bound_roll_pitch: N m, observer_bound_yaw: N
#     m}
# sets: {observer_bound_roll_pitch: 'observer_bound[0, 1]', observer_bound_yaw: 'observer_bound[2]'}
# method: scipy.optimize.minimize Nelder-Mead in log-gain space from the published gains, initial simplex +35 % per
#   gain, x4 on observer_bound_roll_pitch, x2 on observer_bound_yaw, bounds clipped, gains rounded to 4 significant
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
# date: '2026-12-25T00:47:20+00:00'
# command: python -m baselines.tune --suite v3 --controller pd_observer pd_observer_filtered pd_integral geometric_observer
#   geometric_integral --episodes 8 --steps 1000 --budget 80 --out results/tuned_v3
# wall_time_s: 370.4
# --- end metadata ---

k_R: 6.845
k_Omega: 3.562
scale_with_inertia: true
observer_bandwidth: 3.298
observer_bound:
- 1.765
- 1.765
- 0.002653
