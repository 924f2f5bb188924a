"""Instructions per communication step, counted by valgrind: a cost measure without timing noise.

Wall and CPU times on a shared virtual machine vary by +-20 % between identical runs (the host's
load). The number of executed machine instructions barely does (~0.1 %, hash seeds and the like), so it
shows small changes of the per-step cost and whether that cost changes as simulated time
advances. It is not a time (instructions per second differ between code paths), so use it to
compare versions and phases of a run, and the timed suite (``bench_suite.py``) for the targets.

Method: run Scenario 1 under ``valgrind --tool=callgrind`` up to several stop times (the first one
is a baseline that includes the interpreter, the imports and the FMU loading), then take
differences: (instructions up to t_i+1 - instructions up to t_i) / (steps between them). Needs
valgrind on PATH; about 10 s of valgrind time per 1000 steps through the FMUs. Usage::

    python benchmarks/bench_instructions.py                       # fmpy, proposed: quarters of 800 s, then to 3200 s
    python benchmarks/bench_instructions.py --mode inproc --controller comparison1
    python benchmarks/bench_instructions.py --stop-times 0.1 800 3200   # 1x against 4x

Besides the table on stdout it writes every count to ``benchmarks/results/instructions.json``
(``--out FILE``; ``--out -`` writes none): what the README's instruction table is generated
from (``python -m runner readme``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Dict, List, Sequence

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "results" / "instructions.json"
#: Scenario 1's communication step (s).
STEP = 0.1

# The run itself, in a fresh interpreter under valgrind (argv: mode, controller, stop time).
CHILD = r"""
import sys
sys.path[:0] = [sys.argv[4], sys.argv[5]]
from dataclasses import replace
from auvtf.scenario import paper_scenario
mode, controller, stop = sys.argv[1], sys.argv[2], float(sys.argv[3])
sc = replace(paper_scenario(1), stop_time=stop)
if mode == "inproc":
    from auvtf import closed_loop
    closed_loop.simulate(sc, controller)
else:
    from runner.cosim import master
    from runner.common import process
    master.simulate(sc, controller)
    process.exit_process(0)
"""


def count(mode: str, controller: str, stop_time: float) -> int:
    """Instructions executed by one run of Scenario 1 up to stop_time (whole process)."""
    cmd = ["valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null", sys.executable, "-c", CHILD,
           mode, controller, repr(stop_time), str(ROOT / "fmu_src"), str(ROOT)]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    m = re.search(r"Collected : (\d+)", proc.stderr)
    if proc.returncode != 0 or m is None:
        raise SystemExit(f"valgrind run failed (exit {proc.returncode}): {proc.stderr.strip()[-400:]}")
    return int(m.group(1))


def intervals(times: Sequence[float], counts: Sequence[int], step: float = STEP) -> List[Dict[str, Any]]:
    """Instructions per communication step between consecutive stop times."""
    out = []
    for (t0, c0), (t1, c1) in zip(zip(times, counts), zip(times[1:], counts[1:])):
        steps = round(t1 / step) - round(t0 / step)
        out.append({"from_s": t0, "to_s": t1, "steps": steps, "per_step": (c1 - c0) / steps})
    return out


def _tool_version(cmd: Sequence[str]) -> str:
    try:
        return subprocess.run(list(cmd), capture_output=True, text=True, timeout=30).stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def started() -> Dict[str, str]:
    """When the measurement started and at which commit (``-dirty``: the work tree differed)."""
    return {"date": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
            "git": _tool_version(["git", "-C", str(ROOT), "describe", "--always", "--dirty"])}


def document(args: argparse.Namespace, start: Dict[str, str], times: Sequence[float],
             counts: Sequence[int]) -> Dict[str, Any]:
    """The JSON file's content: the run's settings, the machine, every count and the intervals."""
    return {"command": "python benchmarks/bench_instructions.py " + " ".join(
                ["--mode", args.mode, "--controller", args.controller, "--stop-times"] + [f"{t:g}" for t in times]),
            **start,
            "valgrind": _tool_version(["valgrind", "--version"]),
            "python": platform.python_version(), "machine": platform.machine(),
            "scenario": "scenario1", "step_s": STEP, "mode": args.mode, "controller": args.controller,
            "stop_times_s": list(times), "instructions": list(counts),
            "intervals": intervals(times, counts)}


def write_json(path: Path, doc: Dict[str, Any]) -> None:
    """``doc`` to ``path``, atomically."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    os.replace(tmp, path)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--mode", choices=("fmpy", "inproc"), default="fmpy",
                    help="through the FMUs (default) or the in-process closed loop")
    ap.add_argument("--controller", default="proposed", choices=("proposed", "comparison1", "comparison2"))
    ap.add_argument("--stop-times", type=float, nargs="+", default=[0.1, 200.0, 400.0, 600.0, 800.0, 3200.0],
                    metavar="T", help="increasing stop times (s); the first is the baseline (default: "
                                      "0.1, the quarters of Scenario 1 and 4x its duration)")
    ap.add_argument("--out", default=str(OUT), metavar="FILE",
                    help="JSON file for the counts (default benchmarks/results/instructions.json; - for none)")
    args = ap.parse_args(argv)
    if shutil.which("valgrind") is None:
        print("error: valgrind is not on PATH (this measurement needs it)", file=sys.stderr)
        return 2
    times: List[float] = args.stop_times
    if len(times) < 2 or any(b <= a for a, b in zip(times, times[1:])):
        print("error: --stop-times needs at least two increasing times", file=sys.stderr)
        return 2
    start = started()
    counts = []
    for t in times:
        counts.append(count(args.mode, args.controller, t))
        print(f"  t = {t:g} s: {counts[-1]:,} instructions", file=sys.stderr, flush=True)
    print(f"Scenario 1, {args.mode}, {args.controller}: instructions per communication step")
    print("| interval | steps | instructions per step | / first interval |")
    print("|---|---|---|---|")
    rows = intervals(times, counts)
    for row in rows:
        print(f"| {row['from_s']:g} - {row['to_s']:g} s | {row['steps']} | {row['per_step']:,.0f} "
              f"| {row['per_step'] / rows[0]['per_step']:.3f} |")
    if args.out != "-":
        write_json(Path(args.out), document(args, start, times, counts))
        print(f"wrote {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
