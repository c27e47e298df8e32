"""fuzzyftc: direct adaptive fuzzy fault-tolerant tracking control (DAFFTTC).

A compiled simulator of the controller of Bounemeur, Chemachema and Bouzina on their two
inverted pendulums and on plants users bring, with a fault library and the paper's cases as
presets::

    import fuzzyftc
    result = fuzzyftc.simulate(fuzzyftc.load_scenario("paper-case3"))
    result.metrics()["outputs"]["y1"]["recovery_time"]
"""

from .plants import Plant, get_plant, plant_dynamics, plant_names, register_plant
from .scenarios import Scenario, ScenarioError, dump_scenario, load_scenario, preset_names
from .simulation import RunControl, RunSummary, SimulationResult, metrics_frame, simulate, simulate_batch

__version__ = "0.2.0"

__all__ = [
    "Plant",
    "Scenario",
    "ScenarioError",
    "SimulationResult",
    "dump_scenario",
    "get_plant",
    "load_scenario",
    "metrics_frame",
    "plant_dynamics",
    "plant_names",
    "preset_names",
    "register_plant",
    "RunControl",
    "RunSummary",
    "simulate",
    "simulate_batch",
]
