"""Tests of baselines.tune on a tiny problem: 2 tasks of the real suite, 4 episodes of 150 steps, budget 6."""

from __future__ import annotations

import inspect
import math
import os
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy import stats

from baselines import tune as T
from baselines.tune import cli, output, tuning
from baselines.tune import objective as tune_objective
from quad_env import benchmark, seeds
from quad_env.benchmark import runner
from quad_env.vector_env import QuadSO3TrackVectorEnv

TASKS = ("nominal", "realistic_torque_limited")  # suite indices 0 and 10: seeds 0-3 and 10000-10003
EPISODES, STEPS, BUDGET = 4, 150, 6
QUIET = lambda s: None  # noqa: E731


@pytest.fixture(scope="module")
def suite():
    return benchmark.load_suite("v1")


@pytest.fixture(scope="module")
def objective(suite):
    tasks = [t for t in suite.tasks if t.name in TASKS]
    return T.TuningObjective(suite, tasks, episodes=EPISODES, steps=STEPS)


@pytest.fixture(scope="module")
def tuned(objective):
    return {name: T.tune(name, objective, budget=BUDGET, log=QUIET) for name in ("pd_compensator", "geometric")}


@pytest.fixture
def tiny_suite(tmp_path):
    """Suite v1's file with only two tasks (the entrants unchanged)."""
    data = yaml.safe_load((benchmark.SUITES / "v1.yaml").read_text())
    data["tasks"] = [t for t in data["tasks"] if t["name"] in TASKS]
    path = tmp_path / "suite.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


# -- the search ------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["pd_compensator", "geometric"])
def test_tuned_gains_no_worse_than_published_on_the_tuning_seeds(tuned, objective, name):
    r = tuned[name]
    spec = T.CONTROLLERS[name]
    assert r.search.nfev <= BUDGET
    published = {**r.kwargs, **r.gains_published}
    f_start, _ = objective(spec.policy, published)
    f_tuned, per_task = objective(spec.policy, r.kwargs)  # re-evaluated: the objective is deterministic
    assert f_start == pytest.approx(r.objective_published, rel=1e-12)
    assert f_tuned == pytest.approx(r.objective_tuned, rel=1e-12)
    assert f_tuned <= f_start
    assert set(per_task) == set(TASKS)
    for g in spec.gains:
        assert g.low <= r.gains_tuned[g.name] <= g.high
    if name == "pd_compensator":  # the published gains are the reference itself
        assert r.objective_published == pytest.approx(1.0, rel=1e-12)
        assert r.gains_published == {"eta": 8.0, "xi": 1.0}
    else:  # non-tuned kwargs of the published entrant are kept
        assert r.kwargs["scale_with_inertia"] is True
        assert r.gains_published == {"k_R": 8.81, "k_Omega": 2.54}


def test_objective_is_the_leaderboard_score(objective, suite):
    """Geometric mean over tasks of the paired per-task ratios to the reference (exp of the IQM of the per-episode
    log-ratios), recomputed from evaluate_pair's per-episode IAEs."""
    kwargs = {"k_R": 12.0, "k_Omega": 2.0, "scale_with_inertia": True}
    results = objective.run("baselines.geometric:GeometricLee", kwargs)
    ref = objective.reference_results()
    ratios = [
        math.exp(stats.trim_mean(np.log(np.divide(results[t]["episodes"]["iae"], ref[t]["episodes"]["iae"])), 0.25))
        for t in TASKS
    ]
    overall, per_task = objective.score(results)
    assert overall == pytest.approx(math.exp(np.mean(np.log(ratios))), rel=1e-12)
    assert per_task == pytest.approx(dict(zip(TASKS, ratios, strict=True)), rel=1e-12)


