"""Tests of the classical controllers: the paper's controller (design, Sims 1, 3, 4), the Euler-angle PD (Sim 2),
the geometric controller (large initial errors), and the Controller protocol (batching, SB3's predict).

Paper runs use the physics rate (control_dt = physics_dt = 1 ms) or 2 ms where only orderings are checked; the
numbers asserted here are those reported in baselines/reproduce.py's report.
"""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest

import quad_env  # noqa: F401  (registers the environments)
from baselines import EulerPD, GeometricLee, PDCompensator, linearized_closed_loop
from baselines.base import ControllerBlocks
from quad_env import inertia, so3, tasks
from quad_env.evaluation import rollout
from quad_env.vector_env import QuadSO3TrackVectorEnv

CONTROLLERS = [PDCompensator, EulerPD, GeometricLee]


def _env(task, n=1, dt=1e-3, **kwargs):
    return QuadSO3TrackVectorEnv(num_envs=n, task=task, control_dt=dt, physics_dt=dt, **kwargs)


# -- PDCompensator: design -------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("zeta_d", "Omega_d", "J0"),
    [
        ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), inertia.J0),
        ((0.3, -1.2, 2.0), (0.5, -0.3, 0.8), inertia.J0),
        ((0.0, np.pi / 2, 0.0), (0.1, 0.3, 0.1), inertia.J0),
        ((2.0, 2.0, -2.5), (3.0, -2.0, 1.0), 0.8 * inertia.J0),  # |zeta_d| = 3.8 rad, past pi
        ((-0.7, 0.2, 0.4), (-1.0, 2.0, 0.5), inertia.J0 + inertia.PRINTED_DELTA_J["scenario3"]),  # full J
    ],
)
def test_linearized_closed_loop_has_all_eigenvalues_at_minus_eta(zeta_d, Omega_d, J0):
    eta = 8.0
    M = linearized_closed_loop(np.array(zeta_d), np.array(Omega_d), J0, eta=eta, xi=1.0)
    assert M.shape == (6, 6)
    # -eta is a double root per axis (Jordan blocks), so numerical eigenvalues scatter by ~sqrt(eps) * eta.
    np.testing.assert_allclose(np.linalg.eigvals(M), -eta, atol=1e-6)
    # Sharper: (M + eta I)^2 = 0 exactly in exact arithmetic (s^2 + 2 eta s + eta^2 = (s + eta)^2, eq 53).
    N = M + eta * np.eye(6)
    assert np.abs(N @ N).max() < 1e-10 * eta**2


def test_linearized_closed_loop_matches_eq_53_for_other_damping():
    eta, xi = 5.0, 0.6
    M = linearized_closed_loop(np.array([0.4, -0.2, 1.1]), np.array([0.3, 0.9, -0.4]), inertia.J0, eta=eta, xi=xi)
    roots = np.roots([1.0, 2 * xi * eta, eta**2])
    eig = np.linalg.eigvals(M)
    for r in roots:
        assert np.sum(np.abs(eig - r) < 1e-8) == 3


# -- paper simulations -----------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def sim1():
    """Sim 1 (nominal) at the physics rate for 3 s: rows PDCompensator, EulerPD, GeometricLee."""
    env = _env("sim1_nominal", n=3)
    policy = ControllerBlocks([cls.from_env(env) for cls in CONTROLLERS])
    return rollout(env, policy, seed=0, num_steps=3000)


def test_pd_sim1_converges_below_1e9_within_3_s(sim1):
    e = sim1.error_function[:, 0]
    assert not sim1.terminated[0]
    # Initial error: the paper's "about 0.00013" (our reference is chosen for it), peak in the first second.
    assert 1.2e-4 < e[sim1.time <= 1.0].max() < 1.4e-4
    assert e[-1] < 1e-9
    assert e[sim1.time >= 2.0].max() < 1e-9  # measured: below 1e-9 from t = 1.14 s


