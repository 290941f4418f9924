"""A :class:`train.export.graph.Graph` as an ONNX model (:class:`train.export.runtime.OnnxStep` runs it).

The model has opset :data:`OPSET`; its inputs and outputs are the graph's, by name, float32 vectors (an exported
controller's: ``obs`` and ``state`` in, ``torque`` and ``state_out`` out). Each graph operation is one ONNX node
(``max``/``min`` are ``Max``/``Min``, ``slice`` a ``Slice`` on the last axis, ``matmul`` a ``MatMul``), each
constant an initializer. Reading a model is parsing protobuf: no code in the file runs.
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
    """The ONNX ``ModelProto`` of ``graph`` (checked with ``onnx.checker``)."""
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    def tensor(index: int) -> str:
        return f"v{index}"

    live, constants = graph.live()
    initializers = [numpy_helper.from_array(graph.constants[i], tensor(i)) for i in constants]
    nodes = []
    for node in live:
        inputs = [tensor(i) for i in node.operands]
        attrs: dict[str, Any] = {}
        if node.kind == "concat":
            attrs["axis"] = -1
        elif node.kind == "slice":
            bounds = f"v{node.output}_bounds"
            for part, value in (("starts", node.attrs["start"]), ("ends", node.attrs["stop"]), ("axes", -1)):
                initializers.append(numpy_helper.from_array(np.array([value], np.int64), f"{bounds}_{part}"))
                inputs.append(f"{bounds}_{part}")
        elif node.kind == "reshape":
            shape_name = f"v{node.output}_shape"
            initializers.append(numpy_helper.from_array(np.array(node.attrs["shape"], np.int64), shape_name))
            inputs.append(shape_name)
        nodes.append(helper.make_node(_OPS[node.kind], inputs, [tensor(node.output)], **attrs))
    for out_name, value in graph.outputs.items():
        nodes.append(helper.make_node("Identity", [tensor(value.index)], [out_name]))
    renamed = {v.index: name for name, v in graph.inputs.items()}
    for node in nodes:  # the graph's inputs under their own names
        node.input[:] = [renamed.get(int(i[1:]), i) if i.startswith("v") and i[1:].isdigit() else i for i in node.input]

    def info(name: str, size: int) -> Any:
        return helper.make_tensor_value_info(name, TensorProto.FLOAT, [size])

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
