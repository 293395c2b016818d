"""`leak_env.libm`: glibc's exp and log2 repeated in compiled code, equal to the library bit for bit.

The reference is the library itself (``math.exp`` and ``np.log2`` in compiled code call glibc),
so these tests need the build `leak_env.libm` repeats: glibc 2.28 or later on an x86-64 CPU
with FMA, the machines this project's results come from. Elsewhere they are skipped.
"""

from __future__ import annotations

import math
import platform

import numba as nb
import numpy as np
import pytest

from leak_env import libm


def _fma_glibc() -> bool:
    if platform.system() != "Linux" or platform.machine() != "x86_64":
        return False
    name, version = platform.libc_ver()
    if name != "glibc" or tuple(int(v) for v in version.split(".")[:2]) < (2, 28):
        return False
    try:
        with open("/proc/cpuinfo") as f:
            flags = next((line for line in f if line.startswith("flags")), "")
    except OSError:
        return False
    return " fma " in f" {flags.split(':', 1)[-1].strip()} "


pytestmark = pytest.mark.skipif(not _fma_glibc(), reason="compares with glibc's x86-64 FMA build")


@nb.njit
def _apply(x, which):  # noqa: ANN001, ANN202
    """``which``: 0 `libm.exp`, 1 `libm.log2`, 2 the library's exp, 3 its log2, 4 `libm.log2_regular`."""
    out = np.empty_like(x)
    for i in range(x.shape[0]):
        if which == 0:
            out[i] = libm.exp(x[i])
        elif which == 1:
            out[i] = libm.log2(x[i])
        elif which == 2:
            out[i] = math.exp(x[i])
        elif which == 3:
            out[i] = np.log2(x[i])
        else:
            out[i] = libm.log2_regular(x[i])
    return out


def _neighbours(points: list[float], k: int = 3) -> np.ndarray:
    """Each point and its ``k`` nearest float64 neighbours on either side."""
    out = []
    for p in points:
        lo = hi = p
        out.append(p)
        for _ in range(k):
            lo, hi = np.nextafter(lo, -np.inf), np.nextafter(hi, np.inf)
            out += [lo, hi]
    return np.array(out)


def _assert_same_bits(x: np.ndarray, which: int) -> None:
    ours, library = _apply(x, which), _apply(x, which + 2)
    same = (ours.view(np.uint64) == library.view(np.uint64)) | (np.isnan(ours) & np.isnan(library))
    bad = np.flatnonzero(~same)
    assert bad.size == 0, f"{bad.size} of {x.size} differ, e.g. x = {x[bad[:3]].tolist()}"


SPECIAL = [0.0, -0.0, np.inf, -np.inf, np.nan, 5e-324, -5e-324, 2.2250738585072014e-308, 1.0, -1.0, 2.0, 0.5]


def test_exp_equals_the_library_on_every_path():
    rng = np.random.default_rng(0)
    x = np.concatenate([
        rng.uniform(-1.0, 1.0, 1_000_000),  # the belief's typical log-odds
        rng.uniform(-750.0, 750.0, 1_000_000),  # main path, the range limits and beyond
        rng.uniform(-1e-15, 1e-15, 100_000),  # |x| < 2**-54: the library's own path
        np.ldexp(rng.uniform(-2.0, 2.0, 200_000), rng.integers(-80, 10, 200_000)),  # every scale
        _neighbours([2.0**-54, -(2.0**-54), 512.0, -512.0, 709.78, -708.4, -745.13, 1024.0]),
        SPECIAL,
    ])
    _assert_same_bits(x, 0)


def _log2_inputs() -> np.ndarray:
    rng = np.random.default_rng(1)
    u = rng.random(1_000_000)
    return np.concatenate([
        u, 1.0 - u,  # the entropy features' arguments
        1.0 + rng.uniform(-0.05, 0.05, 1_000_000),  # the near-1 path and its two edges
        np.exp(rng.uniform(-740.0, 709.0, 1_000_000)),  # every binade of normal numbers
        rng.uniform(0.0, 2.3e-308, 10_000),  # subnormals: the library's own path
        -u[:10_000],  # negative: NaN from the library
        _neighbours([1.0 - float.fromhex("0x1.5b51p-5"), 1.0 + float.fromhex("0x1.6ab2p-5"), 1.0, 0.6875, 1.375]),
        SPECIAL,
    ])


def test_log2_equals_the_library_on_every_path():
    _assert_same_bits(_log2_inputs(), 1)


@nb.njit
def _irregular(x):  # noqa: ANN001, ANN202
    return np.array([libm.log2_irregular(v) for v in x])


def test_branch_free_log2_equals_the_library_where_it_applies():
    x = _log2_inputs()
    irregular = _irregular(x)
    assert np.array_equal(irregular, ~(np.isfinite(x) & (x >= 2.2250738585072014e-308)))
    regular = x[~irregular]
    ours, library = _apply(regular, 4), _apply(regular, 3)
    assert np.array_equal(ours.view(np.uint64), library.view(np.uint64))
