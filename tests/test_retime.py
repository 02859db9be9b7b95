"""TOPP-RA retiming: certified on the 1 ms grid, verified by simulation, no slower than the
fixed-duration plan, close to the minimum-time OCP, bad waypoints rejected by index, every
limit read from the limits table, and no feasible timing an infeasible run."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import planner.limits
from planner.cli import main
from planner.errors import InputError
from planner.limits import Limit, Quantity, Stage, speed_bound, torque_bound
from planner.pipeline import build_ocp, make_setup
from planner.plan import PlanStatus, worst_of
from planner.problem import load_scenario
from planner.retime import (
    JointPath,
    PathKernel,
    PathModel,
    RetimeSettings,
    bare_toppra,
    canonical,
    certify,
    check_path,
    load_source,
    path_limits,
    retime,
    round_duration,
    run_retime,
    sample_arm,
)
from planner.retime.quantities import ALONG_PATH, TIMED, SpeedQuantity
from planner.rig import plan_rig_schedule
from planner.setup import fine_times
from planner.trajectory import sample_plan
from planner.verify import verify

TOLERANCES = {
    "ratio": 1.0 + 1e-9,                 # every limit: |value| / bound
    "min_time_excess": 0.05,              # retimed duration over the minimum-time OCP's, fraction
    "plan_vs_space_rad": 1e-4,            # momentum-consistent base: replay error of the arm joints
    "twin_torque_Nm": 1e-6,               # certificate against sample_plan / plan_rig_schedule
    "twin_rate": 1e-5,
    "twin_pose": 1e-12,                   # sample_arm against sample_plan on SE(3), m and quaternion
    "cap": 1e-12,                         # canonical speed cap against (bound / |q'|)², relative
}

DUAL_ARM_WAYPOINTS = """
description = "Dual-arm waypoints, free-floating base"
robot = "dual-arm"
base = "free-floating"
waypoints = [[0.2, -0.3, 1.1, 0.0, -0.7, 0.0, -0.2, -0.3, 1.1, 0.0, -0.7, 0.0],
             [0.3, -0.2, 1.2, 0.1, -0.9, 0.0, -0.3, -0.2, 1.2, -0.1, -0.9, 0.0]]
