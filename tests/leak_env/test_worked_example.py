"""Thesis Section 9 (Figs. 32-33) worked example and hand-computed DPN / leak-belief numbers."""

from __future__ import annotations

import numpy as np
import pytest

import leak_env


def one_cell(ion=(0, 0), cond=(0, 0), mems=(0, 0)) -> dict[str, np.ndarray]:
    """Counts of a 1x1 grid: each pair is (true readings, false readings)."""
    return {s: np.array(v, dtype=np.int64).reshape(2, 1, 1) for s, v in
            (("ion", ion), ("cond", cond), ("mems", mems))}


# Section 9: at timestep 0 the helicopter senses; 5 Ion readings true, 3 Cond false, MEMS true.
WORKED = one_cell(ion=(5, 0), cond=(0, 3), mems=(1, 0))


def test_thesis_fig32_correct_model_53_17_percent():
    z = leak_env.soft_evidence(WORKED, "corr_corr")
    assert z.shape == (1, 1)
    assert abs(z[0, 0] - 0.5317) < 1e-4


def test_thesis_fig33_wrong_model_49_53_percent():
    z = leak_env.soft_evidence(WORKED, "wrong_corr")
    assert abs(z[0, 0] - 0.4953) < 1e-4


def test_worked_example_is_the_same_in_any_cell_of_a_grid():
    """A cell's DPN only sees its own readings: the example gives 53.17% in cell (1, 2) of 2x3."""
    counts = {s: np.zeros((2, 2, 3), np.int64) for s in ("ion", "cond", "mems")}
    for s in counts:
        counts[s][:, 1, 2] = WORKED[s][:, 0, 0]
    z = leak_env.soft_evidence(counts, "corr_corr")
    assert abs(z[1, 2] - 0.5317) < 1e-4
    np.testing.assert_allclose(np.delete(z.ravel(), 5), 0.5, atol=1e-15)


def test_hand_worked_causal_cell_corr_corr():
    """Ion 2 true / 1 false, Cond 0 true / 2 false, MEMS 1 true, under corr_corr, by hand.

    P(readings_s | Gas=g) = sum_x P(X=x | g) P(T | x)**k_T P(F | x)**k_F, Table 1 P(X=T|g) = 0.8 / 0.4:
      Ion,  Gas=T: 0.8 * 0.6**2 * 0.4 + 0.2 * 0.4**2 * 0.6 = 0.1152 + 0.0192 = 0.1344
      Ion,  Gas=F: 0.4 * 0.6**2 * 0.4 + 0.6 * 0.4**2 * 0.6 = 0.0576 + 0.0576 = 0.1152
      Cond, Gas=T: 0.8 * 0.25**2 + 0.2 * 0.75**2 = 0.05 + 0.1125 = 0.1625
      Cond, Gas=F: 0.4 * 0.25**2 + 0.6 * 0.75**2 = 0.025 + 0.3375 = 0.3625
      MEMS, Gas=T: 0.8 * 0.9 + 0.2 * 0.1 = 0.74
      MEMS, Gas=F: 0.4 * 0.9 + 0.6 * 0.1 = 0.42
    Gas=T: 0.1344 * 0.1625 * 0.74 = 0.0161616;  Gas=F: 0.1152 * 0.3625 * 0.42 = 0.0175392
    z = 0.0161616 / (0.0161616 + 0.0175392) = 0.0161616 / 0.0337008 = 0.479561316...
    """
    z = leak_env.soft_evidence(one_cell(ion=(2, 1), cond=(0, 2), mems=(1, 0)), "corr_corr")
    assert z[0, 0] == pytest.approx(0.0161616 / 0.0337008, abs=1e-12)
    assert z[0, 0] == pytest.approx(0.479561316, abs=1e-9)


def test_hand_worked_direct_cell_wrong_corr():
    """Same readings under wrong_corr: marginal CPTs Ion 0.56 / 0.48, Cond 0.65 / 0.45, MEMS 0.74 / 0.42.

      Gas=T: 0.56**2 * 0.44 * 0.35**2 * 0.74 = 0.137984 * 0.1225 * 0.74 = 0.0125082496
      Gas=F: 0.48**2 * 0.52 * 0.55**2 * 0.42 = 0.119808 * 0.3025 * 0.42 = 0.0152216064
      z = 0.0125082496 / 0.027729856 = 0.451075173...
    """
    z = leak_env.soft_evidence(one_cell(ion=(2, 1), cond=(0, 2), mems=(1, 0)), "wrong_corr")
    assert z[0, 0] == pytest.approx(0.0125082496 / 0.027729856, abs=1e-12)


