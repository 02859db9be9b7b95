"""Compiled functions that sample a plan and its rig schedule on a fine grid, all samples at once.

A plan is sampled on the 1 ms grid several times a run (rig schedule, verification, run
folder): thousands of samples, each with the 0 g inverse dynamics of zero momentum, the
gimbal kinematics and the suspension arms' inverse dynamics.  Pinocchio called sample by
sample from Python took ~0.6 s a sampling and ~1.7 s a rig schedule on ``dual-arm-reach``;
these CasADi functions of the symbolic twin, compiled once (:func:`planner.compiled.compiled`)
and evaluated with ``map`` over every sample, take milliseconds.  They agree with Pinocchio to
round-off (tests/test_planner.py compares them).

- :class:`MotionKernel` (one robot): ``sample(q_start, base_step, v_arm, a_arm) -> q, v, a, tau``:
  the configuration ``q_start`` with its free-flyer moved by ``base_step`` (6, LOCAL frame, as
  ``pinocchio.integrate``), the full velocity and acceleration of zero momentum and the arm
  torques; ``gimbals(q, v) -> g, g_dot``: the gimbal positions in W (3·nw, wire by wire, m)
  and their velocities (m/s).
- :class:`SuspensionKernel` (one suspension arm): ``efforts(s, s_dot, s_ddot, pulls) -> force``,
  the actuator efforts with the wire pulls (2 × 3 N in W at its suspension points), as
  :meth:`dynamics.suspension.SuspensionArm.inverse_dynamics`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

import casadi as ca
import numpy as np

from dynamics.rig_symbolic import zero_momentum_dynamics
from dynamics.robot import RobotModel
from dynamics.simulate.compiled_loop import KernelCall
from dynamics.suspension import SuspensionArm
from dynamics.symbolic import SymbolicModel, configuration_rate
from planner.compiled import recipe_functions

__all__ = ["MotionKernel", "SuspensionKernel", "motion_kernel", "suspension_kernel"]

_MEMO_SIZE = 8
K = TypeVar("K")
_MOTION: dict[int, tuple[Any, MotionKernel]] = {}
_SUSPENSION: dict[int, tuple[Any, SuspensionKernel]] = {}


_MODULES = ("planner.motion_kernels", "planner.compiled", "dynamics.rig_symbolic", "dynamics.symbolic")
"""The modules the functions' graphs are built by (their source enters the recipes' keys)."""


class _Batched:
    """A function of one sample evaluated for K samples at once: ``map``ped and called through
    CasADi's buffers (:class:`~dynamics.simulate.compiled_loop.KernelCall`; a plain call and
    the conversion of its outputs took 5x longer for 4001 samples)."""

    def __init__(self, fun: ca.Function):
        self.fun = fun
        self._calls: dict[int, KernelCall] = {}

    def __call__(self, *inputs: np.ndarray) -> list[np.ndarray]:
        """The outputs (K, rows) for the inputs (K, rows); a matrix input (r, c) is given (K·c, r)."""
        count = inputs[0].shape[0]
        call = self._calls.get(count)
        if call is None:
            if len(self._calls) >= _MEMO_SIZE:
                self._calls.pop(next(iter(self._calls)))
            call = self._calls[count] = KernelCall(self.fun.map(count))
        for buffer, value in zip(call.inputs, inputs):
            buffer[...] = value
        return [output.copy() for output in call.run()]


class MotionKernel:
    """The 0 g motion and the gimbals of ``robot`` along many samples (see the module docstring)."""

    def __init__(self, robot: RobotModel):
        self.robot = robot
        parts: list[object] = [robot.with_gravity(0.0).saveToString(), robot.arm_q_indices.tolist(),
                               robot.arm_v_indices.tolist(), robot.gimbal_frames, robot.floating]
        functions = recipe_functions("sample_motion", parts, _MODULES, lambda: self._build(robot))
        self._sample = _Batched(functions["sample_motion"])
        self._gimbals = _Batched(functions["sample_gimbals"])
        self.n_wires = len(robot.gimbal_frames)

    @staticmethod
    def _build(robot: RobotModel) -> list[ca.Function]:
        sym = SymbolicModel(robot.with_gravity(0.0))
        nq, nv, n = robot.model.nq, robot.model.nv, len(robot.arm_joint_names)
        q_start, base_step = ca.SX.sym("q_start", nq), ca.SX.sym("base_step", 6)
        v_arm, a_arm = ca.SX.sym("v_arm", n), ca.SX.sym("a_arm", n)
        q = sym.integrate()(q_start, ca.vertcat(base_step, ca.SX.zeros(n))) if robot.floating else q_start
        motion = zero_momentum_dynamics(sym, robot, q, v_arm, a_arm)
        inputs = [q_start, base_step, v_arm, a_arm] if robot.floating else [q_start, v_arm, a_arm]
        qg, vg = ca.SX.sym("q", nq), ca.SX.sym("v", nv)
        positions = ca.vertcat(*[sym.frame_position(frame)(qg) for frame in robot.gimbal_frames])
        rates = ca.jtimes(positions, qg, configuration_rate(robot.floating, qg, vg))
        return [ca.Function("sample_motion", inputs, [q, motion.v, motion.a, motion.tau]),
                ca.Function("sample_gimbals", [qg, vg], [positions, rates])]

    def sample(self, q_start: np.ndarray, base_step: np.ndarray, v_arm: np.ndarray, a_arm: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """q (K, nq), v, a (K, nv), tau (K, n) for K samples of ``q_start`` (K, nq), ``base_step``
        (K, 6; ignored for a fixed base), ``v_arm`` and ``a_arm`` (K, n)."""
        inputs = [q_start, base_step, v_arm, a_arm] if self.robot.floating else [q_start, v_arm, a_arm]
        q, v, a, tau = self._sample(*inputs)
        return q, v, a, tau

    def gimbals(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Gimbal positions (K, nw, 3) in W, m, and velocities (K, nw, 3), m/s, at q (K, nq), v (K, nv)."""
        positions, rates = self._gimbals(q, v)
        shape = (q.shape[0], self.n_wires, 3)
        return positions.reshape(shape), rates.reshape(shape)


