"""Fault scenarios ([[fault]] in the scenario TOML), injected by the runner's master between the
FMUs: checked bit for bit against a plainly written in-process reference loop, and the paper
scenario with a 20 s sensor dropout and with the pitch actuator stuck for 20 s: the run finishes,
the controller's states stay bounded and the attitude error comes back within 2 eps + 0.15."""
from __future__ import annotations

import functools
import math
import random
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from auvtf import so3
from auvtf.closed_loop import column_names
from auvtf.plant import PlantParams, Remus100Attitude, initial_state
from auvtf.registry import CONTROLLERS, controller_spec
from auvtf.scenario import paper_scenario
from runner.cosim import faults as F
from runner.common.errors import UsageError
from runner.cosim.master import simulate
from runner.cosim.scenarios import load, loads

HEAD = """
name = "faulty"
stop_time = 60.0
step = 0.1
torque_limit = 15.0
theta0_deg = 5.0
[[setpoint]]
until = 30.0
theta_d_deg = 60.0
psi_d_deg = 10.0
[[setpoint]]
until = 60.0
theta_d_deg = -30.0
psi_d_deg = 0.0
[disturbance]
omega_over_pi = 0.02
sin_amp = [-0.1, 0.2, -0.2]
cos_amp = [0.2, -0.3, 0.1]
"""

EVERY_KIND = HEAD + """
[[fault]]
kind = "sensor_bias"
start = 5.0
duration = 10.0
attitude_bias_deg = [0.5, 2.0, -1.0]
omega_bias_deg_s = [0.0, 0.3, -0.2]
[[fault]]
kind = "sensor_noise"
start = 10.0
duration = 20.0
attitude_std_deg = 0.3
omega_std_deg_s = 0.2
seed = 3
[[fault]]
kind = "sensor_dropout"
start = 20.0
duration = 4.0
signals = "attitude"
[[fault]]
kind = "sensor_dropout"
start = 26.05
duration = 2.0
signals = "rates"
[[fault]]
kind = "actuator_stuck"
axis = "pitch"
start = 12.0
duration = 6.0
value = 2.0
[[fault]]
kind = "actuator_stuck"
axis = "yaw"
start = 30.0
duration = 5.0
[[fault]]
kind = "actuator_rate_limit"
axis = "both"
start = 40.0
duration = 10.0
rate = 0.5
[[fault]]
kind = "torque_limit"
start = 45.0
duration = 10.0
limit = 2.0
[[fault]]
kind = "disturbance_step"
start = 33.0
torque = [0.1, 1.0, -0.5]
"""


def reference_loop(sc, controller, faults):
    """The fault semantics of runner/cosim/faults.py, written out plainly around the core models."""
    spec = controller_spec(controller)
    ctrl = spec.model(spec.params())
    plant = Remus100Attitude(PlantParams(), initial_state(*sc.initial_euler, sc.initial_omega))
    n, h = sc.steps, sc.step

    def window(f):
        k0 = math.ceil(f.start / h - 1e-9)
        k1 = n + 1 if math.isinf(f.duration) else min(n + 1, math.ceil((f.start + f.duration) / h - 1e-9))
        return k0, k1
    windows = [window(f) for f in faults]
    rngs = [random.Random(f.seed) for f in faults]
    sensor_hold, actuator_hold = {}, {}
    delivered = None
    applied_prev = (0.0, 0.0)
    rows = []
    for k in range(n + 1):
        t = sc.time(k)
        y = plant.outputs()
        rot, omega = y.rotation, y.omega
        active = [i for i, (k0, k1) in enumerate(windows) if k0 <= k < k1]
        for i in active:
            f = faults[i]
            if f.kind == "sensor_bias":
                if any(f.attitude_bias):
                    rot = so3.matmul(rot, so3.exp(f.attitude_bias))
                omega = tuple(w + b for w, b in zip(omega, f.omega_bias))
            elif f.kind == "sensor_noise":
                g = rngs[i].gauss
                if f.attitude_std > 0:
                    rot = so3.matmul(rot, so3.exp(tuple(f.attitude_std * g(0.0, 1.0) for _ in range(3))))
                if f.omega_std > 0:
                    omega = tuple(w + f.omega_std * g(0.0, 1.0) for w in omega)
            elif f.kind == "sensor_dropout":
                if i not in sensor_hold:
                    sensor_hold[i] = delivered if delivered is not None else (rot, omega)
                if f.signals in ("all", "attitude"):
                    rot = sensor_hold[i][0]
                if f.signals in ("all", "rates"):
                    omega = sensor_hold[i][1]
        delivered = (rot, omega)
        theta_d, psi_d = sc.setpoint(t)
        cmd = ctrl.step(t, rot, omega, theta_d, psi_d, applied_prev)
        limits = [faults[i].limit for i in active if faults[i].kind == "torque_limit"]
        if limits and min(limits) < sc.torque_limit:
            lim = min(limits)
            ay, az = (min(max(c, -lim), lim) for c in cmd)
        else:
            ay, az = sc.saturate(cmd)
        for i in active:
            f = faults[i]
            pitch, yaw = f.axis in ("pitch", "both"), f.axis in ("yaw", "both")
            if f.kind == "actuator_stuck":
                if i not in actuator_hold:
                    actuator_hold[i] = (f.value, f.value) if f.value is not None else applied_prev
                ay = actuator_hold[i][0] if pitch else ay
                az = actuator_hold[i][1] if yaw else az
            elif f.kind == "actuator_rate_limit":
                d = f.rate * h
                if pitch:
                    ay = applied_prev[0] + min(max(ay - applied_prev[0], -d), d)
                if yaw:
                    az = applied_prev[1] + min(max(az - applied_prev[1], -d), d)
        dist = sc.disturbance(t)
        for i in active:
            if faults[i].kind == "disturbance_step":
                dist = tuple(a + b for a, b in zip(dist, faults[i].torque))
        mask = float(sum(1 << i for i in active))
        rows.append((t,) + y.values() + ctrl.output_values()
                    + (theta_d, psi_d, ay, az, dist[0], dist[1], dist[2], mask))
        if k < n:
            plant.step(h, (ay, az), dist)
        applied_prev = (ay, az)
    return np.array(rows)