def test_euler_pd_and_geometric_track_small_angle_reference(sim1):
    e = sim1.error_function
    assert not sim1.terminated.any()
    assert e[-1, 1] < 1e-9  # EulerPD: exact feedback linearization away from 90 deg pitch
    assert e[-1, 2] < 1e-9  # GeometricLee
    assert e[:, 1:].max() < 2e-4


def _iae(task, dt=2e-3, seconds=10.0):
    env = _env(task, dt=dt)
    return rollout(env, PDCompensator.from_env(env), seed=0, num_steps=round(seconds / dt)).iae()[0]


def test_pd_sim3_iae_ordering_follows_table_ii():
    # Table II: 3.24e-3 < 15.44e-3 < 32.19e-3. Ours (10 s): 3.4e-5 < 1.3e-4 < 1.9e-4. Over the first 5 s
    # scenario 2 and 3 are about equal, so the full 10 s of the paper are needed for the ordering.
    iae = [_iae(t) for t in ("sim3_scenario1", "sim3_scenario2", "sim3_scenario3")]
    assert iae[0] < iae[1] < iae[2]
    assert iae[2] < 1e-3  # far below Table II's absolute values with our reference


def test_pd_sim4_within_the_papers_bounds():
    env = _env("sim4_liquid")
    np.testing.assert_allclose(env.nominal_inertia, 0.8 * inertia.J0)  # the controller is told 0.8 J0 (eq 71)
    r = rollout(env, PDCompensator.from_env(env), seed=0, num_steps=10_000)
    e = r.error_function[:, 0]
    assert not r.terminated[0]
    assert e.max() < 0.0016  # paper: "does not exceed 0.0016"; measured 1.9e-4
    assert e[-1] < 0.0005  # paper: "less than 0.0005" at the end; measured 8.4e-7


def test_pd_true_inertia_needs_privileged_obs_and_improves_tracking():
    with pytest.raises(ValueError, match="privileged"):
        PDCompensator.from_env(_env("sim3_scenario3"), use_true_inertia=True)
    ctrl = PDCompensator(inertia.J0, use_true_inertia=True)
    with pytest.raises(ValueError, match="privileged"):
        ctrl.torque(np.zeros((2, 15)))
    env = _env("sim3_scenario3", n=2, dt=2e-3, privileged=True)
    policy = ControllerBlocks([PDCompensator.from_env(env), PDCompensator.from_env(env, use_true_inertia=True)])
    r = rollout(env, policy, seed=0, num_steps=1000)
    iae = r.iae()
    assert iae[1] < 0.5 * iae[0]


# -- Sim 2: the Euler-angle controller near gimbal lock ----------------------------------------------------------


@pytest.fixture(scope="module")
def sim2():
    """Sim 2 for 4 s at 2 ms: rows EulerPD (principal), EulerPD (small_roll), PDCompensator."""
    env = _env("sim2_pitch90", n=3, dt=2e-3)
    policy = ControllerBlocks(
        [EulerPD.from_env(env), EulerPD.from_env(env, reference_branch="small_roll"), PDCompensator.from_env(env)]
    )
    return rollout(env, policy, seed=0, num_steps=2000), env.core.max_torque


def test_pd_tracks_sim2(sim2):
    r, _ = sim2
    assert not r.terminated[2]
    assert r.error_function[:, 2].max() < 1e-4  # measured 5.2e-5
    assert r.error_function[-1, 2] < 1e-6


def test_euler_pd_fails_on_sim2_with_euler_reference_through_90_deg(sim2):
    # The paper's failure: an Euler-angle reference whose pitch oscillates about 90 deg (Fig. 9) cannot be reached
    # with measured angles whose pitch is at most 90 deg. Measured: max e 0.027 (about 19 deg), IAE 3600x PD's.
    r, _ = sim2
    e = np.where(r.alive, r.error_function, 2.0)
    assert e[:, 1].max() > 0.01
    assert r.iae()[1] > 100 * r.iae()[2]


