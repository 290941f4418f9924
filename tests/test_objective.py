"""Tests of quad_env.benchmark.SuiteObjective on a tiny run: 2 tasks of suite v2, 4 episodes of 150 steps, on the
validation seeds (4 episodes, not 2, so that the IQM trims one episode at each end and is not a plain mean)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from baselines import tune
from baselines.base import ControllerBlocks
from baselines.pd_compensator import PDCompensator
from quad_env import benchmark
from quad_env.benchmark import objective as O

TASKS = ("nominal", "payload")  # suite v2 indices 0 and 1
EPISODES, STEPS = 4, 150
VALIDATION = range(900_000, 1_000_000)  # train/config.py's validation seeds
PD = "baselines.pd_compensator:PDCompensator"
FASTER = {"eta": 12.0, "xi": 1.0}


@pytest.fixture(scope="module")
def suite():
    return benchmark.load_suite("v2")


@pytest.fixture(scope="module")
def tasks(suite):
    return [t for t in suite.tasks if t.name in TASKS]


@pytest.fixture(scope="module")
def objective(suite, tasks):
    return benchmark.SuiteObjective(
        suite, tasks, episodes=EPISODES, steps=STEPS, seed_offset=VALIDATION.start, allowed_seeds=VALIDATION
    )


@pytest.fixture(scope="module")
def faster(objective):
    return objective.run(PD, FASTER, name="pd_faster")


def test_exported_and_used_by_the_tuner():
    assert benchmark.SuiteObjective is O.SuiteObjective and "SuiteObjective" in benchmark.__all__
    assert issubclass(tune.TuningObjective, benchmark.SuiteObjective)
    assert tune.TuningObjective.Error is tune.TuneError


def test_seeds_follow_the_leaderboard_rule_with_the_offset(objective, faster, suite):
    assert objective.seeds == {"nominal": [900_000, 900_003], "payload": [901_000, 901_003]}
    assert {t: r["seed"] for t, r in faster.items()} == {"nominal": 900_000, "payload": 901_000}
    assert all(len(r["episodes"]["iae"]) == EPISODES for r in faster.values())
    assert all(len(r["mean_error"]) == STEPS for r in faster.values())
    # default steps: the suite's episode length; default tasks: all of them
    full = benchmark.SuiteObjective(suite, episodes=2, seed_offset=900_000, allowed_seeds=VALIDATION)
    assert full.steps == suite.episode_steps and [t.name for t in full.tasks] == [t.name for t in suite.tasks]
    assert full.evaluations == 0  # nothing runs before it is asked


def test_the_reference_scores_exactly_one(objective, suite):
    ref = objective.reference_results()
    assert objective.reference_results() is ref  # evaluated once
    assert objective.score(ref) == (1.0, {t: 1.0 for t in TASKS})
    again = objective.run(PD, {"eta": 8.0, "xi": 1.0}, name="pd_again")  # the reference's own kwargs (pd_paper)
    assert suite.reference == "pd_paper" and objective.reference.kwargs == {"eta": 8.0, "xi": 1.0}
    assert objective.score(again) == (1.0, {t: 1.0 for t in TASKS})


def test_score_is_the_paired_leaderboard_score(objective, faster):
    """Per task exp(IQM of the per-episode log(IAE / IAE_ref)), overall their geometric mean, recomputed here from
    evaluate_pair's per-episode IAEs."""
    ref = objective.reference_results()
    per_task = {
        t: math.exp(stats.trim_mean(np.log(np.divide(faster[t]["episodes"]["iae"], ref[t]["episodes"]["iae"])), 0.25))
        for t in TASKS
    }
    expected = math.exp(np.mean(np.log(list(per_task.values()))))
    overall, tasks = objective.score(faster)
    assert overall == pytest.approx(expected, rel=1e-12)
    assert tasks == pytest.approx(per_task, rel=1e-12)
    assert overall != 1.0
    # the same point scores among other entrants and with intervals
    assert objective.score(faster, others={"ref_copy": ref}, intervals=True) == (overall, tasks)
    assert objective(PD, FASTER) == (overall, tasks)


