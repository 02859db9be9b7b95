"""The retimer's limits: the table's timed limits (:data:`planner.limits.LIMITS` at
``Stage.RETIME``, orders 1 and 2) as families with a tightening, and their TOPP-RA constraint.

Every family keeps the table's physical bounds (the full torque bound: the retimer
certifies on the 1 ms grid instead of keeping an envelope), about the quantity's
reference (the nominal tensions for the wire tension), scaled by the tightening the
certification applies.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import toppra.constraint
from toppra.constraint import DiscretizationType

from planner.limits import Stage, limits_for
from planner.plan import LimitReport
from planner.retime.model import PathCoefficients
from planner.retime.quantities import ARM_ACCELERATION, X_CAP, Canonical, TimedQuantity, timed
from planner.retime.settings import RetimeError, RetimeSettings
from planner.setup import Setup


@dataclass
class LimitFamily:
    """One named limit on one timed quantity, column by column.

    - name, unit, labels: as the limits table's.
    - lower, upper: bounds about ``reference`` (m,), lower < 0 < upper (the path may rest).
    - reference: the quantity's value at rest (m,), in ``unit``.
    - scale: the tightening applied so far (m,), ≤ 1.
    - source: how the path kernel gives the quantity.
    """

    name: str
    unit: str
    labels: list[str]
    lower: np.ndarray
    upper: np.ndarray
    reference: np.ndarray
    scale: np.ndarray
    source: TimedQuantity

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The tightened (lower, upper), about the reference."""
        return self.lower * self.scale, self.upper * self.scale


@dataclass
class PathLimits:
    """The limit families the retiming imposes, by name, with their current tightening."""

    families: dict[str, LimitFamily] = field(default_factory=dict)

    def add(self, family: LimitFamily) -> None:
        self.families[family.name] = family

    def tightening(self) -> dict[str, float]:
        """Least scale factor applied per family (1: untouched)."""
        return {name: float(f.scale.min()) for name, f in self.families.items()}


def _family(setup: Setup, name: str, unit: str, labels: list[str], lower: np.ndarray, upper: np.ndarray,
            source: TimedQuantity) -> LimitFamily:
    """The family of ``lower ≤ y ≤ upper`` (absolute bounds, (m,)); raises RetimeError where
    the bounds exclude the quantity's value at rest (no timing can meet them)."""
    reference = np.broadcast_to(np.asarray(source.reference(setup), dtype=float), (len(labels),)).copy()
    blocked = np.flatnonzero((lower >= reference) | (upper <= reference))
    if blocked.size:
        j = int(blocked[0])
        bound = lower[j] if lower[j] >= reference[j] else upper[j]
        binding = LimitReport(name, unit, float(reference[j]), float(bound),
                              float(min(reference[j] - lower[j], upper[j] - reference[j])), f"{labels[j]} at rest")
        raise RetimeError(f"no timing meets the limits: {name} of {labels[j]} is bounded to [{lower[j]:.4g}, "
                          f"{upper[j]:.4g}] {unit}, which excludes its value {reference[j]:.4g} {unit} at rest",
                          (binding,))
    return LimitFamily(name, unit, labels, lower - reference, upper - reference, reference, np.ones(len(labels)),
                       source)


def path_limits(setup: Setup, settings: RetimeSettings) -> PathLimits:
    """The retiming's limits: the table's timed limits at ``Stage.RETIME`` (read now), less the
    rig's where ``settings.rig`` is False, and the optional arm joint accelerations."""
    limits = PathLimits()
    for entry in limits_for(Stage.RETIME):
        if entry.quantity.order == 0:
            continue
        source = timed(entry.quantity)
        if source.rig and not settings.rig:
            continue
        lower, upper = entry.bounds_of(setup)
        limits.add(_family(setup, entry.name, entry.unit, entry.labels(setup), lower, upper, source))
    if settings.joint_acceleration_rad_s2 is not None:
        names = list(setup.robot.arm_joint_names)
        acc = np.broadcast_to(np.asarray(settings.joint_acceleration_rad_s2, dtype=float), (len(names),)).copy()
        limits.add(_family(setup, "joint_acceleration", "rad/s²", names, -acc, acc, ARM_ACCELERATION))
    return limits


def canonical(setup: Setup, limits: PathLimits, coefficients: PathCoefficients) -> Canonical:
    """Every family at its current tightening, stacked into one canonical form."""
    parts = []
    for family in limits.families.values():
        lower, upper = family.bounds()
        parts.append(family.source.canonical(setup, coefficients, lower, upper))
    x_max = np.full(coefficients.d1.shape[0], X_CAP)
    for part in parts:
        x_max = np.minimum(x_max, part.x_max)
    return Canonical(np.hstack([p.a for p in parts]), np.hstack([p.b for p in parts]),
                     np.hstack([p.c for p in parts]), np.concatenate([p.lower for p in parts]),
                     np.concatenate([p.upper for p in parts]), x_max)


class TabulatedConstraint(toppra.constraint.LinearConstraint):
    """A canonical linear constraint ``lower ≤ a u + b x + c ≤ upper``, ``x ≤ x_max``,
    given by tables at the gridpoints it was built for."""

    def __init__(self, gridpoints: np.ndarray, form: Canonical, interpolation: bool):
        super().__init__()
        self.gridpoints = gridpoints
        self.a, self.b, self.c = form.a, form.b, form.c
        m = form.a.shape[1]
        self.F = np.vstack([np.eye(m), -np.eye(m)])
        self.g = np.concatenate([form.upper, -form.lower])
        self.x_max = form.x_max
        self.identical = True
        self.set_discretization_type(DiscretizationType.Interpolation if interpolation
                                     else DiscretizationType.Collocation)

    def compute_constraint_params(self, path: Any, gridpoints: np.ndarray, *args: Any, **kwargs: Any) -> tuple:
        if gridpoints.shape != self.gridpoints.shape or not np.allclose(gridpoints, self.gridpoints):
            raise ValueError("TabulatedConstraint evaluated on other gridpoints than it was built for")
        xbound = np.column_stack([np.zeros(gridpoints.size), self.x_max])
        if self.discretization_type == DiscretizationType.Collocation:
            return self.a, self.b, self.c, self.F, self.g, None, xbound
        a, b, c, F, g, _, _ = toppra.constraint.canlinear_colloc_to_interpolate(
            self.a, self.b, self.c, self.F, self.g, None, None, gridpoints, identical=True)
        return a, b, c, F, g, None, xbound
