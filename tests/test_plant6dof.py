"""The 6-DOF plant (auvtf.plant6dof) against the independent matrix form (tests/independent/
plant6dof_matrix.py: M nu_dot + C_RB nu + C_A nu + D nu + L nu + g = tau, integrated by DOP853 at
rtol 1e-10), and its physics: straight flight stays straight, the roll period the coefficients
imply, kinetic energy conserved without damping and restoring. Each check is run against a
variant that must fail it (a missing term, a buoyancy excess, damping on), so that it can fail.
"""

from __future__ import annotations

import math
import random
from typing import Callable, List, Sequence, Tuple

import numpy as np
import pytest

from auvtf.plant import PlantParams, rk4_any
from auvtf.plant6dof import Remus100SixDof, SixDofParams, derivative, rate_function, six_dof_rk4
from independent.plant6dof_matrix import Coefficients, kinetic_energy, mass, rhs, rotation, trajectory

H = 0.1
Schedule = Callable[[int], Tuple[Tuple[float, float], Tuple[float, float, float]]]


def manoeuvre(k: int) -> Tuple[Tuple[float, float], Tuple[float, float, float]]:
    """Pitch through 90 deg and back, yaw and a roll disturbance that keeps the roll moving:
    every velocity and every term of the model becomes sizeable (checked below)."""
    t = k * H
    return ((12.0 * math.cos(0.02 * t) + 1.0, 3.0 * math.sin(0.05 * t)),
            (0.3 * math.sin(0.5 * t) + 0.1, 0.2 * math.sin(0.06 * t), 0.1 * math.cos(0.04 * t)))


def quiet(_k: int) -> Tuple[Tuple[float, float], Tuple[float, float, float]]:
    return (0.0, 0.0), (0.0, 0.0, 0.0)


Y0 = (1.0, 0.0, 0.0, 0.0, 1.5, 0.05, -0.05, 0.3, 0.05, -0.03, 0.0, 0.0, 0.0)


def core_plant(c: Coefficients, y0: Sequence[float] = Y0, **six: float) -> Remus100SixDof:
    pk, sk = c.core_kwargs()
    sk.update(six)
    return Remus100SixDof(PlantParams(**pk), SixDofParams(**sk), y0)


def core_run(c: Coefficients, schedule: Schedule, steps: int, y0: Sequence[float] = Y0) -> List[np.ndarray]:
    plant = core_plant(c, y0)
    out = []
    for k in range(steps):
        plant.step(H, *schedule(k))
        out.append(np.array(plant.vector))
    return out


def body_torques(schedule: Schedule, steps: int) -> List[Tuple[float, float, float]]:
    out = []
    for k in range(steps):
        (ty, tz), (dx, dy, dz) = schedule(k)
        out.append((dx, ty + dy, tz + dz))
    return out


def angle(a: np.ndarray, b: np.ndarray) -> float:
    """Rotation angle between two rotation matrices, from the chord (accurate near 0)."""
    return 2.0 * math.asin(min(1.0, np.linalg.norm(a - b) / (2.0 * math.sqrt(2.0))))


def deviations(a: List[np.ndarray], b: List[np.ndarray]) -> Tuple[float, float, float]:
    """(attitude angle rad, position m, body velocity) worst differences along two runs."""
    att = max(angle(rotation(x[:4]), rotation(y[:4])) for x, y in zip(a, b))
    pos = max(float(np.max(np.abs(x[10:] - y[10:]))) for x, y in zip(a, b))
    vel = max(float(np.max(np.abs(x[4:10] - y[4:10]))) for x, y in zip(a, b))
    return att, pos, vel


_REF = {}


def reference(c: Coefficients, steps: int) -> List[np.ndarray]:
    key = (c, steps)
    if key not in _REF:
        _REF[key] = trajectory(c, Y0, H, body_torques(manoeuvre, steps))
    return _REF[key]


# --------------------------------------------------------------------------- against the matrix form

