"""Choose the missing Table 1 (gains of all three controllers) by one reproducible procedure.

    python studies/gain_sweep.py            # the sweep, the k1 diagnosis and the eps study
    python studies/gain_sweep.py --no-eps   # without the eps study (studies/eps_tradeoff.py)

Regenerates ``studies/results/*``. The same procedure and criterion for every controller
(see studies/README.md for the reasoning):

Criterion. A gain set is *feasible* if, on BOTH paper scenarios, the run is finite, the time in
saturation is <= 3 s and the attitude error e <= 2 eps + 0.15 rad on the CI windows
(Scenario 1: t >= 300 s; Scenario 2: [300, 500] s and [800, 1000] s). The objective is
J = ISE(Scenario 1) + ISE(Scenario 2). eps = 0.1 for all three (the shared transverse function).

A. Grid over the two primary gains (kinematic gain x inner rate-loop gain), the same
   multipliers of the starting values for every controller.
B. Around the 3 best feasible grid points: each secondary gain x {0.25, 0.5, 2, 4} one at a
   time, and the shared option rate_filter_time in {0.2, 0.5, 1.0} s. A change is kept only if it
   is feasible and lowers J by more than 5 % (otherwise the starting value stays); the kept
   changes are combined into one more candidate.
C. Robustness: the feasible candidates in order of J; each main gain is perturbed by x0.8 and
   x1.2 one at a time, the numerical option substeps is set to 2 and 4, and (proposed only,
   whose Theta(0) is random) the FLS seed is set to 2 and 3; both scenarios each. A candidate
   passes if every perturbed run is also feasible, and so are 8 simultaneous perturbations of
   all main gains (factors uniform in [0.8, 1.2], seeded by the controller's name, the same for
   every candidate). The chosen set is the lowest-J candidate that passes.
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys
import time
from pathlib import Path
from typing import Any, Dict, List, Mapping, Sequence, Tuple

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import (ERR_MARGIN, RESULTS, ROOT, SAT_LIMIT_S, Runner, fmt, meets_constraints,  # noqa: E402
                    write_csv)

SCEN = (1, 2)
EPS = 0.1
KIN_MULT = (0.5, 0.7, 1.0, 1.4, 2.0, 2.8, 4.0)
INNER_MULT = (0.5, 0.7, 1.0, 1.4, 2.0, 3.0)
SECONDARY_MULT = (0.25, 0.5, 2.0, 4.0)
RATE_FILTER = (0.2, 0.5, 1.0)
KEEP_GAIN = 0.95          # a stage-B change must lower J below 95 % of its base
N_BASES = 3
ROBUST_FACTORS = (1.2, 0.8)
ROBUST_SUBSTEPS = (2, 4)   # the alpha/aux integration option must not decide stability either
JOINT_DRAWS = 8            # simultaneous perturbations of all main gains, uniform in x[0.8, 1.2]
MAX_ROBUST_CANDIDATES = 60
ROBUST_BATCH = 2          # perturbations evaluated together (x 2 scenarios = 4 runs)

# Per controller: starting gains (spec), primary groups (params scaled together), secondary
# gains, main gains perturbed in the robustness check, and what each gain trades off.
CONTROLLERS: Dict[str, Dict[str, Any]] = {
    "proposed": dict(
        start=dict(eps=EPS, k1=0.05, k3=30.0, A1=2.0, B=1.0, Gamma=1.0, beta=0.01, K_lam=0.5),
        kinematic=("k1",), inner=("k3",),
        secondary=("A1", "B", "Gamma", "K_lam", "beta"),
        robust=("k1", "k3", "A1", "B", "Gamma", "beta", "K_lam"),
        robust_seeds=(2, 3),      # Theta(0) is random in the paper: the choice must not hinge on it
    ),
    "comparison1": dict(
        start=dict(eps=EPS, K1_rates=0.21, K1_alpha=0.07, K2_y=12.4, K2_z=23.5),
        kinematic=("K1_rates", "K1_alpha"), inner=("K2_y", "K2_z"),
        secondary=("K1_alpha", "K2_z"),
        robust=("K1_rates", "K1_alpha", "K2_y", "K2_z"),
    ),
    "comparison2": dict(
        start=dict(eps=EPS, K1_rates=0.21, K1_alpha=0.07, K_w=5.0, L=2.0, K_chi=2.0),
        kinematic=("K1_rates", "K1_alpha"), inner=("K_w",),
        secondary=("K1_alpha", "L", "K_chi"),
        robust=("K1_rates", "K1_alpha", "K_w", "L", "K_chi"),
    ),
}

TRADE_OFFS = {
    "eps": "transverse parameter: residual attitude error ~ up to 2 eps vs. stiffness of alpha "
           "(alpha_dot ~ 2 k1 rho_x / eps^2) and coning torque ~ J0 eps alpha_dot^2 (see eps study)",
    "k1": "kinematic convergence rate of rho (ISE, transient time) vs. the alpha rate and coning "
          "torque it demands; too large -> saturation and the divergent 'spinning alpha' mode",
    "k3": "rate-error feedback: tracking of omega_c (keeps the loop out of the divergent mode, "
          "lower ISE) vs. torque peaks at the setpoint switch and noise/sample sensitivity",
    "A1": "robust-filter pole: with B, sets the positive-feedback term B x (needs k3 A1 > B^2)",
    "B": "robust-term gain: small-gain robustness margin vs. positive feedback of the rate error",
    "Gamma": "IT2-FLS adaptation speed: disturbance estimation vs. weight drift/oscillation",
    "beta": "IT2-FLS leakage: bounded weights vs. estimation bias",
    "K_lam": "saturation auxiliary decay: how fast lambda forgets while saturated; K_lam = 0 "
             "diverges (lambda is then driven only by the singular e_w^T dtau/|lambda|^2 term)",
    "K1_rates": "kinematic gain on v_R (rate components): convergence speed vs. torque demand",
    "K1_alpha": "kinematic gain on v_R (alpha component): alpha speed, i.e. coning demand",
    "K2_y": "pitch rate-error gain: tracking vs. torque peaks",
    "K2_z": "yaw rate-error gain: tracking vs. torque peaks",
    "K_w": "rate-error gain: tracking vs. torque peaks",
    "L": "disturbance-observer bandwidth: estimation speed vs. sensitivity to the sampled rates",
    "K_chi": "auxiliary-system decay: how long the saturation excess is remembered",
    "rate_filter_time": "low-pass on d/dt(omega_c): smaller feedforward spikes vs. phase lag",
}


def jobs_for(controller: str, params: Mapping[str, Any]) -> List[Tuple]:
    return [(controller, s, dict(params), None) for s in SCEN]


def key_of(params: Mapping[str, Any]) -> Tuple:
    return tuple(sorted(params.items()))


class Study:
    def __init__(self, runner: Runner, controller: str) -> None:
        self.runner = runner
        self.c = controller
        self.spec = CONTROLLERS[controller]
        self.rows: List[Dict[str, Any]] = []          # every evaluated set
        self._seen: Dict[Tuple, Dict[str, Any]] = {}

    # -- evaluation ---------------------------------------------------------------------------

    def evaluate(self, sets: Sequence[Tuple[str, Dict[str, Any]]], label: str) -> List[Dict[str, Any]]:
        jobs = [j for _, p in sets for j in jobs_for(self.c, p)]
        res = self.runner.map(jobs, f"{self.c} {label}")
        out = []
        for i, (stage, p) in enumerate(sets):
            m1, m2 = res[2 * i], res[2 * i + 1]
            row = self._seen.get(key_of(p))
            if row is None:
                row = summarize(stage, p, m1, m2)
                self._seen[key_of(p)] = row
                self.rows.append(row)
            out.append(row)
        return out

    # -- the procedure ----------------------------------------------------------------------------

    def stage_a(self) -> List[Dict[str, Any]]:
        start = self.spec["start"]
        sets = []
        for km, im in itertools.product(KIN_MULT, INNER_MULT):
            p = dict(start)
            for g in self.spec["kinematic"]:
                p[g] = round(start[g] * km, 6)
            for g in self.spec["inner"]:
                p[g] = round(start[g] * im, 6)
            sets.append(("A", p))
        return self.evaluate(sets, "stage A grid")

    def stage_b(self, bases: Sequence[Dict[str, Any]]) -> None:
        for b, base in enumerate(bases):
            bp = base["params"]
            variants: List[Tuple[str, Dict[str, Any], str, Any]] = []
            for g in self.spec["secondary"]:
                for m in SECONDARY_MULT:
                    p = dict(bp)
                    p[g] = round(bp[g] * m, 6)
                    variants.append(("B", p, g, p[g]))
            for tf in RATE_FILTER:
                p = dict(bp)
                p["rate_filter_time"] = tf
                variants.append(("B", p, "rate_filter_time", tf))
            rows = self.evaluate([(s, p) for s, p, _, _ in variants], f"stage B around base {b + 1}")
            best: Dict[str, Tuple[float, Any]] = {}
            for (_, _, g, v), row in zip(variants, rows):
                if row["feasible"] and row["J"] < KEEP_GAIN * base["J"]:
                    if g not in best or row["J"] < best[g][0]:
                        best[g] = (row["J"], v)
            if len(best) >= 2:
                p = dict(bp)
                for g, (_, v) in best.items():
                    p[g] = v
                self.evaluate([("B-combined", p)], f"stage B combined {b + 1}")
            print(f"[{self.c}] base {b + 1} J={base['J']:.1f}: kept changes "
                  f"{ {g: v for g, (_, v) in best.items()} or 'none'}", flush=True)

    def perturbations(self, params: Mapping[str, Any]) -> List[Tuple[str, float, Dict[str, Any]]]:
        """Each main gain x1.2 and x0.8, then the numerical option substeps, then (proposed) the
        seed of the random Theta(0); the primary gains' perturbations come first (they fail most)."""
        gains = [(g, f, dict(params, **{g: round(params[g] * f, 6)}))
                 for g in self.spec["robust"] for f in ROBUST_FACTORS]
        subs = [("substeps", n, dict(params, substeps=n)) for n in ROBUST_SUBSTEPS]
        seeds = [("fls_seed", n, dict(params, fls_seed=n)) for n in self.spec.get("robust_seeds", ())]
        return gains[:1] + subs[:1] + gains[1:2] + seeds + gains[2:] + subs[1:]

    def joint_draws(self, params: Mapping[str, Any]) -> List[Tuple[str, str, Dict[str, Any]]]:
        """JOINT_DRAWS simultaneous perturbations of all main gains, uniform in x[0.8, 1.2]; the
        same factors for every candidate of a controller (seeded by its name)."""
        import random
        rng = random.Random(f"joint-{self.c}")
        out = []
        for d in range(JOINT_DRAWS):
            f = {g: rng.uniform(0.8, 1.2) for g in self.spec["robust"]}
            out.append((f"joint {d}", " ".join(f"{g}={v:.3f}" for g, v in f.items()),
                        dict(params, **{g: round(params[g] * v, 6) for g, v in f.items()})))
        return out

    def stage_c(self) -> Tuple[Dict[str, Any], List[Dict[str, Any]]]:
        """Candidates in order of J; perturbations two at a time, stop at the first failure."""
        cands = sorted((r for r in self.rows if r["feasible"]), key=lambda r: r["J"])
        robust_rows: List[Dict[str, Any]] = []
        chosen = None
        for ci, cand in enumerate(cands[:MAX_ROBUST_CANDIDATES], 1):
            perts = self.perturbations(cand["params"]) + self.joint_draws(cand["params"])
            done: List[Tuple[str, float, Dict[str, Any]]] = []
            failed = None
            for b in range(0, len(perts), ROBUST_BATCH):
                batch = perts[b:b + ROBUST_BATCH]
                rows = self.evaluate([("C", p) for _, _, p in batch],
                                     f"stage C candidate {ci} perturbations {b + 1}-{b + len(batch)}/{len(perts)}")
                for (g, f, _), r in zip(batch, rows):
                    done.append((g, f, r))
                    robust_rows.append(dict(candidate=ci, cand_J=cand["J"], gain=g, factor=f,
                                            **{k: r[k] for k in r if k not in ("params", "stage")},
                                            **{f"p_{k}": v for k, v in r["params"].items()}))
                    if failed is None and not r["feasible"]:
                        why = [f"S{n}: sat {r[f'sat_{n}']:.1f} s, CI-window max {r[f'win_max_{n}']:.3f}"
                               for n in (1, 2) if not meets_constraints(
                                   {k: r[f"{k}_{n}"] for k in ("finite", "diverged", "sat", "win_max")},
                                   r["params"].get("eps", EPS))]
                        failed = (f"{g} x{f:g}" if isinstance(f, (int, float)) else f"{g} [{f}]") + f" ({'; '.join(why)})"
                if failed is not None:
                    break
            cand["robust_strict"] = failed is None
            cand["robust_first_fail"] = failed or ""
            cand["robust_tested"] = len(done)
            cand["robust_no_divergence"] = all(r["finite"] and not r["diverged"] for _, _, r in done)
            cand["robust_worst_win"] = max(max(r["win_max_1"], r["win_max_2"]) for _, _, r in done)
            cand["robust_worst_sat"] = max(max(r["sat_1"], r["sat_2"]) for _, _, r in done)
            print(f"[{self.c}] candidate {ci} J={cand['J']:.1f} {short(cand['params'])}: "
                  + ("PASS all " + str(len(done)) + " perturbations" if failed is None else f"fails at {failed}"),
                  flush=True)
            if failed is None:
                chosen = cand
                break
        if chosen is None:
            raise RuntimeError(f"{self.c}: no candidate passed the robustness check")
        chosen["chosen"] = True
        return chosen, robust_rows

    def run(self) -> Tuple[Dict[str, Any], Dict[str, Any], List[Dict[str, Any]]]:
        start_row = self.evaluate([("start", dict(self.spec["start"]))], "starting gains")[0]
        grid = self.stage_a()
        feas = sorted((r for r in grid if r["feasible"]), key=lambda r: r["J"])
        print(f"[{self.c}] stage A: {len(feas)}/{len(grid)} feasible; best "
              + ", ".join(f"J={r['J']:.1f} {short(r['params'])}" for r in feas[:N_BASES]), flush=True)
        self.stage_b(feas[:N_BASES])
        chosen, robust_rows = self.stage_c()
        return start_row, chosen, robust_rows


