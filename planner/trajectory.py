"""A plan's trajectory on any time grid, with its 0 g inverse dynamics.

Between knots the arm joints move with the plan's constant accelerations
(exact).  A free-floating base follows from zero momentum: its velocity is
``v_b = −M_bb⁻¹ M_bm v_m``, its acceleration comes from the base rows of the 0 g
equations, and its pose is interpolated on SE(3) between the knots (the OCP
integrates it with the trapezoid rule).  :func:`sample_plan` evaluates the compiled
twin over all samples at once; :func:`zero_momentum_inverse_dynamics` is the same
physics with Pinocchio, one sample at a time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from dynamics.robot import RobotModel
from planner.motion_kernels import motion_kernel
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
    """The plan at ``times`` (s, inside [0, duration]); after the end the robot rests.  All
    samples at once (:class:`planner.motion_kernels.MotionKernel`)."""
    times = np.asarray(times, dtype=float)
    knots, n_int = plan.t_knots, plan.a_arm.shape[0]
    arm_q, arm_v = robot.arm_q_indices, robot.arm_v_indices
    k = np.clip(np.searchsorted(knots, times, side="right") - 1, 0, n_int - 1)
    length = knots[k + 1] - knots[k]
    dt = np.clip(times - knots[k], 0.0, length)
    resting = times > knots[-1]
    v0, a0, held = plan.v_knots[k][:, arm_v], plan.a_arm[k], dt[:, None]
    q_start = plan.q_knots[k].copy()
    q_start[:, arm_q] = plan.q_knots[k][:, arm_q] + v0 * held + 0.5 * a0 * held**2
    v_arm = np.where(resting[:, None], 0.0, v0 + a0 * held)
    a_arm = np.where(resting[:, None], 0.0, a0)
    steps = _base_steps(robot, plan.q_knots, k, dt / length) if robot.floating else np.zeros((times.size, 6))
    q, v, a, tau = motion_kernel(robot).sample(q_start, steps, v_arm, a_arm)
    return Samples(t=times, q=q, v=v, a=a, tau=tau)


def _base_steps(robot: RobotModel, q_knots: np.ndarray, k: np.ndarray, fraction: np.ndarray) -> np.ndarray:
    """The free-flyer tangent steps (K, 6) ``fraction`` (K,) of the way from knot ``k`` (K,) to the
    next: ``pinocchio.interpolate``'s, from ``pinocchio.difference`` of the knots."""
    model = robot.model
    steps = np.array([pin.difference(model, a, b)[:6] for a, b in zip(q_knots[:-1], q_knots[1:])])
    return steps[k] * fraction[:, None]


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
