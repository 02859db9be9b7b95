"""What the ground rig adds to the arm: the disturbance a ground test must cancel.

On the rig the arm feels its DD torques, gravity and the wire pulls; in space only
the torques.  The difference is the rig's generalised force on the arm joints,

    d(t) = Σ_k J_k(q)ᵀ max(t_k, 0) u_k − g(q)        (arm rows, N·m),

with ``J_k`` the linear Jacobian of gimbal k in W, ``t_k`` its wire's tension and
``u_k`` the unit vector from the gimbal to its suspension point.  With exactly vertical
wires and the constant gravity-cancelling tensions (paper Eq. 28-30) it is zero; the
tension servos' error (pulley inertia, residual friction, servo dynamics, sensor bias)
and the wires' inclination (suspension servos lagging their gimbals) make it non-zero.
An emulated free-floating base follows the 0 g base equations, so the base rows feel
nothing from the rig and ``d`` has arm rows only.

- Every ground run records it: :attr:`dynamics.simulate.GroundResult.rig_force` (both
  backends); :func:`rig_generalized_force` recomputes it from a run's recorded series,
  the reference the simulators are checked against.
- :func:`predict_rig_disturbance`: ``d`` along a prescribed arm motion (a plan's), the
  rig's servos integrated around it, so that the motors can apply ``tau_plan − d``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from dynamics.outcome import Outcome, Status
from dynamics.params import RigParams
from dynamics.robot import RobotModel
from dynamics.simulate import RigValues, SimulationEvent, TorqueSeries
from dynamics.simulate.ground import run_rig
from dynamics.simulate.results import Recorder
from dynamics.suspension import SuspensionArm
from dynamics.wires import gimbal_jacobians

__all__ = ["RigDisturbance", "predict_rig_disturbance", "rig_generalized_force"]


def rig_generalized_force(robot: RobotModel, rig: RigParams, q: np.ndarray, wire_tension_N: np.ndarray,
                          suspension_xyz: np.ndarray) -> np.ndarray:
    """The rig's disturbance ``d`` on the arm joints, N·m, shape (K, n_arm), along K states of a
    ground run: configurations ``q`` (K, nq), wire tensions (K, nw) N and suspension points
    (K, nw, 3) m in W (as recorded by :func:`dynamics.simulate.simulate_ground`)."""
    model = robot.with_gravity(rig.gravity_m_s2)
    data, arm_v = model.createData(), robot.arm_v_indices
    frames = [robot.frame_id(f) for f in robot.gimbal_frames]
    out = np.empty((q.shape[0], arm_v.size))
    pull = np.maximum(np.asarray(wire_tension_N, dtype=float), 0.0)
    for k in range(q.shape[0]):
        jacobians = gimbal_jacobians(robot, data, q[k])
        gimbals = np.array([data.oMf[f].translation for f in frames])
        delta = suspension_xyz[k] - gimbals
        unit = delta / np.linalg.norm(delta, axis=1, keepdims=True)
        wires = np.einsum("kiv,ki->v", jacobians, pull[k][:, None] * unit)
        gravity = pin.computeGeneralizedGravity(model, data, q[k])
        out[k] = (wires - gravity)[arm_v]
    return out


@dataclass(frozen=True)
class RigDisturbance(Outcome):
    """The rig's disturbance along a prescribed arm motion (:func:`predict_rig_disturbance`).

    ``status`` OK: the whole grid; FAILED: stopped (the suspension arms could not follow,
    a non-finite state), ``message`` says when and why.  K recorded samples: ``t`` (K,) s;
    ``force_Nm`` (K, n_arm) N·m, ``d`` at each sample; ``q`` (K, nq), ``v`` (K, nv) the
    prescribed motion with its emulated base; the rig's series and events as
    :class:`dynamics.simulate.GroundResult` (``wire_tension`` N, ``wire_length`` m,
    ``wire_inclination`` rad (K, nw); ``suspension_q``, ``suspension_ref``,
    ``following_error`` (K, 4·ns); ``suspension_xyz`` (K, nw, 3) m in W).
    """

    status: Status
    message: str
    t: np.ndarray
    force_Nm: np.ndarray
    q: np.ndarray
    v: np.ndarray
    suspension_q: np.ndarray
    suspension_ref: np.ndarray
    following_error: np.ndarray
    wire_tension: np.ndarray
    wire_length: np.ndarray
    wire_inclination: np.ndarray
    suspension_xyz: np.ndarray
    events: tuple[SimulationEvent, ...]


def predict_rig_disturbance(robot: RobotModel, rig: RigParams, arms: Sequence[SuspensionArm], t: np.ndarray,
                            a_arm: np.ndarray, q0: np.ndarray, v0: np.ndarray, tensions_N: np.ndarray | None = None,
                            backend: str = "compiled", ideal: bool = False,
                            rig_values: RigValues | None = None) -> RigDisturbance:
    """The rig's disturbance ``d`` along a prescribed arm motion, on the ground rig in 1 g.

    The arm's accelerations ``a_arm`` (K−1, n_arm) rad/s² are held over each step of the
    uniform grid ``t`` (K,) s from ``q0`` (nq,), ``v0`` (nv,) (a plan's arm motion is piecewise
    constant acceleration: RK4 reproduces it exactly); a free-flyer base follows the 0 g base
    equations of that arm motion, as the rig emulates it; the tension servos and the
    suspension servos (references measured from the prescribed gimbals) are integrated as in
    :func:`dynamics.simulate.simulate_ground`, whose other arguments these are.  The step
    ``t[1] − t[0]`` must divide the rig's sampling period.
    """
    t = np.asarray(t, dtype=float)
    a_arm = np.asarray(a_arm, dtype=float)
    n = len(robot.arm_joint_names)
    if t.ndim != 1 or t.size < 2 or not np.all(np.isfinite(t)):
        raise ValueError(f"t has shape {t.shape}: expected finite times (K,) with K >= 2")
    dt = float(t[1] - t[0])
    if dt <= 0.0 or np.abs(np.diff(t) - dt).max() > 1e-9 * max(1.0, abs(float(t[-1]))):
        raise ValueError(f"t must be a uniform grid with a step > 0 s: its steps span "
                         f"{np.diff(t).min()!r}..{np.diff(t).max()!r} s")
    if a_arm.shape != (t.size - 1, n):
        raise ValueError(f"a_arm has shape {a_arm.shape}: expected ({t.size - 1}, {n}), one row per step of t")
    held = TorqueSeries(t[0] + dt * np.arange(t.size - 1), a_arm)   # on the simulator's own grid
    recorder, failure, susp = run_rig(robot, rig, arms, held, (t[0], t[-1]), q0, v0, dt, tensions_N, None, ideal, 1,
                                      backend, rig_values, prescribed=True)
    series = recorder.rig_series(robot, rig.wires, susp)
    return RigDisturbance(**Recorder.outcome(failure), t=recorder.series("t"), force_Nm=series.pop("rig_force"),
                          q=recorder.series("q"), v=recorder.series("v"), **series)
