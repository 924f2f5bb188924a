"""Regenerate the reference results in this directory (FMI Cross-Check layout, see README.md).

For the paper's two scenarios (or --scenario) and every controller it runs ``python -m runner run SCENARIO
--controller C`` (the fmpy master, Gauss-Seidel, default parameters) into a temporary directory,
decimates the result and writes, into ``<out>/<scenario>/<controller>/``:

- ``<FMU>_ref.csv``: ``time`` and every column of the run (``plant.*``, ``controller.*``,
  ``runner.*``), every ``factor``-th row (``factor`` the first of ``DECIMATION_FACTORS`` that divides
  the number of steps and keeps the file within ``MAX_BYTES``), values exactly as ``run`` wrote
  them (``repr``, full double precision), header names double-quoted as the Cross-Check rules ask;
- ``<FMU>_ref.opt``: StartTime, StopTime, StepSize (the communication step), RelTol and AbsTol
  (the comparison tolerances of ``validate``), OutputIntervalLength (the decimated grid);
- ``<FMU>_ref.json``: provenance (parameters used, FMU GUIDs and SHA-256, package versions,
  source commit, decimation).

``<FMU>`` is the controller FMU's model name. All files are written atomically and together
(``runner.results.write_files``): an interrupted regeneration leaves the previous set. Each new
reference is then checked with ``validate`` against the full run it came from. Usage::

    python tests/reference/regenerate.py [--out DIR] [--scenario S ...] [--controller C ...] [--force]

References come from a committed tree: the script refuses to run while the working tree differs
from the commit it records (``tree_state``): a tracked file modified, staged, deleted or renamed,
or an untracked file (not ignored by .gitignore) anywhere inside a directory that holds tracked
files (a new module in ``fmu_src/auvtf`` changes the FMUs). Untracked files inside untracked
top-level directories (a scratch directory of one's own) do not count, untracked files at the
top level do. ``--force`` runs anyway; the provenance's ``source`` is then
``"<commit>-dirty"`` instead of ``"<commit>"`` (the full 40-digit hash of HEAD).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Dict, IO, List, Sequence, Tuple

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
for _p in (ROOT / "fmu_src", ROOT):     # the project's packages, also without an installation
    if str(_p) not in sys.path:
        sys.path.insert(0, str(_p))

from auvtf.registry import CONTROLLERS, controller_spec  # noqa: E402
from runner.cosim import scenarios  # noqa: E402
from runner.cosim.results import read_csv, result_paths, write_files  # noqa: E402
from runner.checks.validate import DEFAULT_ATOL, DEFAULT_RTOL, validate_files  # noqa: E402

#: Candidate decimation factors, tried in order (factor 10 = 1 s grid at h = 0.1 s).
DECIMATION_FACTORS = (10, 20, 50, 100, 200, 500, 1000)
#: Size limit of a reference CSV: the FMI Cross-Check rules' 1 MB (as fmpy's checker counts it).
MAX_BYTES = 1_000_000


@dataclass(frozen=True)
class Reference:
    """The files of one (scenario, controller) reference, rendered as text."""

    directory: Path
    model: str
    csv_text: str
    opt_text: str
    json_text: str
    factor: int
    rows: int


def reference_dir(out: Path, scenario: str, controller: str) -> Path:
    """``<out>/<scenario>/<controller>``."""
    return out / scenario / controller


def reference_csv(out: Path, scenario: str, controller: str) -> Path:
    """Path of the reference CSV of a (scenario, controller) pair."""
    model = controller_spec(controller).fmu_name
    return reference_dir(out, scenario, controller) / f"{model}_ref.csv"


def _runner(*args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT / "fmu_src"), str(ROOT)]))
    return subprocess.run([sys.executable, "-m", "runner", *args], env=env, capture_output=True, text=True)


def _check(proc: subprocess.CompletedProcess, what: str) -> None:
    if proc.returncode != 0:
        sys.stderr.write(proc.stdout + proc.stderr)
        raise SystemExit(f"regenerate: {what} failed (exit status {proc.returncode})")


def render_csv(names: Sequence[str], data: np.ndarray) -> str:
    """Cross-Check CSV text: quoted header, one line per row, values as ``repr`` (exact)."""
    lines = [",".join(f'"{n}"' for n in names)]
    lines += [",".join(map(repr, row)) for row in data.tolist()]
    return "\n".join(lines) + "\n"


def decimate(names: Sequence[str], data: np.ndarray, steps: int) -> Tuple[int, str]:
    """(factor, CSV text) for the first factor that divides ``steps`` and fits in MAX_BYTES."""
    for factor in DECIMATION_FACTORS:
        if steps % factor:
            continue
        text = render_csv(names, data[::factor])
        if len(text.encode("utf-8")) <= MAX_BYTES:
            return factor, text
    raise SystemExit(f"regenerate: no decimation factor of {DECIMATION_FACTORS} divides {steps} steps "
                     f"and fits the result in {MAX_BYTES} bytes")


def render_opt(start: float, stop: float, step: float, interval: float) -> str:
    """``_ref.opt`` text: ``Key,number`` lines only (fmpy's reader takes nothing else)."""
    items = [("StartTime", start), ("StopTime", stop), ("StepSize", step), ("RelTol", DEFAULT_RTOL),
             ("AbsTol", DEFAULT_ATOL), ("OutputIntervalLength", interval)]
    return "".join(f"{k},{v!r}\n" for k, v in items)


def _git(root: Path, *args: str) -> str:
    """The output of ``git -C root args``; RuntimeError naming the command if it fails."""
    try:
        proc = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True, timeout=60)
    except (OSError, subprocess.SubprocessError) as exc:
        raise RuntimeError(f"git {' '.join(args)}: {exc}") from None
    if proc.returncode != 0:
        raise RuntimeError(f"git {' '.join(args)}: {proc.stderr.strip() or f'exit status {proc.returncode}'}")
    return proc.stdout


