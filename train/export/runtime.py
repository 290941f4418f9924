"""Running an exported controller: its manifest, its ONNX and C steps, and the policy the leaderboard flies.

An export directory holds ``controller.json`` (:class:`Manifest`), the controller (``controller.onnx``, or
``<prefix>.c`` and ``<prefix>.h``) and ``policy.json``, which names :func:`train.export.load_export` as its loader,
so ``python -m quad_env.leaderboard --model DIR`` scores it. Nothing in it is unpickled or imported: the manifest
is JSON checked by a schema and the ONNX file is parsed by onnxruntime. The C source is code, so running it (here:
compiling it with the system's C compiler into a temporary library, :class:`CStep`) needs ``trust_code=True`` (the
leaderboard's ``--trust-pickle``).
"""

from __future__ import annotations

import ctypes
import json
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import pydantic

from quad_env.schema import StrictModel, validate
from train.loader import RawPolicy

__all__ = ["CFLAGS", "CStep", "ExportedPolicy", "Manifest", "OnnxStep", "compile_c", "read_manifest"]

MANIFEST = "controller.json"
CFLAGS = ("-std=c99", "-O2", "-Wall", "-Wextra", "-Werror")
"""How the tests and :class:`CStep` compile the generated C."""


class Manifest(StrictModel):
    """``controller.json``: what an export is and how to call it."""

    model_config = pydantic.ConfigDict(extra="forbid", frozen=True)

    format: Literal["onnx", "c"]
    name: str
    kind: Literal["residual", "base"]  # a trained residual on its base, or a controller's law alone
    obs_dim: pydantic.PositiveInt  # the env's raw observation (quad_env.core.OBS_LAYOUT; privileged if so trained)
    privileged: bool = False
    state_dim: pydantic.PositiveInt
    state: dict[
        str, Annotated[list[pydantic.NonNegativeInt], pydantic.Field(min_length=2, max_length=2)]
    ]  # [start, stop)
    dt: pydantic.PositiveFloat  # s, the control step the law was built for
    files: dict[str, str]  # role -> file name in the directory
    opset: int | None = None  # ONNX
    prefix: str | None = None  # C: the functions' prefix
    source: dict[str, Any] = {}  # what was exported (run directory or entrant, base, options)

    @pydantic.model_validator(mode="after")
    def _consistent(self) -> Manifest:
        for key in ("nominal_inertia", "max_torque"):
            if key not in self.state:
                raise ValueError(f"state has no {key!r} entry")
        if max(stop for _, stop in self.state.values()) != self.state_dim:
            raise ValueError("state entries do not end at state_dim")
        need = {"onnx": ("onnx",), "c": ("source", "header")}[self.format]
        missing = [role for role in need if role not in self.files]
        if missing:
            raise ValueError(f"files: a {self.format} export needs {', '.join(missing)}")
        for role, name in self.files.items():
            if Path(name).name != name:
                raise ValueError(f"files.{role}: {name!r} must be a file name in the export directory")
        return self


def read_manifest(directory: str | Path) -> Manifest:
    """The manifest of an export directory; a ValueError naming the file and the field if it is not one."""
    path = Path(directory) / MANIFEST
    if not path.is_file():
        raise FileNotFoundError(f"{path}: not found (is {directory} an export directory of python -m train.export?)")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ValueError(f"{path}: cannot read: {err}") from None
    return validate(Manifest, data, str(path))


class OnnxStep:
    """An ONNX export's step on onnxruntime (one thread): :meth:`reset` of one state row, :meth:`step` of every row
    at once (the model's batch axis, :mod:`train.export.onnx_model`)."""

    batched = True

    def __init__(self, directory: Path, manifest: Manifest):
        import onnxruntime

        options = onnxruntime.SessionOptions()
        options.intra_op_num_threads = options.inter_op_num_threads = 1
        path = directory / manifest.files["onnx"]
        try:
            self.session = onnxruntime.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
        except Exception as err:  # (onnxruntime's own exception types: Fail, InvalidGraph, ...)
            raise ValueError(f"{path}: not a loadable ONNX model ({type(err).__name__}: {err})") from None
        self.fields = {name: slice(*span) for name, span in manifest.state.items()}
        ranks = {i.name: len(i.shape) for i in self.session.get_inputs()}
        if ranks != {"obs": 2, "state": 2}:
            raise ValueError(f"{path}: the inputs must be obs [N, obs_dim] and state [N, state_dim], got ranks "
                             f"{ranks} (an export without the batch axis? export it again)")  # fmt: skip

    def reset(self, state: np.ndarray, nominal_inertia: np.ndarray, max_torque: np.ndarray) -> None:
        state[:] = 0.0
        state[self.fields["nominal_inertia"]] = np.asarray(nominal_inertia, np.float32).reshape(9)
        state[self.fields["max_torque"]] = np.asarray(max_torque, np.float32).reshape(3)

    def step(self, state: np.ndarray, obs: np.ndarray) -> np.ndarray:
        """The torques ``(N, 3)`` of ``obs`` ``(N, obs_dim)``; ``state`` ``(N, state_dim)`` steps in place."""
        feeds = {"obs": np.ascontiguousarray(obs, np.float32), "state": state}
        torque, state_out = self.session.run(["torque", "state_out"], feeds)
        state[...] = state_out
        return torque


