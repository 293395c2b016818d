"""The information ceiling: how often the leak belief's argmax is right with every latent known.

With infinitely many readings of every sensor in every cell (MEMS everywhere too), each cell's
readings reveal its three latents ``X_c`` and nothing more (SPEC.md section 2: the latents are
fixed per episode, readings are i.i.d. given them). The DPN's soft evidence becomes
``z_c = P(Gas_c | X_c)`` under a uniform Gas prior, and the leak belief eqs. 45-49 of it is the
exact posterior ``P(L | all latents)`` under the correct model. Reporting its argmax is the
Bayes decision given everything any policy could learn, so no policy's chance of a correct
report exceeds this accuracy (SPEC.md section 7: about 60%, 44%, 28%, 14% on 2x2, 3x3, 5x5,
10x10), and no policy's mean return exceeds `ceiling_return` of it.

Under reading B (``latents="step"``, SPEC.md section 2) every step draws fresh latents, so
unlimited readings reveal each cell's Gas value itself; the ceiling is then the accuracy of the
argmax of ``P(L | all Gas_c)`` (about 82% on 2x2 and 79% on 3x3), whatever the DPN model.

`information_ceiling` estimates it by Monte Carlo with a 95% Wilson interval;
`exact_information_ceiling` sums over every configuration of per-cell latent counts (the number
of true latents of a cell is a sufficient statistic; under reading B over every Gas
configuration), feasible up to about 9 cells (12 under reading B).
"""

from __future__ import annotations

import itertools
from functools import lru_cache

import numpy as np
from scipy.stats import binom, norm

from leak_env import core
from leak_env.core import check_grid, contamination_tables, distance_matrix
from leak_env.model import LATENT_READINGS, NATURE, SENSORS, SensorModel, resolve_scenario

_EXACT_LIMIT = 12  # cells: 4**12 = 16.8M latent-count configurations
_TIE = 1e-12  # relative tolerance under which two leak locations count as tied


def _latent_table(scenario: str | SensorModel, nature: SensorModel) -> tuple[float, float]:
    """``P(X=T | Gas=T), P(X=T | Gas=F)`` the helicopter's belief uses once latents are revealed.

    A causal DPN uses its own latent table (Table 1 in every preset scenario, so all ``corr_*``
    share one ceiling). A direct DPN has no latents; its ceiling is the Bayes bound of the true
    model, Mother Nature's table: no policy under any DPN model can beat that.
    """
    model = resolve_scenario(scenario)
    return model.latent if model.structure == "causal" else nature.latent


def _count_logits(latent: tuple[float, float]) -> np.ndarray:
    """``logit P(Gas | k of the cell's 3 latents true)``, uniform Gas prior: (4,) for k = 0..3."""
    w1, w0 = latent
    k = np.arange(len(SENSORS) + 1)
    return k * np.log(w1 / w0) + (len(SENSORS) - k) * np.log((1 - w1) / (1 - w0))


def _beliefs(lam: np.ndarray, rows: int, cols: int, p: float, rho: float) -> np.ndarray:
    q, log_q, log_1mq = contamination_tables(p, rho, rows + cols - 1)
    belief, _ = core.belief_batch(lam, q, log_q, log_1mq, distance_matrix(rows, cols))
    return belief


def _check_latents(latents: str) -> None:
    if latents not in LATENT_READINGS:
        raise ValueError(f"latents must be one of {list(LATENT_READINGS)}; got {latents!r}")


def _gas_log_likelihood(gas: np.ndarray, rows: int, cols: int, p: float, rho: float) -> np.ndarray:
    """``log P(Gas = gas | L = l)`` (eq. 42) of (n, cells) bool Gas values: (n, cells) over ``l``."""
    _, log_q, log_1mq = contamination_tables(p, rho, rows + cols - 1)
    d = distance_matrix(rows, cols)  # (l, c)
    with np.errstate(invalid="ignore"):
        terms = np.where(gas[:, None, :], log_q[d][None], log_1mq[d][None])  # (n, l, c)
    return terms.sum(axis=2)


