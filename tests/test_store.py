"""Results of an output directory: runs into one --out at the same time lose nothing (the lock), and --merge
combines results.json files of several runs or machines as one run of all their entrants would have.

Everything runs on a suite of one task with 2 episodes of 150 steps, written to a temporary directory.
"""

import copy
import datetime
import json
import threading
import time
from pathlib import Path

import pytest
import yaml
from filelock import FileLock, Timeout

from quad_env import benchmark, leaderboard
from quad_env.benchmark import cli, store

SUITE = {
    "version": "s1",
    "suite": "store",
    "episode_steps": 150,
    "episodes": 2,
    "transient": 1.0,
    "heldout_seed": 10_000_000,
    "reference": "pd_paper",
    "tasks": [{"name": "nominal", "task": "nominal"}],
    "entrants": [
        {"name": "pd_paper", "policy": "baselines.pd_compensator:PDCompensator", "kwargs": {"eta": 8.0, "xi": 1.0}},
        {"name": "euler_pd", "policy": "baselines.euler_pd:EulerPD", "kwargs": {"reference_branch": "small_roll"}},
        {"name": "zero_torque", "policy": "baselines.trivial:ZeroTorque", "kwargs": {}},
    ],
}

TIMING = ("started", "finished", "wall_time_s", "run")
"""The fields of an entrant's record that say when and in which run it was evaluated, not what came out."""


def run(*argv) -> int:
    return leaderboard.main([str(a) for a in argv])


def load(path: Path) -> dict:
    return json.loads(Path(path).read_text())


def save(path: Path, doc: dict) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc))
    return path


def snapshot(out: Path) -> dict:
    """The output files and their bytes (not the lock file, which a holder may leave behind)."""
    return {p.name: p.read_bytes() for p in out.iterdir() if p.name != store.LOCK_FILE}


def outcome(rec: dict) -> dict:
    """An entrant's record without its timing: what it is and, per task, everything but the task's wall time."""
    out = {k: v for k, v in rec.items() if k not in (*TIMING, "tasks")}
    out["tasks"] = {t: {k: v for k, v in r.items() if k != "wall_time_s"} for t, r in rec["tasks"].items()}
    return out


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    """Three CLI runs of the suite: ``a`` (pd_paper, euler_pd), ``b`` (zero_torque, and the reference it needs)
    into separate directories, and ``ab`` (all three in one run). Returns the suite path and the three --out."""
    root = tmp_path_factory.mktemp("store")
    suite = root / "suite.yaml"
    suite.write_text(yaml.safe_dump(SUITE, sort_keys=False))
    outs = {"a": root / "a", "b": root / "b", "ab": root / "ab"}
    assert run("--suite", suite, "--controller", "pd_paper", "euler_pd", "--out", outs["a"]) == 0
    assert run("--suite", suite, "--controller", "zero_torque", "--out", outs["b"]) == 0
    assert run("--suite", suite, "--controller", "pd_paper", "euler_pd", "zero_torque", "--out", outs["ab"]) == 0
    return suite, outs


@pytest.fixture(scope="module")
def run_docs(results):
    """The run's own document of each entrant (what the CLI commits), one evaluation each."""
    suite = benchmark.load_suite(results[0])
    by_name = {e.name: e for e in suite.entrants}
    return {n: benchmark.evaluate(suite, [by_name[n]], note=lambda _: None)[0] for n in by_name}


def _consistent(doc: dict) -> None:
    """Every entrant points to a run that evaluated it."""
    for name, rec in doc["entrants"].items():
        assert name in doc["runs"][rec["run"]]["evaluated"], (name, rec["run"], doc["runs"])


# -- the lock ---------------------------------------------------------------------------------------------------


def test_concurrent_cli_runs_into_one_out_keep_both(results, tmp_path, monkeypatch, capsys):
    """Both runs read the (empty) --out before either evaluates; without the locked re-read at the end, the run that
    writes last would drop the other's entrant."""
    suite, out = results[0], tmp_path / "out"
    barrier, real_evaluate = threading.Barrier(2, timeout=60), cli.evaluate

    def evaluate(*args, **kwargs):
        barrier.wait()  # both runs are past their early read of --out
        return real_evaluate(*args, **kwargs)

    monkeypatch.setattr(cli, "evaluate", evaluate)
    codes = {}

    def one_run(name):
        codes[name] = run("--suite", suite, "--controller", name, "--out", out)

    threads = [threading.Thread(target=one_run, args=(n,)) for n in ("euler_pd", "zero_torque")]
    for t in threads:
        t.start()
    for t in threads:
        t.join(120)
    assert codes == {"euler_pd": 0, "zero_torque": 0}
    doc = load(out / "results.json")
    assert set(doc["entrants"]) == {"pd_paper", "euler_pd", "zero_torque"}  # both runs also ran the reference
    assert len(doc["runs"]) == 2 and {e for r in doc["runs"] for e in r["evaluated"]} == set(doc["entrants"])
    assert doc["entrants"]["pd_paper"]["run"] == 1  # the later commit's reference record wins
    _consistent(doc)
    assert doc["ranking"][0] == "pd_paper" and set(doc["scores"]) == set(doc["entrants"])
    for name in ("euler_pd", "zero_torque"):
        assert f"| {name} |" in (out / "leaderboard.md").read_text()


