"""studies.stats and the tables of studies.summary against hand-computed values and rliable's formulas."""

import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps

from studies import stats, summary


def test_aggregates_on_hand_computed_scores():
    assert stats.iqm(np.arange(1, 9)) == pytest.approx(4.5)  # mean of 3, 4, 5, 6
    scores = np.array([[0.5, 1.2], [0.9, -0.1]])
    assert stats.median(scores) == pytest.approx(0.7)
    assert stats.mean(scores) == pytest.approx(0.625)
    assert stats.optimality_gap(scores) == pytest.approx((0.5 + 0.0 + 0.1 + 1.1) / 4)  # above 1 counts 0
    assert list(stats.AGGREGATES) == ["median", "iqm", "mean", "optimality_gap"]


def test_holm_steps_down_and_stays_monotone():
    # Sorted: 0.005*4 = 0.02, 0.01*3 = 0.03, 0.03*2 = 0.06, 0.04*1 = 0.04 -> raised to 0.06.
    assert stats.holm([0.01, 0.04, 0.03, 0.005]) == pytest.approx([0.03, 0.06, 0.06, 0.02])
    assert stats.holm([0.5, 0.9]) == pytest.approx([1.0, 1.0])  # capped at 1


def test_performance_profile_counts_runs_above_each_threshold():
    scores = np.array([[0.2, 0.6], [0.8, 1.0]])
    fraction, low, high = stats.performance_profile(scores, [0.0, 0.5, 0.9])
    assert fraction == pytest.approx([1.0, 0.75, 0.25])
    assert np.isnan(low).all() and np.isnan(high).all()  # 2 runs: no band
    many = np.tile(scores, (3, 1))  # 6 runs
    fraction, low, high = stats.performance_profile(many, [0.0, 0.5, 0.9])
    assert fraction == pytest.approx([1.0, 0.75, 0.25])
    assert (low <= fraction).all() and (fraction <= high).all() and low[0] == high[0] == 1.0


def test_probability_of_improvement_by_hand_and_its_interval():
    x = np.array([[1.0, 0.0], [3.0, 5.0]])
    y = np.array([[2.0, 5.0], [2.0, 1.0]])
    # task 0: pairs (1>2 no, 1>2 no, 3>2, 3>2) -> 0.5; task 1: (0>5, 0>1, 5=5 -> 1/2, 5>1) -> 0.375
    assert stats.probability_of_improvement(x, y) == pytest.approx((0.5 + 0.375) / 2)
    # Per task it is the Mann-Whitney U of x against y over runs_x * runs_y (rliable's definition).
    rng = np.random.default_rng(3)
    a, b = rng.normal(size=(7, 1)).round(1), rng.normal(size=(6, 1)).round(1)
    u = sps.mannwhitneyu(a[:, 0], b[:, 0]).statistic
    assert stats.probability_of_improvement(a, b) == pytest.approx(u / (7 * 6))
    few = stats.probability_of_improvement_ci(x, y)
    assert few.mean == pytest.approx(0.4375) and np.isnan(few.ci_low) and np.isnan(few.ci_high)
    better = stats.probability_of_improvement_ci(np.full((5, 2), 1.0), np.zeros((6, 2)))
    assert better == (1.0, 1.0, 1.0)
    mixed = stats.probability_of_improvement_ci(rng.normal(0.5, 1, (10, 3)), rng.normal(0, 1, (10, 3)))
    assert 0 < mixed.ci_low < mixed.mean < mixed.ci_high < 1


def test_stratified_bootstrap_resamples_within_tasks_like_rliable():
    # Task 0 scores 0, task 1 scores 10: resampling runs within each task leaves the mean 5 in
    # every replicate; a bootstrap pooling the tasks' runs would not.
    scores = np.column_stack([np.zeros(6), np.full(6, 10.0)])
    assert stats.stratified_bootstrap(scores, stats.mean) == (5.0, 5.0, 5.0)
    # Against a plain loop of rliable's StratifiedBootstrap: per replicate, each task's runs drawn
    # with replacement, then the percentile interval of the statistic.
    x = np.random.default_rng(1).normal(size=(8, 3))
    rng = np.random.default_rng(7)
    reps = []
    for _ in range(500):
        idx = rng.integers(0, 8, size=(8, 3))
        reps.append(stats.iqm(np.take_along_axis(x, idx, axis=0)))
    expected = (stats.iqm(x), *np.quantile(reps, [0.025, 0.975]))
    assert stats.stratified_bootstrap(x, stats.iqm, n_boot=500, seed=7) == pytest.approx(expected)
    assert np.isnan(stats.stratified_bootstrap(x[:4]).ci_low)  # 4 runs: no interval


