"""The optimal-control problem: build the NLP on the symbolic twin, solve it with IPOPT.

Transcription (:class:`ConstantAccelerationCollocation`): inverse-dynamics
collocation with piecewise-constant arm accelerations.  Knot variables are the
arm joint angles and rates (and, for a free-floating robot, the base pose); per
interval one constant acceleration ``a_k``.  The arm kinematics between knots
are then exact and linear (``q+ = q + h v + h²/2 a``, ``v+ = v + h a``), and the
dynamics enter only through the torques ``τ = ID(q, v, a)`` evaluated at both ends
of every interval, where they are bounded.  For a free-floating base the
inverse dynamics are the arm rows of the 0 g equations with the base
acceleration from the base rows (zero external force on the base), and the base
velocity from zero momentum; the base pose is integrated with the trapezoid
rule on SE(3).  We chose this over multiple shooting of ABA by measurement
(DESIGN.md §3: shooting needs Hessians of an RK4-of-ABA step, ~5 ms an interval;
here the only nonlinear constraints are cheap inverse dynamics and rig
kinematics, and the kinematic constraints are linear, which IPOPT converges
on in few iterations from a minimum-jerk guess).

Rig constraints come from the closed-form suspension IK inside the CasADi graph
(suspension joints, their rates and accelerations by directional derivatives,
their actuator forces by the suspension arms' RNEA), the verticality the
servos' lag would give and the tension ripple of the tension-servo model.
Every constraint has a name and a unit; :meth:`OCP.limit_reports` speaks of them
by those names.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np
import pinocchio as pin

from dynamics.params import RigParams
from dynamics.robot import RobotModel
from dynamics.suspension import SuspensionArm
from dynamics.symbolic import SymbolicModel, compile_function, configuration_rate
from dynamics.wires import constant_tensions
from planner.plan import LimitReport, Plan, PlanStatus, SolverStats, worst_of

GIMBAL_CLEARANCE_M = 0.10
"""Least height of a suspension point above its gimbal, m; assumed (wire, gimbal and sensor)."""

MIN_TIME_REGULARIZATION = 1e-3
"""Minimum time: weight of the effort, attitude and smoothness terms beside T (s),
small enough that T decides, large enough to keep the optimum unique."""

HESSIAN_KERNEL_OPT = "-O0"
"""gcc optimisation of the Hessian kernels (~255k SX nodes for the dual-arm base step):
-O0 compiles in about 10 s; -O1 took 80 s on its 400k-node predecessor for a 2.5x faster
evaluation that the solve time does not need (measured, 2 cores)."""

WARM_START_OPTIONS = {"ipopt.warm_start_init_point": "yes", "ipopt.mu_init": 1e-5,
                      "ipopt.warm_start_bound_push": 1e-9, "ipopt.warm_start_slack_bound_push": 1e-9,
                      "ipopt.warm_start_mult_bound_push": 1e-9, "ipopt.mu_strategy": "monotone"}
"""IPOPT's warm-start mode for a re-solve from a previous primal-dual solution."""

TORQUE_ENVELOPE = 0.98
"""Fraction of the torque bound imposed at the knots, keeping 2 % for the variation
of the inverse dynamics between knots (checked on the 1 ms grid by verification)."""


