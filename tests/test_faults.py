"""Faults on the rig: each fault's physics, both backends alike, the safety monitor and its stop, the report."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

from dynamics.faulted_run import motor_torque, read_rig, simulate_faulted
from dynamics.faults import Fault, FaultKind, fault_changes
from dynamics.params import RigParams
from dynamics.robot import two_link_arm
from dynamics.safety import SafetyMonitor, SafetyParams, stop_change
from dynamics.simulate import RigValues, TorqueSeries, simulate_ground
from dynamics.simulate.motor_law import MotorLaw
from dynamics.simulate.rig_changes import RigChange
from dynamics.testbed import suspension_for
from planner.certification import certify
from planner.errors import InputError
from planner.faults import arm_reference, monitor_of, parse_fault, run_faults, safety_rows
from planner.pipeline import build_ocp, make_setup
from planner.problem import load_scenario

TOL = {
    "backends": 1e-9,            # compiled against numeric, rad and N
    "same_run": 1e-12,           # twins of one computation, N·m
    "clip_twin_rad": 1e-10,      # a saturated motor against its torque clipped beforehand
    "stuck_stretch_N": 1e-3,     # a frozen wire's tension against k x its stretch
    "settled_N": 0.5,            # a servo settled on its new target (residual friction 0.05 N, arm drift)
    "stalled_m": 1e-5,           # a stalled suspension joint after its braking (1 ms)
}
SAMPLE_S = 0.01
DETECTION_SAMPLES = 3
"""The target: every fault detected within 3 monitor samples of its onset."""


@pytest.fixture(scope="module")
def rig():
    robot, params = two_link_arm(), RigParams()
    arms = suspension_for(robot, params)
    return robot, params, arms, RigValues.of_rig(params, 2, 1).checked(2, 4, 2), np.array([78.48, 78.48])


@pytest.fixture(scope="module")
def planned():
    """The two-link scenario planned and certified once: setup, plan, verification."""
    setup = make_setup(load_scenario("two-link-point-to-point"))
    ocp = build_ocp(setup)
    certified = certify(setup, ocp, ocp.solve())
    assert certified.verification.ok, certified.verification.message
    return setup, certified.plan, certified.verification


def _replay(planned):
    setup, _, verification = planned
    t = verification.t
    return TorqueSeries(t[:-1], verification.tau_rig), verification.ground.q[0], verification.ground.v[0]


def _ground(planned, faults, end_s=1.6, **kwargs):
    """The planned replay on the rig with ``faults`` (no monitor), every step recorded."""
    setup, _, verification = planned
    tau, q0, v0 = _replay(planned)
    values = RigValues.of_rig(setup.rig, 2, 1).checked(2, 4, 2)
    changes = fault_changes(faults, values, setup.nominal_tensions_N, setup.robot, setup.arms)
    return simulate_ground(setup.robot, setup.rig, setup.arms, tau, (0.0, end_s), q0, v0,
                           dt=float(verification.t[1] - verification.t[0]), tensions_N=setup.nominal_tensions_N,
                           changes=changes, **kwargs), changes


def _faulted(planned, faults, end_s=None, backend="compiled", params=SafetyParams()):
    """The planned replay with ``faults`` watched by the rig's monitor and stopped where it trips."""
    setup, plan, verification = planned
    tau, q0, v0 = _replay(planned)
    return simulate_faulted(setup.robot, setup.rig, setup.arms, tau, (0.0, end_s or plan.duration_s), q0, v0,
                            setup.nominal_tensions_N, faults, monitor_of(setup, params), np.array([40.0, 25.0]),
                            arm_reference(setup, plan, verification.t), backend=backend)


def _holding(values, q0, n=2):
    """Values whose DD motors hold ``q0`` stiffly (a still arm: the wires' own dynamics show)."""
    return replace(values, motors=replace(MotorLaw.commanded(n), hold=np.ones(n), kp_Nm_rad=np.full(n, 3000.0),
                                          kd_Nms_rad=np.full(n, 200.0), q_hold_rad=np.asarray(q0, dtype=float)))


