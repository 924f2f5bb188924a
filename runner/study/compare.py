"""The main job: the paper's study (Sec. 4), both scenarios x all three controllers, through FMUs.

``python -m runner compare [--out DIR]`` runs every (scenario, controller) co-simulation in
parallel worker processes (one per core), writes each run's CSV/JSON, then computes the
metrics, the figures and ``report.md`` in the parent. A single progress line on stderr counts
the simulated steps of all runs together.

Workers are separate processes because pythonfmu FMUs run inside the host's interpreter (one
GIL): processes are the only way to use both cores. The parent loads no FMU before forking.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import queue
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from auvtf.scenario import Scenario

from ..common.errors import RunnerError, UsageError

PAPER_SCENARIOS = ("scenario1", "scenario2")

#: The master couplings the study measures besides Gauss-Seidel, as (algorithm, compensated).
#: Every controller runs compensated (delay_steps set from the topology); the proposed one also
#: uncompensated (delay_steps = 0), for scale.
COUPLINGS = (("jacobi-direct", True), ("jacobi", True), ("jacobi-direct", False), ("jacobi", False))
#: Where the coupling runs go, below the study's directory.
COUPLING_DIR = "coupling"


def coupling_label(algorithm: str, compensated: bool) -> str:
    """The name of a coupling run's directory: the algorithm, plus '-uncompensated'."""
    return algorithm if compensated else f"{algorithm}-uncompensated"


@dataclass(frozen=True)
class RunTask:
    """One co-simulation of the study."""

    index: int
    scenario: Scenario
    controller: str
    controller_params: Dict[str, Any]
    plant_params: Dict[str, Any]
    out_dir: Path
    fmu_dir: Optional[Path]
    algorithm: str = "gauss-seidel"
    coupling: str = ""                  # '' for the study's Gauss-Seidel runs, else coupling_label


@dataclass(frozen=True)
class RunOutcome:
    """What a worker hands back: the columns (for metrics/figures) and where the files are."""

    scenario: str
    controller: str
    coupling: str
    names: Tuple[str, ...]
    data: np.ndarray
    parameters: Dict[str, Dict[str, Any]]
    csv_path: Path
    json_path: Path
    wall_time: float


_PROGRESS: Optional["mp.Queue[Tuple[int, int, int]]"] = None


def _init_worker(progress: "mp.Queue[Tuple[int, int, int]]") -> None:
    global _PROGRESS
    _PROGRESS = progress


def _run(task: RunTask) -> RunOutcome:
    """Worker: one co-simulation, written to disk, returned as columns."""
    from ..cosim import master, results

    def report(done: int, total: int) -> None:
        if _PROGRESS is not None:
            _PROGRESS.put((task.index, done, total))

    result = master.simulate(task.scenario, task.controller, task.controller_params,
                             task.plant_params, task.algorithm, report, task.fmu_dir)
    csv_path, json_path = results.write_result(result, task.out_dir)
    return RunOutcome(task.scenario.name, task.controller, task.coupling, tuple(result.names), result.data,
                      result.parameters, csv_path, json_path, result.wall_time)


def check_output_dir(out: Path) -> None:
    """Fail before any work if ``out`` cannot hold the results (UsageError, exit 2)."""
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out}: exists and is not a directory")
    probe = out
    while not probe.exists():
        if probe == probe.parent:
            break
        probe = probe.parent
    if not probe.is_dir():
        raise UsageError(f"--out {out}: {probe} is not a directory")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise UsageError(f"--out {out}: {probe} is not writable")


def _progress_line(done: Sequence[int], total: Sequence[int], finished: int, runs: int) -> str:
    d, n = sum(done), max(sum(total), 1)
    width = 30
    fill = int(width * d / n)
    return f"compare [{'#' * fill}{'-' * (width - fill)}] {100.0 * d / n:5.1f}%  {finished}/{runs} runs"


def _context() -> Any:
    return mp.get_context("fork") if sys.platform.startswith("linux") else mp.get_context()


def run_study(pool: ProcessPoolExecutor, progress: "mp.Queue[Tuple[int, int, int]]",
              tasks: Sequence[RunTask], show_progress: bool) -> List[RunOutcome]:
    """Run the tasks on the pool's workers, with one combined progress line."""
    done = [0] * len(tasks)
    total = [t.scenario.steps + 1 for t in tasks]
    outcomes: List[RunOutcome] = []
    shown = ""
    futures = {pool.submit(_run, t): t for t in tasks}
    pending = set(futures)
    while pending:
        finished_now = [f for f in pending if f.done()]
        for f in finished_now:
            pending.discard(f)
            task = futures[f]
            try:
                outcome = f.result()
            except RunnerError:
                for other in pending:
                    other.cancel()
                raise
            done[task.index] = total[task.index]
            outcomes.append(outcome)
        try:
            while True:
                i, d, n = progress.get(timeout=0.05 if pending else 0.0)
                done[i] = max(done[i], d)
        except queue.Empty:
            pass
        line = _progress_line(done, total, len(outcomes), len(tasks))
        if show_progress and line != shown:
            sys.stderr.write(f"\r{line}")
            sys.stderr.flush()
            shown = line
    if show_progress:
        sys.stderr.write("\n")
    order = {(t.scenario.name, t.controller, t.coupling): t.index for t in tasks}
    return sorted(outcomes, key=lambda o: order[(o.scenario, o.controller, o.coupling)])


