"""Forward simulation: invariants in 0 g, the paper's central claim on the ideal rig, the ground
rig's behaviour, bad input.  The backends' agreement is in ``test_simulate_backends.py``, the
tension servos' predicted response in ``test_tension_response.py``."""

from dataclasses import replace

import numpy as np
import pytest
from simulate_helpers import bang_bang, dual_arm_start

from dynamics.outcome import Status
from dynamics.params import RigParams, TensionLoopParams
from dynamics.robot import fixed_base_robot, single_arm, space_robot, two_link_arm
from dynamics.simulate import (
    GroundResult,
    RigValues,
    SimulationResult,
    SuspensionSchedule,
    TorqueSeries,
    simulate_ground,
    simulate_space,
)
from dynamics.testbed import suspension_for
from dynamics.wires import gimbal_positions

MOMENTUM_REL_TOL = 1e-8
ENERGY_REL_TOL = 1e-8
IDEAL_RIG_TOL_RAD = 1e-6


def test_free_floating_momentum_is_conserved_over_a_5s_manoeuvre():
    robot = space_robot()
    v0 = np.zeros(robot.model.nv)
    v0[:6] = [0.01, -0.02, 0.005, 0.01, 0.02, -0.01]
    v0[6:] = 0.05
    tau = bang_bang([3.0, 4.0, 2.0, 0.5, 0.5, 0.2, -3.0, 2.0, 2.0, 0.5, -0.5, 0.2], 2.5, 5.0)
    result = simulate_space(robot, tau, (0.0, 5.0), dual_arm_start(robot), v0, record_every=100)
    assert result.ok
    h0 = result.momentum[0]
    drift = np.abs(result.momentum - h0).max(axis=0)
    assert np.all(drift[:3] <= MOMENTUM_REL_TOL * np.linalg.norm(h0[:3]))
    assert np.all(drift[3:] <= MOMENTUM_REL_TOL * np.linalg.norm(h0[3:]))
    assert np.ptp(result.q[:, 7:], axis=0).max() > 0.3  # the arms really moved


def test_kinetic_energy_is_conserved_without_torque():
    robot = space_robot()
    v0 = np.zeros(robot.model.nv)
    v0[6:] = np.linspace(-0.3, 0.3, 12)
    result = simulate_space(robot, lambda t, q, v: np.zeros(12), (0.0, 5.0), dual_arm_start(robot), v0,
                            record_every=100)
    energy = result.kinetic_energy
    assert energy[0] > 0.1
    assert np.abs(energy - energy[0]).max() <= ENERGY_REL_TOL * energy[0]


@pytest.mark.parametrize("make_robot", [two_link_arm, single_arm, space_robot], ids=["two-link", "3-D arm",
                                                                                   "free-floating"])
