"""A trial log: what the rig measured during one trial, one CSV row every 1 ms.

Format (version 1): ``#`` comment lines first (``# key: value`` metadata, e.g. the run
and the simulated rig of a simulated trial), then one header line naming every column
as ``quantity:name [unit]`` (:mod:`planner.trial.columns`), then one row per 1 ms from
t = 0 s: arm joint angles (rates optional), the DD torques applied (each held until the
next row), the wire tensions as their sensors read them, the wire lengths (gimbal to
suspension point; their change is the pay-out), the suspension joints and, for a
free-floating robot, the emulated base pose and velocity.

:func:`read_log` checks the format and every value, and :func:`fitted_to` a log against
the robot and rig of a run; both raise :class:`planner.errors.InputError` naming the file,
the line, the column, the value and what is allowed.
"""

from __future__ import annotations

import io
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from planner.errors import InputError, printable
from planner.output import write_file
from planner.setup import FINE_STEP_S, Setup
from planner.trial.columns import BASE_POSE, BASE_VELOCITY, TIME, Column, column, parse_header

FORMAT = "spacebed trial log 1"
"""The first comment line of a log this version writes (logs without it are read too)."""

TIME_TOLERANCE_S = 1e-6
"""Allowed deviation of a row's time from its place on the 1 ms grid, s."""

QUATERNION_TOLERANCE = 1e-6
"""Allowed deviation from 1 of the norm of a logged base quaternion."""

JOINT_RANGE_TOLERANCE_RAD = 1e-3
"""How far a logged arm joint angle may read beyond the model's joint range, rad."""

MAX_LOG_BYTES = 1 << 30
"""Largest log file read."""

DIGITS = "%.10g"
"""Number format of a written value."""


@dataclass(frozen=True)
class TrialLog:
    """The series of one trial, K rows on the 1 ms grid ``t`` (K,) s; columns as named.

    ``q``, ``tau`` (K, n) rad, N·m (``v`` (K, n) rad/s or None); ``tension_N``,
    ``length_m`` (K, nw) N, m; ``suspension_q`` (K, 4·ns) rad|m (``suspension_units``);
    ``base_pose`` (K, 7) and ``base_velocity`` (K, 6) for a free-floating base, else None.
    ``source`` names the file; ``first_line`` is the file line of row 0; ``metadata``
    the ``# key: value`` lines.
    """

    source: str
    metadata: tuple[tuple[str, str], ...]
    first_line: int
    t: np.ndarray
    joint_names: tuple[str, ...]
    q: np.ndarray
    v: np.ndarray | None
    tau: np.ndarray
    wire_names: tuple[str, ...]
    tension_N: np.ndarray
    length_m: np.ndarray
    suspension_names: tuple[str, ...]
    suspension_units: tuple[str, ...]
    suspension_q: np.ndarray
    base_pose: np.ndarray | None
    base_velocity: np.ndarray | None

    @property
    def rows(self) -> int:
        """Number of 1 ms rows."""
        return int(self.t.size)

    @property
    def duration_s(self) -> float:
        """Time of the last row, s."""
        return float(self.t[-1])

    def columns(self) -> list[tuple[Column, np.ndarray]]:
        """Every column with its values (K,), in the order written."""
        out: list[tuple[Column, np.ndarray]] = [(column(TIME), self.t)]
        if self.base_pose is not None and self.base_velocity is not None:
            out += [(column("base_pose", c, "m" if i < 3 else "1"), self.base_pose[:, i])
                    for i, c in enumerate(BASE_POSE)]
            out += [(column("base_velocity", c, "m/s" if i < 3 else "rad/s"), self.base_velocity[:, i])
                    for i, c in enumerate(BASE_VELOCITY)]
        for quantity, names, values in (("q", self.joint_names, self.q), ("v", self.joint_names, self.v),
                                        ("tau", self.joint_names, self.tau),
                                        ("tension", self.wire_names, self.tension_N),
                                        ("length", self.wire_names, self.length_m)):
            if values is not None:
                out += [(column(quantity, name), values[:, j]) for j, name in enumerate(names)]
        out += [(column("suspension_q", name, unit), self.suspension_q[:, j])
                for j, (name, unit) in enumerate(zip(self.suspension_names, self.suspension_units))]
        return out

    def text(self) -> str:
        """The log as CSV text (format version 1)."""
        stream = io.StringIO()
        stream.write(f"# {FORMAT}\n")
        for key, value in self.metadata:
            stream.write(f"# {key}: {value}\n")
        columns = self.columns()
        np.savetxt(stream, np.column_stack([values for _, values in columns]), fmt=DIGITS, delimiter=",",
                   header=",".join(c.header for c, _ in columns), comments="")
        return stream.getvalue()

    def line_of(self, row: int) -> int:
        """The file line (1-based) of row ``row``."""
        return self.first_line + row


def write_log(path: Path, log: TrialLog, force: bool = False) -> Path:
    """Write ``log`` to ``path`` atomically (temporary file beside it, then rename); a file is
    replaced only with ``force``.  Returns the path written."""
    return write_file(path, log.text(), force)


