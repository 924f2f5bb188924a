"""The exported system (``runner.cosim.system``) as an SSP 1.0 archive: write it, read it back.

``export_ssp`` writes one zip file, valid against the SSP 1.0 schemas (the XSDs fmpy ships,
``fmpy/ssp/schema``; ``tests/test_ssp.py`` validates every file)::

    SystemStructure.ssd            the system: one Component per FMU with its inputs, outputs and
                                   bound parameters as Connectors, the Connections, the Units,
                                   DefaultExperiment 0 .. stop_time
    resources/<Model>.fmu          the four FMUs (copies of the built ones)
    resources/SystemStructure.ssv  the initial values, bound on the system (names instance.parameter)
    resources/export.json          what was exported (``runner.cosim.system.manifest``)

The ``.ssv`` holds the OSP export's initial values, except String values equal to their FMU's
default (Scenario 1's setpoint schedule is ScenarioSignals' default): fmpy's SSP simulator sets
Real, Integer and Boolean values only, so a system without other String values runs there as it
is (``SspExport.strings`` names those that would stop it).

SSP 1.0 has no element for the communication step: it is written as the two annotations tools
read, ``osp:FixedStepAlgorithm baseStepSize`` on the DefaultExperiment (libcosim) and
``oms:FixedStepMaster stepSize`` on the system (OMSimulator). The archive is reproducible: the
same system gives the same bytes (sorted members, fixed timestamps).

``read_ssp`` reads an archive for the project's own SSP host (``runner.cosim.ssp_engine``) and
turns what is wrong with it into one-line ``UsageError``s: not a zip file, no
``SystemStructure.ssd``, a document that is not valid SSP 1.0, a component or parameter file
that the archive does not contain. It understands what ``export_ssp`` writes: a flat system of
FMU components, connections without transformations, ``.ssv`` parameter bindings on the system
or on a component (with ``prefix``).
"""

from __future__ import annotations

import json
import math
import zipfile
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any, Callable, Dict, List, Mapping, Optional, Tuple
from xml.etree import ElementTree as ET

from fmpy import read_model_description

from auvtf.scenario import Scenario

from ..common.errors import UsageError
from ..common.files import write_group
from .system import Connection, Prepared, manifest, prepare, staged_path

SSD_FILE = "SystemStructure.ssd"
SSV_FILE = "resources/SystemStructure.ssv"
MANIFEST_FILE = "resources/export.json"
SYSTEM_NAME = "closed_loop"
NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
    "oms": "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd",
}
_FMU_TYPE = "application/x-fmu-sharedlibrary"
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)
for _prefix, _uri in NS.items():
    ET.register_namespace(_prefix, _uri)


def _q(name: str) -> str:
    """``"ssd:System"`` -> ElementTree's ``"{namespace}System"``."""
    prefix, _, local = name.partition(":")
    return f"{{{NS[prefix]}}}{local}"


@dataclass(frozen=True)
class SspExport:
    """What ``export_ssp`` wrote: the archive, the grid, and the String initial values that differ
    from their FMU's default (fmpy's SSP simulator cannot set String parameters)."""

    path: Path
    step_ns: int
    steps: int
    strings: Tuple[str, ...]


@dataclass(frozen=True)
class SspSystem:
    """An SSP archive as the project's host reads it (``read_ssp``)."""

    path: Path
    name: str
    description: str
    components: Dict[str, str]                       # instance -> archive member of its FMU
    connections: Tuple[Connection, ...]
    values: Dict[str, Dict[str, Tuple[str, str]]]    # instance -> parameter -> (type, text)
    start_time: float
    stop_time: Optional[float]
    step: Optional[float]


# --------------------------------------------------------------------------- writing

def _units(prep: Prepared) -> List[Tuple[str, Dict[str, int]]]:
    """(name, base-unit exponents) of every unit the FMUs' Real variables use, sorted by name."""
    found: Dict[str, Dict[str, int]] = {}
    for path in prep.sources.values():
        for u in read_model_description(str(path)).unitDefinitions:
            b = u.baseUnit
            found[u.name] = {k: int(getattr(b, k)) for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
                             if b is not None and getattr(b, k)}
    return sorted(found.items())


def bound_values(prep: Prepared) -> Dict[str, Dict[str, Tuple[str, str]]]:
    """The initial values the ``.ssv`` binds: all of them but String values equal to the FMU's
    default (module docstring)."""
    return {inst: {name: (kind, text) for name, (kind, text) in values.items()
                   if kind != "String" or prep.variables[inst][name].start != text}
            for inst, values in prep.typed.items()}


