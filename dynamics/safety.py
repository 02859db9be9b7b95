"""The rig's safety monitor: bounds on what the rig measures, read every rig sample, and its stop.

At every rig sample (:attr:`SafetyParams.sample_period_s`, the rig's 10 ms, paper Sec. III.C)
the monitor reads what the rig measures, each against a bound on its magnitude (channels):

- ``tension_window``: each wire's measured tension (true tension plus the sensor's bias) less
  its planned set-point, N;
- ``wire_inclination``: each wire's angle from vertical, rad;
- ``suspension_following``: each suspension joint less the IK of the measured gimbals, rad | m;
- ``joint_speed``: each arm joint's speed against its DD motor's speed limit, rad/s;
- ``joint_speed_error``: each arm joint's speed less the plan's, rad/s (where a plan is given);
- ``motor_torque_error``: each DD motor's commanded less delivered torque, N·m (its drive's
  current-limit flag).

A reading beyond its bound, or not a number, trips the monitor, and the rig stops at that very
sample (the monitor's computation within the sample neglected; assumed):

- DD motors: a holding controller replaces the manoeuvre's torques, a PD to the arm's joint
  angles at the trip, per joint ``k_p = M_ii ω_h²``, ``k_d = 2 ζ_h ω_h M_ii`` (``M`` the robot's
  mass matrix at the trip, ``ω_h = 2π`` × :attr:`SafetyParams.hold_bandwidth_hz`), clipped to the
  DD limits (a saturated motor to its own); no gravity model: the wires are meant to carry the arm;
- suspension arms: stop (speed limit 0 on every joint);
- tension servos: keep their last set-point (a lost one stays lost).

The thresholds are tuned to the modelled rig, whose fault-free errors are small (inclination
and following errors ~1e-6, tension within 0.2 N of its set-point): a rig with the paper's
following errors (5.5e-3 rad, 9e-3 m) would need wider windows and would see slow faults later.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np
import pinocchio as pin

from dynamics.params import kgf_to_newton
from dynamics.robot import RobotModel
from dynamics.simulate import RigValues
from dynamics.simulate.rig_changes import RigChange
from dynamics.suspension import POSITION_UNITS, SuspensionArm


@dataclass(frozen=True)
class SafetyParams:
    """The monitor's sampling, bounds and stop.

    - sample_period_s (s): 0.01, the rig's controllers' sampling period (paper Sec. III.C).
    - tension_window_N (N): 0.5 kgf; assumed: 25 x the fault-free servo error (< 0.2 N), the
      planner's own tension margin.
    - inclination_max_rad (rad): 2e-4; assumed: 50 x the fault-free inclination (~4e-6 rad), about
      a 0.3 mm offset of a 1.5 m wire, well inside the scenarios' inclination limit (5e-3 rad).
    - following_max_rad (rad), following_max_m (m): 2e-4 each; assumed: 30 x the fault-free
      suspension following error (~6e-6).
    - speed_error_max_rad_s (rad/s): 5e-3; assumed: the fault-free ground run keeps its plan's
      speed to ~1e-6 rad/s.
    - torque_error_max_Nm (N·m): 0.01; assumed: a drive's current-limit flag at 0.01 N·m of
      torque it cannot deliver.
    - hold_bandwidth_hz (Hz), hold_damping_ratio (-): 5 Hz, 1; assumed: a stiff holding PD that the
      1 ms motor loop renders (ω_h dt = 0.03).
    - after_stop_s (s): 0.5; how long the simulation goes on after a stop, to show the excursion.
    """

    sample_period_s: float = 0.01
    tension_window_N: float = kgf_to_newton(0.5)
    inclination_max_rad: float = 2e-4
    following_max_rad: float = 2e-4
    following_max_m: float = 2e-4
    speed_error_max_rad_s: float = 5e-3
    torque_error_max_Nm: float = 0.01
    hold_bandwidth_hz: float = 5.0
    hold_damping_ratio: float = 1.0
    after_stop_s: float = 0.5

    def __post_init__(self) -> None:
        for name, value in vars(self).items():
            if not (np.isfinite(value) and value > 0.0):
                raise ValueError(f"SafetyParams.{name} = {value!r}: must be finite and > 0")


@dataclass(frozen=True)
class Channel:
    """One monitored quantity: ``name``, ``unit``, ``labels`` (its columns: wires, joints),
    ``bound`` (columns,) on the reading's magnitude, in ``unit``; ``source``: where the bound comes from."""

    name: str
    unit: str
    labels: tuple[str, ...]
    bound: np.ndarray
    source: str


@dataclass(frozen=True)
class Excess:
    """A reading beyond its bound: ``channel`` and ``label`` (column), ``value`` and ``bound``, in ``unit``."""

    channel: str
    label: str
    value: float
    bound: float
    unit: str


@dataclass(frozen=True)
class Trip:
    """The monitor tripped: at ``time_s`` (s), its ``sample`` (index of the readings), on ``excesses``."""

    time_s: float
    sample: int
    excesses: tuple[Excess, ...]


