"""The compiled representations (`leak_env.observations`) against the NumPy oracle.

The oracle (`Representation.__call__`) computes entropies with NumPy's log2 and the suburbs'
means with einsum; the compiled code uses glibc's log2 (`leak_env.libm`) and sums each suburb in
cell order. Both round float64 values to float32, so they can differ only where the two float64
values (equal to about 1e-16) fall on either side of a float32 rounding boundary: at most one
float32 ulp. On the development machine every value compared here is equal.
"""

from __future__ import annotations

import numpy as np
import pytest

from leak_env import core
from leak_env.env import LeakDetectionEnv
from leak_env.observations import features, features_packed, features_where, pack
from leak_env.representations import make_representation
from thesis_agents.features import compute, feature_tables

CONTINUOUS = ["prob", "entropy", "ego_full", "ego_0", "ego_1", "ego_2", "ego_5"]
GRIDS = [(1, 1), (1, 4), (4, 1), (2, 5), (3, 3), (4, 7), (5, 5), (10, 10)]  # 10x10: vectorised entropies


def _beliefs(cells: int, n: int, rng: np.random.Generator) -> np.ndarray:
    """Random beliefs plus the edge cases of the entropy: 0, 1, 1/2, subnormal, near 1."""
    belief = rng.dirichlet(np.full(cells, 0.3), size=n)
    belief[0] = np.eye(cells)[0]  # entropies of exactly 0
    belief[1] = 1.0 / cells
    edge = np.array([0.5, 5e-324, 1e-310, 1.0 - 2.0**-53, 2.0**-1022, 0.25])
    for i in range(2, 8):
        belief[i] = edge[(np.arange(cells) + i) % edge.size]
    return belief


def _positions(rows: int, cols: int, n: int, rng: np.random.Generator) -> np.ndarray:
    return np.stack([rng.integers(0, rows, n), rng.integers(0, cols, n)], axis=1)


@pytest.mark.parametrize("name", CONTINUOUS)
@pytest.mark.parametrize(("rows", "cols"), GRIDS)
def test_compiled_observations_equal_the_numpy_oracle(name, rows, cols):
    rng = np.random.default_rng(rows * 100 + cols)
    rep = make_representation(name, rows, cols)
    belief, pos = _beliefs(rows * cols, 400, rng), _positions(rows, cols, 400, rng)
    ours, oracle = rep.compute(belief, pos), rep(belief, pos)
    assert ours.dtype == oracle.dtype == np.float32 and ours.shape == oracle.shape == (400, rep.size)
    np.testing.assert_array_max_ulp(ours, oracle, maxulp=1)
    assert np.mean(ours != oracle) < 1e-3  # one-ulp ties are rare; a wrong order or log is not


@pytest.mark.parametrize("name", CONTINUOUS)
def test_learner_features_are_the_observations_in_float64(name):
    """The thesis learners' float64 features, cast to float32, are the env's observations, exactly."""
    rng = np.random.default_rng(3)
    rep = make_representation(name, 3, 4)
    belief, pos = _beliefs(12, 200, rng), _positions(3, 4, 200, rng)
    ours = compute(feature_tables(rep, 3, 4), belief, pos)
    assert ours.dtype == np.float64
    np.testing.assert_array_equal(ours.astype(np.float32), rep.compute(belief, pos))
    np.testing.assert_array_equal(ours.astype(np.float32).astype(np.float64), ours)  # float32 values


def test_feature_tables_refuse_another_grid():
    with pytest.raises(ValueError, match="representation"):
        feature_tables(make_representation("ego_1", 3, 3), 3, 4)


def test_observe_where_writes_only_the_masked_rows():
    rng = np.random.default_rng(5)
    rep = make_representation("ego_2", 4, 5)
    state = core.BatchState.empty(50, 4, 5)
    state.belief[:] = _beliefs(20, 50, rng)
    state.pos[:] = _positions(4, 5, 50, rng)
    mask = rng.random(50) < 0.3
    out = np.full((50, rep.size), -7.0, np.float32)
    rep.observe_where(state, mask, out)
    np.testing.assert_array_equal(out[mask], rep(state.belief, state.pos)[mask])
    assert (out[~mask] == -7.0).all()
    every = np.full((50, rep.size), -7.0, np.float32)
    features_where(state.belief, state.pos, *pack(rep.tables), np.ones(50, np.bool_), every)
    np.testing.assert_array_equal(every, rep(state.belief, state.pos))


@pytest.mark.parametrize("name", CONTINUOUS)
def test_packed_tables_give_the_same_observations(name):
    """The envs' calls (`pack`) and the learners' (the named tuple) compute the same values."""
    rng = np.random.default_rng(8)
    rep = make_representation(name, 4, 3)
    belief, pos = _beliefs(12, 100, rng), _positions(4, 3, 100, rng)
    ours, theirs = np.empty((100, rep.size), np.float32), np.empty((100, rep.size), np.float32)
    features_packed(belief, pos, *pack(rep.tables), ours)
    features(belief, pos, rep.tables, theirs)
    np.testing.assert_array_equal(ours, theirs)


@pytest.mark.parametrize("name", ["ego_2", "entropy", "ego_full"])
def test_env_observations_follow_the_oracle_along_episodes(name):
    """Observations of a rolled-out env, belief by belief, equal the oracle's (1 ulp, see above)."""
    env = LeakDetectionEnv(rows=3, cols=4, representation=name, scenario="wrong_corr", max_steps=60)
    rng = np.random.default_rng(11)
    obs, _ = env.reset(seed=4)
    for _ in range(300):
        s = env.state
        np.testing.assert_array_max_ulp(obs, env.representation(s.belief, s.pos)[0], maxulp=1)
        obs, _, terminated, _, _ = env.step(int(rng.integers(0, 5)) if rng.random() > 0.02 else 5)
        if terminated:
            obs, _ = env.reset()
