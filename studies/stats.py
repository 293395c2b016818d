"""Statistics of study results: pure functions of arrays, rliable's metrics in NumPy/SciPy.

rliable (Agarwal et al., 2021, "Deep RL at the edge of the statistical precipice") is not
installable here (no wheel in the package index; rliable 1.2 also fails to import with pandas 3
on arch 7), so its metrics are written out following its published definitions and tested
against hand-computed values:

- scores are (runs, tasks) arrays of normalised scores (0 = report at once, 1 = information
  ceiling);
- `median`, `iqm`, `mean` and `optimality_gap` aggregate all runs of all tasks;
- `stratified_bootstrap` resamples runs with replacement *within each task* and takes the
  percentile interval (rliable's ``get_interval_estimates``);
- `performance_profile` is the fraction of runs above each threshold (``score_distributions``);
- `probability_of_improvement` is the Mann-Whitney statistic per task averaged over tasks.

Intervals over runs need at least `MIN_RUNS` runs; with fewer, callers write "runs < 5" and no
interval (the percentile interval of two runs is their minimum and maximum). Every random
resampling takes an explicit seed.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import NamedTuple

import numpy as np
from scipy import stats as sps

from leak_env.evaluation import bootstrap_ci

MIN_RUNS = 5
"""Fewest runs an interval over runs is computed from."""
TOO_FEW_RUNS = f"runs < {MIN_RUNS}"
"""What a table says in place of an interval over fewer than `MIN_RUNS` runs."""
NAN = float("nan")


class Interval(NamedTuple):
    """A point estimate with a 95% (by default) interval (NaN bounds: no interval)."""

    mean: float
    ci_low: float
    ci_high: float


def bootstrap_mean(values: np.ndarray, n_boot: int = 2000, seed: int = 0, level: float = 0.95) -> Interval:
    """Mean of ``values`` with a percentile-bootstrap interval (degenerate for one value)."""
    x = np.asarray(values, dtype=np.float64)
    if x.size == 0:
        raise ValueError("values must not be empty")
    if x.size == 1:
        return Interval(float(x[0]), float(x[0]), float(x[0]))
    low, high = bootstrap_ci(x, np.random.default_rng(seed), n_boot, level)
    return Interval(float(x.mean()), float(low), float(high))


def mean_over_runs(values: np.ndarray, n_boot: int = 2000, seed: int = 0) -> Interval:
    """`bootstrap_mean` of per-run values, without an interval below `MIN_RUNS` runs."""
    x = np.asarray(values, dtype=np.float64)
    if x.size < MIN_RUNS:
        return Interval(float(x.mean()), NAN, NAN)
    return bootstrap_mean(x, n_boot, seed)


# --- aggregate metrics of a (runs, tasks) score array (rliable.metrics) ---------------------

def median(scores: np.ndarray) -> float:
    """Median of all runs' scores."""
    return float(np.median(np.asarray(scores, dtype=np.float64)))


def iqm(scores: np.ndarray) -> float:
    """Interquartile mean: the mean of the middle 50% of all scores (25% trimmed each side)."""
    return float(sps.trim_mean(np.asarray(scores, dtype=np.float64).ravel(), 0.25))


def mean(scores: np.ndarray) -> float:
    """Mean of all runs' scores."""
    return float(np.mean(np.asarray(scores, dtype=np.float64)))


def optimality_gap(scores: np.ndarray, target: float = 1.0) -> float:
    """How far the scores fall short of ``target`` on average: ``mean(max(target - score, 0))``."""
    return float(np.mean(np.maximum(target - np.asarray(scores, dtype=np.float64), 0.0)))


AGGREGATES: dict[str, Callable[[np.ndarray], float]] = {
    "median": median, "iqm": iqm, "mean": mean, "optimality_gap": optimality_gap,
}
"""The aggregate metrics of `aggregate.csv` and the interval-estimate figure, in their order."""


def _check_scores(scores: np.ndarray) -> np.ndarray:
    x = np.asarray(scores, dtype=np.float64)
    if x.ndim != 2 or x.size == 0:
        raise ValueError(f"scores must be a non-empty (runs, tasks) array; got shape {x.shape}")
    return x


def _resampled(x: np.ndarray, rng: np.random.Generator, n_boot: int) -> np.ndarray:
    """(n_boot, runs, tasks): runs drawn with replacement within each task (stratified)."""
    runs, tasks = x.shape
    idx = rng.integers(0, runs, size=(n_boot, runs, tasks))
    return x[idx, np.arange(tasks)]


