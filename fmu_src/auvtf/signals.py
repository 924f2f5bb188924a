"""Declarations shared by the models and their FMU wrappers: signals and documented parameters.

The core owns what a model's signals and parameters are (name, unit, description); the FMU
layer only turns these declarations into FMI variables, so both can never drift apart.
"""

from __future__ import annotations

import math
from dataclasses import Field, dataclass, field, fields
from typing import Any, Iterator, Tuple


@dataclass(frozen=True)
class Signal:
    """A named scalar signal with its unit (FMI unit string) and a one-line description."""

    name: str
    unit: str
    description: str


def param(default: Any, unit: str, description: str) -> Any:
    """A dataclass field that documents a model parameter (exported as an FMU parameter)."""
    return field(default=default, metadata={"unit": unit, "description": description})


def parameter_fields(params_type: type) -> Iterator[Field]:
    """The documented parameter fields of a parameter dataclass, in declaration order."""
    for f in fields(params_type):
        if "unit" in f.metadata:
            yield f


def check_finite(params: Any) -> None:
    """Raise ValueError naming the first float parameter that is NaN or infinite."""
    for f in fields(params):
        value = getattr(params, f.name)
        if isinstance(value, float) and not math.isfinite(value):
            raise ValueError(f"invalid parameter {f.name} = {value!r}: must be finite")


def check_range(name: str, value: float, low: float, high: float = math.inf,
                low_open: bool = True, high_open: bool = True) -> None:
    """Raise ValueError unless value lies in the stated interval."""
    ok_low = value > low if low_open else value >= low
    ok_high = value < high if high_open else value <= high
    if not (ok_low and ok_high):
        lo = "(" if low_open else "["
        hi = ")" if high_open else "]"
        raise ValueError(f"invalid parameter {name} = {value!r}: must be in {lo}{low:g}, {high:g}{hi}")


Vec2 = Tuple[float, float]