def _plot(args: Tuple[Dict[str, Dict[str, np.ndarray]], Path, str, float, Dict[str, Dict[str, float]]]
          ) -> Dict[str, Path]:
    """Worker: every figure of one scenario."""
    from . import plots
    runs, figure_dir, name, limit, normalized = args
    return plots.plot_scenario(runs, figure_dir, name, limit, normalized)


def analyze(pool: ProcessPoolExecutor, out: Path, scenarios: Mapping[str, Scenario],
            outcomes: Sequence[RunOutcome], notes: Sequence[str] = ()) -> Tuple[Path, Path, Path, Dict[str, Any]]:
    """Metrics files, figures (one worker task per scenario) and report.md of the finished
    runs; returns their paths and the per-scenario results (for printing)."""
    from . import metrics, report

    by_scenario: Dict[str, Dict[str, Dict[str, np.ndarray]]] = {}
    params: Dict[str, Dict[str, Dict[str, Any]]] = {}
    coupled: Dict[str, Dict[Tuple[str, str], Dict[str, float]]] = {}
    for o in outcomes:
        cols = {name: o.data[:, i] for i, name in enumerate(o.names)}
        if o.coupling:
            limit = scenarios[o.scenario].torque_limit
            coupled.setdefault(o.scenario, {})[(o.controller, o.coupling)] = \
                metrics.compute_metrics(cols, limit).as_dict()
            continue
        by_scenario.setdefault(o.scenario, {})[o.controller] = cols
        params.setdefault(o.scenario, {})[o.controller] = o.parameters.get("controller", {})
    analyzed = {name: report.analyze_scenario(scenarios[name], runs, None, params[name], command_lag=0)
                for name, runs in by_scenario.items()}
    for name, runs in coupled.items():
        analyzed[name].coupling = runs
    figures = {name: pool.submit(_plot, (runs, out / "figures", name, scenarios[name].torque_limit,
                                         analyzed[name].normalized))
               for name, runs in by_scenario.items()}
    per_scenario = {n: a.metrics for n, a in analyzed.items()}
    normalized = {n: a.normalized for n, a in analyzed.items()}
    csv_path, json_path = metrics.write_metrics_files(
        out, per_scenario, normalized,
        {"runs": [str(o.csv_path) for o in outcomes if not o.coupling],
         "floor": {n: a.floor_ise for n, a in analyzed.items()},
         "coupling": {n: {f"{c}/{k}": m for (c, k), m in a.coupling.items()} for n, a in analyzed.items()}})
    for name, future in figures.items():
        analyzed[name].figures = future.result()
    report_path = report.write_report(out, list(analyzed.values()), report.check_claims(analyzed),
                                      notes=notes)
    return csv_path, json_path, report_path, analyzed


def compare(out: Path, scenario_specs: Sequence[Any], controllers: Sequence[str],
            overrides: Mapping[str, Mapping[str, Mapping[str, Any]]], jobs: int,
            show_progress: bool, fmu_dir: Optional[Path] = None,
            stop_time: Optional[float] = None, couplings: bool = True) -> Dict[str, Any]:
    """The whole study; ``overrides[controller] = {"controller": {...}, "plant": {...}}``.

    With ``couplings`` it also runs every controller under the ``COUPLINGS`` (results under
    ``<out>/coupling/<algorithm>[-uncompensated]/``) for the report's master-coupling table.
    """
    from .report import format_normalized_table

    check_output_dir(out)
    scenarios: Dict[str, Scenario] = {}
    tasks: List[RunTask] = []
    for spec in scenario_specs:
        sc = spec.scenario if stop_time is None else replace(spec.scenario, stop_time=stop_time)
        scenarios[sc.name] = sc
        for controller in controllers:
            ov = overrides[controller]
            cparams = {**spec.controller_overrides(controller), **ov["controller"]}
            pparams = {**spec.plant_overrides(), **ov["plant"]}
            tasks.append(RunTask(len(tasks), sc, controller, cparams, pparams, out, fmu_dir))
            for algorithm, compensated in (COUPLINGS if couplings else ()):
                if not compensated and controller != "proposed":
                    continue
                label = coupling_label(algorithm, compensated)
                tasks.append(RunTask(len(tasks), sc, controller,
                                     cparams if compensated else dict(cparams, delay_steps=0), pparams,
                                     out / COUPLING_DIR / label, fmu_dir, algorithm, label))
    t0 = time.perf_counter()
    jobs = max(1, min(jobs, len(tasks)))
    ctx = _context()
    progress: "mp.Queue[Tuple[int, int, int]]" = ctx.Queue()
    notes = [f"Shortened runs: every scenario stopped at {stop_time:g} s."] if stop_time is not None else []
    with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, initializer=_init_worker,
                             initargs=(progress,)) as pool:
        outcomes = run_study(pool, progress, tasks, show_progress)
        runs_time = time.perf_counter() - t0
        csv_path, json_path, report_path, analyzed = analyze(pool, out, scenarios, outcomes, notes)
    for name, a in analyzed.items():
        print(format_normalized_table(a.normalized, title=f"{name}: normalized indicators (J_i / sum J)"))
        print()
    print(f"{len(outcomes)} runs ({sum(t.scenario.steps for t in tasks)} steps; "
          f"{sum(1 for t in tasks if t.coupling)} of them under Jacobi couplings) in {runs_time:.1f} s "
          f"on {jobs} processes; with metrics, figures and report {time.perf_counter() - t0:.1f} s")
    for path in (csv_path, json_path, report_path):
        print(f"  {path}")
    return {"outcomes": outcomes, "analyzed": analyzed, "report": report_path}
