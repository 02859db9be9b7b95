"""Certification of a retimed Plan: every timed limit on the plan's own 1 ms grid.

TOPP-RA honours its constraints only at its gridpoints; :func:`certify` measures each
family of :class:`PathLimits` (at its untightened bound) between them, on the grid the
verification uses, and says where a limit is exceeded so that the algorithm can tighten
that bound and refine the grid there.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from dynamics.robot import RobotModel
from planner.plan import LimitReport, Plan, worst_of
from planner.retime.base import interpolate_poses
from planner.retime.constraints import PathLimits
from planner.retime.kernel import PathKernel
from planner.retime.quantities import Motion
from planner.setup import Setup, fine_times


@dataclass(frozen=True)
class Certificate:
    """Every timed limit on the 1 ms grid: ratios per family and column
    (value / bound on its side, ≤ 1 holds) and the LimitReports."""

    ratios: dict[str, np.ndarray]
    limits: tuple[LimitReport, ...]
    exceeded_at_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """Times (s, on the 1 ms grid) where some limit is exceeded."""

    @property
    def worst_ratio(self) -> float:
        return float(max(r.max() for r in self.ratios.values()))

    @property
    def ok(self) -> bool:
        return all(limit.ok for limit in self.limits)


def sample_arm(plan: Plan, robot: RobotModel, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Configurations (K, nq), arm rates and accelerations (K, n) of a plan at times t (K,) s, as
    planner.trajectory.sample_plan (vectorised; the base pose interpolated on SE(3) between knots)."""
    knots, n_int = plan.t_knots, plan.a_arm.shape[0]
    arm_q, arm_v = robot.arm_q_indices, robot.arm_v_indices
    k = np.clip(np.searchsorted(knots, t, side="right") - 1, 0, n_int - 1)
    dt = np.clip(t - knots[k], 0.0, knots[k + 1] - knots[k])
    q = plan.q_knots[k].copy()
    v0, a = plan.v_knots[k][:, arm_v], plan.a_arm[k]
    q[:, arm_q] = plan.q_knots[k][:, arm_q] + v0 * dt[:, None] + 0.5 * a * dt[:, None] ** 2
    if robot.floating:
        q[:, :7] = interpolate_poses(plan.q_knots[k, :7], plan.q_knots[k + 1, :7], dt / (knots[k + 1] - knots[k]))
    return q, v0 + a * dt[:, None], a


def certify(setup: Setup, kernel: PathKernel, plan: Plan, limits: PathLimits) -> Certificate:
    """Evaluate every family of ``limits`` (at its untightened bound) on the plan's 1 ms grid."""
    t = fine_times(plan)
    q, v, a = sample_arm(plan, setup.robot, t)
    motion = Motion(t=t, q=q, v_arm=v, a_arm=a, out=kernel.evaluate(q, v, a))
    ratios: dict[str, np.ndarray] = {}
    reports: list[LimitReport] = []
    exceeded = np.zeros(t.size, dtype=bool)
    for family in limits.families.values():
        values = family.source.grid_values(setup, motion)
        ratio = np.maximum(values / family.upper, values / family.lower)
        ratios[family.name] = ratio.max(axis=0)
        exceeded |= np.any(ratio > 1.0, axis=1)
        reference = family.reference
        reports.append(worst_of(family.name, family.unit, values + reference, family.lower + reference,
                                family.upper + reference, family.labels))
    return Certificate(ratios=ratios, limits=tuple(reports), exceeded_at_s=t[exceeded])
