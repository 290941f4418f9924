"""Axioms of the SO(3) toolbox over batch shapes (), (1,) and (3, 2), with samples near 0 and near pi."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

from quad_env import so3
from quad_env.sim import so3 as sim_so3
from quad_env.sim.jit import compiled_entry

BATCH_SHAPES = [(), (1,), (3, 2)]
settings.register_profile("quad_env", max_examples=60, deadline=None)
settings.load_profile("quad_env")


def vectors(shape, max_norm):
    """Random vectors of the given batch shape with norms up to max_norm, including tiny and extreme ones."""
    directions = arrays(np.float64, shape + (3,), elements=st.floats(-1, 1)).filter(
        lambda a: np.all(np.linalg.norm(a, axis=-1) > 1e-3)
    )
    norms = arrays(
        np.float64,
        shape,
        elements=st.one_of(
            st.floats(0, max_norm),
            st.sampled_from([0.0, 1e-9, 1e-5, so3.SERIES_THRESHOLD, np.pi - 1e-9]),
        ),
    ).map(lambda n: np.minimum(n, max_norm))
    return st.tuples(directions, norms).map(
        lambda dn: dn[0] / np.linalg.norm(dn[0], axis=-1, keepdims=True) * dn[1][..., None]
    )


def rotations(shape):
    return vectors(shape, np.pi).map(so3.exp)


@pytest.mark.parametrize("shape", BATCH_SHAPES)
@given(data=st.data())
def test_vee_inverts_hat_and_hat_is_cross(shape, data):
    w = data.draw(vectors(shape, 10.0))
    v = data.draw(vectors(shape, 10.0))
    np.testing.assert_array_equal(so3.vee(so3.hat(w)), w)
    np.testing.assert_allclose((so3.hat(w) @ v[..., None])[..., 0], np.cross(w, v), atol=1e-12)
    assert so3.hat(w).shape == shape + (3, 3)


@pytest.mark.parametrize("shape", BATCH_SHAPES)
@given(data=st.data())
def test_exp_is_a_rotation(shape, data):
    R = so3.exp(data.draw(vectors(shape, 3 * np.pi)))
    assert R.shape == shape + (3, 3)
    np.testing.assert_allclose(np.swapaxes(R, -1, -2) @ R, np.broadcast_to(np.eye(3), R.shape), atol=1e-14)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-14)


@pytest.mark.parametrize("shape", BATCH_SHAPES)
@given(data=st.data())
def test_log_inverts_exp_below_pi(shape, data):
    z = data.draw(vectors(shape, np.pi - 1e-9))
    np.testing.assert_allclose(so3.log(so3.exp(z)), z, atol=1e-12, rtol=0)


@pytest.mark.parametrize("shape", BATCH_SHAPES)
@given(data=st.data())
def test_exp_inverts_log(shape, data):
    R = data.draw(rotations(shape))
    np.testing.assert_allclose(so3.exp(so3.log(R)), R, atol=1e-14)


def test_exp_log_match_scipy():
    z = np.random.default_rng(0).normal(size=(500, 3)) * 1.5
    np.testing.assert_allclose(so3.exp(z), Rotation.from_rotvec(z).as_matrix(), atol=1e-14)
    R = Rotation.from_rotvec(z).as_matrix()
    np.testing.assert_allclose(so3.exp(so3.log(R)), R, atol=1e-14)


@pytest.mark.parametrize("theta", [0.0, 1e-12, 1e-9, 1e-7, 0.1, 1.0, np.pi - 1e-6, np.pi - 1e-9])
def test_log_accurate_near_zero_and_pi(theta):
    axis = np.array([0.3, -0.8, 0.52])
    axis /= np.linalg.norm(axis)
    z = theta * axis
    np.testing.assert_allclose(so3.log(so3.exp(z)), z, atol=1e-14 if theta < 1 else 1e-13, rtol=1e-13)
    np.testing.assert_allclose(so3.angle(so3.exp(z)), theta, atol=1e-15, rtol=1e-13)


def test_log_at_exactly_pi_is_a_valid_coordinate():
    for axis in np.eye(3):
        R = so3.exp(np.pi * axis)
        z = so3.log(R)
        np.testing.assert_allclose(np.linalg.norm(z), np.pi, atol=1e-15)
        np.testing.assert_allclose(so3.exp(z), R, atol=1e-15)


def test_nearest_branch_log_is_continuous_through_pi_and_beyond():
    axis = np.array([1.0, 2.0, -2.0]) / 3.0
    thetas = np.linspace(0.0, 3 * np.pi, 3001)
    R = so3.exp(thetas[:, None] * axis)
    z = np.zeros(3)
    out = []
    for Ri in R:  # track along the path, each step near the previous value
        z = so3.log(Ri, near=z)
        out.append(z)
    out = np.array(out)
    np.testing.assert_allclose(out, thetas[:, None] * axis, atol=1e-12)
    # Principal log jumps at pi; the nearest-branch one never jumps by more than the path step.
    assert np.max(np.linalg.norm(np.diff(out, axis=0), axis=1)) < 1.01 * (thetas[1] - thetas[0])
    assert np.max(np.linalg.norm(np.diff(so3.log(R), axis=0), axis=1)) > 6.0


@given(vectors((4,), 3 * np.pi), vectors((4,), 3 * np.pi))
def test_nearest_branch_is_nearest_and_same_rotation(z, near):
    R = so3.exp(z)
    zn = so3.log(R, near=near)
    np.testing.assert_allclose(so3.exp(zn), R, atol=1e-12)
    principal = so3.log(R)
    theta = np.linalg.norm(principal, axis=-1, keepdims=True)
    axis = principal / np.where(theta > 0, theta, 1.0)
    for k in range(-3, 4):  # no other coordinate of the same rotation is closer
        cand = principal + 2 * np.pi * k * axis
        keep = theta[:, 0] > 1e-9
        assert np.all(np.linalg.norm(zn - near, axis=-1)[keep] <= np.linalg.norm(cand - near, axis=-1)[keep] + 1e-9)


@pytest.mark.parametrize("shape", BATCH_SHAPES)
@given(data=st.data())
def test_right_jacobian_times_inverse_is_identity(shape, data):
    z = data.draw(vectors(shape, 2 * np.pi - 0.1))
    eye = np.broadcast_to(np.eye(3), shape + (3, 3))
    np.testing.assert_allclose(so3.right_jacobian(z) @ so3.right_jacobian_inv(z), eye, atol=1e-11)
    np.testing.assert_allclose(so3.right_jacobian_inv(z) @ so3.right_jacobian(z), eye, atol=1e-11)


def _curve(t):
    """A smooth curve in exponential coordinates, |zeta| between ~0 and ~4."""
    return np.stack([0.9 * np.sin(t) + 1.1, 0.7 * np.cos(1.3 * t), 2.0 * np.sin(0.5 * t)], axis=-1)


@pytest.mark.parametrize("t", [0.0, 0.4, 1.7, 3.0, 5.5])
def test_right_jacobian_is_the_body_rate_map(t):
    """R^T dR/dt == hat(Jr(zeta) dzeta/dt), by central differences of exp along a curve (eq 41)."""
    h = 1e-6
    z = _curve(t)
    zd = (_curve(t + h) - _curve(t - h)) / (2 * h)
    Rdot = (so3.exp(_curve(t + h)) - so3.exp(_curve(t - h))) / (2 * h)
    Omega = so3.vee(so3.exp(z).T @ Rdot)
    np.testing.assert_allclose(Omega, so3.right_jacobian(z) @ zd, atol=1e-8)
    # The kinematics (eq 14) is the inverse map.
    np.testing.assert_allclose(so3.right_jacobian_inv(z) @ Omega, zd, atol=1e-8)


@pytest.mark.parametrize("scale", [1e-9, 1e-3, 0.5, so3.SERIES_THRESHOLD / 2.0, 1.0, 2.5])
def test_right_jacobian_dot_matches_finite_differences(scale):
    rng = np.random.default_rng(1)
    z0 = rng.normal(size=(8, 3))
    z0 *= scale / np.linalg.norm(z0, axis=-1, keepdims=True)
    zd = rng.normal(size=(8, 3))
    h = 1e-6
    fd = (so3.right_jacobian(z0 + h * zd) - so3.right_jacobian(z0 - h * zd)) / (2 * h)
    np.testing.assert_allclose(so3.right_jacobian_dot(z0, zd), fd, atol=1e-8)


def test_series_and_closed_forms_agree_at_the_thresholds():
    axis = np.array([0.6, 0.0, 0.8])
    zd = np.array([0.2, -1.0, 0.4])
    for threshold in [so3.SERIES_THRESHOLD, 0.1]:
        below, above = (threshold - 1e-12) * axis, (threshold + 1e-12) * axis
        for f in (so3.exp, so3.right_jacobian, so3.right_jacobian_inv):
            np.testing.assert_allclose(f(below), f(above), atol=1e-13)
        np.testing.assert_allclose(so3.right_jacobian_dot(below, zd), so3.right_jacobian_dot(above, zd), atol=1e-13)


def test_compiled_entry_runs_the_dispatchers_code():
    z = np.array([[0.3, -0.2, 0.1], [1e-9, 2.0, -0.5]])
    expected = sim_so3.exp_batch(z)
    before = len(sim_so3.exp_batch.overloads)
    entry = compiled_entry(sim_so3.exp_batch, (z,))
    np.testing.assert_array_equal(entry(z), expected)
    assert len(sim_so3.exp_batch.overloads) == before  # no second compilation for the same types


def test_nearest_branch_of_a_tiny_rotation_is_the_same_rotation():
    """|zeta| ~ 1e-159: the squares of the axis underflow unless it is rescaled, and a branch 2 pi away is off."""
    z = np.full((1, 3), 2.40697176e-159)
    zn = so3.log(so3.exp(z), near=np.full((1, 3), 2.30940108))
    np.testing.assert_allclose(np.linalg.norm(zn), 2 * np.pi, rtol=1e-15)
    np.testing.assert_allclose(so3.exp(zn), so3.exp(z), atol=1e-15)
