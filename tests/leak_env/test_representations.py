"""Belief-state representations (thesis Section 6.1, SPEC.md section 6) against hand-worked values."""

from __future__ import annotations

import math

import numpy as np
import pytest

import leak_env

OUT = -1  # marks an egocentric slot outside the grid (reads 0)


def entropy_bits(b: np.ndarray) -> np.ndarray:
    """Binary entropy in bits written out cell by cell, H(0) = H(1) = 0."""
    out = np.zeros(len(b))
    for i, v in enumerate(b):
        if 0.0 < v < 1.0:
            out[i] = -(v * math.log2(v) + (1 - v) * math.log2(1 - v))
    return out


def observe(name: str, rows: int, cols: int, belief, pos) -> np.ndarray:
    rep = leak_env.make_representation(name, rows, cols)
    belief = np.asarray(belief, dtype=np.float64).reshape(1, rows * cols)
    obs = rep(belief, np.array([pos], dtype=np.int64))
    assert obs.shape == (1, rep.size)
    assert rep.space.contains(obs[0])
    return obs[0]


def distinct_belief(rows: int, cols: int, seed: int = 0) -> np.ndarray:
    """A belief whose cells all have different entropies (all values below 1/2, all different)."""
    rng = np.random.default_rng(seed)
    w = rng.permutation(np.arange(1, rows * cols + 1)).astype(float)
    return w / w.sum()


def one_hot(i: int, n: int) -> np.ndarray:
    v = np.zeros(n)
    v[i] = 1.0
    return v


def gather(h: np.ndarray, cells: list[int]) -> np.ndarray:
    return np.array([0.0 if c == OUT else h[c] for c in cells])


# ---------------------------------------------------------------- sizes (thesis counts)


@pytest.mark.parametrize("n,leak_part", [(3, 41), (5, 145), (2, 13), (10, 685)])
def test_ego_full_size(n, leak_part):
    """Eq. 57: ((4n-3)**2 - 1)/2 + 1 leak-belief entries: 41 on 3x3 (Fig. 15), 145 on 5x5 (Sec. 7.3)."""
    assert ((4 * n - 3) ** 2 - 1) // 2 + 1 == leak_part
    assert leak_env.representation_size("ego_full", n, n) == n * n + leak_part


def test_ego_full_size_non_square():
    # radius (n-1)+(m-1) = 3 on 2x3: the rhombus holds 1 + 4*(1+2+3) = 25 cells.
    assert leak_env.representation_size("ego_full", 2, 3) == 6 + 25


@pytest.mark.parametrize("n", [2, 3, 5, 10])
@pytest.mark.parametrize("v,size,leak_part", [(0, 18, 9), (1, 26, 17), (2, 42, 33), (5, 138, 129)])
def test_ego_v_size(n, v, size, leak_part):
    """Eq. 58: 9 partitions + (2v+1)**2 centre + 8 suburbs; thesis: 18 features for v=0 and
    leak-belief parts of 9 / 17 / 33 / 129 for v = 0 / 1 / 2 / 5."""
    assert leak_env.representation_size(f"ego_{v}", n, n) == size
    assert size - 9 == leak_part


@pytest.mark.parametrize("n", [2, 3, 5, 10])
def test_prob_entropy_bins_sizes(n):
    cells = n * n
    assert leak_env.representation_size("prob", n, n) == 2 * cells
    assert leak_env.representation_size("entropy", n, n) == 2 * cells
    assert leak_env.representation_size("bins_3", n, n) == 2 + cells


TABLE_5 = {2: 384, 3: 1944, 4: 6144, 5: 15000, 10: 240000}
TABLE_6 = {2: 27648, 3: 1062882, 4: 14155776, 5: 105468750, 10: 54000000000}


@pytest.mark.parametrize("k", sorted(TABLE_5))
def test_table_5(k):
    assert leak_env.table_entries_bound(2, 2, k) == TABLE_5[k]


@pytest.mark.parametrize("k", sorted(TABLE_6))
def test_table_6(k):
    assert leak_env.table_entries_bound(3, 3, k) == TABLE_6[k]


