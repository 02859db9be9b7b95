"""What to plan: scenarios, loaded from TOML, checked before anything is solved.

A scenario names the robot, the base mode, the duration and the knots of the
optimal-control problem, the start and goal of each arm, the cost weights, the
rig limits and the suspension height.  The file format (units are in the key
names where they are not SI-obvious)::

    description = "Both arms reach forward; free-floating base."   # required
    robot = "dual-arm"       # "dual-arm" | "single-arm" | "two-link" | path of a URDF file
    base = "free-floating"   # "free-floating" | "fixed" (single-arm, two-link: "fixed" only)
    duration = 4.0           # s, in (0, 120], or "min" (minimum time)
    knots = 40               # OCP intervals, integer in [4, 400]
    [start]                  # rad per arm ("left", "right"; "arm" for two-link); omitted: zeros
    [goal.left]              # per arm one of: joints = [...] (rad), position = [x, y, z] (m, W)
    waypoints = [[...]]      # instead of [goal]: full arm-joint vectors (rad), the last is the goal
    [weights]                # effort, base_attitude, smoothness, all >= 0
    [limits]                 # torque_scale, speed_scale, gravity_margin_Nm, inclination_rad,
                             # tension_margin_N
    [rig]                    # suspension_height_m

Defaults: ``robot = "dual-arm"``; ``base = "free-floating"`` for the dual-arm
robot and URDF files, ``"fixed"`` for the others; ``duration = 4.0``;
``knots = 40``; an arm omitted from ``[goal]`` holds its start joints; the
weights and limits of :class:`Weights` and :class:`Limits`; the suspension
height of :class:`dynamics.params.RigParams`.

Overrides (``--set KEY=VALUE``) replace a dotted key before validation; VALUE is
read as a TOML value, else as a bare string.  Setting ``goal.ARM.position``
drops that arm's ``joints`` (and the reverse); setting any ``goal`` key drops
``waypoints`` (and the reverse).

:func:`load_scenario` checks keys, types, units, ranges, array lengths and joint
ranges; :func:`resolve_targets` solves the IK of position targets and checks that
the suspension arms can follow the gimbals at the start, the goal and every
waypoint.  Both raise :class:`planner.errors.ScenarioError` naming the file
(``"--set"`` for an overridden key), the key, the value and what is allowed.
"""

from __future__ import annotations

import copy
import math
import re
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, NoReturn

import numpy as np
import pinocchio as pin

from dynamics.errors import SuspensionReachError
from dynamics.params import RigParams, WireParams, kgf_to_newton
from dynamics.robot import RobotModel, fixed_base_robot, load_urdf, single_arm, space_robot, two_link_arm
from dynamics.testbed import suspension_for
from dynamics.wires import gimbal_positions
from planner.errors import OVERRIDE_FILE, ScenarioError, UnreachableTargetError
from planner.ik import POSITION_TOLERANCE_M, solve_position_ik

BUILTIN_DIR = Path(__file__).resolve().parent.parent / "scenarios"
"""The repository's built-in scenarios, one ``NAME.toml`` each."""

DEFAULT_SCENARIO = "dual-arm-reach"

BUILTIN_ROBOTS = ("dual-arm", "single-arm", "two-link")
BASE_MODES = ("free-floating", "fixed")
FIXED_ONLY_ROBOTS = ("single-arm", "two-link")
TWO_LINK_ARM = "arm"
"""Arm name of a robot whose end-effector frame has no arm prefix (the 2-link arm)."""

MAX_SUSPENSION_HEIGHT_M = 10.0
DEFAULT_DURATION_S = 4.0
DEFAULT_KNOTS = 40
KNOTS_RANGE = (4, 400)
MINIMUM_TIME = "min"

TOP_KEYS = ("description", "robot", "base", "duration", "knots", "start", "goal", "waypoints",
            "weights", "limits", "rig")
GOAL_KEYS = ("joints", "position")
RIG_KEYS = ("suspension_height_m",)


