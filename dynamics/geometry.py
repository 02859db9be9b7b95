"""The collision model of a robot on its rig: capsules and boxes, and the pairs that must keep apart.

Bodies:

- links: the robot's bodies with ``<collision>`` shapes in its URDF (one body per URDF
  link, fixed to that link's frame), loaded with ``pinocchio.buildGeomFromUrdf``; the base is
  the body on the root joint;
- wires: one per gimbal, a capsule of ``WireParams.radius_m`` from the suspension point down
  to the gimbal (wire k hangs from suspension arm k // 2, :mod:`dynamics.testbed`);
- beams: two per suspension arm, capsules of ``SuspensionArmParams.beam_radii_m`` in the plane
  z = H_s: beam 1 from the axis of φ_L1 along the first prismatic axis, beam 2 from the axis
  of φ_L2 along the second, of ``beam_lengths_m`` (the rails the carriages run on).

Shapes.  URDF has no capsule, so a capsule is written as a cylinder with a sphere of its
radius at each end (:func:`dynamics.robot.capsule_along_x`); such a union is one
``coal.Capsule`` here, exactly.  Every other shape is kept for the exact distances and
bounded from outside for the smooth ones: a sphere is a capsule of zero length, a box a
box, a lone cylinder the capsule around it, anything else (a mesh) its local bounding box;
on the arms a box becomes the capsule around it (the smooth model has capsule-capsule and
capsule-box distances, no box-box ones).

Families (:data:`FAMILIES`), each a tuple of :class:`Pair`:

- ``self_collision``: every link of one arm against every link of the other, and every
  link against the base unless adjacent: on one joint, or one the nearest body above the
  other (link 1 hangs on the base through J1, whose body has no shape of its own: the
  shoulder motors are link 1's end cap, 5.2 cm from the default base's box);
- ``wire_interference``: each wire against the links of the other arm, and against the
  links of its own arm that do not hold its gimbal;
- ``suspension_collision``: the beams of one suspension arm against those of the other,
  and against the wires of the other arm.
"""

from __future__ import annotations

from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin

from dynamics.params import RigParams
from dynamics.robot import RobotModel
from dynamics.suspension import SuspensionArm

__all__ = ["FAMILIES", "Beam", "Box", "Capsule", "CollisionModel", "LinkBody", "Pair", "Wire", "beam_frames",
           "collision_model", "point_distance"]

FAMILIES = ("self_collision", "wire_interference", "suspension_collision")
"""The three families of pairs, in report order."""

BEAM_JOINTS = (1, 3)
"""Joint index (in the suspension arm's model) each beam turns with: φ_L1 and φ_L2."""

_MATCH_M = 1e-9
"""Tolerance in m for recognising a capsule written as a cylinder and two spheres."""


@dataclass(frozen=True)
class Capsule:
    """The points within ``radius_m`` of the segment ``start_m`` → ``end_m`` (m, in the body's frame)."""

    start_m: tuple[float, float, float]
    end_m: tuple[float, float, float]
    radius_m: float


@dataclass(frozen=True)
class Box:
    """A box of half extents ``half_m`` (m) centred at ``centre_m`` (m, in the body's frame),
    its axes the columns of ``rotation`` (3×3, row by row)."""

    centre_m: tuple[float, float, float]
    rotation: tuple[tuple[float, float, float], ...]
    half_m: tuple[float, float, float]


Shape = Capsule | Box


@dataclass(frozen=True)
class LinkBody:
    """A robot body with collision shapes.

    - name: its URDF link (``"left/link1"``, ``"base"``), also the name of that link's Pinocchio frame.
    - arm: ``"left"``/``"right"`` from its joint's name, None for the base and other bodies.
    - joint: its Pinocchio joint index.
    - shapes: the smooth model's shapes, in the frame; objects: the indices of its objects in
      :attr:`CollisionModel.geometry`, shape k bounding object k.
    - exact: True where every shape is the object itself (capsules, spheres, boxes).
    """

    name: str
    arm: str | None
    joint: int
    shapes: tuple[Shape, ...]
    objects: tuple[int, ...]
    exact: bool


