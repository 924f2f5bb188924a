"""The runner loses nothing: an FMU error or Ctrl-C in the middle of a run ends it with one line
naming the FMU, the time and the status, keeps the rows computed so far as
``<controller>.partial.csv`` (+ ``.partial.json``), never a file under the final name, and exits
with status 1 (FMU error) or 130 (Ctrl-C). The same scenario run twice gives byte-identical CSVs
and JSON files that differ only in the creation time and the wall times."""
from __future__ import annotations

import json
import os
import re
import select
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from runner.cosim.results import read_csv

ROOT = Path(__file__).resolve().parents[1]

SCENARIO = """
name = "short"
stop_time = {stop}
step = 0.1
torque_limit = 15.0
theta0_deg = 5.0
[[setpoint]]
until = 1.5
theta_d_deg = 75.0
psi_d_deg = 0.0
[[setpoint]]
until = {stop}
theta_d_deg = -75.0
psi_d_deg = 10.0
[disturbance]
omega_over_pi = 0.02
sin_amp = [-0.1, 0.2, -0.2]
cos_amp = [0.2, -0.3, 0.1]
"""

NAN_AT_1S = """
[[fault]]
kind = "sensor_nan"
start = 1.0
signals = "rates"
"""

NOISE = """
[[fault]]
kind = "sensor_noise"
start = 0.5
duration = 1.5
attitude_std_deg = 0.5
omega_std_deg_s = 0.2
seed = 11
"""

VOLATILE = ("created_utc", "wall_time_s", "loop_time_s")


def _env() -> dict:
    return dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT / "fmu_src"), str(ROOT)]))


def runner(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "runner", *args, "--no-build"], cwd=cwd, env=_env(),
                          capture_output=True, text=True, timeout=600)


def test_fmu_error_keeps_a_partial_file_and_exits_1(tmp_path):
    (tmp_path / "s.toml").write_text(SCENARIO.format(stop=3.0) + NAN_AT_1S)
    proc = runner("run", "s.toml", "--out", "res", cwd=tmp_path)
    lines = proc.stderr.splitlines()
    assert proc.returncode == 1, proc.stderr
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    line = lines[0]
    assert line.startswith("error: controller: fmi2DoStep at t = 1.0 returned Discard; last log: "
                           "input omega_x = nan is not finite at t = 1"), line
    d = tmp_path / "res" / "short"
    assert line.endswith(f"; partial results (10 of 31 rows) in {Path('res/short/proposed.partial.csv')}")
    assert not (d / "proposed.csv").exists() and not (d / "proposed.json").exists()
    cols = read_csv(d / "proposed.partial.csv")
    assert len(cols["time"]) == 10 and cols["time"][-1] == 0.9
    meta = json.loads((d / "proposed.partial.json").read_text())
    assert meta["csv"] == "proposed.partial.csv" and meta["rows"] == 10
    p = meta["partial"]
    assert (p["rows"], p["rows_planned"], p["instance"], p["function"], p["time"], p["status"], p["interrupted"]) == \
        (10, 31, "controller", "fmi2DoStep", 1.0, "Discard", False)
    assert meta["faults"]["faults"][0]["kind"] == "sensor_nan"
    assert not list(d.glob(".*.tmp"))                     # no temporary file left behind
    # A complete run of the same scenario and controller replaces the partial files.
    (tmp_path / "s.toml").write_text(SCENARIO.format(stop=3.0))
    proc = runner("run", "s.toml", "--out", "res", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert (d / "proposed.csv").is_file() and not (d / "proposed.partial.csv").exists()
    assert not (d / "proposed.partial.json").exists()


def test_partial_file_does_not_touch_an_earlier_complete_result(tmp_path):
    (tmp_path / "s.toml").write_text(SCENARIO.format(stop=3.0))
    assert runner("run", "s.toml", "--out", "res", cwd=tmp_path).returncode == 0
    d = tmp_path / "res" / "short"
    before = (d / "proposed.csv").read_bytes()
    (tmp_path / "s.toml").write_text(SCENARIO.format(stop=3.0) + NAN_AT_1S)
    assert runner("run", "s.toml", "--out", "res", cwd=tmp_path).returncode == 1
    assert (d / "proposed.csv").read_bytes() == before and (d / "proposed.partial.csv").is_file()


def test_ctrl_c_keeps_a_partial_file_and_exits_130(tmp_path):
    (tmp_path / "long.toml").write_text(SCENARIO.format(stop=20000.0))   # ~200000 steps, minutes
    proc = subprocess.Popen([sys.executable, "-m", "runner", "run", "long.toml", "--out", "res", "--no-build",
                             "--progress"], cwd=tmp_path, env=_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    seen = b""
    while b"% " not in seen:              # wait for the event: the run is stepping (2000 rows done)
        # select's 600 s only keeps a hung run from hanging the suite; it decides nothing.
        ready, _, _ = select.select([proc.stderr], [], [], 600.0)
        chunk = os.read(proc.stderr.fileno(), 256) if ready else b""
        if not chunk:                                             # the run ended, or hung, first
            proc.kill()
            pytest.fail(f"no progress line before the run ended or hung: {(seen + proc.communicate()[1]).decode()}")
        seen += chunk
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=600)
    stderr = (seen + err).decode()
    assert proc.returncode == 130, stderr
    last = stderr.strip().splitlines()[-1]          # after the progress bar, which it erases
    m = re.fullmatch(r"interrupted at t = (\d+\.\d) s; partial results \((\d+) of 200001 rows\) in "
                     + re.escape(str(Path("res/short/proposed.partial.csv"))), last)
    assert m, last
    assert "Traceback" not in stderr
    d = tmp_path / "res" / "short"
    assert not (d / "proposed.csv").exists() and not (d / "proposed.json").exists()
    meta = json.loads((d / "proposed.partial.json").read_text())
    rows = meta["partial"]["rows"]
    assert meta["partial"]["interrupted"] is True and 2000 <= rows < 200001
    assert int(m.group(2)) == rows and float(m.group(1)) == round(rows * 0.1, 1)
    cols = read_csv(d / "proposed.partial.csv")
    assert len(cols["time"]) == rows


@pytest.mark.parametrize("extra", ["", NOISE], ids=["plain", "with_noise"])
def test_the_same_scenario_twice_gives_identical_files(tmp_path, extra):
    (tmp_path / "s.toml").write_text(SCENARIO.format(stop=3.0) + extra)
    files = []
    for out in ("a", "b"):
        assert runner("run", "s.toml", "--out", out, "--controller", "comparison2", cwd=tmp_path).returncode == 0
        d = tmp_path / out / "short"
        meta = json.loads((d / "comparison2.json").read_text())
        for key in VOLATILE:
            assert key in meta
            meta.pop(key)
        files.append(((d / "comparison2.csv").read_bytes(), meta))
    assert files[0][0] == files[1][0]                      # CSV byte for byte
    assert files[0][1] == files[1][1]                      # JSON except the creation and wall times
