"""Command line: ``python -m runner build|run|info`` (also the ``auvtf`` console script).

    build [--force] [--fmu-dir DIR]
    run SCENARIO|ARCHIVE.ssp [--controller NAME] [--out DIR] [--force] [--stop-time T] [--set NAME=VALUE ...]
                 [--algorithm gauss-seidel|jacobi|jacobi-direct] [--progress|--no-progress]
                 [--fmu-dir DIR] [--no-build]
    export-osp SCENARIO --out DIR [--controller NAME] [--set NAME=VALUE ...]
    export-ssp SCENARIO [--out FILE] [--force] [--controller NAME] [--set NAME=VALUE ...]
    info [--fmu-dir DIR] [--scenario-template]
    validate RESULT.csv --reference REF.csv [--rtol R] [--atol A]
    readme [--results DIR] [--bench FILE] [--instructions FILE] [--mutation FILE] [--fuzz FILE]
           [--monte-carlo FILE] [--campaign-bench FILE] [--six-dof FILE] [--six-dof-speed FILE]
           [--readme FILE] [--block NAME ...] [--check]
    fuzz [--cases N] [--seed S] [--fmu NAME ...] [--jobs J] [--batch B] [--json FILE]
    campaign FILE [--scheduler ADDRESS] [--workers N] [--out DIR]   (runner.campaign)

Exit status: 0 success, 2 user error (``UsageError``: one line ``error: ...`` on stderr, no
traceback), 1 simulation or build failure (``run`` keeps the rows computed before an FMU error
as ``<controller>.partial.csv``), 130 when a command is interrupted by Ctrl-C at any moment
(one line ``interrupted ...`` on stderr, never a traceback; ``run`` keeps the rows computed so
far as ``<controller>.partial.csv``; ``runner.common.interrupt``). Each sub-command is one entry
of ``COMMANDS`` (a parser-setup function and a handler), so new commands plug in without
touching ``main``.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Dict, List, Mapping, NoReturn, Optional, Sequence, Tuple

from .common import interrupt
from .common.errors import BuildFailed, Interrupted, RunnerError, SimulationError, UsageError
from .common.process import exit_process
from .common.tables import text_table
from .cosim.fmus import build_fmus, build_log


class _Parser(argparse.ArgumentParser):
    """argparse with errors raised as UsageError (one line, exit 2) instead of usage + exit."""

    def error(self, message: str) -> Any:  # type: ignore[override]
        raise UsageError(f"{self.prog}: {message}")


@dataclass(frozen=True)
class Command:
    """A sub-command: its help line, how to declare its arguments, what it does."""

    help: str
    setup: Callable[[argparse.ArgumentParser], None]
    handler: Callable[[argparse.Namespace], int]


# --------------------------------------------------------------------------- FMUs

def _fmu_dir(args: argparse.Namespace) -> Path:
    from .cosim.fmus import default_fmu_dir
    return Path(args.fmu_dir) if args.fmu_dir is not None else default_fmu_dir()


def _add_fmu_dir(p: argparse.ArgumentParser) -> None:
    p.add_argument("--fmu-dir", metavar="DIR", default=None,
                   help="directory of the FMUs (default: build/fmu in the repository)")


def _add_fmu_options(p: argparse.ArgumentParser) -> None:
    """--fmu-dir and --no-build, for the commands that run FMUs (built first unless --no-build)."""
    _add_fmu_dir(p)
    p.add_argument("--no-build", action="store_true",
                   help="use the FMUs as they are (do not rebuild stale or missing ones)")


def _add_scenario(p: argparse.ArgumentParser, ssp: bool = False) -> None:
    p.add_argument("scenario", metavar="SCENARIO",
                   help="bundled scenario name (see `info`) or path of a scenario .toml file"
                        + (" or of an SSP archive (.ssp, from export-ssp: run in the project's SSP host)"
                           if ssp else ""))


def _add_progress(p: argparse.ArgumentParser, what: str) -> None:
    """--progress / --no-progress (default: shown when stderr is a terminal)."""
    g = p.add_mutually_exclusive_group()
    g.add_argument("--progress", action="store_true", default=None,
                   help=f"show the progress {what} even if stderr is not a terminal")
    g.add_argument("--no-progress", action="store_false", dest="progress", help=f"never show the progress {what}")


# --------------------------------------------------------------------------- build

def _setup_build(p: argparse.ArgumentParser) -> None:
    p.add_argument("--force", action="store_true", help="rebuild even if up to date")
    _add_fmu_dir(p)


def _cmd_build(args: argparse.Namespace) -> int:
    def log(line: str) -> None:
        print(line)
        interrupt.check("interrupted; the FMUs built before are in place")

    build_fmus(_fmu_dir(args), force=args.force, log=log)
    return 0


# --------------------------------------------------------------------------- run

def _setup_run(p: argparse.ArgumentParser) -> None:
    from auvtf.closed_loop import ALGORITHMS
    from auvtf.registry import CONTROLLERS
    _add_scenario(p, ssp=True)
    p.add_argument("--controller", default=None, choices=list(CONTROLLERS),
                   help="controller FMU to run (default: proposed; an SSP archive names its own)")
    p.add_argument("--out", default=RUN_OUT, metavar="DIR",
                   help="results directory; files go to DIR/<scenario>/<controller>.csv|json "
                        f"(default: {RUN_OUT}, beside the study `compare` writes into results/)")
    p.add_argument("--force", action="store_true",
                   help="replace a file of a study (a directory with compare's metrics.json) too")
    p.add_argument("--stop-time", type=float, default=None, metavar="T",
                   help="shorten the scenario to T seconds (quick checks)")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", dest="sets",
                   help="parameter override: controller.NAME=V, plant.NAME=V or a bare NAME "
                        "(repeatable; wins over the scenario file)")
    p.add_argument("--algorithm", default=None, choices=list(ALGORITHMS),
                   help="master algorithm: gauss-seidel (default), jacobi (the exported system: "
                        "saturation FMU between, command 2 steps late; libcosim runs this one) or "
                        "jacobi-direct (saturation on the connection, 1 step late); sets the "
                        "controller's delay_steps unless --set gives it")
    p.add_argument("--engine", default="fmpy", choices=["fmpy", "libcosim"],
                   help="fmpy: the runner's master; libcosim: export the system (export-osp) and "
                        "run it in libcosim through libcosimpy (default: fmpy)")
    p.add_argument("--export-dir", default=None, metavar="DIR",
                   help="with --engine libcosim: keep the exported system in DIR")
    _add_progress(p, "bar")
    _add_fmu_options(p)


#: Where ``run`` writes by default: beside the study of ``compare`` (``results/``), never into it.
RUN_OUT = str(Path("results") / "runs")


def _check_study_files(args: argparse.Namespace, scenario: str, controller: str) -> None:
    """Refuse (UsageError) to replace a study's result file without --force: the study's metrics,
    figures and report were computed from it (``runner.study.study_files``)."""
    from .cosim.results import result_paths
    from .study.study_files import study_of
    if args.force:
        return
    for path in result_paths(args.out, scenario, controller):
        owner = study_of(path) if path.exists() else None
        if owner is not None:
            raise UsageError(f"{path} is a result of the study in {owner} (its metrics.json, figures and "
                             f"report.md were computed from it): write elsewhere (--out; the default is "
                             f"{RUN_OUT}) or replace it with --force")


def _shortened(args: argparse.Namespace, spec: Any) -> Any:
    """The scenario spec shortened to ``--stop-time`` (the faults that start before it kept)."""
    import dataclasses
    if args.stop_time is None:
        return spec
    if not (math.isfinite(args.stop_time) and args.stop_time > 0):
        raise UsageError(f"--stop-time {args.stop_time}: must be > 0")
    try:
        sc = dataclasses.replace(spec.scenario, stop_time=args.stop_time)
    except ValueError as exc:
        raise UsageError(f"--stop-time {args.stop_time}: {exc}") from None
    return dataclasses.replace(spec, scenario=sc, faults=tuple(f for f in spec.faults if f.start < sc.stop_time))


def _check_writable(directory: Path) -> None:
    """Fail before a run (not after it) if ``directory`` cannot be created or written."""
    probe = directory
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir() or not os.access(probe, os.W_OK | os.X_OK):
        raise UsageError(f"cannot write the results under {directory}: {probe} is not a writable directory")


def _set_overrides(controller: str, sets: Sequence[str],
                   base: Optional[Mapping[str, Mapping[str, Any]]] = None) -> Dict[str, Dict[str, Any]]:
    """``base`` overrides (plant/controller) with --set on top, validated (before any build)."""
    from .cosim.params import params_type, parse_assignment, validate
    overrides: Dict[str, Dict[str, Any]] = {"plant": dict(base["plant"]) if base else {},
                                            "controller": dict(base["controller"]) if base else {}}
    for text in sets:
        target, name, value = parse_assignment(text, controller)
        overrides[target][name] = value
    for target, values in overrides.items():
        validate(params_type(target, controller), values, f"{target}: ")
    return overrides


def _overrides(spec: Any, controller: str, sets: Sequence[str]) -> Dict[str, Dict[str, Any]]:
    """The scenario file's parameter overrides with --set on top, validated (before any build)."""
    return _set_overrides(controller, sets, {"plant": spec.plant_overrides(),
                                             "controller": spec.controller_overrides(controller)})


