"""How the path kernel gives each limited quantity (:class:`planner.limits.Quantity`).

One entry per quantity, by its order in the timing of a path ``q(s)``:

- order 0 (:class:`PathQuantity`): its values along the path, whatever the timing; the
  retimer checks them before timing (:func:`planner.retime.check.check_path`);
- order 1 (:class:`SpeedQuantity`): ``y = f(r(s) ṡ)`` for a rate ``r(s)`` and an increasing
  ``f`` with ``f(0) = 0``; a bound ``y ≤ u`` is the cap ``x = ṡ² ≤ (f⁻¹(u) / r)²``;
- order 2 (:class:`AccelerationQuantity`): ``y − reference = a(s) s̈ + b(s) ṡ² + c(s)``,
  TOPP-RA's canonical rows.

Orders 1 and 2 also give their values on a time grid (:class:`Motion`), where the
certification measures them.  In 0 g every timed quantity is zero at rest (``c(s) = 0``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from dynamics.collision import CollisionScene
from dynamics.tension_response import predicted_tension
from planner.limits import COLLISION_QUANTITIES, Quantity
from planner.retime.model import PathCoefficients, Rows
from planner.setup import Setup

X_CAP = 1e6
"""Upper bound on ṡ² (rad²/s²) where no constraint bounds the path speed."""


@dataclass(frozen=True)
class Motion:
    """A timed motion along the path and the kernel's outputs there: t (K,) s, q (K, nq),
    v_arm (K, n) rad/s, a_arm (K, n) rad/s², out as :meth:`PathKernel.evaluate` gives."""

    t: np.ndarray
    q: np.ndarray
    v_arm: np.ndarray
    a_arm: np.ndarray
    out: dict[str, np.ndarray]


@dataclass(frozen=True)
class Canonical:
    """A limit in TOPP-RA's canonical form at K gridpoints: rows ``lower ≤ a u + b x + c ≤ upper``
    (a, b, c (K, m); lower, upper (m,)) and the cap ``x ≤ x_max`` (K,), x = ṡ², u = s̈."""

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    x_max: np.ndarray


@dataclass(frozen=True)
class PathQuantity:
    """Order 0: ``values(setup, q, rest)`` (K, m) along the path from its configurations q (K, nq)
    and the kernel at rest there (may raise SuspensionReachError naming the sample)."""

    values: Callable[[Setup, np.ndarray, dict[str, np.ndarray]], np.ndarray]


def _identity(bound: np.ndarray) -> np.ndarray:
    return bound


def _at_rest(setup: Setup) -> np.ndarray:
    """Zero: a timed quantity's value where the path rests (0 g)."""
    return np.zeros(1)


@dataclass(frozen=True)
class SpeedQuantity:
    """Order 1: ``y = f(r(s) ṡ)``.

    - rig: a quantity of the rig (left out by ``RetimeSettings(rig=False)``).
    - rate(setup, coefficients): ``r(s)`` (K, m); grid_values(setup, motion): y (K, m).
    - inverse: ``f⁻¹`` applied to the bounds (identity for speeds).
    """

    rig: bool
    rate: Callable[[Setup, PathCoefficients], np.ndarray]
    grid_values: Callable[[Setup, Motion], np.ndarray]
    inverse: Callable[[np.ndarray], np.ndarray] = _identity

    def reference(self, setup: Setup) -> np.ndarray:
        """The value at rest, ``f(0) = 0``."""
        return _at_rest(setup)

    def canonical(self, setup: Setup, coefficients: PathCoefficients, lower: np.ndarray,
                  upper: np.ndarray) -> Canonical:
        """The cap on x from ``lower ≤ y ≤ upper`` (m,): ``r ṡ ≤ f⁻¹(upper)`` where r ≥ 0,
        ``r ṡ ≥ f⁻¹(lower)`` where r < 0."""
        rate = self.rate(setup, coefficients)
        ceiling = np.where(rate >= 0.0, self.inverse(upper)[None, :], -self.inverse(lower)[None, :])
        cap = (ceiling / np.maximum(np.abs(rate), 1e-12)) ** 2
        empty = np.zeros((rate.shape[0], 0))
        return Canonical(empty, empty, empty, np.zeros(0), np.zeros(0), np.minimum(cap.min(axis=1), X_CAP))


