"""Collision limits in planning: the OCP's rows are the smooth distances at its knots, the guess
heads for a clear posture, dual-arm-cross plans clear (and collides without the rows), a solve
started inside a collision returns, and the retimer refuses a path through one."""

import dataclasses
import json
from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

import planner.limits
from dynamics.collision import CollisionScene, collision_distances_symbolic, exact_distances
from dynamics.symbolic import SymbolicModel
from planner.cli import main
from planner.errors import InputError
from planner.limits import COLLISION_PLANNING_MARGIN_M, Quantity, Stage
from planner.ocp import OCP, ConstantAccelerationCollocation
from planner.ocp.guess import GUESS_EXTRA_CLEARANCE_M, clear_goal, minimum_jerk
from planner.pipeline import build_ocp, goal_of, make_setup, ocp_settings
from planner.problem import load_scenario
from planner.retime import JointPath, PathKernel, PathModel, check_path
from planner.rig import plan_rig_schedule

FAMILIES = {Quantity.SELF_COLLISION: "self_collision", Quantity.WIRE_INTERFERENCE: "wire_interference",
            Quantity.SUSPENSION_COLLISION: "suspension_collision"}

KERNEL_TOL_M = 1e-12
"""The compiled collision rows against the same smooth distances evaluated from the twin, m."""

TARGET_TOL_M = 1e-5
"""End-effector distance from its target of the clear goal posture, m."""


@pytest.fixture(scope="module")
def cross():
    return make_setup(load_scenario("dual-arm-cross"))


def _suspension_joints(setup, q: np.ndarray) -> np.ndarray:
    data = setup.robot.model.createData()
    pin.framesForwardKinematics(setup.robot.model, data, q)
    g = [data.oMf[setup.robot.frame_id(frame)].translation for frame in setup.robot.gimbal_frames]
    return np.hstack([arm.inverse_kinematics(np.array(g[2 * i:2 * i + 2])) for i, arm in enumerate(setup.arms)])


def _exact_least(setup, q: np.ndarray) -> dict[str, float]:
    distances = exact_distances(setup.robot, setup.arms, setup.rig, q[None], _suspension_joints(setup, q)[None])
    return {family: float(values.min()) for family, (values, _) in distances.items()}


def test_the_ocp_imposes_each_collision_family_as_the_smooth_distances_at_its_knots(cross):
    transcription = build_ocp(cross).transcription
    Q, _, _, _ = transcription.unpack(transcription.x0)
    x = ca.SX.sym("q", cross.robot.model.nq)
    smooth = collision_distances_symbolic(SymbolicModel(cross.robot.with_gravity(0.0)), cross.robot, cross.arms,
                                          cross.rig, x)
    values = transcription._values(transcription.x0)
    for quantity, family in FAMILIES.items():
        expected = np.array(ca.Function("d", [x], [smooth[family][0]]).map(Q.shape[0])(Q.T)).T
        np.testing.assert_allclose(values[quantity], expected, atol=KERNEL_TOL_M)
        lower, upper = transcription.planning_bounds(quantity)
        np.testing.assert_allclose(lower, cross.scenario.limits.clearance_m + COLLISION_PLANNING_MARGIN_M)
        assert np.all(np.isinf(upper))


def test_the_guess_heads_for_a_clear_posture_that_reaches_the_same_targets(cross):
    kernels = build_ocp(cross).transcription.kernels
    bounds = {quantity: (np.full(len(cross.collision.labels(family)), cross.scenario.limits.clearance_m),
                         np.full(len(cross.collision.labels(family)), np.inf)) for quantity, family in FAMILIES.items()}
    goal = goal_of(cross)
    ik_goal = cross.targets.goal_q
    assert _exact_least(cross, ik_goal)["suspension_collision"] < 0.0
    cleared = clear_goal(cross, kernels, goal, ik_goal, bounds)
    assert min(_exact_least(cross, cleared).values()) >= cross.scenario.limits.clearance_m + GUESS_EXTRA_CLEARANCE_M / 2
    data = cross.robot.model.createData()
    pin.framesForwardKinematics(cross.robot.model, data, cleared)
    for frame, target in goal.positions.items():
        assert np.linalg.norm(data.oMf[cross.robot.frame_id(frame)].translation - target) < TARGET_TOL_M
    assert np.array_equal(clear_goal(cross, kernels, goal, cleared, bounds), cleared)


def test_dual_arm_cross_plans_clear_of_every_collision_by_the_exact_1ms_check(tmp_path: Path):
    out = tmp_path / "cross"
    assert main(["plan", "dual-arm-cross", "--out", str(out), "--no-plots"]) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["status"] == "ok"
    for family in FAMILIES.values():
        limit = report["limits"][family]
        assert limit["ok"] and limit["worst"] >= report["scenario"]["limits"]["clearance_m"], family


