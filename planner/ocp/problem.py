"""One built OCP and its solvers: fatrop for a fixed duration, IPOPT for minimum time and as the fallback.

Nothing is compiled per problem.  The NLP is a CasADi graph over the compiled per-model
kernels (:mod:`planner.ocp.kernels`); its derivatives are assembled stage by stage
(:mod:`planner.ocp.derivatives`) as CasADi functions too, and fatrop is handed them
through CasADi's ``cache`` option, which fills the solver's function cache under the
names its interface asks for (``nlp_grad_f``, ``nlp_jac_g``, ``nlp_hess_l``).  Before,
fatrop's CasADi interface took custom derivatives only from a compiled oracle, so every
new problem compiled an ``ocp_nlp`` library with gcc (5-60 s); CasADi's virtual machine
evaluates the same assembled functions within 10 % of that library (measured on
``dual-arm-reach``, 20 knots: constraint Jacobian 9.3 against 8.4 ms, Hessian 4.9 against
4.7 ms), and the same iterations follow.

Why fatrop, measured on a 2-core machine for ``dual-arm-reach`` (20 knots, every limit
imposed): IPOPT 13 iterations, 0.85 s cold, 5 and 0.27 s warm (MUMPS ~40 ms an iteration);
fatrop (Riccati-based interior point) 13 iterations, 0.35 s cold; 7, 0.18 s warm.  With the
screen (equality rows only) fatrop takes 7 iterations, ~0.06 s cold.  CasADi's fatrop
interface costs O(N²) to build a solver (its block patterns are assembled block by block:
0.04 s at 20 knots, 0.8 s at 100, 2.2 s at 150), so the warm-start instance is built on first use.

A fixed-duration solve imposes the limits of the transcription's screen
(:mod:`planner.ocp.screen`) and brings in, warm, those the plan misses at the knots.
:meth:`OCP.solve` returns a :class:`~planner.plan.Plan`, never None: a plan that neither
solver converged on, or that misses a limit or an end condition at the knots, is not "ok".
"""

from __future__ import annotations

import time
from typing import Any

import casadi as ca
import numpy as np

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

_COMMON: dict[str, Any] = {"print_time": False, "calc_lam_p": False}

MAX_SCREEN_ROUNDS = 4
"""Re-solves with limits brought into the screen before a plan is reported as it stands."""


