"""Ctrl-C at any moment: one line on stderr, exit status 130, never a traceback, the rows computed
so far kept as ``<controller>.partial.csv|json``, nothing under a final name, no empty directory
(issue 11, item 4; ``runner.common.interrupt``).

Every moment is a fresh ``python -m runner`` process. The test waits on the runner's events, never
on sleeps: ``AUVTF_TEST_EVENTS`` makes the runner (and its workers) write one line per event into a
pipe the test reads, the runner's own SIGINT handler writes ``sigint`` when the interrupt arrives,
and ``AUVTF_TEST_HOLD=EVENT`` makes the runner wait at EVENT until the interrupt has arrived, so it
cannot run past the moment. A moment is (send at, hold at): SIGINT is sent when the test reads the
event "send at"; "hold at" is the same event (the interrupt lands exactly there) or a later one
(the interrupt lands anywhere in between: in the imports, among the steps, while the files are
written). What must have been kept follows from the events the runner recorded before ``sigint``,
so no outcome depends on timing. SIGINT goes to the runner's process group (as a terminal's
Ctrl-C does) or to the runner alone (``kill -INT pid``).

The random moments come from ``random.Random(seed)``; the seed is in every assertion message and
``AUVTF_INTERRUPT_SEED=...`` repeats a session's choice.
"""

from __future__ import annotations

import json
import os
import random
import re
import shutil
import signal
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

import pytest

ROOT = Path(__file__).resolve().parents[1]
SEED = int(os.environ.get("AUVTF_INTERRUPT_SEED", random.SystemRandom().randrange(10 ** 6)))
ROWS = 8001                      # scenario1: 8000 steps of 0.1 s
STRIDE = ROWS // 100             # the master reports progress (an event) every 80 rows
RUN = "scenario1/proposed/gauss-seidel"
JOBS = 3                         # runner processes at a time


def _env(**extra: str) -> Dict[str, str]:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT / "fmu_src"), str(ROOT)]), **extra)
    env.pop("AUVTF_TEST_HOLD", None)
    return env


@dataclass
class Moment:
    """Send SIGINT when the event ``send_at`` is read; the runner holds at ``hold_at``."""

    send_at: Optional[str]
    hold_at: Optional[str] = None
    group: bool = True                   # to the process group (a terminal's Ctrl-C), else the pid
    earlier_files: bool = False          # complete results of an earlier run in place before

    def __str__(self) -> str:
        held = self.hold_at not in (None, self.send_at)
        where = f"send at {self.send_at!r}" + (f", hold at {self.hold_at!r}" if held else "")
        return f"[{where}{', to the pid' if not self.group else ''}" \
               f"{', earlier final files' if self.earlier_files else ''}; seed {SEED}]"


@dataclass
class Outcome:
    moment: Moment
    cwd: Path
    code: int
    stdout: str
    stderr: str
    events: List[str] = field(default_factory=list)

    def before_sigint(self) -> List[str]:
        return self.events[:self.events.index("sigint")] if "sigint" in self.events else self.events


def launch(cwd: Path, args: Sequence[str], moment: Moment, env: Optional[Dict[str, str]] = None) -> Outcome:
    """Run ``python -m runner ARGS`` in ``cwd`` with the event pipe; interrupt it at ``moment``."""
    cwd.mkdir(parents=True, exist_ok=True)
    read_end, write_end = os.pipe()
    hold = moment.hold_at if moment.hold_at is not None else moment.send_at
    extra = {"AUVTF_TEST_EVENTS": f"/dev/fd/{write_end}", **({"AUVTF_TEST_HOLD": hold} if hold else {})}
    proc = subprocess.Popen([sys.executable, "-m", "runner", *args], cwd=cwd, env={**(env or _env()), **extra},
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, pass_fds=(write_end,),
                            start_new_session=True, text=True)
    os.close(write_end)
    events: List[str] = []
    sent = False
    with os.fdopen(read_end, encoding="utf-8") as pipe:
        for line in pipe:                         # blocks until the runner (or a worker) writes
            events.append(line.rstrip("\n"))
            if not sent and events[-1] == moment.send_at:
                if moment.group:
                    os.killpg(proc.pid, signal.SIGINT)
                else:
                    proc.send_signal(signal.SIGINT)
                sent = True
    out, err = proc.communicate(timeout=300)
    return Outcome(moment, cwd, proc.returncode, out, err, events)


