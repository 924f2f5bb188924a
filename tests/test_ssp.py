"""The exported system as an SSP 1.0 archive (``runner.cosim.ssp``) and its two hosts.

- ``export_ssp`` writes an archive that the SSP 1.0 XSDs fmpy ships accept (lxml), that fmpy's
  own reader accepts, with the OSP export's FMUs, connections and initial values; the same
  system gives the same bytes; an existing file is replaced only with ``force``.
- The project's host (``runner.cosim.ssp_engine``, ``python -m runner run system.ssp``)
  reproduces the fmpy master's Jacobi run bit for bit (Scenario 1 with Comparison 1 in full;
  an odd scenario with every controller), and writes the same CSV.
- fmpy's SSP simulator (``fmpy.ssp.simulation.simulate_ssp``, in a fresh interpreter), started
  one step early (docs/interface.md, "Hosts that start every connection at 0"), agrees with the
  project's Jacobi run of Scenario 1 with Comparison 1 to 1e-9 over the whole run, from the first
  sample on (measured: printed with ``pytest -s``).
- Bad input: not a zip file, no SystemStructure.ssd, a component whose FMU is missing, an
  existing output file: one line ``error: ...``, exit 2.
"""
from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from auvtf.closed_loop import column_names, simulate
from auvtf.registry import CONTROLLERS
from auvtf.scenario import Scenario, SetpointSegment, SinusoidalDisturbance, paper_scenario
from build_fmu import build_all
from runner.common.errors import SimulationError, UsageError
from runner.cosim import master, osp, results, ssp, system
from runner.cosim.ssp_engine import run_ssp

ROOT = Path(__file__).resolve().parents[1]
NS = ssp.NS


@pytest.fixture(scope="module")
def fmu_dir() -> Path:
    return build_all(log=None)[0].parent


def odd_scenario(steps: int = 40) -> Scenario:
    """Non-zero initial state, two setpoints switching inside the run, a non-default disturbance."""
    return Scenario("odd", steps * 0.1, (SetpointSegment(1.5, math.radians(75.0), 0.1),
                                         SetpointSegment(10.0, math.radians(-60.0), -0.2)),
                    torque_limit=4.0,
                    disturbance=SinusoidalDisturbance(0.7, (0.05, 0.5, -0.4), (-0.3, 0.2, 0.6)),
                    initial_euler=(0.0, math.radians(5.0), 0.3), initial_omega=(0.0, 0.01, -0.02))


def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "runner", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=900, env={**os.environ, "PYTHONPATH": str(ROOT)})


# --------------------------------------------------------------------------- the archive

def test_export_is_valid_ssp_with_the_osp_systems_content(tmp_path, fmu_dir):
    sc = odd_scenario()
    cover, pover = {"K2_y": 10.0, "substeps": 2, "eps_sign": "positive"}, {"u0": 1.4}
    exp = ssp.export_ssp(sc, "comparison1", tmp_path / "odd.ssp", cover, pover, fmu_dir)
    osp_exp = osp.export_osp(sc, "comparison1", tmp_path / "osp", cover, pover, fmu_dir)
    assert exp.path == tmp_path / "odd.ssp" and exp.steps == 40 and exp.step_ns == 100_000_000
    with zipfile.ZipFile(exp.path) as zf:
        names = zf.namelist()
        ssd, ssv = zf.read(ssp.SSD_FILE), zf.read(ssp.SSV_FILE)
        fmus = {n: zf.read(n) for n in names if n.endswith(".fmu")}
        manifest = json.loads(zf.read(ssp.MANIFEST_FILE))
    assert names == [ssp.SSD_FILE, ssp.SSV_FILE, ssp.MANIFEST_FILE, "resources/AuvPlant.fmu",
                     "resources/QuatTransverseController.fmu", "resources/TorqueSaturation.fmu",
                     "resources/ScenarioSignals.fmu"]
    # The SSP 1.0 schemas (fmpy/ssp/schema, lxml), and fmpy's own reader, which validates too.
    assert ssp.schema_errors(ssd, "SystemStructureDescription.xsd") == []
    assert ssp.schema_errors(ssv, "SystemStructureParameterValues.xsd") == []
    from fmpy.ssp.ssd import read_ssd, read_ssv
    fm = read_ssd(str(exp.path))
    assert [c.name for c in fm.system.elements] == ["plant", "controller", "saturation", "signals"]
    assert len(read_ssv(str(exp.path), resource=ssp.SSV_FILE).parameters) > 20
    for inst, path in osp_exp.sources.items():
        assert fmus[f"resources/{path.name}"] == path.read_bytes()
    for text in (ssd.decode(), ssv.decode(), json.dumps(manifest)):
        assert str(ROOT) not in text and str(tmp_path) not in text and str(fmu_dir) not in text
    root = ET.fromstring(ssd)
    conns = [(c.get("startElement"), c.get("startConnector"), c.get("endElement"), c.get("endConnector"))
             for c in root.iterfind("ssd:System/ssd:Connections/ssd:Connection", NS)]
    assert conns == [(c.source, c.output, c.target, c.input) for c in system.connections()]
    de = root.find("ssd:DefaultExperiment", NS)
    assert (de.get("startTime"), de.get("stopTime")) == ("0.0", "4.0")
    assert de.find(".//osp:FixedStepAlgorithm", NS).get("baseStepSize") == "0.1"
    assert root.find("ssd:System//oms:FixedStepMaster", NS).get("stepSize") == "0.1"
    # The initial values are the OSP export's (every String here differs from its FMU default).
    osp_root = ET.parse(osp_exp.system_file).getroot()
    ons = "{http://opensimulationplatform.com/MSMI/OSPSystemStructure}"
    from_osp = {f"{s.get('name')}.{iv.get('variable')}": (iv[0].tag[len(ons):], iv[0].get("value"))
                for s in osp_root.iter(f"{ons}Simulator") for iv in s.iter(f"{ons}InitialValue")}
    from_ssv = {p.get("name"): (p[0].tag.rpartition("}")[2], p[0].get("value"))
                for p in ET.fromstring(ssv).iterfind("ssv:Parameters/ssv:Parameter", NS)}
    assert from_ssv == from_osp and from_ssv["controller.delay_steps"] == ("Integer", "2")
    assert set(exp.strings) == {"signals.setpoints", "controller.eps_sign"}
    assert manifest["overrides"] == {"plant": pover, "controller": cover}


