"""A deterministic subset of ``python -m runner fuzz``: every FMU, randomized inputs and call
sequences in child processes; 0 host crashes, 0 non-finite outputs, every non-finite input
rejected, and no other anomaly. The harness itself must notice a crashing and a hanging FMU."""
from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from build_fmu import DEFAULT_OUT, build_fmu
import runner.checks.fuzz as fuzz_harness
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


CRASHER = """
import os
import time
import uuid
from auvtf_fmi import FmuBase, Input, Output


class TorqueSaturation(FmuBase):
    \"\"\"Test-only: kills the host on h = +-1e300 or 1e7, hangs on h = 3000 or 1e-300 (fuzzed steps);
    before hanging it leaves a marker file in $AUVTF_TEST_HANG_DIR (the test's event).\"\"\"

    description = "crashing stand-in for the fuzz harness test"
    VARIABLES = (Input("tau_y_cmd", "N.m", "in"), Input("tau_z_cmd", "N.m", "in"),
                 Output("tau_y", "N.m", "out"), Output("tau_z", "N.m", "out"))

    def do_step(self, t, h):
        if h in (1e300, -1e300, 1e7):
            os.abort()
        if h in (3000.0, 1e-300):
            markers = os.environ.get("AUVTF_TEST_HANG_DIR")
            if markers:
                open(os.path.join(markers, f"hang-{os.getpid()}-{uuid.uuid4().hex}"), "w").close()
            time.sleep(3600)
        return super().do_step(t, h)

    def on_step(self, t, h):
        return self.inputs()
"""

#: The harness's case timeout in the test: far beyond any case or child start-up, also under
#: load, so it never fires on its own; hangs are detected through the markers (``HangClock``).
CASE_TIMEOUT = 300.0


class HangClock:
    """The harness's ``time`` module in the test: real time, plus a jump of ``jump`` seconds for
    each hang marker, so that the hanging child looks silent for longer than the case timeout at
    once. The jump comes two clock readings after the marker was first seen: by then the harness
    has read the report lines the child wrote before it hung (the marker is written after them),
    so the hang is charged to the right case. Needs one child at a time (``jobs=1``): a jump
    makes every running child look silent."""

    def __init__(self, markers: Path, jump: float) -> None:
        self.markers, self.jump = markers, jump
        self.offset, self.seen, self.jumps = 0.0, 0, 0
        self._pending: list = []                # readings left before each noticed marker's jump

    def perf_counter(self) -> float:
        self._pending = [n - 1 for n in self._pending]
        while self._pending and self._pending[0] <= 0:
            self._pending.pop(0)
            self.offset += self.jump
            self.jumps += 1
        count = sum(1 for _ in self.markers.iterdir())
        self._pending += [2] * (count - self.seen)
        self.seen = count
        return time.perf_counter() + self.offset

    monotonic = perf_counter

    def __getattr__(self, name):
        return getattr(time, name)


def test_harness_detects_and_isolates_host_crashes_and_hangs(tmp_path, monkeypatch):
    """Crashes are told by the child's exit status, hangs by the stand-in's marker (an event, not
    the case timeout): the outcome does not depend on how loaded the machine is."""
    (tmp_path / "TorqueSaturation.py").write_text(CRASHER)
    fmu_dir = tmp_path / "fmu"
    build_fmu(tmp_path / "TorqueSaturation.py", fmu_dir, packages=(ROOT / "fmu_src" / "auvtf_fmi",), log=None)
    shutil.copy(DEFAULT_OUT / "ScenarioSignals.fmu", fmu_dir)     # the "other FMU" of the harness
    markers = tmp_path / "hangs"
    markers.mkdir()
    monkeypatch.setenv("AUVTF_TEST_HANG_DIR", str(markers))
    clock = HangClock(markers, CASE_TIMEOUT)
    monkeypatch.setattr(fuzz_harness, "time", clock)
    lines = []
    report = run_fuzz(fmu_dir, ("TorqueSaturation",), 30, seed=0, jobs=1, batch=10, case_timeout=CASE_TIMEOUT,
                      progress=lines.append)[0]
    assert report.counts["cases"] == 30
    crashes = [c for c in report.crashes if c["kind"] == "crash"]
    hangs = [c for c in report.crashes if c["kind"] == "hang"]
    assert len(crashes) + len(hangs) == len(report.crashes), report.crashes
    assert report.counts["host_crashes"] == len(crashes) >= 1, report.crashes
    assert report.counts["hangs"] == len(hangs) >= 1, report.crashes
    assert all(c["exit"] == -signal.SIGABRT for c in crashes), crashes
    assert all(c["reproducible"] for c in report.crashes)          # re-run alone: same outcome
    # Every hang is the stand-in's: one marker when the batch hung, one when the case re-ran
    # alone, each detected through the clock's jump (the case timeout itself never elapsed).
    assert sum(1 for _ in markers.iterdir()) == 2 * len(hangs) == clock.jumps
    assert len({c["case"] for c in report.crashes}) == len(report.crashes)
    assert any("host crash" in line for line in lines) and any("host hang" in line for line in lines)
    text = "\n".join(format_reports([report], 0))
    assert "result: " in text and "no anomalies" not in text
    # The command line runs the same harness (its outcome, 0 or 1, is not the point here).
    proc = subprocess.run([sys.executable, "-m", "runner", "fuzz", "--fmu", "TorqueSaturation", "--cases", "5",
                           "--fmu-dir", str(fmu_dir), "--no-build", "--case-timeout", "3"],
                          capture_output=True, text=True, timeout=300, cwd=tmp_path,
                          env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert proc.returncode in (0, 1) and "fuzz: seed 0" in proc.stdout, proc.stderr
