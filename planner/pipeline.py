"""From a scenario's :class:`~planner.setup.Setup` to its built OCP.

Data flows one way: scenario → Setup → OCP → Plan → rig schedule
(:func:`planner.rig.plan_rig_schedule`) → verification by simulation
(:mod:`planner.verify`) → result folder (:mod:`planner.run`).
"""

from __future__ import annotations

import numpy as np

from planner.ocp import OCP, ConstantAccelerationCollocation, Goal, OCPSettings
from planner.problem import Scenario, robot_arms
from planner.setup import Setup, fine_times, make_setup

__all__ = ["build_ocp", "fine_times", "goal_of", "make_setup", "ocp_settings"]


def _grid(scenario: Scenario, knots: int | None) -> int:
    """``knots`` if given, else the scenario's; a scenario with ``knots = "auto"`` has none to give
    (:func:`planner.knots.auto_knots` chooses) and raises ValueError."""
    grid = scenario.knots if knots is None else knots
    if not isinstance(grid, int):
        raise ValueError(f"scenario {scenario.name} has knots = {grid!r}: give the number of knots, or plan it with "
                         "planner.knots.auto_knots")
    return grid


def ocp_settings(scenario: Scenario, knots: int | None = None) -> OCPSettings:
    """The OCP's horizon and weights from the scenario (its limits come from the limits table), on
    ``knots`` intervals (default the scenario's; required where its knots are "auto")."""
    weights = scenario.weights
    return OCPSettings(duration_s=scenario.duration_s, knots=_grid(scenario, knots), weight_effort=weights.effort,
                       weight_base_attitude=weights.base_attitude, weight_smoothness=weights.smoothness)


def goal_of(setup: Setup, knots: int | None = None) -> Goal:
    """End conditions: joint goals as joint equalities, position goals at the end effectors,
    waypoints at evenly spaced knots of ``knots`` intervals (default the scenario's; required
    where its knots are "auto")."""
    scenario, robot = setup.scenario, setup.robot
    knots = _grid(scenario, knots)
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
    waypoints = tuple((int(round((i + 1) * knots / (count + 1))), q[robot.arm_q_indices])
                      for i, q in enumerate(setup.targets.waypoints_q))
    return Goal(joints=joints, positions=positions, waypoints=waypoints)


def build_ocp(setup: Setup, settings: OCPSettings | None = None) -> OCP:
    """The scenario's OCP, built (not solved); ``settings`` default to :func:`ocp_settings` (a scenario
    with knots "auto" needs them)."""
    settings = ocp_settings(setup.scenario) if settings is None else settings
    return OCP(ConstantAccelerationCollocation(setup, settings, goal_of(setup, settings.knots), setup.targets.goal_q))
