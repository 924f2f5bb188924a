"""Shared helpers of the gain studies: one closed-loop run -> metrics, the constraints, the runner.

Runs go through the FMUs on the campaign engine (``runner.campaign.engine``, the engine of
``python -m runner campaign``): ``Runner`` starts a local Dask cluster, ships the FMUs to its
workers and runs each job as one co-simulation with the runner's master, which is bit for bit
the in-process ``auvtf.closed_loop.simulate`` (``tests/test_closed_loop_fmu.py``;
``tests/test_campaign_studies.py`` checks it for the studies' jobs); the metrics below are
computed from the returned columns.

Metrics of a run (docs/model.md, "The metrics") come from the PLANT's state, not from the
controller's ``err_*`` outputs (with the delay predictor on, those describe the predicted state):
``e = angle(R_d^T R)``, R from the ``plant.R11..R33`` columns and R_d = Rz(psi_d) Ry(theta_d) from
``runner.theta_d`` / ``runner.psi_d`` (``auvtf.so3.desired_attitude``, vectorized). Rectangle rule
over the communication intervals [t_k, t_k + h], k < steps (the torque ``runner.tau_*_applied``
is held over each interval):

- ``ise = int e^2 dt``, ``itse = int t e^2 dt``, ``ce = int |tau_applied|^2 dt``;
- ``sat``: seconds during which |tau_y_applied| or |tau_z_applied| sat at the limit
  (as ``runner.study.summary.time_in_saturation``); reported, not a constraint;
- ``ss_mean``, ``ss_max``: mean and max of e over the last 20 % of the run;
- ``win_max``: max of e on the CI windows (Scenario 1: t >= 300 s; Scenario 2: [300, 500] s
  and [800, 1000] s);
- ``peak_cmd``: max |tau_cmd| (the unsaturated command, which shows how far beyond the limit
  the law asks); ``alpha_step``: max |alpha_{k+1} - alpha_k| per sample (rad);
- ``rate_max``: max |q| or |r| of the plant (rad/s): how close the slew gets to the rate the
  torque limit can hold against the damping;
- ``diverged``: non-finite, or saturated more than 10 % of the run, or ss_mean > 1 rad.

The constraints every chosen gain set must meet (the project's CI requirements), per scenario:
finite, not diverged, ``win_max <= 2 abs(eps) + 0.15 rad``.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import subprocess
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
from auvtf.registry import controller_spec  # noqa: E402
from auvtf.scenario import paper_scenario  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"


def git_commit() -> str:
    """The repository's HEAD (short hash) that a result file records, or 'unknown'."""
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True,
                              check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"

ERR_MARGIN = 0.15          # CI: win_max <= 2 abs(eps) + ERR_MARGIN
DIVERGED_SAT_FRACTION = 0.1   # "diverged": saturated more than this fraction of the run
DIVERGED_SS_MEAN = 1.0        # "diverged": steady-state mean error above this (rad)
ALGORITHMS = ("gauss-seidel", "jacobi")
WINDOWS = {1: ((300.0, math.inf),), 2: ((300.0, 500.0), (800.0, 1000.0))}

METRIC_KEYS = ("finite", "diverged", "sat", "ise", "itse", "ce", "ss_mean", "ss_max", "win_max",
               "peak_cmd", "alpha_step", "rate_max", "wall")

#: The gains the gain sweep varies per controller; with eps, eps_sign and rate_filter_time they are
#: the columns of parameters in ``results/sweep_<controller>.csv`` (``param_names``).
SWEPT_GAINS: Dict[str, Tuple[str, ...]] = {
    "proposed": ("k1", "k3", "A1", "B", "Gamma", "beta", "K_lam"),
    "comparison1": ("K1_rates", "K1_alpha", "K2_y", "K2_z"),
    "comparison2": ("K1_rates", "K1_alpha", "K_w", "L", "K_chi"),
}


def param_names(controller: str) -> List[str]:
    """The parameters the gain sweep chooses for ``controller``."""
    return ["eps", "eps_sign"] + list(SWEPT_GAINS[controller]) + ["rate_filter_time"]


def defaults(controller: str) -> Dict[str, Any]:
    """The current defaults of the controller's parameter dataclass, for the swept parameters."""
    d = controller_spec(controller).params()
    return {g: getattr(d, g) for g in param_names(controller)}


