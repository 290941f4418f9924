"""The benchmark and its CLI: suite validation, determinism, ranking sanity, merging, atomic writes, models, HTML.

Everything runs on a tiny suite (3 tasks, 8 episodes of 150 steps) written to a temporary directory.
"""

import base64
import copy
import importlib.resources
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from quad_env import benchmark, leaderboard
from quad_env.benchmark import cli, runner
from quad_env.benchmark.html import entrant_styles, inline_markdown
from quad_env.evaluation import METRICS
from quad_env.schema import ConfigError, parse_yaml
from quad_env.sim.step import cache_is_warm
from quad_env.tasks import get_task

TINY = {
    "version": "t1",
    "suite": "tiny",
    "episode_steps": 150,
    "episodes": 8,
    "transient": 1.0,
    "heldout_seed": 10_000_000,
    "reference": "pd_paper",
    "tasks": [
        {"name": "nominal", "task": "nominal"},
        {"name": "pitch90", "task": "singular"},
        {"name": "liquid", "task": {"preset": "liquid", "nominal_factor": 0.8}, "env": {"max_torque": 1.0}},
    ],
    "entrants": [
        {"name": "pd_paper", "policy": "baselines.pd_compensator:PDCompensator", "kwargs": {"eta": 8.0, "xi": 1.0}},
        {"name": "pd_tuned", "policy": "baselines.pd_compensator:PDCompensator", "kwargs_file": "/nonexistent/x.yaml"},
        {"name": "euler_pd", "policy": "baselines.euler_pd:EulerPD", "kwargs": {"reference_branch": "small_roll"}},
        {"name": "zero_torque", "policy": "baselines.trivial:ZeroTorque", "kwargs": {}},
        {
            "name": "pd_true_inertia",
            "policy": "baselines.pd_compensator:PDCompensator",
            "kwargs": {"use_true_inertia": True},
            "privileged": True,
        },
    ],
}

CALLS: list = []


def fake_loader(run_dir, env):
    """A trained model's loader as policy.json names it: here a policy that applies no torque."""
    CALLS.append(Path(run_dir))
    return lambda obs: np.zeros((obs.shape[0], 3), dtype=np.float32)


def exploding_policy(env):
    """A factory whose policy raises at its first step (after the CLI's construction check has passed)."""

    def act(obs):
        raise RuntimeError("boom")

    return act


def interrupting_policy(env):
    """A factory whose policy is interrupted (Ctrl-C) at its first step."""

    def act(obs):
        raise KeyboardInterrupt

    return act


def write_suite(path: Path, **changes) -> Path:
    suite = copy.deepcopy(TINY)
    suite.update(changes)
    path.write_text(yaml.safe_dump(suite, sort_keys=False))
    return path


def run(*argv) -> int:
    return leaderboard.main([str(a) for a in argv])


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """The tiny suite and one full run of it: (suite path, out dir, results)."""
    root = tmp_path_factory.mktemp("lb")
    suite = write_suite(root / "tiny.yaml")
    out = root / "out"
    assert run("--suite", suite, "--out", out) == 0
    return suite, out, json.loads((out / "results.json").read_text())


@pytest.fixture
def out_copy(tiny, tmp_path):
    """A private copy of the fixture's output directory."""
    dest = tmp_path / "out"
    shutil.copytree(tiny[1], dest)
    return dest


# -- suite validation -------------------------------------------------------------------------------------------


def test_packaged_suite_is_valid_and_resolvable():
    suite = benchmark.load_suite("v1")  # the ideal track (the default suite, v2: tests/test_suite_v2.py)
    assert suite.path.endswith("quad_env/benchmark/suites/v1.yaml") and suite.version == "1" and not suite.ranked
    assert suite.digest() == "002235efbbeae4fe"  # suite v1's tasks as resolved: a change is a new digest
    assert (suite.episode_steps, suite.episodes, suite.transient, suite.heldout_seed) == (1000, 32, 1.0, 10_000_000)
    names = [t.name for t in suite.tasks]
    assert names == [
        "nominal", "scenario1", "scenario2", "scenario3", "random_payload", "liquid", "pitch90", "through_pi",
        "hard_mix", "realistic", "realistic_torque_limited", "realistic_liquid",
    ]  # fmt: skip
    assert [suite.task_seed(t) for t in suite.tasks[:3]] == [10_000_000, 10_001_000, 10_002_000]
    hard = get_task(suite.tasks[names.index("hard_mix")].task)
    assert hard.initial.angle == (0.0, 0.8) < (np.pi / 2,) and hard.inertia_scale == (0.9, 1.3)
    assert get_task(suite.tasks[names.index("realistic_liquid")].task).nominal_factor == 0.8
    assert suite.tasks[names.index("realistic_torque_limited")].env == {"max_torque": 0.5}
    by_name = {e.name: e for e in suite.entrants}
    assert suite.reference == "pd_paper" and by_name["pd_true_inertia"].privileged
    assert by_name["pd_tuned"].kwargs_file == "tuned/pd_compensator.yaml"  # beside the suite file
    for e in suite.entrants:  # every "module:attr" imports (lazily, as the CLI does)
        assert callable(benchmark.resolve(e.policy, e.name))
        assert benchmark.effective_kwargs(e, suite.directory) is not None  # every shipped kwargs_file exists


def test_an_entrant_by_name():
    suite = benchmark.parse_suite(copy.deepcopy(TINY))
    assert suite.entrant("euler_pd") is suite.entrants[2] and suite.entrant(suite.reference).name == "pd_paper"
    listing = "pd_paper, pd_tuned, euler_pd, zero_torque, pd_true_inertia"
    with pytest.raises(
        benchmark.LeaderboardError, match=f"^'pd_papr' is not an entrant of suite 'tiny'; entrants: {listing}$"
    ):
        suite.entrant("pd_papr")


