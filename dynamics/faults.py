"""Faults of the ground rig, injected through its run-time values at a rig sample.

A :class:`Fault` is ``KIND:TARGET@TIME[:SIZE]``; it takes effect at the first 10 ms rig
sample at or after ``TIME`` and holds to the end (:class:`dynamics.simulate.rig_changes.RigChange`;
compiled and numeric backends alike).  The kinds and their physical models:

- ``wire_slack`` (a wire): its tension servo loses its set-point, which becomes SIZE N (default
  0); the true tension is continuous and falls towards it with the servo's closed loop (7.8 Hz).
- ``wire_break`` (a wire): no tension, no force on the gimbal from then on.
- ``servo_stuck`` (a wire): the tension servo freezes, its pulley locked: the wire's length from
  the pulley is fixed, so its tension follows the wire's stretch, ``ṫ = k ℓ'`` (k the wire's
  stiffness, :data:`dynamics.simulate.wire_modes.WIRE_STIFFNESS_N_M`; ``ℓ'`` the gimbal-to-
  suspension pay-out rate), slack where the arm pushes it shorter.
- ``servo_saturated`` (a wire): the servo's actuator holds at most SIZE N; above it the tension
  is clipped at once (the loop winds on).
- ``sensor_bias`` (a wire): the tension sensor's bias jumps by SIZE N; the servo drives the
  measured tension back to its set-point, so the true tension moves by −SIZE (with the loop).
- ``suspension_stall`` (a suspension arm, ``left``/``right``): its four joints stop (speed
  limit 0: the servo brakes each joint within a tenth of a sample).
- ``dd_saturation`` (an arm joint): its DD motor applies at most SIZE N·m.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from enum import StrEnum

import numpy as np

from dynamics.robot import RobotModel
from dynamics.simulate import RigValues
from dynamics.simulate.rig_changes import RigChange
from dynamics.suspension import SuspensionArm


class FaultKind(StrEnum):
    """What goes wrong (the ``KIND`` of a fault spec)."""

    WIRE_SLACK = "wire_slack"
    WIRE_BREAK = "wire_break"
    SERVO_STUCK = "servo_stuck"
    SERVO_SATURATED = "servo_saturated"
    SENSOR_BIAS = "sensor_bias"
    SUSPENSION_STALL = "suspension_stall"
    DD_SATURATION = "dd_saturation"


WIRE, SUSPENSION_ARM, ARM_JOINT = "wire", "suspension arm", "arm joint"
"""What a fault's target names."""


@dataclass(frozen=True)
class KindRule:
    """What a fault kind acts on and what its SIZE is.

    - target: :data:`WIRE`, :data:`SUSPENSION_ARM` or :data:`ARM_JOINT`.
    - size: ``"none"`` (no SIZE allowed), ``"optional"`` or ``"required"``.
    - unit: SIZE's unit (N, N·m), "" without one.
    - default: SIZE where it is optional and not given.
    - minimum: the least SIZE allowed (-inf: any finite value).
    - meaning: SIZE in words.
    """

    target: str
    size: str
    unit: str = ""
    default: float | None = None
    minimum: float = -np.inf
    meaning: str = ""


RULES: dict[FaultKind, KindRule] = {
    FaultKind.WIRE_SLACK: KindRule(WIRE, "optional", "N", 0.0, 0.0, "the set-point the servo falls to"),
    FaultKind.WIRE_BREAK: KindRule(WIRE, "none"),
    FaultKind.SERVO_STUCK: KindRule(WIRE, "none"),
    FaultKind.SERVO_SATURATED: KindRule(WIRE, "required", "N", None, 0.0, "the largest tension the servo holds"),
    FaultKind.SENSOR_BIAS: KindRule(WIRE, "required", "N", None, -np.inf, "the jump of the sensor's bias"),
    FaultKind.SUSPENSION_STALL: KindRule(SUSPENSION_ARM, "none"),
    FaultKind.DD_SATURATION: KindRule(ARM_JOINT, "required", "N·m", None, 0.0, "the largest torque the motor applies"),
}
"""Every kind's rule."""


@dataclass(frozen=True)
class Fault:
    """One fault: ``kind``, ``target`` (a wire's gimbal frame, a suspension arm's name, an arm
    joint's name), ``time_s`` (s from the manoeuvre's start; effective at the first rig sample at
    or after it) and ``size`` (in the kind's unit; None where the kind takes none, the default
    filled in where it is optional)."""

    kind: FaultKind
    target: str
    time_s: float
    size: float | None = None

    @property
    def spec(self) -> str:
        """The fault as ``KIND:TARGET@TIME[:SIZE]``."""
        size = "" if self.size is None or RULES[self.kind].size == "none" else f":{self.size:g}"
        return f"{self.kind.value}:{self.target}@{self.time_s:g}{size}"


