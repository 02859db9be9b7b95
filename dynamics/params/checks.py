"""Validation helpers of the parameter dataclasses.

Each raises :class:`ValueError` naming the class, the field, the value and what
is allowed: ``"ArmParams.mass_kg = 0.0: must be > 0"``.  A tuple field passes a
check only if every entry does.
"""

from __future__ import annotations

import math
from dataclasses import fields
from typing import Any


def fail(obj: object, name: str, value: object, allowed: str) -> None:
    """Raise ValueError: field ``name`` of ``obj`` has ``value``; ``allowed`` says what may be."""
    raise ValueError(f"{type(obj).__name__}.{name} = {value!r}: {allowed}")


def _entries(value: Any) -> tuple[Any, ...]:
    return value if isinstance(value, tuple) else (value,)


def as_float_tuples(obj: object, *names: str) -> None:
    """Store the sequence fields ``names`` of the frozen ``obj`` as tuples of float."""
    for name in names:
        object.__setattr__(obj, name, tuple(float(v) for v in getattr(obj, name)))


def check_finite(obj: object) -> None:
    """Every float field (or tuple entry) of the dataclass ``obj`` must be finite."""
    for f in fields(obj):  # type: ignore[arg-type]
        value = getattr(obj, f.name)
        if any(isinstance(item, float) and not math.isfinite(item) for item in _entries(value)):
            fail(obj, f.name, value, "must be finite")


def check_positive(obj: object, *names: str) -> None:
    """The fields ``names`` of ``obj`` must be > 0."""
    for name in names:
        value = getattr(obj, name)
        if any(item <= 0.0 for item in _entries(value)):
            fail(obj, name, value, "must be > 0")


def check_non_negative(obj: object, *names: str) -> None:
    """The fields ``names`` of ``obj`` must be >= 0."""
    for name in names:
        value = getattr(obj, name)
        if any(item < 0.0 for item in _entries(value)):
            fail(obj, name, value, "must be >= 0")


def check_length(obj: object, name: str, n: int) -> None:
    """The sequence field ``name`` of ``obj`` must have ``n`` entries."""
    value = getattr(obj, name)
    if len(value) != n:
        fail(obj, name, value, f"must have {n} entries, has {len(value)}")


def check_below(obj: object, lower: str, upper: str) -> None:
    """Each entry of the range field ``lower`` of ``obj`` must be below that of ``upper``."""
    for i, (lo, hi) in enumerate(zip(getattr(obj, lower), getattr(obj, upper))):
        if not lo < hi:
            fail(obj, lower, getattr(obj, lower), f"entry {i} ({lo}) must be below {upper}[{i}] ({hi})")
