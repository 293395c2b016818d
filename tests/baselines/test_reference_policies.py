"""Reference policies (baselines.reference*), the information ceiling and the infotaxis maths."""

import itertools
import math

import numpy as np
import pytest
from scipy.stats import ttest_rel

from baselines import (
    CentreConfig,
    InfotaxisConfig,
    SeekConfig,
    WaitConfig,
    exact_information_ceiling,
    information_ceiling,
    make_policy,
    parse_belief_state,
)
from baselines.ceiling import ceiling_estimate, ceiling_return, wilson_interval
from baselines.reference import REPORT, SENSE, BeliefView, step_toward
from baselines.reference_infotaxis import BeliefLookahead, MemsModel, entropy_bits, mems_llr
from baselines.reference_stats import POLICY_NAMES, paired_difference
from leak_env import SCENARIOS, ModelParams, leak_belief, soft_evidence
from leak_env.core import distance_matrix, sensor_params
from leak_env.evaluation import evaluate, evaluate_many
from leak_env.kernels import sensor_llr

ROWS, COLS = 3, 3
ENV = {"rows": ROWS, "cols": COLS, "scenario": "corr_corr", "representation": "belief_state", "max_steps": 1000}
BANK = list(range(1000))  # the test bank; tuning used seeds 2_000_000 + i
W_T, W_F = 0.8, 0.4  # Table 1: P(X=T | Gas=T), P(X=T | Gas=F)
READ = {"ion": (0.6, 0.4), "cond": (0.75, 0.25), "mems": (0.9, 0.1)}  # Tables 2-4


@pytest.fixture(scope="module")
def bank_rows():
    """Every reference policy (tuned defaults) on the 3x3 corr_corr test bank, one batch."""
    policies = [make_policy(name, ROWS, COLS) for name in POLICY_NAMES]
    return dict(zip(POLICY_NAMES, evaluate_many(policies, ENV, BANK), strict=True))


def _returns(rows):
    return np.array([r["return"] for r in rows])


# --- statistics on the shared bank ---------------------------------------------------------


@pytest.mark.parametrize("name", ["wait", "seek", "centre", "infotaxis"])
def test_policy_beats_random_on_paired_bank(bank_rows, name):
    mine, rand = _returns(bank_rows[name]), _returns(bank_rows["random"])
    assert ttest_rel(mine, rand, alternative="greater").pvalue < 0.01
    lead = paired_difference(bank_rows[name], bank_rows["random"], np.random.default_rng(0))
    assert lead["ci_low"] > 0


def test_report_at_once_scores_minus_1000_times_1_minus_1_over_n(bank_rows):
    rows = bank_rows["report_at_once"]
    assert all(r["length"] == 1 and r["outcome"] != "abort" for r in rows)
    expected = -1000 * (1 - 1 / (ROWS * COLS))
    se = 1000 * math.sqrt((1 / 9) * (8 / 9) / len(rows))
    assert abs(_returns(rows).mean() - expected) < 3 * se


def test_no_policy_beats_the_information_ceiling(bank_rows):
    ceiling = exact_information_ceiling(ROWS, COLS)
    for name, rows in bank_rows.items():
        hits = sum(r["outcome"] == "correct" for r in rows)
        low, _ = wilson_interval(hits, len(rows))
        assert low <= ceiling, name
        assert _returns(rows).mean() <= ceiling_return(ceiling) + 3 * 1000 * math.sqrt(0.25 / len(rows)), name


def test_evaluate_alone_equals_the_shared_batch(bank_rows):
    alone = evaluate(make_policy("seek", ROWS, COLS), ENV, BANK[:100])
    assert alone == bank_rows["seek"][:100]


@pytest.mark.parametrize("name", ["seek", "random"])
def test_an_episode_trace_replays_to_its_row(bank_rows, name):
    """`episode_trace`'s actions, replayed on a plain env reset with the seed, give the episode
    `evaluate` played: same return, length and outcome (what the studies' episode figure relies on)."""
    from leak_env import LeakDetectionEnv
    from leak_env.evaluation import episode_trace

    for seed in BANK[:12]:
        row = episode_trace(make_policy(name, ROWS, COLS), ENV, seed)
        actions = [int(a) for a in row.pop("actions").split()]
        if name == "seek":  # the same episode as in the bank batch (test_episode: its index there)
            assert row == {**bank_rows["seek"][seed], "test_episode": 0}
        env = LeakDetectionEnv(**ENV)
        env.reset(seed=seed)
        total, info = 0.0, {}
        for action in actions:
            _, reward, terminated, _, info = env.step(action)
            total += reward
        assert terminated and len(actions) == row["length"]
        assert total == row["return"] and info["outcome"] == row["outcome"]


# --- the information ceiling ---------------------------------------------------------------


