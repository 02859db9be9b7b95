"""Faults on the rig, from the planner's side: ``--fault`` specs, the faulted replay, its report.

``spacebed verify RUN_DIR --fault KIND:TARGET@TIME[:SIZE]`` (repeatable) replays the run's plan
on the rig model as the verification does (the rig's motor schedule ``tau_rig`` open loop, the
suspension arms following the measured arm) with every given fault injected in the same run
(:mod:`dynamics.faults`), watched by the rig's safety monitor (:mod:`dynamics.safety`), which
stops the manoeuvre where it trips (:mod:`dynamics.faulted_run`).

- :func:`parse_fault`: a spec to a :class:`dynamics.faults.Fault` (:class:`InputError` naming the
  spec, the part and what is allowed).
- :func:`run_faults`: the ``faults`` section of ``report.json``: what was injected, when the
  monitor tripped (delay in monitor samples), the worst excursion of the arm (rad per joint, mm
  per end effector, against the fault-free ground run) and of the wires before the stop, the
  drift after it, and the verification limits each phase left.
- :func:`safety_rows`: the monitor's bounds, for ``rig/safety.csv``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from dynamics.faulted_run import ArmReference, FaultedRun, motor_torque, simulate_faulted
from dynamics.faults import RULES, Fault, FaultKind, check_fault, targets
from dynamics.safety import SafetyMonitor, SafetyParams
from dynamics.simulate import GroundResult, TorqueSeries
from dynamics.simulate.rig_changes import effective_time
from planner.errors import InputError, printable
from planner.limits import Quantity, Stage, limits_for, rig_torque_bound, speed_bound
from planner.plan import Plan, worst_of
from planner.setup import Setup
from planner.trajectory import sample_plan
from planner.verify import Verification, ee_positions

SPEC = "KIND:TARGET@TIME[:SIZE]"
"""The form of a fault spec (``--fault``)."""

EXAMPLE = "wire_break:right/gimbal_J3@2.0"

_PHYSICAL = (Quantity.RIG_TORQUE, Quantity.ARM_SPEED, Quantity.ARM_POSITION, Quantity.SUSPENSION_POSITION,
             Quantity.WIRE_INCLINATION, Quantity.WIRE_TENSION)
"""Verification quantities a faulted ground run has, checked before and after the stop."""
_FIDELITY = (Quantity.GROUND_JOINT_ERROR, Quantity.GROUND_EE_ERROR)
"""Checked before the stop only (after it the rig holds, space moves on)."""


def _bad(text: str, part: str, value: str, allowed: str) -> InputError:
    return InputError(f"--fault {printable(repr(text))}: {part} {printable(repr(value))}: {allowed}")


def _number(text: str, part: str, value: str, unit: str) -> float:
    try:
        number = float(value)
    except ValueError:
        raise _bad(text, part, value, f"must be a number in {unit}") from None
    if not np.isfinite(number):
        raise _bad(text, part, value, f"must be a finite number in {unit}")
    return number


def parse_fault(text: str, setup: Setup | None = None, duration_s: float | None = None) -> Fault:
    """The fault of a spec ``KIND:TARGET@TIME[:SIZE]`` (TIME in s, SIZE in the kind's unit);
    with ``setup`` its target is checked against the robot, with ``duration_s`` its time against
    the plan's [0, duration).  Raises InputError naming the spec, the part and what is allowed."""
    head, at, tail = text.partition("@")
    kind_name, colon, target = head.partition(":")
    if not (at and colon):
        raise _bad(text, "spec", text, f"expected {SPEC}, e.g. {EXAMPLE}")
    kinds = ", ".join(k.value for k in FaultKind)
    if kind_name not in {k.value for k in FaultKind}:
        raise _bad(text, "kind", kind_name, f"allowed: {kinds}")
    kind = FaultKind(kind_name)
    if not target:
        raise _bad(text, "target", target, f"must name a {RULES[kind].target}")
    time_text, sized, size_text = tail.partition(":")
    time_s = _number(text, "time", time_text, "s")
    size = _number(text, "size", size_text, RULES[kind].unit or "-") if sized else None
    return _checked(Fault(kind, target, time_s, size), text, setup, duration_s)


def _checked(fault: Fault, text: str, setup: Setup | None, duration_s: float | None) -> Fault:
    """``fault`` (of the spec ``text``) checked: its time in [0, ``duration_s``), the rest by
    :func:`dynamics.faults.check_fault` (its target against ``setup``'s robot where given)."""
    if fault.time_s < 0.0 or (duration_s is not None and fault.time_s >= duration_s):
        span = "[0, inf)" if duration_s is None else f"[0, {duration_s:g}) (the plan's duration)"
        raise _bad(text, "time", f"{fault.time_s:g}", f"must lie in {span} s")
    try:
        check_fault(fault, None if setup is None else targets(setup.robot, setup.arms, fault.kind))
    except ValueError as error:
        raise InputError(f"--fault {printable(repr(text))}: {error}") from None
    return fault


def arm_reference(setup: Setup, plan: Plan, t: np.ndarray) -> ArmReference:
    """The plan's arm-joint speeds (rad/s) at the times ``t`` (s), for the monitor."""
    return ArmReference(t, sample_plan(plan, setup.robot, t).v[:, setup.robot.arm_v_indices])


def monitor_of(setup: Setup, params: SafetyParams = SafetyParams()) -> SafetyMonitor:
    """The rig's safety monitor for ``setup``: its DD speed limits are the scenario's joint-speed bounds."""
    return SafetyMonitor.of(params, setup.robot, setup.arms, speed_bound(setup), planned=True)


def safety_rows(setup: Setup, params: SafetyParams = SafetyParams()) -> tuple[list[str], list[list[str | float]]]:
    """The monitor's bounds for ``rig/safety.csv``: header and rows (channel, column, bound, unit, source)."""
    return monitor_of(setup, params).rows()


def run_faults(setup: Setup, plan: Plan, verification: Verification, faults: Sequence[Fault],
               params: SafetyParams = SafetyParams()) -> dict[str, object]:
    """Replay ``plan`` on the rig with ``faults`` (together) and the safety monitor; the ``faults``
    section of report.json.  ``verification``: the plan's (its ``tau_rig`` and fault-free runs)."""
    duration = float(verification.t[-1])
    for fault in faults:
        _checked(fault, fault.spec, setup, duration)
    robot, t = setup.robot, verification.t
    reference = arm_reference(setup, plan, t)
    run = simulate_faulted(robot, setup.rig, setup.arms, TorqueSeries(t[:-1], verification.tau_rig), (0.0, duration),
                           verification.ground.q[0], verification.ground.v[0], setup.nominal_tensions_N, faults,
                           monitor_of(setup, params), rig_torque_bound(setup), reference,
                           rig_values=setup.rig_values)
    dt = float(t[1] - t[0])
    onset = int(round(run.onset_s / dt))
    trip = run.unstopped.t.size - 1 if run.trip is None else int(round(run.trip.time_s / dt))
    end = min(trip, verification.ground.t.size - 1, verification.space.t.size - 1, run.unstopped.t.size - 1)
    limits = {"before_stop": _limits(setup, run, False, slice(onset, end + 1), verification.space.q[onset:end + 1])}
    before = _before_stop(setup, verification, run.unstopped, onset, end)
    phases: dict[str, dict[str, object] | None] = {"before_stop": {**before, "limits": limits["before_stop"]},
                                                   "after_stop": None}
    if run.stopped is not None:
        limits["after_stop"] = _limits(setup, run, True, slice(trip, run.stopped.t.size), None)
        phases["after_stop"] = {**_after_stop(setup, run.stopped, trip), "limits": limits["after_stop"]}
    return {
        "injected": [_injected(fault, params.sample_period_s) for fault in faults],
        "monitor": {"sample_period_s": params.sample_period_s, "after_stop_s": params.after_stop_s,
                    "bounds": "rig/safety.csv"},
        "detected": run.trip is not None,
        "detection": None if run.trip is None else {
            "time_s": run.trip.time_s, "delay_samples": run.delay_samples,
            "delay_s": run.trip.time_s - min(f.time_s for f in faults),
            "tripped": [{"channel": e.channel, "column": e.label, "value": e.value, "bound": e.bound, "unit": e.unit}
                        for e in run.trip.excesses]},
        **phases,
        "left_limits": [f"{name} ({phase})" for phase, reports in limits.items()
                        for name, report in reports.items() if not report["ok"]],
        "simulation": {"unstopped": run.unstopped.message,
                       "stopped": None if run.stopped is None else run.stopped.message},
    }


def _injected(fault: Fault, period_s: float) -> dict[str, object]:
    rule = RULES[fault.kind]
    size = rule.default if fault.size is None else fault.size
    return {"spec": fault.spec, "kind": fault.kind.value, "target": fault.target, "time_s": fault.time_s,
            "size": size, "unit": rule.unit or None, "effective_s": effective_time(fault.time_s, 0.0, period_s)}


def _per(labels: Sequence[str], values: np.ndarray) -> dict[str, float]:
    return {label: float(value) for label, value in zip(labels, values)}


def _wires(setup: Setup, run: GroundResult, rows: slice, reference: np.ndarray | None) -> dict[str, object]:
    """Per wire: the true tension's range (and its largest change from ``reference`` (K, nw) N), and the
    largest inclination, over ``rows``."""
    tension = np.maximum(run.wire_tension[rows], 0.0)
    out: dict[str, object] = {}
    for j, wire in enumerate(setup.robot.gimbal_frames):
        entry = {"min": float(tension[:, j].min()), "max": float(tension[:, j].max())}
        if reference is not None:
            entry["max_change"] = float(np.abs(tension[:, j] - np.maximum(reference[:, j], 0.0)).max())
        out[wire] = entry
    return {"wire_tension_N": out,
            "wire_inclination_rad": _per(setup.robot.gimbal_frames, run.wire_inclination[rows].max(axis=0))}


def _arm(setup: Setup, q: np.ndarray, q_reference: np.ndarray, name: str) -> dict[str, object]:
    """The largest arm-joint difference (rad) and end-effector distance (m) of ``q`` (K, nq) from
    ``q_reference`` (K, nq), per joint and per end effector, as ``joint_{name}_rad`` / ``ee_{name}_m``."""
    robot = setup.robot
    joints = np.abs(q[:, robot.arm_q_indices] - q_reference[:, robot.arm_q_indices]).max(axis=0)
    ee = np.linalg.norm(ee_positions(setup, q) - ee_positions(setup, q_reference), axis=-1).max(axis=0)
    return {f"joint_{name}_rad": _per(robot.arm_joint_names, joints), f"max_joint_{name}_rad": float(joints.max()),
            f"ee_{name}_m": _per(robot.ee_frames, ee), f"max_ee_{name}_m": float(ee.max())}


def _limits(setup: Setup, run: FaultedRun, stopped: bool, rows: slice, space_q: np.ndarray | None
            ) -> dict[str, dict[str, object]]:
    """The verification limits of the faulted run (the stopped one, or the one without a stop) over
    ``rows``; the fidelity ones against the space run's configurations ``space_q`` (same rows) where given."""
    robot = setup.robot
    arm_q, arm_v = robot.arm_q_indices, robot.arm_v_indices
    faulted, changes = (run.stopped, run.stopped_changes) if stopped and run.stopped else (run.unstopped, run.changes)
    observed = {
        Quantity.RIG_TORQUE: motor_torque(robot, faulted, run.start, changes, run.period_s)[rows],
        Quantity.ARM_SPEED: faulted.v[rows][:, arm_v],
        Quantity.ARM_POSITION: faulted.q[rows][:, arm_q],
        Quantity.SUSPENSION_POSITION: faulted.suspension_q[rows],
        Quantity.WIRE_INCLINATION: faulted.wire_inclination[rows],
        Quantity.WIRE_TENSION: np.maximum(faulted.wire_tension[rows], 0.0),
    }
    if space_q is not None:
        q = faulted.q[rows]
        observed[Quantity.GROUND_JOINT_ERROR] = q[:, arm_q] - space_q[:, arm_q]
        observed[Quantity.GROUND_EE_ERROR] = np.linalg.norm(ee_positions(setup, q) - ee_positions(setup, space_q),
                                                            axis=-1)
    reports = {}
    for entry in limits_for(Stage.VERIFY):
        if entry.quantity in observed:
            lower, upper = entry.bounds_of(setup)
            reports[entry.name] = worst_of(entry.name, entry.unit, observed[entry.quantity], lower, upper,
                                           entry.labels(setup), faulted.t[rows]).to_dict()
    return reports


def _before_stop(setup: Setup, verification: Verification, faulted: GroundResult, onset: int,
                 end: int) -> dict[str, object]:
    """Rows ``onset..end`` of the run without a stop (the stopped run's, up to the trip): the arm and
    the wires against the fault-free ground run."""
    rows, base = slice(onset, end + 1), verification.ground
    return {"from_s": float(faulted.t[onset]), "to_s": float(faulted.t[end]),
            **_arm(setup, faulted.q[rows], base.q[rows], "excursion"),
            **_wires(setup, faulted, rows, base.wire_tension[rows])}


def _after_stop(setup: Setup, stopped: GroundResult, trip: int) -> dict[str, object]:
    """From the stop (row ``trip``) to the end of the stopped run: the drift from the pose held at the stop."""
    rows = slice(trip, stopped.t.size)
    held = np.repeat(stopped.q[trip:trip + 1], stopped.t.size - trip, axis=0)
    return {"from_s": float(stopped.t[trip]), "to_s": float(stopped.t[-1]),
            **_arm(setup, stopped.q[rows], held, "drift"), **_wires(setup, stopped, rows, None)}
