"""Choose the gain table of all three controllers by one reproducible procedure.

    python studies/gain_sweep.py            # the sweep, the evidence, the k1 diagnosis and the eps study
    python studies/gain_sweep.py --no-eps   # without the eps study (studies/eps_tradeoff.py)
    python studies/gain_sweep.py --quick --results /tmp/sweep   # a small run of the pipeline

Regenerates ``studies/results/*``. Runs on the campaign engine (``common.Runner``: a local Dask
cluster, every run through the FMUs; bit for bit the in-process closed loop). The same procedure, criterion and effort for every controller
(see studies/README.md for the reasoning):

Metrics come from the plant's state (common.py): e = angle(R_d^T R).

Criterion. A gain set is *feasible* if, on BOTH paper scenarios, the run is finite, not diverged
(non-finite, saturated > 10 % of the run, or steady-state mean error > 1 rad) and the attitude
error e <= 2 abs(eps) + 0.15 rad on the CI windows (Scenario 1: t >= 300 s; Scenario 2:
[300, 500] s and [800, 1000] s). The time in saturation is reported, not constrained. The
objective is J = ISE(Scenario 1) + ISE(Scenario 2), Gauss-Seidel coupling. abs(eps) = 0.1 for all
three (the shared transverse function).

A. For each sign mode of eps (``eps_sign`` "rule" = eq. 19, and "positive"), a grid over the two
   primary gains (kinematic gain x inner rate-loop gain): the same multipliers, on both sides, of
   each controller's current defaults (its parameter dataclass).
B. Around the N_BASES best feasible grid points of either sign, plus the best feasible point of
   each sign if it is not among them: each secondary gain x {0.25, 0.5, 2, 4} one at a time, and
   the shared option rate_filter_time in {0, 0.2, 0.5, 1} s. A change is kept only if it is
   feasible and lowers J by more than 5 %; the kept changes of a base are combined into one more
   candidate.
C. Robustness: the feasible candidates (the grid points, the kept stage-B changes and the
   combined sets) in order of J. Each must stay feasible, on both
   scenarios, under: each main gain x0.8 and x1.2 one at a time; substeps 2 and 4; the FLS seed 2
   and 3 (proposed only, whose Theta(0) is random); JOINT_DRAWS simultaneous perturbations of all
   main gains (factors uniform in [0.8, 1.2], seeded by the controller's name, the same for every
   candidate); and the Jacobi coupling with its compensation (algorithm "jacobi", delay_steps 2) at
   the nominal gains. The chosen set is the lowest-J candidate that passes.
"""

from __future__ import annotations

import argparse
import itertools
import math
import random
import sys
import time
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import (DIVERGED_SAT_FRACTION, DIVERGED_SS_MEAN, ERR_MARGIN, RESULTS, ROOT, SWEPT_GAINS,  # noqa: E402
                    Runner, defaults, meets_constraints, param_names, write_csv)

SCEN = (1, 2)
EPS = 0.1                                   # abs(eps), the controllers' default
EPS_SIGNS = ("rule", "positive")            # the discrete design choice swept for every controller
KIN_MULT = (0.5, 0.7, 1.0, 1.4, 2.0, 2.8, 4.0, 5.6)
INNER_MULT = (0.5, 0.7, 1.0, 1.4, 2.0, 2.8, 4.0, 5.6)
SECONDARY_MULT = (0.25, 0.5, 2.0, 4.0)
RATE_FILTER = (0.0, 0.2, 0.5, 1.0)
KEEP_GAIN = 0.95          # a stage-B change must lower J below 95 % of its base
N_BASES = 3               # best feasible grid points of either sign (+ the best of each sign)
ROBUST_FACTORS = (1.2, 0.8)
ROBUST_SUBSTEPS = (2, 4)   # the alpha/aux integration option must not decide stability either
JOINT_DRAWS = 8            # simultaneous perturbations of all main gains, uniform in x[0.8, 1.2]
JACOBI_DELAY = 2           # libcosim topology: a command reaches the plant two steps later
MAX_ROBUST_CANDIDATES = 40
# The acceptance bounds of the delivered controllers (the same for all three), besides
# feasibility: Gauss-Seidel steady-state max (last 20 %) per scenario, and under Jacobi coupling
# with compensation the steady-state max, the time in saturation and the ISE relative to the
# candidate's Gauss-Seidel ISE, per scenario.
GS_SS_MAX = 0.05
DELAY_SS_MAX, DELAY_SAT_MAX, DELAY_ISE_RATIO = 0.06, 10.0, 1.3
ROBUST_BATCH = 2          # perturbations evaluated together (x 2 scenarios = 4 runs)
GS, JAC = "gauss-seidel", "jacobi"

# Per controller: the swept gains, primary groups (params scaled together), secondary gains,
# main gains perturbed in the robustness check. The starting values are the current defaults of
# the controller's parameter dataclass (``defaults``).
CONTROLLERS: Dict[str, Dict[str, Any]] = {
    "proposed": dict(
        gains=SWEPT_GAINS["proposed"],
        kinematic=("k1",), inner=("k3",),
        secondary=("A1", "B", "Gamma", "K_lam", "beta"),
        robust=("k1", "k3", "A1", "B", "Gamma", "beta", "K_lam"),
        robust_seeds=(2, 3),      # Theta(0) is random in the paper: the choice must not hinge on it
    ),
    "comparison1": dict(
        gains=SWEPT_GAINS["comparison1"],
        kinematic=("K1_rates", "K1_alpha"), inner=("K2_y", "K2_z"),
        secondary=("K1_alpha", "K2_z"),
        robust=("K1_rates", "K1_alpha", "K2_y", "K2_z"),
    ),
    "comparison2": dict(
        gains=SWEPT_GAINS["comparison2"],
        kinematic=("K1_rates", "K1_alpha"), inner=("K_w",),
        secondary=("K1_alpha", "L", "K_chi"),
        robust=("K1_rates", "K1_alpha", "K_w", "L", "K_chi"),
    ),
}
NAMES = tuple(CONTROLLERS)

# The spec's old starting set of the proposed controller, before the sign rule, the rate filter
# and the rate command limit existed (eps fixed positive, raw derivative, the paper's unlimited
# kinematic law): only for the k1 diagnosis.
SPEC_START_PROPOSED = dict(eps=EPS, eps_sign="positive", k1=0.05, k3=30.0, A1=2.0, B=1.0, Gamma=1.0,
                           beta=0.01, K_lam=0.5, rate_filter_time=0.0, rate_command_limit=0.0)

