"""The geometric path the retimer times: the arm joints ``q_m(s)`` as a C² spline in ``s``.

``s`` is the joint-space arc length in rad on ``[0, length]``; a path is built through
user waypoints (chord-length parameter) or from the arm motion of a :class:`Plan`.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline
from toppra.interpolator import AbstractGeometricPath

from dynamics.robot import RobotModel
from planner.errors import InputError
from planner.plan import Plan


class JointPath(AbstractGeometricPath):
    """Arm-joint path ``q_m(s)``, s in rad of joint-space arc length on [0, length].

    A C² cubic spline through ``points`` (M, n) at parameters ``s_points`` (M,).
    Calling it as toppra does: ``path(s, order)`` -> (K, n).
    """

    def __init__(self, s_points: np.ndarray, points: np.ndarray, bc_type: str = "natural"):
        self.s_points = np.asarray(s_points, dtype=float)
        self.points = np.asarray(points, dtype=float)
        self._spline = CubicSpline(self.s_points, self.points, axis=0, bc_type=bc_type)

    @classmethod
    def through(cls, points: np.ndarray) -> JointPath:
        """Spline through waypoints (M, n) (start first), chord-length parameter; natural ends."""
        points = np.asarray(points, dtype=float)
        chords = np.linalg.norm(np.diff(points, axis=0), axis=1)
        keep = np.concatenate([[True], chords > 1e-9])
        points = points[keep]
        if points.shape[0] < 2:
            raise InputError("the path has no length: start and waypoints coincide")
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
        return cls(s, points)

    @classmethod
    def from_plan(cls, plan: Plan, robot: RobotModel, per_interval: int = 4) -> JointPath:
        """The arm path a plan follows (its piecewise-quadratic arm motion, sampled
        ``per_interval`` times per knot interval), re-parameterised by arc length."""
        arm_q, arm_v = robot.arm_q_indices, robot.arm_v_indices
        fractions = np.arange(per_interval) / per_interval
        h = np.diff(plan.t_knots)
        dt = (h[:, None] * fractions[None, :]).ravel()
        k = np.repeat(np.arange(h.size), per_interval)
        q0, v0 = plan.q_knots[k][:, arm_q], plan.v_knots[k][:, arm_v]
        q = q0 + v0 * dt[:, None] + 0.5 * plan.a_arm[k] * dt[:, None] ** 2
        q = np.vstack([q, plan.q_knots[-1, arm_q]])
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(q, axis=0), axis=1))])
        keep = np.concatenate([[True], np.diff(s) > 1e-9 * max(s[-1], 1e-12)])
        if s[-1] < 1e-9:
            raise InputError("the plan does not move the arm joints: nothing to retime")
        return cls(s[keep], q[keep])

    @property
    def length(self) -> float:
        """Arc length in rad."""
        return float(self.s_points[-1])

    def __call__(self, path_positions: np.ndarray, order: int = 0) -> np.ndarray:
        """The ``order``-th derivative in s at ``path_positions`` (K,) rad: (K, n)."""
        return np.asarray(self._spline(np.asarray(path_positions, dtype=float), order))

    @property
    def dof(self) -> int:
        return int(self.points.shape[1])

    @property
    def path_interval(self) -> np.ndarray:
        return np.array([self.s_points[0], self.s_points[-1]])
