"""The limits table is the one place a named limit is declared: what it says reaches the OCP,
the 1 ms verification and report.json, and the bounds follow the scenario, robot and rig."""

from dataclasses import replace

import numpy as np
import pytest

import planner.limits as limits
from planner.limits import LIMITS, Limit, Quantity, Stage, limit, limits_for, speed_bound, torque_bound
from planner.pipeline import build_ocp, make_setup
from planner.problem import load_scenario
from planner.rig import plan_rig_schedule
from planner.run import report_dict
from planner.verify import verify


@pytest.fixture(scope="module")
def two_link():
    return make_setup(load_scenario("two-link-point-to-point"))


def test_every_limit_has_bounds_and_labels_of_one_width(two_link):
    for entry in LIMITS:
        lower, upper = entry.bounds_of(two_link)
        labels = entry.labels(two_link)
        assert lower.shape == upper.shape == (len(labels),), entry.name
        assert np.all(lower < upper), entry.name
        p_lower, p_upper = entry.planning_bounds(two_link)
        assert np.all(p_lower >= lower) and np.all(p_upper <= upper), entry.name   # planning is never looser


def test_torque_and_speed_bounds_follow_the_scenario():
    setup = make_setup(load_scenario("single-arm-reach", ["limits.torque_scale=0.5", "limits.gravity_margin_Nm=0.25",
                                                         "limits.speed_scale=0.4"]))
    robot = setup.robot
    effort, speed = robot.model.effortLimit[robot.arm_v_indices], robot.model.velocityLimit[robot.arm_v_indices]
    np.testing.assert_allclose(torque_bound(setup), 0.5 * effort - 0.25)
    np.testing.assert_allclose(speed_bound(setup), 0.4 * speed)
    np.testing.assert_allclose(limit("dd_torque").bounds_of(setup)[1], 0.5 * effort - 0.25)


def test_the_tension_limit_plans_inside_the_sensor_range_less_the_friction(two_link):
    lower, upper = limit("wire_tension").bounds_of(two_link)
    p_lower, p_upper = limit("wire_tension").planning_bounds(two_link)
    nominal = two_link.nominal_tensions_N
    np.testing.assert_allclose(0.5 * (p_lower + p_upper), nominal)
    room = np.minimum(upper - nominal, nominal - lower) - two_link.rig.tension_loop.residual_friction_N
    np.testing.assert_allclose(p_upper - nominal, room)


def test_a_limit_added_to_the_table_binds_the_plan_and_is_verified_and_reported(two_link, monkeypatch):
    """A tighter speed limit under a new name: the OCP imposes it, the plan obeys it, the
    verification checks it on the 1 ms grid and report.json names it."""
    free = build_ocp(two_link).solve()
    assert free.feasible
    peak = float(np.abs(free.v_knots).max())
    slow = Limit("slow_joints", "rad/s", Quantity.ARM_SPEED, lambda s: list(s.robot.arm_joint_names),
                 lambda s: (np.full(2, -0.8 * peak), np.full(2, 0.8 * peak)))
    monkeypatch.setattr(limits, "LIMITS", LIMITS + (slow,))
    assert slow in limits_for(Stage.PLAN) and slow in limits_for(Stage.VERIFY)
    plan = build_ocp(two_link).solve()
    assert plan.feasible, plan.message
    assert float(np.abs(plan.v_knots).max()) <= 0.8 * peak * (1 + 1e-6)
    assert {entry.name for entry in plan.limits} == {entry.name for entry in limits_for(Stage.PLAN, two_link)}
    assert "slow_joints" in {entry.name for entry in plan.limits}
    verification = verify(two_link, plan, plan_rig_schedule(two_link, plan))
    checked = {entry.name: entry for entry in verification.limits}
    assert abs(checked["slow_joints"].bound) == pytest.approx(0.8 * peak)   # the side the plan comes nearest
    report = report_dict(two_link, plan, plan.status, verification.limits, verification, verification.message)
    assert report["limits"]["slow_joints"]["unit"] == "rad/s"


def test_a_limit_only_for_verification_stays_out_of_the_ocp(two_link, monkeypatch):
    check = replace(limit("joint_speed"), name="speed_check", stages=frozenset({Stage.VERIFY}))
    monkeypatch.setattr(limits, "LIMITS", LIMITS + (check,))
    ocp = build_ocp(two_link)
    assert "speed_check" not in {c.name for c in ocp._constraints}
    assert check in limits_for(Stage.VERIFY)
