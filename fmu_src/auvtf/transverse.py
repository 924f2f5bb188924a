"""Transverse-function kinematics on SO(3) (paper Sec. 3.1, eqs. 12-16, with the errata).

Symbols (explained once, here):

- ``eps``: the transverse parameter, the angle of the virtual rotation f(alpha), in (0, 2 pi).
- ``alpha``: the virtual (auxiliary) control state; ``alpha_d`` its reference value.
- ``f(alpha) = exp(eps (sin a S(e2) + cos a S(e3)))``: rotation by eps about [0, sin a, cos a].
- ``Omega(alpha) = vee(f^T df/da) = [1 - cos eps, cos a sin eps, -sin a sin eps]`` (erratum: the
  paper prints +sin a sin eps).
- ``R_e = R_d^T R`` the attitude error, ``G = f(a_d)^T f(a)``, ``z = R_e f(a)^T f(a_d) = R_e G^T``
  the transverse error, ``rho = vee(log z)`` its exponential coordinates.
- ``E = G [e2, e3, -Omega(a)]`` and ``mu = G (p e1 - R_e^T omega_ref)`` with
  ``u = [omega_y, omega_z, alpha_dot]``: then ``z_dot = z S(E u + mu)`` and
  ``rho_dot = J_r(rho)^-1 (E u + mu)``. ``det E = -(1 - cos eps)``, so E is invertible for every
  eps in (0, 2 pi).

The stabilizing law of Theorem 1 is ``u = E^-1 (-k1 J_r(rho) rho - mu) = E^-1 (-k1 rho - mu)``
(J_r(rho) rho = rho), which gives ``rho_dot = -k1 rho`` exactly.
"""

from __future__ import annotations

import math
from typing import Callable, Optional, Tuple

from . import so3
from .so3 import Mat3, Vec3


def transverse_rotation(alpha: float, eps: float) -> Mat3:
    """f(alpha): the rotation by eps about the unit axis [0, sin alpha, cos alpha]."""
    return _rotation(math.sin(alpha), math.cos(alpha), eps)


def transverse_omega(alpha: float, eps: float) -> Vec3:
    """Omega(alpha) = vee(f(alpha)^T df/dalpha)."""
    return _omega(math.sin(alpha), math.cos(alpha), 1.0 - math.cos(eps), math.sin(eps))


# The two above from sin/cos of alpha (and of eps), so that the kinematics' hot path computes
# each of them once per evaluation (and those of eps once per instance).
def _rotation(sin_a: float, cos_a: float, eps: float) -> Mat3:
    return so3.exp((0.0, eps * sin_a, eps * cos_a))


def _omega(sin_a: float, cos_a: float, one_minus_cos_eps: float, sin_eps: float) -> Vec3:
    return (one_minus_cos_eps, cos_a * sin_eps, -sin_a * sin_eps)


ErrorSignal = Callable[[Vec3], Vec3]


def validate_eps(eps: float) -> None:
    if not (math.isfinite(eps) and 0.0 < eps < 2.0 * math.pi):
        raise ValueError(f"invalid parameter eps = {eps!r}: must be in (0, 2*pi)")


