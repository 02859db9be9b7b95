"""The result folder of a planning run (DESIGN.md §5): written atomically, loaded with checks.

:func:`write_run` writes through :func:`planner.output.write_folder` (a staging folder
swapped in when complete, with the ``.spacebed-run`` marker); an infeasible or failed
plan writes only ``report.json`` (status not "ok") and no ``plan.npz``.
:func:`load_plan` reads ``report.json`` and ``plan.npz`` back and raises InputError
naming the file, the key or array and what is expected for anything damaged.
"""

from __future__ import annotations

import csv
import json
import os
import zipfile
import zlib
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import numpy as np
from numpy.lib.npyio import NpzFile

from dynamics.robot import RobotModel
from planner.errors import InputError
from planner.faults import safety_rows
from planner.limits import speed_bound, torque_bound
from planner.output import describe, write_folder
from planner.plan import LimitReport, Plan, PlanStatus, SolverStats
from planner.rig import RigSchedule, write_motor_csv, write_rig_csv
from planner.setup import Setup
from planner.trajectory import sample_plan
from planner.verify import Verification, attitude_angle

SAMPLES_PER_RIG_PERIOD = 10
"""1 ms verification samples per 10 ms rig sample."""

MAX_PLAN_DURATION_S = 3600.0
"""Longest plan a run folder may hold, s (a guard against damaged knot times)."""

REPORT_MAX_BYTES = 64 * 2**20
"""Largest report.json read back."""

QUATERNION_TOLERANCE = 1e-6
"""Allowed deviation from 1 of a stored base quaternion's norm."""

T = TypeVar("T")


def report_dict(setup: Setup, plan: Plan, status: PlanStatus, limits: tuple[LimitReport, ...],
                verification: Verification | None, message: str) -> dict[str, object]:
    """The report.json content."""
    return {
        "status": status.value,
        "message": message,
        "scenario": setup.scenario.to_dict(),
        "solver": plan.solver.to_dict(),
        "limits": {limit.name: limit.to_dict() for limit in limits},
        "limits_at_knots": {limit.name: limit.to_dict() for limit in plan.limits},
        "fidelity": verification.fidelity if verification is not None else {},
        "rig_uncertainty": {"joint_error_by_corner_rad": verification.corner_errors} if verification else {},
        "duration_s": plan.duration_s,
        "knots": int(plan.t_knots.size - 1),
    }


def plan_arrays(setup: Setup, plan: Plan, schedule: RigSchedule, verification: Verification
                ) -> dict[str, np.ndarray]:
    """plan.npz's arrays (DESIGN.md §5) of ``plan`` with its rig ``schedule`` (10 ms) and ``verification``."""
    samples = sample_plan(plan, setup.robot, schedule.t)
    return {
        "t_fine": verification.t[:-1], "tau_rig": verification.tau_rig,
        "t": schedule.t, "q": samples.q, "v": samples.v, "tau": samples.tau,
        "joint_names": np.array(setup.robot.arm_joint_names),
        "gimbal_xyz": schedule.gimbal_xyz, "suspension_point_xyz": schedule.suspension_point_xyz,
        "suspension_q": schedule.suspension_q, "suspension_v": schedule.suspension_v,
        "suspension_a": schedule.suspension_a, "suspension_force": schedule.suspension_force,
        "wire_tension": schedule.wire_tension, "wire_length": schedule.wire_length,
        "wire_inclination": schedule.wire_inclination, "wire_names": np.array(schedule.wire_names),
        "suspension_joint_names": np.array(schedule.suspension_joint_names),
        "knot_t": plan.t_knots, "knot_q": plan.q_knots, "knot_v": plan.v_knots, "knot_a": plan.a_arm,
        "ocp_decision": plan.decision,
        **({"ocp_lam_x": plan.multipliers[0], "ocp_lam_g": plan.multipliers[1]} if plan.multipliers else {}),
    }


