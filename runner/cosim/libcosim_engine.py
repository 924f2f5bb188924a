"""A second engine: run the exported system (``runner.cosim.osp``) in libcosim through libcosimpy.

``run_libcosim`` exports the scenario (or runs an existing export), loads
``OspSystemStructure.xml`` with libcosimpy, steps libcosim's fixed-step (Jacobi) algorithm and
returns a ``runner.cosim.master.RunResult`` with the columns of ``auvtf.closed_loop.column_names``, so
``runner.cosim.results`` writes the same CSV/JSON as for the fmpy master (``write_result`` here adds an
``engine`` block to the JSON).

Recording. A time-series observer samples every recorded variable after initialization (sample
0) and after each step s (sample s + 1), in libcosim's integer-nanosecond time; the rows take
them as ``runner.cosim.system`` says (``column_sources``), so the run takes steps + 1 libcosim
steps (the plant's extra step over [stop_time, stop_time + h] is not recorded). The ``time``
column is libcosim's time, checked to be exactly k * step_ns ns and written as the double it
hands the FMUs, ``auvtf.closed_loop.jacobi_time`` (it may differ from k * h by an ulp).

pythonfmu FMUs run on the host's interpreter; libcosimpy runs libcosim inside Python, whose
executable already has libpython loaded, so no LD_PRELOAD is needed here (a non-Python host needs
it, see the export's README). All FMUs share this interpreter's module cache: when ``auvtf`` is
already imported (as here), the FMUs run that copy; a fresh interpreter (see the tests) runs the
copy embedded in the first FMU that is instantiated.
"""

from __future__ import annotations

import ctypes
import dataclasses
import json
import os
import re
import sys
import tempfile
import time as _time
import zipfile
from ctypes import POINTER, c_double, c_int, c_int64, c_size_t, c_uint32
from pathlib import Path
from typing import Any, Callable, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple

import numpy as np
from fmpy import read_model_description

from auvtf.closed_loop import column_names, jacobi_time
from auvtf.scenario import Scenario

from ..common.errors import SimulationError, UsageError
from ..common.times import format_time
from . import params as P
from .fmus import sha256_of
from .master import FmuInfo, LogRecord, RunResult, check_module_cache
from .osp import Export, export_osp
from .system import ALGORITHM, CONTROLLER, PLANT, column_sources, columns_from_samples

ENGINE = "libcosim"
ProgressCallback = Callable[[int, int], None]
_CHUNKS = 100


def require_libcosimpy() -> None:
    """UsageError (one line) if libcosimpy is not installed."""
    import importlib.util
    if importlib.util.find_spec("libcosimpy") is None:
        raise UsageError("the libcosim engine needs libcosimpy: pip install libcosimpy")


def libcosim_versions() -> Dict[str, str]:
    """Versions of libcosimpy, libcosimc and libcosim in use."""
    import importlib.metadata as md

    from libcosimpy._internal import libcosimc

    class _Version(ctypes.Structure):
        _fields_ = [("major", c_int), ("minor", c_int), ("patch", c_int)]

    lib = libcosimc()
    out = {"libcosimpy": md.version("libcosimpy")}
    for key, fn in (("libcosimc", "cosim_libcosimc_version"), ("libcosim", "cosim_libcosim_version")):
        f = getattr(lib, fn)
        f.restype, f.argtypes = _Version, []
        v = f()
        out[key] = f"{v.major}.{v.minor}.{v.patch}"
    return out


def _last_error() -> str:
    from libcosimpy._internal import get_last_error_message
    return " ".join((get_last_error_message() or "no message").split())