def test_concurrent_commits_both_survive(run_docs, tmp_path, monkeypatch):
    out = tmp_path / "out"
    store.commit(out, run_docs["pd_paper"])
    barrier, real_read = threading.Barrier(2, timeout=30), store.read_results

    def slow_read(out_dir):
        doc = real_read(out_dir)
        time.sleep(0.2)  # a window in which an unlocked writer would overwrite what the other just read
        return doc

    monkeypatch.setattr(store, "read_results", slow_read)
    errors = []

    def committer(name):
        barrier.wait()
        try:
            store.commit(out, run_docs[name])
        except Exception as err:  # reported below
            errors.append(err)

    threads = [threading.Thread(target=committer, args=(n,)) for n in ("euler_pd", "zero_torque")]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert not errors
    doc = load(out / "results.json")
    assert set(doc["entrants"]) == {"pd_paper", "euler_pd", "zero_torque"} and len(doc["runs"]) == 3
    _consistent(doc)
    assert doc["scores"] == benchmark.compute_scores(doc)["scores"]


def test_the_lock_is_held_while_reading_merging_and_writing(run_docs, tmp_path):
    out = tmp_path / "out"
    store.commit(out, run_docs["pd_paper"])
    before = snapshot(out)
    lock_path = out / store.LOCK_FILE
    held = FileLock(lock_path)
    with held:
        with pytest.raises(store.ResultsLocked) as exc:  # a commit that cannot get the lock gives up, naming it
            store.commit(out, run_docs["zero_torque"], timeout=0.3)
        assert str(lock_path) in str(exc.value) and "held by another run" in str(exc.value)
        assert snapshot(out) == before
        notes, done = [], []
        waiting = threading.Thread(
            target=lambda: done.append(store.commit(out, run_docs["zero_torque"], note=notes.append))
        )
        waiting.start()
        time.sleep(0.5)
        assert waiting.is_alive() and not done and snapshot(out) == before  # it waits: nothing read-merged-written
        assert notes == [f"waiting for {lock_path}: another run is writing into {out}"]
    waiting.join(60)
    assert set(done[0]["entrants"]) == {"pd_paper", "zero_torque"} == set(load(out / "results.json")["entrants"])

    def probe(out_dir, doc):  # the writer of a commit: is the lock still held?
        with pytest.raises(Timeout):
            FileLock(lock_path).acquire(timeout=0)
        store.write_outputs(out_dir, doc)

    assert "euler_pd" in store.commit(out, run_docs["euler_pd"], write=probe)["entrants"]
    with FileLock(lock_path).acquire(timeout=0):  # released afterwards
        pass


