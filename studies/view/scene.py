"""The scene of a run: simple shapes for the robot, its space twin and the rig, and where they are.

Shapes come from the Pinocchio models: a cylinder per link between consecutive joint origins,
a sphere per joint, gimbal and end effector, the inertia-equivalent box of a free-flying base
(a pedestal under a fixed one), and boxes for each suspension arm's two beams and carriages.
Their places at each sample come from forward kinematics: the ground robot from the ground
simulation's joint angles (``verification.npz`` ``q_ground``), its translucent space twin from
``q_space`` (both with the plan's base pose), the suspension arms from the plan's
``suspension_q``; the wires run from the suspension points to the ground robot's gimbals.
Everything is in frame W (m, z up).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from dynamics.robot import RobotModel
from dynamics.suspension import CARRIAGE_SIDE_M, SuspensionArm
from studies.view.run import RunFolder

MAX_FRAMES = 2000
"""Most samples a scene keeps; a longer run is subsampled evenly (first and last kept)."""

LINK_RADIUS_M, JOINT_RADIUS_M, GIMBAL_RADIUS_M, EE_RADIUS_M = 0.035, 0.05, 0.03, 0.04
"""Drawn radii of links, joints, gimbals and end effectors, m (shapes only, no physics)."""

BEAM_SECTION_M, MAST_HEIGHT_M, PEDESTAL_SIDE_M = 0.05, 0.5, 0.12
"""Suspension beam section, mast above each suspension arm's axis, pedestal side, m."""

CAMERA_DIRECTION_W = np.array([0.55, -1.0, 0.6])
"""From the scene's centre towards the viewer at the start, in W (front right, above)."""

GHOST_GAP_M, GHOST_OPACITY = 0.6, 0.35
"""Clearance between the ground robot and its space twin drawn beside it along -x, m; the twin's opacity."""

TENSION_SPAN_MIN = 0.02
"""Least half-width of the tension colour map, as a share of the largest nominal tension."""

COLOURS = {"link": "#e07b24", "joint": "#3a3f47", "gimbal": "#f2c81f", "ee": "#c0392b", "base": "#8fa3b8",
           "pedestal": "#6b7078", "beam": "#4f6d8f", "carriage": "#2f4560", "pulley": "#f2c81f",
           "ghost": "#39b8e6"}
"""Shape colours (CSS hex)."""


@dataclass(frozen=True)
class Segment:
    """A cylinder of radius ``radius_m`` between points ``a`` and ``b`` of its layer."""

    a: int
    b: int
    radius_m: float
    colour: str


@dataclass(frozen=True)
class Sphere:
    """A sphere of radius ``radius_m`` at point ``point`` of its layer."""

    point: int
    radius_m: float
    colour: str


@dataclass(frozen=True)
class Box:
    """A box of sides ``size_m`` (3,) centred at ``centre_m`` (3,) and turned by ``rotation_xyzw`` (4,) in the
    frame of pose ``pose`` of its layer, or in W where ``pose`` is None (a fixed box)."""

    pose: int | None
    size_m: tuple[float, float, float]
    centre_m: tuple[float, float, float]
    rotation_xyzw: tuple[float, float, float, float]
    colour: str


@dataclass(frozen=True)
class Layer:
    """A group of shapes that move together: ``points_m`` (K, P, 3) and ``poses`` (K, B, 7: position m,
    quaternion x y z w) in W at each sample; ``opacity`` in [0, 1]."""

    name: str
    points_m: np.ndarray
    poses: np.ndarray
    segments: tuple[Segment, ...]
    spheres: tuple[Sphere, ...]
    boxes: tuple[Box, ...]
    opacity: float = 1.0


