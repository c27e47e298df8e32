"""Simulation: the compiled closed loop, its public entries and the result objects.

The entries are imported on first use (PEP 562): importing the package for one name does not
compile or import the engine.
"""

from typing import TYPE_CHECKING

from ..lazy_imports import lazy_entries

if TYPE_CHECKING:  # the same names for static readers (type checkers, the API reference)
    from .engine import RunControl, compile_scenario, simulate, simulate_batch
    from .result import RunSummary, SimulationResult, metrics_frame

_ENTRIES = {
    "RunControl": "engine",
    "compile_scenario": "engine",
    "simulate": "engine",
    "simulate_batch": "engine",
    "RunSummary": "result",
    "SimulationResult": "result",
    "metrics_frame": "result",
}

__all__ = [
    "RunControl",
    "RunSummary",
    "SimulationResult",
    "compile_scenario",
    "metrics_frame",
    "simulate",
    "simulate_batch",
]
assert sorted(__all__) == sorted(_ENTRIES)

__getattr__ = lazy_entries(__name__, _ENTRIES)
