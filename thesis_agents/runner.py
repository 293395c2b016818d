"""The thesis's protocol (Section 7): learning blocks alternating with greedy test blocks.

`run_lanes` runs R independent learners (one per run seed) in lock-step lanes over the batched
core: per time step, one ``core.step`` for all lanes and, for the linear learner, two compiled
calls (book-keeping; features, TD update and next actions, see `thesis_agents.features`); the
tabular learner reads the env's ``bins_k`` representation and its dicts instead.

Design: a lane that has played its block's learning episodes waits (it is masked: it takes a
harmless report on its finished episode and learns nothing) until every lane has; then all
lanes take their test block together in one `leak_env.evaluation.evaluate_many` batch. A
lane's random streams, arithmetic and test episodes do not depend on the other lanes, so its
rows equal those of ``run(config, env_kwargs, seed)`` alone, except for ``wall_s``.

Random streams of run seed ``s``: ``SeedSequence(s).spawn(3)`` gives the root key of the
learning episodes (episode ``e`` of the run is episode ``e`` of that key), the exploration
generator and the test tie-break generator. Test episode ``j`` of every block is an env
reset with seed ``protocol.test_seeds()[j]``, the same for every agent and run.

Learning episodes use the same env as test episodes, so they too end by the abort at
``max_steps`` (a terminal step: no bootstrapping through it, SPEC.md section 5). With
``epsilon = 0.05`` a random report comes every ~120 steps, so learning episodes almost never
reach ``max_steps = 1000`` and the abort penalty is almost never seen while learning.
``AgentConfig.learning_max_steps`` (beyond the thesis) gives the learning episodes a deadline
of their own: they abort after that many steps, with the same penalty, so that waiting is
punished where it is learned; test episodes keep ``max_steps``.

Nothing here writes files: the generators yield rows (dicts), the study layer stores them.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import Any, NamedTuple

import numba
import numpy as np
from gymnasium import spaces

from leak_env import core
from leak_env.env import LeakDetectionEnv, with_deadline
from leak_env.evaluation import bank_rows, bank_state, evaluate_many, report_adjustment
from thesis_agents import _kernels
from thesis_agents.config import SET_A, UNLIMITED, AgentConfig, Protocol
from thesis_agents.features import FeatureTables, feature_tables
from thesis_agents.linear import LinearQ
from thesis_agents.policy import LaneUniforms
from thesis_agents.tabular import TabularQ

ValueFunction = LinearQ | TabularQ


def lane_streams(seed: int) -> tuple[np.uint64, np.random.Generator, np.random.Generator]:
    """Run seed -> (learning root key, exploration generator, test tie-break generator)."""
    env_seq, explore_seq, test_seq = np.random.SeedSequence(seed).spawn(3)
    root = env_seq.generate_state(1, dtype=np.uint64)[0]
    return root, np.random.default_rng(explore_seq), np.random.default_rng(test_seq)


def make_values(config: AgentConfig, env: LeakDetectionEnv, lanes: int) -> ValueFunction:
    """The learner of ``config`` for the env's representation, with ``lanes`` lanes."""
    rep = env.representation
    discrete = isinstance(rep.space, spaces.MultiDiscrete)
    if config.learner == "tabular":
        if not discrete:
            raise ValueError(f"the tabular learner needs a bins_<k> representation; got {rep.name!r}")
        return TabularQ(lanes, config, rep.name, rep.space.nvec)
    if discrete:
        raise ValueError(f"the linear learner needs a continuous representation; got {rep.name!r}")
    return LinearQ(rep.size, lanes, config, rep.name)


def learn_block(
    env: LeakDetectionEnv,
    values: ValueFunction,
    state: core.BatchState,
    explore: LaneUniforms,
    episodes: int,
    step_quota: int = UNLIMITED,
) -> Books:
    """Play ``episodes`` epsilon-greedy learning episodes in every lane, learning from each step.

    With a ``step_quota``, a lane also stops after that many env steps, in the middle of an
    episode if need be (see `_kernels.episode_ends`).

    Both learners take a compiled path (`linear_block`, `tabular_block`); `generic_block`,
    which reads the env's representation each step, is the reference they are tested against.

    Returns:
        The block's per-lane book-keeping: returns, env-steps, outcomes.
    """
    lanes = state.t.shape[0]
    if episodes == 0 or step_quota == 0:
        return Books.zeros(lanes)
    if isinstance(values, LinearQ):
        tables = feature_tables(env.representation, env.rows, env.cols)
        if tables is not None:
            return linear_block(env, values, tables, state, explore, episodes, step_quota)
    if isinstance(values, TabularQ):
        return tabular_block(env, values, state, explore, episodes, step_quota)
    return generic_block(env, values, state, explore, episodes, step_quota)


