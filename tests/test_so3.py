"""SO(3) toolkit against independent truths: scipy's Rotation, matrix functions, finite differences."""

import math

import numpy as np
import pytest
from scipy.linalg import expm, logm
from scipy.spatial.transform import Rotation

from auvtf import so3

RNG = np.random.default_rng(20261213)


def random_vectors(n, max_angle=math.pi):
    axes = RNG.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    return axes * RNG.uniform(0.0, max_angle, size=(n, 1))


def test_hat_vee_inverse_and_cross_product():
    for v, w in zip(random_vectors(20), random_vectors(20)):
        assert np.allclose(np.array(so3.hat(tuple(v))) @ w, np.cross(v, w), atol=1e-15)
        assert np.allclose(so3.vee(so3.hat(tuple(v))), v, atol=1e-15)


def test_exp_matches_matrix_exponential():
    for v in random_vectors(50):
        assert np.allclose(so3.exp(tuple(v)), expm(np.array(so3.hat(tuple(v)))), atol=1e-13)
    for v in random_vectors(20, max_angle=1e-6):   # series branch
        assert np.allclose(so3.exp(tuple(v)), expm(np.array(so3.hat(tuple(v)))), atol=1e-16)


def test_log_inverts_exp_everywhere_including_near_pi():
    for v in random_vectors(200):
        assert np.allclose(so3.log(so3.exp(tuple(v))), v, atol=1e-12)
    for v in random_vectors(50, max_angle=1e-7):
        assert np.allclose(so3.log(so3.exp(tuple(v))), v, atol=1e-20, rtol=1e-12)
    axes = random_vectors(100, max_angle=1.0)
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    for axis in axes:
        for gap in (1e-6, 1e-7, 1e-9, 1e-12):
            v = axis * (math.pi - gap)
            r = so3.exp(tuple(v))
            rho = np.array(so3.log(r))
            assert np.linalg.norm(rho) <= math.pi
            assert np.allclose(rho, v, atol=1e-9), (gap, rho, v)
            assert np.allclose(so3.exp(tuple(rho)), r, atol=1e-14)


def test_log_matches_scipy_rotvec():
    for v in random_vectors(100):
        r = Rotation.from_rotvec(v).as_matrix()
        assert np.allclose(so3.log(tuple(map(tuple, r))), Rotation.from_matrix(r).as_rotvec(), atol=1e-12)


def test_log_at_the_cut_follows_prev_and_stays_continuous():
    axis = np.array([0.3, -0.5, 0.8])
    axis /= np.linalg.norm(axis)
    r = so3.exp(tuple(math.pi * axis))
    assert np.allclose(so3.log(r, prev=tuple(axis)), math.pi * axis, atol=1e-12)
    assert np.allclose(so3.log(r, prev=tuple(-axis)), -math.pi * axis, atol=1e-12)
    # A trajectory approaching the cut: every sample continuous with its predecessor.
    prev = None
    for angle in np.linspace(3.0, math.pi, 400):
        rho = so3.log(so3.exp(tuple(angle * axis)), prev)
        if prev is not None:
            assert np.linalg.norm(np.subtract(rho, prev)) < 1e-3
        prev = rho


def test_right_jacobian_by_finite_differences():
    # exp(v + dv) ~ exp(v) exp(J_r(v) dv)
    for v in random_vectors(30, max_angle=3.0):
        jr = np.array(so3.right_jacobian(tuple(v)))
        ex = np.array(so3.exp(tuple(v)))
        num = np.zeros((3, 3))
        h = 1e-6
        for k in range(3):
            dv = np.zeros(3)
            dv[k] = h
            plus = np.array(so3.exp(tuple(v + dv)))
            minus = np.array(so3.exp(tuple(v - dv)))
            num[:, k] = np.array(so3.vee(tuple(map(tuple, ex.T @ (plus - minus) / (2 * h)))))
        assert np.allclose(jr, num, atol=1e-8)
        assert np.allclose(np.array(so3.right_jacobian_inv(tuple(v))) @ jr, np.eye(3), atol=1e-12)
        assert np.allclose(jr @ v, v, atol=1e-14)     # J_r(rho) rho = rho (Theorem 1 simplification)


def test_quaternion_round_trip_and_sign():
    for v in random_vectors(200):
        r = so3.exp(tuple(v))
        q = so3.quat_from_matrix(r)
        assert q[0] >= 0.0
        assert abs(sum(c * c for c in q) - 1.0) < 1e-15
        assert np.allclose(so3.matrix_from_quat(q), r, atol=1e-15)
        sq = Rotation.from_matrix(np.array(r)).as_quat()   # scalar last
        sq = np.roll(sq, 1) * (1 if sq[3] >= 0 else -1)
        assert np.allclose(q, sq, atol=1e-14)


def test_euler_zyx_round_trip_and_gimbal_lock():
    for phi, theta, psi in RNG.uniform([-3.1, -1.5, -3.1], [3.1, 1.5, 3.1], size=(100, 3)):
        r = so3.from_euler_zyx(phi, theta, psi)
        assert np.allclose(so3.euler_zyx(r), (phi, theta, psi), atol=1e-12)
        assert np.allclose(Rotation.from_euler("ZYX", [psi, theta, phi]).as_matrix(), r, atol=1e-15)
    for theta in (math.pi / 2, -math.pi / 2):
        for phi, psi in ((0.0, 0.7), (0.4, -1.2), (-2.0, 3.0)):
            r = so3.from_euler_zyx(phi, theta, psi)
            angles = so3.euler_zyx(r)
            assert all(math.isfinite(a) for a in angles)
            assert abs(angles[0]) == 0.0 and abs(angles[1] - theta) < 1e-7
            assert np.allclose(so3.from_euler_zyx(*angles), r, atol=1e-12)


def test_solve3_and_orthonormality_error():
    a = RNG.normal(size=(3, 3))
    b = RNG.normal(size=3)
    assert np.allclose(so3.solve3(tuple(map(tuple, a)), tuple(b)), np.linalg.solve(a, b), atol=1e-12)
    assert abs(so3.det3(tuple(map(tuple, a))) - np.linalg.det(a)) < 1e-12
    assert so3.orthonormality_error(so3.exp((0.3, 0.2, -1.0))) < 1e-15
    with pytest.raises(ZeroDivisionError):
        so3.solve3(((1.0, 2.0, 3.0), (2.0, 4.0, 6.0), (0.0, 0.0, 1.0)), (1.0, 1.0, 1.0))


def test_logm_agrees_for_generic_rotation():
    r = so3.exp((0.4, -1.1, 0.7))
    assert np.allclose(so3.hat(so3.log(r)), np.real(logm(np.array(r))), atol=1e-12)


def test_matrix_products_match_numpy():
    a = tuple(map(tuple, RNG.normal(size=(3, 3))))
    b = tuple(map(tuple, RNG.normal(size=(3, 3))))
    assert np.allclose(so3.matmul(a, b), np.array(a) @ np.array(b), atol=1e-14)
    assert np.allclose(so3.matmul_tn(a, b), np.array(a).T @ np.array(b), atol=1e-14)
    assert np.allclose(so3.matmul_nt(a, b), np.array(a) @ np.array(b).T, atol=1e-14)
    assert np.allclose(so3.matvec(a, b[0]), np.array(a) @ np.array(b[0]), atol=1e-14)
    assert np.allclose(so3.matvec_t(a, b[0]), np.array(a).T @ np.array(b[0]), atol=1e-14)
