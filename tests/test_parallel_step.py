"""The parallel env-step kernel (batches of `leak_env.kernels.PARALLEL_MIN_BATCH` envs and more,
on numba's thread pool) against the serial one: same state, field for field, call after call."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from leak_env import core, kernels
from leak_env.core import make_tables
from leak_env.model import SCENARIOS, ModelParams


@pytest.mark.parametrize(("side", "scenario"), [(5, "corr_corr"), (10, "wrong_soft")])
def test_parallel_step_equals_serial_step_and_repeats(side, scenario):
    """A thread-dependent result (a race on per-chunk scratch) shows as a parallel step that
    differs from the serial one or from itself; reports, aborts and resets included."""
    tables = make_tables(ModelParams(dpn=SCENARIOS[scenario], max_steps=30), side, side)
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
        kernels.step_serial(
            actions, serial.ep_key, serial.pos, serial.t, serial.leak, serial.latent,
            serial.counts, serial.llr, serial.belief, serial.outcome, serial.declared, want,
            tables.rows, tables.cols, tables.max_steps, tables.reward_table, tables.nature_cdf,
            tables.sensor_params, tables.llr_lookup, tables.q, tables.log_q, tables.log_1mq,
            tables.index,
        )
        for _repeat in range(3):
            parallel = copy.deepcopy(state)
            rewards = core.step(tables, parallel, actions)  # batch >= PARALLEL_MIN_BATCH
            assert np.array_equal(rewards, want)
            for name in vars(state):
                assert np.array_equal(getattr(parallel, name), getattr(serial, name), equal_nan=True), name
        state = serial
        core.reset(tables, state, state.outcome != 0)
