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


@dataclass(frozen=True)
class Bounds:
    """The admissible interval of a numeric parameter, as its ``validate()`` enforces it (declared
    for documentation: ``python -m runner info``; ``tests/test_param_ranges.py`` holds every
    declaration to what ``validate()`` accepts)."""

    low: float = -math.inf
    high: float = math.inf
    low_open: bool = True
    high_open: bool = True

    def text(self) -> str:
        """``(0, inf)``, ``[1, 1000]``, ``(0, 2 pi)``: the interval as the messages write it."""
        def num(x: float) -> str:
            return "2 pi" if x == 2.0 * math.pi else ("-inf" if x == -math.inf else "inf" if x == math.inf
                                                      else f"{x:g}")
        lo = "(" if self.low_open or math.isinf(self.low) else "["
        hi = ")" if self.high_open or math.isinf(self.high) else "]"
        return f"{lo}{num(self.low)}, {num(self.high)}{hi}"


#: The two intervals most parameters have.
POSITIVE = Bounds(0.0)
NONNEGATIVE = Bounds(0.0, low_open=False)



def reduce_fields(obj: Any) -> Tuple[Any, ...]:
    """``__reduce__`` of the core's dataclasses: rebuilt by their constructor from their fields.

    Compiled (``auvtf.compiled``) an instance has no ``__dict__`` for pickle to restore, and a
    frozen one refuses ``setattr``; a rebuilt one is the same in either variant (process pools
    and campaign workers pickle scenarios and parameters)."""
    return (type(obj), tuple(getattr(obj, f.name) for f in fields(obj)))

def param(default: Any, unit: str, description: str, *, bounds: Bounds | None = None,
          choices: Tuple[str, ...] | None = None, constraint: str = "") -> Any:
    """A dataclass field that documents a model parameter (exported as an FMU parameter): its
    unit, description and what ``validate()`` admits (``bounds``, ``choices`` and a
    ``constraint`` on several parameters, as text); no bounds and no choices = any finite value."""
    return field(default=default, metadata={"unit": unit, "description": description, "bounds": bounds,
                                            "choices": choices, "constraint": constraint})


def admissible(f: Field) -> str:
    """What a documented parameter admits, as one line: its interval or its choices, and its
    constraint with other parameters."""
    meta = f.metadata
    if meta.get("choices"):
        text = " | ".join(meta["choices"])
    elif meta.get("bounds") is not None:
        text = meta["bounds"].text()
    else:
        text = {"float": "any finite value", "int": "any integer", "str": "any text"}.get(
            str(getattr(f.type, "__name__", f.type)), "any")
    return f"{text}; {meta['constraint']}" if meta.get("constraint") else text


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
