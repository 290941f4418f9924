"""A small static graph of float32 array operations: what an exported controller's step is built from.

The step (:mod:`train.export.laws`) is written once against :class:`Graph`, and each output format is emitted from
the graph: ONNX (:mod:`train.export.onnx_model`) and C99 (:mod:`train.export.c_source`). Every value has a fixed
shape (one controller, no batch dimension) and is float32 (``"f"``), or a boolean (``"b"``: comparisons, which only
:meth:`Graph.where` reads). Shapes broadcast as in numpy.

The operations, and their numpy meaning (``Graph.evaluate`` runs them in numpy, for tests)::

    add sub mul div max min   elementwise, broadcasting      less          a < b  ("b")
    neg tanh exp sin cos sqrt abs                            where(c, a, b) c ? a : b
    matmul                    (m, k) @ (k, n), (k,) @ (k, n), (m, k) @ (k,), (k,) @ (k,) -> ()
    slice(x, start, stop)     along the last axis           concat(xs)    along the last axis
    reshape(x, shape)         same size
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["Graph", "Node", "Value", "BINARY", "UNARY"]

BINARY = ("add", "sub", "mul", "div", "max", "min", "less")
"""Elementwise operations of two broadcast operands."""

UNARY = ("neg", "tanh", "exp", "sin", "cos", "sqrt", "abs")
"""Elementwise operations of one operand."""

_NUMPY = {
    "add": np.add,
    "sub": np.subtract,
    "mul": np.multiply,
    "div": np.divide,
    "max": np.maximum,
    "min": np.minimum,
    "less": np.less,
    "neg": np.negative,
    "tanh": np.tanh,
    "exp": np.exp,
    "sin": np.sin,
    "cos": np.cos,
    "sqrt": np.sqrt,
    "abs": np.abs,
}


@dataclass(frozen=True, eq=False)
class Value:
    """One array of the graph: node ``index``'s output (or an input or a constant), of ``shape`` and ``dtype``."""

    graph: Graph
    index: int
    shape: tuple[int, ...]
    dtype: str = "f"

    @property
    def size(self) -> int:
        return math.prod(self.shape)

    def _other(self, other: Any) -> Value:
        return other if isinstance(other, Value) else self.graph.const(other)

    def __add__(self, other: Any) -> Value:
        return self.graph.op("add", self, self._other(other))

    def __radd__(self, other: Any) -> Value:
        return self.graph.op("add", self._other(other), self)

    def __sub__(self, other: Any) -> Value:
        return self.graph.op("sub", self, self._other(other))

    def __rsub__(self, other: Any) -> Value:
        return self.graph.op("sub", self._other(other), self)

    def __mul__(self, other: Any) -> Value:
        return self.graph.op("mul", self, self._other(other))

    def __rmul__(self, other: Any) -> Value:
        return self.graph.op("mul", self._other(other), self)

    def __truediv__(self, other: Any) -> Value:
        return self.graph.op("div", self, self._other(other))

    def __rtruediv__(self, other: Any) -> Value:
        return self.graph.op("div", self._other(other), self)

    def __neg__(self) -> Value:
        return self.graph.op("neg", self)

    def __matmul__(self, other: Any) -> Value:
        return self.graph.op("matmul", self, self._other(other))

    def __rmatmul__(self, other: Any) -> Value:
        return self.graph.op("matmul", self._other(other), self)

    def __lt__(self, other: Any) -> Value:
        return self.graph.op("less", self, self._other(other))

    def __gt__(self, other: Any) -> Value:
        return self.graph.op("less", self._other(other), self)

    def __getitem__(self, index: slice) -> Value:
        """``x[a:b]``: entries ``a`` to ``b`` of the last axis (a plain slice, step 1, within the axis: no
        negative or clamped bounds)."""
        if not isinstance(index, slice) or index.step not in (None, 1):
            raise TypeError(f"a graph value takes x[start:stop] on its last axis, got {index!r}")
        start = 0 if index.start is None else index.start
        stop = self.shape[-1] if index.stop is None else index.stop
        return self.graph.op("slice", self, start=start, stop=stop)

    def reshape(self, *shape: int) -> Value:
        return self.graph.op("reshape", self, shape=tuple(shape))


@dataclass(frozen=True)
class Node:
    """An operation: ``kind``, its operands (indices of values), attributes, and its output's index."""

    kind: str
    operands: tuple[int, ...]
    attrs: dict[str, Any]
    output: int


