"""Paired statistics: per-episode log-ratios, IQM, stratified bootstrap CIs, the win rule; values by hand."""

import numpy as np
import pytest

from quad_env.benchmark.paired import IAE_FLOOR, log_ratios, overall_ratio, task_ratio


def test_a_constant_ratio_is_its_own_ci():
    b = np.array([1e-3, 5e-2, 2e-4, 7e-3])
    r = task_ratio(0.8 * b, b)
    assert (r.ratio, r.low, r.high) == pytest.approx((0.8, 0.8, 0.8), rel=1e-14)
    assert r.verdict == -1
    both = overall_ratio({"t1": (0.8 * b, b), "t2": (2.0 * b, b)})
    assert (both.ratio, both.low, both.high) == pytest.approx((np.sqrt(0.8 * 2.0),) * 3, rel=1e-14)
    assert both.verdict == 1


def test_the_task_ratio_is_the_iqm_of_the_log_ratios():
    logs = np.array([0.0, 0.1, 0.2, 0.3, 5.0, -3.0, 0.15, 0.05])
    b = np.full(8, 1e-2)
    # sorted: -3, 0, 0.05, 0.1, 0.15, 0.2, 0.3, 5: the IQM drops two at each end, mean(0.05, 0.1, 0.15, 0.2)
    assert task_ratio(b * np.exp(logs), b).ratio == pytest.approx(np.exp(0.125), rel=1e-13)
    r = task_ratio(b * np.exp(logs), b, seed=0)
    assert (r.low, r.high) == pytest.approx((0.496585, 4.0552), rel=1e-5)  # pinned: scipy's percentile bootstrap


def test_the_overall_ratio_is_the_geometric_mean_of_the_task_ratios():
    rng = np.random.default_rng(4)
    per_task = {f"t{k}": (rng.lognormal(-6, 1, 16), rng.lognormal(-6, 1, 16)) for k in range(3)}
    tasks = [task_ratio(a, b).ratio for a, b in per_task.values()]
    overall = overall_ratio(per_task)
    assert overall.ratio == pytest.approx(np.prod(tasks) ** (1 / 3), rel=1e-13)
    assert overall.low < overall.ratio < overall.high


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
