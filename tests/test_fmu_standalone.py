"""Every FMU works on its own, and at the first step of a host that starts connections at 0.

- Each of the six FMUs runs alone to its DefaultExperiment's stop time on its inputs' start
  values (a valid operating point: identity attitude, zero rates, setpoint 0), through fmpy's
  ``simulate_fmu`` and through the ``fmpy simulate`` command line, with finite outputs. Both run
  in a fresh interpreter (fmpy removes the FMU's unpack directory afterwards, and this process's
  module cache must not keep modules whose files vanished).
- Every FMU declares a DefaultExperiment (0 .. 10 s, step 0.1 s) and a generationDateAndTime;
  outputs declared ``initial="exact"`` hold their start value after initialization (FMI 2.0:
  an output whose initial value is computed is ``initial="calculated"``, without a start).
- The controllers' priming step (``auvtf_fmi.base``): all-zero inputs before the first sample
  are accepted, change nothing but the time and log one line; after the first sample they are
  rejected as before.
- The plant holds its initial state until t = 0 (``auvtf_fmi.models.PlantFmu``).
- ScenarioSignals switches a setpoint at the same step whether its time is k h or accumulated by
  repeated addition.
"""
from __future__ import annotations

import csv
import json
import math
import re
import subprocess
import sys
from pathlib import Path

import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException

from build_fmu import build_all
from fmi_host import open_fmu

ROOT = Path(__file__).resolve().parents[1]
NAMES = ("AuvPlant", "TransverseFuzzyController", "QuatTransverseController", "ObserverAuxController",
         "TorqueSaturation", "ScenarioSignals")
CONTROLLERS = NAMES[1:4]

_SIMULATE = r'''
import json, math, sys
from fmpy import read_model_description, simulate_fmu
path = sys.argv[1]
md = read_model_description(path)
res = simulate_fmu(path)
outs = [v.name for v in md.modelVariables if v.causality == "output"]
print(json.dumps({"rows": len(res), "t_last": float(res["time"][-1]),
                  "finite": all(math.isfinite(float(x)) for name in outs for x in res[name])}))
'''


@pytest.fixture(scope="module")
def fmus():
    return {p.stem: p for p in build_all(log=None)}


@pytest.mark.parametrize("name", NAMES)
def test_declares_a_default_experiment_and_a_generation_date(fmus, name):
    md = read_model_description(str(fmus[name]))
    de = md.defaultExperiment
    assert (float(de.startTime), float(de.stopTime), float(de.stepSize)) == (0.0, 10.0, 0.1)
    assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ", md.generationDateAndTime), md.generationDateAndTime


