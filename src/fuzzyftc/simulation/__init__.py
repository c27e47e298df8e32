"""Simulation: the compiled closed loop, its public entry and the result object."""

from .engine import compile_scenario, simulate
from .result import SimulationResult

__all__ = ["SimulationResult", "compile_scenario", "simulate"]
