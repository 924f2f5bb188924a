"""The fmpy co-simulation master: plant FMU + controller FMU, Gauss-Seidel or Jacobi.

It performs exactly the algorithm of the in-process reference ``auvtf.closed_loop.simulate``
(docs/interface.md, "The runner's algorithm") on the FMUs ``<fmu_dir>/AuvPlant.fmu`` (instance ``plant``) and
``<fmu_dir>/<ControllerSpec.fmu_name>.fmu`` (instance ``controller``). Per communication
point k (Gauss-Seidel: t = ``Scenario.time(k)`` = k h, every step of length h):

- Gauss-Seidel: read the plant outputs at t; set the controller inputs (plant outputs,
  ``Scenario.setpoint(t)``, the torques applied over the previous interval); controller doStep;
  read its outputs; applied = ``Scenario.saturate(command)``; set the plant inputs (applied,
  ``Scenario.disturbance(t)``); plant doStep (not at the last point t = stop_time).
- Jacobi (libcosim's fixed-step algorithm on the exported system, where the saturation is an
  FMU of its own): every FMU steps on the values transferred after the previous step, so the
  controller's command reaches the plant two steps later (its initial outputs before that);
  setpoint and disturbance are not delayed, and the controller gets the torques applied over the
  previous interval, as in Gauss-Seidel. Its time grid is libcosim's integer nanoseconds,
  t_k = ``jacobi_time(k, step_ns)``, and both FMUs step by t_(k+1) - t_k.
- Jacobi direct (``jacobi-direct``): the same, with the saturation on the connection instead of
  an FMU of its own, as in a plain Jacobi master: the command reaches the plant one step later.

The controller's ``delay_steps`` follows the topology (0, 2, 1 steps) and its
``predictor_torque_limit`` the scenario's limit (``auvtf.closed_loop.coupling_parameters``),
unless the caller sets them or the controller FMU has no such parameter (one of another make).

Row k of the result holds ``column_names(controller)``: t, the plant's outputs at t, the
controller's outputs of its step at t and the runner's signals held over [t, t + h].

Faults (``runner.cosim.faults``): sensor faults change the controller's R and omega inputs after they
are copied from the plant's outputs, actuator faults the applied torques after the saturation,
disturbance faults the disturbance; a faulted run has the extra column ``runner.fault_active``.

Nothing is lost: a non-OK status or Ctrl-C (SIGINT: the flag of ``runner.common.interrupt``, set
by a handler that does nothing else, checked once per communication point; a second Ctrl-C
raises at once) ends the run with a ``SimulationError`` or ``Interrupted`` whose ``partial`` is a
``RunResult`` of the rows completed before (marked by ``RunResult.partial``); the command line
writes it as ``<controller>.partial.csv``. Times in messages have the decimals of the step.

Speed: all value-reference and value arrays are preallocated; the FMUs write their outputs
straight into the preallocated result array (one fmi2GetReal per FMU and step, through ctypes
prototypes of the raw FMI functions that take plain addresses) and the plant reads its inputs
straight from the result row, so the loop allocates nothing but Python floats. Every FMI status
is checked; a non-OK status raises ``SimulationError`` with the instance's last log line. FMU
log messages are captured (``loggingOn``) through fmpy's printf proxy and returned.
"""

from __future__ import annotations

import atexit
import ctypes
import math
import shutil
import sys
import tempfile
import time as _time
import zipfile
from ctypes import CFUNCTYPE, byref, c_char_p, c_double, c_int, c_size_t, c_uint, c_void_p
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException, calloc, free
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
from fmpy.logging import addLoggerProxy

from auvtf import controller as controller_model
from auvtf import plant as plant_model
from auvtf.closed_loop import (ALGORITHMS, RUNNER_SIGNALS, column_names, coupling_parameters, jacobi_time,
                               step_nanoseconds)
from auvtf.registry import controller_spec
from auvtf.scenario import Scenario

from ..common import interrupt
from ..common.errors import Interrupted, SimulationError, UsageError
from ..common.times import format_time
from . import params as P
from .faults import FAULT_COLUMN, Fault, FaultInjector
from .fmus import fmu_file, sha256_of

PLANT_MODEL = "AuvPlant"
PLANT_INSTANCE = "plant"
CONTROLLER_INSTANCE = "controller"
#: Plant parameters the runner sets from the scenario's initial state (not overridable).
INITIAL_STATE_PARAMETERS = ("phi0", "theta0", "psi0", "omega_x0", "omega_y0", "omega_z0")
#: Which runner signal drives each plant input.
PLANT_INPUT_SOURCES = {"tau_y": "tau_y_applied", "tau_z": "tau_z_applied", "tau_d_x": "tau_d_x",
                       "tau_d_y": "tau_d_y", "tau_d_z": "tau_d_z"}
#: Controller inputs the runner computes (the rest are plant outputs of the same name).
CONTROLLER_RUNNER_INPUTS = ("theta_d", "psi_d", "tau_y_applied", "tau_z_applied")
STATUS_NAMES = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
_ERROR, _FATAL = 3, 4

# Raw FMI 2.0 prototypes taking plain integer addresses (no per-call ctypes conversions).
_ARRAY_FN = CFUNCTYPE(c_int, c_void_p, c_void_p, c_size_t, c_void_p)
_DO_STEP_FN = CFUNCTYPE(c_int, c_void_p, c_double, c_double, c_int)

ProgressCallback = Callable[[int, int], None]


@dataclass(frozen=True)
class LogRecord:
    """One message an FMU sent to the logger callback."""

    instance: str
    status: str
    category: str
    message: str


