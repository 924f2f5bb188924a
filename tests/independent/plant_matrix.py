"""The REMUS100 attitude plant of the specification in matrix form, integrated by scipy.

    M omega_dot + C_RB(omega) omega + C_A(omega) omega + D(omega) omega + g(R) = tau
    q_dot = 1/2 Omega(omega) q,   p_dot = R nu,   nu = (u0, 0, 0)

with M = diag(Jx, Jy, Jz) (added mass included), the rigid-body and the added-mass (Munk)
coupling matrices of the pitch and yaw rows, the damping matrix D(omega) (quadratic and linear
in the rates), the restoring moment g(R) = -zgW (e3 x R^T e3) and the 4x4 quaternion rate matrix
Omega(omega). With roll locked, p = 0 and the roll row is dropped (the roll torque moves
nothing). The coefficients are the documented numbers (docs/model.md, "Coefficients"):

    roll:  M_x = tau_x - 0.13 p|p| + M_g,x
    pitch: M_y = tau_y + 3.3 p r - 188 q|q| - 2 u0 q + 4.86 r p + M_g,y
    yaw:   M_z = tau_z - 3.3 p q - 94 r|r| - 2 u0 r - 4.86 p q + M_g,z

This module does not import the core; ``core_params`` names the core's parameters that mean the
same coefficients, so that a test can build the core plant with a non-default set.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable, Dict, List, Sequence, Tuple

import numpy as np
from scipy.integrate import solve_ivp

E1, E2, E3 = np.eye(3)


def skew(v: Sequence[float]) -> np.ndarray:
    """S(v): S(v) w = v x w."""
    x, y, z = v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


@dataclass(frozen=True)
class PlantCoefficients:
    """The specification's coefficients (positive magnitudes; the signs are in the matrices)."""

    Jx: float = 0.177 + 0.0704
    Jy: float = 3.45 + 4.88
    Jz: float = 3.45 + 4.88
    u0: float = 1.5
    zgW: float = 3.0
    roll_quadratic: float = 0.13        # 0.13 p|p|
    pitch_quadratic: float = 188.0      # 188 q|q|
    yaw_quadratic: float = 94.0         # 94 r|r|
    pitch_linear: float = 2.0           # 2 u0 q
    yaw_linear: float = 2.0             # 2 u0 r
    rigid_body: float = 3.3             # 3.3 p r (pitch), -3.3 p q (yaw)
    added_mass: float = 4.86            # 4.86 r p (pitch), -4.86 p q (yaw)
    roll: str = "locked"                # "locked" or "free"

    def core_params(self) -> Dict[str, object]:
        """The keyword arguments of the core's ``PlantParams`` that mean these coefficients."""
        return {"Jx": self.Jx, "Jy": self.Jy, "Jz": self.Jz, "u0": self.u0, "zgW": self.zgW,
                "K_pp": -self.roll_quadratic, "M_qq": -self.pitch_quadratic, "N_rr": -self.yaw_quadratic,
                "M_uq": -self.pitch_linear, "N_ur": -self.yaw_linear, "rigid_coriolis": self.rigid_body,
                "M_rp": self.added_mass, "roll_mode": self.roll}

    def but(self, **changes) -> "PlantCoefficients":
        return replace(self, **changes)


# ----------------------------------------------------------------------------- the matrices

def inertia(c: PlantCoefficients) -> np.ndarray:
    return np.diag([c.Jx, c.Jy, c.Jz])


def rigid_body_coriolis(c: PlantCoefficients, w: np.ndarray) -> np.ndarray:
    """C_RB(omega): C_RB omega = (0, -3.3 p r, 3.3 p q)."""
    p = w[0]
    return c.rigid_body * p * skew(E1)


def added_mass_coriolis(c: PlantCoefficients, w: np.ndarray) -> np.ndarray:
    """C_A(omega) (Munk coupling of the printed model): C_A omega = (0, -4.86 p r, 4.86 p q)."""
    p = w[0]
    return c.added_mass * p * skew(E1)


