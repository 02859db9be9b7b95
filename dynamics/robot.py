"""Pinocchio models of the space robot, generated as URDF text from the parameters.

The default robot is written as URDF (:func:`dual_arm_urdf`) and loaded with
Pinocchio's URDF parser, so a user's own URDF can replace it as long as it names
the same frames.  Frames (all prefixed by the arm, ``left/`` or ``right/``):

- ``base``: the base body frame B (origin at the base-mount flange centre).
- ``{arm}/J1`` .. ``{arm}/J6``: joint frames (Pinocchio makes them).
- ``{arm}/gimbal_J3``, ``{arm}/gimbal_J5``: wire attachment gimbals at J3 and J5.
- ``{arm}/ee``: end effector at the tip, on the J6 axis.

Joint axes in each joint's frame: J1 z, J2 y, J3 y, J4 x, J5 y, J6 x; a positive
pitch (rotation about +y) lowers the link.  The DD torque and speed limits are in
the URDF ``<limit>`` tags and therefore in ``model.effortLimit`` and
``model.velocityLimit``.

Geometry (``<collision>`` and ``<visual>``, the same shapes): a capsule around each arm
link (J2→J3, J3→J5, and link 3 from its counterbalance to the tip, radius
``ArmParams.collision_radii_m``), written as a cylinder with a sphere of its radius at
each end because URDF has no capsule; the base is its inertia box.  A user's URDF keeps
its own geometry; :meth:`RobotModel.collision_geometry` loads either with Pinocchio.

Models: :func:`space_robot` (free-flyer base, DESIGN.md (a)), :func:`fixed_base_robot`
(b), :func:`single_arm` (c), :func:`two_link_arm` (d, the paper's Fig. 8).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from dynamics.errors import FrameNotFoundError
from dynamics.params import ArmParams, BaseParams, RobotParams, TwoLinkParams

ARM_NAMES = ("left", "right")
ARM_JOINTS = ("J1", "J2", "J3", "J4", "J5", "J6")
GIMBALS = ("gimbal_J3", "gimbal_J5")
_AXES = {"J1": "0 0 1", "J2": "0 1 0", "J3": "0 1 0", "J4": "1 0 0", "J5": "0 1 0", "J6": "1 0 0"}


@dataclass(frozen=True)
class RobotModel:
    """A Pinocchio model with the names the rest of spacebed needs.

    - model: the immutable ``pinocchio.Model`` (create a ``Data`` per call site).
    - arm_joint_names: actuated arm joints in ``tau`` order.
    - gimbal_frames: wire attachment frames, wire order (arm by arm, J3 then J5).
    - ee_frames: end-effector frames per arm.
    - floating: True if the first joint is a free-flyer.
    - urdf: the URDF text it was built from.
    - urdf_folder: the folder of the URDF file, where its meshes are looked for; None for
      URDF text (meshes then need absolute paths).
    """

    model: pin.Model
    arm_joint_names: tuple[str, ...]
    gimbal_frames: tuple[str, ...]
    ee_frames: tuple[str, ...]
    floating: bool
    urdf: str
    urdf_folder: Path | None = None

    @property
    def arm_v_indices(self) -> np.ndarray:
        """Indices of the arm joints in the velocity vector, shape (n_arm_joints,)."""
        return np.array([self.model.joints[self.model.getJointId(n)].idx_v
                         for n in self.arm_joint_names])

    @property
    def arm_q_indices(self) -> np.ndarray:
        """Indices of the arm joints in the configuration vector, shape (n_arm_joints,)."""
        return np.array([self.model.joints[self.model.getJointId(n)].idx_q
                         for n in self.arm_joint_names])

    def frame_id(self, name: str) -> int:
        """Frame index of ``name``; raises FrameNotFoundError listing the valid frames."""
        if not self.model.existFrame(name):
            raise FrameNotFoundError(name, [f.name for f in self.model.frames])
        return self.model.getFrameId(name)

    def with_gravity(self, gravity_m_s2: float) -> pin.Model:
        """A copy of ``model`` whose gravity is ``(0, 0, -gravity_m_s2)`` m/s² in W
        (``gravity_m_s2 = 0`` for space, 9.81 for the rig); ``model`` is untouched.

        In space the vector is ``+0.0`` throughout, bit-identical to ``pin.Motion.Zero()``
        (kernel cache keys hash its bytes), hence ``0.0 - g`` rather than ``-g``."""
        model = self.model.copy()
        model.gravity = pin.Motion(np.array([0.0, 0.0, 0.0 - float(gravity_m_s2)]), np.zeros(3))
        return model

    def collision_geometry(self) -> pin.GeometryModel:
        """The URDF's ``<collision>`` shapes as a ``pinocchio.GeometryModel`` (one object per
        element, placed in its link's frame); raises ValueError if a mesh cannot be loaded."""
        folders = [] if self.urdf_folder is None else [str(self.urdf_folder)]
        try:
            return pin.buildGeomFromUrdfString(self.model, self.urdf, pin.GeometryType.COLLISION,
                                               package_dirs=folders)
        except (RuntimeError, ValueError) as error:
            raise ValueError(f"the URDF's collision geometry could not be loaded: {error}") from error

    def neutral(self) -> np.ndarray:
        """Neutral configuration (identity base pose, zero joint angles), shape (nq,)."""
        return pin.neutral(self.model)

    def configuration(self, arm_q: Sequence[float], base_q: Sequence[float] | None = None) -> np.ndarray:
        """Full configuration from the arm joint angles (rad, ``tau`` order) and,
        for a floating base, its pose ``[x y z qx qy qz qw]`` in W (m, unit quaternion)."""
        q = self.neutral()
        angles = np.asarray(arm_q, dtype=float)
        if angles.shape != (len(self.arm_joint_names),):
            raise ValueError(f"arm_q has shape {angles.shape}; expected ({len(self.arm_joint_names)},)")
        q[self.arm_q_indices] = angles
        if base_q is not None:
            if not self.floating:
                raise ValueError("base_q given for a fixed-base model")
            q[:7] = np.asarray(base_q, dtype=float)
        return q


