"""Transverse-function kinematics: the errata-corrected Omega and E, checked numerically."""

import math

import numpy as np
import pytest

from auvtf import so3
from auvtf.transverse import (TransverseKinematics, quaternion_signal, rho_signal, transverse_omega,
                              transverse_rotation)

RNG = np.random.default_rng(7)


def arr(m):
    return np.array(m, dtype=float)


@pytest.mark.parametrize("eps", [0.01, 0.1, 0.8, 2.0, 5.0])
def test_omega_is_vee_of_f_transpose_df(eps):
    h = 1e-6
    for alpha in RNG.uniform(-4, 4, size=10):
        df = (arr(transverse_rotation(alpha + h, eps)) - arr(transverse_rotation(alpha - h, eps))) / (2 * h)
        num = arr(transverse_rotation(alpha, eps)).T @ df
        assert np.allclose(num, -num.T, atol=1e-8)            # skew: f^T df is in so(3)
        assert np.allclose(so3.vee(tuple(map(tuple, num))), transverse_omega(alpha, eps), atol=1e-8)


def test_printed_omega_sign_is_wrong():
    """The paper prints +sin(a) sin(eps) as the third entry (erratum); the derivative says minus."""
    eps, alpha, h = 0.5, 0.7, 1e-6
    df = (arr(transverse_rotation(alpha + h, eps)) - arr(transverse_rotation(alpha - h, eps))) / (2 * h)
    third = (arr(transverse_rotation(alpha, eps)).T @ df)[1, 0]
    assert third == pytest.approx(-math.sin(alpha) * math.sin(eps), abs=1e-8)
    assert abs(third - math.sin(alpha) * math.sin(eps)) > 0.1


def test_f_is_rotation_by_eps_about_axis():
    eps, alpha = 0.3, 1.1
    f = transverse_rotation(alpha, eps)
    assert so3.angle_of(f) == pytest.approx(eps, abs=1e-15)
    assert np.allclose(arr(f) @ [0, math.sin(alpha), math.cos(alpha)], [0, math.sin(alpha), math.cos(alpha)])


@pytest.mark.parametrize("eps", np.linspace(0.001, 2 * math.pi - 0.001, 25))
def test_E_invertible_with_det_minus_one_minus_cos_eps(eps):
    kin = TransverseKinematics(eps, math.pi / 2)
    for alpha in RNG.uniform(-4, 4, size=5):
        r_e = so3.exp(tuple(RNG.normal(size=3)))
        _, g = kin.error(r_e, alpha)
        e = kin.jacobian(g, alpha)
        assert so3.det3(e) == pytest.approx(-(1 - math.cos(eps)), rel=1e-9, abs=1e-15)
        assert np.linalg.cond(arr(e)) < 1e12


def test_eps_outside_open_interval_rejected():
    """The kinematics take a signed eps (eq. 19): 0 < abs(eps) < 2 pi."""
    for bad in (0.0, -0.0, 2 * math.pi, -2 * math.pi, 7.0, -7.0, math.nan):
        with pytest.raises(ValueError, match="eps"):
            TransverseKinematics(bad, 0.0)


def test_negative_eps_is_alpha_shifted_by_pi():
    """f_(-eps)(a) = f_eps(a + pi), so flipping eps's sign equals shifting alpha and alpha_d by pi:
    rho and E of the two descriptions agree."""
    rng = np.random.default_rng(7)
    for _ in range(20):
        eps, alpha, alpha_d = rng.uniform(0.01, 3.0), rng.uniform(-4, 4), rng.uniform(-4, 4)
        r_e = so3.exp(tuple(rng.normal(size=3) * 0.7))
        neg, shifted = TransverseKinematics(-eps, alpha_d), TransverseKinematics(eps, alpha_d + math.pi)
        rho_n, g_n = neg.error(r_e, alpha)
        rho_s, g_s = shifted.error(r_e, alpha + math.pi)
        assert np.allclose(rho_n, rho_s, atol=1e-12)
        # E = G [e2, e3, -Omega]: e2, e3 columns and the alpha column agree as well.
        assert np.allclose(arr(neg.jacobian(g_n, alpha)), arr(shifted.jacobian(g_s, alpha + math.pi)), atol=1e-12)


