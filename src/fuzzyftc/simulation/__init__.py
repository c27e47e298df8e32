"""Simulation: the compiled closed loop, its public entries and the result objects."""

from .engine import RunControl, compile_scenario, simulate, simulate_batch
from .result import RunSummary, SimulationResult, metrics_frame

__all__ = ["RunControl", "RunSummary", "SimulationResult", "compile_scenario", "metrics_frame", "simulate", "simulate_batch"]
