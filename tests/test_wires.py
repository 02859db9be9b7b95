"""Wires: geometry, constant gravity-cancelling tensions (Eq. 28-30), allocation QP, tension servo."""

import numpy as np
import osqp
import pinocchio as pin
import pytest
from hypothesis import given
from hypothesis import strategies as st

from dynamics.errors import AllocationError
from dynamics.outcome import Status
from dynamics.params import ArmParams, RobotParams, TensionLoopParams, TwoLinkParams, WireParams
from dynamics.robot import fixed_base_robot, single_arm, two_link_arm
from dynamics.wires import (
    TensionAllocator,
    arm_gravity_torque,
    constant_tensions,
    generalized_wire_forces,
    gimbal_jacobians,
    gimbal_positions,
    tension_loop_derivative,
    vertical_wire_matrix,
    wire_external_forces,
    wire_geometry,
)

G = 9.81
RESIDUAL_TOL_NM = 1e-9
EQ30_TOL_N = 1e-6


def _eq29(theta, l1, l2):
    """Paper Eq. 29 in our sign convention (pitch about +y lowers the link: N changes sign)."""
    c1, c12 = np.cos(theta[0]), np.cos(theta[0] + theta[1])
    return -np.array([[l1 * c1, l1 * c1 + l2 * c12], [0.0, l2 * c12]])


def test_geometry_of_an_inclined_wire():
    geometry = wire_geometry(np.array([[0.0, 0.0, 1.0]]), np.array([[0.3, 0.4, 2.2]]))
    assert geometry.length_m[0] == pytest.approx(1.3)
    assert geometry.inclination_rad[0] == pytest.approx(np.arctan2(0.5, 1.2))
    np.testing.assert_allclose(geometry.unit[0], [0.3 / 1.3, 0.4 / 1.3, 1.2 / 1.3])


@given(st.floats(-1.5, 1.5), st.floats(-2.5, 2.5))
def test_vertical_wire_matrix_is_eq_29(theta1, theta2):
    robot = two_link_arm()
    theta = np.array([theta1, theta2])
    n = vertical_wire_matrix(robot, robot.model.createData(), theta)
    np.testing.assert_allclose(n, _eq29(theta, *TwoLinkParams().link_lengths_m), atol=1e-12)


def test_constant_tensions_are_eq_30_for_the_two_link_arm():
    solution = constant_tensions(two_link_arm(), G)
    np.testing.assert_allclose(solution.tensions_N, TwoLinkParams().constant_tensions_N(G), atol=EQ30_TOL_N)
    assert solution.max_residual_Nm < RESIDUAL_TOL_NM


def test_constant_tensions_of_the_3d_arm_carry_the_lumped_masses():
    arm = ArmParams()
    solution = constant_tensions(single_arm(), G)
    np.testing.assert_allclose(solution.tensions_N, [arm.lumped_mass_at_j3_kg * G, arm.lumped_mass_at_j5_kg * G],
                               atol=EQ30_TOL_N)


@given(st.lists(st.floats(-1.5, 1.5), min_size=12, max_size=12))
def test_constant_vertical_tensions_cancel_gravity_of_the_rigid_arm(angles):
    """With the default arm, the residual gravity torque is zero at every configuration."""
    robot = fixed_base_robot()
    data = robot.model.createData()
    q = robot.configuration(angles)
    tensions = constant_tensions(robot, G).tensions_N
    jac = gimbal_jacobians(robot, data, q)
    wire_torque = generalized_wire_forces(jac, tensions, np.tile([0.0, 0.0, 1.0], (4, 1)))
    residual = wire_torque[robot.arm_v_indices] - arm_gravity_torque(robot, data, q, G)
    assert np.abs(residual).max() < RESIDUAL_TOL_NM


def test_external_forces_equal_the_jacobian_transpose_map():
    robot = fixed_base_robot()
    model, data = robot.model, robot.model.createData()
    q = robot.configuration(np.linspace(-0.8, 0.8, 12))
    forces = np.array([[1.0, -2.0, 30.0], [0.5, 0.2, 60.0], [-1.0, 0.0, 25.0], [0.0, 3.0, 70.0]])
    pin.framesForwardKinematics(model, data, q)
    fext = wire_external_forces(robot, data, forces)
    zero = np.zeros(model.nv)
    tau_fext = pin.rnea(model, data, q, zero, zero, fext) - pin.rnea(model, data, q, zero, zero)
    tensions = np.linalg.norm(forces, axis=1)
    expected = generalized_wire_forces(gimbal_jacobians(robot, data, q), tensions, forces / tensions[:, None])
    np.testing.assert_allclose(-tau_fext, expected, atol=1e-10)


def test_allocation_equals_eq_30_where_it_holds():
    robot = two_link_arm()
    data = robot.model.createData()
    nominal = np.array(TwoLinkParams().constant_tensions_N(G))
    allocator = TensionAllocator(nominal, WireParams())
    q = np.array([0.3, -0.7])
    result = allocator.allocate(vertical_wire_matrix(robot, data, q), arm_gravity_torque(robot, data, q, G))
    np.testing.assert_allclose(result.tensions_N, nominal, atol=1e-4)
    assert np.abs(result.residual_torque_Nm).max() < 1e-4
    assert result.ok and result.status is Status.OK and result.solver_status == "solved"
    assert not result.saturated.any()


