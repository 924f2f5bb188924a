"""The 6-DOF REMUS100 of Prestero (2001): surge, sway, heave, roll, pitch and yaw free (docs/plant6dof.md).

State: the 13-vector (q0..q3, u, v, w, p, q, r, x, y, z): attitude as a unit quaternion (as in
``auvtf.plant``: theta = 90 deg is an ordinary point), body velocity nu = (u, v, w, p, q, r) and
NED position. Forces and moments are Prestero's (his eqs. 3.x with the coefficients of his
tables): rigid body with the centre of gravity z_g below the origin (the centre of buoyancy),
added mass with its Coriolis terms (the Munk moments among them), body and fin lift, cross-flow
and axial drag, hydrostatics. The inputs are the attitude plant's: pitch and yaw control torques
and the three disturbance torques; surge is driven by an internal speed loop (thrust = the axial
drag at u0 plus ``speed_gain (u0 - u)``), so straight flight at u0 is an equilibrium.

Integration: classic RK4 with the quaternion renormalized after every sub-step, the sub-step and
the communication step as in ``auvtf.plant`` (``SixDofParams.max_internal_step_6dof``, 0.01 s).
``tests/test_plant6dof.py`` holds it to an independent matrix-form model integrated by DOP853.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence, Tuple

from . import so3
from .plant import PlantParams, contract_values, internal_steps
from .signals import NONNEGATIVE, POSITIVE, Bounds, check_finite, check_range, param
from .so3 import Mat3, Vec3

#: Acceleration of gravity (m/s2): W = m g.
GRAVITY = 9.81
NEGATIVE = Bounds(high=0.0)
#: The fields of ``PlantParams`` that the 6-DOF model reads too, with the same meaning
#: (``SixDofParams``); of the others, ``model`` chooses the model and the rest are the attitude
#: model's alone (docs/plant6dof.md, "Coefficients").
SHARED_PARAMETERS = ("u0", "K_pp", "M_qq", "N_rr", "M_uq", "N_ur")


@dataclass(frozen=True)
class SixDofParams:
    """Coefficients of the 6-DOF model that the attitude model does not have (Prestero 2001).

    Shared with ``PlantParams`` (same meaning in both models): ``u0`` (here the speed loop's
    setpoint), the rate drags ``K_pp``, ``M_qq``, ``N_rr`` and the combined ``M_uq``, ``N_ur``. Added-mass derivatives are negative (``X_udot`` = -A11); each sum named
    in a description is Prestero's combined coefficient (added-mass part + lift).
    """

    m: float = param(30.48, "kg", "6dof: vehicle mass (W = m g, g = 9.81)", bounds=POSITIVE)
    z_g: float = param(0.0196, "m", "6dof: centre of gravity below the centre of buoyancy (the origin)")
    buoyancy_excess: float = param(0.0, "N", "6dof: B - W (0: neutrally buoyant)")
    Ixx: float = param(0.177, "kg.m2", "6dof: rigid-body roll inertia about the origin", bounds=POSITIVE)
    Iyy: float = param(3.45, "kg.m2", "6dof: rigid-body pitch inertia about the origin", bounds=POSITIVE)
    Izz: float = param(3.45, "kg.m2", "6dof: rigid-body yaw inertia about the origin", bounds=POSITIVE)
    X_udot: float = param(-0.93, "kg", "6dof: surge added mass", bounds=NEGATIVE)
    Y_vdot: float = param(-35.5, "kg", "6dof: sway added mass", bounds=NEGATIVE)
    Z_wdot: float = param(-35.5, "kg", "6dof: heave added mass", bounds=NEGATIVE)
    K_pdot: float = param(-0.0704, "kg.m2", "6dof: roll added inertia", bounds=NEGATIVE)
    M_qdot: float = param(-4.88, "kg.m2", "6dof: pitch added inertia", bounds=NEGATIVE)
    N_rdot: float = param(-4.88, "kg.m2", "6dof: yaw added inertia", bounds=NEGATIVE)
    Y_rdot: float = param(1.93, "kg.m", "6dof: sway-yaw added mass (= N_vdot)")
    Z_qdot: float = param(-1.93, "kg.m", "6dof: heave-pitch added mass (= M_wdot)")
    X_uu: float = param(-1.62, "kg/m", "6dof: axial drag X_u|u|", bounds=Bounds(high=0.0, high_open=False))
    Y_vv: float = param(-131.0, "kg/m", "6dof: sway cross-flow drag Y_v|v|", bounds=Bounds(high=0.0, high_open=False))
    Z_ww: float = param(-131.0, "kg/m", "6dof: heave cross-flow drag Z_w|w|", bounds=Bounds(high=0.0, high_open=False))
    Y_rr: float = param(0.632, "kg.m", "6dof: cross-flow drag Y_r|r|")
    Z_qq: float = param(-0.632, "kg.m", "6dof: cross-flow drag Z_q|q|")
    M_ww: float = param(3.18, "kg", "6dof: cross-flow drag M_w|w|")
    N_vv: float = param(-3.18, "kg", "6dof: cross-flow drag N_v|v|")
    Y_uv: float = param(-28.6, "kg/m", "6dof: body and fin lift Y_uv")
    Z_uw: float = param(-28.6, "kg/m", "6dof: body and fin lift Z_uw")
    Y_ur: float = param(5.22, "kg", "6dof: Y_ur = added mass X_udot + fin lift")
    Z_uq: float = param(-5.22, "kg", "6dof: Z_uq = added mass -X_udot + fin lift")
    M_uw: float = param(24.0, "kg", "6dof: M_uw = Munk moment -(Z_wdot - X_udot) + body and fin lift")
    N_uv: float = param(-24.0, "kg", "6dof: N_uv = Munk moment -(X_udot - Y_vdot) + body and fin lift")
    max_internal_step_6dof: float = param(0.01, "s", "6dof: largest RK4 sub-step inside one communication step",
                                          bounds=POSITIVE)
    speed_gain: float = param(10.0, "N.s/m", "6dof: surge speed loop, thrust = -X_uu u0|u0| + speed_gain (u0 - u)",
                              bounds=NONNEGATIVE)

    def validate(self) -> None:
        """Raise ValueError naming the first unphysical coefficient: a mass, inertia or
        added-mass sign, or a mass matrix that is not positive definite."""
        check_finite(self)
        for name in ("m", "Ixx", "Iyy", "Izz"):
            check_range(name, getattr(self, name), 0.0)
        for name in ("X_udot", "Y_vdot", "Z_wdot", "K_pdot", "M_qdot", "N_rdot"):
            check_range(name, getattr(self, name), -math.inf, 0.0)
        for name in ("X_uu", "Y_vv", "Z_ww"):
            check_range(name, getattr(self, name), -math.inf, 0.0, high_open=False)
        check_range("speed_gain", self.speed_gain, 0.0, low_open=False)
        check_range("max_internal_step_6dof", self.max_internal_step_6dof, 0.0)
        for label, block in zip(("(u, w, q)", "(v, p, r)"), mass_blocks(self)):
            if not positive_definite(block):
                raise ValueError(f"invalid 6dof coefficients: the mass matrix block of {label} {block} "
                                 "is not positive definite")


def mass_blocks(six: SixDofParams) -> Tuple[Mat3, Mat3]:
    """M = M_RB + M_A as its two coupled 3x3 blocks: (u, w, q) and (v, p, r) (nothing couples the two)."""
    mzg = six.m * six.z_g
    uwq = ((six.m - six.X_udot, 0.0, mzg),
           (0.0, six.m - six.Z_wdot, -six.Z_qdot),
           (mzg, -six.Z_qdot, six.Iyy - six.M_qdot))
    vpr = ((six.m - six.Y_vdot, -mzg, -six.Y_rdot),
           (-mzg, six.Ixx - six.K_pdot, 0.0),
           (-six.Y_rdot, 0.0, six.Izz - six.N_rdot))
    return uwq, vpr


def positive_definite(a: Mat3) -> bool:
    """Sylvester's criterion for a symmetric 3x3 matrix: all leading minors positive."""
    return a[0][0] > 0.0 and a[0][0] * a[1][1] - a[0][1] * a[1][0] > 0.0 and so3.det3(a) > 0.0


