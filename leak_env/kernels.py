"""Compiled kernels of the model: counter-based random streams, DPN inference, leak belief.

Every function here works on a batch axis and is called through `leak_env.core`; nothing else
should call them directly. Numba is a core dependency because the leak-belief update costs
``rows*cols * (rows+cols-1)`` logarithms per env step and a NumPy formulation spends most of its
time in temporaries (see ``python -m leak_env.benchmark``).

Random numbers are counter based: a uniform is a hash of ``(stream key, counter)``
(SplitMix64's output function). The counter of a fixed-sensor reading is
``(t * cells + cell) * 2 + sensor``, so the readings at step ``t`` do not depend on the actions
taken before it: two policies run on the same episode key see the same world and the same
fixed-sensor readings (common random numbers).
"""

from __future__ import annotations

import math
import types
from typing import NamedTuple

import numba as nb
import numpy as np

from leak_env import libm, simd
from leak_env.actions import EAST, NORTH, REPORT, SENSE, SOUTH, WEST

_GAMMA = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S11 = np.uint64(11)
_TWO_M53 = 1.0 / 9007199254740992.0
_TWO_GAMMA = np.uint64(2 * int(_GAMMA) % 2**64)

WORLD, FIXED, MEMS, TIES, STEP_LATENTS, MEMS_LATENTS = 0, 1, 2, 3, 4, 5
"""Stream ids: the world (leak, start corner, gas, latents), fixed-sensor readings,
MEMS readings, report tie-breaks, and under reading B (``latents="step"``) the fixed sensors'
per-step latents (counter as their readings') and the MEMS reading's latent (counter = step)."""

# Outcome codes stored in the batch state.
RUNNING, CORRECT, WRONG, ABORT = 0, 1, 2, 3

PARALLEL_MIN_BATCH = 64
"""Batches at least this large use the multi-threaded kernels."""

# Products of leak-belief factors whose |log-odds| add up to at most this stay inside
# float64's range (e^600 < 1.8e308, e^-600 > 2.2e-308).
_PRODUCT_LIMIT = 600.0


def no_refcount(func):  # noqa: ANN001, ANN201
    """``func`` compiled by numba without reference counting (numba's ``_nrt=False``).

    Numba counts the references to an array atomically: every view a counted function takes
    (``belief[b]``, ``index[loc]``) costs a locked increment and a locked decrement, a large
    share of a small grid's step (docs/performance.md). An uncounted function may take views of the arrays it
    is given (its callers keep them alive), but may not allocate (numba refuses to compile
    it) nor call a counted function that returns a new array (it would never be freed); the
    hot loops get their scratch from a counted caller instead.
    """
    return nb.njit(cache=True, _nrt=False)(func)


@nb.njit(cache=True, inline="always")
def mix64(x: np.uint64) -> np.uint64:
    """SplitMix64's finaliser: a bijective 64-bit hash."""
    x = (x ^ (x >> _S30)) * _M1
    x = (x ^ (x >> _S27)) * _M2
    return x ^ (x >> _S31)


@nb.njit(cache=True, inline="always")
def stream_key(episode_key: np.uint64, stream: int) -> np.uint64:
    """The key of one random stream of an episode."""
    return mix64(episode_key ^ mix64(np.uint64(stream + 1) * _GAMMA))


@nb.njit(cache=True, inline="always")
def _unit(x: np.uint64) -> float:
    """The double in [0, 1) of the top 53 bits of ``x``."""
    return float(x >> _S11) * _TWO_M53


@nb.njit(cache=True, inline="always")
def uniform(key: np.uint64, counter: int) -> float:
    """A uniform double in [0, 1) from ``(key, counter)``, 53 random bits."""
    return _unit(mix64(key + (np.uint64(counter) + np.uint64(1)) * _GAMMA))


@nb.njit(cache=True)
def episode_key(root_key: np.uint64, episode: int) -> np.uint64:
    """The key of episode number ``episode`` of a root key (a seeded env's sequence)."""
    return mix64(root_key ^ mix64(np.uint64(episode) * _GAMMA + _GAMMA))


@nb.njit(cache=True, inline="always")
def _logaddexp(a: float, b: float) -> float:
    m = max(a, b)
    if m == -math.inf:
        return -math.inf
    return m + math.log1p(math.exp(-abs(a - b)))


