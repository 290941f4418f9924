"""The in-episode events, declared once: what each is, which task field sets its time, whether a task has it, and
where a reset leaves its time in the simulator's state.

Everything that lists events reads :data:`EVENTS`: the reset's ``info`` keys and ``TrackingCore.event_times``
(``"<name>_time"``), the transient windows of ``quad_env.evaluation``, a task's ``event_windows`` (which the
benchmark's suite checks against its episode length), the training critic's event flags (``train.envs``) and
the table in ``docs/architecture.md`` (a test compares them).

An event's time is drawn per episode at the reset (s; inf: not in this episode) and stays what it was drawn
within the episode.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from quad_env.sim.layout import DISTURBANCE, LIQUID

__all__ = ["Event", "EVENTS", "EVENT_KEYS"]


@dataclass(frozen=True)
class Event:
    """One kind of in-episode event.

    ``name``: ``info`` and ``event_times`` carry its time as ``<name>_time``; ``what``: one line for the docs;
    ``window``: the task field (dotted) of the range its time is drawn from; ``on(task)``: whether a
    ``quad_env.tasks.Task`` has it; ``time(core)``: its time per env ``(N,)`` (s, inf: none) read from a
    ``quad_env.core.TrackingCore``'s state right after a reset."""

    name: str
    what: str
    window: str
    on: Callable[[Any], bool]
    time: Callable[[Any], np.ndarray]

    @property
    def key(self) -> str:
        """Its key in the reset's ``info`` and in ``TrackingCore.event_times``."""
        return f"{self.name}_time"


EVENTS: tuple[Event, ...] = (
    Event(
        "gust",
        "a step of the external torque (`tasks.Disturbance.gust_magnitude`)",
        "disturbance.gust_time",
        lambda task: task.disturbance.gust_magnitude[1] > 0,
        lambda core: core.disturbance[:, DISTURBANCE.gust_start.start],
    ),
    Event(
        "rotor_fault",
        "a rotor loses part of its efficiency (`tasks.ActuatorModel.fault_loss`)",
        "actuator.fault_time",
        lambda task: task.actuator.faults,
        lambda core: core.fault_time,
    ),
    Event(
        "payload",
        "the box payload is picked up or dropped (`tasks.PayloadDist.change`)",
        "payload.change_time",
        lambda task: task.payload.change != "none",
        lambda core: core.payload_time,
    ),
    Event(
        "slosh",
        "a liquid payload starts to slosh (`tasks.PayloadDist.slosh_start`; 0: from the start)",
        "payload.slosh_start",
        lambda task: task.payload.slosh_start[1] > 0,
        lambda core: np.where(core.has_liquid, core.liquid[:, LIQUID.start], np.inf),
    ),
)
"""Every in-episode event, in the order of their ``info`` keys."""

EVENT_KEYS: tuple[str, ...] = tuple(e.key for e in EVENTS)
"""``("gust_time", "rotor_fault_time", "payload_time", "slosh_time")``."""
