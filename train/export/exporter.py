"""What an export reads (a training run, or a suite's classical entrant) and what it writes (an export directory).

:func:`from_run` reads a run the way the leaderboard flies it (``train.load_policy``: the model selection's choice,
the frozen normalization, the residual's options, the base built from the saved config) and takes from it the
parts of the step (:mod:`train.export.laws`); :func:`from_entrant` takes a suite entrant's law. :func:`write`
writes the ONNX model or the C source and header, with ``controller.json`` and ``policy.json``, each file
atomically.
"""

from __future__ import annotations

import json
import math
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from quad_env.core import DEFAULT_MAX_TORQUE
from quad_env.files import write_atomic
from train.export.laws import BaseLaw, ExportError, Network, ResidualSpec, build_step

__all__ = ["Source", "from_run", "from_entrant", "write", "FORMATS", "LOADER", "PREFIX"]

FORMATS = ("onnx", "c")
LOADER = "train.export:load_export"
"""The loader an export's ``policy.json`` names (one of the leaderboard's project loaders)."""
PREFIX = "quad_controller"
"""The C functions' and files' prefix."""


@dataclass(frozen=True)
class Source:
    """A controller to export: its name, its observation's width, its base law and its residual (None: the law
    alone), and where it came from (for the manifest)."""

    name: str
    obs_dim: int
    base: BaseLaw
    residual: ResidualSpec | None = None
    privileged: bool = False
    origin: dict[str, Any] = field(default_factory=dict)


def _network(model: Any) -> Network:
    """The deterministic actor of an SB3 PPO/A2C or SAC model with MLP layers (ExportError otherwise)."""
    import torch
    from gymnasium import spaces

    policy = model.policy
    box = model.action_space
    if not isinstance(box, spaces.Box):
        raise ExportError(f"{type(model).__name__}: the action space must be a Box, got {box}")
    if getattr(policy, "use_sde", False):
        raise ExportError(
            "a model with gSDE exploration: not exported (its deterministic action is the mean, but "
            "the export writes plain MLP actors only)"
        )
    if hasattr(policy, "lstm_actor"):
        raise ExportError("a recurrent policy (RecurrentPPO): not exported (the export writes MLP actors)")
    if hasattr(policy, "actor") and hasattr(policy.actor, "mu"):  # SAC
        modules, head, squash = list(policy.actor.latent_pi), policy.actor.mu, True
    elif hasattr(policy, "mlp_extractor") and hasattr(policy, "action_net"):
        modules, head, squash = list(policy.mlp_extractor.policy_net), policy.action_net, False
    else:
        raise ExportError(f"{type(policy).__name__}: not an MLP actor-critic or SAC policy")
    layers: list[tuple[np.ndarray, np.ndarray, str | None]] = []
    for module in [*modules, head]:
        if isinstance(module, torch.nn.Linear):
            layers.append((module.weight.detach().numpy().copy(), module.bias.detach().numpy().copy(), None))
        elif isinstance(module, torch.nn.Tanh | torch.nn.ReLU) and layers and layers[-1][2] is None:
            weight, bias, _ = layers[-1]
            layers[-1] = (weight, bias, "tanh" if isinstance(module, torch.nn.Tanh) else "relu")
        else:
            raise ExportError(f"actor layer {module!r}: the export writes Linear layers with Tanh or ReLU only")
    return Network(tuple(layers), np.asarray(box.low, np.float32), np.asarray(box.high, np.float32), squash)


