"""The seed paper's controller: PD with linearization on a moving operating point plus a dynamics compensator.

Sec. IV of the paper, in the notation of ``quad_env.core.OBS_LAYOUT`` (all quantities come in the observation):

* inverse kinematics (eq 41): ``Omega_d = Jr(zeta_d) dzeta_d/dt`` and its exact derivative ``dOmega_d/dt`` are
  computed by the environment (``quad_env.references.desired_body_rates``) and read from the observation;
* gain scheduling along the reference (eqs 45-55), re-evaluated at every control step:
  ``F = Jr^-1(zeta_d)`` (eq 48), ``G = -J0^-1 hat(Omega_d) J0`` (eq 49), ``H = J0^-1`` (eq 50),
  ``Kp = eta^2 J0 F^-1`` (eq 54), ``Kd = 2 xi eta J0 + J0 G`` (eq 55), with ``xi = 1``, ``eta = 8 rad/s`` (Sec. V);
* control law (eq 56 with the feedforward of eq 57)::

      tau = J0 dOmega_d/dt + hat(Omega) J0 Omega - Kp zeta_e - Kd Omega_e,
      zeta_e = zeta - zeta_d,  Omega_e = Omega - Omega_d.

Readings of ambiguous or misprinted text (each one a choice this module makes):

1. Feedforward acceleration. Eqs 42 and 56 print ``J0 dOmega_b/dt`` (the *measured* body acceleration, which a
   controller cannot use without differentiating its own output). Eq 57, which substitutes eq 56 into the plant,
   shows ``J0 dOmega_d/dt``, and only that gives the error dynamics of eq 58, ``J0 dOmega_e/dt = -Kp zeta_e -
   Kd Omega_e``. We use ``dOmega_d/dt``, the exact derivative of eq 41 supplied by the environment.
2. Gyroscopic term. Eqs 42, 56 and 57 write ``hat(Omega_b) J0 Omega_b`` with the *measured* rate ``Omega_b``; that
   is what cancels the plant's ``Omega x J Omega`` when ``J = J0`` (eq 57). We use the measured ``Omega``, not
   ``Omega_d``.
3. The eq 14 parenthesis. Eqs 14 and 15 print ``I + hat/2 + (1 - alpha hat^2/|zeta|^2)``; the correct inverse
   right Jacobian has ``(1 - alpha) hat^2 / |zeta|^2`` (``alpha = (t/2) cot(t/2)``), as eq 48 prints it. ``F`` is
   ``quad_env.so3.right_jacobian_inv(zeta_d)``, which implements the correct form.
4. ``J`` in eq 52 means ``J0`` (the design model; eqs 49-50 and the text below them use ``J0``). The controller's
   ``J0`` is ``self.J``, the inertia the env tells controllers (``nominal_factor * J0``, so 0.8 J0 in Sim 4, eq 71),
   never the plant's.
5. Sign of the feedback. Eq 45 writes ``u = K x`` but eq 51 has ``A - B K``: the applied input is ``-K x``, which is
   the ``-Kp zeta_e - Kd Omega_e`` of eq 56.
6. Frozen-time model. The paper's ``A`` (eq 46) keeps only ``F`` in the kinematics row and ``G`` in the dynamics row
   (it drops the derivative of ``Jr^-1`` with respect to ``zeta`` and the ``hat(J0 Omega_d)`` part of the
   gyroscopic Jacobian). :func:`linearized_closed_loop` returns exactly the paper's ``A - B K``, whose six
   eigenvalues are ``-eta`` (``xi = 1``: two Jordan blocks per axis) by construction; it is the design model, not
   the exact linearization of the nonlinear closed loop. (With ``J = J0`` the compensator cancels the gyroscopic
   term exactly, so the nonlinear loop is eq 58, ``J0 dOmega_e/dt = -Kp zeta_e - Kd Omega_e``, with the ``J0 G``
   part of ``Kd`` still in it.)
7. Signed errors. Eq 43 defines the PD error as an absolute value, ``|delta - delta_d|``; a PD needs the signed
   error, and eqs 56-58 use ``zeta_e = zeta - zeta_d`` and ``Omega_e = Omega - Omega_d`` as vectors. ``Omega_e``
   compares the desired body rate with the measured one directly (no transport of ``Omega_d`` into the current body
   frame, unlike ``R^T R_d Omega_d`` in Lee et al.'s controller); the two differ by a term of first order in the
   attitude error times ``|Omega_d|``.
8. Branch of ``zeta``. ``zeta_e = zeta - zeta_d`` is only meaningful on the branch of ``zeta`` nearest ``zeta_d``;
   the observation already provides that branch (``so3.log(R, near=zeta_d)``).

``use_true_inertia=True`` replaces ``J0`` by the plant's true ``J`` read from the privileged observation
(``quad_env.core.PRIVILEGED_LAYOUT``): the "privileged" reference point, an upper bound on what exact inertia
knowledge buys this control law. It ignores ``dJ/dt`` (the law has no such term).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from baselines import integral
from baselines.base import Controller, nominal_parameters, scaled_inertia, split_obs
from quad_env.core import DEFAULT_MAX_TORQUE, PRIVILEGED_LAYOUT
from quad_env.inertia import symmetric_matrix
from quad_env.schema import positive
from quad_env.so3 import hat, right_jacobian, right_jacobian_inv

__all__ = ["PDCompensator", "gains", "linearized_closed_loop", "inertia_from_obs"]


def inertia_from_obs(obs: np.ndarray) -> np.ndarray:
    """The true inertia ``(N, 3, 3)`` kg m^2 from privileged observations; a ValueError naming the option that
    needs them (``use_true_inertia``) if ``obs`` has none."""
    need = PRIVILEGED_LAYOUT["J"].stop
    if np.shape(obs)[1] < need:
        raise ValueError(
            f"use_true_inertia=True needs privileged observations (dim >= {need}), got dim {np.shape(obs)[1]}"
        )
    return symmetric_matrix(np.asarray(obs, dtype=np.float64)[:, PRIVILEGED_LAYOUT["J"]])


def gains(
    zeta_d: np.ndarray, Omega_d: np.ndarray, J0: np.ndarray, eta: float = 8.0, xi: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """Scheduled gains ``(Kp, Kd)`` (eqs 48, 49, 54, 55), each ``(..., 3, 3)``.

    ``zeta_d`` ``(..., 3)`` rad, ``Omega_d`` ``(..., 3)`` rad/s, ``J0`` ``(3, 3)`` or ``(..., 3, 3)`` kg m^2.
    ``Kp = eta^2 J0 F^-1`` with ``F^-1 = Jr(zeta_d)`` (exact inverse of eq 48's ``F = Jr^-1(zeta_d)``), and
    ``Kd = 2 xi eta J0 + J0 G = 2 xi eta J0 - hat(Omega_d) J0`` (``J0 G = -hat(Omega_d) J0``, eq 49).
    """
    J0 = np.asarray(J0, dtype=np.float64)
    F_inv = right_jacobian(zeta_d)  # = inv(right_jacobian_inv(zeta_d)) = inv(F)
    Kp = eta**2 * (J0 @ F_inv)
    Kd = 2.0 * xi * eta * J0 - hat(Omega_d) @ J0
    return Kp, Kd


def linearized_closed_loop(
    zeta_d: np.ndarray, Omega_d: np.ndarray, J0: np.ndarray, eta: float = 8.0, xi: float = 1.0
) -> np.ndarray:
    """The frozen-time closed loop ``A - B K`` (eqs 45-51) at one operating point, ``(6, 6)``.

    State ``x = [zeta_e, Omega_e]``; ``A = [[0, F], [0, G]]`` (eq 46), ``B = [[0], [H]]`` (eq 47), ``K = [Kp, Kd]``
    (eq 44) with F, G, H from eqs 48-50 and the gains of eqs 54-55. By construction it equals
    ``[[0, F], [-eta^2 F^-1, -2 xi eta I]]``, similar to ``[[0, I], [-eta^2 I, -2 xi eta I]]``: every eigenvalue
    solves ``s^2 + 2 xi eta s + eta^2 = 0`` (eq 53), i.e. ``-eta`` six times for ``xi = 1``.
    """
    zeta_d = np.asarray(zeta_d, dtype=np.float64).reshape(3)
    Omega_d = np.asarray(Omega_d, dtype=np.float64).reshape(3)
    J0 = np.asarray(J0, dtype=np.float64)
    J0_inv = np.linalg.inv(J0)
    F = right_jacobian_inv(zeta_d)  # eq 48
    G = -J0_inv @ hat(Omega_d) @ J0  # eq 49
    H = J0_inv  # eq 50
    Kp, Kd = gains(zeta_d, Omega_d, J0, eta, xi)
    Z = np.zeros((3, 3))
    A = np.block([[Z, F], [Z, G]])
    B = np.vstack([Z, H])
    K = np.hstack([Kp, Kd])
    return A - B @ K


class PDCompensator(Controller):
    """The paper's controller (Sec. IV, eq 56): gain-scheduled PD plus dynamics compensator. Stateless unless an
    option below keeps state.

    ``eta`` (rad/s) and ``xi`` are the natural frequency and damping of the designed error dynamics (eq 53; the
    paper's Sec. V: 8 rad/s and 1). ``use_true_inertia`` reads the plant's ``J`` from the privileged observation
    instead of the nominal ``self.J`` (requires ``privileged=True`` observations; raises ``ValueError`` otherwise).
    See the module docstring for the readings of the printed equations.

    Options, all off by default (:mod:`baselines.integral`, :mod:`baselines.filters`):

    * ``ki`` (1/s, in [0, 1 / dt], default 0): integral action on eq 58, ``tau -= s`` with
      ``s ~ ki J0 Omega_e + ki integral(Kp zeta_e + Kd Omega_e) dt`` (bumpless start), which adds a closed-loop
      pole at ``-ki`` to the two of eq 53; ``integral_bound`` (N m per axis, default ``max_torque / 20``) clamps it,
      and it is frozen on steps whose command saturated;
    * ``observer_bandwidth`` (rad/s, in [0, 1000], default 0): disturbance observer, ``tau -= d_hat``;
      ``observer_bound`` (N m per axis, default ``max_torque / 20``) bounds the estimate;
    * ``attitude_filter`` (None or a mapping): the base class's complementary filter.

    Structured steps (:meth:`baselines.base.Controller.structured`, ``supports_structured = True``): per env and
    axis, ``Kp -> diag(gain_scale[:, :3]) Kp``, ``Kd -> diag(gain_scale[:, 3:]) Kd`` (after the scheduling of
    eqs 54-55, which is evaluated with the scaled inertia), and ``J0 -> S J0 S``, ``S = diag(sqrt(inertia_scale))``,
    in every term of the law: the gains, the feedforward ``J0 dOmega_d/dt``, the gyroscopic ``Omega x J0 Omega``,
    and the options' models (the integral action's ``ki J0 Omega_e`` and the observer's momentum balance), so a
    scaled ``J0`` is a different design model throughout. With ``use_true_inertia`` it scales the privileged ``J``.
    The attitude filter keeps the nominal ``self.J`` (it runs before the law, on the sensors). The gain multipliers
    act on the feedback ``Kp zeta_e + Kd Omega_e`` only: at zero tracking error they change nothing.

    Per-env nominal parameters (``per_env_nominal = True``; :class:`baselines.base.Controller`): ``nominal_inertia``
    ``(N, 3, 3)`` and ``max_torque`` ``(N, 3)`` are used row by row in the law and its options (the default bounds
    ``max_torque / 20`` per row), the same torques as one controller per row.
    """

    supports_structured = True
    per_env_nominal = True

    def __init__(
        self,
        nominal_inertia: np.ndarray,
        max_torque: float | np.ndarray = DEFAULT_MAX_TORQUE,
        dt: float = 0.01,
        eta: float = 8.0,
        xi: float = 1.0,
        use_true_inertia: bool = False,
        ki: float = 0.0,
        integral_bound: float | np.ndarray | None = None,
        observer_bandwidth: float = 0.0,
        observer_bound: float | np.ndarray | None = None,
        attitude_filter: Mapping[str, Any] | None = None,
    ):
        super().__init__(nominal_inertia, max_torque=max_torque, dt=dt, attitude_filter=attitude_filter)
        self.eta, self.xi = positive("eta", eta, "rad/s"), positive("xi", xi)
        self.use_true_inertia = bool(use_true_inertia)
        integral.attach(self, ki, integral_bound, observer_bandwidth, observer_bound)

    @classmethod
    def from_env(cls, env: Any, **kwargs: Any) -> PDCompensator:
        """As :meth:`Controller.from_env`; with ``use_true_inertia=True`` the env must have privileged obs."""
        if kwargs.get("use_true_inertia", False) and not nominal_parameters(env)["privileged"]:
            raise ValueError("use_true_inertia=True needs an env made with privileged=True")
        return super().from_env(env, **kwargs)  # type: ignore[return-value]

    def torque(self, obs: np.ndarray) -> np.ndarray:
        """Body torque ``(N, 3)`` N m; with ``ki`` or ``observer_bandwidth`` it advances their state by one control
        step (call once per step)."""
        return self._control(np.asarray(obs, dtype=np.float64), self.eta)

    def _control(self, obs: np.ndarray, eta: float | np.ndarray) -> np.ndarray:
        """The control law at natural frequency ``eta`` (rad/s; a scalar or ``(N, 1, 1)``, one per env)."""
        if self.use_true_inertia:
            J0 = inertia_from_obs(obs)  # (N, 3, 3)
        else:
            J0 = np.broadcast_to(self.J, (obs.shape[0], 3, 3))
        multipliers = self._multipliers  # structured step: (gain_scale (N, 6), inertia_scale (N, 3))
        if multipliers is not None:
            J0 = scaled_inertia(J0, multipliers[1])  # S J0 S, everywhere below (gains, model terms, options)
        o = split_obs(obs)
        zeta_e = o["zeta"] - o["zeta_d"]  # obs zeta is the branch nearest zeta_d
        Omega = o["Omega"]
        Omega_e = Omega - o["Omega_d"]
        Kp, Kd = gains(o["zeta_d"], o["Omega_d"], J0, eta, self.xi)
        if multipliers is not None:  # diag(g_p) Kp, diag(g_d) Kd: row i scales axis i's feedback torque
            Kp = multipliers[0][:, :3, None] * Kp
            Kd = multipliers[0][:, 3:, None] * Kd
        J0_Omega = np.einsum("nij,nj->ni", J0, Omega)
        tau = (
            np.einsum("nij,nj->ni", J0, o["Omega_d_dot"])  # feedforward J0 dOmega_d/dt (eq 57)
            + np.cross(Omega, J0_Omega)  # hat(Omega) J0 Omega (eq 42)
            - np.einsum("nij,nj->ni", Kp, zeta_e)
            - np.einsum("nij,nj->ni", Kd, Omega_e)
        )

        def feedback() -> np.ndarray:  # Kp zeta_e + Kd Omega_e (eq 58)
            return np.einsum("nij,nj->ni", Kp, zeta_e) + np.einsum("nij,nj->ni", Kd, Omega_e)

        return integral.apply(self, tau, J0, Omega_e, feedback, Omega)
