"""Issue 10's families of bad scenarios: each is a ScenarioError naming the file, the key,
the value and what is allowed (the command's exit 2), never another exception."""

from __future__ import annotations

import warnings
from pathlib import Path

import pytest

from dynamics.params import RigParams
from dynamics.robot import dual_arm_urdf
from planner.cli import EXIT_BAD_INPUT, main
from planner.errors import OVERRIDE_FILE, ScenarioError, UnreachableTargetError
from planner.problem import BUILTIN_DIR, FINE_STEP_S, load_scenario, resolve_targets

DEPTH = 100_000
DUAL_ARM_FILE = str(BUILTIN_DIR / "dual-arm-reach.toml")
MINIMAL = 'description = "test"\n[goal.left]\nposition = [1.6, 0.42, 0.9]\n'
HUGE = 1.7e308


def write(tmp_path: Path, text: str, name: str = "case.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def failure(name_or_path: str | Path, overrides: list[str] | None = None) -> ScenarioError:
    """The ScenarioError of loading and resolving the scenario; no numpy warning on the way."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ScenarioError) as info:
            resolve_targets(load_scenario(name_or_path, overrides or []))
    return info.value


def assert_names(error: ScenarioError, file: str, key: str, *parts: str) -> None:
    message = str(error)
    assert (error.file, error.key) == (file, key), message
    assert message.startswith(f"{file}: {key} = "), message
    for part in parts:
        assert part in message, message


# --- files that tomllib cannot parse -----------------------------------------------------

UNPARSABLE = {
    "arrays nested 100 000 deep": ("a = " + "[" * DEPTH + "]" * DEPTH + "\n").encode(),
    "inline tables nested 100 000 deep": ("a = " + "{b = " * DEPTH + "1" + "}" * DEPTH + "\n").encode(),
    "invalid UTF-8 bytes": b'description = "\xff\xfe"\n',
    "an integer of 5000 digits": b"knots = " + b"1" * 5000 + b"\n",
    "a NUL byte in the text": b'description = "a\x00b"\n',
}


@pytest.mark.parametrize("case", sorted(UNPARSABLE))
def test_a_file_tomllib_cannot_parse_is_a_toml_error_naming_the_file(tmp_path: Path, case: str) -> None:
    path = tmp_path / "case.toml"
    path.write_bytes(UNPARSABLE[case])
    error = failure(path)
    assert_names(error, str(path), "<toml>")
    assert "malformed TOML" in str(error) or "UTF-8" in str(error)


def test_a_deeply_nested_override_value_is_read_as_a_string_and_refused() -> None:
    error = failure("dual-arm-reach", ["knots=" + "[" * DEPTH + "]" * DEPTH])
    assert_names(error, OVERRIDE_FILE, "knots", "wrong type or unit", "an integer in [4, 400]")


def test_an_override_value_of_several_toml_lines_is_one_string() -> None:
    error = failure("dual-arm-reach", ["knots=5\nduration = 3.0"])
    assert_names(error, OVERRIDE_FILE, "knots", "'5\\nduration = 3.0'", "an integer in [4, 400]")


# --- NUL bytes and other unusable paths ----------------------------------------------------


def test_a_nul_byte_in_the_robot_path_of_a_file_is_named(tmp_path: Path) -> None:
    path = write(tmp_path, 'robot = "robots/a\\u0000b.urdf"\n' + MINIMAL)
    assert_names(failure(path), str(path), "robot", "'robots/a\\x00b.urdf'", "without NUL bytes", "URDF file")


def test_a_nul_byte_in_the_robot_path_of_an_override_is_named() -> None:
    assert_names(failure("dual-arm-reach", ['robot="x\\u0000y.urdf"']), OVERRIDE_FILE, "robot",
                 "without NUL bytes")


@pytest.mark.parametrize("name", ["dual\x00arm-reach", "/tmp/a\x00b.toml", "dual-arm\nreach"])
@pytest.mark.parametrize("as_path", [False, True])
def test_a_control_character_in_the_scenario_argument_is_named(name: str, as_path: bool) -> None:
    error = failure(Path(name) if as_path else name)
    assert (error.file, error.key, error.value) == (name, "<scenario>", name)
    message = str(error)
    assert "\x00" not in message and "\n" not in message
    assert message.startswith(f"{name!r}: <scenario> = {name!r}: ")
    assert "without NUL bytes or other control characters" in message and "dual-arm-reach" in message


def test_a_scenario_name_too_long_for_the_os_is_not_found() -> None:
    name = "a" * 5000
    assert_names(failure(name), name, "<scenario>", "not a built-in scenario", "nor an existing TOML file")


def test_a_robot_path_too_long_for_the_os_is_not_found(tmp_path: Path) -> None:
    path = write(tmp_path, f'robot = "{"a" * 5000}.urdf"\n' + MINIMAL)
    assert_names(failure(path), str(path), "robot", "no such robot or file")


def test_the_command_exits_2_for_a_nul_byte_in_the_scenario_argument(tmp_path: Path, capsys) -> None:
    assert main(["plan", "dual\x00arm", "--out", str(tmp_path / "out")]) == EXIT_BAD_INPUT
    assert "<scenario>" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


# --- finite numbers whose arithmetic would overflow -----------------------------------------

OUT = "out of range: allowed a number"
# (override, key of the error, words of the message)
OVERFLOWS = {
    "start joint": (f"start.left=[{HUGE}, 0, 0, 0, 0, 0]", "start.left[0]", "joint range of left/J1"),
    "negative start joint": (f"start.right=[0, 0, 0, 0, 0, {-HUGE}]", "start.right[5]", "joint range of right/J6"),
    "goal joint": (f"goal.left.joints=[0, 0, {HUGE}, 0, 0, 0]", "goal.left.joints[2]", "joint range of left/J3"),
    "goal x": (f"goal.left.position=[{HUGE}, 0.4, 0.9]", "goal.left.position[0]", f"{OUT} in m (x) in [-10, 10]"),
    "goal y": (f"goal.right.position=[1.6, {-HUGE}, 0.9]", "goal.right.position[1]", "(y) in [-10, 10]"),
    "goal z": (f"goal.left.position=[1.6, 0.4, {HUGE}]", "goal.left.position[2]", "(z) in [-10, 10]"),
    "waypoint joint": (f"waypoints=[[{HUGE}, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]]", "waypoints[0][0]",
                       "joint range of left/J1"),
    "duration": (f"duration={HUGE}", "duration", f"{OUT} (s) in (0, 120]"),
    "negative duration": (f"duration={-HUGE}", "duration", f"{OUT} (s) in (0, 120]"),
    "infinite duration": ("duration=inf", "duration", f"{OUT} (s) in (0, 120]"),
    "suspension height": (f"rig.suspension_height_m={HUGE}", "rig.suspension_height_m", "(2, 10]"),
    "effort weight": (f"weights.effort={HUGE}", "weights.effort", f"{OUT} (weight, -) in [0, 1e+06]"),
    "attitude weight": (f"weights.base_attitude={HUGE}", "weights.base_attitude", "in [0, 1e+06]"),
    "smoothness weight": (f"weights.smoothness={HUGE}", "weights.smoothness", "in [0, 1e+06]"),
    "torque scale": (f"limits.torque_scale={HUGE}", "limits.torque_scale", f"{OUT} (fraction"),
    "speed scale": (f"limits.speed_scale={-HUGE}", "limits.speed_scale", "(0, 1]"),
    "gravity margin": (f"limits.gravity_margin_Nm={HUGE}", "limits.gravity_margin_Nm", "[0, 5)"),
    "inclination": (f"limits.inclination_rad={HUGE}", "limits.inclination_rad", f"{OUT} (rad) in (0, 0.1]"),
    "tension margin": (f"limits.tension_margin_N={HUGE}", "limits.tension_margin_N", "(N) in [0, 73.5499)"),
    "knots": ("knots=9223372036854775807", "knots", "out of range: allowed an integer in [4, 400]"),
    "nan goal": ("goal.left.position=[nan, 0.4, 0.9]", "goal.left.position[0]", "a finite number in m (x)"),
}


@pytest.mark.parametrize("case", sorted(OVERFLOWS))
def test_a_number_is_checked_against_its_range_before_any_arithmetic(case: str) -> None:
    override, key, words = OVERFLOWS[case]
    assert_names(failure("dual-arm-reach", [override]), OVERRIDE_FILE, key, words)


def test_a_far_goal_inside_the_test_bed_is_unreachable_with_a_finite_residual() -> None:
    error = failure("dual-arm-reach", ["goal.left.position=[10, -10, 10]"])
    assert isinstance(error, UnreachableTargetError) and error.key == "goal.left.position"
    assert error.residual_m is not None and 10.0 < error.residual_m < 20.0


# --- overrides into keys whose parent is not a table ---------------------------------------

# (file text or None for dual-arm-reach, overrides, key of the error, words)
BAD_OVERRIDES: dict[str, tuple[str | None, list[str], str, tuple[str, ...]]] = {
    "into a number goal": ('description = "x"\ngoal = 5\n', ["goal.left.joints=[0, 0, 0, 0, 0, 0]"], "goal",
                           ("goal = 5", "not a table, so goal.left.joints cannot be set")),
    "a table set to a number": (None, ["limits=3"], "limits",
                                ("limits = 3", "wrong type: allowed a table with keys torque_scale")),
    "into a table set to a number": (None, ["limits=3", "limits.torque_scale=0.5"], "limits",
                                     ("limits = 3", "not a table, so limits.torque_scale cannot be set")),
    "unknown tables": (None, ["a.b.c=1"], "a", ("a = {'b': {'c': 1}}", "unknown key; allowed keys: description")),
    "empty key": (None, ["=1"], "<override>", ("'=1'", "KEY=VALUE")),
    "no =": (None, ["key"], "key", ("key = 'key'", "KEY=VALUE")),
    "empty part": (None, ["limits..torque_scale=1"], "limits..torque_scale", ("KEY=VALUE",)),
    "an index": (None, ["start.left[0]=1"], "start.left[0]", ("dotted path of bare keys",)),
    "a quoted key": (None, ['"limits".torque_scale=0.5'], '"limits".torque_scale', ("dotted path of bare keys",)),
    "into a list": (None, ["goal.left.position.x=1"], "goal.left.position",
                    ("not a table, so goal.left.position.x cannot be set",)),
    "into waypoints": ('description = "x"\nwaypoints = [[0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]]\n', ["waypoints.x=1"],
                       "waypoints", ("not a table, so waypoints.x cannot be set",)),
    "an arm goal set to a number": (None, ["goal.left=5"], "goal.left", ("goal.left = 5", "wrong type")),
}


@pytest.mark.parametrize("case", sorted(BAD_OVERRIDES))
def test_an_override_into_a_key_it_cannot_set_is_named(tmp_path: Path, case: str) -> None:
    text, overrides, key, words = BAD_OVERRIDES[case]
    scenario = "dual-arm-reach" if text is None else write(tmp_path, text)
    assert_names(failure(scenario, overrides), OVERRIDE_FILE, key, *words)


def test_the_command_exits_2_for_an_override_into_a_number(tmp_path: Path, capsys) -> None:
    path = write(tmp_path, 'description = "x"\ngoal = 5\n')
    code = main(["plan", str(path), "--out", str(tmp_path / "out"), "--set", "goal.left.joints=[0, 0, 0, 0, 0, 0]"])
    assert code == EXIT_BAD_INPUT
    assert "--set: goal = 5: not a table" in capsys.readouterr().err


# --- durations the time grids cannot take --------------------------------------------------


@pytest.mark.parametrize(("knots", "duration", "least"), [(20, 0.19, "0.2"), (40, 0.399, "0.4"), (400, 3.99, "4"),
                                                          (4, 1e-300, "0.04"), (20, 5e-324, "0.2")])
def test_a_duration_under_one_rig_period_per_knot_interval_is_refused(knots: int, duration: float,
                                                                      least: str) -> None:
    error = failure("dual-arm-reach", [f"knots={knots}", f"duration={duration!r}"])
    assert_names(error, OVERRIDE_FILE, "duration", f"too short for {knots} knots", f"allowed at least {least} s",
                 "one rig period (10 ms) per knot interval")


@pytest.mark.parametrize("duration", [0.205, 4.0005, 4.005, 3.0000001, 119.999])
def test_a_duration_of_no_whole_number_of_rig_periods_is_refused(duration: float) -> None:
    error = failure("dual-arm-reach", [f"duration={duration!r}"])
    assert_names(error, OVERRIDE_FILE, "duration", "not a whole number of 10 ms rig periods",
                 "a multiple of 0.01 s")


@pytest.mark.parametrize(("knots", "milliseconds"), [(4, 40), (20, 200), (30, 310), (400, 4000), (7, 119990),
                                                     (400, 120000), (3 * 7, 210)])
def test_an_allowed_duration_fits_the_rig_and_the_verification_grids(knots: int, milliseconds: int) -> None:
    duration = milliseconds * FINE_STEP_S
    scenario = load_scenario("dual-arm-reach", [f"knots={knots}", f"duration={duration!r}"])
    assert scenario.duration_s == duration
    period = RigParams().sample_period_s
    assert duration / knots >= period - 1e-15
    steps = int(round(duration / FINE_STEP_S))   # planner.setup.fine_times
    step = duration / steps
    per_sample = int(round(period / step))       # dynamics.simulate.simulate_ground's check
    assert per_sample >= 1 and abs(per_sample * step - period) <= 1e-12


# --- a gravity margin that leaves no torque ------------------------------------------------


@pytest.mark.parametrize(("scenario", "overrides", "margin", "bound", "joint"), [
    ("dual-arm-reach", [], 5.0, "5", "left/J6"),
    ("dual-arm-reach", ["limits.torque_scale=0.5"], 2.5, "2.5", "left/J6"),
    ("single-arm-reach", ["limits.torque_scale=0.1"], 0.5, "0.5", "left/J6"),
    ("two-link-point-to-point", [], 25.0, "25", "J2"),
])
def test_a_gravity_margin_that_leaves_no_torque_is_refused(scenario: str, overrides: list[str], margin: float,
                                                           bound: str, joint: str) -> None:
    error = failure(scenario, [*overrides, f"limits.gravity_margin_Nm={margin}"])
    assert_names(error, OVERRIDE_FILE, "limits.gravity_margin_Nm", "out of range", f"in [0, {bound})",
                 "smallest DD torque limit", f"({joint})")
    below = load_scenario(scenario, [*overrides, f"limits.gravity_margin_Nm={margin * 0.99}"])
    assert below.limits.gravity_margin_Nm == margin * 0.99


# --- a user URDF the planner cannot drive --------------------------------------------------

LIMIT = '<limit lower="-2.96" upper="2.96" effort="40" velocity="2"/>'
# (text of the default URDF, its replacement (the first one: left/J1's where it is a joint's), words of the
# message)
BAD_URDFS = {
    "zero effort": (LIMIT, LIMIT.replace('effort="40"', 'effort="0"'), "DD torque limit effort = 0 N·m"),
    "zero velocity": (LIMIT, LIMIT.replace('velocity="2"', 'velocity="0"'), "DD speed limit velocity = 0 rad/s"),
    "missing effort": (LIMIT, LIMIT.replace(' effort="40"', ""), "has no effort in its <limit>"),
    "missing velocity": (LIMIT, LIMIT.replace(' velocity="2"', ""), "has no velocity in its <limit>"),
    "missing limit": (LIMIT, "", "has no effort and no velocity in its <limit>"),
    "missing position limits": (LIMIT, LIMIT.replace('lower="-2.96" upper="2.96" ', ""),
                                "position limits [0, 0] rad"),
    "three turns": (LIMIT, LIMIT.replace('lower="-2.96"', 'lower="-18.9"'), "position limits [-18.9, 2.96] rad"),
    "huge effort": (LIMIT, LIMIT.replace('effort="40"', 'effort="1e308"'), "effort = 1e+308 N·m"),
    "continuous": ('type="revolute"', 'type="continuous"', "JointModelRUBZ"),
    "prismatic": ('type="revolute"', 'type="prismatic"', "JointModelPZ"),
    "huge offset": ('<origin xyz="0.45000000000000001 0.29999999999999999 1"', '<origin xyz="1e308 0.3 1"',
                    "joint left/J1 is placed at [1e+308"),
    "a fixed arm joint": ('<joint name="left/J2" type="revolute">', '<joint name="left/J2" type="fixed">',
                          "left/J2 is no moving joint"),
    "a zero axis": ('<axis xyz="0 0 1"/>', '<axis xyz="0 0 0"/>', "the mass matrix at the neutral configuration is "
                    "singular"),
    "a negative mass": ('<mass value="3.5"/>', '<mass value="-3.5"/>', "the body of joint left/J1 has mass -3.5 kg"),
    "a huge inertia": ('<inertia ixx="20.500000000000004"', '<inertia ixx="1e300"', "inertias up to 10000 kg·m²"),
}


@pytest.mark.parametrize("case", sorted(BAD_URDFS))
def test_a_urdf_the_planner_cannot_drive_is_refused_naming_the_joint_and_the_file(tmp_path: Path,
                                                                                  case: str) -> None:
    old, new, words = BAD_URDFS[case]
    text = dual_arm_urdf()
    assert old in text
    urdf = tmp_path / "mine.urdf"
    urdf.write_text(text.replace(old, new, 1))
    path = write(tmp_path, 'robot = "mine.urdf"\n' + MINIMAL)
    error = failure(path)
    assert_names(error, str(path), "robot", words, f"the URDF {urdf}")


# --- other values no plan can honour -------------------------------------------------------


def test_more_waypoints_than_knots_are_refused_and_as_many_load() -> None:
    waypoint = "[0.0, -0.2, 1.1, 0.0, -0.8, 0.0, 0.0, -0.2, 1.1, 0.0, -0.8, 0.0]"
    error = failure("dual-arm-reach", ["knots=4", f"waypoints=[{', '.join([waypoint] * 5)}]"])
    assert_names(error, OVERRIDE_FILE, "waypoints", "5 waypoints", "at most 4 (knots)")
    assert len(load_scenario("dual-arm-reach", ["knots=4", f"waypoints=[{', '.join([waypoint] * 4)}]"]).waypoints) == 4


@pytest.mark.parametrize("description", ['"two\\nlines"', '"a\\u0000b"', '"\\u001b[31mred"'])
def test_a_description_with_control_characters_is_refused(tmp_path: Path, description: str) -> None:
    path = write(tmp_path, MINIMAL.replace('"test"', description))
    assert_names(failure(path), str(path), "description", "one line without control characters")


def test_the_scenario_file_is_named_for_a_urdf_path_set_in_the_file(tmp_path: Path) -> None:
    path = write(tmp_path, 'robot = "missing.urdf"\n' + MINIMAL)
    assert_names(failure(path), str(path), "robot", f"no such robot or file {tmp_path / 'missing.urdf'}")
    assert_names(failure(DUAL_ARM_FILE, ["robot=missing.urdf"]), OVERRIDE_FILE, "robot", "relative to")