def summarize(stage: str, p: Mapping[str, Any], m1: Mapping[str, Any], m2: Mapping[str, Any]) -> Dict[str, Any]:
    eps = p.get("eps", EPS)
    f1, f2 = meets_constraints(m1, eps), meets_constraints(m2, eps)
    row: Dict[str, Any] = dict(stage=stage, params=dict(p))
    for n, m in ((1, m1), (2, m2)):
        for k in ("finite", "diverged", "sat", "ise", "itse", "ce", "ss_mean", "ss_max", "win_max",
                  "peak_cmd", "alpha_step"):
            row[f"{k}_{n}"] = m[k]
    row["finite"] = bool(m1["finite"] and m2["finite"])
    row["diverged"] = bool(m1["diverged"] or m2["diverged"])
    row["feasible"] = bool(f1 and f2)
    row["J"] = m1["ise"] + m2["ise"]
    return row


def short(p: Mapping[str, Any]) -> str:
    return "{" + ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in p.items()
                           if k != "eps") + "}"


def flat(rows: Sequence[Mapping[str, Any]], param_names: Sequence[str]) -> List[Dict[str, Any]]:
    out = []
    for r in rows:
        d = {k: v for k, v in r.items() if k != "params"}
        for g in param_names:
            d[g] = r["params"].get(g, "")
        out.append(d)
    return out