TRADE_OFFS = {
    "eps": "transverse parameter abs(eps): residual attitude error ~ up to 2 eps vs. stiffness of alpha "
           "(alpha_dot ~ 2 k1 rho_x / eps^2) and coning torque ~ J0 eps alpha_dot^2 (see eps study)",
    "eps_sign": "sign of eps: 'rule' (eq. 19) re-chooses the attracting alpha branch at every setpoint "
                "change to suit the manoeuvre; 'positive' keeps one branch",
    "k1": "kinematic convergence rate of rho (ISE, transient time) vs. the alpha rate and coning "
          "torque it demands; too large -> saturation and the divergent 'spinning alpha' mode",
    "k3": "rate-error feedback: tracking of omega_c (keeps the loop out of the divergent mode, "
          "lower ISE) vs. torque peaks at the setpoint switch and noise/sample sensitivity",
    "A1": "robust-filter pole: with B, sets the positive-feedback term B x (needs k3 A1 > B^2)",
    "B": "robust-term gain: small-gain robustness margin vs. positive feedback of the rate error",
    "Gamma": "IT2-FLS adaptation speed: disturbance estimation vs. weight drift/oscillation",
    "beta": "IT2-FLS leakage: bounded weights vs. estimation bias",
    "K_lam": "saturation auxiliary decay: how fast lambda forgets while saturated",
    "K1_rates": "kinematic gain on v_R (rate components): convergence speed vs. torque demand",
    "K1_alpha": "kinematic gain on v_R (alpha component): alpha speed, i.e. coning demand",
    "K2_y": "pitch rate-error gain: tracking vs. torque peaks",
    "K2_z": "yaw rate-error gain: tracking vs. torque peaks",
    "K_w": "rate-error gain: tracking vs. torque peaks",
    "L": "disturbance-observer bandwidth: estimation speed vs. sensitivity to the sampled rates",
    "K_chi": "auxiliary-system decay: how long the saturation excess is remembered",
    "rate_filter_time": "low-pass on d/dt(omega_c): smaller feedforward spikes vs. phase lag",
}

METRICS = ("finite", "diverged", "sat", "ise", "itse", "ce", "ss_mean", "ss_max", "win_max", "peak_cmd",
           "alpha_step", "rate_max")


def jacobi_params(params: Mapping[str, Any]) -> Dict[str, Any]:
    """The same gains under the Jacobi coupling, with the delay compensation on (set explicitly:
    it does not rely on ``closed_loop`` choosing delay_steps from the topology)."""
    return dict(params, delay_steps=JACOBI_DELAY)


def key_of(params: Mapping[str, Any], algorithm: str = GS) -> Tuple:
    return tuple(sorted(params.items())) + (algorithm,)


def bound(params: Mapping[str, Any]) -> float:
    return 2.0 * abs(params.get("eps", EPS)) + ERR_MARGIN


def why_infeasible(r: Mapping[str, Any]) -> str:
    out = []
    for n in SCEN:
        m = {k: r[f"{k}_{n}"] for k in ("finite", "diverged", "win_max")}
        if not meets_constraints(m, r["params"].get("eps", EPS)):
            out.append(f"S{n}: " + ("diverged" if m["diverged"] else f"CI-window max {m['win_max']:.3f}")
                       + f", sat {r[f'sat_{n}']:.1f} s")
    return "; ".join(out)


