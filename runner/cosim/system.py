"""The exported system: four FMUs, their connections and initial values, one definition for both
exports (``runner.cosim.osp``: libcosim's OSP XML, ``runner.cosim.ssp``: an SSP archive) and for
the engines that run them (``runner.cosim.libcosim_engine``, ``runner.cosim.ssp_engine``).

An exchange format has no saturation and no way to compute the runner's signals, so two small
FMUs carry that logic (the same functions of ``auvtf.scenario`` the runner calls):
``TorqueSaturation.fmu`` and ``ScenarioSignals.fmu``.

Block diagram (instance names; ``[d]`` = d communication steps of delay under a Jacobi master
such as libcosim's fixed-step algorithm: every FMU steps from t on the values transferred after
the previous step)::

    signals --theta_d, psi_d [0]-------------------------------> controller
    signals --tau_d_x, tau_d_y, tau_d_z [0]--> plant
    plant   --R11..R33, omega_x..omega_z [0]-------------------> controller
    controller --tau_y_cmd, tau_z_cmd [1]--> saturation
    saturation --tau_y, tau_z [1]----------> plant
    saturation --tau_y_applied, tau_z_applied (exact)--> controller

- Sources add no delay: ``ScenarioSignals`` outputs after doStep(t, h) the values at t + h.
- Sensing adds no delay: the plant's outputs after doStep(t - h, h) are the state at t.
- Actuation takes two steps: the controller's command of its step at t reaches the saturation
  at t + h and the plant at t + 2h, i.e. over [t_k, t_k + h] the plant applies
  ``saturate(command of the step at t_(k-2))`` (the controller's initial command for k < 2). No
  diagram with a saturation does better: every FMU on a path adds one step.
- ``tau_*_applied`` keeps the contract ("torques actually applied during the previous
  interval"): the saturation outputs, one step late, the value it handed the plant, so the
  controller at t_k reads exactly what the plant applied over [t_(k-1), t_k]. Taking it from
  ``saturation.tau_*`` instead would hand the controller the torque of the *current* interval.

``auvtf.closed_loop.simulate(..., algorithm="jacobi")`` and the fmpy runner's Jacobi mode compute
this scheme on libcosim's time grid (integer nanoseconds, ``auvtf.closed_loop.jacobi_time``). The
two steps of actuation delay are what the controllers' delay predictor is for: the initial
values carry ``delay_steps = 2`` (and ``predictor_torque_limit`` = the scenario's limit) unless
the caller overrides them, so the exported system runs compensated with no flag from the user
(docs/coupling-delay.md).

Recording (``column_sources``, ``columns_from_samples``): a Jacobi engine samples every output
after initialization (sample 0) and after each step s (sample s + 1). Row k (t_k) of a result
takes ``plant.*`` and the signals at sample k (the values transferred into the step at t_k),
``controller.*`` at sample k + 1 (the outputs of its step at t_k) and ``runner.tau_*_applied`` at
sample k + 1 of ``saturation.tau_*_applied`` (the torque the plant applied over [t_k, t_k + h]).
So a run takes steps + 1 steps (the controller steps at t = stop_time too, as in the runner).
"""

from __future__ import annotations

import dataclasses
import math
import os
import platform
import secrets
import shutil
import sysconfig
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np
from fmpy import read_model_description

from auvtf import controller as controller_model
from auvtf import plant as plant_model
from auvtf.closed_loop import coupling_parameters
from auvtf.closed_loop import step_nanoseconds as core_step_nanoseconds
from auvtf.registry import controller_spec
from auvtf.scenario import Scenario
from auvtf.scenario import setpoints_text as schedule_text

from ..common.errors import SimulationError, UsageError
from ..common.files import WriteGroup
from . import params as P
from .fmus import fmu_file, sha256_of
from .master import PLANT_MODEL, check_overrides

#: The master algorithm the exported system amounts to (the fmpy runner's mode that reproduces it).
ALGORITHM = "jacobi"

