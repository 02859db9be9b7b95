"""Scenarios: the built-ins load and resolve, --set overrides, and every
error path with the text of its message (file, key, value, what is allowed)."""

from __future__ import annotations

import json
import pickle
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest
from kinematics_helpers import ee_position

from dynamics.params import kgf_to_newton
from dynamics.robot import dual_arm_urdf
from planner.errors import InputError, PlannerError, ScenarioError, UnreachableTargetError
from planner.problem import (
    BUILTIN_DIR,
    LIMIT_RANGES,
    Limits,
    Weights,
    builtin_scenarios,
    load_scenario,
    resolve_targets,
    robot_arms,
    scenario_from_resolved,
)

IK_POSITION_TOL_M = 1e-6

BUILTINS = ("dual-arm-reach", "dual-arm-min-time", "dual-arm-cross", "single-arm-reach", "two-link-point-to-point")
DUAL_ARM_FILE = str(BUILTIN_DIR / "dual-arm-reach.toml")
UNFOLLOWABLE_ARM_Q = "[0.0, 0.5, 2.0, 0.0, 0.0, 0.0]"
"""Elbow folded back under the shoulder: J5 lies behind J3, so φ_L2 leaves its range."""

MINIMAL = 'description = "test"\n[goal.left]\nposition = [1.6, 0.42, 0.9]\n'