SWEEP_FIELDS = ("stage", "feasible", "J", "chosen", "robust_strict", "robust_first_fail", "robust_tested",
                "robust_no_divergence", "robust_worst_win", "robust_worst_sat") + tuple(
    f"{k}_{n}" for n in (1, 2) for k in ("diverged", "sat", "ise", "itse", "ce", "ss_mean", "ss_max",
                                         "win_max", "peak_cmd", "alpha_step"))


def param_names(controller: str) -> List[str]:
    spec = CONTROLLERS[controller]
    return list(spec["start"]) + ["rate_filter_time"]


# -- evidence beyond the selection ------------------------------------------------------------------

EVIDENCE_DRAWS = 16
MARGIN_FACTORS = (0.5, 0.7, 0.8, 1.0, 1.2, 1.3, 1.5, 1.75, 2.0, 2.5, 3.0)


def joint_evidence(runner: Runner, chosen: Mapping[str, Mapping[str, Any]]) -> List[Dict[str, Any]]:
    """Independent of the selection: EVIDENCE_DRAWS other simultaneous x[0.8, 1.2] perturbations
    of all main gains of each chosen set (a different seed from stage C's draws)."""
    import random
    rows = []
    for c, row in chosen.items():
        rng = random.Random(f"evidence-{c}")
        base = row["params"]
        sets = []
        for d in range(EVIDENCE_DRAWS):
            f = {g: rng.uniform(0.8, 1.2) for g in CONTROLLERS[c]["robust"]}
            sets.append((d, f, dict(base, **{g: round(base[g] * v, 6) for g, v in f.items()})))
        res = runner.map([(c, s, p, None) for _, _, p in sets for s in SCEN], f"{c} joint-perturbation evidence")
        for i, (d, f, p) in enumerate(sets):
            m1, m2 = res[2 * i], res[2 * i + 1]
            rows.append(dict(controller=c, draw=d, feasible=meets_constraints(m1, EPS) and meets_constraints(m2, EPS),
                             diverged=m1["diverged"] or m2["diverged"], sat_1=m1["sat"], sat_2=m2["sat"],
                             ise_1=m1["ise"], ise_2=m2["ise"], win_max_1=m1["win_max"], win_max_2=m2["win_max"],
                             factors=" ".join(f"{g}={v:.3f}" for g, v in f.items())))
    return rows


