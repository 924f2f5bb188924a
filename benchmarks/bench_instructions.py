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

    python benchmarks/bench_instructions.py                       # fmpy, proposed, quarters of 800 s
    python benchmarks/bench_instructions.py --mode inproc --controller comparison1
    python benchmarks/bench_instructions.py --stop-times 0.1 800 3200   # 1x against 4x
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
from pathlib import Path
from typing import List, Sequence

ROOT = Path(__file__).resolve().parents[1]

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


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--mode", choices=("fmpy", "inproc"), default="fmpy",
                    help="through the FMUs (default) or the in-process closed loop")
    ap.add_argument("--controller", default="proposed", choices=("proposed", "comparison1", "comparison2"))
    ap.add_argument("--stop-times", type=float, nargs="+", default=[0.1, 200.0, 400.0, 600.0, 800.0],
                    metavar="T", help="increasing stop times (s); the first is the baseline (default: "
                                      "0.1 and the quarters of Scenario 1)")
    args = ap.parse_args(argv)
    if shutil.which("valgrind") is None:
        print("error: valgrind is not on PATH (this measurement needs it)", file=sys.stderr)
        return 2
    times: List[float] = args.stop_times
    if len(times) < 2 or any(b <= a for a, b in zip(times, times[1:])):
        print("error: --stop-times needs at least two increasing times", file=sys.stderr)
        return 2
    step = 0.1
    counts = []
    for t in times:
        counts.append(count(args.mode, args.controller, t))
        print(f"  t = {t:g} s: {counts[-1]:,} instructions", file=sys.stderr, flush=True)
    print(f"Scenario 1, {args.mode}, {args.controller}: instructions per communication step")
    print("| interval | steps | instructions per step | / first interval |")
    print("|---|---|---|---|")
    first = None
    for (t0, c0), (t1, c1) in zip(zip(times, counts), zip(times[1:], counts[1:])):
        steps = round(t1 / step) - round(t0 / step)
        per = (c1 - c0) / steps
        first = per if first is None else first
        print(f"| {t0:g} - {t1:g} s | {steps} | {per:,.0f} | {per / first:.3f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
