"""The project's SSP host: run an SSP archive (``runner.cosim.ssp``) as a Jacobi fixed-step master.

``run_ssp(path)`` reads the archive, rebuilds the scenario from its parameter values (the FMUs'
defaults where it binds none) and its DefaultExperiment and step annotation, and steps every
component on libcosim's grid (integer nanoseconds, ``auvtf.closed_loop.jacobi_time``) from the
values the connections transferred after the previous step (the initial outputs before the
first), as libcosim's fixed-step algorithm does. The components must be the exported system's
(``plant``, ``controller``, ``saturation``, ``signals``: ``runner.cosim.system``); the
connections are followed as the archive has them (an input no connection feeds keeps its start
value). The rows are recorded as ``runner.cosim.system`` says, with the columns of the fmpy
master, so ``results.write_result`` writes the same CSV and JSON.

That is the scheme the fmpy master's ``--algorithm jacobi`` computes, so ``python -m runner run
system.ssp`` reproduces the project's Jacobi run of the same system bit for bit
(``tests/test_ssp.py``). An FMU error or Ctrl-C ends the run with the rows completed before
(``partial``), as in the fmpy master.
"""

from __future__ import annotations

import ctypes
import re
import tempfile
import time as _time
from ctypes import c_double, c_uint
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Dict, List, Mapping, Optional, Tuple

import numpy as np

from auvtf.closed_loop import column_names, jacobi_time
from auvtf.registry import CONTROLLERS
from auvtf.scenario import Scenario, SinusoidalDisturbance, parse_setpoints

from ..common import interrupt
from ..common.errors import Interrupted, SimulationError, UsageError
from ..common.times import format_time
from .master import INITIAL_STATE_PARAMETERS, PLANT_MODEL, FmuInstance, LogSink, RunResult
from .ssp import SspSystem, member_bytes, read_ssp, typed_python
from .system import (ALGORITHM, CONTROLLER, PLANT, SATURATION, SATURATION_MODEL, SIGNALS, SIGNALS_MODEL,
                     column_sources, columns_from_samples, step_nanoseconds)

ENGINE = "ssp"
ProgressCallback = Callable[[int, int], None]
_NAME_RE = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]*$")
_AXES = ("x", "y", "z")


def controller_of(system: SspSystem, models: Mapping[str, str]) -> str:
    """The registry's name of the controller component's FMU (UsageError if it is none of them or
    the archive does not hold the exported system's four components)."""
    wanted = {PLANT: PLANT_MODEL, SATURATION: SATURATION_MODEL, SIGNALS: SIGNALS_MODEL}
    missing = sorted({PLANT, CONTROLLER, SATURATION, SIGNALS} - set(models))
    wrong = [inst for inst, model in wanted.items() if inst in models and models[inst] != model]
    if missing or wrong or len(models) != 4:
        raise UsageError(f"{system.path}: not a system of `python -m runner export-ssp`: it needs the "
                         "components plant (AuvPlant), controller, saturation (TorqueSaturation) and "
                         f"signals (ScenarioSignals); it has {', '.join(f'{i} ({m})' for i, m in models.items())}")
    for name, spec in CONTROLLERS.items():
        if spec.fmu_name == models[CONTROLLER]:
            return name
    raise UsageError(f"{system.path}: the controller component's FMU {models[CONTROLLER]} is none of "
                     f"{', '.join(s.fmu_name for s in CONTROLLERS.values())}")


def _start(var: Any) -> Any:
    """An fmpy variable's start value as the Python value of its type (None if it has none)."""
    if var.start is None:
        return None
    return typed_python(var.type, str(var.start).lower() if var.type == "Boolean" else str(var.start),
                        var.name)


def parameter_values(system: SspSystem, variables: Mapping[str, Mapping[str, Any]]) -> Dict[str, Dict[str, Any]]:
    """Instance -> parameter -> the value it runs with: the archive's, else the FMU's default."""
    out: Dict[str, Dict[str, Any]] = {}
    for inst, vs in variables.items():
        vals = {v.name: _start(v) for v in vs.values() if v.causality == "parameter"}
        for name, (kind, text) in system.values.get(inst, {}).items():
            var = vs.get(name)
            if var is None or var.causality != "parameter":
                raise UsageError(f"{system.path}: {inst}.{name} is no parameter of {inst}'s FMU")
            value = typed_python(kind, text, f"{system.path}: {inst}.{name}")
            if kind != var.type and not (kind == "Integer" and var.type == "Real"):
                raise UsageError(f"{system.path}: {inst}.{name} is a {var.type} parameter, the archive "
                                 f"gives a {kind}")
            vals[name] = float(value) if var.type == "Real" else value
        out[inst] = vals
    return out


