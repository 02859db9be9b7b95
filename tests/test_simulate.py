"""Forward simulation: invariants in 0 g, the paper's central claim on the ideal rig, bad input."""

import pathlib
import subprocess
import sys
import textwrap
from dataclasses import fields, replace

import numpy as np
import pytest

from dynamics.outcome import Status
from dynamics.params import RigParams, TensionLoopParams
from dynamics.robot import fixed_base_robot, single_arm, space_robot, two_link_arm
from dynamics.simulate import (
    GroundResult,
    RigValues,
    SimulationResult,
    SuspensionSchedule,
    TorqueSeries,
    ground_kernels,
    simulate_ground,
    simulate_space,
)
from dynamics.simulate.integrator import rk4_step
from dynamics.simulate.ops import NUMPY
from dynamics.tension_response import predicted_tension
from dynamics.testbed import suspension_for
from dynamics.wires import gimbal_positions, tension_loop_rates

REPOSITORY = pathlib.Path(__file__).resolve().parents[1]

MOMENTUM_REL_TOL = 1e-8
ENERGY_REL_TOL = 1e-8
IDEAL_RIG_TOL_RAD = 1e-6


def _bang_bang(amplitudes, switch_s, stop_s):
    amplitudes = np.asarray(amplitudes, dtype=float)

    def tau(t, q, v):
        return amplitudes if t < switch_s else (-amplitudes if t < stop_s else 0.0 * amplitudes)
    return tau


def _dual_arm_start(robot):
    return robot.configuration([0.2, 0.3, 0.8, 0.1, -0.5, 0.0, -0.2, 0.3, 0.8, -0.1, -0.5, 0.0])


