"""``report.md``: the measured metrics and figures of the paper scenarios, the gain tables of the
three controllers and a point-by-point check of the paper's claims (Sec. 4.2).

``analyze_scenario`` turns the runs of one scenario into a ``ScenarioResult`` (metrics,
normalized indicators, figures, parameters used); ``check_claims`` compares those results with
the paper's statements under explicit, stated criteria; ``write_report`` writes the Markdown.
The claim checks only read the metric dicts, so they can be tested with synthetic numbers.
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple, Union

from auvtf.registry import CONTROLLERS
from auvtf.scenario import Scenario
from auvtf.signals import parameter_fields

from ..common.tables import markdown_table
from . import metrics as M

PathLike = Union[str, Path]

#: Controller display names (report tables and claims).
LABELS = {"proposed": "Proposed", "comparison1": "Comparison 1", "comparison2": "Comparison 2"}
#: Paper values of the saturation claim (Scenario 1): seconds in saturation at the start.
PAPER_SATURATION_S = {"proposed": 2.0, "comparison1": 7.0}
#: "About equal" CE: every controller within this fraction of the mean CE.
CE_TOLERANCE = 0.15
#: A measured saturation time matches a paper value if within this fraction of it.
SATURATION_TOLERANCE = 0.5


def label(controller: str) -> str:
    """Display name of a controller (its own name if unknown)."""
    return LABELS.get(controller, controller)


# --------------------------------------------------------------------------- results of a scenario

@dataclass
class ScenarioResult:
    """What the report needs of one scenario (all controllers)."""

    name: str
    description: str
    torque_limit: float
    stop_time: float
    step: float
    metrics: Dict[str, Dict[str, float]]             # controller -> metric -> value
    normalized: Dict[str, Dict[str, float]]          # controller -> indicator -> J_i / sum J_j
    figures: Dict[str, Path] = field(default_factory=dict)               # figure stem -> PNG
    parameters: Dict[str, Dict[str, Any]] = field(default_factory=dict)  # controller -> name -> value
    floor: Any = None                    # runner.study.floor.Floor of the scenario, or the reason it has none (str)
    #: (controller, coupling label) -> metrics of the runs under Jacobi couplings (compare.COUPLINGS)
    coupling: Dict[Tuple[str, str], Dict[str, float]] = field(default_factory=dict)

    @property
    def floor_ise(self) -> Optional[float]:
        """The actuator floor of ISE in the trapezoid rule of the metrics (None without a floor)."""
        return None if isinstance(self.floor, str) or self.floor is None else self.floor.ise_trapezoid


def parameters_used(controller: str, overrides: Optional[Mapping[str, Any]] = None) -> Dict[str, Any]:
    """The controller's parameter values for a run with ``overrides`` (defaults elsewhere)."""
    from auvtf.closed_loop import make_params
    return dataclasses.asdict(make_params(CONTROLLERS[controller].params, overrides))


def analyze_scenario(scenario: Scenario, runs: Mapping[str, M.ColumnSource],
                     figure_dir: Optional[PathLike] = None,
                     parameters: Optional[Mapping[str, Mapping[str, Any]]] = None,
                     command_lag: Optional[int] = None, plant_model: str = "attitude",
                     floor: Any = None) -> ScenarioResult:
    """Metrics, normalized indicators and (if ``figure_dir``) figures of one scenario's runs.

    ``runs`` maps controller -> columns or result CSV path; ``parameters`` maps controller ->
    the parameter values the run used (e.g. the ``parameters.controller`` of its JSON); missing
    controllers get their defaults. ``command_lag`` (rows from a command to its applied torque)
    is inferred from the columns if None. ``plant_model`` is the plant the runs used (the actuator
    floor exists for the attitude plant only); ``floor`` is the scenario's ``scenario_floor``
    if it was computed elsewhere (``compare`` has a worker compute it during the runs).
    """
    cols = {c: M.load_columns(src) for c, src in runs.items()}
    raw = {c: M.compute_metrics(v, scenario.torque_limit, command_lag).as_dict() for c, v in cols.items()}
    normalized = M.normalize(raw, M.PAPER_INDICATORS)
    figures: Dict[str, Path] = {}
    if figure_dir is not None:
        from . import plots
        figures = plots.plot_scenario(cols, figure_dir, scenario.name, scenario.torque_limit, normalized)
    params = {c: dict(parameters[c]) if parameters and c in parameters else parameters_used(c)
              for c in cols if c in CONTROLLERS}
    return ScenarioResult(scenario.name, scenario.description, scenario.torque_limit, scenario.stop_time,
                          scenario.step, raw, normalized, figures, params,
                          scenario_floor(scenario, plant_model) if floor is None else floor)