#: Where an interrupt before the first step of ``run`` leaves things.
BEFORE_RUN = "interrupted before the simulation started; nothing written"


def _build(args: argparse.Namespace, fmu_dir: Path, message: str) -> None:
    """Bring the FMUs up to date unless --no-build; an interrupt stops it between two FMUs."""
    if args.no_build:
        return

    def log(line: str) -> None:
        build_log(line)
        interrupt.check(message)

    try:
        build_fmus(fmu_dir, log=log)
    except BuildFailed:
        interrupt.check(message)          # the terminal's Ctrl-C stopped pythonfmu's builder too
        raise
    interrupt.event("built")


def _run_engine(args: argparse.Namespace) -> str:
    """The algorithm of ``run`` (UsageError for options the engine cannot honour)."""
    if args.engine == "libcosim":
        from .cosim import libcosim_engine
        libcosim_engine.require_libcosimpy()
        if args.algorithm not in (None, "jacobi"):
            raise UsageError("--engine libcosim runs libcosim's fixed-step (Jacobi) algorithm on the "
                             "exported system: use --algorithm jacobi or leave it out")
        return "jacobi"
    if args.export_dir is not None:
        raise UsageError("--export-dir needs --engine libcosim")
    return args.algorithm or "gauss-seidel"


def _libcosim_progress(bar: Any, scenario: Any) -> Callable[[int, int], None]:
    """libcosim's progress hook: the bar, and an interrupt between two chunks of steps (the
    libcosim engine samples its rows at the end, so an interrupted run keeps none)."""
    from .common.times import format_time

    def progress(done: int, total: int) -> None:
        if bar is not None:
            bar(done, total)
        interrupt.event(f"libcosim rows {done}")
        interrupt.check(f"interrupted at t = {format_time(scenario.time(min(done, total - 1)), scenario.step)} s "
                        "(the libcosim engine keeps no partial rows)")

    return progress


