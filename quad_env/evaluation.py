"""Evaluating policies: batched rollouts, per-episode metrics and their aggregation with confidence intervals.

A *policy* is anything with ``predict(obs, state, episode_start, deterministic) -> (action, state)`` (a
``baselines`` controller or a stable-baselines3 model) or a plain callable ``obs (N, d) -> action (N, 3)``; all
are run through :func:`rollout`, one vector env batch per task, or through :func:`rollouts`, several tasks' batches
in lockstep with one policy over all their rows.

Metrics of an episode (:func:`episode_metrics`), from the error function ``e`` of eq 69 sampled at every control
step: ``iae`` (eq 70, :func:`quad_env.metrics.iae`: the rectangle rule ``sum |e| dt``) over the whole episode,
``iae_transient`` over its transient windows and ``iae_tracking`` over the rest (the two add up to ``iae``);
``max_error``; ``final_error`` (mean ``e`` over the last second); ``rms_angle_deg`` (geodesic angle);
``rms_rate_error`` (rad/s); ``rms_torque`` (N m, the norm of the applied control torque); ``saturation`` (fraction
of steps with an action component at the limit or a saturated rotor); ``action_rate`` (the smoothness of the
commands: the mean over the episode's steps after its first of ``mean_i |a_i(t) - a_i(t - 1)|``, ``a`` the
normalized action, so torque chatter shows); ``failed`` (the episode terminated). A failed episode counts ``e = 2``
(the maximum) and the last rates and torques for every step after its end, so failing never pays.

Transient windows of an episode (``transient`` seconds, the suite's ``transient``): the control steps whose end time
``t`` (``Rollout.time``) has ``t <= transient`` (the start), and those with ``t_e < t <= t_e + transient`` after
each of the episode's in-episode events at a finite time ``t_e`` (:data:`quad_env.events.EVENTS`; the env's reset
info, recorded in ``Rollout.events``). Windows
that overlap count once; a slosh from the start (``slosh_time`` 0) adds nothing to the first window. Times are
compared to within 1 ns.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import stats

from quad_env.events import EVENT_KEYS
from quad_env.metrics import iae
from quad_env.vector_env import QuadSO3TrackVectorEnv

__all__ = [
    "Rollout",
    "rollout",
    "rollouts",
    "as_callable",
    "transient_steps",
    "episode_metrics",
    "aggregate",
    "action_rate",
    "METRICS",
    "EVENTS",
    "CVAR_ALPHA",
]

METRICS = (
    "iae",
    "iae_transient",
    "iae_tracking",
    "max_error",
    "final_error",
    "rms_angle_deg",
    "rms_rate_error",
    "rms_torque",
    "saturation",
    "action_rate",
    "failed",
)
"""Per-episode metrics, in reporting order (see the module docstring)."""

EVENTS = EVENT_KEYS
"""The reset info's in-episode event times (s, ``(N,)``; inf: no such event in that episode) that
:func:`rollout` records: the keys of :data:`quad_env.events.EVENTS`."""

_TIME_TOLERANCE = 1e-9
"""s: step end times and event times closer than this are equal."""

CVAR_ALPHA = 0.5
"""CVaR level: the mean IAE of the worst half of the episodes."""


def as_callable(policy: Any) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """Wrap a policy as ``f(obs (N, d), episode_start (N,)) -> action (N, 3)`` (float64); an action of another
    shape is a ValueError naming the shape expected and the one got."""
    if hasattr(policy, "predict"):
        state: list[Any] = [None]

        def act(obs: np.ndarray, episode_start: np.ndarray) -> np.ndarray:
            action, state[0] = policy.predict(obs, state=state[0], episode_start=episode_start, deterministic=True)
            return _checked_action(action, len(obs))

        return act
    if callable(policy):
        return lambda obs, episode_start: _checked_action(policy(obs), len(obs))
    raise TypeError(f"policy must have predict() or be callable, got {type(policy).__name__}")


@dataclass(frozen=True)
class Rollout:
    """Per-step records of one batch of episodes, arrays ``(T, N)`` (``torque``, ``action``: ``(T, N, 3)``).

    Steps after an env's episode ended are marked False in ``alive`` (their values are not meaningful). ``events``
    maps names of :data:`EVENTS` to the episodes' event times ``(N,)`` (s, inf: none; empty: no events, as for a
    rollout recorded without them).
    """

    time: np.ndarray  # (T,) s, time at the end of each step
    error_function: np.ndarray  # eq 69
    geodesic_angle: np.ndarray  # rad
    rate_error: np.ndarray  # rad/s, |Omega - Omega_d|
    torque: np.ndarray  # N m, applied control torque
    action: np.ndarray  # normalized action as given by the policy
    actuator_saturated: np.ndarray  # bool
    reward: np.ndarray
    alive: np.ndarray  # bool, the step belongs to the episode
    terminated: np.ndarray  # (N,) bool, the episode ended by termination (failure)
    observations: np.ndarray  # (T + 1, N, obs_dim), including the initial one
    dt: float  # s, control step
    events: Mapping[str, np.ndarray] = field(default_factory=dict)  # (N,) s per event kind, from the reset info

    def iae(self) -> np.ndarray:
        """IAE of the error function (eq 70) per episode, ``(N,)``, with ``e = 2`` after a failure."""
        return episode_metrics(self)["iae"]


def rollout(
    env: QuadSO3TrackVectorEnv, policy: Any, seed: int | list[int] | None = None, num_steps: int | None = None
) -> Rollout:
    """Run one episode in each of the env's ``num_envs`` slots (reset with ``seed``) for ``num_steps`` steps
    (default: the env's ``max_episode_steps``). Envs that terminate early stop being recorded. The episodes'
    in-episode event times (:data:`EVENTS`) are taken from the reset info."""
    return rollouts([env], policy, [seed], num_steps)[0]


def rollouts(
    envs: Sequence[QuadSO3TrackVectorEnv],
    policy: Any,
    seeds: Sequence[int | list[int] | None],
    num_steps: int | None = None,
) -> list[Rollout]:
    """:func:`rollout` of several envs (each reset with its seed) in lockstep, one :class:`Rollout` per env: at
    every step ``policy`` acts once on all the envs' observations, concatenated in the order of ``envs`` (row ``i``
    of env ``k`` is row ``offset_k + i``), and each env steps with its rows of the action. For a policy that acts
    on each row alone (the controllers, a trained model), env ``k``'s rollout is what ``rollout(envs[k], ...)``
    gives with the policy built for that env alone, up to the round-off of batched matrix products: one call per
    step instead of one per env, which is most of an evaluation's time on small batches. The envs must have one
    episode length (``max_episode_steps``) unless ``num_steps`` is given."""
    envs = list(envs)
    if len(seeds) != len(envs):
        raise ValueError(f"seeds must have one entry per env ({len(envs)}), got {len(seeds)}")
    cores = [env.core for env in envs]
    lengths = {core.max_episode_steps for core in cores}
    steps = num_steps if num_steps is not None else (lengths.pop() if len(lengths) == 1 else None)
    if steps is None:
        raise ValueError(
            "num_steps must be given for envs without max_episode_steps, or with different ones "
            f"({sorted(lengths, key=str)})"
        )
    act = as_callable(policy)
    sizes = [env.num_envs for env in envs]
    bounds = np.cumsum([0, *sizes])
    slices = [slice(lo, hi) for lo, hi in zip(bounds[:-1], bounds[1:], strict=True)]
    resets = [env.reset(seed=seed) for env, seed in zip(envs, seeds, strict=True)]
    events = [{k: np.array(info[k], dtype=np.float64) for k in EVENTS if k in info} for _, info in resets]
    obs = [o for o, _ in resets]
    n = int(bounds[-1])
    alive = np.ones(n, dtype=bool)
    terminated = np.zeros(n, dtype=bool)
    start = np.ones(n, dtype=bool)
    keys = ("time", "error_function", "geodesic_angle", "rate_error", "torque", "actuator_saturated")
    rec: list[dict[str, list[np.ndarray]]] = [{k: [] for k in (*keys, "reward")} for _ in envs]
    actions: list[np.ndarray] = []
    alives: list[np.ndarray] = []
    observations = [obs]
    saved = [core.max_episode_steps for core in cores]
    for core in cores:
        core.max_episode_steps = None  # no truncation inside the rollout; we stop after `steps`
    try:
        for _ in range(steps):
            action = act(np.concatenate(obs) if len(obs) > 1 else obs[0], start)  # (n, 3): checked before slicing
            start = np.zeros(n, dtype=bool)
            obs, term = [], []
            for core, sl, r in zip(cores, slices, rec, strict=True):
                o, reward, t, _, info = core.step(action[sl])
                for k in keys:
                    r[k].append(info[k])
                r["reward"].append(reward)
                obs.append(o)
                term.append(t)
            actions.append(action)
            alives.append(alive.copy())
            observations.append(obs)
            term = np.concatenate(term)
            terminated |= term & alive
            alive &= ~term
    finally:
        for core, length in zip(cores, saved, strict=True):
            core.max_episode_steps = length
    action_all, alive_all = np.array(actions), np.array(alives)
    out = []
    for k, (core, sl, r) in enumerate(zip(cores, slices, rec, strict=True)):
        stack = {key: np.array(v) for key, v in r.items()}
        out.append(
            Rollout(
                time=stack["time"][:, 0],
                observations=np.array([o[k] for o in observations]),
                terminated=terminated[sl],
                dt=core.control_dt,
                events=events[k],
                **{key: stack[key] for key in keys if key != "time"},
                action=action_all[:, sl],
                reward=stack["reward"],
                alive=alive_all[:, sl],
            )
        )
    return out


def _checked_action(action: Any, n: int) -> np.ndarray:
    """The policy's action for ``n`` envs as float64 ``(n, 3)``, checked before any env takes its rows: a ValueError
    naming the shape expected and the one got (a policy returning more or fewer rows, or one row, is refused)."""
    try:
        out = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError) as err:
        ragged = isinstance(action, list | tuple) and "inhomogeneous" in str(err)
        got = f"a ragged {type(action).__name__}" if ragged else f"a {type(action).__name__} ({err})"
        message = f"the policy's action must be numbers of shape ({n}, 3) (one row per env), got {got}"
        raise ValueError(message) from None
    if out.shape != (n, 3):
        raise ValueError(f"the policy's action must have shape ({n}, 3) (one row per env), got {out.shape}")
    return out


def _hold_last(x: np.ndarray, alive: np.ndarray) -> np.ndarray:
    """x with every step after an episode's end replaced by its last alive value (time axis first)."""
    last = np.maximum(np.cumsum(alive, axis=0) - 1, 0)  # index of the last alive step up to each step
    return np.take_along_axis(x, last.reshape(last.shape + (1,) * (x.ndim - alive.ndim)), axis=0)


