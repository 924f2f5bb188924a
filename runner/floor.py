"""Actuator floor: a lower bound on the ISE (and ITSE) any controller can reach in a scenario.

What the bound is. The floor is the minimum, over *all* torque sequences the actuator admits, of
the ISE ``sum_k e(t_k)^2 h`` (k = 0 .. steps-1, the rectangle rule on the sample grid) of the
pitch-only problem below. No controller, causal or not, with or without model knowledge, can do
better on that problem, so ``ise / floor.ise`` (``floor_ratio``) puts every controller's ISE on a
common scale (1 = as good as the actuator allows). ITSE (``sum_k t_k e(t_k)^2 h``) gets its own
minimum (a separate optimization: the ISE-optimal and ITSE-optimal manoeuvres differ).

Assumptions (the pitch-only problem):

- the paper's plant (``auvtf.plant``, ``PlantParams``) with the motion restricted to pitch: roll
  and yaw at rest (p = r = 0, roll angle 0, heading equal to the constant psi_d; the yaw axis
  is assumed to cancel its own disturbance). With p = r = 0 the pitch row of the plant is
  ``Jy q_dot = tau_y + tau_d_y + M_qq q|q| + M_uq u0 q + zgW g_x``, ``g_x = 2 (q1 q3 - q0 q2)
  = -sin(theta)`` for a pure pitch rotation (the restoring moment pulls toward level) and
  ``theta_dot = q``; the attitude error is ``e = |theta_d - theta|``;
- the scenario's torque limit ``|tau_y| <= torque_limit`` and its pitch disturbance, both held
  constant over each communication interval (zero-order hold on the sample grid t_k = k h, as the
  master applies them); the pitch dynamics are integrated with the plant's RK4 sub-step
  (``PlantParams.max_internal_step``), so the discrete problem is the plant's up to ~1e-8 rad;
- the pitch angle stays within pi of the setpoint (the short way round; verified on the result).

How it is computed (a direct transcription, single shooting on the ZOH torque sequence). Each
setpoint change opens a manoeuvre window of samples: the first starts at t = 0 from the
scenario's initial state, a later one ``ANTICIPATION`` s before its change (the optimum may start
moving before the step, a non-causal controller could) and each lasts until the error has long
settled (``SETTLE`` s plus three times the time-optimal manoeuvre time). Within a window the
torques (and, for a later window, the state at its start) are the decision variables; the cost is
minimized by L-BFGS-B with the torque bounds and an exact discrete adjoint gradient of the
RK4-integrated dynamics, initialized from the time-optimal bang-bang manoeuvre (one switch,
found by shooting) followed by the holding torque.

Why the sum of window minima is a lower bound of the whole-horizon minimum: every ISE term is
>= 0, so dropping the samples outside the windows (the holds between and after manoeuvres)
cannot raise the minimum, and a later window starts from a *free* state, bounded only by the
rate any admissible trajectory can reach (``|q| <= q_max``, where damping balances the largest
torque), a superset of the states reachable at that time; the windowed problems then share no
variables, and the minimum of the sum splits into the sum of minima. The bound is tight: a
feasible whole-horizon torque sequence built from the window optima (holding torque and a small
stabilizing correction in between, all within the limit) is simulated and its ISE reported as
``ise_upper``; ``ise_upper - ise`` is the certified gap (about 1e-6 relative for the paper's
scenarios). "Minimum" is meant up to the solver's tolerance and assumes the local optimizer finds
the global minimum of each window (the problem is non-convex through the damping and the
restoring moment; for the linear double integrator it is a convex QP and the test suite checks
the result against an independent QP solver).

The project's metrics module (``runner.metrics``) integrates ISE with the trapezoid rule instead;
``ise_trapezoid`` is the matching lower bound: trapezoid = rectangle - h e_0^2 / 2 + h e_N^2 / 2
on the same samples, so the rectangle floor minus ``h e_0^2 / 2`` bounds it from below (e_0 is
fixed by the initial state). For ITSE the k = 0 term vanishes, so the rectangle floor also bounds
the trapezoid ITSE.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import lru_cache
from typing import List, Sequence, Tuple

import numpy as np
from scipy.optimize import brentq, minimize

from auvtf.plant import PlantParams, internal_steps
from auvtf.scenario import Scenario

__all__ = ["Floor", "Manoeuvre", "actuator_floor", "floor_ratio", "pitch_trajectory",
           "ANTICIPATION", "SETTLE"]

#: Seconds before a setpoint change at which its manoeuvre window starts (free initial state).
ANTICIPATION = 5.0
#: Settling time (s) added to three times the time-optimal manoeuvre time to size a window.
SETTLE = 10.0
#: Gains of the stabilizing correction the feasible (upper-bound) sequence uses between windows.
_HOLD_KP, _HOLD_KD = 20.0, 25.0

METHOD = ("direct single-shooting transcription of the pitch-only problem on the ZOH torque grid "
          "(RK4 at the plant's sub-step), L-BFGS-B with torque bounds and exact discrete adjoint "
          "gradient, initialized from the time-optimal bang-bang manoeuvre; one window per setpoint "
          "change, later windows from a free rate-bounded start state (sum of window minima is a "
          "lower bound)")


@dataclass(frozen=True)
class Manoeuvre:
    """One manoeuvre window of the floor (sample indices [first, stop), times in s)."""

    start: float                 #: window start time t_first (s)
    stop: float                  #: window end time t_stop (s), exclusive
    theta_from: float            #: pitch at the window start (rad; for a free start, the optimum's)
    theta_to: float              #: setpoint the window ends on (rad)
    free_start: bool             #: True when the start state is a decision variable
    ise: float                   #: minimum of the window's ISE terms (rad^2 s)
    itse: float                  #: minimum of the window's ITSE terms (rad^2 s^2)
    bang_bang_switch: float      #: switch time of the time-optimal manoeuvre (s, absolute)
    bang_bang_arrival: float     #: arrival time of the time-optimal manoeuvre (s, absolute)
    bang_bang_ise: float         #: window ISE of the bang-bang initialization (rad^2 s)
    iterations: int              #: L-BFGS-B iterations of the ISE solve


@dataclass(frozen=True)
class Floor:
    """The actuator floor of a scenario: lower bounds of ISE and ITSE (rectangle rule)."""

    ise: float                   #: lower bound of ISE, rectangle rule (rad^2 s)
    itse: float                  #: lower bound of ITSE, rectangle rule (rad^2 s^2)
    method: str                  #: how the bound was computed
    ise_trapezoid: float         #: lower bound of the trapezoid-rule ISE of runner.metrics
    itse_trapezoid: float        #: lower bound of the trapezoid-rule ITSE of runner.metrics
    ise_upper: float             #: ISE of a feasible whole-horizon sequence (certifies tightness)
    itse_upper: float            #: ITSE of a feasible whole-horizon sequence (its own optimum)
    bang_bang_ise: float         #: ISE of time-optimal bang-bang + hold (the heuristic estimate)
    step: float                  #: communication step h (s)
    torque_limit: float          #: |tau_y| bound used (N m)
    manoeuvres: Tuple[Manoeuvre, ...] = ()
    #: the feasible ISE-optimal pitch torque sequence (N m), one value per interval [t_k, t_k+1)
    torque: Tuple[float, ...] = field(default=(), repr=False, compare=False)

    @property
    def gap(self) -> float:
        """Relative optimality gap (ise_upper - ise) / ise of the ISE bound (0 when ise = 0)."""
        return (self.ise_upper - self.ise) / self.ise if self.ise > 0.0 else 0.0


# --------------------------------------------------------------------------- pitch dynamics

@dataclass(frozen=True)
class _Pitch:
    """Coefficients of the pitch row and the integration grid."""

    inv_j: float
    m_qq: float
    m_q: float
    zgw: float
    h: float
    n: int            # RK4 sub-steps per interval


def _pitch_model(scenario: Scenario, plant: PlantParams) -> _Pitch:
    h = scenario.step
    return _Pitch(1.0 / plant.Jy, plant.M_qq, plant.M_uq * plant.u0, plant.zgW, h,
                  internal_steps(h, plant.max_internal_step))


def _advance(m: _Pitch, th: float, q: float, u: float) -> Tuple[float, float]:
    """One interval with total torque u held (RK4, m.n sub-steps)."""
    hs = m.h / m.n
    hh, h6 = 0.5 * hs, hs / 6.0
    ij, mqq, mq, zg = m.inv_j, m.m_qq, m.m_q, m.zgw
    sin = math.sin
    for _ in range(m.n):
        a = (mqq * q * abs(q) + mq * q - zg * sin(th) + u) * ij
        sq = q + hh * a
        b = (mqq * sq * abs(sq) + mq * sq - zg * sin(th + hh * q) + u) * ij
        tq = q + hh * b
        c = (mqq * tq * abs(tq) + mq * tq - zg * sin(th + hh * sq) + u) * ij
        rq = q + hs * c
        d = (mqq * rq * abs(rq) + mq * rq - zg * sin(th + hs * tq) + u) * ij
        th += h6 * (q + 2.0 * (sq + tq) + rq)
        q += h6 * (a + 2.0 * (b + c) + d)
    return th, q


def _advance_tangent(m: _Pitch, th: float, q: float, u: float) -> Tuple[float, ...]:
    """One interval and its Jacobian: (th, q, d th/d th0, d th/d q0, d th/d u, d q/d th0, d q/d q0, d q/d u)."""
    hs = m.h / m.n
    hh, h6 = 0.5 * hs, hs / 6.0
    ij, mqq, mq, zg = m.inv_j, m.m_qq, m.m_q, m.zgw
    sin, cos = math.sin, math.cos
    # Tangent of (th, q) with respect to (th0, q0, u), row-major.
    p00, p01, p02, p10, p11, p12 = 1.0, 0.0, 0.0, 0.0, 1.0, 0.0
    for _ in range(m.n):
        # Stage 1 at (th, q); stage derivative k = (q, f(th, q)), tangent K = F (tangent of x) + (0, ij du).
        f21 = -zg * cos(th) * ij
        f22 = (2.0 * mqq * abs(q) + mq) * ij
        a = (mqq * q * abs(q) + mq * q - zg * sin(th) + u) * ij
        # K1 rows: theta row = tangent of q; q row = f21 * T_th + f22 * T_q (+ ij for u).
        k1t0, k1t1, k1t2 = p10, p11, p12
        k1q0, k1q1, k1q2 = f21 * p00 + f22 * p10, f21 * p01 + f22 * p11, f21 * p02 + f22 * p12 + ij
        # Stage 2 at x + hh k1.
        th2, q2 = th + hh * q, q + hh * a
        m00, m01, m02 = p00 + hh * k1t0, p01 + hh * k1t1, p02 + hh * k1t2
        m10, m11, m12 = p10 + hh * k1q0, p11 + hh * k1q1, p12 + hh * k1q2
        f21 = -zg * cos(th2) * ij
        f22 = (2.0 * mqq * abs(q2) + mq) * ij
        b = (mqq * q2 * abs(q2) + mq * q2 - zg * sin(th2) + u) * ij
        k2t0, k2t1, k2t2 = m10, m11, m12
        k2q0, k2q1, k2q2 = f21 * m00 + f22 * m10, f21 * m01 + f22 * m11, f21 * m02 + f22 * m12 + ij
        # Stage 3 at x + hh k2.
        th3, q3 = th + hh * q2, q + hh * b
        m00, m01, m02 = p00 + hh * k2t0, p01 + hh * k2t1, p02 + hh * k2t2
        m10, m11, m12 = p10 + hh * k2q0, p11 + hh * k2q1, p12 + hh * k2q2
        f21 = -zg * cos(th3) * ij
        f22 = (2.0 * mqq * abs(q3) + mq) * ij
        c = (mqq * q3 * abs(q3) + mq * q3 - zg * sin(th3) + u) * ij
        k3t0, k3t1, k3t2 = m10, m11, m12
        k3q0, k3q1, k3q2 = f21 * m00 + f22 * m10, f21 * m01 + f22 * m11, f21 * m02 + f22 * m12 + ij
        # Stage 4 at x + hs k3.
        th4, q4 = th + hs * q3, q + hs * c
        m00, m01, m02 = p00 + hs * k3t0, p01 + hs * k3t1, p02 + hs * k3t2
        m10, m11, m12 = p10 + hs * k3q0, p11 + hs * k3q1, p12 + hs * k3q2
        f21 = -zg * cos(th4) * ij
        f22 = (2.0 * mqq * abs(q4) + mq) * ij
        d = (mqq * q4 * abs(q4) + mq * q4 - zg * sin(th4) + u) * ij
        k4t0, k4t1, k4t2 = m10, m11, m12
        k4q0, k4q1, k4q2 = f21 * m00 + f22 * m10, f21 * m01 + f22 * m11, f21 * m02 + f22 * m12 + ij
        th += h6 * (q + 2.0 * (q2 + q3) + q4)
        q += h6 * (a + 2.0 * (b + c) + d)
        p00 += h6 * (k1t0 + 2.0 * (k2t0 + k3t0) + k4t0)
        p01 += h6 * (k1t1 + 2.0 * (k2t1 + k3t1) + k4t1)
        p02 += h6 * (k1t2 + 2.0 * (k2t2 + k3t2) + k4t2)
        p10 += h6 * (k1q0 + 2.0 * (k2q0 + k3q0) + k4q0)
        p11 += h6 * (k1q1 + 2.0 * (k2q1 + k3q1) + k4q1)
        p12 += h6 * (k1q2 + 2.0 * (k2q2 + k3q2) + k4q2)
    return th, q, p00, p01, p02, p10, p11, p12


def pitch_trajectory(scenario: Scenario, plant: PlantParams, torque: Sequence[float]) -> np.ndarray:
    """Pitch angles theta(t_k), k = 0..len(torque), of the pitch-only plant under ``torque``.

    ``torque[k]`` is the control torque held over [t_k, t_k+1); the scenario's pitch disturbance
    is added, the start is the scenario's initial pitch and pitch rate. No saturation is applied.
    """
    m = _pitch_model(scenario, plant)
    th, q = float(scenario.initial_euler[1]), float(scenario.initial_omega[1])
    out = np.empty(len(torque) + 1)
    out[0] = th
    for k, u in enumerate(torque):
        th, q = _advance(m, th, q, float(u) + scenario.disturbance(k * scenario.step)[1])
        out[k + 1] = th
    return out


# --------------------------------------------------------------------------- one window

def _window_cost(m: _Pitch, x0: Tuple[float, float], u: np.ndarray, dist: np.ndarray,
                 target: np.ndarray, weight: np.ndarray) -> Tuple[float, np.ndarray, np.ndarray]:
    """Cost sum_i weight_i (target_i - theta_i)^2 over the window's samples i = 0..len(u), its
    gradient with respect to u and with respect to the start state x0 (discrete adjoint)."""
    th, q = x0
    n = len(u)
    jac: List[Tuple[float, ...]] = []
    ths = [th]
    for i in range(n):
        r = _advance_tangent(m, th, q, u[i] + dist[i])
        th, q = r[0], r[1]
        jac.append(r)
        ths.append(th)
    err = target - np.asarray(ths)
    cost = float(np.dot(weight, err * err))
    dcost = -2.0 * weight * err          # d cost / d theta_i (explicit)
    grad = np.empty(n)
    lt, lq = dcost[n], 0.0               # adjoint of x_n
    for i in range(n - 1, -1, -1):
        _, _, a00, a01, a02, a10, a11, a12 = jac[i]
        grad[i] = a02 * lt + a12 * lq
        lt, lq = dcost[i] + a00 * lt + a10 * lq, a01 * lt + a11 * lq
    return cost, grad, np.array([lt, lq])


def _rate_bound(plant: PlantParams, limit: float, dist_max: float) -> float:
    """Largest |q| an admissible trajectory can sustain: damping balances the largest torque.

    Above it, |q| decreases whatever the torque (for M_qq < 0 or M_uq u0 < 0); inf without damping.
    """
    a, b = -plant.M_qq, -plant.M_uq * plant.u0
    c = limit + dist_max + abs(plant.zgW)
    if a > 0.0:
        return (-b + math.sqrt(b * b + 4.0 * a * c)) / (2.0 * a) if b >= 0.0 else math.inf
    if b > 0.0:
        return c / b
    return math.inf


def _bang_bang(m: _Pitch, x0: Tuple[float, float], target: float, limit: float
               ) -> Tuple[float, float]:
    """Time-optimal rest-to-rest-like manoeuvre (continuous time, no disturbance): one switch.

    Accelerate with sign * limit until ``ts``, brake with -sign * limit until the rate is zero;
    ``ts`` is found by shooting so that the stop is at ``target``. Returns (ts, tf) relative to
    the start. Raises ValueError when the target cannot be reached this way.
    """
    dt = 0.002
    fine = replace(m, h=dt, n=1)
    sign = 1.0 if target >= x0[0] else -1.0
    t_max = 600.0

    def stop_angle(ts: float) -> Tuple[float, float]:
        th, q, t = x0[0], x0[1], 0.0
        while t < ts - 1e-12:
            step = min(dt, ts - t)
            th, q = _advance(replace(fine, h=step), th, q, sign * limit)
            t += step
        while sign * q > 0.0 and t < t_max:
            th_prev, q_prev = th, q
            th, q = _advance(fine, th, q, -sign * limit)
            t += dt
            if sign * q <= 0.0:           # interpolate the stop inside the last step
                s = q_prev / (q_prev - q)
                return th_prev + s * (th - th_prev), t - dt + s * dt
        return th, t

    def miss(ts: float) -> float:
        return sign * (stop_angle(ts)[0] - target)

    if miss(0.0) >= 0.0:
        return 0.0, stop_angle(0.0)[1]
    hi = 1.0
    while miss(hi) < 0.0:
        hi *= 2.0
        if hi > t_max:
            raise ValueError("target not reachable by a bang-bang manoeuvre")
    ts = brentq(miss, 0.0, hi, xtol=1e-9)
    return ts, stop_angle(ts)[1]


def _hold_torque(m: _Pitch, theta: float, dist: float) -> float:
    """Control torque that keeps (theta, q = 0) an exact equilibrium over an interval."""
    return m.zgw * math.sin(theta) - dist


def _zoh_profile(t0: float, h: float, n: int, ts: float, tf: float, sign: float, limit: float
                 ) -> Tuple[np.ndarray, np.ndarray]:
    """Interval means of the bang-bang torque (+sign*limit on [0, ts), -sign*limit on [ts, tf))
    over the intervals [t0 + i h, t0 + (i+1) h) (manoeuvre start at 0), and the fraction of each
    interval the manoeuvre covers."""
    a = t0 + h * np.arange(n)
    b = a + h

    def overlap(lo: float, hi: float) -> np.ndarray:
        return np.clip(np.minimum(b, hi) - np.maximum(a, lo), 0.0, None) / h

    return sign * limit * (overlap(0.0, ts) - overlap(ts, tf)), overlap(0.0, tf)


# --------------------------------------------------------------------------- windows

@dataclass(frozen=True)
class _Window:
    first: int                    # first sample index
    stop: int                     # one past the last sample index
    free_start: bool
    change: int                   # sample index of the (last) setpoint change it contains


def _windows(scenario: Scenario, targets: np.ndarray, lengths: Sequence[int]) -> List[_Window]:
    """Manoeuvre windows: one per setpoint change (merged when they would overlap).

    ``lengths[j]`` is the number of samples window j needs after change j (settling included).
    """
    n = len(targets)
    h = scenario.step
    changes = [0] + [k for k in range(1, n) if targets[k] != targets[k - 1]]
    ahead = int(math.ceil(ANTICIPATION / h - 1e-9))
    out: List[_Window] = []
    j = 0
    while j < len(changes):
        first = 0 if j == 0 else changes[j] - ahead
        if out and first < out[-1].stop:
            first = out[-1].stop           # only happens when merging was not possible
        end = changes[j] + lengths[j]
        while j + 1 < len(changes) and changes[j + 1] - ahead <= end:
            j += 1                          # the next manoeuvre starts before this one settles
            end = max(end, changes[j] + lengths[j])
        out.append(_Window(first, min(end, n), j > 0 and first > 0, changes[j]))
        j += 1
    return out


def _check_pitch_only(scenario: Scenario) -> None:
    phi0, _, psi0 = scenario.initial_euler
    p0, _, r0 = scenario.initial_omega
    if phi0 != 0.0 or p0 != 0.0 or r0 != 0.0:
        raise ValueError("actuator floor: the pitch-only problem needs roll angle, roll and yaw rate 0 at start")
    if any(seg.psi_d != psi0 for seg in scenario.setpoints):
        raise ValueError("actuator floor: the pitch-only problem needs psi_d equal to the initial heading")


def _solve_window(m: _Pitch, w: _Window, x0: Tuple[float, float], u0: np.ndarray, dist: np.ndarray,
                  target: np.ndarray, weight: np.ndarray, limit: float, q_max: float
                  ) -> Tuple[float, np.ndarray, Tuple[float, float], int]:
    """Minimize the window cost over the torques (and the start state when free)."""
    n = len(u0)
    free = w.free_start
    scale = limit

    def fun(z: np.ndarray) -> Tuple[float, np.ndarray]:
        x = (z[n], z[n + 1]) if free else x0
        c, g, gx = _window_cost(m, x, z[:n] * scale, dist, target, weight)
        grad = np.concatenate([g * scale, gx]) if free else g * scale
        return c, grad

    z0 = u0 / scale
    bounds = [(-1.0, 1.0)] * n
    if free:
        z0 = np.concatenate([z0, x0])
        qb = None if math.isinf(q_max) else q_max
        bounds += [(None, None), (None if qb is None else -qb, qb)]
    res = minimize(fun, z0, jac=True, method="L-BFGS-B", bounds=bounds,
                   options={"maxiter": 5000, "maxfun": 10000, "ftol": 1e-15, "gtol": 1e-10,
                            "maxcor": 30})
    z = res.x
    c, _ = fun(z)
    x = (float(z[n]), float(z[n + 1])) if free else x0
    return c, np.clip(z[:n], -1.0, 1.0) * scale, x, int(res.nit)


def _feasible_sequence(m: _Pitch, scenario: Scenario, windows: List[_Window], controls: List[np.ndarray],
                       targets: np.ndarray, dist: np.ndarray, limit: float) -> np.ndarray:
    """A whole-horizon admissible torque sequence: window optima open loop, between and after
    them the holding torque plus a small PD correction (clipped to the limit)."""
    n = len(targets)
    th, q = float(scenario.initial_euler[1]), float(scenario.initial_omega[1])
    seq = np.empty(n)
    opt = {}
    for w, u in zip(windows, controls):
        for i, k in enumerate(range(w.first, w.first + len(u))):
            opt[k] = u[i]
    for k in range(n):
        if k in opt:
            u = opt[k]
        else:
            td = targets[min(k + 1, n - 1)]
            u = _hold_torque(m, td, dist[k]) + _HOLD_KP * (td - th) - _HOLD_KD * q
            u = min(max(u, -limit), limit)
        seq[k] = u
        th, q = _advance(m, th, q, u + dist[k])
    return seq


def _rect_costs(m: _Pitch, scenario: Scenario, seq: np.ndarray, targets: np.ndarray, dist: np.ndarray
                ) -> Tuple[float, float, np.ndarray]:
    th, q = float(scenario.initial_euler[1]), float(scenario.initial_omega[1])
    ths = np.empty(len(targets))
    for k in range(len(targets)):
        ths[k] = th
        th, q = _advance(m, th, q, seq[k] + dist[k])
    e = np.abs(np.remainder(targets - ths + math.pi, 2.0 * math.pi) - math.pi)
    t = scenario.step * np.arange(len(targets))
    h = scenario.step
    return float(np.sum(e * e) * h), float(np.sum(t * e * e) * h), targets - ths


# --------------------------------------------------------------------------- public API

@lru_cache(maxsize=64)
def actuator_floor(scenario: Scenario, plant: PlantParams = PlantParams()) -> Floor:
    """The actuator floor of ``scenario``: minimum ISE and ITSE of the pitch-only problem.

    See the module docstring for the problem, its assumptions and why the result is a lower
    bound. Deterministic; cached on the (frozen) arguments.
    """
    _check_pitch_only(scenario)
    plant.validate()
    m = _pitch_model(scenario, plant)
    h, n_samples, limit = scenario.step, scenario.steps, scenario.torque_limit
    times = h * np.arange(n_samples)
    targets = np.array([scenario.setpoint(t)[0] for t in times])
    dist = np.array([scenario.disturbance(t)[1] for t in times])
    dist_max = float(np.max(np.abs(dist))) if n_samples else 0.0
    q_max = max(_rate_bound(plant, limit, dist_max), abs(float(scenario.initial_omega[1])))
    x_init = (float(scenario.initial_euler[1]), float(scenario.initial_omega[1]))

    # Time-optimal manoeuvre per setpoint change (from rest at the previous setpoint).
    changes = [0] + [k for k in range(1, n_samples) if targets[k] != targets[k - 1]]
    bang: List[Tuple[float, float]] = []
    lengths: List[int] = []
    for j, c in enumerate(changes):
        start = x_init if j == 0 else (float(targets[c - 1]), 0.0)
        try:
            ts, tf = _bang_bang(m, start, float(targets[c]), limit)
        except ValueError:
            ts, tf = 0.0, 0.0
        bang.append((ts, tf))
        lengths.append(int(math.ceil((SETTLE + 3.0 * tf) / h)))
    windows = _windows(scenario, targets, lengths)

    manoeuvres: List[Manoeuvre] = []
    ise_controls: List[np.ndarray] = []
    itse_controls: List[np.ndarray] = []
    ise_lb = itse_lb = 0.0
    bang_controls: List[np.ndarray] = []
    for w in windows:
        idx = np.arange(w.first, w.stop)
        tgt, dst = targets[idx], dist[idx[:-1]]
        # Initial guess: hold, then the bang-bang manoeuvre of every change inside the window.
        x0 = x_init if not w.free_start else (float(targets[w.first]), 0.0)
        u_init = np.array([_hold_torque(m, tgt[min(i + 1, len(tgt) - 1)], dst[i]) for i in range(len(dst))])
        sw = ar = 0.0
        for j, c in enumerate(changes):
            if w.first <= c < w.stop:
                ts, tf = bang[j]
                sign = 1.0 if targets[c] >= (x_init[0] if j == 0 else targets[c - 1]) else -1.0
                prof, cover = _zoh_profile((w.first - c) * h, h, len(dst), ts, tf, sign, limit)
                u_init = prof + (1.0 - cover) * u_init
                sw, ar = c * h + ts, c * h + tf
        u_init = np.clip(u_init, -limit, limit)
        bang_controls.append(u_init)
        c_bang = _window_cost(m, x0, u_init, dst, tgt, np.full(len(tgt), h))[0]
        c_ise, u_ise, x_ise, nit = _solve_window(m, w, x0, u_init, dst, tgt, np.full(len(tgt), h),
                                                 limit, q_max)
        c_itse, u_itse, _, _ = _solve_window(m, w, x0, u_ise, dst, tgt, h * times[idx], limit, q_max)
        ise_lb += c_ise
        itse_lb += c_itse
        ise_controls.append(u_ise)
        itse_controls.append(u_itse)
        manoeuvres.append(Manoeuvre(start=w.first * h, stop=w.stop * h, theta_from=x_ise[0],
                                    theta_to=float(targets[w.stop - 1]), free_start=w.free_start,
                                    ise=c_ise, itse=c_itse, bang_bang_switch=sw, bang_bang_arrival=ar,
                                    bang_bang_ise=c_bang, iterations=nit))

    seq_ise = _feasible_sequence(m, scenario, windows, ise_controls, targets, dist, limit)
    seq_itse = _feasible_sequence(m, scenario, windows, itse_controls, targets, dist, limit)
    seq_bang = _feasible_sequence(m, scenario, windows, bang_controls, targets, dist, limit)
    ise_up, _, err = _rect_costs(m, scenario, seq_ise, targets, dist)
    _, itse_up, err_itse = _rect_costs(m, scenario, seq_itse, targets, dist)
    bang_ise = _rect_costs(m, scenario, seq_bang, targets, dist)[0]
    if n_samples and max(np.max(np.abs(err)), np.max(np.abs(err_itse))) >= math.pi:
        raise RuntimeError("actuator floor: the optimum leaves the short way round (|e| >= pi)")
    e0 = abs(float(targets[0]) - x_init[0]) if n_samples else 0.0
    return Floor(ise=ise_lb, itse=itse_lb, method=METHOD,
                 ise_trapezoid=max(0.0, ise_lb - 0.5 * h * e0 * e0), itse_trapezoid=itse_lb,
                 ise_upper=ise_up, itse_upper=itse_up, bang_bang_ise=bang_ise, step=h,
                 torque_limit=limit, manoeuvres=tuple(manoeuvres),
                 torque=tuple(float(u) for u in seq_ise))


def floor_ratio(ise: float, floor: Floor, rule: str = "rectangle") -> float:
    """``ise / floor``: how many times the actuator floor a controller's ISE is (>= 1 up to tolerance).

    ``rule`` names the quadrature ``ise`` was measured with: "rectangle" (the floor's own, default)
    or "trapezoid" (``runner.metrics``); inf when the floor is 0 and ``ise`` > 0.
    """
    if rule == "rectangle":
        ref = floor.ise
    elif rule == "trapezoid":
        ref = floor.ise_trapezoid
    else:
        raise ValueError(f"unknown rule {rule!r}: 'rectangle' or 'trapezoid'")
    if ref <= 0.0:
        return math.inf if ise > 0.0 else 1.0
    return float(ise) / ref
