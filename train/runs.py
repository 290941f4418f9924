"""A run directory: its files, how a run claims one, and what is read back from it.

``runs/<name>-<algo>-seed<seed>-<YYYYmmdd-HHMMSS>/`` (:func:`new_run_dir`) or ``--out``::

    config.yaml              resolved config (every field)
    policy.json              {"loader": "train.common:load_policy", "algo": ..., "residual": ..., ...}
    model.zip                final model          vecnormalize.npz       its VecNormalize statistics
    best_model.zip           best evaluation      best_vecnormalize.npz  its statistics
    evaluations.json         learning curve: steps, IQM IAE, mean IAE, mean reward, failure rate, wall time
    learning_curve.png
    checkpoints/             model_<steps>.zip, vecnormalize_<steps>.npz every checkpoint_freq steps and at the
                             end, the latest replay buffer (SAC, replay_buffer.npz), a copy of the best model so
                             far, latest.json
                             (what --resume starts from)
    tb/                      TensorBoard logs (SB3's, plus eval/*)

Every file is written atomically (a temporary file in the same directory, then ``os.replace``:
:func:`quad_env.files.write_atomic`, :func:`save_model`, :func:`save_normalizer`, :func:`write_json`), and a new
run directory appears atomically with its config.yaml and policy.json (:func:`claim_run_dir`). A directory whose
run stopped before its first checkpoint holds nothing to resume (:func:`resumable`): it is claimed afresh.

Read back: the model files of a path (:func:`model_files`), what the run ships (:func:`selected`),
``checkpoints/latest.json`` (:func:`read_latest`) and the run's outcome in a line or two (:func:`summary`).
Nothing is unpickled (:mod:`train.artifacts`).
"""

from __future__ import annotations

import io
import json
import os
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

import pydantic

from quad_env.files import write_atomic, write_atomic_many
from train.artifacts import NORMALIZER_SUFFIX, Normalizer, inside, read_json
from train.config import Config, dump_config

__all__ = [
    "BEST_STATS",
    "CHECKPOINTS",
    "POLICY_LOADER",
    "Latest",
    "claim_run_dir",
    "model_files",
    "new_run_dir",
    "policy_json",
    "read_latest",
    "resumable",
    "save_model",
    "save_normalizer",
    "selected",
    "summary",
    "write_json",
]

POLICY_LOADER = "train.common:load_policy"
"""policy.json's loader: :func:`train.loader.load_policy` by the name that run directories on disk give it."""
CHECKPOINTS = "checkpoints"
BEST_STATS = f"best_vecnormalize{NORMALIZER_SUFFIX}"


def save_model(model: Any, path: Path) -> None:
    """An SB3 model as its zip (``model.save``), written atomically."""
    buf = io.BytesIO()
    model.save(buf)
    write_atomic(path, buf.getvalue())


def save_normalizer(vecnorm: Any, path: Path) -> None:
    """A VecNormalize's statistics as ``.npz`` (:class:`train.artifacts.Normalizer`; no pickle)."""
    Normalizer.of(vecnorm).save(path)


def write_json(path: Path, data: Any) -> None:
    """``data`` as indented JSON, written atomically."""
    write_atomic(path, json.dumps(data, indent=2) + "\n")


def new_run_dir(config: Config) -> Path:
    """``<output>/<name>-<algo>-seed<seed>-<YYYYmmdd-HHMMSS>`` (``-<k>`` appended if that exists)."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    base = Path(config.output) / f"{config.name}-{config.algo.name}-seed{config.seed}-{stamp}"
    path, i = base, 1
    while path.exists():
        path, i = Path(f"{base}-{i}"), i + 1
    return path


def policy_json(config: Config) -> dict[str, Any]:
    """policy.json: how the leaderboard loads the run's agent (:data:`POLICY_LOADER`) and what it was trained on."""
    import quad_env

    return {
        "loader": POLICY_LOADER,
        "algo": config.algo.name,
        "policy": config.algo.policy,
        "residual": None if config.residual is None else config.residual.model_dump(mode="json"),
        "env_id": config.env.id,
        "env_kwargs": config.env.model_dump(mode="json")["kwargs"],
        "quad_env_version": quad_env.__version__,
    }


