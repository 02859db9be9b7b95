"""Kernels of limit rows at a point, for the OCP: the rig's response and the collision distances.

A :class:`RowKernel` is one function ``value(z, r)`` of a point ``z = (q, v_arm, a_arm)``
and the rig scalars ``r`` (:func:`planner.ocp.kernels.rig_parameters`) whose rows are the
values of some limited quantities: ``rows`` maps each quantity to its slice; the first
``n_interval`` rows are interval quantities (they depend on ``a``: imposed at both ends of
every interval), the others knot quantities.  The OCP evaluates ``value`` at its knots for
every limit (the screen's check and the report) and needs the rows' derivatives
(:meth:`RowKernel.derivatives`: the function with its Jacobian in its library, and its
reverse sweep) only while the screen (:mod:`planner.ocp.screen`) holds one of their quantities.

- ``rig``: suspension joints, rates, accelerations and efforts, gimbal heights, wire
  inclination and tension (:mod:`planner.ocp.kernels`), compiled with its derivatives.
- ``collision``: the smooth distances of every pair of the collision families
  (:func:`dynamics.collision.collision_distances_symbolic`, the suspension height an input):
  knot rows only.  Its value is compiled with the other kernels (dual-arm: 14k SX nodes, a few
  seconds of gcc once); its derivatives only when a plan first brings a collision limit into
  the screen (dual-arm: ~30 s of gcc once per robot and CPU, announced on stderr), because
  most plans keep far from every collision and should not wait for them.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import casadi as ca

from dynamics.collision import collision_distances_symbolic
from dynamics.symbolic import SymbolicModel
from planner.compiled import recipe_functions, reverse_sweep
from planner.limits import Quantity
from planner.setup import Setup

__all__ = ["RowKernel", "collision_function", "collision_recipe_parts",
           "lazy_collision_derivatives"]

Derivatives = tuple[ca.Function, ca.Function]
"""``(f, f_vjp)``: the kernel's function with its Jacobian in its library, ``f_vjp(z, r, μ) = (∂f/∂z)ᵀμ``."""


@dataclass
class RowKernel:
    """One kernel of limit rows: ``kind`` ("rig", "collision"), ``value(z, r)``, ``rows``
    (quantity → slice of the value), ``n_interval`` (rows of interval quantities, first) and
    the builder of its derivatives, called once on first need."""

    kind: str
    value: ca.Function
    rows: dict[Quantity, slice]
    n_interval: int
    derive: Callable[[], Derivatives]
    _derived: Derivatives | None = field(default=None, repr=False)

    @property
    def size(self) -> int:
        """Rows of the kernel."""
        return int(self.value.size1_out(0))

    def derivatives(self) -> Derivatives:
        """The function with its Jacobian and its reverse sweep (built on the first call)."""
        if self._derived is None:
            self._derived = self.derive()
        return self._derived


def collision_function(setup: Setup, sym: SymbolicModel, quantities: Sequence[Quantity], n_parameters: int,
                       name: str) -> ca.Function:
    """``name(z, r)``: the smooth distances (m) of the families ``quantities`` at the configuration
    ``z[:nq]`` with the suspension height ``r[1]`` (m); ``sym`` is the robot's twin in 0 g."""
    robot = setup.robot
    nq, n = robot.model.nq, len(robot.arm_joint_names)
    z, r = ca.SX.sym("z", nq + 2 * n), ca.SX.sym("r", n_parameters)
    distances = collision_distances_symbolic(sym, robot, setup.arms, setup.rig, z[:nq], height_m=r[1],
                                             model=setup.collision)
    return ca.Function(name, [z, r], [ca.vertcat(*[distances[quantity.key][0] for quantity in quantities])])


def collision_recipe_parts(setup: Setup) -> list[object]:
    """What the collision kernel's graph depends on beyond the robot and the rig kernel's: the
    collision model's bodies and pairs (frozen dataclasses with exact reprs)."""
    model = setup.collision
    return [model.links, model.wires, model.beams, sorted(model.families.items())]


DERIVATIVES_NAME = "ocp_collision_derivatives"


def lazy_collision_derivatives(setup: Setup, sym: Callable[[], SymbolicModel], quantities: Sequence[Quantity],
                               n_parameters: int, recipe: str, compile_kernels: bool) -> Callable[[], Derivatives]:
    """The builder of the collision kernel's derivatives: loaded by ``recipe`` where the kernel
    cache has them, else generated from the twin and compiled (once), or the SX functions
    themselves without a compiler."""
    def derive() -> Derivatives:
        def build() -> list[ca.Function]:
            return [collision_function(setup, sym(), quantities, n_parameters, DERIVATIVES_NAME)]
        if compile_kernels:
            functions = recipe_functions(DERIVATIVES_NAME, [recipe], (), build, with_jacobian=True, reverse=True)
            return functions[DERIVATIVES_NAME], functions[f"{DERIVATIVES_NAME}_vjp"]
        fun = build()[0]
        return fun, reverse_sweep(fun)
    return derive
