"""The scenario's robot: a built-in name or a URDF file, and what its model must satisfy.

A user's URDF is loaded and checked before anything computes with it: each arm
joint must declare its limits in its ``<limit>`` tag and be a bounded revolute
joint with a range of at most one turn each way and positive DD torque
(``effort``) and speed (``velocity``) limits, and every body offset, mass and
inertia must lie within the test bed's size, and every joint must move some
mass.  The built-in robots pass the same checks.  :func:`highest_gimbal_m` bounds the height any gimbal can reach (the
suspension must hang above it).
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pinocchio as pin

from dynamics.robot import ARM_JOINTS, ARM_NAMES, RobotModel
from planner.problem.scenario import BUILTIN_ROBOTS, build_robot
from planner.problem.validate import Context, is_file, path_text

RIG_EXTENT_M = 10.0
"""Size of the test bed in m: the highest suspension height, and the bound of every
position coordinate (m, in W) and body offset of a scenario."""

MAX_JOINT_TURN_RAD = 2.0 * math.pi
"""Largest |position limit| in rad of an arm joint: one turn each way."""

MAX_EFFORT_NM = 1.0e4
"""Largest DD torque limit (URDF ``effort``) in N·m an arm joint may declare."""

MAX_SPEED_RAD_S = 100.0
"""Largest DD speed limit (URDF ``velocity``) in rad/s an arm joint may declare."""

MAX_BODY_MASS_KG = 1.0e4
"""Largest mass in kg of one body, and (in kg·m²) of one entry of its rotational inertia."""

SINGULAR_INERTIA_RATIO = 1e-10
"""Smallest ratio of the smallest to the largest eigenvalue of the mass matrix (at the
neutral configuration) of a usable model; the built-in robots have about 5e-6."""

REVOLUTE_JOINTS = ("JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned")
"""Pinocchio's bounded revolute joints (a URDF ``continuous`` joint is none of them)."""


def read_robot(ctx: Context, value: object) -> tuple[str, Path | None]:
    """The ``robot`` key: a built-in name, or a URDF path relative to the scenario's folder
    (to the working directory when set by ``--set``); returns the name as written and the
    resolved URDF file (None for a built-in)."""
    if isinstance(value, str) and value in BUILTIN_ROBOTS:
        return value, None
    folder = Path.cwd() if ctx.is_overridden("robot") else ctx.folder
    allowed = (f"allowed one of {', '.join(repr(r) for r in BUILTIN_ROBOTS)} or the path of a "
               f"URDF file (relative to {folder})")
    text = path_text(ctx, "robot", value, allowed)
    try:
        path = (folder / text).resolve()
    except (OSError, RuntimeError, ValueError) as error:
        ctx.fail("robot", value, f"the path cannot be resolved ({error}): {allowed}")
    if not is_file(path):
        ctx.fail("robot", value, f"no such robot or file {path}: {allowed}")
    return text, path


@contextlib.contextmanager
def _native_errors() -> Iterator[list[str]]:
    """Hold what native code writes to file descriptor 2 while the body runs (urdfdom prints its
    parse errors there); the list gets its ``Error:`` lines, without the prefix, afterwards."""
    errors: list[str] = []
    with tempfile.TemporaryFile() as sink:
        with contextlib.suppress(OSError, ValueError, AttributeError):
            sys.stderr.flush()
        saved = os.dup(2)
        os.dup2(sink.fileno(), 2)
        try:
            yield errors
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            errors += [line.removeprefix("Error:").strip() for line in sink.read().decode(errors="replace")
                       .splitlines() if line.startswith("Error:")]


def robot_model(ctx: Context, robot: str, urdf: Path | None, floating: bool) -> RobotModel:
    """The model of ``robot``, checked (:func:`check_model`)."""
    if urdf is not None:
        _check_limit_tags(ctx, robot, urdf)
    with _native_errors() as parser_errors:
        try:
            model: RobotModel | None = build_robot(robot, urdf, floating)
        except (OSError, ValueError, KeyError) as error:
            model, failure = None, str(error)
    if model is None:
        said = f" (the parser: {'; '.join(parser_errors)})" if parser_errors else ""
        ctx.fail("robot", robot, f"the URDF cannot be used: {failure}{said}")
    check_model(ctx, robot, urdf, model)
    return model


def _check_limit_tags(ctx: Context, robot: str, urdf: Path) -> None:
    """Refuse a URDF whose arm joint has no ``effort`` or ``velocity`` in its ``<limit>``
    (Pinocchio's parser refuses it without naming the joint); a file that is no XML is
    left to the parser."""
    try:
        root = ElementTree.fromstring(urdf.read_text(encoding="utf-8"))
    except (OSError, ValueError, ElementTree.ParseError):
        return
    arm_joints = {f"{arm}/{joint}" for arm in ARM_NAMES for joint in ARM_JOINTS}
    for joint in root.iter("joint"):
        name = joint.get("name")
        if name not in arm_joints:
            continue
        limit = joint.find("limit")
        missing = [a for a in ("effort", "velocity") if limit is None or limit.get(a) is None]
        if missing:
            ctx.fail("robot", robot, f"the URDF {urdf}: joint {name} has no {' and no '.join(missing)} in its "
                     "<limit>: allowed arm joints with <limit lower=... upper=... effort=... velocity=...>, the DD "
                     "torque (N·m) and speed (rad/s) limits > 0")


