"""AuvPlant.fmu: the REMUS100 attitude plant of the paper (auvtf.plant), FMI 2.0 co-simulation."""

from auvtf_fmi.models import PlantFmu


class AuvPlant(PlantFmu):
    description = ("REMUS100 attitude plant (paper model: surge held at u0, pitch and yaw torques "
                   "actuated, roll locked or free), integrated on the unit-quaternion cover of SO(3) "
                   "with RK4 sub-steps")
