"""The batched model: tables derived from the parameters, the batch state, reset and step.

This is the one implementation of the model. `LeakDetectionEnv` is the batch of one,
`LeakDetectionVectorEnv` and `LeakDetectionVecEnv` are batches of many; all three are thin
shells over `reset` and `step` (the single env calls their serial kernels in one compiled call
with its observation and info, `leak_env.env._step_one`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import NamedTuple

import numba as nb
import numpy as np
from scipy.stats import binom

from leak_env import kernels
from leak_env.model import READINGS_PER_STEP, SENSORS, ModelParams, SensorModel, resolve_scenario

OUTCOMES = ("running", "correct", "wrong", "abort")
"""Names of the outcome codes stored in `BatchState.outcome`."""
LLR_TABLE_LIMIT = 20_000
"""Largest ``|k_true - k_false|`` tabulated; larger differences are computed on the fly."""
MAX_COUNT = 2**32
"""Most readings of one sensor in one cell `soft_evidence` takes: the log-ratio of ``k`` readings
cancels two sums of size ``k``, so z is off by about ``k * 1e-16`` (measured: 1e-7 at 2**34,
6e-6 at 2**40, 0.17 at 2**62, where 2/3 came out as 0.5). An episode holds at most 5 per step."""


TABLE_BYTES_PER_CELL_PAIR = 28
"""Peak bytes per (cell, cell) pair while `make_tables` builds ``dist`` and ``index``: the int64
distances, their int64 temporaries and the uint32 index (the rest of the model is linear in cells)."""


def _physical_memory() -> int:
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")


def check_grid(rows: int, cols: int) -> None:
    """Raise ValueError unless ``rows`` and ``cols`` are integers >= 1 whose tables fit in memory."""
    for name, value in (("rows", rows), ("cols", cols)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ValueError(f"{name} must be an integer >= 1; got {value!r}")
    # The (cells, cells) distance tables grow with the square of the grid: a 200x200 grid
    # would fail with a MemoryError seconds into building them, so say it first.
    need = TABLE_BYTES_PER_CELL_PAIR * (int(rows) * int(cols)) ** 2
    have = _physical_memory()
    if need > have:
        raise ValueError(
            f"rows x cols = {rows}x{cols} needs about {need / 2**30:,.1f} GiB for its (cells x cells) "
            f"distance tables; this machine has {have / 2**30:,.1f} GiB: choose a smaller grid"
        )


def distance_matrix(rows: int, cols: int) -> np.ndarray:
    """Manhattan distances between flat cells (eq. 41): int64 (cells, cells)."""
    y, x = np.divmod(np.arange(rows * cols), cols)
    return np.abs(y[:, None] - y[None, :]) + np.abs(x[:, None] - x[None, :])


def nearest_argmax(belief: np.ndarray, pos: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """The cell of largest belief, ties (uniform belief at reset) broken by distance to ``pos``.

    ``belief`` (n, cells), ``pos`` (n,) flat helicopter cells, ``dist`` `distance_matrix`; the
    (n,) flat cells. Among equally near tied cells the lowest index wins.
    """
    top = belief.max(axis=1, keepdims=True)
    far = np.where(belief >= top, dist[pos], np.iinfo(np.int64).max)
    return np.argmin(far, axis=1)


def sensor_params(model: SensorModel) -> np.ndarray:
    """The (3, 9) per-sensor numbers of a DPN sensor model for `kernels.sensor_llr`."""
    reading = model.reading_table()  # (3 sensors, 2 components) P(S=T | component)
    out = np.zeros((3, 9))
    out[:, 0] = np.log(reading[:, 0]) - np.log(reading[:, 1])
    out[:, 1] = np.log1p(-reading[:, 0]) - np.log1p(-reading[:, 1])
    # A symmetric CPT (P(S=T|j=0) = 1 - P(S=T|j=1), e.g. 0.7 / 0.3) gets exactly opposite
    # log-ratios, which `kernels.llr_table` needs: 1 - 0.7 is not 0.3 in float64.
    symmetric = np.abs(reading[:, 0] + reading[:, 1] - 1.0) < 1e-12
    out[symmetric, 1] = -out[symmetric, 0]
    if model.structure == "causal":
        w1, w0 = model.latent
    else:
        w1, w0 = 1.0, 0.0
        out[:, 8] = 1.0
    out[:, 2], out[:, 3] = w1, w0
    with np.errstate(divide="ignore"):
        out[:, 4:8] = np.log([w1, 1.0 - w1, w0, 1.0 - w0])
    return out


def contamination_tables(p: float, rho: float, n_dist: int) -> tuple[np.ndarray, ...]:
    """``q_d = p * rho**d`` (eq. 42) with ``log q_d`` and ``log(1 - q_d)``, d = 0..n_dist-1."""
    q = p * rho ** np.arange(n_dist, dtype=np.float64)
    with np.errstate(divide="ignore"):
        return q, np.log(q), np.log1p(-q)


class Tables(NamedTuple):
    """Every number the kernels need, derived once from `ModelParams` and the grid."""

    rows: int
    cols: int
    max_steps: int
    p: float
    rho: float
    reward_table: np.ndarray  # (4,) step, wrong, correct, abort
    nature_latent: np.ndarray  # (2,) P(X=T | Gas=T), P(X=T | Gas=F)
    nature_cdf: np.ndarray  # (3, 2, 6) CDF of true readings per step, by sensor and latent
    sensor_params: np.ndarray  # (3, 9) DPN model, see kernels.sensor_llr
    llr_lookup: np.ndarray  # (3, 2L+1) kernels.llr_table of sensor_params
    q: np.ndarray  # (distances,) p * rho**d
    log_q: np.ndarray  # (distances,)
    log_1mq: np.ndarray  # (distances,)
    dist: np.ndarray  # (cells, cells) int64 Manhattan distances
    index: np.ndarray  # (cells, cells) uint32 kernels.factor_index of dist
    latents_per_step: bool  # reading B (SPEC.md section 2): latents drawn afresh every step
    step_llr: np.ndarray  # (3, kernels.HIST_BINS) log-ratio of one step's k true readings (reading B)


def make_tables(params: ModelParams, rows: int, cols: int) -> Tables:
    """Derive the kernels' tables from the model parameters and the grid shape."""
    check_grid(rows, cols)
    reading = params.nature.reading_table()  # (3, 2)
    cdf = np.ones((3, 2, 6))
    for s, n in enumerate(READINGS_PER_STEP):
        cdf[s, :, : n + 1] = binom.cdf(np.arange(n + 1)[None, :], n, reading[s][:, None])
    cdf[:, :, 5] = 1.0
    n_dist = rows + cols - 1
    q, log_q, log_1mq = contamination_tables(params.p, params.rho, n_dist)
    dpn = sensor_params(params.dpn)
    rewards = np.array(
        [params.step_reward, params.wrong_report_reward, params.correct_report_reward,
         params.abort_reward]
    )
    dist = distance_matrix(rows, cols)
    return Tables(
        rows, cols, params.max_steps, params.p, params.rho, rewards, np.array(params.nature.latent), cdf,
        dpn, kernels.llr_table(dpn, min(5 * params.max_steps, LLR_TABLE_LIMIT)), q, log_q, log_1mq,
        dist, kernels.factor_index(dist, n_dist), params.latents == "step", step_llr_table(dpn),
    )