def test_ideal_rig_reproduces_space(make_robot):
    """Vertical wires, constant gravity-cancelling tensions, rigid links: ground = space."""
    robot = make_robot()
    n = len(robot.arm_joint_names)
    amplitudes = np.zeros(n)
    amplitudes[1::3] = 2.0
    tau = bang_bang(amplitudes, 1.0, 2.0)
    q0 = robot.neutral() if n == 2 else robot.configuration(np.tile([0.2, 0.4, 1.0, 0.1, -0.5, 0.0], n // 6))
    v0 = np.zeros(robot.model.nv)
    space = simulate_space(robot, tau, (0.0, 2.5), q0, v0, dt=2e-3)
    ground = simulate_ground(robot, RigParams(), suspension_for(robot, RigParams()), tau, (0.0, 2.5), q0, v0,
                             dt=2e-3, ideal=True)
    assert np.ptp(space.q[:, robot.arm_q_indices], axis=0).max() > 0.1
    assert np.abs(ground.q - space.q).max() < IDEAL_RIG_TOL_RAD


def test_without_wires_the_arm_falls_in_1g():
    robot = two_link_arm()
    tau = bang_bang([0.0, 2.0], 1.0, 2.0)
    q0, v0 = robot.neutral(), np.zeros(2)
    space = simulate_space(robot, tau, (0.0, 1.0), q0, v0)
    fallen = simulate_ground(robot, RigParams(), suspension_for(robot, RigParams()), tau, (0.0, 1.0), q0, v0,
                             tensions_N=np.zeros(2), ideal=True)
    assert np.abs(fallen.q - space.q).max() > 0.5


def test_real_rig_approaches_space_as_its_imperfections_vanish():
    robot = two_link_arm()
    tau = bang_bang([0.0, 1.0], 1.0, 2.0)
    q0, v0 = robot.neutral(), np.zeros(2)
    space = simulate_space(robot, tau, (0.0, 2.5), q0, v0)
    errors = []
    for loop in (TensionLoopParams(), TensionLoopParams(pulley_friction_N=0.0, effective_mass_kg=0.0)):
        rig = RigParams(tension_loop=loop)
        ground = simulate_ground(robot, rig, suspension_for(robot, rig), tau, (0.0, 2.5), q0, v0)
        assert ground.ok and ground.events == ()
        assert ground.wire_inclination.max() < 5e-3
        assert np.abs(ground.following_error).max() < 1e-2
        errors.append(np.abs(ground.q - space.q).max())
    assert 0.0 < errors[1] < errors[0] < 0.2
    assert np.abs(ground.wire_tension - 78.48).max() < 1e-9  # no pulley inertia, no friction: constant


def test_a_slack_wire_is_an_event_with_its_time():
    robot = two_link_arm()
    rig = RigParams()
    tau = bang_bang([0.0, 2.0], 0.2, 0.4)
    result = simulate_ground(robot, rig, suspension_for(robot, rig), tau, (0.0, 0.4), robot.neutral(), np.zeros(2),
                             tensions_N=np.array([2.0, 78.48]))
    slack = [e for e in result.events if e.kind == "slack_wire"]
    assert slack and slack[0].name == "gimbal_J2" and slack[0].time_s == 0.0


def test_a_suspension_schedule_drives_the_suspension_arms():
    robot = two_link_arm()
    rig = RigParams()
    arms = suspension_for(robot, rig)
    start = arms[0].inverse_kinematics(gimbal_positions(robot, robot.model.createData(), robot.neutral()))
    t = np.arange(0.0, 0.51, 0.01)
    target = start + np.array([0.0, 0.0, 0.0, 0.05])
    schedule = SuspensionSchedule(t=t, q=np.tile(target, (t.size, 1)), v=np.zeros((t.size, 4)),
                                  a=np.zeros((t.size, 4)))
    result = simulate_ground(robot, rig, arms, lambda t, q, v: np.zeros(2), (0.0, 0.5), robot.neutral(),
                             np.zeros(2), schedule=schedule)
    assert result.suspension_q[-1, 3] == pytest.approx(target[3], abs=2e-3)
    assert result.wire_inclination[-1, 1] == pytest.approx(np.arctan2(0.05, 1.5), abs=3e-3)  # tip 1.5 m below


@pytest.mark.parametrize(
    ("call", "text"),
    [
        (lambda r: simulate_space(r, TorqueSeries(np.array([0.0, 1.0]), np.zeros((2, 3))), (0, 1), r.neutral(),
                                  np.zeros(2)),
         "TorqueSeries.tau has 3 columns: the robot has 2 arm joints"),
        (lambda r: TorqueSeries(np.array([0.0, 1.0]), np.zeros((3, 2))), r"TorqueSeries.tau has shape \(3, 2\)"),
        (lambda r: simulate_space(r, lambda t, q, v: np.zeros(2), (0, 1), np.array([np.nan, 0.0]), np.zeros(2)),
         "q0 and v0 must be finite"),
        (lambda r: simulate_space(r, lambda t, q, v: np.zeros(2), (0, 1), r.neutral(), np.zeros(2), dt=-1e-3),
         r"dt = -0.001: must be a finite step > 0 s"),
        (lambda r: simulate_space(r, lambda t, q, v: np.zeros(3), (0, 1), r.neutral(), np.zeros(2)),
         r"returned shape \(3,\): expected \(2,\)"),
        (lambda r: simulate_space(r, lambda t, q, v: np.zeros(2), (1, 0), r.neutral(), np.zeros(2)),
         "t_end > t_start"),
        (lambda r: simulate_ground(r, RigParams(), suspension_for(r, RigParams()), lambda t, q, v: np.zeros(2),
                                   (0, 0.06), r.neutral(), np.zeros(2), dt=3e-3), "must divide the rig's sampling"),
    ],
)
def test_bad_input_names_what_is_wrong(call, text):
    with pytest.raises(ValueError, match=text):
        call(two_link_arm())


def test_a_fixed_base_dual_arm_ground_run_has_all_four_wires():
    robot = fixed_base_robot()
    rig = RigParams()
    tau = bang_bang([1.0, 2.0, 1.0, 0.0, 0.2, 0.0] * 2, 0.2, 0.4)
    result = simulate_ground(robot, rig, suspension_for(robot, rig), tau, (0.0, 0.4), dual_arm_start(robot),
                             np.zeros(12), record_every=10)
    assert result.ok
    assert result.wire_tension.shape == (41, 4) and result.suspension_q.shape == (41, 8)


def test_space_results_carry_no_rig_series_and_ground_results_all_of_them():
    robot = two_link_arm()
    rig = RigParams()
    tau = bang_bang([0.0, 1.0], 0.05, 0.1)
    space = simulate_space(robot, tau, (0.0, 0.1), robot.neutral(), np.zeros(2))
    ground = simulate_ground(robot, rig, suspension_for(robot, rig), tau, (0.0, 0.1), robot.neutral(), np.zeros(2))
    assert type(space) is SimulationResult and not hasattr(space, "wire_tension")
    assert isinstance(ground, GroundResult)
    assert (space.status, ground.status) == (Status.OK, Status.OK) and space.ok and ground.ok
    assert ground.wire_tension.shape == (101, 2) and ground.suspension_xyz.shape == (101, 2, 3)


@pytest.mark.parametrize("backend", ["compiled", "numeric"])
def test_a_simulation_that_blows_up_fails_and_says_when(backend):
    robot = two_link_arm()

    def tau(t, q, v):
        return np.zeros(2) if t < 0.0095 else np.full(2, np.inf)
    result = simulate_space(robot, tau, (0.0, 0.1), robot.neutral(), np.zeros(2), backend=backend)
    assert result.status is Status.FAILED and not result.ok
    assert result.message == "state became non-finite at t = 0.0110 s"
    assert result.t[-1] == pytest.approx(0.010) and np.all(np.isfinite(result.q))


def test_a_biased_tension_sensor_leaves_the_true_tension_below_the_set_point():
    robot = two_link_arm()
    loop = TensionLoopParams(sensor_bias_N=1.5)
    rig = RigParams(tension_loop=loop)
    nominal = np.array([40.0, 78.48])
    result = simulate_ground(robot, rig, suspension_for(robot, rig), lambda t, q, v: np.zeros(2), (0.0, 0.01),
                             robot.neutral(), np.zeros(2), tensions_N=nominal)
    np.testing.assert_allclose(result.wire_tension[0], nominal - 1.5, rtol=0.0, atol=1e-12)


def test_the_suspension_reference_advances_within_its_sample():
    """A ramp schedule (constant rate, no acceleration) is followed exactly once the start
    transient has decayed; a position held over each 10 ms sample would lag by ~rate x 5 ms."""
    robot = two_link_arm()
    rig = RigParams()
    arms = suspension_for(robot, rig)
    start = arms[0].inverse_kinematics(gimbal_positions(robot, robot.model.createData(), robot.neutral()))
    rate = np.array([0.0, 0.0, 0.0, 0.1])
    t = np.arange(0.0, 0.81, 0.01)
    schedule = SuspensionSchedule(t=t, q=start + t[:, None] * rate, v=np.tile(rate, (t.size, 1)),
                                  a=np.zeros((t.size, 4)))
    for backend in ("compiled", "numeric"):
        result = simulate_ground(robot, rig, arms, lambda t, q, v: np.zeros(2), (0.0, 0.8), robot.neutral(),
                                 np.zeros(2), schedule=schedule, backend=backend)
        np.testing.assert_allclose(result.suspension_ref, start + result.t[:, None] * rate, rtol=0.0, atol=1e-12)
        assert np.abs(result.suspension_q[-1] - (start + 0.8 * rate)).max() < 1e-7


def test_bad_rig_values_name_the_field():
    robot = two_link_arm()
    rig = RigParams()
    values = RigValues.of_rig(rig, 2, 1)
    bad = RigValues(replace(values.loops, natural_frequency_hz=np.array([7.8, 0.0])), values.servo)
    with pytest.raises(ValueError, match=r"TensionLoops.natural_frequency_hz = \[7.8, 0.0\]: must be > 0"):
        simulate_ground(robot, rig, suspension_for(robot, rig), lambda t, q, v: np.zeros(2), (0.0, 0.01),
                        robot.neutral(), np.zeros(2), rig_values=bad)
    short = RigValues(values.loops, replace(values.servo, kp=values.servo.kp[:3]))
    with pytest.raises(ValueError, match=r"ServoLaw.kp has shape \(3,\): expected \(4,\), one per suspension joint"):
        simulate_ground(robot, rig, suspension_for(robot, rig), lambda t, q, v: np.zeros(2), (0.0, 0.01),
                        robot.neutral(), np.zeros(2), rig_values=short)
