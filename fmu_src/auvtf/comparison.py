"""The paper's two comparison controllers, RECONSTRUCTED (docs/controller.md, "The comparison controllers").

The sources of the paper's Comparison 1 (ref. [21]) and Comparison 2 (ref. [23]) are not
retrievable; these are reconstructions in their style on the same transverse-function
kinematics, documented equation by equation.

Both use the quaternion-type error of the transverse error z: ``v_R = sign(q0) q_v`` (vector part
of z's unit quaternion), ``Phi = 2 (1 - |q0|)``, ``dPhi/dt = v_R^T u_r``, and the kinematic law
``[omega_c, alpha_dot] = E^-1 (-K1 v_R - mu)``. ``B_E`` is the first two columns of E (how the
rates enter rho's dynamics); the term ``-B_E^T v_R`` cancels the cross term in
``V = Phi + 0.5 e_w^T J0 e_w``.

Comparison 1 (ref. [21] style, model-based):
    ``tau = -n(R, omega) + J0 d/dt(omega_c) - K2 e_w - B_E^T v_R``, n the plant's exact nominal
    pitch and yaw moment without tau and tau_d (``auvtf.plant.hydro_moments``). No disturbance
    estimate, no saturation compensation. (The paper's ``f_d Phi`` term is dimensionally
    inconsistent and dropped.)

Comparison 2 (ref. [23] style, disturbance observer + classic auxiliary system):
    observer ``d_hat = s + L J0 omega_yz``, ``s_dot = -L s - L (L J0 omega_yz + tau_applied)``
    (so ``d_hat_dot = L (d - d_hat)``); auxiliary system (Chen-Ge form), dtau = applied - command,
    ``chi_dot = -K_chi chi - ((|e_w^T dtau| + 0.5 dtau^T dtau) / |chi|^2) chi + dtau`` for
    ``|chi| >= sigma``; ``tau = J0 d/dt(omega_c) - K_w (e_w - chi) - d_hat - B_E^T v_R``.

    Deviation (parameter ``chi_deadzone``): the specification sets chi_dot = 0 for
    ``|chi| < sigma``; with chi(0) = 0 chi would then never leave 0 and Comparison 2 would have
    no saturation compensation at all. The default ``"input"`` drops only the singular term
    inside the dead zone (``chi_dot = -K_chi chi + dtau``); ``"freeze"`` is the literal reading.

Across a sample: s is linear with omega and tau_applied held, advanced exactly; chi takes
``substeps`` exponential-Euler steps, its decay rate held per sub-step (it moves only while
saturated; forward Euler went unstable under a stuck actuator at the tuned K_chi).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar, Tuple

from .controller import SampledAttitudeController, SharedControllerParams, held_rate_step, validate_controller_params
from .plant import PlantParams, hydro_moments
from .signals import NONNEGATIVE, POSITIVE, Signal, Vec2, param
from .so3 import Mat3, Vec3
from .transverse import quaternion_signal

CHI_DEADZONE_MODES = ("input", "freeze")

_V_R_SIGNALS = (
    Signal("v_R_x", "1", "quaternion-type transverse error v_R, x"),
    Signal("v_R_y", "1", "quaternion-type transverse error v_R, y"),
    Signal("v_R_z", "1", "quaternion-type transverse error v_R, z"),
)


def _b_e_transpose_v(jac: Mat3, v: Vec3) -> Vec2:
    """B_E^T v with B_E the first two columns of E."""
    return (jac[0][0] * v[0] + jac[1][0] * v[1] + jac[2][0] * v[2],
            jac[0][1] * v[0] + jac[1][1] * v[1] + jac[2][1] * v[2])


@dataclass(frozen=True)
class Comparison1Params(SharedControllerParams):
    """Gains of Comparison 1: docs/controller.md, "Comparison 1", retuned by the same gain study as
    the proposed controller (studies/); the shared parameters are ``SharedControllerParams``'."""

    K1_rates: float = param(0.84, "1/s", "kinematic gain on v_R, rate components (K1[0,0], K1[1,1])", bounds=POSITIVE)
    K1_alpha: float = param(1.12, "1/s", "kinematic gain on v_R, alpha component (K1[2,2])", bounds=POSITIVE)
    K2_y: float = param(74.4, "N.m.s", "pitch rate-error gain K2[0,0]", bounds=POSITIVE)
    K2_z: float = param(70.5, "N.m.s", "yaw rate-error gain K2[1,1]", bounds=POSITIVE)

    def validate(self) -> None:
        validate_controller_params(self, ("K1_rates", "K1_alpha", "K2_y", "K2_z", "J0_y", "J0_z"))