def test_paired_effect_size_p_value_and_runs_rule():
    a, b = np.array([1.0, 2.0, 3.0, 4.0]), np.array([0.0, 0.0, 0.0, 4.0])
    d = a - b  # 1, 2, 3, 0: mean 1.5, sample sd sqrt(5/3)
    assert stats.paired_effect_size(a, b).mean == pytest.approx(1.5 / np.sqrt(5 / 3))
    assert stats.paired_p_value(a, b) == pytest.approx(sps.ttest_rel(a, b).pvalue)
    assert stats.paired_p_value(a, a) == 1.0 and stats.paired_effect_size(a, a) == (0.0, 0.0, 0.0)
    wide = stats.paired_effect_size(np.tile(a, 25), np.tile(b, 25))
    assert wide.ci_low < wide.mean < wide.ci_high
    assert d.mean() == stats.paired_difference(a, b).mean
    with pytest.raises(ValueError, match="same shape"):
        stats.paired_difference([1.0], [1.0, 2.0])
    assert np.isnan(stats.mean_over_runs([1.0, 2.0, 3.0, 4.0]).ci_low)
    five = stats.mean_over_runs([1.0, 2.0, 3.0, 4.0, 5.0])
    assert five.ci_low < 3.0 < five.ci_high
    assert stats.bootstrap_mean([4.0]) == (4.0, 4.0, 4.0)
    interval = stats.bootstrap_mean(np.array([0.0, 1.0] * 50), seed=1)
    assert interval.mean == 0.5 and 0.38 < interval.ci_low < 0.5 < interval.ci_high < 0.62
    assert stats.normalised_score(-889.0, -889.0, -560.0) == 0.0
    assert stats.normalised_score(-560.0, -889.0, -560.0) == 1.0


