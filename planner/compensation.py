"""The rig's motor schedule: the planned torques minus the disturbance the rig is predicted to add.

On the rig the DD motors must apply ``tau_rig = tau_plan − d``, where ``d`` is the rig's
generalised force on the arm (:mod:`dynamics.disturbance`: wire pulls less gravity; zero on
an ideal rig), so that the arm moves on the ground as it would in space under ``tau_plan``.
``d`` is predicted along the planned motion (the rig model's tension and suspension servos
integrated with the arm's motion prescribed: :func:`dynamics.disturbance.predict_rig_disturbance`)
and the schedule replayed open loop on the rig model.  Measured on dual-arm-reach (4 s): the
replay lands 5e-9 rad from space (0.15 rad uncompensated) for 0.068 N·m of extra torque;
re-predicting along the replay (``rounds``) changes nothing at that level, but is there for a
rig model whose disturbance depends strongly on the motion.  The result is only as good as the
rig model (DESIGN.md §2), each wire's own tension servo included (:attr:`planner.setup.Setup.rig_values`):
the verification reports the worst case over the scenario's declared rig uncertainty.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dynamics.disturbance import predict_rig_disturbance
from dynamics.simulate import GroundResult, TorqueSeries, simulate_ground
from planner.setup import Setup


@dataclass(frozen=True)
class RigFeedforward:
    """A motor schedule for the rig on the uniform grid ``t`` (K,) s, each value held over its step.

    - tau_plan: the planned torques (K−1, n) N·m (what space needs).
    - tau_rig: what the rig's DD motors apply (K−1, n) N·m.
    - ground: the open-loop replay of ``tau_rig`` on the rig model (every 1 ms step recorded).
    - predictions: rig simulations spent (the prediction along the plan, then re-predictions).
    - problems: what kept the schedule from being compensated (a prediction that stopped), empty
      where none did; the verification fails on them.
    """

    t: np.ndarray
    tau_plan: np.ndarray
    tau_rig: np.ndarray
    ground: GroundResult
    predictions: int
    problems: tuple[str, ...] = ()

    @property
    def extra_torque_Nm(self) -> np.ndarray:
        """Largest |tau_rig − tau_plan| per joint, N·m, (n,)."""
        return np.abs(self.tau_rig - self.tau_plan).max(axis=0)


def held(values: np.ndarray) -> np.ndarray:
    """Per-step values (K−1, ...) from samples at the K grid points: the mean of each step's ends."""
    return 0.5 * (values[:-1] + values[1:])


def rig_feedforward(setup: Setup, t: np.ndarray, tau_plan: np.ndarray, a_arm: np.ndarray, q0: np.ndarray,
                    v0: np.ndarray, rounds: int = 0) -> RigFeedforward:
    """``tau_rig`` for the planned torques ``tau_plan`` (K−1, n) N·m of the planned arm accelerations
    ``a_arm`` (K−1, n) rad/s², both held over the steps of the grid ``t`` (K,) s from ``q0``, ``v0``,
    on the set-up's rig model (its run-time values, wire by wire); ``rounds`` re-predictions along
    the replay."""
    robot, rig, values = setup.robot, setup.rig, setup.rig_values
    span, dt = (0.0, float(t[-1])), float(t[1] - t[0])
    prediction = predict_rig_disturbance(robot, rig, setup.arms, t, a_arm, q0, v0, tensions_N=setup.nominal_tensions_N,
                                         rig_values=values)
    disturbance = prediction.force_Nm if prediction.ok else np.zeros((t.size, tau_plan.shape[1]))
    problems = () if prediction.ok else (f"the rig's disturbance prediction stopped ({prediction.message}): the "
                                         "motor schedule is the planned torques, uncompensated",)

    def replay(tau: np.ndarray) -> GroundResult:
        return simulate_ground(robot, rig, setup.arms, TorqueSeries(t[:-1], tau), span, q0, v0, dt=dt,
                               tensions_N=setup.nominal_tensions_N, rig_values=values)

    tau = tau_plan - held(disturbance)
    ground = replay(tau)
    predictions = 1
    while predictions <= rounds and ground.ok:
        tau = tau_plan - held(ground.rig_force)
        ground = replay(tau)
        predictions += 1
    return RigFeedforward(t=t, tau_plan=np.asarray(tau_plan), tau_rig=tau, ground=ground, predictions=predictions,
                          problems=problems)
