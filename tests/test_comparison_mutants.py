"""auvtf.comparison where mutation testing found no test looking (docs/mutation.md, "comparison").

What is checked, and against which truth (none of it is the core's own output):

- ``Comparison2Params.validate``: docs/fmu-inputs.md, "Parameters" (``K_chi dtau_tol`` >= 0,
  ``chi_deadzone`` "input" or "freeze") and its message format.
- Comparison 2's observer start: docs/controller.md, "It starts at d_hat(0) = 0
  (s(0) = -L J0 omega_yz(0))", at a first sample with q != r, both non-zero, J0 != 1; and the
  observer relation ``d_hat = s + L J0 omega_yz`` (omega_yz the rates the observer holds) in every
  state the controller can be saved in, before the first step too.
- Comparison 2's auxiliary system (docs/controller.md, "Comparison 2" and "Across a sample"):
  dtau counts when ``|dtau| > dtau_tol`` (a yaw-only dtau too; ``|dtau| = dtau_tol`` exactly is
  0); the singular term acts for ``|chi| >= sigma`` (the boundary included); with
  ``chi_deadzone = "freeze"`` chi stays where it entered the dead zone. The expected values are
  the documented exponential-Euler sub-steps (decay rate held per sub-step), by hand, in the
  cases where chi starts in the dead zone (where that step is the exact solution of
  ``chi_dot = -K_chi chi + dtau``) or at a point chosen for the branch under test.
- Before the first step (the FMU outputs after initialization are the model's outputs; the
  diagnostics are declared initial="exact", start 0.0): v_R, n (Comparison 1) and v_R, d_hat,
  chi (Comparison 2; d_hat(0) = 0, chi(0) = 0 in docs/controller.md) are 0.
- The FMU state (docs/fmu-inputs.md, "FMU state": a state "can be restored into any instance of
  the same FMU, also a fresh" one; the FMU layer refuses private state of another shape:
  numbers match numbers or None, lists the same length, booleans booleans): a fresh and a stepped
  controller's snapshots fit each other both ways.

Fast, in process, no FMUs.
"""

import json
import math
import re

import numpy as np
import pytest

from auvtf import so3
from auvtf.comparison import Comparison1Params, Comparison2Params, ObserverAuxController, QuatTransverseController
from independent import controllers as ref

R0 = so3.from_euler_zyx(0.0, 0.3, -0.2)
W0 = (0.0, 0.05, -0.02)
H = 0.1


def _outputs(c):
    return dict(zip([s.name for s in c.outputs_signals], c.output_values()))


def _msg(text):
    return "^" + re.escape(text) + "$"


def _first_step(prm, omega=W0):
    c = ObserverAuxController(prm)
    c.step(0.0, R0, omega, math.pi / 2, 0.0, (0.0, 0.0))
    return c


# ----------------------------------------------------------------------------- validate

@pytest.mark.parametrize("name", ["K_chi", "dtau_tol"])
def test_comparison2_nonnegative_parameters_are_checked(name):
    Comparison2Params(**{name: 0.0}).validate()
    with pytest.raises(ValueError, match=_msg(f"invalid parameter {name} = -0.5: must be in [0, inf)")):
        Comparison2Params(**{name: -0.5}).validate()


def test_chi_deadzone_mode_message():
    Comparison2Params(chi_deadzone="freeze").validate()
    with pytest.raises(ValueError, match=_msg("invalid parameter chi_deadzone = 'off': "
                                              "must be one of ('input', 'freeze')")):
        Comparison2Params(chi_deadzone="off").validate()


# ----------------------------------------------------------------------------- the observer

