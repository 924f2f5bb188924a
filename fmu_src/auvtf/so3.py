"""The rotation group SO(3) in plain Python floats.

Vectors are 3-tuples, matrices are 3-tuples of row 3-tuples (``R[i][j]``, row-major), so that
``numpy.array(R)`` gives the usual matrix. Plain floats are used on purpose: on 3-element
operands they are several times faster than numpy, and these functions sit in the inner loop of
every co-simulation step.

Conventions: ``R`` maps body to NED, ``hat(x) @ y = x cross y``, Z-Y-X Euler angles
``R = Rz(psi) Ry(theta) Rx(phi)``, quaternions scalar first ``(q0, q1, q2, q3)``.
"""

from __future__ import annotations

import math
from typing import Optional, Tuple

Vec3 = Tuple[float, float, float]
Mat3 = Tuple[Vec3, Vec3, Vec3]
Quat = Tuple[float, float, float, float]

IDENTITY: Mat3 = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))

# Below this rotation angle exp/log/Jacobians use Taylor series instead of the closed forms,
# whose 0/0 quotients lose all digits there.
_SMALL_ANGLE = 1e-4
# Sign of the rotation axis is taken from prev in log() when sin(angle) is below this.
_CUT_SIN = 1e-14


# --- matrix algebra -------------------------------------------------------------------------

def hat(v: Vec3) -> Mat3:
    """The skew matrix S(v) with S(v) y = v x y."""
    x, y, z = v
    return ((0.0, -z, y), (z, 0.0, -x), (-y, x, 0.0))


def vee(m: Mat3) -> Vec3:
    """Inverse of hat on the skew-symmetric part: vee(S(v)) = v."""
    return (0.5 * (m[2][1] - m[1][2]), 0.5 * (m[0][2] - m[2][0]), 0.5 * (m[1][0] - m[0][1]))


def matmul(a: Mat3, b: Mat3) -> Mat3:
    """The product a b."""
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = a
    (b00, b01, b02), (b10, b11, b12), (b20, b21, b22) = b
    return (
        (a00 * b00 + a01 * b10 + a02 * b20, a00 * b01 + a01 * b11 + a02 * b21, a00 * b02 + a01 * b12 + a02 * b22),
        (a10 * b00 + a11 * b10 + a12 * b20, a10 * b01 + a11 * b11 + a12 * b21, a10 * b02 + a11 * b12 + a12 * b22),
        (a20 * b00 + a21 * b10 + a22 * b20, a20 * b01 + a21 * b11 + a22 * b21, a20 * b02 + a21 * b12 + a22 * b22),
    )


def matmul_tn(a: Mat3, b: Mat3) -> Mat3:
    """The product a^T b, without forming the transpose."""
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = a
    (b00, b01, b02), (b10, b11, b12), (b20, b21, b22) = b
    return (
        (a00 * b00 + a10 * b10 + a20 * b20, a00 * b01 + a10 * b11 + a20 * b21, a00 * b02 + a10 * b12 + a20 * b22),
        (a01 * b00 + a11 * b10 + a21 * b20, a01 * b01 + a11 * b11 + a21 * b21, a01 * b02 + a11 * b12 + a21 * b22),
        (a02 * b00 + a12 * b10 + a22 * b20, a02 * b01 + a12 * b11 + a22 * b21, a02 * b02 + a12 * b12 + a22 * b22),
    )


def matmul_nt(a: Mat3, b: Mat3) -> Mat3:
    """The product a b^T, without forming the transpose."""
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = a
    (b00, b01, b02), (b10, b11, b12), (b20, b21, b22) = b
    return (
        (a00 * b00 + a01 * b01 + a02 * b02, a00 * b10 + a01 * b11 + a02 * b12, a00 * b20 + a01 * b21 + a02 * b22),
        (a10 * b00 + a11 * b01 + a12 * b02, a10 * b10 + a11 * b11 + a12 * b12, a10 * b20 + a11 * b21 + a12 * b22),
        (a20 * b00 + a21 * b01 + a22 * b02, a20 * b10 + a21 * b11 + a22 * b12, a20 * b20 + a21 * b21 + a22 * b22),
    )


