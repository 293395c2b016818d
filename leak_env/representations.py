"""Belief-state representations of thesis Section 6.1 (SPEC.md section 6), chosen by name.

Each representation is a small observation function: ``rep.observe(state)`` maps a batch state
to a batch of observations. Names: ``prob``, ``entropy``, ``ego_full``, ``ego_<v>`` (v >= 0) and
``bins_<k>`` (k >= 2), and ``belief_state`` (not the thesis's: the model-based state reference
policies read); beyond the thesis, a continuous name followed by ``+t`` (e.g. ``ego_0+t``)
appends the evidence feature ``log2(1 + t) / log2(1 + max_steps)`` of the actions taken (`WithTime`),
and ``+argmax`` (e.g. ``ego_2+argmax``) the stopping evidence at the belief's argmax cell (`WithArgmax`).

The continuous ones are computed by compiled code from their tables (`tables`, evaluated by
`leak_env.observations.features`, the same code the thesis learners inline). ``rep(belief,
pos, t)`` is the readable NumPy definition, kept as the test oracle: the compiled observations
equal it to within one float32 ulp (tests/leak_env/test_observations.py says why not always exactly).
"""

from __future__ import annotations

import re

import numpy as np
from gymnasium import spaces

from leak_env.core import BatchState, check_grid, distance_matrix, nearest_argmax
from leak_env.observations import (
    ObservationTables,
    features_packed,
    features_packed_t,
    features_where,
    observation_tables,
    pack,
)

SUBURBS = ("N", "NE", "E", "SE", "S", "SW", "W", "NW")


