"""``python -m runner validate`` and the committed references (tests/reference).

Fresh runs of both scenarios with all three controllers (through ``python -m runner run``, the
project's FMUs) must pass against the committed references; a 5 % change of one controller gain
and a signal shifted by one sample must fail (exit 1), with the deviation the report prints
checked against the one computed here, so a lenient comparison could not pass these tests;
unusable input (missing column, non-monotonic time, unreadable file, another time grid) exits 2.
The references are never regenerated here: after an intended change of the results, regenerate
them with ``python tests/reference/regenerate.py`` (tests/reference/README.md).
"""
from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Dict, List, Tuple

import numpy as np
import pytest
from fmpy.util import read_csv as fmpy_read_csv
from fmpy.cross_check import validate_result as cross_check_validate
from fmpy.util import read_ref_opt_file

from auvtf.closed_loop import column_names
from auvtf.registry import CONTROLLERS, controller_spec
from runner.cosim import results, scenarios
from runner.common.errors import UsageError
from runner.checks.validate import DEFAULT_ATOL, DEFAULT_RTOL, TIME_TOL, match_times

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = ROOT / "tests" / "reference"
PAIRS = [(s, c) for s in ("scenario1", "scenario2") for c in CONTROLLERS]
#: The gain changed by 5 % in the failing run, per controller (the first rate-error gain).
GAIN = {"proposed": "k3", "comparison1": "K2_y", "comparison2": "K_w"}