def margin_scan(runner: Runner, chosen: Mapping[str, Mapping[str, Any]]) -> List[Dict[str, Any]]:
    """How far the primary gain groups of each chosen set can be scaled before the loop fails."""
    rows = []
    for c, row in chosen.items():
        base = row["params"]
        sets = []
        for group in ("kinematic", "inner"):
            names = CONTROLLERS[c][group]
            for f in MARGIN_FACTORS:
                sets.append((group, f, dict(base, **{g: round(base[g] * f, 6) for g in names})))
        res = runner.map([(c, s, p, None) for _, _, p in sets for s in SCEN], f"{c} margin scan")
        for i, (group, f, p) in enumerate(sets):
            m1, m2 = res[2 * i], res[2 * i + 1]
            st = "F" if meets_constraints(m1, EPS) and meets_constraints(m2, EPS) else (
                "D" if m1["diverged"] or m2["diverged"] else "s")
            rows.append(dict(controller=c, group=group, gains="+".join(CONTROLLERS[c][group]), factor=f, status=st,
                             sat_1=m1["sat"], sat_2=m2["sat"], ise_1=m1["ise"], ise_2=m2["ise"],
                             win_max_1=m1["win_max"], win_max_2=m2["win_max"], peak_cmd_1=m1["peak_cmd"],
                             peak_cmd_2=m2["peak_cmd"]))
    return rows


