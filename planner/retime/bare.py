"""Stock TOPP-RA on a path, for comparison with the certified retiming: DD torques and joint
speeds at the gridpoints only, no rig limits, no certification."""

from __future__ import annotations

import time

import numpy as np
import pinocchio as pin
import toppra
import toppra.algorithm
import toppra.constraint

from planner.limits import speed_bound, torque_bound
from planner.plan import Plan, PlanStatus, SolverStats
from planner.retime.kernel import PathKernel
from planner.retime.model import PathModel
from planner.retime.path import JointPath
from planner.retime.settings import RetimeError
from planner.retime.timing import Timing, plan_from_timing
from planner.setup import Setup
from planner.trajectory import zero_momentum_inverse_dynamics


def bare_toppra(setup: Setup, path: JointPath, gridpoints: int = 200,
                kernel: PathKernel | None = None) -> tuple[Plan, float]:
    """Stock TOPP-RA on the path: ``toppra.constraint.JointTorqueConstraint`` with the
    (zero-momentum) inverse dynamics called per gridpoint, collocation, ParametrizeConstAccel,
    no rig limits, no certification.  Returns the Plan (duration rounded up to 10 ms) and the
    wall time of the TOPP-RA part in s."""
    robot = setup.robot
    model0 = robot.model.copy()
    model0.gravity = pin.Motion.Zero()
    data = model0.createData()
    arm_q = robot.arm_q_indices
    q_full = setup.targets.start_q.copy()
    torque, speed = torque_bound(setup), speed_bound(setup)

    def inverse_dynamics(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        q_full[arm_q] = q
        return zero_momentum_inverse_dynamics(robot, model0, data, q_full, qd, qdd)[2]

    started = time.perf_counter()
    constraints = [toppra.constraint.JointTorqueConstraint(inverse_dynamics, np.column_stack([-torque, torque]),
                                                           np.zeros(torque.size), discretization_scheme=0),
                   toppra.constraint.JointVelocityConstraint(np.column_stack([-speed, speed]))]
    grid = np.linspace(0.0, path.length, gridpoints)
    algorithm = toppra.algorithm.TOPPRA(constraints, path, gridpoints=grid, solver_wrapper="seidel",
                                        parametrizer="ParametrizeConstAccel")
    trajectory = algorithm.compute_trajectory(0.0, 0.0)
    elapsed = time.perf_counter() - started
    if trajectory is None:
        raise RetimeError("no timing meets the limits: bare TOPP-RA found no timing of the path")
    kernel = PathKernel(setup) if kernel is None else kernel
    model = PathModel(setup, path, kernel)
    timing = Timing.from_gridpoints(grid, np.asarray(algorithm.problem_data.sd_vec) ** 2)
    plan = plan_from_timing(model, timing, PlanStatus.OK, "bare TOPP-RA (torque and speed at the gridpoints)",
                            (), SolverStats("toppra-bare", 1, elapsed, 0.0, "uncertified"))
    return plan, elapsed