def generic_block(
    env: LeakDetectionEnv, values: ValueFunction, state: core.BatchState, explore: LaneUniforms,
    episodes: int, step_quota: int = UNLIMITED,
) -> Books:
    """`learn_block` through the env's representation and the learner's own methods."""
    tables, rep, epsilon = env.tables, env.representation, values.config.epsilon
    lanes = state.t.shape[0]
    books = Books.zeros(lanes)
    act = np.ones(lanes, np.bool_)
    core.reset(tables, state, act)
    x = values.encode(rep.observe(state), act)
    actions = np.empty(lanes, np.int64)
    explore.select(values.q_values(x), epsilon, act, actions)
    while True:
        rewards = core.step(tables, state, actions)
        n_restart, n_next = books.after_step(rewards, state, act, episodes, step_quota)
        if n_restart:
            core.reset(tables, state, books.restart)
        # Terminal lanes bootstrap from nothing, so a restarted lane's new first state can
        # share this representation call with the others' next states.
        x_next = values.encode(rep.observe(state), books.next_act)
        values.td_update(x, actions, rewards, books.terminal, x_next, act)
        if not n_next:
            return books
        explore.select(values.q_values(x_next), epsilon, books.next_act, actions)
        x, act = x_next, books.next_act.copy()


def linear_block(
    env: LeakDetectionEnv, values: LinearQ, feats: FeatureTables, state: core.BatchState,
    explore: LaneUniforms, episodes: int, step_quota: int = UNLIMITED,
) -> Books:
    """`learn_block` for the linear learner: the time steps run in `_kernels.linear_block_loop`.

    Features, TD update and action choice of all lanes happen there, with the same arithmetic
    as `generic_block` (tested); Python only redraws the lanes' uniforms between calls.
    """
    tables, cfg = env.tables, values.config
    lanes = state.t.shape[0]
    books = Books.zeros(lanes)
    act = np.ones(lanes, np.bool_)
    core.reset(tables, state, act)
    x, x_next = np.empty((lanes, feats.size)), np.empty((lanes, feats.size))
    _kernels.features(state.belief, state.pos, state.t, feats, x)
    actions = np.empty(lanes, np.int64)
    explore.select(values.q_values(x), cfg.epsilon, act, actions)
    arrays, step = state.arrays(), _kernels.LockStep(x, x_next, actions, act)
    draws = _kernels.Exploration(explore.uniforms, explore.cursor, cfg.epsilon)  # refill writes in place
    while True:
        flags = _kernels.linear_block_loop(
            tables, arrays, books, episodes, step_quota, values.arrays(), step, draws, feats,
        )
        if flags & _kernels.SPENT:
            explore.refill()
        if flags & _kernels.DONE:
            return books


def tabular_block(
    env: LeakDetectionEnv, values: TabularQ, state: core.BatchState, explore: LaneUniforms,
    episodes: int, step_quota: int = UNLIMITED,
) -> Books:
    """`learn_block` for the tabular learner: the time steps run in `_kernels.tabular_block_loop`."""
    tables, cfg = env.tables, values.config
    lanes = state.t.shape[0]
    books = Books.zeros(lanes)
    act = np.ones(lanes, np.bool_)
    core.reset(tables, state, act)
    rows = values.encode(env.representation.observe(state), act)
    actions = np.empty(lanes, np.int64)
    explore.select(values.q_values(rows), cfg.epsilon, act, actions)
    while True:
        flags = _kernels.tabular_block_loop(
            tables, state.arrays(), books, episodes, step_quota, values.values, values.index,
            values.used, values.entries_per_lane, rows, env.representation.k, actions, act,
            explore.uniforms, explore.cursor, cfg.epsilon, cfg.gamma, cfg.alpha,
        )
        if flags & _kernels.GROW:
            values.reserve(lanes)
            continue
        if flags & _kernels.SPENT:
            explore.refill()
        if flags & _kernels.DONE:
            return books