def _parse(value: str, like: Any) -> Any:
    if isinstance(like, str):
        return value
    if isinstance(like, int) and not isinstance(like, bool):
        return int(float(value))
    return float(value)


def chosen_from_results(controller: str = "proposed") -> Dict[str, Any]:
    """The chosen gain set of a previous sweep (results/sweep_<controller>.csv, row with chosen = 1)."""
    path = RESULTS / f"sweep_{controller}.csv"
    like = defaults(controller)
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            if row.get("chosen") == "1":
                return {g: _parse(row[g], like[g]) for g in param_names(controller) if row.get(g, "") != ""}
    raise RuntimeError(f"no chosen row in {path}: run studies/gain_sweep.py first")


def scenario(number: int, torque_limit: Optional[float] = None):
    s = paper_scenario(number)
    if torque_limit is not None:
        s = dataclasses.replace(s, torque_limit=torque_limit)
    return s


def attitude_error(columns: Mapping[str, Sequence[float]]) -> np.ndarray:
    """e_k = angle(R_d^T R) per row, R from the plant's columns, R_d = Rz(psi_d) Ry(theta_d)
    (``auvtf.so3.desired_attitude``) from the runner's setpoint columns; vectorized.

    The angle is atan2(|skew part|, (trace - 1) / 2) of R_e = R_d^T R, the norm of
    vee(log(R_e)) (``auvtf.so3.log``), accurate near 0 and near pi.
    """
    r = np.stack([np.asarray(columns[f"plant.R{i}{j}"], dtype=float) for i in (1, 2, 3) for j in (1, 2, 3)],
                 axis=1).reshape(-1, 3, 3)
    th = np.asarray(columns["runner.theta_d"], dtype=float)
    ps = np.asarray(columns["runner.psi_d"], dtype=float)
    ct, st, cp, sp = np.cos(th), np.sin(th), np.cos(ps), np.sin(ps)
    zero = np.zeros_like(th)
    rd = np.stack([cp * ct, -sp, cp * st, sp * ct, cp, sp * st, -st, zero, ct], axis=1).reshape(-1, 3, 3)
    re = np.einsum("nki,nkj->nij", rd, r)            # R_d^T R
    wx = 0.5 * (re[:, 2, 1] - re[:, 1, 2])
    wy = 0.5 * (re[:, 0, 2] - re[:, 2, 0])
    wz = 0.5 * (re[:, 1, 0] - re[:, 0, 1])
    c = 0.5 * (re[:, 0, 0] + re[:, 1, 1] + re[:, 2, 2] - 1.0)
    return np.arctan2(np.sqrt(wx * wx + wy * wy + wz * wz), c)


def metrics_of(columns: Mapping[str, List[float]], number: int, torque_limit: float) -> Dict[str, Any]:
    t = np.asarray(columns["time"])
    e = attitude_error(columns)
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
        rate_max=float(max(np.max(np.abs(columns["plant.omega_y"])), np.max(np.abs(columns["plant.omega_z"])))),
    )
    m["diverged"] = ((not finite) or sat > DIVERGED_SAT_FRACTION * t[-1]
                     or not (m["ss_mean"] <= DIVERGED_SS_MEAN))
    return m


def _failed(message: str) -> Dict[str, Any]:
    """The metrics of a run that blew up (inside the models, or an FMU rejected a step)."""
    return dict(finite=False, diverged=True, sat=math.nan, ise=math.nan, itse=math.nan, ce=math.nan,
                ss_mean=math.nan, ss_max=math.nan, win_max=math.nan, peak_cmd=math.nan,
                alpha_step=math.nan, rate_max=math.nan, error=message)


def run_one(job: Sequence[Any]) -> Dict[str, Any]:
    """job = (controller, scenario number, controller params, torque limit or None[, algorithm]);
    the algorithm defaults to Gauss-Seidel. In process (``auvtf.closed_loop.simulate``): the
    reference the engine's runs are checked against."""
    controller, number, params, torque_limit = job[:4]
    algorithm = job[4] if len(job) > 4 else "gauss-seidel"
    s = scenario(number, torque_limit)
    t0 = time.perf_counter()
    try:
        with np.errstate(all="ignore"):
            cols = closed_loop.simulate(s, controller, dict(params), {}, algorithm=algorithm)
            m = metrics_of(cols, number, s.torque_limit)
    except (ArithmeticError, ValueError) as exc:   # blow-up inside the models
        m = _failed(repr(exc))
    m["wall"] = time.perf_counter() - t0
    return m


