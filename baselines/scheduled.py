r"""A PD compensator whose bandwidth follows the measurement noise it sees: the hand-written rule to beat.

Why. The paper's controller (:class:`baselines.pd_compensator.PDCompensator`) trades disturbance rejection
against noise: the tracking error from torque disturbances and model errors falls like ``1 / eta^2``, while the
sensor noise fed back through ``Kp ~ eta^2 J0`` and ``Kd ~ 2 xi eta J0`` grows with ``eta``. Tuned on the
leaderboard's objective its best ``eta`` is about 23 rad/s, which the noise-free tasks dominate, while on the
realistic ones the best fixed ``eta`` is about 6 rad/s (``docs/results/leaderboard-v1.md``: the tuned gains
multiply the realistic tasks' IAE by 5-6). :class:`ScheduledPD` estimates the noise on line and moves ``eta``
between the two.

Noise estimates (:class:`NoiseEstimator`, one row per env, from the raw measurements ``R_m = exp(zeta)`` and
``W_m``, every control step ``dt``)::

    attitude increment against the measured rate (kinematics only, no model):
        a_k  = log(R_m,k-1^T R_m,k) - dt (W_m,k + W_m,k-1) / 2                      (rad, per axis)
    rate innovation of the model's one-step prediction, then its first difference:
        nu_k = W_m,k - W_m,k-1 - dt J0^-1 (tau_k-1 - W_m,k-1 x J0 W_m,k-1)          (rad/s)
        c_k  = nu_k - nu_k-1
    robust scale over the last ``noise_window`` seconds (MAD = median of |x - median(x)| / 0.6745, the standard
    deviation of Gaussian samples; the median taken per axis, then the three axes pooled):
        sigma_W = MAD(c) / sqrt(6)
        sigma_R = sqrt(max(0, MAD(a)^2 - dt^2 sigma_W^2 / 2) / 2)

With white sensor noise of standard deviations ``sigma_R`` (rad) and ``sigma_W`` (rad/s) per axis
(``quad_env.tasks.SensorNoise``), ``a_k = n_R,k - n_R,k-1 - dt (n_W,k + n_W,k-1) / 2`` to first order (the
variance ``2 sigma_R^2 + dt^2 sigma_W^2 / 2``) and ``c_k = n_W,k - 2 n_W,k-1 + n_W,k-2`` plus the change of the
model's one-step error (variance ``6 sigma_W^2``). Constant biases cancel in both (or become a constant offset,
``dt b_W`` in ``a_k``, which the centring removes). The kinematic increment needs no model, so inertia errors,
disturbances and actuator lag do not enter ``sigma_R``; in ``sigma_W`` they enter only through the change of the
model error from one step to the next (smooth where the torque is), and the median ignores the few large samples
of a transient (initial error recovery, a torque pulse, saturation). Until an episode has two observations (three
for ``sigma_W``) the estimates are 0; they use the samples so far until the window is full. On synthetic data
(``tests/test_scheduled.py``) they are unbiased with a relative standard deviation per env of 6-7.5% for the
default 1 s window.

Schedule (per env, every step)::

    n^2 = (sigma_R / attitude_noise_ref)^2 + (sigma_W / rate_noise_ref)^2
    eta = eta_low + (eta_high - eta_low) / (1 + n^2)                          (rad/s)

so ``eta = eta_high`` without noise, halfway at ``n = 1`` and towards ``eta_low`` as the noise grows; ``xi`` and
the rest of the law are :class:`PDCompensator`'s, with ``Kp`` and ``Kd`` re-evaluated from the current ``eta``.

==========================  =======  =======  ==============================================================
argument                    default  unit     meaning
==========================  =======  =======  ==============================================================
``eta_high``                24       rad/s    ``eta`` without noise (the tuned PD's 23.4, rounded)
``eta_low``                 6        rad/s    ``eta`` at high noise (the best fixed ``eta`` on the realistic tasks)
``xi``                      1        -        damping ratio of eq 53
``attitude_noise_ref``      0.001    rad      attitude noise std at which ``n = 1`` (alone)
``rate_noise_ref``          0.004    rad/s    rate noise std at which ``n = 1`` (alone)
``noise_window``            1.0      s        window of the robust noise estimates
==========================  =======  =======  ==============================================================

On the realistic task (0.005 rad, 0.02 rad/s) ``n^2`` is about 50 and ``eta`` about ``eta_low + 0.35`` (measured
6.3-6.5 rad/s); at a fifth of that noise ``n^2 = 2``, ``eta = eta_low + (eta_high - eta_low) / 3`` = 12 rad/s;
without noise the estimates stay near zero (also with payloads and inertia errors: measured ``eta > 23.9`` on the
``full`` task). On an episode's first step (no sample yet) ``eta = eta_high``.

What it does (IQM of the IAE over 32 episodes of 10 s per task, relative to ``pd_paper`` (``eta = 8``, ``xi = 1``),
on the v1 suite's tasks with seeds 82,000 + 1000 k, not the leaderboard's held-out ones): 0.46 on ``nominal``,
0.08-0.42 on the payload tasks, 0.59 on ``hard_mix`` (``pd_tuned``, ``eta = 23.4``, ``xi = 0.85``: 0.07-0.59 on
those), and 0.82, 0.88, 0.85 on ``realistic``, ``realistic_torque_limited``, ``realistic_liquid`` (``pd_tuned``:
3.8-5.4); geometric mean over the twelve tasks 0.43 (``pd_tuned`` 0.63). The noise is a proxy: on the realistic
tasks a low ``eta`` wins mostly because of the rotor lag and latency, which come with the noise there (the
filtered measurement does not let a higher ``eta`` through, ``baselines.filters``), and the best fixed ``eta`` on
them is about 6 rad/s (IQM 0.92-1.0 of ``eta = 8``'s). A task with noise but fast actuators, or with slow actuators
and clean sensors, would fool the rule.

Other keywords (``ki``, ``integral_bound``, ``observer_bandwidth``, ``observer_bound``, ``attitude_filter``,
``use_true_inertia``) are :class:`PDCompensator`'s. With ``attitude_filter`` the noise estimates read the raw
observation passed to ``__call__``/``predict`` (:attr:`baselines.base.Controller.measured_obs`), the law the
filtered one.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from baselines.base import split_obs
from baselines.pd_compensator import PDCompensator
from quad_env.core import DEFAULT_MAX_TORQUE
from quad_env.schema import positive
from quad_env.so3 import exp, log

__all__ = ["ScheduledPD", "NoiseEstimator", "robust_std"]

_MAD = 0.6744897501960817  # the median of |x| for a standard normal x (scipy.stats.norm.ppf(0.75))


def _nanmedian(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Median over the last axis ignoring NaN, and the number of samples; 0 where there are none."""
    x = np.sort(x, axis=-1)  # NaN sort last
    k = np.sum(np.isfinite(x), axis=-1)
    lo = np.minimum(np.maximum(k - 1, 0) // 2, x.shape[-1] - 1)
    hi = np.minimum(np.maximum(k, 1) // 2, x.shape[-1] - 1)
    med = 0.5 * (np.take_along_axis(x, lo[..., None], -1)[..., 0] + np.take_along_axis(x, hi[..., None], -1)[..., 0])
    return np.where(k > 0, med, 0.0), k


def robust_std(x: np.ndarray) -> np.ndarray:
    """``median(|x|) / 0.6745`` over the last axis, ignoring NaN (0 for a row without samples). ``(..., M) -> (...)``.

    The standard deviation of zero-mean Gaussian samples, insensitive to a minority of outliers."""
    return _nanmedian(np.abs(x))[0] / _MAD


def _centred_std(x: np.ndarray) -> np.ndarray:
    """:func:`robust_std` of samples ``(N, M, 3)`` about each axis's median, the three axes pooled: ``(N,)``."""
    x = np.swapaxes(x, 1, 2)  # (N, 3, M)
    centre, _ = _nanmedian(x)
    return robust_std((x - centre[..., None]).reshape(x.shape[0], -1))


class NoiseEstimator:
    """On-line attitude (rad) and rate (rad/s) noise estimates, one row per env (module docstring).

    ``J0`` (3, 3) kg m^2 the nominal inertia of the rate model; ``dt`` (s) the control step; ``window`` the number
    of steps pooled. Per step: :meth:`update` with the measurements, then :meth:`record` with the torque applied.
    """

    def __init__(self, J0: np.ndarray, dt: float, window: int):
        self.J0 = np.asarray(J0, dtype=np.float64)
        self.J0_inv = np.linalg.inv(self.J0)
        self.dt, self.window = float(dt), int(window)
        self.reset(0)

    def reset(self, num_envs: int) -> None:
        n, m = int(num_envs), self.window
        self._a = np.full((n, m, 3), np.nan)  # attitude increments a_k, rad
        self._c = np.full((n, m, 3), np.nan)  # differences of rate innovations c_k, rad/s
        self._head = 0  # ring index (all rows step together)
        self._seen = np.zeros(n, dtype=np.int64)  # observations of the current episode
        self._R = np.broadcast_to(np.eye(3), (n, 3, 3)).copy()
        self._W = np.zeros((n, 3))
        self._nu = np.zeros((n, 3))
        self._tau = np.zeros((n, 3))  # N m, applied over the last step
        self.sigma_R = np.zeros(n)  # rad
        self.sigma_W = np.zeros(n)  # rad/s

    def reset_envs(self, mask: np.ndarray) -> None:
        """New episodes in the rows ``mask``: their samples are dropped."""
        self._a[mask] = np.nan
        self._c[mask] = np.nan
        self._seen[mask] = 0
        self._tau[mask] = 0.0
        self.sigma_R[mask] = 0.0
        self.sigma_W[mask] = 0.0

    def update(self, zeta: np.ndarray, Omega: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Advance with the measured ``zeta`` (N, 3) rad and ``Omega`` (N, 3) rad/s; returns ``(sigma_R (N,) rad,
        sigma_W (N,) rad/s)``."""
        if zeta.shape[0] != self._seen.shape[0]:
            self.reset(zeta.shape[0])
        R, W = exp(zeta), np.asarray(Omega, dtype=np.float64)
        a = log(np.swapaxes(self._R, -1, -2) @ R) - (0.5 * self.dt) * (W + self._W)
        acc = (self._tau - np.cross(self._W, self._W @ self.J0.T)) @ self.J0_inv.T
        nu = W - self._W - self.dt * acc
        c = nu - self._nu
        i = self._head
        self._a[:, i] = np.where((self._seen >= 1)[:, None], a, np.nan)
        self._c[:, i] = np.where((self._seen >= 2)[:, None], c, np.nan)
        self._head = (i + 1) % self.window
        self._R, self._W, self._nu = R, W, nu
        self._seen += 1
        self.sigma_W = _centred_std(self._c) / np.sqrt(6.0)
        var_a = _centred_std(self._a) ** 2
        self.sigma_R = np.sqrt(np.maximum(var_a - 0.5 * (self.dt * self.sigma_W) ** 2, 0.0) / 2.0)
        return self.sigma_R, self.sigma_W

    def record(self, torque: np.ndarray) -> None:
        """The torque ``(N, 3)`` N m applied over this step (the controller's command, clipped)."""
        self._tau = np.asarray(torque, dtype=np.float64).copy()


class ScheduledPD(PDCompensator):
    """:class:`PDCompensator` with ``eta`` scheduled on the estimated measurement noise (module docstring).

    The current ``eta`` of each env is :attr:`eta_now` (rad/s, ``(N,)``) and the noise estimates
    ``self.noise.sigma_R`` (rad) and ``self.noise.sigma_W`` (rad/s). ``self.eta`` is ``eta_high``. One set of
    nominal parameters (the noise estimator's model has one inertia).
    """

    per_env_nominal = False

    def __init__(
        self,
        nominal_inertia: np.ndarray,
        max_torque: float | np.ndarray = DEFAULT_MAX_TORQUE,
        dt: float = 0.01,
        eta_high: float = 24.0,
        eta_low: float = 6.0,
        xi: float = 1.0,
        attitude_noise_ref: float = 1e-3,
        rate_noise_ref: float = 4e-3,
        noise_window: float = 1.0,
        **options: Any,
    ):
        if "eta" in options:
            raise ValueError("ScheduledPD schedules eta: give eta_high and eta_low (rad/s), not eta")
        eta_high = positive("eta_high", eta_high, "rad/s", high=1e3)
        super().__init__(nominal_inertia, max_torque=max_torque, dt=dt, eta=eta_high, xi=xi, **options)
        self.eta_high = eta_high
        self.eta_low = positive("eta_low", eta_low, "rad/s (eta_high at most)", high=eta_high)
        self.attitude_noise_ref = positive("attitude_noise_ref", attitude_noise_ref, "rad", high=1.0)
        self.rate_noise_ref = positive("rate_noise_ref", rate_noise_ref, "rad/s", high=10.0)
        self.noise_window = positive("noise_window", noise_window, "s", high=1e3)
        steps = round(self.noise_window / self.dt)
        if steps < 3:
            raise ValueError(f"noise_window must be at least 3 control steps ({3 * self.dt:g} s), got {noise_window}")
        self.noise = NoiseEstimator(self.J, self.dt, steps)
        self._add_state(self.noise)
        self.eta_now = np.zeros(0)

    def schedule(self, sigma_R: np.ndarray, sigma_W: np.ndarray) -> np.ndarray:
        """``eta`` (rad/s) for noise levels ``sigma_R`` (rad) and ``sigma_W`` (rad/s), elementwise."""
        n2 = (np.asarray(sigma_R) / self.attitude_noise_ref) ** 2 + (np.asarray(sigma_W) / self.rate_noise_ref) ** 2
        return self.eta_low + (self.eta_high - self.eta_low) / (1.0 + n2)

    def torque(self, obs: np.ndarray) -> np.ndarray:
        """Body torque ``(N, 3)`` N m; advances the noise estimates (and any option's state) by one control step."""
        obs = np.asarray(obs, dtype=np.float64)
        if obs.shape[0] != self.num_envs:
            self.reset(obs.shape[0])
        raw = self.measured_obs if self.attitude_filter is not None else None
        o = split_obs(raw if raw is not None and raw.shape == obs.shape else obs)
        sigma_R, sigma_W = self.noise.update(o["zeta"], o["Omega"])
        self.eta_now = self.schedule(sigma_R, sigma_W)
        tau = self._control(obs, self.eta_now[:, None, None])
        self.noise.record(self.applied(tau))
        return tau
