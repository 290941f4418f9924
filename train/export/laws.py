"""The exported controller's step as a graph: the base law, the residual composition, the network and its inputs.

:func:`build_step` writes one control step of a controller as a :class:`train.export.graph.Graph` with inputs
``obs`` (the env's raw observation) and ``state``, and outputs ``torque`` (N m, what the env applies: the action
clipped to the torque limit, times the limit) and ``state_out``. The state is one float32 vector whose layout
(:class:`StateLayout`) is the export's manifest: the vehicle's parameters first (``nominal_inertia``, 9 entries,
row-major; ``max_torque``, 3), set at reset and never changed, then what the step remembers, all zero at an
episode's start:

* the base law's (:class:`baselines.pd_compensator.PDCompensator`): its integral action (``integral``,
  ``integral_prev_rate_error``, ``integral_prev_feedback``, ``integral_prev_saturated``, ``integral_started``) and
  its disturbance observer (``observer``, ``observer_prev_Omega``, ``observer_prev_torque``, ``observer_started``),
  each only if the law has it, as :mod:`baselines.integral` defines them;
* the residual's history (``history``: the last ``history`` error vectors, most recent first, and the actions
  after them; ``last_error``, ``last_action``: what the next step shifts in), as
  :class:`quad_env.wrappers.ResidualTransform` keeps it.

A trained agent's step is the residual transform's extended observation, the observation normalization
(VecNormalize's frozen statistics), the actor network (deterministic), and the composition with the base
(:meth:`quad_env.wrappers.ResidualTransform.combine`); a classical controller's is its law alone. Each part is
written after the Python code it mirrors, in float32; the tests check them against it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from baselines.integral import DEFAULT_BOUND_FRACTION
from quad_env import so3
from quad_env.core import OBS_LAYOUT
from train.export.graph import Graph, Value

__all__ = ["BaseLaw", "Network", "ResidualSpec", "StateLayout", "build_step", "ExportError"]


class ExportError(ValueError):
    """What cannot be exported, and why."""


_HAT = np.stack([so3.hat(axis).ravel() for axis in np.eye(3)], axis=1)  # vec(hat(v)) = _HAT @ v, row-major


def hat(v: Value) -> Value:
    """``hat(v)`` (3, 3) of a 3-vector: ``hat(v) @ w = v x w``."""
    return (v.graph.const(_HAT) @ v).reshape(3, 3)


def _sinc(g: Graph, x: Value) -> Value:
    """``sin(x) / x`` (1 at 0)."""
    small = x < 1e-4
    return g.where(small, 1.0 - x * x * (1.0 / 6.0), g.op("sin", x) / g.op("max", x, g.const(1e-30)))


def right_jacobian(z: Value) -> Value:
    """``Jr(z) = I - B Z + C Z^2`` (``quad_env.so3.right_jacobian``): ``B = (1 - cos t) / t^2`` written as
    ``sinc(t / 2)^2 / 2`` (no cancellation), ``C = (t - sin t) / t^3`` by its series below ``t = 0.5``."""
    g = z.graph
    t2 = z @ z
    t = g.op("sqrt", t2)
    half = _sinc(g, t * 0.5)
    B = half * half * 0.5
    series = (1.0 / 6.0) + t2 * (-1.0 / 120.0 + t2 * (1.0 / 5040.0 + t2 * (-1.0 / 362880.0 + t2 * (1.0 / 39916800.0))))
    exact = (t - g.op("sin", t)) / g.op("max", t2 * t, g.const(1e-30))
    C = g.where(t < 0.5, series, exact)
    Z = hat(z)
    return g.const(np.eye(3)) - B * Z + C * (Z @ Z)


def exponential(z: Value) -> Value:
    """``exp(hat(z))`` (3, 3), Rodrigues' formula ``I + A Z + B Z^2`` with ``A = sinc(t)``, ``B = sinc(t / 2)^2 / 2``
    (``quad_env.so3.exp``)."""
    g = z.graph
    t = g.op("sqrt", z @ z)
    half = _sinc(g, t * 0.5)
    Z = hat(z)
    return g.const(np.eye(3)) + _sinc(g, t) * Z + (half * half * 0.5) * (Z @ Z)


_TRANSPOSE = np.eye(9)[[3 * (k % 3) + k // 3 for k in range(9)]]  # vec(M^T) = _TRANSPOSE @ vec(M)
_VEE = np.zeros((3, 9))
_VEE[0, 7], _VEE[1, 2], _VEE[2, 3] = 1.0, 1.0, 1.0  # vee(M) = (M_21, M_02, M_10)


def transpose(M: Value) -> Value:
    """``M^T`` of a (3, 3) value."""
    return (M.graph.const(_TRANSPOSE) @ M.reshape(9)).reshape(3, 3)


def vee(M: Value) -> Value:
    """``vee(M)`` (3,) of a skew (3, 3) value, the inverse of :func:`hat`."""
    return M.graph.const(_VEE) @ M.reshape(9)


class StateLayout:
    """Named entries of the state vector, in the order they are declared (module docstring)."""

    def __init__(self) -> None:
        self.fields: dict[str, slice] = {}

    def add(self, name: str, size: int) -> None:
        start = self.size
        self.fields[name] = slice(start, start + size)

    @property
    def size(self) -> int:
        return max((s.stop for s in self.fields.values()), default=0)

    def as_json(self) -> dict[str, list[int]]:
        return {name: [s.start, s.stop] for name, s in self.fields.items()}


class _Step:
    """The graph under construction, with its state's reads and the new values written."""

    def __init__(self, obs_dim: int, layout: StateLayout):
        self.g, self.layout = Graph(), layout
        self.obs = self.g.input("obs", obs_dim)
        self.state = self.g.input("state", layout.size)
        self.new: dict[str, Value] = {}

    def read(self, name: str) -> Value:
        s = self.layout.fields[name]
        return self.state[s.start : s.stop]

    def write(self, name: str, value: Value) -> None:
        size = self.layout.fields[name].stop - self.layout.fields[name].start
        if value.shape != (size,):
            raise ValueError(f"state {name!r}: {size} entries, got shape {value.shape}")
        self.new[name] = value

    def finish(self, torque: Value) -> Graph:
        parts = [self.new.get(name, self.read(name)) for name in self.layout.fields]
        self.g.output("torque", torque)
        self.g.output("state_out", self.g.concat(parts))
        return self.g