def _simulate_run(args: argparse.Namespace, spec: Any, overrides: Mapping[str, Any], algorithm: str,
                  fmu_dir: Path) -> Any:
    """The co-simulation of ``run``; an FMU error or interrupt keeps the rows computed so far."""
    from .common.progress import ProgressBar
    from .cosim import master, results

    show = args.progress if args.progress is not None else sys.stderr.isatty()
    bar = ProgressBar(f"{spec.name}/{args.controller}") if show else None
    try:
        if args.engine == "libcosim":
            from .cosim import libcosim_engine
            return libcosim_engine.run_libcosim(spec.scenario, args.controller, overrides["controller"],
                                                overrides["plant"], _libcosim_progress(bar, spec.scenario),
                                                fmu_dir, args.export_dir)
        return master.simulate(spec.scenario, args.controller, overrides["controller"],
                               overrides["plant"], algorithm, bar, fmu_dir, spec.faults)
    except (SimulationError, Interrupted) as exc:
        if bar is not None:
            bar.clear()
            bar = None
        results.keep_partial(exc, args.out)      # <controller>.partial.csv/.json, named in the message
        raise
    finally:
        if bar is not None:
            bar.close()


def _write_run(result: Any, args: argparse.Namespace) -> Tuple[Path, Path]:
    """Write the result of ``run``; an interrupt before its files are in place keeps it as
    ``<controller>.partial.csv|json`` (all rows) and leaves any earlier final files as they were."""
    from .cosim import results
    write = results.write_result
    if args.engine == "libcosim":
        from .cosim import libcosim_engine
        write = libcosim_engine.write_result
    _check_study_files(args, result.scenario.name, result.controller)
    interrupt.event("writing")
    try:
        interrupt.check()
        return write(result, args.out, before_commit=interrupt.commit)
    except Interrupted:
        exc = results.interrupted_after_stepping(result)
        results.keep_partial(exc, args.out, write)
        raise exc from None
    except OSError as exc:
        raise UsageError(f"cannot write the results under {args.out}: {exc}") from None