SATURATION_MODEL = "TorqueSaturation"
SIGNALS_MODEL = "ScenarioSignals"
PLANT, CONTROLLER, SATURATION, SIGNALS = "plant", "controller", "saturation", "signals"
#: The runner's signals (``runner.<name>`` columns) and the FMU variables that carry them in the
#: exported system: runner signal -> (instance, variable); the module docstring says at which
#: sample each is read.
RUNNER_SOURCES: Dict[str, Tuple[str, str]] = {
    "theta_d": (SIGNALS, "theta_d"), "psi_d": (SIGNALS, "psi_d"),
    "tau_y_applied": (SATURATION, "tau_y_applied"), "tau_z_applied": (SATURATION, "tau_z_applied"),
    "tau_d_x": (SIGNALS, "tau_d_x"), "tau_d_y": (SIGNALS, "tau_d_y"), "tau_d_z": (SIGNALS, "tau_d_z"),
}
FORMAT_VERSION = 1


@dataclass(frozen=True)
class Connection:
    """One connection of the system: ``source.output -> target.input`` (Real)."""

    source: str
    output: str
    target: str
    input: str


@dataclass(frozen=True)
class Prepared:
    """A system ready to be written: what ``prepare`` checked and computed.

    ``raw`` holds the initial values (instance -> parameter -> value) the export writes (the
    rest keep the FMUs' defaults), ``typed`` the same as (element name, text) typed by the FMUs.
    """

    scenario: Scenario
    controller: str
    overrides: Dict[str, Dict[str, Any]]
    sources: Dict[str, Path]
    variables: Dict[str, Dict[str, Any]]
    links: Tuple[Connection, ...]
    raw: Dict[str, Dict[str, Any]]
    typed: Dict[str, Dict[str, Tuple[str, str]]]
    step_ns: int


def connections() -> Tuple[Connection, ...]:
    """The exported block diagram (module docstring): every input of every FMU, exactly once."""
    plant_inputs = [s.name for s in plant_model.INPUTS]
    ctrl_inputs = [s.name for s in controller_model.INPUTS]
    out: List[Connection] = []
    for name in ctrl_inputs:
        if name in ("theta_d", "psi_d"):
            out.append(Connection(SIGNALS, name, CONTROLLER, name))
        elif name in ("tau_y_applied", "tau_z_applied"):
            out.append(Connection(SATURATION, name, CONTROLLER, name))
        else:
            out.append(Connection(PLANT, name, CONTROLLER, name))
    out += [Connection(CONTROLLER, "tau_y_cmd", SATURATION, "tau_y_cmd"),
            Connection(CONTROLLER, "tau_z_cmd", SATURATION, "tau_z_cmd")]
    for name in plant_inputs:
        src = SATURATION if name in ("tau_y", "tau_z") else SIGNALS
        out.append(Connection(src, name, PLANT, name))
    return tuple(out)


def step_nanoseconds(step: float) -> int:
    """The communication step in libcosim's integer nanoseconds (``auvtf.closed_loop``'s)."""
    try:
        return core_step_nanoseconds(step)
    except ValueError as exc:
        raise UsageError(f"{exc}: choose a step such as 0.1 or 0.05") from None


def setpoints_text(scenario: Scenario) -> str:
    """The ``setpoints`` parameter of ScenarioSignals.fmu (``auvtf.scenario.setpoints_text``)."""
    return schedule_text(scenario.setpoints)


def initial_values(scenario: Scenario, plant_params: Mapping[str, Any],
                   controller_params: Mapping[str, Any]) -> Dict[str, Dict[str, Any]]:
    """Instance -> parameter -> value written as initial values (the rest keep FMU defaults)."""
    phi, theta, psi = scenario.initial_euler
    wx, wy, wz = scenario.initial_omega
    dist = scenario.disturbance
    signals: Dict[str, Any] = {"setpoints": setpoints_text(scenario), "disturbance_omega": dist.omega}
    for axis, s, c in zip("xyz", dist.sin_amp, dist.cos_amp):
        signals[f"disturbance_sin_{axis}"] = s
        signals[f"disturbance_cos_{axis}"] = c
    return {
        PLANT: dict(plant_params, phi0=phi, theta0=theta, psi0=psi, omega_x0=wx, omega_y0=wy, omega_z0=wz),
        CONTROLLER: dict(controller_params),
        SATURATION: {"torque_limit": scenario.torque_limit},
        SIGNALS: signals,
    }