@dataclass(frozen=True)
class BaseLaw:
    """A classical law as the export writes it: the PD compensator (:class:`baselines.pd_compensator.PDCompensator`:
    ``eta``, ``xi``) or the geometric controller (:class:`baselines.geometric.GeometricLee`: ``k_R``, ``k_Omega``,
    ``scale_with_inertia``), with the integral action and the disturbance observer of :mod:`baselines.integral` and
    their bounds (None: the default, ``max_torque / 20``, which then follows the vehicle's torque limit)."""

    law: str  # "pd_compensator" or "geometric"
    gains: tuple[float, float]  # (eta, xi) or (k_R, k_Omega), the latter for Lee's inertia
    dt: float
    ki: float = 0.0
    integral_bound: tuple[float, float, float] | None = None
    observer_bandwidth: float = 0.0
    observer_bound: tuple[float, float, float] | None = None
    scale_with_inertia: bool = False  # geometric: k_R, k_Omega times trace(J0) / trace(LEE_INERTIA)

    @classmethod
    def of(cls, policy: str, kwargs: Mapping[str, Any], dt: float) -> BaseLaw:
        """The law of a controller ``policy`` (``"module:attr"``) built with ``kwargs``; an :class:`ExportError`
        for what the export does not write (the reason named)."""
        from baselines.geometric import GeometricLee
        from baselines.pd_compensator import PDCompensator

        laws = {"baselines.pd_compensator:PDCompensator": ("pd_compensator", PDCompensator),
                "baselines.geometric:GeometricLee": ("geometric", GeometricLee)}  # fmt: skip
        if policy not in laws:
            raise ExportError(
                f"{policy}: the export writes the PD compensator's and the geometric controller's laws ("
                f"{', '.join(laws)}, with their integral action and disturbance observer); other controllers' laws "
                "are not written"
            )
        for key in ("attitude_filter", "use_true_inertia"):
            if kwargs.get(key):
                raise ExportError(f"{policy} with {key}: not exported (the export writes the law without it)")
        law, controller = laws[policy]
        J = np.eye(3)
        probe = controller(J, max_torque=1.0, dt=dt, **kwargs)  # validates every keyword
        if law == "pd_compensator":
            gains, scaled = (probe.eta, probe.xi), False
        else:  # (the probe's gains are scaled for J = I: undo it, the export scales them for its J0)
            scaled = bool(kwargs.get("scale_with_inertia", True))
            from baselines.geometric import LEE_INERTIA

            factor = float(np.trace(J) / np.trace(LEE_INERTIA)) if scaled else 1.0
            gains = (probe.k_R / factor, probe.k_Omega / factor)

        def bound(part: Any, key: str) -> tuple[float, float, float] | None:
            if part is None or kwargs.get(key) is None:
                return None
            return tuple(float(b) for b in part.bound)  # type: ignore[return-value]

        return cls(law, gains, float(dt), probe.ki, bound(probe.integral, "integral_bound"), probe.observer_bandwidth,
                   bound(probe.observer, "observer_bound"), scaled)  # fmt: skip

    def declare(self, layout: StateLayout) -> None:
        if self.ki > 0:
            for name, size in (
                ("integral", 3),
                ("integral_prev_rate_error", 3),
                ("integral_prev_feedback", 3),
                ("integral_prev_saturated", 1),
                ("integral_started", 1),
            ):
                layout.add(name, size)
        if self.observer_bandwidth > 0:
            for name, size in (
                ("observer", 3),
                ("observer_prev_Omega", 3),
                ("observer_prev_torque", 3),
                ("observer_started", 1),
            ):
                layout.add(name, size)

    def bounds(self, step: _Step) -> tuple[Value | None, Value | None]:
        """The integral's and the observer's bounds (N m per axis), or None without them."""
        limit = step.read("max_torque")

        def one(on: bool, value: tuple[float, ...] | None) -> Value | None:
            if not on:
                return None
            return limit * DEFAULT_BOUND_FRACTION if value is None else step.g.const(value)

        return one(self.ki > 0, self.integral_bound), one(self.observer_bandwidth > 0, self.observer_bound)

    def action(
        self,
        step: _Step,
        gain_scale: Value | None = None,
        inertia_scale: Value | None = None,
        observer_scale: Value | None = None,
        advance: bool = True,
    ) -> Value:
        """The law's normalized action ``clip(tau / max_torque, -1, 1)`` (3,) for this step's observation, with the
        structured step's multipliers if given (``baselines.base.Controller.structured``); ``advance``: write the
        integral's and the observer's new state (once per step)."""
        g, obs = step.g, step.obs
        o = {name: obs[s.start : s.stop] for name, s in OBS_LAYOUT.items()}
        limit = step.read("max_torque")
        J0 = step.read("nominal_inertia").reshape(3, 3)
        if inertia_scale is not None:
            root = g.op("sqrt", inertia_scale)
            J0 = (root.reshape(3, 1) * root.reshape(1, 3)) * J0
        Omega = o["Omega"]
        if self.law == "pd_compensator":
            tau, rate_error, feedback = self._pd(o, J0, gain_scale)
        else:
            tau, rate_error, feedback = self._geometric(step, o, J0, gain_scale)
        J0_Omega = J0 @ Omega
        integral_bound, observer_bound = self.bounds(step)
        if integral_bound is not None:
            started = step.read("integral_started") > 0.5
            not_saturated = step.read("integral_prev_saturated") < 0.5
            s = step.read("integral")
            change = rate_error - step.read("integral_prev_rate_error")
            increment = self.ki * (J0 @ change + self.dt * step.read("integral_prev_feedback"))
            clipped = g.clip(s + increment, -integral_bound, integral_bound)
            s = g.where(started, g.where(not_saturated, clipped, s), s)
            tau = tau - s
            if advance:
                step.write("integral", s)
                step.write("integral_prev_rate_error", rate_error)
                step.write("integral_prev_feedback", feedback)
                step.write("integral_started", g.const([1.0]))
        if observer_bound is not None:
            prev = step.read("observer_prev_Omega")
            gyro = 0.5 * (hat(Omega) @ J0_Omega + hat(prev) @ (J0 @ prev))
            residual = J0 @ (Omega - prev) / self.dt + gyro - step.read("observer_prev_torque")
            if observer_scale is None:
                a: Any = float(-np.expm1(-self.observer_bandwidth * self.dt))
            else:
                a = 1.0 - g.op("exp", observer_scale[0:1] * (-self.observer_bandwidth * self.dt))
                observer_bound = observer_bound * observer_scale[1:4]
            estimate = step.read("observer")
            d = g.clip(estimate + a * (residual - estimate), -observer_bound, observer_bound)
            d = g.where(step.read("observer_started") > 0.5, d, 0.0)
            tau = tau - d
            if advance:
                step.write("observer", d)
                step.write("observer_prev_Omega", Omega)
                step.write("observer_prev_torque", g.clip(tau / limit, -1.0, 1.0) * limit)
                step.write("observer_started", g.const([1.0]))
        if integral_bound is not None and advance:
            over = g.op("abs", tau) - limit
            worst = g.op("max", g.op("max", over[0:1], over[1:2]), over[2:3])
            step.write("integral_prev_saturated", g.where(worst > 0.0, 1.0, 0.0).reshape(1))
        return g.clip(tau / limit, -1.0, 1.0)

    def _pd(self, o: dict[str, Value], J0: Value, gain_scale: Value | None) -> tuple[Value, Value, Value]:
        """The PD compensator's torque (eq 56), its rate error and its feedback torque
        (``baselines.pd_compensator.PDCompensator._control``)."""
        eta, xi = self.gains
        zeta_e, Omega = o["zeta"] - o["zeta_d"], o["Omega"]
        Omega_e = Omega - o["Omega_d"]
        Kp = (eta**2) * (J0 @ right_jacobian(o["zeta_d"]))
        Kd = (2.0 * xi * eta) * J0 - hat(o["Omega_d"]) @ J0
        if gain_scale is not None:
            Kp = gain_scale[0:3].reshape(3, 1) * Kp
            Kd = gain_scale[3:6].reshape(3, 1) * Kd
        feedback = Kp @ zeta_e + Kd @ Omega_e
        tau = J0 @ o["Omega_d_dot"] + hat(Omega) @ (J0 @ Omega) - feedback
        return tau, Omega_e, feedback

    def _geometric(
        self, step: _Step, o: dict[str, Value], J0: Value, gain_scale: Value | None
    ) -> tuple[Value, Value, Value]:
        """Lee's geometric controller's torque, its rate error and its feedback torque
        (``baselines.geometric.GeometricLee.torque``)."""
        from baselines.geometric import LEE_INERTIA

        g = step.g
        k_R, k_Omega = (g.const(k) for k in self.gains)
        if self.scale_with_inertia:  # by the nominal inertia's trace, as the controller is built
            J = step.read("nominal_inertia")
            factor = (J[0:1] + J[4:5] + J[8:9]) * (1.0 / float(np.trace(LEE_INERTIA)))
            k_R, k_Omega = k_R * factor, k_Omega * factor
        if gain_scale is not None:
            k_R, k_Omega = k_R * gain_scale[0:3], k_Omega * gain_scale[3:6]
        R, R_d, Omega = exponential(o["zeta"]), exponential(o["zeta_d"]), o["Omega"]
        R_e = transpose(R) @ R_d  # R^T R_d
        e_R = 0.5 * vee(transpose(R_e) - R_e)
        Omega_d_body = R_e @ o["Omega_d"]
        e_W = Omega - Omega_d_body
        feedback = k_R * e_R + k_Omega * e_W
        ff = hat(Omega) @ Omega_d_body - R_e @ o["Omega_d_dot"]
        tau = -(k_R * e_R) - k_Omega * e_W + hat(Omega) @ (J0 @ Omega) - J0 @ ff
        return tau, e_W, feedback

    def features(self, step: _Step) -> list[Value]:
        """``Controller.state_features``: the integral's and the observer's state over their bounds."""
        integral_bound, observer_bound = self.bounds(step)
        parts = []
        if integral_bound is not None:
            parts.append(step.read("integral") / integral_bound)
        if observer_bound is not None:
            parts.append(step.read("observer") / observer_bound)
        return parts


