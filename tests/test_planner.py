"""Constraint-satisfaction tests: every built-in scenario plans, verifies on the 1 ms grid,
and writes the DESIGN.md §5 folder; infeasible and bad input exit 1 and 2."""

import json

import numpy as np
import pinocchio as pin
import pytest

from planner.cli import main
from planner.pipeline import build_ocp, make_setup
from planner.problem import builtin_scenarios, load_scenario

BUILTINS = ("two-link-point-to-point", "single-arm-reach", "dual-arm-reach", "dual-arm-min-time")
PLAN_KEYS = {"t", "q", "v", "tau", "joint_names", "gimbal_xyz", "suspension_point_xyz", "suspension_q",
             "suspension_v", "suspension_a", "suspension_force", "wire_tension", "wire_length",
             "wire_inclination", "wire_names", "suspension_joint_names"}
LIMITS = {"dd_torque", "joint_speed", "joint_position", "suspension_range", "suspension_speed",
          "suspension_acceleration", "suspension_force", "gimbal_below_suspension", "wire_inclination",
          "wire_tension", "dd_torque_rig", "ground_fidelity", "ground_fidelity_ee"}
COLLISION_LIMITS = {"two-link-point-to-point": set(), "single-arm-reach": {"self_collision", "wire_interference"},
                    "dual-arm-reach": {"self_collision", "wire_interference", "suspension_collision"},
                    "dual-arm-min-time": {"self_collision", "wire_interference", "suspension_collision"}}
"""The collision families with pairs on each built-in's robot (the 2-link arm has none)."""


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Each built-in scenario planned once through the CLI (plots only for the default)."""
    out = {}
    for name in BUILTINS:
        folder = tmp_path_factory.mktemp("runs") / name
        extra = [] if name == "dual-arm-reach" else ["--no-plots"]
        out[name] = (main(["plan", name, "--out", str(folder)] + extra), folder)
    return out


def test_the_builtins_are_listed():
    assert set(BUILTINS) <= set(builtin_scenarios())


@pytest.mark.parametrize("name", BUILTINS)
def test_every_builtin_plans_and_every_limit_holds_on_the_1ms_grid(runs, name):
    code, folder = runs[name]
    report = json.loads((folder / "report.json").read_text())
    assert code == 0 and report["status"] == "ok"
    assert set(report["limits"]) == LIMITS | COLLISION_LIMITS[name]
    for limit in report["limits"].values():
        assert limit["ok"] and limit["margin"] >= 0.0
    fidelity = report["fidelity"]
    assert fidelity["max_joint_error_plan_vs_space_rad"] < 1e-3
    assert fidelity["max_joint_error_space_vs_ground_rad"] <= report["scenario"]["limits"]["fidelity_rad"]
    assert fidelity["max_joint_error_space_vs_ground_rad"] < 0.1 * fidelity[
        "max_joint_error_space_vs_ground_uncompensated_rad"]


@pytest.mark.parametrize("name", BUILTINS)
def test_the_run_folder_follows_design_section_5(runs, name):
    _, folder = runs[name]
    plan = np.load(folder / "plan.npz")
    assert PLAN_KEYS <= set(plan.files)
    k, nw = plan["t"].size, plan["wire_names"].size
    np.testing.assert_allclose(np.diff(plan["t"]), 0.01, atol=1e-9)
    assert plan["tau"].shape == (k, plan["joint_names"].size)
    assert plan["gimbal_xyz"].shape == (k, nw, 3)
    assert plan["suspension_q"].shape == (k, plan["suspension_joint_names"].size)
    assert (folder / "rig" / "suspension_arm_left.csv").exists()
    assert len(list((folder / "rig").glob("tension_servo_*.csv"))) == nw
    report = json.loads((folder / "report.json").read_text())
    assert {"name", "iterations", "solve_time_s"} <= set(report["solver"])
    assert report["scenario"]["name"] == name


def test_planned_torques_are_the_inverse_dynamics_of_the_planned_motion(runs):
    """Twin check: the torques written by the planner (CasADi twin, per-interval
    accelerations) equal Pinocchio's RNEA of the written motion in 0 g."""
    _, folder = runs["single-arm-reach"]
    plan = np.load(folder / "plan.npz")
    setup = make_setup(load_scenario("single-arm-reach"))
    model = setup.robot.model.copy()
    model.gravity = pin.Motion.Zero()
    data = model.createData()
    knot_t, knot_a = plan["knot_t"], plan["knot_a"]
    for k in range(1, plan["t"].size - 1, 17):
        interval = min(np.searchsorted(knot_t, plan["t"][k], side="right") - 1, knot_a.shape[0] - 1)
        tau = pin.rnea(model, data, plan["q"][k], plan["v"][k], knot_a[interval])
        np.testing.assert_allclose(tau, plan["tau"][k], atol=1e-9)


