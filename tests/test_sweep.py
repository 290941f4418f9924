"""train.sweep: the sweep file's schema and its errors, the expansion into trials, the summary, a trial trained,
resumed and not re-trained without Ray, and (marked ``ray``) a whole sweep on a local Ray instance, run twice.

The trainings are tiny (2 tasks of suite v2, 4 envs, 40-step episodes, 1-2 rollouts): smoke runs, not learning.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
import yaml

pytest.importorskip("stable_baselines3")

from quad_env.schema import ConfigError  # noqa: E402
from tests.test_train_suite import SMOKE_SCHEDULE  # noqa: E402
from train import common, sweep  # noqa: E402
from train.config import load_config  # noqa: E402
from train.sweep import cli  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
BASE = REPO / "configs" / "residual.yaml"

# configs/residual.yaml shrunk to a smoke run: 2 tasks, 4 envs, 40-step episodes, rollouts of 128 env steps,
# evaluations (2 episodes per task) and checkpoints every rollout.
TINY = [
    "env.tasks=[nominal, gust]",
    "env.n_envs=4",
    "env.kwargs={max_episode_steps: 40}",
    *SMOKE_SCHEDULE,
]


def write_sweep(tmp: Path, **fields) -> Path:
    data = {"config": str(BASE), "seeds": [100000], **fields}
    path = tmp / "sweep.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def load(tmp: Path, overrides=(), **fields) -> sweep.Sweep:
    return sweep.load_sweep(write_sweep(tmp, **fields), overrides, out=tmp / "out", cwd=tmp)


# -- the sweep file -------------------------------------------------------------------------------------------------


def test_the_shipped_sweep_is_a_grid_of_the_residual_config(tmp_path):
    s = sweep.load_sweep(REPO / "configs" / "sweeps" / "residual.yaml", cwd=tmp_path)
    assert s.name == "residual" and s.settings.base == str(BASE)
    assert s.out == tmp_path / "runs" / "sweeps" / "residual"  # (relative to the working directory)
    assert len(s.points) == 4 and len(s.seeds) == 3 and len(s.trials()) == 12
    assert len({sweep.point_id(p) for p in s.points}) == 4
    base = load_config(BASE, algo="ppo")
    for key in s.file.space:  # the swept keys are the base config's own, with its value among the grid's
        section, name = key.split(".")
        value = getattr(base, section).get(name) if section == "algo" else getattr(getattr(base, section), name)
        assert value in s.file.space[key].args
    cfg = s.settings.config_for(s.points[0], s.seeds[1])
    assert (cfg.seed, cfg.torch_threads, cfg.numba_threads) == (s.seeds[1], 1, 1)


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"serach": "grid"}, r"^serach: unknown key; valid keys: name, config, algo, seeds, "),
        ({"space": {"algo.learning_rate": {"normal": [0, 1]}}}, r"^space\.algo\.learning_rate: expected one of "),
        ({"space": {"algo.learning_rate": [1e-4, 3e-4]}}, r"^space\.algo\.learning_rate: expected one of "),
        ({"space": {"algo.gamma": {"grid": [0.9], "choice": [0.8]}}}, r"^space\.algo\.gamma: expected one of "),
        ({"space": {"algo.gamma": {"grid": []}}}, r"^space\.algo\.gamma\.grid: List should have at least 1 item"),
        (
            {"search": "random", "samples": 2, "space": {"algo.gamma": {"uniform": [0.99, 0.9]}}},
            r"^space\.algo\.gamma\.uniform: must be \[lo, hi\] with lo < hi",
        ),
        (
            {"search": "random", "samples": 2, "space": {"algo.learning_rate": {"loguniform": [0, 1e-3]}}},
            r"^space\.algo\.learning_rate\.loguniform: must be \[lo, hi\] with 0 < lo < hi",
        ),
        ({"space": {"algo.gamma": {"choice": [0.9, 0.99]}}}, r"^space\.algo\.gamma: search grid takes \{grid: "),
        (
            {"search": "random", "samples": 2, "space": {"algo.gamma": {"grid": [0.9]}}},
            r"^space\.algo\.gamma: \{grid: \.\.\.\} is for search grid",
        ),
        (
            {"search": "optuna", "samples": 2, "space": {"policy_kwargs.net_arch": {"choice": [[16], [32]]}}},
            r"^space\.policy_kwargs\.net_arch\.choice: optuna takes choices of null, bools, numbers and strings",
        ),
        ({"search": "random", "space": {"algo.gamma": {"uniform": [0.9, 0.99]}}}, r"^samples: search random needs"),
        ({"samples": 3}, r"^samples: is for search random and optuna"),
        ({"seeds": [5]}, r"^seeds\[0\]: seed 5 is not in the training seeds 100,000-899,999; 5 is one of the tuning"),
        ({"seeds": [100000, 900000]}, r"^seeds\[1\]: seed 900,000 is not in the training seeds 100,000-899,999; "),
        ({"seeds": [100000, 100000]}, r"^seeds\[1\]: given twice"),
        ({"seeds": []}, r"^seeds: List should have at least 1 item"),
        ({"search_seed": 100000}, r"^search_seed: seed 100,000 is not in the tuning seeds 0-99,999"),
        ({"set": {"seed": 100001}}, r"^set\.seed: cannot be swept or set: the sweep's seeds give it"),
        ({"space": {"torch_threads": {"grid": [2]}}}, r"^space\.torch_threads: cannot be swept or set: cpus_per_"),
        (
            {"space": {"algo.gamma": {"grid": [0.9]}}, "set": {"algo.gamma": 0.9}},
            r"^set\.algo\.gamma: also in space",
        ),
        ({"cpus_per_trial": 0}, r"^cpus_per_trial: Input should be greater than or equal to 1"),
        ({"metric": "iae"}, r"^metric: Input should be 'best_score' or 'score'"),
        ({"scheduler": {"asha": {"grace_period": 10, "reduction_factor": 1}}}, r"^scheduler\.asha\.reduction_factor"),
        ({"algo": "dqn"}, r"^algo: Input should be 'ppo', 'sac' or 'recurrent_ppo'"),
    ],
)
def test_sweep_file_errors_name_the_key(tmp_path, fields, message):
    with pytest.raises(ConfigError) as err:
        load(tmp_path, **fields)
    text = str(err.value).split(": ", 1)[1].strip()
    assert any(re.search(message, line.strip()) for line in text.splitlines()), str(err.value)


@pytest.mark.parametrize(
    ("fields", "overrides", "message"),
    [
        (
            {"space": {"algo.learnin_rate": {"grid": [1e-4]}}},
            [],
            r"space\.algo\.learnin_rate: 0\.0001: the training config rejects it: config .*: algo\.learnin_rate: "
            r"unknown key; valid keys: policy, learning_rate, ",
        ),
        (
            {"space": {"residual.gain_range": {"grid": [2.0, 0.5]}}},
            [],
            r"space\.residual\.gain_range: 0\.5: the training config rejects it: .*residual\.gain_range: must lie in",
        ),
        (
            {"search": "random", "samples": 2, "space": {"algo.gamma": {"uniform": [0.9, 1.5]}}},
            [],
            r"space\.algo\.gamma: 1\.5: the training config rejects it: .*algo\.gamma: must lie in \(0, 1\]",
        ),
        ({"set": {"algo.n_step": 3}}, [], r"set / --set: the training config rejects it: .*algo\.n_step: unknown key"),
        ({}, ["residual.scale=2"], r"set / --set: the training config rejects it: .*residual\.scale: must lie in"),
        ({"seeds": [100000, 899999]}, [], r"seeds\[1\]: the training config rejects it: .*seed: must lie in"),
        (
            {"space": {"algo.gamma": {"grid": [0.9]}}},
            ["algo.gamma=0.95"],
            r"--set algo\.gamma=0\.95: algo\.gamma is in the sweep's space",
        ),
        ({}, ["seed=100001"], r"--set seed=100001: cannot be swept or set"),
        ({"seeds": [100000, 101000]}, [], r"seeds\[1\]: 101000 is within 2295 \(env\.n_envs\) of seed 100000"),
        (
            {"scheduler": {"asha": {"grace_period": 55080000}}},
            [],
            r"scheduler\.asha\.grace_period: must be below the trials' n_timesteps \(55080000\)",
        ),
    ],
)
def test_every_trial_config_is_validated_before_anything_runs(tmp_path, fields, overrides, message):
    with pytest.raises(ConfigError, match=message):
        load(tmp_path, overrides, **fields)
    assert not (tmp_path / "out").exists()


def test_a_missing_base_config_is_named(tmp_path):
    with pytest.raises(ConfigError, match=r"config: no such file .*nope\.yaml \(relative paths start at the sweep"):
        load(tmp_path, config="nope.yaml")


# -- points and trials ----------------------------------------------------------------------------------------------


def test_a_grid_expands_to_points_times_seeds(tmp_path):
    space = {"algo.learning_rate": {"grid": [1e-4, 3e-4]}, "residual.gain_range": {"grid": [1.5, 2.0]}}
    s = load(tmp_path, TINY, seeds=[100000, 200000, 300000], space=space)
    points = [
        {"algo.learning_rate": 1e-4, "residual.gain_range": 1.5},
        {"algo.learning_rate": 1e-4, "residual.gain_range": 2.0},
        {"algo.learning_rate": 3e-4, "residual.gain_range": 1.5},
        {"algo.learning_rate": 3e-4, "residual.gain_range": 2.0},
    ]
    assert s.points == points
    assert s.trials() == [sweep.Trial(p, seed) for p in points for seed in (100000, 200000, 300000)]
    ids = [sweep.point_id(p) for p in points]
    assert len(set(ids)) == 4 and all(re.fullmatch(r"[0-9a-f]{8}", i) for i in ids)
    assert sweep.point_id(dict(reversed(points[0].items()))) == ids[0]  # (the keys' order does not matter)
    trial = s.trials()[4]
    assert trial.run_dir(s.out) == tmp_path / "out" / "trials" / ids[1] / "seed200000"
    cfg = s.settings.config_for(trial.point, trial.seed)
    assert cfg.algo.get("learning_rate") == 1e-4 and cfg.residual.gain_range == 2.0
    assert (cfg.seed, cfg.torch_threads, cfg.numba_threads, cfg.env.n_envs) == (200000, 1, 1, 4)


def test_overrides_apply_in_order_and_cpus_per_trial_sets_the_threads(tmp_path):
    s = load(tmp_path, [*TINY, "eval.episodes=3"], set={"eval.episodes": 4, "algo.gamma": 0.97}, cpus_per_trial=2)
    cfg = s.settings.config_for({"residual.gain_range": 1.5}, 100000)
    assert cfg.eval.episodes == 3  # --set after the file's set
    assert cfg.algo.get("gamma") == 0.97 and cfg.residual.gain_range == 1.5
    assert (cfg.torch_threads, cfg.numba_threads) == (2, 2)
    assert s.points == [{}] and s.trials() == [sweep.Trial({}, 100000)]  # no space: one point, the base config


def test_random_points_are_drawn_once_from_the_search_seed(tmp_path):
    space = {
        "algo.learning_rate": {"loguniform": [1e-5, 1e-3]},
        "residual.history": {"randint": [0, 3]},
        "residual.gain_range": {"choice": [1.5, 2.0]},
    }
    s = load(tmp_path, TINY, search="random", samples=6, space=space)
    again = load(tmp_path, TINY, search="random", samples=6, space=space)
    other = load(tmp_path, TINY, search="random", samples=6, space=space, search_seed=1)
    assert s.points == again.points != other.points
    assert 1 <= len(s.points) <= 6 and len(s.trials()) == len(s.points)
    for p in s.points:
        assert 1e-5 <= p["algo.learning_rate"] <= 1e-3 and p["residual.history"] in (0, 1, 2)
        assert p["residual.gain_range"] in (1.5, 2.0)
    assert len(sweep.load_sweep(write_sweep(tmp_path, search="random", samples=2, space=space), samples=9).points) > 2


def test_a_rerun_into_the_same_out_must_be_the_same_sweep(tmp_path):
    s = load(tmp_path, TINY, space={"algo.gamma": {"grid": [0.9, 0.95]}})
    sweep.check_state(s)
    sweep.check_state(load(tmp_path, TINY, space={"algo.gamma": {"grid": [0.9, 0.95]}}))  # the same: fine
    with pytest.raises(ValueError, match=r"differs from this one in base_config\.n_timesteps"):
        sweep.check_state(load(tmp_path, [*TINY, "n_timesteps=512"], space={"algo.gamma": {"grid": [0.9, 0.95]}}))
    with pytest.raises(ValueError, match=r"differs from this one in sweep\.space"):
        sweep.check_state(load(tmp_path, TINY, space={"algo.gamma": {"grid": [0.9]}}))


def test_cli_dry_run_and_errors(tmp_path, capsys):
    path = write_sweep(tmp_path, seeds=[100000, 200000], space={"algo.gamma": {"grid": [0.9, 0.95]}})
    argv = [str(path), "--out", str(tmp_path / "out"), *(f"--set={o}" for o in TINY)]
    assert sweep.main([*argv, "--dry-run"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[0].endswith("4 trials (2 points x 2 seeds)") and len(lines) == 5
    assert lines[1].split() == [str(tmp_path / "out/trials" / sweep.point_id({"algo.gamma": 0.9}) / "seed100000"),
                                "algo.gamma=0.9"]  # fmt: skip
    assert sweep.main([*argv, "--leaderboard-tasks", "nominl"]) == 2
    assert "--leaderboard-tasks: unknown task 'nominl' (did you mean 'nominal'?)" in capsys.readouterr().err
    assert sweep.main([*argv, "--leaderboard-episodes", "0"]) == 2
    assert "--leaderboard-episodes: episodes must lie in [1, 1000]" in capsys.readouterr().err
    assert sweep.main([*argv, "--samples", "2"]) == 2
    assert "samples: is for search random and optuna" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


# -- the summary ----------------------------------------------------------------------------------------------------


def fake_run(run_dir: Path, scores: list[float], base: float, finished: bool = True) -> None:
    run_dir.mkdir(parents=True)
    records = [{"steps": 128 * i, "score": s, "base_score": base} for i, s in enumerate(scores)]
    best = min(records, key=lambda r: r["score"])
    evaluations = {
        "evaluations": records,
        "best": {"steps": best["steps"], "score": best["score"]},
        "base": {"score": base},
        "selected": "model" if best["score"] < base else "base",
    }
    (run_dir / "evaluations.json").write_text(json.dumps(evaluations))
    if finished:
        (run_dir / "model.zip").write_bytes(b"")


def test_the_summary_ranks_points_by_their_mean_over_seeds(tmp_path):
    s = load(tmp_path, TINY, seeds=[100000, 200000], space={"algo.gamma": {"grid": [0.9, 0.95, 0.99]}})
    a, b, c = s.points
    fake_run(sweep.Trial(a, 100000).run_dir(s.out), [1.0, 0.8, 0.9], base=1.0)  # best 0.8, last 0.9
    fake_run(sweep.Trial(a, 200000).run_dir(s.out), [1.0, 0.6], base=1.0)
    fake_run(sweep.Trial(b, 100000).run_dir(s.out), [1.0, 0.5], base=1.0)
    fake_run(sweep.Trial(b, 200000).run_dir(s.out), [1.0, 1.1], base=1.0, finished=False)  # stopped early
    fake_run(sweep.Trial(c, 100000).run_dir(s.out), [0.3], base=1.0)
    statuses = {(t.point_id, t.seed): (t.point, "TERMINATED") for t in s.trials()}
    statuses[(sweep.point_id(c), 200000)] = (c, "ERROR")  # (no run directory)
    summary = sweep.summarize(s, statuses)
    assert [r["status"] for r in summary["trials"]] == ["finished", "finished", "finished", "stopped", "finished",
                                                        "error"]  # fmt: skip
    assert not summary["done"]
    by_id = {p["point"]: p for p in summary["points"]}
    assert by_id[sweep.point_id(a)]["mean"] == pytest.approx(0.7)  # best_score: 0.8 and 0.6
    assert by_id[sweep.point_id(b)]["mean"] == pytest.approx(0.75)  # 0.5 and the stopped run's 1.0
    assert by_id[sweep.point_id(c)] | {"mean": 0.3, "scored": 1, "complete": False} == by_id[sweep.point_id(c)]
    assert [p["point"] for p in summary["points"]] == [sweep.point_id(p) for p in (c, a, b)]
    assert summary["best"]["point"] == sweep.point_id(a)  # the best point with every seed scored
    text = sweep.write_summary(s.out, summary)
    assert json.loads((s.out / "summary.json").read_text()) == summary
    assert (s.out / "summary.md").read_text() == text
    assert f"Best point: {sweep.point_id(a)} (algo.gamma=0.9), mean best_score 0.700." in text
    assert "1 trial failed (see error.txt in " in text and "unfinished" not in text
    assert summary["counts"] == {"finished": 4, "stopped": 1, "error": 1, "unfinished": 0, "unreadable": 0}
    statuses[(sweep.point_id(c), 200000)] = (c, "PENDING")  # an interrupted sweep
    pending = sweep.summarize(s, statuses)
    assert pending["counts"]["unfinished"] == 1 and not pending["done"]
    assert "The sweep is unfinished (1 trial to run): run the same command again" in sweep.render_markdown(pending)
    last = load(tmp_path, TINY, seeds=[100000, 200000], space={"algo.gamma": {"grid": [0.9, 0.95, 0.99]}},
                metric="score")  # fmt: skip
    means = {p["point"]: p["mean"] for p in sweep.summarize(last, statuses)["points"]}
    assert means[sweep.point_id(a)] == pytest.approx(0.75)  # the last evaluations: 0.9 and 0.6


@pytest.mark.parametrize(
    ("text", "problem"),
    [
        ('{"evaluations": [', "not a valid JSON file"),
        ("\xff\xfe", "not a valid JSON file"),
        ('{"evaluations": [{"score": 0.5}]}', "not an evaluations document of a training run (KeyError: 'steps')"),
        ('{"evaluations": [{"steps": 0, "score": "low"}]}', "not an evaluations document of a training run"),
        ('["not", "a", "mapping"]', "not an evaluations document of a training run (AttributeError"),
        ('{"evaluations": [{"steps": 0, "score": 0.5}], "selected": "both"}', "'selected' must be 'model' or 'base'"),
    ],
)
def test_the_summary_skips_a_trial_whose_evaluations_cannot_be_read(tmp_path, text, problem):
    s = load(tmp_path, TINY, seeds=[100000, 200000], space={"algo.gamma": {"grid": [0.9, 0.95]}})
    a, b = s.points
    for point in (a, b):
        for seed in s.seeds:
            fake_run(sweep.Trial(point, seed).run_dir(s.out), [1.0, 0.5 if point is a else 0.7], base=1.0)
    bad = sweep.Trial(b, 200000).run_dir(s.out) / "evaluations.json"
    bad.write_bytes(text.encode("latin-1"))
    statuses = {(t.point_id, t.seed): (t.point, "TERMINATED") for t in s.trials()}
    summary = sweep.summarize(s, statuses)  # (a bad trial does not stop the summary)
    row = next(r for r in summary["trials"] if r["status"] == "unreadable")
    assert (row["point"], row["seed"], row["value"]) == (sweep.point_id(b), 200000, None)
    assert row["note"].startswith(f"{bad}: ") and problem in row["note"]
    assert summary["counts"]["unreadable"] == 1 and summary["counts"]["finished"] == 3 and not summary["done"]
    assert summary["best"]["point"] == sweep.point_id(a)  # the other points are ranked as ever
    assert f"1 trial skipped: {bad}: " in sweep.write_summary(s.out, summary)


def test_the_cli_notes_a_skipped_trial_and_refuses_a_garbled_sweep_json(tmp_path, monkeypatch, capsys):
    path = write_sweep(tmp_path, space={"algo.gamma": {"grid": [0.9]}})
    argv = [str(path), "--out", str(tmp_path / "out"), "--no-leaderboard", *(f"--set={o}" for o in TINY)]
    s = sweep.load_sweep(path, TINY, out=tmp_path / "out", cwd=tmp_path)
    (trial,) = s.trials()
    fake_run(trial.run_dir(s.out), [1.0, 0.5], base=1.0)
    (trial.run_dir(s.out) / "evaluations.json").write_text("{")
    monkeypatch.setattr(cli, "run_sweep", lambda *args: {(trial.point_id, trial.seed): (trial.point, "TERMINATED")})
    assert sweep.main(argv) == 1
    err = capsys.readouterr().err
    assert err == (
        f"note: skipped trial {trial.point_id} seed 100000: {trial.run_dir(s.out) / 'evaluations.json'}: not a "
        f"valid JSON file (Expecting property name enclosed in double quotes: line 1 column 2 (char 1))\n"
    )
    (s.out / "sweep.json").write_text('{"format": 1, ')
    assert sweep.main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {s.out / 'sweep.json'}: not a valid JSON file (") and err.count("\n") == 1
    (s.out / "sweep.json").write_text("[1, 2]")
    assert sweep.main(argv) == 2
    assert f"error: {s.out / 'sweep.json'}: not a sweep state (a JSON object)" in capsys.readouterr().err


@pytest.mark.parametrize("where", ["run_sweep", "summarize"])
def test_ctrl_c_in_a_sweep_ends_with_one_line(tmp_path, monkeypatch, capsys, where):
    path = write_sweep(tmp_path, space={"algo.gamma": {"grid": [0.9]}})
    argv = [str(path), "--out", str(tmp_path / "out"), "--no-leaderboard"]

    def interrupt(*args):
        raise KeyboardInterrupt

    if where == "summarize":
        monkeypatch.setattr(cli, "run_sweep", lambda *args: {})
    monkeypatch.setattr(cli, where, interrupt)
    assert sweep.main(argv) == 130
    assert capsys.readouterr().err == (
        f"interrupted: python -m train.sweep {path} --out {tmp_path / 'out'} --no-leaderboard continues the sweep\n"
    )


def test_points_of_equal_means_rank_by_their_latest_scores(tmp_path):
    # Every run's best is its base's score at step 0 (a tie to round-off); the latest evaluations decide.
    s = load(tmp_path, TINY, seeds=[100000, 200000], space={"algo.gamma": {"grid": [0.9, 0.95]}})
    a, b = s.points
    fake_run(sweep.Trial(a, 100000).run_dir(s.out), [0.75, 0.76], base=0.75)
    fake_run(sweep.Trial(a, 200000).run_dir(s.out), [0.75, 0.78], base=0.75)
    fake_run(sweep.Trial(b, 100000).run_dir(s.out), [0.75 + 1e-15, 0.755], base=0.75)
    fake_run(sweep.Trial(b, 200000).run_dir(s.out), [0.75, 0.757], base=0.75)
    statuses = {(t.point_id, t.seed): (t.point, "TERMINATED") for t in s.trials()}
    summary = sweep.summarize(s, statuses)
    by_id = {p["point"]: p for p in summary["points"]}
    assert by_id[sweep.point_id(a)]["latest_mean"] == pytest.approx(0.77)
    assert by_id[sweep.point_id(b)]["latest_mean"] == pytest.approx(0.756)
    assert by_id[sweep.point_id(b)]["mean"] > by_id[sweep.point_id(a)]["mean"]  # by 5e-16
    assert [p["point"] for p in summary["points"]] == [sweep.point_id(b), sweep.point_id(a)]
    assert summary["best"]["point"] == sweep.point_id(b)


# -- a trial without Ray --------------------------------------------------------------------------------------------


class Crash(Exception):
    pass


def crash_at(steps: int):
    from stable_baselines3.common.callbacks import BaseCallback

    class CrashAt(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps >= steps:
                raise Crash
            return True

    return CrashAt()


@pytest.fixture(autouse=True)
def restore_threads():
    """A trial sets the process's torch and numba threads; put them back."""
    import numba
    import torch

    saved = torch.get_num_threads(), numba.get_num_threads()
    yield
    torch.set_num_threads(saved[0])
    numba.set_num_threads(saved[1])


