"""Export a scenario + controller as a self-contained libcosim (OSP) system.

``export_osp`` writes a directory that libcosim loads and runs unchanged, with no path into the
source tree: the four FMUs, ``OspSystemStructure.xml`` (system, connections, initial values),
``export.json`` (what was exported) and a short ``README.md``. libcosim's system structure has
no saturation and no way to compute the runner's signals, so two small FMUs carry that logic
(the same functions of ``auvtf.scenario`` the runner calls): ``TorqueSaturation.fmu`` and
``ScenarioSignals.fmu``.

Block diagram (instance names; every arrow is a libcosim connection, ``[d]`` = d communication
steps of delay under libcosim's fixed-step algorithm, a Jacobi scheme: every FMU steps from t on
the values transferred after the previous step)::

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
  diagram with a saturation does better: every FMU on a path adds one step, and libcosim's only
  zero-delay elements (the ``Functions``: linear transformation, sums) cannot clip.
- ``tau_*_applied`` keeps the contract ("torques actually applied during the previous
  interval"): the saturation outputs, one step late, the value it handed the plant, so the
  controller at t_k reads exactly what the plant applied over [t_(k-1), t_k]. Taking it from
  ``saturation.tau_*`` instead would hand the controller the torque of the *current* interval.

Time: libcosim counts integer nanoseconds and hands the FMUs t_k = (k * step_ns) / 1e9 and
h_k = t_(k+1) - t_k as doubles (both may differ from k * h and h by ulps); ``BaseStepSize`` is
written so that libcosim's truncation gives exactly step_ns (``base_step_text``).

``auvtf.closed_loop.simulate(..., algorithm="jacobi")`` and the fmpy runner's Jacobi mode compute
this scheme on this time grid, so the libcosim run of an export agrees with them bit for bit
(tests/test_osp_libcosim.py: Scenario 1, all controllers, every column of every row).

The two steps of actuation delay are what the controllers' delay predictor is for: the export
writes ``delay_steps = 2`` (and ``predictor_torque_limit`` = the scenario's limit) into the
controller's initial values, unless the caller overrides them, so the exported system runs
compensated with no flag from the user (docs/coupling-delay.md). The measured effect is in the
study's report (``python -m runner compare``), not here.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import platform
import secrets
import shutil
import sys
import sysconfig
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple
from xml.etree import ElementTree as ET

from fmpy import read_model_description

from auvtf import controller as controller_model
from auvtf import plant as plant_model
from auvtf.closed_loop import coupling_parameters
from auvtf.closed_loop import step_nanoseconds as core_step_nanoseconds
from auvtf.plant import PlantParams
from auvtf.registry import controller_spec
from auvtf.scenario import Scenario

from ..common.errors import SimulationError, UsageError
from ..common.files import WriteGroup, write_files, write_group
from . import params as P
from .fmus import fmu_file, sha256_of
from .master import PLANT_MODEL, check_overrides

#: The master algorithm the exported system amounts to (the fmpy runner's mode that reproduces it).
ALGORITHM = "jacobi"

SYSTEM_FILE = "OspSystemStructure.xml"
MANIFEST_FILE = "export.json"
README_FILE = "README.md"
OSP_NAMESPACE = "http://opensimulationplatform.com/MSMI/OSPSystemStructure"
SATURATION_MODEL = "TorqueSaturation"
SIGNALS_MODEL = "ScenarioSignals"
PLANT, CONTROLLER, SATURATION, SIGNALS = "plant", "controller", "saturation", "signals"
#: The runner's signals (``runner.<name>`` columns) and the FMU variables that carry them in the
#: exported system: runner signal -> (instance, variable). ``runner.cosim.libcosim_engine`` says at
#: which sample each is read.
RUNNER_SOURCES: Dict[str, Tuple[str, str]] = {
    "theta_d": (SIGNALS, "theta_d"), "psi_d": (SIGNALS, "psi_d"),
    "tau_y_applied": (SATURATION, "tau_y_applied"), "tau_z_applied": (SATURATION, "tau_z_applied"),
    "tau_d_x": (SIGNALS, "tau_d_x"), "tau_d_y": (SIGNALS, "tau_d_y"), "tau_d_z": (SIGNALS, "tau_d_z"),
}
FORMAT_VERSION = 1


@dataclass(frozen=True)
class Connection:
    """One libcosim VariableConnection: ``source.output -> target.input`` (Real)."""

    source: str
    output: str
    target: str
    input: str


@dataclass(frozen=True)
class Export:
    """What ``export_osp`` wrote: the directory, the system file, the FMU of each instance (and
    the built FMU it was copied from)."""

    directory: Path
    system_file: Path
    fmus: Dict[str, Path]
    sources: Dict[str, Path]
    step_ns: int
    steps: int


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


def base_step_text(step_ns: int) -> str:
    """``BaseStepSize`` text that libcosim reads back as exactly ``step_ns`` nanoseconds.

    libcosim parses the double and truncates it to nanoseconds (``duration_cast``): for some
    counts (e.g. 15 ns, 30 ns) the nearest double times 1e9 lies just below the count and would
    lose a nanosecond, so the nearest double that truncates to ``step_ns`` is written.
    """
    x = step_ns / 1e9
    for _ in range(64):
        got = math.trunc(x * 1e9)
        if got == step_ns:
            return repr(x)
        x = math.nextafter(x, math.inf if got < step_ns else -math.inf)
    raise UsageError(f"no double step size truncates to {step_ns} ns")


def setpoints_text(scenario: Scenario) -> str:
    """The ``setpoints`` parameter of ScenarioSignals.fmu: ``until theta_d psi_d`` (s, rad, rad)
    segments separated by ``;``, numbers in ``repr`` (read back bit-exactly)."""
    return "; ".join(f"{s.until!r} {s.theta_d!r} {s.psi_d!r}" for s in scenario.setpoints)


def initial_values(scenario: Scenario, plant_params: Mapping[str, Any],
                   controller_params: Mapping[str, Any]) -> Dict[str, Dict[str, Any]]:
    """Instance -> parameter -> value written as OSP InitialValues (the rest keep FMU defaults)."""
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


def _variables(path: Path, instance: str) -> Dict[str, Any]:
    """Name -> fmpy ScalarVariable of an FMU (SimulationError if unreadable)."""
    try:
        md = read_model_description(str(path))
    except Exception as exc:
        raise SimulationError(f"{instance}: cannot read the model description of {path}: "
                              f"{' '.join(str(exc).split())}") from None
    return {v.name: v for v in md.modelVariables}


def _typed_value(instance: str, name: str, var: Any, value: Any) -> Tuple[str, str]:
    """(OSP element name, value text) of an initial value; the type comes from the FMU."""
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


def system_structure(scenario: Scenario, fmus: Mapping[str, str],
                     values: Mapping[str, Mapping[str, Tuple[str, str]]],
                     links: Sequence[Connection]) -> ET.ElementTree:
    """The OspSystemStructure document (schema 0.1, fixed-step algorithm)."""
    root = ET.Element("OspSystemStructure", {"xmlns": OSP_NAMESPACE, "version": "0.1"})
    ET.SubElement(root, "StartTime").text = "0.0"
    ET.SubElement(root, "EndTime").text = repr(float(scenario.stop_time))
    ET.SubElement(root, "BaseStepSize").text = base_step_text(step_nanoseconds(scenario.step))
    ET.SubElement(root, "Algorithm").text = "fixedStep"
    sims = ET.SubElement(root, "Simulators")
    for instance, source in fmus.items():
        sim = ET.SubElement(sims, "Simulator", {"name": instance, "source": source})
        if values.get(instance):
            ivs = ET.SubElement(sim, "InitialValues")
            for name, (kind, text) in values[instance].items():
                iv = ET.SubElement(ivs, "InitialValue", {"variable": name})
                ET.SubElement(iv, kind, {"value": text})
    conns = ET.SubElement(root, "Connections")
    for c in links:
        vc = ET.SubElement(conns, "VariableConnection")
        ET.SubElement(vc, "Variable", {"simulator": c.source, "name": c.output})
        ET.SubElement(vc, "Variable", {"simulator": c.target, "name": c.input})
    ET.indent(root)
    return ET.ElementTree(root)


def _check_wiring(variables: Mapping[str, Mapping[str, Any]], links: Sequence[Connection]) -> None:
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


def _stage_copy(group: WriteGroup, src: Path, dest: Path) -> None:
    """Copy ``src`` to a temporary file beside ``dest``, renamed to ``dest`` when ``group`` commits."""
    tmp = dest.with_name(f".{dest.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    group.move(tmp, dest)
    shutil.copyfile(src, tmp)


def _readme(scenario: Scenario, controller: str, fmus: Mapping[str, str], step_ns: int) -> str:
    rows = "\n".join(f"| `{inst}` | `{src}` |" for inst, src in fmus.items())
    return f"""# {scenario.name} / {controller}: libcosim system (exported by `python -m runner export-osp`)

