"""Actuator floor: a lower bound on the ISE (and ITSE) any controller can reach in a scenario.

What the bound is. The floor is the minimum, over *all* torque sequences the actuator admits, of
the ISE ``sum_k e(t_k)^2 h`` (k = 0 .. steps-1, the rectangle rule on the sample grid) of the
pitch-only problem below; ITSE (``sum_k t_k e(t_k)^2 h``) gets its own minimum (a separate
optimization: the ISE- and ITSE-optimal manoeuvres differ slightly). No controller can do better
on that problem, so ``floor_ratio(ise, floor) = ise / floor.ise`` puts every controller's ISE on
one scale (1 = as good as the actuator allows).

Assumptions (the pitch-only problem):

- the paper's plant (``auvtf.plant``, ``PlantParams``) restricted to pitch: roll and yaw at rest
  (p = r = 0, roll angle 0, heading equal to the constant psi_d; the yaw axis cancels its own
  disturbance). With p = r = 0 the pitch row of ``rate_function`` is
  ``Jy q_dot = tau_y + tau_d_y + M_qq q|q| + M_uq u0 q + zgW g_x`` with
  ``g_x = 2 (q1 q3 - q0 q2) = -sin(theta)`` for a pure pitch rotation (the restoring moment pulls
  toward level), ``theta_dot = q``, and the attitude error is ``e = |theta_d - theta|``;
- the scenario's torque limit ``|tau_y| <= torque_limit`` and its pitch disturbance
  ``Scenario.disturbance(t_k)``, both held over each communication interval [t_k, t_k+1)
  (zero-order hold on the sample grid t_k = k h, as the master applies them); the dynamics are
  integrated by RK4 at the plant's sub-step (``PlantParams.max_internal_step``): the pitch
  trajectories agree with the plant's own integrator (``auvtf.plant.stepper``) to ~1e-9 rad, the
  exact ODE differs from both by the plant's integration error (~4e-7 rad, ~2e-7 of ISE);
- ISE and ITSE with the rectangle rule on the sample grid, k = 0 .. steps-1;
- the pitch stays within pi of the setpoint (the short way round; checked on the result);
- preview (setpoint changes after t = 0): by default (``preview=False``) a change is not known
  before the first sample that shows it (the master hands the controller theta_d(t_k) only), and
  the vehicle is at rest at the previous setpoint then: the floor is that of a controller without
  preview that has settled (one that sits off the old setpoint toward the new one, or is still
  moving, is outside this assumption). With ``preview=True`` the schedule is known in advance and the bound
  is the unrestricted whole-horizon minimum: the optimum then starts moving several seconds
  *before* the step (half the error of the manoeuvre is moved in front of the step), which no
  causal, setpoint-agnostic controller can do; for Scenario 2 it is about a third of the
  no-preview floor. Changes closer together than a settling time are merged into one window in
  which the optimizer may anticipate (so the result stays a lower bound).

How it is computed: a direct transcription (single shooting on the ZOH torque sequence) per
manoeuvre window. Window j starts at its setpoint change (no preview, from rest at the previous
setpoint; the first window from the scenario's initial state) or ``tf_j / 2 + SETTLE`` seconds
before it (preview, from a free start state; the optimum starts moving about tf_j / 2 early) and
lasts ``tf_j + SETTLE`` seconds after it, tf_j the time-optimal manoeuvre time (the optimum
holds e ~ 0 after arrival; longer windows change the bound by < 1e-9 relative).
The window problem, with the torques (and a free start state) as decision variables in their
bounds, is solved by a control-limited iterative LQR (Gauss-Newton
DDP: exact RK4 interval Jacobians, scalar box constraint by clamping), initialized from the
time-optimal bang-bang manoeuvre (one switch, found by shooting) followed by the holding torque,
and polished/checked by scipy's L-BFGS-B with the exact discrete adjoint gradient (it stops at
once at a KKT point; the Frank-Wolfe gap is reported per manoeuvre). On a grid finer than
``COARSE_STEP`` the solution on the coarse grid (expanded) is the initial guess instead. L-BFGS-B alone needs
thousands of iterations on this ill-conditioned problem; iLQR, with its second-order model of the
cost, converges in tens (``Floor.iterations`` records how many).

Why the sum of window minima is a lower bound: every ISE term is >= 0, so dropping the samples
outside the windows (holds between and after manoeuvres) cannot raise the minimum. Without
preview the windows have fixed start states and share no variables, so the minimum over the
union is the sum of minima. With preview a later window starts from a *free* state bounded only
by the largest rate an admissible trajectory can have (``|q| <= q_max``, where damping beats the
largest torque, restoring moment and disturbance), a superset of the states reachable then.
The bound is tight: a feasible whole-horizon torque sequence made of the window optima with the
holding torque plus a small stabilizing correction in between (all within the limit) is
simulated and its ISE reported as ``ise_upper``, so the minimum lies in [ise, ise_upper];
``Floor.gap`` is that interval relative to ``ise`` (3e-8 .. 2e-6 for the paper's scenarios).
"Minimum" is up to the solver's tolerance, assuming the local solver finds the global minimum
of each window (non-convex through damping and restoring moment; for the linear double
integrator the problem is a convex QP and the tests certify the result as its global minimum
to < 1e-6 relative with an independent duality-gap computation). The solver stops at a relative
improvement of 1e-13 per iteration; the reported ``Manoeuvre.kkt`` (Frank-Wolfe gap) is
1e-9 .. 1e-7 for the paper's scenarios.

Quadrature of ``runner.study.metrics``: it integrates ISE and ITSE with the trapezoid rule.
Trapezoid = rectangle - h e_0^2 / 2 + h e_N^2 / 2 on the same samples, and e_0 is fixed by the
initial state, so ``ise_trapezoid = ise - h e_0^2 / 2`` bounds the trapezoid ISE from below;
t_0 e_0^2 = 0, so the rectangle ITSE floor also bounds the trapezoid ITSE (``itse_trapezoid``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import lru_cache
from typing import Any, List, Optional, Sequence, Tuple

import numpy as np

from auvtf.plant import PlantParams, internal_steps
from auvtf.scenario import Scenario

__all__ = ["Floor", "Manoeuvre", "actuator_floor", "floor_ratio", "pitch_trajectory", "SETTLE",
           "COARSE_STEP"]

#: Communication steps finer than this are first solved on a grid of about this step, whose
#: solution (expanded) initializes the fine problem.
COARSE_STEP = 0.1
#: Seconds added to the time-optimal manoeuvre time tf to size a window (settling margin): it
#: lasts tf + SETTLE after its change and (preview) starts tf / 2 + SETTLE before it.
SETTLE = 3.0
#: Gains (N m/rad, N m s/rad) of the stabilizing correction of the feasible (upper-bound)
#: sequence between windows, on top of the exact holding torque.
_HOLD_KP, _HOLD_KD = 20.0, 25.0
#: A state this close to rest at the setpoint under the holding torque stays there (to rounding):
#: the feasible sequence's simulation skips such intervals.
_AT_REST = 1e-13

@dataclass(frozen=True)
class Manoeuvre:
    """One manoeuvre window of the floor: samples t_k in [start, stop)."""

    start: float                 #: window start time (s)
    stop: float                  #: window end time (s), exclusive
    theta_from: float            #: pitch at the window start (rad; for a free start the optimum's)
    theta_to: float              #: setpoint at the window's end (rad)
    start_state: str             #: "initial" (scenario), "rest" (at the previous setpoint) or "free"
    ise: float                   #: minimum of the window's ISE terms (rad^2 s)
    itse: float                  #: minimum of the window's ITSE terms (rad^2 s^2)
    bang_bang_switch: float      #: switch time of the (last) time-optimal manoeuvre (s, absolute)
    bang_bang_arrival: float     #: its arrival time (s, absolute)
    bang_bang_ise: float         #: window ISE of the bang-bang initialization (rad^2 s)
    iterations: int              #: iLQR iterations of the ISE solve
    #: Frank-Wolfe gap of the ISE result, sum_j (g_j u_j + L |g_j|) / ise with g the gradient:
    #: 0 at a KKT point; for a convex window the global minimum is at most this fraction lower
    kkt: float


@dataclass(frozen=True)
class Floor:
    """The actuator floor of a scenario: lower bounds of ISE and ITSE (rectangle rule)."""

    ise: float                   #: lower bound of ISE, rectangle rule (rad^2 s)
    itse: float                  #: lower bound of ITSE, rectangle rule (rad^2 s^2)
    method: str                  #: how the bound was computed
    preview: bool                #: True when setpoint changes may be anticipated
    ise_trapezoid: float         #: lower bound of the trapezoid-rule ISE of runner.study.metrics
    itse_trapezoid: float        #: lower bound of the trapezoid-rule ITSE of runner.study.metrics
    ise_upper: float             #: ISE of a feasible whole-horizon sequence (certifies tightness)
    itse_upper: float            #: ITSE of a feasible whole-horizon sequence (ITSE optimum's)
    bang_bang_ise: float         #: ISE of time-optimal bang-bang + hold (the heuristic estimate)
    step: float                  #: communication step h (s)
    torque_limit: float          #: |tau_y| bound (N m)
    manoeuvres: Tuple[Manoeuvre, ...] = ()
    #: the feasible ISE-optimal pitch control torque (N m), one value per interval [t_k, t_k+1)
    torque: Tuple[float, ...] = field(default=(), repr=False, compare=False)
    #: the feasible ITSE-optimal pitch control torque (N m), likewise
    torque_itse: Tuple[float, ...] = field(default=(), repr=False, compare=False)

    @property
    def gap(self) -> float:
        """Relative certified optimality gap (ise_upper - ise) / ise (0 when ise = 0)."""
        return (self.ise_upper - self.ise) / self.ise if self.ise > 0.0 else 0.0


def _method(preview: bool) -> str:
    return ("direct single-shooting transcription of the pitch-only problem on the ZOH torque grid "
            "(RK4 at the plant's sub-step), one window per setpoint change "
            + ("(preview: free rate-bounded start before the change)" if preview else
               "(no preview: from rest at the previous setpoint when the change is visible)")
            + "; control-limited iLQR from the time-optimal bang-bang manoeuvre, polished and "
              "KKT-checked by scipy L-BFGS-B with the exact discrete adjoint gradient")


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
    """Pitch angles theta(t_k), k = 0..len(torque), of the floor's pitch-only model under ``torque``.

    ``torque[k]`` is the control torque held over [t_k, t_k+1); the scenario's pitch disturbance
    is added, the start is the scenario's initial pitch and pitch rate; no saturation.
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
    """Largest |q| an admissible trajectory can keep: above it the damping beats every torque.

    With ``a = -M_qq >= 0``, ``b = -M_uq u0 >= 0`` and ``c = limit + max|tau_d| + |zgW|``,
    ``Jy d|q|/dt <= c - a q^2 - b |q| < 0`` beyond the positive root; inf without damping.
    """
    a, b = -plant.M_qq, -plant.M_uq * plant.u0
    c = limit + dist_max + abs(plant.zgW)
    if a < 0.0 or b < 0.0 or (a == 0.0 and b == 0.0):
        return math.inf
    if a == 0.0:
        return c / b
    return (-b + math.sqrt(b * b + 4.0 * a * c)) / (2.0 * a)


