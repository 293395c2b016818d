"""Numerical stability: long episodes, huge counts, saturated soft evidence, property tests.

The references here are plain-NumPy brute-force implementations of SPEC.md sections 3 and 4,
written in log space independently of leak_env.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.special import expit, logsumexp

import leak_env

SENSORS = ("ion", "cond", "mems")


def distances(rows: int, cols: int) -> np.ndarray:
    cells = [(y, x) for y in range(rows) for x in range(cols)]
    return np.array([[abs(a - c) + abs(b - d) for (c, d) in cells] for (a, b) in cells])


def brute_log_factors(z: np.ndarray, p: float, rho: float) -> np.ndarray:
    """log P(L=l, xi) up to a constant: sum_c log(q_lc z_c + (1 - q_lc)(1 - z_c)), q = p rho**d."""
    rows, cols = z.shape
    zf = z.ravel()
    with np.errstate(divide="ignore"):
        q = p * np.power(rho, distances(rows, cols).astype(float))
        terms = np.logaddexp(np.log(q) + np.log(zf)[None, :], np.log1p(-q) + np.log1p(-zf)[None, :])
    return terms.sum(axis=1)


def brute_leak_belief(z: np.ndarray, p: float, rho: float) -> np.ndarray | None:
    """SPEC section 4 over all cells in log space; None when every location is impossible."""
    total = brute_log_factors(z, p, rho)
    if not np.isfinite(total).any():
        return None
    return np.exp(total - logsumexp(total)).reshape(z.shape)


def brute_log_likelihoods(counts, model: leak_env.SensorModel):
    """(log P(readings_c | Gas=T), log P(readings_c | Gas=F)) per cell, SPEC section 3, log space."""
    shape = counts["ion"].shape[1:]
    log_t, log_f = np.zeros(shape), np.zeros(shape)
    for s in SENSORS:
        kt, kf = counts[s][0].astype(float), counts[s][1].astype(float)
        pt, pf = getattr(model, s)
        lt = kt * np.log(pt) + kf * np.log1p(-pt)  # all readings given parent T
        lf = kt * np.log(pf) + kf * np.log1p(-pf)
        if model.structure == "causal":
            a1, a0 = model.latent
            log_t += np.logaddexp(np.log(a1) + lt, np.log1p(-a1) + lf)
            log_f += np.logaddexp(np.log(a0) + lt, np.log1p(-a0) + lf)
        else:
            log_t += lt
            log_f += lf
    return log_t, log_f


def brute_soft_evidence(counts, model) -> np.ndarray:
    log_t, log_f = brute_log_likelihoods(counts, model)
    return expit(log_t - log_f)


def brute_posterior_from_counts(counts, model, p=1.0, rho=0.2) -> np.ndarray:
    """P(L | readings) straight from the likelihoods (never through z, which may saturate)."""
    log_t, log_f = brute_log_likelihoods(counts, model)
    rows, cols = log_t.shape
    with np.errstate(divide="ignore"):
        q = p * np.power(rho, distances(rows, cols).astype(float))
        terms = np.logaddexp(np.log(q) + log_t.ravel()[None, :], np.log1p(-q) + log_f.ravel()[None, :])
    total = terms.sum(axis=1)
    return np.exp(total - logsumexp(total)).reshape(rows, cols)


# ---------------------------------------------------------------- long episodes


@pytest.mark.parametrize("scenario", list(leak_env.SCENARIOS))
def test_2500_steps_of_sensing_stay_finite(scenario):
    rows, cols = 3, 3
    env = gym.make("LeakDetection-v0", rows=rows, cols=cols, scenario=scenario, representation="ego_1",
                   max_steps=2500)
    obs, info = env.reset(seed=11)
    here = info["position"]
    for step in range(1, 2501):
        obs, reward, terminated, truncated, info = env.step(4)
        b = info["leak_belief"]
        assert np.all(np.isfinite(b)) and b.min() >= 0.0, step
        assert abs(b.sum() - 1.0) < 1e-12, step
        assert np.all(np.isfinite(obs)), step
        assert terminated == (step == 2500) and not truncated
        if step % 50 == 0:
            z = info["soft_evidence"]
            assert np.all(np.isfinite(z)) and z.min() >= 0 and z.max() <= 1
    assert info["outcome"] == "abort"
    counts = info["reading_counts"]
    np.testing.assert_array_equal(counts["ion"].sum(axis=0), 12_500)
    np.testing.assert_array_equal(counts["cond"].sum(axis=0), 7_500)
    assert counts["mems"][:, here[0], here[1]].sum() == 2500 and counts["mems"].sum() == 2500
    model = leak_env.SCENARIOS[scenario]
    np.testing.assert_allclose(info["leak_belief"], brute_posterior_from_counts(counts, model),
                               rtol=0, atol=1e-9)


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["corr_corr", "wrong_hard"])
def test_2500_steps_10x10_match_brute_force(scenario):
    """Set C's grid and budget: a wandering policy, checked against the brute force every 250 steps."""
    env = gym.make("LeakDetection-v0", rows=10, cols=10, scenario=scenario, representation="ego_5",
                   max_steps=2500)
    env.reset(seed=5)
    rng = np.random.default_rng(5)
    model = leak_env.SCENARIOS[scenario]
    for step in range(1, 2501):
        _, _, terminated, _, info = env.step(int(rng.integers(0, 5)))
        assert abs(info["leak_belief"].sum() - 1.0) < 1e-12
        if step % 250 == 0:
            expected = brute_posterior_from_counts(info["reading_counts"], model)
            np.testing.assert_allclose(info["leak_belief"], expected, rtol=0, atol=1e-9)
    assert terminated and info["outcome"] == "abort"