@dataclass(frozen=True)
class ArmGoal:
    """Goal of one arm: exactly one of joint angles (rad) or an end-effector position (m, in W)."""

    joints_rad: tuple[float, ...] | None = None
    position_m: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class Weights:
    """Cost weights (dimensionless, >= 0).

    - effort: on the sum of (tau / torque limit)².
    - base_attitude: on the base attitude change (free-floating only).
    - smoothness: on the joint accelerations.
    """

    effort: float = 1.0
    base_attitude: float = 10.0
    smoothness: float = 0.01


@dataclass(frozen=True)
class Limits:
    """Rig and motor limits of a plan.

    - torque_scale: fraction in (0, 1] of the DD torque limits the plan may use.
    - speed_scale: fraction in (0, 1] of the DD speed limits.
    - gravity_margin_Nm: torque in N·m kept back for the residual gravity torque on the rig.
    - inclination_rad: wire verticality limit in rad, in (0, 0.1].
    - tension_margin_N: taut margin in N from both ends of the tension sensor range.
    """

    torque_scale: float = 1.0
    speed_scale: float = 1.0
    gravity_margin_Nm: float = 0.5
    inclination_rad: float = 0.005
    tension_margin_N: float = kgf_to_newton(0.5)


@dataclass(frozen=True)
class RobotArm:
    """One arm of a robot model: its scenario name, joints (tau order), end effector, gimbals."""

    name: str
    joint_names: tuple[str, ...]
    ee_frame: str
    gimbal_frames: tuple[str, ...]


def robot_arms(robot: RobotModel) -> tuple[RobotArm, ...]:
    """The arms of ``robot`` in ee-frame order: ``"left"``/``"right"`` from the frame
    prefix, ``"arm"`` for an unprefixed end effector (the 2-link arm)."""
    arms = []
    for ee in robot.ee_frames:
        prefix, _, _ = ee.rpartition("/")

        def mine(name: str, prefix: str = prefix) -> bool:
            return not prefix or name.startswith(prefix + "/")

        arms.append(RobotArm(prefix or TWO_LINK_ARM,
                             tuple(n for n in robot.arm_joint_names if mine(n)), ee,
                             tuple(g for g in robot.gimbal_frames if mine(g))))
    return tuple(arms)


@dataclass(frozen=True)
class Scenario:
    """A checked scenario with every default filled in.

    - name: the TOML file's stem; source: the file, or None if built in code.
    - robot: "dual-arm", "single-arm", "two-link" or the URDF path as written;
      urdf: the resolved URDF file, or None for a built-in robot.
    - base: "free-floating" or "fixed".
    - duration_s: manoeuvre duration in s; None for minimum time.
    - knots: OCP intervals.
    - start: arm name -> joint angles in rad (every arm).
    - goal: arm name -> ArmGoal (every arm; empty when waypoints are given).
    - waypoints: full arm-joint vectors in rad (robot.arm_joint_names order),
      evenly spaced in time, the last one the goal; empty when a goal is given.
    - weights, limits: see their classes; suspension_height_m: H_s in m.
    - overrides: the ``KEY=VALUE`` overrides applied, in order.
    """

    name: str
    source: Path | None
    description: str
    robot: str
    urdf: Path | None
    base: str
    duration_s: float | None
    knots: int
    start: dict[str, tuple[float, ...]]
    goal: dict[str, ArmGoal]
    waypoints: tuple[tuple[float, ...], ...]
    weights: Weights = field(default_factory=Weights)
    limits: Limits = field(default_factory=Limits)
    suspension_height_m: float = RigParams().suspension_height_m
    overrides: tuple[str, ...] = ()

    @property
    def minimum_time(self) -> bool:
        """True if the duration is to be minimised ("min")."""
        return self.duration_s is None

    @property
    def floating(self) -> bool:
        """True if the base is free-floating (a free-flyer root joint)."""
        return self.base == "free-floating"

    def robot_model(self) -> RobotModel:
        """A fresh Pinocchio model of the scenario's robot (free-flyer if free-floating)."""
        return _build_robot(self.robot, self.urdf, self.floating)

    def rig_params(self) -> RigParams:
        """The default rig with the scenario's suspension height and tension margin."""
        return RigParams(suspension_height_m=self.suspension_height_m,
                         wires=WireParams(taut_margin_N=self.limits.tension_margin_N))

    def to_dict(self) -> dict[str, Any]:
        """The scenario in the TOML schema, every default filled in, JSON-serialisable,
        plus ``name``, ``source`` and ``overrides``."""
        content: dict[str, Any] = {
            "name": self.name,
            "source": None if self.source is None else str(self.source),
            "overrides": list(self.overrides),
            "description": self.description,
            "robot": self.robot if self.urdf is None else str(self.urdf),
            "base": self.base,
            "duration": MINIMUM_TIME if self.duration_s is None else self.duration_s,
            "knots": self.knots,
            "start": {arm: list(q) for arm, q in self.start.items()},
        }
        if self.waypoints:
            content["waypoints"] = [list(w) for w in self.waypoints]
        else:
            content["goal"] = {arm: _goal_dict(goal) for arm, goal in self.goal.items()}
        content["weights"] = {f.name: getattr(self.weights, f.name) for f in fields(Weights)}
        content["limits"] = {f.name: getattr(self.limits, f.name) for f in fields(Limits)}
        content["rig"] = {"suspension_height_m": self.suspension_height_m}
        return content