def transient_steps(r: Rollout, transient: float = 1.0) -> np.ndarray:
    """``(T, N)`` bool: the steps of each episode in its transient windows (``transient`` s at the start and after
    each event of ``r.events``; see the module docstring)."""
    t = r.time[:, None]
    n = r.error_function.shape[1]
    early = np.broadcast_to(t <= transient + _TIME_TOLERANCE, (len(r.time), n)).copy()
    for name, times in r.events.items():
        t_e = np.asarray(times, dtype=np.float64)
        if t_e.shape != (n,):
            raise ValueError(f"events[{name!r}] must have one time per episode, shape ({n},), got {t_e.shape}")
        t_e = np.where(np.isfinite(t_e), t_e, np.inf)  # NaN: no event either
        early |= (t > t_e + _TIME_TOLERANCE) & (t <= t_e + transient + _TIME_TOLERANCE)
    return early


def episode_metrics(r: Rollout, transient: float = 1.0) -> dict[str, np.ndarray]:
    """The metrics of every episode of a rollout, each ``(N,)`` (see the module docstring); ``transient`` (s) is
    the length of each transient window."""
    if not 0.0 < transient < r.time[-1]:
        raise ValueError(f"transient must lie in (0, {r.time[-1]:.3g}) s (the episode length), got {transient}")
    e = np.where(r.alive, r.error_function, 2.0)
    angle = np.where(r.alive, r.geodesic_angle, np.pi)
    rate = _hold_last(r.rate_error, r.alive)
    torque = np.linalg.norm(_hold_last(r.torque, r.alive), axis=-1)
    at_limit = np.any(np.abs(_hold_last(r.action, r.alive)) >= 1.0, axis=-1) | _hold_last(r.actuator_saturated, r.alive)
    early = transient_steps(r, transient)
    last_second = (r.time > r.time[-1] - 1.0 + 1e-9)[:, None]
    return {
        "iae": iae(e, r.dt, axis=0),
        "iae_transient": iae(np.where(early, e, 0.0), r.dt, axis=0),
        "iae_tracking": iae(np.where(early, 0.0, e), r.dt, axis=0),
        "max_error": np.max(e, axis=0),
        "final_error": np.sum(np.where(last_second, e, 0.0), axis=0) / np.sum(last_second),
        "rms_angle_deg": np.degrees(np.sqrt(np.mean(angle**2, axis=0))),
        "rms_rate_error": np.sqrt(np.mean(rate**2, axis=0)),
        "rms_torque": np.sqrt(np.mean(torque**2, axis=0)),
        "saturation": np.mean(at_limit, axis=0),
        "action_rate": action_rate(r.action, r.alive),
        "failed": r.terminated.astype(np.float64),
    }


