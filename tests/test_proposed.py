"""The proposed controller's sampled-data updates against an independent fine integration."""

import math

import numpy as np
import pytest

from auvtf import so3
from auvtf.proposed import ProposedParams, TransverseFuzzyController, initial_fls_weights

R0 = so3.IDENTITY
W0 = (0.0, 0.02, -0.01)


def fine_euler(f, y0, h, n=200_000):
    y = np.array(y0, dtype=float)
    dt = h / n
    for _ in range(n):
        y = y + dt * f(y)
    return y


def test_robust_filter_and_fls_weights_follow_their_odes_over_a_sample():
    prm = ProposedParams(A1=2.0, B=1.0, Gamma=1.3, beta=0.2)
    c = TransverseFuzzyController(prm)
    c.step(0.0, R0, W0, math.pi / 2, 0.0, (0.0, 0.0))
    e_w, xi = np.array(c.e_w), np.array(c.xi)
    x0, th_y0 = np.array(c.x), np.array(c.theta_y)
    h = 0.1
    c.step(h, R0, W0, math.pi / 2, 0.0, c.tau_cmd)     # not saturated: applied == command
    x_ref = fine_euler(lambda x: -prm.A1 * x + prm.B * e_w, x0, h, 20_000)
    th_ref = fine_euler(lambda th: prm.Gamma * (xi * e_w[0] - 2 * prm.beta * th), th_y0, h, 20_000)
    assert np.allclose(c.x, x_ref, atol=1e-7)
    assert np.allclose(c.theta_y, th_ref, atol=1e-7)


def test_lambda_integrates_rate_error_when_not_saturated():
    c = TransverseFuzzyController()
    c.step(0.0, R0, W0, math.pi / 2, 0.0, (0.0, 0.0))
    lam0, e_w = c.lam, c.e_w
    c.step(0.1, R0, W0, math.pi / 2, 0.0, c.tau_cmd)
    assert c.lam == pytest.approx((lam0[0] + 0.1 * e_w[0], lam0[1] + 0.1 * e_w[1]), abs=1e-15)


def test_lambda_saturated_branch_and_dead_zone():
    prm = ProposedParams(substeps=1)
    c = TransverseFuzzyController(prm)
    c.step(0.0, R0, W0, math.pi / 2, 0.0, (0.0, 0.0))
    lam0, e_w = np.array(c.lam), np.array(c.e_w)
    applied = (c.tau_cmd[0] - 2.0, c.tau_cmd[1] + 1.0)
    dtau = np.array(applied) - np.array(c.tau_cmd)
    c.step(0.1, R0, W0, math.pi / 2, 0.0, applied)
    k = prm.K_lam + (e_w @ dtau) / (lam0 @ lam0)
    expected = math.exp(-0.1 * k) * lam0 + (1 - math.exp(-0.1 * k)) / k * e_w   # exact with k held
    assert np.allclose(c.lam, expected, atol=1e-14)
    # And it approaches the ODE solution (k varying with |lambda|) as the sub-steps shrink.
    fine = TransverseFuzzyController(ProposedParams(substeps=64))
    fine.step(0.0, R0, W0, math.pi / 2, 0.0, (0.0, 0.0))
    fine.step(0.1, R0, W0, math.pi / 2, 0.0, applied)
    ref = fine_euler(lambda lam: -prm.K_lam * lam - (e_w @ dtau) / (lam @ lam) * lam + e_w, lam0, 0.1, 20_000)
    assert np.allclose(fine.lam, ref, atol=1e-6)
    # Below eps_lam and saturated: lambda frozen.
    c2 = TransverseFuzzyController(ProposedParams(lambda0_y=0.001, lambda0_z=0.0))
    c2.step(0.0, R0, W0, math.pi / 2, 0.0, (0.0, 0.0))
    c2.step(0.1, R0, W0, math.pi / 2, 0.0, (c2.tau_cmd[0] + 5.0, c2.tau_cmd[1]))
    assert c2.lam == (0.001, 0.0)


