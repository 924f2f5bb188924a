"""Mutation testing of the core (issue 12): mutmut 3 mutates ``fmu_src/auvtf`` and runs the fast,
in-process tests against every mutant; the score is reported per module.

    python benchmarks/mutation.py [--modules so3 plant ...] [--max-children 2] [--worktree] [--resume]

mutmut 3 names a mutant after its file's path (``fmu_src/auvtf/so3.py`` -> ``fmu_src.auvtf.so3``)
but records which tests reach a function by the function's module (``auvtf.so3``: the tests
import ``auvtf``), so it cannot run on the checkout as laid out. The script therefore stages a
tree in ``build/mutation/`` (``build/`` is ignored by git and is not part of any FMU):
``auvtf/`` (from ``fmu_src/auvtf``), ``runner/``, ``tests/`` and ``pyproject.toml``, taken from the
committed HEAD (``--worktree``: the tracked files as they are in the working tree), and runs
``mutmut run --max-children N`` there. The configuration is the ``[tool.mutmut]`` section of
``pyproject.toml`` (its paths are relative to the staged tree): mutate ``auvtf``, copy ``runner``,
run the fast tests (``pytest_add_cli_args_test_selection``) with ``--noconftest`` (the test
conftest builds the FMUs; these tests do not need them). mutmut itself copies the staged tree into
``build/mutation/mutants/`` and puts that first on ``sys.path``; its forced-fail check proves the
mutated copy is the one the tests import. The pytest plugin ``benchmarks/mutmut_fast_first.py``
(staged at the top level) runs each mutant's tests fastest first, so ``-x`` stops a killed
mutant early.

The result, per module (killed / total, %), is printed and written to ``results/mutation.json``
(every mutant's status, the surviving mutants' diffs) and ``benchmarks/results/mutation.md``,
and merged into the committed score file ``benchmarks/results/mutation.json``: one entry per
module (killed, total, survived, no tests, timeout, not checked, score, commit, date, wall time
of the run that measured it). A run replaces the entries of the modules it ran and keeps the
others, so ``--modules plant`` updates plant alone; the README's mutation table is generated from
that file (``python -m runner readme``). ``--merge FILE`` folds the modules of a run report
written earlier (a ``results/mutation.json``, also from another checkout) into it without running.
A timed-out mutant counts as killed (the tests did not pass); "no tests" counts as survived.
``--modules`` limits the run to some modules (the report covers them and every module that kept
verdicts from an earlier run; "not checked" counts mutants without a verdict).
``--resume`` keeps ``build/mutation`` from the previous run, so mutmut reuses its verdicts for the
functions whose source did not change (it does not see changed tests: use it only while
iterating). docs/mutation.md lists the surviving mutants judged equivalent.
"""

from __future__ import annotations

import argparse
import ast
import io
import json
import os
import re
import shutil
import subprocess
import sys
import tarfile
import time
from datetime import datetime, timezone
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

ROOT = Path(__file__).resolve().parents[1]
WORK = ROOT / "build" / "mutation"
#: The committed per-module scores, merged over runs.
SCORES = ROOT / "benchmarks" / "results" / "mutation.json"
CORE = "fmu_src/auvtf"
STAGED = ("fmu_src/auvtf", "runner", "tests", "pyproject.toml", "benchmarks/mutmut_fast_first.py")
MODULES = ("so3", "plant", "transverse", "it2fls", "proposed", "comparison", "scenario",
           "controller", "predictor", "closed_loop", "signals", "registry")
TARGET_MODULES = ("so3", "plant", "transverse", "it2fls", "proposed", "comparison", "scenario")
TARGET = 0.90
DETECTED = ("killed", "timeout", "segfault", "caught by type check")


