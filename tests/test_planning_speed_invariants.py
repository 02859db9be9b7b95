"""What the speed work must not change: screened solves equal full ones, nothing is compiled per
problem, the batched sampling equals Pinocchio sample by sample, and the grid chosen is the
coarsest that certifies."""

from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

import planner.compiled
import planner.ocp.screen
from planner.knots import auto_knots
from planner.limits import Quantity
from planner.pipeline import build_ocp, make_setup, ocp_settings
from planner.problem import load_scenario
from planner.rig import plan_rig_schedule
from planner.setup import fine_times
from planner.trajectory import sample_plan, zero_momentum_inverse_dynamics

PLAN_TOLERANCE_RAD = 1e-3
"""Screened and full solves agree to this in every knot configuration: both stop at an NLP error
of 1e-6, where the effort is flat along the wrists (dual-arm-reach: 4e-4 rad apart at the right
wrist roll, objectives 2e-7 apart)."""
OBJECTIVE_TOLERANCE = 1e-6
"""Relative agreement of their objectives."""


def _objective(ocp, plan) -> float:
    return float(ocp._derivatives["nlp"](plan.decision, ocp.parameters)[0])


def _plans(name: str, *overrides: str):
    """The screened OCP, its plan and the full NLP's plan; their objectives agree."""
    setup = make_setup(load_scenario(name, overrides=list(overrides)))
    screened = build_ocp(setup)
    full = build_ocp(setup, replace(ocp_settings(setup.scenario), screen_limits=False))
    plan, full_plan = screened.solve(), full.solve()
    assert _objective(screened, plan) == pytest.approx(_objective(full, full_plan), rel=OBJECTIVE_TOLERANCE)
    return screened, plan, full_plan


def test_the_screened_plan_is_the_full_nlps_plan():
    """dual-arm-reach: no limit binds, so the screened NLP holds the equality rows only and
    reaches the full NLP's optimum, every limit reported alike."""
    ocp, screened, full = _plans("dual-arm-reach")
    assert screened.feasible and full.feasible
    assert ocp.transcription.lbg.size < ocp.n_constraints
    np.testing.assert_allclose(screened.q_knots, full.q_knots, atol=PLAN_TOLERANCE_RAD)
    worst = {limit.name: limit.worst for limit in full.limits}
    for limit in screened.limits:
        assert limit.worst == pytest.approx(worst[limit.name], rel=1e-3, abs=1e-5)


def test_a_limit_the_screen_left_out_and_the_plan_misses_is_brought_in(monkeypatch):
    """With no limit in the initial screen, joint speeds capped at 9 % are missed by the first
    solve, brought in, and the re-solve is the full NLP's plan."""
    monkeypatch.setattr(planner.ocp.screen, "SCREEN_MARGIN", -np.inf)
    ocp, screened, full = _plans("dual-arm-reach", "limits.speed_scale=0.09")
    assert screened.feasible and full.feasible
    assert "limits brought in: v_arm" in screened.solver.return_status
    assert Quantity.ARM_SPEED in ocp.transcription.screen
    np.testing.assert_allclose(screened.q_knots, full.q_knots, atol=PLAN_TOLERANCE_RAD)


def test_tightening_a_quantity_the_screen_left_out_imposes_it():
    setup = make_setup(load_scenario("single-arm-reach"))
    ocp = build_ocp(setup)
    plan = ocp.solve()
    assert Quantity.SUSPENSION_SPEED not in ocp.transcription.screen
    speed = next(limit for limit in plan.limits if limit.name == "suspension_speed")
    lower, upper = ocp.transcription.planning_bounds(Quantity.SUSPENSION_SPEED)
    cap = 0.8 * abs(speed.worst)
    ocp.transcription.tighten(Quantity.SUSPENSION_SPEED, np.maximum(lower, -cap), np.minimum(upper, cap))
    tightened = ocp.solve(warm_start=plan)
    assert tightened.feasible and Quantity.SUSPENSION_SPEED in ocp.transcription.screen
    values = ocp.transcription._values(tightened.decision)[Quantity.SUSPENSION_SPEED]
    assert np.abs(values).max() <= cap * (1 + 1e-6)


class _Compiled(Exception):
    pass


