"""Minimum-time retiming of a joint path with TOPP-RA, certified on the 1 ms grid.

A *path* is the arm-joint curve ``q_m(s)`` of a plan or of user waypoints,
``s`` its joint-space arc length in rad.  TOPP-RA (Pham & Pham 2018, package
``toppra``) finds the fastest ``ṡ(s)`` under constraints written in its
canonical second-order form ``a(s) s̈ + b(s) ṡ² + c(s) ∈ [lower, upper]`` and
``ṡ² ≤ x_max(s)``.  We give it, at every gridpoint:

- DD torques: fixed base, ``τ = RNEA(q, q' ṡ, q' s̈ + q'' ṡ²)``; free-floating base,
  the 12 arm rows of the generalised inverse dynamics of the momentum-conserving
  motion (the base rows are used to eliminate the base acceleration, never imposed as
  equalities).  **Momentum consistency**: along a fixed arm path, zero momentum gives
  ``v_b = −M_bb⁻¹ M_bm q_m'(s) ṡ``, so ``db/ds = −M_bb⁻¹ M_bm q_m'(s)`` does not depend
  on the timing: the base pose ``b(s)`` is integrated once along ``s`` (trapezoid rule
  on SE(3), as the OCP does) on a fine path grid and every timing of the path inherits
  it.  In 0 g ``c(s) = 0``.
- Arm joint speeds (``|q'| ṡ ≤ v_max``, a bound on ``x = ṡ²``) and optional arm joint
  accelerations (``q' s̈ + q'' ṡ²``).
- Suspension arms: their joints are the closed-form IK of the gimbals,
  ``σ(s) = IK(g(q(s), b(s)))``, so ``σ̇ = σ' ṡ`` (speed limits bound ``x``) and
  ``σ̈ = σ' s̈ + σ'' ṡ²`` (acceleration rows); their actuator forces
  ``M_σ σ̈ + C_σ(σ̇, σ̇)`` are second order too.  ``σ'`` and ``σ''`` come exactly from
  the CasADi twin (directional derivatives of the symbolic IK).
- Wires: the tension ripple model of the OCP ``t = t_nominal + m_eff·overshoot·g̈_z`` with
  ``g̈_z = g_z' s̈ + g_z'' ṡ²``, and the verticality ``Ts·|ġ_xy| / (H_s − g_z) ≤ limit``,
  i.e. ``|g_xy'| ṡ ≤ limit·(H_s − g_z)/Ts``, a bound on ``x``.

The timing uses TOPP-RA's constant-``s̈``-per-interval parametrisation (that of
``toppra.parametrizer.ParametrizeConstAccel``, which does not overshoot the gridpoint
velocities), rounded up to a multiple of the rig's 10 ms (time scaled: ``v/c``,
``a/c²``).  It becomes a :class:`planner.plan.Plan` with knots every 5 ms.

**Certification**: TOPP-RA honours its constraints only at its gridpoints.  Every limit is
then evaluated on the 1 ms grid of the Plan itself (:func:`certify`); where one is
exceeded by a factor ``r > 1``, that limit's bound is tightened by ``1/r`` (per joint,
per wire) and the path retimed, for at most ``RetimeSettings.max_rounds`` rounds.  The
result reports the duration given up against the first, uncertified TOPP-RA timing.
Path-only limits (joint ranges, suspension ranges and reach, gimbal clearance) do not
depend on the timing: they are checked along the path before retiming, and a path that
breaks them is bad input.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin
import toppra
import toppra.algorithm
import toppra.constraint
from scipy.interpolate import CubicSpline
from toppra.constraint import DiscretizationType
from toppra.interpolator import AbstractGeometricPath

from dynamics.codegen import compile_function
from dynamics.errors import SuspensionReachError
from dynamics.rig_symbolic import rig_kinematics, zero_momentum_dynamics
from dynamics.robot import RobotModel
from dynamics.symbolic import SymbolicModel
from planner.errors import InputError
from planner.plan import LimitReport, Plan, PlanStatus, SolverStats, worst_of
from planner.setup import Setup
from planner.trajectory import zero_momentum_inverse_dynamics

RIG_PERIOD_S = 0.01
"""Durations are rounded up to a multiple of the rig's 10 ms sampling period, s."""

KNOT_STEP_S = 0.005
"""Knot spacing of a retimed Plan, s (divides RIG_PERIOD_S)."""

CERTIFIED_RATIO = 0.999
"""Ratio (value / bound) a tightened limit aims at after an overshoot."""

X_CAP = 1e6
"""Upper bound on ṡ² (rad²/s²) where no constraint bounds the path speed."""


@dataclass(frozen=True)
class RetimeSettings:
    """Settings of the retiming.

    - gridpoints: TOPP-RA gridpoints along the path (uniform in arc length).
    - max_rounds: certification rounds (TOPP-RA solves) at most.
    - interpolation: TOPP-RA's first-order interpolation discretisation (constraints
      also at the next gridpoint with its linearised state) instead of collocation.
    - joint_acceleration_rad_s2: optional arm joint acceleration limits (rad/s², per joint
      or one number); None: none (the DD arms have torque limits only).
    - rig: add the suspension-arm and wire constraints; False gives torques and speeds only.
    - base_table_points: points of the fine path grid the free-floating base is integrated on.
    """

    gridpoints: int = 200
    max_rounds: int = 6
    interpolation: bool = True
    joint_acceleration_rad_s2: float | tuple[float, ...] | None = None
    rig: bool = True
    base_table_points: int = 1001


# --- the geometric path -------------------------------------------------------------


