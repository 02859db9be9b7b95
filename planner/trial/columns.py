"""The columns of a trial log: ``quantity:name [unit]``, one per measured series.

A trial log's header names every column with its quantity, the joint, wire or base
coordinate it belongs to and its unit, for example ``q:left/J1 [rad]``,
``tension:left/gimbal_J3 [N]`` or ``suspension_q:left/d_sL1 [m]``.  :data:`QUANTITIES`
lists each quantity with its allowed units and whether a log must hold it;
:func:`parse_header` reads a header line into :class:`Column` entries and refuses, by
name, anything else.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from planner.errors import InputError, printable

TIME = "t"
"""The time column's quantity (its column has no name: ``t [s]``)."""

BASE_POSE = ("x", "y", "z", "qx", "qy", "qz", "qw")
"""The emulated base pose's coordinates in W (Pinocchio's layout): position m, quaternion."""

BASE_VELOCITY = ("vx", "vy", "vz", "wx", "wy", "wz")
"""The emulated base velocity (Pinocchio's local frame): linear m/s, angular rad/s."""


@dataclass(frozen=True)
class Quantity:
    """One measured quantity: its ``units`` (the first is the one written; the others are
    accepted spellings), whether every log holds it, and what it is."""

    units: tuple[str, ...]
    required: bool
    meaning: str


QUANTITIES: dict[str, Quantity] = {
    TIME: Quantity(("s",), True, "time from the start of the manoeuvre, 1 ms rows"),
    "base_pose": Quantity(("m", "1"), False, "emulated base pose (free-floating robots only)"),
    "base_velocity": Quantity(("m/s", "rad/s"), False, "emulated base velocity (free-floating robots only)"),
    "q": Quantity(("rad",), True, "arm joint angle (encoder)"),
    "v": Quantity(("rad/s",), False, "arm joint rate (optional; differentiated from q where absent)"),
    "tau": Quantity(("N·m", "N*m", "Nm"), True, "DD motor torque applied, held until the next row"),
    "tension": Quantity(("N",), True, "wire tension as its sensor measures it"),
    "length": Quantity(("m",), True, "wire length from gimbal to suspension point (pay-out)"),
    "suspension_q": Quantity(("rad", "m"), True, "suspension-arm joint position (encoder)"),
}
"""Every quantity a trial log may hold."""

BASE_UNITS = {**{c: "m" for c in BASE_POSE[:3]}, **{c: "1" for c in BASE_POSE[3:]},
              **{c: "m/s" for c in BASE_VELOCITY[:3]}, **{c: "rad/s" for c in BASE_VELOCITY[3:]}}
"""The unit of each base coordinate."""

_CELL = re.compile(r"^(?P<quantity>[a-z_]+)(?::(?P<name>[^\s\[\],]+))? \[(?P<unit>[^\[\]]+)\]$")


@dataclass(frozen=True)
class Column:
    """One column: its ``quantity`` (a key of :data:`QUANTITIES`), ``name`` (joint, wire or base
    coordinate; "" for time), ``unit`` as written (normalised to the first allowed spelling)."""

    quantity: str
    name: str
    unit: str

    @property
    def header(self) -> str:
        """The header cell: ``quantity:name [unit]`` (``t [s]`` for time)."""
        return f"{self.quantity}{':' + self.name if self.name else ''} [{self.unit}]"


def column(quantity: str, name: str = "", unit: str | None = None) -> Column:
    """The column of ``quantity`` for ``name`` in its written unit (``unit`` where it has two)."""
    return Column(quantity, name, QUANTITIES[quantity].units[0] if unit is None else unit)


def _cell_error(where: str, index: int, cell: str, allowed: str) -> InputError:
    return InputError(f"{where}: column {index + 1} {printable(repr(cell))}: {allowed}")


def parse_cell(where: str, index: int, cell: str) -> Column:
    """The column of header cell ``index`` (0-based); InputError naming it and what is allowed."""
    match = _CELL.match(cell.strip())
    if match is None:
        raise _cell_error(where, index, cell, "allowed 'quantity:name [unit]' (e.g. 'q:left/J1 [rad]') or "
                                              "'t [s]'")
    quantity, name, unit = match["quantity"], match["name"] or "", match["unit"]
    if quantity not in QUANTITIES:
        raise _cell_error(where, index, cell, f"unknown quantity {quantity!r}; allowed: {', '.join(QUANTITIES)}")
    spec = QUANTITIES[quantity]
    if (quantity == TIME) == bool(name):
        raise _cell_error(where, index, cell, "the time column is 't [s]'; every other column names its joint, "
                                              "wire or coordinate after a ':'")
    if quantity in ("base_pose", "base_velocity"):
        coordinates = BASE_POSE if quantity == "base_pose" else BASE_VELOCITY
        if name not in coordinates:
            raise _cell_error(where, index, cell, f"allowed {quantity} coordinates: {', '.join(coordinates)}")
        if unit != BASE_UNITS[name]:
            raise _cell_error(where, index, cell, f"{quantity}:{name} is in [{BASE_UNITS[name]}]")
        return Column(quantity, name, unit)
    if unit not in spec.units:
        raise _cell_error(where, index, cell, f"{quantity} is in {' or '.join(f'[{u}]' for u in spec.units)}")
    return Column(quantity, name, unit if quantity == "suspension_q" else spec.units[0])


def parse_header(where: str, cells: list[str]) -> tuple[Column, ...]:
    """The columns of a header line's ``cells``: each parsed, none twice, time first, every
    required quantity present, base pose and velocity complete or absent."""
    columns = tuple(parse_cell(where, i, cell) for i, cell in enumerate(cells))
    seen: dict[tuple[str, str], int] = {}
    for i, c in enumerate(columns):
        if (c.quantity, c.name) in seen:
            raise _cell_error(where, i, cells[i], f"the same column as column {seen[(c.quantity, c.name)] + 1}")
        seen[(c.quantity, c.name)] = i
    if columns[0].quantity != TIME:
        raise _cell_error(where, 0, cells[0], "the first column is the time, 't [s]'")
    present = {c.quantity for c in columns}
    missing = [q for q, spec in QUANTITIES.items() if spec.required and q not in present]
    if missing:
        raise InputError(f"{where}: no {', '.join(missing)} column; a trial log holds "
                         + "; ".join(f"{q} ({QUANTITIES[q].meaning})" for q in missing))
    for quantity, coordinates in (("base_pose", BASE_POSE), ("base_velocity", BASE_VELOCITY)):
        names = [c.name for c in columns if c.quantity == quantity]
        if names and sorted(names) != sorted(coordinates):
            raise InputError(f"{where}: {quantity} has columns {', '.join(names)}; all of "
                             f"{', '.join(coordinates)} or none expected")
    if ("base_pose" in present) != ("base_velocity" in present):
        raise InputError(f"{where}: base_pose and base_velocity come together (the emulated free-floating base)")
    return columns
