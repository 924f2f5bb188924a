"""Campaign files (TOML): many co-simulations of one base scenario, checked key by key.

A FILE argument is a bundled campaign name (``runner/campaign/campaigns/<name>.toml``:
``robustness``, ``monte_carlo``) or the path of a ``.toml`` file. Schema (docs/campaigns.md)::

    name = "robustness"               # required; letters, digits, _ . -
    description = "..."               # optional
    scenario = "scenario1"            # required: bundled scenario or path (relative to this file)
    controllers = ["proposed"]        # required: one or more of the registered controllers
    runs = 20                         # random draws per grid point (default 1; > 1 needs [draw])
    seed = 1                          # required with [draw]: the campaign's seed (integer >= 0)
    stop_time = 200.0                 # optional: shorten the base scenario (s)
    algorithm = "gauss-seidel"        # optional: the master algorithm, as for `run --algorithm`

    [draw.disturbance]                # random draws: PARAMETER = { distribution = ..., ... }
    scale = { distribution = "uniform", low = 0.5, high = 2.0 }
    [grid.controller]                 # a grid: PARAMETER = [values]; every combination is run
    k1 = [0.5, 0.7]
    [pass]                            # required: METRIC = upper bound, or "acceptance"
    ss_error_max = "acceptance"       # (2 abs(eps) + 0.15 rad with the controller's eps)
    [[fault]]                         # optional: faults added to every run (scenario schema)

Parameters (``GROUP.NAME``; ``runner.campaign.plan`` applies them to the scenario):

- ``disturbance.scale`` (factor on both amplitude vectors), ``disturbance.phase_deg`` (phase
  shift of the sinusoids), ``disturbance.frequency_scale`` (factor on the frequency);
- ``initial.attitude`` (draw only, ``cone``: a random rotation of the base attitude, recorded as
  its angle ``initial.attitude_deg``), ``initial.phi0_deg`` ... ``initial.omega_z0_deg_s``
  (absolute values of the scenario keys of the same name);
- ``setpoint.theta_d_deg``, ``setpoint.psi_d_deg`` (absolute, in every ``[[setpoint]]``);
- ``plant.NAME`` (a **factor** on the base value of a numeric plant parameter of the base
  scenario's plant model, ``runner.cosim.params.check_plant``; ``plant.*`` in a draw: every
  coefficient of ``PLANT_COEFFICIENTS``, or of ``PLANT_COEFFICIENTS_6DOF`` on the 6-DOF plant,
  drawn independently from it);
- ``controller.NAME`` (an absolute value; a parameter of every controller of the campaign);
- ``noise.attitude_std_deg``, ``noise.omega_std_deg_s`` (a sensor-noise fault over the whole
  run, seeded with the run's seed);
- ``fault.N.KEY`` (a number of the campaign's N-th ``[[fault]]``, 1-based: start, duration,
  value, rate, limit).

Mistakes (unknown keys, wrong types, unknown parameters or distributions, runs < 1) are
``UsageError``: one line naming the file, the table and the key.
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Tuple

from auvtf.closed_loop import ALGORITHMS
from auvtf.plant import PlantParams
from auvtf.plant6dof import SixDofParams
from auvtf.registry import CONTROLLERS, controller_spec

from ..common.errors import UsageError
from ..cosim import params as P
from ..cosim import scenarios
from ..study.metrics import RunMetrics, metric_units
from . import draws as D

BUNDLED_DIR = Path(__file__).resolve().parent / "campaigns"

_NAME_RE = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]*$")
_TOP_KEYS = ("name", "description", "scenario", "controllers", "runs", "seed", "stop_time", "algorithm",
             "draw", "grid", "pass", "fault")
GROUPS = ("disturbance", "initial", "setpoint", "plant", "controller", "noise", "fault")
FIXED_NAMES: Dict[str, Tuple[str, ...]] = {
    "disturbance": ("scale", "phase_deg", "frequency_scale"),
    "initial": ("attitude", "phi0_deg", "theta0_deg", "psi0_deg", "omega_x0_deg_s", "omega_y0_deg_s",
                "omega_z0_deg_s"),
    "setpoint": ("theta_d_deg", "psi_d_deg"),
    "noise": ("attitude_std_deg", "omega_std_deg_s"),
}
#: The plant's physical coefficients (``plant.*``): inertias, restoring moment, damping, coupling.
PLANT_COEFFICIENTS = ("Jx", "Jy", "Jz", "zgW", "K_pp", "M_qq", "N_rr", "M_uq", "N_ur", "rigid_coriolis", "M_rp")
#: ``plant.*`` on the 6-DOF plant (base scenario with model = "6dof"): the shared rate drags and
#: SixDofParams' vehicle coefficients (not buoyancy_excess, 0 by default, nor the numerical
#: sub-step and the speed loop's gain).
PLANT_COEFFICIENTS_6DOF = ("K_pp", "M_qq", "N_rr", "M_uq", "N_ur") + tuple(
    n for n in P.field_types(SixDofParams) if n not in ("buoyancy_excess", "max_internal_step_6dof", "speed_gain"))
#: Numeric keys of a campaign [[fault]] that ``fault.N.KEY`` may set.
FAULT_NUMBERS = ("start", "duration", "value", "rate", "limit")
#: Metrics a bound of "acceptance" (2 abs(eps) + 0.15 rad) may be given for.
ERROR_METRICS = ("ss_error_max", "ss_error_mean", "final_error", "ss_pointing_max", "ss_pointing_mean")


@dataclass(frozen=True)
class Campaign:
    """A checked campaign file."""

    name: str
    description: str
    source: str                                   # the file, as named in messages
    text: str                                     # the file's text (recorded with the results)
    scenario: str                                 # the base scenario (bundled name or file)
    base_doc: Dict[str, Any]                      # its TOML document
    controllers: Tuple[str, ...]
    runs: int
    seed: int
    stop_time: Optional[float]
    algorithm: str
    draws: Tuple[Tuple[str, D.Distribution], ...]  # sorted by parameter name, plant.* expanded
    grid: Tuple[Tuple[str, Tuple[Any, ...]], ...]  # in file order
    criteria: Tuple[Tuple[str, Any], ...]          # (metric, bound or "acceptance")
    faults: Tuple[Dict[str, Any], ...]             # the campaign's own [[fault]] tables

    @property
    def parameters(self) -> List[str]:
        """The varied parameters (grid first, then draws), as the table's columns name them."""
        names = [n for n, _ in self.grid] + [n for n, _ in self.draws]
        return [f"{n}_deg" if n == "initial.attitude" else n for n in names]