def _print_summary(result: Any, engine: str, csv_path: Path, json_path: Path) -> None:
    """The summary ``run`` prints: errors, saturation, times, faults, the files."""
    from .cosim import faults
    from .study import summary
    cols = result.columns
    sc = result.scenario
    err = summary.final_error_norm(cols)
    sat = summary.time_in_saturation(cols, sc)
    print(f"{sc.name} / {result.controller} ({engine}, {result.algorithm}): {result.steps} steps of {sc.step:g} s")
    print(f"  final attitude error  {err:.6g} rad ({math.degrees(err):.4g} deg)")
    print(f"  time in saturation    {sat:.6g} s of {sc.stop_time:g} s")
    print(f"  wall time             {result.wall_time:.3f} s (stepping loop {result.loop_time:.3f} s)")
    for line in faults.summary_lines(result):
        print(line)
    print(f"  {csv_path}")
    print(f"  {json_path}")


def _cmd_run_ssp(args: argparse.Namespace) -> int:
    """``run ARCHIVE.ssp``: the project's SSP host (``runner.cosim.ssp_engine``)."""
    from .common.progress import ProgressBar
    from .cosim import results, ssp, ssp_engine
    given = [("--controller", args.controller is not None), ("--set", bool(args.sets)),
             ("--engine libcosim", args.engine != "fmpy"), ("--export-dir", args.export_dir is not None),
             (f"--algorithm {args.algorithm}", args.algorithm not in (None, "jacobi"))]
    bad = [opt for opt, on in given if on]
    if bad:
        raise UsageError(f"{args.scenario}: an SSP archive carries its controller, parameters and algorithm "
                         f"(Jacobi): {', '.join(bad)} does not apply")
    from auvtf.registry import CONTROLLERS
    system = ssp.read_ssp(args.scenario)
    _check_writable(Path(args.out) / system.name)
    stem = Path(system.components.get("controller", "")).stem     # early; _write_run checks again
    for name in (n for n, spec in CONTROLLERS.items() if spec.fmu_name == stem):
        _check_study_files(args, system.name, name)
    if args.stop_time is not None and not (math.isfinite(args.stop_time) and args.stop_time > 0):
        raise UsageError(f"--stop-time {args.stop_time}: must be > 0")
    interrupt.check(BEFORE_RUN)
    show = args.progress if args.progress is not None else sys.stderr.isatty()
    bar = ProgressBar(Path(args.scenario).name) if show else None
    try:
        result = ssp_engine.run_ssp(args.scenario, bar, args.stop_time)
    except (SimulationError, Interrupted) as exc:
        if bar is not None:
            bar.clear()
            bar = None
        results.keep_partial(exc, args.out)
        raise
    finally:
        if bar is not None:
            bar.close()
    interrupt.event("stepped")
    csv_path, json_path = _write_run(result, args)
    _print_summary(result, ssp_engine.ENGINE, csv_path, json_path)
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    from .cosim import scenarios
    from .cosim.ssp_engine import is_ssp_argument
    interrupt.event("imported cosim")
    interrupt.check(BEFORE_RUN)
    if is_ssp_argument(args.scenario):
        return _cmd_run_ssp(args)

    spec = _shortened(args, scenarios.load(args.scenario))
    controller = args.controller = args.controller or "proposed"
    overrides = _overrides(spec, controller, args.sets)
    _check_study_files(args, spec.name, controller)
    if args.engine == "libcosim" and spec.faults:
        raise UsageError(f"{spec.source}: [[fault]] entries are injected by the fmpy master; "
                         "--engine libcosim cannot run them")
    algorithm = _run_engine(args)
    _check_writable(Path(args.out) / spec.name)
    fmu_dir = _fmu_dir(args)
    _build(args, fmu_dir, BEFORE_RUN)
    interrupt.check(BEFORE_RUN)
    result = _simulate_run(args, spec, overrides, algorithm, fmu_dir)
    interrupt.event("stepped")
    csv_path, json_path = _write_run(result, args)
    _print_summary(result, args.engine, csv_path, json_path)
    return 0


# --------------------------------------------------------------------------- export-osp

def _setup_export_osp(p: argparse.ArgumentParser) -> None:
    from auvtf.registry import CONTROLLERS
    _add_scenario(p)
    p.add_argument("--controller", default="proposed", choices=list(CONTROLLERS),
                   help="controller FMU of the system (default: proposed)")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="directory for the FMUs, OspSystemStructure.xml, export.json, README.md")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", dest="sets",
                   help="parameter override, as for run (written as an initial value)")
    _add_fmu_options(p)


