"""Scenario files: TOML in, ``auvtf.scenario.Scenario`` (plus parameter overrides) out.

A SCENARIO argument is either the name of a bundled scenario (``runner/cosim/scenarios/<name>.toml``:
``scenario1``, ``scenario2``, the paper's Sec. 4 experiments) or the path of a ``.toml`` file.

The keys are declared here (``TOP_KEYS``, ``TABLE_KEYS``, ``SETPOINT_KEYS``, ``DISTURBANCE_KEYS``:
kind, unit, default or required, meaning; the ``[plant]`` table takes the parameters of
``auvtf.plant.PlantParams`` and, with ``model = "6dof"``, of ``auvtf.plant6dof.SixDofParams``
(a parameter of the model not chosen is an error: ``runner.cosim.params.check_plant``), the
``[controller]`` table those of each controller, ``[[fault]]`` the keys of
``runner.cosim.faults``), and the parser reads the file by these declarations. ``template()``
writes them out as a commented scenario file with every key, its default and its unit
(``python -m runner info --scenario-template``), which loads as Scenario 1 with a name of its
own. In short (angles in degrees, as the key names say; everything else SI)::

    name = "scenario1"            # results go to <out>/<name>/
    stop_time = 800.0             # s
    step = 0.1                    # s
    torque_limit = 15.0           # N.m
    [[setpoint]]                  # one or more, 'until' increasing
    until = 800.0                 # s
    theta_d_deg = 90.0
    psi_d_deg = 0.0
    [disturbance]                 # tau_d(t) = sin_amp sin(w t) + cos_amp cos(w t)
    omega_over_pi = 0.02
    sin_amp = [-0.1, 0.2, -0.2]
    cos_amp = [0.2, -0.3, 0.1]

Unknown keys, wrong types and unknown parameter names are errors (``UsageError``, one line
naming the file, the table and the key); numbers may be written as integers. After the setpoint
schedule the last setpoint holds (``Scenario.setpoint``). Command-line ``--set`` overrides win
over the file's tables.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Mapping, Tuple

from auvtf.plant import PlantParams
from auvtf.plant6dof import SixDofParams
from auvtf.registry import CONTROLLERS, controller_spec
from auvtf.scenario import Scenario, SetpointSegment, SinusoidalDisturbance

from ..common.errors import UsageError
from . import faults as F
from . import params as P

BUNDLED_DIR = Path(__file__).resolve().parent / "scenarios"

_NAME_RE = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]*$")
#: The default of a key that must be given.
REQUIRED: Any = type("Required", (), {"__repr__": lambda self: "REQUIRED"})()


@dataclass(frozen=True)
class Key:
    """One key of a scenario file: its TOML kind, unit, meaning and default (``REQUIRED``)."""

    name: str
    kind: str
    unit: str
    description: str
    default: Any = REQUIRED


_EULER = {"phi": "roll", "theta": "pitch", "psi": "yaw"}
TOP_KEYS: Tuple[Key, ...] = (
    Key("name", "string", "", "results go to <out>/<name>/ (letters, digits, _ . -)"),
    Key("description", "string", "", "one line on what the scenario is", ""),
    Key("stop_time", "number", "s", "duration, a whole number of steps"),
    Key("step", "number", "s", "communication step h (time grid t_k = k h)"),
    Key("torque_limit", "number", "N.m", "saturation of tau_y and tau_z, > 0"),
) + tuple(Key(f"{a}0_deg", "number", "deg", f"initial {w} (Z-Y-X Euler angle)", 0.0) for a, w in _EULER.items()) \
  + tuple(Key(f"omega_{x}0_deg_s", "number", "deg/s", f"initial body rate {x}", 0.0) for x in "xyz")
TABLE_KEYS: Tuple[Key, ...] = (
    Key("setpoint", "array of tables", "", "one or more [[setpoint]], 'until' increasing; the last holds after it"),
    Key("disturbance", "table", "", "tau_d(t) = sin_amp sin(w t) + cos_amp cos(w t), per axis (roll, pitch, yaw)"),
    Key("plant", "table", "", "plant parameter overrides: PlantParams, and SixDofParams with model = \"6dof\"", {}),
    Key("controller", "table", "", "overrides for whichever controller runs; [controller.<name>] for one "
                                   "controller only (wins over [controller])", {}),
    Key("fault", "array of tables", "", "faults the runner injects between the FMUs (runner/cosim/faults.py)", ()),
)
SETPOINT_KEYS: Tuple[Key, ...] = (
    Key("until", "number", "s", "hold this setpoint up to and including t = until"),
    Key("theta_d_deg", "number", "deg", "pitch setpoint (Z-Y-X Euler angle)"),
    Key("psi_d_deg", "number", "deg", "yaw setpoint (Z-Y-X Euler angle)"),
)
DISTURBANCE_KEYS: Tuple[Key, ...] = (
    Key("omega", "number", "rad/s", "angular frequency w (exactly one of omega and omega_over_pi)", None),
    Key("omega_over_pi", "number", "1", "w / pi (exactly one of omega and omega_over_pi)", None),
    Key("sin_amp", "vec3", "N.m", "amplitudes of sin(w t), (roll, pitch, yaw)"),
    Key("cos_amp", "vec3", "N.m", "amplitudes of cos(w t), (roll, pitch, yaw)"),
)
_TOP_KEYS = tuple(k.name for k in TOP_KEYS + TABLE_KEYS)
_SETPOINT_KEYS = tuple(k.name for k in SETPOINT_KEYS)
_DISTURBANCE_KEYS = tuple(k.name for k in DISTURBANCE_KEYS)


@dataclass(frozen=True)
class ScenarioSpec:
    """A loaded scenario: the core's ``Scenario`` and the file's parameter overrides."""

    scenario: Scenario
    source: str
    plant: Mapping[str, Any] = field(default_factory=dict)
    controller: Mapping[str, Any] = field(default_factory=dict)
    controller_by_name: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    #: The ``[[fault]]`` entries, in file order (``runner.cosim.faults.Fault``).
    faults: Tuple[F.Fault, ...] = ()

    @property
    def name(self) -> str:
        return self.scenario.name

    def plant_overrides(self) -> Dict[str, Any]:
        """The ``[plant]`` table (checked at load time)."""
        return dict(self.plant)

    def controller_overrides(self, controller: str) -> Dict[str, Any]:
        """``[controller]`` then ``[controller.<controller>]`` entries, checked for that controller."""
        ptype = P.params_type("controller", controller)
        where = f"{self.source}: [controller]: "
        for name in self.controller:
            if name not in P.field_types(ptype):
                raise UsageError(f"{where}{name!r} is not a parameter of the {controller} controller "
                                 f"({ptype.__name__})")
        merged = dict(self.controller)
        merged.update(self.controller_by_name.get(controller, {}))
        return merged


def bundled_names() -> List[str]:
    """Names of the bundled scenarios, sorted."""
    return sorted(p.stem for p in BUNDLED_DIR.glob("*.toml"))


def resolve(argument: str) -> Path:
    """The TOML file a SCENARIO argument designates (bundled name or path)."""
    if argument in bundled_names():
        return BUNDLED_DIR / f"{argument}.toml"
    path = Path(argument)
    if path.suffix == ".toml" or path.parent != Path(".") or path.exists():
        if not path.is_file():
            raise UsageError(f"scenario file not found: {argument}")
        return path
    raise UsageError(f"unknown scenario {argument!r}: bundled scenarios are "
                     f"{', '.join(bundled_names())} (or give the path of a .toml file)")


def load(argument: str) -> ScenarioSpec:
    """Load a bundled scenario by name or a scenario file by path."""
    path = resolve(argument)
    source = path.name if path.parent == BUNDLED_DIR else str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise UsageError(f"{source}: cannot read: {exc}") from None
    return loads(text, source)


def loads(text: str, source: str = "<string>") -> ScenarioSpec:
    """Parse scenario TOML text; ``source`` names it in error messages."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise UsageError(f"{source}: invalid TOML: {exc}") from None
    return _Parser(source).parse(doc)


