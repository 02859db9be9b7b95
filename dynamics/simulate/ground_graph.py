"""The ground rig's right-hand side and observation as CasADi graphs (the compiled backend).

The formulas of :class:`dynamics.simulate.numeric.GroundRhs`, rebuilt with ``SX`` on
:class:`dynamics.symbolic.SymbolicModel` (ABA, RNEA, CRBA, generalised gravity, frame
positions and their Jacobians); the suspension servo (:class:`ServoLaw`, its reference
advanced by :func:`reference_at`), the wires' tension and tension loop
(:class:`dynamics.simulate.wire_modes.WireModes`) and the DD motors' law
(:class:`dynamics.simulate.motor_law.MotorLaw`) are the very functions the numeric backend
runs.  The rig's values (:class:`dynamics.simulate.rig_values.RigValues`) and the tension
set-points are inputs, not constants: a graph depends on the structure only (models,
frames, suspension geometry, gravity, the ideal or prescribed mode).
"""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca

from dynamics.robot import RobotModel
from dynamics.simulate.layout import StateLayout
from dynamics.simulate.motor_law import MotorLaw
from dynamics.simulate.ops import CASADI
from dynamics.simulate.rig_values import RigValues
from dynamics.simulate.suspension_servo import IK_DIFFERENCE_STEP_S, reference_at
from dynamics.suspension import SuspensionArm
from dynamics.symbolic import SymbolicModel, configuration_rate
from dynamics.symbolic.spatial import solve_symmetric

RATE_INPUTS = ("x", "drive", "since", "r", "r_dot", "r_ddot", "nominal", "rig")
"""Inputs of the rig's RHS: state, arm torques (or prescribed arm accelerations), time since
the rig sample (s), sampled suspension reference, tension set-points (nw,) N, rig values."""
OBSERVE_OUTPUTS = ("ik", "ik_plus", "ik_minus", "gimbal", "suspension", "tension", "length", "inclination",
                   "rig_force", "momentum", "kinetic_energy")
"""Outputs of the observation (:class:`dynamics.simulate.kernels.GroundKernels`)."""


def full_torque(robot: RobotModel, tau_arm: ca.SX) -> ca.SX:
    """Generalised vector (nv,) with ``tau_arm`` on the arm rows, zero elsewhere."""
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


def _acceleration(robot: RobotModel, gravity_twin: SymbolicModel, zero_g: SymbolicModel, q: ca.SX, v: ca.SX,
                  drive: ca.SX, force: ca.SX, prescribed: bool, motors: MotorLaw) -> ca.SX:
    """The robot's acceleration (nv,) on the rig (:class:`dynamics.simulate.numeric.RobotDynamics`),
    the DD motors applying ``motors``' torques for the commanded ``drive``; ``zero_g``: the twin in 0 g."""
    if prescribed:
        a = full_torque(robot, drive)
        if not robot.floating:
            return a
        base = -solve_symmetric(zero_g.crba()(q)[0:6, 0:6], zero_g.rnea()(q, v, a)[0:6])
        return ca.vertcat(base, a[6:])
    tau = motors.torque(drive, q[[int(i) for i in robot.arm_q_indices]], v[[int(i) for i in robot.arm_v_indices]],
                        CASADI)
    generalized = full_torque(robot, tau) + force
    if not robot.floating:
        return gravity_twin.aba()(q, v, generalized)
    arm_gravity = gravity_twin.gravity()(q)
    arm_v = {int(i) for i in robot.arm_v_indices}
    emulated = ca.vertcat(*[ca.SX(0) if i < 6 else
                            (generalized[i] - arm_gravity[i] if i in arm_v else generalized[i])
                            for i in range(robot.model.nv)])
    return zero_g.aba()(q, v, emulated)


