"""Files from others: a run directory is read as data, never as code, unless the user says it is trusted.

A pickle here is a file whose unpickling writes a marker file (``Marker``): each test that refuses a pickle also
asserts that the marker does not exist, i.e. that nothing in the file ran. The run is a tiny PPO smoke run (4 envs,
50-step episodes), trained once for the module.
"""

from __future__ import annotations

import base64
import json
import pickle
import shutil
import subprocess
import sys
import zipfile
from importlib.metadata import EntryPoint
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
torch = pytest.importorskip("torch")

from quad_env.benchmark import LeaderboardError, entrants  # noqa: E402
from quad_env.benchmark.entrants import model_entrant, prepare  # noqa: E402
from quad_env.vector_env import QuadSO3TrackVectorEnv  # noqa: E402
from tests.test_train import PPO_TINY, SAC_TINY, tiny_config  # noqa: E402
from train import common  # noqa: E402
from train.artifacts import (  # noqa: E402
    Normalizer,
    UntrustedFileError,
    inside,
    load_replay_buffer,
    read_json,
    save_replay_buffer,
)
from train.config import dump_config, load_config  # noqa: E402
from train.model import load_run_model  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
REFUSED = r"is a pickle; unpickling runs any code the file holds: pass trust_pickle=True \(--trust-pickle\) only"


class Marker:
    """Pickles to ``open(path, "w")``: unpickling it creates the file ``path`` (as a crafted file runs a command)."""

    def __init__(self, path: Path):
        self.path = str(path)

    def __reduce__(self):
        return open, (self.path, "w")


@pytest.fixture(scope="module", autouse=True)
def single_threaded():
    import numba

    saved = torch.get_num_threads(), numba.get_num_threads()
    yield
    torch.set_num_threads(saved[0])
    numba.set_num_threads(saved[1])


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("untrusted")
    return common.train(tiny_config("residual_v1", PPO_TINY, root), root / "ppo", progress_bar=False)


@pytest.fixture
def run(trained, tmp_path):
    """A copy of the trained run, for a test to tamper with."""
    return Path(shutil.copytree(trained, tmp_path / "run"))


def env(n: int = 2) -> QuadSO3TrackVectorEnv:
    return QuadSO3TrackVectorEnv(n, task="realistic", max_episode_steps=50)


def actions(policy, seed: int = 3, steps: int = 20) -> np.ndarray:
    venv = env()
    obs, _ = venv.reset(seed=seed)
    out = []
    for _ in range(steps):
        out.append(policy.predict(obs)[0])
        obs, *_ = venv.step(out[-1])
    return np.array(out)


def rewrite_data(path: Path, change) -> None:
    """Rewrite the JSON ``data`` entry of the model zip ``path`` with ``change(data)``."""
    with zipfile.ZipFile(path) as archive:
        entries = {name: archive.read(name) for name in archive.namelist()}
    data = json.loads(entries["data"])
    change(data)
    entries["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(path, "w") as archive:
        for name, payload in entries.items():
            archive.writestr(name, payload)


def serialized(obj) -> dict:
    """How SB3 stores a pickled entry of a model's data."""
    return {":type:": "<class 'object'>", ":serialized:": base64.b64encode(pickle.dumps(obj)).decode()}


def cli(*argv: str, cwd: Path = REPO) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *argv], cwd=cwd, capture_output=True, text=True, timeout=600)


def one_line(result: subprocess.CompletedProcess) -> str:
    assert "Traceback" not in result.stderr, result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, result.stderr
    return lines[0]


# -- the normalization statistics -------------------------------------------------------------------------------


def test_a_run_writes_its_statistics_as_npz_that_load_without_pickle(trained):
    assert not list(trained.rglob("*.pkl"))
    with np.load(trained / "vecnormalize.npz", allow_pickle=False) as data:
        assert data["obs_mean"].dtype == np.float64 and data["norm_obs"].dtype == np.bool_
    stats = Normalizer.load(trained / "vecnormalize.npz")
    assert stats.obs_mean.shape == stats.obs_var.shape and stats.obs_count > 0


