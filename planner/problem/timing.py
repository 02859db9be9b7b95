"""The time grids a plan must fit, and so the durations a scenario may ask for.

The rig's controllers sample every ``RigParams.sample_period_s`` (10 ms) and the
verification steps every :data:`FINE_STEP_S` (1 ms), with a step that must
divide the rig's period: a fixed duration must give every OCP knot interval at
least one rig period and be a whole number of rig periods (so that the 10 ms
schedules of ``plan.npz`` end where the motion ends).  A scenario with ``knots = "auto"``
may be planned on any of :data:`KNOT_CANDIDATES` that :func:`knot_candidates` allows.
"""

from __future__ import annotations

FINE_STEP_S = 1e-3
"""Verification grid and simulation step, s."""

MAX_DURATION_S = 120.0
"""Longest manoeuvre in s a scenario may ask for."""

WHOLE_STEP_TOLERANCE = 1e-9
"""Largest distance, in periods, of a duration from a whole number of them (so that
``duration / steps`` divides the rig's period to the simulator's 1e-12 s)."""


KNOT_CANDIDATES = (4, 5, 6, 8, 10, 12, 16, 20, 25, 32, 40, 50, 64, 80, 100, 128, 160, 200, 256, 320, 400)
"""Numbers of knots ``knots = "auto"`` tries, in this order (each about 1.25 times the last)."""


def least_duration_s(knots: int, sample_period_s: float) -> float:
    """Shortest duration in s for ``knots`` OCP intervals: one rig period (s) each."""
    return knots * sample_period_s


def whole_periods(duration_s: float, period_s: float) -> bool:
    """True if ``duration_s`` (s) is a whole number of periods ``period_s`` (s)."""
    periods = duration_s / period_s
    return abs(periods - round(periods)) <= WHOLE_STEP_TOLERANCE


def knot_candidates(targets: int, duration_s: float | None, sample_period_s: float,
                    candidates: tuple[int, ...] = KNOT_CANDIDATES) -> tuple[int, ...]:
    """The ``candidates`` a path through ``targets`` targets (the waypoints, the goal included)
    allows: at least one knot interval per target and, for a fixed duration (s; None for
    minimum time), at least one rig period (s) per knot interval."""
    return tuple(k for k in candidates if k >= targets and (
        duration_s is None
        or least_duration_s(k, sample_period_s) <= duration_s + WHOLE_STEP_TOLERANCE * FINE_STEP_S))
