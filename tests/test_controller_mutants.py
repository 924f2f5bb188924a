"""auvtf.controller where mutation testing found no test looking (docs/mutation.md, "controller").

What is checked, and against which truth (none of it is the core's own output):

- ``validate_kinematic`` / ``validate_controller_params``: the admissible ranges of
  docs/fmu-inputs.md, "Parameters" (``substeps`` 1 .. 1000 and ``delay_steps`` 0 .. 100 both
  ends included, ``rate_filter_time``, ``predictor_filter_time`` and ``rate_command_limit``
  >= 0 with 0 allowed and documented as "off"/"unfiltered", ``predictor_torque_limit`` > 0) and
  the message format ``invalid parameter NAME = VALUE: must be in RANGE`` (the parameter's own,
  lower-case name).
- Before the first step (docs/fmu-inputs.md, "FMU state"; the FMU outputs the model's values
  after initialization): the outputs are the zero command, zero error and zero rate command
  with alpha = alpha0; the snapshot is the rest state (zero rates, errors, commands and
  commands in flight, identity attitudes, the predictor's rest 10-vector: unit quaternion,
  zero rates and position) and has the same shape as a stepped controller's; the delay
  predictor covers ``delay_steps`` intervals (the FMU layer divides its step budget by it).
- At the cut (rotation error exactly pi, paper Remark 1): the attitude error and rho stay on the
  side of their previous value (so3.log's documented ``prev``); from rest both are the same
  vector.
- The delay predictor: without ``h_next`` it uses the interval just past (the same command as
  with ``h_next = h``); at the first step without ``h_next`` the law acts on the measurement
  itself; the unmodelled-moment estimate is updated from a short interval (h = 0.1 s): a
  vehicle held still against a 5 N m pitch torque implies a moment of about -5 N m.
- The pitch clamp of eq. (19)'s rule: a rotation whose R31 is 1 or -1 plus one rounding ulp
  (pitch -+90 deg) still gives a sign.
- ``restore``'s message naming the missing fields, ``rollback`` to a checkpoint.

Fast, in process, no FMUs.
"""

import math
import re

import pytest

from auvtf import so3
from auvtf.comparison import Comparison1Params, QuatTransverseController
from auvtf.controller import SharedControllerParams, validate_controller_params, validate_kinematic

H = 0.1
ZERO2 = (0.0, 0.0)
ZERO3 = (0.0, 0.0, 0.0)


def _msg(text):
    return "^" + re.escape(text) + "$"


def _ctrl(**kw):
    return QuatTransverseController(Comparison1Params(**kw))


def _outputs(c):
    return dict(zip([s.name for s in c.outputs_signals], c.output_values()))


def _half_turn(axis):
    """Rotation by pi about the unit axis n: 2 n n^T - I (symmetric: no skew part at all)."""
    return tuple(tuple(2.0 * axis[i] * axis[j] - (1.0 if i == j else 0.0) for j in range(3)) for i in range(3))


# ----------------------------------------------------------------------------- parameters

def test_rate_filter_time_message_names_it():
    with pytest.raises(ValueError, match=_msg("invalid parameter rate_filter_time = -1.0: must be in [0, inf)")):
        validate_kinematic(1, -1.0)
    validate_kinematic(1, 0.0)


def test_substeps_upper_end_included():
    validate_kinematic(1000, 0.0)
    with pytest.raises(ValueError, match=r"^invalid parameter substeps = 1001: must be an integer in \[1, 1000\]$"):
        validate_kinematic(1001, 0.0)


def test_delay_steps_upper_end_included():
    validate_controller_params(SharedControllerParams(delay_steps=100), ())
    with pytest.raises(ValueError, match=r"^invalid parameter delay_steps = 101"):
        validate_controller_params(SharedControllerParams(delay_steps=101), ())


def test_predictor_filter_time_zero_allowed():
    validate_controller_params(SharedControllerParams(predictor_filter_time=0.0), ())
    with pytest.raises(ValueError, match=_msg("invalid parameter predictor_filter_time = -0.5: must be in [0, inf)")):
        validate_controller_params(SharedControllerParams(predictor_filter_time=-0.5), ())