def test_euler_pd_principal_branch_is_degraded_not_failed_on_sim2(sim2):
    # Finding (see baselines/euler_pd.py and the reproduce report): with both Euler triples extracted on the
    # principal branch, exact feedback linearization cancels W^-1's blow-up; the reference meets gimbal lock only at
    # t = 0. What remains: a saturating torque kick at t = 0 and about 6x the PD's IAE.
    r, max_torque = sim2
    assert not r.terminated[0]
    assert r.iae()[0] > 3 * r.iae()[2]
    assert (np.abs(r.torque[:5, 0]) >= 0.999 * max_torque).any()  # the kick at the singular start
    assert r.error_function[-1, 0] < 1e-4


def test_euler_rate_matrix_is_singular_at_90_deg_pitch():
    from baselines.euler_pd import euler_rate_matrix, euler_rate_matrix_inv, euler_zyx

    e = np.array([[0.3, np.pi / 2 - 1e-6, -0.2], [0.3, 0.5, -0.2]])
    assert abs(np.linalg.det(euler_rate_matrix(e[0]))) < 2e-6
    assert np.abs(euler_rate_matrix_inv(e[0])).max() > 1e5
    np.testing.assert_allclose(euler_rate_matrix(e[1]) @ euler_rate_matrix_inv(e[1]), np.eye(3), atol=1e-14)
    Rx, Ry, Rz = (so3.exp(a * np.eye(3)[i]) for i, a in enumerate(e[1]))
    np.testing.assert_allclose(euler_zyx(Rz @ Ry @ Rx), e[1], atol=1e-12)


# -- GeometricLee: large initial errors --------------------------------------------------------------------------


def test_geometric_converges_from_170_deg():
    a = np.radians(170.0)
    task = tasks.Task(reference=tasks.ReferenceDist("hold"), initial=tasks.InitialDist(angle=(a, a)))
    env = QuadSO3TrackVectorEnv(
        num_envs=4, task=task, control_dt=1e-2, physics_dt=1e-3, max_error_angle=None, max_torque=5.0
    )
    r = rollout(env, GeometricLee.from_env(env), seed=0, num_steps=500)
    assert not r.terminated.any()
    np.testing.assert_allclose(r.geodesic_angle[0], np.radians(170.0), atol=0.01)
    assert (r.geodesic_angle[199] < np.radians(2.0)).all()  # measured: about 1 deg at 2 s
    assert (r.geodesic_angle[-1] < 1e-5).all()  # measured: 1e-7 rad at 5 s


# -- the Controller protocol -------------------------------------------------------------------------------------


def _obs_batch(privileged=False):
    """Observations from reset states of several tasks plus random in-bound ones, (N, obs_dim)."""
    parts = []
    for task in ("full", "singular", "through_pi", "liquid"):
        env = QuadSO3TrackVectorEnv(num_envs=4, task=task, privileged=privileged)
        parts.append(env.reset(seed=3)[0])
    rng = np.random.default_rng(0)
    dim = parts[0].shape[1]
    rand = rng.uniform(-1, 1, size=(6, dim)).astype(np.float32)
    rand[:, 0:3] *= 2.0
    rand[:, 6:9] = rand[:, 0:3] + 0.3 * rand[:, 6:9]
    if privileged:
        rand[:, 15:21] = np.r_[inertia.J0.diagonal(), 0.0, 0.0, 0.0]
    parts.append(rand)
    return np.concatenate(parts)


@pytest.mark.parametrize(
    ("cls", "kwargs", "privileged"),
    [(c, {}, False) for c in CONTROLLERS]
    + [
        (PDCompensator, {"use_true_inertia": True}, True),
        (EulerPD, {"reference_branch": "small_roll"}, False),
        (GeometricLee, {"scale_with_inertia": False}, False),
    ],
)
def test_batched_output_equals_per_env_output(cls, kwargs, privileged):
    obs = _obs_batch(privileged)
    ctrl = cls(0.9 * inertia.J0, max_torque=(1.0, 2.0, 3.0), **kwargs)
    batch = ctrl.torque(obs)
    assert batch.shape == (obs.shape[0], 3) and np.all(np.isfinite(batch))
    rows = np.concatenate([ctrl.torque(obs[i : i + 1]) for i in range(obs.shape[0])])
    np.testing.assert_allclose(batch, rows, rtol=1e-12, atol=1e-12)
    action = ctrl(obs)
    assert action.dtype == np.float32 and action.shape == (obs.shape[0], 3)
    assert np.all(np.abs(action) <= 1.0)
    np.testing.assert_allclose(action, np.clip(batch / ctrl.max_torque, -1, 1), rtol=1e-6, atol=1e-7)
    single, state = ctrl.predict(obs[0])
    assert single.shape == (3,) and state is None
    np.testing.assert_allclose(single, action[0])


