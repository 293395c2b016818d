"""Helpers shared by the single-env and vector-env tests."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

ENV_ID = "LeakDetection-v0"
REPRESENTATIONS = ["prob", "entropy", "ego_full", "ego_0", "ego_2", "bins_3"]
SENSORS = ("ion", "cond", "mems")
MOVES = {0: (-1, 0), 1: (1, 0), 2: (0, 1), 3: (0, -1)}  # N, S, E, W (SPEC section 1)


def make(**kwargs):
    kwargs.setdefault("rows", 3)
    kwargs.setdefault("cols", 3)
    return gym.make(ENV_ID, **kwargs)


def expected_move(pos, action, rows, cols):
    """SPEC section 1 / eq. 34: a move into the border leaves the helicopter where it is."""
    if action not in MOVES:
        return pos
    y, x = pos[0] + MOVES[action][0], pos[1] + MOVES[action][1]
    return (y, x) if 0 <= y < rows and 0 <= x < cols else pos


def assert_same(a, b, path="") -> None:
    """Deep equality of observations / infos (dicts, arrays, tuples, scalars)."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and set(a) == set(b), (path, sorted(a), sorted(b))
        for k in a:
            assert_same(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray) and a.dtype == b.dtype, path
        np.testing.assert_array_equal(a, b, err_msg=path)
    else:
        assert a == b and type(a) is type(b), (path, a, b)