def _verification_arrays(setup: Setup, verification: Verification) -> dict[str, np.ndarray]:
    rig, limits = setup.rig, setup.scenario.limits
    ground = verification.ground
    base = verification.space.base_pose
    attitude = np.zeros(verification.t.size) if base is None else attitude_angle(base)
    return {
        "t": verification.t, "q_plan": verification.q_plan, "q_space": verification.q_space,
        "q_ground": verification.q_ground,
        "tau_limit": torque_bound(setup), "speed_limit": speed_bound(setup),
        "wire_tension_ground": ground.wire_tension, "wire_inclination_ground": ground.wire_inclination,
        "tension_min_N": np.array(rig.wires.usable_min_N), "tension_max_N": np.array(rig.wires.usable_max_N),
        "inclination_limit_rad": np.array(limits.inclination_rad), "base_attitude_space_rad": attitude,
    }


def _write_safety_csv(setup: Setup, path: Path) -> None:
    """The rig safety monitor's thresholds (channel, column, bound, unit, source), for a real rig to use."""
    header, rows = safety_rows(setup)
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(header)
        writer.writerows(rows)


def write_rig_files(folder: Path, setup: Setup, schedule: RigSchedule, verification: Verification) -> list[Path]:
    """The rig's files of a run in ``folder``: one CSV per suspension arm and tension servo (``schedule``,
    10 ms), the DD motors' schedule (1 ms) and the safety monitor's thresholds."""
    written = write_rig_csv(schedule, folder, setup.arms)
    written.append(write_motor_csv(verification.t[:-1], verification.tau_rig, setup.robot.arm_joint_names,
                                   folder / "dd_motors.csv"))
    _write_safety_csv(setup, folder / "safety.csv")
    return [*written, folder / "safety.csv"]


def _write_json(path: Path, content: dict[str, object]) -> None:
    path.write_text(json.dumps(content, indent=2, default=float) + "\n")


def write_run(out: Path, force: bool, report: dict[str, object], setup: Setup | None = None,
              plan: Plan | None = None, schedule: RigSchedule | None = None,
              verification: Verification | None = None,
              plots: Callable[[Path], list[Path]] | None = None, kind: str = "plan") -> Path:
    """Write the folder: always report.json; plan.npz, verification.npz, rig/ and
    figures/ only for a feasible, verified plan (``schedule`` given).  ``kind`` ("plan",
    "retime") goes into the marker.  Raises InputError naming ``--out`` where it cannot."""

    def fill(staging: Path) -> None:
        _write_json(staging / "report.json", report)
        if report["status"] == PlanStatus.OK.value and setup and plan and schedule and verification:
            rig_schedule = schedule.every(SAMPLES_PER_RIG_PERIOD)
            np.savez(staging / "plan.npz", allow_pickle=False,
                     **plan_arrays(setup, plan, rig_schedule, verification))
            np.savez(staging / "verification.npz", allow_pickle=False, **_verification_arrays(setup, verification))
            write_rig_files(staging / "rig", setup, rig_schedule, verification)
            if plots is not None:
                plots(staging)

    return write_folder(out, kind, fill, force)


# --- loading ------------------------------------------------------------------------------


def _shown(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:80] + "..."


def _number(value: object) -> float | None:
    """``value`` as a finite float, or None where it is not a finite JSON number."""
    if isinstance(value, int | float) and not isinstance(value, bool) and np.isfinite(value):
        return float(value)
    return None


def _count(value: object) -> int | None:
    """``value`` as a whole number >= 0, or None."""
    return value if isinstance(value, int) and not isinstance(value, bool) and value >= 0 else None


def _text(value: object) -> str | None:
    return value if isinstance(value, str) else None


def _field(where: Path, content: dict[str, object], key: str, parse: Callable[[object], T | None],
           expected: str, prefix: str = "") -> T:
    value = content.get(key)
    parsed = parse(value)
    if parsed is None:
        raise InputError(f"{where}: {prefix}{key}: {expected} expected, found "
                         f"{'nothing' if key not in content else _shown(value)}")
    return parsed


