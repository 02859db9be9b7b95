"""A faulted ground test: faults injected into the rig, the safety monitor reading it, the stop.

:func:`simulate_faulted` runs the rig twice on the same backend:

1. with the faults and no stop, over the whole span: what the monitor reads
   (:func:`read_rig`, every rig sample) and where it first trips (:meth:`SafetyMonitor.first_trip`);
2. where it tripped, with the faults and the stop at the trip (:func:`dynamics.safety.stop_change`;
   a fault due later still strikes, on top of the stop), from the start to
   :attr:`SafetyParams.after_stop_s` past the stop (a fault due after that end never strikes).

The monitor is causal and the stop takes effect at the trip's sample, so the second run equals
the first up to the trip: the monitor acts as it would online.  Faults that strike at the trip's
sample are in its readings (they take effect before the monitor reads).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from dynamics.faults import Fault, fault_changes
from dynamics.params import RigParams
from dynamics.robot import RobotModel
from dynamics.safety import SafetyMonitor, Trip, stop_change
from dynamics.simulate import GroundResult, RigValues, TorqueSeries, simulate_ground
from dynamics.simulate.ops import NUMPY
from dynamics.simulate.rig_changes import RigChange, effective_time, in_effect
from dynamics.suspension import SuspensionArm

_SAMPLE_TOL = 1e-6
"""A recorded time within this fraction of a rig sample of one is that sample."""


@dataclass(frozen=True)
class ArmReference:
    """The plan's arm-joint speeds that the monitor compares with: ``t`` (K,) s, ``v`` (K, n) rad/s
    (held beyond the ends)."""

    t: np.ndarray
    v: np.ndarray

    def at(self, t_s: np.ndarray) -> np.ndarray:
        """The speeds (len(t_s), n) rad/s at the times ``t_s``, linearly interpolated."""
        return np.column_stack([np.interp(t_s, self.t, column) for column in np.asarray(self.v).T])


@dataclass(frozen=True)
class FaultedRun:
    """The outcome of :func:`simulate_faulted`.

    - faults: what was injected; onset_s (s): the rig sample at which the first takes effect.
    - period_s (s): the monitor's sampling period (the rig's).
    - start: the rig at the start (values and set-points); changes: the faults' changes, in time order.
    - unstopped: the run with the faults and no stop (every step recorded), over the whole span.
    - monitor_t (K_m,) s and readings (per channel, (K_m, columns)): what the monitor read of it.
    - trip: where the monitor first tripped (None: never).
    - stop: the stop's change; stopped: the run with the stop (every step recorded), to
      ``after_stop_s`` past it; stopped_changes: its changes (faults and stop). None without a trip.

    The runs' ``tau`` are the commanded torques; what the DD motors applied is :func:`motor_torque`.
    """

    faults: tuple[Fault, ...]
    onset_s: float
    period_s: float
    start: RigChange
    changes: tuple[RigChange, ...]
    unstopped: GroundResult
    monitor_t: np.ndarray
    readings: dict[str, np.ndarray]
    trip: Trip | None
    stop: RigChange | None
    stopped: GroundResult | None
    stopped_changes: tuple[RigChange, ...]

    @property
    def delay_samples(self) -> int | None:
        """Rig samples from the onset to the trip (0: at the onset's own sample); None without a trip."""
        if self.trip is None:
            return None
        return int(round((self.trip.time_s - self.onset_s) / self.period_s))


def motor_torque(robot: RobotModel, run: GroundResult, start: RigChange, changes: Sequence[RigChange],
                 period_s: float) -> np.ndarray:
    """What the DD motors applied at each recorded step of ``run`` (K, n) N·m: its commanded torques
    through the motors' law in effect (``start`` and ``changes``, rig samples every ``period_s``)."""
    arm_q, arm_v = robot.arm_q_indices, robot.arm_v_indices
    rigs = in_effect(run.t, start, changes, period_s)
    return np.array([rig.values.complete()[3].torque(tau, q[arm_q], v[arm_v], NUMPY)
                     for rig, tau, q, v in zip(rigs, run.tau, run.q, run.v)])


def read_rig(monitor: SafetyMonitor, robot: RobotModel, run: GroundResult, start: RigChange,
             changes: Sequence[RigChange], reference: ArmReference | None) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """The monitor's samples of ``run`` (recorded at every rig sample at least): their times (K_m,) s
    and the readings of each of ``monitor``'s channels (K_m, columns).  The set-points it holds the
    tensions to are ``start``'s (the planned ones)."""
    period = monitor.params.sample_period_s
    phase = (run.t - start.time_s) / period
    rows = np.flatnonzero(np.abs(phase - np.round(phase)) < _SAMPLE_TOL)
    t = run.t[rows]
    rigs = in_effect(t, start, changes, period)
    bias = np.array([rig.values.loops.sensor_bias_N for rig in rigs])
    v_arm = run.v[rows][:, robot.arm_v_indices]
    applied = motor_torque(robot, run, start, changes, period)[rows]
    readings = {
        "tension_window": np.maximum(run.wire_tension[rows], 0.0) + bias - start.nominal_N,
        "wire_inclination": run.wire_inclination[rows],
        "suspension_following": run.following_error[rows],
        "joint_speed": v_arm,
        "motor_torque_error": run.tau[rows] - applied,
    }
    if reference is not None:
        readings["joint_speed_error"] = v_arm - reference.at(t)
    return t, readings


def _with_stop(faults: Sequence[Fault], stop: RigChange, robot: RobotModel, arms: Sequence[SuspensionArm],
               start: RigChange, period_s: float) -> list[RigChange]:
    """The changes of ``faults`` and ``stop`` in time order, a fault after the stop on top of it."""
    before = [f for f in faults if effective_time(f.time_s, start.time_s, period_s) <= stop.time_s]
    after = [f for f in faults if effective_time(f.time_s, start.time_s, period_s) > stop.time_s]
    out = fault_changes(before, start.values, start.nominal_N, robot, arms) + [stop]
    return out + fault_changes(after, stop.values, stop.nominal_N, robot, arms)


def simulate_faulted(robot: RobotModel, rig: RigParams, arms: Sequence[SuspensionArm], tau: TorqueSeries,
                     t_span: tuple[float, float], q0: np.ndarray, v0: np.ndarray, nominal_N: np.ndarray,
                     faults: Sequence[Fault], monitor: SafetyMonitor, torque_limit_Nm: np.ndarray,
                     reference: ArmReference | None = None, dt: float = 1e-3, backend: str = "compiled",
                     rig_values: RigValues | None = None) -> FaultedRun:
    """The rig under ``tau`` (N·m, open loop) from ``q0``, ``v0`` over ``t_span`` (s) with the tension
    set-points ``nominal_N`` (nw,) N and ``faults``, watched by ``monitor`` (``reference``: the plan's
    speeds), stopped where it trips, the holding motors clipped to ``torque_limit_Nm`` (n,) N·m.
    ``rig_values``: the fault-free rig's run-time values (default ``rig``'s).  Raises ValueError for
    a fault that does not fit the robot (:func:`dynamics.faults.apply_fault`), no fault at all, or a
    monitor that watches the plan's speeds without ``reference``."""
    if not faults:
        raise ValueError("faults: give at least one fault")
    if reference is None and any(c.name == "joint_speed_error" for c in monitor.channels):
        raise ValueError("reference: the monitor watches joint_speed_error, give the plan's speeds")
    sizes = (len(robot.gimbal_frames), 4 * len(arms), len(robot.arm_joint_names))
    values = (RigValues.of_rig(rig, sizes[0], len(arms)) if rig_values is None else rig_values).checked(*sizes)
    start = RigChange(float(t_span[0]), values, np.asarray(nominal_N, dtype=float))
    period = monitor.params.sample_period_s
    changes = fault_changes(faults, values, start.nominal_N, robot, arms)

    def run(end_s: float, rig_changes: Sequence[RigChange]) -> GroundResult:
        """The rig to ``end_s`` (s) with the changes due by then."""
        due = [change for change in rig_changes if change.time_s <= end_s]
        return simulate_ground(robot, rig, arms, tau, (start.time_s, end_s), q0, v0, dt=dt, tensions_N=start.nominal_N,
                               backend=backend, rig_values=values, changes=due)

    unstopped = run(float(t_span[1]), changes)
    monitor_t, readings = read_rig(monitor, robot, unstopped, start, changes, reference)
    trip = monitor.first_trip(monitor_t, readings)
    onset = effective_time(changes[0].time_s, start.time_s, period)
    stop, stopped = None, None
    stopped_changes: tuple[RigChange, ...] = ()
    if trip is not None:
        at_trip = in_effect(np.array([trip.time_s]), start, changes, period)[0]
        k = int(np.argmin(np.abs(unstopped.t - trip.time_s)))
        stop = stop_change(monitor.params, robot, at_trip.values, at_trip.nominal_N, unstopped.q[k], trip.time_s,
                           torque_limit_Nm)
        stopped_changes = tuple(_with_stop(faults, stop, robot, arms, start, period))
        stopped = run(trip.time_s + monitor.params.after_stop_s, stopped_changes)
    return FaultedRun(faults=tuple(faults), onset_s=onset, period_s=period, start=start, changes=tuple(changes),
                      unstopped=unstopped, monitor_t=monitor_t, readings=readings, trip=trip, stop=stop,
                      stopped=stopped, stopped_changes=stopped_changes)