def test_a_run_that_cannot_commit_saves_its_results_elsewhere(results, run_docs, tmp_path, monkeypatch, capsys):
    """The lock held too long, or a row of another origin that appeared during the run: the run's results go to a
    spare file that --merge adds."""
    suite, out = results[0], tmp_path / "out"
    store.commit(out, run_docs["pd_paper"])
    monkeypatch.setattr(cli.tempfile, "tempdir", str(tmp_path))
    monkeypatch.setattr(store, "LOCK_TIMEOUT", 0.2)
    before = snapshot(out)
    with FileLock(out / store.LOCK_FILE):
        assert run("--suite", suite, "--controller", "zero_torque", "--out", out) == 1
    err = capsys.readouterr().err
    assert f"{out / store.LOCK_FILE} is held by another run" in err and "the results are saved in" in err
    assert snapshot(out) == before
    (spare,) = tmp_path.glob("leaderboard-results-*.json")
    assert f"--merge {spare} --out {out}" in err and set(load(spare)["entrants"]) == {"zero_torque"}
    assert run("--merge", spare, "--out", out) == 0
    assert set(load(out / "results.json")["entrants"]) == {"pd_paper", "zero_torque"}
    spare.unlink()

    # another origin under the name "euler_pd" appears while the run evaluates
    other = copy.deepcopy(run_docs["euler_pd"])
    other["entrants"]["euler_pd"].update(source="model", model="/models/euler")
    real_evaluate = cli.evaluate

    def evaluate(*args, **kwargs):
        result = real_evaluate(*args, **kwargs)
        store.commit(out, other)  # another run's commit, meanwhile
        return result

    monkeypatch.setattr(cli, "evaluate", evaluate)
    assert run("--suite", suite, "--controller", "euler_pd", "--out", out) == 1
    err = capsys.readouterr().err
    assert "'euler_pd' is model /models/euler there, suite entrant baselines.euler_pd:EulerPD now" in err
    assert "--replace" in err and "the results are saved in" in err
    assert load(out / "results.json")["entrants"]["euler_pd"]["model"] == "/models/euler"
    (spare,) = tmp_path.glob("leaderboard-results-*.json")
    assert load(spare)["entrants"]["euler_pd"]["source"] == "suite"
    assert run("--merge", spare, "--out", out, "--replace") == 0  # the suite's record finished last: it is kept
    assert load(out / "results.json")["entrants"]["euler_pd"]["source"] == "suite"


# -- --merge ----------------------------------------------------------------------------------------------------


def test_merge_equals_one_run_of_all_entrants(results, tmp_path, capsys):
    _, outs = results
    merged = tmp_path / "merged"
    capsys.readouterr()
    # b's pd_paper finished a second after a's (timestamps are to the second: two fast runs can tie, and two equal
    # records merge without a note)
    a_done = datetime.datetime.fromisoformat(load(outs["a"] / "results.json")["entrants"]["pd_paper"]["finished"])
    later = (a_done + datetime.timedelta(seconds=1)).isoformat()
    b_file = _variant(outs["b"], tmp_path / "b", lambda d: d["entrants"]["pd_paper"].update(finished=later))
    assert run("--merge", outs["a"], b_file, "--out", merged) == 0
    printed = capsys.readouterr().out
    assert "note: entrant 'pd_paper' is in" in printed  # in both: the record that finished last is kept
    assert "rank" in printed and f"wrote {merged}" in printed  # the short ranking, as a run prints it
    doc, single = load(merged / "results.json"), load(outs["ab"] / "results.json")
    assert set(doc["entrants"]) == set(single["entrants"])
    for name in single["entrants"]:
        assert outcome(doc["entrants"][name]) == outcome(single["entrants"][name]), name
    for key in ("scores", "ranking", "wins", "format", "suite", "settings", "reference", "tasks"):
        assert doc[key] == single[key], key
    assert [r["merged_from"] for r in doc["runs"]] == [str(outs["a"] / "results.json"), str(b_file)]
    assert doc["entrants"]["pd_paper"]["run"] == 1 and doc["entrants"]["euler_pd"]["run"] == 0
    _consistent(doc)
    assert doc["machine"] == doc["runs"][-1]["machine"]
    assert {"leaderboard.md", "leaderboard.html"} <= set(snapshot(merged))

    again = snapshot(merged)["results.json"]
    assert run("--merge", b_file, outs["a"], "--out", merged) == 0  # the same files again: nothing new
    redo = load(merged / "results.json")
    assert len(redo["runs"]) == 2 and redo["entrants"] == json.loads(again)["entrants"]


def _variant(src: Path, dest: Path, change) -> Path:
    doc = load(src / "results.json")
    change(doc)
    return save(dest / "results.json", doc)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda d: d["suite"].update(version="s2"), "holds suite 'store' version 's2', {a} is version 's1'"),
        (lambda d: d["suite"].update(digest="0" * 16), "changed between {a} and {b}"),
        (lambda d: d["settings"].update(episodes=4), "other run settings (episodes: 4 there, 2 in {a})"),
        (lambda d: d.update(format=1), "{b} has results format 1, not 2"),
        (lambda d: d["suite"].update(name="other"), "{b} holds suite 'other', {a} is suite 'store'"),
    ],
)
def test_merge_refuses_files_that_do_not_merge(results, tmp_path, capsys, change, message):
    _, outs = results
    a = outs["a"] / "results.json"
    b = _variant(outs["b"], tmp_path / "b", change)
    with pytest.raises(SystemExit) as exc:
        run("--merge", outs["a"], b, "--out", tmp_path / "merged")
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert message.format(a=a, b=b) in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "merged").exists()  # refused before the lock: --out untouched


