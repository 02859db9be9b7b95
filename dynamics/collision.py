"""Distances between the bodies of a robot on its rig, per family (:mod:`dynamics.geometry`).

Two implementations of the same distances, in m (negative where two bodies overlap):

- :func:`collision_distances_symbolic`: smooth CasADi ``SX`` expressions of the robot
  configuration ``q`` (:mod:`dynamics.smooth_distance`), for the OCP and the retimer.  The
  wires are vertical, from the gimbals' x-y at the suspension height down to the gimbals;
  the suspension joints are the closed-form IK of the gimbals, as in
  :func:`dynamics.rig_symbolic.rig_kinematics`.  Where every shape is exact (capsules,
  spheres, boxes) they exceed coal's by at most :func:`dynamics.smooth_distance.segment_smoothing_bound_m`
  for capsule pairs and fall below it by at most ``BOX_UNDERSHOOT_M`` for capsule-box pairs.
- :func:`exact_distances` (a :class:`CollisionScene` over a series): Pinocchio's geometry
  placements and coal's signed distances of the URDF's own shapes, with the wires from the
  suspension points that the suspension joints place (as scheduled or as measured) to the
  gimbals: what the verification checks.

A body pair's distance is the least over the pairs of their shapes (a soft minimum in
the smooth model).  Nothing is subtracted: the clearance (``RigParams.clearance_m``) is the
bound a limit puts on these values.
"""

from __future__ import annotations

import casadi as ca
import coal
import numpy as np
import pinocchio as pin

from dynamics.geometry import FAMILIES, Box, Capsule, CollisionModel, beam_frames, collision_model
from dynamics.params import RigParams
from dynamics.robot import RobotModel
from dynamics.smooth_distance import SMOOTHING_M, segment_box_distance, segment_distance, soft_min
from dynamics.suspension import SuspensionArm
from dynamics.symbolic import SymbolicModel

__all__ = ["BOX_UNDERSHOOT_M", "CollisionScene", "Distances", "collision_distances_symbolic", "exact_distances"]

BOX_UNDERSHOOT_M = 2e-3
"""Largest amount in m by which the smooth capsule-box distance (default smoothing) falls below
the exact one where they are apart (measured: 1.6 mm where five terms of its soft minimum tie,
an end near a box corner)."""

Distances = dict[str, tuple[np.ndarray, list[str]]]
"""Per family: values (K, pairs) in m and the pairs' labels."""

_CapsuleW = tuple[ca.SX, ca.SX, ca.SX]
"""A capsule in W: start, end (3-vectors, m) and radius (m)."""

_BoxW = tuple[ca.SX, ca.SX, ca.DM]
"""A box in W: centre (3,), rotation (3, 3) and half extents (3,), m."""

Solids = dict[str, list[_CapsuleW | _BoxW]]
"""Per body: its shapes in W; a box is a _BoxW, its rotation a 3×3 SX."""


def _capsule_W(rotation: ca.SX, position: ca.SX, capsule: Capsule) -> _CapsuleW:
    return (position + rotation @ ca.DM(capsule.start_m), position + rotation @ ca.DM(capsule.end_m),
            ca.SX(capsule.radius_m))


def _box_W(rotation: ca.SX, position: ca.SX, box: Box) -> _BoxW:
    return position + rotation @ ca.DM(box.centre_m), rotation @ ca.DM(box.rotation), ca.DM(box.half_m)


def _is_box(shape: _CapsuleW | _BoxW) -> bool:
    return isinstance(shape[2], ca.DM)


def _pair_distance(a: _CapsuleW | _BoxW, b: _CapsuleW | _BoxW, smoothing_m: float) -> ca.SX:
    """Smooth distance of two shapes in W, at least one a capsule (only the base has boxes)."""
    if _is_box(a):
        a, b = b, a
    start, end, radius = a
    if not _is_box(b):
        return segment_distance(start, end, b[0], b[1], smoothing_m) - radius - b[2]
    centre, rotation, half = b
    to_box = rotation.T
    return segment_box_distance(to_box @ (start - centre), to_box @ (end - centre), half, smoothing_m) - radius


def _link_solids(sym: SymbolicModel, model: CollisionModel, q: ca.SX) -> Solids:
    solids: Solids = {}
    for body in model.links:
        rotation, position = sym.frame_placement(body.name)(q)
        solids[body.name] = [_box_W(rotation, position, s) if isinstance(s, Box) else _capsule_W(rotation, position, s)
                             for s in body.shapes]
    return solids