@pytest.mark.parametrize("controller", list(CONTROLLERS))
def test_master_injects_faults_exactly_like_the_reference_loop(controller):
    spec = loads(EVERY_KIND, "every_kind.toml")
    assert len(spec.faults) == 9
    result = simulate(spec.scenario, controller, faults=spec.faults)
    assert result.names == tuple(column_names(controller)) + ("runner.fault_active",)
    ref = reference_loop(spec.scenario, controller, spec.faults)
    assert result.data.shape == ref.shape
    assert np.array_equal(result.data, ref), np.max(np.abs(result.data - ref))
    # The faults did something: the applied torques differ from a run without them.
    clean = simulate(spec.scenario, controller)
    assert not np.array_equal(clean.column("runner.tau_y_applied"), result.column("runner.tau_y_applied"))
    assert np.array_equal(clean.data[:50], result.data[:50, :-1])   # identical before the first fault


def test_fault_windows_on_the_grid_and_in_both_algorithms():
    spec = loads(EVERY_KIND, "every_kind.toml")
    result = simulate(spec.scenario, "comparison2", algorithm="jacobi", faults=spec.faults)
    mask = result.column("runner.fault_active")
    k = {round(t * 10): int(m) for t, m in zip(result.column("time"), mask)}
    assert k[49] & 1 == 0 and k[50] & 1 and k[149] & 1 and k[150] & 1 == 0      # [5, 15)
    assert k[260] & 8 == 0 and k[261] & 8 and k[280] & 8 and k[281] & 8 == 0   # 26.05 -> point 26.1
    assert k[600] & 256                                                          # to the end
    assert np.all(np.isfinite(result.data))


def test_a_run_without_faults_is_unchanged():
    """No [[fault]] entry: the same columns and numbers as before fault injection existed."""
    spec = loads(HEAD, "head.toml")
    assert spec.faults == ()
    result = simulate(spec.scenario, "proposed")
    assert result.names == tuple(column_names("proposed")) and result.faults == ()
    from auvtf.closed_loop import simulate as in_process
    ref = in_process(spec.scenario, "proposed")
    assert all(np.array_equal(result.column(n), np.asarray(ref[n])) for n in ref)


@pytest.mark.parametrize("body, text", [
    ('kind = "sensor_dropout"\nstart = 1.0\nvalue = 3.0', "unknown key 'value' for kind 'sensor_dropout'"),
    ('kind = "meteor"\nstart = 1.0', "key 'kind': expected one of sensor_dropout"),
    ('kind = "torque_limit"\nstart = 1.0', "missing required key 'limit'"),
    ('kind = "torque_limit"\nstart = 1.0\nlimit = 0', "key 'limit': must be > 0"),
    ('kind = "sensor_dropout"\nstart = 100.0', "is not before stop_time = 60.0"),
    ('kind = "sensor_dropout"\nstart = 1.0\nduration = -2.0', "key 'duration': must be > 0"),
    ('kind = "sensor_dropout"\nstart = 1.0\nsignals = "gps"', "key 'signals': expected one of all, attitude, rates"),
    ('kind = "sensor_noise"\nstart = 1.0\nseed = -1', "key 'seed': expected an integer >= 0"),
    ('kind = "disturbance_step"\nstart = 1.0\ntorque = [1, 2]', "key 'torque': expected an array of 3"),
    ('kind = "actuator_stuck"\nstart = 1.0\naxis = "roll"', "key 'axis': expected one of pitch, yaw, both"),
])
def test_bad_fault_entries_are_one_line_usage_errors(body, text):
    with pytest.raises(UsageError) as exc:
        loads(HEAD + "[[fault]]\n" + body + "\n", "bad.toml")
    assert str(exc.value).startswith("bad.toml: [[fault]] #1: ") and text in str(exc.value), str(exc.value)