def test_default_suite_is_package_data():
    """The default suite is read through importlib.resources, from any working directory."""
    resource = importlib.resources.files("quad_env.benchmark").joinpath("suites", "v3.yaml")
    assert benchmark.DEFAULT_SUITE == Path(os.fspath(resource)) and benchmark.DEFAULT_SUITE.is_file()
    from_text = benchmark.parse_suite(parse_yaml(resource.read_text(encoding="utf-8")))
    assert from_text.digest() == benchmark.load_suite().digest()
    tuned = importlib.resources.files("quad_env.benchmark").joinpath("suites", "tuned")
    assert sorted(p.name for p in tuned.iterdir()) == ["adaptive.yaml", "geometric.yaml", "pd_compensator.yaml"]


def test_relative_kwargs_file_starts_at_the_suite_directory(tmp_path, monkeypatch):
    (tmp_path / "suite" / "gains").mkdir(parents=True)
    (tmp_path / "suite" / "gains" / "pd.yaml").write_text("eta: 6.0\n")
    entrants = [*TINY["entrants"][:1], {**TINY["entrants"][1], "kwargs_file": "gains/pd.yaml"}]
    suite = benchmark.load_suite(write_suite(tmp_path / "suite" / "s.yaml", entrants=entrants))
    monkeypatch.chdir(tmp_path)  # not the suite's directory
    assert benchmark.effective_kwargs(suite.entrants[1], suite.directory) == {"eta": 6.0}
    assert benchmark.effective_kwargs(suite.entrants[1]) is None  # relative to the working directory: missing


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"episods": 8}, r"episods: unknown key; valid keys: version, suite, .*entrants"),
        ({"tasks": [{"name": "a", "task": "nominal", "seed": 3}]}, r"tasks\[0\]\.seed: unknown key"),
        (
            {"tasks": [{"name": "a", "task": "nominal", "env": {"max_torq": 1}}]},
            r"tasks\[0\]\.env: unknown key 'max_torq'; valid keys: .*max_torque",
        ),
        (
            {"tasks": [{"name": "a", "task": {"preset": "nominal", "payloadd": {}}}]},
            r"tasks\[0\]: task 'a': unknown key task\.payl",
        ),
        ({"entrants": [{"name": "pd_paper", "policy": "a:b", "gains": {}}]}, r"entrants\[0\]\.gains: unknown key"),
        (
            {"tasks": [{"name": "a", "task": "nominal"}, {"name": "a", "task": "payload"}]},
            "tasks: duplicate task name 'a'",
        ),
        ({"entrants": [TINY["entrants"][0], TINY["entrants"][0]]}, "entrants: duplicate entrant name 'pd_paper'"),
        ({"heldout_seed": 999_999}, "heldout_seed: seed 999,999 is not in the held-out seeds >= 10,000,000; 999,999"),
        ({"heldout_seed": 9_999_999}, "heldout_seed: seed 9,999,999 is not in the held-out seeds >= 10,000,000"),
        ({"episodes": 1001}, r"episodes: Input should be less than or equal to 1000"),
        ({"episodes": 0}, r"episodes: Input should be greater than or equal to 1"),
        ({"version": 1}, r"version: must be a non-empty string \(quote it"),
        ({"episodes": "8"}, r"episodes: Input should be a valid integer \(got '8'\)"),
        ({"episode_steps": 150.0}, r"episode_steps: Input should be a valid integer"),
        ({"transient": 2.0}, r"transient: must lie in \(0, 1.5\) s"),
        ({"transient": True}, r"transient: Input should be a valid number"),
        ({"reference": "nobody"}, r"reference: 'nobody' is not an entrant; entrants: pd_paper"),
        ({"reference": "pd_tuned"}, r"reference: 'pd_tuned' must be a non-privileged entrant without kwargs_file"),
        ({"entrants": [{"name": "pd_paper", "policy": "no_colon"}]}, r"entrants\[0\]\.policy: expected 'module:attr'"),
        ({"entrants": [{**TINY["entrants"][0], "privileged": "no"}]}, r"entrants\[0\]\.privileged: Input should be"),
        ({"entrants": [{**TINY["entrants"][0], "kwargs": {"not an id": 1}}]}, r"entrants\[0\]\.kwargs: keyword"),
        ({"tasks": []}, r"tasks: List should have at least 1 item"),
        ({"tasks": [{"name": "a", "task": ["nominal"]}]}, r"tasks\[0\]\.task: must be a preset name"),
        ({"suite": None}, r"suite: Input should be a valid string"),
        (
            {"tasks": [{"name": "a", "task": {"payload": {"kind": "box", "change": "drop", "change_time": [20, 30]}}}]},
            r"tasks: task 'a': payload.change_time \[20, 30\] s must lie within the episode, \[0, 1.5\) s",
        ),
        (
            {"tasks": [{"name": "a", "task": {"disturbance": {"gust_magnitude": [0.1, 0.2], "gust_time": [1, 1.5]}}}]},
            r"tasks: task 'a': disturbance.gust_time \[1, 1.5\] s must lie within the episode",
        ),
        (
            {"tasks": [{"name": "a", "task": {"preset": "real", "actuator": {"fault_loss": [0.2, 0.3]}}}]},
            r"tasks: task 'a': actuator.fault_time \[1, 9\] s must lie within the episode",
        ),
        (
            {"tasks": [{"name": "a", "task": {"payload": {"kind": "liquid", "slosh_start": [1, 60]}}}]},
            r"tasks: task 'a': payload.slosh_start \[1, 60\] s must lie within the episode",
        ),
    ],
)
def test_suite_errors_name_the_problem(tmp_path, change, message):
    path = write_suite(tmp_path / "s.yaml", **change)
    with pytest.raises(benchmark.LeaderboardError, match=message) as err:
        benchmark.load_suite(path)
    assert isinstance(err.value, ConfigError) and isinstance(err.value, ValueError)
    assert str(err.value).startswith(f"suite {path}:")  # names the file, then the key


