"""The README blocks made from the committed measurement files in ``benchmarks/results/``.

Each function turns one JSON document into the Markdown of one block (``runner.study.readme``
puts them between the block's markers); none imports anything from ``benchmarks/`` (the runner
reads the files the scripts wrote):

- ``speed_block``: ``latest.json`` of ``python benchmarks/bench_suite.py`` (its ``summary``);
- ``instructions_block``: ``instructions.json`` of ``python benchmarks/bench_instructions.py``;
- ``mutation_block``: ``mutation.json``, the per-module scores ``python benchmarks/mutation.py``
  merges its runs into;
- ``fuzz_block``: the ``--json`` report of ``python -m runner fuzz``.
"""

from __future__ import annotations

from typing import Any, Dict, List, Mapping, Optional, Sequence

from ..common.errors import UsageError
from ..common.tables import markdown_table
from .report import label


def _block(header: Sequence[str], rows: Sequence[Sequence[str]], after: Sequence[str] = (),
           before: Sequence[str] = ()) -> str:
    """Paragraphs ``before``, the table (columns without alignment marks), paragraphs ``after``."""
    lines: List[str] = []
    for text in before:
        lines += [text, ""]
    lines += markdown_table(header, rows, "-" * len(header))
    for text in after:
        lines += ["", text]
    return "\n".join(lines) + "\n"


def _key(doc: Mapping[str, Any], key: str, source: str) -> Any:
    """``doc[key]``, or a UsageError naming the file and what writes it."""
    try:
        return doc[key]
    except (KeyError, TypeError):
        raise UsageError(f"{source}: no {key!r} (not a file of that kind, or written by an older script; "
                         "run the script again)") from None


def _range(values: Sequence[float], fmt: str) -> str:
    lo, hi = min(values), max(values)
    return format(lo, fmt) if format(lo, fmt) == format(hi, fmt) else f"{format(lo, fmt)}-{format(hi, fmt)}"


# --------------------------------------------------------------------------- speed

#: The speed table's rows: (label, summary key, format, unit).
SPEED_ROWS = (
    ("in-process closed loop (`auvtf.closed_loop.simulate`)", "in_process_s", ".2f", " s"),
    ("through the FMUs, fmpy runner (`RunResult.wall_time`)", "fmus_s", ".2f", " s"),
    ("FMI call floor (same master, trivial FMUs with the same variables)", "call_floor_s", ".2f", " s"),
    ("FMI adds (co-sim loop - in-process) / floor", "fmi_adds_over_floor", ".2f", ""),
    ("libcosim, same FMUs (wall)", "libcosim_s", ".2f", " s"),
    ("fmpy faster than libcosim by", "libcosim_over_fmpy", ".1f", " x"),
    ("`python -m runner run scenario1` end to end", "end_to_end_s", ".2f", " s"),
)
#: The other scenarios timed through the FMUs (``summary["other_scenarios"]``, proposed controller
#: only): (label, scenario name).
OTHER_ROWS = (
    ("Scenario 1 on the 6-DOF plant (`scenario1_6dof`), through the FMUs", "scenario1_6dof"),
    ("Scenario 1 with 0.01 s steps (`scenario1_fine`), through the FMUs", "scenario1_fine"),
    ("Scenario 2 with 0.01 s steps (`scenario2_fine`), through the FMUs", "scenario2_fine"),
)


def _other_rows(s: Mapping[str, Any], controllers: Sequence[str]) -> List[List[str]]:
    """One row per ``OTHER_ROWS`` scenario: its time in its controller's column, '-' in the others;
    'n/a' everywhere if the file has no such measurement (written before issue 16's)."""
    other = s.get("other_scenarios") or {}
    rows = []
    for name, key in OTHER_ROWS:
        o = other.get(key)
        if not o:
            rows.append([name] + ["n/a" for _ in controllers])
            continue
        rows.append([f"{name}, {o['steps']} steps"]
                    + [f"{o['fmus_s']:.2f} s" if c == o["controller"] else "-" for c in controllers])
    return rows


#: The per-step rows (loop CPU time per communication step, microseconds).
STEP_ROWS = (
    ("per step through the FMUs (stepping loop, CPU time)", "total"),
    ("... plant model (RK4 sub-steps + outputs)", "plant_model"),
    ("... controller law", "controller_model"),
    ("... glue inside the two doSteps", "glue"),
    ("... fmi2Get/SetReal (4 calls)", "get_set"),
    ("... master's own Python", "master"),
)


