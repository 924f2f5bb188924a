"""TorqueSaturation.fmu: the scenario's actuator limit as an FMU, for masters that have no saturation.

libcosim's system structure cannot clip a signal, so an exported system (``runner/cosim/osp.py``) puts
this FMU between the controller and the plant. The clipping is ``auvtf.scenario.Scenario.saturate``
itself (the runner's own saturation), so both compute bit-identical torques.

Semantics of ``doStep(t, h)`` (outputs change only in doStep, no direct feedthrough):

- ``tau_y``, ``tau_z`` become the saturated inputs ``tau_y_cmd``, ``tau_z_cmd`` read at t;
- ``tau_y_applied``, ``tau_z_applied`` become the values ``tau_y``, ``tau_z`` had *before* this step.

In a Jacobi (parallel) master such as libcosim's fixed-step algorithm, a plant wired to ``tau_*``
applies over [t, t + h] what this FMU output after its step at t - h, which is exactly what
``tau_*_applied`` holds after the step at t; read by the controller at t + h, that is the torque
actually applied during the previous interval (docs/interface.md, "Step semantics"). So the Jacobi wiring is plant <-
``tau_*``, controller ``tau_*_applied`` <- ``tau_*_applied``. (Under a Gauss-Seidel master that
steps controller, saturation, plant in this order, wire the controller to ``tau_*`` instead.)

After initialization ``tau_*`` is the saturated input of that moment and ``tau_*_applied`` is 0
(no interval has been applied yet; controllers ignore it at their first step).
"""

from __future__ import annotations

import math
from typing import Sequence

from auvtf.scenario import Scenario, SetpointSegment
from auvtf_fmi import FmuBase, Input, Output, Parameter


class TorqueSaturation(FmuBase):
    description = ("Symmetric torque saturation (auvtf.scenario.Scenario.saturate) with a one-step "
                   "memory of the applied torque, for Jacobi co-simulation masters such as libcosim")
    VARIABLES = (
        Input("tau_y_cmd", "N.m", "commanded (unsaturated) pitch torque"),
        Input("tau_z_cmd", "N.m", "commanded (unsaturated) yaw torque"),
        Output("tau_y", "N.m", "saturated pitch torque: what the plant applies over the next interval",
               initial="calculated"),
        Output("tau_z", "N.m", "saturated yaw torque: what the plant applies over the next interval",
               initial="calculated"),
        Output("tau_y_applied", "N.m", "pitch torque output one step earlier: under a Jacobi master, "
                                       "the torque applied during the interval that ends when it is read"),
        Output("tau_z_applied", "N.m", "yaw torque output one step earlier: under a Jacobi master, "
                                       "the torque applied during the interval that ends when it is read"),
        Parameter("torque_limit", "N.m", "saturation limit, |tau_y| and |tau_z| <= torque_limit", 15.0,
                  gt=0.0),
    )

    def on_create(self) -> None:
        self.scenario: Scenario | None = None

    def on_initialize(self) -> None:
        # Only Scenario.saturate is used; name, times and setpoint are placeholders it requires.
        self.scenario = Scenario("torque_saturation", 1.0, (SetpointSegment(1.0, 0.0, 0.0),), step=1.0,
                                 torque_limit=self.value("torque_limit"))
        cmd = (self.value("tau_y_cmd"), self.value("tau_z_cmd"))
        for name, x in zip(("tau_y_cmd", "tau_z_cmd"), cmd):
            if not math.isfinite(x) and not self._restoring:
                # The initial outputs are computed from the inputs: a non-finite one fails the
                # initialization (a sticky error until fmi2Reset), naming the input.
                raise ValueError(f"input {name} = {x!r} is not finite at initialization "
                                 "(the initial outputs tau_y, tau_z are computed from it)")
        ty, tz = self.scenario.saturate(cmd)
        self.set_outputs([ty, tz, 0.0, 0.0])

    def on_step(self, t: float, h: float) -> Sequence[float]:
        cy, cz = self.inputs()
        ty, tz = self.outputs()[:2]
        sy, sz = self.scenario.saturate((cy, cz))
        return [sy, sz, ty, tz]
