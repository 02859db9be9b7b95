"""Compiled per-point functions of one robot on one rig in 0 g, for the OCP.

A *point* is ``z = (q, v_arm, a_arm)``: a configuration (Pinocchio layout), the arm
joint rates (rad/s) and the arm accelerations (rad/s²) held over an interval.
At a point the OCP needs the DD torques (0 g inverse dynamics; for a
free-floating base with zero momentum and the base acceleration from the base
rows) and the rig's response: suspension joints, rates, accelerations and
actuator efforts (closed-form IK and suspension-arm RNEA), gimbal heights, the
wire inclination the servos' 10 ms lag gives, and the tension the tension loop
predicts.  The explicit *step* integrates one interval of constant arm
acceleration: arm joints exactly, the base pose with the trapezoid rule on SE(3)
of the zero-momentum base velocity (which depends on the arm joints only, so the
step is explicit).

Each function is generated from the symbolic twin and compiled once to C,
cached on disk by a hash of its code (:mod:`dynamics.symbolic`); where no C
compiler is available the SX functions themselves are used.
"""

from __future__ import annotations

import pathlib

import casadi as ca
import numpy as np
import pinocchio as pin

from dynamics.codegen import compiled_library
from dynamics.params import RigParams
from dynamics.rig_symbolic import rig_kinematics, zero_momentum_dynamics
from dynamics.robot import RobotModel
from dynamics.suspension import SuspensionArm
from dynamics.symbolic import SymbolicModel

__all__ = ["PointKernels"]


class PointKernels:
    """The per-point functions (all of ``z`` (nq + 2n,) unless said otherwise):

    - ``point(z)``: interval rows ``[τ (n) N·m; s̈ (4ns); suspension effort (4ns);
      tension (nw) N]`` then knot rows ``[s (4ns); ṡ (4ns); gimbal z (nw) m;
      inclination (nw) rad]`` (the knot rows do not depend on ``a``); compiled with
      its Jacobian.
    - ``torque(z)``: the DD torques alone, with its Jacobian (the Gauss-Newton terms).
    - ``point_vjp(z, μ)``: ``(∂point/∂z)ᵀ μ`` by reverse mode.
    - ``step(z, h)``: configuration and arm rates after ``h`` s, with its Jacobian.
    - ``velocity(q, v_arm)``: the full velocity (base velocity from zero momentum).
    """

    def __init__(self, robot: RobotModel, arms: tuple[SuspensionArm, ...], rig: RigParams,
                 nominal_tensions_N: np.ndarray, tension_gain_kg: float, compile_kernels: bool):
        model0 = robot.model.copy()
        model0.gravity = pin.Motion.Zero()
        self.sym = sym = SymbolicModel(model0)
        nq, n = model0.nq, len(robot.arm_joint_names)
        q, v_arm, a_arm = ca.SX.sym("q", nq), ca.SX.sym("v", n), ca.SX.sym("a", n)
        z = ca.vertcat(q, v_arm, a_arm)
        v_base, v, _, tau, qdot = zero_momentum_dynamics(sym, robot, q, v_arm, a_arm)
        base_velocity = ca.Function("base_velocity", [q, v_arm], [v_base])
        g, g_dot, g_ddot, s, s_dot, s_ddot, force = rig_kinematics(sym, robot, arms, q, v_arm, a_arm, qdot)
        horizontal_speed = ca.sqrt(g_dot[0, :] ** 2 + g_dot[1, :] ** 2 + 1e-12)
        inclination = rig.sample_period_s * horizontal_speed / (rig.suspension_height_m - g[2, :])
        tension = nominal_tensions_N + tension_gain_kg * g_ddot[2, :].T
        interval = ca.vertcat(tau, s_ddot, force, tension)
        knot = ca.vertcat(s, s_dot, g[2, :].T, inclination.T)
        self.n_suspension, self.n_wires = int(s.numel()), len(robot.gimbal_frames)
        self.n_interval, self.n_knot = int(interval.numel()), int(knot.numel())
        point = ca.vertcat(interval, knot)
        mu = ca.SX.sym("mu", point.numel())
        h = ca.SX.sym("h")
        arm_q = robot.arm_q_indices.tolist()
        q_arm = q[arm_q] + h * v_arm + h**2 / 2 * a_arm
        v_next = v_arm + h * a_arm
        q_next = ca.SX(q)
        q_next[arm_q] = q_arm
        if robot.floating:
            increment = h * (base_velocity(q, v_arm) + base_velocity(q_next, v_next)) / 2
            q_next[:7] = sym.integrate()(q, ca.vertcat(increment, ca.SX.zeros(n)))[:7]
        self.libraries: list[pathlib.Path] = []
        build = self._compiler(compile_kernels)
        self.point = build(ca.Function("point", [z], [point]), True)
        self.torque = build(ca.Function("torque", [z], [tau]), True)
        self.point_vjp = build(ca.Function("point_vjp", [z, mu], [ca.jtimes(point, z, mu, True)]), False)
        self.step = build(ca.Function("step", [z, h], [ca.vertcat(q_next, v_next)]), True)
        self.velocity = build(ca.Function("velocity", [q, v_arm], [v]), False)
        self.compiled = bool(self.libraries)

    def _compiler(self, compile_kernels: bool):
        def build(fun: ca.Function, with_jacobian: bool) -> ca.Function:
            if not compile_kernels:
                return fun
            try:
                path = compiled_library(fun, with_jacobian=with_jacobian)
            except RuntimeError:
                return fun
            self.libraries.append(path)
            return ca.external(fun.name(), str(path))
        return build

    @staticmethod
    def mapped_jacobians(fun: ca.Function, count: int, *args: ca.MX) -> list[list[ca.MX]]:
        """Dense Jacobians of ``fun``'s first output w.r.t. each input at ``count`` points
        (the columns of ``args``): per input, the list of ``count`` blocks."""
        blocks = fun.jacobian().map(count)(*args, ca.MX(fun.size1_out(0), count))
        blocks = blocks if isinstance(blocks, (list, tuple)) else [blocks]
        return [ca.horzsplit(ca.densify(b), fun.size1_in(i)) for i, b in enumerate(blocks)]
