"""What a plant's compiled function raised during a run: caught, instead of printed.

The compiled loop calls the plant's function through its address (a cfunc), where an exception
cannot propagate: Numba hands it to :func:`sys.unraisablehook`, whose default prints
"Exception ignored in: '<numba.core.cpu.CPUContext>'" and a traceback on stderr, and the call
returns. The loop then finds the output the function did not write and stops the run with the
outcome ``plant_error``. While :func:`plant_exceptions` is active, such reports from this thread
are collected instead, so that the run's failure can name the exception in its one line.
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager

#: the object Numba reports a compiled callback's exception on
NUMBA_CONTEXT = "<numba.core.cpu.CPUContext>"

_this_thread = threading.local()
_lock = threading.Lock()
_users = 0
_previous_hook = sys.unraisablehook


def _collect(unraisable) -> None:
    exceptions = getattr(_this_thread, "exceptions", None)
    if exceptions is not None and unraisable.object == NUMBA_CONTEXT and unraisable.exc_value is not None:
        exceptions.append(unraisable.exc_value)
        return
    _previous_hook(unraisable)  # anything else, or another thread's: as before


@contextmanager
def plant_exceptions() -> Iterator[list[BaseException]]:
    """Within the block, what compiled callbacks raise in this thread is appended to the list
    it yields (in order) instead of being printed; other threads' reports are not affected."""
    global _users, _previous_hook
    outer = getattr(_this_thread, "exceptions", None)
    exceptions: list[BaseException] = []
    _this_thread.exceptions = exceptions
    with _lock:
        if _users == 0:
            _previous_hook, sys.unraisablehook = sys.unraisablehook, _collect
        _users += 1
    try:
        yield exceptions
    finally:
        _this_thread.exceptions = outer
        with _lock:
            _users -= 1
            if _users == 0 and sys.unraisablehook is _collect:
                sys.unraisablehook = _previous_hook


def describe(exceptions: list[BaseException]) -> str | None:
    """``"ZeroDivisionError: division by zero"`` for the first exception collected, or None."""
    if not exceptions:
        return None
    first = exceptions[0]
    text = str(first).strip()
    return f"{type(first).__name__}: {text.splitlines()[0]}" if text else type(first).__name__
