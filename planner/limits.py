"""The named limits of a plan, each declared once: the limits table.

A :class:`Limit` names a physical quantity (:class:`Quantity`), the unit, the
labels of its columns and how its bounds follow from the scenario, the robot and
the rig (:class:`~planner.setup.Setup`).  Every consumer reads :data:`LIMITS`:

- the OCP (:mod:`planner.ocp`) imposes each limit on the quantity's rows of its
  per-point kernel, at the knots for quantities of the path and its speed (order
  0 and 1) and at both ends of every interval for those of its acceleration (order 2),
  within :meth:`Limit.planning_bounds`;
- the retimer (:mod:`planner.retime`) turns order-1 limits into bounds on ``ṡ²``
  and order-2 limits into TOPP-RA's canonical rows ``a s̈ + b ṡ² + c``, and checks
  order-0 limits along the path;
- the verification (:mod:`planner.verify`) evaluates each quantity on the 1 ms grid
  of the simulations and the rig schedule;
- ``report.json`` speaks of them by name, unit and labels.

A limit lists the ``stages`` it applies to; a quantity that only a simulation can
observe (``ground_fidelity``: the ground replay against the space replay, per joint and
per end effector) is ``VERIFY`` only: the planner meets it with the rig's motor schedule
(:mod:`planner.compensation`), not with OCP rows.
"""

from __future__ import annotations

import enum
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from planner.setup import Setup

__all__ = ["COLLISION_QUANTITIES", "LIMITS", "TORQUE_ENVELOPE", "Limit", "Quantity", "Stage", "bound_scale", "limit",
           "limits_for", "rig_torque_bound", "speed_bound", "torque_bound"]


class Quantity(enum.Enum):
    """A physical quantity a limit bounds, and the order in which it depends on the timing
    of a path ``q(s)``: 0 on the path only, 1 on ``ṡ`` (``y = y'(s) ṡ``), 2 on ``s̈`` and
    ``ṡ²`` (``y = a(s) s̈ + b(s) ṡ² + c(s)``)."""

    ARM_POSITION = ("q_arm", 0)                 # arm joint angles, rad, (n,)
    ARM_SPEED = ("v_arm", 1)                    # arm joint rates, rad/s, (n,)
    ARM_TORQUE = ("tau", 2)                     # DD torques of the 0 g inverse dynamics, N·m, (n,)
    SUSPENSION_POSITION = ("sigma", 0)          # suspension joints (IK of the gimbals), rad|m, (4·ns,)
    SUSPENSION_SPEED = ("sigma_dot", 1)         # rad/s|m/s
    SUSPENSION_ACCELERATION = ("sigma_ddot", 2)  # rad/s²|m/s²
    SUSPENSION_EFFORT = ("suspension_force", 2)  # actuator torques|forces, N·m|N
    GIMBAL_HEIGHT = ("gimbal_z", 0)             # gimbal height in W, m, (nw,)
    WIRE_INCLINATION = ("inclination", 1)       # wire angle from the vertical, rad, (nw,)
    WIRE_TENSION = ("tension", 2)               # wire tension, N, (nw,)
    SELF_COLLISION = ("self_collision", 0)      # distance arm–arm, arm–base, m, (pairs,)
    WIRE_INTERFERENCE = ("wire_interference", 0)        # distance wire–link, m, (pairs,)
    SUSPENSION_COLLISION = ("suspension_collision", 0)  # distance beam–beam, beam–wire, m, (pairs,)
    RIG_TORQUE = ("tau_rig", 2)                 # DD torques the rig's motors apply (feed-forward), N·m, (n,)
    GROUND_JOINT_ERROR = ("ground_minus_space_q", 0)    # arm joints, ground run minus space run, rad, (n,)
    GROUND_EE_ERROR = ("ground_minus_space_ee", 0)      # end-effector distance, ground vs space, m, (n_ee,)

    @property
    def key(self) -> str:
        return str(self.value[0])

    @property
    def order(self) -> int:
        return int(self.value[1])


COLLISION_QUANTITIES = (Quantity.SELF_COLLISION, Quantity.WIRE_INTERFERENCE, Quantity.SUSPENSION_COLLISION)
"""The collision families' quantities; each one's key is its family's name in :mod:`dynamics.geometry`."""


class Stage(enum.Enum):
    """Where a limit is imposed or checked."""

    PLAN = "plan"        # OCP rows
    RETIME = "retime"    # TOPP-RA constraints and their certification
    VERIFY = "verify"    # the 1 ms check of the simulations


ALL_STAGES = frozenset(Stage)

Bounds = tuple[np.ndarray, np.ndarray]