def run_all(jobs: Sequence[Tuple[Path, Sequence[str], Moment]]) -> List[Outcome]:
    with ThreadPoolExecutor(JOBS) as pool:
        return list(pool.map(lambda job: launch(*job), jobs))


def assert_one_line(o: Outcome, pattern: str) -> re.Match:
    """Exit 130, exactly one line on stderr matching ``pattern``, no traceback, nothing on stdout."""
    where = f"{o.moment}\nstderr: {o.stderr!r}\nevents: {o.events[-12:]}"
    assert o.code == 130, where
    assert "Traceback" not in o.stderr + o.stdout, where
    assert o.stderr.endswith("\n") and o.stderr.count("\n") == 1, where
    assert o.stdout == "", where
    assert o.events.count("sigint") == 1, where
    m = re.fullmatch(pattern, o.stderr.rstrip("\n"))
    assert m, where
    return m


def assert_tidy(o: Outcome, out: Path) -> None:
    """No temporary file and no empty directory under ``out`` (and no ``out`` if it stayed empty)."""
    if not out.exists():
        return
    for d, dirs, files in os.walk(out):
        assert dirs or files, f"{o.moment}: empty directory {d} left behind"
        tmp = [f for f in files if f.endswith(".tmp")] + [x for x in dirs if x.endswith(".tmp")]
        assert not tmp, f"{o.moment}: temporary files left in {d}: {tmp}"


# --------------------------------------------------------------------------- run

def _moments(rows_events: Sequence[str], rng: random.Random) -> List[Moment]:
    """At least 30 moments: imports, set-up, steps (random), writing; exact and in between."""
    exact = ["start", "imported cli", "parsed", "imported cosim", "instantiated", "stepping"]
    exact += sorted(rng.sample(rows_events[:-1], 12), key=rows_events.index) + [rows_events[-1]]
    exact += ["stepped", "writing", "wrote proposed.csv", "wrote proposed.json", "committing"]
    moments = [Moment(e, group=rng.random() < 0.7) for e in exact]
    for _ in range(3):                                   # somewhere in the imports and the set-up
        moments.append(Moment(rng.choice(["start", "imported cli", "parsed"]), "stepping"))
    for _ in range(3):                                   # somewhere among the steps
        i = rng.randrange(len(rows_events) - 4)
        moments.append(Moment(rows_events[i], rows_events[i + 3], group=rng.random() < 0.5))
    moments.append(Moment("stepped", "committing"))       # somewhere in the writing
    moments.append(Moment("writing", "committing", group=False))
    moments.append(Moment("committing", earlier_files=True))
    moments.append(Moment("wrote proposed.csv", earlier_files=True, group=False))
    return moments


def _rows_bounds(o: Outcome) -> Tuple[int, int]:
    """The rows the interrupted run must have kept, from the events before ``sigint``: (least, most)."""
    before = o.before_sigint()
    if "stepped" in before:
        return ROWS, ROWS
    done = [int(e.split()[1]) for e in before if e.startswith("rows ")]
    least = max(done, default=0)
    if "stepping" not in before:
        return 0, 0
    return least, min(least + STRIDE, ROWS)


def check_run(o: Outcome, control: List[str], earlier: Optional[Dict[str, bytes]]) -> None:
    d = o.cwd / "res" / "scenario1"
    m = assert_one_line(o, r"interrupted (?:at t = (\d+\.\d) s|before the first step|before the simulation "
                           r"started|at start-up|before the results were written)"
                           r"; (?:partial results \((\d+) of 8001 rows\) in (\S+)|nothing written)")
    least, most = _rows_bounds(o)
    where = f"{o.moment}: {o.stderr.strip()} (events before sigint: {o.before_sigint()[-3:]})"
    final = {name: (d / name).read_bytes() for name in ("proposed.csv", "proposed.json") if (d / name).exists()}
    assert final == (earlier or {}), where + ": files under the final names"
    assert_tidy(o, o.cwd / "res")
    partial = d / "proposed.partial.csv"
    if most == 0:                                        # interrupted before the first step
        assert m.group(2) is None and not partial.exists(), where
        assert earlier or not (o.cwd / "res").exists(), where
        return
    if least > 0:
        assert partial.exists(), where + ": stepping had begun, the rows must be kept"
    if not partial.exists():
        assert m.group(2) is None and least == 0, where
        return
    rows = int(m.group(2))
    assert least <= rows <= most, where
    assert Path(m.group(3)) == Path("res/scenario1/proposed.partial.csv"), where
    if rows < ROWS:
        assert m.group(1) == f"{rows * 0.1:.1f}", where
    meta = json.loads((d / "proposed.partial.json").read_text())
    assert meta["rows"] == meta["partial"]["rows"] == rows and meta["partial"]["interrupted"] is True, where
    assert meta["partial"]["rows_planned"] == ROWS and meta["csv"] == "proposed.partial.csv", where
    lines = partial.read_text().splitlines()
    assert lines == control[:rows + 1], where + ": the kept rows differ from those of a complete run"