def scenario_floor(scenario: Scenario, plant_model: str = "attitude") -> Any:
    """The scenario's actuator floor (``runner.study.floor``), or why it has none (a scenario that is
    not a pitch-only manoeuvre, or a plant other than the attitude plant); the report says which."""
    if plant_model != "attitude":                # without importing the floor's optimizer (scipy)
        return (f"no actuator floor: it is computed on the attitude plant (the paper's), and this "
                f"scenario runs the {plant_model} plant")
    from .floor_cache import cached_floor
    try:
        return cached_floor(scenario)
    except ValueError as exc:
        return f"no actuator floor: {exc}"


# --------------------------------------------------------------------------- claims

@dataclass(frozen=True)
class ClaimCheck:
    """One paper statement, the criterion applied, what was measured and the verdict.

    ``reproduced`` is None when the claim could not be checked (scenario or controller missing).
    """

    key: str
    scenario: str
    claim: str
    criterion: str
    measured: str
    reproduced: Optional[bool]

    @property
    def verdict(self) -> str:
        if self.reproduced is None:
            return "not checked"
        return "reproduced" if self.reproduced else "not reproduced"


def _fmt(value: float, digits: int = 4) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/a"
    return f"{value:.{digits}g}"


def _missing(scen: Optional[ScenarioResult], controllers: Sequence[str], metrics: Sequence[str]) -> Optional[str]:
    if scen is None:
        return "scenario not run"
    for c in controllers:
        if c not in scen.metrics:
            return f"controller {c} not run"
        for m in metrics:
            if m not in scen.metrics[c] or not math.isfinite(scen.metrics[c][m]):
                return f"{m} of {c} missing"
    return None


def _claim_saturation(scen: Optional[ScenarioResult], tol: float) -> ClaimCheck:
    claim = ("In the initial stage the proposed controller saturates for only about 2 s, "
             "Comparison 1 for about 7 s (Fig. 4).")
    criterion = (f"time in saturation (|tau_applied| at the limit on either axis) within "
                 f"+-{tol:.0%} of the paper's value for both controllers, and proposed < Comparison 1; "
                 "the setpoint is constant, so all saturation of the run counts as initial")
    name = scen.name if scen else "scenario1"
    missing = _missing(scen, ["proposed", "comparison1"], ["time_in_saturation"])
    if missing:
        return ClaimCheck("a", name, claim, criterion, missing, None)
    tp = scen.metrics["proposed"]["time_in_saturation"]
    tc = scen.metrics["comparison1"]["time_in_saturation"]
    ok = (abs(tp - PAPER_SATURATION_S["proposed"]) <= tol * PAPER_SATURATION_S["proposed"]
          and abs(tc - PAPER_SATURATION_S["comparison1"]) <= tol * PAPER_SATURATION_S["comparison1"]
          and tp < tc)
    measured = (f"proposed {_fmt(tp)} s (paper 2 s), Comparison 1 {_fmt(tc)} s (paper 7 s); "
                f"limit {scen.torque_limit:g} N m")
    return ClaimCheck("a", name, claim, criterion, measured, ok)


def _claim_best(scen: Optional[ScenarioResult], name: str) -> ClaimCheck:
    claim = "The proposed controller has the smallest ISE and the smallest ITSE (Fig. 5/12)."
    criterion = "ISE and ITSE of the proposed controller strictly below those of every comparison controller"
    missing = _missing(scen, ["proposed"], ["ise", "itse"])
    if missing:
        return ClaimCheck("b", name, claim, criterion, missing, None)
    others = [c for c in scen.metrics if c != "proposed"]
    if not others:
        return ClaimCheck("b", name, claim, criterion, "no comparison controller run", None)
    parts, ok = [], True
    for m in ("ise", "itse"):
        best = min(scen.metrics, key=lambda c: scen.metrics[c][m])
        ok = ok and all(scen.metrics["proposed"][m] < scen.metrics[c][m] for c in others)
        norm = ", ".join(f"{label(c)} {_fmt(scen.normalized.get(c, {}).get(m, math.nan), 3)}"
                         for c in scen.metrics)
        parts.append(f"{m.upper()} normalized: {norm} (best: {label(best)})")
    return ClaimCheck("b", name, claim, criterion, "; ".join(parts), ok)


