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


# --------------------------------------------------------------------------- the plotted data

@pytest.fixture
def drawn(monkeypatch) -> Dict[str, object]:
    """The Figure each plot function saves, by file name (the PNG is still written)."""
    figures: Dict[str, object] = {}
    original = P.save_png

    def capture(fig, path):
        figures[Path(path).name] = fig
        return original(fig, path)
    monkeypatch.setattr(P, "save_png", capture)
    return figures


def labelled(ax) -> Dict[str, object]:
    """The axes' lines that carry a legend label, by label."""
    return {ln.get_label(): ln for ln in ax.get_lines() if not ln.get_label().startswith("_")}


def expected_errors(cols) -> np.ndarray:
    """vee(log(R_d^T R)) from the plant's rotation matrix and the setpoint, by scipy."""
    from scipy.spatial.transform import Rotation
    r = np.stack([[np.asarray(cols[f"plant.R{i}{j}"]) for j in (1, 2, 3)] for i in (1, 2, 3)]).transpose(2, 0, 1)
    desired = Rotation.from_euler("ZY", np.stack([cols["runner.psi_d"], cols["runner.theta_d"]], axis=-1))
    return (desired.inv() * Rotation.from_matrix(r)).as_rotvec()


def expected_desired_quaternion(cols) -> np.ndarray:
    from scipy.spatial.transform import Rotation
    q = Rotation.from_euler("ZY", np.stack([cols["runner.psi_d"], cols["runner.theta_d"]], axis=-1)).as_quat()
    q = np.column_stack([q[:, 3], q[:, :3]])
    return np.where(q[:, :1] < 0.0, -q, q)


def same(line, x, y, atol: float = 0.0) -> None:
    np.testing.assert_array_equal(line.get_xdata(), x)
    np.testing.assert_allclose(line.get_ydata(), y, rtol=0.0, atol=atol)


