"""The optimal-control problem: a stage-wise NLP on the symbolic twin, solved by fatrop or IPOPT.

- :mod:`~planner.ocp.settings`: :class:`OCPSettings`, :class:`Goal`, solver options.
- :mod:`~planner.ocp.kernels`: the compiled per-model kernels (torques, rig quantities, collision
  distances, step, the Gauss-Newton stage block, the end effectors' positions), loaded by their recipe without
  building their graphs.
- :mod:`~planner.ocp.row_kernels`: the kernels of limit rows (rig, collision), their derivatives
  built on first need; :mod:`~planner.ocp.point_rows`: their rows in each stage.
- :mod:`~planner.ocp.guess`: the minimum-jerk initial guess towards a goal posture clear of collisions.
- :mod:`~planner.ocp.layout`: the decision vector and the rows of a stage.
- :mod:`~planner.ocp.bounds`: the NLP's bounds from the limits table.
- :mod:`~planner.ocp.screen`: which limits the NLP imposes (those that can bind; collisions only so).
- :mod:`~planner.ocp.knot_values`: every named limit at the knots in one vector (the screen's check, the reports).
- :mod:`~planner.ocp.transcription`: :class:`ConstantAccelerationCollocation`, which owns
  its NLP: variables, constraints from the limits table, bounds, objective, initial guess.
- :mod:`~planner.ocp.derivatives`: the assembled Jacobian and Gauss-Newton Hessian.
- :mod:`~planner.ocp.problem`: :class:`OCP`, the solvers and :meth:`OCP.solve` (IPOPT where a solve
  starts inside a path limit).

Nothing here is compiled per problem: the NLP and its derivatives are CasADi graphs over the
per-model kernels, handed to fatrop through CasADi's function cache.
"""

from planner.limits import TORQUE_ENVELOPE
from planner.ocp.problem import OCP
from planner.ocp.settings import Goal, OCPSettings
from planner.ocp.transcription import ConstantAccelerationCollocation

__all__ = ["OCP", "TORQUE_ENVELOPE", "ConstantAccelerationCollocation", "Goal", "OCPSettings"]
