"""Scenario files: TOML in, ``auvtf.scenario.Scenario`` (plus parameter overrides) out.

A SCENARIO argument is either the name of a bundled scenario (``runner/cosim/scenarios/<name>.toml``:
``scenario1``, ``scenario2``, the paper's Sec. 4 experiments) or the path of a ``.toml`` file.

Schema (angles in degrees, as the key names say; everything else SI)::

    name = "scenario1"            # required; results go to <out>/<name>/ (letters, digits, _ . -)
    description = "..."           # optional, default ""
    stop_time = 800.0             # required, s
    step = 0.1                    # required, s: communication step h (time grid t_k = k h)
    torque_limit = 15.0           # required, N.m: saturation of tau_y and tau_z
    phi0_deg = 0.0                # optional initial attitude (Z-Y-X Euler angles), deg, default 0
    theta0_deg = 0.0
    psi0_deg = 0.0
    omega_x0_deg_s = 0.0          # optional initial body rates, deg/s, default 0
    omega_y0_deg_s = 0.0
    omega_z0_deg_s = 0.0

    [[setpoint]]                  # required, one or more, 'until' increasing
    until = 800.0                 # s: hold this setpoint up to and including t = until
    theta_d_deg = 90.0            # deg
    psi_d_deg = 0.0               # deg

    [disturbance]                 # required: tau_d(t) = sin_amp sin(w t) + cos_amp cos(w t)
    omega_over_pi = 0.02          # w / pi (exactly one of omega_over_pi and omega, rad/s)
    sin_amp = [-0.1, 0.2, -0.2]   # N.m, (roll, pitch, yaw)
    cos_amp = [0.2, -0.3, 0.1]    # N.m

    [plant]                       # optional: PlantParams overrides, e.g. u0 = 1.2
    [controller]                  # optional: overrides for whichever controller runs, e.g. eps = 0.05
    [controller.proposed]         # optional: overrides for one controller only (wins over [controller])

    [[fault]]                     # optional, zero or more: faults injected by the runner between
    kind = "sensor_dropout"       # the FMUs (kinds, keys and semantics: runner/cosim/faults.py)
    start = 300.0                 # s
    duration = 20.0               # s, optional (default: to the end)

Unknown keys, wrong types and unknown parameter names are errors (``UsageError``, one line
naming the file, the table and the key); numbers may be written as integers. After the setpoint
schedule the last setpoint holds (``Scenario.setpoint``). Command-line ``--set`` overrides win
over the file's tables.
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Mapping, Tuple

from auvtf.plant import PlantParams
from auvtf.registry import CONTROLLERS, controller_spec
from auvtf.scenario import Scenario, SetpointSegment, SinusoidalDisturbance

from ..common.errors import UsageError
from . import faults as F
from . import params as P

BUNDLED_DIR = Path(__file__).resolve().parent / "scenarios"

_NAME_RE = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]*$")
_TOP_KEYS = ("name", "description", "stop_time", "step", "torque_limit", "phi0_deg", "theta0_deg",
             "psi0_deg", "omega_x0_deg_s", "omega_y0_deg_s", "omega_z0_deg_s", "setpoint",
             "disturbance", "plant", "controller", "fault")
_SETPOINT_KEYS = ("until", "theta_d_deg", "psi_d_deg")
_DISTURBANCE_KEYS = ("omega", "omega_over_pi", "sin_amp", "cos_amp")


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
        name = self.get(doc, "name", "string", top)
        if not _NAME_RE.match(name):
            raise self.error(top, f"key 'name': {name!r} is not usable as a directory name "
                                  "(letters, digits, '_', '.', '-')")
        description = self.get(doc, "description", "string", top, "", required=False)
        stop_time = self.get(doc, "stop_time", "number", top)
        step = self.get(doc, "step", "number", top)
        torque_limit = self.get(doc, "torque_limit", "number", top)
        euler = tuple(math.radians(self.get(doc, k, "number", top, 0.0, required=False))
                      for k in ("phi0_deg", "theta0_deg", "psi0_deg"))
        omega = tuple(math.radians(self.get(doc, k, "number", top, 0.0, required=False))
                      for k in ("omega_x0_deg_s", "omega_y0_deg_s", "omega_z0_deg_s"))
        setpoints = tuple(self.setpoint(i, seg) for i, seg in
                          enumerate(self.get(doc, "setpoint", "array of tables", top)))
        disturbance = self.disturbance(self.get(doc, "disturbance", "table", top))
        try:
            scenario = Scenario(name, stop_time, setpoints, step=step, torque_limit=torque_limit,
                                disturbance=disturbance, initial_euler=euler,  # type: ignore[arg-type]
                                initial_omega=omega, description=description)  # type: ignore[arg-type]
        except ValueError as exc:
            raise self.error(top, str(exc)) from None
        if abs(scenario.steps * step - stop_time) > 1e-9 * stop_time:
            raise self.error(top, f"stop_time = {stop_time!r} is not a whole number of steps "
                                  f"of {step!r} s")
        plant = self.overrides(self.get(doc, "plant", "table", top, {}, required=False),
                               PlantParams, "[plant]")
        P.validate(PlantParams, plant, f"{self.source}: [plant]: ")
        generic, by_name = self.controller(self.get(doc, "controller", "table", top, {}, required=False))
        faults = F.parse(doc["fault"], self.source, scenario) if "fault" in doc else ()
        return ScenarioSpec(scenario, self.source, plant, generic, by_name, faults)

    def setpoint(self, index: int, seg: Mapping[str, Any]) -> SetpointSegment:
        table = f"[[setpoint]] #{index + 1}"
        self.keys(seg, _SETPOINT_KEYS, table)
        return SetpointSegment(self.get(seg, "until", "number", table),
                               math.radians(self.get(seg, "theta_d_deg", "number", table)),
                               math.radians(self.get(seg, "psi_d_deg", "number", table)))

    def disturbance(self, doc: Mapping[str, Any]) -> SinusoidalDisturbance:
        table = "[disturbance]"
        self.keys(doc, _DISTURBANCE_KEYS, table)
        if ("omega" in doc) == ("omega_over_pi" in doc):
            raise self.error(table, "give exactly one of 'omega' (rad/s) and 'omega_over_pi'")
        if "omega" in doc:
            w = self.get(doc, "omega", "number", table)
        else:
            w = self.get(doc, "omega_over_pi", "number", table) * math.pi
        return SinusoidalDisturbance(w, self.get(doc, "sin_amp", "vec3", table),
                                     self.get(doc, "cos_amp", "vec3", table))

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