def tree_state(root: Path = ROOT) -> Tuple[str, List[str]]:
    """(commit of HEAD, the paths that make the working tree differ from it) (module docstring:
    tracked changes anywhere; untracked, not ignored files at the top level and inside the
    top-level directories that hold tracked files)."""
    commit = _git(root, "rev-parse", "HEAD").strip()
    tracked_tops = {p.split("/")[0] for p in _git(root, "ls-files", "-z").split("\0") if "/" in p}
    entries = iter(_git(root, "status", "--porcelain=v1", "-z", "--untracked-files=all").split("\0"))
    changes = []
    for entry in entries:
        if not entry:
            continue
        status, path = entry[:2], entry[3:]
        if "R" in status or "C" in status:
            next(entries, None)                     # -z: the rename's or copy's source path follows
        if status == "??" and "/" in path and path.split("/")[0] not in tracked_tops:
            continue                                # inside an untracked top-level directory
        changes.append(path)
    return commit, changes


def source_version(root: Path = ROOT, force: bool = False) -> str:
    """``<commit>`` of a clean tree, ``<commit>-dirty`` with ``force``; otherwise SystemExit."""
    try:
        commit, changes = tree_state(root)
    except RuntimeError as exc:
        if not force:
            raise SystemExit(f"regenerate: cannot tell the commit of {root} ({exc}); pass --force to "
                             "regenerate anyway (recorded as source \"unknown\")") from None
        return "unknown"
    if not changes:
        return commit
    if not force:
        shown = ", ".join(changes[:5]) + (f" and {len(changes) - 5} more" if len(changes) > 5 else "")
        raise SystemExit(f"regenerate: the working tree differs from {commit[:12]} ({shown}); commit first, "
                         "so that the references record the commit they come from, or pass --force "
                         "(recorded as <commit>-dirty)")
    return f"{commit}-dirty"


