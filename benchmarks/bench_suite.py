"""The benchmark suite: medians over repeated runs of everything the speed targets talk about.

    python benchmarks/bench_suite.py [--repeat N] [--quick] [--out FILE] [--controller NAME ...]

One command measures, for Scenario 1 with each controller: the in-process closed loop, the fmpy
co-simulation (Gauss-Seidel and Jacobi), the same FMUs under libcosim, the FMI call floor (the
real master over trivial FMUs with the same variables), the per-step cost of every FMU call and
of the master itself, the peak memory of one run, the growth with simulated time (1x, 4x, 16x)
and the end-to-end commands a user types (``python -m runner run scenario1``, ``compare``); and,
interleaved with Scenario 1's whole runs, the proposed controller through the FMUs on Scenario 1
with the 6-DOF plant and on the 0.01 s ``_fine`` scenarios (``OTHER_SCENARIOS``). It
prints one markdown report and writes it atomically to ``benchmarks/results/latest.md`` (the raw
samples to ``latest.json`` beside it, with their ``summary``: the headline numbers the README's
speed table is generated from by ``python -m runner readme``; both files are committed).
``--from-json FILE`` rewrites both from an earlier run's raw samples without measuring.
``benchmarks/README.md`` explains every row.

Everything runs on FMUs built by this script into a temporary directory (never ``build/fmu``),
so a concurrent build cannot change them under the measurement. No test asserts on timings:
the targets are checked here, on a machine described in the report.
"""
from __future__ import annotations

import argparse
import ctypes
import gc
import importlib.metadata as md
import json
import os
import platform
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import textwrap
import time
from ctypes import CFUNCTYPE, c_double, c_int, c_size_t, c_uint, c_void_p
from dataclasses import replace
from pathlib import Path
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

import bench_fmi_calls  # noqa: E402  (puts fmu_src, the repository and tests/ on sys.path)
from bench_fmi_calls import ROOT, build  # noqa: E402

import build_fmu  # noqa: E402

CONTROLLERS = ("proposed", "comparison1", "comparison2")
RESULTS = HERE / "results"
#: Targets of issues 5 and 16 (measured here, never by timed tests).
TARGET_WALL = 0.25           # s, Scenario 1 through the FMUs with the proposed controller (issue 16; 5: 0.5)
TARGET_WALL_OVER_FLOOR = 1.8  # that wall time / the call floor's wall time (issue 16)
TARGET_INPROC = 0.10         # s, the in-process closed loop, Scenario 1, proposed (issue 16)
TARGET_FMI_OVER_FLOOR = 2.0  # (co-sim loop - in-process) / call floor
TARGET_LIBCOSIM_RATIO = 2.0  # libcosim wall / fmpy wall
TARGET_COMPARE = 4.0         # s, `python -m runner compare` (6 runs; issue 16; 5: 10)
TARGET_PEAK_BYTES = 200e6    # peak RSS of one run
LINEAR_TOLERANCE = 0.20      # per-step time at 4x/16x within +-20 % of 1x counts as linear

pc = time.perf_counter
_ARRAY_FN = CFUNCTYPE(c_int, c_void_p, c_void_p, c_size_t, c_void_p)   # as runner/cosim/master.py
_DO_STEP_FN = CFUNCTYPE(c_int, c_void_p, c_double, c_double, c_int)


def log(msg: str) -> None:
    """Progress on stderr (the report goes to stdout)."""
    sys.stderr.write(f"[bench {time.strftime('%H:%M:%S')}] {msg}\n")
    sys.stderr.flush()


# =============================================================================== statistics

def med(xs: Sequence[float]) -> float:
    return statistics.median(xs) if xs else float("nan")


def spread(xs: Sequence[float], scale: float = 1.0, digits: int = 3) -> str:
    """'median (min-max)' of xs * scale; just the value for a single sample."""
    if not xs:
        return "n/a"
    m, lo, hi = med(xs) * scale, min(xs) * scale, max(xs) * scale
    if len(xs) == 1:
        return f"{m:.{digits}f}"
    return f"{m:.{digits}f} ({lo:.{digits}f}-{hi:.{digits}f})"


def verdict(ok: bool) -> str:
    return "PASS" if ok else "**FAIL**"


# =============================================================================== the machine

def _read(path: str) -> str:
    try:
        return Path(path).read_text()
    except OSError:
        return ""


def loadavg() -> Tuple[float, float, float]:
    parts = _read("/proc/loadavg").split()
    return tuple(float(x) for x in parts[:3]) if len(parts) >= 3 else (float("nan"),) * 3  # type: ignore


class CpuMeter:
    """Machine-wide CPU time (/proc/stat) versus this process and its children (os.times).

    ``others`` is the average number of CPUs that other processes kept busy over the interval:
    the number that says whether the medians were measured on a quiet machine.
    """

    HZ = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100

    @classmethod
    def snapshot(cls) -> Dict[str, float]:
        fields = _read("/proc/stat").split("\n", 1)[0].split()[1:]
        v = [int(x) for x in fields[:8]] + [0] * (8 - len(fields[:8]))
        user, nice, system, idle, iowait, irq, softirq, steal = v
        t = os.times()
        return {"busy": (user + nice + system + irq + softirq) / cls.HZ, "steal": steal / cls.HZ,
                "mine": t.user + t.system + t.children_user + t.children_system, "wall": time.monotonic()}

    @staticmethod
    def between(a: Dict[str, float], b: Dict[str, float]) -> Dict[str, float]:
        wall = max(b["wall"] - a["wall"], 1e-9)
        mine = b["mine"] - a["mine"]
        others = max(0.0, (b["busy"] - a["busy"]) - mine)
        return {"wall": wall, "mine_cpus": mine / wall, "other_cpus": others / wall,
                "steal_cpus": (b["steal"] - a["steal"]) / wall}


def cpu_description() -> Dict[str, Any]:
    info = _read("/proc/cpuinfo")
    def first(key: str) -> Optional[str]:
        m = re.search(rf"^{key}\s*:\s*(.*)$", info, re.M)
        return m.group(1).strip() if m else None
    mem = re.search(r"^MemTotal:\s*(\d+) kB", _read("/proc/meminfo"), re.M)
    flags = first("flags") or ""
    return {"model": first("model name") or platform.processor() or "unknown",
            "mhz": first("cpu MHz"), "cache": first("cache size"),
            "logical_cpus": os.cpu_count(),
            "usable_cpus": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
            "cores_per_socket": first("cpu cores"), "virtualized": "hypervisor" in flags.split(),
            "memory_gib": round(int(mem.group(1)) / 2**20, 1) if mem else None,
            "kernel": platform.release(), "platform": platform.platform()}


def versions() -> Dict[str, str]:
    import auvtf
    out = {"python": platform.python_version() + f" ({platform.python_implementation()})",
           "auvtf core": auvtf.CORE.describe()}
    for dist in ("numpy", "FMPy", "pythonfmu", "libcosimpy", "matplotlib", "scipy"):
        try:
            out[dist] = md.version(dist)
        except md.PackageNotFoundError:
            out[dist] = "not installed"
    return out


def git_state() -> str:
    """Commit and whether the work tree differs from it (read-only git)."""
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                              text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT,
                               capture_output=True, text=True, timeout=10).stdout.strip()
        n = len(dirty.splitlines())
        return f"{head}" + (f" + {n} modified file(s) in the work tree" if n else " (clean)")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


# =============================================================================== FMUs

FLOOR_TEMPLATE = '''\
"""Call-floor twin of {real}.fmu (benchmarks/bench_suite.py): the same variables, no math.

on_step is FmuBase's default: it returns the current outputs unchanged, so a doStep costs only
the FMI call, pythonfmu's dispatch and the glue's checks.
"""
from auvtf_fmi.base import FmuBase
{imports}


class {name}(FmuBase):
    description = "benchmark call floor: the variables of {real}, outputs held"
    VARIABLES = {variables}
'''


def build_fmus(tmp: Path, controllers: Sequence[str]) -> Tuple[Path, Path]:
    """The real FMUs (build_fmu.build_all) and the call-floor FMUs, under expected file names.

    The floor FMUs have unique model names (``BenchFloor*``: their scripts cannot clash with the
    real ones in the shared module cache) but are copied to ``AuvPlant.fmu`` and
    ``<controller FMU>.fmu``: the master finds FMUs by file name, loads the library named by the
    modelDescription's modelIdentifier and instantiates with the modelDescription's own GUID; it
    checks only the variables (names, causality, type, the set of outputs), which are identical.
    So the unmodified master runs over them.
    """
    real = tmp / "fmu"
    build_fmu.build_all(real, log=None)
    from auvtf.registry import CONTROLLERS as SPECS  # imported after the build (see Suite.run)
    src, out, floor = tmp / "floor_src", tmp / "floor_build", tmp / "floor_fmu"
    for d in (src, out, floor):
        d.mkdir(parents=True, exist_ok=True)
    # The script namespace must hold no other FmuBase subclass as deep as the model class
    # (pythonfmu picks the deepest one), hence the module import for PlantFmu.
    scripts = {"AuvPlant": ("BenchFloorAuvPlant", "from auvtf_fmi import models", "models.PlantFmu.VARIABLES")}
    for c in controllers:
        fmu_name = SPECS[c].fmu_name
        scripts[fmu_name] = (f"BenchFloor{fmu_name}",
                             "from auvtf.registry import CONTROLLERS\n"
                             "from auvtf_fmi.models import controller_variables",
                             f"controller_variables(CONTROLLERS[{c!r}])")
    for real_name, (name, imports, variables) in scripts.items():
        script = src / f"{name}.py"
        script.write_text(FLOOR_TEMPLATE.format(real=real_name, name=name, imports=imports, variables=variables))
        built = build(script, out, packages=build_fmu.DEFAULT_PACKAGES)[0]
        shutil.copyfile(built, floor / f"{real_name}.fmu")
    return real, floor


# =============================================================================== whole runs

def _timed(fn: Callable[[], Any]) -> Tuple[Any, float, float]:
    gc.collect()
    c0, t0 = time.process_time(), pc()
    out = fn()
    return out, pc() - t0, time.process_time() - c0


