"""The three controllers' laws against an independent numpy/scipy implementation of the
specification (tests/independent/controllers.py).

At random, non-trivial states: a random attitude and rates (roll rate p != 0, so mu != 0), a
random setpoint, alpha anywhere (also many turns away from alpha_d), both signs of eps (and the
sign rule applied at a setpoint change), d/dt(omega_c) != 0, and the dynamic loop's states set
away from their initial values: lambda, x and Theta (proposed), the observer state s and chi
(Comparison 2). The state is set through the controllers' public ``snapshot``/``restore``; the
step is then the first after a restore without a previous sample (``t_prev = None``), so it only
evaluates the law at the given state. The torque, the commanded rates, alpha_dot and the
diagnostics must equal the reference's to ~1e-12.

A second group steps once more after such a state, over a sample with and without saturation,
and checks the sample-to-sample updates (alpha, x, Theta, lambda, s, chi, d/dt(omega_c)) against
the specification's ODEs solved by scipy.
"""

from __future__ import annotations

import math
from typing import Any, Dict, Tuple

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from auvtf.comparison import Comparison1Params, Comparison2Params, ObserverAuxController, QuatTransverseController
from auvtf.plant import PlantParams
from auvtf.proposed import ProposedParams, TransverseFuzzyController
from independent import controllers as ref

CASES = 60

#: Non-default gains: every pair that the defaults make equal differs here (J0_y != J0_z,
#: K2_y != K2_z, ...), so a swapped index or a gain used in the wrong place shows.
PROPOSED_SETS = {
    "default": {},
    "skewed": dict(eps=0.23, alpha_d=1.1, J0_y=6.5, J0_z=9.75, k1=0.37, k3=41.0, A1=1.7, B=1.9, Gamma=0.8,
                   beta=0.03, K_lam=0.9, eps_lam=0.02, width_ratio=0.45, fls_seed=5, fls_inputs="euler",
                   rate_filter_time=0.3, rate_command_limit=0.0, dtau_tol=1e-6),
}
COMPARISON1_SETS = {
    "default": {},
    "skewed": dict(eps=0.17, alpha_d=2.0, J0_y=7.1, J0_z=9.3, K1_rates=0.55, K1_alpha=1.7, K2_y=31.0,
                   K2_z=58.0, rate_command_limit=0.0),
}
COMPARISON2_SETS = {
    "default": {},
    "skewed": dict(eps=0.31, alpha_d=0.7, J0_y=7.7, J0_z=8.9, K1_rates=0.5, K1_alpha=0.9, K_w=13.0, L=3.5,
                   K_chi=4.5, sigma=0.05, rate_filter_time=0.0, rate_command_limit=0.0, dtau_tol=1e-6),
}

#: The nominal plant of Comparison 1 in the specification's coefficients (section 2), and the
#: core parameter set that means the same, with Jy != Jz in the second.
NOMINALS = {
    "default": (dict(u0=1.5, zgW=3.0, pitch_quadratic=188.0, yaw_quadratic=94.0, pitch_linear=2.0,
                     yaw_linear=2.0, rigid_body=3.3, added_mass=4.86), PlantParams()),
    "skewed": (dict(u0=2.0, zgW=5.0, pitch_quadratic=50.0, yaw_quadratic=120.0, pitch_linear=3.0,
                    yaw_linear=1.0, rigid_body=6.0, added_mass=1.5),
               PlantParams(Jy=3.0, Jz=9.0, u0=2.0, zgW=5.0, M_qq=-50.0, N_rr=-120.0, M_uq=-3.0, N_ur=-1.0,
                           rigid_coriolis=6.0, M_rp=1.5)),
}


def as_tuple(m: np.ndarray) -> Any:
    return tuple(tuple(float(v) for v in row) for row in m) if m.ndim == 2 else tuple(float(v) for v in m)


