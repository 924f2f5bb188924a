"""A campaign's runs: each one's parameters, seed, scenario document and content key.

Runs are numbered grid point by grid point, draw by draw, controller by controller. Draw i has
its own seed ``run_seed(campaign seed, i)`` and the same values for every grid point and
controller (paired comparisons); its parameters are drawn from ``numpy.random.default_rng(seed)``
in sorted name order (``runner.campaign.draws``).

A run's scenario is the base scenario's TOML document with the parameters applied
(``apply``), written as TOML (``runner.campaign.toml_text``) and parsed back by the scenario
parser: the co-simulation runs exactly what that text says, and the text is what a replay runs.
The run's key is the SHA-256 of the FMUs' digests, the controller, the algorithm and the
document (its name and description aside): the same run has the same key in every campaign.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
from dataclasses import dataclass, field
from typing import Any, Dict, List, Mapping, Optional, Tuple

import numpy as np

from auvtf import so3

from ..common.errors import UsageError
from ..cosim import params as P
from ..cosim import scenarios
from ..cosim.scenarios import ScenarioSpec
from .spec import Campaign
from .toml_text import toml_text

#: Version of the key's content (changing what a key covers changes every key).
KEY_VERSION = 1
_EULER_KEYS = ("phi0_deg", "theta0_deg", "psi0_deg")


@dataclass(frozen=True)
class PlannedRun:
    """One run of a campaign."""

    index: int
    grid: int
    draw: int
    controller: str
    seed: int
    params: Dict[str, Any]                # parameter -> value (initial.attitude as initial.attitude_deg)
    doc: Dict[str, Any]                   # the run's scenario document
    key: str
    spec: Optional[ScenarioSpec] = None   # the parsed scenario (None if the values make none)
    error: str = ""                       # why not
    initial_deg: Tuple[float, float, float] = field(default=(0.0, 0.0, 0.0))

    @property
    def text(self) -> str:
        """The run's scenario file (what ``python -m runner run`` replays)."""
        return toml_text(self.doc, (f"run {self.index} of campaign {self.doc.get('description', '')}",))


def run_seed(seed: int, draw: int) -> int:
    """Draw ``draw``'s own seed (uint32) from the campaign's seed."""
    return int(np.random.SeedSequence([seed, draw]).generate_state(1, dtype=np.uint32)[0])


def draw_values(campaign: Campaign, seed: int) -> Dict[str, Any]:
    """The drawn parameters of one draw (``initial.attitude``: a rotation vector, rad)."""
    rng = np.random.default_rng(seed)
    return {name: dist.sample(rng) for name, dist in campaign.draws}


def _disturbance(doc: Dict[str, Any], values: Mapping[str, Any]) -> None:
    d = doc["disturbance"]
    if "disturbance.frequency_scale" in values:
        key = "omega" if "omega" in d else "omega_over_pi"
        d[key] = float(d[key]) * values["disturbance.frequency_scale"]
    a = [float(x) for x in d["sin_amp"]]
    b = [float(x) for x in d["cos_amp"]]
    if "disturbance.phase_deg" in values:
        # a sin(wt + p) + b cos(wt + p) = (a cos p - b sin p) sin wt + (a sin p + b cos p) cos wt
        p = math.radians(values["disturbance.phase_deg"])
        a, b = ([x * math.cos(p) - y * math.sin(p) for x, y in zip(a, b)],
                [x * math.sin(p) + y * math.cos(p) for x, y in zip(a, b)])
    s = values.get("disturbance.scale", 1.0)
    d["sin_amp"], d["cos_amp"] = [x * s for x in a], [y * s for y in b]


def _initial(doc: Dict[str, Any], values: Mapping[str, Any]) -> None:
    for name, value in values.items():
        group, _, key = name.partition(".")
        if group == "initial" and key != "attitude":
            doc[key] = value
    if "initial.attitude" in values:
        base = so3.from_euler_zyx(*(math.radians(float(doc.get(k, 0.0))) for k in _EULER_KEYS))
        r = so3.matmul(base, so3.exp(values["initial.attitude"]))      # body-frame perturbation
        for k, angle in zip(_EULER_KEYS, so3.euler_zyx(r)):
            doc[k] = math.degrees(angle)


def _plant(doc: Dict[str, Any], values: Mapping[str, Any]) -> None:
    plant = doc.setdefault("plant", {})
    defaults = P.PLANT()
    for name, factor in values.items():
        if name.startswith("plant."):
            key = name.split(".", 1)[1]
            plant[key] = float(plant.get(key, getattr(defaults, key))) * factor


