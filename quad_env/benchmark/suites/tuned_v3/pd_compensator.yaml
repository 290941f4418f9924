# Gains of baselines.pd_compensator:PDCompensator, tuned by baselines.tune on the tuning seeds:
# the kwargs_file of the leaderboard entrant pd_tuned. Objective (leaderboard score vs pd_paper):
# published 1.0 -> tuned 0.60792. Regenerate with the command below.
#
# --- metadata (YAML after stripping '# '; baselines.tune.read_metadata) ---
# tuned_by: baselines.tune
# controller: pd_compensator
# policy: baselines.pd_compensator:PDCompensator
# policy_source_sha256: f36af799c2551c57
# kwargs_file_of: pd_tuned
# published_entrant: pd_paper
# objective: 'leaderboard overall score: geometric mean over the tasks of exp(IQM of the per-episode log(IAE / IAE
#   of pd_paper)) (lower is better; 1 = the reference), on the tuning seeds below'
# objective_published: 1.0
# objective_tuned: 0.60792
# gains_published: {eta: 8.0, xi: 1.0}
# gains_tuned: {eta: 12.99, xi: 3.0}
# scores_published: {nominal: 1.0, payload: 1.0, pickup: 1.0, drop: 1.0, slosh: 1.0, rotor_fault: 1.0, gust: 1.0,
#   torque_limited: 1.0, transport: 1.0}
# scores_tuned: {nominal: 0.605225, payload: 0.44494, pickup: 1.08199, drop: 1.00302, slosh: 0.525517, rotor_fault: 0.186748,
#   gust: 0.706179, torque_limited: 0.894622, transport: 0.625846}
# bounds:
#   eta: [2.0, 40.0]
#   xi: [0.3, 3.0]
# units: {eta: rad/s}
# sets: {}
# method: scipy.optimize.minimize Nelder-Mead in log-gain space from the published gains, initial simplex +35 % per
#   gain, bounds clipped, gains rounded to 4 significant digits, best evaluated point
# budget: 60
# evaluations: 39
# stopped: 'Nelder-Mead stopped: Optimization terminated successfully.'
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
# date: '2026-12-25T00:25:02+00:00'
# command: python -m baselines.tune --suite v3 --controller pd_compensator geometric adaptive pd_scheduled --episodes
#   8 --steps 1000 --budget 60 --out results/tuned_v3
# wall_time_s: 53.0
# --- end metadata ---

eta: 12.99
xi: 3.0
