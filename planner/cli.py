"""The ``spacebed`` command line: plan, verify, scenarios, study, export-urdf, summary.

Exit codes: 0 ok, 1 infeasible plan or failed check, 2 bad input.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from dynamics.errors import SuspensionReachError
from dynamics.params import RigParams, RobotParams, newton_to_kgf
from dynamics.robot import dual_arm_urdf, space_robot
from planner.errors import InputError
from planner.plan import LimitReport, PlanStatus

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2


def _progress(step: int, total: int, text: str) -> None:
    print(f"[{step}/{total}] {text}", flush=True)


def _table(limits: Sequence[LimitReport], fidelity: dict[str, float]) -> None:
    print(f"{'limit':<26}{'worst':>12}{'bound':>12}{'margin':>12}  {'unit':<12}ok   where")
    for limit in limits:
        print(f"{limit.name:<26}{limit.worst:>12.5g}{limit.bound:>12.5g}{limit.margin:>12.5g}  {limit.unit:<12}"
              f"{'yes' if limit.ok else 'NO ':<5}{limit.where}")
    for key, value in fidelity.items():
        print(f"{key:<40}{value:>12.5g}")


def _plots(run_dir: Path) -> list[Path]:
    from studies.run_plots import plot_run
    return plot_run(run_dir)


def _plan(args: argparse.Namespace) -> int:
    from planner.pipeline import build_ocp, make_setup
    from planner.problem import load_scenario
    from planner.rig import plan_rig_schedule
    from planner.run import check_out_dir, load_plan, report_dict, write_run
    from planner.verify import verify

    out = Path(args.out)
    check_out_dir(out, args.force)
    total = 5
    started = time.perf_counter()
    scenario = load_scenario(args.scenario, args.set)
    setup = make_setup(scenario)
    _progress(1, total, f"scenario {scenario.name}: {scenario.description}")
    ocp = build_ocp(setup)
    _progress(2, total, f"OCP built in {ocp.build_time_s:.2f} s: {scenario.knots} knots, {ocp.n_variables} "
                        f"variables, {ocp.n_constraints} constraints")
    warm = load_plan(Path(args.warm_start))[1] if args.warm_start else None
    if warm is not None and warm.decision.size != ocp.n_variables:
        raise InputError(f"--warm-start {args.warm_start}: its plan has {warm.decision.size} decision variables, "
                         f"this problem {ocp.n_variables}: same robot, knots and duration mode needed")
    plan = ocp.solve(warm_start=warm)
    _progress(3, total, f"{plan.solver.return_status}, {plan.solver.iterations} iterations, "
                        f"{plan.solver.solve_time_s:.2f} s; plan {plan.status.value}")
    if not plan.feasible:
        report = report_dict(setup, plan, plan.status, plan.limits, None, plan.message)
        write_run(out, args.force, report)
        _table(plan.limits, {})
        print(f"infeasible: {plan.message}\nwrote {out / 'report.json'} (no plan.npz)")
        return EXIT_FAILED
    try:
        schedule = plan_rig_schedule(setup, plan)
    except SuspensionReachError as error:
        report = report_dict(setup, plan, PlanStatus.FAILED, plan.limits, None, f"rig schedule: {error}")
        write_run(out, args.force, report)
        print(f"failed: rig schedule: {error}")
        return EXIT_FAILED
    _progress(4, total, f"rig schedules: {len(setup.arms)} suspension arm(s), {len(schedule.wire_names)} wires")
    verification = verify(setup, plan, schedule, tracking=args.tracking)
    _progress(5, total, f"verification by simulation: {verification.message}")
    status = PlanStatus.OK if verification.ok else PlanStatus.FAILED
    report = report_dict(setup, plan, status, verification.limits, verification, verification.message)
    write_run(out, args.force, report, setup, plan, schedule, verification,
              plots=None if args.no_plots else _plots)
    _table(verification.limits, verification.fidelity)
    print(f"{status.value}: {out} in {time.perf_counter() - started:.1f} s"
          + ("" if status is not PlanStatus.OK or args.no_plots else f"; plots in {out / 'figures'}"))
    return EXIT_OK if status is PlanStatus.OK else EXIT_FAILED


def _verify(args: argparse.Namespace) -> int:
    from planner.problem import load_scenario
    from planner.rig import plan_rig_schedule
    from planner.run import load_plan
    from planner.setup import make_setup
    from planner.verify import verify

    run_dir = Path(args.run_dir)
    report, plan = load_plan(run_dir)
    resolved = report["scenario"]
    scenario = load_scenario(resolved.get("source") or resolved["name"], resolved.get("overrides", []))
    setup = make_setup(scenario)
    verification = verify(setup, plan, plan_rig_schedule(setup, plan), tracking=args.tracking)
    _table(verification.limits, verification.fidelity)
    print(("ok: " if verification.ok else "failed: ") + verification.message)
    return EXIT_OK if verification.ok else EXIT_FAILED


def _retime(args: argparse.Namespace) -> int:
    from planner.retime import run_retime
    return run_retime(Path(args.source), Path(args.out), args.force, plots=not args.no_plots)


def _scenarios(_: argparse.Namespace) -> int:
    from planner.problem import builtin_scenarios
    for name, description in builtin_scenarios().items():
        print(f"{name:<28}{description}")
    return EXIT_OK


def _study(args: argparse.Namespace) -> int:
    from studies import STUDIES, run_study
    if args.name not in STUDIES:
        raise InputError(f"study {args.name!r}: unknown; allowed: {', '.join(STUDIES)}")
    figures = run_study(args.name, Path(args.out))
    print(json.dumps(figures, indent=2))
    print(f"wrote {Path(args.out) / (args.name + '.json')} and its PNGs")
    return EXIT_OK


def _summary(_: argparse.Namespace) -> int:
    robot_params, rig = RobotParams(), RigParams()
    arm = robot_params.arm
    model = space_robot(robot_params).model
    print("spacebed default robot and rig")
    print(f"  space robot: {model.nq} configuration / {model.nv} velocity coordinates "
          f"(free-flyer base + 12 arm joints)")
    print(f"  base: {robot_params.base.mass_kg:.1f} kg")
    print(f"  per arm: {arm.mass_kg:.2f} kg, {arm.length_m:.2f} m (links "
          f"{', '.join(f'{length:.2f}' for length in arm.link_lengths_m)} m; counterbalance "
          f"{arm.counterbalance_mass_kg:.2f} kg at {arm.counterbalance_offset_m:.2f} m behind J5)")
    print("  DD limits per joint (J1..J6): torque " + ", ".join(f"{t:g}" for t in arm.torque_limits_Nm)
          + " N·m; speed " + ", ".join(f"{s:g}" for s in arm.speed_limits_rad_s) + " rad/s")
    for gimbal, mass in (("J3", arm.lumped_mass_at_j3_kg), ("J5", arm.lumped_mass_at_j5_kg)):
        tension = mass * rig.gravity_m_s2
        print(f"  wire at {gimbal}: constant tension {tension:.2f} N ({newton_to_kgf(tension):.2f} kgf); "
              f"sensor range {rig.wires.sensor_min_N:.1f}..{rig.wires.sensor_max_N:.1f} N")
    print(f"  rig: suspension height {rig.suspension_height_m:.2f} m, controllers at "
          f"{rig.sample_period_s * 1e3:.0f} ms, tension loop {rig.tension_loop.natural_frequency_hz:.1f} Hz")
    return EXIT_OK


def _export_urdf(args: argparse.Namespace) -> int:
    out = Path(args.out)
    if not out.parent.is_dir():
        raise InputError(f"--out {out}: folder {out.parent} does not exist")
    tmp = out.with_name(out.name + ".tmp")
    tmp.write_text(dual_arm_urdf(RobotParams()))
    tmp.replace(out)
    print(f"wrote {out}")
    return EXIT_OK


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="spacebed", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)

    def command(name: str, help_text: str, handler: Callable[[argparse.Namespace], int]) -> argparse.ArgumentParser:
        p = sub.add_parser(name, help=help_text)
        p.set_defaults(handler=handler)
        return p

    p = command("plan", "plan a scenario, write its rig schedules, verify it by simulation", _plan)
    p.add_argument("scenario", nargs="?", default="dual-arm-reach", help="built-in name or FILE.toml")
    p.add_argument("--out", required=True, help="result folder (DESIGN.md §5)")
    p.add_argument("--force", action="store_true", help="replace an existing result folder")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a scenario key")
    p.add_argument("--tracking", action="store_true", help="verify with a joint tracking controller")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.add_argument("--warm-start", metavar="RUN_DIR", help="start the solver from the solution of an earlier run")
    p = command("verify", "re-run the verification of a result folder", _verify)
    p.add_argument("run_dir")
    p.add_argument("--tracking", action="store_true", help="verify with a joint tracking controller")
    p = command("retime", "retime a plan's path or waypoints with TOPP-RA, certified on a 1 ms grid", _retime)
    p.add_argument("source", help="a result folder (RUN_DIR) or a WAYPOINTS.toml scenario")
    p.add_argument("--out", required=True, help="result folder")
    p.add_argument("--force", action="store_true", help="replace an existing result folder")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    command("scenarios", "list the built-in scenarios", _scenarios)
    p = command("study", "run a study (paper figure or analysis)", _study)
    p.add_argument("name")
    p.add_argument("--out", default="runs/studies", help="folder for the PNGs and NAME.json")
    p = command("export-urdf", "write the default dual-arm robot as URDF", _export_urdf)
    p.add_argument("--out", required=True, help="URDF file to write")
    command("summary", "print the default robot and rig", _summary)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    args = _parser().parse_args(argv)
    try:
        return args.handler(args)
    except InputError as error:
        print(f"spacebed: error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