def _export_request(args: argparse.Namespace, stopped: str) -> Tuple[Any, Dict[str, Dict[str, Any]], Path]:
    """What both exports start with: the scenario (no faults), the overrides, the FMUs built."""
    from .cosim import scenarios
    interrupt.event("imported cosim")
    interrupt.check(stopped)
    spec = scenarios.load(args.scenario)
    if spec.faults:
        raise UsageError(f"{spec.source}: [[fault]] entries are injected by the fmpy master; "
                         "an exported system cannot reproduce them")
    overrides = _overrides(spec, args.controller, args.sets)
    fmu_dir = _fmu_dir(args)
    _build(args, fmu_dir, stopped)
    interrupt.event("exporting")
    return spec, overrides, fmu_dir


def _cmd_export_osp(args: argparse.Namespace) -> int:
    from .cosim import osp
    stopped = f"interrupted before the system was written; nothing written to {args.out}"
    spec, overrides, fmu_dir = _export_request(args, stopped)
    try:
        exp = osp.export_osp(spec.scenario, args.controller, Path(args.out), overrides["controller"],
                             overrides["plant"], fmu_dir, before_commit=lambda: interrupt.commit(stopped))
    except OSError as exc:
        raise UsageError(f"cannot write the system into {args.out}: {exc}") from None
    sc = spec.scenario
    print(f"{sc.name} / {args.controller}: libcosim system of {len(exp.fmus)} FMUs, "
          f"{exp.steps} steps of {sc.step:g} s ({exp.step_ns} ns)")
    print(f"  {exp.system_file}")
    return 0


# --------------------------------------------------------------------------- export-ssp

def _setup_export_ssp(p: argparse.ArgumentParser) -> None:
    from auvtf.registry import CONTROLLERS
    _add_scenario(p)
    p.add_argument("--controller", default="proposed", choices=list(CONTROLLERS),
                   help="controller FMU of the system (default: proposed)")
    p.add_argument("--out", default="system.ssp", metavar="FILE",
                   help="the SSP archive to write (default: system.ssp)")
    p.add_argument("--force", action="store_true", help="replace FILE if it exists")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", dest="sets",
                   help="parameter override, as for run (written into the archive's parameter values)")
    _add_fmu_options(p)


def _cmd_export_ssp(args: argparse.Namespace) -> int:
    from .cosim import ssp
    out = Path(args.out)
    if out.exists() and not args.force and not out.is_dir():
        raise UsageError(f"{out}: exists (--force replaces it)")
    stopped = f"interrupted before the archive was written; nothing written to {out}"
    spec, overrides, fmu_dir = _export_request(args, stopped)
    try:
        exp = ssp.export_ssp(spec.scenario, args.controller, out, overrides["controller"], overrides["plant"],
                             fmu_dir, args.force, before_commit=lambda: interrupt.commit(stopped))
    except OSError as exc:
        raise UsageError(f"cannot write {out}: {exc}") from None
    sc = spec.scenario
    print(f"{sc.name} / {args.controller}: SSP 1.0 archive of 4 FMUs, {exp.steps} steps of {sc.step:g} s "
          f"(a Jacobi system: the command reaches the plant 2 steps late, delay_steps = 2)")
    print(f"  {exp.path}")
    if exp.strings:
        print(f"  note: fmpy's SSP simulator sets no String parameters and cannot run it "
              f"({', '.join(exp.strings)}); `python -m runner run {exp.path}` and other SSP tools can")
    return 0


# --------------------------------------------------------------------------- compare

def _setup_compare(p: argparse.ArgumentParser) -> None:
    from auvtf.registry import CONTROLLERS
    p.add_argument("--out", default="results", metavar="DIR",
                   help="output directory: runs in DIR/<scenario>/, metrics.csv|json, figures/, "
                        "report.md (default: results)")
    p.add_argument("--scenario", action="append", default=None, metavar="SCENARIO", dest="scenarios",
                   help="scenario to include (repeatable; default: scenario1 and scenario2)")
    p.add_argument("--controller", action="append", default=None, choices=list(CONTROLLERS),
                   dest="controllers", help="controller to include (repeatable; default: all three)")
    p.add_argument("--set", action="append", default=[], metavar="WHO.NAME=VALUE", dest="sets",
                   help="override: plant.NAME=V (every run) or <controller>.NAME=V, e.g. proposed.eps=0.05")
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1, metavar="N",
                   help="worker processes (default: the number of cores)")
    p.add_argument("--stop-time", type=float, default=None, metavar="T",
                   help="shorten every scenario to T seconds (quick checks)")
    p.add_argument("--no-couplings", action="store_false", dest="couplings",
                   help="leave out the Jacobi-coupling runs (1 and 2 steps of delay; DIR/coupling/)")
    p.add_argument("--no-faults", action="store_false", dest="faults",
                   help="leave out the runs of the fault scenario faults_example (recovery table; DIR/faults/)")
    _add_progress(p, "line")
    _add_fmu_options(p)


