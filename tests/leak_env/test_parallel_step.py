"""The parallel env-step kernel (batches of `leak_env.kernels.PARALLEL_MIN_BATCH` envs and more,
on numba's thread pool) against the serial one: same state, field for field, call after call."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from leak_env import core, kernels
from leak_env.core import make_tables
from leak_env.model import SCENARIOS, ModelParams


@pytest.mark.parametrize(
    ("side", "scenario", "latents"),
    [(5, "corr_corr", "episode"), (10, "wrong_soft", "episode"), (5, "corr_soft", "step")],
)
def test_parallel_step_equals_serial_step_and_repeats(side, scenario, latents):
    """A thread-dependent result (a race on per-chunk scratch) shows as a parallel step that
    differs from the serial one or from itself; reports, aborts and resets included."""
    tables = make_tables(ModelParams(dpn=SCENARIOS[scenario], max_steps=30, latents=latents), side, side)
    batch = 256
    assert batch >= kernels.PARALLEL_MIN_BATCH
    state = core.BatchState.empty(batch, side, side)
    rng = np.random.default_rng(side)
    state.root_key[:] = rng.integers(0, 2**63, batch, dtype=np.uint64)
    core.reset(tables, state, np.ones(batch, np.bool_))
    for _ in range(40):
        actions = rng.choice(6, size=batch, p=[0.19] * 5 + [0.05])
        serial = copy.deepcopy(state)
        want = np.empty(batch)
        kernels.step_serial(actions, want, serial.arrays(), tables)
        for _repeat in range(3):
            parallel = copy.deepcopy(state)
            rewards = core.step(tables, parallel, actions)  # batch >= PARALLEL_MIN_BATCH
            assert np.array_equal(rewards, want)
            for name in vars(state):
                assert np.array_equal(getattr(parallel, name), getattr(serial, name), equal_nan=True), name
        state = serial
        done = state.outcome != 0
        expected = copy.deepcopy(state)
        kernels.reset_serial(done, expected.arrays(), tables)
        core.reset(tables, state, done)  # the parallel reset
        for name in vars(state):
            assert np.array_equal(getattr(state, name), getattr(expected, name)), name


@pytest.mark.parametrize("batch", [3, 2 * kernels.PARALLEL_MIN_BATCH])
def test_a_step_leaves_an_ended_env_as_it_ended(batch):
    """Test banks and learning lanes step batches whose envs end at different steps: an ended env
    (a report, an abort) keeps its outcome, declared cell, belief and readings, reward 0, while
    each other env steps as it does in a batch of its own."""
    tables = make_tables(ModelParams(dpn=SCENARIOS["corr_corr"], max_steps=4), 3, 3)
    state = core.BatchState.empty(batch, 3, 3)
    state.root_key[:] = np.arange(batch, dtype=np.uint64) + 7
    core.reset(tables, state, np.ones(batch, np.bool_))
    first = np.full(batch, 4)
    first[0] = 5  # env 0 reports at once; the others sense into the abort at their fourth step
    core.step(tables, state, first)
    ended = copy.deepcopy(state)
    assert ended.outcome[0] != 0 and (ended.outcome[1:] == 0).all()
    alone = [state.take(np.array([b])) for b in range(batch)]
    for step in range(4):
        rewards = core.step(tables, state, np.full(batch, 4))
        assert rewards[0] == 0.0
        for b in (1, batch - 1):
            assert rewards[b] == core.step(tables, alone[b], np.array([4]))[0] == (-2001.0 if step == 2 else
                                                                                  0.0 if step == 3 else -1.0)
            for name in vars(state):
                assert np.array_equal(getattr(state, name)[b], getattr(alone[b], name)[0]), name
        for name in vars(state):
            assert np.array_equal(getattr(state, name)[0], getattr(ended, name)[0]), name
    assert (state.outcome != 0).all()
