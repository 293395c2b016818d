"""glibc's ``exp`` and ``log2``, bit for bit, as code numba inlines into its loops.

An exact 10x10 step spends a third of its time in library calls: 100 exponentials for the leak
belief's factors (`leak_env.kernels`) and 200 base-2 logarithms for the entropy features
(`thesis_agents`). glibc (2.28 onwards) computes both with the table-driven algorithms of
ARM's optimized-routines and, on x86-64 CPUs with FMA, runs builds of them compiled with fused
multiply-adds (``__exp_fma``, ``__log2_fma``). `exp` and `log2` repeat those builds' main
paths operation for operation: the same tables and polynomial coefficients (glibc's
``e_exp_data.c``, ``e_log2_data.c``), the same operations in the same order, a fused
multiply-add exactly where the compiled code has one. Their results are the library's bit for
bit (``tests/leak_env/test_libm.py`` compares them on millions of inputs of every path), so every
number the project computes stays what it was; inlined, a loop's calls overlap instead of
waiting for one another. Inputs outside the main paths (exp: ``|x| < 2**-54`` or
``|x| >= 512``; log2: ``x`` subnormal, ``<= 0``, inf or NaN) go to the library itself.
`log2_regular` is `log2` without branches for the inputs of its two main paths: a loop of it
vectorises (the 10x10 entropy features).

On a machine whose libm differs (an older glibc, a CPU without FMA, another C library) the main
paths still give the FMA build's results, those of the machine the committed results came from.
"""

from __future__ import annotations

import math
import struct
from decimal import Decimal, localcontext

import numba as nb
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

_DOUBLE = ir.DoubleType()


@intrinsic
def fma(typingctx, a, b, c):  # noqa: ANN001, ANN201, ARG001
    """``a * b + c`` rounded once (LLVM's ``llvm.fma.f64``: one instruction on FMA CPUs)."""

    def codegen(context, builder, sig, args):  # noqa: ANN001, ANN202
        fn = builder.module.declare_intrinsic("llvm.fma", [_DOUBLE], ir.FunctionType(_DOUBLE, [_DOUBLE] * 3))
        return builder.call(fn, args)

    return types.float64(types.float64, types.float64, types.float64), codegen


@intrinsic
def bits(typingctx, x):  # noqa: ANN001, ANN201, ARG001
    """The IEEE-754 bit pattern of float64 ``x`` as a uint64."""

    def codegen(context, builder, sig, args):  # noqa: ANN001, ANN202
        return builder.bitcast(args[0], ir.IntType(64))

    return types.uint64(types.float64), codegen


@intrinsic
def from_bits(typingctx, u):  # noqa: ANN001, ANN201, ARG001
    """The float64 whose bit pattern is uint64 ``u``."""

    def codegen(context, builder, sig, args):  # noqa: ANN001, ANN202
        return builder.bitcast(args[0], _DOUBLE)

    return types.float64(types.uint64), codegen


@intrinsic
def _entry(typingctx, table, i):  # noqa: ANN001, ANN201, ARG001
    """``table[i]`` of a 1-D table, read as an (unordered) atomic load.

    On x86-64 the same single load as a plain read; it keeps LLVM from vectorising the
    caller's loop, whose table reads would become gathers (slower here than the scalar loop:
    5.3 ns an exponential against 2.0, measured).
    """

    def codegen(context, builder, sig, args):  # noqa: ANN001, ANN202
        data = context.make_array(sig.args[0])(context, builder, args[0]).data
        element = context.get_value_type(sig.args[0].dtype)
        return builder.load_atomic(builder.gep(data, [args[1]]), "unordered", element.get_abi_size(context.target_data))

    return table.dtype(table, i), codegen


def _hex(*values: str) -> tuple[float, ...]:
    return tuple(float.fromhex(v) for v in values)


# exp(x) = 2**(k/N) exp(r) with |r| <= ln2 / 2N, N = 128.
_EXP_INV_LN2_N, _EXP_NEG_LN2_HI_N, _EXP_NEG_LN2_LO_N = _hex(
    "0x1.71547652b82fep+7", "-0x1.62e42fefa0000p-8", "-0x1.cf79abc9e3b3ap-47"
)
_EXP_C2, _EXP_C3, _EXP_C4, _EXP_C5 = _hex(
    "0x1.ffffffffffdbdp-2", "0x1.555555555543cp-3", "0x1.55555cf172b91p-5", "0x1.1111167a4d017p-7"
)
_EXP_SHIFT = float.fromhex("0x1.8p52")