def _goal_dict(goal: ArmGoal) -> dict[str, list[float]]:
    if goal.position_m is not None:
        return {"position": list(goal.position_m)}
    return {"joints": list(goal.joints_rad or ())}


def _build_robot(robot: str, urdf: Path | None, floating: bool) -> RobotModel:
    if urdf is not None:
        return load_urdf(urdf, floating=floating)
    if robot == "dual-arm":
        return space_robot() if floating else fixed_base_robot()
    if robot == "single-arm":
        return single_arm()
    return two_link_arm()


# --- error context --------------------------------------------------------------


class _Missing:
    """Placeholder value of a required key that is absent."""

    def __repr__(self) -> str:
        return "<missing>"


MISSING = _Missing()


def _base_key(key: str) -> str:
    """Dotted key without list indices: ``start.left[2]`` -> ``start.left``."""
    return re.sub(r"\[\d+\]", "", key)


def _related(key: str, other: str) -> bool:
    """True if one dotted key is the other or lies inside it."""
    return key == other or key.startswith(other + ".") or other.startswith(key + ".")


@dataclass(frozen=True)
class _Context:
    """Where values come from: the file, its folder, and the keys set on the command line."""

    file: str
    folder: Path
    overridden: tuple[str, ...] = ()

    def is_overridden(self, key: str) -> bool:
        base = _base_key(key)
        return any(_related(base, other) for other in self.overridden)

    def file_of(self, key: str) -> str:
        return OVERRIDE_FILE if self.is_overridden(key) else self.file

    def fail(self, key: str, value: object, allowed: str) -> NoReturn:
        raise ScenarioError(self.file_of(key), key, value, allowed)

    def unreachable(self, key: str, value: object, allowed: str,
                    residual_m: float | None = None) -> NoReturn:
        raise UnreachableTargetError(self.file_of(key), key, value, allowed, residual_m)


def _join(prefix: str, key: str) -> str:
    return f"{prefix}.{key}" if prefix else key


# --- typed readers ---------------------------------------------------------------


@dataclass(frozen=True)
class _Range:
    """An allowed interval of a number with its unit, e.g. ``(0, 1]`` of a fraction."""

    unit: str
    low: float
    high: float = math.inf
    low_open: bool = False
    high_open: bool = False

    def contains(self, x: float) -> bool:
        above = x > self.low if self.low_open else x >= self.low
        below = x < self.high if self.high_open else x <= self.high
        return above and below

    def describe(self) -> str:
        if math.isinf(self.high):
            interval = f"{'>' if self.low_open else '>='} {self.low:g}"
        else:
            interval = (f"in {'(' if self.low_open else '['}{self.low:g}, {self.high:g}"
                        f"{')' if self.high_open else ']'}")
        return f"a number ({self.unit}) {interval}"


def _is_number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _type_error(ctx: _Context, key: str, value: object, expected: str) -> NoReturn:
    hint = "; write the bare number, the unit is fixed" if isinstance(value, str) else ""
    ctx.fail(key, value, f"wrong type or unit: allowed {expected}{hint}")


