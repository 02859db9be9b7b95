"""Parameters of the ground test bed: wires, tension servos, suspension arms, mounts.

Defaults from the paper or assumed; each field's line in the class docstring
gives the unit and the source (see :mod:`dynamics.params`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dynamics.params.checks import (
    as_float_tuples,
    check_below,
    check_finite,
    check_length,
    check_non_negative,
    check_positive,
    fail,
)
from dynamics.params.units import STANDARD_GRAVITY, kgf_to_newton

N_SUSPENSION_JOINTS = 4


@dataclass(frozen=True)
class WireParams:
    """Suspension wires and their tension sensors (paper Sec. III.B, Fig. 5).

    Fields:
    - sensor_min_N, sensor_max_N: tension sensor range in N; paper: reliable
      below 15 kg, i.e. 0..147.1 N.
    - taut_margin_N: margin kept from both ends of the sensor range in N, so
      that a wire stays taut and its sensor linear; assumed 0.5 kgf.
    - radius_m: radius in m of a wire's collision capsule (suspension point to gimbal);
      assumed 2 mm (a 4 mm steel wire rope).
    """

    sensor_min_N: float = 0.0
    sensor_max_N: float = kgf_to_newton(15.0)
    taut_margin_N: float = kgf_to_newton(0.5)
    radius_m: float = 0.002

    def __post_init__(self) -> None:
        check_finite(self)
        check_non_negative(self, "sensor_min_N", "taut_margin_N")
        check_positive(self, "radius_m")
        if self.sensor_max_N - self.sensor_min_N <= 2.0 * self.taut_margin_N:
            fail(self, "sensor_max_N", self.sensor_max_N,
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
    - sensor_bias_N: bias of the wire's tension sensor in N (measured minus true
      tension); the servo holds the MEASURED tension at the set-point, so the wire's
      true tension is the set-point minus the bias; assumed 0 (a calibrated sensor).
    """

    natural_frequency_hz: float = 7.8
    damping_ratio: float = 0.1
    effective_mass_kg: float = 0.2
    pulley_friction_N: float = 1.0
    friction_compensation: float = 0.95
    friction_velocity_m_s: float = 5e-3
    sensor_bias_N: float = 0.0

    def __post_init__(self) -> None:
        check_finite(self)
        check_positive(self, "natural_frequency_hz", "damping_ratio", "friction_velocity_m_s")
        check_non_negative(self, "effective_mass_kg", "pulley_friction_N")
        if not 0.0 <= self.friction_compensation <= 1.0:
            fail(self, "friction_compensation", self.friction_compensation, "must be in [0, 1]")

    @property
    def residual_friction_N(self) -> float:
        """Pulley friction left after compensation, in N (reflected to the wire)."""
        return (1.0 - self.friction_compensation) * self.pulley_friction_N

    @property
    def ripple_gain_kg(self) -> float:
        """Worst tension ripple per unit pay-out acceleration, in N/(m/s²) = kg
        (:func:`ripple_gain_kg`, the planner's tension model)."""
        return float(ripple_gain_kg(self.effective_mass_kg, self.damping_ratio))


