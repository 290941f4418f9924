"""The clairvoyant oracle: how much is left to win on the suite, as an unranked row of the leaderboard.

A suite's ``oracle`` section (:class:`~quad_env.benchmark.schema.OracleSpec`) declares a family of constant settings
of one classical controller (gains, observer bandwidth and bound, filter on or off). Every setting flies every
held-out episode; per episode the oracle keeps the setting with the lowest IAE, knowing it afterwards. That is the
score of a controller that picks its constant settings per episode and always picks right: an estimate of the
headroom above the family, not a bound on what any controller can do (a controller may change its settings within
an episode, or act outside the family).

It is computed once per suite, by one command, and shipped with the suite as data keyed by the suite's digest and
the family's (:meth:`~quad_env.benchmark.schema.OracleSpec.digest`)::

    python -m quad_env.benchmark.oracle                       # the default suite; writes results/<data file name>
    python -m quad_env.benchmark.oracle --suite v3 --out FILE

The leaderboard adds its row (:func:`entrant_record`) to every run of the suite whose data matches, as a privileged
entrant (scored and compared like the others, never ranked), and reports each entrant's share of the headroom it
captured (:func:`~quad_env.benchmark.scores.compute_scores`). A reduced run (``--episodes N``) takes the oracle's
first ``N`` episodes of each task (the same episodes: env ``i`` has seed ``task seed + i`` whatever the batch size).

Data file (JSON): ``format``, ``suite`` (name, version, digest), ``oracle`` (name, policy, digest, settings),
``episodes``, ``episode_steps``, ``transient``, ``tasks`` (per task: ``seed``, ``dt``, ``episodes`` (every metric of
:data:`quad_env.evaluation.METRICS` of the chosen setting, per episode), ``setting`` (the chosen setting's index in
:meth:`~quad_env.benchmark.schema.OracleSpec.combinations`, per episode), ``mean_error`` (the error function per
step, mean over the episodes of the chosen settings)), ``command``, ``date``, ``wall_time_s``, ``machine``.
"""

from __future__ import annotations

import argparse
import datetime
import json
import shlex
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from quad_env.benchmark.entrants import prepare
from quad_env.benchmark.pairs import task_env
from quad_env.benchmark.runner import machine_info
from quad_env.benchmark.schema import DEFAULT_SUITE, LeaderboardError, OracleSpec, PolicyEntrant, Suite, load_suite
from quad_env.evaluation import METRICS, aggregate, episode_metrics, rollout
from quad_env.files import write_atomic

__all__ = ["FORMAT", "compute", "data_path", "entrant_record", "fly", "load", "main", "problem"]

FORMAT = 1
"""The data file's format; a file of another format is not read."""


def data_path(suite: Suite) -> Path:
    """The suite's oracle data file (its ``oracle.data``, relative to the suite file's directory)."""
    if suite.oracle is None:
        raise LeaderboardError(f"suite {suite.path}: has no oracle section")
    return Path(suite.directory or ".") / suite.oracle.data


def fly(suite: Suite, task: Any, policy: str, kwargs: dict[str, Any], episodes: int) -> tuple[dict, np.ndarray, float]:
    """One setting on one task, flown as the leaderboard flies an entrant: the per-episode metrics, the error
    function ``(T, N)`` (2 after a failure, as the metrics count it) and the control step."""
    env = task_env(suite, task, False, episodes)
    try:
        make = prepare(PolicyEntrant(name="oracle", policy=policy, kwargs=kwargs), kwargs).make
        r = rollout(env, make(env), seed=suite.task_seed(task))
    finally:
        env.close()
    return episode_metrics(r, transient=suite.transient), np.where(r.alive, r.error_function, 2.0), r.dt


def compute(
    suite: Suite,
    tasks: Sequence[str] | None = None,
    command: str = "",
    progress: Callable[[int, int, str], None] | None = None,
) -> dict[str, Any]:
    """The oracle's data document for ``suite`` (every task, or those named), its full ``episodes`` per task.
    ``progress(done, total, text)`` is called after each setting."""
    spec = _spec(suite)
    settings = spec.combinations()
    chosen = [t for t in suite.tasks if tasks is None or t.name in tasks]
    t0 = time.perf_counter()
    best: dict[str, dict[str, Any]] = {}
    for k, kwargs in enumerate(settings):
        for task in chosen:
            metrics, e, dt = fly(suite, task, spec.policy, kwargs, suite.episodes)
            if task.name not in best:
                best[task.name] = {"metrics": metrics, "e": e, "dt": dt, "setting": np.zeros(suite.episodes, int),
                                   "seed": suite.task_seed(task)}  # fmt: skip
                continue
            b = best[task.name]
            better = metrics["iae"] < b["metrics"]["iae"]  # (strict: the earlier setting keeps a tie)
            for name in METRICS:
                b["metrics"][name] = np.where(better, metrics[name], b["metrics"][name])
            b["e"] = np.where(better[None, :], e, b["e"])
            b["setting"] = np.where(better, k, b["setting"])
        if progress is not None:
            progress(k + 1, len(settings), json.dumps(kwargs, sort_keys=True))
    return {
        "format": FORMAT,
        "suite": {"name": suite.name, "version": suite.version, "digest": suite.digest()},
        "oracle": {"name": spec.name, "policy": spec.policy, "digest": spec.digest(), "settings": spec.settings},
        "episodes": suite.episodes,
        "episode_steps": suite.episode_steps,
        "transient": suite.transient,
        "tasks": {
            name: {
                "seed": b["seed"],
                "dt": b["dt"],
                "episodes": {m: [float(v) for v in b["metrics"][m]] for m in METRICS},
                "setting": [int(s) for s in b["setting"]],
                "mean_error": [float(f"{v:.6g}") for v in np.mean(b["e"], axis=1)],
            }
            for name, b in best.items()
        },
        "command": command,
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "wall_time_s": round(time.perf_counter() - t0, 1),
        "machine": machine_info(),
    }


