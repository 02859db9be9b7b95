"""A plan's trajectory on any time grid, with its 0 g inverse dynamics.

Between knots the arm joints move with the plan's constant accelerations
(exact).  A free-floating base follows from zero momentum: its velocity is
``v_b = −M_bb⁻¹ M_bm v_m``, its acceleration comes from the base rows of the 0 g
equations, and its pose is interpolated on SE(3) between the knots (the OCP
integrates it with the trapezoid rule).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from dynamics.robot import RobotModel
from planner.plan import Plan


@dataclass(frozen=True)
class Samples:
    """The trajectory at K times: ``t`` (K,) s; ``q`` (K, nq), ``v`` (K, nv),
    ``a`` (K, nv) in Pinocchio's layout; ``tau`` (K, n_arm) N·m, 0 g inverse dynamics."""

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    tau: np.ndarray


def sample_plan(plan: Plan, robot: RobotModel, times: np.ndarray) -> Samples:
    """The plan at ``times`` (s, inside [0, duration]); after the end the robot rests."""
    model = robot.with_gravity(0.0)
    data = model.createData()
    times = np.asarray(times, dtype=float)
    knots, n_int = plan.t_knots, plan.a_arm.shape[0]
    arm_q, arm_v = robot.arm_q_indices, robot.arm_v_indices
    q_out = np.empty((times.size, model.nq))
    v_out = np.empty((times.size, model.nv))
    a_out = np.empty((times.size, model.nv))
    tau_out = np.empty((times.size, arm_v.size))
    v_arm_knots = plan.v_knots[:, arm_v]
    for i, t in enumerate(times):
        k = int(np.clip(np.searchsorted(knots, t, side="right") - 1, 0, n_int - 1))
        dt = min(max(t - knots[k], 0.0), knots[k + 1] - knots[k])
        resting = t > knots[-1]
        a_arm = np.zeros(arm_v.size) if resting else plan.a_arm[k]
        q = plan.q_knots[k].copy()
        if robot.floating:
            fraction = dt / (knots[k + 1] - knots[k])
            q = pin.interpolate(model, plan.q_knots[k], plan.q_knots[k + 1], fraction)
        q[arm_q] = plan.q_knots[k, arm_q] + v_arm_knots[k] * dt + 0.5 * plan.a_arm[k] * dt**2
        v_arm = np.zeros(arm_v.size) if resting else v_arm_knots[k] + plan.a_arm[k] * dt
        v, a, tau = zero_momentum_inverse_dynamics(robot, model, data, q, v_arm, a_arm)
        q_out[i], v_out[i], a_out[i], tau_out[i] = q, v, a, tau
    return Samples(t=times, q=q_out, v=v_out, a=a_out, tau=tau_out)


def zero_momentum_inverse_dynamics(robot: RobotModel, model: pin.Model, data: pin.Data, q: np.ndarray,
                                   v_arm: np.ndarray, a_arm: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Full v, a and arm torques (0 g) for arm rates/accelerations; a floating base
    keeps zero momentum and feels no external force."""
    arm_v = robot.arm_v_indices
    if not robot.floating:
        v, a = v_arm.copy(), a_arm.copy()
        return v, a, pin.rnea(model, data, q, v, a)[arm_v].copy()
    mass = pin.crba(model, data, q)
    mass = np.triu(mass) + np.triu(mass, 1).T
    v = np.concatenate([-np.linalg.solve(mass[:6, :6], mass[:6, 6:] @ v_arm), v_arm])
    nle = pin.nonLinearEffects(model, data, q, v)
    a = np.concatenate([-np.linalg.solve(mass[:6, :6], mass[:6, 6:] @ a_arm + nle[:6]), a_arm])
    return v, a, (mass @ a + nle)[6:]