@dataclass(frozen=True)
class Limit:
    """One named limit ``lower ≤ quantity ≤ upper``, column by column.

    - name, unit: as in report.json (``"dd_torque"``, ``"N·m"``).
    - quantity: what it bounds.
    - labels(setup): the column names (joints, suspension joints, wires).
    - bounds(setup): (lower, upper), each (columns,), in ``unit``; ±inf where unbounded.
    - planning(setup, lower, upper): the tighter bounds the OCP imposes at its knots and
      interval ends (margins for what its models leave out); default: the bounds.
    - stages: where it applies.
    """

    name: str
    unit: str
    quantity: Quantity
    labels: Callable[[Setup], list[str]]
    bounds: Callable[[Setup], Bounds]
    planning: Callable[[Setup, np.ndarray, np.ndarray], Bounds] | None = None
    stages: frozenset[Stage] = field(default=ALL_STAGES)
    tightens: Quantity | None = None
    """For a verification-only limit: the OCP quantity whose bound a miss of it tightens (column by
    column), e.g. the planned torque for the rig's motor torque; None: its own quantity if the OCP
    imposes it, else nothing."""

    def bounds_of(self, setup: Setup) -> Bounds:
        """(lower, upper) of ``setup`` as float arrays of the column count."""
        lower, upper = self.bounds(setup)
        count = len(self.labels(setup))
        return (np.broadcast_to(np.asarray(lower, dtype=float), (count,)).copy(),
                np.broadcast_to(np.asarray(upper, dtype=float), (count,)).copy())

    def planning_bounds(self, setup: Setup) -> Bounds:
        """The bounds the OCP imposes (see ``planning``)."""
        lower, upper = self.bounds_of(setup)
        return (lower, upper) if self.planning is None else self.planning(setup, lower, upper)


TORQUE_ENVELOPE = 0.98
"""Fraction of the torque bound the OCP imposes at its knots and interval ends, keeping 2 %
for the variation of the inverse dynamics between them (checked on the 1 ms grid)."""


