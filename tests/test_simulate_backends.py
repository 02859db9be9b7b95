"""The compiled backend against the numeric one: the same RK4 on the same physics, in space and on
the ground rig (schedules, the ideal rig, per-wire and per-joint values, runs that stop), the
fallback without a compiler, and the compiled kernels reused and loaded from their cache."""

import pathlib
import subprocess
import sys
import textwrap
from dataclasses import fields, replace

import numpy as np
import pytest
from simulate_helpers import bang_bang, dual_arm_start

from dynamics.outcome import Status
from dynamics.params import RigParams, TensionLoopParams
from dynamics.robot import fixed_base_robot, space_robot, two_link_arm
from dynamics.simulate import (
    RigValues,
    SuspensionSchedule,
    TorqueSeries,
    ground_kernels,
    simulate_ground,
    simulate_space,
)
from dynamics.testbed import suspension_for
from dynamics.wires import gimbal_positions

REPOSITORY = pathlib.Path(__file__).resolve().parents[1]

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
    runs = [simulate_space(robot, tau, (0.0, 0.5), dual_arm_start(robot), v0, record_every=7, backend=backend)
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
    runs = [simulate_ground(robot, rig, suspension_for(robot, rig), tau, (0.0, 0.3), dual_arm_start(robot),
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
    tau = bang_bang([0.0, 1.0], 0.1, 0.2)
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
    tau = bang_bang([0.0, 1.0], 0.05, 0.1)
    with pytest.warns(RuntimeWarning, match="running backend='numeric': compiler not found"):
        fallback = simulate_space(robot, tau, (0.0, 0.1), robot.neutral(), np.zeros(2))
    numeric = simulate_space(robot, tau, (0.0, 0.1), robot.neutral(), np.zeros(2), backend="numeric")
    np.testing.assert_array_equal(fallback.q, numeric.q)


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
    runs = [simulate_ground(robot, rig, arms, tau, (0.0, 0.3), dual_arm_start(robot), np.zeros(robot.model.nv),
                            backend=backend, rig_values=values) for backend in ("compiled", "numeric")]
    _assert_backends_agree(*runs)
    default = simulate_ground(robot, rig, arms, tau, (0.0, 0.3), dual_arm_start(robot), np.zeros(robot.model.nv))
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
    q0 = dual_arm_start(robot) if robot.floating else robot.neutral()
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
        return simulate_ground(robot, rig, suspension_for(robot, rig), tau, (0.0, 0.3), dual_arm_start(robot),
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

