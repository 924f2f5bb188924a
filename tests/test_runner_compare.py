"""`python -m runner compare` end to end on shortened scenarios: every promised file, the
printed table, and a bad output directory."""
from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from runner.cosim.results import read_csv

CONTROLLERS = ("proposed", "comparison1", "comparison2")
FIGURES = ("attitude_error", "torques", "indicators", "fls_weights", "lambda", "quaternion",
           "trajectory", "pointing_error", "error_norm")


def compare(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "runner", "compare", "--no-progress", *args],
                          capture_output=True, text=True, timeout=600, cwd=cwd)


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("compare") / "out"
    proc = compare("--out", str(out), "--stop-time", "20")
    assert proc.returncode == 0, proc.stderr
    return out, proc


def test_writes_every_run_with_the_shortened_grid(study):
    out, _ = study
    for scenario in ("scenario1", "scenario2"):
        for controller in CONTROLLERS:
            cols = read_csv(out / scenario / f"{controller}.csv")
            assert cols["time"][-1] == pytest.approx(20.0)
            assert len(cols["time"]) == 201
            meta = json.loads((out / scenario / f"{controller}.json").read_text())
            assert meta["scenario"]["stop_time"] == 20.0


def test_writes_metrics_figures_and_report(study):
    out, proc = study
    metrics = json.loads((out / "metrics.json").read_text())
    rows = list(csv.DictReader((out / "metrics.csv").read_text().splitlines()))
    # metrics.csv holds one row per (scenario, controller), with the values of metrics.json, and
    # ISE and CE are what the run's own CSV gives by the definitions.
    assert sorted((r["scenario"], r["controller"]) for r in rows) == \
        sorted((s, c) for s in ("scenario1", "scenario2") for c in CONTROLLERS)
    for row in rows:
        doc = metrics["metrics"][row["scenario"]][row["controller"]]
        for name in ("ise", "itse", "ce", "time_in_saturation", "ss_error_max"):
            assert float(row[name]) == doc[name], (row["scenario"], row["controller"], name)
        for name in ("ise", "itse", "ce"):
            assert float(row[f"norm_{name}"]) == metrics["normalized"][row["scenario"]][row["controller"]][name]
        cols = read_csv(out / row["scenario"] / f"{row['controller']}.csv")
        t = cols["time"]
        rot = Rotation.from_matrix(np.stack([[cols[f"plant.R{i}{j}"] for j in (1, 2, 3)] for i in (1, 2, 3)])
                                   .transpose(2, 0, 1))
        desired = Rotation.from_euler("ZY", np.stack([cols["runner.psi_d"], cols["runner.theta_d"]], axis=-1))
        e2 = (desired.inv() * rot).magnitude() ** 2
        assert doc["ise"] == pytest.approx(float(np.sum(0.5 * (e2[1:] + e2[:-1]) * np.diff(t))), rel=1e-10)
        torque2 = cols["runner.tau_y_applied"] ** 2 + cols["runner.tau_z_applied"] ** 2
        assert doc["ce"] == pytest.approx(float(np.sum(torque2[:-1] * np.diff(t))), rel=1e-12)
    for scenario in ("scenario1", "scenario2"):
        for stem in FIGURES:
            png = out / "figures" / f"{scenario}_{stem}.png"
            assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", png
    report = (out / "report.md").read_text()
    assert "Paper claims" in report and "Shortened runs" in report
    for stem in FIGURES:
        assert f"figures/scenario1_{stem}.png" in report
    # The normalized indicators sum to 1 over the controllers, per scenario and indicator, and
    # each is its raw value over the sum.
    for scenario in ("scenario1", "scenario2"):
        for indicator in ("ise", "itse", "ce"):
            total = sum(metrics["normalized"][scenario][c][indicator] for c in CONTROLLERS)
            assert total == pytest.approx(1.0, rel=1e-12)
            raw = sum(metrics["metrics"][scenario][c][indicator] for c in CONTROLLERS)
            for c in CONTROLLERS:
                assert metrics["normalized"][scenario][c][indicator] == pytest.approx(
                    metrics["metrics"][scenario][c][indicator] / raw, rel=1e-12)
    assert "normalized indicators" in proc.stdout
    # The Jacobi-coupling runs are written beside the study, the floor and the coupling table reported.
    for label in ("jacobi", "jacobi-direct", "jacobi-uncompensated", "jacobi-direct-uncompensated"):
        assert (out / "coupling" / label / "scenario1" / "proposed.csv").is_file()
    assert set(metrics["floor"]) == {"scenario1", "scenario2"} and all(v > 0 for v in metrics["floor"].values())
    assert "Master coupling" in report and "Actuator floor" in report