def _number(ctx: _Context, key: str, value: object, allowed: _Range, also: str = "") -> float:
    expected = allowed.describe() + also
    if not _is_number(value):
        _type_error(ctx, key, value, expected)
    number = float(value)  # type: ignore[arg-type]
    if not math.isfinite(number) or not allowed.contains(number):
        ctx.fail(key, value, f"out of range: allowed {expected}")
    return number


def _integer(ctx: _Context, key: str, value: object, low: int, high: int) -> int:
    expected = f"an integer in [{low}, {high}]"
    if not isinstance(value, int) or isinstance(value, bool):
        _type_error(ctx, key, value, expected)
    if not low <= value <= high:
        ctx.fail(key, value, f"out of range: allowed {expected}")
    return value


def _choice(ctx: _Context, key: str, value: object, choices: Sequence[str]) -> str:
    allowed = ", ".join(repr(c) for c in choices)
    if not isinstance(value, str) or value not in choices:
        ctx.fail(key, value, f"allowed one of {allowed}")
    return value


def _table(ctx: _Context, key: str, value: object, allowed: Sequence[str]) -> dict[str, Any]:
    """A TOML table whose keys are all in ``allowed``."""
    if not isinstance(value, dict):
        ctx.fail(key, value, f"wrong type: allowed a table with keys {', '.join(allowed)}")
    for name, item in value.items():
        if name not in allowed:
            ctx.fail(_join(key, name), item, f"unknown key; allowed keys: {', '.join(allowed)}")
    return value


def _vector(ctx: _Context, key: str, value: object, names: Sequence[str], unit: str) -> tuple[float, ...]:
    """A list of len(names) finite numbers (``names`` label the entries in messages)."""
    n = len(names)
    expected = f"a list of {n} numbers in {unit} ({', '.join(names)})"
    if not isinstance(value, list):
        _type_error(ctx, key, value, expected)
    if len(value) != n:
        ctx.fail(key, value, f"wrong length {len(value)}: allowed {expected}")
    for i, item in enumerate(value):
        if not _is_number(item) or not math.isfinite(item):
            ctx.fail(f"{key}[{i}]", item, f"wrong type or unit: allowed a finite number in {unit} "
                     f"({names[i]})")
    return tuple(float(v) for v in value)


def _joint_vector(ctx: _Context, key: str, value: object, joints: Sequence[str],
                  robot: RobotModel) -> tuple[float, ...]:
    """Joint angles in rad, each inside its joint's range of the model."""
    angles = _vector(ctx, key, value, joints, "rad")
    model = robot.model
    for i, (name, angle) in enumerate(zip(joints, angles)):
        idx = model.joints[model.getJointId(name)].idx_q
        low, high = model.lowerPositionLimit[idx], model.upperPositionLimit[idx]
        if not low <= angle <= high:
            ctx.fail(f"{key}[{i}]", angle,
                     f"outside the joint range of {name}: allowed [{low:g}, {high:g}] rad")
    return angles


# --- sections --------------------------------------------------------------------


def _robot(ctx: _Context, value: object) -> tuple[str, Path | None]:
    if value in BUILTIN_ROBOTS:
        return str(value), None
    folder = Path.cwd() if ctx.is_overridden("robot") else ctx.folder
    allowed = (f"allowed one of {', '.join(repr(r) for r in BUILTIN_ROBOTS)} or the path of a "
               f"URDF file (relative to {folder})")
    if not isinstance(value, str):
        ctx.fail("robot", value, f"wrong type: {allowed}")
    path = (folder / value).resolve()
    if not path.is_file():
        ctx.fail("robot", value, f"no such robot or file {path}: {allowed}")
    return value, path


def _robot_model(ctx: _Context, robot: str, urdf: Path | None, floating: bool) -> RobotModel:
    try:
        return _build_robot(robot, urdf, floating)
    except (ValueError, KeyError) as error:
        ctx.fail("robot", robot, f"the URDF cannot be used: {error}")


def _base(ctx: _Context, value: object, robot: str) -> str:
    if robot in FIXED_ONLY_ROBOTS and value != "fixed":
        ctx.fail("base", value, f"allowed only 'fixed' for robot {robot!r}")
    return _choice(ctx, "base", value, BASE_MODES)