def _machine_line(s: Mapping[str, Any]) -> str:
    """Which run, on which machine, with which versions, under which load."""
    m, v, load = s["machine"], s["versions"], s["load"]
    cpu = f"{m.get('logical_cpus')} vCPU" if m.get("virtualized") else f"{m.get('logical_cpus')} CPU"
    mhz = f" ({float(m['mhz']) / 1000:.1f} GHz)" if m.get("mhz") else ""
    soft = ", ".join(f"{k} {v[k]}" for k in ("python", "auvtf core", "FMPy", "pythonfmu", "libcosimpy", "numpy")
                     if k in v)
    how = "`python benchmarks/bench_suite.py" + (" --quick" if s.get("quick") else "") + "`"
    text = (f"Measured by {how} (medians of {s['repeat']} interleaved repeat{'s' if s['repeat'] > 1 else ''}), "
            f"started {s['started']} at commit {s['git']}: {cpu} {m.get('model')}{mhz}"
            f"{', virtual machine' if m.get('virtualized') else ''}; {soft}. Other processes used "
            f"{load['other_cpus']:.2f} CPUs on average during the run (load average {load['start'][0]:.2f} "
            f"at the start, {load['end'][0]:.2f} at the end)")
    if load.get("busy"):
        return text + ": **measured under load**, so the times are higher than on an idle machine."
    return text + ": an idle machine."


def _target_text(t: Mapping[str, Any]) -> str:
    values = list(t["values"].values())
    unit = f" {t['unit']}" if t["unit"] else ""
    if t["relation"] == "within":
        measured, limit = ", ".join(f"{x:.2f}" for x in values), f"within +-{100 * t['limit']:.0f} %"
    else:
        measured, limit = _range(values, ".3g") + unit, f"{t['relation']} {t['limit']:g}{unit}"
    return f"{t['what']} {measured} ({limit}: {'met' if t['met'] else '**not met**'})"


def _compare_text(c: Optional[Mapping[str, Any]]) -> Optional[str]:
    if not c:
        return None
    cmd = " ".join(["python -m runner compare", *c.get("args", [])])
    cache = {"warm": " with the floor cache warm", "empty": " as the first run (floor cache empty)"}
    text = f"`{cmd}`{cache.get(c.get('cache') or '', '')} {c['wall_s']:.1f} s"
    if "runs" in c:
        text += (f" ({c['runs']} runs, {c['steps']} steps: the runs {c['runs_s']:.1f} s on {c['processes']} "
                 f"processes, metrics, figures and report {c['analysis_s']:.1f} s, the rest start-up)")
    return text + f", peak memory {c['maxrss_mb']:.0f} MB"


def speed_block(doc: Mapping[str, Any], source: str = "latest.json") -> str:
    """The Speed section: machine and load, the table per controller, the targets."""
    s = _key(doc, "summary", source)
    controllers = list(s["controllers"])
    per = s["controllers"]
    rows = [[name] + [format(per[c][key], fmt) + unit for c in controllers] for name, key, fmt, unit in SPEED_ROWS]
    rows += _other_rows(s, controllers)
    rows += [[name] + [f"{per[c]['per_step_us'][key]:.0f} us" for c in controllers] for name, key in STEP_ROWS]
    after = ["Targets of issues 5 and 16: " + "; ".join(_target_text(t) for t in s["targets"]) + "."]
    runs = [x for x in (_compare_text(s.get(k)) for k in ("compare_paper", "compare_paper_cold", "compare")) if x]
    if runs:
        after.append("The study: " + "; ".join(runs) + ".")
    if s.get("spread") is not None:
        after.append(f"Identical runs in this measurement varied by up to {100 * s['spread']:.0f} % "
                     "(the largest (max - min) / median over the repeats of a whole run).")
    return _block([f"Scenario 1, {s['steps']} steps"] + [label(c) for c in controllers], rows, after,
                  [_machine_line(s)])


# --------------------------------------------------------------------------- instructions

def instructions_block(doc: Mapping[str, Any], source: str = "instructions.json") -> str:
    """Instructions per step between the stop times, and over the whole scenario if measured."""
    rows_in = _key(doc, "intervals", source)
    times, counts, step = doc["stop_times_s"], doc["instructions"], doc["step_s"]
    first = rows_in[0]["per_step"]
    rows = [[f"{r['from_s']:g} - {r['to_s']:g} s", f"{r['steps']}", f"{r['per_step']:,.0f}",
             f"{100 * (r['per_step'] / first - 1):+.1f} %"] for r in rows_in]
    from ..cosim import scenarios
    stop = scenarios.load(doc["scenario"]).scenario.stop_time
    if stop in times and times.index(stop) > 1:
        k = times.index(stop)
        steps = round(stop / step) - round(times[0] / step)
        rows.append([f"{times[0]:g} - {stop:g} s (the whole scenario)", f"{steps}",
                     f"{(counts[k] - counts[0]) / steps:,.0f}", ""])
    who = f"{doc['scenario']}, {'through the FMUs' if doc['mode'] == 'fmpy' else 'in process'}, {doc['controller']}"
    before = [f"`{doc['command']}` ({doc['valgrind']}, Python {doc['python']}, {doc['date']}, "
              f"commit {doc['git']}):"]
    return _block([who, "steps", "instructions per step", "vs the first interval"], rows, before=before)


