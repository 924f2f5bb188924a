"""The reconstructed comparison controllers: their laws and the observer's convergence."""

import math

import numpy as np
import pytest

from auvtf import so3
from auvtf.comparison import (Comparison1Params, Comparison2Params, ObserverAuxController,
                              QuatTransverseController)
from independent import controllers as ref


def test_comparison1_first_command_is_the_documented_law():
    """The first command against the independent reference (tests/independent/controllers.py):
    u = E^-1 (-K1 v_R - mu), tau = -n + J0 d/dt(omega_c) - K2 e_w - B_E^T v_R (d/dt(omega_c) = 0
    at the first sample), eps = -abs(eps) for the climb (eq. 19)."""
    prm = Comparison1Params(rate_command_limit=0.0)         # the law without the rate limit
    c = QuatTransverseController(prm)
    r = so3.from_euler_zyx(0.0, 0.3, -0.2)
    omega = (0.0, 0.05, -0.02)
    tau = c.step(0.0, r, omega, math.pi / 2, 0.0, (0.0, 0.0))
    gain = (prm.K1_rates, prm.K1_rates, prm.K1_alpha)
    kin = ref.kinematic_law(np.array(r), 0.0, ref.desired(math.pi / 2, 0.0), prm.alpha0, -prm.eps, prm.alpha_d,
                            gain, "quaternion", 0.0)
    spec_plant = dict(u0=1.5, zgW=3.0, pitch_quadratic=188.0, yaw_quadratic=94.0, pitch_linear=2.0,
                      yaw_linear=2.0, rigid_body=3.3, added_mass=4.86)
    n = ref.nominal_moment(spec_plant, np.array(r), np.array(omega))
    e_w = np.array(omega[1:]) - kin.u[:2]
    expected = ref.comparison1_torque(ref.spec_values(prm), n, e_w, np.zeros(2), kin.jac, kin.v_r)
    np.testing.assert_allclose(tau, expected, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose([c.omega_c[0], c.omega_c[1], c.alpha_dot], kin.u, rtol=1e-12, atol=1e-14)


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