# Called, not inlined (the steps read `llr_table` in all but rare cases): each inlined copy
# was typed and compiled again in every caller (cold compile time, docs/performance.md).
@nb.njit(cache=True)
def sensor_llr(k_true: float, k_false: float, sp: np.ndarray) -> float:
    """``log P(readings | Gas=T) - log P(readings | Gas=F)`` for one sensor of one cell.

    The readings depend on Gas through two mixture components ``j`` (the latent's states for a
    causal model, Gas's own states for a direct one). With ``delta`` the log-likelihood ratio
    of the readings between the components, the answer is
    ``log(w1 e^delta + 1 - w1) - log(w0 e^delta + 1 - w0)``, ``w_g = P(j=0 | Gas=g)``.
    ``sp`` is one row of `leak_env.core.sensor_params`:
    ``(log-ratio of a true reading, of a false reading, w1, w0, log w1, log(1-w1), log w0,
    log(1-w0), direct flag)``.
    """
    delta = k_true * sp[0] + k_false * sp[1]
    if sp[8] != 0.0:
        return delta
    if abs(delta) <= 30.0:
        # Both sums are of positive terms: no cancellation, one exp and one log.
        e = math.exp(delta)
        return math.log((sp[2] * e + (1.0 - sp[2])) / (sp[3] * e + (1.0 - sp[3])))
    return _logaddexp(sp[4] + delta, sp[5]) - _logaddexp(sp[6] + delta, sp[7])


@nb.njit(cache=True)
def llr_table(sensor_params: np.ndarray, length: int) -> np.ndarray:
    """`sensor_llr` tabulated on ``n = k_true - k_false`` in ``-length..length``, per sensor.

    Valid for a sensor whose CPT is symmetric (``P(S=T|j=1) = 1 - P(S=T|j=0)``, so the
    log-ratio of a false reading is minus that of a true one): then the readings enter only
    through ``n``. Every scenario's sensors are symmetric; `step_env` checks before use.
    """
    out = np.empty((3, 2 * length + 1))
    for s in range(3):
        for n in range(-length, length + 1):
            out[s, n + length] = sensor_llr(max(n, 0), max(-n, 0), sensor_params[s])
    return out


@nb.njit(cache=True, inline="always")
def _cell_llr(k_true: int, k_false: int, s: int, sensor_params: np.ndarray, table: np.ndarray) -> float:
    half = (table.shape[1] - 1) // 2
    n = k_true - k_false
    if sensor_params[s, 0] == -sensor_params[s, 1] and -half <= n <= half:
        return table[s, n + half]
    return sensor_llr(k_true, k_false, sensor_params[s])


@nb.njit(cache=True)
def logit_soft_evidence(counts: np.ndarray, sensor_params: np.ndarray) -> np.ndarray:
    """``logit P(Gas_c | readings_c)`` with a uniform Gas prior (eq. 43).

    Args:
        counts: (batch, 3, 2, cells) reading counts, [:, s, 0] true, [:, s, 1] false.
        sensor_params: (3, 9), see `sensor_llr`.

    Returns:
        (batch, cells) float64.
    """
    batch, _, _, cells = counts.shape
    out = np.zeros((batch, cells))
    for b in range(batch):
        for c in range(cells):
            acc = 0.0
            for s in range(3):
                acc += sensor_llr(counts[b, s, 0, c], counts[b, s, 1, c], sensor_params[s])
            out[b, c] = acc
    return out


@nb.njit(cache=True, inline="always")
def _softplus(x: float) -> float:
    if x > 0:
        return x + math.log1p(math.exp(-x))
    return math.log1p(math.exp(x))


def factor_index(dist: np.ndarray, n_dist: int) -> np.ndarray:
    """``index[l, c] = c * n_dist + d_M(l, c)``: where `_belief_one` finds cell ``c``'s factor for leak ``l``.

    uint32 (cells, cells): half the cache footprint of the int64 distances it is read off, and
    unsigned, so numba indexes with it without the negative-index wraparound it adds for
    signed integers (a quarter of the 10x10 belief's time).
    """
    cells = dist.shape[0]
    return (np.arange(cells, dtype=np.int64)[None, :] * n_dist + dist).astype(np.uint32)


@nb.njit(cache=True, inline="always")
def belief_scratch_size(cells: int, n_dist: int) -> int:
    """Entries of the scratch `_belief_one` needs: the factor table, then one product per location."""
    return cells * (n_dist + 1)


@nb.njit(cache=True, inline="always")
def belief_scratch(cells: int, n_dist: int) -> np.ndarray:
    """The scratch `_belief_one` needs (`belief_scratch_size`)."""
    return np.empty(belief_scratch_size(cells, n_dist))


