"""The exported OSP system in libcosim: self-contained, and bit-identical to the Jacobi mode.

- The small FMUs (TorqueSaturation, ScenarioSignals) through a plain fmpy host.
- ``runner.cosim.osp.export_osp``: directory contents, no path into the source tree, errors.
- Scenario 1 with each controller: libcosim (``runner.cosim.libcosim_engine``) versus the fmpy
  runner's Jacobi mode versus ``auvtf.closed_loop``'s Jacobi branch. Tolerance reached: 0 (every
  column of all 8001 rows is bit-identical); asserted at 1e-9, which for comparison2 (chaotic in
  the delayed Jacobi loop: a 1e-16 difference grows to O(1) within ~100 steps) is only reachable
  bit-identically anyway.
- The exported directory, copied to a fresh temporary directory, runs in a fresh interpreter
  that never sees the source tree (``python -I``, no PYTHONPATH, no LD_PRELOAD), on the code
  embedded in the FMUs, with the same numbers.
- A C program on libcosimc (a non-Python host) runs the export only with libpython preloaded
  (LD_PRELOAD) and PYTHONHOME set, and computes the same numbers.
- Gauss-Seidel versus Jacobi on Scenario 1: measured and printed (``pytest -s``).
"""
from __future__ import annotations

import json
import math
import os
import random
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("libcosimpy")

from fmpy import read_model_description  # noqa: E402
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

from auvtf.closed_loop import column_names, simulate  # noqa: E402
from auvtf.registry import CONTROLLERS  # noqa: E402
from auvtf.scenario import Scenario, SetpointSegment, SinusoidalDisturbance, paper_scenario  # noqa: E402
from build_fmu import build_all  # noqa: E402
from fmi_host import open_fmu  # noqa: E402
from runner.cosim import master, osp, results  # noqa: E402
from runner.study import metrics  # noqa: E402
from runner.common.errors import SimulationError, UsageError  # noqa: E402
from runner.cosim.libcosim_engine import run_export, run_libcosim, write_result  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
NS = "{http://opensimulationplatform.com/MSMI/OSPSystemStructure}"


@pytest.fixture(scope="session")
def fmu_dir() -> Path:
    paths = build_all(log=None)
    return paths[0].parent


def odd_scenario(steps: int = 40) -> Scenario:
    """Non-zero initial state, two setpoints switching inside the run, a non-default disturbance."""
    return Scenario("odd", steps * 0.1, (SetpointSegment(1.5, math.radians(75.0), 0.1),
                                         SetpointSegment(10.0, math.radians(-60.0), -0.2)),
                    torque_limit=4.0,
                    disturbance=SinusoidalDisturbance(0.7, (0.05, 0.5, -0.4), (-0.3, 0.2, 0.6)),
                    initial_euler=(0.0, math.radians(5.0), 0.3), initial_omega=(0.0, 0.01, -0.02))


# --------------------------------------------------------------------------- the small FMUs

@pytest.mark.parametrize("name", ["TorqueSaturation", "ScenarioSignals"])
def test_small_fmus_validate(fmu_dir, name):
    path = fmu_dir / f"{name}.fmu"
    assert validate_fmu(str(path)) == []
    for v in read_model_description(str(path)).modelVariables:
        assert v.description, v.name
        if v.type == "Real":
            assert v.unit in ("rad", "rad/s", "N.m"), (v.name, v.unit)


def test_torque_saturation_clips_and_remembers_the_applied_torque(fmu_dir):
    sat = open_fmu(fmu_dir / "TorqueSaturation.fmu", "saturation")
    try:
        sat.set(tau_y_cmd=3.0, tau_z_cmd=-1.0)
        sat.init(torque_limit=2.0)
        assert sat.get("tau_y", "tau_z", "tau_y_applied", "tau_z_applied") == [2.0, -1.0, 0.0, 0.0]
        sat.set(tau_y_cmd=-5.0, tau_z_cmd=1.5)
        sat.fmu.doStep(0.0, 0.1)
        assert sat.get("tau_y", "tau_z", "tau_y_applied", "tau_z_applied") == [-2.0, 1.5, 2.0, -1.0]
        sat.set(tau_y_cmd=0.25, tau_z_cmd=-7.0)
        sat.fmu.doStep(0.1, 0.1)
        assert sat.get("tau_y", "tau_z", "tau_y_applied", "tau_z_applied") == [0.25, -2.0, -2.0, 1.5]
    finally:
        sat.close()