def _exp_table() -> np.ndarray:
    """The table ``__exp_data.tab``: for k < 128 the bits of ``tail_k``, then of ``H_k`` less ``k << 45``.

    ``H_k`` is ``2**(k/128)`` rounded to float64 and ``tail_k`` that rounding's relative error
    ``(2**(k/128) - H_k) / H_k``, rounded: glibc's table, computed here to 60 digits rather than
    copied (``tests/leak_env/test_libm.py`` checks the function against the library, so also the table).
    """
    table = np.empty(256, dtype=np.uint64)
    with localcontext() as ctx:
        ctx.prec = 60
        for k in range(128):
            exact = Decimal(2) ** (Decimal(k) / Decimal(128))
            head = float(exact)
            tail = float((exact - Decimal(head)) / Decimal(head))
            table[2 * k] = struct.unpack("<Q", struct.pack("<d", tail))[0]
            table[2 * k + 1] = (struct.unpack("<Q", struct.pack("<d", head))[0] - (k << 45)) % 2**64
    return table


_EXP_TABLE = _exp_table()

# log2(x) = k + log2(c) + log2(z / c) with x = 2**k z, z in [OFF, 2 OFF) and c near z (N = 64).
_LOG2_INV_LN2_HI, _LOG2_INV_LN2_LO = _hex("0x1.7154765200000p+0", "0x1.705fc2eefa200p-33")
_LOG2_A0, _LOG2_A1, _LOG2_A2, _LOG2_A3, _LOG2_A4, _LOG2_A5 = _hex(
    "-0x1.71547652b8339p-1", "0x1.ec709dc3a04bep-2", "-0x1.7154764702ffbp-2",
    "0x1.2776c50034c48p-2", "-0x1.ec7b328ea92bcp-3", "0x1.a6225e117f92ep-3",
)
"""``__log2_data.poly``: log2(1 + r) = r / ln2 + r**2 (A0 + A1 r + ... + A5 r**5)."""
(_LOG2_B0, _LOG2_B1, _LOG2_B2, _LOG2_B3, _LOG2_B4, _LOG2_B5, _LOG2_B6, _LOG2_B7, _LOG2_B8,
 _LOG2_B9) = _hex(
    "-0x1.71547652b82fep-1", "0x1.ec709dc3a03f7p-2", "-0x1.71547652b7c3fp-2",
    "0x1.2776c50f05be4p-2", "-0x1.ec709dd768fe5p-3", "0x1.a61761ec4e736p-3",
    "-0x1.7153fbc64a79bp-3", "0x1.484d154f01b4ap-3", "-0x1.289e4a72c383cp-3",
    "0x1.0b32f285aee66p-3",
)
"""``__log2_data.poly1``: the same near 1, to degree 11."""
_LOG2_TABLE = np.array(_hex(
    "0x1.724286bb1acf8p+0", "-0x1.1095feecdb000p-1", "0x1.6e1f766d2cca1p+0", "-0x1.08494bd76d000p-1",
    "0x1.6a13d0e30d48ap+0", "-0x1.00143aee8f800p-1", "0x1.661ec32d06c85p+0", "-0x1.efec5360b4000p-2",
    "0x1.623fa951198f8p+0", "-0x1.dfdd91ab7e000p-2", "0x1.5e75ba4cf026cp+0", "-0x1.cffae0cc79000p-2",
    "0x1.5ac055a214fb8p+0", "-0x1.c043811fda000p-2", "0x1.571ed0f166e1ep+0", "-0x1.b0b67323ae000p-2",
    "0x1.53909590bf835p+0", "-0x1.a152f5a2db000p-2", "0x1.5014fed61adddp+0", "-0x1.9217f5af86000p-2",
    "0x1.4cab88e487bd0p+0", "-0x1.8304db0719000p-2", "0x1.49539b4334feep+0", "-0x1.74189f9a9e000p-2",
    "0x1.460cbdfafd569p+0", "-0x1.6552bb5199000p-2", "0x1.42d664ee4b953p+0", "-0x1.56b23a29b1000p-2",
    "0x1.3fb01111dd8a6p+0", "-0x1.483650f5fa000p-2", "0x1.3c995b70c5836p+0", "-0x1.39de937f6a000p-2",
    "0x1.3991c4ab6fd4ap+0", "-0x1.2baa1538d6000p-2", "0x1.3698e0ce099b5p+0", "-0x1.1d98340ca4000p-2",
    "0x1.33ae48213e7b2p+0", "-0x1.0fa853a40e000p-2", "0x1.30d191985bdb1p+0", "-0x1.01d9c32e73000p-2",
    "0x1.2e025cab271d7p+0", "-0x1.e857da2fa6000p-3", "0x1.2b404cf13cd82p+0", "-0x1.cd3c8633d8000p-3",
    "0x1.288b02c7ccb50p+0", "-0x1.b26034c14a000p-3", "0x1.25e2263944de5p+0", "-0x1.97c1c2f4fe000p-3",
    "0x1.234563d8615b1p+0", "-0x1.7d6023f800000p-3", "0x1.20b46e33eaf38p+0", "-0x1.633a71a05e000p-3",
    "0x1.1e2eefdcda3ddp+0", "-0x1.494f5e9570000p-3", "0x1.1bb4a580b3930p+0", "-0x1.2f9e424e0a000p-3",
    "0x1.19453847f2200p+0", "-0x1.162595afdc000p-3", "0x1.16e06c0d5d73cp+0", "-0x1.f9c9a75bd8000p-4",
    "0x1.1485f47b7e4c2p+0", "-0x1.c7b575bf9c000p-4", "0x1.12358ad0085d1p+0", "-0x1.960c60ff48000p-4",
    "0x1.0fef00f532227p+0", "-0x1.64ce247b60000p-4", "0x1.0db2077d03a8fp+0", "-0x1.33f78b2014000p-4",
    "0x1.0b7e6d65980d9p+0", "-0x1.0387d1a42c000p-4", "0x1.0953efe7b408dp+0", "-0x1.a6f9208b50000p-5",
    "0x1.07325cac53b83p+0", "-0x1.47a954f770000p-5", "0x1.05197e40d1b5cp+0", "-0x1.d23a8c50c0000p-6",
    "0x1.03091c1208ea2p+0", "-0x1.16a2629780000p-6", "0x1.0101025b37e21p+0", "-0x1.720f8d8e80000p-8",
    "0x1.fc07ef9caa76bp-1", "0x1.6fe53b1500000p-7", "0x1.f4465d3f6f184p-1", "0x1.11ccce10f8000p-5",
    "0x1.ecc079f84107fp-1", "0x1.c4dfc8c8b8000p-5", "0x1.e573a99975ae8p-1", "0x1.3aa321e574000p-4",
    "0x1.de5d6f0bd3de6p-1", "0x1.918a0d08b8000p-4", "0x1.d77b681ff38b3p-1", "0x1.e72e9da044000p-4",
    "0x1.d0cb5724de943p-1", "0x1.1dcd2507f6000p-3", "0x1.ca4b2dc0e7563p-1", "0x1.476ab03dea000p-3",
    "0x1.c3f8ee8d6cb51p-1", "0x1.7074377e22000p-3", "0x1.bdd2b4f020c4cp-1", "0x1.98ede8ba94000p-3",
    "0x1.b7d6c006015cap-1", "0x1.c0db86ad2e000p-3", "0x1.b20366e2e338fp-1", "0x1.e840aafcee000p-3",
    "0x1.ac57026295039p-1", "0x1.0790ab4678000p-2", "0x1.a6d01bc2731ddp-1", "0x1.1ac056801c000p-2",
    "0x1.a16d3bc3ff18bp-1", "0x1.2db11d4fee000p-2", "0x1.9c2d14967feadp-1", "0x1.406464ec58000p-2",
    "0x1.970e4f47c9902p-1", "0x1.52dbe093af000p-2", "0x1.920fb3982bcf2p-1", "0x1.651902050d000p-2",
    "0x1.8d30187f759f1p-1", "0x1.771d2cdeaf000p-2", "0x1.886e5ebb9f66dp-1", "0x1.88e9c857d9000p-2",
    "0x1.83c97b658b994p-1", "0x1.9a80155e16000p-2", "0x1.7f405ffc61022p-1", "0x1.abe186ed3d000p-2",
    "0x1.7ad22181415cap-1", "0x1.bd0f2aea0e000p-2", "0x1.767dcf99eff8cp-1", "0x1.ce0a43dbf4000p-2",
))
"""``__log2_data.tab``: ``1/c, log2(c)`` of each of the 64 subintervals of [OFF, 2 OFF)."""

