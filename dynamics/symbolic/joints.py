"""Joint models of the CasADi twin: configuration size, motion subspace, placement and integration.

Each supported Pinocchio joint type maps to a :class:`Joint` whose ``transform``
gives the joint placement (rotation, translation in m) from its configuration
slice and whose ``integrate`` steps that slice by a tangent increment, as
``pinocchio.integrate`` does.  Free-flyer ``q = [x y z qx qy qz qw]`` (m, unit
quaternion), velocity in the LOCAL frame, linear first.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np
import pinocchio as pin

from dynamics.errors import UnsupportedJointError
from dynamics.symbolic.spatial import Placement, numeric_skew

__all__ = ["SMALL_ANGLE_SQUARED", "Joint", "configuration_rate", "joint_from_model"]

SMALL_ANGLE_SQUARED = 1e-8
"""Below this squared rotation angle (rad^2) Taylor expansions replace exact formulas."""


def _rotation_about(axis: np.ndarray, cos_angle: ca.SX, sin_angle: ca.SX) -> ca.SX:
    """Rodrigues rotation about a constant unit ``axis``."""
    axis_hat = ca.SX(ca.sparsify(ca.DM(numeric_skew(axis))))
    return ca.SX.eye(3) + sin_angle * axis_hat + (1 - cos_angle) * ca.mtimes(axis_hat, axis_hat)


def _quaternion_to_rotation(quat: ca.SX) -> ca.SX:
    """Rotation matrix of a unit quaternion ``[x y z w]`` (not normalised)."""
    x, y, z, w = quat[0], quat[1], quat[2], quat[3]
    return ca.vertcat(
        ca.horzcat(1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)),
        ca.horzcat(2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)),
        ca.horzcat(2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)),
    )


def _quaternion_product(a: ca.SX, b: ca.SX) -> ca.SX:
    """Hamilton product of quaternions ``[x y z w]``."""
    vec_a, vec_b = a[0:3], b[0:3]
    vec = a[3] * vec_b + b[3] * vec_a + ca.cross(vec_a, vec_b)
    return ca.vertcat(vec, a[3] * b[3] - ca.dot(vec_a, vec_b))


def _first_order_normalize(x: ca.SX) -> ca.SX:
    """Pinocchio's first-order renormalisation of a unit quaternion/complex."""
    return x * (3 - ca.dot(x, x)) / 2


def _small_angle(theta_squared: ca.SX, exact: Callable[[ca.SX], ca.SX], taylor: ca.SX) -> ca.SX:
    """``exact(theta)`` with a Taylor fallback near zero (both branches stay finite)."""
    is_small = theta_squared < SMALL_ANGLE_SQUARED
    theta = ca.sqrt(ca.if_else(is_small, 1, theta_squared))
    return ca.if_else(is_small, taylor, exact(theta))


@dataclass(frozen=True)
class Joint:
    """Kinematics of one joint: configuration size, motion subspace (local frame) and maps."""

    nq: int
    nv: int
    subspace: ca.DM
    transform: Callable[[ca.SX], Placement]
    integrate: Callable[[ca.SX, ca.SX], ca.SX]


def _vector_integrate(q: ca.SX, dv: ca.SX) -> ca.SX:
    return q + dv


def _revolute(axis: np.ndarray) -> Joint:
    subspace = ca.sparsify(ca.DM(np.concatenate([np.zeros(3), axis]).reshape(6, 1)))
    return Joint(
        1,
        1,
        subspace,
        lambda q: Placement(_rotation_about(axis, ca.cos(q[0]), ca.sin(q[0])), ca.SX.zeros(3)),
        _vector_integrate,
    )


def _unbounded_revolute(axis: np.ndarray) -> Joint:
    subspace = ca.sparsify(ca.DM(np.concatenate([np.zeros(3), axis]).reshape(6, 1)))
    return Joint(
        2,
        1,
        subspace,
        lambda q: Placement(_rotation_about(axis, q[0], q[1]), ca.SX.zeros(3)),
        _complex_integrate,
    )


def _complex_integrate(q: ca.SX, dv: ca.SX) -> ca.SX:
    cos_step, sin_step = ca.cos(dv[0]), ca.sin(dv[0])
    rotated = ca.vertcat(cos_step * q[0] - sin_step * q[1], sin_step * q[0] + cos_step * q[1])
    return _first_order_normalize(rotated)


def _prismatic(axis: np.ndarray) -> Joint:
    subspace = ca.sparsify(ca.DM(np.concatenate([axis, np.zeros(3)]).reshape(6, 1)))
    return Joint(
        1,
        1,
        subspace,
        lambda q: Placement(ca.SX.eye(3), ca.SX(ca.sparsify(ca.DM(axis))) * q[0]),
        _vector_integrate,
    )