def test_export_is_reproducible_and_replaces_a_file_only_with_force(tmp_path, fmu_dir):
    sc = paper_scenario(1)
    a = ssp.export_ssp(sc, "proposed", tmp_path / "a.ssp", fmu_dir=fmu_dir)
    ssp.export_ssp(sc, "proposed", tmp_path / "b.ssp", fmu_dir=fmu_dir)
    assert a.path.read_bytes() == (tmp_path / "b.ssp").read_bytes()
    assert a.strings == ()            # Scenario 1's schedule is ScenarioSignals' default: not bound
    with pytest.raises(UsageError, match="exists"):
        ssp.export_ssp(sc, "comparison2", a.path, fmu_dir=fmu_dir)
    ssp.export_ssp(sc, "comparison2", a.path, fmu_dir=fmu_dir, force=True)
    assert ssp.read_ssp(a.path).components["controller"] == "resources/ObserverAuxController.fmu"
    with pytest.raises(UsageError, match="is a directory"):
        ssp.export_ssp(sc, "proposed", tmp_path, fmu_dir=fmu_dir, force=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.ssp", "b.ssp"]    # no temporary left


# --------------------------------------------------------------------------- the project's host

def test_project_host_reproduces_the_jacobi_run_bit_for_bit(tmp_path, fmu_dir):
    sc = paper_scenario(1)
    exp = ssp.export_ssp(sc, "comparison1", tmp_path / "s1.ssp", fmu_dir=fmu_dir)
    got = run_ssp(exp.path)
    ref = master.simulate(sc, "comparison1", algorithm="jacobi", fmu_dir=fmu_dir)
    assert got.names == ref.names and got.algorithm == "jacobi" and got.scenario == sc
    assert np.array_equal(got.data, ref.data)
    assert got.controller == "comparison1" and set(got.fmus) == {"plant", "controller", "saturation", "signals"}
    assert got.parameters["controller"]["delay_steps"] == 2 and got.parameters["saturation"] == {"torque_limit": 15.0}
    assert got.fmus["plant"].path == f"{exp.path}!resources/AuvPlant.fmu"


@pytest.mark.parametrize("controller", list(CONTROLLERS))
def test_project_host_runs_an_odd_system_as_the_core(tmp_path, fmu_dir, controller):
    sc = odd_scenario(60)
    pover = {"u0": 1.4}
    cover = {"rate_filter_time": 0.3} if controller != "comparison1" else {"K2_y": 50.0}
    exp = ssp.export_ssp(sc, controller, tmp_path / "odd.ssp", cover, pover, fmu_dir)
    got = run_ssp(exp.path)
    ref = simulate(sc, controller, cover, pover, algorithm="jacobi")
    assert got.scenario == replace(sc, description="") and got.names == tuple(column_names(controller))
    assert np.array_equal(got.data, np.column_stack([np.asarray(ref[n]) for n in got.names]))
    assert got.overrides == {"plant": pover, "controller": dict(cover, delay_steps=2, predictor_torque_limit=4.0)}


def test_an_fmu_error_in_the_archive_is_one_line(tmp_path, fmu_dir):
    exp = ssp.export_ssp(odd_scenario(10), "proposed", tmp_path / "odd.ssp", fmu_dir=fmu_dir)
    bad = tmp_path / "bad.ssp"
    with zipfile.ZipFile(exp.path) as src, zipfile.ZipFile(bad, "w") as dst:
        for name in src.namelist():
            data = src.read(name)
            if name == ssp.SSV_FILE:
                data = re.sub(rb'(name="controller.delay_steps">\s*<ssv:Integer value=)"2"', rb'\1"-1"', data)
                assert b'"-1"' in data
            dst.writestr(name, data)
    with pytest.raises(SimulationError) as info:
        run_ssp(bad)
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith("controller: fmi2DoStep at t = 0") \
        and "returned Discard" in msg and "invalid parameter delay_steps = -1" in msg, msg
    assert info.value.partial is None      # it failed at the first step: no row was complete


def test_run_system_ssp_writes_the_jacobi_runs_csv(tmp_path, fmu_dir):
    (tmp_path / "short.toml").write_text(
        'name = "short"\nstop_time = 20.0\nstep = 0.1\ntorque_limit = 15.0\n'
        '[[setpoint]]\nuntil = 20.0\ntheta_d_deg = 90.0\npsi_d_deg = 0.0\n'
        '[disturbance]\nomega_over_pi = 0.02\nsin_amp = [-0.1, 0.2, -0.2]\ncos_amp = [0.2, -0.3, 0.1]\n')
    common = ("--fmu-dir", str(fmu_dir), "--no-build")
    out = _cli("export-ssp", "short.toml", "--controller", "comparison2", "--out", "s.ssp", *common, cwd=tmp_path)
    assert out.returncode == 0 and "s.ssp" in out.stdout, out.stderr
    ran = _cli("run", "s.ssp", "--out", "via_ssp", "--no-progress", cwd=tmp_path)
    assert ran.returncode == 0, ran.stderr
    assert "short / comparison2 (ssp, jacobi): 200 steps of 0.1 s" in ran.stdout
    jac = _cli("run", "short.toml", "--controller", "comparison2", "--algorithm", "jacobi", "--out", "via_fmpy",
               "--no-progress", *common, cwd=tmp_path)
    assert jac.returncode == 0, jac.stderr
    a, b = (tmp_path / d / "short" / "comparison2.csv" for d in ("via_ssp", "via_fmpy"))
    assert a.read_bytes() == b.read_bytes()
    meta = json.loads((tmp_path / "via_ssp" / "short" / "comparison2.json").read_text())
    assert meta["algorithm"] == "jacobi" and meta["fmus"]["controller"]["path"].endswith(
        "s.ssp!resources/ObserverAuxController.fmu")
    assert results.read_csv(a)["time"][-1] == 20.0


# --------------------------------------------------------------------------- bad input

def test_bad_archives_and_an_existing_output_are_one_line_and_exit_2(tmp_path, fmu_dir):
    good = ssp.export_ssp(odd_scenario(10), "proposed", tmp_path / "good.ssp", fmu_dir=fmu_dir).path
    (tmp_path / "text.ssp").write_text("not a zip\n")
    with zipfile.ZipFile(tmp_path / "nossd.ssp", "w") as zf:
        zf.writestr("resources/AuvPlant.fmu", b"x")
    with zipfile.ZipFile(good) as src, zipfile.ZipFile(tmp_path / "nofmu.ssp", "w") as dst:
        for name in src.namelist():
            if name != "resources/TorqueSaturation.fmu":
                dst.writestr(name, src.read(name))
    with zipfile.ZipFile(good) as src, zipfile.ZipFile(tmp_path / "invalid.ssp", "w") as dst:
        for name in src.namelist():
            data = src.read(name)
            dst.writestr(name, data.replace(b'kind="input"', b'kind="sideways"', 1) if name == ssp.SSD_FILE else data)
    cases = {
        "text.ssp": "error: text.ssp: not an SSP archive (not a zip file)",
        "nossd.ssp": "error: nossd.ssp: not an SSP archive: it has no SystemStructure.ssd",
        "nofmu.ssp": "error: nofmu.ssp: component 'saturation' names resources/TorqueSaturation.fmu, "
                     "which is not in the archive",
        "invalid.ssp": "error: invalid.ssp: SystemStructure.ssd is not valid SSP 1.0: line ",
        "absent.ssp": "error: absent.ssp: no such file",
    }
    for name, line in cases.items():
        proc = _cli("run", name, "--no-progress", cwd=tmp_path)
        assert proc.returncode == 2 and proc.stdout == "", (name, proc.stdout, proc.stderr)
        assert proc.stderr.count("\n") == 1 and proc.stderr.startswith(line), (name, proc.stderr)
    again = _cli("export-ssp", "scenario1", "--out", "good.ssp", "--fmu-dir", str(fmu_dir), "--no-build",
                 cwd=tmp_path)
    assert again.returncode == 2 and again.stderr == "error: good.ssp: exists (--force replaces it)\n"
    assert not (tmp_path / "results").exists()


# --------------------------------------------------------------------------- fmpy's SSP simulator

_FMPY_SSP = r'''
import json, sys, time
import numpy as np
from fmpy.ssp.simulation import simulate_ssp
from fmpy.ssp.ssd import read_ssv
path, start, stop, h, out = sys.argv[1], float(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4]), sys.argv[5]
t0 = time.perf_counter()
res = simulate_ssp(path, start_time=start, stop_time=stop, step_size=h,
                   parameter_set=read_ssv(path, resource="resources/SystemStructure.ssv"))
np.save(out, res)
print(json.dumps({"rows": len(res), "wall_s": time.perf_counter() - t0}))
'''


def _fmpy_ssp(path: Path, start: float, stop: float, h: float, out: Path) -> np.ndarray:
    """fmpy's simulate_ssp in a fresh interpreter (``-I``: the FMUs run their embedded code; fmpy
    removes their unpack directories, which must not leave this process's module cache stale)."""
    proc = subprocess.run([sys.executable, "-I", "-c", _FMPY_SSP, str(path), repr(start), repr(stop), repr(h),
                           str(out)], capture_output=True, text=True, timeout=1800, cwd=out.parent)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return np.load(out)


def _as_rows(res: np.ndarray, controller: str, rows: int) -> np.ndarray:
    """fmpy's rows as the runner's columns: row i of a run started at -h is sample i."""
    names = column_names(controller)
    reals: dict = {}
    for col in res.dtype.names[1:]:
        inst, _, var = col.partition(".")
        reals.setdefault(inst, []).append(var)
    samples = {(inst, var): res[f"{inst}.{var}"] for inst, vs in reals.items() for var in vs}
    return system.columns_from_samples(names, system.column_sources(names, reals), samples,
                                       res["time"][1:rows + 1])


def test_fmpy_ssp_simulator_agrees_with_the_jacobi_run_to_1e9(tmp_path, fmu_dir):
    sc = paper_scenario(1)
    exp = ssp.export_ssp(sc, "comparison1", tmp_path / "s1.ssp", fmu_dir=fmu_dir)
    res = _fmpy_ssp(exp.path, -sc.step, sc.stop_time + sc.step / 2, sc.step, tmp_path / "fmpy.npy")
    assert len(res) == sc.steps + 2 and res["time"][0] == -0.1 and res["time"][1] == 0.0
    # The priming row (t = -h): the controller kept its initial outputs, the plant its state.
    assert res["controller.tau_y_cmd"][0] == 0.0 and res["controller.alpha"][0] == 0.15
    assert res["plant.R11"][0] == 1.0 and res["signals.tau_d_y"][0] == sc.disturbance(0.0)[1]
    got = _as_rows(res, "comparison1", sc.steps + 1)
    ref = simulate(sc, "comparison1", algorithm="jacobi")
    want = np.column_stack([np.asarray(ref[n]) for n in column_names("comparison1")])
    dev = np.abs(got - want)
    worst = np.unravel_index(np.argmax(dev), dev.shape)
    print(f"\nfmpy simulate_ssp vs the project's Jacobi run, Scenario 1, comparison1, {len(got)} rows from "
          f"t = 0: max |diff| = {dev.max():.3g} ({column_names('comparison1')[worst[1]]} at row {worst[0]}); "
          f"time {dev[:, 0].max():.3g}; first row with any diff {int(np.argmax(dev.max(axis=1) > 0))}")
    assert dev.max() <= 1e-9
    assert 0 < dev[:, 0].max()        # the accumulated time did drift, and the FMUs accepted it


def test_fmpy_ssp_simulator_started_at_0_runs_one_step_behind(tmp_path, fmu_dir):
    """Started at 0 (the default), the controller primes at t = 0 instead of being rejected."""
    sc = replace(paper_scenario(1), stop_time=2.0)
    exp = ssp.export_ssp(sc, "proposed", tmp_path / "s.ssp", fmu_dir=fmu_dir)
    res = _fmpy_ssp(exp.path, 0.0, sc.stop_time, sc.step, tmp_path / "fmpy0.npy")
    assert len(res) == 20 and res["controller.tau_y_cmd"][0] == 0.0 and res["controller.tau_y_cmd"][1] != 0.0
    assert all(np.all(np.isfinite(res[c])) for c in res.dtype.names)