@dataclass(frozen=True)
class AccelerationQuantity:
    """Order 2: ``y − reference = a(s) s̈ + b(s) ṡ² + c(s)``.

    - rig: a quantity of the rig (left out by ``RetimeSettings(rig=False)``).
    - rows(setup, coefficients): (a, b, c), each (K, m); grid_values(setup, motion):
      ``y − reference`` (K, m).
    - reference(setup): what the rows are about, (m,) or (1,) (0; the nominal tensions for
      the tension ripple).
    """

    rig: bool
    rows: Callable[[Setup, PathCoefficients], Rows]
    grid_values: Callable[[Setup, Motion], np.ndarray]
    reference: Callable[[Setup], np.ndarray] = _at_rest

    def canonical(self, setup: Setup, coefficients: PathCoefficients, lower: np.ndarray,
                  upper: np.ndarray) -> Canonical:
        """The rows ``lower ≤ a s̈ + b ṡ² + c ≤ upper`` (bounds about the reference, (m,))."""
        a, b, c = self.rows(setup, coefficients)
        return Canonical(a, b, c, lower, upper, np.full(a.shape[0], X_CAP))


TimedQuantity = SpeedQuantity | AccelerationQuantity


def _output(name: str) -> Callable[[Setup, Motion], np.ndarray]:
    def values(setup: Setup, motion: Motion) -> np.ndarray:
        return motion.out[name]
    return values


def _rows(name: str) -> Callable[[Setup, PathCoefficients], Rows]:
    def rows(setup: Setup, coefficients: PathCoefficients) -> Rows:
        return coefficients.rows(name)
    return rows


def _inclination_tangent(setup: Setup, g_dot: np.ndarray, g: np.ndarray) -> np.ndarray:
    """``Ts·|ġ_xy| / (H_s − g_z)`` (K, nw) of gimbal rates g_dot and positions g (K, nw, 3)."""
    rig = setup.rig
    horizontal = np.linalg.norm(g_dot[:, :, :2], axis=-1)
    return rig.sample_period_s * horizontal / (rig.suspension_height_m - g[:, :, 2])


def _tangent_of(angle: np.ndarray) -> np.ndarray:
    """tan of angles (rad), clipped to ±90° (no horizontal bound beyond)."""
    return np.tan(np.clip(angle, -np.pi / 2, np.pi / 2))


def _ripple_rows(setup: Setup, coefficients: PathCoefficients) -> Rows:
    """The tension ripple about the nominal tensions, N: each wire's ripple gain (kg) times its
    pay-out acceleration ``ℓ̈ = −g̈_z`` (the pay-out ``ℓ = H − g_z``, as the servo sees it)."""
    gain = -setup.rig_values.loops.ripple_gain_kg
    a, b, c = coefficients.rows("g_ddot")
    return gain * a[:, :, 2], gain * b[:, :, 2], gain * c[:, :, 2]


def _tension_response(setup: Setup, motion: Motion) -> np.ndarray:
    """The tension servos' response to the pay-out less the nominal tensions, N (K, nw)."""
    nominal = setup.nominal_tensions_N
    return predicted_tension(setup.rig_values.loops, nominal, motion.t, -motion.out["g_dot"][:, :, 2]) - nominal


def _suspension_joints(setup: Setup, q: np.ndarray, rest: dict[str, np.ndarray]) -> np.ndarray:
    """The suspension arms' numeric IK of the gimbals (reach and range checked), (K, 4·ns)."""
    g = rest["g"]
    return np.hstack([arm.inverse_kinematics_series(g[:, 2 * i:2 * i + 2]) for i, arm in enumerate(setup.arms)])