def _free_flyer() -> Joint:
    return Joint(
        7,
        6,
        ca.DM.eye(6),
        lambda q: Placement(_quaternion_to_rotation(q[3:7]), q[0:3]),
        _se3_integrate,
    )


def _se3_integrate(q: ca.SX, dv: ca.SX) -> ca.SX:
    """``q * exp6(dv)`` with ``dv`` in the LOCAL frame, as ``pinocchio.integrate``."""
    quat = q[3:7]
    linear, angular = dv[0:3], dv[3:6]
    theta_squared = ca.dot(angular, angular)
    half_sinc = _small_angle(theta_squared, lambda t: ca.sin(t / 2) / t, 0.5 - theta_squared / 48)
    half_cos = _small_angle(theta_squared, lambda t: ca.cos(t / 2), 1 - theta_squared / 8)
    coeff_1 = _small_angle(theta_squared, lambda t: (1 - ca.cos(t)) / t**2, 0.5 - theta_squared / 24)
    coeff_2 = _small_angle(theta_squared, lambda t: (t - ca.sin(t)) / t**3, 1.0 / 6 - theta_squared / 120)
    w_cross_v = ca.cross(angular, linear)
    local_step = linear + coeff_1 * w_cross_v + coeff_2 * ca.cross(angular, w_cross_v)
    position = q[0:3] + ca.mtimes(_quaternion_to_rotation(quat), local_step)
    next_quat = _quaternion_product(quat, ca.vertcat(half_sinc * angular, half_cos))
    next_quat = ca.if_else(ca.dot(next_quat, quat) < 0, -next_quat, next_quat)
    return ca.vertcat(position, _first_order_normalize(next_quat))


_UNIT_AXES = {"X": np.array([1.0, 0.0, 0.0]), "Y": np.array([0.0, 1.0, 0.0]), "Z": np.array([0.0, 0.0, 1.0])}



def _about_fixed_axis(factory: Callable[[np.ndarray], Joint], axis: np.ndarray) -> Callable[[pin.JointModel], Joint]:
    """A factory for a joint type whose axis is fixed by the type (``RX``, ``PZ``, ...)."""
    return lambda joint: factory(axis)


_JOINT_FACTORIES: dict[str, Callable[[pin.JointModel], Joint]] = {
    "JointModelFreeFlyer": lambda joint: _free_flyer(),
    "JointModelRevoluteUnaligned": lambda joint: _revolute(np.asarray(joint.extract().axis, dtype=float)),
    "JointModelPrismaticUnaligned": lambda joint: _prismatic(np.asarray(joint.extract().axis, dtype=float)),
    **{f"JointModelR{a}": _about_fixed_axis(_revolute, axis) for a, axis in _UNIT_AXES.items()},
    **{f"JointModelRUB{a}": _about_fixed_axis(_unbounded_revolute, axis) for a, axis in _UNIT_AXES.items()},
    **{f"JointModelP{a}": _about_fixed_axis(_prismatic, axis) for a, axis in _UNIT_AXES.items()},
}


def joint_from_model(model: pin.Model, joint_id: int) -> Joint:
    """The twin of joint ``joint_id`` of ``model``; :class:`UnsupportedJointError` names the joint,
    its type and the supported types."""
    joint = model.joints[joint_id]
    kind = joint.shortname()
    factory = _JOINT_FACTORIES.get(kind)
    if factory is None:
        supported = ", ".join(sorted(_JOINT_FACTORIES))
        raise UnsupportedJointError(
            f"joint '{model.names[joint_id]}' has unsupported type {kind}; supported types: {supported}"
        )
    return factory(joint)


def configuration_rate(floating: bool, q: ca.SX, v: ca.SX) -> ca.SX:
    """dq/dt (nq,) for velocity ``v`` (nv,): ``v`` itself for a model of 1-DOF joints;
    with a free-flyer first (``q = [x y z qx qy qz qw ...]``, ``v`` linear then angular in
    the LOCAL frame), ``ṗ = R v_lin`` and ``q̇uat = ½ quat ⊗ (0, ω)``."""
    if not floating:
        return v
    x, y, z, w = q[3], q[4], q[5], q[6]
    rotation = _quaternion_to_rotation(q[3:7])
    wx, wy, wz = v[3], v[4], v[5]
    quat_rate = 0.5 * ca.vertcat(w * wx + y * wz - z * wy, w * wy + z * wx - x * wz,
                                 w * wz + x * wy - y * wx, -x * wx - y * wy - z * wz)
    return ca.vertcat(ca.mtimes(rotation, v[:3]), quat_rate, v[6:])