def _beam_solids(model: CollisionModel, arms: tuple[SuspensionArm, ...], sigma: ca.SX,
                 height: float | ca.SX) -> Solids:
    """The beams in the plane z = height at the suspension joints sigma (4·ns,)."""
    solids: Solids = {}
    for i, arm in enumerate(arms):
        frames_model, ends = beam_frames(arm)
        twin = SymbolicModel(frames_model)
        for beam, names in zip([b for b in model.beams if b.suspension == i], ends):
            p0, p1 = (twin.frame_position(name)(sigma[4 * i:4 * i + 4]) for name in names)
            solids[beam.name] = [(ca.vertcat(p0[0], p0[1], height), ca.vertcat(p1[0], p1[1], height),
                                  ca.SX(beam.radius_m))]
    return solids


def collision_distances_symbolic(sym: SymbolicModel, robot: RobotModel, arms: tuple[SuspensionArm, ...],
                                 rig: RigParams, q: ca.SX, sigma: ca.SX | None = None,
                                 height_m: float | ca.SX | None = None, smoothing_m: float = SMOOTHING_M,
                                 model: CollisionModel | None = None) -> dict[str, tuple[ca.SX, list[str]]]:
    """Smooth distances (m) of every pair, per family: (column (pairs,), labels).

    ``sym`` is the twin of ``robot.model``; ``q`` (nq,) its configuration; ``sigma`` (4·ns,)
    the suspension joints (default: the closed-form IK of the gimbals); ``height_m`` the
    suspension height (default ``rig.suspension_height_m``; an SX keeps it a kernel input);
    ``model`` defaults to :func:`dynamics.geometry.collision_model`.
    """
    model = collision_model(robot, arms, rig) if model is None else model
    height = rig.suspension_height_m if height_m is None else height_m
    solids = _link_solids(sym, model, q)
    gimbals = [sym.frame_position(frame)(q) for frame in robot.gimbal_frames]
    for wire, g in zip(model.wires, gimbals):
        solids[wire.name] = [(ca.vertcat(g[0], g[1], height), g, ca.SX(wire.radius_m))]
    if model.beams:
        if sigma is None:
            sigma = ca.vertcat(*[arm.inverse_kinematics_symbolic(gimbals[2 * i][:2], gimbals[2 * i + 1][:2])
                                 for i, arm in enumerate(arms)])
        solids.update(_beam_solids(model, arms, sigma, height))
    result = {}
    for family in FAMILIES:
        rows = []
        for pair in model.families[family]:
            terms = [_pair_distance(a, b, smoothing_m) for a in solids[pair.first] for b in solids[pair.second]]
            rows.append(terms[0] if len(terms) == 1 else soft_min(terms, smoothing_m / 5.0))
        result[family] = (ca.vertcat(*rows) if rows else ca.SX(0, 1), model.labels(family))
    return result


def _z_onto(direction: np.ndarray) -> np.ndarray:
    """Rotations (K, 3, 3) taking +z onto the unit vectors ``direction`` (K, 3)."""
    helper = np.where(np.abs(direction[:, :1]) < 0.9, np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]]))
    x = np.cross(helper, direction)
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    return np.stack([x, np.cross(direction, x), direction], axis=2)


