"""The actuator floor (runner/study/floor.py) against independent truths.

- Frictionless double integrator (M_qq = M_uq = zgW = 0, no disturbance): the discrete problem is
  a convex QP in the torques (theta_k linear in u, matrix built here from the exact ZOH solution);
  the floor's torques are certified as its global minimum by their Frank-Wolfe duality gap
  computed here, and scipy's bounded-variable least squares finds nothing lower (on a longer
  horizon too); the single-switch bang-bang manoeuvre has the closed
  form ISE 23/30 a^2 tau^5 (tau = half the rest-to-rest time, a = L / Jy) and is feasible on the
  grid when tau is a multiple of h; the continuous problem scales as ISE ~ Theta^(5/2) a^(-1/2).
- Feasibility side: every admissible torque sequence (random ones, bang-bang profiles with
  perturbed switch times, random perturbations of the floor's own optimum), integrated with
  scipy's solve_ivp (DOP853) on the plant's full 10-state right-hand side (quaternion attitude,
  error angle from auvtf.so3), has ISE and ITSE >= the floor (to 1e-6: the floor lives on the
  plant's RK4 discretization, 4e-7 rad from DOP853); the floor's own sequence attains it, on
  solve_ivp and on the project's plant stepper (to 1e-8).
- Sanity of the paper scenarios (measured: Scenario 1 ISE 5.325, ITSE 8.071; Scenario 2 ISE
  24.61, ITSE 10808 without preview, 8.50 / 2700 with preview) as intervals only; monotonicity
  in the torque limit and the setpoint size; the project's controllers do not beat the floor.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Callable, Tuple

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import lsq_linear

from auvtf import so3
from auvtf.closed_loop import simulate
from auvtf.plant import PlantParams, initial_state, rate_function, stepper
from auvtf.registry import CONTROLLERS
from auvtf.scenario import Scenario, SetpointSegment, SinusoidalDisturbance, paper_scenario
from runner.study import metrics
from runner.study.floor import Floor, actuator_floor, floor_ratio, pitch_trajectory

NO_DIST = SinusoidalDisturbance(sin_amp=(0.0, 0.0, 0.0), cos_amp=(0.0, 0.0, 0.0))
FRICTIONLESS = PlantParams(M_qq=0.0, M_uq=0.0, zgW=0.0)
PLANT = PlantParams()
H = 0.1

S1_SHORT = replace(paper_scenario(1), name="s1short", stop_time=30.0)
S2_SHORT = Scenario("s2short", 60.0, (SetpointSegment(30.0, math.radians(75.0), 0.0),
                                      SetpointSegment(60.0, math.radians(-75.0), 0.0)))


def step_scenario(theta_d: float, stop: float = 30.0, limit: float = 15.0,
                  disturbance: SinusoidalDisturbance = SinusoidalDisturbance()) -> Scenario:
    return Scenario("step", stop, (SetpointSegment(stop, theta_d, 0.0),), torque_limit=limit,
                    disturbance=disturbance)


# --------------------------------------------------------------------------- independent tools

Policy = Callable[[int, float, float], float]


def ivp_run(scenario: Scenario, plant: PlantParams, policy: Policy) -> Tuple[float, float, np.ndarray]:
    """Rectangle ISE, ITSE and the applied torques of ``policy`` on the full plant ODE.

    solve_ivp (DOP853, rtol 1e-10) per interval with the torques held; the yaw control cancels the
    yaw disturbance (pitch-only problem), the roll disturbance acts on the locked roll. The policy
    sees (k, theta, q); its torque is clipped to the limit (so the sequence is admissible).
    """
    f = rate_function(plant)
    st = initial_state(*scenario.initial_euler, omega=scenario.initial_omega)
    y = np.array(tuple(st.quat) + tuple(st.omega) + tuple(st.position), dtype=float)
    lim, n = scenario.torque_limit, scenario.steps
    ise = itse = 0.0
    torques = np.empty(n)
    for k in range(n):
        t = k * scenario.step
        rot = so3.matrix_from_quat(tuple(y[:4]))
        e = so3.angle_of(so3.matmul_tn(so3.desired_attitude(*scenario.setpoint(t)), rot))
        ise += e * e * scenario.step
        itse += t * e * e * scenario.step
        theta = 2.0 * math.atan2(y[2], y[0])
        u = min(max(policy(k, theta, y[5]), -lim), lim)
        torques[k] = u
        d = scenario.disturbance(t)
        tau = (d[0], u + d[1], 0.0)
        sol = solve_ivp(lambda _t, z: f(*z[:7], *tau), (t, t + scenario.step), y, method="DOP853",
                        rtol=1e-10, atol=1e-12)
        y = sol.y[:, -1]
        y[:4] /= np.linalg.norm(y[:4])
    return ise, itse, torques


def pd_hold(scenario: Scenario, plant: PlantParams, k: int, theta: float, q: float) -> float:
    """Holding torque plus a PD correction toward the current setpoint."""
    t = k * scenario.step
    td = scenario.setpoint(t)[0]
    return plant.zgW * math.sin(td) - scenario.disturbance(t)[1] + 20.0 * (td - theta) - 25.0 * q


def bang_bang_policy(scenario: Scenario, plant: PlantParams, start: float, ts: float, tf: float,
                     sign: float) -> Policy:
    """+sign*L on [start, start+ts), -sign*L on [start+ts, start+tf) (interval means), PD after."""
    lim, h = scenario.torque_limit, scenario.step

    def policy(k: int, theta: float, q: float) -> float:
        a, b = k * h - start, k * h - start + h
        if b <= 0.0 or a >= tf:
            return pd_hold(scenario, plant, k, theta, q)
        acc = max(0.0, min(b, ts) - max(a, 0.0)) / h
        brk = max(0.0, min(b, tf) - max(a, ts)) / h
        rest = 1.0 - acc - brk
        return sign * lim * (acc - brk) + rest * pd_hold(scenario, plant, k, theta, q)

    return policy


def open_loop(torque, tail: Callable[[int, float, float], float]) -> Policy:
    return lambda k, th, q: torque[k] if k < len(torque) else tail(k, th, q)


def rect_ise(columns) -> float:
    e = metrics.attitude_error(metrics.load_columns(columns))
    return float(np.sum(e[:-1] ** 2) * H)


@pytest.fixture(scope="module")
def s1() -> Floor:
    return actuator_floor(paper_scenario(1))


@pytest.fixture(scope="module")
def s2() -> Floor:
    return actuator_floor(paper_scenario(2))


@pytest.fixture(scope="module")
def s1_short() -> Floor:
    return actuator_floor(S1_SHORT)


# --------------------------------------------------------------------------- double integrator

A_FRICTIONLESS = 15.0 / PLANT.Jy
TAU = 1.0                                   # half the rest-to-rest time, on the grid
THETA_BB = A_FRICTIONLESS * TAU ** 2        # rest-to-rest in 2 TAU with one switch at TAU
DI = step_scenario(THETA_BB, stop=5.0, disturbance=NO_DIST)    # the floor's window: 2 TAU + 3 s


def qp_matrix(n: int) -> np.ndarray:
    """theta_k = sum_j G_kj u_j for the ZOH double integrator from rest (exact), k < n, j < n."""
    k = np.arange(n)[:, None]
    j = np.arange(n)[None, :]
    return np.where(j < k, H * H * (k - j - 0.5) / PLANT.Jy, 0.0)


def qp_certificate(theta_d: float, limit: float, weights: np.ndarray, torque) -> Tuple[float, float]:
    """Cost of ``torque`` in the convex QP sum_k w_k (theta_d - theta_k)^2, |u| <= limit, and its
    Frank-Wolfe duality gap max_{|v| <= L} g . (u - v) = g . u + L |g|_1 (g the gradient): for a
    convex problem the global minimum lies in [cost - gap, cost]."""
    g_mat = qp_matrix(len(weights))
    u = np.asarray(torque, dtype=float)
    r = g_mat @ u - theta_d
    grad = 2.0 * g_mat.T @ (weights * r)
    return float(np.sum(weights * r * r)), float(grad @ u + limit * np.sum(np.abs(grad)))


def qp_bvls(theta_d: float, limit: float, weights: np.ndarray) -> float:
    """The same QP solved by scipy's bounded-variable least squares (torques scaled to [-1, 1])."""
    g_mat = qp_matrix(len(weights))[:, :-1] * limit
    sw = np.sqrt(weights)
    res = lsq_linear(sw[:, None] * g_mat, sw * theta_d, bounds=(-1.0, 1.0), method="bvls", tol=1e-14)
    return float(np.sum(weights * (theta_d - g_mat @ res.x) ** 2))