def test_every_problem_of_a_suite_is_reported_at_once(tmp_path):
    """An unknown key, a string where an integer belongs and a held-out seed too low, each by dotted path."""
    tasks = [{"name": "a", "task": "nominal", "env": {"max_torque": 1.0}, "sede": 1}]
    path = write_suite(tmp_path / "s.yaml", episodes="32", heldout_seed=123, tasks=tasks)
    with pytest.raises(ConfigError) as err:
        benchmark.load_suite(path)
    lines = str(err.value).splitlines()[1:]
    assert [line.split(":")[0].strip() for line in lines] == ["episodes", "heldout_seed", "tasks[0].sede"]
    assert "Input should be a valid integer (got '32')" in lines[0]
    assert "is not in the held-out seeds >= 10,000,000" in lines[1] and "unknown key" in lines[2]


def test_yaml_12_floats_in_a_suite(tmp_path):
    """``1e-3`` is a float (YAML 1.2), not the string PyYAML's YAML 1.1 resolver makes of it."""
    path = tmp_path / "s.yaml"
    text = write_suite(tmp_path / "ok.yaml").read_text().replace("max_torque: 1.0", "control_dt: 1e-2")
    path.write_text(text)
    assert benchmark.load_suite(path).tasks[2].env == {"control_dt": 1e-2}


def test_the_physics_step_is_the_suites(tmp_path):
    """One physics step for every task: the suite's (its envs use it), in the digest only when not the default;
    a task may not set its own, and every task's control step must be a whole number of it."""
    default = benchmark.load_suite(write_suite(tmp_path / "a.yaml"))
    declared = benchmark.load_suite(write_suite(tmp_path / "b.yaml", physics_dt=0.001))
    coarse = benchmark.load_suite(write_suite(tmp_path / "c.yaml", physics_dt=0.002))
    assert default.physics_dt == declared.physics_dt == 0.001 and default.digest() == declared.digest()
    assert coarse.digest() != default.digest()
    env = benchmark.task_env(coarse, coarse.tasks[0], False, 2)
    try:
        assert env.core.physics_dt == 0.002 and env.core.n_substeps == 5
    finally:
        env.close()
    suite = copy.deepcopy(TINY)
    suite["tasks"][0]["env"] = {"physics_dt": 0.002}
    with pytest.raises(ValueError, match=r"tasks\[0\]\.env: physics_dt is the suite's"):
        benchmark.parse_suite(suite)
    with pytest.raises(ValueError, match=r"task '\w+' with the suite's physics_dt 0.003 s: control_dt must be a whole"):
        benchmark.load_suite(write_suite(tmp_path / "d.yaml", physics_dt=0.003))


