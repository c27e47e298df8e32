"""Value types of scenario sections, shared by the scenario schema and the controllers' sections.

Each checks one thing at the boundary and says what was wrong; pydantic adds the key.
"""

from __future__ import annotations

import math
from typing import Annotated, Any

from pydantic import AfterValidator, BaseModel, BeforeValidator, ConfigDict


def real(value):
    """A finite real number (``true``/``false`` and strings are not numbers)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"expected a number, got {_short(value)}")
    try:
        number = float(value)
    except OverflowError:
        raise ValueError(f"expected a finite number, got an integer of {len(str(abs(value)))} digits") from None
    if not math.isfinite(number):
        raise ValueError(f"expected a finite number, got {value!r}")
    return number


def _short(value, limit: int = 80) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 20] + f"... ({len(text)} characters)"


def positive(value):
    if value <= 0:
        raise ValueError(f"must be > 0, got {value!r}")
    return value


def non_negative(value):
    if value < 0:
        raise ValueError(f"must be >= 0, got {value!r}")
    return value


def real_or_list(value):
    """A number, or a list of numbers (one per subsystem / output / state)."""
    if isinstance(value, list):
        if not value:
            raise ValueError("expected a number or a non-empty list of numbers, got []")
        return [real(v) for v in value]
    return real(value)


def positive_or_list(value):
    """A number > 0, or a list of them."""
    value = real_or_list(value)
    for v in value if isinstance(value, list) else [value]:
        positive(v)
    return value


def number_or_expression(value):
    """A number, or an expression string checked later against the plant's names."""
    if isinstance(value, str):
        if not value.strip():
            raise ValueError("expected a number or an expression, got an empty string")
        return value
    return real(value)


def count(value):
    """An integer given as an integer (not ``true``, not ``2.5``)."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f"expected an integer, got {_short(value)}")
    return value


Real = Annotated[float, BeforeValidator(real)]
Count = Annotated[int, BeforeValidator(count)]
Positive = Annotated[float, BeforeValidator(real), AfterValidator(positive)]
NonNegative = Annotated[float, BeforeValidator(real), AfterValidator(non_negative)]
RealOrList = Annotated[Any, BeforeValidator(real_or_list)]
PositiveOrList = Annotated[Any, BeforeValidator(positive_or_list)]
NumberOrExpression = Annotated[Any, BeforeValidator(number_or_expression)]


class Section(BaseModel):
    """A section of a scenario file: unknown keys refused, no inf/nan, and frozen once validated
    (a validated scenario cannot be changed into an invalid one; make a new one instead)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)


_FROZEN = "a validated scenario cannot be changed; make a new one with Scenario.replace({...}) or load_scenario"


class FrozenList(list):
    """A list that refuses changes (the resolved lists of a validated scenario)."""

    def _refuse(self, *args, **kwargs):
        raise TypeError(_FROZEN)

    __setitem__ = __delitem__ = __iadd__ = __imul__ = _refuse
    append = extend = insert = pop = remove = clear = sort = reverse = _refuse

    def __reduce__(self):  # pickles (for Dask workers) as a plain list, frozen again on validation
        return (list, (list(self),))


class FrozenDict(dict):
    """A dict that refuses changes."""

    def _refuse(self, *args, **kwargs):
        raise TypeError(_FROZEN)

    __setitem__ = __delitem__ = __ior__ = _refuse
    pop = popitem = clear = update = setdefault = _refuse

    def __reduce__(self):
        return (dict, (dict(self),))


def freeze(value):
    """``value`` with every list and dict in it (at any depth) made read-only."""
    if isinstance(value, dict):
        return FrozenDict({k: freeze(v) for k, v in value.items()})
    if isinstance(value, list):
        return FrozenList(freeze(v) for v in value)
    return value


def set_resolved(section: BaseModel, name: str, value) -> None:
    """Fill in a resolved value of a frozen section, inside its own validation only."""
    object.__setattr__(section, name, value)


def freeze_section(section: BaseModel) -> None:
    """Make the lists and dicts of a validated section (and its sub-sections) read-only."""
    for name in type(section).model_fields:
        value = getattr(section, name)
        if isinstance(value, BaseModel):
            freeze_section(value)
        elif isinstance(value, list) and value and all(isinstance(v, BaseModel) for v in value):
            for item in value:
                freeze_section(item)
            set_resolved(section, name, FrozenList(value))
        elif isinstance(value, (list, dict)):
            set_resolved(section, name, freeze(value))
