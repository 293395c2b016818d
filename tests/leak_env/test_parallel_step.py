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
