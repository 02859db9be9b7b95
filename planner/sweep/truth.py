"""Rig truth: the rig a plan's motor schedule meets, drawn from ranges around the rig model.

A sweep's ``[rig_truth]`` table gives, per rig parameter (a key of :data:`TRUTH_KEYS`, spelled
as ``spacebed trial --rig KEY=VALUE`` spells it: ``pulley_friction_N``), a range of its offset
from the model's value: ``relative`` (the value times ``1 + offset``) or ``absolute`` (the value
plus the offset).  The model is the task's set-up's (:attr:`planner.setup.Setup.rig_values`):
a tension-servo parameter moves each wire's own value (``[rig.per_wire]``, else ``[rig]``'s).
``declared = true`` adds the ranges the scenario declares in ``[rig.uncertainty]``
(:data:`DECLARED`), read from each task's resolved scenario.  A draw is a unit number per range
(uniform in [0, 1), drawn by the client from the sweep's seed); the task turns it into the
offset, so a draw is the same on every worker.  A tuple parameter (the suspension servos'
bandwidths) gets the same offset in every entry, and so does every wire.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import TYPE_CHECKING

from dynamics.params import RigParams, TensionLoopParams

if TYPE_CHECKING:
    from dynamics.simulate import RigValues
    from planner.problem import RigUncertainty
    from planner.setup import Setup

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


def _moved(value: float, mode: str, offset: float) -> float:
    """``value`` moved by ``offset`` (``mode`` relative or absolute)."""
    return float(value) * (1.0 + offset) if mode == "relative" else float(value) + offset


def with_offset(rig: RigParams, key: str, mode: str, offset: float) -> RigParams:
    """``rig`` with the parameter ``key`` (:data:`TRUTH_KEYS`) moved by ``offset`` (``mode``
    relative or absolute); raises ValueError where the parameter's checks refuse the value."""
    section_name, name = TRUTH_KEYS[key].section, TRUTH_KEYS[key].field
    section = getattr(rig, section_name)
    value = getattr(section, name)
    new = tuple(_moved(x, mode, offset) for x in value) if isinstance(value, tuple) else _moved(value, mode, offset)
    return replace(rig, **{section_name: replace(section, **{name: new})})


def _cell(values: tuple[float, ...]) -> float | str:
    """A results cell of a parameter's values: a number, or a list literal where they differ."""
    return float(values[0]) if len(set(values)) == 1 else "[" + ", ".join(repr(float(x)) for x in values) + "]"


@dataclass(frozen=True)
class DrawnRig:
    """A drawn rig: its parameters (``[rig]``'s tension servo, the suspension arms'), its run-time
    values (each wire's own tension servo), and the drawn parameters' values by results column
    (``truth.KEY``; a tension-servo parameter's per wire, in wire order)."""

    rig: RigParams
    values: RigValues
    columns: dict[str, float | str]


@dataclass(frozen=True)
class TruthDraw:
    """One drawn rig: per range a unit draw in [0, 1)."""

    ranges: tuple[TruthRange, ...]
    units: tuple[float, ...]

    def rig(self, setup: Setup) -> DrawnRig:
        """The drawn rig around the set-up's rig model: a tension-servo parameter moved on every
        wire from the wire's own value (``[rig.per_wire]``, else ``[rig]``'s), as
        :attr:`planner.setup.Setup.rig_values` reads them; raises ValueError where a parameter's
        checks refuse a moved value."""
        rig, uncertainty = setup.rig, setup.scenario.rig_uncertainty
        own = {wire: dict(keys) for wire, keys in setup.scenario.wire_loops.items()}
        for entry, unit in zip(self.ranges, self.units):
            low, high = entry.bounds(uncertainty)
            offset = low + (high - low) * unit
            rig = with_offset(rig, entry.key, entry.mode, offset)
            for keys in own.values():
                if entry.key in keys:
                    keys[entry.key] = _moved(keys[entry.key], entry.mode, offset)
        declaring = replace(setup, rig=rig, scenario=replace(setup.scenario, wire_loops=own))  # the drawn rig's set-up

        def column(key: str) -> float | str:
            place = TRUTH_KEYS[key]
            if place.section != "tension_loop":
                value = getattr(getattr(rig, place.section), place.field)
                return _cell(value if isinstance(value, tuple) else (value,))
            return _cell(tuple(own.get(wire, {}).get(key, getattr(rig.tension_loop, key))
                               for wire in setup.robot.gimbal_frames))

        return DrawnRig(rig, declaring.rig_values, {f"truth.{entry.key}": column(entry.key) for entry in self.ranges})


def truth_columns(ranges: tuple[TruthRange, ...]) -> list[str]:
    """The results columns holding the drawn parameters' values."""
    return [f"truth.{entry.key}" for entry in ranges]
