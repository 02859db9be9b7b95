"""The robot and the rig along a motion, symbolically (CasADi ``SX``), for planners.

- :func:`zero_momentum_dynamics`: the 0 g motion of a robot driven by its arms: for a
  free-floating base, the base velocity of zero momentum and the base acceleration
  from the base rows with no force on the base; the arm torques.
- :func:`rig_kinematics`: the gimbals in W with their rates and accelerations, the
  suspension joints that keep the wires vertical (closed-form IK), their rates,
  accelerations and actuator efforts (suspension-arm RNEA).

Both are exact directional derivatives of the twin, so the OCP's rows and the
retimer's TOPP-RA coefficients describe the same physics.
"""

from __future__ import annotations

from typing import NamedTuple

import casadi as ca

from dynamics.robot import RobotModel
from dynamics.suspension import SuspensionArm
from dynamics.symbolic import SymbolicModel, configuration_rate

__all__ = ["RigMotion", "ZeroMomentumMotion", "rig_kinematics", "zero_momentum_dynamics"]


class ZeroMomentumMotion(NamedTuple):
    """The 0 g motion of a robot driven by its arms (CasADi expressions).

    - v_base: base velocity (6,) in the base's LOCAL frame, from zero momentum (empty for a fixed base).
    - v, a: full velocity and acceleration (nv,) in Pinocchio's layout; the base acceleration
      from the base rows with no force on the base.
    - tau: arm torques (n,) N·m.
    - qdot: dq/dt (nq,).
    """

    v_base: ca.SX
    v: ca.SX
    a: ca.SX
    tau: ca.SX
    qdot: ca.SX


class RigMotion(NamedTuple):
    """The rig along a motion (CasADi expressions).

    - g, g_dot, g_ddot: gimbal positions (3, nw) in W, m, and their rates and accelerations.
    - sigma, sigma_dot, sigma_ddot: suspension joints (4·ns,) that keep the wires vertical
      (closed-form IK), rad|m, and their rates and accelerations.
    - force: suspension actuator efforts (4·ns,) N·m|N (suspension-arm RNEA).
    """

    g: ca.SX
    g_dot: ca.SX
    g_ddot: ca.SX
    sigma: ca.SX
    sigma_dot: ca.SX
    sigma_ddot: ca.SX
    force: ca.SX


def zero_momentum_dynamics(sym: SymbolicModel, robot: RobotModel, q: ca.SX, v_arm: ca.SX,
                           a_arm: ca.SX) -> ZeroMomentumMotion:
    """0 g motion of ``robot`` (its twin ``sym``) at ``q`` (nq,) with arm rates ``v_arm`` (n,)
    rad/s and accelerations ``a_arm`` (n,) rad/s²."""
    if not robot.floating:
        return ZeroMomentumMotion(ca.SX(0, 1), v_arm, a_arm, sym.rnea()(q, v_arm, a_arm), v_arm)
    mass = sym.crba()(q)
    v_base = -ca.solve(mass[:6, :6], mass[:6, 6:] @ v_arm)
    v = ca.vertcat(v_base, v_arm)
    nle = sym.nonlinear_effects()(q, v)
    a = ca.vertcat(-ca.solve(mass[:6, :6], mass[:6, 6:] @ a_arm + nle[:6]), a_arm)
    tau = (mass @ a + nle)[6:]
    return ZeroMomentumMotion(v_base, v, a, tau, configuration_rate(True, q, v))


def rig_kinematics(sym: SymbolicModel, robot: RobotModel, arms: tuple[SuspensionArm, ...], q: ca.SX,
                   v_arm: ca.SX, a_arm: ca.SX, qdot: ca.SX) -> RigMotion:
    """The rig along the motion ``(q, v_arm, a_arm)`` with configuration rate ``qdot``: rates
    and accelerations are directional derivatives along ``qdot`` and ``a_arm``."""
    g = ca.horzcat(*[sym.frame_position(f)(q) for f in robot.gimbal_frames])
    state, rate_of_state = ca.vertcat(q, v_arm), ca.vertcat(qdot, a_arm)
    g_dot = ca.jtimes(g, q, qdot)
    g_ddot = ca.jtimes(g_dot, state, rate_of_state)
    joints, rates, accelerations, efforts = [], [], [], []
    for i, arm in enumerate(arms):
        s = arm.inverse_kinematics_symbolic(g[:2, 2 * i], g[:2, 2 * i + 1])
        s_dot = ca.jtimes(s, q, qdot)
        s_ddot = ca.jtimes(s_dot, state, rate_of_state)
        joints.append(s)
        rates.append(s_dot)
        accelerations.append(s_ddot)
        efforts.append(SymbolicModel(arm.model).rnea()(s, s_dot, s_ddot))
    return RigMotion(g, g_dot, g_ddot, ca.vertcat(*joints), ca.vertcat(*rates), ca.vertcat(*accelerations),
                     ca.vertcat(*efforts))
