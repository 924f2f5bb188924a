"""The names and captions of a scenario's figures (``runner.study.plots`` draws them).

Kept apart from ``plots`` so that the processes that only name the figures (the report, the
main process of ``compare``) do not import matplotlib.
"""

from __future__ import annotations

from typing import Dict, List, Mapping, Optional, Tuple

import numpy as np

Runs = Mapping[str, Mapping[str, np.ndarray]]


def has_free_roll(runs: Runs) -> bool:
    """Whether any run turns about the body x axis (``plant.omega_x`` not identically 0): the
    6-DOF plant or ``roll_mode = "free"``; with roll locked (the paper) the rate is exactly 0."""
    return any("plant.omega_x" in cols and bool(np.any(np.asarray(cols["plant.omega_x"]) != 0.0))
               for cols in runs.values())


#: File stem -> what the figure shows (the paper's figure numbers for scenario 1 / 2).
FIGURES: Dict[str, str] = {
    "attitude_error": "attitude error components (Fig. 3/10)",
    "error_norm": "attitude error norm, log scale",
    "pointing_error": "pointing error of the body x-axis, log scale",
    "torques": "applied control torques with limits (Fig. 4/11)",
    "indicators": "normalized ISE, ITSE, CE (Fig. 5/12)",
    "fls_weights": "IT2-FLS weights of the proposed controller (Fig. 6/13)",
    "lambda": "saturation auxiliary state lambda (Fig. 7/14)",
    "quaternion": "attitude quaternion (Fig. 8/15)",
    "trajectory": "3-D diving trajectory (Fig. 9/16)",
}

#: The figures drawn only for runs with free roll (``has_free_roll``: the 6-DOF plant), beyond the paper.
FREE_ROLL_FIGURES: Dict[str, str] = {
    "roll": "roll angle phi and roll rate omega_x (free roll, beyond the paper)",
}

#: Every figure's caption, by file stem.
CAPTIONS: Dict[str, str] = {**FIGURES, **FREE_ROLL_FIGURES}


def scenario_stems(runs: Runs, proposed: str = "proposed", free_roll: Optional[bool] = None) -> List[str]:
    """The file stems of every figure ``plot_scenario`` draws for ``runs``, in order."""
    stems = ["attitude_error", "error_norm", "pointing_error", "torques", "indicators"]
    if proposed in runs:
        stems += ["fls_weights", "lambda"]
    stems += ["quaternion", "trajectory"]
    if has_free_roll(runs) if free_roll is None else free_roll:
        stems.append("roll")
    return stems


#: Two groups of a scenario's figures that take about as long to draw as each other (the
#: indicators, drawn from the metrics rather than the runs, are in neither): ``compare`` gives
#: each group to a worker of its own, so both workers stay busy.
FIGURE_GROUPS: Tuple[Tuple[str, ...], ...] = (
    ("attitude_error", "error_norm", "pointing_error", "trajectory"),
    ("torques", "fls_weights", "lambda", "quaternion", "roll"),
)
