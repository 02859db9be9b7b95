"""The ``spacebed`` command line: plan, verify, retime, scenarios, study, export-urdf, summary.

Exit codes: 0 ok, 1 infeasible plan or failed check, 2 bad input (named on stderr),
3 internal error (a one-line summary on stderr, the traceback saved to a file whose
path is printed), 130 interrupted (Ctrl-C), 141 output pipe closed.  Output locations
are checked before any work starts (:mod:`planner.output`).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
import tempfile
import time
import traceback
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from dynamics.errors import CompileError, FrameNotFoundError, SuspensionReachError
from planner.errors import InputError

if TYPE_CHECKING:
    from planner.plan import LimitReport
    from planner.problem import Scenario
    from planner.setup import Setup

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERNAL = 0, 1, 2, 3
EXIT_INTERRUPTED, EXIT_BROKEN_PIPE = 130, 141

DESCRIPTION = "Plan dual-arm space-robot motions for the wire-suspension test bed, and verify them by simulation."


def _progress(step: int, total: int, text: str) -> None:
    print(f"[{step}/{total}] {text}", flush=True)


def _table(limits: Sequence[LimitReport], fidelity: dict[str, float]) -> None:
    print(f"{'limit':<26}{'worst':>12}{'bound':>12}{'margin':>12}  {'unit':<12}ok   where")
    for limit in limits:
        print(f"{limit.name:<26}{limit.worst:>12.5g}{limit.bound:>12.5g}{limit.margin:>12.5g}  {limit.unit:<12}"
              f"{'yes' if limit.ok else 'NO ':<5}{limit.where}")
    _figures(fidelity)


def _figures(figures: dict[str, float]) -> None:
    for key, value in figures.items():
        print(f"{key:<50}{value:>12.5g}")


def _plots(run_dir: Path) -> list[Path]:
    from studies.run_plots import plot_run
    from studies.view import snapshot, write_view
    return [*plot_run(run_dir), snapshot(run_dir), write_view(run_dir)]


def _view(args: argparse.Namespace) -> int:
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


def _plan(args: argparse.Namespace) -> int:
    from planner.certification import certify
    from planner.output import check_out_dir
    from planner.pipeline import build_ocp, make_setup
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
    ocp = build_ocp(setup)
    _progress(2, total, f"OCP built in {ocp.build_time_s:.2f} s: {scenario.knots} knots, {ocp.n_variables} "
                        f"variables, {ocp.n_constraints} constraints")
    if warm is not None and warm.decision.size != ocp.n_variables:
        raise InputError(f"--warm-start {args.warm_start}: its plan has {warm.decision.size} decision variables, "
                         f"this problem {ocp.n_variables}: same robot, knots and duration mode needed")
    if warm is not None and warm.multipliers is not None and warm.multipliers[1].size != ocp.n_constraints:
        raise InputError(f"--warm-start {args.warm_start}: its plan.npz has {warm.multipliers[1].size} constraint "
                         f"multipliers (ocp_lam_g), this problem {ocp.n_constraints} constraints")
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
        certified = certify(setup, ocp, plan, tracking=args.tracking)
    except SuspensionReachError as error:
        report = report_dict(setup, plan, PlanStatus.FAILED, plan.limits, None, f"rig schedule: {error}")
        write_run(out, args.force, report)
        print(f"failed: rig schedule: {error}")
        return EXIT_FAILED
    plan, schedule, verification = certified.plan, certified.schedule, certified.verification
    rounds = {"certification": list(certified.rounds)}
    _progress(4, total, f"rig schedules: {len(setup.arms)} suspension arm(s), {len(schedule.wire_names)} wires; "
                        f"rig motor schedule (feed-forward) {verification.fidelity['max_rig_feedforward_Nm']:.3g} N·m")
    if not plan.feasible:
        report = report_dict(setup, plan, plan.status, plan.limits, None, plan.message) | rounds
        write_run(out, args.force, report)
        print(f"infeasible after {len(certified.rounds)} certification round(s): {plan.message}")
        return EXIT_FAILED
    certification = f" after {len(certified.rounds)} certification round(s)" if certified.rounds else ""
    _progress(5, total, f"verification by simulation{certification}: {verification.message}")
    status = PlanStatus.OK if verification.ok else PlanStatus.FAILED
    report = report_dict(setup, plan, status, verification.limits, verification, verification.message) | rounds
    write_run(out, args.force, report, setup, plan, schedule, verification,
              plots=None if args.no_plots else _plots)
    _table(verification.limits, verification.fidelity)
    print(f"{status.value}: {out} in {time.perf_counter() - started:.1f} s"
          + ("" if status is not PlanStatus.OK or args.no_plots else f"; plots in {out / 'figures'}"))
    return EXIT_OK if status is PlanStatus.OK else EXIT_FAILED


def _verify(args: argparse.Namespace) -> int:
    from planner.faults import parse_fault, run_faults
    from planner.output import write_file
    from planner.problem import scenario_from_resolved
    from planner.rig import plan_rig_schedule
    from planner.run import check_plan_fits, load_plan
    from planner.setup import make_setup
    from planner.verify import verify

    run_dir = _given_path("RUN_DIR", args.run_dir)
    report, plan = load_plan(run_dir)
    setup = _setup(scenario_from_resolved(report["scenario"], str(run_dir / "report.json")), make_setup)
    check_plan_fits(run_dir, plan, setup.robot)
    faults = [parse_fault(text, setup, plan.duration_s) for text in args.fault]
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


def _retime(args: argparse.Namespace) -> int:
    from planner.output import check_out_dir
    from planner.retime import run_retime
    check_out_dir(args.out, args.force)   # the path as given ("" and "./." included), before any work
    return run_retime(_given_path("SOURCE", args.source), Path(args.out), args.force,
                      plots=None if args.no_plots else _plots)


def _sweep(args: argparse.Namespace) -> int:
    from planner.sweep.run import run_sweep
    from studies.sweep_plots import plot_sweep
    out = _given_path("--out", args.out)
    code = run_sweep(_given_path("SWEEP.toml", args.sweep), out, args.workers, args.scheduler, args.resume)
    plot_sweep(out)
    return code


def _trial(args: argparse.Namespace) -> int:
    from planner.trial.rig_truth import parse_assignments
    from planner.trial.simulated import SensorNoise, run_trial
    path = run_trial(_given_path("RUN_DIR", args.run_dir), _given_path("--out", args.out),
                     parse_assignments("--rig", args.rig), SensorNoise.parse(args.noise), args.seed, args.force)
    print(f"wrote {path}")
    return EXIT_OK


def _identify(args: argparse.Namespace) -> int:
    from planner.output import check_out_file
    from planner.trial.identify import identify, write_fit
    check_out_file(args.out, args.force)
    run_dir = _given_path("--run", args.run)
    fit = identify([_given_path("LOG", path) for path in args.logs], run_dir)
    print("\n".join(fit.summary()))
    print(f"wrote {write_fit(Path(args.out), fit, str(run_dir), args.force)}")
    return EXIT_OK


def _refine(args: argparse.Namespace) -> int:
    from planner.output import check_out_dir
    from planner.trial.refine import refine
    check_out_dir(args.out, args.force)
    return refine(_given_path("RUN_DIR", args.run_dir), _given_path("--log", args.log), Path(args.out), args.force,
                  plots=None if args.no_plots else _plots)


def _scenarios(_: argparse.Namespace) -> int:
    from planner.problem import builtin_scenarios
    for name, description in builtin_scenarios().items():
        print(f"{name:<28}{description}")
    return EXIT_OK


def _study(args: argparse.Namespace) -> int:
    from planner.output import check_out_folder
    from studies import STUDIES, run_study
    if args.name not in STUDIES:
        raise InputError(f"study {args.name!r}: unknown; allowed: {', '.join(STUDIES)}")
    check_out_folder(args.out)
    figures = run_study(args.name, Path(args.out))
    print(json.dumps(figures, indent=2))
    print(f"wrote {Path(args.out) / (args.name + '.json')} and its PNGs")
    return EXIT_OK


def _summary(_: argparse.Namespace) -> int:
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


def _export_urdf(args: argparse.Namespace) -> int:
    from dynamics.params import RobotParams
    from dynamics.robot import dual_arm_urdf
    from planner.output import check_out_file, write_file
    check_out_file(args.out, args.force)
    write_file(args.out, dual_arm_urdf(RobotParams()), args.force)
    print(f"wrote {args.out}")
    return EXIT_OK


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="spacebed", description=DESCRIPTION)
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
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures and the 3-D view")
    p.add_argument("--warm-start", metavar="RUN_DIR", help="start the solver from the solution of an earlier run")
    p = command("verify", "re-run the verification of a result folder", _verify)
    p.add_argument("run_dir")
    p.add_argument("--tracking", action="store_true", help="verify with a joint tracking controller")
    p.add_argument("--fault", action="append", default=[], metavar="KIND:TARGET@TIME[:SIZE]",
                   help="inject a rig fault into the ground replay (repeatable; all in one run); the report gets "
                        "a faults section")
    p.add_argument("--flexible", type=float, metavar="EI_Nm2",
                   help="also replay on flexible links of this bending rigidity (N·m², the two-link arm)")
    p = command("retime", "retime a plan's path or waypoints with TOPP-RA, certified on a 1 ms grid", _retime)
    p.add_argument("source", help="a result folder (RUN_DIR) or a WAYPOINTS.toml scenario")
    p.add_argument("--out", required=True, help="result folder")
    p.add_argument("--force", action="store_true", help="replace an existing result folder")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures and the 3-D view")
    p = command("view", "write a 3-D replay of a result folder (plan or retime) as one HTML file", _view)
    p.add_argument("run_dir", metavar="RUN_DIR", help="a result folder: plan.npz, verification.npz, report.json")
    p.add_argument("--out", help="the HTML file (default RUN_DIR/view.html, always replaced)")
    p.add_argument("--force", action="store_true", help="replace an existing --out file")
    p = command("sweep", "run a campaign of plans, verifications or rig-truth replays on Dask", _sweep)
    p.add_argument("sweep", metavar="SWEEP.toml", help="the sweep: base scenario, swept keys, rig truth, task")
    p.add_argument("--out", required=True, help="result folder: results.csv (row by row), summary.json, figures")
    p.add_argument("--workers", type=int, help="local worker processes (0: in this process; default: the cores)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="a running Dask scheduler (tcp://HOST:PORT)")
    p.add_argument("--resume", action="store_true", help="run only the tasks without a row in --out")
    p = command("trial", "replay a run's rig motor schedule on a simulated rig and write its 1 ms trial log", _trial)
    p.add_argument("run_dir", metavar="RUN_DIR")
    p.add_argument("--out", required=True, metavar="LOG.csv", help="the trial log (CSV, units in the header)")
    p.add_argument("--rig", action="append", default=[], metavar="KEY=VALUE",
                   help="the simulated rig's value (all wires, or KEY[wire]=VALUE for one)")
    p.add_argument("--noise", action="append", default=[], metavar="typical|KEY=VALUE", help="sensor noise")
    p.add_argument("--seed", type=int, default=0, help="seed of the sensor noise")
    p.add_argument("--force", action="store_true", help="replace an existing log file")
    p = command("identify", "fit the rig's friction, pulley inertia and tension bias from trial logs", _identify)
    p.add_argument("logs", nargs="+", metavar="LOG.csv")
    p.add_argument("--run", required=True, metavar="RUN_DIR", help="the run the trials replayed")
    p.add_argument("--out", required=True, metavar="rig-fit.toml", help="the fitted [rig] keys and their deviations")
    p.add_argument("--force", action="store_true", help="replace an existing fit file")
    p = command("refine", "refine the rig's motor schedule from a trial log and re-verify", _refine)
    p.add_argument("run_dir", metavar="RUN_DIR")
    p.add_argument("--log", required=True, metavar="LOG.csv")
    p.add_argument("--out", required=True, metavar="RUN2", help="the refined run folder")
    p.add_argument("--force", action="store_true", help="replace an existing result folder")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures and the 3-D view")
    command("scenarios", "list the built-in scenarios", _scenarios)
    p = command("study", "run a study (paper figure or analysis)", _study)
    p.add_argument("name")
    p.add_argument("--out", default="runs/studies", help="folder for the PNGs and NAME.json")
    p = command("export-urdf", "write the default dual-arm robot as URDF", _export_urdf)
    p.add_argument("--out", required=True, help="URDF file to write")
    p.add_argument("--force", action="store_true", help="replace an existing file (never a folder)")
    command("summary", "print the default robot and rig", _summary)
    return parser


def _crash_folder() -> Path:
    configured = os.environ.get("SPACEBED_CACHE")
    return (Path(configured) if configured else Path.home() / ".cache" / "spacebed") / "crash"


def _save_traceback(error: BaseException, argv: Sequence[str]) -> str:
    """Write the traceback of ``error`` to a new file under the crash folder (the temp folder
    where that cannot be written); returns its path, or why it could not be saved."""
    from planner.output import version
    text = (f"spacebed {version()} on Python {sys.version.split()[0]}\nargv: {list(argv)}\n\n"
            + "".join(traceback.format_exception(error)))
    problems = []
    for folder in (_crash_folder, lambda: Path(tempfile.gettempdir())):
        try:
            where = folder()
            where.mkdir(parents=True, exist_ok=True)
            handle, name = tempfile.mkstemp(prefix=time.strftime("crash-%Y%m%d-%H%M%S-"), suffix=".txt", dir=where)
            with os.fdopen(handle, "w") as stream:
                stream.write(text)
            return name
        except (OSError, RuntimeError) as problem:
            problems.append(str(problem))
    return "(not saved: " + "; ".join(problems) + ")"


def _silence_stdout() -> None:
    """After a closed pipe: point stdout at /dev/null so that the exit flush is quiet."""
    with contextlib.suppress(OSError, ValueError, AttributeError):
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code (module docstring)."""
    arguments = list(sys.argv[1:] if argv is None else argv)
    try:
        args = _parser().parse_args(arguments)
    except SystemExit as done:  # argparse: --help (0) or a usage error (2, already printed)
        return done.code if isinstance(done.code, int) else EXIT_BAD_INPUT
    try:
        return int(args.handler(args))
    except InputError as error:
        print(f"spacebed: error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("spacebed: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        _silence_stdout()
        return EXIT_BROKEN_PIPE
    except CompileError as error:
        print(f"spacebed: internal error: compiling the dynamics kernels failed: {error}"
              + (f" (command: {error.command})" if error.command else "")
              + f"; traceback in {_save_traceback(error, arguments)}", file=sys.stderr)
        return EXIT_INTERNAL
    except Exception as error:
        summary = str(error).strip().splitlines()[0][:300] if str(error).strip() else "(no message)"
        print(f"spacebed: internal error: {type(error).__name__}: {summary}; traceback in "
              f"{_save_traceback(error, arguments)}", file=sys.stderr)
        return EXIT_INTERNAL