def test_a_fault_strikes_at_the_first_rig_sample_at_or_after_its_time(planned):
    fault_free = planned[2].ground
    broken, _ = _ground(planned, [Fault(FaultKind.WIRE_BREAK, "gimbal_tip", 1.503)])
    k = int(round(1.51 / 1e-3))
    np.testing.assert_array_equal(broken.q[:k + 1], fault_free.q[:k + 1])   # the state at 1.51 s is not yet moved
    np.testing.assert_array_equal(broken.wire_tension[:k, 1], fault_free.wire_tension[:k, 1])
    assert np.all(broken.wire_tension[k:, 1] == 0.0)
    assert np.abs(broken.q[-1] - fault_free.q[broken.t.size - 1]).max() > 0.02   # the arm falls


def test_compiled_faults_and_stop_equal_numeric(planned):
    """Every kind in one run, the last two after the stop (the slack wire trips the monitor)."""
    faults = [Fault(FaultKind.SENSOR_BIAS, "gimbal_J2", 0.10, 3.0), Fault(FaultKind.DD_SATURATION, "J1", 0.12, 0.05),
              Fault(FaultKind.SERVO_STUCK, "gimbal_tip", 0.145),
              Fault(FaultKind.SERVO_SATURATED, "gimbal_J2", 0.17, 76.0),
              Fault(FaultKind.WIRE_SLACK, "gimbal_J2", 0.20, 60.0), Fault(FaultKind.SUSPENSION_STALL, "left", 0.24),
              Fault(FaultKind.WIRE_BREAK, "gimbal_J2", 0.25)]
    runs = [_faulted(planned, faults, 0.3, backend, SafetyParams(after_stop_s=0.1))
            for backend in ("compiled", "numeric")]
    trips = [run.trip for run in runs]
    assert trips[0] is not None and trips[1] is not None and trips[0].time_s == trips[1].time_s < 0.24
    assert [(e.channel, e.label) for e in trips[0].excesses] == [(e.channel, e.label) for e in trips[1].excesses]
    for name in ("unstopped", "stopped"):
        a, b = getattr(runs[0], name), getattr(runs[1], name)
        assert a.ok and b.ok and a.t.size == b.t.size
        for series in ("q", "v", "wire_tension", "suspension_q", "wire_inclination"):
            assert np.abs(getattr(a, series) - getattr(b, series)).max() < TOL["backends"], (name, series)


def test_a_lost_set_point_moves_the_tension_continuously_to_the_new_one(rig):
    robot, params, arms, values, nominal = rig
    q0 = robot.neutral()
    held = _holding(values, q0)
    change = fault_changes([Fault(FaultKind.WIRE_SLACK, "gimbal_tip", 0.1, 50.0)], held, nominal, robot, arms)
    run = simulate_ground(robot, params, arms, lambda t, q, v: np.zeros(2), (0.0, 1.5), q0, np.zeros(2),
                          tensions_N=nominal, rig_values=held, changes=change)
    tip = run.wire_tension[:, 1]
    k = int(round(0.1 / 1e-3))
    assert abs(tip[k] - tip[k - 1]) < 0.5                     # no jump at the fault
    assert tip[k + 20] < tip[k] - 5.0                          # falling with the 7.8 Hz loop
    assert abs(tip[-1] - 50.0) < TOL["settled_N"]


def test_a_jump_of_the_sensor_bias_moves_the_true_tension_the_other_way(rig):
    robot, params, arms, values, nominal = rig
    q0 = robot.neutral()
    held = _holding(values, q0)
    change = fault_changes([Fault(FaultKind.SENSOR_BIAS, "gimbal_J2", 0.1, 8.0)], held, nominal, robot, arms)
    run = simulate_ground(robot, params, arms, lambda t, q, v: np.zeros(2), (0.0, 1.5), q0, np.zeros(2),
                          tensions_N=nominal, rig_values=held, changes=change)
    k = int(round(0.1 / 1e-3))
    assert abs(run.wire_tension[k, 0] - run.wire_tension[k - 1, 0]) < 0.5
    assert abs(run.wire_tension[-1, 0] - (nominal[0] - 8.0)) < TOL["settled_N"]


