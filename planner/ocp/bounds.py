"""The NLP's bounds: per quantity from the limits table, per kernel row group, per decision variable.

The OCP imposes each limit within its planning bounds (:meth:`planner.limits.Limit.planning_bounds`);
several limits on one quantity intersect; the certification may tighten them further
(:meth:`planner.ocp.transcription.ConstantAccelerationCollocation.tighten`).  Units are the limits'.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from planner.limits import Limit, Quantity
from planner.ocp.kernels import PointKernels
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


def kernel_bounds(kernels: PointKernels, bounds: Bounds, kind: str) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of the kernel rows a row group ``kind`` names (``"torque"``, or the rig's ``"rig point"``
    or ``"rig interval"`` rows), unbounded where no limit names their quantity."""
    K = kernels
    quantities = [Quantity.ARM_TORQUE] if kind == "torque" else [q for q in K.interval + K.knot if q in K.rows
                                                                  and q is not Quantity.ARM_TORQUE]
    lows, highs = [], []
    for quantity in quantities:
        size = K.rows[quantity].stop - K.rows[quantity].start
        lower, upper = bounds.get(quantity, (np.full(size, -np.inf), np.full(size, np.inf)))
        lows.append(lower)
        highs.append(upper)
    lower, upper = np.concatenate(lows), np.concatenate(highs)
    rows = K.n_interval_rig if kind == "rig interval" else lower.size
    return lower[:rows], upper[:rows]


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
