"""Scenario TOML loading (runner.cosim.scenarios) and parameter handling (runner.cosim.params)."""
from __future__ import annotations

import math

import pytest

from auvtf.scenario import paper_scenario
from runner.cosim import params as P
from runner.cosim import scenarios as S
from runner.common.errors import UsageError

MINIMAL = """
name = "mini"
stop_time = 2.0
step = 0.1
torque_limit = 15.0

[[setpoint]]
until = 2.0
theta_d_deg = 45.0
psi_d_deg = 10.0

[disturbance]
omega = 0.1
sin_amp = [0.0, 0.0, 0.0]
cos_amp = [0, 0, 0]
"""


def test_bundled_names():
    # The paper's two scenarios, each also at abs(eps) = 0.05 and at the paper's eps = 0.01 with a
    # 0.01 s step, and the fault-injection example (issue: reliability).
    assert S.bundled_names() == ["faults_example", "scenario1", "scenario1_6dof", "scenario1_eps005",
                                 "scenario1_fine", "scenario2", "scenario2_6dof", "scenario2_eps005",
                                 "scenario2_fine"]


@pytest.mark.parametrize("number", [1, 2])
def test_bundled_equals_paper_scenario(number):
    spec = S.load(f"scenario{number}")
    assert spec.scenario == paper_scenario(number)
    assert spec.plant_overrides() == {}
    assert spec.controller_overrides("proposed") == {}


@pytest.mark.parametrize("number", [1, 2])
def test_fine_scenario_is_the_paper_scenario_at_a_tenth_of_the_step_and_the_papers_eps(number):
    from dataclasses import replace
    spec = S.load(f"scenario{number}_fine")
    assert spec.scenario == replace(paper_scenario(number), name=f"scenario{number}_fine", step=0.01,
                                    description=spec.scenario.description)
    assert spec.controller_overrides("comparison1") == {"eps": 0.01}
    assert spec.controller_overrides("proposed")["eps"] == 0.01


def test_load_by_path(tmp_path):
    path = tmp_path / "custom.toml"
    path.write_text(MINIMAL)
    spec = S.load(str(path))
    sc = spec.scenario
    assert sc.name == "mini" and sc.description == ""
    assert sc.steps == 20
    assert sc.setpoint(1.0) == (math.radians(45.0), math.radians(10.0))
    assert sc.disturbance.omega == 0.1 and sc.disturbance.cos_amp == (0.0, 0.0, 0.0)
    assert sc.initial_euler == (0.0, 0.0, 0.0) and sc.initial_omega == (0.0, 0.0, 0.0)


def test_initial_state_in_degrees():
    text = MINIMAL.replace('torque_limit = 15.0', 'torque_limit = 15.0\ntheta0_deg = 30\n'
                                                  'psi0_deg = -20.5\nomega_y0_deg_s = 2.0')
    sc = S.loads(text).scenario
    assert sc.initial_euler == (0.0, math.radians(30.0), math.radians(-20.5))
    assert sc.initial_omega == (0.0, math.radians(2.0), 0.0)


def test_overrides_typed_and_merged():
    text = MINIMAL + """
[plant]
u0 = 1
roll_mode = "free"

[controller]
eps = 0.2
k3 = 20.0

[controller.proposed]
k3 = 25
fls_seed = 7
"""
    spec = S.loads(text)
    assert spec.plant_overrides() == {"u0": 1.0, "roll_mode": "free"}
    assert type(spec.plant_overrides()["u0"]) is float
    over = spec.controller_overrides("proposed")
    assert over == {"eps": 0.2, "k3": 25.0, "fls_seed": 7}
    assert type(over["k3"]) is float and type(over["fls_seed"]) is int


def _error(text: str) -> str:
    with pytest.raises(UsageError) as info:
        S.loads(text, "x.toml")
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith("x.toml: ")
    return msg


