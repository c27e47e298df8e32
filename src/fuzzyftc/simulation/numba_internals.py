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
"""

from __future__ import annotations

from pathlib import Path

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


def cache_files(dispatcher) -> list[Path]:
    """The index and data files of ``dispatcher``'s on-disk cache (``cache=True``); empty if it
    has not written any yet."""
    cache_file = dispatcher._cache._cache_file
    folder = Path(cache_file._cache_path)
    stem = cache_file._index_name[: -len(".nbi")]
    return sorted(p for p in folder.glob(f"{stem}*") if p.name == cache_file._index_name
                  or (p.name.startswith(stem + ".") and p.suffix == ".nbc"))


def cache_folder(dispatcher) -> Path:
    """The folder of ``dispatcher``'s on-disk cache."""
    return Path(dispatcher._cache._cache_file._cache_path)