class Study:
    def __init__(self, runner: Runner, controller: str) -> None:
        self.runner = runner
        self.c = controller
        self.spec = CONTROLLERS[controller]
        self.start = defaults(controller)
        self.rows: List[Dict[str, Any]] = []          # every evaluated set
        self._seen: Dict[Tuple, Dict[str, Any]] = {}
        self.grid: List[Dict[str, Any]] = []
        self.bases: List[Dict[str, Any]] = []
        self.stage_b_log: List[str] = []
        self.tested: List[Dict[str, Any]] = []

    # -- evaluation ---------------------------------------------------------------------------

    def evaluate(self, sets: Sequence[Tuple], label: str) -> List[Dict[str, Any]]:
        """sets: (stage, params) or (stage, params, algorithm); one row per set (memoized)."""
        sets = [(s[0], s[1], s[2] if len(s) > 2 else GS) for s in sets]
        jobs = [(self.c, n, dict(p), None, alg) for _, p, alg in sets for n in SCEN]
        res = self.runner.map(jobs, f"{self.c} {label}")
        out = []
        for i, (stage, p, alg) in enumerate(sets):
            m1, m2 = res[2 * i], res[2 * i + 1]
            row = self._seen.get(key_of(p, alg))
            if row is None:
                row = summarize(stage, p, m1, m2, alg)
                self._seen[key_of(p, alg)] = row
                self.rows.append(row)
            out.append(row)
        return out

    # -- the procedure ----------------------------------------------------------------------------

    def stage_a(self) -> List[Dict[str, Any]]:
        start = self.start
        sets, mults = [], []
        for sign in EPS_SIGNS:
            for km, im in itertools.product(KIN_MULT, INNER_MULT):
                p = dict(start, eps_sign=sign)
                for g in self.spec["kinematic"]:
                    p[g] = round(start[g] * km, 6)
                for g in self.spec["inner"]:
                    p[g] = round(start[g] * im, 6)
                sets.append(("A", p))
                mults.append((km, im))
        rows = self.evaluate(sets, "stage A grids (eps_sign " + ", ".join(EPS_SIGNS) + ")")
        for r, (km, im) in zip(rows, mults):
            r["km"], r["im"] = km, im
        self.grid = rows
        return rows

    def choose_bases(self, grid: Sequence[Dict[str, Any]]) -> List[Dict[str, Any]]:
        feas = sorted((r for r in grid if r["feasible"]), key=lambda r: r["J"])
        bases = list(feas[:N_BASES])
        for sign in EPS_SIGNS:
            best = next((r for r in feas if r["params"]["eps_sign"] == sign), None)
            if best is not None and all(best is not b for b in bases):
                bases.append(best)
        return bases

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
                if tf == bp["rate_filter_time"]:
                    continue
                p = dict(bp)
                p["rate_filter_time"] = tf
                variants.append(("B", p, "rate_filter_time", tf))
            rows = self.evaluate([(s, p) for s, p, _, _ in variants], f"stage B around base {b + 1}/{len(bases)}")
            best: Dict[str, Tuple[float, Any]] = {}
            for (_, _, g, v), row in zip(variants, rows):
                if row["feasible"] and row["J"] < KEEP_GAIN * base["J"]:
                    row["b_kept"] = True          # a stage-C candidate (the others are not)
                    if g not in best or row["J"] < best[g][0]:
                        best[g] = (row["J"], v)
            combined = ""
            if len(best) >= 2:
                p = dict(bp)
                for g, (_, v) in best.items():
                    p[g] = v
                cr = self.evaluate([("B-combined", p)], f"stage B combined {b + 1}")[0]
                combined = f"; combined J={cr['J']:.2f} ({'feasible' if cr['feasible'] else 'infeasible'})"
            msg = (f"base {b + 1} (eps_sign {bp['eps_sign']}, J={base['J']:.2f} {short(bp)}): kept changes "
                   + (", ".join(f"{g}={v:g} (J={j:.2f})" for g, (j, v) in best.items()) or "none") + combined)
            self.stage_b_log.append(msg)
            print(f"[{self.c}] {msg}", flush=True)

    def perturbations(self, params: Mapping[str, Any]) -> List[Tuple[str, Any, Dict[str, Any], str]]:
        """(label, factor, params, algorithm) of every robustness run of a candidate, in the order
        they are tried (the ones that fail most come first, stage C stops at the first failure)."""
        gains = [(g, f, dict(params, **{g: round(params[g] * f, 6)}), GS)
                 for g in self.spec["robust"] for f in ROBUST_FACTORS]
        subs = [("substeps", n, dict(params, substeps=n), GS) for n in ROBUST_SUBSTEPS]
        seeds = [("fls_seed", n, dict(params, fls_seed=n), GS) for n in self.spec.get("robust_seeds", ())]
        jac = [("jacobi+comp", JACOBI_DELAY, jacobi_params(params), JAC)]
        return gains[:1] + jac + subs[:1] + gains[1:2] + seeds + gains[2:] + subs[1:] + self.joint_draws(params)

    def joint_draws(self, params: Mapping[str, Any]) -> List[Tuple[str, str, Dict[str, Any], str]]:
        """JOINT_DRAWS simultaneous perturbations of all main gains, uniform in x[0.8, 1.2]; the
        same factors for every candidate of a controller (seeded by its name)."""
        rng = random.Random(f"joint-{self.c}")
        out = []
        for d in range(JOINT_DRAWS):
            f = {g: rng.uniform(0.8, 1.2) for g in self.spec["robust"]}
            out.append((f"joint {d}", " ".join(f"{g}={v:.3f}" for g, v in f.items()),
                        dict(params, **{g: round(params[g] * v, 6) for g, v in f.items()}), GS))
        return out

    def stage_c(self) -> Tuple[Dict[str, Any], List[Dict[str, Any]]]:
        """Candidates in order of J; perturbations two at a time, stop at the first failure."""
        cands = sorted((r for r in self.rows if r["feasible"] and r["algorithm"] == GS and is_candidate(r)),
                       key=lambda r: r["J"])
        print(f"[{self.c}] stage C: {len(cands)} feasible candidates, testing up to {MAX_ROBUST_CANDIDATES}",
              flush=True)
        robust_rows: List[Dict[str, Any]] = []
        chosen = None
        for ci, cand in enumerate(cands[:MAX_ROBUST_CANDIDATES], 1):
            perts = self.perturbations(cand["params"])
            done: List[Tuple[str, Any, Dict[str, Any]]] = []
            failed = None
            for b in range(0, len(perts), ROBUST_BATCH):
                batch = perts[b:b + ROBUST_BATCH]
                rows = self.evaluate([("C", p, alg) for _, _, p, alg in batch],
                                     f"stage C candidate {ci} perturbations {b + 1}-{b + len(batch)}/{len(perts)}")
                for (g, f, _, alg), r in zip(batch, rows):
                    done.append((g, f, r))
                    robust_rows.append(dict(candidate=ci, cand_J=cand["J"], gain=g, factor=f, coupling=alg,
                                            **{k: r[k] for k in r if k not in ("params", "stage", "algorithm")},
                                            **{f"p_{k}": v for k, v in r["params"].items()}))
                    if failed is None and not r["feasible"]:
                        failed = (f"{g} x{f:g}" if isinstance(f, float) else f"{g} [{f}]") + f" ({why_infeasible(r)})"
                    elif failed is None and g == "jacobi+comp" and delay_bounds_failure(r, cand):
                        failed = f"{g} [{f}] ({delay_bounds_failure(r, cand)})"
                if failed is not None:
                    break
            cand["robust_strict"] = failed is None
            cand["robust_first_fail"] = failed or ""
            cand["robust_tested"] = len(done)
            cand["robust_no_divergence"] = all(r["finite"] and not r["diverged"] for _, _, r in done)
            cand["robust_worst_win"] = max(max(r["win_max_1"], r["win_max_2"]) for _, _, r in done)
            cand["robust_worst_sat"] = max(max(r["sat_1"], r["sat_2"]) for _, _, r in done)
            joint = [r for g, _, r in done if g.startswith("joint")]
            for n in SCEN:
                vals = [r[f"ise_{n}"] for r in joint]
                cand[f"joint_ise_min_{n}"] = min(vals) if vals else math.nan
                cand[f"joint_ise_max_{n}"] = max(vals) if vals else math.nan
            jac = [r for g, _, r in done if g == "jacobi+comp"]
            if jac:
                cand["jacobi"] = jac[0]
            self.tested.append(cand)
            print(f"[{self.c}] candidate {ci} J={cand['J']:.2f} {short(cand['params'])}: "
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
        start_row = self.evaluate([("start", dict(self.start))], "current defaults")[0]
        grid = self.stage_a()
        for sign in EPS_SIGNS:
            g = [r for r in grid if r["params"]["eps_sign"] == sign]
            feas = sorted((r for r in g if r["feasible"]), key=lambda r: r["J"])
            print(f"[{self.c}] stage A, eps_sign {sign}: {len(feas)}/{len(g)} feasible, "
                  f"{sum(r['diverged'] for r in g)} diverged; best "
                  + (", ".join(f"J={r['J']:.2f} {short(r['params'])}" for r in feas[:3]) or "none"), flush=True)
        self.bases = self.choose_bases(grid)
        self.stage_b(self.bases)
        chosen, robust_rows = self.stage_c()
        return start_row, chosen, robust_rows


def is_candidate(row: Mapping[str, Any]) -> bool:
    """Stage-C candidates: the current defaults, the grid points, the stage-B changes that lowered
    J by more than 5 % (a smaller change is noise: the base's value stays) and the combined sets;
    each within the Gauss-Seidel steady-state bound GS_SS_MAX on both scenarios."""
    return ((row["stage"] in ("start", "A", "B-combined") or (row["stage"] == "B" and bool(row.get("b_kept"))))
            and all(row[f"ss_max_{n}"] <= GS_SS_MAX for n in SCEN))


def delay_bounds_failure(jacobi: Mapping[str, Any], cand: Mapping[str, Any]) -> str:
    """Why a candidate's compensated Jacobi run misses the delay bounds ('' if it meets them)."""
    out = []
    for n in SCEN:
        if not jacobi[f"ss_max_{n}"] <= DELAY_SS_MAX:
            out.append(f"S{n}: steady-state max {jacobi[f'ss_max_{n}']:.3f} rad > {DELAY_SS_MAX}")
        if not jacobi[f"sat_{n}"] <= DELAY_SAT_MAX:
            out.append(f"S{n}: saturated {jacobi[f'sat_{n}']:.1f} s > {DELAY_SAT_MAX:g}")
        if not jacobi[f"ise_{n}"] <= DELAY_ISE_RATIO * cand[f"ise_{n}"]:
            out.append(f"S{n}: ISE {jacobi[f'ise_{n}']:.2f} > {DELAY_ISE_RATIO} x {cand[f'ise_{n}']:.2f}")
    return "; ".join(out)


def summarize(stage: str, p: Mapping[str, Any], m1: Mapping[str, Any], m2: Mapping[str, Any],
              algorithm: str = GS) -> Dict[str, Any]:
    eps = p.get("eps", EPS)
    f1, f2 = meets_constraints(m1, eps), meets_constraints(m2, eps)
    row: Dict[str, Any] = dict(stage=stage, algorithm=algorithm, params=dict(p))
    for n, m in ((1, m1), (2, m2)):
        for k in METRICS:
            row[f"{k}_{n}"] = m[k]
    row["finite"] = bool(m1["finite"] and m2["finite"])
    row["diverged"] = bool(m1["diverged"] or m2["diverged"])
    row["feasible"] = bool(f1 and f2)
    row["J"] = m1["ise"] + m2["ise"]
    return row


def fmt_value(v: Any) -> str:
    return f"{v:g}" if isinstance(v, (int, float)) and not isinstance(v, bool) else str(v)


def short(p: Mapping[str, Any]) -> str:
    return "{" + ", ".join(f"{k}={fmt_value(v)}" for k, v in p.items() if k != "eps") + "}"


def flat(rows: Sequence[Mapping[str, Any]], names: Sequence[str]) -> List[Dict[str, Any]]:
    out = []
    for r in rows:
        d = {k: v for k, v in r.items() if k not in ("params", "jacobi")}
        for g in names:
            d[g] = r["params"].get(g, "")
        jac = r.get("jacobi")
        if jac is not None:
            d["jacobi_feasible"] = jac["feasible"]
            for n in SCEN:
                for k in ("ise", "sat", "win_max"):
                    d[f"jacobi_{k}_{n}"] = jac[f"{k}_{n}"]
        out.append(d)
    return out


SWEEP_FIELDS = ("stage", "algorithm", "km", "im", "feasible", "b_kept", "J", "chosen", "robust_strict", "robust_first_fail",
                "robust_tested", "robust_no_divergence", "robust_worst_win", "robust_worst_sat") + tuple(
    f"joint_ise_{b}_{n}" for n in SCEN for b in ("min", "max")) + ("jacobi_feasible",) + tuple(
    f"jacobi_{k}_{n}" for n in SCEN for k in ("ise", "sat", "win_max")) + tuple(
    f"{k}_{n}" for n in SCEN for k in ("diverged", "sat", "ise", "itse", "ce", "ss_mean", "ss_max",
                                       "win_max", "peak_cmd", "alpha_step", "rate_max"))


# -- evidence beyond the selection ------------------------------------------------------------------

EVIDENCE_DRAWS = 16
MARGIN_FACTORS = (0.5, 0.7, 0.8, 1.0, 1.2, 1.3, 1.5, 1.75, 2.0, 2.5, 3.0)
SEED_CHECK = (2, 3, 4, 5)


def couplings(runner: Runner, sets: Mapping[str, Mapping[str, Mapping[str, Any]]]) -> Dict[Tuple[str, str, str], Dict[str, Any]]:
    """Metrics of the start and chosen sets under Gauss-Seidel, Jacobi with the compensation and
    (for information) Jacobi without it: {(label, controller, coupling): {scenario: metrics}}."""
    modes = (("gauss-seidel", GS, False), ("jacobi+comp", JAC, True), ("jacobi, no comp", JAC, False))
    jobs, meta = [], []
    for label, by_c in sets.items():
        for c, p in by_c.items():
            for name, alg, comp in modes:
                q = jacobi_params(p) if comp else dict(p, delay_steps=0)
                for n in SCEN:
                    jobs.append((c, n, q, None, alg))
                    meta.append((label, c, name, n))
    res = runner.map(jobs, "couplings of the start and chosen sets")
    out: Dict[Tuple[str, str, str], Dict[str, Any]] = {}
    for (label, c, name, n), m in zip(meta, res):
        d = out.setdefault((label, c, name), {})
        d[n] = m
    for (label, c, name), d in out.items():
        eps = sets[label][c].get("eps", EPS)
        d["feasible"] = all(meets_constraints(d[n], eps) for n in SCEN)
    return out


def joint_evidence(runner: Runner, chosen: Mapping[str, Mapping[str, Any]]) -> List[Dict[str, Any]]:
    """Independent of the selection: EVIDENCE_DRAWS other simultaneous x[0.8, 1.2] perturbations
    of all main gains of each chosen set (a different seed from stage C's draws)."""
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
    """The core's git commit and whether fmu_src/auvtf differs from it (results depend on
    round-off): the modified files and a hash of their diff. Taken when the sweep starts (the
    workers use the core as imported then)."""
    import hashlib
    import subprocess
    try:
        def git(*args: str) -> str:
            return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True, check=True).stdout
        head = git("rev-parse", "--short", "HEAD").strip()
        diff = git("diff", "HEAD", "--", "fmu_src/auvtf")
        untracked = git("ls-files", "--others", "--exclude-standard", "--", "fmu_src/auvtf").split()
        if not diff and not untracked:
            return f"core at git {head} (fmu_src/auvtf clean)"
        files = sorted({ln[6:].split("/")[-1] for ln in diff.splitlines() if ln.startswith("+++ b/")} | set(untracked))
        return (f"core at git {head} with uncommitted changes in fmu_src/auvtf ({', '.join(files)}; "
                f"diff sha1 {hashlib.sha1(diff.encode()).hexdigest()[:10]})")
    except (OSError, subprocess.CalledProcessError):
        return "core version unknown (no git)"


