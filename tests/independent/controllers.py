"""The three controllers' laws of the specification in numpy/scipy, for the tests.

Written from docs/controller.md: the laws, the IT2-FLS and the comparison controllers (with the
rate command limit and the sign rule of eps, which the core adds to the paper). The formulation differs from
the core's on purpose: f(alpha) by scipy's matrix exponential (not Rodrigues), rho and the
quaternion of z by scipy's ``Rotation`` (not the core's log), E^-1 by ``numpy.linalg.solve``
(not Cramer's rule), the IT2-FLS by direct products of the membership functions in extended
precision (not one shifted exponential per rule), the sample-to-sample updates by a general ODE
solver (not the closed-form zero-order-hold solutions). Nothing here imports the core.

Parameters are passed as plain mappings with the core's parameter names (the public names of the
FMU parameters), so that the same numbers reach both.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Dict, Mapping, Optional, Sequence, Tuple

import numpy as np
from scipy.integrate import solve_ivp
from scipy.linalg import expm
from scipy.spatial.transform import Rotation

E1, E2, E3 = np.eye(3)
Params = Mapping[str, float]


def skew(v: Sequence[float]) -> np.ndarray:
    x, y, z = v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def desired(theta_d: float, psi_d: float) -> np.ndarray:
    """R_d = Rz(psi_d) Ry(theta_d)."""
    return rot_z(psi_d) @ rot_y(theta_d)


# ----------------------------------------------------------------------------- kinematic loop

def transverse(alpha: complex, eps: float) -> np.ndarray:
    """f(alpha) = exp(eps (sin a S(e2) + cos a S(e3))) (complex alpha for the complex step)."""
    gen = np.sin(alpha) * skew(E2).astype(complex) + np.cos(alpha) * skew(E3).astype(complex)
    return expm(eps * gen)


def omega_closed_form(alpha: float, eps: float) -> np.ndarray:
    """Omega(alpha) = [1 - cos eps, cos a sin eps, -sin a sin eps] (the specification's erratum)."""
    return np.array([1.0 - math.cos(eps), math.cos(alpha) * math.sin(eps), -math.sin(alpha) * math.sin(eps)])


def omega_by_complex_step(alpha: float, eps: float, step: float = 1e-20) -> np.ndarray:
    """vee(f(a)^T df/da), df/da = Im f(a + i step) / step (no cancellation, exact to rounding)."""
    f = transverse(alpha, eps).real
    df = transverse(alpha + 1j * step, eps).imag / step
    m = f.T @ df
    return np.array([m[2, 1], m[0, 2], m[1, 0]])


@dataclass
class Kinematics:
    """What the kinematic loop computes at one sample."""

    rho: np.ndarray          # vee(log z)
    v_r: np.ndarray          # sign(q0) q_v of z's unit quaternion
    jac: np.ndarray          # E
    mu: np.ndarray
    u: np.ndarray            # [omega_y_c, omega_z_c, alpha_dot], after the rate command limit
    eps: float               # signed eps used
    err: np.ndarray          # vee(log(R_d^T R))


def eps_sign_rule(sign: int, theta_d: float, rot: np.ndarray) -> int:
    """eq. (19) at a setpoint change: eps = -abs(eps) sgn(theta_d - theta), a tie keeps the sign."""
    theta = math.asin(max(-1.0, min(1.0, -rot[2, 0])))
    if theta_d > theta:
        return -1
    if theta_d < theta:
        return 1
    return sign


def kinematic_law(rot: np.ndarray, p: float, r_d: np.ndarray, alpha: float, eps: float,
                  alpha_d: float, gain: Sequence[float], signal: str, rate_limit: float) -> Kinematics:
    """u = E^-1 (-K e - mu), e = rho ('rho') or v_R ('quaternion'), then scaled as a whole so that
    the larger commanded rate is at most ``rate_limit`` (0: no limit)."""
    r_e = r_d.T @ rot
    f_a, f_d = transverse(alpha, eps).real, transverse(alpha_d, eps).real
    g = f_d.T @ f_a
    z = r_e @ f_a.T @ f_d
    zr = Rotation.from_matrix(z)
    rho = zr.as_rotvec()
    x, y, zq, w = zr.as_quat()
    v_r = (1.0 if w >= 0.0 else -1.0) * np.array([x, y, zq])
    jac = g @ np.column_stack([E2, E3, -omega_closed_form(alpha, eps)])
    mu = g @ (p * E1)
    e = rho if signal == "rho" else v_r
    u = np.linalg.solve(jac, -np.asarray(gain) * e - mu)
    big = max(abs(u[0]), abs(u[1]))
    if rate_limit > 0.0 and big > rate_limit:
        u = u * (rate_limit / big)
    return Kinematics(rho, v_r, jac, mu, u, eps, Rotation.from_matrix(r_e).as_rotvec())


# ----------------------------------------------------------------------------- IT2-FLS

#: (m1, m2, m3) per input: centers m1 - m2 i (i = 0..4), widths m3 (section 5).
GRAVITY_INPUTS = ((1.0, 0.5, 0.25), (1.0, 0.5, 0.25), (0.2, 0.1, 0.05), (1.0, 0.5, 0.25), (1.0, 0.5, 0.25))
EULER_INPUTS = ((1.0, 0.5, 0.25), (1.0, 0.5, 0.25), (0.2, 0.1, 0.05), (2 * math.pi, math.pi, math.pi / 2),
                (math.pi, math.pi / 2, math.pi / 4))


def fls_input(rot: np.ndarray, w: np.ndarray, kind: str) -> np.ndarray:
    """[p, q, r, g_x, g_y] with g = R^T e3, or [p, q, r, phi, theta] (Z-Y-X)."""
    if kind == "gravity":
        g = rot.T @ E3
        return np.array([w[0], w[1], w[2], g[0], g[1]])
    phi = math.atan2(rot[2, 1], rot[2, 2])
    theta = math.asin(max(-1.0, min(1.0, -rot[2, 0])))
    return np.array([w[0], w[1], w[2], phi, theta])


def fls_basis(x: np.ndarray, kind: str, kappa: float, rules: int = 5) -> np.ndarray:
    """Nie-Tan basis xi_i = (f_lo_i + f_up_i) / sum_k (f_lo_k + f_up_k), products of Gaussians
    evaluated in long double (no underflow for the states the tests use)."""
    table = GRAVITY_INPUTS if kind == "gravity" else EULER_INPUTS
    f = []
    for i in range(rules):
        up = lo = np.longdouble(1.0)
        for xj, (m1, m2, m3) in zip(x, table):
            d = (np.longdouble(xj) - np.longdouble(m1 - m2 * i)) / np.longdouble(m3)
            up *= np.exp(-d * d)
            lo *= np.exp(-(d / np.longdouble(kappa)) ** 2)
        f.append(lo + up)
    f = np.array(f, dtype=np.longdouble)
    total = f.sum()
    if total == 0.0:
        return np.full(rules, 1.0 / rules)
    return (f / total).astype(float)


# ----------------------------------------------------------------------------- the dynamic loops

def proposed_torque(prm: Params, e_w: np.ndarray, omega_c_dot: np.ndarray, theta: np.ndarray,
                    xi: np.ndarray, lam: np.ndarray, x: np.ndarray) -> np.ndarray:
    """tau = -k3 e_w - Theta^T xi + J0 d/dt(omega_c) - lambda + B x; Theta is 5 x 2."""
    j0 = np.diag([prm["J0_y"], prm["J0_z"]])
    return -prm["k3"] * e_w - theta.T @ xi + j0 @ omega_c_dot - lam + prm["B"] * x


def nominal_moment(plant: Params, rot: np.ndarray, w: np.ndarray) -> np.ndarray:
    """n(R, omega): the plant's pitch and yaw moment without tau and tau_d (section 2's rows:
    coupling, damping, restoring), from the specification's coefficients in ``plant``."""
    p, q, r = w
    c = plant["rigid_body"] + plant["added_mass"]
    g = rot.T @ E3
    pitch = c * p * r - plant["pitch_quadratic"] * q * abs(q) - plant["pitch_linear"] * plant["u0"] * q \
        + plant["zgW"] * np.cross(E3, g)[1]
    yaw = -c * p * q - plant["yaw_quadratic"] * r * abs(r) - plant["yaw_linear"] * plant["u0"] * r \
        + plant["zgW"] * np.cross(E3, g)[2]
    return np.array([pitch, yaw])


def comparison1_torque(prm: Params, n: np.ndarray, e_w: np.ndarray, omega_c_dot: np.ndarray,
                       jac: np.ndarray, v_r: np.ndarray) -> np.ndarray:
    """tau = -n + J0 d/dt(omega_c) - K2 e_w - B_E^T v_R, B_E the first two columns of E."""
    j0 = np.diag([prm["J0_y"], prm["J0_z"]])
    k2 = np.diag([prm["K2_y"], prm["K2_z"]])
    return -n + j0 @ omega_c_dot - k2 @ e_w - jac[:, :2].T @ v_r


def comparison2_torque(prm: Params, d_hat: np.ndarray, chi: np.ndarray, e_w: np.ndarray,
                       omega_c_dot: np.ndarray, jac: np.ndarray, v_r: np.ndarray) -> np.ndarray:
    """tau = J0 d/dt(omega_c) - K_w (e_w - chi) - d_hat - B_E^T v_R."""
    j0 = np.diag([prm["J0_y"], prm["J0_z"]])
    return j0 @ omega_c_dot - prm["K_w"] * (e_w - chi) - d_hat - jac[:, :2].T @ v_r


def observer_estimate(prm: Params, s: np.ndarray, w_yz: np.ndarray) -> np.ndarray:
    """d_hat = s + L J0 omega_yz."""
    return s + prm["L"] * np.array([prm["J0_y"], prm["J0_z"]]) * w_yz


# ----------------------------------------------------------------------------- across a sample

def integrate(f: Callable[[float, np.ndarray], np.ndarray], y0: np.ndarray, h: float) -> np.ndarray:
    sol = solve_ivp(f, (0.0, h), np.asarray(y0, dtype=float), method="DOP853", rtol=1e-13, atol=1e-15)
    if not sol.success:
        raise RuntimeError(sol.message)
    return sol.y[:, -1]


def robust_filter_after(prm: Params, x: np.ndarray, e_w: np.ndarray, h: float) -> np.ndarray:
    """x_dot = -A1 x + B e_w over h, e_w held."""
    return integrate(lambda _t, y: -prm["A1"] * y + prm["B"] * e_w, x, h)


def fls_weights_after(prm: Params, theta: np.ndarray, xi: np.ndarray, e_w: np.ndarray, h: float) -> np.ndarray:
    """Theta_dot = Gamma (xi e_w^T - 2 beta Theta) over h, xi and e_w held; Theta 5 x 2."""
    def f(_t, y):
        th = y.reshape(theta.shape)
        return (prm["Gamma"] * (np.outer(xi, e_w) - 2.0 * prm["beta"] * th)).ravel()
    return integrate(f, theta.ravel(), h).reshape(theta.shape)


def lambda_after(prm: Params, lam: np.ndarray, e_w: np.ndarray, dtau: np.ndarray, h: float) -> np.ndarray:
    """eq. (29) with Remark 3 over h: e_w while not saturated, else the singular system (0 in
    the dead zone |lambda| < eps_lam)."""
    if np.linalg.norm(dtau) <= prm["dtau_tol"]:
        return integrate(lambda _t, y: e_w, lam, h)

    floor = prm["eps_lam"]
    if lam @ lam < floor * floor:
        return np.asarray(lam, dtype=float)

    def f(_t, y):
        return -prm["K_lam"] * y - (e_w @ dtau) / (y @ y) * y + e_w

    def reaches_dead_zone(_t, y):
        return y @ y - floor * floor
    reaches_dead_zone.terminal = True
    sol = solve_ivp(f, (0.0, h), np.asarray(lam, dtype=float), method="DOP853", rtol=1e-13, atol=1e-15,
                    events=reaches_dead_zone)
    if sol.status < 0:
        raise RuntimeError(sol.message)
    return sol.y[:, -1]                    # at the dead zone it stays there (lambda_dot = 0)


def observer_state_after(prm: Params, s: np.ndarray, w_yz: np.ndarray, tau_applied: np.ndarray,
                         h: float) -> np.ndarray:
    """s_dot = -L s - L (L J0 omega_yz + tau_applied), omega and tau held."""
    j0 = np.array([prm["J0_y"], prm["J0_z"]])
    L = prm["L"]
    return integrate(lambda _t, y: -L * y - L * (L * j0 * w_yz + tau_applied), s, h)


def chi_after(prm: Params, chi: np.ndarray, e_w: np.ndarray, dtau: np.ndarray, h: float) -> np.ndarray:
    """chi_dot = -K_chi chi - ((|e_w^T dtau| + dtau^T dtau / 2) / |chi|^2) chi + dtau for
    |chi| >= sigma; inside, -K_chi chi + dtau ('input', the default) or 0 ('freeze')."""
    if np.linalg.norm(dtau) <= prm["dtau_tol"]:
        dtau = np.zeros(2)
    drive = abs(e_w @ dtau) + 0.5 * dtau @ dtau

    def f(_t, y):
        n2 = y @ y
        if n2 >= prm["sigma"] ** 2:
            return -prm["K_chi"] * y - drive / n2 * y + dtau
        if prm["chi_deadzone"] == "input":
            return -prm["K_chi"] * y + dtau
        return np.zeros(2)
    return integrate(f, chi, h)


def rate_derivative(prev: np.ndarray, omega_c_prev: np.ndarray, omega_c: np.ndarray, h: float,
                    filter_time: float) -> np.ndarray:
    """Backward difference of omega_c over the sample, low-passed: y += h / (T + h) (raw - y)."""
    raw = (omega_c - omega_c_prev) / h
    if filter_time <= 0.0:
        return raw
    return prev + h / (filter_time + h) * (raw - prev)


def alpha_after(alpha: float, alpha_dot: float, h: float, substeps: int,
                law: Optional[Callable[[float], float]] = None) -> float:
    """Forward Euler with ``substeps`` steps; the first uses the alpha_dot of the previous
    sample, each further one ``law(alpha)`` (the kinematic law at the previous sample's attitude)."""
    dt = h / substeps
    a = alpha + dt * alpha_dot
    for _ in range(substeps - 1):
        a += dt * law(a)
    return a


def spec_values(params: object) -> Dict[str, float]:
    """The parameters of a core parameter dataclass as a plain mapping (its public field names)."""
    return {k: getattr(params, k) for k in params.__dataclass_fields__}  # type: ignore[attr-defined]