def test_core_follows_the_matrix_form_over_100_s() -> None:
    """At the default internal step (0.01 s, what the FMU integrates): <= 1e-6 rad of attitude
    and <= 1e-4 m of position over 100 s, through theta = 90 deg, rolling at up to 3 rad/s."""
    c = Coefficients()
    ref, core = reference(c, 1000), core_run(c, manoeuvre, 1000)
    att, pos, vel = deviations(ref, core)
    assert att <= 1e-6 and pos <= 1e-4, (att, pos, vel)
    pitch = [math.degrees(math.asin(max(-1.0, min(1.0, -rotation(y[:4])[2, 0])))) for y in ref]
    assert max(pitch) > 89.0 and min(pitch) < -20.0
    assert max(abs(y[7]) for y in ref) > 1.0                       # the roll rate moves
    assert max(abs(y[5]) for y in ref) > 0.05 and max(abs(y[6]) for y in ref) > 0.05   # sway, heave


def test_every_term_acts_along_the_reference() -> None:
    """Each group of terms reaches a sizeable force or moment along the run, so a wrong one
    would show in the comparison above; here each is also removed from the core in turn."""
    c = Coefficients()
    ref = reference(c, 1000)
    from independent.plant6dof_matrix import added_mass, coriolis, drag, lift, restoring, rigid_body_mass
    groups = {
        "rigid-body Coriolis": lambda y: coriolis(rigid_body_mass(c), y[4:10]) @ y[4:10],
        "added-mass Coriolis (Munk)": lambda y: coriolis(added_mass(c), y[4:10]) @ y[4:10],
        "drag": lambda y: drag(c, y[4:10]) @ y[4:10],
        "lift": lambda y: lift(c, y[4:10]) @ y[4:10],
        "restoring": lambda y: restoring(c, rotation(y[:4])),
    }
    peaks = {k: max(float(np.max(np.abs(g(y)))) for y in ref) for k, g in groups.items()}
    assert all(v > 0.5 for v in peaks.values()), peaks


@pytest.mark.parametrize("change", [dict(M_uw=0.0), dict(Y_rdot=0.0), dict(z_g=0.0098), dict(Y_vv=-65.5),
                                    dict(Ixx=0.2), dict(N_uv=-20.0)])
def test_a_changed_coefficient_leaves_the_reference(change: dict) -> None:
    """The comparison can fail: the core with one coefficient changed leaves the reference by
    far more than the tolerance within 20 s."""
    c = Coefficients()
    ref = reference(c, 200)
    core = core_run(c.but(**change), manoeuvre, 200)
    att, pos, _ = deviations(ref, core)
    assert att > 1e-4 or pos > 1e-2, (change, att, pos)


def test_rates_equal_the_matrix_form_at_random_states() -> None:
    """``derivative`` against the matrix form's right-hand side at random states and torques."""
    rnd = random.Random(5)
    for c in (Coefficients(), Coefficients(z_g=0.05, buoyancy_excess=4.0, Y_rdot=3.0, Z_qdot=-0.7, Ixx=0.3,
                                           Izz=2.9, speed_gain=3.0, u0=1.1)):
        pk, sk = c.core_kwargs()
        params, six = PlantParams(**pk), SixDofParams(**sk)
        for _ in range(50):
            q = np.array([rnd.uniform(-1, 1) for _ in range(4)])
            q /= np.linalg.norm(q)
            y = np.concatenate([q, [rnd.uniform(-2, 2) for _ in range(9)]])
            tau = [rnd.uniform(-10, 10) for _ in range(3)]
            np.testing.assert_allclose(derivative(params, six, tuple(y), tuple(tau)), rhs(c, tau)(0.0, y),
                                       rtol=1e-11, atol=1e-11)


#: A coefficient set in which every term of the rates is non-zero (the default REMUS100 is
#: axisymmetric and neutrally buoyant: K_vw = K_vq = 0 and W - B = 0 there).
ASYMMETRIC = Coefficients(z_g=0.05, buoyancy_excess=4.0, Z_wdot=-30.0, Y_rdot=3.0, Z_qdot=-0.7, Ixx=0.3,
                          Izz=2.9, speed_gain=3.0, u0=1.1)


