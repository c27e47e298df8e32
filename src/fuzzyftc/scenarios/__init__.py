"""Scenarios: the typed schema, TOML files, the packaged paper presets and dotted overrides."""

from .loader import (
    ScenarioError,
    dump_scenario,
    load_scenario,
    parse_overrides,
    preset_names,
    read_scenario,
    validate_scenario,
)
from .model import Scenario

__all__ = [
    "Scenario",
    "ScenarioError",
    "dump_scenario",
    "load_scenario",
    "parse_overrides",
    "preset_names",
    "read_scenario",
    "validate_scenario",
]
