"""Throughput benchmark: python -m quad_env.bench [--seconds S] [--sizes 1 64 1024 4096] [--tasks full ...]
[--cold-start] [--controllers NAME ...] [--suite v3] [--batch 32].

Prints, in one run: steps/s of the single env through ``gymnasium.make`` next to Gymnasium's ``Pendulum-v1``, env
steps/s of the vector env at several batch sizes (10 ms control, 1 ms physics, random actions, episode sampling
and autoreset included) for each task, physics steps/s of the simulator's hot loop alone (``dynamics.advance``)
and of the standalone integrator (``dynamics.step``). Each figure is the median of three timed runs of about ``S``
seconds; the two single envs take five turns each, alternating, so that a slow spell of a shared machine hits both
alike. ``--cold-start`` also times, in a fresh interpreter with an empty numba cache, the first import,
``gymnasium.make``, reset and step. Last, each controller's cost: env steps/s and microseconds per env step of one
control step of a suite entrant (every entrant of ``--suite`` by default, ``--controllers NAME ...`` for some,
``--controllers`` alone for none) on a batch of ``--batch`` observations, the env not stepping. ``--physics-dt``
sets the vector env's physics step (default 1 ms). ``--fidelity [TASK ...]`` adds what a coarser physics step
changes (:func:`fidelity`): for steps of 1, 2, 5 and 10 ms, the attitude difference from the 1 ms run of the same
episodes under a controller, the change of their IAE, and the vector env's speed. ``--peers [PYTHON]`` times
crazyflow's vector env at the same batch sizes in a subprocess of ``PYTHON`` (where crazyflow is installed), beside
ours at the default 1 ms and at a 10 ms physics step.
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable

import gymnasium as gym
import numpy as np

import quad_env  # noqa: F401  (registers the environments)
from quad_env import dynamics, inertia, so3
from quad_env.core import DEFAULT_MAX_TORQUE, DEFAULT_PHYSICS_DT
from quad_env.sim import layout
from quad_env.tasks import PRESETS
from quad_env.vector_env import QuadSO3TrackVectorEnv

FIDELITY_STEPS = (1e-3, 2e-3, 5e-3, 1e-2)
"""s, the physics steps of ``--fidelity``; the first, the env's default, is the reference."""
FIDELITY_TASKS = ("nominal", "payload", "liquid", "full", "realistic", "real")


def _calls(run: Callable[[int], None], seconds: float) -> int:
    """How many calls of `run` last about `seconds` (after a warm-up call)."""
    run(1)
    start = time.perf_counter()
    calls = 1
    while time.perf_counter() - start < 0.2 * seconds:
        run(calls)
        calls *= 2
    per_call = (time.perf_counter() - start) / (2 * calls - 1)
    return max(1, int(seconds / max(per_call, 1e-9)))


def _rate(run: Callable[[int], None], items_per_call: int, seconds: float) -> float:
    """Median items/s over three runs, each sized to last about `seconds`."""
    return _alternating_rates([run], [items_per_call], seconds, rounds=3)[0]


def _alternating_rates(
    runs: list[Callable[[int], None]], items_per_call: list[int], seconds: float, rounds: int
) -> list[float]:
    """Median items/s of each of `runs` over `rounds` rounds in which the runs take turns, each sized to last about
    `seconds`: a slow spell of a shared machine then falls on all of them alike."""
    calls = [_calls(run, seconds) for run in runs]
    rates: list[list[float]] = [[] for _ in runs]
    for _ in range(rounds):
        for run, n, items, out in zip(runs, calls, items_per_call, rates, strict=True):
            t0 = time.perf_counter()
            run(n)
            out.append(n * items / (time.perf_counter() - t0))
    return [float(np.median(r)) for r in rates]


def single_env(env_id: str) -> Callable[[int], None]:
    """A run of `n` steps of ``gymnasium.make(env_id)`` (zero actions; reset when an episode ends)."""
    env = gym.make(env_id)
    env.reset(seed=0)
    action = np.zeros(env.action_space.shape, dtype=np.float32)

    def run(n: int) -> None:
        for _ in range(n):
            _, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                env.reset()

    return run


