"""Exported controllers (train.export): the graph's operations in each format, the base laws and trained residuals in
closed loop against the Python controllers, the leaderboard on an export, the C source as a C compiler sees it, and
the errors."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("onnxruntime")

import torch  # noqa: E402

from quad_env.benchmark import load_suite  # noqa: E402
from quad_env.benchmark.cli import main as leaderboard  # noqa: E402
from quad_env.benchmark.entrants import effective_kwargs, prepare  # noqa: E402
from quad_env.benchmark.pairs import task_env  # noqa: E402
from quad_env.so3 import right_jacobian  # noqa: E402
from tests.test_train import SAC_TINY  # noqa: E402
from tests.test_train_suite import SMOKE_SCHEDULE  # noqa: E402
from train import cli  # noqa: E402
from train.export import ExportError, from_entrant, from_run, load_export, write  # noqa: E402
from train.export.__main__ import main as export_main  # noqa: E402
from train.export.c_source import c_source  # noqa: E402
from train.export.graph import Graph  # noqa: E402
from train.export.laws import right_jacobian as jr_graph  # noqa: E402
from train.export.onnx_model import to_onnx  # noqa: E402
from train.export.runtime import CFLAGS, compile_c  # noqa: E402
from train.loader import load_policy  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
SUITE = load_suite("v3")
HAS_CC = shutil.which("cc") is not None or shutil.which("gcc") is not None
needs_cc = pytest.mark.skipif(not HAS_CC, reason="no C compiler (cc, gcc) on this machine: the C export is not run")
TOLERANCE = 1e-5  # float32 actions against the Python controllers'


def _onnx_outputs(graph: Graph, feeds: dict[str, np.ndarray], tmp: Path) -> dict[str, np.ndarray]:
    import onnxruntime

    path = tmp / "g.onnx"
    path.write_bytes(to_onnx(graph, "g").SerializeToString())
    session = onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    names = list(graph.outputs)
    return dict(zip(names, session.run(names, {k: v.astype(np.float32) for k, v in feeds.items()}), strict=True))


# -- the graph ----------------------------------------------------------------------------------------------------


def _every_op() -> Graph:
    """A step-shaped graph (inputs obs, state; outputs torque, state_out) that uses every operation."""
    g = Graph()
    obs, state = g.input("obs", 6), g.input("state", 4)
    a, b = obs[0:3], obs[3:6]
    M = g.concat([a, b, a * b]).reshape(3, 3)
    x = (M @ b) + (a @ M) * (a @ b) - g.op("max", a, b) / (g.op("abs", b) + 1.0)
    x = x + g.op("min", g.op("tanh", a), g.op("sin", b)) - g.op("cos", a) * g.op("exp", -g.op("abs", b))
    x = g.where(a < b, x, g.op("sqrt", g.op("abs", x)))
    x = g.clip(x, -0.8, 0.8) + state[0:1]
    g.output("torque", x)
    g.output("state_out", g.concat([state[1:4], x[0:1]]))
    return g


def _batch_cases() -> Graph:
    """The operand layouts a batched ONNX model lines up behind its batch axis: a constant matrix times a row's
    vector and a row's vector times one, a row's scalar against its vectors and matrices, a constant in a concat,
    a reshape to a scalar, and an output computed from constants alone."""
    g = Graph()
    obs, state = g.input("obs", 6), g.input("state", 4)
    A = g.const(np.arange(9.0).reshape(3, 3) / 7.0)
    a, s = obs[0:3], obs[3:4].reshape()  # s: a scalar per row
    M = g.concat([a, obs[3:6], a * 2.0]).reshape(3, 3)
    x = A @ a + a @ A + (M @ A) @ a + (A @ M) @ (A @ a) + s * a + (M * s) @ g.const([1.0, -1.0, 0.5])
    y = g.where(s < 0.0, s, s * s) + (a @ a) + (g.const([0.5, 2.0, 1.0]) @ a)
    g.output("torque", x + y)
    g.output("state_out", g.concat([g.const([3.0, 4.0]), state[0:1], y.reshape(1)]))
    g.output("fixed", g.const([1.0, 2.0]) * 3.0)
    return g


@pytest.mark.parametrize("make", [_every_op, _batch_cases])
def test_every_operation_agrees_in_numpy_and_batched_onnx(make, tmp_path):
    g = make()
    rng = np.random.default_rng(0)
    rows = {"obs": rng.normal(size=(5, 6)).astype(np.float32), "state": rng.normal(size=(5, 4)).astype(np.float32)}
    onnx_out = _onnx_outputs(g, rows, tmp_path)  # the 5 rows in one call
    for i in range(5):
        ref = g.evaluate(obs=rows["obs"][i], state=rows["state"][i])
        for name in ref:
            assert onnx_out[name].shape == (5, *ref[name].shape)
            np.testing.assert_allclose(onnx_out[name][i], ref[name], rtol=0, atol=2e-6)
    one = _onnx_outputs(g, {k: v[:1] for k, v in rows.items()}, tmp_path)  # and a batch of one
    ref = g.evaluate(obs=rows["obs"][0], state=rows["state"][0])
    for name in ref:
        np.testing.assert_allclose(one[name][0], ref[name], rtol=0, atol=2e-6)


def test_the_graph_above_uses_every_operation():
    assert {n.kind for n in _every_op().nodes} >= {
        "add",
        "sub",
        "mul",
        "div",
        "max",
        "min",
        "less",
        "neg",
        "tanh",
        "exp",
        "sin",
        "cos",
        "sqrt",
        "abs",
        "where",
        "matmul",
        "slice",
        "concat",
        "reshape",
    }


@needs_cc
def test_every_operation_agrees_in_c(tmp_path):
    import ctypes

    g = _every_op()
    header, source = c_source(g, "t", {"nominal_inertia": slice(0, 9), "max_torque": slice(0, 3)}, "test")
    (tmp_path / "t.h").write_text(header)
    (tmp_path / "t.c").write_text(source)
    lib = ctypes.CDLL(str(compile_c(tmp_path / "t.c", tmp_path / "t.so")))
    rng = np.random.default_rng(1)
    for _ in range(5):
        obs, state = rng.normal(size=6).astype(np.float32), rng.normal(size=4).astype(np.float32)
        ref = g.evaluate(obs=obs, state=state)
        torque = np.zeros(3, np.float32)
        lib.t_step(
            ctypes.c_void_p(state.ctypes.data), ctypes.c_void_p(obs.ctypes.data), ctypes.c_void_p(torque.ctypes.data)
        )
        np.testing.assert_allclose(torque, ref["torque"], rtol=0, atol=2e-6)
        np.testing.assert_allclose(state, ref["state_out"], rtol=0, atol=0)


def test_graph_checks_shapes():
    g = Graph()
    x = g.input("obs", 3)
    with pytest.raises(ValueError, match="do not broadcast"):
        x + g.const(np.ones(4))
    with pytest.raises(ValueError, match="do not multiply"):
        x @ g.const(np.ones((4, 2)))
    with pytest.raises(ValueError, match="slice"):
        x[2:5]
    with pytest.raises(ValueError, match="where takes a boolean"):
        g.where(x, x, x)


@pytest.mark.parametrize("t", [0.0, 1e-7, 1e-3, 0.1, 0.4999, 0.5001, 1.0, 2.5, 3.1])
def test_right_jacobian_graph_equals_so3(t):
    g = Graph()
    z = g.input("obs", 3)
    g.output("torque", jr_graph(z).reshape(9))
    rng = np.random.default_rng(2)
    for _ in range(3):
        axis = rng.normal(size=3)
        zeta = (t * axis / np.linalg.norm(axis)).astype(np.float32)
        got = g.evaluate(obs=zeta)["torque"].reshape(3, 3)
        np.testing.assert_allclose(got, right_jacobian(zeta.astype(np.float64)), rtol=0, atol=1e-6)


# -- closed loop against the Python controllers ---------------------------------------------------------------------


def closed_loop_gap(make_reference, exports: list[Path], episodes: int = 2) -> dict[str, float]:
    """Per v3 task, the largest |action - reference action| of each export (max over them), flying the held-out
    episodes under the reference policy and feeding every export the same observations."""
    gaps = {}
    for task in SUITE.tasks:
        env = task_env(SUITE, task, False, episodes)
        try:
            reference = make_reference(env)
            flown = [load_export(d, env, trust_pickle=True) for d in exports]
            obs, _ = env.reset(seed=SUITE.task_seed(task))
            start, worst = np.ones(episodes, bool), 0.0
            for _ in range(SUITE.episode_steps):
                action, _ = reference.predict(obs, episode_start=start)
                for policy in flown:
                    worst = max(worst, float(np.abs(policy.predict(obs, episode_start=start)[0] - action).max()))
                obs, _, terminated, truncated, _ = env.step(action)
                start = terminated | truncated
        finally:
            env.close()
        gaps[task.name] = worst
    return gaps


def _formats(source, tmp: Path) -> list[Path]:
    formats = ["onnx", "c"] if HAS_CC else ["onnx"]
    for fmt in formats:
        write(source, fmt, tmp / fmt, measure=False)
    return [tmp / fmt for fmt in formats]


@pytest.mark.parametrize(
    "name",
    [
        "pd_observer_tuned",
        "pd_integral_tuned",
        "pd_paper",
        "geometric_observer_tuned",
        "geometric_integral_tuned",
        "geometric",
    ],
)
def test_classical_export_equals_its_controller(name, tmp_path):
    entrant = SUITE.entrant(name)
    prepared = prepare(entrant, effective_kwargs(entrant, SUITE.directory))
    gaps = closed_loop_gap(prepared.make, _formats(from_entrant(name, "v3"), tmp_path))
    assert set(gaps) == {t.name for t in SUITE.tasks}
    assert max(gaps.values()) <= TOLERANCE, gaps


# -- trained residuals --------------------------------------------------------------------------------------------

RUN_TINY = ["env.tasks=[nominal, gust]", "env.n_envs=4", "env.kwargs={max_episode_steps: 40}", *SMOKE_SCHEDULE]


def _randomize(model_zip: Path, seed: int, scale: float) -> None:
    """Give the run's model a random actor (a tiny run's actor barely left zero), saved as training saves it."""
    env = task_env(SUITE, SUITE.tasks[0], False, 1)
    try:
        model = load_policy(model_zip, env).model
    finally:
        env.close()
    generator = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for name, p in model.policy.named_parameters():
            if any(part in name for part in ("policy_net", "action_net", "latent_pi", "mu.")):
                p.copy_(torch.randn(p.shape, generator=generator) * scale)
    model.save(model_zip)


@pytest.fixture(scope="module")
def structured_run(tmp_path_factory):
    """configs/residual.yaml shrunk, with every structured option on; its final model's actor made random."""
    out = tmp_path_factory.mktemp("export") / "structured"
    overrides = [
        *RUN_TINY,
        "residual.history=3",
        "residual.history_actions=true",
        "residual.observer_range=2.0",
        "residual.torque_scale=0.1",
        "residual.include_base_state=true",
    ]
    argv = [str(REPO / "configs/residual.yaml"), "--out", str(out), "--no-progress-bar"]
    for item in overrides:
        argv += ["--set", item]
    assert cli.main("ppo", argv) == 0
    _randomize(out / "model.zip", 0, 0.1)
    return out


