"""Which suspension arms serve which robot: the rig set-up of each model.

Wire k of a robot (``robot.gimbal_frames[k]``) hangs from suspension arm
``k // 2`` of the tuple returned here, suspension point ``k % 2 + 1``.
"""

from __future__ import annotations

from dynamics.params import RigParams, SuspensionMount
from dynamics.robot import RobotModel
from dynamics.suspension import SuspensionArm, suspension_arms

TWO_LINK_MOUNT = SuspensionMount(x_m=-0.45, y_m=0.0)
"""Suspension frame for the paper's 2-link arm (shoulder at W x = 0, plane y = 0):
0.45 m behind the shoulder, pointing along +x; assumed like the dual-arm mounts."""


def suspension_for(robot: RobotModel, rig: RigParams) -> tuple[SuspensionArm, ...]:
    """Suspension arms for ``robot``'s wires, in wire order (one arm per two wires)."""
    if robot.gimbal_frames == ("gimbal_J2", "gimbal_tip"):
        return (SuspensionArm(rig.suspension_arm, TWO_LINK_MOUNT, rig.suspension_height_m, "left",
                              rig.gravity_m_s2),)
    arms = suspension_arms(rig)
    names = [frame.split("/")[0] for frame in robot.gimbal_frames[::2]]
    return tuple(arms[name] for name in names)
