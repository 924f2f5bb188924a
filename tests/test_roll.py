"""The gravity-tilt roll loop (auvtf.roll, beyond the paper) against closed forms, the independent
6-DOF model's restoring moment, and the 6-DOF plant through the FMUs (issue 14's targets)."""
from __future__ import annotations

import math
import random

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from auvtf import so3
from auvtf.controller import SharedControllerParams, validate_controller_params
from auvtf.roll import ROLL_REST, RollTiltLoop, rot_x, steered_error, twist_angle
from independent.plant6dof_matrix import G, Coefficients, restoring

H = 0.1


def _swing(rng: random.Random) -> np.ndarray:
    """A rotation about a random axis normal to e1 (scipy, independent of the core)."""
    a = rng.uniform(0.0, 2.0 * math.pi)
    return Rotation.from_rotvec(rng.uniform(0.0, 2.5) * np.array([0.0, math.cos(a), math.sin(a)])).as_matrix()


def _tuple(m: np.ndarray):
    return tuple(tuple(float(x) for x in row) for row in m)


@pytest.mark.parametrize("seed", range(20))
def test_twist_angle_recovers_the_twist_of_a_swing_twist_product(seed):
    rng = random.Random(seed)
    phi = rng.uniform(-3.1, 3.1)
    r_e = _swing(rng) @ Rotation.from_rotvec([phi, 0.0, 0.0]).as_matrix()
    assert twist_angle(_tuple(r_e)) == pytest.approx(phi, abs=1e-12)


def test_twist_angle_of_pure_swings_and_near_the_half_turn():
    rng = random.Random(1)
    for _ in range(10):
        assert twist_angle(_tuple(_swing(rng))) == pytest.approx(0.0, abs=1e-12)
    for phi in (math.pi - 1e-9, -math.pi + 1e-9):
        assert twist_angle(_tuple(Rotation.from_rotvec([phi, 0, 0]).as_matrix())) == pytest.approx(phi, abs=1e-8)
    assert abs(twist_angle(_tuple(Rotation.from_rotvec([math.pi, 0, 0]).as_matrix()))) == pytest.approx(math.pi)


def test_steered_error_is_the_error_to_the_tilted_roll_following_attitude():
    rng = random.Random(2)
    for _ in range(10):
        r_d = Rotation.random(random_state=rng.randrange(1 << 30)).as_matrix()
        r = Rotation.random(random_state=rng.randrange(1 << 30)).as_matrix()
        phi, gamma = rng.uniform(-3, 3), rng.uniform(-0.2, 0.2)
        r_d_steered = r_d @ Rotation.from_rotvec([phi, 0, 0]).as_matrix() @ Rotation.from_rotvec([0, 0, gamma]).as_matrix()
        got = np.array(steered_error(_tuple(r_d.T @ r), phi, gamma))
        np.testing.assert_allclose(got, r_d_steered.T @ r, atol=1e-13)
    np.testing.assert_allclose(np.array(rot_x(0.3)), Rotation.from_rotvec([0.3, 0, 0]).as_matrix(), atol=1e-15)


def test_steered_error_without_tilt_has_no_twist_left():
    rng = random.Random(3)
    for _ in range(10):
        r_e = _tuple(_swing(rng) @ Rotation.from_rotvec([rng.uniform(-3, 3), 0, 0]).as_matrix())
        assert twist_angle(steered_error(r_e, twist_angle(r_e), 0.0)) == pytest.approx(0.0, abs=1e-12)


def test_the_pid_places_a_triple_pole_at_the_bandwidth():
    """J phi'' = M with M = -(k_phi phi + k_p phi' + k_i int phi): J s^3 + k_p s^2 + k_phi s + k_i = J (s + w)^3."""
    w, j = 0.8, 0.242
    loop = RollTiltLoop(w, j, 5.86, 0.1, 0.03)
    np.testing.assert_allclose([j, loop.k_p, loop.k_phi, loop.k_i], j * np.poly([-w, -w, -w]), rtol=1e-14)
    assert loop.moment(0.2, -0.1, 0.5) == pytest.approx(-(loop.k_phi * 0.2 - loop.k_p * 0.1 + loop.k_i * 0.5))