def _claim_ce(scen: Optional[ScenarioResult], name: str, tol: float) -> ClaimCheck:
    claim = "The control energy CE is about the same for all controllers (Fig. 5/12)."
    criterion = f"'about equal': every CE within +-{tol:.0%} of the mean CE of the controllers"
    missing = _missing(scen, list(scen.metrics) if scen else [], ["ce"])
    if missing:
        return ClaimCheck("c", name, claim, criterion, missing, None)
    values = {c: scen.metrics[c]["ce"] for c in scen.metrics}
    if len(values) < 2:
        return ClaimCheck("c", name, claim, criterion, "fewer than two controllers run", None)
    mean = sum(values.values()) / len(values)
    dev = {c: (v - mean) / mean if mean > 0 else math.nan for c, v in values.items()}
    ok = all(math.isfinite(d) and abs(d) <= tol for d in dev.values())
    measured = ", ".join(f"{label(c)} {_fmt(values[c])} N^2 m^2 s ({dev[c]:+.1%})" for c in values)
    return ClaimCheck("c", name, claim, criterion, f"{measured}; mean {_fmt(mean)}", ok)


def _claim_steady(scen: Optional[ScenarioResult], name: str) -> ClaimCheck:
    claim = ("The comparison controllers have larger steady-state errors than the proposed one "
             "(Sec. 4.2.1, Fig. 3; Fig. 15).")
    criterion = ("attitude error over the last 20 % of the run: the proposed controller's time "
                 "average and its maximum both strictly the smallest")
    missing = _missing(scen, ["proposed"], ["ss_error_mean", "ss_error_max"])
    if missing:
        return ClaimCheck("d", name, claim, criterion, missing, None)
    others = [c for c in scen.metrics if c != "proposed"]
    if not others:
        return ClaimCheck("d", name, claim, criterion, "no comparison controller run", None)
    mine = scen.metrics["proposed"]
    ok = all(mine[m] < scen.metrics[c][m] for c in others for m in ("ss_error_mean", "ss_error_max"))
    measured = ", ".join(f"{label(c)} mean {_fmt(scen.metrics[c]['ss_error_mean'], 3)} / max "
                         f"{_fmt(scen.metrics[c]['ss_error_max'], 3)} rad" for c in scen.metrics)
    return ClaimCheck("d", name, claim, criterion, measured, ok)


def check_claims(scenarios: Mapping[str, ScenarioResult], ce_tolerance: float = CE_TOLERANCE,
                 saturation_tolerance: float = SATURATION_TOLERANCE) -> List[ClaimCheck]:
    """The paper's Sec. 4.2 claims against the measured results (keys 'scenario1', 'scenario2')."""
    s1 = scenarios.get("scenario1")
    checks = [_claim_saturation(s1, saturation_tolerance)]
    for name in ("scenario1", "scenario2"):
        scen = scenarios.get(name)
        checks.append(_claim_best(scen, name))
        checks.append(_claim_ce(scen, name, ce_tolerance))
        checks.append(_claim_steady(scen, name))
    return checks


# --------------------------------------------------------------------------- text tables

def format_normalized_table(normalized: Mapping[str, Mapping[str, float]],
                            indicators: Sequence[str] = M.PAPER_INDICATORS, title: str = "") -> str:
    """The normalized indicators as a fixed-width plain-text table (for the terminal)."""
    names = list(normalized)
    width = max([len(label(c)) for c in names] + [len("controller")])
    lines = [title] if title else []
    lines.append(f"{'controller':<{width}}  " + "  ".join(f"{m.upper():>7}" for m in indicators))
    lines.append("-" * (width + 9 * len(indicators)))
    for c in names:
        cells = []
        for m in indicators:
            v = float(normalized[c].get(m, math.nan))
            cells.append(f"{v:7.3f}" if math.isfinite(v) else f"{'n/a':>7}")
        lines.append(f"{label(c):<{width}}  " + "  ".join(cells))
    return "\n".join(lines) + "\n"


