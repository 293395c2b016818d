"""The grouped leak belief (`leak_env.kernels.belief_group`, eight envs side by side):
bit-identical to the one-env kernel. The parallel step that uses it: `test_parallel_step`."""

from __future__ import annotations

import numba as nb
import numpy as np
import pytest

from leak_env import kernels, simd
from leak_env.core import make_tables
from leak_env.model import ModelParams


@nb.njit
def _one_by_one(lam, q, log_q, log_1mq, index):  # noqa: ANN001, ANN202
    out = np.empty_like(lam)
    factor = kernels.belief_scratch(lam.shape[1], q.shape[0])
    for b in range(lam.shape[0]):
        kernels._belief_one(lam[b], q, log_q, log_1mq, index, factor, out[b])
    return out


@nb.njit
def _queued(lam, q, log_q, log_1mq, index):  # noqa: ANN001, ANN202
    """Every env through `queue_belief` (product-range ones in groups), then a flush."""
    out = np.full_like(lam, np.nan)
    queue = kernels.queue_at(kernels.belief_queues(1, lam.shape[1], q.shape[0]), 0)
    for b in range(lam.shape[0]):
        kernels.next_lam(queue)[:] = lam[b]
        kernels.queue_belief(b, queue, q, log_q, log_1mq, index, out)
    kernels.flush_beliefs(queue, q, log_q, log_1mq, index, out)
    return out


@nb.njit
def _grouped(lam, q, index, width):  # noqa: ANN001, ANN202
    """`belief_group` in lanes of ``width`` on runs of up to ``width`` envs (all in product range)."""
    nb.literally(width)
    out = np.full_like(lam, np.nan)
    cells = lam.shape[1]
    raw = np.empty(kernels.group_scratch_size(cells, q.shape[0]) + kernels.GROUP - 1)
    scratch = simd.aligned(raw, kernels.group_scratch_size(cells, q.shape[0]))
    group = np.empty((kernels.GROUP, cells))
    members = np.arange(lam.shape[0])
    for start in range(0, lam.shape[0], width):
        count = min(width, lam.shape[0] - start)
        group[:count] = lam[start : start + count]
        kernels.belief_group(group, members[start:], count, q, index, scratch, out, simd.splat(1.0, width))
    return out


@pytest.mark.parametrize(("rows", "cols"), [(1, 2), (3, 3), (3, 7), (5, 5), (10, 10)])
@pytest.mark.parametrize("envs", [1, 5, 8, 13])
@pytest.mark.parametrize("width", simd.WIDTHS)
def test_group_is_bit_identical_to_the_one_env_kernel(rows, cols, envs, width):
    """Any grid (the step uses groups from `GROUP_MIN_CELLS` cells), lanes of every width,
    full and partial groups."""
    tables = make_tables(ModelParams(p=0.8, rho=0.4), rows, cols)
    cells = rows * cols
    rng = np.random.default_rng(rows * 31 + cols + envs)
    lam = rng.uniform(-1, 1, (envs, cells)) * rng.choice([1e-3, 1.0, 4.0, 590.0 / cells], size=envs)[:, None]
    assert all(kernels.in_product_range(row) for row in lam)
    want = _one_by_one(lam, tables.q, tables.log_q, tables.log_1mq, tables.index)
    assert np.array_equal(_grouped(lam, tables.q, tables.index, width), want)


@pytest.mark.parametrize(("rows", "cols"), [(3, 7), (6, 6), (4, 13), (10, 10)])
@pytest.mark.parametrize("envs", [1, 3, 8, 10, 11, 13, 21])
def test_queued_beliefs_are_bit_identical_to_the_one_env_kernel(rows, cols, envs):
    """Full and partial groups (``envs`` is not a multiple of 8; the rest in lanes of 8, 4 or 2,
    or alone), with some envs outside product range (they take the log-space path alone)."""
    tables = make_tables(ModelParams(p=0.9, rho=0.3), rows, cols)
    rng = np.random.default_rng(rows * 100 + envs)
    cells = rows * cols
    # Product range needs sum |lambda| <= 600: scales from tiny to just under and over it.
    scale = rng.choice([1e-3, 1.0, 5.0, 590.0 / cells, 700.0 / cells], size=envs)
    lam = rng.uniform(-1, 1, (envs, cells)) * scale[:, None]
    lam[rng.random(envs) < 0.2, 0] = 650.0  # one saturated cell
    outside = [not kernels.in_product_range(row) for row in lam]
    want = _one_by_one(lam, tables.q, tables.log_q, tables.log_1mq, tables.index)
    got = _queued(lam, tables.q, tables.log_q, tables.log_1mq, tables.index)
    assert np.array_equal(got, want), f"envs outside product range: {outside}"
    assert np.allclose(want.sum(axis=1), 1.0)


def test_in_product_range_by_hand():
    assert kernels.in_product_range(np.array([300.0, -300.0]))
    assert not kernels.in_product_range(np.array([300.0, -300.5]))
    assert not kernels.in_product_range(np.array([601.0, 0.0]))
    assert not kernels.in_product_range(np.array([np.nan, 0.0]))