@dataclass(frozen=True)
class FmuInfo:
    """Provenance of one FMU used in a run."""

    instance: str
    model_identifier: str
    path: str
    guid: str
    sha256: str
    generation_tool: str


@dataclass
class RunResult:
    """Columns (``names``, one per column of ``data``) plus what is needed to reproduce the run."""

    scenario: Scenario
    controller: str
    algorithm: str
    names: Tuple[str, ...]
    data: np.ndarray
    parameters: Dict[str, Dict[str, Any]]
    overrides: Dict[str, Dict[str, Any]]
    fmus: Dict[str, FmuInfo]
    wall_time: float
    loop_time: float
    log: List[LogRecord] = field(default_factory=list)
    #: The scenario's faults (``runner.cosim.faults.Fault``), applied between the FMUs.
    faults: Tuple[Fault, ...] = ()
    #: None for a complete run; else why it ended early (reason, rows, rows_planned, instance, ...).
    partial: Optional[Dict[str, Any]] = None

    @property
    def steps(self) -> int:
        """Number of communication steps (rows - 1)."""
        return self.data.shape[0] - 1

    @property
    def columns(self) -> Dict[str, np.ndarray]:
        """Column name -> 1-D array (views into ``data``), ``time`` first."""
        return {name: self.data[:, i] for i, name in enumerate(self.names)}

    def column(self, name: str) -> np.ndarray:
        """One column by name."""
        return self.data[:, self.names.index(name)]


_EXTRACT_ROOT: Optional[str] = None
_EXTRACTED: Dict[str, str] = {}


def _extracted(path: Path, sha256: str) -> str:
    """The FMU unzipped once per process and file content (removed at exit).

    Reused across runs: repeated runs in one process skip the unzip, and the in-process Python
    modules a pythonfmu FMU imported from its resources stay backed by their files.
    """
    global _EXTRACT_ROOT
    if sha256 not in _EXTRACTED:
        if _EXTRACT_ROOT is None:
            _EXTRACT_ROOT = tempfile.mkdtemp(prefix="auvtf_runner_")
            atexit.register(shutil.rmtree, _EXTRACT_ROOT, True)
        target = tempfile.mkdtemp(prefix=f"{path.stem}_", dir=_EXTRACT_ROOT)
        extract(str(path), unzipdir=target)
        _EXTRACTED[sha256] = target
    return _EXTRACTED[sha256]


def check_module_cache(path: Path) -> None:
    """Refuse an FMU whose Python code this process would silently replace by other code.

    A pythonfmu FMU runs in the host's interpreter and shares its module cache: a module or
    package the FMU embeds in ``resources/`` but that this process has already imported (the
    runner itself imports ``auvtf``; a previous run may have imported the FMU's script) is NOT
    loaded from the FMU. Running is only faithful if those files are identical; otherwise the FMU
    is stale with respect to the source tree (or another build was loaded before), and the
    result would not correspond to the recorded FMU hash.
    """
    try:
        with zipfile.ZipFile(path) as zf:
            embedded = {n[len("resources/"):]: n for n in zf.namelist()
                        if n.startswith("resources/") and n.endswith(".py")}
            for rel, member in sorted(embedded.items()):
                top = rel.split("/", 1)[0]
                name = top[:-3] if top.endswith(".py") else top
                module = sys.modules.get(name)
                origin = getattr(module, "__file__", None) if module is not None else None
                if origin is None:
                    continue
                host = Path(origin) if top.endswith(".py") else Path(origin).parent / rel.split("/", 1)[1]
                if not host.is_file() or host.read_bytes() != zf.read(member):
                    raise UsageError(
                        f"{path.name} embeds {rel} that differs from the {name!r} this process has "
                        f"already loaded ({host}); the FMU would run the loaded code: rebuild the FMUs "
                        "(`python -m runner build`) or run in a fresh process")
    except (OSError, zipfile.BadZipFile) as exc:
        raise SimulationError(f"cannot read {path}: {exc}") from None


class LogSink:
    """The FMI logger callback (shared by both instances): keeps every message, never raises."""

    def __init__(self) -> None:
        self.raw: List[Tuple[bytes, int, Optional[bytes], Optional[bytes]]] = []
        self.callbacks = fmi2CallbackFunctions()
        self._logger = fmi2CallbackLoggerTYPE(self._log)
        self.callbacks.logger = self._logger
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        # Replaces the logger by a native proxy that formats printf arguments, then calls ours.
        addLoggerProxy(byref(self.callbacks))

    def _log(self, env: Any, instance: Optional[bytes], status: int, category: Optional[bytes],
             message: Optional[bytes]) -> None:
        self.raw.append((instance or b"", status, category, message))

    @staticmethod
    def _text(b: Optional[bytes]) -> str:
        return b.decode("utf-8", "replace") if b else ""

    def records(self) -> List[LogRecord]:
        return [LogRecord(self._text(i), STATUS_NAMES[s] if 0 <= s < len(STATUS_NAMES) else str(s),
                          self._text(c), self._text(m)) for i, s, c, m in self.raw]

    def last_line(self, instance: str) -> Optional[str]:
        key = instance.encode()
        for i, _, _, m in reversed(self.raw):
            if i == key:
                return " ".join(self._text(m).split())
        return None