def test_ctrl_c_at_30_moments_of_run(tmp_path):
    args = ["run", "scenario1", "--out", "res", "--no-build"]
    ctl = launch(tmp_path / "control", args, Moment(None))
    assert ctl.code == 0 and ctl.stderr == "" and "sigint" not in ctl.events, ctl.stderr
    d = ctl.cwd / "res" / "scenario1"
    assert sorted(p.name for p in d.iterdir()) == ["proposed.csv", "proposed.json"]
    control = (d / "proposed.csv").read_text().splitlines()
    assert len(control) == ROWS + 1
    rows_events = [e for e in ctl.events if e.startswith("rows ")]
    assert rows_events == [f"rows {k} {RUN}" for k in range(STRIDE, ROWS, STRIDE)] + [f"rows {ROWS} {RUN}"]
    for name in ("start", "imported cli", "parsed", "imported cosim", "instantiated", "stepping", "stepped",
                 "writing", "wrote proposed.csv", "wrote proposed.json", "committing"):
        assert name in ctl.events, f"the runner does not record the event {name!r}: {ctl.events[:12]}"

    moments = _moments(rows_events, random.Random(SEED))
    assert len(moments) >= 30
    earlier = {name: (d / name).read_bytes() for name in ("proposed.csv", "proposed.json")}
    jobs = []
    for i, moment in enumerate(moments):
        cwd = tmp_path / f"m{i:02d}"
        if moment.earlier_files:
            shutil.copytree(ctl.cwd / "res", cwd / "res")
        jobs.append((cwd, args, moment))
    outcomes = run_all(jobs)
    for o in outcomes:
        check_run(o, control, earlier if o.moment.earlier_files else None)
    phases = {"imports": 0, "steps": 0, "writing": 0}
    for o in outcomes:
        before = o.before_sigint()
        phases["writing" if "stepped" in before else "steps" if "stepping" in before else "imports"] += 1
    assert min(phases.values()) >= 5, phases


# --------------------------------------------------------------------------- compare

def test_ctrl_c_during_compare(tmp_path):
    args = ["compare", "--out", "res", "--scenario", "scenario1", "--controller", "proposed",
            "--controller", "comparison1", "--stop-time", "50", "--no-couplings", "--jobs", "2",
            "--no-build", "--no-progress"]
    held = f"rows 250 {RUN}"
    moments = [Moment(held), Moment(held, group=False), Moment("analyzing"), Moment("committing", group=False),
               Moment("imported cli")]
    outcomes = run_all([(tmp_path / f"c{i}", args, m) for i, m in enumerate(moments)])
    for o in outcomes:
        res = o.cwd / "res"
        study = [p.name for p in res.iterdir()] if res.exists() else []
        assert not {"metrics.csv", "metrics.json", "report.md", "figures"} & set(study), (o.moment, study)
        assert_tidy(o, res)
    runs, runs_pid, analyzing, committing, start = outcomes
    for o in (runs, runs_pid):
        m = assert_one_line(o, r"interrupted after (\d) of 2 runs; partial results (.*); "
                               r"no metrics, figures or report written")
        kept = dict((p, int(k)) for k, p in re.findall(r"\((\d+) of 501 rows\) in ([^\s,]+)", m.group(2)))
        assert kept.get(str(Path("res/scenario1/proposed.partial.csv"))) == 250, (o.moment, o.stderr)
        d = o.cwd / "res" / "scenario1"
        assert not (d / "proposed.csv").exists()
        other = d / "comparison1.csv"
        if other.exists():                               # finished before the interrupt: complete
            assert len(other.read_text().splitlines()) == 502 and int(m.group(1)) == 1
        for path, rows in kept.items():
            assert len((o.cwd / path).read_text().splitlines()) == rows + 1, (o.moment, path)
    for o in (analyzing, committing):
        assert_one_line(o, r"interrupted after all runs had finished \(their files are in res\); "
                           r"no metrics, figures or report written")
        names = sorted(p.name for p in (o.cwd / "res" / "scenario1").iterdir())
        assert names == ["comparison1.csv", "comparison1.json", "proposed.csv", "proposed.json"], names
    assert_one_line(start, r"interrupted at start-up; nothing written")
    assert not (start.cwd / "res").exists()