@dataclass(eq=False)
class Graph:
    """A step function under construction: named inputs and outputs, constants and operations (module docstring).

    ``inputs`` and ``outputs`` map names to values in their order; ``constants`` maps a value's index to its float32
    array; ``nodes`` are in the order they were made, which is an order of evaluation."""

    inputs: dict[str, Value] = field(default_factory=dict)
    outputs: dict[str, Value] = field(default_factory=dict)
    constants: dict[int, np.ndarray] = field(default_factory=dict)
    nodes: list[Node] = field(default_factory=list)
    values: list[Value] = field(default_factory=list)

    def _new(self, shape: tuple[int, ...], dtype: str = "f") -> Value:
        value = Value(self, len(self.values), tuple(int(n) for n in shape), dtype)
        self.values.append(value)
        return value

    def input(self, name: str, size: int) -> Value:
        """A named input vector of ``size`` entries."""
        if name in self.inputs:
            raise ValueError(f"input {name!r} given twice")
        self.inputs[name] = value = self._new((size,))
        return value

    def output(self, name: str, value: Value) -> None:
        """Name ``value`` an output (a float32 vector)."""
        if value.dtype != "f" or len(value.shape) != 1:
            raise ValueError(f"output {name!r} must be a float vector, got shape {value.shape} ({value.dtype})")
        self.outputs[name] = value

    def const(self, array: Any) -> Value:
        """A float32 constant (a Python number is a scalar)."""
        data = np.asarray(array, dtype=np.float32)
        value = self._new(data.shape)
        self.constants[value.index] = data
        return value

    def op(self, kind: str, *operands: Value, **attrs: Any) -> Value:
        """Append one operation (module docstring) and return its output."""
        shape, dtype = _infer(kind, operands, attrs)
        out = self._new(shape, dtype)
        self.nodes.append(Node(kind, tuple(v.index for v in operands), attrs, out.index))
        return out

    # -- conveniences ------------------------------------------------------------------------------------------

    def where(self, cond: Value, a: Any, b: Any) -> Value:
        return self.op(
            "where", cond, a if isinstance(a, Value) else self.const(a), b if isinstance(b, Value) else self.const(b)
        )

    def concat(self, parts: Sequence[Value]) -> Value:
        return parts[0] if len(parts) == 1 else self.op("concat", *parts)

    def clip(self, x: Value, lo: Any, hi: Any) -> Value:
        """``min(max(x, lo), hi)``."""
        return self.op("min", self.op("max", x, x._other(lo)), x._other(hi))

    def live(self) -> tuple[list[Node], list[int]]:
        """The nodes that the outputs need, in order, and the constants they read (what the emitters write)."""
        needed = {v.index for v in self.outputs.values()}
        nodes = []
        for node in reversed(self.nodes):
            if node.output in needed:
                nodes.append(node)
                needed.update(node.operands)
        return nodes[::-1], sorted(i for i in self.constants if i in needed)

    # -- reference evaluation -----------------------------------------------------------------------------------

    def evaluate(self, **inputs: np.ndarray) -> dict[str, np.ndarray]:
        """The outputs for ``inputs`` (float32 arrays by input name), computed in numpy float32."""
        env: dict[int, np.ndarray] = {i: c for i, c in self.constants.items()}
        for name, value in self.inputs.items():
            env[value.index] = np.asarray(inputs[name], np.float32).reshape(value.shape)
        for node in self.nodes:
            args = [env[i] for i in node.operands]
            env[node.output] = _run(node, args)
        return {name: env[v.index] for name, v in self.outputs.items()}


def _broadcast(kind: str, shapes: Sequence[tuple[int, ...]]) -> tuple[int, ...]:
    try:
        return tuple(np.broadcast_shapes(*shapes))
    except ValueError:
        raise ValueError(f"{kind}: shapes {list(shapes)} do not broadcast") from None


def _infer(kind: str, operands: Sequence[Value], attrs: dict[str, Any]) -> tuple[tuple[int, ...], str]:
    shapes = [v.shape for v in operands]
    if kind in BINARY:
        if any(v.dtype != "f" for v in operands):
            raise ValueError(f"{kind} takes float operands")
        return _broadcast(kind, shapes), "b" if kind == "less" else "f"
    if kind in UNARY:
        return shapes[0], "f"
    if kind == "where":
        if operands[0].dtype != "b" or any(v.dtype != "f" for v in operands[1:]):
            raise ValueError("where takes a boolean condition and two float operands")
        return _broadcast(kind, shapes), "f"
    if kind == "matmul":
        a, b = shapes
        if len(a) > 2 or len(b) > 2 or not a or not b or a[-1] != b[0]:
            raise ValueError(f"matmul: shapes {a} and {b} do not multiply")
        return a[:-1] + b[1:], "f"
    if kind == "slice":
        start, stop = attrs["start"], attrs["stop"]
        if not 0 <= start < stop <= shapes[0][-1]:
            raise ValueError(f"slice [{start}:{stop}] of a last axis of {shapes[0][-1]}")
        return shapes[0][:-1] + (stop - start,), "f"
    if kind == "concat":
        if len({s[:-1] for s in shapes}) != 1:
            raise ValueError(f"concat: shapes {shapes} differ before the last axis")
        return shapes[0][:-1] + (sum(s[-1] for s in shapes),), "f"
    if kind == "reshape":
        if math.prod(attrs["shape"]) != math.prod(shapes[0]):
            raise ValueError(f"reshape of {shapes[0]} to {attrs['shape']}")
        return tuple(attrs["shape"]), "f"
    raise ValueError(f"unknown operation {kind!r}")


def _run(node: Node, args: list[np.ndarray]) -> np.ndarray:
    kind = node.kind
    if kind in _NUMPY:
        out = _NUMPY[kind](*args)
        return out if out.dtype == np.bool_ else out.astype(np.float32)
    if kind == "where":
        return np.where(*args).astype(np.float32)
    if kind == "matmul":
        return np.matmul(*args).astype(np.float32)
    if kind == "slice":
        return args[0][..., node.attrs["start"] : node.attrs["stop"]]
    if kind == "concat":
        return np.concatenate(args, axis=-1)
    return args[0].reshape(node.attrs["shape"])