def from_run(path: str | Path, *, trust_pickle: bool = False) -> Source:
    """The controller of a training run (a run directory, or one of its model files), as
    ``train.load_policy`` loads it: a residual on its base, or the base alone if the run's model selection kept
    it."""
    import gymnasium

    from train.config import load_config
    from train.loader import BaseOnlyPolicy, load_policy
    from train.runs import model_files

    run_dir, _, _ = model_files(path)
    meta = json.loads((run_dir / "policy.json").read_text(encoding="utf-8"))
    config = load_config(run_dir / "config.yaml")
    env = gymnasium.make(meta.get("env_id", config.env.id), **meta.get("env_kwargs", {}))
    try:
        policy = load_policy(path, env, trust_pickle=trust_pickle)
        dt = float(env.unwrapped.core.control_dt)
    finally:
        env.close()
    residual_config = config.residual
    if residual_config is None or residual_config.base is None:
        raise ExportError(
            f"{run_dir}: a run without a residual base (a direct policy): not exported (the export "
            "writes residual policies on a classical base, and classical controllers)"
        )
    base = BaseLaw.of(residual_config.base, residual_config.base_kwargs, dt)
    origin = {
        "run": str(run_dir.resolve()),
        "model": str(Path(path).resolve()),
        "base": residual_config.base,
        "base_kwargs": residual_config.base_kwargs,
    }
    name = meta.get("name") or run_dir.resolve().name
    privileged = bool(meta.get("privileged", False))
    if isinstance(policy, BaseOnlyPolicy):
        return Source(name, int(policy.obs_dim), base, None, privileged, {**origin, "selected": "base"})
    transform = policy.transform
    actor_dim = int(policy.obs_dim) + transform.extra_dim
    network = _network(policy.model)
    if network.layers[0][0].shape[1] != actor_dim + policy.critic_dim:
        raise ExportError(
            f"{run_dir}: the network takes {network.layers[0][0].shape[1]} inputs, expected "
            f"{actor_dim} + {policy.critic_dim} (critic-only)"
        )
    first = network.layers[0]
    network = Network(
        ((first[0][:, :actor_dim], first[1], first[2]), *network.layers[1:]), network.low, network.high, network.squash
    )  # the critic-only inputs are zero for the actor
    mean = inv_std = None
    clip = math.inf
    stats = policy.normalizer
    if stats is not None and stats.norm_obs:
        mean = np.asarray(stats.obs_mean[:actor_dim], np.float64)
        inv_std = np.asarray(1.0 / np.sqrt(stats.obs_var[:actor_dim] + stats.epsilon), np.float32)
        clip = float(stats.clip_obs)
    residual = ResidualSpec(transform.options, network, mean, inv_std, clip)
    return Source(
        name, int(policy.obs_dim), base, residual, privileged, {**origin, "residual": transform.options.option_values()}
    )


def from_entrant(name: str, suite: str = "v3") -> Source:
    """A classical entrant of a benchmark suite (its policy with its effective kwargs), its law alone."""
    from quad_env.benchmark import load_suite
    from quad_env.benchmark.entrants import effective_kwargs
    from quad_env.core import OBS_LAYOUT

    spec = load_suite(suite)
    entrant = spec.entrant(name)
    kwargs = effective_kwargs(entrant, spec.directory)
    if kwargs is None:
        raise ExportError(f"entrant {name!r}: its kwargs_file {entrant.kwargs_file} does not exist")
    dts = {t.control_dt for t in spec.tasks}
    if len(dts) != 1:
        raise ExportError(f"suite {suite!r}: its tasks have different control steps {sorted(dts)}")
    base = BaseLaw.of(entrant.policy, kwargs, dts.pop())
    return Source(
        name,
        max(s.stop for s in OBS_LAYOUT.values()),
        base,
        None,
        bool(entrant.privileged),
        {"suite": suite, "entrant": name, "base": entrant.policy, "base_kwargs": kwargs},
    )


def _header_comment(source: Source, state_dim: int, constants: int, timing: str) -> str:
    what = "a trained residual on its base law" if source.residual is not None else "a controller's law alone"
    return (
        f"{PREFIX}: the exported controller {source.name!r} ({what}), generated by python -m train.export.\n"
        f"float32, no allocation: {constants} constant floats ({4 * constants} bytes), a state of {state_dim} "
        f"floats ({4 * state_dim} bytes).\n{timing}\n"
        f"Observation: the env's raw observation (quad_env.core.OBS_LAYOUT), {source.obs_dim} floats."
    )


