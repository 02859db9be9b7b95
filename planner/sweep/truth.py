"""Rig truth: the rig a plan's motor schedule meets, drawn from ranges around the rig model.

A sweep's ``[rig_truth]`` table gives, per rig parameter (a key of :data:`TRUTH_KEYS`, spelled
as ``spacebed trial --rig KEY=VALUE`` spells it: ``pulley_friction_N``), a range of its offset
from the model's value: ``relative`` (the value times ``1 + offset``) or ``absolute`` (the value
plus the offset).  ``declared = true`` adds the ranges the scenario declares in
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


@dataclass(frozen=True)
class TruthKey:
    """Where a ``[rig_truth]`` key lives in :class:`dynamics.params.RigParams`: ``section.field``."""

    section: str
    field: str

    @property
    def path(self) -> str:
        """``section.field``: the parameter's place in RigParams (and the key's spelling before it
        followed ``spacebed trial``)."""
        return f"{self.section}.{self.field}"


TRUTH_KEYS: dict[str, TruthKey] = {
    **{f.name: TruthKey("tension_loop", f.name) for f in fields(TensionLoopParams)},
    "suspension_servo_bandwidth_hz": TruthKey("suspension_arm", "servo_bandwidth_hz"),
    "suspension_servo_damping_ratio": TruthKey("suspension_arm", "servo_damping_ratio"),
}
"""The rig parameters a sweep may draw (units in the key's name): those of the tension servo of
every wire, spelled as ``spacebed trial --rig`` spells them, and those of every suspension-arm
joint servo (a bandwidth per joint, in Hz, and one damping ratio), prefixed ``suspension_``."""

RENAMED: dict[str, str] = {entry.path: key for key, entry in TRUTH_KEYS.items()}
"""A key's former ``section.field`` spelling -> its key (named in the error that refuses it)."""

DECLARED: dict[str, tuple[str, str]] = {
    "friction_rel": ("pulley_friction_N", "relative"),
    "pulley_inertia_rel": ("effective_mass_kg", "relative"),
    "tension_bias_N": ("sensor_bias_N", "absolute"),
    "servo_bandwidth_rel": ("suspension_servo_bandwidth_hz", "relative"),
}
"""``[rig.uncertainty]`` field -> (rig parameter key, mode) of ``declared = true``: a symmetric range
of the declared width (as :func:`planner.uncertainty.rig_corners` reads it)."""


@dataclass(frozen=True)
class TruthRange:
    """The range of one rig parameter's offset from the model.

    - key: a key of :data:`TRUTH_KEYS`; mode: ``"relative"`` (fraction) or ``"absolute"``
      (the parameter's unit).
    - low, high: the offset's range; ignored where ``declared`` names a ``[rig.uncertainty]``
      field, whose width w in the task's scenario gives [-w, w].
    """

    key: str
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


def with_offset(rig: RigParams, key: str, mode: str, offset: float) -> RigParams:
    """``rig`` with the parameter ``key`` (:data:`TRUTH_KEYS`) moved by ``offset`` (``mode``
    relative or absolute); raises ValueError where the parameter's checks refuse the value."""
    section_name, name = TRUTH_KEYS[key].section, TRUTH_KEYS[key].field
    section = getattr(rig, section_name)
    value = getattr(section, name)

    def moved(x: float) -> float:
        return float(x) * (1.0 + offset) if mode == "relative" else float(x) + offset

    new = tuple(moved(x) for x in value) if isinstance(value, tuple) else moved(value)
    return replace(rig, **{section_name: replace(section, **{name: new})})


def parameter_value(rig: RigParams, key: str) -> float | str:
    """The parameter's value for a results column: a number, or a list literal for a tuple whose
    entries differ."""
    value = getattr(getattr(rig, TRUTH_KEYS[key].section), TRUTH_KEYS[key].field)
    if isinstance(value, tuple):
        return float(value[0]) if len(set(value)) == 1 else "[" + ", ".join(repr(float(x)) for x in value) + "]"
    return float(value)


@dataclass(frozen=True)
class TruthDraw:
    """One drawn rig: per range a unit draw in [0, 1)."""

    ranges: tuple[TruthRange, ...]
    units: tuple[float, ...]

    def rig(self, model: RigParams, uncertainty: RigUncertainty) -> tuple[RigParams, dict[str, float | str]]:
        """The drawn rig around ``model`` and its values by column (``truth.KEY``)."""
        rig = model
        for entry, unit in zip(self.ranges, self.units):
            low, high = entry.bounds(uncertainty)
            rig = with_offset(rig, entry.key, entry.mode, low + (high - low) * unit)
        return rig, {f"truth.{entry.key}": parameter_value(rig, entry.key) for entry in self.ranges}


def truth_columns(ranges: tuple[TruthRange, ...]) -> list[str]:
    """The results columns holding the drawn parameters' values."""
    return [f"truth.{entry.key}" for entry in ranges]
