"""The scenario schema: one reader per section, from a parsed TOML document to a Scenario.

:func:`build_scenario` checks every key, type, unit, range and array length of a
document (a TOML file after its overrides, or a resolved scenario read back
from ``report.json``) and fills in the defaults.  Numbers are checked against
their physical ranges before anything computes with them: joint angles against
the model's joint ranges, positions against the test bed's size, the duration
against the rig's and the verification's time grids, the gravity margin against
the robot's torque limits.
"""

from __future__ import annotations

from dataclasses import fields, replace
from pathlib import Path
from typing import Any, Literal

from dynamics.params import RigParams, TensionLoopParams, WireParams
from dynamics.robot import RobotModel
from planner.problem.robots import RIG_EXTENT_M, highest_gimbal_m, read_robot, robot_model
from planner.problem.scenario import (
    AUTO_KNOTS,
    BASE_MODES,
    FIXED_ONLY_ROBOTS,
    MINIMUM_TIME,
    ArmGoal,
    Limits,
    RigUncertainty,
    RobotArm,
    Scenario,
    Weights,
    robot_arms,
)
from planner.problem.timing import (
    FINE_STEP_S,
    KNOT_CANDIDATES,
    MAX_DURATION_S,
    WHOLE_STEP_TOLERANCE,
    knot_candidates,
    least_duration_s,
    whole_periods,
)
from planner.problem.validate import (
    MISSING,
    Context,
    Range,
    choice,
    integer,
    joint_vector,
    line,
    number,
    table,
    vector,
)

TOP_KEYS = ("description", "robot", "base", "duration", "knots", "start", "goal", "waypoints",
            "weights", "limits", "rig")
GOAL_KEYS = ("joints", "position")
TENSION_LOOP_RANGES = {
    "pulley_friction_N": Range("N", 0.0, 50.0),
    "friction_compensation": Range("fraction of the pulley friction compensated", 0.0, 1.0),
    "friction_velocity_m_s": Range("m/s", 0.0, 1.0, low_open=True),
    "effective_mass_kg": Range("kg", 0.0, 20.0),
    "sensor_bias_N": Range("N", -20.0, 20.0),
}
"""The tension servos' keys of ``[rig]`` (common to every wire; what ``spacebed identify`` fits), in the
order of :data:`planner.problem.scenario.TENSION_LOOP_KEYS`; each wire's table of ``[rig.per_wire]``
takes the same keys and ranges."""

RIG_KEYS = ("suspension_height_m", "uncertainty", "per_wire", *TENSION_LOOP_RANGES)

DEFAULT_DURATION_S = 4.0
DEFAULT_KNOTS: Literal["auto"] = AUTO_KNOTS
KNOTS_RANGE = (4, 400)
AUTO_ALLOWED = (f" or the string {AUTO_KNOTS!r} (the coarsest grid of {', '.join(map(str, KNOT_CANDIDATES))} knots "
                "whose plan certifies on the 1 ms grid)")
"""What ``knots`` allows besides an integer of :data:`KNOTS_RANGE`, in words."""

MAX_WEIGHT = 1.0e6
"""Largest cost weight: a larger one only rescales the cost, and could overflow it."""

LIMIT_RANGES = {
    "torque_scale": Range("fraction of the DD torque limits", 0.0, 1.0, low_open=True),
    "speed_scale": Range("fraction of the DD speed limits", 0.0, 1.0, low_open=True),
    "inclination_rad": Range("rad", 0.0, 0.1, low_open=True),
    "tension_margin_N": Range("N", 0.0, (WireParams().sensor_max_N - WireParams().sensor_min_N) / 2.0,
                              high_open=True),
    "fidelity_rad": Range("rad", 0.0, 1.0, low_open=True),
    "fidelity_ee_m": Range("m", 0.0, 1.0, low_open=True),
    "clearance_m": Range("m", 0.0, 1.0),
}
"""Allowed ranges of the limits; ``gravity_margin_Nm``'s follows from the robot (:func:`_limits`)."""