@pytest.mark.parametrize(("rows", "cols"), [(5, 5), (10, 10), (3, 7)])
def test_log_space_belief_with_flushes_matches_brute_force(rows, cols):
    """Evidence whose |log-odds| add up to many times the product limit (600): products flushed
    into the log-sum many times, cells beyond the limit and +-inf in log space throughout."""
    from leak_env.core import belief_batch, contamination_tables, distance_matrix

    rng = np.random.default_rng(rows * cols)
    cells = rows * cols
    lam = rng.normal(0.0, 1.0, (40, cells)) * rng.choice([3.0, 30.0, 300.0], (40, 1))
    lam[rng.random((40, cells)) < 0.05] = 700.0
    lam[rng.random((40, cells)) < 0.02] = -np.inf
    lam[rng.random((40, cells)) < 0.02] = np.inf
    small = np.where(np.abs(lam) <= 600, np.abs(lam), 0.0)
    assert (small.sum(axis=1) > 2 * 600).sum() >= 10  # at least two flushes in a quarter of them
    q, log_q, log_1mq = contamination_tables(1.0, 0.2, rows + cols - 1)
    belief, ok = belief_batch(lam, q, log_q, log_1mq, distance_matrix(rows, cols))
    for b in range(40):
        z = expit(lam[b]).reshape(rows, cols)
        with np.errstate(divide="ignore", invalid="ignore"):
            expected = brute_leak_belief(z, 1.0, 0.2)
        if expected is None or not np.isfinite(expected).all():
            continue  # impossible evidence (+inf and -inf at a zero-q distance): covered elsewhere
        assert ok[b]
        np.testing.assert_allclose(belief[b].reshape(rows, cols), expected, rtol=0, atol=1e-9)


@pytest.mark.parametrize("scenario", list(leak_env.SCENARIOS))
def test_soft_evidence_huge_counts(scenario):
    model = leak_env.SCENARIOS[scenario]
    cases = [
        (12_500, 0, 0, 0, 0, 0),
        (0, 12_500, 0, 0, 0, 0),
        (12_500, 12_500, 7_500, 0, 2_500, 0),
        (6_300, 6_200, 3_700, 3_800, 1_200, 1_300),
        (10**6, 0, 0, 10**6, 10**5, 10**5),
        (0, 10**7, 0, 10**7, 0, 10**7),
    ]
    for it, if_, ct, cf, mt, mf in cases:
        counts = {
            "ion": np.array([it, if_]).reshape(2, 1, 1),
            "cond": np.array([ct, cf]).reshape(2, 1, 1),
            "mems": np.array([mt, mf]).reshape(2, 1, 1),
        }
        z = leak_env.soft_evidence(counts, scenario)
        assert np.all(np.isfinite(z)) and 0.0 <= z[0, 0] <= 1.0
        # Log-likelihoods of n readings carry an absolute rounding error of order n * eps, both here
        # and in the brute force, so the tolerance grows with the number of readings.
        tol = max(1e-12, 1e-15 * (it + if_ + ct + cf + mt + mf))
        assert z[0, 0] == pytest.approx(brute_soft_evidence(counts, model)[0, 0], abs=tol)


# ---------------------------------------------------------------- saturated z


def test_leak_belief_with_exact_zero_and_one_by_hand():
    """1x3, z = (1, 0.5, 0), p = 1, rho = 0.5 (q = 1, 0.5, 0.25 at d = 0, 1, 2):
    L=0: 1 * 0.5 * 0.75 = 0.375;  L=1: 0.5 * 0.5 * 0.5 = 0.125;  L=2: 0.25 * 0.5 * 0 = 0."""
    b = leak_env.leak_belief(np.array([[1.0, 0.5, 0.0]]), p=1.0, rho=0.5)
    np.testing.assert_allclose(b, [[0.75, 0.25, 0.0]], rtol=0, atol=1e-15)