class QuatTransverseController(SampledAttitudeController):
    """Comparison 1: quaternion-type error, exact nominal model, no saturation compensation."""

    outputs_signals: ClassVar[Tuple[Signal, ...]] = SampledAttitudeController.outputs_signals + _V_R_SIGNALS + (
        Signal("n_y", "N.m", "nominal model pitch moment n(R, omega) cancelled by the law"),
        Signal("n_z", "N.m", "nominal model yaw moment n(R, omega) cancelled by the law"),
    )

    state_fields: ClassVar[Tuple[str, ...]] = SampledAttitudeController.state_fields + ("v_r", "n")

    def __init__(self, params: Comparison1Params = Comparison1Params(),
                 nominal: PlantParams = PlantParams()) -> None:
        params.validate()
        super().__init__(params, kinematic_gain=(params.K1_rates, params.K1_rates, params.K1_alpha),
                         error_of=quaternion_signal)
        self.params = params
        self.nominal = nominal
        self.v_r: Vec3 = (0.0, 0.0, 0.0)
        self.n: Vec2 = (0.0, 0.0)

    def _advance_inner(self, h: float, dtau: Vec2, tau_applied: Vec2) -> None:
        """Comparison 1 has no dynamic-loop states."""

    def _inner_command(self, rotation: Mat3, omega: Vec3) -> Vec2:
        prm = self.params
        self.v_r = quaternion_signal(self.rho)
        moments = hydro_moments(self.nominal, omega, rotation[2])
        self.n = (moments[1], moments[2])
        cross = _b_e_transpose_v(self.jac, self.v_r)
        ey, ez = self.e_w
        return (-self.n[0] + prm.J0_y * self.omega_c_dot[0] - prm.K2_y * ey - cross[0],
                -self.n[1] + prm.J0_z * self.omega_c_dot[1] - prm.K2_z * ez - cross[1])

    def _new_twin(self) -> "QuatTransverseController":
        return QuatTransverseController(self.params)

    def _copy_state(self, src: SampledAttitudeController) -> None:
        super()._copy_state(src)
        assert isinstance(src, QuatTransverseController)
        self.v_r, self.n = src.v_r, src.n

    def _diagnostics(self) -> Tuple[float, ...]:
        return self.v_r + self.n


@dataclass(frozen=True)
class Comparison2Params(SharedControllerParams):
    """Gains of Comparison 2: docs/controller.md, "Comparison 2", retuned by the same gain study as
    the proposed controller (studies/); the shared parameters are ``SharedControllerParams``'."""

    K1_rates: float = param(0.294, "1/s", "kinematic gain on v_R, rate components", bounds=POSITIVE)
    K1_alpha: float = param(0.392, "1/s", "kinematic gain on v_R, alpha component", bounds=POSITIVE)
    K_w: float = param(10.0, "N.m.s", "rate-error gain K_w (times I)", bounds=POSITIVE)
    L: float = param(8.0, "1/s", "disturbance observer gain L (times I)", bounds=POSITIVE)
    K_chi: float = param(8.0, "1/s", "auxiliary system decay K_chi (times I)", bounds=NONNEGATIVE)
    sigma: float = param(1e-3, "1", "auxiliary system dead-zone radius sigma", bounds=POSITIVE)
    chi_deadzone: str = param("input", "", "inside |chi| < sigma: 'input' (chi_dot = -K_chi chi + dtau) or 'freeze'",
                              choices=CHI_DEADZONE_MODES)
    rate_filter_time: float = param(0.2, "s", "low-pass time constant on d/dt(omega_c); 0 = raw difference",
                                    bounds=NONNEGATIVE)
    dtau_tol: float = param(1e-9, "N.m", "|tau_applied - tau_cmd| above this counts as saturated", bounds=NONNEGATIVE)

    def validate(self) -> None:
        validate_controller_params(self, ("K1_rates", "K1_alpha", "K_w", "L", "sigma", "J0_y", "J0_z"),
                                   ("K_chi", "dtau_tol"))
        if self.chi_deadzone not in CHI_DEADZONE_MODES:
            raise ValueError(f"invalid parameter chi_deadzone = {self.chi_deadzone!r}: "
                             f"must be one of {CHI_DEADZONE_MODES}")