def _inertial_xml(inertia: pin.Inertia) -> str:
    c = inertia.lever
    i = inertia.inertia
    return (f'<inertial><origin xyz="{c[0]:.17g} {c[1]:.17g} {c[2]:.17g}" rpy="0 0 0"/>'
            f'<mass value="{inertia.mass:.17g}"/>'
            f'<inertia ixx="{i[0, 0]:.17g}" ixy="{i[0, 1]:.17g}" ixz="{i[0, 2]:.17g}" '
            f'iyy="{i[1, 1]:.17g}" iyz="{i[1, 2]:.17g}" izz="{i[2, 2]:.17g}"/></inertial>')


_CYLINDER_AXIS_TO_X = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
"""Rotation taking Pinocchio's cylinder axis (z) onto +x, exactly."""


def _placed(inertia: pin.Inertia, at: Sequence[float], rotation: np.ndarray | None = None) -> pin.Inertia:
    """``inertia`` (centred at the origin) rotated by ``rotation`` (default none) and moved to ``at`` (m)."""
    return pin.SE3(np.eye(3) if rotation is None else rotation, np.asarray(at, dtype=float)).act(inertia)


def _point_mass(mass: float, radius: float, at: Sequence[float]) -> pin.Inertia:
    """A solid sphere of ``mass`` kg and ``radius`` m centred at ``at`` (m)."""
    return _placed(pin.Inertia.FromSphere(mass, radius), at)


def _rod_along_x(mass: float, radius: float, length: float) -> pin.Inertia:
    """A uniform solid cylinder of ``radius`` m from the origin to ``length`` m along +x."""
    return _placed(pin.Inertia.FromCylinder(mass, radius, length), (length / 2.0, 0.0, 0.0),
                   _CYLINDER_AXIS_TO_X)


def _box(mass: float, size: Sequence[float], at: Sequence[float]) -> pin.Inertia:
    """A uniform solid box of edges ``size`` (x, y, z) m centred at ``at`` (m)."""
    return _placed(pin.Inertia.FromBox(mass, *size), at)