def test_z_dot_equals_z_hat_E_u_plus_mu_by_finite_differences():
    """z(t) = R_e(t) f(a(t))^T f(a_d) with R_e_dot = R_e S(omega), a_dot = u3."""
    eps, alpha_d = 0.4, math.pi / 2
    kin = TransverseKinematics(eps, alpha_d)
    f_d = arr(transverse_rotation(alpha_d, eps))
    for _ in range(10):
        r_e = arr(so3.exp(tuple(RNG.normal(size=3))))
        alpha = RNG.uniform(-3, 3)
        p, wy, wz, adot = RNG.normal(size=4)
        omega = np.array([p, wy, wz])

        def z_of(t):
            r = r_e @ arr(so3.exp(tuple(t * omega)))
            return r @ arr(transverse_rotation(alpha + t * adot, eps)).T @ f_d

        h = 1e-6
        z_dot = (z_of(h) - z_of(-h)) / (2 * h)
        _, g = kin.error(tuple(map(tuple, r_e)), alpha)
        e = arr(kin.jacobian(g, alpha))
        w = e @ [wy, wz, adot] + np.array(kin.drift(g, p))
        assert np.allclose(z_dot, z_of(0) @ arr(so3.hat(tuple(w))), atol=1e-8)


def integrate_kinematic_loop(eps, k1, roll_rate, t_end, dt, error_of=rho_signal):
    """RK4 of R_e_dot = R_e S([p, u1, u2]), alpha_dot = u3 under u = E^-1(-k1 e - mu)."""
    kin = TransverseKinematics(eps, math.pi / 2)
    gain = (k1, k1, k1)

    def rhs(rv, alpha):
        r = so3.exp(rv)
        u, _, _ = kin.control(r, alpha, roll_rate, gain, error_of)
        # d/dt of the rotation vector of R_e with R_e_dot = R_e S(w): J_r^-1 w
        w = (roll_rate, u[0], u[1])
        return so3.matvec(so3.right_jacobian_inv(rv), w), u[2]

    rv = (0.9, -0.6, 0.4)
    alpha = 0.15
    rho0, _ = kin.error(so3.exp(rv), alpha)
    out = [(0.0, rho0)]
    n = int(round(t_end / dt))
    for k in range(n):
        k1v, k1a = rhs(rv, alpha)
        k2v, k2a = rhs(tuple(a + 0.5 * dt * b for a, b in zip(rv, k1v)), alpha + 0.5 * dt * k1a)
        k3v, k3a = rhs(tuple(a + 0.5 * dt * b for a, b in zip(rv, k2v)), alpha + 0.5 * dt * k2a)
        k4v, k4a = rhs(tuple(a + dt * b for a, b in zip(rv, k3v)), alpha + dt * k3a)
        rv = tuple(a + dt / 6 * (b1 + 2 * b2 + 2 * b3 + b4) for a, b1, b2, b3, b4 in zip(rv, k1v, k2v, k3v, k4v))
        alpha += dt / 6 * (k1a + 2 * k2a + 2 * k3a + k4a)
        out.append(((k + 1) * dt, kin.error(so3.exp(rv), alpha)[0]))
    return out


@pytest.mark.parametrize("roll_rate", [0.0, 0.05])
def test_kinematic_only_loop_gives_rho_dot_minus_k1_rho(roll_rate):
    k1 = 0.5
    traj = integrate_kinematic_loop(eps=0.5, k1=k1, roll_rate=roll_rate, t_end=6.0, dt=0.002)
    rho0 = np.array(traj[0][1])
    for t, rho in traj[::300]:
        assert np.allclose(rho, rho0 * math.exp(-k1 * t), atol=1e-8), t


def test_quaternion_signal_is_vector_part_of_z_quaternion():
    for v in RNG.normal(size=(20, 3)):
        v = v / np.linalg.norm(v) * RNG.uniform(0, math.pi)
        q = so3.quat_from_matrix(so3.exp(tuple(v)))
        assert np.allclose(quaternion_signal(tuple(v)), q[1:], atol=1e-14)