def test_spaces():
    for name in ("prob", "entropy", "ego_full", "ego_0", "ego_2"):
        space = leak_env.make_representation(name, 3, 3).space
        assert space.dtype == np.float32
        assert space.shape == (leak_env.representation_size(name, 3, 3),)
        assert np.all(space.low == 0.0) and np.all(space.high == 1.0)
    bins = leak_env.make_representation("bins_4", 2, 3).space
    np.testing.assert_array_equal(bins.nvec, [2, 3, 4, 4, 4, 4, 4, 4])


# ---------------------------------------------------------------- egocentric ordering by hand
# Order: Manhattan distance from the helicopter, then clockwise from north. Offsets (dy, dx):
#   d=1: N(-1,0) E(0,1) S(1,0) W(0,-1)
#   d=2: (-2,0) (-1,1) (0,2) (1,1) (2,0) (1,-1) (0,-2) (-1,-1)
#   d=3: (-3,0) (-2,1) (-1,2) (0,3) (1,2) (2,1) (3,0) (2,-1) (1,-2) (0,-3) (-1,-2) (-2,-1)
#   d=4: (-4,0) (-3,1) (-2,2) (-1,3) (0,4) (1,3) (2,2) (3,1) (4,0) (3,-1) (2,-2) (1,-3) (0,-4)
#        (-1,-3) (-2,-2) (-3,-1)
# 3x3 flat cells:  0 1 2 / 3 4 5 / 6 7 8.
EGO_FULL_3X3 = {
    (0, 0): [0]
    + [OUT, 1, 3, OUT]
    + [OUT, OUT, 2, 4, 6, OUT, OUT, OUT]
    + [OUT, OUT, OUT, OUT, 5, 7, OUT, OUT, OUT, OUT, OUT, OUT]
    + [OUT] * 6 + [8] + [OUT] * 9,
    (1, 1): [4]
    + [1, 5, 7, 3]
    + [OUT, 2, OUT, 8, OUT, 6, OUT, 0]
    + [OUT] * 12
    + [OUT] * 16,
    (2, 2): [8]
    + [5, OUT, OUT, 7]
    + [2, OUT, OUT, OUT, OUT, OUT, 6, 4]
    + [OUT] * 10 + [3, 1]
    + [OUT] * 14 + [0, OUT],
}


@pytest.mark.parametrize("pos", sorted(EGO_FULL_3X3))
def test_ego_full_order_3x3(pos):
    order = EGO_FULL_3X3[pos]
    assert len(order) == 41
    b = distinct_belief(3, 3)
    h = entropy_bits(b)
    obs = observe("ego_full", 3, 3, b, pos)
    np.testing.assert_array_equal(obs[:9], one_hot(pos[0] * 3 + pos[1], 9))
    np.testing.assert_allclose(obs[9:], gather(h, order), rtol=0, atol=1e-6)
    # Every cell of the grid appears exactly once; the rest of the rhombus reads 0.
    assert sorted(c for c in order if c != OUT) == list(range(9))


def test_ego_full_order_one_row():
    """1x3, helicopter at (0, 0): radius (1-1)+(3-1) = 2, 13 offsets; only E at d=1 and (0, 2) at d=2."""
    order = [0] + [OUT, 1, OUT, OUT] + [OUT, OUT, 2, OUT, OUT, OUT, OUT, OUT]
    b = np.array([0.2, 0.3, 0.5])
    obs = observe("ego_full", 1, 3, b, (0, 0))
    assert obs.shape == (3 + 13,)
    np.testing.assert_allclose(obs[3:], gather(entropy_bits(b), order), rtol=0, atol=1e-6)


