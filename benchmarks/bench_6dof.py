"""The 6-DOF plant's cost (issue 14): Scenario 1 through the FMUs on the 6-DOF plant against the attitude plant.

    python benchmarks/bench_6dof.py [--repeat N] [--out FILE]

Scenario 1 with the proposed controller through the FMUs (``runner.cosim.master.simulate``,
Gauss-Seidel, 8000 steps), once on the paper's attitude plant (``scenario1``) and once on the
6-DOF plant (``scenario1_6dof``: ``model = "6dof"``, its default internal step 0.01 s), each
with the overrides of its scenario file. After one warm-up run of each, the two are interleaved
(attitude, 6-DOF, then 6-DOF, attitude, ...: the order alternates so that a drift of the
machine's speed hits both alike) for ``--repeat`` repeats (default 7, at least 5). Per run: the
master's wall time (instantiation to termination, ``RunResult.wall_time``), its stepping loop
(``loop_time``) and the CPU time of this process over the run (``time.process_time``, which does
not count waiting for a CPU). The ratio is 6-DOF / attitude of the medians; it is also given per
interleaved pair (median of the pairs' ratios), which a slow drift of the machine's speed hardly
moves. Target: wall-time ratio <= 2.

Because this machine's speed drifts (see ``bench_campaign.py``), the cost is also counted in
executed instructions, which hardly drift (valgrind's callgrind, as ``bench_instructions.py``;
skipped with ``--no-instructions`` or without valgrind): each scenario up to 0.1 s and up to
``--instructions-time`` (default 100 s; a short window is noisy), the difference per communication
step; the ratio of those is the 6-DOF plant's cost ratio per step through the FMUs (not a time:
instructions per second differ between code paths).

Beside it, the plant model alone in process (``step`` + ``fmu_output_values`` of the core object
for 8000 steps of 0.1 s with constant torques), to show how much of a run is the plant.

Writes ``benchmarks/results/bench_6dof.json`` atomically (``summary``, ``samples``, the machine
and the load average before and after) and prints a short markdown report. The FMUs are built
by this script into a temporary directory (never ``build/fmu``). Run it on an idle machine
(``uptime``): on this 2-core machine another job's CPU use shows directly in the wall times.
"""
from __future__ import annotations

import argparse
import datetime as _dt
import gc
import json
import os
import platform
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Dict, Sequence

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
for _p in (ROOT / "fmu_src", ROOT):
    if str(_p) not in sys.path:
        sys.path.insert(0, str(_p))

import build_fmu  # noqa: E402

RESULTS = HERE / "results"
CONTROLLER = "proposed"
SCENARIOS = {"attitude": "scenario1", "6dof": "scenario1_6dof"}
TARGET_RATIO = 2.0
MIN_REPEAT = 5


def run_fmus(scenario: str, fmu_dir: Path) -> Dict[str, float]:
    """One co-simulation of a bundled scenario through the FMUs: wall, loop and CPU seconds."""
    from runner.cosim import master, scenarios
    spec = scenarios.load(scenario)
    gc.collect()
    c0 = time.process_time()
    r = master.simulate(spec.scenario, CONTROLLER, spec.controller_overrides(CONTROLLER), spec.plant_overrides(),
                        fmu_dir=fmu_dir)
    cpu = time.process_time() - c0
    if r.partial is not None or r.steps != spec.scenario.steps:
        raise RuntimeError(f"benchmark run {scenario} did not complete: {r.partial}")
    return {"wall_s": r.wall_time, "loop_s": r.loop_time, "cpu_s": cpu, "steps": r.steps}


# One run in a fresh interpreter under valgrind (argv: scenario, stop time, fmu_dir, sys.path entries).
CHILD = r"""
import sys
sys.path[:0] = sys.argv[4:]
from dataclasses import replace
from pathlib import Path
from runner.common import process
from runner.cosim import master, scenarios
spec = scenarios.load(sys.argv[1])
master.simulate(replace(spec.scenario, stop_time=float(sys.argv[2])), "proposed",
                spec.controller_overrides("proposed"), spec.plant_overrides(), fmu_dir=Path(sys.argv[3]))
process.exit_process(0)
"""


