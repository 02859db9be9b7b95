"""Parameters of the space robot (base and two arms) and of the paper's 2-link arm.

Defaults from the paper or assumed; each field's line in the class docstring
gives the unit and the source (see :mod:`dynamics.params`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from dynamics.params.checks import (
    as_float_tuples,
    check_below,
    check_finite,
    check_length,
    check_non_negative,
    check_positive,
    fail,
)
from dynamics.params.units import STANDARD_GRAVITY

N_ARM_JOINTS = 6


@dataclass(frozen=True)
class ArmParams:
    """One 3-link, 6-DOF manipulator arm driven by direct-drive (DD) motors.

    Joints: J1 shoulder yaw, J2 shoulder pitch, link 1, J3 elbow pitch, link 2,
    J4 wrist roll and J5 wrist pitch (both at the wrist), link 3 (the tip arm),
    J6 tool roll at the tip.  At zero joint angles the arm points along the
    mount frame's +x; J1 turns about z, J2/J3/J5 about y, J4/J6 about x.

    Fields:
    - link_lengths_m: J2→J3, J3→J5, J5→J6 in m; assumed split of the paper's 1.4 m.
    - length_m: arm length J2→tip in m; paper Sec. III.A (1.4 m).
    - mass_kg: arm mass including the DD motors in kg; paper Sec. III.A (25 kg).
    - motor_masses_kg: DD motor of J1..J6 in kg, a point mass on its joint,
      moving with the joint's child body; assumed.
    - link_masses_kg: uniform rods of links 1..3 in kg, on the joint-to-joint
      lines; assumed.
    - tool_mass_kg: tool flange at the tip, on the J6 axis, in kg; assumed.
    - counterbalance_offset_m: distance of the counterbalance behind J5 along
      link 3 in m; assumed.  Its mass is derived so that the tip arm's centre of
      mass lies exactly on J5 (paper Sec. III.A, Fig. 4).
    - link_radius_m: rod radius for the link inertias in m; assumed.
    - motor_radius_m: radius of a motor (solid sphere) for its inertia in m; assumed.
    - collision_radii_m: radius in m of the capsule around links 1..3 (collision and visual
      geometry: J2→J3, J3→J5, and link 3 from its counterbalance to the tip); assumed
      equal to the motor radius, so the capsules' end caps cover the DD motors at the joints.
    - torque_limits_Nm: DD peak torque per joint in N·m; assumed so that the
      arm cannot hold itself in 1 g (J2 and J3 saturate) but moves freely in 0 g.
    - speed_limits_rad_s: DD speed limit per joint in rad/s; assumed.
    - position_lower_rad, position_upper_rad: joint ranges in rad; assumed.
    """

    link_lengths_m: tuple[float, ...] = (0.5, 0.5, 0.4)
    length_m: float = 1.4
    mass_kg: float = 25.0
    motor_masses_kg: tuple[float, ...] = (3.5, 3.5, 2.5, 1.5, 1.5, 1.0)
    link_masses_kg: tuple[float, ...] = (4.0, 2.5, 1.5)
    tool_mass_kg: float = 0.5
    counterbalance_offset_m: float = 0.3
    link_radius_m: float = 0.04
    motor_radius_m: float = 0.06
    torque_limits_Nm: tuple[float, ...] = (40.0, 40.0, 25.0, 10.0, 10.0, 5.0)
    speed_limits_rad_s: tuple[float, ...] = (2.0, 2.0, 2.0, 3.0, 3.0, 3.0)
    position_lower_rad: tuple[float, ...] = (-2.96, -1.57, -2.6, -2.96, -2.0, -2.96)
    position_upper_rad: tuple[float, ...] = (2.96, 1.57, 2.6, 2.96, 2.0, 2.96)
    collision_radii_m: tuple[float, ...] = (0.06, 0.06, 0.06)

    def __post_init__(self) -> None:
        as_float_tuples(self, "link_lengths_m", "motor_masses_kg", "link_masses_kg", "torque_limits_Nm",
                        "speed_limits_rad_s", "position_lower_rad", "position_upper_rad", "collision_radii_m")
        check_finite(self)
        check_length(self, "link_lengths_m", 3)
        check_length(self, "link_masses_kg", 3)
        check_length(self, "collision_radii_m", 3)
        for name in ("motor_masses_kg", "torque_limits_Nm", "speed_limits_rad_s",
                     "position_lower_rad", "position_upper_rad"):
            check_length(self, name, N_ARM_JOINTS)
        check_positive(self, "link_lengths_m", "length_m", "mass_kg", "link_radius_m",
                        "motor_radius_m", "counterbalance_offset_m", "torque_limits_Nm",
                        "speed_limits_rad_s", "collision_radii_m")
        check_non_negative(self, "motor_masses_kg", "link_masses_kg", "tool_mass_kg")
        if abs(sum(self.link_lengths_m) - self.length_m) > 1e-9:
            fail(self, "link_lengths_m", self.link_lengths_m,
                  f"must sum to length_m = {self.length_m} m, sum to {sum(self.link_lengths_m)} m")
        check_below(self, "position_lower_rad", "position_upper_rad")
        total = self.component_mass_kg
        if abs(total - self.mass_kg) > 1e-9:
            fail(self, "mass_kg", self.mass_kg,
                  f"must equal the sum of motors, links, tool and counterbalance, {total:.6g} kg")

    @property
    def counterbalance_mass_kg(self) -> float:
        """Counterbalance mass in kg putting the tip arm's centre of mass on J5."""
        l3 = self.link_lengths_m[2]
        moment = self.link_masses_kg[2] * l3 / 2.0 + (self.motor_masses_kg[5] + self.tool_mass_kg) * l3
        return moment / self.counterbalance_offset_m

    @property
    def component_mass_kg(self) -> float:
        """Sum of motors, links, tool and counterbalance in kg."""
        return (sum(self.motor_masses_kg) + sum(self.link_masses_kg) + self.tool_mass_kg
                + self.counterbalance_mass_kg)

    @property
    def tip_arm_mass_kg(self) -> float:
        """Mass moving with link 3 (J5 motor excluded) in kg: rod, counterbalance, J6 motor, tool."""
        return (self.link_masses_kg[2] + self.counterbalance_mass_kg + self.motor_masses_kg[5]
                + self.tool_mass_kg)

    @property
    def lumped_mass_at_j3_kg(self) -> float:
        """Mass whose weight acts at J3 in kg: J3 motor and half of links 1 and 2."""
        return self.motor_masses_kg[2] + 0.5 * (self.link_masses_kg[0] + self.link_masses_kg[1])

    @property
    def lumped_mass_at_j5_kg(self) -> float:
        """Mass whose weight acts at J5 in kg: J4, J5 motors, half of link 2, the tip arm."""
        return (self.motor_masses_kg[3] + self.motor_masses_kg[4] + 0.5 * self.link_masses_kg[1]
                + self.tip_arm_mass_kg)