@dataclass(frozen=True)
class Wire:
    """A wire: ``name`` (``"left/gimbal_J3/wire"``), its ``gimbal`` frame, the manipulator ``arm``
    it holds (None for an unprefixed robot), the index of the suspension arm it hangs from
    and its suspension point (1 or 2), its radius in m."""

    name: str
    gimbal: str
    arm: str | None
    suspension: int
    point: int
    radius_m: float


@dataclass(frozen=True)
class Beam:
    """A suspension beam: ``name`` (``"left/suspension_beam_1"``), the index of its suspension arm,
    the joint it turns with (1 or 3, :data:`BEAM_JOINTS`), along that joint's local +y from its
    axis over ``length_m``, radius ``radius_m`` (m)."""

    name: str
    suspension: int
    joint: int
    length_m: float
    radius_m: float


@dataclass(frozen=True)
class Pair:
    """Two bodies (by name) that must keep apart; ``label`` is ``"first vs second"``."""

    first: str
    second: str

    @property
    def label(self) -> str:
        return f"{self.first} vs {self.second}"


@dataclass(frozen=True)
class CollisionModel:
    """The bodies of a robot on its rig and the pairs of each family.

    - geometry: the robot's collision objects (capsule unions merged into ``coal.Capsule``),
      attached to the robot model's joints; treat as immutable.
    - links, wires, beams: the bodies; families: family name → its pairs, in column order.
    """

    geometry: pin.GeometryModel
    links: tuple[LinkBody, ...]
    wires: tuple[Wire, ...]
    beams: tuple[Beam, ...]
    families: dict[str, tuple[Pair, ...]]

    def labels(self, family: str) -> list[str]:
        """The column labels of ``family``."""
        return [pair.label for pair in self.families[family]]


def _triple(x: np.ndarray) -> tuple[float, float, float]:
    return float(x[0]), float(x[1]), float(x[2])


def _capsule_of_cylinder(placement: pin.SE3, radius: float, half_length: float) -> Capsule:
    axis = placement.rotation[:, 2] * half_length
    return Capsule(_triple(placement.translation - axis), _triple(placement.translation + axis), radius)


def _box_of(placement: pin.SE3, half: np.ndarray) -> Box:
    rotation = tuple(_triple(row) for row in placement.rotation)
    return Box(_triple(placement.translation), rotation, _triple(half))


def _capsule_of_box(box: Box) -> Capsule:
    """The capsule around ``box`` along its longest axis (its radius the half diagonal across it)."""
    half = np.array(box.half_m)
    axis = int(np.argmax(half))
    across = float(np.linalg.norm(np.delete(half, axis)))
    direction = np.array(box.rotation)[:, axis] * half[axis]
    centre = np.array(box.centre_m)
    return Capsule(_triple(centre - direction), _triple(centre + direction), across)


def _smooth_shape(obj: pin.GeometryObject, placement: pin.SE3, boxes: bool) -> tuple[Shape, bool]:
    """The smooth model's shape of ``obj`` placed at ``placement`` (in its body's frame) and
    whether it is ``obj`` exactly; without ``boxes`` (bodies other than the base: the smooth
    model has capsule-box but no box-box distances) a box becomes the capsule around it."""
    shape, exact = _bounding_shape(obj, placement)
    if isinstance(shape, Box) and not boxes:
        return _capsule_of_box(shape), False
    return shape, exact


def _bounding_shape(obj: pin.GeometryObject, placement: pin.SE3) -> tuple[Shape, bool]:
    shape = obj.geometry
    if isinstance(shape, coal.Capsule):
        return _capsule_of_cylinder(placement, shape.radius, shape.halfLength), True
    if isinstance(shape, coal.Sphere):
        centre = _triple(placement.translation)
        return Capsule(centre, centre, shape.radius), True
    if isinstance(shape, coal.Box):
        return _box_of(placement, np.asarray(shape.halfSide)), True
    if isinstance(shape, coal.Cylinder):
        return _capsule_of_cylinder(placement, shape.radius, shape.halfLength), False
    shape.computeLocalAABB()
    box = shape.aabb_local
    centre = pin.SE3(np.eye(3), (np.asarray(box.min_) + np.asarray(box.max_)) / 2.0)
    return _box_of(placement * centre, (np.asarray(box.max_) - np.asarray(box.min_)) / 2.0), False