def instructions(scenario: str, stop_time: float, fmu_dir: Path) -> int:
    """Instructions executed by one run of the scenario up to stop_time (whole process)."""
    cmd = ["valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null", sys.executable, "-c", CHILD,
           scenario, repr(stop_time), str(fmu_dir), str(ROOT / "fmu_src"), str(ROOT)]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    m = re.search(r"Collected : (\d+)", proc.stderr)
    if proc.returncode != 0 or m is None:
        raise SystemExit(f"valgrind run failed (exit {proc.returncode}): {proc.stderr.strip()[-400:]}")
    return int(m.group(1))


def count_instructions(fmu_dir: Path, stop_time: float, step: float = 0.1) -> Dict[str, Any]:
    """Instructions per communication step of each scenario between 0.1 s and stop_time."""
    out: Dict[str, Any] = {"from_s": 0.1, "to_s": stop_time}
    for model, scenario in SCENARIOS.items():
        print(f"valgrind: {scenario} to 0.1 s and to {stop_time:g} s", file=sys.stderr, flush=True)
        c0, c1 = instructions(scenario, 0.1, fmu_dir), instructions(scenario, stop_time, fmu_dir)
        out[model] = {"to_0.1_s": c0, f"to_{stop_time:g}_s": c1,
                      "per_step": (c1 - c0) / (round(stop_time / step) - 1)}
    return out


def plant_core(model: str, steps: int = 8000, h: float = 0.1) -> float:
    """Seconds for ``steps`` communication steps of the plant's core object alone (no FMI)."""
    from auvtf import plant, plant6dof
    if model == "6dof":
        params = plant.PlantParams(model="6dof", roll_mode="free")
        core: Any = plant6dof.Remus100SixDof(params, plant6dof.SixDofParams(), plant6dof.initial_vector(params))
    else:
        core = plant.Remus100Attitude(plant.PlantParams(), plant.initial_state())
    gc.collect()
    t0 = time.perf_counter()
    for _ in range(steps):
        core.step(h, (1.0, 0.5), (0.1, 0.2, -0.1))
        core.fmu_output_values()
    return time.perf_counter() - t0


def measure(repeat: int, fmu_dir: Path) -> Dict[str, Any]:
    """Warm-up, then ``repeat`` interleaved pairs of runs (the order alternating)."""
    samples: Dict[str, Any] = {"load_before": [round(x, 2) for x in os.getloadavg()],
                               "runs": {m: [] for m in SCENARIOS}, "core": {m: [] for m in SCENARIOS}}
    for model, scenario in SCENARIOS.items():            # warm-up: extraction, imports, caches
        run_fmus(scenario, fmu_dir)
    for i in range(repeat):
        order = list(SCENARIOS) if i % 2 == 0 else list(reversed(SCENARIOS))
        print(f"repeat {i + 1}/{repeat}: {', '.join(order)}", file=sys.stderr, flush=True)
        for model in order:
            samples["runs"][model].append(run_fmus(SCENARIOS[model], fmu_dir))
        for model in order:
            samples["core"][model].append(plant_core(model))
    samples["load_after"] = [round(x, 2) for x in os.getloadavg()]
    return samples


def summary_of(samples: Dict[str, Any]) -> Dict[str, Any]:
    """Medians per model, the 6-DOF / attitude ratios and whether the target is met."""
    med = statistics.median
    runs, core = samples["runs"], samples["core"]

    def median_of(model: str, key: str) -> float:
        return med(r[key] for r in runs[model])

    def ratios(key: str) -> Dict[str, float]:
        pairs = [b[key] / a[key] for a, b in zip(runs["attitude"], runs["6dof"])]
        return {"of_medians": median_of("6dof", key) / median_of("attitude", key), "median_of_pairs": med(pairs)}

    out: Dict[str, Any] = {f"{model}_{key}": median_of(model, key)
                           for model in SCENARIOS for key in ("wall_s", "loop_s", "cpu_s")}
    out.update({f"{model}_core_s": med(core[model]) for model in SCENARIOS})
    out.update({f"ratio_{key[:-2]}": ratios(key) for key in ("wall_s", "loop_s", "cpu_s")})
    out["ratio_core"] = out["6dof_core_s"] / out["attitude_core_s"]
    counted = samples.get("instructions")
    if counted:
        out["attitude_instructions_per_step"] = counted["attitude"]["per_step"]
        out["6dof_instructions_per_step"] = counted["6dof"]["per_step"]
        out["ratio_instructions"] = counted["6dof"]["per_step"] / counted["attitude"]["per_step"]
    out.update({"target_ratio": TARGET_RATIO, "target_met": out["ratio_wall"]["of_medians"] <= TARGET_RATIO,
                "repeats": len(runs["attitude"]), "load_average_before": samples["load_before"],
                "load_average_after": samples["load_after"]})
    return out


