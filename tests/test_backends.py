"""The backends that run the benchmark's pairs (quad_env.benchmark.backends): the local one is the behaviour without
a backend; the Ray one (tests marked ``ray``, one local Ray instance of 2 CPUs for the module) gives the same
results.json apart from timing fields, the same tuning objective bit for bit, reports a worker's error like the local
run and cancels what is outstanding on Ctrl-C.

Everything runs on a tiny suite (2 tasks, 2 episodes of 150 steps; the tuning objective's of 50 steps).
"""

from __future__ import annotations

import contextlib
import copy
import io
import json
import pickle
import re
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from baselines import tune as T
from quad_env import benchmark, leaderboard
from quad_env.benchmark import backends, runner

TINY = {
    "version": "b1",
    "suite": "tiny_backends",
    "episode_steps": 150,
    "episodes": 2,
    "transient": 0.25,
    "heldout_seed": 10_000_000,
    "reference": "pd_paper",
    "tasks": [{"name": "nominal", "task": "nominal"}, {"name": "pitch90", "task": "singular"}],
    "entrants": [
        {"name": "pd_paper", "policy": "baselines.pd_compensator:PDCompensator", "kwargs": {"eta": 8.0, "xi": 1.0}},
        {"name": "euler_pd", "policy": "baselines.euler_pd:EulerPD", "kwargs": {"reference_branch": "small_roll"}},
        {"name": "geometric", "policy": "baselines.geometric:GeometricLee", "kwargs": {"scale_with_inertia": True}},
    ],
}
EXPLODING = "tests.test_leaderboard:exploding_policy"  # raises at its first step
SLOW = "tests.test_backends:slow_policy"
TIMING = ("started", "finished", "wall_time_s")  # an entrant record's fields that depend on the backend


def slow_policy(env):
    """A factory whose policy takes half a second a step: its pairs take over a minute unless cancelled."""

    def act(obs):
        time.sleep(0.5)
        return np.zeros((obs.shape[0], 3))

    return act


@pytest.fixture(scope="module")
def suite_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("backends") / "tiny.yaml"
    path.write_text(yaml.safe_dump(copy.deepcopy(TINY), sort_keys=False))
    return path


@pytest.fixture(scope="module")
def suite(suite_file):
    return benchmark.load_suite(suite_file)


def comparable(doc: dict) -> dict:
    """A results document without what depends on the backend: timing fields, machine, the runs' records (command,
    timestamps) apart from which entrants were evaluated and which failed."""
    entrants = {
        name: {
            **{k: v for k, v in rec.items() if k not in (*TIMING, "tasks")},
            "tasks": {t: {k: v for k, v in r.items() if k != "wall_time_s"} for t, r in rec["tasks"].items()},
        }
        for name, rec in doc["entrants"].items()
    }
    runs = [{"evaluated": r["evaluated"], "errors": r["errors"], "interrupted": r["interrupted"]} for r in doc["runs"]]
    header = {k: doc[k] for k in ("format", "suite", "settings", "reference", "tasks")}
    return {**header, "entrants": entrants, "runs": runs, **{k: doc[k] for k in ("scores", "ranking", "wins")}}


def untimed(results: dict) -> dict:
    """``{task: evaluate_pair result}`` without the wall times."""
    return {t: {k: v for k, v in r.items() if k != "wall_time_s"} for t, r in results.items()}


# -- the local backend and the remote code path, without Ray ------------------------------------------------------


def ctrl_c():
    raise KeyboardInterrupt