class _Samples:
    """Reads a time-series observer's real samples straight through libcosimc.

    (libcosimpy 0.0.6's ``time_series_real_samples`` drops the last sample whenever sample 0 is
    among those returned, because it trims at step number 0.)
    """

    def __init__(self, observer: Any) -> None:
        from libcosimpy._internal import libcosimc
        self.observer = observer
        self.fn = libcosimc().cosim_observer_slave_get_real_samples
        self.fn.restype = c_int64
        self.fn.argtypes = [ctypes.c_void_p, c_int, c_uint32, c_int64, c_size_t,
                            POINTER(c_double), POINTER(c_int64), POINTER(c_int64)]

    def read(self, slave: int, ref: int, count: int) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        values = np.zeros(count, dtype=np.float64)
        steps = np.zeros(count, dtype=np.int64)
        times = np.zeros(count, dtype=np.int64)
        ptr = ctypes.cast(self.observer.ptr(), ctypes.c_void_p)
        got = self.fn(ptr, slave, ref, 0, count,
                      values.ctypes.data_as(POINTER(c_double)), steps.ctypes.data_as(POINTER(c_int64)),
                      times.ctypes.data_as(POINTER(c_int64)))
        if got != count:
            raise SimulationError(f"libcosim returned {got} samples of variable {ref} of slave {slave}, "
                                  f"expected {count}: {_last_error()}")
        return values, steps, times


def _read_parameters(observer: Any, index: int, variables: Sequence[Any]) -> Dict[str, Any]:
    """Parameter values of one slave from a last-value observer (what the FMU used)."""
    out: Dict[str, Any] = {}
    for kind, getter in (("Real", observer.last_real_values), ("Integer", observer.last_integer_values),
                         ("Boolean", observer.last_boolean_values), ("String", observer.last_string_values)):
        vs = [v for v in variables if v.causality == "parameter" and v.type == kind]
        if not vs:
            continue
        values = getter(index, [v.valueReference for v in vs])
        for v, x in zip(vs, values):
            out[v.name] = (x.decode("utf-8") if kind == "String" else bool(x) if kind == "Boolean" else x)
    order = [v.name for v in variables if v.name in out]
    return {name: out[name] for name in order}


_LOG_LINE = re.compile(r"^\[[^\]]*\] \[[^\]]*\] \[(\w+)\]\s*(?:\[FMI status=(\w+), category=(\w+)\]\s*)?(.*)$")


class _ConsoleLog:
    """Collects what libcosim writes to the console (file descriptors 1 and 2) while active.

    libcosim logs FMU messages and its own warnings through its console sink (stdout); the
    runner's command line promises one error line and clean output, so the log is captured
    (around each libcosim call only, so a progress bar still reaches the terminal) and returned
    as LogRecords (libcosim's lines do not name the instance).
    """

    def __init__(self) -> None:
        self.file = tempfile.TemporaryFile()
        self._saved: List[Tuple[int, int]] = []

    def __enter__(self) -> "_ConsoleLog":
        sys.stdout.flush()
        sys.stderr.flush()
        for fd in (1, 2):
            self._saved.append((fd, os.dup(fd)))
            os.dup2(self.file.fileno(), fd)
        return self

    def __exit__(self, *exc: Any) -> None:
        for fd, saved in reversed(self._saved):
            os.dup2(saved, fd)
            os.close(saved)
        self._saved = []

    def records(self) -> List[LogRecord]:
        self.file.seek(0)
        out = []
        for line in self.file.read().decode("utf-8", "replace").splitlines():
            m = _LOG_LINE.match(line)
            if m is None:
                if line.strip():
                    out.append(LogRecord("", "", "", line.strip()))
                continue
            level, status, category, message = m.groups()
            out.append(LogRecord("", (status or level).capitalize(), category or "libcosim", message.strip()))
        return out

    def close(self) -> None:
        self.file.close()


def _last_problem(records: Sequence[LogRecord]) -> str:
    """'; last log: ...' with the last error (else warning) message, or ''."""
    for wanted in (("Error", "Fatal"), ("Warning", "Discard")):
        for rec in reversed(records):
            if rec.status in wanted:
                return f"; last log: {' '.join(rec.message.split())}"
    return ""


