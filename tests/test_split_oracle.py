"""The split oracle (quad_env.benchmark.split_oracle): chosen on the first half of each episode, scored on the
second; its pieces by hand, and a small suite end to end against per-setting rollouts."""

import json

import numpy as np
import pytest
import yaml

from quad_env import benchmark
from quad_env.benchmark import split_oracle
from quad_env.benchmark.oracle import fly
from tests.test_oracle import SUITE


def test_halves_split_the_iae_at_the_middle_step():
    e = np.array([[1.0, 0.0], [2.0, 1.0], [3.0, 1.0], [4.0, 2.0], [5.0, 0.0]])  # T = 5: first 2 steps, last 3
    first, second = split_oracle.halves(e, 0.1)
    np.testing.assert_allclose(first, [0.3, 0.1])
    np.testing.assert_allclose(second, [1.2, 0.3])


def test_the_split_choice_is_the_first_half_s_best_scored_on_the_second():
    first = np.array([[1.0, 5.0, 2.0], [2.0, 1.0, 2.0]])  # settings x episodes; ties keep the earlier setting
    second = np.array([[4.0, 3.0, 7.0], [1.0, 6.0, 5.0]])
    split, clairvoyant = split_oracle.split_choice(first, second)
    np.testing.assert_array_equal(split, [4.0, 6.0, 7.0])
    np.testing.assert_array_equal(clairvoyant, [1.0, 3.0, 5.0])


def test_scores_and_the_known_share_by_hand():
    ref = {"a": np.array([1.0, 1.0, 1.0, 1.0]), "b": np.array([2.0, 2.0, 2.0, 2.0])}
    half = {"a": np.full(4, 0.5), "b": np.array([3.0, 100.0, 1.0, 2.0])}  # ratios 1.5, 50, 0.5, 1
    # task a: log 0.5; task b: the IQM of 4 log-ratios is the mean of the middle two, (log 1 + log 1.5) / 2
    expected = np.exp((np.log(0.5) + np.log(1.5) / 2) / 2)
    assert split_oracle.second_half_score(half, ref) == pytest.approx(expected, rel=1e-12)
    # the split oracle keeps half of the clairvoyant one's margin in log terms: 0.9 -> 0.81
    assert split_oracle.known_share(0.9, 0.81, 1.0) == pytest.approx(0.5, rel=1e-12)
    assert split_oracle.known_share(1.05, 0.81, 1.0) < 0  # worse than the base: luck only
    assert split_oracle.known_share(0.9, 1.0, 1.0) is None


def test_a_small_suite_end_to_end(tmp_path):
    path = tmp_path / "suite.yaml"
    path.write_text(yaml.safe_dump(SUITE))
    suite = benchmark.load_suite(path)
    data = split_oracle.compute(suite, "pd_fast", 3)
    settings = suite.oracle.combinations()
    for task in suite.tasks:
        first, second = np.stack(
            [split_oracle.halves(*fly(suite, task, suite.oracle.policy, kw, 3)[1:]) for kw in settings], axis=1
        )
        res = data["tasks"][task.name]
        np.testing.assert_allclose(res["split"], second[np.argmin(first, axis=0), np.arange(3)], rtol=1e-12)
        np.testing.assert_allclose(res["clairvoyant"], second.min(axis=0), rtol=1e-12)
        _, e, dt = fly(suite, task, "baselines.pd_compensator:PDCompensator", {"eta": 16.0, "xi": 2.0}, 3)
        np.testing.assert_allclose(res["base"], split_oracle.halves(e, dt)[1], rtol=1e-12)
    assert data["scores"]["clairvoyant"] <= min(data["scores"]["split"], data["scores"]["base"]) + 1e-12
    assert data["tasks"]["nominal"]["events"] == [] and data["tasks"]["gust"]["events"] == ["gust"]
    lines = split_oracle.table(data).splitlines()
    assert lines[0] == "| task | events | clairvoyant / pd_fast | split / pd_fast | known share |"
    s = data["scores"]
    overall = f"| **overall** |  | {s['clairvoyant'] / s['base']:.3f} | {s['split'] / s['base']:.3f} |"
    assert lines[-2].startswith(overall)
    assert lines[-1].startswith("| **without events** (nominal) |")
    out = tmp_path / "split.json"
    out.write_text(json.dumps(data))
    assert split_oracle.main(["--from", str(out)]) == 0
    with pytest.raises(benchmark.LeaderboardError, match="'nope' is not an entrant"):
        split_oracle.compute(suite, "nope", 3)
    with pytest.raises(SystemExit) as exit_:
        split_oracle.main(["--suite", str(path), "--base", "pd_fast", "--episodes", "99"])
    assert exit_.value.code == 2
