"""auvtf.so3 where mutation testing found no test looking (docs/mutation.md): half-turns and
near-pi rotations, the small-angle series, non-orthonormal matrices, det(a) = 1 and singular
systems.

The truths are independent of the core: scipy's Rotation (another implementation of the
rotation-vector and quaternion maps), numpy's Frobenius norm and linear solver, and the Taylor
series of the right Jacobians' coefficients written out from their closed forms
((1 - cos t)/t^2 = sum (-1)^k t^2k/(2k+2)!, (t - sin t)/t^3 = sum (-1)^k t^2k/(2k+3)!, and
1/t^2 - cot(t/2)/(2t) = 1/12 + t^2/720 + t^4/30240 + ... from the Laurent series of cot).
Fast, in process.
"""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from auvtf import so3

RNG = np.random.default_rng(20261215)


def _tup(m):
    return tuple(tuple(float(x) for x in row) for row in m)


def _skew(v):
    x, y, z = v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def _unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


HALF_TURN_AXES = [(1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 1, 0), (1, 0, -1), (0, -1, 1), (1, 2, 3), (-3, 1, 2)]


@pytest.mark.parametrize("axis", HALF_TURN_AXES)
def test_quaternion_of_a_half_turn(axis):
    # q = (0, n) (or -(0, n): the same rotation; the sign is free at q0 = 0).
    n = _unit(axis)
    r = Rotation.from_rotvec(math.pi * n).as_matrix()
    q = np.array(so3.quat_from_matrix(_tup(r)))
    assert abs(q[0]) < 1e-12
    assert np.allclose(q[1:], n, atol=1e-12) or np.allclose(q[1:], -n, atol=1e-12)


def test_quaternion_of_random_rotations_in_every_branch():
    # Rotations near a half-turn about x, y and z (Shepperd's x/y/z branches) and generic ones.
    vecs = [a * _unit(RNG.normal(size=3)) for a in RNG.uniform(0.0, math.pi, 40)]
    vecs += [(math.pi - d) * _unit(ax + 0.2 * RNG.normal(size=3)) for d in (0.3, 0.05)
             for ax in np.eye(3)]
    for v in vecs:
        rot = Rotation.from_rotvec(v)
        x, y, z, w = rot.as_quat()
        expected = np.array([w, x, y, z]) * (1.0 if w >= 0 else -1.0)
        assert np.allclose(so3.quat_from_matrix(_tup(rot.as_matrix())), expected, atol=1e-12)


@pytest.mark.parametrize("angle", [2.1, 2.5, 3.0, math.pi - 1e-3, math.pi - 1e-6])
def test_log_near_pi_is_scipys_rotation_vector(angle):
    for _ in range(12):
        v = angle * _unit(RNG.normal(size=3))
        r = Rotation.from_rotvec(v).as_matrix()
        assert np.allclose(so3.log(_tup(r)), v, rtol=0.0, atol=1e-8)
        assert so3.angle_of(_tup(r)) == pytest.approx(angle, abs=1e-8)


@pytest.mark.parametrize("angle", [3e-6, 4e-5, 9.9e-5])
def test_log_below_the_small_angle_threshold(angle):
    # Relative accuracy 1e-10 (the series angle/sin(angle) = 1 + angle^2/6 + ... must be right).
    for _ in range(6):
        v = angle * _unit(RNG.normal(size=3))
        r = Rotation.from_rotvec(v).as_matrix()
        assert np.allclose(so3.log(_tup(r)), v, rtol=1e-10, atol=0.0)


def test_angle_of_random_rotations():
    for _ in range(30):
        v = RNG.uniform(0.0, math.pi) * _unit(RNG.normal(size=3))
        assert so3.angle_of(_tup(Rotation.from_rotvec(v).as_matrix())) == pytest.approx(np.linalg.norm(v), abs=1e-12)


def _atol(t):
    """Below the 1e-4 threshold the core uses the series (exact to rounding); above it the closed
    form, whose 1 - cos t cancels: about 1e-16 / t^2 relative in the coefficient."""
    return 1e-15 if t < 1e-4 else 1e-15 + 1e-16 / t


def _series_a(t):
    return sum((-1) ** k * t ** (2 * k) / math.factorial(2 * k + 2) for k in range(8))


def _series_b(t):
    return sum((-1) ** k * t ** (2 * k) / math.factorial(2 * k + 3) for k in range(8))


@pytest.mark.parametrize("t", [1e-6, 3e-5, 9.9e-5, 1e-3, 0.3])
def test_right_jacobian_against_its_series(t):
    for _ in range(4):
        v = t * _unit(RNG.normal(size=3))
        s = _skew(v)
        expected = np.eye(3) - _series_a(t) * s + _series_b(t) * s @ s
        assert np.allclose(so3.right_jacobian(tuple(v)), expected, rtol=0.0, atol=_atol(t))


@pytest.mark.parametrize("t", [1e-6, 3e-5, 9.9e-5, 1e-3])
def test_right_jacobian_inverse_against_its_series(t):
    for _ in range(4):
        v = t * _unit(RNG.normal(size=3))
        s = _skew(v)
        b = 1.0 / 12.0 + t * t / 720.0 + t ** 4 / 30240.0
        expected = np.eye(3) + 0.5 * s + b * s @ s
        got = np.array(so3.right_jacobian_inv(tuple(v)))
        assert np.allclose(got, expected, rtol=0.0, atol=_atol(t))
        assert np.allclose(got @ np.array(so3.right_jacobian(tuple(v))), np.eye(3), rtol=0.0, atol=_atol(t))


