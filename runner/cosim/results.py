"""Result files: ``<out>/<scenario>/<controller>.csv`` and ``<controller>.json``, written atomically.

CSV: a header line with the column names (``time`` first, then ``plant.*``, ``controller.*``,
``runner.*``, the order of ``auvtf.closed_loop.column_names``), then one line per communication
point; values are written as ``repr`` spells them (shortest text that reads back to the identical
double; ``runner.common.float_csv`` writes a whole table so, fast), so a write/read round trip is
exact.

JSON beside it: the scenario (as a dict, angles in rad as in ``auvtf.scenario.Scenario``), the
parameters the FMUs actually used (read back after initialization) and the overrides that were
requested, the FMUs (path, GUID, SHA-256), package versions, algorithm, steps, wall time and the
FMUs' log messages.

Atomicity (``runner.common.files.write_files``): each file is written to a temporary file in the
target directory, flushed and fsynced, and only then renamed over the final name
(``os.replace``); the CSV and the JSON are both fully written before either is renamed. A crash
leaves either the previous files or the new ones, never a half-written file under a final name.

Partial runs: a run that ended early (an FMU error, Ctrl-C during the steps, or Ctrl-C after the
last step but before its files were renamed into place) is written, with the rows completed
before, as ``<controller>.partial.csv`` and ``<controller>.partial.json`` (same format; the JSON
has a ``partial`` entry saying why and where it stopped), never under the final names; a complete
result of an earlier run under the final names is left as it was. A complete run removes the
partial files of an earlier run of the same scenario and controller. Faulted runs have a
``faults`` entry (the faults and whether and when the loop recovered, ``runner.cosim.faults``).
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import importlib.metadata
import json
import platform
from pathlib import Path
from typing import IO, Any, Callable, Dict, Iterable, List, Optional, Sequence, Tuple

import numpy as np

from ..common import float_csv, interrupt
from ..common.errors import Interrupted, ResultFileError
from ..common.files import write_files
from . import faults as _faults
from .master import RunResult

FORMAT_VERSION = 1


def result_paths(out_dir: Path | str, scenario: str, controller: str,
                 partial: bool = False) -> Tuple[Path, Path]:
    """(csv, json) paths of a run: ``<out>/<scenario>/<controller>[.partial].csv`` / ``.json``."""
    d = Path(out_dir) / scenario
    stem = f"{controller}.partial" if partial else controller
    return d / f"{stem}.csv", d / f"{stem}.json"


def package_versions() -> Dict[str, str]:
    """Versions of what produced a result (auvtf, fmpy, pythonfmu, numpy, python)."""
    import auvtf
    import fmpy

    def dist(name: str) -> str:
        try:
            return importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            return "not installed"

    # pythonfmu by metadata: importing it in a host that runs pythonfmu FMUs is not neutral.
    return {"auvtf": auvtf.__version__, "fmpy": fmpy.__version__, "pythonfmu": dist("pythonfmu"),
            "numpy": np.__version__, "python": platform.python_version()}


def metadata(result: RunResult, csv_name: str) -> Dict[str, Any]:
    """The JSON document describing a run (with ``faults`` and ``partial`` entries if they apply)."""
    meta: Dict[str, Any] = {
        "format_version": FORMAT_VERSION,
        "created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "csv": csv_name,
        "scenario": dataclasses.asdict(result.scenario),
        "controller": result.controller,
        "algorithm": result.algorithm,
        "steps": result.steps,
        "rows": result.steps + 1,
        "columns": list(result.names),
        "parameters": result.parameters,
        "overrides": result.overrides,
        "fmus": {name: dataclasses.asdict(info) for name, info in result.fmus.items()},
        "versions": package_versions(),
        "wall_time_s": result.wall_time,
        "loop_time_s": result.loop_time,
        "log": [dataclasses.asdict(rec) for rec in result.log],
    }
    block = _faults.report(result)
    if block is not None:
        meta["faults"] = block
    if result.partial is not None:
        meta["partial"] = dict(result.partial)
    return meta


def write_csv_rows(f: IO[str], names: Sequence[str], rows: Iterable[Sequence[float]]) -> None:
    """Write the result CSV's text to the open file ``f``: the header ``names``, then one line per
    row, each value as its ``repr`` (reads back to the identical double). For rows that arrive
    one by one (libcosim's ``write_result`` uses it with ``write_files``); a whole table is
    written faster, to the same bytes, by ``csv_bytes``."""
    f.write(",".join(names) + "\n")
    for row in rows:
        f.write(float_csv.repr_line(row))


def csv_bytes(names: Sequence[str], data: np.ndarray) -> bytes:
    """The result CSV of the table ``data`` (one column per name): exactly what
    ``write_csv_rows`` writes, through ``runner.common.float_csv`` (about 3x faster)."""
    return (",".join(names) + "\n").encode() + float_csv.csv_rows(data)


def write_csv(path: Path | str, names: Sequence[str], data: np.ndarray) -> None:
    """Write one CSV atomically (``names`` header, then the rows of ``data``)."""
    write_files({Path(path): csv_bytes(names, data)})


def write_result(result: RunResult, out_dir: Path | str,
                 before_commit: Optional[Callable[[], None]] = None) -> Tuple[Path, Path]:
    """Write a run's CSV and JSON atomically (``.partial`` names for a partial run); their paths.

    ``before_commit`` is called once both temporary files are complete, before the renames (the
    command's point of no return, ``runner.common.interrupt.commit``; if it raises, nothing is
    renamed).
    """
    partial = result.partial is not None
    csv_path, json_path = result_paths(out_dir, result.scenario.name, result.controller, partial)
    meta = metadata(result, csv_path.name)
    text = json.dumps(meta, indent=2, allow_nan=False) + "\n"
    write_files({
        csv_path: csv_bytes(result.names, result.data),
        json_path: lambda f: f.write(text),
    }, before_commit)
    if not partial:
        for stale in result_paths(out_dir, result.scenario.name, result.controller, True):
            stale.unlink(missing_ok=True)
    return csv_path, json_path


def keep_partial(exc: BaseException, out_dir: Path | str,
                 write: Callable[[RunResult, Path | str], Tuple[Path, Path]] = write_result) -> None:
    """Write the partial result an exception from the master carries, and name it in its message.

    For a ``SimulationError`` or ``Interrupted`` with a ``partial`` run: the files are written
    (``write``, default ``write_result``; a further Ctrl-C does not interrupt it) and
    "; partial results (k of n rows) in PATH" is appended to the one-line message; if they
    cannot be written, the reason is appended instead. An ``Interrupted`` without rows gets
    "; nothing written". No-op otherwise.
    """
    partial = getattr(exc, "partial", None)
    if not exc.args:
        return
    if partial is None:
        if isinstance(exc, Interrupted):
            exc.args = (f"{exc.args[0]}; nothing written",) + tuple(exc.args[1:])
        return
    info = partial.partial or {}
    try:
        with interrupt.shielded():
            csv_path, _ = write(partial, out_dir)
    except OSError as err:
        note = f"; the partial results could not be written: {err.strerror or err}"
    else:
        note = f"; partial results ({info.get('rows')} of {info.get('rows_planned')} rows) in {csv_path}"
    exc.args = (f"{exc.args[0]}{note}",) + tuple(exc.args[1:])


def interrupted_after_stepping(result: RunResult,
                               message: str = "interrupted before the results were written") -> Interrupted:
    """The ``Interrupted`` of a run whose stepping had finished: all its rows, marked partial."""
    exc = Interrupted(message)
    rows = result.data.shape[0]
    result.partial = {"reason": message, "rows": rows, "rows_planned": rows, "interrupted": True,
                      "instance": None, "function": None, "time": None, "status": None}
    exc.partial = result
    return exc


def read_csv(path: Path | str) -> Dict[str, np.ndarray]:
    """Read a result CSV into column name -> float array (``time`` first).

    Header names may be double-quoted (FMI Cross-Check CSV). Raises ResultFileError naming the
    file and line for a missing or unreadable file, an empty file, a header that does not start
    with ``time``, duplicate or empty column names, a row with the wrong number of fields or a
    value that is not a number.
    """
    path = Path(path)
    try:
        f = open(path, "r", encoding="utf-8", newline="")
    except OSError as exc:
        raise ResultFileError(f"{path}: cannot read: {exc.strerror or exc}") from None
    with f:
        try:
            header = f.readline()
            if not header.strip():
                raise ResultFileError(f"{path}: empty file (no header line)")
            # Names may be double-quoted, as the FMI Cross-Check rules write them ("time","x").
            names = [_unquote(n) for n in header.rstrip("\r\n").split(",")]
            if any(not n for n in names):
                raise ResultFileError(f"{path}: line 1: empty column name in the header")
            if names[0] != "time":
                raise ResultFileError(f"{path}: line 1: the first column must be 'time', got {names[0]!r}")
            dup = sorted({n for n in names if names.count(n) > 1})
            if dup:
                raise ResultFileError(f"{path}: line 1: duplicate column {dup[0]!r}")
            ncols = len(names)
            values: List[float] = []
            rows = 0
            for lineno, line in enumerate(f, start=2):
                line = line.rstrip("\r\n")
                if not line:
                    raise ResultFileError(f"{path}: line {lineno}: empty line")
                fields = line.split(",")
                if len(fields) != ncols:
                    raise ResultFileError(f"{path}: line {lineno}: {len(fields)} fields, "
                                          f"expected {ncols} (truncated or malformed file)")
                try:
                    values.extend(map(float, fields))
                except ValueError:
                    bad = next(x for x in fields if not _is_float(x))
                    raise ResultFileError(f"{path}: line {lineno}: {bad!r} is not a number") from None
                rows += 1
        except UnicodeDecodeError as exc:
            raise ResultFileError(f"{path}: not a text (UTF-8) file: {exc.reason}") from None
    if rows == 0:
        raise ResultFileError(f"{path}: no data rows")
    data = np.array(values, dtype=np.float64).reshape(rows, ncols)
    return {name: data[:, i].copy() for i, name in enumerate(names)}


def _unquote(name: str) -> str:
    """A header name without one pair of surrounding double quotes."""
    return name[1:-1] if len(name) >= 2 and name[0] == name[-1] == '"' else name


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True
