"""runner/study/metrics.py against closed forms, on signals whose integrals and sums are known.

The synthetic result columns are built with scipy's ``Rotation`` (R = R_d exp(e), R_d =
Rz(psi_d) Ry(theta_d)), so the metrics' own quaternion algebra is not used to make its inputs.
The expected values are written from the definitions (docs/model.md, "The metrics", and the
module's documented quadrature), not from the module's helpers:

- ISE = int e^2 dt and ITSE = int t e^2 dt by the composite trapezoid rule on the samples. For
  e = a sin(w t) on a uniform grid the rule has a closed form: the trapezoid sum of cos(k t) over
  [0, T] is (h/2) cot(k h / 2) sin(k T) (its integral is sin(k T) / k), so both the discrete value
  (to rounding) and the distance to the exact integral (within the rule's error bound) are known.
- CE = int |tau_applied|^2 dt with the applied torque held over [t_k, t_k+1): for tau = A sin(w t_k)
  the sum of sin^2 over the grid is a geometric sum, sum_{k<n} cos(k th) = sin(n th / 2)
  cos((n - 1) th / 2) / sin(th / 2).
- time in saturation of a clipped sine: the fraction of a period with |sin| >= 1/overdrive is
  1 - (2/pi) asin(1/overdrive), within one sample per crossing.
- steady state: the time average of e0 + A sin over whole periods is e0, its maximum e0 + A.
- settling: e = e_inf + c exp(-(t - t_c)/tau) enters the band b at t_c + tau ln(c / (b - e_inf)).
"""

from __future__ import annotations

import math
from typing import Dict, Optional

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from runner.study import metrics as M


def run_columns(t: np.ndarray, e: np.ndarray, axis: np.ndarray = np.array([0.6, 0.0, -0.8]),
                tau_y: Optional[np.ndarray] = None, tau_z: Optional[np.ndarray] = None,
                cmd_y: Optional[np.ndarray] = None, cmd_z: Optional[np.ndarray] = None,
                theta_d: Optional[np.ndarray] = None, psi_d: float = 0.4) -> Dict[str, np.ndarray]:
    """Columns of a run whose attitude error is e(t) (rad, >= 0) about a fixed unit axis."""
    z = np.zeros_like(t)
    th = np.full_like(t, 0.7) if theta_d is None else theta_d
    tau_y = z if tau_y is None else tau_y
    tau_z = z if tau_z is None else tau_z
    plant = Rotation.from_euler("ZY", np.stack([np.full_like(t, psi_d), th], axis=-1)) \
        * Rotation.from_rotvec(np.outer(e, axis / np.linalg.norm(axis)))
    cols = {"time": t, "runner.theta_d": th, "runner.psi_d": np.full_like(t, psi_d),
            "runner.tau_y_applied": tau_y, "runner.tau_z_applied": tau_z,
            "controller.tau_y_cmd": tau_y if cmd_y is None else cmd_y,
            "controller.tau_z_cmd": tau_z if cmd_z is None else cmd_z}
    r = plant.as_matrix()
    for i in range(3):
        for j in range(3):
            cols[f"plant.R{i + 1}{j + 1}"] = r[:, i, j]
    x, y, zq, w = plant.as_quat().T
    for i, v in enumerate((w, x, y, zq)):
        cols[f"plant.q{i}"] = v
    return cols


def uniform(T: float, h: float) -> np.ndarray:
    return np.arange(int(round(T / h)) + 1) * h


def trapezoid_of_cos(k: float, T: float, h: float) -> float:
    """Composite trapezoid sum of cos(k t) on [0, T], step h (closed form)."""
    return 0.5 * h * math.sin(k * T) / math.tan(0.5 * k * h)


def sum_of_cos(theta: float, n: int) -> float:
    """sum_{j=0}^{n-1} cos(j theta)."""
    return math.sin(0.5 * n * theta) * math.cos(0.5 * (n - 1) * theta) / math.sin(0.5 * theta)


@pytest.mark.parametrize("a,w,T,h", [(0.4, 0.3, 800.0, 0.1), (1.1, 2.0, 37.3, 0.05)])
def test_ise_of_a_sine_is_the_trapezoid_closed_form(a: float, w: float, T: float, h: float) -> None:
    """e = |a sin(w t)| (the error is a norm; e^2 = a^2 sin^2 w t = a^2 (1 - cos 2 w t) / 2)."""
    t = uniform(T, h)
    T = float(t[-1])
    cols = run_columns(t, np.abs(a * np.sin(w * t)))
    discrete = 0.5 * a * a * (T - trapezoid_of_cos(2.0 * w, T, h))
    exact = 0.5 * a * a * (T - math.sin(2.0 * w * T) / (2.0 * w))
    assert M.ise(cols) == pytest.approx(discrete, rel=1e-11)
    # The rule's error bound T h^2 max|f''| / 12, f'' = 2 a^2 w^2 cos(2 w t).
    assert abs(M.ise(cols) - exact) <= T * h * h * 2.0 * a * a * w * w / 12.0


