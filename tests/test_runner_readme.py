"""The README's measured tables: written from a study's metrics.json, and checked against it."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from runner.common.errors import UsageError
from runner.study.readme import rewrite, tables

ROOT = Path(__file__).resolve().parents[1]

DOC = {
    "metrics": {"scenario1": {
        "proposed": {"ise": 6.9, "itse": 371.2, "ce": 7389.0, "time_in_saturation": 0.8,
                     "ss_error_mean": 0.037, "ss_error_max": 0.042},
        "comparison1": {"ise": 23.4, "itse": 3505.0, "ce": 7225.0, "time_in_saturation": 0.0,
                        "ss_error_mean": 0.093, "ss_error_max": 0.209}}},
    "floor": {"scenario1": 5.0},
    "coupling": {"scenario1": {
        "proposed/jacobi": {"ise": 7.59, "ss_error_max": 0.05, "time_in_saturation": 0.7},
        "proposed/jacobi-uncompensated": {"ise": 13.8, "ss_error_max": 0.16, "time_in_saturation": 405.0}}},
}

README = """# x

<!-- begin: results -->
stale
<!-- end: results -->

text between

<!-- begin: coupling -->
<!-- end: coupling -->

<!-- begin: gains -->
<!-- end: gains -->
"""


def _write(tmp_path: Path, doc=DOC) -> Path:
    (tmp_path / "res").mkdir(exist_ok=True)
    (tmp_path / "res" / "metrics.json").write_text(json.dumps(doc))
    return tmp_path / "res"


def test_tables_carry_the_metrics_and_the_ratios(tmp_path):
    t = tables(_write(tmp_path))
    row = next(line for line in t["results"].splitlines() if "| Proposed |" in line)
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[2:] == ["6.9", "1.38", "371.2", "7389", "0.8", "0.037 / 0.042"]   # 6.9 / 5.0 = 1.38
    assert "actuator floor | 5 |" in t["results"]
    rows = [line for line in t["coupling"].splitlines() if "`jacobi" in line]
    assert len(rows) == 2
    assert "| 7.59 | 1.1 |" in rows[0]                                            # 7.59 / 6.9
    assert "`jacobi-uncompensated` | 13.8 | 2 | 0.16 | 405 |" in rows[1]


def test_rewrite_replaces_only_the_blocks(tmp_path):
    t = tables(_write(tmp_path))
    out = rewrite(README, t)
    assert "stale" not in out and "text between" in out
    assert out.count("<!-- begin: ") == 3 and t["results"] in out and t["coupling"] in out
    assert rewrite(out, t) == out                                                 # idempotent


def test_missing_block_is_a_usage_error(tmp_path):
    with pytest.raises(UsageError, match="no block coupling"):
        rewrite(README.replace("coupling", "other"), tables(_write(tmp_path)))


def _readme_cmd(*args, cwd):
    return subprocess.run([sys.executable, "-m", "runner", "readme", *args], capture_output=True, text=True,
                          cwd=cwd, timeout=120)


def test_check_fails_on_a_stale_readme_and_passes_after_rewriting(tmp_path):
    res = _write(tmp_path)
    readme = tmp_path / "README.md"
    readme.write_text(README)
    proc = _readme_cmd("--results", str(res), "--readme", str(readme), "--check", cwd=tmp_path)
    assert proc.returncode == 1 and "differ" in proc.stdout
    assert readme.read_text() == README                                           # --check writes nothing
    assert _readme_cmd("--results", str(res), "--readme", str(readme), cwd=tmp_path).returncode == 0
    assert _readme_cmd("--results", str(res), "--readme", str(readme), "--check", cwd=tmp_path).returncode == 0
    # A number edited by hand in the README is noticed.
    text = readme.read_text()
    readme.write_text(text.replace("| 6.9 |", "| 6.8 |"))
    assert _readme_cmd("--results", str(res), "--readme", str(readme), "--check", cwd=tmp_path).returncode == 1


def test_missing_results_is_exit_2_with_one_line(tmp_path):
    (tmp_path / "README.md").write_text(README)
    proc = _readme_cmd("--results", str(tmp_path / "nowhere"), cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and proc.stderr.startswith("error:")


def test_the_projects_readme_has_every_block():
    text = (ROOT / "README.md").read_text()
    for name in ("results", "coupling", "gains"):
        assert f"<!-- begin: {name} -->" in text and f"<!-- end: {name} -->" in text


def test_gain_table_is_the_shipped_defaults(tmp_path):
    from auvtf.comparison import Comparison1Params
    from auvtf.proposed import ProposedParams
    t = tables(_write(tmp_path))["gains"]
    assert f"| `k1` | {ProposedParams().k1:g} | 1/s |" in t
    assert f"| `K2_y` | {Comparison1Params().K2_y:g} | N.m.s |" in t
    assert "| `eps_sign` | rule | - |" in t
