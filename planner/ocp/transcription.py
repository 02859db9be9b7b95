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
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import casadi as ca
import numpy as np

from planner.limits import Limit, Quantity, Stage, limits_for, torque_bound
from planner.ocp.derivatives import gauss_newton
from planner.ocp.kernels import PointKernels
from planner.ocp.layout import Layout, NamedConstraint, StageRows
from planner.ocp.settings import MIN_TIME_REGULARIZATION, Goal, OCPSettings
from planner.plan import LimitReport, worst_of
from planner.problem import MAX_DURATION_S, least_duration_s
from planner.setup import Setup


def _sparse(rows: int, cols: int, row_index: Sequence[int], col_index: Sequence[int]) -> ca.DM:
    return ca.DM(ca.Sparsity.triplet(rows, cols, list(row_index), list(col_index)), 1.0)


def _bounds_by_quantity(setup: Setup, limits: Sequence[Limit]) -> dict[Quantity, tuple[np.ndarray, np.ndarray]]:
    """The OCP's bounds per quantity: the intersection of the planning bounds of every limit on it."""
    bounds: dict[Quantity, tuple[np.ndarray, np.ndarray]] = {}
    for entry in limits:
        lower, upper = entry.planning_bounds(setup)
        if entry.quantity in bounds:
            lower, upper = np.maximum(bounds[entry.quantity][0], lower), np.minimum(bounds[entry.quantity][1], upper)
        bounds[entry.quantity] = (lower, upper)
    return bounds


