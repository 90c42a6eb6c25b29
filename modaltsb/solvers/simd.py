"""Vectors of eight float64 for the compiled sparse-row kernels: register tiles.

The kernels of the many-column stepper (:mod:`modaltsb.solvers.triangular`,
:mod:`modaltsb.solvers.products`) update a row of the states, a run of columns, once per
nonzero of a sparse row.  Written as loops over the columns, LLVM vectorises each update
but keeps the row in memory: every nonzero loads the row, subtracts and stores it again.
With the row's columns held in vector registers across the row's nonzeros (a *register
tile*), each nonzero costs one load per vector and no store.  numba has no vector type,
so this module gives it one: ``vec8``, an LLVM ``<8 x double>`` (one AVX-512 register;
two AVX2 registers or four SSE2 ones on machines without it, which LLVM handles), and the
few operations the kernels need.

The operations are IEEE multiplications and subtractions, with no contraction into fused
multiply-adds: a tile computes each column's sum in the order of the scalar loop, bit for
bit (``tests/test_simd.py``).

The loads and stores take a flat, C-contiguous float64 array and an element offset, and
do **not** check bounds: the caller keeps ``0 <= off`` and ``off + 8 <= a.size``.

numba's on-disk cache (``cache=True``) keys a kernel on its own source file only: after an
edit here, delete the ``__pycache__/*.nbi`` and ``*.nbc`` files of the kernels that use
these operations (``triangular``, ``products``), or they keep the old machine code.
"""

from __future__ import annotations

import numba
from llvmlite import ir
from numba.core import types
from numba.extending import intrinsic, models, register_model

__all__ = ["WIDTH", "vec8", "load8", "store8", "sub_mul8", "mul8", "zero8", "tile4", "tile1"]

#: Columns a vector holds.
WIDTH = 8

_VT = ir.VectorType(ir.DoubleType(), WIDTH)
_SPLAT = ir.Constant(ir.VectorType(ir.IntType(32), WIDTH), [0] * WIDTH)


class _Vec8(types.Type):
    def __init__(self) -> None:
        super().__init__(name="vec8")


#: The numba type of eight float64 in one vector value.
vec8 = _Vec8()


@register_model(_Vec8)
class _Vec8Model(models.PrimitiveModel):
    def __init__(self, dmm, fe_type) -> None:
        super().__init__(dmm, fe_type, _VT)


def _flat_float64(a) -> bool:
    return (isinstance(a, types.Array) and a.ndim == 1 and a.layout == "C"
            and a.dtype == types.float64)


def _address(context, builder, aryty, ary, off):
    data = context.make_array(aryty)(context, builder, ary).data
    return builder.bitcast(builder.gep(data, [off]), _VT.as_pointer())


def _splat(builder, s):
    v = builder.insert_element(ir.Constant(_VT, ir.Undefined), s, ir.Constant(ir.IntType(32), 0))
    return builder.shuffle_vector(v, ir.Constant(_VT, ir.Undefined), _SPLAT)


@intrinsic
def load8(typingctx, a, off):  # pragma: no cover - compiled
    """a[off:off + 8] as a vector (a: flat C-contiguous float64; no bounds check)."""
    if not (_flat_float64(a) and isinstance(off, types.Integer)):
        return None

    def codegen(context, builder, sig, args):
        return builder.load(_address(context, builder, sig.args[0], args[0], args[1]), align=8)

    return vec8(a, off), codegen


@intrinsic
def store8(typingctx, a, off, x):  # pragma: no cover - compiled
    """a[off:off + 8] = x (a: flat C-contiguous float64; no bounds check)."""
    if not (_flat_float64(a) and isinstance(off, types.Integer) and x == vec8):
        return None

    def codegen(context, builder, sig, args):
        builder.store(args[2], _address(context, builder, sig.args[0], args[0], args[1]),
                      align=8)
        return context.get_dummy_value()

    return types.none(a, off, x), codegen


@intrinsic
def sub_mul8(typingctx, acc, s, x):  # pragma: no cover - compiled
    """acc − s x, for each of the eight columns (s a float64; no fused multiply-add)."""
    if not (acc == vec8 and x == vec8 and isinstance(s, types.Float)):
        return None

    def codegen(context, builder, sig, args):
        acc, s, x = args
        s = context.cast(builder, s, sig.args[1], types.float64)
        return builder.fsub(acc, builder.fmul(_splat(builder, s), x))

    return vec8(acc, s, x), codegen


@intrinsic
def mul8(typingctx, x, s):  # pragma: no cover - compiled
    """x s, for each of the eight columns (s a float64)."""
    if not (x == vec8 and isinstance(s, types.Float)):
        return None

    def codegen(context, builder, sig, args):
        x, s = args
        s = context.cast(builder, s, sig.args[1], types.float64)
        return builder.fmul(x, _splat(builder, s))

    return vec8(x, s), codegen


@intrinsic
def zero8(typingctx):  # pragma: no cover - compiled
    """Eight zeros."""
    def codegen(context, builder, sig, args):
        return ir.Constant(_VT, [0.0] * WIDTH)

    return vec8(), codegen


@numba.njit(cache=True, nogil=True, inline="always")
def tile4(a0, a1, a2, a3, idx, val, p0, p1, f, stride, off):  # pragma: no cover
    """The register tile of 32 columns: a_t ← a_t − val[p] f[idx[p] stride + off + 8 t …]
    for p = p0 … p1 − 1, in that order (one column's sum as the scalar loop's)."""
    for p in range(p0, p1):
        x = val[p]
        b = idx[p] * stride + off
        a0 = sub_mul8(a0, x, load8(f, b))
        a1 = sub_mul8(a1, x, load8(f, b + 8))
        a2 = sub_mul8(a2, x, load8(f, b + 16))
        a3 = sub_mul8(a3, x, load8(f, b + 24))
    return a0, a1, a2, a3


@numba.njit(cache=True, nogil=True, inline="always")
def tile1(a, idx, val, p0, p1, f, stride, off):  # pragma: no cover
    """:func:`tile4` for one vector of 8 columns."""
    for p in range(p0, p1):
        a = sub_mul8(a, val[p], load8(f, idx[p] * stride + off))
    return a
