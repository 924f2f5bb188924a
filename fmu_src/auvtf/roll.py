"""Roll with only pitch and yaw torques: the gravity-tilt roll loop (beyond the paper).

The paper's plant locks roll. With roll free (the 6-DOF plant, docs/plant6dof.md) the roll axis
at theta = 90 deg is neutrally stable: the restoring moment ``-z_g W g_y`` (g = R^T e3, the
gravity direction in body axes) vanishes with ``g_y``, and the paper's law can only turn roll
through the transverse function's Lie-bracket motion, whose authority is of order
``(1 - cos eps) alpha_dot`` (0.025 rad/s at eps = 0.1 and the 0.5 rad/s rate limit), far below
what the roll disturbance drives (docs/controller.md, "Roll").

The moment that is there is gravity's: turning the body by a small angle ``gamma`` about its own
z axis changes ``g_y`` by ``-gamma s`` with ``s = g_x = R31``, the vertical component of the body x
axis, so the roll moment by ``z_g W gamma s``. Near the vertical (|s| close to 1) a tilt of the
nose of a few hundredths of a radian balances the disturbance's roll moment. The loop:

- roll error ``phi_e``: the twist about body x of the attitude error R_e = R_d^T R
  (``twist_angle``: R_e = S Rx(phi_e) with S a rotation about an axis normal to x);
- desired roll moment ``M = -J_x (3 w^2 phi_e + 3 w p + w^3 int phi_e dt)``: the PID whose closed
  loop on ``J_x phi_ddot = M`` has a triple pole at -w, w the roll bandwidth
  (``RollTiltLoop.moment``);
- the tilt ``gamma = clip(s M / zgW, +-tilt_limit)`` (``s`` fades the loop out towards level
  flight, where the restoring moment holds roll by itself);
- the attitude the kinematic loop steers to is ``R_d' = R_d Rx(phi_e) Rz(gamma)``: the roll
  error is left to this loop (the error the transverse law sees has no twist), and the nose is
  tilted by gamma about the body z axis. Its rate ``gamma_dot``, clipped to ``tilt_rate_limit``,
  enters the law as the reference rate (the paper's ``omega_ref``, zero in stabilization). The
  clip matters: in a large manoeuvre the tilt swings between its limits within a sample, and the
  unclipped rate (up to 2 tilt_limit / h) fed the roll mode through the yaw rate; without any
  feedforward the tilt lags the roll loop and roll drifts at the vertical (docs/controller.md).

``J_x`` and ``zgW`` are the controller's nominal values of the roll inertia (with sway free) and
of the restoring moment, not the plant's.
"""

from __future__ import annotations

import math
from typing import Tuple

from . import so3
from .so3 import Mat3

#: The roll modes of the controllers: the paper's law, or with the gravity-tilt roll loop.
ROLL_CONTROL_MODES = ("paper", "gravity_tilt")


def twist_angle(r_e: Mat3) -> float:
    """phi in (-pi, pi] with R_e = S Rx(phi), S a rotation about an axis normal to e1.

    From the unit quaternion (w, x, y, z) of R_e: the twist is (w, x, 0, 0) normalized, so
    phi = 2 atan2(x, w) (wrapped to (-pi, pi]).
    """
    w, x, _, _ = so3.quat_from_matrix(r_e)
    phi = 2.0 * math.atan2(x, w)
    if phi > math.pi:
        phi -= 2.0 * math.pi
    elif phi <= -math.pi:
        phi += 2.0 * math.pi
    return phi


def rot_x(phi: float) -> Mat3:
    """Rotation by phi about e1."""
    c, s = math.cos(phi), math.sin(phi)
    return ((1.0, 0.0, 0.0), (0.0, c, -s), (0.0, s, c))


def steered_error(r_e: Mat3, phi_e: float, gamma: float) -> Mat3:
    """R_d'^T R for R_d' = R_d Rx(phi_e) Rz(gamma): Rz(gamma)^T Rx(phi_e)^T R_e."""
    return so3.matmul_tn(so3.rot_z(gamma), so3.matmul_tn(rot_x(phi_e), r_e))


#: The loop's state (plain floats, replaced, never mutated): the integral of phi_e, the tilt gamma
#: of the last sample and phi_e of the last sample.
RollState = Tuple[float, float, float]
ROLL_REST: RollState = (0.0, 0.0, 0.0)


class RollTiltLoop:
    """The roll PID and its tilt (gains only; the state is a ``RollState`` the caller keeps)."""

    __slots__ = ("k_phi", "k_p", "k_i", "restoring", "tilt_limit", "tilt_rate_limit")

    def __init__(self, bandwidth: float, roll_inertia: float, restoring: float, tilt_limit: float,
                 tilt_rate_limit: float) -> None:
        w = bandwidth
        self.k_phi = roll_inertia * 3.0 * w * w
        self.k_p = roll_inertia * 3.0 * w
        self.k_i = roll_inertia * w * w * w
        self.restoring = restoring
        self.tilt_limit = tilt_limit
        self.tilt_rate_limit = tilt_rate_limit

    def moment(self, phi_e: float, p: float, integral: float) -> float:
        """The desired roll moment -(k_phi phi_e + k_p p + k_i integral)."""
        return -(self.k_phi * phi_e + self.k_p * p + self.k_i * integral)

    def step(self, state: RollState, h: float, phi_e: float, p: float, s: float) -> Tuple[RollState, float]:
        """(the new state, gamma_dot): the integral advanced over the interval h just past
        (trapezoid of phi_e; held while the tilt is at its limit: anti-windup), then the tilt
        gamma = clip(s M / zgW) for the coming interval and its rate over the interval, clipped
        to ``tilt_rate_limit`` (the rate the law is given as its reference)."""
        integral, gamma_prev, phi_prev = state
        lim = self.tilt_limit
        if h > 0.0 and abs(gamma_prev) < lim:
            integral += 0.5 * h * (phi_e + phi_prev)
        gamma = max(-lim, min(lim, s * self.moment(phi_e, p, integral) / self.restoring))
        gamma_dot = (gamma - gamma_prev) / h if h > 0.0 else 0.0
        rate = self.tilt_rate_limit
        return (integral, gamma, phi_e), max(-rate, min(rate, gamma_dot))
