"""The paper's controller: transverse-function kinematics, IT2-FLS, small-gain robust term and
saturation auxiliary system (paper Sec. 3, Theorems 1-3; docs/controller.md, "Dynamic loop (inner)").

Dynamic loop on the actuated rates, ``J0 omega_dot = tau + d`` with J0 = diag(J0_y, J0_z):

- ``e_w = [q, r] - omega_c``: rate error against the kinematic loop's command.
- ``d_hat = Theta^T xi(x)``: IT2-FLS estimate of the lumped unknown moment d; ``Theta`` (5 x 2)
  adapts as ``Theta_dot = Gamma (xi e_w^T - 2 beta Theta)``, ``Theta(0)`` uniform in (0, 1), seeded.
- Robust term (eq. 20 with u = -2 A2^-1 A1 x): ``x_dot = -A1 x + B e_w``, ``tau2 = B x``. As
  printed it is positive feedback of the filtered rate error; the loop needs ``k3 A1 > B^2``
  (checked as a parameter constraint).
- ``tau1 = -k3 e_w - Theta^T xi + J0 d/dt(omega_c) - lambda``; command ``tau = tau1 + tau2``.
- Saturation auxiliary system (eq. 29, Remark 3) with ``dtau = tau_applied - tau_cmd``:
  ``lambda_dot = -K_lam lambda - (e_w^T dtau / |lambda|^2) lambda + e_w`` while saturated and
  ``|lambda| >= eps_lam``; 0 while saturated and ``|lambda| < eps_lam``; ``e_w`` when not
  saturated (``|dtau| <= dtau_tol``), which makes lambda an integral of the rate error.

Gains are multiples of the 2 x 2 identity (scalars here), as in the starting set of the spec.

Across a sample (see controller.py for alpha): x and Theta are linear with e_w and xi held, so
they are advanced by their exact zero-order-hold solution; lambda is exact (``+ h e_w``) when
not saturated and takes ``substeps`` Strang-split steps when saturated, each part solved exactly
(``saturated_lambda_step``).
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass
from typing import ClassVar, Tuple

from .controller import SampledAttitudeController, SharedControllerParams, held_rate_step, validate_controller_params
from .it2fls import EULER_PARTITION, GRAVITY_PARTITION, INPUT_SETS, IntervalType2Fls
from .signals import NONNEGATIVE, POSITIVE, Bounds, Signal, Vec2, check_range, param
from .so3 import Mat3, Vec3, euler_zyx
from .transverse import rho_signal

FLS_RULES = 5


@dataclass(frozen=True)
class ProposedParams(SharedControllerParams):
    """Gains of the proposed controller (defaults: the project's final gain table).

    Chosen by ``studies/gain_sweep.py`` (see studies/README.md); the shared parameters (eps and
    its sign rule, alpha, J0, the delay predictor) are ``SharedControllerParams``'; so is its
    ``__reduce__``.
    """

    k1: float = param(0.7, "1/s", "kinematic gain: rho decays as exp(-k1 t)", bounds=POSITIVE)
    k3: float = param(84.0, "N.m.s", "rate-error feedback gain k3 (times I)",
                      bounds=POSITIVE, constraint="k3 A1 > B^2")
    A1: float = param(2.0, "1/s", "robust-term filter pole A1 (times I)", bounds=POSITIVE, constraint="k3 A1 > B^2")
    B: float = param(1.0, "1", "robust-term input and output gain B (times I)",
                     bounds=NONNEGATIVE, constraint="k3 A1 > B^2")
    Gamma: float = param(1.0, "1", "IT2-FLS adaptation gain Gamma", bounds=POSITIVE)
    beta: float = param(0.01, "1", "IT2-FLS leakage beta (sigma modification)", bounds=NONNEGATIVE)
    K_lam: float = param(0.5, "1/s", "saturation auxiliary system decay K_lambda (times I)", bounds=NONNEGATIVE)
    eps_lam: float = param(0.01, "1", "auxiliary system dead zone: lambda frozen below this norm", bounds=POSITIVE)
    lambda0_y: float = param(1.0, "1", "initial auxiliary state lambda_y(0)")
    lambda0_z: float = param(1.0, "1", "initial auxiliary state lambda_z(0)")
    width_ratio: float = param(0.6, "1", "IT2-FLS lower/upper membership width ratio kappa",
                               bounds=Bounds(0.0, 1.0, high_open=False))
    fls_seed: int = param(1, "", "seed of the uniform random Theta(0)")
    fls_inputs: str = param("gravity", "", "IT2-FLS inputs: 'gravity' [p,q,r,g_x,g_y] or 'euler' [p,q,r,phi,theta]",
                            choices=INPUT_SETS)
    rate_filter_time: float = param(0.5, "s", "low-pass time constant on d/dt(omega_c); 0 = raw difference",
                                    bounds=NONNEGATIVE)
    dtau_tol: float = param(1e-9, "N.m", "|tau_applied - tau_cmd| above this counts as saturated", bounds=NONNEGATIVE)

    def validate(self) -> None:
        """Raise ValueError naming the first parameter outside its admissible range."""
        validate_controller_params(self, ("k1", "k3", "A1", "Gamma", "eps_lam", "J0_y", "J0_z"),
                                   ("beta", "K_lam", "B", "dtau_tol"))
        check_range("width_ratio", self.width_ratio, 0.0, 1.0, high_open=False)
        if not self.k3 * self.A1 > self.B * self.B:
            raise ValueError(f"invalid parameters k3 = {self.k3!r}, A1 = {self.A1!r}, B = {self.B!r}: "
                             "the robust term needs k3*A1 > B^2")
        if self.fls_inputs not in INPUT_SETS:
            raise ValueError(f"invalid parameter fls_inputs = {self.fls_inputs!r}: must be one of {INPUT_SETS}")
        if not isinstance(self.fls_seed, int):
            raise ValueError(f"invalid parameter fls_seed = {self.fls_seed!r}: must be an integer")


def initial_fls_weights(seed: int, rules: int = FLS_RULES) -> Tuple[Tuple[float, ...], Tuple[float, ...]]:
    """Theta(0): uniform random in (0, 1), pitch column then yaw column, from a seeded generator."""
    rng = random.Random(seed)
    values = [rng.random() for _ in range(2 * rules)]
    return tuple(values[:rules]), tuple(values[rules:])


def saturated_lambda_step(lam: Vec2, e_w: Vec2, dtau: Vec2, K_lam: float, eps_lam: float,
                          h: float, substeps: int) -> Vec2:
    """lambda after h of eq. (29) while saturated, with e_w and dtau held over the sample.

    ``lambda_dot = -K_lam lambda + e_w - (c / |lambda|^2) lambda`` with ``c = e_w^T dtau`` is split
    (Strang, ``substeps`` times) into its linear part, solved exactly, and its singular radial
    part, also solved exactly: that part keeps the direction and changes ``|lambda|^2`` at the
    constant rate ``-2 c``. So lambda grows like a square root, never exponentially, when c < 0
    (holding the rate ``c / |lambda|^2`` over a sub-step instead overflowed ``math.exp`` for
    |lambda| near eps_lam and c << 0); when c > 0 it reaches the dead zone ``|lambda| = eps_lam``
    in finite time and stays there (Remark 3: lambda_dot = 0 below eps_lam). Second order in the
    sub-step while ``|lambda|^2 >> 2 |c| h / substeps``, lower near the singularity (tests).
    """
    ly, lz = lam
    ey, ez = e_w
    c = ey * dtau[0] + ez * dtau[1]
    dt = h / substeps
    decay, gain = held_rate_step(K_lam, 0.5 * dt)
    floor2 = eps_lam * eps_lam
    for _ in range(substeps):
        if ly * ly + lz * lz < floor2:
            break
        ly, lz = decay * ly + gain * ey, decay * lz + gain * ez
        norm2 = ly * ly + lz * lz
        if norm2 < floor2:
            break
        target2 = norm2 - 2.0 * c * dt
        if target2 <= floor2:
            scale = eps_lam / math.sqrt(norm2)
            return (scale * ly, scale * lz)
        scale = math.sqrt(target2 / norm2)
        ly, lz = decay * scale * ly + gain * ey, decay * scale * lz + gain * ez
    return (ly, lz)


class TransverseFuzzyController(SampledAttitudeController):
    """The proposed controller as a stepping model (see module docstring)."""

    outputs_signals: ClassVar[Tuple[Signal, ...]] = SampledAttitudeController.outputs_signals + (
        Signal("lambda_y", "1", "saturation auxiliary state lambda, pitch"),
        Signal("lambda_z", "1", "saturation auxiliary state lambda, yaw"),
        Signal("x_y", "1", "robust-term filter state x, pitch"),
        Signal("x_z", "1", "robust-term filter state x, yaw"),
        Signal("d_hat_y", "N.m", "IT2-FLS estimate Theta^T xi of the lumped pitch moment"),
        Signal("d_hat_z", "N.m", "IT2-FLS estimate Theta^T xi of the lumped yaw moment"),
    ) + tuple(Signal(f"fls_weight_y_{i + 1}", "1", f"IT2-FLS weight Theta[{i + 1}, pitch]") for i in range(FLS_RULES)) \
      + tuple(Signal(f"fls_weight_z_{i + 1}", "1", f"IT2-FLS weight Theta[{i + 1}, yaw]") for i in range(FLS_RULES))

    state_fields: ClassVar[Tuple[str, ...]] = SampledAttitudeController.state_fields + ("theta_y", "theta_z", "lam", "x", "xi", "d_hat")

    def __init__(self, params: ProposedParams = ProposedParams()) -> None:
        params.validate()
        super().__init__(params, kinematic_gain=(params.k1, params.k1, params.k1), error_of=rho_signal)
        self.params = params
        partition = GRAVITY_PARTITION if params.fls_inputs == "gravity" else EULER_PARTITION
        self.fls = IntervalType2Fls(partition, FLS_RULES, params.width_ratio)
        self.theta_y, self.theta_z = initial_fls_weights(params.fls_seed)
        self.lam: Vec2 = (params.lambda0_y, params.lambda0_z)
        self.x: Vec2 = (0.0, 0.0)
        self.xi: Tuple[float, ...] = (1.0 / FLS_RULES,) * FLS_RULES
        self.d_hat: Vec2 = (0.0, 0.0)

    def fls_input(self, rotation: Mat3, omega: Vec3) -> Tuple[float, ...]:
        if self.params.fls_inputs == "gravity":
            return (omega[0], omega[1], omega[2], rotation[2][0], rotation[2][1])
        phi, theta, _ = euler_zyx(rotation)
        return (omega[0], omega[1], omega[2], phi, theta)

    def _advance_inner(self, h: float, dtau: Vec2, tau_applied: Vec2) -> None:
        prm = self.params
        ey, ez = self.e_w
        # Robust filter x_dot = -A1 x + B e_w, exact over h.
        decay = math.exp(-prm.A1 * h)
        gain = (1.0 - decay) / prm.A1 * prm.B
        self.x = (decay * self.x[0] + gain * ey, decay * self.x[1] + gain * ez)
        # FLS weights Theta_dot = Gamma (xi e_w^T - 2 beta Theta), exact over h.
        leak = 2.0 * prm.Gamma * prm.beta
        if leak > 0.0:
            decay = math.exp(-leak * h)
            gain = (1.0 - decay) / leak * prm.Gamma
        else:
            decay, gain = 1.0, h * prm.Gamma
        xi = self.xi
        self.theta_y = tuple([decay * w + gain * b * ey for w, b in zip(self.theta_y, xi)])
        self.theta_z = tuple([decay * w + gain * b * ez for w, b in zip(self.theta_z, xi)])
        # Saturation auxiliary system.
        ly, lz = self.lam
        if math.hypot(dtau[0], dtau[1]) <= prm.dtau_tol:
            self.lam = (ly + h * ey, lz + h * ez)
            return
        self.lam = saturated_lambda_step((ly, lz), (ey, ez), dtau, prm.K_lam, prm.eps_lam, h, self._substeps)

    def _inner_command(self, rotation: Mat3, omega: Vec3) -> Vec2:
        prm = self.params
        self.xi = xi = self.fls.basis(self.fls_input(rotation, omega))
        d_y = sum([w * b for w, b in zip(self.theta_y, xi)])
        d_z = sum([w * b for w, b in zip(self.theta_z, xi)])
        self.d_hat = (d_y, d_z)
        ey, ez = self.e_w
        return (
            -prm.k3 * ey - d_y + prm.J0_y * self.omega_c_dot[0] - self.lam[0] + prm.B * self.x[0],
            -prm.k3 * ez - d_z + prm.J0_z * self.omega_c_dot[1] - self.lam[1] + prm.B * self.x[1],
        )

    def _new_twin(self) -> "TransverseFuzzyController":
        return TransverseFuzzyController(self.params)

    def _copy_state(self, src: SampledAttitudeController) -> None:
        super()._copy_state(src)
        assert isinstance(src, TransverseFuzzyController)
        self.theta_y, self.theta_z, self.lam, self.x = src.theta_y, src.theta_z, src.lam, src.x
        self.xi, self.d_hat = src.xi, src.d_hat

    def _diagnostics(self) -> Tuple[float, ...]:
        return (self.lam[0], self.lam[1], self.x[0], self.x[1], self.d_hat[0], self.d_hat[1]) \
            + self.theta_y + self.theta_z
