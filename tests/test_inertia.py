"""Tests for quad_env.inertia: box payload (eqs 17-30), Table I scenarios, liquid payload (Sim 4)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import tplquad

from quad_env.inertia import (
    J0,
    MASS_RANGE,
    MODELLING_FACTOR_SIM4,
    POSITION_LIMIT,
    PRINTED_DELTA_J,
    SCENARIOS,
    SIM4_LIQUID,
    BoxPayload,
    LiquidPayload,
    box_inertia,
    check_physical,
    liquid_inertia,
)
from quad_env.sim.inertia import liquid_phase, liquid_phase_shift


def assert_physical(J: np.ndarray) -> None:
    """check_physical plus an independent eigvalsh check."""
    check_physical(J)
    np.testing.assert_allclose(J, J.T, rtol=0, atol=1e-14)
    eig = np.linalg.eigvalsh(J)
    assert eig.min() > 0
    for i in range(3):
        assert eig[i] <= eig.sum() - eig[i] + 1e-12


# --- constants -------------------------------------------------------------------------------------


def test_constants() -> None:
    np.testing.assert_array_equal(J0, np.diag([0.082, 0.0845, 0.1377]))
    assert not J0.flags.writeable
    with pytest.raises(ValueError):
        J0[0, 0] = 1.0
    assert POSITION_LIMIT == 0.5 and MASS_RANGE == (0.0, 0.5) and MODELLING_FACTOR_SIM4 == 0.8


# --- paper scenarios -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("scenario", "printed"),
    [("scenario1", "scenario1"), ("scenario2", "scenario2"), ("scenario3_printed", "scenario3")],
)
def test_scenarios_reproduce_printed(scenario: str, printed: str) -> None:
    np.testing.assert_allclose(SCENARIOS[scenario].inertia(), PRINTED_DELTA_J[printed], rtol=0, atol=5e-5)


def test_table_i_scenario3_row_does_not_reproduce_printed() -> None:
    diff = np.abs(SCENARIOS["scenario3"].inertia() - PRINTED_DELTA_J["scenario3"])
    assert diff.max() > 1e-2


def test_scenario_masses() -> None:
    assert {"scenario1", "scenario2", "scenario3", "scenario3_printed"} <= SCENARIOS.keys()
    assert all(p.mass == 0.5 for p in SCENARIOS.values())


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_scenarios_physical(name: str) -> None:
    assert_physical(J0 + SCENARIOS[name].inertia())


# --- closed form vs the defining integrals (eqs 18-23) ---------------------------------------------


def test_box_matches_tplquad() -> None:
    (a, b), (c, d), (e, f), m = (-0.12, 0.37), (0.05, 0.41), (-0.3, 0.13), 0.37
    rho = m / ((b - a) * (d - c) * (f - e))  # eq 30
    integrands = {  # (row, col): integrand(x, y, z), eqs 18-23
        (0, 0): lambda x, y, z: y * y + z * z,
        (1, 1): lambda x, y, z: x * x + z * z,
        (2, 2): lambda x, y, z: x * x + y * y,
        (0, 1): lambda x, y, z: -x * y,
        (0, 2): lambda x, y, z: -x * z,
        (1, 2): lambda x, y, z: -y * z,
    }
    dJ = box_inertia((a, b), (c, d), (e, f), m)
    for (i, j), g in integrands.items():
        val, _ = tplquad(lambda z, y, x, g=g: rho * g(x, y, z), a, b, c, d, e, f, epsabs=0, epsrel=1e-12)
        assert dJ[i, j] == pytest.approx(val, rel=1e-8)
        assert dJ[j, i] == dJ[i, j]


# --- random valid boxes ----------------------------------------------------------------------------

coord = st.floats(-POSITION_LIMIT, POSITION_LIMIT, allow_nan=False)
interval = st.tuples(coord, coord).filter(lambda p: p[0] != p[1]).map(sorted).map(tuple)
mass = st.floats(*MASS_RANGE, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(x=interval, y=interval, z=interval, m=mass)
def test_random_boxes_physical(x, y, z, m) -> None:
    dJ = BoxPayload(x, y, z, m).inertia()
    np.testing.assert_array_equal(dJ, box_inertia(x, y, z, m))
    np.testing.assert_array_equal(dJ, dJ.T)
    assert np.linalg.eigvalsh(dJ).min() >= -1e-15  # a mass distribution: PSD
    assert_physical(J0 + dJ)


# --- validation ------------------------------------------------------------------------------------

GOOD = {"x": (-0.1, 0.1), "y": (-0.1, 0.1), "z": (0.0, 0.2), "mass": 0.3}


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("x", (0.2, 0.2), r"x: need x\[0\] < x\[1\]"),
        ("y", (0.3, -0.3), r"y: need y\[0\] < y\[1\]"),
        ("z", (0.0, 0.6), r"z\[1\] must lie in \[-0.5, 0.5\] m"),
        ("x", (-0.6, 0.1), r"x\[0\] must lie in \[-0.5, 0.5\] m"),
        ("mass", -0.1, r"mass must lie in \[0.0, 0.5\] kg"),
        ("mass", 0.6, r"mass must lie in \[0.0, 0.5\] kg"),
        ("mass", math.nan, r"mass must be finite"),
        ("mass", math.inf, r"mass must be finite"),
        ("x", (math.nan, 0.1), r"x\[0\] must be finite"),
        ("y", (0.0, math.inf), r"y\[1\] must be finite"),
        ("z", (0.0, 0.1, 0.2), r"z must be a pair"),
        ("x", (0.1,), r"x must be a pair"),
        ("y", 0.1, r"y must be a pair"),
    ],
)
def test_invalid_box_raises(field: str, value, match: str) -> None:
    kwargs = {**GOOD, field: value}
    with pytest.raises(ValueError, match=match):
        box_inertia(**kwargs)
    with pytest.raises(ValueError, match=match):
        BoxPayload(**kwargs)


def test_box_payload_frozen_and_normalised() -> None:
    p = BoxPayload(np.array([0, 0.1]), [0, 0.2], (0, 0.3), 0.5)
    assert p.x == (0.0, 0.1) and isinstance(p.y, tuple) and isinstance(p.mass, float)
    with pytest.raises(AttributeError):
        p.mass = 0.1  # type: ignore[misc]


def test_check_physical_rejects() -> None:
    with pytest.raises(ValueError, match="symmetric"):
        check_physical(np.array([[1.0, 0.1, 0], [0, 1, 0], [0, 0, 1]]))
    with pytest.raises(ValueError, match="positive definite"):
        check_physical(np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ValueError, match="triangle"):
        check_physical(np.diag([1.0, 1.0, 2.1]))
    with pytest.raises(ValueError, match="shape"):
        check_physical(np.eye(2))


# --- liquid payload --------------------------------------------------------------------------------


def test_liquid_at_t0_is_centred() -> None:
    liq = SIM4_LIQUID
    dJ, _ = liq.inertia(0.0)
    p, _ = liq.position(0.0)
    np.testing.assert_allclose(p, [0.0, 0.0, liq.height], atol=1e-15)
    expected = 0.4 * liq.mass * liq.radius**2 * np.eye(3) + liq.mass * liq.height**2 * np.diag([1, 1, 0])
    np.testing.assert_allclose(dJ, expected, rtol=0, atol=1e-15)
    assert dJ[0, 1] == 0.0 and dJ[1, 0] == 0.0


@pytest.mark.parametrize("t", [0.0, 0.37, 1.5, 4.0, 9.9])
def test_liquid_jdot_matches_finite_difference(t: float) -> None:
    liq = LiquidPayload(mass=0.4, r_max=0.3, tau=2.0, omega=3.0, phase=0.7, height=-0.1, radius=0.08)
    h = 1e-6
    _, dJ_dot = liq.inertia(t)
    if t == 0.0:  # the liquid starts at 0 and rests before: a one-sided second-order difference
        fd = (-3 * liq.inertia(t)[0] + 4 * liq.inertia(t + h)[0] - liq.inertia(t + 2 * h)[0]) / (2 * h)
    else:
        fd = (liq.inertia(t + h)[0] - liq.inertia(t - h)[0]) / (2 * h)
    np.testing.assert_allclose(dJ_dot, fd, rtol=0, atol=1e-8)
    np.testing.assert_array_equal(dJ_dot, dJ_dot.T)


@pytest.mark.parametrize("t0", [0.0, 0.37, 4.0, 9.9])
def test_liquid_phase_shift_agrees_with_direct_evaluation(t0: float) -> None:
    """The integrator shifts the liquid's phase by half physics steps over a control step (20 shifts of 0.5 ms)
    instead of evaluating tanh, cos and sin at each stage time: both give the same phase to round-off (the direct
    one's argument omega t + phase alone is rounded to about 1e-14 rad at t = 10 s)."""
    tau, omega, phase, d = 0.7, 5.0, 2.1, 5e-4
    shift = liquid_phase(d, tau, omega, 0.0)
    state = liquid_phase(t0, tau, omega, phase)
    for k in range(1, 21):
        state = liquid_phase_shift(*state, *shift)
        np.testing.assert_allclose(state, liquid_phase(t0 + k * d, tau, omega, phase), rtol=0, atol=1e-14)


def test_liquid_radius_monotone_and_bounded() -> None:
    liq = SIM4_LIQUID
    t = np.linspace(0.0, 30.0, 3001)
    p, _ = liq.position(t)
    r = np.hypot(p[:, 0], p[:, 1])
    assert np.all(np.diff(r) > 0) and r.max() <= liq.r_max
    dJ, _ = liq.inertia(t)  # DeltaJ_zz = sphere + m r^2 ties r(t) to the inertia itself
    np.testing.assert_allclose(dJ[:, 2, 2], 0.4 * liq.mass * liq.radius**2 + liq.mass * r**2, atol=1e-15)
    for J in (J0 + dJ)[::300]:
        assert_physical(J)


def test_liquid_batched_equals_loop() -> None:
    rng = np.random.default_rng(0)
    t = rng.uniform(0, 10, 5)
    params = {
        "mass": rng.uniform(0, 0.5, 5),
        "r_max": rng.uniform(0, 0.3, 5),
        "tau": rng.uniform(0.5, 6, 5),
        "omega": rng.uniform(-3, 3, 5),
        "phase": rng.uniform(-3, 3, 5),
        "height": rng.uniform(-0.1, 0.1, 5),
        "radius": rng.uniform(0, 0.1, 5),
    }
    dJ, dJ_dot = liquid_inertia(t, **params)
    assert dJ.shape == dJ_dot.shape == (5, 3, 3)
    for k in range(5):
        one = {name: float(v[k]) for name, v in params.items()}
        s, s_dot = liquid_inertia(float(t[k]), **one)
        assert s.shape == (3, 3)
        np.testing.assert_allclose(dJ[k], s, rtol=1e-14, atol=0)
        np.testing.assert_allclose(dJ_dot[k], s_dot, rtol=1e-14, atol=0)
        np.testing.assert_allclose(LiquidPayload(**one).inertia(float(t[k]))[0], s, rtol=1e-14)
    # parameters broadcast against a grid of times: (4, 1) x (5,) -> (4, 5, 3, 3)
    grid, _ = liquid_inertia(np.arange(4.0)[:, None], **params)
    assert grid.shape == (4, 5, 3, 3)


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("mass", 0.6, r"mass must lie in \[0.0, 0.5\] kg"),
        ("mass", -0.1, r"mass must lie in \[0.0, 0.5\] kg"),
        ("r_max", -0.01, r"r_max must lie in \[0"),
        ("r_max", 0.46, r"r_max must lie in \[0"),
        ("tau", 0.0, r"tau must be > 0"),
        ("height", 0.46, r"height must lie in"),
        ("radius", -0.01, r"radius must be >= 0"),
        ("omega", math.nan, r"omega must be finite"),
        ("phase", math.inf, r"phase must be finite"),
        ("tau", math.inf, r"tau must be finite"),
    ],
)
def test_invalid_liquid_raises(field: str, value: float, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        LiquidPayload(**{field: value})