@dataclass(frozen=True)
class Network:
    """A deterministic actor: ``layers`` of ``(weight (out, in), bias (out,), activation)`` (``"tanh"``,
    ``"relu"`` or None), then ``squash`` (SAC's tanh) and the clip or rescale to the action box ``[low, high]``."""

    layers: tuple[tuple[np.ndarray, np.ndarray, str | None], ...]
    low: np.ndarray
    high: np.ndarray
    squash: bool = False

    def __call__(self, x: Value) -> Value:
        g = x.graph
        for weight, bias, activation in self.layers:
            x = x @ g.const(np.asarray(weight, np.float32).T) + g.const(bias)
            if activation == "tanh":
                x = g.op("tanh", x)
            elif activation == "relu":
                x = g.op("max", x, g.const(0.0))
        if self.squash:  # SAC: tanh, then from [-1, 1] to the box
            x = g.op("tanh", x)
            return g.const(self.low) + (x + 1.0) * g.const(0.5 * (self.high - self.low))
        return g.clip(x, g.const(self.low), g.const(self.high))


@dataclass(frozen=True)
class ResidualSpec:
    """A residual policy on its base (:class:`quad_env.residual.ResidualOptions`), with the network, the
    normalizer's statistics (``mean``, ``inv_std``, ``clip``; None: not normalized) over the actor's inputs."""

    options: Any
    network: Network
    mean: np.ndarray | None  # float64
    inv_std: np.ndarray | None
    clip: float

    def declare(self, layout: StateLayout) -> None:
        opts = self.options
        if opts.history:
            entry = 6 + 3 * opts.history_actions
            layout.add("history", entry * opts.history)
            layout.add("last_error", 6)
            layout.add("last_action", 3)


