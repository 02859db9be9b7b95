"""The path's own limits, whatever its timing: the table's order-0 limits at ``Stage.RETIME``
(joint ranges, suspension ranges, gimbal clearance, the collision families' clearance) and the
suspension arms' reach, checked along the path before it is timed.  A path that breaks one is bad input."""

from __future__ import annotations

import numpy as np

from dynamics.errors import SuspensionReachError
from planner.errors import InputError
from planner.limits import Stage, limits_for
from planner.retime.model import PathModel
from planner.retime.quantities import along_path

PATH_TOLERANCE = 1e-9
"""How far (in a limit's unit) the path may pass a bound of an order-0 limit (round-off)."""


def check_path(model: PathModel, samples: int = 2001) -> None:
    """Raise InputError if the path itself leaves an order-0 limit of the table or a suspension
    arm's reach, naming the limit, the column, the value and where: the segment that ends at
    ``waypoints[i]`` (i from 0) where the path has waypoints, else the path position in rad."""
    setup = model.setup
    path = model.path
    s = np.linspace(0.0, path.length, samples)
    q = model.configurations(s)
    zero = np.zeros((s.size, len(setup.robot.arm_q_indices)))
    rest = model.kernel.evaluate(q, zero, zero)

    def where(k: int) -> str:
        segment = int(np.clip(np.searchsorted(path.s_points, s[k], side="left"), 1, path.s_points.size - 1))
        if setup.scenario.waypoints and path.s_points.size == len(setup.scenario.waypoints) + 1:
            return f"on the way to waypoints[{segment - 1}] (path at {s[k]:.4g} rad of {path.length:.4g})"
        return f"at {s[k]:.4g} rad of the path's {path.length:.4g} rad"

    for entry in limits_for(Stage.RETIME, setup):
        if entry.quantity.order != 0:
            continue
        try:
            values = along_path(entry.quantity).values(setup, q, rest)
        except SuspensionReachError as error:
            raise InputError(f"the suspension arms cannot follow the path {where(int(error.sample or 0))}: "
                             f"{error}") from error
        lower, upper = entry.bounds_of(setup)
        outside = ~((values >= lower - PATH_TOLERANCE) & (values <= upper + PATH_TOLERANCE))   # NaN is outside
        bad = np.flatnonzero(np.any(outside, axis=1))
        if bad.size:
            k = int(bad[0])
            j = int(np.flatnonzero(outside[k])[0])
            raise InputError(f"the path leaves {entry.name} [{lower[j]:.4g}, {upper[j]:.4g}] {entry.unit} at "
                             f"{entry.labels(setup)[j]} ({values[k, j]:.4g} {entry.unit}) {where(k)}")
