"""`python -m runner compare` end to end on shortened scenarios: every promised file, the
printed table, and a bad output directory."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from runner.results import read_csv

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
    text = (out / "metrics.csv").read_text()
    for scenario in ("scenario1", "scenario2"):
        for controller in CONTROLLERS:
            assert controller in text
        for stem in FIGURES:
            png = out / "figures" / f"{scenario}_{stem}.png"
            assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", png
    report = (out / "report.md").read_text()
    assert "Paper claims" in report and "Shortened runs" in report
    for stem in FIGURES:
        assert f"figures/scenario1_{stem}.png" in report
    assert metrics
    # The normalized table is printed, and its rows sum to 1 per indicator.
    assert "normalized indicators" in proc.stdout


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