def stage(work: Path, worktree: bool) -> None:
    """The staged tree: HEAD's (or the working tree's) files of STAGED, fmu_src/auvtf as auvtf/."""
    if work.exists():
        shutil.rmtree(work)
    work.mkdir(parents=True)
    if worktree:
        names = subprocess.run(["git", "-C", str(ROOT), "ls-files", "-z", "--", *STAGED], check=True,
                               capture_output=True, text=True).stdout.split("\0")
        for name in filter(None, names):
            src = ROOT / name
            if src.is_file():
                (work / name).parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(src, work / name)
    else:
        data = subprocess.run(["git", "-C", str(ROOT), "archive", "--format=tar", "HEAD", "--", *STAGED],
                              check=True, capture_output=True).stdout
        with tarfile.open(fileobj=io.BytesIO(data)) as tar:
            tar.extractall(work, filter="data")
    (work / CORE).rename(work / "auvtf")
    shutil.rmtree(work / "fmu_src")
    (work / "benchmarks" / "mutmut_fast_first.py").rename(work / "mutmut_fast_first.py")
    shutil.rmtree(work / "benchmarks")
    if not (work / "pyproject.toml").read_text(encoding="utf-8").count("[tool.mutmut]"):
        raise SystemExit("mutation: pyproject.toml has no [tool.mutmut] section")


def mutmut_executable() -> List[str]:
    exe = Path(sys.executable).parent / "mutmut"
    if exe.exists():
        return [str(exe)]
    found = shutil.which("mutmut")
    if not found:
        raise SystemExit("mutation: mutmut is not installed: pip install -e '.[dev]' (mutmut==3.8.1)")
    return [found]


def load_meta(work: Path, module: str) -> Optional[dict]:
    path = work / "mutants" / "auvtf" / f"{module}.py.meta"
    if not path.exists():
        return None
    return json.loads(path.read_text(encoding="utf-8"))


def status_of(code) -> str:
    from mutmut.stats import status_by_exit_code
    return status_by_exit_code[code]


