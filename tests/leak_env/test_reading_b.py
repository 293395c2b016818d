"""Reading B of Mother Nature (``latents="step"``, SPEC.md sections 2-3) against exact inference.

Under reading B every non-report step draws fresh latents: one per cell and sensor, shared by
that step's readings of the sensor. The reference here is pgmpy's variable elimination on the
*unrolled* network, built from the SPEC's CPTs (`test_inference_exact.spec_model`), with one
latent node per cell, sensor and step, and one node per individual reading:

    L -> Gas_c -> X_{c,s,t} -> R_{c,s,t,j}        (causal DPN)
    L -> Gas_c -> R_{c,s,t,j}                     (direct DPN: marginal CPTs, i.i.d. given Gas)

Each step's readings are read off the env's cumulative ``reading_counts`` (the difference
between consecutive steps), not off its histograms, so the histograms are checked too.
"""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest

import leak_env
from leak_env import core
from leak_env.model import ModelParams, resolve_scenario
from tests.leak_env.test_inference_exact import LATENT, SENSORS, bernoulli_cpd, leak_and_gas, spec_model

with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    from pgmpy.inference import VariableElimination
    from pgmpy.models import DiscreteBayesianNetwork

N_READINGS = {"ion": 5, "cond": 3, "mems": 1}


def unrolled_leak_posterior(steps, rows, cols, structure, cpts, p=1.0, rho=0.2) -> np.ndarray:
    """P(L | every reading of every step) in the per-step network, by variable elimination.

    ``steps``: a list of ``{sensor: (rows, cols) true readings this step, or -1 for none}``.
    """
    cells = rows * cols
    edges, cpds = leak_and_gas(rows, cols, p, rho)
    evidence = {}
    for c in range(cells):
        cy, cx = divmod(c, cols)
        gas = f"G{c}"
        for t, step in enumerate(steps):
            for s in SENSORS:
                k = int(step[s][cy, cx])
                if k < 0:
                    continue
                parent = gas
                if structure == "causal":
                    parent = f"X{c}_{s}_{t}"
                    edges.append((gas, parent))
                    cpds.append(bernoulli_cpd(parent, gas, LATENT))
                for j in range(N_READINGS[s]):
                    node = f"R{c}_{s}_{t}_{j}"
                    edges.append((parent, node))
                    cpds.append(bernoulli_cpd(node, parent, cpts[s]))
                    evidence[node] = 1 if j < k else 0
    net = DiscreteBayesianNetwork(edges)
    net.add_node("L")
    net.add_cpds(*cpds)
    assert net.check_model()
    result = VariableElimination(net).query(["L"], evidence=evidence, show_progress=False)
    return np.asarray(result.values, dtype=np.float64).reshape(rows, cols)


def play(env, actions, seed):
    """Per-step readings (from count differences), the last info and its histograms."""
    _, info = env.reset(seed=seed)
    steps = []
    for a in actions:
        before = {s: v.copy() for s, v in info["reading_counts"].items()}
        _, _, terminated, _, info = env.step(a)
        assert not terminated
        step = {}
        for s in SENSORS:
            new_true = info["reading_counts"][s][0] - before[s][0]
            new_all = new_true + info["reading_counts"][s][1] - before[s][1]
            step[s] = np.where(new_all == N_READINGS[s], new_true, -1)
            assert np.all((new_all == 0) | (new_all == N_READINGS[s]))
        steps.append(step)
    return steps, info


@pytest.mark.parametrize("scenario", list(leak_env.SCENARIOS))
@pytest.mark.parametrize(("rows", "cols", "actions"), [(1, 2, [4, 2, 4]), (2, 2, [4, 1]), (1, 3, [2, 4, 4])])
def test_belief_is_exact_posterior_of_the_unrolled_network(rows, cols, actions, scenario):
    env = gym.make("LeakDetection-v0", rows=rows, cols=cols, scenario=scenario, latents="step",
                   representation="prob").unwrapped
    structure, cpts = spec_model(scenario)
    for seed in range(2):
        steps, info = play(env, actions, seed)
        expected = unrolled_leak_posterior(steps, rows, cols, structure, cpts)
        np.testing.assert_allclose(info["leak_belief"], expected, rtol=0, atol=1e-9)
        # The histograms are the per-step counts, binned.
        for s in SENSORS:
            hist = info["reading_histograms"][s]
            assert hist.shape == (N_READINGS[s] + 1, rows, cols)
            for k in range(N_READINGS[s] + 1):
                np.testing.assert_array_equal(hist[k], sum((st[s] == k).astype(int) for st in steps))


