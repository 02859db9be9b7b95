"""Compiled RK4 kernels for :mod:`dynamics.simulate` (the ``backend="compiled"`` path).

The right-hand sides of :func:`dynamics.simulate.simulate_space` and
:func:`dynamics.simulate.simulate_ground` are rebuilt here with CasADi ``SX`` from
:class:`dynamics.symbolic.SymbolicModel` (ABA, generalised gravity, frame positions
and their Jacobians), the same formulas as the numeric Pinocchio path:

- state ``x = (q, v)`` in space; on the rig ``x = (q, v, tension-servo states (nw, 2)
  row by row, suspension q (4·ns), suspension v (4·ns))``, or ``(q, v)`` on the ideal rig;
- the free-flyer configuration rate ``ṗ = R v_lin``, ``q̇uat = ½ quat ⊗ ω``;
- the suspension servo's saturations with ``fmin``/``fmax`` in NumPy's ``clip`` order.

Around the RHS, an MX graph takes one classical RK4 step (inputs held over the
step: arm torque, suspension references ``r, ṙ, r̈``, nominal tensions), renormalises
the quaternion, and ``mapaccum`` repeats it over the steps of one chunk (one rig
sample of 10 ms on the ground).  Only forward evaluation is generated, no
derivatives (DESIGN.md §3): the C file holds the RHS once and calls it four times
a step, so gcc -O1 compiles it in about a second; :func:`dynamics.symbolic.compile_function`
caches the library by a hash of its source.  The library is then called through
``ctypes`` with preallocated buffers: a CasADi call from Python costs 20-50 µs,
more than a 10-step chunk of the space robot computes.

Kernels are kept per process, keyed by a fingerprint of the Pinocchio models
(joints, placements, inertias, frames) and the rig parameters, so a payload added to
a model in code gets its own kernel.  Each simulation gets its own buffers
(:class:`KernelCall`), the kernels themselves are immutable.
"""

from __future__ import annotations

import ctypes
import hashlib
import pathlib
from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np
import pinocchio as pin

from dynamics import codegen
from dynamics.codegen import compile_function
from dynamics.params import RigParams
from dynamics.robot import RobotModel
from dynamics.suspension import SuspensionArm
from dynamics.symbolic import SymbolicModel, configuration_rate

__all__ = ["CompiledKernel", "KernelCall", "GroundKernels", "SpaceKernels", "ground_kernels",
           "space_kernels", "SPACE_CHUNK_STEPS", "IK_DIFFERENCE_STEP"]

SPACE_CHUNK_STEPS = 10
"""RK4 steps per compiled call in space (one Python round trip per chunk)."""

IK_DIFFERENCE_STEP = 1e-6
"""Step (s) of the central difference of the suspension IK along the gimbal velocity,
as the rig's measured references (:func:`dynamics.simulate.simulate_ground`)."""

_OPT = "-O1"
_CASADI_INT = ctypes.c_longlong


class CompiledKernel:
    """A compiled CasADi function (dense inputs and outputs) callable through ctypes.

    ``fun`` is compiled with :func:`compile_function` (cached .so).  If the library
    cannot be opened with ctypes, calls go through ``casadi.external`` instead (slower,
    same numbers).  Raises ``RuntimeError`` when gcc is missing or fails.
    """

    def __init__(self, fun: ca.Function, cache_dir: pathlib.Path | None = None):
        for i in range(fun.n_in()):
            if not fun.sparsity_in(i).is_dense():
                raise ValueError(f"{fun.name()}: input {i} is not dense")
        self.name = fun.name()
        self.in_shapes = [(fun.size1_in(i), fun.size2_in(i)) for i in range(fun.n_in())]
        self.out_shapes = [(fun.size1_out(i), fun.size2_out(i)) for i in range(fun.n_out())]
        self.external = compile_function(fun, cache_dir=cache_dir, opt=_OPT)
        self.native = None
        self.work = (0, 0, 0, 0)
        path = codegen.compiled_library(fun, cache_dir, _OPT)
        try:
            library = ctypes.CDLL(str(path))
            native = getattr(library, self.name)
            work = getattr(library, f"{self.name}_work")
        except (OSError, AttributeError):
            return
        native.argtypes = [ctypes.c_void_p] * 4 + [ctypes.c_int]
        native.restype = ctypes.c_int
        sizes = [_CASADI_INT() for _ in range(4)]
        if work(*[ctypes.byref(s) for s in sizes]) != 0:
            return
        self.library, self.native = library, native
        self.work = tuple(int(s.value) for s in sizes)

    def workspace(self) -> KernelCall:
        """A per-caller set of buffers for this kernel."""
        return KernelCall(self)


