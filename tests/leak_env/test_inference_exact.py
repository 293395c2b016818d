"""The helicopter's inference equals exact inference in the thesis's Bayesian networks.

The reference is pgmpy's VariableElimination on the *monolithic* quasi-static network of
SPEC.md sections 2-4, built here from the SPEC's own CPT tables (not from leak_env's):

    L (uniform over cells) -> Gas_c            P(Gas_c=T | L=l) = p * rho**d_M(l, c)
    Gas_c -> X_{c,s}                           Table 1 (causal scenarios only)
    X_{c,s} -> R_{c,s,j}, one node per reading the scenario's P(S=T | X)
    Gas_c -> R_{c,s,j}                         direct scenarios: the marginal P(S=T | Gas)

Every reading is its own node (no aggregation), so the reference does not rely on counts being
sufficient statistics. Under the direct (wrong) scenarios the helicopter's belief must be the
exact posterior of the direct network, the DPN's own model.
"""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest

import leak_env

with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    from pgmpy.factors.discrete import TabularCPD
    from pgmpy.inference import VariableElimination
    from pgmpy.models import DiscreteBayesianNetwork

SENSORS = ("ion", "cond", "mems")
LATENT = (0.8, 0.4)  # Table 1: P(X=T | Gas=T), P(X=T | Gas=F), the same in every scenario
# SPEC.md section 3 table, causal part: P(S=T | X=T), P(S=T | X=F).
CAUSAL_TABLE = {
    "corr": {"ion": (0.6, 0.4), "cond": (0.75, 0.25), "mems": (0.9, 0.1)},
    "soft": {"ion": (0.51, 0.49), "cond": (0.65, 0.35), "mems": (0.9, 0.1)},
    "hard": {"ion": (0.7, 0.3), "cond": (0.85, 0.15), "mems": (0.9, 0.1)},
}


def spec_model(scenario: str) -> tuple[str, dict[str, tuple[float, float]]]:
    """(structure, CPTs) of a scenario derived from the SPEC table, independently of leak_env.

    For ``wrong_*`` the CPT is the marginal ``P(S=T | g) = sum_x P(x | g) P(S=T | x)``.
    """
    kind, strength = scenario.split("_")
    table = CAUSAL_TABLE[strength]
    if kind == "corr":
        return "causal", table
    a1, a0 = LATENT
    return "direct", {
        s: (a1 * t + (1 - a1) * f, a0 * t + (1 - a0) * f) for s, (t, f) in table.items()
    }


def model_of(sensor_model: leak_env.SensorModel) -> tuple[str, dict[str, tuple[float, float]]]:
    return sensor_model.structure, {s: getattr(sensor_model, s) for s in SENSORS}


def bernoulli_cpd(name: str, parent: str, p_true_given_parent: tuple[float, float]) -> TabularCPD:
    """Binary node with one binary parent; state 0 = F, 1 = T; pair is (P(T | parent=T), P(T | parent=F))."""
    pt, pf = p_true_given_parent
    return TabularCPD(name, 2, [[1 - pf, 1 - pt], [pf, pt]], evidence=[parent], evidence_card=[2])


def add_readings(edges, cpds, evidence, parent, prefix, cpt, k_true, k_false):
    for j in range(k_true + k_false):
        node = f"{prefix}_r{j}"
        edges.append((parent, node))
        cpds.append(bernoulli_cpd(node, parent, cpt))
        evidence[node] = 1 if j < k_true else 0


def leak_and_gas(rows, cols, p, rho) -> tuple[list, list]:
    """Edges and CPDs of ``L`` (uniform) and every ``Gas_c`` (eq. 42, ``P(T | L=l) = p rho**d``)."""
    cells = rows * cols
    edges, cpds = [], [TabularCPD("L", cells, [[1.0 / cells]] * cells)]
    for c in range(cells):
        cy, cx = divmod(c, cols)
        edges.append(("L", f"G{c}"))
        q = [p * rho ** (abs(cy - ly) + abs(cx - lx)) for ly, lx in (divmod(loc, cols) for loc in range(cells))]
        cpds.append(TabularCPD(f"G{c}", 2, [[1 - v for v in q], q], evidence=["L"], evidence_card=[cells]))
    return edges, cpds


