"""A deterministic subset of ``python -m runner fuzz``: every FMU, randomized inputs and call
sequences in child processes; 0 host crashes, 0 non-finite outputs, every non-finite input
rejected, and no other anomaly. The harness itself must notice a crashing and a hanging FMU."""
from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from build_fmu import DEFAULT_OUT, build_fmu
from runner.checks.fuzz import ANOMALIES, FMU_NAMES, format_reports, run_fuzz

ROOT = Path(__file__).resolve().parents[1]
CASES = 40


@pytest.fixture(scope="module")
def reports():
    return {r.model: r for r in run_fuzz(DEFAULT_OUT, FMU_NAMES, CASES, seed=7, jobs=2, batch=CASES)}


@pytest.mark.parametrize("name", FMU_NAMES)
def test_fuzz_subset_finds_no_anomaly(reports, name):
    r = reports[name]
    assert r.counts["cases"] == CASES
    assert r.counts["host_crashes"] == 0 and r.counts["hangs"] == 0, r.crashes
    assert r.counts["nonfinite_outputs"] == 0, r.findings
    assert r.counts["nonfinite_accepted"] == 0, r.findings
    assert {k: r.counts[k] for k in ANOMALIES if r.counts[k]} == {}, r.findings
    # The cases exercised what they should: accepted and rejected steps, saved and refused states.
    for key in ("steps_ok", "steps_rejected", "nonfinite_rejected", "states_restored", "states_refused"):
        assert r.counts[key] > 0, (key, r.counts)


def test_fuzz_is_deterministic(reports):
    again = run_fuzz(DEFAULT_OUT, ("TorqueSaturation",), CASES, seed=7, jobs=1, batch=CASES // 2)[0]
    first = reports["TorqueSaturation"]
    assert {k: v for k, v in again.counts.items()} == first.counts


CRASHER = '''
import os
import time
from auvtf_fmi import FmuBase, Input, Output


class TorqueSaturation(FmuBase):
    """Test-only: kills the host on h = +-1e300 or 1e7, hangs on h = 3000 or 1e-300 (fuzzed steps)."""

    description = "crashing stand-in for the fuzz harness test"
    VARIABLES = (Input("tau_y_cmd", "N.m", "in"), Input("tau_z_cmd", "N.m", "in"),
                 Output("tau_y", "N.m", "out"), Output("tau_z", "N.m", "out"))

    def do_step(self, t, h):
        if h in (1e300, -1e300, 1e7):
            os.abort()
        if h in (3000.0, 1e-300):
            time.sleep(3600)
        return super().do_step(t, h)

    def on_step(self, t, h):
        return self.inputs()
'''


def test_harness_detects_and_isolates_host_crashes_and_hangs(tmp_path):
    (tmp_path / "TorqueSaturation.py").write_text(CRASHER)
    fmu_dir = tmp_path / "fmu"
    build_fmu(tmp_path / "TorqueSaturation.py", fmu_dir, packages=(ROOT / "fmu_src" / "auvtf_fmi",), log=None)
    shutil.copy(DEFAULT_OUT / "ScenarioSignals.fmu", fmu_dir)     # the "other FMU" of the harness
    lines = []
    report = run_fuzz(fmu_dir, ("TorqueSaturation",), 30, seed=0, jobs=2, batch=10, case_timeout=3.0,
                      progress=lines.append)[0]
    assert report.counts["cases"] == 30
    kinds = {c["kind"] for c in report.crashes}
    assert report.counts["host_crashes"] >= 1 and "crash" in kinds, report.crashes
    assert report.counts["hangs"] >= 1 and "hang" in kinds, report.crashes
    assert all(c["reproducible"] for c in report.crashes)          # re-run alone: same outcome
    assert any("host crash" in line for line in lines)
    text = "\n".join(format_reports([report], 0))
    assert "result: " in text and "no anomalies" not in text
    proc = subprocess.run([sys.executable, "-m", "runner", "fuzz", "--fmu", "TorqueSaturation", "--cases", "5",
                           "--fmu-dir", str(fmu_dir), "--no-build", "--case-timeout", "3"],
                          capture_output=True, text=True, timeout=300, cwd=tmp_path,
                          env=dict(__import__("os").environ, PYTHONPATH=str(ROOT)))
    assert proc.returncode in (0, 1) and "fuzz: seed 0" in proc.stdout, proc.stderr
