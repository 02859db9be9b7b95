"""Spatial algebra in CasADi SX: 6-vectors ``[linear; angular]``, placements, rigid inertias.

Conventions follow Pinocchio: a spatial motion or force is ``[linear; angular]``
(m/s and rad/s, or N and N m), a placement maps child coordinates to parent
coordinates (``x_parent = R x_child + p``, p in m), an inertia is mass (kg),
first moment (kg m) and rotational inertia about the frame origin (kg m^2).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np
import pinocchio as pin

__all__ = ["Placement", "RigidInertia", "ang", "cross_force", "cross_motion", "lin", "numeric_skew", "skew",
           "solve_symmetric", "symmetric"]


def lin(x: ca.SX) -> ca.SX:
    """Linear part (first 3 entries) of a spatial 6-vector."""
    return x[0:3]


def ang(x: ca.SX) -> ca.SX:
    """Angular part (last 3 entries) of a spatial 6-vector."""
    return x[3:6]


def skew(p: ca.SX) -> ca.SX:
    """Skew matrix ``[p]x`` (3, 3) of a symbolic 3-vector."""
    zero = ca.SX(0)
    return ca.vertcat(
        ca.horzcat(zero, -p[2], p[1]),
        ca.horzcat(p[2], zero, -p[0]),
        ca.horzcat(-p[1], p[0], zero),
    )


def cross_motion(v: ca.SX, m: ca.SX) -> ca.SX:
    """Spatial motion cross product ``v x m``."""
    return ca.vertcat(
        ca.cross(ang(v), lin(m)) + ca.cross(lin(v), ang(m)),
        ca.cross(ang(v), ang(m)),
    )


def cross_force(v: ca.SX, f: ca.SX) -> ca.SX:
    """Spatial motion-force cross product ``v x* f``."""
    return ca.vertcat(
        ca.cross(ang(v), lin(f)),
        ca.cross(ang(v), ang(f)) + ca.cross(lin(v), lin(f)),
    )


def symmetric(entry: Callable[[int, int], ca.SX], size: int) -> ca.SX:
    """Symmetric matrix built from its upper triangle ``entry(i, j)``, ``i <= j``."""
    upper = {(i, j): entry(i, j) for i in range(size) for j in range(i, size)}
    rows = [ca.horzcat(*[upper[min(i, j), max(i, j)] for j in range(size)]) for i in range(size)]
    return ca.vertcat(*rows)


def _congruence(rotation: ca.SX, block: ca.SX) -> ca.SX:
    """``R S R^T`` for symmetric ``S``, computing the upper triangle only."""
    left = ca.mtimes(rotation, block)
    return symmetric(lambda i, j: ca.dot(left[i, :].T, rotation[j, :].T), 3)


def numeric_skew(p: np.ndarray) -> np.ndarray:
    """Skew matrix ``[p]x`` (3, 3) of a numeric 3-vector."""
    return np.array([[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]])


def solve_symmetric(matrix: ca.SX, rhs: ca.SX) -> ca.SX:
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


@dataclass(frozen=True)
class Placement:
    """Rigid transform ``x_parent = R x_child + p`` (rotation R, translation p in m)."""

    rotation: ca.SX
    translation: ca.SX

    @staticmethod
    def from_se3(placement: pin.SE3) -> Placement:
        return Placement(ca.SX(ca.sparsify(ca.DM(placement.rotation))), ca.SX(ca.DM(placement.translation)))

    @staticmethod
    def identity() -> Placement:
        return Placement(ca.SX.eye(3), ca.SX.zeros(3))

    def compose(self, child: Placement) -> Placement:
        return Placement(
            ca.mtimes(self.rotation, child.rotation),
            self.translation + ca.mtimes(self.rotation, child.translation),
        )

    def apply_point(self, point: ca.SX) -> ca.SX:
        return self.translation + ca.mtimes(self.rotation, point)

    def motion_to_child(self, m: ca.SX) -> ca.SX:
        rotation_t = self.rotation.T
        linear = lin(m) - ca.cross(self.translation, ang(m))
        return ca.vertcat(ca.mtimes(rotation_t, linear), ca.mtimes(rotation_t, ang(m)))

    def force_to_parent(self, f: ca.SX) -> ca.SX:
        linear = ca.mtimes(self.rotation, lin(f))
        angular = ca.mtimes(self.rotation, ang(f)) + ca.cross(self.translation, linear)
        return ca.vertcat(linear, angular)

    def forces_to_parent(self, forces: ca.SX) -> ca.SX:
        return ca.horzcat(*[self.force_to_parent(forces[:, k]) for k in range(forces.size2())])

    def inertia_to_parent(self, inertia: RigidInertia) -> RigidInertia:
        rotated_h = ca.mtimes(self.rotation, inertia.first_moment)
        p = self.translation
        shift = symmetric(
            lambda i, j: (
                (ca.dot(rotated_h, p) * 2 + inertia.mass * ca.dot(p, p)) * float(i == j)
                - rotated_h[i] * p[j]
                - p[i] * rotated_h[j]
                - inertia.mass * p[i] * p[j]
            ),
            3,
        )
        return RigidInertia(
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
        p_hat = skew(self.translation)
        p_lin_lin = ca.mtimes(p_hat, lin_lin)
        p_lin_ang = ca.mtimes(p_hat, lin_ang)
        new_lin_ang = lin_ang + p_lin_lin.T
        new_ang_ang = symmetric(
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
class RigidInertia:
    """Rigid-body inertia in one frame.

    Mass (kg), first moment ``m c`` (kg m) and rotational inertia about the
    frame origin (kg m^2).
    """

    mass: ca.SX
    first_moment: ca.SX
    rotational: ca.SX

    @staticmethod
    def from_pinocchio(inertia: pin.Inertia) -> RigidInertia:
        mass = float(inertia.mass)
        lever = np.asarray(inertia.lever, dtype=float)
        hat = numeric_skew(lever)
        about_origin = np.asarray(inertia.inertia, dtype=float) - mass * hat @ hat
        return RigidInertia(ca.SX(mass), ca.SX(ca.DM(mass * lever)), ca.SX(ca.DM(about_origin)))

    def __add__(self, other: RigidInertia) -> RigidInertia:
        return RigidInertia(
            self.mass + other.mass,
            self.first_moment + other.first_moment,
            self.rotational + other.rotational,
        )

    def apply(self, m: ca.SX) -> ca.SX:
        """Momentum ``I m`` of motion ``m``."""
        linear = self.mass * lin(m) - ca.cross(self.first_moment, ang(m))
        angular = ca.mtimes(self.rotational, ang(m)) + ca.cross(self.first_moment, lin(m))
        return ca.vertcat(linear, angular)

    def matrix(self) -> ca.SX:
        h_hat = skew(self.first_moment)
        return ca.vertcat(
            ca.horzcat(self.mass * ca.SX.eye(3), -h_hat),
            ca.horzcat(h_hat, self.rotational),
        )

