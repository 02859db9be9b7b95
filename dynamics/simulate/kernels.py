"""The ``"compiled"`` backend's kernels: the simulator's RK4 steps as CasADi graphs compiled to C.

The right-hand sides of :func:`dynamics.simulate.simulate_space` and
:func:`dynamics.simulate.simulate_ground` are rebuilt here with CasADi ``SX`` from
:class:`dynamics.symbolic.SymbolicModel` (ABA, generalised gravity, frame positions and
their Jacobians), the same formulas as :mod:`dynamics.simulate.numeric`; the RK4 step
(:func:`dynamics.simulate.integrator.rk4_step`), the suspension servo
(:class:`dynamics.simulate.suspension_servo.ServoLaw`) and the tension loop
(:func:`dynamics.wires.tension_loop_rates`) are the very functions the numeric backend
runs.  State layouts: :class:`dynamics.simulate.layout.StateLayout`.

Around the RHS, an MX graph takes one RK4 step (inputs held over the step: arm torque,
suspension references ``r, ṙ, r̈``, nominal tensions), and ``mapaccum`` repeats it over
the steps of one chunk (one rig sample of 10 ms on the ground).  Only forward evaluation
is generated, no derivatives (DESIGN.md §3): the C file holds the RHS once and calls it
four times a step, so gcc -O1 compiles it in about a second; :mod:`dynamics.codegen`
caches the library by a hash of its source and ``casadi.external`` loads it.

Kernels are kept per process, keyed by a fingerprint of the Pinocchio models (joints,
placements, inertias, frames) and the rig parameters, so a payload added to a model in
code gets its own kernel.  The kernels are immutable; each simulation binds its own
buffers (:class:`dynamics.simulate.compiled_loop.KernelCall`).
"""

from __future__ import annotations

import hashlib
import pathlib
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TypeVar

import casadi as ca
import numpy as np
import pinocchio as pin

from dynamics.codegen import compile_function
from dynamics.errors import UnsupportedJointError
from dynamics.params import RigParams
from dynamics.robot import RobotModel
from dynamics.simulate.integrator import rk4_step
from dynamics.simulate.layout import StateLayout
from dynamics.simulate.numeric import IK_DIFFERENCE_STEP_S
from dynamics.simulate.ops import CASADI
from dynamics.simulate.suspension_servo import ServoLaw
from dynamics.suspension import SuspensionArm
from dynamics.symbolic import SymbolicModel, configuration_rate
from dynamics.wires import tension_loop_rates

SPACE_CHUNK_STEPS = 10
"""RK4 steps per compiled call in space (one Python round trip per chunk)."""

_OPT = "-O1"


@dataclass(frozen=True)
class SpaceKernels:
    """``chunk``: (x0 (nx,), tau (n_arm, steps), dt) -> x (nx, steps), the states after each
    step; ``step``: the same for one step.  Compiled, loaded with ``casadi.external``."""

    chunk: ca.Function
    step: ca.Function
    steps: int


@dataclass(frozen=True)
class GroundKernels:
    """Compiled kernels of :func:`dynamics.simulate.simulate_ground`.

    - ``chunk``: (x0, tau (n_arm, steps), dt, r, r_dot, r_ddot (4·ns each), nominal (nw,))
      -> x (nx, steps); ``step``: the same for one step.  The ideal rig ignores the references.
    - ``observe``: (x, nominal) -> (ik, ik_plus, ik_minus (4·ns each), gimbal (3, nw),
      suspension point (3, nw) in W, m; tension (nw,) N, length (nw,) m, inclination (nw,) rad).
      ``ik`` is the suspension IK of the gimbals, ``ik_plus``/``ik_minus`` of the gimbals
      moved by ±IK_DIFFERENCE_STEP_S times their velocity; the tension is the nominal plus
      the servo state (the nominal on the ideal rig).
    """

    chunk: ca.Function
    step: ca.Function
    observe: ca.Function
    steps: int


Kernels = TypeVar("Kernels", SpaceKernels, GroundKernels)


def available(build: Callable[[], Kernels]) -> Kernels | None:
    """The kernels ``build`` returns, or None (with a RuntimeWarning) where they cannot be
    built: no gcc, a failed compile or load, a joint the CasADi twin cannot express."""
    try:
        return build()
    except (RuntimeError, UnsupportedJointError, OSError) as error:
        warnings.warn(f"compiled simulation backend unavailable, running backend='numeric': {error}",
                      RuntimeWarning, stacklevel=3)
        return None