def scenario_of(system: SspSystem, values: Mapping[str, Mapping[str, Any]]) -> Scenario:
    """The scenario the archive's system amounts to (UsageError if it has none the runner can run)."""
    label = str(system.path)
    if system.start_time != 0.0:
        raise UsageError(f"{label}: DefaultExperiment startTime = {system.start_time!r}: the project's "
                         "host starts at 0")
    if system.stop_time is None or system.step is None:
        raise UsageError(f"{label}: needs a DefaultExperiment stopTime and a step size (osp:FixedStepAlgorithm "
                         "baseStepSize or oms:FixedStepMaster stepSize)")
    if not _NAME_RE.match(system.name):
        raise UsageError(f"{label}: the system's name {system.name!r} is not usable as a directory name")
    p, sig = values[PLANT], values[SIGNALS]
    try:
        setpoints = parse_setpoints(sig["setpoints"])
    except ValueError as exc:
        raise UsageError(f"{label}: signals.setpoints: {exc}") from None
    disturbance = SinusoidalDisturbance(sig["disturbance_omega"], tuple(sig[f"disturbance_sin_{a}"] for a in _AXES),
                                        tuple(sig[f"disturbance_cos_{a}"] for a in _AXES))
    try:
        sc = Scenario(system.name, system.stop_time, setpoints, step=system.step,
                      torque_limit=values[SATURATION]["torque_limit"], disturbance=disturbance,  # type: ignore[arg-type]
                      initial_euler=(p["phi0"], p["theta0"], p["psi0"]),
                      initial_omega=(p["omega_x0"], p["omega_y0"], p["omega_z0"]), description=system.description)
    except ValueError as exc:
        raise UsageError(f"{label}: {exc}") from None
    if abs(sc.steps * sc.step - sc.stop_time) > 1e-9 * sc.stop_time:
        raise UsageError(f"{label}: stopTime = {sc.stop_time!r} is not a whole number of steps of {sc.step!r} s")
    return sc


@dataclass
class _Component:
    """One component while the host steps it: its instance, Real outputs (sampled into ``samples``)
    and connected inputs (filled from the previous sample of their sources)."""

    inst: FmuInstance
    out_names: List[str]
    out_vrs: Any
    in_vrs: Any
    in_buf: Any
    feeds: List[Tuple[int, str, int]] = field(default_factory=list)   # input i <- (source, output j)
    samples: Any = None
    flat: Any = None


def _components(instances: Mapping[str, FmuInstance], system: SspSystem) -> Dict[str, _Component]:
    """Lay out the transfers of the archive's connections (UsageError for a connection that does
    not join a Real output to a Real input, or an input fed twice)."""
    comps: Dict[str, _Component] = {}
    inputs: Dict[str, List[Tuple[str, int]]] = {name: [] for name in instances}
    for name, inst in instances.items():
        outs = [v for v in inst.md.modelVariables if v.causality == "output" and v.type == "Real"]
        comps[name] = _Component(inst, [v.name for v in outs], (c_uint * len(outs))(*[v.valueReference for v in outs]),
                                 None, None)
    for c in system.connections:
        src, dst = instances[c.source].variables.get(c.output), instances[c.target].variables.get(c.input)
        if (src is None or src.causality != "output" or src.type != "Real" or dst is None
                or dst.causality != "input" or dst.type != "Real"):
            raise UsageError(f"{system.path}: connection {c.source}.{c.output} -> {c.target}.{c.input} does not "
                             "join a Real output to a Real input")
        if any(vr == dst.valueReference for vr, _ in inputs[c.target]):
            raise UsageError(f"{system.path}: input {c.target}.{c.input} is fed by more than one connection")
        inputs[c.target].append((dst.valueReference, 0))
        comps[c.target].feeds.append((len(inputs[c.target]) - 1, c.source, comps[c.source].out_names.index(c.output)))
    for name, comp in comps.items():
        vrs = [vr for vr, _ in inputs[name]]
        comp.in_vrs, comp.in_buf = (c_uint * len(vrs))(*vrs), (c_double * len(vrs))()
    return comps


