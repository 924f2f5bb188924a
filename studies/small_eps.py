"""Smaller abs(eps): does the proposed controller hold at abs(eps) = 0.05 and 0.03 at the paper's
0.1 s step, and at the paper's 0.01 at a 0.01 s step, under the gain study's robustness check?

    python studies/small_eps.py          # writes studies/results/small_eps.{csv,md}

Each setting is run on both paper scenarios in process (``auvtf.closed_loop.simulate``, the code
the FMUs wrap): nominal, FLS seeds 2 and 3, substeps 2, Jacobi coupling with compensation
(delay_steps = 2), and joint +-20 % perturbations of every main gain (seeded). A setting *holds*
if every run is finite and within the acceptance bound 2 abs(eps) + 0.15 rad on the CI windows,
and its steady-state maximum (last 20 % of the run) is reported. The bundled scenarios
``scenario*_eps005`` and ``scenario*_fine`` use the settings that hold. Errors come from the
plant's attitude (``runner.study.metrics``), not from the controller's outputs.
"""

from __future__ import annotations

import dataclasses
import math
import random
import sys
import time
from multiprocessing import Pool
from pathlib import Path
from typing import Any, Dict, List, Tuple

ROOT = Path(__file__).resolve().parents[1]
for _p in (ROOT / "fmu_src", ROOT, Path(__file__).resolve().parent):
    if str(_p) not in sys.path:
        sys.path.insert(0, str(_p))

import numpy as np  # noqa: E402

from common import WINDOWS  # noqa: E402  (the gain study's CI windows)

from auvtf import closed_loop  # noqa: E402
from auvtf.proposed import ProposedParams  # noqa: E402
from auvtf.scenario import paper_scenario  # noqa: E402
from runner.study import metrics as M  # noqa: E402
from runner.study.summary import time_in_saturation  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"
MAIN_GAINS = ("k1", "k3", "A1", "B", "Gamma", "beta", "K_lam")
JOINT_DRAWS = 6

#: (label, communication step, the proposed controller's parameters)
SETTINGS: Tuple[Tuple[str, float, Dict[str, Any]], ...] = (
    ("eps 0.05, h 0.1 s", 0.1, dict(eps=0.05, k1=0.5, k3=120.0)),
    ("eps 0.03, h 0.1 s", 0.1, dict(eps=0.03, k1=0.5, k3=120.0)),
    ("eps 0.03, h 0.1 s, k3 180", 0.1, dict(eps=0.03, k1=0.5, k3=180.0)),
    ("eps 0.01, h 0.01 s", 0.01, dict(eps=0.01, k1=0.7, k3=480.0)),
)


def variants(base: Dict[str, Any]) -> List[Tuple[str, str, Dict[str, Any]]]:
    """(name, algorithm, parameters) of the robustness check around ``base``."""
    out = [("nominal", "gauss-seidel", dict(base)),
           ("fls_seed 2", "gauss-seidel", dict(base, fls_seed=2)),
           ("fls_seed 3", "gauss-seidel", dict(base, fls_seed=3)),
           ("substeps 2", "gauss-seidel", dict(base, substeps=2)),
           ("jacobi, compensated", "jacobi", dict(base))]
    defaults = dataclasses.asdict(ProposedParams())
    rng = random.Random("small-eps")
    for d in range(JOINT_DRAWS):
        p = dict(base)
        for g in MAIN_GAINS:
            p[g] = base.get(g, defaults[g]) * rng.uniform(0.8, 1.2)
        out.append((f"joint {d}", "gauss-seidel", p))
    return out


