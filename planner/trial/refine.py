"""Trial-to-trial refinement: ``spacebed refine RUN_DIR --log LOG.csv --out RUN2``.

The rig's motor schedule is ``tau_plan − d`` with ``d`` the rig model's predicted
disturbance (:mod:`planner.compensation`), so it is as good as the rig model.  A trial
measures the rig: refine identifies its tension servos from the log
(:mod:`planner.trial.identify`), fuses that fit with the earlier trials' fits recorded in
the run's ``report.json`` (inverse-variance weights: the rig is taken as unchanged
between trials), re-derives the schedule on the refined rig model, re-verifies the plan
and writes a complete run folder whose ``report.json`` carries the trial history.  The refined
rig model gives every wire its own values of the quantities in which a trial showed the wires
differing beyond their noise (:meth:`planner.trial.rig_fit.RigFit.differing`: the scenario's
``[rig.per_wire]``, which the compensation and the verification simulate wire by wire) and one
value for every wire of the others (``[rig]``); ``report.json``'s ``rig_model`` says which wire
got which value.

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
    """The rig values (4, nw) of :data:`FITTED`, wire by wire, and their standard deviations (4, nw)
    from every trial."""

    values: np.ndarray
    sd: np.ndarray


def _number(where: str, value: object) -> float:
    """A stored fitted value: a finite number, or None for an undetermined one (infinite sd)."""
    if value is None:
        return math.inf
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise InputError(f"{where}: {value!r}: a finite number (or null) expected")
    return float(value)


def _per_wire(where: str, value: object, nw: int) -> np.ndarray:
    """A stored fitted quantity, (nw,): a list of one value per wire, or one number for every wire
    (the common fit, as histories written before per-wire rig models keep it)."""
    items = value if isinstance(value, list) else [value] * nw
    if len(items) != nw:
        raise InputError(f"{where}: {value!r}: {nw} values, one per wire, expected")
    return np.array([_number(f"{where}[{i}]", item) for i, item in enumerate(items)])


def earlier_trials(report: dict[str, object], source: str,
                   wires: tuple[str, ...]) -> tuple[list[object], list[Fused], set[str]]:
    """The trial history of a run's ``report`` (``trials``), each trial's refined fit (its common fit
    where the history has none) and the quantities any trial found differing between the wires;
    InputError naming the key where the history is damaged or belongs to other wires."""
    history = report.get("trials", [])
    if not isinstance(history, list):
        raise InputError(f"{source}: trials: a list of trials expected, found {type(history).__name__}")
    fits, differing = [], set()
    for i, entry in enumerate(history):
        where = f"{source}: trials[{i}].fit"
        fit = entry.get("fit") if isinstance(entry, dict) else None
        kind = "refined" if isinstance(fit, dict) and "refined" in fit else "common"
        if not isinstance(fit, dict) or not all(isinstance(fit.get(k), dict) for k in (kind, f"{kind}_sd")):
            raise InputError(f"{where}: an object with 'refined' and 'refined_sd' (or 'common' and 'common_sd') "
                             f"expected")
        if fit.get("wires") != list(wires):
            raise InputError(f"{where}.wires = {fit.get('wires')!r}: the run's wires {list(wires)} expected")
        named = fit.get("differing", [])
        if not isinstance(named, list) or not all(isinstance(name, str) and name in FITTED for name in named):
            raise InputError(f"{where}.differing = {named!r}: a list of fitted quantities ({', '.join(FITTED)}) "
                             f"expected")
        differing |= set(named)
        fits.append(Fused(*(np.array([_per_wire(f"{where}.{kind}{suffix}.{name}", table.get(name), len(wires))
                                      for name in FITTED])
                            for suffix, table in (("", fit[kind]), ("_sd", fit[f"{kind}_sd"])))))
    return list(history), fits, differing


def fuse(fits: list[Fused]) -> Fused:
    """Inverse-variance weighted values of independent fits of one rig, wire by wire; a value no fit
    determines (infinite sd) keeps the latest fit's value and an infinite sd."""
    values, sd = np.array([f.values for f in fits]), np.array([f.sd for f in fits])
    weight = np.where(np.isfinite(sd), 1.0 / np.maximum(sd, SMALLEST_SD) ** 2, 0.0)
    total = weight.sum(axis=0)
    determined = total > 0.0
    mean = (weight * np.where(np.isfinite(values), values, 0.0)).sum(axis=0) / np.where(determined, total, 1.0)
    return Fused(np.where(determined, mean, values[-1]),
                 np.where(determined, 1.0 / np.sqrt(np.where(determined, total, 1.0)), math.inf))