def _compiled(fun: ca.Function, cache_dir: pathlib.Path | None) -> ca.Function:
    """``fun`` compiled to a cached library and loaded; its inputs must be dense (buffers)."""
    for i in range(fun.n_in()):
        if not fun.sparsity_in(i).is_dense():
            raise ValueError(f"{fun.name()}: input {i} is not dense")
    return compile_function(fun, cache_dir=cache_dir, opt=_OPT)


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
    x = ca.MX.sym("x", rate.size1_in(0))
    tau = ca.MX.sym("tau", rate.size1_in(1))
    dt = ca.MX.sym("dt")
    held = [ca.MX.sym(rate.name_in(i), rate.size1_in(i)) for i in range(2, rate.n_in())]
    x_next = rk4_step(lambda state: rate(state, tau, *held), x, dt, floating, CASADI)
    step = ca.Function(f"{name}_step", [x, tau, dt, *held], [x_next])
    accumulated = step.mapaccum(f"{name}_acc", steps)
    x0 = ca.MX.sym("x0", rate.size1_in(0))
    taus = ca.MX.sym("taus", rate.size1_in(1), steps)
    dt0 = ca.MX.sym("dt")
    held0 = [ca.MX.sym(h.name(), h.size1()) for h in held]
    states = accumulated(x0, taus, ca.repmat(dt0, 1, steps), *[ca.repmat(h, 1, steps) for h in held0])
    return ca.Function(f"{name}_{steps}", [x0, taus, dt0, *held0], [states],
                       ["x0", "tau", "dt", *[h.name() for h in held0]], ["x"])


def _space_rate(robot: RobotModel) -> ca.Function:
    twin = SymbolicModel(robot.with_gravity(0.0))
    layout = StateLayout(robot.model.nq, robot.model.nv)
    x = ca.SX.sym("x", layout.size)
    tau = ca.SX.sym("tau", len(robot.arm_joint_names))
    q, v = x[layout.q], x[layout.v]
    acceleration = twin.aba()(q, v, _full_torque(robot, tau))
    return ca.Function("space_rate", [x, tau], [ca.cse(ca.vertcat(configuration_rate(robot.floating, q, v),
                                                                    acceleration))])


_KERNELS: dict[str, SpaceKernels | GroundKernels] = {}


def space_kernels(robot: RobotModel, cache_dir: pathlib.Path | None = None) -> SpaceKernels:
    """Compiled RK4 kernels of :func:`dynamics.simulate.simulate_space` for ``robot``;
    raises :class:`dynamics.errors.CompileError` where gcc is missing or fails."""
    key = "space:" + _model_fingerprint(robot.model) + repr(tuple(robot.arm_v_indices)) + str(robot.floating)
    kernels = _KERNELS.get(key)
    if not isinstance(kernels, SpaceKernels):
        rate = _space_rate(robot)
        tag = f"space_{_short(key)}"
        kernels = SpaceKernels(chunk=_compiled(_rk4_chunk(rate, robot.floating, SPACE_CHUNK_STEPS, tag), cache_dir),
                               step=_compiled(_rk4_chunk(rate, robot.floating, 1, tag), cache_dir),
                               steps=SPACE_CHUNK_STEPS)
        _KERNELS[key] = kernels
    return kernels


def ground_kernels(robot: RobotModel, rig: RigParams, arms: Sequence[SuspensionArm], ideal: bool, steps: int,
                   cache_dir: pathlib.Path | None = None) -> GroundKernels:
    """Compiled kernels of :func:`dynamics.simulate.simulate_ground`, ``steps`` RK4 steps a
    chunk; raises :class:`dynamics.errors.CompileError` where gcc is missing or fails."""
    key = ("ground:" + _model_fingerprint(robot.model) + repr((robot.gimbal_frames, tuple(robot.arm_v_indices),
                                                              robot.floating, rig, ideal, steps))
           + "".join(_model_fingerprint(arm.model) + repr((arm.params, arm.mount, arm.name)) for arm in arms))
    kernels = _KERNELS.get(key)
    if not isinstance(kernels, GroundKernels):
        tag = f"ground_{_short(key)}"
        rate, observe = _ground_functions(robot, rig, arms, ideal, tag)
        kernels = GroundKernels(chunk=_compiled(_rk4_chunk(rate, robot.floating, steps, tag), cache_dir),
                                step=_compiled(_rk4_chunk(rate, robot.floating, 1, tag), cache_dir),
                                observe=_compiled(observe, cache_dir), steps=steps)
        _KERNELS[key] = kernels
    return kernels