def _base(ctx: Context, value: object, robot: str) -> str:
    if robot in FIXED_ONLY_ROBOTS and value != "fixed":
        ctx.fail("base", value, f"allowed only 'fixed' for robot {robot!r}")
    return choice(ctx, "base", value, BASE_MODES)


def _knots(ctx: Context, value: object) -> int | Literal["auto"]:
    if value == AUTO_KNOTS:
        return AUTO_KNOTS
    return integer(ctx, "knots", value, *KNOTS_RANGE, also=AUTO_ALLOWED)


def _duration(ctx: Context, value: object, knots: int | Literal["auto"]) -> float | None:
    """The duration in s (None for minimum time): at least one rig period per knot interval of
    ``knots`` (for "auto", of its coarsest grid), a whole number of rig periods."""
    if value == MINIMUM_TIME:
        return None
    duration = number(ctx, "duration", value, Range("s", 0.0, MAX_DURATION_S, low_open=True),
                      also=f" or the string {MINIMUM_TIME!r}")
    period = RigParams().sample_period_s
    fewest = knots if isinstance(knots, int) else min(KNOT_CANDIDATES)
    least = least_duration_s(fewest, period)
    if duration < least - WHOLE_STEP_TOLERANCE * FINE_STEP_S:
        grid = (f"{knots} knots" if isinstance(knots, int)
                else f"knots = {AUTO_KNOTS!r} (its coarsest grid: {fewest} knots)")
        ctx.fail("duration", value, f"too short for {grid}: allowed at least {least:g} s, one rig period "
                 f"({period * 1e3:g} ms) per knot interval{' (or fewer knots)' if isinstance(knots, int) else ''}")
    if not whole_periods(duration, period):
        ctx.fail("duration", value, f"not a whole number of {period * 1e3:g} ms rig periods: "
                 f"allowed a multiple of {period:g} s")
    return duration


def _weights(ctx: Context, value: object) -> Weights:
    names = tuple(f.name for f in fields(Weights))
    section = table(ctx, "weights", value, names)
    return Weights(**{name: number(ctx, f"weights.{name}", item, Range("weight, -", 0.0, MAX_WEIGHT))
                      for name, item in section.items()})


def _limits(ctx: Context, value: object, robot: RobotModel) -> Limits:
    """The limits; a gravity margin given must leave torque: below the smallest DD torque
    limit of the robot times torque_scale."""
    section = table(ctx, "limits", value, [f.name for f in fields(Limits)])
    values = {name: number(ctx, f"limits.{name}", item, LIMIT_RANGES[name])
              for name, item in section.items() if name != "gravity_margin_Nm"}
    if "gravity_margin_Nm" in section:
        scale = values.get("torque_scale", Limits().torque_scale)
        effort = robot.model.effortLimit[robot.arm_v_indices]
        weakest = int(effort.argmin())
        allowed = Range(f"N·m, below the smallest DD torque limit {effort[weakest]:g} N·m "
                        f"({robot.arm_joint_names[weakest]}) × torque_scale {scale:g}",
                        0.0, float(effort[weakest]) * scale, high_open=True)
        values["gravity_margin_Nm"] = number(ctx, "limits.gravity_margin_Nm", section["gravity_margin_Nm"],
                                             allowed)
    return Limits(**values)


UNCERTAINTY_RANGES = {
    "friction_rel": Range("fraction of the pulley friction", 0.0, 0.95),
    "pulley_inertia_rel": Range("fraction of the pulley inertia", 0.0, 0.95),
    "tension_bias_N": Range("N", 0.0, 10.0),
    "servo_bandwidth_rel": Range("fraction of the suspension servos' bandwidth", 0.0, 0.95),
}
"""Allowed ranges of ``[rig.uncertainty]``."""