def check_model(ctx: Context, robot: str, urdf: Path | None, model: RobotModel) -> None:
    """Refuse a model whose arm joints or bodies are outside what the planner handles, or
    whose mass matrix is singular (a joint that moves no mass)."""
    where = "the robot" if urdf is None else f"the URDF {urdf}"
    pin_model = model.model
    for name in model.arm_joint_names:
        if not pin_model.existJointName(name):
            ctx.fail("robot", robot, f"{where}: {name} is no moving joint (a fixed joint or a link): allowed arm "
                     "joints are revolute with position limits (URDF type=\"revolute\")")
        joint = pin_model.joints[pin_model.getJointId(name)]
        if joint.shortname() not in REVOLUTE_JOINTS:
            ctx.fail("robot", robot, f"{where}: joint {name} is a {joint.shortname()}: allowed arm joints are "
                     "revolute with position limits (URDF type=\"revolute\")")
        low, high = pin_model.lowerPositionLimit[joint.idx_q], pin_model.upperPositionLimit[joint.idx_q]
        if not -MAX_JOINT_TURN_RAD <= low < high <= MAX_JOINT_TURN_RAD:
            ctx.fail("robot", robot, f"{where}: joint {name} has position limits [{low:g}, {high:g}] rad: allowed "
                     f"lower < upper within [{-MAX_JOINT_TURN_RAD:g}, {MAX_JOINT_TURN_RAD:g}] rad")
        effort, speed = pin_model.effortLimit[joint.idx_v], pin_model.velocityLimit[joint.idx_v]
        if not 0.0 < effort <= MAX_EFFORT_NM:
            ctx.fail("robot", robot, f"{where}: joint {name} has the DD torque limit effort = {effort:g} N·m: "
                     f"allowed (0, {MAX_EFFORT_NM:g}] N·m")
        if not 0.0 < speed <= MAX_SPEED_RAD_S:
            ctx.fail("robot", robot, f"{where}: joint {name} has the DD speed limit velocity = {speed:g} rad/s: "
                     f"allowed (0, {MAX_SPEED_RAD_S:g}] rad/s")
    _check_bodies(ctx, robot, where, pin_model)
    inertia = np.linalg.eigvalsh(pin.crba(pin_model, pin_model.createData(), model.neutral()))
    if not inertia[0] > SINGULAR_INERTIA_RATIO * inertia[-1]:
        ctx.fail("robot", robot, f"{where}: the mass matrix at the neutral configuration is singular (eigenvalues "
                 f"{inertia[0]:.3g} to {inertia[-1]:.3g}): allowed joints that each move some mass about a "
                 "non-zero axis")


def _check_bodies(ctx: Context, robot: str, where: str, model: pin.Model) -> None:
    """Every joint and frame offset within RIG_EXTENT_M, every body's mass and inertia
    within MAX_BODY_MASS_KG (no arithmetic on them before this)."""
    placements = [(f"joint {model.names[j]}", model.jointPlacements[j].translation) for j in range(1, model.njoints)]
    placements += [(f"frame {frame.name}", frame.placement.translation) for frame in model.frames]
    for name, offset in placements:
        if not np.all(np.abs(offset) <= RIG_EXTENT_M):
            ctx.fail("robot", robot, f"{where}: {name} is placed at {offset.tolist()} m from its parent: allowed "
                     f"each coordinate in [{-RIG_EXTENT_M:g}, {RIG_EXTENT_M:g}] m")
    for j in range(1, model.njoints):
        inertia = model.inertias[j]
        sizes = np.concatenate([[inertia.mass], np.abs(inertia.inertia).ravel()])
        if not (0.0 <= inertia.mass and np.all(sizes <= MAX_BODY_MASS_KG)
                and np.all(np.abs(inertia.lever) <= RIG_EXTENT_M)):
            ctx.fail("robot", robot, f"{where}: the body of joint {model.names[j]} has mass {inertia.mass:g} kg, "
                     f"centre of mass {inertia.lever.tolist()} m: allowed masses in [0, {MAX_BODY_MASS_KG:g}] kg, "
                     f"inertias up to {MAX_BODY_MASS_KG:g} kg·m², offsets within {RIG_EXTENT_M:g} m")


def highest_gimbal_m(robot: RobotModel) -> float:
    """Upper bound in m of the height in W any gimbal can reach (base at identity): the
    height of its chain's first moving joint plus the joint-to-joint lengths up to it
    (its own height if no joint moves it)."""
    model = robot.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, robot.neutral())
    first = 2 if robot.floating else 1
    heights = []
    for name in robot.gimbal_frames:
        frame_id = robot.frame_id(name)
        frame = model.frames[frame_id]
        chain = list(model.supports[frame.parentJoint])[first:]
        if not chain:
            heights.append(data.oMf[frame_id].translation[2])
            continue
        lengths = [np.linalg.norm(model.jointPlacements[j].translation) for j in chain[1:]]
        heights.append(data.oMi[chain[0]].translation[2] + sum(lengths)
                       + np.linalg.norm(frame.placement.translation))
    return float(max(heights))