class FmuInstance:
    """One FMU instance: model description, raw FMI functions, status bookkeeping."""

    def __init__(self, name: str, path: Path, sink: LogSink) -> None:
        self.name = name
        self.path = path
        self.sink = sink
        self.fmu: Optional[FMU2Slave] = None
        self.component: Optional[int] = None
        self.fatal = False
        self.errored = False
        self.initialized = False
        self.unzip_dir: Optional[str] = None
        self.step: Optional[float] = None       # the communication step (times in messages)
        if not path.is_file():
            raise UsageError(f"FMU not found: {path} (build it with `python -m runner build`)")
        try:
            self.md = read_model_description(str(path))
        except Exception as exc:
            raise SimulationError(f"{name}: cannot read the model description of {path}: {exc}") from None
        if self.md.coSimulation is None:
            raise SimulationError(f"{name}: {path} is not a co-simulation FMU")
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.info = FmuInfo(name, self.md.coSimulation.modelIdentifier, str(path), self.md.guid,
                            sha256_of(path), self.md.generationTool or "")

    # -- life cycle ------------------------------------------------------------------------

    def instantiate(self) -> None:
        check_module_cache(self.path)
        try:
            self.unzip_dir = _extracted(self.path, self.info.sha256)
            self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzip_dir,
                                 modelIdentifier=self.info.model_identifier, instanceName=self.name)
        except Exception as exc:
            raise SimulationError(f"{self.name}: cannot load {self.path}: {exc}",
                                  instance=self.name) from None
        dll = self.fmu.dll
        addr = lambda fn: ctypes.cast(getattr(dll, fn), c_void_p).value  # noqa: E731
        self.get_real = _ARRAY_FN(addr("fmi2GetReal"))
        self.set_real = _ARRAY_FN(addr("fmi2SetReal"))
        self.do_step = _DO_STEP_FN(addr("fmi2DoStep"))
        try:
            self.fmu.instantiate(callbacks=self.sink.callbacks, loggingOn=True)
        except Exception:
            raise SimulationError(f"{self.name}: fmi2Instantiate failed for {self.path}"
                                  + self._log_suffix(), instance=self.name, function="fmi2Instantiate",
                                  log_line=self.sink.last_line(self.name)) from None
        self.component = self.fmu.component

    def _log_suffix(self) -> str:
        line = self.sink.last_line(self.name)
        return f"; last log: {line}" if line else ""

    def fail(self, function: str, t: Optional[float], status: int) -> SimulationError:
        """The error for a non-OK status (and the bookkeeping for the clean-up)."""
        if status >= _FATAL:
            self.fatal = True
        elif status >= _ERROR:
            self.errored = True
        label = STATUS_NAMES[status] if 0 <= status < len(STATUS_NAMES) else f"illegal status {status}"
        at = f" at t = {format_time(t, self.step) if self.step else repr(t)}" if t is not None else ""
        return SimulationError(f"{self.name}: {function}{at} returned {label}{self._log_suffix()}",
                               instance=self.name, function=function, time=t, status=label,
                               log_line=self.sink.last_line(self.name))

    def check_initialized(self, since: int) -> None:
        """SimulationError if the instance logged an error since log record ``since`` while
        initializing: an FMU may refuse a parameter by logging it at fmi2ExitInitializationMode and
        returning OK (this project's glue does: ``auvtf_fmi.base``, the failure then sticks to every
        doStep), and the run would otherwise fail later, at another instance's first step."""
        key = self.name.encode()
        for i, status, _, message in self.sink.raw[since:]:
            if i == key and status >= _ERROR:
                line = " ".join(self.sink._text(message).split())
                raise SimulationError(f"{self.name}: initialization failed: {line}", instance=self.name,
                                      function="fmi2ExitInitializationMode", log_line=line)

    def call(self, function: str, *args: Any) -> None:
        """A cold-path FMI call through fmpy's function wrapper, status checked."""
        assert self.fmu is not None
        try:
            status = getattr(self.fmu, function)(self.component, *args)
        except FMICallException as exc:
            status = exc.status
        if status != 0:
            raise self.fail(function, None, status)

    def close(self) -> Optional[SimulationError]:
        """Terminate and free (nothing after fmi2Fatal); returns the error of a failing terminate."""
        problem: Optional[SimulationError] = None
        if self.fmu is not None and self.component is not None and not self.fatal:
            if self.initialized and not self.errored:
                try:
                    status = self.fmu.fmi2Terminate(self.component)
                except FMICallException as exc:
                    status = exc.status
                if status != 0:
                    problem = self.fail("fmi2Terminate", None, status)
            if not self.fatal:
                self.fmu.freeInstance()
        elif self.fmu is not None and self.component is None:
            self.fmu.freeLibrary()  # loaded, but fmi2Instantiate failed
        # (pythonfmu puts the resources dir on sys.path at every fmi2Instantiate; the project's
        # FMUs remove the repeats themselves, auvtf_fmi.base, in any host.)
        self.fmu = None
        self.component = None
        return problem

    # -- variables -------------------------------------------------------------------------

    def variable(self, name: str, causality: str, type_: str = "Real") -> Any:
        """The model variable ``name``, which the contract requires with this causality/type."""
        var = self.variables.get(name)
        if var is None or var.causality != causality or var.type != type_:
            got = "missing" if var is None else f"a {var.causality} {var.type}"
            raise SimulationError(f"{self.name}: {self.path.name} does not follow the FMI contract: "
                                  f"{causality} {type_} variable {name!r} is {got} "
                                  "(rebuild with `python -m runner build`)", instance=self.name)
        return var

    def names_of(self, causality: str) -> List[str]:
        return [v.name for v in self.md.modelVariables if v.causality == causality]

    def set_parameters(self, values: Mapping[str, Any]) -> None:
        """Set parameters by name, typed by the model description (before initialization)."""
        for name, value in values.items():
            var = self.variables.get(name)
            if var is None or var.causality != "parameter":
                params = self.names_of("parameter")
                raise UsageError(f"unknown parameter {name!r} of the {self.name} FMU "
                                 f"({self.info.model_identifier}){P.suggest(name, params)}")
            vr = (c_uint * 1)(var.valueReference)
            fn = f"fmi2Set{var.type}"
            if var.type == "Real":
                if type(value) not in (int, float) or not math.isfinite(value):
                    raise UsageError(f"parameter {self.name}.{name}: expected a finite number, got {value!r}")
                buf: Any = (c_double * 1)(float(value))
            elif var.type == "Integer":
                if type(value) is not int:
                    raise UsageError(f"parameter {self.name}.{name}: expected an integer, got {value!r}")
                buf = (c_int * 1)(value)
            elif var.type == "Boolean":
                if type(value) is not bool:
                    raise UsageError(f"parameter {self.name}.{name}: expected a boolean, got {value!r}")
                buf = (c_int * 1)(int(value))
            elif var.type == "String":
                if type(value) is not str:
                    raise UsageError(f"parameter {self.name}.{name}: expected a string, got {value!r}")
                buf = (c_char_p * 1)(value.encode("utf-8"))
            else:
                raise UsageError(f"parameter {self.name}.{name}: unsupported type {var.type}")
            self.call(fn, vr, 1, buf)

    def read_parameters(self) -> Dict[str, Any]:
        """Every parameter's current value, by name (what the FMU actually uses)."""
        assert self.fmu is not None
        out: Dict[str, Any] = {}
        for var in self.md.modelVariables:
            if var.causality != "parameter":
                continue
            vr = (c_uint * 1)(var.valueReference)
            ctype = {"Real": c_double, "Integer": c_int, "Boolean": c_int, "String": c_char_p}.get(var.type)
            if ctype is None:
                continue
            buf = (ctype * 1)()
            self.call(f"fmi2Get{var.type}", vr, 1, buf)
            value = buf[0]
            out[var.name] = (bool(value) if var.type == "Boolean" else
                             (value or b"").decode("utf-8") if var.type == "String" else value)
        return out


