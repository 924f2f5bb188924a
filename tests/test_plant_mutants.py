"""The plant's helpers that no trajectory test reaches (the plant survivors of the mutation run).

Truths used: the Z-Y-X Euler angles written out by hand (R = Rz(psi) Ry(theta) Rx(phi)), the
stated defaults of ``initial_state`` (level, at rest, at the origin, roll locked), the rule that
with roll locked the roll rate is 0, the number of sub-steps ceil(h / max_internal_step), the
output convention q0 >= 0 (q and -q are the same rotation, the output picks the one with
q0 >= 0) and the documented error message of the locked-roll kernel.
"""
from __future__ import annotations

import math

import pytest

from auvtf.plant import PlantParams, PlantState, Remus100Attitude, initial_state, locked_roll_rk4


def euler_zyx_matrix(phi: float, theta: float, psi: float):
    """Rz(psi) Ry(theta) Rx(phi), each entry written out (Fossen's J1)."""
    cf, sf, ct, st, cp, sp = (math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta),
                              math.cos(psi), math.sin(psi))
    return ((cp * ct, -sp * cf + cp * st * sf, sp * sf + cp * cf * st),
            (sp * ct, cp * cf + sf * st * sp, -cp * sf + st * sp * cf),
            (-st, ct * sf, ct * cf))


def test_initial_state_defaults_are_level_at_rest_at_the_origin():
    s = initial_state()
    assert s.quat == pytest.approx((1.0, 0.0, 0.0, 0.0), abs=1e-15)
    assert s.omega == (0.0, 0.0, 0.0) and s.position == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("angles", [(0.3, 0.0, 0.0), (0.0, -0.4, 0.0), (0.0, 0.0, 1.1), (0.2, 0.5, -0.7)])
def test_initial_state_takes_each_euler_angle(angles):
    expected = euler_zyx_matrix(*angles)
    got = PlantState(initial_state(*angles).quat).rotation
    for row, row_expected in zip(got, expected):
        assert row == pytest.approx(row_expected, abs=1e-14)


def test_initial_state_keyword_angles():
    a = initial_state(phi=0.1, theta=0.2, psi=0.3).rotation
    assert a[2][0] == pytest.approx(-math.sin(0.2), abs=1e-15)          # -sin(theta)
    assert a[1][0] == pytest.approx(math.sin(0.3) * math.cos(0.2), abs=1e-15)
    assert a[2][1] == pytest.approx(math.cos(0.2) * math.sin(0.1), abs=1e-15)


def test_initial_state_rates_and_position_pass_through_and_roll_locks_by_default():
    omega, position = (0.3, -0.2, 0.1), (4.0, -5.0, 6.0)
    locked = initial_state(omega=omega, position=position)              # default: roll locked
    assert locked.omega == (0.0, -0.2, 0.1) and locked.position == position
    assert initial_state(omega=omega, roll_mode="locked").omega == (0.0, -0.2, 0.1)
    free = initial_state(omega=omega, position=position, roll_mode="free")
    assert free.omega == omega and free.position == position


@pytest.mark.parametrize("h, max_step, n", [(0.1, 0.02, 5), (0.05, 0.02, 3), (0.02, 0.02, 1),
                                            (0.001, 0.02, 1), (1.0, 0.3, 4)])
def test_internal_steps_of_the_plant_object(h, max_step, n):
    plant = Remus100Attitude(PlantParams(max_internal_step=max_step), PlantState())
    assert plant.internal_steps(h) == n == max(1, math.ceil(h / max_step - 1e-12))


def test_locked_roll_kernel_refuses_free_roll_with_its_message():
    with pytest.raises(ValueError, match=r"^locked_roll_rk4 needs roll_mode = 'locked'$"):
        locked_roll_rk4(PlantParams(roll_mode="free"))


QUAT = (0.5, 0.5, -0.5, 0.5)          # a unit quaternion with every component non-zero


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_output_quaternion_has_q0_positive_and_the_same_rotation(sign):
    q = tuple(sign * c for c in QUAT)
    plant = Remus100Attitude(PlantParams(), PlantState(q))
    out = plant.output_values()
    assert out[9:13] == pytest.approx(QUAT, abs=1e-15)                   # q0 >= 0: QUAT, not -QUAT
    rot = PlantState(QUAT).rotation
    assert out[0:9] == pytest.approx([x for row in rot for x in row], abs=1e-15)