def test_a_finished_runs_replay_reports_the_best_model_its_training_chose(tmp_path):
    from train.sweep.runner import _replay

    def record(steps, score, ratio, upper):
        return {"steps": steps, "score": score, "vs_base": {"ratio": ratio, "ci": [0.9, upper]}}

    records = [record(0, 0.62, 1.0, 1.0), record(10, 0.60, 0.995, 1.01), record(20, 0.61, 0.99, 0.999),
               record(30, 0.605, 0.98, 1.02), record(40, 0.615, 0.985, 0.998)]  # fmt: skip
    (tmp_path / "evaluations.json").write_text(json.dumps({"evaluations": records}))
    # the lowest paired ratio until an evaluation beats the base (step 20), then the lowest ratio of those that do
    assert [m["best_score"] for m in _replay(tmp_path)] == [0.62, 0.60, 0.61, 0.61, 0.615]


def test_a_trial_trains_resumes_from_its_checkpoint_and_is_not_trained_twice(tmp_path):
    s = load(tmp_path, TINY, seeds=[100000, 100100], space={"algo.learning_rate": {"grid": [3e-4]}})
    point = s.points[0]
    reported = []
    run_dir = sweep.run_trial(s.settings, point, 100000, reported.append)
    assert run_dir == sweep.Trial(point, 100000).run_dir(s.out) and (run_dir / "model.zip").is_file()
    assert json.loads((run_dir.parent / "point.json").read_text()) == point
    assert [m["steps"] for m in reported] == [0, 128, 256]
    evaluations = json.loads((run_dir / "evaluations.json").read_text())
    assert [m["score"] for m in reported] == [e["score"] for e in evaluations["evaluations"]]
    assert reported[-1]["best_score"] == evaluations["best"]["score"]
    assert set(reported[0]) >= {"steps", "score", "best_score", "base_score", "failure_rate", "tasks"}
    assert load_config(run_dir / "config.yaml") == s.settings.config_for(point, 100000)

    files = {p: p.stat().st_mtime_ns for p in run_dir.rglob("*") if p.is_file()}
    again = []
    sweep.run_trial(s.settings, point, 100000, again.append)  # finished: its evaluations reported, nothing trained
    assert again == reported
    assert {p: p.stat().st_mtime_ns for p in run_dir.rglob("*") if p.is_file()} == files

    other = sweep.Trial(point, 100100).run_dir(s.out)  # a trial that crashed after its first checkpoint (128)
    with pytest.raises(Crash):
        common.train(s.settings.config_for(point, 100100), other, progress_bar=False, callbacks=[crash_at(200)])
    assert not (other / "model.zip").exists()
    resumed = []
    sweep.run_trial(s.settings, point, 100100, resumed.append)
    assert [m["steps"] for m in resumed] == [256]  # continued from the checkpoint, not started over
    assert [e["steps"] for e in json.loads((other / "evaluations.json").read_text())["evaluations"]] == [0, 128, 256]
    assert (other / "model.zip").is_file()