def test_torque_saturation_rejects_a_bad_limit(fmu_dir):
    sat = open_fmu(fmu_dir / "TorqueSaturation.fmu", "saturation")
    try:
        sat.init(torque_limit=0.0)
        with pytest.raises(FMICallException):
            sat.fmu.doStep(0.0, 0.1)
        assert "invalid parameter torque_limit = 0: must be > 0" in sat.log_text()
    finally:
        sat.fmu.freeInstance()


def test_scenario_signals_look_ahead_one_step(fmu_dir):
    sc = odd_scenario()
    sig = open_fmu(fmu_dir / "ScenarioSignals.fmu", "signals")
    names = ("theta_d", "psi_d", "tau_d_x", "tau_d_y", "tau_d_z")

    def expected(t):
        return [*sc.setpoint(t), *sc.disturbance(t)]

    try:
        d = sc.disturbance
        sig.init(setpoints=osp.setpoints_text(sc), disturbance_omega=d.omega,
                 **{f"disturbance_{k}_{a}": v for k, amp in (("sin", d.sin_amp), ("cos", d.cos_amp))
                    for a, v in zip("xyz", amp)})
        assert sig.get(*names) == expected(0.0)
        t = 0.0
        for h in (0.5, 0.5, 0.5, 0.25, 2.0):   # crosses until = 1.5 (inclusive) at t = 1.5 -> 1.75
            sig.fmu.doStep(t, h)
            t += h
            assert sig.get(*names) == expected(t), t
        assert sig.get("theta_d")[0] == math.radians(-60.0)
    finally:
        sig.close()


@pytest.mark.parametrize("text, reason", [
    ("1.0 0.5", "must be 'until theta_d psi_d'"),
    ("1.0 x 0", "is not three numbers"),
    ("2.0 0 0; 1.0 0 0", "must increase"),
    ("-1.0 0 0", "the last 'until' must be > 0"),
    (" ; ", "at least one segment"),
])
def test_scenario_signals_rejects_a_bad_schedule(fmu_dir, text, reason):
    sig = open_fmu(fmu_dir / "ScenarioSignals.fmu", "signals")
    try:
        sig.init(setpoints=text)
        with pytest.raises(FMICallException):
            sig.fmu.doStep(0.0, 0.1)
        assert "invalid parameter setpoints" in sig.log_text() and reason in sig.log_text()
    finally:
        sig.fmu.freeInstance()


# --------------------------------------------------------------------------- export

def test_base_step_text_truncates_to_the_step():
    rng = random.Random(7)
    for ns in [1, 10_000_000, 50_000_000, 100_000_000, 300_000_000, 700_000_000, 1_000_000_000] + \
            [rng.randrange(1, 10**10) for _ in range(20000)]:
        assert math.trunc(float(osp.base_step_text(ns)) * 1e9) == ns, ns
    assert osp.step_nanoseconds(0.1) == 100_000_000
    with pytest.raises(UsageError, match="not a whole number of nanoseconds"):
        osp.step_nanoseconds(1.0 / 3.0)