def test_nelder_mead_respects_budget_and_bounds():
    calls = []

    def f(x):
        calls.append(x.copy())
        return float(np.sum(np.log(x / np.array([20.0, 0.5])) ** 2))

    bounds = [(2.0, 40.0), (0.3, 3.0)]
    res = T.nelder_mead(f, [8.0, 1.0], bounds, budget=25)
    assert len(calls) == res.nfev <= 25
    assert np.array_equal(calls[0], [8.0, 1.0]) and res.fun0 == f(np.array([8.0, 1.0]))
    assert res.fun < 0.1 * res.fun0
    lo, hi = np.array(bounds).T
    assert all(np.all((c >= lo) & (c <= hi)) for c in calls)
    # an optimum outside the box: the search stays inside and walks to the bound
    res = T.nelder_mead(lambda x: float(-np.log(x[0])), [8.0], [(2.0, 40.0)], budget=30)
    assert res.x[0] <= 40.0 and res.x[0] > 20.0
    # budget 1: just the start
    res = T.nelder_mead(f, [8.0, 1.0], bounds, budget=1)
    assert res.nfev == 1 and np.array_equal(res.x, [8.0, 1.0])


# -- seeds -----------------------------------------------------------------------------------------------------------


def test_only_tuning_seeds_are_used(suite, monkeypatch):
    used = []
    original = tune_objective.evaluate_pair

    def spy(run_suite, task, prepared, episodes):
        used.extend(range(run_suite.task_seed(task), run_suite.task_seed(task) + episodes))
        result = original(run_suite, task, prepared, episodes)
        assert result["seed"] == run_suite.task_seed(task)
        return result

    monkeypatch.setattr(tune_objective, "evaluate_pair", spy)
    tasks = [t for t in suite.tasks if t.name in TASKS]
    obj = T.TuningObjective(suite, tasks, episodes=EPISODES, steps=STEPS, seed_offset=500)
    r = T.tune("pd_compensator", obj, budget=2, log=QUIET)
    assert used and all(s in T.TUNING_SEEDS for s in used)
    assert min(used) >= 500 and max(used) < benchmark.HELDOUT_MIN
    assert r.seeds == {"nominal": [500, 503], "realistic_torque_limited": [10500, 10503]}
    assert set(used) == {s for a, b in r.seeds.values() for s in range(a, b + 1)}


def test_seeds_outside_the_tuning_range_are_rejected(suite):
    # the full suite: task 11 starts at offset + 11000
    assert T.tuning_seeds(suite.tasks, 8, 0)["realistic_liquid"] == [11000, 11007]
    assert T.tuning_seeds(suite.tasks, 8, 100_000 - 11_008)["realistic_liquid"] == [99_992, 99_999]
    for offset in (100_000 - 11_007, -1, benchmark.HELDOUT_MIN):
        with pytest.raises(T.TuneError, match="tuning seeds"):
            T.tuning_seeds(suite.tasks, 8, offset)
    with pytest.raises(T.TuneError) as err:  # the message is the seed policy's, naming the task
        T.tuning_seeds(suite.tasks, 8, benchmark.HELDOUT_MIN)
    problem = seeds.seed_problem(benchmark.HELDOUT_MIN, 8, "tuning")
    assert str(err.value) == f"task 'nominal': {problem}; choose another --seed-offset"
    assert "held-out seeds" in problem and T.TUNING_SEEDS is seeds.RANGES["tuning"]
    with pytest.raises(T.TuneError, match="episodes"):
        T.tuning_seeds(suite.tasks, 0, 0)


# -- output ----------------------------------------------------------------------------------------------------------


def _build(kwargs_file: Path, policy: str, task: str = "nominal"):
    """Build the controller as the leaderboard does for an entrant with this kwargs_file."""
    entrant = benchmark.Entrant(name="x_tuned", policy=policy, kwargs={}, kwargs_file=str(kwargs_file))
    kwargs = benchmark.effective_kwargs(entrant)
    env = QuadSO3TrackVectorEnv(num_envs=2, task=task)
    try:
        return kwargs, benchmark.prepare(entrant, kwargs).make(env)
    finally:
        env.close()