def binary_entropy(prob: np.ndarray) -> np.ndarray:
    """Binary entropy in bits (eq. 55) with ``H(0) = H(1) = 0``."""
    prob = np.asarray(prob, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        h = -(prob * np.log2(prob) + (1.0 - prob) * np.log2(1.0 - prob))
    return np.where((prob <= 0.0) | (prob >= 1.0), 0.0, h)


def egocentric_order(radius: int, square: bool = False) -> np.ndarray:
    """Offsets ``(dy, dx)`` of the egocentric view in thesis order (Fig. 14): int64 (k, 2).

    By Manhattan distance from the helicopter, then clockwise from north. ``square=False``
    gives the rhombus ``|dy|+|dx| <= radius``; ``square=True`` the square ``|dy|, |dx| <= radius``.
    """
    span = np.arange(-radius, radius + 1)
    dy, dx = (a.ravel() for a in np.meshgrid(span, span, indexing="ij"))
    if not square:
        keep = np.abs(dy) + np.abs(dx) <= radius
        dy, dx = dy[keep], dx[keep]
    angle = np.mod(np.arctan2(dx, -dy), 2 * np.pi)
    order = np.lexsort((angle, np.abs(dy) + np.abs(dx)))
    return np.stack([dy[order], dx[order]], axis=1)


def _gather_table(offsets: np.ndarray, rows: int, cols: int) -> np.ndarray:
    """For every helicopter cell, the flat cell of each offset, or ``cells`` when outside."""
    cells = rows * cols
    hy, hx = np.divmod(np.arange(cells), cols)
    y = hy[:, None] + offsets[None, :, 0]
    x = hx[:, None] + offsets[None, :, 1]
    inside = (y >= 0) & (y < rows) & (x >= 0) & (x < cols)
    return np.where(inside, y * cols + x, cells)


def boundary_partition(rows: int, cols: int) -> np.ndarray:
    """Fig. 16's partition of every flat cell, 0..8 = 3 * row class + column class.

    Class 0 is the first row (column), 2 the last, 1 any other; on a one-row grid the
    single row counts as the first.
    """
    def cls(i: np.ndarray, size: int) -> np.ndarray:
        return np.where(i == 0, 0, np.where(i == size - 1, 2, 1))

    y, x = np.divmod(np.arange(rows * cols), cols)
    return 3 * cls(y, rows) + cls(x, cols)


def _suburb_weights(v: int, rows: int, cols: int) -> np.ndarray:
    """(cells, 8, cells) weights: row ``k`` of helicopter cell ``h`` averages suburb ``k``."""
    cells = rows * cols
    hy, hx = np.divmod(np.arange(cells), cols)
    dy = hy[None, :] - hy[:, None]  # [helicopter, cell]
    dx = hx[None, :] - hx[:, None]
    north, south, centre_y = dy < -v, dy > v, np.abs(dy) <= v
    west, east, centre_x = dx < -v, dx > v, np.abs(dx) <= v
    masks = [
        north & centre_x, north & east, centre_y & east, south & east,
        south & centre_x, south & west, centre_y & west, north & west,
    ]
    member = np.stack(masks, axis=1).astype(np.float64)
    count = member.sum(axis=2, keepdims=True)
    return np.divide(member, count, out=np.zeros_like(member), where=count > 0)


def _steps(t: np.ndarray | None, batch: int, horizon: int) -> np.ndarray:
    """``t`` as a (batch,) int64 array; zeros where the representation does not read it (horizon 0)."""
    if t is None:
        if horizon:
            raise ValueError("t (the actions taken this episode, one per env) is needed by a '+t' representation")
        return np.zeros(batch, np.int64)
    t = np.asarray(t)
    if t.shape != (batch,) or not np.issubdtype(t.dtype, np.integer) or (t < 0).any():
        raise ValueError(f"t must be ({batch},) non-negative integers (actions taken); "
                         f"got shape {t.shape}, dtype {t.dtype}")
    return np.ascontiguousarray(t, dtype=np.int64)


class Representation:
    """Base of the observation functions: a name, a Gymnasium space, ``observe`` and ``__call__``."""

    name: str
    size: int
    space: spaces.Space
    tables: ObservationTables | None = None
    """The compiled form (`leak_env.observations`) of a continuous representation; None otherwise."""

    def __call__(self, belief: np.ndarray, pos: np.ndarray, t: np.ndarray | None = None) -> np.ndarray:
        """Map (batch, cells) beliefs and (batch, 2) positions to (batch, size) observations (NumPy).

        ``t`` (batch,) actions taken this episode: read by the ``+t`` representations only.
        """
        raise NotImplementedError

    def observe(self, state: BatchState) -> np.ndarray:
        """The observations of a batch state; what the vector envs and evaluation loops call.

        The single env computes a compiled representation's observation with its step instead
        (the same `features_row`, `leak_env.env._step_one`).
        """
        if self.tables is None:
            return self(state.belief, state.pos, state.t)
        return self._compiled(state.belief, state.pos, state.t)  # the state's own arrays: no checks

    def observe_where(self, state: BatchState, mask: np.ndarray, out: np.ndarray) -> None:
        """Overwrite the rows of ``out`` where ``mask`` (batch,) is set with those envs' observations."""
        if self.tables is None:
            out[mask] = self.observe(state.take(mask))
        else:
            features_where(state.belief, state.pos, state.t, *self.packed(), mask, out)

    def compute(self, belief: np.ndarray, pos: np.ndarray, t: np.ndarray | None = None) -> np.ndarray:
        """(batch, size) observations of (batch, cells) beliefs and (batch, 2) positions.

        ``t`` (batch,) are the actions taken, needed by the ``+t`` representations only.
        Compiled where the representation has `tables` (float32), else ``__call__``.
        """
        if self.tables is None:
            return self(belief, pos, t)
        return self._compiled(belief, pos, _steps(t, belief.shape[0], self.tables.time_horizon))

    def _compiled(self, belief: np.ndarray, pos: np.ndarray, t: np.ndarray) -> np.ndarray:
        # The tables' features; only the '+t' ones pass t (`features_packed_t` says why).
        out = np.empty((belief.shape[0], self.size), np.float32)
        if self.tables.time_horizon:
            features_packed_t(belief, pos, t, *self.packed(), out)
        else:
            features_packed(belief, pos, *self.packed(), out)
        return out

    def packed(self) -> tuple[np.ndarray, np.ndarray]:
        """`tables` as `leak_env.observations.pack` gives them (two arrays: cheaper calls), packed once."""
        if getattr(self, "_pack", None) is None or self._pack[0] is not self.tables:
            self._pack = (self.tables, pack(self.tables))
        return self._pack[1]


class _Continuous(Representation):
    def __init__(self, name: str, size: int) -> None:
        self.name, self.size = name, size
        self.space = spaces.Box(0.0, 1.0, shape=(size,), dtype=np.float32)


class Prob(_Continuous):
    """Eq. 54: one-hot position (cells) followed by the leak belief (cells)."""

    def __init__(self, rows: int, cols: int) -> None:
        super().__init__("prob", 2 * rows * cols)
        self.cols = cols
        every = np.arange(rows * cols)
        self.tables = observation_tables(
            cols, every, rows * cols, np.tile(every, (rows * cols, 1)), None, False, self.size,
        )

    def features(self, belief: np.ndarray) -> np.ndarray:
        """The per-cell part of the observation: the belief itself."""
        return belief

    def __call__(self, belief: np.ndarray, pos: np.ndarray, t: np.ndarray | None = None) -> np.ndarray:
        """See `Representation.__call__`."""
        batch, cells = belief.shape
        out = np.zeros((batch, 2 * cells), np.float32)
        out[np.arange(batch), pos[:, 0] * self.cols + pos[:, 1]] = 1.0
        out[:, cells:] = self.features(belief)
        return out


class Entropy(Prob):
    """Eq. 56: one-hot position (cells) followed by the entropy of every cell's belief."""

    def __init__(self, rows: int, cols: int) -> None:
        super().__init__(rows, cols)
        self.name = "entropy"
        self.tables = self.tables._replace(use_entropy=True)

    def features(self, belief: np.ndarray) -> np.ndarray:
        """The per-cell part of the observation: the entropy of every cell's belief."""
        return binary_entropy(belief)


class EgoFull(_Continuous):
    """Eq. 57: one-hot position, then the entropies of the egocentric rhombus.

    The rhombus has radius ``(rows-1)+(cols-1)``, in egocentric order; cells outside the grid
    read 0.
    """

    def __init__(self, rows: int, cols: int) -> None:
        offsets = egocentric_order(rows + cols - 2)
        super().__init__("ego_full", rows * cols + len(offsets))
        self.cols = cols
        self.gather = _gather_table(offsets, rows, cols)
        self.tables = observation_tables(
            cols, np.arange(rows * cols), rows * cols, self.gather, None, True, self.size,
        )

    def __call__(self, belief: np.ndarray, pos: np.ndarray, t: np.ndarray | None = None) -> np.ndarray:
        """See `Representation.__call__`."""
        batch, cells = belief.shape
        flat = pos[:, 0] * self.cols + pos[:, 1]
        padded = np.zeros((batch, cells + 1))
        padded[:, :cells] = binary_entropy(belief)
        out = np.zeros((batch, self.size), np.float32)
        out[np.arange(batch), flat] = 1.0
        out[:, cells:] = np.take_along_axis(padded, self.gather[flat], axis=1)
        return out


class Ego(_Continuous):
    """Eq. 58 with reduced view ``v``: boundary partition, centre cells, suburbs.

    9 boundary partitions (one-hot), the ``(2v+1)**2`` centre cells in egocentric order (0
    outside the grid), then the mean entropy of the in-grid cells of each suburb N, NE, E,
    SE, S, SW, W, NW (0 where a suburb has none).
    """

    def __init__(self, rows: int, cols: int, v: int) -> None:
        offsets = egocentric_order(v, square=True)
        super().__init__(f"ego_{v}", 9 + len(offsets) + 8)
        self.v, self.cols = v, cols
        self.partition = boundary_partition(rows, cols)
        self.gather = _gather_table(offsets, rows, cols)
        self.suburbs = _suburb_weights(v, rows, cols)
        self.tables = observation_tables(cols, self.partition, 9, self.gather, self.suburbs, True, self.size)

    def __call__(self, belief: np.ndarray, pos: np.ndarray, t: np.ndarray | None = None) -> np.ndarray:
        """See `Representation.__call__`."""
        batch, cells = belief.shape
        flat = pos[:, 0] * self.cols + pos[:, 1]
        entropy = binary_entropy(belief)
        padded = np.zeros((batch, cells + 1))
        padded[:, :cells] = entropy
        centre = self.gather.shape[1]
        out = np.zeros((batch, self.size), np.float32)
        out[np.arange(batch), self.partition[flat]] = 1.0
        out[:, 9 : 9 + centre] = np.take_along_axis(padded, self.gather[flat], axis=1)
        out[:, 9 + centre :] = np.einsum("bkn,bn->bk", self.suburbs[flat], entropy)
        return out


class Bins(Representation):
    """Eq. 52: position ``(y, x)``, then the bin index of every cell's belief.

    The bin index is ``min(floor(P * k), k - 1)`` (eq. 50); the space is a MultiDiscrete a
    tabular learner can key on.
    """

    def __init__(self, rows: int, cols: int, k: int) -> None:
        self.name, self.k, self.size = f"bins_{k}", k, 2 + rows * cols
        self.space = spaces.MultiDiscrete([rows, cols] + [k] * (rows * cols))

    def __call__(self, belief: np.ndarray, pos: np.ndarray, t: np.ndarray | None = None) -> np.ndarray:
        """See `Representation.__call__`."""
        bins = np.minimum(np.floor(belief * self.k), self.k - 1).astype(np.int64)
        return np.concatenate([pos.astype(np.int64), bins], axis=1)


class BeliefState(Representation):
    """Not the thesis's: everything a model-based policy needs, for reference policies.

    One-hot position (cells), the leak belief (cells), the log-odds of every cell's soft
    evidence ``logit z`` (cells), then the cumulative MEMS true and false readings per cell
    (cells each): enough to predict the next MEMS reading and the belief after it.
    """

    def __init__(self, rows: int, cols: int) -> None:
        self.name, self.size, self.cols = "belief_state", 5 * rows * cols, cols
        self.space = spaces.Box(-np.inf, np.inf, shape=(self.size,), dtype=np.float32)

    def __call__(self, belief: np.ndarray, pos: np.ndarray, t: np.ndarray | None = None) -> np.ndarray:
        """Needs the whole state: use `observe`."""
        raise TypeError("belief_state needs the soft evidence and MEMS counts: call observe(state)")

    def observe(self, state: BatchState) -> np.ndarray:
        """See `Representation.observe`."""
        batch, cells = state.belief.shape
        out = np.zeros((batch, self.size), np.float32)
        out[np.arange(batch), state.pos[:, 0] * self.cols + state.pos[:, 1]] = 1.0
        out[:, cells : 2 * cells] = state.belief
        out[:, 2 * cells : 3 * cells] = state.llr.sum(axis=1)
        out[:, 3 * cells : 4 * cells] = state.counts[:, 2, 0]
        out[:, 4 * cells :] = state.counts[:, 2, 1]
        return out


class WithTime(_Continuous):
    """Beyond the thesis: a continuous representation followed by an evidence feature.

    The feature is ``log2(1 + t) / log2(1 + max_steps)``; ``t`` is the number of actions taken
    this episode (0 after a reset, ``max_steps`` at the abort), so the feature grows from 0 to 1
    with the evidence gathered, fast at first, like the information a sense adds. A linear
    Q-function can then learn that staying costs more the longer an episode has gone on, which
    the belief alone does not say once it stops improving (SPEC.md section 9). It is scaled to
    [0, 1] like the other features: unscaled, ``log2(1 + t)`` reaches 10 at 1,000 steps and the
    thesis's TD step (alpha 0.01) diverged on 3x3 at gamma 1.
    Name: the base's name and ``+t``, e.g. ``ego_0+t``.
    """

    def __init__(self, base: _Continuous, max_steps: int) -> None:
        super().__init__(f"{base.name}+t", base.size + 1)
        self.base, self.max_steps = base, max_steps
        self.tables = base.tables._replace(size=self.size, time_horizon=max_steps)

    def __call__(self, belief: np.ndarray, pos: np.ndarray, t: np.ndarray | None = None) -> np.ndarray:
        """See `Representation.__call__`; ``t`` is required."""
        t = _steps(t, belief.shape[0], self.max_steps)
        feature = np.log2(1.0 + t) / np.log2(1.0 + self.max_steps)
        return np.concatenate([self.base(belief, pos), feature[:, None].astype(np.float32)], axis=1)


class WithArgmax(Representation):
    """Beyond the thesis: a continuous representation followed by the stopping evidence at the argmax.

    Five features after the base's: the largest leak belief; the offset ``(dy, dx)`` from the
    helicopter to the belief's argmax cell (ties broken by distance, `leak_env.core.nearest_argmax`),
    divided by ``rows - 1`` and ``cols - 1`` (0 on a one-cell axis); and that cell's cumulative
    true and false MEMS readings, each as ``log2(1 + n) / log2(1 + max_steps)`` (the ``+t``
    feature's scale; at most one MEMS reading a step). That is everything seek-and-sense reads
    (`baselines.reference.SeekAndSense`: fly to the argmax, sense, report once the largest belief
    or the argmax cell's MEMS readings are high enough), in a fixed place of the vector: the
    entropy features show the belief's spread but not whether the argmax cell was sensed, and
    ``belief_state`` has the counts at a cell that moves. NumPy (not compiled): for the SB3
    learners, not the thesis learners. Name: the base's name and ``+argmax``, e.g. ``ego_2+argmax``.
    """

    def __init__(self, base: Representation, rows: int, cols: int, max_steps: int) -> None:
        self.name, self.size = f"{base.name}+argmax", base.size + 5
        self.base, self.rows, self.cols, self.max_steps = base, rows, cols, max_steps
        self.dist = distance_matrix(rows, cols)
        self.space = spaces.Box(-1.0, 1.0, shape=(self.size,), dtype=np.float32)

    def __call__(self, belief: np.ndarray, pos: np.ndarray, t: np.ndarray | None = None) -> np.ndarray:
        """Needs the MEMS counts: use `observe`."""
        raise TypeError(f"{self.name} needs the MEMS counts: call observe(state)")

    def observe(self, state: BatchState) -> np.ndarray:
        """See `Representation.observe`."""
        batch = state.belief.shape[0]
        here = state.pos[:, 0] * self.cols + state.pos[:, 1]
        target = nearest_argmax(state.belief, here, self.dist)
        envs = np.arange(batch)
        scale = np.log2(1.0 + self.max_steps)
        out = np.empty((batch, self.size), np.float32)
        out[:, : self.base.size] = self.base.observe(state)
        out[:, -5] = state.belief[envs, target]
        out[:, -4] = (target // self.cols - state.pos[:, 0]) / max(self.rows - 1, 1)
        out[:, -3] = (target % self.cols - state.pos[:, 1]) / max(self.cols - 1, 1)
        out[:, -2] = np.log2(1.0 + state.counts[envs, 2, 0, target]) / scale
        out[:, -1] = np.log2(1.0 + state.counts[envs, 2, 1, target]) / scale
        return out


_PATTERN = re.compile(r"^(prob|entropy|ego_full|belief_state|ego_(\d+)|bins_(\d+))(\+t|\+argmax)?$")
REPRESENTATION_NAMES = ("prob, entropy, ego_full, ego_<v> (v >= 0), bins_<k> (k >= 2), belief_state; "
                        "a continuous one followed by '+t' appends log2(1 + t) / log2(1 + max_steps), e.g. ego_0+t, "
                        "or by '+argmax' the argmax cell's stopping evidence, e.g. ego_2+argmax")


def make_representation(name: str, rows: int, cols: int, max_steps: int | None = None) -> Representation:
    """Build the representation called ``name`` for a ``rows`` x ``cols`` grid.

    ``max_steps`` (the episodes' abort budget) is read by the ``+t`` representations only, which need it.
    """
    check_grid(rows, cols)
    match = _PATTERN.match(name) if isinstance(name, str) else None
    if match is None:
        raise ValueError(f"representation {name!r} is unknown; choose one of {REPRESENTATION_NAMES}")
    suffix = match.group(4)
    if suffix:
        base = make_representation(name[: -len(suffix)], rows, cols)
        if not isinstance(base, _Continuous):
            raise ValueError(f"representation {name!r}: {suffix!r} follows a continuous representation "
                             f"(prob, entropy, ego_full, ego_<v>); got {base.name!r}")
        if isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps < 1:
            counted = "log2(1 + t)" if suffix == "+t" else "log2(1 + MEMS readings)"
            raise ValueError(f"representation {name!r} needs max_steps, an integer >= 1 (it scales "
                             f"{counted} by log2(1 + max_steps)); got {max_steps!r}")
        return WithTime(base, max_steps) if suffix == "+t" else WithArgmax(base, rows, cols, max_steps)
    if name == "prob":
        return Prob(rows, cols)
    if name == "entropy":
        return Entropy(rows, cols)
    if name == "ego_full":
        return EgoFull(rows, cols)
    if name == "belief_state":
        return BeliefState(rows, cols)
    if match.group(2) is not None:
        return Ego(rows, cols, int(match.group(2)))
    k = int(match.group(3))
    if k < 2:
        raise ValueError(f"representation {name!r}: bins_<k> needs k >= 2; got k={k}")
    return Bins(rows, cols, k)


def representation_size(name: str, rows: int, cols: int) -> int:
    """Length of the observation vector of ``name`` on a grid, without building an env.

    ``prob``/``entropy``: ``2N``; ``ego_full``: ``N + ((4n-3)**2 - 1)/2 + 1`` on an n x n grid;
    ``ego_v``: ``9 + (2v+1)**2 + 8``; ``bins_k``: ``2 + N`` (position, then one bin per cell); a ``+t`` name adds 1,
    a ``+argmax`` name 5.
    """
    return make_representation(name, rows, cols, max_steps=1).size  # the size does not depend on max_steps


def table_entries_bound(rows: int, cols: int, k: int) -> int:
    """The thesis's upper bound ``N * k**N * 6`` on a tabular Q's entries (Tables 5, 6)."""
    check_grid(rows, cols)
    if isinstance(k, bool) or not isinstance(k, int) or k < 2:
        raise ValueError(f"k must be an integer >= 2; got {k!r}")
    cells = rows * cols
    return cells * k**cells * 6
