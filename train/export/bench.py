"""``python -m train.export.bench``: an export's size and step time, against the Python controller's at N = 1.

    python -m train.export.bench RUN                       # a training run (as python -m train.export takes it)
    python -m train.export.bench --entrant pd_observer_tuned

Flies one held-out episode of a suite task (default: v3's nominal) under the Python controller (``train.load_policy``
for a run, the entrant's class for an entrant) to record its observations, then steps each implementation through
the same observations, one env (N = 1), and prints the files' sizes and the microseconds per step (median of
``--repeats``): the Python controller's ``predict``; each export's ``predict`` (the policy the leaderboard flies)
and its step alone (onnxruntime's ``run``; the C step through ctypes, whose call costs several microseconds: the
generated header states the step's time in a C loop). The C object is compiled with
``train.export.runtime.CFLAGS``.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from train.export.exporter import PREFIX, from_entrant, from_run, write


def _per_step(policy, observations: np.ndarray, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        first = True
        for obs in observations:
            policy.predict(obs[None], episode_start=np.array([first]))
            first = False
        times.append((time.perf_counter() - start) / len(observations))
    return float(np.median(times))


def _bare(policy, observations: np.ndarray, repeats: int) -> float:
    """Seconds per step of an export's runner alone (no ``predict`` around it)."""
    runner, states = policy.runner, np.zeros((1, policy.manifest.state_dim), np.float32)
    inertia, limit = policy.parameters(1)
    runner.reset(states[0], inertia[0], limit[0])
    batched = runner.batched  # (the ONNX step takes rows: here one)
    state = states if batched else states[0]
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        for obs in observations:
            runner.step(state, obs[None] if batched else obs)
        times.append((time.perf_counter() - start) / len(observations))
    return float(np.median(times))


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m train.export.bench", description=__doc__.splitlines()[0])
    parser.add_argument("run", nargs="?", help="a training run directory (or one of its model files)")
    parser.add_argument("--entrant", help="a classical entrant of --suite instead of a run")
    parser.add_argument("--suite", default="v3")
    parser.add_argument("--task", default="nominal", help="the suite task whose held-out episode is flown")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    if (args.run is None) == (args.entrant is None):
        parser.error("give a run directory or --entrant NAME (one of them)")

    from quad_env.benchmark import load_suite
    from quad_env.benchmark.entrants import effective_kwargs, prepare
    from quad_env.benchmark.pairs import task_env
    from train.export import load_export
    from train.loader import load_policy

    suite = load_suite(args.suite)
    task = next((t for t in suite.tasks if t.name == args.task), None)
    if task is None:
        parser.error(
            f"--task {args.task!r}: not a task of {args.suite}; tasks: {', '.join(t.name for t in suite.tasks)}"
        )
    env = task_env(suite, task, False, 1)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        if args.entrant:
            source = from_entrant(args.entrant, args.suite)
            entrant = suite.entrant(args.entrant)
            python = prepare(entrant, effective_kwargs(entrant, suite.directory)).make(env)
        else:
            source = from_run(args.run)
            python = load_policy(args.run, env)
        formats = ["onnx", "c"] if shutil.which("cc") or shutil.which("gcc") else ["onnx"]
        for fmt in formats:
            write(source, fmt, out / fmt, measure=False)
        obs, _ = env.reset(seed=suite.task_seed(task))
        recorded = []
        for step in range(suite.episode_steps):
            recorded.append(obs[0].copy())
            action, _ = python.predict(obs, episode_start=np.array([step == 0]))
            obs, *_ = env.step(action)
        observations = np.array(recorded, np.float32)
        rows = [("python (predict)", "", _per_step(python, observations, args.repeats))]
        onnx_bytes = (out / "onnx" / "controller.onnx").stat().st_size
        onnx = load_export(out / "onnx", env)
        rows.append(("onnx (predict)", f"{onnx_bytes} (controller.onnx)", _per_step(onnx, observations, args.repeats)))
        rows.append(("onnx (run)", "", _bare(onnx, observations, args.repeats)))
        if "c" in formats:
            from train.export.runtime import CFLAGS

            cc = shutil.which("cc") or shutil.which("gcc")
            obj = out / "c" / f"{PREFIX}.o"
            subprocess.run([cc, *CFLAGS, "-c", "-o", str(obj), str(out / "c" / f"{PREFIX}.c")], check=True)
            c = load_export(out / "c", env, trust_pickle=True)
            rows.append(
                ("C (predict)", f"{obj.stat().st_size} (object, -O2)", _per_step(c, observations, args.repeats))
            )
            rows.append(("C (step, ctypes)", "", _bare(c, observations, args.repeats)))
    env.close()
    print(f"{source.name}: one episode of {task.name} ({len(observations)} steps), N = 1, median of {args.repeats}")
    print(f"{'implementation':<18} {'bytes':<28} {'us per step':>12}")
    for name, size, seconds in rows:
        print(f"{name:<18} {size:<28} {seconds * 1e6:>12.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