class LoopClock:
    """A progress callback that measures the stepping loop's CPU time (time.process_time, all
    threads of this process) between its first and its last report, extrapolated to the whole
    loop. CPU time does not count the time the process waited for a CPU, so on a loaded machine
    it is what the loop would take on an idle one (nearly: caches and SMT are still shared)."""

    def __init__(self) -> None:
        self.first: Optional[Tuple[int, float]] = None
        self.last: Optional[Tuple[int, float]] = None
        self.marks: List[Tuple[int, float]] = []     # every report: (rows done, CPU time)

    def __call__(self, done: int, total: int) -> None:
        now = time.process_time()
        self.marks.append((done, now))
        if self.first is None:
            self.first = (done, now)
        elif done == total:
            self.last = (done, now)

    def late_over_early(self) -> float:
        """CPU time per step of the last quarter of the run over that of its second quarter.

        The growth within one run (the first quarter holds the start transient, so it is left
        out); 1.0 = no slow-down as simulated time advances.
        """
        if len(self.marks) < 8:
            return float("nan")
        total = self.marks[-1][0]

        def rate(lo: float, hi: float) -> float:
            pts = [m for m in self.marks if lo * total <= m[0] <= hi * total]
            (d0, c0), (d1, c1) = pts[0], pts[-1]
            return (c1 - c0) / (d1 - d0)
        return rate(0.75, 1.0) / rate(0.25, 0.5)

    def cpu(self) -> float:
        if self.first is None or self.last is None or self.last[0] <= self.first[0]:
            return float("nan")
        (d0, c0), (d1, c1) = self.first, self.last
        return (c1 - c0) * d1 / (d1 - d0)


def sample_inproc(sc: Any, controller: str) -> Dict[str, float]:
    """closed_loop.simulate; its progress callback (called every step) costs ~0.2 % here."""
    from auvtf import closed_loop
    clock = LoopClock()
    _, wall, cpu = _timed(lambda: closed_loop.simulate(sc, controller, progress=clock))
    return {"wall": wall, "cpu": cpu, "loop_cpu": clock.cpu(), "steps": sc.steps}


def sample_fmpy(sc: Any, controller: str, fmu_dir: Path, algorithm: str = "gauss-seidel") -> Dict[str, float]:
    from runner.cosim import master
    clock = LoopClock()
    r, wall, cpu = _timed(lambda: master.simulate(sc, controller, None, None, algorithm, clock, fmu_dir))
    return {"wall": r.wall_time, "loop": r.loop_time, "outer": wall, "cpu": cpu, "loop_cpu": clock.cpu(),
            "late_over_early": clock.late_over_early(), "steps": r.steps}


#: The other scenarios the table shows through the FMUs (issue 16): Scenario 1 on the 6-DOF plant and
#: the 0.01 s ``_fine`` scenarios, each timed with the proposed controller.
OTHER_SCENARIOS = ("scenario1_6dof", "scenario1_fine", "scenario2_fine")
OTHER_CONTROLLER = "proposed"


def sample_scenario_file(name: str, fmu_dir: Path, controller: str = OTHER_CONTROLLER) -> Dict[str, Any]:
    """One bundled scenario file through the FMUs (fmpy, Gauss-Seidel), loaded and with its
    parameter overrides and faults as ``python -m runner run NAME`` uses them."""
    from runner.cosim import master, scenarios
    spec = scenarios.load(name)
    clock = LoopClock()
    r, wall, cpu = _timed(lambda: master.simulate(spec.scenario, controller, spec.controller_overrides(controller),
                                                  spec.plant_overrides(), "gauss-seidel", clock, fmu_dir,
                                                  spec.faults))
    return {"wall": r.wall_time, "loop": r.loop_time, "outer": wall, "cpu": cpu, "steps": r.steps,
            "step_s": spec.scenario.step, "plant": str(spec.plant_overrides().get("model", "attitude"))}


def sample_libcosim(sc: Any, controller: str, fmu_dir: Path) -> Dict[str, float]:
    from runner.cosim.libcosim_engine import run_libcosim
    clock = LoopClock()
    r, wall, cpu = _timed(lambda: run_libcosim(sc, controller, progress=clock, fmu_dir=fmu_dir))
    return {"wall": r.wall_time, "loop": r.loop_time, "outer": wall, "cpu": cpu, "loop_cpu": clock.cpu(),
            "late_over_early": clock.late_over_early(), "steps": r.steps}


#: Runs one command and reports getrusage(RUSAGE_CHILDREN) for it. Why a launcher: Linux's
#: ru_maxrss of a child includes the RSS of the process image it replaced at exec, i.e. a copy
#: of the parent (this suite, 100+ MB after its runs), so every child of the suite would "peak"
#: at the suite's size. The launcher is a bare interpreter (-S, ~10 MB, reported as floor_kib):
#: what it reports for its single child is that child's own peak (and its descendants').
LAUNCHER = textwrap.dedent('''\
    import json, resource, subprocess, sys, time
    t0 = time.perf_counter()
    rc = subprocess.call(sys.argv[2:])
    wall = time.perf_counter() - t0
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    floor = next((int(l.split()[1]) for l in open("/proc/self/status") if l.startswith("VmHWM:")), 0)
    with open(sys.argv[1], "w") as f:
        json.dump({"rc": rc, "wall": wall, "maxrss_kib": ru.ru_maxrss, "floor_kib": floor,
                   "cpu": ru.ru_utime + ru.ru_stime}, f)
''')


def run_child(cmd: Sequence[str], env: Optional[Dict[str, str]] = None) -> Dict[str, Any]:
    """Run a command through LAUNCHER: its wall time, exit code (negative: killed by that
    signal), output, CPU time and peak RSS (ru_maxrss, KiB on Linux: the maximum over the
    command and the descendants it waited for)."""
    with tempfile.TemporaryDirectory(prefix="auvtf_bench_child_") as d:
        report = Path(d, "rusage.json")
        out_p, err_p = Path(d, "stdout"), Path(d, "stderr")
        with open(out_p, "wb") as out, open(err_p, "wb") as err:
            rc = subprocess.call([sys.executable, "-S", "-c", LAUNCHER, str(report), *cmd],
                                 stdout=out, stderr=err, cwd=ROOT, env=env)
        stdout = out_p.read_text("utf-8", "replace")
        stderr = err_p.read_text("utf-8", "replace")
        if rc != 0 or not report.is_file():
            raise ChildFailed(f"launcher for {' '.join(cmd[1:4])} failed ({rc}): {stderr.strip()[-300:]}")
        res = json.loads(report.read_text())
    res.update(stdout=stdout, stderr=stderr)
    return res


class ChildFailed(RuntimeError):
    """A measured command exited with a non-zero status (or was killed by a signal)."""


def _checked(res: Dict[str, Any], what: str) -> Dict[str, Any]:
    if res["rc"] != 0:
        tail = (res["stderr"].strip().splitlines() or res["stdout"].strip().splitlines() or ["?"])[-1]
        how = f"signal {-res['rc']}" if res["rc"] < 0 else f"status {res['rc']}"
        out = " | ".join(ln.strip() for ln in res["stdout"].strip().splitlines()[-4:])
        exc = ChildFailed(f"{what}: {how}: {tail.strip()} (after {res['wall']:.2f} s; last output: {out or 'none'})")
        exc.output = res["stdout"] + "\n--- stderr ---\n" + res["stderr"]  # type: ignore[attr-defined]
        raise exc
    return res


#: Failed attempts of measured commands (retried, then reported).
FAILURES: List[str] = []
#: Runs that completed (results written) and then died at interpreter exit.
EXIT_CRASHES: List[str] = []
#: Why a process that loaded pythonfmu FMUs can die at exit (found with valgrind while writing
#: this suite): pythonfmu 0.7.0's FMU library keeps a namespace-scope
#: ``std::shared_ptr<PyState> pyState``; at exit(), glibc runs the C++ static destructors of
#: dlopen'ed libraries (__cxa_atexit) before the libraries' ``__attribute__((destructor))``
#: functions (_dl_fini), so ``onLibraryUnload -> finalizePythonInterpreter`` assigns nullptr to
#: the already destroyed shared_ptr: it decrements a count in freed memory (valgrind: "Invalid
#: read of size 4 ... in finalizePythonInterpreter, a block of size 128 free'd by
#: __run_exit_handlers, alloc'd in pythonfmu::createInstance") and can free it again. Whether
#: that aborts ("corrupted double-linked list", SIGABRT, typically inside libgfortran's fini)
#: depends on the heap layout: environment size, paths, cwd. This suite ends with os._exit.
PYTHONFMU_EXIT_CRASH = "pythonfmu 0.7.0 use-after-free at exit (see bench_suite.PYTHONFMU_EXIT_CRASH)"


def retrying(fn: Callable[[], Dict[str, Any]], attempts: int = 3) -> Dict[str, Any]:
    """fn() until it succeeds (at most ``attempts`` times); each failure is kept for the report."""
    for i in range(attempts):
        try:
            return fn()
        except ChildFailed as exc:
            FAILURES.append(str(exc))
            log(f"  FAILED ({i + 1}/{attempts}): {exc}")
            output = getattr(exc, "output", "")
            if output:
                log("  its output:\n    " + "\n    ".join(output.strip().splitlines()[-40:]))
    raise RuntimeError(f"giving up after {attempts} failures: {FAILURES[-1]}")


_RUN_LINE = re.compile(r"wall time\s+([\d.]+) s \(stepping loop ([\d.]+) s\)")
#: compare's summary line, e.g. "6 runs (54000 steps) in 5.0 s on 2 processes; total 10.2 s" or
#: "25 runs (234000 steps; 16 of them under Jacobi couplings, 3 with faults) in ..." (the last
#: number is the time with metrics, figures and report; its wording has varied).
_COMPARE_LINE = re.compile(r"^(\d+) runs \((\d+) steps[^)]*\) in ([\d.]+) s on (\d+) process(?:es)?;.*?([\d.]+) s\s*$",
                           re.M)


def compare_command(sample: Mapping[str, Any]) -> str:
    """The command line of a ``compare`` sample (or summary)."""
    return " ".join(["python -m runner compare", *sample.get("args", [])])


def cache_note(sample: Mapping[str, Any]) -> str:
    """What the floor cache held for a ``compare`` sample: " (floor cache warm)", or "" if unknown."""
    state = CACHE_STATES.get(sample.get("cache") or "")
    return "" if state is None else f" ({state})"