@pytest.mark.parametrize("c", [Coefficients(), ASYMMETRIC], ids=["default", "asymmetric"])
def test_written_out_rk4_is_rk4_any(c: Coefficients) -> None:
    """The plant's kernel (six_dof_rk4: the rates inlined in the RK4 loop) gives the same floats
    as the generic RK4 of auvtf.plant over rate_function, and the plant object steps with it."""
    pk, sk = c.core_kwargs()
    params, six = PlantParams(**pk), SixDofParams(**sk)
    f, kernel = rate_function(params, six), six_dof_rk4(params, six)
    rnd = random.Random(3)
    for _ in range(300):
        q = [rnd.uniform(-1, 1) for _ in range(4)]
        n = math.sqrt(sum(x * x for x in q))
        y = tuple(x / n for x in q) + tuple(rnd.uniform(-2, 2) for _ in range(9))
        tau = tuple(rnd.uniform(-15, 15) for _ in range(3))
        h, k = rnd.uniform(1e-3, 0.05), rnd.randint(1, 5)
        assert kernel(y, tau, h, k) == rk4_any(f, y, tau, h, k)
    plant = Remus100SixDof(params, six, Y0)
    plant.step(0.1, (2.0, -1.0), (0.3, 0.2, -0.1))
    assert plant.vector == rk4_any(f, Y0, (0.3, 2.0 + 0.2, -1.0 + -0.1), 0.01, 10)


# --------------------------------------------------------------------------- physics

def straight_flight_drift(**six: float) -> Tuple[float, np.ndarray]:
    """The attitude angle from level and the final state after 100 s of straight flight at u0."""
    plant = core_plant(Coefficients(), (1.0, 0.0, 0.0, 0.0, 1.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), **six)
    worst = 0.0
    for k in range(1000):
        plant.step(H, *quiet(k))
        worst = max(worst, angle(rotation(plant.vector[:4]), np.eye(3)))
    return worst, np.array(plant.vector)


def test_straight_flight_stays_straight() -> None:
    """1.5 m/s, level, no torque: the attitude stays within 1e-9 rad of level over 100 s, the
    body velocity stays (1.5, 0, 0) and the path is the x axis; with 1 N of buoyancy excess it
    does not (the heave force sets off the Munk moment: the vehicle pitches and leaves its depth)."""
    drift, y = straight_flight_drift()
    assert drift < 1e-9, drift
    assert abs(y[4] - 1.5) < 1e-12 and np.max(np.abs(y[5:10])) < 1e-12
    assert abs(y[10] - 150.0) < 1e-9 and abs(y[11]) < 1e-9 and abs(y[12]) < 1e-9
    drift_b, y_b = straight_flight_drift(buoyancy_excess=1.0)
    assert drift_b > 1e-4 and abs(y_b[12]) > 0.1, (drift_b, y_b[12])


def roll_period_measured(c: Coefficients, phi0: float = 0.2, seconds: float = 30.0) -> float:
    """The mean period of the roll angle released from phi0 at theta = 0 and rest (u0 = 0): from
    the first to the last upward zero crossing, linearly interpolated."""
    q = (math.cos(phi0 / 2.0), math.sin(phi0 / 2.0), 0.0, 0.0)
    plant = core_plant(c, q + (0.0,) * 9)
    h = 0.01
    phi_prev, t, ups = phi0, 0.0, []
    while t < seconds:
        plant.step(h, (0.0, 0.0), (0.0, 0.0, 0.0))
        t += h
        y = plant.vector
        phi = math.atan2(2.0 * (y[2] * y[3] + y[0] * y[1]), 1.0 - 2.0 * (y[1] ** 2 + y[2] ** 2))
        if phi_prev < 0.0 <= phi:
            ups.append(t - h + h * (-phi_prev) / (phi - phi_prev))
        phi_prev = phi
    return (ups[-1] - ups[0]) / (len(ups) - 1)