# Centre squares (|dy|, |dx| <= v) in egocentric order:
#   v=1: (0,0) N E S W (-1,1) (1,1) (1,-1) (-1,-1)
#   v=2: (0,0) N E S W | (-2,0) (-1,1) (0,2) (1,1) (2,0) (1,-1) (0,-2) (-1,-1)
#        | (-2,1) (-1,2) (1,2) (2,1) (2,-1) (1,-2) (-1,-2) (-2,-1) | (-2,2) (2,2) (2,-2) (-2,-2)
# 5x5 flat cells: y*5 + x.
EGO_CASES = [
    # (rows, cols, v, pos, partition, centre cells, suburbs N NE E SE S SW W NW)
    (
        5, 5, 0, (1, 1), 4, [6],
        [[1], [2, 3, 4], [7, 8, 9], [12, 13, 14, 17, 18, 19, 22, 23, 24], [11, 16, 21], [10, 15, 20],
         [5], [0]],
    ),
    (
        5, 5, 1, (1, 2), 4, [7, 2, 8, 12, 6, 3, 13, 11, 1],
        [[], [], [4, 9, 14], [19, 24], [16, 17, 18, 21, 22, 23], [15, 20], [0, 5, 10], []],
    ),
    (
        5, 5, 2, (0, 1), 1,
        [1, OUT, 2, 6, 0, OUT, OUT, 3, 7, 11, 5, OUT, OUT, OUT, OUT, 8, 12, 10, OUT, OUT, OUT,
         OUT, 13, OUT, OUT],
        [[], [], [4, 9, 14], [19, 24], [15, 16, 17, 18, 20, 21, 22, 23], [], [], []],
    ),
    (3, 3, 1, (1, 1), 4, [4, 1, 5, 7, 3, 2, 8, 6, 0], [[]] * 8),
    (3, 3, 1, (0, 0), 0, [0, OUT, 1, 3, OUT, OUT, 4, OUT, OUT], [[], [], [2, 5], [8], [6, 7], [], [], []]),
    (
        3, 3, 0, (2, 1), 7, [7],
        [[1, 4], [2, 5], [8], [], [], [], [6], [0, 3]],
    ),
]


@pytest.mark.parametrize("rows,cols,v,pos,partition,centre,suburbs", EGO_CASES)
def test_ego_v_by_hand(rows, cols, v, pos, partition, centre, suburbs):
    assert len(centre) == (2 * v + 1) ** 2 and len(suburbs) == 8
    b = distinct_belief(rows, cols, seed=v)
    h = entropy_bits(b)
    obs = observe(f"ego_{v}", rows, cols, b, pos)
    np.testing.assert_array_equal(obs[:9], one_hot(partition, 9))
    np.testing.assert_allclose(obs[9 : 9 + len(centre)], gather(h, centre), rtol=0, atol=1e-6)
    means = [h[s].mean() if s else 0.0 for s in suburbs]
    np.testing.assert_allclose(obs[9 + len(centre) :], means, rtol=0, atol=1e-6)
    # Centre and suburbs partition the grid.
    cells = [c for c in centre if c != OUT] + [c for s in suburbs for c in s]
    assert sorted(cells) == list(range(rows * cols))


# Fig. 16 partitions, 3 * row class + column class (0 first, 2 last, 1 otherwise).
PARTITIONS = {
    (3, 3): [[0, 1, 2], [3, 4, 5], [6, 7, 8]],
    (4, 4): [[0, 1, 1, 2], [3, 4, 4, 5], [3, 4, 4, 5], [6, 7, 7, 8]],
    (2, 2): [[0, 2], [6, 8]],
    (3, 5): [[0, 1, 1, 1, 2], [3, 4, 4, 4, 5], [6, 7, 7, 7, 8]],
}


@pytest.mark.parametrize("shape", sorted(PARTITIONS))
def test_boundary_partition_one_hot(shape):
    rows, cols = shape
    b = np.full(rows * cols, 1 / (rows * cols))
    for y in range(rows):
        for x in range(cols):
            obs = observe("ego_0", rows, cols, b, (y, x))
            np.testing.assert_array_equal(obs[:9], one_hot(PARTITIONS[shape][y][x], 9))


def test_ego_v_larger_than_grid_pads_with_zero():
    """ego_5 on 3x3: the 121-cell centre covers the grid, every suburb is empty (reads 0)."""
    b = distinct_belief(3, 3)
    obs = observe("ego_5", 3, 3, b, (0, 2))
    centre = obs[9 : 9 + 121]
    assert np.count_nonzero(centre) == 9
    np.testing.assert_allclose(np.sort(centre[centre > 0]), np.sort(entropy_bits(b)), atol=1e-6)
    np.testing.assert_array_equal(obs[130:], 0.0)


