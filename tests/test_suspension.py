"""Suspension arms: closed-form FK/IK against the Pinocchio model and the paper, reach errors,
the CasADi IK, and inverse dynamics against independent physics."""

from __future__ import annotations

import math
from typing import Any

import casadi
import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dynamics.errors import SuspensionReachError
from dynamics.params import RigParams, SuspensionArmParams, SuspensionMount
from dynamics.suspension import SuspensionArm, suspension_arms

POINT_TOL_M = 1e-12
JOINT_TOL = 1e-10
MODEL_TOL_M = 1e-12
DYNAMICS_TOL = 1e-9
SYMBOLIC_TOL = 1e-12

RIG = RigParams()
DEFAULT_ARMS = suspension_arms(RIG)
# Every geometry constant non-zero and an odd mount, so that no term of Eqs. 15-26 hides.
ODD_PARAMS = SuspensionArmParams(c_s1_m=0.07, c_sl2_m=-0.04, c_sl3_m=0.06, c_sl4_m=0.03,
                                 c_sl5_m=0.08, delta_l_m=0.12)
ODD_ARM = SuspensionArm(ODD_PARAMS, SuspensionMount(0.3, -0.2, 0.7), 2.2, "right")
ARMS = {"left": DEFAULT_ARMS["left"], "right": DEFAULT_ARMS["right"], "odd": ODD_ARM}


def joints_in_range(arm: SuspensionArm, unit: np.ndarray) -> np.ndarray:
    """Joint vector from fractions in [0, 1] of each joint's range."""
    lo, hi = np.array(arm.params.lower), np.array(arm.params.upper)
    return lo + unit * (hi - lo)


def random_q(arm: SuspensionArm, rng: np.random.Generator) -> np.ndarray:
    return joints_in_range(arm, rng.uniform(size=4))


fractions = st.lists(st.floats(0.0, 1.0), min_size=4, max_size=4).map(np.array)


@settings(max_examples=150, deadline=None)
@given(arm_key=st.sampled_from(sorted(ARMS)), unit=fractions)
def test_ik_inverts_fk_over_the_joint_ranges(arm_key: str, unit: np.ndarray) -> None:
    arm = ARMS[arm_key]
    q = joints_in_range(arm, unit)
    points = arm.forward_kinematics(q)
    q_back = arm.inverse_kinematics(points)
    np.testing.assert_allclose(q_back, q, rtol=0, atol=JOINT_TOL)
    np.testing.assert_allclose(arm.forward_kinematics(q_back), points, rtol=0, atol=POINT_TOL_M)


@pytest.mark.parametrize("arm_key", sorted(ARMS))
def test_closed_form_fk_equals_pinocchio_frames(arm_key: str) -> None:
    arm = ARMS[arm_key]
    data = arm.model.createData()
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = random_q(arm, rng)
        pin.framesForwardKinematics(arm.model, data, q)
        frames = [data.oMf[arm.model.getFrameId(n)].translation for n in arm.frame_names]
        np.testing.assert_allclose(arm.forward_kinematics(q), np.array(frames), rtol=0,
                                   atol=MODEL_TOL_M)


def test_point_1_follows_paper_eq_15_in_sigma_s() -> None:
    """With an identity mount Σs (Y, Z) is W (x, y), so FK must read Eq. 15 literally."""
    arm = SuspensionArm(ODD_PARAMS, SuspensionMount(0.0, 0.0, 0.0), 2.0, "left")
    p = ODD_PARAMS
    phi, d = 0.7, 0.9
    expected = (-p.c_sl2_m - d * math.sin(phi) - p.c_sl3_m * math.cos(phi),
                p.c_s1_m + d * math.cos(phi) - p.c_sl3_m * math.sin(phi))
    point_1 = arm.forward_kinematics(np.array([phi, d, 0.2, 0.5]))[0, :2]
    np.testing.assert_allclose(point_1, expected, rtol=0, atol=POINT_TOL_M)


