"""The grid chooses itself: the coarsest number of knots whose plan certifies on the 1 ms grid.

:func:`auto_knots` builds and solves the scenario's OCP for growing numbers of knots
(:data:`CANDIDATES`, from the fewest the scenario allows) and keeps the first plan that
certifies on the 1 ms grid (:func:`check_on_fine_grid`):

- every planning limit at its verification bound (:meth:`planner.limits.Limit.bounds_of`)
  on the 1 ms grid: the torques held over each step (the 0 g inverse dynamics at its
  middle), the arm joints and rates of the plan and of its open-loop space replay, and the
  rig schedule (suspension joints, rates, accelerations, efforts, gimbal heights, the
  predicted tensions and inclinations);
- end accuracy: the space replay of those torques ends within ``end_tolerance_m`` of every
  end-effector target and ``end_tolerance_rad`` of every joint target.

A scenario with ``knots = "auto"`` (the default) is planned this way by ``spacebed plan`` and
by sweeps; that it allows a candidate (:func:`planner.problem.knot_candidates`) is checked when
it loads.  A grid whose solve fails or misses counts as not certified and the next is tried.
The verification by simulation on the rig (:mod:`planner.verify`) and the certification rounds
(:mod:`planner.certification`) follow as for a given grid.  The grid is uniform; where the
coarsest passing grid is too fine in one place only, it is finer everywhere.

Build and solve are cheap per grid: the compiled kernels are shared by every grid of one
set-up (:func:`planner.ocp.kernels.point_kernels`) and nothing is compiled per problem.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np
import pinocchio as pin

from dynamics.collision import CollisionScene
from dynamics.errors import SuspensionReachError
from dynamics.simulate import TorqueSeries, simulate_space
from planner.limits import COLLISION_QUANTITIES, Quantity, Stage, limits_for
from planner.ocp import OCP
from planner.pipeline import build_ocp, goal_of, ocp_settings
from planner.plan import LimitReport, Plan, worst_of
from planner.problem import KNOT_CANDIDATES, knot_candidates
from planner.rig import plan_rig_schedule
from planner.setup import Setup, fine_times
from planner.trajectory import sample_plan

__all__ = ["CANDIDATES", "GridCheck", "KnotsChoice", "auto_knots", "check_on_fine_grid"]

CANDIDATES = KNOT_CANDIDATES
"""Numbers of knots tried, in this order (each about 1.25 times the last)."""

END_FRACTION = 0.1
"""Default end tolerances: this fraction of the scenario's fidelity limits (end effector, m;
joints, rad), so that the ground run's check against the space run keeps most of its room."""


@dataclass(frozen=True)
class GridCheck:
    """One grid's certificate on the 1 ms grid: ``limits`` (every planning limit at its
    verification bound), ``end_error_m`` / ``end_error_rad`` (the space replay's largest final
    distance to an end-effector target, m, and to a joint target, rad), ``ok`` and why not."""

    knots: int
    ok: bool
    limits: tuple[LimitReport, ...]
    end_error_m: float
    end_error_rad: float
    message: str
    plan_status: str
    elapsed_s: float = 0.0
    """Build, solve and check, s."""

    def to_dict(self) -> dict[str, object]:
        return {"knots": self.knots, "certified": self.ok, "message": self.message, "plan": self.plan_status,
                "end_error_m": self.end_error_m, "end_error_rad": self.end_error_rad, "elapsed_s": self.elapsed_s}


@dataclass(frozen=True)
class KnotsChoice:
    """The chosen grid: its built ``ocp`` and ``plan`` (the last one tried where none
    certified, ``ok`` False), and every grid's check in the order tried."""

    knots: int
    ocp: OCP
    plan: Plan
    checks: tuple[GridCheck, ...]
    end_tolerance_m: float
    end_tolerance_rad: float

    @property
    def ok(self) -> bool:
        return bool(self.checks) and self.checks[-1].ok

    def to_dict(self) -> dict[str, object]:
        """For report.json: the grid chosen, the tolerances and every grid tried."""
        return {"knots": self.knots, "certified": self.ok, "end_tolerance_m": self.end_tolerance_m,
                "end_tolerance_rad": self.end_tolerance_rad, "tried": [check.to_dict() for check in self.checks]}


