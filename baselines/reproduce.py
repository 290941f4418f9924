"""Rerun the seed paper's Sims 1-4 with our documented references and write figures and a report.

    python -m baselines.reproduce [--out DIR] [--duration S]

Every simulation runs the controller at the physics rate (``control_dt = physics_dt = 1e-3`` s, as the paper does)
for 10 s, on the ``sim*`` task presets of :mod:`quad_env.tasks` (references :func:`quad_env.references.paper_tracking`
and :func:`quad_env.references.pitch_through_90`; the paper's own references are in its missing figures). Several
controllers on the same task share one vector env, one row each (:class:`baselines.base.ControllerBlocks`); each
task has its own env (a vector env holds one task). Outputs in ``DIR`` (default ``results/reproduce``), each
written atomically:

* ``sim1_nominal.png``: zeta vs zeta_d, Omega vs Omega_d, torques and the error function (eq 69);
* ``sim2_pitch90.png``: the Euler-angle PD (:class:`baselines.euler_pd.EulerPD`, both reference branches) against
  the paper's controller on the pitch-90 reference;
* ``sim3_payloads.png``: error function per payload scenario (1, 2, 3 as printed, 3 as Table I's row);
* ``sim4_liquid.png``: tracking and error function with the liquid payload and 0.8 modelling error (eq 71);
* ``report.md``: our numbers next to the paper's (Table II, the Sim 1 and Sim 4 values), the DeltaJ3 finding and the
  wall time.
"""

from __future__ import annotations

import argparse
import io
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from baselines.base import Controller, ControllerBlocks
from baselines.euler_pd import EulerPD, euler_zyx
from baselines.geometric import GeometricLee
from baselines.pd_compensator import PDCompensator
from quad_env import inertia, so3
from quad_env.core import OBS_LAYOUT
from quad_env.evaluation import Rollout, rollout
from quad_env.files import write_atomic
from quad_env.vector_env import QuadSO3TrackVectorEnv

__all__ = ["run", "main", "PAPER"]

DT = 1e-3
"""s, control and physics step of the paper runs."""

PAPER: dict[str, float] = {
    "iae_scenario1": 3.24e-3,  # Table II
    "iae_scenario2": 15.44e-3,
    "iae_scenario3": 32.19e-3,
    "sim1_initial_error": 1.3e-4,  # Sec. V-A, "about 0.00013 at the beginning"
    "sim4_max_error": 0.0016,  # Sec. V-D, "does not exceed 0.0016"
    "sim4_final_error": 0.0005,  # "at the end of the simulation, the error is less than 0.0005"
}
"""The paper's published numbers."""


@dataclass
class Run:
    """One task's rollout with the names of the controllers in its rows."""

    task: str
    names: list[str]
    rollout: Rollout
    max_torque: np.ndarray  # (3,) N m, the env's torque limit

    def series(self, name: str) -> np.ndarray:
        """Observation entry ``name`` (see OBS_LAYOUT) over time, ``(T + 1, N, 3)``."""
        return self.rollout.observations[..., OBS_LAYOUT[name]].astype(np.float64)

    def row(self, name: str) -> int:
        return self.names.index(name)


def run(
    task: str,
    factories: dict[str, Callable[[Any], Controller]],
    duration: float = 10.0,
    dt: float = DT,
    seed: int = 0,
) -> Run:
    """Run each controller (built by ``factories[name](env)``) on ``task`` for ``duration`` s, one env row each."""
    env = QuadSO3TrackVectorEnv(num_envs=len(factories), task=task, control_dt=dt, physics_dt=dt)
    policy = ControllerBlocks([make(env) for make in factories.values()])
    result = rollout(env, policy, seed=seed, num_steps=round(duration / dt))
    return Run(task, list(factories), result, env.core.max_torque.copy())


def _pd(env: Any) -> Controller:
    return PDCompensator.from_env(env)


def _lee(env: Any) -> Controller:
    return GeometricLee.from_env(env)


# -- output ------------------------------------------------------------------------------------------------------


_atomic_write = write_atomic


def _save(fig: Any, path: Path) -> None:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    _atomic_write(path, buf.getvalue())


