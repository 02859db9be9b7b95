"""The result folder of a planning run (DESIGN.md §5), written atomically.

Everything is written into a temporary sibling folder, which is renamed to its
final name only when complete; an infeasible or failed plan writes only
``report.json`` (status not "ok") and no ``plan.npz``.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from planner.errors import InputError
from planner.plan import LimitReport, Plan, PlanStatus, SolverStats
from planner.rig import RigSchedule, write_rig_csv
from planner.setup import Setup
from planner.trajectory import sample_plan
from planner.verify import Verification, attitude_angle

SAMPLES_PER_RIG_PERIOD = 10
"""1 ms verification samples per 10 ms rig sample."""


def check_out_dir(out: Path, force: bool) -> None:
    """Refuse to overwrite an existing folder without ``force``; create missing parents."""
    if out.exists() and not force:
        raise InputError(f"--out {out}: folder exists; pass --force to replace it")
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out}: exists and is not a folder")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise InputError(f"--out {out}: cannot create its parent folder: {error}") from error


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
        "duration_s": plan.duration_s,
        "knots": int(plan.t_knots.size - 1),
    }


def _plan_arrays(setup: Setup, plan: Plan, schedule: RigSchedule) -> dict[str, np.ndarray]:
    samples = sample_plan(plan, setup.robot, schedule.t)
    return {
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
    robot, rig, limits = setup.robot, setup.rig, setup.scenario.limits
    arm_v = robot.arm_v_indices
    ground = verification.ground
    base = verification.space.base_pose
    attitude = np.zeros(verification.t.size) if base is None else attitude_angle(base)
    return {
        "t": verification.t, "q_plan": verification.q_plan, "q_space": verification.q_space,
        "q_ground": verification.q_ground,
        "tau_limit": robot.model.effortLimit[arm_v] * limits.torque_scale - limits.gravity_margin_Nm,
        "speed_limit": robot.model.velocityLimit[arm_v] * limits.speed_scale,
        "wire_tension_ground": ground.wire_tension, "wire_inclination_ground": ground.wire_inclination,
        "tension_min_N": np.array(rig.wires.usable_min_N), "tension_max_N": np.array(rig.wires.usable_max_N),
        "inclination_limit_rad": np.array(limits.inclination_rad), "base_attitude_space_rad": attitude,
    }


def _write_json(path: Path, content: dict[str, object]) -> None:
    path.write_text(json.dumps(content, indent=2, default=float) + "\n")


def write_run(out: Path, force: bool, report: dict[str, object], setup: Setup | None = None,
              plan: Plan | None = None, schedule: RigSchedule | None = None,
              verification: Verification | None = None,
              plots: Callable[[Path], list[Path]] | None = None) -> Path:
    """Write the folder: always report.json; plan.npz, verification.npz, rig/ and
    figures/ only for a feasible, verified plan (``schedule`` given)."""
    out = Path(out)
    staging = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        if report["status"] == PlanStatus.OK.value and setup and plan and schedule and verification:
            rig_schedule = schedule.every(SAMPLES_PER_RIG_PERIOD)
            np.savez(staging / "plan.npz", **_plan_arrays(setup, plan, rig_schedule))
            np.savez(staging / "verification.npz", **_verification_arrays(setup, verification))
            write_rig_csv(rig_schedule, staging / "rig", setup.arms)
            if plots is not None:
                plots(staging)
        _write_json(staging / "report.json", report)
        if out.exists():
            shutil.rmtree(out)
        os.replace(staging, out)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return out


def load_plan(run_dir: Path) -> tuple[dict[str, object], Plan]:
    """report.json and the Plan (from its knot arrays) of a run folder."""
    report_path, plan_path = run_dir / "report.json", run_dir / "plan.npz"
    if not report_path.exists():
        raise InputError(f"{run_dir}: no report.json: not a planning run folder")
    report = json.loads(report_path.read_text())
    if not plan_path.exists():
        raise InputError(f"{run_dir}: no plan.npz (status {report.get('status')!r}): nothing to verify")
    data = np.load(plan_path)
    solver = report.get("solver", {})
    plan = Plan(status=PlanStatus.OK, message="loaded", t_knots=data["knot_t"], q_knots=data["knot_q"],
                v_knots=data["knot_v"], a_arm=data["knot_a"], limits=(),
                solver=SolverStats(str(solver.get("name", "")), int(solver.get("iterations", 0)),
                                   float(solver.get("solve_time_s", 0.0)), float(solver.get("build_time_s", 0.0)),
                                   str(solver.get("return_status", ""))),
                decision=data["ocp_decision"] if "ocp_decision" in data.files else np.zeros(0),
                multipliers=((data["ocp_lam_x"], data["ocp_lam_g"]) if "ocp_lam_x" in data.files else None))
    return report, plan