def _vanished(module: Any) -> bool:
    origin = getattr(module, "__file__", None)
    return origin is not None and not os.path.exists(origin)


def _embedded_top_names(fmu: Path) -> set:
    """Top-level module/package names a pythonfmu FMU embeds in ``resources/``."""
    try:
        with zipfile.ZipFile(fmu) as zf:
            rels = [n[len("resources/"):] for n in zf.namelist()
                    if n.startswith("resources/") and n.endswith(".py")]
    except (OSError, zipfile.BadZipFile) as exc:
        raise SimulationError(f"cannot read {fmu}: {exc}") from None
    return {r.split("/", 1)[0].removesuffix(".py") for r in rels}


def _forget_modules(names: Iterable[str]) -> None:
    """Drop cached modules (and their submodules) whose source file no longer exists.

    libcosim unpacks each FMU into a temporary directory that it deletes with the execution; what
    the FMUs imported from there (their scripts, and ``auvtf``/``auvtf_fmi`` if this process had
    not imported them) stays cached with vanished files, so no later run could check it against
    its FMU (``check_module_cache``) or reload it. Such entries are unusable; dropping them makes
    the next FMU import its own embedded copy. Modules with existing files are never touched.
    """
    wanted = set(names)
    for name in list(sys.modules):
        if name.split(".", 1)[0] in wanted and _vanished(sys.modules.get(name)):
            del sys.modules[name]


def _forget_run_leftovers(before: set, path_before: Sequence[str]) -> None:
    """After a run: forget the modules and sys.path entries it added from vanished directories."""
    _forget_modules({m.split(".", 1)[0] for m in sys.modules if m not in before})
    keep = set(path_before)
    sys.path[:] = [p for p in sys.path if p in keep or os.path.exists(p)]


def run_export(export: Export, scenario: Scenario, controller: str,
               overrides: Optional[Mapping[str, Mapping[str, Any]]] = None,
               progress: Optional[ProgressCallback] = None) -> RunResult:
    """Run an exported system in libcosim and record the runner's columns (module docstring).

    ``scenario`` and ``controller`` must be the ones the export was made from (they give the
    grid and the column names). Raises UsageError (an FMU whose code differs from what this
    process has loaded) or SimulationError (libcosim fails to load or step).
    """
    wall_start = _time.perf_counter()
    require_libcosimpy()
    names = tuple(column_names(P.check_controller(controller)))
    for path in export.fmus.values():
        _forget_modules(_embedded_top_names(path))
        check_module_cache(path)
    variables = {inst: read_model_description(str(path)).modelVariables for inst, path in export.fmus.items()}
    before, path_before = set(sys.modules), list(sys.path)
    log = _ConsoleLog()
    try:
        data, parameters, loop_time = _simulate(export, scenario, names, variables, progress, log)
        records = log.records()
    finally:
        log.close()
        _forget_run_leftovers(before, path_before)
    fmus = {}
    for inst, path in export.fmus.items():
        md = read_model_description(str(path))
        fmus[inst] = FmuInfo(inst, md.coSimulation.modelIdentifier, str(path), md.guid, sha256_of(path),
                             md.generationTool or "")
    return RunResult(scenario, controller, ALGORITHM, names, data, parameters,
                     {k: dict(v) for k, v in (overrides or {}).items()}, fmus,
                     _time.perf_counter() - wall_start, loop_time, records)


def _simulate(export: Export, scenario: Scenario, names: Sequence[str],
              variables: Mapping[str, Sequence[Any]], progress: Optional[ProgressCallback],
              log: _ConsoleLog) -> Tuple[np.ndarray, Dict[str, Dict[str, Any]], float]:
    """Load, step and sample the exported system; returns (data, parameters, loop time).

    libcosim's console output goes to ``log``. The libcosim objects are released before
    returning or raising (so libcosim has removed its unpack directory when
    ``_forget_run_leftovers`` runs).
    """
    n = scenario.steps
    samples = n + 2
    refs = {inst: {v.name: v.valueReference for v in vs if v.type == "Real"} for inst, vs in variables.items()}
    sources = column_sources(names, refs)
    observed = sorted({(inst, var) for inst, var, _ in sources})
    run = _Execution(export, log)
    try:
        run.load()
        run.observe(refs, observed, samples)
        loop_time = run.step(n + 1, progress)
        values = run.samples(refs, observed, samples)
    finally:
        run.release()
    data = columns_from_samples(names, sources, values, [jacobi_time(k, export.step_ns) for k in range(n + 1)])
    return data, _probe_parameters(export, variables, log), loop_time