@dataclass(frozen=True)
class BaseParams:
    """Base (main body) of the space robot.

    Its frame B has its origin at the centre of the base-mount flange (the
    origin of W at the home pose), z up, x towards the arms' workspace.

    Fields:
    - mass_kg: base mass in kg; assumed (the paper gives none): a satellite
      mock-up several times heavier than both arms.
    - size_m: box dimensions (x, y, z) in m for the inertia and for the collision and
      visual box; assumed.
    - com_m: centre of mass in B, in m, and the centre of that box; assumed at the box centre.
    - shoulder_left_m, shoulder_right_m: shoulder points (J1 ∩ J2) in B, in m;
      assumed, arms mirrored about the x-z plane.
    """

    mass_kg: float = 150.0
    size_m: tuple[float, ...] = (0.8, 1.0, 0.8)
    com_m: tuple[float, ...] = (0.0, 0.0, 0.5)
    shoulder_left_m: tuple[float, ...] = (0.45, 0.3, 1.0)
    shoulder_right_m: tuple[float, ...] = (0.45, -0.3, 1.0)

    def __post_init__(self) -> None:
        for name in ("size_m", "com_m", "shoulder_left_m", "shoulder_right_m"):
            as_float_tuples(self, name)
            check_length(self, name, 3)
        check_finite(self)
        check_positive(self, "mass_kg", "size_m")


