"""TransverseFuzzyController.fmu: the paper's proposed controller (auvtf.proposed)."""

from auvtf.registry import CONTROLLERS
from auvtf_fmi.models import ControllerFmu, controller_variables


class TransverseFuzzyController(ControllerFmu):
    SPEC = CONTROLLERS["proposed"]
    VARIABLES = controller_variables(SPEC)
    description = ("Attitude controller of 'Attitude Practical Stabilization of Underactuated AUVs in "
                   "Vertical Plane': SO(3) transverse-function kinematics with exponential-map error, "
                   "IT2 fuzzy approximator, small-gain robust term, saturation auxiliary system")