def test_reading_b_differs_from_reading_a_on_the_same_counts():
    """Two steps of 5 true Ion readings in one cell: B's evidence is two independent steps,
    A's ten readings of one latent; the posteriors must differ (else B would be A renamed)."""
    hist = {"ion": np.zeros((6, 1, 1), int), "cond": np.zeros((4, 1, 1), int), "mems": np.zeros((2, 1, 1), int)}
    hist["ion"][5] = 2
    counts = {"ion": np.array([10, 0]).reshape(2, 1, 1), "cond": np.zeros((2, 1, 1), int),
              "mems": np.zeros((2, 1, 1), int)}
    z_b = leak_env.soft_evidence_per_step(hist, "corr_corr")[0, 0]
    z_a = leak_env.soft_evidence(counts, "corr_corr")[0, 0]
    # By hand: one step of 5 true Ion readings, P(.|Gas=T) = 0.8*0.6**5 + 0.2*0.4**5 = 0.064256,
    # P(.|Gas=F) = 0.4*0.6**5 + 0.6*0.4**5 = 0.037248; two independent steps square each.
    assert z_b == pytest.approx(0.064256**2 / (0.064256**2 + 0.037248**2), abs=1e-12)
    # Reading A: ten readings of one latent: 0.8*0.6**10 + 0.2*0.4**10 vs 0.4*0.6**10 + 0.6*0.4**10.
    t, f = 0.8 * 0.6**10 + 0.2 * 0.4**10, 0.4 * 0.6**10 + 0.6 * 0.4**10
    assert z_a == pytest.approx(t / (t + f), abs=1e-12)
    assert abs(z_a - z_b) > 0.01


@pytest.mark.parametrize(("scenario", "expected"), [("corr_corr", 0.5317), ("wrong_corr", 0.4953)])
def test_worked_example_under_both_readings(scenario, expected):
    """Thesis Figs. 32-33 (one step: 5 true Ion, 3 false Cond, 1 true MEMS): the same under A and B."""
    counts = {"ion": np.array([5, 0]).reshape(2, 1, 1), "cond": np.array([0, 3]).reshape(2, 1, 1),
              "mems": np.array([1, 0]).reshape(2, 1, 1)}
    hist = {s: np.zeros((n + 1, 1, 1), int) for s, n in N_READINGS.items()}
    hist["ion"][5], hist["cond"][0], hist["mems"][1] = 1, 1, 1
    assert abs(leak_env.soft_evidence(counts, scenario)[0, 0] - expected) < 1e-4
    assert abs(leak_env.soft_evidence_per_step(hist, scenario)[0, 0] - expected) < 1e-4


def test_env_runs_the_worked_example_step_under_reading_b():
    """The env's own z after one sense step equals soft_evidence_per_step of its histograms."""
    env = gym.make("LeakDetection-v0", rows=2, cols=3, latents="step").unwrapped
    env.reset(seed=3)
    for a in (4, 1, 4, 2, 4):
        _, _, _, _, info = env.step(a)
    z = leak_env.soft_evidence_per_step(info["reading_histograms"], "corr_corr")
    np.testing.assert_allclose(info["soft_evidence"], z, rtol=0, atol=1e-12)