class KernelCall:
    """Buffers of one caller of a :class:`CompiledKernel`.

    ``inputs[i]`` and ``outputs[i]`` are NumPy arrays stored transposed, shape
    (columns, rows) in C order, i.e. CasADi's column-major layout: a state
    trajectory output (nx, m) reads as ``outputs[0][j]``, the state after step j+1.
    Write the inputs in place, call :meth:`run`, read the outputs (overwritten by the
    next run).
    """

    def __init__(self, kernel: CompiledKernel):
        self.kernel = kernel
        self.inputs = [np.zeros((cols, rows)) for rows, cols in kernel.in_shapes]
        self.outputs = [np.zeros((cols, rows)) for rows, cols in kernel.out_shapes]
        if kernel.native is not None:
            n_arg, n_res, n_iw, n_w = kernel.work
            self._arg = (ctypes.c_void_p * max(n_arg, len(self.inputs)))()
            self._res = (ctypes.c_void_p * max(n_res, len(self.outputs)))()
            for i, array in enumerate(self.inputs):
                self._arg[i] = array.ctypes.data
            for i, array in enumerate(self.outputs):
                self._res[i] = array.ctypes.data
            self._iw = np.zeros(max(n_iw, 1), dtype=np.int64)
            self._w = np.zeros(max(n_w, 1))
            self._iw_ptr, self._w_ptr = self._iw.ctypes.data, self._w.ctypes.data

    def run(self) -> list[np.ndarray]:
        """Evaluate the kernel on :attr:`inputs`; returns :attr:`outputs`."""
        if self.kernel.native is not None:
            if self.kernel.native(self._arg, self._res, self._iw_ptr, self._w_ptr, 0) != 0:
                raise RuntimeError(f"compiled kernel {self.kernel.name} returned an error")
            return self.outputs
        values = self.kernel.external(*[array.T for array in self.inputs])
        values = values if isinstance(values, (list, tuple)) else [values]
        for array, value in zip(self.outputs, values):
            array[...] = np.asarray(ca.DM(value).full()).T
        return self.outputs


def _gravity_free(model: pin.Model) -> pin.Model:
    copy = model.copy()
    copy.gravity = pin.Motion.Zero()
    return copy


def _with_gravity(model: pin.Model, gravity_m_s2: float) -> pin.Model:
    copy = model.copy()
    copy.gravity = pin.Motion(np.array([0.0, 0.0, -gravity_m_s2]), np.zeros(3))
    return copy


def _full_torque(robot: RobotModel, tau_arm: ca.SX) -> ca.SX:
    entries = [ca.SX(0)] * robot.model.nv
    for k, index in enumerate(robot.arm_v_indices):
        entries[int(index)] = tau_arm[k]
    return ca.vertcat(*entries)


def _gimbal_kinematics(robot: RobotModel, twin: SymbolicModel, q: ca.SX, v: ca.SX
                       ) -> tuple[list[ca.SX], list[ca.SX]]:
    """Gimbal points (3,) in W and their linear Jacobians (3, nv) (LOCAL_WORLD_ALIGNED)."""
    rate_map = ca.jacobian(configuration_rate(robot.floating, q, v), v)
    points, jacobians = [], []
    for frame in robot.gimbal_frames:
        point = twin.frame_position(frame)(q)
        points.append(point)
        jacobians.append(ca.mtimes(ca.jacobian(point, q), rate_map))
    return points, jacobians