def build_step(obs_dim: int, base: BaseLaw, residual: ResidualSpec | None = None) -> tuple[Graph, StateLayout]:
    """The graph of one control step and its state's layout (module docstring)."""
    layout = StateLayout()
    layout.add("nominal_inertia", 9)
    layout.add("max_torque", 3)
    base.declare(layout)
    if residual is not None:
        residual.declare(layout)
    step = _Step(obs_dim, layout)
    limit = step.read("max_torque")
    if residual is None:
        action = base.action(step)
    else:
        action = _residual_action(step, base, residual)
    return step.finish(action * limit), layout


def _residual_action(step: _Step, base: BaseLaw, spec: ResidualSpec) -> Value:
    """``quad_env.wrappers.ResidualTransform``'s observation extension, then the network, then ``combine``."""
    g, opts, obs = step.g, spec.options, step.obs
    o = {name: obs[s.start : s.stop] for name, s in OBS_LAYOUT.items()}
    structured = opts.mode == "structured"
    parts = [obs]
    base_action = None
    if opts.include_base_action or not structured:  # (structured: a stateless base only, so no state advances)
        base_action = base.action(step, advance=not structured)
    if opts.include_base_action:
        parts.append(base_action)
    if opts.history:
        entry = 6 + 3 * opts.history_actions
        newest = [step.read("last_error")] + ([step.read("last_action")] if opts.history_actions else [])
        history = (
            g.concat([*newest, step.read("history")[0 : entry * (opts.history - 1)]])
            if opts.history > 1
            else g.concat(newest)
        )
        parts.append(history)
    if opts.include_base_state:
        parts += base.features(step)
    x = g.concat(parts)
    if spec.mean is not None:  # x - mean as in float64: the mean in two float32 parts (x - high is exact nearby)
        high = np.asarray(spec.mean, np.float32)
        low = np.asarray(np.asarray(spec.mean, np.float64) - high, np.float32)
        x = g.clip(((x - g.const(high)) - g.const(low)) * g.const(spec.inv_std), -spec.clip, spec.clip)
    r = g.clip(spec.network(x), -1.0, 1.0)
    if structured:
        layout = opts.structured_layout()

        def multipliers(name: str, span: float) -> Value | None:
            if name not in layout:
                return None
            sl = layout[name]
            return g.op("exp", r[sl.start : sl.stop] * math.log(span))

        action = base.action(
            step,
            multipliers("gain_scale", opts.gain_range),
            multipliers("inertia_scale", opts.inertia_range),
            multipliers("observer_scale", opts.observer_range),
        )
        if "torque" in layout:
            sl = layout["torque"]
            action = action + opts.torque_scale * r[sl.start : sl.stop]
    else:
        action = base_action + opts.scale * r
    action = g.clip(action, -1.0, 1.0)
    if opts.history:
        step.write("history", history)
        step.write("last_error", g.concat([o["zeta"] - o["zeta_d"], o["Omega"] - o["Omega_d"]]))
        step.write("last_action", action)
    return action