def test_duplicate_yaml_key_is_an_error(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(write_suite(tmp_path / "ok.yaml").read_text() + "episodes: 4\n")
    with pytest.raises(ValueError, match="duplicate key 'episodes'"):
        benchmark.load_suite(path)


def test_reading_a_suite_builds_no_env(monkeypatch):
    """Validation checks each task and its env options without building a core (nothing compiled, no helper
    process), and still names a bad option with its range."""
    from quad_env.core import TrackingCore

    def forbidden(self):
        raise AssertionError("a core was built while reading a suite")

    monkeypatch.setattr(TrackingCore, "_make_views", forbidden)
    suite = benchmark.load_suite("v3")
    assert [t._control_dt for t in suite.tasks] == [0.01] * len(suite.tasks)
    bad = {**TINY, "tasks": [{**TINY["tasks"][0], "env": {"max_rate": -1.0}}]}
    with pytest.raises(ValueError, match=r"max_rate must lie in \[0.001, 10000\] rad/s"):
        benchmark.parse_suite(bad)


def test_seed_check_rejects_the_training_range():
    benchmark.check_seeds(10_000_000, 12, 32)
    with pytest.raises(ValueError, match="is not in the held-out seeds >= 10,000,000; 100,000 is one of the training"):
        benchmark.check_seeds(100_000, 12, 32)


# -- evaluation -------------------------------------------------------------------------------------------------


def test_results_layout(tiny):
    _, _, doc = tiny
    assert doc["suite"]["name"] == "tiny" and doc["suite"]["version"] == "t1"
    assert doc["settings"]["episodes"] == 8 and not doc["settings"]["reduced"]
    assert [t["seed"] for t in doc["tasks"]] == [10_000_000, 10_001_000, 10_002_000]
    assert "pd_tuned" not in doc["entrants"]  # its kwargs_file does not exist: skipped
    res = doc["entrants"]["pd_paper"]["tasks"]["nominal"]
    assert len(res["mean_error"]) == 150 and set(res["episodes"]) == set(METRICS)
    assert len(res["episodes"]["iae"]) == 8
    assert res["aggregate"]["iae_iqm"] > 0 and doc["machine"]["cpu_count"] >= 1
    assert doc["entrants"]["pd_paper"]["kwargs"] == {"eta": 8.0, "xi": 1.0}
    assert doc["scores"]["pd_paper"]["overall"] == pytest.approx(1.0)
    assert doc["format"] == benchmark.RESULTS_FORMAT == 2


def test_paired_scores_and_wins_in_the_results(tiny):
    """The scores are compute_scores' of the stored episodes, with CIs; every two entrants have a verdict."""
    _, out, doc = tiny
    assert {k: doc[k] for k in ("scores", "ranking", "wins")} == json.loads(json.dumps(benchmark.compute_scores(doc)))
    euler = doc["scores"]["euler_pd"]
    for head in ("overall", "transient", "tracking"):
        low, high = euler[f"{head}_ci"]
        assert low <= euler[head] <= high
    assert set(euler["tasks"]) == set(euler["tasks_ci"]) == {"nominal", "pitch90", "liquid"}
    win = doc["wins"]["pd_paper"]["zero_torque"]
    assert (win["overall"], win["tasks_won"], win["tasks_lost"]) == (-1, 3, 0) and win["ratio"] < 0.2
    assert doc["wins"]["zero_torque"]["pd_paper"]["overall"] == 1
    assert set(doc["wins"]) == set(doc["entrants"])  # the privileged entrant is compared too
    md = (out / "leaderboard.md").read_text()
    assert "## Pairwise wins" in md and "| entrant | pd_paper | euler_pd | zero_torque |" in md
    row = next(line for line in md.splitlines() if line.startswith("| zero_torque | ▼ "))
    assert row.endswith("| — |") and "(0/3)" in row.split("|")[2]
    assert "| pd_true_inertia (p) |" in md  # the privileged entrant's row in the per-task tables, marked


def test_refuses_results_of_the_previous_format(tiny, out_copy, capsys, no_evaluation):
    path = out_copy / "results.json"
    old = json.loads(path.read_text())
    old["format"] = 1
    path.write_text(json.dumps(old))
    before = path.read_bytes()
    with pytest.raises(SystemExit) as exc:
        run("--suite", tiny[0], "--controller", "zero_torque", "--out", out_copy)
    err = _one_line_error(capsys, exc)
    assert f"{path} has results format 1, not 2: its scores and transient IAEs are defined otherwise" in err
    assert "another --out" in err and path.read_bytes() == before


def test_evaluation_is_deterministic(tiny, tmp_path):
    suite, _, first = tiny
    assert run("--suite", suite, "--controller", "pd_paper", "zero_torque", "--out", tmp_path / "again") == 0
    again = json.loads((tmp_path / "again" / "results.json").read_text())
    for name in ("pd_paper", "zero_torque"):
        for task in ("nominal", "pitch90", "liquid"):
            a, b = first["entrants"][name]["tasks"][task], again["entrants"][name]["tasks"][task]
            assert a["aggregate"] == b["aggregate"]
            assert a["episodes"] == b["episodes"] and a["mean_error"] == b["mean_error"]


def test_ranking_sanity(tiny):
    _, _, doc = tiny
    ents = doc["entrants"]

    def iqm(name, task):
        return ents[name]["tasks"][task]["aggregate"]["iae_iqm"]

    for task in ("nominal", "pitch90", "liquid"):
        assert iqm("pd_paper", task) < 0.2 * iqm("zero_torque", task)
    euler = ents["euler_pd"]["tasks"]["pitch90"]["aggregate"]
    assert euler["failure_rate"] > 0 or euler["iae_iqm"] > 3 * iqm("pd_paper", "pitch90")
    assert doc["ranking"] == ["pd_paper", "euler_pd", "zero_torque"]  # privileged pd_true_inertia is not ranked
    assert doc["scores"]["zero_torque"]["overall"] > 10
    assert doc["scores"]["pd_true_inertia"]["overall"] is not None


# -- merging ----------------------------------------------------------------------------------------------------


def test_merge_keeps_earlier_entrants(tiny, out_copy):
    suite, _, before = tiny
    assert run("--suite", suite, "--controller", "zero_torque", "--out", out_copy) == 0
    after = json.loads((out_copy / "results.json").read_text())
    assert set(after["entrants"]) == set(before["entrants"])
    assert after["entrants"]["euler_pd"] == before["entrants"]["euler_pd"]  # kept as it was
    assert after["entrants"]["zero_torque"]["run"] == 1 and len(after["runs"]) == 2  # replaced by the new run
    assert after["runs"][1]["evaluated"] == ["zero_torque"]  # the reference was not re-run: results exist
    assert "euler_pd" in (out_copy / "leaderboard.md").read_text()


def test_refuses_to_merge_another_version(tiny, out_copy, tmp_path, capsys):
    suite = write_suite(tmp_path / "v2.yaml", version="t2")
    before = (out_copy / "results.json").read_bytes()
    with pytest.raises(SystemExit) as exc:
        run("--suite", suite, "--controller", "zero_torque", "--out", out_copy)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "version 't1'" in err and "'t2'" in err and "another --out" in err
    assert (out_copy / "results.json").read_bytes() == before


def test_refuses_to_merge_changed_tasks_under_one_version(tiny, out_copy, tmp_path, capsys):
    tasks = copy.deepcopy(TINY["tasks"])
    tasks[0]["task"] = {"preset": "nominal", "initial": {"angle": [0.0, 0.5]}}
    with pytest.raises(SystemExit):
        run("--suite", write_suite(tmp_path / "s.yaml", tasks=tasks), "--controller", "pd_paper", "--out", out_copy)
    assert "changed since" in capsys.readouterr().err


@pytest.mark.parametrize("extra", [["--episodes", "4"], ["--tasks", "nominal"]])
def test_refuses_to_merge_other_settings(tiny, out_copy, capsys, extra):
    suite = tiny[0]
    with pytest.raises(SystemExit):
        run("--suite", suite, "--controller", "zero_torque", "--out", out_copy, *extra)
    err = capsys.readouterr().err
    assert "other run settings" in err and ("episodes" in err or "tasks" in err)


# -- atomic writes ----------------------------------------------------------------------------------------------


def _snapshot(out: Path) -> dict:
    return {p.name: p.read_bytes() for p in out.iterdir()}


def test_crash_while_writing_json_leaves_old_files(tiny, out_copy, monkeypatch):
    doc = json.loads((out_copy / "results.json").read_text())
    doc["ranking"] = list(reversed(doc["ranking"]))
    before = _snapshot(out_copy)

    def broken_dump(obj, fh, **kwargs):
        fh.write('{"format": 1, "suite": ')  # partial output, then the crash
        raise OSError("disk full")

    monkeypatch.setattr(json, "dump", broken_dump)
    with pytest.raises(OSError, match="disk full"):
        benchmark.write_outputs(out_copy, doc)
    assert _snapshot(out_copy) == before  # same files, same bytes, no temporary file left


def test_crash_on_a_later_file_leaves_all_old_files(tiny, out_copy, monkeypatch):
    doc = json.loads((out_copy / "results.json").read_text())
    doc["ranking"] = list(reversed(doc["ranking"]))
    before = _snapshot(out_copy)
    real_fsync, calls = os.fsync, []

    def fsync(fd):
        calls.append(fd)
        if len(calls) == 3:  # results.json and leaderboard.md are complete; the HTML is not
            raise OSError("I/O error")
        real_fsync(fd)

    monkeypatch.setattr(os, "fsync", fsync)
    with pytest.raises(OSError, match="I/O error"):
        benchmark.write_outputs(out_copy, doc)
    assert _snapshot(out_copy) == before


# -- command line -----------------------------------------------------------------------------------------------


def test_unknown_controller_lists_the_entrants(tiny, tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        run("--suite", tiny[0], "--controller", "pd_papr", "--out", tmp_path / "x")
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "unknown controller 'pd_papr' (did you mean 'pd_paper'?)" in err
    assert "pd_paper, pd_tuned, euler_pd, zero_torque" in err
    assert "Traceback" not in err and not (tmp_path / "x").exists()


def test_unknown_task_lists_the_tasks(tiny, tmp_path, capsys):
    with pytest.raises(SystemExit):
        run("--suite", tiny[0], "--tasks", "nomnal", "--out", tmp_path / "x")
    assert "nominal, pitch90, liquid" in capsys.readouterr().err


def test_missing_or_corrupt_model_is_a_clean_error(tiny, tmp_path, capsys):
    missing = tmp_path / "no_such_run"
    with pytest.raises(SystemExit) as exc:
        run("--suite", tiny[0], "--model", missing, "--out", tmp_path / "x")
    assert exc.value.code == 2 and str(missing) in capsys.readouterr().err
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    with pytest.raises(SystemExit):
        run("--suite", tiny[0], "--model", run_dir, "--out", tmp_path / "x")
    assert str(run_dir / "policy.json") in capsys.readouterr().err
    (run_dir / "policy.json").write_text('{"loader": ')
    with pytest.raises(SystemExit):
        run("--suite", tiny[0], "--model", run_dir, "--out", tmp_path / "x")
    assert f"cannot read {run_dir / 'policy.json'}" in capsys.readouterr().err


def test_unresolvable_policy_names_the_entrant(tmp_path, capsys):
    entrants = [*TINY["entrants"][:1], {"name": "ghost", "policy": "baselines.trivial:Nope"}]
    suite = write_suite(tmp_path / "s.yaml", entrants=entrants)
    with pytest.raises(SystemExit):
        run("--suite", suite, "--controller", "ghost", "--out", tmp_path / "x")
    err = capsys.readouterr().err
    assert "entrant 'ghost': unknown attribute 'Nope'" in err and "of module 'baselines.trivial': " in err
    assert "ZeroTorque" in err


def nothing_policy(env):
    """A factory that forgets to return its policy."""


def test_a_factory_that_builds_no_policy_is_named_before_any_rollout(tmp_path, capsys):
    entrants = [*TINY["entrants"][:1], {"name": "empty", "policy": "tests.test_leaderboard:nothing_policy"}]
    suite = write_suite(tmp_path / "s.yaml", entrants=entrants)
    with pytest.raises(SystemExit):
        run("--suite", suite, "--controller", "empty", "--out", tmp_path / "x")
    err = capsys.readouterr().err
    assert "entrant 'empty': tests.test_leaderboard:nothing_policy built NoneType, not a policy: expected a " in err
    assert not (tmp_path / "x" / "results.json").exists()


def test_model_via_policy_json_and_a_failing_entrant(tiny, tmp_path, capsys):
    run_dir = tmp_path / "ppo_run"
    run_dir.mkdir()
    (run_dir / "model.zip").write_bytes(b"not read by the fake loader")
    (run_dir / "policy.json").write_text(json.dumps({"loader": "tests.test_leaderboard:fake_loader", "name": "fake"}))
    out = tmp_path / "out"
    CALLS.clear()
    code = run(
        "--suite", tiny[0], "--model", run_dir / "model.zip", "--policy", "tests.test_leaderboard:exploding_policy",
        "--tasks", "nominal", "--out", out,
    )  # fmt: skip
    assert code == 1  # the exploding entrant failed; the others are written
    assert CALLS and all(c == (run_dir / "model.zip").resolve() for c in CALLS)  # the loader gets the .zip given
    doc = json.loads((out / "results.json").read_text())
    assert set(doc["entrants"]) == {"fake-final", "pd_paper"}  # the reference is evaluated too: scores need it
    assert doc["settings"]["reduced"] and doc["entrants"]["fake-final"]["source"] == "model"
    assert doc["runs"][-1]["errors"] == ["tests.test_leaderboard:exploding_policy"]
    assert doc["scores"]["fake-final"]["overall"] > 10  # no torque: far worse than the paper's controller
    assert "entrant 'tests.test_leaderboard:exploding_policy' on task 'nominal': RuntimeError: boom" in (
        capsys.readouterr().err
    )
    assert "Reduced run" in (out / "leaderboard.md").read_text()


def test_a_checkpoint_model_is_an_entrant_of_its_run(tmp_path):
    run_dir = tmp_path / "run"
    (run_dir / "checkpoints").mkdir(parents=True)
    (run_dir / "policy.json").write_text(json.dumps({"loader": "tests.test_leaderboard:fake_loader"}))
    checkpoint = run_dir / "checkpoints" / "model_512.zip"
    checkpoint.write_bytes(b"")
    entrant = benchmark.model_entrant(checkpoint)
    assert entrant.run_dir == str(run_dir.resolve()) and entrant.model == str(checkpoint.resolve())
    assert entrant.name == "run-steps512" and entrant.source == "model"  # never the run's own row
    assert benchmark.model_entrant(run_dir).name == "run"
    (run_dir / "policy.json").write_text(json.dumps({"loader": "no_colon", "privileged": "yes", "algo": "ppo"}))
    with pytest.raises(benchmark.LeaderboardError, match=r"policy\.json: \n  loader: expected 'module:attr'"):
        benchmark.model_entrant(checkpoint)  # the trainer's own keys (algo) are not the leaderboard's business
    (run_dir / "policy.json").unlink()
    with pytest.raises(benchmark.LeaderboardError, match="policy.json not found"):
        benchmark.model_entrant(checkpoint)


def test_kwargs_file_is_laid_over_kwargs(tmp_path):
    gains = tmp_path / "tuned.yaml"
    gains.write_text("eta: 6.0\n")
    entrants = [*TINY["entrants"][:1], {"name": "pd_tuned", "policy": TINY["entrants"][0]["policy"],
                                        "kwargs": {"xi": 1.2}, "kwargs_file": str(gains)}]  # fmt: skip
    suite = write_suite(tmp_path / "s.yaml", entrants=entrants)
    out = tmp_path / "out"
    assert run("--suite", suite, "--controller", "pd_tuned", "pd_paper", "--tasks", "nominal", "--out", out) == 0
    doc = json.loads((out / "results.json").read_text())
    assert doc["entrants"]["pd_tuned"]["kwargs"] == {"xi": 1.2, "eta": 6.0}


def test_html_is_self_contained_with_plots_and_tables(tiny):
    _, out, doc = tiny
    page = (out / "leaderboard.html").read_text()
    images = page.split('src="data:image/png;base64,')[1:]
    assert len(images) == 3  # the scores with their CIs, the error over time, the IQM IAE bars
    for img in images:
        assert base64.b64decode(img.split('"', 1)[0]).startswith(b"\x89PNG")
    assert '<table class="sortable">' in page and "<style>" in page and "http" not in page.replace("http-equiv", "")
    for name in ("pd_paper", "euler_pd", "zero_torque", "pd_true_inertia"):
        assert f'<td class="name">{name}</td>' in page
    md = (out / "leaderboard.md").read_text()
    assert "| 1 | pd_paper | 1.00 [1.0, 1.0] | 1.00 [1.0, 1.0] | 1.00 [1.0, 1.0] |" in md  # the reference
    assert "## Privileged entrants (not ranked)" in md and "stratified bootstrap" in md
    assert "version t1" in md and "10000000 + 1000 k" in md and "wall time" in md


def test_the_old_module_is_the_entry_point_only():
    assert leaderboard.main is benchmark.main and leaderboard.load_suite is benchmark.load_suite
    with pytest.raises(AttributeError):
        leaderboard._effective_kwargs  # noqa: B018 (private names are not forwarded)


# -- bad input: one line, status 2, before any evaluation, nothing lost -----------------------------------------


@pytest.fixture
def no_evaluation(monkeypatch):
    """Fail the test if the CLI starts a rollout."""
    monkeypatch.setattr(runner, "evaluate_pair", lambda *a, **k: pytest.fail("evaluated despite bad input"))


def _one_line_error(capsys, code_info) -> str:
    assert code_info.value.code == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "usage:" not in err and "Traceback" not in err, err
    return err


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--controller", "geometrc"], "unknown controller 'geometrc'"),
        (["--tasks", "nomnal"], "unknown task 'nomnal' (did you mean 'nominal'?); the suite's tasks: nominal,"),
        (["--episodes", "0"], "--episodes must lie in [1, 1000], got 0"),
        (["--suite", "/nonexistent/suite.yaml"], "cannot read suite file /nonexistent/suite.yaml"),
        (["--model", "/nonexistent/run"], "--model /nonexistent/run: no such file or directory"),
        (["--model", "."], "policy.json not found"),
        (["--policy", "no_colon"], "expected 'module:attr'"),
        (["--policy", "os:getcwdd"], "unknown attribute 'getcwdd' (did you mean 'getcwd'?); the public callables"),
        (["--suite", "{tmp}/notes.txt"], "expected a mapping of the suite's keys (version, suite, description,"),
    ],
)
def test_bad_arguments_are_one_line_errors(tiny, tmp_path, capsys, no_evaluation, argv, message):
    (tmp_path / "notes.txt").write_text("not a suite\n")  # YAML: a string
    suite = [] if "--suite" in argv else ["--suite", tiny[0]]
    with pytest.raises(SystemExit) as exc:
        run(*suite, *(a.replace("{tmp}", str(tmp_path)) for a in argv), "--out", tmp_path / "out")
    assert message in _one_line_error(capsys, exc)
    assert not (tmp_path / "out").exists()


