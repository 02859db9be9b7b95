"""Trial-to-trial refinement: ``spacebed refine RUN_DIR --log LOG.csv --out RUN2``.

The rig's motor schedule is ``tau_plan − d`` with ``d`` the rig model's predicted
disturbance (:mod:`planner.compensation`), so it is as good as the rig model.  A trial
measures the rig: refine identifies its tension servos from the log
(:mod:`planner.trial.identify`), fuses that fit with the earlier trials' fits recorded in
the run's ``report.json`` (inverse-variance weights: the rig is taken as unchanged
between trials), re-derives the schedule on the refined rig model, re-verifies the plan
and writes a complete run folder whose ``report.json`` carries the trial history.  The refined
rig model takes one value for every wire (the common fit); where the log shows the wires
differing beyond their noise (:meth:`planner.trial.rig_fit.RigFit.differing`) refine refuses,
as one value would misdescribe the rig, until per-wire rig values reach the verification.

Why a re-identified model and not iterative learning control on the joint error: the
rig's disturbance is a function of a few values per wire that a log measures directly
(tension against pay-out, and the arm's momentum balance for the bias), so one trial
pins them down to the sensors' noise, while ILC needs several trials and learns a torque
for one trajectory only; the model keeps the run reproducible (the schedule follows from
the scenario's rig and the verification's worst case from its uncertainty, which refine
narrows to three standard deviations of the fit); and ILC on joint errors needs their
second derivative or a lifted model of the arm and rig, where noise and the rig's
resonance at 7.8 Hz make learning slow.  What the model does not describe (wire
elasticity, a suspension servo that differs from its model, arm mass errors) stays; the
trial history shows it as an error that trials do not reduce.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from dynamics.errors import SuspensionReachError
from planner.errors import InputError
from planner.output import check_out_dir
from planner.plan import PlanStatus
from planner.problem import RigUncertainty
from planner.rig import plan_rig_schedule
from planner.run import report_dict, write_run
from planner.setup import Setup
from planner.trial.identify import fit_rig
from planner.trial.log import TrialLog, fitted_to, read_log
from planner.trial.rig_fit import FITTED, RigFit
from planner.trial.run_source import TrialRun, load_run
from planner.verify import verify

UNCERTAINTY_SD = 3.0
"""The refined run declares its rig uncertainty as this many standard deviations of the fit."""

MAX_RELATIVE_UNCERTAINTY = 0.95
"""Largest relative friction or inertia uncertainty a scenario accepts."""

MAX_BIAS_UNCERTAINTY_N = 10.0
"""Largest tension-bias uncertainty a scenario accepts, N."""

SMALLEST_SD = 1e-150
"""Least standard deviation a fusion weighs (a noise-free fit), in the value's unit."""


@dataclass(frozen=True)
class Fused:
    """The rig values (4,) of :data:`FITTED` and their standard deviations (4,) from every trial."""

    values: np.ndarray
    sd: np.ndarray


def _number(where: str, value: object) -> float:
    """A stored fitted value: a finite number, or None for an undetermined one (infinite sd)."""
    if value is None:
        return math.inf
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise InputError(f"{where}: {value!r}: a finite number (or null) expected")
    return float(value)


def earlier_trials(report: dict[str, object], source: str, wires: tuple[str, ...]) -> tuple[list[object], list[Fused]]:
    """The trial history of a run's ``report`` (``trials``) and each trial's common fit;
    InputError naming the key where the history is damaged or belongs to other wires."""
    history = report.get("trials", [])
    if not isinstance(history, list):
        raise InputError(f"{source}: trials: a list of trials expected, found {type(history).__name__}")
    fits = []
    for i, entry in enumerate(history):
        fit = entry.get("fit") if isinstance(entry, dict) else None
        if not isinstance(fit, dict) or not all(isinstance(fit.get(k), dict) for k in ("common", "common_sd")):
            raise InputError(f"{source}: trials[{i}].fit: an object with 'common' and 'common_sd' expected")
        if fit.get("wires") != list(wires):
            raise InputError(f"{source}: trials[{i}].fit.wires = {fit.get('wires')!r}: the run's wires "
                             f"{list(wires)} expected")
        fits.append(Fused(np.array([_number(f"{source}: trials[{i}].fit.common.{name}", fit["common"].get(name))
                                    for name in FITTED]),
                          np.array([_number(f"{source}: trials[{i}].fit.common_sd.{name}",
                                            fit["common_sd"].get(name)) for name in FITTED])))
    return list(history), fits


def fuse(fits: list[Fused]) -> Fused:
    """Inverse-variance weighted values of independent fits of one rig; a value no fit determines
    (infinite sd) keeps the latest fit's value and an infinite sd."""
    values, sd = np.array([f.values for f in fits]), np.array([f.sd for f in fits])
    weight = np.where(np.isfinite(sd), 1.0 / np.maximum(sd, SMALLEST_SD) ** 2, 0.0)
    total = weight.sum(axis=0)
    determined = total > 0.0
    mean = (weight * np.where(np.isfinite(values), values, 0.0)).sum(axis=0) / np.where(determined, total, 1.0)
    return Fused(np.where(determined, mean, values[-1]),
                 np.where(determined, 1.0 / np.sqrt(np.where(determined, total, 1.0)), math.inf))


