"""A path on one robot: full configurations ``q(s)`` and the kernel's coefficients along it.

**Momentum consistency**: along a fixed arm path, zero momentum gives
``v_b = −M_bb⁻¹ M_bm q_m'(s) ṡ``, so ``db/ds = −M_bb⁻¹ M_bm q_m'(s)`` does not depend on
the timing: the base pose ``b(s)`` is integrated once along ``s`` on a fine path grid
(:func:`planner.retime.base.integrate_base`) and every timing of the path inherits it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.retime.base import integrate_base, interpolate_poses
from planner.retime.kernel import PathKernel
from planner.retime.path import JointPath
from planner.setup import Setup

Rows = tuple[np.ndarray, np.ndarray, np.ndarray]
"""Canonical coefficients (a, b, c) of ``y = a s̈ + b ṡ² + c``, each (K, ...)."""


@dataclass(frozen=True)
class PathCoefficients:
    """The kernel along a path at gridpoints s (K,), from which every canonical form follows.

    - d1, d2: ``q_m'(s)`` (K, n) and ``q_m''(s)`` (K, n).
    - rest: the kernel at ``(q(s), 0, 0)``; push: at ``(q(s), 0, q_m')`` (s̈ = 1);
      coast: at ``(q(s), q_m', q_m'')`` (ṡ = 1, s̈ = 0). Each maps a kernel output to (K, ...).
    """

    d1: np.ndarray
    d2: np.ndarray
    rest: dict[str, np.ndarray]
    push: dict[str, np.ndarray]
    coast: dict[str, np.ndarray]

    def rows(self, name: str) -> Rows:
        """(a, b, c) of a kernel output that is affine in the accelerations."""
        c = self.rest[name]
        return self.push[name] - c, self.coast[name] - c, c

    def rate(self, name: str) -> np.ndarray:
        """``y'(s)`` of a kernel output that is linear in the rates (``y = y'(s) ṡ``)."""
        return self.coast[name]


class PathModel:
    """A :class:`JointPath` on one robot: full configurations ``q(s)`` (the free-floating
    base integrated from zero momentum along s) and the kernel to differentiate along it."""

    def __init__(self, setup: Setup, path: JointPath, kernel: PathKernel, table_points: int = 1001):
        self.setup, self.path, self.kernel = setup, path, kernel
        self.start_q = setup.targets.start_q.copy()
        self.s_table = np.linspace(0.0, path.length, table_points)
        self.base_table = self._integrate_base(self.s_table) if setup.robot.floating else None

    def _integrate_base(self, s: np.ndarray) -> np.ndarray:
        """Base poses (K, 7) along s from zero momentum: db/ds = −M_bb⁻¹ M_bm q_m'(s) (the rate
        does not depend on the base pose)."""
        q = np.tile(self.start_q, (s.size, 1))
        q[:, self.setup.robot.arm_q_indices] = self.path(s)
        return integrate_base(self.start_q[:7], s, self.kernel.base_rate(q, self.path(s, 1)))

    def base_at(self, s: np.ndarray) -> np.ndarray:
        """Base poses (K, 7) at path positions s (K,) rad, interpolated on SE(3) between the
        table's points (~1 mrad of arc apart)."""
        if self.base_table is None:
            raise ValueError(f"base_at: the robot {self.setup.scenario.robot!r} has a fixed base")
        s = np.clip(np.asarray(s, dtype=float), 0.0, self.path.length)
        i = np.clip(np.searchsorted(self.s_table, s, side="right") - 1, 0, self.s_table.size - 2)
        w = (s - self.s_table[i]) / (self.s_table[i + 1] - self.s_table[i])
        return interpolate_poses(self.base_table[i], self.base_table[i + 1], w)

    def configurations(self, s: np.ndarray) -> np.ndarray:
        """Full configurations (K, nq) at path positions s (K,) rad."""
        robot = self.setup.robot
        q = np.tile(self.start_q, (np.size(s), 1))
        q[:, robot.arm_q_indices] = self.path(s)
        if robot.floating:
            q[:, :7] = self.base_at(s)
        return q

    def coefficients(self, s: np.ndarray) -> PathCoefficients:
        """The kernel's canonical coefficients at path positions s (K,) rad."""
        q = self.configurations(s)
        d1, d2 = self.path(s, 1), self.path(s, 2)
        zero = np.zeros_like(d1)
        return PathCoefficients(d1=d1, d2=d2, rest=self.kernel.evaluate(q, zero, zero),
                                push=self.kernel.evaluate(q, zero, d1), coast=self.kernel.evaluate(q, d1, d2))
