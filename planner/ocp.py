"""The optimal-control problem: a stage-wise NLP on the symbolic twin, solved by fatrop or IPOPT.

Transcription (:class:`ConstantAccelerationCollocation`): inverse-dynamics
collocation with piecewise-constant arm accelerations, laid out as an optimal
control problem in stages.  Stage ``k`` holds the state ``x_k = (q_k, v_k, p_k)``
(configuration, arm rates, and ``p_k = a_{k-1}``, the acceleration of the interval
that ends at knot k) and the control ``a_k``.  The dynamics are explicit:

- arm joints exactly, ``q+ = q + h v + h²/2 a``, ``v+ = v + h a``, ``p+ = a``;
- a free-floating base by the trapezoid rule on SE(3) of the zero-momentum base
  velocity, which depends on the arm joints and rates only (so the step is explicit).

The DD torques are the 0 g inverse dynamics at both ends of every interval:
``(q_k, v_k, a_k)`` at its start and ``(q_k+1, v_k+1, p_k+1)`` at its end, so every
constraint of stage k depends on stage k's variables only.  The rig constraints
(suspension joints by the closed-form IK inside the graph, their rates,
accelerations and actuator efforts, gimbal clearance, the inclination the servos'
lag gives, the tension of the tension-loop model) sit at the same points.
Every constraint has a name and a unit; :meth:`OCP.limit_reports` speaks of them
by those names.

Derivatives: the Jacobian of the constraints is assembled from the compiled
per-point Jacobians, stage by stage; the Hessian of the Lagrangian is
Gauss-Newton (2 JᵀJ of the least-squares objective) plus the exact curvature of
the end-effector goals.  Solver: fatrop (Riccati-based interior point for this
stage structure; its functions are one compiled library per problem) for a fixed
duration, IPOPT (L-BFGS) for minimum time, and IPOPT as the fallback when fatrop
does not converge.  Why, measured on a 2-core machine for ``dual-arm-reach``
(20 knots):

- IPOPT on the earlier layout (knot variables, implicit trapezoid, exact
  base-integration curvature): 12 iterations, 0.8 s cold; warm re-solve after a
  1 cm target shift 4 iterations, 0.3 s, of which MUMPS took 22 ms an iteration
  and its symbolic factorisation 20 ms a solve.
- This layout with IPOPT: 13 iterations, 0.85 s cold; 5, 0.27 s warm.
- This layout with fatrop: 13 iterations, 0.35 s cold; 7, 0.18 s warm, of
  which fatrop's own linear algebra is about 3 ms an iteration.
- Keeping the exact curvature of the base step in fatrop's Hessian made it
  indefinite: 32 iterations cold, 16 warm.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np

from dynamics.codegen import compiled_bundle
from dynamics.params import RigParams
from dynamics.robot import RobotModel
from dynamics.suspension import SuspensionArm
from dynamics.wires import constant_tensions
from planner.ocp_kernels import PointKernels
from planner.plan import LimitReport, Plan, PlanStatus, SolverStats, worst_of

__all__ = ["OCP", "ConstantAccelerationCollocation", "Goal", "OCPSettings"]

MIN_TIME_REGULARIZATION = 1e-3
"""Minimum time: weight of the effort, attitude and smoothness terms beside T (s),
small enough that T decides, large enough to keep the optimum unique."""

TORQUE_ENVELOPE = 0.98
"""Fraction of the torque bound imposed at the knots, keeping 2 % for the variation
of the inverse dynamics between knots (checked on the 1 ms grid by verification)."""

IPOPT_WARM_START_OPTIONS = {"ipopt.warm_start_init_point": "yes", "ipopt.mu_init": 1e-5,
                            "ipopt.warm_start_bound_push": 1e-9, "ipopt.warm_start_slack_bound_push": 1e-9,
                            "ipopt.warm_start_mult_bound_push": 1e-9, "ipopt.mu_strategy": "monotone"}
"""IPOPT's warm-start mode for a re-solve from a previous primal-dual solution."""

FATROP_TOLERANCE = 1e-6
"""fatrop's overall NLP error at convergence (as IPOPT's ``tol``)."""

FATROP_WARM_START_OPTIONS = {"mu_init": 1e-7, "bound_push": 1e-9, "tolerance": 1e-5}
"""fatrop from a previous solution: it takes the primal point only, so the barrier
starts small and the point is not pushed off its active bounds; a re-solve stops at
an NLP error of 1e-5 (the end conditions are still checked to 1e-5 and every limit
on the 1 ms grid by verification).  Measured for a 1 cm shift of the dual-arm
targets: 5 iterations (7 at 1e-6), against 13 cold."""

SOLVERS = ("auto", "fatrop", "ipopt")


