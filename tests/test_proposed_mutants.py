"""auvtf.proposed where mutation testing found no test looking (docs/mutation.md, "proposed").

What is checked, and against which truth (none of it is the core's own output):

- ``ProposedParams.validate``: the admissible ranges and messages of docs/fmu-inputs.md,
  "Parameters" (``beta K_lam B dtau_tol`` >= 0, ``width_ratio`` in (0, 1], ``k3 * A1 > B^2``
  strictly, ``fls_seed`` an Integer), with the message format ``invalid parameter NAME = VALUE:
  must be in RANGE``; validate() itself names the first violation (its docstring), not only the
  IT2-FLS built later.
- ``saturated_lambda_step`` at the dead-zone boundary: eq. (29) with Remark 3 as
  docs/controller.md states it (the ODE while ``|lambda| >= eps_lam``, lambda frozen only below),
  on inputs chosen so that every number is exact in binary (K_lam = 0, so the linear part is
  ``+ dt/2 e_w``) and the documented split (linear half step, radial part ``|lambda|^2``
  changing at the rate ``-2 e_w^T dtau``, linear half step) is computed by hand.
- The sample update of Theta with beta = 0 (allowed: beta >= 0): the closed form
  ``Theta(h) = Theta(0) + h Gamma xi e_w^T`` of ``Theta_dot = Gamma xi e_w^T``.
- The saturation test ``|dtau| <= dtau_tol`` (docs/controller.md): a yaw-only dtau counts, and
  ``|dtau| = dtau_tol`` exactly is "not saturated" (then ``lambda(h) = lambda(0) + h e_w``);
  the saturated update against the independent ODE solution (tests/independent/controllers.py).
- The named diagnostic outputs: ``lambda_y/z`` = lambda(0) = (lambda0_y, lambda0_z) before the
  first step, ``x_y/z`` the closed form ``(1 - exp(-A1 h)) / A1 B e_w`` from x(0) = 0,
  ``d_hat_y/z`` = Theta(0)^T xi with Theta(0) the seeded uniform draws (``random.Random(seed)``,
  pitch column first) and xi the independent IT2-FLS basis; before the first step the
  dynamic-loop diagnostics x and d_hat are 0 (x(0) = 0 in docs/controller.md; the FMU declares
  both outputs initial="exact", start 0.0, and outputs them after initialization).
- The FMU state (docs/fmu-inputs.md, "FMU state": a state "can be restored into any instance of
  the same FMU, also a fresh" one; the FMU layer refuses private state whose shape differs:
  numbers match numbers or None, lists the same length): a fresh controller's snapshot and a
  stepped one's have the same shape both ways, and the snapshot's xi is always an IT2-FLS basis
  (docs/controller.md, "IT2-FLS": xi_i >= 0, xi sums to 1), before the first step too.

Fast, in process, no FMUs.
"""

import json
import math
import random
import re

import numpy as np
import pytest

from auvtf import so3
from auvtf.proposed import FLS_RULES, ProposedParams, TransverseFuzzyController, saturated_lambda_step
from independent import controllers as ref

R0 = so3.from_euler_zyx(0.0, 0.3, -0.2)
W0 = (0.0, 0.05, -0.02)
H = 0.1


def _outputs(c):
    return dict(zip([s.name for s in c.outputs_signals], c.output_values()))


def _msg(text):
    return "^" + re.escape(text) + "$"


# ----------------------------------------------------------------------------- validate

@pytest.mark.parametrize("name", ["beta", "K_lam", "B", "dtau_tol"])
def test_nonnegative_parameters_are_checked(name):
    """docs/fmu-inputs.md: beta K_lam B dtau_tol >= 0 (0 itself is admissible)."""
    ProposedParams(**{name: 0.0}).validate()
    with pytest.raises(ValueError, match=_msg(f"invalid parameter {name} = -0.25: must be in [0, inf)")):
        ProposedParams(**{name: -0.25}).validate()