# -- diagnosis of the k1 sensitivity ---------------------------------------------------------------

def k1_diagnosis(runner: Runner) -> List[Dict[str, Any]]:
    """Why k1 = 0.2 diverges at the spec's old starting set (what cures it, what does not)."""
    start = SPEC_START_PROPOSED
    sets: List[Tuple[str, Dict[str, Any], Optional[float]]] = []
    k1s = (0.03, 0.05, 0.07, 0.1, 0.12, 0.15, 0.2, 0.25, 0.3)
    for k1 in k1s:
        sets.append(("spec set, limit 15", dict(start, k1=k1), None))
        sets.append(("spec set, no torque limit", dict(start, k1=k1), 1e6))
        sets.append(("spec set, rate_command_limit 0.5 (the current default)", dict(start, k1=k1, rate_command_limit=0.5), None))
    for sub in (2, 4, 8):
        for k1 in (0.1, 0.15, 0.2):
            sets.append((f"spec set, substeps {sub}", dict(start, k1=k1, substeps=sub), None))
    for k1 in (0.15, 0.2, 0.3):
        sets.append(("spec set, rate_filter_time 1.0", dict(start, k1=k1, rate_filter_time=1.0), None))
        sets.append(("spec set, k3 60", dict(start, k1=k1, k3=60.0), None))
    for k1 in (0.1, 0.15, 0.2, 0.3):
        sets.append(("spec set, no feedforward (J0_y = J0_z = 1e-9)", dict(start, k1=k1, J0_y=1e-9, J0_z=1e-9), None))
        sets.append(("spec set, lambda saturated branch off (dtau_tol = 1e9)", dict(start, k1=k1, dtau_tol=1e9), None))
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
    """The first 40 s of Scenario 1 at k1 = 0.2 (the spec's old set otherwise): how it diverges."""
    import dataclasses
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    from auvtf import closed_loop
    from common import attitude_error, scenario
    s = dataclasses.replace(scenario(1), stop_time=40.0)
    start = SPEC_START_PROPOSED
    cases = (("k1 = 0.05 (spec set)", dict(start)),
             ("k1 = 0.2", dict(start, k1=0.2)),
             ("k1 = 0.2, no feedforward", dict(start, k1=0.2, J0_y=1e-9, J0_z=1e-9)),
             ("k1 = 0.2, rate_filter_time 1 s", dict(start, k1=0.2, rate_filter_time=1.0)))
    fig, axes = plt.subplots(4, 1, figsize=(9, 8), sharex=True)
    for label, p in cases:
        with np.errstate(all="ignore"):
            r = closed_loop.simulate(s, "proposed", p, {})
        t = np.asarray(r["time"])
        axes[0].plot(t, attitude_error(r), label=label)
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
    fig.suptitle("Why k1 = 0.2 diverges at the spec's old set (eps > 0 fixed, no rate filter or limit): alpha spins at "
                 "the sample rate, omega_c flips each sample and J0 d/dt(omega_c) saturates", fontsize=8)
    fig.tight_layout()
    fig.savefig(RESULTS / "k1_divergence_trace.png", dpi=80)
    plt.close(fig)