@dataclass(frozen=True)
class OCPSettings:
    """Limits, weights and solver choice the OCP needs (filled from a scenario).

    Durations in s, torques in N·m, angles in rad, tensions in N.
    """

    duration_s: float | None
    knots: int
    torque_scale: float = 1.0
    speed_scale: float = 1.0
    gravity_margin_Nm: float = 0.5
    inclination_rad: float = 0.005
    weight_effort: float = 1.0
    weight_base_attitude: float = 10.0
    weight_smoothness: float = 0.01
    max_iterations: int = 500
    """Iteration cap of either solver."""
    solver: str = "auto"
    """"auto": fatrop for a fixed duration (IPOPT if fatrop does not converge), IPOPT
    for minimum time; "fatrop"; "ipopt"."""
    hessian_approximation: str = "auto"
    """"auto" (Gauss-Newton for a fixed duration, L-BFGS for minimum time),
    "gauss-newton" (fixed duration only) or "limited-memory" (IPOPT only).  Minimum
    time makes limits active, whose curvature Gauss-Newton leaves out: L-BFGS took 42
    iterations (1.7 s) on the dual-arm minimum-time reach, Gauss-Newton 64 (6.5 s)."""
    compile_kernels: bool = True


@dataclass(frozen=True)
class Goal:
    """End conditions: arm joint targets (indices into the arm vector, values in rad)
    and end-effector position targets (frame name → W position in m)."""

    joints: dict[int, float]
    positions: dict[str, np.ndarray]
    waypoints: tuple[tuple[int, np.ndarray], ...] = ()
    """(knot index, arm-joint vector in rad) the path passes through."""


class ConstantAccelerationCollocation:
    """The transcription: stages (q, v, previous a | a), torques by inverse dynamics at
    both ends of each interval.  Swappable: anything with
    ``build(robot, arms, rig, settings, start_q, goal, guess_q)`` returning an OCP."""

    name = "constant-acceleration inverse-dynamics collocation (stage-wise)"

    def build(self, robot: RobotModel, arms: tuple[SuspensionArm, ...], rig: RigParams, settings: OCPSettings,
              start_q: np.ndarray, goal: Goal, guess_goal_q: np.ndarray) -> OCP:
        return OCP(robot, arms, rig, settings, start_q, goal, guess_goal_q)