class SafetyMonitor:
    """The monitor's channels (:class:`Channel`) and parameters (:class:`SafetyParams`)."""

    def __init__(self, params: SafetyParams, channels: Sequence[Channel]):
        self.params, self.channels = params, tuple(channels)

    @classmethod
    def of(cls, params: SafetyParams, robot: RobotModel, arms: Sequence[SuspensionArm], speed_limit_rad_s: np.ndarray,
           planned: bool) -> SafetyMonitor:
        """The monitor of ``robot`` on its suspension ``arms``; ``speed_limit_rad_s`` (n,) the DD motors'
        speed limits; ``planned``: a plan's speeds are known (the ``joint_speed_error`` channel)."""
        wires, joints = tuple(robot.gimbal_frames), tuple(robot.arm_joint_names)
        suspension = tuple(name for arm in arms for name in arm.joint_names)
        following = np.array([params.following_max_rad if unit == "rad" else params.following_max_m
                              for _ in arms for unit in POSITION_UNITS])
        n = len(joints)
        channels = [
            Channel("tension_window", "N", wires, np.full(len(wires), params.tension_window_N),
                    "SafetyParams.tension_window_N"),
            Channel("wire_inclination", "rad", wires, np.full(len(wires), params.inclination_max_rad),
                    "SafetyParams.inclination_max_rad"),
            Channel("suspension_following", "rad|m", suspension, following,
                    "SafetyParams.following_max_rad|following_max_m"),
            Channel("joint_speed", "rad/s", joints, np.asarray(speed_limit_rad_s, dtype=float).reshape(n),
                    "the DD motors' speed limits"),
            Channel("motor_torque_error", "N·m", joints, np.full(n, params.torque_error_max_Nm),
                    "SafetyParams.torque_error_max_Nm"),
        ]
        if planned:
            channels.insert(4, Channel("joint_speed_error", "rad/s", joints, np.full(n, params.speed_error_max_rad_s),
                                       "SafetyParams.speed_error_max_rad_s"))
        return cls(params, channels)

    def first_trip(self, t: np.ndarray, readings: Mapping[str, np.ndarray]) -> Trip | None:
        """The first of the monitor's samples at times ``t`` (K,) s where a reading (K, columns)
        per channel is beyond its bound or not a number; None where none is."""
        beyond = {c.name: ~(np.abs(readings[c.name]) <= c.bound) for c in self.channels}
        hits = np.flatnonzero(np.any(np.column_stack(list(beyond.values())), axis=1))
        if hits.size == 0:
            return None
        k = int(hits[0])
        excesses = tuple(Excess(c.name, c.labels[j], float(readings[c.name][k, j]), float(c.bound[j]), c.unit)
                         for c in self.channels for j in np.flatnonzero(beyond[c.name][k]))
        return Trip(float(t[k]), k, excesses)

    def rows(self) -> tuple[list[str], list[list[str | float]]]:
        """The bounds as a table: a header and one row per channel column, then the sampling and stop."""
        header = ["channel", "column", "bound", "unit", "source"]
        rows: list[list[str | float]] = [[c.name, label, float(bound), c.unit, c.source]
                                         for c in self.channels for label, bound in zip(c.labels, c.bound)]
        p = self.params
        rows += [["sample_period", "", p.sample_period_s, "s", "paper Sec. III.C"],
                 ["hold_bandwidth", "", p.hold_bandwidth_hz, "Hz", "SafetyParams.hold_bandwidth_hz"],
                 ["hold_damping_ratio", "", p.hold_damping_ratio, "-", "SafetyParams.hold_damping_ratio"],
                 ["after_stop", "", p.after_stop_s, "s", "SafetyParams.after_stop_s"]]
        return header, rows


def stop_change(params: SafetyParams, robot: RobotModel, values: RigValues, nominal_N: np.ndarray, q: np.ndarray,
                time_s: float, torque_limit_Nm: np.ndarray) -> RigChange:
    """The rig's safety stop at ``time_s`` (s) with the robot at ``q`` (nq,), from the checked
    ``values`` and set-points (nw,) N in effect: the DD motors hold ``q``'s arm joints (clipped to
    ``torque_limit_Nm`` (n,) and any lower limit already in effect), the suspension arms stop, the
    set-points stay."""
    loops, servo, wires, motors = values.complete()
    inertia = np.diag(pin.crba(robot.model, robot.model.createData(), q))[robot.arm_v_indices]
    omega = 2.0 * np.pi * params.hold_bandwidth_hz
    holding = replace(motors, hold=np.ones(inertia.size), kp_Nm_rad=inertia * omega**2,
                      kd_Nms_rad=2.0 * params.hold_damping_ratio * omega * inertia,
                      q_hold_rad=np.asarray(q, dtype=float)[robot.arm_q_indices].copy(),
                      torque_limit_Nm=np.minimum(motors.torque_limit_Nm, np.asarray(torque_limit_Nm, dtype=float)))
    stopped = replace(servo, speed=np.zeros_like(np.asarray(servo.speed, dtype=float)))
    return RigChange(time_s, RigValues(loops, stopped, wires, holding), np.asarray(nominal_N, dtype=float).copy())