def write(source: Source, fmt: str, out: str | Path, *, measure: bool = True) -> dict[str, Any]:
    """Write the export of ``source`` in ``fmt`` (``"onnx"`` or ``"c"``) into the directory ``out`` (created);
    returns the manifest's content. ``measure``: compile the C once here to state its object size and step time
    in the header (when a C compiler is there)."""
    if fmt not in FORMATS:
        raise ValueError(f"format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    graph, layout = build_step(source.obs_dim, source.base, source.residual)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    manifest: dict[str, Any] = {
        "format": fmt,
        "name": source.name,
        "kind": "residual" if source.residual is not None else "base",
        "obs_dim": source.obs_dim,
        "privileged": source.privileged,
        "state_dim": layout.size,
        "state": layout.as_json(),
        "dt": source.base.dt,
        "source": _jsonable(source.origin),
    }
    if fmt == "onnx":
        from train.export.onnx_model import OPSET, to_onnx

        model = to_onnx(graph, source.name, f"quad_env exported controller {source.name}")
        write_atomic(out / "controller.onnx", model.SerializeToString())
        manifest.update(files={"onnx": "controller.onnx"}, opset=OPSET)
    else:
        from train.export.c_source import c_source

        constants = sum(graph.constants[i].size for i in graph.live()[1])
        timing = "Step time: not measured."
        header, code = c_source(graph, PREFIX, layout.fields, _header_comment(source, layout.size, constants, timing))
        if measure:
            timing = _measure_c(header, code)
            header, code = c_source(
                graph, PREFIX, layout.fields, _header_comment(source, layout.size, constants, timing)
            )
        write_atomic(out / f"{PREFIX}.h", header.encode())
        write_atomic(out / f"{PREFIX}.c", code.encode())
        manifest.update(files={"source": f"{PREFIX}.c", "header": f"{PREFIX}.h"}, prefix=PREFIX)
    write_atomic(out / "controller.json", (json.dumps(manifest, indent=2) + "\n").encode())
    policy = {"loader": LOADER, "name": source.name, "privileged": source.privileged}
    write_atomic(out / "policy.json", (json.dumps(policy, indent=2) + "\n").encode())
    return manifest


_TIMER = r"""
#include <stdio.h>
#include <time.h>
#include "%(prefix)s.h"
int main(void) {
    %(prefix)s_state s;
    static const float J[9] = {%(J)s};
    static const float limit[3] = {%(limit)s};
    float obs[%(upper)s_OBS_DIM] = {0};
    float torque[3];
    obs[0] = 0.05f; obs[1] = -0.02f; obs[3] = 0.3f;
    %(prefix)s_reset(&s, J, limit);
    clock_t start = clock();
    for (long k = 0; k < %(steps)d; ++k) { obs[2] = 1e-6f * (float)(k %% 1000); %(prefix)s_step(&s, obs, torque); }
    printf("%%.6g %%.9g\n", (double)(clock() - start) / CLOCKS_PER_SEC / %(steps)d, torque[0]);
    return 0;
}
"""


def _measure_c(header: str, code: str) -> str:
    """One line for the header: the compiled object's size and the step's time here, timed by a C loop (or why
    not measured)."""
    import shutil
    import subprocess

    from quad_env.inertia import J0
    from train.export.runtime import CFLAGS

    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        return "Step time: not measured (no C compiler where it was exported)."
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        (d / f"{PREFIX}.h").write_text(header)
        (d / f"{PREFIX}.c").write_text(code)
        steps = 200_000
        (d / "timer.c").write_text(
            _TIMER
            % {
                "prefix": PREFIX,
                "upper": PREFIX.upper(),
                "steps": steps,
                "J": ", ".join(f"{x!r}f" for x in np.asarray(J0, np.float32).ravel().tolist()),
                "limit": ", ".join([f"{float(DEFAULT_MAX_TORQUE)!r}f"] * 3),
            }
        )
        obj = d / f"{PREFIX}.o"
        subprocess.run([cc, *CFLAGS, "-c", "-o", str(obj), str(d / f"{PREFIX}.c")], check=True, capture_output=True)
        timer = d / "timer"
        subprocess.run(
            [cc, *CFLAGS, "-o", str(timer), str(d / "timer.c"), str(obj), "-lm"], check=True, capture_output=True
        )
        seconds = float(subprocess.run([str(timer)], check=True, capture_output=True, text=True).stdout.split()[0])
        size = obj.stat().st_size
    return (
        f"Compiled object ({' '.join(CFLAGS)}): {size} bytes. "
        f"Step time: {seconds * 1e6:.2f} us (CPU time, a C loop of {steps} steps) where it was exported."
    )


def _jsonable(value: Any) -> Any:
    return json.loads(json.dumps(value, default=lambda v: v.tolist() if hasattr(v, "tolist") else str(v)))