def fmu_variables(path: Path, instance: str) -> Dict[str, Any]:
    """Name -> fmpy ScalarVariable of an FMU (SimulationError if unreadable)."""
    try:
        md = read_model_description(str(path))
    except Exception as exc:
        raise SimulationError(f"{instance}: cannot read the model description of {path}: "
                              f"{' '.join(str(exc).split())}") from None
    return {v.name: v for v in md.modelVariables}


def typed_value(instance: str, name: str, var: Any, value: Any) -> Tuple[str, str]:
    """(element name, value text) of an initial value; the type comes from the FMU."""
    if var is None or var.causality != "parameter":
        raise UsageError(f"unknown parameter {name!r} of the {instance} FMU")
    t = var.type
    if t == "Real" and type(value) in (int, float) and math.isfinite(value):
        return "Real", repr(float(value))
    if t == "Integer" and type(value) is int:
        return "Integer", str(value)
    if t == "Boolean" and type(value) is bool:
        return "Boolean", "true" if value else "false"
    if t == "String" and type(value) is str:
        return "String", value
    raise UsageError(f"parameter {instance}.{name}: a {t} value is needed, got {value!r}")


def check_wiring(variables: Mapping[str, Mapping[str, Any]], links: Sequence[Connection]) -> None:
    """Every connection joins an output to an input of the right type; every input is fed once."""
    fed: Dict[Tuple[str, str], int] = {}
    for c in links:
        for inst, name, causality in ((c.source, c.output, "output"), (c.target, c.input, "input")):
            var = variables[inst].get(name)
            if var is None or var.causality != causality or var.type != "Real":
                got = "missing" if var is None else f"a {var.causality} {var.type}"
                raise SimulationError(f"{inst}: the FMU does not follow the FMI contract: {causality} Real "
                                      f"variable {name!r} is {got} (rebuild with `python -m runner build`)",
                                      instance=inst)
        fed[(c.target, c.input)] = fed.get((c.target, c.input), 0) + 1
    for inst, vs in variables.items():
        for v in vs.values():
            if v.causality == "input" and fed.get((inst, v.name), 0) != 1:
                raise SimulationError(f"{inst}: input {v.name!r} is connected {fed.get((inst, v.name), 0)} "
                                      "times in the exported system (expected once)", instance=inst)


def prepare(scenario: Scenario, controller: str, controller_params: Optional[Mapping[str, Any]] = None,
            plant_params: Optional[Mapping[str, Any]] = None,
            fmu_dir: Optional[Path | str] = None) -> Prepared:
    """Check the request and the FMUs and compute the initial values of the system.

    Raises UsageError (unknown controller or parameter, missing FMU, a step that is not a whole
    number of nanoseconds) or SimulationError (an FMU that does not follow the contract).
    """
    spec = controller_spec(P.check_controller(controller))
    step_ns = step_nanoseconds(scenario.step)
    pover = check_overrides(PLANT, P.PLANT, plant_params or {})
    cover = check_overrides(CONTROLLER, spec.params, controller_params or {})
    models = {PLANT: PLANT_MODEL, CONTROLLER: spec.fmu_name, SATURATION: SATURATION_MODEL,
              SIGNALS: SIGNALS_MODEL}
    sources: Dict[str, Path] = {}
    for inst, model in models.items():
        path = fmu_file(model, Path(fmu_dir) if fmu_dir is not None else None)
        if not path.is_file():
            raise UsageError(f"FMU not found: {path} (build it with `python -m runner build`)")
        sources[inst] = path
    variables = {inst: fmu_variables(path, inst) for inst, path in sources.items()}
    links = connections()
    check_wiring(variables, links)
    # The delay the exported topology implies and the scenario's limit, for the controller's
    # predictor, where the controller FMU has them and the caller did not set them.
    coupling = {k: v for k, v in coupling_parameters(ALGORITHM, scenario).items()
                if getattr(variables[CONTROLLER].get(k), "causality", None) == "parameter"}
    raw = initial_values(scenario, pover, dict(coupling, **cover))
    typed = {inst: {name: typed_value(inst, name, variables[inst].get(name), value)
                    for name, value in vals.items()} for inst, vals in raw.items()}
    return Prepared(scenario, controller, {PLANT: pover, CONTROLLER: cover}, sources, variables, links,
                    raw, typed, step_ns)


