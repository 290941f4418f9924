"""Tests for quad_env.references: sum-of-sines references and the desired body rates of eq 41."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quad_env import references, so3
from quad_env.references import (
    SumOfSines,
    desired_body_rates,
    paper_tracking,
    pitch_through_90,
    random_smooth,
    sinusoid,
    sum_of_sines,
    through_pi,
)

H = 1e-5
TIMES = (0.0, 0.37, 1.9, 4.2, 11.3)


def _refs() -> dict[str, SumOfSines]:
    return {
        "sinusoid": sinusoid((0.1, -0.2, 0.3), (0.4, 0.5, 0.6), (1.1, 0.7, 2.3), (0.0, 1.0, 2.0), n=2),
        "paper_tracking": paper_tracking(n=3),
        "pitch_through_90": pitch_through_90(n=2),
        "through_pi": through_pi(),
        "through_pi_x": through_pi(axis=(1.0, 0.0, 0.0), amplitude=1.0, omega=2.0),
        "random_smooth": random_smooth(np.random.default_rng(1234), n=4, num_terms=3),
    }


REFS = _refs()


@pytest.mark.parametrize("name", REFS)
@pytest.mark.parametrize("t", TIMES)
def test_derivatives_match_finite_differences(name: str, t: float) -> None:
    ref = REFS[name]
    zeta, zeta_dot, zeta_ddot = ref(t)
    assert zeta.shape == zeta_dot.shape == zeta_ddot.shape == (ref.num, 3)
    zp, zdp, _ = ref(t + H)
    zm, zdm, _ = ref(t - H)
    np.testing.assert_allclose(zeta_dot, (zp - zm) / (2 * H), rtol=0, atol=1e-7)
    np.testing.assert_allclose(zeta_ddot, (zdp - zdm) / (2 * H), rtol=0, atol=1e-7)


def test_sum_of_sines_broadcasts_time() -> None:
    ref = REFS["random_smooth"]
    t = np.array([0.0, 0.5, 1.0, 2.0])
    batched = ref(t)
    for i in range(ref.num):
        single = sum_of_sines(t[i], ref.offset, ref.amplitude, ref.omega, ref.phase)
        for b, s in zip(batched, single, strict=True):
            np.testing.assert_array_equal(b[i], s[i])


def _body_rate_fd(ref: SumOfSines, t: float) -> np.ndarray:
    """vee(R^T dR/dt) by central differences of so3.exp(zeta_d(t)): eq 41 without Jr."""
    R = so3.exp(ref(t)[0])
    dR = (so3.exp(ref(t + H)[0]) - so3.exp(ref(t - H)[0])) / (2 * H)
    W = np.swapaxes(R, -1, -2) @ dR
    return so3.vee(0.5 * (W - np.swapaxes(W, -1, -2)))


BODY_RATE_CASES = [
    ("paper_tracking", 0.0),  # zeta_d = 0 exactly
    ("paper_tracking", 1e-7),  # |zeta_d| tiny
    ("paper_tracking", 2.5),
    ("sinusoid", 0.8),
    ("pitch_through_90", 0.0),
    ("pitch_through_90", 3.3),
    ("through_pi", 0.0),  # |zeta_d| = pi exactly
    ("through_pi", 2.0),
    ("through_pi", np.pi),  # |zeta_d| = pi again, decreasing
    ("through_pi_x", 1.3),
    ("random_smooth", 0.6),
    ("random_smooth", 7.7),
]


@pytest.mark.parametrize(("name", "t"), BODY_RATE_CASES)
def test_desired_body_rates(name: str, t: float) -> None:
    ref = REFS[name]
    omega_d, omega_d_dot = desired_body_rates(*ref(t))
    assert omega_d.shape == omega_d_dot.shape == (ref.num, 3)
    np.testing.assert_allclose(omega_d, _body_rate_fd(ref, t), rtol=0, atol=1e-7)
    omega_p, _ = desired_body_rates(*ref(t + H))
    omega_m, _ = desired_body_rates(*ref(t - H))
    np.testing.assert_allclose(omega_d_dot, (omega_p - omega_m) / (2 * H), rtol=0, atol=1e-6)


def test_desired_body_rates_near_pi_checked() -> None:
    zeta = np.linalg.norm(REFS["through_pi"](np.array([0.0, 1.0, 2.0, np.pi]))[0], axis=-1)
    assert np.min(np.abs(zeta - np.pi)) < 1e-12  # the cases above really include |zeta_d| = pi


def test_paper_tracking_initial_rate_and_error() -> None:
    zeta, zeta_dot, _ = paper_tracking()(0.0)
    np.testing.assert_array_equal(zeta, 0.0)
    np.testing.assert_allclose(np.linalg.norm(zeta_dot), 0.5, rtol=1e-15)
    peak = 0.5 / (8.0 * np.e)  # critically damped peak, see the docstring
    error_function = 2.0 - 2.0 * np.cos(peak / 2)
    assert 0.0225 < peak < 0.0235 and 1.25e-4 < error_function < 1.4e-4


def test_pitch_through_90_crosses() -> None:
    ref = pitch_through_90(amplitude=0.3, omega=1.0)
    pitch = ref(np.linspace(0.0, 2 * np.pi, 201))[0][:, 1]
    assert pitch.min() < np.pi / 2 < pitch.max()
    np.testing.assert_allclose([pitch.min(), pitch.max()], [np.pi / 2 - 0.3, np.pi / 2 + 0.3], atol=1e-3)
    zeta0 = ref(0.0)[0][0]
    np.testing.assert_allclose(zeta0, [0.0, np.pi / 2, 0.0], atol=1e-15)


def test_through_pi_crosses() -> None:
    ref = through_pi()
    zeta = ref(np.linspace(0.0, 2 * np.pi, 201))[0]
    norm = np.linalg.norm(zeta, axis=-1)
    assert norm.min() < np.pi - 0.3 and norm.max() > np.pi + 0.3
    np.testing.assert_allclose(zeta / norm[:, None], np.full((201, 3), 1 / np.sqrt(3)), atol=1e-15)


def test_random_smooth_reproducible() -> None:
    a = random_smooth(np.random.default_rng(7), n=5)
    b = random_smooth(np.random.default_rng(7), n=5)
    c = random_smooth(np.random.default_rng(8), n=5)
    for name in ("offset", "amplitude", "omega", "phase"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
        assert not np.array_equal(getattr(a, name), getattr(c, name))


def test_random_smooth_draws_as_four_uniform_calls() -> None:
    """The documented distributions, drawn in order: offsets, frequencies, phases, raw amplitudes."""
    scale = np.array([1.0, 0.5, 0.2])
    ref = random_smooth(np.random.default_rng(3), 4, num_terms=2, max_angle=0.8, omega_range=(0.2, 3.0),
                        axis_scale=scale)  # fmt: skip
    rng = np.random.default_rng(3)
    np.testing.assert_array_equal(ref.offset, rng.uniform(-0.4, 0.4, size=(4, 3)) * scale)
    np.testing.assert_array_equal(ref.omega, rng.uniform(0.2, 3.0, size=(4, 3, 2)))
    np.testing.assert_array_equal(ref.phase, rng.uniform(0.0, 2 * np.pi, size=(4, 3, 2)))
    raw = rng.uniform(-1.0, 1.0, size=(4, 3, 2)) * scale[:, None]
    per_env = ref.amplitude / raw  # one scale factor per env
    np.testing.assert_allclose(per_env, per_env[:, :1, :1] * np.ones_like(per_env), rtol=1e-14)


def test_random_smooth_time_offset_is_the_next_draw() -> None:
    args = references._random_smooth_args(2, 3, 0.8, 1.5, (0.2, 3.0), (1.0, 1.0, 1.0))
    shifted = references.random_smooth_many([np.random.default_rng(5)], *args, time_offset=(1.0, 4.0))
    rng = np.random.default_rng(5)
    expected = references.random_smooth_many([rng], *args).shifted(1.0 + 3.0 * rng.random())
    for name in ("offset", "amplitude", "omega", "phase"):
        np.testing.assert_array_equal(getattr(shifted, name), getattr(expected, name))
        assert not getattr(shifted, name).flags.writeable


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    num_terms=st.integers(1, 5),
    max_angle=st.floats(0.05, 3.0),
    max_rate=st.floats(0.05, 5.0),
    omega_lo=st.floats(0.0, 3.0),
    omega_span=st.floats(0.0, 3.0),
)
def test_random_smooth_bounds(
    seed: int, num_terms: int, max_angle: float, max_rate: float, omega_lo: float, omega_span: float
) -> None:
    omega_range = (omega_lo, omega_lo + omega_span)
    ref = random_smooth(np.random.default_rng(seed), 6, num_terms, max_angle, max_rate, omega_range)
    assert ref.amplitude.shape == (6, 3, num_terms)
    assert np.all(ref.max_rate() <= max_rate * (1 + 1e-12))
    assert np.all((ref.omega >= omega_range[0]) & (ref.omega <= omega_range[1]))
    assert np.all(np.abs(ref.offset) <= max_angle / 2)
    assert np.all(np.abs(ref.offset) + np.abs(ref.amplitude).sum(-1) <= max_angle * (1 + 1e-12))
    for t in np.linspace(0.0, 20.0, 81):
        zeta, zeta_dot, _ = ref(t)
        assert np.all(np.linalg.norm(zeta_dot, axis=-1) <= max_rate * (1 + 1e-12))
        assert np.all(np.abs(zeta) <= max_angle * (1 + 1e-12))


def test_random_smooth_constant_frequencies_zero() -> None:
    ref = random_smooth(np.random.default_rng(3), n=3, omega_range=(0.0, 0.0))  # rate 0: angle bound only
    np.testing.assert_array_equal(ref.max_rate(), 0.0)
    slack = np.min(0.8 - np.abs(ref.offset) - np.abs(ref.amplitude).sum(-1), axis=-1)
    np.testing.assert_allclose(slack, 0.0, atol=1e-12)


def test_random_smooth_default_bounds_active() -> None:
    ref = random_smooth(np.random.default_rng(0), n=64)
    # one of the two bounds is tight in every env (the amplitudes are as large as allowed)
    angle_slack = np.min(0.8 - np.abs(ref.offset) - np.abs(ref.amplitude).sum(-1), axis=-1)
    rate_slack = 1.5 - ref.max_rate()
    np.testing.assert_allclose(np.minimum(angle_slack, rate_slack), 0.0, atol=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "word"),
    [
        ({"n": 0}, "n"),
        ({"n": 2.0}, "n"),
        ({"n": 2, "num_terms": 0}, "num_terms"),
        ({"n": 2, "max_angle": 0.0}, "max_angle"),
        ({"n": 2, "max_angle": np.inf}, "max_angle"),
        ({"n": 2, "max_rate": -1.0}, "max_rate"),
        ({"n": 2, "omega_range": (2.0, 1.0)}, "omega_range"),
        ({"n": 2, "omega_range": (-1.0, 1.0)}, "omega_range"),
    ],
)
def test_random_smooth_validation(kwargs: dict, word: str) -> None:
    with pytest.raises(ValueError, match=word):
        random_smooth(np.random.default_rng(0), **kwargs)


def test_random_smooth_requires_generator() -> None:
    with pytest.raises(TypeError, match="rng"):
        random_smooth(np.random.RandomState(0), n=2)  # noqa: NPY002


def _valid(n: int = 2, k: int = 3) -> dict[str, np.ndarray]:
    return {
        "offset": np.zeros((n, 3)),
        "amplitude": np.ones((n, 3, k)),
        "omega": np.ones((n, 3, k)),
        "phase": np.zeros((n, 3, k)),
    }


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("offset", np.zeros((2, 2))),
        ("offset", np.zeros(3)),
        ("amplitude", np.ones((3, 3, 3))),
        ("amplitude", np.ones((2, 3))),
        ("omega", np.ones((2, 3, 2))),
        ("phase", np.zeros((2, 3, 4))),
        ("offset", np.array([[0.0, np.nan, 0.0]] * 2)),
        ("amplitude", np.full((2, 3, 3), np.inf)),
        ("omega", np.full((2, 3, 3), -1.0)),
        ("phase", np.full((2, 3, 3), np.nan)),
        ("omega", [[1.0, 2.0], [3.0]]),
    ],
)
def test_sum_of_sines_validation(field: str, value: object) -> None:
    kwargs = _valid()
    kwargs[field] = value
    with pytest.raises(ValueError, match=field):
        SumOfSines(**kwargs)


def test_constructor_validation() -> None:
    with pytest.raises(ValueError, match="offset"):
        sinusoid((0.0, 0.0), 0.1, 1.0)
    with pytest.raises(ValueError, match="n"):
        paper_tracking(n=0)
    with pytest.raises(ValueError, match="axis"):
        through_pi(axis=(0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="amplitude"):
        through_pi(amplitude=4.0)
    with pytest.raises(ValueError, match="omega"):
        through_pi(omega=0.0)


def test_fields_are_readonly_copies() -> None:
    kwargs = _valid()
    ref = SumOfSines(**kwargs)
    kwargs["offset"][0, 0] = 5.0
    assert ref.offset[0, 0] == 0.0
    with pytest.raises(ValueError):
        ref.offset[0, 0] = 1.0
    assert ref.offset.dtype == np.float64 and ref.num == 2


def test_stack_and_take() -> None:
    a, b = paper_tracking(n=2), REFS["random_smooth"]
    s = SumOfSines.stack([a, b])
    assert s.num == 6 and s.amplitude.shape == (6, 3, 3) and s.omega.shape == s.phase.shape == (6, 3, 3)
    np.testing.assert_array_equal(s.amplitude[:2, :, 1:], 0.0)
    np.testing.assert_array_equal(s.max_rate(), np.concatenate([a.max_rate(), b.max_rate()]))
    t = np.linspace(0.0, 3.0, 6)
    for got, want_a, want_b in zip(s(t), a(t[:2]), b(t[2:]), strict=True):
        np.testing.assert_allclose(got, np.concatenate([want_a, want_b]), rtol=0, atol=1e-15)

    sub = s.take([5, 0])
    assert sub.num == 2 and sub.amplitude.shape == (2, 3, 3)
    np.testing.assert_array_equal(sub.offset, s.offset[[5, 0]])
    np.testing.assert_array_equal(sub(1.0)[1], s(1.0)[1][[5, 0]])
    assert s.take(3).num == 1
    assert s.take(np.arange(6) % 2 == 0).num == 3
    with pytest.raises(ValueError, match="refs"):
        SumOfSines.stack([])