def make_reference(run_dir: Path, out: Path, scenario: str, controller: str, source: str) -> Reference:
    """Decimate one run of ``run_dir`` into the reference files of (scenario, controller)."""
    csv_path, json_path = result_paths(run_dir, scenario, controller)
    cols = read_csv(csv_path)
    meta = json.loads(json_path.read_text(encoding="utf-8"))
    names = list(cols)
    data = np.column_stack([cols[n] for n in names])
    steps = data.shape[0] - 1
    factor, csv_text = decimate(names, data, steps)
    sc = meta["scenario"]
    t = cols["time"]
    interval = sc["step"] * factor
    model = controller_spec(controller).fmu_name
    provenance: Dict[str, Any] = {
        "description": f"reference of {scenario} with the {controller} controller ({model}.fmu) and "
                       "AuvPlant.fmu, fmpy master; regenerate with python tests/reference/regenerate.py",
        "scenario": sc,
        "controller": controller,
        "algorithm": meta["algorithm"],
        "engine": "fmpy",
        "steps": steps,
        "decimation": {"factor": factor, "output_interval_s": interval, "rows": int(data[::factor].shape[0]),
                       "full_rows": int(data.shape[0])},
        "tolerances": {"rtol": DEFAULT_RTOL, "atol": DEFAULT_ATOL},
        "parameters": meta["parameters"],
        "overrides": meta["overrides"],
        "fmus": {name: {k: info[k] for k in ("model_identifier", "guid", "sha256", "generation_tool")}
                 for name, info in meta["fmus"].items()},
        "versions": meta["versions"],
        "source": source,
    }
    return Reference(reference_dir(out, scenario, controller), model, csv_text,
                     render_opt(float(t[0]), float(t[-1]), sc["step"], interval),
                     json.dumps(provenance, indent=2, allow_nan=False) + "\n",
                     factor, int(data[::factor].shape[0]))


def _writer(text: str) -> Callable[[IO[str]], Any]:
    return lambda f: f.write(text)


PAPER_SCENARIOS = ("scenario1", "scenario2")


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Regenerate the reference results (tests/reference).")
    parser.add_argument("--out", type=Path, default=HERE, help=f"reference directory (default: {HERE})")
    parser.add_argument("--scenario", action="append", default=None, choices=scenarios.bundled_names(),
                        help="scenario to regenerate (repeatable; default: scenario1 and scenario2, the paper's)")
    parser.add_argument("--controller", action="append", default=None, choices=list(CONTROLLERS),
                        help="controller to regenerate (repeatable; default: all)")
    parser.add_argument("--force", action="store_true",
                        help="run on a working tree that differs from HEAD (source recorded as <commit>-dirty)")
    args = parser.parse_args(argv)
    source = source_version(ROOT, args.force)         # before anything runs: refuse a dirty tree
    pairs = [(s, c) for s in (args.scenario or PAPER_SCENARIOS)
             for c in (args.controller or list(CONTROLLERS))]

    _check(_runner("build"), "python -m runner build")
    with tempfile.TemporaryDirectory(prefix="auvtf_reference_") as tmp:
        run_dir = Path(tmp)

        def run(pair: Tuple[str, str]) -> subprocess.CompletedProcess:
            return _runner("run", pair[0], "--controller", pair[1], "--out", str(run_dir),
                           "--no-build", "--no-progress")

        with ThreadPoolExecutor(max_workers=max(1, min(len(pairs), os.cpu_count() or 1))) as pool:
            for pair, proc in zip(pairs, pool.map(run, pairs)):
                _check(proc, f"python -m runner run {pair[0]} --controller {pair[1]}")
        refs = [make_reference(run_dir, args.out, s, c, source) for s, c in pairs]
        files: Dict[Path, Callable[[IO[str]], Any]] = {}
        for ref in refs:
            files[ref.directory / f"{ref.model}_ref.csv"] = _writer(ref.csv_text)
            files[ref.directory / f"{ref.model}_ref.opt"] = _writer(ref.opt_text)
            files[ref.directory / f"{ref.model}_ref.json"] = _writer(ref.json_text)
        write_files(files)
        problems: List[str] = []
        for (s, c), ref in zip(pairs, refs):
            path = ref.directory / f"{ref.model}_ref.csv"
            outcome = validate_files(result_paths(run_dir, s, c)[0], path)
            worst = max(check.max_dev for check in outcome.checks)
            size = path.stat().st_size
            print(f"{path}: {ref.rows} rows (every {ref.factor}th sample), {size} bytes, "
                  f"validate against its run: {'PASS' if outcome.passed and worst == 0 else 'FAIL'}")
            if not outcome.passed or worst != 0:
                problems.append(str(path))
    if problems:
        raise SystemExit(f"regenerate: references do not reproduce their runs exactly: {', '.join(problems)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