def random_state(rng: np.random.Generator) -> Dict[str, Any]:
    """A random sample and kinematic state (everything non-trivial)."""
    rot = Rotation.from_rotvec(rng.normal(size=3) * rng.uniform(0.1, 1.0)).as_matrix() \
        if rng.random() < 0.5 else Rotation.random(random_state=rng).as_matrix()
    return {
        "rot": rot,
        "omega": np.array([rng.uniform(0.05, 0.6) * rng.choice([-1, 1]), rng.normal(scale=0.3),
                           rng.normal(scale=0.3)]),
        "theta_d": float(rng.uniform(-1.4, 1.4)),
        "psi_d": float(rng.uniform(-math.pi, math.pi)),
        "alpha": float(rng.uniform(-12.0, 12.0)),
        "omega_c_dot": rng.normal(scale=0.4, size=2),
        "sign": int(rng.choice([-1, 1])),
        "setpoint_changes": bool(rng.random() < 0.5),
        "tau_applied": rng.normal(scale=5.0, size=2),
    }


def restore_at(ctrl, st: Dict[str, Any], **extra: Any) -> None:
    """Put the controller in the state ``st`` (plus ``extra`` fields) without a previous sample."""
    ctrl.step(0.0, as_tuple(np.eye(3)), (0.0, 0.0, 0.0), 0.0, 0.0, (0.0, 0.0))
    snap = ctrl.snapshot()
    snap.update(alpha=st["alpha"], omega_c_dot=as_tuple(st["omega_c_dot"]), eps_sign=st["sign"], t_prev=None,
                rho=(0.0, 0.0, 0.0))
    if st["setpoint_changes"]:
        snap["_setpoint"] = (math.nan, math.nan)                 # the rule chooses the sign now
    else:
        snap["_setpoint"] = (st["theta_d"], st["psi_d"])
        snap["_r_d"] = as_tuple(ref.desired(st["theta_d"], st["psi_d"]))
    snap.update(extra)
    ctrl.restore(snap)


def reference_kinematics(prm: Dict[str, Any], st: Dict[str, Any], gain, signal: str) -> ref.Kinematics:
    sign = st["sign"]
    if st["setpoint_changes"] and prm["eps_sign"] == "rule":
        sign = ref.eps_sign_rule(sign, st["theta_d"], st["rot"])
    r_d = ref.desired(st["theta_d"], st["psi_d"])
    return ref.kinematic_law(st["rot"], st["omega"][0], r_d, st["alpha"], sign * prm["eps"], prm["alpha_d"],
                             gain, signal, prm["rate_command_limit"])


def step(ctrl, st: Dict[str, Any], t: float = 7.0) -> np.ndarray:
    return np.array(ctrl.step(t, as_tuple(st["rot"]), as_tuple(st["omega"]), st["theta_d"], st["psi_d"],
                              as_tuple(st["tau_applied"])))


def usable(kin: ref.Kinematics) -> bool:
    """Away from the cut of log (|rho| = pi, where the branch is a convention)."""
    return float(np.linalg.norm(kin.rho)) < 3.0


def close(actual, expected, scale: float = 1.0, rtol: float = 1e-12) -> None:
    actual, expected = np.asarray(actual, dtype=float), np.asarray(expected, dtype=float)
    tol = rtol * (scale + np.max(np.abs(expected)))
    assert np.max(np.abs(actual - expected)) <= tol, (actual, expected, np.max(np.abs(actual - expected)), tol)


def check_kinematics(ctrl, kin: ref.Kinematics) -> None:
    assert ctrl.kinematics.eps == kin.eps
    close(ctrl.rho, kin.rho)
    close(ctrl.jac, kin.jac)
    u = np.array([ctrl.omega_c[0], ctrl.omega_c[1], ctrl.alpha_dot])
    close(u, kin.u, scale=1.0)
    close(ctrl.err, kin.err)


def test_omega_closed_form_is_vee_of_f_transpose_df_dalpha() -> None:
    """The reference's Omega (the specification's erratum) is vee(f^T df/da) by a complex step."""
    for alpha in np.linspace(-7.0, 7.0, 29):
        for eps in (0.01, 0.1, -0.1, 0.23, 3.0):
            np.testing.assert_allclose(ref.omega_by_complex_step(alpha, eps), ref.omega_closed_form(alpha, eps),
                                       atol=1e-15)


# --------------------------------------------------------------------------- the laws

