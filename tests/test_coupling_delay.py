"""Eq. (19)'s sign rule and the coupling-delay predictor, on the core (no FMI).

The predictor is checked against the plant itself, d steps later, in a master written here that
delays every command by d steps; the moment estimate against a known constant disturbance; the
auxiliary systems' pairing of applied torque and command by the exact integral lambda gets when
nothing saturates.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from auvtf import closed_loop, so3
from auvtf.comparison import Comparison1Params, Comparison2Params, ObserverAuxController
from auvtf.controller import EPS_SIGN_MODES
from auvtf.plant import PlantParams, Remus100Attitude, initial_state
from auvtf.predictor import DelayPredictor
from auvtf.proposed import ProposedParams, TransverseFuzzyController
from auvtf.registry import CONTROLLERS
from auvtf.scenario import Scenario, SetpointSegment, paper_scenario

def _delayed_loop(controller, plant, scenario, d, steps, disturbance=(0.0, 0.0, 0.0)):
    """A master that applies each saturated command d steps after it was computed (the initial
    command before that) and reports the applied torque of the previous interval. Returns the
    plant states (R, omega) at every t_k, the law's state of the step at t_k, and the number of
    steps whose applied torque was clipped."""
    h = scenario.step
    pipeline = [controller.tau_cmd] * d
    applied_prev = (0.0, 0.0)
    measured, predicted, clipped = [], [], 0
    for k in range(steps):
        t = k * h
        y = plant.outputs()
        theta_d, psi_d = scenario.setpoint(t)
        cmd = controller.step(t, y.rotation, y.omega, theta_d, psi_d, applied_prev, h)
        measured.append((y.rotation, y.omega))
        predicted.append(controller.law_state)
        pipeline.append(cmd)
        command = pipeline.pop(0)
        applied = scenario.saturate(command)
        clipped += applied != command
        plant.step(h, applied, disturbance)
        applied_prev = applied
    return measured, predicted, clipped


def _distance(a, b):
    (ra, wa), (rb, wb) = a, b
    return max(float(np.max(np.abs(np.asarray(ra) - np.asarray(rb)))),
               float(np.max(np.abs(np.asarray(wa) - np.asarray(wb)))))


@pytest.mark.parametrize("d", [1, 2, 3])
@pytest.mark.parametrize("controller", list(CONTROLLERS))
def test_prediction_is_the_plant_state_d_steps_later(controller, d):
    """Exact nominal plant, no disturbance: the state the law acts on at t_k is the plant's state
    at t_(k+d) (through the first 60 s of Scenario 1, saturated phases included)."""
    spec = CONTROLLERS[controller]
    ctrl = spec.model(spec.params(delay_steps=d, predictor_torque_limit=1.5))
    plant = Remus100Attitude(PlantParams(), initial_state())
    sc = Scenario("s1", 60.0, (SetpointSegment(60.0, math.radians(90.0), 0.0),), torque_limit=1.5)
    measured, predicted, clipped = _delayed_loop(ctrl, plant, sc, d, 600)
    assert clipped > 0                                 # saturated phases are part of the check
    worst = max(_distance(predicted[k], measured[k + d]) for k in range(1, 600 - d))
    assert worst <= 1e-9
    # The prediction is not the measurement: the delay matters over these 60 s.
    assert max(_distance(predicted[k], measured[k]) for k in range(1, 600 - d)) > 1e-3


def test_prediction_clips_the_commands_in_flight():
    """A command beyond the limit in the pipeline is applied as the limit by the prediction."""
    pred = DelayPredictor(2, 15.0, 0.5)
    state = pred.state_of(so3.IDENTITY, (0.0, 0.0, 0.0))
    big = pred.predict(state, [(100.0, 0.0), (1e6, 0.0)], (0.0, 0.0), 0.1)
    limit = pred.predict(state, [(15.0, 0.0), (15.0, 0.0)], (0.0, 0.0), 0.1)
    assert big == limit
    assert limit[1][1] > 0.0


def test_moment_estimate_converges_to_a_constant_unmodelled_moment():
    """A constant disturbance (0.7, -0.4) N m on pitch and yaw: the low-passed innovation
    estimate J (omega_meas - omega_model) / h tends to it."""
    pred = DelayPredictor(1, 15.0, 0.5)
    plant = Remus100Attitude(PlantParams(), initial_state(theta=0.3))
    moment = (0.0, 0.0)
    prev = None
    tau = (2.0, -1.0)
    for _ in range(200):
        y = plant.outputs()
        state = pred.state_of(y.rotation, y.omega)
        if prev is not None:
            moment = pred.moment_estimate(moment, prev, state, tau, 0.1)
        prev = state
        plant.step(0.1, tau, (0.0, 0.7, -0.4))
    # The estimate's fixed point is the moment itself (the model with it reproduces the plant).
    assert moment[0] == pytest.approx(0.7, abs=1e-6)
    assert moment[1] == pytest.approx(-0.4, abs=1e-6)


@pytest.mark.parametrize("d", [0, 1, 2])
def test_auxiliary_system_pairs_applied_torque_with_its_own_command(d):
    """With a pipeline of d steps and no saturation, the applied torque the controller receives
    equals the command that produced it, so lambda is the plain integral of e_w (the not-saturated
    branch) at every step. Comparing with the latest command instead would see dtau != 0."""
    sc = Scenario("gentle", 20.0, (SetpointSegment(20.0, math.radians(10.0), 0.0),), torque_limit=1e6)
    ctrl = TransverseFuzzyController(ProposedParams(delay_steps=d, predictor_torque_limit=1e6))
    plant = Remus100Attitude(PlantParams(), initial_state())
    h = sc.step
    pipeline = [ctrl.tau_cmd] * d
    applied_prev = (0.0, 0.0)
    for k in range(200):
        y = plant.outputs()
        lam, e_w, t_prev = ctrl.lam, ctrl.e_w, ctrl.t_prev
        cmd = ctrl.step(k * h, y.rotation, y.omega, *sc.setpoint(k * h), applied_prev, h)
        if k > 0:
            hk = k * h - t_prev
            assert ctrl.lam == (lam[0] + hk * e_w[0], lam[1] + hk * e_w[1])
        pipeline.append(cmd)
        applied_prev = pipeline.pop(0)
        plant.step(h, applied_prev, (0.0, 0.0, 0.0))


def test_comparison2_observer_runs_on_measured_rates():
    """The observer's d_hat = s + L J0 omega uses the measured rate, not the predicted one."""
    ctrl = ObserverAuxController(Comparison2Params(delay_steps=2))
    rot = so3.exp((0.0, 0.4, 0.1))
    ctrl.step(0.0, rot, (0.0, 0.3, -0.2), 0.5, 0.0, (0.0, 0.0), 0.1)
    assert ctrl.law_state[1] != (0.0, 0.3, -0.2)          # the law acts on a prediction
    prm = ctrl.params
    assert ctrl.d_hat == (ctrl.s[0] + prm.L * prm.J0_y * 0.3, ctrl.s[1] + prm.L * prm.J0_z * -0.2)