| instance | FMU |
|---|---|
{rows}

`{SYSTEM_FILE}` holds the system, its connections and the initial values (scenario initial
state, setpoint schedule, disturbance, torque limit, parameter overrides); `{MANIFEST_FILE}`
records what was exported. Fixed step {scenario.step!r} s ({step_ns} ns), Jacobi (libcosim's
fixed-step algorithm). `saturation` and `signals` carry the scenario's saturation and signals,
which libcosim's system structure cannot express; `tau_*_applied` of `saturation` feeds the
controller the torque the plant applied over the previous interval.

Run it from Python (the FMUs are pythonfmu FMUs; the host interpreter runs them):

    from libcosimpy.CosimExecution import CosimExecution
    ex = CosimExecution.from_osp_config_file("{SYSTEM_FILE}")
    ex.step({scenario.steps})   # {scenario.steps} steps of {scenario.step!r} s

Inside Python (libcosimpy) nothing else is needed: the interpreter is already loaded. A
non-Python host (e.g. the `cosim` command line, or a C program on libcosimc) must provide it:
the FMUs' library does not link libpython, and the interpreter it starts must find its standard
library. Use the Python the FMUs were exported with (Python {platform.python_version()}), e.g.

    LD_PRELOAD={libpython_path()} PYTHONHOME={sys.base_prefix} cosim run . --output-dir=results

