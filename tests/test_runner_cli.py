"""The runner's command line, result files and master, through ``python -m runner`` subprocesses.

The master is exercised on small stand-in FMUs built here from the core (same variables as the
contract, wrapping ``auvtf`` directly), so these tests do not depend on the project's FMU
scripts; they run in subprocesses because pythonfmu FMUs share the host's module cache and the
stand-ins carry the real FMUs' model names.
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Tuple

import numpy as np
import pytest

from auvtf.closed_loop import column_names
from auvtf.closed_loop import simulate as simulate_in_process
from runner.cosim import results
from runner.common.errors import ResultFileError
from runner.cosim.scenarios import loads

ROOT = Path(__file__).resolve().parents[1]

SHORT = """
name = "short"
description = "3 s at scenario 2's setpoint, with the paper's disturbance"
stop_time = 3.0
step = 0.1
torque_limit = 15.0
theta0_deg = 5.0

[[setpoint]]
until = 1.5
theta_d_deg = 75.0
psi_d_deg = 0.0

[[setpoint]]
until = 3.0
theta_d_deg = -75.0
psi_d_deg = 10.0

[disturbance]
omega_over_pi = 0.02
sin_amp = [-0.1, 0.2, -0.2]
cos_amp = [0.2, -0.3, 0.1]
"""

_PARAM = '''
def _param(f):
    d = f.default
    if type(d) is int:
        return Parameter(f.name, None, f.metadata["description"], d, type="Integer")
    return Parameter(f.name, "1" if isinstance(d, float) else None, f.metadata["description"], d)
'''

STANDIN_PLANT = '''
from dataclasses import fields
from auvtf_fmi import FmuBase, Input, Output, Parameter
from auvtf import plant as pm
''' + _PARAM + '''
class AuvPlant(FmuBase):
    description = "test stand-in for the plant FMU"
    VARIABLES = (tuple(Input(s.name, s.unit, s.description) for s in pm.INPUTS)
                 + tuple(Output(s.name, s.unit, s.description, initial="calculated") for s in pm.OUTPUTS)
                 + tuple(_param(f) for f in fields(pm.PlantParams))
                 + tuple(Parameter(n, "rad/s" if n.startswith("omega") else "rad", n, 0.0)
                         for n in ("phi0", "theta0", "psi0", "omega_x0", "omega_y0", "omega_z0")))

    def on_initialize(self):
        p = self.params()
        pp = pm.PlantParams(**{f.name: p[f.name] for f in fields(pm.PlantParams)})
        st = pm.initial_state(p["phi0"], p["theta0"], p["psi0"],
                              (p["omega_x0"], p["omega_y0"], p["omega_z0"]), roll_mode=pp.roll_mode)
        self.model = pm.Remus100Attitude(pp, st)
        self.set_outputs(list(self.model.outputs().values()))

    def on_step(self, t, h):
        u = self.inputs()
        self.model.step(h, (u[0], u[1]), (u[2], u[3], u[4]))
        return list(self.model.outputs().values())
'''

STANDIN_CONTROLLER = '''
from dataclasses import fields
from auvtf_fmi import FmuBase, Input, Output, Parameter
from auvtf import controller as cm
from auvtf.proposed import ProposedParams, TransverseFuzzyController as Core
''' + _PARAM + '''
FAIL_AT = {fail_at}

class TransverseFuzzyController(FmuBase):
    description = "test stand-in for the proposed controller FMU"
    VARIABLES = (tuple(Input(s.name, s.unit, s.description) for s in cm.INPUTS)
                 + tuple(Output(s.name, s.unit, s.description) for s in Core.outputs_signals)
                 + tuple(_param(f) for f in fields(ProposedParams)))

    def on_initialize(self):
        p = self.params()
        self.core = Core(ProposedParams(**{{f.name: p[f.name] for f in fields(ProposedParams)}}))
        self.set_outputs(list(self.core.output_values()))

    def on_step(self, t, h):
        if FAIL_AT is not None and t >= FAIL_AT:
            raise RuntimeError("injected failure")
        u = self.inputs()
        R = ((u[0], u[1], u[2]), (u[3], u[4], u[5]), (u[6], u[7], u[8]))
        self.core.step(t, R, (u[9], u[10], u[11]), u[12], u[13], (u[14], u[15]), h)
        return list(self.core.output_values())
'''


FATAL_CONTROLLER = '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Real
from auvtf import controller as cm
from auvtf.proposed import TransverseFuzzyController as Core


class TransverseFuzzyController(Fmi2Slave):
    """Plain pythonfmu: the exception escapes to the wrapper, which returns fmi2Fatal."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for s in cm.INPUTS + Core.outputs_signals:
            setattr(self, s.name, 0.0)
            causality = Fmi2Causality.input if s in cm.INPUTS else Fmi2Causality.output
            self.register_variable(Real(s.name, causality=causality))

    def do_step(self, t, h):
        if t >= 0.5:
            raise RuntimeError("fatal on purpose")
        return True
