"""Performance metrics of a closed-loop run, computed from its result columns (paper Sec. 4.2).

Every function takes the columns of one result (``time``, ``plant.*``, ``controller.*``,
``runner.*`` as in docs/interface.md, "CSV", a mapping of name -> array) and is pure. ``load_columns``
accepts the same mapping or the path of a result CSV.

Time grid and quadrature. Row k holds the samples at t_k (t_0 = 0, last row t_n = stop_time);
``runner.tau_*_applied`` at row k is the torque held over [t_k, t_k+1), the last row's torque lies
beyond the run and is not used.

- CE = int_0^T |tau_applied|^2 dt is computed as the left Riemann sum
  ``sum_{k<n} |tau_k|^2 (t_k+1 - t_k)``. The applied torque *is* piecewise constant on those
  intervals, so the sum is the exact integral (up to floating-point rounding, relative ~1e-15 n).
- ISE = int e^2 dt and ITSE = int t e^2 dt use the composite trapezoid rule on the samples of
  e(t_k), since e(t) is only known at the samples. For f = e^2 (or t e^2) twice differentiable the
  error is ``-(1/12) sum_k h_k^3 f''(xi_k)``, |error| <= T h^2 max|f''| / 12; it is zero when f is
  linear in t (so constant e is exact for ISE and ITSE). ``trapezoid_error_estimate`` evaluates
  the same expression with f'' replaced by second differences of the samples; it is reported
  beside ISE and ITSE.

Attitude error: ``e = |vee(log(R_d^T R))|`` from the *plant's* attitude, and the acceptance bound
``2 abs(eps) + 0.15`` rad: ``runner.cosim.attitude`` (fault recovery is judged by them too), used
here and part of this module's interface. Pointing error: the angle between the body x-axis
``R e1 = (R11, R21, R31)`` and its desired direction ``R_d e1``, ``R_d = Rz(psi_d) Ry(theta_d)``.

Saturation: an interval [t_k, t_k+1) is saturated when an applied torque sits at the limit or
differs from the command it came from (``saturation_mask``; the row delay between command and
applied torque is 0 for Gauss-Seidel results and is inferred from the columns by default).
Steady state: the last 20 % of the run. Settling: see ``settling_time``.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

# The plant's attitude error and the acceptance bound are part of this module's interface too.
from ..cosim.attitude import ACCEPTANCE_MARGIN, Columns, acceptance_bound, attitude_error  # noqa: F401
from ..cosim.attitude import attitude_error_vector, eps_magnitude  # noqa: F401
from ..cosim.attitude import column as _col

ColumnSource = Union[Columns, str, Path]

#: Fraction of the run (its end) over which steady-state error is measured.
STEADY_STATE_FRACTION = 0.2
#: Default settling band: this factor times the steady-state maximum of e.
SETTLING_BAND_FACTOR = 1.05
#: The indicators the paper normalizes (Fig. 5/12).
PAPER_INDICATORS = ("ise", "itse", "ce")


# --------------------------------------------------------------------------- loading

def load_columns(source: ColumnSource) -> Dict[str, np.ndarray]:
    """Columns as float arrays: ``source`` is a columns mapping or the path of a result CSV."""
    if isinstance(source, (str, Path)):
        from ..cosim.results import read_csv
        return read_csv(source)
    return {name: np.asarray(values, dtype=np.float64) for name, values in source.items()}


def load_run_metadata(csv_path: Union[str, Path]) -> Dict[str, Any]:
    """The JSON written beside a result CSV (``<controller>.json``); {} if there is none."""
    path = Path(csv_path).with_suffix(".json")
    if not path.exists():
        return {}
    with open(path, "r", encoding="utf-8") as f:
        return json.load(f)


def torque_limit_from(source: Any) -> float:
    """The torque limit (N m) of a Scenario, a scenario dict, or a run's metadata JSON dict."""
    if hasattr(source, "torque_limit"):
        return float(source.torque_limit)
    if isinstance(source, Mapping):
        if "torque_limit" in source:
            return float(source["torque_limit"])
        if "scenario" in source and isinstance(source["scenario"], Mapping):
            return float(source["scenario"]["torque_limit"])
    raise ValueError("no torque_limit found (expected a Scenario, a scenario dict or a run's JSON)")


# --------------------------------------------------------------------------- errors