@pytest.mark.parametrize("a,w,T,h", [(0.4, 0.3, 800.0, 0.1), (1.1, 2.0, 37.3, 0.05)])
def test_itse_of_a_sine_against_its_integral(a: float, w: float, T: float, h: float) -> None:
    """int_0^T t a^2 sin^2(w t) dt = a^2 [T^2/4 - T sin(2wT)/(4w) - cos(2wT)/(8w^2) + 1/(8w^2)];
    the trapezoid rule is within T h^2 max|f''| / 12 of it, f'' = a^2 (2 w sin 2wt + 2 w^2 t cos 2wt)."""
    t = uniform(T, h)
    T = float(t[-1])
    cols = run_columns(t, np.abs(a * np.sin(w * t)))
    k = 2.0 * w
    exact = a * a * (T * T / 4.0 - T * math.sin(k * T) / (2.0 * k) - math.cos(k * T) / (2.0 * k * k)
                     + 1.0 / (2.0 * k * k))
    bound = T * h * h * a * a * (2.0 * w + 2.0 * w * w * T) / 12.0
    assert abs(M.itse(cols) - exact) <= bound
    assert abs(M.itse(cols) - exact) < 1e-3 * exact


def test_ise_and_itse_of_a_ramp_are_the_integrals_plus_the_trapezoid_error() -> None:
    """e = a t: int e^2 = a^2 T^3 / 3, int t e^2 = a^2 T^4 / 4; the trapezoid rule over-estimates
    them by exactly a^2 T h^2 / 6 and a^2 T^2 h^2 / 4 (f'' constant resp. linear)."""
    a, T, h = 1.5e-3, 600.0, 0.2
    t = uniform(T, h)
    cols = run_columns(t, a * t)
    assert M.ise(cols) == pytest.approx(a * a * T ** 3 / 3.0 + a * a * T * h * h / 6.0, rel=1e-11)
    assert M.itse(cols) == pytest.approx(a * a * T ** 4 / 4.0 + a * a * T * T * h * h / 4.0, rel=1e-11)


@pytest.mark.parametrize("T,h", [(800.0, 0.1), (123.4, 0.2)])
def test_control_energy_of_held_sines_is_the_geometric_sum(T: float, h: float) -> None:
    """tau_y = A sin(w t_k), tau_z = B cos(w t_k) held over [t_k, t_k+1): CE = h sum_{k<n}
    (A^2 sin^2 + B^2 cos^2) = h [n (A^2 + B^2) / 2 + (B^2 - A^2) / 2 sum cos(2 w t_k)]."""
    A, B, w = 9.0, 4.0, 0.05 * math.pi
    t = uniform(T, h)
    n = t.size - 1
    ty, tz = A * np.sin(w * t), B * np.cos(w * t)
    ty[-1] = tz[-1] = 1e6                                   # the last row is beyond the run: unused
    cols = run_columns(t, np.full_like(t, 0.1), tau_y=ty, tau_z=tz)
    expected = h * (0.5 * n * (A * A + B * B) + 0.5 * (B * B - A * A) * sum_of_cos(2.0 * w * h, n))
    assert M.control_energy(cols) == pytest.approx(expected, rel=1e-12)
    # ... and it is the integral of the held torque: the same as the integral of the step function.
    exact_if_continuous = 0.5 * (A * A + B * B) * (n * h) + 0.25 * (B * B - A * A) * math.sin(2 * w * n * h) / w
    assert abs(M.control_energy(cols) - exact_if_continuous) < 0.5 * h * (A * A + B * B)


def test_control_energy_of_a_bang_bang_torque() -> None:
    """+-15 N m on pitch for 40 s then 0, yaw 5 N m throughout, 100 s: CE = 225 * 40 + 25 * 100."""
    t = uniform(100.0, 0.1)
    ty = np.where(t < 40.0 - 1e-9, 15.0, 0.0) * np.where(np.floor(t / 7.0) % 2 == 0, 1.0, -1.0)
    tz = np.full_like(t, 5.0)
    cols = run_columns(t, np.full_like(t, 0.1), tau_y=ty, tau_z=tz)
    assert M.control_energy(cols) == pytest.approx(225.0 * 40.0 + 25.0 * 100.0, rel=1e-12)


