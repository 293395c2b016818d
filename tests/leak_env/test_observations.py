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
from leak_env.observations import features, features_packed, features_packed_t, features_where, pack
from leak_env.representations import make_representation
from thesis_agents.features import compute, feature_tables

CONTINUOUS = ["prob", "entropy", "ego_full", "ego_0", "ego_1", "ego_2", "ego_5", "ego_0+t", "prob+t"]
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
    rep = make_representation(name, rows, cols, max_steps=3000)
    belief, pos = _beliefs(rows * cols, 400, rng), _positions(rows, cols, 400, rng)
    t = rng.integers(0, 3000, 400)
    ours, oracle = rep.compute(belief, pos, t), rep(belief, pos, t)
    assert ours.dtype == oracle.dtype == np.float32 and ours.shape == oracle.shape == (400, rep.size)
    np.testing.assert_array_max_ulp(ours, oracle, maxulp=1)
    assert np.mean(ours != oracle) < 1e-3  # one-ulp ties are rare; a wrong order or log is not


@pytest.mark.parametrize("name", CONTINUOUS)
def test_learner_features_are_the_observations_in_float64(name):
    """The thesis learners' float64 features, cast to float32, are the env's observations, exactly."""
    rng = np.random.default_rng(3)
    rep = make_representation(name, 3, 4, max_steps=3000)
    belief, pos, t = _beliefs(12, 200, rng), _positions(3, 4, 200, rng), rng.integers(0, 3000, 200)
    ours = compute(feature_tables(rep, 3, 4), belief, pos, t)
    assert ours.dtype == np.float64
    np.testing.assert_array_equal(ours.astype(np.float32), rep.compute(belief, pos, t))
    np.testing.assert_array_equal(ours.astype(np.float32).astype(np.float64), ours)  # float32 values


def test_feature_tables_refuse_another_grid():
    with pytest.raises(ValueError, match="representation"):
        feature_tables(make_representation("ego_1", 3, 3), 3, 4)


def test_observe_where_writes_only_the_masked_rows():
    rng = np.random.default_rng(5)
    rep = make_representation("ego_2+t", 4, 5, max_steps=3000)
    state = core.BatchState.empty(50, 4, 5)
    state.belief[:] = _beliefs(20, 50, rng)
    state.pos[:] = _positions(4, 5, 50, rng)
    state.t[:] = rng.integers(0, 100, 50)
    mask = rng.random(50) < 0.3
    out = np.full((50, rep.size), -7.0, np.float32)
    rep.observe_where(state, mask, out)
    np.testing.assert_array_equal(out[mask], rep(state.belief, state.pos, state.t)[mask])
    assert (out[~mask] == -7.0).all()
    every = np.full((50, rep.size), -7.0, np.float32)
    features_where(state.belief, state.pos, state.t, *pack(rep.tables), np.ones(50, np.bool_), every)
    np.testing.assert_array_equal(every, rep(state.belief, state.pos, state.t))


@pytest.mark.parametrize("name", CONTINUOUS)
def test_packed_tables_give_the_same_observations(name):
    """The envs' calls (`pack`) and the learners' (the named tuple) compute the same values."""
    rng = np.random.default_rng(8)
    rep = make_representation(name, 4, 3, max_steps=3000)
    belief, pos, t = _beliefs(12, 100, rng), _positions(4, 3, 100, rng), rng.integers(0, 3000, 100)
    ours, theirs = np.empty((100, rep.size), np.float32), np.empty((100, rep.size), np.float32)
    if rep.tables.time_horizon:
        features_packed_t(belief, pos, t, *pack(rep.tables), ours)
    else:
        features_packed(belief, pos, *pack(rep.tables), ours)
    features(belief, pos, t if rep.tables.time_horizon else np.zeros(100, np.int64), rep.tables, theirs)
    np.testing.assert_array_equal(ours, theirs)


