"""``python -m runner info --scenario-template`` and the parameter ranges ``info`` shows.

- The template (``runner.cosim.scenarios.template``, generated from the declared keys, the core's
  parameter declarations and the fault keys) loads as a valid scenario: Scenario 1 under a name
  of its own; with every commented parameter line uncommented it still loads (the defaults are
  valid values).
- It mentions every key the loader accepts: top level, ``[[setpoint]]``, ``[disturbance]``, every
  plant and controller parameter, every ``[[fault]]`` key and kind; the fault key table covers
  exactly the keys the fault parser accepts.
- ``info`` prints the template alone with ``--scenario-template``, and otherwise shows each
  parameter's start value and range as the FMUs declare them.
"""
from __future__ import annotations

import dataclasses
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from auvtf.plant import PlantParams
from auvtf.plant6dof import SHARED_PARAMETERS, SixDofParams
from auvtf.registry import CONTROLLERS
from auvtf.scenario import paper_scenario
from build_fmu import build_all
from runner.cosim import faults as F
from runner.cosim import params as P
from runner.cosim import scenarios

ROOT = Path(__file__).resolve().parents[1]


def _keys_set(text: str) -> set:
    """Every ``key = value`` of the text, commented or not."""
    return {m.group(1) for m in re.finditer(r"^(?:# )?([A-Za-z_][A-Za-z0-9_]*) = ", text, re.M)}


def test_template_loads_as_scenario_1():
    spec = scenarios.loads(scenarios.template(), "template.toml")
    assert spec.scenario == dataclasses.replace(paper_scenario(1), name="my_scenario")
    assert spec.plant == {} and spec.controller == {} and spec.faults == ()
    assert set(spec.controller_by_name) == set(CONTROLLERS)


def _uncommented(text: str) -> str:
    return re.sub(r"^# ([A-Za-z_][A-Za-z0-9_]* = )", r"\1", text, flags=re.M)


@pytest.mark.parametrize("model", ["attitude", "6dof"])
def test_template_with_every_parameter_uncommented_still_loads(model):
    """Every parameter uncommented but the other plant model's (setting one is an error)."""
    text = scenarios.template()
    head, plant, rest = text.partition("[plant]")
    tables, _, _ = rest.partition("# [[fault]]")
    plant_table, controller, controllers = tables.partition("\n[controller]")
    both, attitude_marker, models = plant_table.partition("# -- the attitude model only")
    attitude, six_marker, six = models.partition("# -- the 6-DOF model only")
    own = attitude_marker + attitude if model == "attitude" else six_marker + six
    both = _uncommented(both).replace('model = "attitude"', f'model = "{model}"')
    uncommented = head + plant + both + _uncommented(own) + controller + _uncommented(controllers)
    spec = scenarios.loads(uncommented, "uncommented.toml")
    shared = {n for n in P.field_types(PlantParams) if P.plant_model_of(n) is None}
    assert set(spec.plant) == {n for n in P.field_types(P.PLANT) if P.plant_model_of(n) in (None, model)}
    assert shared == set(SHARED_PARAMETERS) | {"model"} and spec.plant["model"] == model
    for name, cspec in CONTROLLERS.items():
        merged = spec.controller_overrides(name)
        assert set(merged) == {f.name for f in dataclasses.fields(cspec.params)}, name
        assert all(merged[f.name] == f.default for f in dataclasses.fields(cspec.params)), name


def test_template_mentions_every_key_the_loader_accepts():
    text = scenarios.template()
    keys = _keys_set(text)
    accepted = set(scenarios._TOP_KEYS) - {"setpoint", "disturbance", "plant", "controller", "fault"}
    accepted |= set(scenarios._SETPOINT_KEYS) | set(scenarios._DISTURBANCE_KEYS)
    accepted |= {f.name for f in dataclasses.fields(PlantParams)} | {f.name for f in dataclasses.fields(SixDofParams)}
    accepted |= {f.name for spec in CONTROLLERS.values() for f in dataclasses.fields(spec.params)}
    fault_keys = set(F._COMMON_KEYS) | {k for ks in F._KEYS.values() for k in ks}
    assert set(F.KEY_DOCS) == fault_keys
    accepted |= fault_keys
    assert accepted <= keys, sorted(accepted - keys)
    for table in ("[[setpoint]]", "[disturbance]", "[plant]", "[controller]", "# [[fault]]") + tuple(
            f"[controller.{n}]" for n in CONTROLLERS):
        assert re.search(rf"^{re.escape(table)}", text, re.M), table
    for kind in F.KINDS:
        assert kind in text, kind


def test_template_shows_units_defaults_and_ranges():
    text = scenarios.template()
    assert re.search(r"^stop_time = 800\.0 +# s, required: ", text, re.M)
    assert re.search(r"^phi0_deg = 0\.0 +# deg, default 0\.0: initial roll", text, re.M)
    assert re.search(r"^# eps = 0\.1 +# rad, \(0, 2 pi\): ", text, re.M)
    assert re.search(r"^# k3 = 84\.0 +# N\.m\.s, \(0, inf\); k3 A1 > B\^2: ", text, re.M)
    assert re.search(r"^# start = 300\.0 +# s, required: ", text, re.M)


@pytest.fixture(scope="module")
def fmu_dir() -> Path:
    return build_all(log=None)[0].parent


def _info(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "runner", "info", *args], capture_output=True, text=True,
                          timeout=300, cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)})


def test_info_prints_the_template_and_the_parameters_ranges(fmu_dir):
    proc = _info("--scenario-template")
    assert proc.returncode == 0 and proc.stdout == scenarios.template()
    proc = _info("--fmu-dir", str(fmu_dir))
    assert proc.returncode == 0, proc.stderr
    assert re.search(r"^    eps +parameter +Real +rad +0\.1 +\(0, 2 pi\) +abs\(eps\)", proc.stdout, re.M)
    assert re.search(r"^    eps_sign +parameter +String +rule +rule \| positive \| negative ", proc.stdout, re.M)
    assert re.search(r"^    substeps +parameter +Integer +1 +\[1, 1000\] ", proc.stdout, re.M)
    assert re.search(r"^    torque_limit +parameter +Real +N\.m +15\.0 +\(0, inf\) ", proc.stdout, re.M)
    assert re.search(r"^    theta0 +parameter +Real +rad +0\.0 +any finite value ", proc.stdout, re.M)
    assert re.search(r"^    R11 +input +Real +1 +1\.0 +body-to-NED", proc.stdout, re.M)