def refined_setup(setup: Setup, fit: RigFit, fused: Fused, per_wire: tuple[str, ...]) -> Setup:
    """``setup`` on the rig model with the fused values, each wire its own of the quantities
    ``per_wire`` (``[rig.per_wire]``), one for every wire of the others (``[rig]``); its declared rig
    uncertainty narrowed to :data:`UNCERTAINTY_SD` standard deviations of the least determined wire
    (within what a scenario accepts)."""
    keys = fit.rig_keys(fused.values, per_wire)
    mass, residual, _, _ = np.abs(fused.values)
    sd_mass, sd_friction, _, sd_bias = fused.sd

    def relative(sd: np.ndarray, value: np.ndarray) -> float:
        ratio = np.where(value > 0.0, UNCERTAINTY_SD * sd / np.where(value > 0.0, value, 1.0), math.inf)
        return float(min(MAX_RELATIVE_UNCERTAINTY, ratio.max()))

    uncertainty = RigUncertainty(friction_rel=relative(sd_friction, residual),
                                 pulley_inertia_rel=relative(sd_mass, mass),
                                 tension_bias_N=float(min(MAX_BIAS_UNCERTAINTY_N, UNCERTAINTY_SD * sd_bias.max())),
                                 servo_bandwidth_rel=setup.scenario.rig_uncertainty.servo_bandwidth_rel)
    loop = replace(setup.scenario.tension_loop, **keys.shared)
    scenario = replace(setup.scenario, rig_uncertainty=uncertainty, tension_loop=loop, wire_loops=keys.per_wire)
    return replace(setup, rig=replace(setup.rig, tension_loop=loop), scenario=scenario)


def rig_model(wires: tuple[str, ...], fused: Fused, per_wire: tuple[str, ...]) -> dict[str, object]:
    """report.json's ``rig_model``: the fused values of :data:`FITTED` that every wire shares, and
    each wire's own values of the quantities ``per_wire``."""
    return {"shared": {name: float(fused.values[i, 0]) for i, name in enumerate(FITTED) if name not in per_wire},
            "per_wire": {wire: {name: float(fused.values[i, w]) for i, name in enumerate(FITTED) if name in per_wire}
                         for w, wire in enumerate(wires)} if per_wire else {}}


def _finite(rows: np.ndarray) -> dict[str, list[float | None]]:
    """Per fitted quantity, its values (nw,) with None for a non-finite one (JSON)."""
    return {name: [float(x) if math.isfinite(x) else None for x in row] for name, row in zip(FITTED, rows)}


def trial_entry(run: TrialRun, log: TrialLog, fit: RigFit, fused: Fused, q_space: np.ndarray) -> dict[str, object]:
    """The trial history's entry of ``log`` (a trial of ``run``'s schedule): its error against
    the space replay ``q_space`` (K, n) rad, how far its torques were from the schedule, the fit and
    the fused rig values."""
    schedule_rows = min(log.rows, run.tau_rig.shape[0])
    fitted = fit.to_dict()
    fitted["common_sd"] = {name: sd[0] for name, sd in _finite(fit.common_sd[:, None]).items()}
    fitted["per_wire_sd"], fitted["refined_sd"] = _finite(fit.per_wire_sd), _finite(fit.refined_sd)
    return {
        "log": log.source, "run": str(run.run_dir), "rows": log.rows, "duration_s": log.duration_s,
        "joint_error_vs_space_rad": float(np.abs(log.q - q_space[:log.rows]).max()),
        "torque_vs_schedule_Nm": float(np.abs(log.tau[:schedule_rows] - run.tau_rig[:schedule_rows]).max()),
        "fit": fitted, "fused": {"values": _finite(fused.values), "sd": _finite(fused.sd)},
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
    the exit code: 0 verified; 1 the verification or the rig schedule failed (report.json says why)."""
    out = Path(out_dir)
    check_out_dir(out, force)
    started = time.perf_counter()
    run = load_run(Path(run_dir))
    trial = fitted_to(read_log(Path(log)), run.setup)
    if trial.rows > run.t.size:
        raise InputError(f"{trial.source}: {trial.rows} rows ({trial.duration_s:g} s): a trial of the run "
                         f"{run.run_dir} has at most its {run.t.size} (1 ms over {run.duration_s:g} s); a log of "
                         f"another run?")
    fit = fit_rig([trial], run.setup)
    report_path = str(run.run_dir / "report.json")
    history, earlier, differed = earlier_trials(run.report, report_path, fit.wire_names)
    fused = fuse([*earlier, Fused(fit.refined, fit.refined_sd)])
    per_wire = tuple(name for name in FITTED if name in differed | set(fit.differing()))
    print(f"[1/3] trial {len(earlier)}: {trial.rows} rows fitted in {fit.seconds:.2f} s", flush=True)
    for line in fit.summary():
        print(f"      {line}")
    if per_wire:
        print(f"      refined rig model: each wire its own {', '.join(per_wire)} (in this or an earlier trial)")
    setup = refined_setup(run.setup, fit, fused, per_wire)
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
               "rig_model": rig_model(fit.wire_names, fused, per_wire)}
    write_run(out, force, report, setup, run.plan, schedule, verification, plots=plots, kind="refine")
    print(f"[3/3] {status.value}: {out} in {time.perf_counter() - started:.1f} s; trial {len(earlier)} was "
          f"{float(np.abs(trial.q - verification.q_space[:trial.rows]).max()):.3g} rad from space; feed-forward "
          f"{verification.fidelity['max_rig_feedforward_Nm']:.3g} N·m")
    return 0 if verification.ok else 1
