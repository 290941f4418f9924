"""Paired statistics: per-episode log-ratios, IQM, stratified bootstrap CIs, the win rule; values by hand, against
scipy's bootstrap and against an explicit loop over the resamples."""

import numpy as np
import pytest
from scipy import stats

from quad_env.benchmark import paired
from quad_env.benchmark.paired import (
    IAE_FLOOR,
    RESAMPLES,
    compare,
    log_ratios,
    overall_ratio,
    resample_indices,
    task_ratio,
)


def test_a_constant_ratio_is_its_own_ci():
    b = np.array([1e-3, 5e-2, 2e-4, 7e-3])
    r = task_ratio(0.8 * b, b)
    assert (r.ratio, r.low, r.high) == pytest.approx((0.8, 0.8, 0.8), rel=1e-14)
    assert r.verdict == -1
    both = overall_ratio({"t1": (0.8 * b, b), "t2": (2.0 * b, b)})
    assert (both.ratio, both.low, both.high) == pytest.approx((np.sqrt(0.8 * 2.0),) * 3, rel=1e-14)
    assert both.verdict == 1


def test_an_entrant_compared_with_itself_is_a_tie():
    """Identical IAEs (zeros, floored, among them): every log-ratio is 0, so the ratio and both ends of its CI are
    exactly 1, on each task and overall, and the verdict is 0, neither a win nor a loss."""
    b = np.array([1e-3, 5e-2, 0.0, 7e-3, 2e-4, 1.0])
    r = task_ratio(b, b)
    assert (r.ratio, r.low, r.high) == (1.0, 1.0, 1.0)
    assert r.verdict == 0
    both = overall_ratio({"t1": (b, b), "t2": (b[::-1], b[::-1])})
    assert (both.ratio, both.low, both.high) == (1.0, 1.0, 1.0)
    assert both.verdict == 0


@pytest.mark.parametrize(
    ("low", "high", "verdict"),
    [(0.8, 0.999, -1), (0.8, 1.0, 0), (1.0, 1.0, 0), (1.0, 1.2, 0), (1.001, 1.2, 1), (0.9, 1.1, 0)],
)
def test_the_win_rule_excludes_a_ci_that_touches_1(low, high, verdict):
    """A win needs the whole CI below 1 and a loss the whole CI above 1: a CI ending at exactly 1 is undecided."""
    assert paired.PairedRatio(np.sqrt(low * high), low, high).verdict == verdict


def test_the_task_ratio_is_the_iqm_of_the_log_ratios():
    logs = np.array([0.0, 0.1, 0.2, 0.3, 5.0, -3.0, 0.15, 0.05])
    b = np.full(8, 1e-2)
    # sorted: -3, 0, 0.05, 0.1, 0.15, 0.2, 0.3, 5: the IQM drops two at each end, mean(0.05, 0.1, 0.15, 0.2)
    assert task_ratio(b * np.exp(logs), b).ratio == pytest.approx(np.exp(0.125), rel=1e-13)
    r = task_ratio(b * np.exp(logs), b, seed=0)
    assert (r.low, r.high) == pytest.approx(PINNED_TASK_CI, rel=1e-9)  # pinned: this bootstrap, seed 0


PINNED_TASK_CI = (0.4965853037914094, 4.055199966844673)  # (scipy.stats.bootstrap gave 0.496585, 4.0552 too)


def test_the_task_ci_is_scipys_percentile_bootstrap():
    """One task: the same resamples (task number 0's generator) give scipy's percentile interval."""
    rng = np.random.default_rng(11)
    a, b = rng.lognormal(-6, 1, 24), rng.lognormal(-6, 1, 24)
    for seed in (0, 5):
        r = task_ratio(a, b, seed=seed)
        res = stats.bootstrap(
            (np.log(a / b),), lambda x, axis: stats.trim_mean(x, 0.25, axis=axis), n_resamples=RESAMPLES,
            confidence_level=0.95, method="percentile", rng=np.random.default_rng((seed, 0)), vectorized=True,
        )  # fmt: skip
        assert (r.low, r.high) == pytest.approx(np.exp(res.confidence_interval), rel=1e-12)