def test_width_ratio_is_in_0_1_closed_at_1():
    """docs/fmu-inputs.md: width_ratio in (0, 1]; validate() itself rejects, and names it first."""
    ProposedParams(width_ratio=1.0).validate()
    assert TransverseFuzzyController(ProposedParams(width_ratio=1.0)).fls.width_ratio == 1.0
    for bad in (0.0, 1.5, 1.0000001, 3.0):
        with pytest.raises(ValueError, match=_msg(f"invalid parameter width_ratio = {bad!r}: must be in (0, 1]")):
            ProposedParams(width_ratio=bad).validate()
    # The first violation is named: width_ratio comes before the robust-term condition.
    with pytest.raises(ValueError, match="^invalid parameter width_ratio = 1.5: "):
        ProposedParams(width_ratio=1.5, k3=0.5, A1=1.0, B=1.0).validate()


@pytest.mark.parametrize("k3, A1, B, ok", [
    (1.0, 2.0, 1.2, True),      # k3 A1 = 2 > 1.44 (k3 / A1 = 0.5 would not be)
    (0.9, 0.5, 0.7, False),     # k3 A1 = 0.45 < 0.49 (k3 / A1 = 1.8 would pass)
    (2.0, 2.0, 2.0, False),     # k3 A1 = B^2 = 4 exactly: the condition is strict
    (1.0, 2.0, 1.5, False),     # k3 A1 = 2 < 2.25 (but > 1 = B / B)
    (1.0, 2.0, 0.0, True),      # B = 0: no robust term
])
def test_robust_term_condition_is_k3_A1_greater_than_B_squared(k3, A1, B, ok):
    prm = ProposedParams(k3=k3, A1=A1, B=B)
    if ok:
        prm.validate()
        return
    text = f"invalid parameters k3 = {k3!r}, A1 = {A1!r}, B = {B!r}: the robust term needs k3*A1 > B^2"
    with pytest.raises(ValueError, match=_msg(text)):
        prm.validate()


def test_fls_seed_must_be_an_integer_with_its_message():
    with pytest.raises(ValueError, match=_msg("invalid parameter fls_seed = 1.5: must be an integer")):
        ProposedParams(fls_seed=1.5).validate()
    ProposedParams(fls_seed=-7).validate()


# ----------------------------------------------------------------------------- lambda at the dead zone

def test_saturated_lambda_on_the_dead_zone_boundary_follows_the_ode():
    """|lambda| = eps_lam exactly is outside the dead zone (frozen only for |lambda| < eps_lam).

    lambda = (0.5, 0), eps_lam = 0.5, K_lam = 0, e_w = (0.5, 0), dtau = (-1, 0): c = -0.5, h = 1,
    one sub-step. Linear half step: 0.5 + 0.5 * 0.5 = 0.75; radial: |lambda|^2 = 0.5625 + 2 * 0.5
    = 1.5625, |lambda| = 1.25; linear half step: 1.25 + 0.25 = 1.5.
    """
    assert saturated_lambda_step((0.5, 0.0), (0.5, 0.0), (-1.0, 0.0), 0.0, 0.5, 1.0, 1) \
        == pytest.approx((1.5, 0.0), abs=1e-15)


def test_saturated_lambda_reaching_the_boundary_in_the_linear_part_continues():
    """The linear half step lands exactly on |lambda| = eps_lam (0.75 - 0.5 * 0.5 = 0.5): still
    outside the dead zone, so the radial part (c = -0.5: |lambda|^2 = 0.25 + 1 = 1.25) and the
    second half step (- 0.25) follow: lambda = sqrt(1.25) - 0.25."""
    got = saturated_lambda_step((0.75, 0.0), (-0.5, 0.0), (1.0, 0.0), 0.0, 0.5, 1.0, 1)
    assert got == pytest.approx((math.sqrt(1.25) - 0.25, 0.0), abs=1e-15)