def report(s: Dict[str, Any], machine: Dict[str, Any]) -> str:
    met = {True: "met", False: "NOT met"}
    rows = [("wall (instantiate .. terminate)", "wall_s", "wall"), ("stepping loop", "loop_s", "loop"),
            ("CPU time of the run", "cpu_s", "cpu")]
    lines = [f"# 6-DOF plant benchmark ({machine['created_utc']})", "",
             f"Scenario 1, {CONTROLLER}, 8000 steps through the FMUs (fmpy master, Gauss-Seidel); medians of "
             f"{s['repeats']} interleaved repeats; {machine['cpu']}, Python {machine['python']}; commit "
             f"{machine['commit']}; the FMUs' core: {machine.get('fmu_core', 'not recorded')}; load average before "
             f"{s['load_average_before']}, after {s['load_average_after']}.",
             "", "| measure | attitude plant | 6-DOF plant | ratio (of medians / median of pairs) |",
             "|---|---|---|---|"]
    for label, key, ratio in rows:
        r = s[f"ratio_{ratio}"]
        lines.append(f"| {label} | {s['attitude_' + key]:.3f} s | {s['6dof_' + key]:.3f} s | "
                     f"{r['of_medians']:.2f} / {r['median_of_pairs']:.2f} |")
    lines += [f"| the plant's core alone, 8000 steps in process | {s['attitude_core_s']:.3f} s | "
              f"{s['6dof_core_s']:.3f} s | {s['ratio_core']:.2f} |"]
    if "ratio_instructions" in s:
        per_step = s["attitude_instructions_per_step"] / 1e3, s["6dof_instructions_per_step"] / 1e3
        lines.append(f"| instructions per step through the FMUs (valgrind) | {per_step[0]:.0f} k | "
                     f"{per_step[1]:.0f} k | {s['ratio_instructions']:.2f} |")
    lines += ["",
              f"Target: 6-DOF wall time <= {TARGET_RATIO:g} x the attitude plant's: "
              f"{s['ratio_wall']['of_medians']:.2f} x, {met[s['target_met']]}."]
    return "\n".join(lines) + "\n"


def git_commit() -> str:
    import subprocess
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True,
                              timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT,
                               capture_output=True, text=True, timeout=10).stdout.strip()
        return head + (" (modified)" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def write_atomic(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7, help=f"interleaved repeats (default 7, at least {MIN_REPEAT})")
    ap.add_argument("--out", default=str(RESULTS / "bench_6dof.json"),
                    help="the JSON (default benchmarks/results/bench_6dof.json)")
    ap.add_argument("--no-instructions", action="store_true", help="skip the valgrind instruction counts")
    ap.add_argument("--instructions-time", type=float, default=100.0,
                    help="simulated seconds of the instruction counts (default 100)")
    args = ap.parse_args(argv)
    if args.repeat < MIN_REPEAT:
        ap.error(f"--repeat must be >= {MIN_REPEAT}")
    with tempfile.TemporaryDirectory(prefix="bench_6dof_") as tmp:
        build_fmu.build_all(out_dir=Path(tmp), log=None)
        from runner.cosim.fmus import core_variant
        fmu_core = core_variant(Path(tmp) / "AuvPlant.fmu")
        samples = measure(args.repeat, Path(tmp))
        if not args.no_instructions and shutil.which("valgrind"):
            samples["instructions"] = count_instructions(Path(tmp), args.instructions_time)
    machine = {"created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
               "cpu": f"{os.cpu_count()} CPUs, {platform.processor() or platform.machine()}",
               "python": platform.python_version(), "platform": platform.platform(), "commit": git_commit(),
               "fmu_core": fmu_core}
    summary = summary_of(samples)
    doc = {"benchmark": "6dof", "machine": machine, "summary": summary, "samples": samples}
    out = Path(args.out)
    write_atomic(out, json.dumps(doc, indent=1) + "\n")
    print(report(summary, machine))
    print(f"  {out}")
    return 0


if __name__ == "__main__":
    # This process has loaded pythonfmu FMUs: leave through exit_process (the atexit callbacks,
    # where the master removes its unzipped FMUs, then no C-level exit handlers).
    from runner.common.process import exit_process
    exit_process(main())