def _duration(ctx: _Context, value: object) -> float | None:
    if value == MINIMUM_TIME:
        return None
    return _number(ctx, "duration", value, _Range("s", 0.0, 120.0, low_open=True),
                   also=f" or the string {MINIMUM_TIME!r}")


def _weights(ctx: _Context, value: object) -> Weights:
    names = tuple(f.name for f in fields(Weights))
    table = _table(ctx, "weights", value, names)
    return Weights(**{name: _number(ctx, f"weights.{name}", item, _Range("weight, -", 0.0))
                      for name, item in table.items()})


LIMIT_RANGES = {
    "torque_scale": _Range("fraction of the DD torque limits", 0.0, 1.0, low_open=True),
    "speed_scale": _Range("fraction of the DD speed limits", 0.0, 1.0, low_open=True),
    "gravity_margin_Nm": _Range("N·m", 0.0),
    "inclination_rad": _Range("rad", 0.0, 0.1, low_open=True),
    "tension_margin_N": _Range("N", 0.0, (WireParams().sensor_max_N - WireParams().sensor_min_N) / 2.0,
                               high_open=True),
}


def _limits(ctx: _Context, value: object) -> Limits:
    table = _table(ctx, "limits", value, tuple(LIMIT_RANGES))
    return Limits(**{name: _number(ctx, f"limits.{name}", item, LIMIT_RANGES[name])
                     for name, item in table.items()})


def highest_gimbal_m(robot: RobotModel) -> float:
    """Upper bound in m of the height in W any gimbal can reach (base at identity): the
    height of its chain's first moving joint plus the joint-to-joint lengths up to it."""
    model = robot.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, robot.neutral())
    first = 2 if robot.floating else 1
    heights = []
    for name in robot.gimbal_frames:
        frame = model.frames[robot.frame_id(name)]
        chain = list(model.supports[frame.parentJoint])[first:]
        lengths = [np.linalg.norm(model.jointPlacements[j].translation) for j in chain[1:]]
        heights.append(data.oMi[chain[0]].translation[2] + sum(lengths)
                       + np.linalg.norm(frame.placement.translation))
    return float(max(heights))


def _rig(ctx: _Context, value: object, robot: RobotModel) -> float:
    table = _table(ctx, "rig", value, RIG_KEYS)
    height = table.get("suspension_height_m", RigParams().suspension_height_m)
    highest = highest_gimbal_m(robot)
    allowed = _Range(f"m, above the highest reachable gimbal at {highest:.3f} m", highest,
                     MAX_SUSPENSION_HEIGHT_M, low_open=True)
    return _number(ctx, "rig.suspension_height_m", height, allowed)


def _start(ctx: _Context, value: object, robot: RobotModel) -> dict[str, tuple[float, ...]]:
    arms = robot_arms(robot)
    table = _table(ctx, "start", value, [a.name for a in arms])
    return {arm.name: _joint_vector(ctx, f"start.{arm.name}",
                                    table.get(arm.name, [0.0] * len(arm.joint_names)), arm.joint_names, robot)
            for arm in arms}


def _arm_goal(ctx: _Context, key: str, value: object, arm: RobotArm, robot: RobotModel) -> ArmGoal:
    table = _table(ctx, key, value, GOAL_KEYS)
    if len(table) != 1:
        ctx.fail(key, value, "allowed exactly one of joints = [...] (rad) or position = [x, y, z] "
                 "(m, end effector in W)")
    if "joints" in table:
        return ArmGoal(joints_rad=_joint_vector(ctx, f"{key}.joints", table["joints"], arm.joint_names,
                                                robot))
    x, y, z = _vector(ctx, f"{key}.position", table["position"], ("x", "y", "z"), "m")
    return ArmGoal(position_m=(x, y, z))


def _goal(ctx: _Context, value: object, robot: RobotModel,
          start: dict[str, tuple[float, ...]]) -> dict[str, ArmGoal]:
    arms = robot_arms(robot)
    table = _table(ctx, "goal", value, [a.name for a in arms])
    if not table:
        ctx.fail("goal", value, f"allowed a table with a goal for at least one arm of "
                 f"{', '.join(a.name for a in arms)}")
    return {arm.name: (_arm_goal(ctx, f"goal.{arm.name}", table[arm.name], arm, robot)
                       if arm.name in table else ArmGoal(joints_rad=start[arm.name]))
            for arm in arms}


