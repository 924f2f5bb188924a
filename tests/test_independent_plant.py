"""The core plant (auvtf.plant) against the independent matrix-form model of the specification
(tests/independent/plant_matrix.py: M omega_dot + C omega + D omega + g(R) = tau with quaternion
kinematics, integrated by scipy's DOP853 at tolerance 1e-12).

Trajectories with roll locked (the paper's vertical plane: p = 0, so the Coriolis terms vanish)
and with roll free (p != 0: every moment term acts, and the test shows that each matters), for
the specification's coefficients and for a set with Jy != Jz and every coefficient different,
which would expose a coefficient used in the wrong row. Then each moment term at hand-computed
states, through the core's public ``hydro_moments`` (the nominal model Comparison 1 cancels) and
``derivative`` (the integrated ODE).
"""

from __future__ import annotations

import math
from typing import Callable, Dict, List, Tuple

import numpy as np
import pytest

from auvtf.plant import PlantParams, PlantState, Remus100Attitude, derivative, hydro_moments
from independent.plant_matrix import PlantCoefficients, moment_terms, rotation, trajectory

H = 0.1
Schedule = Callable[[int], Tuple[Tuple[float, float], Tuple[float, float, float]]]

#: Every coefficient different from the specification's and from each other's row: Jy != Jz,
#: quadratic and linear damping, couplings, speed and restoring all changed.
SKEWED = dict(Jx=0.5, Jy=3.0, Jz=9.0, u0=2.0, zgW=5.0, roll_quadratic=0.4, pitch_quadratic=50.0,
              yaw_quadratic=120.0, pitch_linear=3.0, yaw_linear=1.0, rigid_body=6.0, added_mass=1.5)


def climb(k: int):
    """Open-loop torques that take the pitch through 90 deg (control (pitch, yaw), disturbance)."""
    t = k * H
    return (12.0 * math.cos(0.02 * t) + 1.0, 2.0 * math.sin(0.05 * t)), (0.05, 0.2 * math.sin(0.06 * t), 0.1)


def rolling(k: int):
    """Pitch and yaw torques with a roll disturbance that keeps the roll rate moving."""
    t = k * H
    return ((10.0 * math.cos(0.03 * t) + 2.0, 3.0 * math.sin(0.07 * t)),
            (0.3 * math.sin(0.5 * t) + 0.1, 0.2 * math.sin(0.06 * t), 0.1 * math.cos(0.04 * t)))


def body_torques(schedule: Schedule, steps: int) -> List[Tuple[float, float, float]]:
    out = []
    for k in range(steps):
        (ty, tz), (dx, dy, dz) = schedule(k)
        out.append((dx, ty + dy, tz + dz))
    return out


def angle_between(a: np.ndarray, b: np.ndarray) -> float:
    """Rotation angle of a^T b from the chord: |A - B|_F = 2 sqrt(2) sin(angle / 2) (no acos
    of a trace, which loses half the digits near 0)."""
    return 2.0 * math.asin(min(1.0, np.linalg.norm(a - b) / (2.0 * math.sqrt(2.0))))


# (name, roll, coefficients, schedule, steps, initial rates, core internal step, attitude tol, rate tol)
CASES = {
    "locked-spec": ("locked", {}, climb, 1000, (0.0, 0.05, -0.03), None, 1e-6, 5e-6),
    "locked-skewed": ("locked", SKEWED, climb, 600, (0.0, 0.05, -0.03), 0.01, 1e-6, 5e-6),
    "free-spec": ("free", {}, rolling, 600, (0.8, 0.05, -0.03), 0.005, 1e-6, 1e-6),
    "free-skewed": ("free", SKEWED, rolling, 600, (0.8, 0.05, -0.03), 0.005, 1e-6, 1e-6),
}

_REFERENCES: Dict[Tuple[str, float], List[np.ndarray]] = {}


def reference(name: str, rigid_body_factor: float = 1.0) -> List[np.ndarray]:
    """The reference trajectory of a case (cached; ``rigid_body_factor`` scales 3.3 p r)."""
    key = (name, rigid_body_factor)
    if key not in _REFERENCES:
        _, _, schedule, steps, w0, _, _, _ = CASES[name]
        c = coefficients(name)
        c = c.but(rigid_body=c.rigid_body * rigid_body_factor)
        y0 = (1.0, 0.0, 0.0, 0.0) + w0 + (0.0, 0.0, 0.0)
        _REFERENCES[key] = trajectory(c, y0, H, body_torques(schedule, steps))
    return _REFERENCES[key]