def sample_e2e(controller: str, fmu_dir: Path, out: Path) -> Dict[str, Any]:
    """One ``python -m runner run scenario1``. A process that printed its whole summary (the
    results are written by then) but then died at interpreter exit is a valid timing sample:
    it is kept and flagged ``crashed_at_exit`` (see PYTHONFMU_EXIT_CRASH)."""
    what = f"runner run scenario1 --controller {controller}"
    res = run_child([sys.executable, "-m", "runner", "run", "scenario1", "--controller", controller,
                     "--out", str(out), "--no-progress", "--fmu-dir", str(fmu_dir)])
    m = _RUN_LINE.search(res["stdout"])
    crashed = res["rc"] != 0 and m is not None and f"{controller}.json" in res["stdout"]
    if not crashed:
        _checked(res, what)
    else:
        how = f"signal {-res['rc']}" if res["rc"] < 0 else f"status {res['rc']}"
        tail = (res["stderr"].strip().splitlines() or ["?"])[-1].strip()
        EXIT_CRASHES.append(f"{what}: {how} at exit, after writing its results: {tail}")
        log(f"  crashed at exit ({how}: {tail}); timing kept")
    return {"wall": res["wall"], "simulate_wall": float(m.group(1)) if m else None,
            "loop": float(m.group(2)) if m else None, "maxrss_kib": res["maxrss_kib"],
            "rebuilt": "built " in res["stdout"] + res["stderr"], "crashed_at_exit": crashed}


def sample_imports() -> Dict[str, Any]:
    res = _checked(run_child([sys.executable, "-c", "import runner.cli, runner.cosim.master, runner.cosim.results, "
                              "runner.study.summary, runner.cosim.scenarios, runner.common.progress"]), "import runner")
    return {"wall": res["wall"], "maxrss_kib": res["maxrss_kib"]}


#: The options of the ``compare`` the target was set for: the paper's 6 runs (both scenarios x three
#: controllers), without the Jacobi-coupling and fault runs the full command adds.
COMPARE_PAPER = ("--no-couplings", "--no-faults")


#: What the floor cache (runner.study.floor_cache) holds when a ``compare`` sample starts.
CACHE_STATES = {"warm": "floor cache warm", "empty": "first run: floor cache empty"}


def sample_compare(fmu_dir: Path, out: Path, cache: Path, args: Sequence[str] = ()) -> Dict[str, Any]:
    """One ``python -m runner compare [args]`` process, its wall time split by its summary line.

    ``cache`` is its floor cache (``AUVTF_CACHE_DIR``): the sample is "empty" if it holds no
    floor yet (the process computes them), else "warm" (every later compare on a machine)."""
    shutil.rmtree(out, ignore_errors=True)
    state = "warm" if any(cache.glob("floors/*.json")) else "empty"
    res = _checked(run_child([sys.executable, "-m", "runner", "compare", "--out", str(out), "--no-progress",
                              "--fmu-dir", str(fmu_dir), *args], env={**os.environ, "AUVTF_CACHE_DIR": str(cache)}),
                   "runner compare")
    m = _COMPARE_LINE.search(res["stdout"])
    d: Dict[str, Any] = {"wall": res["wall"], "maxrss_kib": res["maxrss_kib"], "cpu": res["cpu"],
                         "rebuilt": "built " in res["stdout"] + res["stderr"], "args": list(args), "cache": state}
    if m:
        d.update(runs=int(m.group(1)), steps=int(m.group(2)), runs_time=float(m.group(3)),
                 processes=int(m.group(4)), total=float(m.group(5)))
        d["analysis"] = d["total"] - d["runs_time"]
        d["startup"] = d["wall"] - d["total"]
    return d


MEMORY_CHILD = textwrap.dedent('''\
    import json, resource, sys, time
    from pathlib import Path

    def status(key):
        for line in open("/proc/self/status"):
            if line.startswith(key + ":"):
                return int(line.split()[1])   # KiB

    mode, controller, fmu_dir, trace = sys.argv[1], sys.argv[2], Path(sys.argv[3]), sys.argv[4] == "1"
    from auvtf.scenario import paper_scenario
    sc = paper_scenario(1)
    if mode == "inproc":
        from auvtf.closed_loop import simulate
        run = lambda: simulate(sc, controller)
    elif mode == "fmpy":
        from runner.cosim.master import simulate
        run = lambda: simulate(sc, controller, fmu_dir=fmu_dir)
    else:
        from runner.cosim.libcosim_engine import run_libcosim
        run = lambda: run_libcosim(sc, controller, fmu_dir=fmu_dir)
    rss_before = status("VmRSS")
    if trace:
        import tracemalloc
        tracemalloc.start()
    t0 = time.perf_counter()
    result = run()
    wall = time.perf_counter() - t0
    out = {"rss_before_kib": rss_before, "hwm_kib": status("VmHWM"), "wall": wall,
           "self_maxrss_kib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss}
    if trace:
        out["traced_peak"] = tracemalloc.get_traced_memory()[1]
    data = getattr(result, "data", None)
    out["result_bytes"] = int(data.nbytes) if data is not None else None
    print(json.dumps(out))
    import atexit, os
    atexit._run_exitfuncs()   # Python callbacks (the master's clean-up), then skip the C-level
    sys.stdout.flush()        # exit handlers: pythonfmu 0.7.0 may crash there (PYTHONFMU_EXIT_CRASH)
    os._exit(0)
''')


def sample_memory(mode: str, controller: str, fmu_dir: Path, trace: bool) -> Dict[str, Any]:
    res = _checked(run_child([sys.executable, "-c", MEMORY_CHILD, mode, controller, str(fmu_dir),
                              "1" if trace else "0"]), f"memory probe {mode}")
    d = json.loads(res["stdout"].strip().splitlines()[-1])
    d["maxrss_kib"] = res["maxrss_kib"]
    return d


# =============================================================================== per-step costs

#: A timed call longer than this multiple of the median call is taken as preempted (the process
#: lost its CPU meanwhile) and left out of the per-call mean; how many were left out is reported.
PREEMPTED = 10.0


def robust_mean(xs: Sequence[float], overhead: float) -> Tuple[float, float]:
    """(mean of the calls not longer than PREEMPTED x the median, minus the timer overhead;
    fraction of calls left out)."""
    if not xs:
        return float("nan"), 0.0
    cut = PREEMPTED * statistics.median(xs)
    kept = [x for x in xs if x <= cut]
    return sum(kept) / len(kept) - overhead, 1.0 - len(kept) / len(xs)


def timer_overhead(n: int = 50_000) -> float:
    """Mean of (b - a) for ``a = pc(); b = pc()``: what every timed interval includes besides
    the timed call itself (subtracted from the per-call means)."""
    acc = 0.0
    for _ in range(n):
        a = pc()
        b = pc()
        acc += b - a
    return acc / n


def inproc_breakdown(sc: Any, controller: str, overhead: float) -> Dict[str, float]:
    """The loop of ``auvtf.closed_loop.simulate`` (Gauss-Seidel), each part timed per call.

    Seconds per call (robust means, see PREEMPTED): plant.outputs(), controller.step(),
    plant.step(); the CPU time of the whole instrumented loop; and the row-to-column
    transposition (once per run) that ``simulate`` does after its loop.
    """
    from auvtf.closed_loop import column_names, make_params
    from auvtf.plant import PlantParams, Remus100Attitude, initial_state
    from auvtf.registry import controller_spec

    spec = controller_spec(controller)
    pparams = make_params(PlantParams, None)
    ctrl = spec.model(make_params(spec.params, None))
    phi, theta, psi = sc.initial_euler
    plant = Remus100Attitude(pparams, initial_state(phi, theta, psi, sc.initial_omega, roll_mode=pparams.roll_mode))
    rows: List[tuple] = []
    h, n = sc.step, sc.steps
    applied_prev = (0.0, 0.0)
    t_out: List[float] = []
    t_ctrl: List[float] = []
    t_plant: List[float] = []
    gc.collect()
    for k in range(n + 1):
        t = sc.time(k)
        a = pc()
        y = plant.outputs()
        b = pc()
        theta_d, psi_d = sc.setpoint(t)
        c = pc()
        cmd = ctrl.step(t, y.rotation, y.omega, theta_d, psi_d, applied_prev)
        d = pc()
        applied = sc.saturate(cmd)
        dist = sc.disturbance(t)
        rows.append((t,) + y.values() + ctrl.output_values()
                    + (theta_d, psi_d, applied[0], applied[1], dist[0], dist[1], dist[2]))
        if k < n:
            e = pc()
            plant.step(h, applied, dist)
            t_plant.append(pc() - e)
        applied_prev = applied
        t_out.append(b - a)
        t_ctrl.append(d - c)
    names = column_names(controller)
    a = pc()
    {name: [row[i] for row in rows] for i, name in enumerate(names)}
    t_cols = pc() - a
    out = {"columns_once": t_cols}
    for key, xs in (("plant_outputs", t_out), ("controller_step", t_ctrl), ("plant_step", t_plant)):
        out[key], out[f"{key}_preempted"] = robust_mean(xs, overhead)
    return out


class _Raw:
    """One FMU instance (tests/fmi_host.Instance) plus raw FMI functions taking plain addresses,
    as the runner's master calls them."""

    _unzipped: Dict[str, str] = {}

    def __init__(self, path: Path, name: str, unzip_root: Path, **params: Any) -> None:
        from fmpy import extract, read_model_description
        from fmi_host import Instance

        key = str(path)
        if key not in self._unzipped:
            target = tempfile.mkdtemp(prefix=f"{path.stem}_", dir=unzip_root)
            extract(key, unzipdir=target)
            self._unzipped[key] = target
        self.inst = Instance(self._unzipped[key], read_model_description(key), name=name)
        self.inst.init(**params)
        dll = self.inst.fmu.dll
        addr = lambda fn: ctypes.cast(getattr(dll, fn), c_void_p).value  # noqa: E731
        self.get = _ARRAY_FN(addr("fmi2GetReal"))
        self.set = _ARRAY_FN(addr("fmi2SetReal"))
        self.step = _DO_STEP_FN(addr("fmi2DoStep"))
        self.c = self.inst.fmu.component

    def vrs(self, names: Sequence[str]) -> Any:
        return (c_uint * len(names))(*(self.inst.var[n].valueReference for n in names))

    def close(self) -> None:
        self.inst.close()


