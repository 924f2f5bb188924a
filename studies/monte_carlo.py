"""The Monte Carlo study's summary: success rates per controller and what the failures share.

    python -m runner campaign monte_carlo --out results/campaigns/monte_carlo   # the runs (resumable)
    python studies/monte_carlo.py --campaign results/campaigns/monte_carlo      # this summary

Reads the campaign's table (``runs.parquet``) and ``campaign.json`` and writes
``studies/results/monte_carlo.md`` and ``studies/results/monte_carlo.json`` (the rates the README's
number is generated from): per controller the runs, passed, failed and errors with a 95 % Wilson
interval; for the failed runs the bounds they missed, the pass rate per quartile of every drawn
parameter (what the failures have in common shows as a quartile with a low rate), the parameters'
medians among failed and passed runs, and how many failed draws failed for every controller.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
from collections import Counter
from pathlib import Path
from typing import Any, Dict, List, Mapping, Sequence

from common import ROOT, git_commit  # first: it puts fmu_src and the repository on sys.path
from runner.campaign.report import wilson  # noqa: E402
from runner.campaign.store import read_parquet  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"
TARGET = ("proposed", 0.99)
#: Tighter bounds on the steady-state error maximum (rad) the summary also reports pass rates for:
#: the gain study's nominal bound (studies/README.md) and 2 abs(eps), the transverse-function
#: method's residual at the default eps = 0.1.
TIGHTER = (0.05, 0.1, 0.2)
META = {"index", "key", "controller", "grid", "draw", "seed", "status", "passed", "message", "worker",
        "phi0_deg", "theta0_deg", "psi0_deg"}


def rates(t: Mapping[str, List[Any]], controllers: Sequence[str]) -> Dict[str, Dict[str, Any]]:
    out = {}
    for c in controllers:
        st = [s for s, cc in zip(t["status"], t["controller"]) if cc == c]
        n, ok = len(st), st.count("passed")
        lo, hi = wilson(ok, n)
        out[c] = {"runs": n, "passed": ok, "failed": st.count("failed"), "errors": st.count("error"),
                  "rate": ok / n if n else math.nan, "rate_low": lo, "rate_high": hi}
    return out


def quartile_rates(t: Mapping[str, List[Any]], c: str, params: Sequence[str]) -> Dict[str, List[float]]:
    """Pass rate of ``c`` in each quartile of every parameter (over that controller's runs)."""
    rows = [i for i, cc in enumerate(t["controller"]) if cc == c]
    out = {}
    for p in params:
        values = sorted(t[p][i] for i in rows)
        cuts = [values[int(len(values) * q / 4)] for q in (1, 2, 3)] if values else []
        bins: List[List[bool]] = [[], [], [], []]
        for i in rows:
            b = sum(t[p][i] >= cut for cut in cuts)
            bins[b].append(t["status"][i] == "passed")
        out[p] = [sum(b) / len(b) if b else math.nan for b in bins]
    return out


def tighter(t: Mapping[str, List[Any]], controllers: Sequence[str]) -> Dict[str, Dict[str, float]]:
    """Per controller: the fraction of runs that complete with ss_error_max <= each TIGHTER bound,
    and the steady-state error's median, 99th percentile and maximum."""
    out: Dict[str, Dict[str, float]] = {}
    for c in controllers:
        ss = sorted(v for v, cc, st in zip(t["ss_error_max"], t["controller"], t["status"]) if cc == c and st != "error")
        n = sum(1 for cc in t["controller"] if cc == c)
        row = {f"<= {b:g}": sum(v <= b for v in ss) / n if n else math.nan for b in TIGHTER}
        if ss:
            row.update(median=statistics.median(ss), p99=ss[min(len(ss) - 1, int(0.99 * len(ss)))], max=ss[-1])
        out[c] = row
    return out


def _pearson(x: Sequence[float], y: Sequence[float]) -> float:
    mx, my = statistics.fmean(x), statistics.fmean(y)
    sxy = sum((a - mx) * (b - my) for a, b in zip(x, y))
    sxx, syy = sum((a - mx) ** 2 for a in x), sum((b - my) ** 2 for b in y)
    return sxy / math.sqrt(sxx * syy) if sxx > 0 and syy > 0 else math.nan


def correlations(t: Mapping[str, List[Any]], controllers: Sequence[str], params: Sequence[str]) -> Dict[str, Any]:
    """Pearson r of the steady-state error maximum with every drawn parameter, the initial Euler
    angles and |phi0 - psi0| (at theta = 90 deg roll and yaw turn about the same vertical axis, the
    one the locked roll cannot turn: the initial twist about it), per controller (completed runs);
    and r between the controllers' errors on the same draws."""
    cols = dict(t)
    cols["|phi0_deg - psi0_deg|"] = [abs(a - b) for a, b in zip(t["phi0_deg"], t["psi0_deg"])]
    names = list(params) + ["phi0_deg", "theta0_deg", "psi0_deg", "|phi0_deg - psi0_deg|"]
    out: Dict[str, Any] = {}
    by_draw: Dict[str, Dict[int, float]] = {}
    for c in controllers:
        rows = [i for i, cc in enumerate(t["controller"]) if cc == c and t["status"][i] != "error"]
        y = [t["ss_error_max"][i] for i in rows]
        out[c] = dict(sorted(((n, _pearson([cols[n][i] for i in rows], y)) for n in names),
                             key=lambda kv: -abs(kv[1]) if math.isfinite(kv[1]) else 0.0))
        by_draw[c] = {t["draw"][i]: t["ss_error_max"][i] for i in rows}
    pairs = {}
    for a in controllers:
        for b in controllers:
            if a < b:
                common = sorted(set(by_draw[a]) & set(by_draw[b]))
                pairs[f"{a} / {b}"] = _pearson([by_draw[a][d] for d in common], [by_draw[b][d] for d in common])
    return {"ss_error_max": out, "between_controllers": pairs}


def failures(t: Mapping[str, List[Any]], controllers: Sequence[str], params: Sequence[str]) -> Dict[str, Any]:
    out: Dict[str, Any] = {}
    for c in controllers:
        rows = [i for i, cc in enumerate(t["controller"]) if cc == c]
        bad = [i for i in rows if t["status"][i] != "passed"]
        good = [i for i in rows if t["status"][i] == "passed"]
        kinds = Counter(_kind(t["message"][i]) for i in bad)
        med = {p: {"failed": statistics.median(t[p][i] for i in bad) if bad else math.nan,
                   "passed": statistics.median(t[p][i] for i in good) if good else math.nan} for p in params}
        out[c] = {"count": len(bad), "kinds": dict(kinds.most_common()), "quartile_pass_rates": quartile_rates(t, c, params),
                  "medians": med, "draws": sorted(t["draw"][i] for i in bad),
                  "worst_ss_error_max": max((t["ss_error_max"][i] for i in bad), default=math.nan)}
    return out


def _kind(message: str) -> str:
    """A failure's kind: the metric whose bound it missed, or the error's first words."""
    if not message:
        return "unknown"
    return message.split(" = ")[0] + " bound" if " = " in message and " > " in message else " ".join(message.split()[:6])


def summary(directory: Path, note: str, at: str) -> Dict[str, Any]:
    t = read_parquet(directory / "runs.parquet")
    manifest = json.loads((directory / "campaign.json").read_text())
    controllers = manifest["controllers"]
    params = [k for k in t if k not in META and k.split(".")[0] in ("disturbance", "initial", "plant", "noise",
                                                                     "setpoint", "controller", "fault")]
    r = rates(t, controllers)
    peaks = []
    for key in t["key"]:
        try:
            peaks.append(json.loads((directory / "runs" / f"{key}.json").read_text()).get("worker_peak_mb") or 0.0)
        except (OSError, ValueError):
            pass
    target_rate = r.get(TARGET[0], {}).get("rate", math.nan)
    return {"campaign": manifest["campaign"], "source": manifest["source"], "scenario": manifest["scenario"],
            "runs_per_controller": manifest["runs_per_grid_point"], "seed": manifest["seed"],
            "planned": manifest["planned"], "in_table": len(t["key"]), "fmus": manifest["fmus"],
            "engine": manifest["engine"], "wall_time_s": manifest["wall_time"], "commit": at or git_commit(), "note": note,
            "criterion": "completes, finite metrics, ss_error_max <= 2 abs(eps) + 0.15 rad (last 20 % of the run)",
            "rates": r, "target": {"controller": TARGET[0], "rate": TARGET[1], "met": bool(target_rate >= TARGET[1])},
            "failures": failures(t, controllers, params), "parameters": params,
            "worker_peak_mb_max": max(peaks, default=math.nan), "tighter": tighter(t, controllers),
            "correlations": correlations(t, controllers, params)}


def markdown(s: Mapping[str, Any]) -> str:
    lines = ["# Monte Carlo study of Scenario 1 (generated by studies/monte_carlo.py)", "",
             f"Campaign `{s['campaign']}` (`{s['source']}`): {s['runs_per_controller']} draws per controller, seed "
             f"{s['seed']}, the same draws for every controller; {s['in_table']} of {s['planned']} planned runs in the "
             f"table. Pass: {s['criterion']}. Computed at commit {s['commit']} on {s['engine']}, "
             f"{s['wall_time_s'] / 60:.1f} min wall for the runs of the last session; the largest worker "
             f"peak memory {s['worker_peak_mb_max']:.0f} MB. {s['note']}", "",
             "| controller | runs | passed | failed | errors | pass rate | 95 % interval |", "|---|---|---|---|---|---|---|"]
    for c, r in s["rates"].items():
        lines.append(f"| {c} | {r['runs']} | {r['passed']} | {r['failed']} | {r['errors']} | {100 * r['rate']:.1f} % | "
                     f"{100 * r['rate_low']:.1f}-{100 * r['rate_high']:.1f} % |")
    t = s["target"]
    lines += ["", f"Target: {t['controller']} passes >= {100 * t['rate']:.0f} % of its runs: "
                  f"**{'met' if t['met'] else 'not met'}**.", "", "## Tighter bounds", "",
              "The steady-state error maximum (rad, last 20 % of the run) and the fraction of runs within "
              "tighter bounds than the criterion's: 0.05 rad (the gain study's nominal bound), 0.1 rad and "
              "2 abs(eps) = 0.2 rad (the method's residual).", "",
              "| controller | median | 99th pct | max | " + " | ".join(f"<= {b:g} rad" for b in TIGHTER) + " |",
              "|---|---|---|---|" + "---|" * len(TIGHTER)]
    for c, row in s["tighter"].items():
        lines.append(f"| {c} | {row.get('median', math.nan):.3g} | {row.get('p99', math.nan):.3g} | "
                     f"{row.get('max', math.nan):.3g} | " + " | ".join(f"{100 * row[f'<= {b:g}']:.1f} %" for b in TIGHTER) + " |")
    lines += ["", "## What the large steady-state errors have in common", "",
              "Pearson r of the steady-state error maximum with the drawn parameters and the initial "
              "attitude, per controller (the five largest |r|):", ""]
    for c, rs in s["correlations"]["ss_error_max"].items():
        lines.append(f"- {c}: " + ", ".join(f"`{n}` {r:+.2f}" for n, r in list(rs.items())[:5]))
    lines += ["", "Between the controllers, on the same draws: " + ", ".join(
        f"{k} r = {v:+.2f}" for k, v in s["correlations"]["between_controllers"].items()) + ".", ""]
    lines += ["## The failures", ""]
    for c, f in s["failures"].items():
        lines.append(f"### {c}: {f['count']} failed or errored")
        lines.append("")
        if not f["count"]:
            lines += ["None.", ""]
            continue
        lines.append("Kinds: " + ", ".join(f"{k} ({n})" for k, n in f["kinds"].items()) +
                     f"; worst steady-state error max {f['worst_ss_error_max']:.3g} rad.")
        lines += ["", "| parameter | pass rate per quartile (low -> high) | median, failed | median, passed |",
                  "|---|---|---|---|"]
        for p in s["parameters"]:
            q = f["quartile_pass_rates"][p]
            m = f["medians"][p]
            lines.append(f"| `{p}` | " + " / ".join(f"{100 * v:.1f} %" for v in q) +
                         f" | {m['failed']:.4g} | {m['passed']:.4g} |")
        lines.append("")
    sets = [set(f["draws"]) for f in s["failures"].values()]
    common = set.intersection(*sets) if sets else set()
    lines += [f"Draws that failed for every controller: {len(common)}"
              + (f" ({', '.join(map(str, sorted(common)[:20]))})" if common else "") + ".", ""]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--campaign", default=str(ROOT / "results" / "campaigns" / "monte_carlo"), metavar="DIR",
                    help="the campaign's output directory (default results/campaigns/monte_carlo)")
    ap.add_argument("--note", default="", help="a sentence for the summary (e.g. how many runs and why)")
    ap.add_argument("--results", default=str(RESULTS), metavar="DIR", help="where to write (default studies/results)")
    ap.add_argument("--commit", default="", help="the commit the runs were computed at (default: HEAD)")
    args = ap.parse_args(argv)
    s = summary(Path(args.campaign), args.note, args.commit)
    out = Path(args.results)
    out.mkdir(parents=True, exist_ok=True)
    (out / "monte_carlo.json").write_text(json.dumps(s, indent=1, allow_nan=True) + "\n")
    (out / "monte_carlo.md").write_text(markdown(s))
    print(markdown(s))


if __name__ == "__main__":
    main()