def targets(robot: RobotModel, arms: Sequence[SuspensionArm], kind: FaultKind) -> tuple[str, ...]:
    """The names a fault of ``kind`` may target on ``robot`` and its suspension ``arms``."""
    target = RULES[kind].target
    if target == WIRE:
        return tuple(robot.gimbal_frames)
    if target == SUSPENSION_ARM:
        return tuple(arm.name for arm in arms)
    return tuple(robot.arm_joint_names)


def check_fault(fault: Fault, allowed_targets: Sequence[str] | None = None) -> None:
    """Raise ValueError naming what is wrong: a target not among ``allowed_targets`` (unchecked
    where None), a SIZE missing or not allowed, a time < 0."""
    rule = RULES[fault.kind]
    if allowed_targets is not None and fault.target not in allowed_targets:
        raise ValueError(f"{fault.kind.value}: target {fault.target!r} is not a {rule.target} of this robot; "
                         f"allowed: {', '.join(allowed_targets)}")
    if not (np.isfinite(fault.time_s) and fault.time_s >= 0.0):
        raise ValueError(f"{fault.kind.value}: time {fault.time_s!r} s: must be finite and >= 0")
    if rule.size == "none" and fault.size is not None:
        raise ValueError(f"{fault.kind.value}: takes no size (got {fault.size!r})")
    if rule.size == "required" and fault.size is None:
        raise ValueError(f"{fault.kind.value}: needs a size, {rule.meaning} in {rule.unit}")
    if fault.size is not None and not (np.isfinite(fault.size) and fault.size >= rule.minimum):
        bound = "finite" if rule.minimum == -np.inf else f"finite and >= {rule.minimum:g} {rule.unit}"
        raise ValueError(f"{fault.kind.value}: size {fault.size!r} {rule.unit}: must be {bound}")


def apply_fault(fault: Fault, values: RigValues, nominal_N: np.ndarray, robot: RobotModel,
                arms: Sequence[SuspensionArm]) -> tuple[RigValues, np.ndarray]:
    """The rig's values and set-points (nw,) N with ``fault`` in effect, from checked ``values``."""
    names = targets(robot, arms, fault.kind)
    check_fault(fault, names)
    loops, servo, wires, motors = values.complete()
    index = names.index(fault.target)
    given = RULES[fault.kind].default if fault.size is None else fault.size
    size = 0.0 if given is None else float(given)
    nominal = np.array(nominal_N, dtype=float)

    def changed(array: np.ndarray, value: float, rows: slice | int | None = None) -> np.ndarray:
        out = np.array(array, dtype=float)
        out[index if rows is None else rows] = value
        return out

    kind = fault.kind
    if kind is FaultKind.WIRE_SLACK:
        nominal[index] = size
    elif kind is FaultKind.WIRE_BREAK:
        wires = replace(wires, attached=changed(wires.attached, 0.0))
    elif kind is FaultKind.SERVO_STUCK:
        wires = replace(wires, locked=changed(wires.locked, 1.0))
    elif kind is FaultKind.SERVO_SATURATED:
        wires = replace(wires, tension_cap_N=changed(wires.tension_cap_N, size))
    elif kind is FaultKind.SENSOR_BIAS:
        loops = replace(loops, sensor_bias_N=changed(loops.sensor_bias_N, loops.sensor_bias_N[index] + size))
    elif kind is FaultKind.SUSPENSION_STALL:
        servo = replace(servo, speed=changed(servo.speed, 0.0, slice(4 * index, 4 * index + 4)))
    else:
        motors = replace(motors, torque_limit_Nm=changed(motors.torque_limit_Nm, size))
    return RigValues(loops, servo, wires, motors), nominal


def fault_changes(faults: Sequence[Fault], values: RigValues, nominal_N: np.ndarray, robot: RobotModel,
                  arms: Sequence[SuspensionArm]) -> list[RigChange]:
    """The rig's changes of ``faults`` (in time order, each on top of the earlier ones) from the
    checked ``values`` and set-points ``nominal_N`` (nw,) N of the fault-free rig."""
    changes = []
    for fault in sorted(faults, key=lambda f: f.time_s):
        values, nominal_N = apply_fault(fault, values, nominal_N, robot, arms)
        changes.append(RigChange(fault.time_s, values, nominal_N))
    return changes