class Replay:
    """One FMU driven through a whole Scenario 1 run by recorded inputs (``inputs[k]`` at
    t_k), with the master's raw calls: per communication point set (if ``set_at(k)``), doStep
    (if ``step_at(k)``) and get, in the order the master calls them (plant: get, set, doStep;
    controller: set, doStep, get)."""

    def __init__(self, path: Path, role: str, inputs: Any, in_names: Sequence[str], out_names: Sequence[str],
                 sc: Any, unzip_root: Path, params: Dict[str, Any]) -> None:
        import numpy as np
        self.path, self.role, self.sc = path, role, sc
        self.unzip_root, self.params = unzip_root, params
        self.inputs = np.ascontiguousarray(inputs, dtype=np.float64)
        self.in_names, self.out_names = list(in_names), list(out_names)

    def _open(self) -> Tuple[_Raw, tuple]:
        fmu = _Raw(self.path, self.role, self.unzip_root, **self.params)
        vin, vout = fmu.vrs(self.in_names), fmu.vrs(self.out_names)
        outs = (c_double * len(self.out_names))()
        self._keep = (vin, vout, outs)
        return fmu, (ctypes.addressof(vin), len(self.in_names), ctypes.addressof(vout), len(self.out_names),
                     ctypes.addressof(outs), outs)

    def timed(self, overhead: float) -> Dict[str, float]:
        """Per-call robust means (seconds) of set, doStep and get, each call timed."""
        fmu, (a_vin, nin, a_vout, nout, a_out, outs) = self._open()
        try:
            get, set_, step, c = fmu.get, fmu.set, fmu.step, fmu.c
            base, row = self.inputs.ctypes.data, 8 * nin
            n, h, time_of = self.sc.steps, self.sc.step, self.sc.time
            plant = self.role == "plant"
            tg: List[float] = []
            ts: List[float] = []
            tst: List[float] = []
            gc.collect()
            for k in range(n + 1):
                t = time_of(k)
                if plant:
                    a = pc()
                    s1 = get(c, a_vout, nout, a_out)
                    b = pc()
                    tg.append(b - a)
                    s2 = s3 = 0
                    if k < n:
                        a = pc()
                        s2 = set_(c, a_vin, nin, base + k * row)
                        b = pc()
                        s3 = step(c, t, h, 1)
                        d = pc()
                        ts.append(b - a)
                        tst.append(d - b)
                else:
                    a = pc()
                    s2 = set_(c, a_vin, nin, base + k * row)
                    b = pc()
                    s3 = step(c, t, h, 1)
                    d = pc()
                    s1 = get(c, a_vout, nout, a_out)
                    e = pc()
                    ts.append(b - a)
                    tst.append(d - b)
                    tg.append(e - d)
                if s1 or s2 or s3:
                    raise RuntimeError(f"{self.path.name}: status {s1}/{s2}/{s3} at t = {t}")
            out: Dict[str, float] = {"last": list(outs)}  # type: ignore[dict-item]
            for key, xs in (("get", tg), ("set", ts), ("step", tst)):
                out[key], out[f"{key}_preempted"] = robust_mean(xs, overhead)
            return out
        finally:
            fmu.close()

    def block(self) -> Dict[str, float]:
        """The same calls without per-call timers: total wall and CPU seconds of the run."""
        fmu, (a_vin, nin, a_vout, nout, a_out, outs) = self._open()
        try:
            get, set_, step, c = fmu.get, fmu.set, fmu.step, fmu.c
            base, row = self.inputs.ctypes.data, 8 * nin
            n, h, time_of = self.sc.steps, self.sc.step, self.sc.time
            gc.collect()
            c0, t0 = time.process_time(), pc()
            if self.role == "plant":
                for k in range(n + 1):
                    t = time_of(k)
                    s1 = get(c, a_vout, nout, a_out)
                    if k < n:
                        s2 = set_(c, a_vin, nin, base + k * row)
                        s3 = step(c, t, h, 1)
                        if s2 or s3:
                            raise RuntimeError(f"{self.path.name}: status {s2}/{s3} at t = {t}")
                    if s1:
                        raise RuntimeError(f"{self.path.name}: getReal status {s1} at t = {t}")
            else:
                for k in range(n + 1):
                    t = time_of(k)
                    s1 = set_(c, a_vin, nin, base + k * row)
                    s2 = step(c, t, h, 1)
                    s3 = get(c, a_vout, nout, a_out)
                    if s1 or s2 or s3:
                        raise RuntimeError(f"{self.path.name}: status {s1}/{s2}/{s3} at t = {t}")
            return {"block": pc() - t0, "block_cpu": time.process_time() - c0}
        finally:
            fmu.close()


def replays(sc: Any, controller: str, traj: Dict[str, Any], fmu_dir: Path, unzip_root: Path) -> Tuple[Replay, Replay]:
    """The plant and controller FMUs of ``fmu_dir`` replaying the recorded trajectory ``traj``
    (columns of an in-process run): the plant gets the applied torques and disturbance, the
    controller the plant outputs, the setpoint and the torques applied over the previous
    interval, exactly as the master hands them over."""
    import numpy as np
    from auvtf import plant as plant_model
    from auvtf.controller import INPUTS
    from auvtf.registry import controller_spec
    from runner.cosim.master import CONTROLLER_RUNNER_INPUTS, PLANT_INPUT_SOURCES

    p_in = [s.name for s in plant_model.INPUTS]
    p_inputs = np.column_stack([traj[f"runner.{PLANT_INPUT_SOURCES[n]}"] for n in p_in])
    phi, theta, psi = sc.initial_euler
    wx, wy, wz = sc.initial_omega
    plant = Replay(fmu_dir / "AuvPlant.fmu", "plant", p_inputs, p_in, [s.name for s in plant_model.OUTPUTS], sc,
                   unzip_root, dict(phi0=phi, theta0=theta, psi0=psi, omega_x0=wx, omega_y0=wy, omega_z0=wz))
    c_in = [s.name for s in INPUTS]
    cols = []
    for name in c_in:
        if name in ("tau_y_applied", "tau_z_applied"):   # applied over the previous interval
            cols.append(np.concatenate(([0.0], traj[f"runner.{name}"][:-1])))
        elif name in CONTROLLER_RUNNER_INPUTS:
            cols.append(traj[f"runner.{name}"])
        else:
            cols.append(traj[f"plant.{name}"])
    spec = controller_spec(controller)
    ctrl = Replay(fmu_dir / f"{spec.fmu_name}.fmu", "controller", np.column_stack(cols), c_in,
                  [s.name for s in spec.model.outputs_signals], sc, unzip_root, {})
    return plant, ctrl


def per_step_costs(sc: Any, controller: str, real: Path, floor: Path, unzip_root: Path,
                   passes: int) -> Dict[str, Any]:
    """Median over ``passes`` of every per-call mean (seconds) and block total of one run."""
    from auvtf import closed_loop

    import numpy as np
    traj = {k: np.asarray(v, dtype=float) for k, v in closed_loop.simulate(sc, controller).items()}
    rp, rc = replays(sc, controller, traj, real, unzip_root)
    fp, fc = replays(sc, controller, traj, floor, unzip_root)
    groups = {"plant": rp, "ctrl": rc, "floor_plant": fp, "floor_ctrl": fc}
    samples: Dict[str, List[Dict[str, float]]] = {k: [] for k in ("inproc", *groups)}
    replay_error = 0.0
    for _ in range(passes):
        ov = timer_overhead()
        samples["inproc"].append(inproc_breakdown(sc, controller, ov))
        for key, rep in groups.items():
            x = rep.timed(ov)
            x.update(rep.block())
            if key == "ctrl":   # the replay must reproduce the in-process command (same branches)
                last = x["last"]
                replay_error = max(replay_error, abs(last[rep.out_names.index("tau_y_cmd")]
                                                     - float(traj["controller.tau_y_cmd"][-1])))
            del x["last"]
            samples[key].append(x)
    out: Dict[str, Any] = {group: {key: med([s[key] for s in ss]) for key in ss[0]} for group, ss in samples.items()}
    out["replay_error"] = replay_error
    return out


# =============================================================================== the suite

