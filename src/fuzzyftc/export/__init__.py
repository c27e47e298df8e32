"""The controller as embeddable C99, generated from the law's own definition and checked in
closed loop with the simulated plant (docs/export_c.md).

- :mod:`~fuzzyftc.export.translate`: the restricted Python of the laws to C99;
- :mod:`~fuzzyftc.export.step`: the exported step, one sample of the kernel's sampled mode;
- :mod:`~fuzzyftc.export.c_code`: the header and source of a scenario's controller;
- :mod:`~fuzzyftc.export.files`: ``fuzzyftc export-c``'s files, with the replay program;
- :mod:`~fuzzyftc.export.closed_loop`: the compiled C in the simulation's loop, against the kernel;
- :mod:`~fuzzyftc.export.footprint`: memory, code size, operations and time per step;
- :mod:`~fuzzyftc.export.command`: the command line.
"""

from typing import TYPE_CHECKING

from ..lazy_imports import lazy_entries

if TYPE_CHECKING:  # the same names for static readers (type checkers, the API reference)
    from .c_code import CController, ExportError, generate
    from .closed_loop import ClosedLoopCheck, closed_loop_check
    from .files import ExportedFiles, export_c

# imported on first use (fuzzyftc.lazy_imports): `fuzzyftc run` does not load what this package needs
__getattr__ = lazy_entries(
    __name__,
    {
        "CController": "c_code",
        "ExportError": "c_code",
        "generate": "c_code",
        "ClosedLoopCheck": "closed_loop",
        "closed_loop_check": "closed_loop",
        "ExportedFiles": "files",
        "export_c": "files",
    },
)

__all__ = [
    "CController",
    "ClosedLoopCheck",
    "ExportError",
    "ExportedFiles",
    "closed_loop_check",
    "export_c",
    "generate",
]