@nb.njit(cache=True, inline="always")
def in_product_range(lam: np.ndarray) -> bool:
    """Whether `_belief_one` takes its product path for ``lam``.

    Every ``|lambda|``, and their sum in cell order, at most `_PRODUCT_LIMIT` (NaN is not):
    the same test as the budget `_belief_one` adds up (`test_belief_group` checks they agree).
    """
    budget = 0.0
    for c in range(lam.shape[0]):
        if not abs(lam[c]) <= _PRODUCT_LIMIT:
            return False
        budget += abs(lam[c])
    return budget <= _PRODUCT_LIMIT


GROUP = simd.WIDTH
"""Envs whose beliefs `belief_group` computes side by side."""


@nb.njit(cache=True, inline="always")
def group_scratch_size(cells: int, n_dist: int) -> int:
    """Entries of the scratch `belief_group` needs.

    The lanes' factor tables interleaved, then one product per location and lane, then the
    lanes' exponentials.
    """
    return GROUP * (cells * (n_dist + 1) + 1)


@no_refcount
def belief_group(
    lam: np.ndarray, members: np.ndarray, count: int, q: np.ndarray, index: np.ndarray,
    scratch: np.ndarray, belief: np.ndarray, like: simd.LanesType,
) -> None:
    """`_belief_one`'s product path for ``count`` envs at once, as many as ``like`` has lanes at most.

    ``belief[members[r]]`` from ``lam[r]``, every one `in_product_range`.

    Lane ``r`` does the arithmetic of `_belief_one` in its order (the same factors, eight
    partial products over the same cells, the same normalisation), so its belief is
    bit-identical; what the lanes share is each table read, one vector load
    (``scratch[width * index[l, c] + r]``) instead of ``width`` scattered ones. Unused lanes
    multiply factors of 1.

    Args:
        lam: (GROUP, cells) log-odds, rows ``count`` onwards unused.
        scratch: `group_scratch_size` entries, 64-byte aligned (`leak_env.simd.aligned`).
        like: a `leak_env.simd` lanes value of the width to use (compiled once per width).
    """
    cells, n_dist = lam.shape[1], q.shape[0]
    width = simd.width(like)
    stride = np.uint64(width)
    products = cells * n_dist * width
    exps = products + cells * width
    for r in range(count, width):
        scratch[exps + r] = 1.0
    for c in range(cells):
        for r in range(count):
            scratch[exps + r] = libm.exp(lam[r, c])
        e = simd.load(scratch, exps, like)
        for d in range(n_dist):
            factor = simd.add(simd.splat(1.0 - q[d], like), simd.mul(simd.splat(q[d], like), e))
            simd.store(scratch, (c * n_dist + d) * width, factor)
    one = simd.splat(1.0, like)
    for loc in range(cells):
        p0, p1, p2, p3, p4, p5, p6, p7 = one, one, one, one, one, one, one, one
        row = index[loc]
        c = 0
        while c + 8 <= cells:
            p0 = simd.mul(p0, simd.load(scratch, np.uint64(row[c]) * stride, like))
            p1 = simd.mul(p1, simd.load(scratch, np.uint64(row[c + 1]) * stride, like))
            p2 = simd.mul(p2, simd.load(scratch, np.uint64(row[c + 2]) * stride, like))
            p3 = simd.mul(p3, simd.load(scratch, np.uint64(row[c + 3]) * stride, like))
            p4 = simd.mul(p4, simd.load(scratch, np.uint64(row[c + 4]) * stride, like))
            p5 = simd.mul(p5, simd.load(scratch, np.uint64(row[c + 5]) * stride, like))
            p6 = simd.mul(p6, simd.load(scratch, np.uint64(row[c + 6]) * stride, like))
            p7 = simd.mul(p7, simd.load(scratch, np.uint64(row[c + 7]) * stride, like))
            c += 8
        while c < cells:
            p0 = simd.mul(p0, simd.load(scratch, np.uint64(row[c]) * stride, like))
            c += 1
        product = simd.mul(simd.mul(simd.mul(p0, p1), simd.mul(p2, p3)), simd.mul(simd.mul(p4, p5), simd.mul(p6, p7)))
        simd.store(scratch, products + loc * width, product)
    for r in range(count):
        out = belief[members[r]]
        total = 0.0
        for loc in range(cells):
            out[loc] = scratch[products + loc * width + r]
            total += out[loc]
        for loc in range(cells):
            out[loc] /= total