def action_rate(action: np.ndarray, alive: np.ndarray) -> np.ndarray:
    """Per episode ``(N,)``: the mean over its steps ``t >= 1`` of ``mean_i |a_i(t) - a_i(t - 1)|`` for the
    actions ``(T, N, 3)`` (``alive`` ``(T, N)``: the steps of each episode; 0 for an episode of one step)."""
    du = np.mean(np.abs(np.diff(np.asarray(action, dtype=np.float64), axis=0)), axis=-1)
    live = np.asarray(alive)[1:]
    return np.sum(np.where(live, du, 0.0), axis=0) / np.maximum(np.sum(live, axis=0), 1)


def _iqm(x: np.ndarray, axis: int = -1) -> np.ndarray:
    """Interquartile mean: the mean of the middle 50% (scipy's 25% trimmed mean)."""
    return stats.trim_mean(x, 0.25, axis=axis)


def _cvar(x: np.ndarray, axis: int = -1) -> np.ndarray:
    """Mean of the worst (largest) CVAR_ALPHA fraction of the values."""
    x = np.sort(x, axis=axis)
    k = max(1, int(np.ceil(CVAR_ALPHA * x.shape[axis])))
    return np.mean(np.take(x, np.arange(x.shape[axis] - k, x.shape[axis]), axis=axis), axis=axis)