def test_the_overall_ci_by_an_explicit_loop_over_the_resamples():
    """Resample j draws row j of each task's indices; the statistic is the mean over tasks of the IQMs."""
    rng = np.random.default_rng(3)
    per_task = {f"t{k}": (rng.lognormal(-6, 1, n), rng.lognormal(-6, 1, n)) for k, n in enumerate((8, 12, 5))}
    logs = [np.log(a / b) for a, b in per_task.values()]
    idx = [resample_indices(len(x), k, seed=2) for k, x in enumerate(logs)]

    def iqm(x):  # the middle half of the sorted values (n // 4 dropped at each end, as scipy's trim_mean)
        return np.mean(np.sort(x)[len(x) // 4 : len(x) - len(x) // 4])

    boot = [np.mean([iqm(x[i[j]]) for x, i in zip(logs, idx, strict=True)]) for j in range(RESAMPLES)]
    low, high = np.percentile(boot, [2.5, 97.5])
    r = overall_ratio(per_task, seed=2)
    assert (r.low, r.high) == pytest.approx((np.exp(low), np.exp(high)), rel=1e-12)
    assert r.ratio == pytest.approx(np.exp(np.mean([stats.trim_mean(x, 0.25) for x in logs])), rel=1e-13)


def test_the_overall_ratio_is_the_geometric_mean_of_the_task_ratios():
    rng = np.random.default_rng(4)
    per_task = {f"t{k}": (rng.lognormal(-6, 1, 16), rng.lognormal(-6, 1, 16)) for k in range(3)}
    tasks = [task_ratio(a, b).ratio for a, b in per_task.values()]
    overall = overall_ratio(per_task)
    assert overall.ratio == pytest.approx(np.prod(tasks) ** (1 / 3), rel=1e-13)
    assert overall.low < overall.ratio < overall.high


def test_compare_batches_comparisons_chunks_and_skips_missing_tasks(monkeypatch):
    """P comparisons at once equal one at a time; chunking changes nothing; a NaN row lacks that task only."""
    rng = np.random.default_rng(9)
    strata = [rng.normal(0.0, 0.4, (5, n)) + rng.normal(0, 0.3, (5, 1)) for n in (16, 7)]
    tasks, overall = compare(strata, seed=1)
    for p in range(5):
        one_tasks, one_overall = compare([s[p : p + 1] for s in strata], seed=1)
        np.testing.assert_allclose(one_tasks[:, 0], tasks[:, p], rtol=1e-14)
        np.testing.assert_allclose(one_overall[0], overall[p], rtol=1e-14)
    monkeypatch.setattr(paired, "_CHUNK", 3 * RESAMPLES * 16)  # 3 comparisons a chunk: two chunks on task 0
    chunked = compare(strata, seed=1)
    np.testing.assert_allclose(chunked[0], tasks, rtol=1e-14)
    np.testing.assert_allclose(chunked[1], overall, rtol=1e-14)
    holes = [strata[0].copy(), strata[1].copy()]
    holes[1][2, 3] = np.nan
    with_hole = compare(holes, seed=1)
    assert np.all(np.isnan(with_hole[0][1, 2])) and np.all(np.isnan(with_hole[1][2]))
    np.testing.assert_allclose(with_hole[0][0], tasks[0], rtol=1e-14)  # task 0 of every comparison as before
    others = [0, 1, 3, 4]
    np.testing.assert_allclose(with_hole[1][others], overall[others], rtol=1e-14)
    fast_tasks, fast_overall = compare(strata, seed=1, intervals=False)
    np.testing.assert_array_equal(fast_tasks[..., 0], tasks[..., 0])
    np.testing.assert_array_equal(fast_overall[:, 0], overall[:, 0])
    assert np.all(np.isnan(fast_tasks[..., 1:])) and np.all(np.isnan(fast_overall[:, 1:]))


def test_pairing_separates_what_the_episodes_spread():
    """Episodes whose IAEs span two decades, one entrant 10% better on each: the unpaired IQM CIs overlap, the
    paired ratio's CI excludes 1."""
    rng = np.random.default_rng(7)
    b = 10 ** rng.uniform(-4, -2, 32)
    a = 0.9 * b * np.exp(rng.normal(0, 0.02, 32))
    r = task_ratio(a, b)
    assert r.high < 1.0 and r.verdict == -1
    assert r.ratio == pytest.approx(0.9, abs=0.02)


def test_stratified_resampling_keeps_a_constant_task_constant():
    """A task whose log-ratio does not vary adds nothing to the spread: the overall CI (in log) is about half the
    varying task's (the mean of two tasks), not wider."""
    rng = np.random.default_rng(2)
    b = rng.lognormal(-6, 1, 32)
    varying = (b * np.exp(rng.normal(0.0, 0.3, 32)), b)
    alone = task_ratio(*varying)
    both = overall_ratio({"varying": varying, "constant": (b, b)})
    ratio = np.log(both.high / both.low) / np.log(alone.high / alone.low)
    assert 0.4 < ratio < 0.6


def test_log_ratios_floor_zero_iaes_and_check_shapes():
    assert log_ratios([0.0, IAE_FLOOR], [0.0, 0.0]).tolist() == [0.0, 0.0]
    with pytest.raises(ValueError, match="paired IAEs must be two equal"):
        log_ratios([1.0, 2.0], [1.0])
    with pytest.raises(ValueError, match=r"strata must be \(P, n_k\) arrays"):
        compare([np.zeros((2, 3)), np.zeros((3, 3))])
    with pytest.raises(ValueError, match="at least one task"):
        compare([])
