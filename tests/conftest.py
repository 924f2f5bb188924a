"""Test configuration: make the repository's packages importable without installation.

The test process imports the pure-Python core (``AUVTF_CORE=pure`` while ``auvtf`` is imported
here): the tests test the source, and some replace its functions. Processes the tests start
(``python -m runner ...``) run whichever core they find, the compiled one once built;
``tests/test_compiled_core.py`` runs both and compares them bit for bit.
"""

import os
import shutil
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
for p in (ROOT / "fmu_src", ROOT):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))

_mode = os.environ.get("AUVTF_CORE")
os.environ["AUVTF_CORE"] = "pure"
import auvtf  # noqa: E402,F401  (the pure-Python core, before anything else imports it)

if _mode is None:
    del os.environ["AUVTF_CORE"]
else:
    os.environ["AUVTF_CORE"] = _mode

# The actuator floors the tests compute (runner.study.floor_cache) go to a cache of this session,
# shared with the processes it starts, not to the user's: every session starts without entries.
_CACHE = tempfile.mkdtemp(prefix="auvtf-test-cache-")
os.environ["AUVTF_CACHE_DIR"] = _CACHE


def pytest_sessionstart(session):
    """Bring build/fmu up to date once (incremental): the FMU tests run the current sources."""
    from build_fmu import build_all

    build_all(log=None)


_EXIT_STATUS = [0]


def pytest_sessionfinish(session, exitstatus):
    _EXIT_STATUS[0] = int(exitstatus)
    shutil.rmtree(_CACHE, ignore_errors=True)


def pytest_unconfigure(config):
    """End the test process like the runner does (runner.common.process.exit_process): pythonfmu 0.7.0's
    library destructors can double-free at interpreter exit, after the summary is printed."""
    from runner.common.process import exit_process

    exit_process(_EXIT_STATUS[0])