def _rk4_chunk(rate: ca.Function, floating: bool, steps: int, name: str) -> ca.Function:
    """MX function (x0, tau[n_tau, steps], dt, held...) -> states after each step (nx, steps)."""
    nx = rate.size1_in(0)
    x = ca.MX.sym("x", nx)
    tau = ca.MX.sym("tau", rate.size1_in(1))
    dt = ca.MX.sym("dt")
    held = [ca.MX.sym(rate.name_in(i), rate.size1_in(i)) for i in range(2, rate.n_in())]
    k1 = rate(x, tau, *held)
    k2 = rate(x + dt / 2 * k1, tau, *held)
    k3 = rate(x + dt / 2 * k2, tau, *held)
    k4 = rate(x + dt * k3, tau, *held)
    x_next = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    if floating:
        x_next = ca.vertcat(x_next[0:3], x_next[3:7] / ca.norm_2(x_next[3:7]), x_next[7:])
    step = ca.Function(f"{name}_step", [x, tau, dt, *held], [x_next])
    accumulated = step.mapaccum(f"{name}_acc", steps)
    x0 = ca.MX.sym("x0", nx)
    taus = ca.MX.sym("taus", rate.size1_in(1), steps)
    dt0 = ca.MX.sym("dt")
    held0 = [ca.MX.sym(h.name(), h.size1()) for h in held]
    states = accumulated(x0, taus, ca.repmat(dt0, 1, steps), *[ca.repmat(h, 1, steps) for h in held0])
    return ca.Function(f"{name}_{steps}", [x0, taus, dt0, *held0], [states],
                       ["x0", "tau", "dt", *[h.name() for h in held0]], ["x"])


# --------------------------------------------------------------------------
# Space.
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class SpaceKernels:
    """``chunk``: (x0 (nx,), tau (n_arm, SPACE_CHUNK_STEPS), dt) -> x (nx, SPACE_CHUNK_STEPS);
    ``step``: the same for one step."""

    chunk: CompiledKernel
    step: CompiledKernel
    steps: int


def _space_rate(robot: RobotModel) -> ca.Function:
    twin = SymbolicModel(_gravity_free(robot.model))
    nq, nv = robot.model.nq, robot.model.nv
    x = ca.SX.sym("x", nq + nv)
    tau = ca.SX.sym("tau", len(robot.arm_joint_names))
    q, v = x[:nq], x[nq:]
    acceleration = twin.aba()(q, v, _full_torque(robot, tau))
    return ca.Function("space_rate", [x, tau], [ca.cse(ca.vertcat(configuration_rate(robot.floating, q, v),
                                                                    acceleration))])


_KERNELS: dict[str, object] = {}


def space_kernels(robot: RobotModel, cache_dir: pathlib.Path | None = None) -> SpaceKernels:
    """Compiled RK4 kernels of :func:`dynamics.simulate.simulate_space` for ``robot``."""
    key = "space:" + _model_fingerprint(robot.model) + repr(tuple(robot.arm_v_indices)) + str(robot.floating)
    if key not in _KERNELS:
        rate = _space_rate(robot)
        tag = f"space_{_short(key)}"
        _KERNELS[key] = SpaceKernels(
            chunk=CompiledKernel(_rk4_chunk(rate, robot.floating, SPACE_CHUNK_STEPS, tag), cache_dir),
            step=CompiledKernel(_rk4_chunk(rate, robot.floating, 1, tag), cache_dir),
            steps=SPACE_CHUNK_STEPS)
    kernels = _KERNELS[key]
    assert isinstance(kernels, SpaceKernels)
    return kernels


# --------------------------------------------------------------------------
# Ground rig.
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class GroundKernels:
    """Compiled kernels of :func:`dynamics.simulate.simulate_ground`.

    - ``chunk``: (x0, tau (n_arm, steps), dt, r, r_dot, r_ddot (4·ns each), nominal (nw,))
      -> x (nx, steps); ``step``: the same for one step.  The ideal rig ignores the references.
    - ``observe``: x -> (ik, ik_plus, ik_minus (4·ns each), gimbal (3, nw), suspension point
      (3, nw) in W, m; tension (nw,) N, length (nw,) m, inclination (nw,) rad).
      ``ik`` is the suspension IK of the gimbals, ``ik_plus``/``ik_minus`` of the gimbals
      moved by ±IK_DIFFERENCE_STEP times their velocity; the tension is the nominal plus
      the servo state (the nominal on the ideal rig), given as input ``nominal``.
    """

    chunk: CompiledKernel
    step: CompiledKernel
    observe: CompiledKernel
    steps: int


