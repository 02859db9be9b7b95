"""What the simulation tests share: a bang-bang torque law and a start posture of the dual-arm robots."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from dynamics.robot import RobotModel


def bang_bang(amplitudes: Sequence[float], switch_s: float,
              stop_s: float) -> Callable[[float, np.ndarray, np.ndarray], np.ndarray]:
    """Torques ``amplitudes`` (N·m) until ``switch_s``, their opposite until ``stop_s`` (s), then zero."""
    torques = np.asarray(amplitudes, dtype=float)

    def tau(t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return torques if t < switch_s else (-torques if t < stop_s else 0.0 * torques)
    return tau


def dual_arm_start(robot: RobotModel) -> np.ndarray:
    """A start configuration of a dual-arm robot, away from its singularities."""
    return robot.configuration([0.2, 0.3, 0.8, 0.1, -0.5, 0.0, -0.2, 0.3, 0.8, -0.1, -0.5, 0.0])
