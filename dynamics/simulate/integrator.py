"""The simulator's integrator: one classical Runge-Kutta 4 step, written once.

The same function takes the NumPy step of the ``"numeric"`` backend and builds the
CasADi graph of the ``"compiled"`` one, so both integrate with the same scheme.
Inputs (torques, suspension references) change only at step boundaries, where RK4
needs no smoothness; within a step the right-hand side may depend on time (a reference
that advances inside its sample), so each stage is evaluated at its own time.  A free-flyer base's quaternion
(``x[3:7]``) is renormalised after the step; the scheme keeps its fourth order.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from dynamics.simulate.ops import ArrayOps


def rk4_step(rate: Callable[[Any, Any], Any], t: Any, x: Any, dt: Any, floating: bool, ops: ArrayOps) -> Any:
    """The state after one RK4 step of ``ẋ = rate(t, x)`` from ``x`` (nx,) at time ``t`` over
    ``dt`` s; with ``floating`` the base quaternion ``x[3:7]`` renormalised.  NumPy arrays
    or CasADi expressions, with the matching ``ops``."""
    k1 = rate(t, x)
    k2 = rate(t + dt / 2, x + dt / 2 * k1)
    k3 = rate(t + dt / 2, x + dt / 2 * k2)
    k4 = rate(t + dt, x + dt * k3)
    x_next = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    if not floating:
        return x_next
    return ops.join(x_next[0:3], x_next[3:7] / ops.norm(x_next[3:7]), x_next[7:])
