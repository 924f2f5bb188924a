"""TOML text of a scenario document (what ``tomllib`` reads back into the identical dict).

Floats are written with ``repr`` (the shortest text that reads back to the same double), so a
scenario a campaign writes for a run parses to bit-identical numbers: the replay of a run is
the run. Handles what scenario files hold: strings, booleans, integers, floats, arrays of them,
tables, sub-tables (``[controller.proposed]``) and arrays of tables (``[[setpoint]]``).
"""

from __future__ import annotations

import json
import math
import re
from typing import Any, List, Mapping, Sequence

_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def _key(key: str) -> str:
    return key if _BARE_KEY.match(key) else json.dumps(key)


def _is_table(value: Any) -> bool:
    return isinstance(value, Mapping)


def _is_table_array(value: Any) -> bool:
    return isinstance(value, (list, tuple)) and bool(value) and all(isinstance(v, Mapping) for v in value)


def value_text(value: Any) -> str:
    """One TOML value (not a table)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)           # JSON escapes are valid TOML basic-string escapes
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(value_text(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} {value!r} as TOML")


def _write(lines: List[str], path: Sequence[str], table: Mapping[str, Any]) -> None:
    for key, value in table.items():
        if not _is_table(value) and not _is_table_array(value):
            lines.append(f"{_key(key)} = {value_text(value)}")
    for key, value in table.items():
        name = ".".join(_key(k) for k in (*path, key))
        if _is_table(value):
            lines += ["", f"[{name}]"]
            _write(lines, (*path, key), value)
        elif _is_table_array(value):
            for item in value:
                lines += ["", f"[[{name}]]"]
                _write(lines, (*path, key), item)


def toml_text(doc: Mapping[str, Any], header: Sequence[str] = ()) -> str:
    """The document as TOML, after ``header`` comment lines."""
    lines = [f"# {h}" for h in header]
    _write(lines, (), doc)
    return "\n".join(lines) + "\n"