class ConstantAccelerationCollocation:
    """The NLP of ``setup`` under ``settings`` towards ``goal``; ``guess_goal_q`` (nq,) is the
    configuration the minimum-jerk initial guess heads for."""

    name = "constant-acceleration inverse-dynamics collocation (stage-wise)"

    def __init__(self, setup: Setup, settings: OCPSettings, goal: Goal, guess_goal_q: np.ndarray):
        started = time.perf_counter()
        self.setup, self.settings, self.goal = setup, settings, goal
        self.robot = setup.robot
        self.start_q = np.asarray(setup.targets.start_q, dtype=float)
        self.limits = limits_for(Stage.PLAN)
        self.kernels = PointKernels(setup, self.limits, settings.compile_kernels)
        self.layout = Layout(self.robot.model.nq, len(self.robot.arm_joint_names), settings.knots,
                             settings.minimum_time)
        self.torque_bound = torque_bound(setup)
        self._bounds = _bounds_by_quantity(setup, self.limits)
        self._build()
        self.x0 = self.initial_guess(guess_goal_q)
        self.build_time_s = time.perf_counter() - started

    # --- bounds -----------------------------------------------------------------

    def _rows_bounds(self, quantities: Sequence[Quantity]) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of the kernel rows of ``quantities`` (unbounded where no limit names one)."""
        lows, highs = [], []
        for quantity in quantities:
            size = self.kernels.rows[quantity].stop - self.kernels.rows[quantity].start
            lower, upper = self._bounds.get(quantity, (np.full(size, -np.inf), np.full(size, np.inf)))
            lows.append(lower)
            highs.append(upper)
        return np.concatenate(lows) if lows else np.zeros(0), np.concatenate(highs) if highs else np.zeros(0)

    def tighten(self, quantity: Quantity, lower: np.ndarray, upper: np.ndarray) -> None:
        """Impose ``lower ≤ quantity ≤ upper`` (per column) too, where tighter than now: the
        certification's response to a limit missed between the knots.  No rebuild."""
        old_lower, old_upper = self._bounds[quantity]
        self._bounds[quantity] = (np.maximum(old_lower, lower), np.minimum(old_upper, upper))
        self._assemble_bounds()

    def planning_bounds(self, quantity: Quantity) -> tuple[np.ndarray, np.ndarray]:
        """The bounds the NLP imposes on ``quantity`` now (columns,)."""
        lower, upper = self._bounds[quantity]
        return lower.copy(), upper.copy()

    def _assemble_bounds(self) -> None:
        """lbg/ubg and lbx/ubx from the current bounds per quantity."""
        interval = self._rows_bounds(self.kernels.interval)
        knot = self._rows_bounds(self.kernels.knot)
        by_kind = {"interval": interval, "point": (np.concatenate([interval[0], knot[0]]),
                                                   np.concatenate([interval[1], knot[1]]))}
        lows, highs = [], []
        for rows in self._stages:
            for lower, upper, kind in zip(rows.lower, rows.upper, rows.kinds):
                lower, upper = by_kind.get(kind, (lower, upper))
                lows.append(lower)
                highs.append(upper)
        self.lbg, self.ubg = np.concatenate(lows), np.concatenate(highs)
        self.lbx, self.ubx = self._variable_bounds()

    def _variable_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Arm joint ranges and speeds on every knot (the decision-variable limits); for minimum time,
        T from one rig period per interval to the longest scenario duration."""
        L, arm_q = self.layout, self.robot.arm_q_indices
        lower, upper = np.full(L.nw, -np.inf), np.full(L.nw, np.inf)
        for quantity, columns in ((Quantity.ARM_POSITION, arm_q), (Quantity.ARM_SPEED, np.arange(L.nq, L.nq + L.n))):
            if quantity in self._bounds:
                lower[columns], upper[columns] = self._bounds[quantity]
        shortest = least_duration_s(L.knots, self.setup.rig.sample_period_s)
        low_t, high_t = ([np.array([shortest])], [np.array([MAX_DURATION_S])]) if L.free_time else ([], [])
        return (np.concatenate([np.tile(lower, L.knots), lower[:L.nx]] + low_t),
                np.concatenate([np.tile(upper, L.knots), upper[:L.nx]] + high_t))

    # --- the NLP ----------------------------------------------------------------

    def _build(self) -> None:
        robot, s, L, K, goal = self.robot, self.settings, self.layout, self.kernels, self.goal
        N, n, nq, nx, nw = L.knots, L.n, L.nq, L.nx, L.nw
        arm_q = robot.arm_q_indices
        X = ca.MX.sym("x", L.size)
        W = ca.reshape(X[:N * nw], nw, N)
        last = X[N * nw:N * nw + nx]
        T = X[-1] if s.duration_s is None else ca.MX(s.duration_s)
        h = T / N
        Q = ca.horzcat(W[:nq, :], last[:nq])
        V = ca.horzcat(W[nq:nq + n, :], last[nq:nq + n])
        Prev = ca.horzcat(W[nq + n:nx, :], last[nq + n:])
        A = W[nx:, :]
        starts = ca.vertcat(Q[:, :-1], V[:, :-1], A)          # (q_k, v_k, a_k)
        ends = ca.vertcat(Q[:, 1:], V[:, 1:], Prev[:, 1:])     # (q_k+1, v_k+1, p_k+1)

        n_targets = len(goal.joints) + 3 * len(goal.positions)
        n_waypoints = sum(values.size for _, values in goal.waypoints)
        P = ca.MX.sym("p", n_targets + nq + n_waypoints)
        targets, start_q, waypoint_values = P[:n_targets], P[n_targets:n_targets + nq], P[n_targets + nq:]
        self.parameters = np.concatenate([goal.target_vector(), self.start_q]
                                         + [values for _, values in goal.waypoints])

        point_start, point_end = K.point.map(N)(starts), K.point.map(N)(ends)
        steps = K.step.map(N)(starts, ca.repmat(h, 1, N))
        dynamics = ca.horzcat(W[:nx, 1:], last) - ca.vertcat(steps, A)
        n_int = K.n_interval

        # selections: point inputs → stage variables
        select_start = _sparse(nq + 2 * n, nw, range(nq + 2 * n), list(range(nq + n)) + list(range(nx, nw)))
        select_end = _sparse(nq + 2 * n, nw, range(nx), range(nx))
        select_a = _sparse(n, nw, range(n), range(nx, nw))
        if L.free_time:
            step_jac = point_jac_start = point_jac_end = None
        else:
            step_jac = K.mapped_jacobians(K.step, N, starts, ca.repmat(h, 1, N))[0]
            point_jac_start = K.mapped_jacobians(K.point, N, starts)[0]
            point_jac_end = K.mapped_jacobians(K.point, N, ends)[0]
        arm_rows = _sparse(len(arm_q), nw, range(len(arm_q)), arm_q.tolist())

        c_effort = np.sqrt(s.weight_effort / 2) / self.torque_bound
        effort_weight = h * c_effort**2       # objective Σ effort_weight·τ² at every interval end
        stages = [StageRows() for _ in range(N + 1)]
        for k in range(N):
            rows = stages[k]
            jac_dyn = None if step_jac is None else -ca.vertcat(ca.mtimes(step_jac[k], select_start), select_a)
            rows.add(dynamics[:, k], 0.0, 0.0, jac_dyn)
            if k == 0:
                rows.add(ca.vertcat(Q[:, 0] - start_q, V[:, 0], Prev[:, 0]), 0.0, 0.0, _sparse(nx, nw, range(nx),
                                                                                               range(nx)))
            self._add_point(rows, point_start[:, k], None if point_jac_start is None else point_jac_start[k],
                            select_start, starts[:, k], "point", effort_weight)
            if k >= 1:
                self._add_point(rows, point_end[:n_int, k - 1],
                                None if point_jac_end is None else point_jac_end[k - 1][:n_int, :],
                                select_end, ends[:, k - 1], "interval", effort_weight)
        final = stages[N]
        self._add_point(final, point_end[:, N - 1], None if point_jac_end is None else point_jac_end[N - 1],
                        ca.DM.eye(nx), ends[:, N - 1], "point", effort_weight)
        final.add(V[:, N], 0.0, 0.0, _sparse(n, nx, range(n), range(nq, nq + n)))
        offset = 0
        for knot, values in goal.waypoints:
            selection = arm_rows if knot < N else arm_rows[:, :nx]
            stages[knot].add(Q[arm_q.tolist(), knot] - waypoint_values[offset:offset + values.size], 0.0, 0.0,
                             selection)
            offset += values.size
        for i, index in enumerate(goal.joints):
            final.add(Q[int(arm_q[index]), N] - targets[i], 0.0, 0.0, _sparse(1, nx, [0], [int(arm_q[index])]))
        self.reach_curvature = self._add_reach(final, Q[:, N], targets[len(goal.joints):])

        g = ca.vertcat(*[value for rows in stages for value in rows.values])
        self._stages = stages
        self._assemble_bounds()
        self.stage_ng = [rows.count - (nx if k < N else 0) for k, rows in enumerate(stages)]

        c_smooth = np.sqrt(s.weight_smoothness)
        c_attitude = np.sqrt(4 * s.weight_base_attitude)
        tau_start, tau_end = point_start[:n, :], point_end[:n, :]
        attitude = Q[3:6, :] if robot.floating else ca.MX.zeros(0, N + 1)
        regularisation = h * (ca.sumsqr(c_effort * tau_start) + ca.sumsqr(c_effort * tau_end)
                              + ca.sumsqr(c_smooth * A) + ca.sumsqr(c_attitude * attitude))
        objective = MIN_TIME_REGULARIZATION * regularisation + T if L.free_time else regularisation

        self.constraints = self._named_constraints(Q, V, point_start, point_end)
        self.report_fn = ca.Function("report", [X], [c.expr for c in self.constraints])
        self.nlp = {"x": X, "f": objective, "g": g, "p": P}
        self.n_variables, self.n_constraints = X.numel(), g.numel()
        self.derivatives = None if L.free_time else gauss_newton(
            self, X, P, g, objective, stages, starts, ends, c_effort * np.sqrt(float(h)),
            c_smooth * np.sqrt(float(h)), c_attitude * np.sqrt(float(h)), select_start, select_end, select_a)

    def _add_reach(self, final: StageRows, q_last: ca.MX, targets: ca.MX) -> tuple[ca.Function, int] | None:
        """End-effector position rows at the last knot; their exact curvature (for the Hessian)."""
        if not self.goal.positions:
            return None
        n = self.layout.n
        q = ca.MX.sym("q_last", self.layout.nq)
        expr = ca.vertcat(*[self.kernels.sym.frame_position(frame)(q) for frame in self.goal.positions])
        reach = ca.Function("reach", [q], [expr])
        jacobian = ca.Function("reach_jacobian", [q], [ca.horzcat(ca.densify(ca.jacobian(expr, q)),
                                                                  ca.MX.zeros(expr.numel(), 2 * n))])
        lam = ca.MX.sym("lam_reach", expr.numel())
        curvature = ca.Function("reach_curvature", [q, lam], [ca.densify(ca.hessian(ca.dot(lam, expr), q)[0])])
        final.add(reach(q_last) - targets, 0.0, 0.0, jacobian(q_last))
        return curvature, int(expr.numel())

    def _add_point(self, rows: StageRows, value: ca.MX, jacobian: ca.MX | None, selection: ca.DM, point: ca.MX,
                   kind: str, effort_weight: ca.MX | np.ndarray) -> None:
        """Rows of the per-point kernel at ``point`` (the first ``value.numel()`` outputs: all of
        them, ``kind`` "point", or the interval rows, "interval"), with their Jacobian w.r.t. the
        stage variables, and one reverse sweep for their ``Jᵀλ`` and the gradient of the effort
        term ``Σ effort_weight·τ²`` at this point."""
        total, n = self.kernels.point.size1_out(0), self.layout.n
        seed = ca.vertcat(2 * effort_weight * value[:n], ca.MX.zeros(total - n))

        def transposed(lam: ca.MX, lam_f: ca.MX) -> ca.MX:
            padded = ca.vertcat(lam, ca.MX.zeros(total - value.numel())) if value.numel() < total else lam
            return ca.mtimes(selection.T, self.kernels.point_vjp(point, padded + lam_f * seed))
        rows.add(value, -np.inf, np.inf, None if jacobian is None else ca.mtimes(jacobian, selection), transposed,
                 kind)

    def _named_constraints(self, Q: ca.MX, V: ca.MX, point_start: ca.MX, point_end: ca.MX) -> list[NamedConstraint]:
        """Every limit of the table as (rows, samples): interval quantities at both ends of each
        interval, knot quantities at the knots, decision quantities on the variables."""
        K, setup = self.kernels, self.setup
        n_int = K.n_interval
        both = ca.horzcat(point_start[:n_int, :], point_end[:n_int, :])
        knots = ca.horzcat(point_start[n_int:, :], point_end[n_int:, -1])
        decision = {Quantity.ARM_POSITION: Q[self.robot.arm_q_indices.tolist(), :], Quantity.ARM_SPEED: V}
        named = []
        for entry in self.limits:
            if entry.quantity in decision:
                expr = decision[entry.quantity]
            else:
                rows = K.rows[entry.quantity]
                expr = both[rows, :] if entry.quantity in K.interval else knots[rows.start - n_int:rows.stop - n_int, :]
            lower, upper = entry.planning_bounds(setup)
            named.append(NamedConstraint(entry.name, entry.unit, expr, lower, upper, entry.labels(setup)))
        return named

    def initial_guess(self, goal_q: np.ndarray) -> np.ndarray:
        """Minimum-jerk arm motion from the start to ``goal_q`` (nq,), base held."""
        L = self.layout
        N = L.knots
        duration = self.settings.duration_s or 4.0
        tau = np.linspace(0.0, 1.0, N + 1)
        shape = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
        rate = (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / duration
        arm_q = self.robot.arm_q_indices
        delta = goal_q[arm_q] - self.start_q[arm_q]
        Q = np.tile(self.start_q, (N + 1, 1))
        Q[:, arm_q] += shape[:, None] * delta[None, :]
        V = rate[:, None] * delta[None, :]
        A = np.diff(V, axis=0) / (duration / N)
        return L.pack(Q, V, A, duration)

    # --- reading a solution -----------------------------------------------------

    def unpack(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """Knot configurations (N+1, nq), arm rates (N+1, n), accelerations (N, n), duration (s)."""
        Q, V, A = self.layout.unpack(x)
        duration = float(x[-1]) if self.layout.free_time else float(self.settings.duration_s or 0.0)
        return Q, V, A, duration

    def limit_reports(self, x: np.ndarray) -> tuple[LimitReport, ...]:
        """The worst value of every named constraint at the decision ``x``."""
        values = self.report_fn(x)
        values = values if isinstance(values, (list, tuple)) else [values]
        return tuple(worst_of(c.name, c.unit, np.asarray(value).T, c.lower[None, :], c.upper[None, :], c.labels)
                     for c, value in zip(self.constraints, values))

    def full_velocities(self, Q: np.ndarray, V_arm: np.ndarray) -> np.ndarray:
        """Velocities (N+1, nv) at the knots: the base's from zero momentum."""
        return np.array(self.kernels.velocity.map(Q.shape[0])(Q.T, V_arm.T)).T
