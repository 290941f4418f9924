r"""Inertia-adaptive attitude tracking on SO(3): Slotine-Li control with geometric errors and composite adaptation.

A controller built for the inertia the env does not tell: it starts from the nominal inertia ``J0 = self.J`` (the
env's ``nominal_inertia``) and estimates the plant's full symmetric inertia ``J``, six parameters
``theta = (Jxx, Jyy, Jzz, Jxy, Jxz, Jyz)`` (kg m^2), one row of estimates per env. Why: a payload (eqs 24-30) and
the modelling error of eq 71 make the PD compensator's feedforward ``J0 dOmega_d/dt + Omega x J0 Omega`` wrong by
``(J - J0)(...)``, which its fixed feedback turns into a persistent tracking error, and lower its bandwidth to
``eta sqrt(J0 / J)``; an estimate of ``J`` removes both.

References
----------
* J.-J. E. Slotine and W. Li, "On the adaptive control of robot manipulators", Int. J. Robotics Research, 1987:
  the reference velocity, sliding variable and regressor structure ``tau = Y theta_hat - K s``,
  ``d theta_hat/dt = -Gamma Y^T s``.
* J.-J. E. Slotine and M. D. Di Benedetto, "Hamiltonian adaptive control of spacecraft", IEEE TAC, 1990, and
  O. Egeland and J.-M. Godhavn, "Passivity-based adaptive attitude control of a rigid spacecraft", IEEE TAC, 1994:
  the same for the rigid body, where the skew-symmetric form of the gyroscopic term makes the proof work.
* J.-J. E. Slotine and W. Li, "Composite adaptive control of robot manipulators", Automatica, 1989: adding a
  prediction-error (identification) term to the adaptation law.
* T. Lee, "Robust adaptive attitude tracking on SO(3) with an application to a quadrotor UAV", IEEE TCST, 2013
  (and Lee, Leok & McClamroch, CDC 2010): the attitude and rate errors ``e_R``, ``e_W`` on SO(3), the composite
  error ``e_W + c e_R`` and ``d e_R/dt = E(R_e) e_W``.

Control law (frames: ``R`` body -> inertial; all vectors in the body frame)
---------------------------------------------------------------------------
From the observation (:func:`baselines.base.split_obs`): ``R = exp(zeta)``, ``R_d = exp(zeta_d)``, ``Omega``,
``Omega_d``, ``dOmega_d/dt``::

    R_e   = R_d^T R                                       attitude error (body frame)
    e_R   = 1/2 vee(R_e - R_e^T)                          = sin(phi) axis for an error rotation phi
    e_W   = Omega - R_e^T Omega_d                         rate error
    E     = 1/2 (tr(R_e) I - R_e^T)                       d e_R/dt = E e_W
    Omega_r = R_e^T Omega_d - c e_R                       reference velocity
    s     = Omega - Omega_r = e_W + c e_R                 sliding variable (Lee's composite error)
    alpha_r = dOmega_r/dt = R_e^T dOmega_d/dt - Omega x R_e^T Omega_d - c E e_W     (exact, from the obs)
    tau   = Y(alpha_r, Omega_r, Omega) theta_hat - k_s J0 s
    Y(a, w, b) theta = J a + hat(w) J b                   (:func:`regressor`; here J alpha_r + Omega_r x J Omega)

The gyroscopic term is written ``Omega_r x J Omega`` (not ``Omega x J Omega_r``): with the plant
``J dOmega/dt = tau - Omega x J Omega`` this gives ``J ds/dt = Y theta_tilde - k_s J0 s + (J Omega) x s``
(``theta_tilde = theta_hat - theta``), whose last term is orthogonal to ``s``, so for constant ``J``
``V = 1/2 s^T J s + 1/2 theta_tilde^T Gamma^-1 theta_tilde`` decreases, ``dV/dt = -k_s s^T J0 s <= 0``, under the
Slotine-Li law; ``s -> 0`` then gives ``e_R -> 0`` (``d e_R/dt = E (s - c e_R)``, ``E`` positive definite below
90 deg, where the env terminates). With exact parameters and ``s = 0`` the torque is the feedforward
``J R_e^T dOmega_d/dt + ...`` of Lee et al.; linearized, the error dynamics have poles ``-c`` and ``-k_s``.

Adaptation law, integrated once per control step ``dt`` (explicit Euler) and projected::

    theta_hat <- Pi( theta_hat - dt M [ gamma rho Y^T s  +  kappa W^T (W theta_hat - y) / (w0^2 + |W|^2) ] )
    M   = diag(1, 1, 1, 1/2, 1/2, 1/2)                 (Gamma = gamma M; see the projection)
    rho = 1 / (1 + |s|^2 / s0^2)                       (gate of the tracking term)
    W theta = J (Omega_k - Omega_{k-m}) + sum_j 1/2 (Omega_j x J Omega_j + Omega_{j+1} x J Omega_{j+1}) dt
    y       = sum_j tau_j dt                           (j = k-m .. k-1, window T = m dt)

* The first term is Slotine-Li's ``-Gamma Y^T s``, gated by ``rho``: while ``|s|`` is large (the initial
  transient, torque saturation, an actuator that cannot deliver the command) the tracking error says little about
  the inertia, and integrating it would wind the estimate up. The gate gives up the strict decrease of ``V`` while
  ``|s|`` is large; boundedness still follows from the projection.
* The second term is the composite (prediction-error) term: a normalized gradient of the momentum balance
  ``d(J Omega)/dt = tau - Omega x J Omega`` over a sliding window of ``T = window`` seconds (trapezoidal in the
  gyroscopic term), with the torques this controller applied (its output clipped to ``max_torque`` and rounded to
  float32 as the env does). Each step moves ``theta_hat`` at most ``kappa dt`` of the way to the window's
  least-squares solution, so it cannot overshoot. Integrating over the window instead of differentiating rates
  keeps rate noise from being divided by ``dt`` and from biasing the estimate towards zero inertia.
* ``Pi`` clips the eigenvalues of ``J(theta_hat)`` to ``[b_lo lambda_min(J0), b_hi lambda_max(J0)]``
  (``eig_bounds``): the estimate stays symmetric positive definite and physical (the heaviest payload of the tasks
  on a 1.3 J0 plant stays below 4 lambda_max(J0)). Eigenvalue clipping is the nearest point in the Frobenius norm,
  the ``Gamma^-1`` metric for ``Gamma = gamma M``; the set is convex, so when the true ``J`` lies in it the
  projection never increases ``|theta_tilde|_{Gamma^-1}``.

Parameters (defaults tuned on tuning seeds, none of the leaderboard's held-out seeds)
--------------------------------------------------------------------------------------
==============  ==================  =========  =================================================================
argument        default             unit       meaning
==============  ==================  =========  =================================================================
``c``           8                   1/s        sliding variable ``s = e_W + c e_R``: error pole ``-c``
``k_s``         8                   1/s        feedback ``-k_s J0 s``: pole ``-k_s``
``gamma``       1                   kg m^2 s^2 tracking adaptation gain, ``Gamma = gamma M``
``kappa``       50                  1/s        identification rate (``kappa dt <= 1`` keeps it monotone)
``window``      0.5                 s          momentum window ``T`` of the identification term
``w0``          0.2                 rad/s      normalization floor of ``|W|`` (below it adaptation slows down)
``s0``          0.3                 rad/s      gate of the tracking term (``0`` disables the gate)
``eig_bounds``  (0.5, 4.0)          -          eigenvalue box of ``J_hat`` relative to ``J0``'s extreme eigenvalues
==============  ==================  =========  =================================================================

``attitude_filter`` (default None, off): the base class's complementary filter (:mod:`baselines.filters`); the
control law and the estimator then read its estimates of ``R`` and ``Omega``.

``c = k_s = 8`` puts the linearized error poles at ``-8, -8``, the same as the paper's controller with ``eta = 8``,
``xi = 1`` (``baselines.pd_compensator``), so what the defaults add to it is the adaptation, not bandwidth; the
leaderboard's ``adaptive_tuned`` entrant is where bandwidth is tuned. ``max_torque`` (N m) and ``dt`` (s, the
control step) come from the env (``from_env``).

Limitations
-----------
* Time-varying inertia (the liquid, ``quad_env.inertia.LiquidPayload``): the estimator assumes a constant ``J``
  over its window and neither the control law nor the regressor has the ``Jdot Omega`` term. It follows the slow
  drift of the liquid's CoG with a lag of about the window; the fast slosh part of ``J(t)`` is not tracked.
* The identification term assumes that the torque this controller commands (clipped to ``max_torque``) is the
  torque applied. Rotor-speed limits and lag (``ActuatorModel``), latency and disturbance torques break that and
  bias the estimate, which then stays inside the projection box but is not meaningful; the gate keeps the tracking
  term from winding up.
* ``torque()`` advances the estimator by one control step: call it once per step, on the observation the env
  returned, with the action actually sent to the env (``__call__``/``predict`` do exactly that).

Measurements (convergence of the estimate, IAE against the PD compensator, the gate's effect, the limitations
above in numbers): ``docs/results/adaptive.md``; scores on the benchmark suite: ``docs/results/leaderboard-v1.md``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from baselines.base import Controller, split_obs
from quad_env.core import DEFAULT_MAX_TORQUE
from quad_env.inertia import symmetric_entries, symmetric_matrix
from quad_env.schema import non_negative, positive
from quad_env.so3 import exp, hat, vee

__all__ = ["AdaptiveGeometric", "regressor", "theta_from_inertia", "inertia_from_theta", "project_inertia"]

_METRIC = np.array([1.0, 1.0, 1.0, 0.5, 0.5, 0.5])  # M: |J|_F^2 = theta^T M^-1 theta


def theta_from_inertia(J: np.ndarray) -> np.ndarray:
    """The parameters ``(Jxx, Jyy, Jzz, Jxy, Jxz, Jyz)`` (kg m^2) of a symmetric ``J``. ``(..., 3, 3) -> (..., 6)``."""
    return symmetric_entries(J)


def inertia_from_theta(theta: np.ndarray) -> np.ndarray:
    """The symmetric inertia matrix (kg m^2) of parameters ``theta``. ``(..., 6) -> (..., 3, 3)``."""
    return symmetric_matrix(theta)


def _linear(a: np.ndarray) -> np.ndarray:
    """``L(a)`` ``(..., 3, 6)`` with ``L(a) @ theta == J(theta) @ a`` for every symmetric ``J``."""
    a1, a2, a3 = a[..., 0], a[..., 1], a[..., 2]
    z = np.zeros_like(a1)
    rows = ((a1, z, z, a2, a3, z), (z, a2, z, a1, z, a3), (z, z, a3, z, a1, a2))
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def regressor(a: np.ndarray, w: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Slotine-Li regressor ``Y`` ``(..., 3, 6)`` with ``Y @ theta == J a + hat(w) J b`` for every symmetric ``J``.

    ``a``, ``w``, ``b`` ``(..., 3)``, broadcast; ``theta = theta_from_inertia(J)``. The control law uses
    ``Y(alpha_r, Omega_r, Omega)`` (``J alpha_r + Omega_r x J Omega``), the identification ``Y(0, Omega, Omega)``.
    """
    a, w, b = np.broadcast_arrays(*(np.asarray(v, dtype=np.float64) for v in (a, w, b)))
    return _linear(a) + hat(w) @ _linear(b)