@pytest.fixture(scope="module")
def sac_run(tmp_path_factory):
    """configs/sac_residual.yaml shrunk (torque mode, base action observed, ReLU, a squashed actor), random actor."""
    out = tmp_path_factory.mktemp("export") / "sac"
    argv = [str(REPO / "configs/sac_residual.yaml"), "--out", str(out), "--no-progress-bar"]
    for item in [*SAC_TINY, "n_timesteps=400"]:
        argv += ["--set", item]
    assert cli.main("sac", argv) == 0
    _randomize(out / "model.zip", 1, 0.1)
    return out


def test_structured_residual_export_equals_load_policy(structured_run, tmp_path):
    model = structured_run / "model.zip"
    source = from_run(model)
    assert source.residual is not None and source.residual.options.observer_range == 2.0
    gaps = closed_loop_gap(lambda env: load_policy(model, env), _formats(source, tmp_path))
    assert max(gaps.values()) <= TOLERANCE, gaps


def test_sac_torque_residual_export_equals_load_policy(sac_run, tmp_path):
    model = sac_run / "model.zip"
    source = from_run(model)
    assert source.residual.network.squash and source.residual.options.mode == "torque"
    gaps = closed_loop_gap(lambda env: load_policy(model, env), _formats(source, tmp_path))
    assert max(gaps.values()) <= TOLERANCE, gaps