@pytest.mark.parametrize("which", list(PROPOSED_SETS))
def test_proposed_law_at_random_states(which: str) -> None:
    """tau = -k3 e_w - Theta^T xi + J0 d/dt(omega_c) - lambda + B x, e_w = [q, r] - omega_c,
    omega_c and alpha_dot from u = E^-1 (-k1 rho - mu), xi the IT2-FLS basis."""
    params = ProposedParams(**PROPOSED_SETS[which])
    prm = ref.spec_values(params)
    rng = np.random.default_rng(101)
    done = 0
    while done < CASES:
        st = random_state(rng)
        kin = reference_kinematics(prm, st, (prm["k1"],) * 3, "rho")
        if not usable(kin):
            continue
        theta = rng.uniform(-3.0, 3.0, size=(5, 2))
        lam, x = rng.normal(scale=2.0, size=2), rng.normal(scale=1.5, size=2)
        ctrl = TransverseFuzzyController(params)
        restore_at(ctrl, st, theta_y=as_tuple(theta[:, 0]), theta_z=as_tuple(theta[:, 1]), lam=as_tuple(lam),
                   x=as_tuple(x))
        tau = step(ctrl, st)
        check_kinematics(ctrl, kin)
        e_w = st["omega"][1:] - kin.u[:2]
        xi = ref.fls_basis(ref.fls_input(st["rot"], st["omega"], prm["fls_inputs"]), prm["fls_inputs"],
                           prm["width_ratio"])
        close(ctrl.xi, xi)
        close(ctrl.d_hat, theta.T @ xi)
        close(ctrl.e_w, e_w)
        expected = ref.proposed_torque(prm, e_w, st["omega_c_dot"], theta, xi, lam, x)
        close(tau, expected, scale=10.0)
        assert np.all(np.abs(expected) > 1e-3)
        done += 1


@pytest.mark.parametrize("which", list(COMPARISON1_SETS))
def test_comparison1_law_at_random_states(which: str) -> None:
    """tau = -n(R, omega) + J0 d/dt(omega_c) - K2 e_w - B_E^T v_R, u = E^-1 (-K1 v_R - mu), n the
    nominal pitch and yaw moment of the plant (coupling with p != 0, damping, restoring)."""
    params = Comparison1Params(**COMPARISON1_SETS[which])
    spec_plant, core_plant = NOMINALS[which]
    prm = ref.spec_values(params)
    gain = (prm["K1_rates"], prm["K1_rates"], prm["K1_alpha"])
    rng = np.random.default_rng(202)
    done = 0
    while done < CASES:
        st = random_state(rng)
        kin = reference_kinematics(prm, st, gain, "quaternion")
        if not usable(kin):
            continue
        ctrl = QuatTransverseController(params, core_plant)
        restore_at(ctrl, st)
        tau = step(ctrl, st)
        check_kinematics(ctrl, kin)
        close(ctrl.v_r, kin.v_r)
        n = ref.nominal_moment(spec_plant, st["rot"], st["omega"])
        close(ctrl.n, n, scale=1.0)
        e_w = st["omega"][1:] - kin.u[:2]
        close(tau, ref.comparison1_torque(prm, n, e_w, st["omega_c_dot"], kin.jac, kin.v_r), scale=10.0)
        done += 1


@pytest.mark.parametrize("which", list(COMPARISON2_SETS))
def test_comparison2_law_at_random_states(which: str) -> None:
    """tau = J0 d/dt(omega_c) - K_w (e_w - chi) - d_hat - B_E^T v_R, d_hat = s + L J0 omega_yz."""
    params = Comparison2Params(**COMPARISON2_SETS[which])
    prm = ref.spec_values(params)
    gain = (prm["K1_rates"], prm["K1_rates"], prm["K1_alpha"])
    rng = np.random.default_rng(303)
    done = 0
    while done < CASES:
        st = random_state(rng)
        kin = reference_kinematics(prm, st, gain, "quaternion")
        if not usable(kin):
            continue
        s, chi = rng.normal(scale=3.0, size=2), rng.normal(scale=1.0, size=2)
        ctrl = ObserverAuxController(params)
        restore_at(ctrl, st, s=as_tuple(s), chi=as_tuple(chi), _first=False)
        tau = step(ctrl, st)
        check_kinematics(ctrl, kin)
        close(ctrl.v_r, kin.v_r)
        d_hat = ref.observer_estimate(prm, s, st["omega"][1:])
        close(ctrl.d_hat, d_hat, scale=1.0)
        assert ctrl.chi == as_tuple(chi)
        e_w = st["omega"][1:] - kin.u[:2]
        close(tau, ref.comparison2_torque(prm, d_hat, chi, e_w, st["omega_c_dot"], kin.jac, kin.v_r), scale=10.0)
        done += 1