@pytest.mark.parametrize("number", [1, 2])
def test_the_figures_draw_the_runs_columns(tmp_path: Path, runs, drawn, number: int) -> None:
    """Read back every figure's lines and bars and compare them with the run's columns (the runs
    are short, so nothing is decimated): which signal is drawn, against which time, per axis."""
    sc = short_scenario(number)
    r = runs[number]
    labels = {c: P.style(c)[1] for c in r}
    raw = {c: M.compute_metrics(cols, sc.torque_limit).as_dict() for c, cols in r.items()}
    total = {m: sum(raw[c][m] for c in r) for m in M.PAPER_INDICATORS}
    norm = {c: {m: raw[c][m] / total[m] for m in M.PAPER_INDICATORS} for c in r}
    P.plot_scenario(r, tmp_path, sc.name, sc.torque_limit, normalized=norm)
    fig = lambda stem: drawn[f"{sc.name}_{stem}.png"]                     # noqa: E731
    changes = [float(t) for t in np.asarray(r["proposed"]["time"])[1:][np.diff(r["proposed"]["runner.theta_d"]) != 0]]
    assert len(changes) == (1 if number == 2 else 0)

    # Attitude error components: one panel per component, one line per controller.
    axes = fig("attitude_error").axes
    assert len(axes) == 3
    for i, ax in enumerate(axes):
        lines = labelled(ax)
        assert set(lines) == set(labels.values())
        for c, cols in r.items():
            same(lines[labels[c]], cols["time"], expected_errors(cols)[:, i], atol=1e-12)
        marks = [ln.get_xdata()[0] for ln in ax.get_lines() if ln.get_label().startswith("_")]
        assert marks == pytest.approx(changes)
    # Error norm (log scale, floored at 1e-6) and pointing error (degrees, floored at 1e-4).
    ax = fig("error_norm").axes[0]
    assert ax.get_yscale() == "log"
    for c, cols in r.items():
        e = np.linalg.norm(expected_errors(cols), axis=1)
        same(labelled(ax)[labels[c]], cols["time"], np.maximum(e, 1e-6), atol=1e-12)
    ax = fig("pointing_error").axes[0]
    for c, cols in r.items():
        body = np.stack([cols["plant.R11"], cols["plant.R21"], cols["plant.R31"]], axis=-1)
        th, ps = np.asarray(cols["runner.theta_d"]), np.asarray(cols["runner.psi_d"])
        want = np.stack([np.cos(th) * np.cos(ps), np.cos(th) * np.sin(ps), -np.sin(th)], axis=-1)
        angle = np.degrees(np.arctan2(np.linalg.norm(np.cross(body, want), axis=1), np.sum(body * want, axis=1)))
        same(labelled(ax)[labels[c]], cols["time"], np.maximum(angle, 1e-4), atol=1e-9)
    # Torques: applied torques as steps ("steps-post"), whole run then zoom windows, +-limit lines.
    f = fig("torques")
    grid = np.array(f.axes).reshape(2, -1)
    t = np.asarray(r["proposed"]["time"])
    windows = [(t[0], t[-1]), (t[0], min(t[0] + P.ZOOM_SECONDS, t[-1]))] + \
        [(max(tc - 0.1 * P.ZOOM_SECONDS, t[0]), min(tc + P.ZOOM_SECONDS, t[-1])) for tc in changes]
    assert grid.shape[1] == len(windows)
    for row, axis in enumerate("yz"):
        for col, (a, b) in enumerate(windows):
            ax = grid[row, col]
            lines = labelled(ax)
            for c, cols in r.items():
                sel = (t >= a) & (t <= b)
                assert lines[labels[c]].get_drawstyle() == "steps-post"
                same(lines[labels[c]], t[sel], np.asarray(cols[f"runner.tau_{axis}_applied"])[sel])
            levels = sorted(ln.get_ydata()[0] for ln in ax.get_lines()
                            if ln.get_label().startswith("_") and np.ptp(ln.get_ydata()) == 0.0)
            assert levels == [-sc.torque_limit, sc.torque_limit]
            assert ax.get_xlim() == pytest.approx((a, b))
    # Normalized indicators: one group of bars per indicator, bar heights = J_i / sum_j J_j.
    ax = fig("indicators").axes[0]
    containers = {cont.get_label(): cont for cont in ax.containers}
    assert set(containers) == set(labels.values())
    for c in r:
        heights = [bar.get_height() for bar in containers[labels[c]]]
        assert heights == pytest.approx([norm[c][m] for m in M.PAPER_INDICATORS], rel=1e-15)
    for i, m in enumerate(M.PAPER_INDICATORS):
        assert sum(containers[labels[c]][i].get_height() for c in r) == pytest.approx(1.0, abs=1e-12)
    assert [tick.get_text() for tick in ax.get_xticklabels()] == [m.upper() for m in M.PAPER_INDICATORS]
    # FLS weights (pitch and yaw panels, five weights each) and lambda of the proposed controller.
    cols = r["proposed"]
    for ax, axis in zip(fig("fls_weights").axes, "yz"):
        lines = [ln for ln in ax.get_lines() if not ln.get_label().startswith("_")]
        assert len(lines) == 5
        for i, ln in enumerate(lines):
            same(ln, cols["time"], cols[f"controller.fls_weight_{axis}_{i + 1}"])
    lines = [ln for ln in fig("lambda").axes[0].get_lines() if not ln.get_label().startswith("_")]
    assert len(lines) == 2
    same(lines[0], cols["time"], cols["controller.lambda_y"])
    same(lines[1], cols["time"], cols["controller.lambda_z"])
    # Quaternion: q0..q3 per panel, every controller, and the desired quaternion dashed.
    for i, ax in enumerate(fig("quaternion").axes):
        lines = labelled(ax)
        for c, cols in r.items():
            same(lines[labels[c]], cols["time"], cols[f"plant.q{i}"])
        first = next(iter(r.values()))
        assert lines["desired"].get_linestyle() == "--"
        same(lines["desired"], first["time"], expected_desired_quaternion(first)[:, i], atol=1e-15)
    # Trajectory: the 3-D path (x, y, z) and its x-z view, the start point at the origin.
    ax3, ax2 = fig("trajectory").axes
    lines3, lines2 = labelled(ax3), labelled(ax2)
    for c, cols in r.items():
        x3, y3, z3 = lines3[labels[c]].get_data_3d()
        np.testing.assert_array_equal(x3, cols["plant.x"])
        np.testing.assert_array_equal(y3, cols["plant.y"])
        np.testing.assert_array_equal(z3, cols["plant.z"])
        same(lines2[labels[c]], cols["plant.x"], cols["plant.z"])
    assert list(lines2["start"].get_xdata()) == [0.0] and list(lines2["start"].get_ydata()) == [0.0]
    assert ax3.zaxis_inverted() and ax2.yaxis_inverted()            # NED: depth drawn downward