def test_cli_writes_a_kwargs_file_the_leaderboard_can_use(tiny_suite, tmp_path, capsys):
    out = tmp_path / "tuned"
    argv = ["--suite", str(tiny_suite), "--controller", "geometric", "pd_compensator"]
    argv += ["--episodes", str(EPISODES), "--steps", str(STEPS), "--budget", "3", "--out", str(out)]
    assert T.main(argv) == 0
    printed = capsys.readouterr().out
    assert "wall time" in printed and "summary" in printed
    assert sorted(p.name for p in out.iterdir()) == ["geometric.yaml", "pd_compensator.yaml"]  # no temp files

    kwargs, controller = _build(out / "pd_compensator.yaml", "baselines.pd_compensator:PDCompensator")
    assert set(kwargs) == {"eta", "xi"}
    assert (controller.eta, controller.xi) == (kwargs["eta"], kwargs["xi"])
    kwargs, controller = _build(out / "geometric.yaml", "baselines.geometric:GeometricLee")
    assert set(kwargs) == {"k_R", "k_Omega", "scale_with_inertia"}

    meta = T.read_metadata(out / "pd_compensator.yaml")
    assert meta["objective_published"] == pytest.approx(1.0)
    assert meta["objective_tuned"] <= meta["objective_published"]
    assert meta["gains_tuned"] == yaml.safe_load((out / "pd_compensator.yaml").read_text())
    assert (meta["episodes"], meta["steps"], meta["budget"]) == (EPISODES, STEPS, 3)
    assert meta["evaluations"] <= 3 and meta["tasks"] == list(TASKS)
    assert meta["seeds"] == {"nominal": [0, 3], "realistic_torque_limited": [1000, 1003]}  # indices 0, 1 here
    assert all(s in T.TUNING_SEEDS for pair in meta["seeds"].values() for s in pair)
    assert meta["command"].startswith("python -m baselines.tune --suite")
    assert meta["date"] and meta["suite"]["name"] == "quad_so3_track"
    assert len(meta["policy_source_sha256"]) == 16
    # The suite beside the output directory reads the tuned gains as its kwargs_file entries (tuned/<name>.yaml).
    suite = benchmark.load_suite(tiny_suite)
    assert out == suite.directory / "tuned"
    by_name = {e.name: e for e in suite.entrants}
    assert benchmark.effective_kwargs(by_name["pd_tuned"], suite.directory) == meta["gains_tuned"]
    assert benchmark.effective_kwargs(by_name["adaptive_tuned"], suite.directory) is None  # not tuned here: skipped


def test_default_output_is_outside_the_package():
    assert T.DEFAULT_OUT == Path("results", "tuned") and not T.DEFAULT_OUT.is_absolute()
    assert cli.build_parser().parse_args([]).out == T.DEFAULT_OUT  # relative to the working directory
    assert cli.build_parser().parse_args([]).suite == benchmark.DEFAULT_SUITE


def test_write_is_atomic(tmp_path, monkeypatch):
    path = tmp_path / "pd_compensator.yaml"
    T.write_tuned(path, {"eta": 9.0, "xi": 0.9}, {"policy": "p", "note": "first"})
    assert yaml.safe_load(path.read_text()) == {"eta": 9.0, "xi": 0.9}
    assert T.read_metadata(path)["note"] == "first"
    assert [p.name for p in tmp_path.iterdir()] == [path.name]
    before = path.read_text()

    def broken_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(OSError, match="disk full"):
        T.write_tuned(path, {"eta": 10.0, "xi": 1.1}, {"note": "second"})
    monkeypatch.undo()
    assert path.read_text() == before  # the old file is untouched
    assert [p.name for p in tmp_path.iterdir()] == [path.name]  # and no temp file is left behind
    assert os.stat(path).st_mode & 0o777 == 0o644