class CollisionScene:
    """The exact distances of a robot on its rig: an immutable scene evaluated on a series by
    :meth:`distances`.

    The scene is one Pinocchio model, the robot with the suspension arms appended (its
    configuration ``[q, suspension_q]``), and one geometry model: the robot's shapes and the
    beams on their joints, and the wires, placed at each sample from the gimbal to the
    suspension point (coal capsules whose length follows the wire).
    """

    def __init__(self, robot: RobotModel, arms: tuple[SuspensionArm, ...], rig: RigParams,
                 model: CollisionModel | None = None):
        self.robot, self.arms = robot, arms
        self.model = collision_model(robot, arms, rig) if model is None else model
        combined = robot.model
        for arm in arms:
            combined = pin.appendModel(combined, arm.model, 0, pin.SE3.Identity())
        self.combined = combined
        scene = pin.GeometryModel()
        objects: dict[str, list[int]] = {}
        for body in self.model.links:
            objects[body.name] = []
            for i in body.objects:
                source = self.model.geometry.geometryObjects[i]
                obj = pin.GeometryObject(source)
                obj.parentJoint = combined.getJointId(robot.model.names[source.parentJoint])
                obj.parentFrame = combined.getFrameId(robot.model.frames[source.parentFrame].name)
                objects[body.name].append(scene.addGeometryObject(obj))
        for wire in self.model.wires:
            objects[wire.name] = [scene.addGeometryObject(pin.GeometryObject(
                wire.name, 0, 0, pin.SE3.Identity(), coal.Capsule(wire.radius_m, 1.0)))]
        along_y = pin.utils.rotate("x", -np.pi / 2)
        for beam in self.model.beams:
            joint = combined.getJointId(arms[beam.suspension].joint_names[beam.joint - 1])
            placement = pin.SE3(along_y, np.array([0.0, beam.length_m / 2.0, 0.0]))
            objects[beam.name] = [scene.addGeometryObject(pin.GeometryObject(
                beam.name, joint, 0, placement, coal.Capsule(beam.radius_m, beam.length_m)))]
        self._columns: list[int] = []
        count = 0
        for family in FAMILIES:
            for pair in self.model.families[family]:
                for a in objects[pair.first]:
                    for b in objects[pair.second]:
                        scene.addCollisionPair(pin.CollisionPair(a, b))
                        self._columns.append(count)
                count += 1
        self._counts = {family: len(self.model.families[family]) for family in FAMILIES}
        self.scene = scene
        self._wire_objects = [objects[wire.name][0] for wire in self.model.wires]
        self._ends = [(combined.getFrameId(wire.gimbal),
                       combined.getFrameId(arms[wire.suspension].frame_names[wire.point - 1]))
                      for wire in self.model.wires]

    def _wire_placements(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Centres (K, nw, 3) m, rotations (K, nw, 3, 3) taking +z along each wire, and half
        lengths (K, nw) m of the wires, gimbal to suspension point, at the scene configurations x."""
        model, data = self.combined, self.combined.createData()
        frames, rows = [frame for pair in self._ends for frame in pair], []
        for xk in x:   # the joints and the wire ends' frames only, a row a sample: 3/4 of the time of all frames
            pin.forwardKinematics(model, data, xk)
            rows.append(np.concatenate([pin.updateFramePlacement(model, data, frame).translation for frame in frames]))
        ends = np.array(rows).reshape(len(x), len(self._ends), 2, 3)
        span = ends[:, :, 1] - ends[:, :, 0]
        length = np.linalg.norm(span, axis=-1)
        rotations = _z_onto((span / np.maximum(length, 1e-12)[..., None]).reshape(-1, 3))
        return ends.mean(axis=2), rotations.reshape(len(x), len(self._ends), 3, 3), length / 2.0

    def distances(self, q: np.ndarray, suspension_q: np.ndarray) -> Distances:
        """Signed distances (m) of every pair at each sample of ``q`` (K, nq) with the suspension
        joints ``suspension_q`` (K, 4·ns), per family: values (K, pairs) and labels."""
        q, suspension_q = np.atleast_2d(q), np.atleast_2d(suspension_q)
        if q.shape[1] != self.robot.model.nq or suspension_q.shape != (len(q), 4 * len(self.arms)):
            raise ValueError(f"q has shape {q.shape} and suspension_q {suspension_q.shape}: expected "
                             f"(K, {self.robot.model.nq}) and (K, {4 * len(self.arms)})")
        x = np.hstack([q, suspension_q])
        centres, rotations, half_lengths = self._wire_placements(x)
        model, data = self.combined, self.combined.createData()
        scene_data = pin.GeometryData(self.scene)
        for request in scene_data.distanceRequests:
            request.enable_signed_distance = True
        wires = [self.scene.geometryObjects[i].geometry for i in self._wire_objects]
        results = list(scene_data.distanceResults)  # proxies of the results, read after each update
        placements, rows = scene_data.oMg, []
        for xk, rotation, centre, half_length in zip(x, rotations, centres, half_lengths.tolist()):
            pin.updateGeometryPlacements(model, data, self.scene, scene_data, xk)
            for w, (index, capsule) in enumerate(zip(self._wire_objects, wires)):
                placements[index] = pin.SE3(rotation[w], centre[w])
                capsule.halfLength = half_length[w]
            pin.computeDistances(self.scene, scene_data)
            rows.append([result.min_distance for result in results])
        return self._per_family(np.array(rows).reshape(len(q), len(self._columns)))

    def _per_family(self, values: np.ndarray) -> Distances:
        """Shape-pair values (K, shape pairs) → the least per body pair, split by family."""
        least = np.full((len(values), sum(self._counts.values())), np.inf)
        if values.size:
            np.minimum.at(least.T, np.array(self._columns), values.T)
        result, start = {}, 0
        for family in FAMILIES:
            stop = start + self._counts[family]
            result[family] = (least[:, start:stop], self.model.labels(family))
            start = stop
        return result


def exact_distances(robot: RobotModel, arms: tuple[SuspensionArm, ...], rig: RigParams, q: np.ndarray,
                    suspension_q: np.ndarray, scene: CollisionScene | None = None) -> Distances:
    """coal's signed distances (m) of every pair along a series (``q`` (K, nq), ``suspension_q``
    (K, 4·ns)), per family: values (K, pairs) and labels; ``scene`` reuses a built scene."""
    return (CollisionScene(robot, arms, rig) if scene is None else scene).distances(q, suspension_q)