def linear_test_block(
    env: LeakDetectionEnv, values: LinearQ, feats: FeatureTables, rngs: Sequence[np.random.Generator],
    seeds: Sequence[int],
) -> list[list[dict[str, Any]]]:
    """`evaluate_many` of the lanes' greedy `LinearQAgent`s, in `_kernels.linear_test_loop`.

    The same rows, and the same draws from each lane's tie-break generator ``rngs[i]`` (it is
    left exactly where `evaluate_many` would leave it), as the Python path (tested).
    """
    tables, lanes, n = env.tables, len(rngs), len(seeds)
    state = bank_state(tables, seeds, lanes)
    leak = state.leak.copy()
    saved = [rng.bit_generator.state for rng in rngs]
    uniforms = np.stack([rng.random((n * tables.max_steps, 3)) for rng in rngs])
    used = np.zeros(lanes, np.int64)
    ret, length = np.zeros(lanes * n), np.zeros(lanes * n, np.int64)
    sense, move = np.zeros(lanes * n, np.int64), np.zeros(lanes * n, np.int64)
    _kernels.linear_test_loop(
        tables, state.arrays(), values.weights, n, feats, uniforms, used, ret, length, sense, move,
    )
    for rng, before, decisions in zip(rngs, saved, used.tolist(), strict=True):
        rng.bit_generator.state = before
        rng.random((decisions, 3))  # advance by exactly the draws used
    expected = ret + report_adjustment(env.params, tables, state, np.ones(ret.size, np.bool_))  # every episode ended
    return bank_rows(tables, seeds, ret, length, state.outcome, sense, move, state.declared, leak, expected)


class Books(NamedTuple):
    """Per-lane episode book-keeping of a learning block (see `_kernels.episode_ends`).

    A named tuple of arrays, updated in place, so compiled code takes it as one argument.
    """

    ep_return: np.ndarray  # (lanes,) float64 return of the running episode
    ep_length: np.ndarray  # (lanes,) int64 its steps so far
    played: np.ndarray  # (lanes,) int64 episodes finished in this block
    ret_sum: np.ndarray  # (lanes,) float64 summed returns of those episodes
    steps: np.ndarray  # (lanes,) int64 env-steps of this block (cut episodes included)
    outcomes: np.ndarray  # (lanes, 4) int64 finished episodes by core.OUTCOMES code
    terminal: np.ndarray  # (lanes,) bool the last step ended the episode
    restart: np.ndarray  # (lanes,) bool reset before the next step
    next_act: np.ndarray  # (lanes,) bool lanes that take the next step

    @classmethod
    def zeros(cls, lanes: int) -> Books:
        """Fresh book-keeping for ``lanes`` lanes."""
        return cls(
            ep_return=np.zeros(lanes), ep_length=np.zeros(lanes, np.int64),
            played=np.zeros(lanes, np.int64), ret_sum=np.zeros(lanes),
            steps=np.zeros(lanes, np.int64), outcomes=np.zeros((lanes, 4), np.int64),
            terminal=np.zeros(lanes, np.bool_), restart=np.zeros(lanes, np.bool_),
            next_act=np.zeros(lanes, np.bool_),
        )

    def after_step(
        self, rewards: np.ndarray, state: core.BatchState, act: np.ndarray, episodes: int,
        step_quota: int,
    ) -> tuple[int, int]:
        """Account for one step; returns (lanes to reset, lanes acting next)."""
        return _kernels.episode_ends(rewards, state.outcome, act, episodes, step_quota, self)


