"""The robot on its test bed: checks that the wires can carry the arms."""

from __future__ import annotations

from dataclasses import dataclass, field

from dynamics.params.rig import RigParams, WireParams
from dynamics.params.robot import RobotParams
from dynamics.params.units import STANDARD_GRAVITY, newton_to_kgf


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

    Fields:
    - robot: the space robot (base and two arms).
    - rig: the ground test bed (wires, tension servos, suspension arms, mounts).

    Raises ValueError if a gravity-cancelling tension (J3 or J5 wire) lies
    outside the usable range of the tension sensors.
    """

    robot: RobotParams = field(default_factory=RobotParams)
    rig: RigParams = field(default_factory=RigParams)

    def __post_init__(self) -> None:
        arm = self.robot.arm
        check_wires_can_hold({"gimbal_J3": arm.lumped_mass_at_j3_kg, "gimbal_J5": arm.lumped_mass_at_j5_kg},
                             self.rig.wires, self.rig.gravity_m_s2)
