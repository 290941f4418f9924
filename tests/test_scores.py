"""compute_scores on hand-made results documents with known per-episode IAEs: the formulas, pinned CIs, verdicts
of constructed wins, losses and ties, the transient and tracking headlines, missing tasks."""

import copy
import json

import numpy as np
import pytest
from scipy import stats

from quad_env.benchmark import LeaderboardError, compute_scores
from quad_env.benchmark.paired import RESAMPLES
from quad_env.benchmark.tables import score_cell

TASKS = ("t1", "t2", "t3")
N = 16
METRICS = ("iae", "iae_transient", "iae_tracking")


def _make_doc() -> dict:
    """The reference's IAEs are lognormal per task; every other entrant's are the reference's times a factor per
    episode (``factor[metric]``, the per-episode ratio)."""
    rng = np.random.default_rng(20)
    ref = {t: {m: rng.lognormal(-5.0 + k, 1.0, N) for m in METRICS} for k, t in enumerate(TASKS)}
    noise = {t: rng.normal(0.0, 0.05, N) for t in TASKS}
    split = np.tile([-0.5, 0.52], N // 2)  # half the episodes much better, half much worse: the IQM is 0.01
    factors = {
        "ref": {m: 0.0 for m in METRICS},
        "good": {m: np.log(0.5) for m in METRICS},  # half the reference's IAE on every episode (and 5% noise)
        "bad": {m: np.log(2.0) for m in METRICS},
        "tie": {m: split for m in METRICS},
        "mixed": {"iae": np.log(0.9), "iae_transient": np.log(0.5), "iae_tracking": np.log(2.0)},
        "oracle": {m: np.log(0.8) for m in METRICS},
    }
    entrants = {}
    for name, factor in factors.items():
        tasks = {}
        for t in TASKS:
            jitter = 0.0 if name in ("ref", "tie") else noise[t]
            tasks[t] = {"episodes": {m: (ref[t][m] * np.exp(factor[m] + jitter)).tolist() for m in METRICS}}
        entrants[name] = {"privileged": name == "oracle", "tasks": tasks}
    partial = copy.deepcopy(entrants["good"])
    del partial["tasks"]["t3"]
    entrants["partial"] = partial
    return {"tasks": [{"name": t} for t in TASKS], "reference": "ref", "entrants": entrants}


@pytest.fixture(scope="module")
def doc():
    return _make_doc()


@pytest.fixture(scope="module")
def scored(doc):
    return compute_scores(doc)


def _iae(doc, name, task, metric="iae"):
    return np.array(doc["entrants"][name]["tasks"][task]["episodes"][metric])


def test_the_scores_follow_their_formulas(doc, scored):
    """Per task exp(IQM of log(a / ref)), overall exp(mean over tasks of those), for each headline's metric."""
    for name in ("ref", "good", "bad", "tie", "mixed", "oracle"):
        s = scored["scores"][name]
        for head, metric in (("overall", "iae"), ("transient", "iae_transient"), ("tracking", "iae_tracking")):
            logs = [stats.trim_mean(np.log(_iae(doc, name, t, metric) / _iae(doc, "ref", t, metric)), 0.25)
                    for t in TASKS]  # fmt: skip
            assert s[head] == pytest.approx(np.exp(np.mean(logs)), rel=1e-13), (name, head)
            if metric == "iae":
                for t, log in zip(TASKS, logs, strict=True):
                    assert s["tasks"][t] == pytest.approx(np.exp(log), rel=1e-13)
                    lo, hi = s["tasks_ci"][t]
                    assert lo <= s["tasks"][t] <= hi
        assert set(s) == {"overall", "overall_ci", "transient", "transient_ci", "tracking", "tracking_ci",
                          "tasks", "tasks_ci"}  # fmt: skip
    assert scored["scores"]["ref"]["overall"] == 1.0 and scored["scores"]["ref"]["overall_ci"] == [1.0, 1.0]
    assert scored["scores"]["good"]["overall"] == pytest.approx(0.5, rel=0.05)
    assert scored["scores"]["tie"]["overall"] == pytest.approx(np.exp(0.01), rel=1e-12)  # the IQM of the split


def test_the_transient_and_tracking_headlines_are_their_own(scored):
    """mixed: 0.9 times the reference's IAE, half its transient IAE, twice its tracking IAE (per episode)."""
    mixed = scored["scores"]["mixed"]
    assert mixed["overall"] == pytest.approx(0.9, rel=0.05)
    assert mixed["transient"] == pytest.approx(0.5, rel=0.05) and mixed["transient_ci"][1] < 1.0
    assert mixed["tracking"] == pytest.approx(2.0, rel=0.05) and mixed["tracking_ci"][0] > 1.0


def test_pinned_intervals(scored):
    """Bootstrap numbers of seed 0, pinned once: a change of the resampling or the interval shows here."""
    s = scored["scores"]
    assert s["tie"]["overall_ci"] == pytest.approx(PINNED["tie_overall"], rel=1e-9)
    assert s["good"]["tasks_ci"]["t1"] == pytest.approx(PINNED["good_t1"], rel=1e-9)
    assert s["mixed"]["transient_ci"] == pytest.approx(PINNED["mixed_transient"], rel=1e-9)
    assert scored["wins"]["tie"]["good"]["ci"] == pytest.approx(PINNED["tie_good"], rel=1e-9)
    good_bad = scored["wins"]["good"]["bad"]  # the same noise on both: a constant ratio, its own CI
    assert good_bad["ci"] == pytest.approx([good_bad["ratio"]] * 2, rel=1e-12)


PINNED = {
    "tie_overall": [0.7501365667709818, 1.3034309757783689],
    "good_t1": [0.47411767561555535, 0.49480756887669697],
    "mixed_transient": [0.4859207099576281, 0.4997355689120154],
    "tie_good": [1.570560917686233, 2.6424407386492286],
}


def test_verdicts_of_clear_wins_losses_and_ties(scored):
    wins = scored["wins"]
    assert (wins["good"]["ref"]["overall"], wins["good"]["ref"]["tasks_won"], wins["good"]["ref"]["tasks_lost"]) == (
        -1, 3, 0)  # fmt: skip
    assert wins["good"]["ref"]["tasks"] == {"t1": -1, "t2": -1, "t3": -1}
    assert (wins["bad"]["ref"]["overall"], wins["bad"]["ref"]["tasks_lost"]) == (1, 3)
    assert wins["tie"]["ref"]["overall"] == 0 and wins["tie"]["ref"]["tasks"] == {"t1": 0, "t2": 0, "t3": 0}
    assert wins["good"]["bad"]["ratio"] == pytest.approx(0.25, rel=0.01) and wins["good"]["bad"]["overall"] == -1
    assert wins["oracle"]["ref"]["overall"] == -1  # the privileged are compared too, though never ranked
    for a in wins:  # wins[b][a] mirrors wins[a][b]
        for b, ab in wins[a].items():
            ba = wins[b][a]
            assert ba["overall"] == (None if ab["overall"] is None else -ab["overall"])
            assert (ba["tasks_won"], ba["tasks_lost"]) == (ab["tasks_lost"], ab["tasks_won"])
            if ab["ratio"] is not None:
                assert ba["ratio"] == pytest.approx(1.0 / ab["ratio"], rel=1e-14)
                assert ba["ci"] == pytest.approx([1.0 / ab["ci"][1], 1.0 / ab["ci"][0]], rel=1e-14)
    assert set(wins) == set(scored["scores"]) and all(a not in wins[a] for a in wins)


def test_the_paired_overall_ratio_of_two_entrants(doc, scored):
    """wins[a][b]["ratio"]: exp(mean over tasks of the IQM of log(a / b)) directly, not a quotient of scores."""
    logs = [stats.trim_mean(np.log(_iae(doc, "tie", t) / _iae(doc, "good", t)), 0.25) for t in TASKS]
    assert scored["wins"]["tie"]["good"]["ratio"] == pytest.approx(np.exp(np.mean(logs)), rel=1e-13)


def test_ranking_and_missing_tasks(scored):
    assert scored["ranking"] == ["good", "mixed", "ref", "tie", "bad", "partial"]  # oracle: privileged, not ranked
    partial = scored["scores"]["partial"]
    assert partial["overall"] is None and partial["overall_ci"] is None and partial["transient"] is None
    assert partial["tasks"]["t3"] is None and partial["tasks_ci"]["t3"] is None
    assert partial["tasks"]["t1"] == scored["scores"]["good"]["tasks"]["t1"]  # the same IAEs as good's
    win = scored["wins"]["partial"]["ref"]
    assert (win["overall"], win["ratio"], win["ci"]) == (None, None, None)
    assert win["tasks"] == {"t1": -1, "t2": -1, "t3": None} and win["tasks_won"] == 2


def test_a_reference_without_a_task_leaves_that_task_unscored(doc):
    doc = copy.deepcopy(doc)
    del doc["entrants"]["ref"]["tasks"]["t2"]
    out = compute_scores(doc)
    for name, s in out["scores"].items():
        assert s["tasks"]["t2"] is None and s["overall"] is None and s["tracking"] is None, name
        assert s["tasks"]["t1"] is not None
    assert out["wins"]["good"]["bad"]["overall"] == -1  # entrants are still compared with each other
    json.dumps(out, allow_nan=False)  # None, never NaN
    doc["reference"] = "nobody"
    assert all(s["overall"] is None for s in compute_scores(doc)["scores"].values())


def test_a_null_iae_leaves_the_task_unscored(doc):
    doc = copy.deepcopy(doc)
    doc["entrants"]["bad"]["tasks"]["t2"]["episodes"]["iae"][4] = None  # a non-finite IAE, as results.json stores it
    s = compute_scores(doc)["scores"]["bad"]
    assert s["tasks"]["t2"] is None and s["overall"] is None and s["tasks"]["t1"] is not None
    assert s["transient"] is not None  # the other metrics are complete


def test_without_intervals_the_same_points_and_no_bootstrap(doc, scored):
    fast = compute_scores(doc, intervals=False)
    assert fast["ranking"] == scored["ranking"] and fast["wins"] is None
    for name, s in fast["scores"].items():
        full = scored["scores"][name]
        assert (s["overall"], s["transient"], s["tracking"], s["tasks"]) == (
            full["overall"], full["transient"], full["tracking"], full["tasks"])  # fmt: skip
        assert s["overall_ci"] is None and s["tracking_ci"] is None and set(s["tasks_ci"].values()) == {None}


def test_scores_are_deterministic_and_json(doc, scored):
    again = compute_scores(copy.deepcopy(doc))
    assert json.dumps(again, allow_nan=False) == json.dumps(scored, allow_nan=False)
    assert compute_scores(doc, seed=1)["scores"]["tie"]["overall_ci"] != scored["scores"]["tie"]["overall_ci"]
    assert RESAMPLES == 2000


def test_bad_episode_lists_name_the_field(doc):
    short = copy.deepcopy(doc)
    short["entrants"]["bad"]["tasks"]["t1"]["episodes"]["iae"].pop()
    with pytest.raises(LeaderboardError, match=r"entrants\.bad\.tasks\.t1\.episodes\.iae: 15 episodes, "
                                               r"entrants\.ref\.tasks\.t1\.episodes\.iae: 16; paired"):  # fmt: skip
        compute_scores(short)
    missing = copy.deepcopy(doc)
    del missing["entrants"]["tie"]["tasks"]["t3"]["episodes"]["iae_tracking"]
    with pytest.raises(LeaderboardError, match=r"entrants\.tie\.tasks\.t3\.episodes\.iae_tracking: missing"):
        compute_scores(missing)


def test_score_cells_show_the_ci_and_keep_a_decided_one_apart_from_1():
    assert score_cell(0.842, [0.80, 0.88]) == "0.842 [0.80, 0.88]"
    assert score_cell(None) == "—" and score_cell(0.5) == "0.500" and score_cell(1.0, [1.0, 1.0]) == "1.00 [1.0, 1.0]"
    assert score_cell(0.99981, [0.99972, 0.9999]) == "0.99981 [0.9997, 0.9999]"  # not 1.00 [1.0, 1.0]
    assert score_cell(1.0001, [0.9996, 1.01]) == "1.00 [1.0, 1.0]"  # undecided: no more digits
    assert score_cell(46.4, [31.2, 117.3]) == "46.4 [31, 117]"
    assert score_cell(565596.0, [4.2e5, 7.7e5]) == "5.66e5 [4.2e5, 7.7e5]"