def _connectors(parent: ET.Element, variables: Mapping[str, Any], bound: Mapping[str, Any]) -> None:
    """Connectors of a component: every input and output, and the parameters the system binds."""
    conns = ET.SubElement(parent, _q("ssd:Connectors"))
    for v in variables.values():
        kind = v.causality if v.causality in ("input", "output") else "parameter" if v.name in bound else None
        if kind is None:
            continue
        c = ET.SubElement(conns, _q("ssd:Connector"), {"name": v.name, "kind": kind})
        unit = v.unit or (v.declaredType.unit if v.declaredType is not None else None)
        ET.SubElement(c, _q(f"ssc:{v.type}"), {"unit": unit} if v.type == "Real" and unit else {})


def _annotation(parent: ET.Element, kind: str, child: ET.Element) -> None:
    annotations = ET.SubElement(parent, _q("ssd:Annotations"))
    ET.SubElement(annotations, _q("ssc:Annotation"), {"type": kind}).append(child)


def system_description(prep: Prepared, members: Mapping[str, str]) -> ET.Element:
    """The SystemStructure.ssd document of a prepared system (``members``: instance -> FMU member)."""
    sc = prep.scenario
    root = ET.Element(_q("ssd:SystemStructureDescription"),
                      {"version": "1.0", "name": sc.name,
                       "generationTool": "auv-transverse-fmu (python -m runner export-ssp)"})
    if sc.description:
        root.set("description", sc.description)
    system = ET.SubElement(root, _q("ssd:System"), {"name": SYSTEM_NAME})
    bindings = ET.SubElement(system, _q("ssd:ParameterBindings"))
    ET.SubElement(bindings, _q("ssd:ParameterBinding"), {"source": SSV_FILE})
    elements = ET.SubElement(system, _q("ssd:Elements"))
    bound = bound_values(prep)
    for inst, member in members.items():
        comp = ET.SubElement(elements, _q("ssd:Component"), {"name": inst, "type": _FMU_TYPE, "source": member})
        _connectors(comp, prep.variables[inst], bound[inst])
    conns = ET.SubElement(system, _q("ssd:Connections"))
    for c in prep.links:
        ET.SubElement(conns, _q("ssd:Connection"), {"startElement": c.source, "startConnector": c.output,
                                                    "endElement": c.target, "endConnector": c.input})
    step = repr(float(sc.step))
    info = ET.Element(_q("oms:Annotations"))
    ET.SubElement(ET.SubElement(info, _q("oms:SimulationInformation")), _q("oms:FixedStepMaster"),
                  {"description": "oms-ma", "stepSize": step})
    _annotation(system, "org.openmodelica", info)
    units = ET.SubElement(root, _q("ssd:Units"))
    for name, exponents in _units(prep):
        ET.SubElement(ET.SubElement(units, _q("ssc:Unit"), {"name": name}), _q("ssc:BaseUnit"),
                      {k: str(e) for k, e in exponents.items()})
    experiment = ET.SubElement(root, _q("ssd:DefaultExperiment"),
                               {"startTime": "0.0", "stopTime": repr(float(sc.stop_time))})
    algorithm = ET.Element(_q("osp:Algorithm"))
    ET.SubElement(algorithm, _q("osp:FixedStepAlgorithm"), {"baseStepSize": step})
    _annotation(experiment, "com.opensimulationplatform", algorithm)
    ET.indent(root)
    return root


def parameter_values(prep: Prepared) -> ET.Element:
    """The SystemStructure.ssv document: every initial value as ``instance.parameter``."""
    root = ET.Element(_q("ssv:ParameterSet"), {"version": "1.0", "name": "initial_values"})
    params = ET.SubElement(root, _q("ssv:Parameters"))
    for inst, values in bound_values(prep).items():
        for name, (kind, text) in values.items():
            p = ET.SubElement(params, _q("ssv:Parameter"), {"name": f"{inst}.{name}"})
            ET.SubElement(p, _q(f"ssv:{kind}"), {"value": text})
    ET.indent(root)
    return root


def _xml(root: ET.Element) -> bytes:
    return ET.tostring(root, encoding="utf-8", xml_declaration=True) + b"\n"


def _default_strings(prep: Prepared) -> Tuple[str, ...]:
    """``instance.parameter`` of the String values the ``.ssv`` binds (fmpy cannot set them)."""
    return tuple(f"{inst}.{name}" for inst, values in bound_values(prep).items()
                 for name, (kind, _) in values.items() if kind == "String")


def archive_members(prep: Prepared) -> Dict[str, Any]:
    """Member name -> bytes (or the Path of an FMU to copy), in archive order."""
    members = {inst: f"resources/{path.name}" for inst, path in prep.sources.items()}
    out: Dict[str, Any] = {SSD_FILE: _xml(system_description(prep, members)),
                           SSV_FILE: _xml(parameter_values(prep))}
    man = manifest(prep, SSD_FILE, members)
    out[MANIFEST_FILE] = (json.dumps(man, indent=2, allow_nan=False) + "\n").encode("utf-8")
    for inst, member in members.items():
        out[member] = prep.sources[inst]
    return out


