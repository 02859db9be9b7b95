"""One built OCP and its solvers: fatrop for a fixed duration, IPOPT for minimum time and as the fallback.

Why, measured on a 2-core machine for ``dual-arm-reach`` (20 knots):

- IPOPT on the earlier layout (knot variables, implicit trapezoid, exact base-integration
  curvature): 12 iterations, 0.8 s cold; warm re-solve after a 1 cm target shift 4
  iterations, 0.3 s, of which MUMPS took 22 ms an iteration and its symbolic
  factorisation 20 ms a solve.
- The stage-wise layout with IPOPT: 13 iterations, 0.85 s cold; 5, 0.27 s warm.
- The stage-wise layout with fatrop (Riccati-based interior point; its functions are one
  compiled library per problem, :func:`dynamics.codegen.compiled_bundle`): 13 iterations,
  0.35 s cold; 7, 0.18 s warm, of which fatrop's own linear algebra is about 3 ms an iteration.

:meth:`OCP.solve` returns a :class:`~planner.plan.Plan`, never None: a plan that neither
solver converged on, or that misses a limit or an end condition at the knots, is not "ok".
"""

from __future__ import annotations

import time
from typing import Any

import casadi as ca
import numpy as np

from dynamics.codegen import compiled_bundle
from dynamics.errors import CompileError
from planner.ocp.settings import (
    FATROP_TOLERANCE,
    FATROP_WARM_START_OPTIONS,
    IPOPT_WARM_START_OPTIONS,
    Goal,
)
from planner.ocp.transcription import ConstantAccelerationCollocation
from planner.plan import LimitReport, Plan, PlanStatus, SolverStats

END_CONDITION_TOLERANCE = 1e-5
"""Largest violation of an equality (dynamics, start, goal) in a feasible plan."""


