"""The 6-DOF plant (roll free, docs/plant6dof.md): every controller on Scenario 1 and 2, with the
gravity-tilt roll loop (``roll_control = "gravity_tilt"``, the 6-DOF scenarios' default) and with
the paper's law (``roll_control = "paper"``).

    python studies/six_dof.py        # writes studies/results/six_dof.{json,md} and six_dof_*.png

Each run goes through the FMUs (``runner.cosim.master.simulate``, Gauss-Seidel, the bundled
``scenario1_6dof`` / ``scenario2_6dof`` with their ``[plant]`` and ``[controller]`` tables, then
``roll_control`` set); build them first (``python -m runner build``). Per run, over two windows
(Scenario 1 from t = 300 s to the end; both scenarios over the last 20 % of the run):

- ``attitude_max`` / ``attitude_mean``: the full attitude error |vee(log(R_d^T R))| from the
  controller's outputs ``err_x, err_y, err_z`` (rad; equal to the plant-side error of
  ``runner.study.metrics.attitude_error`` as long as the delay predictor is off, the default);
- ``pointing_max`` / ``pointing_mean``: angle between the body x axis and its desired direction
  (``runner.study.metrics.pointing_error``, rad);
- ``roll_rate_max``: max |omega_x| (rad/s); ``phi_max``: max |phi| (rad; the plant's ZYX Euler
  angle, undefined by the attitude alone near theta = 90 deg, where only phi - psi is);

and over the whole run: the time saturated (``runner.study.metrics.compute_metrics``'s
``time_in_saturation``: |clipped command| at the torque limit), the final attitude and pointing
errors, the final position (NED x, y, z, m), the wall time, and ``diverged``: a non-finite value,
a run that ended early, or an attitude error above 1 rad anywhere in the last 20 %.

Targets (the proposed controller with the gravity-tilt loop): Scenario 1 from 300 s pointing
max <= 0.05 rad and attitude max <= 0.15 rad; Scenario 2 does not diverge. The JSON feeds the
README's ``six_dof`` block (``python -m runner readme``); the figures are the roll angle and rate
(``runner.study.plots.plot_roll``) and the path (``plot_trajectory``) of the gravity-tilt runs.
"""

from __future__ import annotations

import datetime
import json
import math
import sys
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Sequence

from common import git_commit  # first: it puts fmu_src and the repository on sys.path

import numpy as np  # noqa: E402

from auvtf.registry import CONTROLLERS  # noqa: E402
from runner.common.errors import SimulationError  # noqa: E402
from runner.common.files import write_files  # noqa: E402
from runner.cosim import master, scenarios  # noqa: E402
from runner.study import metrics as M  # noqa: E402
from runner.study import plots  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"
SCENARIOS = {1: "scenario1_6dof", 2: "scenario2_6dof"}
LAWS = ("gravity_tilt", "paper")
FROM_S1 = 300.0                 # s: Scenario 1's window starts here
DIVERGED_ERROR = 1.0            # rad: "diverged" above this in the last 20 %
TARGETS = (
    # (scenario number, window, measure, limit): the proposed controller with the gravity-tilt loop.
    (1, "from_300s", "pointing_max", 0.05),
    (1, "from_300s", "attitude_max", 0.15),
    (2, None, "diverged", False),
)
TARGET_CONTROLLER, TARGET_LAW = "proposed", "gravity_tilt"


def _f(x: Any) -> Optional[float]:
    """A JSON number (None if not finite)."""
    v = float(x)
    return v if math.isfinite(v) else None


def window_stats(cols: Mapping[str, np.ndarray], mask: np.ndarray) -> Dict[str, Optional[float]]:
    """The window's attitude and pointing errors, roll rate and roll angle (rad, rad/s)."""
    att = np.linalg.norm(np.stack([cols[f"controller.err_{a}"] for a in "xyz"], axis=1), axis=1)[mask]
    point = M.pointing_error(cols)[mask]
    return {"start_s": _f(cols["time"][mask][0]), "attitude_max": _f(np.max(att)), "attitude_mean": _f(np.mean(att)),
            "pointing_max": _f(np.max(point)), "pointing_mean": _f(np.mean(point)),
            "roll_rate_max": _f(np.max(np.abs(cols["plant.omega_x"][mask]))),
            "phi_max": _f(np.max(np.abs(cols["plant.phi"][mask])))}


