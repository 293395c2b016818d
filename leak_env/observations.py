"""The continuous representations compiled: the one implementation the envs and learners run.

Every continuous representation of thesis Section 6.1 (SPEC.md section 6) is a one-hot of the
helicopter's cell (or boundary partition) followed by per-cell values ``g`` (the leak belief for
``prob``, its binary entropy otherwise) read in egocentric order and averaged over suburbs, so it
is fixed by the few tables of `ObservationTables`. `features` evaluates them for a batch; the
vector env, the SB3 VecEnv and the evaluation path call it, and the single env's step and the
thesis learners' compiled loops inline its `features_rows` / `features_row`.
`leak_env.representations` builds the tables and keeps the readable NumPy definition of each
representation as the test oracle.

Every value is rounded to float32 (the observation spaces' dtype) before it is stored, so a
float64 ``out`` holds exactly the float32 observation: the learners' features, cast to float32,
are the env's observations.
"""

from __future__ import annotations

from typing import NamedTuple

import numba as nb
import numpy as np

from leak_env import libm
from leak_env.kernels import no_refcount


class ObservationTables(NamedTuple):
    """A continuous representation in table form (see `features`)."""

    cols: int
    onehot: np.ndarray  # (cells,) uint32 index of the one-hot position feature of each cell
    n_onehot: int
    gather: np.ndarray  # (cells, G) uint32 cells read in order per helicopter cell; cells = outside
    sub_start: np.ndarray  # (cells, S + 1) int64: suburb s of cell h is entries sub_start[h, s:s+2]
    sub_cell: np.ndarray  # (entries,) uint32 the suburb's cells, in increasing order
    sub_weight: np.ndarray  # (entries,) float64 their averaging weights
    use_entropy: bool
    size: int
    time_horizon: int = 0  # > 0: the last entry is log2(1 + t) / log2(1 + time_horizon) (`WithTime`)