def pgmpy_leak_posterior(counts, structure, cpts, p, rho, latent=LATENT) -> np.ndarray:
    """P(L | every individual reading) in the monolithic network, by variable elimination."""
    rows, cols = counts["ion"].shape[1:]
    cells = rows * cols
    edges, cpds = leak_and_gas(rows, cols, p, rho)
    evidence = {}
    for c in range(cells):
        cy, cx = divmod(c, cols)
        gas = f"G{c}"
        for s in SENSORS:
            parent = gas
            if structure == "causal":
                parent = f"X{c}_{s}"
                edges.append((gas, parent))
                cpds.append(bernoulli_cpd(parent, gas, latent))
            add_readings(edges, cpds, evidence, parent, f"R{c}_{s}", cpts[s],
                         int(counts[s][0, cy, cx]), int(counts[s][1, cy, cx]))
    net = DiscreteBayesianNetwork(edges)
    net.add_node("L")
    net.add_cpds(*cpds)
    assert net.check_model()
    result = VariableElimination(net).query(["L"], evidence=evidence, show_progress=False)
    return np.asarray(result.values, dtype=np.float64).reshape(rows, cols)


def pgmpy_gas_posterior(k: dict[str, tuple[int, int]], structure, cpts, latent=LATENT) -> float:
    """P(Gas=T | readings of one cell) with a uniform prior on Gas."""
    edges, cpds, evidence = [], [TabularCPD("G", 2, [[0.5], [0.5]])], {}
    for s in SENSORS:
        parent = "G"
        if structure == "causal":
            parent = f"X_{s}"
            edges.append(("G", parent))
            cpds.append(bernoulli_cpd(parent, "G", latent))
        add_readings(edges, cpds, evidence, parent, f"R_{s}", cpts[s], *k[s])
    net = DiscreteBayesianNetwork(edges)
    net.add_node("G")
    net.add_cpds(*cpds)
    assert net.check_model()
    if not evidence:
        return 0.5
    return float(VariableElimination(net).query(["G"], evidence=evidence, show_progress=False).values[1])


def random_counts(rng, rows, cols, high=5):
    """Random reading histories: 0..high-1 true and 0..high-1 false readings per sensor per cell."""
    return {s: rng.integers(0, high, size=(2, rows, cols)) for s in SENSORS}


GRIDS = [(1, 1), (1, 2), (2, 2), (2, 3)]
CONTAMINATION = [(1.0, 0.2), (0.7, 0.5), (1.0, 0.0), (0.3, 1.0)]


@pytest.mark.parametrize("p,rho", CONTAMINATION)
@pytest.mark.parametrize("scenario", list(leak_env.SCENARIOS))
@pytest.mark.parametrize("rows,cols", GRIDS)
def test_leak_belief_is_exact_posterior(rows, cols, scenario, p, rho):
    rng = np.random.default_rng([rows, cols, list(leak_env.SCENARIOS).index(scenario), int(10 * p), int(10 * rho)])
    structure, cpts = spec_model(scenario)
    high = 4 if rows * cols >= 6 else 5
    for _ in range(2):
        counts = random_counts(rng, rows, cols, high)
        expected = pgmpy_leak_posterior(counts, structure, cpts, p, rho)
        got = leak_env.leak_belief(leak_env.soft_evidence(counts, scenario), p, rho)
        assert got.shape == (rows, cols)
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9)


def test_leak_belief_is_exact_posterior_custom_models():
    """User-built CPT sets (causal with another Table 1, and direct) are inferred exactly too."""
    rng = np.random.default_rng(7)
    causal = leak_env.SensorModel(latent=(0.9, 0.2), ion=(0.7, 0.35), cond=(0.55, 0.3), mems=(0.95, 0.2))
    direct = leak_env.SensorModel(structure="direct", ion=(0.3, 0.6), cond=(0.8, 0.5), mems=(0.66, 0.12))
    for model in (causal, direct):
        for _ in range(3):
            counts = random_counts(rng, 2, 2)
            structure, cpts = model_of(model)
            expected = pgmpy_leak_posterior(counts, structure, cpts, 0.9, 0.4, latent=model.latent)
            got = leak_env.leak_belief(leak_env.soft_evidence(counts, model), 0.9, 0.4)
            np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9)