def gain_rows(controller: str, values_by_scenario: Mapping[str, Mapping[str, Any]]) -> Tuple[List[str], List[List[str]]]:
    """(header, rows) of a controller's gain table: name, value(s), unit, description.

    One value column if every scenario used the same values, else one per scenario. A value a
    run did not record is shown as the dataclass default, marked '(default)'.
    """
    ptype = CONTROLLERS[controller].params
    scen_names = list(values_by_scenario)
    def value_of(scen: str, f: dataclasses.Field) -> str:
        vals = values_by_scenario[scen]
        if f.name in vals:
            v = vals[f.name]
            return _fmt(v, 10) if isinstance(v, float) else str(v)
        return f"{_fmt(f.default, 10) if isinstance(f.default, float) else f.default} (default)"
    rows: List[List[str]] = []
    per_scen: List[List[str]] = []
    for f in parameter_fields(ptype):
        per_scen.append([value_of(s, f) for s in scen_names])
    same = all(len(set(v)) <= 1 for v in per_scen)
    if same or len(scen_names) <= 1:
        header = ["parameter", "value", "unit", "description"]
    else:
        header = ["parameter"] + [f"value ({s})" for s in scen_names] + ["unit", "description"]
    for f, vals in zip(parameter_fields(ptype), per_scen):
        cells = vals[:1] if (same or len(scen_names) <= 1) else vals
        rows.append([f"`{f.name}`"] + (cells or ["(not run)"]) + [f.metadata["unit"] or "-", f.metadata["description"]])
    return header, rows


# --------------------------------------------------------------------------- report

RAW_COLUMNS: Tuple[Tuple[str, str], ...] = (
    ("ise", "ISE (rad^2 s)"), ("ise_quad_err", "ISE quad. err. est."),
    ("itse", "ITSE (rad^2 s^2)"), ("itse_quad_err", "ITSE quad. err. est."),
    ("ce", "CE (N^2 m^2 s)"),
)
STATE_COLUMNS: Tuple[Tuple[str, str], ...] = (
    ("time_in_saturation", "time in saturation (s)"), ("first_saturation", "first episode (s)"),
    ("saturation_episodes", "episodes"), ("max_tau_y", "max abs tau_y (N m)"),
    ("max_tau_z", "max abs tau_z (N m)"), ("max_tau_cmd", "max abs command (N m)"),
)
STEADY_COLUMNS: Tuple[Tuple[str, str], ...] = (
    ("ss_error_mean", "e mean, last 20 % (rad)"), ("ss_error_max", "e max, last 20 % (rad)"),
    ("ss_pointing_mean", "pointing mean (rad)"), ("ss_pointing_max", "pointing max (rad)"),
    ("final_error", "final e (rad)"), ("settling_time", "settling time (s)"),
    ("settling_band", "band (rad)"),
)


def _metric_rows(scen: ScenarioResult, columns: Sequence[Tuple[str, str]]) -> List[List[str]]:
    return [[label(c)] + [_fmt(vals.get(k, math.nan), 5) for k, _ in columns] for c, vals in scen.metrics.items()]


def _relative(path: Path, base: Path) -> str:
    return Path(os.path.relpath(Path(path).resolve(), base.resolve())).as_posix()


def _floor_section(scen: ScenarioResult) -> List[str]:
    out = ["### Actuator floor", ""]
    floor = scen.floor
    if floor is None or isinstance(floor, str):
        return out + [str(floor or "no actuator floor computed"), ""]
    out += [f"The least ISE any controller can reach here: the pitch-only manoeuvre with "
            f"+-{floor.torque_limit:g} N m held over each {floor.step:g} s step against the plant's "
            f"damping, restoring moment and the disturbance, optimized ({floor.method}). ISE floor "
            f"{_fmt(floor.ise_trapezoid, 5)} rad^2 s in the trapezoid rule of the indicators above "
            f"({_fmt(floor.ise, 5)} in the rectangle rule; a feasible sequence reaches "
            f"{_fmt(floor.ise_upper, 5)}, the time-optimal bang-bang manoeuvre "
            f"{_fmt(floor.bang_bang_ise, 5)}). ITSE floor {_fmt(floor.itse_trapezoid, 5)} rad^2 s^2.", ""]
    rows = [[label(c), _fmt(v["ise"], 5), _fmt(v["ise"] / floor.ise_trapezoid, 4)]
            for c, v in scen.metrics.items()]
    out += markdown_table(["controller", "ISE (rad^2 s)", "ISE / floor"], rows)
    return out + [""]