def check_overrides(target: str, ptype: type, overrides: Mapping[str, Any]) -> Dict[str, Any]:
    """Reject initial-state names, then validate the values with the core's dataclass."""
    overrides = dict(overrides)
    reserved = sorted(set(overrides) & set(INITIAL_STATE_PARAMETERS)) if target == "plant" else []
    if reserved:
        raise UsageError(f"plant parameter {reserved[0]!r} is set from the scenario's initial state "
                         "(phi0_deg ... omega_z0_deg_s), not as an override")
    for name in overrides:
        if name not in P.field_types(ptype):
            raise P.unknown_parameter(name, ptype, f"{target}: ")
    P.validate(ptype, overrides, f"{target}: ")
    return overrides


def _block(cols: Sequence[int], what: str) -> int:
    """First column of ``cols``, which must be consecutive (the row layout the loop relies on)."""
    if list(cols) != list(range(cols[0], cols[0] + len(cols))):
        raise AssertionError(f"column layout: {what} are not consecutive columns")
    return cols[0]


def _runs(pairs: Sequence[Tuple[int, int]]) -> List[Tuple[int, int, int]]:
    """(dst, src) index pairs grouped into contiguous (dst, src, length) runs for memmove."""
    runs: List[Tuple[int, int, int]] = []
    for dst, src in pairs:
        if runs and runs[-1][0] + runs[-1][2] == dst and runs[-1][1] + runs[-1][2] == src:
            d, s, n = runs[-1]
            runs[-1] = (d, s, n + 1)
        else:
            runs.append((dst, src, 1))
    return runs


def simulate(scenario: Scenario, controller: str = "proposed",
             controller_params: Optional[Mapping[str, Any]] = None,
             plant_params: Optional[Mapping[str, Any]] = None,
             algorithm: str = "gauss-seidel",
             progress: Optional[ProgressCallback] = None,
             fmu_dir: Optional[Path] = None,
             faults: Sequence[Fault] = ()) -> RunResult:
    """Co-simulate ``scenario`` with the FMUs; the FMI twin of ``auvtf.closed_loop.simulate``.

    ``progress(done, total)`` is called at most ~100 times (total = steps + 1 rows). ``faults``
    are injected between the FMUs (``runner.cosim.faults``).
    Raises UsageError (unknown controller/algorithm/parameter, missing FMU), SimulationError or
    Interrupted (Ctrl-C); the last two carry the completed rows as ``partial``.
    """
    with interrupt.flag_for_run() as stop:
        return _simulate(scenario, controller, controller_params, plant_params, algorithm,
                         interrupt.with_events(progress, f"{scenario.name}/{controller}/{algorithm}"),
                         fmu_dir, tuple(faults), stop)


def _check_request(scenario: Scenario, controller: str, controller_params: Optional[Mapping[str, Any]],
                   plant_params: Optional[Mapping[str, Any]], algorithm: str) -> Tuple[Any, Dict[str, Any],
                                                                                       Dict[str, Any]]:
    """The controller's spec and the validated plant and controller overrides (UsageError)."""
    if algorithm not in ALGORITHMS:
        raise UsageError(f"unknown algorithm {algorithm!r}: choose one of {', '.join(ALGORITHMS)}")
    if algorithm != "gauss-seidel":
        try:
            step_nanoseconds(scenario.step)
        except ValueError as exc:
            raise UsageError(f"{algorithm}: {exc}") from None
    spec = controller_spec(P.check_controller(controller))
    pover = check_overrides("plant", P.PLANT, plant_params or {})
    cover = check_overrides("controller", spec.params, controller_params or {})
    return spec, pover, cover


