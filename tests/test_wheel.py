"""The built wheel is the package: installed into a fresh venv, it runs the leaderboard from anywhere.

This catches what an editable install hides: a module or a data file (the suites) missing from the wheel, or code
that finds its files through the checkout instead of the installed package. The wheel is built from a temporary
copy of the checkout, so no ``build/`` or ``*.egg-info`` is left in the tree. Dependencies come from the package
index as pip is configured. About a minute or two, most of it numba compiling the kernels in the new install;
deselect with ``-m "not wheel"``.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SKIP = shutil.ignore_patterns(
    ".git", ".venv", "__pycache__", "build", "*.egg-info", "runs", "results", ".pytest_cache", ".ruff_cache",
    ".hypothesis",
)  # fmt: skip


def _run(argv: list[str], cwd: Path, env: dict[str, str]) -> subprocess.CompletedProcess:
    done = subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True, timeout=1200)
    output = f"{done.stdout[-3000:]}\n{done.stderr[-3000:]}"
    assert done.returncode == 0, f"{' '.join(argv)} exited {done.returncode}:\n{output}"
    return done


@pytest.mark.wheel
def test_wheel_installs_and_runs_the_leaderboard(tmp_path):
    before = sorted(p.name for p in ROOT.iterdir())
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    src, dist, venv, work = tmp_path / "src", tmp_path / "dist", tmp_path / "venv", tmp_path / "work"
    shutil.copytree(ROOT, src, ignore=SKIP)
    work.mkdir()

    _run([sys.executable, "-m", "pip", "wheel", str(src), "--no-deps", "-w", str(dist), "-q"], work, env)
    (wheel,) = dist.glob("quad_env-*.whl")
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], work, env)
    python = venv / "bin" / "python"
    _run([sys.executable, "-m", "pip", "--python", str(python), "install", "-q", "--no-compile", str(wheel)], work, env)

    out = tmp_path / "out"
    argv = [str(python), "-m", "quad_env.leaderboard", "--controller", "pd_paper", "--episodes", "2"]
    done = _run([*argv, "--tasks", "nominal", "--out", str(out)], work, env)  # outside the checkout
    assert "wrote" in done.stdout
    doc = json.loads((out / "results.json").read_text())
    assert Path(doc["suite"]["file"]).is_relative_to(venv)  # the installed package data, not the checkout
    assert doc["suite"]["digest"] == "40626d330df7a8e2" and doc["settings"]["tasks"] == ["nominal"]
    assert doc["scores"]["pd_paper"]["overall"] == pytest.approx(1.0)
    outputs = {p.name for p in out.iterdir()} - {".results.json.lock"}  # the lock file of --out may stay
    assert outputs == {"results.json", "leaderboard.md", "leaderboard.html"}
    assert sorted(p.name for p in ROOT.iterdir()) == before  # nothing (build/, *.egg-info) left in the checkout