def manifest(prep: Prepared, system_file: str, fmu_files: Mapping[str, str]) -> Dict[str, Any]:
    """What an export records about itself (``export.json``): the scenario, the controller, the
    overrides and initial values, the grid, the FMUs (file, SHA-256) and the connections."""
    return {
        "format_version": FORMAT_VERSION,
        "system": system_file,
        "scenario": dataclasses.asdict(prep.scenario),
        "controller": prep.controller,
        "overrides": prep.overrides,
        "initial_values": prep.raw,
        "step_ns": prep.step_ns,
        "steps": prep.scenario.steps,
        "python": platform.python_version(),
        "fmus": {inst: {"file": fmu_files[inst], "sha256": sha256_of(path)} for inst, path in prep.sources.items()},
        "connections": [dataclasses.asdict(c) for c in prep.links],
    }


def staged_path(group: WriteGroup, dest: Path) -> Path:
    """A temporary path beside ``dest``, renamed to ``dest`` when ``group`` commits (removed if it
    does not): write the file there."""
    tmp = dest.with_name(f".{dest.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    group.move(tmp, dest)
    return tmp


def stage_copy(group: WriteGroup, src: Path, dest: Path) -> None:
    """Copy ``src`` to a temporary file beside ``dest``, renamed to ``dest`` when ``group`` commits."""
    shutil.copyfile(src, staged_path(group, dest))


def libpython_path() -> str:
    """Path of this interpreter's shared libpython (what a non-Python host must preload)."""
    libdir = sysconfig.get_config_var("LIBDIR") or ""
    name = sysconfig.get_config_var("INSTSONAME") or sysconfig.get_config_var("LDLIBRARY") or "libpython3.so"
    return str(Path(libdir, name))


def column_sources(names: Sequence[str], reals: Mapping[str, Any]) -> List[Tuple[str, str, int]]:
    """Column -> (instance, variable, sample offset) for the columns after ``time`` (module
    docstring); ``reals`` holds each instance's Real variable names (SimulationError if one is
    missing)."""
    sources: List[Tuple[str, str, int]] = []
    for name in names[1:]:
        inst, _, var = name.partition(".")
        if inst == PLANT:
            sources.append((PLANT, var, 0))
        elif inst == CONTROLLER:
            sources.append((CONTROLLER, var, 1))
        else:
            src_inst, src_var = RUNNER_SOURCES[var]
            sources.append((src_inst, src_var, 1 if src_inst == SATURATION else 0))
    for inst, var in sorted({(inst, var) for inst, var, _ in sources}):
        if var not in reals[inst]:
            raise SimulationError(f"{inst}: the exported FMU has no Real variable {var!r}", instance=inst)
    return sources


def columns_from_samples(names: Sequence[str], sources: Sequence[Tuple[str, str, int]],
                         samples: Mapping[Tuple[str, str], Any], times: Sequence[float]) -> np.ndarray:
    """The result rows (``names``, ``time`` first) from per-variable sample arrays of a Jacobi run
    (sample 0 after initialization, s + 1 after step s; ``column_sources``)."""
    n = len(times)
    data = np.empty((n, len(names)), dtype=np.float64)
    data[:, 0] = times
    for j, (inst, var, offset) in enumerate(sources, start=1):
        data[:, j] = np.asarray(samples[(inst, var)], dtype=np.float64)[offset:offset + n]
    return data