def test_saturated_lambda_entering_the_dead_zone_stays_where_it_entered():
    """The linear half step takes |lambda| from 0.011 to 0.011 - 0.05 * 0.1 = 0.006 < eps_lam:
    lambda_dot = 0 from there on (Remark 3), so that is the result."""
    got = saturated_lambda_step((0.011, 0.0), (-0.1, 0.0), (1.0, 0.0), 0.0, 0.01, 0.1, 1)
    assert isinstance(got, tuple) and got == pytest.approx((0.006, 0.0), abs=1e-15)
    got4 = saturated_lambda_step((0.011, 0.0), (-0.1, 0.0), (1.0, 0.0), 0.0, 0.01, 0.4, 4)
    assert isinstance(got4, tuple) and got4 == pytest.approx((0.006, 0.0), abs=1e-15)


def test_saturated_lambda_whose_radial_part_ends_exactly_at_the_dead_zone_stops_there():
    """After the linear half step lambda = (1, 0.5), |lambda|^2 = 1.25; c = 0.5 takes |lambda|^2
    to 1.25 - 2 * 0.5 = 0.25 = eps_lam^2 exactly within the sub-step: lambda reaches the dead zone
    and stays there (lambda_dot = 0): (1, 0.5) scaled to |lambda| = 0.5, no further update."""
    got = saturated_lambda_step((1.0, 0.0), (0.0, 1.0), (0.0, 0.5), 0.0, 0.5, 1.0, 1)
    s = 0.5 / math.sqrt(1.25)
    assert got == pytest.approx((s, 0.5 * s), abs=1e-15)
    assert math.hypot(*got) == pytest.approx(0.5, rel=1e-15)


# ----------------------------------------------------------------------------- one sample of the loop

def _first_step(prm):
    c = TransverseFuzzyController(prm)
    c.step(0.0, R0, W0, math.pi / 2, 0.0, (0.0, 0.0))
    return c


@pytest.mark.parametrize("Gamma", [1.0, 2.5])
def test_fls_weights_without_leakage_integrate_xi_e_w(Gamma):
    """beta = 0: Theta_dot = Gamma xi e_w^T, so Theta(h) = Theta(0) + h Gamma xi e_w^T exactly."""
    c = _first_step(ProposedParams(beta=0.0, Gamma=Gamma))
    th0 = np.column_stack([c.theta_y, c.theta_z])
    xi, e_w = np.array(c.xi), np.array(c.e_w)
    c.step(H, R0, W0, math.pi / 2, 0.0, c.tau_cmd)
    expected = th0 + H * Gamma * np.outer(xi, e_w)
    np.testing.assert_allclose(np.column_stack([c.theta_y, c.theta_z]), expected, rtol=1e-14, atol=1e-16)


def test_yaw_only_saturation_drives_lambda_by_eq_29():
    """|dtau| = |(0, 2)| > dtau_tol: saturated, lambda follows eq. (29), not lambda + h e_w."""
    prm = ProposedParams(substeps=8)
    c = _first_step(prm)
    lam0, e_w = np.array(c.lam), np.array(c.e_w)
    applied = (c.tau_cmd[0], c.tau_cmd[1] + 2.0)
    dtau = np.array([applied[0] - c.tau_cmd[0], applied[1] - c.tau_cmd[1]])
    assert dtau[0] == 0.0
    c.step(H, R0, W0, math.pi / 2, 0.0, applied)
    expected = ref.lambda_after(ref.spec_values(prm), lam0, e_w, dtau, H)
    assert np.allclose(c.lam, expected, atol=1e-5)
    assert not np.allclose(c.lam, lam0 + H * e_w, atol=1e-3)


def test_dtau_equal_to_the_tolerance_is_not_saturated():
    """docs/controller.md: not saturated means |dtau| <= dtau_tol; then lambda(h) = lambda + h e_w."""
    probe = _first_step(ProposedParams())
    applied = (probe.tau_cmd[0] + 0.25, probe.tau_cmd[1])
    d = applied[0] - probe.tau_cmd[0]                # the dtau the controller will compute
    c = _first_step(ProposedParams(dtau_tol=math.hypot(d, 0.0)))
    assert c.tau_cmd == probe.tau_cmd                 # dtau_tol does not act before the first interval
    lam0, e_w = c.lam, c.e_w
    c.step(H, R0, W0, math.pi / 2, 0.0, applied)
    assert c.lam == pytest.approx((lam0[0] + H * e_w[0], lam0[1] + H * e_w[1]), abs=1e-15)