def run_mutmut(work: Path, modules: Sequence[str], max_children: int, log_path: Path) -> Tuple[int, List[float]]:
    """mutmut's exit status and the machine's 1-minute load average sampled once a minute (the
    run's time means little without the load it shared the CPUs with)."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "MUTANT_UNDER_TEST")}
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    cmd = mutmut_executable() + ["run", "--max-children", str(max_children)]
    if set(modules) != set(MODULES):
        cmd += [f"auvtf.{m}.*" for m in modules]
    print("mutation: " + " ".join(cmd[1:]) + f"  (in {work.relative_to(ROOT)}, log {log_path.relative_to(ROOT)})",
          flush=True)
    with open(log_path, "w", encoding="utf-8") as log:
        proc = subprocess.Popen(cmd, cwd=work, env=env, stdout=log, stderr=subprocess.STDOUT)
        last = time.monotonic()
        loads: List[float] = []
        while proc.poll() is None:
            time.sleep(2.0)
            if time.monotonic() - last >= 60.0:
                last = time.monotonic()
                loads.append(os.getloadavg()[0])
                done = total = 0
                for m in modules:
                    meta = load_meta(work, m)
                    if meta:
                        codes = meta["exit_code_by_key"].values()
                        total += len(codes)
                        done += sum(c is not None for c in codes)
                print(f"  ... {done} of {total} mutants checked (load average {loads[-1]:.1f})", flush=True)
    return proc.returncode, loads


def function_line(source: str, mutant: str) -> int:
    """The line of the def of the function a mutant belongs to (0 if not found)."""
    from mutmut.utils.format_utils import orig_function_and_class_names_from_key
    func, cls = orig_function_and_class_names_from_key(mutant)
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ClassDef) and cls == node.name:
            for sub in node.body:
                if isinstance(sub, (ast.FunctionDef, ast.AsyncFunctionDef)) and sub.name == func:
                    return sub.lineno
        if cls is None and isinstance(node, ast.Module):
            for sub in node.body:
                if isinstance(sub, (ast.FunctionDef, ast.AsyncFunctionDef)) and sub.name == func:
                    return sub.lineno
    return 0


def describe(work: Path, module: str, mutant: str) -> dict:
    """File, line and the changed line(s) of one mutant, from ``mutmut show``."""
    out = subprocess.run(mutmut_executable() + ["show", mutant], cwd=work, capture_output=True, text=True).stdout
    minus = [ln[1:] for ln in out.splitlines() if ln.startswith("-") and not ln.startswith("---")]
    plus = [ln[1:] for ln in out.splitlines() if ln.startswith("+") and not ln.startswith("+++")]
    source = (work / "auvtf" / f"{module}.py").read_text(encoding="utf-8")
    lines = source.splitlines()
    start = function_line(source, mutant)
    line = 0
    if minus:
        for i in range(max(start - 1, 0), len(lines)):
            if lines[i].strip() == minus[0].strip():
                line = i + 1
                break
    return {"mutant": mutant, "file": f"{CORE}/{module}.py", "line": line or start,
            "original": " / ".join(s.strip() for s in minus), "mutated": " / ".join(s.strip() for s in plus)}


def report(work: Path, modules: Sequence[str], seconds: float, max_children: int, source: str) -> dict:
    rows, survivors = [], {}
    for m in MODULES:
        meta = load_meta(work, m)
        if meta is None or (m not in modules and all(c is None for c in meta["exit_code_by_key"].values())):
            continue
        statuses: Dict[str, int] = {}
        for key, code in meta["exit_code_by_key"].items():
            s = status_of(code)
            statuses[s] = statuses.get(s, 0) + 1
        total = len(meta["exit_code_by_key"])
        killed = sum(statuses.get(s, 0) for s in DETECTED)
        durations = [d for d in meta.get("durations_by_key", {}).values() if d is not None]
        rows.append({"module": m, "total": total, "killed": killed, "statuses": statuses,
                     "score": killed / total if total else 1.0, "target": m in TARGET_MODULES,
                     "test_seconds": sum(durations)})
        survivors[m] = [describe(work, m, k) for k, c in sorted(meta["exit_code_by_key"].items())
                        if c is not None and status_of(c) not in DETECTED]
    total = sum(r["total"] for r in rows)
    killed = sum(r["killed"] for r in rows)
    this_run = sum(r["total"] for r in rows if r["module"] in modules)
    return {"date": datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"), "source": source,
            "max_children": max_children, "wall_seconds": seconds, "mutants": total, "killed": killed,
            "run_modules": list(modules), "run_mutants": this_run,
            "seconds_per_mutant": seconds / this_run if this_run else 0.0, "modules": rows, "survivors": survivors}


def markdown(res: dict) -> str:
    out = [f"# Mutation score ({res['date']}, {res['source']})", "",
           f"`python benchmarks/mutation.py`: mutmut 3.8.1, {res['max_children']} children, "
           f"this run: {res['run_mutants']} mutants of {', '.join(res['run_modules'])} in "
           f"{res['wall_seconds'] / 60:.1f} min wall ({res['seconds_per_mutant']:.2f} s per mutant, mutant "
           "generation and mutmut's stats run included). Killed includes timeouts; target >= 90 % in the "
           "modules marked *.", "",
           "| module | killed / total | score | survived | no tests | timeout | not checked |",
           "|---|---|---|---|---|---|---|"]
    for r in res["modules"]:
        st = r["statuses"]
        out.append(f"| {r['module']}{' *' if r['target'] else ''} | {r['killed']} / {r['total']} | "
                   f"{100 * r['score']:.1f} % | {st.get('survived', 0)} | {st.get('no tests', 0)} | "
                   f"{st.get('timeout', 0)} | {st.get('not checked', 0)} |")
    out.append(f"| **all** | {res['killed']} / {res['mutants']} | "
               f"{100 * res['killed'] / max(res['mutants'], 1):.1f} % | | | | |")
    out += ["", "## Surviving mutants", ""]
    for m, items in res["survivors"].items():
        if not items:
            continue
        out.append(f"### {m} ({len(items)})")
        out.append("")
        for s in items:
            out.append(f"- `{s['file']}:{s['line']}` `{s['mutant'].rpartition('.')[2]}`: "
                       f"`{s['original']}` -> `{s['mutated']}`")
        out.append("")
    return "\n".join(out) + "\n"


def score_entries(res: dict) -> Dict[str, dict]:
    """The score-file entries of a run report (``report``): the modules the run ran, not those
    that kept verdicts of an earlier run (``--resume``)."""
    source = res["source"]
    commit = source.rsplit(" ", 1)[-1] if source.startswith(("HEAD ", "working tree at ")) else None
    out = {}
    for r in res["modules"]:
        if r["module"] not in res["run_modules"]:
            continue
        st = r["statuses"]
        out[r["module"]] = {
            "killed": r["killed"], "total": r["total"], "score": r["score"],
            "survived": st.get("survived", 0), "no_tests": st.get("no tests", 0),
            "timeout": st.get("timeout", 0), "not_checked": st.get("not checked", 0),
            "commit": commit, "source": source, "date": res["date"], "run_wall_s": res["wall_seconds"],
            "run_modules": list(res["run_modules"]), "run_mutants": res.get("run_mutants"),
            "run_load_average": res.get("load_average_mean")}
    return out


def merge_scores(path: Path, entries: Dict[str, dict]) -> dict:
    """``entries`` merged into the score file at ``path`` (the other modules' entries kept), written
    back atomically; returns the file's new content."""
    doc = json.loads(path.read_text(encoding="utf-8")) if path.exists() else {}
    modules = dict(doc.get("modules", {}))
    modules.update(entries)
    order = {m: i for i, m in enumerate(MODULES)}
    doc = {"about": "mutation scores of fmu_src/auvtf per module, each from the last run of "
                    "benchmarks/mutation.py that ran it (merged by that script; null: not recorded)",
           "target": TARGET, "target_modules": list(TARGET_MODULES), "core_modules": list(MODULES),
           "modules": dict(sorted(modules.items(), key=lambda kv: order.get(kv[0], len(order))))}
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    os.replace(tmp, path)
    return doc


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--modules", nargs="+", choices=MODULES, default=list(MODULES),
                    help="mutate only these core modules (default: all)")
    ap.add_argument("--max-children", type=int, default=2, help="parallel mutant workers (default 2)")
    ap.add_argument("--worktree", action="store_true", help="stage the working tree's tracked files, not HEAD")
    ap.add_argument("--resume", action="store_true",
                    help="keep build/mutation and mutmut's cached verdicts (does not see changed tests)")
    ap.add_argument("--report-only", action="store_true",
                    help="only report the last run in build/mutation (the score file is not changed)")
    ap.add_argument("--merge", type=Path, default=None, metavar="FILE",
                    help="run nothing: merge the modules of a run report (results/mutation.json) into "
                         "benchmarks/results/mutation.json")
    args = ap.parse_args(argv)
    if args.merge is not None:
        doc = merge_scores(SCORES, score_entries(json.loads(args.merge.read_text(encoding="utf-8"))))
        print(f"mutation: {SCORES.relative_to(ROOT)}: " + ", ".join(
            f"{m} {e['killed']}/{e['total']}" for m, e in doc["modules"].items()))
        return 0
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short=12", "HEAD"], check=True,
                          capture_output=True, text=True).stdout.strip()
    source = f"working tree at {head}" if args.worktree else f"HEAD {head}"
    seconds, loads = 0.0, []
    if not args.report_only:
        if not (args.resume and WORK.exists()):
            stage(WORK, args.worktree)
        t0 = time.monotonic()
        code, loads = run_mutmut(WORK, args.modules, args.max_children, WORK / "mutmut.log")
        seconds = time.monotonic() - t0
        if code != 0:
            tail = (WORK / "mutmut.log").read_text(encoding="utf-8", errors="replace")[-3000:]
            print(re.sub(r"[^\n]*\r", "", tail))
            print(f"mutation: mutmut exited with status {code}")
            return 2
    res = report(WORK, args.modules, seconds, args.max_children, source)
    res["load_average_mean"] = sum(loads) / len(loads) if loads else None
    text = markdown(res)
    (ROOT / "results").mkdir(exist_ok=True)
    (ROOT / "results" / "mutation.json").write_text(json.dumps(res, indent=1) + "\n", encoding="utf-8")
    (ROOT / "benchmarks" / "results").mkdir(parents=True, exist_ok=True)
    (ROOT / "benchmarks" / "results" / "mutation.md").write_text(text, encoding="utf-8")
    if not args.report_only:
        merge_scores(SCORES, score_entries(res))
    print(text)
    below = [r["module"] for r in res["modules"] if r["target"] and r["score"] < TARGET]
    if below:
        print(f"mutation: below the {100 * TARGET:.0f} % target: {', '.join(below)}")
    return 1 if below else 0


if __name__ == "__main__":
    sys.exit(main())
