"""The proposed controller's sampled-data updates against an independent fine integration."""

import math
import sys

import numpy as np
import pytest

from auvtf import so3
from scipy.integrate import solve_ivp

from auvtf.proposed import ProposedParams, TransverseFuzzyController, saturated_lambda_step
from independent import controllers as ref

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


def _lambda_ode(K_lam, e_w, dtau):
    """Eq. (29) while saturated and outside the dead zone, written from the spec."""
    e_w, dtau = np.asarray(e_w, float), np.asarray(dtau, float)
    return lambda t, lam: -K_lam * lam - (e_w @ dtau) / (lam @ lam) * lam + e_w


def _lambda_reference(lam0, e_w, dtau, h, K_lam=0.5):
    sol = solve_ivp(_lambda_ode(K_lam, e_w, dtau), (0.0, h), np.asarray(lam0, float),
                    method="DOP853", rtol=1e-12, atol=1e-14)
    assert sol.success
    return sol.y[:, -1]


@pytest.mark.parametrize("lam0, e_w, dtau, substeps, order, final", [
    # Regular (|lambda|^2 >> 2 |c| h): Strang splitting, second order.
    ((1.0, 1.0), (0.3, -0.2), (-2.0, 1.0), (4, 8, 16, 32), 1.8, 1e-6),     # c < 0: grows
    ((0.4, -0.7), (0.3, -0.2), (2.0, -1.0), (4, 8, 16, 32), 1.8, 1e-6),    # c > 0: shrinks
    # Singular start (|lambda| = 0.054 and c = -3.7): still convergent, at a lower order.
    ((0.05, 0.02), (-1.5, 0.4), (3.0, 2.0), (16, 64, 256, 1024), 1.2, 1e-3),
])
def test_saturated_lambda_step_converges_to_the_ode(lam0, e_w, dtau, substeps, order, final):
    ref = _lambda_reference(lam0, e_w, dtau, 0.1)
    errors = [np.linalg.norm(np.array(saturated_lambda_step(lam0, e_w, dtau, 0.5, 0.01, 0.1, n)) - ref)
              for n in substeps]
    assert errors[-1] < final
    ratio = substeps[1] / substeps[0]
    orders = [math.log(a / b, ratio) for a, b in zip(errors, errors[1:])]
    assert all(order < o < 2.2 for o in orders), orders


def test_saturated_lambda_step_near_the_dead_zone_with_opposed_torque_does_not_overflow():
    """Regression (fuzz, issue 11): the failing case's sample, replayed at the formula.

    Three random rotations in a row: at 0.1 s a command of -145 N m against -8 N m applied
    drove lambda from (1, 1) to |lambda| = 0.0142, just above eps_lam; at 0.2 s the applied
    torque opposed the command (e_w^T dtau = -7.7), so the decay rate K_lam + e_w^T dtau /
    |lambda|^2 held over the sample was -3.8e4 and exp(-k h) = exp(3.8e3) overflowed. The
    radial part's exact solution grows |lambda|^2 linearly instead; the result matches the ODE.
    """
    lam0 = (0.013809319877720713, -0.003388146762025572)
    e_w = (0.4742892221105805, 0.008899833147961778)
    tau_cmd, applied = (5.707888263705234, -1.6866623970139145), (-10.277676120975539, -13.007288284870842)
    dtau = (applied[0] - tau_cmd[0], applied[1] - tau_cmd[1])
    held_rate = 0.5 + (e_w[0] * dtau[0] + e_w[1] * dtau[1]) / (lam0[0] ** 2 + lam0[1] ** 2)
    assert -held_rate * 0.1 > math.log(sys.float_info.max)          # the old formula overflowed
    for n in (1, 4, 64):
        assert all(map(math.isfinite, saturated_lambda_step(lam0, e_w, dtau, 0.5, 0.01, 0.1, n)))
    ref = _lambda_reference(lam0, e_w, dtau, 0.1)
    assert np.allclose(saturated_lambda_step(lam0, e_w, dtau, 0.5, 0.01, 0.1, 4096), ref, atol=1e-4)
    # The sub-step count of the default parameters already gets |lambda| right to 10 %.
    one = saturated_lambda_step(lam0, e_w, dtau, 0.5, 0.01, 0.1, ProposedParams().substeps)
    assert math.hypot(*one) == pytest.approx(float(np.hypot(*ref)), rel=0.1)


