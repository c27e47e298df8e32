"""Every use of Numba's internals in fuzzyftc, in one module (``tests/test_numba_internals.py``
fails loudly if a Numba upgrade changes what they rely on).

1. Array views without reference counting, for the inside of the compiled loop.

   Every NumPy array in Numba carries a reference count that Numba updates, with an atomic
   instruction, each time an array is bound to a variable or passed to an inlined helper. In the
   closed loop those updates cost more than the arithmetic (about 45 % of a run of the paper
   configuration before views were used; see docs/performance.md). A view made by
   :func:`unmanaged` has no memory-management record, so the updates become a test of a null
   pointer. :func:`unmanaged` takes an array or a (named, nested) tuple, and returns the same
   structure with every array replaced by such a view: the kernel's named structures go through
   it in one call.

   Contract: the arrays the views were made from must stay alive while the views are used. The
   kernel only makes views of its own arguments and of arrays it holds for the whole call.

2. Where Numba keeps the on-disk cache of a compiled function (:func:`cache_files`): the kernel
   inlines code from many modules, and Numba only invalidates a cached function when its own
   source file changes (:mod:`fuzzyftc.simulation.cache` adds the other files).

3. Arithmetic that must round the same way wherever it is compiled. The kernel is compiled
   without fast-math flags, so that every Python operation is one IEEE operation whatever loop it
   is inlined into and however LLVM vectorises it; a batch of runs in the vector lanes then
   computes, per run, exactly what a single run computes (:mod:`fuzzyftc.simulation.lanes`).
   Fused multiply-adds are written out (:func:`fused_multiply_add`, one rounding, LLVM's
   ``llvm.fma``) instead of left to the compiler's contraction, which may fuse one loop and not
   another; :func:`float_from_bits` builds powers of two for the exponential
   (:mod:`fuzzyftc.fuzzy.exponential`) without a library call, so that it vectorises.

4. Per-run views of structures that hold many runs (:func:`lane_view`): every array of a named
   tuple whose leading axis is the run, seen as the structure of one run (an array loses its
   leading axis; a one-dimensional array becomes its element), without reference counting.
"""

from __future__ import annotations

from pathlib import Path

from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic


def _view(context, builder, typ, value):
    """The LLVM value of ``value`` (of Numba type ``typ``) with every array made unmanaged."""
    if isinstance(typ, types.Array):
        source = context.make_array(typ)(context, builder, value)
        view = context.make_array(typ)(context, builder)
        view.meminfo = cgutils.get_null_value(view.meminfo.type)
        view.parent = cgutils.get_null_value(view.parent.type)
        view.nitems = source.nitems
        view.itemsize = source.itemsize
        view.data = source.data
        view.shape = source.shape
        view.strides = source.strides
        return view._getvalue()
    if isinstance(typ, types.BaseTuple):
        items = [_view(context, builder, item, builder.extract_value(value, i)) for i, item in enumerate(typ.types)]
        return context.make_tuple(builder, typ, items)
    return value


@intrinsic
def unmanaged(typingctx, value):
    """The same array (data, shape, strides) with no reference count to maintain; for a tuple or
    named tuple, the same tuple with each of its arrays (at any depth) replaced that way."""
    if not isinstance(value, (types.Array, types.BaseTuple)):
        return None

    def codegen(context, builder, signature, args):
        return _view(context, builder, signature.args[0], args[0])

    return value(value), codegen


@intrinsic
def fused_multiply_add(typingctx, a, b, c):
    """``a * b + c`` rounded once (IEEE fusedMultiplyAdd); a ``vfmadd`` instruction on x86-64 with
    FMA, vectorised with the loop around it."""
    if not all(isinstance(x, types.Float) for x in (a, b, c)):
        return None

    def codegen(context, builder, signature, args):
        double = ir.DoubleType()
        args = [context.cast(builder, v, t, types.float64) for v, t in zip(args, signature.args)]
        fma = builder.module.declare_intrinsic("llvm.fma", [double], ir.FunctionType(double, [double] * 3))
        return builder.call(fma, args)

    return types.float64(a, b, c), codegen