class OCP:
    """A transcription's NLP with its solver instances; :meth:`solve` returns a Plan."""

    def __init__(self, transcription: ConstantAccelerationCollocation):
        started = time.perf_counter()
        self.transcription = t = transcription
        self.setup, self.settings, self.robot, self.goal = t.setup, t.settings, t.robot, t.goal
        self.layout, self.x0, self.parameters = t.layout, t.x0, t.parameters
        self.n_variables, self.n_constraints = t.n_variables, t.n_constraints
        self.torque_bound = t.torque_bound
        # the shared Crocoddyl side-by-side (../shared/bench) reads these three
        self._constraints, self._report_fn, self._derivatives = t.constraints, t.report_fn, t.derivatives
        self._make_solvers()
        self.build_time_s = t.build_time_s + time.perf_counter() - started

    @property
    def lbx(self) -> np.ndarray:
        return self.transcription.lbx

    @property
    def ubx(self) -> np.ndarray:
        return self.transcription.ubx

    @property
    def lbg(self) -> np.ndarray:
        return self.transcription.lbg

    @property
    def ubg(self) -> np.ndarray:
        return self.transcription.ubg

    def _make_solvers(self) -> None:
        """fatrop (a compiled library of the NLP functions) where the problem allows it,
        IPOPT otherwise and as the fallback."""
        s, t = self.settings, self.transcription
        nlp = t.nlp
        common: dict[str, Any] = {"print_time": False, "calc_lam_p": False}
        ipopt: dict[str, Any] = {**common, "ipopt.print_level": 0, "ipopt.sb": "yes",
                                 "ipopt.max_iter": s.max_iterations, "ipopt.tol": 1e-6, "ipopt.acceptable_tol": 1e-4}
        d = t.derivatives
        if s.quasi_newton or d is None:
            ipopt["ipopt.hessian_approximation"] = "limited-memory"
        else:
            lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", self.n_constraints)
            x, p = nlp["x"], nlp["p"]
            hessian = d["nlp_hess_l"](x, p, lam_f, lam_g)[1]
            ipopt.update(jac_g=d["nlp_jac_g"],
                         grad_f=ca.Function("nlp_grad_f", [x, p], [nlp["f"], d["nlp_grad_f"](x, p)],
                                            ["x", "p"], ["f", "grad_f_x"]),
                         hess_lag=ca.Function("nlp_hess_l", [x, p, lam_f, lam_g], [ca.triu(hessian)],
                                              ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"]))
        self.ipopt = ca.nlpsol("ocp", "ipopt", nlp, {**ipopt, "ipopt.mu_strategy": "adaptive"})
        # L-BFGS restarts its curvature memory: IPOPT's warm-start mode then costs more iterations
        # than a primal start (dual-arm minimum time, 1 cm shift: 97 against 56; cold 34), so
        # only x0 is passed.
        self.ipopt_warm = None if s.quasi_newton else \
            ca.nlpsol("ocp_warm", "ipopt", nlp, {**ipopt, **IPOPT_WARM_START_OPTIONS})
        self.fatrop = self.fatrop_warm = None
        wants_fatrop = s.solver in ("auto", "fatrop") and not s.quasi_newton
        if not (wants_fatrop and t.kernels.compiled and t.derivatives is not None):
            return
        try:
            library = compiled_bundle(list(t.derivatives.values()), "ocp_nlp", libraries=tuple(t.kernels.libraries))
        except CompileError:
            if s.solver == "fatrop":
                raise
            return
        oracle = ca.external("nlp", str(library))
        L = self.layout
        structure: dict[str, Any] = {"structure_detection": "manual", "N": L.knots, "nx": [L.nx] * (L.knots + 1),
                     "nu": [L.n] * L.knots + [0], "ng": t.stage_ng, **common}
        options: dict[str, Any] = {"print_level": 0, "tolerance": FATROP_TOLERANCE, "max_iter": s.max_iterations}
        self.fatrop = ca.nlpsol("ocp_fatrop", "fatrop", oracle, {**structure, "fatrop": options})
        self.fatrop_warm = ca.nlpsol("ocp_fatrop_warm", "fatrop", oracle,
                                     {**structure, "fatrop": {**options, **FATROP_WARM_START_OPTIONS}})

    def solve(self, warm_start: Plan | None = None, goal: Goal | None = None) -> Plan:
        """Solve from the minimum-jerk guess, or from ``warm_start``'s decision (and, for
        IPOPT, its multipliers).  ``goal`` replaces the targets' values (same joints and
        frames as at build time) without rebuilding."""
        if goal is not None:
            if goal.keys != self.goal.keys:
                raise ValueError(f"goal targets {goal.keys}: this OCP was built for {self.goal.keys}")
            targets = goal.target_vector()
            self.parameters = np.concatenate([targets, self.parameters[targets.size:]])
        warm = warm_start is not None and warm_start.decision.size == self.x0.size
        args: dict[str, Any] = dict(x0=warm_start.decision if warm_start is not None and warm else self.x0,
                                    lbx=self.lbx, ubx=self.ubx, lbg=self.lbg, ubg=self.ubg, p=self.parameters)
        attempts: list[str] = []
        iterations, started = 0, time.perf_counter()
        result: dict[str, Any] | None = None
        solver_name = "ipopt"
        stats: dict[str, Any] = {}
        if self.fatrop is not None:
            result, stats = self._run(self.fatrop_warm if warm and self.fatrop_warm is not None else self.fatrop,
                                      args)
            iterations += int(stats.get("iter_count", 0))
            converged = result is not None and bool(stats.get("success", False))
            attempts.append("fatrop: converged" if converged
                            else f"fatrop: return flag {stats.get('return_status', 'exception')}")
            solver_name = "fatrop"
            result = result if converged else None
        if result is None:
            solver, ipopt_args = self.ipopt, dict(args)
            if warm and warm_start is not None and warm_start.multipliers is not None \
                    and self.ipopt_warm is not None and not attempts:
                ipopt_args["lam_x0"], ipopt_args["lam_g0"] = warm_start.multipliers
                solver = self.ipopt_warm
            elif attempts:
                ipopt_args["x0"] = self.x0
            result, stats = self._run(solver, ipopt_args)
            iterations += int(stats.get("iter_count", 0))
            attempts.append(f"ipopt: {stats.get('return_status', 'exception')}")
            solver_name = "ipopt" if len(attempts) == 1 else "fatrop, then ipopt"
        return_status = "; ".join(attempts)
        solver_stats = SolverStats(solver_name, iterations, time.perf_counter() - started, self.build_time_s,
                                   return_status)
        if result is None:
            return self._plan(self.x0, PlanStatus.FAILED, f"solver raised: {return_status}",
                              self.limit_reports(self.x0), solver_stats)
        x = self._round_duration(np.asarray(result["x"]).ravel())
        limits = self.limit_reports(x)
        violated = [limit for limit in limits if not limit.ok]
        equalities = self.lbg == self.ubg
        residual = np.abs(np.asarray(result["g"]).ravel()[equalities] - self.lbg[equalities])
        equality_error = float(np.max(residual, initial=0.0))
        if stats.get("success", False) and not violated and equality_error < END_CONDITION_TOLERANCE:
            status, message = PlanStatus.OK, "every named limit holds at the knots"
        else:
            status = PlanStatus.INFEASIBLE
            binding = (", ".join(limit.describe() for limit in violated)
                       or f"end conditions (error {equality_error:.3g})")
            message = f"{return_status}; limits not met: {binding}"
        multipliers = (np.asarray(result["lam_x"]).ravel(), np.asarray(result["lam_g"]).ravel())
        return self._plan(x, status, message, limits, solver_stats, multipliers)

    @staticmethod
    def _run(solver: ca.Function, args: dict[str, Any]) -> tuple[dict[str, Any] | None, dict[str, Any]]:
        try:
            result = solver(**args)
        except RuntimeError as error:
            return None, {"return_status": f"raised {error}"}
        return result, solver.stats()

    def _round_duration(self, x: np.ndarray) -> np.ndarray:
        """Minimum time: stretch the solution to the next multiple of the rig's sampling
        period (so the 10 ms controllers and the 1 ms checks see whole samples):
        same path, rates scaled by c = T/T', accelerations by c²."""
        if not self.layout.free_time:
            return x
        period = self.setup.rig.sample_period_s
        duration = float(x[-1])
        rounded = period * np.ceil(duration / period - 1e-9)
        c = duration / rounded
        Q, V, A = self.layout.unpack(x)
        return self.layout.pack(Q, V * c, A * c * c, rounded)

    def unpack(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """Knot configurations (N+1, nq), arm rates (N+1, n), accelerations (N, n), duration (s)."""
        return self.transcription.unpack(x)

    def limit_reports(self, x: np.ndarray) -> tuple[LimitReport, ...]:
        """The worst value of every named constraint at the decision ``x``."""
        return self.transcription.limit_reports(x)

    def _plan(self, x: np.ndarray, status: PlanStatus, message: str, limits: tuple[LimitReport, ...],
              solver: SolverStats, multipliers: tuple[np.ndarray, np.ndarray] | None = None) -> Plan:
        Q, V_arm, A, duration = self.unpack(x)
        t = np.linspace(0.0, duration, self.layout.knots + 1)
        return Plan(status=status, message=message, t_knots=t, q_knots=Q,
                    v_knots=self.transcription.full_velocities(Q, V_arm), a_arm=A, limits=limits, solver=solver,
                    decision=x, multipliers=multipliers)