# ---------------------------------------------------------------- prob, entropy, bins


def test_prob_by_hand():
    b = [0.1, 0.2, 0.3, 0.4]
    obs = observe("prob", 2, 2, b, (1, 0))
    np.testing.assert_allclose(obs, [0, 0, 1, 0, 0.1, 0.2, 0.3, 0.4], atol=1e-7)


def test_entropy_by_hand():
    obs = observe("entropy", 2, 2, [0.5, 0.5, 0.0, 0.0], (0, 1))
    np.testing.assert_array_equal(obs, [0, 1, 0, 0, 1, 1, 0, 0])  # H(0.5) = 1, H(0) = 0
    obs = observe("entropy", 2, 2, [1.0, 0.0, 0.0, 0.0], (0, 0))
    np.testing.assert_array_equal(obs, [1, 0, 0, 0, 0, 0, 0, 0])  # H(1) = H(0) = 0
    # H(1/4) = 1/4 * 2 + 3/4 * log2(4/3) = 0.5 + 0.75 * 0.4150374993 = 0.8112781245
    obs = observe("entropy", 2, 2, [0.25] * 4, (1, 1))
    np.testing.assert_allclose(obs[4:], 0.8112781245, atol=1e-7)


def test_entropies_in_unit_interval():
    rng = np.random.default_rng(5)
    for _ in range(50):
        b = rng.dirichlet(np.full(9, rng.uniform(0.05, 3)))
        b[rng.integers(9)] = 0.5 if rng.random() < 0.3 else b[rng.integers(9)]
        b = b / b.sum()
        pos = tuple(rng.integers(0, 3, size=2))
        for name in ("entropy", "ego_full", "ego_0", "ego_1", "ego_2"):
            obs = observe(name, 3, 3, b, pos)
            assert np.all(np.isfinite(obs)) and obs.min() >= 0.0 and obs.max() <= 1.0


def test_entropy_representation_batch():
    """The representation maps a batch row by row."""
    rng = np.random.default_rng(9)
    beliefs = rng.dirichlet(np.ones(6), size=5)
    pos = np.array([[0, 0], [1, 2], [0, 1], [1, 1], [0, 2]])
    rep = leak_env.make_representation("entropy", 2, 3)
    obs = rep(beliefs, pos)
    for i in range(5):
        np.testing.assert_allclose(obs[i, 6:], entropy_bits(beliefs[i]), atol=1e-6)
        np.testing.assert_array_equal(obs[i, :6], one_hot(pos[i, 0] * 3 + pos[i, 1], 6))


@pytest.mark.parametrize(
    "k,belief,expected",
    [
        # index = min(floor(P * k), k - 1)
        (10, [0.05, 0.15, 0.3, 0.5], [0, 1, 3, 5]),  # 0.5, 1.5, 3.0, 5.0
        (3, [0.05, 0.15, 0.3, 0.5], [0, 0, 0, 1]),  # 0.15, 0.45, 0.9, 1.5
        (2, [0.25, 0.25, 0.25, 0.25], [0, 0, 0, 0]),  # 0.5
        (4, [0.25, 0.25, 0.25, 0.25], [1, 1, 1, 1]),  # 1.0
        (5, [1.0, 0.0, 0.0, 0.0], [4, 0, 0, 0]),  # P = 1 -> k - 1
        (2, [0.0, 1.0, 0.0, 0.0], [0, 1, 0, 0]),
        (3, [0.7, 0.2, 0.1, 0.0], [2, 0, 0, 0]),  # 2.1, 0.6, 0.3
    ],
)
def test_bins_by_hand(k, belief, expected):
    obs = observe(f"bins_{k}", 2, 2, belief, (1, 0))
    assert np.issubdtype(obs.dtype, np.integer)
    np.testing.assert_array_equal(obs, [1, 0, *expected])


def test_bins_position_is_y_then_x():
    obs = observe("bins_2", 2, 3, np.full(6, 1 / 6), (1, 2))
    np.testing.assert_array_equal(obs[:2], [1, 2])