@intrinsic
def float_from_bits(typingctx, bits):
    """The float64 whose IEEE 754 bit pattern is the int64 ``bits``."""
    if not isinstance(bits, types.Integer):
        return None

    def codegen(context, builder, signature, args):
        value = context.cast(builder, args[0], signature.args[0], types.int64)
        return builder.bitcast(value, ir.DoubleType())

    return types.float64(bits), codegen


def _lane_type(typ):
    """The Numba type of one run's view of ``typ`` (see :func:`lane_view`)."""
    if isinstance(typ, types.Array):
        if typ.ndim == 1:
            return typ.dtype
        return types.Array(typ.dtype, typ.ndim - 1, "C" if typ.layout == "C" else "A")
    if isinstance(typ, types.BaseNamedTuple):
        return types.NamedTuple([_lane_type(t) for t in typ.types], typ.instance_class)
    if isinstance(typ, types.BaseTuple):
        return types.Tuple([_lane_type(t) for t in typ.types])
    raise TypeError(f"lane_view: {typ} has no run axis (every field must be an array)")


def _lane(context, builder, typ, value, lane):
    if isinstance(typ, types.Array):
        source = context.make_array(typ)(context, builder, value)
        shapes = cgutils.unpack_tuple(builder, source.shape)
        strides = cgutils.unpack_tuple(builder, source.strides)
        start = builder.gep(builder.bitcast(source.data, ir.IntType(8).as_pointer()), [builder.mul(lane, strides[0])])
        if typ.ndim == 1:  # the element, converted from its in-memory form (booleans are bytes)
            return context.unpack_value(builder, typ.dtype, builder.bitcast(start, source.data.type))
        view_type = _lane_type(typ)
        view = context.make_array(view_type)(context, builder)
        view.meminfo = cgutils.get_null_value(view.meminfo.type)
        view.parent = cgutils.get_null_value(view.parent.type)
        count = shapes[1]
        for extent in shapes[2:]:
            count = builder.mul(count, extent)
        view.nitems = count
        view.itemsize = source.itemsize
        view.data = builder.bitcast(start, source.data.type)
        view.shape = cgutils.pack_array(builder, shapes[1:])
        view.strides = cgutils.pack_array(builder, strides[1:])
        return view._getvalue()
    items = [_lane(context, builder, item, builder.extract_value(value, i), lane) for i, item in enumerate(typ.types)]
    return context.make_tuple(builder, _lane_type(typ), items)


@intrinsic
def lane_view(typingctx, structure, lane):
    """Run ``lane`` of ``structure``, an array or a (named, nested) tuple of arrays whose leading
    axis is the run: each array without that axis (a one-dimensional array: its element), in the
    same named tuple types, so that code written for one run reads it unchanged. No bounds check;
    the views are unmanaged (the caller holds ``structure`` while they are used)."""
    if not isinstance(lane, types.Integer):
        return None
    try:
        result = _lane_type(structure)
    except TypeError:
        return None

    def codegen(context, builder, signature, args):
        index = context.cast(builder, args[1], signature.args[1], types.intp)
        return _lane(context, builder, signature.args[0], args[0], index)

    return result(structure, lane), codegen


def cache_files(dispatcher) -> list[Path]:
    """The index and data files of ``dispatcher``'s on-disk cache (``cache=True``); empty if it
    has not written any yet."""
    cache_file = dispatcher._cache._cache_file
    folder = Path(cache_file._cache_path)
    stem = cache_file._index_name[: -len(".nbi")]
    return sorted(
        p
        for p in folder.glob(f"{stem}*")
        if p.name == cache_file._index_name or (p.name.startswith(stem + ".") and p.suffix == ".nbc")
    )


def cache_folder(dispatcher) -> Path:
    """The folder of ``dispatcher``'s on-disk cache."""
    return Path(dispatcher._cache._cache_file._cache_path)
