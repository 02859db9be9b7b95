"""A planning run as the trials read it: its set-up, its plan and the rig's motor schedule.

The schedule is ``tau_rig`` of plan.npz (DESIGN.md §5): what the DD motors apply on the
rig, on the 1 ms grid ``t_fine``, each value held over its step.  A trial replays it from
the plan's initial state.
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dynamics.errors import FrameNotFoundError, SuspensionReachError
from planner.errors import InputError
from planner.plan import Plan
from planner.problem import scenario_from_resolved
from planner.run import check_plan_fits, load_plan
from planner.setup import Setup, fine_times, make_setup
from planner.trajectory import sample_plan

GRID_TOLERANCE_S = 1e-9
"""Allowed deviation of a stored ``t_fine`` from the plan's 1 ms grid, s."""


@dataclass(frozen=True)
class TrialRun:
    """A run folder's content for trials: ``report`` (report.json), ``plan``, ``setup`` (from the
    resolved scenario), the 1 ms grid ``t`` (K,) s, the motor schedule ``tau_rig`` (K−1, n) N·m
    held over each step, and the plan's initial state ``q0`` (nq,), ``v0`` (nv,)."""

    run_dir: Path
    report: dict[str, object]
    plan: Plan
    setup: Setup
    t: np.ndarray
    tau_rig: np.ndarray
    q0: np.ndarray
    v0: np.ndarray

    @property
    def duration_s(self) -> float:
        """The manoeuvre's duration, s."""
        return float(self.t[-1])


def _schedule(path: Path, t: np.ndarray, n: int) -> np.ndarray:
    """``tau_rig`` (K−1, n) of plan.npz, checked against the plan's grid ``t`` (K,)."""
    try:
        with np.load(path, allow_pickle=False) as data:
            if "tau_rig" not in data.files or "t_fine" not in data.files:
                raise InputError(f"{path}: no arrays 't_fine' and 'tau_rig' (the rig's motor schedule); plan the "
                                 f"scenario again with this version of spacebed")
            t_fine, tau = np.asarray(data["t_fine"]), np.asarray(data["tau_rig"])
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as error:
        raise InputError(f"{path}: arrays 't_fine', 'tau_rig' cannot be read: {error}") from error
    if tau.dtype.kind not in "iuf" or tau.shape != (t.size - 1, n) or not np.all(np.isfinite(tau)):
        raise InputError(f"{path}: array 'tau_rig' ({tau.dtype}, shape {tau.shape}): finite torques in N·m of shape "
                         f"({t.size - 1}, {n}) expected, one row per 1 ms step of the plan")
    if t_fine.shape != (t.size - 1,) or np.abs(t_fine - t[:-1]).max() > GRID_TOLERANCE_S:
        raise InputError(f"{path}: array 't_fine' (shape {t_fine.shape}) is not the plan's 1 ms grid "
                         f"({t.size - 1} step starts over {t[-1]:.6g} s)")
    return np.asarray(tau, dtype=float)


def load_run(run_dir: Path) -> TrialRun:
    """Read a planning run folder for a trial; InputError names what is missing or damaged."""
    run_dir = Path(run_dir)
    report, plan = load_plan(run_dir)
    scenario = scenario_from_resolved(report["scenario"], str(run_dir / "report.json"))
    try:
        setup = make_setup(scenario)
    except (FrameNotFoundError, SuspensionReachError) as error:
        raise InputError(f"{run_dir / 'report.json'}: scenario {scenario.name}: {error}") from error
    check_plan_fits(run_dir, plan, setup.robot)
    t = fine_times(plan)
    tau = _schedule(run_dir / "plan.npz", t, len(setup.robot.arm_joint_names))
    start = sample_plan(plan, setup.robot, t[:1])
    return TrialRun(run_dir=run_dir, report=report, plan=plan, setup=setup, t=t, tau_rig=tau, q0=start.q[0],
                    v0=start.v[0])
