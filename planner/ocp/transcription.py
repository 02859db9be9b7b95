"""The transcription: inverse-dynamics collocation with piecewise-constant arm accelerations.

Stage ``k`` holds the state ``x_k = (q_k, v_k, p_k)`` (configuration, arm rates, and
``p_k = a_{k-1}``, the acceleration of the interval that ends at knot k) and the control
``a_k``.  The dynamics are explicit: arm joints exactly, ``q+ = q + h v + h²/2 a``,
``v+ = v + h a``, ``p+ = a``; a free-floating base by the trapezoid rule on SE(3) of the
zero-momentum base velocity.  Every limited quantity of the limits table sits at the
knots (path and speed quantities) or at both ends of every interval (acceleration
quantities: ``(q_k, v_k, a_k)`` at its start, ``(q_k+1, v_k+1, p_k+1)`` at its end), so
every constraint of stage k depends on stage k's variables only: the structure fatrop
needs.  The objective is the trapezoid of the squared normalised torques, plus
smoothness and base attitude (and T for minimum time).

:class:`ConstantAccelerationCollocation` owns the NLP it builds: variables, parameters
(targets and start, so a moved target needs no rebuild), constraints and their bounds,
the named constraints, the initial guess and the derivatives (:mod:`planner.ocp.derivatives`).
The *full* NLP imposes every limit (the collision families' only where a plan comes near them,
:data:`planner.ocp.screen.ALWAYS_SCREENED`); the one it builds imposes those of its ``screen``
(:mod:`planner.ocp.screen`), and :meth:`rescreen` rebuilds it for another (no compiler:
the NLP is a CasADi graph over the compiled kernels).
"""

from __future__ import annotations

import time
from typing import NamedTuple

import casadi as ca
import numpy as np

from planner.limits import Quantity, Stage, limits_for, torque_bound
from planner.ocp.bounds import bounds_by_quantity, kernel_bounds, variable_bounds
from planner.ocp.derivatives import gauss_newton
from planner.ocp.guess import clear_goal, minimum_jerk
from planner.ocp.kernels import point_kernels
from planner.ocp.knot_values import KnotValues
from planner.ocp.layout import Layout, NamedConstraint, StageRows, Transposed
from planner.ocp.point_rows import add_kernel_rows, kernel_block, sparse_ones
from planner.ocp.row_kernels import RowKernel
from planner.ocp.screen import ALWAYS_SCREENED, initial_screen
from planner.ocp.settings import MIN_TIME_REGULARIZATION, Goal, OCPSettings
from planner.plan import LimitReport
from planner.setup import Setup


class Trajectory(NamedTuple):
    """The decision vector ``X`` as the NLP reads it: knots ``Q`` (nq, N+1), rates ``V`` and
    previous accelerations ``Prev`` (n, N+1), accelerations ``A`` (n, N), duration ``T`` (s),
    the stage columns ``W`` and the last state; the points at the start and end of every interval."""

    W: ca.MX
    last: ca.MX
    T: ca.MX
    Q: ca.MX
    V: ca.MX
    Prev: ca.MX
    A: ca.MX
    starts: ca.MX
    ends: ca.MX


