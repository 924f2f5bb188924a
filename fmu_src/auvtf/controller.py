"""The sampled-data structure shared by the three attitude controllers.

Step semantics (fmi-contract.md): ``step(t, ...)`` receives the samples at t, first advances the
controller's internal states over the previous interval [t_prev, t] (only now are the torques
actually applied during that interval known), then computes the command to hold over the next
interval.

Integration across a sample (a documented choice, see model-and-control.md section 4):

- alpha, the transverse virtual state, is integrated with ``substeps`` forward-Euler steps over
  the previous interval, the measured attitude held at its sample (zero-order hold). The first
  sub-step uses the alpha_dot computed at the previous sample; each further sub-step evaluates
  the kinematic law again. ``substeps = 1`` is plain forward Euler; more sub-steps let smaller
  eps be used at the price of one kinematic evaluation each.
- d/dt(omega_c), the feedforward's derivative, is the backward difference over the previous
  interval, optionally low-passed (``rate_filter_time``; 0 = no filter).
- Subclasses integrate their dynamic-loop states in ``_advance_inner`` (exactly where linear).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from typing import Any, Dict, Mapping, Optional, Tuple

from . import so3
from .signals import Signal, Vec2, check_finite, check_range
from .so3 import Mat3, Vec3
from .transverse import ErrorSignal, TransverseKinematics, validate_eps

# Signals every controller outputs, in this order, before its own diagnostics.
COMMON_OUTPUTS: Tuple[Signal, ...] = (
    Signal("tau_y_cmd", "N.m", "commanded (unsaturated) pitch torque for the next interval"),
    Signal("tau_z_cmd", "N.m", "commanded (unsaturated) yaw torque for the next interval"),
    Signal("err_x", "rad", "attitude error vee(log(R_d^T R)), x component"),
    Signal("err_y", "rad", "attitude error vee(log(R_d^T R)), y component"),
    Signal("err_z", "rad", "attitude error vee(log(R_d^T R)), z component"),
    Signal("omega_y_c", "rad/s", "commanded pitch rate of the kinematic loop"),
    Signal("omega_z_c", "rad/s", "commanded yaw rate of the kinematic loop"),
    Signal("alpha", "rad", "transverse-function virtual state alpha"),
)

# Inputs every controller reads, in this order.
INPUTS: Tuple[Signal, ...] = tuple(
    Signal(f"R{i}{j}", "1", f"body-to-NED rotation matrix, row {i} column {j}")
    for i in (1, 2, 3) for j in (1, 2, 3)
) + (
    Signal("omega_x", "rad/s", "body roll rate p"),
    Signal("omega_y", "rad/s", "body pitch rate q"),
    Signal("omega_z", "rad/s", "body yaw rate r"),
    Signal("theta_d", "rad", "pitch setpoint (Z-Y-X Euler angle)"),
    Signal("psi_d", "rad", "yaw setpoint (Z-Y-X Euler angle)"),
    Signal("tau_y_applied", "N.m", "pitch torque actually applied during the previous interval"),
    Signal("tau_z_applied", "N.m", "yaw torque actually applied during the previous interval"),
)


#: Upper bound of ``substeps``: each sub-step costs a kinematic evaluation per sample.
MAX_SUBSTEPS = 1000


def validate_kinematic(eps: float, substeps: int, rate_filter_time: float) -> None:
    """Checks shared by every controller's parameter set (eps is checked by the kinematics)."""
    if not (isinstance(substeps, int) and 1 <= substeps <= MAX_SUBSTEPS):
        raise ValueError(f"invalid parameter substeps = {substeps!r}: must be an integer in [1, {MAX_SUBSTEPS}]")
    check_range("rate_filter_time", rate_filter_time, 0.0, low_open=False)


def validate_controller_params(params: Any, positive: Tuple[str, ...],
                               nonnegative: Tuple[str, ...] = ()) -> None:
    """The checks every controller's parameter set starts with: all floats finite, eps in
    (0, 2 pi), substeps and rate filter admissible, then the named gains > 0 and >= 0."""
    check_finite(params)
    validate_eps(params.eps)
    validate_kinematic(params.eps, params.substeps, params.rate_filter_time)
    for name in positive:
        check_range(name, getattr(params, name), 0.0)
    for name in nonnegative:
        check_range(name, getattr(params, name), 0.0, low_open=False)


