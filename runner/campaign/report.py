"""A campaign's ``report.md``, its figures and the replay files of its worst runs.

- success rates per controller (with a 95 % Wilson interval), and how the failures split;
- ``figures/hist_ise.png`` and ``figures/hist_ss_error.png``: histograms of ISE and of the
  steady-state error maximum per controller; ``figures/scatter.png``: the steady-state error
  against each varied parameter, one panel each (failed runs as crosses); drawn like the study's
  figures (``runner.study.plots``: Agg canvas, its colours, palette PNGs);
- the worst runs of each controller (errors first, then the largest steady-state error), each
  with its scenario file ``replay/<name>.toml`` and the exact ``python -m runner run ...`` command
  that replays it: the file is the run's scenario text (parameters applied), so the replay
  computes bit for bit the same metrics.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ..study.plots import DPI, save_png, style
from .plan import PlannedRun
from .spec import Campaign

#: Worst runs listed (and given a replay file) per controller.
WORST = 5
REPLAY_DIR = "replay"


def wilson(passed: int, n: int, z: float = 1.96) -> Tuple[float, float]:
    """95 % Wilson score interval of a pass rate."""
    if n == 0:
        return (math.nan, math.nan)
    p = passed / n
    d = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / d
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (max(0.0, centre - half), min(1.0, centre + half))


def rates(cols: Mapping[str, Sequence[Any]], controllers: Sequence[str]) -> Dict[str, Dict[str, Any]]:
    """Per controller: runs, passed, failed, errors, rate and its interval."""
    out = {}
    for c in controllers:
        status = [s for s, cc in zip(cols["status"], cols["controller"]) if cc == c]
        n, ok = len(status), status.count("passed")
        lo, hi = wilson(ok, n)
        out[c] = {"runs": n, "passed": ok, "failed": status.count("failed"), "errors": status.count("error"),
                  "rate": ok / n if n else math.nan, "rate_low": lo, "rate_high": hi}
    return out


def _figure(size: Tuple[float, float]) -> Figure:
    fig = Figure(figsize=size, dpi=DPI)
    FigureCanvasAgg(fig)
    return fig


def _select(cols: Mapping[str, Sequence[Any]], controller: str, name: str) -> np.ndarray:
    return np.array([v for v, c in zip(cols[name], cols["controller"]) if c == controller], dtype=float)


def plot_histogram(cols: Mapping[str, Sequence[Any]], controllers: Sequence[str], metric: str, label: str,
                   path: Path) -> Path:
    """Histogram of ``metric`` per controller (finite values; log-spaced bins if they span > 10x)."""
    fig = _figure((9.0, 5.0))
    ax = fig.subplots()
    values = {c: _select(cols, c, metric) for c in controllers}
    finite = np.concatenate([v[np.isfinite(v)] for v in values.values()] + [np.array([])])
    positive = finite[finite > 0]
    log = positive.size > 1 and positive.max() > 10 * positive.min()
    if finite.size:
        bins: Any = (np.geomspace(positive.min(), positive.max(), 40) if log
                     else np.linspace(finite.min(), finite.max() + 1e-12, 40))
        for c in controllers:
            v = values[c][np.isfinite(values[c])]
            colour, name = style(c)
            ax.hist(v[v > 0] if log else v, bins=bins, histtype="step", lw=1.5, color=colour,
                    label=f"{name} ({v.size} finite)")
        if log:
            ax.set_xscale("log")
        ax.legend(fontsize=9)
    ax.set_xlabel(label)
    ax.set_ylabel("runs")
    ax.grid(True, alpha=0.3)
    ax.set_title(f"{label}: distribution over the campaign's runs")
    fig.tight_layout()
    return save_png(fig, path)


def plot_scatter(cols: Mapping[str, Sequence[Any]], controllers: Sequence[str], params: Sequence[str],
                 path: Path) -> Optional[Path]:
    """Steady-state error max against each numeric varied parameter (failed runs as crosses)."""
    numeric = [p for p in params if all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                        for v in cols[p] if v is not None)]
    if not numeric:
        return None
    ncol = min(4, len(numeric))
    nrow = math.ceil(len(numeric) / ncol)
    fig = _figure((3.6 * ncol, 3.0 * nrow + 0.6))
    axes = np.atleast_1d(fig.subplots(nrow, ncol, squeeze=False)).ravel()
    for ax, p in zip(axes, numeric):
        for c in controllers:
            x, y = _select(cols, c, p), _select(cols, c, "ss_error_max")
            ok = np.array([s == "passed" for s, cc in zip(cols["status"], cols["controller"]) if cc == c])
            colour, name = style(c)
            ax.scatter(x[ok], y[ok], s=6, color=colour, alpha=0.5, label=name)
            ax.scatter(x[~ok], np.where(np.isfinite(y[~ok]), y[~ok], np.nanmax(y) if np.any(np.isfinite(y)) else 1.0),
                       s=30, marker="x", color=colour)
        ax.set_xlabel(p, fontsize=8)
        ax.set_ylabel("ss error max (rad)", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(True, alpha=0.3)
    for ax in axes[len(numeric):]:
        ax.set_visible(False)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.suptitle("steady-state error max against each varied parameter (x: failed run)", fontsize=10, y=0.995)
    height = 3.0 * nrow + 0.6                        # inches: the title, the legend, the panels
    fig.legend(handles, labels, loc="upper center", ncol=len(controllers), fontsize=9, frameon=False,
               bbox_to_anchor=(0.5, 1.0 - 0.25 / height))
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 1.0 - 0.55 / height))
    return save_png(fig, path)


def worst(cols: Mapping[str, Sequence[Any]], controller: str, n: int = WORST) -> List[int]:
    """Row numbers of the controller's worst runs: errors, then failed, then by ss_error_max."""
    rows = [i for i, c in enumerate(cols["controller"]) if c == controller]
    rank = {"error": 0, "failed": 1, "passed": 2}

    def order(i: int) -> Tuple[int, float]:
        e = cols["ss_error_max"][i]
        return (rank[cols["status"][i]], -(e if e is not None and math.isfinite(e) else math.inf))

    return sorted(rows, key=order)[:n]