def refined_setup(setup: Setup, fit: RigFit, fused: Fused) -> Setup:
    """``setup`` on the rig model with the fused values, its declared rig uncertainty narrowed to
    :data:`UNCERTAINTY_SD` standard deviations (within what a scenario accepts)."""
    fitted = replace(fit, common=fused.values, common_sd=fused.sd)
    mass, residual, _, _ = (abs(float(x)) for x in fused.values)
    sd_mass, sd_friction, _, sd_bias = (float(x) for x in fused.sd)

    def relative(sd: float, value: float) -> float:
        return MAX_RELATIVE_UNCERTAINTY if value <= 0.0 else min(MAX_RELATIVE_UNCERTAINTY, UNCERTAINTY_SD * sd / value)

    uncertainty = RigUncertainty(friction_rel=relative(sd_friction, residual),
                                 pulley_inertia_rel=relative(sd_mass, mass),
                                 tension_bias_N=min(MAX_BIAS_UNCERTAINTY_N, UNCERTAINTY_SD * sd_bias),
                                 servo_bandwidth_rel=setup.scenario.rig_uncertainty.servo_bandwidth_rel)
    rig = fitted.rig(setup.rig)
    scenario = replace(setup.scenario, rig_uncertainty=uncertainty, tension_loop=rig.tension_loop)
    return replace(setup, rig=rig, scenario=scenario)


def trial_entry(run: TrialRun, log: TrialLog, fit: RigFit, fused: Fused,
                q_space: np.ndarray | None) -> dict[str, object]:
    """The trial history's entry of ``log`` (a trial of ``run``'s schedule): its error against
    the space replay ``q_space`` (K, n) rad (None: not replayed), how far its torques were from
    the schedule, the fit and the fused rig values."""
    schedule_rows = min(log.rows, run.tau_rig.shape[0])

    def finite(values: np.ndarray) -> list[float | None]:
        return [float(x) if math.isfinite(x) else None for x in values]

    fitted = fit.to_dict()
    fitted["common_sd"] = dict(zip(FITTED, finite(fit.common_sd)))
    fitted["per_wire_sd"] = {name: finite(fit.per_wire_sd[i]) for i, name in enumerate(FITTED)}
    return {
        "log": log.source, "run": str(run.run_dir), "rows": log.rows, "duration_s": log.duration_s,
        "joint_error_vs_space_rad": None if q_space is None else float(np.abs(log.q - q_space[:log.rows]).max()),
        "torque_vs_schedule_Nm": float(np.abs(log.tau[:schedule_rows] - run.tau_rig[:schedule_rows]).max()),
        "fit": fitted, "fused": {"values": dict(zip(FITTED, finite(fused.values))),
                                 "sd": dict(zip(FITTED, finite(fused.sd)))},
    }


def _failed(out: Path, force: bool, setup: Setup, run: TrialRun, history: list[object], message: str) -> int:
    """Write the failed run folder (report.json only, with the trial history) and return exit code 1."""
    report = report_dict(setup, run.plan, PlanStatus.FAILED, (), None, message)
    write_run(out, force, report | {"trials": history, "refined_from": str(run.run_dir)}, kind="refine")
    print(f"failed: {message}\nwrote {out / 'report.json'} (no plan.npz)")
    return 1


def refine(run_dir: Path, log: Path, out_dir: Path, force: bool = False,
           plots: Callable[[Path], list[Path]] | None = None) -> int:
    """``spacebed refine``: identify the rig from the trial ``log`` of the run ``run_dir``, fuse it
    with the run's earlier trials, re-derive and re-verify the motor schedule on the refined
    rig model and write the run folder ``out_dir`` (``plots(folder)`` its figures).  Returns
    the exit code: 0 verified; 1 the verification or the rig schedule failed, or the wires differ so
    that one value for all of them does not describe the rig (report.json says which)."""
    out = Path(out_dir)
    check_out_dir(out, force)
    started = time.perf_counter()
    run = load_run(Path(run_dir))
    trial = fitted_to(read_log(Path(log)), run.setup)
    fit = fit_rig([trial], run.setup)
    report_path = str(run.run_dir / "report.json")
    history, earlier = earlier_trials(run.report, report_path, fit.wire_names)
    fused = fuse([*earlier, Fused(fit.common, fit.common_sd)])
    print(f"[1/3] trial {len(earlier)}: {trial.rows} rows fitted in {fit.seconds:.2f} s", flush=True)
    for line in fit.summary():
        print(f"      {line}")
    if fit.differing():
        history.append(trial_entry(run, trial, fit, fused, None))
        return _failed(out, force, run.setup, run, history,
                       f"the wires differ in {', '.join(fit.differing())} beyond their noise: a rig model with one "
                       f"value for every wire would misdescribe the rig, and per-wire models do not reach the "
                       f"verification yet; the per-wire fit is in trials[-1].fit")
    setup = refined_setup(run.setup, fit, fused)
    try:
        schedule = plan_rig_schedule(setup, run.plan)
    except SuspensionReachError as error:
        return _failed(out, force, setup, run, history, f"rig schedule: {error}")
    verification = verify(setup, run.plan, schedule)
    print(f"[2/3] verification on the refined rig: {verification.message}", flush=True)
    history.append(trial_entry(run, trial, fit, fused, verification.q_space))
    status = PlanStatus.OK if verification.ok else PlanStatus.FAILED
    report = report_dict(setup, run.plan, status, verification.limits, verification, verification.message)
    report |= {"trials": history, "refined_from": str(run.run_dir),
               "rig_model": {name: float(x) for name, x in zip(FITTED, fused.values)}}
    write_run(out, force, report, setup, run.plan, schedule, verification, plots=plots, kind="refine")
    print(f"[3/3] {status.value}: {out} in {time.perf_counter() - started:.1f} s; trial {len(earlier)} was "
          f"{float(np.abs(trial.q - verification.q_space[:trial.rows]).max()):.3g} rad from space; feed-forward "
          f"{verification.fidelity['max_rig_feedforward_Nm']:.3g} N·m")
    return 0 if verification.ok else 1