def _write_zip(target: Path, members: Mapping[str, Any]) -> None:
    """A zip with fixed timestamps: XML and JSON deflated, FMUs (zips themselves) stored."""
    with zipfile.ZipFile(target, "w") as zf:
        for name, content in members.items():
            info = zipfile.ZipInfo(name, _ZIP_DATE)
            info.external_attr = 0o644 << 16
            if isinstance(content, Path):
                info.compress_type = zipfile.ZIP_STORED
                zf.writestr(info, content.read_bytes())
            else:
                info.compress_type = zipfile.ZIP_DEFLATED
                zf.writestr(info, content)


def export_ssp(scenario: Scenario, controller: str, out_file: Path | str,
               controller_params: Optional[Mapping[str, Any]] = None,
               plant_params: Optional[Mapping[str, Any]] = None,
               fmu_dir: Optional[Path | str] = None, force: bool = False,
               before_commit: Optional[Callable[[], None]] = None) -> SspExport:
    """Write the SSP archive of ``scenario`` with ``controller`` to ``out_file``, atomically.

    The archive is written to a temporary file beside ``out_file`` and renamed over it after
    ``before_commit()`` (the command's point of no return; if it raises, nothing is left).
    Raises UsageError (``out_file`` exists and ``force`` is not set, or is a directory; unknown
    controller or parameter; missing FMU; a step that is no whole number of nanoseconds) or
    SimulationError (an FMU that does not follow the contract).
    """
    out = Path(out_file)
    if out.is_dir():
        raise UsageError(f"{out}: is a directory (give the archive's file name, e.g. system.ssp)")
    if out.exists() and not force:
        raise UsageError(f"{out}: exists (--force replaces it)")
    prep = prepare(scenario, controller, controller_params, plant_params, fmu_dir)
    members = archive_members(prep)
    with write_group(before_commit) as group:
        _write_zip(staged_path(group, out), members)
    return SspExport(out, prep.step_ns, scenario.steps, _default_strings(prep))


# --------------------------------------------------------------------------- reading

@lru_cache(maxsize=None)
def _schema(name: str) -> Any:
    """fmpy's copy of an SSP 1.0 XSD, compiled (lxml)."""
    import fmpy.ssp
    from lxml import etree
    return etree.XMLSchema(file=str(Path(fmpy.ssp.__file__).parent / "schema" / name))


def schema_errors(data: bytes, schema: str) -> List[str]:
    """Why ``data`` is not valid against fmpy's SSP 1.0 ``schema`` (empty if it is): one
    ``line N: message`` per error, or the XML parser's message."""
    from lxml import etree
    try:
        doc = etree.fromstring(data)
    except etree.XMLSyntaxError as exc:
        return [f"not well-formed XML: {exc}"]
    xsd = _schema(schema)
    if xsd.validate(doc):
        return []
    return [f"line {e.line}: {' '.join(e.message.split())}" for e in xsd.error_log]


def _document(zf: zipfile.ZipFile, label: str, member: str, schema: str) -> ET.Element:
    """A member of the archive, checked against its SSP schema and parsed."""
    try:
        data = zf.read(member)
    except KeyError:
        raise UsageError(f"{label}: {member} is not in the archive") from None
    errors = schema_errors(data, schema)
    if errors:
        raise UsageError(f"{label}: {member} is not valid SSP 1.0: {errors[0]}")
    return ET.fromstring(data)


def _ssv_values(root: ET.Element, prefix: str) -> Dict[str, Tuple[str, str]]:
    """Hierarchical name -> (type, text) of a parameter set (``prefix`` prepended)."""
    out: Dict[str, Tuple[str, str]] = {}
    for p in root.iterfind("ssv:Parameters/ssv:Parameter", NS):
        value = next(iter(p), None)
        if value is not None:
            out[prefix + p.get("name", "")] = (value.tag.rpartition("}")[2], value.get("value", ""))
    return out


def _bindings(zf: zipfile.ZipFile, label: str, element: ET.Element, scope: str) -> Dict[str, Tuple[str, str]]:
    """The parameter values an element binds, by hierarchical name within the system."""
    out: Dict[str, Tuple[str, str]] = {}
    for b in element.iterfind("ssd:ParameterBindings/ssd:ParameterBinding", NS):
        source = b.get("source")
        if not source or b.find("ssd:ParameterMapping", NS) is not None:
            raise UsageError(f"{label}: a parameter binding of {scope or 'the system'} has no source file or "
                             "a parameter mapping (the project's host reads .ssv files only)")
        root = _document(zf, label, source, "SystemStructureParameterValues.xsd")
        out.update(_ssv_values(root, (f"{scope}." if scope else "") + (b.get("prefix") or "")))
    return out