@pytest.mark.parametrize("omega", [W0, (0.0, -0.3, 0.07)])
def test_observer_starts_at_d_hat_zero_whatever_the_first_rates(omega):
    """d_hat(0) = 0: s(0) = -L J0 omega_yz(0), so d_hat = s + L J0 omega_yz = 0 at the first sample."""
    prm = Comparison2Params(J0_y=8.33, J0_z=5.5, L=3.0)
    c = _first_step(prm, omega)
    assert c.d_hat == pytest.approx((0.0, 0.0), abs=1e-15)
    assert _outputs(c)["d_hat_y"] == pytest.approx(0.0, abs=1e-15)
    assert _outputs(c)["d_hat_z"] == pytest.approx(0.0, abs=1e-15)
    # One sample later the estimate has moved by the documented observer: s over h by the ODE
    # s_dot = -L s - L (L J0 omega_yz + tau_applied), then d_hat = s + L J0 omega_yz.
    w = np.array(omega[1:])
    s0 = -prm.L * np.array([prm.J0_y, prm.J0_z]) * w
    applied = (1.5, -0.5)
    c.step(H, R0, omega, math.pi / 2, 0.0, applied)
    s1 = ref.observer_state_after(ref.spec_values(prm), s0, w, np.array(applied), H)
    np.testing.assert_allclose(c.d_hat, ref.observer_estimate(ref.spec_values(prm), s1, w), rtol=1e-10, atol=1e-12)


def _observer_relation_holds(c):
    snap = c.snapshot()
    prm = c.params
    expected = (snap["s"][0] + prm.L * prm.J0_y * snap["_rates_prev"][0],
                snap["s"][1] + prm.L * prm.J0_z * snap["_rates_prev"][1])
    return snap["d_hat"] == pytest.approx(expected, rel=1e-12, abs=1e-12)


def test_every_saved_state_satisfies_the_observer_relation():
    c = ObserverAuxController()
    assert _observer_relation_holds(c)              # the state after initialization
    for k, omega in enumerate([(0.0, 0.1, -0.04), (0.0, 0.12, -0.05), (0.0, 0.08, 0.01)]):
        c.step(k * H, R0, omega, math.pi / 2, 0.0, (c.tau_cmd[0] - 1.0, c.tau_cmd[1]))
        assert _observer_relation_holds(c)


# ----------------------------------------------------------------------------- the auxiliary system

def test_yaw_only_saturation_moves_chi():
    """chi(0) = 0 is in the dead zone, where chi_dot = -K_chi chi + dtau ("input"): one sub-step
    from 0 gives chi = (1 - exp(-K_chi h)) / K_chi dtau, here along yaw only."""
    prm = Comparison2Params()
    c = _first_step(prm)
    applied = (c.tau_cmd[0], c.tau_cmd[1] + 2.0)
    dz = applied[1] - c.tau_cmd[1]
    c.step(H, R0, W0, math.pi / 2, 0.0, applied)
    g = (1.0 - math.exp(-prm.K_chi * H)) / prm.K_chi
    assert c.chi == pytest.approx((0.0, g * dz), rel=1e-12, abs=1e-15)


def test_dtau_equal_to_the_tolerance_counts_as_zero():
    """|dtau| <= dtau_tol: dtau = 0, so chi stays at chi(0) = 0."""
    probe = _first_step(Comparison2Params())
    applied = (probe.tau_cmd[0] + 0.25, probe.tau_cmd[1])
    d = applied[0] - probe.tau_cmd[0]
    c = _first_step(Comparison2Params(dtau_tol=math.hypot(d, 0.0)))
    assert c.tau_cmd == probe.tau_cmd
    c.step(H, R0, W0, math.pi / 2, 0.0, applied)
    assert c.chi == (0.0, 0.0)
    # Just above the tolerance it moves (the check is the boundary, not the whole branch).
    c2 = _first_step(Comparison2Params(dtau_tol=0.5 * math.hypot(d, 0.0)))
    c2.step(H, R0, W0, math.pi / 2, 0.0, applied)
    assert c2.chi[0] != 0.0


def _with_chi(c, chi):
    snap = c.snapshot()
    snap["chi"] = chi
    c.restore(snap)


