"""The 6-DOF REMUS100 in Fossen's matrix form, integrated by scipy (independent of the core).

    M nu_dot + C_RB(nu) nu + C_A(nu) nu + D(nu) nu + L(nu) nu + g(q) = tau
    q_dot = 1/2 Omega(omega) q,   p_dot = R(q) v

with nu = (v, omega) = (u, v, w, p, q, r):

- M = M_RB + M_A, M_RB = [[m I, -m S(r_g)], [m S(r_g), I_o]] (r_g = (0, 0, z_g), I_o the
  inertia about the origin), M_A = -(the added-mass derivatives), symmetric;
- C_RB and C_A from M by Fossen's skew-symmetric construction (Handbook 2021, Thm 3.2 / 6.2:
  C(nu) = [[0, -S(M11 v + M12 w)], [-S(M11 v + M12 w), -S(M21 v + M22 w)]]), so the Munk moments
  and every added-mass cross term come out of M_A, not from a coefficient list;
- D(nu) nu: axial and cross-flow drag, quadratic (D(nu) = -[X_uu |u|, ...]);
- L(nu) nu: the lift terms linear in u, i.e. Prestero's combined coefficients minus their
  added-mass parts (which C_A already holds): Y_uv, Z_uw, Y_ur - X_udot, Z_uq + X_udot,
  M_uw + (Z_wdot - X_udot), M_uq + Z_qdot, N_uv + (X_udot - Y_vdot), N_ur - Y_rdot;
- g(q) = -[f_g + f_b; r_g x f_g] with f_g = W R^T e3, f_b = -B R^T e3 (buoyancy at the origin);
- tau = (thrust, 0, 0, tau_x, tau_y, tau_z), thrust = -X_uu u0 |u0| + k_u (u0 - u).

The coefficients are given here again, with the names of docs/plant6dof.md; this module does
not import the core (``core_kwargs`` only names the core's parameters that mean the same).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from typing import Callable, Dict, List, Sequence, Tuple

import numpy as np
from scipy.integrate import solve_ivp

# The quaternion kinematics are the attitude model's reference's (also independent of the core).
from .plant_matrix import quaternion_rate_matrix, rotation, skew

G = 9.81
E3 = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class Coefficients:
    """Prestero's REMUS100 (docs/plant6dof.md), plus the speed loop."""

    m: float = 30.48
    z_g: float = 0.0196
    buoyancy_excess: float = 0.0
    Ixx: float = 0.177
    Iyy: float = 3.45
    Izz: float = 3.45
    X_udot: float = -0.93
    Y_vdot: float = -35.5
    Z_wdot: float = -35.5
    K_pdot: float = -0.0704
    M_qdot: float = -4.88
    N_rdot: float = -4.88
    Y_rdot: float = 1.93
    Z_qdot: float = -1.93
    X_uu: float = -1.62
    Y_vv: float = -131.0
    Z_ww: float = -131.0
    Y_rr: float = 0.632
    Z_qq: float = -0.632
    M_ww: float = 3.18
    N_vv: float = -3.18
    K_pp: float = -0.13
    M_qq: float = -188.0
    N_rr: float = -94.0
    Y_uv: float = -28.6
    Z_uw: float = -28.6
    Y_ur: float = 5.22
    Z_uq: float = -5.22
    M_uw: float = 24.0
    M_uq: float = -2.0
    N_uv: float = -24.0
    N_ur: float = -2.0
    u0: float = 1.5
    speed_gain: float = 10.0

    def but(self, **changes: float) -> "Coefficients":
        return replace(self, **changes)

    def core_kwargs(self) -> Tuple[Dict[str, float], Dict[str, float]]:
        """(PlantParams keywords, SixDofParams keywords) of the core meaning these coefficients."""
        d = asdict(self)
        plant = {k: d.pop(k) for k in ("K_pp", "M_qq", "N_rr", "M_uq", "N_ur", "u0")}
        plant["model"] = "6dof"
        return plant, d


# ----------------------------------------------------------------------------- the matrices

def rigid_body_mass(c: Coefficients) -> np.ndarray:
    r_g = np.array([0.0, 0.0, c.z_g])
    m = np.zeros((6, 6))
    m[:3, :3] = c.m * np.eye(3)
    m[:3, 3:] = -c.m * skew(r_g)
    m[3:, :3] = c.m * skew(r_g)
    m[3:, 3:] = np.diag([c.Ixx, c.Iyy, c.Izz])
    return m


def added_mass(c: Coefficients) -> np.ndarray:
    a = -np.diag([c.X_udot, c.Y_vdot, c.Z_wdot, c.K_pdot, c.M_qdot, c.N_rdot])
    a[1, 5] = a[5, 1] = -c.Y_rdot          # Y_rdot = N_vdot
    a[2, 4] = a[4, 2] = -c.Z_qdot          # Z_qdot = M_wdot
    return a


