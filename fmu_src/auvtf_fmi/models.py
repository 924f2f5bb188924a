"""FMU classes over the auvtf models: variables from the core's declarations, no math here.

Each FMU script (``AuvPlant.py``, ``TransverseFuzzyController.py``, ...) subclasses one of these
and sets its description; the variables come from the core's signal tables and parameter
dataclasses, so the FMU interface and the model can never disagree.
"""

from __future__ import annotations

import math
from dataclasses import fields
from typing import Any, ClassVar, Sequence, Tuple

from auvtf import plant as plant_model
from auvtf import so3
from auvtf.controller import INPUTS as CONTROLLER_INPUTS
from auvtf.controller import SampledAttitudeController
from auvtf.registry import ControllerSpec
from auvtf.signals import Signal, parameter_fields

from .base import FmuBase, Input, Output, Parameter, Var

#: Initial-state parameters of the plant (the state itself is never an Euler angle).
PLANT_INITIAL = (
    Parameter("phi0", "rad", "initial roll (Z-Y-X Euler angle; only used to set the start attitude)", 0.0),
    Parameter("theta0", "rad", "initial pitch (Z-Y-X Euler angle)", 0.0),
    Parameter("psi0", "rad", "initial yaw (Z-Y-X Euler angle)", 0.0),
    Parameter("omega_x0", "rad/s", "initial roll rate p (ignored with roll locked)", 0.0),
    Parameter("omega_y0", "rad/s", "initial pitch rate q", 0.0),
    Parameter("omega_z0", "rad/s", "initial yaw rate r", 0.0),
)


def parameters_from(params_type: type) -> Tuple[Var, ...]:
    """One FMU parameter per documented field of a core parameter dataclass."""
    out = []
    for f in parameter_fields(params_type):
        unit = f.metadata["unit"] or None
        kind = "Integer" if f.type in (int, "int") else None
        out.append(Parameter(f.name, unit, f.metadata["description"], f.default, type=kind))
    return tuple(out)


def params_of(fmu: FmuBase, params_type: type) -> Any:
    """The core parameter dataclass from the FMU's current parameter values, validated."""
    values = fmu.params()
    params = params_type(**{f.name: values[f.name] for f in fields(params_type) if f.name in values})
    params.validate()
    return params


def inputs_of(signals: Sequence[Signal]) -> Tuple[Var, ...]:
    return tuple(Input(s.name, s.unit, s.description) for s in signals)


def outputs_of(signals: Sequence[Signal], initial: str = "exact") -> Tuple[Var, ...]:
    return tuple(Output(s.name, s.unit, s.description, initial=initial) for s in signals)


class PlantFmu(FmuBase):
    """The REMUS100 attitude plant: doStep(t, h) integrates over [t, t + h] with inputs held."""

    VARIABLES = (inputs_of(plant_model.INPUTS) + outputs_of(plant_model.OUTPUTS, "calculated")
                 + parameters_from(plant_model.PlantParams) + PLANT_INITIAL)

    def on_create(self) -> None:
        self.model: plant_model.Remus100Attitude | None = None

    def on_initialize(self) -> None:
        params = params_of(self, plant_model.PlantParams)
        v = self.params()
        state = plant_model.initial_state(v["phi0"], v["theta0"], v["psi0"],
                                          (v["omega_x0"], v["omega_y0"], v["omega_z0"]),
                                          roll_mode=params.roll_mode)
        self.model = plant_model.Remus100Attitude(params, state)
        self.set_outputs(list(self.model.outputs().values()))

    def on_step(self, t: float, h: float) -> Sequence[float]:
        if not h > 0.0:
            raise ValueError(f"communication step h = {h!r} must be > 0")
        tau_y, tau_z, dx, dy, dz = self.inputs()
        model = self.model
        model.step(h, (tau_y, tau_z), (dx, dy, dz))
        return list(model.outputs().values())

    def get_private_state(self) -> dict:
        return {"y": list(self.model._y) if self.model is not None else None}

    def set_private_state(self, state: dict) -> None:
        if self.model is not None and state.get("y") is not None:
            self.model._y = tuple(state["y"])


def controller_variables(spec: ControllerSpec) -> Tuple[Var, ...]:
    return inputs_of(CONTROLLER_INPUTS) + outputs_of(spec.model.outputs_signals) + parameters_from(spec.params)


class ControllerFmu(FmuBase):
    """A controller of the registry: doStep(t, h) reads the samples at t, advances its states
    over the previous interval, and outputs the command for [t, t + h] (fmi-contract.md)."""

    SPEC: ClassVar[ControllerSpec]

    def on_create(self) -> None:
        self.model: SampledAttitudeController | None = None

    def on_initialize(self) -> None:
        self.model = self.SPEC.model(params_of(self, self.SPEC.params))
        self.set_outputs(list(self.model.output_values()))

    def on_step(self, t: float, h: float) -> Sequence[float]:
        if not h > 0.0:
            raise ValueError(f"communication step h = {h!r} must be > 0")
        ins = self.inputs()
        rotation = so3.checked_rotation((tuple(ins[0:3]), tuple(ins[3:6]), tuple(ins[6:9])))
        model = self.model
        model.step(t, rotation, (ins[9], ins[10], ins[11]), ins[12], ins[13], (ins[14], ins[15]))
        return list(model.output_values())

    def get_private_state(self) -> dict:
        return {"model": self.model.snapshot() if self.model is not None else None}

    def set_private_state(self, state: dict) -> None:
        if self.model is not None and state.get("model") is not None:
            self.model.restore(state["model"])