@given(st.floats(-1.5, 1.5), st.floats(-0.05, 0.05), st.booleans(), st.floats(0.0, 8.0))
def test_allocation_stays_bounded_near_and_at_the_singular_configurations(theta1, offset, second, payload_kg):
    """det N = 0 where link 1 or link 2 is vertical; with a tip payload no tension cancels
    all gravity: the allocation stays in the usable range and reports the residual."""
    p = TwoLinkParams()
    heavy = TwoLinkParams(tip_mass_kg=p.tip_mass_kg + payload_kg)
    robot = two_link_arm(heavy)
    data = robot.model.createData()
    theta = (np.array([theta1, np.pi / 2 - theta1 + offset]) if second
             else np.array([np.pi / 2 + offset, theta1]))
    wires = WireParams()
    allocator = TensionAllocator(np.array(p.constant_tensions_N(G)), wires)
    g = arm_gravity_torque(robot, data, theta, G)
    result = allocator.allocate(vertical_wire_matrix(robot, data, theta), g)
    assert np.all(np.isfinite(result.tensions_N))
    assert np.all(result.tensions_N >= wires.usable_min_N - 1e-9)
    assert np.all(result.tensions_N <= wires.usable_max_N + 1e-9)
    # never worse than the nominal tensions, whatever the payload
    nominal_residual = vertical_wire_matrix(robot, data, theta) @ allocator.nominal_N - g
    assert np.linalg.norm(result.residual_torque_Nm) <= np.linalg.norm(nominal_residual) + 1e-5


def test_allocation_saturates_at_the_sensor_range_and_reports_the_rest():
    heavy = RobotParams(arm=ArmParams(tool_mass_kg=0.5, counterbalance_offset_m=0.3))
    robot = single_arm(heavy)
    data = robot.model.createData()
    q = robot.configuration([0.0, 0.2, 0.5, 0.0, 0.0, 0.0])
    wires = WireParams()
    g = arm_gravity_torque(robot, data, q, G) * 2.0  # twice the weight: beyond the sensors
    result = TensionAllocator(np.array([60.0, 100.0]), wires).allocate(vertical_wire_matrix(robot, data, q), g)
    assert result.tensions_N.max() == pytest.approx(wires.usable_max_N, abs=1e-6)
    assert np.abs(result.residual_torque_Nm).max() > 1.0
    assert result.status is Status.INFEASIBLE and not result.ok
    np.testing.assert_array_equal(result.saturated, result.tensions_N >= wires.usable_max_N - 1e-6)
    assert f"wires {np.flatnonzero(result.saturated).tolist()} saturate" in result.message


def test_an_unsolved_allocation_qp_raises_with_osqp_s_word(monkeypatch):
    """OSQP stopped after one iteration: no allocation is returned, the error carries OSQP's status."""
    solve = osqp.OSQP.solve

    def one_iteration(self, *args, **kwargs):
        self.update_settings(max_iter=1)
        return solve(self, *args, **kwargs)

    monkeypatch.setattr(osqp.OSQP, "solve", one_iteration)
    robot = two_link_arm()
    data = robot.model.createData()
    q = np.array([0.3, -0.7])
    allocator = TensionAllocator(np.array([50.0, 50.0]), WireParams())
    with pytest.raises(AllocationError, match="OSQP status 'maximum iterations reached'") as error:
        allocator.allocate(vertical_wire_matrix(robot, data, q), arm_gravity_torque(robot, data, q, G))
    assert error.value.solver_status == "maximum iterations reached"


@pytest.mark.parametrize(("n_matrix", "gravity", "text"), [
    (np.eye(2), np.array([np.nan, 1.0]), "must be finite"),
    (np.eye(3), np.ones(3), r"expected \(n_joints, 2\)"),
    (np.eye(2), np.ones(3), r"gravity_torque_Nm \(3,\)"),
])
def test_allocation_refuses_bad_inputs_naming_them(n_matrix, gravity, text):
    with pytest.raises(ValueError, match=text):
        TensionAllocator(np.array([50.0, 50.0]), WireParams()).allocate(n_matrix, gravity)


def test_tension_servo_rings_at_its_natural_frequency():
    loop = TensionLoopParams(damping_ratio=0.05, pulley_friction_N=0.0)
    state = np.array([[1.0, 0.0]])
    dt, steps = 1e-4, 20000
    history = []
    for _ in range(steps):
        state = state + dt * tension_loop_derivative(loop, state, np.zeros(1))
        history.append(state[0, 0])
    crossings = np.flatnonzero(np.diff(np.sign(history)) != 0)
    period = 2 * np.mean(np.diff(crossings)) * dt
    damped = loop.natural_frequency_hz * np.sqrt(1 - loop.damping_ratio**2)
    assert 1.0 / period == pytest.approx(damped, rel=0.01)


def test_gimbal_positions_of_the_outstretched_arm():
    robot = single_arm()
    points = gimbal_positions(robot, robot.model.createData(), robot.neutral())
    np.testing.assert_allclose(points, [[0.95, 0.3, 1.0], [1.45, 0.3, 1.0]], atol=1e-12)
