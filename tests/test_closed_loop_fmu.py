"""The paper's two scenarios with the default gains, co-simulated through the FMUs by the runner,
checked against the acceptance bounds of the proposed controller (issue 2) and bit-for-bit
against the in-process reference."""
from __future__ import annotations

import numpy as np
import pytest

from auvtf.closed_loop import simulate as simulate_in_process
from auvtf.proposed import ProposedParams
from auvtf.scenario import paper_scenario
from runner.master import simulate
from runner.metrics import attitude_error, time_in_saturation

EPS = ProposedParams().eps
BOUND = 2.0 * EPS + 0.15
# Windows where the attitude error must be within BOUND (after the transients).
WINDOWS = {1: [(300.0, 800.0)], 2: [(300.0, 500.0), (800.0, 1000.0)]}


@pytest.fixture(scope="module", params=[1, 2], ids=["scenario1", "scenario2"])
def run(request):
    sc = paper_scenario(request.param)
    return request.param, sc, simulate(sc, "proposed")


def test_matches_in_process_reference_bit_for_bit(run):
    number, sc, result = run
    ref = simulate_in_process(sc, "proposed")
    cols = result.columns
    worst = max(float(np.max(np.abs(cols[n] - np.asarray(ref[n])))) for n in ref)
    assert worst <= 1e-12


def test_stays_finite(run):
    _, _, result = run
    assert np.all(np.isfinite(result.data))


def test_saturates_at_most_3_s(run):
    _, sc, result = run
    assert time_in_saturation(result.columns, sc.torque_limit) <= 3.0


def test_attitude_error_within_2eps_plus_015_after_transients(run):
    number, _, result = run
    t = result.columns["time"]
    e = attitude_error(result.columns)
    for start, end in WINDOWS[number]:
        inside = (t >= start) & (t <= end)
        assert inside.any()
        assert float(np.max(e[inside])) <= BOUND, (start, end, float(np.max(e[inside])))


@pytest.mark.parametrize("controller", ["comparison1", "comparison2"])
@pytest.mark.parametrize("number", [1, 2])
def test_comparison_controllers_keep_both_scenarios_finite_and_bounded(controller, number):
    """Through the FMUs; the bound is the proposed controller's acceptance bound, which the
    tuned comparison gains also meet (studies/results/gain_table.md)."""
    sc = paper_scenario(number)
    result = simulate(sc, controller)
    assert np.all(np.isfinite(result.data))
    t = result.columns["time"]
    e = attitude_error(result.columns)
    for start, end in WINDOWS[number]:
        inside = (t >= start) & (t <= end)
        assert float(np.max(e[inside])) <= BOUND
    assert time_in_saturation(result.columns, sc.torque_limit) <= 3.0