def test_hand_worked_leak_belief_two_cells():
    """1x2 grid, z = (0.8, 0.5), p = 1, rho = 0.2 (eqs. 45-49):

      L=0: [1 * 0.8] * [0.2 * 0.5 + 0.8 * 0.5] = 0.8 * 0.5 = 0.4
      L=1: [0.2 * 0.8 + 0.8 * 0.2] * [1 * 0.5] = 0.32 * 0.5 = 0.16
      normalised: 0.4 / 0.56 = 5/7, 0.16 / 0.56 = 2/7
    """
    b = leak_env.leak_belief(np.array([[0.8, 0.5]]), p=1.0, rho=0.2)
    np.testing.assert_allclose(b, [[5 / 7, 2 / 7]], rtol=0, atol=1e-14)


def test_hand_worked_leak_belief_soft_contamination():
    """1x2 grid, z = (0.9, 0.3), p = 0.5, rho = 0.5: q = 0.5 at d=0, 0.25 at d=1.

      L=0: [0.5 * 0.9 + 0.5 * 0.1] * [0.25 * 0.3 + 0.75 * 0.7] = 0.5 * 0.6 = 0.3
      L=1: [0.25 * 0.9 + 0.75 * 0.1] * [0.5 * 0.3 + 0.5 * 0.7] = 0.3 * 0.5 = 0.15
      normalised: 2/3, 1/3
    """
    b = leak_env.leak_belief(np.array([[0.9, 0.3]]), p=0.5, rho=0.5)
    np.testing.assert_allclose(b, [[2 / 3, 1 / 3]], rtol=0, atol=1e-14)


# SPEC.md section 3 table; wrong_* are the marginals sum_x P(x | g) P(S=T | x) worked by hand:
#   corr:  Ion 0.8*0.6+0.2*0.4 = 0.56,  0.4*0.6+0.6*0.4 = 0.48;  Cond 0.65, 0.45
#   soft:  Ion 0.8*0.51+0.2*0.49 = 0.506, 0.4*0.51+0.6*0.49 = 0.498;  Cond 0.59, 0.47
#   hard:  Ion 0.8*0.7+0.2*0.3 = 0.62,  0.4*0.7+0.6*0.3 = 0.46;  Cond 0.71, 0.43
#   MEMS always 0.8*0.9+0.2*0.1 = 0.74, 0.4*0.9+0.6*0.1 = 0.42
SPEC_TABLE = {
    "corr_corr": ("causal", (0.6, 0.4), (0.75, 0.25), (0.9, 0.1)),
    "corr_soft": ("causal", (0.51, 0.49), (0.65, 0.35), (0.9, 0.1)),
    "corr_hard": ("causal", (0.7, 0.3), (0.85, 0.15), (0.9, 0.1)),
    "wrong_corr": ("direct", (0.56, 0.48), (0.65, 0.45), (0.74, 0.42)),
    "wrong_soft": ("direct", (0.506, 0.498), (0.59, 0.47), (0.74, 0.42)),
    "wrong_hard": ("direct", (0.62, 0.46), (0.71, 0.43), (0.74, 0.42)),
}


@pytest.mark.parametrize("name", list(SPEC_TABLE))
def test_scenarios_match_spec_table(name):
    structure, ion, cond, mems = SPEC_TABLE[name]
    model = leak_env.SCENARIOS[name]
    assert model.structure == structure
    np.testing.assert_allclose(model.ion, ion, atol=1e-12)
    np.testing.assert_allclose(model.cond, cond, atol=1e-12)
    np.testing.assert_allclose(model.mems, mems, atol=1e-12)
    if structure == "causal":
        np.testing.assert_allclose(model.latent, (0.8, 0.4), atol=1e-12)


def test_exactly_six_scenarios_and_nature_is_tables_1_to_4():
    assert set(leak_env.SCENARIOS) == set(SPEC_TABLE)
    nature = leak_env.NATURE
    assert nature.structure == "causal"
    assert tuple(nature.latent) == (0.8, 0.4)
    assert tuple(nature.ion) == (0.6, 0.4)
    assert tuple(nature.cond) == (0.75, 0.25)
    assert tuple(nature.mems) == (0.9, 0.1)