def test_out_that_cannot_be_written_is_refused_before_evaluating(tiny, tmp_path, capsys, no_evaluation, monkeypatch):
    a_file = tmp_path / "a_file"
    a_file.write_text("mine")
    for out, message in [
        (a_file, f"error: --out {a_file} is a file, not a directory"),
        (a_file / "sub", f"error: --out {a_file / 'sub'} cannot be created: {a_file} is a file, not a directory"),
    ]:
        with pytest.raises(SystemExit) as exc:
            run("--suite", tiny[0], "--controller", "pd_paper", "--out", out)
        assert message in _one_line_error(capsys, exc)
    assert a_file.read_text() == "mine"
    read_only = tmp_path / "read_only"
    read_only.mkdir()
    real_access = os.access
    monkeypatch.setattr(os, "access", lambda p, mode: Path(p) != read_only and real_access(p, mode))  # (root: chmod
    for out in (read_only, read_only / "new"):  # would not stop it)
        with pytest.raises(SystemExit) as exc:
            run("--suite", tiny[0], "--controller", "pd_paper", "--out", out)
        assert f"error: --out {out} is not writable" in _one_line_error(capsys, exc)


def _model_run(root: Path, name: str) -> Path:
    run_dir = root / name
    (run_dir / "checkpoints").mkdir(parents=True)
    (run_dir / "checkpoints" / "model_512.zip").write_bytes(b"")
    (run_dir / "policy.json").write_text(json.dumps({"loader": "tests.test_leaderboard:fake_loader"}))
    return run_dir


