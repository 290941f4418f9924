"""A :class:`train.export.graph.Graph` as an ONNX model (:class:`train.export.runtime.OnnxStep` runs it).

The model has opset :data:`OPSET`; its inputs and outputs are the graph's, by name, float32 and batched: a leading
axis ``N`` of rows, each row one controller (an exported controller's: ``obs [N, obs_dim]`` and
``state [N, state_dim]`` in, ``torque [N, 3]`` and ``state_out [N, state_dim]`` out), so that one call steps every
env. Each graph operation is one ONNX node on the batched values (``max``/``min`` are ``Max``/``Min``, ``slice`` a
``Slice`` on the last axis, ``matmul`` a ``MatMul``), with a ``Reshape`` where a row's operands of unequal rank
must line up behind the batch axis, and an ``Expand`` where a constant joins the rows (``concat``, an output);
each constant is an initializer, without the batch axis. Reading a model is parsing protobuf: no code in the file
runs.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from train.export.graph import Graph

__all__ = ["OPSET", "to_onnx"]

OPSET = 17
"""The ONNX opset of exported models."""

_OPS = {
    "add": "Add",
    "sub": "Sub",
    "mul": "Mul",
    "div": "Div",
    "max": "Max",
    "min": "Min",
    "less": "Less",
    "neg": "Neg",
    "tanh": "Tanh",
    "exp": "Exp",
    "sin": "Sin",
    "cos": "Cos",
    "sqrt": "Sqrt",
    "abs": "Abs",
    "where": "Where",
    "matmul": "MatMul",
    "concat": "Concat",
    "slice": "Slice",
    "reshape": "Reshape",
}


def to_onnx(graph: Graph, name: str, doc: str = "") -> Any:
    """The batched ONNX ``ModelProto`` of ``graph`` (module docstring; checked with ``onnx.checker``)."""
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    live, constants = graph.live()
    shapes = {v.index: v.shape for v in graph.values}  # each value's shape in one row
    names = {v.index: n for n, v in graph.inputs.items()}
    batched = {v.index for v in graph.inputs.values()}  # the values with the batch axis in front
    initializers = [numpy_helper.from_array(graph.constants[i], f"v{i}") for i in constants]
    nodes: list[Any] = []
    first = next(iter(graph.inputs))

    def tensor(index: int) -> str:
        return names.get(index, f"v{index}")

    def const(array: np.ndarray, label: str) -> str:
        initializers.append(numpy_helper.from_array(array, label))
        return label

    def node(op: str, inputs: list[str], output: str, **attrs: Any) -> str:
        nodes.append(helper.make_node(op, inputs, [output], **attrs))
        return output

    rows = node("Shape", [first], "rows", start=0, end=1)  # [N]

    def reshaped(source: str, shape: tuple[int, ...], label: str) -> str:
        """A batched tensor as ``[N, *shape]`` (the same entries per row)."""
        return node("Reshape", [source, const(np.array([0, *shape], np.int64), f"{label}_shape")], label)

    def lifted(index: int, rank: int, label: str) -> str:
        """A batched value with ones inserted after the batch axis up to a row rank of ``rank``."""
        shape = shapes[index]
        if index not in batched or len(shape) >= rank:
            return tensor(index)
        return reshaped(tensor(index), (1,) * (rank - len(shape)) + shape, label)

    def expanded(index: int, label: str) -> str:
        """A constant repeated over the rows: ``[N, *shape]``."""
        target = node("Concat", [rows, const(np.array(shapes[index], np.int64), f"{label}_row")], f"{label}_to",
                      axis=0)  # fmt: skip
        return node("Expand", [tensor(index), target], label)

    for n in live:
        out, ops = f"v{n.output}", n.operands
        if any(i in batched for i in ops):
            batched.add(n.output)
        if n.output not in batched:  # constants only: as in one row
            inputs = [tensor(i) for i in ops]
        elif n.kind == "matmul":  # as numpy's matmul of one row's operands, a batch axis in front of either
            a, b = ops
            ra, rb = len(shapes[a]), len(shapes[b])
            if a in batched and b in batched and (ra, rb) != (2, 2):  # a vector as a (1, k) or (k, 1) matrix
                left = reshaped(tensor(a), (1, *shapes[a]), f"{out}_a") if ra == 1 else tensor(a)
                right = reshaped(tensor(b), (*shapes[b], 1), f"{out}_b") if rb == 1 else tensor(b)
                reshaped(node("MatMul", [left, right], f"{out}_mm"), shapes[n.output], out)
            elif b in batched and rb == 1:  # A x = x A^T (or a . x = x . a) with x the rows
                other = node("Transpose", [tensor(a)], f"{out}_aT", perm=[1, 0]) if ra == 2 else tensor(a)
                node("MatMul", [tensor(b), other], out)
            else:
                node("MatMul", [tensor(a), tensor(b)], out)
            continue
        elif n.kind == "concat":
            inputs = [tensor(i) if i in batched else expanded(i, f"{out}_in{k}") for k, i in enumerate(ops)]
        elif n.kind in ("slice", "reshape"):
            inputs = [tensor(ops[0])]
        else:  # elementwise: the rows' operands of one rank behind the batch axis, constants broadcast as in a row
            rank = max(len(shapes[i]) for i in ops)
            inputs = [lifted(i, rank, f"{out}_in{k}") for k, i in enumerate(ops)]
        attrs: dict[str, Any] = {}
        if n.kind == "concat":
            attrs["axis"] = -1
        elif n.kind == "slice":
            for part, value in (("starts", n.attrs["start"]), ("ends", n.attrs["stop"]), ("axes", -1)):
                inputs.append(const(np.array([value], np.int64), f"{out}_{part}"))
        elif n.kind == "reshape":
            lead = [0] if n.output in batched else []
            inputs.append(const(np.array([*lead, *n.attrs["shape"]], np.int64), f"{out}_shape"))
        node(_OPS[n.kind], inputs, out, **attrs)
    for out_name, value in graph.outputs.items():
        source = tensor(value.index) if value.index in batched else expanded(value.index, f"{out_name}_rows")
        node("Identity", [source], out_name)

    def info(label: str, size: int) -> Any:
        return helper.make_tensor_value_info(label, TensorProto.FLOAT, ["N", size])

    model = helper.make_model(
        helper.make_graph(
            nodes,
            name,
            [info(n, v.size) for n, v in graph.inputs.items()],
            [info(n, v.size) for n, v in graph.outputs.items()],
            initializers,
        ),
        opset_imports=[helper.make_opsetid("", OPSET)],
        producer_name="quad_env",
        doc_string=doc,
    )
    model.ir_version = 8  # the oldest that opset 17 allows: readable by older runtimes too
    onnx.checker.check_model(model)
    return model
