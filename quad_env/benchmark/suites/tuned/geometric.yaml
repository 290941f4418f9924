# Gains of baselines.geometric:GeometricLee, tuned by baselines.tune on the tuning seeds:
# the kwargs_file of the leaderboard entrant geometric_tuned. Objective (leaderboard score vs pd_paper):
# published 0.952731 -> tuned 0.667016. Regenerate with the command below.
#
# --- metadata (YAML after stripping '# '; baselines.tune.read_metadata) ---
# tuned_by: baselines.tune
# controller: geometric
# policy: baselines.geometric:GeometricLee
# policy_source_sha256: 64186cd3b821267b
# kwargs_file_of: geometric_tuned
# published_entrant: geometric
# objective: 'leaderboard overall score: geometric mean over the tasks of IQM IAE / IQM IAE of pd_paper (lower is
#   better; 1 = the reference), on the tuning seeds below'
# objective_published: 0.952731
# objective_tuned: 0.667016
# gains_published: {k_R: 8.81, k_Omega: 2.54}
# gains_tuned: {k_R: 51.0, k_Omega: 3.52}
# scores_published: {nominal: 1.05016, scenario1: 1.07291, scenario2: 0.948415, scenario3: 0.683933, random_payload: 1.03187,
#   liquid: 0.96457, pitch90: 1.02777, through_pi: 1.02962, hard_mix: 0.997065, realistic: 0.82469, realistic_torque_limited: 0.91972,
#   realistic_liquid: 0.960741}
# scores_tuned: {nominal: 0.464517, scenario1: 0.407835, scenario2: 0.442933, scenario3: 0.321912, random_payload: 0.445915,
#   liquid: 0.334793, pitch90: 0.441606, through_pi: 0.357703, hard_mix: 0.599618, realistic: 2.92306, realistic_torque_limited: 2.38684,
#   realistic_liquid: 2.91038}
# bounds:
#   k_R: [1.0, 100.0]
#   k_Omega: [0.3, 30.0]
# units: {k_R: N m, k_Omega: N m s}
# method: scipy.optimize.minimize Nelder-Mead in log-gain space from the published gains, initial simplex +35 % per
#   gain, bounds clipped, gains rounded to 4 significant digits, best evaluated point
# budget: 60
# evaluations: 58
# stopped: 'Nelder-Mead stopped: Optimization terminated successfully.'
# suite: {name: quad_so3_track, version: '1', digest: c35acdda12d995dc, file: /work/main/configs/leaderboard.yaml}
# reference: pd_paper
# tasks: [nominal, scenario1, scenario2, scenario3, random_payload, liquid, pitch90, through_pi, hard_mix, realistic,
#   realistic_torque_limited, realistic_liquid]
# episodes: 8
# steps: 500
# transient_s: 1.0
# seed_offset: 0
# seed_rule: task k (suite index) resets with seed_offset + 1000 k; env i gets that + i
# seeds:
#   nominal: [0, 7]
#   scenario1: [1000, 1007]
#   scenario2: [2000, 2007]
#   scenario3: [3000, 3007]
#   random_payload: [4000, 4007]
#   liquid: [5000, 5007]
#   pitch90: [6000, 6007]
#   through_pi: [7000, 7007]
#   hard_mix: [8000, 8007]
#   realistic: [9000, 9007]
#   realistic_torque_limited: [10000, 10007]
#   realistic_liquid: [11000, 11007]
# date: '2026-12-12T08:58:54+00:00'
# command: python -m baselines.tune
# wall_time_s: 73.5
# --- end metadata ---

k_R: 51.0
k_Omega: 3.52
scale_with_inertia: true