def test_double_integrator_floor_is_the_global_qp_minimum():
    f = actuator_floor(DI, FRICTIONLESS)
    n = DI.steps
    assert f.manoeuvres[0].stop == pytest.approx(DI.stop_time)   # one window: the whole horizon
    for value, torque, weights in ((f.ise, f.torque, np.full(n, H)), (f.itse, f.torque_itse, H * H * np.arange(n))):
        cost, gap = qp_certificate(THETA_BB, 15.0, weights, torque)
        assert value == pytest.approx(cost, rel=1e-10)
        assert 0.0 <= gap <= 1e-6 * cost            # certified: global minimum within 1e-6 below
        # an independent solver finds nothing lower (BVLS stops ~1e-6 short on this conditioning)
        other = qp_bvls(THETA_BB, 15.0, weights)
        assert cost - gap <= other <= cost * (1 + 1e-5)
    # A longer horizon: the floor (same window) stays below the QP over all 150 samples.
    longer = actuator_floor(replace(DI, stop_time=15.0), FRICTIONLESS)
    assert longer.ise == pytest.approx(f.ise, rel=1e-9)
    assert longer.ise <= qp_bvls(THETA_BB, 15.0, np.full(150, H)) <= longer.ise * (1 + 1e-5)


def test_double_integrator_floor_against_closed_form_bang_bang():
    f = actuator_floor(DI, FRICTIONLESS)
    a, t = A_FRICTIONLESS, H * np.arange(DI.steps)
    e = np.where(t < TAU, THETA_BB - a * t ** 2 / 2, np.where(t < 2 * TAU, a * (2 * TAU - t) ** 2 / 2, 0.0))
    bang_rect = float(np.sum(e ** 2) * H)
    continuous = 23.0 / 30.0 * a ** 2 * TAU ** 5
    # The bang-bang profile is admissible on the grid: the floor is at or below it, and only a
    # little (the Fuller-type chattering optimum gains ~0.3 %).
    assert f.ise <= bang_rect + 1e-12
    assert f.ise >= 0.99 * bang_rect
    assert f.bang_bang_ise == pytest.approx(bang_rect, rel=1e-6)
    # Continuous level: trapezoid floor vs the closed-form integral.
    assert continuous * 0.99 <= f.ise_trapezoid <= continuous * (1 + 1e-6)
    assert f.manoeuvres[0].bang_bang_switch == pytest.approx(TAU, abs=2e-3)
    assert f.manoeuvres[0].bang_bang_arrival == pytest.approx(2 * TAU, abs=2e-3)


