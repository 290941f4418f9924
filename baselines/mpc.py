r"""Linear MPC on the paper's moving operating point, offset-free, with the torque limit as a constraint.

The model is the seed paper's linearization (Sec. IV, eqs 45-50; :func:`baselines.pd_compensator.
linearized_closed_loop` is its closed loop under the PD), re-linearized at every control step at the current
operating point ``(zeta_d, Omega_d)`` and frozen over the horizon: the error ``x = [zeta_e, Omega_e]`` (rad, rad/s;
``zeta_e = zeta - zeta_d``, ``Omega_e = Omega - Omega_d``) follows

    dx/dt = A x + B v,   A = [[0, F], [0, G]] (eq 46),   B = [[0], [H]] (eq 47),
    F = Jr^-1(zeta_d) (eq 48),   G = -J0^-1 hat(Omega_d) J0 (eq 49),   H = J0^-1 (eq 50),

for the torque ``tau = tau_c + v`` about the dynamics compensator of eqs 56-57, here with the disturbance estimate
as a known input (offset-free MPC)::

    tau_c = J0 dOmega_d/dt + Omega x J0 Omega - d_hat

(``d_hat``: :class:`baselines.integral.DisturbanceObserver`, ``observer_bandwidth`` and ``observer_bound``; 0: none).
Per step, per env:

1. **Discretization**, zero-order hold over the control step ``dt``: ``[[Ad, Bd], [0, I]] = expm([[A, B], [0, 0]]
   dt)``, by its Taylor series to order 8 (``|A| dt`` is about 0.01-0.05: the truncation is below 1e-16).
2. **The QP** over the moves ``V = (v_0, ..., v_{N-1})``, ``N = horizon`` control steps::

       min  sum_{i=1..N-1} x_i^T Q x_i + x_N^T P_N x_N + sum_{i=0..N-1} v_i^T R v_i,   x_{i+1} = Ad x_i + Bd v_i,
       s.t. -max_torque - tau_c <= v_i <= max_torque - tau_c          (the env's torque limit, per axis)

   condensed (``X = Phi x_0 + Gamma V``) to ``min 1/2 V^T P V + q^T V`` with box constraints.
   ``R = J0^-T J0^-1`` weighs the angular acceleration a move asks for, ``Q = diag(eta^4 I, 2 eta^2 (2 xi^2 - 1)
   I)``: for a rigid body that is the weighting whose infinite-horizon LQR in continuous time has the error
   dynamics ``s^2 + 2 xi eta s + eta^2`` of the paper's PD (eq 53), so ``eta`` (rad/s) and ``xi`` (>= 1/sqrt 2)
   mean what they mean there. The terminal weight ``P_N`` is that LQR's cost-to-go per axis, ``[[2 xi eta^3,
   eta^2], [eta^2, 2 xi eta]] / dt`` (the solution of its Riccati equation for the double integrator ``F = I``,
   ``G = 0``, per control step): the horizon's tail is priced as if the loop went on, so a short horizon keeps
   the long-horizon gains.
3. **Solving**: the unconstrained minimizer ``V = -P^-1 q``, computed by the Riccati recursion of the same cost
   (:func:`lqr_moves`: backward gains, forward moves; one compiled loop over the envs, without forming ``P``), is
   the QP's solution wherever it satisfies the bounds, which is most steps; elsewhere OSQP (Stellato et al., Math. Prog.
   Comp. 2020, ``osqp``, the ``mpc`` extra) solves the QP, one solver per env kept across steps with its matrix
   updated in place and warm-started from the previous solution shifted by one step. OSQP: an ADMM solver with
   a sparse factorization and a C core, robust on infeasible-looking boxes, and the one safe-control-gym and
   do-mpc use; its tolerances here are 1e-8. Were OSQP not to converge, the unconstrained moves clipped to the
   bounds are used (counted in :attr:`MPC.fallbacks`).
4. The first move is applied: ``tau = tau_c + v_0``.

Defaults: ``horizon = 10`` (0.1 s), ``eta = 8`` rad/s, ``xi = 1`` (the paper's), ``observer_bandwidth = 4`` rad/s
with ``observer_bound = (0.1, 0.1, 0.01)`` N m (the suite's published observer). ``use_true_inertia=True`` (with
privileged observations) builds the model from the plant's true inertia instead of ``J0``, and
``known_disturbance=True`` adds the true external torque acting now (``quad_env.core.PRIVILEGED_LAYOUT``) to the
known input, ``tau_c = ... - d_ext - d_hat``, and the observer, told of it, estimates what is left (the actuator's
shortfall, noise). Both together are the suite's privileged reference for this law.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from scipy import sparse

from baselines.base import Controller, split_obs
from baselines.integral import DisturbanceObserver
from baselines.pd_compensator import inertia_from_obs
from quad_env.core import DEFAULT_MAX_TORQUE, PRIVILEGED_LAYOUT
from quad_env.schema import positive
from quad_env.sim.jit import kernel
from quad_env.so3 import hat, right_jacobian_inv

__all__ = ["MPC", "condensed", "discretize", "lqr_moves"]

TAYLOR_ORDER = 8
OSQP_SETTINGS = {"eps_abs": 1e-8, "eps_rel": 1e-8, "polishing": True, "max_iter": 10_000, "verbose": False}


def discretize(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold ``(Ad, Bd)`` of ``dx/dt = A x + B v`` over ``dt``, batched: ``A`` ``(N, n, n)``, ``B``
    ``(N, n, m)`` (Taylor series of the augmented exponential to order :data:`TAYLOR_ORDER`)."""
    n, m = A.shape[-1], B.shape[-1]
    M = np.zeros((A.shape[0], n + m, n + m))
    M[:, :n, :n], M[:, :n, n:] = A * dt, B * dt
    term = np.broadcast_to(np.eye(n + m), M.shape).copy()
    total = term.copy()
    for k in range(1, TAYLOR_ORDER + 1):
        term = term @ M / k
        total += term
    return total[:, :n, :n], total[:, :n, n:]


