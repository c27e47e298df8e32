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
        raise ValueError(f"expected a number, got {value!r}")
    if not math.isfinite(value):
        raise ValueError(f"expected a finite number, got {value!r}")
    return float(value)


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


Real = Annotated[float, BeforeValidator(real)]
Positive = Annotated[float, BeforeValidator(real), AfterValidator(positive)]
NonNegative = Annotated[float, BeforeValidator(real), AfterValidator(non_negative)]
RealOrList = Annotated[Any, BeforeValidator(real_or_list)]
PositiveOrList = Annotated[Any, BeforeValidator(positive_or_list)]
NumberOrExpression = Annotated[Any, BeforeValidator(number_or_expression)]


class Section(BaseModel):
    """A section of a scenario file: unknown keys refused, no inf/nan."""

    model_config = ConfigDict(extra="forbid", validate_assignment=False, allow_inf_nan=False)
