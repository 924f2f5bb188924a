"""The README's measured tables, written from result files (never typed in).

``python -m runner readme [--results DIR] [--bench FILE] [--instructions FILE] [--mutation FILE]
[--fuzz FILE] [--readme README.md] [--block NAME ...] [--check]`` rewrites every block between
``<!-- begin: NAME -->`` and ``<!-- end: NAME -->`` in the README with the Markdown NAME made
from its source (``BLOCKS``); ``--block`` limits it to some blocks; ``--check`` changes nothing
and exits 1 naming every block that differs from what its source gives.

Blocks and sources (``SOURCES``):

- ``results`` (the study under Gauss-Seidel: ISE with its ratio to the actuator floor, ITSE, CE,
  saturation, steady state), ``coupling`` (the Jacobi-coupling runs beside them) and ``faults``
  (the recovery of every controller from each fault of ``faults_example``): ``DIR/metrics.json``,
  written by ``python -m runner compare --out DIR``;
- ``gains``: the defaults the FMUs ship, from the parameter dataclasses;
- ``speed``: ``benchmarks/results/latest.json`` (``python benchmarks/bench_suite.py``);
- ``instructions``: ``benchmarks/results/instructions.json`` (``python benchmarks/bench_instructions.py``);
- ``mutation``: ``benchmarks/results/mutation.json`` (``python benchmarks/mutation.py``);
- ``fuzz``: ``benchmarks/results/fuzz.json`` (``python -m runner fuzz --cases 10000 --json ...``).
- ``monte_carlo``: ``studies/results/monte_carlo.json`` (``python studies/monte_carlo.py`` after
  ``python -m runner campaign monte_carlo``); ``campaign_bench``: ``benchmarks/results/campaign.json``
  (``python benchmarks/bench_campaign.py``);
- ``six_dof``: ``studies/results/six_dof.json`` (``python studies/six_dof.py``).
- ``six_dof_speed``: ``benchmarks/results/bench_6dof.json`` (``python benchmarks/bench_6dof.py``).
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from dataclasses import dataclass
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple

from ..common.errors import UsageError
from ..common.tables import markdown_table
from . import readme_bench
from .report import fault_label, fault_window, label, recovery_cell

__all__ = ["BLOCKS", "SOURCES", "tables", "rewrite", "differing", "SCENARIO_TITLES"]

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


def faults_table(doc: Mapping[str, Any]) -> str:
    """Per fault of the fault scenario: its window and each controller's recovery time."""
    per_controller = doc.get("faults")
    if not per_controller:
        return "No fault runs in this study (`python -m runner compare --no-faults`).\n"
    controllers = list(per_controller)
    rows = [[fault_label(entry), fault_window(entry)] + [recovery_cell(per_controller[c][i]) for c in controllers]
            for i, entry in enumerate(per_controller[controllers[0]])]
    return _block(["fault", "window (s)"] + [label(c) for c in controllers], rows)


@dataclass(frozen=True)
class Source:
    """Where a block's numbers come from: the option naming the file, its default, what writes it."""

    option: str
    default: str
    writer: str


#: The sources of the blocks (``gains`` has none: it is read from the code).
SOURCES: Dict[str, Source] = {
    "results": Source("--results", "results/metrics.json", "python -m runner compare --out DIR"),
    "bench": Source("--bench", "benchmarks/results/latest.json", "python benchmarks/bench_suite.py"),
    "instructions": Source("--instructions", "benchmarks/results/instructions.json",
                           "python benchmarks/bench_instructions.py"),
    "mutation": Source("--mutation", "benchmarks/results/mutation.json", "python benchmarks/mutation.py"),
    "fuzz": Source("--fuzz", "benchmarks/results/fuzz.json",
                   "python -m runner fuzz --cases 10000 --json benchmarks/results/fuzz.json"),
    "monte_carlo": Source("--monte-carlo", "studies/results/monte_carlo.json",
                          "python -m runner campaign monte_carlo, then python studies/monte_carlo.py"),
    "campaign_bench": Source("--campaign-bench", "benchmarks/results/campaign.json",
                             "python benchmarks/bench_campaign.py"),
    "six_dof": Source("--six-dof", "studies/results/six_dof.json", "python studies/six_dof.py"),
    "six_dof_speed": Source("--six-dof-speed", "benchmarks/results/bench_6dof.json", "python benchmarks/bench_6dof.py"),
}