def _spec(suite: Suite) -> OracleSpec:
    if suite.oracle is None:
        raise LeaderboardError(f"suite {suite.path}: has no oracle section")
    return suite.oracle


def load(path: str | Path) -> dict[str, Any]:
    """The data document in ``path``; a :data:`LeaderboardError` naming the file if it is not one."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise LeaderboardError(f"{path}: not an oracle data file ({err})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise LeaderboardError(f"{path}: not an oracle data file of format {FORMAT}")
    return data


def problem(suite: Suite, data: Mapping[str, Any]) -> str | None:
    """Why ``data`` is not the oracle of ``suite`` as it stands (another suite digest, family, episode count or
    task list), or None if it is."""
    spec = _spec(suite)
    want = {"name": suite.name, "version": suite.version, "digest": suite.digest()}
    if data.get("suite") != want:
        return f"computed for suite {data.get('suite')}, not {want}: recompute it (python -m quad_env.benchmark.oracle)"
    if (data.get("oracle") or {}).get("digest") != spec.digest():
        return "computed for another family of settings: recompute it (python -m quad_env.benchmark.oracle)"
    if (data.get("episodes"), data.get("episode_steps")) != (suite.episodes, suite.episode_steps):
        return f"computed for {data.get('episodes')} episodes of {data.get('episode_steps')} steps"
    missing = [t.name for t in suite.tasks if t.name not in data.get("tasks", {})]
    if missing:
        return f"has no results for task {', '.join(missing)}"
    return None


def entrant_record(suite: Suite, data: Mapping[str, Any], tasks: Sequence[str], episodes: int) -> dict[str, Any]:
    """The oracle's row of a results document: its first ``episodes`` episodes of each of ``tasks``, privileged
    and flagged ``oracle``. Its mean error curve is the data's for a full run and absent (None) for fewer episodes."""
    spec = _spec(suite)
    rows = {}
    for name in tasks:
        res = data["tasks"][name]
        # (a metric added after the data was computed is absent from the oracle's row)
        per_episode = {m: list(res["episodes"][m][:episodes]) for m in METRICS if m in res["episodes"]}
        rows[name] = {
            "seed": res["seed"],
            "dt": res["dt"],
            "aggregate": aggregate({m: np.asarray(v) for m, v in per_episode.items()}),
            "episodes": per_episode,
            "setting": list(res["setting"][:episodes]),
            "mean_error": res["mean_error"] if episodes == data["episodes"] else None,
            "wall_time_s": 0.0,
        }
    description = spec.description or (
        f"per episode the best of {spec.settings} constant settings of {spec.policy}, chosen knowing the IAE"
    )
    return {
        "policy": spec.policy,
        "kwargs": {"grid": spec.grid, **({"kwargs": spec.kwargs} if spec.kwargs else {})},
        "kwargs_file": None,
        "privileged": True,
        "oracle": True,
        "source": "oracle",
        "model": None,
        "description": description,
        "run": 0,
        "started": data.get("date"),
        "finished": data.get("date"),
        "wall_time_s": data.get("wall_time_s"),
        "tasks": rows,
    }


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m quad_env.benchmark.oracle",
        description="Compute a suite's clairvoyant oracle (every setting of its oracle family on every held-out "
        "episode; per episode the best) and write its data file.",
    )
    p.add_argument("--suite", default=str(DEFAULT_SUITE), help="suite file or packaged name (default: %(default)s)")
    p.add_argument(
        "--out", type=Path, default=None, help="output file (default: results/<the suite's oracle.data file name>)"
    )
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """The CLI: 0 on success, 2 for usage errors (one line), 130 after Ctrl-C (nothing written)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = _parser()
    args = parser.parse_args(argv)
    try:
        suite = load_suite(args.suite)
        spec = _spec(suite)
    except LeaderboardError as err:
        parser.exit(2, f"{parser.prog}: error: {err}\n")
    out = args.out or Path("results") / Path(spec.data).name
    command = shlex.join(["python", "-m", "quad_env.benchmark.oracle", *argv])
    print(
        f"oracle of suite {suite.name!r} v{suite.version}: {spec.settings} settings of {spec.policy} x "
        f"{len(suite.tasks)} tasks x {suite.episodes} episodes",
        flush=True,
    )
    try:
        from tqdm import tqdm
    except ImportError:  # (tqdm comes with the train extra)
        tqdm = None
    bar = tqdm(total=spec.settings, unit="setting") if tqdm is not None else None

    def progress(done: int, total: int, text: str) -> None:
        if bar is not None:
            bar.update(1)
        else:
            print(f"[{done}/{total}] {text}", flush=True)

    try:
        data = compute(suite, command=command, progress=progress)
    except KeyboardInterrupt:
        print("\ninterrupted: nothing written", file=sys.stderr)
        return 130
    finally:
        if bar is not None:
            bar.close()
    write_atomic(out, json.dumps(data, indent=1) + "\n")
    for name, res in data["tasks"].items():
        counts = np.bincount(res["setting"], minlength=spec.settings)
        top = ", ".join(f"#{k} x{counts[k]}" for k in np.argsort(-counts, kind="stable")[:3] if counts[k])
        iqm = aggregate({m: np.asarray(v) for m, v in res["episodes"].items()})["iae_iqm"]
        print(f"  {name:15s} IQM IAE {iqm:.4g}  most chosen settings: {top}")
    print(f"wrote {out} ({data['wall_time_s']:.0f} s); ship it as {data_path(suite)} to add the oracle's row")
    return 0


if __name__ == "__main__":
    sys.exit(main())