def matvec(a: Mat3, v: Vec3) -> Vec3:
    """The product a v."""
    x, y, z = v
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = a
    return (a00 * x + a01 * y + a02 * z, a10 * x + a11 * y + a12 * z, a20 * x + a21 * y + a22 * z)


def matvec_t(a: Mat3, v: Vec3) -> Vec3:
    """The product a^T v."""
    x, y, z = v
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = a
    return (a00 * x + a10 * y + a20 * z, a01 * x + a11 * y + a21 * z, a02 * x + a12 * y + a22 * z)


def solve3(a: Mat3, b: Vec3) -> Vec3:
    """Solve a x = b by Cramer's rule (the controllers' E is 3x3 and well scaled by design)."""
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = a
    b0, b1, b2 = b
    c00 = a11 * a22 - a12 * a21
    c01 = a12 * a20 - a10 * a22
    c02 = a10 * a21 - a11 * a20
    det = a00 * c00 + a01 * c01 + a02 * c02
    if det == 0.0:
        raise ZeroDivisionError("singular 3x3 matrix")
    inv = 1.0 / det
    x0 = (b0 * c00 + b1 * (a02 * a21 - a01 * a22) + b2 * (a01 * a12 - a02 * a11)) * inv
    x1 = (b0 * c01 + b1 * (a00 * a22 - a02 * a20) + b2 * (a02 * a10 - a00 * a12)) * inv
    x2 = (b0 * c02 + b1 * (a01 * a20 - a00 * a21) + b2 * (a00 * a11 - a01 * a10)) * inv
    return (x0, x1, x2)


def det3(a: Mat3) -> float:
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = a
    return a00 * (a11 * a22 - a12 * a21) - a01 * (a10 * a22 - a12 * a20) + a02 * (a10 * a21 - a11 * a20)


def orthonormality_error(r: Mat3) -> float:
    """Frobenius norm of R^T R - I: how far r is from a rotation's orthonormality."""
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = r
    # The entries of R^T R - I; it is symmetric, so the off-diagonal ones are counted twice.
    e00 = a00 * a00 + a10 * a10 + a20 * a20 - 1.0
    e11 = a01 * a01 + a11 * a11 + a21 * a21 - 1.0
    e22 = a02 * a02 + a12 * a12 + a22 * a22 - 1.0
    e01 = a00 * a01 + a10 * a11 + a20 * a21
    e02 = a00 * a02 + a10 * a12 + a20 * a22
    e12 = a01 * a02 + a11 * a12 + a21 * a22
    e01, e02, e12 = e01 * e01, e02 * e02, e12 * e12
    return math.sqrt(e00 * e00 + e01 + e02 + e01 + e11 * e11 + e12 + e02 + e12 + e22 * e22)


# --- exponential and logarithm --------------------------------------------------------------

def exp(v: Vec3) -> Mat3:
    """Rodrigues' formula: the rotation by angle norm(v) about v / norm(v)."""
    x, y, z = v
    t2 = x * x + y * y + z * z
    if t2 < _SMALL_ANGLE * _SMALL_ANGLE:
        a = 1.0 - t2 / 6.0 * (1.0 - t2 / 20.0)          # sin t / t
        b = 0.5 - t2 / 24.0 * (1.0 - t2 / 30.0)         # (1 - cos t) / t^2
    else:
        t = math.sqrt(t2)
        a = math.sin(t) / t
        b = (1.0 - math.cos(t)) / t2
    # R = I + a S(v) + b S(v)^2, with S(v)^2 = v v^T - t^2 I
    bxy, bxz, byz = b * x * y, b * x * z, b * y * z
    return (
        (1.0 - b * (y * y + z * z), bxy - a * z, bxz + a * y),
        (bxy + a * z, 1.0 - b * (x * x + z * z), byz - a * x),
        (bxz - a * y, byz + a * x, 1.0 - b * (x * x + y * y)),
    )