@pytest.mark.parametrize("name", NAMES)
def test_runs_alone_through_simulate_fmu_to_its_stop_time(fmus, name):
    proc = subprocess.run([sys.executable, "-c", _SIMULATE, str(fmus[name])], capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    assert got == {"rows": 101, "t_last": 10.0, "finite": True}, got


@pytest.mark.parametrize("name", NAMES)
def test_runs_alone_through_the_fmpy_command_line(fmus, name, tmp_path):
    out = tmp_path / f"{name}.csv"
    proc = subprocess.run(["fmpy", "simulate", str(fmus[name]), "--output-file", str(out)],
                          capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert proc.returncode == 0, (proc.stdout + proc.stderr)[-2000:]
    with open(out, newline="") as f:
        rows = list(csv.reader(f))
    outputs = {v.name for v in read_model_description(str(fmus[name])).modelVariables if v.causality == "output"}
    header = [h.strip('"') for h in rows[0]]
    assert outputs <= set(header)
    assert len(rows) == 102 and float(rows[-1][0]) == 10.0
    assert all(math.isfinite(float(x)) for row in rows[1:] for x in row)


@pytest.mark.parametrize("name", NAMES)
def test_exact_outputs_hold_their_start_value_after_initialization(fmus, name):
    md = read_model_description(str(fmus[name]))
    inst = open_fmu(fmus[name], "alone")
    try:
        inst.init()
        for v in md.modelVariables:
            if v.causality == "output":
                assert v.initial in ("exact", "calculated"), v.name
                if v.initial == "exact":
                    assert inst.get(v.name)[0] == float(v.start), v.name
                else:
                    assert v.start is None, v.name
    finally:
        inst.close()


def _outputs(inst):
    return [inst.get(v.name)[0] for v in inst.md.modelVariables if v.causality == "output"]


def _zero_inputs(inst):
    inst.set(**{v.name: 0.0 for v in inst.md.modelVariables if v.causality == "input"})


@pytest.mark.parametrize("name", CONTROLLERS)
def test_all_zero_inputs_before_the_first_sample_are_a_priming_step(fmus, name):
    sample = dict(R11=1.0, R22=1.0, R33=1.0, omega_y=0.01, theta_d=0.5)
    # fmpy's printf proxy delivers every message to the logger registered last: the twin first.
    fresh, prim = open_fmu(fmus[name], "fresh"), open_fmu(fmus[name], "primed")
    try:
        for inst in (prim, fresh):
            inst.fmu.setupExperiment(startTime=-0.1)
            inst.fmu.enterInitializationMode()
            inst.fmu.exitInitializationMode()
        initial = _outputs(prim)
        _zero_inputs(prim)
        prim.fmu.doStep(-0.1, 0.1)                              # OK: no exception
        assert _outputs(prim) == initial and initial[:2] == [0.0, 0.0]
        assert [m for _, m in prim.messages if "priming step" in m] == [
            "doStep at t = -0.1: every input is 0 before the first sample (no output has reached the "
            "inputs yet): a priming step, the initial outputs kept, nothing advanced"]
        # The next step is the first sample: as if the priming step had not been.
        prim.set(**sample)
        fresh.set(**sample)
        prim.fmu.doStep(0.0, 0.1)
        fresh.fmu.doStep(0.0, 0.1)
        assert _outputs(prim) == _outputs(fresh) and _outputs(prim)[:2] != [0.0, 0.0]
        _zero_inputs(prim)                                      # after the first sample: rejected
        with pytest.raises(FMICallException):
            prim.fmu.doStep(0.1, 0.1)
        assert "not a rotation matrix" in prim.log_text()
    finally:
        prim.close()
        fresh.close()


def test_the_plant_holds_its_initial_state_until_t_0(fmus):
    early, fresh = open_fmu(fmus["AuvPlant"], "early"), open_fmu(fmus["AuvPlant"], "fresh")
    try:
        for inst in (early, fresh):
            inst.fmu.setupExperiment(startTime=-0.15)
            inst.set(theta0=0.3, omega_y0=0.02)
            inst.fmu.enterInitializationMode()
            inst.fmu.exitInitializationMode()
            inst.set(tau_y=2.0, tau_d_y=0.1)
        initial = _outputs(early)
        early.fmu.doStep(-0.15, 0.1)                            # ends before 0: held
        assert _outputs(early) == initial
        early.fmu.doStep(-0.05, 0.1)                            # across 0: integrates over [0, 0.05]
        fresh.fmu.doStep(0.0, 0.05)
        assert _outputs(early) == _outputs(fresh) != initial
    finally:
        early.close()
        fresh.close()


def test_signals_switch_at_the_same_step_on_an_accumulated_time(fmus):
    """0.1 + 0.1 + 0.1 = 0.30000000000000004 > 0.3: without the tolerance the second setpoint
    would arrive one step early."""
    sig = open_fmu(fmus["ScenarioSignals"], "signals")
    try:
        sig.fmu.setupExperiment(startTime=0.0)
        sig.set(setpoints="0.3 0.5 0.0; 10.0 -0.5 0.0")
        sig.fmu.enterInitializationMode()
        sig.fmu.exitInitializationMode()
        t, seen = 0.0, []
        for _ in range(4):
            sig.fmu.doStep(t, 0.1)
            t += 0.1
            seen.append((t, sig.get("theta_d")[0]))
        assert seen[2][0] == 0.30000000000000004 and seen[2][1] == 0.5
        assert seen[3][1] == -0.5
    finally:
        sig.close()