@nb.njit(cache=True, inline="always")
def _belief_one(
    lam: np.ndarray,
    q: np.ndarray,
    log_q: np.ndarray,
    log_1mq: np.ndarray,
    index: np.ndarray,
    factor: np.ndarray,
    out: np.ndarray,
) -> bool:
    """Eqs. 45-49 for one env: ``out[l] = P(L=l | z)`` from ``lam = logit z`` (may be +-inf).

    Returns False if every location is impossible.

    ``P(L=l, xi) ∝ prod_c (q_lc z_c + (1-q_lc)(1-z_c))``. Dividing cell ``c``'s term by the
    constant ``1 - z_c`` (it cancels in the normalisation) leaves
    ``F[c, d] = (1 - q_d) + q_d e^lambda_c``, which depends on ``l`` only through
    ``d = d_M(l, c)``: one exponential per cell, then ``cells**2`` table reads
    (``factor[index[l, c]]``, `factor_index`). ``F[c, d]`` lies between 1 and
    ``e^lambda_c``, so while the ``|lambda|`` add up to at most `_PRODUCT_LIMIT` every product
    stays inside float64's range and is normalised as it is; otherwise products are flushed
    into a log-sum, and cells with larger ``|lambda|`` (saturated direct-model evidence) are
    kept in log space throughout.

    Args:
        factor: (cells * (n_dist + 1),) scratch, `belief_scratch`.
    """
    cells = lam.shape[0]
    n_dist = q.shape[0]
    budget = 0.0
    for c in range(cells):
        lc = lam[c]
        if abs(lc) <= _PRODUCT_LIMIT:
            e = libm.exp(lc)
            budget += abs(lc)
            for d in range(n_dist):
                factor[c * n_dist + d] = (1.0 - q[d]) + q[d] * e
        else:
            budget = math.inf
            log_z, log_1mz = -_softplus(-lc), -_softplus(lc)
            for d in range(n_dist):
                factor[c * n_dist + d] = _logaddexp(log_q[d] + log_z, log_1mq[d] + log_1mz)
    if budget <= _PRODUCT_LIMIT:
        total = 0.0
        for loc in range(cells):
            # Eight independent partial products keep the multiplier pipeline busy.
            p0, p1, p2, p3, p4, p5, p6, p7 = 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0
            row = index[loc]
            c = 0
            while c + 8 <= cells:
                p0 *= factor[row[c]]
                p1 *= factor[row[c + 1]]
                p2 *= factor[row[c + 2]]
                p3 *= factor[row[c + 3]]
                p4 *= factor[row[c + 4]]
                p5 *= factor[row[c + 5]]
                p6 *= factor[row[c + 6]]
                p7 *= factor[row[c + 7]]
                c += 8
            while c < cells:
                p0 *= factor[row[c]]
                c += 1
            out[loc] = ((p0 * p1) * (p2 * p3)) * ((p4 * p5) * (p6 * p7))
            total += out[loc]
        for loc in range(cells):
            out[loc] /= total
        return True
    # Log space. Which cells stay in log space and where a product is flushed into the log-sum
    # depend on lam alone, so every location takes the same sequence of operations: run it
    # cell by cell over all locations at once (independent products, not one chain per
    # location), each location's arithmetic in the order of a location-by-location loop.
    prod = factor[cells * n_dist:]
    for loc in range(cells):
        out[loc], prod[loc] = 0.0, 1.0
    run = 0.0
    for c in range(cells):
        lc = abs(lam[c])
        if lc > _PRODUCT_LIMIT:
            for loc in range(cells):
                out[loc] += factor[index[loc, c]]
            continue
        if run + lc > _PRODUCT_LIMIT:
            for loc in range(cells):
                out[loc] += math.log(prod[loc])
                prod[loc] = 1.0
            run = 0.0
        for loc in range(cells):
            prod[loc] *= factor[index[loc, c]]
        run += lc
    top = -math.inf
    for loc in range(cells):
        out[loc] += math.log(prod[loc])
        if out[loc] > top:
            top = out[loc]
    if top == -math.inf or math.isnan(top):
        return False
    total = 0.0
    for loc in range(cells):
        out[loc] = libm.exp(out[loc] - top)
        total += out[loc]
    for loc in range(cells):
        out[loc] /= total
    return True