def _ground_functions(robot: RobotModel, rig: RigParams, arms: Sequence[SuspensionArm], ideal: bool,
                      tag: str) -> tuple[ca.Function, ca.Function]:
    """The rig's RHS (x, tau, r, r_dot, r_ddot, nominal) -> ẋ and its observation function."""
    layout = StateLayout(robot.model.nq, robot.model.nv, len(robot.gimbal_frames), 4 * len(arms), ideal)
    nv, nw, ns4 = layout.nv, layout.nw, layout.ns4
    x = ca.SX.sym("x", layout.size)
    tau = ca.SX.sym("tau", len(robot.arm_joint_names))
    r, r_dot, r_ddot = (ca.SX.sym(name, ns4) for name in ("r", "r_dot", "r_ddot"))
    nominal = ca.SX.sym("nominal", nw)
    q, v = x[layout.q], x[layout.v]
    gravity_twin = SymbolicModel(robot.with_gravity(rig.gravity_m_s2))
    g_W, jac = _gimbal_kinematics(robot, gravity_twin, q, v)
    g_dot = [ca.mtimes(j, v) for j in jac]
    if ideal:
        s_W = [ca.vertcat(g[0], g[1], rig.suspension_height_m) for g in g_W]
        s_dot = [ca.vertcat(gd[0], gd[1], 0.0) for gd in g_dot]
        tension = nominal
    else:
        servo_states, q_s, v_s = x[layout.servo], x[layout.q_s], x[layout.v_s]
        s_W, s_dot = [], []
        for i, arm in enumerate(arms):
            arm_twin = SymbolicModel(arm.model)
            qi, vi = q_s[4 * i:4 * i + 4], v_s[4 * i:4 * i + 4]
            for frame in arm.frame_names:
                point = arm_twin.frame_position(frame)(qi)
                s_W.append(point)
                s_dot.append(ca.mtimes(ca.jacobian(point, qi), vi))
        tension = nominal + ca.vertcat(*[servo_states[2 * k] for k in range(nw)])
    lengths, inclinations, payouts = [], [], []
    force = ca.SX.zeros(nv)
    for k in range(nw):
        delta = s_W[k] - g_W[k]
        length = ca.norm_2(delta)
        unit = delta / length
        lengths.append(length)
        inclinations.append(ca.atan2(ca.norm_2(unit[0:2]), unit[2]))
        payouts.append(ca.dot(unit, s_dot[k] - g_dot[k]))
        force = force + ca.mtimes(jac[k].T, ca.fmax(tension[k], 0.0) * unit)

    generalized = _full_torque(robot, tau) + force
    if robot.floating:
        arm_gravity = gravity_twin.gravity()(q)
        arm_v = {int(i) for i in robot.arm_v_indices}
        emulated = ca.vertcat(*[ca.SX(0) if i < 6 else
                                (generalized[i] - arm_gravity[i] if i in arm_v else generalized[i])
                                for i in range(nv)])
        acceleration = SymbolicModel(robot.with_gravity(0.0)).aba()(q, v, emulated)
    else:
        acceleration = gravity_twin.aba()(q, v, generalized)
    parts = [configuration_rate(robot.floating, q, v), acceleration]
    if not ideal:
        for k in range(nw):
            parts += tension_loop_rates(rig.tension_loop, servo_states[2 * k], servo_states[2 * k + 1], payouts[k],
                                        tanh=ca.tanh)
        inertia = ca.vertcat(*[ca.diag(SymbolicModel(arm.model).crba()(q_s[4 * i:4 * i + 4]))
                               for i, arm in enumerate(arms)])
        parts += [v_s, ServoLaw.of_rig(rig, len(arms)).acceleration_of(q_s, v_s, r, r_dot, r_ddot, inertia, CASADI)]
    rate = ca.Function("ground_rate", [x, tau, r, r_dot, r_ddot, nominal], [ca.cse(ca.vertcat(*parts))],
                       ["x", "tau", "r", "r_dot", "r_ddot", "nominal"], ["x_dot"])

    def ik(points: list[ca.SX]) -> ca.SX:
        return ca.vertcat(*[arm.inverse_kinematics_symbolic(points[2 * i][0:2], points[2 * i + 1][0:2])
                            for i, arm in enumerate(arms)])

    eps = IK_DIFFERENCE_STEP_S
    outputs = [ik(g_W), ik([g + eps * gd for g, gd in zip(g_W, g_dot)]),
               ik([g - eps * gd for g, gd in zip(g_W, g_dot)]), ca.horzcat(*g_W), ca.horzcat(*s_W),
               tension, ca.vertcat(*lengths), ca.vertcat(*inclinations)]
    observe = ca.Function(f"{tag}_observe", [x, nominal], [ca.cse(o) for o in outputs],
                          ["x", "nominal"], ["ik", "ik_plus", "ik_minus", "gimbal", "suspension", "tension",
                                             "length", "inclination"])
    return rate, observe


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