def test_a_frozen_servo_makes_the_tension_follow_the_wires_stretch(planned):
    run, changes = _ground(planned, [Fault(FaultKind.SERVO_STUCK, "gimbal_tip", 1.0)], end_s=1.2)
    k = int(round(1.0 / 1e-3))
    stiffness = changes[0].values.wires.stiffness_N_m[1]
    stretch = run.wire_length[k:, 1] - run.wire_length[k, 1]
    assert np.abs(stretch).max() > 2e-4                       # the wire stretched by 10 N: the test can fail
    expected = run.wire_tension[k, 1] + stiffness * stretch
    assert np.abs(run.wire_tension[k:, 1] - expected).max() < TOL["stuck_stretch_N"]


def test_a_saturated_servo_holds_no_more_than_its_size(planned):
    run, _ = _ground(planned, [Fault(FaultKind.SERVO_SATURATED, "gimbal_tip", 1.0, 70.0)], end_s=1.3)
    k = int(round(1.0 / 1e-3))
    assert run.wire_tension[k:, 1].max() <= 70.0 and run.wire_tension[k:, 1].min() > 60.0
    assert run.wire_tension[:k, 1].min() > 78.0


def test_a_stalled_suspension_arm_stops_while_the_gimbals_move_on(planned):
    run, _ = _ground(planned, [Fault(FaultKind.SUSPENSION_STALL, "left", 1.0)], end_s=1.3)
    k = int(round(1.0 / 1e-3))
    still = run.suspension_q[k + 5:] - run.suspension_q[k + 5]
    assert np.abs(still).max() < TOL["stalled_m"]
    assert run.wire_inclination[-1].max() > 10 * run.wire_inclination[k].max()


def test_a_saturated_dd_motor_equals_its_torque_clipped(planned):
    setup, _, verification = planned
    size = 0.02
    run, changes = _ground(planned, [Fault(FaultKind.DD_SATURATION, "J2", 1.0, size)], end_s=1.5)
    t, tau_rig = verification.t, verification.tau_rig.copy()
    clipped = tau_rig.copy()
    clipped[1000:, 1] = np.clip(clipped[1000:, 1], -size, size)
    assert np.abs(tau_rig[1000:1500, 1]).max() > 2 * size      # the clip bites
    twin = simulate_ground(setup.robot, setup.rig, setup.arms, TorqueSeries(t[:-1], clipped), (0.0, 1.5),
                           verification.ground.q[0], verification.ground.v[0], tensions_N=setup.nominal_tensions_N)
    assert np.abs(run.q - twin.q).max() < TOL["clip_twin_rad"]
    fault_free = RigChange(0.0, RigValues.of_rig(setup.rig, 2, 1).checked(2, 4, 2), setup.nominal_tensions_N)
    applied = motor_torque(setup.robot, run, fault_free, changes, SAMPLE_S)
    np.testing.assert_allclose(applied[:-1], twin.tau[:-1], rtol=0.0, atol=TOL["same_run"])


def test_the_monitor_stays_quiet_on_the_fault_free_run(planned):
    setup, _, verification = planned
    values = RigValues.of_rig(setup.rig, 2, 1).checked(2, 4, 2)
    start = RigChange(0.0, values, setup.nominal_tensions_N)
    monitor = SafetyMonitor.of(SafetyParams(), setup.robot, setup.arms, np.array([2.0, 2.0]), planned=False)
    t, readings = read_rig(monitor, setup.robot, verification.ground, start, [], None)
    assert t.size == int(round(verification.t[-1] / SAMPLE_S)) + 1
    assert monitor.first_trip(t, readings) is None
    tighter = SafetyMonitor.of(SafetyParams(tension_window_N=0.01), setup.robot, setup.arms, np.array([2.0, 2.0]),
                               planned=False)
    trip = tighter.first_trip(t, readings)                     # the monitor can trip on these readings
    assert trip is not None and {e.channel for e in trip.excesses} == {"tension_window"}


@pytest.mark.parametrize("spec", ["wire_slack:gimbal_tip@1.5", "wire_break:gimbal_J2@1.5",
                                  "servo_stuck:gimbal_tip@1.5", "servo_saturated:gimbal_tip@1.5:60",
                                  "sensor_bias:gimbal_J2@1.5:10", "suspension_stall:left@1.5",
                                  "dd_saturation:J2@1.0:0.02"])
