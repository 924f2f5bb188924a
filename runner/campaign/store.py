"""A campaign's results on disk: one small file per finished run, then the table of all runs.

``<out>/runs/<key>.json`` is written (atomically) as each run's outcome arrives, so an
interrupted campaign keeps every finished run and the next one computes only the missing keys.
A file holds what the run gave (status, message, metrics, eps and its acceptance bound, times,
the worker and its peak memory so far); what depends on the campaign (index, parameters, pass/fail) is recomputed from the
campaign when the table is assembled, so a changed pass criterion re-judges stored runs.

The table (``runs.parquet`` and ``runs.csv``, one row per run, same columns): ``index``, ``key``,
``controller``, ``grid``, ``draw``, ``seed``, the varied parameters (``disturbance.scale`` ...),
the initial Euler angles of the run's scenario (``phi0_deg``, ``theta0_deg``, ``psi0_deg``),
``status`` (passed / failed / error), ``passed``, ``message`` (the failure: an FMU error or the
bounds not met), the metrics of ``runner.study.metrics.RunMetrics``, ``acceptance`` (2 abs(eps)
+ 0.15 rad), ``wall_time`` (s, the run in its worker) and ``worker``. The CSV writes floats with
``repr`` (they read back exactly); missing values are empty.
"""

from __future__ import annotations

import datetime as _dt
import io
import json
import math
from pathlib import Path
from typing import Any, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple

from ..common.files import write_files
from ..study.metrics import metric_units
from .plan import PlannedRun
from .spec import Campaign

FORMAT_VERSION = 1
RUNS_DIR = "runs"
TABLE_STEM = "runs"


def run_file(out: Path, key: str) -> Path:
    return Path(out) / RUNS_DIR / f"{key}.json"


def _finite_or_none(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def record_of(run: PlannedRun, outcome: Mapping[str, Any]) -> Dict[str, Any]:
    """What ``<out>/runs/<key>.json`` holds for a run's outcome (non-finite numbers as null)."""
    metrics = {k: _finite_or_none(v) for k, v in (outcome.get("metrics") or {}).items()}
    return {"format": FORMAT_VERSION, "key": run.key, "controller": run.controller,
            "status": outcome.get("status", "error"), "message": outcome.get("message", ""),
            "metrics": metrics, "eps": _finite_or_none(outcome.get("eps")),
            "acceptance": _finite_or_none(outcome.get("acceptance")),
            "wall_time": outcome.get("wall_time"), "loop_time": outcome.get("loop_time"),
            "task_time": outcome.get("task_time"), "worker": outcome.get("worker", ""),
            "worker_peak_mb": _finite_or_none(outcome.get("worker_peak_mb")),
            "fmu_dir": outcome.get("fmu_dir", ""), "params": run.params, "seed": run.seed,
            "created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")}


def store(out: Path, record: Mapping[str, Any]) -> Path:
    """Write one run's record atomically; returns its path."""
    path = run_file(out, record["key"])
    text = json.dumps(record, indent=1, sort_keys=True, allow_nan=False) + "\n"
    write_files({path: lambda f: f.write(text)})
    return path


def load_stored(out: Path, keys: Iterable[str]) -> Dict[str, Dict[str, Any]]:
    """The stored records of ``keys`` (a file that does not read back as one is ignored: the run
    is computed again)."""
    found: Dict[str, Dict[str, Any]] = {}
    for key in keys:
        path = run_file(out, key)
        try:
            record = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue
        if isinstance(record, dict) and record.get("key") == key and record.get("format") == FORMAT_VERSION:
            found[key] = record
    return found


def judge(campaign: Campaign, record: Mapping[str, Any]) -> Tuple[str, bool, str]:
    """(status, passed, message) of a stored run under the campaign's pass criterion."""
    if record.get("status") != "ok":
        return "error", False, str(record.get("message") or "the run failed")
    metrics = record.get("metrics") or {}
    problems = []
    for metric, bound in campaign.criteria:
        limit = record.get("acceptance") if bound == "acceptance" else bound
        value = metrics.get(metric)
        if value is None or not math.isfinite(value):
            problems.append(f"{metric} is not finite (diverged)")
        elif limit is None or not value <= limit:
            problems.append(f"{metric} = {value:.4g} > {limit if limit is None else round(limit, 6):g}")
    if problems:
        return "failed", False, "; ".join(problems)
    return "passed", True, ""