def run(job: Tuple[str, float, str, str, Dict[str, Any], int]) -> Dict[str, Any]:
    label, step, name, algorithm, params, number = job
    sc = dataclasses.replace(paper_scenario(number), step=step)
    t0 = time.perf_counter()
    row: Dict[str, Any] = dict(setting=label, variant=name, scenario=number)
    try:
        with np.errstate(all="ignore"):
            cols = {k: np.asarray(v) for k, v in closed_loop.simulate(sc, "proposed", params, {}, algorithm).items()}
        e = M.attitude_error(cols)
        t = cols["time"]
        win = np.zeros_like(t, dtype=bool)
        for lo, hi in WINDOWS[number]:
            win |= (t >= lo) & (t <= hi)
        row.update(finite=bool(np.all(np.isfinite(e))), ise=M.ise(cols),
                   ss_max=float(np.max(e[M.steady_state_window(t)])), win_max=float(np.max(e[win])),
                   saturated=time_in_saturation(cols, sc))
    except (ArithmeticError, ValueError) as exc:
        row.update(finite=False, ise=math.nan, ss_max=math.nan, win_max=math.nan, saturated=math.nan,
                   error=repr(exc))
    row["holds"] = bool(row["finite"] and row["win_max"] <= M.acceptance_bound(params["eps"]))
    row["wall"] = time.perf_counter() - t0
    return row


def main() -> int:
    jobs = [(label, step, name, algorithm, params, number)
            for label, step, base in SETTINGS for name, algorithm, params in variants(base) for number in (1, 2)]
    rows: List[Dict[str, Any]] = []
    with Pool(2) as pool:
        for i, row in enumerate(pool.imap(run, jobs), 1):
            rows.append(row)
            print(f"[{i}/{len(jobs)}] {row['setting']} / {row['variant']} / scenario {row['scenario']}: "
                  f"{'holds' if row['holds'] else 'FAILS'}, ss max {row['ss_max']:.4f} rad", flush=True)
    RESULTS.mkdir(parents=True, exist_ok=True)
    fields = ["setting", "variant", "scenario", "holds", "finite", "ise", "ss_max", "win_max", "saturated", "wall"]
    with open(RESULTS / "small_eps.csv", "w") as f:
        f.write(",".join(fields) + "\n")
        for r in rows:
            f.write(",".join(f"{r[k]:.6g}" if isinstance(r[k], float) else str(r[k]) for k in fields) + "\n")
    lines = ["# Smaller abs(eps) under the robustness check", "",
             "Generated by `python studies/small_eps.py`; the procedure is in its docstring. Per setting and "
             "scenario: whether every variant holds (finite, within 2 abs(eps) + 0.15 rad on the CI windows), "
             "the range of ISE and of the steady-state maximum over the variants, and the nominal run's.", "",
             "| setting | parameters | scenario | holds (variants) | nominal ISE | ISE range | nominal ss max (rad) | "
             "ss max range (rad) | nominal saturated (s) |", "|---|---|---|---|---|---|---|---|---|"]
    for label, step, base in SETTINGS:
        for number in (1, 2):
            rs = [r for r in rows if r["setting"] == label and r["scenario"] == number]
            nominal = next(r for r in rs if r["variant"] == "nominal")
            ok = sum(r["holds"] for r in rs)
            fin = [r for r in rs if r["finite"]]
            ise = [r["ise"] for r in fin] or [math.nan]
            ss = [r["ss_max"] for r in fin] or [math.nan]
            params = ", ".join(f"{k} {v:g}" for k, v in base.items())
            lines.append(f"| {label} | {params} | {number} | {ok} of {len(rs)} | {nominal['ise']:.4g} | "
                         f"{min(ise):.4g}-{max(ise):.4g} | {nominal['ss_max']:.4f} | {min(ss):.4f}-{max(ss):.4f} | "
                         f"{nominal['saturated']:.3g} |")
    failed = [r for r in rows if not r["holds"]]
    lines += ["", f"{len(rows) - len(failed)} of {len(rows)} runs hold."]
    if failed:
        lines += ["", "Runs that do not hold:", ""]
        lines += [f"- {r['setting']} / {r['variant']} / scenario {r['scenario']}: window max {r['win_max']:.3g} rad"
                  + (f" ({r['error']})" if "error" in r else "") for r in failed]
    (RESULTS / "small_eps.md").write_text("\n".join(lines) + "\n")
    print(f"wrote {RESULTS / 'small_eps.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
