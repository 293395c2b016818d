"""Compiled per-step work of the learners, over a lane axis (one lane = one independent run).

Explicit loops, one lane at a time, so a lane's arithmetic (summation order included) does not
depend on how many lanes share the batch: batched runs reproduce sequential ones bit for bit.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba as nb
import numpy as np

from leak_env import kernels
from leak_env.actions import N_ACTIONS, REPORT, SENSE
from leak_env.kernels import no_refcount
from leak_env.observations import VECTOR_ENTROPY_CELLS, features  # noqa: F401  (tests and runner read them here)
from leak_env.observations import entropies as _entropies  # noqa: F401
from leak_env.observations import entropy as _entropy  # noqa: F401
from leak_env.observations import features_row as _features_row
from leak_env.observations import features_rows as _features_rows


class LinearValues(NamedTuple):
    """The linear learners of every lane: their weights, updated in place, and TD step sizes."""

    weights: np.ndarray  # (lanes, 6, F) float64 theta per action (what acts; double Q: the halves' mean)
    halves: np.ndarray  # (2, lanes, 6, F) float64 double Q-learning's weight sets; (0, lanes, 6, F) without
    updates: np.ndarray  # (lanes,) int64 TD updates so far (double Q's alternation)
    gamma: float  # discount factor
    alpha: float  # step size


class Exploration(NamedTuple):
    """Epsilon-greedy's pre-drawn uniforms (`select_actions`; a `thesis_agents.policy.LaneUniforms`)."""

    uniforms: np.ndarray  # (lanes, chunk, 3) float64 per decision: explore?, random action, tie-break
    cursor: np.ndarray  # (lanes,) int64 next unused row per lane
    epsilon: float  # probability of a uniformly random action


class LockStep(NamedTuple):
    """What one lock-step of the lanes hands the next (`linear_block_loop`), updated in place."""

    x: np.ndarray  # (lanes, F) float64 features of the states the lanes act in
    x_next: np.ndarray  # (lanes, F) float64 features after the step (scratch between steps)
    actions: np.ndarray  # (lanes,) int64 the lanes' actions
    act: np.ndarray  # (lanes,) bool lanes that take the step


class StepScratch(NamedTuple):
    """Scratch of `_linear_steps`, allocated by `linear_block_loop` (uncounted code may not)."""

    rewards: np.ndarray  # (lanes,) float64 the step's rewards
    queues: tuple  # leak_env.kernels.step_queues of the lanes
    g: np.ndarray  # (cells + 1,) float64 zeros, `features`'s scratch
    q: np.ndarray  # (lanes, 6) float64 q-values of the next states


@nb.njit(cache=True, inline="always")
def _greedy(q: np.ndarray, u: float) -> int:
    """Argmax of one lane's q-values, ties broken uniformly by the uniform ``u`` in [0, 1)."""
    top = q[0]
    for a in range(1, N_ACTIONS):
        if q[a] > top:
            top = q[a]
    ties = 0
    for a in range(N_ACTIONS):
        if q[a] == top:
            ties += 1
    pick = min(int(u * ties), ties - 1)
    for a in range(N_ACTIONS):
        if q[a] == top:
            if pick == 0:
                return a
            pick -= 1
    return N_ACTIONS - 1  # unreachable unless q holds NaN


@no_refcount
def select_actions(
    q: np.ndarray, uniforms: np.ndarray, cursor: np.ndarray, epsilon: float, act: np.ndarray,
    out: np.ndarray,
) -> bool:
    """Epsilon-greedy actions of the lanes in ``act``; the others get a (harmless) report.

    Args:
        q: (lanes, 6) q-values.
        uniforms: (lanes, chunk, 3) each lane's pre-drawn uniforms; a lane that acts consumes
            row ``cursor[i]``: [0] explore?, [1] the random action, [2] the greedy tie-break.
        cursor: (lanes,) int64 next unused row per lane, advanced here.
        epsilon: probability of a uniformly random action.
        act: (lanes,) bool.
        out: (lanes,) int64 actions, written.

    Returns:
        Whether some lane has used up its uniforms (they must be redrawn before the next call).
    """
    spent = False
    for i in range(q.shape[0]):
        if not act[i]:
            out[i] = REPORT
            continue
        u = uniforms[i, cursor[i]]
        cursor[i] += 1
        spent |= cursor[i] == uniforms.shape[1]
        if u[0] < epsilon:
            out[i] = min(int(u[1] * N_ACTIONS), N_ACTIONS - 1)
        else:
            out[i] = _greedy(q[i], u[2])
    return spent


