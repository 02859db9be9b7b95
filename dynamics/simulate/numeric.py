"""The ``"numeric"`` backend's right-hand sides: Pinocchio (``aba``, ``crba``, frame Jacobians).

- :class:`RobotDynamics`: the robot's accelerations in 0 g, on the rig and along a
  prescribed arm motion, its configuration rate, centroidal momentum and kinetic energy.
- :class:`SuspensionRig`: the suspension arms, their IK, suspension points and servos.
- :class:`GroundRhs`: the ground rig's state derivative (robot, tension servos,
  suspension arms), its wires, the references the rig measures and the rig's
  disturbance on the arm.

Each is a per-simulation workspace (Pinocchio ``Data``) around immutable models.
The compiled backend (:mod:`dynamics.simulate.kernels`) rebuilds the same formulas in
CasADi; tests/test_simulate.py holds the two to round-off.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from dynamics.params import RigParams
from dynamics.robot import RobotModel
from dynamics.simulate.layout import StateLayout
from dynamics.simulate.ops import NUMPY
from dynamics.simulate.rig_values import RigValues
from dynamics.simulate.suspension_servo import IK_DIFFERENCE_STEP_S, ServoLaw, measured_reference, reference_at
from dynamics.suspension import SuspensionArm
from dynamics.wires import WireGeometry, wire_geometry

Reference = tuple[np.ndarray, np.ndarray, np.ndarray]
"""Suspension-joint reference ``(r, ṙ, r̈)``, each (4·ns,), as sampled; it advances inside
the sample (:func:`dynamics.simulate.suspension_servo.reference_at`)."""


class RobotDynamics:
    """Pinocchio workspaces of ``robot`` in 0 g and in ``gravity_m_s2`` (m/s², down)."""

    def __init__(self, robot: RobotModel, gravity_m_s2: float):
        self.robot = robot
        self.model0 = robot.with_gravity(0.0)
        self.data0 = self.model0.createData()
        self.model_g = robot.with_gravity(gravity_m_s2)
        self.data_g = self.model_g.createData()
        self.arm_v = robot.arm_v_indices

    def full_torque(self, tau_arm: np.ndarray) -> np.ndarray:
        """Generalised force (nv,) with the arm torques (N·m) on the arm rows, zero elsewhere."""
        tau = np.zeros(self.robot.model.nv)
        tau[self.arm_v] = tau_arm
        return tau

    def configuration_rate(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """dq/dt (nq,) for velocity v: free-flyer ``ṗ = R v_lin``, ``q̇uat = ½ quat ⊗ ω``, others q̇ = v."""
        if not self.robot.floating:
            return v.copy()
        rate = np.empty(self.robot.model.nq)
        quat = pin.Quaternion(q[6], q[3], q[4], q[5])
        rate[:3] = quat.toRotationMatrix() @ v[:3]
        x, y, z, w = q[3:7]
        wx, wy, wz = v[3:6]
        rate[3:7] = 0.5 * np.array([w * wx + y * wz - z * wy, w * wy + z * wx - x * wz,
                                    w * wz + x * wy - y * wx, -x * wx - y * wy - z * wz])
        rate[7:] = v[6:]
        return rate

    def space_acceleration(self, q: np.ndarray, v: np.ndarray, tau_arm: np.ndarray) -> np.ndarray:
        """Acceleration (nv,) in 0 g under arm torques (N·m)."""
        return pin.aba(self.model0, self.data0, q, v, self.full_torque(tau_arm)).copy()

    def rig_acceleration(self, q: np.ndarray, v: np.ndarray, generalized_force: np.ndarray) -> np.ndarray:
        """Acceleration (nv,) on the rig under a generalised force (nv,): gravity on the arm
        rows; an emulated base follows the 0 g base equations (no gravity, no wires)."""
        if not self.robot.floating:
            return pin.aba(self.model_g, self.data_g, q, v, generalized_force).copy()
        mass = pin.crba(self.model0, self.data0, q)
        mass = np.triu(mass) + np.triu(mass, 1).T
        rhs = generalized_force - pin.nonLinearEffects(self.model0, self.data0, q, v)
        rhs[self.arm_v] -= pin.computeGeneralizedGravity(self.model_g, self.data_g, q)[self.arm_v]
        rhs[:6] = -pin.nonLinearEffects(self.model0, self.data0, q, v)[:6]
        return np.linalg.solve(mass, rhs)

    def prescribed_acceleration(self, q: np.ndarray, v: np.ndarray, a_arm: np.ndarray) -> np.ndarray:
        """Acceleration (nv,) with the arm rows prescribed, ``a_arm`` (n_arm,) rad/s²; a free-flyer
        base follows the 0 g base equations of that arm motion,
        ``a_b = −M_bb⁻¹ (M_ba a_arm + h_b(q, v))`` (the rig's emulated base)."""
        a = np.zeros(self.robot.model.nv)
        a[self.arm_v] = a_arm
        if self.robot.floating:
            mass = pin.crba(self.model0, self.data0, q)[:6, :6]
            base = pin.rnea(self.model0, self.data0, q, v, a)[:6]
            a[:6] = -np.linalg.solve(np.triu(mass) + np.triu(mass, 1).T, base)
        return a

    def momentum_and_energy(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, float]:
        """Centroidal momentum (6,) in W (linear N·s, angular N·m·s about the centre of
        mass) and kinetic energy in J."""
        h = pin.computeCentroidalMomentum(self.model0, self.data0, q, v)
        energy = pin.computeKineticEnergy(self.model0, self.data0, q, v)
        return np.concatenate([h.linear, h.angular]), float(energy)


class SuspensionRig:
    """Suspension arms, their servos and digital references; wire k hangs from arm k // 2."""

    def __init__(self, arms: Sequence[SuspensionArm], rig: RigParams, servo: ServoLaw):
        self.arms = tuple(arms)
        self.rig = rig
        self.datas = [arm.model.createData() for arm in self.arms]
        self.servo = servo
        self.lower = np.tile(rig.suspension_arm.lower, len(self.arms))
        self.upper = np.tile(rig.suspension_arm.upper, len(self.arms))
        self.names = tuple(n for arm in self.arms for n in arm.joint_names)

    def ik(self, gimbals_W: np.ndarray) -> np.ndarray:
        """Joints (4·ns,) that put every suspension point above its gimbal (nw, 3) in W;
        raises the arms' ValueError where one cannot."""
        return np.concatenate([arm.inverse_kinematics(gimbals_W[2 * i:2 * i + 2])
                               for i, arm in enumerate(self.arms)])

    def ik_or_nan(self, gimbals_W: np.ndarray) -> np.ndarray:
        """:meth:`ik`, or NaN (4·ns,) where a point is out of reach."""
        try:
            return self.ik(gimbals_W)
        except ValueError:
            return np.full(len(self.names), np.nan)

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

    def servo_acceleration(self, q_s: np.ndarray, v_s: np.ndarray, reference: Reference) -> np.ndarray:
        """Servo joint accelerations (4·ns,) of :class:`ServoLaw` towards ``reference`` (at this instant)."""
        inertia = np.concatenate([np.diag(pin.crba(arm.model, data, q_s[4 * i:4 * i + 4]))
                                  for i, (arm, data) in enumerate(zip(self.arms, self.datas))])
        return self.servo.acceleration_of(q_s, v_s, *reference, inertia, NUMPY)


@dataclass(frozen=True)
class Wires:
    """The wires at one state: gimbals ``g`` and suspension points ``s`` (nw, 3) in W, m;
    their ``geometry``; pay-out rates (nw,) m/s; tensions (nw,) N; the generalised force
    (nv,) of their pulls on the robot."""

    g: np.ndarray
    s: np.ndarray
    geometry: WireGeometry
    payout: np.ndarray
    tension: np.ndarray
    force: np.ndarray


class GroundRhs:
    """The ground rig's right-hand side on the Pinocchio models (state: :class:`StateLayout`).

    ``nominal_N`` (nw,): the tension servos' set-points, N; ``values``: the rig's run-time values
    (checked; :meth:`use` replaces both); ``prescribed``: the arm's accelerations are given
    (:meth:`rate`'s ``drive``) instead of its torques, the base emulated around them."""

    def __init__(self, robot: RobotModel, rig: RigParams, susp: SuspensionRig, nominal_N: np.ndarray,
                 values: RigValues, ideal: bool, prescribed: bool = False):
        self.robot, self.rig, self.susp, self.ideal, self.prescribed = robot, rig, susp, ideal, prescribed
        self.use(values, nominal_N)
        self.dyn = RobotDynamics(robot, rig.gravity_m_s2)
        self.layout = StateLayout(robot.model.nq, robot.model.nv, len(robot.gimbal_frames), 4 * len(susp.arms),
                                  ideal)
        self.frame_ids = [robot.frame_id(f) for f in robot.gimbal_frames]

    def use(self, values: RigValues, nominal_N: np.ndarray) -> None:
        """From now on the rig's run-time ``values`` (checked) and set-points ``nominal_N`` (nw,) N."""
        self.values, self.nominal = values, nominal_N
        self.loops, self.susp.servo, self.modes, self.motors = values.complete()

    def gimbals(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Gimbal points (nw, 3) in W and their linear Jacobians (nw, 3, nv), LOCAL_WORLD_ALIGNED."""
        model, data = self.dyn.model_g, self.dyn.data_g
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        points = np.array([data.oMf[f].translation for f in self.frame_ids])
        jac = np.array([pin.getFrameJacobian(model, data, f, pin.LOCAL_WORLD_ALIGNED)[:3] for f in self.frame_ids])
        return points, jac

    def wires(self, x: np.ndarray) -> Wires:
        """The wires at state ``x``: suspension points from the servoed arms (vertically
        above the gimbals at H_s on the ideal rig), true tensions of the wires' modes
        (:meth:`dynamics.simulate.wire_modes.WireModes.tension`: for a sound wire the set-point
        less the sensor bias plus the servo error; the set-point on the ideal rig)."""
        lay = self.layout
        v = x[lay.v]
        g_W, jac = self.gimbals(x[lay.q])
        if self.ideal:
            s_W, s_dot = g_W.copy(), np.einsum("kiv,v->ki", jac, v)
            s_W[:, 2], s_dot[:, 2] = self.rig.suspension_height_m, 0.0
            tension = self.nominal.copy()
        else:
            s_W, s_dot = self.susp.points_and_velocities(x[lay.q_s], x[lay.v_s])
            tension = self.modes.tension(self.loops.sensor_bias_N, self.nominal, x[lay.servo].reshape(lay.nw, 2)[:, 0],
                                         NUMPY)
        geometry = wire_geometry(g_W, s_W)
        payout = np.einsum("ki,ki->k", geometry.unit, s_dot - np.einsum("kiv,v->ki", jac, v))
        pull = np.maximum(tension, 0.0)
        force = np.einsum("kiv,ki->v", jac, pull[:, None] * geometry.unit)
        return Wires(g_W, s_W, geometry, payout, tension, force)

    def rate(self, since_s: float, x: np.ndarray, drive: np.ndarray, reference: Reference | None) -> np.ndarray:
        """dx/dt at ``since_s`` s after the last rig sample, under ``drive`` held over the step
        (arm torques N·m, or arm accelerations rad/s² when prescribed) and the sampled suspension
        reference."""
        lay = self.layout
        q, v = x[lay.q], x[lay.v]
        w = self.wires(x)
        if self.prescribed:
            a = self.dyn.prescribed_acceleration(q, v, drive)
        else:
            tau = self.motors.torque(drive, q[self.robot.arm_q_indices], v[self.dyn.arm_v], NUMPY)
            a = self.dyn.rig_acceleration(q, v, self.dyn.full_torque(tau) + w.force)
        parts = [self.dyn.configuration_rate(q, v), a]
        if not self.ideal:
            if reference is None:
                raise ValueError("the rig's right-hand side needs a suspension reference (r, r_dot, r_ddot)")
            y = x[lay.servo].reshape(lay.nw, 2)
            q_s, v_s = x[lay.q_s], x[lay.v_s]
            y_dot, w_dot = self.modes.rates(self.loops, y[:, 0], y[:, 1], w.payout)
            parts += [np.stack([y_dot, w_dot], axis=-1).ravel(),
                      v_s, self.susp.servo_acceleration(q_s, v_s, reference_at(reference, since_s))]
        return np.concatenate(parts)

    def measured_reference(self, x: np.ndarray, previous_rate: np.ndarray | None) -> Reference:
        """The reference the rig measures at a sample at state ``x``
        (:func:`dynamics.simulate.suspension_servo.measured_reference`; ``previous_rate`` None at
        the first sample); raises the IK's ValueError where a suspension point is out of reach."""
        lay = self.layout
        g_W, jac = self.gimbals(x[lay.q])
        g_dot = np.einsum("kiv,v->ki", jac, x[lay.v])
        eps = IK_DIFFERENCE_STEP_S
        first = previous_rate is None
        return measured_reference(self.susp.ik(g_W), self.susp.ik(g_W + eps * g_dot), self.susp.ik(g_W - eps * g_dot),
                                  np.zeros(lay.ns4) if first else previous_rate, float(first),
                                  self.rig.sample_period_s)

    def row(self, x: np.ndarray, reference_q: np.ndarray | None) -> dict[str, np.ndarray]:
        """The recorded rig series at ``x`` (:class:`dynamics.simulate.results.GroundResult`),
        ``reference_q`` the suspension reference at this instant; the rig's disturbance on the
        arm ``Σ J_kᵀ max(t_k, 0) u_k − g(q)`` (arm rows, N·m) among them."""
        w = self.wires(x)
        ideal_q = self.susp.ik_or_nan(w.g)
        q_s = ideal_q if self.ideal else x[self.layout.q_s]
        gravity = pin.computeGeneralizedGravity(self.dyn.model_g, self.dyn.data_g, x[self.layout.q])
        return dict(suspension_q=q_s, suspension_ref=ideal_q if reference_q is None else reference_q,
                    following_error=q_s - ideal_q, wire_tension=w.tension, wire_length=w.geometry.length_m,
                    wire_inclination=w.geometry.inclination_rad, suspension_xyz=w.s,
                    rig_force=(w.force - gravity)[self.dyn.arm_v])

