"""Float64 lanes as one value in compiled code: the leak beliefs of several envs side by side.

`leak_env.kernels` computes the exact leak belief of up to `WIDTH` envs at once with these
(`leak_env.kernels.belief_group`): each env's arithmetic is the one of its own scalar loop, in
the same order, so the beliefs are bit-identical to the one-env kernel; only the table reads
are shared. Numba does not vectorise that loop itself (it cannot prove the factor table and the
products apart, and keeps the products in memory), so the lanes are an LLVM vector type
(``<8 x double>``: one AVX-512 register, two AVX2 ones on older CPUs; ``<4 x double>`` and
``<2 x double>`` for fewer envs) behind a few intrinsics. A kernel written once against a
``like`` lanes argument compiles once per width. IEEE multiplication and addition are
lane-wise and exact to the same rounding as the scalar operations, without contraction into
fused multiply-adds.
"""

from __future__ import annotations

import numba as nb
import numpy as np
from llvmlite import ir
from numba import types
from numba.core.datamodel import models
from numba.extending import intrinsic, register_model

WIDTH = 8
"""Lanes of the widest `Lanes` value (one AVX-512 register)."""

WIDTHS = (WIDTH,)
"""The widths a `Lanes` value can have (`leak_env.kernels.belief_group` is written for any)."""

_ALIGN = 8 * WIDTH  # bytes: one widest vector, one cache line


class LanesType(types.Type):
    """Numba type of ``width`` float64 lanes held in registers."""

    def __init__(self, width: int) -> None:
        self.width = width
        super().__init__(name=f"Lanes{width}")


@register_model(LanesType)
class _LanesModel(models.PrimitiveModel):
    def __init__(self, dmm, fe_type) -> None:  # noqa: ANN001
        super().__init__(dmm, fe_type, ir.VectorType(ir.DoubleType(), fe_type.width))


def _lanes_of(like: types.Type) -> LanesType | None:
    """The `LanesType` named by ``like``: a `Lanes` value, or a literal width in `WIDTHS`."""
    if isinstance(like, LanesType):
        return like
    if isinstance(like, types.IntegerLiteral) and like.literal_value in WIDTHS:
        return LanesType(like.literal_value)
    return None


def _address(context, builder, array_type, array, offset, lanes):  # noqa: ANN001, ANN202
    data = context.make_array(array_type)(context, builder, array).data
    vector = context.get_value_type(lanes)
    return builder.bitcast(builder.gep(data, [offset]), vector.as_pointer())


@intrinsic
def load(typingctx, array, offset, like):  # noqa: ANN001, ANN201, ARG001
    """``array[offset : offset + width]`` (float64, contiguous; not bounds-checked) as lanes like ``like``."""
    lanes = _lanes_of(like)
    if lanes is None:
        return None

    def codegen(context, builder, sig, args):  # noqa: ANN001, ANN202
        return builder.load(_address(context, builder, sig.args[0], args[0], args[1], lanes), align=8)

    return lanes(array, offset, like), codegen


@intrinsic
def store(typingctx, array, offset, value):  # noqa: ANN001, ANN201, ARG001
    """``array[offset : offset + width] = value`` (float64, contiguous; not bounds-checked)."""
    if not isinstance(value, LanesType):
        return None

    def codegen(context, builder, sig, args):  # noqa: ANN001, ANN202
        builder.store(args[2], _address(context, builder, sig.args[0], args[0], args[1], value), align=8)
        return context.get_dummy_value()

    return types.void(array, offset, value), codegen


@intrinsic
def splat(typingctx, x, like):  # noqa: ANN001, ANN201, ARG001
    """``x`` in every lane of lanes like ``like`` (a `Lanes` value or a literal width)."""
    lanes = _lanes_of(like)
    if lanes is None:
        return None

    def codegen(context, builder, sig, args):  # noqa: ANN001, ANN202
        value = ir.Constant(context.get_value_type(lanes), ir.Undefined)
        for i in range(lanes.width):
            value = builder.insert_element(value, args[0], ir.Constant(ir.IntType(32), i))
        return value

    return lanes(types.float64, like), codegen


@intrinsic
def width(typingctx, like):  # noqa: ANN001, ANN201, ARG001
    """The number of lanes of ``like`` (a constant)."""
    if not isinstance(like, LanesType):
        return None

    def codegen(context, builder, sig, args):  # noqa: ANN001, ANN202
        return ir.Constant(ir.IntType(64), like.width)

    return types.int64(like), codegen


@intrinsic
def mul(typingctx, a, b):  # noqa: ANN001, ANN201, ARG001
    """Lane-wise ``a * b``."""
    if not isinstance(a, LanesType) or a != b:
        return None

    def codegen(context, builder, sig, args):  # noqa: ANN001, ANN202
        return builder.fmul(args[0], args[1])

    return a(a, b), codegen


@intrinsic
def add(typingctx, a, b):  # noqa: ANN001, ANN201, ARG001
    """Lane-wise ``a + b``."""
    if not isinstance(a, LanesType) or a != b:
        return None

    def codegen(context, builder, sig, args):  # noqa: ANN001, ANN202
        return builder.fadd(args[0], args[1])

    return a(a, b), codegen


@nb.njit(cache=True, inline="always")
def aligned(raw: np.ndarray, size: int) -> np.ndarray:
    """The ``size`` entries of ``raw`` that start on a 64-byte boundary.

    ``raw`` is float64 and ``size + WIDTH - 1`` long at least. A widest vector read of the
    entries then never straddles two cache lines (a straddling one costs twice).
    """
    skip = ((_ALIGN - raw.ctypes.data % _ALIGN) % _ALIGN) // 8
    return raw[skip : skip + size]
