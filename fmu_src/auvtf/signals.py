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
    """A named scalar signal with its unit (FMI unit string), a one-line description and, for an
    input, the start value an FMU declares (together the inputs' start values are a valid
    operating point, so an FMU runs on its own)."""

    name: str
    unit: str
    description: str
    start: float = 0.0


#: The measured attitude: the plant outputs it, every controller reads it (same names, same order).
#: As inputs they start at the identity (level attitude).
ROTATION_SIGNALS: Tuple[Signal, ...] = tuple(
    Signal(f"R{i}{j}", "1", f"body-to-NED rotation matrix, row {i} column {j}", 1.0 if i == j else 0.0)
    for i in (1, 2, 3) for j in (1, 2, 3)
)

#: The measured body rates, plant output and controller input.
RATE_SIGNALS: Tuple[Signal, ...] = (
    Signal("omega_x", "rad/s", "body roll rate p"),
    Signal("omega_y", "rad/s", "body pitch rate q"),
    Signal("omega_z", "rad/s", "body yaw rate r"),
)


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