# --------------------------------------------------------------------------- mutation

def _percent(x: Optional[float]) -> str:
    return "n/a" if x is None else f"{100 * x:.1f} %"


def _whole_run(doc: Mapping[str, Any], modules: Mapping[str, Mapping[str, Any]]) -> str:
    """The sentence on the last run that mutated every module of the core (``core_modules``, the
    45-minute target), or ''."""
    core = set(doc.get("core_modules") or ())
    whole = [e for e in modules.values() if core and set(e.get("run_modules") or ()) >= core]
    if not whole:
        return ""
    e = max(whole, key=lambda x: x.get("date") or "")
    load = e.get("run_load_average")
    under = "load average not recorded" if load is None else f"mean load average {load:.1f} on the 2 CPUs"
    mutants = f"{e['run_mutants']} mutants" if e.get("run_mutants") else "every module"
    return (f" The last run of the whole core ({e.get('date') or 'date not recorded'}): {mutants} in "
            f"{e['run_wall_s'] / 60:.1f} min wall ({under}); target: under 45 min.")


def mutation_block(doc: Mapping[str, Any], source: str = "mutation.json") -> str:
    """Per module: killed / total, score, whether the target is met, and which run measured it."""
    modules: Mapping[str, Mapping[str, Any]] = _key(doc, "modules", source)
    target, targets = doc["target"], doc.get("target_modules", [])
    order = list(targets) + sorted(m for m in modules if m not in targets)
    rows = []
    for name in order:
        e = modules.get(name)
        goal = f"{'yes' if name in targets else 'no'}"
        if e is None:
            rows.append([f"`{name}`", "not measured yet", "", goal, ""])
            continue
        met = "" if name not in targets else (" (met)" if e["killed"] >= target * e["total"] else " (**not met**)")
        run = ", ".join(x for x in (e.get("commit") and f"commit {e['commit']}", e.get("date")) if x) or "not recorded"
        rows.append([f"`{name}`", f"{e['killed']} / {e['total']}", _percent(e["killed"] / e["total"]) + met,
                     goal, run])
    killed = sum(e["killed"] for e in modules.values())
    total = sum(e["total"] for e in modules.values())
    after = [f"All measured modules: {killed} / {total} ({_percent(killed / total if total else None)}). "
             f"Target: >= {100 * target:.0f} % killed in the target modules; a timed-out mutant counts as "
             "killed, one no test reaches as surviving." + _whole_run(doc, modules)]
    return _block(["module", "killed / total", "score", "target module", "measured at"],
                  rows, after)


# --------------------------------------------------------------------------- fuzz

def _total(fmus: Mapping[str, Mapping[str, Any]], counter: str) -> int:
    return sum(int(f["counts"].get(counter, 0)) for f in fmus.values())


def fuzz_block(doc: Mapping[str, Any], source: str = "fuzz.json") -> str:
    """The fuzz campaign in one paragraph: cases, calls, time and every anomaly counter."""
    fmus: Dict[str, Mapping[str, Any]] = _key(doc, "fmus", source)
    cases, calls = _total(fmus, "cases"), _total(fmus, "calls")
    anomalies = sum(int(f["anomalies"]) for f in fmus.values())
    named = [("host_crashes", "host crashes"), ("hangs", "hangs"), ("nonfinite_outputs", "non-finite outputs"),
             ("nonfinite_accepted", "non-finite inputs accepted")]
    counts = ", ".join(f"**{_total(fmus, key):,}** {what}" for key, what in named)
    rejected, accepted = _total(fmus, "nonfinite_rejected"), _total(fmus, "nonfinite_accepted")
    such = f"{rejected:,} such steps, all rejected" if accepted == 0 else f"{rejected:,} rejected"
    how = f" in {doc['wall_seconds']:.0f} s on {doc['jobs']} jobs" if "wall_seconds" in doc else ""
    when = f" (finished {doc['finished_utc']})" if "finished_utc" in doc else ""
    text = (f"`python -m runner fuzz --cases {doc['cases_per_fmu']} --seed {doc['seed']}`{when}: "
            f"{len(fmus)} FMUs x {doc['cases_per_fmu']:,} cases = {cases:,} cases ({calls:,} FMI calls){how}: "
            f"{counts} ({such}); {anomalies} anomalies of any kind.")
    return text + "\n"