def test_export_writes_a_self_contained_system(tmp_path, fmu_dir):
    sc = odd_scenario()
    exp = osp.export_osp(sc, "comparison1", tmp_path / "exp", {"K2_y": 10.0, "substeps": 2}, {"u0": 1.4},
                         fmu_dir)
    assert sorted(p.name for p in exp.directory.iterdir()) == sorted(
        ["AuvPlant.fmu", "QuatTransverseController.fmu", "TorqueSaturation.fmu", "ScenarioSignals.fmu",
         "OspSystemStructure.xml", "export.json", "README.md"])
    for inst, path in exp.fmus.items():
        assert path.read_bytes() == exp.sources[inst].read_bytes()
    for name in ("OspSystemStructure.xml", "export.json", "README.md"):
        text = (exp.directory / name).read_text()
        assert str(ROOT) not in text and str(fmu_dir) not in text and str(tmp_path) not in text, name

    root = ET.parse(exp.system_file).getroot()
    assert root.tag == f"{NS}OspSystemStructure" and root.get("version") == "0.1"
    assert root.find(f"{NS}BaseStepSize").text == "0.1"
    assert root.find(f"{NS}Algorithm").text == "fixedStep"
    sims = {s.get("name"): s for s in root.iter(f"{NS}Simulator")}
    assert {k: s.get("source") for k, s in sims.items()} == {
        "plant": "AuvPlant.fmu", "controller": "QuatTransverseController.fmu",
        "saturation": "TorqueSaturation.fmu", "signals": "ScenarioSignals.fmu"}

    def initial(inst):
        return {iv.get("variable"): (iv[0].tag[len(NS):], iv[0].get("value"))
                for iv in sims[inst].iter(f"{NS}InitialValue")}

    assert initial("plant")["theta0"] == ("Real", repr(math.radians(5.0)))
    assert initial("plant")["u0"] == ("Real", "1.4")
    # The user's overrides, and the delay the topology implies with the scenario's torque limit
    # for the controller's predictor.
    assert initial("controller") == {"K2_y": ("Real", "10.0"), "substeps": ("Integer", "2"),
                                     "delay_steps": ("Integer", "2"),
                                     "predictor_torque_limit": ("Real", repr(sc.torque_limit))}
    assert initial("saturation") == {"torque_limit": ("Real", "4.0")}
    assert initial("signals")["setpoints"] == ("String", osp.setpoints_text(sc))
    conns = [tuple((v.get("simulator"), v.get("name")) for v in c) for c in root.iter(f"{NS}VariableConnection")]
    assert conns == [((c.source, c.output), (c.target, c.input)) for c in osp.connections()]
    assert ((("saturation", "tau_y_applied"), ("controller", "tau_y_applied")) in conns
            and (("saturation", "tau_y"), ("plant", "tau_y")) in conns
            and (("signals", "theta_d"), ("controller", "theta_d")) in conns)

    manifest = json.loads((exp.directory / "export.json").read_text())
    assert manifest["scenario"] == json.loads(json.dumps(asdict(sc)))
    assert manifest["controller"] == "comparison1" and manifest["step_ns"] == 100_000_000
    assert manifest["overrides"] == {"plant": {"u0": 1.4}, "controller": {"K2_y": 10.0, "substeps": 2}}


def test_export_errors(tmp_path, fmu_dir):
    sc = odd_scenario()
    with pytest.raises(UsageError, match="unknown controller"):
        osp.export_osp(sc, "pid", tmp_path / "a", fmu_dir=fmu_dir)
    with pytest.raises(UsageError, match="unknown parameter 'kk3'"):
        osp.export_osp(sc, "proposed", tmp_path / "a", {"kk3": 1.0}, fmu_dir=fmu_dir)
    with pytest.raises(UsageError, match="initial state"):
        osp.export_osp(sc, "proposed", tmp_path / "a", plant_params={"theta0": 1.0}, fmu_dir=fmu_dir)
    with pytest.raises(UsageError, match="FMU not found"):
        osp.export_osp(sc, "proposed", tmp_path / "a", fmu_dir=tmp_path / "empty")
    with pytest.raises(UsageError, match="nanoseconds"):
        osp.export_osp(replace(sc, step=1.0 / 3.0, stop_time=1.0), "proposed", tmp_path / "a", fmu_dir=fmu_dir)
    (tmp_path / "file").write_text("")
    with pytest.raises(UsageError, match="not a directory"):
        osp.export_osp(sc, "proposed", tmp_path / "file", fmu_dir=fmu_dir)


# --------------------------------------------------------------------------- libcosim = Jacobi

