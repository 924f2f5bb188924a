"""Metrics of runner/study/metrics.py against closed forms and synthetic signals.

Quadrature facts the tolerances rest on:
- the trapezoid rule is exact for integrands linear in t, so constant e gives ISE = e^2 T and
  ITSE = e^2 T^2 / 2 up to rounding (relative 1e-12);
- for e = a t on a uniform grid of step h, f = e^2 = a^2 t^2 has f'' = 2 a^2 constant, so the
  composite trapezoid error -(1/12) sum h^3 f'' is exactly a^2 T h^2 / 6 (overestimate); for
  t e^2 = a^2 t^3, f'' = 6 a^2 t and the per-interval error h^3 f''(midpoint) / 12 is exact for a
  cubic, summing to a^2 T^2 h^2 / 4;
- CE of a torque held constant on each interval is an exact left Riemann sum.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path
from typing import Dict

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from auvtf.closed_loop import simulate
from auvtf.scenario import paper_scenario
from runner.study import metrics as M


def columns(t: np.ndarray, ex=None, ey=None, ez=None, tau_y=None, tau_z=None, cmd_y=None, cmd_z=None,
            theta=None, psi=None, theta_d=None, psi_d=None) -> Dict[str, np.ndarray]:
    """Synthetic result columns, zero where not given. The plant's attitude is R = R_d exp(err)
    when an error (ex, ey, ez) is given, else R = Rz(psi) Ry(theta); built with scipy's Rotation
    (an independent formulation of the metrics' quaternion algebra)."""
    z = np.zeros_like(t)
    tau_y = z if tau_y is None else np.asarray(tau_y, dtype=float)
    tau_z = z if tau_z is None else np.asarray(tau_z, dtype=float)
    cmd_y = tau_y if cmd_y is None else np.asarray(cmd_y, dtype=float)
    cmd_z = tau_z if cmd_z is None else np.asarray(cmd_z, dtype=float)
    th_d = z if theta_d is None else np.asarray(theta_d, dtype=float)
    ps_d = z if psi_d is None else np.asarray(psi_d, dtype=float)
    desired = Rotation.from_euler("ZY", np.stack([ps_d, th_d], axis=-1))
    if any(v is not None for v in (ex, ey, ez)):
        err = np.stack([z if v is None else np.asarray(v, dtype=float) for v in (ex, ey, ez)], axis=-1)
        plant = desired * Rotation.from_rotvec(err)
    else:
        th = z if theta is None else np.asarray(theta, dtype=float)
        ps = z if psi is None else np.asarray(psi, dtype=float)
        plant = Rotation.from_euler("ZY", np.stack([ps, th], axis=-1))
    cols = {"time": t, "runner.tau_y_applied": tau_y, "runner.tau_z_applied": tau_z,
            "controller.tau_y_cmd": cmd_y, "controller.tau_z_cmd": cmd_z,
            "runner.theta_d": th_d, "runner.psi_d": ps_d}
    r = plant.as_matrix()
    for i in range(3):
        for j in range(3):
            cols[f"plant.R{i + 1}{j + 1}"] = r[:, i, j]
    x, y, zq, w = plant.as_quat().T                 # scipy: scalar last
    for i, v in enumerate((w, x, y, zq)):
        cols[f"plant.q{i}"] = v
    return cols


def grid(T: float = 800.0, h: float = 0.1) -> np.ndarray:
    n = int(round(T / h))
    return np.arange(n + 1) * h


# --------------------------------------------------------------------------- ISE / ITSE

@pytest.mark.parametrize("T,h", [(800.0, 0.1), (7.0, 0.25)])
def test_constant_error_is_integrated_exactly(T: float, h: float) -> None:
    t = grid(T, h)
    e = 0.3
    # Split e over the components to test the norm as well: (0.18, 0.24, 0) has norm 0.3.
    cols = columns(t, ex=np.full_like(t, 0.18), ey=np.full_like(t, -0.24))
    np.testing.assert_allclose(M.attitude_error(cols), e, rtol=1e-15)
    assert M.ise(cols) == pytest.approx(e * e * T, rel=1e-12)
    assert M.itse(cols) == pytest.approx(e * e * T * T / 2.0, rel=1e-12)


def test_constant_error_on_a_nonuniform_grid() -> None:
    rng = np.random.default_rng(3)
    t = np.concatenate([[0.0], np.cumsum(rng.uniform(0.01, 0.3, 500))])
    cols = columns(t, ez=np.full_like(t, 0.7))
    T = t[-1]
    assert M.ise(cols) == pytest.approx(0.49 * T, rel=1e-12)
    assert M.itse(cols) == pytest.approx(0.49 * T * T / 2.0, rel=1e-12)


def test_linear_error_matches_closed_form_with_exact_trapezoid_error() -> None:
    T, h, a = 800.0, 0.1, 2e-3
    t = grid(T, h)
    cols = columns(t, ex=0.6 * a * t, ey=0.8 * a * t)     # |e| = a t
    exact_ise = a * a * T ** 3 / 3.0
    err_ise = a * a * T * h * h / 6.0                     # -(1/12) sum h^3 f'', f'' = 2 a^2
    assert M.ise(cols) == pytest.approx(exact_ise + err_ise, rel=1e-12)
    # The bound T h^2 max|f''| / 12 holds (with equality here, so allow the rounding of the
    # sum, ~1e-13 absolute on 683) and the error is small.
    assert abs(M.ise(cols) - exact_ise) <= T * h * h * 2.0 * a * a / 12.0 + 1e-12 * exact_ise
    assert abs(M.ise(cols) - exact_ise) / exact_ise == pytest.approx(h * h / (2.0 * T * T), rel=1e-6)
    exact_itse = a * a * T ** 4 / 4.0
    err_itse = a * a * T * T * h * h / 4.0
    assert M.itse(cols) == pytest.approx(exact_itse + err_itse, rel=1e-12)
    # The error estimate reproduces the true trapezoid error (f'' is exact from differences).
    assert M.trapezoid_error_estimate(t, (a * t) ** 2) == pytest.approx(err_ise, rel=1e-6)
    assert M.trapezoid_error_estimate(t, t * (a * t) ** 2) == pytest.approx(err_itse, rel=1e-3)


def test_trapezoid_rejects_mismatched_arrays() -> None:
    with pytest.raises(ValueError):
        M.trapezoid(np.arange(3.0), np.arange(4.0))


# --------------------------------------------------------------------------- CE

def test_control_energy_of_piecewise_constant_torque_is_exact() -> None:
    rng = np.random.default_rng(7)
    t = np.concatenate([[0.0], np.cumsum(rng.uniform(0.05, 0.2, 200))])
    ty = rng.uniform(-15.0, 15.0, t.size)
    tz = rng.uniform(-15.0, 15.0, t.size)
    ty[-1] = tz[-1] = 1e6                  # the last row's torque lies beyond the run: unused
    cols = columns(t, tau_y=ty, tau_z=tz)
    expected = sum((ty[k] ** 2 + tz[k] ** 2) * (t[k + 1] - t[k]) for k in range(t.size - 1))
    assert M.control_energy(cols) == pytest.approx(expected, rel=1e-13)


def test_control_energy_constant_torque() -> None:
    t = grid(800.0, 0.1)
    cols = columns(t, tau_y=np.full_like(t, 3.0), tau_z=np.full_like(t, -4.0))
    assert M.control_energy(cols) == pytest.approx(25.0 * 800.0, rel=1e-12)


# --------------------------------------------------------------------------- normalize

def test_normalized_values_sum_to_one_per_metric() -> None:
    raw = {"proposed": {"ise": 2.0, "itse": 10.0, "ce": 5.0},
           "comparison1": {"ise": 3.0, "itse": 30.0, "ce": 5.0},
           "comparison2": {"ise": 5.0, "itse": 60.0, "ce": 5.0}}
    norm = M.normalize(raw)
    for m in ("ise", "itse", "ce"):
        assert sum(norm[c][m] for c in raw) == pytest.approx(1.0, abs=1e-15)
    assert norm["proposed"]["ise"] == pytest.approx(0.2)
    assert norm["comparison2"]["itse"] == pytest.approx(0.6)
    assert norm["comparison1"]["ce"] == pytest.approx(1.0 / 3.0)


def test_normalize_degenerate_and_subset() -> None:
    raw = {"a": {"x": 0.0, "y": 1.0, "only_a": 1.0}, "b": {"x": 0.0, "y": -1.0}}
    norm = M.normalize(raw)
    assert set(norm["a"]) == {"x", "y"}                 # only the common metrics
    assert all(math.isnan(norm[c][m]) for c in norm for m in ("x", "y"))
    only_x = M.normalize(raw, ["x"])
    assert set(only_x) == {"a", "b"} and all(set(v) == {"x"} for v in only_x.values())
    assert M.normalize({"a": {"x": 1.0}, "b": {"x": 3.0}}, ["x"]) == {"a": {"x": 0.25}, "b": {"x": 0.75}}


# --------------------------------------------------------------------------- saturation

def test_saturation_time_of_a_synthetic_signal() -> None:
    h, lim = 0.1, 15.0
    t = grid(10.0, h)                                  # 100 intervals
    ty = np.full_like(t, 3.0)
    tz = np.full_like(t, -2.0)
    ty[10:30] = lim                                    # intervals 10..29 on pitch
    tz[25:40] = -lim                                   # intervals 25..39 on yaw (overlap 25..29)
    ty[70:72] = -lim                                   # a second episode of 2 intervals
    ty[-1] = lim                                       # last row: no interval after stop time
    cols = columns(t, tau_y=ty, tau_z=tz)
    assert M.time_in_saturation(cols, lim) == pytest.approx(32 * h, rel=1e-12)
    episodes = M.saturation_episodes(cols, lim)
    assert episodes == [(pytest.approx(1.0), pytest.approx(4.0)), (pytest.approx(7.0), pytest.approx(7.2))]


def test_saturation_counts_command_mismatch_and_respects_jacobi_lag() -> None:
    h, lim = 0.1, 15.0
    t = grid(2.0, h)
    cmd = np.linspace(-20.0, 20.0, t.size)
    # Gauss-Seidel: applied_k = sat(cmd_k).
    gs = columns(t, tau_y=np.clip(cmd, -lim, lim), cmd_y=cmd)
    n_sat = int(np.sum(np.abs(cmd[:-1]) > lim))
    assert M.command_lag_of(gs, lim) == 0
    assert M.time_in_saturation(gs, lim) == pytest.approx(n_sat * h)
    for lag in (1, 2):
        # Jacobi: applied_k = sat(cmd_k-lag), the initial command 0 before that.
        applied = np.concatenate([np.zeros(lag), np.clip(cmd, -lim, lim)[:-lag]])
        jac = columns(t, tau_y=applied, cmd_y=cmd)
        assert M.command_lag_of(jac, lim) == lag
        expected = int(np.sum(np.abs(applied[:-1]) >= lim))
        assert M.time_in_saturation(jac, lim, command_lag=lag) == pytest.approx(expected * h)
        assert M.time_in_saturation(jac, lim) == pytest.approx(expected * h)      # inferred lag
        # Read with the wrong lag, every ramp row disagrees with "its" command: all flagged.
        assert M.time_in_saturation(jac, lim, command_lag=0) == pytest.approx(t[-1])
    # A command that differs from the applied torque without reaching the limit counts, and
    # no lag explains such columns.
    odd = columns(t, tau_y=np.zeros_like(t), cmd_y=np.where(t < 0.5, 1.0, 0.0))
    assert M.time_in_saturation(odd, lim, command_lag=0) == pytest.approx(5 * h)
    with pytest.raises(ValueError):
        M.command_lag_of(odd, lim, max_lag=3)


def test_saturation_rejects_bad_limit() -> None:
    t = grid(1.0, 0.1)
    with pytest.raises(ValueError):
        M.time_in_saturation(columns(t), 0.0)


# --------------------------------------------------------------------------- steady state, settling

@pytest.mark.parametrize("T,h", [(800.0, 0.1), (1000.0, 0.1), (30.0, 0.1), (9.0, 0.3)])
def test_steady_state_window_is_exactly_the_last_20_percent(T: float, h: float) -> None:
    t = grid(T, h)
    w = M.steady_state_window(t)
    tw = t[w]
    assert tw[-1] - tw[0] == pytest.approx(0.2 * T, rel=1e-12)
    assert np.count_nonzero(w) == int(round(0.2 * (t.size - 1))) + 1
    assert np.all(w[np.argmax(w):])                    # one contiguous block at the end


def test_steady_state_error_mean_and_max() -> None:
    t = grid(100.0, 0.1)
    e = np.where(t < 80.0, 5.0, 0.1 + 0.01 * (t - 80.0))   # linear in the window: 0.1 .. 0.3
    mean, peak, start = M.steady_state_error(t, e)
    assert start == pytest.approx(80.0)
    assert mean == pytest.approx(0.2, rel=1e-12)              # time average of a linear ramp
    assert peak == pytest.approx(0.3, rel=1e-12)


def test_settling_time_definition() -> None:
    h = 0.1
    t = grid(20.0, h)
    e = np.exp(-t)
    band = math.exp(-5.05)                 # e <= band from the first sample after t = 5.05
    assert M.settling_time(t, e, band) == pytest.approx(5.1, abs=1e-12)
    assert M.settling_time(t, e, 2.0) == 0.0                     # never outside
    assert math.isnan(M.settling_time(t, e, 1e-12))               # ends outside
    e2 = e.copy()
    e2[t > 12.0] = np.where(t[t > 12.0] < 12.55, 1.0, 0.0)       # re-leaves the band at 12.1..12.5
    assert M.settling_time(t, e2, band) == pytest.approx(12.6, abs=1e-12)
    assert M.settling_time(t, e2, band, start=10.0) == pytest.approx(2.6, abs=1e-12)


def test_setpoint_changes() -> None:
    t = grid(10.0, 0.1)
    th = np.where(t <= 5.0 + 1e-12, 1.3, -1.3)
    assert M.setpoint_changes(columns(t, theta_d=th)) == [pytest.approx(5.1)]
    assert M.setpoint_changes(columns(t)) == []


# --------------------------------------------------------------------------- pointing error

def test_pointing_error_is_the_pitch_difference() -> None:
    t = grid(10.0, 0.1)
    theta = np.linspace(0.0, math.pi / 2.0, t.size)
    theta_d = np.full_like(t, math.radians(90.0))
    psi = np.full_like(t, 0.4)
    cols = columns(t, theta=theta, psi=psi, theta_d=theta_d, psi_d=psi)
    np.testing.assert_allclose(M.pointing_error(cols), np.abs(theta_d - theta), atol=1e-12)
    # A pure yaw error at level pitch: the angle is the yaw difference.
    cols = columns(t, psi=np.full_like(t, 0.3), psi_d=np.full_like(t, -0.2))
    np.testing.assert_allclose(M.pointing_error(cols), 0.5, atol=1e-12)


def test_desired_x_axis_vertical_dive() -> None:
    np.testing.assert_allclose(M.desired_x_axis(np.array([math.pi / 2]), np.array([0.0])),
                               [[0.0, 0.0, -1.0]], atol=1e-15)


# --------------------------------------------------------------------------- on a simulation

@pytest.fixture(scope="module")
def short_runs() -> Dict[str, Dict[str, np.ndarray]]:
    sc = replace(paper_scenario(1), stop_time=30.0)
    return {c: M.load_columns(simulate(sc, c)) for c in ("proposed", "comparison1", "comparison2")}


def test_compute_metrics_on_a_simulation(short_runs) -> None:
    from runner.study.summary import time_in_saturation as summary_saturation
    sc = replace(paper_scenario(1), stop_time=30.0)
    for cols in short_runs.values():
        m = M.compute_metrics(cols, sc.torque_limit)
        d = m.as_dict()
        assert all(math.isfinite(v) for k, v in d.items() if k != "settling_time")
        # CE and ISE from the columns by the definitions (the torque held over [t_k, t_k+1), e from
        # scipy's rotations), not by the module's helpers.
        t = cols["time"]
        ce = math.fsum((cols["runner.tau_y_applied"][k] ** 2 + cols["runner.tau_z_applied"][k] ** 2)
                       * (t[k + 1] - t[k]) for k in range(t.size - 1))
        assert d["ce"] == pytest.approx(ce, rel=1e-12) and ce > 0.0
        rot = Rotation.from_matrix(np.stack([[cols[f"plant.R{i}{j}"] for j in (1, 2, 3)] for i in (1, 2, 3)])
                                   .transpose(2, 0, 1))
        desired = Rotation.from_euler("ZY", np.stack([cols["runner.psi_d"], cols["runner.theta_d"]], axis=-1))
        e = (desired.inv() * rot).magnitude()
        ise = math.fsum(0.5 * (e[k] ** 2 + e[k + 1] ** 2) * (t[k + 1] - t[k]) for k in range(t.size - 1))
        assert d["ise"] == pytest.approx(ise, rel=1e-10)
        assert d["time_in_saturation"] == pytest.approx(summary_saturation(cols, sc))
        assert d["max_tau_y"] <= sc.torque_limit and d["max_tau_z"] <= sc.torque_limit
        assert 0.0 <= d["ss_error_mean"] <= d["ss_error_max"]
        assert d["ise_quad_err"] < 1e-3 * d["ise"]
        # A rotation by angle |e| turns any vector by at most |e|: pointing error <= e.
        assert np.all(M.pointing_error(cols) <= M.attitude_error(cols) + 1e-9)


def test_compute_metrics_requires_limit_for_columns(short_runs) -> None:
    with pytest.raises(ValueError):
        M.compute_metrics(short_runs["proposed"])


def test_compute_metrics_from_csv_and_json(tmp_path: Path, short_runs) -> None:
    from runner.cosim.results import write_csv
    cols = short_runs["comparison1"]
    names = list(cols)
    path = tmp_path / "scenario1" / "comparison1.csv"
    write_csv(path, names, np.column_stack([cols[n] for n in names]))
    path.with_suffix(".json").write_text(json.dumps({"scenario": {"torque_limit": 15.0}}))
    np.testing.assert_equal(M.compute_metrics(path).as_dict(), M.compute_metrics(cols, 15.0).as_dict())


def test_metrics_files_round_trip(tmp_path: Path) -> None:
    per = {"scenario1": {"proposed": {"ise": 1.5, "ce": math.nan}, "comparison1": {"ise": 0.5, "ce": 2.0}}}
    norm = {"scenario1": M.normalize(per["scenario1"], ["ise"])}
    csv_path, json_path = M.write_metrics_files(tmp_path, per, norm)
    lines = csv_path.read_text().splitlines()
    assert lines[0] == "scenario,controller,ise,ce,norm_ise"
    assert lines[1] == "scenario1,proposed,1.5,nan,0.75"
    doc = json.loads(json_path.read_text())
    assert doc["metrics"]["scenario1"]["proposed"]["ce"] is None
    assert doc["normalized"]["scenario1"]["comparison1"]["ise"] == 0.25
    assert doc["units"]["ise"] == "rad^2.s"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["metrics.csv", "metrics.json"]


def test_torque_limit_sources() -> None:
    assert M.torque_limit_from(paper_scenario(1)) == 15.0
    assert M.torque_limit_from({"scenario": {"torque_limit": 12.0}}) == 12.0
    assert M.torque_limit_from({"torque_limit": 9.0}) == 9.0
    with pytest.raises(ValueError):
        M.torque_limit_from({})


@pytest.mark.parametrize("number", [1, 2])
def test_plant_attitude_error_is_the_controllers_log_map_under_gauss_seidel(number: int) -> None:
    """Without a predictor the controller acts on the measurement, so its err = vee(log(R_d^T R))
    (so3.log of rotation matrices) and the metrics' error (quaternion algebra on the plant's
    outputs) are two formulations of the same quantity."""
    cols = {k: np.asarray(v) for k, v in simulate(paper_scenario(number), "proposed").items()}
    err = np.stack([cols[f"controller.err_{a}"] for a in "xyz"], axis=-1)
    np.testing.assert_allclose(M.attitude_error_vector(cols), err, atol=1e-12)
    np.testing.assert_allclose(M.attitude_error(cols), np.linalg.norm(err, axis=-1), atol=1e-12)
