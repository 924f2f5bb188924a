"""auvtf.scenario against its specification (gaps found by mutation testing, docs/mutation.md).

The truths: the ocean disturbance as written in docs/model.md ("Ocean disturbance"), and the
validation rules stated in the error messages of ``Scenario`` (stop_time finite and > 0, step in
(0, stop_time], torque_limit > 0, at least one segment, ``until`` strictly increasing), probed at
and just past each boundary. Fast, in process.
"""

import math

import numpy as np
import pytest

from auvtf.scenario import Scenario, SetpointSegment, SinusoidalDisturbance, paper_scenario

ONE = (SetpointSegment(10.0, 0.1, 0.2),)


@pytest.mark.parametrize("t", [0.0, 7.3, 12.5, 31.0, 61.7])
def test_paper_disturbance_is_the_documented_formula(t):
    # docs/model.md: tau_d_x = -0.1 sin(w t) + 0.2 cos(w t), tau_d_y = 0.2 sin - 0.3 cos,
    # tau_d_z = -0.2 sin + 0.1 cos, w = 0.02 pi.
    w = 0.02 * math.pi
    s, c = math.sin(w * t), math.cos(w * t)
    expected = np.array([-0.1 * s + 0.2 * c, 0.2 * s - 0.3 * c, -0.2 * s + 0.1 * c])
    assert np.allclose(SinusoidalDisturbance()(t), expected, rtol=0.0, atol=1e-15)


def test_disturbance_axes_use_their_own_amplitudes():
    # Six distinct amplitudes and a phase where sin and cos differ: any mixing of axes or terms shows.
    d = SinusoidalDisturbance(omega=0.7, sin_amp=(1.0, 2.0, 3.0), cos_amp=(10.0, 20.0, 30.0))
    t = 0.9
    s, c = math.sin(0.63), math.cos(0.63)
    assert np.allclose(d(t), [1.0 * s + 10.0 * c, 2.0 * s + 20.0 * c, 3.0 * s + 30.0 * c], rtol=0.0, atol=1e-14)


@pytest.mark.parametrize("kwargs,match", [
    (dict(stop_time=0.0), r"stop_time = 0\.0: must be finite and > 0"),
    (dict(stop_time=-1.0), r"stop_time = -1\.0: must be finite and > 0"),
    (dict(stop_time=math.inf), r"stop_time = inf: must be finite and > 0"),
    (dict(stop_time=math.nan), r"stop_time = nan: must be finite and > 0"),
    (dict(step=0.0), r"step = 0\.0: must be in \(0, stop_time\]"),
    (dict(step=-0.1), r"step = -0\.1: must be in \(0, stop_time\]"),
    (dict(step=10.5), r"step = 10\.5: must be in \(0, stop_time\]"),
    (dict(step=math.nan), r"step = nan: must be in \(0, stop_time\]"),
    (dict(torque_limit=0.0), r"torque_limit = 0\.0: must be > 0"),
    (dict(torque_limit=-2.0), r"torque_limit = -2\.0: must be > 0"),
    (dict(setpoints=()), r"^setpoints: at least one segment is needed$"),
    (dict(setpoints=(SetpointSegment(5.0, 0, 0), SetpointSegment(5.0, 1, 1))),
     r"setpoints: 'until' times must increase, got \[5\.0, 5\.0\]"),
    (dict(setpoints=(SetpointSegment(5.0, 0, 0), SetpointSegment(4.0, 1, 1))),
     r"setpoints: 'until' times must increase, got \[5\.0, 4\.0\]"),
])
def test_invalid_scenarios_are_rejected_with_the_rule(kwargs, match):
    args = dict(name="s", stop_time=10.0, setpoints=ONE)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        Scenario(**args)