def _ci(x: np.ndarray, statistic: Callable, seed: int) -> tuple[float, float]:
    """95% percentile-bootstrap confidence interval of a statistic (2000 resamples, fixed seed)."""
    if np.ptp(x) == 0.0:
        return float(x[0]), float(x[0])
    res = stats.bootstrap((x,), statistic, n_resamples=2000, confidence_level=0.95, method="percentile",
                          random_state=np.random.default_rng(seed), vectorized=True)  # fmt: skip
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


def aggregate(metrics: Mapping[str, np.ndarray], seed: int = 0) -> dict[str, Any]:
    """Summary of per-episode metrics: for every metric its mean; for the IAEs also the IQM, 95% bootstrap CIs
    of mean and IQM, and CVaR; the failure rate. Deterministic for a given ``seed``."""
    out: dict[str, Any] = {"episodes": int(len(metrics["iae"]))}
    for name, values in metrics.items():
        values = np.asarray(values, dtype=np.float64)
        out[f"{name}_mean"] = float(np.mean(values))
        if name.startswith("iae"):
            out[f"{name}_iqm"] = float(_iqm(values))
            out[f"{name}_mean_ci"] = _ci(values, np.mean, seed)
            out[f"{name}_iqm_ci"] = _ci(values, _iqm, seed)
            out[f"{name}_cvar"] = float(_cvar(values))
    out["failure_rate"] = out.pop("failed_mean")
    return out
