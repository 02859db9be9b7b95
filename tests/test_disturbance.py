"""The rig's disturbance on the arm: recorded along ground runs, predicted along a prescribed motion,
and the feed-forward ``tau_plan − d`` that makes the rig reproduce the space motion."""

from dataclasses import fields

import numpy as np
import pinocchio as pin
import pytest

from dynamics.disturbance import RigDisturbance, predict_rig_disturbance, rig_generalized_force
from dynamics.params import RigParams, TensionLoopParams
from dynamics.robot import single_arm, space_robot
from dynamics.simulate import RigValues, TensionLoops, TorqueSeries, simulate_ground, simulate_space
from dynamics.testbed import suspension_for

DT_S = 1e-3
ROUND_OFF_NM = 1e-9
"""Disturbance on the ideal rig (vertical wires, gravity-cancelling tensions): round-off only."""
PRESCRIBED_TOL_RAD = 1e-10
TWIN_TOL = 1e-9
COMPENSATED_FRACTION = 1e-3
"""The feed-forward leaves at most this fraction of the uncompensated space-vs-ground error."""


def _motion(robot, duration_s):
    """A rest-to-rest arm motion: accelerations (K−1, n) rad/s², a sine over the span sampled at
    mid-steps and held over each 1 ms step, from the dual-arm-reach start."""
    n = len(robot.arm_joint_names)
    t = np.arange(0.0, duration_s + DT_S / 2, DT_S)
    mid = t[:-1] + DT_S / 2
    a_arm = np.resize([0.4, 0.5, -0.6, 0.8, 0.6, 1.0], n) * np.sin(2 * np.pi * mid / duration_s)[:, None]
    q0 = robot.configuration(np.resize([0.0, -0.2, 1.0, 0.0, -0.8, 0.0], n))
    return t, a_arm, q0, np.zeros(robot.model.nv)


def _exact_arm_motion(q0_arm, a_arm):
    """Arm angles (K, n) of piecewise constant accelerations from rest, integrated exactly."""
    q, v = [np.asarray(q0_arm, dtype=float)], np.zeros(a_arm.shape[1])
    for a in a_arm:
        q.append(q[-1] + v * DT_S + 0.5 * a * DT_S**2)
        v = v + a * DT_S
    return np.array(q)


def _space_torques(robot, prediction):
    """The 0 g arm torques (K−1, n) N·m at each step's middle along the prescribed motion."""
    model = robot.with_gravity(0.0)
    data = model.createData()
    tau = []
    for k in range(prediction.t.size - 1):
        q = pin.interpolate(model, prediction.q[k], prediction.q[k + 1], 0.5)
        v = 0.5 * (prediction.v[k] + prediction.v[k + 1])
        a = (prediction.v[k + 1] - prediction.v[k]) / DT_S
        tau.append(pin.rnea(model, data, q, v, a)[robot.arm_v_indices])
    return np.array(tau)


def test_on_the_ideal_rig_the_disturbance_vanishes():
    robot = single_arm()
    rig = RigParams()
    t, a_arm, q0, v0 = _motion(robot, 1.0)
    prediction = predict_rig_disturbance(robot, rig, suspension_for(robot, rig), t, a_arm, q0, v0, ideal=True)
    assert prediction.ok and prediction.force_Nm.shape == (t.size, 6)
    assert np.abs(prediction.force_Nm).max() < ROUND_OFF_NM
    real = predict_rig_disturbance(robot, rig, suspension_for(robot, rig), t, a_arm, q0, v0)
    assert np.abs(real.force_Nm).max() > 1e-2   # friction and pulley inertia of the modelled rig


@pytest.mark.parametrize("make_robot", [single_arm, space_robot], ids=["fixed-base", "free-floating"])
def test_the_prescribed_run_follows_the_given_arm_motion(make_robot):
    robot = make_robot()
    rig = RigParams()
    t, a_arm, q0, v0 = _motion(robot, 1.0)
    prediction = predict_rig_disturbance(robot, rig, suspension_for(robot, rig), t, a_arm, q0, v0)
    assert prediction.ok, prediction.message
    exact = _exact_arm_motion(q0[robot.arm_q_indices], a_arm)
    assert np.abs(prediction.q[:, robot.arm_q_indices] - exact).max() < PRESCRIBED_TOL_RAD
    if robot.floating:   # the emulated base follows the 0 g base equations: momentum stays zero
        model = robot.with_gravity(0.0)
        data = model.createData()
        momentum = np.array([np.concatenate([h.linear, h.angular]) for h in
                             (pin.computeCentroidalMomentum(model, data, q, v)
                              for q, v in zip(prediction.q, prediction.v))])
        assert np.abs(prediction.q[:, :3] - q0[:3]).max() > 1e-3 and np.abs(momentum).max() < 1e-9