def inverse3(a: Mat3) -> Mat3:
    """The inverse of a 3x3 matrix, column by column (``so3.solve3``); set-up only."""
    cols = [so3.solve3(a, e) for e in ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))]
    return tuple(tuple(cols[j][i] for j in range(3)) for i in range(3))  # type: ignore[return-value]


def roll_period(six: SixDofParams) -> float:
    """Small-amplitude roll period at theta = 0 and rest, 2 pi sqrt(J_x' / (z_g W)): J_x' is the
    roll inertia with sway free, the Schur complement (Ixx - K_pdot) - (m z_g)^2 / (m - Y_vdot)."""
    jx = six.Ixx - six.K_pdot - (six.m * six.z_g) ** 2 / (six.m - six.Y_vdot)
    return 2.0 * math.pi * math.sqrt(jx / (six.z_g * six.m * GRAVITY))


RateFunction = Callable[..., Tuple[float, ...]]


def rate_function(params: PlantParams, six: SixDofParams) -> RateFunction:
    """The ODE right-hand side ``f(q0, q1, q2, q3, u, v, w, p, q, r, tau_x, tau_y, tau_z)``:
    the derivative of the 13-vector, tau the total body torque (control plus disturbance).

    Prestero's equations with every term on the right, then M nu_dot = F solved with the
    inverted blocks of ``mass_blocks``. The added-mass Coriolis terms that are not part of a
    combined coefficient are Prestero's expressions of the added masses (X_wq = Z_wdot, ...).
    """
    m, mzg = six.m, six.m * six.z_g
    weight = six.m * GRAVITY
    zgw, dfw = six.z_g * weight, -six.buoyancy_excess        # moment z_g W; force W - B
    xud, yvd, zwd, kpd, mqd, nrd, yrd, zqd = (six.X_udot, six.Y_vdot, six.Z_wdot, six.K_pdot,
                                              six.M_qdot, six.N_rdot, six.Y_rdot, six.Z_qdot)
    x_uu, y_vv, z_ww, y_rr, z_qq, m_ww, n_vv = six.X_uu, six.Y_vv, six.Z_ww, six.Y_rr, six.Z_qq, six.M_ww, six.N_vv
    k_pp, m_qq, n_rr = params.K_pp, params.M_qq, params.N_rr
    y_uv, z_uw, y_ur, z_uq, m_uw, n_uv = six.Y_uv, six.Z_uw, six.Y_ur, six.Z_uq, six.M_uw, six.N_uv
    m_uq, n_ur = params.M_uq, params.N_ur
    # Added-mass Coriolis terms (Prestero's expressions; C_A of the added masses).
    x_wq, x_qq, x_vr, x_rr = zwd, zqd, -yvd, -yrd
    y_wp, y_pq, z_vp, z_rp = -zwd, -zqd, yvd, yrd
    m_vp, m_rp, n_wp, n_pq = -yrd, kpd - nrd, zqd, -(kpd - mqd)
    k_vw, k_vq = zwd - yvd, yrd + zqd                         # 0 for an axisymmetric hull (Prestero's)
    izy, ixz, iyx = six.Izz - six.Iyy, six.Ixx - six.Izz, six.Iyy - six.Ixx
    u0, k_u = params.u0, six.speed_gain
    thrust0 = -x_uu * u0 * abs(u0)
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = inverse3(mass_blocks(six)[0])
    (b00, b01, b02), (b10, b11, b12), (b20, b21, b22) = inverse3(mass_blocks(six)[1])

    # Terms that multiply the same product are merged (rigid body with added mass, lift, ...).
    cx_wq, cx_vr, cy_ur, cy_wp = x_wq - m, x_vr + m, y_ur - m, y_wp + m
    cz_uq, cz_vp, cm_rp, cn_pq = z_uq + m, z_vp - m, m_rp - ixz, n_pq - iyx
    thrust_c = thrust0 + k_u * u0

    def f(q0: float, q1: float, q2: float, q3: float, u: float, v: float, w: float,
          p: float, q: float, r: float, tx: float, ty: float, tz: float) -> Tuple[float, ...]:
        gx = 2.0 * (q1 * q3 - q0 * q2)     # g = R^T e3, the third row of R
        gy = 2.0 * (q2 * q3 + q0 * q1)
        gz = 1.0 - 2.0 * (q1 * q1 + q2 * q2)
        wq, vr, pr, ur, wp, pq, qr = w * q, v * r, p * r, u * r, w * p, p * q, q * r
        uq, vp, av, aw, aq, ar = u * q, v * p, abs(v), abs(w), abs(q), abs(r)
        fx = ((x_uu * abs(u) - k_u) * u + thrust_c + cx_wq * wq + x_qq * q * q + cx_vr * vr
              + x_rr * r * r - mzg * pr + dfw * gx)
        fy = (y_vv * v * av + y_rr * r * ar + cy_ur * ur + cy_wp * wp + y_pq * pq + y_uv * u * v
              - mzg * qr + dfw * gy)
        fz = (z_ww * w * aw + z_qq * q * aq + cz_uq * uq + cz_vp * vp + z_rp * pr + z_uw * u * w
              + mzg * (p * p + q * q) + dfw * gz)
        fk = (k_pp * p * abs(p) - izy * qr + mzg * (ur - wp) - zgw * gy + tx
              + k_vw * v * w + k_vq * (v * q - w * r))
        fm = (m_ww * w * aw + m_qq * q * aq + m_uq * uq + m_vp * vp + cm_rp * pr + m_uw * u * w
              + mzg * (vr - wq) + zgw * gx + ty)
        fn = n_vv * v * av + n_rr * r * ar + n_ur * ur + n_wp * wp + cn_pq * pq + n_uv * u * v + tz
        r11, r12, r13 = 1.0 - 2.0 * (q2 * q2 + q3 * q3), 2.0 * (q1 * q2 - q0 * q3), 2.0 * (q1 * q3 + q0 * q2)
        r21, r22, r23 = 2.0 * (q1 * q2 + q0 * q3), 1.0 - 2.0 * (q1 * q1 + q3 * q3), 2.0 * (q2 * q3 - q0 * q1)
        return (
            0.5 * (-q1 * p - q2 * q - q3 * r),
            0.5 * (q0 * p + q2 * r - q3 * q),
            0.5 * (q0 * q - q1 * r + q3 * p),
            0.5 * (q0 * r + q1 * q - q2 * p),
            a00 * fx + a01 * fz + a02 * fm,
            b00 * fy + b01 * fk + b02 * fn,
            a10 * fx + a11 * fz + a12 * fm,
            b10 * fy + b11 * fk + b12 * fn,
            a20 * fx + a21 * fz + a22 * fm,
            b20 * fy + b21 * fk + b22 * fn,
            r11 * u + r12 * v + r13 * w,           # NED position rate R (u, v, w)
            r21 * u + r22 * v + r23 * w,
            gx * u + gy * v + gz * w,
        )

    return f


