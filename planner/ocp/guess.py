"""The OCP's initial guess: a minimum-jerk arm motion towards a goal posture clear of every collision.

The guess heads for the goal posture of the targets' IK (:func:`planner.problem.resolve_targets`),
which knows nothing of collisions: ``dual-arm-cross``'s puts the suspension beams across each
other.  An interior-point solver started where non-convex distance rows are violated must first
restore their feasibility, and fatrop's restoration phase was seen not to return from there
(dual-arm-cross: over 10 minutes; IPOPT: 400 iterations, 35 s, still infeasible), while from a
clear posture fatrop plans it in 22 iterations (0.4 s).  So where the IK goal breaks a collision
limit, the guess heads instead for the posture nearest to it in joint space that meets the same
end-effector positions and joint goals, the joint ranges, and every smooth distance of the
collision kernel above its planning bound plus :data:`GUESS_EXTRA_CLEARANCE_M`: IPOPT with a
limited-memory Hessian on the collision kernel's compiled distances and the twin's forward
kinematics, from the start posture (clear, where the IK goal may sit inside crossing capsules whose
smooth distance is flat), with an elastic slack on the distance rows so that it never declares the
problem infeasible (dual-arm-cross: 21 iterations, a few hundredths of a second).  Where no clear
posture is found the IK goal stays: the solve then starts infeasible and :class:`planner.ocp.OCP`
uses IPOPT, which returns.

The guess must also be a point where every row has a value: the suspension arms' closed-form IK
has none where a gimbal passes inside a suspension joint's offset circle, and a guess through such
a posture made every solve stop at its start (IPOPT: Invalid_Number_Detected) with NaN limits.  So
the goal posture returned is one whose joint-space segment from the start keeps every row kernel
finite (checked at :data:`PATH_SAMPLES` points), the clear goal first, then the IK goal; where
neither is, the goal is refused (exit 2, naming it and the suspension arm that cannot follow; a
guess holding the start instead was seen to keep the solver going for minutes).  The clear goal's
own IPOPT rejects trial steps into such postures (their NaN is expected there, so CasADi's
evaluation warnings are off).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from planner.ocp.bounds import Bounds, kernel_bounds
from planner.ocp.kernels import PointKernels
from planner.ocp.layout import Layout
from planner.ocp.settings import Goal
from planner.problem import refuse_guess_path
from planner.setup import Setup

__all__ = ["GUESS_EXTRA_CLEARANCE_M", "PATH_SAMPLES", "clear_goal", "minimum_jerk", "undefined_along"]

GUESS_EXTRA_CLEARANCE_M = 0.01
"""Distance in m the clear goal keeps beyond the OCP's planning bound on every collision pair, so
that the guess starts strictly inside the clearance."""

_SLACK_WEIGHT_PER_M = 1e3
"""Weight of the slack (per m) of the distance rows in the clear goal's objective (rad² per m):
a millimetre of missing clearance costs as much as a 1 rad² change of posture."""

_POSITION_TOLERANCE_M = 1e-6
"""End-effector position error in m the clear goal may keep."""

PATH_SAMPLES = 201
"""Evenly spaced points of the segment start → goal posture at which the row kernels must be finite."""


def minimum_jerk(layout: Layout, start_q: np.ndarray, goal_q: np.ndarray, arm_q: np.ndarray,
                 duration_s: float) -> np.ndarray:
    """The decision vector of a minimum-jerk arm motion from ``start_q`` to ``goal_q`` (nq,) over
    ``duration_s``, the base held."""
    N = layout.knots
    tau = np.linspace(0.0, 1.0, N + 1)
    shape = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    rate = (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / duration_s
    delta = goal_q[arm_q] - start_q[arm_q]
    Q = np.tile(start_q, (N + 1, 1))
    Q[:, arm_q] += shape[:, None] * delta[None, :]
    V = rate[:, None] * delta[None, :]
    A = np.diff(V, axis=0) / (duration_s / N)
    return layout.pack(Q, V, A, duration_s)


def undefined_along(setup: Setup, kernels: PointKernels, goal_q: np.ndarray) -> float | None:
    """The share of the way (0..1) of the first of :data:`PATH_SAMPLES` points of the joint-space
    segment from the start posture to ``goal_q`` (nq,), at rest, where a row kernel is not finite
    (the postures a minimum-jerk guess towards ``goal_q`` passes through); None where all are."""
    start = np.asarray(setup.targets.start_q, dtype=float)
    share = np.linspace(0.0, 1.0, PATH_SAMPLES)
    n = len(setup.robot.arm_joint_names)
    points = np.hstack([start + share[:, None] * (np.asarray(goal_q, dtype=float) - start),
                        np.zeros((PATH_SAMPLES, 2 * n))])
    finite = np.ones(PATH_SAMPLES, dtype=bool)
    for kernel in kernels.row_kernels:
        finite &= np.all(np.isfinite(np.asarray(kernel.value.map(PATH_SAMPLES)(points.T, kernels.parameters))), axis=0)
    return None if finite.all() else float(share[np.argmin(finite)])


def clear_goal(setup: Setup, kernels: PointKernels, goal: Goal, goal_q: np.ndarray, bounds: Bounds) -> np.ndarray:
    """The posture (nq,) the guess heads for: ``goal_q`` where it meets the collision limits
    ``bounds`` impose on the collision kernel's rows, else the nearest arm posture that does (see
    the module), else ``goal_q``; of those the first whose segment from the start has finite rows
    (:func:`undefined_along`).  Where neither has, raises UnreachableTargetError naming the goal
    (:func:`planner.problem.refuse_guess_path`)."""
    clear = _clear_posture(setup, kernels, goal, goal_q, bounds)
    if clear is not goal_q and undefined_along(setup, kernels, clear) is None:
        return clear
    share = undefined_along(setup, kernels, goal_q)     # the IK goal's own segment, checked once
    if share is None:
        return goal_q
    start = np.asarray(setup.targets.start_q, dtype=float)
    refuse_guess_path(setup.scenario, setup.robot, setup.arms, start + share * (goal_q - start), share)


def _clear_posture(setup: Setup, kernels: PointKernels, goal: Goal, goal_q: np.ndarray, bounds: Bounds
                   ) -> np.ndarray:
    """``goal_q`` where it meets the collision limits, else the nearest clear posture, else ``goal_q``."""
    kernel = next((k for k in kernels.row_kernels if k.kind == "collision"), None)
    if kernel is None:
        return goal_q
    lower, _ = kernel_bounds(kernel.rows, kernel.size, bounds)
    required = lower + GUESS_EXTRA_CLEARANCE_M
    n = len(setup.robot.arm_joint_names)
    if np.all(np.asarray(kernel.value(np.concatenate([goal_q, np.zeros(2 * n)]), kernels.parameters)).ravel()
              >= required - 1e-9):
        return goal_q
    robot, arm_q = setup.robot, setup.robot.arm_q_indices
    x = ca.MX.sym("q_arm", n)
    q = ca.MX(ca.DM(goal_q))
    q[arm_q.tolist()] = x
    distances = kernel.derivatives()[0](ca.vertcat(q, ca.MX.zeros(2 * n)), ca.DM(kernels.parameters))
    reach = [kernels.sym.frame_position(frame)(q) - ca.DM(target) for frame, target in goal.positions.items()]
    # elastic: one slack s ≥ 0 (m) on every distance row, so that the NLP is feasible from the
    # start and IPOPT never declares it infeasible where the clear set is hard to reach
    slack = ca.MX.sym("slack")
    g = ca.vertcat(distances + slack, *reach)
    lbg = np.concatenate([required, np.full(3 * len(reach), -_POSITION_TOLERANCE_M)])
    ubg = np.concatenate([np.full(kernel.size, np.inf), np.full(3 * len(reach), _POSITION_TOLERANCE_M)])
    lbx, ubx = robot.model.lowerPositionLimit[arm_q].copy(), robot.model.upperPositionLimit[arm_q].copy()
    for index in goal.joints:
        lbx[index] = ubx[index] = goal_q[arm_q[index]]
    start = np.clip(np.asarray(setup.targets.start_q, dtype=float)[arm_q], lbx, ubx)
    objective = ca.sumsqr(x - ca.DM(goal_q[arm_q])) + _SLACK_WEIGHT_PER_M * slack
    solver = ca.nlpsol("clear_goal", "ipopt", {"x": ca.vertcat(x, slack), "f": objective, "g": g},
                       {"print_time": False, "show_eval_warnings": False, "ipopt.print_level": 0, "ipopt.sb": "yes",
                        "ipopt.max_iter": 300,
                        "ipopt.hessian_approximation": "limited-memory", "ipopt.tol": 1e-8})
    initial = np.asarray(goal_q, dtype=float).copy()
    initial[arm_q] = start
    initial_slack = max(float(np.max(required - np.asarray(kernel.value(np.concatenate([initial, np.zeros(2 * n)]),
                                                                         kernels.parameters)).ravel())), 0.0)
    try:
        result = solver(x0=np.append(start, initial_slack), lbx=np.append(lbx, 0.0), ubx=np.append(ubx, np.inf),
                        lbg=lbg, ubg=ubg)
    except RuntimeError:
        return goal_q
    arm = np.clip(np.asarray(result["x"]).ravel()[:n], lbx, ubx)
    values = np.asarray(result["g"]).ravel() - np.concatenate([np.full(kernel.size, float(result["x"][n])),
                                                               np.zeros(3 * len(reach))])
    reached = np.all(np.abs(values[kernel.size:]) <= 10 * _POSITION_TOLERANCE_M)
    if not (reached and np.all(values[:kernel.size] >= lower)):
        return goal_q
    cleared = goal_q.copy()
    cleared[arm_q] = arm
    return cleared
