# Gains of baselines.geometric:GeometricLee, tuned by baselines.tune on the tuning seeds:
# the kwargs_file of the leaderboard entrant geometric_observer_tuned. Objective (leaderboard score vs pd_paper):
# published 0.82734 -> tuned 0.770613. Regenerate with the command below.
#
# --- metadata (YAML after stripping '# '; baselines.tune.read_metadata) ---
# tuned_by: baselines.tune
# controller: geometric_observer
# policy: baselines.geometric:GeometricLee
# policy_source_sha256: f00236ffce96b98a
# kwargs_file_of: geometric_observer_tuned
# published_entrant: geometric_observer
# objective: 'leaderboard overall score: geometric mean over the tasks of exp(IQM of the per-episode log(IAE / IAE
#   of pd_paper)) (lower is better; 1 = the reference), on the tuning seeds below'
# objective_published: 0.82734
# objective_tuned: 0.770613
# gains_published: {k_R: 8.81, k_Omega: 2.54, observer_bandwidth: 4.0}
# gains_tuned: {k_R: 13.68, k_Omega: 4.771, observer_bandwidth: 1.884}
# scores_published: {nominal: 0.943045, payload: 0.847197, pickup: 0.989839, drop: 1.01388, slosh: 0.900112, rotor_fault: 0.337441,
#   gust: 0.924443, torque_limited: 0.995231, transport: 0.810573}
# scores_tuned: {nominal: 0.906025, payload: 0.69599, pickup: 1.09754, drop: 1.04888, slosh: 0.858966, rotor_fault: 0.220974,
#   gust: 0.96815, torque_limited: 1.00899, transport: 0.712022}
# bounds:
#   k_R: [1.0, 100.0]
#   k_Omega: [0.3, 30.0]
#   observer_bandwidth: [0.5, 50.0]
# units: {k_R: N m, k_Omega: N m s, observer_bandwidth: rad/s}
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
# date: '2026-12-17T14:06:41+00:00'
# command: python -m baselines.tune --suite v2 --controller pd_integral geometric_integral pd_observer geometric_observer
#   pd_scheduled --episodes 8 --steps 1000 --out results/tuned_v2
# wall_time_s: 243.7
# --- end metadata ---

k_R: 13.68
k_Omega: 4.771
scale_with_inertia: true
observer_bandwidth: 1.884
observer_bound:
- 0.1
- 0.1
- 0.01