def columns(campaign: Campaign, planned: Sequence[PlannedRun], records: Mapping[str, Mapping[str, Any]]
            ) -> Dict[str, List[Any]]:
    """The table (module docstring) as ordered columns, one entry per planned run with a record."""
    params = campaign.parameters
    metric_names = list(metric_units())
    cols: Dict[str, List[Any]] = {name: [] for name in (
        ["index", "key", "controller", "grid", "draw", "seed"] + params + ["phi0_deg", "theta0_deg", "psi0_deg",
         "status", "passed", "message"] + metric_names + ["acceptance", "wall_time", "worker"])}
    for run in planned:
        record = records.get(run.key)
        if record is None:
            continue
        status, passed, message = judge(campaign, record)
        metrics = record.get("metrics") or {}
        row = {"index": run.index, "key": run.key, "controller": run.controller, "grid": run.grid,
               "draw": run.draw, "seed": run.seed, "status": status, "passed": passed, "message": message,
               "phi0_deg": run.initial_deg[0], "theta0_deg": run.initial_deg[1], "psi0_deg": run.initial_deg[2],
               "acceptance": record.get("acceptance"), "wall_time": record.get("wall_time"),
               "worker": record.get("worker", "")}
        row.update({p: run.params.get(p) for p in params})
        row.update({m: (math.nan if metrics.get(m) is None else float(metrics[m])) for m in metric_names})
        for name in cols:
            cols[name].append(row.get(name))
    return cols


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    text = str(value)
    if any(c in text for c in ',"\n\r'):
        return '"' + text.replace('"', '""') + '"'
    return text


def csv_text(cols: Mapping[str, Sequence[Any]]) -> str:
    """The table as CSV (header line, then one line per run)."""
    names = list(cols)
    n = len(cols[names[0]]) if names else 0
    lines = [",".join(names)] + [",".join(_cell(cols[c][i]) for c in names) for i in range(n)]
    return "\n".join(lines) + "\n"


def parquet_bytes(cols: Mapping[str, Sequence[Any]]) -> bytes:
    """The table as Parquet (pyarrow; parameter columns keep their type, a mixed one is a string)."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    arrays = {}
    for name, values in cols.items():
        try:
            arrays[name] = pa.array(list(values))
        except (pa.ArrowInvalid, pa.ArrowTypeError):
            arrays[name] = pa.array([None if v is None else str(v) for v in values], type=pa.string())
    sink = io.BytesIO()
    pq.write_table(pa.table(arrays), sink)
    return sink.getvalue()


def table_paths(out: Path) -> Tuple[Path, Path]:
    return Path(out) / f"{TABLE_STEM}.parquet", Path(out) / f"{TABLE_STEM}.csv"


def write_table(out: Path, cols: Mapping[str, Sequence[Any]]) -> Tuple[Path, Path]:
    """``runs.parquet`` and ``runs.csv`` (atomically, together; inside a write group they wait
    for its commit)."""
    parquet, csv = table_paths(out)
    text = csv_text(cols)
    write_files({parquet: parquet_bytes(cols), csv: lambda f: f.write(text)})
    return parquet, csv


def read_parquet(path: Path) -> Dict[str, List[Any]]:
    """A table written by ``write_table`` as columns of Python values."""
    import pyarrow.parquet as pq
    return pq.read_table(path).to_pydict()


def manifest(campaign: Campaign, fmus: Mapping[str, str], planned: int, engine: Optional[str],
             stored_before: int, computed: int, wall: float) -> str:
    """``campaign.json``: the campaign file's text, the FMUs, counts and the engine."""
    return json.dumps({"format": FORMAT_VERSION, "campaign": campaign.name, "source": campaign.source,
                       "scenario": campaign.scenario, "controllers": list(campaign.controllers),
                       "runs_per_grid_point": campaign.runs, "seed": campaign.seed, "planned": planned,
                       "stored_before": stored_before, "computed": computed, "engine": engine,
                       "wall_time": wall, "fmus": dict(fmus), "text": campaign.text,
                       "created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")},
                      indent=1) + "\n"
