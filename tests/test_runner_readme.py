"""The README's measured tables: written from the result files (a study's metrics.json, the
committed benchmark files), and checked against them."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from runner.common.errors import UsageError
from runner.study import readme_bench
from runner.study.readme import BLOCKS, differing, faults_table, rewrite, tables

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


STUDY_BLOCKS = ("results", "coupling", "gains")
#: The blocks made from the committed files (no study needed).
COMMITTED_BLOCKS = ("gains", "speed", "instructions", "mutation", "fuzz", "monte_carlo", "campaign_bench",
                    "six_dof", "six_dof_speed")


def _write(tmp_path: Path, doc=DOC) -> Path:
    (tmp_path / "res").mkdir(exist_ok=True)
    (tmp_path / "res" / "metrics.json").write_text(json.dumps(doc))
    return tmp_path / "res"


def _tables(res: Path, names=STUDY_BLOCKS):
    return tables({"results": res}, names)


def test_tables_carry_the_metrics_and_the_ratios(tmp_path):
    t = _tables(_write(tmp_path))
    row = next(line for line in t["results"].splitlines() if "| Proposed |" in line)
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[2:] == ["6.9", "1.38", "371.2", "7389", "0.8", "0.037 / 0.042"]   # 6.9 / 5.0 = 1.38
    assert "actuator floor | 5 |" in t["results"]
    rows = [line for line in t["coupling"].splitlines() if "`jacobi" in line]
    assert len(rows) == 2
    assert "| 7.59 | 1.1 |" in rows[0]                                            # 7.59 / 6.9
    assert "`jacobi-uncompensated` | 13.8 | 2 | 0.16 | 405 |" in rows[1]


def test_rewrite_replaces_only_the_blocks(tmp_path):
    t = _tables(_write(tmp_path))
    out = rewrite(README, t)
    assert "stale" not in out and "text between" in out
    assert out.count("<!-- begin: ") == 3 and t["results"] in out and t["coupling"] in out
    assert rewrite(out, t) == out                                                 # idempotent


def test_missing_block_is_a_usage_error(tmp_path):
    with pytest.raises(UsageError, match="no block coupling"):
        rewrite(README.replace("coupling", "other"), _tables(_write(tmp_path)))


def _readme_cmd(*args, cwd=ROOT):
    return subprocess.run([sys.executable, "-m", "runner", "readme", *args], capture_output=True, text=True,
                          cwd=cwd, timeout=120)


def test_check_fails_on_a_stale_readme_and_passes_after_rewriting(tmp_path):
    res = _write(tmp_path)
    readme = tmp_path / "README.md"
    readme.write_text(README)
    only = [x for name in STUDY_BLOCKS for x in ("--block", name)]
    proc = _readme_cmd("--results", str(res), "--readme", str(readme), "--check", *only, cwd=tmp_path)
    assert proc.returncode == 1 and "differ" in proc.stdout
    assert "results (" in proc.stdout and "coupling (" in proc.stdout and "gains (the code)" in proc.stdout
    assert readme.read_text() == README                                           # --check writes nothing
    assert _readme_cmd("--results", str(res), "--readme", str(readme), *only, cwd=tmp_path).returncode == 0
    assert _readme_cmd("--results", str(res), "--readme", str(readme), "--check", *only,
                       cwd=tmp_path).returncode == 0
    # A number edited by hand in the README is noticed, and the message names its block only.
    text = readme.read_text()
    readme.write_text(text.replace("| 6.9 |", "| 6.8 |"))
    proc = _readme_cmd("--results", str(res), "--readme", str(readme), "--check", *only, cwd=tmp_path)
    assert proc.returncode == 1
    assert "results (" in proc.stdout and "coupling" not in proc.stdout and "gains" not in proc.stdout


def test_missing_results_is_exit_2_with_one_line(tmp_path):
    (tmp_path / "README.md").write_text(README)
    proc = _readme_cmd("--results", str(tmp_path / "nowhere"), "--block", "results", cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and proc.stderr.startswith("error:")


def test_the_projects_readme_has_every_block():
    text = (ROOT / "README.md").read_text()
    for name in BLOCKS:
        assert text.count(f"<!-- begin: {name} -->") == 1 and text.count(f"<!-- end: {name} -->") == 1


def test_gain_table_is_the_shipped_defaults(tmp_path):
    from auvtf.comparison import Comparison1Params
    from auvtf.proposed import ProposedParams
    t = _tables(_write(tmp_path))["gains"]
    assert f"| `k1` | {ProposedParams().k1:g} | 1/s |" in t
    assert f"| `K2_y` | {Comparison1Params().K2_y:g} | N.m.s |" in t
    assert "| `eps_sign` | rule | - |" in t


# --------------------------------------------------------------------------- faults

FAULTS = {
    "proposed": [
        {"kind": "sensor_dropout", "start": 200.0, "duration": 20.0, "signals": "all", "end": 220.0,
         "recovered": True, "recovery_time_s": 5.2, "max_error_rad": 0.7},
        {"kind": "actuator_stuck", "start": 450.0, "duration": None, "axis": "pitch", "value": 15.0, "end": None,
         "recovered": False, "recovery_time_s": None, "max_error_rad": 2.1}],
    "comparison1": [
        {"kind": "sensor_dropout", "start": 200.0, "duration": 20.0, "signals": "all", "end": 220.0,
         "recovered": True, "recovery_time_s": 0.0, "max_error_rad": 0.2},
        {"kind": "actuator_stuck", "start": 450.0, "duration": None, "axis": "pitch", "value": 15.0, "end": None,
         "recovered": None}],
}


def _cells(table: str, first: str):
    row = next(line for line in table.splitlines() if line.startswith(f"| {first} |"))
    return [c.strip() for c in row.strip().strip("|").split("|")]


def test_fault_table_has_the_window_and_each_controllers_recovery():
    t = faults_table(dict(DOC, faults=FAULTS))
    assert t.splitlines()[0] == "| fault | window (s) | Proposed | Comparison 1 |"
    assert _cells(t, "`sensor_dropout` (signals all)") == ["`sensor_dropout` (signals all)", "[200, 220)",
                                                           "5.2 s", "0 s"]
    assert _cells(t, "`actuator_stuck` (pitch, at 15 N m)")[1:] == ["[450, end)", "not recovered", "n/a"]
    assert "No fault runs" in faults_table(DOC)          # a study run with --no-faults


# --------------------------------------------------------------------------- speed

def _summary(**over):
    per = {c: {"in_process_s": 0.37, "fmus_s": 0.45, "call_floor_s": 0.15, "fmi_adds_over_floor": 0.47,
               "libcosim_s": 3.0, "libcosim_over_fmpy": 6.66, "end_to_end_s": 1.01,
               "per_step_us": {"total": 54.4, "plant_model": 21.0, "controller_model": 14.0, "glue": 7.0,
                               "get_set": 8.0, "master": 5.0}} for c in ("proposed", "comparison1")}
    per["comparison1"]["fmus_s"] = 0.39
    s = {"steps": 8000, "repeat": 5, "quick": False, "started": "2026-12-13 10:00:00 UTC", "git": "abc1234 (clean)",
         "machine": {"model": "AMD EPYC", "mhz": "2596.0", "logical_cpus": 2, "virtualized": True},
         "versions": {"python": "3.11.7 (CPython)", "FMPy": "0.3.32", "pythonfmu": "0.7.0", "libcosimpy": "0.0.6"},
         "load": {"start": [0.16, 0.6, 0.7], "end": [1.18, 0.8, 0.8], "other_cpus": 0.0, "busy": False},
         "controllers": per,
         "compare": {"wall_s": 31.24, "samples": 3, "maxrss_mb": 250.0, "args": [], "runs": 25, "steps": 234000,
                     "processes": 2, "runs_s": 24.0, "analysis_s": 5.0},
         "compare_paper": None, "peak_memory_mb": 52.0, "linearity": {"4": 1.0, "16": 0.99}, "spread": 0.2,
         "targets": [{"what": "Scenario 1 through the FMUs, proposed", "relation": "<=", "limit": 0.5, "unit": "s",
                      "values": {"proposed": 0.45}, "met": True},
                     {"what": "fmpy faster than libcosim by", "relation": ">=", "limit": 2.0, "unit": "x",
                      "values": {"proposed": 6.66, "comparison1": 6.4}, "met": True},
                     {"what": "`python -m runner compare`", "relation": "<=", "limit": 10.0, "unit": "s",
                      "values": {"compare": 31.24}, "met": False},
                     {"what": "cost per step at 4x, 16x the duration / 1x", "relation": "within", "limit": 0.2,
                      "unit": "", "values": {"4x": 1.0, "16x": 0.99}, "met": True}]}
    s.update(over)
    return {"summary": s}


def test_speed_block_has_the_table_the_targets_and_the_machine():
    t = readme_bench.speed_block(_summary())
    assert "| Scenario 1, 8000 steps | Proposed | Comparison 1 |" in t
    assert _cells(t, "through the FMUs, fmpy runner (`RunResult.wall_time`)")[1:] == ["0.45 s", "0.39 s"]
    assert _cells(t, "fmpy faster than libcosim by")[1:] == ["6.7 x", "6.7 x"]
    assert _cells(t, "FMI adds (co-sim loop - in-process) / floor")[1:] == ["0.47", "0.47"]
    assert _cells(t, "per step through the FMUs (stepping loop, CPU time)")[1:] == ["54 us", "54 us"]
    assert _cells(t, "... plant model (RK4 sub-steps + outputs)")[1] == "21 us"
    assert "Scenario 1 through the FMUs, proposed 0.45 s (<= 0.5 s: met)" in t
    assert "fmpy faster than libcosim by 6.4-6.66 x (>= 2 x: met)" in t
    assert "`python -m runner compare` 31.2 s (<= 10 s: **not met**)" in t
    assert "1.00, 0.99 (within +-20 %: met)" in t
    assert "(25 runs, 234000 steps: the runs 24.0 s on 2 processes, metrics, figures and report 5.0 s" in t
    assert "medians of 5 interleaved repeats" in t and "2 vCPU AMD EPYC (2.6 GHz)" in t and "pythonfmu 0.7.0" in t
    assert "an idle machine" in t and "up to 20 %" in t
    busy = readme_bench.speed_block(_summary(load={"start": [3.0], "end": [3.5], "other_cpus": 1.2, "busy": True}))
    assert "1.20 CPUs" in busy and "**measured under load**" in busy


def test_speed_block_has_the_6dof_and_fine_scenarios_in_the_proposed_column():
    other = {"scenario1_6dof": {"controller": "proposed", "steps": 8000, "step_s": 0.1, "plant": "6dof",
                                "fmus_s": 0.612, "loop_s": 0.6},
             "scenario1_fine": {"controller": "proposed", "steps": 80000, "step_s": 0.01, "plant": "attitude",
                                "fmus_s": 2.345, "loop_s": 2.3},
             "scenario2_fine": {"controller": "proposed", "steps": 100000, "step_s": 0.01, "plant": "attitude",
                                "fmus_s": 3.004, "loop_s": 3.0}}
    t = readme_bench.speed_block(_summary(other_scenarios=other))
    assert _cells(t, "Scenario 1 on the 6-DOF plant (`scenario1_6dof`), through the FMUs, 8000 steps")[1:] == \
        ["0.61 s", "-"]
    assert _cells(t, "Scenario 1 with 0.01 s steps (`scenario1_fine`), through the FMUs, 80000 steps")[1:] == \
        ["2.35 s", "-"]
    assert _cells(t, "Scenario 2 with 0.01 s steps (`scenario2_fine`), through the FMUs, 100000 steps")[1:] == \
        ["3.00 s", "-"]
    # in the same table as Scenario 1's rows, before the per-step rows
    lines = t.splitlines()
    at = [i for i, line in enumerate(lines) if line.startswith("|")]
    assert at == list(range(at[0], at[-1] + 1))
    assert lines.index(next(x for x in lines if "scenario2_fine" in x)) < \
        lines.index(next(x for x in lines if x.startswith("| per step through the FMUs")))
    # a file written before these were measured (no key, or null): n/a
    for old in (_summary(), _summary(other_scenarios=None)):
        t = readme_bench.speed_block(old)
        assert _cells(t, "Scenario 1 on the 6-DOF plant (`scenario1_6dof`), through the FMUs")[1:] == ["n/a", "n/a"]
        assert _cells(t, "Scenario 2 with 0.01 s steps (`scenario2_fine`), through the FMUs")[1:] == ["n/a", "n/a"]


def test_speed_block_of_a_file_without_summary_is_a_usage_error():
    with pytest.raises(UsageError, match="no 'summary'"):
        readme_bench.speed_block({"runs": {}}, "old.json")


# --------------------------------------------------------------------------- instructions, mutation, fuzz

def test_instruction_table_per_interval_and_over_the_scenario():
    per = (500, 510, 495)
    counts = [1000, 1000 + 1999 * per[0], 1000 + 1999 * per[0] + 2000 * per[1],
              1000 + 1999 * per[0] + 2000 * per[1] + 4000 * per[2]]
    times = [0.1, 200.0, 400.0, 800.0]
    doc = {"command": "python benchmarks/bench_instructions.py", "date": "2026-12-15", "git": "abc", "python": "3.11.7",
           "valgrind": "valgrind-3.19.0", "scenario": "scenario1", "step_s": 0.1, "mode": "fmpy",
           "controller": "proposed", "stop_times_s": times, "instructions": counts,
           "intervals": [{"from_s": a, "to_s": b, "steps": n, "per_step": p} for a, b, n, p in
                         zip(times, times[1:], (1999, 2000, 4000), per)]}
    t = readme_bench.instructions_block(doc)
    assert _cells(t, "0.1 - 200 s") == ["0.1 - 200 s", "1999", "500", "+0.0 %"]
    assert _cells(t, "200 - 400 s")[2:] == ["510", "+2.0 %"]
    assert _cells(t, "400 - 800 s")[2:] == ["495", "-1.0 %"]
    assert _cells(t, "0.1 - 800 s (the whole scenario)")[1:3] == ["7999", "500"]   # (counts[3] - counts[0]) / 7999
    assert "scenario1, through the FMUs, proposed" in t and "valgrind-3.19.0" in t


def test_mutation_table_lists_the_target_modules_and_the_run_of_each_score():
    doc = {"target": 0.9, "target_modules": ["so3", "plant"],
           "modules": {"so3": {"killed": 910, "total": 969, "commit": "d2ea066", "date": None},
                       "registry": {"killed": 5, "total": 10, "commit": None, "date": None},
                       "plant": {"killed": 80, "total": 100, "commit": "abc", "date": "2026-12-15T11:00:00Z"}}}
    t = readme_bench.mutation_block(doc)
    assert _cells(t, "`so3`")[1:] == ["910 / 969", "93.9 % (met)", "yes", "commit d2ea066"]
    assert _cells(t, "`plant`")[1:] == ["80 / 100", "80.0 % (**not met**)", "yes", "commit abc, 2026-12-15T11:00:00Z"]
    assert _cells(t, "`registry`")[1:] == ["5 / 10", "50.0 %", "no", "not recorded"]
    assert "All measured modules: 995 / 1079 (92.2 %)" in t
    del doc["modules"]["plant"]
    assert _cells(readme_bench.mutation_block(doc), "`plant`")[1] == "not measured yet"


def _fuzz(accepted=0):
    counts = {"cases": 100, "calls": 617, "nonfinite_rejected": 15, "host_crashes": 0, "hangs": 0,
              "nonfinite_outputs": 0, "nonfinite_accepted": 0}
    other = dict(counts, nonfinite_accepted=accepted)
    return {"seed": 3, "cases_per_fmu": 100, "jobs": 2, "wall_seconds": 12.4, "finished_utc": "2026-12-15T11:00:00Z",
            "fmus": {"AuvPlant": {"counts": counts, "anomalies": 0},
                     "TorqueSaturation": {"counts": other, "anomalies": accepted}}}


def test_fuzz_sentence_counts_over_every_fmu():
    t = readme_bench.fuzz_block(_fuzz())
    assert t.startswith("`python -m runner fuzz --cases 100 --seed 3` (finished 2026-12-15T11:00:00Z): ")
    assert "2 FMUs x 100 cases = 200 cases (1,234 FMI calls) in 12 s on 2 jobs" in t
    assert "**0** host crashes, **0** hangs, **0** non-finite outputs, **0** non-finite inputs accepted" in t
    assert "(30 such steps, all rejected); 0 anomalies of any kind" in t
    bad = readme_bench.fuzz_block(_fuzz(accepted=1))
    assert "**1** non-finite inputs accepted (30 rejected); 1 anomalies" in bad


# --------------------------------------------------------------------------- the project's README

def _only(names):
    return [x for name in names for x in ("--block", name)]


def test_readme_blocks_agree_with_the_committed_files():
    """speed, instructions, mutation, fuzz, six_dof, ... and gains: from the committed files (no study needed)."""
    proc = _readme_cmd("--check", *_only(COMMITTED_BLOCKS))
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_an_edited_readme_copy_fails_the_check_naming_the_block(tmp_path):
    """A README/reference disagreement makes the check fail: one digit changed in one block."""
    text = (ROOT / "README.md").read_text()
    copy = tmp_path / "README.md"
    copy.write_text(text)
    assert _readme_cmd("--check", "--readme", str(copy), *_only(COMMITTED_BLOCKS)).returncode == 0
    begin = text.index("<!-- begin: mutation -->")
    body_end = text.index("<!-- end: mutation -->")
    digit = next(i for i in range(begin + len("<!-- begin: mutation -->"), body_end) if text[i].isdigit())
    copy.write_text(text[:digit] + str((int(text[digit]) + 1) % 10) + text[digit + 1:])
    proc = _readme_cmd("--check", "--readme", str(copy), *_only(COMMITTED_BLOCKS))
    assert proc.returncode == 1
    assert "mutation (benchmarks/results/mutation.json)" in proc.stdout
    assert not any(f"{name} (" in proc.stdout for name in COMMITTED_BLOCKS if name != "mutation")


def test_an_edited_six_dof_digit_fails_the_check_naming_that_block(tmp_path):
    text = (ROOT / "README.md").read_text()
    begin = text.index("<!-- begin: six_dof -->")
    row = text.index("| Proposed | `gravity_tilt` |", begin)          # the first measured row
    digit = next(i for i in range(row, text.index("\n", row)) if text[i].isdigit())
    copy = tmp_path / "README.md"
    copy.write_text(text[:digit] + str((int(text[digit]) + 1) % 10) + text[digit + 1:])
    proc = _readme_cmd("--check", "--readme", str(copy), *_only(COMMITTED_BLOCKS))
    assert proc.returncode == 1
    assert "six_dof (studies/results/six_dof.json)" in proc.stdout
    assert not any(f"{name} (" in proc.stdout for name in COMMITTED_BLOCKS if name != "six_dof")


def test_differing_names_only_the_changed_blocks():
    blocks = {"results": "a\n", "gains": "b\n"}
    text = rewrite(README, blocks)
    assert differing(text, blocks) == []
    assert differing(text.replace("a\n", "c\n", 1), blocks) == ["results"]


def test_the_committed_benchmark_summary_is_what_its_raw_samples_give(tmp_path):
    """benchmarks/results/latest.json: its summary (and latest.md) rewritten from its raw samples."""
    out = tmp_path / "latest.md"
    proc = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "bench_suite.py"), "--from-json",
                           str(ROOT / "benchmarks" / "results" / "latest.json"), "--out", str(out)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    committed = json.loads((ROOT / "benchmarks" / "results" / "latest.json").read_text())
    assert json.loads(out.with_suffix(".json").read_text())["summary"] == committed["summary"]
    assert out.read_text() == (ROOT / "benchmarks" / "results" / "latest.md").read_text()


# --------------------------------------------------------------------------- the mutation score file

def _mutation_script():
    import importlib.util
    spec = importlib.util.spec_from_file_location("mutation_script", ROOT / "benchmarks" / "mutation.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _run_report(modules, run_modules, source="HEAD 0123456789ab"):
    run_mutants = sum(t for m, _, t in modules if m in run_modules)
    return {"date": "2026-12-15T12:00:00Z", "source": source, "wall_seconds": 600.0, "run_modules": run_modules,
            "run_mutants": run_mutants, "load_average_mean": 1.25,
            "modules": [{"module": m, "total": t, "killed": k, "score": k / t,
                         "statuses": {"killed": k, "survived": t - k - 1, "no tests": 1}} for m, k, t in modules]}


def test_a_modules_run_merges_into_the_score_file(tmp_path):
    mut = _mutation_script()
    path = tmp_path / "mutation.json"
    mut.merge_scores(path, mut.score_entries(_run_report([("so3", 900, 969), ("scenario", 142, 142)],
                                                         ["so3", "scenario"])))
    # `--modules plant` with so3's verdicts kept from an earlier run (--resume): plant is replaced,
    # so3 keeps the entry of the run that measured it, scenario is untouched.
    doc = mut.merge_scores(path, mut.score_entries(_run_report([("so3", 1, 969), ("plant", 300, 320)], ["plant"],
                                                               "working tree at fedcba987654")))
    assert list(doc["modules"]) == ["so3", "plant", "scenario"]                  # in the script's module order
    assert doc["modules"]["so3"]["killed"] == 900 and doc["modules"]["scenario"]["killed"] == 142
    plant = doc["modules"]["plant"]
    assert plant == {"killed": 300, "total": 320, "score": 300 / 320, "survived": 19, "no_tests": 1, "timeout": 0,
                     "not_checked": 0, "commit": "fedcba987654", "source": "working tree at fedcba987654",
                     "date": "2026-12-15T12:00:00Z", "run_wall_s": 600.0, "run_modules": ["plant"],
                     "run_mutants": 320, "run_load_average": 1.25}
    assert json.loads(path.read_text()) == doc and doc["target"] == 0.9 and "plant" in doc["target_modules"]
    # The committed file is a score file of this kind, with an entry for every module it names.
    committed = json.loads((ROOT / "benchmarks" / "results" / "mutation.json").read_text())
    assert committed["target"] == mut.TARGET and committed["target_modules"] == list(mut.TARGET_MODULES)
    for name, e in committed["modules"].items():
        assert name in mut.MODULES and 0 <= e["killed"] <= e["total"] and e["score"] == e["killed"] / e["total"]


def test_the_mutation_block_names_the_last_whole_core_run(tmp_path):
    """The 45-minute target is about a run of every module: the block says how long the last one
    took and under which load; a run of some modules only does not count."""
    from runner.study.readme_bench import mutation_block
    mut = _mutation_script()
    path = tmp_path / "mutation.json"
    doc = mut.merge_scores(path, mut.score_entries(_run_report([("so3", 900, 969), ("plant", 1000, 1031)],
                                                               ["so3"])))
    assert "whole core" not in mutation_block(doc)
    report = _run_report([("so3", 900, 969), ("plant", 1000, 1031)], list(mut.MODULES))
    report["wall_seconds"] = 2520.0
    doc = mut.merge_scores(path, mut.score_entries(report))
    text = mutation_block(doc)
    assert ("The last run of the whole core (2026-12-15T12:00:00Z): 2000 mutants in 42.0 min wall "
            "(mean load average 1.2 on the 2 CPUs); target: under 45 min.") in text


MONTE_CARLO = {
    "campaign": "monte_carlo", "scenario": "scenario1", "runs_per_controller": 200, "seed": 7, "commit": "abc1234",
    "wall_time_s": 90.0, "engine": "2 workers", "criterion": "ss_error_max <= 0.35 rad",
    "rates": {"proposed": {"runs": 200, "passed": 199, "rate": 0.995, "rate_low": 0.9724, "rate_high": 0.9991},
              "comparison1": {"runs": 200, "passed": 150, "rate": 0.75, "rate_low": 0.6859, "rate_high": 0.8048}},
    "target": {"controller": "proposed", "rate": 0.99, "met": True},
    "tighter": {"proposed": {"<= 0.05": 0.31, "median": 0.0841, "max": 0.2101}},
}


def test_monte_carlo_block_carries_rates_intervals_and_the_spread():
    from runner.study.readme_bench import monte_carlo_block
    text = monte_carlo_block(MONTE_CARLO)
    rows = {line.split("|")[1].strip(): [c.strip() for c in line.strip("|").split("|")[1:]]
            for line in text.splitlines() if line.startswith("| ") and "controller" not in line}
    assert rows["Proposed"] == ["199 / 200", "97.2 % - 99.9 %", "0.084", "0.210", "31.0 %"]
    assert rows["Comparison 1"] == ["150 / 200", "68.6 % - 80.5 %", "n/a", "n/a", "n/a"]
    assert "200 draws per controller, seed 7, commit abc1234, 1.5 min on 2 workers" in text
    assert "Target: Proposed passes >= 99 % (met)." in text
    missed = dict(MONTE_CARLO, target={"controller": "proposed", "rate": 0.99, "met": False})
    assert "(**not met**)" in monte_carlo_block(missed)


def test_campaign_bench_block_states_each_target_and_the_load():
    from runner.study.readme_bench import campaign_bench_block
    doc = {"summary": {"scaling": 1.84, "scaling_target": 1.8, "scaling_met": True, "overhead_fraction": 0.061,
                       "overhead_target": 0.05, "overhead_met": False, "worker_peak_mb_max": 120.4,
                       "memory_target_mb": 300, "memory_met": True, "repeats": 5,
                       "load_average_before": [0.1, 0.2, 0.3], "load_average_after": [1.0, 0.5, 0.4]}}
    text = campaign_bench_block(doc)
    assert "| 2 workers / 1 worker throughput | 1.84 x | >= 1.8 x | met |" in text
    assert "| per-task overhead / a bare Scenario 1 run | 6.1 % | <= 5.0 % | **not met** |" in text
    assert "| worker peak memory | 120 MB | <= 300 MB | met |" in text
    assert "Load average before / after: 0.1 0.2 0.3 / 1.0 0.5 0.4" in text
    doc["summary"].update(instances=3, bare_instance_spread=0.026, worker_instance_spread=0.031)
    assert ("spread over 3 bare processes and 3 1-worker clusters: identical processes alone differ among "
            "themselves by up to 2.6 % (bare) and 3.1 % (workers)") in campaign_bench_block(doc)
    doc["summary"]["overhead_interval_95"] = [0.0412, 0.0705]
    assert ("| per-task overhead / a bare Scenario 1 run | 6.1 % (95 % interval 4.1 % - 7.0 %) | <= 5.0 % "
            "| **not met** |") in campaign_bench_block(doc)
    assert "ceiling" not in campaign_bench_block(doc)
    doc["summary"].update(machine_ceiling=1.874, scaling_of_ceiling=0.9818)
    assert ("| ... this machine's ceiling: 2 plain processes at once / 1 | 1.87 x (the scaling is 98.2 % of it) |"
            in campaign_bench_block(doc))


def test_the_machine_ceiling_of_the_campaign_benchmark():
    """bench_campaign.machine_ceiling: 2 x (mean time alone) / (mean time of two at once), from
    each server's own times, the two at once started before either is read."""
    import importlib.util
    spec = importlib.util.spec_from_file_location("bench_campaign", ROOT / "benchmarks" / "bench_campaign.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)

    class Server:                                   # a bare server's protocol, with given times
        def __init__(self, log, name, alone, together):
            self.log, self.name, self.alone, self.together, self.busy = log, name, alone, together, False

        def start(self):
            self.log.append(f"start {self.name}")
            self.busy = True

        def result(self):
            self.log.append(f"result {self.name}")
            return self.alone if not self.both() else self.together

        def both(self):
            return all(s.busy for s in SERVERS)

        def run(self):
            self.start()
            value = self.result()
            self.busy = False
            return value

    log = []
    SERVERS = [Server(log, "a", 0.20, 0.25), Server(log, "b", 0.22, 0.26)]
    out = module.machine_ceiling(*SERVERS, rounds=1)
    assert log == ["start a", "result a", "start b", "result b", "start a", "start b", "result a", "result b"]
    assert out["alone_s"] == [0.20, 0.22] and out["together_s"] == [0.25, 0.26]
    assert abs(out["ceiling"] - 2 * 0.21 / 0.255) < 1e-12


def test_the_campaign_benchmarks_median_interval():
    """bench_campaign.median_interval: a bootstrap interval of the median; a constant sample has
    none, the sample's median lies inside, and four times the pairs of the same spread narrow it
    by about sqrt(4) (the median's standard error goes as 1/sqrt(n))."""
    import importlib.util

    import numpy as np
    spec = importlib.util.spec_from_file_location("bench_campaign", ROOT / "benchmarks" / "bench_campaign.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.median_interval([0.03] * 40) == [0.03, 0.03]
    rng = np.random.default_rng(1)
    small, large = rng.normal(0.03, 0.04, 50), rng.normal(0.03, 0.04, 200)
    lo, hi = module.median_interval(small)
    assert lo < float(np.median(small)) < hi
    lo4, hi4 = module.median_interval(large)
    assert 1.4 < (hi - lo) / (hi4 - lo4) < 2.9
    assert module.median_interval(small, seed=0) == module.median_interval(small, seed=0)
    pairs = [{"bare_instance": k % 2, "bare_s": 0.2 + 0.01 * (k % 2) + 1e-4 * k} for k in range(8)]
    assert abs(module.instance_spread(pairs, "bare_instance", "bare_s") - (0.2104 - 0.2003) / 0.2003) < 1e-12
    assert module.instance_spread(pairs[:1], "bare_instance", "bare_s") is None


# --------------------------------------------------------------------------- the 6-DOF study

def _six_dof_run(scenario, number, controller, law, point, att, final, sat, diverged):
    window = {"pointing_max": point, "attitude_max": att}
    return {"scenario": scenario, "number": number, "controller": controller, "roll_control": law,
            "diverged": diverged, "time_saturated_s": sat, "final": {"attitude_error": final},
            "from_300s": window if number == 1 else None,
            "last_20pct": {"pointing_max": 9.0, "attitude_max": 9.0} if number == 1 else window}


SIX_DOF = {
    "commit": "abc1234",
    "runs": [_six_dof_run("scenario1_6dof", 1, "proposed", "gravity_tilt", 0.0392, 0.1159, 0.0389, 4.5, False),
             _six_dof_run("scenario1_6dof", 1, "proposed", "paper", 1.119, 1.445, 1.408, 799.94, True),
             _six_dof_run("scenario2_6dof", 2, "proposed", "gravity_tilt", 0.0289, 0.0926, 0.0394, 7.5, False)],
    "targets": [{"scenario": "scenario1_6dof", "controller": "proposed", "roll_control": "gravity_tilt",
                 "window": "from_300s", "measure": "pointing_max", "relation": "<=", "limit": 0.05,
                 "value": 0.0392, "met": True},
                {"scenario": "scenario1_6dof", "controller": "proposed", "roll_control": "gravity_tilt",
                 "window": "from_300s", "measure": "attitude_max", "relation": "<=", "limit": 0.15,
                 "value": 0.1159, "met": True},
                {"scenario": "scenario2_6dof", "controller": "proposed", "roll_control": "gravity_tilt",
                 "window": None, "measure": "diverged", "relation": "is", "limit": False, "value": True,
                 "met": False}],
}


def test_six_dof_block_has_each_run_and_the_targets():
    text = readme_bench.six_dof_block(SIX_DOF)
    rows = [[c.strip() for c in line.strip().strip("|").split("|")] for line in text.splitlines()
            if line.startswith("| ") and "controller" not in line]
    # Scenario 1 from 300 s (not the last 20 %), Scenario 2 over the last 20 %; scenario named once.
    assert rows[0] == ["scenario1_6dof", "Proposed", "`gravity_tilt`", "0.039 / 0.116", "0.039", "4.5", "no"]
    assert rows[1] == ["", "Proposed", "`paper`", "1.119 / 1.445", "1.408", "799.9", "**yes**"]
    assert rows[2] == ["scenario2_6dof", "Proposed", "`gravity_tilt`", "0.029 / 0.093", "0.039", "7.5", "no"]
    assert "commit abc1234" in text
    assert "scenario1_6dof from 300 s, pointing max 0.039 rad (<= 0.05 rad): met" in text
    assert "scenario1_6dof from 300 s, attitude max 0.116 rad (<= 0.15 rad): met" in text
    assert "scenario2_6dof, does not diverge: **not met**" in text


def test_six_dof_block_without_runs_is_a_usage_error():
    with pytest.raises(UsageError, match="six_dof.json: no 'runs'"):
        readme_bench.six_dof_block({"targets": []})


def test_six_dof_speed_block_states_both_times_the_ratio_and_the_verdict():
    from runner.study.readme_bench import six_dof_speed_block
    summary = {"attitude_wall_s": 0.6, "6dof_wall_s": 1.35, "ratio_wall": {"of_medians": 2.25, "median_of_pairs": 2.22},
               "attitude_instructions_per_step": 538603.0, "6dof_instructions_per_step": 1588258.0,
               "ratio_instructions": 2.9488, "target_ratio": 2.0, "target_met": False, "repeats": 7,
               "load_average_before": [1.22, 1.39, 1.46], "load_average_after": [1.27, 1.39, 1.46]}
    text = six_dof_speed_block({"summary": summary})
    assert "| Scenario 1 through the FMUs, 6-DOF plant | 1.350 s |" in text
    assert "| 2.25 / 2.22 | <= 2 (**not met**) |" in text
    assert "539k / 1588k (2.95 x)" in text and "medians of 7 interleaved repeats" in text
    met = six_dof_speed_block({"summary": {**summary, "target_met": True}, "machine": {"fmu_core": "pure Python"}})
    assert "<= 2 (met)" in met and "the FMUs' core: pure Python." in met
    with pytest.raises(UsageError, match="bench_6dof.json: no 'summary'"):
        six_dof_speed_block({})
