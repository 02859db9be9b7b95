"""A timing of a path and the :class:`Plan` it makes.

The timing is TOPP-RA's constant-``s̈``-per-interval parametrisation (that of
``toppra.parametrizer.ParametrizeConstAccel``, which does not overshoot the gridpoint
velocities), rounded up to a multiple of the rig's 10 ms (time scaled: ``v/c``, ``a/c²``).
It becomes a Plan with knots every 5 ms.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner.plan import LimitReport, Plan, PlanStatus, SolverStats
from planner.retime.model import PathModel

KNOT_STEP_S = 0.005
"""Knot spacing of a retimed Plan, s (divides the rig's sampling period, 10 ms)."""


@dataclass(frozen=True)
class Timing:
    """Constant-s̈ timing of a path: gridpoints s_i (rad), x_i = ṡ_i² at them, grid times t_i (s)."""

    s: np.ndarray
    x: np.ndarray
    t: np.ndarray

    @classmethod
    def from_gridpoints(cls, s: np.ndarray, x: np.ndarray) -> Timing:
        """The timing of ``x = ṡ²`` (K,) rad²/s² at gridpoints ``s`` (K,) rad."""
        x = np.maximum(np.asarray(x, dtype=float), 0.0)
        sd = np.sqrt(x)
        dt = 2.0 * np.diff(s) / np.maximum(sd[:-1] + sd[1:], 1e-300)
        return cls(s=np.asarray(s, dtype=float), x=x, t=np.concatenate([[0.0], np.cumsum(dt)]))

    @property
    def duration_s(self) -> float:
        """Duration before rounding, s."""
        return float(self.t[-1])

    def at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(s, ṡ, s̈) at times t (s), as toppra's ParametrizeConstAccel (vectorised)."""
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.t[-1])
        i = np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, self.s.size - 2)
        sd = np.sqrt(self.x)
        u = (self.x[1:] - self.x[:-1]) / (2.0 * np.diff(self.s))
        tau = t - self.t[i]
        return self.s[i] + sd[i] * tau + 0.5 * u[i] * tau**2, sd[i] + u[i] * tau, u[i]


def round_duration(duration_s: float, period_s: float) -> float:
    """``duration_s`` rounded up to a multiple of the rig's sampling period ``period_s`` (s)."""
    return max(1, math.ceil(duration_s / period_s - 1e-9)) * period_s


def _minimum_jerk_rate(tau: np.ndarray) -> np.ndarray:
    """d/dτ of the minimum-jerk blend 10τ³ − 15τ⁴ + 6τ⁵ at τ in [0, 1]."""
    return 30 * tau**2 - 60 * tau**3 + 30 * tau**4


def plan_from_timing(model: PathModel, timing: Timing, status: PlanStatus, message: str,
                     limits: tuple[LimitReport, ...], solver: SolverStats) -> Plan:
    """The Plan of a timed path: duration rounded up to the rig's period (time scaled), knots every
    5 ms, arm knots integrated consistently (trapezoid of the exact rates, ending exactly at the
    path's end), the base at its s-parametrised pose."""
    robot = model.setup.robot
    arm_q = robot.arm_q_indices
    duration = round_duration(timing.duration_s, model.setup.rig.sample_period_s)
    scale = duration / timing.duration_s
    count = int(round(duration / KNOT_STEP_S))
    t = np.linspace(0.0, duration, count + 1)
    h = duration / count
    s, sd, _ = timing.at(t / scale)
    sd = sd / scale
    s[-1], sd[-1], sd[0] = model.path.length, 0.0, 0.0 if timing.x[0] == 0.0 else sd[0]
    v = model.path(s, 1) * sd[:, None]
    start, goal = model.path(np.array([0.0]))[0], model.path(np.array([model.path.length]))[0]

    def integrate(rates: np.ndarray) -> np.ndarray:
        steps = 0.5 * h * (rates[1:] + rates[:-1])
        return start + np.vstack([np.zeros((1, rates.shape[1])), np.cumsum(steps, axis=0)])

    q_arm = integrate(v)
    rate = _minimum_jerk_rate(t / duration)
    v = v + np.outer(rate / duration, goal - q_arm[-1])
    q_arm = integrate(v)
    q_arm[-1] = goal
    q = model.configurations(s)
    q[:, arm_q] = q_arm
    v_full = np.zeros((t.size, robot.model.nv))
    v_full[:, robot.arm_v_indices] = v
    if robot.floating:
        v_full[:, :6] = model.kernel.base_rate(q, v)
    return Plan(status=status, message=message, t_knots=t, q_knots=q, v_knots=v_full, a_arm=np.diff(v, axis=0) / h,
                limits=limits, solver=solver, decision=np.concatenate([timing.s, timing.x]))