def test_singular_term_acts_on_the_dead_zone_boundary():
    """|chi| = sigma exactly (chi = (0.5, 0), sigma = 0.5): the Chen-Ge term is on,
    k = K_chi + (|e_w^T dtau| + dtau^T dtau / 2) / |chi|^2, one sub-step chi <- exp(-k h) chi +
    (1 - exp(-k h)) / k dtau."""
    prm = Comparison2Params(sigma=0.5)
    c = _first_step(prm)
    _with_chi(c, (0.5, 0.0))
    e_w = c.e_w
    applied = (c.tau_cmd[0] - 2.0, c.tau_cmd[1] + 1.0)
    dtau = (applied[0] - c.tau_cmd[0], applied[1] - c.tau_cmd[1])
    c.step(H, R0, W0, math.pi / 2, 0.0, applied)
    drive = abs(e_w[0] * dtau[0] + e_w[1] * dtau[1]) + 0.5 * (dtau[0] ** 2 + dtau[1] ** 2)
    k = prm.K_chi + drive / 0.25
    decay = math.exp(-k * H)
    gain = (1.0 - decay) / k
    assert c.chi == pytest.approx((decay * 0.5 + gain * dtau[0], gain * dtau[1]), rel=1e-12)


def test_frozen_chi_stays_where_it_entered_the_dead_zone():
    """chi_deadzone = "freeze", two sub-steps: the first (|chi| = 1.1 sigma, singular term on)
    takes chi inside |chi| < sigma; there chi_dot = 0, so the second leaves it."""
    prm = Comparison2Params(chi_deadzone="freeze", substeps=2)
    c = _first_step(prm)
    chi0 = (1.1e-3, 0.0)
    _with_chi(c, chi0)
    e_w = c.e_w
    applied = (c.tau_cmd[0] - 0.01, c.tau_cmd[1])
    dtau = (applied[0] - c.tau_cmd[0], applied[1] - c.tau_cmd[1])
    c.step(H, R0, W0, math.pi / 2, 0.0, applied)
    dt = H / 2
    drive = abs(e_w[0] * dtau[0] + e_w[1] * dtau[1]) + 0.5 * (dtau[0] ** 2 + dtau[1] ** 2)
    k = prm.K_chi + drive / (chi0[0] ** 2)
    decay = math.exp(-k * dt)
    gain = (1.0 - decay) / k
    first = (decay * chi0[0] + gain * dtau[0], gain * dtau[1])
    assert math.hypot(*first) < prm.sigma
    assert c.chi == pytest.approx(first, rel=1e-12)


# ----------------------------------------------------------------------------- before the first step

def test_diagnostics_before_the_first_step_are_zero():
    out1 = _outputs(QuatTransverseController())
    assert [out1[n] for n in ("v_R_x", "v_R_y", "v_R_z", "n_y", "n_z")] == [0.0] * 5
    out2 = _outputs(ObserverAuxController())
    assert [out2[n] for n in ("v_R_x", "v_R_y", "v_R_z", "d_hat_y", "d_hat_z", "chi_y", "chi_z")] == [0.0] * 7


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


@pytest.mark.parametrize("cls, prm", [(QuatTransverseController, Comparison1Params),
                                      (ObserverAuxController, Comparison2Params)])
def test_state_of_a_fresh_and_of_a_stepped_controller_fit_each_other(cls, prm):
    fresh, stepped = cls(prm()), cls(prm())
    for k in range(3):
        stepped.step(k * H, R0, W0, math.pi / 2, 0.0, (stepped.tau_cmd[0] - 3.0, stepped.tau_cmd[1]))
    a, b = _plain(fresh), _plain(stepped)
    assert _fits(a, b), "a stepped state does not fit a fresh instance"
    assert _fits(b, a), "a fresh state does not fit a stepped instance"
    again = cls(prm())
    again.restore(b)
    assert _plain(again) == b