def step_llr_table(dpn: np.ndarray) -> np.ndarray:
    """``[s, k]``: the DPN's log-likelihood ratio of Gas for one step with ``k`` true readings of sensor ``s``.

    Under reading B a step's readings of a sensor share one latent, so the step contributes
    ``log sum_x P(x|T) P(S=T|x)^k P(S=F|x)^(n-k) - (the same for Gas=F)`` (`kernels.sensor_llr`
    with ``n - k`` false readings; for a direct model the plain i.i.d. ratio). Bins past
    ``n`` are 0.
    """
    out = np.zeros((3, kernels.HIST_BINS))
    for s, n in enumerate(READINGS_PER_STEP):
        for k in range(n + 1):
            out[s, k] = kernels.sensor_llr(float(k), float(n - k), dpn[s])
    return out


@dataclass
class BatchState:
    """Per-episode quantities of a batch of envs (flat cell index ``c = y * cols + x``)."""

    root_key: np.ndarray  # (batch,) uint64 key of each env's episode sequence
    episode: np.ndarray  # (batch,) int64 episodes started from root_key so far
    ep_key: np.ndarray  # (batch,) uint64 key of the current episode
    pos: np.ndarray  # (batch, 2) int64 helicopter (y, x)
    t: np.ndarray  # (batch,) int64 actions taken this episode
    leak: np.ndarray  # (batch,) int64 leak cell
    gas: np.ndarray  # (batch, cells) bool Gas_c of Mother Nature
    latent: np.ndarray  # (batch, 3, cells) bool X_{c,s}: the episode's (reading A) or the last step's (B)
    counts: np.ndarray  # (batch, 3, 2, cells) int64 true / false readings per sensor
    hist: np.ndarray  # (batch, 3, HIST_BINS, cells) int64 steps with k true readings (reading B only)
    llr: np.ndarray  # (batch, 3, cells) float64 log-likelihood ratio of Gas per sensor
    belief: np.ndarray  # (batch, cells) float64 P(L = c | readings)
    outcome: np.ndarray  # (batch,) int8 index into OUTCOMES
    declared: np.ndarray  # (batch,) int64 reported cell, -1 before a report

    @classmethod
    def empty(cls, batch: int, rows: int, cols: int) -> BatchState:
        """A state of ``batch`` envs, none started: call `reset` before `step`."""
        cells = rows * cols
        return cls(
            root_key=np.zeros(batch, np.uint64),
            episode=np.zeros(batch, np.int64),
            ep_key=np.zeros(batch, np.uint64),
            pos=np.zeros((batch, 2), np.int64),
            t=np.zeros(batch, np.int64),
            leak=np.zeros(batch, np.int64),
            gas=np.zeros((batch, cells), np.bool_),
            latent=np.zeros((batch, 3, cells), np.bool_),
            counts=np.zeros((batch, 3, 2, cells), np.int64),
            hist=np.zeros((batch, 3, kernels.HIST_BINS, cells), np.int64),
            llr=np.zeros((batch, 3, cells)),
            belief=np.full((batch, cells), 1.0 / cells),
            outcome=np.zeros(batch, np.int8),
            declared=np.full(batch, -1, np.int64),
        )

    def arrays(self) -> StateArrays:
        """The same arrays (not copies) as one named tuple: how compiled callers take the state."""
        return StateArrays(**vars(self))

    def take(self, index: np.ndarray) -> BatchState:
        """A copy of the envs selected by ``index`` (a bool mask or integer indices)."""
        return BatchState(**{k: v[index] for k, v in vars(self).items()})

    def put(self, index: np.ndarray, sub: BatchState) -> None:
        """Write ``sub`` back into the envs selected by ``index``, in place."""
        for key, value in vars(sub).items():
            getattr(self, key)[index] = value