class JointPath(AbstractGeometricPath):
    """Arm-joint path ``q_m(s)``, s in rad of joint-space arc length on [0, length].

    A C² cubic spline through ``points`` (M, n) at parameters ``s_points`` (M,).
    Calling it as toppra does: ``path(s, order)`` -> (K, n).
    """

    def __init__(self, s_points: np.ndarray, points: np.ndarray, bc_type: str = "natural"):
        self.s_points = np.asarray(s_points, dtype=float)
        self.points = np.asarray(points, dtype=float)
        self._spline = CubicSpline(self.s_points, self.points, axis=0, bc_type=bc_type)

    @classmethod
    def through(cls, points: np.ndarray) -> JointPath:
        """Spline through waypoints (M, n) (start first), chord-length parameter; natural ends."""
        points = np.asarray(points, dtype=float)
        chords = np.linalg.norm(np.diff(points, axis=0), axis=1)
        keep = np.concatenate([[True], chords > 1e-9])
        points = points[keep]
        if points.shape[0] < 2:
            raise InputError("the path has no length: start and waypoints coincide")
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
        return cls(s, points)

    @classmethod
    def from_plan(cls, plan: Plan, robot: RobotModel, per_interval: int = 4) -> JointPath:
        """The arm path a plan follows (its piecewise-quadratic arm motion, sampled
        ``per_interval`` times per knot interval), re-parameterised by arc length."""
        arm_q, arm_v = robot.arm_q_indices, robot.arm_v_indices
        fractions = np.arange(per_interval) / per_interval
        h = np.diff(plan.t_knots)
        dt = (h[:, None] * fractions[None, :]).ravel()
        k = np.repeat(np.arange(h.size), per_interval)
        q0, v0 = plan.q_knots[k][:, arm_q], plan.v_knots[k][:, arm_v]
        q = q0 + v0 * dt[:, None] + 0.5 * plan.a_arm[k] * dt[:, None] ** 2
        q = np.vstack([q, plan.q_knots[-1, arm_q]])
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(q, axis=0), axis=1))])
        keep = np.concatenate([[True], np.diff(s) > 1e-9 * max(s[-1], 1e-12)])
        if s[-1] < 1e-9:
            raise InputError("the plan does not move the arm joints: nothing to retime")
        return cls(s[keep], q[keep])

    @property
    def length(self) -> float:
        return float(self.s_points[-1])

    def __call__(self, path_positions, order: int = 0) -> np.ndarray:
        return self._spline(np.asarray(path_positions, dtype=float), order)

    @property
    def dof(self) -> int:
        return int(self.points.shape[1])

    @property
    def path_interval(self) -> np.ndarray:
        return np.array([self.s_points[0], self.s_points[-1]])


# --- symbolic kernel: everything along the path as a function of (q, v_arm, a_arm) ------


KERNEL_OUTPUTS = ("tau", "v_base", "g", "g_dot", "g_ddot", "sigma", "sigma_dot", "sigma_ddot", "force")


class PathKernel:
    """Compiled CasADi function of one robot and rig in 0 g:
    ``(q, v_arm, a_arm) -> tau, v_base, g, g_dot, g_ddot, sigma, sigma_dot, sigma_ddot, force``.

    tau: arm torques (N·m), RNEA for a fixed base, the arm rows of the zero-momentum
    generalised inverse dynamics for a free-floating one; v_base: the base velocity of
    zero momentum (local frame, 6; empty for a fixed base); g, g_dot, g_ddot: the gimbals
    in W (3·nw, wire by wire, m, m/s, m/s²); sigma, sigma_dot, sigma_ddot: suspension
    joints by the symbolic IK (4·ns); force: suspension actuator efforts by their RNEA
    (vertical wire pulls and gravity act across the horizontal joints, so they add none).
    Evaluate many samples at once with :meth:`evaluate`.
    """

    def __init__(self, setup: Setup):
        robot, arms = setup.robot, setup.arms
        model0 = robot.model.copy()
        model0.gravity = pin.Motion.Zero()
        sym = SymbolicModel(model0)
        n = len(robot.arm_joint_names)
        q, v_arm, a_arm = ca.SX.sym("q", model0.nq), ca.SX.sym("v", n), ca.SX.sym("a", n)
        v_base, v, a, tau, qdot = zero_momentum_dynamics(sym, robot, q, v_arm, a_arm)
        g, g_dot, g_ddot, sigma, sigma_dot, sigma_ddot, force = rig_kinematics(sym, robot, arms, q, v_arm, a_arm,
                                                                               qdot)
        outputs = [tau, v_base, ca.vec(g), ca.vec(g_dot), ca.vec(g_ddot), sigma, sigma_dot, sigma_ddot, force]
        fun = ca.Function("retime_path_kernel", [q, v_arm, a_arm], outputs, ["q", "v_arm", "a_arm"],
                          list(KERNEL_OUTPUTS))
        try:
            self.function = compile_function(fun)
        except RuntimeError:
            self.function = fun
        mass_arm = ca.SX.sym("q", model0.nq)
        if robot.floating:
            m = sym.crba()(mass_arm)
            rate = -ca.solve(m[:6, :6], m[:6, 6:] @ v_arm)
        else:
            rate = ca.SX(0, 1)
        base_fun = ca.Function("retime_base_rate", [mass_arm, v_arm], [rate])
        try:
            self.base_rate_function = compile_function(base_fun)
        except RuntimeError:
            self.base_rate_function = base_fun
        self.nq, self.n_arm, self.floating = model0.nq, n, robot.floating
        self.n_wires = len(robot.gimbal_frames)

    def evaluate(self, q: np.ndarray, v_arm: np.ndarray, a_arm: np.ndarray) -> dict[str, np.ndarray]:
        """Outputs for K samples: q (K, nq), v_arm, a_arm (K, n) -> name: (K, ...); g, g_dot,
        g_ddot shaped (K, nw, 3)."""
        k = q.shape[0]
        values = self.function.map(k)(q.T, v_arm.T, a_arm.T)
        out = {name: np.asarray(value).T.reshape(k, -1) for name, value in zip(KERNEL_OUTPUTS, values)}
        for name in ("g", "g_dot", "g_ddot"):
            out[name] = out[name].reshape(k, self.n_wires, 3)
        return out

    def base_rate(self, q: np.ndarray, v_arm: np.ndarray) -> np.ndarray:
        """Zero-momentum base velocity (K, 6) (local frame) for arm rates (K, n) at q (K, nq)."""
        return np.asarray(self.base_rate_function.map(q.shape[0])(q.T, v_arm.T)).T.reshape(q.shape[0], -1)


# --- the path in full: base pose, constraint coefficients ----------------------------