# --------------------------------------------------------------------------- export-osp

def test_ctrl_c_during_export_osp(tmp_path):
    args = ["export-osp", "scenario1", "--out", "osp", "--no-build"]
    ctl = launch(tmp_path / "control", args, Moment(None))
    assert ctl.code == 0, ctl.stderr
    earlier = {p.name: p.read_bytes() for p in (ctl.cwd / "osp").iterdir()}
    moments = [Moment("imported cosim"), Moment("exporting"), Moment("wrote export.json", group=False),
               Moment("committing"), Moment("committing", earlier_files=True)]
    jobs = []
    for i, moment in enumerate(moments):
        cwd = tmp_path / f"e{i}"
        if moment.earlier_files:
            shutil.copytree(ctl.cwd / "osp", cwd / "osp")
        jobs.append((cwd, args + ["--set", "controller.k1=0.6"], moment))
    for o in run_all(jobs):
        assert_one_line(o, r"interrupted before the system was written; nothing written to osp")
        osp = o.cwd / "osp"
        if o.moment.earlier_files:
            assert {p.name: p.read_bytes() for p in osp.iterdir()} == earlier, o.moment
        else:
            assert not osp.exists(), (o.moment, list(osp.iterdir()))
        assert_tidy(o, osp)


# --------------------------------------------------------------------------- validate

def test_ctrl_c_during_validate(tmp_path):
    ref = next((ROOT / "tests" / "reference" / "scenario1" / "proposed").glob("*_ref.csv"))
    args = ["validate", str(ref), "--reference", str(ref)]
    assert launch(tmp_path / "control", args, Moment(None)).code == 0
    for o in run_all([(tmp_path / f"v{i}", args, m) for i, m in
                      enumerate([Moment("parsed"), Moment("validating"), Moment("validated", group=False)])]):
        expected = ("interrupted at start-up; nothing written" if o.moment.send_at == "parsed" else
                    "interrupted before the comparison was complete; nothing reported")
        assert_one_line(o, re.escape(expected))


# --------------------------------------------------------------------------- fuzz

def _processes_mentioning(text: str) -> List[int]:
    found = []
    for proc in Path("/proc").iterdir():
        try:
            if proc.name.isdigit() and text.encode() in (proc / "cmdline").read_bytes():
                found.append(int(proc.name))
        except OSError:
            continue
    return found


@pytest.mark.parametrize("group", [True, False], ids=["process_group", "pid"])
def test_ctrl_c_during_fuzz(tmp_path, group):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    args = ["fuzz", "--cases", "300", "--batch", "100", "--jobs", "2", "--fmu", "TorqueSaturation",
            "--no-build", "--json", "res/fuzz.json"]
    # The third child starts once the first batch has finished: 100 or more cases are done.
    o = launch(tmp_path / "f", args, Moment("started TorqueSaturation 200..300", group=group),
               env=_env(TMPDIR=str(tmp)))
    m = assert_one_line(o, r"interrupted after (\d+) of 300 cases \(0 anomalies so far\); "
                           r"partial report in (\S+)")
    assert Path(m.group(2)) == Path("res/fuzz.partial.json")
    doc = json.loads((o.cwd / "res" / "fuzz.partial.json").read_text())
    cases = doc["fmus"]["TorqueSaturation"]["counts"]["cases"]
    assert doc["interrupted"] is True and doc["cases_done"] == cases == int(m.group(1)) >= 100
    assert not (o.cwd / "res" / "fuzz.json").exists()
    assert list(tmp.iterdir()) == [], "temporary directories left behind"
    assert _processes_mentioning(str(tmp)) == [], "child processes left running"
    assert_tidy(o, o.cwd / "res")
