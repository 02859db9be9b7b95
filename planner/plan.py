"""What a planning run returns: a :class:`Plan` with its status and named limits.

A plan's trajectory is piecewise quadratic in the arm joints: on interval k,
``[t_k, t_k+1]`` of length ``h``, the arm joints move with the constant
acceleration ``a_k``.  The base of a free-floating robot follows from the
momentum equations (zero momentum) and is stored at the knots.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from dynamics.outcome import Outcome, Status

PlanStatus = Status
"""A plan's status is the project's one :class:`dynamics.outcome.Status` (ok, infeasible, failed)."""


@dataclass(frozen=True)
class LimitReport:
    """Worst value of one named limit.

    - worst: the value closest to (or furthest beyond) its bound, in ``unit``.
    - bound: the bound it is measured against, in ``unit``.
    - margin: ``bound - |worst|`` style distance to the bound (negative: violated), in ``unit``.
    - where: what the worst value belongs to (joint, wire, time).

    A limit whose quantity has no value (NaN: e.g. a suspension arm's IK where it cannot reach) is
    not ok, and is never shown as a number (:attr:`defined`).
    """

    name: str
    unit: str
    worst: float
    bound: float
    margin: float
    where: str = ""

    @property
    def ok(self) -> bool:
        """True if the limit holds (margin >= 0, with 1e-9 relative round-off)."""
        return self.margin >= -1e-9 * max(1.0, abs(self.bound))

    @property
    def defined(self) -> bool:
        """False where the worst value is not a number (the quantity had no value)."""
        return not np.isnan(self.worst)

    @property
    def ratio(self) -> float:
        """|worst| / bound (≤ 1 holds) for limits whose bound is positive."""
        return abs(self.worst) / self.bound if self.bound > 0 else float("nan")

    def describe(self) -> str:
        """One line for messages: name, where, worst value against its bound."""
        worst = f"{self.worst:.4g}" if self.defined else "no value"
        return f"{self.name} ({self.where}: {worst} against {self.bound:.4g} {self.unit})"

    def to_dict(self) -> dict[str, object]:
        """The report's entry (JSON values: an undefined worst value and its margin are null)."""
        return {"worst": self.worst if self.defined else None, "bound": self.bound,
                "margin": self.margin if self.defined else None, "unit": self.unit, "ok": self.ok,
                "where": self.where}


def margins(values: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(margin, relative)`` of ``lower <= values <= upper`` (arrays of one shape): each value's
    distance inside its bounds in their unit (negative beyond them, -inf for NaN), and that
    distance per the bounds' half-range (the bound's magnitude, at least 1, where one is infinite)."""
    margin = np.minimum(values - lower, upper - values)
    margin = np.where(np.isnan(margin), -np.inf, margin)
    finite = np.isfinite(lower) & np.isfinite(upper)
    scale = np.where(finite, (upper - lower) / 2.0,
                     np.maximum(np.abs(np.where(np.isfinite(upper), upper, lower)), 1.0))
    return margin, margin / np.maximum(scale, 1e-12)


def report_at(name: str, unit: str, value: float, lower: float, upper: float, margin: float,
              where: str) -> LimitReport:
    """The LimitReport of the worst entry: its ``value``, bounds and ``margin`` (in ``unit``)."""
    bound = upper if upper - value <= value - lower else lower
    return LimitReport(name=name, unit=unit, worst=float(value), bound=float(bound), margin=float(margin),
                       where=where)


def worst_of(name: str, unit: str, values: np.ndarray, lower: np.ndarray, upper: np.ndarray,
             labels: list[str], times: np.ndarray | None = None) -> LimitReport:
    """The LimitReport of ``lower <= values <= upper``.

    ``values`` shape (K, n); ``lower``/``upper`` broadcast to it; ``labels`` (n,)
    names the columns, ``times`` (K,) in s, if given, the rows.  The worst entry is
    the one with the smallest margin relative to its half-range (so joints with
    different limits compare fairly).
    """
    values = np.atleast_2d(np.asarray(values, dtype=float))
    lower = np.broadcast_to(np.asarray(lower, dtype=float), values.shape)
    upper = np.broadcast_to(np.asarray(upper, dtype=float), values.shape)
    margin, relative = margins(values, lower, upper)
    k, j = np.unravel_index(int(np.argmin(relative)), margin.shape)
    return report_at(name, unit, values[k, j], lower[k, j], upper[k, j], margin[k, j],
                     f"{labels[j]} at " + (f"t = {times[k]:.3f} s" if times is not None else f"sample {k}"))


@dataclass(frozen=True)
class SolverStats:
    """Solver statistics: name, iterations, wall times in s, return status text."""

    name: str
    iterations: int
    solve_time_s: float
    build_time_s: float
    return_status: str

    def to_dict(self) -> dict[str, object]:
        return {"name": self.name, "iterations": self.iterations, "solve_time_s": self.solve_time_s,
                "build_time_s": self.build_time_s, "return_status": self.return_status}


@dataclass(frozen=True)
class Plan(Outcome):
    """A planned manoeuvre.

    - status, message: outcome and a human sentence.
    - t_knots: knot times in s, shape (N+1,).
    - q_knots, v_knots: configurations (N+1, nq) and velocities (N+1, nv) in
      Pinocchio's layout (free-flyer base first where the robot floats).
    - a_arm: constant arm-joint accelerations per interval, rad/s², shape (N, n_arm).
    - limits: the worst value of every named constraint at the knots.
    - solver: statistics of the solve.
    - decision: the raw decision vector (for warm starts).
    - multipliers: the solver's bound and constraint multipliers (lam_x, lam_g), for warm starts.
    """

    status: PlanStatus
    message: str
    t_knots: np.ndarray
    q_knots: np.ndarray
    v_knots: np.ndarray
    a_arm: np.ndarray
    limits: tuple[LimitReport, ...]
    solver: SolverStats
    decision: np.ndarray = field(repr=False)
    multipliers: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False)

    @property
    def duration_s(self) -> float:
        return float(self.t_knots[-1] - self.t_knots[0])

    @property
    def feasible(self) -> bool:
        return self.status is PlanStatus.OK

    def violated(self) -> list[LimitReport]:
        """The named limits that do not hold."""
        return [limit for limit in self.limits if not limit.ok]