def measure(number: int, cols: Mapping[str, np.ndarray], limit: float, partial: Optional[str]) -> Dict[str, Any]:
    """The run's entry (module docstring) from its columns."""
    t = np.asarray(cols["time"])
    att = np.linalg.norm(np.stack([cols[f"controller.err_{a}"] for a in "xyz"], axis=1), axis=1)
    last = M.steady_state_window(t)
    finite = bool(all(np.all(np.isfinite(v)) for v in cols.values()))
    with np.errstate(all="ignore"):
        sat = M.compute_metrics(cols, limit).as_dict()["time_in_saturation"] if finite else math.nan
        entry: Dict[str, Any] = {
            "finite": finite, "partial": partial,
            "diverged": bool(not finite or partial is not None or not np.all(att[last] <= DIVERGED_ERROR)),
            "time_saturated_s": _f(sat),
            "final": {"time_s": _f(t[-1]), "attitude_error": _f(att[-1]), "pointing_error": _f(M.pointing_error(cols)[-1]),
                      "x": _f(cols["plant.x"][-1]), "y": _f(cols["plant.y"][-1]), "z": _f(cols["plant.z"][-1])},
            "from_300s": window_stats(cols, t >= FROM_S1) if number == 1 else None,
            "last_20pct": window_stats(cols, last)}
    return entry


def run(number: int, controller: str, law: str) -> Dict[str, Any]:
    """One run through the FMUs; its entry and (under ``columns``) its columns."""
    spec = scenarios.load(SCENARIOS[number])
    params = dict(spec.controller_overrides(controller), roll_control=law)
    try:
        result = master.simulate(spec.scenario, controller, params, spec.plant_overrides())
        names, data, wall, partial = result.names, result.data, result.wall_time, None
    except SimulationError as exc:
        part = getattr(exc, "partial", None)
        if part is None or not len(getattr(part, "data", ())):
            raise
        names, data, wall, partial = part.names, part.data, part.wall_time, str(exc)
    cols = {n: np.asarray(data[:, i], dtype=np.float64) for i, n in enumerate(names)}
    entry = {"scenario": SCENARIOS[number], "number": number, "controller": controller, "roll_control": law,
             "wall_time_s": round(float(wall), 3), **measure(number, cols, spec.scenario.torque_limit, partial)}
    return {"entry": entry, "columns": cols}


def targets(entries: Sequence[Mapping[str, Any]]) -> List[Dict[str, Any]]:
    """The targets (``TARGETS``) against the runs."""
    out = []
    for number, window, key, limit in TARGETS:
        e = next(r for r in entries if r["number"] == number and r["controller"] == TARGET_CONTROLLER
                 and r["roll_control"] == TARGET_LAW)
        if window is None:
            value, met, relation = e[key], e[key] == limit, "is"
        else:
            value = e[window][key]
            met, relation = value is not None and value <= limit, "<="
        out.append({"scenario": SCENARIOS[number], "controller": TARGET_CONTROLLER, "roll_control": TARGET_LAW,
                    "window": window, "measure": key, "relation": relation, "limit": limit, "value": value,
                    "met": bool(met)})
    return out


def _n(x: Any, digits: int = 3) -> str:
    return "n/a" if x is None else f"{x:.{digits}g}"