def test_the_random_actor_moves_the_action(structured_run):
    """The closed-loop test above compares something: the residual's actions differ from the base's."""
    task = SUITE.tasks[0]
    env = task_env(SUITE, task, False, 2)
    try:
        policy = load_policy(structured_run / "model.zip", env)
        base = from_entrant("pd_observer_tuned", "v3")
        assert base.base == from_run(structured_run / "model.zip").base
        obs, _ = env.reset(seed=SUITE.task_seed(task))
        entrant = SUITE.entrant("pd_observer_tuned")
        reference = prepare(entrant, effective_kwargs(entrant, SUITE.directory)).make(env)
        gap = float(np.abs(policy.predict(obs)[0] - reference.predict(obs)[0]).max())
    finally:
        env.close()
    assert gap > 1e-3


# -- the leaderboard on an export ---------------------------------------------------------------------------------


def _scores(out: Path, name: str) -> dict[str, float]:
    """The leaderboard's scores of an entrant: per task and overall, and its per-task mean IAE."""
    doc = json.loads((out / "results.json").read_text())
    scores = doc["scores"][name]
    iae = {f"iae {task}": r["aggregate"]["iae_mean"] for task, r in doc["entrants"][name]["tasks"].items()}
    return {**scores["tasks"], "overall": scores["overall"], **iae}