# --------------------------------------------------------------------------- campaigns

def monte_carlo_block(doc: Mapping[str, Any], source: str = "monte_carlo.json") -> str:
    """The Monte Carlo study per controller: runs passed (with the 95 % interval) and how the
    steady-state error is distributed (studies/monte_carlo.py's summary of the campaign table)."""
    rates: Mapping[str, Mapping[str, Any]] = _key(doc, "rates", source)
    tighter: Mapping[str, Mapping[str, Any]] = doc.get("tighter", {})
    rows = []
    for c, r in rates.items():
        t = tighter.get(c, {})
        cells = [f"{r['passed']} / {r['runs']}", f"{_percent(r['rate_low'])} - {_percent(r['rate_high'])}"]
        cells += [f"{t[k]:.3f}" if k in t else "n/a" for k in ("median", "max")]
        cells += [_percent(t["<= 0.05"]) if "<= 0.05" in t else "n/a"]
        rows.append([label(c)] + cells)
    goal = doc.get("target", {})
    after = [f"`python -m runner campaign {doc['campaign']}` ({doc['scenario']}, {doc['runs_per_controller']} "
             f"draws per controller, seed {doc['seed']}, commit {doc.get('commit', 'not recorded')}, "
             f"{doc['wall_time_s'] / 60:.1f} min on {doc.get('engine', 'the engine')}); pass: {doc['criterion']}."
             + (f" Target: {label(goal['controller'])} passes >= {100 * goal['rate']:.0f} % "
                f"({'met' if goal.get('met') else '**not met**'})." if goal else "")]
    return _block(["controller", "passed", "95 % interval", "steady e max, median (rad)",
                   "steady e max, largest (rad)", "runs within 0.05 rad"], rows, after)


def campaign_bench_block(doc: Mapping[str, Any], source: str = "campaign.json") -> str:
    """The campaign engine's benchmark (benchmarks/bench_campaign.py): scaling, overhead, memory."""
    s: Mapping[str, Any] = _key(doc, "summary", source)

    def verdict(key: str) -> str:
        return "met" if s.get(key) else "**not met**"
    rows = [["2 workers / 1 worker throughput", f"{s['scaling']:.2f} x", f">= {s['scaling_target']:g} x",
             verdict("scaling_met")]]
    if s.get("machine_ceiling") is not None:
        rows.append(["... this machine's ceiling: 2 plain processes at once / 1",
                     f"{s['machine_ceiling']:.2f} x (the scaling is {_percent(s['scaling_of_ceiling'])} of it)",
                     "", ""])
    rows += [["per-task overhead / a bare Scenario 1 run", _percent(s["overhead_fraction"])
              + (f" (95 % interval {_percent(s['overhead_interval_95'][0])} - "
                 f"{_percent(s['overhead_interval_95'][1])})" if "overhead_interval_95" in s else ""),
              f"<= {_percent(s['overhead_target'])}", verdict("overhead_met")],
             ["worker peak memory", f"{s['worker_peak_mb_max']:.0f} MB", f"<= {s['memory_target_mb']:g} MB",
              verdict("memory_met")]]
    before, after_load = s.get("load_average_before"), s.get("load_average_after")
    load = ("" if before is None else
            f" Load average before / after: {_loads(before)} / {_loads(after_load)} (2 CPUs);"
            " the scaling needs both CPUs free.")
    split = ""
    if "overhead_in_task_fraction" in s and "overhead_outside_task_fraction" in s:
        split = (f" The overhead is {_percent(s['overhead_outside_task_fraction'])} outside the task (scheduling,"
                 f" transfer, collection) plus {_percent(s['overhead_in_task_fraction'])} inside it (the same run in"
                 f" a worker thread beside Dask's event loop, median of {s.get('overhead_pairs', 'n/a')} pairs with"
                 " a bare run).")
    if s.get("bare_instance_spread") is not None:
        split += (f" The pairs are spread over {s['instances']} bare processes and {s['instances']} 1-worker"
                  f" clusters: identical processes alone differ among themselves by up to"
                  f" {_percent(s['bare_instance_spread'])} (bare) and {_percent(s['worker_instance_spread'])}"
                  " (workers), for their whole life.")
    return _block(["measure", "measured", "target", ""], rows,
                  [f"`python benchmarks/bench_campaign.py`, medians of {s.get('repeats', 'n/a')} repeats.{split}{load}"])