class _Parser:
    """Checks one TOML document key by key, so that each error names exactly what is wrong."""

    def __init__(self, source: str) -> None:
        self.source = source

    def error(self, table: str, message: str) -> UsageError:
        return UsageError(f"{self.source}: {table}: {message}")

    def keys(self, doc: Mapping[str, Any], allowed: Tuple[str, ...], table: str) -> None:
        for key in doc:
            if key not in allowed:
                raise self.error(table, f"unknown key {key!r} (allowed: {', '.join(allowed)})")

    def value(self, doc: Mapping[str, Any], key: Key, table: str) -> Any:
        """A declared key's value (its default if absent and not required)."""
        return self.get(doc, key.name, key.kind, table, None if key.default is REQUIRED else key.default,
                        required=key.default is REQUIRED)

    def get(self, doc: Mapping[str, Any], key: str, kind: str, table: str,
            default: Any = None, required: bool = True) -> Any:
        if key not in doc:
            if required:
                raise self.error(table, f"missing required key {key!r}")
            return default
        value = doc[key]
        if kind == "number":
            if type(value) not in (int, float):
                raise self.error(table, f"key {key!r}: expected a number, got {P.value_label(value)}")
            if not math.isfinite(value):
                raise self.error(table, f"key {key!r}: must be finite, got {value!r}")
            return float(value)
        if kind == "string":
            if type(value) is not str:
                raise self.error(table, f"key {key!r}: expected a string, got {P.value_label(value)}")
            return value
        if kind == "vec3":
            if (type(value) is not list or len(value) != 3
                    or any(type(x) not in (int, float) or not math.isfinite(x) for x in value)):
                raise self.error(table, f"key {key!r}: expected an array of 3 finite numbers, "
                                        f"got {P.value_label(value)}")
            return tuple(float(x) for x in value)
        if kind == "table":
            if type(value) is not dict:
                raise self.error(table, f"key {key!r}: expected a table, got {P.value_label(value)}")
            return value
        if kind == "array of tables":
            if type(value) is not list or not value or any(type(x) is not dict for x in value):
                raise self.error(table, f"key {key!r}: expected one or more [[{key}]] tables, "
                                        f"got {P.value_label(value)}")
            return value
        raise AssertionError(kind)

    def parse(self, doc: Mapping[str, Any]) -> ScenarioSpec:
        top = "[top level]"
        self.keys(doc, _TOP_KEYS, top)
        v = {k.name: self.value(doc, k, top) for k in TOP_KEYS}
        name, stop_time, step = v["name"], v["stop_time"], v["step"]
        if not _NAME_RE.match(name):
            raise self.error(top, f"key 'name': {name!r} is not usable as a directory name "
                                  "(letters, digits, '_', '.', '-')")
        euler = tuple(math.radians(v[f"{a}0_deg"]) for a in _EULER)
        omega = tuple(math.radians(v[f"omega_{x}0_deg_s"]) for x in "xyz")
        tables = {k.name: k for k in TABLE_KEYS}
        setpoints = tuple(self.setpoint(i, seg) for i, seg in
                          enumerate(self.value(doc, tables["setpoint"], top)))
        disturbance = self.disturbance(self.value(doc, tables["disturbance"], top))
        description, torque_limit = v["description"], v["torque_limit"]
        try:
            scenario = Scenario(name, stop_time, setpoints, step=step, torque_limit=torque_limit,
                                disturbance=disturbance, initial_euler=euler,  # type: ignore[arg-type]
                                initial_omega=omega, description=description)  # type: ignore[arg-type]
        except ValueError as exc:
            raise self.error(top, str(exc)) from None
        if abs(scenario.steps * step - stop_time) > 1e-9 * stop_time:
            raise self.error(top, f"stop_time = {stop_time!r} is not a whole number of steps "
                                  f"of {step!r} s")
        plant = self.overrides(self.value(doc, tables["plant"], top), P.PLANT, "[plant]")
        P.validate(P.PLANT, plant, f"{self.source}: [plant]: ")
        generic, by_name = self.controller(self.value(doc, tables["controller"], top))
        faults = F.parse(doc["fault"], self.source, scenario) if "fault" in doc else ()
        return ScenarioSpec(scenario, self.source, plant, generic, by_name, faults)

    def setpoint(self, index: int, seg: Mapping[str, Any]) -> SetpointSegment:
        table = f"[[setpoint]] #{index + 1}"
        self.keys(seg, _SETPOINT_KEYS, table)
        until, theta_d, psi_d = (self.value(seg, k, table) for k in SETPOINT_KEYS)
        return SetpointSegment(until, math.radians(theta_d), math.radians(psi_d))

    def disturbance(self, doc: Mapping[str, Any]) -> SinusoidalDisturbance:
        table = "[disturbance]"
        self.keys(doc, _DISTURBANCE_KEYS, table)
        if ("omega" in doc) == ("omega_over_pi" in doc):
            raise self.error(table, "give exactly one of 'omega' (rad/s) and 'omega_over_pi'")
        v = {k.name: self.value(doc, k, table) for k in DISTURBANCE_KEYS}
        w = v["omega"] if "omega" in doc else v["omega_over_pi"] * math.pi
        return SinusoidalDisturbance(w, v["sin_amp"], v["cos_amp"])

    def overrides(self, doc: Mapping[str, Any], ptype: type, table: str) -> Dict[str, Any]:
        where = f"{self.source}: {table}: "
        return {key: P.check_value(ptype, key, value, where) for key, value in doc.items()}

    def controller(self, doc: Mapping[str, Any]) -> Tuple[Dict[str, Any], Dict[str, Dict[str, Any]]]:
        """Scalar keys (for any controller) and ``[controller.<name>]`` sub-tables."""
        generic: Dict[str, Any] = {}
        by_name: Dict[str, Dict[str, Any]] = {}
        for key, value in doc.items():
            if type(value) is dict:
                if key not in CONTROLLERS:
                    raise self.error("[controller]", f"unknown controller table [controller.{key}] "
                                                     f"(controllers: {', '.join(CONTROLLERS)})")
                ptype = controller_spec(key).params
                table = f"[controller.{key}]"
                by_name[key] = self.overrides(value, ptype, table)
                P.validate(ptype, by_name[key], f"{self.source}: {table}: ")
                continue
            candidates = [n for n in CONTROLLERS if key in P.field_types(controller_spec(n).params)]
            if not candidates:
                names = sorted({f for n in CONTROLLERS for f in P.field_types(controller_spec(n).params)})
                raise self.error("[controller]", f"unknown parameter {key!r} (not a parameter of any "
                                                 f"controller){P.suggest(key, names)}")
            checked = [P.check_value(controller_spec(n).params, key, value,
                                     f"{self.source}: [controller]: ") for n in candidates]
            generic[key] = checked[0]
        return generic, by_name