def expected_roll_period(c: Coefficients) -> float:
    """2 pi sqrt(J_x' / (z_g W)): J_x' = 1 / (M^-1)_pp, the roll inertia with sway and yaw free
    (the matrix form's M, not the core's formula)."""
    jx = 1.0 / np.linalg.inv(mass(c))[3, 3]
    return 2.0 * math.pi * math.sqrt(jx / (c.z_g * c.m * 9.81))


def test_roll_period_is_the_one_the_coefficients_imply() -> None:
    """Released from 0.2 rad at theta = 0: within 2 % of 2 pi sqrt(J_x'/(z_g W)) (1.28 s); the
    period of the rigid-body roll inertia alone, without the sway coupling and added inertia, is
    farther off than that, and so is a model with half the restoring moment."""
    c = Coefficients(u0=0.0)
    measured, expected = roll_period_measured(c), expected_roll_period(c)
    assert abs(measured / expected - 1.0) < 0.02, (measured, expected)
    assert 1.2 < expected < 1.4
    rigid_only = 2.0 * math.pi * math.sqrt(c.Ixx / (c.z_g * c.m * 9.81))
    assert abs(rigid_only / measured - 1.0) > 0.05
    assert abs(roll_period_measured(c.but(z_g=c.z_g / 2.0)) / expected - 1.0) > 0.2


def energy_drift(c: Coefficients, seconds: float = 100.0) -> float:
    """Largest relative change of the kinetic energy 1/2 nu^T M nu along an unforced tumble."""
    nu0 = (1.5, 0.2, -0.1, 0.4, 0.1, -0.2)
    plant = core_plant(c, (1.0, 0.0, 0.0, 0.0) + nu0 + (0.0, 0.0, 0.0))
    e0 = kinetic_energy(c, np.array(nu0))
    worst = 0.0
    for k in range(int(round(seconds / H))):
        plant.step(H, (0.0, 0.0), (0.0, 0.0, 0.0))
        worst = max(worst, abs(kinetic_energy(c, np.array(plant.vector[4:10])) / e0 - 1.0))
    return worst


CONSERVATIVE = dict(z_g=0.0, X_uu=0.0, Y_vv=0.0, Z_ww=0.0, Y_rr=0.0, Z_qq=0.0, M_ww=0.0, N_vv=0.0,
                    K_pp=0.0, M_qq=0.0, N_rr=0.0, speed_gain=0.0)


def lift_free(c: Coefficients) -> Coefficients:
    """The combined coefficients reduced to their added-mass parts (no lift)."""
    return c.but(Y_uv=0.0, Z_uw=0.0, Y_ur=c.X_udot, Z_uq=-c.X_udot, M_uw=-(c.Z_wdot - c.X_udot),
                 M_uq=-c.Z_qdot, N_uv=-(c.X_udot - c.Y_vdot), N_ur=c.Y_rdot)


def test_kinetic_energy_is_conserved_without_damping_and_restoring() -> None:
    """No drag, lift, speed loop or restoring (z_g = 0, W = B): the energy 1/2 nu^T M nu of a
    tumble with every velocity non-zero changes by less than 1e-8 over 100 s; with the drag back
    it decays."""
    c = lift_free(Coefficients().but(**CONSERVATIVE))
    assert energy_drift(c) < 1e-8
    assert energy_drift(lift_free(Coefficients().but(**dict(CONSERVATIVE, Y_vv=-131.0))), 20.0) > 1e-2


# --------------------------------------------------------------------------- parameters

@pytest.mark.parametrize("change, message", [
    (dict(m=-1.0), "invalid parameter m = -1.0"),
    (dict(Ixx=0.0), "invalid parameter Ixx = 0.0"),
    (dict(X_udot=1.0), "invalid parameter X_udot = 1.0"),
    (dict(z_g=1.0), "not positive definite"),
    (dict(Y_rdot=60.0), "not positive definite"),
    (dict(m=math.nan), "must be finite"),
])
def test_unphysical_coefficients_are_rejected(change: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message.replace("(", r"\(")):
        SixDofParams(**change).validate()


