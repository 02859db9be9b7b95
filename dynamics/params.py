"""Parameters of the space robot, the ground test bed and the paper's 2-link arm.

Every parameter set is a frozen dataclass whose defaults come from the paper
(Ground-Based Simulation of Space Manipulators Using Test Bed with Suspension
System) or are assumed values; each field's line in the class docstring gives
the unit and the source.  SI units throughout: m, kg, s, rad, N, N·m.
Tensions are in N; the paper's "15 kg" is 15 kgf = 147.1 N.

Invalid values raise :class:`ValueError` naming the class, the field, the value
and what is allowed.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, fields

STANDARD_GRAVITY = 9.81
"""Gravity on the rig floor, m/s² (DESIGN.md §1)."""

KGF_IN_N = 9.80665
"""One kilogram-force in N (the paper quotes tensions in kg)."""

N_ARM_JOINTS = 6
N_SUSPENSION_JOINTS = 4


def kgf_to_newton(kgf: float) -> float:
    """Convert kilogram-force to N."""
    return kgf * KGF_IN_N


def newton_to_kgf(newton: float) -> float:
    """Convert N to kilogram-force (only for comparison with the paper)."""
    return newton / KGF_IN_N


def _fail(obj: object, name: str, value: object, allowed: str) -> None:
    raise ValueError(f"{type(obj).__name__}.{name} = {value!r}: {allowed}")


def _check_finite(obj: object) -> None:
    for f in fields(obj):  # type: ignore[arg-type]
        value = getattr(obj, f.name)
        items = value if isinstance(value, tuple) else (value,)
        for item in items:
            if isinstance(item, float) and not math.isfinite(item):
                _fail(obj, f.name, value, "must be finite")


def _check_positive(obj: object, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        items = value if isinstance(value, tuple) else (value,)
        if any(item <= 0.0 for item in items):
            _fail(obj, name, value, "must be > 0")


def _check_non_negative(obj: object, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        items = value if isinstance(value, tuple) else (value,)
        if any(item < 0.0 for item in items):
            _fail(obj, name, value, "must be >= 0")


def _check_length(obj: object, name: str, n: int) -> None:
    value = getattr(obj, name)
    if len(value) != n:
        _fail(obj, name, value, f"must have {n} entries, has {len(value)}")


def _floats(values: Sequence[float]) -> tuple[float, ...]:
    return tuple(float(v) for v in values)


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

    def __post_init__(self) -> None:
        for name in ("link_lengths_m", "motor_masses_kg", "link_masses_kg", "torque_limits_Nm",
                     "speed_limits_rad_s", "position_lower_rad", "position_upper_rad"):
            object.__setattr__(self, name, _floats(getattr(self, name)))
        _check_finite(self)
        _check_length(self, "link_lengths_m", 3)
        _check_length(self, "link_masses_kg", 3)
        for name in ("motor_masses_kg", "torque_limits_Nm", "speed_limits_rad_s",
                     "position_lower_rad", "position_upper_rad"):
            _check_length(self, name, N_ARM_JOINTS)
        _check_positive(self, "link_lengths_m", "length_m", "mass_kg", "link_radius_m",
                        "motor_radius_m", "counterbalance_offset_m", "torque_limits_Nm",
                        "speed_limits_rad_s")
        _check_non_negative(self, "motor_masses_kg", "link_masses_kg", "tool_mass_kg")
        if abs(sum(self.link_lengths_m) - self.length_m) > 1e-9:
            _fail(self, "link_lengths_m", self.link_lengths_m,
                  f"must sum to length_m = {self.length_m} m, sum to {sum(self.link_lengths_m)} m")
        for i, (lo, hi) in enumerate(zip(self.position_lower_rad, self.position_upper_rad)):
            if not lo < hi:
                _fail(self, "position_lower_rad", self.position_lower_rad,
                      f"entry {i} ({lo}) must be below position_upper_rad[{i}] ({hi})")
        total = self.component_mass_kg
        if abs(total - self.mass_kg) > 1e-9:
            _fail(self, "mass_kg", self.mass_kg,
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
    - size_m: box dimensions (x, y, z) in m for the inertia; assumed.
    - com_m: centre of mass in B, in m; assumed at the box centre.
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
            object.__setattr__(self, name, _floats(getattr(self, name)))
            _check_length(self, name, 3)
        _check_finite(self)
        _check_positive(self, "mass_kg", "size_m")


@dataclass(frozen=True)
class RobotParams:
    """The dual-arm space robot: a base and two identical arms (left, right)."""

    base: BaseParams = field(default_factory=BaseParams)
    arm: ArmParams = field(default_factory=ArmParams)


@dataclass(frozen=True)
class WireParams:
    """Suspension wires and their tension sensors (paper Sec. III.B, Fig. 5).

    Fields:
    - sensor_min_N, sensor_max_N: tension sensor range in N; paper: reliable
      below 15 kg, i.e. 0..147.1 N.
    - taut_margin_N: margin kept from both ends of the sensor range in N, so
      that a wire stays taut and its sensor linear; assumed 0.5 kgf.
    """

    sensor_min_N: float = 0.0
    sensor_max_N: float = kgf_to_newton(15.0)
    taut_margin_N: float = kgf_to_newton(0.5)

    def __post_init__(self) -> None:
        _check_finite(self)
        _check_non_negative(self, "sensor_min_N", "taut_margin_N")
        if self.sensor_max_N - self.sensor_min_N <= 2.0 * self.taut_margin_N:
            _fail(self, "sensor_max_N", self.sensor_max_N,
                  f"must exceed sensor_min_N + 2·taut_margin_N = "
                  f"{self.sensor_min_N + 2 * self.taut_margin_N:.4g} N")

    @property
    def usable_min_N(self) -> float:
        """Lowest tension allowed in operation, in N."""
        return self.sensor_min_N + self.taut_margin_N

    @property
    def usable_max_N(self) -> float:
        """Highest tension allowed in operation, in N."""
        return self.sensor_max_N - self.taut_margin_N


@dataclass(frozen=True)
class TensionLoopParams:
    """Constant-tension servo of one wire (paper Sec. III.B and Fig. 14).

    The closed loop is second order: the tension error responds to the
    disturbance of the wire pay-out through ``ω²/(s² + 2ζωs + ω²)``.

    Fields:
    - natural_frequency_hz: closed-loop natural frequency in Hz; paper Fig. 14 (7.8 Hz).
    - damping_ratio: closed-loop damping ratio (-); assumed 0.1, a light damping
      as the sharp peak of Fig. 14 suggests (spectral peak then at 7.7 Hz).
    - effective_mass_kg: inertia of pulleys and take-up reflected to the wire in
      kg; the pay-out acceleration times it disturbs the tension; assumed small
      (the servo hides most of the pulley inertia).
    - pulley_friction_N: Coulomb friction of the pulleys, reflected to the wire,
      in N; assumed.
    - friction_compensation: fraction of the pulley friction the controller
      cancels (0..1); assumed (paper Sec. III.B compensates friction).
    - friction_velocity_m_s: pay-out speed in m/s below which the friction is
      smoothed (tanh) for integration; assumed.
    """

    natural_frequency_hz: float = 7.8
    damping_ratio: float = 0.1
    effective_mass_kg: float = 0.2
    pulley_friction_N: float = 1.0
    friction_compensation: float = 0.95
    friction_velocity_m_s: float = 5e-3

    def __post_init__(self) -> None:
        _check_finite(self)
        _check_positive(self, "natural_frequency_hz", "damping_ratio", "friction_velocity_m_s")
        _check_non_negative(self, "effective_mass_kg", "pulley_friction_N")
        if not 0.0 <= self.friction_compensation <= 1.0:
            _fail(self, "friction_compensation", self.friction_compensation, "must be in [0, 1]")

    @property
    def residual_friction_N(self) -> float:
        """Pulley friction left after compensation, in N (reflected to the wire)."""
        return (1.0 - self.friction_compensation) * self.pulley_friction_N

    @property
    def overshoot(self) -> float:
        """Peak of the loop's step response relative to its final value (-)."""
        zeta = min(self.damping_ratio, 0.999999)
        return 1.0 + math.exp(-zeta * math.pi / math.sqrt(1.0 - zeta**2))

    @property
    def ripple_gain_kg(self) -> float:
        """Worst tension ripple per unit pay-out acceleration, in N/(m/s²) = kg: the
        effective mass times the overshoot (the planner's tension model)."""
        return self.effective_mass_kg * self.overshoot