def _ceiling_by_full_enumeration(rows, cols, p=1.0, rho=0.2):
    """Every leak, Gas vector and latent vector: P(L, X) summed over Gas, then the Bayes argmax."""
    cells = rows * cols
    dist = distance_matrix(rows, cols)
    latents = np.array(list(itertools.product((0, 1), repeat=3 * cells))).reshape(-1, cells, 3)
    joint = np.zeros((latents.shape[0], cells))  # (latent vector, leak)
    for leak in range(cells):
        for gas in itertools.product((0, 1), repeat=cells):
            q = p * rho ** dist[leak]
            prior = np.prod(np.where(gas, q, 1 - q)) / cells
            w = np.where(gas, W_T, W_F)[None, :, None]
            joint[:, leak] += prior * np.prod(np.where(latents == 1, w, 1 - w), axis=(1, 2))
    tied = joint >= joint.max(axis=1, keepdims=True) * (1 - 1e-12)
    return float((joint * tied).sum(axis=1).dot(1 / tied.sum(axis=1)))


def test_exact_ceiling_matches_full_enumeration_1x2():
    assert exact_information_ceiling(1, 2) == pytest.approx(_ceiling_by_full_enumeration(1, 2), abs=1e-12)


def test_exact_ceiling_matches_full_enumeration_2x2():
    # 4 leaks x 16 Gas vectors x 4096 latent vectors: an independent derivation of 58.54%.
    exact = exact_information_ceiling(2, 2)
    assert exact == pytest.approx(_ceiling_by_full_enumeration(2, 2), abs=1e-12)


def test_monte_carlo_ceiling_2x2_agrees_with_exact_and_spec():
    acc, low, high = information_ceiling(2, 2, 100_000, seed=1)
    exact = exact_information_ceiling(2, 2)
    assert low <= exact <= high
    # SPEC.md section 7 says "about 60%"; the exact value is 58.5%: within 2 points plus the CI.
    assert low - 0.02 <= 0.60 <= high + 0.02
    assert ceiling_return(acc) == pytest.approx(-1000 * (1 - acc))


def test_ceiling_estimate_is_exact_where_cheap_and_an_interval_beyond():
    # 2x2: the full enumeration above, exactly; 3x3 under reading B: the 79.3% the Gas sum gives.
    assert ceiling_estimate(2, 2) == (pytest.approx(_ceiling_by_full_enumeration(2, 2), abs=1e-12),) * 3
    acc, low, high = ceiling_estimate(3, 3, latents="step")
    assert acc == low == high and round(acc, 3) == 0.793
    # 3x4 is past the cheap sum: Monte Carlo, its interval holding the exact value of its 12 cells under B.
    acc, low, high = ceiling_estimate(3, 4, 20_000, 3, latents="step")
    assert low < acc < high and low <= exact_information_ceiling(3, 4, latents="step") <= high


def test_monte_carlo_ceiling_larger_grids_match_spec():
    for (rows, cols), spec in (((5, 5), 0.28), ((10, 10), 0.14)):
        _, low, high = information_ceiling(rows, cols, 20_000, seed=2)
        assert low - 0.02 <= spec <= high + 0.02, (rows, cols)


def test_ceiling_validates_arguments():
    with pytest.raises(ValueError, match="n_samples"):
        information_ceiling(2, 2, 0, seed=0)
    with pytest.raises(ValueError, match="exact enumeration"):
        exact_information_ceiling(5, 5)


# --- infotaxis maths -----------------------------------------------------------------------


def _view(lam, mems_true, mems_false, pos=0):
    lam = np.atleast_2d(np.asarray(lam, dtype=np.float64))
    cells = lam.shape[1]
    return BeliefView(np.array([pos]), np.full((1, cells), np.nan), lam,
                      np.atleast_2d(mems_true).astype(np.int64), np.atleast_2d(mems_false).astype(np.int64))


@pytest.mark.parametrize("scenario", ["corr_corr", "wrong_corr"])
def test_mems_llr_is_the_kernels_sensor_llr(scenario):
    model = SCENARIOS[scenario]
    sp = sensor_params(model)[2]
    mems = MemsModel.of(model)
    for kt, kf in itertools.product((0, 1, 2, 5, 40, 400), repeat=2):
        assert mems_llr(kt, kf, mems) == pytest.approx(sensor_llr(kt, kf, sp), abs=1e-9)


