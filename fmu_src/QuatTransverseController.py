"""QuatTransverseController.fmu: Comparison 1 of the paper, RECONSTRUCTED (auvtf.comparison)."""

from auvtf.registry import CONTROLLERS
from auvtf_fmi.models import ControllerFmu, controller_variables


class QuatTransverseController(ControllerFmu):
    SPEC = CONTROLLERS["comparison1"]
    VARIABLES = controller_variables(SPEC)
    description = ("Comparison 1 of the paper (ref. [21] style), a RECONSTRUCTION since its source is not "
                   "available: transverse kinematics with quaternion-type error v_R, exact nominal model "
                   "inner loop, no saturation compensation")