# -- report ----------------------------------------------------------------------------------------

BLOCK_KEYS = ("sat", "ise", "itse", "ce", "ss_mean", "ss_max", "win_max", "peak_cmd", "rate_max")


def metric_block(row: Mapping[str, Any]) -> Dict[int, Dict[str, float]]:
    return {n: {k: row[f"{k}_{n}"] for k in BLOCK_KEYS} for n in SCEN}


def claims(final: Mapping[str, Mapping[int, Mapping[str, float]]]) -> List[str]:
    """final: {controller: {scenario: metrics}}."""
    lines = []
    for n in SCEN:
        mb = {c: final[c][n] for c in NAMES}
        norm = {k: {c: mb[c][k] / sum(mb[x][k] for x in NAMES) for c in NAMES} for k in ("ise", "itse", "ce")}
        best_ise = min(NAMES, key=lambda c: mb[c]["ise"])
        best_itse = min(NAMES, key=lambda c: mb[c]["itse"])
        ce_spread = max(mb[c]["ce"] for c in NAMES) / min(mb[c]["ce"] for c in NAMES) - 1.0
        lines.append(f"- Scenario {n}: normalized ISE " + ", ".join(f"{c} {norm['ise'][c]:.3f}" for c in NAMES)
                     + f" (best: {best_ise}); normalized ITSE " + ", ".join(f"{c} {norm['itse'][c]:.3f}" for c in NAMES)
                     + f" (best: {best_itse}); normalized CE " + ", ".join(f"{c} {norm['ce'][c]:.3f}" for c in NAMES)
                     + f" (max/min - 1 = {100 * ce_spread:.0f} %); saturation "
                     + ", ".join(f"{c} {mb[c]['sat']:.1f} s" for c in NAMES) + ".")
    return lines


def _range(vals: Sequence[float]) -> str:
    vals = [v for v in vals if isinstance(v, float)]
    return f"{min(vals):.2f} ... {max(vals):.2f}" if vals else "n/a"