@dataclass(frozen=True)
class SuspensionArmParams:
    """One overhead 4-DOF suspension arm, an R-P-R-P chain in a horizontal plane.

    Geometry of paper Fig. 6 and Eqs. 15-26 (all assumed values, the paper gives
    none).  Joint 1 (φ_L1) turns about the vertical at ``(-C_sL2, C_s1)`` in the
    suspension frame Σs; prismatic joint 2 (d_sL1) carries suspension point 1 at a
    lateral offset C_sL3; joint 3 (φ_L2) sits at ``d_sL1 + δ_L`` along the first
    prismatic axis and C_sL4 to its side; prismatic joint 4 (d_sL2) carries
    suspension point 2 at a lateral offset C_sL5.

    Fields:
    - c_s1_m, c_sl2_m, c_sl3_m, c_sl4_m, c_sl5_m, delta_l_m: geometry constants
      C_s1, C_sL2, C_sL3, C_sL4, C_sL5 and δ_L in m; assumed.
    - lower, upper: joint ranges (φ_L1 rad, d_sL1 m, φ_L2 rad, d_sL2 m); assumed.
    - speed_limits: joint speed limits (rad/s, m/s, rad/s, m/s); assumed.
    - acceleration_limits: joint acceleration limits (rad/s², m/s², ...); assumed.
    - force_limits: actuator torque/force limits (N·m, N, N·m, N); assumed.
    - beam_masses_kg: masses of beam 1 (turning with φ_L1), carriage 1, beam 2
      (turning with φ_L2), carriage 2, in kg; assumed.
    - beam_lengths_m: lengths of beams 1 and 2 for their inertias in m; assumed.
    - servo_bandwidth_hz: position-loop bandwidth of each joint servo in Hz; assumed.
    - servo_damping_ratio: damping ratio of each joint servo (-); assumed.
    """

    c_s1_m: float = 0.0
    c_sl2_m: float = 0.0
    c_sl3_m: float = 0.05
    c_sl4_m: float = 0.05
    c_sl5_m: float = 0.05
    delta_l_m: float = 0.05
    lower: tuple[float, ...] = (-2.6, 0.10, -2.6, 0.02)
    upper: tuple[float, ...] = (2.6, 1.60, 2.6, 1.20)
    speed_limits: tuple[float, ...] = (2.0, 1.5, 3.0, 1.5)
    acceleration_limits: tuple[float, ...] = (15.0, 10.0, 25.0, 10.0)
    force_limits: tuple[float, ...] = (60.0, 150.0, 30.0, 100.0)
    beam_masses_kg: tuple[float, ...] = (6.0, 2.0, 3.0, 1.5)
    beam_lengths_m: tuple[float, ...] = (1.6, 1.2)
    servo_bandwidth_hz: tuple[float, ...] = (8.0, 8.0, 8.0, 8.0)
    servo_damping_ratio: float = 0.9

    def __post_init__(self) -> None:
        for name in ("lower", "upper", "speed_limits", "acceleration_limits", "force_limits",
                     "beam_masses_kg", "servo_bandwidth_hz"):
            object.__setattr__(self, name, _floats(getattr(self, name)))
            _check_length(self, name, N_SUSPENSION_JOINTS)
        object.__setattr__(self, "beam_lengths_m", _floats(self.beam_lengths_m))
        _check_length(self, "beam_lengths_m", 2)
        _check_finite(self)
        _check_non_negative(self, "c_sl3_m", "c_sl5_m", "delta_l_m")
        _check_positive(self, "speed_limits", "acceleration_limits", "force_limits",
                        "beam_masses_kg", "beam_lengths_m", "servo_bandwidth_hz",
                        "servo_damping_ratio")
        for i, (lo, hi) in enumerate(zip(self.lower, self.upper)):
            if not lo < hi:
                _fail(self, "lower", self.lower, f"entry {i} ({lo}) must be below upper[{i}] ({hi})")
        for i in (1, 3):
            if self.lower[i] < 0.0:
                _fail(self, "lower", self.lower, f"prismatic entry {i} must be >= 0 m")