def _bang_bang(m: _Pitch, x0: Tuple[float, float], target: float, limit: float
               ) -> Tuple[float, float]:
    """Time-optimal manoeuvre to rest at ``target`` (continuous time, no disturbance): one switch.

    Accelerate with sign * limit until ``ts``, brake with -sign * limit until the rate is zero;
    ``ts`` is found by shooting so that the stop is at ``target``. Returns (ts, tf) relative to
    the start. Raises ValueError when the target cannot be reached this way.
    """
    dt = 0.005
    fine = replace(m, h=dt, n=1)
    sign = 1.0 if target >= x0[0] else -1.0
    t_max = 600.0

    def stop_angle(ts: float) -> Tuple[float, float]:
        th, q, t = x0[0], x0[1], 0.0
        whole = int(ts / dt)
        for _ in range(whole):
            th, q = _advance(fine, th, q, sign * limit)
        rest = ts - whole * dt
        if rest > 0.0:
            th, q = _advance(replace(fine, h=rest), th, q, sign * limit)
        t = ts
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
    from scipy.optimize import brentq        # here, not at the top: see _solve_window
    ts = brentq(miss, 0.0, hi, xtol=1e-7)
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
    start_state: str              # "initial", "rest" or "free"
    changes: Tuple[int, ...]      # indices (into the change list) of the manoeuvres inside


