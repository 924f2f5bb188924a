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
``six_dof_rk4`` is that loop with the rates written inline (the plant's hot path; bit for bit
``auvtf.plant.rk4_any`` over ``rate_function``). ``tests/test_plant6dof.py`` holds it to an
independent matrix-form model integrated by DOP853.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, NamedTuple, Sequence, Tuple

from . import so3
from .plant import PlantParams, Stepper, contract_values, held_torque_stepper, internal_steps
from .signals import NONNEGATIVE, POSITIVE, Bounds, check_finite, check_range, param, reduce_fields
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

    def __reduce__(self) -> Tuple[Any, ...]:
        return reduce_fields(self)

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


class RateCoefficients(NamedTuple):
    """The constants of the rate function, merged and inverted once at construction.

    Named after the product of velocities they multiply in their row (``x_qq``: q^2 in the X
    row); ``c..``: terms of one product merged (rigid body with added mass, ...); ``a..`` and
    ``b..``: the inverted (u, w, q) and (v, p, r) blocks of ``mass_blocks``.
    """

    mzg: float          # m z_g: rigid-body terms of the offset centre of gravity
    zgw: float          # z_g W: restoring moment
    dfw: float          # W - B: net weight
    # X row; k_u and thrust_c: the speed loop's gain and constant part (-X_uu u0 |u0| + k_u u0)
    x_uu: float
    k_u: float
    thrust_c: float
    cx_wq: float
    x_qq: float
    cx_vr: float
    x_rr: float
    # Y row
    y_vv: float
    y_rr: float
    cy_ur: float
    cy_wp: float
    y_pq: float
    y_uv: float
    # Z row
    z_ww: float
    z_qq: float
    cz_uq: float
    cz_vp: float
    z_rp: float
    z_uw: float
    # K row (izy = Izz - Iyy)
    k_pp: float
    izy: float
    k_vw: float
    k_vq: float
    # M row
    m_ww: float
    m_qq: float
    m_uq: float
    m_vp: float
    cm_rp: float
    m_uw: float
    # N row
    n_vv: float
    n_rr: float
    n_ur: float
    n_wp: float
    cn_pq: float
    n_uv: float
    # M^-1, (u, w, q) block: rows u, w, q; columns X, Z, M
    a00: float
    a01: float
    a02: float
    a10: float
    a11: float
    a12: float
    a20: float
    a21: float
    a22: float
    # M^-1, (v, p, r) block: rows v, p, r; columns Y, K, N
    b00: float
    b01: float
    b02: float
    b10: float
    b11: float
    b12: float
    b20: float
    b21: float
    b22: float


def rate_coefficients(params: PlantParams, six: SixDofParams) -> RateCoefficients:
    """The constants of ``rate_function`` from the parameters (set-up only).

    The added-mass Coriolis terms that are not part of a combined coefficient are Prestero's
    expressions of the added masses (X_wq = Z_wdot, ...).
    """
    m, mzg = six.m, six.m * six.z_g
    xud, yvd, zwd, kpd, mqd, nrd, yrd, zqd = (six.X_udot, six.Y_vdot, six.Z_wdot, six.K_pdot,
                                              six.M_qdot, six.N_rdot, six.Y_rdot, six.Z_qdot)
    # Added-mass Coriolis terms (Prestero's expressions; C_A of the added masses).
    x_wq, x_qq, x_vr, x_rr = zwd, zqd, -yvd, -yrd
    y_wp, y_pq, z_vp, z_rp = -zwd, -zqd, yvd, yrd
    m_vp, m_rp, n_wp, n_pq = -yrd, kpd - nrd, zqd, -(kpd - mqd)
    ixz, iyx = six.Ixx - six.Izz, six.Iyy - six.Ixx
    u0 = params.u0
    thrust0 = -six.X_uu * u0 * abs(u0)
    uwq, vpr = mass_blocks(six)
    return RateCoefficients(
        mzg=mzg, zgw=six.z_g * m * GRAVITY, dfw=-six.buoyancy_excess,
        x_uu=six.X_uu, k_u=six.speed_gain, thrust_c=thrust0 + six.speed_gain * u0,
        cx_wq=x_wq - m, x_qq=x_qq, cx_vr=x_vr + m, x_rr=x_rr,
        y_vv=six.Y_vv, y_rr=six.Y_rr, cy_ur=six.Y_ur - m, cy_wp=y_wp + m, y_pq=y_pq, y_uv=six.Y_uv,
        z_ww=six.Z_ww, z_qq=six.Z_qq, cz_uq=six.Z_uq + m, cz_vp=z_vp - m, z_rp=z_rp, z_uw=six.Z_uw,
        k_pp=params.K_pp, izy=six.Izz - six.Iyy, k_vw=zwd - yvd, k_vq=yrd + zqd,  # K_vw, K_vq: 0 if axisymmetric
        m_ww=six.M_ww, m_qq=params.M_qq, m_uq=params.M_uq, m_vp=m_vp, cm_rp=m_rp - ixz, m_uw=six.M_uw,
        n_vv=six.N_vv, n_rr=params.N_rr, n_ur=params.N_ur, n_wp=n_wp, cn_pq=n_pq - iyx, n_uv=six.N_uv,
        **{f"a{i}{j}": x for i, row in enumerate(inverse3(uwq)) for j, x in enumerate(row)},
        **{f"b{i}{j}": x for i, row in enumerate(inverse3(vpr)) for j, x in enumerate(row)})