def vector_env(num_envs: int, seconds: float, task: str = "full", physics_dt: float = DEFAULT_PHYSICS_DT) -> float:
    env = QuadSO3TrackVectorEnv(num_envs=num_envs, task=task, max_episode_steps=1000, physics_dt=physics_dt)
    env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-0.05, 0.05, size=(num_envs, 3)).astype(np.float32)

    def run(n: int) -> None:
        for _ in range(n):
            env.step(actions)

    return _rate(run, num_envs, seconds)


def _bodies(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """R, Omega, J of n bodies with a payload's inertia and random rates (|Omega| ~ 1.6 rad/s): with zero torque
    they tumble freely at bounded rates however long the run (a held torque would spin them up)."""
    rng = np.random.default_rng(0)
    R, Omega = so3.exp(rng.normal(size=(n, 3))), rng.normal(size=(n, 3))
    return R, Omega, np.broadcast_to(inertia.J0 + inertia.SCENARIOS["scenario2"].inertia(), (n, 3, 3)).copy()


def physics_core(num_envs: int, seconds: float) -> float:
    """Physics steps/s of the simulator's hot loop, ``dynamics.advance``: 10 steps of 1 ms per call, zero torque,
    no actuator model, latency or disturbance (see :func:`_bodies`)."""
    n = num_envs
    state = np.zeros(layout.size(layout.STATE) * n)
    bodies = layout.views(state, n, layout.STATE)
    bodies["R"][:], bodies["Omega"][:], bodies["J_static"][:] = _bodies(n)
    params = np.zeros(layout.size(layout.PARAMS))
    params[layout.PARAMS.max_torque.start : layout.PARAMS.max_torque.stop] = DEFAULT_MAX_TORQUE
    config = layout.StepConfig.plant_only(10, 1e-3)
    torques, flags = np.empty((len(layout.TORQUES), n, 3)), np.empty((len(layout.FLAGS), n), dtype=bool)
    args = (np.zeros((n, 3)), state, params, np.zeros(n, dtype=bool), np.zeros((0, n, 3)), 0, config, torques, flags)

    def run(calls: int) -> None:
        for _ in range(calls):
            dynamics.advance(*args)

    return _rate(run, 10 * n, seconds)


def physics_step(num_envs: int, seconds: float) -> float:
    """Physics steps/s of ``dynamics.step``, the standalone integrator that the physics tests use: one step of
    1 ms per call, from the same state each time (see :func:`_bodies`), its arrays checked and copied per call. Its
    loop is compiled apart from the env's, so a change that leaves it unvectorized shows here only."""
    R, Omega, J = _bodies(num_envs)
    torque = np.zeros((num_envs, 3))

    def run(calls: int) -> None:
        for _ in range(calls):
            dynamics.step(R, Omega, torque, J, 1e-3)

    return _rate(run, num_envs, seconds)


def controller_cost(entrant: str, suite: str, num_envs: int, seconds: float) -> tuple[float, str]:
    """Env steps/s of one control step of a suite entrant (``policy(obs)`` on a batch of ``num_envs`` observations of
    the suite's first task, as the leaderboard builds it; the env does not step), and the entrant's policy."""
    from quad_env.benchmark import LeaderboardError, effective_kwargs, load_suite, prepare
    from quad_env.benchmark.pairs import task_env

    s = load_suite(suite)
    try:
        found = s.entrant(entrant)
    except LeaderboardError as err:
        raise SystemExit(f"python -m quad_env.bench: error: {err}") from None
    kwargs = effective_kwargs(found, s.directory)
    if kwargs is None:
        raise SystemExit(f"python -m quad_env.bench: error: entrant {entrant!r}: its kwargs_file does not exist")
    env = task_env(s, s.tasks[0], found.privileged, num_envs)
    obs, _ = env.reset(seed=0)
    policy = prepare(found, kwargs).make(env)

    def run(n: int) -> None:
        for _ in range(n):
            policy(obs)

    return _rate(run, num_envs, seconds), found.policy


def fidelity(task: str, physics_dts: tuple[float, ...], entrant: str, suite: str, episodes: int = 16,
             steps: int = 1000) -> list[dict[str, float]]:  # fmt: skip
    """What a coarser physics step changes: the same ``episodes`` (seed 0) of ``task``, ``steps`` control steps
    each, flown by a suite entrant at each of ``physics_dts`` (the first is the reference). Per step size: the
    largest and the mean attitude difference from the reference run at the control steps (rad, the geodesic angle
    between the two ``R``), and the mean of ``|IAE / IAE_reference - 1|`` over the episodes (IAE of the error
    function, eq 69), counted while both runs' episodes last."""
    from quad_env.benchmark import effective_kwargs, load_suite, prepare
    from quad_env.metrics import geodesic_angle

    s = load_suite(suite)
    found = s.entrant(entrant)
    runs = []
    for dt in physics_dts:
        env = QuadSO3TrackVectorEnv(num_envs=episodes, task=task, max_episode_steps=steps, physics_dt=dt)
        try:
            policy = prepare(found, effective_kwargs(found, s.directory)).make(env)
            obs, _ = env.reset(seed=0)
            R, e, alive = [], [], np.ones(episodes, bool)
            start = np.ones(episodes, bool)
            for _ in range(steps):
                action, _ = policy.predict(obs, episode_start=start)
                obs, _, terminated, truncated, info = env.step(action)
                start = np.zeros(episodes, bool)
                R.append(env.core.R.copy())
                e.append(np.where(alive, info["error_function"], 0.0))
                alive &= ~terminated  # (every episode is truncated at its last step)
            runs.append((np.array(R), np.array(e), alive.copy(), float(env.core.control_dt)))
        finally:
            env.close()
    R_ref, e_ref, alive_ref, control_dt = runs[0]
    rows = []
    for dt, (R, e, alive, _) in zip(physics_dts, runs, strict=True):
        angle = geodesic_angle(R_ref, R)  # (steps, episodes)
        iae, iae_ref = e.sum(axis=0) * control_dt, e_ref.sum(axis=0) * control_dt
        both = alive & alive_ref
        change = np.abs(iae[both] / iae_ref[both] - 1)
        rows.append({"physics_dt": dt, "max_angle": float(angle[:, both].max(initial=0.0)),
                     "mean_angle": float(angle[:, both].mean()) if both.any() else float("nan"),
                     "iae_change": float(change.mean()) if both.any() else float("nan"),
                     "terminated": int(episodes - alive.sum())})  # fmt: skip
    return rows


_PEER = """
import sys, time
import numpy as np
try:
    import gymnasium as gym, jax, crazyflow  # noqa: F401
except ImportError as err:
    print("missing", err)
    sys.exit(3)
seconds = float(sys.argv[1])
for n in [int(x) for x in sys.argv[2:]]:
    env = gym.make_vec("DroneReachPos-v0", num_envs=n, device="cpu")
    env.reset(seed=0)
    action = np.zeros(env.action_space.shape, np.float32)
    out = env.step(action)
    for _ in range(20):
        out = env.step(action)
    jax.block_until_ready(out[0])
    rates = []
    for _ in range(3):
        steps, start = 0, time.perf_counter()
        while time.perf_counter() - start < seconds:
            for _ in range(10):
                out = env.step(action)
            jax.block_until_ready(out[0])
            steps += 10
        rates.append(n * steps / (time.perf_counter() - start))
    print("quad_env-peer", n, float(np.median(rates)), env.unwrapped.sim.freq, env.unwrapped.freq)
    env.close()
"""


def peers(python: str, sizes: list[int], seconds: float) -> dict[int, tuple[float, str]]:
    """crazyflow's vector env (``DroneReachPos-v0``, its defaults: zero attitude commands, autoreset included),
    env steps/s per batch size (the median of three timed runs), run by the interpreter ``python`` (where crazyflow
    is installed, e.g. its own venv), with what it integrates per step. A SystemExit if crazyflow is not there."""
    with tempfile.TemporaryDirectory() as scratch:  # (crazyflow's MuJoCo writes a log into its working directory)
        out = subprocess.run([python, "-c", _PEER, str(seconds), *map(str, sizes)], capture_output=True, text=True,
                             check=False, cwd=scratch)  # fmt: skip
    if out.returncode != 0:
        reason = out.stdout.strip().splitlines()[-1:] or out.stderr.strip().splitlines()[-1:]
        raise SystemExit(
            f"python -m quad_env.bench: error: --peers {python}: crazyflow did not run ({' '.join(reason)}); "
            "install it there: pip install crazyflow"
        )
    rates = {}
    for line in out.stdout.splitlines():
        if not line.startswith("quad_env-peer "):  # (crazyflow prints warnings of its own)
            continue
        _, n, rate, sim_freq, env_freq = line.split()
        what = f"{int(sim_freq) // int(env_freq)} step(s) of {1e3 / int(sim_freq):g} ms"
        rates[int(n)] = (float(rate), what)
    return rates


_COLD_START = """
import time
t0 = time.perf_counter()
import numpy as np, gymnasium as gym
import quad_env
env = gym.make("QuadSO3Track-v0")
env.reset(seed=0)
env.step(np.zeros(3, dtype=np.float32))
print(time.perf_counter() - t0)
"""


def cold_start() -> float:
    """Seconds from a fresh interpreter's first import to its first step, with an empty numba cache (compiling
    every kernel on that path), measured inside the child."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        out = subprocess.run([sys.executable, "-c", _COLD_START], env=env, check=True, capture_output=True, text=True)
    return float(out.stdout.split()[-1])


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m quad_env.bench", description=__doc__.split("\n")[0])
    parser.add_argument("--seconds", type=float, default=1.0, help="length of each timed run (default 1)")
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 64, 1024, 4096], help="vector env batch sizes")
    parser.add_argument("--tasks", nargs="+", default=["full"], help="vector env tasks (presets; default full)")
    parser.add_argument("--cold-start", action="store_true", help="also time a cold start (empty numba cache)")
    parser.add_argument(
        "--controllers",
        nargs="*",
        default=None,
        metavar="NAME",
        help="suite entrants whose control step to time (default: every entrant of --suite; none: no names)",
    )
    parser.add_argument("--suite", default="v3", help="the suite of --controllers (default: %(default)s)")
    parser.add_argument(
        "--batch", type=int, default=32, help="envs per control step of --controllers (default: 32, a task's batch)"
    )
    parser.add_argument("--physics-dt", type=float, default=DEFAULT_PHYSICS_DT,
                        help="the vector env's physics step, s (default: %(default)s)")  # fmt: skip
    parser.add_argument("--fidelity", nargs="*", default=None, metavar="TASK",
                        help="also the attitude error and IAE change against the 1 ms physics step, and the speed, for "
                             f"physics steps of {', '.join(f'{1e3 * d:g}' for d in FIDELITY_STEPS)} ms, flown by "
                             f"--fidelity-controller (tasks: default {' '.join(FIDELITY_TASKS)})")  # fmt: skip
    parser.add_argument("--fidelity-controller", default="pd_paper", help="the entrant of --suite that flies them")
    parser.add_argument("--peers", metavar="PYTHON", nargs="?", const=sys.executable, default=None,
                        help="also time crazyflow's vector env beside ours at the same batch sizes, run by PYTHON (an "
                             "interpreter where crazyflow is installed; default this one)")  # fmt: skip
    args = parser.parse_args(argv)
    if args.seconds <= 0 or any(s < 1 for s in args.sizes) or args.batch < 1:
        parser.error("--seconds must be > 0 and every --sizes entry and --batch >= 1")
    fidelity_tasks = None if args.fidelity is None else (args.fidelity or list(FIDELITY_TASKS))
    unknown = [t for t in [*args.tasks, *(fidelity_tasks or [])] if t not in PRESETS]
    if unknown:
        parser.error(f"unknown task {unknown[0]!r}; presets: {', '.join(PRESETS)}")

    print(
        f"quad_env {quad_env.__version__}, numpy {np.__version__}, Python {platform.python_version()}, "
        f"{platform.machine()}"
    )
    if args.cold_start:  # first: the worker threads of the parallel runs below would compete with the child
        print(f"{'cold start: import, make, reset, step':<44} {cold_start():11.1f} s   (empty numba cache)")
    pendulum, ours = _alternating_rates(  # five turns each: the ratio is what the target is about
        [single_env("Pendulum-v1"), single_env("QuadSO3Track-v0")], [1, 1], args.seconds, rounds=5
    )
    print(f"{'single env, gymnasium.make':<44} {'steps/s':>12}")
    print(f"  {'Pendulum-v1':<42} {pendulum:12,.0f}")
    print(f"  {'QuadSO3Track-v0 (10 physics steps each)':<42} {ours:12,.0f}   ({ours / pendulum:.3f} x Pendulum)")
    substeps = round(QuadSO3TrackVectorEnv(num_envs=1, physics_dt=args.physics_dt).core.n_substeps)
    for task in args.tasks:
        step_note = f", {1e3 * args.physics_dt:g} ms" if args.physics_dt != DEFAULT_PHYSICS_DT else ""
        what = f"vector env, task {task}{step_note}"
        print(f"{what:<44} {'env steps/s':>12} {'physics steps/s':>16}")
        for n in args.sizes:
            rate = vector_env(n, args.seconds, task, args.physics_dt)
            print(f"  {'N = ' + str(n):<42} {rate:12,.0f} {substeps * rate:16,.0f}")
    print(f"{'physics core, dynamics.advance':<44} {'':>12} {'physics steps/s':>16}")
    for n in args.sizes:
        print(f"  {'N = ' + str(n):<42} {'':>12} {physics_core(n, args.seconds):16,.0f}")
    print(f"{'physics step alone, dynamics.step':<44} {'':>12} {'physics steps/s':>16}")
    for n in args.sizes:
        print(f"  {'N = ' + str(n):<42} {'':>12} {physics_step(n, args.seconds):16,.0f}")
    if args.peers is not None:
        theirs = peers(args.peers, args.sizes, args.seconds)
        task = args.tasks[0]
        print(f"side by side, env steps/s (quad_env: task {task}, random actions; crazyflow: DroneReachPos-v0)")
        print(f"  {'':<10} {'quad_env 1 ms':>14} {'quad_env 10 ms':>15} {'crazyflow':>12}  {'ratios':>13}")
        for n in args.sizes:
            fine, coarse = vector_env(n, args.seconds, task), vector_env(n, args.seconds, task, 1e-2)
            rate, what = theirs[n]
            print(f"  {'N = ' + str(n):<10} {fine:14,.0f} {coarse:15,.0f} {rate:12,.0f}  "
                  f"{fine / rate:5.2f}x {coarse / rate:5.2f}x   (crazyflow: {what})")  # fmt: skip
    if fidelity_tasks:
        n = max(args.sizes)
        print(f"fidelity: {args.fidelity_controller} on 16 episodes of 10 s (seed 0), against the 1 ms physics step; "
              f"speed: vector env, N = {n}")  # fmt: skip
        print(f"  {'task':<10} {'physics step':>12} {'max angle':>10} {'mean angle':>11} {'|IAE change|':>13} "
              f"{'env steps/s':>12}")  # fmt: skip
        for task in fidelity_tasks:
            for row in fidelity(task, FIDELITY_STEPS, args.fidelity_controller, args.suite):
                rate = vector_env(n, args.seconds, task, row["physics_dt"])
                print(f"  {task:<10} {1e3 * row['physics_dt']:>9g} ms {np.degrees(row['max_angle']):>8.3g} deg "
                      f"{np.degrees(row['mean_angle']):>7.3g} deg {100 * row['iae_change']:>11.3g} % {rate:12,.0f}"
                      + (f"   ({row['terminated']} episodes ended early)" if row["terminated"] else ""))  # fmt: skip
    if args.controllers is None:
        from quad_env.benchmark import load_suite

        names = [e.name for e in load_suite(args.suite).entrants]
    else:
        names = list(dict.fromkeys(args.controllers))
    if names:
        print(f"{f'controllers of suite {args.suite}, N = {args.batch}':<44} {'env steps/s':>12} {'us / env step':>16}")
    for name in names:
        rate, policy = controller_cost(name, args.suite, args.batch, args.seconds)
        print(f"  {name:<42} {rate:12,.0f} {1e6 / rate:16.2f}   ({policy})")


if __name__ == "__main__":
    main()