def _compare_sets(controller: str, sets: Sequence[str]) -> List[str]:
    """The --set items of one controller's runs, in ``run``'s syntax."""
    from auvtf.registry import CONTROLLERS
    out = []
    for text in sets:
        who, dot, rest = text.partition(".")
        if not dot or (who != "plant" and who not in CONTROLLERS):
            raise UsageError(f"--set {text}: compare needs plant.NAME=VALUE or <controller>.NAME=VALUE "
                             f"with a controller of {', '.join(CONTROLLERS)}")
        if who == "plant":
            out.append(text)
        elif who == controller:
            out.append(f"controller.{rest}")
    return out


def _cmd_compare(args: argparse.Namespace) -> int:
    from .cosim import scenarios
    from .study import compare
    from auvtf.registry import CONTROLLERS

    if args.jobs < 1:
        raise UsageError(f"--jobs {args.jobs}: must be >= 1")
    if args.stop_time is not None and not (math.isfinite(args.stop_time) and args.stop_time > 0):
        raise UsageError(f"--stop-time {args.stop_time}: must be > 0")
    out = Path(args.out)
    compare.check_output_dir(out)
    specs = [scenarios.load(name) for name in (args.scenarios or compare.PAPER_SCENARIOS)]
    fault_spec = scenarios.load(compare.FAULT_SCENARIO) if args.faults else None
    controllers = args.controllers or list(CONTROLLERS)
    overrides = {}
    for c in controllers:
        sets = _compare_sets(c, args.sets)
        for spec in specs + ([fault_spec] if fault_spec else []):
            _overrides(spec, c, sets)          # validate each scenario's file overrides with --set
        overrides[c] = _set_overrides(c, sets)
    fmu_dir = _fmu_dir(args)
    if not args.no_build:
        build_fmus(fmu_dir, log=build_log)
    show = args.progress if args.progress is not None else sys.stderr.isatty()
    try:
        compare.compare(out, specs, controllers, overrides, args.jobs, show, fmu_dir, args.stop_time,
                        args.couplings, fault_spec)
    except OSError as exc:
        raise UsageError(f"cannot write the results under {out}: {exc}") from None
    return 0


# --------------------------------------------------------------------------- info

def _setup_info(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario-template", action="store_true",
                   help="print only a commented scenario file: every key with its default and unit")
    _add_fmu_dir(p)


def _fmu_lines(model: str, path: Path) -> List[str]:
    """``info``'s lines of one FMU: its variables with causality, type, unit, start value, the
    range a parameter admits (the FMU's own declaration) and the description."""
    from fmpy import read_model_description

    from .cosim.fmus import admissible_texts, core_variant
    if not path.is_file():
        return [f"  {model}.fmu: not built (run `python -m runner build`)"]
    try:
        md = read_model_description(str(path))
        ranges = admissible_texts(path)
    except Exception as exc:
        return [f"  {model}.fmu: unreadable model description: {' '.join(str(exc).split())}"]
    rows = [("name", "causality", "type", "unit", "start", "range", "description")]
    for v in md.modelVariables:
        start = v.start if v.causality in ("input", "parameter") and v.start is not None else ""
        rows.append((v.name, v.causality or "", v.type, v.unit or v.declaredType and v.declaredType.unit or "",
                     start, ranges.get(v.name, ""), v.description or ""))
    return ([f"  {model}.fmu  guid {md.guid}  ({md.generationTool or 'unknown tool'})",
             f"    core: {core_variant(path)}"] + text_table(rows, indent="    "))