def _total(parts: Iterable[pin.Inertia]) -> pin.Inertia:
    return sum(parts, pin.Inertia.Zero())


def _link(name: str, inertia: pin.Inertia | None = None, shapes: Sequence[str] = ()) -> str:
    """A URDF link with its inertia (if it has mass) and ``shapes``, each as collision and as visual."""
    body = _inertial_xml(inertia) if inertia is not None and inertia.mass > 0.0 else ""
    geometry = "".join(f"<{kind}>{shape}</{kind}>" for kind in ("collision", "visual") for shape in shapes)
    return f'<link name="{name}">{body}{geometry}</link>'


def _origin_xml(xyz: Sequence[float], rpy: str = "0 0 0") -> str:
    return f'<origin xyz="{xyz[0]:.17g} {xyz[1]:.17g} {xyz[2]:.17g}" rpy="{rpy}"/>'


_Z_TO_X_RPY = f"0 {np.pi / 2:.17g} 0"
"""Roll-pitch-yaw turning a URDF cylinder's axis (z) onto +x."""


def capsule_along_x(start_m: float, end_m: float, radius_m: float) -> list[str]:
    """URDF shapes of a capsule of ``radius_m`` around the link's x axis from ``start_m`` to
    ``end_m`` (m): a cylinder and a sphere of its radius at each end."""
    middle, length = (start_m + end_m) / 2.0, end_m - start_m
    cylinder = (f'{_origin_xml((middle, 0.0, 0.0), _Z_TO_X_RPY)}'
                f'<geometry><cylinder radius="{radius_m:.17g}" length="{length:.17g}"/></geometry>')
    spheres = [f'{_origin_xml((x, 0.0, 0.0))}<geometry><sphere radius="{radius_m:.17g}"/></geometry>'
               for x in (start_m, end_m)]
    return [cylinder, *spheres]


def _box_shape(size: Sequence[float], at: Sequence[float]) -> str:
    return f'{_origin_xml(at)}<geometry><box size="{size[0]:.17g} {size[1]:.17g} {size[2]:.17g}"/></geometry>'


def arm_link_capsules(arm: ArmParams) -> dict[str, tuple[float, float, float]]:
    """The capsule of each arm link along its frame's x axis, (start m, end m, radius m), by body name."""
    l1, l2, l3 = arm.link_lengths_m
    r1, r2, r3 = arm.collision_radii_m
    return {"link1": (0.0, l1, r1), "link2": (0.0, l2, r2), "link3": (-arm.counterbalance_offset_m, l3, r3)}


def _joint(name: str, kind: str, parent: str, child: str, xyz: Sequence[float],
           axis: str = "", limit: str = "") -> str:
    axis_xml = f'<axis xyz="{axis}"/>' if axis else ""
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{xyz[0]:.17g} {xyz[1]:.17g} {xyz[2]:.17g}" rpy="0 0 0"/>{axis_xml}{limit}</joint>')


def arm_link_inertias(arm: ArmParams) -> dict[str, pin.Inertia]:
    """Inertia of each arm body in its joint frame (body name without the arm prefix)."""
    l1, l2, l3 = arm.link_lengths_m
    m = arm.motor_masses_kg
    r_motor, r_link = arm.motor_radius_m, arm.link_radius_m
    origin = (0.0, 0.0, 0.0)
    return {
        "shoulder_yaw": _point_mass(m[0], r_motor, origin),
        "link1": _total([_point_mass(m[1], r_motor, origin),
                         _rod_along_x(arm.link_masses_kg[0], r_link, l1)]),
        "link2": _total([_point_mass(m[2], r_motor, origin),
                         _rod_along_x(arm.link_masses_kg[1], r_link, l2)]),
        "wrist": _point_mass(m[3], r_motor, origin),
        "link3": _total([_point_mass(m[4], r_motor, origin),
                         _rod_along_x(arm.link_masses_kg[2], r_link, l3),
                         _point_mass(arm.counterbalance_mass_kg, r_motor,
                                     (-arm.counterbalance_offset_m, 0.0, 0.0))]),
        "tool": _point_mass(m[5] + arm.tool_mass_kg, r_motor, origin),
    }