# --------------------------------------------------------------------------- eq. (19)

def _signs_over(scenario, params, until=None):
    """The sign of eps at every step of an in-process Gauss-Seidel run."""
    ctrl = TransverseFuzzyController(params)
    plant = Remus100Attitude(PlantParams(), initial_state())
    signs, applied = [], (0.0, 0.0)
    n = scenario.steps if until is None else int(round(until / scenario.step))
    for k in range(n + 1):
        t = scenario.time(k)
        y = plant.outputs()
        applied = scenario.saturate(ctrl.step(t, y.rotation, y.omega, *scenario.setpoint(t), applied))
        signs.append(ctrl.eps_sign)
        plant.step(scenario.step, applied, scenario.disturbance(t))
    return signs


def test_sign_rule_flips_eps_at_scenario2s_switch():
    """+75 deg from level: eps < 0 (theta_d > theta); -75 deg from +75: eps > 0, from the first
    step after the switch at 500 s on, and nowhere else."""
    sc = paper_scenario(2)
    signs = _signs_over(sc, ProposedParams(), until=520.0)
    switch = int(round(500.0 / sc.step))
    assert set(signs[:switch + 1]) == {-1}
    assert set(signs[switch + 1:]) == {1}
    assert ProposedParams().eps_sign == "rule"