class ConstantAccelerationCollocation:
    """The NLP of ``setup`` under ``settings`` towards ``goal``; ``guess_goal_q`` (nq,) is the
    configuration the minimum-jerk initial guess heads for."""

    name = "constant-acceleration inverse-dynamics collocation (stage-wise)"

    def __init__(self, setup: Setup, settings: OCPSettings, goal: Goal, guess_goal_q: np.ndarray):
        started = time.perf_counter()
        self.setup, self.settings, self.goal = setup, settings, goal
        self.robot = setup.robot
        self.start_q = np.asarray(setup.targets.start_q, dtype=float)
        self.limits = limits_for(Stage.PLAN, setup)
        self.kernels = point_kernels(setup, self.limits, settings.compile_kernels)
        self.layout = Layout(self.robot.model.nq, len(self.robot.arm_joint_names), settings.knots,
                             settings.minimum_time)
        self.torque_bound = torque_bound(setup)
        self._bounds = bounds_by_quantity(setup, self.limits)
        self.parameters = np.concatenate([goal.target_vector(), self.start_q]
                                         + [values for _, values in goal.waypoints])
        report_x = ca.MX.sym("x", self.layout.size)
        self.constraints = self._named_constraints(report_x)
        self.knot_values = KnotValues(self.constraints, report_x)
        self.report_fn = ca.Function("report", [report_x], [c.expr for c in self.constraints])
        self._velocity = self.kernels.velocity.map(self.layout.knots + 1)
        self.x0 = minimum_jerk(self.layout, self.start_q, clear_goal(setup, self.kernels, goal, guess_goal_q,
                                                                     self._bounds),
                               self.robot.arm_q_indices, settings.duration_s or 4.0)
        near = initial_screen(self._values(self.x0), self._bounds)
        self.screened = settings.screen_limits and not settings.minimum_time
        self.screen = near if self.screened else frozenset(self._bounds) - (ALWAYS_SCREENED - near)
        self.revision = 0
        self._build()
        self.build_time_s = time.perf_counter() - started

    # --- bounds and the screen ------------------------------------------------------

    def tighten(self, quantity: Quantity, lower: np.ndarray, upper: np.ndarray) -> None:
        """Impose ``lower ≤ quantity ≤ upper`` (per column) too, where tighter than now: the
        certification's response to a limit missed between the knots.  A quantity the screen
        left out comes in (a rebuild); otherwise only the bounds change."""
        old_lower, old_upper = self._bounds[quantity]
        self._bounds[quantity] = (np.maximum(old_lower, lower), np.minimum(old_upper, upper))
        if quantity in self.screen:
            self._assemble_bounds()
        else:
            self.rescreen(self.screen | {quantity})

    def planning_bounds(self, quantity: Quantity) -> tuple[np.ndarray, np.ndarray]:
        """The bounds the NLP imposes on ``quantity`` now (columns,)."""
        lower, upper = self._bounds[quantity]
        return lower.copy(), upper.copy()

    def rescreen(self, screen: frozenset[Quantity]) -> None:
        """Rebuild the NLP imposing the limits of the quantities ``screen``."""
        self.screen = frozenset(screen)
        self.revision += 1
        self._build()

    @property
    def complete(self) -> bool:
        """Whether the built NLP imposes every limit (nothing left for the screen's check)."""
        return self.screen >= frozenset(self._bounds)

    def violations(self, x: np.ndarray) -> frozenset[Quantity]:
        """The quantities the screen leaves out whose limits ``x`` misses at the knots."""
        return self.knot_values.missed(x, self._band) - self.screen

    def path_violations(self, x: np.ndarray) -> frozenset[Quantity]:
        """The path quantities (order 0) of kernel rows the screen holds whose limits ``x``
        misses at the knots: where a solve must start outside non-convex rows."""
        held = {quantity for kernel in self.kernels.row_kernels for quantity in kernel.rows
                if quantity.order == 0 and quantity in self.screen}
        return self.knot_values.missed(x, self._band) & held if held else frozenset()

    def _values(self, x: np.ndarray) -> dict[Quantity, np.ndarray]:
        """Every limited quantity at ``x``, (samples, columns)."""
        return self.knot_values.by_quantity(x)

    def _assemble_bounds(self) -> None:
        """lbg/ubg of the full NLP and of the built one (its rows ``rows_in_full``), lbx/ubx."""
        K = self.kernels
        by_kind = {"torque": kernel_bounds(K.torque_rows, self.layout.n, self._bounds)}
        for kernel in K.row_kernels:
            by_kind[f"{kernel.kind} point"] = kernel_bounds(kernel.rows, kernel.size, self._bounds)
            by_kind[f"{kernel.kind} interval"] = kernel_bounds(kernel.rows, kernel.n_interval, self._bounds)
        lows, highs, present, offset = [], [], [], 0
        for rows in self._stages:
            for group in rows.groups:
                lower, upper = by_kind.get(group.kind, (group.lower, group.upper))
                lows.append(lower)
                highs.append(upper)
                present.append(offset + group.present)
                offset += group.full
        self.lbg_full, self.ubg_full = np.concatenate(lows), np.concatenate(highs)
        self.rows_in_full = np.concatenate(present)
        self.lbg, self.ubg = self.lbg_full[self.rows_in_full], self.ubg_full[self.rows_in_full]
        self._band = self.knot_values.band(self._bounds)
        self.lbx, self.ubx = variable_bounds(self.layout, self.robot.arm_q_indices, self._bounds, self.screen,
                                             self.setup.rig.sample_period_s)
        # as the solvers take them (a NumPy argument costs a conversion on every call)
        self.solver_bounds = {name: ca.DM(value) for name, value in
                              (("lbx", self.lbx), ("ubx", self.ubx), ("lbg", self.lbg), ("ubg", self.ubg))}

    # --- the NLP ----------------------------------------------------------------

    def _trajectory(self, X: ca.MX) -> Trajectory:
        L, s = self.layout, self.settings
        N, n, nq, nx, nw = L.knots, L.n, L.nq, L.nx, L.nw
        W = ca.reshape(X[:N * nw], nw, N)
        last = X[N * nw:N * nw + nx]
        T = X[-1] if s.duration_s is None else ca.MX(s.duration_s)
        Q = ca.horzcat(W[:nq, :], last[:nq])
        V = ca.horzcat(W[nq:nq + n, :], last[nq:nq + n])
        Prev = ca.horzcat(W[nq + n:nx, :], last[nq + n:])
        A = W[nx:, :]
        return Trajectory(W, last, T, Q, V, Prev, A, ca.vertcat(Q[:, :-1], V[:, :-1], A),
                          ca.vertcat(Q[:, 1:], V[:, 1:], Prev[:, 1:]))

    def _build(self) -> None:
        robot, s, L, K, goal = self.robot, self.settings, self.layout, self.kernels, self.goal
        N, n, nq, nx, nw = L.knots, L.n, L.nq, L.nx, L.nw
        arm_q = robot.arm_q_indices
        X = ca.MX.sym("x", L.size)
        traj = self._trajectory(X)
        W, last, T, Q, V, Prev, A, starts, ends = traj
        h = T / N
        P = ca.MX.sym("p", self.parameters.size)
        n_targets = len(goal.joints) + 3 * len(goal.positions)
        targets, start_q, waypoint_values = P[:n_targets], P[n_targets:n_targets + nq], P[n_targets + nq:]

        exact = not L.free_time
        r = ca.repmat(ca.DM(K.parameters), 1, N)
        tau = {"start": K.torque.map(N)(starts), "end": K.torque.map(N)(ends)}
        torque_in = Quantity.ARM_TORQUE in self.screen
        # one node per point, shared by the torque rows, their transposed products and the Gauss-Newton blocks
        jac_tau = {end: K.mapped_jacobians(K.torque, N, z) for end, z in (("start", starts), ("end", ends))} \
            if exact else {}
        blocks = [kernel_block(kernel, self._present(kernel), {"start": starts, "end": ends}, r, N, exact)
                  for kernel in K.row_kernels]
        steps = K.step.map(N)(starts, ca.repmat(h, 1, N))
        step_jac = K.mapped_jacobians(K.step, N, starts, ca.repmat(h, 1, N)) if exact else None
        step_columns = ca.horzsplit(ca.repmat(h, 1, N), 1)
        dynamics = ca.horzcat(W[:nx, 1:], last) - ca.vertcat(steps, A)

        # selections: point inputs → stage variables
        select_start = sparse_ones(nq + 2 * n, nw, range(nq + 2 * n), list(range(nq + n)) + list(range(nx, nw)))
        select_end = sparse_ones(nq + 2 * n, nw, range(nx), range(nx))
        select_a = sparse_ones(n, nw, range(n), range(nx, nw))
        arm_rows = sparse_ones(len(arm_q), nw, range(len(arm_q)), arm_q.tolist())
        c_effort = np.sqrt(s.weight_effort / 2) / self.torque_bound
        effort_weight = h * c_effort**2       # objective Σ effort_weight·τ² at every interval end

        # columns split once: slicing a column out of a (rows, N) MX costs O(N), so per stage O(N²)
        columns = {"start": ca.horzsplit(starts, 1), "end": ca.horzsplit(ends, 1)}
        tau_columns = {end: ca.horzsplit(value, 1) for end, value in tau.items()}

        def add_point(rows: StageRows, end: str, k: int, selection: ca.DM, at: str) -> None:
            point = columns[end][k]
            self._add_torque(rows, tau_columns[end][k], jac_tau[end][k] if jac_tau else None, selection, point,
                             effort_weight, torque_in)
            for block in blocks:
                add_kernel_rows(rows, block, end, k, selection, point, at, K.parameters)

        stages = [StageRows() for _ in range(N + 1)]
        dynamics_columns = ca.horzsplit(dynamics, 1)
        for k in range(N):
            rows = stages[k]
            rows.add(dynamics_columns[k], 0.0, 0.0,
                     None if step_jac is None else -ca.vertcat(ca.mtimes(step_jac[k], select_start), select_a),
                     self._step_transposed(columns["start"][k], step_columns[k], select_start, select_a))
            if k == 0:
                rows.add(ca.vertcat(Q[:, 0] - start_q, V[:, 0], Prev[:, 0]), 0.0, 0.0,
                         sparse_ones(nx, nw, range(nx), range(nx)))
            add_point(rows, "start", k, select_start, "point")
            if k >= 1:
                add_point(rows, "end", k - 1, select_end, "interval")
        final = stages[N]
        add_point(final, "end", N - 1, ca.DM.eye(nx), "point")
        final.add(V[:, N], 0.0, 0.0, sparse_ones(n, nx, range(n), range(nq, nq + n)))
        offset = 0
        for knot, values in goal.waypoints:
            selection = arm_rows if knot < N else arm_rows[:, :nx]
            stages[knot].add(Q[arm_q.tolist(), knot] - waypoint_values[offset:offset + values.size], 0.0, 0.0,
                             selection)
            offset += values.size
        for i, index in enumerate(goal.joints):
            final.add(Q[int(arm_q[index]), N] - targets[i], 0.0, 0.0, sparse_ones(1, nx, [0], [int(arm_q[index])]))
        self.reach_curvature = self._add_reach(final, Q[:, N], targets[len(goal.joints):])

        g = ca.vertcat(*[value for rows in stages for value in rows.values])
        self._stages = stages
        self._assemble_bounds()
        self.stage_ng = [rows.count - (nx if k < N else 0) for k, rows in enumerate(stages)]

        c_smooth = np.sqrt(s.weight_smoothness)
        c_attitude = np.sqrt(4 * s.weight_base_attitude)
        attitude = Q[3:6, :] if robot.floating else ca.MX.zeros(0, N + 1)
        regularisation = h * (ca.sumsqr(c_effort * tau["start"]) + ca.sumsqr(c_effort * tau["end"])
                              + ca.sumsqr(c_smooth * A) + ca.sumsqr(c_attitude * attitude))
        objective = MIN_TIME_REGULARIZATION * regularisation + T if L.free_time else regularisation
        self.nlp = {"x": X, "f": objective, "g": g, "p": P}
        self.n_variables, self.n_constraints = X.numel(), self.lbg_full.size
        self.derivatives = None if L.free_time else gauss_newton(
            self, X, P, g, objective, stages, jac_tau, c_effort * np.sqrt(float(h)),
            c_smooth * np.sqrt(float(h)), c_attitude * np.sqrt(float(h)), select_start, select_end, select_a)

    def _step_transposed(self, point: ca.MX, h: ca.MX, select_start: ca.DM, select_a: ca.DM) -> Transposed:
        """``(λ, λ_f) ↦ Jᵀλ`` of a stage's dynamics rows ``x_{k+1} - (step(z_k, h), a_k)`` by the
        step's reverse sweep (cheaper than its Jacobian, which only the constraint Jacobian needs)."""
        step_vjp, rows = self.kernels.step_vjp, self.layout.nq + self.layout.n

        def transposed(lam: ca.MX, lam_f: ca.MX) -> ca.MX:
            return -(ca.mtimes(select_start.T, step_vjp(point, h, lam[:rows])) + ca.mtimes(select_a.T, lam[rows:]))
        return transposed

    def _present(self, kernel: RowKernel) -> np.ndarray:
        """The rows (indices) of ``kernel`` whose quantities the screen holds."""
        rows = [np.arange(part.start, part.stop) for quantity, part in kernel.rows.items() if quantity in self.screen]
        return np.concatenate(rows) if rows else np.zeros(0, dtype=int)

    def _add_torque(self, rows: StageRows, value: ca.MX, jacobian: ca.MX | None, selection: ca.DM, point: ca.MX,
                    effort_weight: ca.MX, present: bool) -> None:
        """The torque rows at ``point`` (present if their limit is screened in) with the products
        ``Jᵀ(λ + λ_f·∂effort/∂τ)`` of the effort term ``Σ effort_weight·τ²`` at this point: through
        the torque Jacobian ``jacobian`` where there is one (the Hessian's function evaluates it
        for the Gauss-Newton blocks anyway), else, and for the objective's gradient alone, by the
        torque kernel's reverse sweep."""
        K, n = self.kernels, self.layout.n
        seed = 2 * effort_weight * value

        def weights(lam: ca.MX, lam_f: ca.MX) -> ca.MX:
            return lam_f * seed + lam if lam.numel() > 0 else lam_f * seed

        def by_reverse_sweep(lam: ca.MX, lam_f: ca.MX) -> ca.MX:
            return ca.mtimes(selection.T, K.torque_vjp(point, weights(lam, lam_f)))

        transposed: Transposed = by_reverse_sweep
        if jacobian is not None:
            transposed_jacobian = jacobian.T

            def transposed(lam: ca.MX, lam_f: ca.MX) -> ca.MX:
                return ca.mtimes(selection.T, ca.mtimes(transposed_jacobian, weights(lam, lam_f)))
        rows.add(value if present else ca.MX(0, 1), -np.inf, np.inf,
                 None if jacobian is None or not present else ca.mtimes(jacobian, selection), transposed, "torque",
                 full=n, present=np.arange(n) if present else np.zeros(0, dtype=int), effort=by_reverse_sweep)

    def _add_reach(self, final: StageRows, q_last: ca.MX, targets: ca.MX) -> tuple[ca.Function, int] | None:
        """End-effector position rows at the last knot (the goal's frames' rows of the reach kernel);
        their exact curvature (for the Hessian) and its rows."""
        if not self.goal.positions:
            return None
        K, L = self.kernels, self.layout
        others = [frame for frame in self.goal.positions if frame not in K.reach_frames]
        if others:
            raise ValueError(f"goal positions for {others}: only the end effectors {list(K.reach_frames)} have them")
        rows = [3 * K.reach_frames.index(frame) + i for frame in self.goal.positions for i in range(3)]
        size = K.reach.size1_out(0)
        jacobian = ca.densify(K.reach.jacobian()(q_last, ca.MX(size, 1)))[rows, :]
        final.add(K.reach(q_last)[rows] - targets, 0.0, 0.0, ca.horzcat(jacobian, ca.MX.zeros(len(rows), 2 * L.n)))
        q, lam = ca.MX.sym("q_last", L.nq), ca.MX.sym("lam_reach", len(rows))
        embed = sparse_ones(size, len(rows), rows, range(len(rows)))
        return ca.Function("reach_curvature", [q, lam], [K.reach_curvature(q, ca.mtimes(embed, lam))]), len(rows)

    def _named_constraints(self, X: ca.MX) -> list[NamedConstraint]:
        """Every limit of the table as (rows, samples) of the decision ``X``, whatever the screen:
        interval quantities at both ends of each interval, knot quantities at the knots, decision
        quantities on the variables."""
        K, setup, N = self.kernels, self.setup, self.layout.knots
        traj = self._trajectory(X)
        tau = [K.torque.map(N)(z) for z in (traj.starts, traj.ends)]
        r = ca.repmat(ca.DM(K.parameters), 1, N)
        evaluated = {Quantity.ARM_TORQUE: (K.torque_rows[Quantity.ARM_TORQUE], tau)}
        for kernel in K.row_kernels:
            ends = traj.ends if kernel.n_interval else traj.ends[:, -1]     # knot rows only: the last knot
            values = [kernel.value.map(N)(traj.starts, r), kernel.value.map(ends.size2())(ends, r[:, :ends.size2()])]
            evaluated.update({quantity: (part, values) for quantity, part in kernel.rows.items()})
        decision = {Quantity.ARM_POSITION: traj.Q[self.robot.arm_q_indices.tolist(), :], Quantity.ARM_SPEED: traj.V}
        named = []
        for entry in self.limits:
            if entry.quantity in decision:
                expr = decision[entry.quantity]
            else:
                rows, (start, end) = evaluated[entry.quantity]
                expr = ca.horzcat(start[rows, :], end[rows, :] if entry.quantity.order == 2 else end[rows, -1])
            lower, upper = entry.planning_bounds(setup)
            named.append(NamedConstraint(entry.name, entry.unit, expr, lower, upper, entry.labels(setup),
                                         entry.quantity))
        return named

    # --- reading a solution -----------------------------------------------------

    def unpack(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """Knot configurations (N+1, nq), arm rates (N+1, n), accelerations (N, n), duration (s)."""
        Q, V, A = self.layout.unpack(x)
        duration = float(x[-1]) if self.layout.free_time else float(self.settings.duration_s or 0.0)
        return Q, V, A, duration

    def limit_reports(self, x: np.ndarray) -> tuple[LimitReport, ...]:
        """The worst value of every named constraint at the decision ``x``."""
        return self.knot_values.reports(x)

    def full_velocities(self, Q: np.ndarray, V_arm: np.ndarray) -> np.ndarray:
        """Velocities (N+1, nv) at the knots: the base's from zero momentum."""
        return np.array(self._velocity(Q.T, V_arm.T)).T