def log(r: Mat3, prev: Optional[Vec3] = None) -> Vec3:
    """The rotation vector rho with exp(rho) = r and norm(rho) <= pi.

    Accurate near 0 (series) and near pi (axis from the symmetric part of r, sign from the
    skew part). At the cut itself (angle pi, where +rho and -rho are the same rotation) the sign
    is taken so that rho stays on the side of ``prev``: passing the previous value keeps a rho
    trajectory continuous through the cut (paper Remark 1).
    """
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = r
    wx, wy, wz = 0.5 * (r21 - r12), 0.5 * (r02 - r20), 0.5 * (r10 - r01)
    s = math.sqrt(wx * wx + wy * wy + wz * wz)       # sin(angle)
    c = 0.5 * (r00 + r11 + r22 - 1.0)                # cos(angle)
    angle = math.atan2(s, c)
    if angle < _SMALL_ANGLE:
        k = 1.0 + angle * angle / 6.0 * (1.0 + 7.0 / 60.0 * angle * angle)   # angle / sin(angle)
        return (k * wx, k * wy, k * wz)
    if c > -0.5:
        k = angle / s
        return (k * wx, k * wy, k * wz)
    # Near pi: r = c I + s S(n) + (1 - c) n n^T, so n n^T = (sym(r) - c I) / (1 - c).
    d = 1.0 / (1.0 - c)
    n00, n11, n22 = (r00 - c) * d, (r11 - c) * d, (r22 - c) * d
    n01, n02, n12 = 0.5 * (r01 + r10) * d, 0.5 * (r02 + r20) * d, 0.5 * (r12 + r21) * d
    if n00 >= n11 and n00 >= n22:
        nx = math.sqrt(n00)
        ny, nz = n01 / nx, n02 / nx
    elif n11 >= n22:
        ny = math.sqrt(n11)
        nx, nz = n01 / ny, n12 / ny
    else:
        nz = math.sqrt(n22)
        nx, ny = n02 / nz, n12 / nz
    inv = 1.0 / math.sqrt(nx * nx + ny * ny + nz * nz)
    nx, ny, nz = nx * inv, ny * inv, nz * inv
    if s > _CUT_SIN:
        sign = 1.0 if nx * wx + ny * wy + nz * wz >= 0.0 else -1.0
    elif prev is not None:
        sign = 1.0 if nx * prev[0] + ny * prev[1] + nz * prev[2] >= 0.0 else -1.0
    else:
        sign = 1.0
    k = sign * angle
    return (k * nx, k * ny, k * nz)


