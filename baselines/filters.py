r"""Attitude and rate estimation for the classical controllers: a complementary filter on SO(3).

What it filters. With sensor noise (``quad_env.tasks.SensorNoise``) the observation carries the measured attitude
``R_m = R exp(hat(b_R + n_R))`` (as ``zeta = log(R_m, near=zeta_d)``) and the measured rate
``W_m = Omega + b_W + n_W``: white Gaussian ``n`` drawn every control step and constant biases ``b``. The filter
estimates ``R`` and ``Omega`` from them, as a flight stack's estimator does, and hands the controller the
observation with ``zeta`` and ``Omega`` replaced by its estimates. It cannot remove the biases (nothing in the
measurements separates ``b_R`` from the attitude); it removes white noise.

Enabled on every controller by the base-class keyword ``attitude_filter`` (:class:`baselines.base.Controller`)::

    attitude_filter = None                       # off (default): the controller sees the raw measurement
    attitude_filter = {"kind": "complementary",  # the only kind; may be omitted
                       "attitude_cutoff": 10.0,  # rad/s, w_R
                       "rate_cutoff": 40.0,      # rad/s, w_W
                       "rate_filter": "alpha_beta"}   # or "model", "lowpass"

Equations, once per control step ``dt`` (s), one row per env. Rate first (``Omega_hat'`` is the previous step's
estimate, ``tau'`` the torque the controller commanded on the previous step, clipped to ``max_torque`` as the env
applies it, ``J0`` the controller's nominal inertia)::

    rate_filter = "lowpass":     Omega_hat = Omega_hat' + k_W (W_m - Omega_hat'),       k_W = 1 - exp(-w_W dt)
    rate_filter = "model":       Omega_p   = Omega_hat' + dt (f(Omega_hat') + f(Omega_hat' + dt f(Omega_hat'))) / 2
                                 Omega_hat = Omega_p + k_W (W_m - Omega_p)
    rate_filter = "alpha_beta":  Omega_p   = (the same) + dt a_hat'
                                 nu        = W_m - Omega_p                              (innovation, rad/s)
                                 Omega_hat = Omega_p + alpha nu,      a_hat = a_hat' + (beta / dt) nu
                                 alpha = 1 - theta^2,  beta = (1 - theta)^2,  theta = exp(-w_W dt)

with the model ``f(W) = J0^-1 (tau' - W x J0 W)`` (rad/s^2) integrated over the step by Heun's method (an
Euler step would miss the change of the gyroscopic term within the step, ``~ dt^2 |Omega| |dOmega/dt|``, about
1e-4 rad/s at 1 rad/s and 2 rad/s^2); then the attitude, a complementary filter (the rate integrated at high
frequency, the measured attitude at low)::

    R_p   = R_hat' exp(hat((Omega_hat' + Omega_hat) dt / 2 + (Omega_hat' x Omega_hat) dt^2 / 12))   prediction
    R_hat = R_p exp(hat(k_R log(R_p^T R_m))),     k_R = 1 - exp(-w_R dt)
    zeta_hat = so3.log(R_hat, near=zeta_d)        (the branch nearest zeta_d, as the env's own zeta)

* The prediction is the two-term Magnus expansion of ``dR/dt = R hat(Omega)`` for a rate linear between the two
  estimates: exact to third order in ``dt``.
* ``k_R`` and ``k_W`` are the per-step gains in ``(0, 1]`` of first-order filters with the crossover (cutoff)
  angular frequencies ``w_R``, ``w_W`` in rad/s: the pole of the error dynamics is at ``exp(-w dt)`` in z, i.e. at
  ``-w`` rad/s. A cutoff above about ``40 / dt`` gives a gain of exactly 1.0 in float64: the filter then passes the
  measurement through (to round-off).
* ``"lowpass"`` needs no model but lags the true rate by about ``(dOmega/dt) / w_W``.
* ``"model"`` predicts with the rigid-body model (the torque the controller commanded, the nominal inertia): a
  constant-gain (steady-state) Kalman filter of a first-order model. It does not lag where the model is right;
  where it is wrong (unknown inertia, disturbance torques, rotor lag, latency) its estimate is off by about
  ``(1 - k_W) / k_W`` times the model's one-step error.
* ``"alpha_beta"`` (default) adds the state ``a_hat`` (rad/s^2), the acceleration the model misses (disturbance
  torque, inertia error, actuator lag), held constant between corrections: an alpha-beta filter on the model's
  residual. ``alpha = 1 - theta^2``, ``beta = (1 - theta)^2`` is the *critically damped* g-h filter of
  E. Brookner, "Tracking and Kalman Filtering Made Easy" (Wiley, 1998), Sec. 1.2.6: the least-squares fit of a line
  to the past innovations with fading-memory weights ``theta^j``, whose error dynamics have a double pole at
  ``theta = exp(-w_W dt)``. It has zero steady-state error for a constant unmodelled acceleration (a "model"
  filter keeps one) and, on white rate noise, the variance reduction of that two-state filter
  (``tests/test_filters.py`` checks it against the discrete Lyapunov equation).
* The attitude's prediction uses the filtered rate, so a rate bias ``b_W`` moves the attitude estimate by about
  ``b_W / w_R`` rad (for ``w_R dt << 1``); with the realistic task's 0.01 rad/s and the default 10 rad/s, 1 mrad.

Measured (``tests/test_filters.py``; 16 episodes of 5 s with the PD compensator at ``eta = 8`` rad/s):

* Zero noise, ``J0`` equal to the plant's inertia, no actuator model or latency (the ``nominal`` preset): the
  "model" and "alpha_beta" predictions are exact up to the discretization within a step and the float32 rounding
  of the observation. After the first second the estimates differ from the measurements by at most 6.6e-7 rad and
  6.4e-8 rad/s (alpha_beta), and the controllers' torques with and without the filter by at most 7e-6 N m; in the
  first second's saturated recovery from the initial error, up to 2e-4 N m. "lowpass" lags as said.
* Realistic task (0.005 rad and 0.02 rad/s white noise, biases of 0.005 rad and 0.01 rad/s, rotor lag, latency,
  disturbances, unknown payload), default options: rms attitude error against the plant 9.96 -> 5.24 mrad, rms rate
  error 0.0360 -> 0.0241 rad/s (the biases, 5 mrad and 0.01 rad/s, remain).

Closed loop, the same PD on 32 episodes of 10 s (IQM of the IAE with the filter / without; one seed block, not
the leaderboard's): the default filter 1.04 on ``realistic`` and on its 0.5 N m variant, 1.00 on ``payload``
(no noise): a better estimate does not lower the IAE there, because at ``eta = 8`` the loop's error comes from
the rotor lag, latency and disturbances more than from the noise, and the filter's phase lag adds to theirs. A
"model" filter with low cutoffs (``attitude_cutoff = 3``, ``rate_cutoff = 10``) is a worse estimator (rms 24 mrad,
0.075 rad/s: it trusts the commanded torque, which the rotors deliver late) but a better loop on the realistic task
(IQM ratio 0.72, and nearly flat in ``eta`` from 5 to 16 rad/s), since its estimate leads the lagging plant like a
predictor; on ``payload`` (an inertia the model does not know) it is worse (1.66). Cutoffs and the rate filter are
therefore worth tuning per task family, not only the gains.

State (per env): ``R_hat`` (3, 3), ``Omega_hat`` (rad/s), ``a_hat`` (rad/s^2), the previous torque (N m). The first
observation of an episode initializes ``R_hat = R_m``, ``Omega_hat = W_m``, ``a_hat = 0``;
:meth:`AttitudeFilter.reset_envs` marks rows for that. The controller calls :meth:`AttitudeFilter.update` with
each raw observation and :meth:`AttitudeFilter.record` with the torque it commanded (``Controller.__call__`` does
both; ``Controller.torque`` alone does neither).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from quad_env.core import OBS_LAYOUT
from quad_env.schema import positive
from quad_env.so3 import exp, log

__all__ = ["AttitudeFilter", "FILTER_KINDS", "RATE_FILTERS", "MAX_CUTOFF", "cutoff_gain"]

FILTER_KINDS = ("complementary",)
"""Values of ``attitude_filter["kind"]``."""

RATE_FILTERS = ("alpha_beta", "model", "lowpass")
"""Values of ``attitude_filter["rate_filter"]`` (see the module docstring)."""

MAX_CUTOFF = 1e4
"""Largest cutoff accepted (rad/s); any cutoff above about 40 / dt already gives a per-step gain of 1."""

_ZETA, _OMEGA, _ZETA_D = OBS_LAYOUT["zeta"], OBS_LAYOUT["Omega"], OBS_LAYOUT["zeta_d"]


def cutoff_gain(cutoff: float, dt: float) -> float:
    """Per-step gain ``1 - exp(-cutoff dt)`` in (0, 1] of a first-order filter with cutoff ``cutoff`` (rad/s)."""
    return float(-np.expm1(-cutoff * dt))


class AttitudeFilter:
    """Complementary filter on SO(3) with a model-based rate filter (see the module docstring for the equations).

    ``J0`` (3, 3) kg m^2 the controller's nominal inertia; ``dt`` (s) the control step; ``attitude_cutoff``
    (rad/s, ``w_R``, in (0, 1e4], default 10), ``rate_cutoff`` (rad/s, ``w_W``, in (0, 1e4], default 40) and
    ``rate_filter`` (``"alpha_beta"`` (default), ``"model"`` or ``"lowpass"``).
    """

    DEFAULTS = {"kind": "complementary", "attitude_cutoff": 10.0, "rate_cutoff": 40.0, "rate_filter": "alpha_beta"}
    """The options and their defaults."""

    def __init__(
        self,
        J0: np.ndarray,
        dt: float,
        attitude_cutoff: float = 10.0,
        rate_cutoff: float = 40.0,
        rate_filter: str = "alpha_beta",
    ):
        self.J0 = np.asarray(J0, dtype=np.float64)
        self.J0_inv = np.linalg.inv(self.J0)
        self.dt = float(dt)
        self.attitude_cutoff = positive("attitude_filter.attitude_cutoff", attitude_cutoff, "rad/s", high=MAX_CUTOFF)
        self.rate_cutoff = positive("attitude_filter.rate_cutoff", rate_cutoff, "rad/s", high=MAX_CUTOFF)
        if rate_filter not in RATE_FILTERS:
            raise ValueError(f"attitude_filter.rate_filter must be one of {RATE_FILTERS}, got {rate_filter!r}")
        self.rate_filter = rate_filter
        self.k_R = cutoff_gain(self.attitude_cutoff, self.dt)  # per-step attitude gain
        self.k_W = cutoff_gain(self.rate_cutoff, self.dt)  # per-step rate gain (lowpass, model)
        theta = float(np.exp(-self.rate_cutoff * self.dt))
        self.alpha, self.beta = 1.0 - theta**2, (1.0 - theta) ** 2  # critically damped g-h (alpha_beta)
        self.reset(0)

    @classmethod
    def from_options(cls, options: Mapping[str, Any] | None, J0: np.ndarray, dt: float) -> AttitudeFilter | None:
        """The filter of a controller's ``attitude_filter`` keyword: None (off) or a mapping of the options
        (:attr:`DEFAULTS`; ``kind`` may be omitted). Unknown keys and bad values raise ValueError naming them."""
        if options is None:
            return None
        if not isinstance(options, Mapping):
            raise ValueError(
                f"attitude_filter must be None or a mapping of options, got {type(options).__name__}; "
                f"valid keys: {', '.join(cls.DEFAULTS)}"
            )
        unknown = sorted(set(options) - set(cls.DEFAULTS))
        if unknown:
            raise ValueError(f"unknown key attitude_filter.{unknown[0]}; valid keys: {', '.join(cls.DEFAULTS)}")
        opts = {**cls.DEFAULTS, **options}
        if opts.pop("kind") not in FILTER_KINDS:
            raise ValueError(f"attitude_filter.kind must be one of {FILTER_KINDS}, got {options['kind']!r}")
        return cls(J0, dt, **opts)

    @property
    def options(self) -> dict[str, Any]:
        """The options this filter was built with (a valid ``attitude_filter`` mapping)."""
        return {
            "kind": "complementary",
            "attitude_cutoff": self.attitude_cutoff,
            "rate_cutoff": self.rate_cutoff,
            "rate_filter": self.rate_filter,
        }

    # -- state ---------------------------------------------------------------------------------------------------

    def reset(self, num_envs: int) -> None:
        """Allocate the state of ``num_envs`` envs, all to be initialized by their next observation."""
        n = int(num_envs)
        self.R_hat = np.broadcast_to(np.eye(3), (n, 3, 3)).copy()  # attitude estimate, body -> inertial
        self.Omega_hat = np.zeros((n, 3))  # rad/s
        self.a_hat = np.zeros((n, 3))  # rad/s^2, unmodelled acceleration (alpha_beta)
        self.tau_prev = np.zeros((n, 3))  # N m, the torque commanded on the previous step
        self.started = np.zeros(n, dtype=bool)

    def reset_envs(self, mask: np.ndarray) -> None:
        """The rows ``mask`` start new episodes: their next observation initializes them."""
        mask = np.asarray(mask, dtype=bool).reshape(-1)
        self.started[mask] = False
        self.a_hat[mask] = 0.0
        self.tau_prev[mask] = 0.0

    # -- one step ------------------------------------------------------------------------------------------------

    def update(self, obs: np.ndarray) -> np.ndarray:
        """Advance by one control step with the raw observations ``(N, obs_dim)``; returns a float64 copy with
        ``zeta`` and ``Omega`` replaced by the estimates (``zeta`` on the branch nearest ``zeta_d``)."""
        obs = np.asarray(obs, dtype=np.float64)
        if obs.shape[0] != self.started.shape[0]:
            self.reset(obs.shape[0])
        R_m, W_m = exp(obs[:, _ZETA]), obs[:, _OMEGA]
        W_prev = self.Omega_hat
        if self.rate_filter == "lowpass":
            W = W_prev + self.k_W * (W_m - W_prev)
        else:
            acc = self._acceleration(W_prev)
            acc = 0.5 * (acc + self._acceleration(W_prev + self.dt * acc))  # Heun: trapezoidal in the gyro term
            if self.rate_filter == "alpha_beta":
                acc = acc + self.a_hat
            W_pred = W_prev + self.dt * acc
            nu = W_m - W_pred
            if self.rate_filter == "alpha_beta":
                W = W_pred + self.alpha * nu
                self.a_hat = self.a_hat + (self.beta / self.dt) * nu
            else:
                W = W_pred + self.k_W * nu
        # two-term Magnus expansion for a rate linear over the step: dt (W' + W) / 2 + dt^2 / 12 W' x W
        R_pred = self.R_hat @ exp((0.5 * self.dt) * (W_prev + W) + (self.dt**2 / 12.0) * np.cross(W_prev, W))
        R = R_pred @ exp(self.k_R * log(np.swapaxes(R_pred, -1, -2) @ R_m))
        new = ~self.started
        if new.any():
            R[new], W[new], self.a_hat[new] = R_m[new], W_m[new], 0.0
        self.R_hat, self.Omega_hat = R, W
        self.started[:] = True
        out = obs.copy()
        out[:, _ZETA] = log(R, near=obs[:, _ZETA_D])
        out[:, _OMEGA] = W
        return out

    def _acceleration(self, W: np.ndarray) -> np.ndarray:
        """The model's ``J0^-1 (tau' - W x J0 W)`` (rad/s^2) at rates ``W`` (N, 3), with the recorded torque."""
        return (self.tau_prev - np.cross(W, W @ self.J0.T)) @ self.J0_inv.T

    def record(self, torque: np.ndarray) -> None:
        """The torque ``(N, 3)`` N m the controller commanded for this step (clipped as the env applies it)."""
        self.tau_prev = np.asarray(torque, dtype=np.float64).reshape(self.tau_prev.shape).copy()