def ground_functions(robot: RobotModel, gravity_m_s2: float, suspension_height_m: float,
                     arms: Sequence[SuspensionArm], ideal: bool, prescribed: bool,
                     tag: str) -> tuple[ca.Function, ca.Function]:
    """The rig's RHS (:data:`RATE_INPUTS`) -> ẋ and its observation (x, nominal, rig) ->
    :data:`OBSERVE_OUTPUTS` (:class:`dynamics.simulate.kernels.GroundKernels`).  The ideal rig
    ignores the references and the rig values but the DD motors' law."""
    layout = StateLayout(robot.model.nq, robot.model.nv, len(robot.gimbal_frames), 4 * len(arms), ideal)
    nv, nw, ns4 = layout.nv, layout.nw, layout.ns4
    x = ca.SX.sym("x", layout.size)
    drive = ca.SX.sym("drive", len(robot.arm_joint_names))
    since = ca.SX.sym("since")
    r, r_dot, r_ddot = (ca.SX.sym(name, ns4) for name in ("r", "r_dot", "r_ddot"))
    nominal = ca.SX.sym("nominal", nw)
    n_arm = len(robot.arm_joint_names)
    rig = ca.SX.sym("rig", RigValues.size(nw, ns4, n_arm))
    values = RigValues.of_vector(rig, nw, ns4, n_arm)
    _, _, modes, motors = values.complete()
    q, v = x[layout.q], x[layout.v]
    gravity_twin, zero_g = SymbolicModel(robot.with_gravity(gravity_m_s2)), SymbolicModel(robot.with_gravity(0.0))
    g_W, jac = _gimbal_kinematics(robot, gravity_twin, q, v)
    g_dot = [ca.mtimes(j, v) for j in jac]
    if ideal:
        s_W = [ca.vertcat(g[0], g[1], suspension_height_m) for g in g_W]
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
        tension = modes.tension(values.loops.sensor_bias_N, nominal, servo_states[0::2], CASADI)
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

    parts = [configuration_rate(robot.floating, q, v),
             _acceleration(robot, gravity_twin, zero_g, q, v, drive, force, prescribed, motors)]
    if not ideal:
        y_dot, w_dot = modes.rates(values.loops, servo_states[0::2], servo_states[1::2], ca.vertcat(*payouts),
                                   tanh=ca.tanh)
        parts += [value for k in range(nw) for value in (y_dot[k], w_dot[k])]
        inertia = ca.vertcat(*[ca.diag(SymbolicModel(arm.model).crba()(q_s[4 * i:4 * i + 4]))
                               for i, arm in enumerate(arms)])
        parts += [v_s, values.servo.acceleration_of(q_s, v_s, *reference_at((r, r_dot, r_ddot), since), inertia,
                                                    CASADI)]
    rate = ca.Function("ground_rate", [x, drive, since, r, r_dot, r_ddot, nominal, rig],
                       [ca.cse(ca.vertcat(*parts))], list(RATE_INPUTS), ["x_dot"])

    def ik(points: list[ca.SX]) -> ca.SX:
        return ca.vertcat(*[arm.inverse_kinematics_symbolic(points[2 * i][0:2], points[2 * i + 1][0:2])
                            for i, arm in enumerate(arms)])

    eps = IK_DIFFERENCE_STEP_S
    arm_rows = [int(i) for i in robot.arm_v_indices]
    outputs = [ik(g_W), ik([g + eps * gd for g, gd in zip(g_W, g_dot)]),
               ik([g - eps * gd for g, gd in zip(g_W, g_dot)]), ca.horzcat(*g_W), ca.horzcat(*s_W),
               tension, ca.vertcat(*lengths), ca.vertcat(*inclinations),
               (force - gravity_twin.gravity()(q))[arm_rows], zero_g.centroidal_momentum()(q, v),
               0.5 * ca.dot(v, ca.mtimes(zero_g.crba()(q), v))]
    observe = ca.Function(f"{tag}_observe", [x, nominal, rig], [ca.cse(o) for o in outputs],
                          ["x", "nominal", "rig"], list(OBSERVE_OUTPUTS))
    return rate, observe