def compile_c(source: Path, out: Path, compiler: str | None = None) -> Path:
    """Compile ``source`` into the shared library ``out`` (:data:`CFLAGS`, ``-shared -fPIC -lm``); a
    RuntimeError with the compiler's message if it fails, or if there is no C compiler (``cc``, ``gcc``)."""
    cc = compiler or shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        raise RuntimeError("no C compiler found (cc, gcc): the C export cannot be run here")
    cmd = [cc, *CFLAGS, "-shared", "-fPIC", "-o", str(out), str(source), "-lm"]
    done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{done.stderr}")
    return out


class CStep:
    """A C export compiled into a temporary shared library and called through ctypes (runs the source's code):
    :meth:`reset` and :meth:`step` of one state row."""

    batched = False

    def __init__(self, directory: Path, manifest: Manifest):
        self._tmp = tempfile.TemporaryDirectory(prefix="quad_controller_")
        library = compile_c(directory / manifest.files["source"], Path(self._tmp.name) / "controller.so")
        self.lib = ctypes.CDLL(str(library))
        floats = ctypes.c_void_p  # (the arrays' addresses: cheaper to pass than typed pointers)
        self._reset = getattr(self.lib, f"{manifest.prefix}_reset")
        self._step = getattr(self.lib, f"{manifest.prefix}_step")
        self._reset.argtypes = [floats, floats, floats]
        self._step.argtypes = [floats, floats, floats]
        self._reset.restype = self._step.restype = None
        self._torque = np.zeros(3, np.float32)

    @staticmethod
    def _ptr(array: np.ndarray) -> int:
        if not (array.dtype == np.float32 and array.flags.c_contiguous):
            raise ValueError("CStep takes contiguous float32 arrays")
        return array.ctypes.data

    def reset(self, state: np.ndarray, nominal_inertia: np.ndarray, max_torque: np.ndarray) -> None:
        J = np.ascontiguousarray(nominal_inertia, np.float32).reshape(9)
        limit = np.ascontiguousarray(max_torque, np.float32).reshape(3)
        self._reset(self._ptr(state), self._ptr(J), self._ptr(limit))

    def step(self, state: np.ndarray, obs: np.ndarray) -> np.ndarray:
        obs = np.ascontiguousarray(obs, np.float32)
        self._step(self._ptr(state), self._ptr(obs), self._ptr(self._torque))
        return self._torque.copy()


class ExportedPolicy(RawPolicy):
    """An exported controller flying an env's rows (SB3's ``predict``, :class:`train.loader.RawPolicy`): one state
    row per env, reset with that env's nominal inertia and torque limit at its episode's start; the action is the
    step's torque over the limit, clipped to [-1, 1]. ``runner`` is an :class:`OnnxStep` (every row in one call) or
    a :class:`CStep` (one row a call)."""

    def __init__(self, runner: Any, manifest: Manifest, env: Any):
        from baselines.base import nominal_parameters

        p = nominal_parameters(env)
        if abs(float(p["dt"]) - manifest.dt) > 1e-12:
            raise ValueError(
                f"export {manifest.name!r} was built for a control step of {manifest.dt} s, the env's is {p['dt']} s"
            )
        self.runner, self.manifest, self.obs_dim = runner, manifest, manifest.obs_dim
        self.nominal_inertia = np.asarray(p["nominal_inertia"], np.float32)  # (3, 3), or (N, 3, 3) for a task mix
        self.max_torque = np.asarray(p["max_torque"], np.float32)  # (3,) or (N, 3): broadcasts against (N, 3)
        self.states = np.zeros((0, manifest.state_dim), np.float32)

    def parameters(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Each row's nominal inertia ``(n, 3, 3)`` and torque limit ``(n, 3)``."""
        return np.broadcast_to(self.nominal_inertia, (n, 3, 3)), np.broadcast_to(self.max_torque, (n, 3))

    def reset_rows(self, rows: np.ndarray) -> None:
        inertia, limit = self.parameters(rows.shape[0])
        for i in np.flatnonzero(rows):
            self.runner.reset(self.states[i], inertia[i], limit[i])

    def act(
        self, obs: np.ndarray, state: Any, episode_start: np.ndarray | None, deterministic: bool
    ) -> tuple[np.ndarray, Any]:
        n = obs.shape[0]
        if self.states.shape[0] != n:
            self.states = np.zeros((n, self.manifest.state_dim), np.float32)
            self.reset_rows(np.ones(n, bool))
        elif episode_start is not None and episode_start.any():
            self.reset_rows(episode_start)
        if self.runner.batched:
            torques = self.runner.step(self.states, obs)
        else:
            torques = np.empty((n, 3), np.float32)
            for i in range(n):
                torques[i] = self.runner.step(self.states[i], obs[i])
        return np.clip(torques / self.max_torque, -1.0, 1.0), state
