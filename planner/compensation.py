"""The rig's motor schedule: the planned torques minus the disturbance the rig is predicted to add.

On the rig the DD motors must apply ``tau_rig = tau_plan − d``, where ``d`` is the rig's
generalised force on the arm (:mod:`dynamics.disturbance`: wire pulls less gravity; zero on
an ideal rig), so that the arm moves on the ground as it would in space under
``tau_plan``.  ``d`` depends on the motion itself, so it is predicted along the ground
run that the current schedule produces, and the schedule re-derived, for a bounded
number of rounds; each round is one ground simulation of the rig model on the 1 ms grid.
The result is only as good as the rig model (DESIGN.md §2): a rig whose friction or pulley
inertia differ from the model leaves an error the verification reports as the worst case
over the scenario's declared uncertainty.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dynamics.disturbance import rig_generalized_force
from dynamics.params import RigParams
from dynamics.simulate import GroundResult, TorqueSeries, simulate_ground
from planner.setup import Setup

FEEDFORWARD_ROUNDS = 4
"""Ground simulations spent on re-predicting the disturbance along the rig run."""


@dataclass(frozen=True)
class RigFeedforward:
    """A motor schedule for the rig on the uniform grid ``t`` (K,) s, each value held over its step.

    - tau_plan: the planned torques (K−1, n) N·m (what space needs).
    - tau_rig: what the rig's DD motors apply (K−1, n) N·m.
    - ground: the ground run of ``tau_rig`` on the rig model.
    - rounds: ground simulations spent.
    """

    t: np.ndarray
    tau_plan: np.ndarray
    tau_rig: np.ndarray
    ground: GroundResult
    rounds: int

    @property
    def extra_torque_Nm(self) -> np.ndarray:
        """Largest |tau_rig − tau_plan| per joint, N·m, (n,)."""
        return np.abs(self.tau_rig - self.tau_plan).max(axis=0)


def _ground(setup: Setup, rig: RigParams, t: np.ndarray, tau: np.ndarray, q0: np.ndarray,
            v0: np.ndarray) -> GroundResult:
    return simulate_ground(setup.robot, rig, setup.arms, TorqueSeries(t[:-1], tau), (0.0, float(t[-1])), q0, v0,
                           dt=float(t[1] - t[0]), tensions_N=setup.nominal_tensions_N)


def held(values: np.ndarray) -> np.ndarray:
    """Per-step values (K−1, ...) from samples at the K grid points: the mean of each step's ends."""
    return 0.5 * (values[:-1] + values[1:])


def rig_feedforward(setup: Setup, t: np.ndarray, tau_plan: np.ndarray, q0: np.ndarray, v0: np.ndarray,
                    rig: RigParams | None = None, rounds: int = FEEDFORWARD_ROUNDS) -> RigFeedforward:
    """``tau_rig`` for the planned torques ``tau_plan`` (K−1, n) N·m held on the grid ``t`` (K,) s from
    the state ``q0``, ``v0``, on ``rig`` (default the set-up's rig model)."""
    rig = setup.rig if rig is None else rig
    tau = np.array(tau_plan, dtype=float)
    ground = _ground(setup, rig, t, tau, q0, v0)
    for _ in range(rounds):
        if not ground.ok:
            break
        d = rig_generalized_force(setup.robot, rig, ground.q, ground.wire_tension, ground.suspension_xyz)
        tau = tau_plan - held(d)
        ground = _ground(setup, rig, t, tau, q0, v0)
    return RigFeedforward(t=t, tau_plan=np.asarray(tau_plan), tau_rig=tau, ground=ground, rounds=rounds + 1)
