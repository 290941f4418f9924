"""The clairvoyant oracle (quad_env.benchmark.oracle): its family, its per-episode choice, its row on the leaderboard
and each entrant's share of the headroom."""

import json
import math

import numpy as np
import pytest
import yaml

from quad_env import benchmark
from quad_env.benchmark import oracle
from quad_env.benchmark.scores import compute_scores, headroom_share

SUITE = {
    "version": "t1",
    "suite": "oracle_test",
    "episode_steps": 150,
    "episodes": 3,
    "transient": 0.5,
    "heldout_seed": 10_000_000,
    "tasks": [
        {"name": "nominal", "task": "real"},
        {
            "name": "gust",
            "task": {"preset": "real", "disturbance": {"gust_magnitude": [0.05, 0.2], "gust_time": [0.3, 1.0]}},
        },
    ],  # fmt: skip
    "entrants": [
        {"name": "pd_paper", "policy": "baselines.pd_compensator:PDCompensator", "kwargs": {"eta": 8.0}},
        {"name": "pd_fast", "policy": "baselines.pd_compensator:PDCompensator", "kwargs": {"eta": 16.0, "xi": 2.0}},
    ],
    "reference": "pd_paper",
    "oracle": {
        "policy": "baselines.pd_compensator:PDCompensator",
        "kwargs": {"xi": 2.0},
        "grid": {"eta": [8.0, 16.0], "observer": [{}, {"observer_bandwidth": 4.0, "observer_bound": 0.5}]},
        "settings": 4,
        "data": "oracle.json",
    },
}


def _suite(tmp_path, **changes):
    data = {**SUITE, **changes}
    path = tmp_path / "suite.yaml"
    path.write_text(yaml.safe_dump(data))
    return benchmark.load_suite(path)


def test_the_family_is_the_grid_s_product_and_its_cost_is_declared(tmp_path):
    suite = _suite(tmp_path)
    assert suite.oracle.combinations() == [
        {"xi": 2.0, "eta": 8.0},
        {"xi": 2.0, "eta": 8.0, "observer_bandwidth": 4.0, "observer_bound": 0.5},
        {"xi": 2.0, "eta": 16.0},
        {"xi": 2.0, "eta": 16.0, "observer_bandwidth": 4.0, "observer_bound": 0.5},
    ]
    with pytest.raises(benchmark.LeaderboardError, match=r"oracle.*settings must be the number of the grid's "
                       r"combinations, 4; got 5"):  # fmt: skip
        _suite(tmp_path, oracle={**SUITE["oracle"], "settings": 5})
    with pytest.raises(benchmark.LeaderboardError, match=r"oracle.*'pd_fast' is an entrant's"):
        _suite(tmp_path, oracle={**SUITE["oracle"], "name": "pd_fast"})
    with pytest.raises(benchmark.LeaderboardError, match=r"oracle\.grid"):
        _suite(tmp_path, oracle={**SUITE["oracle"], "grid": {"eta": []}})
    # the family's digest follows what the results depend on, and the suite's digest does not
    other = _suite(tmp_path, oracle={**SUITE["oracle"], "kwargs": {"xi": 1.0}})
    assert other.oracle.digest() != suite.oracle.digest() and other.digest() == suite.digest()