def _windows(changes: Sequence[int], lengths: Sequence[int], ahead: Sequence[int], n: int,
             preview: bool) -> List[_Window]:
    """Disjoint manoeuvre windows, one per setpoint change, merged where they would overlap.

    ``changes[j]`` is the first sample of setpoint j (``changes[0] = 0``), ``lengths[j]`` the
    samples its manoeuvre needs after it, ``ahead[j]`` the samples before it (preview only).
    """
    out: List[_Window] = []
    for j, c in enumerate(changes):
        first = c - (ahead[j] if preview else 0) if j > 0 else 0
        end = min(c + lengths[j], n)
        if out and first < out[-1].stop:      # previous manoeuvre not settled: one window
            w = out[-1]
            out[-1] = _Window(w.first, max(w.stop, end), w.start_state, w.changes + (j,))
            continue
        kind = "initial" if j == 0 else ("free" if preview else "rest")
        out.append(_Window(max(first, 0), end, kind, (j,)))
    return out


def _check_pitch_only(scenario: Scenario) -> None:
    phi0, _, psi0 = scenario.initial_euler
    p0, _, r0 = scenario.initial_omega
    if phi0 != 0.0 or p0 != 0.0 or r0 != 0.0:
        raise ValueError("actuator floor: the pitch-only problem needs roll angle, roll rate and "
                         "yaw rate 0 at the start")
    if any(seg.psi_d != psi0 for seg in scenario.setpoints):
        raise ValueError("actuator floor: the pitch-only problem needs psi_d equal to the initial heading")