def _waypoints(ctx: _Context, value: object, robot: RobotModel) -> tuple[tuple[float, ...], ...]:
    if not isinstance(value, list) or not value:
        ctx.fail("waypoints", value, f"wrong type: allowed a non-empty list of lists of "
                 f"{len(robot.arm_joint_names)} joint angles in rad")
    return tuple(_joint_vector(ctx, f"waypoints[{i}]", item, robot.arm_joint_names, robot)
                 for i, item in enumerate(value))


def _targets(ctx: _Context, raw: dict[str, Any], robot: RobotModel, start: dict[str, tuple[float, ...]]
             ) -> tuple[dict[str, ArmGoal], tuple[tuple[float, ...], ...]]:
    has_goal, has_waypoints = "goal" in raw, "waypoints" in raw
    if has_goal == has_waypoints:
        ctx.fail("goal", raw.get("goal", MISSING),
                 "allowed exactly one of a [goal] table or a waypoints list")
    if has_goal:
        return _goal(ctx, raw["goal"], robot, start), ()
    return {}, _waypoints(ctx, raw["waypoints"], robot)


def _scenario(raw: dict[str, Any], ctx: _Context, name: str, source: Path | None,
              overrides: tuple[str, ...]) -> Scenario:
    """Check a parsed TOML document and build the Scenario."""
    _table(ctx, "", raw, TOP_KEYS)
    description = raw.get("description", MISSING)
    if not isinstance(description, str):
        ctx.fail("description", description, "required: allowed a string (one line)")
    robot_name, urdf = _robot(ctx, raw.get("robot", "dual-arm"))
    default_base = "fixed" if robot_name in FIXED_ONLY_ROBOTS else "free-floating"
    base = _base(ctx, raw.get("base", default_base), robot_name)
    robot = _robot_model(ctx, robot_name, urdf, base == "free-floating")
    start = _start(ctx, raw.get("start", {}), robot)
    goal, waypoints = _targets(ctx, raw, robot, start)
    return Scenario(
        name=name, source=source, description=description, robot=robot_name, urdf=urdf, base=base,
        duration_s=_duration(ctx, raw.get("duration", DEFAULT_DURATION_S)),
        knots=_integer(ctx, "knots", raw.get("knots", DEFAULT_KNOTS), *KNOTS_RANGE),
        start=start, goal=goal, waypoints=waypoints,
        weights=_weights(ctx, raw.get("weights", {})), limits=_limits(ctx, raw.get("limits", {})),
        suspension_height_m=_rig(ctx, raw.get("rig", {}), robot), overrides=overrides)


# --- files and overrides ---------------------------------------------------------


def builtin_scenarios() -> dict[str, str]:
    """Built-in scenario name -> its one-line description."""
    result = {}
    for path in sorted(BUILTIN_DIR.glob("*.toml")):
        with path.open("rb") as stream:
            result[path.stem] = str(tomllib.load(stream).get("description", ""))
    return result


def _locate(name_or_path: str | Path) -> Path:
    text = str(name_or_path)
    builtin = BUILTIN_DIR / f"{text}.toml"
    if isinstance(name_or_path, str) and "/" not in text and builtin.is_file():
        return builtin
    path = Path(name_or_path)
    if not path.is_file():
        names = ", ".join(builtin_scenarios())
        raise ScenarioError(text, "<scenario>", text,
                            f"not a built-in scenario ({names}) nor an existing TOML file")
    return path


def _read_toml(path: Path) -> dict[str, Any]:
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as error:
        raise ScenarioError(str(path), "<toml>", None, f"cannot be read as UTF-8 text: {error}") from error
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        match = re.search(r"at line (\d+)", str(error))
        lines = text.splitlines()
        line = lines[int(match.group(1)) - 1] if match and int(match.group(1)) <= len(lines) else None
        raise ScenarioError(str(path), "<toml>", line, f"malformed TOML: {error}") from error


def _override_value(text: str) -> Any:
    """A TOML value, else the bare (stripped) string."""
    try:
        return tomllib.loads(f"value = {text}")["value"]
    except tomllib.TOMLDecodeError:
        return text.strip()