@dataclass(frozen=True)
class _Layout:
    """Where things are in the decision vector: N stages ``w_k = (q, v, p, a)`` then
    ``x_N = (q, v, p)``, then T (s) for minimum time."""

    nq: int
    n: int
    knots: int
    free_time: bool

    @property
    def nx(self) -> int:
        return self.nq + 2 * self.n

    @property
    def nw(self) -> int:
        return self.nx + self.n

    @property
    def size(self) -> int:
        return self.knots * self.nw + self.nx + int(self.free_time)

    def pack(self, Q: np.ndarray, V: np.ndarray, A: np.ndarray, duration: float) -> np.ndarray:
        """Decision vector from knots Q (N+1, nq), rates V (N+1, n), accelerations A (N, n)."""
        previous = np.vstack([np.zeros(self.n), A])
        stages = np.hstack([Q[:-1], V[:-1], previous[:-1], A]).ravel()
        parts = [stages, Q[-1], V[-1], previous[-1]] + ([np.array([duration])] if self.free_time else [])
        return np.concatenate(parts)

    def unpack(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Knots Q (N+1, nq), rates V (N+1, n), accelerations A (N, n)."""
        N, nq, n = self.knots, self.nq, self.n
        stages = x[:N * self.nw].reshape(N, self.nw)
        last = x[N * self.nw:N * self.nw + self.nx]
        Q = np.vstack([stages[:, :nq], last[:nq]])
        V = np.vstack([stages[:, nq:nq + n], last[nq:nq + n]])
        return Q, V, stages[:, self.nx:]


@dataclass
class _Constraint:
    name: str
    unit: str
    expr: ca.MX          # shape (n, K): column per sample
    lower: np.ndarray    # (n,)
    upper: np.ndarray
    labels: list[str]


class _Rows:
    """The constraint rows of one stage: values, bounds, Jacobian blocks (w.r.t. the
    stage's own variables) and their transposed products ``(λ, λ_f) ↦ Jᵀλ`` (plus, for
    the per-point rows, the objective's gradient through the same reverse sweep)."""

    def __init__(self) -> None:
        self.values: list[ca.MX] = []
        self.lower: list[np.ndarray] = []
        self.upper: list[np.ndarray] = []
        self.jacobians: list[ca.MX | ca.DM | None] = []
        self.transposed: list[Callable[[ca.MX, ca.MX], ca.MX]] = []

    def add(self, value: ca.MX, lower: float | np.ndarray, upper: float | np.ndarray,
            jacobian: ca.MX | ca.DM | None, transposed: Callable[[ca.MX, ca.MX], ca.MX] | None = None) -> None:
        rows = value.numel()
        self.values.append(value)
        self.lower.append(np.broadcast_to(np.asarray(lower, dtype=float), (rows,)))
        self.upper.append(np.broadcast_to(np.asarray(upper, dtype=float), (rows,)))
        self.jacobians.append(jacobian)
        self.transposed.append(transposed or (lambda lam, lam_f, jac=jacobian: ca.mtimes(jac.T, lam)))

    @property
    def count(self) -> int:
        return sum(v.numel() for v in self.values)

    def vector_jacobian(self, lam: ca.MX, lam_f: ca.MX) -> ca.MX:
        """Σ Jᵀλ over the groups (``lam`` this stage's multipliers) plus ``lam_f`` times the
        objective's torque terms."""
        total, offset = 0, 0
        for value, product in zip(self.values, self.transposed):
            total = total + product(lam[offset:offset + value.numel()], lam_f)
            offset += value.numel()
        return total


class OCP:
    """One built NLP; :meth:`solve` returns a :class:`Plan` (never None)."""

    def __init__(self, robot: RobotModel, arms: tuple[SuspensionArm, ...], rig: RigParams,
                 settings: OCPSettings, start_q: np.ndarray, goal: Goal, guess_goal_q: np.ndarray):
        if settings.solver not in SOLVERS:
            raise ValueError(f"OCPSettings.solver = {settings.solver!r}: allowed {', '.join(map(repr, SOLVERS))}")
        if settings.hessian_approximation not in ("auto", "gauss-newton", "limited-memory"):
            raise ValueError(f"OCPSettings.hessian_approximation = {settings.hessian_approximation!r}: allowed "
                             f"'auto', 'gauss-newton', 'limited-memory'")
        if settings.duration_s is None and settings.hessian_approximation == "gauss-newton":
            raise ValueError("OCPSettings.hessian_approximation = 'gauss-newton': minimum time (duration None) "
                             "allows 'auto' or 'limited-memory'")
        started = time.perf_counter()
        self.robot, self.arms, self.rig, self.settings = robot, arms, rig, settings
        self.start_q = np.asarray(start_q, dtype=float)
        self.goal = goal
        self.nominal_tensions = constant_tensions(robot, rig.gravity_m_s2).tensions_N
        loop = rig.tension_loop
        self.tension_gain = loop.ripple_gain_kg
        self.kernels = PointKernels(robot, arms, rig, self.nominal_tensions, self.tension_gain,
                                    settings.compile_kernels)
        n = len(robot.arm_joint_names)
        self.layout = _Layout(robot.model.nq, n, settings.knots, settings.duration_s is None)
        self._build()
        self.x0 = self._initial_guess(guess_goal_q)
        self._make_solvers()
        self.build_time_s = time.perf_counter() - started

    # --- building ---------------------------------------------------------------

    def _build(self) -> None:
        robot, s, L, K = self.robot, self.settings, self.layout, self.kernels
        model = robot.model
        N, n, nq, nx, nw = L.knots, L.n, L.nq, L.nx, L.nw
        arm_q = robot.arm_q_indices
        X = ca.MX.sym("x", L.size)
        W = ca.reshape(X[:N * nw], nw, N)
        last = X[N * nw:N * nw + nx]
        T = X[-1] if L.free_time else ca.MX(s.duration_s)
        h = T / N
        Q = ca.horzcat(W[:nq, :], last[:nq])
        V = ca.horzcat(W[nq:nq + n, :], last[nq:nq + n])
        Prev = ca.horzcat(W[nq + n:nx, :], last[nq + n:])
        A = W[nx:, :]
        starts = ca.vertcat(Q[:, :-1], V[:, :-1], A)          # (q_k, v_k, a_k)
        ends = ca.vertcat(Q[:, 1:], V[:, 1:], Prev[:, 1:])     # (q_k+1, v_k+1, p_k+1)

        self._goal_keys = (tuple(self.goal.joints), tuple(self.goal.positions))
        n_targets = len(self.goal.joints) + 3 * len(self.goal.positions)
        n_waypoints = sum(values.size for _, values in self.goal.waypoints)
        P = ca.MX.sym("p", n_targets + nq + n_waypoints)
        targets, start_q, waypoint_values = P[:n_targets], P[n_targets:n_targets + nq], P[n_targets + nq:]
        self.parameters = np.concatenate([self._target_vector(self.goal), self.start_q]
                                         + [values for _, values in self.goal.waypoints])

        point_start, point_end = K.point.map(N)(starts), K.point.map(N)(ends)
        steps = K.step.map(N)(starts, ca.repmat(h, 1, N))
        next_state = ca.horzcat(W[:nx, 1:], last)
        dynamics = next_state - ca.vertcat(steps, A)
        n_int = K.n_interval

        # selections: point inputs → stage variables
        select_start = ca.DM(ca.Sparsity.triplet(nq + 2 * n, nw, list(range(nq + 2 * n)),
                                                 list(range(nq + n)) + list(range(nx, nw))), 1.0)
        select_end = ca.DM(ca.Sparsity.triplet(nq + 2 * n, nw, list(range(nx)), list(range(nx))), 1.0)
        select_end_last = ca.DM.eye(nx)
        select_a = ca.DM(ca.Sparsity.triplet(n, nw, list(range(n)), list(range(nx, nw))), 1.0)
        if L.free_time:
            step_jac = point_jac_start = point_jac_end = None
        else:
            step_jac = K.mapped_jacobians(K.step, N, starts, ca.repmat(h, 1, N))[0]
            point_jac_start = K.mapped_jacobians(K.point, N, starts)[0]
            point_jac_end = K.mapped_jacobians(K.point, N, ends)[0]

        limit = model.effortLimit[robot.arm_v_indices] * s.torque_scale - s.gravity_margin_Nm
        self.torque_bound = np.maximum(limit, 1e-6)
        torque = TORQUE_ENVELOPE * self.torque_bound
        interval_lo, interval_hi, knot_lo, knot_hi = self._point_bounds(torque)
        arm_rows = ca.DM(ca.Sparsity.triplet(len(arm_q), nw, list(range(len(arm_q))), arm_q.tolist()), 1.0)

        c_effort = np.sqrt(s.weight_effort / 2) / self.torque_bound
        effort_weight = h * c_effort**2       # objective Σ effort_weight·τ² at every interval end
        stages = [_Rows() for _ in range(N + 1)]
        for k in range(N):
            rows = stages[k]
            jac_dyn = None if step_jac is None else -ca.vertcat(ca.mtimes(step_jac[k], select_start), select_a)
            rows.add(dynamics[:, k], 0.0, 0.0, jac_dyn)
            if k == 0:
                start_rows = ca.DM(ca.Sparsity.triplet(nx, nw, list(range(nx)), list(range(nx))), 1.0)
                rows.add(ca.vertcat(Q[:, 0] - start_q, V[:, 0], Prev[:, 0]), 0.0, 0.0, start_rows)
            self._add_point(rows, point_start[:, k], None if point_jac_start is None else point_jac_start[k],
                            select_start, starts[:, k], np.concatenate([interval_lo, knot_lo]),
                            np.concatenate([interval_hi, knot_hi]), effort_weight)
            if k >= 1:
                self._add_point(rows, point_end[:n_int, k - 1],
                                None if point_jac_end is None else point_jac_end[k - 1][:n_int, :],
                                select_end, ends[:, k - 1], interval_lo, interval_hi, effort_weight)
        final = stages[N]
        self._add_point(final, point_end[:, N - 1], None if point_jac_end is None else point_jac_end[N - 1],
                        select_end_last, ends[:, N - 1], np.concatenate([interval_lo, knot_lo]),
                        np.concatenate([interval_hi, knot_hi]), effort_weight)
        final.add(V[:, N], 0.0, 0.0, ca.DM(ca.Sparsity.triplet(n, nx, list(range(n)), list(range(nq, nq + n))), 1.0))
        offset = 0
        for knot, values in self.goal.waypoints:
            selection = arm_rows if knot < N else arm_rows[:, :nx]
            stages[knot].add(Q[arm_q.tolist(), knot] - waypoint_values[offset:offset + values.size], 0.0, 0.0,
                             selection)
            offset += values.size
        for i, index in enumerate(self.goal.joints):
            final.add(Q[int(arm_q[index]), N] - targets[i], 0.0, 0.0,
                      ca.DM(ca.Sparsity.triplet(1, nx, [0], [int(arm_q[index])]), 1.0))
        q_last = ca.MX.sym("q_last", nq)
        reach_expr = ca.vertcat(*[K.sym.frame_position(frame)(q_last) for frame in self.goal.positions])
        self._reach_curvature = None
        if self.goal.positions:
            reach = ca.Function("reach", [q_last], [reach_expr])
            reach_jac = ca.horzcat(ca.densify(ca.jacobian(reach_expr, q_last)), ca.MX.zeros(reach_expr.numel(),
                                                                                          2 * n))
            reach_jac_fun = ca.Function("reach_jacobian", [q_last], [reach_jac])
            lam_reach = ca.MX.sym("lam_reach", reach_expr.numel())
            self._reach_curvature = (ca.Function("reach_curvature", [q_last, lam_reach],
                                                 [ca.densify(ca.hessian(ca.dot(lam_reach, reach_expr), q_last)[0])]),
                                     reach_expr.numel())
            final.add(reach(Q[:, N]) - targets[len(self.goal.joints):], 0.0, 0.0, reach_jac_fun(Q[:, N]))

        g = ca.vertcat(*[value for rows in stages for value in rows.values])
        self.lbg = np.concatenate([b for rows in stages for b in rows.lower])
        self.ubg = np.concatenate([b for rows in stages for b in rows.upper])
        self._stage_ng = [rows.count - (nx if k < N else 0) for k, rows in enumerate(stages)]

        # objective: trapezoid of the squared normalised torques, smoothness, base attitude
        c_smooth = np.sqrt(s.weight_smoothness)
        c_attitude = np.sqrt(4 * s.weight_base_attitude)
        tau_start, tau_end = point_start[:n, :], point_end[:n, :]
        attitude = Q[3:6, :] if robot.floating else ca.MX.zeros(0, N + 1)
        regularisation = h * (ca.sumsqr(c_effort * tau_start) + ca.sumsqr(c_effort * tau_end)
                              + ca.sumsqr(c_smooth * A) + ca.sumsqr(c_attitude * attitude))
        objective = MIN_TIME_REGULARIZATION * regularisation + T if L.free_time else regularisation

        self._constraints = self._named_constraints(Q, V, point_start, point_end, torque, interval_lo, interval_hi,
                                                    knot_lo, knot_hi)
        self._report_fn = ca.Function("report", [X], [c.expr for c in self._constraints])
        self.lbx, self.ubx = self._variable_bounds()
        self.nlp = {"x": X, "f": objective, "g": g, "p": P}
        self.n_variables, self.n_constraints = X.numel(), g.numel()
        if not L.free_time:
            self._derivatives = self._gauss_newton(X, P, g, objective, stages, starts, ends,
                                                   c_effort * np.sqrt(float(h)), c_smooth * np.sqrt(float(h)),
                                                   c_attitude * np.sqrt(float(h)), select_start, select_end,
                                                   select_a)

    def _add_point(self, rows: _Rows, value: ca.MX, jacobian: ca.MX | None, selection: ca.DM, point: ca.MX,
                   lower: np.ndarray, upper: np.ndarray, effort_weight: ca.MX | np.ndarray) -> None:
        """Rows of the per-point kernel at ``point`` (the first ``value.numel()`` outputs),
        with their Jacobian w.r.t. the stage variables, and one reverse sweep for their
        ``Jᵀλ`` and the gradient of the effort term ``Σ effort_weight·τ²`` at this point."""
        total, n = self.kernels.point.size1_out(0), self.layout.n
        seed = ca.vertcat(2 * effort_weight * value[:n], ca.MX.zeros(total - n))

        def transposed(lam: ca.MX, lam_f: ca.MX) -> ca.MX:
            padded = ca.vertcat(lam, ca.MX.zeros(total - value.numel())) if value.numel() < total else lam
            return ca.mtimes(selection.T, self.kernels.point_vjp(point, padded + lam_f * seed))
        rows.add(value, lower, upper, None if jacobian is None else ca.mtimes(jacobian, selection), transposed)

    def _point_bounds(self, torque: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Bounds of the interval rows and of the knot rows of the per-point kernel."""
        rig, ns = self.rig, len(self.arms)
        p = rig.suspension_arm
        nw = self.kernels.n_wires
        loop = rig.tension_loop
        friction = loop.residual_friction_N
        nominal = self.nominal_tensions
        room = np.minimum(rig.wires.usable_max_N - nominal, nominal - rig.wires.usable_min_N) - friction
        interval_lo = np.concatenate([-torque, -np.tile(p.acceleration_limits, ns), -np.tile(p.force_limits, ns),
                                      nominal - room])
        interval_hi = np.concatenate([torque, np.tile(p.acceleration_limits, ns), np.tile(p.force_limits, ns),
                                      nominal + room])
        knot_lo = np.concatenate([np.tile(p.lower, ns), -np.tile(p.speed_limits, ns), np.full(nw, -np.inf),
                                  np.full(nw, -np.inf)])
        knot_hi = np.concatenate([np.tile(p.upper, ns), np.tile(p.speed_limits, ns),
                                  np.full(nw, rig.suspension_height_m - rig.gimbal_clearance_m),
                                  np.full(nw, self.settings.inclination_rad)])
        return interval_lo, interval_hi, knot_lo, knot_hi

    def _named_constraints(self, Q, V, point_start, point_end, torque, interval_lo, interval_hi, knot_lo,
                           knot_hi) -> list[_Constraint]:
        """Every named constraint as (rows, samples): interval quantities at both ends of
        each interval, knot quantities at the knots."""
        robot, K = self.robot, self.kernels
        n, ns, nw = self.layout.n, K.n_suspension, K.n_wires
        n_int = K.n_interval
        both = ca.horzcat(point_start[:n_int, :], point_end[:n_int, :])
        knots = ca.horzcat(point_start[n_int:, :], point_end[n_int:, -1])
        arm_q = robot.arm_q_indices
        model = robot.model
        speed = model.velocityLimit[robot.arm_v_indices] * self.settings.speed_scale
        names = list(robot.arm_joint_names)
        labels = [name for arm in self.arms for name in arm.joint_names]
        wires = list(robot.gimbal_frames)
        i_acc, i_force, i_tension = n, n + ns, n + 2 * ns
        j_speed, j_z, j_incl = ns, 2 * ns, 2 * ns + nw
        return [
            _Constraint("dd_torque", "N·m", both[0:n, :], -torque, torque, names),
            _Constraint("joint_speed", "rad/s", V, -speed, speed, names),
            _Constraint("joint_position", "rad", Q[arm_q.tolist(), :], model.lowerPositionLimit[arm_q],
                        model.upperPositionLimit[arm_q], names),
            _Constraint("suspension_range", "rad|m", knots[0:ns, :], knot_lo[:ns], knot_hi[:ns], labels),
            _Constraint("suspension_speed", "rad/s|m/s", knots[j_speed:j_z, :], knot_lo[j_speed:j_z],
                        knot_hi[j_speed:j_z], labels),
            _Constraint("suspension_acceleration", "rad/s²|m/s²", both[i_acc:i_force, :],
                        interval_lo[i_acc:i_force], interval_hi[i_acc:i_force], labels),
            _Constraint("suspension_force", "N·m|N", both[i_force:i_tension, :], interval_lo[i_force:i_tension],
                        interval_hi[i_force:i_tension], labels),
            _Constraint("gimbal_below_suspension", "m", knots[j_z:j_incl, :], knot_lo[j_z:j_incl],
                        knot_hi[j_z:j_incl], wires),
            _Constraint("wire_inclination", "rad", knots[j_incl:j_incl + nw, :], knot_lo[j_incl:],
                        knot_hi[j_incl:], wires),
            _Constraint("wire_tension", "N", both[i_tension:i_tension + nw, :], interval_lo[i_tension:],
                        interval_hi[i_tension:], wires),
        ]

    def _variable_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Arm joint ranges and speed limits on every knot; T in [0.2, 120] s."""
        robot, L = self.robot, self.layout
        model = robot.model
        arm_q = robot.arm_q_indices
        speed = model.velocityLimit[robot.arm_v_indices] * self.settings.speed_scale
        lower, upper = np.full(L.nw, -np.inf), np.full(L.nw, np.inf)
        lower[arm_q], upper[arm_q] = model.lowerPositionLimit[arm_q], model.upperPositionLimit[arm_q]
        lower[L.nq:L.nq + L.n], upper[L.nq:L.nq + L.n] = -speed, speed
        lbx = np.concatenate([np.tile(lower, L.knots), lower[:L.nx]] + ([np.array([0.2])] if L.free_time else []))
        ubx = np.concatenate([np.tile(upper, L.knots), upper[:L.nx]] + ([np.array([120.0])] if L.free_time else []))
        return lbx, ubx

    def _gauss_newton(self, X, P, g, objective, stages, starts, ends, c_effort, c_smooth,
                      c_attitude, select_start, select_end, select_a) -> dict[str, ca.Function]:
        """The NLP's derivative functions, assembled stage by stage: the constraint
        Jacobian (block diagonal plus the identity of the next state in the dynamics
        rows), the Gauss-Newton Hessian with the goal curvature, the Lagrangian's
        gradient and the objective's gradient."""
        K, L = self.kernels, self.layout
        N, n, nx, nw = L.knots, L.n, L.nx, L.nw
        torque_start = K.mapped_jacobians(K.torque, N, starts)[0]
        torque_end = K.mapped_jacobians(K.torque, N, ends)[0]
        attitude = ca.DM(ca.Sparsity.triplet(3, nw, [0, 1, 2], [3, 4, 5]), 1.0) if self.robot.floating else None
        blocks_h, grads, jac_blocks = [], [], []
        lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", g.numel())
        Wq = ca.reshape(X[:N * nw], nw, N)
        last = X[N * nw:N * nw + nx]
        offset = 0
        rows_next, cols_next = [], []
        vjp_parts, effort_parts = [], []
        for k in range(N + 1):
            width = nw if k < N else nx
            variables = Wq[:, k] if k < N else last
            torques = []      # Jacobians of the effort residuals (their gradient comes with Jᵀλ)
            linear: list[tuple[ca.DM, ca.MX]] = []   # (Jacobian, residual) of smoothness and attitude
            if k < N:
                torques.append(c_effort[:, None] * ca.mtimes(torque_start[k], select_start))
                linear.append((c_smooth * select_a, c_smooth * variables[nx:]))
            if k >= 1:
                selection = select_end if k < N else ca.DM.eye(nx)
                torques.append(c_effort[:, None] * ca.mtimes(torque_end[k - 1], selection))
            if attitude is not None:
                linear.append((c_attitude * attitude[:, :width], c_attitude * variables[3:6]))
            hessian = 2 * lam_f * (sum((ca.mtimes(J.T, J) for J in torques), ca.MX(width, width))
                                   + sum((ca.mtimes(J.T, J) for J, _ in linear), ca.MX(width, width)))
            gradient = 2 * sum((ca.mtimes(J.T, r) for J, r in linear), ca.MX.zeros(width))
            count = stages[k].count
            lam = lam_g[offset:offset + count]
            if k == N and self._reach_curvature is not None:
                curvature, rows = self._reach_curvature
                block = curvature(last[:L.nq], lam[count - rows:])
                hessian = hessian + ca.diagcat(block, ca.MX.zeros(2 * n, 2 * n))
            blocks_h.append(hessian)
            grads.append(gradient)
            jac_blocks.append(ca.vertcat(*stages[k].jacobians))
            vjp_parts.append(stages[k].vector_jacobian(lam, lam_f))
            effort_parts.append(stages[k].vector_jacobian(ca.MX(count, 1), ca.MX(1.0)))
            if k < N:
                rows_next += list(range(offset, offset + nx))
                cols_next += list(range((k + 1) * nw, (k + 1) * nw + nx))
            offset += count
        identity_next = ca.DM(ca.Sparsity.triplet(g.numel(), X.numel(), rows_next, cols_next), 1.0)
        jacobian = ca.diagcat(*jac_blocks) + identity_next
        grad_linear = ca.vertcat(*grads)
        grad_f = ca.densify(grad_linear + ca.vertcat(*effort_parts))   # fatrop reads gradients as dense vectors
        grad_lagrangian = ca.densify(lam_f * grad_linear + ca.vertcat(*vjp_parts)
                                     + ca.mtimes(identity_next.T, lam_g))
        hessian = ca.diagcat(*blocks_h)
        grad_p = ca.densify(ca.jtimes(g, P, lam_g, True))
        names_l = ["x", "p", "lam_f", "lam_g"]
        return {
            "nlp": ca.Function("nlp", [X, P], [objective, g], ["x", "p"], ["f", "g"]),
            "nlp_jac_g": ca.Function("nlp_jac_g", [X, P], [g, jacobian], ["x", "p"], ["g", "jac_g_x"]),
            "nlp_grad_f": ca.Function("nlp_grad_f", [X, P], [grad_f], ["x", "p"], ["grad_f_x"]),
            "nlp_hess_l": ca.Function("nlp_hess_l", [X, P, lam_f, lam_g], [grad_lagrangian, hessian], names_l,
                                      ["grad_gamma_x", "hess_gamma_x_x"]),
            "nlp_grad": ca.Function("nlp_grad", [X, P, lam_f, lam_g], [objective, g, grad_lagrangian, grad_p],
                                    names_l, ["f", "g", "grad_gamma_x", "grad_gamma_p"]),
        }

    # --- solvers ----------------------------------------------------------------

    def _make_solvers(self) -> None:
        """fatrop (a compiled library of the NLP functions) where the problem allows it,
        IPOPT otherwise and as the fallback."""
        s, L = self.settings, self.layout
        quasi_newton = s.hessian_approximation == "limited-memory" or L.free_time
        common = {"print_time": False, "calc_lam_p": False}
        ipopt = {**common, "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.max_iter": s.max_iterations,
                 "ipopt.tol": 1e-6, "ipopt.acceptable_tol": 1e-4}
        if quasi_newton:
            ipopt["ipopt.hessian_approximation"] = "limited-memory"
        else:
            d = self._derivatives
            lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", self.n_constraints)
            x, p = self.nlp["x"], self.nlp["p"]
            hessian = d["nlp_hess_l"](x, p, lam_f, lam_g)[1]
            ipopt.update(jac_g=d["nlp_jac_g"],
                         grad_f=ca.Function("nlp_grad_f", [x, p], [self.nlp["f"], d["nlp_grad_f"](x, p)],
                                            ["x", "p"], ["f", "grad_f_x"]),
                         hess_lag=ca.Function("nlp_hess_l", [x, p, lam_f, lam_g], [ca.triu(hessian)],
                                              ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"]))
        self.ipopt = ca.nlpsol("ocp", "ipopt", self.nlp, {**ipopt, "ipopt.mu_strategy": "adaptive"})
        # L-BFGS restarts its curvature memory: IPOPT's warm-start mode then costs more iterations
        # than a primal start (dual-arm minimum time, 1 cm shift: 97 against 56; cold 34), so
        # only x0 is passed.
        self.ipopt_warm = None if ipopt.get("ipopt.hessian_approximation") else \
            ca.nlpsol("ocp_warm", "ipopt", self.nlp, {**ipopt, **IPOPT_WARM_START_OPTIONS})
        wants_fatrop = s.solver == "fatrop" or (s.solver == "auto" and not L.free_time)
        self.fatrop = self.fatrop_warm = None
        if s.solver == "fatrop" and (L.free_time or quasi_newton):
            raise ValueError("OCPSettings.solver = 'fatrop': needs a fixed duration and the Gauss-Newton Hessian")
        if wants_fatrop and not quasi_newton and self.kernels.compiled and s.solver != "ipopt":
            try:
                library = compiled_bundle(list(self._derivatives.values()), "ocp_nlp",
                                          libraries=tuple(self.kernels.libraries))
            except RuntimeError:
                if s.solver == "fatrop":
                    raise
                return
            oracle = ca.external("nlp", str(library))
            structure = {"structure_detection": "manual", "N": L.knots, "nx": [L.nx] * (L.knots + 1),
                         "nu": [L.n] * L.knots + [0], "ng": self._stage_ng, **common}
            options = {"print_level": 0, "tolerance": FATROP_TOLERANCE, "max_iter": s.max_iterations}
            self.fatrop = ca.nlpsol("ocp_fatrop", "fatrop", oracle, {**structure, "fatrop": options})
            self.fatrop_warm = ca.nlpsol("ocp_fatrop_warm", "fatrop", oracle,
                                         {**structure, "fatrop": {**options, **FATROP_WARM_START_OPTIONS}})

    def _initial_guess(self, goal_q: np.ndarray) -> np.ndarray:
        """Minimum-jerk arm motion from the start to the target configuration, base held."""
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

    # --- solving ----------------------------------------------------------------

    def _target_vector(self, goal: Goal) -> np.ndarray:
        values = [np.array([goal.joints[i] for i in goal.joints], dtype=float)]
        values += [np.asarray(goal.positions[f], dtype=float) for f in goal.positions]
        return np.concatenate(values)

    def solve(self, warm_start: Plan | None = None, goal: Goal | None = None) -> Plan:
        """Solve from the minimum-jerk guess, or from ``warm_start``'s decision (and, for
        IPOPT, its multipliers).  ``goal`` replaces the targets' values (same joints and
        frames as at build time) without rebuilding."""
        if goal is not None:
            if (tuple(goal.joints), tuple(goal.positions)) != self._goal_keys:
                raise ValueError(f"goal targets {tuple(goal.joints)}, {tuple(goal.positions)}: this OCP was "
                                 f"built for {self._goal_keys}")
            targets = self._target_vector(goal)
            self.parameters = np.concatenate([targets, self.parameters[targets.size:]])
        warm = warm_start is not None and warm_start.decision.size == self.x0.size
        args = dict(x0=warm_start.decision if warm else self.x0, lbx=self.lbx, ubx=self.ubx, lbg=self.lbg,
                    ubg=self.ubg, p=self.parameters)
        attempts: list[str] = []
        iterations, started = 0, time.perf_counter()
        result, solver_name = None, "ipopt"
        if self.fatrop is not None:
            solver = self.fatrop_warm if warm else self.fatrop
            result, stats = self._run(solver, args)
            iterations += int(stats.get("iter_count", 0))
            attempts.append("fatrop: converged" if stats.get("success", False)
                            else f"fatrop: return flag {stats.get('return_status', 'exception')}")
            solver_name = "fatrop"
            if not (result is not None and stats.get("success", False)):
                result = None
        if result is None:
            solver = self.ipopt
            ipopt_args = dict(args)
            if warm and warm_start.multipliers is not None and self.ipopt_warm is not None and not attempts:
                ipopt_args["lam_x0"], ipopt_args["lam_g0"] = warm_start.multipliers
                solver = self.ipopt_warm
            elif attempts:
                ipopt_args["x0"] = self.x0
            result, stats = self._run(solver, ipopt_args)
            iterations += int(stats.get("iter_count", 0))
            attempts.append(f"ipopt: {stats.get('return_status', 'exception')}")
            solver_name = "ipopt" if len(attempts) == 1 else "fatrop, then ipopt"
        elapsed = time.perf_counter() - started
        return_status = "; ".join(attempts)
        solver_stats = SolverStats(solver_name, iterations, elapsed, self.build_time_s, return_status)
        if result is None:
            return self._plan(self.x0, PlanStatus.FAILED, f"solver raised: {return_status}",
                              self.limit_reports(self.x0), solver_stats)
        x = self._round_duration(np.asarray(result["x"]).ravel())
        limits = self.limit_reports(x)
        violated = [limit for limit in limits if not limit.ok]
        equality_error = float(np.max(np.abs(np.asarray(result["g"]).ravel()[self.lbg == self.ubg]
                                             - self.lbg[self.lbg == self.ubg]), initial=0.0))
        if stats.get("success", False) and not violated and equality_error < 1e-5:
            status, message = PlanStatus.OK, "every named limit holds at the knots"
        else:
            status = PlanStatus.INFEASIBLE
            binding = (", ".join(limit.describe() for limit in violated)
                       or f"end conditions (error {equality_error:.3g})")
            message = f"{return_status}; limits not met: {binding}"
        multipliers = (np.asarray(result["lam_x"]).ravel(), np.asarray(result["lam_g"]).ravel())
        return self._plan(x, status, message, limits, solver_stats, multipliers)

    @staticmethod
    def _run(solver: ca.Function, args: dict[str, object]) -> tuple[dict | None, dict]:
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
        period = self.rig.sample_period_s
        duration = float(x[-1])
        rounded = period * np.ceil(duration / period - 1e-9)
        c = duration / rounded
        Q, V, A = self.layout.unpack(x)
        return self.layout.pack(Q, V * c, A * c * c, rounded)

    def unpack(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """Knot configurations (N+1, nq), arm rates (N+1, n), accelerations (N, n), duration (s)."""
        Q, V, A = self.layout.unpack(x)
        duration = float(x[-1]) if self.layout.free_time else float(self.settings.duration_s)
        return Q, V, A, duration

    def limit_reports(self, x: np.ndarray) -> tuple[LimitReport, ...]:
        """The worst value of every named constraint at the decision ``x``."""
        values = self._report_fn(x)
        values = values if isinstance(values, (list, tuple)) else [values]
        return tuple(worst_of(c.name, c.unit, np.asarray(value).T, c.lower[None, :], c.upper[None, :], c.labels)
                     for c, value in zip(self._constraints, values))

    def _plan(self, x: np.ndarray, status: PlanStatus, message: str, limits: tuple[LimitReport, ...],
              solver: SolverStats, multipliers: tuple[np.ndarray, np.ndarray] | None = None) -> Plan:
        Q, V_arm, A, duration = self.unpack(x)
        t = np.linspace(0.0, duration, self.layout.knots + 1)
        v_full = np.array(self.kernels.velocity.map(self.layout.knots + 1)(Q.T, V_arm.T)).T
        return Plan(status=status, message=message, t_knots=t, q_knots=Q, v_knots=v_full, a_arm=A,
                    limits=limits, solver=solver, decision=x, multipliers=multipliers)