@pytest.mark.parametrize("scenario", list(leak_env.SCENARIOS))
def test_soft_evidence_is_exact_gas_posterior(scenario):
    rng = np.random.default_rng(list(leak_env.SCENARIOS).index(scenario))
    structure, cpts = spec_model(scenario)
    for _ in range(12):
        k = {s: tuple(int(v) for v in rng.integers(0, 7, size=2)) for s in SENSORS}
        counts = {s: np.array(k[s]).reshape(2, 1, 1) for s in SENSORS}
        z = leak_env.soft_evidence(counts, scenario)
        assert z.shape == (1, 1) and z.dtype == np.float64
        assert z[0, 0] == pytest.approx(pgmpy_gas_posterior(k, structure, cpts), abs=1e-12)


def test_soft_evidence_custom_model_is_exact_gas_posterior():
    rng = np.random.default_rng(11)
    for structure in ("causal", "direct"):
        for _ in range(6):
            pairs = rng.uniform(0.05, 0.95, size=(4, 2))
            model = leak_env.SensorModel(structure=structure, latent=tuple(pairs[0]), ion=tuple(pairs[1]),
                                         cond=tuple(pairs[2]), mems=tuple(pairs[3]))
            k = {s: tuple(int(v) for v in rng.integers(0, 6, size=2)) for s in SENSORS}
            counts = {s: np.array(k[s]).reshape(2, 1, 1) for s in SENSORS}
            _, cpts = model_of(model)
            expected = pgmpy_gas_posterior(k, structure, cpts, latent=model.latent)
            assert leak_env.soft_evidence(counts, model)[0, 0] == pytest.approx(expected, abs=1e-12)


def test_soft_evidence_is_per_cell():
    """Each cell's z depends on that cell's readings only (one DPN per cell)."""
    rng = np.random.default_rng(3)
    counts = random_counts(rng, 2, 3)
    z = leak_env.soft_evidence(counts, "corr_hard")
    for y in range(2):
        for x in range(3):
            single = {s: counts[s][:, y : y + 1, x : x + 1] for s in SENSORS}
            assert leak_env.soft_evidence(single, "corr_hard")[0, 0] == z[y, x]


def test_no_readings_gives_uniform_belief():
    """Eq. 39: without evidence z = 1/2 everywhere and the belief is uniform."""
    counts = {s: np.zeros((2, 2, 3), int) for s in SENSORS}
    for scenario in leak_env.SCENARIOS:
        z = leak_env.soft_evidence(counts, scenario)
        np.testing.assert_allclose(z, 0.5, rtol=0, atol=1e-15)
        np.testing.assert_allclose(leak_env.leak_belief(z), 1 / 6, rtol=0, atol=1e-15)


@pytest.mark.parametrize("scenario", ["corr_corr", "wrong_hard", "corr_soft"])
@pytest.mark.parametrize("rows,cols", [(2, 2), (1, 3)])
def test_env_belief_is_exact_posterior_of_its_readings(rows, cols, scenario):
    """The env's info['leak_belief'] after real steps equals pgmpy's posterior given its readings."""
    env = gym.make("LeakDetection-v0", rows=rows, cols=cols, scenario=scenario, representation="prob")
    structure, cpts = spec_model(scenario)
    for seed, actions in ((0, [4, 4]), (1, [2, 4]), (2, [1, 3])):
        _, info = env.reset(seed=seed)
        for a in actions:
            _, _, terminated, _, info = env.step(a)
            assert not terminated
            expected = pgmpy_leak_posterior(info["reading_counts"], structure, cpts, 1.0, 0.2)
            np.testing.assert_allclose(info["leak_belief"], expected, rtol=0, atol=1e-9)