class SampledAttitudeController(ABC):
    """Base class: kinematic loop, alpha integration, feedforward derivative, timing."""

    outputs_signals: Tuple[Signal, ...] = COMMON_OUTPUTS
    #: Attributes that, with the parameters, determine the future (for snapshot/restore).
    state_fields: Tuple[str, ...] = (
        "alpha", "alpha_dot", "rho", "jac", "err", "omega_c", "omega_c_dot", "tau_cmd", "e_w",
        "t_prev", "_r_e_prev", "_roll_rate_prev", "_setpoint", "_r_d")

    def __init__(self, *, eps: float, alpha_d: float, alpha0: float, kinematic_gain: Vec3,
                 error_of: ErrorSignal, substeps: int, rate_filter_time: float) -> None:
        validate_kinematic(eps, substeps, rate_filter_time)
        self.kinematics = TransverseKinematics(eps, alpha_d)
        self._gain = kinematic_gain
        self._error_of = error_of
        self._substeps = substeps
        self._rate_filter_time = rate_filter_time
        self.alpha = alpha0
        self.alpha_dot = 0.0
        self.rho: Vec3 = (0.0, 0.0, 0.0)
        self.jac: Mat3 = so3.IDENTITY          # E of the current sample
        self.err: Vec3 = (0.0, 0.0, 0.0)
        self.omega_c: Vec2 = (0.0, 0.0)
        self.omega_c_dot: Vec2 = (0.0, 0.0)
        self.tau_cmd: Vec2 = (0.0, 0.0)
        self.e_w: Vec2 = (0.0, 0.0)
        self.t_prev: Optional[float] = None
        self._r_e_prev: Mat3 = so3.IDENTITY
        self._roll_rate_prev = 0.0
        self._setpoint: Tuple[float, float] = (math.nan, math.nan)
        self._r_d: Mat3 = so3.IDENTITY

    # -- the contract's step ---------------------------------------------------------------

    def step(self, t: float, rotation: Mat3, omega: Vec3, theta_d: float, psi_d: float,
             tau_applied: Vec2) -> Vec2:
        """Advance over [t_prev, t], then return the torque command for [t, t + h]."""
        if self.t_prev is not None:
            h = t - self.t_prev
            if not h > 0.0:
                raise ValueError(f"time must increase: t = {t!r} after t = {self.t_prev!r}")
            dtau = (tau_applied[0] - self.tau_cmd[0], tau_applied[1] - self.tau_cmd[1])
            self._advance_alpha(h)
            self._advance_inner(h, dtau, tau_applied)
        else:
            h = 0.0
        if (theta_d, psi_d) != self._setpoint:
            self._setpoint = (theta_d, psi_d)
            self._r_d = so3.desired_attitude(theta_d, psi_d)
        r_e = so3.matmul_tn(self._r_d, rotation)
        p, q, r = omega
        u, self.rho, self.jac = self.kinematics.control(r_e, self.alpha, p, self._gain, self._error_of, self.rho)
        omega_c = (u[0], u[1])
        self.alpha_dot = u[2]
        if h > 0.0:
            raw = ((omega_c[0] - self.omega_c[0]) / h, (omega_c[1] - self.omega_c[1]) / h)
            tf = self._rate_filter_time
            if tf > 0.0:
                a = h / (tf + h)
                raw = (self.omega_c_dot[0] + a * (raw[0] - self.omega_c_dot[0]),
                       self.omega_c_dot[1] + a * (raw[1] - self.omega_c_dot[1]))
            self.omega_c_dot = raw
        self.omega_c = omega_c
        self.e_w = (q - omega_c[0], r - omega_c[1])
        self.err = so3.log(r_e, self.err)
        self.tau_cmd = self._inner_command(rotation, omega)
        self._r_e_prev = r_e
        self._roll_rate_prev = p
        self.t_prev = t
        return self.tau_cmd

    def snapshot(self) -> Dict[str, Any]:
        """Everything that determines the future besides the parameters (plain data)."""
        return {name: getattr(self, name) for name in self.state_fields}

    def restore(self, state: Mapping[str, Any]) -> None:
        """Undo to a ``snapshot`` (lists, as from JSON, become tuples again)."""
        missing = set(self.state_fields) - set(state)
        if missing:
            raise ValueError(f"controller state lacks {', '.join(sorted(missing))}")
        for name in self.state_fields:
            setattr(self, name, _as_tuples(state[name]))

    def checkpoint(self) -> Dict[str, Any]:
        """A cheap undo point for one ``step`` (``rollback`` returns to it).

        A shallow copy of the attributes is a complete copy of the state, because every state
        attribute holds an immutable value (floats, tuples, None) that ``step`` replaces rather
        than mutates (a test checks this). Unlike ``snapshot`` it is not plain data.
        """
        return self.__dict__.copy()

    def rollback(self, checkpoint: Dict[str, Any]) -> None:
        """Return to a ``checkpoint`` of this instance (all or nothing for a failed step)."""
        self.__dict__.clear()
        self.__dict__.update(checkpoint)

    def _advance_alpha(self, h: float) -> None:
        n = self._substeps
        dt = h / n
        alpha = self.alpha + dt * self.alpha_dot
        rho = self.rho
        for _ in range(n - 1):
            u, rho, _ = self.kinematics.control(self._r_e_prev, alpha, self._roll_rate_prev, self._gain,
                                             self._error_of, rho)
            alpha += dt * u[2]
        self.alpha = alpha

    # -- what each controller adds -----------------------------------------------------------

    @abstractmethod
    def _advance_inner(self, h: float, dtau: Vec2, tau_applied: Vec2) -> None:
        """Advance the dynamic-loop states over the previous interval of length h."""

    @abstractmethod
    def _inner_command(self, rotation: Mat3, omega: Vec3) -> Vec2:
        """The torque command from the current e_w, omega_c_dot and the loop's states."""

    def output_values(self) -> Tuple[float, ...]:
        """Values of ``outputs_signals``, in order."""
        return (self.tau_cmd[0], self.tau_cmd[1], self.err[0], self.err[1], self.err[2],
                self.omega_c[0], self.omega_c[1], self.alpha) + self._diagnostics()

    def _diagnostics(self) -> Tuple[float, ...]:
        return ()


def _as_tuples(value: Any) -> Any:
    """Nested lists to nested tuples (the controllers' vectors and matrices are tuples)."""
    if isinstance(value, list):
        return tuple(_as_tuples(v) for v in value)
    return value
