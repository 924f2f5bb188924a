"""Which result files belong to a study, so that a single run never silently replaces one.

A study's directory is what ``compare --out DIR`` wrote: it holds ``DIR/metrics.json`` and the
runs the metrics, figures and report were computed from, in compare's layout
(``runner.study.compare``): ``DIR/<scenario>/<controller>.csv|json``, the coupling runs in
``DIR/coupling/<coupling>/<scenario>/`` and the fault runs in ``DIR/faults/<scenario>/``.
``python -m runner run`` writes to ``results/runs/`` by default, beside the study, and refuses to
replace a study's file (``study_of``) without ``--force`` (docs/interface.md, "Where they go").
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

from .compare import COUPLING_DIR, FAULT_DIR

#: The file by which a study's directory is recognized (``runner.study.metrics.write_metrics_files``).
METRICS_FILE = "metrics.json"


def study_of(path: Path | str) -> Optional[Path]:
    """The study directory whose run file ``path`` is (by compare's layout and the study's
    ``metrics.json``), or None."""
    path = Path(path).absolute()
    for depth, subdir in ((2, None), (3, FAULT_DIR), (4, COUPLING_DIR)):
        if len(path.parents) < depth:
            continue
        root = path.parents[depth - 1]
        if subdir is not None and path.relative_to(root).parts[0] != subdir:
            continue
        if (root / METRICS_FILE).is_file():
            return root
    return None
