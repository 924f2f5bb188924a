"""The paper's two scenarios with the default gains, co-simulated through the FMUs by the runner:
bit for bit against the in-process reference, and against the acceptance bounds, under
Gauss-Seidel and under Jacobi coupling with one and two steps of delay (compensated by the
controller's predictor, which the runner switches on from the topology).

Every error here is the plant's (``runner.cosim.attitude.attitude_error``), never the controller's own
outputs, which describe the predicted state once the predictor is on.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from auvtf.closed_loop import COUPLING_DELAY
from auvtf.closed_loop import simulate as simulate_in_process
from auvtf.proposed import ProposedParams
from auvtf.scenario import paper_scenario
from runner.cosim.master import simulate
from runner.study.metrics import acceptance_bound, attitude_error, ise, steady_state_window, time_in_saturation

# Windows where the attitude error must be within the acceptance bound (after the transients).
WINDOWS = {1: [(300.0, 800.0)], 2: [(300.0, 500.0), (800.0, 1000.0)]}
ALGORITHMS = ("gauss-seidel", "jacobi-direct", "jacobi")


@pytest.fixture(scope="module")
def runs():
    """(scenario number, algorithm) -> RunResult of the proposed controller through the FMUs."""
    return {(n, a): simulate(paper_scenario(n), "proposed", algorithm=a) for n in (1, 2) for a in ALGORITHMS}


def _steady_max(result) -> float:
    cols = result.columns
    return float(np.max(attitude_error(cols)[steady_state_window(cols["time"])]))


@pytest.mark.parametrize("algorithm", ALGORITHMS)
@pytest.mark.parametrize("number", [1, 2])
def test_matches_in_process_reference_bit_for_bit(runs, number, algorithm):
    result = runs[(number, algorithm)]
    ref = simulate_in_process(paper_scenario(number), "proposed", algorithm=algorithm)
    cols = result.columns
    worst = max(float(np.max(np.abs(cols[n] - np.asarray(ref[n])))) for n in ref)
    assert worst == 0.0
    assert np.all(np.isfinite(result.data))


@pytest.mark.parametrize("number", [1, 2])
def test_gauss_seidel_steady_state_within_005_rad(runs, number):
    assert _steady_max(runs[(number, "gauss-seidel")]) <= 0.05


@pytest.mark.parametrize("algorithm", ["jacobi-direct", "jacobi"])
@pytest.mark.parametrize("number", [1, 2])
def test_jacobi_with_compensation_meets_the_delay_bounds(runs, number, algorithm):
    """One and two steps of delay, compensated: steady state <= 0.06 rad, <= 10 s saturated,
    ISE within 1.3 x the Gauss-Seidel ISE."""
    result = runs[(number, algorithm)]
    assert result.parameters["controller"]["delay_steps"] == COUPLING_DELAY[algorithm]
    assert _steady_max(result) <= 0.06
    assert time_in_saturation(result.columns, 15.0) <= 10.0
    assert ise(result.columns) <= 1.3 * ise(runs[(number, "gauss-seidel")].columns)


@pytest.mark.parametrize("algorithm", ALGORITHMS)
@pytest.mark.parametrize("number", [1, 2])
def test_attitude_error_within_acceptance_bound_after_transients(runs, number, algorithm):
    result = runs[(number, algorithm)]
    t = result.columns["time"]
    e = attitude_error(result.columns)
    bound = acceptance_bound(ProposedParams().eps)
    for start, end in WINDOWS[number]:
        inside = (t >= start) & (t <= end)
        assert inside.any()
        assert float(np.max(e[inside])) <= bound, (start, end, float(np.max(e[inside])))


def test_uncompensated_delay_is_what_the_predictor_is_for():
    """The same two-step Jacobi run with the predictor off (delay_steps = 0 set by the user):
    saturated for far longer and with a larger steady-state error (the reason for the predictor)."""
    sc = paper_scenario(1)
    result = simulate(sc, "proposed", {"delay_steps": 0}, algorithm="jacobi")
    assert result.parameters["controller"]["delay_steps"] == 0
    assert time_in_saturation(result.columns, 15.0) > 100.0
    assert _steady_max(result) > 0.1


def test_acceptance_bound_uses_abs_eps():
    """eps = 2 pi - 0.1 turns f(alpha) by -0.1: the bound is that of abs(eps) = 0.1, not 12.5 rad."""
    assert acceptance_bound(2 * math.pi - 0.1) == pytest.approx(0.35, abs=1e-12)
    assert acceptance_bound(-0.1) == acceptance_bound(0.1) == pytest.approx(0.35, abs=1e-15)
    assert acceptance_bound(0.05) == pytest.approx(0.25, abs=1e-15)


@pytest.mark.parametrize("controller", ["comparison1", "comparison2"])
@pytest.mark.parametrize("number", [1, 2])
def test_comparison_controllers_keep_both_scenarios_finite_and_bounded(controller, number):
    """Through the FMUs; the bound is the acceptance bound, which the tuned comparison gains also
    meet (studies/results/gain_table.md)."""
    sc = paper_scenario(number)
    result = simulate(sc, controller)
    assert np.all(np.isfinite(result.data))
    t = result.columns["time"]
    e = attitude_error(result.columns)
    for start, end in WINDOWS[number]:
        inside = (t >= start) & (t <= end)
        assert float(np.max(e[inside])) <= acceptance_bound(0.1)