@dataclass(frozen=True)
class SuspensionMount:
    """Placement of a suspension frame Σs in the horizontal plane of W.

    Σs's (Y, Z) plane is W's horizontal plane at the suspension height; a point
    (Y, Z) of Σs is at ``(x, y) + Rz(yaw)·(Y, Z)`` in W (see dynamics.suspension).

    Fields:
    - x_m, y_m: origin of Σs in W in m; assumed above and behind the shoulder.
    - yaw_rad: rotation of Σs about the vertical in rad; assumed -π/2 so that
      at φ_L1 = 0 the suspension arm points along the manipulator arm (W +x).
    """

    x_m: float
    y_m: float
    yaw_rad: float = -math.pi / 2.0

    def __post_init__(self) -> None:
        _check_finite(self)


@dataclass(frozen=True)
class RigParams:
    """The ground test bed: wires, tension servos, suspension arms, controllers.

    Fields:
    - gravity_m_s2: gravity on the floor in m/s²; DESIGN.md §1.
    - sample_period_s: rig controllers' sampling period in s; paper Sec. III.C (10 ms).
    - suspension_height_m: height H_s of the suspension points above the floor
      in m; assumed (DESIGN.md §1: 2.5 m).
    - wires, tension_loop, suspension_arm: see their classes.
    - mount_left, mount_right: placement of each suspension frame in W; assumed
      0.45 m behind the shoulder points so that φ_L1 stays near 0.
    - gimbal_clearance_m: least height of a suspension point above its gimbal in m;
      assumed (wire, gimbal and sensor need 0.10 m).
    """

    gravity_m_s2: float = STANDARD_GRAVITY
    sample_period_s: float = 0.01
    suspension_height_m: float = 2.5
    wires: WireParams = field(default_factory=WireParams)
    tension_loop: TensionLoopParams = field(default_factory=TensionLoopParams)
    suspension_arm: SuspensionArmParams = field(default_factory=SuspensionArmParams)
    mount_left: SuspensionMount = field(default_factory=lambda: SuspensionMount(0.0, 0.3))
    mount_right: SuspensionMount = field(default_factory=lambda: SuspensionMount(0.0, -0.3))
    gimbal_clearance_m: float = 0.10

    def __post_init__(self) -> None:
        _check_finite(self)
        _check_positive(self, "gravity_m_s2", "sample_period_s", "suspension_height_m")
        _check_non_negative(self, "gimbal_clearance_m")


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
    - shoulder_height_m: height of joint 1 above the floor in m; assumed.
    - link_radius_m: rod radius for the link inertias in m; assumed.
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

    def __post_init__(self) -> None:
        for name in ("link_lengths_m", "link_masses_kg", "torque_limits_Nm", "speed_limits_rad_s",
                     "position_lower_rad", "position_upper_rad"):
            object.__setattr__(self, name, _floats(getattr(self, name)))
            _check_length(self, name, 2)
        _check_finite(self)
        _check_positive(self, "link_lengths_m", "link_masses_kg", "torque_limits_Nm",
                        "speed_limits_rad_s", "shoulder_height_m", "link_radius_m")
        _check_non_negative(self, "joint2_mass_kg", "tip_mass_kg")
        for i, (lo, hi) in enumerate(zip(self.position_lower_rad, self.position_upper_rad)):
            if not lo < hi:
                _fail(self, "position_lower_rad", self.position_lower_rad,
                      f"entry {i} ({lo}) must be below position_upper_rad[{i}] ({hi})")

    def constant_tensions_N(self, gravity_m_s2: float = STANDARD_GRAVITY) -> tuple[float, float]:
        """Gravity-cancelling tensions (t1 at joint 2, t2 at the tip) in N, paper Eq. 30."""
        ml1, ml2 = self.link_masses_kg
        return ((self.joint2_mass_kg + ml1 / 2.0 + ml2 / 2.0) * gravity_m_s2,
                (self.tip_mass_kg + ml2 / 2.0) * gravity_m_s2)