def provenance() -> str:
    """The core's git commit and whether fmu_src differs from it (results depend on round-off)."""
    import subprocess
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                              text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "fmu_src/auvtf"], cwd=ROOT, capture_output=True,
                               text=True, check=True).stdout.strip()
        return f"core at git {head}" + (" with uncommitted changes in fmu_src/auvtf" if dirty else " (fmu_src/auvtf clean)")
    except (OSError, subprocess.CalledProcessError):
        return "core version unknown (no git)"


# -- diagnosis of the k1 sensitivity ---------------------------------------------------------------

def k1_diagnosis(runner: Runner) -> List[Dict[str, Any]]:
    """Why k1 = 0.2 diverges at the starting gains (what cures it, what does not)."""
    start = CONTROLLERS["proposed"]["start"]
    sets: List[Tuple[str, Dict[str, Any], float | None]] = []
    k1s = (0.03, 0.05, 0.07, 0.1, 0.12, 0.15, 0.2, 0.25, 0.3)
    for k1 in k1s:
        sets.append(("start, limit 15", dict(start, k1=k1), None))
        sets.append(("start, no torque limit", dict(start, k1=k1), 1e6))
    for sub in (2, 4, 8):
        for k1 in (0.1, 0.15, 0.2):
            sets.append((f"start, substeps {sub}", dict(start, k1=k1, substeps=sub), None))
    for k1 in (0.15, 0.2, 0.3):
        sets.append(("start, rate_filter_time 1.0", dict(start, k1=k1, rate_filter_time=1.0), None))
        sets.append(("start, k3 60", dict(start, k1=k1, k3=60.0), None))
    for k1 in (0.1, 0.15, 0.2, 0.3):
        sets.append(("start, no feedforward (J0_y = J0_z = 1e-9)", dict(start, k1=k1, J0_y=1e-9, J0_z=1e-9), None))
        sets.append(("start, lambda saturated branch off (dtau_tol = 1e9)", dict(start, k1=k1, dtau_tol=1e9), None))
    jobs = [("proposed", s, p, lim) for _, p, lim in sets for s in SCEN]
    res = runner.map(jobs, "k1 diagnosis")
    rows = []
    for i, (label, p, lim) in enumerate(sets):
        for j, s in enumerate(SCEN):
            m = res[2 * i + j]
            rows.append(dict(series=label, scenario=s, k1=p["k1"], k3=p.get("k3"),
                             substeps=p.get("substeps", 1), rate_filter_time=p.get("rate_filter_time", 0.0),
                             torque_limit=lim or 15.0,
                             feasible=meets_constraints(m, p.get("eps", EPS)),
                             **{k: m[k] for k in ("diverged", "sat", "ise", "win_max", "ss_mean",
                                                  "peak_cmd", "alpha_step")}))
    return rows


def plot_divergence_trace() -> None:
    """The first 40 s of Scenario 1 at k1 = 0.2 (starting gains otherwise): how it diverges."""
    import dataclasses
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    from auvtf import closed_loop
    from common import scenario
    s = dataclasses.replace(scenario(1), stop_time=40.0)
    start = CONTROLLERS["proposed"]["start"]
    cases = (("k1 = 0.05 (start)", dict(start)),
             ("k1 = 0.2", dict(start, k1=0.2)),
             ("k1 = 0.2, no feedforward", dict(start, k1=0.2, J0_y=1e-9, J0_z=1e-9)),
             ("k1 = 0.2, rate_filter_time 1 s", dict(start, k1=0.2, rate_filter_time=1.0)))
    fig, axes = plt.subplots(4, 1, figsize=(9, 8), sharex=True)
    for label, p in cases:
        r = closed_loop.simulate(s, "proposed", p, {})
        t = np.asarray(r["time"])
        e = np.sqrt(sum(np.asarray(r[f"controller.err_{a}"]) ** 2 for a in "xyz"))
        axes[0].plot(t, e, label=label)
        axes[1].plot(t[1:], np.abs(np.diff(r["controller.alpha"])), label=label)
        axes[2].plot(t, r["controller.omega_y_c"], label=label)
        axes[3].plot(t, r["controller.tau_y_cmd"], label=label)
    axes[0].set_ylabel("e (rad)")
    axes[1].set_ylabel("|alpha step| per sample (rad)")
    axes[1].set_yscale("log")
    axes[2].set_ylabel("omega_y_c (rad/s)")
    axes[3].set_ylabel("tau_y_cmd (N m)")
    axes[3].set_yscale("symlog", linthresh=15)
    axes[3].axhline(15, color="k", lw=0.6, ls="--")
    axes[3].axhline(-15, color="k", lw=0.6, ls="--")
    axes[3].set_xlabel("t (s), Scenario 1")
    axes[0].legend(fontsize=7)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.suptitle("Why k1 = 0.2 diverges: alpha spins at the sample rate, omega_c flips each sample and the "
                 "feedforward J0 d/dt(omega_c) saturates", fontsize=8)
    fig.tight_layout()
    fig.savefig(RESULTS / "k1_divergence_trace.png", dpi=80)
    plt.close(fig)


