"""Overhead suspension arms: geometry, Pinocchio model, closed-form IK, inverse dynamics.

Each suspension arm is a planar R-P-R-P chain in the horizontal plane z = H_s
(paper Sec. III.B, Fig. 6, Eqs. 15-26).  Joints, in order: φ_L1 (rad), d_sL1 (m),
φ_L2 (rad), d_sL2 (m).

Frames.  The paper's suspension frame Σs has the horizontal coordinates (Y, Z).
A Σs point (Y, Z) lies in the world frame W (z up, gravity -z) at

    (x, y) = (mount.x_m, mount.y_m) + Rz(mount.yaw_rad) · (±Y, Z),   z = H_s,

with Rz(ψ) = [[cos ψ, -sin ψ], [sin ψ, cos ψ]] and -Y for a mirrored mount (a
left-handed Σs: the mirror image of the arm about Σs's Z axis, so equal joint values
give mirrored suspension points).  This is the only Σs → W map of the package.  With
the default yaw -π/2, Σs +Z is W +x, so at φ_L1 = 0 the suspension arm points along
W +x; a positive joint angle turns about W +z (about W -z on a mirrored mount).

Geometry in Σs, with the prismatic direction e(φ) = (-sin φ, cos φ) and the lateral
offset direction n(φ) = (-cos φ, -sin φ):

- o1 = (-C_sL2, C_s1), the axis of φ_L1;
- p1 = o1 + d_sL1·e(φ_L1) + C_sL3·n(φ_L1), suspension point 1 (above J3), Eq. 15;
- o2 = o1 + (d_sL1 + δ_L)·e(φ_L1) - C_sL4·n(φ_L1), the axis of φ_L2;
- p2 = o2 + d_sL2·e(φ_12) + C_sL5·n(φ_12), φ_12 = φ_L1 + φ_L2, suspension point 2
  (above J5).  This is Eq. 20 with its misprints corrected: C_s1 for C_sL2 in the
  Z row, d_sL = d_sL1 + δ_L, the absolute angle φ_12 of the second beam, and the
  C_sL5 term perpendicular to the second prismatic axis (as Eqs. 23-24 require).

Inverse kinematics (Eqs. 16-17, 23-24): with (y, z) = p - o and r² = y² + z²,
d = sqrt(r² - C²) and φ + α = atan2(-y, z), α = atan2(C, d).  The atan2 form equals
Eq. 16, φ = asin(-C/r) - asin(y/r), wherever Eq. 16 is defined (|φ + α| ≤ π/2) and
stays valid on the whole circle; angles are wrapped to (-π, π].

Wire forces on a suspension arm are given in W, in N, at the suspension points: a
wire pulls its suspension point down towards its gimbal.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from typing import Any

import casadi
import numpy as np
import pinocchio as pin

from dynamics.errors import SuspensionReachError
from dynamics.params import STANDARD_GRAVITY, RigParams, SuspensionArmParams, SuspensionMount

ARM_NAMES = ("left", "right")
JOINT_SUFFIXES = ("phi_L1", "d_sL1", "phi_L2", "d_sL2")
POSITION_UNITS = ("rad", "m", "rad", "m")
FORCE_UNITS = ("N·m", "N", "N·m", "N")
JOINT_POINT = (1, 1, 2, 2)
"""The suspension point each joint serves."""

CARRIAGE_SIDE_M = 0.1
"""Side of the cubic carriages for their inertia in m; assumed (nearly point masses)."""

LIMIT_TOLERANCE = 1e-9
"""Slack (rad or m) allowed beyond a joint range before IK raises, for round-off at a bound."""


@dataclass(frozen=True)
class _Ops:
    """Math functions of one backend (NumPy arrays or CasADi expressions)."""

    sqrt: Callable[[Any], Any]
    atan2: Callable[[Any, Any], Any]
    sin: Callable[[Any], Any]
    cos: Callable[[Any], Any]


_NUMPY = _Ops(np.sqrt, np.arctan2, np.sin, np.cos)
_CASADI = _Ops(casadi.sqrt, casadi.atan2, casadi.sin, casadi.cos)


def _wrap(angle: Any, ops: _Ops) -> Any:
    """Angle wrapped to (-π, π] in rad."""
    return ops.atan2(ops.sin(angle), ops.cos(angle))


def _offset_prismatic_ik(y: Any, z: Any, offset: float, ops: _Ops) -> tuple[Any, Any]:
    """Unwrapped absolute angle (rad) and extension (m) of a prismatic axis with lateral
    offset C whose point lies at (y, z) from the axis of rotation (Eqs. 16-17)."""
    d = ops.sqrt(y * y + z * z - offset * offset)
    return ops.atan2(-y, z) - ops.atan2(offset, d), d


def _axis_directions(phi: float) -> tuple[np.ndarray, np.ndarray]:
    """Prismatic direction e(φ) and lateral offset direction n(φ) in Σs."""
    return (np.array([-math.sin(phi), math.cos(phi)]),
            np.array([-math.cos(phi), -math.sin(phi)]))


def _rod_inertia(mass_kg: float, length_m: float) -> pin.Inertia:
    """Thin uniform rod along the local +y from the origin."""
    transverse = mass_kg * length_m**2 / 12.0
    return pin.Inertia(mass_kg, np.array([0.0, length_m / 2.0, 0.0]),
                       np.diag([transverse, 0.0, transverse]))


def _carriage_inertia(mass_kg: float, lateral_m: float) -> pin.Inertia:
    """Small cube of side CARRIAGE_SIDE_M centred at the local (-lateral, 0, 0)."""
    side = CARRIAGE_SIDE_M
    centre = pin.SE3(np.eye(3), np.array([-lateral_m, 0.0, 0.0]))
    return pin.Inertia.FromBox(mass_kg, side, side, side).se3Action(centre)


@dataclass(frozen=True)
class SuspensionArm:
    """One suspension arm of the rig, placed in W by its mount at height ``height_m``.

    ``model`` is its fixed-base Pinocchio model in W (RZ, PY, RZ, PY joints; each
    joint's local y is the prismatic direction e, local -x the offset direction n).
    """

    params: SuspensionArmParams
    mount: SuspensionMount
    height_m: float
    name: str
    gravity_m_s2: float = STANDARD_GRAVITY
    model: pin.Model = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.name not in ARM_NAMES:
            raise ValueError(f"SuspensionArm.name = {self.name!r}: must be one of {ARM_NAMES}")
        if not (math.isfinite(self.height_m) and self.height_m > 0.0):
            raise ValueError(f"SuspensionArm.height_m = {self.height_m!r}: must be finite and > 0")
        object.__setattr__(self, "model", self._build_model())

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Full joint names, in q order."""
        return tuple(f"{self.name}/{suffix}" for suffix in JOINT_SUFFIXES)

    @property
    def joint_units(self) -> tuple[str, ...]:
        """Each joint's unit in joint order: "rad" (revolute) or "m" (prismatic)."""
        return tuple("rad" if "JointModelR" in joint.shortname() else "m" for joint in list(self.model.joints)[1:])

    @property
    def frame_names(self) -> tuple[str, str]:
        """Names of the suspension-point frames 1 and 2."""
        return (f"{self.name}/suspension_point_1", f"{self.name}/suspension_point_2")

    @property
    def origin_W(self) -> np.ndarray:
        """Axis of φ_L1 (o1) in W at the suspension height, m, shape (3,)."""
        p = self.params
        return self._sigma_to_world(np.array([[-p.c_sl2_m, p.c_s1_m]]))[0]

    # --- frames -----------------------------------------------------------------

    @property
    def _side(self) -> float:
        """-1 on a mirrored mount (Σs's Y reflected), else +1."""
        return -1.0 if self.mount.mirrored else 1.0

    def _rotation(self) -> np.ndarray:
        """The linear part of the Σs → W map, Rz(yaw)·diag(side, 1)."""
        c, s = math.cos(self.mount.yaw_rad), math.sin(self.mount.yaw_rad)
        return np.array([[c * self._side, -s], [s * self._side, c]])

    def _sigma_to_world(self, yz: np.ndarray) -> np.ndarray:
        """Σs points (K, 2) in m → W points (K, 3) in m."""
        xy = np.array([self.mount.x_m, self.mount.y_m]) + yz @ self._rotation().T
        return np.column_stack([xy, np.full(len(xy), self.height_m)])

    def _world_to_sigma(self, x: Any, y: Any) -> tuple[Any, Any]:
        """W horizontal coordinates (m) → Σs (Y, Z) in m; NumPy or CasADi."""
        c, s = math.cos(self.mount.yaw_rad), math.sin(self.mount.yaw_rad)
        dx, dy = x - self.mount.x_m, y - self.mount.y_m
        return self._side * (c * dx + s * dy), -s * dx + c * dy

    # --- model ------------------------------------------------------------------

    def _build_model(self) -> pin.Model:
        p = self.params
        model = pin.Model()
        model.name = f"{self.name}_suspension_arm"
        model.gravity = pin.Motion(np.array([0.0, 0.0, -self.gravity_m_s2]), np.zeros(3))
        yaw = pin.SE3(pin.utils.rotate("z", self.mount.yaw_rad), self.origin_W)
        side = self._side
        joint_3 = pin.SE3(np.eye(3), np.array([side * p.c_sl4_m, p.delta_l_m, 0.0]))
        placements = (yaw, pin.SE3.Identity(), joint_3, pin.SE3.Identity())
        turn = pin.JointModelRevoluteUnaligned(0.0, 0.0, -1.0) if self.mount.mirrored else pin.JointModelRZ()
        joint_models = (turn, pin.JointModelPY(), turn, pin.JointModelPY())
        parent = 0
        for i, (name, jm, placement) in enumerate(zip(self.joint_names, joint_models, placements)):
            parent = model.addJoint(parent, jm, placement, name,
                                    np.array([p.force_limits[i]]), np.array([p.speed_limits[i]]),
                                    np.array([p.lower[i]]), np.array([p.upper[i]]))
        m = p.beam_masses_kg
        bodies = (_rod_inertia(m[0], p.beam_lengths_m[0]), _carriage_inertia(m[1], side * p.c_sl3_m),
                  _rod_inertia(m[2], p.beam_lengths_m[1]), _carriage_inertia(m[3], side * p.c_sl5_m))
        for joint_id, inertia in enumerate(bodies, start=1):
            model.appendBodyToJoint(joint_id, inertia, pin.SE3.Identity())
        for frame_name, joint_id, lateral in zip(self.frame_names, (2, 4), (p.c_sl3_m, p.c_sl5_m)):
            model.addFrame(pin.Frame(frame_name, joint_id,
                                     pin.SE3(np.eye(3), np.array([-side * lateral, 0.0, 0.0])),
                                     pin.FrameType.OP_FRAME))
        return model

    # --- kinematics -------------------------------------------------------------

    def _sigma_points(self, q: np.ndarray) -> np.ndarray:
        """Suspension points 1 and 2 in Σs, m, shape (2, 2), closed form."""
        p = self.params
        phi1, d1, phi2, d2 = q
        phi12 = phi1 + phi2
        e1, n1 = _axis_directions(phi1)
        e2, n2 = _axis_directions(phi12)
        o1 = np.array([-p.c_sl2_m, p.c_s1_m])
        o2 = o1 + (d1 + p.delta_l_m) * e1 - p.c_sl4_m * n1
        return np.array([o1 + d1 * e1 + p.c_sl3_m * n1, o2 + d2 * e2 + p.c_sl5_m * n2])

    def forward_kinematics(self, q: np.ndarray) -> np.ndarray:
        """Suspension points 1 and 2 in W, m, shape (2, 3), for joints q (rad, m, rad, m)."""
        return self._sigma_to_world(self._sigma_points(self._vector(q, "q")))

    def _ik_sigma(self, x1: Any, y1: Any, x2: Any, y2: Any, ops: _Ops) -> tuple[Any, ...]:
        """IK from W x-y of points 1, 2: (φ_L1, d_sL1, φ_L2, d_sL2, r1, r2); NumPy or CasADi."""
        p = self.params
        Y1, Z1 = self._world_to_sigma(x1, y1)
        Y2, Z2 = self._world_to_sigma(x2, y2)
        u1, w1 = Y1 + p.c_sl2_m, Z1 - p.c_s1_m
        phi1_abs, d1 = _offset_prismatic_ik(u1, w1, p.c_sl3_m, ops)
        phi1 = _wrap(phi1_abs, ops)
        reach = d1 + p.delta_l_m
        s1, c1 = ops.sin(phi1), ops.cos(phi1)
        u2 = Y2 + p.c_sl2_m + reach * s1 - p.c_sl4_m * c1
        w2 = Z2 - p.c_s1_m - reach * c1 - p.c_sl4_m * s1
        phi12, d2 = _offset_prismatic_ik(u2, w2, p.c_sl5_m, ops)
        phi2 = _wrap(phi12 - phi1, ops)
        return phi1, d1, phi2, d2, ops.sqrt(u1 * u1 + w1 * w1), ops.sqrt(u2 * u2 + w2 * w2)

    def inverse_kinematics_series(self, points_W: np.ndarray) -> np.ndarray:
        """Joints (K, 4) placing the suspension points above ``points_W`` (K, 2, 3 or 2) in m.

        z is ignored.  Raises SuspensionReachError, naming the sample, for the first
        failing sample.
        """
        pts = np.asarray(points_W, dtype=float)
        if pts.ndim != 3 or pts.shape[1] != 2 or pts.shape[2] not in (2, 3):
            raise ValueError(f"points_W has shape {pts.shape}: expected (K, 2, 3) or (K, 2, 2)")
        return self._solve(pts, series=True)

    def inverse_kinematics(self, points_W: np.ndarray) -> np.ndarray:
        """Joints (4,) (rad, m, rad, m) placing suspension points 1, 2 above ``points_W`` (2, 3).

        z is ignored; (2, 2) x-y points are accepted.  Raises SuspensionReachError.
        """
        pts = np.asarray(points_W, dtype=float)
        if pts.shape not in ((2, 3), (2, 2)):
            raise ValueError(f"points_W has shape {pts.shape}: expected (2, 3) or (2, 2)")
        return self._solve(pts[None], series=False)[0]

    def inverse_kinematics_symbolic(self, p1_xy: Any, p2_xy: Any) -> Any:
        """CasADi 4-vector (φ_L1, d_sL1, φ_L2, d_sL2) of the IK for W x-y points p1, p2 (m).

        ``p1_xy``, ``p2_xy``: CasADi SX or MX 2-vectors.
        No reach or range checks: the caller constrains them.
        """
        q = self._ik_sigma(p1_xy[0], p1_xy[1], p2_xy[0], p2_xy[1], _CASADI)[:4]
        return casadi.vertcat(*q)

    def _solve(self, pts: np.ndarray, series: bool) -> np.ndarray:
        """Numeric IK of (K, 2, ≥2) W points with reach and range checks."""
        if not np.all(np.isfinite(pts[:, :, :2])):
            raise ValueError("points_W must be finite")
        with np.errstate(invalid="ignore"):
            *joints, r1, r2 = self._ik_sigma(pts[:, 0, 0], pts[:, 0, 1], pts[:, 1, 0], pts[:, 1, 1],
                                             _NUMPY)
        q = np.column_stack(joints)
        p = self.params
        masks: list[np.ndarray] = []
        errors: list[Callable[[int], SuspensionReachError]] = []
        for point, radius, offset in ((1, r1, p.c_sl3_m), (2, r2, p.c_sl5_m)):
            masks.append(offset - radius > 0.0)
            errors.append(partial(self._circle_error, pts, series, point, radius, offset))
            for joint in (2 * point - 2, 2 * point - 1):
                masks.append(p.lower[joint] - q[:, joint] > LIMIT_TOLERANCE)
                errors.append(partial(self._range_error, pts, series, q, joint, p.lower[joint]))
                masks.append(q[:, joint] - p.upper[joint] > LIMIT_TOLERANCE)
                errors.append(partial(self._range_error, pts, series, q, joint, p.upper[joint]))
        failures = np.column_stack(masks)
        bad = np.flatnonzero(failures.any(axis=1))
        if bad.size:
            k = int(bad[0])
            raise errors[int(np.flatnonzero(failures[k])[0])](k)
        return q

    def _circle_error(self, pts: np.ndarray, series: bool, point: int, radius: np.ndarray,
                      offset: float, k: int) -> SuspensionReachError:
        joint = self.joint_names[2 * point - 2]
        excess = offset - radius[k]
        target = pts[k, point - 1]
        return SuspensionReachError(
            f"{f'sample {k}: ' if series else ''}{self.name} suspension arm cannot reach "
            f"suspension point {point} at W ({target[0]:.4f}, {target[1]:.4f}) m: it lies "
            f"{excess:.4g} m inside the offset circle of radius {offset:.4g} m around the axis "
            f"of {joint} (distance {radius[k]:.4g} m)",
            arm=self.name, point=point, joint=joint, value=float(radius[k]), bound=offset,
            excess=float(excess), sample=k if series else None)

    def _range_error(self, pts: np.ndarray, series: bool, q: np.ndarray, joint: int, bound: float,
                     k: int) -> SuspensionReachError:
        name, unit, point = self.joint_names[joint], POSITION_UNITS[joint], JOINT_POINT[joint]
        lo, hi = self.params.lower[joint], self.params.upper[joint]
        value = q[k, joint]
        excess = abs(value - bound)
        target = pts[k, point - 1]
        return SuspensionReachError(
            f"{f'sample {k}: ' if series else ''}{self.name} suspension arm: joint {name} = "
            f"{value:.6g} {unit} for suspension point {point} at W ({target[0]:.4f}, "
            f"{target[1]:.4f}) m is outside its range [{lo:.6g}, {hi:.6g}] {unit} by "
            f"{excess:.4g} {unit}",
            arm=self.name, point=point, joint=name, value=float(value), bound=float(bound),
            excess=float(excess), sample=k if series else None)

    # --- dynamics ---------------------------------------------------------------

    def inverse_dynamics(self, q: np.ndarray, v: np.ndarray, a: np.ndarray,
                         wire_forces_W: np.ndarray | None = None) -> np.ndarray:
        """Actuator efforts (N·m, N, N·m, N) for joint positions, velocities, accelerations.

        ``wire_forces_W`` (2, 3): force in N, in W, that wire k applies at suspension
        point k.  A load F along +e at point 1 needs the d_sL1 actuator force -F·e.
        """
        q, v, a = (self._vector(x, n) for x, n in ((q, "q"), (v, "v"), (a, "a")))
        data = self.model.createData()
        if wire_forces_W is None:
            return pin.rnea(self.model, data, q, v, a).copy()
        forces = np.asarray(wire_forces_W, dtype=float)
        if forces.shape != (2, 3):
            raise ValueError(f"wire_forces_W has shape {forces.shape}: expected (2, 3)")
        pin.framesForwardKinematics(self.model, data, q)
        fext = [pin.Force.Zero() for _ in range(self.model.njoints)]
        for frame_name, force_W in zip(self.frame_names, forces):
            frame = self.model.frames[self.model.getFrameId(frame_name)]
            oMi = data.oMi[frame.parentJoint]
            force_local = oMi.rotation.T @ force_W
            point_local = frame.placement.translation
            fext[frame.parentJoint] += pin.Force(force_local, np.cross(point_local, force_local))
        return pin.rnea(self.model, data, q, v, a, fext).copy()

    def check_limits(self, q_series: np.ndarray, v_series: np.ndarray, a_series: np.ndarray,
                     force_series: np.ndarray) -> dict[str, float]:
        """Worst ratio per joint and limit over (K, 4) series; ≤ 1 means within the limit.

        Keys ``"<joint>/range"``, ``/speed``, ``/acceleration``, ``/force``.  The range
        ratio is |q - mid| / half-width of the range; the others are |value| / limit.
        """
        p = self.params
        lower, upper = np.array(p.lower), np.array(p.upper)
        mid, half = (upper + lower) / 2.0, (upper - lower) / 2.0
        series = {"range": (np.asarray(q_series, dtype=float) - mid, half),
                  "speed": (np.asarray(v_series, dtype=float), np.array(p.speed_limits)),
                  "acceleration": (np.asarray(a_series, dtype=float),
                                   np.array(p.acceleration_limits)),
                  "force": (np.asarray(force_series, dtype=float), np.array(p.force_limits))}
        ratios: dict[str, float] = {}
        for kind, (values, limits) in series.items():
            if values.ndim != 2 or values.shape[1] != 4:
                raise ValueError(f"{kind} series has shape {values.shape}: expected (K, 4)")
            worst = np.max(np.abs(values) / limits, axis=0)
            for joint, ratio in zip(self.joint_names, worst):
                ratios[f"{joint}/{kind}"] = float(ratio)
        return ratios

    @staticmethod
    def _vector(x: np.ndarray, name: str) -> np.ndarray:
        arr = np.asarray(x, dtype=float)
        if arr.shape != (4,):
            raise ValueError(f"{name} has shape {arr.shape}: expected (4,)")
        return arr


def suspension_arms(rig: RigParams) -> dict[str, SuspensionArm]:
    """The rig's "left" and "right" suspension arms."""
    mounts = {"left": rig.mount_left, "right": rig.mount_right}
    return {name: SuspensionArm(rig.suspension_arm, mount, rig.suspension_height_m, name,
                                rig.gravity_m_s2) for name, mount in mounts.items()}
