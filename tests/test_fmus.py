"""The four FMUs through fmpy: validation, contract variables, agreement with the in-process core,
isolation of instances, reset, rejected inputs and parameters."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

from auvtf.closed_loop import column_names, simulate
from auvtf.registry import CONTROLLERS
from auvtf.scenario import paper_scenario
from build_fmu import build_all
from fmi_host import PLANT_OUT, gauss_seidel, open_fmu

CONTRACT_PLANT = ("tau_y tau_z tau_d_x tau_d_y tau_d_z R11 R12 R13 R21 R22 R23 R31 R32 R33 q0 q1 q2 q3 "
                  "omega_x omega_y omega_z phi theta psi x y z u").split()
CONTRACT_CONTROLLER = ("R11 R12 R13 R21 R22 R23 R31 R32 R33 omega_x omega_y omega_z theta_d psi_d "
                       "tau_y_applied tau_z_applied tau_y_cmd tau_z_cmd err_x err_y err_z omega_y_c "
                       "omega_z_c alpha").split()
UNITS = {"rad", "rad/s", "N.m", "m", "m/s", "s", "1", "1/s", "kg.m2", "N.s", "N.m.s", "N.m.s2",
         "kg", "N", "kg.m", "kg/m", "N.s/m"}   # the last five: the 6-DOF plant's coefficients


@pytest.fixture(scope="session")
def fmus():
    paths = build_all(log=None)
    return {p.stem: p for p in paths}


def short(n_steps: int, number: int = 1):
    sc = paper_scenario(number)
    return replace(sc, stop_time=n_steps * sc.step)


@pytest.mark.parametrize("name", ["AuvPlant", "TransverseFuzzyController", "QuatTransverseController",
                                  "ObserverAuxController"])
def test_validates_and_declares_contract_variables(fmus, name):
    assert validate_fmu(str(fmus[name])) == []
    md = read_model_description(str(fmus[name]))
    variables = {v.name: v for v in md.modelVariables}
    expected = CONTRACT_PLANT if name == "AuvPlant" else CONTRACT_CONTROLLER
    assert set(expected) <= set(variables)
    for v in md.modelVariables:
        assert v.description, v.name
        if v.type == "Real":
            assert v.unit in UNITS, (v.name, v.unit)
    if name != "AuvPlant":
        spec = next(s for s in CONTROLLERS.values() if s.fmu_name == name)
        assert [v.name for v in md.modelVariables if v.causality == "output"] == \
            [s.name for s in spec.model.outputs_signals]


@pytest.mark.parametrize("controller", list(CONTROLLERS))
def test_second_host_matches_in_process_simulation(fmus, controller):
    sc = short(400)
    plant = open_fmu(fmus["AuvPlant"], "plant")
    ctrl = open_fmu(fmus[CONTROLLERS[controller].fmu_name], "controller")
    try:
        plant.init()
        ctrl.init()
        rows = np.array(gauss_seidel(plant, ctrl, sc, sc.steps))
    finally:
        plant.close()
        ctrl.close()
    ref = simulate(sc, controller)
    cols = (["time"] + [f"plant.{n}" for n in PLANT_OUT]
            + [f"controller.{n}" for n in ("tau_y_cmd", "tau_z_cmd", "err_x", "err_y", "err_z")]
            + ["runner.tau_y_applied", "runner.tau_z_applied"])
    expected = np.column_stack([ref[c] for c in cols])
    assert np.max(np.abs(rows - expected)) <= 1e-12


def test_instances_do_not_interfere(fmus):
    """Two plants and two controllers of different types and gains, stepped interleaved."""
    sc = short(150)
    a = (open_fmu(fmus["AuvPlant"], "plantA"), open_fmu(fmus["TransverseFuzzyController"], "ctrlA"))
    b = (open_fmu(fmus["AuvPlant"], "plantB"), open_fmu(fmus["TransverseFuzzyController"], "ctrlB"))
    c = (open_fmu(fmus["AuvPlant"], "plantC"), open_fmu(fmus["QuatTransverseController"], "ctrlC"))
    try:
        a[0].init()
        a[1].init()
        b[0].init(u0=1.2)
        b[1].init(eps=0.2, k1=0.08)
        c[0].init()
        c[1].init()
        # Interleave single steps of the three loops.
        rows = {id(x): [] for x in (a, b, c)}
        applied = {id(x): (0.0, 0.0) for x in (a, b, c)}
        for k in range(sc.steps + 1):
            for loop in (a, b, c):
                plant, ctrl = loop
                t = sc.time(k)
                y = plant.get(*PLANT_OUT)
                ctrl.set(**dict(zip(PLANT_OUT, y)), theta_d=sc.setpoint(t)[0], psi_d=0.0,
                         tau_y_applied=applied[id(loop)][0], tau_z_applied=applied[id(loop)][1])
                ctrl.fmu.doStep(t, sc.step)
                cmd = ctrl.get("tau_y_cmd", "tau_z_cmd")
                u = sc.saturate(tuple(cmd))
                d = sc.disturbance(t)
                rows[id(loop)].append(y + cmd)
                if k < sc.steps:
                    plant.set(tau_y=u[0], tau_z=u[1], tau_d_x=d[0], tau_d_y=d[1], tau_d_z=d[2])
                    plant.fmu.doStep(t, sc.step)
                applied[id(loop)] = u
    finally:
        for inst in a + b + c:
            inst.close()
    for loop, ctrl_name, cp, pp in ((a, "proposed", {}, {}), (b, "proposed", {"eps": 0.2, "k1": 0.08}, {"u0": 1.2}),
                                    (c, "comparison1", {}, {})):
        ref = simulate(sc, ctrl_name, cp, pp)
        expected = np.column_stack([ref[f"plant.{n}"] for n in PLANT_OUT]
                                   + [ref["controller.tau_y_cmd"], ref["controller.tau_z_cmd"]])
        assert np.array_equal(np.array(rows[id(loop)]), expected)


def run_rows(plant, ctrl, sc):
    return np.array(gauss_seidel(plant, ctrl, sc, sc.steps))


def test_reset_and_reinstantiation_reproduce_a_run(fmus):
    sc = short(120)
    plant = open_fmu(fmus["AuvPlant"], "plant")
    ctrl = open_fmu(fmus["TransverseFuzzyController"], "controller")
    try:
        plant.init()
        ctrl.init(eps=0.15)
        first = run_rows(plant, ctrl, sc)
        plant.fmu.reset()
        ctrl.fmu.reset()
        plant.init()
        ctrl.init(eps=0.15)
        again = run_rows(plant, ctrl, sc)
    finally:
        plant.close()
        ctrl.close()
    plant = open_fmu(fmus["AuvPlant"], "plant")
    ctrl = open_fmu(fmus["TransverseFuzzyController"], "controller")
    try:
        plant.init()
        ctrl.init(eps=0.15)
        fresh = run_rows(plant, ctrl, sc)
    finally:
        plant.close()
        ctrl.close()
    assert np.array_equal(first, again)
    assert np.array_equal(first, fresh)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_input_is_an_error_naming_the_variable(fmus, bad):
    ctrl = open_fmu(fmus["TransverseFuzzyController"], "controller")
    try:
        ctrl.init()
        ctrl.set(R11=1.0, R22=1.0, R33=1.0)
        ctrl.fmu.doStep(0.0, 0.1)
        before = ctrl.get("tau_y_cmd", "tau_z_cmd", "alpha")
        ctrl.set(omega_y=bad)
        with pytest.raises(FMICallException):
            ctrl.fmu.doStep(0.1, 0.1)
        assert "omega_y" in ctrl.log_text()
        after = ctrl.get("tau_y_cmd", "tau_z_cmd", "alpha")
        assert after == before and all(math.isfinite(x) for x in after)
        # The instance stays usable after a reset.
        ctrl.fmu.reset()
        ctrl.init()
        ctrl.set(R11=1.0, R22=1.0, R33=1.0)
        ctrl.fmu.doStep(0.0, 0.1)
    finally:
        ctrl.close()
    plant = open_fmu(fmus["AuvPlant"], "plant")
    try:
        plant.init()
        plant.set(tau_z=bad)
        with pytest.raises(FMICallException):
            plant.fmu.doStep(0.0, 0.1)
        assert "tau_z" in plant.log_text()
        assert all(math.isfinite(x) for x in plant.get(*PLANT_OUT))
    finally:
        plant.close()


@pytest.mark.parametrize("fmu,params,text", [
    ("TransverseFuzzyController", {"eps": 0.0}, "invalid parameter eps = 0"),
    ("QuatTransverseController", {"eps": 7.0}, "invalid parameter eps = 7"),
    ("ObserverAuxController", {"L": -1.0}, "invalid parameter L = -1"),
    ("TransverseFuzzyController", {"delay_steps": -1}, "invalid parameter delay_steps = -1"),
    ("QuatTransverseController", {"eps_sign": "up"}, "invalid parameter eps_sign = 'up'"),
    ("ObserverAuxController", {"delay_steps": 101}, "invalid parameter delay_steps = 101"),
    ("AuvPlant", {"roll_mode": "spinning"}, "invalid parameter roll_mode = 'spinning'"),
    ("AuvPlant", {"max_internal_step": 0.0}, "invalid parameter max_internal_step = 0"),
    ("AuvPlant", {"model": "full"}, "invalid parameter model = 'full': must be one of ('attitude', '6dof')"),
    ("AuvPlant", {"model": "6dof", "m": -1.0}, "invalid parameter m = -1"),
    ("AuvPlant", {"model": "6dof", "z_g": 1.0}, "is not positive definite"),
])
def test_invalid_parameter_fails_at_initialization_with_a_clear_message(fmus, fmu, params, text):
    inst = open_fmu(fmus[fmu], "x")
    try:
        inst.init(**params)
        assert text in inst.log_text()
        with pytest.raises(FMICallException):
            inst.fmu.doStep(0.0, 0.1)
    finally:
        inst.close()


def test_rotation_input_that_is_not_a_rotation_is_rejected(fmus):
    ctrl = open_fmu(fmus["TransverseFuzzyController"], "controller")
    try:
        ctrl.init()
        ctrl.set(R11=2.0, R22=1.0, R33=1.0)
        with pytest.raises(FMICallException):
            ctrl.fmu.doStep(0.0, 0.1)
        assert "not a rotation" in ctrl.log_text()
    finally:
        ctrl.close()


def test_many_instantiations_in_one_process(fmus):
    """pythonfmu 0.7.0's loader drops a reference to the script namespace per fmi2Instantiate;
    the glue compensates (auvtf_fmi.base._compensate_findclass_decref). Run in a subprocess so
    a regression shows as a failed test, not a crashed test session. The child ends as the
    runner does (``runner.common.process.exit_process``): pythonfmu's library destructors can
    free its state twice at a normal process exit, a different bug this test is not about."""
    import subprocess
    import sys
    from pathlib import Path

    tests = Path(__file__).resolve().parent
    code = f"""
import sys
sys.path[:0] = [{str(tests)!r}, {str(tests.parent)!r}]
from fmi_host import open_fmu
from runner.common.process import exit_process
for path in {[str(fmus["AuvPlant"]), str(fmus["TransverseFuzzyController"])]!r}:
    for i in range(25):
        inst = open_fmu(path, "x%d" % i)
        inst.init()
        inst.close()
print("ok")
exit_process(0)
"""
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stderr[-2000:]
