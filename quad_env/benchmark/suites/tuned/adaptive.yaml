# Gains of baselines.adaptive:AdaptiveGeometric, tuned by baselines.tune on the tuning seeds:
# the kwargs_file of the leaderboard entrant adaptive_tuned. Objective (leaderboard score vs pd_paper):
# published 0.846718 -> tuned 0.580899. Regenerate with the command below.
#
# --- metadata (YAML after stripping '# '; baselines.tune.read_metadata) ---
# tuned_by: baselines.tune
# controller: adaptive
# policy: baselines.adaptive:AdaptiveGeometric
# policy_source_sha256: 18bdbc541b940cc8
# kwargs_file_of: adaptive_tuned
# published_entrant: adaptive
# objective: 'leaderboard overall score: geometric mean over the tasks of IQM IAE / IQM IAE of pd_paper (lower is
#   better; 1 = the reference), on the tuning seeds below'
# objective_published: 0.846718
# objective_tuned: 0.580899
# gains_published: {c: 8.0, k_s: 8.0, gamma: 1.0}
# gains_tuned: {c: 29.18, k_s: 11.27, gamma: 1.357}
# scores_published: {nominal: 0.91396, scenario1: 0.897009, scenario2: 0.945393, scenario3: 0.699284, random_payload: 0.938125,
#   liquid: 0.905229, pitch90: 0.925156, through_pi: 0.931102, hard_mix: 0.959063, realistic: 0.695696, realistic_torque_limited: 0.533076,
#   realistic_liquid: 0.962923}
# scores_tuned: {nominal: 0.491305, scenario1: 0.454582, scenario2: 0.481452, scenario3: 0.36777, random_payload: 0.477694,
#   liquid: 0.392815, pitch90: 0.474352, through_pi: 0.405944, hard_mix: 0.628784, realistic: 1.27065, realistic_torque_limited: 0.811703,
#   realistic_liquid: 1.59327}
# bounds:
#   c: [1.0, 40.0]
#   k_s: [1.0, 40.0]
#   gamma: [0.05, 20.0]
# units: {c: 1/s, k_s: 1/s, gamma: kg m^2 s^2}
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
# date: '2026-12-12T09:13:02+00:00'
# command: python -m baselines.tune --controller adaptive
# wall_time_s: 356.7
# --- end metadata ---

c: 29.18
k_s: 11.27
gamma: 1.357