def test_free_floating_momentum_is_conserved_over_a_5s_manoeuvre():
    robot = space_robot()
    v0 = np.zeros(robot.model.nv)
    v0[:6] = [0.01, -0.02, 0.005, 0.01, 0.02, -0.01]
    v0[6:] = 0.05
    tau = _bang_bang([3.0, 4.0, 2.0, 0.5, 0.5, 0.2, -3.0, 2.0, 2.0, 0.5, -0.5, 0.2], 2.5, 5.0)
    result = simulate_space(robot, tau, (0.0, 5.0), _dual_arm_start(robot), v0, record_every=100)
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
    result = simulate_space(robot, lambda t, q, v: np.zeros(12), (0.0, 5.0), _dual_arm_start(robot), v0,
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
    tau = _bang_bang(amplitudes, 1.0, 2.0)
    q0 = robot.neutral() if n == 2 else robot.configuration(np.tile([0.2, 0.4, 1.0, 0.1, -0.5, 0.0], n // 6))
    v0 = np.zeros(robot.model.nv)
    space = simulate_space(robot, tau, (0.0, 2.5), q0, v0, dt=2e-3)
    ground = simulate_ground(robot, RigParams(), suspension_for(robot, RigParams()), tau, (0.0, 2.5), q0, v0,
                             dt=2e-3, ideal=True)
    assert np.ptp(space.q[:, robot.arm_q_indices], axis=0).max() > 0.1
    assert np.abs(ground.q - space.q).max() < IDEAL_RIG_TOL_RAD


def test_without_wires_the_arm_falls_in_1g():
    robot = two_link_arm()
    tau = _bang_bang([0.0, 2.0], 1.0, 2.0)
    q0, v0 = robot.neutral(), np.zeros(2)
    space = simulate_space(robot, tau, (0.0, 1.0), q0, v0)
    fallen = simulate_ground(robot, RigParams(), suspension_for(robot, RigParams()), tau, (0.0, 1.0), q0, v0,
                             tensions_N=np.zeros(2), ideal=True)
    assert np.abs(fallen.q - space.q).max() > 0.5


def test_real_rig_approaches_space_as_its_imperfections_vanish():
    robot = two_link_arm()
    tau = _bang_bang([0.0, 1.0], 1.0, 2.0)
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
    tau = _bang_bang([0.0, 2.0], 0.2, 0.4)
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
    tau = _bang_bang([1.0, 2.0, 1.0, 0.0, 0.2, 0.0] * 2, 0.2, 0.4)
    result = simulate_ground(robot, rig, suspension_for(robot, rig), tau, (0.0, 0.4), _dual_arm_start(robot),
                             np.zeros(12), record_every=10)
    assert result.ok
    assert result.wire_tension.shape == (41, 4) and result.suspension_q.shape == (41, 8)


BACKEND_AGREEMENT_TOL = 1e-9
"""Compiled against numeric backend: the same RK4 on the same physics, so round-off only."""


def _cosine_torques(n, t):
    amplitude = np.resize([3.0, 3.0, 2.0, 1.0, 1.0, 1.0], n)
    omega = 2 * np.pi * np.resize([1.0, 1.2, 1.4, 1.6, 1.8, 2.0], n)
    return amplitude * np.cos(omega * np.asarray(t)[..., None])


def _assert_backends_agree(compiled, numeric):
    assert type(compiled) is type(numeric)
    assert (compiled.status, compiled.message, compiled.n_steps) == (numeric.status, numeric.message, numeric.n_steps)
    assert getattr(compiled, "events", ()) == getattr(numeric, "events", ())
    series = [f.name for f in fields(compiled) if isinstance(getattr(compiled, f.name), np.ndarray)]
    assert {"t", "q", "momentum"} <= set(series)
    for name in series:
        a, b = getattr(compiled, name), getattr(numeric, name)
        assert a.shape == b.shape, name
        np.testing.assert_allclose(a, b, rtol=0.0, atol=BACKEND_AGREEMENT_TOL, err_msg=name)


@pytest.mark.parametrize("series", [True, False], ids=["TorqueSeries", "callable"])
def test_compiled_space_backend_equals_numeric(series):
    robot = space_robot()
    v0 = np.zeros(robot.model.nv)
    v0[:6] = [0.02, -0.01, 0.01, 0.01, 0.02, -0.015]
    v0[6:] = 0.05 * np.cos(np.arange(12))
    grid = np.arange(0.0, 0.5 + 1e-9, 1e-3)
    tau = (TorqueSeries(grid, _cosine_torques(12, grid)) if series
           else (lambda t, q, v: _cosine_torques(12, t) - 0.1 * v[6:]))  # state feedback: evaluated every step
    runs = [simulate_space(robot, tau, (0.0, 0.5), _dual_arm_start(robot), v0, record_every=7, backend=backend)
            for backend in ("compiled", "numeric")]
    _assert_backends_agree(*runs)
    assert np.ptp(runs[0].q[:, 7:], axis=0).max() > 0.01


@pytest.mark.parametrize("make_robot", [fixed_base_robot, space_robot], ids=["fixed-base", "free-floating"])
@pytest.mark.parametrize("series", [True, False], ids=["TorqueSeries", "callable"])
def test_compiled_ground_backend_equals_numeric(make_robot, series):
    robot = make_robot()
    rig = RigParams()
    grid = np.arange(0.0, 0.3 + 1e-9, 1e-3)
    tau = TorqueSeries(grid, _cosine_torques(12, grid)) if series else (lambda t, q, v: _cosine_torques(12, t))
    runs = [simulate_ground(robot, rig, suspension_for(robot, rig), tau, (0.0, 0.3), _dual_arm_start(robot),
                            np.zeros(robot.model.nv), record_every=1, backend=backend)
            for backend in ("compiled", "numeric")]
    _assert_backends_agree(*runs)
    assert runs[0].ok and np.abs(runs[0].suspension_q - runs[0].suspension_q[0]).max() > 1e-3


def test_compiled_ground_backend_follows_a_schedule_and_the_ideal_rig_like_numeric():
    robot = two_link_arm()
    rig = RigParams()
    arms = suspension_for(robot, rig)
    start = arms[0].inverse_kinematics(gimbal_positions(robot, robot.model.createData(), robot.neutral()))
    t = np.arange(0.0, 0.21, 0.01)
    schedule = SuspensionSchedule(t=t, q=np.tile(start + [0.0, 0.0, 0.0, 0.05], (t.size, 1)),
                                  v=np.zeros((t.size, 4)), a=np.zeros((t.size, 4)))
    tau = _bang_bang([0.0, 1.0], 0.1, 0.2)
    for kwargs in (dict(schedule=schedule), dict(ideal=True)):
        runs = [simulate_ground(robot, rig, arms, tau, (0.0, 0.2), robot.neutral(), np.zeros(2), dt=2e-3,
                                backend=backend, **kwargs) for backend in ("compiled", "numeric")]
        _assert_backends_agree(*runs)


def test_an_unknown_backend_is_refused():
    robot = two_link_arm()
    with pytest.raises(ValueError, match="backend = 'gpu': allowed 'compiled', 'numeric'"):
        simulate_space(robot, lambda t, q, v: np.zeros(2), (0, 0.1), robot.neutral(), np.zeros(2), backend="gpu")


def test_without_a_compiler_the_compiled_backend_warns_and_runs_numeric(monkeypatch):
    import dynamics.simulate.kernels

    def no_gcc(robot, cache_dir=None):
        raise RuntimeError("compiler not found while running gcc")
    monkeypatch.setattr(dynamics.simulate.kernels, "space_kernels", no_gcc)
    robot = two_link_arm()
    tau = _bang_bang([0.0, 1.0], 0.05, 0.1)
    with pytest.warns(RuntimeWarning, match="running backend='numeric': compiler not found"):
        fallback = simulate_space(robot, tau, (0.0, 0.1), robot.neutral(), np.zeros(2))
    numeric = simulate_space(robot, tau, (0.0, 0.1), robot.neutral(), np.zeros(2), backend="numeric")
    np.testing.assert_array_equal(fallback.q, numeric.q)


def test_space_results_carry_no_rig_series_and_ground_results_all_of_them():
    robot = two_link_arm()
    rig = RigParams()
    tau = _bang_bang([0.0, 1.0], 0.05, 0.1)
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


def _rig_values(robot, rig, n_arms):
    """Rig values whose every wire and every suspension joint differ from the defaults and from each other."""
    values = RigValues.of_rig(rig, len(robot.gimbal_frames), n_arms)
    loops, servo = values.loops, values.servo
    spread = np.linspace(0.7, 1.3, loops.natural_frequency_hz.size)
    joints = np.linspace(0.8, 1.2, servo.kp.size)
    return RigValues(replace(loops, natural_frequency_hz=loops.natural_frequency_hz * spread,
                             damping_ratio=loops.damping_ratio * spread[::-1],
                             effective_mass_kg=loops.effective_mass_kg * spread,
                             residual_friction_N=loops.residual_friction_N * spread[::-1] * 3.0,
                             friction_velocity_m_s=loops.friction_velocity_m_s * spread,
                             sensor_bias_N=np.linspace(-0.3, 0.4, spread.size)),
                     replace(servo, kp=servo.kp * joints, kd=servo.kd * joints[::-1], speed=servo.speed * joints,
                             acceleration=servo.acceleration * joints[::-1], force=servo.force * joints,
                             speed_time_s=servo.speed_time_s * joints))


@pytest.mark.parametrize("make_robot", [fixed_base_robot, space_robot], ids=["fixed-base", "free-floating"])
def test_compiled_ground_backend_equals_numeric_with_per_wire_and_per_joint_values(make_robot):
    robot = make_robot()
    rig = RigParams()
    arms = suspension_for(robot, rig)
    values = _rig_values(robot, rig, len(arms))
    grid = np.arange(0.0, 0.3 + 1e-9, 1e-3)
    tau = TorqueSeries(grid, _cosine_torques(12, grid))
    runs = [simulate_ground(robot, rig, arms, tau, (0.0, 0.3), _dual_arm_start(robot), np.zeros(robot.model.nv),
                            backend=backend, rig_values=values) for backend in ("compiled", "numeric")]
    _assert_backends_agree(*runs)
    default = simulate_ground(robot, rig, arms, tau, (0.0, 0.3), _dual_arm_start(robot), np.zeros(robot.model.nv))
    assert np.abs(runs[0].wire_tension - default.wire_tension).max() > 0.1   # the values reached the kernel


def test_other_rig_values_reuse_the_compiled_kernels():
    """Friction, pulley inertia, sensor bias, tension-loop frequency and damping, suspension-servo
    gains and limits are kernel inputs: a rig with other values builds no new kernel."""
    robot = fixed_base_robot()
    rig = RigParams()
    arms = suspension_for(robot, rig)
    other = RigParams(tension_loop=TensionLoopParams(natural_frequency_hz=6.0, damping_ratio=0.3,
                                                     effective_mass_kg=0.5, pulley_friction_N=2.0,
                                                     friction_compensation=0.8, friction_velocity_m_s=1e-2,
                                                     sensor_bias_N=0.5),
                      suspension_arm=replace(rig.suspension_arm, speed_limits=(1.0, 1.0, 1.0, 1.0),
                                             acceleration_limits=(5.0, 5.0, 5.0, 5.0),
                                             force_limits=(20.0, 50.0, 10.0, 40.0),
                                             servo_bandwidth_hz=(4.0, 5.0, 6.0, 7.0), servo_damping_ratio=0.7))
    for prescribed in (False, True):
        assert (ground_kernels(robot, rig, arms, False, 10, prescribed)
                is ground_kernels(robot, other, suspension_for(robot, other), False, 10, prescribed))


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


def _stops_mid_block(case):
    """A ground run that stops inside a block of rig samples: its robot, torques, span and recording."""
    if case == "reference fails":   # the suspension arms lose the gimbals at 0.70 s
        robot = space_robot()
        grid = np.arange(0.0, 1.0 + 1e-9, 1e-3)
        amplitude = 10.0 * np.resize([3.0, 3.0, 2.0, 1.0, 1.0, 1.0], 12)
        return robot, TorqueSeries(grid, amplitude * np.cos(2 * np.pi * 0.3 * grid[:, None])), 1.0, 7
    robot = two_link_arm()           # torques of 1e300 N·m from 15.5 ms
    grid = np.arange(0.0, 0.1 + 1e-9, 1e-3)
    return robot, TorqueSeries(grid, np.where(grid[:, None] > 0.0155, 1e300, 0.0) * np.ones(2)), 0.1, 1


@pytest.mark.parametrize("case", ["reference fails", "state blows up"])
def test_a_ground_run_stopping_inside_a_block_of_samples_stops_as_numeric(case):
    robot, tau, end, every = _stops_mid_block(case)
    rig = RigParams()
    q0 = _dual_arm_start(robot) if robot.floating else robot.neutral()
    runs = [simulate_ground(robot, rig, suspension_for(robot, rig), tau, (0.0, end), q0, np.zeros(robot.model.nv),
                            record_every=every, backend=backend) for backend in ("compiled", "numeric")]
    _assert_backends_agree(*runs)
    expected = ("t = 0.700 s: suspension reference failed" if case == "reference fails"
                else "state became non-finite at t = 0.0170 s")
    assert runs[0].status is Status.FAILED and runs[0].message.startswith(expected)


def test_where_only_the_compiled_ik_leaves_the_suspension_range_the_numeric_ik_decides(monkeypatch):
    """A sample whose compiled IK is flagged out of range while the numeric IK reaches it (a point on
    a range's edge, within round-off) is taken with the numeric IK's reference, and the run goes on."""
    import dynamics.simulate.ground_compiled as ground_compiled

    robot = fixed_base_robot()
    rig = RigParams()
    grid = np.arange(0.0, 0.3 + 1e-9, 1e-3)
    tau = TorqueSeries(grid, _cosine_torques(12, grid))

    def run():
        return simulate_ground(robot, rig, suspension_for(robot, rig), tau, (0.0, 0.3), _dual_arm_start(robot),
                               np.zeros(12), record_every=1)
    plain = run()
    reachable, flagged = ground_compiled._Rows.reachable, []

    def edge_at_the_fourth_sample(self, ik, ik_plus, ik_minus):
        within = reachable(self, ik, ik_plus, ik_minus)
        if not flagged and within.size > 3:
            flagged.append(True)
            within[3] = False
        return within
    monkeypatch.setattr(ground_compiled._Rows, "reachable", edge_at_the_fourth_sample)
    decided = run()
    assert flagged and decided.ok
    _assert_backends_agree(decided, plain)


def test_compiled_ground_kernels_load_in_a_new_process_without_building_their_graphs():
    """The kernels' recipe (their models' fingerprint, the source that builds them) names their
    cached library: a process that cannot build the graphs still gets them and runs the rig."""
    robot, rig = two_link_arm(), RigParams()
    ground_kernels(robot, rig, suspension_for(robot, rig), False, 10)
    script = textwrap.dedent("""
        import numpy as np
        import dynamics.simulate.kernels as kernels
        from dynamics.params import RigParams
        from dynamics.robot import two_link_arm
        from dynamics.simulate import TorqueSeries, simulate_ground
        from dynamics.testbed import suspension_for

        def refuse(*args, **kwargs):
            raise AssertionError("built a graph")
        kernels.ground_functions = refuse
        robot, rig = two_link_arm(), RigParams()
        grid = np.arange(0.0, 0.05 + 1e-9, 1e-3)
        run = simulate_ground(robot, rig, suspension_for(robot, rig), TorqueSeries(grid, np.ones((grid.size, 2))),
                              (0.0, 0.05), robot.neutral(), np.zeros(2))
        assert run.ok, run.message
    """)
    done = subprocess.run([sys.executable, "-W", "error::RuntimeWarning", "-c", script], cwd=REPOSITORY,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr


def _stepped_tension(loop, nominal, t, payout):
    """The tension servos' states stepped sample by sample with the simulator's RK4, the pay-out
    interpolated linearly within each step."""
    state, tension = np.zeros((2, payout.shape[1])), [nominal - loop.sensor_bias_N]
    for k in range(t.size - 1):
        def rate(time, s, k=k):
            fraction = (time - t[k]) / (t[k + 1] - t[k])
            return np.stack(tension_loop_rates(loop, s[0], s[1], payout[k] + fraction * (payout[k + 1] - payout[k])))
        state = rk4_step(rate, t[k], state, t[k + 1] - t[k], False, NUMPY)
        tension.append(nominal - loop.sensor_bias_N + state[0])
    return np.array(tension)


def test_the_predicted_tension_is_the_servos_rk4_stepped_sample_by_sample():
    loop = TensionLoopParams(natural_frequency_hz=6.5, damping_ratio=0.2, effective_mass_kg=0.3,
                             pulley_friction_N=1.2, sensor_bias_N=0.2)
    t = np.arange(2001) * (2.0 / 2000)
    payout = 0.05 * np.sin(2 * np.pi * np.outer(t, [0.3, 0.7, 1.1])) + 1e-3 * np.cos(40.0 * t)[:, None]
    nominal = np.array([100.0, 60.0, 80.0])
    predicted = predicted_tension(loop, nominal, t, payout)
    np.testing.assert_allclose(predicted, _stepped_tension(loop, nominal, t, payout), rtol=0.0, atol=1e-11)
    assert np.ptp(predicted - nominal, axis=0).min() > 0.1   # the pay-out really moved the tensions (N)


def test_under_a_steady_pay_out_the_tension_settles_at_the_residual_friction():
    loop = TensionLoopParams()
    t = np.arange(5001) * 1e-3
    payout = np.full((t.size, 2), [0.02, -0.05])
    tension = predicted_tension(loop, np.array([90.0, 90.0]), t, payout)
    steady = 90.0 - loop.sensor_bias_N + loop.residual_friction_N * np.tanh(payout[-1] / loop.friction_velocity_m_s)
    np.testing.assert_allclose(tension[-1], steady, rtol=0.0, atol=1e-6)
    with pytest.raises(ValueError, match="t must be a uniform grid"):
        predicted_tension(loop, np.array([90.0, 90.0]), t ** 1.5, payout)
