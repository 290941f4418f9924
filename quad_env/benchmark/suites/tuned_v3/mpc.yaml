# Gains of baselines.mpc:MPC, tuned by baselines.tune on the tuning seeds:
# the kwargs_file of the leaderboard entrant mpc_tuned. Objective (leaderboard score vs pd_paper):
# published 0.968273 -> tuned 0.541127. Regenerate with the command below.
#
# --- metadata (YAML after stripping '# '; baselines.tune.read_metadata) ---
# tuned_by: baselines.tune
# controller: mpc
# policy: baselines.mpc:MPC
# policy_source_sha256: bd2ce62e3e5426a1
# kwargs_file_of: mpc_tuned
# published_entrant: mpc
# objective: 'leaderboard overall score: geometric mean over the tasks of exp(IQM of the per-episode log(IAE / IAE
#   of pd_paper)) (lower is better; 1 = the reference), on the tuning seeds below'
# objective_published: 0.968273
# objective_tuned: 0.541127
# gains_published: {eta: 8.0, xi: 1.0, observer_bandwidth: 4.0, observer_bound_roll_pitch: 0.1, observer_bound_yaw: 0.01}
# gains_tuned: {eta: 9.598, xi: 2.434, observer_bandwidth: 5.402, observer_bound_roll_pitch: 1.755, observer_bound_yaw: 0.001}
# scores_published: {nominal: 0.965446, payload: 0.966091, pickup: 0.971485, drop: 1.00267, slosh: 0.966868, rotor_fault: 1.04161,
#   gust: 0.826391, torque_limited: 0.990422, transport: 0.998987}
# scores_tuned: {nominal: 0.599775, payload: 0.385527, pickup: 1.01156, drop: 1.00797, slosh: 0.500726, rotor_fault: 0.10744,
#   gust: 0.568286, torque_limited: 0.884468, transport: 0.624021}
# bounds:
#   eta: [2.0, 40.0]
#   xi: [0.71, 3.0]
#   observer_bandwidth: [0.5, 50.0]
#   observer_bound_roll_pitch: [0.02, 2.0]
#   observer_bound_yaw: [0.001, 0.1]
# units: {eta: rad/s, observer_bandwidth: rad/s, observer_bound_roll_pitch: N m, observer_bound_yaw: N m}
# sets: {observer_bound_roll_pitch: 'observer_bound[0, 1]', observer_bound_yaw: 'observer_bound[2]'}
# method: scipy.optimize.minimize Nelder-Mead in log-gain space from the published gains, initial simplex +35 % per
#   gain, x4 on observer_bound_roll_pitch, x2 on observer_bound_yaw, bounds clipped, gains rounded to 4 significant
#   digits, best evaluated point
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
# date: '2026-12-25T01:47:39+00:00'
# command: python -m baselines.tune --suite v3 --controller mpc --episodes 8 --steps 1000 --budget 60 --out results/tuned_v3
# wall_time_s: 273.9
# --- end metadata ---

horizon: 10
eta: 9.598
xi: 2.434
observer_bandwidth: 5.402
observer_bound:
- 1.755
- 1.755
- 0.001