def _rollout(m: _Pitch, x0: Tuple[float, float], u: Sequence[float], dist: Sequence[float]
             ) -> Tuple[List[float], List[float], List[Tuple[float, ...]]]:
    """Pitch angles, rates and per-interval Jacobians along the window's trajectory."""
    th, q = x0
    ths, qs, jac = [th], [q], []
    for i in range(len(u)):
        r = _advance_tangent(m, th, q, u[i] + dist[i])
        th, q = r[0], r[1]
        ths.append(th)
        qs.append(q)
        jac.append(r[2:])
    return ths, qs, jac


def _cost(ths: Sequence[float], target: Sequence[float], weight: Sequence[float]) -> float:
    return math.fsum(w * (t - th) ** 2 for th, t, w in zip(ths, target, weight))


@dataclass
class _LqStep:
    """The backward pass's result: per interval the clamped feedforward step ``ks[i]`` and the
    feedback gains ``gains[i]`` on (theta, q); the predicted decrease ``dv1 alpha + dv2 alpha^2``
    of a step of length alpha; the value function's gradient (vx0, vx1) and Hessian (v00, v01,
    v11) at i = 0 (for the free start state's step)."""

    ks: List[float]
    gains: List[Tuple[float, float]]
    dv1: float
    dv2: float
    vx0: float
    vx1: float
    v00: float
    v01: float
    v11: float


def _backward_sweep(jac: Sequence[Tuple[float, ...]], ths: Sequence[float], u: Sequence[float],
                    target: Sequence[float], weight: Sequence[float], limit: float, mu: float,
                    damp: float) -> Optional[_LqStep]:
    """One backward pass of the LQ subproblem with regularization ``mu`` on V_xx for the gains;
    None when the regularized R_uu is not positive somewhere (raise mu and retry)."""
    n = len(u)
    e = target[n] - ths[n]
    vx0, vx1 = -2.0 * weight[n] * e, 0.0
    v00, v01, v11 = 2.0 * weight[n], 0.0, 0.0
    ks = [0.0] * n
    gains = [(0.0, 0.0)] * n
    dv1 = dv2 = 0.0
    for i in range(n - 1, -1, -1):
        a00, a01, a02, a10, a11, a12 = jac[i]
        qx0 = a00 * vx0 + a10 * vx1
        qx1 = a01 * vx0 + a11 * vx1
        qu = a02 * vx0 + a12 * vx1
        va00, va01 = v00 * a00 + v01 * a10, v00 * a01 + v01 * a11
        va10, va11 = v01 * a00 + v11 * a10, v01 * a01 + v11 * a11
        qxx00 = a00 * va00 + a10 * va10
        qxx01 = a00 * va01 + a10 * va11
        qxx11 = a01 * va01 + a11 * va11
        vb0, vb1 = v00 * a02 + v01 * a12, v01 * a02 + v11 * a12
        quu = a02 * vb0 + a12 * vb1
        qux0, qux1 = vb0 * a00 + vb1 * a10, vb0 * a01 + vb1 * a11
        rb0, rb1 = vb0 + mu * a02, vb1 + mu * a12
        ruu = a02 * rb0 + a12 * rb1 + damp
        rux0, rux1 = rb0 * a00 + rb1 * a10, rb0 * a01 + rb1 * a11
        if not ruu > 0.0:
            return None
        k = -qu / ruu
        lo, hi = -limit - u[i], limit - u[i]
        if k <= lo:
            k, g0, g1 = lo, 0.0, 0.0
        elif k >= hi:
            k, g0, g1 = hi, 0.0, 0.0
        else:
            g0, g1 = -rux0 / ruu, -rux1 / ruu
        ks[i] = k
        gains[i] = (g0, g1)
        dv1 += k * qu
        dv2 += 0.5 * k * k * quu
        vx0 = qx0 + g0 * quu * k + g0 * qu + qux0 * k
        vx1 = qx1 + g1 * quu * k + g1 * qu + qux1 * k
        v00 = qxx00 + g0 * quu * g0 + 2.0 * g0 * qux0
        v01 = qxx01 + g0 * quu * g1 + g0 * qux1 + qux0 * g1
        v11 = qxx11 + g1 * quu * g1 + 2.0 * g1 * qux1
        e = target[i] - ths[i]
        vx0 -= 2.0 * weight[i] * e
        v00 += 2.0 * weight[i]
    return _LqStep(ks, gains, dv1, dv2, vx0, vx1, v00, v01, v11)