@pytest.mark.parametrize("mode,sign", [("positive", 1), ("negative", -1)])
def test_fixed_sign_never_changes(mode, sign):
    signs = _signs_over(paper_scenario(2), ProposedParams(eps_sign=mode), until=520.0)
    assert set(signs) == {sign}


def test_sign_rule_descends_with_positive_eps():
    """A dive (theta_d below theta) gets eps > 0."""
    sc = Scenario("dive", 1.0, (SetpointSegment(1.0, math.radians(-60.0), 0.0),))
    assert set(_signs_over(sc, ProposedParams())) == {1}


def test_negative_sign_is_eps_two_pi_minus():
    """eps_sign = 'negative' with abs(eps) = 0.1 is the same controller as a fixed eps = 2 pi - 0.1
    (a rotation by -0.1 is one by 2 pi - 0.1): the same run to rounding."""
    sc = Scenario("s1", 60.0, (SetpointSegment(60.0, math.radians(90.0), 0.0),))
    a = closed_loop.simulate(sc, "proposed", {"eps_sign": "negative", "eps": 0.1})
    b = closed_loop.simulate(sc, "proposed", {"eps_sign": "positive", "eps": 2 * math.pi - 0.1})
    worst = max(float(np.max(np.abs(np.asarray(a[n]) - np.asarray(b[n])))) for n in a)
    assert worst < 1e-6


# --------------------------------------------------------------------------- bad parameters

@pytest.mark.parametrize("params_type", [ProposedParams, Comparison1Params, Comparison2Params])
@pytest.mark.parametrize("name,value", [("delay_steps", -1), ("delay_steps", 1.5), ("delay_steps", True),
                                        ("eps_sign", "up"), ("predictor_torque_limit", 0.0),
                                        ("predictor_filter_time", -0.1)])
def test_invalid_shared_parameter_is_rejected_naming_it(params_type, name, value):
    with pytest.raises(ValueError, match=f"invalid parameter {name}"):
        params_type(**{name: value}).validate()


def test_sign_modes_are_documented_in_the_parameter():
    from dataclasses import fields
    desc = {f.name: f.metadata["description"] for f in fields(ProposedParams)}["eps_sign"]
    for mode in EPS_SIGN_MODES:
        assert repr(mode) in desc


def test_moment_estimate_ignores_a_time_gap_longer_than_the_integration_budget():
    """A gap (t jumps by more than MAX_INTERNAL_STEPS sub-steps) keeps the estimate unchanged
    instead of integrating the nominal plant over it; one sample shorter than the gap updates it."""
    from auvtf.plant import MAX_INTERNAL_STEPS, PlantParams
    from auvtf.predictor import DelayPredictor
    pred = DelayPredictor(2, 15.0, 0.5)
    y0 = (1.0, 0.0, 0.0, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 0.0)
    y1 = (1.0, 0.0, 0.0, 0.0, 0.0, 0.2, 0.0, 0.0, 0.0, 0.0)
    gap = MAX_INTERNAL_STEPS * PlantParams().max_internal_step * 1.001
    assert pred.moment_estimate((0.3, -0.2), y0, y1, (1.0, 0.0), gap) == (0.3, -0.2)
    assert pred.moment_estimate((0.3, -0.2), y0, y1, (1.0, 0.0), 0.1) != (0.3, -0.2)