def test_saturated_lambda_stops_at_the_dead_zone_and_stays_frozen_below_it():
    # c = e_w^T dtau = 4 > 0: |lambda|^2 = 0.02 would reach eps_lam^2 after 2.5e-3 s < h.
    lam = saturated_lambda_step((0.1, 0.1), (1.0, 0.0), (4.0, 0.0), 0.5, 0.01, 0.1, 4)
    assert math.hypot(*lam) == pytest.approx(0.01, rel=1e-12)
    # Inside the dead zone and saturated: lambda_dot = 0.
    assert saturated_lambda_step((0.001, 0.0), (1.0, 0.0), (4.0, 0.0), 0.5, 0.01, 0.1, 4) == (0.001, 0.0)
    c2 = TransverseFuzzyController(ProposedParams(lambda0_y=0.001, lambda0_z=0.0))
    c2.step(0.0, R0, W0, math.pi / 2, 0.0, (0.0, 0.0))
    c2.step(0.1, R0, W0, math.pi / 2, 0.0, (c2.tau_cmd[0] + 5.0, c2.tau_cmd[1]))
    assert c2.lam == (0.001, 0.0)


def test_controller_uses_the_saturated_lambda_step_with_the_applied_torque():
    prm = ProposedParams(substeps=3)
    c = TransverseFuzzyController(prm)
    c.step(0.0, R0, W0, math.pi / 2, 0.0, (0.0, 0.0))
    lam0, e_w = c.lam, c.e_w
    applied = (c.tau_cmd[0] - 2.0, c.tau_cmd[1] + 1.0)
    dtau = (applied[0] - c.tau_cmd[0], applied[1] - c.tau_cmd[1])
    c.step(0.1, R0, W0, math.pi / 2, 0.0, applied)
    assert np.allclose(c.lam, _lambda_reference(lam0, e_w, dtau, 0.1), atol=1e-5)


def test_first_command_is_the_documented_law():
    """At t = 0 from the initial state (alpha(0), lambda(0), x = 0, d/dt(omega_c) = 0, Theta(0)
    uniform in (0, 1)): the law of the independent reference (tests/independent/controllers.py),
    with eps = -abs(eps) for the climb (eq. 19)."""
    prm = ProposedParams()
    c = TransverseFuzzyController(prm)
    snap = c.snapshot()
    theta0 = np.column_stack([snap["theta_y"], snap["theta_z"]])
    assert np.all((0.0 < theta0) & (theta0 < 1.0))
    rot, omega = so3.from_euler_zyx(0.0, 0.3, -0.2), np.array([0.0, 0.05, -0.02])
    tau = c.step(0.0, rot, tuple(omega), math.pi / 2, 0.0, (0.0, 0.0))
    values = ref.spec_values(prm)
    kin = ref.kinematic_law(np.array(rot), 0.0, ref.desired(math.pi / 2, 0.0), prm.alpha0, -prm.eps, prm.alpha_d,
                            (prm.k1,) * 3, "rho", prm.rate_command_limit)
    e_w = omega[1:] - kin.u[:2]
    xi = ref.fls_basis(ref.fls_input(np.array(rot), omega, prm.fls_inputs), prm.fls_inputs, prm.width_ratio)
    expected = ref.proposed_torque(values, e_w, np.zeros(2), theta0, xi, np.array([prm.lambda0_y, prm.lambda0_z]),
                                   np.zeros(2))
    np.testing.assert_allclose(tau, expected, rtol=1e-12, atol=1e-12)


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