@pytest.mark.parametrize("controller", list(CONTROLLERS))
def test_scenario1_libcosim_equals_fmpy_jacobi(fmu_dir, controller):
    sc = paper_scenario(1)
    ref = simulate(sc, controller, algorithm="jacobi")
    fm = master.simulate(sc, controller, algorithm="jacobi", fmu_dir=fmu_dir)
    calls = []
    lc = run_libcosim(sc, controller, progress=lambda done, total: calls.append((done, total)),
                      fmu_dir=fmu_dir)
    assert lc.names == fm.names == tuple(column_names(controller)) and lc.algorithm == "jacobi"
    assert lc.data.shape == (sc.steps + 1, len(lc.names))
    ref_data = np.column_stack([np.asarray(ref[name]) for name in lc.names])
    scale = np.maximum(1.0, np.abs(ref_data))
    for other, label in ((lc.data, "libcosim"), (fm.data, "fmpy jacobi")):
        worst = float(np.max(np.abs(other - ref_data) / scale))
        assert worst <= 1e-9, f"{label}: {worst}"
    print(f"\n{controller}: libcosim vs fmpy jacobi: max |diff| = {np.max(np.abs(lc.data - fm.data)):.3g}, "
          f"bit-identical = {np.array_equal(lc.data, fm.data)}; libcosim loop {lc.loop_time:.2f} s, "
          f"wall {lc.wall_time:.2f} s; fmpy jacobi loop {fm.loop_time:.2f} s")
    assert np.array_equal(lc.data, fm.data) and np.array_equal(lc.data, ref_data)
    assert calls[-1] == (sc.steps + 1, sc.steps + 1) and len(calls) <= 101
    assert set(lc.fmus) == {"plant", "controller", "saturation", "signals"}
    assert lc.fmus["controller"].path == str(fmu_dir / f"{CONTROLLERS[controller].fmu_name}.fmu")


def test_libcosim_result_files_and_parameters(tmp_path, fmu_dir):
    sc = odd_scenario(60)
    cover, pover = {"k3": 25.0}, {"u0": 1.4}
    res = run_libcosim(sc, "proposed", cover, pover, fmu_dir=fmu_dir, export_dir=tmp_path / "exp")
    ref = simulate(sc, "proposed", cover, pover, algorithm="jacobi")
    csv_path, json_path = write_result(res, tmp_path / "out")
    assert csv_path == tmp_path / "out" / "odd" / "proposed.csv"
    got = results.read_csv(csv_path)
    assert list(got) == column_names("proposed")
    for name in got:
        assert np.array_equal(got[name], np.asarray(ref[name])), name
    meta = json.loads(json_path.read_text())
    assert meta["engine"]["name"] == "libcosim" and meta["engine"]["libcosim"].count(".") == 2
    assert meta["algorithm"] == "jacobi" and meta["steps"] == 60 and meta["controller"] == "proposed"
    assert meta["overrides"] == {"plant": pover, "controller": cover}
    params = meta["parameters"]
    # Read back from libcosim: the XML's decimal text arrives bit-exactly.
    assert params["plant"]["theta0"] == math.radians(5.0) and params["plant"]["psi0"] == 0.3
    assert params["plant"]["omega_z0"] == -0.02 and params["plant"]["u0"] == 1.4
    assert params["controller"]["k3"] == 25.0 and params["controller"]["fls_seed"] == 1
    assert params["saturation"] == {"torque_limit": 4.0}
    assert params["signals"]["setpoints"] == osp.setpoints_text(sc)
    assert params["signals"]["disturbance_omega"] == 0.7
    for inst in ("plant", "controller", "saturation", "signals"):
        assert len(meta["fmus"][inst]["sha256"]) == 64
    assert (tmp_path / "exp" / "OspSystemStructure.xml").is_file()
    # The runner's saturation metrics see a command lag of 2 rows in these results.
    assert metrics.command_lag_of(got, sc.torque_limit) == 2


def test_libcosim_failure_is_one_line_with_the_fmu_message(tmp_path, fmu_dir, capfd):
    sc = odd_scenario(10)
    exp = osp.export_osp(sc, "proposed", tmp_path / "exp", fmu_dir=fmu_dir)
    text = exp.system_file.read_text()
    bad = text.replace('<InitialValue variable="torque_limit">\n          <Real value="4.0" />',
                       '<InitialValue variable="torque_limit">\n          <Real value="-1.0" />')
    assert bad != text
    exp.system_file.write_text(bad)
    with pytest.raises(SimulationError) as info:
        run_export(exp, sc, "proposed")
    msg = str(info.value)
    assert "\n" not in msg and "saturation" in msg and "invalid parameter torque_limit = -1" in msg, msg
    out, err = capfd.readouterr()
    assert "torque_limit" not in out + err   # libcosim's console log was captured, not printed


