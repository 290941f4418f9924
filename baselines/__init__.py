"""Classical controllers for the quad_env tasks, all implementing :class:`baselines.base.Controller`.

* :class:`PDCompensator`: the seed paper's controller (Sec. IV, eq 56), the reference policy;
* :class:`EulerPD`: roll-pitch-yaw PD, the paper's Sim 2 comparison (singular at 90 deg pitch);
* :class:`GeometricLee`: Lee, Leok & McClamroch (2010) geometric attitude tracking;
* :class:`AdaptiveGeometric`: geometric tracking with on-line estimation of the inertia (unknown payloads);
* :class:`INDI`: incremental nonlinear dynamic inversion (Smeur, Chu & de Croon 2016) with an attitude loop on SO(3);
* :class:`MPC`: linear MPC on the paper's moving operating point, offset-free, the torque limit a constraint (OSQP);
* :class:`ZeroTorque`: the trivial entrant.

``python -m baselines.reproduce`` reruns the paper's Sims 1-4 and writes figures and a report;
``python -m baselines.tune`` tunes gains against the leaderboard's objective on tuning seeds.
"""

from baselines.adaptive import AdaptiveGeometric
from baselines.base import Controller, split_obs
from baselines.euler_pd import EulerPD
from baselines.geometric import GeometricLee
from baselines.indi import INDI
from baselines.mpc import MPC
from baselines.pd_compensator import PDCompensator, linearized_closed_loop
from baselines.trivial import ZeroTorque

__all__ = [
    "Controller",
    "split_obs",
    "PDCompensator",
    "linearized_closed_loop",
    "EulerPD",
    "GeometricLee",
    "AdaptiveGeometric",
    "INDI",
    "MPC",
    "ZeroTorque",
]