@pytest.mark.parametrize("fmt", ["onnx", pytest.param("c", marks=needs_cc)])
def test_leaderboard_scores_an_export_as_the_agent(structured_run, tmp_path, fmt):
    model = structured_run / "model.zip"
    export = tmp_path / "export"
    assert export_main([str(model), "--format", fmt, "--out", str(export), "--no-measure"]) == 0
    meta = json.loads((export / "policy.json").read_text())
    meta["name"] = "exported"
    (export / "policy.json").write_text(json.dumps(meta))
    out = tmp_path / "board"
    common = ["--episodes", "2", "--out", str(out)]
    assert leaderboard(["--model", str(model), *common]) == 0
    trust = ["--trust-pickle"] if fmt == "c" else []
    assert leaderboard(["--model", str(export), *trust, *common]) == 0
    agent, exported = _scores(out, f"{structured_run.name}-final"), _scores(out, "exported")
    assert set(agent) == set(exported) and len(agent) == 2 * len(SUITE.tasks) + 1
    for key, value in agent.items():
        assert exported[key] == pytest.approx(value, rel=1e-4, abs=1e-6), key


def test_a_c_export_needs_trust(tmp_path):
    write(from_entrant("pd_paper", "v3"), "c", tmp_path, measure=False)
    env = task_env(SUITE, SUITE.tasks[0], False, 1)
    try:
        with pytest.raises(ValueError, match="a C export is code"):
            load_export(tmp_path, env)
    finally:
        env.close()


# -- the C source as a C program uses it ---------------------------------------------------------------------------

_MAIN = r"""
#include <stdio.h>
#include "quad_controller.h"
int main(void) {
    quad_controller_state s;
    const float J[9] = {0.082f, 0.0f, 0.0f, 0.0f, 0.0845f, 0.0f, 0.0f, 0.0f, 0.1377f};
    const float limit[3] = {2.0f, 2.0f, 2.0f};
    float obs[QUAD_CONTROLLER_OBS_DIM] = {0};
    float torque[3];
    quad_controller_reset(&s, J, limit);
    for (int k = 0; k < 3; ++k) {
        obs[0] = 0.1f * (float)(k + 1); obs[4] = -0.2f; obs[6] = 0.05f;
        quad_controller_step(&s, obs, torque);
        printf("%.9g %.9g %.9g\n", torque[0], torque[1], torque[2]);
    }
    return 0;
}
"""


@needs_cc
def test_c_source_builds_with_a_strict_compiler_and_runs_standalone(tmp_path):
    write(from_entrant("pd_observer_tuned", "v3"), "c", tmp_path)  # measures: compiles it here too
    header = (tmp_path / "quad_controller.h").read_text()
    assert "Compiled object" in header and "bytes" in header and "us (CPU time" in header
    (tmp_path / "main.c").write_text(_MAIN)
    cc = shutil.which("cc") or shutil.which("gcc")
    exe = tmp_path / "main"
    cmd = [
        cc,
        *CFLAGS,
        "-pedantic",
        "-o",
        str(exe),
        str(tmp_path / "main.c"),
        str(tmp_path / "quad_controller.c"),
        "-lm",
    ]
    done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr
    printed = np.array(
        [
            [float(x) for x in line.split()]
            for line in subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.splitlines()
        ]
    )
    # the same three steps through the Python controller
    from baselines.pd_compensator import PDCompensator
    from quad_env.inertia import J0

    entrant = SUITE.entrant("pd_observer_tuned")
    controller = PDCompensator(J0, max_torque=2.0, dt=0.01, **effective_kwargs(entrant, SUITE.directory))
    for k in range(3):
        obs = np.zeros((1, 15), np.float32)
        obs[0, 0], obs[0, 4], obs[0, 6] = 0.1 * (k + 1), -0.2, 0.05
        expected = controller(obs)[0] * 2.0
        np.testing.assert_allclose(printed[k], expected, rtol=0, atol=1e-5)


