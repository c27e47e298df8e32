"""Array views without reference counting, for the inside of the compiled loop.

Every NumPy array in Numba carries a reference count that Numba updates, with an atomic
instruction, each time an array is bound to a variable or passed to an inlined helper. In the
closed loop those updates cost more than the arithmetic (about 45 % of a run of the paper
configuration before this change; see docs/performance.md). A view made by :func:`unmanaged`
has no memory-management record, so the updates become a test of a null pointer.

Contract: the array the view was made from must stay alive while the view is used. The kernel
only makes views of its own arguments, which its caller holds for the whole call.
"""

from numba import types
from numba.core import cgutils
from numba.extending import intrinsic


@intrinsic
def unmanaged(typingctx, array):
    """The same array (data, shape, strides), with no reference count to maintain."""
    if not isinstance(array, types.Array):
        return None

    def codegen(context, builder, signature, args):
        source = context.make_array(signature.args[0])(context, builder, args[0])
        view = context.make_array(signature.return_type)(context, builder)
        view.meminfo = cgutils.get_null_value(view.meminfo.type)
        view.parent = cgutils.get_null_value(view.parent.type)
        view.nitems = source.nitems
        view.itemsize = source.itemsize
        view.data = source.data
        view.shape = source.shape
        view.strides = source.strides
        return view._getvalue()

    return array(array), codegen