def write(tmp_path: Path, text: str, name: str = "case.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


# --- built-ins ----------------------------------------------------------------------


def test_builtin_scenarios_are_listed_with_their_descriptions() -> None:
    listed = builtin_scenarios()
    assert set(listed) == set(BUILTINS)
    assert all(isinstance(d, str) and d and "\n" not in d for d in listed.values())
    assert load_scenario().name == "dual-arm-reach"


@pytest.mark.parametrize("name", BUILTINS)
def test_every_builtin_loads_and_resolves(name: str) -> None:
    scenario = load_scenario(name)
    robot = scenario.robot_model()
    targets = resolve_targets(scenario, robot)
    nq = robot.model.nq
    assert targets.start_q.shape == targets.goal_q.shape == (nq,)
    for arm in robot_arms(robot):
        goal = scenario.goal[arm.name]
        if goal.position_m is not None:
            reached = ee_position(robot, arm.ee_frame, targets.goal_q)
            np.testing.assert_allclose(reached, goal.position_m, rtol=0, atol=IK_POSITION_TOL_M)
    assert not np.allclose(targets.start_q, targets.goal_q)


def test_dual_arm_reach_is_free_floating_with_targets_10_to_30_cm_away() -> None:
    scenario = load_scenario("dual-arm-reach")
    robot = scenario.robot_model()
    assert scenario.base == "free-floating" and robot.floating and robot.model.nq == 7 + 12
    start = resolve_targets(scenario, robot).start_q
    np.testing.assert_array_equal(start[:7], [0, 0, 0, 0, 0, 0, 1])
    for arm in robot_arms(robot):
        distance = np.linalg.norm(ee_position(robot, arm.ee_frame, start)
                                  - scenario.goal[arm.name].position_m)
        assert 0.1 <= distance <= 0.3


def test_two_link_goal_is_the_papers_joint_move() -> None:
    scenario = load_scenario("two-link-point-to-point")
    assert scenario.robot == "two-link" and scenario.base == "fixed"
    assert scenario.goal["arm"].joints_rad == (0.32, -0.78)
    np.testing.assert_allclose(resolve_targets(scenario).goal_q, [0.32, -0.78])


# --- overrides ------------------------------------------------------------------------


def test_set_overrides_nested_keys() -> None:
    scenario = load_scenario("dual-arm-reach", ["limits.torque_scale=0.1", "limits.gravity_margin_Nm=0.25",
                                                "rig.suspension_height_m=2.8",
                                                "goal.left.position=[1.55, 0.45, 0.95]",
                                                "duration=min", "description=a bare string"])
    assert scenario.limits.torque_scale == 0.1
    assert scenario.limits.gravity_margin_Nm == 0.25
    assert scenario.limits.speed_scale == 1.0
    assert scenario.goal["left"].position_m == (1.55, 0.45, 0.95)
    assert scenario.goal["right"].position_m == (1.75, -0.25, 0.6)
    assert scenario.minimum_time and scenario.duration_s is None
    assert scenario.description == "a bare string"
    assert scenario.rig_params().suspension_height_m == 2.8


def test_set_goal_joints_replaces_the_position_and_waypoints_replace_the_goal() -> None:
    joints = load_scenario("dual-arm-reach", ["goal.left.joints=[0.1, -0.1, 0.9, 0.0, -0.7, 0.0]"])
    assert joints.goal["left"] == type(joints.goal["left"])(joints_rad=(0.1, -0.1, 0.9, 0.0, -0.7, 0.0))
    waypoint = "[" + ", ".join(["0.0, -0.2, 1.1, 0.0, -0.8, 0.0"] * 2) + "]"
    scenario = load_scenario("dual-arm-reach", [f"waypoints=[{waypoint}, {waypoint}]"])
    assert scenario.goal == {} and len(scenario.waypoints) == 2
    targets = resolve_targets(scenario)
    assert len(targets.waypoints_q) == 1
    np.testing.assert_allclose(targets.goal_q[7:], [0.0, -0.2, 1.1, 0.0, -0.8, 0.0] * 2)


def test_defaults_fill_every_omitted_key(tmp_path: Path) -> None:
    scenario = load_scenario(write(tmp_path, MINIMAL))
    assert (scenario.robot, scenario.base, scenario.duration_s, scenario.knots) == (
        "dual-arm", "free-floating", 4.0, "auto")
    assert scenario.chooses_knots
    assert scenario.weights == Weights() and scenario.limits == Limits()
    assert scenario.limits.tension_margin_N == kgf_to_newton(0.5)
    assert scenario.start["right"] == (0.0,) * 6
    assert scenario.goal["right"].joints_rad == (0.0,) * 6
    assert scenario.rig_params().wires.taut_margin_N == kgf_to_newton(0.5)


def test_a_urdf_robot_is_found_relative_to_the_scenario(tmp_path: Path) -> None:
    (tmp_path / "robots").mkdir()
    (tmp_path / "robots" / "mine.urdf").write_text(dual_arm_urdf())
    scenario = load_scenario(write(tmp_path, 'robot = "robots/mine.urdf"\n' + MINIMAL))
    assert scenario.urdf == (tmp_path / "robots" / "mine.urdf").resolve()
    assert scenario.robot_model().model.nq == 19
    assert scenario.to_dict()["robot"] == str(scenario.urdf)
    resolve_targets(scenario)


# --- to_dict --------------------------------------------------------------------------


@pytest.mark.parametrize("name", BUILTINS)
def test_to_dict_round_trips_through_json(name: str) -> None:
    scenario = load_scenario(name, ["duration=min"])
    content = scenario.to_dict()
    assert json.loads(json.dumps(content)) == content
    assert content["duration"] == "min" and content["overrides"] == ["duration=min"]
    assert set(content["weights"]) == {"effort", "base_attitude", "smoothness"}
    assert set(content["limits"]) == {"torque_scale", "speed_scale", "gravity_margin_Nm",
                                      "inclination_rad", "tension_margin_N", "fidelity_rad", "fidelity_ee_m",
                                      "clearance_m"}
    assert set(content["rig"]["uncertainty"]) == {"friction_rel", "pulley_inertia_rel", "tension_bias_N",
                                                  "servo_bandwidth_rel"}


def test_every_limit_has_an_allowed_range() -> None:
    assert set(LIMIT_RANGES) | {"gravity_margin_Nm"} == {f.name for f in fields(Limits)}
    for name, allowed in LIMIT_RANGES.items():
        assert allowed.contains(getattr(Limits(), name)), name


# --- errors ---------------------------------------------------------------------------


def test_scenario_errors_are_input_errors_and_pickle() -> None:
    error = UnreachableTargetError("f.toml", "goal.left.position", [3.0, 0.0, 1.0], "unreachable", 1.2)
    assert isinstance(error, ScenarioError) and isinstance(error, InputError)
    assert isinstance(error, ValueError) and isinstance(error, PlannerError)
    assert str(error) == "f.toml: goal.left.position = [3.0, 0.0, 1.0]: unreachable"
    copy = pickle.loads(pickle.dumps(error))
    assert str(copy) == str(error) and copy.residual_m == 1.2


# (overrides on the dual-arm reach, error class, file, message parts)
OVERRIDE_ERRORS = {
    "unknown top-level key": (["durations=3"], ScenarioError, "--set",
                              ["durations = 3", "unknown key", "allowed keys: description, robot, base"]),
    "unknown nested key": (["limits.torque=0.1"], ScenarioError, "--set",
                           ["limits.torque = 0.1", "unknown key", "allowed keys: torque_scale, speed_scale"]),
    "wrong type": (["knots=40.5"], ScenarioError, "--set",
                   ["knots = 40.5", "wrong type", "an integer in [4, 400]"]),
    "string with a unit": (["duration=4 s"], ScenarioError, "--set",
                           ["duration = '4 s'", "wrong type or unit", "a number (s) in (0, 120]",
                            "'min'"]),
    "out of range": (["limits.torque_scale=1.5"], ScenarioError, "--set",
                     ["limits.torque_scale = 1.5", "out of range", "(0, 1]", "fraction"]),
    "tension margin out of range": (["limits.tension_margin_N=80"], ScenarioError, "--set",
                                    ["limits.tension_margin_N = 80", "(N) in [0, 73.5499)"]),
    "wrong array length": (["start.left=[0.0, 0.4, 1.2, 0.0, -0.6]"], ScenarioError, "--set",
                           ["start.left = [0.0, 0.4, 1.2, 0.0, -0.6]", "wrong length 5",
                            "6 numbers in rad (left/J1"]),
    "joint out of range": (["goal.left.joints=[0.0, 0.4, 3.0, 0.0, -0.6, 0.0]"], ScenarioError, "--set",
                           ["goal.left.joints[2] = 3.0", "joint range of left/J3", "[-2.6, 2.6] rad"]),
    "unknown arm": (["start.middle=[0.0]"], ScenarioError, "--set",
                    ["start.middle = [0.0]", "allowed keys: left, right"]),
    "base for a fixed-only robot": (["robot=two-link"], ScenarioError, DUAL_ARM_FILE,
                                    ["base = 'free-floating'", "only 'fixed' for robot 'two-link'"]),
    "suspension too low": (["rig.suspension_height_m=1.9"], ScenarioError, "--set",
                           ["rig.suspension_height_m = 1.9", "highest reachable gimbal at 2.000 m",
                            "(2, 10]"]),
    "not KEY=VALUE": (["limits"], ScenarioError, "--set", ["limits = 'limits'", "KEY=VALUE"]),
    "set inside a number": (["knots.x=1"], ScenarioError, "--set",
                            ["knots = 20", "not a table, so knots.x cannot be set"]),
    "unreachable position": (["goal.left.position=[3.0, 0.3, 1.0]"], UnreachableTargetError, "--set",
                             ["goal.left.position = [3.0, 0.3, 1.0]", "unreachable", "1.15 m from the target",
                              "2.550 m from left/J1", "reaches at most 1.400 m"]),
    "goal not followable": ([f"goal.left.joints={UNFOLLOWABLE_ARM_Q}"], UnreachableTargetError, "--set",
                            ["goal.left.joints = [0.0, 0.5, 2.0, 0.0, 0.0, 0.0]",
                             "suspension arm cannot follow", "left/phi_L2", "[-2.6, 2.6] rad"]),
    "start not followable": ([f"start.right={UNFOLLOWABLE_ARM_Q}"], UnreachableTargetError, "--set",
                             ["start.right = [0.0, 0.5, 2.0, 0.0, 0.0, 0.0]", "right suspension arm",
                              "right/phi_L2"]),
    "waypoint not followable": ([f"waypoints=[{UNFOLLOWABLE_ARM_Q[:-1]}, {UNFOLLOWABLE_ARM_Q[1:]}]"],
                                UnreachableTargetError, "--set",
                                ["waypoints[0] = [0.0, 0.5, 2.0, 0.0, 0.0, 0.0, 0.0, 0.5, 2.0",
                                 "left/phi_L2"]),
}


@pytest.mark.parametrize("case", sorted(OVERRIDE_ERRORS))
def test_override_errors_name_file_key_value_and_allowed(case: str) -> None:
    overrides, error_type, file, parts = OVERRIDE_ERRORS[case]
    with pytest.raises(error_type) as info:
        resolve_targets(load_scenario("dual-arm-reach", overrides))
    message = str(info.value)
    assert message.startswith(f"{file}: ")
    for part in parts:
        assert part in message
    assert info.value.file == file


# (file text, key, message parts)
FILE_ERRORS = {
    "malformed TOML": ('description = "x"\nduration = 4.0.0\n', "<toml>",
                       ["<toml> = 'duration = 4.0.0'", "malformed TOML", "line 2, column 15"]),
    "unknown top-level key": (MINIMAL + "[extra]\nx = 1\n", "extra",
                              ["extra = {'x': 1}", "unknown key", "allowed keys: description"]),
    "unknown nested key": (MINIMAL + "[weights]\neffort = 1.0\njerk = 2.0\n", "weights.jerk",
                           ["weights.jerk = 2.0", "allowed keys: effort, base_attitude, smoothness"]),
    "wrong type": ('knots = "forty"\n' + MINIMAL, "knots",
                   ["knots = 'forty'", "wrong type or unit: allowed an integer in [4, 400]"]),
    "string with a unit": (MINIMAL + "[limits]\ninclination_rad = \"5 mrad\"\n", "limits.inclination_rad",
                           ["limits.inclination_rad = '5 mrad'", "a number (rad) in (0, 0.1]",
                            "write the bare number"]),
    "out of range": ("duration = 200.0\n" + MINIMAL, "duration",
                     ["duration = 200.0", "out of range", "(0, 120]"]),
    "negative weight": (MINIMAL + "[weights]\nsmoothness = -1\n", "weights.smoothness",
                        ["weights.smoothness = -1", "(weight, -) in [0, 1e+06]"]),
    "wrong array length": (MINIMAL.replace("[1.6, 0.42, 0.9]", "[1.6, 0.42]"), "goal.left.position",
                           ["goal.left.position = [1.6, 0.42]", "wrong length 2", "3 numbers in m"]),
    "array entry of the wrong type": (MINIMAL + '[start]\nleft = [0, 0, "1 rad", 0, 0, 0]\n', "start.left[2]",
                                      ["start.left[2] = '1 rad'", "finite number in rad (left/J3)"]),
    "joint out of range": (MINIMAL + "[start]\nleft = [0.0, 1.6, 0.0, 0.0, 0.0, 0.0]\n", "start.left[1]",
                           ["start.left[1] = 1.6", "left/J2", "[-1.57, 1.57] rad"]),
    "both joints and position": (MINIMAL + "joints = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]\n", "goal.left",
                                 ["goal.left = {", "exactly one of joints", "position = [x, y, z]"]),
    "goal and waypoints": ("waypoints = [[0.0]]\n" + MINIMAL, "goal",
                           ["goal = {", "exactly one of a [goal] table or a waypoints list"]),
    "no goal": ('description = "x"\n', "goal", ["goal = <missing>", "exactly one of"]),
    "no description": (MINIMAL.replace('description = "test"', ""), "description",
                       ["description = <missing>", "required"]),
    "unknown robot": ('robot = "triple-arm"\n' + MINIMAL, "robot",
                      ["robot = 'triple-arm'", "no such robot or file",
                       "'dual-arm', 'single-arm', 'two-link'", "URDF"]),
    "unknown base": ('base = "floating"\n' + MINIMAL, "base",
                     ["base = 'floating'", "allowed one of 'free-floating', 'fixed'"]),
    "unknown wire": (MINIMAL + '[rig.per_wire."left/gimbal_J4"]\nsensor_bias_N = 0.1\n',
                     "rig.per_wire.left/gimbal_J4",
                     ["rig.per_wire.left/gimbal_J4 = {'sensor_bias_N': 0.1}", "unknown wire",
                      "allowed wires: left/gimbal_J3, left/gimbal_J5, right/gimbal_J3, right/gimbal_J5"]),
    "per-wire value out of range": (MINIMAL + '[rig.per_wire."right/gimbal_J5"]\nfriction_compensation = 1.5\n',
                                    "rig.per_wire.right/gimbal_J5.friction_compensation",
                                    ["= 1.5", "out of range", "compensated) in [0, 1]"]),
    "per-wire value with a unit": (MINIMAL + '[rig.per_wire."left/gimbal_J3"]\nsensor_bias_N = "0.2 N"\n',
                                   "rig.per_wire.left/gimbal_J3.sensor_bias_N",
                                   ["= '0.2 N'", "a number (N) in [-20, 20]", "write the bare number"]),
    "unknown per-wire key": (MINIMAL + '[rig.per_wire."left/gimbal_J3"]\ndamping_ratio = 0.2\n',
                             "rig.per_wire.left/gimbal_J3.damping_ratio",
                             ["unknown key", "allowed keys: pulley_friction_N, friction_compensation, "
                              "friction_velocity_m_s, effective_mass_kg, sensor_bias_N"]),
    "per_wire not a table": (MINIMAL + "[rig]\nper_wire = 3\n", "rig.per_wire",
                             ["rig.per_wire = 3", "wrong type: allowed a table of wires (left/gimbal_J3, "]),
    "a wire not a table": (MINIMAL + '[rig.per_wire]\n"left/gimbal_J3" = 0.2\n', "rig.per_wire.left/gimbal_J3",
                           ["wrong type: allowed a table with keys pulley_friction_N"]),
}


@pytest.mark.parametrize("case", sorted(FILE_ERRORS))
def test_file_errors_name_file_key_value_and_allowed(tmp_path: Path, case: str) -> None:
    text, key, parts = FILE_ERRORS[case]
    path = write(tmp_path, text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    message = str(info.value)
    assert message.startswith(f"{path}: {key} = ")
    assert (info.value.file, info.value.key) == (str(path), key)
    for part in parts:
        assert part in message


def test_an_unknown_scenario_lists_the_builtins() -> None:
    with pytest.raises(ScenarioError, match="not a built-in scenario .*dual-arm-reach.* nor an existing"):
        load_scenario("no-such-scenario")


def test_an_error_names_set_for_an_overridden_key_and_the_file_otherwise(tmp_path: Path) -> None:
    with pytest.raises(UnreachableTargetError) as info:
        resolve_targets(load_scenario("dual-arm-reach", [f"start.left={UNFOLLOWABLE_ARM_Q}",
                                                         "limits.torque_scale=0.5"]))
    assert (info.value.file, info.value.key) == ("--set", "start.left")
    path = write(tmp_path, "knots = 2\n" + MINIMAL)
    with pytest.raises(ScenarioError) as file_info:
        load_scenario(path, ["limits.torque_scale=0.5"])
    assert (file_info.value.file, file_info.value.key) == (str(path), "knots")


def test_the_rig_s_tension_servo_keys_set_the_rig_model_and_round_trip() -> None:
    """What `spacebed identify` fits goes into a scenario's [rig]: the rig model the planner and
    the verification use, written back into report.json, range-checked by name."""
    scenario = load_scenario("two-link-point-to-point", ["rig.pulley_friction_N=1.3", "rig.sensor_bias_N=-0.2",
                                                         "rig.effective_mass_kg=0.25"])
    loop = scenario.rig_params().tension_loop
    assert (loop.pulley_friction_N, loop.sensor_bias_N, loop.effective_mass_kg) == (1.3, -0.2, 0.25)
    assert scenario_from_resolved(scenario.to_dict(), "report.json") == scenario
    with pytest.raises(ScenarioError, match=r"rig.friction_compensation = 1.5: out of range"):
        load_scenario("two-link-point-to-point", ["rig.friction_compensation=1.5"])