def _initialize(instances: Mapping[str, FmuInstance], values: Mapping[str, Mapping[str, Any]],
                archive: Mapping[str, Mapping[str, Any]]) -> Dict[str, Dict[str, Any]]:
    """Instantiate, set the archive's parameters, initialize; the parameters the FMUs then use."""
    for inst in instances.values():
        inst.instantiate()
    for name, inst in instances.items():
        inst.set_parameters({k: values[name][k] for k in archive.get(name, {})})
        inst.call("fmi2SetupExperiment", 0, 0.0, 0.0, 0, 0.0)
        inst.call("fmi2EnterInitializationMode")
        inst.call("fmi2ExitInitializationMode")
        inst.initialized = True
    return {name: inst.read_parameters() for name, inst in instances.items()}


def _sample(comp: _Component, row: int, t: Optional[float]) -> None:
    """Read every Real output of ``comp`` into sample ``row``."""
    inst = comp.inst
    st = inst.get_real(inst.component, ctypes.addressof(comp.out_vrs), len(comp.out_names),
                       comp.samples.ctypes.data + 8 * row * len(comp.out_names))
    if st:
        raise inst.fail("fmi2GetReal", t, st)


def _step(comps: Mapping[str, _Component], n: int, step_ns: int, progress: Optional[ProgressCallback],
          stop: List[bool], done: List[int]) -> None:
    """The Jacobi loop: n + 1 steps; ``done[0]`` counts the steps completed (also on an error)."""
    for comp in comps.values():
        comp.samples = np.zeros((n + 2, len(comp.out_names)), dtype=np.float64)
        comp.flat = (c_double * comp.samples.size).from_address(comp.samples.ctypes.data)
        _sample(comp, 0, None)
    width = {name: len(c.out_names) for name, c in comps.items()}
    stride = max(1, (n + 1) // 100)
    for k in range(n + 1):
        if stop[0]:
            raise Interrupted("interrupted")
        t = jacobi_time(k, step_ns)
        h = jacobi_time(k + 1, step_ns) - t
        for comp in comps.values():
            buf = comp.in_buf
            for i, src, j in comp.feeds:
                buf[i] = comps[src].flat[k * width[src] + j]
            inst = comp.inst
            st = inst.set_real(inst.component, ctypes.addressof(comp.in_vrs), len(comp.feeds), ctypes.addressof(buf))
            if st:
                raise inst.fail("fmi2SetReal", t, st)
        for comp in comps.values():
            st = comp.inst.do_step(comp.inst.component, t, h, 1)
            if st:
                raise comp.inst.fail("fmi2DoStep", t, st)
        for comp in comps.values():
            _sample(comp, k + 1, t)
        done[0] = k + 1
        if progress is not None and (k % stride == stride - 1 or k == n):
            progress(k + 1, n + 1)


def _extract(system: SspSystem, directory: Path) -> Dict[str, Path]:
    """Each component's FMU written out of the archive into ``directory``."""
    paths = {}
    for inst, member in system.components.items():
        path = directory / f"{inst}_{Path(member).name}"
        path.write_bytes(member_bytes(system.path, member))
        paths[inst] = path
    return paths


@dataclass
class _Run:
    """What a RunResult, complete or partial, of an SSP run is made of."""

    system: SspSystem
    scenario: Scenario
    controller: str
    names: Tuple[str, ...]
    overrides: Dict[str, Dict[str, Any]]
    instances: Dict[str, FmuInstance]
    sink: LogSink
    wall_start: float
    parameters: Dict[str, Dict[str, Any]] = field(default_factory=dict)
    loop_time: float = 0.0

    def result(self, comps: Mapping[str, _Component], steps: int, exc: Optional[BaseException] = None) -> RunResult:
        """The rows of the first ``steps`` steps (all of them for a complete run), partial for ``exc``."""
        rows = steps if exc is not None else self.scenario.steps + 1
        ns = step_nanoseconds(self.scenario.step)
        samples = {(name, var): c.samples[:, i] for name, c in comps.items() if c.samples is not None
                   for i, var in enumerate(c.out_names)}
        data = (columns_from_samples(self.names, column_sources(self.names, {n: c.out_names for n, c in comps.items()}),
                                     samples, [jacobi_time(k, ns) for k in range(rows)])
                if rows > 0 else np.zeros((0, len(self.names))))
        info = None if exc is None else {
            "reason": str(exc), "rows": rows, "rows_planned": self.scenario.steps + 1,
            "interrupted": isinstance(exc, (Interrupted, KeyboardInterrupt)),
            "instance": getattr(exc, "instance", None), "function": getattr(exc, "function", None),
            "time": getattr(exc, "time", None), "status": getattr(exc, "status", None)}
        fmus = {name: replace(inst.info, path=f"{self.system.path}!{self.system.components[name]}")
                for name, inst in self.instances.items()}
        return RunResult(self.scenario, self.controller, ALGORITHM, self.names, data, self.parameters,
                         self.overrides, fmus, _time.perf_counter() - self.wall_start, self.loop_time,
                         self.sink.records(), (), info)


def _prepare(system: SspSystem, directory: Path, sink: LogSink,
             wall_start: float) -> Tuple[_Run, Dict[str, Dict[str, Any]], Dict[str, Dict[str, Any]]]:
    """Extract the FMUs and rebuild scenario and controller of the archive (before any stepping);
    the run, every parameter's value and the archive's values."""
    paths = _extract(system, directory)
    instances = {name: FmuInstance(name, path, sink) for name, path in paths.items()}
    controller = controller_of(system, {n: i.info.model_identifier for n, i in instances.items()})
    values = parameter_values(system, {n: i.variables for n, i in instances.items()})
    scenario = scenario_of(system, values)
    archive = {n: {k: values[n][k] for k in system.values.get(n, {})} for n in instances}
    overrides = {PLANT: {k: v for k, v in archive[PLANT].items() if k not in INITIAL_STATE_PARAMETERS},
                 CONTROLLER: dict(archive[CONTROLLER])}
    run = _Run(system, scenario, controller, tuple(column_names(controller)), overrides, instances, sink, wall_start)
    return run, values, archive


def run_ssp(path: Path | str, progress: Optional[ProgressCallback] = None,
            stop_time: Optional[float] = None) -> RunResult:
    """Run an SSP archive (module docstring); a RunResult shaped like the fmpy master's.

    ``stop_time`` shortens the archive's experiment (quick checks).

    Raises UsageError (what ``read_ssp`` refuses, a system that is not the exported one, a
    parameter the FMUs do not have), SimulationError or Interrupted (with the completed rows as
    ``partial``).
    """
    wall_start = _time.perf_counter()
    system = read_ssp(path)
    with interrupt.flag_for_run() as stop, tempfile.TemporaryDirectory(prefix="auvtf_ssp_") as tmp:
        run, values, archive = _prepare(system, Path(tmp), LogSink(), wall_start)
        if stop_time is not None:
            try:
                run.scenario = replace(run.scenario, stop_time=stop_time)
            except ValueError as exc:
                raise UsageError(f"stop time {stop_time!r}: {exc}") from None
        for inst in run.instances.values():
            inst.step = run.scenario.step
        comps: Dict[str, _Component] = {}
        done = [0]
        try:
            run.parameters = _initialize(run.instances, values, archive)
            comps = _components(run.instances, system)
            interrupt.event("stepping")
            loop_start = _time.perf_counter()
            try:
                _step(comps, run.scenario.steps, step_nanoseconds(run.scenario.step),
                      interrupt.with_events(progress, f"{run.scenario.name}/{run.controller}/ssp"), stop, done)
            finally:
                run.loop_time = _time.perf_counter() - loop_start
        except BaseException as exc:
            for inst in reversed(list(run.instances.values())):
                inst.close()
            _reraise(exc, run, comps, done[0], stop)
        problems = [p for p in (inst.close() for inst in reversed(list(run.instances.values()))) if p is not None]
        if problems:
            problems[0].partial = run.result(comps, done[0], problems[0])  # type: ignore[attr-defined]
            raise problems[0]
        return run.result(comps, done[0])


def _reraise(exc: BaseException, run: _Run, comps: Mapping[str, _Component], steps: int, stop: List[bool]) -> None:
    """Raise what ended a run early, with the completed rows as ``partial`` (as the fmpy master)."""
    if stop[0] or isinstance(exc, KeyboardInterrupt):
        t = run.scenario.time(steps)
        err: BaseException = Interrupted(f"interrupted at t = {format_time(t, run.scenario.step)} s", time=t)
    elif isinstance(exc, SimulationError):
        err = exc
    else:
        raise exc
    if steps > 0 and all(c.samples is not None for c in comps.values()):
        err.partial = run.result(comps, steps, err)  # type: ignore[attr-defined]
    if err is exc:
        raise exc
    raise err from None


def is_ssp_argument(text: str) -> bool:
    """Whether a SCENARIO argument of ``run`` names an SSP archive (it ends with ``.ssp``)."""
    return text.lower().endswith(".ssp")