def _time(r: Run) -> np.ndarray:
    """(T + 1,) s, the times of the observations (the initial one at 0)."""
    return np.concatenate([[0.0], r.rollout.time])


def _alive_error(r: Run) -> np.ndarray:
    return np.where(r.rollout.alive, r.rollout.error_function, np.nan)


def _plot_sim1(r: Run, path: Path, plt: Any) -> None:
    t, i = _time(r), r.row("PDCompensator")
    fig, ax = plt.subplots(4, 1, figsize=(8, 11), sharex=True)
    for k, c in enumerate("rgb"):
        ax[0].plot(t, r.series("zeta")[:, i, k], c, label=f"zeta_{k + 1}")
        ax[0].plot(t, r.series("zeta_d")[:, i, k], c + "--", label=f"zeta_d{k + 1}")
        ax[1].plot(t, r.series("Omega")[:, i, k], c, label=f"Omega_{k + 1}")
        ax[1].plot(t, r.series("Omega_d")[:, i, k], c + "--", label=f"Omega_d{k + 1}")
        ax[2].plot(r.rollout.time, r.rollout.torque[:, i, k], c, label=f"tau_{k + 1}")
    ax[3].semilogy(r.rollout.time, np.maximum(r.rollout.error_function[:, i], 1e-18), "k")
    ax[0].set_ylabel("zeta (rad)")
    ax[1].set_ylabel("Omega (rad/s)")
    ax[2].set_ylabel("torque (N m)")
    ax[3].set_ylabel("error function e (eq 69)")
    ax[3].set_xlabel("time (s)")
    for a in ax[:3]:
        a.legend(ncol=3, fontsize=7)
    ax[0].set_title("Sim 1: nominal tracking, PD + dynamics compensator (eq 56)")
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)


def _plot_sim2(r: Run, path: Path, plt: Any) -> None:
    t = _time(r)
    e = _alive_error(r)
    fig, ax = plt.subplots(4, 1, figsize=(8, 11), sharex=True)
    zeta_d = r.series("zeta_d")[:, 0]
    ax[0].plot(t, np.degrees(zeta_d[:, 1]), "k--", label="zeta_d2 (reference)")
    for i, name in enumerate(r.names):
        ax[0].plot(t, np.degrees(r.series("zeta")[:, i, 1]), label=name)
    ax[0].set_ylabel("zeta_2 (deg)")
    ref_euler = np.degrees(euler_zyx(so3.exp(zeta_d)))
    for k, (c, lab) in enumerate(zip("rgb", ("roll", "pitch", "yaw"), strict=True)):
        ax[1].plot(t, ref_euler[:, k], c, label=f"reference {lab} (ZYX, principal)")
    ax[1].set_ylabel("reference Euler angles (deg)")
    for i, name in enumerate(r.names):
        ax[2].semilogy(r.rollout.time, np.maximum(e[:, i], 1e-18), label=name)
        ax[3].plot(r.rollout.time, np.linalg.norm(r.rollout.torque[:, i], axis=-1), label=name)
    ax[2].set_ylabel("error function e")
    ax[3].set_ylabel("|torque| (N m)")
    ax[3].set_xlabel("time (s)")
    for a in ax:
        a.legend(fontsize=7)
    ax[0].set_title("Sim 2: pitch oscillating about 90 deg (gimbal lock of ZYX Euler angles)")
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)


def _plot_sim3(runs: dict[str, Run], path: Path, plt: Any) -> None:
    fig, ax = plt.subplots(2, 1, figsize=(8, 8), sharex=True)
    for label, r in runs.items():
        i = r.row("PDCompensator")
        ax[0].plot(r.rollout.time, r.rollout.error_function[:, i], label=label)
        ax[1].semilogy(r.rollout.time, np.maximum(r.rollout.error_function[:, i], 1e-18), label=label)
    ax[0].set_ylabel("error function e")
    ax[1].set_ylabel("error function e (log)")
    ax[1].set_xlabel("time (s)")
    ax[0].legend(fontsize=8)
    ax[0].set_title("Sim 3: payload scenarios, PD + dynamics compensator")
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)