StateArrays = NamedTuple("StateArrays", [(name, np.ndarray) for name in BatchState.__dataclass_fields__])
"""`BatchState`'s fields as a named tuple type (numba takes named tuples, not dataclasses)."""


def root_key(seed: int) -> np.uint64:
    """The root key of a seeded env: one 64-bit word from ``np.random.SeedSequence(seed)``."""
    return np.random.SeedSequence(seed).generate_state(1, dtype=np.uint64)[0]


# The kernels take `Tables` and `StateArrays`. Numba types a named tuple from Python through
# its slow generic path (about 20 us a call), a plain tuple as cheaply as loose arrays, so a
# small batch's plain tuples are rebuilt into the named tuples in compiled code. A big batch
# hands the named tuples to the parallel kernels directly (a cached compiled caller of a
# parallel kernel crashed when loaded from numba's cache).


@nb.njit(cache=True)
def _reset_small(mask: np.ndarray, state: tuple, tables: tuple) -> None:
    kernels.reset_serial(mask, StateArrays(*state), Tables(*tables))


@nb.njit(cache=True)
def _step_small(actions: np.ndarray, rewards: np.ndarray, state: tuple, tables: tuple) -> None:
    kernels.step_serial(actions, rewards, StateArrays(*state), Tables(*tables))  # makes its own queues