def replay_command(out: str, run: PlannedRun, algorithm: str) -> str:
    """The command that replays ``run`` from its scenario file in ``<out>/replay/``."""
    name = run.doc["name"]
    alg = f" --algorithm {algorithm}" if algorithm != "gauss-seidel" else ""
    return (f"python -m runner run {out}/{REPLAY_DIR}/{name}.toml --controller {run.controller}{alg} "
            f"--out {out}/{REPLAY_DIR}")


def _fmt(value: Any) -> str:
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.4g}"
    return "" if value is None else str(value)


def _rates_section(table: Mapping[str, Dict[str, Any]]) -> List[str]:
    lines = ["## Success rates", "",
             "| controller | runs | passed | failed | errors | pass rate | 95 % interval |", "|---|---|---|---|---|---|---|"]
    for c, r in table.items():
        lines.append(f"| {style(c)[1]} | {r['runs']} | {r['passed']} | {r['failed']} | {r['errors']} | "
                     f"{100 * r['rate']:.1f} % | {100 * r['rate_low']:.1f}-{100 * r['rate_high']:.1f} % |")
    return lines + [""]


def _metric_section(cols: Mapping[str, Sequence[Any]], controllers: Sequence[str]) -> List[str]:
    lines = ["## Metrics (completed runs)", "",
             "| controller | ISE median | ISE 95th pct | ISE max | ss error max median | 95th pct | max |",
             "|---|---|---|---|---|---|---|"]
    for c in controllers:
        ise, ss = _select(cols, c, "ise"), _select(cols, c, "ss_error_max")
        ise, ss = ise[np.isfinite(ise)], ss[np.isfinite(ss)]
        if not ise.size or not ss.size:
            lines.append(f"| {style(c)[1]} | | | | | | |")
            continue
        q = [np.percentile(ise, 50), np.percentile(ise, 95), ise.max(), np.percentile(ss, 50),
             np.percentile(ss, 95), ss.max()]
        lines.append(f"| {style(c)[1]} | " + " | ".join(f"{v:.4g}" for v in q) + " |")
    return lines + [""]


def worst_section(cols: Mapping[str, Sequence[Any]], campaign: Campaign, runs: Mapping[str, PlannedRun],
                  out: str) -> Tuple[List[str], Dict[Path, str]]:
    """The worst runs' lines and their replay files ({path: scenario text})."""
    lines = ["## Worst runs", "",
             f"Per controller the {WORST} worst (errors, then failed, then the largest steady-state error), "
             "each replayed exactly by its command (the run's scenario file, parameters applied).", ""]
    files: Dict[Path, str] = {}
    params = campaign.parameters
    for c in campaign.controllers:
        lines += [f"### {style(c)[1]}", ""]
        for i in worst(cols, c):
            run = runs[cols["key"][i]]
            files[Path(out) / REPLAY_DIR / f"{run.doc['name']}.toml"] = run.text
            values = ", ".join(f"{p} = {_fmt(cols[p][i])}" for p in params)
            lines.append(f"- run {run.index} (draw {run.draw}, seed {run.seed}, key `{run.key[:12]}`): "
                         f"**{cols['status'][i]}**{': ' + cols['message'][i] if cols['message'][i] else ''}; "
                         f"ISE {_fmt(cols['ise'][i])}, ss error max {_fmt(cols['ss_error_max'][i])} rad"
                         f"{'; ' + values if values else ''}")
            lines += ["", "  ```bash", f"  {replay_command(out, run, campaign.algorithm)}", "  ```", ""]
    return lines, files


def report_text(campaign: Campaign, cols: Mapping[str, Sequence[Any]], table: Mapping[str, Dict[str, Any]],
                figures: Mapping[str, Path], worst_lines: Sequence[str], facts: Sequence[str]) -> str:
    """The whole report.md."""
    lines = [f"# Campaign {campaign.name}", ""]
    if campaign.description:
        lines += [campaign.description, ""]
    criteria = ", ".join(f"{m} <= {b if b == 'acceptance' else f'{b:g}'}" for m, b in campaign.criteria)
    lines += [f"- campaign file: `{campaign.source}`; base scenario: `{campaign.scenario}`"
              + (f", stopped at {campaign.stop_time:g} s" if campaign.stop_time else ""),
              f"- controllers: {', '.join(campaign.controllers)}; {campaign.runs} draws per grid point, seed "
              f"{campaign.seed}; algorithm {campaign.algorithm}",
              f"- pass: the run completes (no FMU error), its metrics are finite and {criteria} "
              "(acceptance = 2 abs(eps) + 0.15 rad)",
              "- varied: " + (", ".join(f"`{n}` ~ {d.describe()}" for n, d in campaign.draws) or "nothing drawn")
              + ("; grid: " + ", ".join(f"`{n}` in {list(v)}" for n, v in campaign.grid) if campaign.grid else "")]
    lines += [f"- {f}" for f in facts] + [""]
    lines += _rates_section(table) + _metric_section(cols, campaign.controllers)
    lines += ["## Figures", ""] + [f"![{stem}](figures/{p.name})" for stem, p in figures.items()] + [""]
    lines += list(worst_lines)
    lines += ["All runs: `runs.parquet` / `runs.csv` (one row per run); each run's outcome: `runs/<key>.json`.", ""]
    return "\n".join(lines)