# ----------------------------------------------------------------------------- named outputs

def test_diagnostic_outputs_are_the_named_components():
    prm = ProposedParams(lambda0_y=0.3, lambda0_z=-0.8, fls_seed=11)
    c = TransverseFuzzyController(prm)
    out = _outputs(c)
    # Before the first step: lambda(0), x(0) = 0, d_hat = 0 (declared start), Theta(0).
    assert (out["lambda_y"], out["lambda_z"]) == (0.3, -0.8)
    assert (out["x_y"], out["x_z"], out["d_hat_y"], out["d_hat_z"]) == (0.0, 0.0, 0.0, 0.0)
    rng = random.Random(11)
    draws = [rng.random() for _ in range(2 * FLS_RULES)]
    th_y, th_z = np.array(draws[:FLS_RULES]), np.array(draws[FLS_RULES:])
    assert [out[f"fls_weight_y_{i + 1}"] for i in range(FLS_RULES)] == list(th_y)
    assert [out[f"fls_weight_z_{i + 1}"] for i in range(FLS_RULES)] == list(th_z)

    c.step(0.0, R0, W0, math.pi / 2, 0.0, (0.0, 0.0))
    out = _outputs(c)
    xi = ref.fls_basis(ref.fls_input(np.array(R0), np.array(W0), "gravity"), "gravity", prm.width_ratio)
    assert out["d_hat_y"] == pytest.approx(float(th_y @ xi), rel=1e-12)
    assert out["d_hat_z"] == pytest.approx(float(th_z @ xi), rel=1e-12)
    assert abs(out["d_hat_y"] - out["d_hat_z"]) > 0.05
    e_w = (W0[1] - out["omega_y_c"], W0[2] - out["omega_z_c"])
    c.step(H, R0, W0, math.pi / 2, 0.0, c.tau_cmd)
    out = _outputs(c)
    g = (1.0 - math.exp(-prm.A1 * H)) / prm.A1 * prm.B
    assert (out["x_y"], out["x_z"]) == pytest.approx((g * e_w[0], g * e_w[1]), rel=1e-12)
    assert abs(e_w[0] - e_w[1]) > 1e-3
    assert (out["lambda_y"], out["lambda_z"]) == pytest.approx((0.3 + H * e_w[0], -0.8 + H * e_w[1]), rel=1e-12)


# ----------------------------------------------------------------------------- FMU state

def _fits(template, value):
    """The FMU layer's shape rule for private state (auvtf_fmi.base.state_mismatch): dicts the
    same keys, lists the same length, booleans and strings their type, numbers numbers or None."""
    if isinstance(template, dict):
        return isinstance(value, dict) and set(value) == set(template) \
            and all(_fits(template[k], value[k]) for k in template)
    if isinstance(template, list):
        return isinstance(value, list) and len(value) == len(template) \
            and all(_fits(a, b) for a, b in zip(template, value))
    if isinstance(template, bool):
        return type(value) is bool
    if isinstance(template, str):
        return type(value) is str
    return type(value) in (int, float) or value is None


def _plain(c):
    return json.loads(json.dumps(c.snapshot()))


def _assert_basis(xi):
    assert len(xi) == FLS_RULES and all(0.0 <= v <= 1.0 for v in xi)
    assert sum(xi) == pytest.approx(1.0, rel=1e-12)


def test_state_of_a_fresh_and_of_a_stepped_controller_fit_each_other():
    fresh, stepped = TransverseFuzzyController(), _first_step(ProposedParams())
    stepped.step(H, R0, W0, math.pi / 2, 0.0, (stepped.tau_cmd[0] - 3.0, stepped.tau_cmd[1]))
    a, b = _plain(fresh), _plain(stepped)
    assert _fits(a, b), "a stepped state does not fit a fresh instance"
    assert _fits(b, a), "a fresh state does not fit a stepped instance"
    _assert_basis(a["xi"])
    _assert_basis(b["xi"])
    again = TransverseFuzzyController()
    again.restore(b)
    assert _plain(again) == b