def test_every_fault_is_detected_within_three_samples_and_the_report_says_how_far_the_arm_went(planned, spec):
    setup, plan, verification = planned
    section = run_faults(setup, plan, verification, [parse_fault(spec, setup, plan.duration_s)])
    assert parse_fault(section["injected"][0]["spec"]) == parse_fault(spec)
    assert section["detected"] and 0 <= section["detection"]["delay_samples"] <= DETECTION_SAMPLES
    before, after = section["before_stop"], section["after_stop"]
    assert before["to_s"] == section["detection"]["time_s"]
    assert set(before["joint_excursion_rad"]) == {"J1", "J2"} and set(before["ee_excursion_m"]) == {"ee"}
    assert before["max_joint_excursion_rad"] < 1e-3         # stopped before the arm went anywhere
    assert after["to_s"] == pytest.approx(before["to_s"] + SafetyParams().after_stop_s)
    assert section["simulation"]["stopped"] == "reached the end of the time span"


def test_the_stop_holds_the_arm_and_stops_the_suspension(planned):
    run = _faulted(planned, [Fault(FaultKind.SENSOR_BIAS, "gimbal_J2", 1.5, 10.0)])
    stopped, k = run.stopped, int(round(run.trip.time_s / 1e-3))
    np.testing.assert_array_equal(stopped.q[:k + 1], run.unstopped.q[:k + 1])   # the stop changes nothing before it
    assert np.abs(stopped.suspension_q[k + 5:] - stopped.suspension_q[k + 5]).max() < TOL["stalled_m"]
    q_hold = run.stop.values.motors.q_hold_rad
    assert np.abs(stopped.v[-1]).max() < 0.1 * np.abs(stopped.v[k]).max()      # the holding PD brakes the arm
    assert np.abs(stopped.q[-1] - q_hold).max() < 5e-3


def test_a_fault_after_the_stop_still_strikes(planned):
    faults = [Fault(FaultKind.DD_SATURATION, "J2", 1.0, 0.02), Fault(FaultKind.WIRE_BREAK, "gimbal_tip", 1.2)]
    run = _faulted(planned, faults)
    assert run.trip.time_s < 1.2 and run.stopped.t[-1] > 1.2
    after = run.stopped.t >= 1.2 - 1e-9
    assert np.all(run.stopped.wire_tension[after, 1] == 0.0)
    assert np.all(run.stopped_changes[-1].values.motors.hold == 1.0)          # still holding after the break
    assert np.all(run.stopped_changes[-1].values.servo.speed == 0.0)


def test_a_break_leaves_the_tension_limit_and_the_dd_motors_cannot_hold_the_arm(planned):
    setup, plan, verification = planned
    section = run_faults(setup, plan, verification, [parse_fault("wire_break:gimbal_tip@1.5", setup)])
    assert "wire_tension (before_stop)" in section["left_limits"]
    assert section["after_stop"]["max_joint_drift_rad"] > 0.05     # the wires, not the motors, carry the arm in 1 g
    assert section["after_stop"]["limits"]["dd_torque_rig"]["ok"]  # the holding PD stays within the DD limits


def test_the_stop_change_holds_at_the_mass_matrix_bandwidth(rig):
    robot, _, _, values, nominal = rig
    q = robot.configuration([0.3, -0.4])
    stop = stop_change(SafetyParams(hold_bandwidth_hz=2.0), robot, values, nominal, q, 1.0, np.array([40.0, 25.0]))
    inertia = np.diag(pin.crba(robot.model, robot.model.createData(), q))
    np.testing.assert_allclose(stop.values.motors.kp_Nm_rad, inertia * (4 * np.pi) ** 2)
    np.testing.assert_allclose(stop.values.motors.torque_limit_Nm, [40.0, 25.0])
    assert np.all(stop.values.servo.speed == 0.0) and np.all(stop.nominal_N == nominal)


def test_safety_rows_give_a_bound_per_channel_column(planned):
    setup, _, _ = planned
    header, rows = safety_rows(setup)
    assert header == ["channel", "column", "bound", "unit", "source"]
    channels = {row[0] for row in rows}
    assert {"tension_window", "wire_inclination", "suspension_following", "joint_speed", "joint_speed_error",
            "motor_torque_error", "sample_period"} <= channels
    following = {row[1]: row[2] for row in rows if row[0] == "suspension_following"}
    assert following == {"left/phi_L1": 2e-4, "left/d_sL1": 2e-4, "left/phi_L2": 2e-4, "left/d_sL2": 2e-4}