def test_fault_runs_beside_the_study(tmp_path):
    """`compare` also runs the fault scenario (shortened: the faults that start before the stop
    time), writes it under faults/ and its recovery into metrics.json and report.md; --no-faults
    leaves it out."""
    out = tmp_path / "out"
    proc = compare("--out", str(out), "--scenario", "scenario1", "--controller", "proposed", "--stop-time", "260",
                   "--no-couplings")
    assert proc.returncode == 0, proc.stderr
    assert "2 runs" in proc.stdout and "1 with faults" in proc.stdout
    doc = json.loads((out / "metrics.json").read_text())
    assert set(doc["metrics"]) == {"scenario1"} and list(doc["metrics"]["scenario1"]) == ["proposed"]
    (dropout,) = doc["faults"]["proposed"]                       # the only fault before 260 s
    assert dropout["kind"] == "sensor_dropout" and (dropout["start"], dropout["end"]) == (200.0, 220.0)
    run = json.loads((out / "faults" / "faults_example" / "proposed.json").read_text())
    assert run["scenario"]["stop_time"] == 260.0
    recovery = run["faults"]["faults"][0]["recovery"]
    assert recovery["recovered"] and dropout["recovery_time_s"] == recovery["recovery_time_s"]
    assert doc["fault_runs"]["scenario"] == "faults_example"
    assert "Fault recovery" in (out / "report.md").read_text()
    out2 = tmp_path / "no_faults"
    proc = compare("--out", str(out2), "--scenario", "scenario1", "--controller", "proposed", "--stop-time", "260",
                   "--no-couplings", "--no-faults")
    assert proc.returncode == 0, proc.stderr
    assert not (out2 / "faults").exists() and "faults" not in json.loads((out2 / "metrics.json").read_text())


@pytest.mark.parametrize("under_file", [False, True])
def test_bad_output_directory_is_exit_2_with_one_line(tmp_path, under_file):
    bad = tmp_path / "a_file"
    bad.write_text("x")
    target = bad / "sub" if under_file else bad
    proc = compare("--out", str(target), "--stop-time", "1")
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and "--out" in lines[0]


def test_bad_set_is_exit_2(tmp_path):
    proc = compare("--out", str(tmp_path / "o"), "--stop-time", "1", "--set", "eps=0.2")
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1


def _readme_check(out: Path, readme: Path) -> subprocess.CompletedProcess:
    root = Path(__file__).resolve().parents[1]
    return subprocess.run([sys.executable, "-m", "runner", "readme", "--results", str(out), "--readme",
                           str(readme), "--check"], capture_output=True, text=True, timeout=120, cwd=root)


def _change_a_digit(text: str, block: str) -> str:
    """``text`` with one digit of a measured cell changed: the last cell with a digit in the first
    row of ``block``'s table."""
    start = text.index("\n", text.index("|---", text.index(f"<!-- begin: {block} -->"))) + 1
    row = text[start:text.index("\n", start)]
    cell = row.rindex("|", 0, max(i for i, ch in enumerate(row) if ch.isdigit()))   # the cell's left bar
    i = start + next(i for i in range(cell, len(row)) if row[i].isdigit())
    return text[:i] + str((int(text[i]) + 1) % 10) + text[i + 1:]


def test_readme_tables_are_what_the_full_study_gives(tmp_path):
    """The README's measured tables come from `compare`: run the whole study (both scenarios,
    every controller, the Jacobi couplings, the fault scenario) and check the README against it
    (every block: the study's and the committed benchmark files'). A copy of the README with one
    digit changed in one block fails the check, naming that block."""
    root = Path(__file__).resolve().parents[1]
    out = tmp_path / "full"
    proc = compare("--out", str(out))
    assert proc.returncode == 0, proc.stderr
    check = _readme_check(out, root / "README.md")
    assert check.returncode == 0, check.stdout + check.stderr
    text = (root / "README.md").read_text()
    for block in ("results", "coupling", "faults"):
        copy = tmp_path / f"README_{block}.md"
        copy.write_text(_change_a_digit(text, block))
        edited = _readme_check(out, copy)
        assert edited.returncode == 1, (block, edited.stdout + edited.stderr)
        assert f"{block} ({out / 'metrics.json'})" in edited.stdout
        assert [b for b in ("results", "coupling", "faults", "gains", "speed", "mutation") if f" {b} (" in
                edited.stdout] == [block]
    copy = tmp_path / "README_unedited.md"
    copy.write_text(text)
    assert _readme_check(out, copy).returncode == 0
    # The fault runs: one per controller, under faults/, in metrics.json's "faults", not in the study's runs.
    doc = json.loads((out / "metrics.json").read_text())
    assert set(doc["faults"]) == set(CONTROLLERS) and set(doc["metrics"]) == {"scenario1", "scenario2"}
    assert not any("faults" in run for run in doc["runs"])
    for controller, entries in doc["faults"].items():
        run = json.loads((out / "faults" / "faults_example" / f"{controller}.json").read_text())
        assert [e["recovery_time_s"] for e in entries] == [f["recovery"]["recovery_time_s"]
                                                          for f in run["faults"]["faults"]]
    # And the acceptance targets the README reports, from the same study.
    doc = json.loads((out / "metrics.json").read_text())
    for scenario in ("scenario1", "scenario2"):
        proposed = doc["metrics"][scenario]["proposed"]
        assert proposed["ise"] <= 1.5 * doc["floor"][scenario]
        assert proposed["ss_error_max"] <= 0.05
        for label in ("jacobi-direct", "jacobi"):
            delayed = doc["coupling"][scenario][f"proposed/{label}"]
            assert delayed["ss_error_max"] <= 0.06 and delayed["time_in_saturation"] <= 10.0
            assert delayed["ise"] <= 1.3 * proposed["ise"]