def _start_step(lq: _LqStep, mu: float, x: Tuple[float, float], q_max: float) -> Tuple[float, float]:
    """Step (d theta, d q) of a free start state: minimizes vx d + d V d / 2 with |q| <= q_max;
    adds its predicted decrease to ``lq.dv1``, ``lq.dv2``."""
    d0 = d1 = 0.0
    r00, r11 = lq.v00 + mu, lq.v11 + mu
    det = r00 * r11 - lq.v01 * lq.v01
    if det > 0.0:
        d0 = (-lq.vx0 * r11 + lq.v01 * lq.vx1) / det
        d1 = (-lq.vx1 * r00 + lq.v01 * lq.vx0) / det
        q_new = x[1] + d1
        if abs(q_new) > q_max:
            d1 = math.copysign(q_max, q_new) - x[1]
            d0 = -(lq.vx0 + lq.v01 * d1) / r00
        lq.dv1 += lq.vx0 * d0 + lq.vx1 * d1
        lq.dv2 += 0.5 * (lq.v00 * d0 * d0 + 2.0 * lq.v01 * d0 * d1 + lq.v11 * d1 * d1)
    return d0, d1


def _policy_rollout(m: _Pitch, x: Tuple[float, float], d: Tuple[float, float], alpha: float,
                    lq: _LqStep, u: Sequence[float], ths: Sequence[float], qs: Sequence[float],
                    dist: Sequence[float], limit: float
                    ) -> Tuple[Tuple[float, float], List[float], List[float], List[float], List[Tuple[float, ...]]]:
    """The new policy (step length alpha) through the nonlinear dynamics: start state, torques,
    pitch angles, rates and interval Jacobians."""
    th, q = x[0] + alpha * d[0], x[1] + alpha * d[1]
    x_new = (th, q)
    n = len(u)
    u_new = [0.0] * n
    t_new, q_new, j_new = [th], [q], []
    ks, gains = lq.ks, lq.gains
    for i in range(n):
        g0, g1 = gains[i]
        v = u[i] + alpha * ks[i] + g0 * (th - ths[i]) + g1 * (q - qs[i])
        u_new[i] = v = min(max(v, -limit), limit)
        r = _advance_tangent(m, th, q, v + dist[i])
        th, q = r[0], r[1]
        t_new.append(th)
        q_new.append(q)
        j_new.append(r[2:])
    return x_new, u_new, t_new, q_new, j_new


def _line_search(m: _Pitch, x: Tuple[float, float], d: Tuple[float, float], lq: _LqStep,
                 u: Sequence[float], ths: Sequence[float], qs: Sequence[float], dist: Sequence[float],
                 target: Sequence[float], weight: Sequence[float], limit: float, cost: float
                 ) -> Optional[Tuple[float, float, Tuple[Any, ...]]]:
    """Backtracking on the step length: (alpha, cost, rollout) of the first step that gives a
    sufficient decrease (Armijo, 1e-4 of the predicted), None below alpha = 1e-3."""
    alpha = 1.0
    while alpha > 1e-3:
        rollout = _policy_rollout(m, x, d, alpha, lq, u, ths, qs, dist, limit)
        c_new = _cost(rollout[2], target, weight)
        expected = -(alpha * lq.dv1 + alpha * alpha * lq.dv2)
        if c_new < cost and (cost - c_new) >= 1e-4 * expected:
            return alpha, c_new, rollout
        alpha *= 0.5
    return None


def _ilqr(m: _Pitch, x0: Tuple[float, float], free_start: bool, u0: Sequence[float],
          dist: Sequence[float], target: Sequence[float], weight: Sequence[float], limit: float,
          q_max: float, max_iter: int = 300, tol: float = 1e-13
          ) -> Tuple[float, List[float], Tuple[float, float], int]:
    """Control-limited iterative LQR (Gauss-Newton DDP) on the window problem.

    Each iteration linearizes the RK4 dynamics along the current trajectory (exact interval
    Jacobians), solves the LQ subproblem backward with the scalar box constraint handled by
    clamping the feedforward step (and zeroing the feedback gain where it clamps), then rolls
    the new policy out through the nonlinear dynamics with a backtracking line search.
    A free start state (later windows) takes a Newton step on the value function at i = 0,
    with ``|q| <= q_max``. Returns (cost, torques, start state, iterations).
    """
    n = len(u0)
    u = [min(max(float(v), -limit), limit) for v in u0]
    x = (float(x0[0]), float(x0[1]))
    ths, qs, jac = _rollout(m, x, u, dist)
    cost = _cost(ths, target, weight)
    wmax = max(weight) if n else 1.0
    mu, mu_min = 0.0, 1e-12 * wmax
    # Proximal damping of the torque steps (does not move the fixed point): keeps the nearly
    # flat directions (fast torque wiggles after arrival, which barely move theta) from taking
    # huge clamped steps that spoil the line search on fine grids.
    damp = 2e-10 * (sum(weight) / len(weight) if n else 1.0)
    it = 0
    for it in range(1, max_iter + 1):
        while True:                                 # raise mu until the LQ step exists
            lq = _backward_sweep(jac, ths, u, target, weight, limit, mu, damp)
            if lq is not None:
                break
            mu = max(mu_min, 10.0 * mu)
        d = _start_step(lq, mu, x, q_max) if free_start else (0.0, 0.0)
        if -(lq.dv1 + lq.dv2) <= tol * max(cost, 1e-300) and mu <= mu_min:
            break                                   # no predicted decrease left: converged
        found = _line_search(m, x, d, lq, u, ths, qs, dist, target, weight, limit, cost)
        if found is None:
            if mu >= 1e6 * wmax or -(lq.dv1 + lq.dv2) <= 1e-12 * cost:
                break                               # nothing left to gain beyond rounding
            mu = max(1e-6 * wmax, 10.0 * mu)
            continue
        alpha, c_new, (x, u, ths, qs, jac) = found
        improvement = cost - c_new
        cost = c_new
        mu = 0.0 if alpha == 1.0 else mu
        if improvement <= tol * cost:
            break
    return cost, u, x, it


