"""Compensation of the master's coupling delay: the state at which a command will act.

A co-simulation master may deliver a controller's command to the plant ``d = delay_steps``
communication steps after the controller computed it (docs/coupling-delay.md): 0 under
Gauss-Seidel, 1 under a plain Jacobi master (every FMU steps on the outputs of the previous
step), 2 in a Jacobi master with a saturation FMU between controller and plant (libcosim and the
project's OSP export). The command computed at t_k then acts over [t_(k+d), t_(k+d+1)], and
the d commands the controller issued before it are still in the pipeline: the controller knows
them.

The predictor integrates the nominal plant model (``auvtf.plant.stepper``) from the measured
state at t_k through those d commands, each saturated at ``torque_limit`` (the actuator limit the
master applies), to the state at t_(k+d); the control law is evaluated there.

The nominal model lacks the disturbance and every model error, and a prediction without them
drifts, and its steady-state error grows with d. So the predictor also
estimates the unmodelled moment m from the innovation of the interval just past::

    m <- m + a J (omega_measured(t_k) - omega_model(t_k)) / h,    a = h / (filter_time + h)

with ``omega_model(t_k)`` the nominal one-step prediction from the measured state at t_(k-1)
under the torque actually applied over that interval (the controller's ``tau_*_applied`` input)
*plus the current estimate m*; m is added to the torques of the prediction. The update is a
first-order low pass of the innovation whose fixed point is the moment that makes the model
reproduce the measurement over a step. (Low-passing the raw ``J (omega_meas - omega_model) / h``
of a model without m instead, as a prototype did, underestimates m wherever the damping is
steep: the pitch damping 188 q|q| absorbs part of the moment within the step; a test checks
the fixed point.) It is not the IT2-FLS estimate, which serves
the control law.

The predictor holds no state of its own (the controller does, in immutable values), so that a
controller's ``checkpoint`` stays a complete undo point.
"""

from __future__ import annotations

from typing import Sequence, Tuple

from . import so3
from .plant import MAX_INTERNAL_STEPS, PlantParams, stepper
from .scenario import clip_torque
from .signals import Vec2
from .so3 import Mat3, Vec3

State = Tuple[float, ...]
"""The nominal plant's 10-vector (q0..q3, p, q, r, x, y, z)."""

_ZERO3: Vec3 = (0.0, 0.0, 0.0)


class DelayPredictor:
    """Nominal-model prediction over the commands in flight (see the module docstring)."""

    def __init__(self, delay_steps: int, torque_limit: float, filter_time: float,
                 nominal: PlantParams = PlantParams()) -> None:
        nominal.validate()
        self.delay_steps = delay_steps
        self.torque_limit = torque_limit
        self.filter_time = filter_time
        self.nominal = nominal
        self._step = stepper(nominal)
        self._locked = nominal.roll_mode == "locked"
        self.longest_interval = MAX_INTERNAL_STEPS * nominal.max_internal_step

    def state_of(self, rotation: Mat3, omega: Vec3) -> State:
        """The nominal model's state for a measured sample (roll rate 0 with roll locked)."""
        q = so3.quat_from_matrix(rotation)
        p = 0.0 if self._locked else omega[0]
        return q + (p, omega[1], omega[2]) + _ZERO3

    def saturate(self, tau: Vec2) -> Vec2:
        """A command in flight as the actuator will apply it."""
        return clip_torque(tau, self.torque_limit)

    def moment_estimate(self, previous: Vec2, state_prev: State, state: State,
                        tau_applied: Vec2, h: float) -> Vec2:
        """The unmodelled moment (pitch, yaw), N m, updated by the interval [t - h, t].

        An interval longer than the plant's integration budget (``MAX_INTERNAL_STEPS`` sub-steps:
        2000 s by default, a gap in the master's time, not a sample) leaves the estimate as it is:
        integrating it would stall the step, and its innovation says nothing about a moment.
        """
        if h > self.longest_interval:
            return previous
        model = self._step(state_prev, h, tau_applied, (0.0, previous[0], previous[1]))
        a = h / (self.filter_time + h)
        return (previous[0] + a * self.nominal.Jy * (state[5] - model[5]) / h,
                previous[1] + a * self.nominal.Jz * (state[6] - model[6]) / h)

    def predict(self, state: State, in_flight: Sequence[Vec2], moment: Vec2, h: float) -> Tuple[Mat3, Vec3]:
        """(R, omega) after the commands ``in_flight`` (oldest first) have acted, h each."""
        extra = (0.0, moment[0], moment[1])
        y = state
        for tau in in_flight:
            y = self._step(y, h, self.saturate(tau), extra)
        return so3.matrix_from_quat((y[0], y[1], y[2], y[3])), (y[4], y[5], y[6])