def test_a_pickled_normalizer_is_refused_and_its_code_never_runs(run, tmp_path):
    marker = tmp_path / "ran"
    for name in ("vecnormalize", "best_vecnormalize"):
        (run / f"{name}.npz").unlink()
        (run / f"{name}.pkl").write_bytes(pickle.dumps(Marker(marker)))
    for path, stats in ((run / "model.zip", "vecnormalize.pkl"), (run, "best_vecnormalize.pkl")):
        with pytest.raises(UntrustedFileError, match=rf"^{run / stats}: this VecNormalize file .* {REFUSED}"):
            common.load_policy(path, env())
    assert not marker.exists()  # nothing in the file ran
    with pytest.raises(ValueError, match=rf"^{run / 'vecnormalize.pkl'}: holds a TextIOWrapper, not VecNormalize"):
        common.load_policy(run / "model.zip", env(), trust_pickle=True)
    assert marker.exists()  # trusted: unpickled, so its code ran (what --trust-pickle means)


def test_an_older_runs_pickled_statistics_load_with_trust_only(run, trained):
    cfg = load_config(run / "config.yaml")
    vecnorm = common.make_training_env(cfg)
    Normalizer.load(run / "vecnormalize.npz").apply_to(vecnorm)
    venv, vecnorm.venv = vecnorm.venv, None  # (the statistics only, as a VecNormalize pickle holds them)
    (run / "vecnormalize.pkl").write_bytes(pickle.dumps(vecnorm))
    vecnorm.venv = venv
    vecnorm.close()
    (run / "vecnormalize.npz").unlink()
    with pytest.raises(UntrustedFileError, match=REFUSED):
        common.load_policy(run / "model.zip", env())
    old = common.load_policy(run / "model.zip", env(), trust_pickle=True)
    np.testing.assert_array_equal(actions(old), actions(common.load_policy(trained / "model.zip", env())))


def test_an_npz_that_needs_pickle_is_refused_and_its_code_never_runs(run, tmp_path):
    marker = tmp_path / "ran"
    path = run / "vecnormalize.npz"
    with np.load(path) as data:
        arrays = dict(data)
    arrays["obs_mean"] = np.array([Marker(marker)], dtype=object)  # (np.savez pickles object arrays)
    np.savez(path, **arrays)
    with pytest.raises(ValueError, match=rf"^{path}: not a readable \.npz of normalization statistics \(Object arr"):
        common.load_policy(run / "model.zip", env())
    assert not marker.exists()


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda a: a.pop("obs_var"), "normalization statistics without 'obs_var'"),
        (lambda a: a.update(obs_var=a["obs_var"][:3]), "obs_var must be a vector of numbers"),
        (lambda a: a.update(obs_mean=np.full_like(a["obs_mean"], np.nan)), "obs_mean is not finite"),
        (lambda a: a.update(obs_var=-a["obs_var"] - 1), "negative variances"),
        (lambda a: a.update(clip_obs=np.array("big")), "clip_obs must be a number"),
        (lambda a: a.update(norm_obs=np.array(1.0)), "norm_obs must be a bool"),
    ],
)
def test_bad_statistics_are_named(run, change, message):
    path = run / "vecnormalize.npz"
    with np.load(path) as data:
        arrays = dict(data)
    change(arrays)
    np.savez(path, **arrays)
    with pytest.raises(ValueError, match=rf"^{path}: {message}"):
        Normalizer.load(path)


def test_statistics_of_another_observation_width_are_refused(run):
    stats = Normalizer.load(run / "vecnormalize.npz")
    vecnorm = common.make_training_env(load_config(run / "config.yaml").replace(**{"residual.history": 0}))
    with pytest.raises(ValueError, match=r"^x\.npz: statistics of \d+ observation entries, the env has \d+"):
        stats.apply_to(vecnorm, "x.npz")
    vecnorm.close()


# -- the model zip ----------------------------------------------------------------------------------------------


def test_a_model_zip_loads_without_unpickling_its_data(run, trained, tmp_path, monkeypatch):
    """Every pickled entry of the zip's data is rebuilt from config.yaml: a zip whose pickles would run code
    loads as the original did, and nothing in it runs."""
    marker = tmp_path / "ran"

    def poison(data):
        for key, value in data.items():
            if isinstance(value, dict) and ":serialized:" in value:
                data[key] = {**value, ":serialized:": serialized(Marker(marker))[":serialized:"]}

    rewrite_data(run / "model.zip", poison)
    import stable_baselines3.common.save_util as save_util

    calls = []
    monkeypatch.setattr(save_util.cloudpickle, "loads", lambda *a, **k: calls.append(a) or pickle.loads(*a, **k))
    policy = common.load_policy(run / "model.zip", env())
    assert not marker.exists() and not calls  # nothing unpickled
    np.testing.assert_array_equal(actions(policy), actions(common.load_policy(trained / "model.zip", env())))
    common.load_policy(trained / "model.zip", env(), trust_pickle=True)
    assert calls  # (the spy sees SB3's own loading)


