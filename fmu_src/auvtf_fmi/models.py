"""FMU classes over the auvtf models: variables from the core's declarations, no math here.

Each FMU script (``AuvPlant.py``, ``TransverseFuzzyController.py``, ...) subclasses one of these
and sets its description; the variables come from the core's signal tables and parameter
dataclasses, so the FMU interface and the model can never disagree.

Steps are all or nothing: if a step raises or its outputs are not all finite, the model's state is
put back to what it was before the step (the glue keeps the previous outputs), so a rejected step
leaves the instance exactly where it was. The FMU state holds the model's complete state (the
plant's state vector, the controller's ``snapshot()``) plus the FMU layer's own counter; see
docs/fmu-inputs.md for what each input accepts, repairs and rejects.
"""

from __future__ import annotations

import math
from dataclasses import fields
from typing import Any, ClassVar, Sequence, Tuple

from auvtf import plant as plant_model
from auvtf import plant6dof
from auvtf.controller import INPUTS as CONTROLLER_INPUTS
from auvtf.controller import SampledAttitudeController
from auvtf.registry import ControllerSpec
from auvtf.signals import Signal, admissible, parameter_fields

from .base import FmuBase, Input, Output, Parameter, Var, fmt_value, state_mismatch
from .inputs import ROTATION_EXACT, ROTATION_REPAIRABLE, rotation_input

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
    """One FMU parameter per documented field of a core parameter dataclass (what it admits as
    the core declares it; the core's ``validate()`` checks it at initialization)."""
    out = []
    for f in parameter_fields(params_type):
        unit = f.metadata["unit"] or None
        kind = "Integer" if f.type in (int, "int") else None
        out.append(Parameter(f.name, unit, f.metadata["description"], f.default, type=kind,
                             admissible=admissible(f)))
    return tuple(out)


def params_of(fmu: FmuBase, params_type: type) -> Any:
    """The core parameter dataclass from the FMU's current parameter values, validated."""
    values = fmu.params()
    params = params_type(**{f.name: values[f.name] for f in fields(params_type) if f.name in values})
    params.validate()
    return params


def inputs_of(signals: Sequence[Signal]) -> Tuple[Var, ...]:
    """One FMU input per signal, with the signal's start value."""
    return tuple(Input(s.name, s.unit, s.description, s.start) for s in signals)


def outputs_of(signals: Sequence[Signal], initial: str = "exact") -> Tuple[Var, ...]:
    """One FMU output per signal (``initial="calculated"``: set by ``on_initialize``, no start)."""
    return tuple(Output(s.name, s.unit, s.description, initial=initial) for s in signals)


class PlantFmu(FmuBase):
    """The REMUS100 plant: doStep(t, h) integrates over [t, t + h] with inputs held.

    The parameter ``model`` chooses, at initialization, the paper's attitude plant
    (``auvtf.plant``, the default) or the 6-DOF model (``auvtf.plant6dof``; its coefficients are
    the parameters marked "6dof:"). The initial-state parameters are the state at t = 0, which the
    plant holds until t = 0: a step that ends at or before 0 keeps it (and its outputs), a step
    across 0 integrates over [0, t + h]. So a master may start a step early to pass the plant's
    initial outputs on before t = 0 (fmpy's SSP simulator, which starts every connection at 0:
    docs/interface.md, "Hosts that start every connection at 0").
    """

    VARIABLES = (inputs_of(plant_model.INPUTS) + outputs_of(plant_model.FMU_OUTPUTS, "calculated")
                 + parameters_from(plant_model.PlantParams) + PLANT_INITIAL
                 + parameters_from(plant6dof.SixDofParams))

    def on_create(self) -> None:
        self.model: plant_model.Remus100Attitude | plant6dof.Remus100SixDof | None = None

    def on_initialize(self) -> None:
        params = params_of(self, plant_model.PlantParams)
        six = params_of(self, plant6dof.SixDofParams)
        v = self.params()
        euler, omega = (v["phi0"], v["theta0"], v["psi0"]), (v["omega_x0"], v["omega_y0"], v["omega_z0"])
        if params.model == "6dof":
            y = plant6dof.initial_vector(params, *euler, omega)
            self.model = plant6dof.Remus100SixDof(params, six, y)
            sub_step = six.max_internal_step_6dof
        else:
            state = plant_model.initial_state(*euler, omega, roll_mode=params.roll_mode)
            self.model = plant_model.Remus100Attitude(params, state)
            sub_step = params.max_internal_step
        # At most MAX_INTERNAL_STEPS RK4 sub-steps per doStep: a huge h is refused, not a hang.
        self._h_max = min(self.MAX_STEP_SIZE, plant_model.MAX_INTERNAL_STEPS * sub_step)
        self.set_outputs(list(self.model.fmu_output_values()))

    def on_step(self, t: float, h: float) -> Sequence[float]:
        t_end = t + h
        if t_end <= 0.0:                    # before t = 0: the initial state holds (class docstring)
            return self.outputs()
        if t < 0.0:
            h = t_end
        tau_y, tau_z, dx, dy, dz = self.inputs()
        model = self.model
        y0 = model.vector
        model.step(h, (tau_y, tau_z), (dx, dy, dz))
        outs = list(model.fmu_output_values())
        if not math.isfinite(sum(outs)) and not all(map(math.isfinite, outs)):
            model.vector = y0               # the glue rejects the step: keep the state too
        return outs

    def get_private_state(self) -> dict:
        """The integrated state vector: 10 entries (quaternion, body rates, NED position) for the
        attitude model, 13 (quaternion, body velocity, NED position) for the 6-DOF model."""
        return {"y": list(self.model.vector) if self.model is not None else None}

    def set_private_state(self, state: dict) -> None:
        """Restore the state vector; ValueError (state refused) unless it is as many finite numbers
        as the model has (and p = 0 with the attitude model's roll locked)."""
        if self.model is None:
            return
        y = state.get("y")
        size = len(self.model.vector)
        if not (isinstance(y, list) and len(y) == size
                and all(type(x) in (int, float) and math.isfinite(x) for x in y)):
            raise ValueError(f"plant state 'y' must be {size} finite numbers")
        if (isinstance(self.model, plant_model.Remus100Attitude) and self.model.params.roll_mode == "locked"
                and y[4] != 0.0):
            # The locked-roll integrator takes p = 0 as given (auvtf.plant.locked_roll_rk4).
            raise ValueError(f"plant state 'y' has roll rate p = {fmt_value(float(y[4]))} but roll is locked")
        self.model.vector = tuple(float(x) for x in y)