def test_compiled_prediction_equals_numeric():
    robot = space_robot()
    rig = RigParams()
    arms = suspension_for(robot, rig)
    t, a_arm, q0, v0 = _motion(robot, 0.3)
    values = RigValues.of_rig(rig, 4, 2)
    values = RigValues(TensionLoops(**{f.name: getattr(values.loops, f.name) * [1.0, 1.3, 0.8, 1.1]
                                       for f in fields(TensionLoops)}), values.servo)
    runs = [predict_rig_disturbance(robot, rig, arms, t, a_arm, q0, v0, backend=backend, rig_values=values)
            for backend in ("compiled", "numeric")]
    assert type(runs[0]) is RigDisturbance and runs[0].ok and runs[0].events == runs[1].events
    for f in fields(RigDisturbance):
        if isinstance(getattr(runs[0], f.name), np.ndarray):
            np.testing.assert_allclose(getattr(runs[0], f.name), getattr(runs[1], f.name), rtol=0.0, atol=TWIN_TOL,
                                       err_msg=f.name)


def test_the_recorded_disturbance_is_the_wires_pull_less_gravity():
    robot = space_robot()
    rig = RigParams(tension_loop=TensionLoopParams(sensor_bias_N=0.3))
    t, a_arm, q0, v0 = _motion(robot, 0.5)
    tau = TorqueSeries(t, np.resize([2.0, -1.5, 1.0, 0.5, 0.5, 0.2], (t.size, 12)))
    for backend in ("compiled", "numeric"):
        ground = simulate_ground(robot, rig, suspension_for(robot, rig), tau, (0.0, 0.5), q0, v0, backend=backend)
        reference = rig_generalized_force(robot, rig, ground.q, ground.wire_tension, ground.suspension_xyz)
        assert np.abs(reference).max() > 0.1
        np.testing.assert_allclose(ground.rig_force, reference, rtol=0.0, atol=1e-10)


def test_replaying_the_plan_less_the_predicted_disturbance_reproduces_space_on_the_rig():
    """The physics check: tau_plan − d (mid-step value of the prediction) open loop on the rig
    lands within a small fraction of the uncompensated space-vs-ground error."""
    robot = single_arm()
    rig = RigParams()
    arms = suspension_for(robot, rig)
    t, a_arm, q0, v0 = _motion(robot, 2.0)
    prediction = predict_rig_disturbance(robot, rig, arms, t, a_arm, q0, v0)
    tau_plan = _space_torques(robot, prediction)
    d = prediction.force_Nm
    span, arm_q = (0.0, 2.0), robot.arm_q_indices
    space = simulate_space(robot, TorqueSeries(t[:-1], tau_plan), span, q0, v0)
    errors = [np.abs(simulate_ground(robot, rig, arms, TorqueSeries(t[:-1], tau), span, q0, v0).q[:, arm_q]
                     - space.q[:, arm_q]).max() for tau in (tau_plan, tau_plan - 0.5 * (d[:-1] + d[1:]))]
    assert errors[0] > 1e-2
    assert errors[1] <= COMPENSATED_FRACTION * errors[0]


@pytest.mark.parametrize(
    ("t", "a_arm", "text"),
    [
        (np.array([0.0, 1e-3, 3e-3]), np.zeros((2, 6)), "t must be a uniform grid"),
        (np.arange(0.0, 0.0105, 1e-3), np.zeros((11, 6)), r"a_arm has shape \(11, 6\): expected \(10, 6\)"),
        (np.arange(0.0, 0.0105, 1e-3)[::3], np.zeros((3, 6)), "must divide the rig's sampling period"),
    ],
)
def test_bad_prescribed_motion_names_what_is_wrong(t, a_arm, text):
    robot = single_arm()
    rig = RigParams()
    with pytest.raises(ValueError, match=text):
        predict_rig_disturbance(robot, rig, suspension_for(robot, rig), t, a_arm, robot.configuration(np.zeros(6)),
                                np.zeros(6))