@pytest.fixture(scope="module")
def computed(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("oracle")
    suite = _suite(tmp)
    data = oracle.compute(suite, command="test")
    (tmp / "oracle.json").write_text(json.dumps(data))
    return suite, data


def test_each_episode_gets_the_best_setting_s_results(computed):
    """Per episode, the metrics of the setting whose IAE is lowest among the four, each flown as the leaderboard
    flies an entrant (evaluate_pair), and its index."""
    suite, data = computed
    settings = suite.oracle.combinations()
    for task in suite.tasks:
        runs = [
            benchmark.evaluate_pair(suite, task, benchmark.prepare(
                benchmark.PolicyEntrant(name=f"s{k}", policy=suite.oracle.policy, kwargs=kw), kw), suite.episodes)
            for k, kw in enumerate(settings)
        ]  # fmt: skip
        iae = np.array([r["episodes"]["iae"] for r in runs])  # (settings, episodes)
        best = np.argmin(iae, axis=0)
        res = data["tasks"][task.name]
        assert res["setting"] == best.tolist()
        for metric in ("iae", "iae_transient", "iae_tracking", "max_error", "failed"):
            want = [runs[k]["episodes"][metric][i] for i, k in enumerate(best)]
            assert res["episodes"][metric] == want, (task.name, metric)
        assert len(set(best.tolist())) > 1 or task.name == "nominal"  # (the choice differs between episodes)
    assert oracle.problem(suite, data) is None


def test_the_leaderboard_adds_the_oracle_s_row_and_each_entrant_s_share(computed):
    suite, _ = computed
    doc, errors = benchmark.evaluate(suite, suite.entrants, note=lambda s: None)
    assert not errors and "oracle" not in doc["runs"][0]["evaluated"]
    row, scores = doc["entrants"]["oracle"], doc["scores"]
    assert row["privileged"] and row["oracle"] and "oracle" not in doc["ranking"]
    for name in ("pd_paper", "pd_fast"):
        share = scores[name]["headroom"]
        assert share["overall"] == pytest.approx(
            math.log(scores[name]["overall"]) / math.log(scores["oracle"]["overall"]), rel=1e-12
        )
        for t in ("nominal", "gust"):
            assert share["tasks"][t] == headroom_share(scores[name]["tasks"][t], scores["oracle"]["tasks"][t])
    assert scores["pd_paper"]["headroom"]["overall"] == 0.0
    assert scores["oracle"]["overall"] <= min(scores[n]["overall"] for n in ("pd_paper", "pd_fast"))
    md = benchmark.render_markdown(doc)
    assert "## Headroom captured" in md and "| pd_fast |" in md.split("## Headroom captured")[1]
    # a reduced run takes the oracle's first episodes: the same episodes
    small, _ = benchmark.evaluate(suite, suite.entrants[:1], episodes=2, note=lambda s: None)
    assert (
        small["entrants"]["oracle"]["tasks"]["gust"]["episodes"]["iae"] == row["tasks"]["gust"]["episodes"]["iae"][:2]
    )


def test_an_oracle_of_another_suite_or_family_is_left_out_with_a_note(computed, tmp_path):
    suite, data = computed
    for change, says in [
        ({"suite": {**data["suite"], "digest": "0" * 16}}, "computed for suite"),
        ({"oracle": {**data["oracle"], "digest": "0" * 16}}, "another family of settings"),
        ({"episodes": 2}, "computed for 2 episodes"),
    ]:
        assert says in oracle.problem(suite, {**data, **change})
    moved = _suite(tmp_path)  # (its data file, tmp_path/oracle.json, does not exist)
    notes = []
    doc, _ = benchmark.evaluate(moved, moved.entrants[:1], note=notes.append)
    assert "oracle" not in doc["entrants"] and "headroom" not in doc["scores"]["pd_paper"]
    assert any("no oracle row" in n and "oracle.json does not exist" in n for n in notes)
    (tmp_path / "oracle.json").write_text("{not json")
    with pytest.raises(benchmark.LeaderboardError, match=r"oracle.json: not an oracle data file"):
        oracle.load(tmp_path / "oracle.json")


def _doc(iaes):
    """A results document of two tasks from ``{entrant: (iae of task a, iae of task b)}`` (4 equal episodes each,
    split 1:3 into transient and tracking); "oracle" is flagged as the oracle."""
    entrants = {}
    for name, per_task in iaes.items():
        tasks = {}
        for t, v in zip("ab", per_task, strict=True):
            tasks[t] = {"episodes": {"iae": [v] * 4, "iae_transient": [v / 4] * 4, "iae_tracking": [3 * v / 4] * 4}}
        entrants[name] = {"privileged": name == "oracle", "oracle": name == "oracle", "tasks": tasks}
    return {"tasks": [{"name": "a"}, {"name": "b"}], "reference": "ref", "entrants": entrants}


def test_the_share_of_the_headroom_by_hand():
    """Task a: the reference 1, the oracle 0.5, the entrant 0.8: log 0.8 / log 0.5 = 0.32193. Task b: the oracle
    0.25, the entrant 0.5: 1/2. Overall: the scores are the geometric means, sqrt(0.8 x 0.5) and sqrt(0.5 x 0.25),
    so log(0.4) / log(0.125) = 0.44064. An entrant beyond the oracle captures more than all of it; where the
    oracle has no headroom the share is None."""
    scores = compute_scores(_doc({"ref": (1.0, 1.0), "x": (0.8, 0.5), "y": (0.4, 2.0), "oracle": (0.5, 0.25)}),
                            intervals=False)["scores"]  # fmt: skip
    assert scores["x"]["headroom"]["tasks"] == {"a": pytest.approx(0.32192809488736235, rel=1e-12), "b": 0.5}
    assert scores["x"]["headroom"]["overall"] == pytest.approx(0.44064269829578745, rel=1e-12)
    assert scores["y"]["headroom"]["tasks"]["a"] == pytest.approx(math.log(0.4) / math.log(0.5), rel=1e-12)
    assert scores["y"]["headroom"]["tasks"]["b"] == pytest.approx(-0.5, rel=1e-12)  # (worse than the reference)
    assert scores["ref"]["headroom"] == {"overall": 0.0, "tasks": {"a": 0.0, "b": 0.0}}
    assert "headroom" not in scores["oracle"]
    none_left = compute_scores(_doc({"ref": (1.0, 1.0), "x": (0.8, 0.5), "oracle": (1.0, 0.25)}), intervals=False)
    assert none_left["scores"]["x"]["headroom"]["tasks"]["a"] is None
    assert headroom_share(None, 0.5) is None and headroom_share(0.5, None) is None