class Suite:
    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args
        self.repeat = 1 if args.quick else args.repeat
        self.few = 1 if args.quick else max(1, min(self.repeat, 3))
        self.controllers = tuple(args.controller or CONTROLLERS)
        self.data: Dict[str, Any] = {"repeat": self.repeat, "quick": args.quick, "controllers": self.controllers}
        self.sections: Dict[str, Dict[str, float]] = {}

    def section(self, name: str, fn: Callable[[], Any]) -> Any:
        log(f"{name} ...")
        a = CpuMeter.snapshot()
        t0 = pc()
        out = fn()
        self.sections[name] = dict(CpuMeter.between(a, CpuMeter.snapshot()), seconds=pc() - t0)
        log(f"{name}: {pc() - t0:.1f} s (other processes: {self.sections[name]['other_cpus']:.2f} CPUs)")
        return out

    def run(self) -> str:
        args = self.args
        self.data["load_start"] = loadavg()
        meter0 = CpuMeter.snapshot()
        t_start = pc()
        self.data["machine"] = cpu_description()
        self.data["versions"] = versions()
        self.data["git"] = git_state()
        self.data["started"] = time.strftime("%Y-%m-%d %H:%M:%S %Z")
        with tempfile.TemporaryDirectory(prefix="auvtf_bench_") as tmpd:
            tmp = Path(tmpd)
            real, floor = self.section("build FMUs", lambda: build_fmus(tmp, self.controllers))
            # auvtf is imported only now, right after the build: the FMUs embed what is loaded.
            from auvtf.scenario import paper_scenario
            from runner.cosim.libcosim_engine import libcosim_versions
            self.data["versions"].update({k: v for k, v in libcosim_versions().items() if k != "libcosimpy"})
            sc = paper_scenario(1)
            self.data["steps"] = sc.steps
            self.data["stop_time"] = sc.stop_time
            unzip_root = tmp / "unzip"
            unzip_root.mkdir()

            self.data["runs"] = self.section("whole runs", lambda: self.whole_runs(sc, real, floor))
            self.data["per_step"] = self.section(
                "per-step costs", lambda: {c: per_step_costs(sc, c, real, floor, unzip_root, self.few)
                                           for c in self.controllers})
            self.data["memory"] = self.section("peak memory", lambda: self.memory(real))
            self.data["linearity"] = self.section("linearity", lambda: self.linearity(sc, real))
            self.data["e2e"] = self.section("end to end", lambda: self.end_to_end(real, tmp / "e2e"))
            if not args.no_compare:
                cold, warm = self.section("compare (paper's 6 runs)", lambda: self.compare_paper(real, tmp))
                self.data["compare_paper"], self.data["compare_paper_cold"] = warm, cold
                self.data["compare"] = self.section(
                    "compare", lambda: [retrying(lambda: sample_compare(real, tmp / "compare", tmp / "cache-0"))
                                        for _ in range(self.few)])
        self.data["load_end"] = loadavg()
        self.data["cpu"] = CpuMeter.between(meter0, CpuMeter.snapshot())
        self.data["sections"] = self.sections
        self.data["failures"] = list(FAILURES)
        self.data["exit_crashes"] = list(EXIT_CRASHES)
        self.data["total_seconds"] = pc() - t_start
        return self.report()

    def whole_runs(self, sc: Any, real: Path, floor: Path) -> Dict[str, Dict[str, List[Dict[str, float]]]]:
        modes: Dict[str, Callable[[str], Dict[str, float]]] = {
            "inproc": lambda c: sample_inproc(sc, c),
            "fmpy": lambda c: sample_fmpy(sc, c, real),
            "fmpy_jacobi": lambda c: sample_fmpy(sc, c, real, "jacobi"),
            "floor": lambda c: sample_fmpy(sc, c, floor),
            "libcosim": lambda c: sample_libcosim(sc, c, real),
        }
        for c in self.controllers:      # warm-up: unzip, first imports, caches (not recorded)
            for mode in ("inproc", "fmpy", "floor"):
                modes[mode](c)
        out: Dict[str, Dict[str, List[Dict[str, float]]]] = {c: {m: [] for m in modes} for c in self.controllers}
        sample_scenario_file("scenario1_6dof", real)   # warm-up of the 6-DOF plant (the _fine ones use
                                                       # the FMUs warmed up above)
        other: Dict[str, List[Dict[str, Any]]] = {name: [] for name in OTHER_SCENARIOS}
        self.data["other_scenarios"] = other
        for r in range(self.repeat):    # interleaved, so a burst of load hits every mode alike
            for c in self.controllers:
                for mode, fn in modes.items():
                    out[c][mode].append(fn(c))
            for name in OTHER_SCENARIOS:
                other[name].append(sample_scenario_file(name, real))
            log(f"  repeat {r + 1}/{self.repeat} done")
        return out

    def memory(self, real: Path) -> Dict[str, Dict[str, Any]]:
        probes = {"fmpy": ("fmpy", False), "inproc": ("inproc", False), "libcosim": ("libcosim", False)}
        if not self.args.quick:     # tracemalloc slows the run down about 20x
            probes["fmpy_traced"] = ("fmpy", True)
        return {key: retrying(lambda: sample_memory(mode, "proposed", real, trace))
                for key, (mode, trace) in probes.items()}

    def linearity(self, sc: Any, real: Path) -> Dict[str, List[Dict[str, float]]]:
        factors = (1, 4) if self.args.quick else (1, 4, 16)
        out: Dict[str, List[Dict[str, float]]] = {str(f): [] for f in factors}
        for r in range(self.repeat):    # interleaved, like the whole runs
            for f in factors:
                out[str(f)].append(sample_fmpy(replace(sc, stop_time=sc.stop_time * f), "proposed", real))
        return out

    def compare_paper(self, fmu_dir: Path, tmp: Path) -> Tuple[List[Dict[str, Any]], List[Dict[str, Any]]]:
        """The paper's 6 runs, interleaved: a first compare on an empty floor cache, then one on
        the cache it filled; (the empty-cache samples, the warm ones)."""
        cold: List[Dict[str, Any]] = []
        warm: List[Dict[str, Any]] = []
        for i in range(self.repeat):                 # the target's measurement: every repeat
            cache = tmp / f"cache-{i}"
            shutil.rmtree(cache, ignore_errors=True)
            cold.append(retrying(lambda: sample_compare(fmu_dir, tmp / "compare", cache, COMPARE_PAPER)))
            warm.append(retrying(lambda: sample_compare(fmu_dir, tmp / "compare", cache, COMPARE_PAPER)))
        return cold, warm

    def end_to_end(self, real: Path, out: Path) -> Dict[str, Any]:
        d: Dict[str, Any] = {"imports": [retrying(sample_imports) for _ in range(self.few)]}
        for c in self.controllers:
            d[c] = [retrying(lambda: sample_e2e(c, real, out)) for _ in range(self.few)]
        return d

    # ------------------------------------------------------------------------- the report

    def report(self) -> str:
        """The markdown report of this run (``Report``); puts its ``summary`` into the data."""
        rep = Report(self.data, self.sections, self.repeat, self.few, self.controllers)
        self.data["summary"] = rep.summary()
        return rep.text()


def _row(label: str, cells: List[str]) -> str:
    """One row of a markdown table."""
    return f"| {label} | " + " | ".join(cells) + " |"


def _urow(label: str, vals: List[float], digits: int = 1) -> str:
    """A table row of per-call costs in seconds, written in microseconds."""
    return _row(label, [f"{x * 1e6:.{digits}f}" for x in vals])


def _table_head(first: str, controllers: Sequence[str]) -> List[str]:
    """Header and rule of a table with one column per controller."""
    return [f"| {first} | " + " | ".join(controllers) + " |", "|---" * (len(controllers) + 1) + "|"]