def runner(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    """``python -m runner ARGS`` with the repository's packages importable."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT / "fmu_src"), str(ROOT)]))
    return subprocess.run([sys.executable, "-m", "runner", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=900)


def ref_path(scenario: str, controller: str, suffix: str = "csv") -> Path:
    model = controller_spec(controller).fmu_name
    return REFERENCE / scenario / controller / f"{model}_ref.{suffix}"


def validate(result: Path, reference: Path, *extra: str, cwd: Path) -> subprocess.CompletedProcess:
    return runner("validate", str(result), "--reference", str(reference), *extra, cwd=cwd)


def assert_usage_error(proc: subprocess.CompletedProcess, *parts: str) -> None:
    lines = proc.stderr.splitlines()
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    assert "Traceback" not in proc.stderr
    for part in parts:
        assert part in lines[0], lines[0]


def report_rows(stdout: str) -> Dict[str, List[str]]:
    """Signal name -> the cells of its report line: max |dev|, at t, reference there, max dev/tol, status."""
    lines = stdout.splitlines()
    start = next(i for i, line in enumerate(lines) if line.split()[:3] == ["signal", "max", "|dev|"])
    rows = {}
    for line in lines[start + 1:]:
        if not line.strip():
            break
        cells = re.split(r"\s{2,}", line.strip())
        rows[cells[0]] = cells[1:]
    return rows


def write_columns(path: Path, cols: Dict[str, np.ndarray]) -> None:
    results.write_csv(path, list(cols), np.column_stack(list(cols.values())))


# --------------------------------------------------------------------------- fresh runs

@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> Dict[Tuple[str, str], Path]:
    """Fresh runs: the six (scenario, controller) pairs with the defaults, plus ("gain", controller)
    for scenario1 with one gain 5 % above the value the reference used."""
    out = tmp_path_factory.mktemp("fresh")
    build = runner("build", cwd=out)
    assert build.returncode == 0, build.stdout + build.stderr
    jobs: List[Tuple[Tuple[str, str], List[str]]] = []
    for s, c in PAIRS:
        jobs.append(((s, c), ["run", s, "--controller", c, "--out", str(out / "default")]))
    for c, gain in GAIN.items():
        used = json.loads(ref_path("scenario1", c, "json").read_text())["parameters"]["controller"][gain]
        jobs.append((("gain", c), ["run", "scenario1", "--controller", c, "--out", str(out / "gain"),
                                   "--set", f"controller.{gain}={used * 1.05!r}"]))

    def run(job: Tuple[Tuple[str, str], List[str]]) -> subprocess.CompletedProcess:
        return runner(*job[1], "--no-build", "--no-progress", cwd=out)

    paths = {}
    with ThreadPoolExecutor(max_workers=min(len(jobs), os.cpu_count() or 1)) as pool:
        for (key, _), proc in zip(jobs, pool.map(run, jobs)):
            assert proc.returncode == 0, proc.stdout + proc.stderr
            s, c = key
            sub, scenario = ("gain", "scenario1") if s == "gain" else ("default", s)
            paths[key] = results.result_paths(out / sub, scenario, c)[0]
    return paths


@pytest.mark.parametrize("scenario, controller", PAIRS)
def test_fresh_run_passes_against_the_committed_reference(tmp_path, runs, scenario, controller):
    ref = ref_path(scenario, controller)
    proc = validate(runs[scenario, controller], ref, cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    signals = [n for n in results.read_csv(ref) if n != "time"]
    rows = report_rows(proc.stdout)
    assert list(rows) == signals                      # every signal of the reference, in order
    assert all(r[4] == "ok" for r in rows.values())
    assert f"PASS: all {len(signals)} signals within the tolerance" in proc.stdout
    assert f"atol = {DEFAULT_ATOL:g}, rtol = {DEFAULT_RTOL:g}" in proc.stdout


@pytest.mark.filterwarnings("ignore::DeprecationWarning")       # fmpy.cross_check imports scipy.ndimage.filters
@pytest.mark.parametrize("controller", list(GAIN))
def test_five_percent_gain_change_fails(tmp_path, runs, controller):
    proc = validate(runs["gain", controller], ref_path("scenario1", controller), cwd=tmp_path)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    rows = report_rows(proc.stdout)
    assert rows["controller.tau_y_cmd"][4].startswith("FAIL")
    assert rows["runner.theta_d"][4] == "ok"          # the setpoint does not depend on the gain
    assert re.search(r"^FAIL: \d+ of \d+ signals outside the tolerance", proc.stdout, re.M)
    assert float(rows["controller.tau_y_cmd"][3]) > 1e3             # max |dev| / tol, as documented
    # fmpy's Cross-Check band check passes the same run (None: no problem, at most 10 % of the
    # samples outside its band).
    opts = read_ref_opt_file(str(ref_path("scenario1", controller, "opt")))
    assert cross_check_validate(fmpy_read_csv(str(runs["gain", controller])),
                                fmpy_read_csv(str(ref_path("scenario1", controller))),
                                opts["StartTime"], opts["StopTime"]) is None


@pytest.mark.parametrize("signal", ["plant.theta", "controller.tau_y_cmd"])
def test_signal_shifted_by_one_sample_fails(tmp_path, runs, signal):
    cols = results.read_csv(runs["scenario1", "proposed"])
    shifted = dict(cols)
    shifted[signal] = np.concatenate([cols[signal][:1], cols[signal][:-1]])   # one sample late
    path = tmp_path / "shifted.csv"
    write_columns(path, shifted)
    ref = ref_path("scenario1", "proposed")
    proc = validate(path, ref, cwd=tmp_path)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    rows = report_rows(proc.stdout)
    failed = [n for n, r in rows.items() if r[4] != "ok"]
    assert failed == [signal]
    # The deviation the report prints is the one-sample jump of the signal on the reference grid.
    t_ref = results.read_csv(ref)["time"]
    idx = match_times(cols["time"], t_ref)
    jump = np.abs(shifted[signal][idx] - cols[signal][idx])
    i = int(np.argmax(jump))
    assert jump[i] > 1e3 * (DEFAULT_ATOL + DEFAULT_RTOL * abs(cols[signal][idx][i]))
    assert rows[signal][0] == f"{jump[i]:.3g}"
    assert rows[signal][1] == f"{t_ref[i]:.3g}"
    assert f"FAIL: 1 of {len(rows)} signals outside the tolerance (worst {signal}" in proc.stdout
    # ... and a tolerance wider than that jump lets it pass: the options are honoured.
    loose = validate(path, ref, "--atol", repr(float(jump.max()) * 1.01), cwd=tmp_path)
    assert loose.returncode == 0, loose.stdout


def test_nan_in_the_result_fails(tmp_path, runs):
    cols = results.read_csv(runs["scenario1", "comparison1"])
    cols["plant.q0"] = cols["plant.q0"].copy()
    cols["plant.q0"][100] = np.nan                     # t = 10 s, on the reference grid
    path = tmp_path / "nan.csv"
    write_columns(path, cols)
    proc = validate(path, ref_path("scenario1", "comparison1"), cwd=tmp_path)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    row = report_rows(proc.stdout)["plant.q0"]
    assert row[0] == "nan" and row[1] == "10" and row[4].startswith("FAIL at 1 of")


# --------------------------------------------------------------------------- unusable input

def test_missing_column_exits_2(tmp_path, runs):
    cols = results.read_csv(runs["scenario2", "comparison2"])
    del cols["controller.alpha"]
    path = tmp_path / "missing.csv"
    write_columns(path, cols)
    assert_usage_error(validate(path, ref_path("scenario2", "comparison2"), cwd=tmp_path),
                       "missing column controller.alpha", str(path))


SMALL = "time,x,y\n0.0,1.0,2.0\n0.5,1.5,2.5\n1.0,2.0,3.0\n"


@pytest.mark.parametrize("content, part", [
    ("time,x,y\n0.0,1.0,2.0\n1.0,1.5,2.5\n0.5,2.0,3.0\n", "line 4: time is not strictly increasing "
                                                          "(t = 0.5 after t = 1.0)"),
    ("time,x,y\n0.0,1.0,2.0\n0.5,1.5,2.5\n0.5,2.0,3.0\n", "line 4: time is not strictly increasing"),
    ("time,x,y\n0.0,1.0,2.0\nnan,1.5,2.5\n1.0,2.0,3.0\n", "line 3: time nan is not finite"),
    ("time,x,y\n0.0,1.0,2.0\n0.5,1.5\n", "line 3: 2 fields, expected 3"),
    ("time,x,y\n0.0,1.0,oops\n", "line 2: 'oops' is not a number"),
    ("", "empty file"),
])
@pytest.mark.parametrize("role", ["result", "reference"])
def test_unusable_file_exits_2(tmp_path, content, part, role):
    good, bad = tmp_path / "good.csv", tmp_path / "bad.csv"
    good.write_text(SMALL)
    bad.write_text(content)
    args = (bad, good) if role == "result" else (good, bad)
    assert_usage_error(validate(*args, cwd=tmp_path), f"{role} {bad}", part)


def test_unreadable_files_exit_2(tmp_path):
    good = tmp_path / "good.csv"
    good.write_text(SMALL)
    assert_usage_error(validate(tmp_path / "nope.csv", good, cwd=tmp_path), "result", "nope.csv", "cannot read")
    assert_usage_error(validate(good, tmp_path / "nope.csv", cwd=tmp_path), "reference", "cannot read")
    (tmp_path / "bin.csv").write_bytes(b"time,x\n\xff\xfe\n")
    assert_usage_error(validate(tmp_path / "bin.csv", good, cwd=tmp_path), "not a text")


def test_other_time_grid_exits_2(tmp_path):
    ref = tmp_path / "ref.csv"
    ref.write_text(SMALL)
    res = tmp_path / "res.csv"
    res.write_text("time,x,y\n0.0,1.0,2.0\n0.4,1.4,2.4\n0.8,1.8,2.8\n1.2,2.2,3.2\n")
    assert_usage_error(validate(res, ref, cwd=tmp_path), "no sample at the reference's t = 0.5 s",
                       "nearest t = 0.4 s", "2 of 3 reference points missing", "without interpolation")
    res.write_text("time,x,y\n0.0,1.0,2.0\n0.5,1.5,2.5\n")        # ends before the reference
    assert_usage_error(validate(res, ref, cwd=tmp_path), "t = 1.0 s")


def test_bad_tolerance_and_reference_values_exit_2(tmp_path):
    ref = tmp_path / "ref.csv"
    ref.write_text(SMALL)
    assert_usage_error(validate(ref, ref, "--rtol", "-1", cwd=tmp_path), "--rtol", "finite number >= 0")
    assert_usage_error(validate(ref, ref, "--atol", "abc", cwd=tmp_path), "--atol", "expected a number")
    assert_usage_error(runner("validate", str(ref), cwd=tmp_path), "--reference")
    bad = tmp_path / "bad_ref.csv"
    bad.write_text("time,x\n0.0,inf\n")
    assert_usage_error(validate(ref, bad, cwd=tmp_path), "line 2: x = inf is not finite")


def test_small_files_report(tmp_path):
    """Tolerance arithmetic, extra result columns, quoted (Cross-Check) headers, tiny time offsets."""
    ref = tmp_path / "ref.csv"
    ref.write_text('"time","x","y"\n0.0,1.0,0.0\n0.5,2.0,0.0\n1.0,4.0,0.0\n')
    res = tmp_path / "res.csv"
    # x: deviation 1e-9 * 4 + 1e-9 exactly at the limit at t = 1 passes; y within atol; z not compared.
    res.write_text(f"time,x,y,z\n0.0,1.0,0.0,7.0\n0.25,9.0,9.0,7.0\n{0.5 + 0.5 * TIME_TOL!r},2.0,4e-10,7.0\n"
                   "1.0,4.000000004,-1e-9,7.0\n")
    proc = validate(res, ref, cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    table = report_rows(proc.stdout)
    assert list(table) == ["x", "y"]
    assert table["x"][:2] == ["4e-09", "1"] and table["x"][4] == "ok"
    assert table["y"][:2] == ["1e-09", "1"] and table["y"][4] == "ok"
    assert "not compared: 1 result column(s) absent from the reference" in proc.stdout
    res.write_text("time,x,y\n0.0,1.0,0.0\n0.5,2.0,0.0\n1.0,4.00000001,0.0\n")
    proc = validate(res, ref, cwd=tmp_path)
    assert proc.returncode == 1
    assert "FAIL: 1 of 2 signals outside the tolerance (worst x: |dev| 1e-08 at t = 1 s" in proc.stdout


def test_match_times_tolerance():
    t = np.array([0.0, 0.1, 0.2, 0.30000000000000004])
    assert match_times(t, np.array([0.0, 0.3])).tolist() == [0, 3]
    assert match_times(t, np.array([0.2 + 0.9 * TIME_TOL])).tolist() == [2]
    with pytest.raises(UsageError, match="no sample"):
        match_times(t, np.array([0.2 + 2 * TIME_TOL]))


# --------------------------------------------------------------------------- the reference files

@pytest.mark.parametrize("scenario, controller", PAIRS)
def test_reference_files_follow_the_cross_check_rules(scenario, controller):
    csv, opt, meta = (ref_path(scenario, controller, x) for x in ("csv", "opt", "json"))
    assert csv.stat().st_size <= 1_000_000
    sc = scenarios.load(scenario).scenario
    opts = read_ref_opt_file(str(opt))                 # fmpy's Cross-Check reader
    assert opts["StartTime"] == 0.0 and opts["StopTime"] == sc.stop_time and opts["StepSize"] == sc.step
    assert opts["RelTol"] == DEFAULT_RTOL and opts["AbsTol"] == DEFAULT_ATOL
    traj = fmpy_read_csv(str(csv))
    ours = results.read_csv(csv)
    assert list(traj.dtype.names) == list(ours) == column_names(controller)
    t = ours["time"]
    assert t[0] == opts["StartTime"] and t[-1] == opts["StopTime"]
    assert np.allclose(np.diff(t), opts["OutputIntervalLength"], rtol=0, atol=1e-9)
    assert csv.read_text().splitlines()[0].startswith('"time","plant.R11"')
    provenance = json.loads(meta.read_text())
    assert provenance["controller"] == controller and provenance["algorithm"] == "gauss-seidel"
    assert provenance["decimation"]["output_interval_s"] == opts["OutputIntervalLength"]
