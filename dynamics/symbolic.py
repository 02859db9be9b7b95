"""CasADi twin of a ``pinocchio.Model`` for rigid-body dynamics.

The PyPI ``pin`` wheel ships without ``pinocchio.casadi``, so this module walks
the Pinocchio model itself (parents, joint types, joint placements, inertias,
frames) and rebuilds the algorithms with ``casadi.SX``.  We do this instead of
using ADAM (adam-robotics) because:

* no layout conversion: ADAM uses a homogeneous-transform base and its own
  velocity representation, whereas here ``q`` and ``v`` are exactly
  Pinocchio's (free-flyer ``q = [x y z qx qy qz qw]``, ``v`` in the LOCAL
  body frame, linear first);
* the Pinocchio model stays the single source of truth, including payloads
  or frames added to it in code;
* the graph is smaller (reference figures: about 3.9k SX nodes for a dual-arm
  free-flyer ABA against 5.2k for ADAM; the node count grows with dense
  joint-placement rotations, e.g. ~8.1k for the randomly rotated test model);
* the returned functions are plain SX functions, so ``expand`` is trivial and
  C code generation (:mod:`dynamics.codegen`) stays possible.

Conventions follow Pinocchio: spatial vectors are ``[linear; angular]``,
joint ``i`` quantities are expressed in the joint's local frame, SI units
(m, rad, kg, N, N m, s).
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np
import pinocchio as pin

from dynamics.errors import FrameNotFoundError, UnsupportedJointError

__all__ = ["FrameNotFoundError", "SymbolicModel", "UnsupportedJointError", "configuration_rate"]

SMALL_ANGLE_SQUARED = 1e-8
"""Below this squared rotation angle (rad^2) Taylor expansions replace exact formulas."""


# --------------------------------------------------------------------------
# Spatial algebra on 6-vectors [linear; angular] and 3x3 blocks.
# --------------------------------------------------------------------------


def _lin(x: ca.SX) -> ca.SX:
    return x[0:3]


def _ang(x: ca.SX) -> ca.SX:
    return x[3:6]


def _skew(p: ca.SX) -> ca.SX:
    zero = ca.SX(0)
    return ca.vertcat(
        ca.horzcat(zero, -p[2], p[1]),
        ca.horzcat(p[2], zero, -p[0]),
        ca.horzcat(-p[1], p[0], zero),
    )


def _cross_motion(v: ca.SX, m: ca.SX) -> ca.SX:
    """Spatial motion cross product ``v x m``."""
    return ca.vertcat(
        ca.cross(_ang(v), _lin(m)) + ca.cross(_lin(v), _ang(m)),
        ca.cross(_ang(v), _ang(m)),
    )


def _cross_force(v: ca.SX, f: ca.SX) -> ca.SX:
    """Spatial motion-force cross product ``v x* f``."""
    return ca.vertcat(
        ca.cross(_ang(v), _lin(f)),
        ca.cross(_ang(v), _ang(f)) + ca.cross(_lin(v), _lin(f)),
    )


def _symmetric(entry: Callable[[int, int], ca.SX], size: int) -> ca.SX:
    """Symmetric matrix built from its upper triangle ``entry(i, j)``, ``i <= j``."""
    upper = {(i, j): entry(i, j) for i in range(size) for j in range(i, size)}
    rows = [ca.horzcat(*[upper[min(i, j), max(i, j)] for j in range(size)]) for i in range(size)]
    return ca.vertcat(*rows)


def _congruence(rotation: ca.SX, block: ca.SX) -> ca.SX:
    """``R S R^T`` for symmetric ``S``, computing the upper triangle only."""
    left = ca.mtimes(rotation, block)
    return _symmetric(lambda i, j: ca.dot(left[i, :].T, rotation[j, :].T), 3)


@dataclass(frozen=True)
class _Placement:
    """Rigid transform ``x_parent = R x_child + p`` (rotation R, translation p in m)."""

    rotation: ca.SX
    translation: ca.SX

    @staticmethod
    def from_se3(placement: pin.SE3) -> _Placement:
        return _Placement(ca.SX(ca.sparsify(ca.DM(placement.rotation))), ca.SX(ca.DM(placement.translation)))

    @staticmethod
    def identity() -> _Placement:
        return _Placement(ca.SX.eye(3), ca.SX.zeros(3))

    def compose(self, child: _Placement) -> _Placement:
        return _Placement(
            ca.mtimes(self.rotation, child.rotation),
            self.translation + ca.mtimes(self.rotation, child.translation),
        )

    def apply_point(self, point: ca.SX) -> ca.SX:
        return self.translation + ca.mtimes(self.rotation, point)

    def motion_to_parent(self, m: ca.SX) -> ca.SX:
        angular = ca.mtimes(self.rotation, _ang(m))
        linear = ca.mtimes(self.rotation, _lin(m)) + ca.cross(self.translation, angular)
        return ca.vertcat(linear, angular)

    def motion_to_child(self, m: ca.SX) -> ca.SX:
        rotation_t = self.rotation.T
        linear = _lin(m) - ca.cross(self.translation, _ang(m))
        return ca.vertcat(ca.mtimes(rotation_t, linear), ca.mtimes(rotation_t, _ang(m)))

    def force_to_parent(self, f: ca.SX) -> ca.SX:
        linear = ca.mtimes(self.rotation, _lin(f))
        angular = ca.mtimes(self.rotation, _ang(f)) + ca.cross(self.translation, linear)
        return ca.vertcat(linear, angular)

    def forces_to_parent(self, forces: ca.SX) -> ca.SX:
        return ca.horzcat(*[self.force_to_parent(forces[:, k]) for k in range(forces.size2())])

    def inertia_to_parent(self, inertia: _RigidInertia) -> _RigidInertia:
        rotated_h = ca.mtimes(self.rotation, inertia.first_moment)
        p = self.translation
        shift = _symmetric(
            lambda i, j: (
                (ca.dot(rotated_h, p) * 2 + inertia.mass * ca.dot(p, p)) * float(i == j)
                - rotated_h[i] * p[j]
                - p[i] * rotated_h[j]
                - inertia.mass * p[i] * p[j]
            ),
            3,
        )
        return _RigidInertia(
            inertia.mass,
            rotated_h + inertia.mass * p,
            _congruence(self.rotation, inertia.rotational) + shift,
        )

    def articulated_to_parent(self, inertia: ca.SX) -> ca.SX:
        """``X* I X^-1`` for a symmetric 6x6 inertia expressed in the child frame."""
        r = self.rotation
        lin_lin = _congruence(r, inertia[0:3, 0:3])
        lin_ang = ca.mtimes(ca.mtimes(r, inertia[0:3, 3:6]), r.T)
        ang_ang = _congruence(r, inertia[3:6, 3:6])
        p_hat = _skew(self.translation)
        p_lin_lin = ca.mtimes(p_hat, lin_lin)
        p_lin_ang = ca.mtimes(p_hat, lin_ang)
        new_lin_ang = lin_ang + p_lin_lin.T
        new_ang_ang = _symmetric(
            lambda i, j: ang_ang[i, j]
            + p_lin_ang[i, j]
            + p_lin_ang[j, i]
            - ca.dot(p_lin_lin[i, :].T, p_hat[:, j]),
            3,
        )
        return ca.vertcat(
            ca.horzcat(lin_lin, new_lin_ang),
            ca.horzcat(new_lin_ang.T, new_ang_ang),
        )


@dataclass(frozen=True)
class _RigidInertia:
    """Rigid-body inertia in one frame.

    Mass (kg), first moment ``m c`` (kg m) and rotational inertia about the
    frame origin (kg m^2).
    """

    mass: ca.SX
    first_moment: ca.SX
    rotational: ca.SX

    @staticmethod
    def from_pinocchio(inertia: pin.Inertia) -> _RigidInertia:
        mass = float(inertia.mass)
        lever = np.asarray(inertia.lever, dtype=float)
        hat = np.array([[0.0, -lever[2], lever[1]], [lever[2], 0.0, -lever[0]], [-lever[1], lever[0], 0.0]])
        about_origin = np.asarray(inertia.inertia, dtype=float) - mass * hat @ hat
        return _RigidInertia(ca.SX(mass), ca.SX(ca.DM(mass * lever)), ca.SX(ca.DM(about_origin)))

    def __add__(self, other: _RigidInertia) -> _RigidInertia:
        return _RigidInertia(
            self.mass + other.mass,
            self.first_moment + other.first_moment,
            self.rotational + other.rotational,
        )

    def apply(self, m: ca.SX) -> ca.SX:
        """Momentum ``I m`` of motion ``m``."""
        linear = self.mass * _lin(m) - ca.cross(self.first_moment, _ang(m))
        angular = ca.mtimes(self.rotational, _ang(m)) + ca.cross(self.first_moment, _lin(m))
        return ca.vertcat(linear, angular)

    def matrix(self) -> ca.SX:
        h_hat = _skew(self.first_moment)
        return ca.vertcat(
            ca.horzcat(self.mass * ca.SX.eye(3), -h_hat),
            ca.horzcat(h_hat, self.rotational),
        )


# --------------------------------------------------------------------------
# Joint models.
# --------------------------------------------------------------------------


def _rotation_about(axis: np.ndarray, cos_angle: ca.SX, sin_angle: ca.SX) -> ca.SX:
    """Rodrigues rotation about a constant unit ``axis``."""
    axis_hat = ca.SX(ca.sparsify(ca.DM(_numeric_skew(axis))))
    return ca.SX.eye(3) + sin_angle * axis_hat + (1 - cos_angle) * ca.mtimes(axis_hat, axis_hat)


def _numeric_skew(p: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]])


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
class _Joint:
    """Kinematics of one joint: configuration size, motion subspace (local frame) and maps."""

    nq: int
    nv: int
    subspace: ca.DM
    transform: Callable[[ca.SX], _Placement]
    integrate: Callable[[ca.SX, ca.SX], ca.SX]


def _vector_integrate(q: ca.SX, dv: ca.SX) -> ca.SX:
    return q + dv


def _revolute(axis: np.ndarray) -> _Joint:
    subspace = ca.sparsify(ca.DM(np.concatenate([np.zeros(3), axis]).reshape(6, 1)))
    return _Joint(
        1,
        1,
        subspace,
        lambda q: _Placement(_rotation_about(axis, ca.cos(q[0]), ca.sin(q[0])), ca.SX.zeros(3)),
        _vector_integrate,
    )


def _unbounded_revolute(axis: np.ndarray) -> _Joint:
    subspace = ca.sparsify(ca.DM(np.concatenate([np.zeros(3), axis]).reshape(6, 1)))
    return _Joint(
        2,
        1,
        subspace,
        lambda q: _Placement(_rotation_about(axis, q[0], q[1]), ca.SX.zeros(3)),
        _complex_integrate,
    )


def _complex_integrate(q: ca.SX, dv: ca.SX) -> ca.SX:
    cos_step, sin_step = ca.cos(dv[0]), ca.sin(dv[0])
    rotated = ca.vertcat(cos_step * q[0] - sin_step * q[1], sin_step * q[0] + cos_step * q[1])
    return _first_order_normalize(rotated)


def _prismatic(axis: np.ndarray) -> _Joint:
    subspace = ca.sparsify(ca.DM(np.concatenate([axis, np.zeros(3)]).reshape(6, 1)))
    return _Joint(
        1,
        1,
        subspace,
        lambda q: _Placement(ca.SX.eye(3), ca.SX(ca.sparsify(ca.DM(axis))) * q[0]),
        _vector_integrate,
    )


def _free_flyer() -> _Joint:
    return _Joint(
        7,
        6,
        ca.DM.eye(6),
        lambda q: _Placement(_quaternion_to_rotation(q[3:7]), q[0:3]),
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

_JOINT_FACTORIES: dict[str, Callable[[pin.JointModel], _Joint]] = {
    "JointModelFreeFlyer": lambda joint: _free_flyer(),
    "JointModelRevoluteUnaligned": lambda joint: _revolute(np.asarray(joint.extract().axis, dtype=float)),
    "JointModelPrismaticUnaligned": lambda joint: _prismatic(np.asarray(joint.extract().axis, dtype=float)),
    **{f"JointModelR{a}": (lambda joint, axis=axis: _revolute(axis)) for a, axis in _UNIT_AXES.items()},
    **{f"JointModelRUB{a}": (lambda joint, axis=axis: _unbounded_revolute(axis)) for a, axis in _UNIT_AXES.items()},
    **{f"JointModelP{a}": (lambda joint, axis=axis: _prismatic(axis)) for a, axis in _UNIT_AXES.items()},
}


def _joint_from_model(model: pin.Model, joint_id: int) -> _Joint:
    joint = model.joints[joint_id]
    kind = joint.shortname()
    factory = _JOINT_FACTORIES.get(kind)
    if factory is None:
        supported = ", ".join(sorted(_JOINT_FACTORIES))
        raise UnsupportedJointError(
            f"joint '{model.names[joint_id]}' has unsupported type {kind}; supported types: {supported}"
        )
    return factory(joint)


def _solve_symmetric(matrix: ca.SX, rhs: ca.SX) -> ca.SX:
    """Solve ``matrix x = rhs`` for a small symmetric positive-definite SX matrix (LDL^T, no pivoting)."""
    size = matrix.size1()
    lower = [[ca.SX(float(i == j)) for j in range(size)] for i in range(size)]
    diagonal: list[ca.SX] = []
    for j in range(size):
        d_j = matrix[j, j] - sum((lower[j][k] ** 2 * diagonal[k] for k in range(j)), ca.SX(0))
        diagonal.append(d_j)
        for i in range(j + 1, size):
            off = matrix[i, j] - sum((lower[i][k] * lower[j][k] * diagonal[k] for k in range(j)), ca.SX(0))
            lower[i][j] = off / d_j
    forward: list[ca.SX] = []
    for i in range(size):
        forward.append(rhs[i] - sum((lower[i][k] * forward[k] for k in range(i)), ca.SX(0)))
    solution: list[ca.SX] = [ca.SX(0)] * size
    for i in reversed(range(size)):
        back = sum((lower[k][i] * solution[k] for k in range(i + 1, size)), ca.SX(0))
        solution[i] = forward[i] / diagonal[i] - back
    return ca.vertcat(*solution)


def _valid_identifier(name: str) -> str:
    return re.sub(r"\W", "_", name)


# --------------------------------------------------------------------------
# The symbolic model.
# --------------------------------------------------------------------------


class SymbolicModel:
    """CasADi SX twin of a ``pinocchio.Model`` with Pinocchio's q/v layout.

    Every method returns a cached ``casadi.Function`` built from SX.  Inputs:
    ``q`` [nq] (free-flyer quaternion x y z w, assumed normalised), ``v`` [nv]
    and ``a`` [nv] in Pinocchio's convention (free-flyer velocity in the LOCAL
    base frame, linear first), ``tau`` [nv] generalized forces (N, N m).
    """

    def __init__(self, model: pin.Model) -> None:
        self._model = pin.Model(model)
        self._joints = [None] + [_joint_from_model(self._model, i) for i in range(1, self._model.njoints)]
        self._functions: dict[str, ca.Function] = {}

    @property
    def nq(self) -> int:
        """Configuration dimension."""
        return int(self._model.nq)

    @property
    def nv(self) -> int:
        """Tangent (velocity) dimension."""
        return int(self._model.nv)

    @property
    def frame_names(self) -> tuple[str, ...]:
        """Names of all frames of the model, in Pinocchio order."""
        return tuple(frame.name for frame in self._model.frames)

    # ----- public functions -------------------------------------------------

    def rnea(self) -> ca.Function:
        """(q, v, a) -> tau [nv]: inverse dynamics including ``model.gravity``."""
        return self._cached("rnea", lambda: self._build_inverse_dynamics("rnea", with_fext=False))

    def rnea_fext(self) -> ca.Function:
        """(q, v, a, fext[6, njoints-1]) -> tau; column j-1 is the force on joint j's body in its LOCAL frame."""
        return self._cached("rnea_fext", lambda: self._build_inverse_dynamics("rnea_fext", with_fext=True))

    def aba(self) -> ca.Function:
        """(q, v, tau) -> a [nv]: Featherstone articulated-body forward dynamics."""
        return self._cached("aba", lambda: self._build_forward_dynamics("aba", with_fext=False))

    def aba_fext(self) -> ca.Function:
        """(q, v, tau, fext[6, njoints-1]) -> a; fext as in :meth:`rnea_fext`."""
        return self._cached("aba_fext", lambda: self._build_forward_dynamics("aba_fext", with_fext=True))

    def crba(self) -> ca.Function:
        """(q) -> M [nv, nv]: full symmetric joint-space inertia matrix (composite rigid bodies)."""
        return self._cached("crba", self._build_crba)

    def gravity(self) -> ca.Function:
        """(q) -> g [nv]: generalized gravity, equal to rnea(q, 0, 0)."""
        return self._cached("gravity", self._build_gravity)

    def nonlinear_effects(self) -> ca.Function:
        """(q, v) -> rnea(q, v, 0) [nv]: Coriolis, centrifugal and gravity terms."""
        return self._cached("nonlinear_effects", self._build_nonlinear_effects)

    def frame_placement(self, frame: str) -> ca.Function:
        """(q) -> (R [3,3], p [3] in m): placement oMf of ``frame`` in the world frame."""
        frame_id = self._frame_id(frame)
        return self._cached(f"frame_placement:{frame}", lambda: self._build_frame_placement(frame, frame_id))

    def frame_position(self, frame: str) -> ca.Function:
        """(q) -> p [3]: position of ``frame`` in the world frame (m)."""
        frame_id = self._frame_id(frame)
        return self._cached(f"frame_position:{frame}", lambda: self._build_frame_position(frame, frame_id))

    def integrate(self) -> ca.Function:
        """(q, v_dt) -> q_next, as ``pinocchio.integrate`` (free-flyer step via SE3 exp in the LOCAL frame)."""
        return self._cached("integrate", self._build_integrate)

    def com(self) -> ca.Function:
        """(q) -> c [3]: centre of mass in the world frame (m)."""
        return self._cached("com", self._build_com)

    def centroidal_momentum(self) -> ca.Function:
        """(q, v) -> h [6]: momentum about the COM in world axes, as ``pinocchio.computeCentroidalMomentum``.

        Linear (kg m/s) first, then angular (kg m^2/s).
        """
        return self._cached("centroidal_momentum", self._build_centroidal_momentum)

    # ----- helpers ----------------------------------------------------------

    def _cached(self, key: str, build: Callable[[], ca.Function]) -> ca.Function:
        if key not in self._functions:
            self._functions[key] = build()
        return self._functions[key]

    def _frame_id(self, frame: str) -> int:
        if not self._model.existFrame(frame):
            raise FrameNotFoundError(frame, self.frame_names)
        return int(self._model.getFrameId(frame))

    def _symbols(self) -> dict[str, ca.SX]:
        njoints = self._model.njoints
        return {
            "q": ca.SX.sym("q", self.nq),
            "v": ca.SX.sym("v", self.nv),
            "a": ca.SX.sym("a", self.nv),
            "tau": ca.SX.sym("tau", self.nv),
            "fext": ca.SX.sym("fext", 6, njoints - 1),
        }

    def _joint_range(self) -> range:
        return range(1, self._model.njoints)

    def _q_slice(self, q: ca.SX, joint_id: int) -> ca.SX:
        start = self._model.joints[joint_id].idx_q
        return q[start : start + self._joints[joint_id].nq]

    def _v_slice(self, v: ca.SX, joint_id: int) -> ca.SX:
        start = self._model.joints[joint_id].idx_v
        return v[start : start + self._joints[joint_id].nv]

    def _parent(self, joint_id: int) -> int:
        return int(self._model.parents[joint_id])

    def _local_placements(self, q: ca.SX) -> list[_Placement]:
        """liMi for every joint (index 0 is the universe identity)."""
        placements = [_Placement.identity()]
        for i in self._joint_range():
            joint_placement = _Placement.from_se3(self._model.jointPlacements[i])
            placements.append(joint_placement.compose(self._joints[i].transform(self._q_slice(q, i))))
        return placements

    def _world_placements(self, q: ca.SX) -> list[_Placement]:
        """oMi for every joint."""
        local = self._local_placements(q)
        world = [local[0]]
        for i in self._joint_range():
            world.append(world[self._parent(i)].compose(local[i]))
        return world

    def _body_inertia(self, joint_id: int) -> _RigidInertia:
        return _RigidInertia.from_pinocchio(self._model.inertias[joint_id])

    def _gravity_bias(self) -> ca.SX:
        """Root acceleration -g, a spatial motion in the world frame."""
        gravity = self._model.gravity
        return ca.SX(ca.DM(-np.concatenate([gravity.linear, gravity.angular])))

    def _body_velocities(self, local: list[_Placement], v: ca.SX) -> tuple[list[ca.SX], list[ca.SX]]:
        """Body spatial velocities and joint velocities S_i qd_i, in local frames."""
        velocities = [ca.SX.zeros(6)]
        joint_velocities = [ca.SX.zeros(6)]
        for i in self._joint_range():
            joint_velocity = ca.mtimes(self._joints[i].subspace, self._v_slice(v, i))
            parent_velocity = local[i].motion_to_child(velocities[self._parent(i)])
            velocities.append(parent_velocity + joint_velocity)
            joint_velocities.append(joint_velocity)
        return velocities, joint_velocities

    def _inverse_dynamics(self, q: ca.SX, v: ca.SX, a: ca.SX, fext: ca.SX | None) -> ca.SX:
        local = self._local_placements(q)
        velocities, joint_velocities = self._body_velocities(local, v)
        accelerations = [self._gravity_bias()]
        forces = [ca.SX.zeros(6)]
        for i in self._joint_range():
            joint = self._joints[i]
            acceleration = (
                local[i].motion_to_child(accelerations[self._parent(i)])
                + ca.mtimes(joint.subspace, self._v_slice(a, i))
                + _cross_motion(velocities[i], joint_velocities[i])
            )
            accelerations.append(acceleration)
            inertia = self._body_inertia(i)
            force = inertia.apply(acceleration) + _cross_force(velocities[i], inertia.apply(velocities[i]))
            if fext is not None:
                force = force - fext[:, i - 1]
            forces.append(force)
        torques: list[ca.SX] = [ca.SX()] * self._model.njoints
        for i in reversed(self._joint_range()):
            torques[i] = ca.mtimes(self._joints[i].subspace.T, forces[i])
            parent = self._parent(i)
            if parent > 0:
                forces[parent] = forces[parent] + local[i].force_to_parent(forces[i])
        return ca.vertcat(*[torques[i] for i in self._ordered_by_velocity_index()])

    def _ordered_by_velocity_index(self) -> list[int]:
        return sorted(self._joint_range(), key=lambda i: self._model.joints[i].idx_v)

    def _forward_dynamics(self, q: ca.SX, v: ca.SX, tau: ca.SX, fext: ca.SX | None) -> ca.SX:
        local = self._local_placements(q)
        velocities, joint_velocities = self._body_velocities(local, v)
        njoints = self._model.njoints
        bias_accelerations = [ca.SX.zeros(6)] * njoints
        articulated = [ca.SX.zeros(6, 6)] * njoints
        bias_forces = [ca.SX.zeros(6)] * njoints
        for i in self._joint_range():
            bias_accelerations[i] = _cross_motion(velocities[i], joint_velocities[i])
            inertia = self._body_inertia(i)
            articulated[i] = inertia.matrix()
            bias_forces[i] = _cross_force(velocities[i], inertia.apply(velocities[i]))
            if fext is not None:
                bias_forces[i] = bias_forces[i] - fext[:, i - 1]

        projected: list[ca.SX] = [ca.SX()] * njoints
        joint_bias: list[ca.SX] = [ca.SX()] * njoints
        for i in reversed(self._joint_range()):
            subspace = self._joints[i].subspace
            projected[i] = ca.mtimes(articulated[i], subspace)
            joint_bias[i] = self._v_slice(tau, i) - ca.mtimes(subspace.T, bias_forces[i])
            parent = self._parent(i)
            if parent == 0:
                continue
            gain = self._articulated_gain(projected[i], subspace)
            reduced = self._reduced_inertia(articulated[i], gain, projected[i], subspace)
            passed_force = bias_forces[i] + ca.mtimes(reduced, bias_accelerations[i]) + ca.mtimes(gain, joint_bias[i])
            articulated[parent] = articulated[parent] + local[i].articulated_to_parent(reduced)
            bias_forces[parent] = bias_forces[parent] + local[i].force_to_parent(passed_force)

        accelerations = [self._gravity_bias()] + [ca.SX()] * (njoints - 1)
        joint_accelerations: list[ca.SX] = [ca.SX()] * njoints
        for i in self._joint_range():
            subspace = self._joints[i].subspace
            acceleration = local[i].motion_to_child(accelerations[self._parent(i)]) + bias_accelerations[i]
            rhs = joint_bias[i] - ca.mtimes(projected[i].T, acceleration)
            joint_accelerations[i] = _solve_symmetric(ca.mtimes(subspace.T, projected[i]), rhs)
            accelerations[i] = acceleration + ca.mtimes(subspace, joint_accelerations[i])
        return ca.vertcat(*[joint_accelerations[i] for i in self._ordered_by_velocity_index()])

    @staticmethod
    def _reduced_inertia(articulated: ca.SX, gain: ca.SX, projected: ca.SX, subspace: ca.DM) -> ca.SX:
        """I^A - U D^-1 U^T; rows and columns along coordinate-axis subspace directions are exactly zero."""
        full = articulated - ca.mtimes(gain, projected.T)
        annihilated = {k for k in range(6) if any(abs(float(subspace[k, c])) == 1.0 for c in range(subspace.size2()))}
        return _symmetric(lambda r, c: ca.SX(0) if r in annihilated or c in annihilated else full[r, c], 6)

    @staticmethod
    def _articulated_gain(projected: ca.SX, subspace: ca.DM) -> ca.SX:
        """U D^-1 with U = I^A S and D = S^T U (symmetric)."""
        joint_inertia = ca.mtimes(subspace.T, projected)
        if joint_inertia.shape == (1, 1):
            return projected / joint_inertia
        rows = [_solve_symmetric(joint_inertia, projected[r, :].T) for r in range(projected.size1())]
        return ca.horzcat(*rows).T

    def _mass_matrix(self, q: ca.SX) -> ca.SX:
        local = self._local_placements(q)
        composite = [_RigidInertia(ca.SX(0), ca.SX.zeros(3), ca.SX.zeros(3, 3))] + [
            self._body_inertia(i) for i in self._joint_range()
        ]
        blocks: dict[tuple[int, int], ca.SX] = {}
        for i in reversed(self._joint_range()):
            subspace_i = self._joints[i].subspace
            forces = ca.horzcat(*[composite[i].apply(subspace_i[:, k]) for k in range(subspace_i.size2())])
            blocks[i, i] = _symmetric(lambda r, c, s=subspace_i, f=forces: ca.mtimes(s[:, r].T, f[:, c]),
                                      subspace_i.size2())
            ancestor = i
            while self._parent(ancestor) > 0:
                forces = local[ancestor].forces_to_parent(forces)
                ancestor = self._parent(ancestor)
                blocks[ancestor, i] = ca.mtimes(self._joints[ancestor].subspace.T, forces)
                blocks[i, ancestor] = blocks[ancestor, i].T
            parent = self._parent(i)
            if parent > 0:
                composite[parent] = composite[parent] + local[i].inertia_to_parent(composite[i])
        return self._assemble_blocks(blocks)

    def _assemble_blocks(self, blocks: dict[tuple[int, int], ca.SX]) -> ca.SX:
        order = self._ordered_by_velocity_index()
        rows = []
        for i in order:
            nv_i = self._joints[i].nv
            row = [blocks.get((i, j), ca.SX.zeros(nv_i, self._joints[j].nv)) for j in order]
            rows.append(ca.horzcat(*row))
        return ca.vertcat(*rows)

    # ----- builders ---------------------------------------------------------

    def _build_inverse_dynamics(self, name: str, with_fext: bool) -> ca.Function:
        s = self._symbols()
        fext = s["fext"] if with_fext else None
        tau = self._inverse_dynamics(s["q"], s["v"], s["a"], fext)
        inputs = [s["q"], s["v"], s["a"]] + ([s["fext"]] if with_fext else [])
        names = ["q", "v", "a"] + (["fext"] if with_fext else [])
        return ca.Function(name, inputs, [tau], names, ["tau"])

    def _build_forward_dynamics(self, name: str, with_fext: bool) -> ca.Function:
        s = self._symbols()
        fext = s["fext"] if with_fext else None
        acceleration = self._forward_dynamics(s["q"], s["v"], s["tau"], fext)
        inputs = [s["q"], s["v"], s["tau"]] + ([s["fext"]] if with_fext else [])
        names = ["q", "v", "tau"] + (["fext"] if with_fext else [])
        return ca.Function(name, inputs, [acceleration], names, ["a"])

    def _build_crba(self) -> ca.Function:
        q = self._symbols()["q"]
        return ca.Function("crba", [q], [self._mass_matrix(q)], ["q"], ["M"])

    def _build_gravity(self) -> ca.Function:
        q = self._symbols()["q"]
        zero = ca.SX.zeros(self.nv)
        return ca.Function("gravity", [q], [self._inverse_dynamics(q, zero, zero, None)], ["q"], ["g"])

    def _build_nonlinear_effects(self) -> ca.Function:
        s = self._symbols()
        effects = self._inverse_dynamics(s["q"], s["v"], ca.SX.zeros(self.nv), None)
        return ca.Function("nonlinear_effects", [s["q"], s["v"]], [effects], ["q", "v"], ["nle"])

    def _frame_world_placement(self, q: ca.SX, frame_id: int) -> _Placement:
        frame = self._model.frames[frame_id]
        world = self._world_placements(q)
        return world[frame.parentJoint].compose(_Placement.from_se3(frame.placement))

    def _build_frame_placement(self, frame: str, frame_id: int) -> ca.Function:
        q = self._symbols()["q"]
        placement = self._frame_world_placement(q, frame_id)
        name = f"frame_placement_{_valid_identifier(frame)}"
        return ca.Function(name, [q], [placement.rotation, placement.translation], ["q"], ["R", "p"])

    def _build_frame_position(self, frame: str, frame_id: int) -> ca.Function:
        q = self._symbols()["q"]
        placement = self._frame_world_placement(q, frame_id)
        name = f"frame_position_{_valid_identifier(frame)}"
        return ca.Function(name, [q], [placement.translation], ["q"], ["p"])

    def _build_integrate(self) -> ca.Function:
        s = self._symbols()
        q, dv = s["q"], s["v"]
        pieces = sorted(
            (self._model.joints[i].idx_q, self._joints[i].integrate(self._q_slice(q, i), self._v_slice(dv, i)))
            for i in self._joint_range()
        )
        q_next = ca.vertcat(*[piece for _, piece in pieces])
        return ca.Function("integrate", [q, dv], [q_next], ["q", "v_dt"], ["q_next"])

    def _com_expression(self, world: list[_Placement]) -> ca.SX:
        weighted = ca.SX.zeros(3)
        total_mass = 0.0
        for i in self._joint_range():
            inertia = self._model.inertias[i]
            weighted = weighted + float(inertia.mass) * world[i].apply_point(ca.SX(ca.DM(inertia.lever)))
            total_mass += float(inertia.mass)
        return weighted / total_mass

    def _build_com(self) -> ca.Function:
        q = self._symbols()["q"]
        return ca.Function("com", [q], [self._com_expression(self._world_placements(q))], ["q"], ["com"])

    def _build_centroidal_momentum(self) -> ca.Function:
        s = self._symbols()
        q, v = s["q"], s["v"]
        local = self._local_placements(q)
        world = self._world_placements(q)
        velocities, _ = self._body_velocities(local, v)
        momentum = ca.SX.zeros(6)
        for i in self._joint_range():
            momentum = momentum + world[i].force_to_parent(self._body_inertia(i).apply(velocities[i]))
        com = self._com_expression(world)
        about_com = ca.vertcat(_lin(momentum), _ang(momentum) - ca.cross(com, _lin(momentum)))
        return ca.Function("centroidal_momentum", [q, v], [about_com], ["q", "v"], ["h"])


def configuration_rate(floating: bool, q: ca.SX, v: ca.SX) -> ca.SX:
    """dq/dt (nq,) for velocity ``v`` (nv,): ``v`` itself for a model of 1-DOF joints;
    with a free-flyer first (``q = [x y z qx qy qz qw ...]``, ``v`` linear then angular in
    the LOCAL frame), ``ṗ = R v_lin`` and ``q̇uat = ½ quat ⊗ (0, ω)``."""
    if not floating:
        return v
    x, y, z, w = q[3], q[4], q[5], q[6]
    rotation = ca.vertcat(
        ca.horzcat(1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)),
        ca.horzcat(2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)),
        ca.horzcat(2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)))
    wx, wy, wz = v[3], v[4], v[5]
    quat_rate = 0.5 * ca.vertcat(w * wx + y * wz - z * wy, w * wy + z * wx - x * wz,
                                 w * wz + x * wy - y * wx, -x * wx - y * wy - z * wz)
    return ca.vertcat(ca.mtimes(rotation, v[:3]), quat_rate, v[6:])
