# Gains of baselines.pd_compensator:PDCompensator, tuned by baselines.tune on the tuning seeds:
# the kwargs_file of the leaderboard entrant pd_tuned. Objective (leaderboard score vs pd_paper):
# published 1.0 -> tuned 0.660867. Regenerate with the command below.
#
# --- metadata (YAML after stripping '# '; baselines.tune.read_metadata) ---
# tuned_by: baselines.tune
# controller: pd_compensator
# policy: baselines.pd_compensator:PDCompensator
# policy_source_sha256: cc6a548969f20ea0
# kwargs_file_of: pd_tuned
# published_entrant: pd_paper
# objective: 'leaderboard overall score: geometric mean over the tasks of IQM IAE / IQM IAE of pd_paper (lower is
#   better; 1 = the reference), on the tuning seeds below'
# objective_published: 1.0
# objective_tuned: 0.660867
# gains_published: {eta: 8.0, xi: 1.0}
# gains_tuned: {eta: 23.37, xi: 0.8463}
# scores_published: {nominal: 1.0, scenario1: 1.0, scenario2: 1.0, scenario3: 1.0, random_payload: 1.0, liquid: 1.0,
#   pitch90: 1.0, through_pi: 1.0, hard_mix: 1.0, realistic: 1.0, realistic_torque_limited: 1.0, realistic_liquid: 1.0}
# scores_tuned: {nominal: 0.466067, scenario1: 0.409982, scenario2: 0.438737, scenario3: 0.321188, random_payload: 0.448667,
#   liquid: 0.33662, pitch90: 0.443997, through_pi: 0.363129, hard_mix: 0.597671, realistic: 2.75401, realistic_torque_limited: 2.2635,
#   realistic_liquid: 2.84104}
# bounds:
#   eta: [2.0, 40.0]
#   xi: [0.3, 3.0]
# units: {eta: rad/s}
# method: scipy.optimize.minimize Nelder-Mead in log-gain space from the published gains, initial simplex +35 % per
#   gain, bounds clipped, gains rounded to 4 significant digits, best evaluated point
# budget: 60
# evaluations: 60
# stopped: budget of 60 evaluations spent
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
# date: '2026-12-12T08:57:41+00:00'
# command: python -m baselines.tune
# wall_time_s: 60.6
# --- end metadata ---

eta: 23.37
xi: 0.8463
