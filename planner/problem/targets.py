"""Resolving a scenario's targets: full configurations, the IK of position goals, and
whether the rig's suspension arms can follow the gimbals there.

Errors are :class:`~planner.errors.UnreachableTargetError`, naming the scenario's
file (``"--set"`` for an overridden key), the key of the target, its value and
why it cannot be reached; :func:`check_clear` refuses (``ScenarioError``) a posture the
user gave (the start, a waypoint, joint goals) that puts two bodies closer than the
clearance, which no plan could then keep.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import NoReturn

import numpy as np
import pinocchio as pin

from dynamics.collision import CollisionScene
from dynamics.errors import SuspensionReachError
from dynamics.geometry import CollisionModel, point_distance
from dynamics.robot import RobotModel
from dynamics.suspension import SuspensionArm
from dynamics.testbed import suspension_for
from dynamics.wires import gimbal_positions
from planner.ik import POSITION_TOLERANCE_M, solve_position_ik
from planner.problem.read import override_keys
from planner.problem.scenario import ArmGoal, RobotArm, Scenario, robot_arms
from planner.problem.validate import Context


@dataclass(frozen=True)
class ResolvedTargets:
    """Start, goal and waypoints as full Pinocchio configurations (free-flyer base at identity).

    - start_q, goal_q: shape (nq,).
    - waypoints_q: the configurations (nq,) to pass through before the goal;
      with m of them, waypoint k (from 0) is at t = (k + 1)/(m + 1)·T.
    """

    start_q: np.ndarray
    goal_q: np.ndarray
    waypoints_q: tuple[np.ndarray, ...]


def _context_of(scenario: Scenario) -> Context:
    file = str(scenario.source) if scenario.source is not None else scenario.name
    folder = scenario.source.parent if scenario.source is not None else Path.cwd()
    return Context(file, folder, override_keys(scenario.overrides))


def _arm_reach(robot: RobotModel, arm: RobotArm, q: np.ndarray) -> tuple[str, np.ndarray, float]:
    """First joint of the arm, its position in W (m) at q, and the arm's length from it to the ee (m)."""
    model = robot.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    frame = model.frames[robot.frame_id(arm.ee_frame)]
    first = model.getJointId(arm.joint_names[0])
    chain = [j for j in model.supports[frame.parentJoint] if j > first]
    length = sum(np.linalg.norm(model.jointPlacements[j].translation) for j in chain)
    length += np.linalg.norm(frame.placement.translation)
    return arm.joint_names[0], data.oMi[first].translation.copy(), float(length)


def _solve_goal(ctx: Context, robot: RobotModel, arm: RobotArm, goal: ArmGoal, q: np.ndarray) -> np.ndarray:
    """q with the arm at its goal: joints as given or the IK of the position target."""
    if goal.position_m is None:
        q = q.copy()
        q[[robot.model.joints[robot.model.getJointId(n)].idx_q for n in arm.joint_names]] = goal.joints_rad
        return q
    result = solve_position_ik(robot, arm.ee_frame, goal.position_m, q, arm.joint_names)
    if not result.success:
        joint, shoulder, reach = _arm_reach(robot, arm, q)
        distance = float(np.linalg.norm(np.array(goal.position_m) - shoulder))
        ctx.unreachable(f"goal.{arm.name}.position", list(goal.position_m),
                        f"unreachable: the IK leaves the end effector {result.residual_m:.4g} m from the "
                        f"target (allowed {POSITION_TOLERANCE_M:g} m); the target is {distance:.3f} m "
                        f"from {joint} at W ({shoulder[0]:.3f}, {shoulder[1]:.3f}, {shoulder[2]:.3f}) m, "
                        f"the arm reaches at most {reach:.3f} m from there within its joint ranges",
                        result.residual_m)
    return result.q


def _check_followable(ctx: Context, scenario: Scenario, robot: RobotModel, q: np.ndarray,
                      keys: Mapping[str, tuple[str, object]]) -> None:
    """Raise UnreachableTargetError if a suspension arm cannot follow the gimbals at q.

    ``keys``: robot arm name -> (key, value) to blame for that arm.
    """
    failed = _unfollowable(robot, suspension_for(robot, scenario.rig_params()), q)
    if failed is not None:
        key, value = keys[failed[0]]
        ctx.unreachable(key, value, f"the suspension arm cannot follow the gimbals: {failed[1]}")