def test_calibration_under_reading_b():
    """corr_corr under B is the exact posterior, so the max belief is calibrated: in each bin of
    the predicted max belief, the argmax is right as often as predicted (3,000 episodes of
    60 fixed-sensor steps on 3x3; SPEC.md section 7 measured about 79% with mean max 0.79)."""
    batch, side = 3000, 3
    tables = core.make_tables(ModelParams(latents="step"), side, side)
    state = core.BatchState.empty(batch, side, side)
    state.root_key[:] = [core.root_key(i) for i in range(batch)]
    core.reset(tables, state, np.ones(batch, np.bool_))
    for _ in range(60):
        core.step(tables, state, np.zeros(batch, np.int64))  # north: moves, no MEMS
    top = state.belief.max(axis=1)
    right = state.belief.argmax(axis=1) == state.leak
    assert 0.75 < right.mean() < 0.83
    assert abs(top.mean() - right.mean()) < 0.03
    edges = np.array([0.0, 0.5, 0.8, 0.95, 1.0001])
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        sel = (top >= lo) & (top < hi)
        if sel.sum() < 100:
            continue
        se = np.sqrt(right[sel].mean() * (1 - right[sel].mean()) / sel.sum())
        assert abs(top[sel].mean() - right[sel].mean()) < 4 * se + 0.02, (lo, hi)


def test_same_seed_same_episode_and_common_readings():
    """Same seed, same bytes; and the fixed sensors' readings do not depend on the actions."""
    runs = []
    for actions in ([4] * 20, [4] * 20, [0, 1, 2, 3] * 5):
        env = gym.make("LeakDetection-v0", rows=3, cols=3, latents="step").unwrapped
        env.reset(seed=11)
        obs = [env.step(a)[0] for a in actions]
        runs.append((np.array(obs), env.state.counts.copy(), env.state.hist.copy()))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][2], runs[1][2])
    np.testing.assert_array_equal(runs[0][1][:, :2], runs[2][1][:, :2])  # Ion and Cond counts


@pytest.mark.parametrize("scenario", list(leak_env.SCENARIOS))
def test_stable_over_2500_steps(scenario):
    batch = 8
    tables = core.make_tables(ModelParams(dpn=resolve_scenario(scenario), max_steps=2500, latents="step"), 3, 3)
    state = core.BatchState.empty(batch, 3, 3)
    state.root_key[:] = np.arange(batch, dtype=np.uint64) + 1
    core.reset(tables, state, np.ones(batch, np.bool_))
    rng = np.random.default_rng(0)
    for _ in range(2499):
        core.step(tables, state, rng.integers(0, 5, batch))
        assert np.isfinite(state.belief).all()
    np.testing.assert_allclose(state.belief.sum(axis=1), 1.0, atol=1e-12)
    assert (state.outcome == 0).all()
    rewards = core.step(tables, state, np.full(batch, 4))
    assert (state.outcome == 3).all() and (rewards == -2001.0).all()


def test_latents_argument_is_validated():
    with pytest.raises(ValueError, match="latents must be one of"):
        gym.make("LeakDetection-v0", latents="steps")


def test_reading_a_info_has_no_histograms():
    env = gym.make("LeakDetection-v0", rows=2, cols=2).unwrapped
    _, info = env.reset(seed=0)
    assert "reading_histograms" not in info


def test_information_ceiling_under_reading_b():
    """SPEC.md section 7 (an independent simulation): about 82% on 2x2 and 79% on 3x3 once Gas is
    known; the exact sum and the Monte Carlo estimate agree; the DPN model does not matter."""
    from baselines.ceiling import exact_information_ceiling, information_ceiling

    exact = {side: exact_information_ceiling(side, side, latents="step") for side in (2, 3)}
    assert exact[2] == pytest.approx(0.82, abs=0.005)
    assert exact[3] == pytest.approx(0.79, abs=0.005)
    acc, low, high = information_ceiling(3, 3, 40_000, 1, latents="step")
    assert low <= exact[3] <= high
    assert information_ceiling(3, 3, 40_000, 1, scenario="wrong_soft", latents="step") == (acc, low, high)
    assert exact_information_ceiling(2, 2, latents="step") > exact_information_ceiling(2, 2) + 0.2
    with pytest.raises(ValueError, match="latents must be one of"):
        information_ceiling(2, 2, 10, 0, latents="B")
