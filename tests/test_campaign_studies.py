"""The gain studies (``studies/``) run on the campaign engine (issue 13, item 5): their ``Runner``
gives, job for job, bit for bit the metrics of the in-process closed loop they used before, for a
Gauss-Seidel job, a Jacobi job, one without torque limit (1e6 N m) and one whose gain the model
rejects (a failed run in both), and it runs identical jobs once."""

from __future__ import annotations

import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "studies"))

import common  # noqa: E402


def _same(a, b) -> bool:
    keys = set(a) - {"wall", "error"}
    return keys == set(b) - {"wall", "error"} and all(
        a[k] == b[k] or (isinstance(a[k], float) and math.isnan(a[k]) and math.isnan(b[k])) for k in keys)


def test_the_studies_runner_is_the_engine_and_agrees_with_the_in_process_runs_bit_for_bit():
    jobs = [("proposed", 1, common.defaults("proposed"), None),
            ("comparison1", 2, common.defaults("comparison1"), None, "jacobi"),
            ("proposed", 1, dict(common.defaults("proposed"), k1=0.2, eps_sign="positive", rate_filter_time=0.0,
                                 rate_command_limit=0.0), 1e6),
            ("proposed", 1, dict(common.defaults("proposed"), k1=-1.0), None)]
    runner = common.Runner(2)
    try:
        got = runner.map(jobs + [jobs[0]], "test")
        assert runner.runs == 4                                  # the repeated job ran once
    finally:
        runner.close()
    for job, m in zip(jobs, got):
        ref = common.run_one(job)
        assert _same(m, ref), (job[:2], m, ref)
    assert got[0]["finite"] and not got[0]["diverged"] and got[0]["ise"] > 0
    assert got[3]["diverged"] and "k1" in got[3]["error"]
    assert got[4] == got[0]