_BEFORE_CHECKPOINT = ("evaluations.json", "learning_curve.png", "best_model.zip", BEST_STATS, "best_vecnormalize.pkl")
"""What a run writes before its first checkpoint (besides config.yaml, policy.json and tb/)."""


def resumable(run_dir: Path) -> bool:
    """Whether ``run_dir`` holds a run that got somewhere: a checkpoint (``--resume``) or a final model."""
    return (run_dir / CHECKPOINTS / "latest.json").is_file() or (run_dir / "model.zip").is_file()


def claim_run_dir(run_dir: Path, config: Config) -> str | None:
    """Give ``run_dir`` its ``config.yaml`` and ``policy.json``; a note if it reuses a stopped run's directory.

    A new directory appears atomically with both files (built under a temporary name, then renamed), so a kill
    leaves either no run directory or a complete start. A directory holding a run that stopped before its first
    checkpoint (nothing to resume) is reused: its partial outputs are removed, but its TensorBoard logs are kept as
    ``tb/stopped-<k>/``. One with a checkpoint or a final model is refused.
    """
    files = {"config.yaml": dump_config(config), "policy.json": json.dumps(policy_json(config), indent=2) + "\n"}
    if (run_dir / "config.yaml").exists():
        if resumable(run_dir):
            raise FileExistsError(f"{run_dir} already holds a run; use --resume {run_dir} or another --out")
        for name in _BEFORE_CHECKPOINT:
            (run_dir / name).unlink(missing_ok=True)
        for leftover in run_dir.glob(".*.tmp"):  # an atomic write cut short by a kill
            leftover.unlink()
        shutil.rmtree(run_dir / CHECKPOINTS, ignore_errors=True)  # no latest.json: an unfinished first checkpoint
        _set_aside_logs(run_dir / "tb")
        write_atomic_many([(run_dir / name, text) for name, text in files.items()])
        return f"{run_dir} held a run that stopped before its first checkpoint; training it afresh there"
    if run_dir.is_dir() and any(run_dir.iterdir()):  # an existing directory of other files: add the run's
        write_atomic_many([(run_dir / name, text) for name, text in files.items()])
        return None
    run_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=run_dir.parent, prefix=f".{run_dir.name}.", suffix=".tmp"))
    try:
        umask = os.umask(0)
        os.umask(umask)
        tmp.chmod(0o777 & ~umask)  # (mkdtemp makes 0700; mkdir would not)
        for name, text in files.items():
            write_atomic(tmp / name, text)
        os.rename(tmp, run_dir)  # atomic; replaces an empty directory, fails on a non-empty one
    except OSError as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        if run_dir.exists():
            raise FileExistsError(f"{run_dir} appeared while the run was being created; use another --out") from exc
        raise
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return None


def _set_aside_logs(tb: Path) -> None:
    """Move the TensorBoard logs of a stopped attempt (``tb/run_*``) to ``tb/stopped-<k>/`` (SB3 would append the
    new run's to them)."""
    logs = sorted(tb.glob("run_*"))
    if not logs:
        return
    k = 1
    while (tb / f"stopped-{k}").exists():
        k += 1
    (tb / f"stopped-{k}").mkdir()
    for path in logs:
        path.rename(tb / f"stopped-{k}" / path.name)


class Latest(pydantic.BaseModel):
    """``checkpoints/latest.json``: what ``--resume`` starts from (the trainer's other keys are kept as they are)."""

    model_config = pydantic.ConfigDict(extra="allow")

    steps: pydantic.NonNegativeInt
    model: str
    vecnormalize: str
    replay_buffer: str | None = None
    records: list[dict[str, Any]]
    best: dict[str, Any] | None
    base: dict[str, Any] | None = None
    last_eval: int
    wall_time: float = 0.0


