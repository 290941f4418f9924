"""Task distributions: validation, overrides, sampling ranges and determinism."""

import numpy as np
import pytest

from quad_env import inertia, so3, tasks
from quad_env.metrics import geodesic_angle


def test_every_preset_samples_physical_inertia():
    for name, task in tasks.PRESETS.items():
        rng = np.random.default_rng(0)
        for _ in range(20):
            ep = task.sample(rng)
            for t in (0.0, 3.0, 10.0):
                dJ, _ = inertia.liquid_inertia(t, *ep.liquid)
                inertia.check_physical(ep.J_static + dJ)
            np.testing.assert_allclose(ep.R0.T @ ep.R0, np.eye(3), atol=1e-12)
        assert task.name == name


def test_sampling_is_deterministic_per_seed():
    task = tasks.PRESETS["full"]
    a, b = task.sample(np.random.default_rng(7)), task.sample(np.random.default_rng(7))
    for field in ("J_static", "liquid", "R0", "Omega0", "payload_centre"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
    np.testing.assert_array_equal(a.reference.amplitude, b.reference.amplitude)
    c = task.sample(np.random.default_rng(8))
    assert not np.allclose(a.R0, c.R0)


@pytest.mark.parametrize("name", ["full", "realistic", "singular", "sim3_scenario1", "sim4_liquid"])
def test_a_batch_of_episodes_is_the_episodes_of_its_generators(name):
    task = tasks.PRESETS[name]
    batch = task.sample_many([np.random.default_rng(seed) for seed in range(12)])
    for seed in range(12):
        one, row = task.sample(np.random.default_rng(seed)), batch[seed]
        for field in ("J_static", "liquid", "R0", "Omega0", "payload_centre", "disturbance", "sensor_bias"):
            np.testing.assert_array_equal(getattr(row, field), getattr(one, field), err_msg=field)
        for field in ("offset", "amplitude", "omega", "phase"):
            np.testing.assert_array_equal(getattr(row.reference, field), getattr(one.reference, field))
        assert row.noise_seed == one.noise_seed
    if task.payload.kind == "random":  # the batch mixes boxes and liquids
        assert 0 < np.count_nonzero(batch.liquid[:, 0]) < 12


def test_random_box_lies_in_region_with_mass_in_range():
    dist = tasks.PayloadDist("random_box", mass=(0.1, 0.3), region=((-0.5, 0.5), (-0.3, 0.3), (0.0, 0.2)))
    rng = np.random.default_rng(1)
    for _ in range(50):
        (dJ,), (liquid,), (centre,) = dist.sample([rng])
        assert liquid[0] == 0.0
        assert np.all(np.abs(centre[:2]) <= [0.4, 0.2]) and centre[2] == pytest.approx(0.1)
        # A box's inertia about the origin is at least its mass times the distance of its centre, squared:
        # tr(DeltaJ) = m (2 E|p|^2) >= 2 m |centre|^2; and at most 0.3 kg.
        m_lower = np.trace(dJ) / (2 * (centre @ centre + 3 * 0.2**2 / 12))
        assert 0.1 - 1e-9 <= m_lower <= 0.3 + 1e-9


def test_a_batch_of_boxes_has_the_inertia_of_each_box():
    low = np.random.default_rng(0).uniform(-0.5, 0.3, size=(5, 3))
    high, mass = low + 0.2, np.linspace(0.1, 0.5, 5)
    batch = inertia.box_inertia_batch(low, high, mass)
    for i in range(5):
        np.testing.assert_array_equal(batch[i], inertia.box_inertia(*zip(low[i], high[i], strict=True), mass[i]))


def test_random_liquid_parameters_in_range():
    dist = tasks.PayloadDist("random_liquid", mass=(0.2, 0.4), liquid_r_max=(0.1, 0.15))
    rng = np.random.default_rng(2)
    for _ in range(30):
        _, (liquid,), _ = dist.sample([rng])
        mass, r_max, tau, omega, phase = liquid[:5]
        assert 0.2 <= mass <= 0.4 and 0.1 <= r_max <= 0.15
        assert 2.0 <= tau <= 8.0 and 0.6 <= omega <= 3.0 and 0 <= phase < 2 * np.pi


def test_inertia_scale_and_nominal_factor():
    task = tasks.Task(inertia_scale=(1.1, 1.2), nominal_factor=0.9)
    np.testing.assert_allclose(task.nominal_inertia, 0.9 * inertia.J0)
    rng = np.random.default_rng(3)
    scales = [task.sample(rng).J_static[0, 0] / inertia.J0[0, 0] for _ in range(40)]
    assert 1.1 <= min(scales) and max(scales) <= 1.2 and np.ptp(scales) > 0.05


def test_initial_error_has_the_sampled_magnitude():
    task = tasks.Task(
        reference=tasks.ReferenceDist("through_pi"), initial=tasks.InitialDist(angle=(0.2, 0.4), rate=(0.5, 0.5))
    )
    rng = np.random.default_rng(4)
    for _ in range(20):
        ep = task.sample(rng)
        R_d0 = so3.exp(ep.reference(0.0)[0][0])
        assert 0.2 - 1e-12 <= geodesic_angle(R_d0, ep.R0) <= 0.4 + 1e-12
        assert np.linalg.norm(ep.Omega0) == pytest.approx(0.5)


def test_time_offset_shifts_the_reference():
    dist = tasks.ReferenceDist("pitch90", time_offset=(1.0, 1.0))
    ref = dist.sample([np.random.default_rng(0)])
    base = tasks.ReferenceDist("pitch90").sample([np.random.default_rng(0)])
    np.testing.assert_allclose(ref(0.0)[0], base(1.0)[0], atol=1e-14)


def test_replace_is_nested_and_rejects_unknown_keys():
    task = tasks.PRESETS["payload"].replace({"payload": {"mass": (0.0, 0.2)}, "nominal_factor": 0.8})
    assert task.payload.kind == "random_box" and task.payload.mass == (0.0, 0.2) and task.nominal_factor == 0.8
    with pytest.raises(ValueError, match="unknown key task.payload.weight; valid keys: box, change, change_time, kind"):
        task.replace({"payload": {"weight": 1}})
    with pytest.raises(ValueError, match="unknown key task.speed"):
        task.replace({"speed": 1})
    liquid = tasks.get_task({"preset": "sim4_liquid", "payload": {"liquid": {"mass": 0.25}}})
    assert liquid.payload.liquid.mass == 0.25 and liquid.nominal_factor == 0.8


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: tasks.PayloadDist("scenario", scenario="scenario9"), "payload.scenario must be one of"),
        (lambda: tasks.PayloadDist("box", box=((0.2, 0.1), (0, 0.1), (0, 0.1), 0.1)), r"x: need x\[0\] < x\[1\]"),
        (lambda: tasks.PayloadDist(size=(0.2, 0.2, 0.5)), "payload.size must be 3 positive edge lengths"),
        (lambda: tasks.PayloadDist(p_liquid=1.5), r"payload.p_liquid must lie in \[0, 1\]"),
        (lambda: tasks.ReferenceDist("spiral"), "reference.kind must be one of"),
        (lambda: tasks.ReferenceDist("sinusoid", {"offset": 0, "amplitude": 1.0, "omega": 20.0}), "rate bound"),
        (lambda: tasks.ReferenceDist("hold", {"offset": 7.0}), r"\|zeta_d\| may reach"),
        (
            lambda: tasks.ReferenceDist("sinusoid", {"offset": 0, "amplitude": "big", "omega": 1.0}),
            r"reference.params.amplitude \(kind 'sinusoid'\) must be a finite number or a sequence of them, got 'big'",
        ),
        (lambda: tasks.ReferenceDist("random_smooth", {"max_angle": [0.3, np.inf, 0.3]}), r"params.max_angle"),
        (lambda: tasks.InitialDist(angle=(0.5, 0.1)), "initial.angle must satisfy"),
        (lambda: tasks.InitialDist(rate=(0.0, np.nan)), "initial.rate must satisfy"),
        (lambda: tasks.Task(inertia_scale=(0.1, 1.0)), "inertia_scale must satisfy 0.5 <= low"),
        (lambda: tasks.get_task(3), "task must be a preset name, a Task or a mapping"),
    ],
)
def test_invalid_tasks_raise_named_errors(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_disturbance_draws_are_those_of_separate_numpy_calls():
    dist = tasks.Disturbance(
        constant=(0.01, 0.02), sine_amplitude=(0.0, 0.01), impulse_rate=0.2, impulse_magnitude=(0.05, 0.2)
    )
    (row,) = dist.sample([np.random.default_rng(9)])
    rng = np.random.default_rng(9)

    def unit(v):
        return v / np.sqrt(v[..., 0] * v[..., 0] + v[..., 1] * v[..., 1] + v[..., 2] * v[..., 2])[..., None]

    const = rng.uniform(0.01, 0.02) * unit(rng.normal(size=3))
    amplitude = rng.uniform(0.0, 0.01, size=3) * rng.choice([-1.0, 1.0], size=3)
    omega, phase = rng.uniform(0.5, 5.0, size=3), rng.uniform(0.0, 2 * np.pi, size=3)
    starts = np.cumsum(rng.exponential(1 / 0.2, size=tasks.MAX_IMPULSES))
    pulses = rng.uniform(0.05, 0.2, size=(tasks.MAX_IMPULSES, 1)) * unit(rng.normal(size=(tasks.MAX_IMPULSES, 3)))
    no_gust = [np.inf, 0.0, 0.0, 0.0]  # gust_start, gust_torque: a task without a gust
    np.testing.assert_array_equal(
        row, np.concatenate([const, amplitude, omega, phase, starts, pulses.ravel(), no_gust])
    )


def _hold(angle: float, initial: tuple[float, float]) -> dict:
    axis = np.array([1.0, 2.0, -1.0]) / np.sqrt(6.0)
    reference = {"kind": "hold", "params": {"offset": tuple(angle * axis)}}
    return {"preset": "nominal", "initial": {"angle": initial}, "reference": reference}


def test_references_beyond_three_halves_pi_are_refused():
    with pytest.raises(ValueError, match=r"reference \|zeta_d\| may reach 5.78 rad; at most 4.71 rad"):
        tasks.get_task(_hold(5.78, (0.0, 0.3)))
    with pytest.raises(ValueError, match="at most 4.71 rad"):  # random references by their bound sqrt(3) max_angle
        tasks.get_task({"preset": "nominal", "reference": {"params": {"max_angle": 3.0}}})
    tasks.get_task(_hold(4.71, (0.0, 1.0)))


def _final_errors(task: dict, controller: type) -> np.ndarray:
    from quad_env.vector_env import QuadSO3TrackVectorEnv

    env = QuadSO3TrackVectorEnv(num_envs=32, task=task, max_error_angle=None)
    obs, _ = env.reset(seed=1)
    policy = controller.from_env(env)
    policy.reset(32)
    for _ in range(300):
        obs, _, _, _, info = env.step(policy.predict(obs)[0])
    return info["error_function"]


def test_the_paper_controller_holds_a_reference_at_the_bound(monkeypatch):
    """At |zeta_d| = 4.71 rad (the bound, 3 pi / 2) the paper's PD, which works in exponential coordinates, settles
    from initial errors up to 1 rad. At 5.78 rad (allowed before this bound) it loses holds from 0.3 rad, where
    Lee's geometric controller, on SO(3) itself, holds them all: the reason for tasks.MAX_REFERENCE_ANGLE."""
    from baselines.geometric import GeometricLee
    from baselines.pd_compensator import PDCompensator

    assert np.all(_final_errors(_hold(4.71, (0.0, 1.0)), PDCompensator) < 1e-9)
    monkeypatch.setattr(tasks, "MAX_REFERENCE_ANGLE", 2 * np.pi - 0.5)
    near_two_pi = _hold(5.78, (0.0, 0.3))
    assert np.all(_final_errors(near_two_pi, GeometricLee) < 1e-9)
    assert np.sum(_final_errors(near_two_pi, PDCompensator) > 1e-3) >= 2


def _event_times(task: tasks.Task, n: int = 2000) -> dict[str, np.ndarray]:
    """Each event's time (s) in ``n`` episodes of ``task`` (seeds 0, ..., n - 1)."""
    from quad_env.sim import layout

    batch = task.sample_many([np.random.default_rng(seed) for seed in range(n)])
    return {
        "payload.change_time": batch.payload_time,
        "actuator.fault_time": batch.fault_time,
        "disturbance.gust_time": batch.disturbance[:, layout.DISTURBANCE.gust_start.start],
        "payload.slosh_start": batch.liquid[:, layout.LIQUID.start],
    }


@pytest.mark.parametrize("change", ["pickup", "drop"])
def test_drawn_event_times_cover_their_ranges(change):
    """Each event's time is uniform in its own range: over 2000 episodes all lie in it, and the earliest and the
    latest lie within 1% of the range of its ends (each misses by more with probability 0.99^2000, about 2e-9)."""
    ranges = {
        "payload.change_time": (2.0, 7.0),
        "actuator.fault_time": (1.5, 8.0),
        "disturbance.gust_time": (3.0, 6.5),
        "payload.slosh_start": (0.5, 4.0),
    }
    box = tasks.PRESETS["payload"].replace(
        {
            "payload": {"change": change, "change_time": ranges["payload.change_time"]},
            "actuator": {"enabled": True, "fault_loss": (0.2, 0.4), "fault_time": ranges["actuator.fault_time"]},
            "disturbance": {"gust_magnitude": (0.01, 0.02), "gust_time": ranges["disturbance.gust_time"]},
        }
    )
    liquid = tasks.PRESETS["liquid"].replace({"payload": {"slosh_start": ranges["payload.slosh_start"]}})
    times = {**_event_times(box), "payload.slosh_start": _event_times(liquid)["payload.slosh_start"]}
    for name, (lo, hi) in ranges.items():
        t = times[name]
        assert t.shape == (2000,), name
        assert np.all((lo <= t) & (t <= hi)), name
        assert t.min() - lo < 0.01 * (hi - lo) and hi - t.max() < 0.01 * (hi - lo), (name, t.min(), t.max())
