"""Structured residuals: per-axis gain and inertia multipliers on the base controller's law.

``baselines.base.Controller.structured`` (PD compensator, scheduled PD, geometric controller) and the
``mode="structured"`` of ``quad_env.wrappers.ResidualTransform`` / ``ResidualActionWrapper`` / ``ResidualWrapper``.
The formulas are recomputed here by hand (from ``baselines.pd_compensator.gains`` and the geometric law of Lee et al.).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

from baselines.adaptive import AdaptiveGeometric
from baselines.base import scaled_inertia
from baselines.euler_pd import EulerPD
from baselines.geometric import GeometricLee
from baselines.pd_compensator import PDCompensator, gains
from baselines.scheduled import ScheduledPD
from quad_env.so3 import exp, hat, vee
from quad_env.vector_env import QuadSO3TrackVectorEnv
from quad_env.wrappers import ResidualActionWrapper, ResidualTransform, ResidualWrapper, base_reset_hook

ENV_ID = "QuadSO3Track-Realistic-v0"
# a full (non-diagonal) SPD inertia, so that row / column and S J S / diagonal-only mix-ups show
J_TEST = np.array([[0.082, 0.004, -0.003], [0.004, 0.0845, 0.002], [-0.003, 0.002, 0.1377]])
BIG = 1e6  # max_torque: no saturation in the formula tests

OPTIONS = [
    {},
    {"ki": 4.0},
    {"observer_bandwidth": 4.0},
    {"ki": 4.0, "observer_bandwidth": 6.0, "attitude_filter": {"kind": "complementary"}},
]


def vector_env(n: int = 4, steps: int = 20) -> QuadSO3TrackVectorEnv:
    return QuadSO3TrackVectorEnv(
        num_envs=n, task="full", autoreset_mode=AutoresetMode.SAME_STEP, max_episode_steps=steps
    )


def random_obs(rng: np.random.Generator, n: int) -> np.ndarray:
    """Observations ``(n, 15)`` float64 with errors of a few tenths (zeta near zeta_d's branch)."""
    zeta_d = rng.uniform(-1.0, 1.0, (n, 3))
    zeta = zeta_d + rng.uniform(-0.3, 0.3, (n, 3))
    Omega_d = rng.uniform(-2.0, 2.0, (n, 3))
    Omega = Omega_d + rng.uniform(-1.0, 1.0, (n, 3))
    Omega_d_dot = rng.uniform(-3.0, 3.0, (n, 3))
    return np.concatenate([zeta, Omega, zeta_d, Omega_d, Omega_d_dot], axis=1)


def parts(obs: np.ndarray) -> tuple[np.ndarray, ...]:
    return obs[:, 0:3], obs[:, 3:6], obs[:, 6:9], obs[:, 9:12], obs[:, 12:15]


def rows_by_hand(obs, J, inertia_scale):
    """Per env: its observation's parts and the scaled inertia ``Js = S J S``, ``S = diag(sqrt(inertia_scale))``."""
    for k in range(obs.shape[0]):
        S = np.diag(np.sqrt(inertia_scale[k]))
        yield k, tuple(p[k] for p in parts(obs)), S @ J @ S


def pd_by_hand(obs, J, eta, xi, gain_scale, inertia_scale) -> np.ndarray:
    """tau = Js dW_d + W x Js W - diag(g_p) Kp(Js) ze - diag(g_d) Kd(Js) We, Js = S J S, per env with matrices."""
    out = []
    for k, (zeta, W, zeta_d, W_d, W_d_dot), Js in rows_by_hand(obs, J, inertia_scale):
        Kp, Kd = gains(zeta_d[None], W_d[None], Js, eta, xi)
        Kp, Kd = np.diag(gain_scale[k, :3]) @ Kp[0], np.diag(gain_scale[k, 3:]) @ Kd[0]
        out.append(Js @ W_d_dot + np.cross(W, Js @ W) - Kp @ (zeta - zeta_d) - Kd @ (W - W_d))
    return np.array(out)


def geometric_by_hand(obs, J, k_R, k_W, gain_scale, inertia_scale) -> np.ndarray:
    out = []
    for k, (zeta, W, zeta_d, W_d, W_d_dot), Js in rows_by_hand(obs, J, inertia_scale):
        R, R_d = exp(zeta[None])[0], exp(zeta_d[None])[0]
        R_e = R.T @ R_d
        e_R = 0.5 * vee((R_e.T - R_e)[None])[0]
        e_W = W - R_e @ W_d
        moment = np.cross(W, Js @ W) - Js @ (hat(W[None])[0] @ R_e @ W_d - R_e @ W_d_dot)
        out.append(-k_R * gain_scale[k, :3] * e_R - k_W * gain_scale[k, 3:] * e_W + moment)
    return np.array(out)


# -- the controllers ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("cls", [PDCompensator, ScheduledPD, GeometricLee])
@pytest.mark.parametrize("options", OPTIONS, ids=["plain", "ki", "observer", "ki+observer+filter"])
def test_unit_multipliers_are_the_plain_controller_bit_for_bit(cls, options):
    """All multipliers 1: structured() == __call__() over 30 steps of 4 envs (an episode boundary with reset_envs
    on the way), with the options' state; structured_torque() == torque() likewise."""
    env = vector_env()
    plain, structured = cls.from_env(env, **options), cls.from_env(env, **options)
    assert structured.supports_structured and structured.stateful == bool(options or cls is ScheduledPD)
    obs, _ = env.reset(seed=5)
    ones_g, ones_s = np.ones((4, 6)), np.ones((4, 3))
    resets = 0
    for _ in range(30):
        a = plain(obs)
        b = structured.structured(obs, ones_g, ones_s)
        assert b.dtype == a.dtype == np.float32
        np.testing.assert_array_equal(a, b)
        obs, _, term, trunc, _ = env.step(a)
        done = term | trunc
        if done.any():
            resets += 1
            plain.reset_envs(done)
            structured.reset_envs(done)
    assert resets >= 1
    t1, t2 = cls.from_env(env, **options), cls.from_env(env, **options)
    for _ in range(3):
        np.testing.assert_array_equal(t1.torque(obs), t2.structured_torque(obs, ones_g[0], ones_s[0]))


def test_pd_structured_torque_is_the_formula():
    rng = np.random.default_rng(0)
    obs = random_obs(rng, 6)
    g = np.exp(rng.uniform(-0.7, 0.7, (6, 6)))
    s = np.exp(rng.uniform(-0.4, 0.4, (6, 3)))
    ctrl = PDCompensator(J_TEST, max_torque=BIG, eta=9.0, xi=0.8)
    tau = ctrl.structured_torque(obs, g, s)
    np.testing.assert_allclose(tau, pd_by_hand(obs, J_TEST, 9.0, 0.8, g, s), rtol=1e-12, atol=1e-12)
    # and the action is that torque, normalized and rounded to float32
    act = PDCompensator(J_TEST, max_torque=50.0, eta=9.0, xi=0.8).structured(obs, g, s)
    np.testing.assert_array_equal(act, np.clip(tau / 50.0, -1, 1).astype(np.float32))


def test_geometric_structured_torque_is_the_formula():
    rng = np.random.default_rng(1)
    obs = random_obs(rng, 6)
    g = np.exp(rng.uniform(-0.7, 0.7, (6, 6)))
    s = np.exp(rng.uniform(-0.4, 0.4, (6, 3)))
    ctrl = GeometricLee(J_TEST, max_torque=BIG)
    tau = ctrl.structured_torque(obs, g, s)
    np.testing.assert_allclose(
        tau, geometric_by_hand(obs, J_TEST, ctrl.k_R, ctrl.k_Omega, g, s), rtol=1e-12, atol=1e-12
    )


@pytest.mark.parametrize("block", [0, 1], ids=["Kp", "Kd"])
@pytest.mark.parametrize("axis", [0, 1, 2])
def test_a_gain_multiplier_changes_only_its_axis_feedback(block, axis):
    """gain_scale[:, 3 block + axis] = m: torque row ``axis`` moves by -(m - 1) (K zeta_e or K Omega_e)[axis] with
    K = Kp or Kd of gains(); the other two rows are bit for bit unchanged."""
    rng = np.random.default_rng(10 + axis)
    obs = random_obs(rng, 5)
    ctrl = PDCompensator(J_TEST, max_torque=BIG)
    ones_g, ones_s = np.ones((5, 6)), np.ones((5, 3))
    base = ctrl.structured_torque(obs, ones_g, ones_s)
    m = 1.7
    g = ones_g.copy()
    g[:, 3 * block + axis] = m
    tau = ctrl.structured_torque(obs, g, ones_s)
    zeta, W, zeta_d, W_d, _ = parts(obs)
    Kp, Kd = gains(zeta_d, W_d, J_TEST)
    K, e = (Kp, zeta - zeta_d) if block == 0 else (Kd, W - W_d)
    feedback = np.einsum("nij,nj->ni", K, e)[:, axis]
    assert np.all(np.abs(feedback) > 1e-3)
    np.testing.assert_allclose(tau[:, axis] - base[:, axis], -(m - 1.0) * feedback, rtol=1e-9, atol=1e-12)
    others = [k for k in range(3) if k != axis]
    np.testing.assert_array_equal(tau[:, others], base[:, others])


@pytest.mark.parametrize("cls", [PDCompensator, GeometricLee])
def test_gain_multipliers_change_nothing_at_zero_tracking_error(cls):
    rng = np.random.default_rng(2)
    obs = random_obs(rng, 5)
    obs[:, 0:3], obs[:, 3:6] = obs[:, 6:9], obs[:, 9:12]  # zeta = zeta_d, Omega = Omega_d
    s = np.exp(rng.uniform(-0.4, 0.4, (5, 3)))
    ctrl = cls(J_TEST, max_torque=BIG)
    ref = ctrl.structured_torque(obs, np.ones((5, 6)), s)
    tau = ctrl.structured_torque(obs, np.exp(rng.uniform(-0.7, 0.7, (5, 6))), s)
    if cls is PDCompensator:
        np.testing.assert_array_equal(tau, ref)
    else:  # e_R of R^T R_d = I up to rounding
        np.testing.assert_allclose(tau, ref, rtol=0, atol=1e-12)
    # ... while the inertia multipliers do change the model terms there
    assert np.abs(ctrl.structured_torque(obs, np.ones((5, 6)), np.ones((5, 3))) - ref).max() > 1e-4


def test_scaled_inertia_is_S_J0_S():
    rng = np.random.default_rng(3)
    s = np.exp(rng.uniform(-0.4, 0.4, (7, 3)))
    Js = scaled_inertia(J_TEST, s)
    for k in range(7):
        S = np.diag(np.sqrt(s[k]))
        np.testing.assert_allclose(Js[k], S @ J_TEST @ S, rtol=1e-15)
        np.testing.assert_allclose(np.diag(Js[k]), s[k] * np.diag(J_TEST), rtol=1e-15)
        np.testing.assert_array_equal(Js[k], Js[k].T)
        assert np.linalg.eigvalsh(Js[k]).min() > 0
    np.testing.assert_array_equal(scaled_inertia(J_TEST, np.ones((2, 3))), np.stack([J_TEST, J_TEST]))


@pytest.mark.parametrize("cls", [PDCompensator, GeometricLee])
@pytest.mark.parametrize("options", OPTIONS[:3], ids=["plain", "ki", "observer"])
def test_inertia_multipliers_are_the_controller_told_S_J0_S(cls, options):
    """A constant inertia_scale s on J0 is the same controller built with nominal inertia S J0 S, over several steps
    of the options' state (the integral action and the observer use the scaled J0 too). The geometric controller's
    gains do not depend on J here (scale_with_inertia=False)."""
    rng = np.random.default_rng(4)
    s = np.array([1.3, 0.8, 1.1])
    S = np.diag(np.sqrt(s))
    kw = {"scale_with_inertia": False} if cls is GeometricLee else {}
    scaled = cls(J_TEST, max_torque=2.0, **kw, **options)
    told = cls(S @ J_TEST @ S, max_torque=2.0, **kw, **options)
    for _ in range(6):
        obs = random_obs(rng, 3) * 0.3
        a = scaled.structured_torque(obs, np.ones(6), s)
        b = told.torque(obs)
        np.testing.assert_allclose(a, b, rtol=1e-11, atol=1e-13)
    if options.get("ki"):
        assert np.any(scaled.integral.state != 0)
    if options.get("observer_bandwidth"):
        assert np.any(scaled.observer.estimate != 0)


def test_structured_arguments_are_checked():
    ctrl = PDCompensator(J_TEST)
    obs = random_obs(np.random.default_rng(5), 2)
    with pytest.raises(ValueError, match="gain_scale"):
        ctrl.structured(obs, np.ones((2, 5)), np.ones((2, 3)))
    with pytest.raises(ValueError, match="gain_scale"):
        ctrl.structured(obs, -np.ones((2, 6)), np.ones((2, 3)))
    with pytest.raises(ValueError, match="inertia_scale"):
        ctrl.structured(obs, np.ones((2, 6)), np.full((2, 3), np.nan))
    with pytest.raises(ValueError, match="inertia_scale"):
        ctrl.structured(obs, np.ones((2, 6)), np.zeros(3))
    for other in (EulerPD(J_TEST), AdaptiveGeometric(J_TEST)):
        assert not other.supports_structured
        with pytest.raises(TypeError, match="supports_structured"):
            other.structured(obs, np.ones((2, 6)), np.ones((2, 3)))
    assert ctrl._multipliers is None  # not left behind by a failed call


# -- the wrappers ------------------------------------------------------------------------------------------------


class Recorder:
    """A stateless structured base that records its calls."""

    supports_structured = True
    stateful = False

    def __init__(self):
        self.calls: list[tuple] = []

    def __call__(self, obs):
        self.calls.append(("call", obs.copy()))
        return np.full((len(obs), 3), 0.25)

    def structured(self, obs, gain_scale, inertia_scale):
        self.calls.append(("structured", obs.copy(), gain_scale.copy(), inertia_scale.copy()))
        return np.full((len(obs), 3), 0.5)


def test_transform_spaces_and_the_exp_mapping():
    assert ResidualTransform(None).action_dim == 3 and ResidualTransform(None).mode == "torque"
    base = Recorder()
    t = ResidualTransform(base, mode="structured", gain_range=3.0, inertia_range=1.2)
    assert t.action_dim == 9
    obs = random_obs(np.random.default_rng(6), 4).astype(np.float32)
    t.start(obs)
    assert base.calls == []  # not called on observing
    r = np.zeros((4, 9))
    r[0] = 1.0
    r[1] = -1.0
    r[2] = 5.0  # clipped to 1
    r[3, :6], r[3, 6:] = 0.5, -0.5
    action = t.combine(r)
    assert len(base.calls) == 1 and base.calls[0][0] == "structured"
    _, seen, g, s = base.calls[0]
    np.testing.assert_array_equal(seen, obs)
    np.testing.assert_allclose(g[0], 3.0, rtol=1e-14)
    np.testing.assert_allclose(s[0], 1.2, rtol=1e-14)
    np.testing.assert_allclose(g[1], 1 / 3.0, rtol=1e-14)
    np.testing.assert_allclose(s[1], 1 / 1.2, rtol=1e-14)
    np.testing.assert_array_equal(g[2], g[0])
    np.testing.assert_allclose(g[3], np.sqrt(3.0), rtol=1e-14)
    np.testing.assert_allclose(s[3], 1 / np.sqrt(1.2), rtol=1e-14)
    np.testing.assert_array_equal(t.gain_scale, g)
    np.testing.assert_array_equal(t.inertia_scale, s)
    np.testing.assert_array_equal(action, 0.5)
    assert np.all(np.isnan(t.base_action))  # not computed without include_base_action
    g0, s0 = t.multipliers(np.zeros((4, 9)))
    np.testing.assert_array_equal(g0, 1.0)  # exp(0) == 1 exactly: r = 0 is the plain base
    np.testing.assert_array_equal(s0, 1.0)
    # defaults: gain_range 2, inertia_range 1.5
    d = ResidualTransform(Recorder(), mode="structured")
    d.start(obs)
    g1, s1 = d.multipliers(np.ones((4, 9)))
    np.testing.assert_allclose(g1, 2.0, rtol=1e-14)
    np.testing.assert_allclose(s1, 1.5, rtol=1e-14)


def test_include_base_action_in_structured_mode():
    """Stateless base: the observation carries base(obs) (unit multipliers) and the step calls structured() once;
    a stateful base is refused."""
    base = Recorder()
    t = ResidualTransform(base, include_base_action=True, mode="structured")
    obs = random_obs(np.random.default_rng(7), 2).astype(np.float32)
    ext = t.start(obs)
    np.testing.assert_array_equal(ext[:, 15:18], 0.25)
    t.combine(np.zeros((2, 9)))
    assert [c[0] for c in base.calls] == ["call", "structured"]
    pd = PDCompensator(J_TEST)
    ResidualTransform(pd, include_base_action=True, mode="structured")  # stateless: fine
    with pytest.raises(ValueError, match="stateless base"):
        ResidualTransform(PDCompensator(J_TEST, ki=4.0), include_base_action=True, mode="structured")
    env = vector_env(2)
    with pytest.raises(ValueError, match="stateless base"):
        ResidualActionWrapper(env, ScheduledPD.from_env(env), include_base_action=True, mode="structured")


def test_structured_mode_refuses_bases_without_support():
    env = vector_env(2)
    for base in (None, lambda obs: np.zeros((len(obs), 3)), EulerPD.from_env(env), AdaptiveGeometric.from_env(env)):
        with pytest.raises(TypeError, match="supports_structured"):
            ResidualActionWrapper(env, base, mode="structured")
    with pytest.raises(TypeError, match="supports_structured"):
        ResidualWrapper(gym.make(ENV_ID, task="full"), EulerPD, mode="structured")


@pytest.mark.parametrize("name", ["gain_range", "inertia_range"])
@pytest.mark.parametrize("value", [1.0, 0.5, 0.0, -2.0, np.inf, np.nan, "2", True, None])
def test_bad_ranges_name_the_argument(name, value):
    with pytest.raises(ValueError, match=name):
        ResidualTransform(Recorder(), mode="structured", **{name: value})
    with pytest.raises(ValueError, match=name):
        ResidualActionWrapper(vector_env(2), PDCompensator(J_TEST), mode="structured", **{name: value})


def test_bad_mode_is_refused():
    with pytest.raises(ValueError, match="mode"):
        ResidualTransform(None, mode="gains")


def test_torque_mode_is_the_default_and_unchanged():
    env = vector_env(2)
    w = ResidualActionWrapper(env, PDCompensator.from_env(env), scale=0.2)
    assert w.transform.mode == "torque" and w.single_action_space.shape == (3,)
    obs, _ = w.reset(seed=0)
    r = np.full((2, 3), 0.5)
    a = w.transform.combine(r)
    np.testing.assert_array_equal(a, np.clip(w.transform.base_action + 0.2 * r, -1, 1))


@pytest.mark.parametrize("options", [{}, {"ki": 4.0, "observer_bandwidth": 4.0}], ids=["stateless", "stateful"])
def test_zero_structured_residual_is_the_base_rollout(options):
    """ResidualActionWrapper(mode="structured") with r = 0 on a SAME_STEP vector env replays the base controller's
    own rollout bit for bit (observations, rewards, actions, final observations) across episode ends."""
    n, steps = 4, 45
    env_w, env_b = vector_env(n), vector_env(n)
    base = PDCompensator.from_env(env_w, **options)
    w = ResidualActionWrapper(env_w, base, reset_envs=base_reset_hook(base), history=2, mode="structured")
    assert w.single_action_space == gym.spaces.Box(-1.0, 1.0, (9,), np.float32)
    assert w.action_space.shape == (n, 9)
    assert w.single_observation_space.shape == (15 + 12,)
    ref = PDCompensator.from_env(env_b, **options)
    ow, _ = w.reset(seed=3)
    ob, _ = env_b.reset(seed=3)
    np.testing.assert_array_equal(ow[:, :15], ob)
    finals = 0
    for _ in range(steps):
        ab = ref(ob)
        ow, rw, tw, uw, iw = w.step(np.zeros((n, 9), np.float32))
        ob, rb, tb, ub, ib = env_b.step(ab)
        np.testing.assert_array_equal(w.last_action, ab)
        np.testing.assert_array_equal(ow[:, :15], ob)
        np.testing.assert_array_equal(rw, rb)
        np.testing.assert_array_equal(tw | uw, tb | ub)
        done = tb | ub
        if done.any():
            finals += 1
            ref.reset_envs(done)
            for i in np.flatnonzero(done):
                assert iw["final_obs"][i].shape == (27,)
                np.testing.assert_array_equal(iw["final_obs"][i][:15], ib["final_obs"][i])
            np.testing.assert_array_equal(ow[done, 15:], 0.0)  # the history starts afresh
    assert finals == 2


def test_nonzero_structured_residual_drives_the_base_with_its_multipliers():
    """The env action is base.structured(obs, exp(ln 2 r[:6]), exp(ln 1.5 r[6:])) on each step, the stateful base
    called once per step (a twin controller fed the same multipliers agrees bit for bit)."""
    n = 3
    env = vector_env(n, steps=10)
    base = PDCompensator.from_env(env, ki=4.0)
    twin = PDCompensator.from_env(env, ki=4.0)
    w = ResidualActionWrapper(env, base, reset_envs=base_reset_hook(base), mode="structured")
    obs, _ = w.reset(seed=8)
    rng = np.random.default_rng(9)
    for _ in range(15):
        r = rng.uniform(-1.2, 1.2, (n, 9)).astype(np.float32)
        rc = np.clip(r.astype(np.float64), -1, 1)
        expected = twin.structured(obs, np.exp(np.log(2.0) * rc[:, :6]), np.exp(np.log(1.5) * rc[:, 6:]))
        obs, _, term, trunc, _ = w.step(r)
        np.testing.assert_array_equal(w.last_action, expected)
        if (term | trunc).any():
            twin.reset_envs(term | trunc)


def test_single_env_wrapper_structured_mode():
    kwargs = {"task": "full", "max_episode_steps": 20}
    w = ResidualWrapper(gym.make(ENV_ID, **kwargs), PDCompensator, {"ki": 4.0}, mode="structured", gain_range=1.5)
    assert w.action_space.shape == (9,) and w.transform.gain_range == 1.5
    plain = gym.make(ENV_ID, **kwargs)
    ref = PDCompensator.from_env(plain, ki=4.0)
    ow, _ = w.reset(seed=4)
    ob, _ = plain.reset(seed=4)
    done = False
    while not done:
        a = ref(np.asarray(ob)[None])[0]
        ow, rw, term, trunc, _ = w.step(np.zeros(9, np.float32))
        ob, rb, *_ = plain.step(a)
        np.testing.assert_array_equal(w.last_action, a)
        np.testing.assert_array_equal(ow, ob)
        assert rw == rb
        done = term or trunc


# -- the base's state in the observation --------------------------------------------------------------------------


def test_state_features_are_the_integral_and_the_observer_over_their_bounds():
    env = vector_env(3)
    plain = PDCompensator.from_env(env)
    both = PDCompensator.from_env(env, ki=4.0, integral_bound=0.05, observer_bandwidth=6.0, observer_bound=0.02)
    assert plain.state_dim == 0 and plain.state_features().shape == (0, 0)
    assert both.state_dim == 6
    obs, _ = env.reset(seed=2)
    for _ in range(12):
        obs, *_ = env.step(both(obs))
        f = both.state_features()
        assert f.dtype == np.float32 and f.shape == (3, 6)
        np.testing.assert_allclose(f[:, :3], both.integral.state / 0.05, rtol=1e-6)
        np.testing.assert_allclose(f[:, 3:], both.observer.estimate / 0.02, rtol=1e-6)
    assert np.all(np.abs(f) <= 1.0) and np.any(f != 0.0)
    both.reset_envs(np.array([False, True, False]))
    np.testing.assert_array_equal(both.state_features()[1], 0.0)


def test_include_base_state_appends_the_state_the_next_step_starts_from():
    """Entries after the history are base.state_features() before the step the policy acts on: zero on the
    episode's first observation, the finished episode's last state in its final observation."""
    n = 4
    env = vector_env(n, steps=20)
    base = PDCompensator.from_env(env, observer_bandwidth=4.0, observer_bound=0.05)
    w = ResidualActionWrapper(env, base, reset_envs=base_reset_hook(base), history=1, mode="structured",
                              include_base_state=True)  # fmt: skip
    assert w.transform.extra_dim == 6 + 3 and w.single_observation_space.shape == (15 + 9,)
    np.testing.assert_array_equal(w.single_observation_space.low[-3:], -1.0)
    np.testing.assert_array_equal(w.single_observation_space.high[-3:], 1.0)
    twin = PDCompensator.from_env(env, observer_bandwidth=4.0, observer_bound=0.05)  # fed the same multipliers
    obs, _ = w.reset(seed=1)
    np.testing.assert_array_equal(obs[:, -3:], 0.0)
    rng = np.random.default_rng(4)
    ends = 0
    for _ in range(30):
        r = rng.uniform(-1, 1, (n, 9)).astype(np.float32)
        twin.structured(obs[:, :15], *w.transform.multipliers(r))
        obs, _, term, trunc, info = w.step(r)
        done = term | trunc
        expected = (twin.observer.estimate / 0.05).astype(np.float32)
        np.testing.assert_array_equal(obs[~done, -3:], expected[~done])
        np.testing.assert_array_equal(obs[done, -3:], 0.0)
        for i in np.flatnonzero(done):
            np.testing.assert_array_equal(info["final_obs"][i][-3:], expected[i])  # the finished episode's last
        twin.reset_envs(done)
        ends += int(done.sum())
    assert ends == n and np.any(expected != 0.0)


def test_include_base_state_needs_a_base_with_state():
    env = vector_env(2)
    with pytest.raises(ValueError, match="include_base_state=True needs a base with state features"):
        ResidualTransform(PDCompensator.from_env(env), mode="structured", include_base_state=True)
    with pytest.raises(ValueError, match="include_base_state=True needs a base with state features"):
        ResidualTransform(None, include_base_state=True)
