# Gains of baselines.adaptive:AdaptiveGeometric, tuned by baselines.tune on the tuning seeds:
# the kwargs_file of the leaderboard entrant adaptive_tuned. Objective (leaderboard score vs pd_paper):
# published 0.796332 -> tuned 0.619991. Regenerate with the command below.
#
# --- metadata (YAML after stripping '# '; baselines.tune.read_metadata) ---
# tuned_by: baselines.tune
# controller: adaptive
# policy: baselines.adaptive:AdaptiveGeometric
# policy_source_sha256: 1a4e9b17123b9cdd
# kwargs_file_of: adaptive_tuned
# published_entrant: adaptive
# objective: 'leaderboard overall score: geometric mean over the tasks of exp(IQM of the per-episode log(IAE / IAE
#   of pd_paper)) (lower is better; 1 = the reference), on the tuning seeds below'
# objective_published: 0.796332
# objective_tuned: 0.619991
# gains_published: {c: 8.0, k_s: 8.0, gamma: 1.0}
# gains_tuned: {c: 29.98, k_s: 6.773, gamma: 0.6606}
# scores_published: {nominal: 0.668926, payload: 0.827194, pickup: 0.730008, drop: 0.956283, slosh: 0.45941, rotor_fault: 1.27277,
#   gust: 0.661609, torque_limited: 0.844689, transport: 1.02024}
# scores_tuned: {nominal: 0.654361, payload: 0.786001, pickup: 0.748673, drop: 0.898734, slosh: 0.464276, rotor_fault: 0.2097,
#   gust: 0.646121, torque_limited: 0.878595, transport: 0.707667}
# bounds:
#   c: [1.0, 40.0]
#   k_s: [1.0, 40.0]
#   gamma: [0.05, 20.0]
# units: {c: 1/s, k_s: 1/s, gamma: kg m^2 s^2}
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
# date: '2026-12-25T00:35:47+00:00'
# command: python -m baselines.tune --suite v3 --controller pd_compensator geometric adaptive pd_scheduled --episodes
#   8 --steps 1000 --budget 60 --out results/tuned_v3
# wall_time_s: 564.3
# --- end metadata ---

c: 29.98
k_s: 6.773
gamma: 0.6606
