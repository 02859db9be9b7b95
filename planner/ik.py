"""Arm inverse kinematics for end-effector position targets.

The IK moves only the named arm joints (the base and the other arm keep their
values of ``q_start``) and keeps them inside the model's joint ranges.  It solves
two bounded nonlinear least-squares problems (``scipy.optimize.least_squares``,
trust-region reflective, analytic Jacobian):

1. ``min |p_ee(q) - target|² + w²·|q_arm - q_arm_start|²`` with a small weight
   ``w = REGULARISATION`` (m/rad), which picks, among the many joint solutions
   of a redundant arm, the one nearest the start;
2. ``min |p_ee(q) - target|²`` from that solution, which removes the small
   position bias of the regularisation and stays next to it.

If that does not reach the target, the two stages are repeated from a few
seeded random configurations inside the joint ranges and the solution nearest
the start among those that reach it is kept.  Positions are in the world frame
W in m, angles in rad.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.optimize import least_squares

from dynamics.robot import RobotModel

POSITION_TOLERANCE_M = 1e-4
"""Largest end-effector position residual in m for which the IK counts as a success."""

REGULARISATION = 1e-3
"""Weight w (m/rad) of the pull towards the start joints in the first stage."""

RESTARTS = 8
"""Random restarts tried when the solve from the start misses the target."""

SOLVER_TOLERANCE = 1e-12
"""ftol, xtol and gtol of least_squares."""

TINY_ANGLE_RAD = 1e-12
"""Joint angles below this (rad) start a least-squares stage at 0 (see :func:`_stage`)."""

MAX_EVALUATIONS = 200
"""Residual evaluations allowed per least-squares stage."""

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
class _Problem:
    """The IK problem of one arm: model, workspace, joint indices and bounds."""

    robot: RobotModel
    data: pin.Data
    frame_id: int
    q_start: np.ndarray
    q_indices: np.ndarray
    v_indices: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    target_W: np.ndarray

    def configuration(self, x: np.ndarray) -> np.ndarray:
        """Full configuration (nq,) with the arm joints set to x (rad)."""
        q = self.q_start.copy()
        q[self.q_indices] = x
        return q

    def position_error(self, x: np.ndarray) -> np.ndarray:
        """End-effector position minus target in W, m, shape (3,)."""
        model = self.robot.model
        pin.framesForwardKinematics(model, self.data, self.configuration(x))
        return self.data.oMf[self.frame_id].translation - self.target_W

    def position_jacobian(self, x: np.ndarray) -> np.ndarray:
        """Linear Jacobian of the end effector in W (LOCAL_WORLD_ALIGNED) w.r.t. x, shape (3, n)."""
        jacobian = pin.computeFrameJacobian(self.robot.model, self.data, self.configuration(x),
                                            self.frame_id, pin.LOCAL_WORLD_ALIGNED)
        return jacobian[:3, self.v_indices]


def _joint_indices(robot: RobotModel, arm_joints: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """Configuration and velocity indices of 1-DOF joints; ValueError naming a bad joint."""
    model = robot.model
    q_indices, v_indices = [], []
    for name in arm_joints:
        if not model.existJointName(name):
            valid = ", ".join(model.names[1:])
            raise ValueError(f"joint {name!r} not in the model; valid joints: {valid}")
        joint = model.joints[model.getJointId(name)]
        if joint.nq != 1 or joint.nv != 1:
            raise ValueError(f"joint {name!r} has nq = {joint.nq}, nv = {joint.nv}: "
                             "the IK moves 1-DOF joints only")
        q_indices.append(joint.idx_q)
        v_indices.append(joint.idx_v)
    return np.array(q_indices, dtype=int), np.array(v_indices, dtype=int)


def _stage(problem: _Problem, x0: np.ndarray, weight: float) -> np.ndarray:
    """One least-squares stage from x0; ``weight`` (m/rad) pulls towards problem's start."""
    x_start = problem.q_start[problem.q_indices]
    n = len(x0)

    def residual(x: np.ndarray) -> np.ndarray:
        return np.concatenate([problem.position_error(x), weight * (x - x_start)])

    def jacobian(x: np.ndarray) -> np.ndarray:
        return np.vstack([problem.position_jacobian(x), weight * np.eye(n)])

    fun, jac = ((residual, jacobian) if weight > 0.0
                else (problem.position_error, problem.position_jacobian))
    # least_squares sizes its first trust region by |x0|: joints of 1e-100 rad made it 1e-100 wide
    # and overflowed its step computation; below TINY_ANGLE_RAD an angle starts at 0
    x0 = np.where(np.abs(x0) < TINY_ANGLE_RAD, 0.0, x0)
    solution = least_squares(fun, x0, jac=jac, bounds=(problem.lower, problem.upper), method="trf",
                             ftol=SOLVER_TOLERANCE, xtol=SOLVER_TOLERANCE, gtol=SOLVER_TOLERANCE,
                             max_nfev=MAX_EVALUATIONS)
    return np.clip(solution.x, problem.lower, problem.upper)


def _solve_from(problem: _Problem, x0: np.ndarray) -> tuple[np.ndarray, float]:
    """Both stages from x0: arm joints (rad) and the position residual (m)."""
    x = _stage(problem, _stage(problem, x0, REGULARISATION), 0.0)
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
    q_indices, v_indices = _joint_indices(robot, arm_joints)
    lower, upper = model.lowerPositionLimit[q_indices], model.upperPositionLimit[q_indices]
    x_start = np.clip(q0[q_indices], lower, upper)
    q0 = q0.copy()
    q0[q_indices] = x_start
    problem = _Problem(robot, model.createData(), robot.frame_id(ee_frame), q0, q_indices,
                       v_indices, lower, upper, target)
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