# -- a sweep on Ray -------------------------------------------------------------------------------------------------


@pytest.mark.ray
def test_a_sweep_on_ray_summarizes_evaluates_and_resumes(tmp_path, capsys):
    pytest.importorskip("ray.tune")
    path = write_sweep(tmp_path, space={"algo.learning_rate": {"grid": [1e-4, 3e-4]}})
    tiny = [*TINY, "n_timesteps=128"]  # evaluations at 0 and 128
    argv = [str(path), "--out", str(tmp_path / "out"), "--num-cpus", "2", *(f"--set={o}" for o in tiny)]
    argv += ["--leaderboard-tasks", "nominal", "--leaderboard-episodes", "2"]
    assert sweep.main(argv) == 0
    out = tmp_path / "out"
    summary = json.loads((out / "summary.json").read_text())
    runs = [Path(r["run_dir"]) for r in summary["trials"]]
    assert len(runs) == 2 and all(r["status"] == "finished" for r in summary["trials"])
    for run_dir in runs:
        assert (run_dir / "model.zip").is_file() and (run_dir / "policy.json").is_file()
        assert [e["steps"] for e in json.loads((run_dir / "evaluations.json").read_text())["evaluations"]] == [0, 128]
    assert summary["done"] and len(summary["points"]) == 2
    best = summary["best"]
    assert best["point"] == min(summary["points"], key=lambda p: (round(p["mean"], 9), p["latest_mean"]))["point"]
    assert best["mean"] == next(r["best_score"] for r in summary["trials"] if r["point"] == best["point"])
    lb = summary["leaderboard"]
    assert (lb["tasks"], lb["episodes"], lb["reduced"]) == (["nominal"], 2, True)
    assert lb["reference"]["overall"] == 1.0 and lb["base"]["name"] == "pd_observer_tuned"
    (model,) = lb["models"]
    assert model["name"] == f"{best['point']}-seed100000" and len(model["overall_ci"]) == 2
    assert model["vs_base"] is not None and len(model["vs_base"]["ci"]) == 2
    results = json.loads((out / "leaderboard" / "results.json").read_text())
    assert set(results["entrants"]) == {"pd_paper", "pd_observer_tuned", model["name"], "oracle"}  # (v3's oracle row)
    assert "## Leaderboard, held-out seeds" in (out / "summary.md").read_text()
    capsys.readouterr()

    files = {p: p.stat().st_mtime_ns for run_dir in runs for p in run_dir.rglob("*") if p.is_file()}
    assert sweep.main(argv) == 0  # the same command: restored, nothing trained again
    assert {p: p.stat().st_mtime_ns for run_dir in runs for p in run_dir.rglob("*") if p.is_file()} == files
    again = json.loads((out / "summary.json").read_text())
    assert again["trials"] == summary["trials"] and again["best"] == summary["best"]