# -- report ----------------------------------------------------------------------------------------

def metric_block(row: Mapping[str, Any]) -> Dict[int, Dict[str, float]]:
    return {n: {k: row[f"{k}_{n}"] for k in ("sat", "ise", "itse", "ce", "ss_mean", "ss_max", "win_max",
                                               "peak_cmd")} for n in (1, 2)}


def claims(final: Mapping[str, Mapping[str, Any]]) -> List[str]:
    lines = []
    names = ("proposed", "comparison1", "comparison2")
    for n in (1, 2):
        mb = {c: metric_block(final[c])[n] for c in names}
        norm = {k: {c: mb[c][k] / sum(mb[x][k] for x in names) for c in names} for k in ("ise", "itse", "ce")}
        best_ise = min(names, key=lambda c: mb[c]["ise"])
        best_itse = min(names, key=lambda c: mb[c]["itse"])
        ce_spread = max(mb[c]["ce"] for c in names) / min(mb[c]["ce"] for c in names) - 1.0
        lines.append(f"- Scenario {n}: normalized ISE " + ", ".join(f"{c} {norm['ise'][c]:.3f}" for c in names)
                     + f" (best: {best_ise}); normalized ITSE " + ", ".join(f"{c} {norm['itse'][c]:.3f}" for c in names)
                     + f" (best: {best_itse}); normalized CE " + ", ".join(f"{c} {norm['ce'][c]:.3f}" for c in names)
                     + f" (max/min - 1 = {100 * ce_spread:.0f} %); saturation "
                     + ", ".join(f"{c} {mb[c]['sat']:.1f} s" for c in names) + ".")
    return lines


