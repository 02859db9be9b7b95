"""The resolved scenario of a run's report.json read back: the same scenario, checked as
strictly as a TOML file, errors naming the report and the key; the per-wire rig keys with it."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from dynamics.robot import dual_arm_urdf
from planner.errors import ScenarioError
from planner.problem import builtin_scenarios, load_scenario, scenario_from_resolved
from planner.setup import make_setup

REPORT = "runs/reach/report.json"
WAYPOINT = "[0.0, -0.2, 1.1, 0.0, -0.8, 0.0, 0.0, -0.2, 1.1, 0.0, -0.8, 0.0]"
OVERRIDES = {
    "dual-arm-reach": [["duration=min"], ["limits.torque_scale=0.5", "goal.left.joints=[0.1, -0.1, 0.9, 0, -0.7, 0]"],
                       [f"waypoints=[{WAYPOINT}, {WAYPOINT}]", "knots=10", "duration=2.5"], ["knots=auto"],
                       ["knots=auto", "duration=min", f"waypoints=[{WAYPOINT}, {WAYPOINT}]"]],
    "single-arm-reach": [["weights.effort=3", "rig.suspension_height_m=2.75", "start.left=[0, 0, 0.5, 0, 0, 0]"]],
    "two-link-point-to-point": [["base=fixed", "limits.gravity_margin_Nm=0", "limits.tension_margin_N=10"],
                                ["rig.per_wire.gimbal_J2.pulley_friction_N=2.0",
                                 "rig.per_wire.gimbal_tip.sensor_bias_N=0.3",
                                 "rig.per_wire.gimbal_tip.friction_compensation=0.9"]],
}
MINIMAL_DUAL_ARM = 'description = "x"\n[goal.left]\nposition = [1.6, 0.42, 0.9]\n'
"""The least scenario file of the dual-arm robot."""
CASES: list[tuple[str, list[str]]] = [(name, []) for name in sorted(builtin_scenarios())] + [
    (name, overrides) for name, lists in OVERRIDES.items() for overrides in lists]


def through_json(content: dict[str, Any]) -> dict[str, Any]:
    return json.loads(json.dumps(content))


@pytest.mark.parametrize(("name", "overrides"), CASES)
def test_a_resolved_scenario_reads_back_equal(name: str, overrides: list[str]) -> None:
    scenario = load_scenario(name, overrides)
    assert scenario_from_resolved(through_json(scenario.to_dict()), REPORT) == scenario


def test_a_urdf_scenario_reads_back_with_its_resolved_path(tmp_path: Path) -> None:
    (tmp_path / "mine.urdf").write_text(dual_arm_urdf())
    path = tmp_path / "case.toml"
    path.write_text('description = "x"\nrobot = "mine.urdf"\n[goal.left]\nposition = [1.6, 0.42, 0.9]\n')
    scenario = load_scenario(path)
    again = scenario_from_resolved(through_json(scenario.to_dict()), REPORT)
    assert again.robot == str(scenario.urdf) and again.urdf == scenario.urdf
    assert again.robot_model().model.nq == scenario.robot_model().model.nq
    assert scenario_from_resolved(again.to_dict(), REPORT) == again


def test_the_source_file_is_not_read_again(tmp_path: Path) -> None:
    path = tmp_path / "case.toml"
    path.write_text('description = "x"\n[goal.left]\njoints = [0, 0, 0.5, 0, 0, 0]\n')
    scenario = load_scenario(path, ["knots=12"])
    content = through_json(scenario.to_dict())
    path.write_text("not TOML at all [")
    assert scenario_from_resolved(content, REPORT) == scenario
    path.unlink()
    assert scenario_from_resolved(content, REPORT) == scenario


def resolved(**changes: Any) -> dict[str, Any]:
    content = through_json(load_scenario("dual-arm-reach").to_dict())
    for key, value in changes.items():
        if value is None:
            content.pop(key)
        else:
            content[key] = value
    return content


# (the resolved dict, key of the error, message parts)
BAD = {
    "not a table": ([1, 2], "scenario", ["wrong type: allowed a table"]),
    "no name": (resolved(name=None), "name", ["name = <missing>", "required"]),
    "name of two lines": (resolved(name="a\nb"), "name", ["one line"]),
    "source not a string": (resolved(source=3), "source", ["the path of the scenario's TOML file, or null"]),
    "source with a NUL byte": (resolved(source="a\x00b.toml"), "source", ["without NUL bytes"]),
    "overrides not a list": (resolved(overrides="knots=4"), "overrides", ["a list of KEY=VALUE strings"]),
    "malformed override": (resolved(overrides=["knots"]), "overrides[0]", ["KEY=VALUE"]),
    "unknown key": (resolved(colour="red"), "colour", ["unknown key", "allowed keys: description"]),
    "torque scale out of range": (resolved(limits={"torque_scale": 2.0}), "limits.torque_scale", ["(0, 1]"]),
    "start of the wrong length": (resolved(start={"left": [0.0]}), "start.left", ["wrong length 1"]),
    "goal and waypoints": (resolved(waypoints=[[0.0] * 12]), "goal", ["exactly one of"]),
    "duration too short": (resolved(duration=0.1), "duration", ["too short for 20 knots"]),
    "duration too short for auto": (resolved(knots="auto", duration=0.03), "duration",
                                    ["too short for knots = 'auto' (its coarsest grid: 4 knots)", "at least 0.04 s"]),
    "knots neither a number nor auto": (resolved(knots="fast"), "knots",
                                        ["an integer in [4, 400] or the string 'auto'"]),
    "robot gone": (resolved(robot="/no/such/robot.urdf"), "robot", ["no such robot or file /no/such/robot.urdf"]),
    "a wire the robot lacks": (resolved(rig={"per_wire": {"gimbal_J2": {"sensor_bias_N": 0.3}}}),
                               "rig.per_wire.gimbal_J2", ["unknown wire; allowed wires: left/gimbal_J3, "
                                                          "left/gimbal_J5, right/gimbal_J3, right/gimbal_J5"]),
    "a per-wire value out of range": (resolved(rig={"per_wire": {"left/gimbal_J5": {"effective_mass_kg": -1.0}}}),
                                      "rig.per_wire.left/gimbal_J5.effective_mass_kg", ["(kg) in [0, 20]"]),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_a_bad_resolved_scenario_names_the_report_and_the_key(case: str) -> None:
    content, key, parts = BAD[case]
    with pytest.raises(ScenarioError) as info:
        scenario_from_resolved(content, REPORT)
    assert (info.value.file, info.value.key) == (REPORT, key)
    message = str(info.value)
    assert message.startswith(f"{REPORT}: {key} = ")
    for part in parts:
        assert part in message


def test_a_relative_urdf_is_found_next_to_the_report(tmp_path: Path) -> None:
    (tmp_path / "mine.urdf").write_text(dual_arm_urdf())
    scenario = scenario_from_resolved(resolved(robot="mine.urdf"), str(tmp_path / "report.json"))
    assert scenario.urdf == (tmp_path / "mine.urdf").resolve()


def test_per_wire_tension_servo_keys_set_each_wire_and_round_trip(tmp_path: Path) -> None:
    """[rig.per_wire]: a wire's own tension-servo keys over [rig]'s; they reach the run-time rig values
    (Setup.rig_values) and report.json's scenario, by a TOML file (quoted wire names) or --set."""
    scenario = load_scenario("two-link-point-to-point", ["rig.pulley_friction_N=1.2",
                                                         "rig.per_wire.gimbal_J2.sensor_bias_N=0.3",
                                                         "rig.per_wire.gimbal_tip.pulley_friction_N=2.0",
                                                         "rig.per_wire.gimbal_tip.effective_mass_kg=0.3"])
    assert scenario.wire_loops == {"gimbal_J2": {"sensor_bias_N": 0.3},
                                   "gimbal_tip": {"pulley_friction_N": 2.0, "effective_mass_kg": 0.3}}
    assert scenario_from_resolved(through_json(scenario.to_dict()), "report.json") == scenario
    loops = make_setup(scenario).rig_values.loops
    assert list(loops.residual_friction_N) == pytest.approx([0.06, 0.1])
    assert list(loops.sensor_bias_N) == [0.3, 0.0] and list(loops.effective_mass_kg) == [0.2, 0.3]
    path = tmp_path / "case.toml"
    path.write_text(MINIMAL_DUAL_ARM + '[rig]\nsensor_bias_N = 0.1\n[rig.per_wire."right/gimbal_J5"]\n'
                    'sensor_bias_N = -0.2\n')
    dual = load_scenario(path, ["rig.per_wire.left/gimbal_J3.friction_velocity_m_s=0.01"])
    assert dual.wire_loops == {"right/gimbal_J5": {"sensor_bias_N": -0.2},
                               "left/gimbal_J3": {"friction_velocity_m_s": 0.01}}
    assert dual.to_dict()["rig"]["per_wire"] == dual.wire_loops
    assert scenario_from_resolved(through_json(dual.to_dict()), "report.json") == dual
    with pytest.raises(ScenarioError) as info:
        load_scenario("two-link-point-to-point", ["rig.per_wire.gimbal_J9.sensor_bias_N=0.1"])
    assert (info.value.file, info.value.key) == ("--set", "rig.per_wire.gimbal_J9")
    assert "unknown wire; allowed wires: gimbal_J2, gimbal_tip" in str(info.value)
