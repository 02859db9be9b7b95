"""Typed readers of scenario values: each checks one value and names it when it fails.

A reader takes the :class:`Context` (which file, which keys came from ``--set``),
the dotted key, the raw TOML value and what is allowed; it returns the value as
the scenario stores it or raises :class:`planner.errors.ScenarioError` naming the
file, the key, the value and what is allowed, with the unit.  Every number is
checked against its range before anything computes with it.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

from dynamics.robot import RobotModel
from planner.errors import CONTROL_CHARACTERS, OVERRIDE_FILE, ScenarioError, UnreachableTargetError


class _Missing:
    """Placeholder value of a required key that is absent."""

    def __repr__(self) -> str:
        return "<missing>"


MISSING = _Missing()


def _base_key(key: str) -> str:
    """Dotted key without list indices: ``start.left[2]`` -> ``start.left``."""
    return re.sub(r"\[\d+\]", "", key)


def _related(key: str, other: str) -> bool:
    """True if one dotted key is the other or lies inside it."""
    return key == other or key.startswith(other + ".") or other.startswith(key + ".")


@dataclass(frozen=True)
class Context:
    """Where values come from: the file, its folder (for relative paths), and the
    dotted keys set on the command line (their errors name ``"--set"``)."""

    file: str
    folder: Path
    overridden: tuple[str, ...] = ()

    def is_overridden(self, key: str) -> bool:
        base = _base_key(key)
        return any(_related(base, other) for other in self.overridden)

    def file_of(self, key: str) -> str:
        return OVERRIDE_FILE if self.is_overridden(key) else self.file

    def fail(self, key: str, value: object, allowed: str) -> NoReturn:
        raise ScenarioError(self.file_of(key), key, value, allowed)

    def unreachable(self, key: str, value: object, allowed: str,
                    residual_m: float | None = None) -> NoReturn:
        raise UnreachableTargetError(self.file_of(key), key, value, allowed, residual_m)


def _join(prefix: str, key: str) -> str:
    return f"{prefix}.{key}" if prefix else key


@dataclass(frozen=True)
class Range:
    """An allowed interval of a number with its unit, e.g. ``(0, 1]`` of a fraction."""

    unit: str
    low: float
    high: float = math.inf
    low_open: bool = False
    high_open: bool = False

    def contains(self, x: float) -> bool:
        above = x > self.low if self.low_open else x >= self.low
        below = x < self.high if self.high_open else x <= self.high
        return above and below

    def describe(self) -> str:
        if math.isinf(self.high):
            interval = f"{'>' if self.low_open else '>='} {self.low:g}"
        else:
            interval = (f"in {'(' if self.low_open else '['}{self.low:g}, {self.high:g}"
                        f"{')' if self.high_open else ']'}")
        return f"a number ({self.unit}) {interval}"


def _is_number(value: object) -> bool:
    """True for a TOML integer or float (not a boolean)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _type_error(ctx: Context, key: str, value: object, expected: str) -> NoReturn:
    hint = "; write the bare number, the unit is fixed" if isinstance(value, str) else ""
    ctx.fail(key, value, f"wrong type or unit: allowed {expected}{hint}")


def number(ctx: Context, key: str, value: object, allowed: Range, also: str = "") -> float:
    """A finite number inside ``allowed`` (``also``: other allowed values, in words)."""
    expected = allowed.describe() + also
    if not _is_number(value):
        _type_error(ctx, key, value, expected)
    x = float(value)  # type: ignore[arg-type]
    if not math.isfinite(x) or not allowed.contains(x):
        ctx.fail(key, value, f"out of range: allowed {expected}")
    return x


def integer(ctx: Context, key: str, value: object, low: int, high: int, also: str = "") -> int:
    """An integer in [low, high] (``also``: other allowed values, in words)."""
    expected = f"an integer in [{low}, {high}]{also}"
    if not isinstance(value, int) or isinstance(value, bool):
        _type_error(ctx, key, value, expected)
    if not low <= value <= high:
        ctx.fail(key, value, f"out of range: allowed {expected}")
    return value


def choice(ctx: Context, key: str, value: object, choices: Sequence[str]) -> str:
    """One of the strings ``choices``."""
    allowed = ", ".join(repr(c) for c in choices)
    if not isinstance(value, str) or value not in choices:
        ctx.fail(key, value, f"allowed one of {allowed}")
    return value


def line(ctx: Context, key: str, value: object, required: str = "") -> str:
    """A one-line string without control characters; ``required`` prefixes the message."""
    if not isinstance(value, str) or CONTROL_CHARACTERS.search(value):
        ctx.fail(key, value, f"{required}allowed a string of one line without control characters")
    return value


def path_text(ctx: Context, key: str, value: object, allowed: str) -> str:
    """A file path as a string: no NUL byte or other control character."""
    if not isinstance(value, str):
        ctx.fail(key, value, f"wrong type: {allowed}")
    if CONTROL_CHARACTERS.search(value):
        ctx.fail(key, value, f"a path without NUL bytes or other control characters: {allowed}")
    return value


def is_file(path: Path) -> bool:
    """True if ``path`` is an existing file; False also for names the OS refuses (too long)."""
    try:
        return path.is_file()
    except (OSError, ValueError):
        return False


def table(ctx: Context, key: str, value: object, allowed: Sequence[str]) -> dict[str, Any]:
    """A TOML table whose keys are all in ``allowed``."""
    if not isinstance(value, dict):
        ctx.fail(key, value, f"wrong type: allowed a table with keys {', '.join(allowed)}")
    for name, item in value.items():
        if name not in allowed:
            ctx.fail(_join(key, name), item, f"unknown key; allowed keys: {', '.join(allowed)}")
    return value


def vector(ctx: Context, key: str, value: object, names: Sequence[str], unit: str,
           bound: float = math.inf) -> tuple[float, ...]:
    """A list of len(names) finite numbers, each in [-bound, bound] (``names`` label the
    entries in messages)."""
    n = len(names)
    expected = f"a list of {n} numbers in {unit} ({', '.join(names)})"
    if not isinstance(value, list):
        _type_error(ctx, key, value, expected)
    if len(value) != n:
        ctx.fail(key, value, f"wrong length {len(value)}: allowed {expected}")
    for i, item in enumerate(value):
        if not _is_number(item) or not math.isfinite(item):
            ctx.fail(f"{key}[{i}]", item, f"wrong type or unit: allowed a finite number in {unit} "
                     f"({names[i]})")
        if not -bound <= item <= bound:
            ctx.fail(f"{key}[{i}]", item, f"out of range: allowed a number in {unit} ({names[i]}) "
                     f"in [{-bound:g}, {bound:g}]")
    return tuple(float(v) for v in value)


def joint_vector(ctx: Context, key: str, value: object, joints: Sequence[str],
                 robot: RobotModel) -> tuple[float, ...]:
    """Joint angles in rad, each inside its joint's range of the model."""
    angles = vector(ctx, key, value, joints, "rad")
    model = robot.model
    for i, (name, angle) in enumerate(zip(joints, angles)):
        idx = model.joints[model.getJointId(name)].idx_q
        low, high = model.lowerPositionLimit[idx], model.upperPositionLimit[idx]
        if not low <= angle <= high:
            ctx.fail(f"{key}[{i}]", angle,
                     f"outside the joint range of {name}: allowed [{low:g}, {high:g}] rad")
    return angles
