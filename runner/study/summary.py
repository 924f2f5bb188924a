"""Short figures of a run for the command line's summary (the full metrics come with ``compare``)."""

from __future__ import annotations

from typing import Mapping

import numpy as np

from auvtf.scenario import Scenario

from ..cosim.attitude import attitude_error


def final_error_norm(columns: Mapping[str, np.ndarray]) -> float:
    """|vee(log(R_d^T R))| at the last communication point (rad), from the plant's attitude."""
    return float(attitude_error({name: np.asarray(values)[-1:] for name, values in columns.items()})[0])


def time_in_saturation(columns: Mapping[str, np.ndarray], scenario: Scenario) -> float:
    """Seconds of the run during which an applied torque sat at the limit.

    An interval [t_k, t_k + h] (k < steps) counts when |tau_y_applied| or |tau_z_applied| equals
    the torque limit; ``Scenario.saturate`` clips to exactly +-limit, so this is the saturated
    time of both Gauss-Seidel and Jacobi runs.
    """
    lim = scenario.torque_limit
    ay = np.abs(columns["runner.tau_y_applied"][:-1])
    az = np.abs(columns["runner.tau_z_applied"][:-1])
    return float(np.count_nonzero((ay >= lim) | (az >= lim))) * scenario.step