def read_latest(ckpt: Path) -> Latest:
    """``ckpt/latest.json``, its files inside ``ckpt``; a FileNotFoundError or a ValueError naming the file."""
    path = ckpt / "latest.json"
    try:
        latest = Latest.model_validate(read_json(path))
    except FileNotFoundError:
        raise FileNotFoundError(f"{ckpt.parent}: no checkpoint to resume from ({path})") from None
    except pydantic.ValidationError as err:
        problems = "; ".join(f"{'.'.join(map(str, e['loc'])) or 'document'}: {e['msg']}" for e in err.errors())
        raise ValueError(f"{path}: {problems}") from None
    for name in ("model", "vecnormalize", "replay_buffer"):
        if getattr(latest, name) is not None:
            inside(ckpt, getattr(latest, name), f"{path}: {name}")
    return latest


def selected(run_dir: str | Path) -> str:
    """What a run ships: ``"model"`` (its best model) or ``"base"`` (no evaluation of a residual run beat its base
    controller on the validation seeds, so the run's policy is the base itself); from evaluations.json."""
    path = Path(run_dir) / "evaluations.json"
    try:
        evaluations = read_json(path)
    except FileNotFoundError:
        return "model"
    choice = evaluations.get("selected", "model") if isinstance(evaluations, dict) else None
    if choice not in ("model", "base"):
        raise ValueError(f"{path}: 'selected' must be 'model' or 'base', got {choice!r}")
    return choice


def _stats_for(model: Path) -> Path:
    """The normalization statistics of a model file: ``.npz``, or an older run's ``.pkl`` if only that exists."""
    stem = model.stem.replace("model", "vecnormalize", 1)
    npz = model.with_name(stem + NORMALIZER_SUFFIX)
    pkl = model.with_name(stem + ".pkl")
    return pkl if not npz.exists() and pkl.exists() else npz


def model_files(path: str | Path) -> tuple[Path, Path, Path]:
    """``(run directory, model, its normalization statistics)`` that :func:`train.loader.load_policy` loads for
    ``path``."""
    given = path = Path(path)
    if path.suffix != ".zip":  # a run directory: its best model if it has one, else its final model
        if not path.is_dir():
            what = "no such file or directory" if not path.exists() else "neither a run directory nor a model .zip"
            raise FileNotFoundError(
                f"{given}: {what}; load_policy takes a run directory or its model.zip, best_model.zip or "
                "checkpoints/model_<steps>.zip"
            )
        path = path / "best_model.zip" if (path / "best_model.zip").exists() else path / "model.zip"
    if "model" not in path.stem:
        raise ValueError(f"{path}: a run's models are model.zip, best_model.zip and checkpoints/model_<steps>.zip")
    run_dir = path.parent.parent if path.parent.name == "checkpoints" else path.parent
    if not (run_dir / "config.yaml").is_file():
        raise FileNotFoundError(f"{given}: not in a run directory ({run_dir / 'config.yaml'} not found)")
    return run_dir, path, _stats_for(path)


def summary(run_dir: Path) -> str:
    """The run's outcome in one or two lines: its best evaluation, and what model selection ships."""
    evaluations = read_json(run_dir / "evaluations.json")
    if not isinstance(evaluations, dict):
        raise ValueError(f"{run_dir / 'evaluations.json'}: not an evaluations document")
    best = evaluations.get("best") or {}
    if "score" not in best:
        return f"run: {run_dir}  best IQM IAE {best.get('iae_iqm', float('nan')):.4f} at {best.get('steps')} steps"
    line = f"run: {run_dir}  best validation score {best['score']:.4f} at {best['steps']} steps"
    base = evaluations.get("base")
    if base is None:
        return line
    line += f" (base {base['score']:.4f})"
    if best.get("paired_ratio") is not None:
        line += f", paired ratio to the base {best['paired_ratio']:.4f}"
    beat = evaluations.get("time_to_beat_base")
    if beat is not None:
        line += (f"\nfirst beat the base (paired ratio {beat['ratio']:.4f}, 95% CI [{beat['ci'][0]:.4f}, "
                 f"{beat['ci'][1]:.4f}]) at {beat['steps']} steps, {beat['wall_time']:.0f} s")  # fmt: skip
    elif "time_to_beat_base" in evaluations:
        line += "\nnever beat the base with the paired CI below 1"
    if evaluations.get("selected") == "base":
        line += ("\nthe best evaluation does not beat the base (paired CI below 1): the run's policy is the base "
                 "(load_policy returns it)")  # fmt: skip
    return line