class TransverseKinematics:
    """Evaluates rho, E and mu for a fixed (eps, alpha_d); f(alpha_d) is computed once."""

    def __init__(self, eps: float, alpha_d: float) -> None:
        """``eps`` is signed here (0 < abs(eps) < 2 pi): the sign picks the alpha branch (eq. 19)."""
        validate_eps(abs(eps))
        self.eps = eps
        self.alpha_d = alpha_d
        self._f_d = transverse_rotation(alpha_d, eps)
        self._one_minus_cos_eps, self._sin_eps = 1.0 - math.cos(eps), math.sin(eps)

    def error(self, r_e: Mat3, alpha: float, rho_prev: Optional[Vec3] = None) -> Tuple[Vec3, Mat3]:
        """(rho, G) for the attitude error R_e and the virtual state alpha."""
        return self._error(r_e, math.sin(alpha), math.cos(alpha), rho_prev)

    def jacobian(self, g: Mat3, alpha: float) -> Mat3:
        """E = G [e2, e3, -Omega(alpha)], the input matrix of rho's dynamics."""
        return self._jacobian(g, math.sin(alpha), math.cos(alpha))

    @staticmethod
    def drift(g: Mat3, roll_rate: float) -> Vec3:
        """mu = G (p e1 - R_e^T omega_ref) with omega_ref = 0 (stabilization)."""
        return (g[0][0] * roll_rate, g[1][0] * roll_rate, g[2][0] * roll_rate)

    @staticmethod
    def tracking_drift(g: Mat3, r_e: Mat3, roll_rate: float, reference_rate: Vec3) -> Vec3:
        """mu = G (p e1 - R_e^T omega_ref), omega_ref the desired attitude's rate in its own axes."""
        w = so3.matvec_t(r_e, reference_rate)
        return so3.matvec(g, (roll_rate - w[0], -w[1], -w[2]))

    def control(self, r_e: Mat3, alpha: float, roll_rate: float, gain: Vec3,
                error_of: ErrorSignal, rho_prev: Optional[Vec3] = None,
                reference_rate: Optional[Vec3] = None) -> Tuple[Vec3, Vec3, Mat3]:
        """(u, rho, E) with u = E^-1 (-diag(gain) error_of(rho) - mu) = [omega_y_c, omega_z_c, alpha_dot].

        ``reference_rate`` None is stabilization (omega_ref = 0, the paper's case)."""
        sin_a, cos_a = math.sin(alpha), math.cos(alpha)
        rho, g = self._error(r_e, sin_a, cos_a, rho_prev)
        e = error_of(rho)
        mu = (self.drift(g, roll_rate) if reference_rate is None
              else self.tracking_drift(g, r_e, roll_rate, reference_rate))
        rhs = (-gain[0] * e[0] - mu[0], -gain[1] * e[1] - mu[1], -gain[2] * e[2] - mu[2])
        jac = self._jacobian(g, sin_a, cos_a)
        return so3.solve3(jac, rhs), rho, jac

    def _error(self, r_e: Mat3, sin_a: float, cos_a: float, rho_prev: Optional[Vec3]) -> Tuple[Vec3, Mat3]:
        g = so3.matmul_tn(self._f_d, _rotation(sin_a, cos_a, self.eps))
        z = so3.matmul_nt(r_e, g)
        return so3.log(z, rho_prev), g

    def _jacobian(self, g: Mat3, sin_a: float, cos_a: float) -> Mat3:
        ox, oy, oz = _omega(sin_a, cos_a, self._one_minus_cos_eps, self._sin_eps)
        (g00, g01, g02), (g10, g11, g12), (g20, g21, g22) = g
        return (
            (g01, g02, -(g00 * ox + g01 * oy + g02 * oz)),
            (g11, g12, -(g10 * ox + g11 * oy + g12 * oz)),
            (g21, g22, -(g20 * ox + g21 * oy + g22 * oz)),
        )


def rho_signal(rho: Vec3) -> Vec3:
    """The proposed controller's error signal: the exponential coordinates themselves."""
    return rho


def quaternion_signal(rho: Vec3) -> Vec3:
    """Comparison 1/2 error signal v_R = sign(q0) q_v of z's unit quaternion, from rho.

    z = exp(rho) has quaternion (cos(t/2), sin(t/2) rho/t), t = norm(rho) <= pi, so q0 >= 0.
    """
    t = math.sqrt(rho[0] * rho[0] + rho[1] * rho[1] + rho[2] * rho[2])
    k = 0.5 - t * t / 48.0 if t < 1e-4 else math.sin(0.5 * t) / t
    return (k * rho[0], k * rho[1], k * rho[2])

