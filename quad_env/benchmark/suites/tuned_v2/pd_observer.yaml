# Gains of baselines.pd_compensator:PDCompensator, tuned by baselines.tune on the tuning seeds:
# the kwargs_file of the leaderboard entrant pd_observer_tuned. Objective (leaderboard score vs pd_paper):
# published 0.966074 -> tuned 0.768511. Regenerate with the command below.
#
# --- metadata (YAML after stripping '# '; baselines.tune.read_metadata) ---
# tuned_by: baselines.tune
# controller: pd_observer
# policy: baselines.pd_compensator:PDCompensator
# policy_source_sha256: f5545189fdc5cad1
# kwargs_file_of: pd_observer_tuned
# published_entrant: pd_observer
# objective: 'leaderboard overall score: geometric mean over the tasks of exp(IQM of the per-episode log(IAE / IAE
#   of pd_paper)) (lower is better; 1 = the reference), on the tuning seeds below'
# objective_published: 0.966074
# objective_tuned: 0.768511
# gains_published: {eta: 8.0, xi: 1.0, observer_bandwidth: 4.0}
# gains_tuned: {eta: 12.22, xi: 2.317, observer_bandwidth: 1.413}
# scores_published: {nominal: 0.999163, payload: 1.00229, pickup: 0.994695, drop: 1.00261, slosh: 0.998497, rotor_fault: 0.791103,
#   gust: 0.958474, torque_limited: 1.00151, transport: 0.967885}
# scores_tuned: {nominal: 0.91219, payload: 0.63379, pickup: 1.15917, drop: 1.0323, slosh: 0.824896, rotor_fault: 0.24551,
#   gust: 0.973912, torque_limited: 0.982499, transport: 0.697505}
# bounds:
#   eta: [2.0, 40.0]
#   xi: [0.3, 3.0]
#   observer_bandwidth: [0.5, 50.0]
# units: {eta: rad/s, observer_bandwidth: rad/s}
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
# date: '2026-12-17T14:02:37+00:00'
# command: python -m baselines.tune --suite v2 --controller pd_integral geometric_integral pd_observer geometric_observer
#   pd_scheduled --episodes 8 --steps 1000 --out results/tuned_v2
# wall_time_s: 233.0
# --- end metadata ---

eta: 12.22
xi: 2.317
observer_bandwidth: 1.413
observer_bound:
- 0.1
- 0.1
- 0.01
