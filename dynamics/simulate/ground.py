"""Simulation of the robot on the ground rig: 1 g, wires, tension servos, suspension arms.

The arms move in 1 g, wires pull the gimbals towards the suspension points that the
suspension arms' servos place, tensions follow the tension-servo model.  The base is
held by the rig (fixed-base model) or, for a free-flyer model, emulated: its motion
follows the space equations of the base (no gravity, no wires on the base rows),
integrated with the arm's actual motion, as the paper's rig does numerically.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import partial

import numpy as np

from dynamics.params import RigParams
from dynamics.robot import RobotModel
from dynamics.simulate import kernels
from dynamics.simulate.ground_compiled import run_ground_kernels
from dynamics.simulate.inputs import (
    SuspensionSchedule,
    TorqueCallable,
    TorqueSeries,
    check_backend,
    check_state,
    time_grid,
    torque_function,
)
from dynamics.simulate.integrator import rk4_step
from dynamics.simulate.numeric import GroundRhs, Reference, SuspensionRig
from dynamics.simulate.ops import NUMPY
from dynamics.simulate.results import GroundResult, Recorder, non_finite_message, reference_failure_message
from dynamics.simulate.rig_changes import RigChange, RigTimeline
from dynamics.simulate.rig_values import RigValues
from dynamics.simulate.suspension_servo import reference_at
from dynamics.suspension import SuspensionArm
from dynamics.wires import constant_tensions


def simulate_ground(robot: RobotModel, rig: RigParams, suspension_arms: Sequence[SuspensionArm],
                    tau: TorqueCallable | TorqueSeries, t_span: Sequence[float], q0: np.ndarray,
                    v0: np.ndarray, dt: float = 1e-3, tensions_N: np.ndarray | None = None,
                    schedule: SuspensionSchedule | None = None, ideal: bool = False,
                    record_every: int = 1, backend: str = "compiled",
                    rig_values: RigValues | None = None, changes: Sequence[RigChange] = ()) -> GroundResult:
    """Simulate the robot on the ground rig in 1 g with the wires.

    - ``suspension_arms``: one per arm, in wire order (wire k hangs from arm k // 2,
      point k % 2 + 1).
    - ``tensions_N``: the tension servos' set-points (nw,) in N; default the constant
      gravity-cancelling solution (:func:`default_tensions`).
    - ``schedule``: suspension-joint references at the rig's sampling period; None:
      the rig computes them every sample from the measured arm (IK of the gimbals,
      their rate, and a backward difference for the acceleration), as the paper's DSP.
      Either advances within its sample (:func:`.suspension_servo.reference_at`).
    - ``ideal``: wires exactly vertical and tensions exactly constant (no servos),
      the paper's ideal: equals the space simulation for rigid links.
    - ``rig_values``: the rig's values per wire and per suspension joint; default those of
      ``rig`` (:meth:`RigValues.of_rig`).  Other values never recompile a kernel.
    - ``changes``: the rig's values and set-points changing during the run, each at the first rig
      sample at or after its time (:mod:`.rig_changes`: a fault, a safety stop); the modelled rig only.
    Other arguments as :func:`dynamics.simulate.simulate_space`.  ``dt`` must divide the
    sampling period.
    """
    recorder, failure, susp = run_rig(robot, rig, suspension_arms, tau, t_span, q0, v0, dt, tensions_N, schedule,
                                      ideal, record_every, backend, rig_values, prescribed=False, changes=changes)
    return recorder.ground_result(failure, robot, rig.wires, susp)


def run_rig(robot: RobotModel, rig: RigParams, suspension_arms: Sequence[SuspensionArm],
            drive: TorqueCallable | TorqueSeries, t_span: Sequence[float], q0: np.ndarray, v0: np.ndarray,
            dt: float, tensions_N: np.ndarray | None, schedule: SuspensionSchedule | None, ideal: bool,
            record_every: int, backend: str, rig_values: RigValues | None,
            prescribed: bool, changes: Sequence[RigChange] = ()) -> tuple[Recorder, str, SuspensionRig]:
    """The rig's time loop behind :func:`simulate_ground` (``drive``: arm torques, N·m) and
    :func:`dynamics.disturbance.predict_rig_disturbance` (``prescribed``: ``drive`` gives the
    arm accelerations, rad/s²); returns the recorder, why it stopped ("" at the end) and the
    suspension arms."""
    check_backend(backend)
    q0, v0 = check_state(robot, q0, v0)
    grid = time_grid(t_span, dt)
    torque = torque_function(robot, drive)
    per_sample = int(round(rig.sample_period_s / dt))
    if per_sample < 1 or abs(per_sample * dt - rig.sample_period_s) > 1e-12:
        raise ValueError(f"dt = {dt!r}: must divide the rig's sampling period {rig.sample_period_s} s")
    nw = len(robot.gimbal_frames)
    if len(suspension_arms) * 2 != nw:
        raise ValueError(f"{len(suspension_arms)} suspension arms given: the robot has {nw} wires, "
                         f"two per suspension arm")
    nominal = default_tensions(robot, rig.gravity_m_s2) if tensions_N is None else np.asarray(tensions_N, dtype=float)
    if nominal.shape != (nw,):
        raise ValueError(f"tensions_N has shape {nominal.shape}: expected ({nw},)")
    if ideal and changes:
        raise ValueError("changes: the ideal rig has no run-time values to change (ideal=False for changes)")
    sizes = (nw, 4 * len(suspension_arms), len(robot.arm_joint_names))
    timeline = RigTimeline(RigValues.of_rig(rig, nw, len(suspension_arms)) if rig_values is None else rig_values,
                           nominal, changes, grid, per_sample, sizes)
    susp = SuspensionRig(suspension_arms, rig, timeline.values.servo)
    rhs = GroundRhs(robot, rig, susp, nominal, timeline.values, ideal, prescribed)
    x = np.concatenate([q0, v0])
    if not ideal:
        try:
            start = rhs.measured_reference(x, None)
        except ValueError as error:
            raise ValueError(f"initial state: the suspension arms cannot follow the gimbals: {error}") from error
        x = np.concatenate([x, np.zeros(2 * nw), start[0], start[1]])
    recorder = Recorder(None if prescribed else rhs.dyn, record_every)
    found = (kernels.available(lambda: kernels.ground_kernels(robot, rig, suspension_arms, ideal, per_sample,
                                                              prescribed))
             if backend == "compiled" else None)
    if found is not None:
        failure = run_ground_kernels(found, rhs, timeline, drive, torque, grid, x, dt, schedule, recorder, per_sample)
    else:
        failure = _run_numeric(rhs, timeline, torque, grid, x, dt, schedule, recorder, per_sample)
    return recorder, failure, susp


_DEFAULT_TENSIONS: dict[tuple[str, tuple[str, ...], tuple[str, ...], float], np.ndarray] = {}
_DEFAULT_TENSIONS_KEPT = 16
"""Robots whose default tensions a process keeps (the oldest is dropped)."""


def default_tensions(robot: RobotModel, gravity_m_s2: float) -> np.ndarray:
    """The gravity-cancelling constant tensions (nw,) N of ``robot`` in ``gravity_m_s2`` m/s²
    (:func:`dynamics.wires.constant_tensions`), computed once per model and gravity in a process."""
    key = (robot.model.saveToString(), robot.arm_joint_names, robot.gimbal_frames, float(gravity_m_s2))
    if key not in _DEFAULT_TENSIONS:
        if len(_DEFAULT_TENSIONS) >= _DEFAULT_TENSIONS_KEPT:
            _DEFAULT_TENSIONS.pop(next(iter(_DEFAULT_TENSIONS)))
        _DEFAULT_TENSIONS[key] = constant_tensions(robot, gravity_m_s2).tensions_N
    return _DEFAULT_TENSIONS[key].copy()


def _run_numeric(rhs: GroundRhs, timeline: RigTimeline, torque: TorqueCallable, grid: np.ndarray, x: np.ndarray,
                 dt: float, schedule: SuspensionSchedule | None, recorder: Recorder, per_sample: int) -> str:
    """:func:`run_rig`'s time loop on the Pinocchio RHS; returns why it stopped ("" when it
    reached the end)."""
    lay = rhs.layout
    reference: Reference | None = None
    for k, t in enumerate(grid):
        if timeline.due(k):
            x = timeline.advance(k, x, lay)
            rhs.use(timeline.values, timeline.nominal_N)
        held_tau = torque(t, x[lay.q], x[lay.v])
        since = (k % per_sample) * dt
        if not rhs.ideal and k % per_sample == 0:
            try:
                reference = (schedule.sample(t) if schedule is not None
                             else rhs.measured_reference(x, None if reference is None else reference[1]))
            except ValueError as error:
                recorder.record(k, t, x[lay.q], x[lay.v], held_tau, **rhs.row(x, None))
                return reference_failure_message(t, error)
        if k % recorder.every == 0:
            row = rhs.row(x, None if reference is None else reference_at(reference, since)[0])
        else:
            row = {}
        recorder.record(k, t, x[lay.q], x[lay.v], held_tau, **row)
        if k == grid.size - 1:
            break
        x = rk4_step(partial(rhs.rate, drive=held_tau, reference=reference), since, x, dt, rhs.robot.floating, NUMPY)
        if not np.all(np.isfinite(x)):
            return non_finite_message(t + dt)
    return ""