def write_report(studies: Mapping[str, Study], starts, chosen, robust, diag, evidence, margins) -> None:
    names = ("proposed", "comparison1", "comparison2")
    L: List[str] = []
    L.append("# Table 1 (reconstructed): controller gains chosen by studies/gain_sweep.py\n")
    L.append("Generated file; the procedure and its reasoning are in studies/README.md. eps = 0.1 for all "
             "three controllers; sample 0.1 s; torque limit 15 N m; 'feasible' = on both scenarios finite, "
             f"time in saturation <= {SAT_LIMIT_S:g} s, e <= 2 eps + {ERR_MARGIN:g} rad on the CI windows; "
             "J = ISE(S1) + ISE(S2). Parameters not listed keep their code defaults. "
             f"Computed with the {provenance()}: outcomes near the stability margin change with "
             "last-bit changes of the core's arithmetic (see studies/README.md).\n")
    L.append("## Final gains\n")
    L.append("| controller | gain | starting value | chosen | trades off |")
    L.append("|---|---|---|---|---|")
    for c in names:
        sp = CONTROLLERS[c]["start"]
        cp = chosen[c]["params"]
        for g in param_names(c):
            sv = sp.get(g, 0.0 if g == "rate_filter_time" else "")
            cv = cp.get(g, 0.0 if g == "rate_filter_time" else "")
            L.append(f"| {c} | {g} | {sv:g} | {cv:g} | {TRADE_OFFS.get(g, '')} |")
    L.append("")
    L.append("## Metrics: starting gains vs chosen gains\n")
    L.append("| controller | gains | scenario | ISE | ITSE | CE | sat (s) | ss mean | ss max | CI-window max | peak cmd (N m) |")
    L.append("|---|---|---|---|---|---|---|---|---|---|---|")
    for c in names:
        for label, row in (("start", starts[c]), ("chosen", chosen[c])):
            for n, mb in metric_block(row).items():
                L.append(f"| {c} | {label} | {n} | {mb['ise']:.1f} | {mb['itse']:.0f} | {mb['ce']:.0f} | "
                         f"{mb['sat']:.1f} | {mb['ss_mean']:.3f} | {mb['ss_max']:.3f} | {mb['win_max']:.3f} | "
                         f"{mb['peak_cmd']:.1f} |")
    L.append("")
    L.append("## Sweep and robustness evidence\n")
    for c in names:
        rows = studies[c].rows
        nA = sum(r["stage"] == "A" for r in rows)
        fA = sum(r["stage"] == "A" and r["feasible"] for r in rows)
        dA = sum(r["stage"] == "A" and r["diverged"] for r in rows)
        tested = sorted((r for r in rows if "robust_strict" in r), key=lambda r: r["J"])
        L.append(f"- {c}: {len(rows)} gain sets evaluated (stage A grid {nA}, {fA} feasible, {dA} diverged). "
                 f"Robustness-checked candidates (x0.8 / x1.2 on {', '.join(CONTROLLERS[c]['robust'])}, substeps 2 and 4"
                 + (", FLS seeds 2 and 3" if CONTROLLERS[c].get("robust_seeds") else "")
                 + f", {JOINT_DRAWS} joint draws): "
                 + f"{len(tested)} tested in order of J; "
                 + "; ".join(f"J={r['J']:.1f} " + ("PASS" if r["robust_strict"] else f"fails at {r['robust_first_fail']}")
                             for r in (tested if len(tested) <= 7 else tested[:5])) + (
                     f"; ... ({len(tested) - 6} more fail); J={tested[-1]['J']:.1f} PASS" if len(tested) > 7 else "")
                 + f". Chosen: J={chosen[c]['J']:.1f}; worst perturbed CI-window error "
                 f"{chosen[c]['robust_worst_win']:.3f} rad (bound {2 * EPS + ERR_MARGIN:.2f}), worst perturbed "
                 f"saturation {chosen[c]['robust_worst_sat']:.1f} s. Details: sweep_{c}.csv, robustness_{c}.csv.")
    L.append("")
    L.append("")
    L.append(f"Evidence beyond the selection: {EVIDENCE_DRAWS} other simultaneous x[0.8, 1.2] perturbations of all "
             "main gains (joint_evidence.csv): " + "; ".join(
                 f"{c} {sum(r['feasible'] for r in evidence if r['controller'] == c)}/"
                 f"{sum(r['controller'] == c for r in evidence)} feasible, "
                 f"{sum(r['diverged'] for r in evidence if r['controller'] == c)} diverged" for c in names) + ".\n")
    L.append("Margin scan (margin_scan.csv): the primary gain groups of each chosen set scaled together; "
             "F = feasible on both scenarios, s = finite/no divergence but a constraint violated, D = diverged.\n")
    L.append("| controller | scaled gains | " + " | ".join(f"x{f:g}" for f in MARGIN_FACTORS) + " |")
    L.append("|---|---|" + "---|" * len(MARGIN_FACTORS))
    for c in names:
        for group in ("kinematic", "inner"):
            st = {r["factor"]: r["status"] for r in margins if r["controller"] == c and r["group"] == group}
            L.append(f"| {c} | {'+'.join(CONTROLLERS[c][group])} | " + " | ".join(st[f] for f in MARGIN_FACTORS) + " |")
    L.append("")
    L.append("## The paper's claims under this common procedure\n")
    L.append("Paper: proposed saturates ~2 s vs ~7 s for Comparison 1 (Scenario 1), proposed best on ISE and "
             "ITSE on both scenarios, CE about equal. Measured with the chosen gains:\n")
    L.extend(claims({c: chosen[c] for c in names}))
    L.append("")
    L.append("With the starting gains (for reference):\n")
    L.extend(claims({c: starts[c] for c in names}))
    L.append("")
    L.append("## k1 diagnosis (k1_diagnosis.csv)\n")
    L.append("| series | k1 | S1 diverged | S1 sat (s) | S1 ISE | S1 peak cmd | S1 max dalpha/sample | S2 diverged | S2 sat (s) |")
    L.append("|---|---|---|---|---|---|---|---|---|")
    by = {}
    for r in diag:
        by.setdefault((r["series"], r["k1"]), {})[r["scenario"]] = r
    for (series, k1), d in by.items():
        a, b = d[1], d[2]
        L.append(f"| {series} | {k1:g} | {'yes' if a['diverged'] else 'no'} | {a['sat']:.1f} | {a['ise']:.1f} | "
                 f"{a['peak_cmd']:.0f} | {a['alpha_step']:.2f} | {'yes' if b['diverged'] else 'no'} | {b['sat']:.1f} |")
    L.append("")
    (RESULTS / "gain_table.md").write_text("\n".join(L) + "\n")


def final_metrics_rows(starts, chosen) -> List[Dict[str, Any]]:
    names = ("proposed", "comparison1", "comparison2")
    out = []
    for label, src in (("start", starts), ("chosen", chosen)):
        for n in (1, 2):
            tot = {k: sum(src[c][f"{k}_{n}"] for c in names) for k in ("ise", "itse", "ce")}
            for c in names:
                r = src[c]
                d = dict(gains=label, controller=c, scenario=n)
                for k in ("sat", "ise", "itse", "ce", "ss_mean", "ss_max", "win_max", "peak_cmd"):
                    d[k] = r[f"{k}_{n}"]
                for k in ("ise", "itse", "ce"):
                    d[f"{k}_norm"] = r[f"{k}_{n}"] / tot[k]
                d["params"] = short(r["params"])
                out.append(d)
    return out


def chosen_from_results(controller: str = "proposed") -> Dict[str, Any]:
    """The chosen gain set of a previous sweep (sweep_<controller>.csv, row with chosen = 1)."""
    import csv
    path = RESULTS / f"sweep_{controller}.csv"
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            if row.get("chosen") == "1":
                return {g: float(row[g]) for g in param_names(controller) if row.get(g, "") != ""}
    raise RuntimeError(f"no chosen row in {path}: run studies/gain_sweep.py first")


