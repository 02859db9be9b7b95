"""``DIR/results.csv``: one row per task, written as each task ends; and ``DIR/summary.json``.

Columns (:func:`columns`): ``task``, ``case``, ``draw``; each swept scenario key (the TOML
literal it took); ``truth.KEY`` per drawn rig parameter (its value); ``status`` (``ok``,
``infeasible``: the plan cannot meet its limits, ``failed``: a check by simulation failed,
``error``: the task raised, ``timeout``, ``crashed``: its process died twice), ``message``;
``solver``, ``knots`` (the plan's grid: the scenario's, or the one ``knots = "auto"`` chose),
``iterations``, ``rounds`` (certification re-solves), ``attempts``;
``build_time_s``, ``solve_time_s``, ``verify_time_s``, ``task_time_s`` (s); ``binding`` and
``violated`` (limit names, ``;``-separated); ``margin.NAME`` per named limit (its smallest
margin over the task's checks, in the limit's unit; negative: violated); ``fidelity.KEY``
(the verification's, DESIGN.md §5); with a drawn rig ``truth.joint_error_rad`` and
``truth.joint_error_uncompensated_rad`` (the drawn rig's replay against space, with and
without the rig's motor schedule).  An empty cell: not computed by that kind of task.

A row is one line, flushed when written; a sweep killed while writing leaves at most a
partial last line, which :func:`read_rows` drops (that task runs again on ``--resume``).
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from planner.errors import InputError
from planner.limits import LIMITS
from planner.sweep.jobs import Cell, TaskResult
from planner.sweep.sandbox import Outcome
from planner.sweep.spec import SweepSpec
from planner.sweep.tasks import Task
from planner.sweep.truth import truth_columns

FIDELITY_KEYS = ("max_joint_error_plan_vs_space_rad", "max_joint_error_space_vs_ground_rad",
                 "max_ee_error_space_vs_ground_m", "max_joint_error_space_vs_ground_uncompensated_rad",
                 "worst_case_joint_error_space_vs_ground_rad", "max_rig_feedforward_Nm", "base_attitude_drift_rad",
                 "planned_base_attitude_drift_rad")
"""The verification's fidelity figures kept as ``fidelity.KEY`` columns."""

TRUTH_RESULTS = ("truth.joint_error_rad", "truth.joint_error_uncompensated_rad")
TIME_COLUMNS = ("build_time_s", "solve_time_s", "verify_time_s", "task_time_s")
FEASIBLE = ("ok", "failed")
"""Statuses of a task whose plan met its limits (``failed``: a check by simulation did not)."""

PERCENTILES = (5, 50, 95)


def columns(spec: SweepSpec) -> list[str]:
    """The results columns of ``spec``, in order."""
    return ["task", "case", "draw", *spec.swept_keys, *truth_columns(spec.truth), "status", "message", "solver",
            "knots", "iterations", "rounds", "attempts", *TIME_COLUMNS, "binding", "violated",
            *[f"margin.{entry.name}" for entry in LIMITS], *[f"fidelity.{key}" for key in FIDELITY_KEYS],
            *(TRUTH_RESULTS if spec.truth else ())]


def _last_line(text: str) -> str:
    lines = [line.strip() for line in text.strip().splitlines() if line.strip()]
    return lines[-1] if lines else "no detail"


def task_row(task: Task, outcome: Outcome) -> tuple[dict[str, Cell], str]:
    """The results row of ``task`` from its sandbox outcome, and the traceback of an error ("" if none)."""
    row: dict[str, Cell] = {"task": task.index, "case": task.case, "draw": task.draw, **dict(task.inputs),
                            "attempts": outcome.attempts, "task_time_s": outcome.elapsed_s}
    if outcome.status == "done":
        result: TaskResult = outcome.value()
        return {**row, **result.values, "status": result.status, "message": result.message}, result.traceback
    if outcome.status == "raised":
        return {**row, "status": "error", "message": _last_line(outcome.detail)}, outcome.detail
    return {**row, "status": outcome.status, "message": outcome.detail}, ""


def _cell(value: Cell | None) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else str(value)
    return str(value)


