"""The scenario model: what to plan, every default filled in, as frozen dataclasses.

:class:`Scenario` is the checked content of a scenario file (see
:mod:`planner.problem` for the format); :meth:`Scenario.to_dict` writes it back
in the file's schema for ``report.json``.  :func:`robot_arms` names the arms of
a robot model the way a scenario does (``"left"``, ``"right"``, ``"arm"``).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Literal

from dynamics.params import RigParams, TensionLoopParams, WireParams, kgf_to_newton
from dynamics.robot import RobotModel, fixed_base_robot, load_urdf, single_arm, space_robot, two_link_arm

BUILTIN_ROBOTS = ("dual-arm", "single-arm", "two-link")
BASE_MODES = ("free-floating", "fixed")
FIXED_ONLY_ROBOTS = ("single-arm", "two-link")
TWO_LINK_ARM = "arm"
"""Arm name of a robot whose end-effector frame has no arm prefix (the 2-link arm)."""

TENSION_LOOP_KEYS = ("pulley_friction_N", "friction_compensation", "friction_velocity_m_s", "effective_mass_kg",
                     "sensor_bias_N")
"""The tension servos' values a scenario's ``[rig]`` may set, and each wire's table of ``[rig.per_wire]``."""

MINIMUM_TIME = "min"
"""The ``duration`` of a minimum-time scenario."""

AUTO_KNOTS: Literal["auto"] = "auto"
"""The ``knots`` of a scenario whose grid chooses itself (:func:`planner.knots.auto_knots`)."""


@dataclass(frozen=True)
class ArmGoal:
    """Goal of one arm: exactly one of joint angles (rad) or an end-effector position (m, in W)."""

    joints_rad: tuple[float, ...] | None = None
    position_m: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class Weights:
    """Cost weights (dimensionless, in [0, 1e6]).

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
    - gravity_margin_Nm: torque in N·m kept back for the residual gravity torque on the rig;
      a scenario that sets it keeps it below the smallest DD torque limit × torque_scale.
    - inclination_rad: wire verticality limit in rad, in (0, 0.1].
    - tension_margin_N: taut margin in N from both ends of the tension sensor range.
    - fidelity_rad: largest arm-joint difference in rad of the ground replay from the space
      replay (``ground_fidelity``); the paper's experiment differed from its simulation by 0.06 rad.
    - fidelity_ee_m: largest end-effector distance in m of the ground replay from the space replay.
    - clearance_m: least distance in m between any two bodies of a collision family (arms, base,
      wires, suspension arms).
    """

    torque_scale: float = 1.0
    speed_scale: float = 1.0
    gravity_margin_Nm: float = 0.5
    inclination_rad: float = 0.005
    tension_margin_N: float = kgf_to_newton(0.5)
    fidelity_rad: float = 0.006
    fidelity_ee_m: float = 0.001
    clearance_m: float = RigParams().clearance_m


@dataclass(frozen=True)
class RigUncertainty:
    """How far the real rig may be from its model (``[rig.uncertainty]``): the verification
    replays the rig's motor schedule on the rig at every vertex of these ranges (every parameter
    with a range at one of its ends, all together: :func:`planner.uncertainty.rig_corners`).

    - friction_rel: relative range of the pulleys' residual friction (0.2: ±20 %).
    - pulley_inertia_rel: relative range of the pulleys' effective mass.
    - tension_bias_N: range of each tension sensor's bias in N (±; 0.15 N ≈ 0.1 % of the range).
    - servo_bandwidth_rel: relative range of the suspension servos' bandwidth.
    """

    friction_rel: float = 0.2
    pulley_inertia_rel: float = 0.2
    tension_bias_N: float = 0.15
    servo_bandwidth_rel: float = 0.2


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


def build_robot(robot: str, urdf: Path | None, floating: bool) -> RobotModel:
    """A fresh model of a built-in robot name, or of the URDF file ``urdf`` if given."""
    if urdf is not None:
        return load_urdf(urdf, floating=floating)
    if robot == "dual-arm":
        return space_robot() if floating else fixed_base_robot()
    if robot == "single-arm":
        return single_arm()
    return two_link_arm()