class SuspensionKernel:
    """A suspension arm's inverse dynamics with its wire pulls, along many samples."""

    def __init__(self, arm: SuspensionArm):
        parts: list[object] = [arm.model.saveToString(), arm.frame_names]
        self._efforts = _Batched(recipe_functions("suspension_efforts", parts, _MODULES, lambda: [self._build(arm)])[
            "suspension_efforts"])

    @staticmethod
    def _build(arm: SuspensionArm) -> ca.Function:
        model = arm.model
        sym = SymbolicModel(model)
        s, s_dot, s_ddot = (ca.SX.sym(name, model.nv) for name in ("s", "s_dot", "s_ddot"))
        pulls = ca.SX.sym("pulls", 3, 2)
        fext = ca.SX.zeros(6, model.njoints - 1)
        for k, frame_name in enumerate(arm.frame_names):
            frame = model.frames[model.getFrameId(frame_name)]
            rotation_world_frame, _ = sym.frame_placement(frame_name)(s)
            rotation_world_joint = rotation_world_frame @ ca.DM(frame.placement.rotation).T
            force_local = rotation_world_joint.T @ pulls[:, k]
            moment_local = ca.cross(ca.DM(frame.placement.translation), force_local)
            fext[:, frame.parentJoint - 1] += ca.vertcat(force_local, moment_local)
        return ca.Function("suspension_efforts", [s, s_dot, s_ddot, pulls], [sym.rnea_fext()(s, s_dot, s_ddot, fext)])

    def efforts(self, s: np.ndarray, s_dot: np.ndarray, s_ddot: np.ndarray, pulls_W: np.ndarray) -> np.ndarray:
        """Actuator efforts (K, 4), N·m|N, for joints, rates, accelerations (K, 4) and the wire
        pulls ``pulls_W`` (K, 2, 3), N in W, at suspension points 1 and 2."""
        pulls = np.asarray(pulls_W, dtype=float).reshape(2 * s.shape[0], 3)      # (3, 2) a sample, transposed
        return self._efforts(s, s_dot, s_ddot, pulls)[0]


def _memoised(memo: dict[int, tuple[Any, K]], owner: object, build: Callable[[], K]) -> K:
    """The kernel of ``owner`` (keyed by identity, the owner kept alive with it), built once;
    the oldest of _MEMO_SIZE is dropped."""
    held = memo.get(id(owner))
    if held is None or held[0] is not owner:
        if len(memo) >= _MEMO_SIZE:
            memo.pop(next(iter(memo)))
        held = memo[id(owner)] = (owner, build())
    return held[1]


def motion_kernel(robot: RobotModel) -> MotionKernel:
    """The :class:`MotionKernel` of ``robot``, built once per robot object in a process."""
    return _memoised(_MOTION, robot, lambda: MotionKernel(robot))


def suspension_kernel(arm: SuspensionArm) -> SuspensionKernel:
    """The :class:`SuspensionKernel` of ``arm``, built once per arm object in a process."""
    return _memoised(_SUSPENSION, arm, lambda: SuspensionKernel(arm))