def markdown(doc: Mapping[str, Any]) -> str:
    """six_dof.md: every run's numbers, the targets and the figures."""
    lines = ["# The 6-DOF plant: the gravity-tilt roll loop against the paper's law", "",
             f"Generated by `python studies/six_dof.py` (commit {doc['commit']}, {doc['finished_utc']}); "
             "the procedure is in its docstring. Errors in rad, rates in rad/s, times in s, positions in m (NED).", ""]
    for window, title in (("from_300s", "Scenario 1 from t = 300 s"), ("last_20pct", "last 20 % of each run")):
        lines += [f"## {title}", "",
                  "| scenario | controller | roll_control | attitude max | attitude mean | pointing max | "
                  "pointing mean | max abs roll rate | max abs phi |", "|---|---|---|---|---|---|---|---|---|"]
        for r in doc["runs"]:
            w = r[window]
            if w is None:
                continue
            lines.append(f"| {r['scenario']} | {r['controller']} | {r['roll_control']} | {_n(w['attitude_max'])} | "
                         f"{_n(w['attitude_mean'])} | {_n(w['pointing_max'])} | {_n(w['pointing_mean'])} | "
                         f"{_n(w['roll_rate_max'])} | {_n(w['phi_max'])} |")
        lines.append("")
    lines += ["## Whole run", "",
              "| scenario | controller | roll_control | saturated | final attitude error | final pointing error | "
              "final x, y, z | diverged | wall |", "|---|---|---|---|---|---|---|---|---|"]
    for r in doc["runs"]:
        f = r["final"]
        lines.append(f"| {r['scenario']} | {r['controller']} | {r['roll_control']} | {_n(r['time_saturated_s'])} | "
                     f"{_n(f['attitude_error'])} | {_n(f['pointing_error'])} | "
                     f"{_n(f['x'], 4)}, {_n(f['y'], 4)}, {_n(f['z'], 4)} | {'yes' if r['diverged'] else 'no'} | "
                     f"{r['wall_time_s']:.2f} |")
    lines += ["", "## Targets", ""]
    for t in doc["targets"]:
        value = _n(t["value"], 4) if isinstance(t["value"], float) else t["value"]
        lines.append(f"- {t['scenario']}, {t['controller']}, {t['roll_control']}"
                     f"{', ' + t['window'] if t['window'] else ''}: {t['measure']} = {value} "
                     f"({t['relation']} {t['limit']}): {'met' if t['met'] else '**not met**'}")
    lines += ["", "## Figures (gravity-tilt runs)", ""]
    lines += [f"![{name}]({name})" for name in doc["figures"]]
    lines += ["", "phi is the plant's ZYX Euler angle: in Scenario 1's vertical dive (theta near 90 deg) it is "
              "not defined by the attitude alone, so its maximum there says little; the roll rate and the "
              "attitude error do.", ""]
    return "\n".join(lines)


def figures(runs: Mapping[int, Mapping[str, Mapping[str, np.ndarray]]]) -> List[str]:
    """The roll and path figures of each scenario's gravity-tilt runs, into RESULTS."""
    names = []
    for number, by_controller in runs.items():
        title = f"{SCENARIOS[number]}, roll_control = gravity_tilt"
        for stem, draw in (("roll", plots.plot_roll), ("trajectory", plots.plot_trajectory)):
            path = draw(by_controller, RESULTS / f"six_dof_scenario{number}_{stem}.png", title)
            names.append(path.name)
    return names


def main(argv: Optional[Sequence[str]] = None) -> int:
    entries: List[Dict[str, Any]] = []
    tilt_runs: Dict[int, Dict[str, Mapping[str, np.ndarray]]] = {}
    for number in SCENARIOS:
        for law in LAWS:
            for controller in CONTROLLERS:
                r = run(number, controller, law)
                e = r["entry"]
                entries.append(e)
                if law == TARGET_LAW:
                    tilt_runs.setdefault(number, {})[controller] = r["columns"]
                print(f"{e['scenario']} / {controller} / {law}: final {_n(e['final']['attitude_error'])} rad, "
                      f"saturated {_n(e['time_saturated_s'])} s, {'DIVERGED' if e['diverged'] else 'ok'}, "
                      f"{e['wall_time_s']:.2f} s", flush=True)
    RESULTS.mkdir(parents=True, exist_ok=True)
    doc = {"study": "six_dof", "generated_by": "python studies/six_dof.py", "commit": git_commit(),
           "finished_utc": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
           "algorithm": "gauss-seidel", "from_s1_s": FROM_S1, "diverged_error_rad": DIVERGED_ERROR,
           "runs": entries, "targets": targets(entries), "figures": figures(tilt_runs)}
    write_files({RESULTS / "six_dof.json": (json.dumps(doc, indent=1) + "\n").encode(),
                 RESULTS / "six_dof.md": markdown(doc).encode()})
    for t in doc["targets"]:
        print(f"target {t['scenario']} {t['measure']}: {t['value']} ({'met' if t['met'] else 'NOT MET'})")
    print(f"wrote {RESULTS / 'six_dof.json'}, {RESULTS / 'six_dof.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