def test_a_decimated_line_draws_samples_of_the_run_and_keeps_its_extremes(tmp_path: Path, drawn) -> None:
    """A run longer than MAX_POINTS is drawn through a subset of its own samples (no new
    points), with its first and last sample and its extremes."""
    t = np.arange(20001) * 0.05
    cols = {"time": t, "controller.lambda_y": np.sin(0.37 * t) * np.exp(-t / 500.0) + 0.001 * t,
            "controller.lambda_z": np.cos(1.3 * t) ** 3, "runner.theta_d": np.zeros_like(t),
            "runner.psi_d": np.zeros_like(t)}
    cols["controller.lambda_z"][7777] = 5.0
    P.plot_lambda(cols, tmp_path / "l.png")
    lines = [ln for ln in drawn["l.png"].axes[0].get_lines() if not ln.get_label().startswith("_")]
    for ln, name in zip(lines, ("controller.lambda_y", "controller.lambda_z")):
        x, y = np.asarray(ln.get_xdata()), np.asarray(ln.get_ydata())
        assert 2 <= x.size <= P.MAX_POINTS + 2 and np.all(np.diff(x) > 0)
        idx = np.searchsorted(t, x)
        np.testing.assert_array_equal(t[idx], x)
        np.testing.assert_array_equal(cols[name][idx], y)
        assert x[0] == t[0] and x[-1] == t[-1]
        assert y.max() == cols[name].max() and y.min() == cols[name].min()


# --------------------------------------------------------------------------- free roll (6-DOF plant)

@pytest.fixture(scope="module")
def free_roll_runs() -> Dict[str, Dict[str, np.ndarray]]:
    """30 s of Scenario 1 with roll free (the disturbance's roll moment turns the vehicle)."""
    return {c: M.load_columns(simulate(short_scenario(1), c, plant_params={"roll_mode": "free"}))
            for c in ("proposed", "comparison1")}


def test_roll_figure_only_with_free_roll(tmp_path: Path, runs, free_roll_runs, drawn) -> None:
    sc = short_scenario(1)
    assert not P.has_free_roll(runs[1]) and P.has_free_roll(free_roll_runs)
    assert "roll" not in P.plot_scenario(runs[1], tmp_path / "locked", sc.name, sc.torque_limit)
    paths = P.plot_scenario(free_roll_runs, tmp_path / "free", sc.name, sc.torque_limit)
    assert set(paths) == set(P.FIGURES) | set(P.FREE_ROLL_FIGURES)
    assert_png(paths["roll"])
    assert_png(paths["trajectory"])
    # The roll figure draws phi and omega_x of each run (degrees), against its time.
    phi_ax, rate_ax = drawn[f"{sc.name}_roll.png"].axes
    for c, cols in free_roll_runs.items():
        label = P.style(c)[1]
        same(labelled(phi_ax)[label], cols["time"], np.degrees(cols["plant.phi"]))
        same(labelled(rate_ax)[label], cols["time"], np.degrees(cols["plant.omega_x"]))
    assert P.plot_scenario(runs[1], tmp_path / "forced", sc.name, sc.torque_limit, free_roll=True)["roll"].is_file()


def test_report_links_the_roll_figure_with_its_caption(tmp_path: Path, free_roll_runs) -> None:
    res = R.analyze_scenario(short_scenario(1), free_roll_runs, tmp_path / "figures")
    text = R.write_report(tmp_path, [res]).read_text()
    assert f"**{P.FREE_ROLL_FIGURES['roll']}**" in text
    assert f"(figures/{res.name}_roll.png)" in text
