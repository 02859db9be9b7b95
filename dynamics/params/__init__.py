"""Parameters of the space robot, the ground test bed and the paper's 2-link arm.

Every parameter set is a frozen dataclass whose defaults come from the paper
(Ground-Based Simulation of Space Manipulators Using Test Bed with Suspension
System) or are assumed values; each field's line in the class docstring gives
the unit and the source.  SI units throughout: m, kg, s, rad, N, N·m.
Tensions are in N; the paper's "15 kg" is 15 kgf = 147.1 N.

Invalid values raise :class:`ValueError` naming the class, the field, the value
and what is allowed.

Modules: :mod:`.units` (gravity, kgf), :mod:`.robot` (arm, base, robot, 2-link
arm), :mod:`.rig` (wires, tension servo, suspension arms, rig), :mod:`.system`
(robot on rig), :mod:`.checks` (the validation helpers).
"""

from dynamics.params.rig import (
    N_SUSPENSION_JOINTS,
    RigParams,
    SuspensionArmParams,
    SuspensionMount,
    TensionLoopParams,
    WireParams,
    ripple_gain_kg,
)
from dynamics.params.robot import N_ARM_JOINTS, ArmParams, BaseParams, RobotParams, TwoLinkParams
from dynamics.params.system import SystemParams, check_wires_can_hold
from dynamics.params.units import KGF_IN_N, STANDARD_GRAVITY, kgf_to_newton, newton_to_kgf

__all__ = [
    "KGF_IN_N",
    "N_ARM_JOINTS",
    "N_SUSPENSION_JOINTS",
    "STANDARD_GRAVITY",
    "ArmParams",
    "BaseParams",
    "RigParams",
    "RobotParams",
    "SuspensionArmParams",
    "SuspensionMount",
    "SystemParams",
    "TensionLoopParams",
    "TwoLinkParams",
    "WireParams",
    "check_wires_can_hold",
    "kgf_to_newton",
    "ripple_gain_kg",
    "newton_to_kgf",
]