def bundled_names() -> List[str]:
    """Names of the bundled campaigns, sorted."""
    return sorted(p.stem for p in BUNDLED_DIR.glob("*.toml"))


def resolve(argument: str) -> Path:
    """The TOML file a FILE argument designates (bundled name or path)."""
    if argument in bundled_names():
        return BUNDLED_DIR / f"{argument}.toml"
    path = Path(argument)
    if path.is_file():
        return path
    if path.suffix == ".toml" or path.parent != Path("."):
        raise UsageError(f"campaign file not found: {argument}")
    raise UsageError(f"unknown campaign {argument!r}: bundled campaigns are {', '.join(bundled_names())} "
                     "(or give the path of a .toml file)")


def load(argument: str) -> Campaign:
    """Load and check a bundled campaign by name or a campaign file by path."""
    path = resolve(argument)
    source = path.name if path.parent == BUNDLED_DIR else str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise UsageError(f"{source}: cannot read: {exc}") from None
    return loads(text, source, path.parent)


def loads(text: str, source: str = "<string>", directory: Path = Path(".")) -> Campaign:
    """Parse campaign TOML text; a relative ``scenario`` path is taken from ``directory``."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise UsageError(f"{source}: invalid TOML: {exc}") from None
    return _Parser(source, directory).parse(doc, text)


class _Parser:
    """Checks one campaign document; each error names the file, the table and the key."""

    def __init__(self, source: str, directory: Path) -> None:
        self.source = source
        self.directory = directory
        self.plant_model = PlantParams().model        # the base scenario's (base_scenario)

    def error(self, table: str, message: str) -> UsageError:
        return UsageError(f"{self.source}: {table}: {message}")

    def keys(self, doc: Mapping[str, Any], allowed: Tuple[str, ...], table: str) -> None:
        for key in doc:
            if key not in allowed:
                raise self.error(table, f"unknown key {key!r}{P.suggest(key, allowed)} "
                                        f"(allowed: {', '.join(allowed)})")

    def integer(self, doc: Mapping[str, Any], key: str, default: Optional[int], low: int) -> int:
        if key not in doc:
            if default is None:
                raise self.error("[top level]", f"missing required key {key!r}")
            return default
        value = doc[key]
        if type(value) is not int or value < low:
            raise self.error("[top level]", f"key {key!r}: must be an integer >= {low}, got {value!r}")
        return value

    def string(self, doc: Mapping[str, Any], key: str, default: Optional[str] = None) -> str:
        if key not in doc:
            if default is None:
                raise self.error("[top level]", f"missing required key {key!r}")
            return default
        if type(doc[key]) is not str:
            raise self.error("[top level]", f"key {key!r}: expected a string, got {P.value_label(doc[key])}")
        return doc[key]

    def table(self, doc: Mapping[str, Any], key: str, table: str) -> Dict[str, Any]:
        value = doc.get(key, {})
        if type(value) is not dict:
            raise self.error(table, f"key {key!r}: expected a table, got {P.value_label(value)}")
        return value

    def parse(self, doc: Mapping[str, Any], text: str) -> Campaign:
        top = "[top level]"
        self.keys(doc, _TOP_KEYS, top)
        name = self.string(doc, "name")
        if not _NAME_RE.match(name):
            raise self.error(top, f"key 'name': {name!r} is not usable as a directory name")
        controllers = self.controllers(doc.get("controllers"))
        scenario_arg = self.string(doc, "scenario")
        scenario_path, base_doc = self.base_scenario(scenario_arg)
        scenario = scenario_arg if scenario_arg in scenarios.bundled_names() else str(scenario_path)
        stop_time = self.stop_time(doc)
        algorithm = self.string(doc, "algorithm", "gauss-seidel")
        if algorithm not in ALGORITHMS:
            raise self.error(top, f"key 'algorithm': {algorithm!r} is not one of {', '.join(ALGORITHMS)}")
        faults = self.faults(doc.get("fault", []))
        draw_table = self.table(doc, "draw", top)
        grid = self.grid(self.table(doc, "grid", top), controllers, faults)
        draws = self.draws(draw_table, controllers, faults, {n for n, _ in grid})
        runs = self.integer(doc, "runs", 1, 1)
        if runs > 1 and not draws:
            raise self.error(top, f"key 'runs': {runs} runs without a [draw] table would repeat the "
                                  "same run: add draws or leave runs out")
        seed = self.integer(doc, "seed", None if draws else 0, 0)
        criteria = self.criteria(doc.get("pass"))
        return Campaign(name, self.string(doc, "description", ""), self.source, text, scenario,
                        base_doc, controllers, runs, seed, stop_time, algorithm, draws, grid, criteria, faults)

    def controllers(self, value: Any) -> Tuple[str, ...]:
        if value is None:
            raise self.error("[top level]", "missing required key 'controllers'")
        if type(value) is not list or not value or any(type(c) is not str for c in value):
            raise self.error("[top level]", f"key 'controllers': expected an array of controller names, "
                                            f"got {P.value_label(value)}")
        for c in value:
            if c not in CONTROLLERS:
                raise self.error("[top level]", f"key 'controllers': unknown controller {c!r}"
                                                f"{P.suggest(c, CONTROLLERS)} (controllers: {', '.join(CONTROLLERS)})")
        if len(set(value)) != len(value):
            raise self.error("[top level]", f"key 'controllers': a controller is listed twice: {value!r}")
        return tuple(value)

    def base_scenario(self, argument: str) -> Tuple[Path, Dict[str, Any]]:
        """The base scenario's file and document (checked by the scenario parser)."""
        if argument in scenarios.bundled_names():
            path = scenarios.BUNDLED_DIR / f"{argument}.toml"
        else:
            path = Path(argument) if Path(argument).is_absolute() else self.directory / argument
            if not path.is_file():
                raise self.error("[top level]", f"key 'scenario': no bundled scenario or file {argument!r} "
                                                f"(bundled: {', '.join(scenarios.bundled_names())})")
        self.plant_model = scenarios.load(str(path)).plant.get("model", PlantParams().model)  # errors name the file
        return path, tomllib.loads(path.read_text(encoding="utf-8"))

    def stop_time(self, doc: Mapping[str, Any]) -> Optional[float]:
        if "stop_time" not in doc:
            return None
        value = doc["stop_time"]
        if type(value) not in (int, float) or not (math.isfinite(value) and value > 0):
            raise self.error("[top level]", f"key 'stop_time': must be a number > 0, got {value!r}")
        return float(value)

    def faults(self, value: Any) -> Tuple[Dict[str, Any], ...]:
        if type(value) is not list or any(type(f) is not dict for f in value):
            raise self.error("[top level]", f"key 'fault': expected [[fault]] tables, got {P.value_label(value)}")
        return tuple(dict(f) for f in value)

    def parameter(self, name: str, where: str, controllers: Tuple[str, ...],
                  faults: Tuple[Dict[str, Any], ...]) -> None:
        """Check that ``name`` (GROUP.NAME) is a campaign parameter."""
        group, _, rest = name.partition(".")
        if group not in GROUPS or not rest:
            raise self.error(where, f"unknown parameter group {group!r}{P.suggest(group, GROUPS)} "
                                    f"(groups: {', '.join(GROUPS)})")
        if group in FIXED_NAMES:
            if rest not in FIXED_NAMES[group]:
                raise self.error(where, f"unknown parameter {name!r}{P.suggest(rest, FIXED_NAMES[group])} "
                                        f"({group}: {', '.join(FIXED_NAMES[group])})")
        elif group == "plant":
            numeric = [f for f, t in P.field_types(P.PLANT).items() if t is float]
            if rest != "*" and rest not in numeric:
                raise self.error(where, f"unknown parameter {name!r}: not a numeric plant parameter"
                                        f"{P.suggest(rest, numeric)}")
            owner = P.plant_model_of(rest) if rest != "*" else None
            if owner not in (None, self.plant_model):
                raise self.error(where, f"parameter {name!r} belongs to the {owner} plant model, but the base "
                                        f"scenario's model = {self.plant_model!r}")
        elif group == "controller":
            for c in controllers:
                if rest not in P.field_types(controller_spec(c).params):
                    raise self.error(where, f"unknown parameter {name!r}: {rest!r} is not a parameter of "
                                            f"the {c} controller{P.suggest(rest, P.field_types(controller_spec(c).params))}")
        else:
            self.fault_parameter(name, rest, where, faults)

    def fault_parameter(self, name: str, rest: str, where: str, faults: Tuple[Dict[str, Any], ...]) -> None:
        index, _, key = rest.partition(".")
        if not index.isdigit() or not 1 <= int(index) <= len(faults):
            raise self.error(where, f"parameter {name!r}: fault.N.KEY needs N = 1..{len(faults)} "
                                    f"(the campaign's [[fault]] tables)")
        if key not in FAULT_NUMBERS:
            raise self.error(where, f"parameter {name!r}: {key!r} is not a numeric fault key"
                                    f"{P.suggest(key, FAULT_NUMBERS)} ({', '.join(FAULT_NUMBERS)})")

    def value(self, name: str, value: Any, where: str, controllers: Tuple[str, ...]) -> Any:
        """A grid value or choice of ``name`` (a number; for a controller parameter its type)."""
        if name.startswith("controller."):
            checked = [P.check_value(controller_spec(c).params, name.split(".", 1)[1], value, f"{where}: ")
                       for c in controllers]
            return checked[0]
        if type(value) not in (int, float) or not math.isfinite(value):
            raise self.error(where, f"parameter {name!r}: expected a finite number, got {P.value_label(value)}")
        return float(value)

    def grid(self, table: Mapping[str, Any], controllers: Tuple[str, ...],
             faults: Tuple[Dict[str, Any], ...]) -> Tuple[Tuple[str, Tuple[Any, ...]], ...]:
        out = []
        for name, values in _flatten(table, "grid", self):
            where = f"[grid.{name.rpartition('.')[0]}]"
            self.parameter(name, where, controllers, faults)
            if name == "initial.attitude" or name == "plant.*":
                raise self.error(where, f"parameter {name!r} can only be drawn ([draw])")
            if type(values) is not list or not values:
                raise self.error(where, f"parameter {name!r}: expected a non-empty array of values, "
                                        f"got {P.value_label(values)}")
            out.append((name, tuple(self.value(name, v, where, controllers) for v in values)))
        return tuple(out)

    def draws(self, table: Mapping[str, Any], controllers: Tuple[str, ...], faults: Tuple[Dict[str, Any], ...],
              gridded: set) -> Tuple[Tuple[str, D.Distribution], ...]:
        found: Dict[str, D.Distribution] = {}
        for name, entry in _flatten(table, "draw", self):
            where = f"[draw.{name.rpartition('.')[0]}]"
            self.parameter(name, where, controllers, faults)
            if name in gridded:
                raise self.error(where, f"parameter {name!r} is in [grid] too: give it one place")
            dist = D.parse(entry, f"{self.source}: {where}: {name.rpartition('.')[2]!r}")
            if (dist.kind == "cone") != (name == "initial.attitude"):
                raise self.error(where, f"parameter {name!r}: " + (
                    "initial.attitude needs a cone distribution" if name == "initial.attitude"
                    else "a cone distribution is only for initial.attitude"))
            if dist.kind == "choice":
                vals = tuple(self.value(name, v, where, controllers) for v in dist.arg("values"))
                dist = D.Distribution("choice", (("values", vals),) + dist.args[1:])
            found[name] = dist
        if "plant.*" in found:
            star = found.pop("plant.*")
            for coefficient in PLANT_COEFFICIENTS_6DOF if self.plant_model == "6dof" else PLANT_COEFFICIENTS:
                found.setdefault(f"plant.{coefficient}", star)
        return tuple(sorted(found.items()))

    def criteria(self, value: Any) -> Tuple[Tuple[str, Any], ...]:
        where = "[pass]"
        if type(value) is not dict or not value:
            raise self.error("[top level]", "missing the [pass] table: give at least one bound, e.g. "
                                            "ss_error_max = \"acceptance\"")
        names = tuple(metric_units())
        out = []
        for metric, bound in value.items():
            if metric not in names:
                raise self.error(where, f"unknown metric {metric!r}{P.suggest(metric, names)} "
                                        f"(metrics of {RunMetrics.__name__}: {', '.join(names)})")
            if bound == "acceptance" and metric in ERROR_METRICS:
                out.append((metric, bound))
                continue
            if type(bound) not in (int, float) or not math.isfinite(bound):
                hint = " or \"acceptance\"" if metric in ERROR_METRICS else ""
                raise self.error(where, f"key {metric!r}: expected an upper bound (a number{hint}), got {bound!r}")
            out.append((metric, float(bound)))
        return tuple(out)


def _flatten(table: Mapping[str, Any], root: str, parser: _Parser) -> List[Tuple[str, Any]]:
    """``{group: {name: value}}`` (``fault``: ``{N: {key: value}}``) as [(GROUP.NAME, value)]."""
    out: List[Tuple[str, Any]] = []
    for group, names in table.items():
        if type(names) is not dict:
            raise parser.error(f"[{root}]", f"key {group!r}: parameters go in [{root}.GROUP] tables "
                                            f"(groups: {', '.join(GROUPS)})")
        for name, value in names.items():
            if group == "fault" and type(value) is dict:
                out += [(f"fault.{name}.{key}", v) for key, v in value.items()]
            else:
                out.append((f"{group}.{name}", value))
    return out
