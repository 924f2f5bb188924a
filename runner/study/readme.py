"""The README's measured tables, written from a study's ``metrics.json`` (never typed in).

``python -m runner readme [--results DIR] [--readme README.md] [--check]`` rewrites every block
between ``<!-- begin: NAME -->`` and ``<!-- end: NAME -->`` in the README with the table NAME
made from ``DIR/metrics.json`` (written by ``python -m runner compare --out DIR``); ``--check``
changes nothing and exits 1 if a block differs from what the results give.

Blocks: ``results`` (the study under Gauss-Seidel: ISE with its ratio to the actuator floor,
ITSE, CE, saturation, steady state), ``coupling`` (the Jacobi-coupling runs beside them) and
``gains`` (the defaults the FMUs ship, from the parameter dataclasses).
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any, Callable, Dict, List, Mapping

from ..common.errors import UsageError
from ..common.tables import markdown_table
from .report import label

__all__ = ["BLOCKS", "tables", "rewrite", "SCENARIO_TITLES"]

#: How the paper scenarios are titled in the README tables.
SCENARIO_TITLES = {"scenario1": "1 (theta_d = 90 deg, 800 s)",
                   "scenario2": "2 (+75 deg, then -75 deg at 500 s)"}
_MARK = re.compile(r"(<!-- begin: (?P<name>[a-z_]+) -->\n)(?P<body>.*?)(<!-- end: (?P=name) -->)", re.S)


def _g(value: Any, digits: int = 3) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "n/a"
    v = float(value)
    if v != 0.0 and (abs(v) >= 10 ** digits):
        return f"{v:.0f}"
    return f"{v:.{digits}g}"


def _rows(doc: Mapping[str, Any], make: Callable[[str, str, Mapping[str, Any]], List[List[str]]]) -> List[List[str]]:
    out: List[List[str]] = []
    for scenario, per_controller in doc["metrics"].items():
        first = True
        for controller, m in per_controller.items():
            for row in make(scenario, controller, m):
                out.append([SCENARIO_TITLES.get(scenario, scenario) if first else ""] + row)
                first = False
    return out


def _block(header: List[str], rows: List[List[str]]) -> str:
    """A README block: the Markdown table, columns without alignment marks."""
    return "\n".join(markdown_table(header, rows, "-" * len(header))) + "\n"


def results_table(doc: Mapping[str, Any]) -> str:
    """Gauss-Seidel study: one row per scenario and controller, plus the scenario's floor."""
    floors = doc.get("floor", {})

    def make(scenario: str, controller: str, m: Mapping[str, Any]) -> List[List[str]]:
        floor = floors.get(scenario)
        ratio = m["ise"] / floor if floor else None
        return [[label(controller), _g(m["ise"]), _g(ratio), _g(m["itse"], 4), _g(m["ce"], 4),
                 _g(m["time_in_saturation"], 2), f"{_g(m['ss_error_mean'], 2)} / {_g(m['ss_error_max'], 2)}"]]
    rows = _rows(doc, make)
    for scenario, floor in floors.items():
        if floor is not None:
            rows.append([SCENARIO_TITLES.get(scenario, scenario), "actuator floor", _g(floor), "1", "", "", "", ""])
    return _block(["scenario", "controller", "ISE (rad^2 s)", "ISE / floor", "ITSE (rad^2 s^2)",
                   "CE (N^2 m^2 s)", "saturated (s)", "steady e mean / max (rad)"], rows)


def coupling_table(doc: Mapping[str, Any]) -> str:
    """The Jacobi-coupling runs (compensated, and the proposed controller uncompensated)."""
    coupling = doc.get("coupling", {})

    def make(scenario: str, controller: str, m: Mapping[str, Any]) -> List[List[str]]:
        out = []
        for key, c in coupling.get(scenario, {}).items():
            who, _, coupling_name = key.partition("/")
            if who != controller:
                continue
            out.append([label(controller), f"`{coupling_name}`", _g(c["ise"]), _g(c["ise"] / m["ise"]),
                        _g(c["ss_error_max"], 2), _g(c["time_in_saturation"], 2)])
        return out
    return _block(["scenario", "controller", "coupling", "ISE (rad^2 s)", "ISE / Gauss-Seidel ISE",
                   "steady e max (rad)", "saturated (s)"], _rows(doc, make))


#: The parameters the gain study tunes, per controller (studies/gain_sweep.py), for the gain table.
TUNED = {
    "proposed": ("eps", "eps_sign", "k1", "k3", "A1", "B", "Gamma", "beta", "K_lam", "rate_filter_time"),
    "comparison1": ("eps", "eps_sign", "K1_rates", "K1_alpha", "K2_y", "K2_z", "rate_filter_time"),
    "comparison2": ("eps", "eps_sign", "K1_rates", "K1_alpha", "K_w", "L", "K_chi", "rate_filter_time"),
}


def gains_table(doc: Mapping[str, Any]) -> str:
    """The defaults the FMUs ship (the code's parameter dataclasses), tuned and shared ones."""
    from dataclasses import fields

    from auvtf.registry import CONTROLLERS
    rows = []
    for controller, names in TUNED.items():
        info = {f.name: f for f in fields(CONTROLLERS[controller].params)}
        for i, name in enumerate(names + ("rate_command_limit", "delay_steps")):
            f = info[name]
            value = f.default if not isinstance(f.default, float) else _g(f.default, 6)
            rows.append([label(controller) if i == 0 else "", f"`{name}`", f"{value}", f.metadata["unit"] or "-"])
    return _block(["controller", "parameter", "default", "unit"], rows)


BLOCKS: Dict[str, Callable[[Mapping[str, Any]], str]] = {"results": results_table, "coupling": coupling_table,
                                                          "gains": gains_table}


def tables(results_dir: Path) -> Dict[str, str]:
    """Every block's table from ``results_dir/metrics.json``."""
    path = Path(results_dir) / "metrics.json"
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UsageError(f"{path}: not found (run `python -m runner compare --out {results_dir}` first)") from None
    except json.JSONDecodeError as exc:
        raise UsageError(f"{path}: not a metrics file ({exc})") from None
    return {name: make(doc) for name, make in BLOCKS.items()}


def rewrite(text: str, blocks: Mapping[str, str]) -> str:
    """``text`` with each marked block replaced; UsageError if a block's markers are missing."""
    found = {m.group("name") for m in _MARK.finditer(text)}
    missing = sorted(set(blocks) - found)
    if missing:
        raise UsageError(f"README has no block {', '.join(missing)} (<!-- begin: NAME --> ... <!-- end: NAME -->)")
    return _MARK.sub(lambda m: m.group(1) + blocks.get(m.group("name"), m.group("body")) + m.group(4), text)
