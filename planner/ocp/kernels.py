"""Compiled per-point functions of one robot on one rig in 0 g, for the OCP.

A *point* is ``z = (q, v_arm, a_arm)``: a configuration (Pinocchio layout), the arm
joint rates (rad/s) and the arm accelerations (rad/s²) held over an interval.
At a point the OCP needs every limited quantity of the limits table
(:mod:`planner.limits`) that is not a decision variable itself: the DD torques (0 g
inverse dynamics; for a free-floating base with zero momentum and the base
acceleration from the base rows) and the rig's response (suspension joints, rates,
accelerations and actuator efforts by closed-form IK and suspension-arm RNEA, gimbal
heights, the wire inclination the servos' 10 ms lag gives, the tension the tension
loop predicts).  The explicit *step* integrates one interval of constant arm
acceleration: arm joints exactly, the base pose with the trapezoid rule on SE(3) of
the zero-momentum base velocity (which depends on the arm joints only, so the step
is explicit).

Each function is generated from the symbolic twin and compiled once to C, cached
on disk by a hash of its code (:mod:`dynamics.codegen`); where no C compiler is
available the SX functions themselves are used.
"""

from __future__ import annotations

import pathlib
from collections.abc import Callable, Sequence

import casadi as ca

from dynamics.codegen import compiled_library
from dynamics.errors import CompileError
from dynamics.rig_symbolic import rig_kinematics, zero_momentum_dynamics
from dynamics.symbolic import SymbolicModel
from planner.limits import Limit, Quantity
from planner.setup import Setup

__all__ = ["DECISION_QUANTITIES", "PointKernels"]

DECISION_QUANTITIES = (Quantity.ARM_POSITION, Quantity.ARM_SPEED)
"""Quantities that are decision variables of the OCP: their limits are variable bounds."""


def _point_quantities(limits: Sequence[Limit]) -> tuple[tuple[Quantity, ...], tuple[Quantity, ...]]:
    """The kernel's rows, quantity by quantity in table order: interval rows (second order
    in the timing: they depend on ``a``; the DD torques first, for the effort cost), then
    knot rows (path and speed quantities)."""
    seen = [Quantity.ARM_TORQUE] + [entry.quantity for entry in limits]
    unique = [q for i, q in enumerate(seen) if q not in seen[:i] and q not in DECISION_QUANTITIES]
    return tuple(q for q in unique if q.order == 2), tuple(q for q in unique if q.order < 2)