def _calibration_run(scenario: str, num_envs: int = 4000, steps: int = 8, seed: int = 123):
    """Run random move/sense policies for ``steps`` actions then report; return (belief, leak)."""
    env = gym.make_vec("LeakDetection-v0", num_envs=num_envs, rows=3, cols=3, scenario=scenario,
                       representation="prob")
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    for _ in range(steps):
        _, _, terminated, _, info = env.step(rng.integers(0, 5, size=num_envs))
        assert not terminated.any()
    belief = info["leak_belief"].reshape(num_envs, -1)
    _, _, terminated, _, info = env.step(np.full(num_envs, 5))
    assert terminated.all()
    final = info["final_info"]
    np.testing.assert_array_equal(final["leak_belief"].reshape(num_envs, -1), belief)
    leak = final["leak"][:, 0] * 3 + final["leak"][:, 1]
    env.close()
    return belief, leak


def _mean_and_se(x: np.ndarray) -> tuple[float, float]:
    return float(x.mean()), float(x.std(ddof=1) / np.sqrt(x.size))


def test_correct_model_belief_is_calibrated():
    """Under corr_corr the DPN model is Mother Nature's, so b is the true posterior of the leak:
    E[1{argmax b = L}] = E[max b] and E[b_L] = E[sum_c b_c**2] (end to end through the env)."""
    belief, leak = _calibration_run("corr_corr")
    rows = np.arange(belief.shape[0])
    hit = (belief.argmax(axis=1) == leak).astype(float)
    mean, se = _mean_and_se(hit - belief.max(axis=1))
    assert abs(mean) < 5 * se, (mean, se)
    mean, se = _mean_and_se(belief[rows, leak] - (belief**2).sum(axis=1))
    assert abs(mean) < 5 * se, (mean, se)
    # The belief must have moved away from uniform for this check to have any power.
    assert belief.max(axis=1).mean() > 0.25


def test_wrong_model_belief_is_overconfident():
    """Under the direct model the belief's confidence exceeds its accuracy (SPEC section 7)."""
    belief, leak = _calibration_run("wrong_hard")
    hit = (belief.argmax(axis=1) == leak).astype(float)
    mean, se = _mean_and_se(belief.max(axis=1) - hit)
    assert mean > 5 * se, (mean, se)


@pytest.mark.slow
def test_correct_model_belief_is_calibrated_5x5():
    """Set B's grid after 30 random move/sense steps, 20,000 episodes."""
    env = gym.make_vec("LeakDetection-v0", num_envs=20_000, rows=5, cols=5, representation="prob")
    rng = np.random.default_rng(99)
    env.reset(seed=99)
    for _ in range(30):
        _, _, _, _, info = env.step(rng.integers(0, 5, size=20_000))
    belief = info["leak_belief"].reshape(20_000, -1)
    _, _, terminated, _, info = env.step(np.full(20_000, 5))
    leak = info["final_info"]["leak"][:, 0] * 5 + info["final_info"]["leak"][:, 1]
    hit = (belief.argmax(axis=1) == leak).astype(float)
    mean, se = _mean_and_se(hit - belief.max(axis=1))
    assert abs(mean) < 5 * se, (mean, se)
    rows = np.arange(20_000)
    mean, se = _mean_and_se(belief[rows, leak] - (belief**2).sum(axis=1))
    assert abs(mean) < 5 * se, (mean, se)


def test_state_soft_evidence_is_the_logistic_of_the_summed_log_ratios():
    """The infos' compiled ``z`` against SciPy's logistic function (an independent implementation),
    at ordinary log-ratios and at ones whose exponential overflows float64. The tanh form is exact
    to a few ulp of 1 in absolute terms (near 0 it loses relative digits, as it always has)."""
    from scipy.special import expit

    from leak_env.core import BatchState, state_soft_evidence

    rng = np.random.default_rng(5)
    state = BatchState.empty(4, 3, 5)
    state.llr[:] = rng.normal(0.0, 8.0, state.llr.shape)
    state.llr[0, :, :3] = [[400.0, -400.0, 0.0], [400.0, -400.0, 0.0], [1.0, -1.0, 0.0]]  # +-801 and 0
    z = state_soft_evidence(state)
    assert z.shape == (4, 15) and z.dtype == np.float64
    np.testing.assert_allclose(z, expit(state.llr.sum(axis=1)), rtol=0, atol=4 * np.finfo(float).eps)
    assert z[0, 0] == 1.0 and z[0, 1] == 0.0 and z[0, 2] == 0.5
    assert state_soft_evidence(state) is not state_soft_evidence(state)  # fresh arrays