def test_the_tilt_makes_the_gravity_roll_moment_the_loop_asks_for():
    """The loop's premise, on the independent 6-DOF model's restoring forces: turning the body by
    gamma about its z axis adds the roll moment z_g W gamma R31 (first order), at the vertical
    of either sign and on the way there; so gamma = s M / zgW gives about s^2 M."""
    c = Coefficients()
    zgw = c.z_g * c.m * G
    loop = RollTiltLoop(0.8, 0.242, zgw, 0.5, 1.0)
    for theta in (math.pi / 2, -math.pi / 2, 1.2, -1.0):
        r0 = Rotation.from_euler("ZYX", [0.3, theta, 0.0]).as_matrix()       # level wings, any heading
        s = r0[2, 0]
        m_want = 0.01
        (_, gamma, _), _ = loop.step(ROLL_REST, 0.0, -m_want / loop.k_phi, 0.0, s)
        r = r0 @ Rotation.from_rotvec([0, 0, gamma]).as_matrix()
        roll_moment = -(restoring(c, r)[3] - restoring(c, r0)[3])
        assert roll_moment == pytest.approx(s * s * m_want, rel=2e-3)


def test_limits_and_anti_windup():
    loop = RollTiltLoop(0.8, 0.242, 5.86, 0.1, 0.03)
    state, rate = loop.step(ROLL_REST, 0.0, 2.0, 0.0, -1.0)                    # far off: at the limit
    assert state == (0.0, 0.1, 2.0) and rate == 0.0
    state2, rate = loop.step(state, H, 2.0, 0.0, -1.0)
    assert state2[0] == 0.0                                                   # held at the limit
    assert state2[1] == 0.1 and rate == 0.0
    state3, rate = loop.step((0.0, 0.0, 0.0), H, 0.001, 0.0, -1.0)           # inside: integrates (trapezoid)
    assert state3[0] == pytest.approx(0.5 * H * 0.001)
    assert rate == pytest.approx(max(-0.03, min(0.03, state3[1] / H)))
    _, rate = loop.step((0.0, -0.1, 0.0), H, 0.0, 5.0, -1.0)                 # -0.1 -> +0.1 in one sample
    assert rate == 0.03                                                       # clipped to tilt_rate_limit
    (_, gamma, _), _ = loop.step(ROLL_REST, 0.0, 0.01, 0.0, 0.0)             # level flight: no tilt
    assert gamma == 0.0


@pytest.mark.parametrize("name, value", [("roll_control", "tilt"), ("roll_bandwidth", 0.0),
                                         ("roll_inertia", -1.0), ("roll_restoring", 0.0),
                                         ("tilt_limit", 2.0), ("tilt_rate_limit", -0.1)])
def test_invalid_roll_parameters_are_rejected_by_name(name, value):
    from dataclasses import replace
    with pytest.raises(ValueError, match=f"invalid parameter {name} = "):
        validate_controller_params(replace(SharedControllerParams(), **{name: value}), ())


def test_paper_mode_is_the_default():
    assert SharedControllerParams().roll_control == "paper"


# ----------------------------------------------------------------------------- through the FMUs

@pytest.fixture(scope="module")
def fmu_dir():
    from build_fmu import build_all
    return build_all(log=None)[0].parent


def _run(fmu_dir, scenario: str, law: str, controller: str = "proposed"):
    from runner.cosim import master, scenarios
    spec = scenarios.load(scenario)
    cp = {**spec.controller_overrides(controller), "roll_control": law}
    result = master.simulate(spec.scenario, controller, cp, spec.plant_overrides(), fmu_dir=fmu_dir)
    return result.columns


def _errors(cols, t0: float):
    from runner.study.metrics import pointing_error
    t = np.asarray(cols["time"])
    err = np.sqrt(sum(np.asarray(cols[f"controller.err_{a}"]) ** 2 for a in "xyz"))
    keep = t >= t0
    return err[keep], pointing_error(cols)[keep]


def test_scenario1_on_the_6dof_plant_meets_the_targets_with_the_roll_loop(fmu_dir):
    """Issue 14: roll free, Scenario 1 from t = 300 s: pointing <= 0.05 rad, attitude <= 0.15 rad;
    the paper's law (the same run, roll_control = paper) misses both by far."""
    err, pe = _errors(_run(fmu_dir, "scenario1_6dof", "gravity_tilt"), 300.0)
    assert pe.max() <= 0.05 and err.max() <= 0.15
    err, pe = _errors(_run(fmu_dir, "scenario1_6dof", "paper"), 300.0)
    assert pe.max() > 0.5 and err.max() > 0.5


def test_scenario2_on_the_6dof_plant_does_not_diverge_and_settles(fmu_dir):
    cols = _run(fmu_dir, "scenario2_6dof", "gravity_tilt")
    err, pe = _errors(cols, 0.8 * float(cols["time"][-1]))
    assert np.isfinite(err).all() and err.max() <= 0.15 and pe.max() <= 0.1