def reset(tables: Tables, state: BatchState, mask: np.ndarray) -> None:
    """Start the next episode of each env where ``mask`` (batch,) bool is set, in place."""
    if mask.shape[0] >= kernels.PARALLEL_MIN_BATCH:
        kernels.reset_parallel(mask, state.arrays(), tables)
    else:
        _reset_small(mask, tuple(vars(state).values()), tuple(tables))


def step(tables: Tables, state: BatchState, actions: np.ndarray) -> np.ndarray:
    """Apply one action per env, in place; return the (batch,) float64 rewards.

    An env is done after this call where ``state.outcome != 0`` (report or abort); its state
    is left as it ended until `reset`.
    """
    rewards = np.empty(actions.shape[0])
    if actions.shape[0] >= kernels.PARALLEL_MIN_BATCH:
        queues = _queues(actions.shape[0], tables.rows * tables.cols, tables.q.shape[0])
        kernels.step_queued_parallel(actions, rewards, state.arrays(), tables, queues)
    else:
        _step_small(actions, rewards, tuple(vars(state).values()), tuple(tables))
    return rewards


_QUEUES: dict[tuple[int, int], kernels.BeliefQueue] = {}


def _queues(batch: int, cells: int, n_dist: int) -> kernels.BeliefQueue:
    """The parallel kernel's `kernels.step_queues`, made once per grid in this process.

    Made per step, a big batch's queues (one per chunk of envs) doubled the benchmark's peak
    memory. Sharing them is safe: a step leaves every queue empty, and the kernels hold the
    GIL, so no two steps of this process use them at once.
    """
    key = (cells, n_dist)
    if key not in _QUEUES:
        _QUEUES[key] = kernels.step_queues(batch, cells, n_dist)
    return _QUEUES[key]