def test_bundled_example_loads():
    spec = load("faults_example")
    assert [f.kind for f in spec.faults] == ["sensor_dropout", "sensor_noise", "actuator_stuck", "torque_limit",
                                             "actuator_rate_limit", "disturbance_step", "sensor_bias",
                                             "actuator_stuck"]


# --------------------------------------------------------------------------- recovery after a 20 s fault

def _state_columns(names):
    """The controllers' internal states among the outputs: not the commands and errors, and not
    alpha, the transverse virtual state, an angle that keeps turning by design (only its sine and
    cosine matter; it reaches ~140 rad in an 800 s run without any fault)."""
    skip = ("controller.tau_", "controller.err_", "controller.alpha")
    return [n for n in names if n.startswith("controller.") and not n.startswith(skip)]


@functools.lru_cache(maxsize=None)
def _clean_run(controller):
    return simulate(paper_scenario(1), controller)


def _recovery(result, fault):
    return F.recovery(result.columns, result.scenario, [fault], result.parameters["controller"]["eps"])[0]


@pytest.mark.parametrize("controller", list(CONTROLLERS))
@pytest.mark.parametrize("fault", [
    F.Fault("sensor_dropout", 300.0, 20.0),
    F.Fault("actuator_stuck", 300.0, 20.0, axis="pitch"),
], ids=["dropout_20s", "pitch_stuck_20s"])
def test_loop_recovers_after_a_20_s_fault(controller, fault):
    """Scenario 1 (theta_d = 90 deg, settled from 300 s on); the fault over [300, 320) s: the
    controller sees its last sample (dropout), or the pitch actuator keeps the torque it applied
    just before (stuck)."""
    result = simulate(paper_scenario(1), controller, faults=[fault])
    assert result.steps == 8000 and np.all(np.isfinite(result.data))
    rec = _recovery(result, fault)
    assert rec["within_bound_before"] is True
    assert rec["recovered"] and rec["recovery_time_s"] <= 200.0, rec
    clean = _clean_run(controller)
    for name in _state_columns(result.names):        # bounded: at most 10x their fault-free size
        faulty, normal = np.abs(result.column(name)).max(), np.abs(clean.column(name)).max()
        assert faulty <= max(10.0 * normal, 50.0), (name, faulty, normal)
    report = F.report(result)
    assert report["faults"][0]["recovery"] == rec and report["bound_rad"] == pytest.approx(0.35)


@pytest.mark.parametrize("controller", list(CONTROLLERS))
def test_pitch_actuator_stuck_at_full_deflection_for_20_s(controller):
    """The harsh variant: +15 N.m (the limit) for 20 s flips the vehicle (error ~pi). Every run
    finishes with finite, bounded states; the proposed controller and comparison 2 (saturation
    compensation) recover. Comparison 1 has no saturation compensation (as in the paper): whether
    its saturated loop comes back is measured and reported, not required."""
    fault = F.Fault("actuator_stuck", 300.0, 20.0, axis="pitch", value=15.0)
    result = simulate(paper_scenario(1), controller, faults=[fault])
    assert result.steps == 8000 and np.all(np.isfinite(result.data))
    for name in _state_columns(result.names):
        assert np.abs(result.column(name)).max() < 1e4, name
    rec = _recovery(result, fault)
    assert rec["max_error_rad"] > 3.0
    if controller != "comparison1":
        assert rec["recovered"], rec


def test_recovery_measure_can_fail():
    """A fault that lasts to the end and keeps the loop out of the bound: not recovered."""
    sc = replace(paper_scenario(1), stop_time=400.0)
    fault = F.Fault("actuator_stuck", 300.0, axis="pitch", value=15.0)
    result = simulate(sc, "proposed", faults=[fault])
    rec = F.recovery(result.columns, sc, [fault], result.parameters["controller"]["eps"])[0]
    assert rec["recovered"] is False and rec["max_error_rad"] > 1.0
    assert "NOT recovered" in F.summary_lines(result)[0]


@pytest.mark.parametrize("args", [["run", "faults_example", "--engine", "libcosim"],
                                  ["export-osp", "faults_example", "--out", "osp"]])
def test_faults_are_refused_where_they_cannot_be_injected(tmp_path, args):
    """libcosim runs an exported system: the runner's faults cannot be part of it (exit 2)."""
    import os
    import subprocess
    import sys
    root = Path(__file__).resolve().parents[1]
    proc = subprocess.run([sys.executable, "-m", "runner", *args, "--no-build"], cwd=tmp_path, capture_output=True,
                          text=True, timeout=300,
                          env=dict(os.environ, PYTHONPATH=os.pathsep.join([str(root / "fmu_src"), str(root)])))
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.startswith("error: faults_example.toml: [[fault]] entries are injected by the fmpy master")
