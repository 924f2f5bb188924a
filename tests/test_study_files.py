"""A study's output is never silently invalidated by a single run (``runner.study.study_files``).

- ``study_of`` recognizes a study's run files by compare's layout below a ``metrics.json``, and
  nothing else (``results/runs/...`` beside a study is not the study's).
- ``run`` writes into ``results/runs/`` by default; with ``--out`` a study's directory it refuses
  to replace the study's file (one line, exit 2, before the run, nothing changed) unless given
  ``--force``; an SSP archive's run is refused the same way.
"""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from build_fmu import build_all
from runner.study.study_files import study_of

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def fmu_dir() -> Path:
    return build_all(log=None)[0].parent


def _runner(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "runner", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=600, env={**os.environ, "PYTHONPATH": str(ROOT)})


def _study(root: Path) -> Path:
    """A directory that looks like compare's output (metrics.json and one run of each kind)."""
    for rel in ("metrics.json", "scenario2/comparison1.csv", "scenario2/comparison1.json",
                "coupling/jacobi/scenario1/proposed.csv", "faults/faults_example/proposed.csv"):
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text("study\n")
    return root


def test_study_of_follows_compares_layout(tmp_path):
    study = _study(tmp_path / "results")
    assert study_of(study / "scenario2" / "comparison1.csv") == study
    assert study_of(study / "coupling" / "jacobi" / "scenario1" / "proposed.csv") == study
    assert study_of(study / "faults" / "faults_example" / "proposed.csv") == study
    assert study_of(study / "runs" / "scenario2" / "comparison1.csv") is None      # run's default
    assert study_of(study / "other" / "jacobi" / "scenario1" / "proposed.csv") is None
    (study / "metrics.json").unlink()
    assert study_of(study / "scenario2" / "comparison1.csv") is None


def test_run_never_replaces_a_study_file_without_force(tmp_path, fmu_dir):
    study = _study(tmp_path / "results")
    common = ("--fmu-dir", str(fmu_dir), "--no-build", "--stop-time", "1", "--no-progress")
    args = ("run", "scenario2", "--controller", "comparison1", "--set", "controller.K2_y=30")
    refused = _runner(*args, "--out", "results", *common, cwd=tmp_path)
    target = Path("results") / "scenario2" / "comparison1.csv"
    assert refused.returncode == 2 and refused.stdout == ""
    assert refused.stderr == (f"error: {target} is a result of the study in {study} (its metrics.json, figures and "
                              "report.md were computed from it): write elsewhere (--out; the default is "
                              f"{Path('results') / 'runs'}) or replace it with --force\n")
    assert (study / target.relative_to("results")).read_text() == "study\n"
    default = _runner(*args, *common, cwd=tmp_path)                    # the README's command
    assert default.returncode == 0, default.stderr
    assert (tmp_path / "results" / "runs" / "scenario2" / "comparison1.csv").is_file()
    assert (study / "scenario2" / "comparison1.csv").read_text() == "study\n"
    forced = _runner(*args, "--out", "results", "--force", *common, cwd=tmp_path)
    assert forced.returncode == 0, forced.stderr
    assert (study / "scenario2" / "comparison1.csv").read_text().startswith("time,")


def test_an_archives_run_into_a_study_is_refused_too(tmp_path, fmu_dir):
    study = _study(tmp_path / "results")
    (study / "scenario1").mkdir()
    (study / "scenario1" / "comparison1.json").write_text("study\n")
    made = _runner("export-ssp", "scenario1", "--controller", "comparison1", "--out", "s.ssp",
                   "--fmu-dir", str(fmu_dir), "--no-build", cwd=tmp_path)
    assert made.returncode == 0, made.stderr
    refused = _runner("run", "s.ssp", "--out", "results", "--stop-time", "1", cwd=tmp_path)
    assert refused.returncode == 2 and "is a result of the study in" in refused.stderr
    assert (study / "scenario1" / "comparison1.json").read_text() == "study\n"
    assert not (study / "scenario1" / "comparison1.csv").exists()