def leak_belief_batch(
    lam: np.ndarray,
    q: np.ndarray,
    log_q: np.ndarray,
    log_1mq: np.ndarray,
    index: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """`_belief_one` over a batch: (batch, cells) log-odds -> (belief, ok) with ok (batch,) bool.

    ``index`` is `factor_index` of the distances.
    """
    batch, cells = lam.shape
    n_dist = q.shape[0]
    out = np.empty((batch, cells))
    ok = np.empty(batch, dtype=np.bool_)
    for b in nb.prange(batch):
        h = belief_scratch(cells, n_dist)
        ok[b] = _belief_one(lam[b], q, log_q, log_1mq, index, h, out[b])
    return out, ok


@nb.njit(cache=True, inline="always")
def _thresholds(cdf: np.ndarray) -> tuple:
    """The five entries of a sensor's (2, 6) `leak_env.core.Tables.nature_cdf` a draw compares with.

    For X=T, then for X=F; the last entry is 1 and never counted.
    """
    return (
        (cdf[0, 0], cdf[0, 1], cdf[0, 2], cdf[0, 3], cdf[0, 4]),
        (cdf[1, 0], cdf[1, 1], cdf[1, 2], cdf[1, 3], cdf[1, 4]),
    )


@nb.njit(cache=True, inline="always")
def _binomial(u: float, x: bool, t: tuple, f: tuple) -> int:
    """The number of true readings the uniform ``u`` draws when the latent is ``x``.

    The `_thresholds` (``t`` if ``x`` else ``f``, sorted) at most ``u``.
    Branch-free (the outcome is unpredictable): the latent selects each threshold, so a loop
    of draws over cells reads no table row and the compiler vectorises it.
    """
    return ((u >= (t[0] if x else f[0])) + (u >= (t[1] if x else f[1])) + (u >= (t[2] if x else f[2]))
            + (u >= (t[3] if x else f[3])) + (u >= (t[4] if x else f[4])))


def reset_batch(mask: np.ndarray, state: NamedTuple, tables: NamedTuple) -> None:
    """Start the next episode of every env where ``mask`` is set (`reset_env`).

    ``state`` is a `leak_env.core.StateArrays`, ``tables`` a `leak_env.core.Tables`. The loop
    body is a call: numba's parallel loops lose writes made through a named tuple's fields
    in the loop itself, not those made in a function it calls.
    """
    for b in nb.prange(mask.shape[0]):
        if mask[b]:
            reset_env(b, state, tables)


@no_refcount
def reset_env(b: int, state: NamedTuple, tables: NamedTuple) -> None:
    """Start env ``b``'s next episode (SPEC.md sections 1-2).

    The world stream gives, in this order of counters: the leak cell, the start corner, one
    Gas draw per cell (eq. 42) and one latent per cell and sensor (Table 1; under reading B
    the steps draw their own, and these are overwritten by the first step's).
    """
    rows, cols = tables.rows, tables.cols
    cells = rows * cols
    key = episode_key(state.root_key[b], state.episode[b])
    state.ep_key[b] = key
    state.episode[b] += 1
    world = stream_key(key, WORLD)
    leak_cell = min(int(uniform(world, 0) * cells), cells - 1)
    corner = min(int(uniform(world, 1) * 4), 3)
    state.pos[b, 0] = 0 if corner < 2 else rows - 1
    state.pos[b, 1] = 0 if corner % 2 == 0 else cols - 1
    state.leak[b] = leak_cell
    ly, lx = leak_cell // cols, leak_cell % cols
    for c in range(cells):
        d = abs(c // cols - ly) + abs(c % cols - lx)
        gas = uniform(world, 2 + c) < tables.p * tables.rho**d
        state.gas[b, c] = gas
        for s in range(3):
            prob = tables.nature_latent[0] if gas else tables.nature_latent[1]
            state.latent[b, s, c] = uniform(world, 2 + cells + 3 * c + s) < prob
            state.counts[b, s, 0, c] = 0
            state.counts[b, s, 1, c] = 0
            state.llr[b, s, c] = 0.0
            for k in range(HIST_BINS):
                state.hist[b, s, k, c] = 0
        state.belief[b, c] = 1.0 / cells
    state.t[b] = 0
    state.outcome[b] = RUNNING
    state.declared[b] = -1


HIST_BINS = 6
"""Bins of a reading-B histogram: a step's true readings of one sensor, 0..5 (Ion 5, Cond 3, MEMS 1)."""


# Inlined: a call passing the state's and tables' arrays measured about 0.1 us a learning step
# (docs/performance.md, cold compile).
@nb.njit(cache=True, inline="always")
def step_env(b: int, a: int, state: NamedTuple, tables: NamedTuple, lam: np.ndarray) -> float:
    """Action ``a`` in env ``b`` of the batch (see `step_queued`) but the belief; returns its reward.

    Unless ``a`` is a report (which ends the episode), the env's belief is left to the caller:
    ``lam`` (cells,) holds the log-odds it is computed from (`queue_belief`, then
    `flush_beliefs`), which must happen before the env's next step or observation. Compiled
    callers that own a `leak_env.core.BatchState` (the thesis learners' test loop) call this.
    """
    rows, cols = tables.rows, tables.cols
    cells = rows * cols
    belief, pos = state.belief, state.pos
    step = state.t[b]
    state.t[b] = step + 1
    if a == REPORT:
        top = belief[b, 0]
        for c in range(1, cells):
            top = max(top, belief[b, c])
        ties = 0
        for c in range(cells):
            if belief[b, c] == top:
                ties += 1
        pick = min(int(uniform(stream_key(state.ep_key[b], TIES), step) * ties), ties - 1)
        for c in range(cells):
            if belief[b, c] == top:
                if pick == 0:
                    state.declared[b] = c
                    break
                pick -= 1
        if state.declared[b] == state.leak[b]:
            state.outcome[b] = CORRECT
            return tables.reward_table[2]
        state.outcome[b] = WRONG
        return tables.reward_table[1]
    y, x = pos[b, 0], pos[b, 1]
    if a == NORTH and y > 0:
        pos[b, 0] = y - 1
    elif a == SOUTH and y < rows - 1:
        pos[b, 0] = y + 1
    elif a == EAST and x < cols - 1:
        pos[b, 1] = x + 1
    elif a == WEST and x > 0:
        pos[b, 1] = x - 1
    key = state.ep_key[b]
    fixed = stream_key(key, FIXED)
    per_step = tables.latents_per_step
    llr_lookup, sensor_params = tables.llr_lookup, tables.sensor_params
    half = (llr_lookup.shape[1] - 1) // 2
    p_true, p_false = tables.nature_latent[0], tables.nature_latent[1]
    gas = state.gas[b]
    for s in range(2):
        size = 5 if s == 0 else 3
        table = llr_lookup[s]
        symmetric = sensor_params[s, 0] == -sensor_params[s, 1]  # see llr_table
        lat, k_true, k_false, out = state.latent[b, s], state.counts[b, s, 0], state.counts[b, s, 1], state.llr[b, s]
        t, f = _thresholds(tables.nature_cdf[s])
        # uniform(fixed, (step * cells + c) * 2 + s), its hash's argument advanced by
        # 2 * _GAMMA per cell (mod 2**64): an addition where the vectorised loop multiplied.
        z = fixed + (np.uint64((step * cells) * 2 + s) + np.uint64(1)) * _GAMMA
        if per_step:
            # Reading B: this step's latents, one per cell and sensor, shared by its readings;
            # the DPN's evidence is the histogram of per-step true counts (SPEC.md section 3).
            zl = stream_key(key, STEP_LATENTS) + (np.uint64((step * cells) * 2 + s) + np.uint64(1)) * _GAMMA
            hist, step_llr = state.hist[b, s], tables.step_llr[s]
            for c in range(cells):
                lat[c] = _unit(mix64(zl)) < (p_true if gas[c] else p_false)
                k = _binomial(_unit(mix64(z)), lat[c], t, f)
                k_true[c] += k
                k_false[c] += size - k
                hist[k, c] += 1
                z += _TWO_GAMMA
                zl += _TWO_GAMMA
            for c in range(cells):
                acc = 0.0
                for k in range(size + 1):
                    acc += hist[k, c] * step_llr[k]
                out[c] = acc
            continue
        # Reading A: two passes, the draws, which the compiler vectorises over cells, then the
        # log-likelihood ratios, a table read in all but rare cases.
        for c in range(cells):
            k = _binomial(_unit(mix64(z)), lat[c], t, f)
            k_true[c] += k
            k_false[c] += size - k
            z += _TWO_GAMMA
        for c in range(cells):
            n = k_true[c] - k_false[c]
            if symmetric and -half <= n <= half:
                out[c] = table[n + half]
            else:
                out[c] = sensor_llr(k_true[c], k_false[c], sensor_params[s])
    llr, counts = state.llr, state.counts
    if a == SENSE:
        here = pos[b, 0] * cols + pos[b, 1]
        t, f = _thresholds(tables.nature_cdf[2])
        mems_latent = state.latent[b, 2, here]
        if per_step:
            mems_latent = uniform(stream_key(key, MEMS_LATENTS), step) < (p_true if gas[here] else p_false)
            state.latent[b, 2, here] = mems_latent
        k = _binomial(uniform(stream_key(key, MEMS), step), mems_latent, t, f)
        counts[b, 2, 0, here] += k
        counts[b, 2, 1, here] += 1 - k
        if per_step:
            hist = state.hist[b, 2]
            hist[k, here] += 1
            llr[b, 2, here] = hist[0, here] * tables.step_llr[2, 0] + hist[1, here] * tables.step_llr[2, 1]
        else:
            llr[b, 2, here] = _cell_llr(counts[b, 2, 0, here], counts[b, 2, 1, here], 2, sensor_params, llr_lookup)
    for c in range(cells):
        lam[c] = llr[b, 0, c] + llr[b, 1, c] + llr[b, 2, c]
    if step + 1 >= tables.max_steps:
        state.outcome[b] = ABORT
        return tables.reward_table[0] + tables.reward_table[3]
    return tables.reward_table[0]


class BeliefQueue(NamedTuple):
    """Scratch of the envs whose belief waits for `belief_group` (`queue_belief`).

    `belief_queues` stacks ``n`` of them on a leading axis, `queue_at` takes one: each
    parallel chunk of `step_queued` has its own. The caller allocates them once and keeps
    them between steps.
    """

    lam: np.ndarray  # (GROUP, cells) float64 log-odds of the queued envs
    members: np.ndarray  # (GROUP + 1,) int64 the queued envs, then their number
    factor: np.ndarray  # (cells * (n_dist + 1),) belief_scratch, for an env outside product range
    group: np.ndarray  # (group_scratch_size + GROUP - 1,) holding belief_group's aligned scratch


@nb.njit(cache=True, inline="always")
def belief_queues(n: int, cells: int, n_dist: int) -> BeliefQueue:
    """``n`` empty `BeliefQueue` s for a grid of ``cells`` cells, on a leading axis."""
    return BeliefQueue(
        np.empty((n, GROUP, cells)), np.zeros((n, GROUP + 1), np.int64),
        np.empty((n, belief_scratch_size(cells, n_dist))), np.empty((n, group_scratch_size(cells, n_dist) + GROUP - 1)),
    )


@nb.njit(cache=True, inline="always")
def queue_at(queues: BeliefQueue, i: int) -> BeliefQueue:
    """Queue ``i`` of `belief_queues`."""
    return BeliefQueue(queues.lam[i], queues.members[i], queues.factor[i], queues.group[i])


@nb.njit(cache=True, inline="always")
def step_queues(batch: int, cells: int, n_dist: int) -> BeliefQueue:
    """The `belief_queues` `step_queued` takes for ``batch`` envs.

    One per chunk of envs: one chunk below `PARALLEL_MIN_BATCH`, else `PARALLEL_MIN_BATCH`.
    """
    return belief_queues(1 if batch < PARALLEL_MIN_BATCH else PARALLEL_MIN_BATCH, cells, n_dist)


GROUP_MIN_CELLS = 16
"""Grids smaller than this compute every belief alone: on 3x3 a group's plumbing costs what its
shared table reads save (docs/performance.md has the measurements)."""

QUEUE_MIN = 2
"""A shorter queue is flushed env by env (`_belief_one`); a longer one goes in one group of
`GROUP` lanes, the unused lanes multiplying factors of 1."""


# Called, not inlined (once per queue of up to `GROUP` envs): its copy of `_belief_one` is then
# compiled once, not again in every step loop (cold compile time, docs/performance.md).
@no_refcount
def flush_beliefs(
    queue: BeliefQueue, q: np.ndarray, log_q: np.ndarray, log_1mq: np.ndarray, index: np.ndarray,
    belief: np.ndarray,
) -> None:
    """The beliefs of the queued envs, computed now; the queue is left empty."""
    count = queue.members[GROUP]
    if count >= QUEUE_MIN:
        scratch = simd.aligned(queue.group, group_scratch_size(queue.lam.shape[1], q.shape[0]))
        belief_group(queue.lam, queue.members, count, q, index, scratch, belief, simd.splat(1.0, GROUP))
    else:
        for r in range(count):
            _belief_one(queue.lam[r], q, log_q, log_1mq, index, queue.factor, belief[queue.members[r]])
    queue.members[GROUP] = 0


@nb.njit(cache=True, inline="always")
def queue_belief(
    b: int, queue: BeliefQueue, q: np.ndarray, log_q: np.ndarray, log_1mq: np.ndarray,
    index: np.ndarray, belief: np.ndarray,
) -> None:
    """Env ``b``'s belief from the log-odds `step_env` left in the queue's next ``lam`` row.

    Queued while in product range (a full queue is flushed) on a grid of `GROUP_MIN_CELLS`
    cells or more, else computed now.
    """
    count = queue.members[GROUP]
    lam = queue.lam[count]
    if lam.shape[0] < GROUP_MIN_CELLS or not in_product_range(lam):
        _belief_one(lam, q, log_q, log_1mq, index, queue.factor, belief[b])
        return
    queue.members[count] = b
    queue.members[GROUP] = count + 1
    if count + 1 == GROUP:
        flush_beliefs(queue, q, log_q, log_1mq, index, belief)


@nb.njit(cache=True, inline="always")
def next_lam(queue: BeliefQueue) -> np.ndarray:
    """The ``lam`` row the next `step_env` writes into (then `queue_belief`)."""
    return queue.lam[queue.members[GROUP]]


def step_queued(
    actions: np.ndarray, rewards: np.ndarray, state: NamedTuple, tables: NamedTuple, queues: BeliefQueue
) -> None:
    """One action in every env (SPEC.md sections 1-5); state arrays are updated in place.

    Compiled callers that keep their queues between steps (the thesis learners) call this
    (`step_queued_serial`); Python calls `step_serial` or, for a batch of
    `PARALLEL_MIN_BATCH` or more, `step_queued_parallel` with queues it keeps (`leak_env.core.step`).

    Args:
        actions: (batch,) `leak_env.model` action codes (0=N 1=S 2=E 3=W 4=sense 5=report).
        rewards: (batch,) float64, written.
        state: a `leak_env.core.StateArrays`.
        tables: a `leak_env.core.Tables`.
        queues: `step_queues` of the batch (scratch, kept by the caller between steps).
    """
    # One queue per chunk of envs (one chunk in the serial kernel's small batches). A chunk's
    # steps are a call, not inlined into the parallel loop: numba's parfor passes then hoist
    # nothing of them (hoisting parts of the inlined queue made beliefs depend on the threads).
    chunks = queues.lam.shape[0]
    for chunk in nb.prange(chunks):
        _step_chunk(chunk, chunks, queue_at(queues, chunk), actions, rewards, state, tables)


@no_refcount
def _step_chunk(
    chunk: int, chunks: int, queue: BeliefQueue, actions: np.ndarray, rewards: np.ndarray,
    state: NamedTuple, tables: NamedTuple,
) -> None:
    """`step_queued` for envs ``chunk, chunk + chunks, ...``, their beliefs through ``queue``.

    An env whose episode has ended (``outcome != 0``) is left as it ended, reward 0: callers
    that step a batch whose envs end at different steps (test banks, learning lanes) read its
    outcome and state later, and no caller learns from the step of an ended env.
    """
    for b in range(chunk, actions.shape[0], chunks):
        if state.outcome[b] != 0:
            rewards[b] = 0.0
            continue
        rewards[b] = step_env(b, actions[b], state, tables, next_lam(queue))
        if actions[b] != REPORT:
            queue_belief(b, queue, tables.q, tables.log_q, tables.log_1mq, tables.index, state.belief)
    flush_beliefs(queue, tables.q, tables.log_q, tables.log_1mq, tables.index, state.belief)


def _compiled(func, parallel: bool, refcount: bool = True):  # noqa: ANN001, ANN202
    """``func`` compiled by numba; the serial copy gets its own name (and cache file).

    Small batches (a single env, an evaluation of a few episodes) run serially: numba's
    thread pool costs more than it saves there, and far more when the cores are busy.
    ``refcount=False`` compiles the serial copy as `no_refcount` does (the thesis learners'
    steps call it).
    """
    if not parallel:
        func = types.FunctionType(func.__code__, func.__globals__, f"{func.__name__}_serial",
                                  func.__defaults__, func.__closure__)
        func.__qualname__ = func.__name__
    return nb.njit(cache=True, parallel=parallel, _nrt=refcount or parallel)(func)


leak_belief_parallel = _compiled(leak_belief_batch, True)
leak_belief_serial = _compiled(leak_belief_batch, False)
reset_parallel = _compiled(reset_batch, True)
reset_serial = _compiled(reset_batch, False, refcount=False)
step_queued_parallel = _compiled(step_queued, True)
step_queued_serial = _compiled(step_queued, False, refcount=False)


@nb.njit(cache=True)
def step_serial(actions: np.ndarray, rewards: np.ndarray, state: NamedTuple, tables: NamedTuple) -> None:
    """`step_queued` (serial) with queues of its own: how Python steps a small batch.

    Made in compiled code per call (cheap there); handing queues in from Python costs more
    than a small batch's step.
    """
    queues = step_queues(actions.shape[0], tables.rows * tables.cols, tables.q.shape[0])
    step_queued_serial(actions, rewards, state, tables, queues)