def test_output_quaternion_near_identity_is_not_flipped():
    q = (math.cos(0.1), math.sin(0.1), 0.0, 0.0)
    out = Remus100Attitude(PlantParams(roll_mode="free"), PlantState(q)).output_values()
    assert out[9:13] == pytest.approx(q, abs=1e-15)


# ------------------------------------------------------------------- the generic RK4 (rk4_any)
# Truth: classic RK4 on y' = lambda y advances one step by the degree-4 Taylor polynomial of
# exp(lambda h) exactly; on a constant derivative it is exact; the quaternion is renormalized.

from auvtf.plant import PLANT_MODELS, rk4_any, rk4_steps, rate_function  # noqa: E402


def _linear_rates(lam):
    """The 10-state attitude layout: quaternion still, rates p, q, r with y' = lam * y, position
    moving at the rates (so that every stage's rate values reach the update)."""
    def f(q0, q1, q2, q3, p, q, r, tx, ty, tz):
        return (0.0, 0.0, 0.0, 0.0, lam * p + tx, lam * q + ty, lam * r + tz, p, q, r)
    return f


def test_rk4_any_is_rk4_on_a_linear_ode():
    lam, h = -0.7, 0.3
    z = lam * h
    growth = 1.0 + z + z * z / 2.0 + z ** 3 / 6.0 + z ** 4 / 24.0
    y0 = (1.0, 0.0, 0.0, 0.0, 0.2, -0.5, 1.5, 0.0, 0.0, 0.0)
    y1 = rk4_any(_linear_rates(lam), y0, (0.0, 0.0, 0.0), h, 1)
    assert y1[4:7] == pytest.approx([growth * w for w in y0[4:7]], rel=1e-14)
    # position: integral of the rates, RK4 weights (1, 2, 2, 1)/6 of the stage rates
    stage = [1.0, 1.0 + z / 2.0, 1.0 + z / 2.0 + z * z / 4.0, 1.0 + z + z * z / 2.0 + z ** 3 / 4.0]
    weight = h / 6.0 * (stage[0] + 2.0 * (stage[1] + stage[2]) + stage[3])
    assert y1[7:10] == pytest.approx([weight * w for w in y0[4:7]], rel=1e-14)
    y2 = rk4_any(_linear_rates(lam), y0, (0.0, 0.0, 0.0), h, 2)
    assert y2[4:7] == pytest.approx([growth * growth * w for w in y0[4:7]], rel=1e-14)


def test_rk4_any_holds_the_torques_and_renormalizes_the_quaternion():
    y0 = (0.6, 0.0, 0.0, 0.8, 0.0, 0.0, 0.0, 1.0, 2.0, 3.0)
    y1 = rk4_any(_linear_rates(0.0), y0, (0.1, -0.2, 0.3), 0.5, 2)      # constant derivative: exact
    assert y1[4:7] == pytest.approx((0.1, -0.2, 0.3), abs=1e-15)
    assert y1[7:10] == pytest.approx((1.0 + 0.05, 2.0 - 0.1, 3.0 + 0.15), abs=1e-15)   # t^2/2 of the torque
    scaled = (1.2, 0.0, 0.0, 1.6) + y0[4:]                              # |q| = 2: renormalized
    assert rk4_any(_linear_rates(0.0), scaled, (0.0, 0.0, 0.0), 0.1, 1)[:4] == pytest.approx((0.6, 0.0, 0.0, 0.8))


def test_rk4_any_is_the_attitude_plants_general_stepper_bit_for_bit():
    f = rate_function(PlantParams(roll_mode="free"))
    y = (0.9, 0.1, -0.3, 0.2, 0.4, -0.1, 0.2, 1.0, 2.0, 3.0)
    assert rk4_any(f, y, (0.3, 2.0, -1.0), 0.02, 5) == rk4_steps(f, y, (0.3, 2.0, -1.0), 0.02, 5)


def test_attitude_plants_fmu_outputs_end_with_zero_body_velocity():
    plant = Remus100Attitude(PlantParams(), PlantState(QUAT))
    out = plant.fmu_output_values()
    assert out[:-2] == plant.output_values() and out[-2:] == (0.0, 0.0)


def test_unknown_plant_model_is_refused_with_the_choices():
    with pytest.raises(ValueError) as exc:
        PlantParams(model="7dof").validate()
    assert str(exc.value) == f"invalid parameter model = '7dof': must be one of {PLANT_MODELS}"
