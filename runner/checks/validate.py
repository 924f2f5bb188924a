"""Strict comparison of a result CSV with a reference CSV (``python -m runner validate``).

Unlike fmpy's Cross-Check ``validate_result`` (a band check, which passes a run with one gain
5 % off: ``tests/test_runner_validate.py``), every signal
of the reference is compared point by point on the reference's own time grid:

- Time grid: every reference time must have a result sample within ``TIME_TOL`` (1e-9 s; covers
  libcosim's nanosecond grid, which may differ from k h in the last ulp). Nothing is
  interpolated, so a signal shifted by one sample cannot be hidden; a result sampled elsewhere is
  unusable input (``UsageError``, exit 2). Result samples between reference points are ignored
  (the references are decimated).
- Signals: every reference column except ``time`` must be in the result (``UsageError`` naming
  the missing ones); result columns the reference lacks are not compared.
- Tolerance, per point: ``|result - reference| <= atol + rtol * |reference|``. A non-finite result
  value is a failure; a non-finite reference value, a time column that is not finite and strictly
  increasing, or an unreadable file is unusable input.

Defaults ``DEFAULT_RTOL`` = ``DEFAULT_ATOL`` = 1e-9 (atol in the signal's unit: rad, rad/s, N.m,
m). A fresh run on the machine that wrote a reference is bit-identical to it (pure-Python IEEE
float arithmetic), so the tolerances only have to absorb another libm's last-ulp differences in
sin/cos/atan2/exp. ``tests/reference/sensitivity.py`` measures that: with every such call one ulp
off, the largest deviation over both scenarios and all controllers is 2.5e-11 and the worst
|dev| / tol ratio under these defaults about 0.01 (tests/reference/README.md), while a 5 % gain
change or a one-sample shift exceeds the tolerance by more than 1e3 (tested).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Dict, List, Optional

from ..common.errors import ResultFileError, UsageError
from ..common.tables import text_table

if TYPE_CHECKING:
    import numpy as np

# numpy and runner.cosim.results (which loads fmpy) are imported in the functions that use them: the
# command line builds every sub-command's parser, which imports this module for the defaults, on
# each call, and importing them here would add their import time to every command.

DEFAULT_RTOL = 1e-9
DEFAULT_ATOL = 1e-9
#: Largest |t_result - t_reference| (s) for a result sample to stand for a reference time point.
TIME_TOL = 1e-9


@dataclass(frozen=True)
class SignalCheck:
    """The comparison of one signal on the reference grid."""

    name: str
    max_dev: float            # largest |result - reference| (nan if a result value is nan)
    t_max_dev: float          # time of the first point where it occurs
    ref_at_max: float         # reference value there
    max_ratio: float          # largest |dev| / (atol + rtol |ref|); <= 1 everywhere means pass
    failures: int             # number of points outside the tolerance
    t_first_failure: Optional[float]

    @property
    def passed(self) -> bool:
        return self.failures == 0


@dataclass(frozen=True)
class Validation:
    """The outcome of ``validate_files``: one ``SignalCheck`` per reference signal."""

    result_path: Path
    reference_path: Path
    rtol: float
    atol: float
    result_rows: int
    reference_times: np.ndarray
    checks: List[SignalCheck]
    not_compared: List[str]   # result columns that the reference does not have

    @property
    def failed(self) -> List[SignalCheck]:
        return [c for c in self.checks if not c.passed]

    @property
    def passed(self) -> bool:
        return not self.failed


def load_series(path: Path | str, role: str) -> Dict[str, np.ndarray]:
    """Read a CSV (``runner.cosim.results.read_csv``) and check its time column: finite, strictly increasing.

    Duplicate time points (event iterations, allowed by the FMI Cross-Check rules) are refused: a
    strict comparison needs one value per signal and time point.
    """
    import numpy as np

    from ..cosim.results import read_csv
    try:
        cols = read_csv(path)
    except ResultFileError as exc:
        raise ResultFileError(f"{role} {exc}") from None
    t = cols["time"]
    bad = np.nonzero(~np.isfinite(t))[0]
    if bad.size:
        raise ResultFileError(f"{role} {path}: line {bad[0] + 2}: time {float(t[bad[0]])!r} is not finite")
    step = np.diff(t)
    bad = np.nonzero(~(step > 0))[0]
    if bad.size:
        i = int(bad[0])
        raise ResultFileError(f"{role} {path}: line {i + 3}: time is not strictly increasing "
                              f"(t = {float(t[i + 1])!r} after t = {float(t[i])!r})")
    return cols


def match_times(result_t: np.ndarray, reference_t: np.ndarray, tol: float = TIME_TOL) -> np.ndarray:
    """Index into ``result_t`` of the sample at each reference time (both strictly increasing).

    Raises UsageError if a reference time has no result sample within ``tol``.
    """
    import numpy as np
    right = np.clip(np.searchsorted(result_t, reference_t), 0, len(result_t) - 1)
    left = np.clip(right - 1, 0, len(result_t) - 1)
    pick = np.where(np.abs(result_t[left] - reference_t) <= np.abs(result_t[right] - reference_t), left, right)
    missing = np.nonzero(np.abs(result_t[pick] - reference_t) > tol)[0]
    if missing.size:
        t = float(reference_t[missing[0]])
        nearest = float(result_t[pick[missing[0]]])
        raise UsageError(
            f"the result has no sample at the reference's t = {t!r} s (nearest t = {nearest!r} s; "
            f"{missing.size} of {reference_t.size} reference points missing): validate compares on the "
            f"reference's time grid without interpolation, within {tol:g} s; the result must contain "
            f"every reference time point (result t = {float(result_t[0])!r} .. {float(result_t[-1])!r} s, "
            f"{result_t.size} samples)")
    return pick


def check_signal(name: str, times: np.ndarray, result: np.ndarray, reference: np.ndarray,
                 rtol: float, atol: float) -> SignalCheck:
    """Compare one signal pointwise (``result`` already taken at the reference times)."""
    import numpy as np
    dev = np.abs(result - reference)
    tol = atol + rtol * np.abs(reference)
    bad = ~(dev <= tol)                       # nan deviations fail
    ranking = np.where(np.isnan(dev), np.inf, dev)
    i = int(np.argmax(ranking))
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(np.isnan(dev), np.inf, np.where(dev == 0, 0.0, dev / tol))
    failures = int(np.count_nonzero(bad))
    first = float(times[np.argmax(bad)]) if failures else None
    return SignalCheck(name, float(dev[i]), float(times[i]), float(reference[i]),
                       float(np.max(ratio)), failures, first)


def validate_files(result_path: Path | str, reference_path: Path | str,
                   rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_ATOL) -> Validation:
    """Compare ``result_path`` with ``reference_path`` (see the module docstring).

    Raises ResultFileError/UsageError (exit status 2) for unusable input.
    """
    import numpy as np
    for label, value in (("rtol", rtol), ("atol", atol)):
        if not (math.isfinite(value) and value >= 0):
            raise UsageError(f"--{label} must be a finite number >= 0, got {value!r}")
    reference = load_series(reference_path, "reference")
    result = load_series(result_path, "result")
    signals = [n for n in reference if n != "time"]
    if not signals:
        raise UsageError(f"reference {reference_path}: no signal columns besides time")
    missing = [n for n in signals if n not in result]
    if missing:
        shown = ", ".join(missing[:5]) + (f" and {len(missing) - 5} more" if len(missing) > 5 else "")
        raise UsageError(f"result {result_path}: missing column{'s' if len(missing) > 1 else ''} "
                         f"{shown} of the reference {reference_path}")
    for name in signals:
        bad = np.nonzero(~np.isfinite(reference[name]))[0]
        if bad.size:
            raise UsageError(f"reference {reference_path}: line {bad[0] + 2}: {name} = "
                             f"{float(reference[name][bad[0]])!r} is not finite")
    t_ref = reference["time"]
    idx = match_times(result["time"], t_ref)
    checks = [check_signal(n, t_ref, result[n][idx], reference[n], rtol, atol) for n in signals]
    not_compared = [n for n in result if n != "time" and n not in reference]
    return Validation(Path(result_path), Path(reference_path), rtol, atol, len(result["time"]),
                      t_ref, checks, not_compared)


def _num(x: float) -> str:
    return f"{x:.3g}" if math.isfinite(x) else str(x)


def format_report(v: Validation) -> List[str]:
    """The report ``validate`` prints: a header, one line per signal, a verdict line."""
    t = v.reference_times
    lines = [
        f"result     {v.result_path} ({v.result_rows} rows)",
        f"reference  {v.reference_path} ({t.size} time points, t = {t[0]:g} .. {t[-1]:g} s)",
        f"tolerance  |result - reference| <= atol + rtol |reference|, atol = {v.atol:g}, rtol = {v.rtol:g}, "
        f"at every reference time point (no interpolation)",
        "",
    ]
    rows = [("signal", "max |dev|", "at t (s)", "reference there", "max dev/tol", "status")]
    for c in v.checks:
        where = _num(c.t_max_dev) if c.max_dev != 0 else "-"
        ref_there = f"{c.ref_at_max:.6g}" if c.max_dev != 0 else "-"
        status = "ok" if c.passed else (f"FAIL at {c.failures} of {t.size} points, "
                                        f"first at t = {_num(c.t_first_failure or 0.0)} s")
        rows.append((c.name, _num(c.max_dev), where, ref_there, _num(c.max_ratio), status))
    lines += text_table(rows)
    lines.append("")
    if v.not_compared:
        lines.append(f"not compared: {len(v.not_compared)} result column(s) absent from the reference")
    failed = v.failed
    if failed:
        worst = max(failed, key=lambda c: c.max_ratio)
        lines.append(f"FAIL: {len(failed)} of {len(v.checks)} signals outside the tolerance "
                     f"(worst {worst.name}: |dev| {_num(worst.max_dev)} at t = {_num(worst.t_max_dev)} s, "
                     f"{_num(worst.max_ratio)} x the tolerance)")
    else:
        lines.append(f"PASS: all {len(v.checks)} signals within the tolerance")
    return lines
