"""Rig truth: the rig a plan's motor schedule meets, drawn from ranges around the rig model.

A sweep's ``[rig_truth]`` table gives, per rig parameter (a dotted path into
:class:`dynamics.params.RigParams`, see :data:`TRUTH_PATHS`), a range of its offset from the
model's value: ``relative`` (the value times ``1 + offset``) or ``absolute`` (the value plus
the offset).  ``declared = true`` adds the ranges the scenario declares in
``[rig.uncertainty]`` (:data:`DECLARED`), read from each task's resolved scenario.  A draw is a
unit number per range (uniform in [0, 1), drawn by the client from the sweep's seed); the task
turns it into the offset, so a draw is the same on every worker.  A tuple parameter (the
suspension servos' bandwidths) gets the same offset in every entry.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import TYPE_CHECKING

from dynamics.params import RigParams, TensionLoopParams

if TYPE_CHECKING:
    from planner.problem import RigUncertainty

MODES = ("relative", "absolute")

TRUTH_PATHS: dict[str, str] = {
    **{f"tension_loop.{f.name}": "tension servo of every wire" for f in fields(TensionLoopParams)},
    "suspension_arm.servo_bandwidth_hz": "bandwidth of every suspension-arm joint servo, Hz",
    "suspension_arm.servo_damping_ratio": "damping ratio of the suspension-arm joint servos",
}
"""The rig parameters a sweep may draw, path -> what it is (units in the path's name)."""

DECLARED: dict[str, tuple[str, str]] = {
    "friction_rel": ("tension_loop.pulley_friction_N", "relative"),
    "pulley_inertia_rel": ("tension_loop.effective_mass_kg", "relative"),
    "tension_bias_N": ("tension_loop.sensor_bias_N", "absolute"),
    "servo_bandwidth_rel": ("suspension_arm.servo_bandwidth_hz", "relative"),
}
"""``[rig.uncertainty]`` field -> (rig parameter, mode) of ``declared = true``: a symmetric range
of the declared width (as :func:`planner.uncertainty.rig_corners` reads it)."""


@dataclass(frozen=True)
class TruthRange:
    """The range of one rig parameter's offset from the model.

    - path: a key of :data:`TRUTH_PATHS`; mode: ``"relative"`` (fraction) or ``"absolute"``
      (the parameter's unit).
    - low, high: the offset's range; ignored where ``declared`` names a ``[rig.uncertainty]``
      field, whose width w in the task's scenario gives [-w, w].
    """

    path: str
    mode: str
    low: float
    high: float
    declared: str | None = None

    def bounds(self, uncertainty: RigUncertainty) -> tuple[float, float]:
        """(low, high) of the offset for a scenario declaring ``uncertainty``."""
        if self.declared is None:
            return self.low, self.high
        width = float(getattr(uncertainty, self.declared))
        return -width, width


def with_offset(rig: RigParams, path: str, mode: str, offset: float) -> RigParams:
    """``rig`` with the parameter ``path`` moved by ``offset`` (``mode`` relative or absolute);
    raises ValueError where the parameter's checks refuse the value."""
    section_name, _, name = path.partition(".")
    section = getattr(rig, section_name)
    value = getattr(section, name)

    def moved(x: float) -> float:
        return float(x) * (1.0 + offset) if mode == "relative" else float(x) + offset

    new = tuple(moved(x) for x in value) if isinstance(value, tuple) else moved(value)
    return replace(rig, **{section_name: replace(section, **{name: new})})


def parameter_value(rig: RigParams, path: str) -> float | str:
    """The parameter's value for a results column: a number, or a list literal for a tuple whose
    entries differ."""
    section_name, _, name = path.partition(".")
    value = getattr(getattr(rig, section_name), name)
    if isinstance(value, tuple):
        return float(value[0]) if len(set(value)) == 1 else "[" + ", ".join(repr(float(x)) for x in value) + "]"
    return float(value)


@dataclass(frozen=True)
class TruthDraw:
    """One drawn rig: per range a unit draw in [0, 1)."""

    ranges: tuple[TruthRange, ...]
    units: tuple[float, ...]

    def rig(self, model: RigParams, uncertainty: RigUncertainty) -> tuple[RigParams, dict[str, float | str]]:
        """The drawn rig around ``model`` and its values by column (``truth.PATH``)."""
        rig = model
        for entry, unit in zip(self.ranges, self.units):
            low, high = entry.bounds(uncertainty)
            rig = with_offset(rig, entry.path, entry.mode, low + (high - low) * unit)
        return rig, {f"truth.{entry.path}": parameter_value(rig, entry.path) for entry in self.ranges}


def truth_columns(ranges: tuple[TruthRange, ...]) -> list[str]:
    """The results columns holding the drawn parameters' values."""
    return [f"truth.{entry.path}" for entry in ranges]
