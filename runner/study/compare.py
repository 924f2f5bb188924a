"""The main job: the paper's study (Sec. 4), both scenarios x all three controllers, through FMUs.

``python -m runner compare [--out DIR]`` runs every (scenario, controller) co-simulation in
parallel worker processes (one per core) and writes each run's CSV/JSON. The same workers
compute the actuator floors (``runner.study.floor_cache``) and draw a scenario's figures as soon
as its runs are in (``Analysis``); the parent computes the metrics and writes ``report.md``. A
single progress line on stderr counts the simulated steps of all runs together. Besides the
study it runs every controller under the Jacobi couplings (``COUPLINGS``) and through the fault
scenario ``FAULT_SCENARIO`` (Gauss-Seidel; only the recovery of its runs enters metrics.json and
the report, ``fault_recoveries``).

Workers are separate processes because pythonfmu FMUs run inside the host's interpreter (one
GIL): processes are the only way to use both cores. The parent loads no FMU before forking.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import queue
import shutil
import signal
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from auvtf.scenario import Scenario

from ..common import interrupt
from ..common.errors import Interrupted, RunnerError, UsageError
from ..common.files import NewDirs, write_group

PAPER_SCENARIOS = ("scenario1", "scenario2")

#: The master couplings the study measures besides Gauss-Seidel, as (algorithm, compensated).
#: Every controller runs compensated (delay_steps set from the topology); the proposed one also
#: uncompensated (delay_steps = 0), for scale.
COUPLINGS = (("jacobi-direct", True), ("jacobi", True), ("jacobi-direct", False), ("jacobi", False))
#: Where the coupling runs go, below the study's directory.
COUPLING_DIR = "coupling"
#: The bundled fault scenario every controller also runs (Gauss-Seidel), for the recovery table,
#: and where its runs go, below the study's directory.
FAULT_SCENARIO = "faults_example"
FAULT_DIR = "faults"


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
    faults: Tuple[Any, ...] = ()        # a fault run's faults (runner.cosim.faults.Fault); () else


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
    faults: Optional[Dict[str, Any]] = None    # a fault run's recovery (runner.cosim.faults.report)


_PROGRESS: Optional["mp.Queue[Tuple[int, int, int]]"] = None


def _init_worker(progress: "mp.Queue[Tuple[int, int, int]]") -> None:
    global _PROGRESS
    _PROGRESS = progress


def _run(task: RunTask) -> RunOutcome:
    """Worker: one co-simulation, written to disk, returned as columns.

    Interrupted (the parent forwards its SIGINT; a Ctrl-C in the terminal reaches the worker
    too): the rows computed so far are written as ``<controller>.partial.csv|json`` here, and the
    ``Interrupted`` that goes back to the parent says where (``kept``), without the rows.
    """
    from ..cosim import faults, master, results

    def report(done: int, total: int) -> None:
        if _PROGRESS is not None:
            _PROGRESS.put((task.index, done, total))

    interrupt.check("interrupted before the run started")
    result = None
    try:
        result = master.simulate(task.scenario, task.controller, task.controller_params,
                                 task.plant_params, task.algorithm, report, task.fmu_dir, task.faults)
        interrupt.check()
        csv_path, json_path = results.write_result(result, task.out_dir, before_commit=interrupt.check)
    except Interrupted as exc:
        if result is not None:                      # stepping had finished: all rows, as partial
            exc = results.interrupted_after_stepping(result)
        results.keep_partial(exc, task.out_dir)
        raise _portable(exc, task) from None
    return RunOutcome(task.scenario.name, task.controller, task.coupling, tuple(result.names), result.data,
                      result.parameters, csv_path, json_path, result.wall_time,
                      faults.report(result) if task.faults else None)


def _portable(exc: Interrupted, task: RunTask) -> Interrupted:
    """The ``Interrupted`` a worker hands back: its message, and ``kept`` = (partial CSV, rows,
    rows planned) if the run kept partial results, else None (not the rows themselves)."""
    from ..cosim import results
    err = Interrupted(str(exc), time=exc.time)
    partial = getattr(exc, "partial", None)
    err.kept = None                                  # type: ignore[attr-defined]
    if partial is not None and partial.partial is not None:
        csv_path = results.result_paths(task.out_dir, task.scenario.name, task.controller, True)[0]
        if csv_path.is_file():
            err.kept = (str(csv_path), partial.partial["rows"], partial.partial["rows_planned"])  # type: ignore
    return err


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
              tasks: Sequence[RunTask], show_progress: bool,
              finished: Optional[Callable[[RunOutcome], None]] = None) -> List[RunOutcome]:
    """Run the tasks on the pool's workers, with one combined progress line; ``finished`` is
    called with each outcome as it arrives (``compare`` submits a scenario's figures from it).

    Interrupted (``runner.common.interrupt``; or a worker reports one): the runs not started are
    cancelled, the running ones are told to stop (SIGINT) and keep their rows, and an
    ``Interrupted`` says which runs finished and where the partial results are.
    """
    done = [0] * len(tasks)
    total = [t.scenario.steps + 1 for t in tasks]
    outcomes: List[RunOutcome] = []
    line = Line(show_progress)
    # Longest runs first, so that no long run is left to finish alone at the end.
    futures = {pool.submit(_run, t): t for t in sorted(tasks, key=lambda t: -t.scenario.steps)}
    pending = set(futures)
    interrupt.event("runs started")
    while pending:
        if interrupt.pending():
            line.clear()
            raise _stop_runs(pool, progress, tasks, outcomes, pending, [])
        finished_now = [f for f in pending if f.done()]
        for f in finished_now:
            pending.discard(f)
            task = futures[f]
            try:
                outcome = f.result()
            except Interrupted as exc:               # the terminal's Ctrl-C reached a worker first
                line.clear()
                raise _stop_runs(pool, progress, tasks, outcomes, pending, [exc]) from None
            except RunnerError:
                for other in pending:
                    other.cancel()
                line.clear()
                raise
            done[task.index] = total[task.index]
            outcomes.append(outcome)
            if finished is not None:
                finished(outcome)
        _drain(progress, done, 0.05 if pending else 0.0)
        line.show(_progress_line(done, total, len(outcomes), len(tasks)))
    line.close()
    order = {(t.scenario.name, t.controller, t.coupling): t.index for t in tasks}
    return sorted(outcomes, key=lambda o: order[(o.scenario, o.controller, o.coupling)])


class Line:
    """The study's progress line on stderr (only if ``show``), redrawn in place."""

    def __init__(self, show: bool) -> None:
        self.show_it = show
        self.shown = ""

    def show(self, text: str) -> None:
        if self.show_it and text != self.shown:
            sys.stderr.write(f"\r{text}")
            sys.stderr.flush()
            self.shown = text

    def close(self) -> None:
        """End the line."""
        if self.show_it:
            sys.stderr.write("\n")
            sys.stderr.flush()
            self.show_it = False

    def clear(self) -> None:
        """Erase the line (an interrupted study ends with its one-line message alone)."""
        if self.show_it and self.shown:
            sys.stderr.write("\r" + " " * len(self.shown) + "\r")
            sys.stderr.flush()
        self.show_it = False


def _drain(progress: "mp.Queue[Tuple[int, int, int]]", done: List[int], timeout: float) -> None:
    """Take the workers' progress reports off the queue (waiting up to ``timeout`` for the first)."""
    try:
        while True:
            i, d, _ = progress.get(timeout=timeout)
            done[i] = max(done[i], d)
            timeout = 0.0
    except queue.Empty:
        pass


def _stop_runs(pool: ProcessPoolExecutor, progress: "mp.Queue[Tuple[int, int, int]]",
               tasks: Sequence[RunTask], outcomes: List[RunOutcome], pending: set,
               stopped: List[Interrupted]) -> Interrupted:
    """After an interrupt: cancel what has not started, forward SIGINT to the workers, wait for
    the running runs to keep their rows; the ``Interrupted`` that sums it up."""
    for f in pending:
        f.cancel()
    for pid in list(getattr(pool, "_processes", None) or {}):
        try:
            os.kill(pid, signal.SIGINT)
        except (ProcessLookupError, PermissionError):
            pass
    failed = 0
    running = [f for f in pending if not f.cancelled()]
    while running:
        _drain(progress, [0] * len(tasks), 0.05)
        for f in [f for f in running if f.done()]:
            running.remove(f)
            try:
                outcomes.append(f.result())
            except Interrupted as exc:
                stopped.append(exc)
            except Exception:                        # noqa: BLE001 - counted, the study is over
                failed += 1
    kept = [k for k in (getattr(e, "kept", None) for e in stopped) if k is not None]
    parts = [f"interrupted after {len(outcomes)} of {len(tasks)} runs"]
    if kept:
        parts.append("partial results " + ", ".join(f"({rows} of {planned} rows) in {path}"
                                                    for path, rows, planned in sorted(kept)))
    if failed:
        parts.append(f"{failed} run{'s' if failed > 1 else ''} failed meanwhile")
    parts.append("no metrics, figures or report written")
    return Interrupted("; ".join(parts))


def _plot(args: Tuple[Sequence[str], Dict[str, Dict[str, np.ndarray]], Path, str, float,
                     Optional[Dict[str, Dict[str, float]]]]) -> Dict[str, Path]:
    """Worker: some figures of one scenario."""
    from . import plots
    stems, runs, figure_dir, name, limit, normalized = args
    return plots.plot_figures(stems, runs, figure_dir, name, limit, normalized)


def _floors(scenarios: Sequence[Scenario]) -> Dict[str, Any]:
    """Worker: the actuator floors of ``scenarios`` (attitude plant), by name; one task for all
    of them, so that one worker imports scipy."""
    from .report import scenario_floor
    return {sc.name: scenario_floor(sc) for sc in scenarios}


def _not_analyzed(out: Path) -> str:
    """The message of an interrupt once every run has finished, before the study's files are in place."""
    return (f"interrupted after all runs had finished (their files are in {out}); "
            "no metrics, figures or report written")


class Analysis:
    """The study's metrics, figures and report, started while the runs still go on.

    On creation it submits the actuator floors (``runner.study.floor_cache``; they depend on the
    scenarios only) to the pool, ahead of the runs: one worker computes them (or reads them from
    the cache) while the other starts the runs. ``run_finished`` submits a scenario's figures
    (two groups of ``figure_names.FIGURE_GROUPS``, one per worker) as soon as its last study run
    is in; ``finish`` computes the metrics, then has the indicator figures drawn, and writes the
    metrics files and the report. The workers draw into ``staging``.
    """

    def __init__(self, pool: ProcessPoolExecutor, scenarios: Mapping[str, Scenario],
                 tasks: Sequence[RunTask], staging: Path) -> None:
        from .report import scenario_floor
        self.pool, self.scenarios, self.staging = pool, scenarios, staging
        study = [t for t in tasks if not t.coupling and not t.faults]
        self.order = {name: [t.controller for t in study if t.scenario.name == name] for name in scenarios}
        self.expected = {name: len(controllers) for name, controllers in self.order.items()}
        self.models = {t.scenario.name: str(t.plant_params.get("model", "attitude")) for t in study}
        self.arrived: Dict[str, Dict[str, Dict[str, np.ndarray]]] = {name: {} for name in scenarios}
        self.figure_tasks: List[Tuple[str, Any]] = []
        self.stems: Dict[str, List[str]] = {}
        # Scenarios on another plant have no floor (the reason costs nothing: no task, no scipy).
        self.floors: Dict[str, Any] = {n: scenario_floor(sc, self.models[n]) for n, sc in scenarios.items()
                                       if self.models.get(n, "attitude") != "attitude"}
        todo = [sc for n, sc in scenarios.items() if n not in self.floors and self.expected[n]]
        self.floor_task = pool.submit(_floors, todo) if todo else None

    def run_finished(self, outcome: RunOutcome) -> None:
        """Keep a study run's columns; the scenario's last one submits its figures."""
        from . import figure_names
        if outcome.coupling or outcome.faults is not None:
            return
        runs = self.arrived[outcome.scenario]
        runs[outcome.controller] = {name: outcome.data[:, i] for i, name in enumerate(outcome.names)}
        name = outcome.scenario
        if len(runs) < self.expected[name]:
            return
        runs = {c: runs[c] for c in self.order[name]}           # the report's order, not arrival's
        self.stems[name] = figure_names.scenario_stems(runs)
        for group in figure_names.FIGURE_GROUPS:
            todo = [s for s in group if s in self.stems[name]]
            if todo:
                self.figure_tasks.append((name, self.pool.submit(
                    _plot, (todo, runs, self.staging, name, self.scenarios[name].torque_limit, None))))

    def finish(self, out: Path, outcomes: Sequence[RunOutcome], notes: Sequence[str] = ()
               ) -> Tuple[Path, Path, Path, Dict[str, Any]]:
        """Metrics files, the indicator figures and report.md of the finished runs; their paths
        and the per-scenario results (for printing).

        All of them are renamed into place together at the end (``runner.common.files.write_group``,
        after ``runner.common.interrupt.commit``), the figures from ``staging`` to ``out/figures``.
        An interrupt before that leaves none of them.
        """
        from . import figure_names, metrics, report

        by_scenario, params, coupled = _columns_by_scenario(self.scenarios, outcomes)
        if self.floor_task is not None:
            self.floors.update(self.floor_task.result())
        analyzed = {}
        for name, runs in by_scenario.items():
            interrupt.check(_not_analyzed(out))
            analyzed[name] = report.analyze_scenario(self.scenarios[name], runs, None, params[name], command_lag=0,
                                                     plant_model=self.models.get(name, "attitude"),
                                                     floor=self.floors.get(name))
        for name, runs in coupled.items():
            analyzed[name].coupling = runs
        tasks = list(self.figure_tasks)
        for name in by_scenario:
            rest = [s for s in self.stems[name] if not any(s in g for g in figure_names.FIGURE_GROUPS)]
            if rest:
                tasks.append((name, self.pool.submit(_plot, (rest, {}, self.staging, name,
                                                             self.scenarios[name].torque_limit,
                                                             analyzed[name].normalized))))
        per_scenario = {n: a.metrics for n, a in analyzed.items()}
        normalized = {n: a.normalized for n, a in analyzed.items()}
        recoveries = fault_recoveries(outcomes)
        with write_group(before_commit=lambda: interrupt.commit(_not_analyzed(out))) as group:
            csv_path, json_path = metrics.write_metrics_files(
                out, per_scenario, normalized,
                {"runs": [str(o.csv_path) for o in outcomes if not o.coupling and o.faults is None],
                 "floor": {n: a.floor_ise for n, a in analyzed.items()},
                 "coupling": {n: {f"{c}/{k}": m for (c, k), m in a.coupling.items()} for n, a in analyzed.items()},
                 **recoveries})
            staged: Dict[str, Dict[str, Path]] = {name: {} for name in by_scenario}
            for name, future in tasks:
                staged[name].update(future.result())
            for name, paths in staged.items():
                analyzed[name].figures = {stem: out / "figures" / paths[stem].name for stem in self.stems[name]}
                for stem in self.stems[name]:
                    group.move(paths[stem], analyzed[name].figures[stem])
            report_path = report.write_report(out, list(analyzed.values()), report.check_claims(analyzed),
                                              notes=notes, faults=recoveries)
        return csv_path, json_path, report_path, analyzed


def fault_recoveries(outcomes: Sequence[RunOutcome]) -> Dict[str, Any]:
    """The fault runs' recovery, for metrics.json: ``faults`` = {controller: [one entry per fault:
    kind, start, duration, end (None: to the end of the run), the fault's own keys, and its
    recovery (``runner.cosim.faults.recovery``)]} and ``fault_runs`` (scenario, definition,
    bound and the run files); {} without fault runs."""
    runs = [o for o in outcomes if o.faults is not None]
    if not runs:
        return {}
    per_controller: Dict[str, List[Dict[str, Any]]] = {}
    for o in runs:
        entries = []
        for f in o.faults["faults"]:
            entry = {k: v for k, v in f.items() if k != "recovery"}
            entry["end"] = None if f["duration"] is None else f["start"] + f["duration"]
            entry.update(f["recovery"])
            entries.append(entry)
        per_controller[o.controller] = entries
    return {"faults": per_controller,
            "fault_runs": {"scenario": runs[0].scenario, "algorithm": "gauss-seidel",
                           "definition": runs[0].faults["definition"], "window_s": runs[0].faults["window_s"],
                           "bound_rad": {o.controller: o.faults["bound_rad"] for o in runs},
                           "runs": {o.controller: str(o.json_path) for o in runs}}}


def _columns_by_scenario(scenarios: Mapping[str, Scenario], outcomes: Sequence[RunOutcome]) -> Tuple[
        Dict[str, Dict[str, Dict[str, np.ndarray]]], Dict[str, Dict[str, Dict[str, Any]]],
        Dict[str, Dict[Tuple[str, str], Dict[str, float]]]]:
    """The study's runs by scenario and controller (columns, controller parameters) and the
    coupling runs' metrics by scenario and (controller, coupling)."""
    from . import metrics
    by_scenario: Dict[str, Dict[str, Dict[str, np.ndarray]]] = {}
    params: Dict[str, Dict[str, Dict[str, Any]]] = {}
    coupled: Dict[str, Dict[Tuple[str, str], Dict[str, float]]] = {}
    for o in outcomes:
        if o.faults is not None:                     # fault runs: their recovery only (fault_recoveries)
            continue
        cols = {name: o.data[:, i] for i, name in enumerate(o.names)}
        if o.coupling:
            limit = scenarios[o.scenario].torque_limit
            coupled.setdefault(o.scenario, {})[(o.controller, o.coupling)] = \
                metrics.compute_metrics(cols, limit).as_dict()
            continue
        by_scenario.setdefault(o.scenario, {})[o.controller] = cols
        params.setdefault(o.scenario, {})[o.controller] = o.parameters.get("controller", {})
    return by_scenario, params, coupled


def study_tasks(out: Path, scenario_specs: Sequence[Any], controllers: Sequence[str],
                overrides: Mapping[str, Mapping[str, Mapping[str, Any]]], fmu_dir: Optional[Path],
                stop_time: Optional[float], couplings: bool,
                fault_spec: Optional[Any] = None) -> Tuple[Dict[str, Scenario], List[RunTask]]:
    """The study's scenarios (shortened to ``stop_time``) and its runs, in report order; then
    the runs of ``fault_spec`` (a fault scenario, ``fault_tasks``), which are not in the scenarios."""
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
    if fault_spec is not None:
        tasks += fault_tasks(out / FAULT_DIR, fault_spec, controllers, overrides, fmu_dir, stop_time, len(tasks))
    return scenarios, tasks


def fault_tasks(out: Path, spec: Any, controllers: Sequence[str],
                overrides: Mapping[str, Mapping[str, Mapping[str, Any]]], fmu_dir: Optional[Path],
                stop_time: Optional[float], first_index: int = 0) -> List[RunTask]:
    """One Gauss-Seidel run of the fault scenario ``spec`` per controller, into ``out``.

    Shortened to ``stop_time``, a run keeps only the faults that start before it (none: no runs).
    """
    sc = spec.scenario if stop_time is None else replace(spec.scenario, stop_time=stop_time)
    faults = tuple(f for f in spec.faults if f.start < sc.stop_time)
    if not faults:
        return []
    tasks = []
    for controller in controllers:
        ov = overrides[controller]
        cparams = {**spec.controller_overrides(controller), **ov["controller"]}
        pparams = {**spec.plant_overrides(), **ov["plant"]}
        tasks.append(RunTask(first_index + len(tasks), sc, controller, cparams, pparams, out, fmu_dir,
                             faults=faults))
    return tasks


def compare(out: Path, scenario_specs: Sequence[Any], controllers: Sequence[str],
            overrides: Mapping[str, Mapping[str, Mapping[str, Any]]], jobs: int,
            show_progress: bool, fmu_dir: Optional[Path] = None,
            stop_time: Optional[float] = None, couplings: bool = True,
            fault_spec: Optional[Any] = None) -> Dict[str, Any]:
    """The whole study; ``overrides[controller] = {"controller": {...}, "plant": {...}}``.

    With ``couplings`` it also runs every controller under the ``COUPLINGS`` (results under
    ``<out>/coupling/<algorithm>[-uncompensated]/``) for the report's master-coupling table;
    with a ``fault_spec`` (the ``FAULT_SCENARIO``'s spec) every controller runs it too (under
    ``<out>/faults/``), for the recovery table (``faults`` in metrics.json, ``fault_recoveries``).
    Interrupted (``runner.common.interrupt``): the runs that finished keep their files, the
    running ones their rows as ``.partial`` files, the metrics, figures and report are not
    written, and no directory the study created is left empty (``Interrupted`` says what is kept).
    """
    from .report import format_normalized_table

    check_output_dir(out)
    scenarios, tasks = study_tasks(out, scenario_specs, controllers, overrides, fmu_dir, stop_time, couplings,
                                   fault_spec)
    t0 = time.perf_counter()
    jobs = max(1, min(jobs, len(tasks)))
    ctx = _context()
    progress: "mp.Queue[Tuple[int, int, int]]" = ctx.Queue()
    notes = [f"Shortened runs: every scenario stopped at {stop_time:g} s."] if stop_time is not None else []
    dirs = NewDirs(out)
    staging = out / f".figures.{os.getpid()}.tmp"
    try:
        with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, initializer=_init_worker,
                                 initargs=(progress,)) as pool:
            try:
                analysis = Analysis(pool, scenarios, tasks, staging)
                outcomes = run_study(pool, progress, tasks, show_progress, analysis.run_finished)
                runs_time = time.perf_counter() - t0
                interrupt.event("analyzing")
                interrupt.check(_not_analyzed(out))
                csv_path, json_path, report_path, analyzed = analysis.finish(out, outcomes, notes)
            except KeyboardInterrupt:                # a second Ctrl-C: do not wait for the workers
                _kill_workers(pool)
                raise
            except BaseException:                    # no figure or floor still queued is wanted now
                pool.shutdown(wait=True, cancel_futures=True)
                raise
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)   # the workers are done: nothing writes there now
        dirs.prune()
        raise
    shutil.rmtree(staging, ignore_errors=True)
    for name, a in analyzed.items():
        print(format_normalized_table(a.normalized, title=f"{name}: normalized indicators (J_i / sum J)"))
        print()
    print(f"{len(outcomes)} runs ({sum(t.scenario.steps for t in tasks)} steps; "
          f"{sum(1 for t in tasks if t.coupling)} of them under Jacobi couplings, "
          f"{sum(1 for t in tasks if t.faults)} with faults) in {runs_time:.1f} s "
          f"on {jobs} processes; with metrics, figures and report {time.perf_counter() - t0:.1f} s")
    for path in (csv_path, json_path, report_path):
        print(f"  {path}")
    return {"outcomes": outcomes, "analyzed": analyzed, "report": report_path}


def _kill_workers(pool: ProcessPoolExecutor) -> None:
    """SIGKILL every worker of ``pool`` (after a second Ctrl-C: a run may hang)."""
    for pid in list(getattr(pool, "_processes", None) or {}):
        try:
            os.kill(pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