Without LD_PRELOAD the FMUs fail to load (`undefined symbol: _Py_NoneStruct`); without
PYTHONHOME they fail to instantiate (`No module named 'math'`). Nothing else is needed: the FMUs
embed their Python code (auvtf, auvtf_fmi, pythonfmu) and use only the standard library.
"""


def libpython_path() -> str:
    """Path of this interpreter's shared libpython (what a non-Python host must preload)."""
    libdir = sysconfig.get_config_var("LIBDIR") or ""
    name = sysconfig.get_config_var("INSTSONAME") or sysconfig.get_config_var("LDLIBRARY") or "libpython3.so"
    return str(Path(libdir, name))


def export_osp(scenario: Scenario, controller: str, out_dir: Path | str,
               controller_params: Optional[Mapping[str, Any]] = None,
               plant_params: Optional[Mapping[str, Any]] = None,
               fmu_dir: Optional[Path | str] = None,
               before_commit: Optional[Callable[[], None]] = None) -> Export:
    """Write the libcosim system of ``scenario`` with ``controller`` into ``out_dir``.

    ``fmu_dir`` holds the built FMUs (default ``build/fmu``); they are copied, so the directory
    is self-contained and relocatable. Every file is first written to a temporary file beside its
    final name; ``before_commit()`` is called when all are complete (the command's point of no
    return: if it raises, every temporary file is removed, and ``out_dir`` too if this call
    created it) and then all are renamed into place, replacing the files of a previous export;
    other files in ``out_dir`` are left alone. Raises UsageError (unknown
    controller or parameter, missing FMU, a step libcosim cannot represent) or SimulationError
    (an FMU that does not follow the contract).
    """
    spec = controller_spec(P.check_controller(controller))
    step_ns = step_nanoseconds(scenario.step)
    pover = check_overrides(PLANT, PlantParams, plant_params or {})
    cover = check_overrides(CONTROLLER, spec.params, controller_params or {})
    models = {PLANT: PLANT_MODEL, CONTROLLER: spec.fmu_name, SATURATION: SATURATION_MODEL,
              SIGNALS: SIGNALS_MODEL}
    sources: Dict[str, Path] = {}
    for inst, model in models.items():
        path = fmu_file(model, Path(fmu_dir) if fmu_dir is not None else None)
        if not path.is_file():
            raise UsageError(f"FMU not found: {path} (build it with `python -m runner build`)")
        sources[inst] = path
    variables = {inst: _variables(path, inst) for inst, path in sources.items()}
    links = connections()
    _check_wiring(variables, links)
    # The delay the exported topology implies and the scenario's limit, for the controller's
    # predictor, where the controller FMU has them and the caller did not set them.
    coupling = {k: v for k, v in coupling_parameters(ALGORITHM, scenario).items()
                if getattr(variables[CONTROLLER].get(k), "causality", None) == "parameter"}
    raw = initial_values(scenario, pover, dict(coupling, **cover))
    typed = {inst: {name: _typed_value(inst, name, variables[inst].get(name), value)
                    for name, value in vals.items()} for inst, vals in raw.items()}

    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise UsageError(f"{out}: exists and is not a directory")
    fmu_names = {inst: path.name for inst, path in sources.items()}
    doc = system_structure(scenario, fmu_names, typed, links)
    xml = ET.tostring(doc.getroot(), encoding="utf-8", xml_declaration=True) + b"\n"
    manifest = {
        "format_version": FORMAT_VERSION,
        "system": SYSTEM_FILE,
        "scenario": dataclasses.asdict(scenario),
        "controller": controller,
        "overrides": {PLANT: pover, CONTROLLER: cover},
        "initial_values": raw,
        "step_ns": step_ns,
        "steps": scenario.steps,
        "python": platform.python_version(),
        "fmus": {inst: {"file": path.name, "sha256": sha256_of(path)} for inst, path in sources.items()},
        "connections": [dataclasses.asdict(c) for c in links],
    }
    texts = {out / MANIFEST_FILE: json.dumps(manifest, indent=2, allow_nan=False) + "\n",
             out / README_FILE: _readme(scenario, controller, fmu_names, step_ns),
             out / SYSTEM_FILE: xml.decode("utf-8")}
    with write_group(before_commit) as group:
        group.make_dirs(out)
        for path in sources.values():
            _stage_copy(group, path, out / path.name)
        write_files({path: (lambda f, text=text: f.write(text)) for path, text in texts.items()})
    return Export(out, out / SYSTEM_FILE, {inst: out / name for inst, name in fmu_names.items()},
                  dict(sources), step_ns, scenario.steps)