@nb.njit(cache=True, inline="always")
def _q_sums(w: np.ndarray, x: np.ndarray) -> tuple:
    """``w[a] . x`` of one lane's six actions, each sum in increasing feature order.

    Six running sums side by side (six independent additions per feature, not one dependent
    chain after another); every sum adds the same terms in the same order as a loop per action.
    """
    q0 = q1 = q2 = q3 = q4 = q5 = 0.0
    for f in range(x.shape[0]):
        xf = x[f]
        q0 += w[0, f] * xf
        q1 += w[1, f] * xf
        q2 += w[2, f] * xf
        q3 += w[3, f] * xf
        q4 += w[4, f] * xf
        q5 += w[5, f] * xf
    return q0, q1, q2, q3, q4, q5


@nb.njit(cache=True, inline="always")
def _q_row(w: np.ndarray, x: np.ndarray, out: np.ndarray) -> None:
    """``out[a] = w[a] . x`` (`_q_sums`)."""
    out[0], out[1], out[2], out[3], out[4], out[5] = _q_sums(w, x)


@nb.njit(cache=True, inline="always")
def _q_rows(weights: np.ndarray, x: np.ndarray, out: np.ndarray) -> None:
    for i in range(weights.shape[0]):
        _q_row(weights[i], x[i], out[i])