def test_dual_arm_cross_collides_when_planned_without_the_collision_rows(tmp_path: Path, monkeypatch):
    """The table with the collision limits checked but not planned: the exact distances on the
    1 ms grid find the suspension beams crossing, and the plan fails."""
    monkeypatch.setattr(planner.limits, "LIMITS", tuple(
        dataclasses.replace(entry, stages=frozenset({Stage.VERIFY})) if entry.quantity in FAMILIES else entry
        for entry in planner.limits.LIMITS))
    out = tmp_path / "cross"
    assert main(["plan", "dual-arm-cross", "--out", str(out), "--no-plots"]) == 1
    limits = json.loads((out / "report.json").read_text())["limits"]
    assert limits["suspension_collision"]["worst"] < 0.0 and not limits["suspension_collision"]["ok"]


def test_a_solve_started_inside_a_collision_returns_and_is_not_feasible_while_it_collides(cross):
    """From the colliding IK goal (no clear guess), with a small iteration cap: IPOPT, not fatrop
    (whose restoration phase did not return from there), and a plan that is not ok unless clear."""
    settings = dataclasses.replace(ocp_settings(cross.scenario), max_iterations=15)
    transcription = ConstantAccelerationCollocation(cross, settings, goal_of(cross), cross.targets.goal_q)
    colliding = minimum_jerk(transcription.layout, transcription.start_q, cross.targets.goal_q,
                             cross.robot.arm_q_indices, cross.scenario.duration_s)
    ocp = OCP(transcription)
    transcription.rescreen(transcription.screen | set(FAMILIES))
    assert transcription.path_violations(colliding)
    clear = ocp.solve()
    plan = ocp.solve(warm_start=dataclasses.replace(clear, decision=colliding, multipliers=None))
    assert "ipopt, not fatrop" in plan.solver.return_status
    if plan.feasible:   # then clear by the exact distances at its knots, not by its own reports only
        schedule = plan_rig_schedule(cross, plan)
        at_knots = np.searchsorted(schedule.t, plan.t_knots - 1e-9)
        scene = CollisionScene(cross.robot, cross.arms, cross.rig, cross.collision)
        exact = scene.distances(plan.q_knots, schedule.suspension_q[at_knots])
        for family in FAMILIES.values():
            clearance = planner.limits.limit(family).bounds_of(cross)[0]
            assert np.all(exact[family][0] >= clearance - 2e-3), family
    else:               # (15 iterations from inside the collision: not converged) and says what it misses
        assert "limits not met" in plan.message


def test_the_retimer_refuses_a_path_through_a_collision(cross, monkeypatch):
    """The path of dual-arm-cross planned without collision rows (its beams cross on the way):
    the retimer's check along the path names the family, the pair and where."""
    monkeypatch.setattr(planner.limits, "LIMITS", tuple(
        dataclasses.replace(entry, stages=frozenset({Stage.VERIFY})) if entry.quantity in FAMILIES else entry
        for entry in planner.limits.LIMITS))
    crossing = build_ocp(cross).solve()
    assert crossing.feasible
    monkeypatch.undo()
    model = PathModel(cross, JointPath.from_plan(crossing, cross.robot), PathKernel(cross))
    with pytest.raises(InputError, match=r"the path leaves \w*collision \[0.05, inf\] m at .* vs .* at .* rad of "
                                         r"the path's"):
        check_path(model)


@pytest.mark.parametrize("key, start_right, goal_right", [
    ("goal", [0.0, -0.2, 1.0, 0.0, -0.8, 0.0], [1.4, -0.2, 1.0, 0.0, -0.8, 0.0]),
    ("start", [1.4, -0.2, 1.0, 0.0, -0.8, 0.0], [0.0, -0.2, 1.0, 0.0, -0.8, 0.0]),
])
def test_a_posture_of_the_scenario_s_own_inside_the_clearance_is_bad_input(tmp_path: Path, capsys, key: str,
                                                                            start_right: list, goal_right: list):
    """The right arm turned 1.4 rad into the left one: no plan can keep the clearance there."""
    source = tmp_path / "into.toml"
    source.write_text('description = "into the other arm"\nrobot = "dual-arm"\nbase = "free-floating"\n'
                      f"[start]\nleft = [0.0, -0.2, 1.0, 0.0, -0.8, 0.0]\nright = {start_right}\n"
                      f"[goal.left]\njoints = [0.0, -0.2, 1.0, 0.0, -0.8, 0.0]\n[goal.right]\njoints = {goal_right}\n")
    out = tmp_path / "run"
    assert main(["plan", str(source), "--out", str(out), "--no-plots"]) == 2
    message = capsys.readouterr().err
    assert f"{source}: {key} = " in message and "right/link" in message and "limits.clearance_m = 0.05 m" in message
    assert not out.exists()