class ResultsWriter:
    """Appends rows to ``results.csv`` (writing the header to a new file), one flushed line each."""

    def __init__(self, path: Path, names: Sequence[str]) -> None:
        self.names = list(names)
        new = not path.exists() or path.stat().st_size == 0
        self._file = path.open("a", newline="", encoding="utf-8")
        self._writer = csv.writer(self._file, lineterminator="\n")
        if new:
            self._writer.writerow(self.names)
            self._file.flush()

    def write(self, row: dict[str, Cell]) -> None:
        self._writer.writerow([_cell(row.get(name)) for name in self.names])
        self._file.flush()

    def close(self) -> None:
        self._file.close()


def read_rows(path: Path, names: Sequence[str]) -> list[dict[str, str]]:
    """The complete rows of ``path`` (a partial last line is cut from the file); InputError if
    its header is not ``names`` (the file belongs to another sweep)."""
    if not path.exists():
        return []
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        data = data[:data.rfind(b"\n") + 1]
        with path.open("r+b") as handle:
            handle.truncate(len(data))
    reader = csv.reader(io.StringIO(data.decode("utf-8")))
    header = next(reader, None)
    if header is None:
        return []
    if header != list(names):
        raise InputError(f"{path}: its columns are not this sweep's (another SWEEP.toml, or a spacebed with other "
                         "limits wrote it): resume it with the SWEEP.toml and the spacebed that started it")
    return [dict(zip(header, values)) for values in reader if len(values) == len(header)]


def numbers(rows: Sequence[dict[str, str]], column: str) -> np.ndarray:
    """The column's numeric cells (empty cells skipped), as floats."""
    return np.array([float(row[column]) for row in rows if row.get(column, "") not in ("", "nan")], dtype=float)


def _statistics(values: np.ndarray) -> dict[str, float]:
    if values.size == 0:
        return {"count": 0}
    stats = {"count": float(values.size), "min": float(values.min()), "mean": float(values.mean()),
             "max": float(values.max())}
    stats.update({f"p{p}": float(np.percentile(values, p)) for p in PERCENTILES})
    return stats


def _names(rows: Sequence[dict[str, str]], column: str) -> dict[str, int]:
    counts = Counter(name for row in rows for name in row.get(column, "").split(";") if name)
    return dict(counts.most_common())


def summarize(rows: Sequence[dict[str, str]], spec: SweepSpec, names: Sequence[str],
              run: dict[str, Any]) -> dict[str, Any]:
    """``summary.json``: counts by status, the fraction of feasible plans, statistics of every
    fidelity and time column and of the margins, how often each limit binds or is violated,
    and ``run`` (this session's wall time, workers)."""
    statuses = Counter(row["status"] for row in rows)
    figures = [name for name in names if name.startswith("fidelity.") or name in TRUTH_RESULTS]
    return {
        "sweep": spec.file, "description": spec.description, "scenario": spec.scenario, "task": spec.task,
        "tasks": spec.n_tasks, "rows": len(rows), "missing": spec.n_tasks - len({row["task"] for row in rows}),
        "status": dict(statuses.most_common()),
        "feasible_fraction": sum(statuses[s] for s in FEASIBLE) / len(rows) if rows else 0.0,
        "fidelity": {name: _statistics(numbers(rows, name)) for name in figures if numbers(rows, name).size},
        "binding": _names(rows, "binding"), "violated": _names(rows, "violated"),
        "margins": {name: _statistics(numbers(rows, name)) for name in names
                    if name.startswith("margin.") and numbers(rows, name).size},
        "times_s": {name: {**_statistics(numbers(rows, name)), "total": float(numbers(rows, name).sum())}
                    for name in TIME_COLUMNS if numbers(rows, name).size},
        "run": run,
    }


def write_json(path: Path, content: dict[str, Any]) -> None:
    """Write ``content`` to ``path`` under a temporary name, then rename (never half a file)."""
    temporary = path.with_name(f".{path.name}.tmp")
    temporary.write_text(json.dumps(content, indent=2) + "\n", encoding="utf-8")
    temporary.replace(path)
