"""The transverse-function pieces the trajectory tests do not pin down (the transverse survivors
of the mutation run).

Truths used: the unit quaternion of exp(rho) written out, (cos(t/2), sin(t/2) rho / t), on rho
well inside the series branch (t < 1e-4) and at rho = 0; the continuity rule at the cut (at an
attitude error of exactly pi, +rho and -rho are the same rotation and rho takes the side of the
previous value, paper Remark 1); and the defining equation of the kinematic law,
E u = -diag(gain) e(rho) - mu, with a different gain on each axis.
"""
from __future__ import annotations

import math

import pytest

from auvtf import so3
from auvtf.transverse import TransverseKinematics, quaternion_signal, rho_signal

EPS, ALPHA_D = 0.1, 0.15


@pytest.mark.parametrize("rho", [(9e-5, 0.0, 0.0), (3e-5, -4e-5, 6e-5), (7e-6, 2e-6, -1e-6)])
def test_quaternion_signal_below_the_series_threshold(rho):
    t = math.sqrt(sum(x * x for x in rho))
    assert t < 1e-4
    k = math.sin(0.5 * t) / t                         # exact here: t is far from 0 in floating point
    for got, x in zip(quaternion_signal(rho), rho):
        assert got == pytest.approx(k * x, rel=1e-13, abs=0.0)


def test_quaternion_signal_of_zero_is_zero():
    assert quaternion_signal((0.0, 0.0, 0.0)) == (0.0, 0.0, 0.0)


def test_alpha_d_is_kept():
    assert TransverseKinematics(EPS, ALPHA_D).alpha_d == ALPHA_D
    assert TransverseKinematics(-EPS, -0.4).alpha_d == -0.4


def _at_the_cut(kin: TransverseKinematics, alpha: float, axis):
    """An attitude error R_e whose z = R_e G^T is the rotation by pi about ``axis``."""
    n = math.sqrt(sum(a * a for a in axis))
    rho_pi = tuple(math.pi * a / n for a in axis)
    _, g = kin.error(so3.IDENTITY, alpha)
    return so3.matmul(so3.exp(rho_pi), g), rho_pi


@pytest.mark.parametrize("axis", [(0.0, 1.0, 0.0), (0.6, 0.8, 0.0), (0.0, 0.0, 1.0)])
def test_error_at_the_cut_takes_the_previous_side(axis):
    kin = TransverseKinematics(EPS, ALPHA_D)
    alpha = 0.7
    r_e, rho_pi = _at_the_cut(kin, alpha, axis)
    z = so3.matmul_nt(r_e, kin.error(so3.IDENTITY, alpha)[1])
    wx, wy, wz = 0.5 * (z[2][1] - z[1][2]), 0.5 * (z[0][2] - z[2][0]), 0.5 * (z[1][0] - z[0][1])
    assert math.sqrt(wx * wx + wy * wy + wz * wz) <= 1e-14        # at the cut: the sign is prev's
    minus = tuple(-x for x in rho_pi)
    for prev, expected in ((rho_pi, rho_pi), (minus, minus)):
        rho, _ = kin.error(r_e, alpha, prev)
        assert rho == pytest.approx(expected, abs=1e-7)
        _, rho_c, _ = kin.control(r_e, alpha, 0.0, (1.0, 1.0, 1.0), rho_signal, prev)
        assert rho_c == pytest.approx(expected, abs=1e-7)


def test_control_solves_the_law_with_a_gain_per_axis():
    kin = TransverseKinematics(EPS, ALPHA_D)
    r_e, alpha, roll_rate, gain = so3.exp((0.3, -0.5, 0.2)), 0.4, 0.05, (0.7, 1.9, 3.1)
    u, rho, jac = kin.control(r_e, alpha, roll_rate, gain, rho_signal)
    _, g = kin.error(r_e, alpha)
    mu = kin.drift(g, roll_rate)
    lhs = [sum(jac[i][j] * u[j] for j in range(3)) for i in range(3)]
    rhs = [-gain[i] * rho[i] - mu[i] for i in range(3)]
    assert lhs == pytest.approx(rhs, abs=1e-13)
    assert abs(rho[0]) > 0.05                                  # the first axis's gain matters
