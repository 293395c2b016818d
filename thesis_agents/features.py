"""The continuous representations as lookup tables, so the linear learner's loop can compile them.

Calling a `leak_env` representation costs about 25 us per time step in NumPy overheads, more
than the env step of ten 3x3 lanes. Every continuous representation of thesis Section 6.1 is a
one-hot of the helicopter's cell (or partition) followed by per-cell values ``g`` (the belief
for ``prob``, its entropy otherwise) gathered in egocentric order and averaged over suburbs,
so it is fixed by three tables read off the representation object (the suburbs' averaging
weights stored sparse: a suburb holds a few of the cells). `compute` evaluates them;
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
    onehot: np.ndarray  # (cells,) uint32 index of the one-hot position feature of each cell
    n_onehot: int
    gather: np.ndarray  # (cells, G) uint32 cells read in order per helicopter cell; cells = outside
    sub_start: np.ndarray  # (cells, S + 1) int64: suburb s of cell h is entries sub_start[h, s:s+2]
    sub_cell: np.ndarray  # (entries,) uint32 the suburb's cells, in increasing order
    sub_weight: np.ndarray  # (entries,) float64 their averaging weights
    use_entropy: bool
    size: int


def _sparse_suburbs(weights: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(cells, S, cells) averaging weights -> (sub_start, sub_cell, sub_weight) of the non-zeros.

    Row-major order keeps every suburb's cells increasing, so `_kernels.features` adds the
    same terms in the same order as the dense sum; the zeros it skips add exactly +0.0 to a
    non-negative sum of finite values (entropies and beliefs).
    """
    cells, n_sub, _ = weights.shape
    h, s, c = np.nonzero(weights)
    counts = np.zeros(cells * n_sub, np.int64)
    np.add.at(counts, h * n_sub + s, 1)
    start = np.concatenate([[0], np.cumsum(counts)])
    sub_start = np.empty((cells, n_sub + 1), np.int64)
    sub_start[:, :n_sub] = start[:-1].reshape(cells, n_sub)
    sub_start[:, n_sub] = start[1:].reshape(cells, n_sub)[:, -1] if n_sub else 0
    return sub_start, c.astype(np.uint32), weights[h, s, c].astype(np.float64)


def feature_tables(rep: Representation, rows: int, cols: int) -> FeatureTables | None:
    """The tables of ``rep``, or None for a representation with no table form (bins)."""
    cells = rows * cols
    every = np.arange(cells, dtype=np.uint32)
    no_suburbs = _sparse_suburbs(np.zeros((cells, 0, cells)))
    if isinstance(rep, Ego):
        return FeatureTables(
            cols, rep.partition.astype(np.uint32), 9, rep.gather.astype(np.uint32),
            *_sparse_suburbs(rep.suburbs), True, rep.size,
        )
    if isinstance(rep, EgoFull):
        return FeatureTables(cols, every, cells, rep.gather.astype(np.uint32), *no_suburbs, True, rep.size)
    if isinstance(rep, Prob):  # Entropy is a Prob
        gather = np.tile(every, (cells, 1))
        return FeatureTables(cols, every, cells, gather, *no_suburbs, isinstance(rep, Entropy), rep.size)
    return None


def compute(tables: FeatureTables, belief: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """(batch, size) float64 features of (batch, cells) beliefs and (batch, 2) positions."""
    out = np.empty((belief.shape[0], tables.size))
    _kernels.features(
        np.ascontiguousarray(belief, dtype=np.float64), np.ascontiguousarray(pos, dtype=np.int64),
        tables, out,
    )
    return out