def damping(c: PlantCoefficients, w: np.ndarray) -> np.ndarray:
    """D(omega) = diag(0.13 |p|, 188 |q| + 2 u0, 94 |r| + 2 u0)."""
    p, q, r = w
    return np.diag([c.roll_quadratic * abs(p),
                    c.pitch_quadratic * abs(q) + c.pitch_linear * c.u0,
                    c.yaw_quadratic * abs(r) + c.yaw_linear * c.u0])


def restoring(c: PlantCoefficients, rot: np.ndarray) -> np.ndarray:
    """g(R) = -zgW (e3 x R^T e3): minus the restoring moment of the specification."""
    return -c.zgW * np.cross(E3, rot.T @ E3)


def moment_terms(c: PlantCoefficients, rot: np.ndarray, w: np.ndarray) -> Dict[str, np.ndarray]:
    """Each term of the right-hand side (moments on the body, N m), by name."""
    return {"rigid_body": -rigid_body_coriolis(c, w) @ w, "added_mass": -added_mass_coriolis(c, w) @ w,
            "damping": -damping(c, w) @ w, "restoring": -restoring(c, rot)}


def rotation(quat: Sequence[float]) -> np.ndarray:
    """R = (q0^2 - qv.qv) I + 2 qv qv^T + 2 q0 S(qv) of the (normalized) quaternion, scalar first."""
    q = np.asarray(quat, dtype=float)
    q = q / np.linalg.norm(q)
    q0, qv = q[0], q[1:]
    return (q0 * q0 - qv @ qv) * np.eye(3) + 2.0 * np.outer(qv, qv) + 2.0 * q0 * skew(qv)


def quaternion_rate_matrix(w: np.ndarray) -> np.ndarray:
    """Omega(omega) with q_dot = 1/2 Omega(omega) q = 1/2 q (x) (0, omega)."""
    m = np.zeros((4, 4))
    m[0, 1:] = -w
    m[1:, 0] = w
    m[1:, 1:] = -skew(w)
    return m


# ----------------------------------------------------------------------------- the ODE

def rhs(c: PlantCoefficients, tau: Sequence[float]) -> Callable[[float, np.ndarray], np.ndarray]:
    """d/dt of y = (q0..q3, p, q, r, x, y, z) with the body torque tau = (roll, pitch, yaw) held."""
    m_inv = np.linalg.inv(inertia(c))
    tau = np.asarray(tau, dtype=float)
    nu = np.array([c.u0, 0.0, 0.0])
    locked = c.roll == "locked"

    def f(_t: float, y: np.ndarray) -> np.ndarray:
        quat, w = y[0:4], y[4:7].copy()
        if locked:
            w[0] = 0.0
        rot = rotation(quat)
        lhs = (rigid_body_coriolis(c, w) + added_mass_coriolis(c, w) + damping(c, w)) @ w + restoring(c, rot)
        w_dot = m_inv @ (tau - lhs)
        if locked:
            w_dot[0] = 0.0
        return np.concatenate([0.5 * quaternion_rate_matrix(w) @ quat, w_dot, rot @ nu])

    return f


def trajectory(c: PlantCoefficients, y0: Sequence[float], h: float,
               torques: Sequence[Tuple[float, float, float]], rtol: float = 1e-12,
               atol: float = 1e-13) -> List[np.ndarray]:
    """The states after each communication step of length h, the body torque held over each
    (one DOP853 solve per step: the torque jumps at the step boundaries)."""
    y = np.asarray(y0, dtype=float).copy()
    if c.roll == "locked":
        y[4] = 0.0
    out = []
    for tau in torques:
        sol = solve_ivp(rhs(c, tau), (0.0, h), y, method="DOP853", rtol=rtol, atol=atol)
        if not sol.success:
            raise RuntimeError(sol.message)
        y = sol.y[:, -1].copy()
        y[0:4] /= np.linalg.norm(y[0:4])
        out.append(y.copy())
    return out
