"""A run folder read for the 3-D view: its arrays, its report and the models of its scenario.

A planning run or a retime output folder holds ``plan.npz`` (10 ms grid), ``verification.npz``
(1 ms grid) and ``report.json`` (DESIGN.md §5).  :func:`read_run` reads the three, checks the
keys and shapes the view needs, and rebuilds the robot and the suspension arms from the
resolved scenario in ``report.json``.  Every problem is an :class:`~planner.errors.InputError`
naming the file and what was expected (the ``spacebed`` command exits 2).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dynamics.errors import FrameNotFoundError, SuspensionReachError
from planner.errors import InputError
from planner.problem import scenario_from_resolved
from planner.setup import Setup, make_setup
from studies.run_plots import load_run

Arrays = dict[str, np.ndarray]

RUN_FILES = ("plan.npz", "verification.npz", "report.json")
"""The files a run folder must hold for the view."""


@dataclass(frozen=True)
class RunFolder:
    """One run folder, read.

    - path: the folder; report: ``report.json`` as parsed (a JSON object).
    - plan: ``plan.npz`` (K samples on the 10 ms grid); verification: ``verification.npz`` (K1 on 1 ms).
    - setup: the robot, rig and suspension arms of the run's resolved scenario.
    """

    path: Path
    report: dict[str, object]
    plan: Arrays
    verification: Arrays
    setup: Setup

    @property
    def name(self) -> str:
        """The scenario's name, as the report gives it."""
        scenario = self.report.get("scenario")
        return str(scenario.get("name", "?")) if isinstance(scenario, dict) else "?"

    @property
    def status(self) -> str:
        """The run's ``status`` ("ok", "failed", ...)."""
        return str(self.report.get("status", "?"))


def _read_report(path: Path) -> dict[str, object]:
    """``report.json`` parsed; InputError if it is missing, malformed or not a JSON object."""
    try:
        report = json.loads(path.read_text())
    except FileNotFoundError as error:
        raise InputError(f"{path}: missing; a run folder holds {', '.join(RUN_FILES)}") from error
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise InputError(f"{path}: cannot be read as JSON ({error}); expected the report of a run") from error
    if not isinstance(report, dict):
        raise InputError(f"{path}: holds a {type(report).__name__}; expected a JSON object (the report of a run)")
    return report


def _check_shapes(path: Path, plan: Arrays, verification: Arrays, setup: Setup) -> None:
    """InputError unless the arrays fit the scenario's robot and rig."""
    robot, k = setup.robot, len(plan["t"])
    n_arm, nw = len(robot.arm_joint_names), len(robot.gimbal_frames)
    expected = {"q": (k, robot.model.nq), "suspension_q": (k, 4 * len(setup.arms)), "wire_tension": (k, nw)}
    for key, shape in expected.items():
        if plan[key].shape != shape:
            raise InputError(f"{path / 'plan.npz'}: {key!r} has shape {plan[key].shape}; the scenario in "
                             f"report.json ({robot.model.name}, {nw} wires) needs {shape}")
    k1 = len(verification["t"])
    for key in ("q_space", "q_ground"):
        if verification[key].shape != (k1, n_arm):
            raise InputError(f"{path / 'verification.npz'}: {key!r} has shape {verification[key].shape}; "
                             f"expected ({k1}, {n_arm}) arm joint angles")
    if verification["wire_tension_ground"].shape != (k1, nw):
        raise InputError(f"{path / 'verification.npz'}: 'wire_tension_ground' has shape "
                         f"{verification['wire_tension_ground'].shape}; expected ({k1}, {nw})")
    if k < 2 or k1 < 2 or np.any(np.diff(plan["t"]) <= 0.0) or np.any(np.diff(verification["t"]) <= 0.0):
        raise InputError(f"{path}: the time grids 't' of plan.npz ({k} samples) and verification.npz "
                         f"({k1}) must hold at least 2 strictly increasing times, s")


def read_run(run_dir: Path) -> RunFolder:
    """Read the run folder ``run_dir`` (a planning run or a retime output) for the view."""
    path = Path(run_dir)
    if not path.is_dir():
        raise InputError(f"RUN_DIR {str(path)!r}: not a folder; give a run folder holding {', '.join(RUN_FILES)}")
    report = _read_report(path / "report.json")
    missing = [name for name in RUN_FILES[:2] if not (path / name).is_file()]
    if missing:
        raise InputError(f"{path}: no {' or '.join(missing)} (report status {report.get('status')!r}); only a "
                         f"verified run can be viewed")
    try:
        plan, verification = load_run(path)
    except (OSError, ValueError) as error:
        raise InputError(f"{path}: {error}") from error
    scenario = scenario_from_resolved(report.get("scenario"), str(path / "report.json"))
    try:
        setup = make_setup(scenario)
    except (FrameNotFoundError, SuspensionReachError) as error:
        raise InputError(f"{path / 'report.json'}: scenario {scenario.name}: {error}") from error
    _check_shapes(path, plan, verification, setup)
    return RunFolder(path=path, report=report, plan=plan, verification=verification, setup=setup)