def test_double_integrator_scaling_laws():
    """Continuous-time law of the frictionless problem: ISE = C Theta^(5/2) a^(-1/2) (a = L / Jy).

    On the grid it holds up to O(h^2) for the trapezoid floor (tau = 1 s and 2 s here)."""
    base = actuator_floor(DI, FRICTIONLESS)                                   # Theta, L = 15
    small = actuator_floor(step_scenario(THETA_BB / 4, 12.0, 3.75, NO_DIST), FRICTIONLESS)
    weak = actuator_floor(step_scenario(THETA_BB, 20.0, 3.75, NO_DIST), FRICTIONLESS)
    assert weak.ise_trapezoid / small.ise_trapezoid == pytest.approx(4 ** 2.5, rel=2e-3)   # 4 x Theta
    assert weak.ise_trapezoid / base.ise_trapezoid == pytest.approx(2.0, rel=2e-3)         # L / 4


# --------------------------------------------------------------------------- feasible sequences

def test_floor_sequence_attains_the_bound_on_the_full_plant(s1_short):
    """The floor's own sequence, integrated by solve_ivp on the 10-state plant: ISE = ise_upper."""
    f = s1_short
    ise, itse, torques = ivp_run(S1_SHORT, PLANT, open_loop(f.torque, lambda k, th, q: 0.0))
    assert np.max(np.abs(torques - np.asarray(f.torque))) == 0.0
    # The floor is computed on the plant's RK4 (0.02 s sub-steps); DOP853 on the ODE differs
    # from it by ~4e-7 rad here (the plant's own integration error), ~2e-7 in ISE.
    assert ise == pytest.approx(f.ise_upper, rel=1e-6)
    assert ise >= f.ise * (1 - 1e-6)
    assert f.gap < 1e-6
    _, itse, _ = ivp_run(S1_SHORT, PLANT, open_loop(f.torque_itse, lambda k, th, q: 0.0))
    assert itse == pytest.approx(f.itse_upper, rel=1e-6)
    assert itse >= f.itse * (1 - 1e-6)