def test_first_command_is_the_documented_law():
    """At t = 0: tau = -k3 e_w - Theta^T xi - lambda(0) (omega_c_dot = 0, x = 0)."""
    prm = ProposedParams()
    c = TransverseFuzzyController(prm)
    tau = c.step(0.0, R0, W0, math.pi / 2, 0.0, (0.0, 0.0))
    th_y, th_z = initial_fls_weights(prm.fls_seed)
    xi = c.xi
    assert tau[0] == pytest.approx(-prm.k3 * c.e_w[0] - np.dot(th_y, xi) - prm.lambda0_y, abs=1e-12)
    assert tau[1] == pytest.approx(-prm.k3 * c.e_w[1] - np.dot(th_z, xi) - prm.lambda0_z, abs=1e-12)
    assert all(0.0 < w < 1.0 for w in th_y + th_z)


def test_omega_c_dot_is_backward_difference():
    c = TransverseFuzzyController(ProposedParams(rate_filter_time=0.0))
    c.step(0.0, R0, W0, math.pi / 2, 0.0, (0.0, 0.0))
    oc0 = c.omega_c
    r1 = so3.exp((0.0, 0.01, 0.0))
    c.step(0.1, r1, W0, math.pi / 2, 0.0, c.tau_cmd)
    assert c.omega_c_dot == pytest.approx(((c.omega_c[0] - oc0[0]) / 0.1, (c.omega_c[1] - oc0[1]) / 0.1))


def test_errors_are_attitude_log():
    c = TransverseFuzzyController()
    r = so3.from_euler_zyx(0.0, 0.4, 0.1)
    c.step(0.0, r, W0, math.pi / 2, 0.0, (0.0, 0.0))
    r_d = so3.desired_attitude(math.pi / 2, 0.0)
    assert np.allclose(c.err, so3.log(so3.matmul_tn(r_d, r)), atol=1e-15)


@pytest.mark.parametrize("name,value", [("eps", 0.0), ("eps", 2 * math.pi), ("k1", -1.0), ("k3", 0.0),
                                        ("substeps", 0), ("width_ratio", 1.5), ("fls_inputs", "angles"),
                                        ("beta", math.inf)])
def test_invalid_parameters_named(name, value):
    with pytest.raises(ValueError, match=name):
        TransverseFuzzyController(ProposedParams(**{name: value}))


def test_robust_term_condition_enforced():
    with pytest.raises(ValueError, match="k3\\*A1 > B\\^2"):
        TransverseFuzzyController(ProposedParams(k3=0.5, A1=1.0, B=1.0))


def test_time_must_increase():
    c = TransverseFuzzyController()
    c.step(1.0, R0, W0, 0.0, 0.0, (0.0, 0.0))
    with pytest.raises(ValueError, match="time must increase"):
        c.step(1.0, R0, W0, 0.0, 0.0, (0.0, 0.0))


def test_substeps_converge_alpha_to_the_ode_solution():
    """alpha over one sample with R held: more sub-steps approach the fine solution (of the
    paper's law: the rate command limit makes the ODE non-smooth where it switches in)."""
    r = so3.from_euler_zyx(0.0, 0.7, 0.2)
    finals = []
    for n in (1, 4, 16, 256):
        c = TransverseFuzzyController(ProposedParams(substeps=n, rate_command_limit=0.0))
        c.step(0.0, r, W0, math.pi / 2, 0.0, (0.0, 0.0))
        c.step(0.1, r, W0, math.pi / 2, 0.0, c.tau_cmd)
        finals.append(c.alpha)
    errs = [abs(a - finals[-1]) for a in finals[:-1]]
    assert errs[0] > errs[1] > errs[2]
    assert errs[1] / errs[2] > 3.0      # first order: 4x the sub-steps, ~4x smaller error


def test_omega_c_dot_filter_is_first_order_low_pass():
    """y_k = y_{k-1} + h/(T + h) (raw_k - y_{k-1}): the backward-Euler discretization of T y' = raw - y."""
    tf, h = 0.5, 0.1
    c = TransverseFuzzyController(ProposedParams(rate_filter_time=tf))
    raw = TransverseFuzzyController(ProposedParams(rate_filter_time=0.0))
    y = (0.0, 0.0)
    for k in range(4):
        r = so3.exp((0.0, 0.01 * k * k, 0.003 * k))
        c.step(0.1 * k, r, W0, math.pi / 2, 0.0, c.tau_cmd)
        raw.step(0.1 * k, r, W0, math.pi / 2, 0.0, c.tau_cmd)
        if k:
            a = h / (tf + h)
            y = (y[0] + a * (raw.omega_c_dot[0] - y[0]), y[1] + a * (raw.omega_c_dot[1] - y[1]))
            assert c.omega_c_dot == pytest.approx(y, rel=1e-12, abs=1e-15)