@dataclass(frozen=True)
class OCPSettings:
    """Limits and weights the OCP needs (filled from a scenario).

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
    """IPOPT iteration cap.

    hessian_approximation: "auto" (default: "limited-memory" for minimum time,
    "gauss-newton" otherwise), "gauss-newton" (2 JᵀJ of the least-squares
    objective plus the exact curvature of the nonlinear equalities, the base's SE(3)
    integration and the end-effector goals, from compiled Hessian kernels; the
    inequalities' curvature is left out), "limited-memory" (L-BFGS) or "exact".
    Measured on a 2-core machine for the dual-arm reach at N = 40: exact 5.6 s an
    iteration (95 s); L-BFGS 45 iterations, 4.6 s; Gauss-Newton without the
    equality curvature 36 iterations, 3.8 s (and 400+ for a 1 cm target shift);
    with it 12-14 iterations, 2.5 s, warm re-solve 3 iterations (N = 20: 12
    iterations, 0.8 s; warm re-solve after a 1 cm target shift 4, 0.27 s).  Minimum time
    makes the limits active, whose curvature Gauss-Newton leaves out: the dual-arm
    minimum-time reach took 64 iterations (6.5 s) and failed a 1 cm shift, L-BFGS
    42 (1.7 s) and 34 (1.5 s)."""
    hessian_approximation: str = "auto"
    compile_kernels: bool = True


@dataclass(frozen=True)
class Goal:
    """End conditions: arm joint targets (indices into the arm vector, values in rad)
    and end-effector position targets (frame name → W position in m)."""

    joints: dict[int, float]
    positions: dict[str, np.ndarray]
    waypoints: tuple[tuple[int, np.ndarray], ...] = ()
    """(knot index, arm-joint vector in rad) the path passes through."""


class _Kernels:
    """Symbolic per-knot functions of one robot in 0 g (built once per robot)."""

    def __init__(self, robot: RobotModel, arms: tuple[SuspensionArm, ...], rig: RigParams, compile_kernels: bool):
        model0 = robot.model.copy()
        model0.gravity = pin.Motion.Zero()
        self.sym = SymbolicModel(model0)
        self.robot = robot
        nq, n = model0.nq, len(robot.arm_joint_names)
        q, v_arm, a_arm = ca.SX.sym("q", nq), ca.SX.sym("v", n), ca.SX.sym("a", n)
        if robot.floating:
            mass = self.sym.crba()(q)
            v_base = -ca.solve(mass[:6, :6], mass[:6, 6:] @ v_arm)
            self.base_curvature = self._base_curvature(ca.Function("base_velocity", [q, v_arm], [v_base]),
                                                       compile_kernels)
            v = ca.vertcat(v_base, v_arm)
            nle = self.sym.nonlinear_effects()(q, v)
            a_base = -ca.solve(mass[:6, :6], mass[:6, 6:] @ a_arm + nle[:6])
            a = ca.vertcat(a_base, a_arm)
            tau = (mass @ a + nle)[6:]
            qdot = configuration_rate(True, q, v)
        else:
            v, a = v_arm, a_arm
            tau = self.sym.rnea()(q, v, a)
            qdot = v
        build = _compiled if compile_kernels else (lambda fun: fun)
        self.inverse_dynamics = build(ca.Function("inverse_dynamics", [q, v_arm, a_arm], [tau, v, a],
                                                      ["q", "v_arm", "a_arm"], ["tau", "v", "a"]))
        self.rig = build(self._rig_function(q, v_arm, a_arm, v, a, qdot, arms, rig))

    def _base_curvature(self, base_velocity: ca.Function, compile_kernels: bool) -> ca.Function:
        """Hessian of ``λᵀ`` (7,) times the base rows of one trapezoidal SE(3) step with
        respect to ``z = (q0, v0, q1, v1)``, shape (len z, len z): the curvature the
        Gauss-Newton Hessian must keep for a floating base."""
        nq, n = self.sym.nq, len(self.robot.arm_joint_names)
        q0, q1 = ca.SX.sym("q0", nq), ca.SX.sym("q1", nq)
        v0, v1 = ca.SX.sym("v0", n), ca.SX.sym("v1", n)
        h, lam = ca.SX.sym("h"), ca.SX.sym("lam", 7)
        step = ca.vertcat(h * (base_velocity(q0, v0) + base_velocity(q1, v1)) / 2, ca.SX.zeros(n))
        residual = q1[:7] - self.sym.integrate()(q0, step)[:7]
        hessian = ca.hessian(ca.dot(lam, residual), ca.vertcat(q0, v0, q1, v1))[0]
        fun = ca.Function("base_curvature", [q0, v0, q1, v1, h, lam], [ca.densify(hessian)])
        return _compiled(fun, hessian=True) if compile_kernels else fun

    def _rig_function(self, q, v_arm, a_arm, v, a, qdot, arms, rig) -> ca.Function:
        g, g_dot, g_ddot, s, s_dot, s_ddot, force = rig_kinematics(self.sym, self.robot, arms, q, v_arm, a_arm,
                                                                   qdot)
        horizontal_speed = ca.sqrt(g_dot[0, :] ** 2 + g_dot[1, :] ** 2 + 1e-12)
        inclination = rig.sample_period_s * horizontal_speed / (rig.suspension_height_m - g[2, :])
        return ca.Function(
            "rig", [q, v_arm, a_arm], [s, s_dot, s_ddot, force, g[2, :].T, inclination.T, g_ddot[2, :].T],
            ["q", "v_arm", "a_arm"],
            ["s", "s_dot", "s_ddot", "s_force", "gimbal_z", "inclination", "gimbal_z_ddot"])


def rig_kinematics(sym: SymbolicModel, robot: RobotModel, arms: tuple[SuspensionArm, ...], q: ca.SX,
                   v_arm: ca.SX, a_arm: ca.SX, qdot: ca.SX) -> tuple[ca.SX, ...]:
    """The rig along a motion, symbolically: gimbal positions ``g`` (3, nw) in W and
    their rates and accelerations (directional derivatives along ``qdot`` and
    ``a_arm``), the suspension joints that keep the wires vertical (closed-form IK),
    their rates, accelerations and actuator efforts (suspension-arm RNEA), (4·ns,) each."""
    g = ca.horzcat(*[sym.frame_position(f)(q) for f in robot.gimbal_frames])
    state, rate_of_state = ca.vertcat(q, v_arm), ca.vertcat(qdot, a_arm)
    g_dot = ca.jtimes(g, q, qdot)
    g_ddot = ca.jtimes(g_dot, state, rate_of_state)
    joints, rates, accelerations, efforts = [], [], [], []
    for i, arm in enumerate(arms):
        s = arm.inverse_kinematics_symbolic(g[:2, 2 * i], g[:2, 2 * i + 1])
        s_dot = ca.jtimes(s, q, qdot)
        s_ddot = ca.jtimes(s_dot, state, rate_of_state)
        joints.append(s)
        rates.append(s_dot)
        accelerations.append(s_ddot)
        efforts.append(SymbolicModel(arm.model).rnea()(s, s_dot, s_ddot))
    return (g, g_dot, g_ddot, ca.vertcat(*joints), ca.vertcat(*rates), ca.vertcat(*accelerations),
            ca.vertcat(*efforts))


def _compiled(fun: ca.Function, hessian: bool = False) -> ca.Function:
    """``fun`` compiled to C (with its Jacobian, unless it is itself a ``hessian``
    kernel), cached on disk by a hash of the code; ``fun`` itself where no C compiler
    is available."""
    try:
        return compile_function(fun, opt=HESSIAN_KERNEL_OPT if hessian else "-O1", with_jacobian=not hessian)
    except RuntimeError:
        return fun


@dataclass
class _Constraint:
    name: str
    unit: str
    expr: ca.MX          # shape (n, K): column per sample
    lower: np.ndarray    # (n,) or (n, K)
    upper: np.ndarray
    labels: list[str]
    as_variable_bounds: bool = False   # imposed through lbx/ubx, reported like the others


class ConstantAccelerationCollocation:
    """The transcription: knots (q, v), piecewise-constant accelerations, torques by
    inverse dynamics at both ends of each interval.  Swappable: anything with
    ``build(robot, arms, rig, settings, start_q, goal, guess_q)`` returning an OCP."""

    name = "constant-acceleration inverse-dynamics collocation"

    def build(self, robot: RobotModel, arms: tuple[SuspensionArm, ...], rig: RigParams, settings: OCPSettings,
              start_q: np.ndarray, goal: Goal, guess_goal_q: np.ndarray) -> OCP:
        return OCP(robot, arms, rig, settings, start_q, goal, guess_goal_q)


class OCP:
    """One built NLP; :meth:`solve` returns a :class:`Plan` (never None)."""

    def __init__(self, robot: RobotModel, arms: tuple[SuspensionArm, ...], rig: RigParams,
                 settings: OCPSettings, start_q: np.ndarray, goal: Goal, guess_goal_q: np.ndarray):
        started = time.perf_counter()
        self.robot, self.arms, self.rig, self.settings = robot, arms, rig, settings
        self.kernels = _Kernels(robot, arms, rig, settings.compile_kernels)
        self.start_q = np.asarray(start_q, dtype=float)
        self.goal = goal
        self._build(guess_goal_q)
        self.build_time_s = time.perf_counter() - started

    # --- building ---------------------------------------------------------------

    def _build(self, guess_goal_q: np.ndarray) -> None:
        robot, s = self.robot, self.settings
        model = robot.model
        N, n, nq = s.knots, len(robot.arm_joint_names), model.nq
        arm_q = robot.arm_q_indices
        Q = ca.MX.sym("Q", nq, N + 1)
        V = ca.MX.sym("V", n, N + 1)
        A = ca.MX.sym("A", n, N)
        T = ca.MX.sym("T") if s.duration_s is None else ca.MX(s.duration_s)
        h = T / N
        variables = [ca.vec(Q), ca.vec(V), ca.vec(A)] + ([T] if s.duration_s is None else [])
        self._shapes = (nq, n, N)
        constraints: list[_Constraint] = []
        equalities: list[ca.MX] = []
        self._curved: list[tuple[int, int, Callable[[ca.MX, ca.MX], ca.MX]]] = []

        def curved(expr: ca.MX, hessian: Callable[[ca.MX, ca.MX], ca.MX] | None = None) -> None:
            """An equality whose curvature the Gauss-Newton Hessian keeps: ``hessian(λ, x)``
            is the Hessian of ``λᵀ expr`` (default: CasADi's, for cheap expressions)."""
            term = hessian or (lambda lam, x: ca.hessian(ca.dot(lam, expr), x)[0])
            self._curved.append((sum(e.numel() for e in equalities), expr.numel(), term))
            equalities.append(expr)

        q_arm = Q[arm_q.tolist(), :]
        kinematics = [ca.vec(q_arm[:, 1:] - q_arm[:, :-1] - h * V[:, :-1] - h**2 / 2 * A),
                      ca.vec(V[:, 1:] - V[:, :-1] - h * A)]
        for rows in kinematics:  # linear for a fixed duration, bilinear in T for minimum time
            if s.duration_s is None:
                curved(rows)
            else:
                equalities.append(rows)
        id_start = self.kernels.inverse_dynamics.map(N)
        tau0, v_full0, _ = id_start(Q[:, :-1], V[:, :-1], A)
        tau1, v_full1, _ = id_start(Q[:, 1:], V[:, 1:], A)
        if robot.floating:
            integrate = self.kernels.sym.integrate().map(N)
            step = ca.vertcat(h * (v_full0[:6, :] + v_full1[:6, :]) / 2, ca.MX.zeros(n, N))
            curved(ca.vec(Q[:7, 1:] - integrate(Q[:, :-1], step)[:7, :]),
                   lambda lam, x: self._base_hessian(Q, V, h, lam, x))
        equalities.append(Q[:, 0] - self.start_q)
        equalities.append(V[:, 0])
        equalities.append(V[:, -1])
        self._goal_keys = (tuple(self.goal.joints), tuple(self.goal.positions))
        n_targets = len(self.goal.joints) + 3 * len(self.goal.positions)
        targets = ca.MX.sym("targets", n_targets)
        self.parameters = self._target_vector(self.goal)
        for i, index in enumerate(self.goal.joints):
            equalities.append(Q[int(arm_q[index]), -1] - targets[i])
        for knot, arm_values in self.goal.waypoints:
            equalities.append(Q[arm_q.tolist(), knot] - arm_values)
        for i, frame in enumerate(self.goal.positions):
            offset = len(self.goal.joints) + 3 * i
            reach = self.kernels.sym.frame_position(frame)(Q[:, -1]) - targets[offset:offset + 3]
            curved(reach)

        names = list(robot.arm_joint_names)
        limit = model.effortLimit[robot.arm_v_indices] * s.torque_scale - s.gravity_margin_Nm
        if np.any(limit <= 0.0):
            limit = np.maximum(limit, 1e-6)
        self.torque_bound = limit
        taus = ca.horzcat(tau0, tau1)
        constraints.append(_Constraint("dd_torque", "N·m", taus, -TORQUE_ENVELOPE * limit,
                                       TORQUE_ENVELOPE * limit, names))
        speed = model.velocityLimit[robot.arm_v_indices] * s.speed_scale
        constraints.append(_Constraint("joint_speed", "rad/s", V, -speed, speed, names, as_variable_bounds=True))
        constraints.append(_Constraint("joint_position", "rad", q_arm, model.lowerPositionLimit[arm_q],
                                       model.upperPositionLimit[arm_q], names, as_variable_bounds=True))
        constraints += self._rig_constraints(Q, V, A)

        residuals = [np.sqrt(s.weight_effort) * ca.vec((tau0 + tau1) / 2 / limit[:, None]),
                     np.sqrt(s.weight_smoothness) * ca.vec(A)]
        if robot.floating:
            residuals.append(np.sqrt(4 * s.weight_base_attitude) * ca.vec(Q[3:6, :]))
        residual = ca.vertcat(*residuals) * ca.sqrt(h)
        objective = ca.sumsqr(residual)
        if s.duration_s is None:
            objective = MIN_TIME_REGULARIZATION * objective + T
        self._residual = residual
        self._constraints = constraints
        general = [c for c in constraints if not c.as_variable_bounds]
        g = ca.vertcat(*equalities, *[ca.vec(c.expr) for c in general])
        n_eq = sum(e.numel() for e in equalities)
        lbg = [np.zeros(n_eq)] + [_bounds(c, c.lower) for c in general]
        ubg = [np.zeros(n_eq)] + [_bounds(c, c.upper) for c in general]
        x = ca.vertcat(*variables)
        self.lbg, self.ubg = np.concatenate(lbg), np.concatenate(ubg)
        self.lbx, self.ubx = np.full(x.numel(), -np.inf), np.full(x.numel(), np.inf)
        q_rows = (np.arange(N + 1)[:, None] * nq + arm_q[None, :]).ravel()
        self.lbx[q_rows] = np.tile(model.lowerPositionLimit[arm_q], N + 1)
        self.ubx[q_rows] = np.tile(model.upperPositionLimit[arm_q], N + 1)
        v_rows = slice(nq * (N + 1), (nq + n) * (N + 1))
        self.lbx[v_rows], self.ubx[v_rows] = np.tile(-speed, N + 1), np.tile(speed, N + 1)
        if s.duration_s is None:
            self.lbx[-1], self.ubx[-1] = 0.2, 120.0
        self.nlp = {"x": x, "f": objective, "g": g, "p": targets}
        self._report_fn = ca.Function("report", [x], [c.expr for c in constraints])
        self.x0 = self._initial_guess(guess_goal_q)
        self.n_variables, self.n_constraints = x.numel(), g.numel()
        options = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                   "ipopt.max_iter": s.max_iterations, "ipopt.tol": 1e-6, "ipopt.acceptable_tol": 1e-4,
                   **self._hessian_options(x, targets, g)}
        self.solver = ca.nlpsol("ocp", "ipopt", self.nlp, {**options, "ipopt.mu_strategy": "adaptive"})
        quasi_newton = options.get("ipopt.hessian_approximation") == "limited-memory"
        # L-BFGS restarts its curvature memory: IPOPT's warm-start mode then costs more iterations
        # than a primal start (dual-arm minimum time, 1 cm shift: 97 against 56; cold 34), so
        # only x0 is passed.
        self.warm_solver = None if quasi_newton else ca.nlpsol("ocp_warm", "ipopt", self.nlp,
                                                               {**options, **WARM_START_OPTIONS})

    def _hessian_options(self, x: ca.MX, targets: ca.MX, g: ca.MX) -> dict[str, object]:
        """IPOPT's Hessian: Gauss-Newton (2 JᵀJ of the least-squares objective, the
        constraints' curvature left out), L-BFGS, or CasADi's exact Hessian."""
        choice = self.settings.hessian_approximation
        if choice == "auto":
            choice = "limited-memory" if self.settings.duration_s is None else "gauss-newton"
        if choice == "limited-memory":
            return {"ipopt.hessian_approximation": "limited-memory"}
        if choice == "exact":
            return {}
        if choice != "gauss-newton":
            raise ValueError(f"OCPSettings.hessian_approximation = {choice!r}: allowed 'auto', "
                             f"'gauss-newton', 'limited-memory', 'exact'")
        lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", g.numel())
        jac = ca.jacobian(self._residual, x)
        scale = MIN_TIME_REGULARIZATION if self.settings.duration_s is None else 1.0
        hessian = 2 * scale * lam_f * ca.mtimes(jac.T, jac)
        for offset, rows, term in self._curved:
            hessian = hessian + term(lam_g[offset:offset + rows], x)
        hessian = ca.triu(hessian)
        return {"hess_lag": ca.Function("nlp_hess_l", [x, targets, lam_f, lam_g], [hessian],
                                        ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"])}

    def _base_hessian(self, Q: ca.MX, V: ca.MX, h: ca.MX, lam: ca.MX, x: ca.MX) -> ca.MX:
        """Hessian (nx, nx) of ``λᵀ`` base-integration rows: the per-interval blocks of the
        compiled kernel, scattered onto the knots' (q, v) by a constant selection matrix."""
        nq, n, N = self._shapes
        blocks = self.kernels.base_curvature.map(N)(Q[:, :-1], V[:, :-1], Q[:, 1:], V[:, 1:], ca.repmat(h, 1, N),
                                                    ca.reshape(lam, 7, N))
        z = 2 * (nq + n)
        v_offset = nq * (N + 1)
        rows, cols = [], []
        for k in range(N):
            indices = np.concatenate([k * nq + np.arange(nq), v_offset + k * n + np.arange(n),
                                      (k + 1) * nq + np.arange(nq), v_offset + (k + 1) * n + np.arange(n)])
            rows.extend(k * z + np.arange(z))
            cols.extend(indices)
        selection = ca.DM(ca.Sparsity.triplet(N * z, x.numel(), rows, cols), 1.0)
        diagonal = ca.diagcat(*ca.horzsplit(blocks, z))
        return ca.mtimes(selection.T, ca.mtimes(diagonal, selection))

    def _rig_constraints(self, Q: ca.MX, V: ca.MX, A: ca.MX) -> list[_Constraint]:
        rig, robot = self.rig, self.robot
        N = self.settings.knots
        p = rig.suspension_arm
        rig_map = self.kernels.rig.map(N)
        start = rig_map(Q[:, :-1], V[:, :-1], A)
        end = rig_map(Q[:, 1:], V[:, 1:], A)
        knots = [ca.horzcat(a, b[:, -1]) for a, b in zip(start, end)]
        both = [ca.horzcat(a, b) for a, b in zip(start, end)]
        s, s_dot, _, _, gimbal_z, inclination, _ = knots
        _, _, s_ddot, force, _, _, gz_ddot = both
        ns = len(self.arms)
        labels = [n for arm in self.arms for n in arm.joint_names]
        wires = list(robot.gimbal_frames)
        nominal = constant_tensions(robot, rig.gravity_m_s2).tensions_N
        self.nominal_tensions = nominal
        loop = rig.tension_loop
        friction = (1.0 - loop.friction_compensation) * loop.pulley_friction_N
        room = np.minimum(rig.wires.usable_max_N - nominal, nominal - rig.wires.usable_min_N) - friction
        self.tension_gain = loop.effective_mass_kg * tension_overshoot(loop.damping_ratio)
        return [
            _Constraint("suspension_range", "rad|m", s, np.tile(p.lower, ns), np.tile(p.upper, ns), labels),
            _Constraint("suspension_speed", "rad/s|m/s", s_dot, -np.tile(p.speed_limits, ns),
                        np.tile(p.speed_limits, ns), labels),
            _Constraint("suspension_acceleration", "rad/s²|m/s²", s_ddot, -np.tile(p.acceleration_limits, ns),
                        np.tile(p.acceleration_limits, ns), labels),
            _Constraint("suspension_force", "N·m|N", force, -np.tile(p.force_limits, ns),
                        np.tile(p.force_limits, ns), labels),
            _Constraint("gimbal_below_suspension", "m", gimbal_z, np.full(len(wires), -np.inf),
                        np.full(len(wires), rig.suspension_height_m - GIMBAL_CLEARANCE_M), wires),
            _Constraint("wire_inclination", "rad", inclination, np.full(len(wires), -np.inf),
                        np.full(len(wires), self.settings.inclination_rad), wires),
            _Constraint("wire_tension", "N", nominal[:, None] + self.tension_gain * gz_ddot,
                        nominal - room, nominal + room, wires),
        ]

    def _initial_guess(self, goal_q: np.ndarray) -> np.ndarray:
        nq, n, N = self._shapes
        duration = self.settings.duration_s or 4.0
        tau = np.linspace(0.0, 1.0, N + 1)
        shape = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
        rate = (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / duration
        arm_q = self.robot.arm_q_indices
        delta = goal_q[arm_q] - self.start_q[arm_q]
        Q = np.tile(self.start_q[:, None], (1, N + 1))
        Q[arm_q, :] += delta[:, None] * shape[None, :]
        V = delta[:, None] * rate[None, :]
        A = np.diff(V, axis=1) / (duration / N)
        parts = [Q.ravel(order="F"), V.ravel(order="F"), A.ravel(order="F")]
        if self.settings.duration_s is None:
            parts.append(np.array([duration]))
        return np.concatenate(parts)

    # --- solving ----------------------------------------------------------------

    def _target_vector(self, goal: Goal) -> np.ndarray:
        values = [np.array([goal.joints[i] for i in goal.joints], dtype=float)]
        values += [np.asarray(goal.positions[f], dtype=float) for f in goal.positions]
        return np.concatenate(values) if values else np.zeros(0)

    def solve(self, warm_start: Plan | None = None, goal: Goal | None = None) -> Plan:
        """Solve from the minimum-jerk guess, or from ``warm_start``'s decision and
        multipliers (IPOPT's warm-start mode).  ``goal`` replaces the targets' values
        (same joints and frames as at build time) without rebuilding."""
        if goal is not None:
            if (tuple(goal.joints), tuple(goal.positions)) != self._goal_keys:
                raise ValueError(f"goal targets {tuple(goal.joints)}, {tuple(goal.positions)}: this OCP was "
                                 f"built for {self._goal_keys}")
            self.parameters = self._target_vector(goal)
        args = dict(x0=self.x0, lbx=self.lbx, ubx=self.ubx, lbg=self.lbg, ubg=self.ubg, p=self.parameters)
        solver = self.solver
        if warm_start is not None and warm_start.decision.size == self.x0.size:
            args["x0"] = warm_start.decision
            if warm_start.multipliers is not None and self.warm_solver is not None:
                args["lam_x0"], args["lam_g0"] = warm_start.multipliers
                solver = self.warm_solver
        started = time.perf_counter()
        try:
            result = solver(**args)
        except RuntimeError as error:
            return self._failed(f"IPOPT raised: {error}", time.perf_counter() - started)
        elapsed = time.perf_counter() - started
        stats = solver.stats()
        x = self._round_duration(np.asarray(result["x"]).ravel())
        limits = self.limit_reports(x)
        return_status = str(stats.get("return_status", "unknown"))
        violated = [limit for limit in limits if not limit.ok]
        equality_error = float(np.max(np.abs(np.asarray(result["g"]).ravel()[:self._n_equalities()]), initial=0.0))
        if stats.get("success", False) and not violated and equality_error < 1e-5:
            status, message = PlanStatus.OK, "every named limit holds at the knots"
        else:
            status = PlanStatus.INFEASIBLE
            binding = (", ".join(limit.describe() for limit in violated)
                       or f"end conditions (error {equality_error:.3g})")
            message = f"IPOPT: {return_status}; limits not met: {binding}"
        multipliers = (np.asarray(result["lam_x"]).ravel(), np.asarray(result["lam_g"]).ravel())
        return self._plan(x, status, message, limits,
                          SolverStats("ipopt", int(stats.get("iter_count", 0)), elapsed, self.build_time_s,
                                      return_status), multipliers)

    def _round_duration(self, x: np.ndarray) -> np.ndarray:
        """Minimum time: stretch the solution to the next multiple of the rig's sampling
        period (so the 10 ms controllers and the 1 ms checks see whole samples):
        same path, rates scaled by c = T/T', accelerations by c²."""
        if self.settings.duration_s is not None:
            return x
        period = self.rig.sample_period_s
        nq, n, N = self._shapes
        duration = float(x[-1])
        rounded = period * np.ceil(duration / period - 1e-9)
        c = duration / rounded
        x = x.copy()
        v_slice = slice(nq * (N + 1), (nq + n) * (N + 1))
        a_slice = slice((nq + n) * (N + 1), (nq + n) * (N + 1) + n * N)
        x[v_slice] *= c
        x[a_slice] *= c * c
        x[-1] = rounded
        return x

    def _n_equalities(self) -> int:
        return int(np.sum(self.lbg == self.ubg))

    def _failed(self, message: str, elapsed: float) -> Plan:
        return self._plan(self.x0, PlanStatus.FAILED, message, self.limit_reports(self.x0),
                          SolverStats("ipopt", 0, elapsed, self.build_time_s, "exception"))

    def unpack(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """Knot configurations (N+1, nq), arm rates (N+1, n), accelerations (N, n), duration (s)."""
        nq, n, N = self._shapes
        Q = x[:nq * (N + 1)].reshape(N + 1, nq)
        V = x[nq * (N + 1):(nq + n) * (N + 1)].reshape(N + 1, n)
        A = x[(nq + n) * (N + 1):(nq + n) * (N + 1) + n * N].reshape(N, n)
        duration = float(x[-1]) if self.settings.duration_s is None else float(self.settings.duration_s)
        return Q, V, A, duration

    def limit_reports(self, x: np.ndarray) -> tuple[LimitReport, ...]:
        """The worst value of every named constraint at the decision ``x``."""
        values = self._report_fn(x)
        values = values if isinstance(values, (list, tuple)) else [values]
        reports = []
        for c, value in zip(self._constraints, values):
            value = np.asarray(value)
            lower = c.lower if c.lower.ndim == 2 else c.lower[:, None]
            upper = c.upper if c.upper.ndim == 2 else c.upper[:, None]
            reports.append(worst_of(c.name, c.unit, value.T, lower.T, upper.T, c.labels))
        return tuple(reports)

    def _plan(self, x: np.ndarray, status: PlanStatus, message: str, limits: tuple[LimitReport, ...],
              solver: SolverStats, multipliers: tuple[np.ndarray, np.ndarray] | None = None) -> Plan:
        Q, V_arm, A, duration = self.unpack(x)
        N = self.settings.knots
        t = np.linspace(0.0, duration, N + 1)
        v_full = np.array(self.kernels.inverse_dynamics.map(N + 1)(
            Q.T, V_arm.T, np.hstack([A.T, A[-1:].T]))[1]).T
        return Plan(status=status, message=message, t_knots=t, q_knots=Q, v_knots=v_full, a_arm=A,
                    limits=limits, solver=solver, decision=x, multipliers=multipliers)


def _bounds(c: _Constraint, bound: np.ndarray) -> np.ndarray:
    rows, cols = c.expr.shape
    full = np.broadcast_to(bound if bound.ndim == 2 else bound[:, None], (rows, cols))
    return np.asarray(full, dtype=float).ravel(order="F")


def tension_overshoot(damping_ratio: float) -> float:
    """Peak of a second-order system's step response relative to its final value (-)."""
    zeta = min(damping_ratio, 0.999999)
    return 1.0 + float(np.exp(-zeta * np.pi / np.sqrt(1.0 - zeta**2)))