def test_atan2_ik_equals_paper_eq_16_where_defined() -> None:
    arm = SuspensionArm(ODD_PARAMS, SuspensionMount(0.0, 0.0, 0.0), 2.0, "left")
    p = ODD_PARAMS
    for phi in np.linspace(-1.2, 1.2, 7):
        q = np.array([phi, 0.8, 0.0, 0.5])
        y1, z1 = arm.forward_kinematics(q)[0, :2] - (-p.c_sl2_m, p.c_s1_m)
        r = math.hypot(y1, z1)
        eq16 = math.asin(-p.c_sl3_m / r) - math.asin(y1 / r)
        assert abs(arm.inverse_kinematics(arm.forward_kinematics(q))[0] - eq16) < JOINT_TOL


def test_default_mount_points_the_arm_along_world_x() -> None:
    arm = DEFAULT_ARMS["left"]
    o1 = arm.origin_W
    p1, p2 = arm.forward_kinematics(np.array([0.0, 1.0, 0.0, 0.5]))
    c = arm.params
    np.testing.assert_allclose(p1 - o1, [1.0, c.c_sl3_m, 0.0], atol=POINT_TOL_M)
    np.testing.assert_allclose(p2 - o1, [1.0 + c.delta_l_m + 0.5, c.c_sl5_m - c.c_sl4_m, 0.0],
                               atol=POINT_TOL_M)
    assert p1[2] == RIG.suspension_height_m


def test_default_rig_reaches_above_home_like_gimbals() -> None:
    for sign, name in ((1.0, "left"), (-1.0, "right")):
        arm = DEFAULT_ARMS[name]
        for dx3, dx5, dy in ((0.0, 0.0, 0.0), (-0.15, 0.1, 0.1), (0.1, -0.2, -0.1)):
            targets = np.array([[0.95 + dx3, sign * 0.3 + dy, 1.0],
                                [1.45 + dx5, sign * 0.3 + dy, 1.0]])
            reached = arm.forward_kinematics(arm.inverse_kinematics(targets))
            np.testing.assert_allclose(reached[:, :2], targets[:, :2], atol=POINT_TOL_M)


def test_point_inside_the_offset_circle_names_the_point_and_excess() -> None:
    arm = DEFAULT_ARMS["left"]
    c3 = arm.params.c_sl3_m
    o1 = arm.origin_W
    inside = np.array([o1 + [0.01, 0.0, 0.0], [1.45, 0.3, 1.0]])
    with pytest.raises(SuspensionReachError) as info:
        arm.inverse_kinematics(inside)
    err = info.value
    assert (err.arm, err.point, err.joint) == ("left", 1, "left/phi_L1")
    assert err.excess == pytest.approx(c3 - 0.01)
    assert err.sample is None
    assert "suspension point 1" in str(err) and f"{c3 - 0.01:.4g} m inside" in str(err)


def test_point_2_inside_its_offset_circle_names_point_2() -> None:
    arm = ODD_ARM
    q = np.array([0.4, 0.9, 0.3, 0.5])
    p1, _ = arm.forward_kinematics(q)
    data = arm.model.createData()
    pin.forwardKinematics(arm.model, data, q)
    o2 = data.oMi[3].translation
    with pytest.raises(SuspensionReachError) as info:
        arm.inverse_kinematics(np.array([p1, o2 + [0.02, 0.0, 0.0]]))
    err = info.value
    assert (err.point, err.joint) == (2, "right/phi_L2")
    assert err.excess == pytest.approx(arm.params.c_sl5_m - 0.02)
    assert "suspension point 2" in str(err)