def apply(campaign: Campaign, controller: str, values: Mapping[str, Any], seed: int) -> Dict[str, Any]:
    """The base scenario's document with ``values`` applied (module docstring)."""
    doc = copy.deepcopy(campaign.base_doc)
    if campaign.stop_time is not None:
        doc["stop_time"] = campaign.stop_time
    _disturbance(doc, values)
    _initial(doc, values)
    for segment in doc["setpoint"]:
        for key in ("theta_d_deg", "psi_d_deg"):
            if f"setpoint.{key}" in values:
                segment[key] = values[f"setpoint.{key}"]
    if any(n.startswith("plant.") for n in values):
        _plant(doc, values)
    gains = {n.split(".", 1)[1]: v for n, v in values.items() if n.startswith("controller.")}
    if gains:
        doc.setdefault("controller", {}).setdefault(controller, {}).update(gains)
    faults = [dict(f) for f in campaign.faults]
    for name, value in values.items():
        if name.startswith("fault."):
            _, index, key = name.split(".")
            faults[int(index) - 1][key] = value
    if any(n.startswith("noise.") for n in values):
        faults.append({"kind": "sensor_noise", "start": 0.0,
                       "attitude_std_deg": float(values.get("noise.attitude_std_deg", 0.0)),
                       "omega_std_deg_s": float(values.get("noise.omega_std_deg_s", 0.0)), "seed": seed})
    if faults:
        doc["fault"] = list(doc.get("fault", [])) + faults
    return doc


def run_key(fmus: Mapping[str, str], controller: str, algorithm: str, doc: Mapping[str, Any]) -> str:
    """SHA-256 (hex) of what determines a run (module docstring)."""
    content = {k: v for k, v in doc.items() if k not in ("name", "description")}
    text = json.dumps({"version": KEY_VERSION, "fmus": dict(sorted(fmus.items())), "controller": controller,
                       "algorithm": algorithm, "scenario": content}, sort_keys=True, allow_nan=True)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _recorded(values: Mapping[str, Any]) -> Dict[str, Any]:
    """The values as the table records them (the cone's rotation vector as its angle in deg)."""
    out = {}
    for name, value in values.items():
        if name == "initial.attitude":
            out["initial.attitude_deg"] = math.degrees(math.sqrt(sum(x * x for x in value)))
        else:
            out[name] = value
    return out


def plan(campaign: Campaign, fmus: Mapping[str, Mapping[str, str]]) -> List[PlannedRun]:
    """Every run of the campaign, in table order; ``fmus[controller]`` = {model: sha256} of the
    plant's and that controller's FMU. Runs with the same key are planned once."""
    grid_names = [n for n, _ in campaign.grid]
    points = list(itertools.product(*(values for _, values in campaign.grid)))
    runs: List[PlannedRun] = []
    seen = set()
    for g, point in enumerate(points):
        for i in range(campaign.runs):
            seed = run_seed(campaign.seed, i)
            values = {**dict(zip(grid_names, point)), **draw_values(campaign, seed)}
            for controller in campaign.controllers:
                run = _planned(campaign, fmus[controller], len(runs), g, i, controller, seed, values)
                if run.key not in seen:
                    seen.add(run.key)
                    runs.append(run)
    return runs


def _planned(campaign: Campaign, fmus: Mapping[str, str], index: int, grid: int, draw: int, controller: str,
             seed: int, values: Mapping[str, Any]) -> PlannedRun:
    doc = apply(campaign, controller, values, seed)
    key = run_key(fmus, controller, campaign.algorithm, doc)
    doc = {"name": f"{campaign.name}-{key[:12]}",
           "description": f"{campaign.name} run {index} ({controller}, grid {grid}, draw {draw}, seed {seed})",
           **{k: v for k, v in doc.items() if k not in ("name", "description")}}
    initial = tuple(float(doc.get(k, 0.0)) for k in _EULER_KEYS)
    try:
        spec = scenarios.loads(toml_text(doc), f"{campaign.name} run {index}")
        spec.controller_overrides(controller)
        error = ""
    except UsageError as exc:
        spec, error = None, f"invalid parameters: {exc}"
    return PlannedRun(index, grid, draw, controller, seed, _recorded(values), doc, key, spec, error,
                      initial)  # type: ignore[arg-type]


def check_base(campaign: Campaign) -> None:
    """The base scenario with the campaign's own settings (stop_time, [[fault]] tables as written)
    must be a valid scenario for every controller (UsageError naming the campaign file)."""
    for controller in campaign.controllers:
        doc = apply(campaign, controller, {}, 0)
        try:
            scenarios.loads(toml_text(doc), "the base scenario").controller_overrides(controller)
        except UsageError as exc:
            raise UsageError(f"{campaign.source}: with its stop_time and [[fault]] tables, {exc}") from None