def _arm_urdf(arm: ArmParams, prefix: str, parent: str, shoulder: Sequence[float]) -> list[str]:
    l1, l2, l3 = arm.link_lengths_m
    inertias = arm_link_inertias(arm)
    capsules = arm_link_capsules(arm)
    chain = [("J1", parent, "shoulder_yaw", shoulder), ("J2", "shoulder_yaw", "link1", (0, 0, 0)),
             ("J3", "link1", "link2", (l1, 0, 0)), ("J4", "link2", "wrist", (l2, 0, 0)),
             ("J5", "wrist", "link3", (0, 0, 0)), ("J6", "link3", "tool", (l3, 0, 0))]
    parts = []
    for i, (joint, parent_link, child, xyz) in enumerate(chain):
        parent_name = parent_link if parent_link == parent else f"{prefix}/{parent_link}"
        limit = (f'<limit lower="{arm.position_lower_rad[i]:.17g}" upper="{arm.position_upper_rad[i]:.17g}" '
                 f'effort="{arm.torque_limits_Nm[i]:.17g}" velocity="{arm.speed_limits_rad_s[i]:.17g}"/>')
        shapes = capsule_along_x(*capsules[child]) if child in capsules else []
        parts.append(_link(f"{prefix}/{child}", inertias[child], shapes))
        parts.append(_joint(f"{prefix}/{joint}", "revolute", parent_name, f"{prefix}/{child}", xyz,
                            _AXES[joint], limit))
    for frame, parent_link in (("gimbal_J3", "link2"), ("gimbal_J5", "wrist"), ("ee", "tool")):
        parts.append(_link(f"{prefix}/{frame}"))
        parts.append(_joint(f"{prefix}/{frame}_mount", "fixed", f"{prefix}/{parent_link}",
                            f"{prefix}/{frame}", (0, 0, 0)))
    return parts


def dual_arm_urdf(params: RobotParams = RobotParams(), arms: Sequence[str] = ARM_NAMES) -> str:
    """URDF text of the base with the named arms (``left``, ``right`` or both)."""
    base: BaseParams = params.base
    shoulders = {"left": base.shoulder_left_m, "right": base.shoulder_right_m}
    unknown = [a for a in arms if a not in shoulders]
    if unknown:
        raise ValueError(f"arms = {list(arms)!r}: unknown arm {unknown[0]!r}; allowed: left, right")
    parts = [_link("base", _box(base.mass_kg, base.size_m, base.com_m), [_box_shape(base.size_m, base.com_m)])]
    for arm in arms:
        parts.extend(_arm_urdf(params.arm, arm, "base", shoulders[arm]))
    return '<?xml version="1.0"?>\n<robot name="spacebed_dual_arm">\n  ' + "\n  ".join(parts) + "\n</robot>\n"