# --------------------------------------------------------------------------- clean directory

_CLEAN_RUN = r'''
import json, sys
from libcosimpy.CosimEnums import CosimVariableType
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimObserver import CosimObserver
steps, wanted, result = int(sys.argv[1]), json.loads(sys.argv[2]), sys.argv[3]
ex = CosimExecution.from_osp_config_file("OspSystemStructure.xml")
obs = CosimObserver.create_time_series(buffer_size=steps + 10)
ex.add_observer(obs)
index = {name: ex.slave_index_from_instance_name(name) for name in {i for i, _ in wanted}}
refs = {i: {v.name.decode(): v.reference for v in ex.slave_variables(index[i])} for i in index}
for inst, var in wanted:
    obs.start_time_series(index[inst], refs[inst][var], CosimVariableType.REAL)
assert ex.step(steps)
out = {"values": {}, "modules": {}, "path": sys.path}
for inst, var in wanted:
    _, step_numbers, values = obs.time_series_real_samples(index[inst], refs[inst][var], 1, steps)
    assert list(step_numbers) == list(range(1, steps + 1))
    out["values"][f"{inst}.{var}"] = values
for name, mod in sys.modules.items():
    if getattr(mod, "__file__", None) and name.split(".")[0] in (
            "auvtf", "auvtf_fmi", "AuvPlant", "TransverseFuzzyController", "TorqueSaturation", "ScenarioSignals"):
        out["modules"][name] = mod.__file__
with open(result, "w") as f:
    json.dump(out, f)
'''


