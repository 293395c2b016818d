"""Statistics of study results: pure functions of arrays (rliable's metrics, in NumPy/SciPy).

rliable 1.2 does not import with pandas 3, so IQM, stratified bootstrap and probability of
improvement are computed here. Every random resampling takes an explicit seed.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy import stats as sps

from leak_env.evaluation import bootstrap_ci


class Interval(NamedTuple):
    """A point estimate with a 95% (by default) interval."""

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


def iqm(scores: np.ndarray) -> float:
    """Interquartile mean: the mean of the middle 50% of all scores."""
    return float(sps.trim_mean(np.asarray(scores, dtype=np.float64).ravel(), 0.25))


def stratified_bootstrap(
    scores: np.ndarray, statistic=iqm, n_boot: int = 2000, seed: int = 0, level: float = 0.95
) -> Interval:
    """``statistic`` of a (runs, tasks) score array with runs resampled within each task."""
    x = np.asarray(scores, dtype=np.float64)
    if x.ndim != 2 or x.size == 0:
        raise ValueError("scores must be a non-empty (runs, tasks) array")
    rng = np.random.default_rng(seed)
    runs, tasks = x.shape
    stats = np.empty(n_boot)
    for b in range(n_boot):
        idx = rng.integers(0, runs, size=(runs, tasks))
        stats[b] = statistic(np.take_along_axis(x, idx, axis=0))
    alpha = (1 - level) / 2
    low, high = np.quantile(stats, [alpha, 1 - alpha])
    return Interval(float(statistic(x)), float(low), float(high))


def probability_of_improvement(x: np.ndarray, y: np.ndarray) -> float:
    """``P(X > Y)`` averaged over tasks, ties counting 1/2 (rliable's definition).

    Args:
        x: (runs_x, tasks) scores of algorithm X.
        y: (runs_y, tasks) scores of algorithm Y on the same tasks.
    """
    x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
    if x.ndim != 2 or y.ndim != 2 or x.shape[1] != y.shape[1]:
        raise ValueError("x and y must be (runs, tasks) arrays over the same tasks")
    per_task = []
    for t in range(x.shape[1]):
        a, b = x[:, t][:, None], y[:, t][None, :]
        per_task.append(float(np.mean((a > b) + 0.5 * (a == b))))
    return float(np.mean(per_task))


def probability_of_improvement_ci(
    x: np.ndarray, y: np.ndarray, n_boot: int = 1000, seed: int = 0, level: float = 0.95
) -> Interval:
    """`probability_of_improvement` with runs of X and Y resampled within each task."""
    x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
    rng = np.random.default_rng(seed)
    stats = np.empty(n_boot)
    for b in range(n_boot):
        xi = np.take_along_axis(x, rng.integers(0, x.shape[0], size=x.shape), axis=0)
        yi = np.take_along_axis(y, rng.integers(0, y.shape[0], size=y.shape), axis=0)
        stats[b] = probability_of_improvement(xi, yi)
    alpha = (1 - level) / 2
    low, high = np.quantile(stats, [alpha, 1 - alpha])
    return Interval(probability_of_improvement(x, y), float(low), float(high))


def paired_difference(a: np.ndarray, b: np.ndarray, n_boot: int = 2000, seed: int = 0) -> Interval:
    """Mean of ``a - b`` over paired episodes (the same test seeds) with a bootstrap interval."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    if a.shape != b.shape:
        raise ValueError(f"paired samples must have the same shape; got {a.shape} and {b.shape}")
    return bootstrap_mean(a - b, n_boot=n_boot, seed=seed)


def normalised_score(value: np.ndarray, report_at_once: float, ceiling: float) -> np.ndarray:
    """``(value - report_at_once) / (ceiling - report_at_once)``: 0 = report at once, 1 = ceiling."""
    if ceiling == report_at_once:
        raise ValueError("ceiling and report_at_once must differ")
    return (np.asarray(value, np.float64) - report_at_once) / (ceiling - report_at_once)