def _argmax_set(score: np.ndarray, log_space: bool) -> np.ndarray:
    """(n, cells) bool: the locations tied at the maximum within `_TIE` (relative)."""
    top = score.max(axis=1, keepdims=True)
    if log_space:
        return score >= top + np.log1p(-_TIE)
    return score >= top * (1 - _TIE)


def wilson_interval(successes: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion."""
    if n <= 0:
        raise ValueError(f"n must be >= 1; got {n!r}")
    z = norm.ppf(0.5 + level / 2)
    phat = successes / n
    centre = (phat + z * z / (2 * n)) / (1 + z * z / n)
    half = z * np.sqrt(phat * (1 - phat) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return float(centre - half), float(centre + half)


def information_ceiling(
    rows: int,
    cols: int,
    n_samples: int,
    seed: int,
    scenario: str | SensorModel = "corr_corr",
    nature: SensorModel = NATURE,
    p: float = 1.0,
    rho: float = 0.2,
    latents: str = "episode",
) -> tuple[float, float, float]:
    """Monte Carlo estimate of the information ceiling with a 95% Wilson interval.

    Each sample draws a world from Mother Nature (leak uniform, ``Gas_c ~ Bernoulli(p rho**d)``,
    latents from ``nature``'s Table 1), reveals every latent, reports the argmax of the belief
    (ties uniformly at random) and checks it against the leak.

    Args:
        rows: grid rows.
        cols: grid columns.
        n_samples: Monte Carlo worlds (>= 1).
        seed: seed of the ``np.random.Generator`` the worlds come from.
        scenario: the DPN sensor model (see `_latent_table` for direct models).
        nature: Mother Nature's causal sensor model.
        p: ``P(Gas | leak here)`` (eq. 42).
        rho: contamination smoothing factor (eq. 42).
        latents: ``"episode"`` (reading A) or ``"step"`` (reading B: Gas itself is revealed).

    Returns:
        ``(accuracy, ci_low, ci_high)``.
    """
    check_grid(rows, cols)
    _check_latents(latents)
    if isinstance(n_samples, bool) or not isinstance(n_samples, (int, np.integer)) or n_samples < 1:
        raise ValueError(f"n_samples must be an integer >= 1; got {n_samples!r}")
    rng = np.random.default_rng(seed)
    cells = rows * cols
    dist = distance_matrix(rows, cols)
    logits = _count_logits(_latent_table(scenario, nature))
    w1, w0 = nature.latent
    hits = 0
    chunk = max(1, 2_000_000 // cells**2)
    for lo in range(0, n_samples, chunk):
        n = min(chunk, n_samples - lo)
        leak = rng.integers(0, cells, size=n)
        gas = rng.random((n, cells)) < p * rho ** dist[leak]
        true_latents = (rng.random((n, cells, len(SENSORS))) < np.where(gas, w1, w0)[..., None]).sum(axis=2)
        if latents == "step":
            tied = _argmax_set(_gas_log_likelihood(gas, rows, cols, p, rho), log_space=True)
        else:
            tied = _argmax_set(_beliefs(logits[true_latents], rows, cols, p, rho), log_space=False)
        pick = (rng.random(n) * tied.sum(axis=1)).astype(np.int64)
        declared = np.argmax(np.cumsum(tied, axis=1) > pick[:, None], axis=1)
        hits += int((declared == leak).sum())
    low, high = wilson_interval(hits, n_samples)
    return hits / n_samples, low, high


def exact_information_ceiling(
    rows: int,
    cols: int,
    scenario: str | SensorModel = "corr_corr",
    nature: SensorModel = NATURE,
    p: float = 1.0,
    rho: float = 0.2,
    latents: str = "episode",
) -> float:
    """The information ceiling summed exactly over all per-cell latent counts (up to 12 cells).

    ``accuracy = sum_k sum_{l in A(k)} P(L = l, k) / |A(k)|`` over configurations ``k`` of
    per-cell true-latent counts (0..3 each), ``A(k)`` the argmax set of the DPN's belief,
    ``P(k | L = l) = prod_c [q_lc Bin(k_c; 3, w_T) + (1 - q_lc) Bin(k_c; 3, w_F)]``.
    Under reading B (``latents="step"``) the sum runs over Gas configurations ``g`` instead,
    ``P(g | L = l) = prod_c q_lc^g_c (1 - q_lc)^(1 - g_c)``, with ``A(g)`` its own argmax set.
    """
    check_grid(rows, cols)
    _check_latents(latents)
    cells = rows * cols
    if cells > _EXACT_LIMIT:
        raise ValueError(f"exact enumeration is limited to {_EXACT_LIMIT} cells; use information_ceiling")
    if latents == "step":
        gas = np.array(list(itertools.product((False, True), repeat=cells)))
        log_like = _gas_log_likelihood(gas, rows, cols, p, rho)  # (configs, l)
        tied = _argmax_set(log_like, log_space=True)
        joint = np.exp(log_like) / cells
        return float((joint * tied / tied.sum(axis=1, keepdims=True)).sum())
    q, _, _ = contamination_tables(p, rho, rows + cols - 1)
    qd = q[distance_matrix(rows, cols)]  # (l, c)
    n_lat = len(SENSORS)
    w1, w0 = nature.latent
    like = np.stack([binom.pmf(np.arange(n_lat + 1), n_lat, w) for w in (w1, w0)])  # (gas, k)
    logits = _count_logits(_latent_table(scenario, nature))
    total = 0.0
    # Enumerate the first cells' counts in an outer loop to keep the batch at 4**8 rows.
    inner = min(cells, 8)
    grid = np.array(list(itertools.product(range(n_lat + 1), repeat=inner)))
    for head in itertools.product(range(n_lat + 1), repeat=cells - inner):
        counts = np.concatenate([np.broadcast_to(np.array(head, np.int64), (grid.shape[0], len(head))), grid], axis=1)
        # P(k, L = l) = (1/N) prod_c (q_lc like[T, k_c] + (1 - q_lc) like[F, k_c])
        per_cell = qd[None] * like[0][counts][:, None, :] + (1 - qd[None]) * like[1][counts][:, None, :]
        joint = per_cell.prod(axis=2) / cells  # (configs, l)
        tied = _argmax_set(_beliefs(logits[counts], rows, cols, p, rho), log_space=False)
        total += float((joint * tied / tied.sum(axis=1, keepdims=True)).sum())
    return total


CHEAP_EXACT_CELLS = 9
"""Grids up to this many cells get `exact_information_ceiling` from `ceiling_estimate` (under a second)."""


@lru_cache(maxsize=64)
def ceiling_estimate(rows: int, cols: int, samples: int = 200_000, seed: int = 0,
                     scenario: str = "corr_corr", latents: str = "episode") -> tuple[float, float, float]:
    """The information ceiling ``(accuracy, ci_low, ci_high)``: exact where it is cheap, else Monte Carlo.

    Up to `CHEAP_EXACT_CELLS` cells the exact sum (an interval of width 0); beyond, ``samples``
    Monte Carlo worlds from ``seed`` with their 95% Wilson interval (`information_ceiling`).
    Cached: tables that show one grid's ceiling twice compute it once.
    """
    if rows * cols <= CHEAP_EXACT_CELLS:
        accuracy = exact_information_ceiling(rows, cols, scenario, latents=latents)
        return accuracy, accuracy, accuracy
    return information_ceiling(rows, cols, samples, seed, scenario, latents=latents)


def ceiling_return(accuracy: float, wrong_report_reward: float = -1000.0, correct_report_reward: float = 0.0) -> float:
    """The return bound of a chance ``accuracy`` of a correct report, before any step costs.

    ``-1000 * (1 - accuracy)`` with the thesis's rewards; every policy also pays at least one
    step (-1) per sense or move before its report, so this bound is never reached.
    """
    return correct_report_reward * accuracy + wrong_report_reward * (1.0 - accuracy)
