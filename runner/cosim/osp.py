"""Export a scenario + controller as a self-contained libcosim (OSP) system.

``export_osp`` writes a directory that libcosim loads and runs unchanged, with no path into the
source tree: the four FMUs, ``OspSystemStructure.xml`` (system, connections, initial values),
``export.json`` (what was exported) and a short ``README.md``. The system itself (instances,
connections, initial values, the saturation and signals FMUs, its Jacobi delays) is
``runner.cosim.system``'s, shared with the SSP export (``runner.cosim.ssp``).

Time: libcosim counts integer nanoseconds and hands the FMUs t_k = (k * step_ns) / 1e9 and
h_k = t_(k+1) - t_k as doubles (both may differ from k * h and h by ulps); ``BaseStepSize`` is
written so that libcosim's truncation gives exactly step_ns (``base_step_text``).

``auvtf.closed_loop.simulate(..., algorithm="jacobi")`` and the fmpy runner's Jacobi mode compute
this scheme on this time grid, so the libcosim run of an export agrees with them bit for bit
(tests/test_osp_libcosim.py: Scenario 1, all controllers, every column of every row). The export
writes ``delay_steps = 2`` into the controller's initial values (``runner.cosim.system``), so the
exported system runs compensated with no flag from the user (docs/coupling-delay.md).
"""

from __future__ import annotations

import json
import math
import platform
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Dict, Mapping, Optional, Sequence, Tuple
from xml.etree import ElementTree as ET

from auvtf.scenario import Scenario

from ..common.errors import UsageError
from ..common.files import write_files, write_group
# (connections, setpoints_text, initial_values, libpython_path: also the names of this module)
from .system import (Connection, connections, initial_values, libpython_path,  # noqa: F401
                     manifest, prepare, setpoints_text, stage_copy, step_nanoseconds)

SYSTEM_FILE = "OspSystemStructure.xml"
MANIFEST_FILE = "export.json"
README_FILE = "README.md"
OSP_NAMESPACE = "http://opensimulationplatform.com/MSMI/OSPSystemStructure"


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
    prep = prepare(scenario, controller, controller_params, plant_params, fmu_dir)
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise UsageError(f"{out}: exists and is not a directory")
    fmu_names = {inst: path.name for inst, path in prep.sources.items()}
    doc = system_structure(scenario, fmu_names, prep.typed, prep.links)
    xml = ET.tostring(doc.getroot(), encoding="utf-8", xml_declaration=True) + b"\n"
    texts = {out / MANIFEST_FILE: json.dumps(manifest(prep, SYSTEM_FILE, fmu_names), indent=2,
                                             allow_nan=False) + "\n",
             out / README_FILE: _readme(scenario, controller, fmu_names, prep.step_ns),
             out / SYSTEM_FILE: xml.decode("utf-8")}
    with write_group(before_commit) as group:
        group.make_dirs(out)
        for path in prep.sources.values():
            stage_copy(group, path, out / path.name)
        write_files({path: (lambda f, text=text: f.write(text)) for path, text in texts.items()})
    return Export(out, out / SYSTEM_FILE, {inst: out / name for inst, name in fmu_names.items()},
                  dict(prep.sources), prep.step_ns, scenario.steps)