def _read_report(path: Path) -> tuple[dict[str, object], SolverStats, int, float]:
    """report.json with its solver statistics, knot count and duration in s, each checked."""
    if not path.is_file():
        raise InputError(f"{path}: missing or not a file: not a planning run folder")
    if path.stat().st_size > REPORT_MAX_BYTES:
        raise InputError(f"{path}: {path.stat().st_size} bytes; a report of at most {REPORT_MAX_BYTES} expected")
    try:
        report = json.loads(path.read_bytes())
    except (UnicodeDecodeError, ValueError, RecursionError) as error:
        raise InputError(f"{path}: not JSON: {str(error)[:120]}") from error
    if not isinstance(report, dict):
        raise InputError(f"{path}: a JSON object expected, found a JSON {type(report).__name__}")
    statuses = {status.value for status in PlanStatus}
    _field(path, report, "status", lambda v: v if v in statuses else None,
           "one of " + ", ".join(sorted(statuses)))
    _field(path, report, "scenario", lambda v: v if isinstance(v, dict) else None, "an object (the resolved scenario)")
    solver = _field(path, report, "solver", lambda v: v if isinstance(v, dict) else None,
                    "an object (name, iterations, solve_time_s, build_time_s, return_status)")
    stats = SolverStats(_field(path, solver, "name", _text, "a string", "solver."),
                        _field(path, solver, "iterations", _count, "a whole number >= 0", "solver."),
                        _field(path, solver, "solve_time_s", _number, "a finite number of s", "solver."),
                        _field(path, solver, "build_time_s", _number, "a finite number of s", "solver."),
                        _field(path, solver, "return_status", _text, "a string", "solver."))
    knots = _field(path, report, "knots", lambda v: _count(v) or None, "a whole number >= 1")
    duration = _field(path, report, "duration_s",
                      lambda v: d if (d := _number(v)) is not None and 0.0 < d <= MAX_PLAN_DURATION_S else None,
                      f"a duration in s in (0, {MAX_PLAN_DURATION_S:g}]")
    return report, stats, knots, duration


def _read_array(path: Path, data: NpzFile, name: str, ndim: int) -> np.ndarray:
    """Array ``name`` of plan.npz: real numbers, finite, with ``ndim`` dimensions."""
    if name not in data.files:
        raise InputError(f"{path}: no array {name!r}; a run folder's plan.npz holds knot_t, knot_q, knot_v, knot_a")
    try:
        array = data[name]
    except ValueError as error:
        raise InputError(f"{path}: array {name!r} cannot be read ({error}); numbers expected, "
                         f"pickled objects are refused") from error
    except (OSError, EOFError, zipfile.BadZipFile, zlib.error, NotImplementedError) as error:
        raise InputError(f"{path}: array {name!r} is damaged: {error}") from error
    if array.dtype.kind not in "iuf":
        raise InputError(f"{path}: array {name!r} holds {array.dtype}; real numbers expected")
    if array.ndim != ndim:
        raise InputError(f"{path}: array {name!r} has shape {array.shape}; {ndim} dimension(s) expected")
    bad = np.argwhere(~np.isfinite(array))
    if bad.size:
        raise InputError(f"{path}: array {name!r} holds NaN or inf (at index {tuple(int(i) for i in bad[0])}); "
                         f"finite values expected")
    return np.asarray(array, dtype=float)