def run_lanes(
    config: AgentConfig,
    env_kwargs: Mapping[str, Any],
    seeds: Sequence[int],
    protocol: Protocol = SET_A,
    threads: int = 1,
    after_block: Callable[[int, list[Any]], None] | None = None,
) -> Iterator[dict[str, Any]]:
    """Run one thesis run per seed, batched in lanes; yield its rows as they are produced.

    Args:
        config: the learner and its hyper-parameters.
        env_kwargs: `LeakDetectionEnv` arguments (rows, cols, scenario, representation,
            max_steps, ...), for learning and test episodes alike.
        seeds: the run seeds, one lane each.
        protocol: block sizes and the test bank.
        threads: numba threads of the env kernels during learning and test blocks
            (restored after each). 1 by default: a lock-step batch of a few lanes gains little from
            threads, and on a busy 2-core machine a parallel kernel waits for a descheduled
            worker (measured: 1 ms instead of 8 us per step of a 2x2 batch).
        after_block: called as ``after_block(block, agents)`` after each learning block,
            before its test block, with one predictor per lane (e.g. to ``save`` them); the
            agents read the learners' live values.

    Yields:
        After each learning block, one ``kind="learning"`` row per lane (``episodes``,
        ``steps``, ``mean_return``, and ``correct``/``wrong``/``aborted`` episode counts of
        the block, ``wall_s`` of the whole batch's block, ``table_entries`` or
        ``weight_norm``), then ``kind="test"`` rows, one per lane and test episode (the
        `leak_env.evaluation.ROW_KEYS`). Every row carries ``agent``,
        ``representation``, ``rows``, ``cols``, ``scenario``, ``gamma``, ``run_seed``,
        ``block`` (1-based; 0 for ``test_at_start``), ``learning_episodes`` and
        ``learning_steps`` (totals so far). With ``protocol.final_test_episodes``, last, the
        final bank's ``kind="test"`` rows of every lane, with ``bank="final"`` and the last block.
    """
    env = LeakDetectionEnv(**env_kwargs)
    learn_env = env
    if config.learning_max_steps:
        if config.learning_max_steps > env.params.max_steps:
            raise ValueError(f"learning_max_steps must lie in [1, max_steps = {env.params.max_steps}] (0: none); "
                             f"got {config.learning_max_steps}")
        learn_env = LeakDetectionEnv(**with_deadline(env_kwargs, config.learning_max_steps))
    seeds = [int(s) for s in seeds]
    lanes = len(seeds)
    values = make_values(config, env, lanes)
    streams = [lane_streams(s) for s in seeds]
    state = core.BatchState.empty(lanes, env.rows, env.cols)
    state.root_key[:] = [root for root, _, _ in streams]
    explore = LaneUniforms([rng for _, rng, _ in streams])
    agents = [values.agent(i, test_rng) for i, (_, _, test_rng) in enumerate(streams)]
    test_seeds = protocol.test_seeds()
    common = {
        "agent": config.learner, "representation": env.representation.name, "rows": env.rows,
        "cols": env.cols, "scenario": env.params.dpn.name, "gamma": config.gamma,
    }
    total_eps, total_steps = np.zeros(lanes, np.int64), np.zeros(lanes, np.int64)

    def lane_info(i: int, block: int) -> dict[str, Any]:
        return {
            **common, "run_seed": seeds[i], "block": block,
            "learning_episodes": int(total_eps[i]), "learning_steps": int(total_steps[i]),
        }

    feats = feature_tables(env.representation, env.rows, env.cols) if isinstance(values, LinearQ) else None

    def test_rows(block: int, bank: list[int] = test_seeds, extra: dict[str, Any] | None = None,
                  ) -> Iterator[dict[str, Any]]:
        if not bank:
            return
        with _numba_threads(threads):
            if feats is None:
                results = evaluate_many(agents, env_kwargs, bank)
            else:
                results = linear_test_block(env, values, feats, [a.rng for a in agents], bank)
        for i, rows in enumerate(results):
            info = {**lane_info(i, block), **(extra or {})}
            for row in rows:
                yield {"kind": "test", **info, **row}

    if protocol.test_at_start:
        yield from test_rows(0)
    size_key = "table_entries" if isinstance(values, TabularQ) else "weight_norm"
    for block, (episodes, step_quota) in enumerate(protocol.quotas, start=1):
        start = time.perf_counter()
        with _numba_threads(threads):
            books = learn_block(learn_env, values, state, explore, episodes, step_quota)
        wall = time.perf_counter() - start
        total_eps += books.played
        total_steps += books.steps
        size = values.size()
        for i in range(lanes):
            correct, wrong, aborted = books.outcomes[i, 1:].tolist()
            played = int(books.played[i])
            yield {
                "kind": "learning", **lane_info(i, block), "episodes": played,
                "steps": int(books.steps[i]),
                "mean_return": float(books.ret_sum[i] / played) if played else None,
                "correct": correct, "wrong": wrong, "aborted": aborted, "wall_s": wall,
                size_key: size[i].item(),
            }
        if after_block is not None:
            after_block(block, agents)
        yield from test_rows(block)
    if protocol.final_test_episodes:
        yield from test_rows(len(protocol.quotas), protocol.final_seeds(), {"bank": "final"})


def run(
    config: AgentConfig, env_kwargs: Mapping[str, Any], seed: int, protocol: Protocol = SET_A,
    threads: int = 1,
) -> Iterator[dict[str, Any]]:
    """One thesis run: `run_lanes` with a single lane."""
    return run_lanes(config, env_kwargs, [seed], protocol, threads)


@contextlib.contextmanager
def _numba_threads(threads: int) -> Iterator[None]:
    before = numba.get_num_threads()
    numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))
    try:
        yield
    finally:
        numba.set_num_threads(before)