class OCP:
    """A transcription's NLP with its solver instances; :meth:`solve` returns a Plan."""

    def __init__(self, transcription: ConstantAccelerationCollocation):
        started = time.perf_counter()
        self.transcription = t = transcription
        self.setup, self.settings, self.robot, self.goal = t.setup, t.settings, t.robot, t.goal
        self.layout, self.x0, self.parameters = t.layout, t.x0, t.parameters
        self.n_variables = t.n_variables
        self.torque_bound = t.torque_bound
        # the shared Crocoddyl side-by-side (../shared/bench) reads these two
        self._constraints, self._report_fn = t.constraints, t.report_fn
        self._make_solvers()
        self.build_time_s = t.build_time_s + time.perf_counter() - started

    @property
    def n_constraints(self) -> int:
        """Rows of the full NLP (every limit imposed); the solver sees the screen's."""
        return int(self.transcription.lbg_full.size)

    @property
    def lbx(self) -> np.ndarray:
        return self.transcription.lbx

    @property
    def ubx(self) -> np.ndarray:
        return self.transcription.ubx

    @property
    def lbg(self) -> np.ndarray:
        """Lower bounds of the full NLP's rows."""
        return self.transcription.lbg_full

    @property
    def ubg(self) -> np.ndarray:
        """Upper bounds of the full NLP's rows."""
        return self.transcription.ubg_full

    @property
    def _derivatives(self) -> dict[str, ca.Function] | None:
        """The built NLP's assembled derivative functions (None for minimum time)."""
        return self.transcription.derivatives

    def _make_solvers(self) -> None:
        """fatrop where the problem allows it (IPOPT is built when first needed), for the
        transcription's current NLP."""
        s, t = self.settings, self.transcription
        self._revision = t.revision
        self._ipopt: dict[bool, ca.Function] = {}
        self.fatrop: ca.Function | None = None
        self._fatrop_warm: ca.Function | None = None
        self._fatrop_warm_options: dict[str, Any] = {}
        d = t.derivatives
        if not (s.solver in ("auto", "fatrop") and not s.quasi_newton and d is not None):
            return
        L = self.layout
        functions = {name: d[name] for name in ("nlp_grad_f", "nlp_jac_g", "nlp_hess_l", "nlp_grad")}
        structure: dict[str, Any] = {"structure_detection": "manual", "N": L.knots, "nx": [L.nx] * (L.knots + 1),
                                     "nu": [L.n] * L.knots + [0], "ng": t.stage_ng, "cache": functions,
                                     **_COMMON}
        options: dict[str, Any] = {"print_level": 0, "tolerance": FATROP_TOLERANCE, "max_iter": s.max_iterations}
        self.fatrop = ca.nlpsol("ocp_fatrop", "fatrop", t.nlp, {**structure, "fatrop": options})
        self._fatrop_warm_options = {**structure, "fatrop": {**options, **FATROP_WARM_START_OPTIONS}}

    @property
    def fatrop_warm(self) -> ca.Function | None:
        """fatrop in its warm-start mode on the current NLP, built when first needed (building a
        fatrop instance costs O(N²) in CasADi's interface: 0.04 s at 20 knots, 0.9 s at 100)."""
        if self._fatrop_warm is None and self.fatrop is not None:
            self._fatrop_warm = ca.nlpsol("ocp_fatrop_warm", "fatrop", self.transcription.nlp,
                                          self._fatrop_warm_options)
        return self._fatrop_warm

    def ipopt(self) -> ca.Function:
        """IPOPT on the current NLP (with the assembled Gauss-Newton derivatives for a fixed
        duration, L-BFGS otherwise)."""
        if False not in self._ipopt:
            self._ipopt[False] = self._make_ipopt(False)
        return self._ipopt[False]

    def ipopt_warm(self) -> ca.Function | None:
        """IPOPT's warm-start mode on the current NLP; None for L-BFGS, which restarts its
        curvature memory: the warm-start mode then costs more iterations than a primal start
        (dual-arm minimum time, 1 cm shift: 97 against 56; cold 34), so only x0 is passed."""
        if self.settings.quasi_newton:
            return None
        if True not in self._ipopt:
            self._ipopt[True] = self._make_ipopt(True)
        return self._ipopt[True]

    def _make_ipopt(self, warm: bool) -> ca.Function:
        s, t = self.settings, self.transcription
        nlp, d = t.nlp, t.derivatives
        options: dict[str, Any] = {**_COMMON, "ipopt.print_level": 0, "ipopt.sb": "yes",
                                   "ipopt.max_iter": s.max_iterations, "ipopt.tol": 1e-6, "ipopt.acceptable_tol": 1e-4}
        if s.quasi_newton or d is None:
            options["ipopt.hessian_approximation"] = "limited-memory"
        else:
            lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", t.lbg.size)
            x, p = nlp["x"], nlp["p"]
            hessian = d["nlp_hess_l"](x, p, lam_f, lam_g)[1]
            options.update(jac_g=d["nlp_jac_g"],
                           grad_f=ca.Function("nlp_grad_f", [x, p], [nlp["f"], d["nlp_grad_f"](x, p)],
                                              ["x", "p"], ["f", "grad_f_x"]),
                           hess_lag=ca.Function("nlp_hess_l", [x, p, lam_f, lam_g], [ca.triu(hessian)],
                                                ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"]))
        mode = IPOPT_WARM_START_OPTIONS if warm else {"ipopt.mu_strategy": "adaptive"}
        return ca.nlpsol("ocp_warm" if warm else "ocp", "ipopt", nlp, {**options, **mode})

    def solve(self, warm_start: Plan | None = None, goal: Goal | None = None) -> Plan:
        """Solve from the minimum-jerk guess, or from ``warm_start``'s decision (and, for
        IPOPT, its multipliers).  ``goal`` replaces the targets' values (same joints and
        frames as at build time) without rebuilding.  Limits the screen left out and the
        plan misses at the knots are brought in and the plan re-solved from where it is."""
        if goal is not None:
            if goal.keys != self.goal.keys:
                raise ValueError(f"goal targets {goal.keys}: this OCP was built for {self.goal.keys}")
            targets = goal.target_vector()
            self.parameters = np.concatenate([targets, self.parameters[targets.size:]])
        t = self.transcription
        started = time.perf_counter()
        warm = warm_start is not None and warm_start.decision.size == self.x0.size
        x_start = warm_start.decision if warm_start is not None and warm else self.x0
        multipliers = warm_start.multipliers if warm_start is not None and warm else None
        iterations, notes = 0, []
        for _ in range(MAX_SCREEN_ROUNDS + 1):
            if self._revision != t.revision:
                self._make_solvers()
            result, stats, name, attempts, count = self._solve_nlp(x_start, warm, multipliers)
            iterations += count
            notes.append("; ".join(attempts))
            if result is None or t.complete:
                break
            solved = np.asarray(result["x"]).ravel()
            missed = t.violations(solved)
            if not missed:
                break
            # from the screened optimum, with the cold barrier: the plan then equals the full NLP's
            # (dual-arm-reach, speeds at 9 %: 1e-5 rad; the warm barrier stopped 8e-4 rad away);
            # a path limit missed (order 0: ranges, heights, collisions) from where this solve
            # started if that met it, so that the solver starts inside its non-convex rows
            notes.append("limits brought in: " + ", ".join(sorted(q.key for q in missed)))
            t.rescreen(t.screen | missed)
            path_missed = any(quantity.order == 0 for quantity in missed)
            x_start = x_start if path_missed and not t.path_violations(x_start) else solved
            warm, multipliers = False, None
        return_status = "; ".join(notes)
        solver_stats = SolverStats(name, iterations, time.perf_counter() - started, self.build_time_s,
                                   return_status)
        if result is None:
            return self._plan(self.x0, PlanStatus.FAILED, f"solver raised: {return_status}",
                              self.limit_reports(self.x0), solver_stats)
        x = self._round_duration(np.asarray(result["x"]).ravel())
        limits = self.limit_reports(x)
        violated = [limit for limit in limits if not limit.ok]
        equalities = t.lbg == t.ubg
        residual = np.abs(np.asarray(result["g"]).ravel()[equalities] - t.lbg[equalities])
        equality_error = float(np.max(residual, initial=0.0))
        if stats.get("success", False) and not violated and equality_error < END_CONDITION_TOLERANCE:
            status, message = PlanStatus.OK, "every named limit holds at the knots"
        else:
            status = PlanStatus.INFEASIBLE
            binding = (", ".join(limit.describe() for limit in violated)
                       or f"end conditions (error {equality_error:.3g})")
            message = f"{return_status}; limits not met: {binding}"
        lam_g = np.zeros(self.n_constraints)
        lam_g[t.rows_in_full] = np.asarray(result["lam_g"]).ravel()
        return self._plan(x, status, message, limits, solver_stats, (np.asarray(result["lam_x"]).ravel(), lam_g))

    def _solve_nlp(self, x_start: np.ndarray, warm: bool, multipliers: tuple[np.ndarray, np.ndarray] | None
                   ) -> tuple[dict[str, Any] | None, dict[str, Any], str, list[str], int]:
        """One solve of the built NLP: fatrop where built, IPOPT (from the guess) where fatrop
        does not converge, IPOPT alone where ``x_start`` misses a path limit the NLP imposes
        (fatrop's restoration phase was seen not to return from there).  The result, the last
        solver's stats, the solver's name, what each attempt returned and the iterations of all."""
        t = self.transcription
        args: dict[str, Any] = dict(x0=x_start, p=self.parameters, **t.solver_bounds)
        attempts: list[str] = []
        iterations = 0
        result: dict[str, Any] | None = None
        solver_name = "ipopt"
        stats: dict[str, Any] = {}
        outside = t.path_violations(x_start)
        if outside:
            attempts.append("ipopt, not fatrop: the start misses " + ", ".join(sorted(q.key for q in outside)))
        tried_fatrop = self.fatrop is not None and not outside
        if tried_fatrop:
            assert self.fatrop is not None
            result, stats = self._run(self.fatrop_warm if warm and self.fatrop_warm is not None else self.fatrop,
                                      args)
            iterations += int(stats.get("iter_count", 0))
            converged = result is not None and bool(stats.get("success", False))
            attempts.append("fatrop: converged" if converged
                            else f"fatrop: return flag {stats.get('return_status', 'exception')}")
            solver_name = "fatrop"
            result = result if converged else None
        if result is None:
            solver, ipopt_args = self.ipopt(), dict(args)
            warm_solver = self.ipopt_warm() if warm and multipliers is not None and not tried_fatrop else None
            if warm_solver is not None and multipliers is not None and multipliers[1].size == self.n_constraints:
                ipopt_args["lam_x0"], ipopt_args["lam_g0"] = multipliers[0], multipliers[1][t.rows_in_full]
                solver = warm_solver
            elif tried_fatrop:
                ipopt_args["x0"] = self.x0
            result, stats = self._run(solver, ipopt_args)
            iterations += int(stats.get("iter_count", 0))
            attempts.append(f"ipopt: {stats.get('return_status', 'exception')}")
            solver_name = "fatrop, then ipopt" if tried_fatrop else "ipopt"
        return result, stats, solver_name, attempts, iterations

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