def bound_scale(lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """The scale of bounds, per column, in their unit: half the range of a two-sided bound, the
    magnitude of a one-sided bound (1 where that is 0), which a limit's margins and misses are
    measured against (the screen, the certification)."""
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    one_sided = np.abs(np.where(np.isfinite(upper), upper, lower))
    return np.where(np.isfinite(lower) & np.isfinite(upper), (upper - lower) / 2,
                    np.where(one_sided > 0, one_sided, 1.0))


def torque_bound(setup: Setup) -> np.ndarray:
    """The DD torque each arm joint may use, N·m, (n,): its effort limit times
    ``limits.torque_scale``, less ``limits.gravity_margin_Nm`` kept for the rig's residual
    gravity torque (at least 1e-6 N·m)."""
    robot, limits = setup.robot, setup.scenario.limits
    effort = robot.model.effortLimit[robot.arm_v_indices]
    return np.maximum(effort * limits.torque_scale - limits.gravity_margin_Nm, 1e-6)


def speed_bound(setup: Setup) -> np.ndarray:
    """The speed each arm joint may reach, rad/s, (n,): its velocity limit times ``limits.speed_scale``."""
    robot = setup.robot
    return robot.model.velocityLimit[robot.arm_v_indices] * setup.scenario.limits.speed_scale


def _arm_joints(setup: Setup) -> list[str]:
    return list(setup.robot.arm_joint_names)


def _suspension_joints(setup: Setup) -> list[str]:
    return [name for arm in setup.arms for name in arm.joint_names]


def _wires(setup: Setup) -> list[str]:
    return list(setup.robot.gimbal_frames)


def _symmetric(values: Callable[[Setup], np.ndarray]) -> Callable[[Setup], Bounds]:
    def bounds(setup: Setup) -> Bounds:
        bound = np.asarray(values(setup), dtype=float)
        return -bound, bound
    return bounds


def _suspension(name: str) -> Callable[[Setup], np.ndarray]:
    def values(setup: Setup) -> np.ndarray:
        return np.tile(np.asarray(getattr(setup.rig.suspension_arm, name), dtype=float), len(setup.arms))
    return values


def _joint_positions(setup: Setup) -> Bounds:
    model, arm_q = setup.robot.model, setup.robot.arm_q_indices
    return model.lowerPositionLimit[arm_q], model.upperPositionLimit[arm_q]


def _suspension_range(setup: Setup) -> Bounds:
    return _suspension("lower")(setup), _suspension("upper")(setup)


def _gimbal_height(setup: Setup) -> Bounds:
    rig = setup.rig
    return np.array(-np.inf), np.array(rig.suspension_height_m - rig.gimbal_clearance_m)


def _inclination(setup: Setup) -> Bounds:
    return np.array(-np.inf), np.array(setup.scenario.limits.inclination_rad)


def _tension(setup: Setup) -> Bounds:
    wires = setup.rig.wires
    return np.array(wires.usable_min_N), np.array(wires.usable_max_N)


def rig_torque_bound(setup: Setup) -> np.ndarray:
    """The DD torque each arm joint may apply on the rig, N·m, (n,): its effort limit times
    ``limits.torque_scale``; the plan keeps ``limits.gravity_margin_Nm`` of it back for what the
    rig adds (the motor schedule's compensation of the rig's disturbance)."""
    robot = setup.robot
    return robot.model.effortLimit[robot.arm_v_indices] * setup.scenario.limits.torque_scale


def _end_effectors(setup: Setup) -> list[str]:
    return list(setup.robot.ee_frames)


def _joint_fidelity(setup: Setup) -> Bounds:
    bound = setup.scenario.limits.fidelity_rad
    return np.array(-bound), np.array(bound)


def _ee_fidelity(setup: Setup) -> Bounds:
    return np.array(-np.inf), np.array(setup.scenario.limits.fidelity_ee_m)


def _collision_pairs(family: str) -> Callable[[Setup], list[str]]:
    def labels(setup: Setup) -> list[str]:
        return setup.collision.labels(family)
    return labels


def _clearance(setup: Setup) -> Bounds:
    return np.array(setup.scenario.limits.clearance_m), np.array(np.inf)


COLLISION_PLANNING_MARGIN_M = 0.003
"""Distance in m the OCP adds to the clearance at its knots: for the smooth distances' excess
over the exact ones near the clearance (under 0.4 mm at 5-10 cm) and part of the dip of a
distance between two knots; what is left of the dip the 1 ms check finds and the
certification tightens (:mod:`planner.certification`)."""


def _clearance_planning(setup: Setup, lower: np.ndarray, upper: np.ndarray) -> Bounds:
    return lower + COLLISION_PLANNING_MARGIN_M, upper


def _torque_planning(setup: Setup, lower: np.ndarray, upper: np.ndarray) -> Bounds:
    return TORQUE_ENVELOPE * lower, TORQUE_ENVELOPE * upper


def _tension_planning(setup: Setup, lower: np.ndarray, upper: np.ndarray) -> Bounds:
    """Symmetric about the nominal tensions, less each wire's residual pulley friction (its
    ``[rig.per_wire]`` value where it has one) that the planner's ripple model (pay-out
    acceleration × effective mass × overshoot) leaves out."""
    nominal = setup.nominal_tensions_N
    friction = np.asarray(setup.rig_values.loops.residual_friction_N, dtype=float)
    room = np.minimum(upper - nominal, nominal - lower) - friction
    return nominal - room, nominal + room


LIMITS: tuple[Limit, ...] = (
    Limit("dd_torque", "N·m", Quantity.ARM_TORQUE, _arm_joints, _symmetric(torque_bound), _torque_planning),
    Limit("joint_speed", "rad/s", Quantity.ARM_SPEED, _arm_joints, _symmetric(speed_bound)),
    Limit("joint_position", "rad", Quantity.ARM_POSITION, _arm_joints, _joint_positions),
    Limit("suspension_range", "rad|m", Quantity.SUSPENSION_POSITION, _suspension_joints, _suspension_range),
    Limit("suspension_speed", "rad/s|m/s", Quantity.SUSPENSION_SPEED, _suspension_joints,
          _symmetric(_suspension("speed_limits"))),
    Limit("suspension_acceleration", "rad/s²|m/s²", Quantity.SUSPENSION_ACCELERATION, _suspension_joints,
          _symmetric(_suspension("acceleration_limits"))),
    Limit("suspension_force", "N·m|N", Quantity.SUSPENSION_EFFORT, _suspension_joints,
          _symmetric(_suspension("force_limits"))),
    Limit("gimbal_below_suspension", "m", Quantity.GIMBAL_HEIGHT, _wires, _gimbal_height),
    Limit("wire_inclination", "rad", Quantity.WIRE_INCLINATION, _wires, _inclination),
    Limit("wire_tension", "N", Quantity.WIRE_TENSION, _wires, _tension, _tension_planning),
    Limit("self_collision", "m", Quantity.SELF_COLLISION, _collision_pairs("self_collision"), _clearance,
          _clearance_planning),
    Limit("wire_interference", "m", Quantity.WIRE_INTERFERENCE, _collision_pairs("wire_interference"), _clearance,
          _clearance_planning),
    Limit("suspension_collision", "m", Quantity.SUSPENSION_COLLISION, _collision_pairs("suspension_collision"),
          _clearance, _clearance_planning),
    Limit("dd_torque_rig", "N·m", Quantity.RIG_TORQUE, _arm_joints, _symmetric(rig_torque_bound),
          stages=frozenset({Stage.VERIFY}), tightens=Quantity.ARM_TORQUE),
    Limit("ground_fidelity", "rad", Quantity.GROUND_JOINT_ERROR, _arm_joints, _joint_fidelity,
          stages=frozenset({Stage.VERIFY})),
    Limit("ground_fidelity_ee", "m", Quantity.GROUND_EE_ERROR, _end_effectors, _ee_fidelity,
          stages=frozenset({Stage.VERIFY})),
)
"""Every named limit, in report order."""


def limits_for(stage: Stage, setup: Setup | None = None) -> tuple[Limit, ...]:
    """The limits that apply at ``stage``, in table order (read at call time, so a limit
    added to :data:`LIMITS` reaches every consumer); with ``setup``, only those with columns
    there (a robot without collision pairs of a family has no such limit)."""
    return tuple(entry for entry in LIMITS
                 if stage in entry.stages and (setup is None or len(entry.labels(setup)) > 0))


def limit(name: str) -> Limit:
    """The limit called ``name``; raises KeyError listing the names."""
    for entry in LIMITS:
        if entry.name == name:
            return entry
    raise KeyError(f"no limit {name!r}; limits: {', '.join(entry.name for entry in LIMITS)}")