# ------------------------------------------------------------------------------------ template

def _toml(value: Any) -> str:
    """A TOML value: booleans, numbers (``repr``: read back exactly), strings, arrays."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return json.dumps(str(value))


def _line(assignment: str, comment: str, commented: bool = False) -> str:
    text = ("# " if commented else "") + assignment
    return f"{text:<32} # {comment}" if comment else text


def _key_lines(keys: Tuple[Key, ...], examples: Mapping[str, Any], commented: Tuple[str, ...] = ()) -> List[str]:
    """One line per declared key: its example (or default) value, unit, default and meaning."""
    out = []
    for k in keys:
        value = examples.get(k.name, k.default)
        default = "required" if k.default is REQUIRED else ("optional" if k.default is None
                                                              else f"default {_toml(k.default)}")
        unit = f"{k.unit}, " if k.unit else ""
        out.append(_line(f"{k.name} = {_toml(value)}", f"{unit}{default}: {k.description}",
                         commented=k.name in commented))
    return out


def _parameter_lines(fields_of: Any, skip: Tuple[str, ...] = ()) -> List[str]:
    """A commented line per documented parameter: its default, unit, admissible range, meaning."""
    from auvtf.signals import admissible, parameter_fields
    out = []
    for f in parameter_fields(fields_of):
        if f.name not in skip:
            unit = f"{f.metadata['unit']}, " if f.metadata["unit"] else ""
            out.append(_line(f"{f.name} = {_toml(f.default)}", f"{unit}{admissible(f)}: {f.metadata['description']}",
                             commented=True))
    return out


def _fault_lines() -> List[str]:
    """The ``[[fault]]`` table, commented: every key of every kind with unit, default, meaning."""
    out = ["", _line("[[fault]]", next(k.description for k in TABLE_KEYS if k.name == "fault")
                     + "; zero or more, the keys of its kind", commented=True)]
    for key, (unit, example, default, text) in F.KEY_DOCS.items():
        u = f"{unit}, " if unit else ""
        out.append(_line(f"{key} = {_toml(example)}", f"{u}{'' if default == 'required' else 'default '}"
                         f"{default}: {text}", commented=True))
    return out


def _plant_lines() -> List[str]:
    """The ``[plant]`` parameters in three groups: those of both models (``model`` among them),
    the attitude model's and the 6-DOF model's (setting one of the model not chosen is an error)."""
    others = {model: tuple(n for n in P.field_types(PlantParams) if P.plant_model_of(n) != model)
              for model in ("attitude", None)}
    return (["# -- both models:"] + _parameter_lines(PlantParams, skip=others[None])
            + ["# -- the attitude model only (model = \"attitude\", the default):"]
            + _parameter_lines(PlantParams, skip=others["attitude"])
            + ["# -- the 6-DOF model only (model = \"6dof\"; docs/plant6dof.md; its mass matrix "
               "must be positive definite):"]
            + _parameter_lines(SixDofParams))


def template() -> str:
    """A commented scenario file with every key, its default and unit (module docstring): the
    required keys hold Scenario 1's values, the optional ones their defaults, the parameter
    tables every parameter (commented out, at its default) with its admissible range."""
    from auvtf.controller import SharedControllerParams
    from auvtf.scenario import paper_scenario
    sc = paper_scenario(1)
    seg, dist = sc.setpoints[0], sc.disturbance
    lines = ["# A scenario file (python -m runner run FILE.toml), written by python -m runner info",
             "# --scenario-template: every key with its unit, its default (or 'required') and what it",
             "# means; the values are Scenario 1's. Angles in degrees as the key names say, everything",
             "# else SI. Commented lines show a default or an optional key; uncomment to set it.", ""]
    lines += _key_lines(TOP_KEYS, {"name": "my_scenario", "description": sc.description, "stop_time": sc.stop_time,
                                   "step": sc.step, "torque_limit": sc.torque_limit})
    tables = {k.name: k for k in TABLE_KEYS}
    lines += ["", _line("[[setpoint]]", tables["setpoint"].description)]
    lines += _key_lines(SETPOINT_KEYS, {"until": seg.until, "theta_d_deg": math.degrees(seg.theta_d),
                                        "psi_d_deg": math.degrees(seg.psi_d)})
    lines += ["", _line("[disturbance]", tables["disturbance"].description)]
    lines += _key_lines(DISTURBANCE_KEYS, {"omega": dist.omega, "omega_over_pi": dist.omega / math.pi,
                                           "sin_amp": list(dist.sin_amp), "cos_amp": list(dist.cos_amp)},
                        commented=("omega",))
    lines += ["", _line("[plant]", tables["plant"].description + " (range: what each admits)")]
    lines += _plant_lines()
    lines += ["", _line("[controller]", tables["controller"].description + "; the parameters all three have, "
                        "at their shared default (a controller's own default is in its table)")]
    lines += _parameter_lines(SharedControllerParams)
    shared = {f.name: f.default for f in dataclasses.fields(SharedControllerParams)}
    for name, spec in CONTROLLERS.items():
        same = tuple(f.name for f in dataclasses.fields(spec.params) if shared.get(f.name, f) == f.default)
        lines += ["", _line(f"[controller.{name}]", f"{spec.summary}; its own parameters and defaults")]
        lines += _parameter_lines(spec.params, skip=same)
    return "\n".join(lines + _fault_lines()) + "\n"
