"""Forward simulation of the robot in space (0 g) and on the ground rig (1 g + wires).

Shaped like ``scipy.integrate.solve_ivp``: a torque input (a callable
``tau(t, q, v)`` or a :class:`TorqueSeries`), a time span, an initial state, and a
:class:`SimulationResult` with ``status``, ``message`` and time series.

Integrator: classical fixed-step Runge-Kutta 4 on the state
``x = (q, v, tension-servo states, suspension q, suspension v)``.  A free-flyer
base is integrated as an ODE in its position and quaternion
(``ṗ = R v_lin``, ``q̇uat = ½ quat ⊗ ω``) and the quaternion renormalised after each
step, so the scheme keeps its fourth order.  The step ``dt`` (default 1 ms)
divides the rig's 10 ms sampling period: torque samples, suspension references
and the rig's digital controllers change only at step boundaries, where RK4 needs
no smoothness.  Local error is O(dt⁵); at 1 ms the momentum of a free-floating
manoeuvre is conserved to about 1e-12 relative (tests/test_simulate.py); the
error of the momentum grows as dt⁴ (about 1e-10 at 5 ms).

Backends (argument ``backend``):

- ``"compiled"`` (default): the same RK4 scheme on the same right-hand side,
  rebuilt with the CasADi twin of the models (:mod:`dynamics.compiled_rhs`) and
  compiled to C with gcc (cached by hash; the first run of a new model compiles for
  a few seconds).  With a :class:`TorqueSeries` one compiled call integrates a whole
  chunk of steps (one 10 ms rig sample on the ground, 10 steps in space); a torque
  callable ``tau(t, q, v)`` is still called at every step with the current state,
  one compiled step per call.  It equals the numeric backend to round-off (about
  1e-12; tests/test_simulate.py checks 1e-9).  Without gcc it warns and runs
  ``"numeric"``.
- ``"numeric"``: a Python RK4 loop over Pinocchio (``aba``, frame Jacobians), the
  reference implementation.

Ground rig (:func:`simulate_ground`): the arms in 1 g, wires pulling the gimbals
towards the suspension points produced by the suspension arms' servos, tensions
from the tension-servo model.  The base is held by the rig (fixed-base model) or,
for a free-flyer model, emulated: its motion follows the space equations of the
base (no gravity, no wires on the base rows), integrated with the arm's actual
motion, as the paper's rig does numerically.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from dynamics.errors import UnsupportedJointError
from dynamics.params import RigParams
from dynamics.robot import RobotModel
from dynamics.suspension import LIMIT_TOLERANCE, SuspensionArm
from dynamics.wires import constant_tensions, tension_loop_derivative, wire_geometry

if TYPE_CHECKING:
    from dynamics.compiled_rhs import GroundKernels, KernelCall

TorqueCallable = Callable[[float, np.ndarray, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class TorqueSeries:
    """Sampled arm-joint torques.

    - t: sample times in s, shape (K,), strictly increasing.
    - tau: torques in N·m, shape (K, n_arm_joints), the robot's ``arm_joint_names`` order.
    - interpolation: ``"zoh"`` (hold each sample until the next) or ``"linear"``.
    """

    t: np.ndarray
    tau: np.ndarray
    interpolation: str = "zoh"

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=float)
        tau = np.asarray(self.tau, dtype=float)
        if t.ndim != 1 or t.size < 1:
            raise ValueError(f"TorqueSeries.t has shape {t.shape}: expected (K,) with K >= 1")
        if tau.ndim != 2 or tau.shape[0] != t.size:
            raise ValueError(f"TorqueSeries.tau has shape {tau.shape}: expected ({t.size}, n_arm_joints)")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(tau))):
            raise ValueError("TorqueSeries.t and .tau must be finite")
        if np.any(np.diff(t) <= 0.0):
            raise ValueError("TorqueSeries.t must be strictly increasing")
        if self.interpolation not in ("zoh", "linear"):
            raise ValueError(f"TorqueSeries.interpolation = {self.interpolation!r}: allowed 'zoh', 'linear'")
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "tau", tau)

    def __call__(self, t: float) -> np.ndarray:
        """Torques (N·m) at time ``t`` (s); held constant outside the samples."""
        if self.interpolation == "linear":
            return np.array([np.interp(t, self.t, column) for column in self.tau.T])
        k = int(np.searchsorted(self.t, t + 1e-12, side="right")) - 1
        return self.tau[min(max(k, 0), self.t.size - 1)]


@dataclass(frozen=True)
class SuspensionSchedule:
    """References of the suspension-arm joints, sampled at the rig's period.

    - t: sample times in s, shape (K,).
    - q, v, a: joint positions, velocities, accelerations, shape (K, 4·ns), the
      suspension arms in the order given to the simulator.
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=float)
        for name in ("q", "v", "a"):
            value = np.asarray(getattr(self, name), dtype=float)
            if value.ndim != 2 or value.shape[0] != t.size:
                raise ValueError(f"SuspensionSchedule.{name} has shape {value.shape}: expected ({t.size}, 4·ns)")
            object.__setattr__(self, name, value)
        object.__setattr__(self, "t", t)

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Held references (q, v, a) at time ``t`` (zero-order hold)."""
        k = min(max(int(np.searchsorted(self.t, t + 1e-12, side="right")) - 1, 0), self.t.size - 1)
        return self.q[k], self.v[k], self.a[k]


@dataclass(frozen=True)
class SimulationEvent:
    """Something the rig should not do: ``kind`` (``slack_wire``, ``tension_above_range``,
    ``suspension_joint_limit``), ``name`` (wire or joint), first ``time_s`` and ``count``
    of recorded samples where it held."""

    kind: str
    name: str
    time_s: float
    count: int


@dataclass(frozen=True)
class SimulationResult:
    """Time series of a simulation, recorded at every ``record_every``-th step.

    Shapes: K samples; ``q`` (K, nq), ``v`` (K, nv) in Pinocchio's layout; ``tau``
    (K, n_arm_joints) N·m; ``base_pose`` (K, 7) ``[x y z qx qy qz qw]`` in W or None
    for a fixed base; ``momentum`` (K, 6) centroidal momentum (linear N·s, angular
    N·m·s about the centre of mass) in W; ``kinetic_energy`` (K,) J.
    Ground rig only (None in space): ``suspension_q``, ``suspension_ref``,
    ``following_error`` (K, 4·ns) (rad or m: actual joint minus the IK of the
    actual gimbals), ``wire_tension`` (K, nw) N, ``wire_length`` (K, nw) m,
    ``wire_inclination`` (K, nw) rad, ``suspension_xyz`` (K, nw, 3) m.
    ``status`` 0: reached the end; -1: stopped (non-finite state or IK failure);
    ``events``: rig events with their first times.
    """

    status: int
    message: str
    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    tau: np.ndarray
    base_pose: np.ndarray | None
    momentum: np.ndarray
    kinetic_energy: np.ndarray
    n_steps: int
    suspension_q: np.ndarray | None = None
    suspension_ref: np.ndarray | None = None
    following_error: np.ndarray | None = None
    wire_tension: np.ndarray | None = None
    wire_length: np.ndarray | None = None
    wire_inclination: np.ndarray | None = None
    suspension_xyz: np.ndarray | None = None
    events: tuple[SimulationEvent, ...] = field(default_factory=tuple)

    @property
    def success(self) -> bool:
        """True if the simulation reached the end of its time span."""
        return self.status == 0


def _configuration_rate(robot: RobotModel, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """dq/dt (nq,) for velocity v: free-flyer position and quaternion, others q̇ = v."""
    if not robot.floating:
        return v.copy()
    rate = np.empty(robot.model.nq)
    quat = pin.Quaternion(q[6], q[3], q[4], q[5])
    rate[:3] = quat.toRotationMatrix() @ v[:3]
    x, y, z, w = q[3:7]
    wx, wy, wz = v[3:6]
    rate[3:7] = 0.5 * np.array([w * wx + y * wz - z * wy, w * wy + z * wx - x * wz,
                                w * wz + x * wy - y * wx, -x * wx - y * wy - z * wz])
    rate[7:] = v[6:]
    return rate


def _check_state(robot: RobotModel, q0: np.ndarray, v0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    q0, v0 = np.asarray(q0, dtype=float).copy(), np.asarray(v0, dtype=float).copy()
    if q0.shape != (robot.model.nq,):
        raise ValueError(f"q0 has shape {q0.shape}: expected ({robot.model.nq},)")
    if v0.shape != (robot.model.nv,):
        raise ValueError(f"v0 has shape {v0.shape}: expected ({robot.model.nv},)")
    if not (np.all(np.isfinite(q0)) and np.all(np.isfinite(v0))):
        raise ValueError("q0 and v0 must be finite")
    if robot.floating:
        norm = np.linalg.norm(q0[3:7])
        if abs(norm - 1.0) > 1e-6:
            raise ValueError(f"q0[3:7] is a quaternion of norm {norm:.6g}: must be a unit quaternion")
    return q0, v0


def _time_grid(t_span: Sequence[float], dt: float) -> np.ndarray:
    if dt <= 0.0 or not np.isfinite(dt):
        raise ValueError(f"dt = {dt!r}: must be a finite step > 0 s")
    t0, t1 = (float(x) for x in t_span)
    if not (np.isfinite(t0) and np.isfinite(t1) and t1 > t0):
        raise ValueError(f"t_span = {tuple(t_span)!r}: must be finite with t_end > t_start")
    n = int(round((t1 - t0) / dt))
    if n < 1 or abs(n * dt - (t1 - t0)) > 1e-9 * max(1.0, t1 - t0):
        raise ValueError(f"dt = {dt!r}: must divide the time span {t1 - t0!r} s into whole steps")
    return t0 + dt * np.arange(n + 1)


def _torque_function(robot: RobotModel, tau: TorqueCallable | TorqueSeries) -> TorqueCallable:
    n = len(robot.arm_joint_names)
    if isinstance(tau, TorqueSeries):
        if tau.tau.shape[1] != n:
            raise ValueError(f"TorqueSeries.tau has {tau.tau.shape[1]} columns: the robot has {n} arm joints")
        return lambda t, q, v: tau(t)
    if not callable(tau):
        raise ValueError("tau must be a callable tau(t, q, v) or a TorqueSeries")

    def checked(t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        value = np.asarray(tau(t, q, v), dtype=float)
        if value.shape != (n,):
            raise ValueError(f"tau(t, q, v) returned shape {value.shape}: expected ({n},)")
        return value
    return checked


BACKENDS = ("compiled", "numeric")
"""Allowed values of the ``backend`` argument of the simulators."""


def _check_backend(backend: str) -> None:
    if backend not in BACKENDS:
        raise ValueError(f"backend = {backend!r}: allowed {', '.join(repr(b) for b in BACKENDS)}")


def _series_on_grid(series: TorqueSeries, grid: np.ndarray, padding: int) -> np.ndarray:
    """``series(t)`` at every grid time, shape (K + padding, n), the last row repeated as padding."""
    if series.interpolation == "linear":
        values = np.column_stack([np.interp(grid, series.t, column) for column in series.tau.T])
    else:
        index = np.searchsorted(series.t, grid + 1e-12, side="right") - 1
        values = series.tau[np.clip(index, 0, series.t.size - 1)]
    return np.vstack([values, np.repeat(values[-1:], padding, axis=0)])


def _compiled_or_none(build: Callable[[], object]) -> object | None:
    """The compiled kernels, or None (with a warning) where they cannot be built."""
    try:
        return build()
    except (RuntimeError, UnsupportedJointError, OSError) as error:
        warnings.warn(f"compiled simulation backend unavailable, running backend='numeric': {error}",
                      RuntimeWarning, stacklevel=3)
        return None


class _Dynamics:
    """Per-simulation workspace: a Pinocchio Data for 0 g and for 1 g."""

    def __init__(self, robot: RobotModel, gravity_m_s2: float):
        self.robot = robot
        self.model0 = robot.model.copy()
        self.model0.gravity = pin.Motion.Zero()
        self.data0 = self.model0.createData()
        self.model_g = robot.model.copy()
        self.model_g.gravity = pin.Motion(np.array([0.0, 0.0, -gravity_m_s2]), np.zeros(3))
        self.data_g = self.model_g.createData()
        self.arm_v = robot.arm_v_indices

    def full_torque(self, tau_arm: np.ndarray) -> np.ndarray:
        tau = np.zeros(self.robot.model.nv)
        tau[self.arm_v] = tau_arm
        return tau

    def space_acceleration(self, q: np.ndarray, v: np.ndarray, tau_arm: np.ndarray) -> np.ndarray:
        return pin.aba(self.model0, self.data0, q, v, self.full_torque(tau_arm)).copy()

    def rig_acceleration(self, q: np.ndarray, v: np.ndarray, generalized_force: np.ndarray) -> np.ndarray:
        """1 g on the arm rows; an emulated base follows the 0 g base equations."""
        if not self.robot.floating:
            return pin.aba(self.model_g, self.data_g, q, v, generalized_force).copy()
        mass = pin.crba(self.model0, self.data0, q)
        mass = np.triu(mass) + np.triu(mass, 1).T
        rhs = generalized_force - pin.nonLinearEffects(self.model0, self.data0, q, v)
        rhs[self.arm_v] -= pin.computeGeneralizedGravity(self.model_g, self.data_g, q)[self.arm_v]
        rhs[:6] = -pin.nonLinearEffects(self.model0, self.data0, q, v)[:6]
        return np.linalg.solve(mass, rhs)


def _momentum_and_energy(dyn: _Dynamics, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, float]:
    h = pin.computeCentroidalMomentum(dyn.model0, dyn.data0, q, v)
    energy = pin.computeKineticEnergy(dyn.model0, dyn.data0, q, v)
    return np.concatenate([h.linear, h.angular]), float(energy)


def _advance(robot: RobotModel, rate: Callable[[float, np.ndarray], np.ndarray], t: float, x: np.ndarray,
             dt: float) -> tuple[np.ndarray, str]:
    """One RK4 step with the base quaternion renormalised; a non-empty message if the
    state became non-finite."""
    x = _rk4_step(rate, t, x, dt)
    _normalise_base(robot, x)
    failure = "" if np.all(np.isfinite(x)) else f"state became non-finite at t = {t + dt:.4f} s"
    return x, failure


def _rk4_step(rate: Callable[[float, np.ndarray], np.ndarray], t: float, x: np.ndarray, dt: float) -> np.ndarray:
    k1 = rate(t, x)
    k2 = rate(t + dt / 2, x + dt / 2 * k1)
    k3 = rate(t + dt / 2, x + dt / 2 * k2)
    k4 = rate(t + dt, x + dt * k3)
    return x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


def _normalise_base(robot: RobotModel, x: np.ndarray) -> None:
    if robot.floating:
        x[3:7] /= np.linalg.norm(x[3:7])


def simulate_space(robot: RobotModel, tau: TorqueCallable | TorqueSeries, t_span: Sequence[float],
                   q0: np.ndarray, v0: np.ndarray, dt: float = 1e-3, record_every: int = 1,
                   backend: str = "compiled") -> SimulationResult:
    """Simulate the robot in 0 g: free-floating for a free-flyer model, else fixed base.

    ``tau``: arm-joint torques in N·m; ``t_span`` (t_start, t_end) in s; ``q0``
    (nq,), ``v0`` (nv,) in Pinocchio's layout; ``dt`` step in s; ``backend``
    ``"compiled"`` or ``"numeric"`` (module docstring).
    """
    _check_backend(backend)
    q0, v0 = _check_state(robot, q0, v0)
    grid = _time_grid(t_span, dt)
    torque = _torque_function(robot, tau)
    dyn = _Dynamics(robot, 0.0)
    nq = robot.model.nq
    recorder = _Recorder(dyn, record_every)
    if backend == "compiled":
        from dynamics.compiled_rhs import SpaceKernels, space_kernels
        kernels = _compiled_or_none(lambda: space_kernels(robot))
        if isinstance(kernels, SpaceKernels):
            series = _series_on_grid(tau, grid, kernels.steps) if isinstance(tau, TorqueSeries) else None
            runner = (kernels.chunk if series is not None else kernels.step).workspace()
            status, message = _compiled_loop(runner, grid, np.concatenate([q0, v0]), dt, torque, series, nq,
                                             robot.model.nv, recorder, sample_steps=0, on_sample=None, extra=None)
            return recorder.result(status, message, robot)

    def rate(t: float, x: np.ndarray) -> np.ndarray:
        q, v = x[:nq], x[nq:]
        return np.concatenate([_configuration_rate(robot, q, v), dyn.space_acceleration(q, v, held_tau)])

    x = np.concatenate([q0, v0])
    status, message = 0, "reached the end of the time span"
    for k, t in enumerate(grid):
        held_tau = torque(t, x[:nq], x[nq:])
        recorder.record(k, t, x[:nq], x[nq:], held_tau)
        if k == grid.size - 1:
            break
        x, failure = _advance(robot, rate, t, x, dt)
        if failure:
            status, message = -1, failure
            break
    return recorder.result(status, message, robot)


def _compiled_loop(runner: KernelCall, grid: np.ndarray, x: np.ndarray, dt: float, torque: TorqueCallable,
                   series: np.ndarray | None, nq: int, nv: int, recorder: _Recorder, sample_steps: int,
                   on_sample: Callable[[int, np.ndarray, np.ndarray], str | None] | None,
                   extra: Callable[[int, np.ndarray], dict[str, np.ndarray]] | None) -> tuple[int, str]:
    """The time loop over a compiled kernel; returns (status, message).

    ``runner``: buffers of a chunk kernel (``series``: torques on the grid, padded) or of a
    one-step kernel (``series`` None: ``torque`` called every step with the state).
    ``on_sample(k, x, tau)`` runs at every ``sample_steps``-th step before stepping (sets the
    held inputs) and returns an error message to stop; ``extra(k, x)`` gives the additional
    recorded series of a recorded step.
    """
    n = grid.size - 1
    steps = runner.inputs[1].shape[0]
    runner.inputs[2][...] = dt
    x_in, tau_in = runner.inputs[0], runner.inputs[1]
    k = 0
    while True:
        tau_k = series[k] if series is not None else torque(grid[k], x[:nq], x[nq:nq + nv])
        if on_sample is not None and k % sample_steps == 0:
            error = on_sample(k, x, tau_k)
            if error is not None:
                return -1, error
        if series is not None:
            tau_in[...] = series[k:k + steps]
        else:
            tau_in[0] = tau_k
        x_in[0] = x
        states = runner.run()[0]
        finite = np.isfinite(states).all(axis=1)
        for j in range(steps):
            step_k = k + j
            x_j = x if j == 0 else states[j - 1]
            tau_j = tau_k if j == 0 else series[step_k]
            if step_k % recorder.every == 0:
                recorder.record(step_k, grid[step_k], x_j[:nq], x_j[nq:nq + nv], tau_j,
                                **(extra(step_k, x_j) if extra is not None else {}))
            else:
                recorder.steps = step_k
            if step_k == n:
                return 0, "reached the end of the time span"
            if not finite[j]:
                return -1, f"state became non-finite at t = {grid[step_k + 1]:.4f} s"
        x = states[steps - 1].copy()
        k += steps


class _Recorder:
    def __init__(self, dyn: _Dynamics, every: int):
        if every < 1:
            raise ValueError(f"record_every = {every!r}: must be >= 1")
        self.dyn, self.every = dyn, every
        self.rows: dict[str, list[np.ndarray]] = {}
        self.steps = 0

    def record(self, k: int, t: float, q: np.ndarray, v: np.ndarray, tau: np.ndarray,
               **extra: np.ndarray) -> bool:
        self.steps = k
        if k % self.every:
            return False
        momentum, energy = _momentum_and_energy(self.dyn, q, v)
        for name, value in dict(t=np.array(t), q=q, v=v, tau=tau, momentum=momentum,
                                kinetic_energy=np.array(energy), **extra).items():
            self.rows.setdefault(name, []).append(np.array(value, dtype=float))
        return True

    def series(self, name: str) -> np.ndarray | None:
        return np.array(self.rows[name]) if name in self.rows else None

    def result(self, status: int, message: str, robot: RobotModel,
               events: tuple[SimulationEvent, ...] = ()) -> SimulationResult:
        q = self.series("q")
        assert q is not None
        return SimulationResult(
            status=status, message=message, t=self.series("t"), q=q, v=self.series("v"),
            tau=self.series("tau"), base_pose=q[:, :7] if robot.floating else None,
            momentum=self.series("momentum"), kinetic_energy=self.series("kinetic_energy"),
            n_steps=self.steps, suspension_q=self.series("suspension_q"),
            suspension_ref=self.series("suspension_ref"), following_error=self.series("following_error"),
            wire_tension=self.series("wire_tension"), wire_length=self.series("wire_length"),
            wire_inclination=self.series("wire_inclination"), suspension_xyz=self.series("suspension_xyz"),
            events=events)


class _SuspensionRig:
    """Suspension arms, their servos and digital references; wire k hangs from arm k // 2."""

    def __init__(self, arms: Sequence[SuspensionArm], rig: RigParams):
        self.arms = tuple(arms)
        self.rig = rig
        self.datas = [arm.model.createData() for arm in self.arms]
        p = rig.suspension_arm
        omega = 2.0 * np.pi * np.tile(p.servo_bandwidth_hz, len(self.arms))
        self.kp, self.kd = omega**2, 2.0 * p.servo_damping_ratio * omega
        self.speed = np.tile(p.speed_limits, len(self.arms))
        self.accel = np.tile(p.acceleration_limits, len(self.arms))
        self.force = np.tile(p.force_limits, len(self.arms))
        self.lower = np.tile(p.lower, len(self.arms))
        self.upper = np.tile(p.upper, len(self.arms))
        self.names = tuple(n for arm in self.arms for n in arm.joint_names)

    def ik(self, gimbals_W: np.ndarray) -> np.ndarray:
        """Joints (4·ns,) that put every suspension point above its gimbal."""
        return np.concatenate([arm.inverse_kinematics(gimbals_W[2 * i:2 * i + 2])
                               for i, arm in enumerate(self.arms)])

    def points_and_velocities(self, q_s: np.ndarray, v_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Suspension points (nw, 3) and their velocities (nw, 3) in W."""
        points, rates = [], []
        for i, (arm, data) in enumerate(zip(self.arms, self.datas)):
            q, v = q_s[4 * i:4 * i + 4], v_s[4 * i:4 * i + 4]
            pin.computeJointJacobians(arm.model, data, q)
            pin.updateFramePlacements(arm.model, data)
            for frame in arm.frame_names:
                fid = arm.model.getFrameId(frame)
                points.append(data.oMf[fid].translation.copy())
                rates.append(pin.getFrameJacobian(arm.model, data, fid, pin.LOCAL_WORLD_ALIGNED)[:3] @ v)
        return np.array(points), np.array(rates)

    def servo_acceleration(self, q_s: np.ndarray, v_s: np.ndarray, ref: tuple[np.ndarray, ...]) -> np.ndarray:
        """Servo joint accelerations with feed-forward, saturated by the speed,
        acceleration and actuator-force limits."""
        r, r_dot, r_ddot = ref
        command = r_ddot + self.kd * (r_dot - v_s) + self.kp * (r - q_s)
        inertia = np.concatenate([np.diag(pin.crba(arm.model, data, q_s[4 * i:4 * i + 4]))
                                  for i, (arm, data) in enumerate(zip(self.arms, self.datas))])
        bound = np.minimum(self.accel, self.force / inertia)
        command = np.clip(command, -bound, bound)
        speed_time = 0.1 * self.rig.sample_period_s
        return np.clip(command, (-self.speed - v_s) / speed_time, (self.speed - v_s) / speed_time)


def simulate_ground(robot: RobotModel, rig: RigParams, suspension_arms: Sequence[SuspensionArm],
                    tau: TorqueCallable | TorqueSeries, t_span: Sequence[float], q0: np.ndarray,
                    v0: np.ndarray, dt: float = 1e-3, tensions_N: np.ndarray | None = None,
                    schedule: SuspensionSchedule | None = None, ideal: bool = False,
                    record_every: int = 1, backend: str = "compiled") -> SimulationResult:
    """Simulate the robot on the ground rig in 1 g with the wires.

    - ``suspension_arms``: one per arm, in wire order (wire k hangs from arm k // 2,
      point k % 2 + 1).
    - ``tensions_N``: nominal tensions (nw,) in N; default the constant
      gravity-cancelling solution (:func:`dynamics.wires.constant_tensions`).
    - ``schedule``: suspension-joint references at the rig's sampling period; None:
      the rig computes them every sample from the measured arm (IK of the gimbals,
      their rate, and a backward difference for the acceleration), as the paper's DSP.
    - ``ideal``: wires exactly vertical and tensions exactly constant (no servos),
      the paper's ideal: equals the space simulation for rigid links.
    Other arguments as :func:`simulate_space`.  ``dt`` must divide the sampling period.
    """
    _check_backend(backend)
    q0, v0 = _check_state(robot, q0, v0)
    grid = _time_grid(t_span, dt)
    torque = _torque_function(robot, tau)
    per_sample = int(round(rig.sample_period_s / dt))
    if per_sample < 1 or abs(per_sample * dt - rig.sample_period_s) > 1e-12:
        raise ValueError(f"dt = {dt!r}: must divide the rig's sampling period {rig.sample_period_s} s")
    nw = len(robot.gimbal_frames)
    if len(suspension_arms) * 2 != nw:
        raise ValueError(f"{len(suspension_arms)} suspension arms given: the robot has {nw} wires, "
                         f"two per suspension arm")
    nominal = (constant_tensions(robot, rig.gravity_m_s2).tensions_N if tensions_N is None
               else np.asarray(tensions_N, dtype=float))
    if nominal.shape != (nw,):
        raise ValueError(f"tensions_N has shape {nominal.shape}: expected ({nw},)")
    dyn = _Dynamics(robot, rig.gravity_m_s2)
    susp = _SuspensionRig(suspension_arms, rig)
    model, data = dyn.model_g, dyn.data_g
    nq, nv, ns4 = model.nq, model.nv, 4 * len(suspension_arms)
    height = rig.suspension_height_m
    frame_ids = [robot.frame_id(f) for f in robot.gimbal_frames]

    def gimbals(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        points = np.array([data.oMf[f].translation for f in frame_ids])
        jac = np.array([pin.getFrameJacobian(model, data, f, pin.LOCAL_WORLD_ALIGNED)[:3] for f in frame_ids])
        return points, jac

    def wires(x: np.ndarray) -> dict[str, np.ndarray]:
        q, v = x[:nq], x[nq:nq + nv]
        g_W, jac = gimbals(q)
        if ideal:
            s_W, s_dot = g_W.copy(), np.einsum("kiv,v->ki", jac, v)
            s_W[:, 2], s_dot[:, 2] = height, 0.0
            tension = nominal.copy()
        else:
            q_s, v_s = x[nq + nv + 2 * nw:nq + nv + 2 * nw + ns4], x[nq + nv + 2 * nw + ns4:]
            s_W, s_dot = susp.points_and_velocities(q_s, v_s)
            tension = nominal + x[nq + nv:nq + nv + 2 * nw].reshape(nw, 2)[:, 0]
        geometry = wire_geometry(g_W, s_W)
        payout = np.einsum("ki,ki->k", geometry.unit, s_dot - np.einsum("kiv,v->ki", jac, v))
        pull = np.maximum(tension, 0.0)
        force = np.einsum("kiv,ki->v", jac, pull[:, None] * geometry.unit)
        return dict(g=g_W, s=s_W, geometry=geometry, payout=payout, tension=tension, force=force, jac=jac)

    def rate(t: float, x: np.ndarray) -> np.ndarray:
        q, v = x[:nq], x[nq:nq + nv]
        w = wires(x)
        a = dyn.rig_acceleration(q, v, dyn.full_torque(held_tau) + w["force"])
        parts = [_configuration_rate(robot, q, v), a]
        if not ideal:
            y = x[nq + nv:nq + nv + 2 * nw].reshape(nw, 2)
            q_s, v_s = x[nq + nv + 2 * nw:nq + nv + 2 * nw + ns4], x[nq + nv + 2 * nw + ns4:]
            parts += [tension_loop_derivative(rig.tension_loop, y, w["payout"]).ravel(), v_s,
                      susp.servo_acceleration(q_s, v_s, reference)]
        return np.concatenate(parts)

    def measured_reference(x: np.ndarray, previous_rate: np.ndarray | None) -> tuple[np.ndarray, ...]:
        q, v = x[:nq], x[nq:nq + nv]
        g_W, jac = gimbals(q)
        g_dot = np.einsum("kiv,v->ki", jac, v)
        eps = 1e-6
        r = susp.ik(g_W)
        r_dot = (susp.ik(g_W + eps * g_dot) - susp.ik(g_W - eps * g_dot)) / (2 * eps)
        r_ddot = np.zeros(ns4) if previous_rate is None else (r_dot - previous_rate) / rig.sample_period_s
        return r, r_dot, r_ddot

    x = np.concatenate([q0, v0])
    status, message = 0, "reached the end of the time span"
    try:
        if not ideal:
            start = measured_reference(x, None)
            x = np.concatenate([x, np.zeros(2 * nw), start[0], start[1]])
    except ValueError as error:
        raise ValueError(f"initial state: the suspension arms cannot follow the gimbals: {error}") from error
    recorder = _Recorder(dyn, record_every)
    reference: tuple[np.ndarray, ...] = ()
    if backend == "compiled":
        from dynamics.compiled_rhs import GroundKernels, ground_kernels
        kernels = _compiled_or_none(lambda: ground_kernels(robot, rig, suspension_arms, ideal, per_sample))
        if isinstance(kernels, GroundKernels):
            status, message = _ground_compiled(kernels, tau, torque, grid, x, dt, nominal, schedule, ideal,
                                               recorder, susp, nq, nv, nw, ns4, per_sample,
                                               lambda x_now, rate: measured_reference(x_now, rate))
            result = recorder.result(status, message, robot)
            events = _rig_events(result, rig, susp, robot.gimbal_frames)
            return SimulationResult(**{**result.__dict__, "events": events})
    for k, t in enumerate(grid):
        held_tau = torque(t, x[:nq], x[nq:nq + nv])
        if not ideal and k % per_sample == 0:
            try:
                reference = (schedule.sample(t) if schedule is not None
                             else measured_reference(x, reference[1] if reference else None))
            except ValueError as error:
                status, message = -1, f"t = {t:.3f} s: suspension reference failed: {error}"
                recorder.record(k, t, x[:nq], x[nq:nq + nv], held_tau, **_rig_row(susp, wires(x), x, nq, nv, nw,
                                                                                    ns4, ideal, None))
                break
        row = (_rig_row(susp, wires(x), x, nq, nv, nw, ns4, ideal, reference[0] if reference else None)
               if k % record_every == 0 else {})
        recorder.record(k, t, x[:nq], x[nq:nq + nv], held_tau, **row)
        if k == grid.size - 1:
            break
        x, failure = _advance(robot, rate, t, x, dt)
        if failure:
            status, message = -1, failure
            break
    result = recorder.result(status, message, robot)
    events = _rig_events(result, rig, susp, robot.gimbal_frames)
    return SimulationResult(**{**result.__dict__, "events": events})


def _ground_compiled(kernels: GroundKernels, tau: TorqueCallable | TorqueSeries, torque: TorqueCallable,
                     grid: np.ndarray, x: np.ndarray, dt: float, nominal: np.ndarray,
                     schedule: SuspensionSchedule | None, ideal: bool, recorder: _Recorder, susp: _SuspensionRig,
                     nq: int, nv: int, nw: int, ns4: int, per_sample: int,
                     numeric_reference: Callable[[np.ndarray, np.ndarray | None], tuple[np.ndarray, ...]]
                     ) -> tuple[int, str]:
    """:func:`simulate_ground`'s time loop on the compiled kernels; returns (status, message)."""
    from dynamics.compiled_rhs import IK_DIFFERENCE_STEP
    series = _series_on_grid(tau, grid, kernels.steps) if isinstance(tau, TorqueSeries) else None
    runner = (kernels.chunk if series is not None else kernels.step).workspace()
    runner.inputs[6][0] = nominal
    observer = kernels.observe.workspace()
    observer.inputs[1][0] = nominal
    lower = np.tile(np.concatenate([arm.params.lower for arm in susp.arms]) - LIMIT_TOLERANCE, 3)
    upper = np.tile(np.concatenate([arm.params.upper for arm in susp.arms]) + LIMIT_TOLERANCE, 3)
    reference: list[tuple[np.ndarray, ...]] = []

    def reachable(joints: np.ndarray) -> bool:
        """Within the IK's checks (a NaN, from a point inside the offset circle, fails both)."""
        return bool(((joints >= lower) & (joints <= upper)).all())

    def observe(x_now: np.ndarray) -> list[np.ndarray]:
        observer.inputs[0][0] = x_now
        return observer.run()

    def row(x_now: np.ndarray, held: np.ndarray | None) -> dict[str, np.ndarray]:
        ik, _, _, _, points, tension, length, inclination = observe(x_now)
        ideal_q = ik[0].copy() if reachable(np.tile(ik[0], 3)) else np.full(ns4, np.nan)
        q_s = ideal_q if ideal else x_now[nq + nv + 2 * nw:nq + nv + 2 * nw + ns4]
        return dict(suspension_q=q_s, suspension_ref=ideal_q if held is None else held,
                    following_error=q_s - ideal_q, wire_tension=tension[0], wire_length=length[0],
                    wire_inclination=inclination[0], suspension_xyz=points)

    def measured(x_now: np.ndarray, previous_rate: np.ndarray | None) -> tuple[np.ndarray, ...]:
        ik, ik_plus, ik_minus = (value[0].copy() for value in observe(x_now)[:3])
        if not reachable(np.concatenate([ik, ik_plus, ik_minus])):
            return numeric_reference(x_now, previous_rate)   # raises the IK's own error
        rate = (ik_plus - ik_minus) / (2 * IK_DIFFERENCE_STEP)
        r_ddot = np.zeros(ns4) if previous_rate is None else (rate - previous_rate) / susp.rig.sample_period_s
        return ik, rate, r_ddot

    def on_sample(k: int, x_now: np.ndarray, tau_k: np.ndarray) -> str | None:
        try:
            held = (schedule.sample(grid[k]) if schedule is not None
                    else measured(x_now, reference[-1][1] if reference else None))
        except ValueError as error:
            recorder.record(k, grid[k], x_now[:nq], x_now[nq:nq + nv], tau_k, **row(x_now, None))
            return f"t = {grid[k]:.3f} s: suspension reference failed: {error}"
        reference[:] = [held]
        for index, value in zip((3, 4, 5), held):
            runner.inputs[index][0] = value
        return None

    return _compiled_loop(runner, grid, x, dt, torque, series, nq, nv, recorder, per_sample,
                          None if ideal else on_sample,
                          lambda k, x_now: row(x_now, reference[-1][0] if reference else None))


def _rig_row(susp: _SuspensionRig, w: dict[str, np.ndarray], x: np.ndarray, nq: int, nv: int, nw: int,
             ns4: int, ideal: bool, reference: np.ndarray | None) -> dict[str, np.ndarray]:
    ideal_q = _safe_ik(susp, w["g"], ns4)
    q_s = ideal_q if ideal else x[nq + nv + 2 * nw:nq + nv + 2 * nw + ns4]
    return dict(suspension_q=q_s, suspension_ref=ideal_q if reference is None else reference,
                following_error=q_s - ideal_q, wire_tension=w["tension"], wire_length=w["geometry"].length_m,
                wire_inclination=w["geometry"].inclination_rad, suspension_xyz=w["s"])


def _safe_ik(susp: _SuspensionRig, gimbals_W: np.ndarray, ns4: int) -> np.ndarray:
    try:
        return susp.ik(gimbals_W)
    except ValueError:
        return np.full(ns4, np.nan)


def _rig_events(result: SimulationResult, rig: RigParams, susp: _SuspensionRig,
                wire_names: Sequence[str]) -> tuple[SimulationEvent, ...]:
    events: list[SimulationEvent] = []

    def add(kind: str, names: Sequence[str], mask: np.ndarray) -> None:
        for j, name in enumerate(names):
            hits = np.flatnonzero(mask[:, j])
            if hits.size:
                events.append(SimulationEvent(kind, name, float(result.t[hits[0]]), int(hits.size)))

    tension = result.wire_tension
    assert tension is not None and result.suspension_q is not None
    add("slack_wire", wire_names, tension < rig.wires.usable_min_N)
    add("tension_above_range", wire_names, tension > rig.wires.sensor_max_N)
    q_s = result.suspension_q
    add("suspension_joint_limit", susp.names, (q_s < susp.lower) | (q_s > susp.upper))
    return tuple(sorted(events, key=lambda e: e.time_s))