@pytest.mark.parametrize("name", ["ego_2", "entropy", "ego_full", "ego_1+t"])
def test_env_observations_follow_the_oracle_along_episodes(name):
    """Observations of a rolled-out env, belief by belief, equal the oracle's (1 ulp, see above)."""
    env = LeakDetectionEnv(rows=3, cols=4, representation=name, scenario="wrong_corr", max_steps=60)
    rng = np.random.default_rng(11)
    obs, _ = env.reset(seed=4)
    for _ in range(300):
        s = env.state
        np.testing.assert_array_max_ulp(obs, env.representation(s.belief, s.pos, s.t)[0], maxulp=1)
        obs, _, terminated, _, _ = env.step(int(rng.integers(0, 5)) if rng.random() > 0.02 else 5)
        if terminated:
            obs, _ = env.reset()


def test_the_evidence_feature_is_log2_of_one_plus_the_actions_taken_scaled_to_the_horizon():
    """``+t`` appends log2(1 + t) / log2(1 + max_steps); with max_steps 7 that is log2(1 + t) / 3:
    0 after a reset, 1/3 after one action, 2/3 after three, 1 at the abort (by hand)."""
    env = LeakDetectionEnv(rows=3, cols=3, representation="ego_0+t", max_steps=7)
    base = LeakDetectionEnv(rows=3, cols=3, representation="ego_0", max_steps=7)
    assert env.observation_space.shape == (base.observation_space.shape[0] + 1,)
    obs, _ = env.reset(seed=3)
    plain, _ = base.reset(seed=3)
    seen = [obs[-1]]
    np.testing.assert_array_equal(obs[:-1], plain)
    for action in (0, 4, 2, 4, 1, 4, 3):  # moves and senses only: the episode runs to its abort
        obs, *_ = env.step(action)
        plain, *_ = base.step(action)
        np.testing.assert_array_equal(obs[:-1], plain)  # the base observation is untouched
        seen.append(obs[-1])
        assert env.observation_space.contains(obs)
    third = [np.float32(np.log2(1 + t) / 3) for t in range(8)]
    assert seen == third
    assert (third[0], third[1], third[3], third[7]) == (0.0, np.float32(1 / 3), np.float32(2 / 3), 1.0)


def test_the_evidence_feature_passes_gymnasiums_checker():
    from gymnasium.utils.env_checker import check_env

    check_env(LeakDetectionEnv(rows=2, cols=3, representation="entropy+t", max_steps=50), skip_render_check=True)
    with pytest.raises(ValueError, match="needs max_steps"):
        make_representation("entropy+t", 2, 3)


@pytest.mark.parametrize("name", ["bins_2+t", "belief_state+t", "ego_0+t+t", "ego_0t", "bins_2+argmax",
                                  "belief_state+argmax", "ego_0+argmax+t", "ego_0+t+argmax"])
def test_the_evidence_feature_follows_continuous_representations_only(name):
    with pytest.raises(ValueError, match="representation"):
        make_representation(name, 3, 3, max_steps=3000)


def _argmax_features_by_hand(info: dict, rows: int, cols: int, max_steps: int) -> list[float]:
    """``+argmax``'s five features from the env's info, with loops over the cells."""
    belief, (y, x) = info["leak_belief"], info["position"]
    mems = info["reading_counts"]["mems"]
    top = belief.max()
    cells = [(abs(cy - y) + abs(cx - x), cy * cols + cx, cy, cx)
             for cy in range(rows) for cx in range(cols) if belief[cy, cx] >= top]
    _, _, ty, tx = min(cells)  # the nearest tied cell, the lowest index among equally near ones
    scale = np.log2(1 + max_steps)
    return [belief[ty, tx], (ty - y) / max(rows - 1, 1), (tx - x) / max(cols - 1, 1),
            np.log2(1 + mems[0, ty, tx]) / scale, np.log2(1 + mems[1, ty, tx]) / scale]


