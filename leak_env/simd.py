"""Eight float64 lanes as one value in compiled code: the leak belief of eight envs side by side.

`leak_env.kernels` computes the exact leak belief of up to `WIDTH` envs at once with these
(`leak_env.kernels.belief_group`): each env's arithmetic is the one of its own scalar loop, in
the same order, so the beliefs are bit-identical to the one-env kernel; only the table reads
are shared. Numba does not vectorise that loop itself (it cannot prove the factor table and the
products apart, and keeps the products in memory), so the lanes are an LLVM vector type
(``<8 x double>``: one AVX-512 register, two AVX2 ones on older CPUs) behind four intrinsics.
IEEE multiplication and addition are lane-wise and exact to the same rounding as the scalar
operations, without contraction into fused multiply-adds.
"""

from __future__ import annotations

import numba as nb
import numpy as np
from llvmlite import ir
from numba import types
from numba.core.datamodel import models
from numba.extending import intrinsic, register_model

WIDTH = 8
"""Lanes in a `Lanes` value."""

_VECTOR = ir.VectorType(ir.DoubleType(), WIDTH)
_ALIGN = 8 * WIDTH  # bytes: one vector, one cache line


class LanesType(types.Type):
    """Numba type of `WIDTH` float64 lanes held in registers."""

    def __init__(self) -> None:
        super().__init__(name="Lanes")


lanes_type = LanesType()


@register_model(LanesType)
class _LanesModel(models.PrimitiveModel):
    def __init__(self, dmm, fe_type) -> None:  # noqa: ANN001
        super().__init__(dmm, fe_type, _VECTOR)


def _address(context, builder, array_type, array, offset):  # noqa: ANN001, ANN202
    data = context.make_array(array_type)(context, builder, array).data
    return builder.bitcast(builder.gep(data, [offset]), _VECTOR.as_pointer())


@intrinsic
def load(typingctx, array, offset):  # noqa: ANN001, ANN201, ARG001
    """``array[offset : offset + WIDTH]`` (float64, contiguous; not bounds-checked)."""

    def codegen(context, builder, sig, args):  # noqa: ANN001, ANN202
        return builder.load(_address(context, builder, sig.args[0], args[0], args[1]), align=8)

    return lanes_type(array, offset), codegen


@intrinsic
def store(typingctx, array, offset, value):  # noqa: ANN001, ANN201, ARG001
    """``array[offset : offset + WIDTH] = value`` (float64, contiguous; not bounds-checked)."""

    def codegen(context, builder, sig, args):  # noqa: ANN001, ANN202
        builder.store(args[2], _address(context, builder, sig.args[0], args[0], args[1]), align=8)
        return context.get_dummy_value()

    return types.void(array, offset, value), codegen


@intrinsic
def splat(typingctx, x):  # noqa: ANN001, ANN201, ARG001
    """``x`` in every lane."""

    def codegen(context, builder, sig, args):  # noqa: ANN001, ANN202
        value = ir.Constant(_VECTOR, ir.Undefined)
        for i in range(WIDTH):
            value = builder.insert_element(value, args[0], ir.Constant(ir.IntType(32), i))
        return value

    return lanes_type(types.float64), codegen


@intrinsic
def mul(typingctx, a, b):  # noqa: ANN001, ANN201, ARG001
    """Lane-wise ``a * b``."""

    def codegen(context, builder, sig, args):  # noqa: ANN001, ANN202
        return builder.fmul(args[0], args[1])

    return lanes_type(lanes_type, lanes_type), codegen


@intrinsic
def add(typingctx, a, b):  # noqa: ANN001, ANN201, ARG001
    """Lane-wise ``a + b``."""

    def codegen(context, builder, sig, args):  # noqa: ANN001, ANN202
        return builder.fadd(args[0], args[1])

    return lanes_type(lanes_type, lanes_type), codegen


@nb.njit(cache=True, inline="always")
def aligned(raw: np.ndarray, size: int) -> np.ndarray:
    """The ``size`` entries of ``raw`` that start on a 64-byte boundary.

    ``raw`` is float64 and ``size + WIDTH - 1`` long at least. A vector read of the entries
    then never straddles two cache lines (a straddling one costs twice).
    """
    skip = ((_ALIGN - raw.ctypes.data % _ALIGN) % _ALIGN) // 8
    return raw[skip : skip + size]