@pytest.mark.parametrize("cls", CONTROLLERS)
def test_predict_works_with_sb3_evaluate_policy(cls):
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    vec = DummyVecEnv([lambda: Monitor(gymnasium.make("QuadSO3Track-Nominal-v0", max_episode_steps=50))] * 2)
    vec.seed(0)
    ctrl = cls.from_env(vec.envs[0])
    obs = vec.reset()
    action, _ = ctrl.predict(obs, episode_start=np.ones(2, dtype=bool))
    assert action.shape == (2, 3) and np.all(np.abs(action) <= 1.0)
    rewards, lengths = evaluate_policy(ctrl, vec, n_eval_episodes=2, return_episode_rewards=True)
    assert lengths == [50, 50]  # no termination on the nominal family
    assert all(np.isfinite(rewards))


def test_constructor_validation():
    with pytest.raises(ValueError, match="eta"):
        PDCompensator(inertia.J0, eta=0.0)
    with pytest.raises(ValueError, match="xi"):
        EulerPD(inertia.J0, xi=-1.0)
    with pytest.raises(ValueError, match="reference_branch"):
        EulerPD(inertia.J0, reference_branch="nearest")
    with pytest.raises(ValueError, match="k_R"):
        GeometricLee(inertia.J0, k_R=np.inf)
    lee = GeometricLee(inertia.J0)
    assert (lee.k_R, lee.k_Omega) == (8.81, 2.54)  # J0 is Lee's inertia: their gains exactly
    lee = GeometricLee(0.8 * inertia.J0)
    np.testing.assert_allclose((lee.k_R, lee.k_Omega), (0.8 * 8.81, 0.8 * 2.54))


# -- the options (attitude filter, integral action, disturbance observer) ----------------------------------------


def test_options_are_off_by_default_and_the_controllers_stateless():
    from baselines import AdaptiveGeometric

    for cls in CONTROLLERS:
        ctrl = cls(inertia.J0)
        assert ctrl.attitude_filter is None and not ctrl.stateful
    assert AdaptiveGeometric(inertia.J0).stateful  # its own reset_envs
    assert AdaptiveGeometric(inertia.J0, attitude_filter={}).attitude_filter is not None


@pytest.mark.parametrize(
    ("cls", "kwargs"),
    [
        (PDCompensator, {"ki": 4.0, "observer_bandwidth": 4.0, "attitude_filter": {}}),
        (GeometricLee, {"ki": 4.0, "observer_bandwidth": 4.0, "attitude_filter": {"rate_filter": "model"}}),
        (EulerPD, {"attitude_filter": {"rate_filter": "lowpass"}}),
    ],
)
def test_stateful_options_batched_equals_per_env(cls, kwargs):
    env = QuadSO3TrackVectorEnv(num_envs=4, task="realistic")
    obs, _ = env.reset(seed=90_000)
    batch = cls.from_env(env, **kwargs)
    rows = [cls.from_env(env, **kwargs) for _ in range(4)]
    for _ in range(60):
        action = batch(obs)
        for i, r in enumerate(rows):
            np.testing.assert_allclose(r(obs[i : i + 1])[0], action[i], rtol=0, atol=1e-6)
        obs, *_ = env.step(action)


# -- per-env nominal parameters, blocks of controllers ----------------------------------------------------------


def _obs_stream(n: int, steps: int, seed: int = 0):
    """Observation batches ``(n, 15)`` of a slowly moving state (rates and errors of flight size)."""
    rng = np.random.default_rng(seed)
    base = rng.normal(scale=0.3, size=(n, 15))
    return [base + 0.02 * k * rng.normal(size=(n, 15)) for k in range(steps)]