def _fine_values(setup: Setup, plan: Plan) -> tuple[dict[Quantity, np.ndarray], float, float]:
    """Every planning quantity on the 1 ms grid (values (samples, columns); the collision families'
    exact distances along the plan with its rig schedule's suspension arms) and the space
    replay's end errors (m, rad).  Raises SuspensionReachError where the rig cannot follow."""
    robot = setup.robot
    arm_q, arm_v = robot.arm_q_indices, robot.arm_v_indices
    t = fine_times(plan)
    planned = sample_plan(plan, robot, t)
    held = sample_plan(plan, robot, t[:-1] + 0.5 * np.diff(t))
    space = simulate_space(robot, TorqueSeries(t[:-1], held.tau, "zoh"), (0.0, float(t[-1])), planned.q[0],
                           planned.v[0], dt=float(t[1] - t[0]))
    schedule = plan_rig_schedule(setup, plan)
    values = {
        Quantity.ARM_TORQUE: held.tau,
        Quantity.ARM_POSITION: np.vstack([planned.q[:, arm_q], space.q[:, arm_q]]),
        Quantity.ARM_SPEED: np.vstack([planned.v[:, arm_v], space.v[:, arm_v]]),
        Quantity.SUSPENSION_POSITION: schedule.suspension_q, Quantity.SUSPENSION_SPEED: schedule.suspension_v,
        Quantity.SUSPENSION_ACCELERATION: schedule.suspension_a, Quantity.SUSPENSION_EFFORT: schedule.suspension_force,
        Quantity.GIMBAL_HEIGHT: schedule.gimbal_xyz[:, :, 2], Quantity.WIRE_INCLINATION: schedule.wire_inclination,
        Quantity.WIRE_TENSION: schedule.wire_tension}
    if any(entry.quantity in COLLISION_QUANTITIES for entry in limits_for(Stage.PLAN, setup)):
        distances = CollisionScene(robot, setup.arms, setup.rig, setup.collision).distances(planned.q,
                                                                                            schedule.suspension_q)
        values.update({quantity: distances[quantity.key][0] for quantity in COLLISION_QUANTITIES})
    goal = goal_of(setup, plan.a_arm.shape[0])
    model, data = robot.model, robot.model.createData()
    pin.framesForwardKinematics(model, data, space.q[-1])
    end_m = max((float(np.linalg.norm(data.oMf[robot.frame_id(frame)].translation - target))
                 for frame, target in goal.positions.items()), default=0.0)
    end_rad = max((abs(float(space.q[-1, arm_q[index]]) - value) for index, value in goal.joints.items()),
                  default=0.0)
    if not space.ok:
        end_m = end_rad = float("inf")
    return values, end_m, end_rad


def check_on_fine_grid(setup: Setup, plan: Plan, end_tolerance_m: float, end_tolerance_rad: float) -> GridCheck:
    """Certify ``plan`` on the 1 ms grid (see the module docstring)."""
    knots, status = int(plan.a_arm.shape[0]), plan.status.value
    nan = float("nan")
    if not plan.feasible:
        return GridCheck(knots, False, (), nan, nan, f"plan {status}: {plan.message}", status)
    try:
        values, end_m, end_rad = _fine_values(setup, plan)
    except SuspensionReachError as error:
        return GridCheck(knots, False, (), nan, nan, f"rig schedule: {error}", status)
    reports = []
    for entry in limits_for(Stage.PLAN, setup):
        lower, upper = entry.bounds_of(setup)
        reports.append(worst_of(entry.name, entry.unit, values[entry.quantity], lower, upper, entry.labels(setup)))
    problems = [report.describe() for report in reports if not report.ok]
    if end_m > end_tolerance_m:
        problems.append(f"end effector {end_m:.3g} m from its target (tolerance {end_tolerance_m:.3g} m)")
    if end_rad > end_tolerance_rad:
        problems.append(f"joint {end_rad:.3g} rad from its target (tolerance {end_tolerance_rad:.3g} rad)")
    return GridCheck(knots, not problems, tuple(reports), end_m, end_rad,
                     "; ".join(problems) or "every planning limit and the end accuracy hold on the 1 ms grid", status)


def _candidates(setup: Setup, candidates: tuple[int, ...]) -> list[int]:
    """The candidates the scenario allows: at least one knot interval per waypoint and one more, and
    (for a fixed duration) at least one rig period per knot interval."""
    targets = len(setup.targets.waypoints_q) + 1
    return list(knot_candidates(targets, setup.scenario.duration_s, setup.rig.sample_period_s, candidates))


def auto_knots(setup: Setup, candidates: tuple[int, ...] = CANDIDATES, end_tolerance_m: float | None = None,
               end_tolerance_rad: float | None = None) -> KnotsChoice:
    """The coarsest grid of ``candidates`` whose plan certifies on the 1 ms grid, with its OCP and
    plan; the tolerances default to :data:`END_FRACTION` of the scenario's fidelity limits.
    Raises ValueError where the scenario allows none of the candidates."""
    limits = setup.scenario.limits
    tol_m = END_FRACTION * limits.fidelity_ee_m if end_tolerance_m is None else end_tolerance_m
    tol_rad = END_FRACTION * limits.fidelity_rad if end_tolerance_rad is None else end_tolerance_rad
    allowed = _candidates(setup, candidates)
    if not allowed:
        raise ValueError(f"knots = 'auto': none of the candidates {candidates} fits scenario {setup.scenario.name}")
    checks: list[GridCheck] = []
    for knots in allowed:
        started = time.perf_counter()
        ocp = build_ocp(setup, ocp_settings(setup.scenario, knots))
        plan = ocp.solve()
        check = check_on_fine_grid(setup, plan, tol_m, tol_rad)
        checks.append(replace(check, elapsed_s=time.perf_counter() - started))
        if check.ok:
            break
    return KnotsChoice(knots=knots, ocp=ocp, plan=plan, checks=tuple(checks), end_tolerance_m=tol_m,
                       end_tolerance_rad=tol_rad)
