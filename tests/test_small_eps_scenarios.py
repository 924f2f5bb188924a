"""The bundled smaller-eps scenarios through the FMUs: the paper's abs(eps) = 0.01 at a 0.01 s
step (``scenario*_fine``) and abs(eps) = 0.05 at the paper's 0.1 s step (``scenario*_eps005``),
proposed controller, errors from the plant's attitude."""
from __future__ import annotations

import numpy as np
import pytest

from runner.cosim import scenarios
from runner.cosim.master import simulate
from runner.study.metrics import acceptance_bound, attitude_error, steady_state_window

WINDOWS = {1: [(300.0, 800.0)], 2: [(300.0, 500.0), (800.0, 1000.0)]}


@pytest.mark.parametrize("name,steady_max", [("scenario1_fine", 0.01), ("scenario2_fine", 0.01),
                                             ("scenario1_eps005", 0.05), ("scenario2_eps005", 0.05)])
def test_small_eps_scenario_holds_its_steady_state_bound(name, steady_max):
    spec = scenarios.load(name)
    params = spec.controller_overrides("proposed")
    result = simulate(spec.scenario, "proposed", params, spec.plant_overrides())
    assert result.parameters["controller"]["eps"] == params["eps"]
    assert np.all(np.isfinite(result.data))
    cols = result.columns
    e = attitude_error(cols)
    assert float(np.max(e[steady_state_window(cols["time"])])) <= steady_max
    number = 1 if name.startswith("scenario1") else 2
    for start, end in WINDOWS[number]:
        inside = (cols["time"] >= start) & (cols["time"] <= end)
        assert float(np.max(e[inside])) <= acceptance_bound(params["eps"])
