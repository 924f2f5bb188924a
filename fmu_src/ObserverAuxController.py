"""ObserverAuxController.fmu: Comparison 2 of the paper, RECONSTRUCTED (auvtf.comparison)."""

from auvtf.registry import CONTROLLERS
from auvtf_fmi.models import ControllerFmu, controller_variables


class ObserverAuxController(ControllerFmu):
    SPEC = CONTROLLERS["comparison2"]
    VARIABLES = controller_variables(SPEC)
    description = ("Comparison 2 of the paper (ref. [23] style), a RECONSTRUCTION since its source is not "
                   "available: transverse kinematics with quaternion-type error, disturbance observer, "
                   "Chen-Ge saturation auxiliary system")