def belief_batch(
    lam: np.ndarray, q: np.ndarray, log_q: np.ndarray, log_1mq: np.ndarray, dist: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Leak beliefs (batch, cells) from soft-evidence log-odds (batch, cells), with an ok mask.

    ``q, log_q, log_1mq`` come from `contamination_tables`, ``dist`` from `distance_matrix`;
    ``ok[b]`` is False where the evidence is impossible under every leak location.
    """
    lam = np.ascontiguousarray(lam, dtype=np.float64)
    big = lam.shape[0] >= kernels.PARALLEL_MIN_BATCH
    kernel = kernels.leak_belief_parallel if big else kernels.leak_belief_serial
    return kernel(lam, q, log_q, log_1mq, kernels.factor_index(dist, q.shape[0]))


def nature_belief(nature: SensorModel, tables: Tables, state: BatchState, index: np.ndarray) -> np.ndarray:
    """(k, cells) ``P(L | every reading so far)`` under Mother Nature's own model, for envs ``index``.

    The posterior of the true generative model of the reading in use (SPEC.md section 7,
    "Scoring"), computed from the state's readings with ``nature``'s CPTs, not the DPN's: under
    reading A the episode's reading counts (one latent per sensor and cell), under reading B
    the per-step histograms (a latent per step). Under corr_corr it is the env's own belief.
    ``index``: a (batch,) bool mask or integer indices of the envs.
    """
    params = sensor_params(nature)
    if tables.latents_per_step:
        lam = np.einsum("sk,bskc->bc", step_llr_table(params), state.hist[index].astype(np.float64))
    else:
        lam = kernels.logit_soft_evidence(state.counts[index].astype(np.float64), params)
    belief, _ = belief_batch(lam, tables.q, tables.log_q, tables.log_1mq, tables.dist)
    return belief


def state_soft_evidence(state: BatchState) -> np.ndarray:
    """(batch, cells) soft evidence ``z`` of every cell of ``state``, a fresh float64 array.

    ``z = expit(sum of the three sensors' log-ratios)``, in one compiled pass (the env infos'
    ``soft_evidence``: NumPy's five array operations cost four times as much on a 5x5 grid).
    """
    return _z_of_llr(state.llr)


@nb.njit(cache=True)
def _expit_one(lam: float) -> float:
    # The one formula of the logistic function here; the tanh form cannot overflow at any log-ratio.
    return 0.5 * (1.0 + np.tanh(0.5 * lam))


@nb.njit(cache=True, inline="always")
def cell_soft_evidence(llr: np.ndarray, b: int, c: int) -> float:
    """``z`` of cell ``c`` of env ``b`` from a state's (batch, 3, cells) log-ratios: the one formula."""
    return _expit_one(llr[b, 0, c] + llr[b, 1, c] + llr[b, 2, c])


@nb.njit(cache=True)
def _z_of_llr(llr: np.ndarray) -> np.ndarray:
    batch, _, cells = llr.shape
    out = np.empty((batch, cells))
    for b in range(batch):
        for c in range(cells):
            out[b, c] = cell_soft_evidence(llr, b, c)
    return out


@nb.njit(cache=True)
def _expit_flat(lam: np.ndarray) -> np.ndarray:
    out = np.empty(lam.size)
    for i in range(lam.size):
        out[i] = _expit_one(lam[i])
    return out


def soft_evidence(counts: dict[str, np.ndarray], scenario: str | SensorModel = "corr_corr") -> np.ndarray:
    """The DPN soft evidence ``z = P(Gas | readings)`` of every cell (eq. 44, uniform prior).

    Args:
        counts: ``{"ion", "cond", "mems"} -> int array (2, rows, cols)``: [0] true readings,
            [1] false readings (the env's ``info["reading_counts"]``).
        scenario: the DPN's sensor model: a scenario name or a `SensorModel`.

    Returns:
        float64 (rows, cols).
    """
    model = resolve_scenario(scenario)
    arrays = _per_sensor("counts", counts)
    shape = arrays[0].shape
    if len(shape) != 3 or shape[0] != 2 or any(a.shape != shape for a in arrays):
        raise ValueError("counts must map every sensor to an array of shape (2, rows, cols)")
    for name, a in zip(SENSORS, arrays, strict=True):
        _check_whole(f"counts[{name!r}]", a)
    stacked = np.stack(arrays).reshape(1, 3, 2, -1).astype(np.float64)
    lam = kernels.logit_soft_evidence(stacked, sensor_params(model))
    return _expit(lam[0]).reshape(shape[1:])


def _per_sensor(name: str, mapping: dict[str, np.ndarray]) -> list[np.ndarray]:
    """``mapping``'s arrays in `SENSORS` order; a ValueError names the missing keys."""
    missing = [s for s in SENSORS if s not in mapping]
    if missing:
        raise ValueError(f"{name} lacks {missing}; it needs the keys {list(SENSORS)}")
    return [np.asarray(mapping[s]) for s in SENSORS]


def _check_whole(name: str, a: np.ndarray) -> None:
    """Raise ValueError unless ``a`` holds whole numbers of readings in [0, `MAX_COUNT`]."""
    if a.dtype.kind not in "iub" and not (np.isfinite(a).all() and (a == np.floor(a)).all()):
        bad = a[~(np.isfinite(a) & (a == np.floor(a)))].ravel()[0]
        raise ValueError(f"{name} must hold whole numbers of readings; got {bad!r}")
    if (a < 0).any():
        raise ValueError(f"{name} must be non-negative")
    if (a > MAX_COUNT).any():
        raise ValueError(f"{name} must be at most 2**32 readings per cell; got {a.max()}")


def soft_evidence_per_step(
    histograms: dict[str, np.ndarray], scenario: str | SensorModel = "corr_corr"
) -> np.ndarray:
    """The DPN soft evidence ``z = P(Gas | readings)`` under reading B (SPEC.md sections 2-3).

    Each step's readings of a sensor share a latent of their own, so a step with ``k`` true
    readings contributes one factor ``sum_x P(x|g) P(S=T|x)^k P(S=F|x)^(n-k)`` (a `direct`
    model: the i.i.d. product), and the per-step histograms are sufficient.

    Args:
        histograms: ``{"ion", "cond", "mems"} -> int array (n + 1, rows, cols)`` with n = 5,
            3, 1: ``[k]`` the steps with ``k`` true readings (the env's
            ``info["reading_histograms"]`` under ``latents="step"``).
        scenario: the DPN's sensor model: a scenario name or a `SensorModel`.

    Returns:
        float64 (rows, cols).
    """
    model = resolve_scenario(scenario)
    arrays = _per_sensor("histograms", histograms)
    grid = arrays[0].shape[1:]
    for name, n, a in zip(SENSORS, READINGS_PER_STEP, arrays, strict=True):
        if a.shape != (n + 1, *grid) or len(grid) != 2:
            raise ValueError(f"histograms[{name!r}] must have shape ({n + 1}, rows, cols); got {a.shape}")
        _check_whole(f"histograms[{name!r}]", a)
    table = step_llr_table(sensor_params(model))
    lam = sum(np.tensordot(table[s, : n + 1], a.astype(np.float64), axes=1)
              for s, (n, a) in enumerate(zip(READINGS_PER_STEP, arrays, strict=True)))
    return _expit(lam)


def _expit(lam: np.ndarray) -> np.ndarray:
    lam = np.asarray(lam, np.float64)
    return _expit_flat(np.ascontiguousarray(lam).ravel()).reshape(lam.shape)


def leak_belief(z: np.ndarray, p: float = 1.0, rho: float = 0.2) -> np.ndarray:
    """The leak belief ``P(L | xi)`` from the soft evidence of every cell (eqs. 45-49).

    Args:
        z: (rows, cols) soft evidence, values in [0, 1].
        p: ``P(Gas | leak here)``, in (0, 1].
        rho: contamination smoothing factor, in [0, 1].

    Returns:
        float64 (rows, cols), summing to 1.

    Raises:
        ValueError: bad arguments, or evidence impossible under every leak location.
    """
    ModelParams(p=p, rho=rho)  # validates p and rho
    z = np.asarray(z, dtype=np.float64)
    if z.ndim != 2 or z.size == 0:
        raise ValueError(f"z must be a non-empty (rows, cols) array; got shape {z.shape}")
    if not np.all((z >= 0) & (z <= 1)):
        raise ValueError("z must hold probabilities in [0, 1]")
    rows, cols = z.shape
    q, log_q, log_1mq = contamination_tables(p, rho, rows + cols - 1)
    flat = z.reshape(1, -1)
    with np.errstate(divide="ignore"):
        lam = np.log(flat) - np.log1p(-flat)
    belief, ok = belief_batch(lam, q, log_q, log_1mq, distance_matrix(rows, cols))
    if not ok[0]:
        raise ValueError("z has probability 0 under every leak location (p, rho)")
    return belief[0].reshape(rows, cols)