def _drop_exclusive(raw: dict[str, Any], parts: list[str]) -> None:
    """Remove the keys that an override of ``parts`` replaces (goal vs waypoints, joints vs position)."""
    if parts[0] == "goal":
        raw.pop("waypoints", None)
    if parts[0] == "waypoints":
        raw.pop("goal", None)
    arm_goal = raw.get("goal", {}).get(parts[1]) if parts[0] == "goal" and len(parts) == 3 else None
    if isinstance(arm_goal, dict) and parts[2] in GOAL_KEYS:
        for other in GOAL_KEYS:
            if other != parts[2]:
                arm_goal.pop(other, None)


def _apply_overrides(raw: dict[str, Any], overrides: Sequence[str]) -> tuple[dict[str, Any], tuple[str, ...]]:
    """A copy of ``raw`` with the ``KEY=VALUE`` overrides set; also the dotted keys set."""
    merged = copy.deepcopy(raw)
    keys = []
    for text in overrides:
        key, sep, value_text = text.partition("=")
        parts = [p.strip() for p in key.split(".")]
        if not sep or not all(parts):
            raise ScenarioError(OVERRIDE_FILE, key.strip() or "<override>", text,
                                "allowed KEY=VALUE with KEY a dotted path, e.g. limits.torque_scale=0.5")
        _drop_exclusive(merged, parts)
        table = merged
        for i, part in enumerate(parts[:-1]):
            node = table.setdefault(part, {})
            if not isinstance(node, dict):
                raise ScenarioError(OVERRIDE_FILE, ".".join(parts[: i + 1]), node,
                                    f"not a table, so {'.'.join(parts)} cannot be set")
            table = node
        table[parts[-1]] = _override_value(value_text)
        keys.append(".".join(parts))
    return merged, tuple(keys)


def load_scenario(name_or_path: str | Path = DEFAULT_SCENARIO, overrides: Sequence[str] = ()) -> Scenario:
    """Load and check a built-in scenario (by name) or a TOML file, with ``KEY=VALUE`` overrides.

    Raises ScenarioError for malformed TOML, unknown keys, wrong types or units,
    values out of range, arrays of the wrong length and joints outside their ranges.
    """
    path = _locate(name_or_path)
    raw, overridden = _apply_overrides(_read_toml(path), overrides)
    ctx = _Context(str(path), path.resolve().parent, overridden)
    return _scenario(raw, ctx, path.stem, path.resolve(), tuple(overrides))


# --- resolution ------------------------------------------------------------------


@dataclass(frozen=True)
class ResolvedTargets:
    """Start, goal and waypoints as full Pinocchio configurations (free-flyer base at identity).

    - start_q, goal_q: shape (nq,).
    - waypoints_q: the configurations (nq,) to pass through before the goal;
      with m of them, waypoint k (from 0) is at t = (k + 1)/(m + 1)·T.
    """

    start_q: np.ndarray
    goal_q: np.ndarray
    waypoints_q: tuple[np.ndarray, ...]


def _context_of(scenario: Scenario) -> _Context:
    file = str(scenario.source) if scenario.source is not None else scenario.name
    folder = scenario.source.parent if scenario.source is not None else Path.cwd()
    overridden = _apply_overrides({}, scenario.overrides)[1]
    return _Context(file, folder, overridden)


def _arm_reach(robot: RobotModel, arm: RobotArm, q: np.ndarray) -> tuple[str, np.ndarray, float]:
    """First joint of the arm, its position in W (m) at q, and the arm's length from it to the ee (m)."""
    model = robot.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    frame = model.frames[robot.frame_id(arm.ee_frame)]
    first = model.getJointId(arm.joint_names[0])
    chain = [j for j in model.supports[frame.parentJoint] if j > first]
    length = sum(np.linalg.norm(model.jointPlacements[j].translation) for j in chain)
    length += np.linalg.norm(frame.placement.translation)
    return arm.joint_names[0], data.oMi[first].translation.copy(), float(length)