def write_report(studies: Mapping[str, Study], starts, chosen, coup, diag, evidence, margins, wall: float,
                 runs: int, origin: str) -> None:
    """Write ``gain_table.md``: one section per helper below, in this order (``starts`` is unused)."""
    L: List[str] = _report_head(wall, runs, origin)
    L += _chosen_gains_section(studies, chosen)
    L += _coupling_metrics_section(coup)
    L += _sweep_evidence_section(studies, chosen)
    L += _joint_evidence_lines(studies, evidence)
    L += _margin_scan_section(margins)
    L += _claims_section(coup)
    L += _k1_diagnosis_section(diag)
    (RESULTS / "gain_table.md").write_text("\n".join(L) + "\n")


def _report_head(wall: float, runs: int, origin: str) -> List[str]:
    """Title and the paragraph on the criterion, the provenance and the effort."""
    return ["# Gain table: controller gains chosen by studies/gain_sweep.py\n",
            "Generated file; the procedure and its reasoning are in studies/README.md. abs(eps) = "
            f"{EPS:g} for all three controllers; sample 0.1 s; torque limit 15 N m. Metrics from the plant's "
            "state (e = angle of R_d^T R). 'Feasible' = on both scenarios finite, not diverged (non-finite, "
            f"saturated > {100 * DIVERGED_SAT_FRACTION:g} % of the run, or steady-state mean error > "
            f"{DIVERGED_SS_MEAN:g} rad) and e <= 2 abs(eps) + {ERR_MARGIN:g} rad on the CI windows; the time in "
            "saturation is reported, not constrained. J = ISE(S1) + ISE(S2) under Gauss-Seidel. The start "
            "is each controller's current code default. "
            f"Computed with the {origin}: outcomes near the stability margin change with "
            f"last-bit changes of the core's arithmetic (see studies/README.md). {runs} runs, {wall / 60:.1f} min "
            "wall on the campaign engine (2 Dask workers, through the FMUs).\n"]


def _chosen_gains_section(studies: Mapping[str, Study], chosen) -> List[str]:
    """'Chosen gains': every swept parameter, current default vs chosen, and the changes to apply."""
    L = ["## Chosen gains\n",
         "| controller | parameter | current default | chosen | changed | trades off |",
         "|---|---|---|---|---|---|"]
    for c in NAMES:
        sp = studies[c].start
        cp = chosen[c]["params"]
        for g in param_names(c):
            changed = "**yes**" if cp[g] != sp[g] else ""
            L.append(f"| {c} | {g} | {fmt_value(sp[g])} | {fmt_value(cp[g])} | {changed} | {TRADE_OFFS.get(g, '')} |")
    L.append("")
    L.append("Changes to apply to the defaults: " + "; ".join(
        f"{c}: " + (", ".join(f"{g} = {fmt_value(chosen[c]['params'][g])}" for g in param_names(c)
                              if chosen[c]["params"][g] != studies[c].start[g]) or "none")
        for c in NAMES) + ".\n")
    return L