@dataclass(frozen=True)
class Wires:
    """The wires: ``top_m``, ``bottom_m`` (K, nw, 3) suspension points and ground gimbals in W;
    ``tension_N`` (K, nw) of the ground simulation, ``planned_N`` (K, nw) of the plan, ``nominal_N`` (nw,)."""

    names: tuple[str, ...]
    top_m: np.ndarray
    bottom_m: np.ndarray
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
    (drawn shifted by ``ghost_offset_m`` (3,) m), the rig, the wires, and ``joint_error_rad`` (K,),
    the largest |q_space − q_ground| over the arm joints."""

    t_s: np.ndarray
    robot: Layer
    ghost: Layer
    rig: Layer
    wires: Wires
    ghost_offset_m: np.ndarray
    joint_error_rad: np.ndarray


_IDENTITY = (0.0, 0.0, 0.0, 1.0)


def _triple(vector: np.ndarray) -> tuple[float, float, float]:
    """A 3-vector as a tuple of floats."""
    return float(vector[0]), float(vector[1]), float(vector[2])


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


def _equivalent_box(inertia: pin.Inertia) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
    """Sides (m) and rotation (x y z w) of the uniform box with the body's mass and inertia at its centre,
    each side at least :data:`PEDESTAL_SIDE_M` (a massless body gets that cube)."""
    matrix = inertia.inertia
    if np.allclose(matrix, np.diag(np.diag(matrix))):
        moments, axes = np.diag(matrix).copy(), np.eye(3)
    else:
        moments, axes = np.linalg.eigh(matrix)
        if np.linalg.det(axes) < 0.0:
            axes[:, 0] = -axes[:, 0]
    mass = max(inertia.mass, 1e-9)
    squares = [6.0 * (moments.sum() - 2.0 * moments[i]) / mass for i in range(3)]
    sides = [float(np.sqrt(max(square, PEDESTAL_SIDE_M ** 2))) for square in squares]
    x, y, z, w = (float(c) for c in pin.Quaternion(axes).coeffs())
    return (sides[0], sides[1], sides[2]), (x, y, z, w)


def _pedestal(top_W: np.ndarray, colour: str) -> Box:
    """A fixed column from the floor (z = 0) up to the point ``top_W`` (3,) m."""
    x, y, height = (float(c) for c in top_W)
    return Box(None, (PEDESTAL_SIDE_M, PEDESTAL_SIDE_M, height), (x, y, height / 2.0), _IDENTITY, colour)


class _RobotShapes:
    """The shapes of a robot and the joints and frames they hang on; ``ghost``: its space twin (one colour,
    no mount under a free-flying base).  Points: the non-free-flyer joints' origins, then the gimbal and
    end-effector frames; poses: the free-flyer joints."""

    def __init__(self, robot: RobotModel, q0: np.ndarray, ghost: bool) -> None:
        model = robot.model
        free = [j for j in range(1, model.njoints) if model.joints[j].shortname() == "JointModelFreeFlyer"]
        self.joints = [j for j in range(1, model.njoints) if j not in free]
        self.frames = [robot.frame_id(name) for name in robot.gimbal_frames + robot.ee_frames]
        self.poses = free
        self.gimbal_points = [len(self.joints) + i for i in range(len(robot.gimbal_frames))]
        self._ghost = ghost
        point = {j: i for i, j in enumerate(self.joints)}
        data = model.createData()
        pin.framesForwardKinematics(model, data, q0)
        segments, boxes, tips = [], [], set()
        for j in self.joints:
            parent = model.parents[j]
            if parent in point and np.linalg.norm(model.jointPlacements[j].translation) > 1e-9:
                segments.append(Segment(point[parent], point[j], LINK_RADIUS_M, self._colour("link")))
            if parent == 0 and data.oMi[j].translation[2] > 0.0:
                boxes.append(_pedestal(data.oMi[j].translation, self._colour("pedestal")))
        for i, f in enumerate(self.frames):
            parent, offset = model.frames[f].parentJoint, model.frames[f].placement.translation
            tip = (parent, *np.round(offset, 6))
            if parent in point and np.linalg.norm(offset) > 1e-9 and tip not in tips:
                tips.add(tip)
                segments.append(Segment(point[parent], len(self.joints) + i, LINK_RADIUS_M, self._colour("link")))
        for b, j in enumerate(free):
            size, rotation = _equivalent_box(model.inertias[j])
            boxes.append(Box(b, size, _triple(model.inertias[j].lever), rotation, self._colour("base")))
            bottom = data.oMi[j].act(model.inertias[j].lever) - [0.0, 0.0, size[2] / 2.0]
            if not ghost and bottom[2] > 0.01:
                boxes.append(_pedestal(bottom, self._colour("pedestal")))
        n_gimbals = len(robot.gimbal_frames)
        self.segments, self.boxes = tuple(segments), tuple(boxes)
        self.spheres = tuple(
            [Sphere(point[j], JOINT_RADIUS_M, self._colour("joint")) for j in self.joints]
            + [Sphere(i, GIMBAL_RADIUS_M, self._colour("gimbal")) for i in self.gimbal_points]
            + [Sphere(len(self.joints) + n_gimbals + i, EE_RADIUS_M, self._colour("ee"))
               for i in range(len(robot.ee_frames))])

    def _colour(self, role: str) -> str:
        return COLOURS["ghost"] if self._ghost else COLOURS[role]

    def layer(self, name: str, robot: RobotModel, q: np.ndarray, opacity: float) -> Layer:
        """The layer with these shapes at the configurations ``q`` (K, nq)."""
        model, data = robot.model, robot.model.createData()
        points = np.empty((len(q), len(self.joints) + len(self.frames), 3))
        poses = np.empty((len(q), len(self.poses), 7))
        for k, qk in enumerate(q):
            pin.framesForwardKinematics(model, data, qk)
            points[k, :len(self.joints)] = [data.oMi[j].translation for j in self.joints]
            points[k, len(self.joints):] = [data.oMf[f].translation for f in self.frames]
            for b, j in enumerate(self.poses):
                poses[k, b] = pin.SE3ToXYZQUAT(data.oMi[j])
        return Layer(name, points, continuous_quaternions(poses), self.segments, self.spheres, self.boxes, opacity)


def _rig_layer(arms: tuple[SuspensionArm, ...], suspension_q: np.ndarray) -> Layer:
    """The suspension arms at the joint positions ``suspension_q`` (K, 4·ns): per arm two beams along the
    prismatic axes, two carriages, a mast above the first axis and a pulley at each suspension point."""
    points = np.empty((len(suspension_q), 2 * len(arms), 3))
    poses = np.empty((len(suspension_q), 4 * len(arms), 7))
    boxes, spheres = [], []
    half = BEAM_SECTION_M / 2.0
    for a, arm in enumerate(arms):
        data, p = arm.model.createData(), arm.params
        frames = [arm.model.getFrameId(name) for name in arm.frame_names]
        for k, q in enumerate(suspension_q[:, 4 * a:4 * a + 4]):
            pin.framesForwardKinematics(arm.model, data, q)
            points[k, 2 * a:2 * a + 2] = [data.oMf[f].translation for f in frames]
            poses[k, 4 * a:4 * a + 4] = [pin.SE3ToXYZQUAT(data.oMi[j]) for j in range(1, 5)]
        length_1, length_2 = p.beam_lengths_m
        pad = CARRIAGE_SIDE_M / 2.0
        side = -1.0 if arm.mount.mirrored else 1.0   # a mirrored mount's carriages sit on its other side
        boxes += [
            Box(4 * a, (BEAM_SECTION_M, length_1, BEAM_SECTION_M), (0.0, length_1 / 2.0, half), _IDENTITY,
                COLOURS["beam"]),
            Box(4 * a + 1, (p.c_sl3_m + p.c_sl4_m + 2 * pad, p.delta_l_m + 2 * pad, 4 * half),
                (side * (p.c_sl4_m - p.c_sl3_m) / 2.0, p.delta_l_m / 2.0, 0.0), _IDENTITY, COLOURS["carriage"]),
            Box(4 * a + 2, (BEAM_SECTION_M, length_2, BEAM_SECTION_M), (0.0, length_2 / 2.0, -half), _IDENTITY,
                COLOURS["beam"]),
            Box(4 * a + 3, (p.c_sl5_m + 2 * pad, 2 * pad, 2 * half), (-side * p.c_sl5_m / 2.0, 0.0, -half), _IDENTITY,
                COLOURS["carriage"]),
            Box(None, (BEAM_SECTION_M, BEAM_SECTION_M, MAST_HEIGHT_M),
                _triple(arm.origin_W + [0.0, 0.0, MAST_HEIGHT_M / 2.0]), _IDENTITY, COLOURS["pedestal"]),
        ]
        spheres += [Sphere(2 * a + i, GIMBAL_RADIUS_M, COLOURS["pulley"]) for i in range(2)]
    return Layer("rig", points, continuous_quaternions(poses), (), tuple(spheres), tuple(boxes))


def build_scene(run: RunFolder, max_frames: int = MAX_FRAMES) -> Scene:
    """The scene of ``run`` at its plan samples (at most ``max_frames`` of them)."""
    robot, plan, verification = run.setup.robot, run.plan, run.verification
    keep = sample_indices(len(plan["t"]), max_frames)
    t = plan["t"][keep]
    q_plan = plan["q"][keep]
    arm_q = robot.arm_q_indices
    configurations = {}
    for key in ("q_ground", "q_space"):
        q = q_plan.copy()
        q[:, arm_q] = _interpolate(t, verification["t"], verification[key])
        configurations[key] = q
    ground_shapes = _RobotShapes(robot, configurations["q_ground"][0], ghost=False)
    ground = ground_shapes.layer("robot", robot, configurations["q_ground"], 1.0)
    ghost_shapes = _RobotShapes(robot, configurations["q_space"][0], ghost=True)
    ghost = ghost_shapes.layer("ghost", robot, configurations["q_space"], GHOST_OPACITY)
    rig = _rig_layer(run.setup.arms, plan["suspension_q"][keep])
    wires = Wires(names=tuple(str(name) for name in plan["wire_names"]), top_m=rig.points_m,
                  bottom_m=ground.points_m[:, ground_shapes.gimbal_points],
                  tension_N=_interpolate(t, verification["t"], verification["wire_tension_ground"]),
                  planned_N=plan["wire_tension"][keep], nominal_N=np.asarray(run.setup.nominal_tensions_N, float))
    extent = np.ptp(ground.points_m[..., 0]) + max((max(box.size_m) for box in ground.boxes if box.pose is not None),
                                                   default=0.0)
    error = np.abs(configurations["q_space"][:, arm_q] - configurations["q_ground"][:, arm_q]).max(axis=1)
    return Scene(t_s=t, robot=ground, ghost=ghost, rig=rig, wires=wires,
                 ghost_offset_m=np.array([-(extent + GHOST_GAP_M), 0.0, 0.0]), joint_error_rad=error)


def box_corners(layer: Layer, k: int) -> np.ndarray:
    """The corners of ``layer``'s boxes at sample ``k`` in W, m, shape (8 · n_boxes, 3)."""
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float) / 2.0
    corners = [np.zeros((0, 3))]
    for box in layer.boxes:
        local = pin.XYZQUATToSE3(np.array([*box.centre_m, *box.rotation_xyzw]))
        frame = local if box.pose is None else pin.XYZQUATToSE3(layer.poses[k, box.pose]) * local
        corners.append((signs * np.array(box.size_m)) @ frame.rotation.T + frame.translation)
    return np.concatenate(corners)


def scene_bounds(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """Lowest and highest corner (3,) of a W-aligned box holding the scene at every sample and the origin, m."""
    last = len(scene.t_s) - 1
    points = np.concatenate([scene.robot.points_m.reshape(-1, 3), scene.rig.points_m.reshape(-1, 3),
                             (scene.ghost.points_m + scene.ghost_offset_m).reshape(-1, 3), np.zeros((1, 3))]
                            + [box_corners(layer, k) + offset for k in (0, last)
                               for layer, offset in ((scene.robot, 0.0), (scene.rig, 0.0),
                                                     (scene.ghost, scene.ghost_offset_m))])
    return points.min(axis=0), points.max(axis=0)
