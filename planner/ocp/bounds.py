"""The NLP's bounds: per quantity from the limits table, per kernel row group, per decision variable.

The OCP imposes each limit within its planning bounds (:meth:`planner.limits.Limit.planning_bounds`);
several limits on one quantity intersect; the certification may tighten them further
(:meth:`planner.ocp.transcription.ConstantAccelerationCollocation.tighten`).  Units are the limits'.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from planner.limits import Limit, Quantity
from planner.ocp.layout import Layout
from planner.problem import MAX_DURATION_S, least_duration_s
from planner.setup import Setup

__all__ = ["Bounds", "bounds_by_quantity", "kernel_bounds", "variable_bounds"]

Bounds = dict[Quantity, tuple[np.ndarray, np.ndarray]]
"""Per quantity, (lower, upper) per column."""


def bounds_by_quantity(setup: Setup, limits: Sequence[Limit]) -> Bounds:
    """The OCP's bounds per quantity: the intersection of the planning bounds of every limit on it."""
    bounds: Bounds = {}
    for entry in limits:
        lower, upper = entry.planning_bounds(setup)
        if entry.quantity in bounds:
            lower, upper = np.maximum(bounds[entry.quantity][0], lower), np.minimum(bounds[entry.quantity][1], upper)
        bounds[entry.quantity] = (lower, upper)
    return bounds


def kernel_bounds(rows: dict[Quantity, slice], count: int, bounds: Bounds) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of the first ``count`` rows of a kernel whose quantities sit at ``rows`` (the torque
    kernel's, or a :class:`~planner.ocp.row_kernels.RowKernel`'s), unbounded where no limit names
    a quantity."""
    size = max((part.stop for part in rows.values()), default=0)
    lower, upper = np.full(size, -np.inf), np.full(size, np.inf)
    for quantity, part in rows.items():
        if quantity in bounds:
            lower[part], upper[part] = bounds[quantity]
    return lower[:count], upper[:count]


def variable_bounds(layout: Layout, arm_q: np.ndarray, bounds: Bounds, screen: frozenset[Quantity],
                    sample_period_s: float) -> tuple[np.ndarray, np.ndarray]:
    """lbx/ubx: arm joint ranges and speeds on every knot (the decision-variable limits) where the
    ``screen`` holds them; for minimum time, T from one rig period (s) per interval to the longest
    scenario duration."""
    L = layout
    lower, upper = np.full(L.nw, -np.inf), np.full(L.nw, np.inf)
    for quantity, columns in ((Quantity.ARM_POSITION, arm_q), (Quantity.ARM_SPEED, np.arange(L.nq, L.nq + L.n))):
        if quantity in bounds and quantity in screen:
            lower[columns], upper[columns] = bounds[quantity]
    shortest = least_duration_s(L.knots, sample_period_s)
    low_t, high_t = ([np.array([shortest])], [np.array([MAX_DURATION_S])]) if L.free_time else ([], [])
    return (np.concatenate([np.tile(lower, L.knots), lower[:L.nx]] + low_t),
            np.concatenate([np.tile(upper, L.knots), upper[:L.nx]] + high_t))
