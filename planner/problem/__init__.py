"""What to plan: scenarios, loaded from TOML, checked before anything is solved.

A scenario names the robot, the base mode, the duration and the knots of the
optimal-control problem, the start and goal of each arm, the cost weights, the
rig limits and the suspension height.  The file format (units are in the key
names where they are not SI-obvious)::

    description = "Both arms reach forward; free-floating base."   # required, one line
    robot = "dual-arm"       # "dual-arm" | "single-arm" | "two-link" | path of a URDF file
    base = "free-floating"   # "free-floating" | "fixed" (single-arm, two-link: "fixed" only)
    duration = 4.0           # s, in (0, 120], at least knots × 10 ms, whole 10 ms rig periods; or "min"
    knots = "auto"           # OCP intervals, integer in [4, 400]; or "auto": the coarsest grid of
                             # KNOT_CANDIDATES whose plan certifies on the 1 ms grid
    [start]                  # rad per arm ("left", "right"; "arm" for two-link); omitted: zeros
    [goal.left]              # per arm one of: joints = [...] (rad), position = [x, y, z] (m, W)
    waypoints = [[...]]      # instead of [goal]: at most `knots` full arm-joint vectors (rad), the last is the goal
                             # ("auto": at most the finest candidate that fits the duration)
    [weights]                # effort, base_attitude, smoothness, all in [0, 1e6]
    [limits]                 # torque_scale, speed_scale, gravity_margin_Nm, inclination_rad,
                             # tension_margin_N
    [rig]                    # suspension_height_m; the tension servos: pulley_friction_N,
                             # friction_compensation, friction_velocity_m_s, effective_mass_kg, sensor_bias_N
    [rig.uncertainty]        # friction_rel, pulley_inertia_rel, tension_bias_N, servo_bandwidth_rel
    [rig.per_wire."left/gimbal_J3"]   # per wire (its gimbal frame): the tension-servo keys of [rig]
                             # in which that wire differs (e.g. sensor_bias_N = 0.3)

Defaults: ``robot = "dual-arm"``; ``base = "free-floating"`` for the dual-arm
robot and URDF files, ``"fixed"`` for the others; ``duration = 4.0``;
``knots = "auto"``; an arm omitted from ``[goal]`` holds its start joints; the
weights and limits of :class:`Weights` and :class:`Limits`; the suspension
height of :class:`dynamics.params.RigParams`.

Overrides (``--set KEY=VALUE``) replace a dotted key of bare TOML keys before
validation; VALUE is read as a TOML value, else as a bare string.  Setting
``goal.ARM.position`` drops that arm's ``joints`` (and the reverse); setting any
``goal`` key drops ``waypoints`` (and the reverse).

:func:`load_scenario` checks keys, types, units, ranges, array lengths, joint
ranges and the robot's model; :func:`scenario_from_resolved` checks the same of
the resolved scenario a run's ``report.json`` keeps; :func:`resolve_targets`
solves the IK of position targets and checks that the suspension arms can follow
the gimbals at the start, the goal and every waypoint.  All raise
:class:`planner.errors.ScenarioError` naming the file (``"--set"`` for an
overridden key), the key, the value and what is allowed.

Modules: :mod:`~planner.problem.scenario` (the dataclasses),
:mod:`~planner.problem.validate` (typed readers), :mod:`~planner.problem.robots`
(the robot and its model's checks), :mod:`~planner.problem.timing` (durations the
time grids allow), :mod:`~planner.problem.schema` (the sections),
:mod:`~planner.problem.read` (files, overrides, resolved scenarios),
:mod:`~planner.problem.targets` (IK and followability).
"""

from planner.problem.read import BUILTIN_DIR, DEFAULT_SCENARIO, builtin_scenarios, load_scenario, scenario_from_resolved
from planner.problem.robots import RIG_EXTENT_M, highest_gimbal_m
from planner.problem.scenario import (
    AUTO_KNOTS,
    BASE_MODES,
    BUILTIN_ROBOTS,
    FIXED_ONLY_ROBOTS,
    MINIMUM_TIME,
    TWO_LINK_ARM,
    ArmGoal,
    Limits,
    RigUncertainty,
    RobotArm,
    Scenario,
    Weights,
    robot_arms,
)
from planner.problem.schema import (
    DEFAULT_DURATION_S,
    DEFAULT_KNOTS,
    GOAL_KEYS,
    KNOTS_RANGE,
    LIMIT_RANGES,
    MAX_WEIGHT,
    RIG_KEYS,
    TENSION_LOOP_RANGES,
    TOP_KEYS,
)
from planner.problem.targets import ResolvedTargets, check_clear, refuse_guess_path, resolve_targets
from planner.problem.timing import FINE_STEP_S, KNOT_CANDIDATES, MAX_DURATION_S, knot_candidates, least_duration_s

__all__ = [
    "AUTO_KNOTS", "BASE_MODES", "BUILTIN_DIR", "BUILTIN_ROBOTS", "DEFAULT_DURATION_S", "DEFAULT_KNOTS",
    "DEFAULT_SCENARIO", "FINE_STEP_S", "FIXED_ONLY_ROBOTS", "GOAL_KEYS", "KNOTS_RANGE", "KNOT_CANDIDATES",
    "LIMIT_RANGES", "MAX_DURATION_S", "MAX_WEIGHT", "MINIMUM_TIME", "RIG_EXTENT_M", "RIG_KEYS", "TENSION_LOOP_RANGES",
    "TOP_KEYS", "TWO_LINK_ARM", "ArmGoal", "Limits", "ResolvedTargets", "RigUncertainty", "RobotArm", "Scenario",
    "Weights", "builtin_scenarios", "highest_gimbal_m", "knot_candidates", "least_duration_s", "load_scenario",
    "check_clear", "refuse_guess_path", "resolve_targets", "robot_arms", "scenario_from_resolved",
]