def test_the_dual_arm_plan_keeps_the_base_attitude_drift_it_reports(runs):
    _, folder = runs["dual-arm-reach"]
    fidelity = json.loads((folder / "report.json").read_text())["fidelity"]
    assert fidelity["base_attitude_drift_rad"] > 1e-4  # the base really turns
    assert fidelity["base_attitude_drift_rad"] == pytest.approx(fidelity["planned_base_attitude_drift_rad"],
                                                                abs=1e-5)
    assert len(list((folder / "figures").glob("*.png"))) == 7   # six run plots and the 3-D snapshot
    assert (folder / "view.html").stat().st_size > 0


def test_verify_reruns_the_check_of_a_run_folder(runs, capsys):
    _, folder = runs["two-link-point-to-point"]
    assert main(["verify", str(folder)]) == 0
    assert "every limit holds on the 1 ms grid" in capsys.readouterr().out


def test_a_torque_limit_too_small_for_the_duration_is_infeasible(tmp_path, capsys):
    folder = tmp_path / "weak"
    code = main(["plan", "two-link-point-to-point", "--out", str(folder), "--no-plots",
                 "--set", "limits.torque_scale=0.02", "--set", "limits.gravity_margin_Nm=0", "--set", "duration=0.5"])
    assert code == 1
    report = json.loads((folder / "report.json").read_text())
    assert report["status"] == "infeasible"
    assert not report["limits"]["dd_torque"]["ok"]
    assert "dd_torque" in report["message"] and "dd_torque" in capsys.readouterr().out
    assert not (folder / "plan.npz").exists()


def test_an_existing_folder_is_not_overwritten_without_force(tmp_path, capsys):
    folder = tmp_path / "taken"
    folder.mkdir()
    assert main(["plan", "two-link-point-to-point", "--out", str(folder)]) == 2
    assert "pass --force" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("content", "text"),
    [
        ("duration = [", "<toml>"),
        ('description = "x"\nrobot = "two-link"\ncolour = "red"\n', "colour"),
        ('description = "x"\nrobot = "two-link"\n[goal.arm]\nposition = [3.0, 0.0, 1.0]\n', "goal.arm.position"),
    ],
    ids=["malformed", "unknown-key", "unreachable"],
)
def test_bad_scenarios_exit_2_naming_file_and_key(tmp_path, capsys, content, text):
    path = tmp_path / "bad.toml"
    path.write_text(content)
    assert main(["plan", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and text in err
    assert not (tmp_path / "out").exists()


def test_the_ocp_can_be_inspected_before_solving():
    setup = make_setup(load_scenario("single-arm-reach"))
    ocp = build_ocp(setup)
    n, knots = 6, setup.scenario.knots
    assert ocp.n_variables == (6 + 3 * n) * knots + 6 + 2 * n   # stages (q, v, previous a | a), last (q, v, a)
    assert ocp.lbg.size == ocp.n_constraints and np.all(ocp.lbg <= ocp.ubg)
    effort = setup.robot.model.effortLimit
    assert np.all(ocp.torque_bound == effort - setup.scenario.limits.gravity_margin_Nm)


def test_a_warm_start_converges_in_fewer_iterations():
    setup = make_setup(load_scenario("two-link-point-to-point"))
    ocp = build_ocp(setup)
    cold = ocp.solve()
    warm = ocp.solve(warm_start=cold)
    assert cold.feasible and warm.feasible
    assert warm.solver.iterations < cold.solver.iterations


def test_a_run_warm_starts_the_next(runs, tmp_path):
    _, folder = runs["single-arm-reach"]
    report = json.loads((folder / "report.json").read_text())
    again = tmp_path / "again"
    assert main(["plan", "single-arm-reach", "--out", str(again), "--no-plots", "--warm-start", str(folder),
                 "--set", "goal.left.position=[1.61, 0.45, 0.95]"]) == 0
    warm = json.loads((again / "report.json").read_text())
    assert warm["solver"]["iterations"] < report["solver"]["iterations"]
