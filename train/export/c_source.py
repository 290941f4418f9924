"""A :class:`train.export.graph.Graph` as dependency-free C99: one source and one header.

The generated code is float32 throughout, allocates nothing and holds only fixed-size arrays: the constants (the
network's weights among them) are ``static const float`` arrays, and every intermediate value is a local array of
the step function. Each graph operation becomes one loop nest (elementwise operations broadcast with constant
strides), so the source reads as the graph does. The header declares::

    typedef struct { float s[PREFIX_STATE_DIM]; } PREFIX_state;
    void PREFIX_reset(PREFIX_state *state, const float nominal_inertia[9], const float max_torque[3]);
    void PREFIX_step(PREFIX_state *state, const float obs[PREFIX_OBS_DIM], float torque[3]);

``reset`` writes the vehicle's parameters (its nominal inertia, row-major, kg m^2, and its torque limit per axis,
N m) into the state and zeroes the rest: the start of an episode. ``step`` is one control step. The source needs
only ``<math.h>`` (link with ``-lm``) and compiles with ``gcc -std=c99 -O2 -Wall -Wextra -Werror``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from train.export.graph import Graph, Node, Value

__all__ = ["c_source"]

_BINARY = {
    "add": "{a} + {b}",
    "sub": "{a} - {b}",
    "mul": "{a} * {b}",
    "div": "{a} / {b}",
    "max": "fmaxf({a}, {b})",
    "min": "fminf({a}, {b})",
    "less": "({a} < {b}) ? 1.0f : 0.0f",
}
_UNARY = {
    "neg": "-{a}",
    "tanh": "tanhf({a})",
    "exp": "expf({a})",
    "sin": "sinf({a})",
    "cos": "cosf({a})",
    "sqrt": "sqrtf({a})",
    "abs": "fabsf({a})",
}


def _float(x: float) -> str:
    text = repr(float(np.float32(x)))
    if text in ("inf", "-inf", "nan"):
        raise ValueError(f"a constant of the graph is {text}: C has no literal for it")
    return f"{text}f" if ("." in text or "e" in text) else f"{text}.0f"


def _index(shape: tuple[int, ...], out_shape: tuple[int, ...], loops: list[str]) -> str:
    """The flat index into an operand of ``shape`` broadcast to ``out_shape``, in the loop variables ``loops``."""
    if not shape:
        return "0"
    offset = len(out_shape) - len(shape)
    strides = [math.prod(shape[k + 1 :]) for k in range(len(shape))]
    terms = [
        f"{loops[offset + k]} * {strides[k]}" if strides[k] != 1 else loops[offset + k]
        for k in range(len(shape))
        if shape[k] != 1
    ]
    return " + ".join(terms) or "0"


class _Emitter:
    def __init__(self, graph: Graph, names: Mapping[int, str]):
        self.graph, self.names, self.lines = graph, dict(names), []

    def ref(self, value: Value, index: str) -> str:
        return f"{self.names[value.index]}[{index}]"

    def node(self, node: Node) -> None:
        values = self.graph.values
        out = values[node.output]
        args = [values[i] for i in node.operands]
        name = self.names[out.index] = f"v{out.index}"
        self.lines.append(f"    float {name}[{max(out.size, 1)}];  /* {node.kind} {list(out.shape)} */")
        shape = out.shape
        loops = [f"i{k}" for k in range(len(shape))]
        flat = _index(shape, shape, loops)
        if node.kind in _BINARY or node.kind in _UNARY or node.kind == "where":
            refs = [self.ref(a, _index(a.shape, shape, loops)) for a in args]
            if node.kind == "where":
                expr = f"({refs[0]} != 0.0f) ? {refs[1]} : {refs[2]}"
            elif node.kind in _BINARY:
                expr = _BINARY[node.kind].format(a=refs[0], b=refs[1])
            else:
                expr = _UNARY[node.kind].format(a=refs[0])
            self._loop_nest(shape, f"{name}[{flat}] = {expr}")
        elif node.kind == "matmul":
            self._matmul(name, *args)
        elif node.kind == "slice":
            start, width, total = node.attrs["start"], shape[-1], args[0].shape[-1]
            rows = math.prod(shape[:-1])
            self._loop_nest(
                (rows, width), f"{name}[i0 * {width} + i1] = {self.names[args[0].index]}[i0 * {total} + {start} + i1]"
            )
        elif node.kind == "concat":
            rows, width, offset = math.prod(shape[:-1]), shape[-1], 0
            for a in args:
                w = a.shape[-1]
                self._loop_nest(
                    (rows, w), f"{name}[i0 * {width} + {offset} + i1] = {self.names[a.index]}[i0 * {w} + i1]"
                )
                offset += w
        elif node.kind == "reshape":
            self._loop_nest((out.size,), f"{name}[i0] = {self.names[args[0].index]}[i0]")
        else:
            raise ValueError(f"no C for operation {node.kind!r}")

    def _loop_nest(self, shape: tuple[int, ...], statement: str) -> None:
        if not shape:
            self.lines.append(f"    {statement};")
            return
        loops = [f"i{k}" for k in range(len(shape))]
        for k, n in enumerate(shape):
            self.lines.append("    " * (k + 1) + f"for (int {loops[k]} = 0; {loops[k]} < {n}; ++{loops[k]}) {{")
        self.lines.append("    " * (len(shape) + 1) + statement + ";")
        for k in reversed(range(len(shape))):
            self.lines.append("    " * (k + 1) + "}")

    def _matmul(self, name: str, a: Value, b: Value) -> None:
        m = a.shape[0] if len(a.shape) == 2 else 1
        k = a.shape[-1]
        n = b.shape[1] if len(b.shape) == 2 else 1
        an, bn = self.names[a.index], self.names[b.index]
        self.lines += [
            f"    for (int i0 = 0; i0 < {m}; ++i0) {{",
            f"        for (int i1 = 0; i1 < {n}; ++i1) {{",
            "            float acc = 0.0f;",
            f"            for (int i2 = 0; i2 < {k}; ++i2) acc += {an}[i0 * {k} + i2] * {bn}[i2 * {n} + i1];",
            f"            {name}[i0 * {n} + i1] = acc;",
            "        }",
            "    }",
        ]


def _array(name: str, data: np.ndarray) -> str:
    flat = np.asarray(data, np.float32).reshape(-1)
    if flat.size == 0:
        raise ValueError(f"constant {name} is empty")
    body = ", ".join(_float(x) for x in flat)
    return f"static const float {name}[{flat.size}] = {{{body}}};"


def c_source(
    graph: Graph,
    prefix: str,
    state_init: Mapping[str, slice],
    comment: str,
) -> tuple[str, str]:
    """``(header, source)`` of ``graph``'s step (inputs ``obs`` and ``state``, outputs ``torque`` and
    ``state_out``), with ``reset`` writing ``nominal_inertia`` (9) and ``max_torque`` (3) into the state entries
    ``state_init`` gives and zeroing the others. ``comment`` heads the header (what it is, its size, its step
    time)."""
    obs, state = graph.inputs["obs"], graph.inputs["state"]
    torque, state_out = graph.outputs["torque"], graph.outputs["state_out"]
    if torque.size != 3 or state_out.size != state.size:
        raise ValueError("the step must output torque (3) and state_out (the size of state)")
    upper = prefix.upper()
    guard = f"{upper}_H"
    header = "\n".join(
        [
            "/*",
            *[f" * {line}".rstrip() for line in comment.splitlines()],
            " */",
            f"#ifndef {guard}",
            f"#define {guard}",
            "",
            f"#define {upper}_OBS_DIM {obs.size}",
            f"#define {upper}_STATE_DIM {state.size}",
            "",
            f"typedef struct {{ float s[{upper}_STATE_DIM]; }} {prefix}_state;",
            "",
            "/* Start an episode: the vehicle's nominal inertia (row-major, kg m^2), torque limit per axis (N m). */",
            f"void {prefix}_reset({prefix}_state *state, const float nominal_inertia[9], const float max_torque[3]);",
            "",
            "/* One control step: the observation in, the body torque (N m) out; the state advances. */",
            f"void {prefix}_step({prefix}_state *state, const float obs[{upper}_OBS_DIM], float torque[3]);",
            "",
            f"#endif /* {guard} */",
            "",
        ]
    )
    names = {obs.index: "obs", state.index: "state->s"}
    lines = [f'#include "{prefix}.h"', "", "#include <math.h>", ""]
    nodes, constants = graph.live()
    for index in constants:
        names[index] = f"c{index}"
        lines.append(_array(f"c{index}", graph.constants[index]))
    J, limit = state_init["nominal_inertia"], state_init["max_torque"]
    lines += [
        "",
        f"void {prefix}_reset({prefix}_state *state, const float nominal_inertia[9], const float max_torque[3])",
        "{",
        f"    for (int i = 0; i < {upper}_STATE_DIM; ++i) state->s[i] = 0.0f;",
        f"    for (int i = 0; i < 9; ++i) state->s[{J.start} + i] = nominal_inertia[i];",
        f"    for (int i = 0; i < 3; ++i) state->s[{limit.start} + i] = max_torque[i];",
        "}",
        "",
        f"void {prefix}_step({prefix}_state *state, const float obs[{upper}_OBS_DIM], float torque[3])",
        "{",
    ]
    emitter = _Emitter(graph, names)
    for node in nodes:
        emitter.node(node)
    lines += emitter.lines
    lines += [
        f"    for (int i = 0; i < 3; ++i) torque[i] = {emitter.names[torque.index]}[i];",
        f"    for (int i = 0; i < {upper}_STATE_DIM; ++i) state->s[i] = {emitter.names[state_out.index]}[i];",
        "}",
        "",
    ]
    return header, "\n".join(lines)