def coefficients(name: str) -> PlantCoefficients:
    roll, coeffs = CASES[name][0], CASES[name][1]
    return PlantCoefficients(roll=roll, **coeffs)


def core_trajectory(name: str) -> List[np.ndarray]:
    roll, _, schedule, steps, w0, internal, _, _ = CASES[name]
    kw = coefficients(name).core_params()
    if internal:
        kw["max_internal_step"] = internal
    plant = Remus100Attitude(PlantParams(**kw), PlantState((1.0, 0.0, 0.0, 0.0), w0, (0.0, 0.0, 0.0)))
    out = []
    for k in range(steps):
        plant.step(H, *schedule(k))
        out.append(np.array(plant.vector))
    return out


def deviations(a: List[np.ndarray], b: List[np.ndarray]) -> Tuple[float, float, float]:
    """(attitude angle, rate, position) worst deviations between two trajectories."""
    att = max(angle_between(rotation(x[:4]), rotation(y[:4])) for x, y in zip(a, b))
    rates = max(float(np.max(np.abs(x[4:7] - y[4:7]))) for x, y in zip(a, b))
    pos = max(float(np.max(np.abs(x[7:] - y[7:]))) for x, y in zip(a, b))
    return att, rates, pos


@pytest.mark.parametrize("name", list(CASES))
def test_core_plant_follows_the_matrix_form_model(name: str) -> None:
    """Attitude within the specification's accuracy target (1e-6 rad), rates and position close,
    over the whole run; the core at its default internal step with roll locked."""
    roll, _, _, steps, _, _, att_tol, rate_tol = CASES[name]
    ref, core = reference(name), core_trajectory(name)
    att, rates, pos = deviations(ref, core)
    assert att < att_tol and rates < rate_tol and pos < 1e-4 * steps * H, (att, rates, pos)
    if roll == "locked":
        assert all(y[4] == 0.0 for y in core)
    if name == "locked-spec":                               # theta = 90 deg is an ordinary point
        nose_up = [math.atan2(-rotation(y[:4])[2, 0], rotation(y[:4])[0, 0]) for y in ref]
        assert max(nose_up) > math.radians(90.0)


@pytest.mark.parametrize("name", ["free-spec", "free-skewed"])
def test_every_moment_term_acts_and_the_rigid_body_coupling_matters(name: str) -> None:
    """Along the free-roll runs each term of the right-hand side reaches a sizeable moment, and
    the reference without the rigid-body term 3.3 p r / -3.3 p q leaves the core's trajectory
    by far more than the tolerance: the comparison above would catch that term missing."""
    c = coefficients(name)
    ref = reference(name)
    peak = {k: max(float(np.max(np.abs(moment_terms(c, rotation(y[:4]), y[4:7])[k]))) for y in ref)
            for k in ("rigid_body", "added_mass", "damping", "restoring")}
    assert all(v > 0.5 for v in peak.values()), peak
    assert max(abs(y[4]) for y in ref) > 0.3                # the roll rate moves
    without = reference(name, rigid_body_factor=0.0)
    att, rates, _ = deviations(without, core_trajectory(name))
    assert att > 1e3 * CASES[name][6] and rates > 1e3 * CASES[name][7], (att, rates)


# --------------------------------------------------------------------------- moment terms by hand

def _level_core(**kw) -> PlantParams:
    return PlantParams(**PlantCoefficients(**kw).core_params())


ZERO = dict(roll_quadratic=0.0, pitch_quadratic=0.0, yaw_quadratic=0.0, pitch_linear=0.0,
            yaw_linear=0.0, zgW=0.0)


def test_coupling_terms_by_hand() -> None:
    """omega = (2, 0.5, 0.25), level, no damping or restoring: pitch (3.3 + 4.86) p r =
    8.16 * 2 * 0.25 = 4.08, yaw -(3.3 + 4.86) p q = -8.16; each coupling alone, too."""
    w, level = (2.0, 0.5, 0.25), (0.0, 0.0, 1.0)
    assert hydro_moments(_level_core(roll="free", **ZERO), w, level) == pytest.approx((0.0, 4.08, -8.16), abs=1e-14)
    rigid = _level_core(roll="free", added_mass=0.0, **ZERO)
    assert hydro_moments(rigid, w, level) == pytest.approx((0.0, 1.65, -3.3), abs=1e-14)
    munk = _level_core(roll="free", rigid_body=0.0, **ZERO)
    assert hydro_moments(munk, w, level) == pytest.approx((0.0, 2.43, -4.86), abs=1e-14)