_LOG2_NEAR_ONE_LO = np.uint64(0x3FEEA4AF00000000)  # bits of 1 - 0x1.5b51p-5
_LOG2_NEAR_ONE_SPAN = np.uint64(0x210AA00000000)  # bits of 1 + 0x1.6ab2p-5 less the above
_LOG2_OFF = np.uint64(0x3FE6000000000000)  # bits of OFF = 0.6875
_ONE_BITS = np.uint64(0x3FF0000000000000)


@nb.njit(cache=True, inline="always")
def exp(x: float) -> float:
    """``math.exp(x)``, bit for bit (see the module docstring)."""
    if ((bits(x) >> np.uint64(52)) & np.uint64(0x7FF)) - np.uint64(0x3C9) > np.uint64(0x3E):
        return math.exp(x)
    shifted = fma(x, _EXP_INV_LN2_N, _EXP_SHIFT)
    ki = bits(shifted)
    kd = shifted - _EXP_SHIFT
    r = fma(kd, _EXP_NEG_LN2_LO_N, fma(kd, _EXP_NEG_LN2_HI_N, x))
    idx = (ki & np.uint64(0x7F)) * np.uint64(2)
    tail = from_bits(_entry(_EXP_TABLE, idx))
    scale = from_bits(_entry(_EXP_TABLE, idx + np.uint64(1)) + (ki << np.uint64(45)))
    r2 = r * r
    tmp = fma(r2 * r2, fma(r, _EXP_C5, _EXP_C4), fma(fma(r, _EXP_C3, _EXP_C2), r2, r + tail))
    return fma(scale, tmp, scale)