def test_a_model_zip_with_a_pickled_entry_the_config_cannot_rebuild_is_refused(run, tmp_path):
    marker = tmp_path / "ran"
    rewrite_data(run / "model.zip", lambda data: data.update(surprise=serialized(Marker(marker))))
    with pytest.raises(UntrustedFileError, match=rf"^{run / 'model.zip'}: its entry 'surprise' is pickled and cannot"):
        common.load_policy(run / "model.zip", env())
    assert not marker.exists()


def test_a_model_trained_with_other_policy_kwargs_than_its_config_is_refused(run):
    cfg = load_config(run / "config.yaml")
    (run / "config.yaml").write_text(dump_config(cfg.replace(**{"policy_kwargs.net_arch": [16, 16]})))
    differ = r"model\.zip: its policy_kwargs differ from the run's config\.yaml in net_arch"
    with pytest.raises(UntrustedFileError, match=differ):
        common.load_policy(run / "model.zip", env())


@pytest.mark.parametrize(
    ("damage", "message"),
    [
        (lambda p: p.write_bytes(p.read_bytes()[:1000]), "not a readable stable-baselines3 model zip"),
        (lambda p: p.write_bytes(p.read_bytes()[: p.stat().st_size // 2]), "not a stable-baselines3 model zip"),
        (lambda p: p.write_bytes(b"\x80\x04 random bytes"), "not a readable stable-baselines3 model zip"),
        (lambda p: _drop(p, "data"), r"not a stable-baselines3 model zip \(no 'data' entry: truncated, or not a"),
        (lambda p: _drop(p, "policy.pth"), "not a loadable stable-baselines3 model"),
    ],
)
def test_a_damaged_model_zip_is_named(run, damage, message):
    damage(run / "model.zip")
    with pytest.raises(ValueError, match=rf"^{run / 'model.zip'}: {message}"):
        common.load_policy(run / "model.zip", env())


def _drop(path: Path, entry: str) -> None:
    with zipfile.ZipFile(path) as archive:
        entries = {name: archive.read(name) for name in archive.namelist() if name != entry}
    with zipfile.ZipFile(path, "w") as archive:
        for name, payload in entries.items():
            archive.writestr(name, payload)


def test_a_random_pkl_is_named_with_trust_and_refused_without(run):
    (run / "vecnormalize.npz").unlink()
    (run / "vecnormalize.pkl").write_bytes(b"\x00 not a pickle at all")
    with pytest.raises(UntrustedFileError, match=REFUSED):
        common.load_policy(run / "model.zip", env())
    with pytest.raises(ValueError, match=rf"^{run / 'vecnormalize.pkl'}: not a readable pickle \(UnpicklingError"):
        common.load_policy(run / "model.zip", env(), trust_pickle=True)


def test_a_garbled_evaluations_json_is_named(run):
    (run / "evaluations.json").write_text('{"selected": ')
    with pytest.raises(ValueError, match=rf"^{run / 'evaluations.json'}: not a valid JSON file"):
        common.load_policy(run, env())
    with pytest.raises(ValueError, match=rf"^{run / 'evaluations.json'}: not a valid JSON file"):
        common.summary(run)
    (run / "evaluations.json").write_text('{"selected": "both"}')
    with pytest.raises(ValueError, match=r"evaluations\.json: 'selected' must be 'model' or 'base', got 'both'"):
        common.load_policy(run, env())


# -- the replay buffer ------------------------------------------------------------------------------------------


def test_the_replay_buffer_round_trips_as_npz_and_a_pickled_one_needs_trust(tmp_path):
    run_dir = common.train(tiny_config("sac_residual", SAC_TINY, tmp_path), tmp_path / "sac", progress_bar=False)
    ckpt = run_dir / "checkpoints"
    assert (ckpt / "replay_buffer.npz").is_file() and not list(run_dir.rglob("*.pkl"))
    cfg = load_config(run_dir / "config.yaml")
    venv = common.make_training_env(cfg)
    latest = read_json(ckpt / "latest.json")
    model = load_run_model(cfg, ckpt / latest["model"], venv.observation_space, venv.action_space,
                           trust_pickle=False, env=venv)  # fmt: skip
    load_replay_buffer(model, ckpt / "replay_buffer.npz")
    buffer = model.replay_buffer
    assert buffer.pos > 0 and np.abs(buffer.observations[: buffer.pos]).max() > 0
    save_replay_buffer(buffer, tmp_path / "again.npz")
    with np.load(ckpt / "replay_buffer.npz") as a, np.load(tmp_path / "again.npz") as b:
        assert set(a) == set(b) and all(np.array_equal(a[k], b[k]) for k in a)
    model.save_replay_buffer(ckpt / "replay_buffer.pkl")  # an older run's
    with pytest.raises(UntrustedFileError, match=rf"^{ckpt / 'replay_buffer.pkl'}: this replay buffer .* {REFUSED}"):
        load_replay_buffer(model, ckpt / "replay_buffer.pkl")
    load_replay_buffer(model, ckpt / "replay_buffer.pkl", trust_pickle=True)
    with np.load(ckpt / "replay_buffer.npz") as saved:
        arrays = dict(saved)
    for name, value, message in (
        ("observations", np.zeros((2, 2)), r"observations has shape \(2, 2\) \(float64\), the model's buffer \("),
        ("observations", np.full(arrays["observations"].shape, "x"), r"observations has shape .* \(<U1\)"),
        ("pos", np.int64(10**9), r"pos must be an integer in \[0, 1250\), got"),  # (5000 / 4 envs)
        ("full", np.float64(1.0), r"full must be a bool, got"),
        ("actions", None, r"a replay buffer without 'actions'"),
    ):
        bad = {k: v for k, v in {**arrays, name: value}.items() if v is not None}
        np.savez(tmp_path / "bad.npz", **bad)
        with pytest.raises(ValueError, match=rf"^{tmp_path / 'bad.npz'}: {message}"):
            load_replay_buffer(model, tmp_path / "bad.npz")
    np.savez(tmp_path / "bad.npz", **{**arrays, "rewards": np.array([Marker(tmp_path / "ran")], dtype=object)})
    with pytest.raises(ValueError, match=r"bad\.npz: not a readable \.npz replay buffer \(Object arrays cannot"):
        load_replay_buffer(model, tmp_path / "bad.npz")
    assert not (tmp_path / "ran").exists()
    venv.close()


# -- latest.json and --resume -----------------------------------------------------------------------------------


def _edit_latest(run: Path, **changes) -> Path:
    path = run / "checkpoints" / "latest.json"
    latest = json.loads(path.read_text())
    latest.update(changes)
    path.write_text(json.dumps(latest))
    return path


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"model": "../../x"}, r"model: '\.\./\.\./x' points outside .*checkpoints; a run's files name files inside"),
        ({"vecnormalize": "/etc/passwd"}, r"vecnormalize: '/etc/passwd' points outside"),
        ({"replay_buffer": "../../../replay.pkl"}, r"replay_buffer: '\.\./\.\./\.\./replay\.pkl' points outside"),
        ({"steps": -1}, r"steps: Input should be greater than or equal to 0"),
        ({"model": 12}, r"model: Input should be a valid string"),
    ],
)
def test_latest_json_is_checked_and_its_paths_stay_inside_the_run(run, changes, message):
    path = _edit_latest(run, **changes)
    files = {p: p.read_bytes() for p in run.rglob("*") if p.is_file()}
    with pytest.raises(ValueError, match=rf"^{path}: {message}"):
        common.resume(run, progress_bar=False)
    assert {p: p.read_bytes() for p in run.rglob("*") if p.is_file()} == files  # nothing written


