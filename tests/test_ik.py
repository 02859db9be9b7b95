"""The position IK (:func:`planner.ik.solve_position_ik`): it reaches what forward kinematics
made, with the posture nearest the start, keeps a start that already reaches, reaches full reach
from a straight arm, and reports what it cannot reach."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from kinematics_helpers import ee_position

from dynamics.robot import RobotModel, space_robot, two_link_arm
from planner.ik import solve_position_ik
from planner.problem import load_scenario, robot_arms

IK_POSITION_TOL_M = 1e-6
BOUND_TOL_RAD = 1e-12
START_TOL_RAD = 1e-9

SPACE_ROBOT = space_robot()
TWO_LINK = two_link_arm()
IK_CASES: dict[str, tuple[RobotModel, str, dict[str, tuple[float, ...]]]] = {
    "left": (SPACE_ROBOT, "left", load_scenario("dual-arm-reach").start),
    "right": (SPACE_ROBOT, "right", load_scenario("dual-arm-reach").start),
    "two-link": (TWO_LINK, "arm", {"arm": (0.3, 0.6)}),
}


def _start_configuration(robot: RobotModel, start: dict[str, tuple[float, ...]]) -> np.ndarray:
    return robot.configuration([x for arm in robot_arms(robot) for x in start[arm.name]])


@given(case=st.sampled_from(sorted(IK_CASES)),
       offsets=st.lists(st.floats(-0.3, 0.3), min_size=6, max_size=6))
def test_ik_reaches_targets_from_fk_of_nearby_configurations_nearest_the_start(case: str, offsets: list[float]) -> None:
    robot, arm_name, start = IK_CASES[case]
    arm = next(a for a in robot_arms(robot) if a.name == arm_name)
    model = robot.model
    idx = [model.joints[model.getJointId(n)].idx_q for n in arm.joint_names]
    lower, upper = model.lowerPositionLimit[idx], model.upperPositionLimit[idx]
    q_start = _start_configuration(robot, start)
    q_target = q_start.copy()
    q_target[idx] = np.clip(q_start[idx] + offsets[: len(idx)], lower, upper)
    target = ee_position(robot, arm.ee_frame, q_target)

    result = solve_position_ik(robot, arm.ee_frame, target, q_start, arm.joint_names)

    assert result.success and result.residual_m <= IK_POSITION_TOL_M
    np.testing.assert_allclose(ee_position(robot, arm.ee_frame, result.q), target, rtol=0,
                               atol=IK_POSITION_TOL_M)
    assert np.all(result.q[idx] >= lower - BOUND_TOL_RAD) and np.all(result.q[idx] <= upper + BOUND_TOL_RAD)
    others = np.setdiff1d(np.arange(model.nq), idx)
    np.testing.assert_array_equal(result.q[others], q_start[others])
    if len(idx) > 3:   # a redundant arm: the IK's posture is the nearest the start that reaches the target
        assert np.linalg.norm(result.q[idx] - q_start[idx]) <= np.linalg.norm(q_target[idx] - q_start[idx]) + 1e-9


def test_ik_keeps_the_start_when_it_already_reaches_the_target() -> None:
    robot, _, start = IK_CASES["left"]
    arm = robot_arms(robot)[0]
    q_start = _start_configuration(robot, start)
    result = solve_position_ik(robot, arm.ee_frame, ee_position(robot, arm.ee_frame, q_start), q_start,
                               arm.joint_names)
    np.testing.assert_allclose(result.q, q_start, rtol=0, atol=START_TOL_RAD)


@pytest.mark.parametrize("target", [[0.45, 0.3, 2.4], [0.45, 0.3, -0.4]])
def test_ik_reaches_a_target_at_full_reach_from_the_straight_arm(target: list[float]) -> None:
    """From the neutral (straight) arm the nearest-posture stage is singular at full reach: the
    least-squares stage must still bring the end effector there."""
    arm = robot_arms(SPACE_ROBOT)[0]
    result = solve_position_ik(SPACE_ROBOT, arm.ee_frame, target, SPACE_ROBOT.neutral(), arm.joint_names)
    assert result.success and result.residual_m <= 1e-5


def test_ik_reports_an_unreachable_target_without_raising() -> None:
    robot, _, start = IK_CASES["left"]
    arm = robot_arms(robot)[0]
    result = solve_position_ik(robot, arm.ee_frame, [3.0, 0.3, 1.0], _start_configuration(robot, start),
                               arm.joint_names)
    assert not result.success
    assert result.residual_m == pytest.approx(np.linalg.norm([3.0 - 0.45, 0.0, 0.0]) - 1.4, abs=1e-3)


def test_ik_rejects_an_unknown_joint() -> None:
    with pytest.raises(ValueError, match="joint 'left/J9' not in the model"):
        solve_position_ik(SPACE_ROBOT, "left/ee", [1.5, 0.3, 1.0], SPACE_ROBOT.neutral(), ["left/J9"])