def test_rate_command_limit_scales_u_as_a_whole() -> None:
    """docs/controller.md: beyond the limit u is scaled by one factor (the default limit, 0.5
    rad/s, at states where the law asks for more)."""
    params = Comparison1Params(rate_command_limit=0.05)
    prm = ref.spec_values(params)
    gain = (prm["K1_rates"], prm["K1_rates"], prm["K1_alpha"])
    rng = np.random.default_rng(404)
    limited = 0
    for _ in range(60):
        st = random_state(rng)
        kin = reference_kinematics(prm, st, gain, "quaternion")
        if not usable(kin):
            continue
        ctrl = QuatTransverseController(params)
        restore_at(ctrl, st)
        step(ctrl, st)
        check_kinematics(ctrl, kin)
        limited += max(abs(kin.u[0]), abs(kin.u[1])) == pytest.approx(0.05, rel=1e-12)
    assert limited > 20


# --------------------------------------------------------------------------- across a sample

H = 0.1


def two_samples(rng: np.random.Generator) -> Tuple[Dict[str, Any], Dict[str, Any]]:
    first, second = random_state(rng), random_state(rng)
    first["setpoint_changes"] = True
    second["theta_d"], second["psi_d"] = first["theta_d"], first["psi_d"]   # no setpoint change
    return first, second


def advance_common(ctrl, prm: Dict[str, Any], first: Dict[str, Any], kin1: ref.Kinematics,
                   second: Dict[str, Any], gain, signal: str) -> ref.Kinematics:
    """The kinematic part of the second sample: alpha by forward Euler, then the law there, and
    d/dt(omega_c) by the filtered backward difference."""
    r_d = ref.desired(first["theta_d"], first["psi_d"])

    def law(a: float) -> float:
        return ref.kinematic_law(first["rot"], first["omega"][0], r_d, a, kin1.eps, prm["alpha_d"], gain,
                                 signal, prm["rate_command_limit"]).u[2]
    alpha = ref.alpha_after(first["alpha"], kin1.u[2], H, prm["substeps"], law)
    assert ctrl.alpha == pytest.approx(alpha, rel=1e-12, abs=1e-12)
    kin2 = ref.kinematic_law(second["rot"], second["omega"][0], r_d, alpha, kin1.eps, prm["alpha_d"], gain,
                             signal, prm["rate_command_limit"])
    check_kinematics(ctrl, kin2)
    expected = ref.rate_derivative(first["omega_c_dot"], kin1.u[:2], kin2.u[:2], H, prm["rate_filter_time"])
    close(ctrl.omega_c_dot, expected, scale=1.0, rtol=1e-10)
    return kin2