def _loads(x: Any) -> str:
    return "n/a" if x is None else (f"{x:.1f}" if isinstance(x, (int, float)) else " ".join(f"{v:.1f}" for v in x))


# --------------------------------------------------------------------------- the 6-DOF plant

#: How studies/six_dof.py's measures read in the targets' sentence.
_SIX_DOF_MEASURES = {"pointing_max": "pointing max", "attitude_max": "attitude max", "diverged": "diverged"}


def _six_dof_target(t: Mapping[str, Any]) -> str:
    what = _SIX_DOF_MEASURES.get(t["measure"], t["measure"])
    if t["relation"] == "is":
        goal = "does not diverge" if t["measure"] == "diverged" and t["limit"] is False else f"{what} is {t['limit']}"
    else:
        goal = f"{what} {t['value']:.3f} rad ({t['relation']} {t['limit']:g} rad)"
    where = " from 300 s" if t.get("window") == "from_300s" else ""
    return f"{t['scenario']}{where}, {goal}: {'met' if t['met'] else '**not met**'}"


def six_dof_block(doc: Mapping[str, Any], source: str = "six_dof.json") -> str:
    """The 6-DOF study (studies/six_dof.py) per scenario, controller and roll law: the pointing and
    attitude maxima (Scenario 1 from 300 s, Scenario 2 over the last 20 %), the final error, the
    time saturated and whether the run diverged; then the targets, met or not."""
    runs: Sequence[Mapping[str, Any]] = _key(doc, "runs", source)
    rows, previous = [], None
    for r in runs:
        w = r["from_300s"] or r["last_20pct"]
        cells = [f"{_fixed(w['pointing_max'])} / {_fixed(w['attitude_max'])}", _fixed(r["final"]["attitude_error"]),
                 _fixed(r["time_saturated_s"], 1), "**yes**" if r["diverged"] else "no"]
        rows.append([r["scenario"] if r["scenario"] != previous else "", label(r["controller"]),
                     f"`{r['roll_control']}`"] + cells)
        previous = r["scenario"]
    goals = doc.get("targets", [])
    who = f"{label(goals[0]['controller'])} with `{goals[0]['roll_control']}`" if goals else ""
    after = [f"`python studies/six_dof.py` (commit {doc.get('commit', 'not recorded')}, through the FMUs, "
             f"Gauss-Seidel; errors in rad). Targets, {who}: " + "; ".join(_six_dof_target(t) for t in goals) + "."
             if goals else "`python studies/six_dof.py`: no targets recorded."]
    return _block(["scenario", "controller", "roll law", "pointing / attitude max (rad; S1 from 300 s, S2 last 20 %)",
                   "final error (rad)", "saturated (s)", "diverged"], rows, after)


def six_dof_speed_block(doc: Mapping[str, Any], source: str = "bench_6dof.json") -> str:
    """The 6-DOF plant's speed (benchmarks/bench_6dof.py): Scenario 1 through the FMUs on both plants,
    their ratio against the 2x target, and the instruction counts per step (the drift-free measure)."""
    s: Mapping[str, Any] = _key(doc, "summary", source)
    ratio = s["ratio_wall"]
    rows = [["Scenario 1 through the FMUs, attitude plant", f"{s['attitude_wall_s']:.3f} s", ""],
            ["Scenario 1 through the FMUs, 6-DOF plant", f"{s['6dof_wall_s']:.3f} s", ""],
            ["ratio (of the medians / median of the pairs)",
             f"{ratio['of_medians']:.2f} / {ratio['median_of_pairs']:.2f}",
             f"<= {s['target_ratio']:g} ({'met' if s['target_met'] else '**not met**'})"],
            ["instructions per communication step, attitude / 6-DOF",
             f"{s['attitude_instructions_per_step'] / 1e3:.0f}k / {s['6dof_instructions_per_step'] / 1e3:.0f}k "
             f"({s['ratio_instructions']:.2f} x)", ""]]
    core = (doc.get("machine") or {}).get("fmu_core")
    return _block(["measure", "measured", "target"], rows,
                  [f"`python benchmarks/bench_6dof.py`, medians of {s.get('repeats', 'n/a')} interleaved repeats, "
                   f"proposed controller" + (f"; the FMUs' core: {core}" if core else "") +
                   f". Load average before / after: {_loads(s.get('load_average_before'))} / "
                   f"{_loads(s.get('load_average_after'))} (2 CPUs)."])


def _fixed(x: Optional[float], digits: int = 3) -> str:
    return "n/a" if x is None else f"{x:.{digits}f}"
