"""The ``spacebed`` commands: one handler per subcommand, each returning its exit code.

Each handler parses nothing (:mod:`planner.cli` does), checks its outputs before any work
(:mod:`planner.output`), calls into :mod:`planner` and, lazily, into :mod:`studies` for plots,
the 3-D view and studies (the CLI is the composition root), and returns an exit code; bad input
raises :class:`~planner.errors.InputError` (exit 2).
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from dynamics.errors import FrameNotFoundError, SuspensionReachError
from planner.errors import InputError

if TYPE_CHECKING:
    from planner.ocp import OCP
    from planner.plan import LimitReport, Plan
    from planner.problem import Scenario
    from planner.setup import Setup

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERNAL = 0, 1, 2, 3
EXIT_INTERRUPTED, EXIT_BROKEN_PIPE, EXIT_TERMINATED = 130, 141, 143


def _progress(step: int, total: int, text: str) -> None:
    print(f"[{step}/{total}] {text}", flush=True)


def _table(limits: Sequence[LimitReport], fidelity: dict[str, float]) -> None:
    print(f"{'limit':<26}{'worst':>12}{'bound':>12}{'margin':>12}  {'unit':<12}ok   where")
    for limit in limits:
        worst = f"{limit.worst:>12.5g}" if limit.defined else f"{'undefined':>12}"
        margin = f"{limit.margin:>12.5g}" if limit.defined else f"{'-':>12}"
        print(f"{limit.name:<26}{worst}{limit.bound:>12.5g}{margin}  {limit.unit:<12}"
              f"{'yes' if limit.ok else 'NO ':<5}{limit.where}")
    _figures(fidelity)


def _figures(figures: dict[str, float]) -> None:
    for key, value in figures.items():
        print(f"{key:<50}{value:>12.5g}")


def _plots(run_dir: Path) -> list[Path]:
    from studies.run_figures import write_run_figures
    return write_run_figures(run_dir)


def _import_figures() -> None:
    import studies.run_figures  # noqa: F401  (matplotlib and the figures' modules: 0.7 s)


def view_command(args: argparse.Namespace) -> int:
    from planner.output import check_out_file
    from studies.view import write_view
    run_dir = _given_path("RUN_DIR", args.run_dir)
    out = None if args.out is None else check_out_file(_given_path("--out", args.out), args.force)
    print(f"wrote {write_view(run_dir, out)}: open it in a browser (one file, no network needed)")
    return EXIT_OK


def _setup(scenario: Scenario, make_setup: Callable[[Scenario], Setup]) -> Setup:
    """``make_setup(scenario)``; a frame or a suspension reach that the scenario asks for and
    the models lack is bad input (exit 2)."""
    try:
        return make_setup(scenario)
    except (FrameNotFoundError, SuspensionReachError) as error:
        where = f" ({scenario.source})" if scenario.source else ""
        raise InputError(f"scenario {scenario.name}{where}: {error}") from error


def _given_path(name: str, value: str) -> Path:
    """The path argument ``name``; an empty one is bad input (``Path("")`` would mean ".")."""
    if not value.strip():
        raise InputError(f"{name} {value!r}: an empty path; give a path")
    return Path(value)


def _first_plan(setup: Setup, warm: Plan | None, warm_text: str | None, total: int
                ) -> tuple[OCP, Plan, dict[str, object]]:
    """The OCP and its first plan, with what report.json adds: on the scenario's grid (warm-started
    from ``warm``, the plan of ``--warm-start warm_text``, if given), or, for ``knots = "auto"``, on
    the grid :func:`planner.knots.auto_knots` chooses (report.json ``"knots_choice"``)."""
    from planner.knots import auto_knots
    from planner.pipeline import build_ocp

    scenario = setup.scenario
    if scenario.chooses_knots:
        if warm is not None:
            raise InputError(f"--warm-start {warm_text}: scenario {scenario.name} has knots = 'auto', which "
                             f"chooses its own grid; to warm-start, plan on the earlier run's: "
                             f"--set knots={warm.a_arm.shape[0]}")
        choice = auto_knots(setup)
        tried = ", ".join(str(check.knots) for check in choice.checks)
        verdict = "certified" if choice.ok else "none certified, the last kept"
        _progress(2, total, f"grid chosen: {choice.knots} knots ({verdict} on the 1 ms grid; {len(choice.checks)} "
                            f"grid(s) tried: {tried}; {sum(check.elapsed_s for check in choice.checks):.2f} s), "
                            f"{choice.ocp.n_variables} variables, {choice.ocp.n_constraints} constraints")
        for check in choice.checks:
            if not check.ok:
                print(f"      {check.knots} knots not certified: {check.message}", flush=True)
        return choice.ocp, choice.plan, {"knots_choice": choice.to_dict()}
    ocp = build_ocp(setup)
    _progress(2, total, f"OCP built in {ocp.build_time_s:.2f} s: {scenario.knots} knots, {ocp.n_variables} "
                        f"variables, {ocp.n_constraints} constraints")
    if warm is not None and warm.decision.size != ocp.n_variables:
        raise InputError(f"--warm-start {warm_text}: its plan has {warm.decision.size} decision variables, "
                         f"this problem {ocp.n_variables}: same robot, knots and duration mode needed")
    if warm is not None and warm.multipliers is not None and warm.multipliers[1].size != ocp.n_constraints:
        raise InputError(f"--warm-start {warm_text}: its plan.npz has {warm.multipliers[1].size} constraint "
                         f"multipliers (ocp_lam_g), this problem {ocp.n_constraints} constraints")
    return ocp, ocp.solve(warm_start=warm), {}


def plan_command(args: argparse.Namespace) -> int:
    """``spacebed plan``; with the plots, their modules are imported in a process forked now, which
    draws them when the run is verified (the imports then cost no wall time)."""
    if args.no_plots:
        return _plan(args, None)
    from planner.lanes import ahead
    with ahead(_import_figures) as beside:
        return _plan(args, lambda run_dir: beside(_plots, run_dir))


def _plan(args: argparse.Namespace, plots: Callable[[Path], list[Path]] | None) -> int:
    from planner.certification import certify
    from planner.output import check_out_dir
    from planner.pipeline import make_setup
    from planner.plan import PlanStatus
    from planner.problem import load_scenario
    from planner.run import check_plan_fits, load_plan, report_dict, write_run

    check_out_dir(args.out, args.force)
    out = Path(args.out)
    total = 5
    started = time.perf_counter()
    warm_dir = None if args.warm_start is None else _given_path("--warm-start", args.warm_start)
    warm = None if warm_dir is None else load_plan(warm_dir)[1]
    scenario = load_scenario(args.scenario, args.set)
    setup = _setup(scenario, make_setup)
    if warm_dir is not None and warm is not None:
        check_plan_fits(warm_dir, warm, setup.robot)
    _progress(1, total, f"scenario {scenario.name}: {scenario.description}")
    ocp, plan, extra = _first_plan(setup, warm, args.warm_start, total)
    _progress(3, total, f"{plan.solver.return_status}, {plan.solver.iterations} iterations, "
                        f"{plan.solver.solve_time_s:.2f} s; plan {plan.status.value}")
    if not plan.feasible:
        report = report_dict(setup, plan, plan.status, plan.limits, None, plan.message) | extra
        write_run(out, args.force, report)
        _table(plan.limits, {})
        print(f"infeasible: {plan.message}\nwrote {out / 'report.json'} (no plan.npz)")
        return EXIT_FAILED
    try:
        certified = certify(setup, ocp, plan, tracking=args.tracking)
    except SuspensionReachError as error:
        report = report_dict(setup, plan, PlanStatus.FAILED, plan.limits, None, f"rig schedule: {error}") | extra
        write_run(out, args.force, report)
        print(f"failed: rig schedule: {error}")
        return EXIT_FAILED
    plan, schedule, verification = certified.plan, certified.schedule, certified.verification
    extra |= {"certification": list(certified.rounds)}
    _progress(4, total, f"rig schedules: {len(setup.arms)} suspension arm(s), {len(schedule.wire_names)} wires; "
                        f"rig motor schedule (feed-forward) {verification.fidelity['max_rig_feedforward_Nm']:.3g} N·m")
    if not plan.feasible:
        report = report_dict(setup, plan, plan.status, plan.limits, None, plan.message) | extra
        write_run(out, args.force, report)
        print(f"infeasible after {len(certified.rounds)} certification round(s): {plan.message}")
        return EXIT_FAILED
    certification = f" after {len(certified.rounds)} certification round(s)" if certified.rounds else ""
    _progress(5, total, f"verification by simulation{certification}: {verification.message}")
    status = PlanStatus.OK if verification.ok else PlanStatus.FAILED
    report = report_dict(setup, plan, status, verification.limits, verification, verification.message) | extra
    write_run(out, args.force, report, setup, plan, schedule, verification, plots=plots)
    _table(verification.limits, verification.fidelity)
    print(f"{status.value}: {out} in {time.perf_counter() - started:.1f} s"
          + ("" if status is not PlanStatus.OK or args.no_plots else f"; plots in {out / 'figures'}"))
    return EXIT_OK if status is PlanStatus.OK else EXIT_FAILED


def verify_command(args: argparse.Namespace) -> int:
    from planner.faults import parse_fault, run_faults
    from planner.output import write_file
    from planner.problem import scenario_from_resolved
    from planner.rig import plan_rig_schedule
    from planner.run import check_plan_fits, load_plan
    from planner.run_integrity import stored_differences
    from planner.setup import make_setup
    from planner.verify import verify

    run_dir = _given_path("RUN_DIR", args.run_dir)
    report, plan = load_plan(run_dir)
    setup = _setup(scenario_from_resolved(report["scenario"], str(run_dir / "report.json")), make_setup)
    check_plan_fits(run_dir, plan, setup.robot)
    faults = [parse_fault(text, setup, plan.duration_s) for text in args.fault]
    if args.flexible is not None:
        from planner.flexible_check import check_flexible
        check_flexible(setup, args.flexible)   # before any work: a bad EI leaves report.json as it was
    try:
        schedule = plan_rig_schedule(setup, plan)
    except SuspensionReachError as error:
        print(f"failed: rig schedule: {error}")
        return EXIT_FAILED
    verification = verify(setup, plan, schedule, tracking=args.tracking)
    if faults:
        section = run_faults(setup, plan, verification, faults)
        write_file(run_dir / "report.json", json.dumps(report | {"faults": section}, indent=2, default=float) + "\n",
                   force=True, option="RUN_DIR")
        print(f"faults: {json.dumps(section['detection'], default=float)}; in {run_dir / 'report.json'} \"faults\"")
    _table(verification.limits, verification.fidelity)
    ok, message = verification.ok, verification.message
    differences = stored_differences(run_dir, setup, plan, schedule, verification)
    if differences:   # the schedules a rig would run are not the ones just verified
        ok = False
        message += ("; but the folder's schedules are not those its plan gives (edited after it was written, or "
                    "written by another version of spacebed: plan it again): " + "; ".join(differences[:4])
                    + (f"; and {len(differences) - 4} more" if len(differences) > 4 else ""))
    if args.flexible is not None:
        from planner.flexible_check import flexible_fidelity
        figures = flexible_fidelity(setup, plan, args.flexible)
        _figures(figures)
        bound = setup.scenario.limits.fidelity_rad
        within = figures["max_joint_error_space_vs_ground_flexible_rad"] <= bound
        ok = ok and within
        message += f"; flexible links (EI {args.flexible:g} N·m²): " + (
            f"within {bound:g} rad" if within else f"ground_fidelity missed ({bound:g} rad)")
    print(("ok: " if ok else "failed: ") + message)
    return EXIT_OK if ok else EXIT_FAILED


def retime_command(args: argparse.Namespace) -> int:
    from planner.output import check_out_dir
    from planner.retime import run_retime
    check_out_dir(args.out, args.force)   # the path as given ("" and "./." included), before any work
    return run_retime(_given_path("SOURCE", args.source), Path(args.out), args.force,
                      plots=None if args.no_plots else _plots)


def sweep_command(args: argparse.Namespace) -> int:
    from planner.sweep.run import run_sweep
    from studies.sweep_plots import plot_sweep
    out = _given_path("--out", args.out)
    code = run_sweep(_given_path("SWEEP.toml", args.sweep), out, args.workers, args.scheduler, args.resume)
    plot_sweep(out)
    return code


def trial_command(args: argparse.Namespace) -> int:
    from planner.trial.rig_truth import parse_assignments
    from planner.trial.simulated import SensorNoise, run_trial
    trial = run_trial(_given_path("RUN_DIR", args.run_dir), _given_path("--out", args.out),
                      parse_assignments("--rig", args.rig), SensorNoise.parse(args.noise), args.seed, args.force)
    if trial.stopped is not None:
        print(f"wrote {trial.path}: the simulated rig did not finish the trial: {trial.stopped}")
        return EXIT_FAILED
    print(f"wrote {trial.path}")
    return EXIT_OK


def identify_command(args: argparse.Namespace) -> int:
    from planner.output import check_out_file
    from planner.trial.identify import identify, write_fit
    check_out_file(args.out, args.force)
    run_dir = _given_path("--run", args.run)
    fit = identify([_given_path("LOG", path) for path in args.logs], run_dir)
    print("\n".join(fit.summary()))
    print(f"wrote {write_fit(Path(args.out), fit, str(run_dir), args.force)}")
    return EXIT_OK


def refine_command(args: argparse.Namespace) -> int:
    from planner.output import check_out_dir
    from planner.trial.refine import refine
    check_out_dir(args.out, args.force)
    return refine(_given_path("RUN_DIR", args.run_dir), _given_path("--log", args.log), Path(args.out), args.force,
                  plots=None if args.no_plots else _plots)


def scenarios_command(_: argparse.Namespace) -> int:
    from planner.problem import builtin_scenarios
    for name, description in builtin_scenarios().items():
        print(f"{name:<28}{description}")
    return EXIT_OK


def study_command(args: argparse.Namespace) -> int:
    from planner.output import check_out_folder
    from studies import STUDIES, run_study
    if args.name not in STUDIES:
        raise InputError(f"study {args.name!r}: unknown; allowed: {', '.join(STUDIES)}")
    check_out_folder(args.out)
    figures = run_study(args.name, Path(args.out))
    print(json.dumps(figures, indent=2))
    print(f"wrote {Path(args.out) / (args.name + '.json')} and its PNGs")
    return EXIT_OK


def summary_command(_: argparse.Namespace) -> int:
    from dynamics.params import RigParams, RobotParams, newton_to_kgf
    from dynamics.robot import space_robot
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


def export_urdf_command(args: argparse.Namespace) -> int:
    from dynamics.params import RobotParams
    from dynamics.robot import dual_arm_urdf
    from planner.output import check_out_file, write_file
    check_out_file(args.out, args.force)
    write_file(args.out, dual_arm_urdf(RobotParams()), args.force)
    print(f"wrote {args.out}")
    return EXIT_OK