def mass(c: Coefficients) -> np.ndarray:
    return rigid_body_mass(c) + added_mass(c)


def coriolis(m: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """Fossen's C(nu) of a symmetric 6x6 M: skew-symmetric, nu^T C(nu) nu = 0."""
    v, w = nu[:3], nu[3:]
    p_lin = m[:3, :3] @ v + m[:3, 3:] @ w
    p_ang = m[3:, :3] @ v + m[3:, 3:] @ w
    c = np.zeros((6, 6))
    c[:3, 3:] = -skew(p_lin)
    c[3:, :3] = -skew(p_lin)
    c[3:, 3:] = -skew(p_ang)
    return c


def drag(c: Coefficients, nu: np.ndarray) -> np.ndarray:
    """D(nu): quadratic drag, D(nu) nu = -(X_uu u|u|, Y_vv v|v| + Y_rr r|r|, ...)."""
    u, v, w, p, q, r = np.abs(nu)
    d = np.zeros((6, 6))
    d[0, 0] = c.X_uu * u
    d[1, 1], d[1, 5] = c.Y_vv * v, c.Y_rr * r
    d[2, 2], d[2, 4] = c.Z_ww * w, c.Z_qq * q
    d[3, 3] = c.K_pp * p
    d[4, 2], d[4, 4] = c.M_ww * w, c.M_qq * q
    d[5, 1], d[5, 5] = c.N_vv * v, c.N_rr * r
    return -d


def lift(c: Coefficients, nu: np.ndarray) -> np.ndarray:
    """L(nu): the terms linear in u that are not added mass (body and fin lift)."""
    u = nu[0]
    lm = np.zeros((6, 6))
    lm[1, 1], lm[1, 5] = c.Y_uv, c.Y_ur - c.X_udot
    lm[2, 2], lm[2, 4] = c.Z_uw, c.Z_uq + c.X_udot
    lm[4, 2], lm[4, 4] = c.M_uw + (c.Z_wdot - c.X_udot), c.M_uq + c.Z_qdot
    lm[5, 1], lm[5, 5] = c.N_uv + (c.X_udot - c.Y_vdot), c.N_ur - c.Y_rdot
    return -u * lm


def restoring(c: Coefficients, rot: np.ndarray) -> np.ndarray:
    """g(q) = -[f_g + f_b; r_g x f_g]."""
    weight = c.m * G
    f_g = weight * rot.T @ E3
    f_b = -(weight + c.buoyancy_excess) * rot.T @ E3
    r_g = np.array([0.0, 0.0, c.z_g])
    return -np.concatenate([f_g + f_b, np.cross(r_g, f_g)])


def kinetic_energy(c: Coefficients, nu: np.ndarray) -> float:
    return 0.5 * float(nu @ mass(c) @ nu)


# ----------------------------------------------------------------------------- the ODE

def rhs(c: Coefficients, torque: Sequence[float]) -> Callable[[float, np.ndarray], np.ndarray]:
    """d/dt of y = (q0..q3, u, v, w, p, q, r, x, y, z), the body torque (roll, pitch, yaw) held."""
    mass_matrix = mass(c)
    m_rb, m_a = rigid_body_mass(c), added_mass(c)
    torque = np.asarray(torque, dtype=float)

    def f(_t: float, y: np.ndarray) -> np.ndarray:
        quat, nu = y[0:4], y[4:10]
        rot = rotation(quat)
        thrust = -c.X_uu * c.u0 * abs(c.u0) + c.speed_gain * (c.u0 - nu[0])
        tau = np.concatenate([[thrust, 0.0, 0.0], torque])
        lhs = (coriolis(m_rb, nu) + coriolis(m_a, nu) + drag(c, nu) + lift(c, nu)) @ nu + restoring(c, rot)
        nu_dot = np.linalg.solve(mass_matrix, tau - lhs)
        return np.concatenate([0.5 * quaternion_rate_matrix(nu[3:]) @ quat, nu_dot, rot @ nu[:3]])

    return f


def trajectory(c: Coefficients, y0: Sequence[float], h: float, torques: Sequence[Sequence[float]],
               rtol: float = 1e-10, atol: float = 1e-12) -> List[np.ndarray]:
    """The states after each communication step h, the body torque held over each (one DOP853
    solve per step: the torque jumps at the step boundaries)."""
    y = np.asarray(y0, dtype=float).copy()
    out = []
    for tau in torques:
        sol = solve_ivp(rhs(c, tau), (0.0, h), y, method="DOP853", rtol=rtol, atol=atol)
        if not sol.success:
            raise RuntimeError(sol.message)
        y = sol.y[:, -1].copy()
        y[0:4] /= np.linalg.norm(y[0:4])
        out.append(y.copy())
    return out
