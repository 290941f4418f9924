"""Export a controller -- a trained agent or a classical law -- as one step function, in ONNX or in plain C.

    python -m train.export RUN --format onnx --out DIR        # a training run (its selected model)
    python -m train.export --entrant pd_observer_tuned --format c --out DIR   # a suite's classical entrant

The export is the whole controller, not only the network: the residual's observation history, the observation
normalization, the actor network (deterministic), the base law with its state (integral action, disturbance
observer) and the composition with it, clipped to the torque limit. A flight loop calls ``reset`` at an episode's
start with the vehicle's nominal inertia and torque limit, then ``torque = step(state, observation)`` every control
step. The parts: :mod:`train.export.graph` (the step as a graph of float32 operations), :mod:`train.export.laws`
(the controller written as that graph), :mod:`train.export.onnx_model` and :mod:`train.export.c_source` (the two
formats), :mod:`train.export.exporter` (reading runs and entrants, writing the directory) and
:mod:`train.export.runtime` (running an export; the leaderboard's loader :func:`load_export`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from train.export.exporter import FORMATS, LOADER, from_entrant, from_run, write
from train.export.laws import ExportError
from train.export.runtime import CStep, ExportedPolicy, OnnxStep, read_manifest

__all__ = ["FORMATS", "LOADER", "ExportError", "from_entrant", "from_run", "load_export", "write"]


def load_export(path: str | Path, env: Any, *, trust_pickle: bool = False) -> ExportedPolicy:
    """The exported controller in the directory ``path`` as a policy on ``env`` (the leaderboard's loader,
    named in the export's ``policy.json``). An ONNX export is data (parsed by onnxruntime); a C export is code,
    compiled and run here, so it needs ``trust_pickle=True`` (the leaderboard's ``--trust-pickle``)."""
    directory = Path(path)
    manifest = read_manifest(directory)
    if manifest.format == "c":
        if not trust_pickle:
            raise ValueError(
                f"{directory}: a C export is code (compiled and run here): pass trust_pickle=True "
                "(--trust-pickle) for sources from someone you trust, or export it as ONNX, which is data"
            )
        runner: Any = CStep(directory, manifest)
    else:
        runner = OnnxStep(directory, manifest)
    return ExportedPolicy(runner, manifest, env)
