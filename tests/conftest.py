"""Test configuration: make the repository's packages importable without installation."""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
for p in (ROOT / "fmu_src", ROOT):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))


def pytest_sessionstart(session):
    """Bring build/fmu up to date once (incremental): the FMU tests run the current sources."""
    from build_fmu import build_all

    build_all(log=None)


_EXIT_STATUS = [0]


def pytest_sessionfinish(session, exitstatus):
    _EXIT_STATUS[0] = int(exitstatus)


def pytest_unconfigure(config):
    """End the test process like the runner does (runner.common.process.exit_process): pythonfmu 0.7.0's
    library destructors can double-free at interpreter exit, after the summary is printed."""
    from runner.common.process import exit_process

    exit_process(_EXIT_STATUS[0])