def _uncertainty(ctx: Context, value: object) -> RigUncertainty:
    section = table(ctx, "rig.uncertainty", value, tuple(UNCERTAINTY_RANGES))
    return RigUncertainty(**{name: number(ctx, f"rig.uncertainty.{name}", item, UNCERTAINTY_RANGES[name])
                             for name, item in section.items()})


def _tension_loop(ctx: Context, value: object) -> TensionLoopParams:
    section = table(ctx, "rig", value, RIG_KEYS)
    return replace(TensionLoopParams(), **{name: number(ctx, f"rig.{name}", section[name], allowed)
                                           for name, allowed in TENSION_LOOP_RANGES.items() if name in section})


def _wire_loops(ctx: Context, value: object, robot: RobotModel) -> dict[str, dict[str, float]]:
    """``[rig.per_wire]``: per wire, named by its gimbal frame, the tension-servo keys of ``[rig]`` in
    which its servo differs from the others, each in the range ``[rig]`` allows."""
    wires = tuple(robot.gimbal_frames)
    section = table(ctx, "rig", value, RIG_KEYS).get("per_wire", {})
    expected = f"a table of wires ({', '.join(wires)}), each a table with keys {', '.join(TENSION_LOOP_RANGES)}"
    if not isinstance(section, dict):
        ctx.fail("rig.per_wire", section, f"wrong type: allowed {expected}")
    loops = {}
    for wire, item in section.items():
        if wire not in wires:
            ctx.fail(f"rig.per_wire.{wire}", item, f"unknown wire; allowed wires: {', '.join(wires)}")
        keys = table(ctx, f"rig.per_wire.{wire}", item, tuple(TENSION_LOOP_RANGES))
        loops[wire] = {name: number(ctx, f"rig.per_wire.{wire}.{name}", keys[name], allowed)
                       for name, allowed in TENSION_LOOP_RANGES.items() if name in keys}
    return loops


def _rig(ctx: Context, value: object, robot: RobotModel) -> float:
    section = table(ctx, "rig", value, RIG_KEYS)
    height = section.get("suspension_height_m", RigParams().suspension_height_m)
    highest = highest_gimbal_m(robot)
    allowed = Range(f"m, above the highest reachable gimbal at {highest:.3f} m", highest,
                    RIG_EXTENT_M, low_open=True)
    return number(ctx, "rig.suspension_height_m", height, allowed)


def _start(ctx: Context, value: object, robot: RobotModel) -> dict[str, tuple[float, ...]]:
    arms = robot_arms(robot)
    section = table(ctx, "start", value, [a.name for a in arms])
    return {arm.name: joint_vector(ctx, f"start.{arm.name}", section.get(arm.name, [0.0] * len(arm.joint_names)),
                                   arm.joint_names, robot)
            for arm in arms}


def _arm_goal(ctx: Context, key: str, value: object, arm: RobotArm, robot: RobotModel) -> ArmGoal:
    section = table(ctx, key, value, GOAL_KEYS)
    if len(section) != 1:
        ctx.fail(key, value, "allowed exactly one of joints = [...] (rad) or position = [x, y, z] "
                 "(m, end effector in W)")
    if "joints" in section:
        return ArmGoal(joints_rad=joint_vector(ctx, f"{key}.joints", section["joints"], arm.joint_names, robot))
    x, y, z = vector(ctx, f"{key}.position", section["position"], ("x", "y", "z"), "m", bound=RIG_EXTENT_M)
    return ArmGoal(position_m=(x, y, z))


def _goal(ctx: Context, value: object, robot: RobotModel,
          start: dict[str, tuple[float, ...]]) -> dict[str, ArmGoal]:
    arms = robot_arms(robot)
    section = table(ctx, "goal", value, [a.name for a in arms])
    if not section:
        ctx.fail("goal", value, f"allowed a table with a goal for at least one arm of "
                 f"{', '.join(a.name for a in arms)}")
    return {arm.name: (_arm_goal(ctx, f"goal.{arm.name}", section[arm.name], arm, robot)
                       if arm.name in section else ArmGoal(joints_rad=start[arm.name]))
            for arm in arms}