def test_a_model_never_silently_replaces_another_models_row(tiny, tmp_path, capsys):
    ppo, sac = _model_run(tmp_path / "ppo", "0"), _model_run(tmp_path / "sac", "0")  # both entrants are named "0"
    out = tmp_path / "out"
    reduced = ["--suite", tiny[0], "--tasks", "nominal", "--episodes", "2", "--out", out]
    assert run("--model", ppo, *reduced) == 0
    assert run("--model", ppo / "checkpoints" / "model_512.zip", *reduced) == 0  # its own row beside the run's
    doc = json.loads((out / "results.json").read_text())
    assert set(doc["entrants"]) == {"pd_paper", "0", "0-steps512"}
    assert doc["entrants"]["0"]["model"] == str(ppo.resolve())
    before = (out / "results.json").read_bytes()
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        run("--model", sac, *reduced)
    err = _one_line_error(capsys, exc)
    assert f"'0' is model {ppo.resolve()} there, model {sac.resolve()} now" in err and "--replace" in err
    assert (out / "results.json").read_bytes() == before
    assert run("--model", sac, "--replace", *reduced) == 0
    doc = json.loads((out / "results.json").read_text())
    assert doc["entrants"]["0"]["model"] == str(sac.resolve()) and "0-steps512" in doc["entrants"]
    assert run("--model", sac, *reduced) == 0  # the same model again: its row is replaced, as any re-evaluation