def test_exported_directory_runs_from_a_clean_directory(tmp_path, fmu_dir):
    sc = paper_scenario(1)
    exp = osp.export_osp(sc, "proposed", tmp_path / "made", fmu_dir=fmu_dir)
    clean = tmp_path / "clean" / "system"
    shutil.copytree(exp.directory, clean)
    shutil.rmtree(exp.directory)
    wanted = [("plant", "theta"), ("plant", "omega_y"), ("controller", "tau_y_cmd"),
              ("controller", "alpha"), ("saturation", "tau_y_applied"), ("signals", "tau_d_y")]
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "LD_PRELOAD", "PYTHONHOME")}
    result = tmp_path / "out.json"
    proc = subprocess.run([sys.executable, "-I", "-c", _CLEAN_RUN, str(sc.steps + 1), json.dumps(wanted),
                           str(result)], cwd=clean, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, (proc.stdout + proc.stderr)[-3000:]
    out = json.loads(result.read_text())
    assert not [p for p in out["path"] if p and str(ROOT) in p]
    assert set(out["modules"]) >= {"auvtf", "auvtf.plant", "auvtf_fmi", "AuvPlant", "TorqueSaturation"}
    for name, origin in out["modules"].items():
        assert not origin.startswith(str(ROOT)), (name, origin)
        assert "/resources/" in origin, (name, origin)       # the copy embedded in an FMU
    ref = simulate(sc, "proposed", algorithm="jacobi")
    # Sample s (after step s - 1) holds plant/signals of row s and controller/saturation of row s - 1.
    for inst, var in wanted:
        got = np.array(out["values"][f"{inst}.{var}"])
        if inst in ("plant", "signals"):
            col = "runner.tau_d_y" if inst == "signals" else f"plant.{var}"
            assert np.array_equal(got[:-1], np.asarray(ref[col])[1:]), var
        else:
            col = "runner.tau_y_applied" if inst == "saturation" else f"controller.{var}"
            assert np.array_equal(got, np.asarray(ref[col])), var


# --------------------------------------------------------------------------- Gauss-Seidel vs Jacobi

def _attitude_angle(a, b):
    """Geodesic angle (rad) between the plants' attitudes of two results, per row."""
    ra = np.stack([a[f"plant.R{i}{j}"] for i in (1, 2, 3) for j in (1, 2, 3)], axis=-1).reshape(-1, 3, 3)
    rb = np.stack([b[f"plant.R{i}{j}"] for i in (1, 2, 3) for j in (1, 2, 3)], axis=-1).reshape(-1, 3, 3)
    c = (np.einsum("kij,kij->k", ra, rb) - 1.0) / 2.0
    return np.arccos(np.clip(c, -1.0, 1.0))


def test_measure_gauss_seidel_versus_jacobi_on_scenario1():
    """Scenario 1 under Gauss-Seidel and under the two-step Jacobi scheme (what libcosim runs,
    compensated by the delay predictor the topology turns on): the schemes are what they claim
    (applied = sat(command) 0 resp. 2 rows late), and every controller meets the acceptance
    bounds the gains were chosen under (README, "The missing Table 1"): steady-state max <= 0.05
    rad under Gauss-Seidel; under Jacobi <= 0.06 rad, <= 10 s saturated and ISE <= 1.3 x the
    Gauss-Seidel ISE. The table is printed for the record (pytest -s)."""
    sc = paper_scenario(1)
    lim = sc.torque_limit
    lines = ["", "Scenario 1, Gauss-Seidel (GS) vs Jacobi (J, = libcosim), e = |vee(log(R_d^T R))| (rad):",
             f"{'controller':12s} {'max|e_J-e_GS|':>13s} {'max angle':>10s} {'ss mean GS':>10s} {'ss mean J':>10s} "
             f"{'ss max GS':>10s} {'ss max J':>10s} {'sat GS s':>8s} {'sat J s':>8s}"]
    for controller in CONTROLLERS:
        gs = {k: np.asarray(v) for k, v in simulate(sc, controller).items()}
        jac = {k: np.asarray(v) for k, v in simulate(sc, controller, algorithm="jacobi").items()}
        # The schemes: applied_k = sat(cmd_k) (GS) and sat(cmd_(k-2)) (J), initial command first.
        sat_cmd = np.clip(np.stack([gs["controller.tau_y_cmd"], gs["controller.tau_z_cmd"]]), -lim, lim)
        assert np.array_equal(np.stack([gs["runner.tau_y_applied"], gs["runner.tau_z_applied"]]), sat_cmd)
        cmd = np.stack([jac["controller.tau_y_cmd"], jac["controller.tau_z_cmd"]])
        applied = np.stack([jac["runner.tau_y_applied"], jac["runner.tau_z_applied"]])
        assert np.array_equal(applied[:, 2:], np.clip(cmd[:, :-2], -lim, lim))
        assert metrics.command_lag_of(gs, lim) == 0 and metrics.command_lag_of(jac, lim) == 2
        e_gs, e_j = metrics.attitude_error(gs), metrics.attitude_error(jac)
        ss_gs = metrics.steady_state_error(gs["time"], e_gs)
        ss_j = metrics.steady_state_error(jac["time"], e_j)
        sat_gs = metrics.time_in_saturation(gs, lim, command_lag=0)
        sat_j = metrics.time_in_saturation(jac, lim, command_lag=2)
        assert np.all(np.isfinite(e_gs)) and np.all(np.isfinite(e_j))
        assert ss_gs[1] <= 0.05, (controller, ss_gs)
        assert ss_j[1] <= 0.06 and sat_j <= 10.0, (controller, ss_j, sat_j)
        assert metrics.ise(jac) <= 1.3 * metrics.ise(gs), (controller, metrics.ise(jac), metrics.ise(gs))
        lines.append(f"{controller:12s} {np.max(np.abs(e_j - e_gs)):13.4g} {np.max(_attitude_angle(gs, jac)):10.4g} "
                     f"{ss_gs[0]:10.4g} {ss_j[0]:10.4g} {ss_gs[1]:10.4g} {ss_j[1]:10.4g} {sat_gs:8.1f} {sat_j:8.1f}")
    print("\n".join(lines))


# --------------------------------------------------------------------------- a non-Python host

_C_HOST = r'''
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
typedef struct cosim_execution_s cosim_execution;
typedef struct cosim_observer_s cosim_observer;
typedef struct { char name[1024]; int index; } cosim_slave_info;
cosim_execution* cosim_osp_config_execution_create(const char*, bool, int64_t);
int cosim_execution_get_num_slaves(cosim_execution*);
int cosim_execution_get_slave_infos(cosim_execution*, cosim_slave_info[], size_t);
cosim_observer* cosim_last_value_observer_create(void);
int cosim_execution_add_observer(cosim_execution*, cosim_observer*);
int cosim_execution_step(cosim_execution*, int64_t);
int cosim_execution_destroy(cosim_execution*);
int cosim_observer_destroy(cosim_observer*);
int cosim_observer_slave_get_real(cosim_observer*, int, const uint32_t[], size_t, double[]);
const char* cosim_last_error_message(void);
void cosim_log_set_output_level(int);
/* host SYSTEM STEPS SLAVE VR: step, then print the slave's variable VR */
int main(int argc, char** argv) {
    cosim_log_set_output_level(4);
    cosim_execution* ex = cosim_osp_config_execution_create(argv[1], false, 0);
    if (!ex) { printf("error: %s\n", cosim_last_error_message()); return 1; }
    cosim_observer* obs = cosim_last_value_observer_create();
    cosim_execution_add_observer(ex, obs);
    int n = cosim_execution_get_num_slaves(ex), slave = -1;
    cosim_slave_info infos[16];
    cosim_execution_get_slave_infos(ex, infos, n);
    for (int i = 0; i < n; ++i) if (strcmp(infos[i].name, argv[3]) == 0) slave = infos[i].index;
    uint32_t vr = (uint32_t)atoi(argv[4]);
    double value;
    int status = 1;
    if (cosim_execution_step(ex, atoll(argv[2])) != 0) printf("error: %s\n", cosim_last_error_message());
    else if (slave < 0 || cosim_observer_slave_get_real(obs, slave, &vr, 1, &value) != 0) printf("error: no value\n");
    else { printf("value %.17g\n", value); status = 0; }
    cosim_execution_destroy(ex);   /* libcosim removes its unpack directory here */
    cosim_observer_destroy(obs);
    return status;
}
'''


def test_exported_directory_runs_in_a_non_python_host(tmp_path, fmu_dir):
    """A C program on libcosimc runs the export once libpython is preloaded and PYTHONHOME set."""
    import libcosimpy
    gcc = shutil.which("gcc") or shutil.which("cc")
    libdir = Path(libcosimpy.__file__).parent / "libcosimc"
    libpython = osp.libpython_path()
    if gcc is None or not (libdir / "libcosimc.so").is_file() or not Path(libpython).is_file():
        pytest.skip("needs a C compiler, libcosimpy's libcosimc.so and a shared libpython")
    (tmp_path / "host.c").write_text(_C_HOST)
    host = tmp_path / "host"
    subprocess.run([gcc, "-o", str(host), str(tmp_path / "host.c"), f"-L{libdir}", "-lcosimc",
                    f"-Wl,-rpath,{libdir}"], check=True, capture_output=True)
    sc = replace(paper_scenario(1), stop_time=200.0)
    exp = osp.export_osp(sc, "proposed", tmp_path / "system", fmu_dir=fmu_dir)
    theta_vr = next(v.valueReference for v in read_model_description(str(exp.fmus["plant"])).modelVariables
                    if v.name == "theta")
    args = [str(host), "OspSystemStructure.xml", str(sc.steps), "plant", str(theta_vr)]
    base = {"PATH": "/usr/bin:/bin", "HOME": str(tmp_path)}
    bare = subprocess.run(args, cwd=exp.directory, env=base, capture_output=True, text=True, timeout=600)
    assert bare.returncode != 0 and "undefined symbol" in bare.stdout + bare.stderr
    no_home = subprocess.run(args, cwd=exp.directory, env=dict(base, LD_PRELOAD=libpython),
                             capture_output=True, text=True, timeout=600)
    assert no_home.returncode != 0
    ok = subprocess.run(args, cwd=exp.directory, env=dict(base, LD_PRELOAD=libpython, PYTHONHOME=sys.base_prefix),
                        capture_output=True, text=True, timeout=600)
    assert ok.returncode == 0, (ok.stdout + ok.stderr)[-2000:]
    value = float(ok.stdout.split("value ")[-1])
    assert value == simulate(sc, "proposed", algorithm="jacobi")["plant.theta"][-1]