def _waypoints(ctx: Context, value: object, robot: RobotModel, knots: int | Literal["auto"],
               duration: float | None) -> tuple[tuple[float, ...], ...]:
    """Waypoints, at most one per knot (each is imposed at its own knot); for "auto", at most
    one per knot of the finest grid it may choose in ``duration`` (s; None: minimum time)."""
    most = knots if isinstance(knots, int) else max(knot_candidates(1, duration, RigParams().sample_period_s))
    within = "" if duration is None else f", one rig period per knot interval in {duration:g} s"
    grid = "knots" if isinstance(knots, int) else f"the finest grid knots = {AUTO_KNOTS!r} may choose{within}"
    allowed = (f"a non-empty list of at most {most} ({grid}) lists of {len(robot.arm_joint_names)} joint "
               f"angles in rad")
    if not isinstance(value, list) or not value:
        ctx.fail("waypoints", value, f"wrong type: allowed {allowed}")
    if len(value) > most:
        ctx.fail("waypoints", value, f"{len(value)} waypoints: allowed {allowed}")
    return tuple(joint_vector(ctx, f"waypoints[{i}]", item, robot.arm_joint_names, robot)
                 for i, item in enumerate(value))


def _targets(ctx: Context, raw: dict[str, Any], robot: RobotModel, start: dict[str, tuple[float, ...]],
             knots: int | Literal["auto"], duration: float | None
             ) -> tuple[dict[str, ArmGoal], tuple[tuple[float, ...], ...]]:
    has_goal, has_waypoints = "goal" in raw, "waypoints" in raw
    if has_goal == has_waypoints:
        ctx.fail("goal", raw.get("goal", MISSING),
                 "allowed exactly one of a [goal] table or a waypoints list")
    if has_goal:
        return _goal(ctx, raw["goal"], robot, start), ()
    return {}, _waypoints(ctx, raw["waypoints"], robot, knots, duration)


def build_scenario(raw: dict[str, Any], ctx: Context, name: str, source: Path | None,
                   overrides: tuple[str, ...]) -> Scenario:
    """Check a parsed scenario document (TOML types) and build the Scenario."""
    table(ctx, "", raw, TOP_KEYS)
    description = line(ctx, "description", raw.get("description", MISSING), "required: ")
    robot_name, urdf = read_robot(ctx, raw.get("robot", "dual-arm"))
    default_base = "fixed" if robot_name in FIXED_ONLY_ROBOTS else "free-floating"
    base = _base(ctx, raw.get("base", default_base), robot_name)
    robot = robot_model(ctx, robot_name, urdf, base == "free-floating")
    knots = _knots(ctx, raw.get("knots", DEFAULT_KNOTS))
    duration = _duration(ctx, raw.get("duration", DEFAULT_DURATION_S), knots)
    start = _start(ctx, raw.get("start", {}), robot)
    goal, waypoints = _targets(ctx, raw, robot, start, knots, duration)
    return Scenario(
        name=name, source=source, description=description, robot=robot_name, urdf=urdf, base=base,
        duration_s=duration, knots=knots, start=start, goal=goal, waypoints=waypoints,
        weights=_weights(ctx, raw.get("weights", {})), limits=_limits(ctx, raw.get("limits", {}), robot),
        suspension_height_m=_rig(ctx, raw.get("rig", {}), robot),
        rig_uncertainty=_uncertainty(ctx, table(ctx, "rig", raw.get("rig", {}), RIG_KEYS).get("uncertainty", {})),
        tension_loop=_tension_loop(ctx, raw.get("rig", {})),
        wire_loops=_wire_loops(ctx, raw.get("rig", {}), robot),
        overrides=overrides)