@pytest.mark.parametrize("structured", [False, True])
def test_per_env_nominal_parameters_are_one_controller_per_block(structured):
    J1, J2 = inertia.J0, 0.8 * inertia.J0 + inertia.PRINTED_DELTA_J["scenario3"]
    options = {"eta": 9.0, "ki": 2.0, "observer_bandwidth": 20.0}  # both stateful options, default bounds
    per_env = PDCompensator(np.stack([J1] * 3 + [J2] * 2), max_torque=np.array([[2.0] * 3] * 3 + [[0.5] * 3] * 2),
                            **options)  # fmt: skip
    blocks = ControllerBlocks([PDCompensator(J1, 2.0, **options), PDCompensator(J2, 0.5, **options)], [3, 2])
    assert per_env.rows == 5 and per_env.stateful and blocks.stateful
    np.testing.assert_array_equal(per_env.integral.bound, [[0.1] * 3] * 3 + [[0.025] * 3] * 2)  # max_torque / 20
    rng = np.random.default_rng(1)
    for k, obs in enumerate(_obs_stream(5, 12)):
        if k == 6:  # new episodes in rows 1 and 4
            mask = np.array([False, True, False, False, True])
            per_env.reset_envs(mask)
            blocks.reset_envs(mask)
        if structured:
            g, i = np.exp(0.2 * rng.normal(size=(5, 6))), np.exp(0.2 * rng.normal(size=(5, 3)))
            np.testing.assert_array_equal(per_env.structured(obs, g, i), blocks.structured(obs, g, i))
        else:
            np.testing.assert_array_equal(per_env(obs), blocks(obs))


def test_per_env_nominal_parameters_are_checked():
    J = np.stack([inertia.J0] * 4)
    with pytest.raises(ValueError, match="GeometricLee takes one set of nominal parameters"):
        GeometricLee(J)
    with pytest.raises(ValueError, match=r"different numbers of envs: \[3, 4\]"):
        PDCompensator(J, max_torque=np.ones((3, 3)))
    with pytest.raises(ValueError, match=r"max_torque must be one number, three \(per axis\) or \(N, 3\)"):
        PDCompensator(inertia.J0, max_torque=np.ones((4, 2)))
    with pytest.raises(ValueError, match="attitude_filter needs one nominal_inertia"):
        PDCompensator(J, attitude_filter={"kind": "complementary"})
    controller = PDCompensator(J)
    with pytest.raises(ValueError, match="nominal parameters for 4 envs, got a batch of 3"):
        controller(np.zeros((3, 15)))
    assert PDCompensator(inertia.J0).rows is None  # one set: any batch
    assert PDCompensator(inertia.J0, max_torque=np.full((2, 3), 1.5)).rows == 2  # per-env torque limits alone


def test_controller_blocks_dispatch_rows_and_check_sizes():
    blocks = ControllerBlocks([PDCompensator(inertia.J0), GeometricLee(inertia.J0)], [2, 1])
    obs = _obs_stream(3, 1)[0]
    expected = np.concatenate([PDCompensator(inertia.J0)(obs[:2]), GeometricLee(inertia.J0)(obs[2:])])
    np.testing.assert_array_equal(blocks(obs), expected)
    assert blocks.supports_structured and not blocks.stateful and blocks.num_envs == 3
    with pytest.raises(ValueError, match=r"serves 3 envs: obs must be \(3, d\)"):
        blocks(obs[:2])
    with pytest.raises(ValueError, match="serves 3 envs, got a batch of 4"):
        blocks.reset(4)
    with pytest.raises(ValueError, match="sizes must be integers >= 1"):
        ControllerBlocks([PDCompensator(inertia.J0)], [0])
    with pytest.raises(TypeError, match="does not support structured steps"):
        ControllerBlocks([EulerPD(inertia.J0)]).structured(obs[:1], np.ones((1, 6)), np.ones((1, 3)))