def meets_constraints(m: Mapping[str, Any], eps: float) -> bool:
    """The CI requirements on one run: finite, not diverged, CI-window error <= 2 abs(eps) + 0.15.
    Time in saturation is not a constraint (it is reported; > 10 % of the run counts as diverged)."""
    return bool(m["finite"] and not m["diverged"] and m["win_max"] <= 2.0 * abs(eps) + ERR_MARGIN)


def job_key(job: Sequence[Any]) -> Tuple:
    """What identifies a job (identical jobs are run once)."""
    controller, number, params, limit = job[:4]
    algorithm = job[4] if len(job) > 4 else "gauss-seidel"
    return (controller, number, tuple(sorted((k, float(v) if isinstance(v, float) else v)
                                             for k, v in params.items())), limit, algorithm)


def job_task(job: Sequence[Any]) -> Any:
    """The engine's task of a job (a content key, the scenario, the gains; columns returned)."""
    import hashlib

    from runner.campaign.engine import RunTask
    controller, number, params, torque_limit = job[:4]
    algorithm = job[4] if len(job) > 4 else "gauss-seidel"
    key = hashlib.sha256(repr(job_key(job)).encode("utf-8")).hexdigest()
    return RunTask(key, scenario(number, torque_limit), controller, dict(params), {}, algorithm, columns=True)


def measure(job: Sequence[Any], outcome: Mapping[str, Any]) -> Dict[str, Any]:
    """The study's metrics of a job from the engine's outcome (the run's columns)."""
    number, torque_limit = job[1], job[3]
    if outcome.get("status") != "ok":
        m = _failed(str(outcome.get("message", "")))
    else:
        cols = {name: outcome["data"][:, i] for i, name in enumerate(outcome["names"])}
        with np.errstate(all="ignore"):
            m = metrics_of(cols, number, scenario(number, torque_limit).torque_limit)
    m["wall"] = float(outcome.get("task_time") or 0.0)
    return m


class Runner:
    """The campaign engine with ``processes`` workers: evaluates jobs, prints progress and
    memoizes identical jobs."""

    def __init__(self, processes: int = 2) -> None:
        from auvtf.registry import CONTROLLERS
        from runner.campaign.engine import Engine
        from runner.cosim.fmus import build_fmus, default_fmu_dir
        from runner.cosim.master import PLANT_MODEL
        build_fmus(default_fmu_dir(), log=None)
        self._engine = Engine.local(processes)
        self._engine.ship(default_fmu_dir(), [PLANT_MODEL] + [c.fmu_name for c in CONTROLLERS.values()])
        self._cache: Dict[Tuple, Dict[str, Any]] = {}
        self.runs = 0
        self.cpu = 0.0
        self.t0 = time.perf_counter()

    @staticmethod
    def key(job) -> Tuple:
        return job_key(job)

    def map(self, jobs: Sequence, label: str = "") -> List[Dict[str, Any]]:
        todo, queued = [], set()
        for j in jobs:
            k = self.key(j)
            if k not in self._cache and k not in queued:
                todo.append(j)
                queued.add(k)
        n = len(todo)
        if n:
            print(f"[{label}] {n} runs ({len(jobs) - n} cached) ...", flush=True)
        t0 = time.perf_counter()
        tasks = [job_task(j) for j in todo]
        outcomes: Dict[str, Mapping[str, Any]] = {}

        def arrived(task: Any, outcome: Mapping[str, Any]) -> None:
            outcomes[task.key] = outcome
            i = len(outcomes)
            if i % 20 == 0 or i == n:
                print(f"[{label}] {i}/{n} done, {time.perf_counter() - t0:.0f} s "
                      f"(total {self.runs + i} runs, {time.perf_counter() - self.t0:.0f} s)", flush=True)

        if tasks:
            self._engine.run(tasks, arrived)
        for j, t in zip(todo, tasks):
            m = measure(j, outcomes[t.key])
            self._cache[self.key(j)] = m
            self.runs += 1
            self.cpu += m["wall"]
        return [self._cache[self.key(j)] for j in jobs]

    def close(self) -> None:
        self._engine.close()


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
