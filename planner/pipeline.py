"""From a scenario to a verified plan: set-up, OCP, rig schedules, verification.

Data flows one way: scenario → :class:`Setup` → OCP → Plan → rig schedule →
verification by simulation.  :mod:`planner.run` writes the result folder.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dynamics.params import RigParams
from dynamics.robot import RobotModel
from dynamics.suspension import SuspensionArm
from dynamics.testbed import suspension_for
from dynamics.wires import constant_tensions
from planner.ocp import OCP, ConstantAccelerationCollocation, Goal, OCPSettings
from planner.plan import Plan
from planner.problem import ResolvedTargets, Scenario, resolve_targets, robot_arms
from planner.rig import RigSchedule, rig_schedule
from planner.trajectory import sample_plan

FINE_STEP_S = 1e-3
"""Verification grid and simulation step, s."""


@dataclass(frozen=True)
class Setup:
    """Everything a scenario needs before solving: robot, rig, suspension arms, targets."""

    scenario: Scenario
    robot: RobotModel
    rig: RigParams
    arms: tuple[SuspensionArm, ...]
    targets: ResolvedTargets
    nominal_tensions_N: np.ndarray


def make_setup(scenario: Scenario) -> Setup:
    """Build the models and resolve the targets (raises ScenarioError on unreachable ones)."""
    robot = scenario.robot_model()
    rig = scenario.rig_params()
    targets = resolve_targets(scenario, robot)
    return Setup(scenario=scenario, robot=robot, rig=rig, arms=suspension_for(robot, rig), targets=targets,
                 nominal_tensions_N=constant_tensions(robot, rig.gravity_m_s2).tensions_N)


def ocp_settings(scenario: Scenario) -> OCPSettings:
    """The OCP's limits and weights from the scenario."""
    limits, weights = scenario.limits, scenario.weights
    return OCPSettings(duration_s=scenario.duration_s, knots=scenario.knots, torque_scale=limits.torque_scale,
                       speed_scale=limits.speed_scale, gravity_margin_Nm=limits.gravity_margin_Nm,
                       inclination_rad=limits.inclination_rad, weight_effort=weights.effort,
                       weight_base_attitude=weights.base_attitude, weight_smoothness=weights.smoothness)


def goal_of(setup: Setup) -> Goal:
    """End conditions: joint goals as joint equalities, position goals at the end effectors,
    waypoints at evenly spaced knots."""
    scenario, robot = setup.scenario, setup.robot
    names = list(robot.arm_joint_names)
    joints: dict[int, float] = {}
    positions: dict[str, np.ndarray] = {}
    goal_arm = setup.targets.goal_q[robot.arm_q_indices]
    for arm in robot_arms(robot):
        goal = scenario.goal.get(arm.name)
        if goal is not None and goal.position_m is not None:
            positions[arm.ee_frame] = np.asarray(goal.position_m, dtype=float)
        else:
            for joint in arm.joint_names:
                index = names.index(joint)
                joints[index] = float(goal_arm[index])
    count = len(setup.targets.waypoints_q)
    waypoints = tuple((int(round((i + 1) * scenario.knots / (count + 1))), q[robot.arm_q_indices])
                      for i, q in enumerate(setup.targets.waypoints_q))
    return Goal(joints=joints, positions=positions, waypoints=waypoints)


def build_ocp(setup: Setup) -> OCP:
    """The scenario's OCP, built (not solved)."""
    return ConstantAccelerationCollocation().build(setup.robot, setup.arms, setup.rig, ocp_settings(setup.scenario),
                                                   setup.targets.start_q, goal_of(setup), setup.targets.goal_q)


def fine_times(plan: Plan) -> np.ndarray:
    """The 1 ms grid over the plan, s."""
    steps = int(round(plan.duration_s / FINE_STEP_S))
    return np.arange(steps + 1) * (plan.duration_s / steps)


def plan_rig_schedule(setup: Setup, plan: Plan) -> RigSchedule:
    """Rig schedule on the 1 ms grid (subsample with ``every(10)`` for the 10 ms controllers)."""
    samples = sample_plan(plan, setup.robot, fine_times(plan))
    return rig_schedule(samples, setup.robot, setup.arms, setup.rig, setup.nominal_tensions_N)
