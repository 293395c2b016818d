"""The continuous representations in table form, for the learners' compiled loops.

The tables and the compiled code are `leak_env.observations`: the one implementation of the
representations, which the envs' observations also come from (cast to float32, exactly these
values). This module names them in the learners' vocabulary: a representation's
`FeatureTables` are its ``tables``; `compute` evaluates them in float64, as the linear
learner's weights need.
"""

from __future__ import annotations

import numpy as np

from leak_env.observations import ObservationTables as FeatureTables
from leak_env.observations import features, sparse_suburbs
from leak_env.representations import Representation

__all__ = ["FeatureTables", "compute", "feature_tables", "features", "sparse_suburbs"]


def feature_tables(rep: Representation, rows: int, cols: int) -> FeatureTables | None:
    """The tables of ``rep`` (built for its ``rows`` x ``cols`` grid), or None where it has none (bins)."""
    tables = rep.tables
    if tables is not None and (tables.onehot.shape[0] != rows * cols or tables.cols != cols):
        raise ValueError(f"representation {rep.name!r} was built for another grid than {rows}x{cols}")
    return tables


def compute(tables: FeatureTables, belief: np.ndarray, pos: np.ndarray, t: np.ndarray | None = None) -> np.ndarray:
    """(batch, size) float64 features of (batch, cells) beliefs and (batch, 2) positions.

    ``t`` (batch,) are the actions taken, read (and needed) only by the ``+t`` representations.
    """
    if t is None and tables.time_horizon:
        raise ValueError("t (the actions taken this episode, one per env) is needed by a '+t' representation")
    out = np.empty((belief.shape[0], tables.size))
    steps = np.zeros(belief.shape[0], np.int64) if t is None else np.ascontiguousarray(t, dtype=np.int64)
    features(
        np.ascontiguousarray(belief, dtype=np.float64), np.ascontiguousarray(pos, dtype=np.int64), steps,
        tables, out,
    )
    return out