@pytest.mark.parametrize(("rows", "cols"), [(3, 3), (2, 5), (1, 4)])
def test_the_argmax_features_are_the_stopping_evidence_at_the_nearest_argmax_cell(rows, cols):
    """``+argmax`` appends the largest belief, the offset to the argmax cell and that cell's MEMS
    true and false readings (log2(1 + n) / log2(1 + max_steps)), computed here from the info by
    loops; the base observation is untouched. At a reset the belief is uniform, so the target is
    the helicopter's own cell: [1/N, 0, 0, 0, 0]."""
    env = LeakDetectionEnv(rows=rows, cols=cols, representation="ego_0+argmax", max_steps=15)
    base = LeakDetectionEnv(rows=rows, cols=cols, representation="ego_0", max_steps=15)
    assert env.observation_space.shape == (base.observation_space.shape[0] + 5,)
    obs, _ = env.reset(seed=5)
    base.reset(seed=5)
    np.testing.assert_array_equal(obs[-5:], np.float32([1 / (rows * cols), 0, 0, 0, 0]))
    rng = np.random.default_rng(rows * cols)
    offsets: set[tuple[float, float]] = set()
    readings: set[float] = set()
    for _ in range(300):
        action = int(rng.integers(0, 5)) if rng.random() > 0.1 else 5
        obs, _, terminated, _, info = env.step(action)
        plain, *_ = base.step(action)
        np.testing.assert_array_equal(obs[:-5], plain)
        np.testing.assert_allclose(obs[-5:], _argmax_features_by_hand(info, rows, cols, 15), rtol=1e-6, atol=1e-7)
        assert env.observation_space.contains(obs)
        offsets.add((float(obs[-4]), float(obs[-3])))
        readings.update(np.round(obs[-2:] * 4, 4))  # log2(1 + n): max_steps 15 scales by log2(16) = 4
        if terminated:
            env.reset()
            base.reset()
    assert len(offsets) > 2  # the target did move away from the helicopter
    assert {0.0, 1.0} <= readings and max(readings) > 1.0  # 0, 1 and more readings at the target were seen


def test_an_evidence_representation_asks_for_t():
    rep = make_representation("ego_0+t", 3, 3, max_steps=20)
    belief, pos = np.full((2, 9), 1 / 9), np.zeros((2, 2), np.int64)
    with pytest.raises(ValueError, match="t "):
        rep.compute(belief, pos)
    for bad in (np.array([1, -1]), np.array([1.0, 2.0]), np.array([1, 2, 3])):
        with pytest.raises(ValueError, match=r"t must be \(2,\) non-negative integers"):
            rep.compute(belief, pos, bad)


def test_learning_episodes_cut_shorter_keep_the_test_episodes_scale():
    """`with_deadline`: a learning env of max_steps 30 reads the same +t feature as the test env of
    1000 at the same t, log2(1 + t) / log2(1001); its own max_steps would give log2(1 + t) / log2(31)."""
    from leak_env.env import with_deadline

    kw = dict(rows=3, cols=3, representation="ego_0+t", max_steps=1000)
    learn, test = LeakDetectionEnv(**with_deadline(kw, 30)), LeakDetectionEnv(**kw)
    assert learn.params.max_steps == 30 and learn.representation.tables.time_horizon == 1000
    a, _ = learn.reset(seed=1)
    b, _ = test.reset(seed=1)
    for action in (0, 4, 4):
        a, *_ = learn.step(action)
        b, *_ = test.step(action)
    np.testing.assert_array_equal(a, b)
    assert a[-1] == np.float32(2 / np.log2(1001))
    assert with_deadline({**kw, "time_horizon": 50}, 30)["time_horizon"] == 50
    with pytest.raises(ValueError, match="time_horizon must be None"):
        LeakDetectionEnv(**{**kw, "time_horizon": 0})
    with pytest.raises(ValueError, match=r"at least max_steps \(1000\); got 50"):  # the feature would pass 1
        LeakDetectionEnv(**{**kw, "time_horizon": 50})