def _coupling_section(scen: ScenarioResult) -> List[str]:
    if not scen.coupling:
        return []
    out = ["### Master coupling (Jacobi, 1 and 2 steps of delay)", "",
           "`jacobi-direct`: a plain Jacobi master, the command reaches the plant one step late; "
           "`jacobi`: the exported system with a saturation FMU between controller and plant (what "
           "libcosim runs), two steps late. Compensated: the controller's delay predictor on, "
           "delay_steps set from the topology; uncompensated: delay_steps = 0. Errors from the "
           "plant's attitude.", ""]
    rows = []
    for (c, coupling), m in scen.coupling.items():
        gs = scen.metrics.get(c, {}).get("ise", math.nan)
        rows.append([label(c), f"`{coupling}`", _fmt(m["ise"], 5), _fmt(m["ise"] / gs, 4),
                     _fmt(m["ss_error_max"], 4), _fmt(m["time_in_saturation"], 4)])
    out += markdown_table(["controller", "coupling", "ISE (rad^2 s)", "ISE / Gauss-Seidel ISE",
                      "e max, last 20 % (rad)", "time in saturation (s)"], rows, "llrrrr")
    return out + [""]


def _vec(values: Sequence[float], scale: float = 1.0) -> str:
    return "[" + ", ".join(f"{v * scale:.4g}" for v in values) + "]"


def fault_label(entry: Mapping[str, Any]) -> str:
    """A fault of metrics.json's ``faults`` as ``kind`` and its own keys, in the file's units."""
    kind, deg = entry["kind"], 180.0 / math.pi
    if kind in ("sensor_dropout", "sensor_nan"):
        detail = f"signals {entry['signals']}"
    elif kind == "sensor_noise":
        detail = f"std {entry['attitude_std'] * deg:.4g} deg, {entry['omega_std'] * deg:.4g} deg/s"
    elif kind == "sensor_bias":
        detail = f"bias {_vec(entry['attitude_bias'], deg)} deg, {_vec(entry['omega_bias'], deg)} deg/s"
    elif kind == "actuator_stuck":
        value = entry.get("value")
        detail = f"{entry['axis']}, " + ("at the torque applied before" if value is None else f"at {value:g} N m")
    elif kind == "actuator_rate_limit":
        detail = f"{entry['axis']}, {entry['rate']:g} N m/s"
    elif kind == "torque_limit":
        detail = f"{entry['limit']:g} N m"
    elif kind == "disturbance_step":
        detail = f"{_vec(entry['torque'])} N m"
    else:
        detail = ""
    return f"`{kind}`" + (f" ({detail})" if detail else "")


def fault_window(entry: Mapping[str, Any]) -> str:
    """``[start, end)`` of a fault, in s (``end`` for one that lasts to the end of the run)."""
    end = "end" if entry.get("end") is None else f"{entry['end']:g}"
    return f"[{entry['start']:g}, {end})"


def recovery_cell(entry: Mapping[str, Any]) -> str:
    """A fault's recovery time after its end (s), or why there is none."""
    if entry.get("recovered") is None:
        return "n/a"
    if not entry["recovered"]:
        return "not recovered"
    return f"{entry['recovery_time_s']:.3g} s"


def _faults_section(faults: Optional[Mapping[str, Any]]) -> List[str]:
    if not faults or not faults.get("faults"):
        return []
    runs, per_controller = faults["fault_runs"], faults["faults"]
    controllers = list(per_controller)
    out = [f"## Fault recovery (`{runs['scenario']}`, Gauss-Seidel)", "",
           f"Each controller runs the fault scenario `{runs['scenario']}` once. Per fault: the time from "
           "the fault's end until the loop has recovered and, in parentheses, the largest attitude error "
           f"from the fault's start until then (rad). Definition: {runs['definition']}.", ""]
    rows = []
    for i, entry in enumerate(per_controller[controllers[0]]):
        cells = []
        for c in controllers:
            e = per_controller[c][i]
            peak = e.get("max_error_rad")
            cells.append(recovery_cell(e) + (f" ({_fmt(peak, 3)})" if peak is not None else ""))
        rows.append([fault_label(entry), fault_window(entry)] + cells)
    out += markdown_table(["fault", "window (s)"] + [label(c) for c in controllers], rows,
                          "ll" + "r" * len(controllers))
    return out + [""]