def _solve_goal(ctx: _Context, robot: RobotModel, arm: RobotArm, goal: ArmGoal, q: np.ndarray) -> np.ndarray:
    """q with the arm at its goal: joints as given or the IK of the position target."""
    if goal.position_m is None:
        q = q.copy()
        q[[robot.model.joints[robot.model.getJointId(n)].idx_q for n in arm.joint_names]] = goal.joints_rad
        return q
    result = solve_position_ik(robot, arm.ee_frame, goal.position_m, q, arm.joint_names)
    if not result.success:
        joint, shoulder, reach = _arm_reach(robot, arm, q)
        distance = float(np.linalg.norm(np.array(goal.position_m) - shoulder))
        ctx.unreachable(f"goal.{arm.name}.position", list(goal.position_m),
                        f"unreachable: the IK leaves the end effector {result.residual_m:.4g} m from the "
                        f"target (allowed {POSITION_TOLERANCE_M:g} m); the target is {distance:.3f} m "
                        f"from {joint} at W ({shoulder[0]:.3f}, {shoulder[1]:.3f}, {shoulder[2]:.3f}) m, "
                        f"the arm reaches at most {reach:.3f} m from there within its joint ranges",
                        result.residual_m)
    return result.q


def _check_followable(ctx: _Context, scenario: Scenario, robot: RobotModel, q: np.ndarray,
                      keys: dict[str, tuple[str, object]]) -> None:
    """Raise UnreachableTargetError if a suspension arm cannot follow the gimbals at q.

    ``keys``: robot arm name -> (key, value) to blame for that arm.
    """
    gimbals = gimbal_positions(robot, robot.model.createData(), q)
    arm_of_frame = {g: arm.name for arm in robot_arms(robot) for g in arm.gimbal_frames}
    for i, suspension in enumerate(suspension_for(robot, scenario.rig_params())):
        try:
            suspension.inverse_kinematics(gimbals[2 * i: 2 * i + 2])
        except SuspensionReachError as error:
            key, value = keys[arm_of_frame[robot.gimbal_frames[2 * i]]]
            ctx.unreachable(key, value, f"the suspension arm cannot follow the gimbals: {error}")


def _goal_keys(scenario: Scenario) -> dict[str, tuple[str, object]]:
    """Robot arm name -> (key, value) of its goal, to blame for a suspension failure."""
    return {arm: ((f"goal.{arm}.position", list(goal.position_m)) if goal.position_m is not None
                  else (f"goal.{arm}.joints", list(goal.joints_rad or ())))
            for arm, goal in scenario.goal.items()}


def resolve_targets(scenario: Scenario, robot: RobotModel | None = None) -> ResolvedTargets:
    """Full configurations of the start, the goal (IK for position targets) and the waypoints.

    ``robot``: the scenario's model if already built (``scenario.robot_model()`` otherwise).
    Raises UnreachableTargetError for a position no IK reaches within
    POSITION_TOLERANCE_M and for a configuration whose gimbals a suspension arm
    cannot follow.
    """
    robot = scenario.robot_model() if robot is None else robot
    ctx = _context_of(scenario)
    arms = robot_arms(robot)
    if [a.name for a in arms] != list(scenario.start):
        ctx.fail("robot", scenario.robot, f"the model's arms {[a.name for a in arms]} differ from the "
                 f"scenario's {list(scenario.start)}")
    start_q = robot.configuration([x for arm in arms for x in scenario.start[arm.name]])
    _check_followable(ctx, scenario, robot, start_q,
                      {a.name: (f"start.{a.name}", list(scenario.start[a.name])) for a in arms})
    if scenario.waypoints:
        configurations = []
        for i, waypoint in enumerate(scenario.waypoints):
            q = robot.configuration(waypoint)
            blame = {a.name: (f"waypoints[{i}]", list(waypoint)) for a in arms}
            _check_followable(ctx, scenario, robot, q, blame)
            configurations.append(q)
        return ResolvedTargets(start_q, configurations[-1], tuple(configurations[:-1]))
    goal_q = start_q
    for arm in arms:
        goal_q = _solve_goal(ctx, robot, arm, scenario.goal[arm.name], goal_q)
    _check_followable(ctx, scenario, robot, goal_q, _goal_keys(scenario))
    return ResolvedTargets(start_q, goal_q, ())