@pytest.mark.parametrize("saturated", [False, True])
@pytest.mark.parametrize("which", list(PROPOSED_SETS))
def test_proposed_across_a_sample(which: str, saturated: bool) -> None:
    params = ProposedParams(**dict(PROPOSED_SETS[which], substeps=3 if saturated else 2))
    prm = ref.spec_values(params)
    rng = np.random.default_rng(505)
    done = 0
    while done < 12:
        first, second = two_samples(rng)
        kin1 = reference_kinematics(prm, first, (prm["k1"],) * 3, "rho")
        if not usable(kin1):
            continue
        theta = rng.uniform(0.0, 1.0, size=(5, 2))
        lam, x = rng.normal(scale=1.0, size=2) + 0.5, rng.normal(scale=1.5, size=2)
        ctrl = TransverseFuzzyController(params)
        restore_at(ctrl, first, theta_y=as_tuple(theta[:, 0]), theta_z=as_tuple(theta[:, 1]), lam=as_tuple(lam),
                   x=as_tuple(x))
        tau1 = step(ctrl, first, t=3.0)
        e_w1, xi1 = np.array(ctrl.e_w), np.array(ctrl.xi)
        dtau = rng.normal(scale=3.0, size=2) if saturated else np.zeros(2)
        second["tau_applied"] = tau1 + dtau
        tau2 = step(ctrl, second, t=3.0 + H)
        if not np.linalg.norm(ctrl.rho) < 3.0:
            continue
        kin2 = advance_common(ctrl, prm, first, kin1, second, (prm["k1"],) * 3, "rho")
        x2 = ref.robust_filter_after(prm, x, e_w1, H)
        theta2 = ref.fls_weights_after(prm, theta, xi1, e_w1, H)
        lam2 = ref.lambda_after(prm, lam, e_w1, dtau, H)
        close(ctrl.x, x2, rtol=1e-11)
        close(np.column_stack([ctrl.theta_y, ctrl.theta_z]), theta2, rtol=1e-11)
        # Saturated, lambda takes ``substeps`` Strang-split steps of the singular ODE: second order.
        close(ctrl.lam, lam2, rtol=2e-3 if saturated else 1e-11)
        xi2 = ref.fls_basis(ref.fls_input(second["rot"], second["omega"], prm["fls_inputs"]), prm["fls_inputs"],
                            prm["width_ratio"])
        e_w2 = second["omega"][1:] - kin2.u[:2]
        expected = ref.proposed_torque(prm, e_w2, np.array(ctrl.omega_c_dot), theta2, xi2, np.array(ctrl.lam), x2)
        close(tau2, expected, scale=10.0, rtol=1e-10)
        done += 1


@pytest.mark.parametrize("saturated", [False, True])
@pytest.mark.parametrize("which", list(COMPARISON2_SETS))
def test_comparison2_across_a_sample(which: str, saturated: bool) -> None:
    params = Comparison2Params(**dict(COMPARISON2_SETS[which], substeps=20 if saturated else 1))
    prm = ref.spec_values(params)
    gain = (prm["K1_rates"], prm["K1_rates"], prm["K1_alpha"])
    rng = np.random.default_rng(606)
    done = 0
    while done < 8:
        first, second = two_samples(rng)
        kin1 = reference_kinematics(prm, first, gain, "quaternion")
        if not usable(kin1):
            continue
        s = rng.normal(scale=3.0, size=2)
        # |chi| in [2, 5]: over one sample it stays far outside the dead zone (the ODE is smooth
        # there; at |chi| = sigma it would slide along the circle).
        chi = rng.normal(size=2)
        chi *= rng.uniform(2.0, 5.0) / np.linalg.norm(chi)
        ctrl = ObserverAuxController(params)
        restore_at(ctrl, first, s=as_tuple(s), chi=as_tuple(chi), _first=False)
        tau1 = step(ctrl, first, t=3.0)
        e_w1 = np.array(ctrl.e_w)
        dtau = rng.normal(scale=1.5, size=2) if saturated else np.zeros(2)
        second["tau_applied"] = tau1 + dtau
        tau2 = step(ctrl, second, t=3.0 + H)
        if not np.linalg.norm(ctrl.rho) < 3.0:
            continue
        kin2 = advance_common(ctrl, prm, first, kin1, second, gain, "quaternion")
        s2 = ref.observer_state_after(prm, s, first["omega"][1:], second["tau_applied"], H)
        close(ctrl.s, s2, scale=1.0, rtol=1e-11)
        chi2 = ref.chi_after(prm, chi, e_w1, dtau, H)
        # chi takes ``substeps`` exponential-Euler steps, its rate held per step: first order
        # (about 0.4 / substeps relative here); a wrong sign or term is an O(1) difference.
        close(ctrl.chi, chi2, scale=0.1, rtol=5e-2 if saturated else 1e-11)
        d_hat = ref.observer_estimate(prm, s2, second["omega"][1:])
        e_w2 = second["omega"][1:] - kin2.u[:2]
        expected = ref.comparison2_torque(prm, d_hat, np.array(ctrl.chi), e_w2, np.array(ctrl.omega_c_dot),
                                          kin2.jac, kin2.v_r)
        close(tau2, expected, scale=10.0, rtol=1e-10)
        done += 1