@nb.njit(cache=True)
def linear_q(weights: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``Q(B, a) = theta_a . phi(B)`` (eq. 59's linear form): (lanes, 6, F), (lanes, F) -> (lanes, 6)."""
    out = np.zeros((weights.shape[0], N_ACTIONS))
    _q_rows(weights, x, out)
    return out


@no_refcount
def linear_td(
    values: tuple, x: np.ndarray, actions: np.ndarray, rewards: np.ndarray, terminal: np.ndarray,
    x_next: np.ndarray, learn: np.ndarray,
) -> None:
    """Semi-gradient Q-learning step (eqs. 29, 30, 59) of the lanes in ``learn``, in place.

    ``values`` is a `LinearValues`.

    ``theta_a += alpha * (v - theta_a . phi(B)) * phi(B)`` for the taken action ``a`` only, with
    ``v = r`` on a terminal step (report or abort) and ``r + gamma * max_a' Q(B', a')`` otherwise.

    With double Q-learning (``values.halves`` of shape (2, lanes, 6, F); else (0, ...)), a
    lane's step updates half ``h = updates[i] % 2`` of its two weight sets, with the target's
    action chosen by that half and valued by the other, and ``weights`` (what acts) is kept the
    mean of the halves (`linear_double_td`).
    """
    if values.halves.shape[0]:
        linear_double_td(values, x, actions, rewards, terminal, x_next, learn)
        return
    weights, gamma, alpha = values.weights, values.gamma, values.alpha
    lanes, n_feat = weights.shape[0], weights.shape[2]
    for i in range(lanes):
        if not learn[i]:
            continue
        a = actions[i]
        q_sa = 0.0
        for f in range(n_feat):
            q_sa += weights[i, a, f] * x[i, f]
        target = rewards[i]
        if not terminal[i]:
            best = -np.inf
            for q_next in _q_sums(weights[i], x_next[i]):
                best = max(best, q_next)
            target += gamma * best
        step = alpha * (target - q_sa)
        for f in range(n_feat):
            weights[i, a, f] += step * x[i, f]


@no_refcount
def linear_double_td(
    values: tuple, x: np.ndarray, actions: np.ndarray, rewards: np.ndarray, terminal: np.ndarray,
    x_next: np.ndarray, learn: np.ndarray,
) -> None:
    """Double Q-learning (van Hasselt 2010) with linear halves ``theta^0``, ``theta^1``.

    Lane ``i``'s n-th update moves half ``h = n % 2`` (the halves alternate, so no random
    stream is drawn; each still learns from half the steps with a target it did not choose):
    ``theta^h_a += alpha * (v - theta^h_a . phi(B)) * phi(B)``, ``v = r`` on a terminal step,
    else ``r + gamma * theta^(1-h)_b . phi(B')`` with ``b = argmax_b' theta^h_b' . phi(B')``
    (the lowest action on a tie). ``weights[i, a] = (theta^0_a + theta^1_a) / 2`` after.
    """
    weights, halves, updates, gamma, alpha = values
    n_feat = weights.shape[2]
    for i in range(weights.shape[0]):
        if not learn[i]:
            continue
        a, h = actions[i], updates[i] % 2
        updates[i] += 1
        q_sa = 0.0
        for f in range(n_feat):
            q_sa += halves[h, i, a, f] * x[i, f]
        target = rewards[i]
        if not terminal[i]:
            best, b = -np.inf, 0
            for c in range(N_ACTIONS):
                q_c = 0.0
                for f in range(n_feat):
                    q_c += halves[h, i, c, f] * x_next[i, f]
                if q_c > best:
                    best, b = q_c, c
            q_b = 0.0
            for f in range(n_feat):
                q_b += halves[1 - h, i, b, f] * x_next[i, f]
            target += gamma * q_b
        step = alpha * (target - q_sa)
        for f in range(n_feat):
            halves[h, i, a, f] += step * x[i, f]
            weights[i, a, f] = 0.5 * (halves[0, i, a, f] + halves[1, i, a, f])


@nb.njit(cache=True)
def tabular_td(
    values: np.ndarray, row: np.ndarray, actions: np.ndarray, rewards: np.ndarray,
    terminal: np.ndarray, row_next: np.ndarray, learn: np.ndarray, gamma: float, alpha: float,
) -> None:
    """Q-learning (eq. 25) on table rows: ``Q(s,a) += alpha * (v - Q(s,a))``, in place.

    ``v = r`` on a terminal step, else ``r + gamma * max_a' Q(s', a')``; ``values`` is the
    (rows, 6) store, ``row``/``row_next`` (lanes,) the rows of s and s'.
    """
    for i in range(row.shape[0]):
        if not learn[i]:
            continue
        s, a = row[i], actions[i]
        target = rewards[i]
        if not terminal[i]:
            best = values[row_next[i], 0]
            for b in range(1, values.shape[1]):
                best = max(best, values[row_next[i], b])
            target += gamma * best
        values[s, a] += alpha * (target - values[s, a])


@no_refcount
def episode_ends(
    rewards: np.ndarray, outcome: np.ndarray, act: np.ndarray, episodes: int, step_quota: int,
    books: tuple,
) -> tuple[int, int]:
    """Book-keeping after a step of the lanes in ``act``; returns (lanes to reset, lanes acting next).

    ``books`` is a `thesis_agents.runner.Books` (per-lane arrays, updated in place).

    A lane whose episode ended is restarted while it has learning episodes and steps left in
    the block (``played < episodes`` and ``steps < step_quota``), else it stops acting (waits
    for the other lanes). A lane that reaches ``step_quota`` steps in the middle of an episode
    stops there: the episode is cut, its steps count, it is not counted as played, and its
    last step was not terminal (its TD target bootstraps). ``outcomes`` (lanes, 4) counts the
    ended episodes by outcome code.
    """
    ep_return, ep_length, played, ret_sum = books.ep_return, books.ep_length, books.played, books.ret_sum
    steps, outcomes, terminal, restart, next_act = (
        books.steps, books.outcomes, books.terminal, books.restart, books.next_act
    )
    n_restart, n_next = 0, 0
    for i in range(act.shape[0]):
        terminal[i] = outcome[i] != 0
        restart[i] = False
        next_act[i] = act[i]
        if not act[i]:
            continue
        ep_return[i] += rewards[i]
        ep_length[i] += 1
        if terminal[i]:
            ret_sum[i] += ep_return[i]
            steps[i] += ep_length[i]
            ep_return[i], ep_length[i] = 0.0, 0
            outcomes[i, outcome[i]] += 1
            played[i] += 1
            if played[i] < episodes and steps[i] < step_quota:
                restart[i] = True
                n_restart += 1
            else:
                next_act[i] = False
        elif steps[i] + ep_length[i] >= step_quota:
            steps[i] += ep_length[i]
            ep_return[i], ep_length[i] = 0.0, 0
            next_act[i] = False
        if next_act[i]:
            n_next += 1
    return n_restart, n_next


@no_refcount
def linear_lockstep(
    values: tuple, step: tuple, explore: tuple, feats: tuple, state: tuple, books: tuple, scratch: tuple,
) -> bool:
    """After a step: next features, the TD update of ``step.act`` lanes, next actions of
    ``books.next_act`` lanes (into ``step.actions``); returns `select_actions`'s flag.

    The arguments are named tuples (`LinearValues`, `LockStep`, `Exploration`, the
    representation's `thesis_agents.features.FeatureTables`, the env's `leak_env.core.StateArrays`,
    a `thesis_agents.runner.Books`, `StepScratch`).
    """
    _features_rows(state.belief, state.pos, state.t, feats, scratch.g, step.x_next)
    linear_td(values, step.x, step.actions, scratch.rewards, books.terminal, step.x_next, step.act)
    _q_rows(values.weights, step.x_next, scratch.q)
    return select_actions(scratch.q, explore.uniforms, explore.cursor, explore.epsilon, books.next_act, step.actions)


DONE, SPENT = 1, 2
"""Flags returned by `linear_block_loop`: the block is over; some lane used up its uniforms."""


@no_refcount
def lanes_step(
    tables: tuple, state: tuple, books: tuple, episodes: int, step_quota: int, actions: np.ndarray,
    act: np.ndarray, rewards: np.ndarray, queues: tuple,
) -> int:
    """The env side of one lock-step: every lane's env step (`leak_env.kernels.step_queued_serial`),
    `episode_ends` and the resets it asks for; returns the number of lanes acting next.

    ``tables`` is the env's `leak_env.core.Tables`, ``state`` its `leak_env.core.StateArrays`,
    ``books`` a `thesis_agents.runner.Books`: named tuples of arrays, updated in place;
    ``queues`` the step's scratch (`leak_env.kernels.step_queues`).
    """
    s = state
    kernels.step_queued_serial(actions, rewards, s, tables, queues)
    n_restart, n_next = episode_ends(rewards, s.outcome, act, episodes, step_quota, books)
    if n_restart:
        kernels.reset_serial(books.restart, s, tables)
    return n_next


@nb.njit(cache=True)
def linear_block_loop(
    tables: tuple, state: tuple, books: tuple, episodes: int, step_quota: int, values: tuple,
    step: tuple, explore: tuple, feats: tuple,
) -> int:
    """The time steps of a linear learning block, until it is over or a lane needs uniforms.

    Per step, what ``thesis_agents.runner.generic_block`` does in Python: `lanes_step`, then
    `linear_lockstep`. The features and actions of the next step are left in ``step.x`` and
    ``step.actions``, the lanes that take it in ``step.act``, so a call after a refill carries
    on where this one stopped.

    Args:
        tables, state, books: see `lanes_step`.
        values: the lanes' `LinearValues`, updated in place.
        step: the `LockStep` carried between steps and calls.
        explore: the lanes' `Exploration` uniforms (``cursor`` advanced).
        feats: the representation's `thesis_agents.features.FeatureTables`.

    Returns:
        `DONE` and/or `SPENT` flags (refill the uniforms on `SPENT`, stop on `DONE`).
    """
    lanes, cells = step.actions.shape[0], tables.rows * tables.cols
    scratch = StepScratch(
        np.empty(lanes), kernels.step_queues(lanes, cells, tables.q.shape[0]), np.zeros(cells + 1),
        np.empty((lanes, N_ACTIONS)),
    )
    return _linear_steps(tables, state, books, episodes, step_quota, values, step, explore, feats, scratch)


@no_refcount
def _linear_steps(
    tables: tuple, state: tuple, books: tuple, episodes: int, step_quota: int, values: tuple,
    step: tuple, explore: tuple, feats: tuple, scratch: tuple,
) -> int:
    """`linear_block_loop`'s steps, uncounted, with the scratch it allocates."""
    x, x_next, act = step.x, step.x_next, step.act
    while True:
        n_next = lanes_step(
            tables, state, books, episodes, step_quota, step.actions, act, scratch.rewards, scratch.queues,
        )
        spent = linear_lockstep(values, step, explore, feats, state, books, scratch)
        for i in range(x.shape[0]):  # x[:] = x_next; act[:] = next_act (slice copies allocate)
            act[i] = books.next_act[i]
            for f in range(x.shape[1]):
                x[i, f] = x_next[i, f]
        flags = (0 if n_next else DONE) | (SPENT if spent else 0)
        if flags:
            return flags


GROW = 4
"""Flag returned by `tabular_block_loop`: the value store is full (grow it, call again)."""


@nb.njit(cache=True)
def mixed_radix(obs: np.ndarray, nvec: np.ndarray) -> np.ndarray:
    """(n, size) digits -> (n,) int64 codes, first digit most significant (Horner)."""
    out = np.empty(obs.shape[0], np.int64)
    for i in range(obs.shape[0]):
        code = 0
        for j in range(nvec.shape[0]):
            code = code * nvec[j] + obs[i, j]
        out[i] = code
    return out


@nb.njit(cache=True)
def mixed_radix_decode(codes: np.ndarray, nvec: np.ndarray) -> np.ndarray:
    """The inverse of `mixed_radix`: (n,) codes -> (n, size) int64 digits."""
    out = np.empty((codes.shape[0], nvec.shape[0]), np.int64)
    for i in range(codes.shape[0]):
        code = codes[i]
        for j in range(nvec.shape[0] - 1, -1, -1):
            out[i, j] = code % nvec[j]
            code //= nvec[j]
    return out


@nb.njit(cache=True, inline="always")
def _table_row(
    index: dict, lane: int, code: int, insert: bool, used: np.ndarray, entries: np.ndarray
) -> int:
    row = index.get((lane, code), -1)
    if row >= 0:
        return row
    if not insert:
        return 0
    row = used[0]
    used[0] += 1
    index[(lane, code)] = row
    entries[lane] += 1
    return row


@nb.njit(cache=True)
def table_rows(
    index: dict, lanes: np.ndarray, codes: np.ndarray, insert: np.ndarray, used: np.ndarray,
    entries: np.ndarray, out: np.ndarray,
) -> None:
    """Rows of ``(lanes[i], codes[i])`` in ``index`` (see `thesis_agents.tabular.TabularQ`).

    A missing state gets the next free row (``used``, advanced) where ``insert[i]``, else
    row 0; ``entries`` counts the states per lane. The store must have room for every insert.
    """
    for i in range(codes.shape[0]):
        out[i] = _table_row(index, lanes[i], codes[i], insert[i], used, entries)


@nb.njit(cache=True)
def tabular_block_loop(
    tables: tuple, state: tuple, books: tuple, episodes: int, step_quota: int, values: np.ndarray,
    index: dict, used: np.ndarray, entries: np.ndarray, rows: np.ndarray, k: int,
    actions: np.ndarray, act: np.ndarray, uniforms: np.ndarray, cursor: np.ndarray, epsilon: float,
    gamma: float, alpha: float,
) -> int:
    """`linear_block_loop` for the tabular learner on ``bins_k``.

    Per step: `lanes_step`, the next states' rows (the ``bins_k``
    observation ``(y, x, min(floor(P * k), k - 1), ...)`` coded by `mixed_radix`, inserted for
    the lanes that act next), `tabular_td` and `select_actions`. ``rows`` holds the current
    states' rows between calls.

    Returns:
        `DONE`, `SPENT` and/or `GROW` flags; on `GROW` nothing of the step was done.
    """
    lanes = actions.shape[0]
    cols, cells = tables.cols, tables.rows * tables.cols
    pos, belief, next_act = state.pos, state.belief, books.next_act
    rewards = np.empty(lanes)
    rows_next = np.empty(lanes, np.int64)
    q = np.empty((lanes, N_ACTIONS))
    queues = kernels.step_queues(lanes, cells, tables.q.shape[0])
    while True:
        if used[0] + lanes > values.shape[0]:
            return GROW
        n_next = lanes_step(tables, state, books, episodes, step_quota, actions, act, rewards, queues)
        for i in range(lanes):
            code = pos[i, 0] * cols + pos[i, 1]
            for c in range(cells):
                code = code * k + min(int(math.floor(belief[i, c] * k)), k - 1)
            rows_next[i] = _table_row(index, i, code, next_act[i], used, entries)
        tabular_td(values, rows, actions, rewards, books.terminal, rows_next, act, gamma, alpha)
        for i in range(lanes):
            for a in range(N_ACTIONS):
                q[i, a] = values[rows_next[i], a]
        spent = select_actions(q, uniforms, cursor, epsilon, next_act, actions)
        rows[:] = rows_next
        act[:] = next_act
        flags = (0 if n_next else DONE) | (SPENT if spent else 0)
        if flags:
            return flags


@nb.njit(cache=True)
def linear_test_loop(
    tables: tuple, state: tuple, weights: np.ndarray, n_seeds: int, feats: tuple,
    uniforms: np.ndarray, used: np.ndarray, ret: np.ndarray, length: np.ndarray,
    sense: np.ndarray, move: np.ndarray,
) -> None:
    """Greedy test episodes of every lane's linear learner on a `leak_env.evaluation.bank_state` batch.

    What `leak_env.evaluation.evaluate_many` does with the lanes' `LinearQAgent`s, compiled:
    per time step each lane's running episodes, in bank order, take a greedy action (ties
    broken by the third of three uniforms per decision, ``uniforms[lane, used[lane]]``, as
    `thesis_agents.policy.epsilon_greedy` draws them) and step; finished episodes stop.

    Args:
        tables, state: the env's `leak_env.core.Tables` and the bank's `leak_env.core.StateArrays`.
        weights: (lanes, 6, F); env ``b`` of the batch belongs to lane ``b // n_seeds``.
        feats: the representation's `thesis_agents.features.FeatureTables`.
        uniforms: (lanes, K, 3) each lane's next uniforms; ``used`` (lanes,) counts the
            decisions taken (K must cover them: ``n_seeds * max_steps``).
        ret, length, sense, move: (batch,) per-episode totals, accumulated in place.
    """
    batch, cells = state.belief.shape
    _linear_test_steps(
        tables, state, weights, n_seeds, feats, uniforms, used, ret, length, sense, move,
        np.zeros(cells + 1), np.empty(weights.shape[2]), np.empty(N_ACTIONS),
        kernels.belief_queues(1, cells, tables.q.shape[0]), np.ones(batch, np.bool_),
        np.zeros(batch, np.int64), np.empty(batch),
    )


@no_refcount
def _linear_test_steps(
    tables: tuple, state: tuple, weights: np.ndarray, n_seeds: int, feats: tuple,
    uniforms: np.ndarray, used: np.ndarray, ret: np.ndarray, length: np.ndarray,
    sense: np.ndarray, move: np.ndarray, g: np.ndarray, x: np.ndarray, q: np.ndarray,
    queues: tuple, running: np.ndarray, actions: np.ndarray, rewards: np.ndarray,
) -> None:
    """`linear_test_loop`'s steps, uncounted, with the scratch it allocates (``running`` all True).

    Per time step: every running episode's greedy action in bank order, then one step of the
    batch through `leak_env.kernels.step_queued_serial` (one queue: the envs in bank order; its
    ended envs left as they are), the kernel the learning steps call with the same types, so it
    is compiled once: a copy of the env's step of its own here took a fifth of a cold study's
    compile time (docs/performance.md).
    """
    s = state
    batch = s.belief.shape[0]
    n_running = batch
    while n_running:
        for b in range(batch):
            if running[b]:
                lane = b // n_seeds
                _features_row(s.belief[b], s.pos[b], s.t[b], feats, g, x)
                _q_row(weights[lane], x, q)
                actions[b] = _greedy(q, uniforms[lane, used[lane], 2])
                used[lane] += 1
        # Every belief of this time step is flushed before the next one's features read them.
        kernels.step_queued_serial(actions, rewards, s, tables, queues)
        for b in range(batch):
            if running[b]:
                action = actions[b]
                ret[b] += rewards[b]
                length[b] += 1
                sense[b] += action == SENSE
                move[b] += action < SENSE  # the four moves come first
                if s.outcome[b] != 0:
                    running[b] = False
                    n_running -= 1