def _cmd_info(args: argparse.Namespace) -> int:
    from auvtf.registry import CONTROLLERS

    from .cosim import scenarios
    from .cosim.fmus import fmu_file
    from .cosim.master import PLANT_MODEL

    if args.scenario_template:
        sys.stdout.write(scenarios.template())
        return 0
    lines = ["Scenarios (bundled; or give the path of a .toml file; every key: info --scenario-template):"]
    rows = []
    for name in scenarios.bundled_names():
        spec = scenarios.load(name)
        rows.append((name, spec.scenario.description))
    lines += text_table(rows)
    lines += ["", "Controllers (--controller):"]
    lines += text_table([(c.name, f"{c.fmu_name}.fmu", c.summary) for c in CONTROLLERS.values()])
    fmu_dir = _fmu_dir(args)
    lines += ["", f"FMUs in {fmu_dir}:"]
    models = [PLANT_MODEL] + [c.fmu_name for c in CONTROLLERS.values()]
    others = sorted(p.stem for p in fmu_dir.glob("*.fmu") if p.stem not in models)
    for model in models + others:
        lines += _fmu_lines(model, fmu_file(model, fmu_dir))
    print("\n".join(lines))
    return 0


# --------------------------------------------------------------------------- validate

def _tolerance(text: str) -> float:
    """argparse type of --rtol/--atol: a finite number >= 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {text!r}")
    return value


def _setup_validate(p: argparse.ArgumentParser) -> None:
    from .checks.validate import DEFAULT_ATOL, DEFAULT_RTOL
    p.add_argument("result", metavar="RESULT.csv", help="result CSV to check (e.g. written by `run`)")
    p.add_argument("--reference", required=True, metavar="REF.csv",
                   help="reference CSV (e.g. tests/reference/<scenario>/<controller>/<FMU>_ref.csv); "
                        "compared at each of its time points")
    p.add_argument("--rtol", type=_tolerance, default=DEFAULT_RTOL, metavar="R",
                   help=f"relative tolerance (default: {DEFAULT_RTOL:g})")
    p.add_argument("--atol", type=_tolerance, default=DEFAULT_ATOL, metavar="A",
                   help=f"absolute tolerance, in each signal's unit (default: {DEFAULT_ATOL:g}); a point "
                        "passes if |result - reference| <= atol + rtol |reference|")


def _cmd_validate(args: argparse.Namespace) -> int:
    from .checks.validate import format_report, validate_files
    interrupt.event("validating")
    stopped = "interrupted before the comparison was complete; nothing reported"
    interrupt.check(stopped)
    outcome = validate_files(args.result, args.reference, args.rtol, args.atol)
    interrupt.event("validated")
    interrupt.commit(stopped)
    print("\n".join(format_report(outcome)))
    return 0 if outcome.passed else 1


def _setup_readme(p: argparse.ArgumentParser) -> None:
    from .study.readme import BLOCKS, SOURCES
    p.add_argument("--results", default="results", metavar="DIR",
                   help="a study's directory, with the metrics.json `compare --out DIR` wrote (default: results)")
    for name, source in SOURCES.items():
        if name != "results":
            p.add_argument(source.option, default=source.default, metavar="FILE", dest=f"source_{name}",
                           help=f"written by `{source.writer}` (default: {source.default})")
    p.add_argument("--readme", default="README.md", metavar="FILE", help="the README to rewrite (default: README.md)")
    p.add_argument("--block", action="append", default=None, choices=list(BLOCKS), metavar="NAME", dest="blocks",
                   help=f"only this block (repeatable; default: all of {', '.join(BLOCKS)})")
    p.add_argument("--check", action="store_true",
                   help="change nothing; exit 1 if a block of the README differs from its result file")


def _cmd_readme(args: argparse.Namespace) -> int:
    from .common.files import write_files
    from .study.readme import SOURCES, differing, rewrite, source_path, tables
    path = Path(args.readme)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise UsageError(f"{path}: {exc.strerror}") from None
    paths = {name: Path(args.results if name == "results" else getattr(args, f"source_{name}"))
             for name in SOURCES}
    blocks = tables(paths, args.blocks)
    new = rewrite(text, blocks)

    def origin(name: str) -> str:
        src = source_path(name, paths)
        return "the code" if src is None else str(src)
    stale = differing(text, blocks)
    if args.check:
        if stale:
            print(f"{path}: blocks differ from their result files: "
                  + ", ".join(f"{name} ({origin(name)})" for name in stale)
                  + " (`python -m runner readme` rewrites them)")
            return 1
        print(f"{path}: blocks {', '.join(blocks)} agree with their result files")
        return 0
    if stale:
        write_files({path: lambda f: f.write(new)}, before_commit=interrupt.commit)
    print(f"{path}: " + (f"rewrote {', '.join(stale)}" if stale else "every block already up to date")
          + f" (blocks {', '.join(blocks)})")
    return 0


def _setup_fuzz(p: argparse.ArgumentParser) -> None:
    from .checks.fuzz import setup_parser
    setup_parser(p)
    _add_fmu_options(p)


def _cmd_fuzz(args: argparse.Namespace) -> int:
    from .checks.fuzz import command
    return command(args)


def _setup_campaign(p: argparse.ArgumentParser) -> None:
    from .campaign.command import setup_parser
    setup_parser(p)
    _add_fmu_options(p)


def _cmd_campaign(args: argparse.Namespace) -> int:
    from .campaign.command import command
    return command(args)


COMMANDS: Dict[str, Command] = {
    "build": Command("build the FMUs (only those whose sources changed)", _setup_build, _cmd_build),
    "run": Command("run one co-simulation and write its CSV and JSON", _setup_run, _cmd_run),
    "compare": Command("the paper's study: both scenarios x three controllers, metrics, figures, report",
                       _setup_compare, _cmd_compare),
    "export-osp": Command("write a self-contained libcosim (OSP) system of a scenario",
                          _setup_export_osp, _cmd_export_osp),
    "export-ssp": Command("write the same system as an SSP 1.0 archive (SystemStructure.ssd, FMUs, .ssv)",
                          _setup_export_ssp, _cmd_export_ssp),
    "info": Command("list bundled scenarios, controllers and the FMUs' variables (units, defaults, ranges)",
                    _setup_info, _cmd_info),
    "validate": Command("compare a result CSV with a reference, strictly, at the reference's time points",
                        _setup_validate, _cmd_validate),
    "readme": Command("rewrite the README's measured tables from the result files (study, benchmarks)",
                      _setup_readme, _cmd_readme),
    "fuzz": Command("drive every FMU with randomized inputs and call sequences; count host crashes, "
                    "non-finite outputs, non-finite inputs accepted", _setup_fuzz, _cmd_fuzz),
    "campaign": Command("many co-simulations of one scenario (Monte Carlo draws, grids) on Dask: table, "
                        "report, replay commands", _setup_campaign, _cmd_campaign),
}


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with one sub-parser per entry of COMMANDS."""
    parser = _Parser(prog="auvtf", description="REMUS100 attitude FMUs: build, co-simulate, inspect.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for name, cmd in COMMANDS.items():
        p = sub.add_parser(name, help=cmd.help, description=cmd.help)
        cmd.setup(p)
        p.set_defaults(handler=cmd.handler)
    return parser


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point; returns the exit status (user errors print one line and return 2, an
    interrupt one line and 130)."""
    try:
        interrupt.event("imported cli")
        interrupt.check(interrupt.AT_START)
        args = build_parser().parse_args(argv)
        interrupt.event("parsed")
        interrupt.check(interrupt.AT_START)
        status = args.handler(args)
        interrupt.check()                 # an interrupt the command did not act on
        return status
    except BaseException as exc:          # noqa: B902 - every exception while interrupted is the one line
        return _failure(exc)


def _failure(exc: BaseException) -> int:
    """The one line and exit status of an exception that ended a command (re-raised if it is
    neither an interrupt, a RunnerError nor a broken pipe: a bug shows its traceback).

    Any exception raised while an interrupt is pending counts as the interrupt: it may have been
    caused by it (a build child stopped by the terminal's Ctrl-C, a KeyboardInterrupt from a
    second Ctrl-C, which numpy's import turns into an ImportError)."""
    if isinstance(exc, (Interrupted, KeyboardInterrupt)) or interrupt.pending():
        interrupt.ignore()
        text = str(exc) if isinstance(exc, Interrupted) else ""
        print(text or interrupt.DEFAULT_MESSAGE, file=sys.stderr)
        return Interrupted.exit_status
    if isinstance(exc, RunnerError):
        print(f"error: {exc}", file=sys.stderr)
        return exc.exit_status
    if isinstance(exc, BrokenPipeError):
        # Output piped into e.g. `head`: stop quietly (and keep Python from complaining at exit).
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    raise exc


def console_main(argv: Optional[Sequence[str]] = None) -> NoReturn:
    """Entry point of ``python -m runner`` and the ``auvtf`` console script (both through
    ``runner.__main__.main``, which installs the SIGINT handler first): ``main``, then
    ``exit_process`` (without pythonfmu's library destructors)."""
    if not interrupt.installed():
        interrupt.install()               # called directly (an ``auvtf`` script of an older install)
    try:
        status = main(argv)
    except SystemExit as exc:           # argparse --help and friends
        status = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    exit_process(status)