@dataclass(frozen=True)
class RobotParams:
    """The dual-arm space robot: a base and two identical arms (left, right)."""

    base: BaseParams = field(default_factory=BaseParams)
    arm: ArmParams = field(default_factory=ArmParams)


@dataclass(frozen=True)
class TwoLinkParams:
    """The paper's experiment model (Fig. 8, Eqs. 27-30): a fixed-base 2-link arm
    moving in a vertical plane, joints about horizontal axes (W y), wires at
    joint 2 and at the tip.  θ = 0 is the horizontal, outstretched arm along +x.

    Fields:
    - link_lengths_m: l1, l2 in m; the paper's 1.4 m arm split so that the 0 g
      response to a torque on joint 2 alone gives θ1/θ2 = −0.32/0.78 (paper
      Fig. 9; fitted in studies/fig09.py).
    - link_masses_kg: uniform rods m_l1, m_l2 in kg; assumed.
    - joint2_mass_kg: m1, the motor of joint 2 (a point mass at joint 2) in kg; assumed.
    - tip_mass_kg: m2, the mass at the tip (a point) in kg; assumed.
    - torque_limits_Nm, speed_limits_rad_s: joint 1 and 2 limits; assumed.
    - position_lower_rad, position_upper_rad: joint 1 and 2 ranges in rad (θ as above); assumed.
    - shoulder_height_m: height of joint 1 above the floor in m; assumed.
    - link_radius_m: rod radius for the link inertias in m; assumed.
    - collision_radii_m: radius in m of the capsule around links 1 and 2 (collision and
      visual geometry of the URDF); assumed.
    """

    link_lengths_m: tuple[float, ...] = (0.68, 0.72)
    link_masses_kg: tuple[float, ...] = (4.0, 4.0)
    joint2_mass_kg: float = 4.0
    tip_mass_kg: float = 6.0
    torque_limits_Nm: tuple[float, ...] = (40.0, 25.0)
    speed_limits_rad_s: tuple[float, ...] = (2.0, 2.0)
    position_lower_rad: tuple[float, ...] = (-1.57, -2.6)
    position_upper_rad: tuple[float, ...] = (1.57, 2.6)
    shoulder_height_m: float = 1.0
    link_radius_m: float = 0.04
    collision_radii_m: tuple[float, ...] = (0.05, 0.05)

    def __post_init__(self) -> None:
        for name in ("link_lengths_m", "link_masses_kg", "torque_limits_Nm", "speed_limits_rad_s",
                     "position_lower_rad", "position_upper_rad", "collision_radii_m"):
            as_float_tuples(self, name)
            check_length(self, name, 2)
        check_finite(self)
        check_positive(self, "link_lengths_m", "link_masses_kg", "torque_limits_Nm",
                        "speed_limits_rad_s", "shoulder_height_m", "link_radius_m", "collision_radii_m")
        check_non_negative(self, "joint2_mass_kg", "tip_mass_kg")
        check_below(self, "position_lower_rad", "position_upper_rad")

    def constant_tensions_N(self, gravity_m_s2: float = STANDARD_GRAVITY) -> tuple[float, float]:
        """Gravity-cancelling tensions (t1 at joint 2, t2 at the tip) in N, paper Eq. 30."""
        ml1, ml2 = self.link_masses_kg
        return ((self.joint2_mass_kg + ml1 / 2.0 + ml2 / 2.0) * gravity_m_s2,
                (self.tip_mass_kg + ml2 / 2.0) * gravity_m_s2)
