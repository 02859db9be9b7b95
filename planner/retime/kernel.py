"""The path kernel: everything the retimer needs along a path, as one compiled CasADi function
of ``(q, v_arm, a_arm)`` in 0 g, evaluated for many samples at once; with a warm kernel cache
loaded by its recipe (:func:`planner.compiled.recipe_functions`) without building its graph."""

from __future__ import annotations

import casadi as ca
import numpy as np

from dynamics.rig_symbolic import rig_kinematics, zero_momentum_dynamics
from dynamics.symbolic import SymbolicModel
from planner.compiled import recipe_functions
from planner.setup import Setup

KERNEL_OUTPUTS = ("tau", "v_base", "g", "g_dot", "g_ddot", "sigma", "sigma_dot", "sigma_ddot", "force")
"""The kernel's outputs, in order (see :class:`PathKernel`)."""
_MODULES = ("planner.retime.kernel", "planner.compiled", "dynamics.rig_symbolic", "dynamics.symbolic",
            "dynamics.suspension")
"""The modules the kernel's graphs are built by (their source enters the recipe's key)."""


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
        robot = setup.robot
        parts: list[object] = [robot.with_gravity(0.0).saveToString(), robot.arm_q_indices.tolist(),
                               robot.arm_v_indices.tolist(), robot.gimbal_frames, robot.floating, repr(setup.arms)]
        functions = recipe_functions("retime_path_kernel", parts, _MODULES, lambda: self._build(setup))
        self.function, self.base_rate_function = functions["retime_path_kernel"], functions["retime_base_rate"]
        self.nq, self.n_arm, self.floating = robot.model.nq, len(robot.arm_joint_names), robot.floating
        self.n_wires = len(robot.gimbal_frames)

    @staticmethod
    def _build(setup: Setup) -> list[ca.Function]:
        robot, arms = setup.robot, setup.arms
        model0 = robot.with_gravity(0.0)
        sym = SymbolicModel(model0)
        n = len(robot.arm_joint_names)
        q, v_arm, a_arm = ca.SX.sym("q", model0.nq), ca.SX.sym("v", n), ca.SX.sym("a", n)
        v_base, v, a, tau, qdot = zero_momentum_dynamics(sym, robot, q, v_arm, a_arm)
        g, g_dot, g_ddot, sigma, sigma_dot, sigma_ddot, force = rig_kinematics(sym, robot, arms, q, v_arm, a_arm,
                                                                               qdot)
        outputs = [tau, v_base, ca.vec(g), ca.vec(g_dot), ca.vec(g_ddot), sigma, sigma_dot, sigma_ddot, force]
        mass_arm = ca.SX.sym("q", model0.nq)
        if robot.floating:
            m = sym.crba()(mass_arm)
            rate = -ca.solve(m[:6, :6], m[:6, 6:] @ v_arm)
        else:
            rate = ca.SX(0, 1)
        return [ca.Function("retime_path_kernel", [q, v_arm, a_arm], outputs, ["q", "v_arm", "a_arm"],
                            list(KERNEL_OUTPUTS)),
                ca.Function("retime_base_rate", [mass_arm, v_arm], [rate])]

    def evaluate(self, q: np.ndarray, v_arm: np.ndarray, a_arm: np.ndarray) -> dict[str, np.ndarray]:
        """Outputs for K samples: q (K, nq), v_arm, a_arm (K, n) -> name: (K, ...); g, g_dot,
        g_ddot shaped (K, nw, 3)."""
        k = q.shape[0]
        values = self.function.map(k)(q.T, v_arm.T, a_arm.T)
        out: dict[str, np.ndarray] = {name: np.asarray(value).T.reshape(k, -1)
                                      for name, value in zip(KERNEL_OUTPUTS, values)}
        for name in ("g", "g_dot", "g_ddot"):
            out[name] = out[name].reshape(k, self.n_wires, 3)
        return out

    def base_rate(self, q: np.ndarray, v_arm: np.ndarray) -> np.ndarray:
        """Zero-momentum base velocity (K, 6) (local frame) for arm rates (K, n) at q (K, nq)."""
        return np.asarray(self.base_rate_function.map(q.shape[0])(q.T, v_arm.T)).T.reshape(q.shape[0], -1)