def _solve_window(m: _Pitch, free_start: bool, x0: Tuple[float, float], u0: np.ndarray,
                  dist: np.ndarray, target: np.ndarray, weight: np.ndarray, limit: float,
                  q_max: float) -> Tuple[float, np.ndarray, Tuple[float, float], int, float]:
    """Minimize the window cost over the torques (and the start state when free).

    iLQR to convergence, then scipy's L-BFGS-B from its result with the exact adjoint gradient
    (a polish and a check: it stops at once at a KKT point). Returns (cost, torques, start state,
    iLQR iterations, Frank-Wolfe gap of the torques relative to the cost).
    """
    _, u, x, it = _ilqr(m, x0, free_start, u0, dist.tolist(), target.tolist(), weight.tolist(),
                        limit, q_max)
    n = len(u)
    qb = None if math.isinf(q_max) else q_max

    def fun(z: np.ndarray) -> Tuple[float, np.ndarray]:
        xs = (float(z[n]), float(z[n + 1])) if free_start else x0
        c, g, gx = _window_cost(m, xs, z[:n] * limit, dist, target, weight)
        return c, (np.concatenate([g * limit, gx]) if free_start else g * limit)

    bounds = [(-1.0, 1.0)] * n
    z0 = np.asarray(u) / limit
    if free_start:
        z0 = np.concatenate([z0, x])
        bounds += [(None, None), (None if qb is None else -qb, qb)]
    c0, _ = fun(z0)
    # Imported here: importing scipy.optimize takes ~0.4 s, and a floor read from the cache
    # (runner.study.floor_cache) needs only this module's classes.
    from scipy.optimize import minimize
    res = minimize(fun, z0, jac=True, method="L-BFGS-B", bounds=bounds,
                   options={"maxiter": 20, "ftol": 1e-15, "gtol": 1e-10, "maxcor": 30})
    z = np.clip(res.x, -1.0, 1.0) if not free_start else np.concatenate([np.clip(res.x[:n], -1.0, 1.0), res.x[n:]])
    c, g = fun(z)
    if not c < c0:
        z, (c, g) = z0, fun(z0)
    # Frank-Wolfe gap of the torques: the decrease the linearization promises within the box.
    fw = float(np.dot(g[:n], z[:n]) + np.sum(np.abs(g[:n]))) / c if n and c > 0.0 else 0.0
    xs = (float(z[n]), float(z[n + 1])) if free_start else x0
    return c, z[:n] * limit, xs, it, max(fw, 0.0)


def _feasible_cost(m: _Pitch, x_init: Tuple[float, float], windows: Sequence[_Window],
                   controls: Sequence[np.ndarray], targets: np.ndarray, dist: np.ndarray,
                   limit: float) -> Tuple[float, float, float, np.ndarray]:
    """Simulate a whole-horizon admissible sequence: (ISE, ITSE, max |theta_d - theta|, torques).

    ISE and ITSE use the wrapped error angle; the maximum is of the unwrapped difference.

    In each window its optimized torques are applied open loop; elsewhere the holding torque of
    the sample's setpoint plus a PD correction, clipped to the limit.
    """
    n = len(targets)
    h = m.h
    fixed = np.full(n, np.nan)
    for w, u in zip(windows, controls):
        fixed[w.first:w.first + len(u)] = u
    th, q = x_init
    ise = itse = e_max = 0.0
    seq = np.empty(n)
    for k in range(n):
        e = targets[k] - th
        e_max = max(e_max, abs(e))
        e = abs((e + math.pi) % (2.0 * math.pi) - math.pi)
        ise += e * e * h
        itse += k * h * e * e * h
        u = fixed[k]
        if u != u:                            # NaN: not in a window
            td = targets[k]                   # the setpoint a causal controller sees at t_k
            hold = _hold_torque(m, td, dist[k])
            if abs(th - td) < _AT_REST and abs(q) < _AT_REST and abs(hold) <= limit:
                seq[k] = hold                 # at rest at the setpoint: stays there
                continue
            u = min(max(hold + _HOLD_KP * (td - th) - _HOLD_KD * q, -limit), limit)
        seq[k] = u
        th, q = _advance(m, th, q, u + dist[k])
    return ise, itse, e_max, seq