def test_orthonormality_error_is_the_frobenius_norm():
    for scale in (1e-6, 1e-3, 0.3, 2.0):
        for _ in range(10):
            a = np.eye(3) + scale * RNG.normal(size=(3, 3))
            expected = np.linalg.norm(a.T @ a - np.eye(3), "fro")
            assert so3.orthonormality_error(_tup(a)) == pytest.approx(expected, rel=1e-9, abs=1e-300)


def test_solve3_against_numpy():
    b = (0.3, -1.2, 2.5)
    assert so3.solve3(_tup(np.eye(3)), b) == pytest.approx(b, abs=1e-15)            # det = 1
    a = np.array([[2.0, 1.0, 0.0], [1.0, 1.0, 0.0], [0.0, 0.0, 1.0]])               # det = 1, not I
    assert so3.solve3(_tup(a), b) == pytest.approx(np.linalg.solve(a, b), abs=1e-14)
    for _ in range(10):
        a = RNG.normal(size=(3, 3)) + 3.0 * np.eye(3)
        assert so3.solve3(_tup(a), b) == pytest.approx(np.linalg.solve(a, b), rel=1e-12, abs=1e-12)


def test_solve3_refuses_a_singular_matrix():
    with pytest.raises(ZeroDivisionError):
        so3.solve3(((1.0, 2.0, 3.0), (2.0, 4.0, 6.0), (0.0, 1.0, 1.0)), (1.0, 2.0, 3.0))


@pytest.mark.parametrize("axis", [(1, 0, 0), (0, 1, 0), (0, 0, 1)])
@pytest.mark.parametrize("angle", [2.2, 3.0, math.pi - 1e-4])
def test_log_near_pi_about_a_coordinate_axis(axis, angle):
    # Exact zeros in the skew part and in n n^T: each axis' branch of the near-pi formula.
    v = angle * np.array(axis, dtype=float)
    r = Rotation.from_rotvec(v).as_matrix()
    assert np.allclose(so3.log(_tup(r)), v, rtol=0.0, atol=1e-8)


@pytest.mark.parametrize("axis", [(1, 1, 0), (1, -2, 2), (0, 1, 1)])
def test_log_at_the_cut_takes_the_side_of_prev(axis):
    # At angle pi, rho and -rho are the same rotation; log(r, prev) must be the one with
    # rho . prev > 0 (docstring, paper Remark 1).
    n = _unit(axis)
    r = Rotation.from_rotvec(math.pi * n).as_matrix()
    prevs = [(0.3, 1.0, -0.6), (-0.2, -1.0, 0.7), (1.0, -0.3, 0.2), (-1.0, 0.4, 0.9), (0.1, -0.5, 1.0)]
    checked = 0
    for prev in map(np.array, prevs):
        if abs(np.dot(n, prev)) < 0.1:
            continue
        rho = np.array(so3.log(_tup(r), tuple(prev)))
        side = 1.0 if np.dot(n, prev) > 0 else -1.0
        assert np.allclose(rho, side * math.pi * n, atol=1e-7)
        checked += 1
    assert checked >= 3


def test_quaternion_of_a_scaled_rotation_is_unit():
    # The docstring promises a unit quaternion; a matrix 1 % off a rotation must still give one.
    for _ in range(10):
        r = 1.01 * Rotation.from_rotvec(RNG.uniform(0.0, math.pi) * _unit(RNG.normal(size=3))).as_matrix()
        assert np.linalg.norm(so3.quat_from_matrix(_tup(r))) == pytest.approx(1.0, abs=1e-14)


def test_solve3_singular_message():
    with pytest.raises(ZeroDivisionError, match=r"^singular 3x3 matrix$"):
        so3.solve3(((0.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)), (1.0, 2.0, 3.0))


@pytest.mark.parametrize("t", [3e-6, 4e-5, 9.9e-5])
def test_exp_below_the_small_angle_threshold(t):
    # The skew part of exp(v) is (sin t / t) S(v): relative accuracy 1e-12 (the series sin t / t
    # = 1 - t^2/6 + ... must be right); the whole matrix is scipy's to rounding.
    for _ in range(6):
        v = t * _unit(RNG.normal(size=3))
        r = np.array(so3.exp(tuple(v)))
        assert np.allclose(r, Rotation.from_rotvec(v).as_matrix(), rtol=0.0, atol=2e-16)
        a = sum((-1) ** k * t ** (2 * k) / math.factorial(2 * k + 1) for k in range(6))
        assert np.allclose(0.5 * (r - r.T), a * _skew(v), rtol=1e-12, atol=0.0)


@pytest.mark.parametrize("axis", [(1, 1, 0), (1, -2, 2), (0, 1, 1)])
def test_log_at_the_cut_without_prev_is_a_rotation_vector_of_norm_pi(axis):
    n = _unit(axis)
    rho = np.array(so3.log(_tup(Rotation.from_rotvec(math.pi * n).as_matrix())))
    assert np.allclose(rho, math.pi * n, atol=1e-7) or np.allclose(rho, -math.pi * n, atol=1e-7)
