"""Plants in the paper's form (1): the built-in ones and a registry for users' own."""

from .base import (
    PLANT_FUNCTION_TYPE,
    PLANT_SIGNATURE,
    Plant,
    PlantArrays,
    PlantData,
    PlantDynamics,
    check_plant,
    plant_dynamics,
)
from .double_integrator import DOUBLE_INTEGRATOR
from .single_pendulum import SINGLE_PENDULUM
from .two_pendulums import TWO_PENDULUMS

_REGISTRY: dict[str, Plant] = {}


def register_plant(plant: Plant, *, replace: bool = False, check: bool = True) -> Plant:
    """Make ``plant`` available to scenarios as ``plant.name = "<plant.name>"``.

    With ``check`` (the default) its dynamics are checked first (:func:`check_plant`): a plant
    the loop could not run is refused here, with one line, rather than failing inside a run.
    """
    if not isinstance(plant, Plant):
        raise ValueError(f"register_plant: expected a fuzzyftc.Plant, got {type(plant).__name__}")
    if plant.name in _REGISTRY and not replace and _REGISTRY[plant.name] is not plant:
        raise ValueError(f"a plant named {plant.name!r} is already registered (pass replace=True)")
    if check:
        check_plant(plant)
    _REGISTRY[plant.name] = plant
    return plant


def get_plant(name: str) -> Plant:
    """The registered plant called ``name`` (``KeyError`` naming the known ones otherwise)."""
    try:
        return _REGISTRY[name]
    except KeyError:
        raise KeyError(f"unknown plant {name!r}; known plants: {', '.join(sorted(_REGISTRY))}") from None


def plant_names() -> list[str]:
    """The names of the registered plants, sorted."""
    return sorted(_REGISTRY)


# the built-in plants are checked by the test suite (test_plants.py), not at every import
register_plant(TWO_PENDULUMS, check=False)
register_plant(SINGLE_PENDULUM, check=False)
register_plant(DOUBLE_INTEGRATOR, check=False)

__all__ = [
    "PLANT_FUNCTION_TYPE",
    "PLANT_SIGNATURE",
    "Plant",
    "check_plant",
    "PlantArrays",
    "PlantData",
    "PlantDynamics",
    "plant_dynamics",
    "register_plant",
    "get_plant",
    "plant_names",
    "TWO_PENDULUMS",
    "SINGLE_PENDULUM",
    "DOUBLE_INTEGRATOR",
]