def _end_caps(objects: list[pin.GeometryObject], cylinder: pin.GeometryObject, used: set[int]) -> list[int]:
    """The spheres (indices, not in ``used``) of the cylinder's radius centred on its two ends, in its frame."""
    shape = cylinder.geometry
    caps = []
    for end in (-1.0, 1.0):
        tip = cylinder.placement.act(np.array([0.0, 0.0, end * shape.halfLength]))
        caps += [j for j, other in enumerate(objects)
                 if j not in used and j not in caps and other.parentFrame == cylinder.parentFrame
                 and isinstance(other.geometry, coal.Sphere)
                 and abs(other.geometry.radius - shape.radius) <= _MATCH_M
                 and np.linalg.norm(other.placement.translation - tip) <= _MATCH_M][:1]
    return caps


def _merge_capsules(source: pin.GeometryModel) -> pin.GeometryModel:
    """``source`` with each cylinder that has a sphere of its radius at both ends (in the same
    frame) and those spheres replaced by one ``coal.Capsule``; other objects unchanged."""
    objects = list(source.geometryObjects)
    used: set[int] = set()
    merged = pin.GeometryModel()
    for i, obj in enumerate(objects):
        if i in used:
            continue
        caps = _end_caps(objects, obj, used) if isinstance(obj.geometry, coal.Cylinder) else []
        if len(caps) == 2:
            used.update(caps)
            capsule = coal.Capsule(obj.geometry.radius, 2.0 * obj.geometry.halfLength)
            merged.addGeometryObject(pin.GeometryObject(obj.name, obj.parentJoint, obj.parentFrame,
                                                        obj.placement, capsule))
        else:
            merged.addGeometryObject(pin.GeometryObject(obj))
    return merged


def _arm_of(model: pin.Model, joint: int) -> str | None:
    prefix, slash, _ = model.names[joint].partition("/")
    return prefix if slash and prefix in ("left", "right") else None


def _link_bodies(robot: RobotModel, geometry: pin.GeometryModel) -> tuple[LinkBody, ...]:
    model = robot.model
    frames: dict[int, list[int]] = {}
    for index, obj in enumerate(geometry.geometryObjects):
        frames.setdefault(obj.parentFrame, []).append(index)
    bodies = []
    for frame_id, indices in frames.items():
        frame = model.frames[frame_id]
        joint = int(frame.parentJoint)
        placed = [geometry.geometryObjects[i] for i in indices]
        arm = _arm_of(model, joint)
        shapes = [_smooth_shape(obj, frame.placement.actInv(obj.placement), boxes=arm is None) for obj in placed]
        bodies.append(LinkBody(frame.name, arm, joint, tuple(s for s, _ in shapes), tuple(indices),
                               all(e for _, e in shapes)))
    return tuple(bodies)


def _base_joint(robot: RobotModel) -> int:
    return 1 if robot.floating else 0


def _parent_body_joint(model: pin.Model, joint: int, carriers: set[int]) -> int:
    """The nearest joint above ``joint`` that carries a collision body (0 if none)."""
    parent = int(model.parents[joint])
    while parent > 0 and parent not in carriers:
        parent = int(model.parents[parent])
    return parent


def _adjacent(model: pin.Model, a: int, b: int, carriers: set[int]) -> bool:
    """True if the bodies on joints a and b are on one joint, or one is the nearest body above
    the other (the joints between them carry no collision shape, as J1 between base and link 1)."""
    return a == b or _parent_body_joint(model, a, carriers) == b or _parent_body_joint(model, b, carriers) == a


def point_distance(shape: Capsule | Box, point_m: np.ndarray) -> float:
    """Signed distance (m, negative inside) of the point ``point_m`` (3,) from ``shape``, both in
    the shape's body frame."""
    if isinstance(shape, Capsule):
        start, axis = np.array(shape.start_m), np.array(shape.end_m) - np.array(shape.start_m)
        along = float(np.clip(np.dot(point_m - start, axis) / max(float(np.dot(axis, axis)), 1e-300), 0.0, 1.0))
        return float(np.linalg.norm(point_m - start - along * axis)) - shape.radius_m
    local = np.abs(np.array(shape.rotation).T @ (point_m - np.array(shape.centre_m))) - np.array(shape.half_m)
    return float(np.linalg.norm(np.maximum(local, 0.0)) + min(float(local.max()), 0.0))