class Report:
    """The markdown report of a suite run's ``data``: one method per section, in ``text``'s order."""

    def __init__(self, data: Dict[str, Any], sections: Dict[str, Dict[str, float]], repeat: int, few: int,
                 controllers: Sequence[str]) -> None:
        self.d = data
        self.sections = sections
        self.repeat = repeat
        self.few = few
        self.C = tuple(controllers)
        self.n = data["steps"]

    def text(self) -> str:
        L = self.head()
        L += self.targets()
        L += self.whole_runs()
        L += self.per_step()
        L += self.where_the_time_goes()
        L += self.memory()
        L += self.linearity()
        L += self.compare()
        L += self.problems()
        L += self.suite_sections()
        return "\n".join(L)

    # -- numbers the sections share ----------------------------------------------------------

    def s(self, c: str, mode: str, key: str = "wall") -> List[float]:
        """The samples of one whole-run measurement."""
        return [x[key] for x in self.d["runs"][c][mode]]

    def mw(self, c: str, mode: str, key: str = "wall") -> float:
        """Their median."""
        return med(self.s(c, mode, key))

    def fmi_adds(self, c: str, key: str = "loop") -> float:
        """co-simulation stepping loop - in-process run (wall: the whole simulate call)."""
        return self.mw(c, "fmpy", key) - self.mw(c, "inproc", "wall" if key == "loop" else key)

    def block(self, c: str, which: str = "") -> float:
        """FMI time of one run: every call of both FMUs in a replay loop timed as one block (CPU
        time, as the loops it is subtracted from: robust against load)."""
        ps = self.d["per_step"]
        return ps[c][f"{which}plant"]["block_cpu"] + ps[c][f"{which}ctrl"]["block_cpu"]

    def master_own(self, c: str, floor: bool = False) -> float:
        """The master's own Python per step: its loop's CPU time minus the FMU block."""
        if floor:
            return (self.mw(c, "floor", "loop_cpu") - self.block(c, "floor_")) / (self.n + 1)
        return (self.mw(c, "fmpy", "loop_cpu") - self.block(c)) / (self.n + 1)

    def per_step_loop(self, key: str = "loop") -> Dict[str, float]:
        """Median stepping-loop time per step of each linearity factor."""
        return {f: med([x[key] / x["steps"] for x in xs]) for f, xs in self.d["linearity"].items()}

    def noisy_sections(self) -> List[str]:
        """The suite's sections during which other processes used more than 0.25 CPUs."""
        return [name for name, s in self.sections.items() if s["other_cpus"] > 0.25]

    def busy(self) -> bool:
        """Whether other processes competed for the CPUs (the report's warning)."""
        d = self.d
        return (d["cpu"]["other_cpus"] > 0.25 or d["load_start"][0] > 0.5 * (d["machine"]["logical_cpus"] or 1)
                or bool(self.noisy_sections()))

    # -- the summary (what the README's speed table is generated from) ---------------------------

    def summary(self) -> Dict[str, Any]:
        """The headline numbers of this run, written into the JSON as ``summary``: the README's
        speed block is generated from them by ``python -m runner readme`` (which reads the JSON,
        never this script). Times in s, per-step costs in us, memory in MB (1e6 bytes)."""
        d = self.d
        lin = self.per_step_loop()
        return {"steps": self.n, "stop_time_s": d["stop_time"], "repeat": self.repeat, "quick": d["quick"],
                "started": d["started"], "git": d["git"],
                "machine": {k: d["machine"].get(k) for k in ("model", "mhz", "logical_cpus", "virtualized")},
                "versions": d["versions"],
                "load": {"start": list(d["load_start"]), "end": list(d["load_end"]),
                         "other_cpus": d["cpu"]["other_cpus"], "busy": self.busy()},
                "controllers": {c: self.controller_summary(c) for c in self.C},
                "compare": self.compare_summary("compare"), "compare_paper": self.compare_summary("compare_paper"),
                "compare_paper_cold": self.compare_summary("compare_paper_cold"),
                "other_scenarios": self.other_summary(),
                "peak_memory_mb": d["memory"]["fmpy"]["maxrss_kib"] * 1024 / 1e6,
                "linearity": {f: lin[f] / lin["1"] for f in lin if f != "1"},
                "spread": self.largest_spread(), "targets": self.target_values()}

    def controller_summary(self, c: str) -> Dict[str, Any]:
        """One controller's whole-run times, ratios and per-step parts."""
        mw, n = self.mw, self.n
        parts = self.time_parts(c)
        return {"in_process_s": mw(c, "inproc"), "fmus_s": mw(c, "fmpy"), "call_floor_s": mw(c, "floor"),
                "fmi_adds_over_floor": self.fmi_adds(c) / mw(c, "floor", "loop"),
                "libcosim_s": mw(c, "libcosim"), "libcosim_over_fmpy": mw(c, "libcosim") / mw(c, "fmpy"),
                "end_to_end_s": med([x["wall"] for x in self.d["e2e"][c]]),
                "per_step_us": {
                    "total": mw(c, "fmpy", "loop_cpu") / (n + 1) * 1e6,
                    "plant_model": parts["plant model (RK4 + outputs)"] * 1e6,
                    "controller_model": parts["controller model"] * 1e6,
                    "glue": (parts["glue inside the plant doStep"] + parts["glue inside the controller doStep"]) * 1e6,
                    "get_set": parts["fmi2Get/SetReal (4 calls)"] * 1e6,
                    "master": parts["master's own Python"] * 1e6}}

    def other_summary(self) -> Optional[Dict[str, Dict[str, Any]]]:
        """Medians of the other scenarios through the FMUs (None in files written before they were
        measured): name -> controller, steps, step, plant, fmus_s (``RunResult.wall_time``), loop_s."""
        other = self.d.get("other_scenarios")
        if not other:
            return None
        return {name: {"controller": OTHER_CONTROLLER, "steps": xs[0]["steps"], "step_s": xs[0]["step_s"],
                       "plant": xs[0]["plant"], "fmus_s": med([x["wall"] for x in xs]),
                       "loop_s": med([x["loop"] for x in xs])}
                for name, xs in other.items() if xs}

    def compare_summary(self, key: str) -> Optional[Dict[str, Any]]:
        """Medians of one ``compare`` measurement (None if it did not run)."""
        cm = self.d.get(key)
        if not cm:
            return None
        out: Dict[str, Any] = {"wall_s": med([x["wall"] for x in cm]), "samples": len(cm),
                               "maxrss_mb": med([x["maxrss_kib"] for x in cm]) * 1024 / 1e6,
                               "args": cm[0].get("args", []), "cache": cm[0].get("cache")}
        if all("runs_time" in x for x in cm):
            out.update(runs=cm[0]["runs"], steps=cm[0]["steps"], processes=cm[0]["processes"],
                       runs_s=med([x["runs_time"] for x in cm]), analysis_s=med([x["analysis"] for x in cm]))
        return out

    def largest_spread(self) -> Optional[float]:
        """The largest (max - min) / median of the repeats of a whole run (None for one repeat)."""
        if self.repeat < 2:
            return None
        spreads = [(max(xs) - min(xs)) / med(xs) for c in self.C for mode in ("inproc", "fmpy", "floor", "libcosim")
                   for xs in [self.s(c, mode)]]
        return max(spreads)

    def target_values(self) -> List[Dict[str, Any]]:
        """The targets (as ``targets``) as data: what, the limit, the values, whether met."""
        C, mw = self.C, self.mw

        def target(what: str, relation: str, limit: float, unit: str, values: Dict[str, float]) -> Dict[str, Any]:
            ok = all((v <= limit if relation == "<=" else v >= limit if relation == ">=" else abs(v - 1.0) <= limit)
                     for v in values.values())
            return {"what": what, "relation": relation, "limit": limit, "unit": unit, "values": values, "met": ok}
        out = []
        if "proposed" in C:
            out.append(target("Scenario 1 through the FMUs, proposed", "<=", TARGET_WALL, "s",
                              {"proposed": mw("proposed", "fmpy")}))
            out.append(target("through the FMUs / call floor (wall), proposed", "<=", TARGET_WALL_OVER_FLOOR, "x",
                              {"proposed": mw("proposed", "fmpy") / mw("proposed", "floor")}))
            out.append(target("in-process closed loop, proposed", "<=", TARGET_INPROC, "s",
                              {"proposed": mw("proposed", "inproc")}))
        out.append(target("FMI adds / call floor", "<=", TARGET_FMI_OVER_FLOOR, "x",
                          {c: self.fmi_adds(c) / mw(c, "floor", "loop") for c in C}))
        out.append(target("fmpy faster than libcosim by", ">=", TARGET_LIBCOSIM_RATIO, "x",
                          {c: mw(c, "libcosim") / mw(c, "fmpy") for c in C}))
        for cm in ([self.compare_summary("compare_paper"), self.compare_summary("compare_paper_cold")]
                   if self.d.get("compare_paper") else [self.compare_summary("compare")]):
            if cm:
                out.append(target(f"`{compare_command(cm)}`{cache_note(cm)}", "<=", TARGET_COMPARE, "s",
                                  {"compare": cm["wall_s"]}))
        out.append(target("peak memory of one run", "<=", TARGET_PEAK_BYTES / 1e6, "MB",
                          {"fmpy": self.d["memory"]["fmpy"]["maxrss_kib"] * 1024 / 1e6}))
        lin = self.per_step_loop()
        longer = [f for f in lin if f != "1"]
        out.append(target(f"cost per step at {', '.join(f'{f}x' for f in longer)} the duration / 1x", "within",
                          LINEAR_TOLERANCE, "", {f"{f}x": lin[f] / lin["1"] for f in longer}))
        return out

    # -- the sections ---------------------------------------------------------------------------

    def head(self) -> List[str]:
        """Title, the machine, and a warning when other processes competed for the CPUs."""
        d = self.d
        m = d["machine"]
        v = d["versions"]
        cpu = d["cpu"]
        busy = cpu["other_cpus"]
        L = ["# Benchmark results", "",
             f"`python benchmarks/bench_suite.py{' --quick' if d['quick'] else ''} --repeat {d['repeat']}`, "
             f"started {d['started']}, {d['total_seconds']:.0f} s; commit {d['git']}.", ""]
        L += ["## Machine", "",
              f"- CPU: {m['model']}" + (f", {float(m['mhz']):.0f} MHz" if m.get('mhz') else "")
              + (f", cache {m['cache']}" if m.get("cache") else ""),
              f"- {m['logical_cpus']} logical CPUs ({m['usable_cpus']} usable), "
              f"{m['memory_gib']} GiB RAM, {'virtual machine' if m['virtualized'] else 'bare metal'}, "
              f"Linux {m['kernel']}",
              "- " + ", ".join(f"{k} {val}" for k, val in v.items()),
              f"- load average (1/5/15 min): start {'/'.join(f'{x:.2f}' for x in d['load_start'])}, "
              f"end {'/'.join(f'{x:.2f}' for x in d['load_end'])} (the suite itself adds about 1)",
              f"- CPU time of other processes during the suite: {busy:.2f} CPUs on average "
              f"(the suite: {cpu['mine_cpus']:.2f}; steal {cpu['steal_cpus']:.2f})", ""]
        noisy = self.noisy_sections()
        if self.busy():
            L += [f"> **WARNING: the machine was busy.** Other processes used {busy:.2f} of "
                  f"{m['logical_cpus']} CPUs on average (load {d['load_start'][0]:.2f} at the start)"
                  + ("; most in: " + ", ".join(f"{x} ({self.sections[x]['other_cpus']:.2f})" for x in noisy)
                     if noisy else "")
                  + ". Runs compete for CPU with them, so these medians are too high (and `compare`, "
                  "which uses every CPU, most of all). Rerun on an idle machine for reference numbers.", ""]
        return L

    def targets(self) -> List[str]:
        """The speed and memory targets with their verdicts."""
        d, C, n, mw = self.d, self.C, self.n, self.mw
        L = ["## Targets", "", "| target | measured | verdict |", "|---|---|---|"]
        if "proposed" in C:
            w = mw("proposed", "fmpy")
            L.append(f"| Scenario 1 ({n} steps) through the FMUs, proposed controller: wall <= {TARGET_WALL} s "
                     f"| {w:.3f} s (`RunResult.wall_time`, median of {self.repeat}; CPU time of the call "
                     f"{mw('proposed', 'fmpy', 'cpu'):.3f} s) | {verdict(w <= TARGET_WALL)} |")
            fl = mw("proposed", "floor")
            L.append(f"| ... and <= {TARGET_WALL_OVER_FLOOR:g} x the FMI call floor (wall) | {w:.3f} s vs floor "
                     f"{fl:.3f} s = {w / fl:.2f} x | {verdict(w <= TARGET_WALL_OVER_FLOOR * fl)} |")
            ip = mw("proposed", "inproc")
            L.append(f"| in-process closed loop (`auvtf.closed_loop.simulate`), proposed: <= {TARGET_INPROC:g} s "
                     f"| {ip:.3f} s (median of {self.repeat}) | {verdict(ip <= TARGET_INPROC)} |")
        for c in C:
            adds, fl = self.fmi_adds(c), mw(c, "floor", "loop")
            adds_cpu, fl_cpu = self.fmi_adds(c, "loop_cpu"), mw(c, "floor", "loop_cpu")
            L.append(f"| {c}: FMI adds (co-sim loop - in-process) <= {TARGET_FMI_OVER_FLOOR:g} x call floor "
                     f"| {adds:.3f} s vs floor {fl:.3f} s = {adds / fl:.2f} x (CPU time: {adds_cpu:.3f} / "
                     f"{fl_cpu:.3f} = {adds_cpu / fl_cpu:.2f} x) | {verdict(adds <= TARGET_FMI_OVER_FLOOR * fl)} |")
        for c in C:
            ratio = mw(c, "libcosim") / mw(c, "fmpy")
            L.append(f"| {c}: fmpy >= {TARGET_LIBCOSIM_RATIO:g} x faster than libcosim (wall) "
                     f"| {ratio:.2f} x (stepping only: {mw(c, 'libcosim', 'loop') / mw(c, 'fmpy', 'loop'):.2f} x; "
                     f"stepping CPU time: {mw(c, 'libcosim', 'loop_cpu') / mw(c, 'fmpy', 'loop_cpu'):.2f} x) "
                     f"| {verdict(ratio >= TARGET_LIBCOSIM_RATIO)} |")
        for key in ("compare_paper", "compare_paper_cold", "compare"):
            cm = self.compare_summary(key)
            if not cm:
                continue
            runs = f"{cm['runs']} runs" if "runs" in cm else "runs"
            measured = f"{cm['wall_s']:.1f} s (median of {cm['samples']})"
            if key == "compare" and d.get("compare_paper"):     # the target is the paper's 6 runs'
                L.append(f"| `{compare_command(cm)}` ({runs}){cache_note(cm)}: no target of its own "
                         f"| {measured} | - |")
            else:
                L.append(f"| `{compare_command(cm)}` ({runs}){cache_note(cm)} <= {TARGET_COMPARE:g} s "
                         f"| {measured} | {verdict(cm['wall_s'] <= TARGET_COMPARE)} |")
        mem = d["memory"]["fmpy"]["maxrss_kib"] * 1024
        L.append(f"| peak memory of one run <= 200 MB | {mem / 1e6:.0f} MB peak RSS "
                 f"(fmpy, proposed, child process) | {verdict(mem <= TARGET_PEAK_BYTES)} |")
        L.append(self.linearity_target())
        L.append("")
        return L

    def linearity_target(self) -> str:
        """The target row on the growth with simulated time."""
        lin = self.d["linearity"]
        per, per_cpu = self.per_step_loop(), self.per_step_loop("loop_cpu")
        ratios = {f: per[f] / per["1"] for f in per if f != "1"}
        ok = all(abs(r - 1.0) <= LINEAR_TOLERANCE for r in ratios.values())
        return ("| cost grows linearly with simulated time (per-step time within "
                f"+-{LINEAR_TOLERANCE:.0%} of 1x) | " + ", ".join(f"{f}x: {r:.2f}" for f, r in ratios.items())
                + " x the 1x per-step time (CPU time: "
                + ", ".join(f"{f}x: {per_cpu[f] / per_cpu['1']:.2f}" for f in ratios)
                + "; within the longest run, last quarter / second quarter: "
                + f"{med([x['late_over_early'] for x in lin[max(lin, key=int)]]):.2f}) | {verdict(ok)} |")

    def whole_runs(self) -> List[str]:
        """Scenario 1 whole runs: every mode's spread, the derived ratios, the end-to-end process."""
        C, s, mw, runs = self.C, self.s, self.mw, self.d["runs"]
        L = ["## Scenario 1, whole runs", "",
             f"Seconds, median (min-max) of {self.repeat} run(s), {self.n} steps; the modes are interleaved.", ""]
        L += _table_head("measurement", C)
        for label, mode, key in (
                ("in-process `auvtf.closed_loop.simulate`", "inproc", "wall"),
                ("... its loop, CPU time", "inproc", "loop_cpu"),
                ("fmpy co-simulation: wall (`RunResult.wall_time`)", "fmpy", "wall"),
                ("fmpy co-simulation: stepping loop (`loop_time`)", "fmpy", "loop"),
                ("... stepping loop, CPU time", "fmpy", "loop_cpu"),
                ("fmpy co-simulation, Jacobi: stepping loop", "fmpy_jacobi", "loop"),
                ("libcosim (`run_libcosim`): wall", "libcosim", "wall"),
                ("libcosim: stepping (`execution.step`)", "libcosim", "loop"),
                ("... stepping, CPU time (all threads)", "libcosim", "loop_cpu"),
                ("FMI call floor: wall (same master, trivial FMUs)", "floor", "wall"),
                ("FMI call floor: stepping loop", "floor", "loop"),
                ("... stepping loop, CPU time", "floor", "loop_cpu")):
            L.append(_row(label, [spread(s(c, mode, key)) for c in C]))
        L.append(_row("FMI adds = fmpy loop - in-process", [f"{self.fmi_adds(c):.3f}" for c in C]))
        L.append(_row("FMI adds / call floor", [f"{self.fmi_adds(c) / mw(c, 'floor', 'loop'):.2f}" for c in C]))
        L.append(_row("... the same in CPU time",
                      [f"{self.fmi_adds(c, 'loop_cpu') / mw(c, 'floor', 'loop_cpu'):.2f}" for c in C]))
        L.append(_row("libcosim wall / fmpy wall", [f"{mw(c, 'libcosim') / mw(c, 'fmpy'):.2f}" for c in C]))
        other = self.d.get("other_scenarios") or {}
        for name in OTHER_SCENARIOS:
            xs = other.get(name) or []
            what = (f"{name} through the FMUs, {OTHER_CONTROLLER} ({xs[0]['steps']} steps of {xs[0]['step_s']:g} s, "
                    f"{xs[0]['plant']} plant): wall" if xs else f"{name} through the FMUs, {OTHER_CONTROLLER}: wall")
            L.append(_row(what, [spread([x["wall"] for x in xs]) if xs and c == OTHER_CONTROLLER
                                 else ("n/a" if not xs else "-") for c in C]))
        e2e = self.d["e2e"]
        L.append(_row(f"`python -m runner run scenario1` end to end (process, median of {self.few})",
                      [spread([x["wall"] for x in e2e[c]]) for c in C]))
        L.append(_row("... of which `simulate()` (its printed wall time)",
                      [spread([x["simulate_wall"] for x in e2e[c] if x["simulate_wall"] is not None]) for c in C]))
        L.append(_row("CPU / wall of the fmpy runs (1.00 = never waited for a CPU)",
                      [f"{med([x['cpu'] / x['outer'] for x in runs[c]['fmpy']]):.2f}" for c in C]))
        imp = med([x["wall"] for x in e2e["imports"]])
        L += ["", f"Interpreter start + `import runner.cli, runner.cosim.master, ...` alone: {imp:.3f} s; the rest of the "
              "end-to-end time beyond `simulate()` is the FMU staleness check (digests of the sources), "
              "writing the CSV/JSON and the summary."]
        if any(x.get("rebuilt") for c in C for x in e2e[c]):
            L.append("Note: an end-to-end run rebuilt FMUs (the sources changed during the suite); its time includes the build.")
        L.append("")
        return L

    def per_step(self) -> List[str]:
        """Per-step costs: per-call means of the models, the FMI calls and the master."""
        C, n, mw, ps = self.C, self.n, self.mw, self.d["per_step"]
        L = ["## Per-step costs", "",
             "Microseconds per call, mean over one Scenario 1 trajectory (FMUs replayed with the recorded "
             f"inputs through raw FMI calls, like the master), median of {self.few} pass(es).", ""]
        L += _table_head("per step", C)
        L += [_urow("in-process: plant.step (RK4)", [ps[c]["inproc"]["plant_step"] for c in C]),
              _urow("in-process: plant.outputs", [ps[c]["inproc"]["plant_outputs"] for c in C]),
              _urow("in-process: controller.step", [ps[c]["inproc"]["controller_step"] for c in C]),
              _urow("in-process: everything else (setpoint, saturation, disturbance, row)",
                    [mw(c, "inproc", "loop_cpu") / (n + 1) - ps[c]["inproc"]["plant_step"] * n / (n + 1)
                     - ps[c]["inproc"]["plant_outputs"] - ps[c]["inproc"]["controller_step"] for c in C]),
              _urow("in-process: total per step (loop CPU time / steps)",
                    [mw(c, "inproc", "loop_cpu") / (n + 1) for c in C])]
        L += self.fmu_call_rows()
        L += [_urow("all FMI calls of a step, as one block (real FMUs; CPU time)", [self.block(c) / (n + 1) for c in C]),
              _urow("all FMI calls of a step, as one block (floor FMUs; CPU time)",
                    [self.block(c, "floor_") / (n + 1) for c in C]),
              _urow("master's own Python per step (floor loop - floor FMU block)",
                    [self.master_own(c, floor=True) for c in C]),
              _urow("master's own Python per step (fmpy loop - real FMU block)", [self.master_own(c) for c in C]),
              _urow("fmpy co-simulation loop per step (CPU time)", [mw(c, "fmpy", "loop_cpu") / (n + 1) for c in C]),
              _urow("fmpy co-simulation loop per step (wall)", [mw(c, "fmpy", "loop") / (n + 1) for c in C])]
        L += ["", "In-process, once per run: the row-to-column transposition at the end of `simulate`: "
              + ", ".join(f"{c} {ps[c]['inproc']['columns_once'] * 1e3:.0f} ms" for c in C) + "."]
        bad = [c for c in C if ps[c]["replay_error"] > 1e-9]
        if bad:
            L.append(f"Note: the controller replay did not reproduce the in-process command for {', '.join(bad)}.")
        pre = max(v for c in C for g in ps[c].values() if isinstance(g, dict)
                  for k, v in g.items() if k.endswith("_preempted"))
        L.append(f"Per-call means leave out calls longer than {PREEMPTED:g} x their median (preempted); "
                 f"at most {pre:.2%} of the calls of any kind were left out.")
        L.append("")
        return L

    def fmu_call_rows(self) -> List[str]:
        """Per-step rows of the FMU calls (real and floor FMUs) and the glue inside doStep."""
        C, ps = self.C, self.d["per_step"]
        return [
            _urow("plant FMU: fmi2DoStep", [ps[c]["plant"]["step"] for c in C]),
            _urow("plant FMU: fmi2SetReal (5) + fmi2GetReal (22)", [ps[c]["plant"]["set"] + ps[c]["plant"]["get"] for c in C]),
            _urow("controller FMU: fmi2DoStep", [ps[c]["ctrl"]["step"] for c in C]),
            _urow("controller FMU: fmi2SetReal (16) + fmi2GetReal (outputs)",
                  [ps[c]["ctrl"]["set"] + ps[c]["ctrl"]["get"] for c in C]),
            _urow("glue in plant doStep (doStep - step - outputs)",
                  [ps[c]["plant"]["step"] - ps[c]["inproc"]["plant_step"] - ps[c]["inproc"]["plant_outputs"] for c in C]),
            _urow("glue in controller doStep (doStep - controller.step)",
                  [ps[c]["ctrl"]["step"] - ps[c]["inproc"]["controller_step"] for c in C]),
            _urow("floor plant FMU: fmi2DoStep", [ps[c]["floor_plant"]["step"] for c in C]),
            _urow("floor plant FMU: fmi2SetReal + fmi2GetReal",
                  [ps[c]["floor_plant"]["set"] + ps[c]["floor_plant"]["get"] for c in C]),
            _urow("floor controller FMU: fmi2DoStep", [ps[c]["floor_ctrl"]["step"] for c in C]),
            _urow("floor controller FMU: fmi2SetReal + fmi2GetReal",
                  [ps[c]["floor_ctrl"]["set"] + ps[c]["floor_ctrl"]["get"] for c in C])]

    def time_parts(self, c: str) -> Dict[str, float]:
        """The fmpy loop's CPU time per step (s) of controller ``c``, split into its parts."""
        n, ps = self.n, self.d["per_step"]
        p, q, ip = ps[c]["plant"], ps[c]["ctrl"], ps[c]["inproc"]
        k = n / (n + 1)
        return {"plant model (RK4 + outputs)": (ip["plant_step"] + ip["plant_outputs"]) * k,
                "controller model": ip["controller_step"],
                "glue inside the plant doStep": (p["step"] - ip["plant_step"] - ip["plant_outputs"]) * k,
                "glue inside the controller doStep": q["step"] - ip["controller_step"],
                "fmi2Get/SetReal (4 calls)": p["get"] + (p["set"]) * k + q["set"] + q["get"],
                "master's own Python": self.master_own(c)}

    def where_the_time_goes(self) -> List[str]:
        """The fmpy loop's CPU time per step split into model, glue, get/set and master."""
        C, n, ps = self.C, self.n, self.d["per_step"]
        L = ["## Where the time goes (fmpy co-simulation loop, per step)", ""]
        L += _table_head("part", C)
        parts = {c: self.time_parts(c) for c in C}
        tot = {c: self.mw(c, "fmpy", "loop_cpu") / (n + 1) for c in C}
        for label in parts[C[0]]:
            L.append(_row(label, [f"{parts[c][label] * 1e6:.1f} ({parts[c][label] / tot[c]:.0%})" for c in C]))
        L.append(_row("**total (loop CPU time / steps)**", [f"**{tot[c] * 1e6:.1f}**" for c in C]))
        L += ["", "Microseconds per step (share of the loop). Model and glue from the per-call means above, the "
              "master's own Python as the loop's CPU time minus the FMU calls timed as one block; so the parts "
              "need not add up exactly to the total."]
        L.append("")
        return L

    def memory(self) -> List[str]:
        """Peak memory of one run per mode, of the end-to-end process and of ``compare``."""
        d, C = self.d, self.C
        mm = d["memory"]
        L = ["## Peak memory of one run (Scenario 1, proposed, fresh child process)", "",
             "| run | peak RSS (ru_maxrss of the child) | its own VmHWM | RSS after the imports, before the run "
             "| result array |", "|---|---|---|---|---|"]
        for key, label in (("inproc", "in-process `closed_loop.simulate`"), ("fmpy", "fmpy co-simulation"),
                           ("libcosim", "libcosim")):
            x = mm[key]
            rb = f"{x['result_bytes'] / 2**20:.1f} MiB" if x.get("result_bytes") else "lists of floats"
            L.append(f"| {label} | {x['maxrss_kib'] / 1024:.1f} MiB | {x['hwm_kib'] / 1024:.1f} MiB "
                     f"| {x['rss_before_kib'] / 1024:.1f} MiB | {rb} |")
        L.append("")
        if "fmpy_traced" in mm:
            L.append(f"Python heap of the fmpy run (tracemalloc peak, started after the imports): "
                     f"{mm['fmpy_traced']['traced_peak'] / 2**20:.1f} MiB.")
        e2e_rss = med([x["maxrss_kib"] for c in C for x in d["e2e"][c]]) / 1024
        L.append(f"`python -m runner run scenario1` (whole process): {e2e_rss:.1f} MiB peak RSS.")
        if d.get("compare"):
            L.append(f"`compare`: {med([x['maxrss_kib'] for x in d['compare']]) / 1024:.1f} MiB "
                     "(largest of its processes).")
        L.append("")
        return L

    def linearity(self) -> List[str]:
        """Growth with simulated time: per-step loop time at each duration factor."""
        d = self.d
        lin = d["linearity"]
        per, per_cpu = self.per_step_loop(), self.per_step_loop("loop_cpu")
        L = ["## Growth with simulated time (fmpy, proposed)", "",
             "| duration | steps | wall (s) | stepping loop (s) | loop per step (us) | per step / 1x "
             "| loop CPU per step (us) | CPU per step / 1x | within the run: last / second quarter |",
             "|---|---|---|---|---|---|---|---|---|"]
        for f, xs in lin.items():
            st = xs[0]["steps"]
            L.append(f"| {f} x {d['stop_time']:g} s | {st} | {spread([x['wall'] for x in xs])} | "
                     f"{spread([x['loop'] for x in xs])} | {per[f] * 1e6:.1f} | {per[f] / per['1']:.2f} "
                     f"| {per_cpu[f] * 1e6:.1f} | {per_cpu[f] / per_cpu['1']:.2f} "
                     f"| {med([x['late_over_early'] for x in xs]):.2f} |")
        L += ["", "Medians of the interleaved repeats; the last column is the CPU time per step of the "
              "last quarter of a run over that of its second quarter. On this virtual machine identical "
              "runs, and the quarters of one run, vary by up to +-20 % in time (the host's load, "
              "invisible as steal time), and every ratio here carries that noise. "
              "`benchmarks/bench_instructions.py` counts the executed instructions per step with "
              "valgrind instead, which repeats to within ~0.1 %."]
        if d["quick"]:
            L.append("")
            L.append("(`--quick`: 16x skipped.)")
        L.append("")
        return L

    def compare(self) -> List[str]:
        """Both ``python -m runner compare`` measurements (if they ran)."""
        return sum((self.compare_section(k) for k in ("compare_paper", "compare_paper_cold", "compare")), [])

    def compare_section(self, key: str) -> List[str]:
        """One ``compare`` measurement: its wall time split by its summary line."""
        cm = self.d.get(key)
        if not cm:
            return []
        L = [f"## `{compare_command(cm[0])}`{cache_note(cm[0])} (median of {len(cm)})", ""]
        if all("runs_time" in x for x in cm):
            w, rt, an, su = (med([x[k] for x in cm]) for k in ("wall", "runs_time", "analysis", "startup"))
            L += ["| part | seconds | share |", "|---|---|---|",
                  f"| the {cm[0]['runs']} co-simulations ({cm[0]['steps']} steps on {cm[0]['processes']} processes) "
                  f"| {rt:.1f} | {rt / w:.0%} |",
                  f"| metrics, figures, report.md | {an:.1f} | {an / w:.0%} |",
                  f"| interpreter, imports, FMU staleness check | {su:.1f} | {su / w:.0%} |",
                  f"| **total (process wall)** | **{w:.1f}** | |"]
        else:
            L.append(f"wall {spread([x['wall'] for x in cm], digits=1)} s (its summary line was not found, "
                     "so no breakdown)")
        if any(x.get("rebuilt") for x in cm):
            L.append("Note: a compare run rebuilt FMUs (sources changed during the suite).")
        L.append("")
        return L

    def problems(self) -> List[str]:
        """End-to-end runs that crashed at exit, and failed (retried) attempts."""
        d = self.d
        L: List[str] = []
        if d["exit_crashes"]:
            total = sum(len(v) for k, v in d["e2e"].items() if k != "imports")
            L += [f"## Crashes at exit ({len(d['exit_crashes'])} of {total} end-to-end runs)", "",
                  "These `python -m runner run` processes wrote their results and printed their summary, "
                  "then died in the interpreter's exit handlers (exit status 134 for a shell). Cause: "
                  f"{PYTHONFMU_EXIT_CRASH}; their timings are kept.", ""]
            L += [f"- {f}" for f in d["exit_crashes"]]
            L.append("")
        if d["failures"]:
            L += [f"## Failed attempts ({len(d['failures'])}, retried)", ""]
            L += [f"- {f}" for f in d["failures"]]
            L.append("")
        return L

    def suite_sections(self) -> List[str]:
        """How long each section of the suite took and how busy the machine was meanwhile."""
        L = ["## Suite sections", "", "| section | seconds | other processes (CPUs) |", "|---|---|---|"]
        for name, x in self.sections.items():
            L.append(f"| {name} | {x['seconds']:.1f} | {x['other_cpus']:.2f} |")
        L.append("")
        return L