def _unfollowable(robot: RobotModel, arms: Sequence[SuspensionArm], q: np.ndarray
                  ) -> tuple[str, SuspensionReachError] | None:
    """The robot arm whose gimbals at ``q`` (nq,) the first suspension arm of ``arms`` cannot follow,
    with why; None where every one can."""
    gimbals = gimbal_positions(robot, robot.model.createData(), q)
    arm_of_frame = {g: arm.name for arm in robot_arms(robot) for g in arm.gimbal_frames}
    for i, suspension in enumerate(arms):
        try:
            suspension.inverse_kinematics(gimbals[2 * i: 2 * i + 2])
        except SuspensionReachError as error:
            return arm_of_frame[robot.gimbal_frames[2 * i]], error
    return None


def _goal_keys(scenario: Scenario) -> dict[str, tuple[str, object]]:
    """Robot arm name -> (key, value) of its goal, to blame for a suspension failure."""
    return {arm: ((f"goal.{arm}.position", list(goal.position_m)) if goal.position_m is not None
                  else (f"goal.{arm}.joints", list(goal.joints_rad or ())))
            for arm, goal in scenario.goal.items()}


def resolve_targets(scenario: Scenario, robot: RobotModel | None = None) -> ResolvedTargets:
    """Full configurations of the start, the goal (IK for position targets) and the waypoints.

    ``robot``: the scenario's model if already built (``scenario.robot_model()`` otherwise).
    Raises UnreachableTargetError for a position no IK reaches within
    POSITION_TOLERANCE_M and for a configuration whose gimbals a suspension arm
    cannot follow.
    """
    robot = scenario.robot_model() if robot is None else robot
    ctx = _context_of(scenario)
    arms = robot_arms(robot)
    if [a.name for a in arms] != list(scenario.start):
        ctx.fail("robot", scenario.robot, f"the model's arms {[a.name for a in arms]} differ from the "
                 f"scenario's {list(scenario.start)}")
    start_q = robot.configuration([x for arm in arms for x in scenario.start[arm.name]])
    _check_followable(ctx, scenario, robot, start_q,
                      {a.name: (f"start.{a.name}", list(scenario.start[a.name])) for a in arms})
    if scenario.waypoints:
        configurations = []
        for i, waypoint in enumerate(scenario.waypoints):
            q = robot.configuration(waypoint)
            blame = {a.name: (f"waypoints[{i}]", list(waypoint)) for a in arms}
            _check_followable(ctx, scenario, robot, q, blame)
            configurations.append(q)
        return ResolvedTargets(start_q, configurations[-1], tuple(configurations[:-1]))
    goal_q = start_q
    for arm in arms:
        goal_q = _solve_goal(ctx, robot, arm, scenario.goal[arm.name], goal_q)
    _check_followable(ctx, scenario, robot, goal_q, _goal_keys(scenario))
    return ResolvedTargets(start_q, goal_q, ())


def refuse_guess_path(scenario: Scenario, robot: RobotModel, arms: tuple[SuspensionArm, ...], q: np.ndarray,
                      share: float) -> NoReturn:
    """Raise UnreachableTargetError for the goal (the last waypoint) whose straight joint-space
    motion from the start passes the posture ``q`` (nq,), ``share`` (0..1) of the way, where a
    suspension arm cannot follow the gimbals: the OCP's initial guess has no value there."""
    ctx = _context_of(scenario)
    keys = ({a.name: (f"waypoints[{len(scenario.waypoints) - 1}]", list(scenario.waypoints[-1]))
             for a in robot_arms(robot)} if scenario.waypoints else _goal_keys(scenario))
    failed = _unfollowable(robot, arms, q)
    why, (key, value) = (("the suspension kinematics have no value there", next(iter(keys.values())))
                         if failed is None else (str(failed[1]), keys[failed[0]]))
    ctx.unreachable(key, value, f"the straight joint-space motion from the start to this goal's posture (the "
                    f"planner's initial guess) passes {share:.0%} of the way a posture the suspension arms cannot "
                    f"follow ({why}): allowed only goals whose straight motion from the start they can follow; "
                    f"route the motion with waypoints")


