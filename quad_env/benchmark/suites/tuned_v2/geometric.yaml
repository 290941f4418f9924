# Gains of baselines.geometric:GeometricLee, tuned by baselines.tune on the tuning seeds:
# the kwargs_file of the leaderboard entrant geometric_tuned. Objective (leaderboard score vs pd_paper):
# published 0.857892 -> tuned 0.784327. Regenerate with the command below.
#
# --- metadata (YAML after stripping '# '; baselines.tune.read_metadata) ---
# tuned_by: baselines.tune
# controller: geometric
# policy: baselines.geometric:GeometricLee
# policy_source_sha256: 64186cd3b821267b
# kwargs_file_of: geometric_tuned
# published_entrant: geometric
# objective: 'leaderboard overall score: geometric mean over the tasks of exp(IQM of the per-episode log(IAE / IAE
#   of pd_paper)) (lower is better; 1 = the reference), on the tuning seeds below'
# objective_published: 0.857892
# objective_tuned: 0.784327
# gains_published: {k_R: 8.81, k_Omega: 2.54}
# gains_tuned: {k_R: 14.32, k_Omega: 4.939}
# scores_published: {nominal: 0.939241, payload: 0.840605, pickup: 0.995086, drop: 1.00829, slosh: 0.900532, rotor_fault: 0.423145,
#   gust: 0.951978, torque_limited: 1.00165, transport: 0.874468}
# scores_tuned: {nominal: 0.905456, payload: 0.699229, pickup: 1.12611, drop: 1.04385, slosh: 0.866018, rotor_fault: 0.24091,
#   gust: 0.994811, torque_limited: 1.01694, transport: 0.715076}
# bounds:
#   k_R: [1.0, 100.0]
#   k_Omega: [0.3, 30.0]
# units: {k_R: N m, k_Omega: N m s}
# method: scipy.optimize.minimize Nelder-Mead in log-gain space from the published gains, initial simplex +35 % per
#   gain, bounds clipped, gains rounded to 4 significant digits, best evaluated point
# budget: 60
# evaluations: 48
# stopped: 'Nelder-Mead stopped: Optimization terminated successfully.'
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
# date: '2026-12-17T13:52:06+00:00'
# command: python -m baselines.tune --suite v2 --controller pd_compensator geometric adaptive --episodes 8 --steps
#   1000 --out results/tuned_v2
# wall_time_s: 155.7
# --- end metadata ---

k_R: 14.32
k_Omega: 4.939
scale_with_inertia: true
