"""What a simulation is given: torques, suspension references, the time grid and the backend.

- :class:`TorqueSeries`: sampled arm-joint torques (N·m), held or interpolated.
- :class:`SuspensionSchedule`: suspension-joint references at the rig's sampling period.
- :func:`torque_function`: either input as a checked callable ``tau(t, q, v)``.
- :func:`time_grid`, :func:`check_backend`, :func:`check_state`: the checks of the
  other arguments, each error naming the value and what is allowed.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from dynamics.robot import RobotModel

TorqueCallable = Callable[[float, np.ndarray, np.ndarray], np.ndarray]
"""``tau(t, q, v)``: arm-joint torques (n_arm_joints,) in N·m at time t (s) and state q, v."""

BACKENDS = ("compiled", "numeric")
"""Allowed values of the ``backend`` argument of the simulators."""

_SAMPLE_EPS_S = 1e-12
"""A sample at time t is taken at t (not at the one before) despite round-off of t."""


@dataclass(frozen=True)
class TorqueSeries:
    """Sampled arm-joint torques.

    - t: sample times in s, shape (K,), strictly increasing.
    - tau: torques in N·m, shape (K, n_arm_joints), the robot's ``arm_joint_names`` order.
    - interpolation: ``"zoh"`` (hold each sample until the next) or ``"linear"``.
    """

    t: np.ndarray
    tau: np.ndarray
    interpolation: str = "zoh"

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=float)
        tau = np.asarray(self.tau, dtype=float)
        if t.ndim != 1 or t.size < 1:
            raise ValueError(f"TorqueSeries.t has shape {t.shape}: expected (K,) with K >= 1")
        if tau.ndim != 2 or tau.shape[0] != t.size:
            raise ValueError(f"TorqueSeries.tau has shape {tau.shape}: expected ({t.size}, n_arm_joints)")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(tau))):
            raise ValueError("TorqueSeries.t and .tau must be finite")
        if np.any(np.diff(t) <= 0.0):
            raise ValueError("TorqueSeries.t must be strictly increasing")
        if self.interpolation not in ("zoh", "linear"):
            raise ValueError(f"TorqueSeries.interpolation = {self.interpolation!r}: allowed 'zoh', 'linear'")
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "tau", tau)

    def __call__(self, t: float) -> np.ndarray:
        """Torques (N·m) at time ``t`` (s); held constant outside the samples."""
        if self.interpolation == "linear":
            return np.array([np.interp(t, self.t, column) for column in self.tau.T])
        k = int(np.searchsorted(self.t, t + _SAMPLE_EPS_S, side="right")) - 1
        return self.tau[min(max(k, 0), self.t.size - 1)]

    def on_grid(self, grid: np.ndarray, padding: int) -> np.ndarray:
        """The torques at every ``grid`` time (s), shape (K + padding, n), the last row
        repeated ``padding`` times (so a chunk of steps may run past the end)."""
        if self.interpolation == "linear":
            values = np.column_stack([np.interp(grid, self.t, column) for column in self.tau.T])
        else:
            index = np.searchsorted(self.t, grid + _SAMPLE_EPS_S, side="right") - 1
            values = self.tau[np.clip(index, 0, self.t.size - 1)]
        return np.vstack([values, np.repeat(values[-1:], padding, axis=0)])


@dataclass(frozen=True)
class SuspensionSchedule:
    """References of the suspension-arm joints, sampled at the rig's period.

    - t: sample times in s, shape (K,).
    - q, v, a: joint positions, velocities, accelerations, shape (K, 4·ns), the
      suspension arms in the order given to the simulator.
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=float)
        for name in ("q", "v", "a"):
            value = np.asarray(getattr(self, name), dtype=float)
            if value.ndim != 2 or value.shape[0] != t.size:
                raise ValueError(f"SuspensionSchedule.{name} has shape {value.shape}: expected ({t.size}, 4·ns)")
            object.__setattr__(self, name, value)
        object.__setattr__(self, "t", t)

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Held references (q, v, a) at time ``t`` (zero-order hold)."""
        k = min(max(int(np.searchsorted(self.t, t + _SAMPLE_EPS_S, side="right")) - 1, 0), self.t.size - 1)
        return self.q[k], self.v[k], self.a[k]


def torque_function(robot: RobotModel, tau: TorqueCallable | TorqueSeries) -> TorqueCallable:
    """``tau`` as a callable ``tau(t, q, v)`` whose result is checked to be (n_arm_joints,)."""
    n = len(robot.arm_joint_names)
    if isinstance(tau, TorqueSeries):
        if tau.tau.shape[1] != n:
            raise ValueError(f"TorqueSeries.tau has {tau.tau.shape[1]} columns: the robot has {n} arm joints")
        return lambda t, q, v: tau(t)
    if not callable(tau):
        raise ValueError("tau must be a callable tau(t, q, v) or a TorqueSeries")

    def checked(t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        value = np.asarray(tau(t, q, v), dtype=float)
        if value.shape != (n,):
            raise ValueError(f"tau(t, q, v) returned shape {value.shape}: expected ({n},)")
        return value
    return checked


def time_grid(t_span: Sequence[float], dt: float) -> np.ndarray:
    """Step start times (s), shape (n + 1,), from ``t_span = (t_start, t_end)`` in steps of ``dt``."""
    if dt <= 0.0 or not np.isfinite(dt):
        raise ValueError(f"dt = {dt!r}: must be a finite step > 0 s")
    t0, t1 = (float(x) for x in t_span)
    if not (np.isfinite(t0) and np.isfinite(t1) and t1 > t0):
        raise ValueError(f"t_span = {tuple(t_span)!r}: must be finite with t_end > t_start")
    n = int(round((t1 - t0) / dt))
    if n < 1 or abs(n * dt - (t1 - t0)) > 1e-9 * max(1.0, t1 - t0):
        raise ValueError(f"dt = {dt!r}: must divide the time span {t1 - t0!r} s into whole steps")
    return t0 + dt * np.arange(n + 1)


def check_backend(backend: str) -> None:
    """Raise ValueError unless ``backend`` is one of :data:`BACKENDS`."""
    if backend not in BACKENDS:
        raise ValueError(f"backend = {backend!r}: allowed {', '.join(repr(b) for b in BACKENDS)}")


def check_state(robot: RobotModel, q0: np.ndarray, v0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Copies of the initial configuration (nq,) and velocity (nv,), checked: shapes,
    finite values, a unit base quaternion."""
    q0, v0 = np.asarray(q0, dtype=float).copy(), np.asarray(v0, dtype=float).copy()
    if q0.shape != (robot.model.nq,):
        raise ValueError(f"q0 has shape {q0.shape}: expected ({robot.model.nq},)")
    if v0.shape != (robot.model.nv,):
        raise ValueError(f"v0 has shape {v0.shape}: expected ({robot.model.nv},)")
    if not (np.all(np.isfinite(q0)) and np.all(np.isfinite(v0))):
        raise ValueError("q0 and v0 must be finite")
    if robot.floating:
        norm = np.linalg.norm(q0[3:7])
        if abs(norm - 1.0) > 1e-6:
            raise ValueError(f"q0[3:7] is a quaternion of norm {norm:.6g}: must be a unit quaternion")
    return q0, v0