def _fail(where: str, line: int, cell: str, value: str, allowed: str) -> InputError:
    return InputError(f"{where}: line {line}, column {printable(repr(cell))}: value {printable(repr(value))}: "
                      f"{allowed}")


def _numbers(where: str, lines: list[str], first_line: int, columns: tuple[Column, ...]) -> np.ndarray:
    """The data rows as numbers (K, columns); InputError naming the first bad line and cell."""
    if not lines:
        raise InputError(f"{where}: no data rows after the header; at least 2 rows, 1 ms apart, expected")
    try:
        values = np.loadtxt(io.StringIO("\n".join(lines)), delimiter=",", comments=None, ndmin=2, dtype=float)
    except ValueError:
        values = None
    if values is None or values.shape != (len(lines), len(columns)):
        for i, line in enumerate(lines):
            cells = line.split(",")
            if len(cells) != len(columns):
                raise InputError(f"{where}: line {first_line + i}: {len(cells)} cells; {len(columns)} expected, "
                                 f"one per header column")
            for cell, c in zip(cells, columns):
                try:
                    float(cell)
                except ValueError:
                    raise _fail(where, first_line + i, c.header, cell, f"a number in [{c.unit}] expected") \
                        from None
        raise InputError(f"{where}: the rows cannot be read as numbers")
    bad = np.argwhere(~np.isfinite(values))
    if bad.size:
        row, col = (int(i) for i in bad[0])
        raise _fail(where, first_line + row, columns[col].header, lines[row].split(",")[col],
                    "a finite number expected")
    return values


def _check_time(where: str, t: np.ndarray, first_line: int) -> None:
    if t.size < 2:
        raise InputError(f"{where}: {t.size} data row(s); at least 2 rows, 1 ms apart, expected")
    off = np.abs(t - FINE_STEP_S * np.arange(t.size))
    if off.max() > TIME_TOLERANCE_S:
        row = int(np.argmax(off > TIME_TOLERANCE_S))
        raise _fail(where, first_line + row, column(TIME).header, repr(float(t[row])),
                    f"rows every {FINE_STEP_S * 1e3:g} ms from 0 s expected: {row * FINE_STEP_S:.3f} s here")


def read_log(path: Path) -> TrialLog:
    """Read and check the trial log at ``path`` (module docstring); InputError names what is wrong."""
    path = Path(path)
    where = str(path)
    if not path.is_file():
        raise InputError(f"{where}: missing or not a file; a trial log (CSV) expected")
    if path.stat().st_size > MAX_LOG_BYTES:
        raise InputError(f"{where}: {path.stat().st_size} bytes; a log of at most {MAX_LOG_BYTES} bytes expected")
    try:
        lines = path.read_bytes().decode("utf-8").splitlines()
    except UnicodeDecodeError as error:
        raise InputError(f"{where}: not UTF-8 text ({error.reason} at byte {error.start})") from error
    header = next((i for i, line in enumerate(lines) if not line.startswith("#")), None)
    if header is None:
        raise InputError(f"{where}: no header line; a line naming every column ('t [s],q:J1 [rad],...') expected "
                         f"after the '#' comment lines")
    metadata = tuple((key.strip(), value.strip()) for key, sep, value in
                     (line[1:].partition(":") for line in lines[:header]) if sep)
    columns = parse_header(f"{where}: line {header + 1} (header)", lines[header].split(","))
    data = lines[header + 1:]
    while data and not data[-1].strip():
        data.pop()
    first_line = header + 2
    blank = next((i for i, line in enumerate(data) if not line.strip() or line.startswith("#")), None)
    if blank is not None:
        raise InputError(f"{where}: line {first_line + blank}: an empty or comment line among the rows; one row "
                         f"of numbers per line expected")
    values = _numbers(where, data, first_line, columns)
    _check_time(where, values[:, 0], first_line)

    index = {(c.quantity, c.name): i for i, c in enumerate(columns)}

    def series(quantity: str, names: tuple[str, ...]) -> np.ndarray:
        return values[:, [index[(quantity, name)] for name in names]]

    def names_of(quantity: str) -> tuple[str, ...]:
        return tuple(c.name for c in columns if c.quantity == quantity)

    joints, wires, suspension = names_of("q"), names_of("tension"), names_of("suspension_q")
    for quantity, names, other in (("v", joints, "q"), ("tau", joints, "q"), ("length", wires, "tension")):
        found = names_of(quantity)
        if found and set(found) != set(names):
            raise InputError(f"{where}: {quantity} columns for {', '.join(found)}; one per {other} column "
                             f"({', '.join(names)}) expected")
    pose = series("base_pose", BASE_POSE) if names_of("base_pose") else None
    if pose is not None:
        norms = np.abs(np.linalg.norm(pose[:, 3:], axis=1) - 1.0)
        if norms.max() > QUATERNION_TOLERANCE:
            row = int(np.argmax(norms))
            raise _fail(where, first_line + row, column("base_pose", "qw", "1").header, repr(float(pose[row, 6])),
                        f"a unit quaternion (qx, qy, qz, qw) expected; its norm is {norms[row] + 1.0:.9g}")
    return TrialLog(source=where, metadata=metadata, first_line=first_line, t=values[:, 0], joint_names=joints,
                    q=series("q", joints), v=series("v", joints) if names_of("v") else None,
                    tau=series("tau", joints), wire_names=wires, tension_N=series("tension", wires),
                    length_m=series("length", wires), suspension_names=suspension,
                    suspension_units=tuple(c.unit for c in columns if c.quantity == "suspension_q"),
                    suspension_q=series("suspension_q", suspension), base_pose=pose,
                    base_velocity=series("base_velocity", BASE_VELOCITY) if pose is not None else None)


