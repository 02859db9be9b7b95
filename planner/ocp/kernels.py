"""Compiled per-point functions of one robot on one rig in 0 g, for the OCP.

A *point* is ``z = (q, v_arm, a_arm)``: a configuration (Pinocchio layout), the arm
joint rates (rad/s) and the arm accelerations (rad/s²) held over an interval.
At a point the OCP needs every limited quantity of the limits table
(:mod:`planner.limits`) that is not a decision variable itself, from three kernels:

- ``torque``: the DD torques (0 g inverse dynamics; for a free-floating base with zero
  momentum and the base acceleration from the base rows), which the effort cost needs
  at every point whether or not their limit can bind;
- ``rig``: the rig's response (suspension joints, rates, accelerations and actuator
  efforts by closed-form IK and suspension-arm RNEA, gimbal heights, the wire
  inclination the servos' one-period lag gives, the tension the tension loop
  predicts), which the OCP evaluates only while some rig limit can bind
  (:mod:`planner.ocp.screen`).  The rig's scalars (:func:`rig_parameters`) are an
  input, so another suspension height, period or tension compiles nothing;
- ``collision``: the smooth distances of the collision families' pairs (knot rows;
  :mod:`planner.ocp.row_kernels`, whose derivatives are compiled only when first needed).

The rig and collision kernels are :class:`~planner.ocp.row_kernels.RowKernel` s.

The explicit *step* integrates one interval of constant arm acceleration: arm joints
exactly, the base pose with the trapezoid rule on SE(3) of the zero-momentum base
velocity (which depends on the arm joints only, so the step is explicit).  The *reach*
kernel gives the end effectors' positions for the goal rows, with their Jacobian and
curvature (in CasADi's virtual machine they cost 0.4 ms of a warm 4-knot re-solve).

Each function is generated from the symbolic twin and compiled once to C
(:func:`planner.compiled.compiled`, found again by a hash of its graph); where no C
compiler is available the SX functions themselves are used.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from dynamics.errors import CompileError
from dynamics.rig_symbolic import rig_kinematics, zero_momentum_dynamics
from dynamics.symbolic import SymbolicModel
from planner.compiled import compiled, load, read_recipe, recipe_key, reverse_sweep, write_recipe
from planner.limits import COLLISION_QUANTITIES, Limit, Quantity
from planner.ocp.row_kernels import (
    RowKernel,
    collision_function,
    collision_recipe_parts,
    lazy_collision_derivatives,
)
from planner.setup import Setup

__all__ = ["DECISION_QUANTITIES", "PointKernels", "point_kernels", "rig_parameters"]

RowLayout = list[list[Any]]
"""A row kernel's layout as its recipe stores it (JSON): ``[[quantity value, [start, stop]], ...]``."""

DECISION_QUANTITIES = (Quantity.ARM_POSITION, Quantity.ARM_SPEED)
"""Quantities that are decision variables of the OCP: their limits are variable bounds."""


def rig_parameters(setup: Setup) -> np.ndarray:
    """The rig kernel's parameter input: the rig's sampling period (s), the suspension height
    (m), then per wire the tension servo's ripple gain (kg: N of tension per m/s² of pay-out
    acceleration, each wire's own servo) and the nominal tension (N)."""
    rig = setup.rig
    return np.concatenate([[rig.sample_period_s, rig.suspension_height_m], setup.rig_values.loops.ripple_gain_kg,
                           np.asarray(setup.nominal_tensions_N, dtype=float)])


def _point_quantities(limits: Sequence[Limit]) -> tuple[tuple[Quantity, ...], tuple[Quantity, ...]]:
    """The point's quantities in table order: interval quantities (second order in the timing:
    they depend on ``a``; the DD torques first), then knot quantities (path and speed)."""
    seen = [Quantity.ARM_TORQUE] + [entry.quantity for entry in limits]
    unique = [q for i, q in enumerate(seen) if q not in seen[:i] and q not in DECISION_QUANTITIES]
    return tuple(q for q in unique if q.order == 2), tuple(q for q in unique if q.order < 2)


