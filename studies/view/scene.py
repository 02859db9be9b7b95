"""The scene of a run: the collision model's solids of the robot, its space twin and the rig, where they are,
and how far apart the collision model's pairs are.

Shapes come from :mod:`studies.view.shapes` (the solids the collision limits measure, and the
kinematic skeleton as lines).  Their places at each sample come from forward kinematics: the ground
robot from the ground simulation's joint angles (``verification.npz`` ``q_ground``), its translucent
space twin from ``q_space`` (both with the plan's base pose), the suspension arms from the plan's
``suspension_q``; the wires are capsules of the wire radius from the suspension points to the ground
robot's gimbals.  The distances of every pair of each collision family are coal's
(:class:`dynamics.collision.CollisionScene`) for the scene as drawn.  Everything is in frame W (m, z up).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from dynamics.collision import CollisionScene, Distances
from dynamics.geometry import CollisionModel
from studies.view.run import RunFolder
from studies.view.shapes import Shapes, rig_model, rig_shapes, robot_shapes

MAX_FRAMES = 2000
"""Most samples a scene keeps; a longer run is subsampled evenly (first and last kept)."""

CAMERA_DIRECTION_W = np.array([0.55, -1.0, 0.6])
"""From the scene's centre towards the viewer at the start, in W (front right, above)."""

GHOST_GAP_M, GHOST_OPACITY = 0.6, 0.35
"""Clearance between the ground robot and its space twin drawn beside it along -x, m; the twin's opacity."""

TENSION_SPAN_MIN = 0.02
"""Least half-width of the tension colour map, as a share of the largest nominal tension."""

COLOURS = {"link": "#e07b24", "base": "#8fa3b8", "beam": "#4f6d8f", "skeleton": "#3a3f47", "ghost": "#39b8e6"}
"""Colours (CSS hex): arm links, other robot bodies (the base), suspension beams, skeleton lines, the twin."""

_BOX_CORNERS = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)
"""A box's corners in units of its half extents, x, y, z from - to +."""


@dataclass(frozen=True)
class Layer:
    """Shapes that move together: ``poses`` (K, B, 7: position m, quaternion x y z w) of the joints
    ``shapes.pose_joints`` and ``points_m`` (K, P, 3) of the skeleton's points, in W at each sample;
    ``line_colour`` of the skeleton; ``opacity`` in [0, 1]."""

    name: str
    shapes: Shapes
    poses: np.ndarray
    points_m: np.ndarray
    line_colour: str
    opacity: float = 1.0


@dataclass(frozen=True)
class Wires:
    """The wires: ``names`` (the plan's), ``bodies`` (the collision model's names of them); ``top_m``,
    ``bottom_m`` (K, nw, 3) suspension points and ground gimbals in W; ``radius_m`` (nw,) the collision
    model's; ``tension_N`` (K, nw) of the ground simulation,
    ``planned_N`` (K, nw) of the plan, ``nominal_N`` (nw,)."""

    names: tuple[str, ...]
    bodies: tuple[str, ...]
    top_m: np.ndarray
    bottom_m: np.ndarray
    radius_m: np.ndarray
    tension_N: np.ndarray
    planned_N: np.ndarray
    nominal_N: np.ndarray

    @property
    def span_N(self) -> float:
        """Half-width of the tension colour map about the nominal, N: the largest deviation of the ground
        tension, at least :data:`TENSION_SPAN_MIN` of the largest nominal tension (small noise stays green)."""
        deviation = float(np.max(np.abs(self.tension_N - self.nominal_N), initial=0.0))
        return max(deviation, TENSION_SPAN_MIN * float(np.max(self.nominal_N, initial=1.0)))


@dataclass(frozen=True)
class Scene:
    """What the view draws at each of the K samples ``t_s`` (s): the ground robot, its space twin
    (drawn shifted by ``ghost_offset_m`` (3,) m), the rig, the wires; ``joint_error_rad`` (K,), the largest
    |q_space − q_ground| over the arm joints; ``distances``: per collision family, the signed distances
    (K, pairs) m of the ground robot on the rig as drawn, and the pairs' labels."""

    t_s: np.ndarray
    robot: Layer
    ghost: Layer
    rig: Layer
    wires: Wires
    ghost_offset_m: np.ndarray
    joint_error_rad: np.ndarray
    distances: Distances