def angle_of(r: Mat3) -> float:
    """The rotation angle of r in [0, pi] (norm of log(r)), cheaper than log."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = r
    wx, wy, wz = 0.5 * (r21 - r12), 0.5 * (r02 - r20), 0.5 * (r10 - r01)
    return math.atan2(math.sqrt(wx * wx + wy * wy + wz * wz), 0.5 * (r00 + r11 + r22 - 1.0))


def right_jacobian(v: Vec3) -> Mat3:
    """J_r(v) = I - (1 - cos t)/t^2 S(v) + (t - sin t)/t^3 S(v)^2, with exp(v + dv) = exp(v) exp(J_r dv)."""
    x, y, z = v
    t2 = x * x + y * y + z * z
    if t2 < _SMALL_ANGLE * _SMALL_ANGLE:
        a = 0.5 - t2 / 24.0
        b = 1.0 / 6.0 - t2 / 120.0
    else:
        t = math.sqrt(t2)
        a = (1.0 - math.cos(t)) / t2
        b = (t - math.sin(t)) / (t2 * t)
    return _i_plus_skew_terms(v, -a, b)


def right_jacobian_inv(v: Vec3) -> Mat3:
    """J_r(v)^-1 = I + S(v)/2 + (1/t^2 - (1 + cos t)/(2 t sin t)) S(v)^2 (t < 2 pi)."""
    x, y, z = v
    t2 = x * x + y * y + z * z
    if t2 < _SMALL_ANGLE * _SMALL_ANGLE:
        b = 1.0 / 12.0 + t2 / 720.0
    else:
        t = math.sqrt(t2)
        b = 1.0 / t2 - (1.0 + math.cos(t)) / (2.0 * t * math.sin(t))
    return _i_plus_skew_terms(v, 0.5, b)


def _i_plus_skew_terms(v: Vec3, a: float, b: float) -> Mat3:
    """I + a S(v) + b S(v)^2."""
    x, y, z = v
    bxy, bxz, byz = b * x * y, b * x * z, b * y * z
    return (
        (1.0 - b * (y * y + z * z), bxy - a * z, bxz + a * y),
        (bxy + a * z, 1.0 - b * (x * x + z * z), byz - a * x),
        (bxz - a * y, byz + a * x, 1.0 - b * (x * x + y * y)),
    )


# --- quaternions ----------------------------------------------------------------------------

def matrix_from_quat(q: Quat) -> Mat3:
    """Rotation matrix of a unit quaternion (scalar first)."""
    w, x, y, z = q
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz, wx, wy, wz = x * y, x * z, y * z, w * x, w * y, w * z
    return (
        (1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy)),
        (2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx)),
        (2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy)),
    )


def quat_from_matrix(r: Mat3) -> Quat:
    """Unit quaternion of a rotation matrix with q0 >= 0 (Shepperd's method, stable everywhere)."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = r
    tr = r00 + r11 + r22
    if tr >= r00 and tr >= r11 and tr >= r22:
        s = 2.0 * math.sqrt(max(1.0 + tr, 0.0))
        q = (0.25 * s, (r21 - r12) / s, (r02 - r20) / s, (r10 - r01) / s)
    elif r00 >= r11 and r00 >= r22:
        s = 2.0 * math.sqrt(max(1.0 + r00 - r11 - r22, 0.0))
        q = ((r21 - r12) / s, 0.25 * s, (r01 + r10) / s, (r02 + r20) / s)
    elif r11 >= r22:
        s = 2.0 * math.sqrt(max(1.0 + r11 - r00 - r22, 0.0))
        q = ((r02 - r20) / s, (r01 + r10) / s, 0.25 * s, (r12 + r21) / s)
    else:
        s = 2.0 * math.sqrt(max(1.0 + r22 - r00 - r11, 0.0))
        q = ((r10 - r01) / s, (r02 + r20) / s, (r12 + r21) / s, 0.25 * s)
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if q[0] < 0.0:
        n = -n
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


# --- Euler angles (setpoints and display only) ----------------------------------------------

def rot_y(theta: float) -> Mat3:
    c, s = math.cos(theta), math.sin(theta)
    return ((c, 0.0, s), (0.0, 1.0, 0.0), (-s, 0.0, c))


def rot_z(psi: float) -> Mat3:
    c, s = math.cos(psi), math.sin(psi)
    return ((c, -s, 0.0), (s, c, 0.0), (0.0, 0.0, 1.0))


def from_euler_zyx(phi: float, theta: float, psi: float) -> Mat3:
    """R = Rz(psi) Ry(theta) Rx(phi)."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    return (
        (cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf),
        (sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf),
        (-st, ct * sf, ct * cf),
    )


def euler_zyx(r: Mat3) -> Vec3:
    """Z-Y-X Euler angles (phi, theta, psi) of r, theta in [-pi/2, pi/2].

    At gimbal lock (theta = +-90 deg) only psi -/+ phi is defined; there phi = 0 is returned
    and psi carries the whole heading, so the angles are always finite and reproduce r.
    """
    (r00, r01, _), (r10, r11, _), (r20, r21, r22) = r
    ct = math.sqrt(r00 * r00 + r10 * r10)
    theta = math.atan2(-r20, ct)
    if ct > 1e-9:
        return (math.atan2(r21, r22), theta, math.atan2(r10, r00))
    return (0.0, theta, math.atan2(-r01, r11))


def desired_attitude(theta_d: float, psi_d: float) -> Mat3:
    """R_d = Rz(psi_d) Ry(theta_d): the setpoint attitude (no roll is commanded)."""
    return matmul(rot_z(psi_d), rot_y(theta_d))
