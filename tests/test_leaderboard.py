"""The benchmark and its CLI: suite validation, determinism, ranking sanity, merging, atomic writes, models, HTML.

Everything runs on a tiny suite (3 tasks, 8 episodes of 150 steps) written to a temporary directory.
"""

import base64
import copy
import importlib.resources
import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from quad_env import benchmark, leaderboard
from quad_env.benchmark.html import entrant_styles, inline_markdown
from quad_env.evaluation import METRICS
from quad_env.schema import ConfigError, parse_yaml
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
    suite = benchmark.load_suite()
    assert suite.path.endswith("quad_env/benchmark/suites/v1.yaml") and suite.version == "1"
    assert suite.digest() == "c35acdda12d995dc"  # suite v1's tasks: results.json files of v1 still merge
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


def test_default_suite_is_package_data():
    """The default suite is read through importlib.resources, from any working directory."""
    resource = importlib.resources.files("quad_env.benchmark").joinpath("suites", "v1.yaml")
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
        ({"heldout_seed": 999_999}, "heldout_seed: 999999 would give seeds below 10,000,000: seeds >= 10,000,000 are"),
        ({"heldout_seed": 9_999_999}, "heldout_seed: 9999999 would give seeds below 10,000,000"),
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
    assert "would give seeds below 10,000,000" in lines[1] and "unknown key" in lines[2]


def test_yaml_12_floats_in_a_suite(tmp_path):
    """``1e-3`` is a float (YAML 1.2), not the string PyYAML's YAML 1.1 resolver makes of it."""
    path = tmp_path / "s.yaml"
    text = write_suite(tmp_path / "ok.yaml").read_text().replace("max_torque: 1.0", "physics_dt: 1e-3")
    path.write_text(text)
    assert benchmark.load_suite(path).tasks[2].env == {"physics_dt": 1e-3}


def test_duplicate_yaml_key_is_an_error(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(write_suite(tmp_path / "ok.yaml").read_text() + "episodes: 4\n")
    with pytest.raises(ValueError, match="duplicate key 'episodes'"):
        benchmark.load_suite(path)


def test_seed_check_rejects_the_training_range():
    benchmark.check_seeds(10_000_000, 12, 32)
    with pytest.raises(ValueError, match="held out"):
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
    assert "unknown controller 'pd_papr'" in err and "pd_paper, pd_tuned, euler_pd, zero_torque" in err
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
    assert "entrant 'ghost'" in err and "no attribute 'Nope'" in err and "ZeroTorque" in err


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
    assert set(doc["entrants"]) == {"fake", "pd_paper"}  # the reference is evaluated too: scores need it
    assert doc["settings"]["reduced"] and doc["entrants"]["fake"]["source"] == "model"
    assert doc["runs"][-1]["errors"] == ["tests.test_leaderboard:exploding_policy"]
    assert doc["scores"]["fake"]["overall"] > 10  # no torque: far worse than the paper's controller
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
    assert entrant.name == "run" and entrant.source == "model"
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
    assert len(images) == 2
    for img in images:
        assert base64.b64decode(img.split('"', 1)[0]).startswith(b"\x89PNG")
    assert '<table class="sortable">' in page and "<style>" in page and "http" not in page.replace("http-equiv", "")
    for name in ("pd_paper", "euler_pd", "zero_torque", "pd_true_inertia"):
        assert f'<td class="name">{name}</td>' in page
    md = (out / "leaderboard.md").read_text()
    assert "| 1 | pd_paper | 1 |" in md and "## Privileged entrants (not ranked)" in md
    assert "version t1" in md and "10000000 + 1000 k" in md and "wall time" in md


def test_the_old_module_is_the_entry_point_only():
    assert leaderboard.main is benchmark.main and leaderboard.load_suite is benchmark.load_suite
    with pytest.raises(AttributeError):
        leaderboard._effective_kwargs  # noqa: B018 (private names are not forwarded)


def test_no_module_of_the_benchmark_imports_a_private_name():
    """The rule of the house for the benchmark and its users: import only public names of another module."""
    import ast

    root = Path(benchmark.__file__).parents[2]
    files = [*sorted((root / "quad_env" / "benchmark").glob("*.py")), root / "quad_env" / "leaderboard.py"]
    files += [root / "quad_env" / "evaluation.py", root / "baselines" / "tune.py"]
    for path in files:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module != "__future__":
                private = [a.name for a in node.names if a.name.startswith("_")]
                assert not private, f"{path.relative_to(root)} imports {private} from {node.module}"


def test_html_tables_sort_and_markdown_renders(tiny):
    page = (tiny[1] / "leaderboard.html").read_text()
    assert page.count("<table") == page.count('<table class="sortable">') == 4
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