class PointKernels:
    """The per-point functions (of ``z`` (nq + 2n,), ``r`` = :func:`rig_parameters`):

    - ``torque(z)``: the DD torques (n,), with its Jacobian; ``torque_vjp(z, μ)`` its reverse sweep.
    - ``row_kernels``: the :class:`~planner.ocp.row_kernels.RowKernel` s of the rig quantities
      (``"rig"``: interval quantities then knot quantities) and of the collision families
      (``"collision"``), each where the limits name one of its quantities; ``torque_rows`` the
      torque kernel's slice.
    - ``step(z, h)``: configuration and arm rates after ``h`` s, with its Jacobian;
      ``step_vjp(z, h, μ)`` its reverse sweep.
    - ``velocity(q, v_arm)``: the full velocity (base velocity from zero momentum).
    - ``gauss_newton(J_start, J_end, w)``: a stage's Gauss-Newton block (:func:`_gauss_newton_stage`).
    - ``reach(q)``: the positions (m, world frame) of the end effectors ``reach_frames``, three rows
      each, with its Jacobian; ``reach_curvature(q, λ)`` the Hessian of ``λᵀreach``.

    ``interval`` and ``knot`` list the point's quantities (the torques first); ``parameters``
    is this setup's ``r``; ``sym`` the robot's symbolic twin in 0 g.  With a warm kernel cache
    the functions are loaded by their recipe (:mod:`planner.compiled`) without building their
    graphs (~0.2 s).
    """

    def __init__(self, setup: Setup, limits: Sequence[Limit], compile_kernels: bool):
        self._robot = robot = setup.robot
        self._sym: SymbolicModel | None = None
        n = len(robot.arm_joint_names)
        self.parameters = rig_parameters(setup)
        self.interval, self.knot = _point_quantities(limits)
        self.n_wires = len(robot.gimbal_frames)
        self.compiled = compile_kernels
        recipe = _recipe(setup, self.interval + self.knot) if compile_kernels else ""
        found = read_recipe("ocp_kernels", recipe) if recipe else None
        if found is not None:
            functions = {name: load(path, [name])[name] for name, path in found["libraries"].items()}
            meta = found["meta"]
        else:
            functions, meta, libraries = self._generate(setup)
            if recipe and self.compiled:
                write_recipe("ocp_kernels", recipe, libraries, meta)
        self.torque_rows = {Quantity.ARM_TORQUE: slice(0, n)}
        self.row_kernels = tuple(self._row_kernel(setup, functions, kind, rows, n_interval, recipe)
                                 for kind, rows, n_interval in meta["kernels"])
        self.torque, self.torque_vjp = functions["ocp_torque"], functions["ocp_torque_vjp"]
        self.step, self.step_vjp = functions["ocp_step"], functions["ocp_step_vjp"]
        self.velocity, self.gauss_newton = functions["ocp_velocity"], functions["ocp_gauss_newton"]
        self.reach_frames = robot.ee_frames
        self.reach, self.reach_curvature = functions["ocp_reach"], functions["ocp_reach_curvature"]

    def _row_kernel(self, setup: Setup, functions: dict[str, ca.Function], kind: str, rows: RowLayout,
                    n_interval: int, recipe: str) -> RowKernel:
        """The :class:`RowKernel` ``kind`` of the loaded or generated ``functions``."""
        slices = {Quantity(tuple(value)): slice(int(bounds[0]), int(bounds[1])) for value, bounds in rows}
        if kind == "rig":
            def derive() -> tuple[ca.Function, ca.Function]:
                return functions["ocp_rig"], functions["ocp_rig_vjp"]
            return RowKernel(kind, functions["ocp_rig"], slices, n_interval, derive)
        derive_collision = lazy_collision_derivatives(setup, lambda: self.sym, list(slices), self.parameters.size,
                                                      recipe, self.compiled)
        return RowKernel(kind, functions["ocp_collision"], slices, n_interval, derive_collision)

    @property
    def sym(self) -> SymbolicModel:
        """The robot's symbolic twin in 0 g."""
        if self._sym is None:
            self._sym = SymbolicModel(self._robot.with_gravity(0.0))
        return self._sym

    def _generate(self, setup: Setup) -> tuple[dict[str, ca.Function], dict[str, object], dict[str, Path]]:
        """The functions built from the twin (compiled where a compiler is), their row layout, and
        their libraries."""
        robot, sym = setup.robot, self.sym
        nq, n = robot.model.nq, len(robot.arm_joint_names)
        q, v_arm, a_arm = ca.SX.sym("q", nq), ca.SX.sym("v", n), ca.SX.sym("a", n)
        z = ca.vertcat(q, v_arm, a_arm)
        r = ca.SX.sym("r", self.parameters.size)
        nw = self.n_wires
        period, height, ripple, nominal = r[0], r[1], r[2:2 + nw], r[2 + nw:]
        motion = zero_momentum_dynamics(sym, robot, q, v_arm, a_arm)
        rig_quantities = [quantity for quantity in self.interval + self.knot
                          if quantity is not Quantity.ARM_TORQUE and quantity not in COLLISION_QUANTITIES]
        collision_quantities = [quantity for quantity in self.knot if quantity in COLLISION_QUANTITIES]
        functions: dict[str, ca.Function] = {}
        libraries: dict[str, Path] = {}
        build = self._compiler(functions, libraries)
        build(ca.Function("ocp_torque", [z], [motion.tau]), True, True)
        kernels: list[tuple[str, RowLayout, int]] = []
        if rig_quantities:
            rig_motion = rig_kinematics(sym, robot, setup.arms, q, v_arm, a_arm, motion.qdot)
            g, g_dot = rig_motion.g, rig_motion.g_dot
            horizontal_speed = ca.sqrt(g_dot[0, :] ** 2 + g_dot[1, :] ** 2 + 1e-12)
            expressions: dict[Quantity, ca.SX] = {
                Quantity.SUSPENSION_ACCELERATION: rig_motion.sigma_ddot, Quantity.SUSPENSION_EFFORT: rig_motion.force,
                Quantity.WIRE_TENSION: nominal - ripple * rig_motion.g_ddot[2, :].T,   # pay-out ℓ = H − g_z
                Quantity.SUSPENSION_POSITION: rig_motion.sigma, Quantity.SUSPENSION_SPEED: rig_motion.sigma_dot,
                Quantity.GIMBAL_HEIGHT: g[2, :].T, Quantity.WIRE_INCLINATION: (period * horizontal_speed
                                                                               / (height - g[2, :])).T}
            missing = [quantity.key for quantity in rig_quantities if quantity not in expressions]
            if missing:
                raise ValueError(f"the OCP's point kernels cannot evaluate the quantities {missing}")
            build(ca.Function("ocp_rig", [z, r], [ca.vertcat(*[expressions[q] for q in rig_quantities])]), True, True)
            kernels.append(("rig", *_layout([(quantity, int(expressions[quantity].numel()))
                                             for quantity in rig_quantities])))
        if collision_quantities:
            fun = collision_function(setup, sym, collision_quantities, self.parameters.size, "ocp_collision")
            build(fun, False, False)
            sizes = [(quantity, len(setup.collision.labels(quantity.key))) for quantity in collision_quantities]
            kernels.append(("collision", *_layout(sizes)))
        h = ca.SX.sym("h")
        arm_q = robot.arm_q_indices.tolist()
        q_next = ca.SX(q)
        q_next[arm_q] = q[arm_q] + h * v_arm + h**2 / 2 * a_arm
        v_next = v_arm + h * a_arm
        if robot.floating:
            base_velocity = ca.Function("base_velocity", [q, v_arm], [motion.v_base])
            increment = h * (base_velocity(q, v_arm) + base_velocity(q_next, v_next)) / 2
            q_next[:7] = sym.integrate()(q, ca.vertcat(increment, ca.SX.zeros(n)))[:7]
        build(ca.Function("ocp_step", [z, h], [ca.vertcat(q_next, v_next)]), True, True)
        build(ca.Function("ocp_velocity", [q, v_arm], [motion.v]), False, False)
        reach = ca.vertcat(*[sym.frame_position(frame)(q) for frame in robot.ee_frames])
        build(ca.Function("ocp_reach", [q], [reach]), True, False)
        weights = ca.SX.sym("lam", reach.numel())
        build(ca.Function("ocp_reach_curvature", [q, weights], [ca.densify(ca.hessian(ca.dot(weights, reach), q)[0])]),
              False, False)
        torque_columns = ca.jacobian_sparsity(motion.tau, z).get_col()
        build(_gauss_newton_stage(nq, n, sorted(set(torque_columns))), False, False)
        return functions, {"kernels": kernels}, libraries

    def _compiler(self, functions: dict[str, ca.Function], libraries: dict[str, Path]
                  ) -> Callable[[ca.Function, bool, bool], None]:
        """A builder that puts ``fun`` (compiled, or itself without a compiler) and its reverse
        sweep ``<name>_vjp`` (``reverse``) into ``functions``, their library into ``libraries``."""
        def build(fun: ca.Function, with_jacobian: bool, reverse: bool) -> None:
            name = fun.name()
            if self.compiled:
                try:
                    library = compiled(fun, with_jacobian=with_jacobian, reverse=reverse)
                    functions.update(library.functions)
                    libraries.update({member: library.path for member in library.functions})
                    return
                except CompileError:
                    self.compiled = False
            functions[name] = fun
            if reverse:
                functions[f"{name}_vjp"] = reverse_sweep(fun)
        return build


    @staticmethod
    def mapped_jacobians(fun: ca.Function, count: int, *args: ca.MX | ca.DM) -> list[ca.MX]:
        """Dense Jacobians of ``fun``'s first output w.r.t. its first input at ``count`` points
        (the columns of ``args``): the list of ``count`` blocks."""
        evaluated = fun.jacobian().map(count)(*args, ca.MX(fun.size1_out(0), count))
        block = evaluated[0] if isinstance(evaluated, (list, tuple)) else evaluated
        return ca.horzsplit(ca.densify(block), fun.size1_in(0))