@pytest.fixture
def runs(monkeypatch):
    """Per-run rows of a learner (6 runs, or 2) and a deterministic reference on two 2x2 settings."""
    # 2x2 report at once: -750
    monkeypatch.setattr(summary, "ceiling_return", lambda rows, cols, latents="episode": -400.0)
    rng = np.random.default_rng(0)
    out = []
    for _ in ("corr_corr", "corr_soft"):
        for seed in range(6):
            out.append(dict(agent="linear_q", representation="ego_0", gamma="1", run_seed=seed,
                            mean_return=-600.0 + rng.normal(0, 30), correct_rate=0.5, abort_rate=0.0,
                            mean_length=10.0 + seed))
            out.append(dict(agent="seek", representation="belief_state", gamma="na", run_seed=seed,
                            mean_return=-575.0, correct_rate=0.6, abort_rate=0.0, mean_length=12.0))
            if seed < 2:
                out.append(dict(agent="dqn", representation="ego_0", gamma="1", run_seed=seed,
                                mean_return=-700.0 - 10 * seed, correct_rate=0.3, abort_rate=0.1,
                                mean_length=20.0))
    frame = pd.DataFrame(out).assign(rows=2, cols=2, episodes=100)
    frame = frame.assign(scenario=np.repeat(["corr_corr", "corr_soft"], len(frame) // 2))
    return summary._with_normalised(frame)


def test_summary_says_runs_below_five_and_maps_intervals_to_normalised_scores(runs):
    episodes = {m: stats.Interval(-575.0, -600.0, -550.0) for m in summary.EPISODE_METRICS}
    table = summary.summary_table(runs, lambda key: episodes).set_index(["agent", "scenario"])
    assert table.loc[("dqn", "corr_corr"), "ci_over"] == "runs < 5"
    assert np.isnan(table.loc[("dqn", "corr_corr"), "mean_return_ci_low"])
    assert table.loc[("linear_q", "corr_corr"), "ci_over"] == "runs"
    seek = table.loc[("seek", "corr_corr")]
    assert seek["ci_over"] == "episodes" and seek["mean_return_ci_low"] == -600.0
    # (return - report at once) / (ceiling - report at once), bounds included: -600 -> 150/350.
    assert seek["normalised_score_ci_low"] == pytest.approx(150 / 350)
    assert seek["normalised_score_mean"] == pytest.approx(175 / 350)


def _episodes(agent: str, runs: dict[int, np.ndarray]) -> pd.DataFrame:
    """Test rows of ``agent`` on one 2x2 setting: per run seed, the returns of episodes 0, 1, ..."""
    frames = [pd.DataFrame({"run_seed": seed, "episode_seed": np.arange(len(returns)), "return": returns,
                            "outcome": np.where(returns > -500, "correct", "wrong"), "length": 3})
              for seed, returns in runs.items()]
    return pd.concat(frames, ignore_index=True).assign(agent=agent, representation="belief_state", gamma="na",
                                                       rows=2, cols=2, scenario="corr_corr")


def test_identical_runs_count_each_episode_once():
    """Five identical runs of a deterministic policy are five copies of each episode: their interval
    over episodes is that of one run (pooled copies narrowed it by about sqrt(5)); runs that differ
    enter an episode's mean."""
    returns = np.where(np.random.default_rng(1).random(60) < 0.4, -3.0, -1003.0)
    key = ("seek", "belief_state", "na", 2, 2, "corr_corr")
    one = summary._episode_intervals(_episodes("seek", {0: returns}))(key)
    five = summary._episode_intervals(_episodes("seek", dict.fromkeys(range(5), returns)))(key)
    assert one == five and one["mean_return"] == stats.bootstrap_mean(returns)
    pooled = stats.bootstrap_mean(np.tile(returns, 5))  # the copies resampled as if 300 episodes
    width = one["mean_return"].ci_high - one["mean_return"].ci_low
    assert width > 200 and pooled.ci_high - pooled.ci_low < 0.6 * width
    halves = summary._episode_intervals(_episodes("seek", {0: returns, 1: returns + 10.0}))(key)
    assert halves["mean_return"] == stats.bootstrap_mean(returns + 5.0)


def test_aggregate_table_is_long_form_with_intervals(runs):
    table = summary.aggregate_table(runs)
    lq = table[(table.agent == "linear_q/ego_0/1") & (table.other == "")].set_index("metric")
    assert list(lq.index) == ["median", "iqm", "mean", "optimality_gap"]
    assert (lq["ci_low"] <= lq["estimate"]).all() and (lq["estimate"] <= lq["ci_high"]).all()
    assert set(lq["ci_over"]) == {"runs"} and set(lq["tasks"]) == {2}
    scores = runs[runs.agent == "linear_q"]["normalised_score"]
    assert lq.loc["mean", "estimate"] == pytest.approx(scores.mean())
    poi = table[table.metric == "p_improvement"].set_index(["agent", "other"])["estimate"]
    pair = ("linear_q/ego_0/1", "seek/belief_state/na")
    assert poi[pair] + poi[pair[::-1]] == pytest.approx(1.0)
    assert "dqn/ego_0/1" in set(table.agent)  # 2 runs: estimates, no intervals
    dqn = table[table.agent == "dqn/ego_0/1"]
    assert set(dqn["ci_over"]) == {"runs < 5"} and dqn["ci_low"].isna().all()


def test_difference_of_means_resamples_each_sample_on_its_own():
    same = stats.difference_of_means(np.full(5, 5.0), np.full(6, 2.0))
    assert same == (3.0, 3.0, 3.0)  # no spread, no interval width
    a, b = np.array([1.0, 2.0, 3.0, 4.0, 5.0]), np.array([5.0, 4.0, 3.0, 2.0, 1.0])
    unpaired = stats.difference_of_means(a, b)
    assert unpaired.mean == 0.0
    # Paired, a - b is -4..4 (mean 0); unpaired, each mean of 5 resampled values stays within 1..5
    # and the interval is about +-2 wide: neither paired nor degenerate.
    assert -4.0 < unpaired.ci_low < -0.5 and 0.5 < unpaired.ci_high < 4.0
    few = stats.difference_of_means(np.array([1.0, 3.0]), np.arange(5.0))
    assert few.mean == 0.0 and np.isnan(few.ci_low)
    with pytest.raises(ValueError, match="non-empty 1-d"):
        stats.difference_of_means(np.array([]), np.ones(5))