def test_leak_belief_all_zero_soft_contamination_by_hand():
    """1x3, z = 0 everywhere, p = 0.5, rho = 0.5: L=0: 0.5 * 0.75 * 0.875 = 0.328125,
    L=1: 0.75 * 0.5 * 0.75 = 0.28125, L=2 as L=0; total 0.9375 -> (0.35, 0.3, 0.35)."""
    b = leak_env.leak_belief(np.zeros((1, 3)), p=0.5, rho=0.5)
    np.testing.assert_allclose(b, [[0.35, 0.3, 0.35]], rtol=0, atol=1e-14)


def test_leak_belief_all_one():
    # p = 1, rho = 1: every q is 1, every factor 1: uniform.
    np.testing.assert_allclose(leak_env.leak_belief(np.ones((2, 2)), 1.0, 1.0), 0.25, atol=1e-15)
    # p = 1, rho = 0.5 on 1x3: L=0: 1 * 0.5 * 0.25, L=1: 0.5 * 1 * 0.5, L=2 as L=0 -> (1/4, 1/2, 1/4).
    np.testing.assert_allclose(leak_env.leak_belief(np.ones((1, 3)), 1.0, 0.5), [[0.25, 0.5, 0.25]],
                               atol=1e-15)


def test_leak_belief_rho_zero_pins_the_leak():
    """rho = 0, p = 1: gas only at the leak, so the one cell with z = 1 is the leak."""
    z = np.full((2, 2), 0.3)
    z[1, 0] = 1.0
    np.testing.assert_array_equal(leak_env.leak_belief(z, 1.0, 0.0), [[0, 0], [1, 0]])


def test_leak_belief_impossible_evidence_raises():
    z = np.full((2, 2), 0.3)
    z[0, 0] = z[1, 1] = 1.0  # two cells certainly have gas but only the leak can (rho = 0, p = 1)
    with pytest.raises(ValueError):
        leak_env.leak_belief(z, p=1.0, rho=0.0)
    with pytest.raises(ValueError):
        leak_env.leak_belief(np.zeros((2, 3)), p=1.0, rho=0.2)  # p = 1 but no cell has gas


# ---------------------------------------------------------------- property tests

unit = st.one_of(st.sampled_from([0.0, 1.0, 0.5, 1e-300, 1 - 1e-16]), st.floats(0.0, 1.0))
shapes = st.tuples(st.integers(1, 4), st.integers(1, 4))


@st.composite
def soft_evidence_arrays(draw):
    shape = draw(shapes)
    return draw(arrays(np.float64, shape, elements=unit))


p_values = st.one_of(st.just(1.0), st.floats(0.0, 1.0, exclude_min=True))
rho_values = st.one_of(st.sampled_from([0.0, 1.0, 0.2]), st.floats(0.0, 1.0))


@settings(max_examples=400, deadline=None)
@given(z=soft_evidence_arrays(), p=p_values, rho=rho_values)
def test_leak_belief_matches_brute_force(z, p, rho):
    expected = brute_leak_belief(z, p, rho)
    if expected is None:
        with pytest.raises(ValueError):
            leak_env.leak_belief(z, p, rho)
        return
    b = leak_env.leak_belief(z, p, rho)
    assert b.shape == z.shape and b.dtype == np.float64
    assert np.all(np.isfinite(b)) and b.min() >= 0.0
    assert abs(b.sum() - 1.0) < 1e-12
    np.testing.assert_allclose(b, expected, rtol=0, atol=1e-9)


@settings(max_examples=200, deadline=None)
@given(z=soft_evidence_arrays(), p=p_values, rho=st.floats(0.0, 1.0, exclude_min=True))
def test_leak_belief_interior_z_always_possible(z, p, rho):
    """With rho > 0 and z strictly inside (0, 1) every location has positive probability."""
    z = np.clip(z, 1e-6, 1 - 1e-6)
    b = leak_env.leak_belief(z, p, rho)
    assert np.all(np.isfinite(b)) and b.min() >= 0.0 and abs(b.sum() - 1.0) < 1e-12


cpt = st.tuples(st.floats(1e-4, 1 - 1e-4), st.floats(1e-4, 1 - 1e-4))
count = st.integers(0, 20_000)


@settings(max_examples=300, deadline=None)
@given(structure=st.sampled_from(["causal", "direct"]), latent=cpt, ion=cpt, cond=cpt, mems=cpt,
       k=st.lists(count, min_size=6, max_size=6))
def test_soft_evidence_matches_brute_force(structure, latent, ion, cond, mems, k):
    model = leak_env.SensorModel(structure=structure, latent=latent, ion=ion, cond=cond, mems=mems)
    counts = {s: np.array(k[2 * i : 2 * i + 2]).reshape(2, 1, 1) for i, s in enumerate(SENSORS)}
    z = leak_env.soft_evidence(counts, model)
    assert np.all(np.isfinite(z)) and 0.0 <= z[0, 0] <= 1.0
    assert z[0, 0] == pytest.approx(brute_soft_evidence(counts, model)[0, 0], abs=1e-9)