@pytest.mark.parametrize("spec, fault", [
    ("wire_break:right/gimbal_J3@2.0", Fault(FaultKind.WIRE_BREAK, "right/gimbal_J3", 2.0)),
    ("wire_slack:left/gimbal_J5@1.5", Fault(FaultKind.WIRE_SLACK, "left/gimbal_J5", 1.5)),
    ("sensor_bias:left/gimbal_J3@0.5:-2.5", Fault(FaultKind.SENSOR_BIAS, "left/gimbal_J3", 0.5, -2.5)),
    ("dd_saturation:left/J2@1:0", Fault(FaultKind.DD_SATURATION, "left/J2", 1.0, 0.0)),
])
def test_a_fault_spec_parses(spec, fault):
    assert parse_fault(spec) == fault


@pytest.mark.parametrize("spec, text", [
    ("wire_break", r"spec 'wire_break': expected KIND:TARGET@TIME\[:SIZE\]"),
    ("wire_cut:gimbal_tip@1", r"kind 'wire_cut': allowed: wire_slack, wire_break, .*dd_saturation"),
    ("wire_break:@1", r"target '': must name a wire"),
    ("wire_break:gimbal_tip@soon", r"time 'soon': must be a number in s"),
    ("wire_break:gimbal_tip@nan", r"time 'nan': must be a finite number in s"),
    ("wire_break:gimbal_tip@3.0", r"time '3': must lie in \[0, 3\) \(the plan's duration\) s"),
    ("wire_break:gimbal_tip@-1", r"time '-1': must lie in \[0, 3\)"),
    ("wire_break:gimbal_tip@1:5", r"wire_break: takes no size \(got 5.0\)"),
    ("servo_saturated:gimbal_tip@1", r"servo_saturated: needs a size, the largest tension the servo holds in N"),
    ("servo_saturated:gimbal_tip@1:-3", r"servo_saturated: size -3.0 N: must be finite and >= 0 N"),
    ("dd_saturation:J2@1:lots", r"size 'lots': must be a number in N·m"),
    ("wire_break:left/gimbal_J5@1", r"target 'left/gimbal_J5' is not a wire of this robot; allowed: gimbal_J2, "
                                    r"gimbal_tip"),
    ("suspension_stall:right@1", r"target 'right' is not a suspension arm of this robot; allowed: left"),
])
def test_a_bad_fault_spec_names_the_part_and_what_is_allowed(planned, spec, text):
    setup, _, _ = planned
    with pytest.raises(InputError, match=r"--fault '" + spec.split("@")[0].split(":")[0]):
        parse_fault(spec, setup, 3.0)
    with pytest.raises(InputError, match=text):
        parse_fault(spec, setup, 3.0)


def test_bad_rig_values_and_changes_are_named(rig):
    robot, params, arms, values, nominal = rig
    half = replace(values, wires=replace(values.wires, attached=np.array([1.0, 0.5])))
    with pytest.raises(ValueError, match=r"WireModes.attached = \[1.0, 0.5\]: must be 0 or 1"):
        half.checked(2, 4, 2)
    capped = replace(values, wires=replace(values.wires, tension_cap_N=np.array([np.inf, -1.0])))
    with pytest.raises(ValueError, match=r"WireModes.tension_cap_N = \[inf, -1.0\]: must be >= 0"):
        capped.checked(2, 4, 2)
    late = RigChange(2.0, values, nominal)
    with pytest.raises(ValueError, match=r"changes\[0\].time_s = 2.0: must lie in the time span 0.0..1.0 s"):
        simulate_ground(robot, params, arms, lambda t, q, v: np.zeros(2), (0.0, 1.0), robot.neutral(), np.zeros(2),
                        changes=[late])
    with pytest.raises(ValueError, match="the ideal rig has no run-time values"):
        simulate_ground(robot, params, arms, lambda t, q, v: np.zeros(2), (0.0, 1.0), robot.neutral(), np.zeros(2),
                        ideal=True, changes=[RigChange(0.5, values, nominal)])
    with pytest.raises(ValueError, match="target 'gimbal_J9' is not a wire of this robot"):
        fault_changes([Fault(FaultKind.WIRE_BREAK, "gimbal_J9", 0.5)], values, nominal, robot, arms)
