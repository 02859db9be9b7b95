"""Arm inverse kinematics for end-effector position targets.

The IK moves only the named arm joints (the base and the other arm keep their
values of ``q_start``) and keeps them inside the model's joint ranges.  Each
attempt solves two small nonlinear programs with CasADi's IPOPT on the symbolic
forward kinematics (``dynamics.symbolic``; exact derivatives, built on first use per arm
and model, nothing compiled):

1. approach: ``min ½|p_ee(q) - target|² + ½w²·|q_arm - q_arm_start|²`` with a small
   weight ``w = REGULARISATION`` (m/rad), which brings the end effector to the target
   from wherever the attempt starts;
2. nearest: ``min ½|q_arm - q_arm_start|²`` subject to ``p_ee(q) = target``, from the
   approach's solution: among the many joint solutions of a redundant arm, the one
   nearest the start (locally); for an arm of at most 3 joints, which has no such
   choice, ``min ½|p_ee(q) - target|²``, which removes the approach's small position
   bias.  Where it does not converge (an unreachable target, a straight arm at full
   reach), that least-squares posture from the approach's solution stands.

If that does not reach the target, the attempt is repeated from a few seeded random
configurations inside the joint ranges and the solution nearest the start among
those that reach it is kept.  Positions are in the world frame W in m, angles in rad.
(CasADi rather than ``scipy.optimize.least_squares``: importing ``scipy.optimize``
cost 0.5 s of every ``spacebed plan``.)
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import casadi as ca
import numpy as np
import pinocchio as pin

from dynamics.robot import RobotModel
from dynamics.symbolic import SymbolicModel

POSITION_TOLERANCE_M = 1e-4
"""Largest end-effector position residual in m for which the IK counts as a success."""

REGULARISATION = 1e-3
"""Weight w (m/rad) of the pull towards the start joints in the approach stage."""

RESTARTS = 8
"""Random restarts tried when the solve from the start misses the target."""

SOLVER_OPTIONS: dict[str, Any] = {
    "print_time": False, "error_on_fail": False, "ipopt.print_level": 0, "ipopt.sb": "yes",
    "ipopt.tol": 1e-12, "ipopt.max_iter": 200, "ipopt.bound_push": 1e-8, "ipopt.bound_frac": 1e-8}
"""IPOPT's options for both stages (quiet; tolerance on the scaled KKT error; a start on the
bounds moved inwards by at most 1e-8 rad)."""

Stage = Literal["approach", "nearest", "least_squares"]
"""The IK's stages (module docstring)."""

STAGE_WEIGHTS: dict[str, list[float]] = {"approach": [1.0, REGULARISATION**2], "nearest": [0.0, 1.0],
                                         "least_squares": [1.0, 0.0]}
"""Per stage, the weights of the position error and of the pull towards the start joints."""

FALLBACK_HALF_RANGE_RAD = np.pi
"""Half range in rad of random restarts for a joint without finite limits."""


@dataclass(frozen=True)
class IKResult:
    """Outcome of :func:`solve_position_ik`.

    - q: full configuration, shape (nq,); only the arm joints differ from q_start.
    - residual_m: distance in m (W) between the end effector at q and the target.
    - success: residual_m <= the tolerance asked for.
    """

    q: np.ndarray
    residual_m: float
    success: bool


@dataclass(frozen=True)
class _ArmSolver:
    """IPOPT over one arm's joints x (rad) with parameters (q_start [nq], target [3] m,
    x_start [n] rad, position weight, regularisation weight²); constraint p_ee(q) - target (m)."""

    model: pin.Model
    frame: str
    joints: tuple[str, ...]
    solver: ca.Function


_SOLVERS: list[_ArmSolver] = []
"""The solvers built last in this process (one per robot model, end-effector frame and joint set), at
most :data:`KEPT_SOLVERS`: every set-up has its own model, so a sweep's process would otherwise keep one
per task."""

KEPT_SOLVERS = 8
"""Solvers kept for reuse (two arms of a few models)."""


def _arm_solver(robot: RobotModel, ee_frame: str, arm_joints: tuple[str, ...], q_indices: np.ndarray) -> ca.Function:
    """The IPOPT solver of this arm, built on first use (~20 ms) and kept among the last few."""
    for entry in _SOLVERS:
        if entry.model is robot.model and entry.frame == ee_frame and entry.joints == arm_joints:
            return entry.solver
    n, nq = len(q_indices), robot.model.nq
    x, q_start, target = ca.SX.sym("x", n), ca.SX.sym("q_start", nq), ca.SX.sym("target", 3)
    x_start, position_weight, regularisation = ca.SX.sym("x_start", n), ca.SX.sym("wp"), ca.SX.sym("wr")
    q = ca.SX(q_start)
    for k, index in enumerate(q_indices):
        q[int(index)] = x[k]
    error = SymbolicModel(robot.model).frame_position(ee_frame)(q) - target
    objective = 0.5 * position_weight * ca.sumsqr(error) + 0.5 * regularisation * ca.sumsqr(x - x_start)
    nlp = {"x": x, "p": ca.vertcat(q_start, target, x_start, position_weight, regularisation),
           "f": objective, "g": error}
    solver = ca.nlpsol("ik", "ipopt", nlp, SOLVER_OPTIONS)
    _SOLVERS.append(_ArmSolver(robot.model, ee_frame, arm_joints, solver))
    del _SOLVERS[:-KEPT_SOLVERS]
    return solver