def test_merge_into_an_out_that_does_not_merge_names_it(results, tmp_path, capsys):
    _, outs = results
    out = tmp_path / "out"
    _variant(outs["a"], out, lambda d: d["settings"].update(episodes=4))
    before = snapshot(out)
    with pytest.raises(SystemExit):
        run("--merge", outs["b"], "--out", out)
    assert f"{outs['b'] / 'results.json'} was produced with other run settings (episodes: 2 there, 4 in " in (
        capsys.readouterr().err
    )
    assert snapshot(out) == before


def test_merge_needs_the_reference(results, tmp_path, capsys):
    _, outs = results

    def drop_reference(doc):
        del doc["entrants"]["pd_paper"]

    b = _variant(outs["b"], tmp_path / "b", drop_reference)
    with pytest.raises(SystemExit) as exc:
        run("--merge", b, "--out", tmp_path / "merged")
    assert exc.value.code == 2
    assert f"the reference entrant 'pd_paper' (the scores are relative to it) is in none of {b}" in (
        capsys.readouterr().err
    )
    assert not (tmp_path / "merged" / "results.json").exists()
    assert run("--merge", b, outs["a"], "--out", tmp_path / "merged") == 0  # with a file that has it


def test_the_entrant_that_finished_last_wins(results, tmp_path, capsys):
    _, outs = results

    def newer(doc):
        doc["entrants"]["zero_torque"].update(finished="2999-01-01T00:00:00+00:00", description="the newer one")

    late = _variant(outs["b"], tmp_path / "late", newer)
    for order in ([late, outs["b"]], [outs["b"], late]):  # whatever the order of the files
        out = tmp_path / f"merged{order[0] == late}"
        assert run("--merge", *order, "--out", out) == 0
        assert load(out / "results.json")["entrants"]["zero_torque"]["description"] == "the newer one"
        printed = capsys.readouterr().out
        assert "note: entrant 'zero_torque' is in" in printed and f"(of {late})" in printed


def test_an_entrant_of_another_origin_is_refused_without_replace(results, tmp_path, capsys):
    _, outs = results
    b = outs["b"] / "results.json"

    def model(doc):
        doc["entrants"]["zero_torque"].update(
            source="model", model="/models/zero", finished="2999-01-01T00:00:00+00:00"
        )

    m = _variant(outs["b"], tmp_path / "m", model)
    with pytest.raises(SystemExit) as exc:
        run("--merge", b, m, "--out", tmp_path / "merged")
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert f"'zero_torque' is suite entrant baselines.trivial:ZeroTorque in {b}, model /models/zero in {m}" in err
    assert "--replace" in err and not (tmp_path / "merged").exists()
    assert run("--merge", b, m, "--out", tmp_path / "merged", "--replace") == 0
    assert load(tmp_path / "merged" / "results.json")["entrants"]["zero_torque"]["model"] == "/models/zero"


def test_merge_with_an_evaluation_option_is_a_usage_error(results, tmp_path, capsys):
    _, outs = results
    for extra in (["--controller", "pd_paper"], ["--episodes", "2"]):
        with pytest.raises(SystemExit) as exc:
            run("--merge", outs["a"], *extra, "--out", tmp_path / "merged")
        assert exc.value.code == 2
        err = capsys.readouterr().err
        assert "usage:" in err and f"--merge evaluates nothing: it cannot be combined with {extra[0]}" in err
    with pytest.raises(SystemExit) as exc:
        run("--merge", tmp_path / "nothing_here", "--out", tmp_path / "merged")
    assert exc.value.code == 2 and f"{tmp_path / 'nothing_here'}: no such file or directory" in capsys.readouterr().err
    assert not (tmp_path / "merged").exists()


def test_merge_writes_atomically(results, tmp_path, monkeypatch, capsys):
    _, outs = results
    out = tmp_path / "out"
    assert run("--merge", outs["a"], "--out", out) == 0
    before = snapshot(out)

    def broken_renderer(doc):
        raise OSError("disk full while rendering")

    monkeypatch.setattr(store, "render_html", broken_renderer)
    assert run("--merge", outs["b"], "--out", out) == 1
    assert "disk full while rendering" in capsys.readouterr().err
    assert snapshot(out) == before  # same files, same bytes, no temporary file left

    monkeypatch.setattr(store, "render_html", lambda doc: 1 / 0)
    with pytest.raises(ZeroDivisionError):
        store.merge_files([outs["b"]], out)
    assert snapshot(out) == before


