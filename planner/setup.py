"""What a scenario resolves to before anything is solved: the :class:`Setup`.

A Setup holds the robot, the rig, the suspension arms that serve its wires, the
resolved targets and the nominal gravity-cancelling tensions, each computed once
here.  The OCP is built from it, and the rig schedules, the verification, the
retimer and the run writer read it; none of them needs the OCP.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dynamics.geometry import CollisionModel, collision_model
from dynamics.params import RigParams
from dynamics.robot import RobotModel
from dynamics.suspension import SuspensionArm
from dynamics.testbed import suspension_for
from dynamics.wires import constant_tensions
from planner.plan import Plan
from planner.problem import FINE_STEP_S, ResolvedTargets, Scenario, resolve_targets


@dataclass(frozen=True)
class Setup:
    """Everything a scenario needs before solving.

    - scenario: the checked scenario; robot: its Pinocchio model; rig: the rig's parameters.
    - arms: the suspension arms, one per manipulator arm, in wire order.
    - targets: start, goal and waypoint configurations (IK solved).
    - nominal_tensions_N: the constant gravity-cancelling tension of every wire, N, shape (nw,).
    - collision: the capsule model of the robot, its wires and the suspension arms, with the
      pairs of each collision family.
    """

    scenario: Scenario
    robot: RobotModel
    rig: RigParams
    arms: tuple[SuspensionArm, ...]
    targets: ResolvedTargets
    nominal_tensions_N: np.ndarray
    collision: CollisionModel


def make_setup(scenario: Scenario) -> Setup:
    """Build the models and resolve the targets (raises ScenarioError on unreachable ones)."""
    robot = scenario.robot_model()
    rig = scenario.rig_params()
    targets = resolve_targets(scenario, robot)
    arms = suspension_for(robot, rig)
    return Setup(scenario=scenario, robot=robot, rig=rig, arms=arms, targets=targets,
                 nominal_tensions_N=constant_tensions(robot, rig.gravity_m_s2).tensions_N,
                 collision=collision_model(robot, arms, rig))


def fine_times(plan: Plan) -> np.ndarray:
    """The 1 ms grid over the plan, s."""
    steps = int(round(plan.duration_s / FINE_STEP_S))
    return np.arange(steps + 1) * (plan.duration_s / steps)