def _ground_functions(robot: RobotModel, rig: RigParams, arms: Sequence[SuspensionArm], ideal: bool,
                      tag: str) -> tuple[ca.Function, ca.Function]:
    """The rig's RHS (x, tau, r, r_dot, r_ddot, nominal) -> ẋ and its observation function."""
    nq, nv, nw, ns4 = robot.model.nq, robot.model.nv, len(robot.gimbal_frames), 4 * len(arms)
    nx = nq + nv + (0 if ideal else 2 * nw + 2 * ns4)
    x = ca.SX.sym("x", nx)
    tau = ca.SX.sym("tau", len(robot.arm_joint_names))
    r, r_dot, r_ddot = (ca.SX.sym(name, ns4) for name in ("r", "r_dot", "r_ddot"))
    nominal = ca.SX.sym("nominal", nw)
    q, v = x[:nq], x[nq:nq + nv]
    gravity_twin = SymbolicModel(_with_gravity(robot.model, rig.gravity_m_s2))
    g_W, jac = _gimbal_kinematics(robot, gravity_twin, q, v)
    g_dot = [ca.mtimes(j, v) for j in jac]
    height = rig.suspension_height_m
    if ideal:
        s_W = [ca.vertcat(g[0], g[1], height) for g in g_W]
        s_dot = [ca.vertcat(gd[0], gd[1], 0.0) for gd in g_dot]
        tension = nominal
        servo_states = q_s = v_s = None
    else:
        servo_states = x[nq + nv:nq + nv + 2 * nw]
        q_s, v_s = x[nq + nv + 2 * nw:nq + nv + 2 * nw + ns4], x[nq + nv + 2 * nw + ns4:]
        s_W, s_dot = [], []
        for i, arm in enumerate(arms):
            arm_twin = SymbolicModel(arm.model)
            qi, vi = q_s[4 * i:4 * i + 4], v_s[4 * i:4 * i + 4]
            for frame in arm.frame_names:
                point = arm_twin.frame_position(frame)(qi)
                s_W.append(point)
                s_dot.append(ca.mtimes(ca.jacobian(point, qi), vi))
        tension = nominal + ca.vertcat(*[servo_states[2 * k] for k in range(nw)])
    units, lengths, inclinations, payouts = [], [], [], []
    force = ca.SX.zeros(nv)
    for k in range(nw):
        delta = s_W[k] - g_W[k]
        length = ca.norm_2(delta)
        unit = delta / length
        units.append(unit)
        lengths.append(length)
        inclinations.append(ca.atan2(ca.norm_2(unit[0:2]), unit[2]))
        payouts.append(ca.dot(unit, s_dot[k] - g_dot[k]))
        force = force + ca.mtimes(jac[k].T, ca.fmax(tension[k], 0.0) * unit)

    generalized = _full_torque(robot, tau) + force
    if robot.floating:
        free_twin = SymbolicModel(_gravity_free(robot.model))
        arm_gravity = gravity_twin.gravity()(q)
        arm_v = {int(i) for i in robot.arm_v_indices}
        emulated = ca.vertcat(*[ca.SX(0) if i < 6 else
                                (generalized[i] - arm_gravity[i] if i in arm_v else generalized[i])
                                for i in range(nv)])
        acceleration = free_twin.aba()(q, v, emulated)
    else:
        acceleration = gravity_twin.aba()(q, v, generalized)
    parts = [configuration_rate(robot.floating, q, v), acceleration]
    if not ideal:
        loop = rig.tension_loop
        omega, zeta = 2.0 * np.pi * loop.natural_frequency_hz, loop.damping_ratio
        for k in range(nw):
            y, w = servo_states[2 * k], servo_states[2 * k + 1]
            friction = ((1.0 - loop.friction_compensation) * loop.pulley_friction_N
                        * ca.tanh(payouts[k] / loop.friction_velocity_m_s))
            y_dot = w + omega**2 * loop.effective_mass_kg * payouts[k]
            parts += [y_dot, -2.0 * zeta * omega * y_dot - omega**2 * y + omega**2 * friction]
        parts += [v_s, _servo_acceleration(rig, arms, q_s, v_s, r, r_dot, r_ddot)]
    rate = ca.Function("ground_rate", [x, tau, r, r_dot, r_ddot, nominal], [ca.cse(ca.vertcat(*parts))],
                       ["x", "tau", "r", "r_dot", "r_ddot", "nominal"], ["x_dot"])

    def ik(points: list[ca.SX]) -> ca.SX:
        return ca.vertcat(*[arm.inverse_kinematics_symbolic(points[2 * i][0:2], points[2 * i + 1][0:2])
                            for i, arm in enumerate(arms)])

    eps = IK_DIFFERENCE_STEP
    outputs = [ik(g_W), ik([g + eps * gd for g, gd in zip(g_W, g_dot)]),
               ik([g - eps * gd for g, gd in zip(g_W, g_dot)]), ca.horzcat(*g_W), ca.horzcat(*s_W),
               tension, ca.vertcat(*lengths), ca.vertcat(*inclinations)]
    observe = ca.Function(f"{tag}_observe", [x, nominal], [ca.cse(o) for o in outputs],
                          ["x", "nominal"], ["ik", "ik_plus", "ik_minus", "gimbal", "suspension", "tension",
                                             "length", "inclination"])
    return rate, observe