def project_inertia(J: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Nearest symmetric matrix (Frobenius norm) to ``J`` ``(..., 3, 3)`` with all eigenvalues in ``[lo, hi]``."""
    J = 0.5 * (J + np.swapaxes(J, -1, -2))
    lam, V = np.linalg.eigh(J)
    return (V * np.clip(lam, lo, hi)[..., None, :]) @ np.swapaxes(V, -1, -2)


class AdaptiveGeometric(Controller):
    """Inertia-adaptive tracking on SO(3) (Slotine-Li with composite adaptation; see the module docstring).

    State, one row per env (re-initialized by :meth:`reset_envs`): the estimate ``theta_hat`` ``(N, 6)`` kg m^2,
    starting at the nominal inertia, and the identification window (rates, accumulated torque and gyroscopic
    regressor of the last ``window`` seconds). Gains and their units: module docstring.
    """

    def __init__(
        self,
        nominal_inertia: np.ndarray,
        max_torque: float | np.ndarray = DEFAULT_MAX_TORQUE,
        dt: float = 0.01,
        c: float = 8.0,
        k_s: float = 8.0,
        gamma: float = 1.0,
        kappa: float = 50.0,
        window: float = 0.5,
        w0: float = 0.2,
        s0: float = 0.3,
        eig_bounds: tuple[float, float] = (0.5, 4.0),
        attitude_filter: Mapping[str, Any] | None = None,
    ):
        super().__init__(nominal_inertia, max_torque=max_torque, dt=dt, attitude_filter=attitude_filter)
        for name, value in (("c", c), ("k_s", k_s), ("w0", w0)):
            positive(name, value)
        for name, value in (("gamma", gamma), ("kappa", kappa), ("s0", s0)):
            non_negative(name, value)
        if kappa * self.dt > 1.0:
            raise ValueError(f"kappa * dt must be <= 1 (a monotone identification step), got {kappa} * {self.dt}")
        steps = round(float(window) / self.dt) if np.isfinite(window) else 0
        if steps < 1:
            raise ValueError(f"window must be at least one control step ({self.dt} s), got {window}")
        lo, hi = (float(b) for b in eig_bounds)
        if not 0 < lo < 1 < hi:
            raise ValueError(f"eig_bounds must satisfy 0 < low < 1 < high, got {eig_bounds}")
        if not np.allclose(self.J, self.J.T) or np.linalg.eigvalsh(self.J)[0] <= 0:
            raise ValueError("nominal_inertia must be symmetric positive definite")
        self.c, self.k_s, self.gamma, self.kappa = float(c), float(k_s), float(gamma), float(kappa)
        self.w0, self.s0 = float(w0), float(s0)
        self.window_steps = steps
        eig = np.linalg.eigvalsh(self.J)
        self.eig_lo, self.eig_hi = lo * eig[0], hi * eig[-1]  # kg m^2
        self.theta0 = theta_from_inertia(self.J)  # kg m^2
        self.reset(0)

    # -- state ---------------------------------------------------------------------------------------------------

    def reset(self, num_envs: int) -> None:
        n, m = int(num_envs), self.window_steps
        self.theta_hat = np.broadcast_to(self.theta0, (n, 6)).copy()  # kg m^2
        self._started = np.zeros(n, dtype=bool)  # has seen its episode's first observation
        self._prev_Omega = np.zeros((n, 3))  # rad/s
        self._prev_tau = np.zeros((n, 3))  # N m, applied over the last step
        self._P = np.zeros((n, 3))  # N m s, accumulated torque impulse
        self._G = np.zeros((n, 3, 6))  # rad^2/s, accumulated gyroscopic regressor
        self._hist_Omega = np.zeros((n, m, 3))  # ring buffers of the last m steps
        self._hist_P = np.zeros((n, m, 3))
        self._hist_G = np.zeros((n, m, 3, 6))
        self._head = 0  # ring index (all rows step together)
        super().reset(n)

    def reset_envs(self, mask: np.ndarray) -> None:
        """Start new episodes in the rows ``mask``: estimate back to the nominal inertia, window emptied."""
        mask = np.asarray(mask, dtype=bool).reshape(-1)
        self.theta_hat[mask] = self.theta0
        self._started[mask] = False
        super().reset_envs(mask)

    @property
    def J_hat(self) -> np.ndarray:
        """The current inertia estimates ``(N, 3, 3)`` kg m^2."""
        return inertia_from_theta(self.theta_hat)

    # -- control -------------------------------------------------------------------------------------------------

    def torque(self, obs: np.ndarray) -> np.ndarray:
        """Body torque ``(N, 3)`` N m; advances the estimates by one control step (call once per step)."""
        obs = np.asarray(obs, dtype=np.float64)
        if obs.shape[0] != self.theta_hat.shape[0]:
            self.reset(obs.shape[0])
        o = split_obs(obs)
        Omega = o["Omega"]
        R_e = np.swapaxes(exp(o["zeta_d"]), -1, -2) @ exp(o["zeta"])  # R_d^T R
        R_eT = np.swapaxes(R_e, -1, -2)
        e_R = 0.5 * vee(R_e - R_eT)
        Omega_d_b = np.einsum("nij,nj->ni", R_eT, o["Omega_d"])  # R_e^T Omega_d
        e_W = Omega - Omega_d_b
        E = 0.5 * (np.trace(R_e, axis1=-2, axis2=-1)[:, None, None] * np.eye(3) - R_eT)
        Omega_r = Omega_d_b - self.c * e_R
        alpha_r = (
            np.einsum("nij,nj->ni", R_eT, o["Omega_d_dot"])
            - np.cross(Omega, Omega_d_b)
            - self.c * np.einsum("nij,nj->ni", E, e_W)
        )
        s = e_W + self.c * e_R
        Y = regressor(alpha_r, Omega_r, Omega)
        tau = np.einsum("nij,nj->ni", Y, self.theta_hat) - self.k_s * s @ self.J.T

        grad = np.zeros_like(self.theta_hat)
        if self.gamma > 0:
            rho = 1.0 / (1.0 + np.sum(s * s, axis=1) / self.s0**2) if self.s0 > 0 else np.ones(len(s))
            grad += (self.gamma * rho)[:, None] * np.einsum("nkj,nk->nj", Y, s)  # Slotine-Li, gated
        if self.kappa > 0:
            grad += self.kappa * self._identification_gradient(Omega)
        theta = self.theta_hat - self.dt * _METRIC * grad
        self.theta_hat = theta_from_inertia(project_inertia(inertia_from_theta(theta), self.eig_lo, self.eig_hi))

        self._prev_Omega = Omega.copy()
        action = np.clip(tau / self.max_torque, -1.0, 1.0).astype(np.float32)  # what __call__ sends to the env
        self._prev_tau = action.astype(np.float64) * self.max_torque
        self._started[:] = True
        return tau

    def _identification_gradient(self, Omega: np.ndarray) -> np.ndarray:
        """Normalized gradient ``W^T (W theta_hat - y) / (w0^2 + |W|^2)`` of the windowed momentum balance."""
        started = self._started
        gyro = regressor(np.zeros_like(Omega), Omega, Omega)  # Omega x J Omega
        gyro_prev = regressor(np.zeros_like(Omega), self._prev_Omega, self._prev_Omega)
        self._P = np.where(started[:, None], self._P + self._prev_tau * self.dt, 0.0)
        self._G = np.where(started[:, None, None], self._G + 0.5 * (gyro + gyro_prev) * self.dt, 0.0)
        new = ~started  # first observation of an episode: fill its window with it (empty window, W = 0)
        self._hist_Omega[new] = Omega[new][:, None, :]
        self._hist_P[new] = 0.0
        self._hist_G[new] = 0.0
        i = self._head
        W = _linear(Omega - self._hist_Omega[:, i]) + (self._G - self._hist_G[:, i])
        y = self._P - self._hist_P[:, i]
        self._hist_Omega[:, i], self._hist_P[:, i], self._hist_G[:, i] = Omega, self._P, self._G
        self._head = (i + 1) % self.window_steps
        eps = np.einsum("nij,nj->ni", W, self.theta_hat) - y
        norm = self.w0**2 + np.einsum("nij,nij->n", W, W)
        return np.einsum("nkj,nk->nj", W, eps) / norm[:, None]