def _layout(sizes: list[tuple[Quantity, int]]) -> tuple[RowLayout, int]:
    """A row kernel's layout of its quantities' ``sizes`` in order: ``[[value, [start, stop]], ...]``
    and the rows of its interval quantities (order 2), which come first."""
    rows: RowLayout = []
    offset = n_interval = 0
    for quantity, size in sizes:
        rows.append([list(quantity.value), [offset, offset + size]])
        offset += size
        n_interval = offset if quantity.order == 2 else n_interval
    return rows, n_interval


def _gauss_newton_stage(nq: int, n: int, columns: Sequence[int]) -> ca.Function:
    """``(J_start, J_end, w) -> H`` (nw, nw): the Gauss-Newton block ``Σ (w∘J S)ᵀ(w∘J S)`` of a
    stage's torque residuals, ``J_start`` (n, nz) the torque Jacobian at its interval's start
    ``(q, v, a)`` and ``J_end`` at the end of the interval before ``(q, v, p)`` (zeros at the first
    stage; the last stage's ``(nx, nx)`` block is the top left of one with ``J_start`` zero), ``w``
    (n,) the residuals' weights; ``S`` places ``z`` in the stage variables ``(q, v, p, a)``.

    Only the Jacobians' ``columns`` that can be nonzero enter (a free-floating base's pose does not
    move the 0 g torques).  Each Gram matrix is a loop over its columns of one small function
    (``Jᵀ(w²∘J e_j)``), not straight-line code: the unrolled one (dual-arm: 50k instructions, some
    400 kB of machine code) ran at the speed of the instruction cache, 0.38 ms more in a warm
    4-knot re-solve's five Hessians."""
    nx, nz, m = nq + 2 * n, nq + 2 * n, len(columns)
    jacobian, squares, column = ca.SX.sym("J", n, m), ca.SX.sym("w2", n), ca.SX.sym("e", n)
    gram = ca.Function("ocp_gauss_newton_column", [jacobian, squares, column],
                       [ca.mtimes(jacobian.T, squares * column)]).map(m, [True, True, False], [False])
    stage_index = list(range(nq + n)) + list(range(nx, nx + n))      # z = (q, v, a) in (q, v, p, a)
    at_start = [stage_index[c] for c in columns]
    before = [i for i, c in enumerate(columns) if c < nx]                # (q, v, p) of the interval before
    gram_start, gram_end = ca.SX.sym("G_start", m, m), ca.SX.sym("G_end", m, m)
    block = ca.SX(nx + n, nx + n)
    block[at_start, at_start] = gram_start
    block[[columns[i] for i in before], [columns[i] for i in before]] += gram_end[before, before]
    place = ca.Function("ocp_gauss_newton_place", [gram_start, gram_end], [ca.densify(block)])
    start, end, weights = ca.MX.sym("J_start", n, nz), ca.MX.sym("J_end", n, nz), ca.MX.sym("w", n)
    used_start, used_end, w2 = start[:, list(columns)], end[:, list(columns)], weights * weights
    return ca.Function("ocp_gauss_newton", [start, end, weights],
                       [place(gram(used_start, w2, used_start), gram(used_end, w2, used_end))])


