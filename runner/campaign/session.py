"""One campaign session: check, plan, compute the missing runs, store, tabulate, report.

The ``python -m runner campaign`` command (``runner.campaign.command`` parses its options) loads
and checks the campaign (``runner.campaign.spec``), builds the FMUs unless ``--no-build``, plans
every run (``runner.campaign.plan``), skips those already stored in ``<out>/runs/``, runs the
rest on the engine (``runner.campaign.engine``: a loopback LocalCluster, or ``--scheduler``),
storing each outcome as it arrives, then writes the table, ``report.md``, the figures, the worst
runs' replay files and ``campaign.json`` (``runner.campaign.store``, ``runner.campaign.report``),
all renamed into place together. Default ``--out``: ``results/campaigns/<name>``.

Exit status: 0 when the campaign completed (whatever its pass rate), 2 for a bad campaign file or
option (one line ``error: ...``), 130 on Ctrl-C (one line; the finished runs stay stored and the
same command computes only the missing ones).
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import sys
import time
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

from auvtf.registry import controller_spec

from ..common import interrupt
from ..common.errors import Interrupted, UsageError
from ..common.files import NewDirs, write_files, write_group
from ..common.progress import ProgressBar
from ..cosim.fmus import build_fmus, build_log, default_fmu_dir, sha256_of
from ..cosim.master import PLANT_MODEL
from . import plan as PL
from . import report as R
from . import spec as S
from . import store as ST
from .engine import Engine, RunTask, check_address, security

BEFORE = "interrupted before the campaign started; nothing written"


def _options(args: argparse.Namespace) -> Tuple[Optional[int], Any]:
    """(local workers or None, TLS security or None), checked."""
    tls = security(args.tls_ca_file, args.tls_cert, args.tls_key)
    if args.scheduler is None:
        if tls is not None:
            raise UsageError("--tls-ca-file/--tls-cert/--tls-key need --scheduler tls://HOST:PORT")
        workers = args.workers if args.workers is not None else (os.cpu_count() or 1)
        if workers < 1:
            raise UsageError(f"--workers {workers}: must be >= 1")
        return workers, None
    if args.workers is not None:
        raise UsageError("--workers is for the local cluster; with --scheduler the cluster has its workers")
    check_address(args.scheduler)
    if tls is not None and not args.scheduler.startswith("tls://"):
        raise UsageError(f"--scheduler {args.scheduler}: TLS certificates need a tls:// address")
    if not (math.isfinite(args.connect_timeout) and args.connect_timeout > 0):
        raise UsageError(f"--connect-timeout {args.connect_timeout}: must be > 0")
    return None, tls


def _check_out(out: Path) -> None:
    probe = out
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir() or not os.access(probe, os.W_OK | os.X_OK):
        raise UsageError(f"--out {out}: {probe} is not a writable directory")


def _models(campaign: S.Campaign) -> List[str]:
    return [PLANT_MODEL] + [controller_spec(c).fmu_name for c in campaign.controllers]


def _digests(fmu_dir: Path, models: Sequence[str]) -> Dict[str, str]:
    out = {}
    for model in models:
        path = fmu_dir / f"{model}.fmu"
        if not path.is_file():
            raise UsageError(f"FMU not found: {path} (build it with `python -m runner build`)")
        out[model] = sha256_of(path)
    return out


def task_of(run: PL.PlannedRun, algorithm: str) -> RunTask:
    """The engine's task for a planned run."""
    spec = run.spec
    assert spec is not None
    return RunTask(run.key, spec.scenario, run.controller, spec.controller_overrides(run.controller),
                   spec.plant_overrides(), algorithm, tuple(spec.faults))


class _Progress:
    """Stores each outcome as it arrives and shows runs done, failures and an ETA."""

    def __init__(self, campaign: S.Campaign, out: Path, runs: Mapping[str, PL.PlannedRun], total: int,
                 show: bool) -> None:
        self.campaign, self.out, self.runs, self.total = campaign, out, runs, total
        self.bar = ProgressBar(campaign.name, unit="runs") if show else None
        self.done = self.failed = 0
        self.t0 = time.perf_counter()
        self.records: Dict[str, Dict[str, Any]] = {}

    def __call__(self, task: Any, outcome: Mapping[str, Any]) -> None:
        run = self.runs[outcome.get("key") or task.key]
        record = ST.record_of(run, outcome)
        if run.key in self.records:
            return                                    # each key counts once
        with interrupt.shielded():
            ST.store(self.out, record)
        self.records[run.key] = record
        self.done += 1
        self.failed += ST.judge(self.campaign, record)[0] != "passed"
        interrupt.event(f"campaign stored {self.done}")
        self.show()

    def show(self) -> None:
        if self.bar is None:
            return
        elapsed = time.perf_counter() - self.t0
        eta = elapsed / self.done * (self.total - self.done) if self.done else math.nan
        clock = f"{int(eta) // 60}:{int(eta) % 60:02d}" if math.isfinite(eta) else "-"
        self.bar(self.done, self.total, f"{self.failed} failed, ETA {clock}")

    def close(self, clear: bool) -> None:
        if self.bar is not None:
            self.bar.clear() if clear else self.bar.close()


def _engine(args: argparse.Namespace, workers: Optional[int], tls: Any) -> Engine:
    if workers is not None:
        return Engine.local(workers)
    return Engine.connect(args.scheduler, tls, args.connect_timeout)