#: block -> (its source, or None for the code; the function that makes it from the source's JSON).
BLOCKS: Dict[str, Tuple[Optional[str], Callable[..., str]]] = {
    "results": ("results", results_table), "coupling": ("results", coupling_table),
    "faults": ("results", faults_table), "gains": (None, gains_table),
    "speed": ("bench", readme_bench.speed_block), "instructions": ("instructions", readme_bench.instructions_block),
    "mutation": ("mutation", readme_bench.mutation_block), "fuzz": ("fuzz", readme_bench.fuzz_block),
    "monte_carlo": ("monte_carlo", readme_bench.monte_carlo_block),
    "campaign_bench": ("campaign_bench", readme_bench.campaign_bench_block),
    "six_dof": ("six_dof", readme_bench.six_dof_block),
    "six_dof_speed": ("six_dof_speed", readme_bench.six_dof_speed_block),
}


def _load(source: str, path: Path) -> Any:
    """A source's JSON; UsageError (one line, exit 2) naming the file and what writes it."""
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UsageError(f"{path}: not found (written by `{SOURCES[source].writer}`)") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise UsageError(f"{path}: not a {source} file ({exc})") from None


def source_path(name: str, paths: Mapping[str, Path]) -> Optional[Path]:
    """The file block ``name`` is made from (None: from the code); ``paths[source]`` is a source's
    file (default ``SOURCES[source].default``), for ``results`` also a study's directory."""
    source = BLOCKS[name][0]
    if source is None:
        return None
    path = Path(paths.get(source, SOURCES[source].default))
    return path / "metrics.json" if source == "results" and path.suffix != ".json" else path


def tables(paths: Mapping[str, Path], names: Optional[Sequence[str]] = None) -> Dict[str, str]:
    """The blocks ``names`` (default all) from their sources (``source_path``)."""
    names = list(BLOCKS) if names is None else list(names)
    unknown = [n for n in names if n not in BLOCKS]
    if unknown:
        raise UsageError(f"no block {', '.join(unknown)} (blocks: {', '.join(BLOCKS)})")
    docs: Dict[str, Any] = {}
    out = {}
    for name in names:
        source, make = BLOCKS[name]
        if source is None:
            out[name] = make({})
            continue
        path = source_path(name, paths)
        assert path is not None
        if source not in docs:
            docs[source] = _load(source, path)
        out[name] = make(docs[source]) if source == "results" else make(docs[source], path.as_posix())
    return out


def _bodies(text: str) -> Dict[str, str]:
    return {m.group("name"): m.group("body") for m in _MARK.finditer(text)}


def rewrite(text: str, blocks: Mapping[str, str]) -> str:
    """``text`` with each block of ``blocks`` replaced (the others kept); UsageError if a block's
    markers are missing."""
    missing = sorted(set(blocks) - set(_bodies(text)))
    if missing:
        raise UsageError(f"README has no block {', '.join(missing)} (<!-- begin: NAME --> ... <!-- end: NAME -->)")
    return _MARK.sub(lambda m: m.group(1) + blocks.get(m.group("name"), m.group("body")) + m.group(4), text)


def differing(text: str, blocks: Mapping[str, str]) -> List[str]:
    """The blocks of ``blocks`` whose text in ``text`` is not what their source gives."""
    bodies = _bodies(text)
    return [name for name, body in blocks.items() if bodies.get(name) != body]