def test_target_beyond_a_joint_range_names_the_joint_and_excess() -> None:
    arm = DEFAULT_ARMS["left"]
    c = arm.params
    far = np.array([[2.0, 0.3 - c.c_sl3_m, 1.0], [2.6, 0.3, 1.0]])
    with pytest.raises(SuspensionReachError) as info:
        arm.inverse_kinematics(far)
    err = info.value
    assert (err.joint, err.point, err.bound) == ("left/d_sL1", 1, c.upper[1])
    assert err.excess == pytest.approx(2.0 - c.upper[1])
    assert "joint left/d_sL1" in str(err) and "outside its range [0.1, 1.6] m" in str(err)
    behind = np.array([[-0.9, 0.3, 1.0], [-1.4, 0.3, 1.0]])
    with pytest.raises(SuspensionReachError, match="joint left/phi_L1 = .* rad"):
        arm.inverse_kinematics(behind)


def test_series_ik_matches_pointwise_and_names_the_failing_sample() -> None:
    arm = ODD_ARM
    rng = np.random.default_rng(2)
    qs = np.array([random_q(arm, rng) for _ in range(6)])
    points = np.array([arm.forward_kinematics(q) for q in qs])
    np.testing.assert_allclose(arm.inverse_kinematics_series(points), qs, atol=JOINT_TOL)
    points[4, 0, :2] = arm.origin_W[:2]
    with pytest.raises(SuspensionReachError, match=r"^sample 4: .*suspension point 1") as info:
        arm.inverse_kinematics_series(points)
    assert info.value.sample == 4


@pytest.mark.parametrize("symbol", [casadi.SX, casadi.MX])
def test_symbolic_ik_equals_numeric_ik(symbol: Any) -> None:
    arm = ODD_ARM
    p1, p2 = symbol.sym("p1", 2), symbol.sym("p2", 2)
    ik = casadi.Function("ik", [p1, p2], [arm.inverse_kinematics_symbolic(p1, p2)])
    rng = np.random.default_rng(3)
    for _ in range(10):
        points = arm.forward_kinematics(random_q(arm, rng))
        symbolic = np.array(ik(points[0, :2], points[1, :2])).ravel()
        np.testing.assert_allclose(symbolic, arm.inverse_kinematics(points), rtol=0,
                                   atol=SYMBOLIC_TOL)


def test_model_carries_the_joint_limits_and_gravity() -> None:
    arm = DEFAULT_ARMS["right"]
    c = arm.params
    np.testing.assert_array_equal(arm.model.lowerPositionLimit, c.lower)
    np.testing.assert_array_equal(arm.model.upperPositionLimit, c.upper)
    np.testing.assert_array_equal(arm.model.velocityLimit, c.speed_limits)
    np.testing.assert_array_equal(arm.model.effortLimit, c.force_limits)
    np.testing.assert_allclose(arm.model.gravity.linear, [0.0, 0.0, -RIG.gravity_m_s2])
    assert [arm.model.names[i] for i in range(1, 5)] == list(arm.joint_names)


def test_inverse_dynamics_is_mass_matrix_plus_coriolis() -> None:
    arm = ODD_ARM
    data = arm.model.createData()
    rng = np.random.default_rng(4)
    for _ in range(10):
        q, v, a = random_q(arm, rng), rng.normal(size=4), rng.normal(size=4)
        mass = pin.crba(arm.model, data, q)
        mass = np.triu(mass) + np.triu(mass, 1).T
        expected = mass @ a + pin.nonLinearEffects(arm.model, data, q, v)
        np.testing.assert_allclose(arm.inverse_dynamics(q, v, a), expected, atol=DYNAMICS_TOL)


def test_first_prismatic_joint_moves_carriage_1_beam_2_and_carriage_2() -> None:
    arm = ODD_ARM
    m = arm.params.beam_masses_kg
    q = np.array([0.3, 0.7, -0.8, 0.4])
    tau = arm.inverse_dynamics(q, np.zeros(4), np.array([0.0, 1.0, 0.0, 0.0]))
    assert tau[1] == pytest.approx(m[1] + m[2] + m[3], rel=1e-12)