def test_damping_terms_by_hand() -> None:
    """omega = (0.5, 0.2, -0.1), level, couplings off: roll -0.13 * 0.25 = -0.0325; pitch
    -188 * 0.04 - 2 * 1.5 * 0.2 = -8.12; yaw +94 * 0.01 + 2 * 1.5 * 0.1 = 1.24."""
    w, level = (0.5, 0.2, -0.1), (0.0, 0.0, 1.0)
    params = _level_core(roll="free", rigid_body=0.0, added_mass=0.0)
    assert hydro_moments(params, w, level) == pytest.approx((-0.0325, -8.12, 1.24), abs=1e-14)
    # Quadratic and linear parts separately: the sign of |q| q follows q.
    quad = _level_core(roll="free", rigid_body=0.0, added_mass=0.0, pitch_linear=0.0, yaw_linear=0.0)
    assert hydro_moments(quad, (-0.5, -0.2, 0.1), level) == pytest.approx((0.0325, 7.52, -0.94), abs=1e-14)


def test_all_terms_together_by_hand() -> None:
    """The specification's coefficients, omega = (0.5, 0.2, -0.1), level:
    roll -0.0325; pitch 8.16 * 0.5 * (-0.1) - 7.52 - 0.6 = -8.528; yaw -8.16 * 0.5 * 0.2 + 0.94
    + 0.3 = 0.424."""
    m = hydro_moments(PlantParams(roll_mode="free"), (0.5, 0.2, -0.1), (0.0, 0.0, 1.0))
    assert m == pytest.approx((-0.0325, -8.528, 0.424), abs=1e-13)


def test_restoring_moment_by_hand() -> None:
    """Roll phi = 0.3, pitch theta = 0.4 (R = Ry(theta) Rx(phi)): R^T e3 = (-sin th, sin ph cos th,
    cos ph cos th), restoring zgW (e3 x R^T e3) = 3 (-sin ph cos th, -sin th, 0)."""
    ph, th = 0.3, 0.4
    g = (-math.sin(th), math.sin(ph) * math.cos(th), math.cos(ph) * math.cos(th))
    m = hydro_moments(PlantParams(), (0.0, 0.0, 0.0), g)
    expected = (-3.0 * math.sin(ph) * math.cos(th), -3.0 * math.sin(th), 0.0)
    assert m == pytest.approx(expected, abs=1e-15)
    assert expected[0] == pytest.approx(-0.8165764, abs=1e-7) and expected[1] == pytest.approx(-1.1682550, abs=1e-7)


@pytest.mark.parametrize("roll", ["locked", "free"])
def test_rates_of_the_integrated_ode_by_hand(roll: str) -> None:
    """``derivative``: omega_dot = (moments + tau) / J at a tilted, rolling state, the moments
    from the matrix-form terms; q_dot = 1/2 q (x) (0, omega) and p_dot = R (u0, 0, 0). Locked:
    p = 0 (the state a locked plant holds), p_dot = 0 and the roll torque ignored."""
    c = PlantCoefficients(roll=roll, **SKEWED)
    quat = np.array([0.9, 0.2, -0.3, 0.25])
    quat /= np.linalg.norm(quat)
    w = np.array([0.0 if roll == "locked" else 0.7, -0.3, 0.2])
    tau = np.array([0.4, -2.0, 1.5])
    state = tuple(quat) + tuple(w) + (0.0, 0.0, 0.0)
    d = np.array(derivative(PlantParams(**c.core_params()), state, tuple(tau)))
    w_used = w
    rot = rotation(quat)
    total = sum(moment_terms(c, rot, w_used).values()) + tau
    w_dot = total / np.array([c.Jx, c.Jy, c.Jz])
    if roll == "locked":
        w_dot[0] = 0.0
    np.testing.assert_allclose(d[4:7], w_dot, rtol=1e-13, atol=1e-14)
    q0, qv = quat[0], quat[1:]
    q_dot = 0.5 * np.concatenate([[-qv @ w_used], q0 * w_used + np.cross(qv, w_used)])
    np.testing.assert_allclose(d[0:4], q_dot, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(d[7:10], rot @ np.array([c.u0, 0.0, 0.0]), rtol=1e-13, atol=1e-15)
    # Each term is non-zero at this state, with roll free (rigid and added-mass coupling need p).
    terms = moment_terms(c, rot, w_used)
    for name in ("damping", "restoring") + (("rigid_body", "added_mass") if roll == "free" else ()):
        assert np.max(np.abs(terms[name])) > 0.05, name