class _Execution:
    """One libcosim execution of the exported system with its time-series observer.

    The methods reach the libcosim objects only through ``self`` (never a local name), so
    ``release`` destroys them even while an exception raised by a method propagates.
    """

    def __init__(self, export: Export, log: _ConsoleLog) -> None:
        self.export = export
        self.log = log
        self.execution: Any = None
        self.series: Any = None
        self.index: Dict[str, int] = {}

    def load(self) -> None:
        """Load the system file; look up every instance's slave index."""
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

        log_output_level(CosimLogLevel.WARNING)
        try:
            with self.log:
                self.execution = CosimExecution.from_osp_config_file(str(self.export.system_file))
        except AssertionError:
            raise SimulationError(f"libcosim cannot load {self.export.system_file}: {_last_error()}"
                                  f"{_last_problem(self.log.records())}") from None
        for inst in self.export.fmus:
            i = self.execution.slave_index_from_instance_name(inst)
            if i is None:
                raise SimulationError(f"libcosim has no slave named {inst!r} in {self.export.system_file}")
            self.index[inst] = i

    def observe(self, refs: Mapping[str, Mapping[str, int]], observed: Sequence[Tuple[str, str]],
                samples: int) -> None:
        """A time-series observer of every ``observed`` (instance, variable), room for ``samples``."""
        from libcosimpy.CosimEnums import CosimVariableType
        from libcosimpy.CosimObserver import CosimObserver

        self.series = CosimObserver.create_time_series(buffer_size=samples + 1)
        if not self.execution.add_observer(self.series):
            raise SimulationError(f"libcosim: cannot add an observer: {_last_error()}")
        for inst, var in observed:
            if not self.series.start_time_series(self.index[inst], refs[inst][var], CosimVariableType.REAL):
                raise SimulationError(f"libcosim: cannot observe {inst}.{var}: {_last_error()}")

    def step(self, total: int, progress: Optional[ProgressCallback]) -> float:
        """``total`` steps in about _CHUNKS calls (progress after each); returns the loop's wall time."""
        loop_start = _time.perf_counter()
        chunk = max(1, total // _CHUNKS)
        done = 0
        while done < total:
            count = min(chunk, total - done)
            with self.log:
                ok = self.execution.step(count)
            if not ok:
                t = self.execution.status().current_time / 1e9
                at = format_time(t, self.export.step_ns / 1e9)
                raise SimulationError(f"libcosim: the step from t = {at} s failed: {_last_error()}"
                                      f"{_last_problem(self.log.records())}")
            done += count
            if progress is not None:
                progress(done, total)
        return _time.perf_counter() - loop_start

    def samples(self, refs: Mapping[str, Mapping[str, int]], observed: Sequence[Tuple[str, str]],
                samples: int) -> Dict[Tuple[str, str], np.ndarray]:
        """The ``samples`` values of every observed variable, checked to lie on the grid k * step_ns."""
        reader = _Samples(self.series)
        step_ns = self.export.step_ns
        expected = np.arange(samples, dtype=np.int64)
        out: Dict[Tuple[str, str], np.ndarray] = {}
        for inst, var in observed:
            values, steps, times = reader.read(self.index[inst], refs[inst][var], samples)
            if not (np.array_equal(steps, expected) and np.array_equal(times, expected * step_ns)):
                raise SimulationError(f"libcosim samples of {inst}.{var} are not on the grid "
                                      f"k * {step_ns} ns")
            out[(inst, var)] = values
        return out

    def release(self) -> None:
        with self.log:  # destroys the execution: libcosim frees the FMUs and its unpack directory
            self.execution = self.series = None


def _probe_parameters(export: Export, variables: Mapping[str, Sequence[Any]],
                      log: _ConsoleLog) -> Dict[str, Dict[str, Any]]:
    """The parameter values the FMUs of the exported system use, read back from libcosim.

    A last-value observer fetches every variable of every FMU after every step (which
    slows the stepping of the whole run), so the values are read from a second execution of the same system
    after one step.
    """
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimObserver import CosimObserver

    execution = last = None
    try:
        with log:
            execution = CosimExecution.from_osp_config_file(str(export.system_file))
            last = CosimObserver.create_last_value()
            ok = execution.add_observer(last) and execution.step(1)
        if not ok:
            raise SimulationError(f"libcosim: reading back the parameters failed: {_last_error()}"
                                  f"{_last_problem(log.records())}")
        return {inst: _read_parameters(last, execution.slave_index_from_instance_name(inst), variables[inst])
                for inst in export.fmus}
    finally:
        with log:
            execution = last = None


def run_libcosim(scenario: Scenario, controller: str = "proposed",
                 controller_params: Optional[Mapping[str, Any]] = None,
                 plant_params: Optional[Mapping[str, Any]] = None,
                 progress: Optional[ProgressCallback] = None,
                 fmu_dir: Optional[Path | str] = None,
                 export_dir: Optional[Path | str] = None) -> RunResult:
    """Export ``scenario`` with ``controller`` (``runner.cosim.osp.export_osp``) and run it in libcosim.

    The export goes to ``export_dir`` if given (kept), else to a temporary directory (removed).
    Returns a RunResult shaped like the fmpy master's (algorithm ``jacobi``). Raises UsageError
    (unknown controller or parameter, missing FMU, step not representable) or SimulationError.
    """
    wall_start = _time.perf_counter()
    require_libcosimpy()
    overrides = {PLANT: dict(plant_params or {}), CONTROLLER: dict(controller_params or {})}
    if export_dir is not None:
        export = export_osp(scenario, controller, export_dir, controller_params, plant_params, fmu_dir)
        result = run_export(export, scenario, controller, overrides, progress)
    else:
        with tempfile.TemporaryDirectory(prefix="auvtf_osp_") as tmp:
            export = export_osp(scenario, controller, tmp, controller_params, plant_params, fmu_dir)
            result = run_export(export, scenario, controller, overrides, progress)
        # The temporary copies are gone: name the built FMUs they were copied from.
        result.fmus = {inst: dataclasses.replace(info, path=str(export.sources[inst]))
                       for inst, info in result.fmus.items()}
    result.wall_time = _time.perf_counter() - wall_start
    return result


def write_result(result: RunResult, out_dir: Path | str,
                 before_commit: Optional[Callable[[], None]] = None) -> Tuple[Path, Path]:
    """``runner.cosim.results.write_result`` (``.partial`` names for a partial run, ``before_commit``
    before the renames) plus an ``engine`` block (libcosim versions) in the JSON."""
    from . import results
    partial = result.partial is not None
    csv_path, json_path = results.result_paths(out_dir, result.scenario.name, result.controller, partial)
    meta = results.metadata(result, csv_path.name)
    meta["engine"] = dict(name=ENGINE, **libcosim_versions())
    text = json.dumps(meta, indent=2, allow_nan=False) + "\n"
    rows = result.data.tolist()
    results.write_files({csv_path: lambda f: results.write_csv_rows(f, result.names, rows),
                         json_path: lambda f: f.write(text)}, before_commit)
    if not partial:
        for stale in results.result_paths(out_dir, result.scenario.name, result.controller, True):
            stale.unlink(missing_ok=True)
    return csv_path, json_path