def desired_x_axis(theta_d: np.ndarray, psi_d: np.ndarray) -> np.ndarray:
    """R_d e1 for R_d = Rz(psi_d) Ry(theta_d): rows (cos th cos ps, cos th sin ps, -sin th)."""
    th = np.asarray(theta_d, dtype=np.float64)
    ps = np.asarray(psi_d, dtype=np.float64)
    return np.stack([np.cos(th) * np.cos(ps), np.cos(th) * np.sin(ps), -np.sin(th)], axis=-1)


def pointing_error(columns: Columns) -> np.ndarray:
    """Angle (rad) between the body x-axis R e1 and R_d e1, via atan2(|a x b|, a . b).

    atan2 keeps full accuracy near 0 and pi, where acos of the dot product loses half the digits.
    """
    body = np.stack([_col(columns, "plant.R11"), _col(columns, "plant.R21"), _col(columns, "plant.R31")], axis=-1)
    want = desired_x_axis(_col(columns, "runner.theta_d"), _col(columns, "runner.psi_d"))
    cross = np.linalg.norm(np.cross(body, want), axis=-1)
    dot = np.sum(body * want, axis=-1)
    return np.arctan2(cross, dot)


# --------------------------------------------------------------------------- quadrature

def trapezoid(t: np.ndarray, y: np.ndarray) -> float:
    """Composite trapezoid rule of samples y(t_k) (exact for y linear between samples)."""
    t = np.asarray(t, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if t.shape != y.shape or t.ndim != 1:
        raise ValueError("trapezoid: t and y must be 1-D arrays of the same length")
    if t.size < 2:
        return 0.0
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t)))