def rate_function(params: PlantParams, six: SixDofParams) -> RateFunction:
    """The ODE right-hand side ``f(q0, q1, q2, q3, u, v, w, p, q, r, tau_x, tau_y, tau_z)``:
    the derivative of the 13-vector, tau the total body torque (control plus disturbance).

    Prestero's equations with every term on the right (the constants of ``rate_coefficients``),
    then M nu_dot = F solved with the inverted blocks of ``mass_blocks``. The readable form of
    ``six_dof_rk4``'s inlined stages, expression for expression.
    """
    (mzg, zgw, dfw, x_uu, k_u, thrust_c, cx_wq, x_qq, cx_vr, x_rr, y_vv, y_rr, cy_ur, cy_wp, y_pq, y_uv,
     z_ww, z_qq, cz_uq, cz_vp, z_rp, z_uw, k_pp, izy, k_vw, k_vq, m_ww, m_qq, m_uq, m_vp, cm_rp, m_uw,
     n_vv, n_rr, n_ur, n_wp, cn_pq, n_uv, a00, a01, a02, a10, a11, a12, a20, a21, a22,
     b00, b01, b02, b10, b11, b12, b20, b21, b22) = rate_coefficients(params, six)

    def f(q0: float, q1: float, q2: float, q3: float, u: float, v: float, w: float,
          p: float, q: float, r: float, tx: float, ty: float, tz: float) -> Tuple[float, ...]:
        # R from the doubled quaternion products; g = R^T e3 is its third row.
        x2, y2, z2 = q1 + q1, q2 + q2, q3 + q3
        xx, yy, zz, xy, xz, yz = q1 * x2, q2 * y2, q3 * z2, q1 * y2, q1 * z2, q2 * z2
        wx, wy, wz = q0 * x2, q0 * y2, q0 * z2
        gx, gy, gz = xz - wy, yz + wx, 1.0 - (xx + yy)
        uq, ur, uv, uw, vp, vr, wp, wq, pq, pr, qr = (u * q, u * r, u * v, u * w, v * p, v * r, w * p, w * q,
                                                      p * q, p * r, q * r)
        vav, waw, qaq, rar = v * abs(v), w * abs(w), q * abs(q), r * abs(r)     # v|v|, ...
        qq = q * q
        fx = ((x_uu * abs(u) - k_u) * u + thrust_c + cx_wq * wq + x_qq * qq + cx_vr * vr + x_rr * (r * r)
              - mzg * pr + dfw * gx)
        fy = y_vv * vav + y_rr * rar + cy_ur * ur + cy_wp * wp + y_pq * pq + y_uv * uv - mzg * qr + dfw * gy
        fz = (z_ww * waw + z_qq * qaq + cz_uq * uq + cz_vp * vp + z_rp * pr + z_uw * uw + mzg * (p * p + qq)
              + dfw * gz)
        fk = (k_pp * p * abs(p) - izy * qr + mzg * (ur - wp) - zgw * gy + tx + k_vw * (v * w)
              + k_vq * (v * q - w * r))
        fm = m_ww * waw + m_qq * qaq + m_uq * uq + m_vp * vp + cm_rp * pr + m_uw * uw + mzg * (vr - wq) + zgw * gx + ty
        fn = n_vv * vav + n_rr * rar + n_ur * ur + n_wp * wp + cn_pq * pq + n_uv * uv + tz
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
            (1.0 - (yy + zz)) * u + (xy - wz) * v + (xz + wy) * w,    # NED position rate R (u, v, w)
            (xy + wz) * u + (1.0 - (xx + zz)) * v + (yz - wx) * w,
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