# -- errors ----------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--controller", "nope"], "invalid choice: 'nope'"),
        (["--budget", "0"], "must be >= 1"),
        (["--budget", "x"], "expected an integer"),
        (["--episodes", "0"], "must be >= 1"),
        (["--steps", "50"], "transient"),
        (["--tasks", "nope"], "unknown task 'nope'"),
        (["--tasks", "nomnal"], "unknown task 'nomnal' (did you mean 'nominal'?)"),
        (["--seed-offset", "95000"], "tuning seeds"),
        (["--suite", "/nonexistent/suite.yaml"], "cannot read suite file"),
    ],
)
def test_bad_arguments_give_clean_errors(argv, message, capsys, tmp_path):
    with pytest.raises(SystemExit) as exc:
        T.main([*argv, "--out", str(tmp_path)])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert not any(tmp_path.iterdir())


@pytest.fixture
def no_evaluation(monkeypatch):
    monkeypatch.setattr(tune_objective, "evaluate_pair", lambda *a, **k: pytest.fail("evaluated despite bad input"))


def test_out_that_cannot_be_written_is_refused_before_tuning(tmp_path, capsys, no_evaluation):
    a_file = tmp_path / "a_file"
    a_file.write_text("mine")
    for out, message in [(a_file, "is a file, not a directory"), (a_file / "sub", "cannot be created")]:
        with pytest.raises(SystemExit) as exc:
            T.main(["--controller", "geometric", "--out", str(out)])
        assert exc.value.code == 2
        err = capsys.readouterr().err
        assert f"error: --out {out} " in err and message in err
        assert len(err.strip().splitlines()) == 1 and "usage:" not in err  # one line
    assert a_file.read_text() == "mine"