def _point_in(body: LinkBody, point_in_frame: np.ndarray) -> bool:
    """True if the point (m, in the body's frame) lies in one of the body's shapes."""
    return any(point_distance(shape, point_in_frame) <= 0.0 for shape in body.shapes)


def _holds_gimbal(robot: RobotModel, body: LinkBody, gimbal: str) -> bool:
    """True if ``body``'s shapes contain ``gimbal`` at the neutral configuration (the gimbal is a
    point of the body's chain, so this holds at every configuration)."""
    model = robot.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, robot.neutral())
    frame = data.oMf[robot.frame_id(body.name)]
    return _point_in(body, frame.actInv(data.oMf[robot.frame_id(gimbal)].translation))


def _wires(robot: RobotModel, rig: RigParams) -> tuple[Wire, ...]:
    wires = []
    for k, gimbal in enumerate(robot.gimbal_frames):
        arm = _arm_of(robot.model, robot.model.frames[robot.frame_id(gimbal)].parentJoint)
        wires.append(Wire(f"{gimbal}/wire", gimbal, arm, k // 2, k % 2 + 1, rig.wires.radius_m))
    return tuple(wires)


def _beams(arms: tuple[SuspensionArm, ...]) -> tuple[Beam, ...]:
    return tuple(Beam(f"{arm.name}/suspension_beam_{b + 1}", i, joint, arm.params.beam_lengths_m[b],
                      arm.params.beam_radii_m[b])
                 for i, arm in enumerate(arms) for b, joint in enumerate(BEAM_JOINTS))


def _families(robot: RobotModel, links: tuple[LinkBody, ...], wires: tuple[Wire, ...],
              beams: tuple[Beam, ...]) -> dict[str, tuple[Pair, ...]]:
    model, base = robot.model, _base_joint(robot)
    on_arms = [body for body in links if body.arm is not None]
    bases = [body for body in links if body.arm is None and body.joint == base]
    self_pairs = [Pair(a.name, b.name) for i, a in enumerate(on_arms) for b in on_arms[i + 1:] if a.arm != b.arm]
    carriers = {body.joint for body in links}
    self_pairs += [Pair(body.name, b.name) for body in on_arms for b in bases
                   if not _adjacent(model, body.joint, b.joint, carriers)]
    wire_pairs = [Pair(wire.name, body.name) for wire in wires for body in on_arms
                  if body.arm != wire.arm or not _holds_gimbal(robot, body, wire.gimbal)]
    beam_pairs = [Pair(a.name, b.name) for a in beams for b in beams if a.suspension < b.suspension]
    beam_pairs += [Pair(beam.name, wire.name) for beam in beams for wire in wires if wire.suspension != beam.suspension]
    return {"self_collision": tuple(self_pairs), "wire_interference": tuple(wire_pairs),
            "suspension_collision": tuple(beam_pairs)}


def collision_model(robot: RobotModel, arms: tuple[SuspensionArm, ...], rig: RigParams) -> CollisionModel:
    """The collision model of ``robot`` (its URDF's collision shapes) with its wires and the
    suspension ``arms`` that serve them (wire order, :func:`dynamics.testbed.suspension_for`)."""
    geometry = _merge_capsules(robot.collision_geometry())
    links, wires, beams = _link_bodies(robot, geometry), _wires(robot, rig), _beams(arms)
    return CollisionModel(geometry, links, wires, beams, _families(robot, links, wires, beams))


def beam_frames(arm: SuspensionArm) -> tuple[pin.Model, tuple[tuple[str, str], ...]]:
    """A copy of ``arm``'s model with a frame at each end of its beams, and those frames'
    names (start, end) per beam in :data:`BEAM_JOINTS` order."""
    model = pin.Model(arm.model)
    names = []
    for b, joint in enumerate(BEAM_JOINTS):
        ends = (f"{arm.name}/suspension_beam_{b + 1}_start", f"{arm.name}/suspension_beam_{b + 1}_end")
        for name, y in zip(ends, (0.0, arm.params.beam_lengths_m[b])):
            model.addFrame(pin.Frame(name, joint, pin.SE3(np.eye(3), np.array([0.0, y, 0.0])), pin.FrameType.OP_FRAME))
        names.append(ends)
    return model, tuple(names)