def _servo_acceleration(rig: RigParams, arms: Sequence[SuspensionArm], q_s: ca.SX, v_s: ca.SX, r: ca.SX,
                        r_dot: ca.SX, r_ddot: ca.SX) -> ca.SX:
    """As ``_SuspensionRig.servo_acceleration`` in :mod:`dynamics.simulate`."""
    p = rig.suspension_arm
    n = len(arms)
    omega = 2.0 * np.pi * np.tile(p.servo_bandwidth_hz, n)
    kp, kd = omega**2, 2.0 * p.servo_damping_ratio * omega
    speed = np.tile(p.speed_limits, n)
    accel = np.tile(p.acceleration_limits, n)
    force = np.tile(p.force_limits, n)
    command = r_ddot + kd * (r_dot - v_s) + kp * (r - q_s)
    inertia = ca.vertcat(*[ca.diag(SymbolicModel(arm.model).crba()(q_s[4 * i:4 * i + 4]))
                           for i, arm in enumerate(arms)])
    bound = ca.fmin(accel, force / inertia)
    command = ca.fmin(ca.fmax(command, -bound), bound)
    speed_time = 0.1 * rig.sample_period_s
    return ca.fmin(ca.fmax(command, (-speed - v_s) / speed_time), (speed - v_s) / speed_time)


def ground_kernels(robot: RobotModel, rig: RigParams, arms: Sequence[SuspensionArm], ideal: bool, steps: int,
                   cache_dir: pathlib.Path | None = None) -> GroundKernels:
    """Compiled kernels of :func:`dynamics.simulate.simulate_ground`; ``steps`` RK4 steps a chunk."""
    key = ("ground:" + _model_fingerprint(robot.model) + repr((robot.gimbal_frames, tuple(robot.arm_v_indices),
                                                              robot.floating, rig, ideal, steps))
           + "".join(_model_fingerprint(arm.model) + repr((arm.params, arm.mount, arm.name)) for arm in arms))
    if key not in _KERNELS:
        tag = f"ground_{_short(key)}"
        rate, observe = _ground_functions(robot, rig, arms, ideal, tag)
        _KERNELS[key] = GroundKernels(
            chunk=CompiledKernel(_rk4_chunk(rate, robot.floating, steps, tag), cache_dir),
            step=CompiledKernel(_rk4_chunk(rate, robot.floating, 1, tag), cache_dir),
            observe=CompiledKernel(observe, cache_dir),
            steps=steps)
    kernels = _KERNELS[key]
    assert isinstance(kernels, GroundKernels)
    return kernels


# --------------------------------------------------------------------------
# Fingerprints.
# --------------------------------------------------------------------------


def _model_fingerprint(model: pin.Model) -> str:
    """Digest of what the dynamics depend on: joints, parents, placements, inertias, frames, gravity."""
    digest = hashlib.sha256()
    for i in range(model.njoints):
        digest.update(f"{model.joints[i].shortname()}|{model.parents[i]}|{model.joints[i].idx_q}|"
                      f"{model.joints[i].idx_v}|".encode())
        if i > 0:
            digest.update(np.asarray(model.jointPlacements[i].homogeneous, dtype=float).tobytes())
            inertia = model.inertias[i]
            digest.update(np.concatenate([[inertia.mass], np.asarray(inertia.lever),
                                          np.asarray(inertia.inertia).ravel()]).tobytes())
            joint = model.joints[i]
            if "Unaligned" in joint.shortname():
                digest.update(np.asarray(joint.extract().axis, dtype=float).tobytes())
    for frame in model.frames:
        digest.update(f"{frame.name}|{frame.parentJoint}|".encode())
        digest.update(np.asarray(frame.placement.homogeneous, dtype=float).tobytes())
    digest.update(np.asarray(model.gravity.vector, dtype=float).tobytes())
    return digest.hexdigest()


def _short(key: str) -> str:
    return hashlib.sha256(key.encode()).hexdigest()[:10]
