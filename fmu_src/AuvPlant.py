"""AuvPlant.fmu: the REMUS100 plant, the paper's attitude model (auvtf.plant) or the 6-DOF model
(auvtf.plant6dof), FMI 2.0 co-simulation."""

from auvtf_fmi.models import PlantFmu


class AuvPlant(PlantFmu):
    description = ("REMUS100 plant: the paper's attitude model (surge held at u0, pitch and yaw torques "
                   "actuated, roll locked or free; the default) or Prestero's 6-DOF model (model = '6dof'), "
                   "integrated on the unit-quaternion cover of SO(3) with RK4 sub-steps")