@dataclass
class _Wiring:
    """What the stepping loop reads and writes: value references in column order (plant and
    controller outputs are contiguous blocks) and the first columns of the row's blocks."""

    p_out: List[int]
    c_out: List[int]
    p_in: List[int]
    c_in: List[int]
    p0: int                                  # plant outputs (getReal into the row)
    c0: int                                  # controller outputs
    r0: int                                  # runner signals
    p_in0: int                               # plant input sources (setReal from the row)
    c_from_plant: List[Tuple[int, int]]      # controller input <- plant output column
    c_runner: Tuple[int, int, int, int]      # controller inputs theta_d, psi_d, tau_*_applied
    cmd_cols: Tuple[int, int]                # tau_y_cmd, tau_z_cmd
    fault_col: int                           # runner.fault_active, -1 without faults


def _wire(plant: FmuInstance, ctrl: FmuInstance, spec: Any, col: Mapping[str, int], faults: bool) -> _Wiring:
    """Check the FMUs against the core's signal tables and lay out the loop's transfers."""
    p_out = [plant.variable(s.name, "output").valueReference for s in plant_model.OUTPUTS]
    c_out = [ctrl.variable(s.name, "output").valueReference for s in spec.model.outputs_signals]
    for inst, expected in ((plant, plant_model.FMU_OUTPUTS), (ctrl, spec.model.outputs_signals)):
        extra = sorted(set(inst.names_of("output")) - {s.name for s in expected})
        if extra:
            raise SimulationError(f"{inst.name}: {inst.path.name} has outputs the core does not "
                                  f"declare: {', '.join(extra)} (rebuild the FMUs)", instance=inst.name)
    p_in_names = [s.name for s in plant_model.INPUTS]
    c_in_names = [s.name for s in controller_model.INPUTS]
    for n in INITIAL_STATE_PARAMETERS:
        plant.variable(n, "parameter")
    # Controller inputs: plant outputs (memmove runs from the row) and four runner values.
    for n in c_in_names:
        if n not in CONTROLLER_RUNNER_INPUTS and f"plant.{n}" not in col:
            raise SimulationError(f"controller input {n!r} is neither a plant output nor a runner signal")
    sensed = [f"R{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3)] + ["omega_x", "omega_y", "omega_z"]
    if faults and c_in_names[:12] != sensed:
        raise SimulationError("controller inputs do not start with R11..R33, omega_x..omega_z "
                              "(the layout the fault injection relies on)")
    i_th, i_ps, i_ay, i_az = (c_in_names.index(n) for n in CONTROLLER_RUNNER_INPUTS)
    return _Wiring(
        p_out, c_out,
        [plant.variable(n, "input").valueReference for n in p_in_names],
        [ctrl.variable(n, "input").valueReference for n in c_in_names],
        _block([col[f"plant.{s.name}"] for s in plant_model.OUTPUTS], "plant outputs"),
        _block([col[f"controller.{s.name}"] for s in spec.model.outputs_signals], "controller outputs"),
        _block([col[f"runner.{n}"] for n in RUNNER_SIGNALS], "runner signals"),
        _block([col[f"runner.{PLANT_INPUT_SOURCES[n]}"] for n in p_in_names], "plant input sources"),
        [(i, col[f"plant.{n}"]) for i, n in enumerate(c_in_names) if n not in CONTROLLER_RUNNER_INPUTS],
        (i_th, i_ps, i_ay, i_az), (col["controller.tau_y_cmd"], col["controller.tau_z_cmd"]),
        col.get(FAULT_COLUMN, -1))


def _initialize(plant: FmuInstance, ctrl: FmuInstance, scenario: Scenario, algorithm: str,
                pover: Mapping[str, Any], cover: Mapping[str, Any]) -> Dict[str, Dict[str, Any]]:
    """Instantiate, set the parameters, initialize; the parameters the FMUs then use."""
    for inst in (plant, ctrl):
        inst.instantiate()
    interrupt.event("instantiated")
    phi, theta, psi = scenario.initial_euler
    wx, wy, wz = scenario.initial_omega
    plant.set_parameters(dict(pover, phi0=phi, theta0=theta, psi0=psi,
                              omega_x0=wx, omega_y0=wy, omega_z0=wz))
    # The topology's delay and the scenario's limit, where the controller FMU has them (a
    # controller of another make may not) and the caller did not set them.
    declared = set(ctrl.names_of("parameter"))
    ctrl.set_parameters(dict({k: v for k, v in coupling_parameters(algorithm, scenario).items()
                              if k in declared}, **cover))
    for inst in (plant, ctrl):
        inst.call("fmi2SetupExperiment", 0, 0.0, scenario.time(0), 0, 0.0)
        logged = len(inst.sink.raw)
        inst.call("fmi2EnterInitializationMode")
        inst.call("fmi2ExitInitializationMode")
        inst.initialized = True
        inst.check_initialized(logged)
    return {"plant": plant.read_parameters(), "controller": ctrl.read_parameters()}


@dataclass
class _Run:
    """The run's record while it lasts: what a RunResult, complete or partial, is made of."""

    scenario: Scenario
    controller: str
    algorithm: str
    names: Tuple[str, ...]
    data: np.ndarray
    overrides: Dict[str, Dict[str, Any]]
    instances: Tuple[FmuInstance, ...]
    sink: LogSink
    faults: Tuple[Fault, ...]
    wall_start: float
    parameters: Dict[str, Dict[str, Any]] = field(default_factory=dict)
    loop_time: float = 0.0
    rows_done: List[int] = field(default_factory=lambda: [0])

    def result(self, exc: Optional[BaseException] = None) -> RunResult:
        """The complete result, or (for ``exc``) the rows completed before it, marked partial."""
        k, info = self.data.shape[0], None
        if exc is not None:
            k = self.rows_done[0]
            info = {"reason": str(exc), "rows": k, "rows_planned": self.data.shape[0],
                    "interrupted": isinstance(exc, (Interrupted, KeyboardInterrupt)),
                    "instance": getattr(exc, "instance", None), "function": getattr(exc, "function", None),
                    "time": getattr(exc, "time", None), "status": getattr(exc, "status", None)}
        data = self.data if exc is None else self.data[:k].copy()
        return RunResult(self.scenario, self.controller, self.algorithm, self.names, data, self.parameters,
                         self.overrides, {inst.name: inst.info for inst in self.instances},
                         _time.perf_counter() - self.wall_start, self.loop_time, self.sink.records(),
                         self.faults, info)


def _interruption(scenario: Scenario, rows: int, planned: int) -> Interrupted:
    """The Interrupted of a run stopped after ``rows`` rows (at t = the time of the next one)."""
    if rows == 0:
        return Interrupted("interrupted before the first step", time=None)
    t = scenario.time(rows) if rows < planned else scenario.stop_time
    return Interrupted(f"interrupted at t = {format_time(t, scenario.step)} s", time=t)


def _simulate(scenario: Scenario, controller: str, controller_params: Optional[Mapping[str, Any]],
              plant_params: Optional[Mapping[str, Any]], algorithm: str,
              progress: Optional[ProgressCallback], fmu_dir: Optional[Path],
              faults: Tuple[Fault, ...], stop: List[bool]) -> RunResult:
    """``simulate`` with the interrupt flag ``stop`` installed."""
    wall_start = _time.perf_counter()
    spec, pover, cover = _check_request(scenario, controller, controller_params, plant_params, algorithm)
    names = tuple(column_names(controller)) + ((FAULT_COLUMN,) if faults else ())
    col = {name: i for i, name in enumerate(names)}
    sink = LogSink()
    plant = FmuInstance(PLANT_INSTANCE, fmu_file(PLANT_MODEL, fmu_dir), sink)
    ctrl = FmuInstance(CONTROLLER_INSTANCE, fmu_file(spec.fmu_name, fmu_dir), sink)
    plant.step = ctrl.step = scenario.step
    w = _wire(plant, ctrl, spec, col, bool(faults))
    n = scenario.steps
    run = _Run(scenario, controller, algorithm, names, np.zeros((n + 1, len(names)), dtype=np.float64),
               {"plant": pover, "controller": cover}, (plant, ctrl), sink, faults, wall_start)
    injector = FaultInjector(faults, scenario, n) if faults else None
    try:
        run.parameters.update(_initialize(plant, ctrl, scenario, algorithm, pover, cover))
        interrupt.event("stepping")
        loop_start = _time.perf_counter()
        try:
            _loop(scenario, plant, ctrl, algorithm, run.data, w, progress, injector, stop, run.rows_done)
        finally:
            run.loop_time = _time.perf_counter() - loop_start
    except BaseException as exc:
        for inst in reversed(run.instances):
            inst.close()
        if stop[0] or isinstance(exc, KeyboardInterrupt):
            err: BaseException = _interruption(scenario, run.rows_done[0], n + 1)
        elif isinstance(exc, SimulationError):
            err = exc
        else:
            raise
        if run.rows_done[0] > 0:
            err.partial = run.result(err)  # type: ignore[attr-defined]
        if err is exc:
            raise
        raise err from None
    problems = [p for p in (inst.close() for inst in reversed(run.instances)) if p is not None]
    if problems:
        problems[0].partial = run.result(problems[0])
        raise problems[0]
    return run.result()


@dataclass
class _LoopPlan:
    """The stepping loop's prepared state: the FMI functions and the addresses they read and
    write (value-reference arrays, the controller's input buffer, byte offsets into the result
    rows), the scenario's signals, the fault injector. Built once by ``_plan_loop``; the loops
    copy what they use into locals."""

    plant: FmuInstance
    ctrl: FmuInstance
    inj: Optional[FaultInjector]
    n: int                                   # steps (rows - 1)
    ncols: int
    h: float
    jacobi: bool
    direct: bool                             # jacobi-direct: the command reaches the plant one step late
    time_of: Callable[[int], float]          # t_k of the algorithm's grid
    setpoint: Callable[[float], Tuple[float, float]]
    saturate: Callable[[Tuple[float, float]], Tuple[float, float]]
    disturbance: Callable[[float], Tuple[float, float, float]]
    flat: Any                                # the result array as one ctypes double array
    base: int                                # its address; row k starts at base + k * rowbytes
    rowbytes: int
    p_out_a: int                             # addresses and lengths of the value-reference arrays
    n_pout: int
    c_out_a: int
    n_cout: int
    p_in_a: int
    n_pin: int
    c_in_a: int
    n_cin: int
    ci: Any                                  # the controller's input buffer (ctypes doubles) ...
    ci_a: int                                # ... and its address
    runs: Tuple[Tuple[int, int, int], ...]   # memmoves into ci: (address, byte offset in the row, bytes)
    c_runner: Tuple[int, int, int, int]      # ci indices of theta_d, psi_d, tau_y_applied, tau_z_applied
    cy: int                                  # columns of tau_y_cmd, tau_z_cmd
    cz: int
    p_off: int                               # byte offsets in a row: plant outputs, controller
    c_off: int                               # outputs, plant input sources
    pin_off: int
    r0: int                                  # first runner-signal column (RUNNER_SIGNALS order)
    fault_col: int                           # runner.fault_active, -1 without faults
    cmd_vrs: Tuple[int, int]                 # value references of tau_y_cmd, tau_z_cmd
    keep: List[Any]                          # the ctypes arrays addressed above


def _plan_loop(scenario: Scenario, plant: FmuInstance, ctrl: FmuInstance, algorithm: str, data: np.ndarray,
               w: _Wiring, inj: Optional[FaultInjector]) -> _LoopPlan:
    """Preallocate everything the loop touches (nothing is allocated per step but Python floats)."""
    jacobi = algorithm != "gauss-seidel"
    time_of = scenario.time
    if jacobi:
        step_ns = step_nanoseconds(scenario.step)
        time_of = lambda k: jacobi_time(k, step_ns)  # noqa: E731
    keep: List[Any] = []

    def array(ctype: Any, values: Sequence[Any]) -> int:
        arr = (ctype * len(values))(*values)
        keep.append(arr)
        return ctypes.addressof(arr)

    ci = (c_double * len(w.c_in))()
    keep.append(ci)
    ci_a = ctypes.addressof(ci)
    base = data.ctypes.data
    cy, cz = w.cmd_cols
    return _LoopPlan(
        plant=plant, ctrl=ctrl, inj=inj, n=data.shape[0] - 1, ncols=data.shape[1], h=scenario.step,
        jacobi=jacobi, direct=algorithm == "jacobi-direct", time_of=time_of, setpoint=scenario.setpoint,
        saturate=scenario.saturate, disturbance=scenario.disturbance,
        flat=(c_double * data.size).from_address(base), base=base, rowbytes=8 * data.shape[1],
        p_out_a=array(c_uint, w.p_out), n_pout=len(w.p_out), c_out_a=array(c_uint, w.c_out), n_cout=len(w.c_out),
        p_in_a=array(c_uint, w.p_in), n_pin=len(w.p_in), c_in_a=array(c_uint, w.c_in), n_cin=len(w.c_in),
        ci=ci, ci_a=ci_a, runs=tuple((ci_a + 8 * d, 8 * s, 8 * m) for d, s, m in _runs(w.c_from_plant)),
        c_runner=w.c_runner, cy=cy, cz=cz, p_off=8 * w.p0, c_off=8 * w.c0, pin_off=8 * w.p_in0, r0=w.r0,
        fault_col=w.fault_col, cmd_vrs=(w.c_out[cy - w.c0], w.c_out[cz - w.c0]), keep=keep)


def _loop(scenario: Scenario, plant: FmuInstance, ctrl: FmuInstance, algorithm: str, data: np.ndarray,
          w: _Wiring, progress: Optional[ProgressCallback], inj: Optional[FaultInjector],
          stop: List[bool], rows_done: List[int]) -> None:
    """Step the run into ``data`` (``_plan_loop``, then the algorithm's loop).

    ``rows_done[0]`` is the number of completed rows when it returns or raises.
    """
    lp = _plan_loop(scenario, plant, ctrl, algorithm, data, w, inj)
    (_loop_jacobi if lp.jacobi else _loop_gauss_seidel)(lp, progress, stop, rows_done)


def _step_parts(lp: _LoopPlan) -> Tuple[Callable[..., Tuple[float, float]], Callable[..., Tuple[float, float]],
                                        Callable[[float, float, int], None]]:
    """The pieces of a communication point that both couplings share, as closures over the plan's
    fields (one call each per point; the loops keep only the order in which they come):

    - ``sense(k, t, row, ay_prev, az_prev)``: plant outputs into the row and the controller's
      inputs, with the setpoint and the torque applied over the previous interval; returns the
      setpoint;
    - ``actuate(k, t, i, cmd_y, cmd_z, ay_prev, az_prev, theta_d, psi_d)``: the torque the plant
      receives for a command (saturation or faults) and the disturbance, recorded in the row's
      runner signals; returns the applied torque;
    - ``step_plant(t, h, row)``: the plant's inputs from the row, then its doStep.
    """
    time_of, setpoint, saturate, disturbance = lp.time_of, lp.setpoint, lp.saturate, lp.disturbance
    plant, ctrl, inj, memmove, flat = lp.plant, lp.ctrl, lp.inj, ctypes.memmove, lp.flat
    pc, p_get, p_set, p_step = plant.component, plant.get_real, plant.set_real, plant.do_step
    cc, c_set = ctrl.component, ctrl.set_real
    p_out_a, n_pout, p_in_a, n_pin, c_in_a, n_cin = lp.p_out_a, lp.n_pout, lp.p_in_a, lp.n_pin, lp.c_in_a, lp.n_cin
    ci, ci_a, runs, r0, fault_col = lp.ci, lp.ci_a, lp.runs, lp.r0, lp.fault_col
    i_th, i_ps, i_ay, i_az = lp.c_runner
    p_off, pin_off = lp.p_off, lp.pin_off

    def sense(k: int, t: float, row: int, ay_prev: float, az_prev: float) -> Tuple[float, float]:
        st = p_get(pc, p_out_a, n_pout, row + p_off)
        if st:
            raise plant.fail("fmi2GetReal", t, st)
        for dst, src, size in runs:
            memmove(dst, row + src, size)
        if inj is not None:
            ci[0:12] = inj.sense(k, ci[0:12])
        theta_d, psi_d = setpoint(t)
        ci[i_th] = theta_d
        ci[i_ps] = psi_d
        ci[i_ay] = ay_prev
        ci[i_az] = az_prev
        st = c_set(cc, c_in_a, n_cin, ci_a)
        if st:
            raise ctrl.fail("fmi2SetReal", t, st)
        return theta_d, psi_d

    def actuate(k: int, t: float, i: int, cmd_y: float, cmd_z: float, ay_prev: float, az_prev: float,
                theta_d: float, psi_d: float) -> Tuple[float, float]:
        if inj is None:
            ay, az = saturate((cmd_y, cmd_z))
        else:
            ay, az = inj.actuate(k, cmd_y, cmd_z, ay_prev, az_prev)
        dx, dy, dz = disturbance(t)
        if inj is not None:
            dx, dy, dz = inj.disturb(k, dx, dy, dz)
            flat[i + fault_col] = inj.mask(k)
        flat[i + r0:i + r0 + 7] = (theta_d, psi_d, ay, az, dx, dy, dz)   # RUNNER_SIGNALS
        return ay, az

    def step_plant(t: float, h: float, row: int) -> None:
        st = p_set(pc, p_in_a, n_pin, row + pin_off)
        if st:
            raise plant.fail("fmi2SetReal", t, st)
        st = p_step(pc, t, h, 1)
        if st:
            raise plant.fail("fmi2DoStep", t, st)

    return sense, actuate, step_plant


def _loop_gauss_seidel(lp: _LoopPlan, progress: Optional[ProgressCallback], stop: List[bool],
                       rows_done: List[int]) -> None:
    """Gauss-Seidel stepping (hot path: locals only, no allocation beyond Python floats).

    Per point: plant outputs -> controller inputs -> controller step -> saturation -> plant step.
    """
    n, ncols, h, base, rowbytes, flat, time_of = lp.n, lp.ncols, lp.h, lp.base, lp.rowbytes, lp.flat, lp.time_of
    ctrl = lp.ctrl
    cc, c_get, c_step, c_out_a, n_cout, c_off = ctrl.component, ctrl.get_real, ctrl.do_step, lp.c_out_a, lp.n_cout, lp.c_off
    cy, cz = lp.cy, lp.cz
    sense, actuate, step_plant = _step_parts(lp)
    stride = max(1, (n + 1) // 100)
    next_report = stride - 1
    ay_prev = az_prev = 0.0
    k = 0
    try:
        for k in range(n + 1):
            if stop[0]:
                raise Interrupted("interrupted")
            t = time_of(k)
            row = base + k * rowbytes
            i = k * ncols
            flat[i] = t
            theta_d, psi_d = sense(k, t, row, ay_prev, az_prev)
            st = c_step(cc, t, h, 1)
            if st:
                raise ctrl.fail("fmi2DoStep", t, st)
            st = c_get(cc, c_out_a, n_cout, row + c_off)
            if st:
                raise ctrl.fail("fmi2GetReal", t, st)
            ay_prev, az_prev = actuate(k, t, i, flat[i + cy], flat[i + cz], ay_prev, az_prev, theta_d, psi_d)
            if k < n:
                step_plant(t, h, row)
            if progress is not None and k >= next_report:
                progress(k + 1, n + 1)
                next_report = k + stride if k + stride < n else n
    except BaseException:
        rows_done[0] = k
        raise
    rows_done[0] = n + 1


def _initial_command(lp: _LoopPlan) -> Tuple[float, float]:
    """The controller's (tau_y_cmd, tau_z_cmd) before its first step: under Jacobi coupling they
    drive the plant over [0, h] (and [h, 2h] with the saturation FMU)."""
    init = (c_double * 2)()
    vrs = (c_uint * 2)(*lp.cmd_vrs)
    st = lp.ctrl.get_real(lp.ctrl.component, ctypes.addressof(vrs), 2, ctypes.addressof(init))
    if st:
        raise lp.ctrl.fail("fmi2GetReal", lp.time_of(0), st)
    return init[0], init[1]


def _loop_jacobi(lp: _LoopPlan, progress: Optional[ProgressCallback], stop: List[bool],
                 rows_done: List[int]) -> None:
    """Jacobi stepping (hot path as in ``_loop_gauss_seidel``): both FMUs step on the values of the
    previous step; the plant applies the command of two steps back (one with ``lp.direct``)."""
    n, ncols, base, rowbytes, flat, direct, time_of = lp.n, lp.ncols, lp.base, lp.rowbytes, lp.flat, lp.direct, lp.time_of
    ctrl = lp.ctrl
    cc, c_get, c_step, c_out_a, n_cout, c_off = ctrl.component, ctrl.get_real, ctrl.do_step, lp.c_out_a, lp.n_cout, lp.c_off
    cy, cz = lp.cy, lp.cz
    sense, actuate, step_plant = _step_parts(lp)
    cmd_y, cmd_z = _initial_command(lp)
    old_y, old_z = cmd_y, cmd_z  # the command that reaches the plant (two or one steps back)
    stride = max(1, (n + 1) // 100)
    next_report = stride - 1
    ay_prev = az_prev = 0.0
    k = 0
    try:
        for k in range(n + 1):
            if stop[0]:
                raise Interrupted("interrupted")
            t = time_of(k)
            hk = time_of(k + 1) - t
            row = base + k * rowbytes
            i = k * ncols
            flat[i] = t
            theta_d, psi_d = sense(k, t, row, ay_prev, az_prev)
            ay, az = actuate(k, t, i, old_y, old_z, ay_prev, az_prev, theta_d, psi_d)
            st = c_step(cc, t, hk, 1)
            if st:
                raise ctrl.fail("fmi2DoStep", t, st)
            if k < n:
                step_plant(t, hk, row)
            st = c_get(cc, c_out_a, n_cout, row + c_off)
            if st:
                raise ctrl.fail("fmi2GetReal", t, st)
            if direct:
                old_y, old_z = flat[i + cy], flat[i + cz]
            else:
                old_y, old_z = cmd_y, cmd_z
                cmd_y, cmd_z = flat[i + cy], flat[i + cz]
            ay_prev, az_prev = ay, az
            if progress is not None and k >= next_report:
                progress(k + 1, n + 1)
                next_report = k + stride if k + stride < n else n
    except BaseException:
        rows_done[0] = k
        raise
    rows_done[0] = n + 1