def test_local_backend_runs_in_order_and_cancels_what_is_left():
    started = []
    calls = [(1,), (0,), (2,), (3,)]
    with backends.LocalBackend() as backend:
        assert not backend.remote and backend.workers == 1 and str(backend) == "local"
        batch = backend.map(lambda x: 6 // x, calls, on_start=started.append)
        seen = []
        with batch:
            for outcome in batch:
                seen.append(outcome)
                if outcome.index == 1:  # 6 // 0 raised: its exception comes back, the next call is skipped
                    assert isinstance(outcome.error, ZeroDivisionError) and outcome.result is None
                    assert batch.cancel([2, 0]) == 1  # (call 0 is done: not outstanding)
    assert [(o.index, o.result) for o in seen] == [(0, 6), (1, None), (3, 2)]
    assert started == [0, 1, 3]
    batch = backends.LocalBackend().map(ctrl_c, [(), ()])
    with pytest.raises(KeyboardInterrupt), batch:  # Ctrl-C is not an outcome
        list(batch)
    assert batch.cancel([1]) == 0  # leaving the batch cancelled the rest


def test_local_backend_is_the_default_evaluation(suite):
    entrant = next(e for e in suite.entrants if e.name == "pd_paper")
    doc, errors = runner.evaluate(suite, [entrant], suite.tasks[:1], 2, backend=benchmark.LocalBackend())
    assert errors == []
    direct = benchmark.evaluate_pair(suite, suite.tasks[0], benchmark.prepare(entrant, dict(entrant.kwargs)), 2)
    result = doc["entrants"]["pd_paper"]["tasks"]["nominal"]
    assert {k: v for k, v in result.items() if k != "wall_time_s"} == json.loads(
        json.dumps({k: v for k, v in direct.items() if k != "wall_time_s"})
    )


class _ReversedBatch(benchmark.Batch):
    """The calls of :class:`ReversingBackend`: pickled, then run in this process last first."""

    def __init__(self, fn, calls):
        self.fn, self.calls = pickle.loads(pickle.dumps((fn, list(calls))))  # what a worker would get
        self.pending = list(reversed(range(len(self.calls))))

    def __iter__(self):
        while self.pending:
            i = self.pending.pop(0)
            try:
                outcome = backends.Outcome(i, self.fn(*self.calls[i]))
            except Exception as err:
                outcome = backends.Outcome(i, error=err)
            yield outcome

    def cancel(self, indices):
        gone = set(indices) & set(self.pending)
        self.pending = [i for i in self.pending if i not in gone]
        return len(gone)

    def close(self):
        self.pending = []


class ReversingBackend(benchmark.Backend):
    """A remote backend without Ray: every call's function and arguments go through pickle (which could not take
    ``Prepared.make``), and the calls finish in reverse order."""

    name, remote = "reversing", True

    def map(self, fn, calls, on_start=None):
        return _ReversedBatch(fn, calls)

    def close(self):
        pass


def test_remote_path_ships_picklable_pairs_and_keeps_the_local_order(suite):
    entrants = [e for e in suite.entrants if e.name in ("pd_paper", "euler_pd")]
    local, _ = runner.evaluate(suite, entrants, episodes=2)
    remote, errors = runner.evaluate(suite, entrants, episodes=2, backend=ReversingBackend())
    assert errors == [] and comparable(remote) == comparable(local)
    assert json.dumps(comparable(remote)) == json.dumps(comparable(local))  # key order too
    rec = remote["entrants"]["euler_pd"]
    assert rec["wall_time_s"] == pytest.approx(sum(r["wall_time_s"] for r in rec["tasks"].values()), abs=2e-3)


def test_make_backend_checks_its_arguments():
    assert isinstance(benchmark.make_backend(), benchmark.LocalBackend)
    with pytest.raises(benchmark.LeaderboardError, match="unknown backend 'dask'"):
        benchmark.make_backend("dask")
    with pytest.raises(benchmark.LeaderboardError, match="needs the Ray backend"):
        benchmark.make_backend("local", address="auto")


# -- the CLIs' options, without Ray -----------------------------------------------------------------------------


@pytest.mark.parametrize("cli", [leaderboard.main, T.main], ids=["leaderboard", "tune"])
def test_backend_ray_without_ray_names_the_extra(cli, suite_file, tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError
    with pytest.raises(SystemExit) as exc:
        cli(["--suite", str(suite_file), "--backend", "ray", "--out", str(tmp_path)])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.strip().endswith(f"error: {benchmark.RAY_MISSING}") and len(err.strip().splitlines()) == 1
    assert 'pip install -e ".[scale]" -c constraints.txt' in err
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize("cli", [leaderboard.main, T.main], ids=["leaderboard", "tune"])
def test_address_needs_backend_ray(cli, tmp_path, capsys):
    for argv in (["--address", "auto"], ["--backend", "local", "--address", "auto"]):
        with pytest.raises(SystemExit) as exc:
            cli([*argv, "--out", str(tmp_path)])
        assert exc.value.code == 2
        err = capsys.readouterr().err
        assert "usage:" in err and "error: --address needs --backend ray" in err


# -- Ray ------------------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def ray_instance():
    """A local Ray instance of 2 CPUs for the module; the backends find it initialized and leave it running."""
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False)
    yield ray
    ray.shutdown()


@pytest.fixture(scope="module")
def both_runs(suite_file, tmp_path_factory, ray_instance):
    """The same leaderboard run (3 entrants x 2 tasks, one entrant raising) with ``--backend local`` and ``ray``:
    ``{backend: (exit status, results.json, stderr)}``."""
    runs = {}
    for backend in ("local", "ray"):
        out = tmp_path_factory.mktemp(f"out_{backend}")
        argv = ["--suite", str(suite_file), "--controller", "pd_paper", "euler_pd", "--policy", EXPLODING]
        err = io.StringIO()  # (capsys is per test: this fixture is per module)
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            code = leaderboard.main([*argv, "--episodes", "2", "--out", str(out), "--backend", backend])
        runs[backend] = code, json.loads((out / "results.json").read_text()), err.getvalue()
    return runs


@pytest.mark.ray
def test_ray_leaderboard_equals_the_local_one(both_runs):
    (code_l, local, _), (code_r, remote, err) = both_runs["local"], both_runs["ray"]
    assert code_l == code_r == 1  # (the exploding entrant)
    assert comparable(remote) == comparable(local)
    for key in ("scores", "ranking", "wins"):
        assert remote[key] == local[key]
    assert list(remote["entrants"]) == list(local["entrants"]) == ["pd_paper", "euler_pd"]
    for name, rec in remote["entrants"].items():
        assert list(rec["tasks"]) == ["nominal", "pitch90"] and list(rec) == list(local["entrants"][name])
    assert "backend: ray (2 CPUs)" in err


@pytest.mark.ray
def test_ray_worker_error_is_reported_and_the_entrant_not_written(both_runs):
    for backend, (_, doc, err) in both_runs.items():
        assert re.search(rf"error: entrant '{EXPLODING}' on task '(nominal|pitch90)': RuntimeError: boom", err), err
        assert f"entrants that failed (not written): {EXPLODING}" in err
        assert EXPLODING not in doc["entrants"] and doc["runs"][-1]["errors"] == [EXPLODING], backend
        assert set(doc["entrants"]) == {"pd_paper", "euler_pd"}
    assert both_runs["local"][2].count("error: entrant") == both_runs["ray"][2].count("error: entrant") == 1


@pytest.mark.ray
def test_ray_tuning_objective_equals_the_local_one(suite, ray_instance):
    kwargs = {"k_R": 9.0, "k_Omega": 2.5, "scale_with_inertia": True}
    local = T.TuningObjective(suite, episodes=2, steps=50)
    with benchmark.RayBackend() as backend:
        remote = T.TuningObjective(suite, episodes=2, steps=50, backend=backend)
        assert remote(T.CONTROLLERS["geometric"].policy, kwargs) == local(T.CONTROLLERS["geometric"].policy, kwargs)
        assert untimed(remote.reference_results()) == untimed(local.reference_results())
        assert remote.evaluations == local.evaluations == 4  # (the reference's 2 batches, once)
        with pytest.raises(benchmark.LeaderboardError, match="cannot import module 'nope'"):
            remote.run("nope:X", {})  # resolved in the driver first
    assert ray_instance.is_initialized()  # not started by the backend: left running


@pytest.mark.ray
def test_ray_ctrl_c_cancels_outstanding_pairs_and_keeps_finished_entrants(suite, ray_instance, monkeypatch):
    slow = benchmark.PolicyEntrant(name="slow", policy=SLOW)
    entrants = [next(e for e in suite.entrants if e.name == "pd_paper"), slow]
    step = runner._Progress.step

    def interrupt_after_two(self, *args, **kwargs):  # Ctrl-C once pd_paper's two pairs are in
        step(self, *args, **kwargs)
        if self.done >= 2:
            raise KeyboardInterrupt

    monkeypatch.setattr(runner._Progress, "step", interrupt_after_two)
    t0 = time.perf_counter()
    with benchmark.RayBackend() as backend, pytest.raises(benchmark.EvaluationInterrupted) as stop:
        runner.evaluate(suite, entrants, episodes=2, backend=backend)
    assert list(stop.value.doc["entrants"]) == ["pd_paper"] and stop.value.doc["runs"][-1]["interrupted"]
    # the slow pairs (over a minute each) were cancelled: both CPUs are free again at once
    probe = ray_instance.remote(num_cpus=1)(lambda: 1)
    assert ray_instance.get([probe.remote(), probe.remote()], timeout=20) == [1, 1]
    assert time.perf_counter() - t0 < 40
