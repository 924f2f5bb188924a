"""pytest plugin for the mutation run (benchmarks/mutation.py, ``-p mutmut_fast_first``).

mutmut runs a mutant's covering tests with ``-x`` in no particular order; a killed mutant costs
the tests that run before the first failure. This plugin orders the selected tests by the
duration mutmut measured for each in its stats run (``mutants/mutmut-stats.json``), fastest
first, so that a quick unit test, where one fails, stops the run before the slow trajectory
tests. Survivors still run every covering test. Without the stats file (mutmut's own stats run)
the order is left alone. The staged tree has it at its top level, which is on ``sys.path``.

It also calls ``gc.freeze()`` once the tests are collected: mutmut forks one child per mutant
from the process that imported every test module, numpy and scipy, and each full garbage
collection in a child would otherwise walk that whole inherited heap again.
"""

from __future__ import annotations

import gc
import json
from pathlib import Path
from typing import Dict, Optional

_DURATIONS: Optional[Dict[str, float]] = None


def _durations() -> Optional[Dict[str, float]]:
    global _DURATIONS
    if _DURATIONS is None:
        path = Path("mutmut-stats.json")           # mutmut runs pytest in mutants/
        if not path.exists():
            return None
        try:
            _DURATIONS = dict(json.loads(path.read_text(encoding="utf-8"))["duration_by_test"])
        except (OSError, ValueError, KeyError, TypeError):
            return None
    return _DURATIONS


def pytest_collection_modifyitems(session, config, items):
    durations = _durations()
    if durations:
        items.sort(key=lambda item: durations.get(item.nodeid, 0.0))
    gc.freeze()