def test_scores_of_several_entrants(objective, faster):
    slower = objective.run(PD, {"eta": 5.0, "xi": 1.0}, name="pd_slower")
    doc = objective.scores({"pd_faster": faster, "pd_slower": slower}, intervals=True)
    assert set(doc["scores"]) == {"pd_paper", "pd_faster", "pd_slower"}
    assert sorted(doc["ranking"]) == ["pd_faster", "pd_paper", "pd_slower"]
    s = doc["scores"]["pd_faster"]
    assert s["overall"] == objective.score(faster)[0]
    low, high = s["overall_ci"]
    assert low <= s["overall"] <= high
    assert set(s["tasks_ci"]) == set(TASKS)
    assert doc["scores"]["pd_paper"]["overall"] == 1.0
    assert set(doc["wins"]["pd_faster"]) == {"pd_paper", "pd_slower"}
    assert doc["wins"]["pd_faster"]["pd_slower"]["overall"] in (-1, 0, 1)
    plain = objective.scores({"pd_faster": faster}, intervals=False)
    assert plain["wins"] is None and plain["scores"]["pd_faster"]["overall_ci"] is None


def test_run_prepared_equals_run(objective, faster):
    entrant = benchmark.Entrant(name="hand_made", policy=PD, kwargs=FASTER)
    prepared = benchmark.Prepared(entrant, dict(FASTER), lambda env: PDCompensator.from_env(env, **FASTER))
    before = objective.evaluations
    results = objective.run_prepared(prepared)
    assert objective.evaluations == before + len(TASKS)
    for t in TASKS:
        assert results[t]["seed"] == faster[t]["seed"]
        assert results[t]["episodes"] == faster[t]["episodes"]
        assert results[t]["mean_error"] == faster[t]["mean_error"]
    assert objective.score(results) == objective.score(faster)


def test_run_together_equals_run(objective, faster):
    """One policy over both tasks' rows in lockstep gives each task's results of its own batch."""
    before = objective.evaluations

    def blocks(envs):
        return ControllerBlocks([PDCompensator.from_env(e, **FASTER) for e in envs], [e.num_envs for e in envs])

    results = objective.run_together(blocks)
    assert objective.evaluations == before + len(TASKS) and list(results) == list(TASKS)
    for t in TASKS:
        assert {k: v for k, v in results[t].items() if k != "wall_time_s"} == {
            k: v for k, v in faster[t].items() if k != "wall_time_s"
        }
    assert objective.score(results) == objective.score(faster)


def test_seeds_outside_the_allowed_range_are_refused(suite, tasks):
    def make(offset, allowed=VALIDATION, **kw):
        return benchmark.SuiteObjective(
            suite, tasks, episodes=kw.pop("episodes", EPISODES), seed_offset=offset, allowed_seeds=allowed, **kw
        )

    make(1_000_000 - 1000 - EPISODES)  # task 1's last seed is 999,999: fine
    for offset in (1_000_000 - 1000 - EPISODES + 1, 899_999, 0):
        with pytest.raises(benchmark.LeaderboardError, match="outside the allowed seeds 900,000-999,999"):
            make(offset)
    # the held-out seeds are refused whatever allowed_seeds says, and so are negative ones
    for offset, allowed in ((benchmark.HELDOUT_MIN, None), (benchmark.HELDOUT_MIN - 1000, range(0, 10**9)), (-1, None)):
        with pytest.raises(ValueError, match="held out for the leaderboard"):
            make(offset, allowed)
    with pytest.raises(benchmark.LeaderboardError, match="allowed_seeds"):
        make(900_000, range(5, 5))


def test_bad_arguments(suite, tasks, objective, faster):
    with pytest.raises(benchmark.LeaderboardError, match="transient"):
        benchmark.SuiteObjective(suite, tasks, episodes=2, steps=50, seed_offset=900_000)
    for episodes in (0, 1001, 2.0, True):
        with pytest.raises(benchmark.LeaderboardError, match="episodes"):
            benchmark.SuiteObjective(suite, tasks, episodes=episodes, seed_offset=900_000)
    with pytest.raises(benchmark.LeaderboardError, match="no tasks"):
        benchmark.SuiteObjective(suite, [], episodes=2, seed_offset=900_000)
    with pytest.raises(benchmark.LeaderboardError, match="reference entrant's name"):
        objective.scores({"pd_paper": faster})
    with pytest.raises(benchmark.LeaderboardError, match="lack the task"):
        objective.score({"nominal": faster["nominal"]})
