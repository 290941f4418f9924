"""The optional parts of a structured residual: the disturbance observer's multipliers (``observer_range``), an
added torque (``torque_scale``) and actions in the history (``history_actions``).

Each is checked against its formula by hand, and at zero residual the action is the base's bit for bit.
"""

from __future__ import annotations

import numpy as np
import pytest

from baselines.integral import DisturbanceObserver
from baselines.pd_compensator import PDCompensator
from quad_env.residual import ResidualOptions
from quad_env.wrappers import ResidualTransform

J = np.diag([0.082, 0.0845, 0.1377])
DT = 0.01


def random_obs(rng: np.random.Generator, n: int) -> np.ndarray:
    zeta_d = rng.uniform(-1.0, 1.0, (n, 3))
    Omega_d = rng.uniform(-2.0, 2.0, (n, 3))
    parts = [zeta_d + rng.uniform(-0.3, 0.3, (n, 3)), Omega_d + rng.uniform(-1, 1, (n, 3)), zeta_d, Omega_d]
    return np.concatenate([*parts, rng.uniform(-3.0, 3.0, (n, 3))], axis=1)


def observer_base() -> PDCompensator:
    return PDCompensator(J, max_torque=2.0, dt=DT, eta=12.0, xi=2.0, observer_bandwidth=8.0,
                         observer_bound=[0.5, 0.4, 0.01])  # fmt: skip


def test_layout_and_action_dim():
    assert ResidualOptions(mode="structured").structured_layout() == {"gain_scale": slice(0, 6),
                                                                      "inertia_scale": slice(6, 9)}  # fmt: skip
    full = ResidualOptions(mode="structured", observer_range=3.0, torque_scale=0.1)
    assert full.structured_layout() == {"gain_scale": slice(0, 6), "inertia_scale": slice(6, 9),
                                        "observer_scale": slice(9, 13), "torque": slice(13, 16)}  # fmt: skip
    assert full.action_dim == 16
    assert ResidualOptions(mode="structured", torque_scale=0.1).structured_layout()["torque"] == slice(9, 12)
    assert ResidualOptions().action_dim == 3


@pytest.mark.parametrize(
    "options, words",
    [
        ({"observer_range": 2.0}, "mode 'structured' only"),
        ({"torque_scale": 0.2}, "mode 'structured' only"),
        ({"mode": "structured", "observer_range": 0.5}, "observer_range"),
        ({"mode": "structured", "torque_scale": 1.5}, "torque_scale"),
        ({"history_actions": True}, "history >= 1"),
    ],
)
def test_bad_options_name_the_field(options, words):
    with pytest.raises(ValueError, match=words):
        ResidualOptions.of(options)


def test_observer_range_needs_an_observer():
    with pytest.raises(ValueError, match="observer_range=2.0 needs a base with a disturbance observer"):
        ResidualTransform(PDCompensator(J, dt=DT), mode="structured", observer_range=2.0)


def test_zero_residual_is_the_base_bit_for_bit():
    rng = np.random.default_rng(3)
    base, twin = observer_base(), observer_base()
    t = ResidualTransform(base, mode="structured", observer_range=3.0, torque_scale=0.2, history=4,
                          history_actions=True)  # fmt: skip
    obs = random_obs(rng, 5)
    t.start(obs)
    twin.reset(5)
    for _ in range(6):
        action = t.combine(np.zeros((5, 16)))
        np.testing.assert_array_equal(action, np.clip(twin(obs), -1.0, 1.0))
        obs = random_obs(rng, 5)
        t.advance(obs)


def test_observer_scale_is_a_rescaled_observer():
    """Scaling the bandwidth by c and the bounds by b on every step is the observer built with bandwidth c w_d
    and bound b * bound."""
    rng = np.random.default_rng(4)
    scale = np.array([[2.0, 0.5, 1.0, 3.0], [0.25, 2.0, 2.0, 2.0]])
    scaled = DisturbanceObserver(8.0, np.array([0.5, 0.4, 0.01]), DT)
    rebuilt = [DisturbanceObserver(8.0 * s[0], np.array([0.5, 0.4, 0.01]) * s[1:], DT) for s in scale]
    scaled.reset(2)
    for o in rebuilt:
        o.reset(1)
    for _ in range(5):
        Omega, torque = rng.uniform(-2, 2, (2, 3)), rng.uniform(-0.3, 0.3, (2, 3))
        d = scaled.update(J, Omega, scale)
        for k, o in enumerate(rebuilt):
            np.testing.assert_allclose(d[k], o.update(J, Omega[k : k + 1])[0], rtol=1e-12, atol=1e-15)
            o.record(torque[k : k + 1])
        scaled.record(torque)


