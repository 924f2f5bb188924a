"""The planted-bugs check (issue 12): each planted bug, applied alone to a copy of the
repository, must make at least one fast test fail.

    python benchmarks/planted_bugs.py [--worktree] [--keep]

For each mutation the script exports the repository (the committed HEAD; ``--worktree``: the
tracked files as they are in the working tree) into a temporary directory, applies the mutation
there (nothing in the checkout is touched), and runs the fast tests on the copy. Before the
mutations, the unmutated copy must pass them (the control run); a mutation that no longer
applies (the code it edits changed) is an error, not a pass.

The mutations:

- ``coriolis``: the rigid-body Coriolis term dropped from the plant, ``c = rigid_coriolis +
  M_rp`` -> ``c = M_rp`` in ``fmu_src/auvtf/plant.py``, both in ``hydro_moments`` (the nominal
  model, also Comparison 1's) and in the general rate function. The written-out locked-roll
  kernel has no Coriolis term to drop: with roll locked p = 0 and the term vanishes.
- ``chi-pitch`` / ``chi-yaw``: the sign of chi flipped where it enters Comparison 2's law
  (``ey - self.chi[0]`` -> ``ey + self.chi[0]``, resp. the yaw row) in ``fmu_src/auvtf/comparison.py``.

The fast tests are the in-process tests of the core and of the metrics (``FAST_TESTS``): no FMU
builds, no co-simulation through FMUs, no full study. They run with ``--noconftest`` (the test
conftest builds the FMUs; these tests do not need them) and with the copy's packages first on
PYTHONPATH (the script checks that the copy's modules are the ones imported, not an installed
checkout). Takes about 3 minutes on 2 CPUs; not part of the test suite.
"""

from __future__ import annotations

import argparse
import io
import os
import re
import shutil
import subprocess
import sys
import tarfile
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import List, Sequence, Tuple

ROOT = Path(__file__).resolve().parents[1]

FAST_TESTS = (
    "tests/test_so3.py", "tests/test_transverse.py", "tests/test_it2fls.py", "tests/test_plant.py",
    "tests/test_proposed.py", "tests/test_comparison.py", "tests/test_coupling_delay.py",
    "tests/test_runner_metrics.py", "tests/test_independent_plant.py", "tests/test_independent_controllers.py",
    "tests/test_independent_metrics.py",
)


@dataclass(frozen=True)
class Mutation:
    name: str
    path: str
    old: str
    new: str
    count: int          # how many occurrences of ``old`` the file must have (all are replaced)
    what: str


MUTATIONS = (
    Mutation("coriolis", "fmu_src/auvtf/plant.py", "c = params.rigid_coriolis + params.M_rp", "c = params.M_rp", 2,
             "rigid-body Coriolis term dropped (hydro_moments and the rate function)"),
    Mutation("chi-pitch", "fmu_src/auvtf/comparison.py", "(ey - self.chi[0])", "(ey + self.chi[0])", 1,
             "sign of chi flipped in Comparison 2's pitch law"),
    Mutation("chi-yaw", "fmu_src/auvtf/comparison.py", "(ez - self.chi[1])", "(ez + self.chi[1])", 1,
             "sign of chi flipped in Comparison 2's yaw law"),
)


def export(dest: Path, worktree: bool) -> None:
    """The repository's tracked files into ``dest``: HEAD by ``git archive``, or the working tree."""
    if worktree:
        names = subprocess.run(["git", "-C", str(ROOT), "ls-files", "-z"], check=True, capture_output=True,
                               text=True).stdout.split("\0")
        for name in filter(None, names):
            src = ROOT / name
            if src.is_file():
                (dest / name).parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(src, dest / name)
        return
    data = subprocess.run(["git", "-C", str(ROOT), "archive", "--format=tar", "HEAD"], check=True,
                          capture_output=True).stdout
    with tarfile.open(fileobj=io.BytesIO(data)) as tar:
        tar.extractall(dest, filter="data")


def apply(copy: Path, m: Mutation) -> None:
    path = copy / m.path
    text = path.read_text(encoding="utf-8")
    found = text.count(m.old)
    if found != m.count:
        raise SystemExit(f"planted_bugs: mutation {m.name}: {m.path} has {found} occurrence(s) of {m.old!r}, "
                         f"expected {m.count}: the code changed, update the mutation")
    path.write_text(text.replace(m.old, m.new), encoding="utf-8")


def environment(copy: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    env["PYTHONPATH"] = os.pathsep.join([str(copy / "fmu_src"), str(copy)])
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    return env


def check_imports(copy: Path) -> None:
    """The copy's modules are the ones the tests import (not an installed checkout's)."""
    probe = "import auvtf.plant, auvtf.comparison, runner.study.metrics as m; " \
            "print(auvtf.plant.__file__); print(auvtf.comparison.__file__); print(m.__file__)"
    out = subprocess.run([sys.executable, "-c", probe], cwd=copy, env=environment(copy), check=True,
                         capture_output=True, text=True).stdout.split()
    outside = [p for p in out if not Path(p).resolve().is_relative_to(copy.resolve())]
    if outside:
        raise SystemExit(f"planted_bugs: the tests would import {outside} instead of the copy's modules")


def run_fast_tests(copy: Path) -> Tuple[int, List[str], str, float]:
    """(exit status, failed test ids, pytest's summary line, seconds)."""
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "--noconftest",
                           "-rf", "--tb=no", *FAST_TESTS], cwd=copy, env=environment(copy),
                          capture_output=True, text=True)
    failed = re.findall(r"^FAILED (\S+)", proc.stdout, re.M)
    summary = (proc.stdout.strip().splitlines() or [""])[-1]
    return proc.returncode, failed, summary, time.perf_counter() - t0


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--worktree", action="store_true", help="copy the working tree's tracked files, not HEAD")
    ap.add_argument("--keep", action="store_true", help="keep the temporary copies (their paths are printed)")
    args = ap.parse_args(argv)
    source = "working tree" if args.worktree else subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", "--short=12", "HEAD"], check=True, capture_output=True,
        text=True).stdout.strip()
    print(f"planted bugs: copies of {source}; fast tests: {len(FAST_TESTS)} files (--noconftest)")
    caught: List[bool] = []
    for m in (None,) + MUTATIONS:
        tmp = Path(tempfile.mkdtemp(prefix=f"auvtf_planted_{m.name if m else 'control'}_"))
        try:
            copy = tmp / "repo"
            copy.mkdir()
            export(copy, args.worktree)
            if m is not None:
                apply(copy, m)
            check_imports(copy)
            code, failed, summary, seconds = run_fast_tests(copy)
            if m is None:
                print(f"control (no mutation): {summary} [{seconds:.0f} s]")
                if code != 0:
                    print("  the unmutated copy fails: " + ", ".join(failed))
                    return 2
                continue
            ok = code == 1 and len(failed) > 0
            caught.append(ok)
            print(f"{m.name}: {m.what} ({m.path}): {'CAUGHT' if ok else 'NOT CAUGHT'}: {summary} [{seconds:.0f} s]")
            for test in failed:
                print(f"  FAILED {test}")
        finally:
            if args.keep:
                print(f"  copy kept in {tmp}")
            else:
                shutil.rmtree(tmp, ignore_errors=True)
    print(f"result: {sum(caught)} of {len(caught)} planted bugs make at least one fast test fail")
    return 0 if all(caught) else 1


if __name__ == "__main__":
    sys.exit(main())