def main(argv: Sequence[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--no-eps", action="store_true", help="skip the eps trade-off study")
    args = ap.parse_args(argv)
    RESULTS.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    runner = Runner(2)
    try:
        studies, starts, chosen, robust = {}, {}, {}, {}
        for c in CONTROLLERS:
            st = Study(runner, c)
            starts[c], chosen[c], robust[c] = st.run()
            studies[c] = st
            write_csv(RESULTS / f"sweep_{c}.csv", flat(st.rows, param_names(c)),
                      list(param_names(c)) + list(SWEEP_FIELDS))
            write_csv(RESULTS / f"robustness_{c}.csv", robust[c],
                      ["candidate", "cand_J", "gain", "factor", "feasible", "diverged"]
                      + [f"{k}_{n}" for n in (1, 2) for k in ("sat", "ise", "win_max", "ss_mean", "peak_cmd")]
                      + [f"p_{g}" for g in param_names(c)])
            print(f"== {c}: chosen {short(chosen[c]['params'])}, J = {chosen[c]['J']:.1f} "
                  f"({time.perf_counter() - t0:.0f} s)", flush=True)
        # Fixed seed of Theta(0) is part of the set; show the choice does not hinge on it.
        seeds = [dict(chosen["proposed"]["params"], fls_seed=s) for s in (2, 3, 4, 5)]
        seed_rows = studies["proposed"].evaluate([("seed", p) for p in seeds], "FLS seed check")
        write_csv(RESULTS / "seed_check_proposed.csv", flat(seed_rows, ["fls_seed"]),
                  ["fls_seed", "feasible", "J"] + [f"{k}_{n}" for n in (1, 2) for k in ("sat", "ise", "win_max", "ss_mean")])
        evidence = joint_evidence(runner, {c: chosen[c] for c in CONTROLLERS})
        write_csv(RESULTS / "joint_evidence.csv", evidence)
        margins = margin_scan(runner, {c: chosen[c] for c in CONTROLLERS})
        write_csv(RESULTS / "margin_scan.csv", margins)
        diag = k1_diagnosis(runner)
        write_csv(RESULTS / "k1_diagnosis.csv", diag)
        write_csv(RESULTS / "final_metrics.csv", final_metrics_rows(starts, chosen))
        write_report(studies, starts, chosen, robust, diag, evidence, margins)
        plot_grids(studies)
        plot_divergence_trace()
        if not args.no_eps:
            import eps_tradeoff
            eps_tradeoff.run(runner, chosen["proposed"]["params"])
    finally:
        runner.close()
    print(f"done: {runner.runs} runs, {runner.cpu:.0f} s of simulation, {time.perf_counter() - t0:.0f} s wall; "
          f"results in {RESULTS}", flush=True)


def plot_grids(studies: Mapping[str, Study]) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    for ax, (c, st) in zip(axes, studies.items()):
        spec = st.spec
        kg, ig = spec["kinematic"][0], spec["inner"][0]
        Z = np.full((len(INNER_MULT), len(KIN_MULT)), np.nan)
        marks = []
        for r in st.rows:
            if r["stage"] not in ("A", "start"):
                continue
            i = INNER_MULT.index(round(r["params"][ig] / spec["start"][ig], 6)) if round(r["params"][ig] / spec["start"][ig], 6) in INNER_MULT else None
            j = KIN_MULT.index(round(r["params"][kg] / spec["start"][kg], 6)) if round(r["params"][kg] / spec["start"][kg], 6) in KIN_MULT else None
            if i is None or j is None:
                continue
            Z[i, j] = math.log10(r["J"]) if math.isfinite(r["J"]) else np.nan
            marks.append((j, i, "o" if r["feasible"] else ("x" if r["diverged"] else "^")))
        im = ax.imshow(Z, origin="lower", cmap="viridis", aspect="auto")
        for j, i, mk in marks:
            ax.plot(j, i, mk, color="w" if mk == "o" else "r", ms=6, mfc="none" if mk == "o" else None)
        ax.set_xticks(range(len(KIN_MULT)), [f"{spec['start'][kg] * m:.3g}" for m in KIN_MULT], fontsize=7)
        ax.set_yticks(range(len(INNER_MULT)), [f"{spec['start'][ig] * m:.3g}" for m in INNER_MULT], fontsize=7)
        ax.set_xlabel(kg + (" (K1_alpha scaled with it)" if len(spec["kinematic"]) > 1 else ""), fontsize=8)
        ax.set_ylabel(ig + (" (K2_z scaled with it)" if len(spec["inner"]) > 1 else ""), fontsize=8)
        ax.set_title(f"{c}: log10 J (o feasible, x diverged, ^ infeasible)", fontsize=8)
        fig.colorbar(im, ax=ax)
    fig.tight_layout()
    fig.savefig(RESULTS / "sweep_grids.png", dpi=80)
    plt.close(fig)


if __name__ == "__main__":
    main()