RECIPE_MODULES = ("planner.ocp.kernels", "planner.ocp.row_kernels", "planner.compiled", "dynamics.rig_symbolic",
                  "dynamics.symbolic", "dynamics.suspension", "dynamics.collision", "dynamics.smooth_distance")
"""The modules the kernels' graphs are built by (their source enters the recipe's key)."""


def _recipe(setup: Setup, quantities: Sequence[Quantity]) -> str:
    """The kernels' recipe key: the robot in 0 g, its arm and gimbal layout, the suspension arms,
    the point's quantities, the rig parameters' count, the collision model (where the quantities
    name a collision family) and the building modules' source."""
    robot = setup.robot
    arms = [(repr(arm.params), repr(arm.mount), arm.height_m, arm.name, arm.gravity_m_s2, arm.frame_names,
             arm.model.saveToString()) for arm in setup.arms]
    parts = [robot.with_gravity(0.0).saveToString(), robot.arm_q_indices.tolist(), robot.arm_v_indices.tolist(),
             robot.arm_joint_names, robot.gimbal_frames, robot.ee_frames, robot.floating, arms,
             [q.value for q in quantities],
             rig_parameters(setup).size]
    if any(quantity in COLLISION_QUANTITIES for quantity in quantities):
        parts += collision_recipe_parts(setup)
    return recipe_key(parts, RECIPE_MODULES)


_MEMO_SIZE = 4
_MEMO: dict[tuple[int, tuple[str, ...], bool], tuple[Setup, PointKernels]] = {}


def point_kernels(setup: Setup, limits: Sequence[Limit], compile_kernels: bool) -> PointKernels:
    """The :class:`PointKernels` of ``setup``, built once per setup object in a process (another
    grid, duration, weights or goal of the same set-up reuses them)."""
    key = (id(setup), tuple(entry.name for entry in limits), compile_kernels)
    held = _MEMO.get(key)
    if held is None or held[0] is not setup:
        if len(_MEMO) >= _MEMO_SIZE:
            _MEMO.pop(next(iter(_MEMO)))
        held = _MEMO[key] = (setup, PointKernels(setup, limits, compile_kernels))
    return held[1]
