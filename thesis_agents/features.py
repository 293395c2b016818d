"""The continuous representations as lookup tables, so the linear learner's loop can compile them.

Calling a `leak_env` representation costs about 25 us per time step in NumPy overheads, more
than the env step of ten 3x3 lanes. Every continuous representation of thesis Section 6.1 is a
one-hot of the helicopter's cell (or partition) followed by per-cell values ``g`` (the belief
for ``prob``, its entropy otherwise) gathered in egocentric order and averaged over suburbs,
so it is fixed by three tables read off the representation object. `compute` evaluates them;
tests check it against the representation itself, which stays the definition (and is what
test episodes and other agents see).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from leak_env.representations import Ego, EgoFull, Entropy, Prob, Representation
from thesis_agents import _kernels


class FeatureTables(NamedTuple):
    """A continuous representation in table form (see `_kernels.features`)."""

    cols: int
    onehot: np.ndarray  # (cells,) int64 index of the one-hot position feature of each cell
    n_onehot: int
    gather: np.ndarray  # (cells, G) int64 cells read in order per helicopter cell; cells = outside
    suburbs: np.ndarray  # (cells, S, cells) float64 averaging weights per helicopter cell
    use_entropy: bool
    size: int


def feature_tables(rep: Representation, rows: int, cols: int) -> FeatureTables | None:
    """The tables of ``rep``, or None for a representation with no table form (bins)."""
    cells = rows * cols
    every = np.arange(cells, dtype=np.int64)
    no_suburbs = np.zeros((cells, 0, cells))
    if isinstance(rep, Ego):
        return FeatureTables(
            cols, rep.partition.astype(np.int64), 9, rep.gather.astype(np.int64),
            np.ascontiguousarray(rep.suburbs, dtype=np.float64), True, rep.size,
        )
    if isinstance(rep, EgoFull):
        return FeatureTables(cols, every, cells, rep.gather.astype(np.int64), no_suburbs, True, rep.size)
    if isinstance(rep, Prob):  # Entropy is a Prob
        gather = np.tile(every, (cells, 1))
        return FeatureTables(cols, every, cells, gather, no_suburbs, isinstance(rep, Entropy), rep.size)
    return None


def compute(tables: FeatureTables, belief: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """(batch, size) float64 features of (batch, cells) beliefs and (batch, 2) positions."""
    out = np.empty((belief.shape[0], tables.size))
    _kernels.features(
        np.ascontiguousarray(belief, dtype=np.float64), np.ascontiguousarray(pos, dtype=np.int64),
        tables, out,
    )
    return out