def _scenario_section(scen: ScenarioResult, base: Path) -> List[str]:
    from .figure_names import CAPTIONS
    out = [f"## {scen.name}", "", f"{scen.description} (stop time {scen.stop_time:g} s, step "
           f"{scen.step:g} s, torque limit +-{scen.torque_limit:g} N m).", ""]
    out += ["### Indicators (raw)", ""]
    out += markdown_table(["controller"] + [h for _, h in RAW_COLUMNS], _metric_rows(scen, RAW_COLUMNS))
    out += [""] + _floor_section(scen) + _coupling_section(scen)
    out += ["", "### Normalized indicators J_i / sum_j J_j (paper Fig. 5/12; smaller is better)", ""]
    norm_rows = [[label(c)] + [_fmt(v.get(m, math.nan), 4) for m in M.PAPER_INDICATORS]
                 for c, v in scen.normalized.items()]
    out += markdown_table(["controller"] + [m.upper() for m in M.PAPER_INDICATORS], norm_rows)
    out += ["", "### Saturation and torques", ""]
    out += markdown_table(["controller"] + [h for _, h in STATE_COLUMNS], _metric_rows(scen, STATE_COLUMNS))
    out += ["", "### Steady-state error (measured) and settling", ""]
    out += markdown_table(["controller"] + [h for _, h in STEADY_COLUMNS], _metric_rows(scen, STEADY_COLUMNS))
    out += ["", "Settling time: counted from the last setpoint change (0 s if none) until e stays "
            "within the band (1.05 x the steady-state maximum) to the end of the run.", ""]
    if scen.figures:
        out += ["### Figures", ""]
        for stem, path in scen.figures.items():
            caption = CAPTIONS.get(stem, stem)
            out += [f"**{caption}**", "", f"![{scen.name}: {caption}]({_relative(path, base)})", ""]
    return out


def _claims_section(claims: Sequence[ClaimCheck]) -> List[str]:
    out = ["## Paper claims, point by point", ""]
    rows = [[c.key, c.scenario, c.claim, c.criterion, c.measured, f"**{c.verdict}**"] for c in claims]
    out += markdown_table(["", "scenario", "paper", "criterion", "measured", "verdict"], rows, "llllll")
    n_ok = sum(1 for c in claims if c.reproduced)
    n_checked = sum(1 for c in claims if c.reproduced is not None)
    out += ["", f"{n_ok} of {n_checked} checked claims reproduced.", ""]
    return out


def _gains_section(scenarios: Sequence[ScenarioResult]) -> List[str]:
    out = ["## Gain tables (values used in the runs)", ""]
    controllers: List[str] = []
    for s in scenarios:
        controllers += [c for c in s.parameters if c not in controllers]
    for c in controllers:
        by_scen = {s.name: s.parameters[c] for s in scenarios if c in s.parameters}
        header, rows = gain_rows(c, by_scen)
        spec = CONTROLLERS[c]
        out += [f"### {label(c)}: `{c}` ({spec.params.__name__})", "", f"{spec.summary}.", ""]
        out += markdown_table(header, rows, "l" + "r" * (len(header) - 3) + "ll")
        out += [""]
    return out


def write_report(out_dir: PathLike, scenarios: Sequence[ScenarioResult],
                 claims: Optional[Sequence[ClaimCheck]] = None,
                 title: str = "Reproduction of the paper's simulation study (Sec. 4)",
                 notes: Sequence[str] = (), faults: Optional[Mapping[str, Any]] = None) -> Path:
    """Write ``<out_dir>/report.md`` atomically and return its path.

    ``claims`` defaults to ``check_claims`` of ``scenarios``; figure links are relative to
    ``out_dir``; ``notes`` are extra paragraphs placed after the introduction; ``faults`` (the
    ``faults`` and ``fault_runs`` of metrics.json) adds the fault-recovery table.
    """
    from ..cosim.results import write_files
    base = Path(out_dir)
    base.mkdir(parents=True, exist_ok=True)
    if claims is None:
        claims = check_claims({s.name: s for s in scenarios})
    lines = [f"# {title}", "",
             "Generated from the result files; every number below is measured from the runs.", "",
             "Definitions: attitude error e = |vee(log(R_d^T R))| (rad); pointing error = angle between "
             "the body x-axis and its desired direction R_d e1. ISE = int e^2 dt and ITSE = int t e^2 dt "
             "by the trapezoid rule on the samples (error -(1/12) sum h^3 f''; the 'quad. err. est.' "
             "columns evaluate it with second differences); CE = int |tau_applied|^2 dt as a left "
             "Riemann sum, exact because the applied torque is held constant over each step. "
             "Time in saturation: total length of the steps during which an applied torque sits at the "
             "limit (or differs from its command). Steady state: the last 20 % of the run (time "
             "average and maximum).", ""]
    for note in notes:
        lines += [note, ""]
    lines += _claims_section(claims)
    for scen in scenarios:
        lines += _scenario_section(scen, base)
    lines += _faults_section(faults)
    lines += _gains_section(scenarios)
    text = "\n".join(lines).rstrip("\n") + "\n"
    path = base / "report.md"
    write_files({path: lambda f: f.write(text)})
    return path