@nb.njit(cache=True, inline="always")
def _log2_is_near_one(ix: np.uint64) -> bool:
    return ix - _LOG2_NEAR_ONE_LO < _LOG2_NEAR_ONE_SPAN


@nb.njit(cache=True, inline="always")
def _log2_near_one(x: float) -> float:
    if bits(x) == _ONE_BITS:
        return 0.0
    r = x - 1.0
    hi = r * _LOG2_INV_LN2_HI
    lo = fma(r, _LOG2_INV_LN2_LO, fma(_LOG2_INV_LN2_HI, r, -hi))
    r2 = r * r
    r4 = r2 * r2
    b01 = fma(r, _LOG2_B1, _LOG2_B0)
    y = fma(b01, r2, hi)
    lo = fma(b01, r2, hi - y) + lo
    b25 = fma(fma(r, _LOG2_B5, _LOG2_B4), r2, fma(r, _LOG2_B3, _LOG2_B2))
    b69 = fma(fma(r, _LOG2_B9, _LOG2_B8), r2, fma(r, _LOG2_B7, _LOG2_B6))
    return y + fma(fma(b69, r4, b25), r4, lo)


@nb.njit(cache=True, inline="always")
def _log2_row(ix: np.uint64) -> np.uint64:
    """Where ``x``'s ``1/c`` is in `_LOG2_TABLE` (``log2(c)`` follows it)."""
    return (((ix - _LOG2_OFF) >> np.uint64(46)) & np.uint64(63)) * np.uint64(2)


@nb.njit(cache=True, inline="always")
def _log2_main(ix: np.uint64, inv_c: float, log2_c: float) -> float:
    tmp = ix - _LOG2_OFF
    kd = float(np.int64(tmp) >> 52)
    z = from_bits(ix - (tmp & np.uint64(0xFFF0000000000000)))
    r = fma(z, inv_c, -1.0)
    t1 = r * _LOG2_INV_LN2_HI
    t2 = fma(r, _LOG2_INV_LN2_LO, fma(_LOG2_INV_LN2_HI, r, -t1))
    t3 = kd + log2_c
    hi = t3 + t1
    lo = t3 - hi + t1 + t2
    r2 = r * r
    r4 = r2 * r2
    p = fma(fma(r, _LOG2_A5, _LOG2_A4), r4, fma(fma(r, _LOG2_A3, _LOG2_A2), r2, fma(r, _LOG2_A1, _LOG2_A0)))
    return fma(r2, p, lo) + hi


@nb.njit(cache=True, inline="always")
def log2_irregular(x: float) -> bool:
    """Whether `log2_regular` does not apply to ``x``: subnormal, ``<= 0``, inf or NaN."""
    return (bits(x) >> np.uint64(48)) - np.uint64(0x10) > np.uint64(0x7FDF)


@nb.njit(cache=True, inline="always")
def log2(x: float) -> float:
    """``np.log2(x)`` of a float64, bit for bit (see the module docstring)."""
    ix = bits(x)
    if _log2_is_near_one(ix):
        return _log2_near_one(x)
    if log2_irregular(x):
        return np.log2(x)
    i = _log2_row(ix)
    return _log2_main(ix, _entry(_LOG2_TABLE, i), _entry(_LOG2_TABLE, i + np.uint64(1)))


@nb.njit(cache=True, inline="always")
def log2_regular(x: float) -> float:
    """`log2` without branches, for ``x`` not `log2_irregular` (else any value).

    Both paths are computed and one is selected, and the table is read plainly: a loop of
    these the compiler vectorises (its table reads become gathers).
    """
    ix = bits(x)
    i = _log2_row(ix)
    main = _log2_main(ix, _LOG2_TABLE[i], _LOG2_TABLE[i + np.uint64(1)])
    near = _log2_near_one(x)
    return near if _log2_is_near_one(ix) else main