@pytest.mark.parametrize("kwargs", [
    dict(step=10.0),                    # step = stop_time is inside (0, stop_time]
    dict(step=1e-9),
    dict(torque_limit=0.5),             # any positive limit, also below 1
    dict(torque_limit=1e-6),
    dict(stop_time=1e-3, step=1e-3),
])
def test_boundary_scenarios_are_accepted(kwargs):
    args = dict(name="s", stop_time=10.0, setpoints=ONE)
    args.update(kwargs)
    Scenario(**args)


def test_setpoint_after_the_last_segment_is_the_last_segments():
    segs = (SetpointSegment(1.0, 0.1, 0.2), SetpointSegment(2.0, 0.3, 0.4), SetpointSegment(3.0, 0.5, 0.6))
    sc = Scenario("s", 5.0, segs)
    assert sc.setpoint(0.5) == (0.1, 0.2)
    assert sc.setpoint(1.0) == (0.1, 0.2)           # until is inclusive
    assert sc.setpoint(1.5) == (0.3, 0.4)
    assert sc.setpoint(3.0) == (0.5, 0.6)
    assert sc.setpoint(4.5) == (0.5, 0.6)           # past every until: the last segment holds


def test_unknown_paper_scenario_names_the_choices():
    with pytest.raises(ValueError, match=r"^unknown paper scenario 3: 1 or 2$"):
        paper_scenario(3)


# ---------------------------------------------------------------- the setpoint schedule as text
# The ScenarioSignals FMU's `setpoints` parameter: "until theta_d psi_d" segments (s, rad, rad)
# separated by "; ", numbers in repr so that they read back bit for bit.

from auvtf.scenario import SetpointSegment, parse_setpoints, setpoints_text  # noqa: E402


def test_setpoints_text_is_the_documented_form_and_reads_back_bit_for_bit():
    segments = (SetpointSegment(500.0, 1.3089969389957472, 0.1), SetpointSegment(1000.0, -0.1 + 0.2, -2e-17))
    text = setpoints_text(segments)
    assert text == "500.0 1.3089969389957472 0.1; 1000.0 0.1 -2e-17"
    assert parse_setpoints(text) == segments
    assert parse_setpoints(" 800 1.5 0 ;; ") == (SetpointSegment(800.0, 1.5, 0.0),)   # empty parts skipped
    assert len(parse_setpoints("1 0 0;; 2 0 0")) == 2                                 # ... not the end
    assert parse_setpoints("1 0 0; 2 0.5 -0.5; 3 1 1")[1] == SetpointSegment(2.0, 0.5, -0.5)


@pytest.mark.parametrize("text, message", [
    ("", "at least one segment 'until theta_d psi_d' is needed"),
    (" ; ", "at least one segment 'until theta_d psi_d' is needed"),
    ("800 1.5", "segment '800 1.5' must be 'until theta_d psi_d'"),
    ("800 1.5 0 0", "segment '800 1.5 0 0' must be 'until theta_d psi_d'"),
    ("800 up 0", "segment '800 up 0' is not three numbers"),
    ("800 nan 0", "segment '800 nan 0' has a non-finite number"),
    ("inf 0 0", "segment 'inf 0 0' has a non-finite number"),
    ("800 0 -inf", "segment '800 0 -inf' has a non-finite number"),
    ("500 0 0; 500 1 0", "the 'until' times must increase"),
    ("500 0 0; 900 1 0; 700 1 0", "the 'until' times must increase"),
    ("0 0 0", "the last 'until' must be > 0"),
    ("-5 0 0", "the last 'until' must be > 0"),
])
def test_malformed_setpoints_are_refused_with_the_reason(text, message):
    with pytest.raises(ValueError) as exc:
        parse_setpoints(text)
    assert str(exc.value) == message


def test_a_last_until_just_above_zero_and_increasing_times_are_accepted():
    assert parse_setpoints("-2 0 0; 0.5 1 0")[-1].until == 0.5     # only the last must be > 0
    assert parse_setpoints("0.25 0 0")[0].until == 0.25           # > 0, not > 1