def trapezoid_error_estimate(t: np.ndarray, y: np.ndarray) -> float:
    """Estimate of |trapezoid error|: (1/12) sum h_k^3 |f''_k| with f'' from second differences.

    The composite trapezoid error is -(1/12) sum_k h_k^3 f''(xi_k); here f'' is replaced by the
    non-uniform second divided difference at each interior sample (shared by its neighbours), and
    absolute values are summed, so cancellation between intervals is not counted on.
    """
    t = np.asarray(t, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if t.size < 3:
        return 0.0
    h = np.diff(t)
    slopes = np.diff(y) / h
    second = 2.0 * np.diff(slopes) / (h[1:] + h[:-1])          # f'' at interior samples
    # Each interval takes the curvature of its nearest interior sample(s).
    curv = np.empty_like(h)
    curv[0] = abs(second[0])
    curv[-1] = abs(second[-1])
    if h.size > 2:
        curv[1:-1] = 0.5 * (np.abs(second[:-1]) + np.abs(second[1:]))
    return float(np.sum(h ** 3 * curv) / 12.0)


def left_riemann(t: np.ndarray, y: np.ndarray) -> float:
    """sum_{k<n} y_k (t_k+1 - t_k): the exact integral of a signal held constant on [t_k, t_k+1)."""
    t = np.asarray(t, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if t.shape != y.shape or t.ndim != 1:
        raise ValueError("left_riemann: t and y must be 1-D arrays of the same length")
    return float(np.sum(y[:-1] * np.diff(t)))


def ise(columns: Columns) -> float:
    """ISE = int_0^T e^2 dt (rad^2 s), trapezoid rule on the samples."""
    e = attitude_error(columns)
    return trapezoid(_col(columns, "time"), e * e)


def itse(columns: Columns) -> float:
    """ITSE = int_0^T t e^2 dt (rad^2 s^2), trapezoid rule on the samples."""
    t = _col(columns, "time")
    e = attitude_error(columns)
    return trapezoid(t, t * e * e)


def applied_torque_sq(columns: Columns) -> np.ndarray:
    """|tau_applied|^2 = tau_y^2 + tau_z^2 per row (N^2 m^2); no roll torque is actuated."""
    ty = _col(columns, "runner.tau_y_applied")
    tz = _col(columns, "runner.tau_z_applied")
    return ty * ty + tz * tz


def control_energy(columns: Columns) -> float:
    """CE = int_0^T |tau_applied|^2 dt (N^2 m^2 s): exact left Riemann sum of the held torque."""
    return left_riemann(_col(columns, "time"), applied_torque_sq(columns))


# --------------------------------------------------------------------------- saturation

def _shifted(cmd: np.ndarray, fill: np.ndarray, lag: int) -> np.ndarray:
    """cmd delayed by ``lag`` rows; the first ``lag`` rows take ``fill`` (no command known)."""
    if lag == 0:
        return cmd
    return np.concatenate([fill[:lag], cmd[:-lag]])


def command_lag_of(columns: Columns, limit: float, max_lag: int = 3, dtau_tol: float = 1e-9) -> int:
    """Rows between a command and the applied torque it became: the smallest lag L with
    ``tau_applied_k == sat(tau_cmd_k-L)`` (within ``dtau_tol``) on every row k >= L.

    0 for the Gauss-Seidel master; the Jacobi master delays commands (by 2 rows when the
    saturation is an FMU of its own). Raises ValueError if no lag up to ``max_lag`` explains
    the columns, i.e. the applied torque is not the saturated command at all.
    """
    ay = _col(columns, "runner.tau_y_applied")
    az = _col(columns, "runner.tau_z_applied")
    cy = np.clip(_col(columns, "controller.tau_y_cmd"), -limit, limit)
    cz = np.clip(_col(columns, "controller.tau_z_cmd"), -limit, limit)
    for lag in range(0, min(max_lag, ay.size - 1) + 1):
        n = ay.size - lag
        if (np.all(np.abs(ay[lag:] - cy[:n]) <= dtau_tol) and np.all(np.abs(az[lag:] - cz[:n]) <= dtau_tol)):
            return lag
    raise ValueError(f"the applied torques are not the saturated commands delayed by 0..{max_lag} rows "
                     f"(limit {limit!r} N m)")


def saturation_mask(columns: Columns, limit: float, command_lag: Optional[int] = None,
                    rtol: float = 1e-12, dtau_tol: float = 1e-9) -> np.ndarray:
    """Per interval [t_k, t_k+1) (k < n): True where the actuators saturate.

    An interval counts when ``|tau_applied| >= limit (1 - rtol)`` on either axis, or when the
    applied torque differs from the command it came from by more than ``dtau_tol``.
    ``command_lag`` says which command row produced the applied torque of row k (row k - lag):
    0 for Gauss-Seidel (applied_k = sat(cmd_k)), more for a Jacobi master; None infers it with
    ``command_lag_of``. Rows before the lag have no recorded command and are judged by the
    limit alone. With exact clipping the two criteria agree; both are checked so that a result
    whose command and applied torque disagree without touching the limit is still flagged.
    """
    if limit <= 0.0 or not math.isfinite(limit):
        raise ValueError(f"torque limit {limit!r}: must be finite and > 0")
    if command_lag is None:
        command_lag = command_lag_of(columns, limit, dtau_tol=dtau_tol)
    if command_lag < 0:
        raise ValueError(f"command_lag {command_lag!r}: must be >= 0")
    ay = _col(columns, "runner.tau_y_applied")
    az = _col(columns, "runner.tau_z_applied")
    bound = limit * (1.0 - rtol)
    mask = (np.abs(ay) >= bound) | (np.abs(az) >= bound)
    cy = _shifted(_col(columns, "controller.tau_y_cmd"), ay, command_lag)
    cz = _shifted(_col(columns, "controller.tau_z_cmd"), az, command_lag)
    mask |= (np.abs(ay - cy) > dtau_tol) | (np.abs(az - cz) > dtau_tol)
    return mask[:-1]


def saturation_episodes(columns: Columns, limit: float,
                        command_lag: Optional[int] = None) -> List[Tuple[float, float]]:
    """Maximal runs of saturated intervals as (start, end) times (s)."""
    t = _col(columns, "time")
    mask = saturation_mask(columns, limit, command_lag)
    episodes: List[Tuple[float, float]] = []
    k = 0
    n = mask.size
    while k < n:
        if mask[k]:
            j = k
            while j + 1 < n and mask[j + 1]:
                j += 1
            episodes.append((float(t[k]), float(t[j + 1])))
            k = j + 1
        else:
            k += 1
    return episodes


def time_in_saturation(columns: Columns, limit: float, command_lag: Optional[int] = None) -> float:
    """Total length (s) of the intervals [t_k, t_k+1) in which the actuators saturate."""
    t = _col(columns, "time")
    mask = saturation_mask(columns, limit, command_lag)
    return float(np.sum(np.diff(t)[mask]))


# --------------------------------------------------------------------------- steady state, settling

def steady_state_window(t: np.ndarray, fraction: float = STEADY_STATE_FRACTION) -> np.ndarray:
    """Boolean mask of the samples in the last ``fraction`` of the run: t_k >= t_n - fraction (t_n - t_0).

    A relative slack of 1e-9 of the duration absorbs rounding of t_k = k h, so on a uniform grid
    of n steps the window holds exactly the last round(fraction n) intervals.
    """
    t = np.asarray(t, dtype=np.float64)
    if not 0.0 < fraction <= 1.0:
        raise ValueError(f"steady-state fraction {fraction!r}: must be in (0, 1]")
    duration = t[-1] - t[0]
    start = t[-1] - fraction * duration
    return t >= start - 1e-9 * duration


def steady_state_error(t: np.ndarray, e: np.ndarray,
                       fraction: float = STEADY_STATE_FRACTION) -> Tuple[float, float, float]:
    """(time-average, maximum, window start) of e over the last ``fraction`` of the run.

    The average is the trapezoid integral over the window divided by its length (a time average,
    not a sample mean, so it does not depend on the sampling).
    """
    t = np.asarray(t, dtype=np.float64)
    e = np.asarray(e, dtype=np.float64)
    w = steady_state_window(t, fraction)
    tw, ew = t[w], e[w]
    length = tw[-1] - tw[0]
    mean = trapezoid(tw, ew) / length if length > 0.0 else float(ew[-1])
    return float(mean), float(np.max(ew)), float(tw[0])


def settling_time(t: np.ndarray, e: np.ndarray, band: float, start: float = 0.0) -> float:
    """Time (s, counted from ``start``) after which e stays within ``band`` up to the end.

    Precisely: the smallest sample time t_s >= start with e(t_k) <= band for every t_k >= t_s,
    minus ``start``; 0 if e never leaves the band after ``start``; NaN if e ends outside it.
    Resolution is the sampling step (the crossing is not interpolated).
    """
    t = np.asarray(t, dtype=np.float64)
    e = np.asarray(e, dtype=np.float64)
    sel = t >= start
    ts, es = t[sel], e[sel]
    if ts.size == 0:
        raise ValueError(f"settling_time: no samples at or after start = {start!r}")
    outside = np.nonzero(es > band)[0]
    if outside.size == 0:
        return 0.0
    last = outside[-1]
    if last == es.size - 1:
        return math.nan
    return float(ts[last + 1] - start)


def setpoint_changes(columns: Columns) -> List[float]:
    """Times t_k at which (theta_d, psi_d) differs from the previous row's (first new sample)."""
    t = _col(columns, "time")
    th = _col(columns, "runner.theta_d")
    ps = _col(columns, "runner.psi_d")
    idx = np.nonzero((np.diff(th) != 0.0) | (np.diff(ps) != 0.0))[0] + 1
    return [float(t[i]) for i in idx]


# --------------------------------------------------------------------------- all metrics of a run

def _metric(default: float, unit: str, description: str) -> Any:
    return field(default=default, metadata={"unit": unit, "description": description})


@dataclass(frozen=True)
class RunMetrics:
    """The measured indicators of one run (field metadata: unit and description)."""

    ise: float = _metric(math.nan, "rad^2.s", "ISE = int e^2 dt (trapezoid)")
    itse: float = _metric(math.nan, "rad^2.s^2", "ITSE = int t e^2 dt (trapezoid)")
    ce: float = _metric(math.nan, "N^2.m^2.s", "CE = int |tau_applied|^2 dt (exact, held torque)")
    ise_quad_err: float = _metric(math.nan, "rad^2.s", "estimated |trapezoid error| of ISE")
    itse_quad_err: float = _metric(math.nan, "rad^2.s^2", "estimated |trapezoid error| of ITSE")
    time_in_saturation: float = _metric(math.nan, "s", "total time with a torque at the limit")
    first_saturation: float = _metric(math.nan, "s", "length of the first saturation episode (0 if none)")
    saturation_episodes: float = _metric(math.nan, "1", "number of saturation episodes")
    ss_error_mean: float = _metric(math.nan, "rad", "time-average of e over the last 20 % of the run")
    ss_error_max: float = _metric(math.nan, "rad", "maximum of e over the last 20 % of the run")
    ss_pointing_mean: float = _metric(math.nan, "rad", "time-average pointing error, last 20 %")
    ss_pointing_max: float = _metric(math.nan, "rad", "maximum pointing error, last 20 %")
    final_error: float = _metric(math.nan, "rad", "e at the last sample")
    settling_time: float = _metric(math.nan, "s", "time after the last setpoint change until e stays in the band")
    settling_band: float = _metric(math.nan, "rad", "settling band (1.05 x steady-state max unless given)")
    max_tau_y: float = _metric(math.nan, "N.m", "max |tau_y_applied|")
    max_tau_z: float = _metric(math.nan, "N.m", "max |tau_z_applied|")
    max_tau_cmd: float = _metric(math.nan, "N.m", "max |tau_cmd| over both axes (unsaturated command)")

    def as_dict(self) -> Dict[str, float]:
        """Metric name -> value (the shape ``normalize`` and the tables take)."""
        return {k: float(v) for k, v in asdict(self).items()}


def metric_units() -> Dict[str, str]:
    """Unit of every RunMetrics field."""
    return {f.name: f.metadata["unit"] for f in fields(RunMetrics)}


def metric_descriptions() -> Dict[str, str]:
    """Description of every RunMetrics field."""
    return {f.name: f.metadata["description"] for f in fields(RunMetrics)}


def compute_metrics(source: ColumnSource, limit: Optional[float] = None, command_lag: Optional[int] = None,
                    fraction: float = STEADY_STATE_FRACTION, band: Optional[float] = None,
                    band_factor: float = SETTLING_BAND_FACTOR) -> RunMetrics:
    """All indicators of one run.

    ``limit`` (N m) defaults to the torque limit in the JSON beside a CSV ``source``;
    ``command_lag`` (see ``saturation_mask``) is inferred from the columns if None. The
    settling time is counted from the last setpoint change (0 if there is none) with the band
    ``band`` or, if None, ``band_factor`` times the steady-state maximum of e.
    """
    if limit is None:
        if not isinstance(source, (str, Path)):
            raise ValueError("compute_metrics: give the torque limit for in-memory columns")
        limit = torque_limit_from(load_run_metadata(source))
    cols = load_columns(source)
    t = _col(cols, "time")
    e = attitude_error(cols)
    pe = pointing_error(cols)
    e2 = e * e
    ss_mean, ss_max, _ = steady_state_error(t, e, fraction)
    ps_mean, ps_max, _ = steady_state_error(t, pe, fraction)
    changes = setpoint_changes(cols)
    start = changes[-1] if changes else float(t[0])
    settle_band = band if band is not None else band_factor * ss_max
    lag = command_lag if command_lag is not None else command_lag_of(cols, limit)
    episodes = saturation_episodes(cols, limit, lag)
    cmd = np.concatenate([np.abs(_col(cols, "controller.tau_y_cmd")), np.abs(_col(cols, "controller.tau_z_cmd"))])
    return RunMetrics(
        ise=trapezoid(t, e2), itse=trapezoid(t, t * e2), ce=control_energy(cols),
        ise_quad_err=trapezoid_error_estimate(t, e2), itse_quad_err=trapezoid_error_estimate(t, t * e2),
        time_in_saturation=time_in_saturation(cols, limit, lag),
        first_saturation=(episodes[0][1] - episodes[0][0]) if episodes else 0.0,
        saturation_episodes=float(len(episodes)),
        ss_error_mean=ss_mean, ss_error_max=ss_max, ss_pointing_mean=ps_mean, ss_pointing_max=ps_max,
        final_error=float(e[-1]),
        settling_time=settling_time(t, e, settle_band, start), settling_band=float(settle_band),
        max_tau_y=float(np.max(np.abs(_col(cols, "runner.tau_y_applied")))),
        max_tau_z=float(np.max(np.abs(_col(cols, "runner.tau_z_applied")))),
        max_tau_cmd=float(np.max(cmd)))


# --------------------------------------------------------------------------- normalization

def normalize(per_controller: Mapping[str, Mapping[str, float]],
              metrics: Optional[Sequence[str]] = None) -> Dict[str, Dict[str, float]]:
    """J_i / sum_j J_j per metric over the controllers (paper Fig. 5/12).

    ``metrics`` defaults to those present for every controller. A metric whose sum is zero or
    not finite, or that has a negative value, normalizes to NaN for every controller (the ratio
    is meaningless there).
    """
    names = list(per_controller)
    if not names:
        return {}
    if metrics is None:
        common = set.intersection(*(set(per_controller[n]) for n in names))
        metrics = [m for m in per_controller[names[0]] if m in common]
    out: Dict[str, Dict[str, float]] = {n: {} for n in names}
    for m in metrics:
        values = np.array([float(per_controller[n][m]) for n in names])
        total = float(np.sum(values))
        ok = np.all(np.isfinite(values)) and np.all(values >= 0.0) and total > 0.0
        for n, v in zip(names, values):
            out[n][m] = float(v / total) if ok else math.nan
    return out


# --------------------------------------------------------------------------- tables

Table = Tuple[List[str], List[List[Any]]]


def metrics_table(per_scenario: Mapping[str, Mapping[str, Mapping[str, float]]],
                  normalized: Optional[Mapping[str, Mapping[str, Mapping[str, float]]]] = None) -> Table:
    """(header, rows): one row per (scenario, controller), raw metrics then ``norm_<metric>``."""
    metric_names: List[str] = []
    norm_names: List[str] = []
    for per_ctrl in per_scenario.values():
        for vals in per_ctrl.values():
            metric_names += [m for m in vals if m not in metric_names]
    if normalized:
        for per_ctrl in normalized.values():
            for vals in per_ctrl.values():
                norm_names += [m for m in vals if m not in norm_names]
    header = ["scenario", "controller"] + metric_names + [f"norm_{m}" for m in norm_names]
    rows: List[List[Any]] = []
    for scen, per_ctrl in per_scenario.items():
        for ctrl, vals in per_ctrl.items():
            row: List[Any] = [scen, ctrl] + [float(vals.get(m, math.nan)) for m in metric_names]
            nvals = (normalized or {}).get(scen, {}).get(ctrl, {})
            row += [float(nvals.get(m, math.nan)) for m in norm_names]
            rows.append(row)
    return header, rows


def _csv_cell(value: Any) -> str:
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ("nan" if math.isnan(value) else repr(value))
    text = str(value)
    if any(c in text for c in ',"\n'):
        text = '"' + text.replace('"', '""') + '"'
    return text


def metrics_csv_text(table: Table) -> str:
    """The CSV text of a metrics table (floats with repr: exact round trip)."""
    header, rows = table
    lines = [",".join(_csv_cell(h) for h in header)]
    lines += [",".join(_csv_cell(v) for v in row) for row in rows]
    return "\n".join(lines) + "\n"


def _json_safe(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, Mapping):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    return value


def metrics_json_document(per_scenario: Mapping[str, Mapping[str, Mapping[str, float]]],
                          normalized: Optional[Mapping[str, Mapping[str, Mapping[str, float]]]] = None,
                          extra: Optional[Mapping[str, Any]] = None) -> Dict[str, Any]:
    """The metrics.json document: raw and normalized metrics, units and definitions (NaN -> null)."""
    doc: Dict[str, Any] = {
        "units": metric_units(),
        "definitions": metric_descriptions(),
        "quadrature": {
            "ise": "composite trapezoid on the samples; error -(1/12) sum h^3 f''(xi), zero for f linear",
            "itse": "composite trapezoid on the samples of t e^2; same error term",
            "ce": "left Riemann sum over [t_k, t_k+1): exact for the held (zero-order-hold) torque",
        },
        "steady_state_fraction": STEADY_STATE_FRACTION,
        "metrics": per_scenario,
        "normalized": normalized or {},
    }
    if extra:
        doc.update(extra)
    return _json_safe(doc)


def write_metrics_files(out_dir: Union[str, Path],
                        per_scenario: Mapping[str, Mapping[str, Mapping[str, float]]],
                        normalized: Optional[Mapping[str, Mapping[str, Mapping[str, float]]]] = None,
                        extra: Optional[Mapping[str, Any]] = None) -> Tuple[Path, Path]:
    """Write ``metrics.csv`` and ``metrics.json`` in ``out_dir`` atomically; returns their paths."""
    from ..cosim.results import write_files
    out = Path(out_dir)
    csv_text = metrics_csv_text(metrics_table(per_scenario, normalized))
    json_text = json.dumps(metrics_json_document(per_scenario, normalized, extra), indent=2,
                           allow_nan=False) + "\n"
    csv_path, json_path = out / "metrics.csv", out / "metrics.json"
    writers: Dict[Path, Any] = {csv_path: lambda f: f.write(csv_text),
                                json_path: lambda f: f.write(json_text)}
    write_files(writers)
    return csv_path, json_path