def _reordered(log: TrialLog, what: str, have: tuple[str, ...], want: tuple[str, ...]) -> list[int]:
    """Column indices that put ``have`` in the model's order ``want``; InputError if the sets differ."""
    if set(have) != set(want):
        missing, extra = sorted(set(want) - set(have)), sorted(set(have) - set(want))
        raise InputError(f"{log.source}: the log's {what} are {', '.join(have)}; the run's robot and rig have "
                         f"{', '.join(want)}" + (f" (missing {', '.join(missing)})" if missing else "")
                         + (f" (not in the run: {', '.join(extra)})" if extra else ""))
    return [have.index(name) for name in want]


def _within(log: TrialLog, quantity: str, names: tuple[str, ...], values: np.ndarray, lower: np.ndarray,
            upper: np.ndarray, allowed: str) -> None:
    outside = (values < lower) | (values > upper)
    if outside.any():
        row, col = (int(i) for i in np.argwhere(outside)[0])
        raise _fail(log.source, log.line_of(row), column(quantity, names[col]).header, repr(float(values[row, col])),
                    allowed.format(lower=float(np.broadcast_to(lower, values.shape[1:])[col]),
                                   upper=float(np.broadcast_to(upper, values.shape[1:])[col])))


def suspension_joints(setup: Setup) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The suspension joints of ``setup``'s rig in wire order, and their units ("rad" or "m")."""
    names = tuple(n for arm in setup.arms for n in arm.joint_names)
    units = tuple(unit for arm in setup.arms for unit in arm.joint_units)
    return names, units


def fitted_to(log: TrialLog, setup: Setup) -> TrialLog:
    """``log`` with its columns in the run's order (arm joints, wires, suspension joints), after
    checking that it is a log of ``setup``'s robot and rig and that its values are physical:
    arm joints inside the model's ranges, tensions inside the sensors' range, wire lengths
    between 0 and the suspension height."""
    robot, rig = setup.robot, setup.rig
    joints = _reordered(log, "arm joints", log.joint_names, tuple(robot.arm_joint_names))
    wires = _reordered(log, "wires", log.wire_names, tuple(robot.gimbal_frames))
    names, units = suspension_joints(setup)
    suspension = _reordered(log, "suspension joints", log.suspension_names, names)
    for name, unit, given in zip(names, units, np.asarray(log.suspension_units)[suspension]):
        if given != unit:
            raise InputError(f"{log.source}: column {column('suspension_q', name, given).header!r}: the run's "
                             f"suspension joint {name} is in [{unit}]")
    if robot.floating != (log.base_pose is not None):
        raise InputError(f"{log.source}: the run's robot has a {'free-floating' if robot.floating else 'fixed'} "
                         f"base: base_pose and base_velocity columns {'expected' if robot.floating else 'not allowed'}")
    out = replace(log, joint_names=tuple(robot.arm_joint_names), q=log.q[:, joints], tau=log.tau[:, joints],
                  v=None if log.v is None else log.v[:, joints], wire_names=tuple(robot.gimbal_frames),
                  tension_N=log.tension_N[:, wires], length_m=log.length_m[:, wires], suspension_names=names,
                  suspension_units=units, suspension_q=log.suspension_q[:, suspension])
    arm_q = robot.arm_q_indices
    lower, upper = robot.model.lowerPositionLimit[arm_q], robot.model.upperPositionLimit[arm_q]
    _within(out, "q", out.joint_names, out.q, lower - JOINT_RANGE_TOLERANCE_RAD, upper + JOINT_RANGE_TOLERANCE_RAD,
            "inside the joint's range {lower:.6g}..{upper:.6g} rad expected")
    _within(out, "tension", out.wire_names, out.tension_N, np.array(rig.wires.sensor_min_N),
            np.array(rig.wires.sensor_max_N), "inside the tension sensor's range {lower:.6g}..{upper:.6g} N expected")
    _within(out, "length", out.wire_names, out.length_m, np.array(0.0), np.array(rig.suspension_height_m),
            "a wire length between {lower:g} m and the suspension height {upper:g} m expected")
    return out
