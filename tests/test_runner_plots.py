"""Figures (runner/study/plots.py) and the report (runner/study/report.py) from short in-process runs."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Dict

import matplotlib.image as mpimg
import numpy as np
import pytest

from auvtf.closed_loop import simulate
from auvtf.registry import CONTROLLERS
from auvtf.scenario import SetpointSegment, paper_scenario
from auvtf.signals import parameter_fields
from runner.study import metrics as M
from runner.study import plots as P
from runner.study import report as R

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
MAX_BYTES = 300 * 1024


def short_scenario(number: int):
    """30 s versions of the paper scenarios; scenario 2 switches its setpoint at 15 s."""
    sc = replace(paper_scenario(number), stop_time=30.0)
    if number == 2:
        sc = replace(sc, setpoints=(SetpointSegment(15.0, math.radians(75.0), 0.0),
                                    SetpointSegment(30.0, math.radians(-75.0), 0.0)))
    return sc


@pytest.fixture(scope="module")
def runs() -> Dict[int, Dict[str, Dict[str, np.ndarray]]]:
    return {n: {c: M.load_columns(simulate(short_scenario(n), c)) for c in CONTROLLERS} for n in (1, 2)}


def assert_png(path: Path) -> None:
    path = Path(path)
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE, f"{path} is not a PNG"
    assert 0 < len(data) < MAX_BYTES, f"{path}: {len(data)} bytes"
    image = mpimg.imread(path)
    assert image.ndim == 3 and image.shape[0] > 100 and image.shape[1] > 100
    assert np.ptp(image) > 0.1, f"{path} is blank"
    leftovers = [p.name for p in path.parent.iterdir() if p.name.endswith(".tmp")]
    assert not leftovers, f"temporary files left: {leftovers}"


# --------------------------------------------------------------------------- figures

@pytest.mark.parametrize("number", [1, 2])
def test_each_plot_function_writes_a_valid_png(tmp_path: Path, runs, number: int) -> None:
    sc = short_scenario(number)
    r = runs[number]
    raw = {c: M.compute_metrics(cols, sc.torque_limit).as_dict() for c, cols in r.items()}
    norm = M.normalize(raw, M.PAPER_INDICATORS)
    written = [
        P.plot_attitude_error_components(r, tmp_path / "a.png", sc.name),
        P.plot_error_norm(r, tmp_path / "b.png", sc.name),
        P.plot_pointing_error(r, tmp_path / "c.png", sc.name),
        P.plot_torques(r, tmp_path / "d.png", sc.torque_limit, sc.name),
        P.plot_normalized_indicators(norm, tmp_path / "e.png", sc.name),
        P.plot_fls_weights(r["proposed"], tmp_path / "f.png", sc.name),
        P.plot_lambda(r["proposed"], tmp_path / "g.png", sc.name),
        P.plot_quaternion(r, tmp_path / "h.png", sc.name),
        P.plot_trajectory(r, tmp_path / "i.png", sc.name),
    ]
    assert [p.name for p in written] == [f"{c}.png" for c in "abcdefghi"]
    for p in written:
        assert_png(p)


def test_plot_scenario_writes_every_figure(tmp_path: Path, runs) -> None:
    sc = short_scenario(1)
    paths = P.plot_scenario(runs[1], tmp_path / "figs", sc.name, sc.torque_limit)
    assert set(paths) == set(P.FIGURES)
    for stem, p in paths.items():
        assert p == tmp_path / "figs" / f"{sc.name}_{stem}.png"
        assert_png(p)


def test_plot_scenario_without_the_proposed_controller(tmp_path: Path, runs) -> None:
    sc = short_scenario(1)
    only = {c: runs[1][c] for c in ("comparison1", "comparison2")}
    paths = P.plot_scenario(only, tmp_path, sc.name, sc.torque_limit)
    assert "fls_weights" not in paths and "lambda" not in paths and "torques" in paths


def test_save_replaces_existing_file_atomically(tmp_path: Path, runs) -> None:
    target = tmp_path / "x.png"
    target.write_bytes(b"old")
    P.plot_error_norm(runs[1], target)
    assert_png(target)


def test_decimate_keeps_extremes_and_ends() -> None:
    t = np.linspace(0.0, 100.0, 100_001)
    y = np.sin(t) + 0.001 * t
    y[12_345] = 7.0
    y[54_321] = -9.0
    td, yd = P.decimate(t, y, 1000)
    assert td.size <= 1002
    assert yd.max() == 7.0 and yd.min() == -9.0
    assert td[0] == 0.0 and td[-1] == 100.0
    assert np.all(np.diff(td) > 0)
    short_t, short_y = P.decimate(t[:50], y[:50], 1000)
    assert short_t.size == 50


def test_desired_quaternion_matches_rotation() -> None:
    th = np.array([math.pi / 2, -math.radians(75.0), 0.3])
    ps = np.array([0.0, 0.0, -0.7])
    q = P.desired_quaternion(th, ps)
    np.testing.assert_allclose(q[0], [math.sqrt(0.5), 0.0, math.sqrt(0.5), 0.0], atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-15)
    for (w, x, y, z), a, b in zip(q, th, ps):
        rq = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                       [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                       [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
        rz = np.array([[math.cos(b), -math.sin(b), 0], [math.sin(b), math.cos(b), 0], [0, 0, 1]])
        ry = np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])
        np.testing.assert_allclose(rq, rz @ ry, atol=1e-14)


def test_desired_quaternion_agrees_with_plant_at_start(runs) -> None:
    cols = runs[1]["proposed"]
    q = P.desired_quaternion(np.zeros(1), np.zeros(1))[0]
    np.testing.assert_allclose([cols[f"plant.q{i}"][0] for i in range(4)], q, atol=1e-12)


# --------------------------------------------------------------------------- report

@pytest.fixture(scope="module")
def report_dir(tmp_path_factory, runs):
    out = tmp_path_factory.mktemp("report")
    results = [R.analyze_scenario(short_scenario(n), runs[n], out / "figures") for n in (1, 2)]
    return out, results, R.write_report(out, results)


def test_report_contains_every_table_and_figure(report_dir) -> None:
    out, results, path = report_dir
    assert path == out / "report.md"
    text = path.read_text()
    assert "## Paper claims, point by point" in text
    assert "## Gain tables (values used in the runs)" in text
    for scen in results:
        assert f"## {scen.name}" in text
        for stem in P.FIGURES:
            link = f"(figures/{scen.name}_{stem}.png)"
            assert link in text, f"missing figure link {link}"
            assert (out / "figures" / f"{scen.name}_{stem}.png").is_file()
    for heading in ("### Indicators (raw)", "### Normalized indicators", "### Saturation and torques",
                    "### Steady-state error (measured) and settling"):
        assert text.count(heading) == len(results), heading
    for _, header in R.RAW_COLUMNS + R.STATE_COLUMNS + R.STEADY_COLUMNS:
        assert header in text, header
    for controller, spec in CONTROLLERS.items():
        assert f"`{controller}` ({spec.params.__name__})" in text
        for f in parameter_fields(spec.params):
            assert f"| `{f.name}` |" in text, f"{controller}.{f.name} missing from the gain table"
    # Measured numbers appear as written: the proposed controller's ISE of scenario 1.
    ise = results[0].metrics["proposed"]["ise"]
    assert f"{ise:.5g}" in text
    # Every claim verdict is one of the promised words.
    for c in R.check_claims({s.name: s for s in results}):
        assert c.verdict in ("reproduced", "not reproduced")
        assert f"**{c.verdict}**" in text


def test_gain_table_uses_the_run_values(tmp_path: Path, runs) -> None:
    sc = short_scenario(1)
    params = {"proposed": R.parameters_used("proposed", {"k3": 42.0})}
    res = R.analyze_scenario(sc, {"proposed": runs[1]["proposed"]}, parameters=params)
    text = R.write_report(tmp_path, [res]).read_text()
    assert "| `k3` | 42 | N.m.s |" in text
    header, rows = R.gain_rows("proposed", {"s1": {"k3": 42.0}, "s2": {"k3": 30.0}})
    assert header[1:3] == ["value (s1)", "value (s2)"]
    k3 = next(r for r in rows if r[0] == "`k3`")
    assert k3[1:3] == ["42", "30"]
    eps = next(r for r in rows if r[0] == "`eps`")
    assert eps[1].endswith("(default)")


def synthetic(name: str, sat=(2.0, 7.0, 0.0), ise=(1.0, 2.0, 3.0), itse=(1.0, 2.0, 3.0),
              ce=(100.0, 105.0, 95.0), ss=(0.05, 0.2, 0.3), ss_max=None) -> R.ScenarioResult:
    ctrls = ("proposed", "comparison1", "comparison2")
    ss_max = ss_max or tuple(2 * v for v in ss)
    metrics = {c: {"time_in_saturation": sat[i], "ise": ise[i], "itse": itse[i], "ce": ce[i],
                   "ss_error_mean": ss[i], "ss_error_max": ss_max[i]} for i, c in enumerate(ctrls)}
    return R.ScenarioResult(name, "synthetic", 15.0, 800.0, 0.1, metrics,
                            M.normalize(metrics, M.PAPER_INDICATORS))


def verdicts(**kw) -> Dict[str, str]:
    s1 = synthetic("scenario1", **kw)
    s2 = synthetic("scenario2", **kw)
    return {f"{c.key}/{c.scenario}": c.verdict for c in R.check_claims({"scenario1": s1, "scenario2": s2})}


def test_claims_reproduced_with_paper_like_metrics() -> None:
    v = verdicts()
    assert v == {k: "reproduced" for k in ("a/scenario1", "b/scenario1", "c/scenario1", "d/scenario1",
                                           "b/scenario2", "c/scenario2", "d/scenario2")}


@pytest.mark.parametrize("kw,flipped", [
    ({"sat": (0.0, 0.0, 0.0)}, "a/scenario1"),                 # no saturation at all
    ({"sat": (2.0, 2.5, 0.0)}, "a/scenario1"),                 # Comparison 1 far from 7 s
    ({"sat": (7.0, 7.0, 0.0)}, "a/scenario1"),                 # proposed far from 2 s
    ({"ise": (2.5, 2.0, 3.0)}, "b/scenario1"),                 # Comparison 1 better on ISE
    ({"itse": (3.0, 2.0, 3.0)}, "b/scenario1"),                # ITSE not best
    ({"ce": (100.0, 150.0, 50.0)}, "c/scenario1"),             # +-50 %: not 'about equal'
    ({"ce": (100.0, 100.0, 130.0)}, "c/scenario1"),            # one at +18 % of the mean
    ({"ss": (0.25, 0.2, 0.3)}, "d/scenario1"),                # mean not the smallest
    ({"ss_max": (0.25, 0.4, 0.2)}, "d/scenario1"),            # mean smallest, maximum not
])
def test_claims_flip_to_not_reproduced(kw, flipped: str) -> None:
    v = verdicts(**kw)
    assert v[flipped] == "not reproduced"
    scenario_claims = flipped.split("/")[0]
    if scenario_claims != "a":                                  # the same data feed scenario 2
        assert v[f"{scenario_claims}/scenario2"] == "not reproduced"
    others = {k: s for k, s in v.items() if k.split("/")[0] != scenario_claims}
    assert set(others.values()) == {"reproduced"}


def test_ce_tolerance_boundary() -> None:
    # 100, 100, 120: mean 106.7, largest deviation +12.5 %; 100, 100, 127.5: mean 109.2, +16.8 %.
    assert verdicts(ce=(100.0, 100.0, 120.0))["c/scenario1"] == "reproduced"
    assert verdicts(ce=(100.0, 100.0, 127.5))["c/scenario1"] == "not reproduced"


def test_claims_not_checked_without_the_scenario() -> None:
    checks = R.check_claims({"scenario2": synthetic("scenario2")})
    by = {f"{c.key}/{c.scenario}": c for c in checks}
    assert by["a/scenario1"].verdict == "not checked"
    assert by["b/scenario1"].verdict == "not checked"
    assert by["b/scenario2"].verdict == "reproduced"


def test_report_claims_section_follows_synthetic_metrics(tmp_path: Path) -> None:
    good = R.write_report(tmp_path / "good", [synthetic("scenario1"), synthetic("scenario2")]).read_text()
    bad = R.write_report(tmp_path / "bad", [synthetic("scenario1", ise=(9.0, 1.0, 1.0)),
                                            synthetic("scenario2")]).read_text()
    assert "7 of 7 checked claims reproduced." in good
    assert "6 of 7 checked claims reproduced." in bad
    assert "**not reproduced**" in bad and "**not reproduced**" not in good


def test_format_normalized_table() -> None:
    norm = {"proposed": {"ise": 0.2, "itse": 0.25, "ce": math.nan},
            "comparison1": {"ise": 0.8, "itse": 0.75, "ce": 0.5}}
    text = R.format_normalized_table(norm, title="scenario1")
    lines = text.splitlines()
    assert lines[0] == "scenario1"
    assert lines[1].split() == ["controller", "ISE", "ITSE", "CE"]
    assert lines[3].split() == ["Proposed", "0.200", "0.250", "n/a"]
    assert lines[4].split() == ["Comparison", "1", "0.800", "0.750", "0.500"]
