"""Every named limit of the OCP at the knots of one decision, as one vector.

A solve reads them twice (:meth:`planner.ocp.OCP.solve`): the screen's check (which limits left
out the plan misses, :meth:`KnotValues.missed`) and the plan's limit reports
(:meth:`KnotValues.reports`).  One function evaluates them all into one vector, converted to
NumPy once, and each check is a few passes over it: per named limit, the same values, bounds and
arithmetic as :func:`planner.plan.worst_of` and the screen's round-off rule, so the results are
those of the limit-by-limit checks (dual-arm-reach, 4 knots: 0.1 ms against 1 ms).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from planner.limits import Quantity
from planner.ocp.bounds import Bounds
from planner.ocp.layout import NamedConstraint
from planner.plan import LimitReport, margins, report_at

__all__ = ["Band", "KnotValues"]


@dataclass(frozen=True)
class Band:
    """Bounds laid out like the knot values: ``lower``, ``upper`` and the round-off ``slack``
    (1e-9 of the bound, at least 1e-9, as :attr:`planner.plan.LimitReport.ok`) per entry, in
    the limits' units; ``checked`` marks the entries of quantities that have bounds."""

    lower: np.ndarray
    upper: np.ndarray
    slack: np.ndarray
    checked: np.ndarray


class KnotValues:
    """The named constraints ``constraints`` (expressions of the decision ``x``) at a decision:
    their values, their limit reports, and the quantities whose bounds they miss."""

    def __init__(self, constraints: Sequence[NamedConstraint], x: ca.MX):
        self.constraints = tuple(constraints)
        self._function = ca.Function("knot_values", [x], [ca.vertcat(*[ca.vec(c.expr) for c in constraints])])
        self._shapes = [(int(c.expr.size2()), int(c.expr.size1())) for c in constraints]   # (samples, columns)
        sizes = [samples * columns for samples, columns in self._shapes]
        self._starts = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
        self._segment = np.repeat(np.arange(len(sizes)), sizes)
        self._lower = self._tiled([c.lower for c in constraints])
        self._upper = self._tiled([c.upper for c in constraints])
        self._last: tuple[bytes, np.ndarray] | None = None

    def _tiled(self, columns: Sequence[np.ndarray]) -> np.ndarray:
        """Per-column arrays ``columns`` (one per constraint) repeated over their samples."""
        return np.concatenate([np.tile(np.broadcast_to(np.asarray(column, dtype=float), (width,)), samples)
                               for column, (samples, width) in zip(columns, self._shapes)])

    def at(self, x: np.ndarray) -> np.ndarray:
        """All values at ``x``, constraint after constraint, each (samples, columns) in C order;
        the last ``x``'s are kept (a solve checks its screen and reports its limits at one point)."""
        key = np.asarray(x, dtype=float).tobytes()
        if self._last is None or self._last[0] != key:
            self._last = (key, np.asarray(self._function(x), dtype=float).ravel())
        return self._last[1]

    def by_quantity(self, x: np.ndarray) -> dict[Quantity, np.ndarray]:
        """Each named constraint's values at ``x`` (samples, columns), by quantity."""
        flat = self.at(x)
        return {c.quantity: flat[start:stop].reshape(shape) for c, start, stop, shape
                in zip(self.constraints, self._starts[:-1], self._starts[1:], self._shapes)}

    def reports(self, x: np.ndarray) -> tuple[LimitReport, ...]:
        """The worst value of every named constraint at ``x`` (:func:`planner.plan.worst_of`)."""
        flat = self.at(x)
        margin, relative = margins(flat, self._lower, self._upper)
        reports = []
        for c, start, stop, (_, columns) in zip(self.constraints, self._starts[:-1], self._starts[1:], self._shapes):
            at = start + int(np.argmin(relative[start:stop]))
            sample, column = divmod(at - start, columns)
            reports.append(report_at(c.name, c.unit, flat[at], self._lower[at], self._upper[at], margin[at],
                                     f"{c.labels[column]} at sample {sample}"))
        return tuple(reports)

    def band(self, bounds: Bounds) -> Band:
        """``bounds`` (per quantity and column) laid out like the values."""
        unbounded = [(np.full(columns, -np.inf), np.full(columns, np.inf)) for _, columns in self._shapes]
        pairs = [bounds.get(c.quantity, free) for c, free in zip(self.constraints, unbounded)]
        lower, upper = self._tiled([low for low, _ in pairs]), self._tiled([high for _, high in pairs])
        magnitude = np.maximum(np.abs(np.where(np.isfinite(lower), lower, 0.0)),
                               np.abs(np.where(np.isfinite(upper), upper, 0.0)))
        checked = np.repeat([c.quantity in bounds for c in self.constraints], np.diff(self._starts))
        return Band(lower, upper, 1e-9 * np.maximum(1.0, magnitude), checked)

    def missed(self, x: np.ndarray, band: Band) -> frozenset[Quantity]:
        """The quantities whose values at ``x`` miss ``band`` by more than its round-off, or are NaN."""
        flat = self.at(x)
        bad = ((flat < band.lower - band.slack) | (flat > band.upper + band.slack) | np.isnan(flat)) & band.checked
        if not bad.any():
            return frozenset()
        return frozenset(self.constraints[int(i)].quantity for i in np.unique(self._segment[bad]))
