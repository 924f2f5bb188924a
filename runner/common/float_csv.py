"""A float64 table as CSV text, every value spelled as Python's ``repr`` spells it, fast.

``repr`` of a float writes the shortest digits that read back to the same double. It costs about
0.5 us a value: a Scenario 1 result (8001 rows x 55 columns) took 0.22 s to write, more than
its co-simulation. orjson writes a whole numpy array in about 20 ms with the same digits (Ryu's
shortest and nearest, halfway ties to even, as ``repr``) but spells two ranges differently,
which ``csv_rows`` respells:

- a negative one-digit exponent: orjson ``1.5e-7``, ``repr`` ``1.5e-07``;
- decimal exponent -5 (1e-5 <= |x| < 1e-4): orjson ``0.000015``, ``repr`` ``1.5e-05``.

orjson writes NaN and infinities as ``null``: a table with any of them is written with ``repr``
itself, as is every table if the installed orjson spells the probe values of ``PROBE`` in any
other way than ``repr`` (checked once per process; one line on stderr says so).
"""

from __future__ import annotations

import re
import sys
from typing import Iterable, List, Optional, Sequence

import numpy as np

#: Values at every edge of the two spellings (positional / scientific at 1e-4 and 1e16, the
#: exponent -5 range, one- and two-digit exponents, subnormals, signed zero, the extremes).
PROBE: Sequence[float] = (0.0, -0.0, 1.0, -1.0, 0.1, 0.30000000000000004, 100.0, 123456.789,
                          1e-4, 9.999999999999999e-05, 1e-05, 1.5e-05, -2.5e-05, 9.99e-06, 1e-06,
                          1.234e-07, -3.5e-06, 1e-09, 1e-10, 1.5e-10, 5e-324, 2.2250738585072014e-308,
                          1e15, 9999999999999998.0, 1e16, 1.2345e17, 1e21, 1e22, 1e100, 1e300,
                          1.7976931348623157e308, -1.7976931348623157e308, 1.0000000000000002,
                          0.00012, 0.000100001, 10.00001, 100.00002, -0.00001, 2.5e-5)

_ONE_DIGIT_EXPONENT = re.compile(rb"e-([1-9])(?=[,\]])")
_EXPONENT_MINUS_5 = re.compile(rb"0\.0000([1-9])(\d*)")
_DIGITS = frozenset(b"0123456789")
_CHECKED: List[bool] = []


def repr_line(row: Sequence[float]) -> str:
    """The definition: one CSV line, the row's values as ``repr`` joined by commas."""
    return ",".join(map(repr, row)) + "\n"


def repr_rows(rows: Iterable[Sequence[float]]) -> str:
    """``repr_line`` of every row, concatenated."""
    return "".join(map(repr_line, rows))


def _exponent_minus_5(m: "re.Match[bytes]") -> bytes:
    # "0.0000" inside a longer number (10.00001) is not a value of its own
    if m.start() and m.string[m.start() - 1] in _DIGITS:
        return m.group(0)
    first, rest = m.group(1), m.group(2)
    return first + (b"." + rest if rest else b"") + b"e-05"


def _orjson_rows(data: np.ndarray) -> bytes:
    import orjson
    text = orjson.dumps(np.ascontiguousarray(data, dtype=np.float64), option=orjson.OPT_SERIALIZE_NUMPY)
    text = _ONE_DIGIT_EXPONENT.sub(rb"e-0\1", text)
    text = _EXPONENT_MINUS_5.sub(_exponent_minus_5, text)
    return text[2:-2].replace(b"],[", b"\n") + b"\n"


def orjson_agrees() -> bool:
    """Whether the orjson path spells ``PROBE`` (as one row and as one column) as ``repr`` does;
    checked once per process."""
    if not _CHECKED:
        probe = np.array(PROBE, dtype=np.float64)
        ok = all(_orjson_rows(t) == repr_rows(t.tolist()).encode() for t in (probe[None, :], probe[:, None]))
        if not ok:
            import importlib.metadata
            sys.stderr.write(f"note: orjson {importlib.metadata.version('orjson')} spells floats unlike repr; "
                             "result CSVs are written with repr (slower)\n")
        _CHECKED.append(ok)
    return _CHECKED[0]


def csv_rows(data: np.ndarray, fast: Optional[bool] = None) -> bytes:
    """The rows of the 2-D table ``data``, as float64, as CSV lines (UTF-8), byte for byte
    ``repr_rows(data.tolist())``. Default: orjson when it agrees and every value is finite;
    ``fast=False`` takes ``repr`` itself, ``fast=True`` orjson (for tests: NaN becomes null)."""
    data = np.asarray(data, dtype=np.float64)
    if data.ndim != 2:
        raise ValueError(f"a CSV table is 2-D, not of shape {data.shape}")
    if data.shape[0] == 0 or data.shape[1] == 0:
        return repr_rows(data.tolist()).encode()
    if fast is None:
        fast = bool(np.isfinite(data).all()) and orjson_agrees()
    return _orjson_rows(data) if fast else repr_rows(data.tolist()).encode()
