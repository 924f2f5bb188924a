"""Defined behaviour for every input (docs/fmu-inputs.md): what is accepted, repaired, rejected.

Rejected = fmi2Discard from doStep plus one log line naming the variable and value; the outputs
stay finite and unchanged, the next valid step behaves as if the bad one had never been tried,
and fmi2Reset brings the instance back.
"""
from __future__ import annotations

import math
import random

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2Discard

from auvtf import so3
from auvtf.controller import INPUTS as CONTROLLER_INPUTS
from auvtf.proposed import ProposedParams, TransverseFuzzyController
from auvtf_fmi.inputs import ROTATION_EXACT, ROTATION_REPAIRABLE, RejectedInput, nearest_rotation, rotation_input
from build_fmu import DEFAULT_OUT
from fmi_host import PLANT_OUT, open_fmu

IN_NAMES = [s.name for s in CONTROLLER_INPUTS]


def flat(r):
    return [x for row in r for x in row]


def mat(v):
    return (tuple(v[0:3]), tuple(v[3:6]), tuple(v[6:9]))


def perturbed(r, size: float, seed: int = 0):
    """r plus a random perturbation whose orthonormality error is about 2 * size."""
    rng = random.Random(seed)
    return tuple(tuple(a + size * rng.gauss(0.0, 1.0) for a in row) for row in r)


R0 = so3.from_euler_zyx(0.2, 0.7, -0.4)
CTRL_REST = [0.01, 0.05, -0.02, 1.0, 0.3, 0.5, -0.5]      # omega, setpoint, applied torques


@pytest.fixture
def open_():
    opened = []

    def make(name: str, **params):
        inst = open_fmu(DEFAULT_OUT / f"{name}.fmu", f"i{len(opened)}")
        opened.append(inst)
        inst.init(**params)
        return inst
    yield make
    for inst in opened:
        inst.close()


def rejected(inst, t: float, h: float) -> str:
    """doStep must return Discard; returns the error line it logged."""
    n = len(inst.messages)
    with pytest.raises(FMICallException) as exc:
        inst.fmu.doStep(t, h)
    assert exc.value.status == fmi2Discard
    lines = [m for s, m in inst.messages[n:] if s == 3]
    assert len(lines) == 1, inst.messages[n:]
    return lines[0]


def controller_outputs(inst):
    vrs = [v.valueReference for v in inst.md.modelVariables if v.causality == "output"]
    return inst.fmu.getReal(vrs)


# ---------------------------------------------------------------------------------- rotation input

def test_nearest_rotation_is_the_polar_factor():
    for seed, size in ((1, 1e-10), (2, 1e-6), (3, 3e-4)):
        m = perturbed(R0, size, seed)
        r = nearest_rotation(m)
        u, _, vt = np.linalg.svd(np.array(m))
        assert np.max(np.abs(np.array(r) - u @ vt)) < 1e-14
        assert so3.orthonormality_error(r) < 1e-15 and so3.det3(r) > 0


def test_rotation_policy_thresholds():
    assert rotation_input(R0) == (R0, 0.0)                       # exact: the same object, unchanged
    tiny = perturbed(R0, 1e-14)
    assert so3.orthonormality_error(tiny) <= ROTATION_EXACT
    assert rotation_input(tiny)[0] is tiny                        # below 1e-12: bit for bit
    small = perturbed(R0, 1e-5)
    r, err = rotation_input(small)
    assert ROTATION_EXACT < err <= ROTATION_REPAIRABLE and r == nearest_rotation(small)
    with pytest.raises(RejectedInput, match=r"not a rotation matrix: \|R\^T R - I\| = .* > 0.001"):
        rotation_input(perturbed(R0, 1e-2))
    with pytest.raises(RejectedInput, match=r"det R <= 0"):
        rotation_input(tuple(tuple(-a for a in row) for row in R0))


