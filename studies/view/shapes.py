"""What the view draws of a model: the collision model's solids on their joints, and the kinematic skeleton.

Solids are exactly the shapes of :func:`dynamics.geometry.collision_model`, what the collision limits
measure: each link body's capsules and boxes (a user URDF's cylinders, boxes and meshes as the model
bounds them), and the suspension beams, capsules of their radius along their joint's +y from its axis
(the wires, capsules of the wire radius, are placed per sample by :mod:`studies.view.scene`).  Every
solid hangs on a joint of its Pinocchio model: a body's shapes are moved from its frame into its
joint's frame, so a layer carries one pose per joint that holds solids.  The skeleton is lines, not
solids: parent joint origin to joint origin and joint origin to frame (gimbals, end effectors,
suspension points), so a chain without collision shapes still shows.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from dynamics.geometry import Beam, Box, Capsule, LinkBody
from dynamics.robot import RobotModel
from dynamics.suspension import SuspensionArm

Triple = tuple[float, float, float]


@dataclass(frozen=True)
class CapsuleSolid:
    """The points within ``radius_m`` of the segment ``start_m`` → ``end_m`` (m, in the frame of its
    layer's pose ``pose``), a shape of the collision model's body ``body``."""

    pose: int
    start_m: Triple
    end_m: Triple
    radius_m: float
    colour: str
    body: str


@dataclass(frozen=True)
class BoxSolid:
    """A box of half extents ``half_m`` (m) centred at ``centre_m`` (m) and turned by ``rotation_xyzw``
    (quaternion x y z w) in the frame of its layer's pose ``pose``, a shape of the body ``body``."""

    pose: int
    centre_m: Triple
    rotation_xyzw: tuple[float, float, float, float]
    half_m: Triple
    colour: str
    body: str


@dataclass(frozen=True)
class Shapes:
    """The solids and skeleton of one Pinocchio model.

    - pose_joints: the joints whose frames carry the solids (pose b is joint ``pose_joints[b]``).
    - point_joints, point_frames: the skeleton's points, those joints' origins then those frames' origins.
    - lines: the skeleton, pairs of point indices.
    - capsules, boxes: the solids.
    """

    pose_joints: tuple[int, ...]
    point_joints: tuple[int, ...]
    point_frames: tuple[int, ...]
    lines: tuple[tuple[int, int], ...]
    capsules: tuple[CapsuleSolid, ...]
    boxes: tuple[BoxSolid, ...]

    def frame_point(self, frame: int) -> int:
        """The point index of the origin of frame ``frame`` (a Pinocchio frame id)."""
        return len(self.point_joints) + self.point_frames.index(frame)


def _triple(vector: np.ndarray) -> Triple:
    return float(vector[0]), float(vector[1]), float(vector[2])


def _skeleton(model: pin.Model, frames: Iterable[int]
              ) -> tuple[tuple[int, ...], tuple[int, ...], tuple[tuple[int, int], ...]]:
    """Points (every joint but the universe, then ``frames``) and lines from each point to its parent
    joint's origin, where the two are apart (one line per distinct offset)."""
    joints, frames = tuple(range(1, model.njoints)), tuple(frames)
    lines: list[tuple[int, int]] = []
    offsets: set[tuple[float, ...]] = set()
    children = [(j, int(model.parents[j]), model.jointPlacements[j].translation) for j in joints]
    children += [(model.njoints + i, int(model.frames[f].parentJoint), model.frames[f].placement.translation)
                 for i, f in enumerate(frames)]
    for child, parent, offset in children:
        key = (parent, *np.round(offset, 6))
        if parent > 0 and np.linalg.norm(offset) > 1e-9 and key not in offsets:
            offsets.add(key)
            lines.append((parent - 1, child - 1))
    return joints, frames, tuple(lines)


def _solids(bodies: Iterable[tuple[int, pin.SE3, LinkBody | Beam]], colour: Mapping[str, str]
            ) -> tuple[tuple[int, ...], tuple[CapsuleSolid, ...], tuple[BoxSolid, ...]]:
    """The solids of ``bodies`` (joint, the body frame's placement in the joint's frame, body), their
    colours ``colour`` by body name; and the joints that carry them, in order."""
    bodies = list(bodies)
    joints = tuple(sorted({joint for joint, _, _ in bodies}))
    capsules, boxes = [], []
    for joint, placement, body in bodies:
        pose = joints.index(joint)
        shapes = body.shapes if isinstance(body, LinkBody) else (
            Capsule((0.0, 0.0, 0.0), (0.0, body.length_m, 0.0), body.radius_m),)
        for shape in shapes:
            if isinstance(shape, Box):
                rotation = pin.Quaternion(placement.rotation @ np.array(shape.rotation)).coeffs()
                boxes.append(BoxSolid(pose, _triple(placement.act(np.array(shape.centre_m))),
                                      (float(rotation[0]), float(rotation[1]), float(rotation[2]), float(rotation[3])),
                                      shape.half_m, colour[body.name], body.name))
            else:
                capsules.append(CapsuleSolid(pose, _triple(placement.act(np.array(shape.start_m))),
                                             _triple(placement.act(np.array(shape.end_m))), shape.radius_m,
                                             colour[body.name], body.name))
    return joints, tuple(capsules), tuple(boxes)


def robot_shapes(robot: RobotModel, links: tuple[LinkBody, ...], colour: Mapping[str, str]) -> Shapes:
    """The robot's solids (the collision model's ``links``, coloured by body name) and its skeleton
    through the gimbal and end-effector frames."""
    model = robot.model
    frames = [robot.frame_id(name) for name in robot.gimbal_frames + robot.ee_frames]
    placed = [(body.joint, model.frames[robot.frame_id(body.name)].placement, body) for body in links]
    pose_joints, capsules, boxes = _solids(placed, colour)
    point_joints, point_frames, lines = _skeleton(model, frames)
    return Shapes(pose_joints, point_joints, point_frames, lines, capsules, boxes)


def rig_model(arms: tuple[SuspensionArm, ...]) -> pin.Model:
    """One Pinocchio model of the suspension ``arms`` side by side (configuration: the 4·ns suspension joints)."""
    model = pin.Model()
    for arm in arms:
        model = pin.appendModel(model, arm.model, 0, pin.SE3.Identity())
    return model


def rig_shapes(model: pin.Model, arms: tuple[SuspensionArm, ...], beams: tuple[Beam, ...],
               colour: Mapping[str, str]) -> Shapes:
    """The beams of the suspension ``arms`` (:func:`rig_model` ``model``) and their skeleton through the
    suspension points."""
    frames = [model.getFrameId(name) for arm in arms for name in arm.frame_names]
    placed = [(model.getJointId(arms[beam.suspension].joint_names[beam.joint - 1]), pin.SE3.Identity(), beam)
              for beam in beams]
    pose_joints, capsules, boxes = _solids(placed, colour)
    point_joints, point_frames, lines = _skeleton(model, frames)
    return Shapes(pose_joints, point_joints, point_frames, lines, capsules, boxes)