def test_another_problem_compiles_nothing(monkeypatch):
    """With the kernels cached, another grid, duration, weight, limit, suspension height or goal
    structure builds without generating or compiling a library."""
    build_ocp(make_setup(load_scenario("dual-arm-reach")))

    def refuse(*args, **kwargs):
        raise _Compiled(args[1] if len(args) > 1 else kwargs.get("name"))
    monkeypatch.setattr(planner.compiled, "compiled_bundle", refuse)
    for override in ("knots=7", "duration=4.5", "weights.effort=2.0", "limits.speed_scale=0.9",
                     "rig.suspension_height_m=2.7",
                     "waypoints=[[0.0, -0.2, 1.0, 0.0, -0.8, 0.0, 0.0, -0.2, 1.0, 0.0, -0.8, 0.0]]"):
        ocp = build_ocp(make_setup(load_scenario("dual-arm-reach", overrides=[override])))
        assert ocp.fatrop is not None, override


def test_batched_sampling_equals_pinocchio_sample_by_sample():
    """Twin check of the compiled sampling: configurations (SE(3) interpolation of the base),
    zero-momentum velocities and accelerations, torques; gimbal kinematics and suspension-arm
    efforts of the rig schedule."""
    setup = make_setup(load_scenario("dual-arm-reach", overrides=["knots=5"]))
    plan = build_ocp(setup).solve()
    robot = setup.robot
    t = np.concatenate([fine_times(plan), [plan.duration_s + 0.01]])
    samples = sample_plan(plan, robot, t)
    schedule = plan_rig_schedule(setup, plan)
    model = robot.with_gravity(0.0)
    data = model.createData()
    arm_q, arm_v = robot.arm_q_indices, robot.arm_v_indices
    for i in range(0, t.size, 97):
        k = int(np.clip(np.searchsorted(plan.t_knots, t[i], side="right") - 1, 0, plan.a_arm.shape[0] - 1))
        dt = min(max(t[i] - plan.t_knots[k], 0.0), plan.t_knots[k + 1] - plan.t_knots[k])
        resting = t[i] > plan.t_knots[-1]
        q = pin.interpolate(model, plan.q_knots[k], plan.q_knots[k + 1], dt / (plan.t_knots[k + 1] - plan.t_knots[k]))
        q[arm_q] = plan.q_knots[k, arm_q] + plan.v_knots[k, arm_v] * dt + 0.5 * plan.a_arm[k] * dt**2
        v_arm = np.zeros(arm_v.size) if resting else plan.v_knots[k, arm_v] + plan.a_arm[k] * dt
        a_arm = np.zeros(arm_v.size) if resting else plan.a_arm[k]
        v, a, tau = zero_momentum_inverse_dynamics(robot, model, data, q, v_arm, a_arm)
        for mine, reference in ((samples.q[i], q), (samples.v[i], v), (samples.a[i], a), (samples.tau[i], tau)):
            np.testing.assert_allclose(mine, reference, atol=1e-12)
    full, full_data = robot.model, robot.model.createData()
    for i in range(0, schedule.t.size, 211):
        pin.forwardKinematics(full, full_data, samples.q[i], samples.v[i])
        for j, frame in enumerate(robot.gimbal_frames):
            frame_id = robot.frame_id(frame)
            np.testing.assert_allclose(schedule.gimbal_xyz[i, j],
                                       pin.updateFramePlacement(full, full_data, frame_id).translation, atol=1e-12)
        for a, arm in enumerate(setup.arms):
            cols = slice(4 * a, 4 * a + 4)
            pulls = np.zeros((2, 3))
            pulls[:, 2] = -schedule.wire_tension[i, 2 * a:2 * a + 2]
            expected = arm.inverse_dynamics(schedule.suspension_q[i, cols], schedule.suspension_v[i, cols],
                                            schedule.suspension_a[i, cols], pulls)
            np.testing.assert_allclose(schedule.suspension_force[i, cols], expected, atol=1e-9)


def test_auto_knots_is_the_coarsest_grid_that_certifies():
    """With a 10 µm end tolerance the 4-knot plan (29 µm) does not certify, the 10-knot plan
    (5 µm) does: the choice is 10 and says why 4 was not."""
    setup = make_setup(load_scenario("dual-arm-reach"))
    choice = auto_knots(setup, candidates=(4, 10, 20), end_tolerance_m=1e-5)
    assert choice.ok and choice.knots == 10 and choice.plan.a_arm.shape[0] == 10
    assert [check.knots for check in choice.checks] == [4, 10]
    assert "end effector" in choice.checks[0].message and not choice.checks[0].ok
    assert choice.checks[1].end_error_m < 1e-5
    assert all(limit.ok for limit in choice.checks[1].limits)
    assert choice.to_dict()["tried"][0]["knots"] == 4