def _distances(family: str) -> Callable[[Setup, np.ndarray, dict[str, np.ndarray]], np.ndarray]:
    """The exact distances (m, (K, pairs)) of a collision ``family`` along the path, the wires
    from the suspension points the suspension IK places; every family is computed at the first
    call and kept in ``rest`` (under ``"distance:<family>"``) for the others."""
    def values(setup: Setup, q: np.ndarray, rest: dict[str, np.ndarray]) -> np.ndarray:
        key = f"distance:{family}"
        if key not in rest:
            scene = CollisionScene(setup.robot, setup.arms, setup.rig, setup.collision)
            for name, (distances, _) in scene.distances(q, _suspension_joints(setup, q, rest)).items():
                rest[f"distance:{name}"] = distances
        return rest[key]
    return values


ALONG_PATH: dict[Quantity, PathQuantity] = {
    Quantity.ARM_POSITION: PathQuantity(lambda setup, q, rest: q[:, setup.robot.arm_q_indices]),
    Quantity.SUSPENSION_POSITION: PathQuantity(_suspension_joints),
    Quantity.GIMBAL_HEIGHT: PathQuantity(lambda setup, q, rest: rest["g"][:, :, 2]),
    **{quantity: PathQuantity(_distances(quantity.key)) for quantity in COLLISION_QUANTITIES},
}
"""The order-0 quantities."""

TIMED: dict[Quantity, TimedQuantity] = {
    Quantity.ARM_SPEED: SpeedQuantity(False, lambda setup, c: c.d1, lambda setup, m: m.v_arm),
    Quantity.SUSPENSION_SPEED: SpeedQuantity(True, lambda setup, c: c.rate("sigma_dot"), _output("sigma_dot")),
    Quantity.WIRE_INCLINATION: SpeedQuantity(
        True, lambda setup, c: _inclination_tangent(setup, c.rate("g_dot"), c.rest["g"]),
        lambda setup, m: np.arctan(_inclination_tangent(setup, m.out["g_dot"], m.out["g"])), _tangent_of),
    Quantity.ARM_TORQUE: AccelerationQuantity(False, _rows("tau"), _output("tau")),
    Quantity.SUSPENSION_ACCELERATION: AccelerationQuantity(True, _rows("sigma_ddot"), _output("sigma_ddot")),
    Quantity.SUSPENSION_EFFORT: AccelerationQuantity(True, _rows("force"), _output("force")),
    Quantity.WIRE_TENSION: AccelerationQuantity(True, _ripple_rows, _tension_response,
                                                lambda setup: setup.nominal_tensions_N),
}
"""The order-1 and order-2 quantities."""

ARM_ACCELERATION = AccelerationQuantity(False, lambda setup, c: (c.d1, c.d2, np.zeros_like(c.d1)),
                                        lambda setup, m: m.a_arm)
"""Arm joint accelerations ``q_m' s̈ + q_m'' ṡ²`` (the optional ``RetimeSettings.joint_acceleration_rad_s2``)."""


def along_path(quantity: Quantity) -> PathQuantity:
    """The order-0 entry of ``quantity``; raises ValueError naming those there are."""
    if quantity not in ALONG_PATH:
        raise ValueError(f"{quantity.name} (order {quantity.order}): the retimer checks along the path only "
                         f"{', '.join(q.name for q in ALONG_PATH)}")
    return ALONG_PATH[quantity]


def timed(quantity: Quantity) -> TimedQuantity:
    """The order-1 or order-2 entry of ``quantity``; raises ValueError naming those there are."""
    if quantity not in TIMED:
        raise ValueError(f"{quantity.name} (order {quantity.order}): the retimer times only "
                         f"{', '.join(q.name for q in TIMED)}")
    return TIMED[quantity]