class PathModel:
    """A :class:`JointPath` on one robot: full configurations ``q(s)`` (the free-floating
    base integrated from zero momentum along s) and the kernel to differentiate along it."""

    def __init__(self, setup: Setup, path: JointPath, kernel: PathKernel, table_points: int = 1001):
        self.setup, self.path, self.kernel = setup, path, kernel
        robot = setup.robot
        self.start_q = setup.targets.start_q.copy()
        self.s_table = np.linspace(0.0, path.length, table_points)
        self.base_table = self._integrate_base(self.s_table) if robot.floating else None

    def _integrate_base(self, s: np.ndarray) -> np.ndarray:
        """Base poses (K, 7) along s from zero momentum: db/ds = −M_bb⁻¹ M_bm q_m'(s), trapezoid
        rule on SE(3) in the base's local frame (the rate does not depend on the base pose)."""
        robot = self.setup.robot
        q = np.tile(self.start_q, (s.size, 1))
        q[:, robot.arm_q_indices] = self.path(s)
        rate = self.kernel.base_rate(q, self.path(s, 1))
        free_flyer = pin.Model()
        free_flyer.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "base")
        poses = np.empty((s.size, 7))
        poses[0] = self.start_q[:7]
        ds = np.diff(s)
        for k in range(s.size - 1):
            poses[k + 1] = pin.integrate(free_flyer, poses[k], 0.5 * ds[k] * (rate[k] + rate[k + 1]))
        return poses

    def base_at(self, s: np.ndarray) -> np.ndarray:
        """Base poses (K, 7) at path positions s, interpolated in the table (lerp, normalised
        quaternion lerp between table points ~1 mrad of arc apart)."""
        s = np.clip(np.asarray(s, dtype=float), 0.0, self.path.length)
        table = self.base_table
        i = np.clip(np.searchsorted(self.s_table, s, side="right") - 1, 0, self.s_table.size - 2)
        w = ((s - self.s_table[i]) / (self.s_table[i + 1] - self.s_table[i]))[:, None]
        a, b = table[i], table[i + 1]
        qa, qb = a[:, 3:], b[:, 3:]
        qb = np.where(np.sum(qa * qb, axis=1, keepdims=True) < 0.0, -qb, qb)
        quat = (1.0 - w) * qa + w * qb
        quat /= np.linalg.norm(quat, axis=1, keepdims=True)
        return np.hstack([(1.0 - w) * a[:, :3] + w * b[:, :3], quat])

    def configurations(self, s: np.ndarray) -> np.ndarray:
        """Full configurations (K, nq) at path positions s."""
        robot = self.setup.robot
        q = np.tile(self.start_q, (np.size(s), 1))
        q[:, robot.arm_q_indices] = self.path(s)
        if robot.floating:
            q[:, :7] = self.base_at(s)
        return q

    def coefficients(self, s: np.ndarray) -> dict[str, dict[str, np.ndarray]]:
        """Canonical coefficients at path positions s: for each kernel output y,
        ``y = a·s̈ + b·ṡ² + c`` (second order) or ``ẏ = y'·ṡ`` (first order: 'd1')."""
        q = self.configurations(s)
        d1, d2 = self.path(s, 1), self.path(s, 2)
        zero = np.zeros_like(d1)
        e_c = self.kernel.evaluate(q, zero, zero)
        e_0 = self.kernel.evaluate(q, zero, d1)
        e_1 = self.kernel.evaluate(q, d1, d2)
        out: dict[str, dict[str, np.ndarray]] = {}
        for name in ("tau", "force", "sigma_ddot", "g_ddot"):
            c = e_c[name]
            out[name] = {"a": e_0[name] - c, "b": e_1[name] - c, "c": c}
        out["sigma_dot"] = {"d1": e_1["sigma_dot"]}
        out["g_dot"] = {"d1": e_1["g_dot"]}
        out["arm"] = {"d1": d1, "d2": d2}
        out["g"] = {"value": e_c["g"]}
        out["sigma"] = {"value": e_c["sigma"]}
        return out


# --- limits along the path ----------------------------------------------------------------


@dataclass
class _Family:
    """One named limit family: per column a symmetric bound (or, for wire_tension, lower
    and upper around the nominal); ``scale`` (≤ 1) the tightening applied so far."""

    name: str
    unit: str
    labels: list[str]
    lower: np.ndarray
    upper: np.ndarray
    scale: np.ndarray
    order: int  # 1: bounds x = ṡ² through |y'|ṡ; 2: a s̈ + b ṡ² + c rows

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self.lower * self.scale, self.upper * self.scale


@dataclass
class PathLimits:
    """The limit families the retiming imposes, with their current tightening."""

    families: dict[str, _Family] = field(default_factory=dict)

    def add(self, family: _Family) -> None:
        self.families[family.name] = family

    def tightening(self) -> dict[str, float]:
        """Least scale factor applied per family (1: untouched)."""
        return {name: float(f.scale.min()) for name, f in self.families.items()}


def path_limits(setup: Setup, settings: RetimeSettings) -> PathLimits:
    """The retiming's limits: the same bounds the OCP and verification use."""
    robot, rig, s = setup.robot, setup.rig, setup.scenario.limits
    model = robot.model
    arm_v = robot.arm_v_indices
    names = list(robot.arm_joint_names)
    torque = np.maximum(model.effortLimit[arm_v] * s.torque_scale - s.gravity_margin_Nm, 1e-6)
    speed = model.velocityLimit[arm_v] * s.speed_scale
    limits = PathLimits()
    n = len(names)
    ones = np.ones(n)
    limits.add(_Family("dd_torque", "N·m", names, -torque, torque, ones.copy(), 2))
    limits.add(_Family("joint_speed", "rad/s", names, -speed, speed, ones.copy(), 1))
    if settings.joint_acceleration_rad_s2 is not None:
        acc = np.broadcast_to(np.asarray(settings.joint_acceleration_rad_s2, dtype=float), (n,)).copy()
        limits.add(_Family("joint_acceleration", "rad/s²", names, -acc, acc, ones.copy(), 2))
    if not settings.rig:
        return limits
    p = rig.suspension_arm
    ns = len(setup.arms)
    joints = [j for arm in setup.arms for j in arm.joint_names]
    wires = list(robot.gimbal_frames)
    for name, unit, bound in (("suspension_speed", "rad/s|m/s", p.speed_limits),
                              ("suspension_acceleration", "rad/s²|m/s²", p.acceleration_limits),
                              ("suspension_force", "N·m|N", p.force_limits)):
        b = np.tile(np.asarray(bound, dtype=float), ns)
        limits.add(_Family(name, unit, joints, -b, b, np.ones(b.size), 1 if name == "suspension_speed" else 2))
    nw = len(wires)
    incl = np.full(nw, s.inclination_rad)
    limits.add(_Family("wire_inclination", "rad", wires, -incl, incl, np.ones(nw), 1))
    nominal = setup.nominal_tensions_N
    limits.add(_Family("wire_tension", "N", wires, rig.wires.usable_min_N - nominal,
                       rig.wires.usable_max_N - nominal, np.ones(nw), 2))
    return limits