def write_atomic(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)      # mkstemp creates 0600; a report is for everyone
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def main(argv: Optional[Sequence[str]] = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=5, metavar="N", help="repeats of each whole run (default 5)")
    ap.add_argument("--quick", action="store_true", help="smoke check: 1 repeat, no 16x linearity run")
    ap.add_argument("--out", type=Path, default=RESULTS / "latest.md", metavar="FILE",
                    help="report file (default benchmarks/results/latest.md; raw samples beside it as .json)")
    ap.add_argument("--controller", action="append", choices=CONTROLLERS, default=None,
                    help="only this controller (repeatable; default all three)")
    ap.add_argument("--no-compare", action="store_true", help="skip `python -m runner compare`")
    ap.add_argument("--from-json", type=Path, default=None, metavar="FILE",
                    help="measure nothing: write the report and the summary again from the raw samples of "
                         "an earlier run's JSON (after a change of this script's report)")
    args = ap.parse_args(argv)
    if args.repeat < 1:
        ap.error("--repeat must be >= 1")
    if args.from_json is not None:
        data = json.loads(args.from_json.read_text(encoding="utf-8"))
        rep = Report(data, data["sections"], data["repeat"], 1 if data["quick"] else max(1, min(data["repeat"], 3)),
                     data["controllers"])
        data["summary"] = rep.summary()
        text = rep.text()
    else:
        suite = Suite(args)
        text = suite.run()
        data = suite.data
    write_atomic(args.out, text + "\n")
    write_atomic(args.out.with_suffix(".json"), json.dumps(data, indent=1, default=str) + "\n")
    print(text)
    log(f"wrote {args.out} and {args.out.with_suffix('.json')}")
    return 0


if __name__ == "__main__":
    status = main()
    # This process has loaded pythonfmu FMUs: run the Python atexit callbacks (the master removes
    # its unzipped FMUs there), then skip the C-level exit handlers, where pythonfmu 0.7.0 may
    # crash after everything was written (PYTHONFMU_EXIT_CRASH).
    import atexit
    atexit._run_exitfuncs()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(status)