def condensed(
    Ad: np.ndarray, Bd: np.ndarray, Q: np.ndarray, R: np.ndarray, horizon: int, terminal: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The condensed QP's matrices ``(P, S)`` with ``q = S x_0``: ``P = 2 (Gamma^T Qbar Gamma + Rbar)``, ``S = 2
    Gamma^T Qbar Phi`` (``(N, m H, m H)`` and ``(N, m H, n)``) for ``Ad`` ``(N, n, n)``, ``Bd`` ``(N, n, m)``, ``Q``
    ``(n, n)``, ``R`` ``(N, m, m)`` or ``(m, m)``; ``Qbar = diag(Q, ..., Q, terminal)`` (``terminal`` ``(n, n)``,
    default ``Q``)."""
    N, n, m = Bd.shape
    H = horizon
    Phi = np.empty((N, n * H, n))
    Gamma = np.zeros((N, n * H, m * H))
    power = np.broadcast_to(np.eye(n), (N, n, n))
    AB = [Bd]  # Ad^k Bd
    for _ in range(1, H):
        AB.append(Ad @ AB[-1])
    for i in range(H):
        power = Ad @ power
        Phi[:, n * i : n * (i + 1)] = power  # x_{i+1} = Ad^{i+1} x_0 + sum_j Ad^{i-j} Bd v_j
        for j in range(i + 1):
            Gamma[:, n * i : n * (i + 1), m * j : m * (j + 1)] = AB[i - j]
    weights = np.broadcast_to(Q, (H, n, n)).copy()
    if terminal is not None:
        weights[-1] = terminal
    QG = np.einsum("iab,nibk->niak", weights, Gamma.reshape(N, H, n, m * H)).reshape(N, n * H, m * H)
    P = 2 * (np.swapaxes(Gamma, 1, 2) @ QG)
    Rb = np.broadcast_to(R, (N, m, m))
    for i in range(H):
        P[:, m * i : m * (i + 1), m * i : m * (i + 1)] += 2 * Rb
    S = 2 * (np.swapaxes(QG, 1, 2) @ Phi)
    return P, S


def lqr_moves(
    Ad: np.ndarray, Bd: np.ndarray, Q: np.ndarray, R: np.ndarray, terminal: np.ndarray, horizon: int, x0: np.ndarray
) -> np.ndarray:
    """The unconstrained minimizer of the QP of :func:`condensed` (terminal weight ``terminal``), ``(N, m H)``: the
    backward Riccati recursion ``K_i = (R + Bd^T P Bd)^-1 Bd^T P Ad``, ``P <- Q + Ad^T P (Ad - Bd K_i)`` from ``P =
    terminal``, then the moves ``v_i = -K_i x_i`` along the prediction from ``x0`` ``(N, n)``; ``R`` ``(N, m, m)``.
    One compiled loop over the envs (:func:`quad_env.sim.jit.kernel`)."""
    f = np.float64
    return _lqr_moves(
        *(np.ascontiguousarray(a, dtype=f) for a in (Ad, Bd, Q, np.broadcast_to(R, Bd.shape[:1] + R.shape[-2:]))),
        np.ascontiguousarray(terminal, dtype=f), int(horizon), np.ascontiguousarray(x0, dtype=f),
    )  # fmt: skip


@kernel
def _lqr_moves(Ad, Bd, Q, R, terminal, horizon, x0):  # pragma: no cover (compiled)
    N, n, m = Bd.shape
    moves = np.empty((N, m * horizon))
    gains = np.empty((horizon, m, n))
    P, T, BtP = np.empty((n, n)), np.empty((n, n)), np.empty((m, n))
    M, rhs, closed = np.empty((m, m)), np.empty((m, n)), np.empty((n, n))
    x, nxt, v = np.empty(n), np.empty(n), np.empty(m)
    for e in range(N):
        A, B = Ad[e], Bd[e]
        P[:] = terminal
        for i in range(horizon - 1, -1, -1):
            for r in range(m):  # BtP = B^T P
                for c in range(n):
                    acc = 0.0
                    for k in range(n):
                        acc += B[k, r] * P[k, c]
                    BtP[r, c] = acc
            for r in range(m):  # M = R + BtP B, rhs = BtP A
                for c in range(m):
                    acc = R[e, r, c]
                    for k in range(n):
                        acc += BtP[r, k] * B[k, c]
                    M[r, c] = acc
                for c in range(n):
                    acc = 0.0
                    for k in range(n):
                        acc += BtP[r, k] * A[k, c]
                    rhs[r, c] = acc
            # K = M^-1 rhs, M (m x m = 3 x 3, symmetric positive definite) inverted by its cofactors
            c00 = M[1, 1] * M[2, 2] - M[1, 2] * M[2, 1]
            c01 = M[1, 2] * M[2, 0] - M[1, 0] * M[2, 2]
            c02 = M[1, 0] * M[2, 1] - M[1, 1] * M[2, 0]
            det = M[0, 0] * c00 + M[0, 1] * c01 + M[0, 2] * c02
            inv = np.empty((3, 3))
            inv[0, 0], inv[1, 0], inv[2, 0] = c00 / det, c01 / det, c02 / det
            inv[0, 1] = (M[0, 2] * M[2, 1] - M[0, 1] * M[2, 2]) / det
            inv[1, 1] = (M[0, 0] * M[2, 2] - M[0, 2] * M[2, 0]) / det
            inv[2, 1] = (M[0, 1] * M[2, 0] - M[0, 0] * M[2, 1]) / det
            inv[0, 2] = (M[0, 1] * M[1, 2] - M[0, 2] * M[1, 1]) / det
            inv[1, 2] = (M[0, 2] * M[1, 0] - M[0, 0] * M[1, 2]) / det
            inv[2, 2] = (M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]) / det
            for r in range(m):
                for c in range(n):
                    acc = 0.0
                    for k in range(m):
                        acc += inv[r, k] * rhs[k, c]
                    gains[i, r, c] = acc
            if i > 0:  # P = Q + A^T P (A - B K)
                for r in range(n):
                    for c in range(n):
                        acc = A[r, c]
                        for k in range(m):
                            acc -= B[r, k] * gains[i, k, c]
                        closed[r, c] = acc
                for r in range(n):
                    for c in range(n):
                        acc = 0.0
                        for k in range(n):
                            acc += P[r, k] * closed[k, c]
                        T[r, c] = acc
                for r in range(n):
                    for c in range(n):
                        acc = Q[r, c]
                        for k in range(n):
                            acc += A[k, r] * T[k, c]
                        P[r, c] = acc
        x[:] = x0[e]
        for i in range(horizon):
            for r in range(m):
                acc = 0.0
                for k in range(n):
                    acc -= gains[i, r, k] * x[k]
                v[r] = acc
                moves[e, m * i + r] = acc
            for r in range(n):
                acc = 0.0
                for k in range(n):
                    acc += A[r, k] * x[k]
                for k in range(m):
                    acc += B[r, k] * v[k]
                nxt[r] = acc
            x[:] = nxt
    return moves


class _Solvers:
    """One OSQP solver per env, set up at its first constrained step and updated in place afterwards, and each
    env's last moves (for the warm start)."""

    def __init__(self, moves: int):
        self.moves = moves
        # the upper triangle of a dense (moves x moves) matrix in CSC order: column c holds rows 0..c
        cols = np.concatenate([np.full(c + 1, c) for c in range(moves)])
        rows = np.concatenate([np.arange(c + 1) for c in range(moves)])
        self.upper = (rows, cols)
        self.indptr = np.concatenate([[0], np.cumsum(np.arange(1, moves + 1))])
        self.identity = sparse.eye(moves, format="csc")
        self.reset(0)

    def reset(self, n: int) -> None:
        self.solvers: dict[int, Any] = {}
        self.last = np.zeros((n, self.moves))

    def reset_envs(self, mask: np.ndarray) -> None:
        self.last[mask] = 0.0

    def solve(self, i: int, P: np.ndarray, q: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray | None:
        """The QP's solution for env ``i``, or None if OSQP did not solve it."""
        import osqp

        data = P[self.upper]
        solver = self.solvers.get(i)
        if solver is None:
            upper = sparse.csc_matrix((data, self.upper[0], self.indptr), shape=P.shape)
            solver = osqp.OSQP()
            solver.setup(upper, q, self.identity, lo, hi, **OSQP_SETTINGS)
            self.solvers[i] = solver
        else:
            solver.update(Px=data, q=q, l=lo, u=hi)
        m = 3
        shifted = np.concatenate([self.last[i, m:], self.last[i, -m:]])  # the previous plan, one step on
        solver.warm_start(x=np.clip(shifted, lo, hi))
        result = solver.solve(raise_error=False)
        if result.info.status_val not in (osqp.SolverStatus.OSQP_SOLVED, osqp.SolverStatus.OSQP_SOLVED_INACCURATE):
            return None
        return np.asarray(result.x)


class MPC(Controller):
    """Linear MPC on the moving operating point (module docstring).

    ``horizon`` (control steps, >= 1), ``eta`` (rad/s, > 0), ``xi`` (>= 1/sqrt 2): the weights; ``observer_bandwidth``
    (rad/s, >= 0; 0: no disturbance estimate) and ``observer_bound`` (N m per axis). Privileged (``privileged=True``
    observations): ``use_true_inertia``, the model's inertia is the plant's; ``known_disturbance``, the external
    torque acting now is a known input, and the observer (if any) estimates what it leaves. Stateful (the observer,
    the warm starts)."""

    def __init__(
        self,
        nominal_inertia: np.ndarray,
        max_torque: float | np.ndarray = DEFAULT_MAX_TORQUE,
        dt: float = 0.01,
        horizon: int = 10,
        eta: float = 8.0,
        xi: float = 1.0,
        observer_bandwidth: float = 4.0,
        observer_bound: float | np.ndarray | None = (0.1, 0.1, 0.01),
        use_true_inertia: bool = False,
        known_disturbance: bool = False,
        attitude_filter: Mapping[str, Any] | None = None,
    ):
        super().__init__(nominal_inertia, max_torque=max_torque, dt=dt, attitude_filter=attitude_filter)
        for name, value in (("use_true_inertia", use_true_inertia), ("known_disturbance", known_disturbance)):
            if not isinstance(value, bool | np.bool_):
                raise ValueError(f"{name} must be True or False, got {value!r}")
        if isinstance(horizon, bool) or not isinstance(horizon, int | np.integer) or not 1 <= horizon <= 200:
            raise ValueError(f"horizon must be an integer in [1, 200] control steps, got {horizon!r}")
        positive("eta", eta, "rad/s")
        if isinstance(xi, bool) or not (np.isfinite(xi) and xi >= np.sqrt(0.5)):
            raise ValueError(f"xi must be finite and >= 1/sqrt(2) (a rate weight >= 0), got {xi!r}")
        self.horizon, self.eta, self.xi = int(horizon), float(eta), float(xi)
        self.use_true_inertia, self.known_disturbance = bool(use_true_inertia), bool(known_disturbance)
        self.Q = np.diag([self.eta**4] * 3 + [2 * self.eta**2 * (2 * self.xi**2 - 1)] * 3)
        e, z = self.eta, self.xi  # the double integrator's continuous-time cost-to-go (module docstring), per step
        self.terminal = np.kron(np.array([[2 * z * e**3, e**2], [e**2, 2 * z * e]]), np.eye(3)) / self.dt
        self.observer = DisturbanceObserver.from_options(observer_bandwidth, observer_bound, self.max_torque, self.dt)
        self._add_state(self.observer)
        self.solvers = _Solvers(3 * self.horizon)
        self._add_state(self.solvers)
        self.fallbacks = 0  # steps on which OSQP did not solve and the clipped unconstrained moves were used
        self.constrained = 0  # steps on which the bounds were active (OSQP solved)

    def model(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(A, B, x, J0)`` at the current operating point: ``(N, 6, 6)``, ``(N, 6, 3)``, ``(N, 6)``, ``(N, 3, 3)``."""
        o = split_obs(obs)
        n = obs.shape[0]
        if self.use_true_inertia:
            J0 = inertia_from_obs(obs)
        else:
            J0 = np.broadcast_to(self.J, (n, 3, 3))
        J0_inv = np.linalg.inv(J0)
        A = np.zeros((n, 6, 6))
        A[:, :3, 3:] = right_jacobian_inv(o["zeta_d"])  # F (eq 48)
        A[:, 3:, 3:] = -J0_inv @ hat(o["Omega_d"]) @ J0  # G (eq 49)
        B = np.zeros((n, 6, 3))
        B[:, 3:] = J0_inv  # H (eq 50)
        x = np.concatenate([o["zeta"] - o["zeta_d"], o["Omega"] - o["Omega_d"]], axis=1)
        return A, B, x, J0

    def torque(self, obs: np.ndarray) -> np.ndarray:
        """Body torque ``(N, 3)`` N m: one MPC step (call once per step)."""
        obs = np.asarray(obs, dtype=np.float64)
        if obs.shape[0] != self.num_envs:
            self.reset(obs.shape[0])
        if (self.use_true_inertia or self.known_disturbance) and obs.shape[1] < PRIVILEGED_LAYOUT["disturbance"].stop:
            raise ValueError(
                f"use_true_inertia and known_disturbance need privileged observations (privileged=True, dim "
                f"{PRIVILEGED_LAYOUT['disturbance'].stop}), got dim {obs.shape[1]}"
            )
        o = split_obs(obs)
        A, B, x, J0 = self.model(obs)
        Omega = o["Omega"]
        tau_c = np.einsum("nij,nj->ni", J0, o["Omega_d_dot"]) + np.cross(Omega, np.einsum("nij,nj->ni", J0, Omega))
        external = obs[:, PRIVILEGED_LAYOUT["disturbance"]] if self.known_disturbance else 0.0
        if self.observer is not None:
            tau_c = tau_c - self.observer.update(J0, Omega)
        tau_c = tau_c - external
        Ad, Bd = discretize(A, B, self.dt)
        J0_inv = np.linalg.inv(J0)
        R = np.swapaxes(J0_inv, 1, 2) @ J0_inv
        V = lqr_moves(Ad, Bd, self.Q, R, self.terminal, self.horizon, x)
        lo = np.tile(-self.max_torque - tau_c, self.horizon)
        hi = np.tile(self.max_torque - tau_c, self.horizon)
        violated = np.flatnonzero(np.any((V < lo - 1e-12) | (V > hi + 1e-12), axis=1))
        if violated.size:  # the QP of these envs, for OSQP
            P, S = condensed(Ad[violated], Bd[violated], self.Q, R[violated], self.horizon, self.terminal)
            q = np.einsum("nij,nj->ni", S, x[violated])
        for k, i in enumerate(violated):
            solution = self.solvers.solve(int(i), P[k], q[k], lo[i], hi[i])
            if solution is None:
                self.fallbacks += 1
                solution = np.clip(V[i], lo[i], hi[i])
            else:
                self.constrained += 1
            V[i] = solution
        self.solvers.last = V.copy()
        tau = tau_c + V[:, :3]
        if self.observer is not None:  # (with known_disturbance the observer estimates what the external torque leaves)
            self.observer.record(self.applied(tau) + external)
        return tau