def sample_indices(count: int, max_frames: int = MAX_FRAMES) -> np.ndarray:
    """Indices of at most ``max_frames`` (>= 2) samples out of ``count``, evenly strided, first and last kept."""
    if max_frames < 2:
        raise ValueError(f"max_frames = {max_frames!r}: allowed a whole number >= 2 (the first and last sample)")
    if count <= max_frames:
        return np.arange(count)
    stride = -(-(count - 1) // (max_frames - 1))
    return np.unique(np.append(np.arange(0, count, stride), count - 1))


def continuous_quaternions(poses: np.ndarray) -> np.ndarray:
    """``poses`` (K, B, 7: position, quaternion x y z w) with each quaternion's sign chosen to be nearest the
    one before it, so that blending two samples never passes through a zero quaternion."""
    poses = poses.copy()
    for k in range(1, len(poses)):
        flip = np.sum(poses[k, :, 3:] * poses[k - 1, :, 3:], axis=1) < 0.0
        poses[k, flip, 3:] *= -1.0
    return poses


def _interpolate(t_to: np.ndarray, t_from: np.ndarray, values: np.ndarray) -> np.ndarray:
    """``values`` (K1, n) sampled at ``t_from`` (K1,), linearly interpolated to ``t_to`` (K,)."""
    return np.column_stack([np.interp(t_to, t_from, column) for column in values.T])


def _layer(name: str, model: pin.Model, shapes: Shapes, q: np.ndarray, line_colour: str,
           opacity: float = 1.0) -> Layer:
    """The layer of ``shapes`` on ``model`` at the configurations ``q`` (K, nq)."""
    data = model.createData()
    points = np.empty((len(q), len(shapes.point_joints) + len(shapes.point_frames), 3))
    poses = np.empty((len(q), len(shapes.pose_joints), 7))
    joints = len(shapes.point_joints)
    for k, qk in enumerate(q):
        pin.framesForwardKinematics(model, data, qk)
        points[k, :joints] = [data.oMi[j].translation for j in shapes.point_joints]
        points[k, joints:] = [data.oMf[f].translation for f in shapes.point_frames]
        for b, j in enumerate(shapes.pose_joints):
            poses[k, b] = pin.SE3ToXYZQUAT(data.oMi[j])
    return Layer(name, shapes, continuous_quaternions(poses), points, line_colour, opacity)


def _colours(model: CollisionModel, ghost: bool) -> dict[str, str]:
    """Each body's colour by name: arm links, other robot bodies and beams apart, or all the twin's."""
    colours = {body.name: COLOURS["link" if body.arm else "base"] for body in model.links}
    colours |= {beam.name: COLOURS["beam"] for beam in model.beams}
    return {name: COLOURS["ghost"] for name in colours} if ghost else colours


def build_scene(run: RunFolder, max_frames: int = MAX_FRAMES) -> Scene:
    """The scene of ``run`` at its plan samples (at most ``max_frames`` of them)."""
    setup, plan, verification = run.setup, run.plan, run.verification
    robot, model = setup.robot, setup.collision
    keep = sample_indices(len(plan["t"]), max_frames)
    t = plan["t"][keep]
    q_plan = plan["q"][keep]
    arm_q = robot.arm_q_indices
    configurations = {}
    for key in ("q_ground", "q_space"):
        q = q_plan.copy()
        q[:, arm_q] = _interpolate(t, verification["t"], verification[key])
        configurations[key] = q
    suspension_q = plan["suspension_q"][keep]
    ground = _layer("robot", robot.model, robot_shapes(robot, model.links, _colours(model, False)),
                    configurations["q_ground"], COLOURS["skeleton"])
    ghost = _layer("ghost", robot.model, robot_shapes(robot, model.links, _colours(model, True)),
                   configurations["q_space"], COLOURS["ghost"], GHOST_OPACITY)
    suspension = rig_model(setup.arms)
    rig = _layer("rig", suspension, rig_shapes(suspension, setup.arms, model.beams, _colours(model, False)),
                 suspension_q, COLOURS["skeleton"])
    tops = [rig.shapes.frame_point(suspension.getFrameId(setup.arms[w.suspension].frame_names[w.point - 1]))
            for w in model.wires]
    bottoms = [ground.shapes.frame_point(robot.frame_id(w.gimbal)) for w in model.wires]
    wires = Wires(names=tuple(str(name) for name in plan["wire_names"]), bodies=tuple(w.name for w in model.wires),
                  top_m=rig.points_m[:, tops],
                  bottom_m=ground.points_m[:, bottoms], radius_m=np.array([w.radius_m for w in model.wires]),
                  tension_N=_interpolate(t, verification["t"], verification["wire_tension_ground"]),
                  planned_N=plan["wire_tension"][keep], nominal_N=np.asarray(setup.nominal_tensions_N, float))
    low, high = layer_bounds(ground)
    distances = CollisionScene(robot, setup.arms, setup.rig, model).distances(configurations["q_ground"],
                                                                              suspension_q)
    error = np.abs(configurations["q_space"][:, arm_q] - configurations["q_ground"][:, arm_q]).max(axis=1)
    return Scene(t_s=t, robot=ground, ghost=ghost, rig=rig, wires=wires,
                 ghost_offset_m=np.array([-(high[0] - low[0] + GHOST_GAP_M), 0.0, 0.0]), joint_error_rad=error,
                 distances=distances)


def to_world(poses: np.ndarray, local: np.ndarray) -> np.ndarray:
    """Points ``local`` (n, 3) in the frames ``poses`` (..., 7: position, unit quaternion x y z w) → W (..., n, 3)."""
    u, w = poses[..., None, 3:6], poses[..., None, 6:7]
    turn = 2.0 * np.cross(u, local)
    return poses[..., None, :3] + local + w * turn + np.cross(u, turn)


def capsule_ends(layer: Layer) -> np.ndarray:
    """The ends of ``layer``'s capsules in W at every sample, m, (K, n_capsules, 2, 3)."""
    ends = [to_world(layer.poses[:, c.pose], np.array([c.start_m, c.end_m])) for c in layer.shapes.capsules]
    return np.stack(ends, axis=1) if ends else np.zeros((len(layer.poses), 0, 2, 3))


def box_corners(layer: Layer) -> np.ndarray:
    """The corners of ``layer``'s boxes in W at every sample, m, (K, n_boxes, 8, 3), ordered x, y, z from - to +."""
    corners = []
    for box in layer.shapes.boxes:
        local = to_world(np.array([*box.centre_m, *box.rotation_xyzw]), _BOX_CORNERS * np.array(box.half_m))
        corners.append(to_world(layer.poses[:, box.pose], local))
    return np.stack(corners, axis=1) if corners else np.zeros((len(layer.poses), 0, 8, 3))


def layer_bounds(layer: Layer, offset_m: np.ndarray | float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Lowest and highest corner (3,) of a W-aligned box holding ``layer`` (shifted by ``offset_m``) at every
    sample: its solids and its skeleton, m."""
    radii = np.array([c.radius_m for c in layer.shapes.capsules])[None, :, None, None]
    ends = capsule_ends(layer)
    points = [layer.points_m.reshape(-1, 3), (ends - radii).reshape(-1, 3), (ends + radii).reshape(-1, 3),
              box_corners(layer).reshape(-1, 3)]
    every = np.concatenate(points) + offset_m
    if not every.size:
        return np.zeros(3) + offset_m, np.zeros(3) + offset_m
    return every.min(axis=0), every.max(axis=0)


def scene_bounds(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """Lowest and highest corner (3,) of a W-aligned box holding the scene at every sample and the origin, m."""
    boxes = [layer_bounds(scene.robot), layer_bounds(scene.rig), layer_bounds(scene.ghost, scene.ghost_offset_m),
             (np.zeros(3), np.zeros(3))]
    return np.min([low for low, _ in boxes], axis=0), np.max([high for _, high in boxes], axis=0)