def test_predictor_torque_limit_positive():
    validate_controller_params(SharedControllerParams(predictor_torque_limit=0.5), ())
    with pytest.raises(ValueError, match=_msg("invalid parameter predictor_torque_limit = 0.0: must be in (0, inf)")):
        validate_controller_params(SharedControllerParams(predictor_torque_limit=0.0), ())


def test_rate_command_limit_message_names_it():
    validate_controller_params(SharedControllerParams(rate_command_limit=0.0), ())
    with pytest.raises(ValueError, match=_msg("invalid parameter rate_command_limit = -0.1: must be in [0, inf)")):
        validate_controller_params(SharedControllerParams(rate_command_limit=-0.1), ())


# ----------------------------------------------------------------------------- before the first step

def test_outputs_before_the_first_step():
    out = _outputs(_ctrl(alpha0=0.25))
    for name in ("tau_y_cmd", "tau_z_cmd", "err_x", "err_y", "err_z", "omega_y_c", "omega_z_c"):
        assert out[name] == 0.0, name
    assert out["alpha"] == 0.25


def test_fresh_snapshot_is_the_rest_state():
    s = _ctrl(delay_steps=2).snapshot()
    assert s["alpha_dot"] == 0.0
    assert s["rho"] == ZERO3 and s["err"] == ZERO3 and s["measured_omega"] == ZERO3
    assert s["omega_c"] == ZERO2 and s["tau_cmd"] == ZERO2 and s["e_w"] == ZERO2
    assert s["_roll_rate_prev"] == 0.0
    assert s["_commands_before"] == (ZERO2, ZERO2)       # nothing commanded yet
    assert s["law_state"] == (so3.IDENTITY, ZERO3)
    assert s["_measured_prev"] == (1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def _shape(v):
    if isinstance(v, (tuple, list)):
        return tuple(_shape(x) for x in v)
    if v is None or isinstance(v, (int, float)):
        return "number"
    return type(v).__name__


def test_fresh_snapshot_has_the_stepped_shape():
    for d in (0, 1):
        c = _ctrl(delay_steps=d)
        fresh = {k: _shape(v) for k, v in c.snapshot().items() if k not in ("t_prev", "_setpoint")}
        c.step(0.0, so3.from_euler_zyx(0.0, 0.2, 0.1), (0.0, 0.05, -0.02), 0.3, 0.1, (1.0, -1.0), H)
        c.step(H, so3.from_euler_zyx(0.0, 0.21, 0.1), (0.0, 0.04, -0.02), 0.3, 0.1, (1.0, -1.0), H)
        stepped = {k: _shape(v) for k, v in c.snapshot().items() if k not in ("t_prev", "_setpoint")}
        assert fresh == stepped
        for k, v in c.snapshot().items():
            if k not in ("t_prev",):
                assert v is not None, k


def test_predictor_covers_delay_steps():
    assert _ctrl(delay_steps=2).predictor.delay_steps == 2
    assert _ctrl(delay_steps=0).predictor is None


# ----------------------------------------------------------------------------- the cut

# Axes whose computed half-turn axis n (so3.log's symmetric-part branch) has a negative x, y or z
# component, so that a previous value along +x, +y or +z lies on the other side than zero does.
CUT_AXES = ((0.6, -0.8, 0.0), (0.8, -0.6, 0.0), (0.8, 0.0, -0.6))


@pytest.mark.parametrize("axis", CUT_AXES)
def test_first_sample_at_the_cut_error_equals_rho(axis):
    # alpha0 = alpha_d: G = I, z = R_e = R (setpoint 0): a half turn about the axis.
    c = _ctrl(alpha0=math.pi / 2.0, alpha_d=math.pi / 2.0)
    c.step(0.0, _half_turn(axis), ZERO3, 0.0, 0.0, ZERO2)
    for v in (c.err, c.rho):
        assert math.sqrt(sum(x * x for x in v)) == pytest.approx(math.pi, abs=1e-12)
        assert abs(sum(a * x for a, x in zip(axis, v))) == pytest.approx(math.pi, abs=1e-12)
    # From rest (both previous values 0) z = R_e gives the error and rho as the same vector.
    assert c.err == pytest.approx(c.rho, abs=1e-12)


@pytest.mark.parametrize("axis", ((1.0, 0.0, 0.0), (0.6, -0.8, 0.0)))
@pytest.mark.parametrize("side", (1.0, -1.0))
def test_at_the_cut_error_and_rho_stay_on_the_previous_side(axis, side):
    c = _ctrl(alpha0=math.pi / 2.0, alpha_d=math.pi / 2.0, rate_command_limit=0.0)
    state = c.snapshot()
    prev = tuple(side * 3.0 * a for a in axis)
    state.update(rho=prev, err=prev)
    c.restore(state)
    c.step(0.0, _half_turn(axis), ZERO3, 0.0, 0.0, ZERO2)
    for v in (c.err, c.rho):
        assert v == pytest.approx(tuple(side * math.pi * a for a in axis), abs=1e-12)


# ----------------------------------------------------------------------------- delay predictor

R1 = so3.from_euler_zyx(0.0, 0.2, 0.1)
R2 = so3.from_euler_zyx(0.0, 0.22, 0.09)


def test_without_h_next_the_predictor_uses_the_interval_past():
    a, b = _ctrl(delay_steps=1), _ctrl(delay_steps=1)
    a.step(0.0, R1, (0.0, 0.05, -0.02), 0.3, 0.1, ZERO2)
    b.step(0.0, R1, (0.0, 0.05, -0.02), 0.3, 0.1, ZERO2, 0.0)
    ta = a.step(H, R2, (0.0, 0.04, -0.02), 0.3, 0.1, (2.0, -1.0))
    tb = b.step(H, R2, (0.0, 0.04, -0.02), 0.3, 0.1, (2.0, -1.0), H)
    assert ta == tb


def test_first_step_without_h_next_acts_on_the_measurement():
    c = _ctrl(delay_steps=1)
    omega = (0.0, 0.05, -0.02)
    c.step(0.0, R1, omega, 0.3, 0.1, ZERO2)
    assert c.law_state[0] == R1 and c.law_state[1] == omega


def test_moment_estimate_updated_over_a_short_interval():
    c = _ctrl(delay_steps=1, predictor_filter_time=0.0)
    c.step(0.0, so3.IDENTITY, ZERO3, 0.0, 0.0, ZERO2, H)
    c.step(H, so3.IDENTITY, ZERO3, 0.0, 0.0, (5.0, 0.0), H)   # held still against 5 N m
    # about -5 N m; the nominal model's pitch damping and restoring moment over the interval
    # account for a few per cent less
    assert -5.0 <= c._moment[0] <= -4.5
    assert abs(c._moment[1]) < 0.05


# ----------------------------------------------------------------------------- eq. (19)'s clamp

@pytest.mark.parametrize("r31, sign", ((math.nextafter(1.0, 2.0), -1), (math.nextafter(-1.0, -2.0), 1)))
def test_sign_rule_clamps_pitch_of_a_rounded_rotation(r31, sign):
    """R31 = -sin(theta): 1 + ulp is theta = -90 deg (below theta_d = 0: eps < 0), -1 - ulp is
    +90 deg (above: eps > 0)."""
    c = _ctrl(eps_sign="rule")
    rot = ((0.0, 0.0, -math.copysign(1.0, r31)), (0.0, 1.0, 0.0), (r31, 0.0, 0.0))
    c._choose_eps_sign(0.0, rot)
    assert c.eps_sign == sign


# ----------------------------------------------------------------------------- restore / rollback

def test_restore_names_the_missing_fields():
    c = _ctrl()
    state = c.snapshot()
    del state["rho"], state["alpha"]
    with pytest.raises(ValueError, match=_msg("controller state lacks alpha, rho")):
        c.restore(state)


def test_rollback_returns_to_the_checkpoint():
    c = _ctrl()
    c.step(0.0, R1, (0.0, 0.05, -0.02), 0.3, 0.1, ZERO2)
    before = c.snapshot()
    cp = c.checkpoint()
    c.step(H, R2, (0.0, 0.04, -0.02), 0.3, 0.1, (1.0, 1.0))
    c.rollback(cp)
    assert c.snapshot() == before