def test_floor_is_below_perturbed_bang_bang_and_random_sequences(s1_short):
    f = s1_short
    m = f.manoeuvres[0]
    ts, brake = m.bang_bang_switch, m.bang_bang_arrival - m.bang_bang_switch
    costs = []
    for dts in (-0.3, -0.05, 0.05, 0.3):
        costs.append(ivp_run(S1_SHORT, PLANT, bang_bang_policy(S1_SHORT, PLANT, 0.0, ts + dts, ts + dts + brake, 1.0)))
    rng = np.random.default_rng(1)
    lim = S1_SHORT.torque_limit
    for _ in range(2):
        u = rng.uniform(-lim, lim, 120)
        costs.append(ivp_run(S1_SHORT, PLANT, open_loop(u, lambda k, th, q: pd_hold(S1_SHORT, PLANT, k, th, q))))
    # Local check: random admissible perturbations of the optimum over the manoeuvre.
    base = np.asarray(f.torque)
    for scale in (0.2, 1.0):
        u = np.clip(base + np.where(np.arange(len(base)) < 100, rng.normal(0.0, scale, len(base)), 0.0), -lim, lim)
        costs.append(ivp_run(S1_SHORT, PLANT, open_loop(u, lambda k, th, q: 0.0)))
    for ise, itse, torques in costs:
        assert np.max(np.abs(torques)) <= lim
        assert ise >= f.ise * (1 - 1e-6)
        assert itse >= f.itse * (1 - 1e-6)
    # the local perturbations cost measurably more than the model mismatch
    assert min(c[0] for c in costs[-2:]) > f.ise * (1 + 1e-5)
    # the bang-bang heuristic is close to the floor (within 0.5 %): the floor is not loose
    assert min(c[0] for c in costs[:4]) <= 1.005 * f.ise


def test_two_manoeuvres_preview_and_no_preview():
    no_prev = actuator_floor(S2_SHORT)
    prev = actuator_floor(S2_SHORT, preview=True)
    assert [m.start_state for m in no_prev.manoeuvres] == ["initial", "rest"]
    assert no_prev.manoeuvres[1].start == pytest.approx(30.1)      # first sample showing -75 deg
    assert prev.preview and prev.ise < 0.5 * no_prev.ise
    # Non-anticipating bang-bang manoeuvres (second one from rest at +75 deg, starting at 30.1 s).
    m0, m1 = no_prev.manoeuvres
    first = bang_bang_policy(S2_SHORT, PLANT, 0.0, m0.bang_bang_switch, m0.bang_bang_arrival, 1.0)
    second = bang_bang_policy(S2_SHORT, PLANT, 30.1, m1.bang_bang_switch - 30.1, m1.bang_bang_arrival - 30.1, -1.0)
    ise, itse, _ = ivp_run(S2_SHORT, PLANT, lambda k, th, q: first(k, th, q) if k * H < 30.0 else second(k, th, q))
    assert no_prev.ise <= ise <= 1.005 * no_prev.ise
    assert no_prev.itse <= itse
    # Both floors are attained by their own sequences on the full plant.
    for f in (no_prev, prev):
        ise, itse, _ = ivp_run(S2_SHORT, PLANT, open_loop(f.torque, lambda k, th, q: 0.0))
        assert ise == pytest.approx(f.ise_upper, rel=1e-6)
        assert ise >= f.ise * (1 - 1e-6)
        assert f.gap < 1e-5


# --------------------------------------------------------------------------- paper scenarios

