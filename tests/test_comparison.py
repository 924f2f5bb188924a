"""The reconstructed comparison controllers: their laws and the observer's convergence."""

import math

import numpy as np
import pytest

from auvtf import so3
from auvtf.comparison import (Comparison1Params, Comparison2Params, ObserverAuxController,
                              QuatTransverseController)
from auvtf.plant import PlantParams, hydro_moments
from auvtf.transverse import quaternion_signal


def test_comparison1_first_command_is_the_documented_law():
    prm = Comparison1Params(rate_command_limit=0.0)         # the law without the rate limit
    c = QuatTransverseController(prm)
    r = so3.from_euler_zyx(0.0, 0.3, -0.2)
    omega = (0.0, 0.05, -0.02)
    tau = c.step(0.0, r, omega, math.pi / 2, 0.0, (0.0, 0.0))
    v = np.array(quaternion_signal(c.rho))
    e = np.array(c.jac)
    n = hydro_moments(PlantParams(), omega, r[2])
    cross = e[:, :2].T @ v
    expected = (-n[1] - prm.K2_y * c.e_w[0] - cross[0], -n[2] - prm.K2_z * c.e_w[1] - cross[1])
    assert tau == pytest.approx(expected, abs=1e-12)
    # The kinematic law: E u = -K1 v_R - mu, and mu = 0 with roll rate p = 0.
    u = np.array([c.omega_c[0], c.omega_c[1], c.alpha_dot])
    k1 = np.diag([prm.K1_rates, prm.K1_rates, prm.K1_alpha])
    assert np.allclose(e @ u, -k1 @ v, atol=1e-12)


def test_rate_command_limit_scales_the_whole_kinematic_command():
    """Beyond the limit u = [omega_c, alpha_dot] is scaled by one factor: the largest commanded
    rate equals the limit and E u keeps the law's direction -K1 v_R."""
    r = so3.from_euler_zyx(0.0, 0.3, -0.2)
    free = QuatTransverseController(Comparison1Params(rate_command_limit=0.0))
    free.step(0.0, r, (0.0, 0.05, -0.02), math.pi / 2, 0.0, (0.0, 0.0))
    u_free = np.array([free.omega_c[0], free.omega_c[1], free.alpha_dot])
    limit = 0.5 * float(np.max(np.abs(u_free[:2])))
    c = QuatTransverseController(Comparison1Params(rate_command_limit=limit))
    c.step(0.0, r, (0.0, 0.05, -0.02), math.pi / 2, 0.0, (0.0, 0.0))
    u = np.array([c.omega_c[0], c.omega_c[1], c.alpha_dot])
    assert float(np.max(np.abs(u[:2]))) == pytest.approx(limit, rel=1e-12)
    np.testing.assert_allclose(u, 0.5 * u_free, rtol=1e-12)


def test_observer_estimates_a_constant_disturbance_at_rate_L():
    """Pure inertia J0 w_dot = tau + d with d constant: d_hat - d decays as exp(-L t)."""
    prm = Comparison2Params(L=2.0)
    c = ObserverAuxController(prm)
    d = np.array([0.7, -0.4])
    w = np.zeros(2)
    h = 0.01
    applied = (0.0, 0.0)
    t = 0.0
    for k in range(300):
        t = k * h
        tau = c.step(t, so3.IDENTITY, (0.0, w[0], w[1]), 0.0, 0.0, applied)
        applied = tau
        w = w + h * (np.array(tau) + d) / np.array([prm.J0_y, prm.J0_z])   # exact for constant tau
    assert np.allclose(c.d_hat, d * (1 - math.exp(-prm.L * t)), atol=2e-3)


def test_chi_moves_only_under_saturation_and_dead_zone_modes():
    for mode, moves in (("input", True), ("freeze", False)):
        c = ObserverAuxController(Comparison2Params(chi_deadzone=mode))
        r = so3.from_euler_zyx(0.0, 0.3, 0.0)
        c.step(0.0, r, (0.0, 0.0, 0.0), 1.0, 0.0, (0.0, 0.0))
        c.step(0.1, r, (0.0, 0.0, 0.0), 1.0, 0.0, c.tau_cmd)
        assert c.chi == (0.0, 0.0)
        c.step(0.2, r, (0.0, 0.0, 0.0), 1.0, 0.0, (c.tau_cmd[0] - 3.0, c.tau_cmd[1]))
        assert (c.chi != (0.0, 0.0)) == moves


@pytest.mark.parametrize("cls,prm", [(QuatTransverseController, Comparison1Params),
                                     (ObserverAuxController, Comparison2Params)])
def test_invalid_parameters_named(cls, prm):
    with pytest.raises(ValueError, match="eps"):
        cls(prm(eps=0.0))
    with pytest.raises(ValueError, match="K1_rates"):
        cls(prm(K1_rates=-0.1))