def test_plant_outputs_are_never_repaired():
    """A normal run's plant attitudes are far below the re-projection threshold (so: unchanged)."""
    from auvtf.closed_loop import simulate
    from auvtf.scenario import paper_scenario
    res = simulate(paper_scenario(2), "proposed")
    worst = max(so3.orthonormality_error(mat([res[f"plant.R{i}{j}"][k] for i in (1, 2, 3) for j in (1, 2, 3)]))
                for k in range(0, len(res["time"]), 7))
    assert worst < 1e-14 < ROTATION_EXACT


def test_controller_repairs_a_slightly_distorted_rotation(open_):
    small = perturbed(R0, 1e-5, seed=4)
    a, b = open_("TransverseFuzzyController"), open_("TransverseFuzzyController")
    a.set(**dict(zip(IN_NAMES, flat(small) + CTRL_REST)))
    b.set(**dict(zip(IN_NAMES, flat(nearest_rotation(small)) + CTRL_REST)))
    a.fmu.doStep(0.0, 0.1)
    b.fmu.doStep(0.0, 0.1)
    assert controller_outputs(a) == controller_outputs(b)        # repaired = the nearest rotation
    text = a.log_text() + b.log_text()                           # (fmpy: last logger gets all)
    assert "was re-projected to the nearest rotation" in text and text.count("was re-projected") == 1


def test_controller_passes_an_exact_rotation_bit_for_bit(open_):
    """Below 1e-12 the input reaches the core unchanged: identical to the core fed the same matrix."""
    tiny = perturbed(R0, 2e-14, seed=5)
    inst = open_("TransverseFuzzyController")
    inst.set(**dict(zip(IN_NAMES, flat(tiny) + CTRL_REST)))
    inst.fmu.doStep(0.0, 0.1)
    core = TransverseFuzzyController(ProposedParams())
    core.step(0.0, tiny, tuple(CTRL_REST[0:3]), CTRL_REST[3], CTRL_REST[4], tuple(CTRL_REST[5:7]))
    assert controller_outputs(inst) == list(core.output_values())


@pytest.mark.parametrize("matrix, text", [
    (flat(perturbed(R0, 1e-2)), "> 0.001"),
    ([-x for x in flat(R0)], "det R <= 0"),
    ([0.0] * 9, "not a rotation matrix"),
    ([2.0, 0, 0, 0, 1, 0, 0, 0, 1], "not a rotation matrix"),
])
def test_controller_rejects_what_is_not_a_rotation(open_, matrix, text):
    inst = open_("QuatTransverseController")
    before = controller_outputs(inst)
    inst.set(**dict(zip(IN_NAMES, matrix + CTRL_REST)))
    line = rejected(inst, 0.0, 0.1)
    assert line.startswith("doStep at t = 0 failed: RejectedInput: inputs R11..R33 = [[") and text in line
    assert controller_outputs(inst) == before
    inst.set(**dict(zip(IN_NAMES, flat(R0) + CTRL_REST)))       # corrected: the same step works
    inst.fmu.doStep(0.0, 0.1)


# ---------------------------------------------------------------------------------- non-finite inputs

@pytest.mark.parametrize("name, inputs", [
    ("AuvPlant", ["tau_y", "tau_z", "tau_d_x", "tau_d_y", "tau_d_z"]),
    ("TransverseFuzzyController", IN_NAMES),
    ("ObserverAuxController", ["R22", "omega_z", "psi_d", "tau_z_applied"]),
    ("TorqueSaturation", ["tau_y_cmd", "tau_z_cmd"]),
])
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_every_non_finite_input_is_rejected_naming_it(open_, name, inputs, bad):
    inst = open_(name)
    good = dict(zip(IN_NAMES, flat(R0) + CTRL_REST)) if name.endswith("Controller") else \
        {v.name: 0.0 for v in inst.md.modelVariables if v.causality == "input"}
    for var in inputs:
        inst.set(**good)
        before = inst.fmu.getReal([v.valueReference for v in inst.md.modelVariables if v.causality == "output"])
        inst.set(**{var: bad})
        line = rejected(inst, 0.0, 0.1)
        assert line == f"input {var} = {bad!r} is not finite at t = 0"
        after = inst.fmu.getReal([v.valueReference for v in inst.md.modelVariables if v.causality == "output"])
        assert after == before and all(math.isfinite(x) for x in after)


