"""What the OCP is asked: settings, end conditions, and the option sets of its solvers.

Durations in s; weights dimensionless.  The limits themselves are not settings:
they come from the limits table (:mod:`planner.limits`) and the scenario.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

MIN_TIME_REGULARIZATION = 1e-3
"""Minimum time: weight of the effort, attitude and smoothness terms beside T (s),
small enough that T decides, large enough to keep the optimum unique."""

IPOPT_WARM_START_OPTIONS: dict[str, Any] = {"ipopt.warm_start_init_point": "yes", "ipopt.mu_init": 1e-5,
                            "ipopt.warm_start_bound_push": 1e-9, "ipopt.warm_start_slack_bound_push": 1e-9,
                            "ipopt.warm_start_mult_bound_push": 1e-9, "ipopt.mu_strategy": "monotone"}
"""IPOPT's warm-start mode for a re-solve from a previous primal-dual solution."""

FATROP_TOLERANCE = 1e-6
"""fatrop's overall NLP error at convergence (as IPOPT's ``tol``)."""

FATROP_WARM_START_OPTIONS: dict[str, Any] = {"mu_init": 1e-7, "bound_push": 1e-9, "tolerance": 1e-5}
"""fatrop from a previous solution: it takes the primal point only (CasADi 3.8's interface hands
fatrop no multipliers, ``lam_x0``/``lam_g0`` are ignored; the equality multipliers start as
fatrop's least-squares estimate there), so the barrier starts small and the point is not pushed
off its active bounds; a re-solve stops at an NLP error of 1e-5 (the end conditions are still
checked to 1e-5 and every limit on the 1 ms grid by verification).  Measured for a 1 cm shift of the dual-arm
targets: 5 iterations (7 at 1e-6), against 13 cold."""

SOLVERS = ("auto", "fatrop", "ipopt")
HESSIANS = ("auto", "gauss-newton", "limited-memory")


@dataclass(frozen=True)
class OCPSettings:
    """Horizon, weights and solver choice of the OCP (filled from a scenario).

    - duration_s: manoeuvre duration in s, None for minimum time; knots: intervals N.
    - weight_effort, weight_base_attitude, weight_smoothness: cost weights (≥ 0).
    - max_iterations: iteration cap of either solver.
    - solver: "auto" (fatrop for a fixed duration, IPOPT if fatrop does not converge; IPOPT for
      minimum time), "fatrop" or "ipopt".
    - hessian_approximation: "auto" (Gauss-Newton for a fixed duration, L-BFGS for minimum time),
      "gauss-newton" (fixed duration only) or "limited-memory" (IPOPT only).  Minimum time makes
      limits active, whose curvature Gauss-Newton leaves out: L-BFGS took 42 iterations (1.7 s) on
      the dual-arm minimum-time reach, Gauss-Newton 64 (6.5 s).
    - compile_kernels: compile the per-point kernels with gcc (else CasADi's VM).
    - screen_limits: for a fixed duration, impose only the limits that can bind and bring in
      any the plan misses at the knots (:mod:`planner.ocp.screen`); False: every limit from the start.
    """

    duration_s: float | None
    knots: int
    weight_effort: float = 1.0
    weight_base_attitude: float = 10.0
    weight_smoothness: float = 0.01
    max_iterations: int = 500
    solver: str = "auto"
    hessian_approximation: str = "auto"
    compile_kernels: bool = True
    screen_limits: bool = True

    def __post_init__(self) -> None:
        if self.solver not in SOLVERS:
            raise ValueError(f"OCPSettings.solver = {self.solver!r}: allowed {', '.join(map(repr, SOLVERS))}")
        if self.hessian_approximation not in HESSIANS:
            raise ValueError(f"OCPSettings.hessian_approximation = {self.hessian_approximation!r}: allowed "
                             f"{', '.join(map(repr, HESSIANS))}")
        if self.duration_s is None and self.hessian_approximation == "gauss-newton":
            raise ValueError("OCPSettings.hessian_approximation = 'gauss-newton': minimum time (duration None) "
                             "allows 'auto' or 'limited-memory'")
        quasi_newton = self.hessian_approximation == "limited-memory" or self.duration_s is None
        if self.solver == "fatrop" and quasi_newton:
            raise ValueError("OCPSettings.solver = 'fatrop': needs a fixed duration and the Gauss-Newton Hessian")

    @property
    def minimum_time(self) -> bool:
        return self.duration_s is None

    @property
    def quasi_newton(self) -> bool:
        """True where the Hessian is L-BFGS (IPOPT only)."""
        return self.hessian_approximation == "limited-memory" or self.minimum_time


@dataclass(frozen=True)
class Goal:
    """End conditions: arm joint targets (indices into the arm vector, values in rad),
    end-effector position targets (frame name → W position in m) and waypoints."""

    joints: dict[int, float]
    positions: dict[str, np.ndarray]
    waypoints: tuple[tuple[int, np.ndarray], ...] = ()
    """(knot index, arm-joint vector in rad) the path passes through."""

    @property
    def keys(self) -> tuple[tuple[int, ...], tuple[str, ...]]:
        """Which joints and frames are targets (the structure a built OCP is fixed to)."""
        return tuple(self.joints), tuple(self.positions)

    def target_vector(self) -> np.ndarray:
        """The target values as the NLP parameter vector's head: joints (rad), then positions (m)."""
        values = [np.array([self.joints[i] for i in self.joints], dtype=float)]
        values += [np.asarray(self.positions[f], dtype=float) for f in self.positions]
        return np.concatenate(values)