class ObserverAuxController(SampledAttitudeController):
    """Comparison 2: disturbance observer and Chen-Ge saturation auxiliary system."""

    outputs_signals: ClassVar[Tuple[Signal, ...]] = SampledAttitudeController.outputs_signals + _V_R_SIGNALS + (
        Signal("d_hat_y", "N.m", "disturbance observer estimate, pitch"),
        Signal("d_hat_z", "N.m", "disturbance observer estimate, yaw"),
        Signal("chi_y", "1", "saturation auxiliary state chi, pitch"),
        Signal("chi_z", "1", "saturation auxiliary state chi, yaw"),
    )

    state_fields: ClassVar[Tuple[str, ...]] = SampledAttitudeController.state_fields + ("v_r", "s", "d_hat", "chi", "_rates_prev", "_first")

    def __init__(self, params: Comparison2Params = Comparison2Params()) -> None:
        params.validate()
        super().__init__(params, kinematic_gain=(params.K1_rates, params.K1_rates, params.K1_alpha),
                         error_of=quaternion_signal)
        self.params = params
        self.v_r: Vec3 = (0.0, 0.0, 0.0)
        self.s: Vec2 = (0.0, 0.0)
        self.d_hat: Vec2 = (0.0, 0.0)
        self.chi: Vec2 = (0.0, 0.0)
        self._rates_prev: Vec2 = (0.0, 0.0)
        self._first = True

    def _advance_inner(self, h: float, dtau: Vec2, tau_applied: Vec2) -> None:
        prm = self.params
        # Observer: s_dot = -L s - L c, c = L J0 omega_yz + tau_applied held: exact over h.
        decay = math.exp(-prm.L * h)
        cy = prm.L * prm.J0_y * self._rates_prev[0] + tau_applied[0]
        cz = prm.L * prm.J0_z * self._rates_prev[1] + tau_applied[1]
        self.s = (decay * self.s[0] - (1.0 - decay) * cy, decay * self.s[1] - (1.0 - decay) * cz)
        # Auxiliary system.
        if math.hypot(dtau[0], dtau[1]) <= prm.dtau_tol:
            dtau = (0.0, 0.0)
        xy, xz = self.chi
        ey, ez = self.e_w
        drive = abs(ey * dtau[0] + ez * dtau[1]) + 0.5 * (dtau[0] * dtau[0] + dtau[1] * dtau[1])
        dt = h / self._substeps
        for _ in range(self._substeps):
            norm2 = xy * xy + xz * xz
            if norm2 >= prm.sigma * prm.sigma:
                k = prm.K_chi + drive / norm2
            elif prm.chi_deadzone == "input":
                k = prm.K_chi
            else:
                break
            # chi_dot = -k chi + dtau with k held over the sub-step: exponential Euler (forward
            # Euler blew chi up under a stuck actuator once k dt > 2).
            decay, gain = held_rate_step(k, dt)
            xy, xz = decay * xy + gain * dtau[0], decay * xz + gain * dtau[1]
        self.chi = (xy, xz)

    def _inner_command(self, rotation: Mat3, omega: Vec3) -> Vec2:
        prm = self.params
        # The observer runs on the measured rates (the law may act on predicted ones).
        measured = self.measured_omega
        if self._first:
            # Start the observer at d_hat(0) = 0 (s(0) = -L J0 omega(0)).
            self.s = (-prm.L * prm.J0_y * measured[1], -prm.L * prm.J0_z * measured[2])
            self._first = False
        self._rates_prev = (measured[1], measured[2])
        self.d_hat = (self.s[0] + prm.L * prm.J0_y * measured[1], self.s[1] + prm.L * prm.J0_z * measured[2])
        self.v_r = quaternion_signal(self.rho)
        cross = _b_e_transpose_v(self.jac, self.v_r)
        ey, ez = self.e_w
        return (prm.J0_y * self.omega_c_dot[0] - prm.K_w * (ey - self.chi[0]) - self.d_hat[0] - cross[0],
                prm.J0_z * self.omega_c_dot[1] - prm.K_w * (ez - self.chi[1]) - self.d_hat[1] - cross[1])

    def _new_twin(self) -> "ObserverAuxController":
        return ObserverAuxController(self.params)

    def _copy_state(self, src: SampledAttitudeController) -> None:
        super()._copy_state(src)
        assert isinstance(src, ObserverAuxController)
        self.v_r, self.s, self.d_hat, self.chi = src.v_r, src.s, src.d_hat, src.chi
        self._rates_prev, self._first = src._rates_prev, src._first

    def _diagnostics(self) -> Tuple[float, ...]:
        return self.v_r + self.d_hat + self.chi