def test_cold_cache_note_and_a_failed_write_loses_no_tuning(tiny_suite, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(runner, "cache_is_warm", lambda: False)

    def disk_full(path, text):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(output, "write_atomic", disk_full)
    argv = ["--suite", str(tiny_suite), "--controller", "pd_compensator", "--tasks", "nominal"]
    assert T.main([*argv, "--episodes", "2", "--steps", str(STEPS), "--budget", "1", "--out", str(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert "compiling the simulator's kernels (first run only" in err
    assert "No space left on device" in err
    assert "the tuned kwargs of 'pd_compensator' were {'eta': 8.0, 'xi': 1.0}" in err  # budget 1: the start


def test_bad_api_arguments_raise_tune_error(objective):
    with pytest.raises(T.TuneError, match="unknown controller 'nope'"):
        T.tune("nope", objective, budget=3, log=QUIET)
    for budget in (0, -1, 2.5, True):
        with pytest.raises(T.TuneError, match="budget"):
            T.tune("pd_compensator", objective, budget=budget, log=QUIET)
    with pytest.raises(T.TuneError, match="budget"):
        T.nelder_mead(lambda x: 0.0, [1.0], [(0.5, 2.0)], budget=0)
    with pytest.raises(T.TuneError, match="outside the bounds"):
        T.nelder_mead(lambda x: 0.0, [3.0], [(0.5, 2.0)], budget=2)


@pytest.mark.parametrize("name", list(T.CONTROLLERS))
def test_every_tuned_gain_is_a_constructor_argument(name):
    spec = T.CONTROLLERS[name]
    try:
        cls = benchmark.resolve(spec.policy, spec.name)
    except benchmark.LeaderboardError as err:  # the adaptive controller is still a draft elsewhere
        pytest.skip(f"{spec.policy} not importable: {err}")
    params = inspect.signature(cls).parameters
    for g in spec.gains:
        assert g.path[0] in params, (spec.name, g.name)
        assert 0 < g.low < g.high
        if g.axes or len(g.path) > 1:  # a bound per axis group, or a filter option
            assert g.path[0] in ("integral_bound", "observer_bound", "attitude_filter"), g.name
    bounds = {g.name: g for g in spec.gains if g.axes}
    for keyword in ("integral_bound", "observer_bound"):
        if any(g.path[0] == keyword for g in spec.gains):  # both axis groups, each once
            assert sorted(g.axes for g in bounds.values() if g.path[0] == keyword) == [T.ROLL_PITCH, T.YAW]


def test_a_gain_reads_and_writes_its_axes_and_options():
    """A roll-pitch bound writes the first two components of the per-axis keyword, the yaw bound the third; a
    filter cutoff an option inside attitude_filter; the kwargs given are not changed."""
    rp, yaw = (g for g in T.CONTROLLERS["pd_observer"].gains if g.axes)
    cutoff = T.FILTER_GAINS[1]
    start = {"eta": 8.0, "observer_bound": [0.1, 0.1, 0.01], "attitude_filter": {"rate_filter": "model"}}
    assert (rp.read(start), yaw.read(start), cutoff.read(start)) == (0.1, 0.01, None)
    kwargs = dict(start)
    rp.write(kwargs, 1.5)
    yaw.write(kwargs, 0.002)
    cutoff.write(kwargs, 80.0)
    assert kwargs == {"eta": 8.0, "observer_bound": [1.5, 1.5, 0.002],
                      "attitude_filter": {"rate_filter": "model", "rate_cutoff": 80.0}}  # fmt: skip
    assert start == {"eta": 8.0, "observer_bound": [0.1, 0.1, 0.01], "attitude_filter": {"rate_filter": "model"}}
    assert rp.read({"observer_bound": 0.3}) == 0.3  # (a scalar bound is the same on every axis)
    with pytest.raises(T.TuneError, match="observer_bound_yaw.*set no observer_bound"):
        yaw.write({}, 0.01)


def test_the_bounds_start_from_the_published_entrant_and_step_wider():
    """The start point of pd_observer_filtered is its published entrant's (suite v3), bounds and cutoffs included;
    the initial simplex steps x4 on the roll-pitch bound and x2 on the yaw bound and the cutoffs."""
    suite = benchmark.load_suite("v3")
    base, start = tuning.start_kwargs(T.CONTROLLERS["pd_observer_filtered"], suite)
    assert start == {"eta": 8.0, "xi": 1.0, "observer_bandwidth": 4.0, "observer_bound_roll_pitch": 0.1,
                     "observer_bound_yaw": 0.01, "attitude_cutoff": 10.0, "rate_cutoff": 40.0}  # fmt: skip
    assert base["attitude_filter"] == {"attitude_cutoff": 10.0, "rate_cutoff": 40.0}
    seen = []
    T.nelder_mead(lambda x: seen.append(x) or float(np.sum(np.log(x) ** 2)), [1.0, 1.0], [(0.1, 10.0)] * 2, budget=3,
                  step=[math.log(4.0), math.log(2.0)])  # fmt: skip
    np.testing.assert_allclose(seen, [[1.0, 1.0], [4.0, 1.0], [1.0, 2.0]])


def test_ctrl_c_keeps_the_controllers_tuned_before_it(tiny_suite, tmp_path, capsys, monkeypatch):
    real_tune = T.tune

    def interrupted_at_geometric(name, *args, **kwargs):
        if name == "geometric":
            raise KeyboardInterrupt
        return real_tune(name, *args, **kwargs)

    monkeypatch.setattr(cli, "tune", interrupted_at_geometric)
    argv = ["--suite", str(tiny_suite), "--controller", "pd_compensator", "geometric", "--tasks", "nominal"]
    out = tmp_path / "tuned"
    assert T.main([*argv, "--episodes", "2", "--steps", str(STEPS), "--budget", "1", "--out", str(out)]) == 130
    assert sorted(p.name for p in out.iterdir()) == ["pd_compensator.yaml"]
    assert "interrupted; written before it: pd_compensator" in capsys.readouterr().err
