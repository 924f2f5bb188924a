"""The campaign engine (issue 13): scaling over workers, per-task overhead, worker memory.

    python benchmarks/bench_campaign.py [--repeat N] [--tasks N] [--pairs N] [--instances N] [--out FILE]

For Scenario 1 with the proposed controller (8000 steps, full 800 s), each repeat measures, in
this order:

- **bare run**: one co-simulation and its metrics in a plain process, exactly what a task does
  (``master.simulate`` + ``compute_metrics``), the mean of a few runs after a warm-up run;
- **1 worker / 2 workers**: ``--tasks`` tasks per worker (identical runs under distinct keys) on a
  local cluster of that many workers (``runner.campaign.engine.Engine.local``), from the first
  submit to the last outcome collected; throughput = tasks / that wall time (cluster start and
  FMU shipping are measured apart, once);
- **overhead** = the part outside the task + the part inside it, each a fraction of a bare run:
  - *outside* (scheduling, transfer of the task and of its outcome, collection): from the
    1-worker batches, (wall time per task - the mean of the tasks' own times measured inside the
    worker) / that mean. Tasks are pipelined as in a campaign, so this is what a campaign pays;
  - *inside* (running in a worker thread beside Dask's event loop): in pairs, one bare run in a
    persistent plain process (``BareServer``) and one task alone on the 1-worker cluster, the
    order alternating; the median over the pairs of (task's own time - bare run) / bare run.
    Pairs because this machine's speed drifts by up to 40 % over seconds (the same bare run takes
    0.55 to 0.95 s): runs measured blocks apart differ by the drift, a pair's two runs seconds
    apart hardly;
  - the idle time of a worker between two of its tasks (from the batches);
- **memory**: every worker's resident set after the tasks and its peak (``ru_maxrss``).

The pairs are spread over ``--instances`` bare processes and as many 1-worker clusters, each
cluster against another bare process from repeat to repeat: identical processes differ among
themselves by a few per cent for their whole life (memory layout; ``instance_spread`` reports it),
so pairs with one process of each kind measure that difference as much as the overhead. The
in-task median comes with a 95 % bootstrap interval over its pairs (``median_interval``), the
overhead's interval is the outside part plus that.

Scaling = 2-worker throughput / 1-worker throughput. The machine's own ceiling for it, in every
repeat (with ``--instances`` >= 2): two bare processes, each run alone and then both at once
(``machine_ceiling``; two runs at once each take longer than alone on this host). Medians over the
repeats (the configurations interleaved: bare, 1, 2, pairs, ceiling, bare, 1, 2, ...). Targets:
scaling >= 1.8, overhead <= 5 %, worker memory <= 300 MB. The load average before and after is recorded: on this 2-core machine the numbers are
only meaningful with the load below ~1.5 (another job's CPU use takes directly from the second
worker). Writes ``benchmarks/results/campaign.json`` (structure: ``summary`` and ``samples``, see
``summary_of``) and prints a short markdown report. The FMUs are built by this script into a
temporary directory (never ``build/fmu``).
"""
from __future__ import annotations

import argparse
import datetime as _dt
import importlib.metadata as md
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
for _p in (ROOT / "fmu_src", ROOT):
    if str(_p) not in sys.path:
        sys.path.insert(0, str(_p))

import build_fmu  # noqa: E402

from runner.campaign.engine import Engine, RunTask  # noqa: E402
from runner.cosim.master import PLANT_MODEL  # noqa: E402

RESULTS = HERE / "results"
CONTROLLER = "proposed"
MODELS = (PLANT_MODEL, "TransverseFuzzyController")
TARGET_SCALING = 1.8
TARGET_OVERHEAD = 0.05
TARGET_MEMORY_MB = 300.0

BARE = """
import json, sys, time
sys.path[:0] = {paths!r}
from auvtf.scenario import paper_scenario
from runner.cosim import master
from runner.study.metrics import compute_metrics
sc = paper_scenario(1)
times = []
for i in range({n} + 1):
    t0 = time.perf_counter()
    r = master.simulate(sc, {controller!r}, fmu_dir={fmu_dir!r})
    compute_metrics(r.columns, sc.torque_limit)
    times.append(time.perf_counter() - t0)
print(json.dumps(times[1:]))
"""