def _step_size(root: ET.Element, system: ET.Element) -> Optional[float]:
    """The communication step from the OSP or OMSimulator annotation, if either is there."""
    for node, path, attr in ((root, "ssd:DefaultExperiment/ssd:Annotations/ssc:Annotation/osp:Algorithm/"
                                    "osp:FixedStepAlgorithm", "baseStepSize"),
                             (system, "ssd:Annotations/ssc:Annotation/oms:Annotations/oms:SimulationInformation/"
                                      "oms:FixedStepMaster", "stepSize")):
        found = node.find(path, NS)
        if found is not None and found.get(attr):
            return float(found.get(attr))
    return None


def _open(path: Path) -> zipfile.ZipFile:
    label = str(path)
    if not path.is_file():
        raise UsageError(f"{label}: no such file")
    if not zipfile.is_zipfile(path):
        raise UsageError(f"{label}: not an SSP archive (not a zip file)")
    zf = zipfile.ZipFile(path)
    if SSD_FILE not in zf.namelist():
        zf.close()
        raise UsageError(f"{label}: not an SSP archive: it has no {SSD_FILE}")
    return zf


def read_ssp(path: Path | str) -> SspSystem:
    """The system of an SSP archive (module docstring); UsageError for what is wrong with it."""
    path = Path(path)
    label = str(path)
    with _open(path) as zf:
        root = _document(zf, label, SSD_FILE, "SystemStructureDescription.xsd")
        system = root.find("ssd:System", NS)
        if system.find("ssd:Elements/ssd:System", NS) is not None:
            raise UsageError(f"{label}: sub-systems are not supported by the project's host")
        components: Dict[str, str] = {}
        values: Dict[str, Dict[str, Tuple[str, str]]] = {}
        names = zf.namelist()
        for comp in system.iterfind("ssd:Elements/ssd:Component", NS):
            inst, source = comp.get("name"), comp.get("source", "")
            if comp.get("type", _FMU_TYPE) != _FMU_TYPE:
                raise UsageError(f"{label}: component {inst!r} is not an FMU ({comp.get('type')})")
            if source not in names:
                raise UsageError(f"{label}: component {inst!r} names {source}, which is not in the archive")
            components[inst] = source
            values[inst] = _bindings(zf, label, comp, "")
        for name, typed in _bindings(zf, label, system, "").items():   # the system's win (SSP 1.0)
            inst, dot, param = name.partition(".")
            if dot and inst in values:
                values[inst][param] = typed
        links = tuple(_connection(label, c, components) for c in system.iterfind("ssd:Connections/ssd:Connection", NS))
        experiment = root.find("ssd:DefaultExperiment", NS)
    start = float(experiment.get("startTime", "0")) if experiment is not None else 0.0
    stop = experiment.get("stopTime") if experiment is not None else None
    return SspSystem(path, root.get("name", ""), root.get("description", ""), components, links, values,
                     start, float(stop) if stop is not None else None, _step_size(root, system))


def _connection(label: str, c: ET.Element, components: Mapping[str, str]) -> Connection:
    """One connection between two components (UsageError otherwise, or with a transformation)."""
    a, b = c.get("startElement"), c.get("endElement")
    if a not in components or b not in components:
        raise UsageError(f"{label}: connection {a}.{c.get('startConnector')} -> {b}.{c.get('endConnector')} "
                         "does not join two components of the system")
    if len(c):
        if any(child.tag != _q("ssd:ConnectionGeometry") for child in c):
            raise UsageError(f"{label}: connection {a}.{c.get('startConnector')} -> {b}.{c.get('endConnector')} "
                             "has a transformation (not supported by the project's host)")
    return Connection(a, c.get("startConnector", ""), b, c.get("endConnector", ""))


def member_bytes(path: Path, member: str) -> bytes:
    """One member of an archive (an FMU to extract)."""
    with zipfile.ZipFile(path) as zf:
        return zf.read(member)


def typed_python(kind: str, text: str, where: str) -> Any:
    """An ``.ssv`` value text as the Python value of its type (UsageError if it does not parse)."""
    try:
        if kind == "Real":
            value = float(text)
            if not math.isfinite(value):
                raise ValueError
            return value
        if kind in ("Integer", "Enumeration"):
            return int(text)
        if kind == "Boolean":
            if text not in ("true", "false", "1", "0"):
                raise ValueError
            return text in ("true", "1")
        return text
    except ValueError:
        raise UsageError(f"{where}: {text!r} is not a valid {kind} value") from None
