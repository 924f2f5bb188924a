"""Fault injection between the FMUs (the runner's signals) and the recovery analysis of a run.

A scenario lists faults as ``[[fault]]`` tables (schema below). The master applies them between
the FMUs, so the FMUs themselves are never changed: sensor faults alter what the controller
receives (the ``plant.*`` columns stay the true plant outputs), actuator faults alter the torque
the plant gets (recorded as ``runner.tau_*_applied`` and fed back to the controller as the torque
actually applied), disturbance faults add to ``runner.tau_d_*``. A faulted run has one extra
column, ``runner.fault_active``: bit i set while fault i (file order, from 0) is active.

Schema (angles in degrees as the key names say, everything else SI)::

    [[fault]]
    kind = "sensor_dropout"   # see KINDS
    start = 300.0             # s, required, 0 <= start < stop_time
    duration = 20.0           # s, optional (> 0); default: until the end of the run
    signals = "all"           # sensor_dropout, sensor_nan: "all" (default), "attitude" or "rates"

    kind = "sensor_noise":   attitude_std_deg = 0.1, omega_std_deg_s = 0.05 (>= 0), seed = 0
    kind = "sensor_bias":    attitude_bias_deg = [0, 1, 0] (rotation vector, body axes),
                             omega_bias_deg_s = [0, 0.05, 0]
    kind = "actuator_stuck": axis = "pitch" | "yaw" | "both"; value = 5.0 (N.m, optional:
                             default the torque applied over the interval before the fault)
    kind = "actuator_rate_limit": axis = ...; rate = 2.0 (N.m/s, > 0)
    kind = "torque_limit":   limit = 5.0 (N.m, > 0; the smaller of it and the scenario's applies)
    kind = "disturbance_step": torque = [0, 2, 0] (N.m, roll/pitch/yaw, added)
    kind = "sensor_nan":     the measurement becomes NaN: the controller FMU rejects the step and
                             the run ends with a partial result (the error path, on purpose)

Timing: a fault is active at the communication points t_k = k h with start <= t_k < start +
duration, evaluated on the step index (k from ceil(start / h), times within 1e-9 h of a grid
point count as on it), so Gauss-Seidel and Jacobi runs see the same windows.

Per communication point the master does, in this order: sensor faults in file order on the plant
outputs R, omega (bias: R exp(b), omega + b; noise: R exp(n), omega + m with n, m ~ N(0, std^2)
per axis, drawn from ``random.Random(seed)``: 3 ``gauss(0, 1)`` for the attitude if its std > 0,
then 3 for the rates if theirs > 0, at every active point; dropout: the selected signals are held
at what the controller received at the point before the dropout started); the controller steps;
saturation at the effective limit (``Scenario.saturate`` itself when no torque_limit fault is
active); actuator faults in file order (stuck: the value; rate limit: at most rate * h away from
the torque applied over the previous interval, 0 before the first); disturbance steps added.

Recovery (``recovery``): the attitude error is the true one, ``|log(R_d^T R)|`` from the plant's R
and the setpoint (a sensor fault can hide it from the controller). The loop has recovered from a
fault at the first t >= the end of the fault (its start, for a fault that lasts to the end) from
which the error stays within the normal bound ``2 abs(eps) + 0.15`` rad
(``runner.cosim.attitude.acceptance_bound``; eps: the controller's parameter) for
RECOVERY_WINDOW = 30 s; a run that ends earlier has not recovered.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from auvtf import so3
from auvtf.scenario import Scenario

from ..common.errors import UsageError
from ..common.times import format_time
from .attitude import acceptance_bound, attitude_error

KINDS = ("sensor_dropout", "sensor_noise", "sensor_bias", "sensor_nan", "actuator_stuck",
         "actuator_rate_limit", "torque_limit", "disturbance_step")
SENSOR_KINDS = ("sensor_dropout", "sensor_noise", "sensor_bias", "sensor_nan")
ACTUATOR_KINDS = ("actuator_stuck", "actuator_rate_limit")
SIGNALS = ("all", "attitude", "rates")
AXES = ("pitch", "yaw", "both")
#: Seconds the error must stay within the bound to count as recovered.
RECOVERY_WINDOW = 30.0
#: ``runner.fault_active`` is a bitmask in a double: at most this many faults.
MAX_FAULTS = 32
FAULT_COLUMN = "runner.fault_active"

_COMMON_KEYS = ("kind", "start", "duration")
_KEYS: Dict[str, Tuple[str, ...]] = {
    "sensor_dropout": ("signals",),
    "sensor_nan": ("signals",),
    "sensor_noise": ("attitude_std_deg", "omega_std_deg_s", "seed"),
    "sensor_bias": ("attitude_bias_deg", "omega_bias_deg_s"),
    "actuator_stuck": ("axis", "value"),
    "actuator_rate_limit": ("axis", "rate"),
    "torque_limit": ("limit",),
    "disturbance_step": ("torque",),
}
_REQUIRED: Dict[str, Tuple[str, ...]] = {"actuator_stuck": ("axis",), "actuator_rate_limit": ("axis", "rate"),
                                         "torque_limit": ("limit",), "disturbance_step": ("torque",)}
#: Every key of a ``[[fault]]`` table as the scenario template shows it (``runner.cosim.scenarios
#: .template``): unit, an example value, its default ("required" where a kind needs it) and what it does.
KEY_DOCS: Dict[str, Tuple[str, Any, str, str]] = {
    "kind": ("", "sensor_dropout", "required", "one of " + " | ".join(KINDS)),
    "start": ("s", 300.0, "required", "start of the window, 0 <= start < stop_time"),
    "duration": ("s", 20.0, "to the end of the run", "length of the window, > 0"),
    "signals": ("", "all", "all", "sensor_dropout, sensor_nan: " + " | ".join(SIGNALS)),
    "attitude_std_deg": ("deg", 0.1, "0", "sensor_noise: attitude noise std, >= 0 (rotation vector, body axes)"),
    "omega_std_deg_s": ("deg/s", 0.05, "0", "sensor_noise: rate noise std, >= 0"),
    "seed": ("", 0, "0", "sensor_noise: seed of the noise (random.Random), >= 0"),
    "attitude_bias_deg": ("deg", [0.0, 1.0, 0.0], "[0, 0, 0]", "sensor_bias: attitude bias (rotation vector, body axes)"),
    "omega_bias_deg_s": ("deg/s", [0.0, 0.05, 0.0], "[0, 0, 0]", "sensor_bias: rate bias"),
    "axis": ("", "pitch", "both (required for the actuator kinds)", "actuator_stuck, actuator_rate_limit: "
             + " | ".join(AXES)),
    "value": ("N.m", 5.0, "the torque applied over the interval before the fault", "actuator_stuck: the stuck torque"),
    "rate": ("N.m/s", 2.0, "required", "actuator_rate_limit: largest rate of change, > 0"),
    "limit": ("N.m", 5.0, "required", "torque_limit: the reduced limit, > 0 (the smaller one applies)"),
    "torque": ("N.m", [0.0, 2.0, 0.0], "required", "disturbance_step: torque added, [roll, pitch, yaw]"),
}


@dataclass(frozen=True)
class Fault:
    """One fault of a scenario, in SI units (angles in rad); fields not used by its kind stay default."""

    kind: str
    start: float
    duration: float = math.inf          # s; inf = until the end of the run
    signals: str = "all"
    axis: str = "both"
    value: Optional[float] = None       # actuator_stuck: N.m; None = hold the torque applied before
    rate: float = 0.0                   # actuator_rate_limit: N.m/s
    limit: float = 0.0                  # torque_limit: N.m
    torque: Tuple[float, float, float] = (0.0, 0.0, 0.0)
    attitude_std: float = 0.0           # rad
    omega_std: float = 0.0              # rad/s
    attitude_bias: Tuple[float, float, float] = (0.0, 0.0, 0.0)   # rad, rotation vector (body)
    omega_bias: Tuple[float, float, float] = (0.0, 0.0, 0.0)      # rad/s
    seed: int = 0

    @property
    def end(self) -> float:
        """End of the window (s; inf for a fault that lasts to the end)."""
        return self.start + self.duration

    def window(self, step: float, last: int) -> Tuple[int, int]:
        """(k0, k1): active at the communication points k0 <= k < k1 (k1 <= last + 1)."""
        k0 = max(0, math.ceil(self.start / step - 1e-9))
        k1 = last + 1 if math.isinf(self.duration) else min(last + 1, math.ceil(self.end / step - 1e-9))
        return k0, k1

    def describe(self) -> Dict[str, Any]:
        """The fault as a JSON-ready dict (only the keys its kind uses; duration None = to the end)."""
        d = {"kind": self.kind, "start": self.start,
             "duration": None if math.isinf(self.duration) else self.duration}
        for name in _KEYS[self.kind]:
            key = {"attitude_std_deg": "attitude_std", "omega_std_deg_s": "omega_std",
                   "attitude_bias_deg": "attitude_bias", "omega_bias_deg_s": "omega_bias"}.get(name, name)
            value = getattr(self, key)
            d[key] = list(value) if isinstance(value, tuple) else value
        return d


# ------------------------------------------------------------------------------------ parsing

def parse(tables: Any, source: str, scenario: Scenario) -> Tuple[Fault, ...]:
    """The ``[[fault]]`` tables of a scenario file; UsageError naming the table and key."""
    if type(tables) is not list or any(type(t) is not dict for t in tables):
        raise UsageError(f"{source}: [top level]: key 'fault': expected [[fault]] tables")
    if len(tables) > MAX_FAULTS:
        raise UsageError(f"{source}: at most {MAX_FAULTS} [[fault]] tables, got {len(tables)}")
    return tuple(_parse_one(i, t, source, scenario) for i, t in enumerate(tables))


def _parse_one(index: int, doc: Mapping[str, Any], source: str, scenario: Scenario) -> Fault:
    where = f"{source}: [[fault]] #{index + 1}: "

    def fail(msg: str) -> UsageError:
        return UsageError(where + msg)

    kind = doc.get("kind")
    if kind not in KINDS:
        raise fail(f"key 'kind': expected one of {', '.join(KINDS)}, got {kind!r}")
    allowed = _COMMON_KEYS + _KEYS[kind]
    for key in doc:
        if key not in allowed:
            raise fail(f"unknown key {key!r} for kind {kind!r} (allowed: {', '.join(allowed)})")
    for key in ("start",) + _REQUIRED.get(kind, ()):
        if key not in doc:
            raise fail(f"missing required key {key!r}")

    def number(key: str, low: Optional[float] = None, strict: bool = False) -> float:
        x = doc[key]
        if type(x) not in (int, float) or not math.isfinite(x):
            raise fail(f"key {key!r}: expected a finite number, got {x!r}")
        if low is not None and (x <= low if strict else x < low):
            raise fail(f"key {key!r}: must be {'>' if strict else '>='} {low:g}, got {x!r}")
        return float(x)

    def vec3(key: str, scale: float = 1.0) -> Tuple[float, float, float]:
        x = doc[key]
        if type(x) is not list or len(x) != 3 or \
                any(type(v) not in (int, float) or not math.isfinite(v) for v in x):
            raise fail(f"key {key!r}: expected an array of 3 finite numbers, got {x!r}")
        return (float(x[0]) * scale, float(x[1]) * scale, float(x[2]) * scale)

    def choice(key: str, options: Sequence[str], default: str) -> str:
        x = doc.get(key, default)
        if x not in options:
            raise fail(f"key {key!r}: expected one of {', '.join(options)}, got {x!r}")
        return x

    kw: Dict[str, Any] = {"start": number("start", 0.0)}
    if kw["start"] >= scenario.stop_time:
        raise fail(f"key 'start': {kw['start']!r} is not before stop_time = {scenario.stop_time!r}")
    if "duration" in doc:
        kw["duration"] = number("duration", 0.0, strict=True)
    deg = math.pi / 180.0
    if kind in ("sensor_dropout", "sensor_nan"):
        kw["signals"] = choice("signals", SIGNALS, "all")
    elif kind == "sensor_noise":
        if "attitude_std_deg" in doc:
            kw["attitude_std"] = number("attitude_std_deg", 0.0) * deg
        if "omega_std_deg_s" in doc:
            kw["omega_std"] = number("omega_std_deg_s", 0.0) * deg
        seed = doc.get("seed", 0)
        if type(seed) is not int or seed < 0:
            raise fail(f"key 'seed': expected an integer >= 0, got {seed!r}")
        kw["seed"] = seed
    elif kind == "sensor_bias":
        if "attitude_bias_deg" in doc:
            kw["attitude_bias"] = vec3("attitude_bias_deg", deg)
        if "omega_bias_deg_s" in doc:
            kw["omega_bias"] = vec3("omega_bias_deg_s", deg)
    elif kind in ACTUATOR_KINDS:
        kw["axis"] = choice("axis", AXES, "both")
        if kind == "actuator_stuck" and "value" in doc:
            kw["value"] = number("value")
        if kind == "actuator_rate_limit":
            kw["rate"] = number("rate", 0.0, strict=True)
    elif kind == "torque_limit":
        kw["limit"] = number("limit", 0.0, strict=True)
    elif kind == "disturbance_step":
        kw["torque"] = vec3("torque")
    return Fault(kind, **kw)


# ------------------------------------------------------------------------------------ injection

class FaultInjector:
    """The faults of one run, applied step by step by the master (see the module docstring)."""

    def __init__(self, faults: Sequence[Fault], scenario: Scenario, last: int) -> None:
        self.faults = tuple(faults)
        self.step = scenario.step
        self.torque_limit = scenario.torque_limit
        self.saturate = scenario.saturate
        self.windows = [f.window(scenario.step, last) for f in self.faults]
        self.rngs = [random.Random(f.seed) if f.kind == "sensor_noise" else None for f in self.faults]
        self.sensor = [i for i, f in enumerate(self.faults) if f.kind in SENSOR_KINDS]
        self.actuator = [i for i, f in enumerate(self.faults) if f.kind in ACTUATOR_KINDS]
        self.limits = [i for i, f in enumerate(self.faults) if f.kind == "torque_limit"]
        self.steps = [i for i, f in enumerate(self.faults) if f.kind == "disturbance_step"]
        self.holds: List[Any] = [None] * len(self.faults)
        self.delivered: Optional[List[float]] = None

    def active(self, i: int, k: int) -> bool:
        """Whether fault i is active at communication point k."""
        k0, k1 = self.windows[i]
        return k0 <= k < k1

    def mask(self, k: int) -> float:
        """The ``runner.fault_active`` value at point k."""
        return float(sum(1 << i for i in range(len(self.faults)) if self.active(i, k)))

    def sense(self, k: int, measured: List[float]) -> List[float]:
        """What the controller receives at point k: 9 entries of R (row-major), then omega."""
        out = list(measured)
        for i in self.sensor:
            if not self.active(i, k):
                continue
            f = self.faults[i]
            if f.kind == "sensor_bias":
                if any(f.attitude_bias):
                    out[0:9] = _flat(so3.matmul(_mat(out), so3.exp(f.attitude_bias)))
                out[9:12] = [out[9] + f.omega_bias[0], out[10] + f.omega_bias[1], out[11] + f.omega_bias[2]]
            elif f.kind == "sensor_noise":
                g = self.rngs[i].gauss  # type: ignore[union-attr]
                if f.attitude_std > 0.0:
                    s = f.attitude_std
                    n = (s * g(0.0, 1.0), s * g(0.0, 1.0), s * g(0.0, 1.0))
                    out[0:9] = _flat(so3.matmul(_mat(out), so3.exp(n)))
                if f.omega_std > 0.0:
                    s = f.omega_std
                    out[9:12] = [out[9] + s * g(0.0, 1.0), out[10] + s * g(0.0, 1.0), out[11] + s * g(0.0, 1.0)]
            else:
                if f.kind == "sensor_dropout":
                    if self.holds[i] is None:
                        self.holds[i] = list(self.delivered if self.delivered is not None else out)
                    source = self.holds[i]
                else:
                    source = [math.nan] * 12
                lo, hi = {"all": (0, 12), "attitude": (0, 9), "rates": (9, 12)}[f.signals]
                out[lo:hi] = source[lo:hi]
        self.delivered = out
        return out

    def actuate(self, k: int, cmd_y: float, cmd_z: float, prev_y: float, prev_z: float) -> Tuple[float, float]:
        """The torques applied over [t_k, t_k + h] from the command and those of the previous interval."""
        lim = self.torque_limit
        for i in self.limits:
            if self.active(i, k):
                lim = min(lim, self.faults[i].limit)
        if lim == self.torque_limit:
            ay, az = self.saturate((cmd_y, cmd_z))
        else:
            ay, az = min(max(cmd_y, -lim), lim), min(max(cmd_z, -lim), lim)
        for i in self.actuator:
            if not self.active(i, k):
                continue
            f = self.faults[i]
            pitch, yaw = f.axis in ("pitch", "both"), f.axis in ("yaw", "both")
            if f.kind == "actuator_stuck":
                if self.holds[i] is None:
                    self.holds[i] = (f.value, f.value) if f.value is not None else (prev_y, prev_z)
                hy, hz = self.holds[i]
                ay, az = (hy if pitch else ay), (hz if yaw else az)
            else:
                d = f.rate * self.step
                if pitch:
                    ay = prev_y + min(max(ay - prev_y, -d), d)
                if yaw:
                    az = prev_z + min(max(az - prev_z, -d), d)
        return ay, az

    def disturb(self, k: int, dx: float, dy: float, dz: float) -> Tuple[float, float, float]:
        """The disturbance at point k with the active steps added."""
        for i in self.steps:
            if self.active(i, k):
                tx, ty, tz = self.faults[i].torque
                dx, dy, dz = dx + tx, dy + ty, dz + tz
        return dx, dy, dz


def _mat(v: Sequence[float]) -> so3.Mat3:
    return ((v[0], v[1], v[2]), (v[3], v[4], v[5]), (v[6], v[7], v[8]))


def _flat(m: so3.Mat3) -> List[float]:
    return [m[0][0], m[0][1], m[0][2], m[1][0], m[1][1], m[1][2], m[2][0], m[2][1], m[2][2]]


# ------------------------------------------------------------------------------------ recovery

def recovery(columns: Mapping[str, np.ndarray], scenario: Scenario, faults: Sequence[Fault], eps: float,
             window: float = RECOVERY_WINDOW) -> List[Dict[str, Any]]:
    """Per fault: whether and when the attitude error came back within the bound (module docstring)."""
    time = columns["time"]
    rows = len(time)
    err = attitude_error(columns)
    bound = acceptance_bound(eps)
    ok = err <= bound
    run = np.zeros(rows + 1, dtype=np.int64)          # run[k]: consecutive in-bound rows from k on
    for k in range(rows - 1, -1, -1):
        run[k] = run[k + 1] + 1 if ok[k] else 0
    need = int(round(window / scenario.step)) + 1
    out = []
    for f in faults:
        k0, k1 = f.window(scenario.step, scenario.steps)
        permanent = math.isinf(f.duration)
        k_from = k0 if permanent else k1
        entry: Dict[str, Any] = {
            "measured_from": "fault start (the fault lasts to the end)" if permanent else "fault end",
            "within_bound_before": bool(ok[k0 - 1]) if 0 < k0 <= rows else None,
            "recovered": False, "t_recovered": None, "recovery_time_s": None,
        }
        k_rec = next((k for k in range(min(k_from, rows), rows) if run[k] >= need), None)
        if k_rec is not None:
            t_ref = float(time[k_from]) if k_from < rows else float(time[-1])
            entry.update(recovered=True, t_recovered=float(time[k_rec]),
                         recovery_time_s=float(time[k_rec]) - t_ref)
        stop = rows if k_rec is None else k_rec + 1
        entry["max_error_rad"] = float(err[k0:stop].max()) if k0 < stop else None
        out.append(entry)
    return out


def report(result: Any) -> Optional[Dict[str, Any]]:
    """The ``faults`` block of a run's JSON (None for a run without faults)."""
    faults = getattr(result, "faults", ())
    if not faults:
        return None
    eps = float(result.parameters.get("controller", {}).get("eps", math.nan))
    rec = recovery(result.columns, result.scenario, faults, eps) if math.isfinite(eps) else \
        [{"recovered": None} for _ in faults]
    return {
        "definition": (f"recovered: the true attitude error |log(R_d^T R)| stays <= 2 eps + 0.15 rad "
                       f"for {RECOVERY_WINDOW:g} s, from the fault's end on (its start if it lasts "
                       "to the end)"),
        "bound_rad": acceptance_bound(eps) if math.isfinite(eps) else None,
        "window_s": RECOVERY_WINDOW,
        "faults": [dict(f.describe(), recovery=r) for f, r in zip(faults, rec)],
    }


def summary_lines(result: Any) -> List[str]:
    """One line per fault for the command line's summary."""
    block = report(result)
    if block is None:
        return []
    lines = []
    for i, f in enumerate(block["faults"], start=1):
        r = f["recovery"]
        end = "end" if f["duration"] is None else f"{f['start'] + f['duration']:g}"
        head = f"  fault {i} {f['kind']} [{f['start']:g}, {end}) s:"
        if r.get("recovered"):
            lines.append(f"{head} recovered at t = {format_time(r['t_recovered'], result.scenario.step)} s "
                         f"({r['recovery_time_s']:.4g} s after the {r['measured_from'].split(' (')[0]}), "
                         f"max error {r['max_error_rad']:.4g} rad")
        elif r.get("recovered") is False:
            lines.append(f"{head} NOT recovered by the end of the run "
                         f"(bound {block['bound_rad']:.4g} rad for {RECOVERY_WINDOW:g} s)")
        else:
            lines.append(f"{head} recovery not evaluated (controller has no eps)")
    return lines