@dataclass(frozen=True)
class Scenario:
    """A checked scenario with every default filled in.

    - name: the TOML file's stem; source: the file, or None if built in code.
    - robot: "dual-arm", "single-arm", "two-link" or the URDF path as written;
      urdf: the resolved URDF file, or None for a built-in robot.
    - base: "free-floating" or "fixed".
    - duration_s: manoeuvre duration in s (at least knots rig periods, whole 1 ms steps);
      None for minimum time.
    - knots: OCP intervals, or "auto" (:data:`AUTO_KNOTS`: the coarsest grid whose plan certifies
      on the 1 ms grid, :func:`planner.knots.auto_knots`).
    - start: arm name -> joint angles in rad (every arm).
    - goal: arm name -> ArmGoal (every arm; empty when waypoints are given).
    - waypoints: full arm-joint vectors in rad (robot.arm_joint_names order),
      evenly spaced in time, the last one the goal; empty when a goal is given.
    - weights, limits: see their classes; suspension_height_m: H_s in m.
    - rig_uncertainty: the rig's declared uncertainty (:class:`RigUncertainty`).
    - tension_loop: the tension servos' model (``[rig]`` pulley friction, its compensation and
      smoothing speed, effective mass, sensor bias; e.g. as ``spacebed identify`` fitted them).
    - wire_loops: wire (gimbal frame) -> the tension-servo keys (:data:`TENSION_LOOP_KEYS`) in which
      that wire's servo differs from ``tension_loop`` (``[rig.per_wire]``; units as in ``[rig]``).
    - overrides: the ``KEY=VALUE`` overrides applied, in order.
    """

    name: str
    source: Path | None
    description: str
    robot: str
    urdf: Path | None
    base: str
    duration_s: float | None
    knots: int | Literal["auto"]
    start: dict[str, tuple[float, ...]]
    goal: dict[str, ArmGoal]
    waypoints: tuple[tuple[float, ...], ...]
    weights: Weights = field(default_factory=Weights)
    limits: Limits = field(default_factory=Limits)
    suspension_height_m: float = RigParams().suspension_height_m
    rig_uncertainty: RigUncertainty = field(default_factory=RigUncertainty)
    tension_loop: TensionLoopParams = field(default_factory=TensionLoopParams)
    wire_loops: dict[str, dict[str, float]] = field(default_factory=dict)
    overrides: tuple[str, ...] = ()

    @property
    def minimum_time(self) -> bool:
        """True if the duration is to be minimised ("min")."""
        return self.duration_s is None

    @property
    def chooses_knots(self) -> bool:
        """True if the grid chooses itself (``knots = "auto"``)."""
        return self.knots == AUTO_KNOTS

    @property
    def floating(self) -> bool:
        """True if the base is free-floating (a free-flyer root joint)."""
        return self.base == "free-floating"

    def robot_model(self) -> RobotModel:
        """A fresh Pinocchio model of the scenario's robot (free-flyer if free-floating)."""
        return build_robot(self.robot, self.urdf, self.floating)

    def rig_params(self) -> RigParams:
        """The default rig with the scenario's suspension height, tension margin and ``[rig]`` tension
        servo (each wire's own: :attr:`planner.setup.Setup.rig_values`)."""
        return RigParams(suspension_height_m=self.suspension_height_m, tension_loop=self.tension_loop,
                         wires=WireParams(taut_margin_N=self.limits.tension_margin_N))

    def to_dict(self) -> dict[str, Any]:
        """The scenario in the TOML schema, every default filled in, JSON-serialisable,
        plus ``name``, ``source`` and ``overrides`` (read back by
        :func:`planner.problem.scenario_from_resolved`)."""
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
        content["rig"] = {"suspension_height_m": self.suspension_height_m,
                          **{name: getattr(self.tension_loop, name) for name in TENSION_LOOP_KEYS},
                          "per_wire": {wire: {name: keys[name] for name in TENSION_LOOP_KEYS if name in keys}
                                       for wire, keys in self.wire_loops.items()},
                          "uncertainty": {f.name: getattr(self.rig_uncertainty, f.name)
                                          for f in fields(RigUncertainty)}}
        return content


def _goal_dict(goal: ArmGoal) -> dict[str, list[float]]:
    if goal.position_m is not None:
        return {"position": list(goal.position_m)}
    return {"joints": list(goal.joints_rad or ())}
