"""Shared helpers of the gain studies: one closed-loop run -> metrics, the constraints, a pool.

Metrics of a run (model-and-control.md section 7), with ``e = |vee(log(R_d^T R))|`` from the
controller's ``err_x/y/z`` columns and the rectangle rule over the communication intervals
[t_k, t_k + h], k < steps (the torque ``runner.tau_*_applied`` is held over each interval):

- ``ise = int e^2 dt``, ``itse = int t e^2 dt``, ``ce = int |tau_applied|^2 dt``;
- ``sat``: seconds during which |tau_y_applied| or |tau_z_applied| sat at the limit
  (as ``runner.summary.time_in_saturation``);
- ``ss_mean``, ``ss_max``: mean and max of e over the last 20 % of the run;
- ``win_max``: max of e on the CI windows (Scenario 1: t >= 300 s; Scenario 2: [300, 500] s
  and [800, 1000] s);
- ``peak_cmd``: max |tau_cmd| (the unsaturated command, which shows how far beyond the limit
  the law asks); ``alpha_step``: max |alpha_{k+1} - alpha_k| per sample (rad);
- ``diverged``: non-finite, or saturated more than 10 % of the run, or ss_mean > 1 rad.

The constraints every chosen gain set must meet (the project's CI requirements), per scenario:
finite, ``sat <= 3 s``, ``win_max <= 2 eps + 0.15 rad``.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import os
import sys
import time
from pathlib import Path
from typing import Any, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple

ROOT = Path(__file__).resolve().parents[1]
for _p in (ROOT / "fmu_src", ROOT):
    if str(_p) not in sys.path:
        sys.path.insert(0, str(_p))

import numpy as np  # noqa: E402

from auvtf import closed_loop  # noqa: E402
from auvtf.scenario import paper_scenario  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"

SAT_LIMIT_S = 3.0          # CI: time in saturation per scenario
ERR_MARGIN = 0.15          # CI: win_max <= 2 eps + ERR_MARGIN
WINDOWS = {1: ((300.0, math.inf),), 2: ((300.0, 500.0), (800.0, 1000.0))}

METRIC_KEYS = ("finite", "diverged", "sat", "ise", "itse", "ce", "ss_mean", "ss_max", "win_max",
               "peak_cmd", "alpha_step", "wall")


def scenario(number: int, torque_limit: Optional[float] = None):
    s = paper_scenario(number)
    if torque_limit is not None:
        s = dataclasses.replace(s, torque_limit=torque_limit)
    return s


def metrics_of(columns: Mapping[str, List[float]], number: int, torque_limit: float) -> Dict[str, Any]:
    t = np.asarray(columns["time"])
    e = np.sqrt(sum(np.asarray(columns[f"controller.err_{a}"]) ** 2 for a in "xyz"))
    ay = np.asarray(columns["runner.tau_y_applied"])
    az = np.asarray(columns["runner.tau_z_applied"])
    cy = np.asarray(columns["controller.tau_y_cmd"])
    cz = np.asarray(columns["controller.tau_z_cmd"])
    alpha = np.asarray(columns["controller.alpha"])
    h = float(t[1] - t[0])
    finite = bool(np.all(np.isfinite(e)) and np.all(np.isfinite(cy)) and np.all(np.isfinite(cz)))
    ei, ti = e[:-1], t[:-1]
    sat = float(np.count_nonzero((np.abs(ay[:-1]) >= torque_limit) | (np.abs(az[:-1]) >= torque_limit))) * h
    last = t >= 0.8 * t[-1]
    win = np.zeros_like(t, dtype=bool)
    for lo, hi in WINDOWS[number]:
        win |= (t >= lo) & (t <= hi)
    m = dict(
        finite=finite,
        sat=sat,
        ise=float(np.sum(ei ** 2) * h),
        itse=float(np.sum(ti * ei ** 2) * h),
        ce=float(np.sum(ay[:-1] ** 2 + az[:-1] ** 2) * h),
        ss_mean=float(np.mean(e[last])),
        ss_max=float(np.max(e[last])),
        win_max=float(np.max(e[win])),
        peak_cmd=float(max(np.max(np.abs(cy)), np.max(np.abs(cz)))),
        alpha_step=float(np.max(np.abs(np.diff(alpha)))),
    )
    m["diverged"] = (not finite) or sat > 0.1 * t[-1] or not (m["ss_mean"] <= 1.0)
    return m


def run_one(job: Tuple[str, int, Mapping[str, Any], Optional[float]]) -> Dict[str, Any]:
    """job = (controller, scenario number, controller params, torque limit or None)."""
    controller, number, params, torque_limit = job
    s = scenario(number, torque_limit)
    t0 = time.perf_counter()
    try:
        with np.errstate(all="ignore"):
            cols = closed_loop.simulate(s, controller, dict(params), {})
            m = metrics_of(cols, number, s.torque_limit)
    except (ArithmeticError, ValueError) as exc:   # blow-up inside the models
        m = dict(finite=False, diverged=True, sat=math.nan, ise=math.nan, itse=math.nan, ce=math.nan,
                 ss_mean=math.nan, ss_max=math.nan, win_max=math.nan, peak_cmd=math.nan,
                 alpha_step=math.nan, error=repr(exc))
    m["wall"] = time.perf_counter() - t0
    return m


def meets_constraints(m: Mapping[str, Any], eps: float, sat_limit: float = SAT_LIMIT_S) -> bool:
    return bool(m["finite"] and not m["diverged"] and m["sat"] <= sat_limit
                and m["win_max"] <= 2.0 * eps + ERR_MARGIN)


def _worker_init() -> None:
    # Keep each worker single-threaded (numpy is only used for the metrics).
    os.environ.setdefault("OMP_NUM_THREADS", "1")


class Runner:
    """A Pool(2) that evaluates jobs, prints progress and memoizes identical jobs."""

    def __init__(self, processes: int = 2) -> None:
        import multiprocessing as mp
        self._pool = mp.Pool(processes, initializer=_worker_init)
        self._cache: Dict[Tuple, Dict[str, Any]] = {}
        self.runs = 0
        self.cpu = 0.0
        self.t0 = time.perf_counter()

    @staticmethod
    def key(job) -> Tuple:
        controller, number, params, limit = job
        return (controller, number, tuple(sorted((k, float(v) if isinstance(v, float) else v)
                                                 for k, v in params.items())), limit)

    def map(self, jobs: Sequence, label: str = "") -> List[Dict[str, Any]]:
        todo = []
        for j in jobs:
            k = self.key(j)
            if k not in self._cache and k not in {self.key(x) for x in todo}:
                todo.append(j)
        n = len(todo)
        if n:
            print(f"[{label}] {n} runs ({len(jobs) - n} cached) ...", flush=True)
        t0 = time.perf_counter()
        for i, (j, m) in enumerate(zip(todo, self._pool.imap(run_one, todo, chunksize=1)), 1):
            self._cache[self.key(j)] = m
            self.runs += 1
            self.cpu += m["wall"]
            if i % 20 == 0 or i == n:
                print(f"[{label}] {i}/{n} done, {time.perf_counter() - t0:.0f} s "
                      f"(total {self.runs} runs, {time.perf_counter() - self.t0:.0f} s)", flush=True)
        return [self._cache[self.key(j)] for j in jobs]

    def close(self) -> None:
        self._pool.close()
        self._pool.join()


def write_csv(path: Path, rows: Iterable[Mapping[str, Any]], fields: Optional[Sequence[str]] = None) -> None:
    rows = list(rows)
    if fields is None:
        fields = []
        for r in rows:
            for k in r:
                if k not in fields:
                    fields.append(k)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(fields), extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: fmt(r.get(k, "")) for k in fields})


def fmt(v: Any) -> Any:
    if isinstance(v, (bool, np.bool_)):
        return int(bool(v))
    if isinstance(v, float):
        if not math.isfinite(v):
            return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
        return f"{v:.6g}"
    return v
