"""The rig's run-time values changing during a ground run, at its sample boundaries.

A :class:`RigChange` gives all the rig's values (:class:`.rig_values.RigValues`) and the
tension servos' set-points from a time on; it takes effect at the first 10 ms rig sample at
or after its time, as a change in the rig's digital controllers would, and holds until the
next.  Both backends read the values in effect from a :class:`RigTimeline` (the compiled
kernels take them as inputs, so a change never recompiles).

Across a change of a wire's set-point or sensor bias the wire's true tension is continuous:
the servo's tension error ``y`` (state, N) takes the jump, ``Δy = (t_set − b) − (t_set' − b')``,
and the closed loop then moves the tension to its new target (a set-point lost, a sensor's
bias jump).  A change of the wire's mode (broken, saturated) acts at once.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from dynamics.simulate.layout import StateLayout
from dynamics.simulate.rig_values import RigValues

_BOUNDARY_EPS = 1e-9
"""A change at time t takes effect at the sample at t despite round-off of t, in samples."""


def effective_time(time_s: float, t0_s: float, period_s: float) -> float:
    """The rig sample (s) at which a change at ``time_s`` takes effect: the first at or after it,
    samples every ``period_s`` from ``t0_s``."""
    return t0_s + period_s * int(np.ceil((time_s - t0_s) / period_s - _BOUNDARY_EPS))


def in_effect(t_s: np.ndarray, start: RigChange, changes: Sequence[RigChange], period_s: float) -> list[RigChange]:
    """The rig in effect at each time of ``t_s`` (K,) s: ``start`` (the run's values and
    set-points at its start time), then each change from its sample (rig samples every ``period_s``)."""
    t0 = start.time_s
    ordered = sorted((effective_time(c.time_s, t0, period_s), c.time_s, i) for i, c in enumerate(changes))
    out = []
    for t in np.asarray(t_s, dtype=float):
        current = start
        for begins, _, i in ordered:
            if begins <= t + _BOUNDARY_EPS * period_s:
                current = changes[i]
        out.append(current)
    return out


@dataclass(frozen=True)
class RigChange:
    """The rig from ``time_s`` on.

    - time_s (s): takes effect at the first rig sample at or after it.
    - values: every run-time value of the rig (:class:`RigValues`) from then on.
    - nominal_N (N), (nw,): the tension servos' set-points from then on.
    """

    time_s: float
    values: RigValues
    nominal_N: np.ndarray


class RigTimeline:
    """The rig's values and set-points over a run on the step times ``grid`` (s), whose every
    ``per_sample``-th step is a rig sample: ``values``/``nominal_N`` (the start's), then each
    change at its sample (:meth:`advance`).  ``sizes``: (nw, ns4, n_arm) for the checks."""

    def __init__(self, values: RigValues, nominal_N: np.ndarray, changes: Sequence[RigChange], grid: np.ndarray,
                 per_sample: int, sizes: tuple[int, int, int]):
        self.values = values.checked(*sizes)
        self.nominal_N = np.asarray(nominal_N, dtype=float)
        dt, t0 = float(grid[1] - grid[0]), float(grid[0])
        self._due: dict[int, list[RigChange]] = {}
        for i, change in enumerate(changes):
            nominal = np.asarray(change.nominal_N, dtype=float)
            if nominal.shape != (sizes[0],) or not np.all(np.isfinite(nominal)):
                raise ValueError(f"changes[{i}].nominal_N = {nominal.tolist()}: expected {sizes[0]} finite "
                                 "set-points (N), one per wire")
            if not (np.isfinite(change.time_s) and t0 <= change.time_s <= float(grid[-1])):
                raise ValueError(f"changes[{i}].time_s = {change.time_s!r}: must lie in the time span "
                                 f"{t0!r}..{float(grid[-1])!r} s")
            sample = int(round((effective_time(change.time_s, t0, dt * per_sample) - t0) / dt))
            checked = RigChange(change.time_s, change.values.checked(*sizes), nominal)
            self._due.setdefault(sample, []).append(checked)
        for due in self._due.values():
            due.sort(key=lambda c: c.time_s)

    def due(self, k: int) -> bool:
        """Whether a change takes effect at step ``k``."""
        return k in self._due

    def next_due(self, k: int) -> int | None:
        """The first step after ``k`` at which a change takes effect (None: none)."""
        return min((step for step in self._due if step > k), default=None)

    def advance(self, k: int, x: np.ndarray, layout: StateLayout) -> np.ndarray:
        """The state after the changes due at step ``k`` (the servo states shifted so that every
        wire's true tension is continuous); :attr:`values` and :attr:`nominal_N` then those in effect."""
        x = x.copy()
        for change in self._due.get(k, []):
            before = self.nominal_N - self.values.loops.sensor_bias_N
            after = change.nominal_N - change.values.loops.sensor_bias_N
            x[layout.servo.start:layout.servo.stop:2] += before - after
            self.values, self.nominal_N = change.values, change.nominal_N
        return x