Kernel = Callable[[Sequence[float], Vec3, float, int], Tuple[float, ...]]


def six_dof_rk4(params: PlantParams, six: SixDofParams) -> Kernel:
    """``rk4_any(rate_function(params, six), y, tau, h, n)`` written out in one loop: the plant's
    hot path, ``steps(y, tau, h, n)``.

    The rates are ``rate_function``'s, expression for expression, evaluated inline at each of
    the four stages (no call and no 13-tuple per stage; the constants are locals). The stages
    are ``rk4_any``'s: y + h/2 a, y + h/2 b, y + h c, then y + h/6 (a + 2 (b + c) + d) with
    b + c summed first, the quaternion renormalized after each step.
    ``tests/test_plant6dof.py::test_written_out_rk4_is_rk4_any`` holds the two to bit equality.
    """
    coefficients = rate_coefficients(params, six)
    sqrt = math.sqrt

    def steps(y: Sequence[float], tau: Vec3, h: float, n: int) -> Tuple[float, ...]:
        (mzg, zgw, dfw, x_uu, k_u, thrust_c, cx_wq, x_qq, cx_vr, x_rr, y_vv, y_rr, cy_ur, cy_wp, y_pq, y_uv,
         z_ww, z_qq, cz_uq, cz_vp, z_rp, z_uw, k_pp, izy, k_vw, k_vq, m_ww, m_qq, m_uq, m_vp, cm_rp, m_uw,
         n_vv, n_rr, n_ur, n_wp, cn_pq, n_uv, a00, a01, a02, a10, a11, a12, a20, a21, a22,
         b00, b01, b02, b10, b11, b12, b20, b21, b22) = coefficients
        tx, ty, tz = tau
        hh, h6 = 0.5 * h, h / 6.0
        q0, q1, q2, q3, u, v, w, p, q, r, x, y_, z = y
        for _ in range(n):
            s0, s1, s2, s3, su, sv, sw, sp, sq, sr = q0, q1, q2, q3, u, v, w, p, q, r
            for stage in (0, 1, 2, 3):
                # The rates k at the stage point s (rate_function's body).
                x2, y2, z2 = s1 + s1, s2 + s2, s3 + s3
                xx, yy, zz, xy, xz, yz = s1 * x2, s2 * y2, s3 * z2, s1 * y2, s1 * z2, s2 * z2
                wx, wy, wz = s0 * x2, s0 * y2, s0 * z2
                gx, gy, gz = xz - wy, yz + wx, 1.0 - (xx + yy)
                uq, ur, uv, uw, vp, vr, wp, wq, pq, pr, qr = (su * sq, su * sr, su * sv, su * sw, sv * sp, sv * sr,
                                                              sw * sp, sw * sq, sp * sq, sp * sr, sq * sr)
                vav, waw, qaq, rar = sv * abs(sv), sw * abs(sw), sq * abs(sq), sr * abs(sr)
                qq = sq * sq
                fx = ((x_uu * abs(su) - k_u) * su + thrust_c + cx_wq * wq + x_qq * qq + cx_vr * vr + x_rr * (sr * sr)
                      - mzg * pr + dfw * gx)
                fy = y_vv * vav + y_rr * rar + cy_ur * ur + cy_wp * wp + y_pq * pq + y_uv * uv - mzg * qr + dfw * gy
                fz = (z_ww * waw + z_qq * qaq + cz_uq * uq + cz_vp * vp + z_rp * pr + z_uw * uw + mzg * (sp * sp + qq)
                      + dfw * gz)
                fk = (k_pp * sp * abs(sp) - izy * qr + mzg * (ur - wp) - zgw * gy + tx + k_vw * (sv * sw)
                      + k_vq * (sv * sq - sw * sr))
                fm = (m_ww * waw + m_qq * qaq + m_uq * uq + m_vp * vp + cm_rp * pr + m_uw * uw + mzg * (vr - wq)
                      + zgw * gx + ty)
                fn = n_vv * vav + n_rr * rar + n_ur * ur + n_wp * wp + cn_pq * pq + n_uv * uv + tz
                k0 = 0.5 * (-s1 * sp - s2 * sq - s3 * sr)
                k1 = 0.5 * (s0 * sp + s2 * sr - s3 * sq)
                k2 = 0.5 * (s0 * sq - s1 * sr + s3 * sp)
                k3 = 0.5 * (s0 * sr + s1 * sq - s2 * sp)
                k4 = a00 * fx + a01 * fz + a02 * fm
                k5 = b00 * fy + b01 * fk + b02 * fn
                k6 = a10 * fx + a11 * fz + a12 * fm
                k7 = b10 * fy + b11 * fk + b12 * fn
                k8 = a20 * fx + a21 * fz + a22 * fm
                k9 = b20 * fy + b21 * fk + b22 * fn
                k10 = (1.0 - (yy + zz)) * su + (xy - wz) * sv + (xz + wy) * sw
                k11 = (xy + wz) * su + (1.0 - (xx + zz)) * sv + (yz - wx) * sw
                k12 = gx * su + gy * sv + gz * sw
                # RK4: keep a, then b + c; the next stage point.
                if stage == 0:
                    a0, a1, a2, a3, a4, a5, a6, a7, a8, a9, a10_, a11_, a12_ = (
                        k0, k1, k2, k3, k4, k5, k6, k7, k8, k9, k10, k11, k12)
                    c = hh
                elif stage == 1:
                    e0, e1, e2, e3, e4, e5, e6, e7, e8, e9, e10, e11, e12 = (
                        k0, k1, k2, k3, k4, k5, k6, k7, k8, k9, k10, k11, k12)
                    c = hh
                elif stage == 2:
                    e0, e1, e2, e3, e4, e5, e6, e7, e8, e9, e10, e11, e12 = (
                        e0 + k0, e1 + k1, e2 + k2, e3 + k3, e4 + k4, e5 + k5, e6 + k6, e7 + k7, e8 + k8,
                        e9 + k9, e10 + k10, e11 + k11, e12 + k12)
                    c = h
                else:
                    break
                s0, s1, s2, s3, su, sv, sw, sp, sq, sr = (q0 + c * k0, q1 + c * k1, q2 + c * k2, q3 + c * k3,
                                                          u + c * k4, v + c * k5, w + c * k6, p + c * k7,
                                                          q + c * k8, r + c * k9)
            q0 += h6 * (a0 + 2.0 * e0 + k0)
            q1 += h6 * (a1 + 2.0 * e1 + k1)
            q2 += h6 * (a2 + 2.0 * e2 + k2)
            q3 += h6 * (a3 + 2.0 * e3 + k3)
            u += h6 * (a4 + 2.0 * e4 + k4)
            v += h6 * (a5 + 2.0 * e5 + k5)
            w += h6 * (a6 + 2.0 * e6 + k6)
            p += h6 * (a7 + 2.0 * e7 + k7)
            q += h6 * (a8 + 2.0 * e8 + k8)
            r += h6 * (a9 + 2.0 * e9 + k9)
            x += h6 * (a10_ + 2.0 * e10 + k10)
            y_ += h6 * (a11_ + 2.0 * e11 + k11)
            z += h6 * (a12_ + 2.0 * e12 + k12)
            s = 1.0 / sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
            q0, q1, q2, q3 = q0 * s, q1 * s, q2 * s, q3 * s
        return (q0, q1, q2, q3, u, v, w, p, q, r, x, y_, z)

    return steps


def stepper(params: PlantParams, six: SixDofParams) -> Stepper:
    """The communication step ``step(y, h, tau_control, tau_disturbance)`` of the 13-vector, as
    ``auvtf.plant.stepper``: equal RK4 sub-steps of at most ``max_internal_step``."""
    return held_torque_stepper(six_dof_rk4(params, six), six.max_internal_step_6dof)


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
