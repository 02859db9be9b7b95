"""The planner's exceptions.

Every error a user can cause with a scenario or a command-line argument is an
:class:`InputError` (the ``spacebed`` command exits with code 2 and prints the
message).  A :class:`ScenarioError` carries the file, the key, the value and
what is allowed, so that a caller can point at the offending line.
"""

from __future__ import annotations

import re

OVERRIDE_FILE = "--set"
"""The ``file`` of a ScenarioError raised by a command-line override."""

CONTROL_CHARACTERS = re.compile(r"[\x00-\x1f\x7f-\x9f]")
"""C0 and C1 control characters (NUL, newline, escape, ...)."""


SHOWN_VALUE_CHARS = 240
"""Longest ``repr`` of a value a message shows; a longer one is cut and ends in "..."."""


def printable(text: str) -> str:
    """``text``, or its ``repr`` if it holds control characters, so that a message stays one line."""
    return repr(text) if CONTROL_CHARACTERS.search(text) else text


def _shown(value: object) -> str:
    text = repr(value)
    return text if len(text) <= SHOWN_VALUE_CHARS else text[:SHOWN_VALUE_CHARS] + "..."


class PlannerError(Exception):
    """Base of all spacebed planner errors."""


class InputError(PlannerError, ValueError):
    """Bad user input: the command exits with code 2 and prints the message."""


class ScenarioError(InputError):
    """A scenario value that is not allowed.

    Attributes:
    - file: the scenario's TOML file, ``"--set"`` for a command-line override, or the
      ``report.json`` a resolved scenario was read from.
    - key: dotted path of the value (``"limits.torque_scale"``, ``"start.left[2]"``),
      ``"<toml>"`` for malformed TOML, ``"<scenario>"`` for a scenario not found.
    - value: the value as given (TOML types).
    - allowed: what is allowed, in words, with the unit.
    """

    def __init__(self, file: str, key: str, value: object, allowed: str) -> None:
        self.file = str(file)
        self.key = key
        self.value = value
        self.allowed = allowed
        super().__init__(f"{printable(self.file)}: {printable(key)} = {_shown(value)}: {allowed}")

    def __reduce__(self) -> tuple[type, tuple[object, ...]]:
        return type(self), (self.file, self.key, self.value, self.allowed)


class UnreachableTargetError(ScenarioError):
    """A target that the robot's arm (IK) or the rig's suspension arms cannot reach.

    ``residual_m``: the IK's end-effector position residual in m, or None where
    a suspension arm cannot follow the gimbals.
    """

    def __init__(self, file: str, key: str, value: object, allowed: str,
                 residual_m: float | None = None) -> None:
        super().__init__(file, key, value, allowed)
        self.residual_m = residual_m

    def __reduce__(self) -> tuple[type, tuple[object, ...]]:
        return type(self), (self.file, self.key, self.value, self.allowed, self.residual_m)
