"""REMUS100 attitude plant: geometry, conservation laws, convergence order (the independent
reference model is in tests/test_independent_plant.py)."""

import math

import numpy as np
import pytest

from auvtf import so3
from auvtf.plant import PlantParams, PlantState, Remus100Attitude, hydro_moments, initial_state

H = 0.1   # communication step


def pitch_through_vertical(k):
    """Open-loop torques that take the pitch through 90 deg and back (piecewise constant)."""
    t = k * H
    return (12.0 * math.cos(0.02 * t) + 1.0, 2.0 * math.sin(0.05 * t)), (0.05, 0.2 * math.sin(0.06 * t), 0.1)


def conservative(**kw):
    """No damping, no restoring moment: the torque-free rigid body (roll free)."""
    return PlantParams(K_pp=0.0, M_qq=0.0, N_rr=0.0, M_uq=0.0, N_ur=0.0, zgW=0.0, roll_mode="free", **kw)


def test_rotation_stays_orthonormal_over_10k_steps():
    plant = Remus100Attitude(PlantParams(), initial_state())
    for k in range(10_000):
        plant.step(H, *pitch_through_vertical(k))
    out = plant.outputs()
    assert so3.orthonormality_error(out.rotation) < 1e-12
    assert abs(sum(c * c for c in out.quat) - 1.0) < 1e-14


def test_passes_theta_90_without_nan_or_jumps():
    plant = Remus100Attitude(PlantParams(), initial_state())
    prev = plant.outputs()
    max_pitch = 0.0
    for k in range(600):
        plant.step(H, (15.0, 0.0), (0.0, 0.0, 0.0))
        out = plant.outputs()
        values = out.values()
        assert all(math.isfinite(v) for v in values)
        # Angle between consecutive attitudes is bounded by the rate: no jump in R.
        step_angle = so3.angle_of(so3.matmul_tn(prev.rotation, out.rotation))
        assert step_angle <= 1.05 * H * max(abs(w) for w in prev.omega + out.omega) + 1e-12
        # Pitch of the body x axis above the horizontal, continuous through 90 deg and beyond.
        fwd = out.rotation[0][0], out.rotation[1][0], out.rotation[2][0]
        elevation = math.atan2(-fwd[2], fwd[0])
        max_pitch = max(max_pitch, elevation)
        prev = out
    assert max_pitch > math.radians(120.0)


@pytest.mark.parametrize("omega0", [(0.3, 0.2, -0.1), (0.0, 0.25, 0.15)])
def test_energy_and_momentum_conserved_without_damping_gravity_inputs(omega0):
    params = conservative()
    plant = Remus100Attitude(params, PlantState((1.0, 0.0, 0.0, 0.0), omega0, (0.0, 0.0, 0.0)))
    j = np.array([params.Jx, params.Jy, params.Jz])

    def invariants():
        w = np.array(plant.state.omega)
        return 0.5 * w @ (j * w), np.linalg.norm(j * w)

    e0, m0 = invariants()
    for _ in range(1000):   # 100 s
        plant.step(H, (0.0, 0.0), (0.0, 0.0, 0.0))
    e1, m1 = invariants()
    assert abs(e1 - e0) / e0 < 1e-8
    assert abs(m1 - m0) / m0 < 1e-8


def final_rotation(params, t_end, omega0=(0.0, 0.1, 0.05)):
    plant = Remus100Attitude(params, PlantState((1.0, 0.0, 0.0, 0.0), omega0, (0.0, 0.0, 0.0)))
    for _ in range(int(round(t_end / H))):
        plant.step(H, (2.0, 1.0), (0.0, 0.0, 0.0))
    return plant.state.rotation


def test_integrator_has_fourth_order_convergence():
    """Rates keep their sign here: q|q| damping has a kink at zero rate, where RK4 drops to order 3."""
    steps = [0.1, 0.05, 0.025, 0.0125]
    ref = final_rotation(PlantParams(max_internal_step=0.001), 20.0)
    errors = [so3.angle_of(so3.matmul_tn(ref, final_rotation(PlantParams(max_internal_step=h), 20.0)))
              for h in steps]
    orders = [math.log2(a / b) for a, b in zip(errors, errors[1:])]
    assert all(3.6 < p < 4.4 for p in orders), (errors, orders)


# The trajectory against an independent model of the specification (matrix form, scipy DOP853),
# roll locked and free: tests/test_independent_plant.py.


def test_restoring_moment_sign_and_nominal_model():
    params = PlantParams()
    # Nose up by theta: the restoring pitch moment pushes it back down.
    r = so3.from_euler_zyx(0.0, 0.3, 0.0)
    m = hydro_moments(params, (0.0, 0.0, 0.0), r[2])
    assert m[1] == pytest.approx(-params.zgW * math.sin(0.3))
    assert m[0] == 0.0 and m[2] == 0.0
    # Damping opposes the rate.
    m = hydro_moments(params, (0.0, 0.2, -0.1), (0.0, 0.0, 1.0))
    assert m[1] < 0 < m[2]


def test_locked_roll_keeps_p_zero():
    plant = Remus100Attitude(PlantParams(), PlantState((1.0, 0, 0, 0), (0.5, 0.0, 0.0), (0, 0, 0)))
    for k in range(100):
        plant.step(H, (3.0, -2.0), (1.0, 0.2, 0.1))
    assert plant.state.omega[0] == 0.0