def derivative(params: PlantParams, six: SixDofParams, state: Sequence[float], tau: Vec3) -> Tuple[float, ...]:
    """Time derivative of the 13-vector (for external integrators and tests)."""
    return rate_function(params, six)(*state[:10], *tau)


def initial_vector(params: PlantParams, phi: float = 0.0, theta: float = 0.0, psi: float = 0.0,
                   omega: Vec3 = (0.0, 0.0, 0.0), position: Vec3 = (0.0, 0.0, 0.0)) -> Tuple[float, ...]:
    """The 13-vector of a start in straight flight: attitude from Z-Y-X Euler angles, body
    velocity (u0, 0, 0), the given body rates and position."""
    q = so3.quat_from_matrix(so3.from_euler_zyx(phi, theta, psi))
    return tuple(q) + (params.u0, 0.0, 0.0) + tuple(omega) + tuple(position)


def rk4_steps(f: RateFunction, y: Sequence[float], tau: Vec3, h: float, n: int) -> Tuple[float, ...]:
    """``auvtf.plant.rk4_any`` for the 13-vector, written out (the plant's hot loop; a test holds
    the two to bit equality): n RK4 steps of size h, the quaternion renormalized after each."""
    tx, ty, tz = tau
    hh, h6 = 0.5 * h, h / 6.0
    q0, q1, q2, q3, u, v, w, p, q, r, x, y_, z = y
    sqrt = math.sqrt
    for _ in range(n):
        a0, a1, a2, a3, a4, a5, a6, a7, a8, a9, a10, a11, a12 = f(q0, q1, q2, q3, u, v, w, p, q, r, tx, ty, tz)
        b0, b1, b2, b3, b4, b5, b6, b7, b8, b9, b10, b11, b12 = f(
            q0 + hh * a0, q1 + hh * a1, q2 + hh * a2, q3 + hh * a3, u + hh * a4, v + hh * a5,
            w + hh * a6, p + hh * a7, q + hh * a8, r + hh * a9, tx, ty, tz)
        c0, c1, c2, c3, c4, c5, c6, c7, c8, c9, c10, c11, c12 = f(
            q0 + hh * b0, q1 + hh * b1, q2 + hh * b2, q3 + hh * b3, u + hh * b4, v + hh * b5,
            w + hh * b6, p + hh * b7, q + hh * b8, r + hh * b9, tx, ty, tz)
        d0, d1, d2, d3, d4, d5, d6, d7, d8, d9, d10, d11, d12 = f(
            q0 + h * c0, q1 + h * c1, q2 + h * c2, q3 + h * c3, u + h * c4, v + h * c5,
            w + h * c6, p + h * c7, q + h * c8, r + h * c9, tx, ty, tz)
        q0 += h6 * (a0 + 2.0 * (b0 + c0) + d0)
        q1 += h6 * (a1 + 2.0 * (b1 + c1) + d1)
        q2 += h6 * (a2 + 2.0 * (b2 + c2) + d2)
        q3 += h6 * (a3 + 2.0 * (b3 + c3) + d3)
        u += h6 * (a4 + 2.0 * (b4 + c4) + d4)
        v += h6 * (a5 + 2.0 * (b5 + c5) + d5)
        w += h6 * (a6 + 2.0 * (b6 + c6) + d6)
        p += h6 * (a7 + 2.0 * (b7 + c7) + d7)
        q += h6 * (a8 + 2.0 * (b8 + c8) + d8)
        r += h6 * (a9 + 2.0 * (b9 + c9) + d9)
        x += h6 * (a10 + 2.0 * (b10 + c10) + d10)
        y_ += h6 * (a11 + 2.0 * (b11 + c11) + d11)
        z += h6 * (a12 + 2.0 * (b12 + c12) + d12)
        s = 1.0 / sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
        q0, q1, q2, q3 = q0 * s, q1 * s, q2 * s, q3 * s
    return (q0, q1, q2, q3, u, v, w, p, q, r, x, y_, z)