def _coarse_guess(scenario: Scenario, plant: PlantParams, preview: bool
                  ) -> Optional[Tuple[np.ndarray, np.ndarray]]:
    """ISE- and ITSE-optimal torques of the scenario on a grid of about COARSE_STEP, expanded
    to the scenario's grid (None when the grid is not finer or no coarse grid fits)."""
    h, n = scenario.step, scenario.steps
    ratio = int(COARSE_STEP / h + 1e-9)
    if ratio < 2:
        return None
    try:
        cf = actuator_floor(replace(scenario, step=ratio * h), plant, preview)
    except (ValueError, RuntimeError):
        return None

    def expand(seq: Sequence[float]) -> np.ndarray:
        u = np.repeat(np.asarray(seq, dtype=float), ratio)[:n]
        return np.concatenate([u, np.full(n - len(u), u[-1] if len(u) else 0.0)])

    return expand(cf.torque), expand(cf.torque_itse)


# --------------------------------------------------------------------------- the scenario's problem

@dataclass(frozen=True)
class _Problem:
    """The pitch-only problem of a scenario on its sample grid t_k = k h, k = 0 .. n-1."""

    m: _Pitch
    h: float
    n: int
    limit: float
    times: np.ndarray             # t_k
    targets: np.ndarray           # theta_d(t_k)
    dist: np.ndarray              # pitch disturbance at t_k, held over [t_k, t_k+1)
    x_init: Tuple[float, float]   # the scenario's initial pitch and pitch rate
    q_max: float                  # rate bound of an admissible trajectory (``_rate_bound``)


def _problem(scenario: Scenario, plant: PlantParams) -> _Problem:
    m = _pitch_model(scenario, plant)
    h, n, limit = scenario.step, scenario.steps, scenario.torque_limit
    times = h * np.arange(n)
    targets = np.array([scenario.setpoint(t)[0] for t in times])
    dist = np.array([scenario.disturbance(t)[1] for t in times])
    x_init = (float(scenario.initial_euler[1]), float(scenario.initial_omega[1]))
    q_max = max(_rate_bound(plant, limit, float(np.max(np.abs(dist)))), abs(x_init[1]))
    return _Problem(m, h, n, limit, times, targets, dist, x_init, q_max)


@dataclass(frozen=True)
class _Changes:
    """The setpoint changes and the time-optimal manoeuvre of each, from rest at the previous setpoint."""

    at: List[int]                          # first sample of each setpoint (at[0] = 0)
    starts: List[Tuple[float, float]]      # (pitch, rate) the manoeuvre starts from
    bang: List[Tuple[float, float]]        # (switch, arrival) times relative to the change; (0, 0) if unreachable


def _changes(p: _Problem) -> _Changes:
    targets = p.targets
    changes = [0] + [k for k in range(1, p.n) if targets[k] != targets[k - 1]]
    starts = [p.x_init] + [(float(targets[c - 1]), 0.0) for c in changes[1:]]
    bang: List[Tuple[float, float]] = []
    for c, x0 in zip(changes, starts):
        try:
            bang.append(_bang_bang(p.m, x0, float(targets[c]), p.limit))
        except ValueError:
            bang.append((0.0, 0.0))
    return _Changes(changes, starts, bang)


def _initial_guess(p: _Problem, ch: _Changes, w: _Window) -> np.ndarray:
    """Window torques of the holding torque with the bang-bang manoeuvre of every change inside."""
    h, limit = p.h, p.limit
    tgt, dst = p.targets[w.first:w.stop], p.dist[w.first:w.stop - 1]
    u_init = np.array([_hold_torque(p.m, tgt[i], dst[i]) for i in range(len(dst))])
    for j in w.changes:
        c, (ts, tf) = ch.at[j], ch.bang[j]
        sign = 1.0 if p.targets[c] >= ch.starts[j][0] else -1.0
        prof, cover = _zoh_profile((w.first - c) * h, h, len(dst), ts, tf, sign, limit)
        u_init = prof + (1.0 - cover) * u_init
    return np.clip(u_init, -limit, limit)