def _read_plan_arrays(path: Path) -> dict[str, np.ndarray]:
    """The knot arrays (and the solver's vectors, where stored) of plan.npz, shapes checked."""
    if not zipfile.is_zipfile(path):
        raise InputError(f"{path}: not a NumPy .npz archive (not a zip file)")
    try:
        archive = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, NotImplementedError) as error:
        raise InputError(f"{path}: cannot be read as a NumPy .npz archive: {error}") from error
    if not isinstance(archive, NpzFile):
        raise InputError(f"{path}: a single array, not a NumPy .npz archive")
    with archive as data:
        arrays = {name: _read_array(path, data, name, ndim)
                  for name, ndim in (("knot_t", 1), ("knot_q", 2), ("knot_v", 2), ("knot_a", 2))}
        arrays |= {name: _read_array(path, data, name, 1)
                   for name in ("ocp_decision", "ocp_lam_x", "ocp_lam_g") if name in data.files}
    t = arrays["knot_t"]
    if t.size < 2 or np.any(np.diff(t) <= 0.0) or t[-1] - t[0] > MAX_PLAN_DURATION_S:
        raise InputError(f"{path}: array 'knot_t' ({t.size} values from {t[0] if t.size else 0:.6g} s): at least "
                         f"2 increasing knot times spanning at most {MAX_PLAN_DURATION_S:g} s expected")
    for name, rows in (("knot_q", t.size), ("knot_v", t.size), ("knot_a", t.size - 1)):
        if arrays[name].shape[0] != rows or arrays[name].shape[1] == 0:
            raise InputError(f"{path}: array {name!r} has shape {arrays[name].shape}; ({rows}, n) expected "
                             f"for {t.size} knot times")
    if ("ocp_lam_x" in arrays) != ("ocp_lam_g" in arrays) or ("ocp_lam_x" in arrays and "ocp_decision" not in arrays):
        raise InputError(f"{path}: arrays 'ocp_lam_x' and 'ocp_lam_g' come together, with 'ocp_decision'")
    if "ocp_lam_x" in arrays and arrays["ocp_lam_x"].size != arrays["ocp_decision"].size:
        raise InputError(f"{path}: array 'ocp_lam_x' has {arrays['ocp_lam_x'].size} values; one per decision "
                         f"variable ({arrays['ocp_decision'].size}) expected")
    return arrays


def load_plan(run_dir: Path) -> tuple[dict[str, object], Plan]:
    """report.json and the Plan (from its knot arrays) of a run folder.

    Raises InputError naming the file, the key or array and what is expected where either
    file is missing or damaged; :func:`check_plan_fits` checks the plan against a robot.
    """
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        found = "does not exist" if not os.path.lexists(run_dir) else f"is {describe(run_dir)}"
        raise InputError(f"{run_dir}: {found}; a planning run folder expected")
    report, solver, knots, duration = _read_report(run_dir / "report.json")
    plan_path = run_dir / "plan.npz"
    if not plan_path.is_file():
        raise InputError(f"{run_dir}: no plan.npz (status {report['status']!r}): nothing to load")
    arrays = _read_plan_arrays(plan_path)
    t = arrays["knot_t"]
    if t.size - 1 != knots or abs(t[-1] - t[0] - duration) > 1e-6 * max(1.0, duration):
        raise InputError(f"{run_dir / 'report.json'} says {knots} knots over {duration:.9g} s (knots, duration_s), "
                         f"{plan_path} holds {t.size - 1} over {t[-1] - t[0]:.9g} s (knot_t): the two files do "
                         f"not belong together")
    plan = Plan(status=PlanStatus.OK, message="loaded", t_knots=t, q_knots=arrays["knot_q"],
                v_knots=arrays["knot_v"], a_arm=arrays["knot_a"], limits=(), solver=solver,
                decision=arrays.get("ocp_decision", np.zeros(0)),
                multipliers=(arrays["ocp_lam_x"], arrays["ocp_lam_g"]) if "ocp_lam_x" in arrays else None)
    return report, plan


def check_plan_fits(run_dir: Path, plan: Plan, robot: RobotModel) -> None:
    """Raise InputError unless ``plan`` (loaded from ``run_dir``) has the shapes of ``robot``'s
    configuration, velocity and arm joints, and unit base quaternions for a floating base."""
    model = robot.model
    for name, array, width, what in (("knot_q", plan.q_knots, model.nq, "configuration coordinates"),
                                     ("knot_v", plan.v_knots, model.nv, "velocity coordinates"),
                                     ("knot_a", plan.a_arm, len(robot.arm_joint_names), "arm joints")):
        if array.shape[1] != width:
            raise InputError(f"{run_dir}/plan.npz: array {name!r} has {array.shape[1]} columns; the scenario's "
                             f"robot has {width} {what}: a plan of another robot")
    if robot.floating:
        norms = np.linalg.norm(plan.q_knots[:, 3:7], axis=1)
        if np.any(np.abs(norms - 1.0) > QUATERNION_TOLERANCE):
            raise InputError(f"{run_dir}/plan.npz: array 'knot_q': base quaternion (columns 3..6) of norm "
                             f"{norms[np.argmax(np.abs(norms - 1.0))]:.9g}; unit quaternions expected")