def _coupling_metrics_section(coup) -> List[str]:
    """'Metrics': current defaults vs chosen gains, per coupling and scenario."""
    L = ["## Metrics: current defaults vs chosen gains, per coupling\n",
         "'jacobi+comp' = algorithm jacobi (the command reaches the plant 2 steps later) with delay_steps = 2; "
         "'jacobi, no comp' (delay_steps = 0) is for information only. F = feasible on both scenarios.\n",
         "| controller | gains | coupling | F | scen. | ISE | ITSE | CE | sat (s) | ss mean | ss max | CI-window max | "
         "peak cmd (N m) | max rate (rad/s) |",
         "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for c in NAMES:
        for label in ("start", "chosen"):
            for mode in ("gauss-seidel", "jacobi+comp", "jacobi, no comp"):
                d = coup[(label, c, mode)]
                for n in SCEN:
                    mb = d[n]
                    L.append(f"| {c} | {label} | {mode} | {'yes' if d['feasible'] else 'no'} | {n} | {mb['ise']:.2f} | "
                             f"{mb['itse']:.0f} | {mb['ce']:.0f} | {mb['sat']:.1f} | {mb['ss_mean']:.3f} | "
                             f"{mb['ss_max']:.3f} | {mb['win_max']:.3f} | {mb['peak_cmd']:.1f} | {mb['rate_max']:.3f} |")
    L.append("")
    return L


def _sweep_evidence_section(studies: Mapping[str, Study], chosen) -> List[str]:
    """'Sweep and robustness evidence': one subsection per controller (``_controller_evidence``)."""
    L = ["## Sweep and robustness evidence\n"]
    for c in NAMES:
        L += _controller_evidence(c, studies[c], chosen[c])
    return L


def _controller_evidence(c: str, st: Study, ch: Mapping[str, Any]) -> List[str]:
    """One controller's stages A, B and C and its chosen set."""
    L = [f"### {c}\n",
         f"- {len(st.rows)} distinct evaluations (gain set x coupling); stage A grids "
         f"{len(KIN_MULT)} x {len(INNER_MULT)} per sign of eps "
         f"({'+'.join(st.spec['kinematic'])} x {', '.join(str(m) for m in KIN_MULT)}; "
         f"{'+'.join(st.spec['inner'])} x {', '.join(str(m) for m in INNER_MULT)})."]
    for sign in EPS_SIGNS:
        g = [r for r in st.grid if r["params"]["eps_sign"] == sign]
        feas = sorted((r for r in g if r["feasible"]), key=lambda r: r["J"])
        L.append(f"- stage A, eps_sign = {sign}: {len(feas)}/{len(g)} feasible, "
                 f"{sum(r['diverged'] for r in g)} diverged; best J "
                 + (f"{feas[0]['J']:.2f} at {short({k: feas[0]['params'][k] for k in st.spec['kinematic'] + st.spec['inner']})}"
                    if feas else "none") + ".")
    L.append("- stage B bases and kept changes:")
    for msg in st.stage_b_log:
        L.append(f"  - {msg}")
    L.append(f"- stage C: robustness runs per candidate: x0.8 / x1.2 on {', '.join(st.spec['robust'])}; substeps "
             + ", ".join(str(s) for s in ROBUST_SUBSTEPS)
             + (", FLS seeds " + ", ".join(str(s) for s in st.spec["robust_seeds"]) if st.spec.get("robust_seeds") else "")
             + f"; {JOINT_DRAWS} joint draws; Jacobi with delay_steps = {JACOBI_DELAY}. "
             f"{len(st.tested)} candidate(s) tested in order of J:")
    for r in st.tested:
        L.append(f"  - J = {r['J']:.2f} {short(r['params'])}: "
                 + ("**PASS**" if r["robust_strict"] else f"fails at {r['robust_first_fail']}"))
    L.append(f"- chosen: J = {ch['J']:.2f}; worst perturbed CI-window error {ch['robust_worst_win']:.3f} rad "
             f"(bound {bound(ch['params']):.2f}), worst perturbed saturation {ch['robust_worst_sat']:.1f} s; "
             f"ISE over the {JOINT_DRAWS} joint draws: S1 {ch['joint_ise_min_1']:.2f} ... {ch['joint_ise_max_1']:.2f}, "
             f"S2 {ch['joint_ise_min_2']:.2f} ... {ch['joint_ise_max_2']:.2f} (nominal {ch['ise_1']:.2f}, "
             f"{ch['ise_2']:.2f}). Details: sweep_{c}.csv, robustness_{c}.csv.")
    L.append("")
    return L


def _joint_evidence_lines(studies: Mapping[str, Study], evidence) -> List[str]:
    """The joint perturbations beyond the selection, and the FLS seed check of the proposed set."""
    L = [f"Evidence beyond the selection: {EVIDENCE_DRAWS} other simultaneous x[0.8, 1.2] perturbations of all "
         "main gains (joint_evidence.csv):\n"]
    for c in NAMES:
        ev = [r for r in evidence if r["controller"] == c]
        L.append(f"- {c}: {sum(r['feasible'] for r in ev)}/{len(ev)} feasible, {sum(r['diverged'] for r in ev)} "
                 f"diverged; ISE S1 {_range([r['ise_1'] for r in ev if not r['diverged']])}, "
                 f"S2 {_range([r['ise_2'] for r in ev if not r['diverged']])} (non-diverged draws).")
    seeds = [r for r in studies["proposed"].rows if r["stage"] == "seed"]
    if seeds:
        L.append(f"- proposed, FLS seeds {', '.join(str(r['params']['fls_seed']) for r in seeds)} (seed_check_proposed.csv): "
                 f"{sum(r['feasible'] for r in seeds)}/{len(seeds)} feasible; J {_range([r['J'] for r in seeds])}.")
    L.append("")
    return L


def _margin_scan_section(margins) -> List[str]:
    """The margin scan table: each chosen set's primary gain groups scaled together."""
    L = ["Margin scan (margin_scan.csv): the primary gain groups of each chosen set scaled together; "
         "F = feasible on both scenarios, s = finite/no divergence but the CI-window bound violated, D = diverged.\n",
         "| controller | scaled gains | " + " | ".join(f"x{f:g}" for f in MARGIN_FACTORS) + " |",
         "|---|---|" + "---|" * len(MARGIN_FACTORS)]
    for c in NAMES:
        for group in ("kinematic", "inner"):
            st = {r["factor"]: r["status"] for r in margins if r["controller"] == c and r["group"] == group}
            L.append(f"| {c} | {'+'.join(CONTROLLERS[c][group])} | " + " | ".join(st[f] for f in MARGIN_FACTORS) + " |")
    L.append("")
    return L


def _claims_section(coup) -> List[str]:
    """The paper's claims checked with the chosen gains (both couplings) and the current defaults."""
    L = ["## The paper's claims under this common procedure\n",
         "Paper: proposed saturates ~2 s vs ~7 s for Comparison 1 (Scenario 1), proposed best on ISE and "
         "ITSE on both scenarios, CE about equal. Measured with the chosen gains, Gauss-Seidel:\n"]
    for intro, label, mode in ((None, "chosen", "gauss-seidel"),
                               ("Chosen gains, Jacobi with compensation:\n", "chosen", "jacobi+comp"),
                               ("Current defaults, Gauss-Seidel (for reference):\n", "start", "gauss-seidel")):
        if intro is not None:
            L.append(intro)
        L.extend(claims({c: coup[(label, c, mode)] for c in NAMES}))
        L.append("")
    return L


def _k1_diagnosis_section(diag) -> List[str]:
    """The k1 diagnosis table at the spec's old starting set."""
    L = ["## k1 diagnosis at the spec's old starting set (k1_diagnosis.csv)\n",
         "The set " + short(SPEC_START_PROPOSED) + " (eps fixed positive, raw derivative, no rate command "
         "limit), as before the sign rule, the rate filter and the rate command limit.\n",
         "| series | k1 | S1 diverged | S1 sat (s) | S1 ISE | S1 peak cmd | S1 max dalpha/sample | S2 diverged | S2 sat (s) |",
         "|---|---|---|---|---|---|---|---|---|"]
    by: Dict[Tuple, Dict[int, Mapping[str, Any]]] = {}
    for r in diag:
        by.setdefault((r["series"], r["k1"]), {})[r["scenario"]] = r
    for (series, k1), d in by.items():
        a, b = d[1], d[2]
        L.append(f"| {series} | {k1:g} | {'yes' if a['diverged'] else 'no'} | {a['sat']:.1f} | {a['ise']:.1f} | "
                 f"{a['peak_cmd']:.0f} | {a['alpha_step']:.2f} | {'yes' if b['diverged'] else 'no'} | {b['sat']:.1f} |")
    L.append("")
    return L


def final_metrics_rows(sets, coup) -> List[Dict[str, Any]]:
    out = []
    for label in ("start", "chosen"):
        for mode in ("gauss-seidel", "jacobi+comp", "jacobi, no comp"):
            for n in SCEN:
                tot = {k: sum(coup[(label, c, mode)][n][k] for c in NAMES) for k in ("ise", "itse", "ce")}
                for c in NAMES:
                    m = coup[(label, c, mode)][n]
                    d = dict(gains=label, coupling=mode, controller=c, scenario=n,
                             feasible_both=coup[(label, c, mode)]["feasible"], diverged=m["diverged"])
                    for k in BLOCK_KEYS:
                        d[k] = m[k]
                    for k in ("ise", "itse", "ce"):
                        d[f"{k}_norm"] = m[k] / tot[k]
                    d["params"] = short(sets[label][c])
                    out.append(d)
    return out


def quick() -> None:
    """``--quick``: the pipeline on a small problem (the proposed controller, a 2-point grid of one
    sign, one secondary multiplier, a shortened robustness check; no evidence, margins, k1
    diagnosis or report): it shows the sweep runs on the engine and writes its files' format; it
    chooses nothing."""
    global KIN_MULT, INNER_MULT, EPS_SIGNS, SECONDARY_MULT, ROBUST_FACTORS, ROBUST_SUBSTEPS, JOINT_DRAWS, NAMES
    KIN_MULT, INNER_MULT, EPS_SIGNS, SECONDARY_MULT = (1.0, 1.4), (1.0,), ("rule",), (2.0,)
    ROBUST_FACTORS, ROBUST_SUBSTEPS, JOINT_DRAWS = (1.2,), (2,), 1
    for c in [c for c in CONTROLLERS if c != "proposed"]:
        del CONTROLLERS[c]
    NAMES = tuple(CONTROLLERS)


def main(argv: Sequence[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--no-eps", action="store_true", help="skip the eps trade-off study")
    ap.add_argument("--quick", action="store_true", help="a small run of the pipeline (see quick()); use --results")
    ap.add_argument("--results", default=None, metavar="DIR", help="write the files there (default studies/results)")
    args = ap.parse_args(argv)
    if args.results:
        global RESULTS
        RESULTS = Path(args.results)
        import eps_tradeoff
        eps_tradeoff.RESULTS = RESULTS
    if args.quick:
        quick()
    RESULTS.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    origin = provenance()
    print(f"gain sweep: {origin}", flush=True)
    runner = Runner(2)
    try:
        studies, starts, chosen, robust = {}, {}, {}, {}
        for c in CONTROLLERS:
            st = Study(runner, c)
            starts[c], chosen[c], robust[c] = st.run()
            studies[c] = st
            write_csv(RESULTS / f"sweep_{c}.csv", flat(st.rows, param_names(c)),
                      list(param_names(c)) + ["delay_steps", "substeps", "fls_seed"] + list(SWEEP_FIELDS))
            write_csv(RESULTS / f"robustness_{c}.csv", robust[c],
                      ["candidate", "cand_J", "gain", "factor", "coupling", "feasible", "diverged"]
                      + [f"{k}_{n}" for n in SCEN for k in ("sat", "ise", "win_max", "ss_mean", "ss_max", "peak_cmd")]
                      + [f"p_{g}" for g in param_names(c) + ["delay_steps", "substeps", "fls_seed"]])
            print(f"== {c}: chosen {short(chosen[c]['params'])}, J = {chosen[c]['J']:.2f} "
                  f"({time.perf_counter() - t0:.0f} s)", flush=True)
        if args.quick:
            if not args.no_eps:
                import eps_tradeoff
                eps_tradeoff.EPS_VALUES, eps_tradeoff.SUBSTEPS = (0.05, 0.1), (1,)
                eps_tradeoff.run(runner, chosen["proposed"]["params"])
            return
        # The fixed seed of Theta(0) is part of the set; show the choice does not hinge on it.
        seeds = [dict(chosen["proposed"]["params"], fls_seed=s) for s in SEED_CHECK]
        seed_rows = studies["proposed"].evaluate([("seed", p) for p in seeds], "FLS seed check")
        for r in seed_rows:
            r["stage"] = "seed" if r["stage"] == "C" else r["stage"]
        write_csv(RESULTS / "seed_check_proposed.csv", flat(seed_rows, ["fls_seed"]),
                  ["fls_seed", "feasible", "J"] + [f"{k}_{n}" for n in SCEN for k in ("sat", "ise", "win_max", "ss_mean")])
        sets = {"start": {c: studies[c].start for c in NAMES}, "chosen": {c: chosen[c]["params"] for c in NAMES}}
        coup = couplings(runner, sets)
        evidence = joint_evidence(runner, {c: chosen[c] for c in CONTROLLERS})
        write_csv(RESULTS / "joint_evidence.csv", evidence)
        margins = margin_scan(runner, {c: chosen[c] for c in CONTROLLERS})
        write_csv(RESULTS / "margin_scan.csv", margins)
        diag = k1_diagnosis(runner)
        write_csv(RESULTS / "k1_diagnosis.csv", diag)
        write_csv(RESULTS / "final_metrics.csv", final_metrics_rows(sets, coup))
        write_report(studies, starts, chosen, coup, diag, evidence, margins, time.perf_counter() - t0, runner.runs,
                     origin)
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
    fig, axes = plt.subplots(len(EPS_SIGNS), len(studies), figsize=(13, 3.6 * len(EPS_SIGNS)), squeeze=False)
    for col, (c, st) in enumerate(studies.items()):
        spec = st.spec
        kg, ig = spec["kinematic"][0], spec["inner"][0]
        for row_i, sign in enumerate(EPS_SIGNS):
            ax = axes[row_i][col]
            Z = np.full((len(INNER_MULT), len(KIN_MULT)), np.nan)
            marks = []
            for r in st.grid:
                if r["params"]["eps_sign"] != sign:
                    continue
                i, j = INNER_MULT.index(r["im"]), KIN_MULT.index(r["km"])
                Z[i, j] = math.log10(r["J"]) if math.isfinite(r["J"]) and r["J"] > 0 else np.nan
                marks.append((j, i, "o" if r["feasible"] else ("x" if r["diverged"] else "^")))
            im = ax.imshow(Z, origin="lower", cmap="viridis", aspect="auto")
            for j, i, mk in marks:
                ax.plot(j, i, mk, color="w" if mk == "o" else "r", ms=6, mfc="none" if mk == "o" else None)
            ax.set_xticks(range(len(KIN_MULT)), [f"{st.start[kg] * m:.3g}" for m in KIN_MULT], fontsize=7)
            ax.set_yticks(range(len(INNER_MULT)), [f"{st.start[ig] * m:.3g}" for m in INNER_MULT], fontsize=7)
            ax.set_xlabel(kg + (" (K1_alpha scaled with it)" if len(spec["kinematic"]) > 1 else ""), fontsize=8)
            ax.set_ylabel(ig + (" (K2_z scaled with it)" if len(spec["inner"]) > 1 else ""), fontsize=8)
            ax.set_title(f"{c}, eps_sign {sign}: log10 J", fontsize=8)
            fig.colorbar(im, ax=ax)
    fig.suptitle("stage A grids: o feasible, x diverged, ^ CI-window bound violated", fontsize=9)
    fig.tight_layout()
    fig.savefig(RESULTS / "sweep_grids.png", dpi=80)
    plt.close(fig)


if __name__ == "__main__":
    main()