SERVER = """
import sys, time
sys.path[:0] = {paths!r}
from auvtf.scenario import paper_scenario
from runner.cosim import master
from runner.study.metrics import compute_metrics
sc = paper_scenario(1)
def once():
    t0 = time.perf_counter()
    r = master.simulate(sc, {controller!r}, fmu_dir={fmu_dir!r})
    compute_metrics(r.columns, sc.torque_limit)
    return time.perf_counter() - t0
once()
print("ready", flush=True)
for line in sys.stdin:
    print(repr(once()), flush=True)
"""


class BareServer:
    """A plain process that runs one bare run (simulate + metrics) per request, after a warm-up."""

    def __init__(self, fmu_dir: Path) -> None:
        code = SERVER.format(paths=[str(ROOT / "fmu_src"), str(ROOT)], controller=CONTROLLER, fmu_dir=str(fmu_dir))
        self.proc = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     text=True)
        if self.proc.stdout.readline().strip() != "ready":
            raise RuntimeError("the bare-run process did not start")

    def start(self) -> None:
        self.proc.stdin.write("run\n")
        self.proc.stdin.flush()

    def result(self) -> float:
        return float(self.proc.stdout.readline())

    def run(self) -> float:
        self.start()
        return self.result()

    def close(self) -> None:
        self.proc.stdin.close()
        self.proc.wait(timeout=30)


def paired(engine: Engine, server: BareServer, n: int, tag: str) -> List[Dict[str, float]]:
    """``n`` pairs of one bare run and one task alone on ``engine`` (order alternating)."""
    pairs = []
    for i in range(n):
        record: Dict[str, float] = {}
        for what in (("bare", "task") if i % 2 == 0 else ("task", "bare")):
            if what == "bare":
                record["bare_s"] = server.run()
                continue
            outcomes: List[Dict[str, Any]] = []
            t0 = time.perf_counter()
            engine.run(_tasks(1, f"{tag}-{i}"), lambda task, o: outcomes.append(o))
            record["wall_s"] = time.perf_counter() - t0
            if outcomes[0]["status"] != "ok":
                raise RuntimeError(f"benchmark run failed: {outcomes[0]['message']}")
            record["task_time_s"] = outcomes[0]["task_time"]
        pairs.append(record)
    return pairs


def machine_ceiling(a: BareServer, b: BareServer, rounds: int) -> Dict[str, Any]:
    """What this machine itself allows two workers: ``rounds`` times, a bare run in ``a`` alone,
    one in ``b`` alone, then one in each at once. Two runs at once take longer each than alone
    (the two CPUs share caches, memory and the host); ``ceiling`` = 2 x mean alone / mean at once
    is the throughput two plain processes reach over one, the bound of any engine's scaling."""
    alone: List[float] = []
    together: List[float] = []
    for _ in range(rounds):
        alone += [a.run(), b.run()]
        a.start()
        b.start()
        together += [a.result(), b.result()]
    return {"alone_s": alone, "together_s": together,
            "ceiling": 2.0 * statistics.fmean(alone) / statistics.fmean(together)}


def bare_runs(fmu_dir: Path, n: int) -> List[float]:
    """Seconds of ``n`` runs (+ metrics) in a fresh plain process, after one warm-up run."""
    code = BARE.format(paths=[str(ROOT / "fmu_src"), str(ROOT)], n=n, controller=CONTROLLER, fmu_dir=str(fmu_dir))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def _tasks(n: int, tag: str) -> List[RunTask]:
    from auvtf.scenario import paper_scenario
    sc = paper_scenario(1)
    return [RunTask(f"bench-{tag}-{i}", sc, CONTROLLER, {}, {}) for i in range(n)]


