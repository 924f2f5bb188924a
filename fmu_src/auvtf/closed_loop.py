"""In-process closed-loop simulation of the plant and a controller (no FMI).

This is the reference the FMU co-simulation must reproduce: it performs the same master
algorithm as the runner (docs/interface.md, "The runner's algorithm"), calling the same core code the FMUs
wrap, and records the same columns under the same names (``plant.*``, ``controller.*``,
``runner.*``).

Row k of the result holds the values at t_k = k h: the plant's outputs at t_k, the controller's
outputs of its step at t_k, and the runner's signals held over [t_k, t_k + h]. The last row is
t = stop_time (the controller steps there too, the plant does not).

The Jacobi mode is libcosim's fixed-step algorithm on the exported system (runner/cosim/osp.py), so
that it can be matched bit for bit: its time grid is libcosim's, integer nanoseconds, t_k =
(k * step_ns) / 1e9 (``jacobi_time``; it may differ from k * h by an ulp), the models step by
t_(k+1) - t_k, and a command reaches the plant two steps later (the saturation is an FMU there).
``jacobi-direct`` is a plain Jacobi master with the saturation on the connection (no FMU of its
own) on the same time grid: the command reaches the plant one step later.

The controller's ``delay_steps`` is set from the topology (``COUPLING_DELAY``) unless the caller
sets it; ``predictor_torque_limit`` follows the scenario's torque limit the same way
(``coupled_controller_params``).
"""

from __future__ import annotations

from dataclasses import fields
from typing import Any, Callable, Dict, List, Mapping, Optional

from . import plant as plant_model
from .plant import PlantParams, Remus100Attitude, initial_state
from .registry import controller_spec
from .scenario import Scenario

ALGORITHMS = ("gauss-seidel", "jacobi", "jacobi-direct")

#: Communication steps by which each master topology delivers a command to the plant.
COUPLING_DELAY = {"gauss-seidel": 0, "jacobi": 2, "jacobi-direct": 1}

RUNNER_SIGNALS = ("theta_d", "psi_d", "tau_y_applied", "tau_z_applied", "tau_d_x", "tau_d_y", "tau_d_z")


def step_nanoseconds(step: float) -> int:
    """The communication step in whole nanoseconds, libcosim's time base (used by Jacobi mode)."""
    ns = round(step * 1e9)
    if ns < 1 or abs(ns - step * 1e9) > 1e-6:
        raise ValueError(f"step = {step!r} s is not a whole number of nanoseconds (libcosim's time base)")
    return ns


def jacobi_time(k: int, step_ns: int) -> float:
    """t_k of the Jacobi mode: the time point k * step_ns ns as the double libcosim hands the FMUs."""
    return (k * step_ns) / 1e9


def make_params(params_type: type, overrides: Optional[Mapping[str, Any]] = None) -> Any:
    """A parameter dataclass with named overrides; unknown names are an error naming them."""
    overrides = dict(overrides or {})
    names = {f.name for f in fields(params_type)}
    unknown = sorted(set(overrides) - names)
    if unknown:
        raise ValueError(f"unknown parameter(s) {', '.join(unknown)} for {params_type.__name__}")
    params = params_type(**overrides)
    params.validate()
    return params


def coupling_parameters(algorithm: str, scenario: Scenario) -> Dict[str, Any]:
    """The controller parameters a master's topology implies: ``delay_steps`` (the topology's
    delay) and ``predictor_torque_limit`` (the scenario's actuator limit)."""
    if algorithm not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {algorithm!r}: choose one of {', '.join(ALGORITHMS)}")
    return {"delay_steps": COUPLING_DELAY[algorithm], "predictor_torque_limit": scenario.torque_limit}


def coupled_controller_params(controller_params: Optional[Mapping[str, Any]], algorithm: str,
                              scenario: Scenario) -> Dict[str, Any]:
    """The controller overrides with the ``coupling_parameters`` the caller did not set."""
    out = coupling_parameters(algorithm, scenario)
    out.update(controller_params or {})
    return out


def column_names(controller: str = "proposed") -> List[str]:
    spec = controller_spec(controller)
    return (["time"] + [f"plant.{s.name}" for s in plant_model.OUTPUTS]
            + [f"controller.{s.name}" for s in spec.model.outputs_signals]  # type: ignore[attr-defined]
            + [f"runner.{n}" for n in RUNNER_SIGNALS])


def simulate(scenario: Scenario, controller: str = "proposed",
             controller_params: Optional[Mapping[str, Any]] = None,
             plant_params: Optional[Mapping[str, Any]] = None,
             algorithm: str = "gauss-seidel",
             progress: Optional[Callable[[int, int], None]] = None) -> Dict[str, List[float]]:
    """Run ``scenario`` in process; returns the result columns (see ``column_names``)."""
    cparams = coupled_controller_params(controller_params, algorithm, scenario)
    spec = controller_spec(controller)
    pparams = make_params(PlantParams, plant_params)
    ctrl = spec.model(make_params(spec.params, cparams))
    phi, theta, psi = scenario.initial_euler
    plant = Remus100Attitude(pparams, initial_state(phi, theta, psi, scenario.initial_omega,
                                                    roll_mode=pparams.roll_mode))
    rows: List[tuple] = []
    h = scenario.step
    n = scenario.steps
    applied_prev = (0.0, 0.0)
    command_prev = command_older = ctrl.tau_cmd
    jacobi = algorithm != "gauss-seidel"
    direct = algorithm == "jacobi-direct"
    step_ns = step_nanoseconds(h) if jacobi else 0
    for k in range(n + 1):
        t = jacobi_time(k, step_ns) if jacobi else scenario.time(k)
        y = plant.output_values()          # the values of plant.OUTPUTS (the rotation's rows first)
        rotation = ((y[0], y[1], y[2]), (y[3], y[4], y[5]), (y[6], y[7], y[8]))
        omega = (y[13], y[14], y[15])
        theta_d, psi_d = scenario.setpoint(t)
        if jacobi:
            # libcosim's fixed-step algorithm on the exported system (runner/cosim/osp.py): every FMU
            # steps on the values transferred after the previous step, and the saturation is an
            # FMU of its own, so a command reaches the plant two steps later (the initial command
            # before that); one step with the saturation on the connection (jacobi-direct).
            # Setpoint and disturbance come from a look-ahead source (no delay); the controller
            # gets the torque applied over the previous interval, as in Gauss-Seidel.
            applied = scenario.saturate(command_prev if direct else command_older)
            command_older = command_prev
            command_prev = ctrl.step(t, rotation, omega, theta_d, psi_d, applied_prev,
                                     jacobi_time(k + 1, step_ns) - t)
        else:
            applied = scenario.saturate(ctrl.step(t, rotation, omega, theta_d, psi_d, applied_prev, h))
        dist = scenario.disturbance(t)
        rows.append((t,) + y + ctrl.output_values()
                    + (theta_d, psi_d, applied[0], applied[1], dist[0], dist[1], dist[2]))
        if k < n:
            plant.step(jacobi_time(k + 1, step_ns) - t if jacobi else h, applied, dist)
        applied_prev = applied
        if progress is not None:
            progress(k + 1, n + 1)
    names = column_names(controller)
    return {name: list(column) for name, column in zip(names, zip(*rows))}