def test_one_reading_on_a_fresh_1x2_grid_by_hand():
    # No readings: belief (1/2, 1/2), H = 1 bit. A MEMS reading in cell 0:
    # P(Gas_0) = 1/2 * 1 + 1/2 * 0.2 = 0.6; P(X_0 = T) = 0.6 * 0.8 + 0.4 * 0.4 = 0.64;
    # P(r = T) = 0.64 * 0.9 + 0.36 * 0.1 = 0.612.
    # P(r=T | L=0) = 0.8*0.9 + 0.2*0.1 = 0.74; P(r=T | L=1) = 0.2*0.74 + 0.8*(0.4*0.9 + 0.6*0.1) = 0.484.
    # P(L=0 | T) = 0.37 / 0.612, P(L=0 | F) = 0.13 / 0.388.
    def h(x):
        return -(x * math.log2(x) + (1 - x) * math.log2(1 - x))

    look = BeliefLookahead(1, 2, ModelParams(), horizon=1)(_view([0.0, 0.0], [0, 0], [0, 0]))
    assert look.entropy[0] == pytest.approx(1.0)
    assert look.p_true[0, 0] == pytest.approx(0.612)
    assert look.expected_entropy[0, 0] == pytest.approx(0.612 * h(0.37 / 0.612) + 0.388 * h(0.13 / 0.388))
    # E[max belief] = P(T) max P(L | T) + P(F) max P(L | F) = 0.37 + 0.5 * 0.516
    assert look.expected_max[0, 0, 0] == pytest.approx(0.37 + 0.258)


def _direct_1x2(counts, target):
    """Enumerate L, Gas and all 6 latents of a 1x2 grid with the readings ``counts``; return
    P(next MEMS reading in ``target`` is true) and E[H(L) after it]."""
    joint = {}  # (leak, next reading) -> probability
    for leak, gas0, gas1 in itertools.product((0, 1), (0, 1), (0, 1)):
        gas = (gas0, gas1)
        prior = 0.5 * math.prod((0.2 ** abs(leak - c)) if gas[c] else 1 - 0.2 ** abs(leak - c) for c in (0, 1))
        for lat in itertools.product((0, 1), repeat=6):
            pr = prior
            for c, s in itertools.product((0, 1), range(3)):
                x = lat[3 * c + s]
                w = W_T if gas[c] else W_F
                a = READ[("ion", "cond", "mems")[s]][0 if x else 1]
                kt, kf = counts[("ion", "cond", "mems")[s]][:, 0, c]
                pr *= (w if x else 1 - w) * a**kt * (1 - a) ** kf
            a = READ["mems"][0 if lat[3 * target + 2] else 1]
            for r in (0, 1):
                joint[leak, r] = joint.get((leak, r), 0.0) + pr * (a if r else 1 - a)
    table = np.array([[joint[leak, r] for r in (0, 1)] for leak in (0, 1)])
    p_r = table.sum(axis=0) / table.sum()
    post = table / table.sum(axis=0)
    return p_r[1], sum(p_r[r] * entropy_bits(post[:, r]) for r in (0, 1))


def test_expected_entropy_on_1x2_matches_direct_enumeration():
    counts = {"ion": np.array([[[7, 3]], [[3, 7]]]), "cond": np.array([[[4, 1]], [[2, 4]]]),
              "mems": np.array([[[1, 0]], [[2, 1]]])}  # (true/false, rows, cols)
    z = soft_evidence(counts, "corr_corr")
    lam = np.log(z) - np.log1p(-z)
    view = _view(lam.ravel(), counts["mems"][0].ravel(), counts["mems"][1].ravel())
    look = BeliefLookahead(1, 2, ModelParams(), horizon=2)(view)
    np.testing.assert_allclose(look.belief[0], leak_belief(z).ravel(), atol=1e-12)
    for target in (0, 1):
        p_true, expected_h = _direct_1x2(counts, target)
        assert look.p_true[0, target] == pytest.approx(p_true, abs=1e-10)
        assert look.expected_entropy[0, target] == pytest.approx(expected_h, abs=1e-10)


def test_lookahead_is_a_martingale_on_3x3():
    # Under the correct model E[belief after m readings] = belief, for every cell and m.
    rng = np.random.default_rng(0)
    lam = rng.normal(0.0, 1.0, (4, 9))
    mt, mf = rng.integers(0, 3, (4, 9)), rng.integers(0, 3, (4, 9))
    view = BeliefView(np.zeros(4, np.int64), np.zeros((4, 9)), lam, mt, mf)
    la = BeliefLookahead(3, 3, ModelParams(), horizon=3)
    belief = la.belief(lam)
    prob = la.outcome_probabilities(la.component_posterior(view, belief))
    old = mems_llr(mt, mf, la.mems)
    for c, m in itertools.product(range(9), (1, 2, 3)):
        mean = np.zeros((4, 9))
        for o in np.flatnonzero(la.m == m):
            after = lam.copy()
            after[:, c] += mems_llr(mt[:, c] + la.k[o], mf[:, c] + m - la.k[o], la.mems) - old[:, c]
            mean += prob[:, c, o, None] * la.belief(after)
        np.testing.assert_allclose(mean, belief, atol=1e-12)
    look = la(view)
    assert np.all(look.expected_max >= belief.max(axis=1)[:, None, None] - 1e-12)