def check_wires_can_hold(lumped_masses_kg: dict[str, float], wires: WireParams,
                         gravity_m_s2: float = STANDARD_GRAVITY) -> None:
    """Raise ValueError if a gravity-cancelling tension falls outside the usable sensor range.

    ``lumped_masses_kg`` maps a wire name to the mass (kg) whose weight it carries.
    """
    for wire, mass in lumped_masses_kg.items():
        tension = mass * gravity_m_s2
        if not wires.usable_min_N <= tension <= wires.usable_max_N:
            raise ValueError(
                f"WireParams.sensor_max_N = {wires.sensor_max_N:.4g}: wire {wire!r} must carry "
                f"{tension:.4g} N ({newton_to_kgf(tension):.3g} kgf) to cancel gravity; allowed "
                f"usable range {wires.usable_min_N:.4g}..{wires.usable_max_N:.4g} N")


@dataclass(frozen=True)
class SystemParams:
    """The robot on its test bed; checks that the wires can carry the arms.

    Raises ValueError if a gravity-cancelling tension (J3 or J5 wire) lies
    outside the usable range of the tension sensors.
    """

    robot: RobotParams = field(default_factory=RobotParams)
    rig: RigParams = field(default_factory=RigParams)

    def __post_init__(self) -> None:
        arm = self.robot.arm
        check_wires_can_hold({"gimbal_J3": arm.lumped_mass_at_j3_kg, "gimbal_J5": arm.lumped_mass_at_j5_kg},
                             self.rig.wires, self.rig.gravity_m_s2)
