"""What a scenario resolves to before anything is solved: the :class:`Setup`.

A Setup holds the robot, the rig, the suspension arms that serve its wires, the
resolved targets and the nominal gravity-cancelling tensions, each computed once
here.  The OCP is built from it, and the rig schedules, the verification, the
retimer and the run writer read it; none of them needs the OCP.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields, replace

import numpy as np

from dynamics.geometry import CollisionModel, collision_model
from dynamics.params import RigParams
from dynamics.robot import RobotModel
from dynamics.simulate import RigValues, TensionLoops
from dynamics.suspension import SuspensionArm
from dynamics.testbed import suspension_for
from dynamics.wires import constant_tensions
from planner.plan import Plan
from planner.problem import FINE_STEP_S, ResolvedTargets, Scenario, check_clear, resolve_targets


@dataclass(frozen=True)
class Setup:
    """Everything a scenario needs before solving.

    - scenario: the checked scenario; robot: its Pinocchio model; rig: the rig's parameters
      (every wire's tension servo as ``[rig]``; each wire's own is in :attr:`rig_values`).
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

    @property
    def rig_values(self) -> RigValues:
        """The rig's run-time values (what compensation and verification simulate): every wire's
        tension servo, ``rig``'s with the wire's own ``[rig.per_wire]`` keys, every suspension arm
        as ``rig``'s."""
        values = RigValues.of_rig(self.rig, len(self.robot.gimbal_frames), len(self.arms))
        return replace(values, loops=wire_loops(self.rig, self.scenario.wire_loops, self.robot.gimbal_frames))


def wire_loops(rig: RigParams, per_wire: Mapping[str, Mapping[str, float]], wires: Sequence[str]) -> TensionLoops:
    """The tension servos of ``wires`` (each field (nw,)): ``rig``'s, with each wire's own tension-servo
    keys ``per_wire`` (a scenario's ``[rig.per_wire]``)."""
    loops = [TensionLoops.of_params(replace(rig.tension_loop, **per_wire.get(wire, {})), 1) for wire in wires]
    return TensionLoops(**{f.name: np.concatenate([getattr(loop, f.name) for loop in loops])
                           for f in fields(TensionLoops)})


def make_setup(scenario: Scenario) -> Setup:
    """Build the models and resolve the targets (raises ScenarioError on unreachable ones and on
    postures of the scenario's own closer than the clearance)."""
    robot = scenario.robot_model()
    rig = scenario.rig_params()
    targets = resolve_targets(scenario, robot)
    arms = suspension_for(robot, rig)
    collision = collision_model(robot, arms, rig)
    check_clear(scenario, robot, arms, collision, targets)
    return Setup(scenario=scenario, robot=robot, rig=rig, arms=arms, targets=targets,
                 nominal_tensions_N=constant_tensions(robot, rig.gravity_m_s2).tensions_N, collision=collision)


def fine_times(plan: Plan) -> np.ndarray:
    """The 1 ms grid over the plan, s."""
    steps = int(round(plan.duration_s / FINE_STEP_S))
    return np.arange(steps + 1) * (plan.duration_s / steps)