def two_link_urdf(params: TwoLinkParams = TwoLinkParams()) -> str:
    """URDF text of the paper's fixed-base 2-link arm (Fig. 8) in the W x-z plane.

    Joints ``J1`` (at the shoulder) and ``J2`` turn about W +y; frames
    ``gimbal_J2`` (wire 1, at joint 2) and ``gimbal_tip`` (wire 2), ``ee`` at the tip; a capsule
    of ``collision_radii_m`` around each link (collision and visual).
    """
    l1, l2 = params.link_lengths_m
    ml1, ml2 = params.link_masses_kg
    r = params.link_radius_m
    link1 = _rod_along_x(ml1, r, l1)
    link2 = _total([_point_mass(params.joint2_mass_kg, r, (0, 0, 0)), _rod_along_x(ml2, r, l2),
                    _point_mass(params.tip_mass_kg, r, (l2, 0, 0))])
    parts = [_link("base")]
    for i, (joint, parent, child, xyz, inertia, length) in enumerate(
            [("J1", "base", "link1", (0, 0, params.shoulder_height_m), link1, l1),
             ("J2", "link1", "link2", (l1, 0, 0), link2, l2)]):
        limit = (f'<limit lower="{params.position_lower_rad[i]:.17g}" '
                 f'upper="{params.position_upper_rad[i]:.17g}" effort="{params.torque_limits_Nm[i]:.17g}" '
                 f'velocity="{params.speed_limits_rad_s[i]:.17g}"/>')
        parts.append(_link(child, inertia, capsule_along_x(0.0, length, params.collision_radii_m[i])))
        parts.append(_joint(joint, "revolute", parent, child, xyz, "0 1 0", limit))
    for frame, xyz in (("gimbal_J2", (0, 0, 0)), ("gimbal_tip", (l2, 0, 0)), ("ee", (l2, 0, 0))):
        parts.append(_link(frame))
        parts.append(_joint(f"{frame}_mount", "fixed", "link2", frame, xyz))
    return '<?xml version="1.0"?>\n<robot name="spacebed_two_link">\n  ' + "\n  ".join(parts) + "\n</robot>\n"


def _arm_names_in(model: pin.Model) -> tuple[str, ...]:
    return tuple(a for a in ARM_NAMES if model.existJointName(f"{a}/J1"))


def load_urdf(urdf: str | Path, floating: bool) -> RobotModel:
    """Load a dual-arm URDF (text or path) whose frames follow this module's names.

    ``floating`` adds a free-flyer root joint (the space robot).  Raises
    FrameNotFoundError if a gimbal or end-effector frame is missing.
    """
    text = urdf.read_text() if isinstance(urdf, Path) else urdf
    try:
        model = (pin.buildModelFromXML(text, pin.JointModelFreeFlyer()) if floating
                 else pin.buildModelFromXML(text))
    except (RuntimeError, ValueError) as error:
        raise ValueError(f"URDF could not be parsed by Pinocchio: {error}") from error
    arms = _arm_names_in(model)
    if not arms:
        raise ValueError("URDF has no joint named 'left/J1' or 'right/J1'; "
                         "arm joints must be named '{left,right}/J1'..'J6'")
    robot = RobotModel(
        model=model,
        arm_joint_names=tuple(f"{a}/{j}" for a in arms for j in ARM_JOINTS),
        gimbal_frames=tuple(f"{a}/{g}" for a in arms for g in GIMBALS),
        ee_frames=tuple(f"{a}/ee" for a in arms),
        floating=floating,
        urdf=text,
        urdf_folder=urdf.resolve().parent if isinstance(urdf, Path) else None,
    )
    for name in robot.gimbal_frames + robot.ee_frames + robot.arm_joint_names:
        robot.frame_id(name)
    return robot


def space_robot(params: RobotParams = RobotParams()) -> RobotModel:
    """The dual-arm robot on a free-flyer base (space; 6 + 12 DOF)."""
    return load_urdf(dual_arm_urdf(params), floating=True)


def fixed_base_robot(params: RobotParams = RobotParams()) -> RobotModel:
    """The dual-arm robot with the base fixed at W (rig, fixed-base studies)."""
    return load_urdf(dual_arm_urdf(params), floating=False)


def single_arm(params: RobotParams = RobotParams(), arm: str = "left") -> RobotModel:
    """One arm on the fixed base (the base body carries no DOF)."""
    return load_urdf(dual_arm_urdf(params, arms=(arm,)), floating=False)


def two_link_arm(params: TwoLinkParams = TwoLinkParams()) -> RobotModel:
    """The paper's fixed-base 2-link arm in a vertical plane (Fig. 8)."""
    text = two_link_urdf(params)
    model = pin.buildModelFromXML(text)
    robot = RobotModel(model=model, arm_joint_names=("J1", "J2"),
                       gimbal_frames=("gimbal_J2", "gimbal_tip"), ee_frames=("ee",),
                       floating=False, urdf=text)
    for name in robot.gimbal_frames + robot.ee_frames:
        robot.frame_id(name)
    return robot