def stratified_bootstrap(
    scores: np.ndarray, statistic: Callable[[np.ndarray], float] = iqm, n_boot: int = 2000, seed: int = 0,
    level: float = 0.95,
) -> Interval:
    """``statistic`` of a (runs, tasks) array with a stratified-bootstrap percentile interval.

    Fewer than `MIN_RUNS` runs per task give the point estimate with NaN bounds.
    """
    x = _check_scores(scores)
    if x.shape[0] < MIN_RUNS:
        return Interval(statistic(x), NAN, NAN)
    boots = _resampled(x, np.random.default_rng(seed), n_boot)
    values = np.array([statistic(b) for b in boots])
    alpha = (1 - level) / 2
    low, high = np.quantile(values, [alpha, 1 - alpha])
    return Interval(statistic(x), float(low), float(high))


def performance_profile(
    scores: np.ndarray, thresholds: Sequence[float], n_boot: int = 2000, seed: int = 0, level: float = 0.95,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fraction of runs (all tasks pooled) with a score above each threshold, with a band.

    Returns (fraction, low, high), each of ``len(thresholds)``; the band is the stratified
    bootstrap's percentile interval, NaN below `MIN_RUNS` runs.
    """
    x = _check_scores(scores)
    tau = np.asarray(thresholds, dtype=np.float64)
    fraction = (x.ravel()[:, None] > tau[None, :]).mean(axis=0)
    if x.shape[0] < MIN_RUNS:
        return fraction, np.full_like(tau, np.nan), np.full_like(tau, np.nan)
    boots = _resampled(x, np.random.default_rng(seed), n_boot).reshape(n_boot, -1)
    curves = (boots[:, :, None] > tau[None, None, :]).mean(axis=1)
    alpha = (1 - level) / 2
    low, high = np.quantile(curves, [alpha, 1 - alpha], axis=0)
    return fraction, low, high


def _improvement(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``P(X > Y)`` of (..., runs_x, tasks) and (..., runs_y, tasks) arrays, ties 1/2, mean over tasks."""
    a, b = x[..., :, None, :], y[..., None, :, :]
    per_task = ((a > b) + 0.5 * (a == b)).mean(axis=(-3, -2))
    return per_task.mean(axis=-1)


def probability_of_improvement(x: np.ndarray, y: np.ndarray) -> float:
    """``P(X > Y)`` averaged over tasks, ties counting 1/2 (rliable's definition).

    Per task this is the Mann-Whitney U statistic of X's runs against Y's divided by
    ``runs_x * runs_y``.

    Args:
        x: (runs_x, tasks) scores of algorithm X.
        y: (runs_y, tasks) scores of algorithm Y on the same tasks.
    """
    x, y = _check_scores(x), _check_scores(y)
    if x.shape[1] != y.shape[1]:
        raise ValueError("x and y must be (runs, tasks) arrays over the same tasks")
    return float(_improvement(x, y))


def probability_of_improvement_ci(
    x: np.ndarray, y: np.ndarray, n_boot: int = 2000, seed: int = 0, level: float = 0.95
) -> Interval:
    """`probability_of_improvement` with runs of X and Y resampled within each task.

    NaN bounds where either has fewer than `MIN_RUNS` runs.
    """
    point = probability_of_improvement(x, y)
    x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
    if min(x.shape[0], y.shape[0]) < MIN_RUNS:
        return Interval(point, NAN, NAN)
    rng = np.random.default_rng(seed)
    values = _improvement(_resampled(x, rng, n_boot), _resampled(y, rng, n_boot))
    alpha = (1 - level) / 2
    low, high = np.quantile(values, [alpha, 1 - alpha])
    return Interval(point, float(low), float(high))


# --- paired comparisons on the shared test bank -----------------------------------------------

def paired_difference(a: np.ndarray, b: np.ndarray, n_boot: int = 2000, seed: int = 0) -> Interval:
    """Mean of ``a - b`` over paired episodes (the same test seeds) with a bootstrap interval."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    if a.shape != b.shape:
        raise ValueError(f"paired samples must have the same shape; got {a.shape} and {b.shape}")
    return bootstrap_mean(a - b, n_boot=n_boot, seed=seed)


def _dz(d: np.ndarray) -> np.ndarray:
    """Cohen's d_z along the last axis: mean difference over its standard deviation (0 if both are 0)."""
    m, s = d.mean(axis=-1), d.std(axis=-1, ddof=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(s > 0, m / np.where(s > 0, s, 1.0), np.where(m == 0, 0.0, np.sign(m) * np.inf))


def paired_effect_size(a: np.ndarray, b: np.ndarray, n_boot: int = 2000, seed: int = 0,
                       level: float = 0.95) -> Interval:
    """Cohen's d_z of paired samples (mean of ``a - b`` over its standard deviation), bootstrapped.

    Differences that are all equal give 0 (all zero) or +-inf, without an interval.
    """
    d = np.asarray(a, np.float64) - np.asarray(b, np.float64)
    if d.size < 2:
        raise ValueError("an effect size needs at least two paired samples")
    point = float(_dz(d))
    if not np.isfinite(point) or d.std() == 0:
        return Interval(point, point, point) if point == 0 else Interval(point, NAN, NAN)
    idx = np.random.default_rng(seed).integers(0, d.size, size=(n_boot, d.size))
    values = _dz(d[idx])
    alpha = (1 - level) / 2
    low, high = np.quantile(values[np.isfinite(values)], [alpha, 1 - alpha])
    return Interval(point, float(low), float(high))


def paired_p_value(a: np.ndarray, b: np.ndarray) -> float:
    """Two-sided paired t-test p-value of ``mean(a - b) == 0`` (1 where every difference is 0)."""
    d = np.asarray(a, np.float64) - np.asarray(b, np.float64)
    if np.all(d == d[0]):
        return 1.0 if d[0] == 0 else 0.0
    return float(sps.ttest_1samp(d, 0.0).pvalue)


def holm(p_values: Sequence[float]) -> np.ndarray:
    """Holm's step-down adjusted p-values (family-wise error control over all of ``p_values``).

    The i-th smallest of m p-values is multiplied by ``m - i`` (i from 0), made non-decreasing
    in that order and capped at 1; reject where the adjusted value is below the level.
    """
    p = np.asarray(p_values, dtype=np.float64)
    order = np.argsort(p, kind="stable")
    m = p.size
    stepped = np.maximum.accumulate((m - np.arange(m)) * p[order])
    out = np.empty(m)
    out[order] = np.minimum(stepped, 1.0)
    return out


def normalised_score(value: np.ndarray, report_at_once: float, ceiling: float) -> np.ndarray:
    """``(value - report_at_once) / (ceiling - report_at_once)``: 0 = report at once, 1 = ceiling."""
    if ceiling == report_at_once:
        raise ValueError("ceiling and report_at_once must differ")
    return (np.asarray(value, np.float64) - report_at_once) / (ceiling - report_at_once)


PLATEAU, IMPROVING, DECLINING = "plateau", "still improving", "declining"
"""The verdicts of `plateau_verdict`."""


def block_difference(later: np.ndarray, earlier: np.ndarray, n_boot: int = 2000, seed: int = 0) -> Interval:
    """Paired over runs: the mean of ``later - earlier`` (one value per run each) with its bootstrap interval.

    The runs' test points of two blocks of the same runs (e.g. the last and the one at half the
    budget); NaN bounds below `MIN_RUNS` runs.
    """
    a, b = np.asarray(later, dtype=np.float64), np.asarray(earlier, dtype=np.float64)
    if a.shape != b.shape or a.ndim != 1 or a.size == 0:
        raise ValueError(f"later and earlier must be non-empty 1-d arrays of one value per run; "
                         f"got {a.shape}, {b.shape}")
    if a.size < MIN_RUNS:
        return Interval(float((a - b).mean()), NAN, NAN)
    return paired_difference(a, b, n_boot, seed)


def plateau_verdict(difference: Interval) -> str:
    """`IMPROVING` where a `block_difference` interval lies above 0, `DECLINING` below, else `PLATEAU`.

    Without an interval (fewer than `MIN_RUNS` runs) the answer is `TOO_FEW_RUNS`.
    """
    if np.isnan(difference.ci_low) or np.isnan(difference.ci_high):
        return TOO_FEW_RUNS
    if difference.ci_low > 0:
        return IMPROVING
    if difference.ci_high < 0:
        return DECLINING
    return PLATEAU


def difference_of_means(a: np.ndarray, b: np.ndarray, n_boot: int = 2000, seed: int = 0,
                        level: float = 0.95) -> Interval:
    """``mean(a) - mean(b)`` of two independent samples (the runs of two studies), bootstrapped.

    Each sample is resampled with replacement on its own (nothing pairs a run of one with a run
    of the other); the percentile interval of the difference. NaN bounds where either has fewer
    than `MIN_RUNS` values.
    """
    x, y = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if x.ndim != 1 or y.ndim != 1 or x.size == 0 or y.size == 0:
        raise ValueError(f"a and b must be non-empty 1-d arrays; got shapes {x.shape} and {y.shape}")
    point = float(x.mean() - y.mean())
    if min(x.size, y.size) < MIN_RUNS:
        return Interval(point, NAN, NAN)
    rng = np.random.default_rng(seed)
    values = (x[rng.integers(0, x.size, size=(n_boot, x.size))].mean(axis=1)
              - y[rng.integers(0, y.size, size=(n_boot, y.size))].mean(axis=1))
    alpha = (1 - level) / 2
    low, high = np.quantile(values, [alpha, 1 - alpha])
    return Interval(point, float(low), float(high))
