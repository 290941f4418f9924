# Gains of baselines.geometric:GeometricLee, tuned by baselines.tune on the tuning seeds:
# the kwargs_file of the leaderboard entrant geometric_tuned. Objective (leaderboard score vs pd_paper):
# published 0.802057 -> tuned 0.608342. Regenerate with the command below.
#
# --- metadata (YAML after stripping '# '; baselines.tune.read_metadata) ---
# tuned_by: baselines.tune
# controller: geometric
# policy: baselines.geometric:GeometricLee
# policy_source_sha256: fee6952d06397106
# kwargs_file_of: geometric_tuned
# published_entrant: geometric
# objective: 'leaderboard overall score: geometric mean over the tasks of exp(IQM of the per-episode log(IAE / IAE
#   of pd_paper)) (lower is better; 1 = the reference), on the tuning seeds below'
# objective_published: 0.802057
# objective_tuned: 0.608342
# gains_published: {k_R: 8.81, k_Omega: 2.54}
# gains_tuned: {k_R: 14.24, k_Omega: 7.108}
# scores_published: {nominal: 0.805981, payload: 0.80117, pickup: 0.945406, drop: 0.978151, slosh: 0.828512, rotor_fault: 0.400286,
#   gust: 0.828141, torque_limited: 0.966589, transport: 0.866477}
# scores_tuned: {nominal: 0.603228, payload: 0.405635, pickup: 1.1351, drop: 1.04012, slosh: 0.512498, rotor_fault: 0.185583,
#   gust: 0.709288, torque_limited: 0.928485, transport: 0.630622}
# bounds:
#   k_R: [1.0, 100.0]
#   k_Omega: [0.3, 30.0]
# units: {k_R: N m, k_Omega: N m s}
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
# date: '2026-12-25T00:26:23+00:00'
# command: python -m baselines.tune --suite v3 --controller pd_compensator geometric adaptive pd_scheduled --episodes
#   8 --steps 1000 --budget 60 --out results/tuned_v3
# wall_time_s: 81.1
# --- end metadata ---

k_R: 14.24
k_Omega: 7.108
scale_with_inertia: true