def test_overflowing_step_is_rejected_and_leaves_the_state_alone(open_):
    """Finite but absurd inputs: the step that would overflow is rejected, nothing moved."""
    # fmpy's printf proxy delivers every message to the logger registered last: open the twin first.
    twin, plant = open_("AuvPlant"), open_("AuvPlant")
    plant.set(tau_y=1e300)
    line = rejected(plant, 0.0, 0.1)
    assert "is not finite after the step at t = 0; previous outputs kept" in line
    for inst in (plant, twin):
        inst.set(tau_y=2.0, tau_z=-1.0)
        inst.fmu.doStep(0.0, 0.1)
    assert plant.get(*PLANT_OUT) == twin.get(*PLANT_OUT)
    ctwin, ctrl = open_("ObserverAuxController"), open_("ObserverAuxController")
    for inst in (ctrl, ctwin):
        inst.set(**dict(zip(IN_NAMES, flat(R0) + CTRL_REST)))
        inst.fmu.doStep(0.0, 0.1)
    ctrl.set(omega_y=1e308)                                     # the observer's L J0 omega overflows
    rejected(ctrl, 0.1, 0.1)
    for inst in (ctrl, ctwin):
        inst.set(**dict(zip(IN_NAMES, flat(R0) + CTRL_REST)))
        inst.fmu.doStep(0.1, 0.1)
    assert controller_outputs(ctrl) == controller_outputs(ctwin)


# ---------------------------------------------------------------------------------- doStep(t, h)

@pytest.mark.parametrize("name", ["AuvPlant", "TransverseFuzzyController", "TorqueSaturation", "ScenarioSignals"])
@pytest.mark.parametrize("t, h, text", [
    (0.0, 0.0, "the communication step h must be > 0"),
    (0.0, -0.1, "the communication step h must be > 0"),
    (0.0, math.nan, "the communication step h is not finite"),
    (0.0, math.inf, "the communication step h is not finite"),
    (0.0, 2e6, "the communication step h must be <= "),
    (math.nan, 0.1, "the communication point t is not finite"),
    (-math.inf, 0.1, "the communication point t is not finite"),
    (-0.5, 0.1, "time goes backwards: the previous step ended at t = 0"),
])
def test_bad_step_or_time_is_rejected(open_, name, t, h, text):
    inst = open_(name)
    good = dict(zip(IN_NAMES, flat(R0) + CTRL_REST)) if name.endswith("Controller") else {}
    inst.set(**good)
    line = rejected(inst, t, h)
    assert line.startswith("doStep(t = ") and text in line, line
    inst.fmu.doStep(0.0, 0.1)                                     # the instance carries on


def test_time_going_backwards_after_steps_and_the_tolerance(open_):
    inst = open_("AuvPlant")
    for k in range(3):
        inst.fmu.doStep(k * 0.1, 0.1)                             # ends at 0.30000000000000004
    assert "previous step ended at t = 0.30000000000000004" in rejected(inst, 0.2, 0.1)
    inst.fmu.doStep(0.3, 0.1)                                     # 3 * 0.1 != 0.1 + 0.1 + 0.1: tolerated
    inst.fmu.doStep(1.0, 0.1)                                     # a gap is accepted


def test_plant_step_limit_follows_max_internal_step(open_):
    inst = open_("AuvPlant")
    assert "must be <= 2000 s" in rejected(inst, 0.0, 2000.5)
    coarse = open_("AuvPlant", max_internal_step=0.05)
    assert "must be <= 5000 s" in rejected(coarse, 0.0, 6000.0)
    fine = open_("AuvPlant", max_internal_step=1e-9)            # valid, but every 0.1 s step is too long
    assert "must be <= 0.0001 s" in rejected(fine, 0.0, 0.1)


