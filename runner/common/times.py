"""Times in messages, rounded to the precision of the step: ``t = 329.9 s``, not
``t = 329.90000000000003 s`` (k h in floating point, or libcosim's nanosecond grid).

Imports only the standard library.
"""

from __future__ import annotations

import math

#: Most decimals a step can ask for (a step of 1e-12 s or one that has no short decimal form).
MAX_DECIMALS = 12


def decimals(step: float) -> int:
    """The number of decimals that write ``step`` (0.1 -> 1, 0.025 -> 3, 1 -> 0, 2.5 -> 1)."""
    if not (math.isfinite(step) and step > 0):
        return MAX_DECIMALS
    for d in range(MAX_DECIMALS + 1):
        if abs(round(step, d) - step) <= 1e-9 * step:
            return d
    return MAX_DECIMALS


def format_time(t: float, step: float) -> str:
    """``t`` with the decimals of ``step`` (``format_time(329.90000000000003, 0.1) == '329.9'``)."""
    if not math.isfinite(t):
        return repr(t)
    return f"{t:.{decimals(step)}f}"
