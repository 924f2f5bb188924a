"""REMUS100 attitude plant of the paper (docs/model.md, "The plant").

State: attitude as a unit quaternion (the double cover of SO(3): no Euler angles, theta = 90 deg
is an ordinary point), body rates omega = (p, q, r) and NED position. Surge speed is held at u0;
only pitch and yaw torques are actuated. Roll is either ``locked`` (p = 0, the paper's
vertical-plane simulation) or ``free`` (roll obeys its own moment row).

Integration: classic RK4 on (quaternion, rates, position) with the quaternion renormalized after
every internal step. ``tests/test_independent_plant.py`` holds the default sub-step
(``PlantParams.max_internal_step``) to 1e-6 rad of attitude against DOP853 on an independent
matrix-form model, and ``tests/test_plant.py`` checks the fourth order of convergence.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Sequence, Tuple

from . import so3
from .signals import (POSITIVE, RATE_SIGNALS, ROTATION_SIGNALS, Signal, check_finite, check_range, param,
                      reduce_fields)
from .so3 import Mat3, Quat, Vec3

ROLL_MODES = ("locked", "free")
#: The plant models of ``PlantParams.model``: the paper's attitude plant (this module) and the
#: 6-DOF REMUS100 of Prestero (2001) (``auvtf.plant6dof``, docs/plant6dof.md).
PLANT_MODELS = ("attitude", "6dof")


@dataclass(frozen=True)
class PlantParams:
    """Physical and numerical parameters of the REMUS100 attitude plant.

    Inertias include added mass: ``Jx = Ixx - K_pdot``, ``Jy = Jz = Iyy - M_qdot``.
    Moment coefficients follow Prestero's REMUS model as printed in the paper's appendix.
    """

    def __reduce__(self) -> Tuple[Any, ...]:
        return reduce_fields(self)

    Jx: float = param(0.177 + 0.0704, "kg.m2", "roll inertia including added mass (Ixx - K_pdot)", bounds=POSITIVE)
    Jy: float = param(3.45 + 4.88, "kg.m2", "pitch inertia including added mass (Iyy - M_qdot)", bounds=POSITIVE)
    Jz: float = param(3.45 + 4.88, "kg.m2", "yaw inertia including added mass (Izz - N_rdot)", bounds=POSITIVE)
    u0: float = param(1.5, "m/s", "surge speed, held constant")
    zgW: float = param(3.0, "N.m", "restoring moment coefficient z_g W (z_g = 0.01 m, W = 300 N)")
    K_pp: float = param(-0.13, "N.m.s2", "roll quadratic damping K_p|p|")
    M_qq: float = param(-188.0, "N.m.s2", "pitch quadratic damping M_q|q|")
    N_rr: float = param(-94.0, "N.m.s2", "yaw quadratic damping N_r|r|")
    M_uq: float = param(-2.0, "N.s", "pitch linear damping per unit surge speed M_uq")
    N_ur: float = param(-2.0, "N.s", "yaw linear damping per unit surge speed N_ur")
    rigid_coriolis: float = param(3.3, "kg.m2", "rigid-body p-r / p-q coupling (Izz - Ixx)")
    M_rp: float = param(4.86, "kg.m2", "added-mass p-r / p-q coupling M_rp")
    roll_mode: str = param("locked", "", "roll degree of freedom: 'locked' (p = 0, paper) or 'free'",
                           choices=ROLL_MODES)
    max_internal_step: float = param(0.02, "s", "largest RK4 sub-step inside one communication step", bounds=POSITIVE)
    model: str = param("attitude", "", "plant model: 'attitude' (the paper's, surge held, no sway or heave) or "
                       "'6dof' (Prestero's REMUS100, docs/plant6dof.md)", choices=PLANT_MODELS)

    def validate(self) -> None:
        """Raise ValueError naming the first parameter that makes the model meaningless."""
        check_finite(self)
        for name in ("Jx", "Jy", "Jz", "max_internal_step"):
            check_range(name, getattr(self, name), 0.0)
        if self.roll_mode not in ROLL_MODES:
            raise ValueError(f"invalid parameter roll_mode = {self.roll_mode!r}: must be one of {ROLL_MODES}")
        if self.model not in PLANT_MODELS:
            raise ValueError(f"invalid parameter model = {self.model!r}: must be one of {PLANT_MODELS}")


def hydro_moments(params: PlantParams, omega: Vec3, gravity_body: Vec3) -> Vec3:
    """Moments (N m) on the body without control and disturbance torques.

    Coriolis coupling, linear and quadratic damping and the restoring moment
    ``M_g = zgW (e3 x R^T e3)``, with ``gravity_body = R^T e3 = (R31, R32, R33)``. This is the
    plant's nominal model, also used by the model-based comparison controller.
    """
    p, q, r = omega
    gx, gy, _ = gravity_body
    c = params.rigid_coriolis + params.M_rp
    u0 = params.u0
    return (
        params.K_pp * p * abs(p) - params.zgW * gy,
        c * p * r + params.M_qq * q * abs(q) + params.M_uq * u0 * q + params.zgW * gx,
        -c * p * q + params.N_rr * r * abs(r) + params.N_ur * u0 * r,
    )


@dataclass
class PlantState:
    """Attitude (unit quaternion, q0 >= 0 not enforced internally), body rates and NED position."""

    def __reduce__(self) -> Tuple[Any, ...]:
        return reduce_fields(self)

    quat: Quat = (1.0, 0.0, 0.0, 0.0)
    omega: Vec3 = (0.0, 0.0, 0.0)
    position: Vec3 = (0.0, 0.0, 0.0)

    @property
    def rotation(self) -> Mat3:
        return so3.matrix_from_quat(self.quat)


def initial_state(phi: float = 0.0, theta: float = 0.0, psi: float = 0.0,
                  omega: Vec3 = (0.0, 0.0, 0.0), position: Vec3 = (0.0, 0.0, 0.0),
                  roll_mode: str = "locked") -> PlantState:
    """A plant state from Z-Y-X Euler angles (a setpoint-style description of the start)."""
    q = so3.quat_from_matrix(so3.from_euler_zyx(phi, theta, psi))
    w = (0.0 if roll_mode == "locked" else omega[0], omega[1], omega[2])
    return PlantState(q, w, position)


RateFunction = Callable[..., Tuple[float, ...]]


def rate_function(params: PlantParams) -> RateFunction:
    """The plant's ODE right-hand side as a closure over the parameters.

    ``f(q0, q1, q2, q3, p, q, r, tau_x, tau_y, tau_z)`` returns the derivative of the 10-vector
    (q0..q3, p, q, r, x, y, z), with tau the total body torque (control plus disturbance). The
    moments are those of ``hydro_moments``, written out here because this is the plant's hot loop
    (a test checks the two against each other); with roll locked, p_dot = 0.
    """
    inv_jx, inv_jy, inv_jz = 1.0 / params.Jx, 1.0 / params.Jy, 1.0 / params.Jz
    u0, zgw = params.u0, params.zgW
    k_pp, m_qq, n_rr = params.K_pp, params.M_qq, params.N_rr
    m_q, n_r = params.M_uq * params.u0, params.N_ur * params.u0
    c = params.rigid_coriolis + params.M_rp
    locked = params.roll_mode == "locked"

    def f(q0: float, q1: float, q2: float, q3: float, p: float, q: float, r: float,
          tx: float, ty: float, tz: float) -> Tuple[float, ...]:
        gx = 2.0 * (q1 * q3 - q0 * q2)     # g = R^T e3, third row of R
        gy = 2.0 * (q2 * q3 + q0 * q1)
        dp = 0.0 if locked else (k_pp * p * abs(p) - zgw * gy + tx) * inv_jx
        return (
            0.5 * (-q1 * p - q2 * q - q3 * r),
            0.5 * (q0 * p + q2 * r - q3 * q),
            0.5 * (q0 * q - q1 * r + q3 * p),
            0.5 * (q0 * r + q1 * q - q2 * p),
            dp,
            (c * p * r + m_qq * q * abs(q) + m_q * q + zgw * gx + ty) * inv_jy,
            (-c * p * q + n_rr * r * abs(r) + n_r * r + tz) * inv_jz,
            u0 * (1.0 - 2.0 * (q2 * q2 + q3 * q3)),   # p_dot = R nu, nu = (u0, 0, 0)
            u0 * 2.0 * (q1 * q2 + q0 * q3),
            u0 * gx,
        )

    return f


def derivative(params: PlantParams, state: Sequence[float], tau: Vec3) -> Tuple[float, ...]:
    """Time derivative of the 10-vector (q0..q3, p, q, r, x, y, z) (for external integrators)."""
    return rate_function(params)(*state[:7], *tau)


def rk4_steps(f: RateFunction, y: Sequence[float], tau: Vec3, h: float, n: int) -> Tuple[float, ...]:
    """n classic Runge-Kutta 4 steps of size h, the quaternion renormalized after each.

    Unrolled on plain floats: this loop is most of the cost of a co-simulation step.
    """
    tx, ty, tz = tau
    hh, h6 = 0.5 * h, h / 6.0
    q0, q1, q2, q3, p, q, r, x, y_, z = y
    for _ in range(n):
        a = f(q0, q1, q2, q3, p, q, r, tx, ty, tz)
        b = f(q0 + hh * a[0], q1 + hh * a[1], q2 + hh * a[2], q3 + hh * a[3],
              p + hh * a[4], q + hh * a[5], r + hh * a[6], tx, ty, tz)
        c = f(q0 + hh * b[0], q1 + hh * b[1], q2 + hh * b[2], q3 + hh * b[3],
              p + hh * b[4], q + hh * b[5], r + hh * b[6], tx, ty, tz)
        d = f(q0 + h * c[0], q1 + h * c[1], q2 + h * c[2], q3 + h * c[3],
              p + h * c[4], q + h * c[5], r + h * c[6], tx, ty, tz)
        q0 += h6 * (a[0] + 2.0 * (b[0] + c[0]) + d[0])
        q1 += h6 * (a[1] + 2.0 * (b[1] + c[1]) + d[1])
        q2 += h6 * (a[2] + 2.0 * (b[2] + c[2]) + d[2])
        q3 += h6 * (a[3] + 2.0 * (b[3] + c[3]) + d[3])
        p += h6 * (a[4] + 2.0 * (b[4] + c[4]) + d[4])
        q += h6 * (a[5] + 2.0 * (b[5] + c[5]) + d[5])
        r += h6 * (a[6] + 2.0 * (b[6] + c[6]) + d[6])
        x += h6 * (a[7] + 2.0 * (b[7] + c[7]) + d[7])
        y_ += h6 * (a[8] + 2.0 * (b[8] + c[8]) + d[8])
        z += h6 * (a[9] + 2.0 * (b[9] + c[9]) + d[9])
        s = 1.0 / math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
        q0, q1, q2, q3 = q0 * s, q1 * s, q2 * s, q3 * s
    return (q0, q1, q2, q3, p, q, r, x, y_, z)


def rk4_any(f: RateFunction, y: Sequence[float], tau: Vec3, h: float, n: int) -> Tuple[float, ...]:
    """n classic Runge-Kutta 4 steps of size h, the quaternion (entries 0..3) renormalized after each:
    the definition the written-out steppers (``rk4_steps``, ``locked_roll_rk4``,
    ``auvtf.plant6dof``) are held to, bit for bit, by the tests.

    For any state whose last three entries are the NED position, which the rates do not read:
    ``f(*y[:-3], tau_x, tau_y, tau_z)`` returns the derivative of the whole state (the attitude
    plant's 10-vector, the 6-DOF plant's 13-vector). Each stage is ``y_i + c k_i`` and the update
    ``y_i + h/6 (a_i + 2 (b_i + c_i) + d_i)``, entry by entry.
    """
    tx, ty, tz = tau
    hh, h6 = 0.5 * h, h / 6.0
    y = tuple(y)
    k = len(y) - 3
    sqrt = math.sqrt
    for _ in range(n):
        a = f(*y[:k], tx, ty, tz)
        b = f(*[yi + hh * ai for yi, ai in zip(y[:k], a)], tx, ty, tz)
        c = f(*[yi + hh * bi for yi, bi in zip(y[:k], b)], tx, ty, tz)
        d = f(*[yi + h * ci for yi, ci in zip(y[:k], c)], tx, ty, tz)
        y = [yi + h6 * (ai + 2.0 * (bi + ci) + di) for yi, ai, bi, ci, di in zip(y, a, b, c, d)]
        q0, q1, q2, q3 = y[0], y[1], y[2], y[3]
        s = 1.0 / sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
        y[0:4] = q0 * s, q1 * s, q2 * s, q3 * s
        y = tuple(y)
    return y


def locked_roll_rk4(params: PlantParams) -> Callable[[Sequence[float], Vec3, float, int], Tuple[float, ...]]:
    """``rk4_steps(rate_function(params), ...)`` for roll locked (p = 0), written out in one loop.

    The paper's vertical-plane plant has p = 0 always, so every p term of the rates vanishes and
    the four stage evaluations can be inlined without the function calls and 10-tuples of the
    general path (``benchmarks/bench_suite.py`` measures the plant's cost). Each remaining expression is the general
    one's, term for term and in the same order, so the results are the same floats; a test
    (``test_locked_roll_rk4_is_the_general_rk4``) holds the two paths to bit equality. The
    ``p`` entry of the state passes through (it is 0.0).
    """
    if params.roll_mode != "locked":
        raise ValueError("locked_roll_rk4 needs roll_mode = 'locked'")
    inv_jy, inv_jz = 1.0 / params.Jy, 1.0 / params.Jz
    u0, zgw = params.u0, params.zgW
    m_qq, n_rr = params.M_qq, params.N_rr
    m_q, n_r = params.M_uq * params.u0, params.N_ur * params.u0
    sqrt = math.sqrt

    def steps(y: Sequence[float], tau: Vec3, h: float, n: int) -> Tuple[float, ...]:
        _, ty, tz = tau                     # the roll torque cannot move a locked roll
        hh, h6 = 0.5 * h, h / 6.0
        q0, q1, q2, q3, p, q, r, x, y_, z = y
        for _ in range(n):
            # Stage a at (q0..q3, q, r); gx = 2 (q1 q3 - q0 q2) is R^T e3's x (gravity moment).
            gx = 2.0 * (q1 * q3 - q0 * q2)
            a0 = 0.5 * (-q2 * q - q3 * r)
            a1 = 0.5 * (q2 * r - q3 * q)
            a2 = 0.5 * (q0 * q - q1 * r)
            a3 = 0.5 * (q0 * r + q1 * q)
            a5 = (m_qq * q * abs(q) + m_q * q + zgw * gx + ty) * inv_jy
            a6 = (n_rr * r * abs(r) + n_r * r + tz) * inv_jz
            a7 = u0 * (1.0 - 2.0 * (q2 * q2 + q3 * q3))
            a8 = u0 * 2.0 * (q1 * q2 + q0 * q3)
            a9 = u0 * gx
            # Stage b at y + h/2 a.
            s0, s1, s2, s3 = q0 + hh * a0, q1 + hh * a1, q2 + hh * a2, q3 + hh * a3
            sq, sr = q + hh * a5, r + hh * a6
            gx = 2.0 * (s1 * s3 - s0 * s2)
            b0 = 0.5 * (-s2 * sq - s3 * sr)
            b1 = 0.5 * (s2 * sr - s3 * sq)
            b2 = 0.5 * (s0 * sq - s1 * sr)
            b3 = 0.5 * (s0 * sr + s1 * sq)
            b5 = (m_qq * sq * abs(sq) + m_q * sq + zgw * gx + ty) * inv_jy
            b6 = (n_rr * sr * abs(sr) + n_r * sr + tz) * inv_jz
            b7 = u0 * (1.0 - 2.0 * (s2 * s2 + s3 * s3))
            b8 = u0 * 2.0 * (s1 * s2 + s0 * s3)
            b9 = u0 * gx
            # Stage c at y + h/2 b.
            s0, s1, s2, s3 = q0 + hh * b0, q1 + hh * b1, q2 + hh * b2, q3 + hh * b3
            sq, sr = q + hh * b5, r + hh * b6
            gx = 2.0 * (s1 * s3 - s0 * s2)
            c0 = 0.5 * (-s2 * sq - s3 * sr)
            c1 = 0.5 * (s2 * sr - s3 * sq)
            c2 = 0.5 * (s0 * sq - s1 * sr)
            c3 = 0.5 * (s0 * sr + s1 * sq)
            c5 = (m_qq * sq * abs(sq) + m_q * sq + zgw * gx + ty) * inv_jy
            c6 = (n_rr * sr * abs(sr) + n_r * sr + tz) * inv_jz
            c7 = u0 * (1.0 - 2.0 * (s2 * s2 + s3 * s3))
            c8 = u0 * 2.0 * (s1 * s2 + s0 * s3)
            c9 = u0 * gx
            # Stage d at y + h c.
            s0, s1, s2, s3 = q0 + h * c0, q1 + h * c1, q2 + h * c2, q3 + h * c3
            sq, sr = q + h * c5, r + h * c6
            gx = 2.0 * (s1 * s3 - s0 * s2)
            d0 = 0.5 * (-s2 * sq - s3 * sr)
            d1 = 0.5 * (s2 * sr - s3 * sq)
            d2 = 0.5 * (s0 * sq - s1 * sr)
            d3 = 0.5 * (s0 * sr + s1 * sq)
            d5 = (m_qq * sq * abs(sq) + m_q * sq + zgw * gx + ty) * inv_jy
            d6 = (n_rr * sr * abs(sr) + n_r * sr + tz) * inv_jz
            d7 = u0 * (1.0 - 2.0 * (s2 * s2 + s3 * s3))
            d8 = u0 * 2.0 * (s1 * s2 + s0 * s3)
            d9 = u0 * gx
            q0 += h6 * (a0 + 2.0 * (b0 + c0) + d0)
            q1 += h6 * (a1 + 2.0 * (b1 + c1) + d1)
            q2 += h6 * (a2 + 2.0 * (b2 + c2) + d2)
            q3 += h6 * (a3 + 2.0 * (b3 + c3) + d3)
            q += h6 * (a5 + 2.0 * (b5 + c5) + d5)
            r += h6 * (a6 + 2.0 * (b6 + c6) + d6)
            x += h6 * (a7 + 2.0 * (b7 + c7) + d7)
            y_ += h6 * (a8 + 2.0 * (b8 + c8) + d8)
            z += h6 * (a9 + 2.0 * (b9 + c9) + d9)
            s = 1.0 / sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
            q0, q1, q2, q3 = q0 * s, q1 * s, q2 * s, q3 * s
        return (q0, q1, q2, q3, p, q, r, x, y_, z)

    return steps


#: Most RK4 sub-steps one interval may take: bounds the plant FMU's communication step (h <=
#: MAX_INTERNAL_STEPS * max_internal_step, 2000 s by default) and what the delay predictor integrates.
MAX_INTERNAL_STEPS = 100_000


def internal_steps(h: float, max_internal_step: float) -> int:
    """Number of equal RK4 sub-steps for a communication step h (none longer than the maximum)."""
    return max(1, math.ceil(h / max_internal_step - 1e-9))


Stepper = Callable[[Sequence[float], float, Tuple[float, float], Vec3], Tuple[float, ...]]


def stepper(params: PlantParams) -> Stepper:
    """The plant's communication step as a pure function ``step(y, h, tau_control, tau_disturbance)``.

    It returns the 10-vector after h with the control (pitch, yaw) and disturbance (roll, pitch,
    yaw) torques held: what ``Remus100Attitude.step`` does, without the object, so that a model of
    the plant (the controllers' delay predictor) can integrate states of its own.
    """
    if params.roll_mode == "locked":
        rk4 = locked_roll_rk4(params)
    else:
        rates = rate_function(params)
        rk4 = lambda y, tau, h, n: rk4_steps(rates, y, tau, h, n)  # noqa: E731
    return held_torque_stepper(rk4, params.max_internal_step)


def held_torque_stepper(rk4: Callable[[Sequence[float], Vec3, float, int], Tuple[float, ...]],
                        max_step: float) -> Stepper:
    """``step(y, h, tau_control, tau_disturbance)``: the torques (roll disturbance; pitch and yaw
    control plus disturbance) held over h, integrated by ``rk4(y, tau, h / n, n)`` in n equal
    sub-steps of at most ``max_step`` (both plant models)."""
    def step(y: Sequence[float], h: float, tau_control: Tuple[float, float],
             tau_disturbance: Vec3) -> Tuple[float, ...]:
        tau = (tau_disturbance[0], tau_control[0] + tau_disturbance[1], tau_control[1] + tau_disturbance[2])
        n = internal_steps(h, max_step)
        return rk4(y, tau, h / n, n)

    return step


class Remus100Attitude:
    """The plant as a stepping model: hold the torques over [t, t + h] and integrate.

    >>> plant = Remus100Attitude(PlantParams(), initial_state())
    >>> plant.step(0.1, tau_control=(1.0, 0.0), tau_disturbance=(0.0, 0.0, 0.0))
    """

    def __init__(self, params: PlantParams, state: PlantState) -> None:
        params.validate()
        self.params = params
        self._advance = stepper(params)
        self.state = state

    @property
    def state(self) -> PlantState:
        y = self._y
        return PlantState(y[0:4], y[4:7], y[7:10])  # type: ignore[arg-type]

    @state.setter
    def state(self, value: PlantState) -> None:
        """Set the state; with roll locked the roll rate is taken as 0 (p = 0 by definition)."""
        omega = tuple(value.omega)
        if self.params.roll_mode == "locked":
            omega = (0.0, omega[1], omega[2])
        self._y: Tuple[float, ...] = tuple(value.quat) + omega + tuple(value.position)

    @property
    def vector(self) -> Tuple[float, ...]:
        """The integrated 10-vector (q0..q3, p, q, r, x, y, z) as stored: the complete state."""
        return self._y

    @vector.setter
    def vector(self, y: Sequence[float]) -> None:
        """Set the 10-vector; with roll locked p is taken as 0, as the ``state`` setter does."""
        if len(y) != 10:
            raise ValueError(f"plant state vector must have 10 entries, got {len(y)}")
        y = tuple(y)
        if self.params.roll_mode == "locked":
            y = y[:4] + (0.0,) + y[5:]
        self._y = y

    def internal_steps(self, h: float) -> int:
        """Number of equal RK4 sub-steps used for a communication step h."""
        return internal_steps(h, self.params.max_internal_step)

    def step(self, h: float, tau_control: Tuple[float, float], tau_disturbance: Vec3) -> None:
        """Advance by h with control (pitch, yaw) and disturbance (roll, pitch, yaw) torques held."""
        self._y = self._advance(self._y, h, tau_control, tau_disturbance)

    def output_values(self) -> Tuple[float, ...]:
        """The values of ``OUTPUTS``, in order: rotation, quaternion with q0 >= 0, rates, ...

        The FMU's hot path; ``outputs()`` is the same sample as named fields.
        """
        q0, q1, q2, q3, p, q, r, x, y, z = self._y
        return contract_values(q0, q1, q2, q3, p, q, r, x, y, z, self.params.u0)

    def fmu_output_values(self) -> Tuple[float, ...]:
        """The values of ``FMU_OUTPUTS``: ``output_values()`` and the body velocity (v, w) = 0."""
        return self.output_values() + (0.0, 0.0)

    def outputs(self) -> "PlantOutputs":
        """The measured signals of the contract as named fields."""
        return PlantOutputs.of(self.output_values())


def contract_values(q0: float, q1: float, q2: float, q3: float, p: float, q: float, r: float,
                    x: float, y: float, z: float, u: float) -> Tuple[float, ...]:
    """The values of ``OUTPUTS`` from a plant state (both plant models): the rotation, the
    quaternion with its sign chosen so that q0 >= 0, the body rates, the Z-Y-X Euler angles, the
    NED position and the surge speed u."""
    if q0 < 0.0:
        q0, q1, q2, q3 = -q0, -q1, -q2, -q3
    rot = so3.matrix_from_quat((q0, q1, q2, q3))
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = rot
    phi, theta, psi = so3.euler_zyx(rot)
    return (r00, r01, r02, r10, r11, r12, r20, r21, r22, q0, q1, q2, q3, p, q, r, phi, theta, psi,
            x, y, z, u)


@dataclass(frozen=True)
class PlantOutputs:
    """One sample of the plant's measured signals."""

    def __reduce__(self) -> Tuple[Any, ...]:
        return reduce_fields(self)

    rotation: Mat3
    quat: Quat
    omega: Vec3
    euler: Vec3
    position: Vec3
    u: float

    @classmethod
    def of(cls, v: Sequence[float]) -> "PlantOutputs":
        """The named fields of the values of ``OUTPUTS``."""
        return cls((tuple(v[0:3]), tuple(v[3:6]), tuple(v[6:9])), tuple(v[9:13]), tuple(v[13:16]),  # type: ignore[arg-type]
                   tuple(v[16:19]), tuple(v[19:22]), v[22])  # type: ignore[arg-type]

    def values(self) -> Tuple[float, ...]:
        """The values of ``OUTPUTS``, in order."""
        r = self.rotation
        return r[0] + r[1] + r[2] + self.quat + self.omega + self.euler + self.position + (self.u,)


INPUTS: Tuple[Signal, ...] = (
    Signal("tau_y", "N.m", "applied pitch control torque, held over the step"),
    Signal("tau_z", "N.m", "applied yaw control torque, held over the step"),
    Signal("tau_d_x", "N.m", "disturbance torque about body x (roll), held over the step"),
    Signal("tau_d_y", "N.m", "disturbance torque about body y (pitch), held over the step"),
    Signal("tau_d_z", "N.m", "disturbance torque about body z (yaw), held over the step"),
)

OUTPUTS: Tuple[Signal, ...] = ROTATION_SIGNALS + (
    Signal("q0", "1", "attitude unit quaternion, scalar part (q0 >= 0)"),
    Signal("q1", "1", "attitude unit quaternion, x part"),
    Signal("q2", "1", "attitude unit quaternion, y part"),
    Signal("q3", "1", "attitude unit quaternion, z part"),
) + RATE_SIGNALS + (
    Signal("phi", "rad", "roll, Z-Y-X Euler angle (display only; 0 at gimbal lock)"),
    Signal("theta", "rad", "pitch, Z-Y-X Euler angle (display only)"),
    Signal("psi", "rad", "yaw, Z-Y-X Euler angle (display only; carries the heading at gimbal lock)"),
    Signal("x", "m", "position north (NED)"),
    Signal("y", "m", "position east (NED)"),
    Signal("z", "m", "position down (NED)"),
    Signal("u", "m/s", "surge speed"),
)

#: The plant FMU's outputs: the contract's (``OUTPUTS``, what the runner records and the
#: controllers read) and the rest of the body velocity, for hosts with a full vehicle model.
FMU_OUTPUTS: Tuple[Signal, ...] = OUTPUTS + (
    Signal("v", "m/s", "sway speed (body y velocity; 0 in the attitude model)"),
    Signal("w", "m/s", "heave speed (body z velocity; 0 in the attitude model)"),
)