def test_a_link_out_of_the_run_is_outside_it(tmp_path):
    (tmp_path / "run").mkdir()
    (tmp_path / "secret").write_text("x")
    (tmp_path / "run" / "model.zip").symlink_to(tmp_path / "secret")
    with pytest.raises(ValueError, match=r"^latest\.json: 'model\.zip' points outside"):
        inside(tmp_path / "run", "model.zip", "latest.json")
    assert inside(tmp_path / "run", "a/../b.zip", "latest.json") == tmp_path / "run" / "a/../b.zip"


def test_resume_cli_names_the_bad_file_in_one_line(run):
    _edit_latest(run, model="../../x")
    result = cli("-m", "train.ppo", "--resume", str(run), "--no-progress-bar")
    assert result.returncode == 2
    line = one_line(result)
    assert line.startswith(f"error: {run / 'checkpoints' / 'latest.json'}: model: '../../x' points outside")
    (run / "checkpoints" / "latest.json").write_text("{")
    result = cli("-m", "train.ppo", "--resume", str(run), "--no-progress-bar")
    assert result.returncode == 2
    assert one_line(result).startswith(f"error: {run / 'checkpoints' / 'latest.json'}: not a valid JSON file")


def test_resume_of_a_pickled_checkpoint_needs_trust_pickle(run, capsys):
    ckpt = run / "checkpoints"
    latest = read_json(ckpt / "latest.json")
    cfg = load_config(run / "config.yaml")
    vecnorm = common.make_training_env(cfg)
    Normalizer.load(ckpt / latest["vecnormalize"]).apply_to(vecnorm)
    venv, vecnorm.venv = vecnorm.venv, None
    (ckpt / "vecnormalize_old.pkl").write_bytes(pickle.dumps(vecnorm))
    vecnorm.venv = venv
    vecnorm.close()
    _edit_latest(run, vecnormalize="vecnormalize_old.pkl")
    more = str(latest["steps"] + 256)
    assert common.main("ppo", ["--resume", str(run), "--timesteps", more, "--no-progress-bar"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(
        f"error: {ckpt / 'vecnormalize_old.pkl'}: this VecNormalize file (an older run's) is a pickle"
    )
    assert err.count("\n") == 1
    argv = ["--resume", str(run), "--timesteps", more, "--no-progress-bar", "--trust-pickle"]
    assert common.main("ppo", argv) == 0
    assert read_json(ckpt / "latest.json")["steps"] >= int(more)
    assert common.main("ppo", [str(REPO / "configs/residual_v1.yaml"), "--trust-pickle"]) == 2
    assert "--trust-pickle applies to --resume only" in capsys.readouterr().err


# -- policy.json's loader ---------------------------------------------------------------------------------------


def test_a_policy_json_naming_any_callable_is_refused_and_the_run_survives(run):
    (run / "policy.json").write_text(json.dumps({"loader": "shutil:rmtree"}))
    files = sorted(p.relative_to(run) for p in run.rglob("*"))
    with pytest.raises(LeaderboardError, match=rf"^--model {run}: {run / 'policy.json'}: loader: 'shutil:rmtree' is "):
        model_entrant(run)
    try:
        model_entrant(run)
    except ValueError as err:  # (a ValueError, naming the allowed values)
        allowed = ", ".join(sorted(entrants.PROJECT_LOADERS))
        assert f"is not a known model loader; allowed: {allowed} (the project's" in str(err)
        assert "'quad_env.loaders'" in str(err)
    forged = entrants.ModelEntrant(name="x", policy="shutil:rmtree", model=str(run), run_dir=str(run))
    with pytest.raises(LeaderboardError, match=r"loader: 'shutil:rmtree' is not a known model loader"):
        prepare(forged, {})
    assert sorted(p.relative_to(run) for p in run.rglob("*")) == files  # the run directory survives


def test_the_leaderboard_cli_refuses_the_loader_in_one_line(run, tmp_path):
    (run / "policy.json").write_text(json.dumps({"loader": "shutil:rmtree"}))
    result = cli("-m", "quad_env.leaderboard", "--model", str(run), "--out", str(tmp_path / "out"))
    assert result.returncode == 2
    assert f"{run / 'policy.json'}: loader: 'shutil:rmtree' is not a known model loader" in one_line(result)
    assert (run / "model.zip").is_file() and not (tmp_path / "out" / "results.json").exists()


def test_the_leaderboard_cli_refuses_a_pickled_normalizer_in_one_line(run, tmp_path):
    marker = tmp_path / "ran"
    for name in ("vecnormalize", "best_vecnormalize"):
        (run / f"{name}.npz").unlink()
        (run / f"{name}.pkl").write_bytes(pickle.dumps(Marker(marker)))
    out = tmp_path / "out"
    result = cli("-m", "quad_env.leaderboard", "--model", str(run), "--tasks", "nominal", "--episodes", "1", "--out",
                 str(out))  # fmt: skip
    assert result.returncode == 2
    line = one_line(result)
    assert f"{run / 'best_vecnormalize.pkl'}: this VecNormalize file (an older run's) is a pickle" in line
    assert not marker.exists() and not (out / "results.json").exists()


def test_the_leaderboard_cli_trusts_a_pickled_normalizer_only_with_trust_pickle(run, tmp_path):
    """--trust-pickle reaches the loader: the older run (its statistics pickled) then loads; alone it is a usage
    error."""
    vecnorm = common.make_training_env(load_config(run / "config.yaml"))
    Normalizer.load(run / "best_vecnormalize.npz").apply_to(vecnorm)
    venv, vecnorm.venv = vecnorm.venv, None
    (run / "best_vecnormalize.pkl").write_bytes(pickle.dumps(vecnorm))
    vecnorm.venv = venv
    vecnorm.close()
    (run / "best_vecnormalize.npz").unlink()
    out = tmp_path / "out"
    argv = ["-m", "quad_env.leaderboard", "--model", str(run), "--tasks", "nominal", "--episodes", "1"]
    argv += ["--out", str(out)]
    refused = cli(*argv)
    assert refused.returncode == 2 and "best_vecnormalize.pkl" in one_line(refused)
    trusted = cli(*argv, "--trust-pickle")
    assert trusted.returncode == 0, trusted.stderr
    assert run.name in json.loads((out / "results.json").read_text())["entrants"]
    alone = cli("-m", "quad_env.leaderboard", "--trust-pickle", "--out", str(out))
    assert alone.returncode == 2 and "--trust-pickle applies to --model only" in alone.stderr


def installed_loader(model, env, **kwargs):
    """A loader as an installed package declares it (see test_a_loader_an_installed_package_declares_is_allowed)."""
    installed_loader.calls.append((Path(model), kwargs))
    return lambda obs: np.zeros((len(obs), 3))


installed_loader.calls = []


def test_a_loader_an_installed_package_declares_is_allowed(run, monkeypatch):
    ours = EntryPoint("ours", "tests.test_untrusted:installed_loader", entrants.LOADER_GROUP)
    monkeypatch.setattr(entrants, "entry_points", lambda group: [ours] if group == entrants.LOADER_GROUP else [])
    assert set(entrants.loaders()) == {*entrants.PROJECT_LOADERS, "tests.test_untrusted:installed_loader"}
    (run / "policy.json").write_text(json.dumps({"loader": "tests.test_untrusted:installed_loader"}))
    installed_loader.calls.clear()
    for trust, kwargs in ((False, {}), (True, {"trust_pickle": True})):
        entrant = model_entrant(run / "model.zip", trust_pickle=trust)
        assert entrant.model == str((run / "model.zip").resolve())
        prepare(entrant, {}).make(env())
        assert installed_loader.calls[-1] == ((run / "model.zip").resolve(), kwargs)
    (run / "policy.json").write_text(json.dumps({"loader": "tests.test_untrusted:other"}))
    with pytest.raises(LeaderboardError, match=r"allowed: tests\.test_untrusted:installed_loader, train\.common:"):
        model_entrant(run)


def test_a_trusted_model_entrant_loads_an_older_run(run):
    (run / "best_vecnormalize.npz").rename(run / "kept.npz")
    cfg = load_config(run / "config.yaml")
    vecnorm = common.make_training_env(cfg)
    Normalizer.load(run / "kept.npz").apply_to(vecnorm)
    venv, vecnorm.venv = vecnorm.venv, None
    (run / "best_vecnormalize.pkl").write_bytes(pickle.dumps(vecnorm))
    vecnorm.venv = venv
    vecnorm.close()
    with pytest.raises(UntrustedFileError, match=REFUSED):
        prepare(model_entrant(run), {}).make(env())
    policy = prepare(model_entrant(run, trust_pickle=True), {}).make(env())
    assert isinstance(policy, common.ResidualPolicy) and policy.normalizer is not None


# -- read_json --------------------------------------------------------------------------------------------------


def test_read_json_names_the_file(tmp_path):
    (tmp_path / "a.json").write_bytes(b"\xff")
    with pytest.raises(ValueError, match=rf"^{tmp_path / 'a.json'}: not a valid JSON file"):
        read_json(tmp_path / "a.json")
    with pytest.raises(ValueError, match=rf"^{tmp_path}: a directory, not a JSON file"):
        read_json(tmp_path)
    with pytest.raises(FileNotFoundError):
        read_json(tmp_path / "none.json")
    (tmp_path / "a.json").write_text("[1]")
    assert read_json(tmp_path / "a.json") == [1]