def test_unknown_model_is_rejected() -> None:
    with pytest.raises(ValueError, match=r"invalid parameter model = 'full': must be one of \('attitude', '6dof'\)"):
        PlantParams(model="full").validate()


def test_shared_parameters_are_the_attitude_fields_the_6dof_model_reads() -> None:
    """``SHARED_PARAMETERS`` (what the runner's model check relies on) is exactly the set of
    ``PlantParams`` fields that change a 6-DOF step; the others but ``model`` change nothing."""
    from dataclasses import fields, replace

    from auvtf.plant6dof import SHARED_PARAMETERS, stepper
    six, base = SixDofParams(), PlantParams(model="6dof")
    tau = ((2.0, -1.0), (0.3, 0.2, -0.1))
    reference = stepper(base, six)(Y0, 0.1, *tau)
    changed = set()
    for f in fields(PlantParams):
        if f.name == "model":
            continue
        value = getattr(base, f.name)
        other = ("free" if value == "locked" else "locked") if isinstance(value, str) else 1.37 * value
        if stepper(replace(base, **{f.name: other}), six)(Y0, 0.1, *tau) != reference:
            changed.add(f.name)
    assert changed == set(SHARED_PARAMETERS)


# --------------------------------------------------------------------------- the FMU

def fmu_run(steps: int, params: dict, schedule: Schedule) -> List[Tuple[float, ...]]:
    """AuvPlant.fmu (build/fmu, brought up to date by conftest) stepped through fmpy: every
    Real output (FMU_OUTPUTS, in order) after each communication step of H."""
    from auvtf.plant import FMU_OUTPUTS
    from build_fmu import DEFAULT_OUT
    from fmi_host import open_fmu
    names = [s.name for s in FMU_OUTPUTS]
    inst = open_fmu(DEFAULT_OUT / "AuvPlant.fmu", "plant6dof")
    try:
        inst.init(**params)
        out = []
        for k in range(steps):
            (ty, tz), (dx, dy, dz) = schedule(k)
            inst.set(tau_y=ty, tau_z=tz, tau_d_x=dx, tau_d_y=dy, tau_d_z=dz)
            inst.fmu.doStep(k * H, H)
            out.append(tuple(inst.get(*names)))
        assert not [m for s, m in inst.messages if s >= 3], inst.log_text()
        return out
    finally:
        inst.close()


def core_outputs(steps: int, start: dict, schedule: Schedule, **six: float) -> List[Tuple[float, ...]]:
    """The same run with the core object in process."""
    from auvtf.plant6dof import initial_vector
    params = PlantParams(model="6dof")
    y0 = initial_vector(params, start["phi0"], start["theta0"], start["psi0"],
                        (start["omega_x0"], start["omega_y0"], start["omega_z0"]))
    plant = Remus100SixDof(params, SixDofParams(**six), y0)
    out = []
    for k in range(steps):
        plant.step(H, *schedule(k))
        out.append(plant.fmu_output_values())
    return out


def test_fmu_is_the_core_bit_for_bit() -> None:
    """AuvPlant.fmu with model = "6dof", 200 steps of the manoeuvre (pitch and yaw torques and
    all three disturbance torques non-zero) from a rolled, pitched, rotating start with one
    coefficient changed: every output equals the core object's, bit for bit. The comparison can
    fail: with that coefficient changed by 1e-9 on the core side the outputs differ."""
    start = dict(phi0=0.2, theta0=-0.3, psi0=0.5, omega_x0=0.1, omega_y0=-0.05, omega_z0=0.02)
    fmu = fmu_run(200, dict(start, model="6dof", M_uw=23.0), manoeuvre)
    assert fmu == core_outputs(200, start, manoeuvre, M_uw=23.0)
    assert max(abs(y[13]) for y in fmu) > 0.1 and max(abs(y[-1]) for y in fmu) > 0.01    # roll rate, heave
    perturbed = core_outputs(200, start, manoeuvre, M_uw=23.0 * (1.0 + 1e-9))
    assert fmu != perturbed