def test_ctrl_c_keeps_the_entrants_finished_before_it(tiny, tmp_path, capsys):
    out = tmp_path / "out"
    argv = ["--suite", tiny[0], "--controller", "pd_paper", "zero_torque", "--tasks", "nominal", "--out", out]
    code = run(*argv, "--policy", "tests.test_leaderboard:interrupting_policy")
    assert code == 130
    doc = json.loads((out / "results.json").read_text())
    assert set(doc["entrants"]) == {"pd_paper", "zero_torque"} and doc["runs"][-1]["interrupted"]
    assert "interrupted: kept the entrants finished before it (pd_paper, zero_torque)" in capsys.readouterr().err
    assert "| pd_paper |" in (out / "leaderboard.md").read_text()


def test_outputs_that_cannot_be_written_after_the_run_are_saved_elsewhere(tiny, tmp_path, capsys, monkeypatch):
    def disk_full(out, doc):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(cli, "write_outputs", disk_full)
    monkeypatch.setattr(cli.tempfile, "tempdir", str(tmp_path))
    code = run("--suite", tiny[0], "--controller", "pd_paper", "--tasks", "nominal", "--out", tmp_path / "out")
    assert code == 1
    err = capsys.readouterr().err
    assert "No space left on device" in err and f"the results are saved in {tmp_path}" in err
    (spare,) = tmp_path.glob("leaderboard-results-*.json")
    assert json.loads(spare.read_text())["entrants"]["pd_paper"]["tasks"]["nominal"]["aggregate"]["iae_iqm"] > 0


# -- what a user sees -------------------------------------------------------------------------------------------


def test_cold_cache_says_so_before_evaluating(tiny, tmp_path, capsys, monkeypatch):
    argv = ["--suite", tiny[0], "--controller", "pd_paper", "--tasks", "nominal", "--episodes", "2"]
    monkeypatch.setattr(runner, "cache_is_warm", lambda: False)
    assert run(*argv, "--out", tmp_path / "cold") == 0
    err = capsys.readouterr().err
    assert "compiling the simulator's kernels (first run only" in err
    if "leaderboard:" in err:  # tqdm's bar
        assert err.index("compiling the simulator") < err.index("leaderboard:")
    monkeypatch.setattr(runner, "cache_is_warm", lambda: True)
    assert run(*argv, "--out", tmp_path / "warm") == 0
    assert "compiling" not in capsys.readouterr().err


def test_cache_is_warm_reads_numbas_disk_cache(tiny, tmp_path):
    assert cache_is_warm()  # the fixture's run compiled (or loaded) both control steps
    code = "from quad_env.sim.step import cache_is_warm; print(cache_is_warm())"
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}  # an empty cache
    assert subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True).stdout == "False\n"