'''


def _build_standins(src: Path, out: Path, fail_at) -> Path:
    import build_fmu
    src.mkdir(parents=True, exist_ok=True)
    (src / "AuvPlant.py").write_text(STANDIN_PLANT)
    (src / "TransverseFuzzyController.py").write_text(STANDIN_CONTROLLER.format(fail_at=fail_at))
    for name in ("AuvPlant", "TransverseFuzzyController"):
        build_fmu.build_fmu(src / f"{name}.py", out, log=None)
    return out


@pytest.fixture(scope="session")
def standin_fmus(tmp_path_factory) -> Path:
    """Stand-in plant and controller FMUs (exact wrappers of the core)."""
    d = tmp_path_factory.mktemp("standin")
    return _build_standins(d / "src", d / "fmu", None)


@pytest.fixture(scope="session")
def failing_fmus(tmp_path_factory) -> Path:
    """Stand-ins whose controller's doStep fails from t = 1 s on."""
    d = tmp_path_factory.mktemp("failing")
    return _build_standins(d / "src", d / "fmu", 1.0)


@pytest.fixture(scope="session")
def fatal_fmus(tmp_path_factory, standin_fmus) -> Path:
    """The stand-in plant and a controller whose doStep returns fmi2Fatal from t = 0.5 s on."""
    import shutil

    import build_fmu
    d = tmp_path_factory.mktemp("fatal")
    (d / "TransverseFuzzyController.py").write_text(FATAL_CONTROLLER)
    build_fmu.build_fmu(d / "TransverseFuzzyController.py", d / "fmu", packages=(build_fmu.SRC / "auvtf",),
                        options={}, log=None)
    shutil.copy(standin_fmus / "AuvPlant.fmu", d / "fmu")
    return d / "fmu"


def runner(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    """``python -m runner ARGS`` with the repository's packages importable."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT / "fmu_src"), str(ROOT)]))
    return subprocess.run([sys.executable, "-m", "runner", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=600)


def assert_usage_error(proc: subprocess.CompletedProcess, *parts: str) -> None:
    lines = proc.stderr.splitlines()
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    assert "Traceback" not in proc.stderr
    for part in parts:
        assert part in lines[0], lines[0]


# --------------------------------------------------------------------------- user errors

def test_unknown_scenario(tmp_path):
    assert_usage_error(runner("run", "scenario7", cwd=tmp_path), "unknown scenario 'scenario7'",
                       "scenario1, scenario1_6dof, scenario1_eps005, scenario1_fine, scenario2, scenario2_6dof, "
                       "scenario2_eps005, scenario2_fine")


def test_scenario_file_not_found(tmp_path):
    assert_usage_error(runner("run", "missing.toml", cwd=tmp_path), "scenario file not found")


def test_unknown_key(tmp_path):
    (tmp_path / "s.toml").write_text(SHORT.replace("step = 0.1", "step = 0.1\nstepsize = 0.1"))
    assert_usage_error(runner("run", "s.toml", cwd=tmp_path), "s.toml", "[top level]",
                       "unknown key 'stepsize'")


def test_wrong_type(tmp_path):
    (tmp_path / "s.toml").write_text(SHORT.replace("torque_limit = 15.0", 'torque_limit = "15"'))
    assert_usage_error(runner("run", "s.toml", cwd=tmp_path), "key 'torque_limit'",
                       "expected a number", "got string '15'")


def test_unknown_parameter_in_file(tmp_path):
    (tmp_path / "s.toml").write_text(SHORT + "\n[controller]\nkappa = 1.0\n")
    assert_usage_error(runner("run", "s.toml", cwd=tmp_path), "[controller]", "unknown parameter 'kappa'")


@pytest.mark.parametrize("assignment, part", [
    ("controller.nope=1", "unknown parameter 'nope'"),
    ("nope=1", "unknown parameter 'nope'"),
    ("plant.eps=0.1", "unknown parameter 'eps'"),
    ("controller.eps=small", "expected a number"),
    ("controller.fls_seed=2.5", "expected an integer"),
    ("controller.eps", "expected NAME=VALUE"),
    ("controller.eps=-1", "invalid parameter eps"),
    ("controller.delay_steps=-1", "invalid parameter delay_steps"),
    ("controller.delay_steps=1.5", "expected an integer"),
    ("controller.eps_sign=up", "invalid parameter eps_sign"),
])
def test_bad_set(tmp_path, assignment, part):
    proc = runner("run", "scenario1", "--set", assignment, "--no-build",
                  "--fmu-dir", str(tmp_path), cwd=tmp_path)
    assert_usage_error(proc, part)


def test_bad_choices_are_one_line(tmp_path):
    assert_usage_error(runner("run", "scenario1", "--controller", "pid", cwd=tmp_path), "invalid choice")
    assert_usage_error(runner("run", "scenario1", "--algorithm", "newton", cwd=tmp_path), "invalid choice")
    assert_usage_error(runner("frobnicate", cwd=tmp_path), "invalid choice")


def test_unwritable_out_fails_before_running(tmp_path):
    (tmp_path / "file").write_text("not a directory")
    proc = runner("run", "scenario1", "--no-build", "--fmu-dir", str(tmp_path / "none"),
                  "--out", str(tmp_path / "file" / "res"), cwd=tmp_path)
    assert_usage_error(proc, "cannot write the results", "not a writable directory")


def test_missing_fmu(tmp_path):
    proc = runner("run", "scenario1", "--no-build", "--fmu-dir", str(tmp_path / "none"), cwd=tmp_path)
    assert_usage_error(proc, "FMU not found", "AuvPlant.fmu")


# --------------------------------------------------------------------------- result files

def _tricky_data() -> np.ndarray:
    rng = np.random.default_rng(3)
    data = rng.standard_normal((50, 4)) * 10.0 ** rng.integers(-300, 300, (50, 4))
    data[0] = [0.0, -0.0, 1.0 / 3.0, 5e-324]
    data[1] = [math.pi, -1e308, 2.0 ** -1074, 0.1 + 0.2]
    data[:, 0] = np.arange(50) * 0.1
    return data


def test_csv_round_trip_is_exact(tmp_path):
    names = ["time", "plant.a", "controller.b", "runner.c"]
    data = _tricky_data()
    path = tmp_path / "r.csv"
    results.write_csv(path, names, data)
    back = results.read_csv(path)
    assert list(back) == names
    for i, name in enumerate(names):
        assert back[name].tobytes() == data[:, i].tobytes(), name  # bit for bit, incl. -0.0


def test_write_is_atomic(tmp_path, monkeypatch):
    names = ["time", "x"]
    path = tmp_path / "out" / "r.csv"
    results.write_csv(path, names, np.array([[0.0, 1.0], [0.1, 2.0]]))
    before = path.read_bytes()

    from runner.common import files

    class HalfWritten:                          # the disk fills up halfway through the file
        def __init__(self, f):
            self.f = f

        def write(self, data):
            self.f.write(data[: len(data) // 2])
            self.f.flush()
            raise OSError("disk full (simulated)")

        def __getattr__(self, name):
            return getattr(self.f, name)

    real_init = files.AtomicFile.__init__

    def crash_midway(self, path, binary=False):
        real_init(self, path, binary)
        self.file = HalfWritten(self.file)

    monkeypatch.setattr(files.AtomicFile, "__init__", crash_midway)
    big = np.column_stack([np.arange(1000) * 0.1, np.arange(1000.0)])
    with pytest.raises(OSError, match="simulated"):
        results.write_csv(path, names, big)
    assert path.read_bytes() == before                      # the old file is untouched
    with pytest.raises(OSError, match="simulated"):
        results.write_csv(tmp_path / "out" / "new.csv", names, big)
    assert not (tmp_path / "out" / "new.csv").exists()      # no half-written new file
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["r.csv"]  # no temp files left


@pytest.mark.parametrize("content, part", [
    ("", "empty file"),
    ("time,x\n", "no data rows"),
    ("time,x\n0.0,1.0\n0.1\n", "line 3: 1 fields, expected 2"),
    ("time,x\n0.0,one\n", "line 2: 'one' is not a number"),
    ("t,x\n0.0,1.0\n", "first column must be 'time'"),
    ("time,x,x\n0,1,2\n", "duplicate column 'x'"),
    ("time,x\n0.0,1.0\n\n", "line 3: empty line"),
])
def test_read_csv_rejects_malformed(tmp_path, content, part):
    path = tmp_path / "bad.csv"
    path.write_text(content)
    with pytest.raises(ResultFileError, match=part):
        results.read_csv(path)


def test_read_csv_missing_and_binary(tmp_path):
    with pytest.raises(ResultFileError, match="cannot read"):
        results.read_csv(tmp_path / "nope.csv")
    (tmp_path / "bin.csv").write_bytes(b"time,x\n\xff\xfe\n")
    with pytest.raises(ResultFileError, match="not a text"):
        results.read_csv(tmp_path / "bin.csv")


# --------------------------------------------------------------------------- co-simulation

@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_run_matches_in_process_reference(tmp_path, standin_fmus, algorithm):
    (tmp_path / "short.toml").write_text(SHORT)
    proc = runner("run", "short.toml", "--no-build", "--fmu-dir", str(standin_fmus),
                  "--algorithm", algorithm, "--set", "controller.k3=25", "--set", "u0=1.4",
                  "--out", "res", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""                                 # no progress bar: not a TTY
    assert "final attitude error" in proc.stdout and "time in saturation" in proc.stdout
    csv = tmp_path / "res" / "short" / "proposed.csv"
    got = results.read_csv(csv)
    assert list(got) == column_names("proposed")
    ref = simulate_in_process(loads(SHORT).scenario, "proposed", {"k3": 25.0}, {"u0": 1.4}, algorithm)
    for name in ref:
        assert np.array_equal(got[name], np.asarray(ref[name])), name
    meta = json.loads((tmp_path / "res" / "short" / "proposed.json").read_text())
    assert meta["algorithm"] == algorithm and meta["steps"] == 30 and meta["controller"] == "proposed"
    assert meta["scenario"]["name"] == "short"
    assert meta["overrides"] == {"plant": {"u0": 1.4}, "controller": {"k3": 25.0}}
    assert meta["parameters"]["controller"]["k3"] == 25.0
    assert meta["parameters"]["plant"]["theta0"] == math.radians(5.0)
    assert meta["parameters"]["controller"]["fls_inputs"] == "gravity"
    assert meta["parameters"]["controller"]["fls_seed"] == 1
    for inst in ("plant", "controller"):
        assert len(meta["fmus"][inst]["sha256"]) == 64 and meta["fmus"][inst]["guid"]
    assert set(meta["versions"]) == {"auvtf", "fmpy", "pythonfmu", "numpy", "python"}
    assert meta["wall_time_s"] > 0


def test_progress_bar_when_forced(tmp_path, standin_fmus):
    (tmp_path / "short.toml").write_text(SHORT)
    proc = runner("run", "short.toml", "--no-build", "--fmu-dir", str(standin_fmus), "--progress",
                  "--out", "res", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.endswith("] 100% 31/31 steps\n")
    assert proc.stderr.count("\r") <= 101


def test_fmu_failure_is_one_line_exit_1(tmp_path, failing_fmus):
    (tmp_path / "short.toml").write_text(SHORT)
    proc = runner("run", "short.toml", "--no-build", "--fmu-dir", str(failing_fmus),
                  "--out", "res", cwd=tmp_path)
    lines = proc.stderr.splitlines()
    assert proc.returncode == 1, proc.stderr
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert lines[0].startswith("error: controller: fmi2DoStep at t = 1.0 returned Discard")
    assert "injected failure" in lines[0]
    # Nothing under the final names; the rows before t = 1.0 are kept, marked partial (issue #5).
    assert not (tmp_path / "res" / "short" / "proposed.csv").exists()
    assert not (tmp_path / "res" / "short" / "proposed.json").exists()
    assert (tmp_path / "res" / "short" / "proposed.partial.csv").is_file()


def test_fatal_status_is_one_line_exit_1(tmp_path, fatal_fmus):
    (tmp_path / "short.toml").write_text(SHORT)
    proc = runner("run", "short.toml", "--no-build", "--fmu-dir", str(fatal_fmus), cwd=tmp_path)
    lines = proc.stderr.splitlines()
    assert proc.returncode == 1, proc.stderr                # not a crash of the host
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("error: controller: fmi2DoStep at t = 0.5 returned Fatal")
    assert "fatal on purpose" in lines[0]


MODULE_CACHE_CHECK = """
import sys
from pathlib import Path
import pytest
from runner.common.errors import UsageError
from runner.cosim.master import simulate
from runner.cosim.scenarios import loads
sc = loads(sys.argv[3]).scenario
simulate(sc, fmu_dir=Path(sys.argv[1]))
simulate(sc, fmu_dir=Path(sys.argv[1]))          # the same FMUs again: fine
with pytest.raises(UsageError, match="differs from the 'TransverseFuzzyController' this process"):
    simulate(sc, fmu_dir=Path(sys.argv[2]))      # another build under the same module name
print("ok")
"""


def test_module_cache_conflict_is_refused(tmp_path, standin_fmus, failing_fmus):
    """A second, different FMU build with the same script name cannot run in the same process."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT / "fmu_src"), str(ROOT)]))
    proc = subprocess.run([sys.executable, "-c", MODULE_CACHE_CHECK, str(standin_fmus),
                           str(failing_fmus), SHORT], cwd=tmp_path, env=env, capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stderr


MASTER_API_CHECK = """
import sys
from pathlib import Path
import pytest
from auvtf.closed_loop import column_names
from runner.common.errors import UsageError
from runner.cosim.master import simulate
from runner.cosim.scenarios import loads
sc = loads(sys.argv[2]).scenario
d = Path(sys.argv[1])
with pytest.raises(UsageError, match="set from the scenario's initial state"):
    simulate(sc, plant_params={"theta0": 0.1}, fmu_dir=d)
with pytest.raises(UsageError, match="unknown parameter 'epss'.*did you mean 'eps'"):
    simulate(sc, controller_params={"epss": 0.1}, fmu_dir=d)
with pytest.raises(UsageError, match="unknown algorithm"):
    simulate(sc, algorithm="euler", fmu_dir=d)
with pytest.raises(UsageError, match="unknown controller"):
    simulate(sc, controller="pid", fmu_dir=d)
calls = []
res = simulate(sc, fmu_dir=d, progress=lambda k, n: calls.append((k, n)))
assert calls[-1] == (31, 31) and len(calls) <= 101, calls
assert res.names == tuple(column_names("proposed")) and res.data.shape == (31, len(res.names))
assert res.column("time")[-1] == sc.time(30)
assert res.steps == 30 and res.log == []
print("ok")
"""


def test_master_api(tmp_path, standin_fmus):
    """The master's Python API (in a fresh interpreter: the stand-ins carry the real FMU names)."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT / "fmu_src"), str(ROOT)]))
    proc = subprocess.run([sys.executable, "-c", MASTER_API_CHECK, str(standin_fmus), SHORT],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stderr


def test_info_lists_scenarios_controllers_and_fmus(tmp_path, standin_fmus):
    proc = runner("info", "--fmu-dir", str(standin_fmus), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    for part in ("scenario1", "scenario2", "hold a vertical dive", "proposed",
                 "TransverseFuzzyController.fmu", "AuvPlant.fmu  guid", "tau_y_cmd", "output", "N.m"):
        assert part in out, part


# --------------------------------------------------------------------------- 6-DOF plant parameters

#: The project's FMUs (``tests/conftest.py`` brings them up to date at the session's start).
PROJECT_FMUS = ROOT / "build" / "fmu"


def _six_dof_run(tmp_path: Path, out: str, *sets: str) -> Tuple[dict, np.ndarray]:
    args = [a for s in sets for a in ("--set", s)]
    proc = runner("run", "scenario1_6dof", "--stop-time", "5", "--no-build", "--fmu-dir", str(PROJECT_FMUS),
                  "--out", out, *args, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    meta = json.loads((tmp_path / out / "scenario1_6dof" / "proposed.json").read_text())
    columns = results.read_csv(tmp_path / out / "scenario1_6dof" / "proposed.csv")
    return meta, np.column_stack([columns[k] for k in ("plant.x", "plant.y", "plant.z", "plant.R31")])


def test_set_a_6dof_coefficient_changes_the_run(tmp_path):
    base, rows = _six_dof_run(tmp_path, "base")
    meta, changed = _six_dof_run(tmp_path, "zg", "plant.z_g=0.03", "plant.Y_vv=-100")
    assert base["parameters"]["plant"]["z_g"] == 0.0196 and base["parameters"]["plant"]["model"] == "6dof"
    assert meta["overrides"]["plant"] == {"model": "6dof", "roll_mode": "free", "z_g": 0.03, "Y_vv": -100.0}
    assert meta["parameters"]["plant"]["z_g"] == 0.03 and meta["parameters"]["plant"]["Y_vv"] == -100.0
    assert rows.shape == changed.shape and not np.array_equal(rows, changed)


def test_a_plant_table_with_a_6dof_coefficient_runs(tmp_path):
    text = SHORT + '\n[plant]\nmodel = "6dof"\nz_g = 0.03\n'
    (tmp_path / "s6.toml").write_text(text)
    proc = runner("run", "s6.toml", "--no-build", "--fmu-dir", str(PROJECT_FMUS), "--out", "res", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    meta = json.loads((tmp_path / "res" / "short" / "proposed.json").read_text())
    assert meta["parameters"]["plant"]["z_g"] == 0.03 and meta["parameters"]["plant"]["model"] == "6dof"


@pytest.mark.parametrize("scenario, assignment, part", [
    ("scenario1", "plant.z_g=0.03",
     "plant: parameter 'z_g' belongs to the 6dof plant model, but model = 'attitude' "
     "(set model = '6dof' to use it, or leave 'z_g' out)"),
    ("scenario1_6dof", "plant.Jx=0.3", "plant: parameter 'Jx' belongs to the attitude plant model, but model = '6dof'"),
    ("scenario1_6dof", "plant.roll_mode=locked",
     "plant: parameter 'roll_mode' = 'locked' belongs to the attitude plant model, but model = '6dof' "
     "(its roll is always free"),
    ("scenario1_6dof", "plant.m=-1", "plant: invalid parameter m = -1.0: must be in (0, inf)"),
    ("scenario1_6dof", "plant.z_g=1", "plant: invalid 6dof coefficients: the mass matrix block of (u, w, q)"),
    ("scenario1_6dof", "plant.z_gg=1",
     "unknown parameter 'z_gg' for the plant (PlantParams, SixDofParams) (did you mean 'z_g'?)"),
])
def test_bad_6dof_set_is_one_line_exit_2(tmp_path, scenario, assignment, part):
    proc = runner("run", scenario, "--set", assignment, "--no-build", "--fmu-dir", str(tmp_path), cwd=tmp_path)
    assert_usage_error(proc, part)


def test_a_parameter_the_fmu_refuses_at_initialization_is_one_line_exit_1(tmp_path):
    """Past the runner's own checks (switched off here), the plant FMU's refusal at
    initialization is the error, not the controller's first step on the plant's unset outputs."""
    script = ("import sys\nfrom runner import cli\nfrom runner.cosim import master, params\n"
              "master.check_overrides = lambda target, ptype, overrides: dict(overrides)\n"
              "params.check_plant = lambda overrides, where='': None\n"
              "sys.exit(cli.main(sys.argv[1:]))\n")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT / "fmu_src"), str(ROOT)]))
    proc = subprocess.run([sys.executable, "-c", script, "run", "scenario1_6dof", "--set", "plant.m=-1",
                           "--stop-time", "1", "--no-build", "--fmu-dir", str(PROJECT_FMUS), "--out", "res"],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 1, proc.stderr
    assert proc.stderr.splitlines() == ["error: plant: initialization failed: invalid parameter m = -1.0: "
                                        "must be in (0, inf)"], proc.stderr