def test_parts_reach_the_base_and_the_torque_adds():
    """The observer's multipliers are exp(ln(observer_range) r[9:13]); the torque part adds torque_scale * r."""
    rng = np.random.default_rng(5)
    base, twin = observer_base(), observer_base()
    t = ResidualTransform(base, mode="structured", observer_range=4.0, torque_scale=0.1)
    obs = random_obs(rng, 3)
    t.start(obs)
    twin.reset(3)
    r = rng.uniform(-1, 1, (3, 16))
    r[0, 13:] = 5.0  # clipped to 1
    action = t.combine(r)
    g, s = np.exp(np.log(2.0) * r[:, :6]), np.exp(np.log(1.5) * r[:, 6:9])
    o = np.exp(np.log(4.0) * r[:, 9:13])
    np.testing.assert_allclose(t.observer_scale, o, rtol=1e-14)
    torque = 0.1 * np.clip(r[:, 13:], -1.0, 1.0)
    np.testing.assert_allclose(torque[0], 0.1)
    expected = np.clip(twin.structured(obs, g, s, observer_scale=o) + torque, -1.0, 1.0)
    np.testing.assert_allclose(action, expected, rtol=1e-13, atol=1e-15)


def test_history_holds_the_applied_actions():
    rng = np.random.default_rng(6)
    t = ResidualTransform(observer_base(), mode="structured", history=2, history_actions=True)
    obs = random_obs(rng, 2)
    ext = t.start(obs)
    assert ext.shape == (2, 15 + 2 * 9) and np.all(ext[:, 15:] == 0)
    a0 = t.combine(rng.uniform(-1, 1, (2, 9)))
    obs1 = random_obs(rng, 2)
    ext = t.advance(obs1)[0]
    err0 = np.concatenate([obs[:, 0:3] - obs[:, 6:9], obs[:, 3:6] - obs[:, 9:12]], axis=1)
    np.testing.assert_allclose(ext[:, 15:21], err0, atol=1e-6)
    np.testing.assert_allclose(ext[:, 21:24], a0, rtol=1e-6)
    np.testing.assert_array_equal(ext[:, 24:], 0.0)
    a1 = t.combine(rng.uniform(-1, 1, (2, 9)))
    ext = t.advance(random_obs(rng, 2), new_episode=np.array([True, False]))[0]
    np.testing.assert_array_equal(ext[0, 15:], 0.0)  # a new episode forgets
    np.testing.assert_allclose(ext[1, 21:24], a1[1], rtol=1e-6)
    np.testing.assert_allclose(ext[1, 30:33], a0[1], rtol=1e-6)
    space = t.observation_space(__import__("gymnasium").spaces.Box(-10, 10, (15,), np.float32))
    assert space.shape == (33,) and space.low[21] == -1 and space.high[23] == 1


def test_blocks_pass_each_controller_its_rows_of_the_observer_multipliers():
    from baselines.base import ControllerBlocks

    rng = np.random.default_rng(7)
    a, b = observer_base(), PDCompensator(J * 1.2, max_torque=2.0, dt=DT, observer_bandwidth=4.0)
    alone = [observer_base(), PDCompensator(J * 1.2, max_torque=2.0, dt=DT, observer_bandwidth=4.0)]
    blocks = ControllerBlocks([a, b], [2, 3])
    assert blocks.has_observer and not ControllerBlocks([a, PDCompensator(J, dt=DT)], [2, 3]).has_observer
    blocks.reset(5)
    for c, n in zip(alone, (2, 3), strict=True):
        c.reset(n)
    for _ in range(3):
        obs, g, s = random_obs(rng, 5), rng.uniform(0.5, 2, (5, 6)), rng.uniform(0.7, 1.4, (5, 3))
        o = rng.uniform(0.3, 3, (5, 4))
        got = blocks.structured(obs, g, s, o)
        want = np.concatenate([alone[0].structured(obs[:2], g[:2], s[:2], o[:2]),
                               alone[1].structured(obs[2:], g[2:], s[2:], o[2:])])  # fmt: skip
        np.testing.assert_array_equal(got, want)
    with pytest.raises(ValueError, match="observer_scale: PDCompensator has no disturbance observer"):
        PDCompensator(J, dt=DT).structured(random_obs(rng, 2), np.ones(6), np.ones(3), np.ones(4))


def test_the_observer_multipliers_reach_the_law():
    """A structured step with observer multipliers is the law of a controller built with the scaled bandwidth and
    bound (the observer's estimate is subtracted from the torque), not the unscaled one."""
    rng = np.random.default_rng(8)
    scale = np.array([[2.0, 0.5, 1.5, 1.0]])
    scaled, unscaled = observer_base(), observer_base()
    rebuilt = PDCompensator(J, max_torque=2.0, dt=DT, eta=12.0, xi=2.0, observer_bandwidth=16.0,
                            observer_bound=[0.25, 0.6, 0.01])  # fmt: skip
    for c in (scaled, unscaled, rebuilt):
        c.reset(1)
    differs = False
    for _ in range(4):
        obs = random_obs(rng, 1)
        got = scaled.structured(obs, np.ones(6), np.ones(3), scale)
        np.testing.assert_allclose(got, rebuilt(obs), rtol=1e-12, atol=1e-15)
        differs |= not np.allclose(got, unscaled.structured(obs, np.ones(6), np.ones(3)))
    assert differs