[start]
left = [0.0, -0.2, 1.0, 0.0, -0.8, 0.0]
right = [0.0, -0.2, 1.0, 0.0, -0.8, 0.0]
"""


@pytest.fixture(scope="module")
def two_link():
    """Two-link set-up, its fixed-duration plan and its minimum-time plan (OCP, ~1 s)."""
    setup = make_setup(load_scenario("two-link-point-to-point"))
    fixed = build_ocp(setup).solve()
    minimum_setup = make_setup(load_scenario("two-link-point-to-point", ["duration=min"]))
    minimum = build_ocp(minimum_setup).solve()
    assert fixed.feasible and minimum.feasible
    return setup, fixed, minimum, PathKernel(setup)


def _all_ratios_hold(limits) -> None:
    for limit in limits:
        assert limit.ok, limit.describe()
        if limit.bound > 0 and limit.name not in ("gimbal_below_suspension", "joint_position", "suspension_range"):
            assert limit.ratio <= TOLERANCES["ratio"], limit.name


def test_retimed_plan_is_certified_verified_and_faster(two_link) -> None:
    setup, fixed, _, kernel = two_link
    result = retime(setup, JointPath.from_plan(fixed, setup.robot), RetimeSettings(gridpoints=100), kernel)
    plan = result.plan
    assert plan.status is PlanStatus.OK
    assert result.certificate.worst_ratio <= TOLERANCES["ratio"]
    _all_ratios_hold(result.certificate.limits)
    assert plan.duration_s <= fixed.duration_s
    assert abs(plan.duration_s / 0.01 - round(plan.duration_s / 0.01)) < 1e-9
    verification = verify(setup, plan, plan_rig_schedule(setup, plan))
    assert verification.ok, verification.message
    _all_ratios_hold(verification.limits)
    np.testing.assert_allclose(plan.q_knots[-1], fixed.q_knots[-1], atol=1e-9)


def test_retimed_min_time_path_is_within_a_few_percent_of_the_ocp(two_link) -> None:
    _, _, minimum, kernel = two_link
    setup = make_setup(load_scenario("two-link-point-to-point", ["duration=min"]))
    result = retime(setup, JointPath.from_plan(minimum, setup.robot), RetimeSettings(gridpoints=100), kernel)
    assert result.plan.feasible
    ocp_duration = round_duration(minimum.duration_s, setup.rig.sample_period_s)
    assert result.plan.duration_s <= ocp_duration * (1.0 + TOLERANCES["min_time_excess"])


def test_certification_tightens_until_every_limit_holds(two_link) -> None:
    """A coarse collocation grid overshoots between gridpoints; the rounds remove that."""
    setup, _, minimum, kernel = two_link
    path = JointPath.from_plan(minimum, setup.robot)
    result = retime(setup, path, RetimeSettings(gridpoints=15, interpolation=False), kernel)
    assert result.first_worst_ratio > 1.0
    assert result.rounds > 1
    assert result.plan.feasible and result.certificate.worst_ratio <= TOLERANCES["ratio"]
    assert result.duration_given_up_s >= 0.0
    assert min(result.tightening.values()) < 1.0


def test_bare_toppra_exceeds_between_gridpoints(two_link) -> None:
    setup, _, minimum, kernel = two_link
    plan, _ = bare_toppra(setup, JointPath.from_plan(minimum, setup.robot), 100, kernel)
    certificate = certify(setup, kernel, plan, path_limits(setup, RetimeSettings()))
    assert certificate.ratios["dd_torque"].max() > 1.0


def test_certificate_agrees_with_sample_plan_and_rig_schedule(two_link) -> None:
    setup, fixed, _, kernel = two_link
    plan = retime(setup, JointPath.from_plan(fixed, setup.robot), RetimeSettings(gridpoints=60), kernel).plan
    certificate = certify(setup, kernel, plan, path_limits(setup, RetimeSettings()))
    limits = {limit.name: limit for limit in certificate.limits}
    schedule = plan_rig_schedule(setup, plan)
    samples = sample_plan(plan, setup.robot, schedule.t)
    assert abs(np.abs(samples.tau).max() - abs(limits["dd_torque"].worst)) < TOLERANCES["twin_torque_Nm"]
    assert abs(np.abs(schedule.suspension_v).max() - abs(limits["suspension_speed"].worst)) < TOLERANCES["twin_rate"]
    assert abs(schedule.wire_inclination.max() - limits["wire_inclination"].worst) < TOLERANCES["twin_rate"]
    wires = setup.rig.wires
    tension = worst_of("wire_tension", "N", schedule.wire_tension, wires.usable_min_N, wires.usable_max_N,
                       list(schedule.wire_names))
    assert abs(tension.worst - limits["wire_tension"].worst) < TOLERANCES["twin_rate"]


def test_dual_arm_waypoints_free_floating_run(tmp_path: Path) -> None:
    source = tmp_path / "waypoints.toml"
    source.write_text(DUAL_ARM_WAYPOINTS)
    out = tmp_path / "run"
    assert run_retime(source, out, force=False) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["status"] == "ok" and report["solver"]["name"] == "toppra"
    assert report["retime"]["worst_limit_ratio"] <= TOLERANCES["ratio"]
    for name, limit in report["limits"].items():
        assert limit["ok"], name
    assert report["fidelity"]["max_joint_error_plan_vs_space_rad"] < TOLERANCES["plan_vs_space_rad"]
    assert (out / "plan.npz").exists() and (out / "rig").is_dir()


@pytest.mark.parametrize("waypoint, words", [
    ("[2.5, 0.0]", "outside the joint range"),
    ("[1.2, 1.5]", "suspension arm cannot follow"),
])
def test_bad_waypoints_are_input_errors_naming_the_index(tmp_path: Path, waypoint: str, words: str) -> None:
    source = tmp_path / "bad.toml"
    source.write_text(f'description = "bad"\nrobot = "two-link"\nwaypoints = [[-0.2, 0.5], {waypoint}]\n')
    with pytest.raises(InputError, match=r"waypoints\[1\]") as error:
        run_retime(source, tmp_path / "out", force=False)
    assert words in str(error.value)
    assert main(["retime", str(source), "--out", str(tmp_path / "out2")]) == 2
    assert not (tmp_path / "out2").exists()


def test_a_planned_run_folder_retimes_through_the_cli(tmp_path: Path) -> None:
    planned, retimed = tmp_path / "planned", tmp_path / "retimed"
    assert main(["plan", "two-link-point-to-point", "--out", str(planned), "--no-plots"]) == 0
    assert main(["retime", str(planned), "--out", str(retimed), "--no-plots"]) == 0
    before = json.loads((planned / "report.json").read_text())
    after = json.loads((retimed / "report.json").read_text())
    assert after["status"] == "ok" and after["duration_s"] <= before["duration_s"]
    assert all(limit["ok"] for limit in after["limits"].values())


def _arm_joints(setup) -> list[str]:
    return list(setup.robot.arm_joint_names)


def _add_limit(monkeypatch: pytest.MonkeyPatch, extra: Limit) -> None:
    monkeypatch.setattr(planner.limits, "LIMITS", planner.limits.LIMITS + (extra,))


def test_every_retime_limit_has_a_retimer_form_of_its_order() -> None:
    for entry in planner.limits.limits_for(Stage.RETIME):
        quantity = entry.quantity
        if quantity.order == 0:
            assert quantity in ALONG_PATH, entry.name
        else:
            assert quantity in TIMED, entry.name
            assert isinstance(TIMED[quantity], SpeedQuantity) == (quantity.order == 1), entry.name
    for quantity in (*ALONG_PATH, *TIMED):
        assert (quantity in ALONG_PATH) == (quantity.order == 0) != (quantity in TIMED), quantity


def test_a_limit_added_to_the_table_is_imposed_certified_and_binds(two_link, monkeypatch) -> None:
    """A second, halved joint-speed limit: a TOPP-RA cap (bound / |q'|)², a certificate entry,
    and a slower timing that keeps every joint below half its speed bound."""
    setup, fixed, _, kernel = two_link
    path = JointPath.from_plan(fixed, setup.robot)
    settings = RetimeSettings(gridpoints=60)
    before = retime(setup, path, settings, kernel)
    grid = np.linspace(0.0, path.length, settings.gridpoints)
    coefficients = PathModel(setup, path, kernel).coefficients(grid)
    x_max_before = canonical(setup, path_limits(setup, settings), coefficients).x_max
    half = 0.5 * speed_bound(setup)
    _add_limit(monkeypatch, Limit("joint_speed_half", "rad/s", Quantity.ARM_SPEED, _arm_joints,
                                  lambda s: (-0.5 * speed_bound(s), 0.5 * speed_bound(s)),
                                  stages=frozenset({Stage.RETIME})))
    limits = path_limits(setup, settings)
    assert "joint_speed_half" in limits.families
    cap = np.min((half / np.maximum(np.abs(coefficients.d1), 1e-12)) ** 2, axis=1)
    x_max = canonical(setup, limits, coefficients).x_max
    assert np.all(x_max <= cap * (1.0 + TOLERANCES["cap"]))
    assert np.all(x_max < x_max_before)
    after = retime(setup, path, settings, kernel)
    reports = {limit.name: limit for limit in after.certificate.limits}
    assert after.plan.feasible and reports["joint_speed_half"].ok
    assert after.certificate.ratios["joint_speed_half"].max() <= TOLERANCES["ratio"]
    t = fine_times(after.plan)
    assert (np.abs(sample_arm(after.plan, setup.robot, t)[1]).max(axis=0) / half).max() == pytest.approx(1.0, abs=0.02)
    assert after.plan.duration_s > 1.5 * before.plan.duration_s


def test_an_order_0_limit_added_to_the_table_is_checked_along_the_path(two_link, monkeypatch) -> None:
    setup, fixed, _, kernel = two_link
    model = PathModel(setup, JointPath.from_plan(fixed, setup.robot), kernel)
    check_path(model)
    s = np.linspace(0.0, model.path.length, 101)
    zero = np.zeros((s.size, 2))
    heights = kernel.evaluate(model.configurations(s), zero, zero)["g"][:, :, 2]
    floor = 0.5 * (heights.min(axis=0) + heights.max(axis=0))
    _add_limit(monkeypatch, Limit("gimbal_floor", "m", Quantity.GIMBAL_HEIGHT, lambda s: list(s.robot.gimbal_frames),
                                  lambda s: (floor, np.full(floor.shape, np.inf)), stages=frozenset({Stage.RETIME})))
    with pytest.raises(InputError, match=r"the path leaves gimbal_floor \[.*\] m at gimbal_.* rad of the path's"):
        check_path(model)


def test_no_feasible_timing_is_an_infeasible_run(tmp_path: Path, monkeypatch) -> None:
    """A torque limit that excludes rest: exit 1, report.json infeasible naming it, no plan."""
    _add_limit(monkeypatch, Limit("dd_torque_preload", "N·m", Quantity.ARM_TORQUE, _arm_joints,
                                  lambda s: (0.1 * torque_bound(s), torque_bound(s)),
                                  stages=frozenset({Stage.RETIME})))
    source = tmp_path / "waypoints.toml"
    source.write_text('description = "two-link"\nrobot = "two-link"\nwaypoints = [[-0.2, 0.5]]\n')
    out = tmp_path / "out"
    assert main(["retime", str(source), "--out", str(out), "--no-plots"]) == 1
    report = json.loads((out / "report.json").read_text())
    assert report["status"] == "infeasible"
    assert "no timing meets the limits" in report["message"] and "dd_torque_preload" in report["message"]
    assert report["limits"]["dd_torque_preload"]["ok"] is False
    assert not (out / "plan.npz").exists()


def test_sample_arm_is_sample_plan_on_a_free_floating_base(tmp_path: Path) -> None:
    """The certification's vectorised sampler and the verification's agree on SE(3)."""
    source = tmp_path / "waypoints.toml"
    source.write_text(DUAL_ARM_WAYPOINTS)
    setup, path, _ = load_source(source)
    plan = retime(setup, path, RetimeSettings(gridpoints=60)).plan
    robot = setup.robot
    t = fine_times(plan)[::7]
    q, v, a = sample_arm(plan, robot, t)
    samples = sample_plan(plan, robot, t)
    np.testing.assert_allclose(q, samples.q, atol=TOLERANCES["twin_pose"])
    np.testing.assert_allclose(v, samples.v[:, robot.arm_v_indices], atol=TOLERANCES["twin_pose"])
    np.testing.assert_allclose(a, samples.a[:, robot.arm_v_indices], atol=TOLERANCES["twin_pose"])