def test_invalid_parameters_are_named():
    with pytest.raises(ValueError, match="Jy"):
        Remus100Attitude(PlantParams(Jy=0.0), initial_state())
    with pytest.raises(ValueError, match="roll_mode"):
        Remus100Attitude(PlantParams(roll_mode="spinning"), initial_state())
    with pytest.raises(ValueError, match="u0"):
        Remus100Attitude(PlantParams(u0=math.nan), initial_state())


@pytest.mark.parametrize("roll_mode", ["locked", "free"])
def test_rate_function_moments_equal_hydro_moments(roll_mode):
    """The hot-path closure writes the moments out; they must be hydro_moments exactly."""
    from auvtf.plant import rate_function
    params = PlantParams(roll_mode=roll_mode)
    f = rate_function(params)
    rng = np.random.default_rng(5)
    for _ in range(50):
        quat = rng.normal(size=4)
        quat /= np.linalg.norm(quat)
        omega = rng.normal(scale=0.3, size=3)
        if roll_mode == "locked":
            omega[0] = 0.0
        tau = rng.normal(size=3)
        d = f(*quat, *omega, *tau)
        g = so3.matrix_from_quat(tuple(quat))[2]
        m = hydro_moments(params, tuple(omega), g)
        j = (params.Jx, params.Jy, params.Jz)
        expected = [(m[i] + tau[i]) / j[i] for i in range(3)]
        if roll_mode == "locked":
            expected[0] = 0.0
        assert np.allclose(d[4:7], expected, rtol=1e-13, atol=1e-15)
        # Kinematics: q_dot = 0.5 q (x) (0, omega), position rate = u0 R e1.
        r = np.array(so3.matrix_from_quat(tuple(quat)))
        assert np.allclose(d[7:10], params.u0 * r[:, 0], atol=1e-15)


def test_locked_roll_rk4_is_the_general_rk4():
    """The inlined locked-roll stepper is a pure speed-up: the same floats as rk4_steps over
    rate_function, for random states, torques (roll torque included), step sizes and counts, and
    for a whole trajectory through theta = 90 deg."""
    from auvtf.plant import locked_roll_rk4, rate_function, rk4_steps
    rng = np.random.default_rng(11)
    for params in (PlantParams(), PlantParams(Jy=3.0, Jz=9.0, u0=2.0, zgW=5.0, M_qq=-50.0, N_ur=-7.0)):
        fast, f = locked_roll_rk4(params), rate_function(params)
        for _ in range(300):
            quat = rng.normal(size=4)
            quat /= np.linalg.norm(quat)
            y = tuple(float(v) for v in quat) + (0.0,) + tuple(float(v) for v in rng.normal(scale=0.5, size=2)) \
                + tuple(float(v) for v in rng.normal(scale=100.0, size=3))
            tau = tuple(float(v) for v in rng.normal(scale=10.0, size=3))
            h, n = float(rng.uniform(1e-4, 0.03)), int(rng.integers(1, 8))
            expected = rk4_steps(f, y, tau, h, n)
            assert all(map(math.isfinite, expected))
            assert fast(y, tau, h, n) == expected
    plant = Remus100Attitude(PlantParams(), initial_state())
    f, y = rate_function(PlantParams()), plant.vector
    for k in range(600):
        (ty, tz), (dx, dy, dz) = pitch_through_vertical(k)
        plant.step(H, (ty, tz), (dx, dy, dz))
        y = rk4_steps(f, y, (dx, ty + dy, tz + dz), H / 5, 5)
        assert plant.vector == y
    with pytest.raises(ValueError, match="locked"):
        locked_roll_rk4(PlantParams(roll_mode="free"))


def test_locked_roll_keeps_p_zero_whatever_state_is_given():
    """With roll locked p = 0 by definition (the locked-roll integrator relies on it)."""
    state = PlantState(so3.quat_from_matrix(so3.from_euler_zyx(0.0, 0.4, 0.1)), (0.7, 0.1, -0.2))
    plant = Remus100Attitude(PlantParams(), state)
    assert plant.state.omega == (0.0, 0.1, -0.2)
    plant.state = state
    assert plant.state.omega == (0.0, 0.1, -0.2)
    plant.step(H, (1.0, 0.5), (0.3, 0.0, 0.0))
    assert plant.state.omega[0] == 0.0
    free = Remus100Attitude(PlantParams(roll_mode="free"), state)
    assert free.state.omega == (0.7, 0.1, -0.2)


def test_vector_setter_keeps_p_zero_with_roll_locked_like_the_state_setter():
    plant = Remus100Attitude(PlantParams(), initial_state())
    plant.vector = (1.0, 0.0, 0.0, 0.0, 0.7, 0.1, -0.2, 1.0, 2.0, 3.0)
    assert plant.vector == (1.0, 0.0, 0.0, 0.0, 0.0, 0.1, -0.2, 1.0, 2.0, 3.0)
    free = Remus100Attitude(PlantParams(roll_mode="free"), initial_state(roll_mode="free"))
    free.vector = (1.0, 0.0, 0.0, 0.0, 0.7, 0.1, -0.2, 1.0, 2.0, 3.0)
    assert free.vector[4] == 0.7
    with pytest.raises(ValueError, match="10 entries"):
        free.vector = (1.0, 0.0)