# --- behaviour of each policy --------------------------------------------------------------


def _obs(belief, pos, mems_true=None, mems_false=None, cells=9):
    obs = np.zeros((1, 5 * cells), np.float32)
    obs[0, pos] = 1.0
    obs[0, cells : 2 * cells] = belief
    if mems_true is not None:
        obs[0, 3 * cells : 4 * cells] = mems_true
    if mems_false is not None:
        obs[0, 4 * cells :] = mems_false
    return obs


def test_step_toward_follows_a_manhattan_path():
    cols = 3
    pos, target = np.array([0, 0, 4, 8, 4]), np.array([8, 2, 4, 0, 3])
    np.testing.assert_array_equal(step_toward(pos, target, cols), [1, 2, SENSE, 0, 3])


def test_seek_flies_to_the_argmax_senses_then_reports():
    seek = make_policy("seek", 3, 3, threshold=0.9, patience=2)
    peak = np.full(9, 0.05)
    peak[8] = 0.6
    assert seek.predict(_obs(peak, 0))[0][0] in (1, 2)
    assert seek.predict(_obs(peak, 8))[0][0] == SENSE
    sensed = np.zeros(9)
    sensed[8] = 2
    assert seek.predict(_obs(peak, 8, mems_true=sensed))[0][0] == REPORT
    peak[8] = 0.95
    assert seek.predict(_obs(peak, 0))[0][0] == REPORT


def test_centre_flies_to_the_centre_and_spends_its_budget():
    centre = make_policy("centre", 3, 3, threshold=0.9, budget=3)
    flat = np.full(9, 1 / 9)
    assert centre.predict(_obs(flat, 8))[0][0] in (0, 3)
    assert centre.predict(_obs(flat, 4))[0][0] == SENSE
    spent = np.zeros(9)
    spent[4] = 3
    assert centre.predict(_obs(flat, 4, mems_false=spent))[0][0] == REPORT


def test_wait_senses_k_times_then_reports():
    rows = evaluate(make_policy("wait", ROWS, COLS, senses=7), ENV, BANK[:50])
    assert all(r["length"] == 8 and r["sense"] == 7 and r["move"] == 0 for r in rows)


def test_infotaxis_stopping_rule_follows_the_step_cost():
    costs = (2.5e-4, 1e-3, 1e-2, 1.0)
    runs = evaluate_many([make_policy("infotaxis", ROWS, COLS, step_cost=c) for c in costs], ENV, BANK[:100])
    lengths = [np.mean([r["length"] for r in rows]) for rows in runs]
    assert lengths[0] > lengths[1] > lengths[2] > lengths[3] == 1.0
    single = make_policy("infotaxis", 1, 1)
    assert single.predict(np.array([1.0, 1.0, 0.3, 0.0, 0.0], np.float32))[0] == REPORT


def test_random_policy_is_uniform_and_seeded():
    obs = np.zeros((6000, 45), np.float32)
    a = make_policy("random", 3, 3, seed=5).predict(obs)[0]
    b = make_policy("random", 3, 3, seed=5).predict(obs)[0]
    np.testing.assert_array_equal(a, b)
    counts = np.bincount(a, minlength=6)
    assert counts.size == 6 and np.all(np.abs(counts - 1000) < 150)


def test_predict_protocol_and_errors():
    seek = make_policy("seek", 3, 3)
    single, state = seek.predict(np.zeros(45, np.float32), state="s")
    assert np.ndim(single) == 0 and state == "s"
    with pytest.raises(ValueError, match="belief_state"):
        seek.predict(np.zeros((2, 18), np.float32))
    with pytest.raises(ValueError, match="unknown"):
        make_policy("greedy", 3, 3)
    for bad in (lambda: SeekConfig(threshold=1.5), lambda: SeekConfig(patience=0),
                lambda: CentreConfig(budget=-1), lambda: WaitConfig(senses=1.5),
                lambda: InfotaxisConfig(horizon=0), lambda: InfotaxisConfig(step_cost=-1)):
        with pytest.raises(ValueError):
            bad()


def test_parse_belief_state_reads_the_env_observation():
    from leak_env import LeakDetectionEnv

    env = LeakDetectionEnv(rows=2, cols=3, representation="belief_state")
    obs, _ = env.reset(seed=4)
    for action in (4, 1, 4, 4, 2):
        obs, *_, info = env.step(action)
    view = parse_belief_state(obs[None], 6)
    y, x = info["position"]
    assert view.pos[0] == y * 3 + x
    np.testing.assert_allclose(view.belief[0], info["leak_belief"].ravel(), atol=1e-6)
    np.testing.assert_array_equal(view.mems_true[0], info["reading_counts"]["mems"][0].ravel())
    np.testing.assert_array_equal(view.mems_false[0], info["reading_counts"]["mems"][1].ravel())