def _plot_sim4(r: Run, path: Path, plt: Any) -> None:
    t, i = _time(r), r.row("PDCompensator")
    fig, ax = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    for k, c in enumerate("rgb"):
        ax[0].plot(t, r.series("zeta")[:, i, k], c, label=f"zeta_{k + 1}")
        ax[0].plot(t, r.series("zeta_d")[:, i, k], c + "--", label=f"zeta_d{k + 1}")
    ax[0].set_ylabel("zeta (rad)")
    ax[0].legend(ncol=3, fontsize=7)
    for j, name in enumerate(r.names):
        ax[1].plot(r.rollout.time, r.rollout.error_function[:, j], label=name)
    ax[1].axhline(PAPER["sim4_max_error"], color="r", ls=":", label="paper: max < 0.0016")
    ax[1].axhline(PAPER["sim4_final_error"], color="m", ls=":", label="paper: final < 0.0005")
    ax[1].set_yscale("log")
    ax[1].set_ylabel("error function e")
    ax[1].set_xlabel("time (s)")
    ax[1].legend(fontsize=7)
    ax[0].set_title("Sim 4: liquid payload (moving CoG) and 0.8 modelling error")
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)


# -- report ------------------------------------------------------------------------------------------------------


def _fmt(x: float) -> str:
    return f"{x:.3g}"


def _matrix(M: np.ndarray) -> str:
    return "[" + "; ".join(" ".join(f"{v:+.4f}" for v in row) for row in M) + "]"