class PointKernels:
    """The per-point functions (all of ``z`` (nq + 2n,) unless said otherwise):

    - ``point(z)``: the interval rows then the knot rows (``interval`` and ``knot`` name their
      quantities, ``rows`` their slices); the knot rows do not depend on ``a``; compiled with
      its Jacobian.
    - ``torque(z)``: the DD torques alone, with its Jacobian (the Gauss-Newton terms).
    - ``point_vjp(z, μ)``: ``(∂point/∂z)ᵀ μ`` by reverse mode.
    - ``step(z, h)``: configuration and arm rates after ``h`` s, with its Jacobian.
    - ``velocity(q, v_arm)``: the full velocity (base velocity from zero momentum).
    """

    def __init__(self, setup: Setup, limits: Sequence[Limit], compile_kernels: bool):
        robot, rig = setup.robot, setup.rig
        self.sym = sym = SymbolicModel(robot.with_gravity(0.0))
        nq, n = robot.model.nq, len(robot.arm_joint_names)
        q, v_arm, a_arm = ca.SX.sym("q", nq), ca.SX.sym("v", n), ca.SX.sym("a", n)
        z = ca.vertcat(q, v_arm, a_arm)
        motion = zero_momentum_dynamics(sym, robot, q, v_arm, a_arm)
        tau = motion.tau
        base_velocity = ca.Function("base_velocity", [q, v_arm], [motion.v_base])
        rig_motion = rig_kinematics(sym, robot, setup.arms, q, v_arm, a_arm, motion.qdot)
        g, g_dot = rig_motion.g, rig_motion.g_dot
        horizontal_speed = ca.sqrt(g_dot[0, :] ** 2 + g_dot[1, :] ** 2 + 1e-12)
        inclination = rig.sample_period_s * horizontal_speed / (rig.suspension_height_m - g[2, :])
        tension = ca.SX(setup.nominal_tensions_N) + rig.tension_loop.ripple_gain_kg * rig_motion.g_ddot[2, :].T
        expressions: dict[Quantity, ca.SX] = {
                       Quantity.ARM_TORQUE: tau, Quantity.SUSPENSION_ACCELERATION: rig_motion.sigma_ddot,
                       Quantity.SUSPENSION_EFFORT: rig_motion.force, Quantity.WIRE_TENSION: tension,
                       Quantity.SUSPENSION_POSITION: rig_motion.sigma, Quantity.SUSPENSION_SPEED: rig_motion.sigma_dot,
                       Quantity.GIMBAL_HEIGHT: g[2, :].T, Quantity.WIRE_INCLINATION: inclination.T}
        self.interval, self.knot = _point_quantities(limits)
        missing = [q.key for q in self.interval + self.knot if q not in expressions]
        if missing:
            raise ValueError(f"the OCP's point kernel cannot evaluate the quantities {missing}")
        self.rows: dict[Quantity, slice] = {}
        offset = 0
        for quantity in self.interval + self.knot:
            size = int(expressions[quantity].numel())
            self.rows[quantity] = slice(offset, offset + size)
            offset += size
        self.n_interval = self.rows[self.knot[0]].start if self.knot else offset
        self.n_wires = len(robot.gimbal_frames)
        point = ca.vertcat(*[expressions[quantity] for quantity in self.interval + self.knot])
        mu = ca.SX.sym("mu", point.numel())
        h = ca.SX.sym("h")
        arm_q = robot.arm_q_indices.tolist()
        q_next = ca.SX(q)
        q_next[arm_q] = q[arm_q] + h * v_arm + h**2 / 2 * a_arm
        v_next = v_arm + h * a_arm
        if robot.floating:
            increment = h * (base_velocity(q, v_arm) + base_velocity(q_next, v_next)) / 2
            q_next[:7] = sym.integrate()(q, ca.vertcat(increment, ca.SX.zeros(n)))[:7]
        self.libraries: list[pathlib.Path] = []
        build = self._compiler(compile_kernels)
        self.point = build(ca.Function("point", [z], [point]), True)
        self.torque = build(ca.Function("torque", [z], [tau]), True)
        self.point_vjp = build(ca.Function("point_vjp", [z, mu], [ca.jtimes(point, z, mu, True)]), False)
        self.step = build(ca.Function("step", [z, h], [ca.vertcat(q_next, v_next)]), True)
        self.velocity = build(ca.Function("velocity", [q, v_arm], [motion.v]), False)
        self.compiled = bool(self.libraries)

    def _compiler(self, compile_kernels: bool) -> Callable[[ca.Function, bool], ca.Function]:
        def build(fun: ca.Function, with_jacobian: bool) -> ca.Function:
            if not compile_kernels:
                return fun
            try:
                path = compiled_library(fun, with_jacobian=with_jacobian)
            except CompileError:
                return fun
            self.libraries.append(path)
            return ca.external(fun.name(), str(path))
        return build

    @staticmethod
    def mapped_jacobians(fun: ca.Function, count: int, *args: ca.MX) -> list[list[ca.MX]]:
        """Dense Jacobians of ``fun``'s first output w.r.t. each input at ``count`` points
        (the columns of ``args``): per input, the list of ``count`` blocks."""
        evaluated = fun.jacobian().map(count)(*args, ca.MX(fun.size1_out(0), count))
        blocks = list(evaluated) if isinstance(evaluated, (list, tuple)) else [evaluated]
        return [ca.horzsplit(ca.densify(b), fun.size1_in(i)) for i, b in enumerate(blocks)]