def _tension_gain(setup: Setup) -> tuple[float, float]:
    """(m_eff·overshoot in kg, uncompensated pulley friction in N) of the OCP's ripple model."""
    loop = setup.rig.tension_loop
    return loop.ripple_gain_kg, loop.residual_friction_N


class _TabulatedConstraint(toppra.constraint.LinearConstraint):
    """A canonical linear constraint ``lower ≤ a u + b x + c ≤ upper``, ``x ≤ x_max``,
    given by tables at the gridpoints it was built for."""

    def __init__(self, gridpoints: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray,
                 lower: np.ndarray, upper: np.ndarray, x_max: np.ndarray, interpolation: bool):
        super().__init__()
        self.gridpoints = gridpoints
        self.a, self.b, self.c = a, b, c
        m = a.shape[1]
        self.F = np.vstack([np.eye(m), -np.eye(m)])
        self.g = np.concatenate([upper, -lower])
        self.x_max = x_max
        self.identical = True
        self.set_discretization_type(DiscretizationType.Interpolation if interpolation
                                     else DiscretizationType.Collocation)

    def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
        if gridpoints.shape != self.gridpoints.shape or not np.allclose(gridpoints, self.gridpoints):
            raise ValueError("_TabulatedConstraint evaluated on other gridpoints than it was built for")
        xbound = np.column_stack([np.zeros(gridpoints.size), self.x_max])
        if self.discretization_type == DiscretizationType.Collocation:
            return self.a, self.b, self.c, self.F, self.g, None, xbound
        a, b, c, F, g, _, _ = toppra.constraint.canlinear_colloc_to_interpolate(
            self.a, self.b, self.c, self.F, self.g, None, None, gridpoints, identical=True)
        return a, b, c, F, g, None, xbound


def _speed_cap(rate: np.ndarray, bound: np.ndarray) -> np.ndarray:
    """Bound on x = ṡ² per gridpoint from |rate|·ṡ ≤ bound (rate (K, m), bound (m,))."""
    with np.errstate(divide="ignore"):
        cap = (bound[None, :] / np.maximum(np.abs(rate), 1e-12)) ** 2
    return np.minimum(cap.min(axis=1), X_CAP)


def _canonical(setup: Setup, limits: PathLimits, coeff: dict[str, dict[str, np.ndarray]]):
    """Stack the families into (a, b, c, lower, upper) rows and x_max per gridpoint."""
    rig = setup.rig
    rows_a, rows_b, rows_c, lows, ups = [], [], [], [], []
    x_max = np.full(coeff["arm"]["d1"].shape[0], X_CAP)
    gain, _ = _tension_gain(setup)
    for f in limits.families.values():
        lower, upper = f.bounds()
        if f.name == "dd_torque":
            a, b, c = coeff["tau"]["a"], coeff["tau"]["b"], coeff["tau"]["c"]
        elif f.name == "joint_acceleration":
            a, b = coeff["arm"]["d1"], coeff["arm"]["d2"]
            c = np.zeros_like(a)
        elif f.name == "suspension_acceleration":
            a, b, c = coeff["sigma_ddot"]["a"], coeff["sigma_ddot"]["b"], coeff["sigma_ddot"]["c"]
        elif f.name == "suspension_force":
            a, b, c = coeff["force"]["a"], coeff["force"]["b"], coeff["force"]["c"]
        elif f.name == "wire_tension":
            g = coeff["g_ddot"]
            a, b, c = gain * g["a"][:, :, 2], gain * g["b"][:, :, 2], gain * g["c"][:, :, 2]
        elif f.name == "joint_speed":
            x_max = np.minimum(x_max, _speed_cap(coeff["arm"]["d1"], upper))
            continue
        elif f.name == "suspension_speed":
            x_max = np.minimum(x_max, _speed_cap(coeff["sigma_dot"]["d1"], upper))
            continue
        elif f.name == "wire_inclination":
            horizontal = np.linalg.norm(coeff["g_dot"]["d1"][:, :, :2], axis=-1)
            length = rig.suspension_height_m - coeff["g"]["value"][:, :, 2]
            allowed = np.tan(upper)[None, :] * length / rig.sample_period_s
            with np.errstate(divide="ignore"):
                cap = (allowed / np.maximum(horizontal, 1e-12)) ** 2
            x_max = np.minimum(x_max, np.minimum(cap.min(axis=1), X_CAP))
            continue
        else:
            raise ValueError(f"unknown limit family {f.name}")
        rows_a.append(a)
        rows_b.append(b)
        rows_c.append(c)
        lows.append(lower)
        ups.append(upper)
    return (np.hstack(rows_a), np.hstack(rows_b), np.hstack(rows_c), np.concatenate(lows),
            np.concatenate(ups), x_max)


# --- timing and conversion to a Plan ----------------------------------------------------


@dataclass(frozen=True)
class Timing:
    """Constant-s̈ timing of a path: gridpoints s_i (rad), x_i = ṡ_i² at them, grid times t_i (s)."""

    s: np.ndarray
    x: np.ndarray
    t: np.ndarray

    @classmethod
    def from_gridpoints(cls, s: np.ndarray, x: np.ndarray) -> Timing:
        x = np.maximum(np.asarray(x, dtype=float), 0.0)
        sd = np.sqrt(x)
        dt = 2.0 * np.diff(s) / np.maximum(sd[:-1] + sd[1:], 1e-300)
        return cls(s=np.asarray(s, dtype=float), x=x, t=np.concatenate([[0.0], np.cumsum(dt)]))

    @property
    def duration_s(self) -> float:
        return float(self.t[-1])

    def at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(s, ṡ, s̈) at times t (s), as toppra's ParametrizeConstAccel (vectorised)."""
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.t[-1])
        i = np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, self.s.size - 2)
        sd = np.sqrt(self.x)
        u = (self.x[1:] - self.x[:-1]) / (2.0 * np.diff(self.s))
        tau = t - self.t[i]
        return self.s[i] + sd[i] * tau + 0.5 * u[i] * tau**2, sd[i] + u[i] * tau, u[i]


