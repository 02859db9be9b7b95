"""``spacebed retime SOURCE --out DIR``: what to retime, and the run folder it writes.

SOURCE is a planning run folder (its plan's arm path, its scenario from ``report.json``)
or a waypoints TOML file (scenario format: the path through start, waypoints and goal).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from dynamics.errors import FrameNotFoundError, SuspensionReachError
from planner.errors import InputError
from planner.plan import PlanStatus, SolverStats
from planner.problem import Scenario, load_scenario, scenario_from_resolved
from planner.retime.algorithm import retime
from planner.retime.check import check_path
from planner.retime.kernel import PathKernel
from planner.retime.model import PathModel
from planner.retime.path import JointPath
from planner.retime.settings import RetimeError, RetimeSettings
from planner.setup import Setup, make_setup


def _setup(scenario: Scenario, source: Path) -> Setup:
    """``make_setup(scenario)``; a frame or a suspension reach the models lack is bad input."""
    try:
        return make_setup(scenario)
    except (FrameNotFoundError, SuspensionReachError) as error:
        raise InputError(f"{source}: scenario {scenario.name}: {error}") from error


def load_source(source: Path) -> tuple[Setup, JointPath, dict[str, object]]:
    """Setup, path and a description of a RUN_DIR (its plan's path, the resolved scenario of its
    report.json) or a WAYPOINTS.toml (the path through start, waypoints and goal)."""
    from planner.run import check_plan_fits, load_plan
    source = Path(source)
    if source.is_dir():
        report, plan = load_plan(source)
        setup = _setup(scenario_from_resolved(report["scenario"], str(source / "report.json")), source)
        check_plan_fits(source, plan, setup.robot)
        return setup, JointPath.from_plan(plan, setup.robot), {"kind": "run", "path": str(source),
                                                                "source_duration_s": plan.duration_s}
    if not source.is_file():
        raise InputError(f"{source}: neither a run folder nor a waypoints TOML file")
    setup = _setup(load_scenario(source), source)
    arm_q = setup.robot.arm_q_indices
    points = [setup.targets.start_q[arm_q]] + [q[arm_q] for q in setup.targets.waypoints_q]
    points.append(setup.targets.goal_q[arm_q])
    try:
        path = JointPath.through(np.array(points))
    except InputError as error:
        raise InputError(f"{source}: [start] and waypoints (or [goal]): {error}; allowed a path on which some "
                         f"joint moves") from error
    return setup, path, {"kind": "waypoints", "path": str(source)}


def _infeasible_report(setup: Setup, error: RetimeError, described: dict[str, object]) -> dict[str, object]:
    """report.json of a path that no timing retimes: status "infeasible", the error's message,
    the binding limits where known, no plan."""
    return {"status": PlanStatus.INFEASIBLE.value, "message": str(error), "scenario": setup.scenario.to_dict(),
            "solver": SolverStats("toppra", 0, 0.0, 0.0, "no timing").to_dict(),
            "limits": {limit.name: limit.to_dict() for limit in error.binding}, "fidelity": {},
            "retime": {"source": described}}


def run_retime(source: Path, out: Path, force: bool, settings: RetimeSettings = RetimeSettings(),
               plots: Callable[[Path], list[Path]] | None = None) -> int:
    """``spacebed retime SOURCE --out DIR``: retime, write the run folder, verify by simulation;
    ``plots(folder)`` writes the figures of a verified run (None: none).

    Returns the exit code: 0 ok; 1 no timing meets the limits, not certified, or verification
    failed (report.json says which); raises InputError for bad input (exit 2), such as a path
    that leaves a joint range, the suspension arms' reach or the gimbal clearance.
    """
    from planner.output import check_out_dir
    from planner.rig import plan_rig_schedule
    from planner.run import report_dict, write_run
    from planner.verify import verify

    out = Path(out)
    check_out_dir(out, force)
    started = time.perf_counter()
    total = 4
    setup, path, described = load_source(Path(source))
    print(f"[1/{total}] {described['kind']} {described['path']}: robot {setup.scenario.robot}, base "
          f"{setup.scenario.base}, path of {path.length:.4g} rad through {path.s_points.size} points", flush=True)
    kernel = PathKernel(setup)
    check_path(PathModel(setup, path, kernel, settings.base_table_points))
    try:
        result = retime(setup, path, settings, kernel)
    except RetimeError as error:
        write_run(out, force, _infeasible_report(setup, error, described), kind="retime")
        print(f"infeasible: {error}\nwrote {out / 'report.json'} (no plan.npz)")
        return 1
    plan = result.plan
    print(f"[2/{total}] TOPP-RA: {result.rounds} round(s), first {result.first_duration_s:.3f} s (worst ratio "
          f"{result.first_worst_ratio:.3f} on the 1 ms grid), certified {plan.duration_s:.3f} s (given up "
          f"{result.duration_given_up_s:.3f} s); {plan.status.value}", flush=True)
    extra = {"retime": {**result.summary(), "source": described}}
    if not plan.feasible:
        report = report_dict(setup, plan, plan.status, plan.limits, None, plan.message) | extra
        write_run(out, force, report, kind="retime")
        print(f"{plan.status.value}: {plan.message}\nwrote {out / 'report.json'} (no plan.npz)")
        return 1
    try:
        schedule = plan_rig_schedule(setup, plan)
    except SuspensionReachError as error:
        report = report_dict(setup, plan, PlanStatus.FAILED, plan.limits, None, f"rig schedule: {error}") | extra
        write_run(out, force, report, kind="retime")
        print(f"failed: rig schedule: {error}")
        return 1
    print(f"[3/{total}] rig schedules: {len(setup.arms)} suspension arm(s), {len(schedule.wire_names)} wires",
          flush=True)
    verification = verify(setup, plan, schedule)
    print(f"[4/{total}] verification by simulation: {verification.message}", flush=True)
    status = PlanStatus.OK if verification.ok else PlanStatus.FAILED
    report = report_dict(setup, plan, status, verification.limits, verification, verification.message) | extra
    write_run(out, force, report, setup, plan, schedule, verification, plots=plots, kind="retime")
    print(f"{'limit':<26}{'worst':>12}{'bound':>12}  ok")
    for limit in verification.limits:
        print(f"{limit.name:<26}{limit.worst:>12.5g}{limit.bound:>12.5g}  {'yes' if limit.ok else 'NO'}")
    print(f"{status.value}: {out}, duration {plan.duration_s:.3f} s, in {time.perf_counter() - started:.1f} s")
    return 0 if status is PlanStatus.OK else 1