def test_spinning_arm_needs_centripetal_force_on_d_sL1() -> None:
    """φ_L1 turning at ω, all else still: d_sL1 must pull inward ω²·Σ m·(com along e)."""
    arm = DEFAULT_ARMS["left"]
    c = arm.params
    m = c.beam_masses_kg
    omega, d1, d2 = 1.3, 0.8, 0.5
    tau = arm.inverse_dynamics(np.array([0.4, d1, 0.0, d2]), np.array([omega, 0.0, 0.0, 0.0]),
                               np.zeros(4))
    along_e = (m[1] * d1 + m[2] * (d1 + c.delta_l_m + c.beam_lengths_m[1] / 2)
               + m[3] * (d1 + c.delta_l_m + d2))
    assert tau[1] == pytest.approx(-omega**2 * along_e, rel=1e-12)


def test_vertical_wire_forces_load_no_actuator() -> None:
    arm = ODD_ARM
    rng = np.random.default_rng(5)
    wires = np.array([[0.0, 0.0, -120.0], [0.0, 0.0, -80.0]])
    for _ in range(5):
        tau = arm.inverse_dynamics(random_q(arm, rng), np.zeros(4), np.zeros(4), wires)
        np.testing.assert_allclose(tau, 0.0, atol=DYNAMICS_TOL)


def test_wire_force_along_first_prismatic_axis_needs_minus_f_on_d_sL1() -> None:
    """Statics: a load F·e at point 1 is held by the d_sL1 actuator force -F and the φ_L1
    torque -(p1 - o1) × F·e about +z = +C_sL3·F (the offset n is a quarter turn ccw from e)."""
    arm = ODD_ARM
    q = np.array([0.5, 0.9, 0.4, 0.6])
    force_n = 30.0
    heading = arm.mount.yaw_rad + q[0]
    e_W = np.array([-math.sin(heading), math.cos(heading), 0.0])
    wires = np.array([force_n * e_W, np.zeros(3)])
    tau = arm.inverse_dynamics(q, np.zeros(4), np.zeros(4), wires)
    np.testing.assert_allclose(tau, [arm.params.c_sl3_m * force_n, -force_n, 0.0, 0.0],
                               atol=DYNAMICS_TOL)


def test_wire_forces_act_through_the_suspension_point_jacobians() -> None:
    arm = ODD_ARM
    data = arm.model.createData()
    rng = np.random.default_rng(6)
    q, v, a = random_q(arm, rng), rng.normal(size=4), rng.normal(size=4)
    wires = rng.normal(scale=50.0, size=(2, 3))
    pin.computeJointJacobians(arm.model, data, q)
    pin.framesForwardKinematics(arm.model, data, q)
    generalized = sum(pin.getFrameJacobian(arm.model, data, arm.model.getFrameId(name),
                                           pin.LOCAL_WORLD_ALIGNED)[:3].T @ f
                      for name, f in zip(arm.frame_names, wires))
    np.testing.assert_allclose(arm.inverse_dynamics(q, v, a, wires),
                               arm.inverse_dynamics(q, v, a) - generalized, atol=DYNAMICS_TOL)


def test_check_limits_reports_worst_ratios() -> None:
    arm = DEFAULT_ARMS["left"]
    c = arm.params
    q = np.array([[0.0, 0.85, 0.0, 0.65], [c.upper[0], 0.85, 0.0, 0.65]])
    v = np.array([[0.0, 0.0, 0.0, 0.0], [-2.0 * c.speed_limits[0], 0.0, 0.0, 0.0]])
    a = np.zeros((2, 4))
    force = np.array([[0.0, 0.5 * c.force_limits[1], 0.0, 0.0], np.zeros(4)])
    ratios = arm.check_limits(q, v, a, force)
    assert ratios["left/phi_L1/range"] == pytest.approx(1.0)
    assert ratios["left/d_sL1/range"] == pytest.approx(0.0, abs=1e-12)
    assert ratios["left/phi_L1/speed"] == pytest.approx(2.0)
    assert ratios["left/d_sL1/force"] == pytest.approx(0.5)
    assert ratios["left/d_sL2/acceleration"] == 0.0
    assert len(ratios) == 16