def round_duration(duration_s: float) -> float:
    """``duration_s`` rounded up to a multiple of the rig's 10 ms period."""
    return max(1, math.ceil(duration_s / RIG_PERIOD_S - 1e-9)) * RIG_PERIOD_S


def _minimum_jerk(tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return 10 * tau**3 - 15 * tau**4 + 6 * tau**5, 30 * tau**2 - 60 * tau**3 + 30 * tau**4


def plan_from_timing(model: PathModel, timing: Timing, status: PlanStatus, message: str,
                     limits: tuple[LimitReport, ...], solver: SolverStats) -> Plan:
    """The Plan of a timed path: duration rounded up to 10 ms (time scaled), knots every
    5 ms, arm knots integrated consistently (trapezoid of the exact rates, ending exactly at the
    path's end), the base at its s-parametrised pose."""
    robot = model.setup.robot
    arm_q = robot.arm_q_indices
    duration = round_duration(timing.duration_s)
    scale = duration / timing.duration_s
    count = int(round(duration / KNOT_STEP_S))
    t = np.linspace(0.0, duration, count + 1)
    h = duration / count
    s, sd, _ = timing.at(t / scale)
    sd = sd / scale
    s[-1], sd[-1], sd[0] = model.path.length, 0.0, 0.0 if timing.x[0] == 0.0 else sd[0]
    v = model.path(s, 1) * sd[:, None]
    start, goal = model.path(np.array([0.0]))[0], model.path(np.array([model.path.length]))[0]

    def integrate(rates: np.ndarray) -> np.ndarray:
        steps = 0.5 * h * (rates[1:] + rates[:-1])
        return start + np.vstack([np.zeros((1, rates.shape[1])), np.cumsum(steps, axis=0)])

    q_arm = integrate(v)
    _, rate = _minimum_jerk(t / duration)
    v = v + np.outer(rate / duration, goal - q_arm[-1])
    q_arm = integrate(v)
    q_arm[-1] = goal
    q = model.configurations(s)
    q[:, arm_q] = q_arm
    v_full = np.zeros((t.size, robot.model.nv))
    v_full[:, robot.arm_v_indices] = v
    if robot.floating:
        v_full[:, :6] = model.kernel.base_rate(q, v)
    return Plan(status=status, message=message, t_knots=t, q_knots=q, v_knots=v_full, a_arm=np.diff(v, axis=0) / h,
                limits=limits, solver=solver, decision=np.concatenate([timing.s, timing.x]))


# --- certification on the 1 ms grid -----------------------------------------------------


@dataclass(frozen=True)
class Certificate:
    """Every timing-dependent limit on the 1 ms grid: ratios per family and column
    (|value| / bound, ≤ 1 holds) and the LimitReports."""

    ratios: dict[str, np.ndarray]
    limits: tuple[LimitReport, ...]
    exceeded_at_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """Times (s, on the 1 ms grid) where some limit is exceeded."""

    @property
    def worst_ratio(self) -> float:
        return float(max(r.max() for r in self.ratios.values()))

    @property
    def ok(self) -> bool:
        return all(limit.ok for limit in self.limits)


def predicted_tension(setup: Setup, t: np.ndarray, payout_rate: np.ndarray) -> np.ndarray:
    """The tension servo's response (N, (K, nw)) to the pay-out rate (m/s, (K, nw)): the RK4
    of planner.rig's prediction on the same grid, with
    ``dynamics.wires.tension_loop_derivative`` inlined (4× faster; the twin test in
    tests/test_retime.py compares it with the rig schedule)."""
    loop, nominal = setup.rig.tension_loop, setup.nominal_tensions_N
    omega, zeta = 2.0 * np.pi * loop.natural_frequency_hz, loop.damping_ratio
    w2, damping, gain = omega**2, 2.0 * zeta * omega, omega**2 * loop.effective_mass_kg
    friction = w2 * (1.0 - loop.friction_compensation) * loop.pulley_friction_N
    drive = gain * payout_rate + 0.0
    push = friction * np.tanh(payout_rate / loop.friction_velocity_m_s)
    mid_rate = 0.5 * (payout_rate[1:] + payout_rate[:-1])
    drive_mid, push_mid = gain * mid_rate, friction * np.tanh(mid_rate / loop.friction_velocity_m_s)
    y, w = np.zeros(nominal.size), np.zeros(nominal.size)
    tension = np.empty_like(payout_rate)
    tension[0] = nominal
    dts = np.diff(t)
    for k in range(t.size - 1):
        dt = dts[k]
        y1 = w + drive[k]
        w1 = -damping * y1 - w2 * y + push[k]
        yb, wb = y + dt / 2 * y1, w + dt / 2 * w1
        y2 = wb + drive_mid[k]
        w2_ = -damping * y2 - w2 * yb + push_mid[k]
        yc, wc = y + dt / 2 * y2, w + dt / 2 * w2_
        y3 = wc + drive_mid[k]
        w3 = -damping * y3 - w2 * yc + push_mid[k]
        yd, wd = y + dt * y3, w + dt * w3
        y4 = wd + drive[k + 1]
        w4 = -damping * y4 - w2 * yd + push[k + 1]
        y = y + dt / 6 * (y1 + 2 * y2 + 2 * y3 + y4)
        w = w + dt / 6 * (w1 + 2 * w2_ + 2 * w3 + w4)
        tension[k + 1] = nominal + y
    return tension


def sample_arm(plan: Plan, robot: RobotModel, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Configurations (K, nq), arm rates and accelerations (K, n) of a plan at times t, as
    planner.trajectory.sample_plan (vectorised; the base pose interpolated linearly with a
    normalised quaternion instead of on SE(3), which differs by ~1e-9 between 5 ms knots)."""
    knots, n_int = plan.t_knots, plan.a_arm.shape[0]
    arm_q, arm_v = robot.arm_q_indices, robot.arm_v_indices
    k = np.clip(np.searchsorted(knots, t, side="right") - 1, 0, n_int - 1)
    dt = np.clip(t - knots[k], 0.0, knots[k + 1] - knots[k])
    q = plan.q_knots[k].copy()
    v0, a = plan.v_knots[k][:, arm_v], plan.a_arm[k]
    q[:, arm_q] = plan.q_knots[k][:, arm_q] + v0 * dt[:, None] + 0.5 * a * dt[:, None] ** 2
    if robot.floating:
        w = (dt / (knots[k + 1] - knots[k]))[:, None]
        b0, b1 = plan.q_knots[k, :7], plan.q_knots[k + 1, :7]
        quat = (1 - w) * b0[:, 3:] + w * b1[:, 3:]
        q[:, :3] = (1 - w) * b0[:, :3] + w * b1[:, :3]
        q[:, 3:7] = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    return q, v0 + a * dt[:, None], a


def certify(setup: Setup, kernel: PathKernel, plan: Plan, limits: PathLimits) -> Certificate:
    """Evaluate every family of ``limits`` (at its untightened bound) on the plan's 1 ms grid."""
    from planner.setup import fine_times
    robot, rig = setup.robot, setup.rig
    t = fine_times(plan)
    q, v, a = sample_arm(plan, robot, t)
    out = kernel.evaluate(q, v, a)
    ratios: dict[str, np.ndarray] = {}
    reports: list[LimitReport] = []
    exceeded = np.zeros(t.size, dtype=bool)
    for f in limits.families.values():
        if f.name == "dd_torque":
            values = out["tau"]
        elif f.name == "joint_speed":
            values = v
        elif f.name == "joint_acceleration":
            values = a
        elif f.name == "suspension_speed":
            values = out["sigma_dot"]
        elif f.name == "suspension_acceleration":
            values = out["sigma_ddot"]
        elif f.name == "suspension_force":
            values = out["force"]
        elif f.name == "wire_inclination":
            horizontal = np.linalg.norm(out["g_dot"][:, :, :2], axis=-1)
            values = np.arctan(rig.sample_period_s * horizontal / (rig.suspension_height_m - out["g"][:, :, 2]))
        elif f.name == "wire_tension":
            values = predicted_tension(setup, t, -out["g_dot"][:, :, 2]) - setup.nominal_tensions_N
        else:
            raise ValueError(f"unknown limit family {f.name}")
        ratio = np.maximum(values / f.upper, values / f.lower) if np.all(f.lower < 0) else np.abs(values) / f.upper
        ratios[f.name] = ratio.max(axis=0)
        exceeded |= np.any(ratio > 1.0, axis=1)
        offset = setup.nominal_tensions_N if f.name == "wire_tension" else 0.0
        reports.append(worst_of(f.name, f.unit, values + offset, f.lower + offset, f.upper + offset, f.labels))
    return Certificate(ratios=ratios, limits=tuple(reports), exceeded_at_s=t[exceeded])


def check_path(model: PathModel, samples: int = 2001) -> None:
    """Raise InputError if the path itself (whatever its timing) leaves a joint range, a
    suspension arm's reach or range, or the gimbal clearance; the message names the
    segment ``waypoints[i]`` ends (i from 0) where the path has waypoints."""
    setup = model.setup
    robot, rig = setup.robot, setup.rig
    s = np.linspace(0.0, model.path.length, samples)
    q = model.configurations(s)
    arm_q = robot.arm_q_indices
    lower, upper = robot.model.lowerPositionLimit[arm_q], robot.model.upperPositionLimit[arm_q]

    def where(k: int) -> str:
        segment = int(np.clip(np.searchsorted(model.path.s_points, s[k], side="left"), 1,
                              model.path.s_points.size - 1))
        if setup.scenario.waypoints and model.path.s_points.size == len(setup.scenario.waypoints) + 1:
            return f"on the way to waypoints[{segment - 1}] (path at {s[k]:.4g} rad of {model.path.length:.4g})"
        return f"at {s[k]:.4g} rad of the path's {model.path.length:.4g} rad"

    bad = np.flatnonzero(np.any((q[:, arm_q] < lower - 1e-9) | (q[:, arm_q] > upper + 1e-9), axis=1))
    if bad.size:
        k = int(bad[0])
        j = int(np.flatnonzero((q[k, arm_q] < lower - 1e-9) | (q[k, arm_q] > upper + 1e-9))[0])
        raise InputError(f"the path leaves the range [{lower[j]:.4g}, {upper[j]:.4g}] rad of "
                         f"{robot.arm_joint_names[j]} ({q[k, arm_q[j]]:.4g} rad) {where(k)}")
    zero = np.zeros((s.size, len(arm_q)))
    g = model.kernel.evaluate(q, zero, zero)["g"]
    for i, arm in enumerate(setup.arms):
        try:
            arm.inverse_kinematics_series(g[:, 2 * i:2 * i + 2])
        except SuspensionReachError as error:
            k = int(error.sample or 0)
            raise InputError(f"the suspension arms cannot follow the path {where(k)}: {error}") from error
    top = rig.suspension_height_m - rig.gimbal_clearance_m
    high = np.flatnonzero(np.any(g[:, :, 2] > top, axis=1))
    if high.size:
        raise InputError(f"a gimbal rises above {top:.3f} m (clearance {rig.gimbal_clearance_m} m below the "
                         f"suspension height) {where(int(high[0]))}")


# --- retiming -----------------------------------------------------------------------


class RetimeError(InputError):
    """TOPP-RA found no feasible timing of the path (e.g. a limit already broken at rest)."""


@dataclass(frozen=True)
class RetimeResult:
    """A retiming: the Plan, its certificate, and what certification cost.

    - first_duration_s: duration of the first, uncertified TOPP-RA timing (rounded to 10 ms).
    - duration_given_up_s: plan duration minus first_duration_s (≥ 0).
    - rounds: TOPP-RA solves made; tightening: least bound scale per limit family;
      gridpoints: TOPP-RA gridpoints in the last round (refined where limits were exceeded).
    - toppra_time_s, certify_time_s, build_time_s: wall times in s.
    """

    plan: Plan
    certificate: Certificate
    first_duration_s: float
    first_worst_ratio: float
    rounds: int
    tightening: dict[str, float]
    gridpoints: int
    toppra_time_s: float
    certify_time_s: float
    build_time_s: float

    @property
    def duration_given_up_s(self) -> float:
        return self.plan.duration_s - self.first_duration_s

    def summary(self) -> dict[str, object]:
        return {"first_duration_s": self.first_duration_s, "first_worst_limit_ratio": self.first_worst_ratio,
                "duration_s": self.plan.duration_s, "duration_given_up_s": self.duration_given_up_s,
                "duration_given_up_percent": 100.0 * self.duration_given_up_s / self.first_duration_s,
                "worst_limit_ratio": self.certificate.worst_ratio, "rounds": self.rounds,
                "tightening": self.tightening, "gridpoints": self.gridpoints, "toppra_time_s": self.toppra_time_s,
                "certify_time_s": self.certify_time_s, "build_time_s": self.build_time_s}


def solve_timing(model: PathModel, limits: PathLimits, gridpoints: np.ndarray,
                 coefficients: dict[str, dict[str, np.ndarray]], interpolation: bool) -> Timing:
    """One TOPP-RA solve of the path under ``limits`` (at their current tightening)."""
    a, b, c, lower, upper, x_max = _canonical(model.setup, limits, coefficients)
    constraint = _TabulatedConstraint(gridpoints, a, b, c, lower, upper, x_max, interpolation)
    algorithm = toppra.algorithm.TOPPRA([constraint], model.path, gridpoints=gridpoints, solver_wrapper="seidel")
    data = algorithm.compute_parameterization(0.0, 0.0, return_data=True)
    sd = getattr(data, "sd_vec", None) if data is not None else None
    if sd is None:
        sd = algorithm.problem_data.sd_vec
    if sd is None or not np.all(np.isfinite(sd)):
        code = algorithm.problem_data.return_code
        raise RetimeError(f"TOPP-RA found no timing of the path ({code}): a limit cannot be met even at rest, "
                          f"or the path bends too sharply")
    return Timing.from_gridpoints(gridpoints, np.asarray(sd) ** 2)


def _refine(gridpoints: np.ndarray, timing: Timing, plan: Plan, times: np.ndarray) -> np.ndarray:
    """``gridpoints`` with the midpoints of the intervals (and their neighbours) in which the
    plan exceeds a limit at ``times`` (s): a violation between gridpoints that tightening
    alone does not remove (e.g. a velocity-product term growing inside a long interval)
    disappears as the grid refines there."""
    if times.size == 0:
        return gridpoints
    s, _, _ = timing.at(times * timing.duration_s / plan.duration_s)
    i = np.clip(np.searchsorted(gridpoints, s, side="right") - 1, 0, gridpoints.size - 2)
    i = np.unique(np.clip(np.concatenate([i - 1, i, i + 1]), 0, gridpoints.size - 2))
    return np.union1d(gridpoints, 0.5 * (gridpoints[i] + gridpoints[i + 1]))


def retime(setup: Setup, path: JointPath, settings: RetimeSettings = RetimeSettings(),
           kernel: PathKernel | None = None) -> RetimeResult:
    """Minimum-time timing of ``path`` under every limit, certified on the 1 ms grid."""
    started = time.perf_counter()
    kernel = PathKernel(setup) if kernel is None else kernel
    model = PathModel(setup, path, kernel, settings.base_table_points)
    limits = path_limits(setup, settings)
    gridpoints = np.linspace(0.0, path.length, settings.gridpoints)
    coefficients = model.coefficients(gridpoints)
    build_time = time.perf_counter() - started
    toppra_time = certify_time = 0.0
    first_duration = first_ratio = float("nan")
    plan = certificate = None
    rounds = 0
    for rounds in range(1, settings.max_rounds + 1):
        tick = time.perf_counter()
        timing = solve_timing(model, limits, gridpoints, coefficients, settings.interpolation)
        tock = time.perf_counter()
        plan = plan_from_timing(model, timing, PlanStatus.OK, "", (), SolverStats("toppra", rounds, 0, 0, ""))
        certificate = certify(setup, kernel, plan, limits)
        certify_time += time.perf_counter() - tock
        toppra_time += tock - tick
        if rounds == 1:
            first_duration, first_ratio = plan.duration_s, certificate.worst_ratio
        if certificate.ok:
            break
        for name, ratio in certificate.ratios.items():
            family = limits.families[name]
            over = ratio > 1.0
            family.scale[over] *= CERTIFIED_RATIO / ratio[over]
        gridpoints = _refine(gridpoints, timing, plan, certificate.exceeded_at_s)
        coefficients = model.coefficients(gridpoints)
    assert plan is not None and certificate is not None
    elapsed = time.perf_counter() - started
    if certificate.ok:
        status, message = PlanStatus.OK, f"every limit holds on the 1 ms grid after {rounds} TOPP-RA round(s)"
    else:
        status = PlanStatus.INFEASIBLE
        message = (f"certification failed after {rounds} rounds: "
                   + ", ".join(limit.describe() for limit in certificate.limits if not limit.ok))
    solver = SolverStats("toppra", rounds, elapsed - build_time, build_time,
                         "certified" if certificate.ok else "not certified")
    plan = replace(plan, status=status, message=message, limits=certificate.limits, solver=solver)
    return RetimeResult(plan=plan, certificate=certificate, first_duration_s=first_duration,
                        first_worst_ratio=first_ratio, rounds=rounds, tightening=limits.tightening(),
                        gridpoints=int(gridpoints.size),
                        toppra_time_s=toppra_time, certify_time_s=certify_time, build_time_s=build_time)


# --- bare TOPP-RA (for comparison) -----------------------------------------------------


def bare_toppra(setup: Setup, path: JointPath, gridpoints: int = 200,
                kernel: PathKernel | None = None) -> tuple[Plan, float]:
    """Stock TOPP-RA on the path: ``toppra.constraint.JointTorqueConstraint`` with the
    (zero-momentum) inverse dynamics called per gridpoint, collocation, ParametrizeConstAccel,
    no rig limits, no certification.  Returns the Plan (duration rounded up to 10 ms) and the
    wall time of the TOPP-RA part in s."""
    robot = setup.robot
    model0 = robot.model.copy()
    model0.gravity = pin.Motion.Zero()
    data = model0.createData()
    arm_q, arm_v = robot.arm_q_indices, robot.arm_v_indices
    q_full = setup.targets.start_q.copy()
    s = setup.scenario.limits
    torque = np.maximum(model0.effortLimit[arm_v] * s.torque_scale - s.gravity_margin_Nm, 1e-6)
    speed = model0.velocityLimit[arm_v] * s.speed_scale

    def inverse_dynamics(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        q_full[arm_q] = q
        return zero_momentum_inverse_dynamics(robot, model0, data, q_full, qd, qdd)[2]

    started = time.perf_counter()
    constraints = [toppra.constraint.JointTorqueConstraint(inverse_dynamics, np.column_stack([-torque, torque]),
                                                           np.zeros(torque.size), discretization_scheme=0),
                   toppra.constraint.JointVelocityConstraint(np.column_stack([-speed, speed]))]
    grid = np.linspace(0.0, path.length, gridpoints)
    algorithm = toppra.algorithm.TOPPRA(constraints, path, gridpoints=grid, solver_wrapper="seidel",
                                        parametrizer="ParametrizeConstAccel")
    trajectory = algorithm.compute_trajectory(0.0, 0.0)
    elapsed = time.perf_counter() - started
    if trajectory is None:
        raise RetimeError("bare TOPP-RA found no timing of the path")
    kernel = PathKernel(setup) if kernel is None else kernel
    model = PathModel(setup, path, kernel)
    timing = Timing.from_gridpoints(grid, np.asarray(algorithm.problem_data.sd_vec) ** 2)
    plan = plan_from_timing(model, timing, PlanStatus.OK, "bare TOPP-RA (torque and speed at the gridpoints)",
                            (), SolverStats("toppra-bare", 1, elapsed, 0.0, "uncertified"))
    return plan, elapsed


# --- sources and the command ------------------------------------------------------------


def load_source(source: Path) -> tuple[Setup, JointPath, dict[str, object]]:
    """Setup, path and a description of a RUN_DIR (its plan's path) or a WAYPOINTS.toml
    (scenario format: the path through start, waypoints and goal)."""
    from planner.problem import load_scenario
    from planner.run import load_plan
    from planner.setup import make_setup
    source = Path(source)
    if source.is_dir():
        report, plan = load_plan(source)
        resolved = report["scenario"]
        if not isinstance(resolved, dict):
            raise InputError(f"{source}/report.json: no scenario")
        scenario = load_scenario(resolved.get("source") or resolved["name"], resolved.get("overrides", []))
        setup = make_setup(scenario)
        if plan.q_knots.shape[1] != setup.robot.model.nq:
            raise InputError(f"{source}: plan.npz has {plan.q_knots.shape[1]} coordinates, the scenario's robot "
                             f"{setup.robot.model.nq}")
        return setup, JointPath.from_plan(plan, setup.robot), {"kind": "run", "path": str(source),
                                                                "source_duration_s": plan.duration_s}
    if not source.is_file():
        raise InputError(f"{source}: neither a run folder nor a waypoints TOML file")
    setup = make_setup(load_scenario(source))
    arm_q = setup.robot.arm_q_indices
    points = [setup.targets.start_q[arm_q]] + [q[arm_q] for q in setup.targets.waypoints_q]
    points.append(setup.targets.goal_q[arm_q])
    return setup, JointPath.through(np.array(points)), {"kind": "waypoints", "path": str(source)}


def run_retime(source: Path, out: Path, force: bool, settings: RetimeSettings = RetimeSettings(),
               plots: bool = False) -> int:
    """``spacebed retime SOURCE --out DIR``: retime, write the run folder, verify by simulation.

    Returns the exit code (0 ok, 1 not certified or verification failed); raises InputError
    for bad input (exit 2).
    """
    from planner.rig import plan_rig_schedule
    from planner.run import check_out_dir, report_dict, write_run
    from planner.verify import verify

    out = Path(out)
    check_out_dir(out, force)
    started = time.perf_counter()
    total = 4
    setup, path, described = load_source(Path(source))
    print(f"[1/{total}] {described['kind']} {described['path']}: robot {setup.scenario.robot}, base "
          f"{setup.scenario.base}, path of {path.length:.4g} rad through {path.s_points.size} points", flush=True)
    kernel = PathKernel(setup)
    check_path(PathModel(setup, path, kernel, settings.base_table_points))
    result = retime(setup, path, settings, kernel)
    plan = result.plan
    print(f"[2/{total}] TOPP-RA: {result.rounds} round(s), first {result.first_duration_s:.3f} s (worst ratio "
          f"{result.first_worst_ratio:.3f} on the 1 ms grid), certified {plan.duration_s:.3f} s (given up "
          f"{result.duration_given_up_s:.3f} s); {plan.status.value}", flush=True)
    extra = {"retime": {**result.summary(), "source": described}}
    if not plan.feasible:
        report = report_dict(setup, plan, plan.status, plan.limits, None, plan.message) | extra
        write_run(out, force, report)
        print(f"{plan.status.value}: {plan.message}\nwrote {out / 'report.json'} (no plan.npz)")
        return 1
    try:
        schedule = plan_rig_schedule(setup, plan)
    except SuspensionReachError as error:
        report = report_dict(setup, plan, PlanStatus.FAILED, plan.limits, None, f"rig schedule: {error}") | extra
        write_run(out, force, report)
        print(f"failed: rig schedule: {error}")
        return 1
    print(f"[3/{total}] rig schedules: {len(setup.arms)} suspension arm(s), {len(schedule.wire_names)} wires",
          flush=True)
    verification = verify(setup, plan, schedule)
    print(f"[4/{total}] verification by simulation: {verification.message}", flush=True)
    status = PlanStatus.OK if verification.ok else PlanStatus.FAILED
    report = report_dict(setup, plan, status, verification.limits, verification, verification.message) | extra
    plot_fn = None
    if plots:
        from studies.run_plots import plot_run
        plot_fn = plot_run
    write_run(out, force, report, setup, plan, schedule, verification, plots=plot_fn)
    print(f"{'limit':<26}{'worst':>12}{'bound':>12}  ok")
    for limit in verification.limits:
        print(f"{limit.name:<26}{limit.worst:>12.5g}{limit.bound:>12.5g}  {'yes' if limit.ok else 'NO'}")
    print(f"{status.value}: {out}, duration {plan.duration_s:.3f} s, in {time.perf_counter() - started:.1f} s")
    return 0 if status is PlanStatus.OK else 1