# -- what is not exported, and bad input ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("name", "match"),
    [
        ("indi_tuned", "the PD compensator's and the geometric controller's laws"),
        ("pd_observer_filtered", "attitude_filter"),
        ("mpc_tuned", "the PD compensator's and the geometric controller's laws"),
    ],
)
def test_unexported_controllers_say_why(name, match):
    with pytest.raises(ExportError, match=match):
        from_entrant(name, "v3")


def test_cli_errors_are_one_line(tmp_path, capsys):
    assert export_main(["--entrant", "no_such", "--format", "onnx", "--out", str(tmp_path)]) == 2
    assert "'no_such' is not an entrant of suite" in capsys.readouterr().err
    assert export_main([str(tmp_path / "missing"), "--format", "c", "--out", str(tmp_path)]) == 2
    with pytest.raises(SystemExit):
        export_main(["--format", "onnx", "--out", str(tmp_path)])  # neither a run nor an entrant


def test_a_bad_manifest_names_the_field(tmp_path):
    write(from_entrant("pd_paper", "v3"), "onnx", tmp_path)
    manifest = json.loads((tmp_path / "controller.json").read_text())
    manifest["files"]["onnx"] = "../elsewhere.onnx"
    (tmp_path / "controller.json").write_text(json.dumps(manifest))
    env = task_env(SUITE, SUITE.tasks[0], False, 1)
    try:
        with pytest.raises(ValueError, match="files.onnx"):
            load_export(tmp_path, env)
        manifest["files"]["onnx"], manifest["dt"] = "controller.onnx", 0.02
        (tmp_path / "controller.json").write_text(json.dumps(manifest))
        with pytest.raises(ValueError, match="control step of 0.02 s"):
            load_export(tmp_path, env)
        manifest["dt"] = 0.01
        (tmp_path / "controller.json").write_text(json.dumps(manifest))
        (tmp_path / "controller.onnx").write_bytes(_unbatched_model(manifest).SerializeToString())
        with pytest.raises(ValueError, match=r"inputs must be obs \[N, obs_dim\] and state .* without the batch axis"):
            load_export(tmp_path, env)
        (tmp_path / "controller.onnx").write_bytes(b"not a model")
        with pytest.raises(ValueError, match=r"controller.onnx: not a loadable ONNX model"):
            load_export(tmp_path, env)
    finally:
        env.close()


def _unbatched_model(manifest):
    """A model with the export's names but no batch axis (inputs [obs_dim] and [state_dim])."""
    from onnx import TensorProto, helper

    def info(name, size):
        return helper.make_tensor_value_info(name, TensorProto.FLOAT, [size])

    nodes = [helper.make_node("Identity", ["state"], ["state_out"]),
             helper.make_node("Slice", ["obs", "zero", "three"], ["torque"])]  # fmt: skip
    bounds = [helper.make_tensor("zero", TensorProto.INT64, [1], [0]),
              helper.make_tensor("three", TensorProto.INT64, [1], [3])]  # fmt: skip
    graph = helper.make_graph(nodes, "old", [info("obs", manifest["obs_dim"]), info("state", manifest["state_dim"])],
                              [info("torque", 3), info("state_out", manifest["state_dim"])], bounds)  # fmt: skip
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    return model


def test_loading_an_onnx_export_unpickles_nothing(tmp_path, monkeypatch):
    import pickle

    write(from_entrant("pd_observer_tuned", "v3"), "onnx", tmp_path)

    def refuse(*args, **kwargs):
        raise AssertionError("unpickled")

    env = task_env(SUITE, SUITE.tasks[0], False, 1)
    obs, _ = env.reset(seed=0)  # (first: numba's cache of the env's kernels is read with pickle)
    monkeypatch.setattr(pickle, "loads", refuse)
    monkeypatch.setattr(pickle, "load", refuse)
    try:
        policy = load_export(tmp_path, env)
        assert policy.predict(obs)[0].shape == (1, 3)
    finally:
        env.close()