def controller_variables(spec: ControllerSpec) -> Tuple[Var, ...]:
    """Inputs (start: a valid operating point), outputs (calculated: ``on_initialize`` sets them
    from the parameters, e.g. alpha(0)) and the parameters of a controller of the registry."""
    return (inputs_of(CONTROLLER_INPUTS) + outputs_of(spec.model.outputs_signals, "calculated")
            + parameters_from(spec.params))


class ControllerFmu(FmuBase):
    """A controller of the registry: doStep(t, h) reads the samples at t, advances its states
    over the previous interval, and outputs the command for [t, t + h] (docs/interface.md, "Step semantics")."""

    SPEC: ClassVar[ControllerSpec]
    #: Every input 0 before the first sample is a priming step (``auvtf_fmi.base``): R = 0 is no
    #: rotation, but a master that starts its connections at 0 has not passed the plant's on yet.
    PRIMING = True

    def on_create(self) -> None:
        self.model: SampledAttitudeController | None = None
        self.repairs = 0                    # rotation inputs re-projected so far

    def awaiting_first_sample(self) -> bool:
        """True until the controller has taken its first sample (its ``t_prev`` is still None)."""
        return self.model is not None and self.model.t_prev is None

    def on_initialize(self) -> None:
        self.model = self.SPEC.model(params_of(self, self.SPEC.params))
        predictor = self.model.predictor
        if predictor is not None:
            # The predictor integrates the nominal plant over the interval past and the
            # delay_steps intervals ahead: the plant's bound on RK4 sub-steps per doStep, shared.
            self._h_max = min(self.MAX_STEP_SIZE, plant_model.MAX_INTERNAL_STEPS * predictor.nominal.max_internal_step
                              / (predictor.delay_steps + 1))
        self.set_outputs(list(self.model.output_values()))

    def on_step(self, t: float, h: float) -> Sequence[float]:
        r11, r12, r13, r21, r22, r23, r31, r32, r33, p, q, r, theta_d, psi_d, ty, tz = self.inputs()
        rotation, err = rotation_input(((r11, r12, r13), (r21, r22, r23), (r31, r32, r33)))
        if err:
            self._repaired(t, err)
        model = self.model
        saved = model.checkpoint()
        try:
            model.step(t, rotation, (p, q, r), theta_d, psi_d, (ty, tz), h)
            outs = list(model.output_values())
        except BaseException:
            model.rollback(saved)           # all or nothing: the glue rejects the step
            raise
        if not math.isfinite(sum(outs)) and not all(map(math.isfinite, outs)):
            model.rollback(saved)
        return outs

    def _repaired(self, t: float, err: float) -> None:
        """Count a re-projected rotation input; the first one is logged as a warning."""
        if self.repairs == 0:
            self.log_warning(f"input R11..R33 at t = {fmt_value(float(t))} was re-projected to the "
                             f"nearest rotation (|R^T R - I| = {err:.3g}, accepted unchanged up to "
                             f"{ROTATION_EXACT:g}, re-projected up to {ROTATION_REPAIRABLE:g}); "
                             "further re-projections are counted and reported at terminate")
        self.repairs += 1

    def on_terminate(self) -> None:
        if self.repairs:
            self.log_warning(f"{self.repairs} rotation input(s) were re-projected to the nearest rotation")

    def get_private_state(self) -> dict:
        """The controller's ``snapshot()`` and the re-projection counter."""
        return {"model": self.model.snapshot() if self.model is not None else None,
                "repairs": self.repairs}

    def set_private_state(self, state: dict) -> None:
        """Restore a snapshot; ValueError (state refused) if it does not fit this controller."""
        repairs = state.get("repairs")
        if type(repairs) is not int or repairs < 0:
            raise ValueError("controller state 'repairs' must be a count")
        if self.model is not None:
            snap = state.get("model")
            problem = state_mismatch(_plain_copy(self.model.snapshot()), snap, "controller state")
            if problem:
                raise ValueError(problem)
            self.model.restore(snap)
        self.repairs = repairs


def _plain_copy(x: Any) -> Any:
    """Tuples to lists, recursively (the shape a snapshot has after a JSON round trip)."""
    if isinstance(x, (list, tuple)):
        return [_plain_copy(v) for v in x]
    if isinstance(x, dict):
        return {k: _plain_copy(v) for k, v in x.items()}
    return x