@dataclass(frozen=True)
class _Problem:
    """The IK problem of one arm: model, workspace, joint indices, bounds and its solver."""

    robot: RobotModel
    data: pin.Data
    frame_id: int
    q_start: np.ndarray
    q_indices: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    target_W: np.ndarray
    solver: ca.Function

    def configuration(self, x: np.ndarray) -> np.ndarray:
        """Full configuration (nq,) with the arm joints set to x (rad)."""
        q = self.q_start.copy()
        q[self.q_indices] = x
        return q

    def position_error(self, x: np.ndarray) -> np.ndarray:
        """End-effector position minus target in W, m, shape (3,)."""
        pin.framesForwardKinematics(self.robot.model, self.data, self.configuration(x))
        return self.data.oMf[self.frame_id].translation - self.target_W

    def stage(self, x0: np.ndarray, kind: Stage) -> tuple[np.ndarray, bool]:
        """One stage from x0 (rad): ``"approach"``, ``"nearest"`` (the nearest posture on the target;
        for an arm with at most 3 joints, which has no choice, the least-squares posture) or
        ``"least_squares"``; its solution inside the bounds and whether IPOPT converged."""
        if kind == "nearest" and len(self.q_indices) <= 3:
            kind = "least_squares"
        on_target = 0.0 if kind == "nearest" else np.inf
        weights = STAGE_WEIGHTS[kind]
        parameters = np.concatenate([self.q_start, self.target_W, self.q_start[self.q_indices], weights])
        solution = self.solver(x0=x0, p=parameters, lbx=self.lower, ubx=self.upper, lbg=-on_target, ubg=on_target)
        x = np.clip(np.asarray(solution["x"], dtype=float).ravel(), self.lower, self.upper)
        return x, bool(self.solver.stats()["success"]) and bool(np.all(np.isfinite(x)))


def _joint_indices(robot: RobotModel, arm_joints: Sequence[str]) -> np.ndarray:
    """Configuration indices of 1-DOF joints; ValueError naming a bad joint."""
    model = robot.model
    q_indices = []
    for name in arm_joints:
        if not model.existJointName(name):
            valid = ", ".join(model.names[1:])
            raise ValueError(f"joint {name!r} not in the model; valid joints: {valid}")
        joint = model.joints[model.getJointId(name)]
        if joint.nq != 1 or joint.nv != 1:
            raise ValueError(f"joint {name!r} has nq = {joint.nq}, nv = {joint.nv}: "
                             "the IK moves 1-DOF joints only")
        q_indices.append(joint.idx_q)
    return np.array(q_indices, dtype=int)


def _solve_from(problem: _Problem, x0: np.ndarray) -> tuple[np.ndarray, float]:
    """Both stages from x0: arm joints (rad) and the position residual (m).  Where the nearest
    posture does not converge (an unreachable target, a straight arm at full reach) the least-squares
    posture from the approach stands: it removes the approach's small position bias."""
    approach, _ = problem.stage(x0, "approach")
    nearest, converged = problem.stage(approach, "nearest")
    x = nearest if converged else problem.stage(approach, "least_squares")[0]
    return x, float(np.linalg.norm(problem.position_error(x)))


def _restart_points(problem: _Problem) -> np.ndarray:
    """Seeded random arm configurations inside the joint ranges, shape (RESTARTS, n)."""
    lower = np.where(np.isfinite(problem.lower), problem.lower, -FALLBACK_HALF_RANGE_RAD)
    upper = np.where(np.isfinite(problem.upper), problem.upper, FALLBACK_HALF_RANGE_RAD)
    rng = np.random.default_rng(0)
    return rng.uniform(lower, upper, size=(RESTARTS, len(lower)))


def solve_position_ik(robot: RobotModel, ee_frame: str, target_W: Sequence[float] | np.ndarray,
                      q_start: np.ndarray, arm_joints: Sequence[str],
                      tolerance_m: float = POSITION_TOLERANCE_M) -> IKResult:
    """Arm joints placing frame ``ee_frame`` at ``target_W`` (m, in W), nearest ``q_start``.

    ``q_start``: full configuration (nq,) to start from; its base pose and the
    joints not in ``arm_joints`` are kept.  ``arm_joints``: names of the 1-DOF
    joints to move, bounded by ``model.lowerPositionLimit``/``upperPositionLimit``.
    Never raises for an unreachable target: ``success`` is False and
    ``residual_m`` says how far the best solution found stays from the target.
    """
    target = np.asarray(target_W, dtype=float)
    if target.shape != (3,) or not np.all(np.isfinite(target)):
        raise ValueError(f"target_W = {target_W!r}: expected 3 finite coordinates in m")
    model = robot.model
    q0 = np.asarray(q_start, dtype=float)
    if q0.shape != (model.nq,):
        raise ValueError(f"q_start has shape {q0.shape}; expected ({model.nq},)")
    q_indices = _joint_indices(robot, arm_joints)
    lower, upper = model.lowerPositionLimit[q_indices], model.upperPositionLimit[q_indices]
    x_start = np.clip(q0[q_indices], lower, upper)
    q0 = q0.copy()
    q0[q_indices] = x_start
    frame_id = robot.frame_id(ee_frame)
    problem = _Problem(robot, model.createData(), frame_id, q0, q_indices, lower, upper, target,
                       _arm_solver(robot, ee_frame, tuple(arm_joints), q_indices))
    best_x, best_residual = _solve_from(problem, x_start)
    if best_residual > tolerance_m:
        candidates = [_solve_from(problem, x0) for x0 in _restart_points(problem)]
        reached = [c for c in candidates if c[1] <= tolerance_m]
        if reached:
            best_x, best_residual = min(reached, key=lambda c: float(np.linalg.norm(c[0] - x_start)))
        else:
            best_x, best_residual = min(candidates, key=lambda c: c[1])
    return IKResult(q=problem.configuration(best_x), residual_m=best_residual,
                    success=best_residual <= tolerance_m)