def sparse_suburbs(weights: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(cells, S, cells) averaging weights -> (sub_start, sub_cell, sub_weight) of the non-zeros.

    Row-major order keeps every suburb's cells increasing, so `features` adds the same terms in
    the same order as a dense sum in cell order; the zeros it skips add exactly +0.0 to a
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


def observation_tables(
    cols: int, onehot: np.ndarray, n_onehot: int, gather: np.ndarray, suburbs: np.ndarray | None,
    use_entropy: bool, size: int,
) -> ObservationTables:
    """`ObservationTables` from dense parts; ``suburbs`` (cells, S, cells) averaging weights or None."""
    cells = onehot.shape[0]
    dense = np.zeros((cells, 0, cells)) if suburbs is None else suburbs
    return ObservationTables(
        cols, onehot.astype(np.uint32), n_onehot, gather.astype(np.uint32), *sparse_suburbs(dense),
        use_entropy, size,
    )


@nb.njit(cache=True, inline="always")
def entropy(p: float) -> float:
    """Binary entropy in bits (eq. 55), ``H(0) = H(1) = 0``: the oracle's expression, glibc's log2."""
    if p <= 0.0 or p >= 1.0:
        return 0.0
    return -(p * libm.log2(p) + (1.0 - p) * libm.log2(1.0 - p))


VECTOR_ENTROPY_CELLS = 16
"""Grids of this many cells or more compute the entropies in a loop the compiler vectorises
(`leak_env.libm.log2_regular`); smaller grids were no faster with it (docs/)."""


# Called, not inlined (once per row): its `libm.log2` paths are compiled once, not again in
# every caller (cold compile time, docs/performance.md).
@no_refcount
def entropies(belief: np.ndarray, g: np.ndarray) -> None:
    """``g[c] = entropy(belief[c])`` for every cell, bit for bit."""
    cells = belief.shape[0]
    if cells >= VECTOR_ENTROPY_CELLS:
        irregular = False
        for c in range(cells):
            p = belief[c]
            g[c] = -(p * libm.log2_regular(p) + (1.0 - p) * libm.log2_regular(1.0 - p))
            irregular |= libm.log2_irregular(p) | libm.log2_irregular(1.0 - p)
        if not irregular:  # every p in (0, 1), p and 1 - p normal numbers: as entropy
            return
    for c in range(cells):
        g[c] = entropy(belief[c])


@nb.njit(cache=True)
def time_feature(t: int, horizon: int) -> float:
    """``log2(1 + t) / log2(1 + horizon)``, `WithTime`'s feature.

    Called, not inlined: it runs once per row, and every inlined `leak_env.libm.log2` is typed
    and compiled again in each caller (compile time, docs/performance.md).
    """
    return libm.log2(1.0 + t) / libm.log2(1.0 + horizon)


@nb.njit(cache=True, inline="always")
def features_row(
    belief: np.ndarray, pos: np.ndarray, t: int, feats: tuple, g: np.ndarray, out: np.ndarray,
) -> None:
    """`features` of one env: (cells,) belief, (2,) position, ``t`` actions taken -> (F,) ``out``.

    ``g`` (cells+1,) is scratch with g[cells] = 0.
    """
    cells = belief.shape[0]
    gather, n_onehot, start = feats.gather, feats.n_onehot, feats.sub_start
    n_gather, n_sub = gather.shape[1], start.shape[1] - 1
    h = pos[0] * feats.cols + pos[1]
    if feats.use_entropy:
        entropies(belief, g)
    else:
        for c in range(cells):
            g[c] = belief[c]
    out[:] = 0.0
    out[feats.onehot[h]] = 1.0
    for k in range(n_gather):
        out[n_onehot + k] = np.float32(g[gather[h, k]])
    for s in range(n_sub):
        acc = 0.0
        for k in range(start[h, s], start[h, s + 1]):
            acc += feats.sub_weight[k] * g[feats.sub_cell[k]]
        out[n_onehot + n_gather + s] = np.float32(acc)
    if feats.time_horizon > 0:
        out[feats.size - 1] = np.float32(time_feature(t, feats.time_horizon))


@nb.njit(cache=True, inline="always")
def features_rows(
    belief: np.ndarray, pos: np.ndarray, t: np.ndarray, feats: tuple, g: np.ndarray, out: np.ndarray,
) -> None:
    """`features_row` of every row of a batch."""
    for i in range(belief.shape[0]):
        features_row(belief[i], pos[i], t[i], feats, g, out[i])


@nb.njit(cache=True)
def features(belief: np.ndarray, pos: np.ndarray, t: np.ndarray, feats: tuple, out: np.ndarray) -> None:
    """A continuous representation from its tables ``feats`` (an `ObservationTables`), into ``out``.

    Feature vector of an env with the helicopter in flat cell ``h``: a one-hot of ``onehot[h]``
    (``n_onehot`` wide), then the per-cell values ``g`` (entropy or belief) of the cells
    ``gather[h]`` (index ``cells`` reads 0), then the suburbs' averages of ``g``, and with a
    ``time_horizon`` T last ``log2(1 + t) / log2(1 + T)`` of the env's actions taken ``t`` (batch,); every value
    rounded to float32. ``out`` is (batch, size), float64 (the learners) or float32 (the envs).
    """
    features_rows(belief, pos, t, feats, np.zeros(belief.shape[1] + 1), out)


def pack(tables: ObservationTables) -> tuple[np.ndarray, np.ndarray]:
    """``tables`` as one int64 and one float64 array, for the envs' calls from Python.

    Numba's dispatcher types every argument of every call, about as long per array as
    computing a 5x5 observation: a named tuple of six arrays cost more than the
    observations themselves. `unpack` rebuilds the tables inside compiled code.
    """
    cells, n_gather = tables.gather.shape
    head = [tables.cols, tables.n_onehot, int(tables.use_entropy), tables.size, cells, n_gather,
            tables.sub_start.shape[1] - 1, tables.sub_cell.shape[0], tables.time_horizon]
    ints = np.concatenate([
        np.array(head, np.int64), tables.onehot, tables.gather.ravel(), tables.sub_start.ravel(), tables.sub_cell,
    ]).astype(np.int64)
    return ints, tables.sub_weight.copy()


@nb.njit(cache=True, inline="always")
def unpack(ints: np.ndarray, weights: np.ndarray) -> ObservationTables:
    """The `ObservationTables` of `pack`'s arrays (views of them)."""
    cols, n_onehot, use_entropy, size, cells, n_gather, n_sub, entries, time_horizon = ints[:9]
    a = 9
    onehot = ints[a : a + cells]
    a += cells
    gather = ints[a : a + cells * n_gather].reshape((cells, n_gather))
    a += cells * n_gather
    sub_start = ints[a : a + cells * (n_sub + 1)].reshape((cells, n_sub + 1))
    a += cells * (n_sub + 1)
    sub_cell = ints[a : a + entries]
    return ObservationTables(cols, onehot, n_onehot, gather, sub_start, sub_cell, weights, use_entropy != 0, size,
                             time_horizon)


@nb.njit(cache=True)
def features_packed(
    belief: np.ndarray, pos: np.ndarray, ints: np.ndarray, weights: np.ndarray, out: np.ndarray,
) -> None:
    """`features` with the tables as `pack` gives them, for representations without ``+t`` (t = 0)."""
    features_rows(belief, pos, np.zeros(belief.shape[0], np.int64), unpack(ints, weights),
                  np.zeros(belief.shape[1] + 1), out)


@nb.njit(cache=True)
def features_packed_t(
    belief: np.ndarray, pos: np.ndarray, t: np.ndarray, ints: np.ndarray, weights: np.ndarray, out: np.ndarray,
) -> None:
    """`features_packed` of a ``+t`` representation, with the envs' actions taken ``t`` (batch,).

    Two entry points rather than one with ``t``: numba types every array argument of every call
    from Python, and the envs' observations without ``+t`` would pay for one they do not read.
    """
    features_rows(belief, pos, t, unpack(ints, weights), np.zeros(belief.shape[1] + 1), out)


@nb.njit(cache=True)
def features_where(
    belief: np.ndarray, pos: np.ndarray, t: np.ndarray, ints: np.ndarray, weights: np.ndarray, mask: np.ndarray,
    out: np.ndarray,
) -> None:
    """`features_packed_t` of the rows where ``mask`` (batch,) bool is set; the other rows of ``out`` are left."""
    feats = unpack(ints, weights)
    g = np.zeros(belief.shape[1] + 1)
    for i in range(belief.shape[0]):
        if mask[i]:
            features_row(belief[i], pos[i], t[i], feats, g, out[i])