def _report(results: dict[str, Any], wall: float, duration: float) -> str:
    s1, s2, s3, s4 = results["sim1"], results["sim2"], results["sim3"], results["sim4"]
    iae = {k: r.rollout.iae()[r.row("PDCompensator")] for k, r in s3.items()}
    iae_lee = {k: r.rollout.iae()[r.row("GeometricLee")] for k, r in s3.items()}
    i1 = s1.row("PDCompensator")
    e1 = s1.rollout.error_function[:, i1]
    first = s1.rollout.time <= 1.0 + 1e-9
    below = np.flatnonzero(e1 < 1e-9)
    i4 = s4.row("PDCompensator")
    e4 = s4.rollout.error_function[:, i4]
    first4 = s4.rollout.time <= 1.0 + 1e-9
    p1, p2, p3 = iae["scenario 1"], iae["scenario 2"], iae["scenario 3 (printed DeltaJ3)"]
    pap = PAPER
    lines = [
        "# Reproduction of the seed paper's simulations",
        "",
        f"`python -m baselines.reproduce`: controller at the physics rate (control_dt = physics_dt = {DT:g} s), "
        f"{duration:g} s per simulation, references of `quad_env.references` (`paper_tracking`, `pitch_through_90`; "
        "the paper's references are in its missing figures, so absolute values are not comparable, orderings and "
        "orders of magnitude are). IAE (eq 70) is the rectangle rule over the control steps. "
        f"Wall time {wall:.1f} s.",
        "",
        "## Our numbers next to the paper's (PDCompensator, eq 56)",
        "",
        "| quantity | paper | ours | ratio to scenario 1 (paper / ours) |",
        "| --- | --- | --- | --- |",
        f"| Sim 3 IAE, scenario 1 | {_fmt(pap['iae_scenario1'])} | {_fmt(p1)} | 1 / 1 |",
        f"| Sim 3 IAE, scenario 2 | {_fmt(pap['iae_scenario2'])} | {_fmt(p2)} | "
        f"{pap['iae_scenario2'] / pap['iae_scenario1']:.2f} / {p2 / p1:.2f} |",
        f"| Sim 3 IAE, scenario 3 (printed DeltaJ3) | {_fmt(pap['iae_scenario3'])} | {_fmt(p3)} | "
        f"{pap['iae_scenario3'] / pap['iae_scenario1']:.2f} / {p3 / p1:.2f} |",
        f"| Sim 3 IAE, scenario 3 (Table I row) | - | {_fmt(iae['scenario 3 (Table I row)'])} | "
        f"- / {iae['scenario 3 (Table I row)'] / p1:.2f} |",
        f"| Sim 1 initial error (peak e in the first second) | ~{_fmt(pap['sim1_initial_error'])} | "
        f"{_fmt(e1[first].max())} | |",
        f'| Sim 1 first time with e < 1e-9 | "reaches 0 just few seconds" | '
        f"{(f'{s1.rollout.time[below[0]]:.2f} s' if below.size else 'never')} | |",
        f"| Sim 4 max e | < {_fmt(pap['sim4_max_error'])} | {_fmt(e4.max())} | |",
        f"| Sim 4 final e | < {_fmt(pap['sim4_final_error'])} | {_fmt(e4[-1])} | |",
        f"| Sim 4 max e after the first second | - | {_fmt(e4[~first4].max())} | |",
        "",
        f"Sim 3 ordering scenario 1 < 2 < 3 (printed DeltaJ3): **{'holds' if p1 < p2 < p3 else 'does not hold'}**. "
        f"Our scenario-1 IAE is {pap['iae_scenario1'] / p1:.0f} times smaller than Table II's. The nominal run "
        f"(Sim 1, no payload) has IAE {_fmt(s1.rollout.iae()[i1])}: the initial transient (the reference starts "
        "moving while the vehicle is at rest) is most of scenario 1's IAE, so the ratios to scenario 1 depend on "
        "the unknown reference. Sim 4's maximum is likewise the start transient; the liquid alone (after the first "
        "second) stays far below the paper's bound.",
        "",
        "GeometricLee (Lee, Leok & McClamroch 2010, their gains) on the same runs, IAE: "
        + ", ".join(f"{k}: {_fmt(v)}" for k, v in iae_lee.items())
        + f"; Sim 4 max e {_fmt(s4.rollout.error_function[:, s4.row('GeometricLee')].max())}, final e "
        f"{_fmt(s4.rollout.error_function[-1, s4.row('GeometricLee')])}.",
        "",
        "## Sim 2: Euler-angle PD against the SO(3) controller on the pitch-90 reference",
        "",
        "| controller | terminated | IAE | max e | final e | steps at the torque limit |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    e2 = _alive_error(s2)
    sat = (np.abs(s2.rollout.torque) >= 0.999 * s2.max_torque).any(-1) & s2.rollout.alive
    for i, name in enumerate(s2.names):
        final = e2[-1, i]
        lines.append(
            f"| {name} | {bool(s2.rollout.terminated[i])} | {_fmt(s2.rollout.iae()[i])} | {_fmt(np.nanmax(e2[:, i]))} "
            f"| {_fmt(final) if np.isfinite(final) else '-'} | {int(sat[:, i].sum())} |"
        )
    lines += [
        "",
        "Finding. `EulerPD` as specified (ZYX angles of both the measured attitude and the reference extracted from "
        "the rotation, i.e. on the principal branch, pitch in [-90, 90] deg; exact reference Euler rates and "
        "accelerations from Omega_d and dOmega_d/dt through W^-1) does **not** fail on this reference: the exact "
        "feedback linearization cancels the 1/cos(theta) terms algebraically whenever the measured attitude agrees "
        "with the reference, and the reference (a smooth curve in exponential coordinates) meets the gimbal-lock "
        "set, a curve in SO(3), only at t = 0 (zeta_d(0) = (0, pi/2, 0)); afterwards its Euler pitch folds back "
        "below 90 deg (roll and yaw jump by 180 deg) and comes within about 4 deg of 90 deg. The cost is a torque "
        "kick at t = 0 and a larger error than the SO(3) controller. The paper's failure is reproduced by "
        '`EulerPD(reference_branch="small_roll")`: the reference in Euler angles with small roll, its pitch '
        "oscillating continuously about 90 deg as the paper's Fig. 9 shows, tracked with measured angles from the "
        "standard extraction (pitch at most 90 deg). The controller then cannot reach the reference whenever its "
        "pitch exceeds 90 deg and leaves an error of the order of the excess.",
        "",
        "## DeltaJ3: the printed matrix against Table I's scenario 3 row",
        "",
        f"- printed DeltaJ3 (Sec. V-C): `{_matrix(inertia.PRINTED_DELTA_J['scenario3'])}`",
        f"- from Table I's row (x in [-0.05, 0.05], y in [0.3, 0.5], z in [0, 0.2], 0.5 kg): "
        f"`{_matrix(inertia.SCENARIOS['scenario3'].inertia())}`",
        f'- from the box x in [0.4, 0.5], y in [0.3, 0.5], z in [0, 0.2] ("between rotor 1 and 4"): '
        f"`{_matrix(inertia.SCENARIOS['scenario3_printed'].inertia())}`",
        "",
        "The printed matrix is reproduced (to print rounding, max difference "
        f"{np.abs(inertia.SCENARIOS['scenario3_printed'].inertia() - inertia.PRINTED_DELTA_J['scenario3']).max():.1e}"
        " kg m^2) by the second box, not by Table I's row (max difference "
        f"{np.abs(inertia.SCENARIOS['scenario3'].inertia() - inertia.PRINTED_DELTA_J['scenario3']).max():.1e}"
        " kg m^2). With Table I's row, scenario 3's IAE "
        f"({_fmt(iae['scenario 3 (Table I row)'])}) is "
        f"{'below' if iae['scenario 3 (Table I row)'] < p2 else 'above'} scenario 2's ({_fmt(p2)}); with the "
        f'printed matrix it is {"above" if p3 > p2 else "below"}. The text says "Scenario 3 has the largest '
        'inertia perturbation": true of the printed matrix (Frobenius norm '
        f"{np.linalg.norm(inertia.PRINTED_DELTA_J['scenario3']):.3f} kg m^2 against DeltaJ2's "
        f"{np.linalg.norm(inertia.PRINTED_DELTA_J['scenario2']):.3f}), not of the row's "
        f"({np.linalg.norm(inertia.SCENARIOS['scenario3'].inertia()):.3f}); "
        + (
            "Table II's ordering (3 largest) also holds with the printed matrix and fails with the row, so the "
            "paper's results used the printed matrix (`sim3_scenario3`); the literal row is `sim3_scenario3_table`."
            if p3 > p2 > iae["scenario 3 (Table I row)"]
            else "our IAEs do not separate the two readings at this horizon."
        ),
        "",
        "## Files",
        "",
        "`sim1_nominal.png`, `sim2_pitch90.png`, `sim3_payloads.png`, `sim4_liquid.png`.",
        "",
    ]
    return "\n".join(lines)


def reproduce(out: Path, duration: float = 10.0) -> tuple[Path, float]:
    """Run Sims 1-4, write the figures and ``report.md`` into ``out``; returns the report path and wall time (s)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    both = {"PDCompensator": _pd, "GeometricLee": _lee}
    results: dict[str, Any] = {}
    results["sim1"] = run("sim1_nominal", both, duration)
    results["sim2"] = run(
        "sim2_pitch90",
        {
            "EulerPD": lambda env: EulerPD.from_env(env),
            "EulerPD(small_roll)": lambda env: EulerPD.from_env(env, reference_branch="small_roll"),
            "PDCompensator": _pd,
        },
        duration,
    )
    scenarios = {
        "scenario 1": "sim3_scenario1",
        "scenario 2": "sim3_scenario2",
        "scenario 3 (printed DeltaJ3)": "sim3_scenario3",
        "scenario 3 (Table I row)": "sim3_scenario3_table",
    }
    results["sim3"] = {label: run(task, both, duration) for label, task in scenarios.items()}
    results["sim4"] = run("sim4_liquid", both, duration)
    _plot_sim1(results["sim1"], out / "sim1_nominal.png", plt)
    _plot_sim2(results["sim2"], out / "sim2_pitch90.png", plt)
    _plot_sim3(results["sim3"], out / "sim3_payloads.png", plt)
    _plot_sim4(results["sim4"], out / "sim4_liquid.png", plt)
    wall = time.perf_counter() - start
    report = out / "report.md"
    _atomic_write(report, _report(results, wall, duration).encode())
    return report, wall


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results/reproduce"), help="output directory")
    parser.add_argument("--duration", type=float, default=10.0, help="simulated seconds per simulation (paper: 10)")
    args = parser.parse_args(argv)
    if not args.duration > 0:
        parser.error(f"--duration must be > 0 s, got {args.duration}")
    report, wall = reproduce(args.out, args.duration)
    print(f"report: {report}")
    print(f"wall time: {wall:.1f} s")


if __name__ == "__main__":
    main()