@pytest.mark.parametrize("name", ["TransverseFuzzyController", "QuatTransverseController", "ObserverAuxController"])
def test_controller_step_limit_with_the_delay_predictor(open_, name):
    """The predictor integrates the nominal plant over 1 + delay_steps intervals per doStep: the
    plant's budget of RK4 sub-steps (2000 s at 0.02 s) is shared, so a huge h is refused, not a
    hang (fuzz: doStep(h = 3000) with delay_steps = 2 never returned)."""
    good = dict(zip(IN_NAMES, flat(R0) + CTRL_REST))
    plain = open_(name)
    plain.set(**good)
    plain.fmu.doStep(0.0, 3000.0)                                 # no predictor: no bound but 1e6 s
    delayed = open_(name, delay_steps=2)
    delayed.set(**good)
    assert "must be <= 666.66" in rejected(delayed, 0.0, 3000.0)
    delayed.fmu.doStep(0.0, 0.1)
    # A gap in the master's time (accepted) is not an interval to integrate: the predictor keeps
    # its moment estimate (fuzz: doStep(t = 1e6) after t = 0.1 never returned).
    delayed.fmu.doStep(1e6, 0.1)
    assert all(map(math.isfinite, delayed.get("tau_y_cmd", "tau_z_cmd")))


# ---------------------------------------------------------------------------------- parameters, life cycle

@pytest.mark.parametrize("name, params, text", [
    ("TransverseFuzzyController", {"substeps": 1001}, "invalid parameter substeps = 1001: must be an integer in [1, 1000]"),
    ("TransverseFuzzyController", {"width_ratio": 1.5}, "invalid parameter width_ratio = 1.5"),
    ("TransverseFuzzyController", {"k3": 1.0, "A1": 0.5}, "the robust term needs k3*A1 > B^2"),
    ("ObserverAuxController", {"chi_deadzone": "%s%n"}, "invalid parameter chi_deadzone = '%s%n'"),
    ("AuvPlant", {"Jy": math.inf}, "invalid parameter Jy = inf: must be finite"),
    ("TorqueSaturation", {"torque_limit": -1.0}, "invalid parameter torque_limit = -1: must be > 0"),
    ("ScenarioSignals", {"setpoints": "5 1 0; 3 0 0"}, "the 'until' times must increase"),
])
def test_parameter_out_of_range_is_sticky_until_reset(name, params, text):
    inst = open_fmu(DEFAULT_OUT / f"{name}.fmu", "p")
    try:
        inst.init(**params)
        assert text in inst.log_text()
        for t in (0.0, 0.1):
            assert text in rejected(inst, t, 0.1)
        inst.fmu.reset()
        inst.init()
        if name.endswith("Controller"):
            inst.set(**dict(zip(IN_NAMES, flat(R0) + CTRL_REST)))
        inst.fmu.doStep(0.0, 0.1)
    finally:
        inst.close()


def test_life_cycle_calls_out_of_order(open_):
    inst = open_("TorqueSaturation")
    inst.fmu.enterInitializationMode()                            # a second time: ignored
    assert "fmi2EnterInitializationMode ignored" in rejected(inst, 0.0, 0.1)
    inst.fmu.setupExperiment(startTime=5.0)                       # after initialization: ignored
    assert "fmi2SetupExperiment ignored" in rejected(inst, 0.0, 0.1)
    inst.fmu.exitInitializationMode()
    assert "fmi2ExitInitializationMode ignored" in rejected(inst, 0.0, 0.1)
    inst.fmu.doStep(0.0, 0.1)
    inst.fmu.terminate()
    assert rejected(inst, 0.1, 0.1) == "doStep called after fmi2Terminate"
    inst.fmu.reset()
    inst.init()
    inst.fmu.doStep(0.0, 0.1)


def test_non_finite_start_time_is_sticky():
    inst = open_fmu(DEFAULT_OUT / "ScenarioSignals.fmu", "s")
    try:
        inst.fmu.setupExperiment(startTime=math.nan)
        inst.fmu.enterInitializationMode()
        inst.fmu.exitInitializationMode()
        for t in (0.0, 1.0):
            assert "startTime = nan is not finite" in rejected(inst, t, 0.1)
        inst.fmu.reset()
        inst.init()
        inst.fmu.doStep(0.0, 0.1)
        assert all(math.isfinite(x) for x in inst.get("theta_d", "psi_d", "tau_d_x"))
    finally:
        inst.close()
