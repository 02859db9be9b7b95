"""The free-floating base along a path: poses on SE(3), by Pinocchio's free-flyer joint.

A pose is Pinocchio's free-flyer configuration (position in m, then the quaternion
x y z w), shape (7,); a base velocity is in the base's local frame, shape (6,).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin


def _free_flyer() -> pin.Model:
    model = pin.Model()
    model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "base")
    return model


FREE_FLYER = _free_flyer()
"""A model of the base's free-flyer joint alone (never modified)."""


def integrate_base(start_pose: np.ndarray, s: np.ndarray, rate: np.ndarray) -> np.ndarray:
    """Poses (K, 7) at path positions ``s`` (K,) rad from ``start_pose`` (7,) at ``s[0]``, for the
    base velocity per unit path speed ``rate`` (K, 6) (local frame, per rad): the trapezoid rule on
    SE(3)."""
    poses = np.empty((s.size, 7))
    poses[0] = start_pose
    ds = np.diff(s)
    for k in range(s.size - 1):
        poses[k + 1] = pin.integrate(FREE_FLYER, poses[k], 0.5 * ds[k] * (rate[k] + rate[k + 1]))
    return poses


def interpolate_poses(start: np.ndarray, end: np.ndarray, fraction: np.ndarray) -> np.ndarray:
    """Poses (K, 7) a ``fraction`` (K,) in [0, 1] of the way from ``start`` to ``end`` (K, 7) on
    the SE(3) geodesic (``pinocchio.interpolate``, ~1.3 µs a pose)."""
    poses = [pin.interpolate(FREE_FLYER, a, b, float(w)) for a, b, w in zip(start, end, fraction)]
    return np.array(poses).reshape(-1, 7)