def test_evaluate_with_existing_still_merges(results, run_docs):
    """The API of callers written before the store: ``evaluate(..., existing=doc)`` returns the merged document."""
    suite = benchmark.load_suite(results[0])
    existing = load(results[1]["a"] / "results.json")
    zero = next(e for e in suite.entrants if e.name == "zero_torque")
    doc, errors = benchmark.evaluate(suite, [zero], existing=existing, note=lambda _: None)
    assert not errors and set(doc["entrants"]) == {"pd_paper", "euler_pd", "zero_torque"}
    assert len(doc["runs"]) == 2 and doc["entrants"]["zero_torque"]["run"] == 1
    assert doc["entrants"]["euler_pd"] == existing["entrants"]["euler_pd"]
    assert outcome(doc["entrants"]["zero_torque"]) == outcome(run_docs["zero_torque"]["entrants"]["zero_torque"])


def _first_episode(doc: dict, key: str) -> dict:
    """The per-episode metrics of the first task of entrant ``key``."""
    return next(iter(doc["entrants"][key]["tasks"].values()))["episodes"]


@pytest.mark.parametrize(
    ("value", "message"),
    [
        (-1.0, "iae[0]: Input should be greater than or equal to 0 (got -1.0)"),
        (float("nan"), "iae[0]: Input should be a finite number (got nan)"),
        (float("inf"), "iae[0]: Input should be a finite number (got inf)"),
        ("big", "iae[0]: Input should be a valid number (got 'big')"),
        (None, "iae[0]: Input should be a valid number (got None)"),
        (True, "iae[0]: Input should be a valid number (got True)"),
    ],
)
def test_merge_refuses_iaes_that_are_not_numbers_at_least_zero(results, tmp_path, capsys, value, message):
    _, outs = results
    b = _variant(outs["b"], tmp_path / "b", lambda d: _first_episode(d, "zero_torque").update(iae=[value, 1.0]))
    with pytest.raises(SystemExit) as exc:
        run("--merge", outs["a"], b, "--out", tmp_path / "merged")
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert f"{b}: entrants.zero_torque.tasks.nominal.episodes.{message}" in err, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not (tmp_path / "merged").exists()


def test_merge_refuses_an_iae_that_is_not_its_transient_plus_its_tracking(results, tmp_path, capsys):
    _, outs = results

    def inflate(doc):
        episodes = _first_episode(doc, "pd_paper")
        episodes["iae"][1] *= 1.5

    b = _variant(outs["b"], tmp_path / "b", inflate)
    with pytest.raises(SystemExit) as exc:
        run("--merge", outs["a"], b, "--out", tmp_path / "merged")
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert f"{b}: entrants.pd_paper.tasks.nominal.episodes: iae[1] = " in err
    assert "is not iae_transient[1] + iae_tracking[1] = " in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "merged").exists()

    def shorten(doc):
        _first_episode(doc, "pd_paper")["iae_tracking"].pop()

    c = _variant(outs["b"], tmp_path / "c", shorten)
    with pytest.raises(SystemExit):
        run("--merge", c, "--out", tmp_path / "merged")
    assert "must have one value per episode, got 2, 2 and 1" in capsys.readouterr().err


def test_merge_accepts_the_round_off_of_the_iae_parts(results, tmp_path):
    _, outs = results

    def round_off(doc):
        episodes = _first_episode(doc, "zero_torque")
        episodes["iae"][0] = (episodes["iae_transient"][0] + episodes["iae_tracking"][0]) * (1 + 1e-12)

    b = _variant(outs["b"], tmp_path / "b", round_off)
    assert run("--merge", outs["a"], b, "--out", tmp_path / "merged") == 0


def test_the_merge_cli_names_a_negative_iae_in_one_line_without_a_traceback(results, tmp_path):
    import subprocess
    import sys

    _, outs = results
    b = _variant(outs["b"], tmp_path / "b", lambda d: _first_episode(d, "pd_paper")["iae"].__setitem__(0, -0.5))
    merged = tmp_path / "merged"
    argv = [sys.executable, "-m", "quad_env.leaderboard", "--merge", str(outs["a"]), str(b), "--out", str(merged)]
    result = subprocess.run(argv, capture_output=True, text=True, timeout=300)
    assert not merged.exists()
    assert result.returncode == 2 and "Traceback" not in result.stderr
    (line,) = result.stderr.strip().splitlines()
    assert f"{b}: entrants.pd_paper.tasks.nominal.episodes.iae[0]: Input should be greater than or equal to 0" in line