def _worker_memory() -> Dict[str, float]:
    import resource

    import psutil
    return {"rss_mb": psutil.Process().memory_info().rss / 1e6,
            "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e3}


def engine_batch(engine: Engine, n: int, tag: str) -> Dict[str, Any]:
    """``n`` tasks on ``engine``: wall time from the submit to the last outcome, the tasks' own times."""
    outcomes: List[Dict[str, Any]] = []
    tasks = _tasks(n, tag)
    t0 = time.perf_counter()
    engine.run(tasks, lambda task, o: outcomes.append(o))
    wall = time.perf_counter() - t0
    bad = [o["message"] for o in outcomes if o["status"] != "ok"]
    if bad:
        raise RuntimeError(f"benchmark runs failed: {bad[:3]}")
    gaps = []
    for worker in {o["worker"] for o in outcomes}:
        mine = sorted((o for o in outcomes if o["worker"] == worker), key=lambda o: o["started"])
        gaps += [b["started"] - a["finished"] for a, b in zip(mine, mine[1:])]
    return {"tasks": n, "wall_s": wall, "task_time_s": statistics.fmean(o["task_time"] for o in outcomes),
            "task_time_median_s": statistics.median(o["task_time"] for o in outcomes),
            "gap_s": statistics.median(gaps) if gaps else 0.0,
            "throughput_runs_per_s": n / wall, "memory": list(engine.client.run(_worker_memory).values())}


def start(workers: int, fmu_dir: Path) -> Dict[str, Any]:
    t0 = time.perf_counter()
    engine = Engine.local(workers)
    t1 = time.perf_counter()
    engine.ship(fmu_dir, MODELS)
    engine_batch(engine, workers, f"warm{workers}")          # every worker loads the FMUs once
    return {"engine": engine, "start_s": t1 - t0, "ship_s": time.perf_counter() - t1}


def median_interval(values: Sequence[float], confidence: float = 0.95, draws: int = 4000,
                    seed: int = 0) -> List[float]:
    """Bootstrap interval of the median of ``values``: the ``confidence`` range of the medians of
    ``draws`` resamples (with replacement). How far the paired in-task median could move with
    other pairs of the same runs."""
    import numpy as np
    v = np.asarray(values, dtype=float)
    medians = np.median(np.random.default_rng(seed).choice(v, size=(draws, v.size)), axis=1)
    return [float(q) for q in np.quantile(medians, [(1.0 - confidence) / 2.0, (1.0 + confidence) / 2.0])]


def instance_spread(pairs: Sequence[Dict[str, Any]], instance: str, key: str) -> Optional[float]:
    """How much the processes of one role differ among themselves: (largest - smallest) / smallest
    of each process's median ``key`` over its pairs (None with one process). Identical processes
    differ by a few per cent for their whole life (memory layout), which pairs with one process
    of each kind cannot tell from an overhead."""
    by: Dict[Any, List[float]] = {}
    for p in pairs:
        if instance in p:
            by.setdefault(p[instance], []).append(p[key])
    if len(by) < 2:
        return None
    medians = [statistics.median(v) for v in by.values()]
    return (max(medians) - min(medians)) / min(medians)


def summary_of(samples: Dict[str, Any]) -> Dict[str, Any]:
    """The headline numbers (medians over the repeats) and whether each target is met."""
    med = statistics.median
    bare = [statistics.fmean(r["bare_s"]) for r in samples["repeats"]]
    one = [r["one_worker"] for r in samples["repeats"]]
    two = [r["two_workers"] for r in samples["repeats"]]
    scaling = [b["throughput_runs_per_s"] / a["throughput_runs_per_s"] for a, b in zip(one, two)]
    ceilings = [r["ceiling"]["ceiling"] for r in samples["repeats"] if "ceiling" in r]
    pairs = [p for r in samples["repeats"] for p in r["pairs"]]
    engine_only = [(a["wall_s"] / a["tasks"] - a["task_time_s"]) / a["task_time_s"] for a in one]
    in_task = [(p["task_time_s"] - p["bare_s"]) / p["bare_s"] for p in pairs]
    overhead = [med(engine_only) + med(in_task)]
    in_task_interval = median_interval(in_task)
    spreads = {role: instance_spread(pairs, f"{role}_instance", key)
               for role, key in (("bare", "bare_s"), ("worker", "task_time_s"))}
    memory = [m for r in samples["repeats"] for key in ("one_worker", "two_workers") for m in r[key]["memory"]]
    rss, peak = max(m["rss_mb"] for m in memory), max(m["peak_mb"] for m in memory)
    return {
        "bare_run_s": med(bare),
        "throughput_1_worker_runs_per_s": med(a["throughput_runs_per_s"] for a in one),
        "throughput_2_workers_runs_per_s": med(b["throughput_runs_per_s"] for b in two),
        "scaling": med(scaling), "scaling_target": TARGET_SCALING, "scaling_met": med(scaling) >= TARGET_SCALING,
        "machine_ceiling": med(ceilings) if ceilings else None,
        "scaling_of_ceiling": (med([s / c for s, c in zip(scaling, ceilings)])
                               if len(ceilings) == len(scaling) else None),
        "overhead_fraction": med(overhead), "overhead_target": TARGET_OVERHEAD,
        "overhead_met": med(overhead) <= TARGET_OVERHEAD,
        "overhead_outside_task_fraction": med(engine_only), "overhead_in_task_fraction": med(in_task),
        "overhead_in_task_interval_95": in_task_interval,
        "instances": samples.get("instances", 1),
        "bare_instance_spread": spreads["bare"], "worker_instance_spread": spreads["worker"],
        "overhead_interval_95": [med(engine_only) + x for x in in_task_interval],
        "gap_between_tasks_ms": 1e3 * med(a["gap_s"] for a in one + two),
        "worker_rss_mb_max": rss, "worker_peak_mb_max": peak, "memory_target_mb": TARGET_MEMORY_MB,
        "memory_met": peak <= TARGET_MEMORY_MB,
        "cluster_start_s": samples["start"], "fmu_ship_s": samples["ship"],
        "load_average_before": samples["load_before"], "load_average_after": samples["load_after"],
        "repeats": len(samples["repeats"]), "tasks_per_worker": samples["tasks_per_worker"],
        "overhead_pairs": len(pairs),
    }


def _pct(x: Optional[float]) -> str:
    return "n/a" if x is None else f"{100 * x:.1f} %"


def _times(x: Optional[float]) -> str:
    return "n/a" if x is None else f"{x:.2f} x"


def report(summary: Dict[str, Any], machine: Dict[str, Any]) -> str:
    s = summary
    ok = {True: "met", False: "NOT met"}
    lines = [f"# Campaign engine benchmark ({machine['created_utc']})", "",
             f"Scenario 1, {CONTROLLER}, 8000 steps per run; medians of {s['repeats']} repeats, "
             f"{s['tasks_per_worker']} tasks per worker; {machine['cpu']}, Python {machine['python']}, "
             f"dask {machine['dask']}; load average before {s['load_average_before']}, after {s['load_average_after']}.",
             "", "| measure | value | target |", "|---|---|---|",
             f"| bare run (simulate + metrics, plain process) | {s['bare_run_s']:.3f} s | |",
             f"| throughput, 1 worker | {s['throughput_1_worker_runs_per_s']:.3f} runs/s | |",
             f"| throughput, 2 workers | {s['throughput_2_workers_runs_per_s']:.3f} runs/s | |",
             f"| scaling 2 vs 1 worker | {s['scaling']:.2f} x | >= {TARGET_SCALING} ({ok[s['scaling_met']]}) |",
             f"| the machine's ceiling: 2 plain processes at once vs 1 | {_times(s['machine_ceiling'])} | |",
             f"| ... the scaling as a fraction of that ceiling (per repeat) | {_pct(s['scaling_of_ceiling'])} | |",
             f"| per-task overhead vs bare run (outside + inside) | "
             f"{100 * s['overhead_fraction']:.1f} % | <= {100 * TARGET_OVERHEAD:.0f} % "
             f"({ok[s['overhead_met']]}) |",
             f"| ... 95 % interval of that median (bootstrap over the pairs) | "
             f"{100 * s['overhead_interval_95'][0]:.1f} - {100 * s['overhead_interval_95'][1]:.1f} % | |",
             f"| identical processes among themselves ({s['instances']} of each; spread of their medians): "
             f"bare / worker | {_pct(s['bare_instance_spread'])} / {_pct(s['worker_instance_spread'])} | |",
             f"| of it outside the task (scheduling, transfer, collection) | {100 * s['overhead_outside_task_fraction']:.1f} % | |",
             f"| of it inside the task (the same run in a worker thread vs the bare run; median of "
             f"{s['overhead_pairs']} pairs) | "
             f"{100 * s['overhead_in_task_fraction']:.1f} % | |",
             f"| idle time of a worker between two tasks (median) | {s['gap_between_tasks_ms']:.1f} ms | |",
             f"| worker memory, resident / peak (max over workers) | {s['worker_rss_mb_max']:.0f} / "
             f"{s['worker_peak_mb_max']:.0f} MB | <= {TARGET_MEMORY_MB:.0f} MB ({ok[s['memory_met']]}) |",
             f"| cluster start / FMU shipping (once) | {s['cluster_start_s']:.1f} s / {s['fmu_ship_s']:.2f} s | |"]
    return "\n".join(lines) + "\n"


def instance_pairs(engines: Sequence[Engine], servers: Sequence[BareServer], n: int, r: int) -> List[Dict[str, Any]]:
    """``n`` pairs for repeat ``r``, spread over every 1-worker cluster, each against another bare
    process from repeat to repeat; each record names its two processes."""
    records: List[Dict[str, Any]] = []
    for k, engine in enumerate(engines):
        j = (k + r) % len(servers)
        count = n // len(engines) + (1 if k < n % len(engines) else 0)
        for record in paired(engine, servers[j], count, f"p-{r}-{k}"):
            records.append({**record, "worker_instance": k, "bare_instance": j})
    return records


def measure(repeat: int, tasks: int, fmu_dir: Path, pairs: int = 8, instances: int = 3) -> Dict[str, Any]:
    samples: Dict[str, Any] = {"load_before": [round(x, 2) for x in os.getloadavg()], "repeats": [],
                               "tasks_per_worker": tasks, "instances": instances}
    one, two = start(1, fmu_dir), start(2, fmu_dir)
    samples["start"], samples["ship"] = two["start_s"], two["ship_s"]
    engines = [one["engine"]] + [start(1, fmu_dir)["engine"] for _ in range(instances - 1)]
    servers = [BareServer(fmu_dir) for _ in range(instances)]
    try:
        for r in range(repeat):
            print(f"repeat {r + 1}/{repeat}: bare, 1 worker, 2 workers, {pairs} pairs ...", file=sys.stderr, flush=True)
            samples["repeats"].append({"bare_s": bare_runs(fmu_dir, 3),
                                       "one_worker": engine_batch(one["engine"], tasks, f"1-{r}"),
                                       "two_workers": engine_batch(two["engine"], 2 * tasks, f"2-{r}"),
                                       "pairs": instance_pairs(engines, servers, pairs, r),
                                       **({"ceiling": machine_ceiling(servers[r % instances],
                                                                      servers[(r + 1) % instances], 3)}
                                          if instances > 1 else {})})
    finally:
        for server in servers:
            server.close()
        for engine in engines:
            engine.close()
        two["engine"].close()
    samples["load_after"] = [round(x, 2) for x in os.getloadavg()]
    return samples


def main(argv: Sequence[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="repeats (default 3)")
    ap.add_argument("--tasks", type=int, default=12, help="tasks per worker and repeat (default 12)")
    ap.add_argument("--pairs", type=int, default=8, help="overhead pairs per repeat (default 8)")
    ap.add_argument("--instances", type=int, default=3,
                    help="bare processes and 1-worker clusters the pairs are spread over (default 3)")
    ap.add_argument("--out", default=str(RESULTS / "campaign.json"), help="the JSON (default benchmarks/results/campaign.json)")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="bench_campaign_") as tmp:
        build_fmu.build_all(out_dir=Path(tmp), log=None)
        samples = measure(args.repeat, args.tasks, Path(tmp), args.pairs, args.instances)
    machine = {"created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
               "cpu": f"{os.cpu_count()} CPUs, {platform.processor() or platform.machine()}",
               "python": platform.python_version(), "dask": md.version("dask"), "distributed": md.version("distributed")}
    summary = summary_of(samples)
    doc = {"benchmark": "campaign", "machine": machine, "summary": summary, "samples": samples}
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp_out = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    tmp_out.write_text(json.dumps(doc, indent=1) + "\n")
    os.replace(tmp_out, out)
    print(report(summary, machine))
    print(f"  {out}")


if __name__ == "__main__":
    main()