def check_clear(scenario: Scenario, robot: RobotModel, arms: tuple[SuspensionArm, ...], collision: CollisionModel,
                targets: ResolvedTargets) -> None:
    """Raise ScenarioError where a posture the scenario gives itself (the start, a waypoint, the
    goal where every arm's goal is joints) puts a pair of the collision families closer than
    ``limits.clearance_m`` (exact distances, the suspension arms at the IK of the gimbals)."""
    postures: list[tuple[str, object, np.ndarray]] = [("start", dict(scenario.start), targets.start_q)]
    if scenario.waypoints:
        postures += [(f"waypoints[{i}]", list(w), q) for i, (w, q) in
                     enumerate(zip(scenario.waypoints, list(targets.waypoints_q) + [targets.goal_q]))]
    elif all(goal.position_m is None for goal in scenario.goal.values()):
        postures.append(("goal", {arm: list(goal.joints_rad or ()) for arm, goal in scenario.goal.items()},
                         targets.goal_q))
    if not any(collision.families.values()):
        return
    if not scenario.waypoints:
        _check_targets_off_base(scenario, robot, collision, targets)
    scene = CollisionScene(robot, arms, scenario.rig_params(), collision)
    clearance = scenario.limits.clearance_m
    ctx = _context_of(scenario)
    for key, value, q in postures:
        gimbals = gimbal_positions(robot, robot.model.createData(), q)
        sigma = np.hstack([arm.inverse_kinematics(gimbals[2 * i:2 * i + 2]) for i, arm in enumerate(arms)])
        for family, (distances, labels) in scene.distances(q[None], sigma[None]).items():
            if distances.size and float(distances.min()) < clearance:
                j = int(np.argmin(distances[0]))
                ctx.fail(key, value, f"this posture puts {labels[j]} {float(distances[0, j]):.4g} m apart "
                         f"({family}): allowed only postures that keep every pair at least the clearance "
                         f"limits.clearance_m = {clearance:g} m apart")


def _end_effector_ball(robot: RobotModel, collision: CollisionModel, frame: str, postures: tuple[np.ndarray, ...]
                       ) -> tuple[str, float] | None:
    """The body that carries the end effector ``frame`` (the nearest with exact shapes at or above
    its joint) and the radius (m) of the largest ball around the end effector its shapes hold, or
    None where there is none or where the end effector moves on that body between ``postures``."""
    model = robot.model
    joint = model.frames[robot.frame_id(frame)].parentJoint
    while joint > 0 and not any(b.joint == joint for b in collision.links):
        joint = model.parents[joint]
    body = next((b for b in collision.links if b.joint == joint and joint > 0), None)
    if body is None or not body.exact:
        return None
    local = []
    for q in postures:
        data = model.createData()
        pin.framesForwardKinematics(model, data, q)
        local.append(data.oMf[robot.frame_id(body.name)].actInv(data.oMf[robot.frame_id(frame)].translation))
    if np.ptp(np.array(local), axis=0).max() > 1e-9:
        return None
    ball = max(-point_distance(shape, local[0]) for shape in body.shapes)
    return (body.name, ball) if ball > 0.0 else None


def _check_targets_off_base(scenario: Scenario, robot: RobotModel, collision: CollisionModel,
                            targets: ResolvedTargets) -> None:
    """Raise ScenarioError for a position target that puts the end effector's own body (the ball
    around the end effector that it holds) closer to a body on the base (at its start pose, exact
    shapes only) than ``limits.clearance_m``: every posture reaching it breaks that pair's limit."""
    model, data = robot.model, robot.model.createData()
    pin.framesForwardKinematics(model, data, targets.start_q)
    root = 1 if robot.floating else 0
    paired = {frozenset((pair.first, pair.second)) for pairs in collision.families.values() for pair in pairs}
    clearance, ctx = scenario.limits.clearance_m, _context_of(scenario)
    for arm in robot_arms(robot):
        goal = scenario.goal.get(arm.name)
        carried = _end_effector_ball(robot, collision, arm.ee_frame, (targets.start_q, targets.goal_q))
        if goal is None or goal.position_m is None or carried is None:
            continue
        body, ball = carried
        for other in collision.links:
            if other.joint > root or not other.exact or frozenset((body, other.name)) not in paired:
                continue
            local = data.oMf[robot.frame_id(other.name)].actInv(np.asarray(goal.position_m, dtype=float))
            gap = min(point_distance(shape, local) for shape in other.shapes) - ball
            if gap < clearance:
                where = "inside" if gap + ball < 0.0 else f"{gap:.4g} m from"
                ctx.fail(f"goal.{arm.name}.position", list(goal.position_m),
                         f"the end effector's body {body} (at least {ball:.3g} m around the end effector) "
                         f"would be {where} {other.name} (at its start pose) there: allowed only targets that "
                         f"keep it at least limits.clearance_m = {clearance:g} m from {other.name}")