def _compute(args: argparse.Namespace, campaign: S.Campaign, out: Path, todo: Sequence[PL.PlannedRun],
             runs: Mapping[str, PL.PlannedRun], fmu_dir: Path, options: Tuple[Optional[int], Any],
             show: bool) -> Tuple[Dict[str, Dict[str, Any]], str]:
    """Run ``todo`` on the engine, storing each outcome; (records, engine description)."""
    progress = _Progress(campaign, out, runs, len(todo), show)
    for run in todo:
        if run.spec is None:                       # parameters that make no valid scenario
            progress(None, {"key": run.key, "status": "error", "message": run.error})
    tasks = [task_of(r, campaign.algorithm) for r in todo if r.spec is not None]
    description = "no engine (nothing to compute)"
    try:
        if tasks:
            with _engine(args, *options) as engine:
                description = engine.description
                interrupt.check()
                engine.ship(fmu_dir, _models(campaign))
                progress.show()
                engine.run(tasks, progress)
    except (Interrupted, KeyboardInterrupt):
        progress.close(clear=True)
        stored = len(ST.load_stored(out, runs))
        raise Interrupted(f"interrupted after {progress.done} of {len(todo)} runs ({stored} of {len(runs)} stored in "
                          f"{out / ST.RUNS_DIR}; the same command computes the remaining {len(runs) - stored}); "
                          "no table or report written") from None
    progress.close(clear=False)
    return progress.records, description


def analyze(campaign: S.Campaign, planned: Sequence[PL.PlannedRun], records: Mapping[str, Mapping[str, Any]],
            out: Path, out_text: str, facts: Sequence[str], manifest: str) -> Tuple[Dict[str, Any], Path, Path, Path]:
    """Table, figures, report.md, replay files and campaign.json, renamed into place together."""
    cols = ST.columns(campaign, planned, records)
    table = R.rates(cols, campaign.controllers)
    runs = {r.key: r for r in planned}
    staging = out / f".figures.{os.getpid()}.tmp"
    message = f"interrupted after all runs had finished (stored in {out / ST.RUNS_DIR}); no table or report written"
    try:
        figures = {"ise": R.plot_histogram(cols, campaign.controllers, "ise", "ISE (rad^2 s)", staging / "hist_ise.png"),
                   "ss_error": R.plot_histogram(cols, campaign.controllers, "ss_error_max",
                                                "steady-state error max (rad)", staging / "hist_ss_error.png")}
        scatter = R.plot_scatter(cols, campaign.controllers, campaign.parameters, staging / "scatter.png")
        if scatter is not None:
            figures["scatter"] = scatter
        worst_lines, replay = R.worst_section(cols, campaign, runs, out_text)
        text = R.report_text(campaign, cols, table, figures, worst_lines, facts)
        interrupt.check(message)
        with write_group(before_commit=lambda: interrupt.commit(message)) as group:
            parquet, csv = ST.write_table(out, cols)
            for path in figures.values():
                group.move(path, out / "figures" / path.name)
            report_path = out / "report.md"
            write_files({report_path: lambda f: f.write(text), out / "campaign.json": lambda f: f.write(manifest),
                         **{p: (lambda t: lambda f: f.write(t))(t) for p, t in replay.items()}})
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return table, parquet, csv, report_path


def run_campaign(args: argparse.Namespace) -> int:
    """The campaign command (module docstring)."""
    interrupt.check(BEFORE)
    campaign = S.load(args.campaign)
    PL.check_base(campaign)
    options = _options(args)
    out_text = args.out if args.out is not None else f"results/campaigns/{campaign.name}"
    out = Path(out_text)
    _check_out(out)
    fmu_dir = Path(args.fmu_dir) if args.fmu_dir is not None else default_fmu_dir()
    if not args.no_build:
        build_fmus(fmu_dir, log=build_log)
    interrupt.check(BEFORE)
    digests = _digests(fmu_dir, _models(campaign))
    planned = PL.plan(campaign, {c: {PLANT_MODEL: digests[PLANT_MODEL],
                                     controller_spec(c).fmu_name: digests[controller_spec(c).fmu_name]}
                                 for c in campaign.controllers})
    runs = {r.key: r for r in planned}
    stored = ST.load_stored(out, runs)
    todo = [r for r in planned if r.key not in stored]
    show = args.progress if args.progress is not None else sys.stderr.isatty()
    dirs = NewDirs(out)
    t0 = time.perf_counter()
    try:
        records, engine = _compute(args, campaign, out, todo, runs, fmu_dir, options, show)
    except BaseException:
        dirs.prune()
        raise
    wall = time.perf_counter() - t0
    records = {**stored, **records}
    facts = [f"{len(planned)} runs: {len(stored)} stored before, {len(todo)} computed in {wall:.1f} s on {engine}",
             "FMUs: " + ", ".join(f"{m} `{d[:12]}`" for m, d in digests.items())]
    manifest = ST.manifest(campaign, digests, len(planned), engine, len(stored), len(todo), wall)
    table, parquet, csv, report_path = analyze(campaign, planned, records, out, out_text, facts, manifest)
    print(f"{campaign.name}: {facts[0]}")
    for c, r in table.items():
        print(f"  {c:12s} {r['passed']}/{r['runs']} passed ({100 * r['rate']:.1f} %), {r['failed']} failed, "
              f"{r['errors']} errors")
    for path in (parquet, csv, report_path):
        print(f"  {path}")
    return 0