@pytest.mark.parametrize("overdrive", [1.5, 3.0])
def test_time_in_saturation_of_a_clipped_sine(overdrive: float) -> None:
    """cmd = overdrive * 15 sin(2 pi t / P), applied = clip(cmd, +-15): saturated while |sin| >=
    1/overdrive, a fraction 1 - (2/pi) asin(1/overdrive) of the time (over whole periods),
    within one sample per crossing (4 per period)."""
    lim, P, T, h = 15.0, 20.0, 400.0, 0.1
    t = uniform(T, h)
    cmd = overdrive * lim * np.sin(2.0 * math.pi * t / P + 0.1)
    cols = run_columns(t, np.full_like(t, 0.1), tau_y=np.clip(cmd, -lim, lim), cmd_y=cmd,
                       tau_z=np.full_like(t, 2.0))
    expected = T * (1.0 - 2.0 / math.pi * math.asin(1.0 / overdrive))
    crossings = 4 * T / P
    assert abs(M.time_in_saturation(cols, lim) - expected) <= crossings * h
    episodes = M.saturation_episodes(cols, lim)
    assert len(episodes) == pytest.approx(2 * T / P, abs=1)
    # Each episode is one half-period's stretch above the threshold.
    width = P / math.pi * math.acos(1.0 / overdrive)
    assert all(abs((b - a) - width) <= 2 * h for a, b in episodes[1:-1])


def test_steady_state_of_a_sine_over_whole_periods() -> None:
    """e = e0 + A sin(2 pi t / P): the last 20 % of 1000 s is 200 s = 20 periods of 10 s, so the
    time average is e0 and the maximum e0 + A (a sample sits on each peak)."""
    e0, A, P = 0.05, 0.02, 10.0
    t = uniform(1000.0, 0.1)
    e = e0 + A * np.sin(2.0 * math.pi * t / P)
    mean, peak, start = M.steady_state_error(t, e)
    assert start == pytest.approx(800.0, abs=1e-9)
    assert mean == pytest.approx(e0, rel=1e-12)
    assert peak == pytest.approx(e0 + A, rel=1e-12)
    m = M.compute_metrics(run_columns(t, e), 15.0)
    assert m.ss_error_mean == pytest.approx(e0, rel=1e-9) and m.ss_error_max == pytest.approx(e0 + A, rel=1e-9)
    assert m.final_error == pytest.approx(e0 + A * math.sin(2.0 * math.pi * 100.0), abs=1e-12)


def test_settling_time_of_an_exponential_after_a_setpoint_change() -> None:
    """The setpoint changes at t_c = 50 s; then e = e_inf + c exp(-(t - t_c)/tau). The band is
    1.05 x the steady-state maximum, e at the window's start t = 240 s, so the settling time
    is the first sample after t_c + tau ln(c / (band - e_inf)), counted from t_c."""
    e_inf, c, tau, t_c, h = 0.01, 0.5, 12.0, 50.0, 0.1
    t = uniform(300.0, h)
    after = t >= t_c - 1e-9
    e = np.where(after, e_inf + c * np.exp(-(t - t_c) / tau), 0.3)
    theta_d = np.where(after, 0.9, 0.2)
    m = M.compute_metrics(run_columns(t, e, theta_d=theta_d), 15.0)
    ss_max = e_inf + c * math.exp(-(240.0 - t_c) / tau)
    assert m.ss_error_max == pytest.approx(ss_max, rel=1e-9)
    band = 1.05 * ss_max
    assert m.settling_band == pytest.approx(band, rel=1e-9)
    crossing = tau * math.log(c / (band - e_inf))
    assert crossing <= m.settling_time < crossing + h + 1e-9
    # The pointing error is not larger than the attitude error (any axis; here about (0.6, 0, -0.8)).
    cols = run_columns(t, e, theta_d=theta_d)
    assert np.all(M.pointing_error(cols) <= e + 1e-12)


def test_pointing_error_of_a_pure_pitch_error_is_the_error() -> None:
    """A rotation about body y moves the body x-axis by the whole angle: pointing error = e."""
    t = uniform(10.0, 0.1)
    e = 0.3 + 0.2 * np.sin(t)
    cols = run_columns(t, e, axis=np.array([0.0, 1.0, 0.0]))
    np.testing.assert_allclose(M.pointing_error(cols), e, atol=1e-12)
    np.testing.assert_allclose(M.attitude_error(cols), e, atol=1e-12)
    # A rotation about body x leaves the x-axis where it is.
    cols = run_columns(t, e, axis=np.array([1.0, 0.0, 0.0]))
    np.testing.assert_allclose(M.pointing_error(cols), 0.0, atol=1e-12)
