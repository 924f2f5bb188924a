"""The sampled-data structure shared by the three attitude controllers.

Step semantics (docs/interface.md, "Step semantics"): ``step(t, ...)`` receives the samples at t, first advances the
controller's internal states over the previous interval [t_prev, t] (only now are the torques
actually applied during that interval known), then computes the command to hold over the next
interval.

Integration across a sample (a documented choice, see docs/controller.md, "Across a sample"):

- alpha, the transverse virtual state, is integrated with ``substeps`` forward-Euler steps over
  the previous interval, the measured attitude held at its sample (zero-order hold). The first
  sub-step uses the alpha_dot computed at the previous sample; each further sub-step evaluates
  the kinematic law again. ``substeps = 1`` is plain forward Euler; more sub-steps let smaller
  eps be used at the price of one kinematic evaluation each.
- d/dt(omega_c), the feedforward's derivative, is the backward difference over the previous
  interval, optionally low-passed (``rate_filter_time``; 0 = no filter).
- Subclasses integrate their dynamic-loop states in ``_advance_inner`` (exactly where linear).

The sign of eps (eq. 19, docs/controller.md): ``eps_sign = "rule"`` re-chooses it at every
setpoint change as ``eps = -abs(eps) sgn(theta_d - theta)``, theta the measured pitch: the sign
picks which alpha branch attracts, and the rule picks the one the manoeuvre's pitch rate favours.
alpha keeps its value across a change of sign. Where alpha = alpha_d, G = f(a_d)^T f(a) = I for
either sign, so z is continuous in the sign; elsewhere z jumps by at most 2 abs(eps), less than
the setpoint change that triggers it, and E stays invertible (det E = -(1 - cos eps) for either
sign). Changing the sign is the same as shifting alpha and alpha_d by pi: f_(-eps)(a) = f_eps(a + pi).
A tie (theta_d = theta exactly) keeps the current sign. ``"positive"`` and ``"negative"`` fix it.

The rate command limit (``rate_command_limit``, beyond the paper): where the kinematic law asks
for a pitch or yaw rate above the limit, u = [omega_c, alpha_dot] is scaled down as a whole, so
E u keeps its direction and rho_dot = -s k1 rho (0 < s <= 1) still decreases |rho| (with roll
locked, mu = 0). The vehicle cannot follow faster rates anyway (15 N m against the pitch damping
holds at most q = 0.27 rad/s: 188 q^2 + 2 u0 q = 15); asking for them after a large upset (a stuck actuator that flips
the vehicle) drives alpha into the divergent "spinning" mode, from which the loop did not recover
without the limit (docs/controller.md). 0 turns it off.

The coupling delay (``delay_steps``, ``auvtf.predictor``): with d > 0 the law is evaluated at the
state predicted for the moment its command will act, and the saturation auxiliary systems compare
the applied torque they receive with the command that produced it, d steps earlier, not with the
latest command (otherwise a delayed loop looks saturated at every step).

Roll (``roll_control``, beyond the paper; ``auvtf.roll``): ``"paper"`` is the paper's law, which
leaves roll to the transverse function (with roll locked there is none). ``"gravity_tilt"`` adds
the roll loop for a plant with free roll: the roll error goes to a PID whose moment is made by
tilting the nose about the body z axis, and the law steers to that tilted, roll-following attitude
(``auvtf.roll.steered_error``) with the tilt's rate as its reference rate. The output err_x..z
stays the error to the setpoint's attitude.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, ClassVar, Dict, Mapping, Optional, Tuple

from . import so3
from .predictor import DelayPredictor
from .roll import ROLL_CONTROL_MODES, ROLL_REST, RollTiltLoop, steered_error, twist_angle
from .signals import (NONNEGATIVE, POSITIVE, RATE_SIGNALS, ROTATION_SIGNALS, Bounds, Signal, Vec2, check_finite,
                      check_range, param, reduce_fields)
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
INPUTS: Tuple[Signal, ...] = ROTATION_SIGNALS + RATE_SIGNALS + (
    Signal("theta_d", "rad", "pitch setpoint (Z-Y-X Euler angle)"),
    Signal("psi_d", "rad", "yaw setpoint (Z-Y-X Euler angle)"),
    Signal("tau_y_applied", "N.m", "pitch torque actually applied during the previous interval"),
    Signal("tau_z_applied", "N.m", "yaw torque actually applied during the previous interval"),
)


#: Whether this module runs compiled (``auvtf.compiled``): its instances have no ``__dict__``
#: then, which ``SampledAttitudeController.checkpoint`` copies in pure Python.
_COMPILED = not __file__.endswith(".py")

#: Upper bound of ``substeps``: each sub-step costs a kinematic evaluation per sample.
MAX_SUBSTEPS = 1000
#: Upper bound of ``delay_steps``: each step of delay costs a nominal-model step per sample.
MAX_DELAY_STEPS = 100
#: How the sign of eps is chosen (eq. 19): by the rule at every setpoint change, or fixed.
EPS_SIGN_MODES = ("rule", "positive", "negative")


@dataclass(frozen=True)
class SharedControllerParams:
    """The parameters every controller has (each controller's dataclass extends this one)."""

    def __reduce__(self) -> Tuple[Any, ...]:
        return reduce_fields(self)

    eps: float = param(0.1, "rad", "abs(eps): magnitude of the transverse parameter, the angle of f(alpha), "
                       "in (0, 2 pi); its sign is chosen by eps_sign", bounds=Bounds(0.0, 2.0 * math.pi))
    eps_sign: str = param("rule", "", "sign of eps: 'rule' (eq. 19: -sgn(theta_d - theta) at every setpoint "
                          "change), 'positive' or 'negative' (fixed)", choices=EPS_SIGN_MODES)
    alpha_d: float = param(math.pi / 2.0, "rad", "reference of the virtual state alpha")
    alpha0: float = param(0.15, "rad", "initial virtual state alpha(0)")
    J0_y: float = param(3.45 + 4.88, "kg.m2", "nominal pitch inertia used by the feedforward", bounds=POSITIVE)
    J0_z: float = param(3.45 + 4.88, "kg.m2", "nominal yaw inertia used by the feedforward", bounds=POSITIVE)
    substeps: int = param(1, "", "forward-Euler sub-steps of alpha (and of the auxiliary system while "
                          "saturated) per sample", bounds=Bounds(1, MAX_SUBSTEPS, low_open=False, high_open=False))
    rate_filter_time: float = param(0.0, "s", "low-pass time constant on d/dt(omega_c); 0 = raw difference",
                                    bounds=NONNEGATIVE)
    delay_steps: int = param(0, "", "communication steps by which the command reaches the plant: 0 "
                             "Gauss-Seidel, 1 Jacobi, 2 Jacobi with a saturation FMU between; > 0 "
                             "turns the delay predictor on",
                             bounds=Bounds(0, MAX_DELAY_STEPS, low_open=False, high_open=False))
    predictor_torque_limit: float = param(15.0, "N.m", "actuator limit the delay predictor applies to "
                                          "the commands still in flight", bounds=POSITIVE)
    predictor_filter_time: float = param(0.5, "s", "low-pass time constant of the delay predictor's "
                                         "unmodelled-moment estimate; 0 = unfiltered", bounds=NONNEGATIVE)
    rate_command_limit: float = param(0.5, "rad/s", "largest commanded pitch/yaw rate: u = [omega_c, "
                                      "alpha_dot] is scaled down as a whole beyond it (beyond the paper); "
                                      "0 = no limit (the paper's law)", bounds=NONNEGATIVE)
    roll_control: str = param("paper", "", "roll with free roll: 'paper' (the paper's law) or 'gravity_tilt' "
                              "(beyond the paper: a roll PID acting through a tilt of the nose, docs/controller.md)",
                              choices=ROLL_CONTROL_MODES)
    roll_bandwidth: float = param(0.8, "rad/s", "gravity_tilt: the roll loop's triple closed-loop pole", bounds=POSITIVE)
    roll_inertia: float = param(0.242, "kg.m2", "gravity_tilt: nominal roll inertia with sway free (6-DOF "
                                "REMUS100: 0.242)", bounds=POSITIVE)
    roll_restoring: float = param(5.86, "N.m", "gravity_tilt: nominal restoring moment z_g W (6-DOF REMUS100: "
                                  "5.86)", bounds=POSITIVE)
    tilt_limit: float = param(0.1, "rad", "gravity_tilt: largest tilt of the nose the roll loop asks for",
                              bounds=Bounds(0.0, 0.5 * math.pi))
    tilt_rate_limit: float = param(0.03, "rad/s", "gravity_tilt: largest tilt rate fed forward to the law as its "
                                   "reference rate", bounds=NONNEGATIVE)


def validate_kinematic(substeps: int, rate_filter_time: float) -> None:
    """Checks shared by every controller's parameter set (eps is checked by the kinematics)."""
    if not (isinstance(substeps, int) and 1 <= substeps <= MAX_SUBSTEPS):
        raise ValueError(f"invalid parameter substeps = {substeps!r}: must be an integer in [1, {MAX_SUBSTEPS}]")
    check_range("rate_filter_time", rate_filter_time, 0.0, low_open=False)


def validate_controller_params(params: Any, positive: Tuple[str, ...],
                               nonnegative: Tuple[str, ...] = ()) -> None:
    """The checks every controller's parameter set starts with: all floats finite, abs(eps) in
    (0, 2 pi), the sign mode, substeps, rate filter and delay admissible, then the named gains
    > 0 and >= 0."""
    check_finite(params)
    validate_eps(params.eps)
    if params.eps_sign not in EPS_SIGN_MODES:
        raise ValueError(f"invalid parameter eps_sign = {params.eps_sign!r}: must be one of {EPS_SIGN_MODES}")
    validate_kinematic(params.substeps, params.rate_filter_time)
    d = params.delay_steps
    if not (type(d) is int and 0 <= d <= MAX_DELAY_STEPS):
        raise ValueError(f"invalid parameter delay_steps = {d!r}: must be an integer in [0, {MAX_DELAY_STEPS}]")
    check_range("predictor_torque_limit", params.predictor_torque_limit, 0.0)
    check_range("predictor_filter_time", params.predictor_filter_time, 0.0, low_open=False)
    check_range("rate_command_limit", params.rate_command_limit, 0.0, low_open=False)
    if params.roll_control not in ROLL_CONTROL_MODES:
        raise ValueError(f"invalid parameter roll_control = {params.roll_control!r}: must be one of "
                         f"{ROLL_CONTROL_MODES}")
    for name in ("roll_bandwidth", "roll_inertia", "roll_restoring"):
        check_range(name, getattr(params, name), 0.0)
    check_range("tilt_limit", params.tilt_limit, 0.0, high=0.5 * math.pi)
    check_range("tilt_rate_limit", params.tilt_rate_limit, 0.0, low_open=False)
    for name in positive:
        check_range(name, getattr(params, name), 0.0)
    for name in nonnegative:
        check_range(name, getattr(params, name), 0.0, low_open=False)


def held_rate_step(k: float, dt: float) -> Tuple[float, float]:
    """(decay, gain) of the exact solution of x_dot = -k x + u over dt with k and u held:
    x <- decay x + gain u (exponential Euler). The auxiliary systems use it where forward Euler
    is unstable (k dt > 2, which a long saturation reaches). k must not be very negative: exp(-k dt)
    overflows; Comparison 2's k is >= K_chi > 0, the proposed controller's singular term is solved
    separately (``auvtf.proposed.saturated_lambda_step``)."""
    kdt = k * dt
    decay = math.exp(-kdt)
    return decay, (dt if abs(kdt) < 1e-12 else (1.0 - decay) / k)


def initial_eps_sign(mode: str) -> int:
    """The sign of eps before the first setpoint: the fixed one, or eq. (19)'s for a climb."""
    return 1 if mode == "positive" else -1


class SampledAttitudeController(ABC):
    """Base class: kinematic loop, alpha integration, feedforward derivative, timing."""

    outputs_signals: ClassVar[Tuple[Signal, ...]] = COMMON_OUTPUTS
    #: Attributes that, with the parameters, determine the future (for snapshot/restore).
    state_fields: ClassVar[Tuple[str, ...]] = (
        "alpha", "alpha_dot", "rho", "jac", "err", "omega_c", "omega_c_dot", "tau_cmd", "e_w",
        "t_prev", "_r_e_prev", "_roll_rate_prev", "_setpoint", "_r_d", "eps_sign",
        "_commands_before", "_moment", "_measured_prev", "measured_omega", "law_state",
        "roll_state", "_reference_rate_prev")

    def __init__(self, shared: SharedControllerParams, *, kinematic_gain: Vec3,
                 error_of: ErrorSignal) -> None:
        validate_controller_params(shared, ())
        eps = shared.eps
        self._kinematics_of = {1: TransverseKinematics(eps, shared.alpha_d),
                               -1: TransverseKinematics(-eps, shared.alpha_d)}
        self._sign_rule = shared.eps_sign == "rule"
        self.eps_sign = initial_eps_sign(shared.eps_sign)
        self.kinematics = self._kinematics_of[self.eps_sign]
        self._gain = kinematic_gain
        self._error_of = error_of
        self._substeps = shared.substeps
        self._rate_filter_time = shared.rate_filter_time
        self._rate_command_limit = shared.rate_command_limit
        self._roll = (RollTiltLoop(shared.roll_bandwidth, shared.roll_inertia, shared.roll_restoring,
                                   shared.tilt_limit, shared.tilt_rate_limit)
                      if shared.roll_control == "gravity_tilt" else None)
        self.roll_state = ROLL_REST
        self._reference_rate_prev: Vec3 = (0.0, 0.0, 0.0)      # the tilt's (gravity_tilt only)
        d = shared.delay_steps
        self.predictor = (DelayPredictor(d, shared.predictor_torque_limit, shared.predictor_filter_time)
                          if d > 0 else None)
        self.alpha = shared.alpha0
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
        # Delay compensation: the d commands issued before tau_cmd, oldest first (the first one
        # produced the applied torque the next step reports), the unmodelled-moment estimate and
        # the previous measured state (the predictor's nominal-model state).
        self._commands_before: Tuple[Vec2, ...] = (self.tau_cmd,) * d
        self._moment: Vec2 = (0.0, 0.0)
        # (the rest state until the first step: the same shape always, for the FMU state's check)
        self._measured_prev: Tuple[float, ...] = (1.0,) + (0.0,) * 9
        self.measured_omega: Vec3 = (0.0, 0.0, 0.0)
        #: (R, omega) the law acted on at the last step: the measurement, or its prediction.
        self.law_state: Tuple[Mat3, Vec3] = (so3.IDENTITY, (0.0, 0.0, 0.0))
        self._twin: Optional[SampledAttitudeController] = None      # the compiled checkpoint

    # -- the contract's step ---------------------------------------------------------------

    def step(self, t: float, rotation: Mat3, omega: Vec3, theta_d: float, psi_d: float,
             tau_applied: Vec2, h_next: Optional[float] = None) -> Vec2:
        """Advance over [t_prev, t], then return the torque command for [t, t + h].

        ``h_next``, the length of the coming interval, is what the delay predictor assumes for
        every interval ahead; without it the predictor uses the interval just past (and does not
        predict at the first step).
        """
        before = self._commands_before
        if self.t_prev is not None:
            h = t - self.t_prev
            if not h > 0.0:
                raise ValueError(f"time must increase: t = {t!r} after t = {self.t_prev!r}")
            produced = before[0] if before else self.tau_cmd
            dtau = (tau_applied[0] - produced[0], tau_applied[1] - produced[1])
            self._advance_alpha(h)
            self._advance_inner(h, dtau, tau_applied)
        else:
            h = 0.0
        if (theta_d, psi_d) != self._setpoint:
            self._setpoint = (theta_d, psi_d)
            self._r_d = so3.desired_attitude(theta_d, psi_d)
            if self._sign_rule:
                self._choose_eps_sign(theta_d, rotation)
        self.measured_omega = omega
        measured_rotation = rotation
        predictor = self.predictor
        if predictor is not None:
            rotation, omega = self._predict(predictor, rotation, omega, tau_applied, h,
                                            h if h_next is None else h_next)
        self.law_state = (rotation, omega)
        r_e = so3.matmul_tn(self._r_d, rotation)
        p, q, r = omega
        r_law, p_law, reference_rate = r_e, p, None
        if self._roll is not None:
            r_measured = r_e if measured_rotation is rotation else so3.matmul_tn(self._r_d, measured_rotation)
            r_law, p_law, reference_rate = self._steer_roll(self._roll, r_e, r_measured, measured_rotation[2][0],
                                                            self.measured_omega[0], h)
        u, self.rho, self.jac = self._kinematic_command(r_law, self.alpha, p_law, self.rho, reference_rate)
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
        if before:
            self._commands_before = before[1:] + (self.tau_cmd,)
        self.tau_cmd = self._inner_command(rotation, omega)
        self._r_e_prev = r_law
        self._roll_rate_prev = p_law
        if reference_rate is not None:
            self._reference_rate_prev = reference_rate
        self.t_prev = t
        return self.tau_cmd

    def _steer_roll(self, roll: RollTiltLoop, r_e: Mat3, r_measured: Mat3, r31: float, p: float,
                    h: float) -> Tuple[Mat3, float, Vec3]:
        """The gravity-tilt roll loop (``auvtf.roll``): the error the law steers, the roll rate it
        sees (none: roll is this loop's) and its reference rate (the tilt's). The loop acts on the
        measured attitude error ``r_measured``, R31 and roll rate, not on the delay predictor's
        (its nominal model locks roll); ``r_e`` is the error the law acts on."""
        phi_e = twist_angle(r_measured)
        self.roll_state, gamma_dot = roll.step(self.roll_state, h, phi_e, p, r31)
        return steered_error(r_e, phi_e, self.roll_state[1]), 0.0, (0.0, 0.0, gamma_dot)

    def _choose_eps_sign(self, theta_d: float, rotation: Mat3) -> None:
        """Eq. (19) at a setpoint change: eps = -abs(eps) sgn(theta_d - theta); a tie keeps the sign."""
        theta = math.asin(max(-1.0, min(1.0, -rotation[2][0])))
        if theta_d != theta:
            self.eps_sign = -1 if theta_d > theta else 1
            self.kinematics = self._kinematics_of[self.eps_sign]

    def _predict(self, predictor: DelayPredictor, rotation: Mat3, omega: Vec3, tau_applied: Vec2,
                 h: float, h_ahead: float) -> Tuple[Mat3, Vec3]:
        """Update the moment estimate from the interval just past, then predict the state at which
        the coming command acts (the measurement itself at the first step without h_next)."""
        state = predictor.state_of(rotation, omega)
        if h > 0.0:                         # not the first step: the interval just past is known
            self._moment = predictor.moment_estimate(self._moment, self._measured_prev, state, tau_applied, h)
        self._measured_prev = state
        if not h_ahead > 0.0:
            return rotation, omega
        in_flight = self._commands_before[1:] + (self.tau_cmd,)
        return predictor.predict(state, in_flight, self._moment, h_ahead)

    def snapshot(self) -> Dict[str, Any]:
        """Everything that determines the future besides the parameters (plain data)."""
        return {name: getattr(self, name) for name in self.state_fields}

    def restore(self, state: Mapping[str, Any]) -> None:
        """Undo to a ``snapshot`` (lists, as from JSON, become tuples again)."""
        missing = set(self.state_fields) - set(state)
        if missing:
            raise ValueError(f"controller state lacks {', '.join(sorted(missing))}")
        sign = state["eps_sign"]
        if sign not in self._kinematics_of or type(sign) is not int:
            raise ValueError(f"controller state has eps_sign = {sign!r}: must be 1 or -1")
        for name in self.state_fields:
            setattr(self, name, _as_tuples(state[name]))
        self.kinematics = self._kinematics_of[sign]

    def checkpoint(self) -> Any:
        """A cheap undo point for one ``step`` (``rollback`` returns to it).

        A shallow copy of the attributes is a complete copy of the state, because every state
        attribute holds an immutable value (floats, tuples, None) that ``step`` replaces rather
        than mutates (a test checks this). Unlike ``snapshot`` it is not plain data.

        Compiled (``auvtf.compiled``) an instance has no ``__dict__``, and reading its attributes
        by name boxes every float: there the checkpoint is a twin instance (made once, same
        parameters) into which ``_copy_state`` copies the state natively, so it holds until the
        next ``checkpoint()`` (the FMU glue holds one at a time).
        """
        if not _COMPILED:
            return self.__dict__.copy()
        twin = self._twin
        if twin is None:
            twin = self._twin = self._new_twin()
        twin._copy_state(self)
        return twin

    def rollback(self, checkpoint: Any) -> None:
        """Return to a ``checkpoint`` of this instance (all or nothing for a failed step)."""
        if not _COMPILED:
            self.__dict__.clear()
            self.__dict__.update(checkpoint)
        else:
            self._copy_state(checkpoint)

    @abstractmethod
    def _new_twin(self) -> "SampledAttitudeController":
        """A new instance with the same parameters (the compiled checkpoint)."""

    def _copy_state(self, src: "SampledAttitudeController") -> None:
        """Set ``state_fields`` and the kinematics (what ``step`` assigns) to those of ``src``, an
        instance of the same class (a test holds this list to ``state_fields``)."""
        self.kinematics = src.kinematics
        self.alpha, self.alpha_dot, self.rho, self.jac, self.err = src.alpha, src.alpha_dot, src.rho, src.jac, src.err
        self.omega_c, self.omega_c_dot, self.tau_cmd, self.e_w = src.omega_c, src.omega_c_dot, src.tau_cmd, src.e_w
        self.t_prev, self._r_e_prev, self._roll_rate_prev = src.t_prev, src._r_e_prev, src._roll_rate_prev
        self._setpoint, self._r_d, self.eps_sign = src._setpoint, src._r_d, src.eps_sign
        self._commands_before, self._moment, self._measured_prev = src._commands_before, src._moment, src._measured_prev
        self.measured_omega, self.law_state, self.roll_state = src.measured_omega, src.law_state, src.roll_state
        self._reference_rate_prev = src._reference_rate_prev

    def _advance_alpha(self, h: float) -> None:
        n = self._substeps
        dt = h / n
        alpha = self.alpha + dt * self.alpha_dot
        rho = self.rho
        for _ in range(n - 1):
            u, rho, _ = self._kinematic_command(self._r_e_prev, alpha, self._roll_rate_prev, rho,
                                                None if self._roll is None else self._reference_rate_prev)
            alpha += dt * u[2]
        self.alpha = alpha

    def _kinematic_command(self, r_e: Mat3, alpha: float, roll_rate: float, rho_prev: Vec3,
                           reference_rate: Optional[Vec3] = None) -> Tuple[Vec3, Vec3, Mat3]:
        """(u, rho, E): the kinematic law's u = [omega_y_c, omega_z_c, alpha_dot], scaled down as a
        whole where a rate exceeds ``rate_command_limit`` (module docstring)."""
        u, rho, jac = self.kinematics.control(r_e, alpha, roll_rate, self._gain, self._error_of, rho_prev,
                                              reference_rate)
        lim = self._rate_command_limit
        if lim > 0.0:
            big = max(abs(u[0]), abs(u[1]))
            if big > lim:
                s = lim / big
                u = (s * u[0], s * u[1], s * u[2])
        return u, rho, jac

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