Stepper = Callable[[Sequence[float], float, Tuple[float, float], Vec3], Tuple[float, ...]]


def stepper(params: PlantParams, six: SixDofParams) -> Stepper:
    """The communication step ``step(y, h, tau_control, tau_disturbance)`` of the 13-vector, as
    ``auvtf.plant.stepper``: equal RK4 sub-steps of at most ``max_internal_step``."""
    rates = rate_function(params, six)
    max_step = six.max_internal_step_6dof

    def step(y: Sequence[float], h: float, tau_control: Tuple[float, float],
             tau_disturbance: Vec3) -> Tuple[float, ...]:
        tau = (tau_disturbance[0], tau_control[0] + tau_disturbance[1], tau_control[1] + tau_disturbance[2])
        n = internal_steps(h, max_step)
        return rk4_steps(rates, y, tau, h / n, n)

    return step


class Remus100SixDof:
    """The 6-DOF plant as a stepping model, with the attitude plant's interface
    (``step``, ``vector``, ``output_values``, ``internal_steps``)."""

    STATE_SIZE = 13

    def __init__(self, params: PlantParams, six: SixDofParams, y: Sequence[float]) -> None:
        params.validate()
        six.validate()
        self.params, self.six = params, six
        self._advance = stepper(params, six)
        self.vector = y

    @property
    def vector(self) -> Tuple[float, ...]:
        """The integrated 13-vector (q0..q3, u, v, w, p, q, r, x, y, z): the complete state."""
        return self._y

    @vector.setter
    def vector(self, y: Sequence[float]) -> None:
        if len(y) != self.STATE_SIZE:
            raise ValueError(f"6dof plant state vector must have {self.STATE_SIZE} entries, got {len(y)}")
        self._y: Tuple[float, ...] = tuple(float(x) for x in y)

    def internal_steps(self, h: float) -> int:
        """Number of equal RK4 sub-steps used for a communication step h."""
        return internal_steps(h, self.six.max_internal_step_6dof)

    def step(self, h: float, tau_control: Tuple[float, float], tau_disturbance: Vec3) -> None:
        """Advance by h with control (pitch, yaw) and disturbance (roll, pitch, yaw) torques held."""
        self._y = self._advance(self._y, h, tau_control, tau_disturbance)

    def output_values(self) -> Tuple[float, ...]:
        """The values of ``auvtf.plant.OUTPUTS``, in order (u the surge speed)."""
        q0, q1, q2, q3, u, v, w, p, q, r, x, y, z = self._y
        return contract_values(q0, q1, q2, q3, p, q, r, x, y, z, u)

    def fmu_output_values(self) -> Tuple[float, ...]:
        """The values of ``auvtf.plant.FMU_OUTPUTS``: ``output_values()`` and (v, w)."""
        return self.output_values() + self._y[5:7]