def _solve_manoeuvre(p: _Problem, ch: _Changes, w: _Window,
                     coarse: Optional[Tuple[np.ndarray, np.ndarray]]
                     ) -> Tuple[Manoeuvre, np.ndarray, np.ndarray, np.ndarray]:
    """One window's ISE and ITSE minima: (its Manoeuvre, the ISE- and ITSE-optimal torques the
    feasible sequence uses, the bang-bang initialization)."""
    m, h, limit, q_max = p.m, p.h, p.limit, p.q_max
    tgt, dst = p.targets[w.first:w.stop], p.dist[w.first:w.stop - 1]
    x0 = p.x_init if w.start_state == "initial" else (float(p.targets[w.first - 1]), 0.0)
    u_init = _initial_guess(p, ch, w)
    w_ise = np.full(len(tgt), h)
    w_itse = h * p.times[w.first:w.stop]
    c_bang = _window_cost(m, x0, u_init, dst, tgt, w_ise)[0]
    free = w.start_state == "free"
    g_ise = u_init if coarse is None else coarse[0][w.first:w.stop - 1]
    c_ise, u_ise, x_ise, it, kkt = _solve_window(m, free, x0, g_ise, dst, tgt, w_ise, limit, q_max)
    c_itse, u_itse, x_itse, _, _ = _solve_window(m, free, x_ise, u_ise, dst, tgt, w_itse, limit, q_max)
    if free:
        # The feasible sequence reaches the window at rest: its torques are the fixed-start
        # optimum (the free-start one may sit at another start state of (nearly) equal cost).
        u_ise = _solve_window(m, False, x0, u_ise, dst, tgt, w_ise, limit, q_max)[1]
        u_itse = _solve_window(m, False, x0, u_itse, dst, tgt, w_itse, limit, q_max)[1]
    ts, tf = ch.bang[w.changes[-1]]
    c_last = ch.at[w.changes[-1]] * h
    man = Manoeuvre(start=w.first * h, stop=w.stop * h, theta_from=x_ise[0], theta_to=float(tgt[-1]),
                    start_state=w.start_state, ise=c_ise, itse=c_itse, bang_bang_switch=c_last + ts,
                    bang_bang_arrival=c_last + tf, bang_bang_ise=c_bang, iterations=it, kkt=kkt)
    return man, u_ise, u_itse, u_init


# --------------------------------------------------------------------------- public API

@lru_cache(maxsize=64)
def actuator_floor(scenario: Scenario, plant: PlantParams = PlantParams(), preview: bool = False) -> Floor:
    """The actuator floor of ``scenario``: minimum ISE and ITSE of the pitch-only problem.

    ``preview=False`` (default): setpoint changes are not known in advance (the vehicle is at
    rest at the previous setpoint when a change becomes visible); ``preview=True``: the
    unrestricted whole-horizon minimum. See the module docstring for the problem, the
    assumptions and why the result is a lower bound. Deterministic; cached on the arguments.
    """
    _check_pitch_only(scenario)
    plant.validate()
    p = _problem(scenario, plant)
    h, limit = p.h, p.limit
    ch = _changes(p)
    lengths = [int(math.ceil((tf + SETTLE) / h)) for _, tf in ch.bang]
    ahead = [int(math.ceil((0.5 * tf + SETTLE) / h)) for _, tf in ch.bang]
    windows = _windows(ch.at, lengths, ahead, p.n, preview)
    coarse = _coarse_guess(scenario, plant, preview)
    solved = [_solve_manoeuvre(p, ch, w, coarse) for w in windows]
    manoeuvres = [s[0] for s in solved]
    ise_lb = itse_lb = 0.0
    for man in manoeuvres:
        ise_lb += man.ise
        itse_lb += man.itse

    def feasible(k: int) -> Tuple[float, float, float, np.ndarray]:
        return _feasible_cost(p.m, p.x_init, windows, [s[k] for s in solved], p.targets, p.dist, limit)

    ise_up, _, e_max, seq = feasible(1)
    _, itse_up, e_max2, seq_itse = feasible(2)
    bang_ise = feasible(3)[0]
    if max(e_max, e_max2) >= math.pi:
        raise RuntimeError("actuator floor: the pitch-only optimum is more than pi from the setpoint "
                           "(the long way round); the bound assumes the short way")
    d0 = float(p.targets[0]) - p.x_init[0]
    e0 = abs((d0 + math.pi) % (2.0 * math.pi) - math.pi)
    return Floor(ise=ise_lb, itse=itse_lb, method=_method(preview), preview=preview,
                 ise_trapezoid=max(0.0, ise_lb - 0.5 * h * e0 * e0), itse_trapezoid=itse_lb,
                 ise_upper=ise_up, itse_upper=itse_up, bang_bang_ise=bang_ise, step=h,
                 torque_limit=limit, manoeuvres=tuple(manoeuvres), torque=tuple(seq.tolist()),
                 torque_itse=tuple(seq_itse.tolist()))


def floor_ratio(ise: float, floor: Floor, rule: str = "rectangle") -> float:
    """``ise / floor``: how many times the actuator floor a controller's ISE is (>= 1 up to tolerance).

    ``rule`` names the quadrature ``ise`` was measured with: "rectangle" (the floor's own,
    default) or "trapezoid" (``runner.study.metrics``). inf when the floor is 0 and ``ise`` > 0.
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