def test_paper_scenario_floors_are_plausible_and_within_the_limit(s1, s2):
    assert 4.5 < s1.ise < 6.0 and 5.0 < s1.itse < 12.0          # measured 5.325, 8.071
    assert 20.0 < s2.ise < 30.0 and 8000.0 < s2.itse < 14000.0  # measured 24.61, 10808
    for f, scenario in ((s1, paper_scenario(1)), (s2, paper_scenario(2))):
        assert len(f.torque) == scenario.steps
        assert np.max(np.abs(f.torque)) <= scenario.torque_limit
        assert f.ise <= f.ise_upper <= f.ise * (1 + 1e-5)
        assert f.itse <= f.itse_upper <= f.itse * (1 + 1e-5)
        assert f.ise <= f.bang_bang_ise <= 1.01 * f.ise
        e0 = scenario.setpoint(0.0)[0]
        assert f.ise_trapezoid == pytest.approx(f.ise - 0.5 * H * e0 ** 2)
        assert all(m.kkt < 1e-6 for m in f.manoeuvres)
        # the floor's sequence on the project's own plant integrator (quaternion RK4)
        step, y = stepper(PLANT), (1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        ise = 0.0
        for k, u in enumerate(f.torque):
            t = k * scenario.step
            rot = so3.matrix_from_quat(y[:4])
            e = so3.angle_of(so3.matmul_tn(so3.desired_attitude(*scenario.setpoint(t)), rot))
            ise += e * e * scenario.step
            d = scenario.disturbance(t)
            y = step(y, scenario.step, (u, -d[2]), d)
        assert ise == pytest.approx(f.ise_upper, rel=1e-8)      # the floor's model is this plant
    assert [m.start_state for m in s2.manoeuvres] == ["initial", "rest"]


def test_paper_scenario2_with_preview_is_lower(s2):
    p = actuator_floor(paper_scenario(2), preview=True)
    assert 6.0 < p.ise < 12.0 and 2000.0 < p.itse < 4000.0       # measured 8.50, 2700
    assert p.ise < s2.ise and p.itse < s2.itse
    assert [m.start_state for m in p.manoeuvres] == ["initial", "free"]
    assert p.manoeuvres[1].start < 500.0 - 5.0
    assert p.manoeuvres[1].theta_from == pytest.approx(math.radians(75.0), abs=1e-6)   # free start at rest
    assert p.gap < 1e-5
    assert np.max(np.abs(p.torque)) <= 15.0


def test_controllers_do_not_beat_the_floor(s1_short):
    for name in CONTROLLERS:
        cols = simulate(S1_SHORT, name)
        assert rect_ise(cols) >= s1_short.ise
        assert floor_ratio(rect_ise(cols), s1_short) >= 1.0
        trap = metrics.ise(metrics.load_columns(cols))
        assert trap >= s1_short.ise_trapezoid
        assert floor_ratio(trap, s1_short, rule="trapezoid") >= 1.0


# --------------------------------------------------------------------------- monotonicity

def test_floor_decreases_when_the_torque_limit_grows():
    floors = [actuator_floor(step_scenario(math.pi / 2, 30.0, lim)).ise for lim in (8.0, 15.0, 25.0)]
    assert floors[0] > floors[1] > floors[2] > 0.0
    assert floors[1] == pytest.approx(actuator_floor(S1_SHORT).ise, rel=1e-12)


def test_floor_grows_with_the_setpoint_between_the_power_laws():
    """Acceleration-limited manoeuvres scale as Theta^2.5, rate-limited ones (the REMUS's strong
    quadratic damping caps q) as Theta^3: doubling the setpoint multiplies the floor by 5.7 .. 8."""
    f30, f60, f90 = (actuator_floor(step_scenario(math.radians(d), 30.0)).ise for d in (30.0, 60.0, 90.0))
    assert 0.0 < f30 < f60 < f90
    assert 2 ** 2.5 < f60 / f30 < 2 ** 3


# --------------------------------------------------------------------------- API details

def test_floor_ratio_and_zero_floor(s1_short):
    assert floor_ratio(2.0 * s1_short.ise, s1_short) == pytest.approx(2.0)
    assert floor_ratio(s1_short.ise_trapezoid, s1_short, rule="trapezoid") == pytest.approx(1.0)
    with pytest.raises(ValueError):
        floor_ratio(1.0, s1_short, rule="simpson")
    at_setpoint = actuator_floor(step_scenario(0.0, 10.0))     # the holding torque keeps e = 0
    assert at_setpoint.ise < 1e-30 and at_setpoint.itse < 1e-30
    zero = replace(at_setpoint, ise=0.0, ise_trapezoid=0.0)
    assert floor_ratio(0.0, zero) == 1.0 and floor_ratio(0.1, zero) == math.inf


def test_deterministic_and_pitch_only():
    a = actuator_floor.__wrapped__(S1_SHORT)
    b = actuator_floor.__wrapped__(S1_SHORT)
    assert a == b and a.torque == b.torque
    assert np.all(np.abs(pitch_trajectory(S1_SHORT, PLANT, a.torque)) < math.pi)
    with pytest.raises(ValueError, match="psi_d"):
        actuator_floor(Scenario("yaw", 10.0, (SetpointSegment(10.0, 0.5, 0.3),)))


def test_no_floor_for_a_plant_other_than_the_attitude_plant():
    """The floor is the attitude plant's optimum: a 6-DOF run gets the reason instead of a number
    computed on the wrong plant."""
    from runner.study.report import scenario_floor
    sc = paper_scenario(1)
    assert scenario_floor(sc, "6dof") == ("no actuator floor: it is computed on the attitude plant (the "
                                          "paper's), and this scenario runs the 6dof plant")
    assert not isinstance(scenario_floor(replace(sc, stop_time=20.0), "attitude"), str)