def test_time_left_ignores_the_compiling_first_pair(monkeypatch, capsys):
    assert runner._time_left([], 5) is None and runner._time_left([50.0], 5) is None
    assert runner._time_left([50.0, 1.0, 3.0, 20.0, 1.0], 10) == 10.0  # the low median of the pairs after the first
    assert runner._time_left([50.0, 40.0, 2.0], 3) == 6.0  # a second compilation (the other build) does not count
    clock = iter([0.0, 0.0, 50.0, 50.0, 52.0, 52.0])
    monkeypatch.setattr(runner.time, "perf_counter", lambda: next(clock))
    progress = runner._Progress(4)
    for _ in range(2):
        progress.start("e", "t")
        progress.step("e", "t", {"aggregate": {"iae_iqm": 1.0, "failure_rate": 0.0}, "wall_time_s": 1.0})
    progress.start("e", "t")
    progress.close()
    assert progress.durations == [50.0, 2.0]
    if progress.bar is not None:
        err = capsys.readouterr().err
        assert "about 4 s left" in err and "s/pair" not in err  # not tqdm's rate over the compilation


def _twelve_tasks(doc: dict, intervals: bool = True) -> dict:
    """The fixture's results spread over the 12 task names of suite v1, plus a model with a long name."""
    doc = copy.deepcopy(doc)
    names = [t.name for t in benchmark.load_suite("v1").tasks]
    doc["tasks"] = [{"name": n} for n in names]
    for rec in doc["entrants"].values():
        results = list(rec["tasks"].values())
        rec["tasks"] = {n: results[i % len(results)] for i, n in enumerate(names)}
    doc["entrants"]["ppo_lstm_residual_wide_critic_seed0_2026-12-17T10-00-00_lr3e-4-steps1200000"] = doc["entrants"][
        "euler_pd"
    ]
    doc.update(benchmark.compute_scores(doc, intervals=intervals))
    return doc


@pytest.mark.parametrize("with_ci", [False, True])
def test_terminal_ranking_fits_100_columns(tiny, with_ci):
    doc = _twelve_tasks(tiny[2], intervals=with_ci)
    if with_ci:
        doc["scores"]["zero_torque"]["overall_ci"] = [0.123456, 12345.6]
    lines = benchmark.terminal_ranking(doc)
    assert max(map(len, lines)) <= 100, "\n".join(lines)
    header = next(line for line in lines if line.startswith("rank"))
    ci = ["[95%", "CI]"] if with_ci else []
    assert header.split() == ["rank", "entrant", "overall", *ci, "transient", *ci, "tracking", *ci, "failures"]
    rows = {line.split()[1]: line.split() for line in lines[lines.index(header) + 1 :] if line[:4].strip()}
    assert rows["pd_paper"][:3] == ["1", "pd_paper", "1.00"]
    assert rows["pd_paper"][3:5] == (["[1.0,", "1.0]"] if with_ci else ["1.00", "1.00"])
    assert rows["pd_true_inertia"][0] == "p" and lines[-1].startswith("p: privileged")
    assert any(
        "…" in name and name.endswith("-steps1200000") for name in rows
    )  # shortened in the middle: the end tells models apart
    zero = doc["entrants"]["zero_torque"]["tasks"].values()
    assert rows["zero_torque"][-1] == f"{np.mean([r['aggregate']['failure_rate'] for r in zero]):.1%}"
    if with_ci:
        assert "[0.12, 1.2e4]" in " ".join(lines)


def test_the_cli_prints_the_short_ranking(tiny, out_copy, capsys):
    assert run("--suite", tiny[0], "--controller", "zero_torque", "--out", out_copy) == 0
    printed = capsys.readouterr().out
    assert "rank  entrant" in printed and "overall [95% CI]" in printed
    assert "IQM IAE [95% CI]" not in printed  # the per-task table is in the pages only
    assert f"wrote {out_copy}: results.json, leaderboard.md" in printed


def test_html_tables_sort_and_markdown_renders(tiny):
    page = (tiny[1] / "leaderboard.html").read_text()
    assert page.count("<table") == page.count('<table class="sortable">') == 6
    assert '<td class="win">▲ ' in page and '<td class="loss">▼ ' in page  # pd_paper against zero_torque
    assert "\\u25B2" in page.split("<script>")[1]  # the sort skips a verdict's mark
    assert "<script>" in page and "<script src" not in page and 'addEventListener("click"' in page
    assert "<code>pd_paper</code>" in page and "`" not in page.split("<script>")[0]
    assert inline_markdown("see `a<b>` and **c** [d](https://x.org/?a=1&b=2)") == (
        'see <code>a&lt;b&gt;</code> and <strong>c</strong> <a href="https://x.org/?a=1&amp;b=2">d</a>'
    )
    assert inline_markdown("`**not bold**` [x](javascript:alert(1)) <i>") == (
        "<code>**not bold**</code> [x](javascript:alert(1)) &lt;i&gt;"
    )


def test_every_entrant_has_its_own_colour_and_line_style():
    names = [f"e{i}" for i in range(130)]
    styles = entrant_styles(names, privileged=["e129"])
    colours = [tuple(styles[n][0]) for n in names]
    assert len(set(colours[:60])) == 60  # tab10, tab20's light half, tab20b, tab20c
    assert len({(tuple(c), str(ls)) for c, ls in styles.values()}) == 130
    assert styles["e129"][1] == "--" and styles["e0"][1] == "-"


@pytest.fixture(autouse=True)
def _fake_loader_installed(monkeypatch):
    """``fake_loader`` as an installed package declares a model loader (an entry point of the group
    ``quad_env.loaders``): policy.json may name no other loaders than those and the project's."""
    from importlib.metadata import EntryPoint

    from quad_env.benchmark import entrants

    fake = EntryPoint("fake", "tests.test_leaderboard:fake_loader", entrants.LOADER_GROUP)
    installed = entrants.entry_points
    monkeypatch.setattr(
        entrants, "entry_points", lambda group: [fake] if group == entrants.LOADER_GROUP else installed(group=group)
    )
