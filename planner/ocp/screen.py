"""Which limits the NLP imposes: the screen.

Most rig limits are far from binding at a fixed-duration optimum (on ``dual-arm-reach``
every one is), yet each costs its rows' Jacobians at every point and every iteration,
and fatrop's factorisation grows with the inequality rows of a stage.  So a
fixed-duration OCP first imposes only the limits its initial guess comes near
(:func:`initial_screen`), solves, evaluates every limit at the knots, brings in the
quantities whose limits the plan misses (:meth:`planner.ocp.knot_values.KnotValues.missed`) and re-solves warm
(:meth:`planner.ocp.OCP.solve`), until none is missed.  A plan so found meets every
limit at the knots, as one of the full NLP does: where the limits left out do not bind,
the screened NLP's optimum is the full one's (their multipliers are zero).  The collision
families are screened so in every solve (:data:`ALWAYS_SCREENED`), minimum time included.

Measured on ``dual-arm-reach`` (20 knots, 2-core Xeon, load 1.3, alternating in one process):
the screened NLP (921 of 2705 rows, equality rows only) takes 7 fatrop iterations, 50 ms cold,
against 13 and 234 ms for the full one; both plans agree to 4e-4 rad (objectives to 2e-7).
"""

from __future__ import annotations

import numpy as np

from planner.limits import COLLISION_QUANTITIES, Quantity, bound_scale

__all__ = ["ALWAYS_SCREENED", "SCREEN_MARGIN", "initial_screen"]

Bounds = dict[Quantity, tuple[np.ndarray, np.ndarray]]

ALWAYS_SCREENED = frozenset(COLLISION_QUANTITIES)
"""Quantities screened whatever the settings (``screen_limits`` off, minimum time): their rows join
the NLP where the guess comes near their limits or a solve misses them.  The collision families'
distance rows, inactive far from a contact, made fatrop oscillate (dual-arm-reach, every limit
imposed: 132 iterations against 13 without them) and IPOPT slower (minimum time: 38 iterations,
2.7 s against 30, 1.7 s)."""

SCREEN_MARGIN = 0.25
"""A limit is imposed from the start where the initial guess comes within this fraction of
its scale (half the range; the bound's magnitude for a one-sided bound) of its bound."""


def _margins(values: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Distance of ``values`` (samples, columns) inside their bounds, per column's scale."""
    margin = np.minimum(values - lower, upper - values)
    return np.where(np.isnan(margin), -np.inf, margin) / np.maximum(bound_scale(lower, upper), 1e-12)


def initial_screen(values: dict[Quantity, np.ndarray], bounds: Bounds) -> frozenset[Quantity]:
    """The quantities whose ``values`` (samples, columns) at the initial guess come within
    :data:`SCREEN_MARGIN` of their ``bounds`` or beyond."""
    return frozenset(quantity for quantity, (lower, upper) in bounds.items()
                     if quantity in values and np.min(_margins(values[quantity], lower, upper)) < SCREEN_MARGIN)

