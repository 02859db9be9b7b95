"""Suspension wires: geometry, forces on the robot, gravity-cancelling tensions, tension servo.

A wire runs from its gimbal (frame ``{arm}/gimbal_J3`` or ``{arm}/gimbal_J5``) up
to its suspension point and pulls the gimbal along the unit vector ``u`` from
gimbal to suspension point with tension ``t >= 0`` (N).  Its inclination is the
angle of ``u`` from the vertical of W.  Positions and forces are in W.

Gravity-cancelling tensions solve ``N(q) t = g(q)`` on the arm joints (paper
Eq. 28), where column k of ``N(q)`` is ``J_k(q)^T e_z``, the joint torques of a unit
vertical pull at gimbal k (``J_k``: linear Jacobian of the gimbal point in W).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import pinocchio as pin

from dynamics.errors import AllocationError
from dynamics.outcome import Outcome, Status
from dynamics.params import WireParams
from dynamics.robot import RobotModel

_E_Z = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class WireGeometry:
    """Geometry of ``nw`` wires.

    - unit: unit vectors gimbal → suspension point in W, shape (nw, 3).
    - length_m: wire lengths gimbal → suspension point in m, shape (nw,).
    - inclination_rad: angles from the vertical in rad, shape (nw,).
    """

    unit: np.ndarray
    length_m: np.ndarray
    inclination_rad: np.ndarray


def wire_geometry(gimbal_W: np.ndarray, suspension_W: np.ndarray) -> WireGeometry:
    """Wire geometry from gimbal and suspension points, both shape (nw, 3) in W (m)."""
    delta = np.asarray(suspension_W, dtype=float) - np.asarray(gimbal_W, dtype=float)
    length = np.linalg.norm(delta, axis=-1)
    if np.any(length <= 0.0):
        raise ValueError("wire length is zero: a gimbal coincides with its suspension point")
    unit = delta / length[..., None]
    horizontal = np.linalg.norm(unit[..., :2], axis=-1)
    return WireGeometry(unit=unit, length_m=length, inclination_rad=np.arctan2(horizontal, unit[..., 2]))


def gimbal_positions(robot: RobotModel, data: pin.Data, q: np.ndarray) -> np.ndarray:
    """Gimbal points in W in m, shape (nw, 3); runs forward kinematics on ``data``."""
    pin.framesForwardKinematics(robot.model, data, q)
    return np.array([data.oMf[robot.frame_id(f)].translation for f in robot.gimbal_frames])


def gimbal_jacobians(robot: RobotModel, data: pin.Data, q: np.ndarray) -> np.ndarray:
    """Linear Jacobians of the gimbal points in W (LOCAL_WORLD_ALIGNED), shape (nw, 3, nv)."""
    pin.computeJointJacobians(robot.model, data, q)
    pin.updateFramePlacements(robot.model, data)
    return np.array([
        pin.getFrameJacobian(robot.model, data, robot.frame_id(f), pin.LOCAL_WORLD_ALIGNED)[:3]
        for f in robot.gimbal_frames])


def generalized_wire_forces(jacobians: np.ndarray, tensions_N: np.ndarray, unit: np.ndarray) -> np.ndarray:
    """Generalised forces (nv,) of wires pulling with ``tensions_N`` (nw,) along ``unit`` (nw, 3).

    ``jacobians``: gimbal linear Jacobians in W, shape (nw, 3, nv).
    """
    forces = np.asarray(tensions_N, dtype=float)[:, None] * unit
    return np.einsum("kiv,ki->v", jacobians, forces)


def wire_external_forces(robot: RobotModel, data: pin.Data, forces_W: np.ndarray) -> list[pin.Force]:
    """Pinocchio ``fext`` (one Force per joint, in the joint's local frame) for point
    forces ``forces_W`` (nw, 3) in N applied at the gimbals.  Needs placements in ``data``."""
    fext = [pin.Force.Zero() for _ in range(robot.model.njoints)]
    for force, frame in zip(forces_W, robot.gimbal_frames):
        fid = robot.frame_id(frame)
        joint = robot.model.frames[fid].parentJoint
        point = data.oMf[fid].translation
        world = pin.Force(force, np.cross(point, force))
        fext[joint] = fext[joint] + data.oMi[joint].actInv(world)
    return fext


def vertical_wire_matrix(robot: RobotModel, data: pin.Data, q: np.ndarray) -> np.ndarray:
    """``N(q)`` of paper Eq. 28 on the arm joints, shape (n_arm_joints, nw): column k is
    the arm-joint torque (N·m) of a 1 N vertical pull at gimbal k."""
    jac = gimbal_jacobians(robot, data, q)
    return jac[:, 2, :].T[robot.arm_v_indices]


def arm_gravity_torque(robot: RobotModel, data: pin.Data, q: np.ndarray, gravity_m_s2: float) -> np.ndarray:
    """Gravity torque on the arm joints ``g(q)`` (N·m) in a uniform field of ``gravity_m_s2``
    along −z of W, shape (n_arm_joints,).  For a free-flyer model the base pose in ``q`` counts."""
    model = robot.with_gravity(gravity_m_s2)
    return pin.computeGeneralizedGravity(model, model.createData(), q)[robot.arm_v_indices]


@dataclass(frozen=True)
class ConstantTensions:
    """Constant gravity-cancelling tensions and how well they cancel.

    - tensions_N: per wire in N, shape (nw,), wire order of ``robot.gimbal_frames``.
    - max_residual_Nm: largest |N(q) t − g(q)| over the sampled configurations in N·m.
    """

    tensions_N: np.ndarray
    max_residual_Nm: float


def constant_tensions(robot: RobotModel, gravity_m_s2: float, samples: int = 24,
                      seed: int = 0) -> ConstantTensions:
    """The constant solution of ``N(q) t = g(q)`` (paper Eq. 28 for every q).

    Stacks Eq. 28 over ``samples`` random configurations inside the joint ranges
    and solves it in the least-squares sense; the residual tells whether a
    constant solution exists (it does for the 2-link arm, Eq. 30, and for the
    counterbalanced 3-D arm with link centres of mass on the joint lines).
    """
    data = robot.model.createData()
    rng = np.random.default_rng(seed)
    lower = robot.model.lowerPositionLimit[robot.arm_q_indices]
    upper = robot.model.upperPositionLimit[robot.arm_q_indices]
    rows, rhs = [], []
    for _ in range(samples):
        q = robot.configuration(rng.uniform(lower, upper))
        rows.append(vertical_wire_matrix(robot, data, q))
        rhs.append(arm_gravity_torque(robot, data, q, gravity_m_s2))
    n_stack, g_stack = np.vstack(rows), np.concatenate(rhs)
    tensions = np.linalg.lstsq(n_stack, g_stack, rcond=None)[0]
    residual = float(np.max(np.abs(n_stack @ tensions - g_stack)))
    return ConstantTensions(tensions_N=tensions, max_residual_Nm=residual)


_SATURATION_TOL_N = 1e-6
"""A tension this close to a bound of the usable range (N) counts as saturated."""


@dataclass(frozen=True)
class TensionAllocation(Outcome):
    """Result of the bounded tension allocation.

    - tensions_N: allocated tensions in N, shape (nw,), inside the usable sensor range.
    - residual_torque_Nm: ``N(q) t − g(q)`` on the arm joints in N·m, the gravity
      torque no admissible tension cancels (the DD motors must supply it).
    - saturated: per wire, True where its tension sits at a bound of the usable range, shape (nw,).
    - status: OK, or INFEASIBLE where a tension saturates (the sensor range cannot
      carry the weight; the residual is left to the DD motors).
    - message: one sentence naming the saturated wires and the residual.
    - solver_status: OSQP's own status word (``"solved"``).
    """

    tensions_N: np.ndarray
    residual_torque_Nm: np.ndarray
    saturated: np.ndarray
    status: Status
    message: str
    solver_status: str


class TensionAllocator:
    """Bounded least-squares allocation of wire tensions (a QP solved with OSQP).

    ``min_t |N t − g|² + ρ |t − t_nom|²`` subject to the usable sensor range
    ``[t_min + margin, t_max − margin]``.  The regularisation towards the nominal
    tensions keeps the problem strictly convex where ``N(q)`` is singular (a link
    vertical).  Build once, call :meth:`allocate` per configuration.
    """

    def __init__(self, nominal_N: np.ndarray, wires: WireParams, regularization: float = 1e-6):
        self.nominal_N = np.asarray(nominal_N, dtype=float)
        if regularization <= 0.0:
            raise ValueError(f"regularization = {regularization!r}: must be > 0")
        self.regularization = regularization
        self.lower_N = np.full(self.nominal_N.shape, wires.usable_min_N)
        self.upper_N = np.full(self.nominal_N.shape, wires.usable_max_N)

    def allocate(self, n_matrix: np.ndarray, gravity_torque_Nm: np.ndarray) -> TensionAllocation:
        """Tensions for ``N(q)`` (n_joints, nw) and gravity torque ``g(q)`` (n_joints,) in N·m.

        Raises ValueError for wrong shapes or non-finite entries, AllocationError
        (with OSQP's word) if OSQP does not report the QP solved.
        """
        n_matrix = np.asarray(n_matrix, dtype=float)
        gravity_torque_Nm = np.asarray(gravity_torque_Nm, dtype=float)
        nw = self.nominal_N.size
        if n_matrix.ndim != 2 or n_matrix.shape[1] != nw or gravity_torque_Nm.shape != n_matrix.shape[:1]:
            raise ValueError(f"n_matrix has shape {n_matrix.shape} and gravity_torque_Nm {gravity_torque_Nm.shape}; "
                             f"expected (n_joints, {nw}) and (n_joints,)")
        if not (np.all(np.isfinite(n_matrix)) and np.all(np.isfinite(gravity_torque_Nm))):
            raise ValueError(f"gravity_torque_Nm = {gravity_torque_Nm!r} or n_matrix has a non-finite entry; "
                             "both must be finite")
        scale = max(1.0, float(np.max(np.abs(n_matrix))))
        n_scaled = n_matrix / scale
        hessian = n_scaled.T @ n_scaled + self.regularization * np.eye(nw)
        gradient = -(n_scaled.T @ (gravity_torque_Nm / scale)) - self.regularization * self.nominal_N
        import osqp  # here, not at the top: importing OSQP and scipy.sparse cost
        from scipy import sparse  # 0.16 s of every CLI run, and only allocation needs them

        solver = osqp.OSQP()
        solver.setup(P=sparse.csc_matrix(np.triu(hessian)), q=gradient, A=sparse.eye(nw, format="csc"),
                     l=self.lower_N, u=self.upper_N, verbose=False, eps_abs=1e-10, eps_rel=1e-10,
                     polishing=False, max_iter=20000)
        result = solver.solve(raise_error=False)
        solver_status = str(result.info.status)
        if solver_status != "solved":
            raise AllocationError(f"tension allocation QP failed: OSQP status {solver_status!r}", solver_status)
        tensions = np.clip(result.x, self.lower_N, self.upper_N)
        residual = n_matrix @ tensions - gravity_torque_Nm
        saturated = (tensions <= self.lower_N + _SATURATION_TOL_N) | (tensions >= self.upper_N - _SATURATION_TOL_N)
        worst = float(np.max(np.abs(residual), initial=0.0))
        if np.any(saturated):
            status = Status.INFEASIBLE
            message = (f"wires {np.flatnonzero(saturated).tolist()} saturate at the usable range "
                       f"{self.lower_N[0]:.4g}..{self.upper_N[0]:.4g} N; up to {worst:.3g} N·m of gravity "
                       "torque is left to the DD motors")
        else:
            status, message = Status.OK, f"tensions inside the usable range; residual up to {worst:.3g} N·m"
        return TensionAllocation(tensions_N=tensions, residual_torque_Nm=residual, saturated=saturated,
                                 status=status, message=message, solver_status=solver_status)


class TensionLoopGains(Protocol):
    """What :func:`tension_loop_rates` reads of a tension servo: floats (TensionLoopParams), per-wire
    arrays or CasADi expressions (:class:`dynamics.simulate.TensionLoops`)."""

    @property
    def natural_frequency_hz(self) -> Any: ...
    @property
    def damping_ratio(self) -> Any: ...
    @property
    def effective_mass_kg(self) -> Any: ...
    @property
    def residual_friction_N(self) -> Any: ...
    @property
    def friction_velocity_m_s(self) -> Any: ...


def tension_loop_rates(params: TensionLoopGains, y: Any, w: Any, payout_rate_m_s: Any,
                       tanh: Callable[[Any], Any] = np.tanh) -> tuple[Any, Any]:
    """Time derivatives ``(ẏ, ẇ)`` of the tension-servo states, element-wise over wires.

    The tension error ``y = t − t_nominal`` (N) obeys the closed loop
    ``y'' + 2ζω y' + ω² y = ω² (m_eff ℓ'' + (1 − c) F_c tanh(ℓ'/v_ε))`` driven by
    the wire pay-out ``ℓ`` (m): the pulleys' inertia and uncompensated friction.
    With ``w = y' − ω² m_eff ℓ'`` the states ``(y, w)`` need only the pay-out
    rate ``ℓ'`` (m/s).  The one statement of this equation: NumPy arrays by default,
    CasADi expressions with ``tanh=casadi.tanh``.
    """
    omega = 2.0 * np.pi * params.natural_frequency_hz
    friction = params.residual_friction_N * tanh(payout_rate_m_s / params.friction_velocity_m_s)
    y_dot = w + omega**2 * params.effective_mass_kg * payout_rate_m_s
    w_dot = -2.0 * params.damping_ratio * omega * y_dot - omega**2 * y + omega**2 * friction
    return y_dot, w_dot


def tension_loop_derivative(params: TensionLoopGains, state: np.ndarray,
                            payout_rate_m_s: np.ndarray) -> np.ndarray:
    """Time derivative of the tension-servo states ``(y, w)`` of :func:`tension_loop_rates`,
    shape (nw, 2), for states (nw, 2) and pay-out rates (nw,) m/s."""
    y_dot, w_dot = tension_loop_rates(params, state[:, 0], state[:, 1], np.asarray(payout_rate_m_s, dtype=float))
    return np.stack([y_dot, w_dot], axis=-1)