def ripple_gain_kg(effective_mass_kg: Any, damping_ratio: Any) -> np.ndarray:
    """Worst tension ripple per unit pay-out acceleration, in N/(m/s²) = kg, element-wise (per
    wire): the effective mass times the peak of the second-order loop's step response relative
    to its final value at ``damping_ratio``."""
    zeta = np.minimum(np.asarray(damping_ratio, dtype=float), 0.999999)
    return np.asarray(effective_mass_kg, dtype=float) * (1.0 + np.exp(-zeta * np.pi / np.sqrt(1.0 - zeta**2)))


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
    - beam_lengths_m: lengths of beams 1 and 2 in m, for their inertias and their collision
      capsules (beam 1 from the axis of φ_L1 along the first prismatic axis, beam 2 from the
      axis of φ_L2 along the second); assumed.
    - beam_radii_m: radii in m of the collision capsules of beams 1 and 2; assumed 3 cm
      (a 5 cm beam section with its fixings).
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
    beam_radii_m: tuple[float, ...] = (0.03, 0.03)
    servo_bandwidth_hz: tuple[float, ...] = (8.0, 8.0, 8.0, 8.0)
    servo_damping_ratio: float = 0.9

    def __post_init__(self) -> None:
        for name in ("lower", "upper", "speed_limits", "acceleration_limits", "force_limits",
                     "beam_masses_kg", "servo_bandwidth_hz"):
            as_float_tuples(self, name)
            check_length(self, name, N_SUSPENSION_JOINTS)
        as_float_tuples(self, "beam_lengths_m", "beam_radii_m")
        check_length(self, "beam_lengths_m", 2)
        check_length(self, "beam_radii_m", 2)
        check_finite(self)
        check_non_negative(self, "c_sl3_m", "c_sl5_m", "delta_l_m")
        check_positive(self, "speed_limits", "acceleration_limits", "force_limits",
                        "beam_masses_kg", "beam_lengths_m", "beam_radii_m", "servo_bandwidth_hz",
                        "servo_damping_ratio")
        check_below(self, "lower", "upper")
        for i in (1, 3):
            if self.lower[i] < 0.0:
                fail(self, "lower", self.lower, f"prismatic entry {i} must be >= 0 m")

    @property
    def geometry_m(self) -> tuple[float, ...]:
        """The geometry constants (C_s1, C_sL2, C_sL3, C_sL4, C_sL5, δ_L) in m, all that the
        arm's inverse kinematics reads of these fields."""
        return (self.c_s1_m, self.c_sl2_m, self.c_sl3_m, self.c_sl4_m, self.c_sl5_m, self.delta_l_m)


@dataclass(frozen=True)
class SuspensionMount:
    """Placement of a suspension frame Σs in the horizontal plane of W.

    Σs's (Y, Z) plane is W's horizontal plane at the suspension height; a point
    (Y, Z) of Σs is at ``(x, y) + Rz(yaw)·(Y, Z)`` in W, or at ``(x, y) + Rz(yaw)·(-Y, Z)``
    for a mirrored mount (see dynamics.suspension).

    Fields:
    - x_m, y_m: origin of Σs in W in m; assumed above and behind the shoulder.
    - yaw_rad: rotation of Σs about the vertical in rad; assumed -π/2 so that
      at φ_L1 = 0 the suspension arm points along the manipulator arm (W +x).
    - mirrored: True for a left-handed Σs: the suspension arm is the mirror image, about
      Σs's Z axis, of the arm on an unmirrored mount (its lateral offsets C_sL2..C_sL5 on the
      other side, a positive joint angle turning about W -z), and the same joint values
      give mirrored suspension points; assumed for the right arm (see RigParams).
    """

    x_m: float
    y_m: float
    yaw_rad: float = -math.pi / 2.0
    mirrored: bool = False

    def __post_init__(self) -> None:
        check_finite(self)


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
      0.45 m behind the shoulder points so that φ_L1 stays near 0, and a mirrored pair
      about W's x-z plane like the manipulator arms (the right mount mirrored), so that
      mirrored arm motions give mirrored suspension motions with equal joint values.
    - gimbal_clearance_m: least height of a suspension point above its gimbal in m;
      assumed (wire, gimbal and sensor need 0.10 m).
    - clearance_m: least distance in m a plan keeps between bodies that must not touch
      (the arms, the base, the wires, the suspension beams; dynamics.collision); assumed
      5 cm (covers and cable runs on the links, the wires' sway).
    """

    gravity_m_s2: float = STANDARD_GRAVITY
    sample_period_s: float = 0.01
    suspension_height_m: float = 2.5
    wires: WireParams = field(default_factory=WireParams)
    tension_loop: TensionLoopParams = field(default_factory=TensionLoopParams)
    suspension_arm: SuspensionArmParams = field(default_factory=SuspensionArmParams)
    mount_left: SuspensionMount = field(default_factory=lambda: SuspensionMount(0.0, 0.3))
    mount_right: SuspensionMount = field(default_factory=lambda: SuspensionMount(0.0, -0.3, mirrored=True))
    gimbal_clearance_m: float = 0.10
    clearance_m: float = 0.05

    def __post_init__(self) -> None:
        check_finite(self)
        check_positive(self, "gravity_m_s2", "sample_period_s", "suspension_height_m")
        check_non_negative(self, "gimbal_clearance_m", "clearance_m")