@pytest.mark.parametrize("text, expected", [
    ("colour = 1\n" + MINIMAL, ["unknown key 'colour'", "[top level]"]),
    (MINIMAL.replace("psi_d_deg = 10.0", "psi_d_deg = 10.0\npsi_deg = 1"),
     ["unknown key 'psi_deg'", "[[setpoint]] #1"]),
    (MINIMAL.replace("omega = 0.1", "omega = 0.1\nphase = 0"), ["unknown key 'phase'", "[disturbance]"]),
    (MINIMAL.replace("stop_time = 2.0", 'stop_time = "2"'),
     ["key 'stop_time'", "expected a number", "got string '2'"]),
    (MINIMAL.replace("step = 0.1", "step = true"), ["key 'step'", "expected a number", "got boolean True"]),
    (MINIMAL.replace('name = "mini"', "name = 3"), ["key 'name'", "expected a string", "got integer 3"]),
    (MINIMAL.replace("sin_amp = [0.0, 0.0, 0.0]", "sin_amp = [0.0, 0.0]"),
     ["key 'sin_amp'", "array of 3 finite numbers"]),
    (MINIMAL.replace("stop_time = 2.0\n", ""), ["missing required key 'stop_time'"]),
    (MINIMAL.replace("omega = 0.1", "omega = 0.1\nomega_over_pi = 0.02"), ["exactly one of 'omega'"]),
    (MINIMAL + "[plant]\nu_0 = 1.0\n", ["[plant]", "unknown parameter 'u_0'", "did you mean 'u0'"]),
    (MINIMAL + "[plant]\nu0 = 'fast'\n", ["[plant]", "parameter 'u0'", "expected a number", "got string 'fast'"]),
    (MINIMAL + "[plant]\nJx = -1.0\n", ["[plant]", "invalid parameter Jx"]),
    (MINIMAL + "[plant]\nz_g = 0.03\n",
     ["[plant]", "parameter 'z_g' belongs to the 6dof plant model, but model = 'attitude'"]),
    (MINIMAL + "[plant]\nmodel = \"6dof\"\nzgW = 3.0\n",
     ["[plant]", "parameter 'zgW' belongs to the attitude plant model, but model = '6dof'"]),
    (MINIMAL + "[plant]\nmodel = \"6dof\"\nroll_mode = \"locked\"\n",
     ["[plant]", "parameter 'roll_mode' = 'locked' belongs to the attitude plant model", "always free"]),
    (MINIMAL + "[plant]\nmodel = \"6dof\"\nm = -30.0\n", ["[plant]", "invalid parameter m = -30.0"]),
    (MINIMAL + "[plant]\nmodel = \"6dof\"\nz_g = 1\n", ["[plant]", "(u, w, q)", "is not positive definite"]),
    (MINIMAL + "[plant]\nmodel = \"6dof\"\nz_gg = 1.0\n",
     ["[plant]", "unknown parameter 'z_gg' for the plant (PlantParams, SixDofParams) (did you mean 'z_g'?)"]),
    (MINIMAL + "[controller]\nepsilon = 0.1\n", ["[controller]", "unknown parameter 'epsilon'"]),
    (MINIMAL + "[controller.proposed]\nfls_seed = 1.5\n",
     ["[controller.proposed]", "parameter 'fls_seed'", "expected an integer", "got float 1.5"]),
    (MINIMAL + "[controller.nonesuch]\neps = 0.1\n", ["unknown controller table [controller.nonesuch]"]),
    (MINIMAL.replace("psi_d_deg = 10.0", "psi_d_deg = 10.0\n[[setpoint]]\nuntil = 1.0\ntheta_d_deg = 0\npsi_d_deg = 0"),
     ["'until' times must increase"]),
    (MINIMAL.replace("step = 0.1", "step = 0.3"), ["not a whole number of steps"]),
    (MINIMAL.replace('name = "mini"', 'name = "../up"'), ["not usable as a directory name"]),
    (MINIMAL + "this is not toml\n", ["invalid TOML"]),
])
def test_bad_input_names_the_problem(text, expected):
    msg = _error(text)
    for part in expected:
        assert part in msg, msg


def test_plant_table_takes_the_6dof_coefficients_with_model_6dof():
    spec = S.loads(MINIMAL + "[plant]\nmodel = \"6dof\"\nroll_mode = \"free\"\nz_g = 0.03\nY_vv = -100\nu0 = 1.2\n")
    assert spec.plant_overrides() == {"model": "6dof", "roll_mode": "free", "z_g": 0.03, "Y_vv": -100.0, "u0": 1.2}
    assert type(spec.plant_overrides()["Y_vv"]) is float
    attitude, six = P.check_plant(spec.plant_overrides())
    assert (attitude.model, attitude.u0, six.z_g, six.Y_vv) == ("6dof", 1.2, 0.03, -100.0)
    assert {P.plant_model_of(n) for n in ("z_g", "speed_gain", "Jx", "roll_mode", "u0", "M_qq", "model")} == {
        "6dof", "attitude", None}


def test_controller_table_key_checked_for_the_chosen_controller():
    spec = S.loads(MINIMAL + "[controller]\neps = 0.2\n")
    assert spec.controller_overrides("proposed") == {"eps": 0.2}
    with pytest.raises(UsageError, match="unknown controller 'nope'"):
        spec.controller_overrides("nope")


def test_unknown_scenario_lists_bundled():
    with pytest.raises(UsageError) as info:
        S.load("scenario9")
    assert "unknown scenario 'scenario9'" in str(info.value)
    assert ("scenario1, scenario1_6dof, scenario1_eps005, scenario1_fine, scenario2, scenario2_6dof, "
            "scenario2_eps005, scenario2_fine") in str(info.value)


def test_missing_file(tmp_path):
    with pytest.raises(UsageError, match="scenario file not found"):
        S.load(str(tmp_path / "nope.toml"))


def test_parse_assignment():
    assert P.parse_assignment("controller.eps=0.05", "proposed") == ("controller", "eps", 0.05)
    assert P.parse_assignment("plant.u0=1.2", "proposed") == ("plant", "u0", 1.2)
    assert P.parse_assignment("fls_seed=3", "proposed") == ("controller", "fls_seed", 3)
    assert P.parse_assignment("roll_mode=free", "proposed") == ("plant", "roll_mode", "free")
    assert P.parse_assignment("k3 = 40", "proposed") == ("controller", "k3", 40.0)
    assert P.parse_assignment("plant.z_g=0.03", "proposed") == ("plant", "z_g", 0.03)
    assert P.parse_assignment("Y_vv=-100", "proposed") == ("plant", "Y_vv", -100.0)
    for text, part in [("eps", "expected NAME=VALUE"), ("=1", "missing parameter name"),
                       ("nope=1", "unknown parameter 'nope'"), ("plant.eps=1", "unknown parameter 'eps'"),
                       ("robot.eps=1", "unknown target 'robot'"), ("fls_seed=1.5", "expected an integer"),
                       ("eps=abc", "expected a number")]:
        with pytest.raises(UsageError, match=part):
            P.parse_assignment(text, "proposed")


def test_every_parameter_field_has_a_type():
    from auvtf.plant import PlantParams
    from auvtf.registry import CONTROLLERS
    for ptype in [PlantParams] + [c.params for c in CONTROLLERS.values()]:
        for name, tp in P.field_types(ptype).items():
            assert tp in (float, int, str, bool), (ptype.__name__, name, tp)
