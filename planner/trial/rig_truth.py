"""The rig a simulated trial runs on: the run's rig model with some tension-servo values changed.

A simulated trial stands in for the hardware, whose pulleys, servos and sensors are never
exactly the model.  ``KEY=VALUE`` overrides (``spacebed trial --rig KEY=VALUE``) change
the tension servos of every wire (``pulley_friction_N=1.2``) or of one wire, named or
numbered in wire order (``sensor_bias_N[gimbal_J2]=0.61``, ``sensor_bias_N[0]=0.61``).
:data:`KEYS` lists them with their units and allowed values.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields, replace

import numpy as np

from dynamics.params import RigParams, TensionLoopParams
from dynamics.simulate import RigValues, TensionLoops
from planner.errors import InputError, printable
from planner.problem import TENSION_LOOP_RANGES
from planner.problem.validate import Range
from planner.setup import Setup

MAX_LOOP_FREQUENCY_HZ = 100.0
"""Highest tension-servo natural frequency a trial may take, Hz: 13 times the paper's 7.8 Hz, ω·dt = 0.63
at the 1 ms step (the RK4 of a lightly damped loop stays accurate)."""
MAX_DAMPING_RATIO = 10.0
"""Highest tension-servo damping ratio a trial may take (-): far past critical (1)."""


@dataclass(frozen=True)
class Key:
    """One override: what it is (with its unit), whether one wire may differ, and the values it allows
    (finite, in ``allowed_range``)."""

    meaning: str
    per_wire: bool
    allowed_range: Range

    def allows(self, value: float) -> bool:
        """Whether ``value`` is in range."""
        return math.isfinite(value) and self.allowed_range.contains(value)

    @property
    def allowed(self) -> str:
        """The range in words."""
        r = self.allowed_range
        low = "" if r.low == -math.inf else f"{'>' if r.low_open else '>='} {r.low:g}"
        high = "" if r.high == math.inf else f"{'<' if r.high_open else '<='} {r.high:g}"
        return " and ".join(p for p in (low, high) if p) or "any finite number"


_SCENARIO = TENSION_LOOP_RANGES
"""A trial's rig is one a scenario could declare: the ranges of its ``[rig]`` keys."""

KEYS: dict[str, Key] = {
    "pulley_friction_N": Key("Coulomb friction of the pulleys reflected to the wire, N, before compensation",
                             False, _SCENARIO["pulley_friction_N"]),
    "friction_compensation": Key("fraction of the pulley friction the servo cancels, 0..1", False,
                                 _SCENARIO["friction_compensation"]),
    "residual_friction_N": Key("pulley friction left after compensation, N", True, _SCENARIO["pulley_friction_N"]),
    "friction_velocity_m_s": Key("pay-out speed of the friction's tanh smoothing, m/s", True,
                                 _SCENARIO["friction_velocity_m_s"]),
    "effective_mass_kg": Key("pulley inertia reflected to the wire, kg", True, _SCENARIO["effective_mass_kg"]),
    "sensor_bias_N": Key("tension sensor bias (measured minus true), N", True, _SCENARIO["sensor_bias_N"]),
    "natural_frequency_hz": Key("tension servo's closed-loop natural frequency, Hz", True,
                                Range("Hz", 0.0, MAX_LOOP_FREQUENCY_HZ, low_open=True)),
    "damping_ratio": Key("tension servo's closed-loop damping ratio, -", True,
                         Range("-", 0.0, MAX_DAMPING_RATIO, low_open=True)),
}
"""The rig values a trial may change, in the ranges a scenario's ``[rig]`` allows."""

_KEY = re.compile(r"^(?P<key>[A-Za-z_]+)(?:\[(?P<wire>[^\[\]]+)\])?$")

_LOOP_PARAMS = frozenset(f.name for f in fields(TensionLoopParams))
_LOOP_VALUES = frozenset(f.name for f in fields(TensionLoops))


def parse_assignments(option: str, items: Sequence[str]) -> dict[str, float]:
    """``KEY=VALUE`` command-line items as a dictionary of numbers (the last one of a key wins);
    InputError naming ``option`` and the item otherwise."""
    out: dict[str, float] = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            raise InputError(f"{option} {printable(repr(item))}: KEY=VALUE expected")
        try:
            out[key.strip()] = float(text)
        except ValueError:
            raise InputError(f"{option} {printable(repr(item))}: the value {printable(repr(text))} is not a "
                             f"number") from None
    return out


def _wire_index(option: str, item: str, wire: str, names: tuple[str, ...]) -> int:
    """The wire named or numbered ``wire`` (a name's last part, ``gimbal_J3``, names it where one
    wire alone ends so)."""
    if wire.isdigit() and int(wire) < len(names):
        return int(wire)
    matches = [i for i, name in enumerate(names) if name == wire or name.split("/")[-1] == wire]
    if len(matches) != 1:
        raise InputError(f"{option} {printable(repr(item))}: wire {printable(repr(wire))} "
                         f"{'is ambiguous' if matches else 'unknown'}; allowed: "
                         + ", ".join(f"{i} or {name}" for i, name in enumerate(names)))
    return matches[0]


def rig_with(setup: Setup, overrides: Mapping[str, float],
             option: str = "--rig") -> tuple[RigParams, RigValues]:
    """The run's rig with ``overrides`` (:data:`KEYS`) applied: its parameters (every wire's
    values) and its run-time values per wire (one wire's values; a wire's own values of the run's
    ``[rig.per_wire]`` stay where no override replaces them).  InputError naming ``option``,
    the key, the value and what is allowed for anything else."""
    wires = tuple(setup.robot.gimbal_frames)
    common: dict[str, float] = {}
    each: list[tuple[str, int | None, float]] = []
    for item, value in overrides.items():
        match = _KEY.match(item.strip())
        key = KEYS.get(match["key"]) if match else None
        if match is None or key is None:
            raise InputError(f"{option} {printable(repr(item))}: unknown key; allowed: {', '.join(KEYS)} (each of "
                             f"{', '.join(k for k, spec in KEYS.items() if spec.per_wire)} also KEY[wire])")
        if not key.allows(value):
            raise InputError(f"{option} {item}={value!r}: {key.meaning}: allowed {key.allowed}")
        if match["wire"] is not None and not key.per_wire:
            raise InputError(f"{option} {printable(repr(item))}: {match['key']} is one value for every wire; "
                             f"give it without [wire]")
        if match["wire"] is None and match["key"] in _LOOP_PARAMS:
            common[match["key"]] = value
        else:
            wire = None if match["wire"] is None else _wire_index(option, item, match["wire"], wires)
            each.append((match["key"], wire, value))
    try:
        rig = replace(setup.rig, tension_loop=replace(setup.rig.tension_loop, **common))
    except ValueError as error:
        raise InputError(f"{option}: {error}") from error
    values = replace(setup, rig=rig).rig_values
    loops = {name: np.array(getattr(values.loops, name), dtype=float) for name in _LOOP_VALUES}
    for name, wire, value in each:
        if wire is None:
            loops[name][:] = value
        else:
            loops[name][wire] = value
    return rig, replace(values, loops=TensionLoops(**loops))
