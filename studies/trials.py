"""Trials on the rig: open-loop error against trial number, and what identification tells apart.

Part 1, trial-to-trial refinement.  ``dual-arm-reach`` (4 s) is planned; its motor schedule is
replayed (:func:`planner.trial.simulated.run_trial`, typical sensor noise) on a rig that is
not the model: pulley friction +20 %, −20 %, ×2, pulley inertia +50 %, and a rig whose wires
differ (the residual friction ×2 on ``left/gimbal_J3`` alone, a 0.3 N bias on the
``right/gimbal_J5`` sensor alone: refine gives each wire its own values).  After each trial the
run is refined from its log (:func:`planner.trial.refine.refine`: the rig identified, fused
with the earlier trials, the schedule re-derived and re-verified) and the next trial replays
the refined schedule.  Reported: each trial's largest arm-joint error against the space
replay, rad (trial 0: the plan's own schedule), and what identification and refinement cost.

Part 2, the paper's Fig. 9.  Its experiment went further than its simulation (θ1 −0.38 against
−0.32 rad at 2 s); on our rig model a 0.61 N bias of the joint-2 wire's tension sensor and
0.44 N of residual pulley friction on both wires reproduce that, but two parameters fitted to
two numbers are weak evidence.  The study simulates the Fig. 9 trial on three rigs and
identifies each from its log (:func:`planner.trial.identify.fit_rig`):

- "bias and friction": the rig above.  The log tells friction and bias apart, and which wire
  carries the bias: friction shows in the tension against the pay-out, the bias does not
  (the servo holds the *measured* tension) and shows only in the arm's motion.
- "bias only": the joint-2 wire's bias alone, sized so that θ1 still reaches −0.38 rad at 2 s.
  The paper's θ1 cannot tell it from the rig above; the log can (its friction is the model's).
- "mass +62 g": a sound rig and a 62 g heavier joint-2 motor (0.61 N / g).  The fit reports
  a 0.61 N bias on the joint-2 wire: a sensor bias and a mass error at a gimbal (or a
  tension set-point error) are one constant vertical force there, and no rig log can tell
  them apart; only weighing the arm or calibrating the sensor can.  For the ground test it
  does not matter (the feed-forward cancels either); for the space prediction it does.

Measured (typical noise: 0.05 N tension, 20-bit joint encoders, 10 µm pay-out and suspension
encoders; two runs), largest joint error against space: trial 0 (the plan's schedule) 0.031 rad
for friction +20 %, 0.033 for −20 %, 0.14 for ×2, 3.9e-3 for inertia +50 %; trials 1 to 4 between
1.5e-5 and 4.5e-4 rad in every case: below 6e-3 rad after one trial, then at the level the
sensors' noise leaves (fusing more trials narrows the fit, not visibly the error).  The wires
that differ (one run, load 2-3 on 2 cores): 0.37 rad in trial 0, 2.9e-4 rad after one trial,
then 3.1e-4, 2.3e-4, 9.8e-5 rad; every fit of the four uniform cases kept one value for every wire.  Identifying a
4 s dual-arm trial: 1.0 s for the whole command on a quiet machine, 0.6-3.7 s for the fits inside
the refinements under load; a refinement
2.8-7.4 s (median 5.0 s) against 5.2 s for the plan and its verification, on a 2-core machine
shared with other jobs.  Fig. 9: "bias and friction" identified as bias 0.610 ± 0.001 N (joint-2
wire), −0.00001 ± 0.0001 N (tip wire), friction 0.4404 ± 0.0009 and 0.4400 ± 0.0001 N; "bias
only" (0.264 N reaches θ1 = −0.38 rad alone) as 0.264 N and the model's 0.05 N friction; "mass
+62 g" as a 0.611 ± 0.001 N bias on the joint-2 wire.
"""

from __future__ import annotations

import json
import re
import time
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
from scipy.optimize import brentq

from dynamics.params import TwoLinkParams
from dynamics.robot import RobotModel, two_link_arm
from dynamics.simulate import GroundResult, RigValues, simulate_ground
from planner.certification import certify
from planner.pipeline import build_ocp, make_setup
from planner.plan import PlanStatus
from planner.problem import load_scenario
from planner.run import report_dict, write_run
from planner.setup import Setup
from planner.trial.identify import fit_rig, identify
from planner.trial.log import read_log
from planner.trial.refine import refine
from planner.trial.rig_fit import RigFit
from planner.trial.rig_truth import rig_with
from planner.trial.simulated import TYPICAL_NOISE, measured_log, run_trial
from studies._common import FIG09_DURATION_S, FIG09_TORQUE, PAPER_SIGN, main, save_figure

SCENARIO = "dual-arm-reach"
TRIALS = 5
"""Trials per case: the plan's schedule, then four refinements."""

TARGET_RAD = 6e-3
"""The ground fidelity a refined schedule should reach (limits.fidelity_rad)."""

FIG09_SCENARIO = "two-link-point-to-point"
"""A scenario of the paper's 2-link arm on the default rig: the set-up of the Fig. 9 trials."""

FIG09_BIAS_N = 0.61
FIG09_FRICTION_N = 0.44
PAPER_THETA1_RAD = -0.38
"""The paper's experiment, θ1 at 2.0 s (paper convention)."""


def _slug(name: str) -> str:
    """``name`` as a file or key name: runs of other characters than letters and digits as "_"."""
    return re.sub(r"[^A-Za-z0-9]+", "_", name.replace("+", "plus").replace("%", "pct")).strip("_")


FRICTION_WIRE, BIAS_WIRE = "left/gimbal_J3", "right/gimbal_J5"
"""The wires of the case whose wires differ: twice the residual friction on one, a sensor bias on another."""

WIRE_BIAS_N = 0.3
"""That sensor's bias, N."""


def cases(setup: Setup) -> dict[str, dict[str, float]]:
    """The rigs of part 1 as trial overrides of the model's values; the case whose wires differ gives
    every fitted value, so that each trial meets the same rig whatever its run's (per-wire) model."""
    loop = setup.rig.tension_loop
    return {"friction +20%": {"pulley_friction_N": 1.2 * loop.pulley_friction_N},
            "friction -20%": {"pulley_friction_N": 0.8 * loop.pulley_friction_N},
            "friction x2": {"pulley_friction_N": 2.0 * loop.pulley_friction_N},
            "pulley inertia +50%": {"effective_mass_kg": 1.5 * loop.effective_mass_kg},
            "one wire's friction x2, another's bias": {
                "residual_friction_N": loop.residual_friction_N, "effective_mass_kg": loop.effective_mass_kg,
                "friction_velocity_m_s": loop.friction_velocity_m_s, "sensor_bias_N": loop.sensor_bias_N,
                f"residual_friction_N[{FRICTION_WIRE}]": 2.0 * loop.residual_friction_N,
                f"sensor_bias_N[{BIAS_WIRE}]": WIRE_BIAS_N}}


def plan_run(scenario: str, out: Path) -> Path:
    """Plan, certify and write the run folder of ``scenario`` (as ``spacebed plan``)."""
    setup = make_setup(load_scenario(scenario))
    ocp = build_ocp(setup)
    certified = certify(setup, ocp, ocp.solve())
    verification = certified.verification
    if not certified.plan.feasible or not verification.ok:
        raise RuntimeError(f"{scenario} did not plan and verify: {verification.message}")
    report = report_dict(setup, certified.plan, PlanStatus.OK, verification.limits, verification, verification.message)
    return write_run(out, True, report, setup, certified.plan, certified.schedule, verification)


def trial_errors(run_dir: Path, overrides: dict[str, float], work: Path, name: str
                 ) -> tuple[dict[str, float], list[float], list[float]]:
    """Per trial, the largest joint error against space (rad), and the seconds each fit (within
    refine) and each refinement took."""
    q_space = np.load(run_dir / "verification.npz")["q_space"]
    errors, identified, refined = {}, [], []
    current = run_dir
    for trial in range(TRIALS):
        log_path = run_trial(current, work / f"{name}-{trial}.csv", overrides, TYPICAL_NOISE, seed=trial,
                             force=True).path
        log = read_log(log_path)
        errors[str(trial)] = float(np.abs(log.q - q_space[:log.rows]).max())
        if trial == TRIALS - 1:
            break
        started = time.perf_counter()
        following = work / f"{name}-run{trial + 1}"
        if refine(current, log_path, following, force=True) != 0:
            raise RuntimeError(f"{name}: the refined run {following} did not verify")
        refined.append(time.perf_counter() - started)
        report = json.loads((following / "report.json").read_text())
        identified.append(float(report["trials"][-1]["fit"]["seconds"]))
        current = following
    return errors, identified, refined


def _fig09_ground(setup: Setup, robot: RobotModel, values: RigValues) -> GroundResult:
    q0, v0 = np.zeros(robot.model.nq), np.zeros(robot.model.nv)
    ground = simulate_ground(robot, setup.rig, setup.arms, FIG09_TORQUE, (0.0, FIG09_DURATION_S), q0, v0,
                             tensions_N=setup.nominal_tensions_N, rig_values=values)
    if not ground.ok:
        raise RuntimeError(f"Fig. 9 trial stopped: {ground.message}")
    return ground


def _theta1_at_2s(ground: GroundResult) -> float:
    return float(PAPER_SIGN * ground.q[int(np.argmin(np.abs(ground.t - 2.0))), 0])


def fig09_fits(setup: Setup) -> dict[str, tuple[RigFit, float]]:
    """The three Fig. 9 rigs (module docstring), each identified from its log, with θ1 at 2 s (rad,
    paper convention)."""
    rng = np.random.default_rng(9)
    truths: dict[str, tuple[RobotModel, dict[str, float]]] = {
        "bias and friction": (setup.robot, {"sensor_bias_N[0]": FIG09_BIAS_N, "residual_friction_N": FIG09_FRICTION_N}),
        "mass +62 g": (two_link_arm(TwoLinkParams(joint2_mass_kg=TwoLinkParams().joint2_mass_kg
                                                  + FIG09_BIAS_N / setup.rig.gravity_m_s2)), {}),
    }

    def theta1_with_bias(bias: float) -> float:
        return _theta1_at_2s(_fig09_ground(setup, setup.robot, rig_with(setup, {"sensor_bias_N[0]": bias})[1]))

    bias_only = brentq(lambda b: theta1_with_bias(b) - PAPER_THETA1_RAD, 0.0, 2.0 * FIG09_BIAS_N, xtol=1e-4)
    truths["bias only"] = (setup.robot, {"sensor_bias_N[0]": bias_only})
    out = {}
    for name, (robot, overrides) in truths.items():
        values = rig_with(setup, overrides)[1]
        ground = _fig09_ground(setup, robot, values)
        log = measured_log(ground, setup, values, TYPICAL_NOISE, rng)
        out[name] = (fit_rig([log], setup), _theta1_at_2s(ground))
    return out


def plot(errors: dict[str, dict[str, float]], fits: dict[str, tuple[RigFit, float]], out_dir: Path) -> Path:
    """Error against trial number per case; the Fig. 9 fits (bias and friction per wire, ± 1 sd)."""
    fig, (by_trial, fig09) = plt.subplots(1, 2, figsize=(12, 4.4))
    fig.suptitle(f"{SCENARIO}: refined trials; paper Fig. 9 identified from its trial log")
    for case, series in errors.items():
        by_trial.semilogy([int(k) for k in series], list(series.values()), "o-", label=case)
    by_trial.axhline(TARGET_RAD, color="k", lw=0.8, label="target 6e-3 rad")
    by_trial.set_xticks(range(TRIALS))
    by_trial.set_xlabel("trial (0: the plan's schedule)")
    by_trial.set_ylabel("largest joint error vs space (rad)")
    by_trial.legend(fontsize=8)
    labels = ["bias J2 wire", "bias tip wire", "friction J2 wire", "friction tip wire"]
    width = 0.8 / len(fits)
    for i, (name, (fit, _)) in enumerate(fits.items()):
        values = np.concatenate([fit.value("sensor_bias_N"), fit.value("residual_friction_N")])
        sd = np.concatenate([fit.sd("sensor_bias_N"), fit.sd("residual_friction_N")])
        fig09.bar(np.arange(4) + (i - 1) * width, values, width, yerr=sd, label=f"rig: {name}")
    fig09.set_xticks(np.arange(4), labels, fontsize=8)
    fig09.set_ylabel("identified value (N)")
    fig09.legend(fontsize=8)
    return save_figure(fig, out_dir, "trials")


def study(out_dir: Path) -> dict[str, Any]:
    """Run both parts; write ``trials.png`` and the trial logs and runs under ``out_dir/trials-work``."""
    work = Path(out_dir) / "trials-work"
    work.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    run_dir = plan_run(SCENARIO, work / "run0")
    plan_s = time.perf_counter() - started
    setup = make_setup(load_scenario(SCENARIO))
    errors, identify_s, refine_s = {}, [], []
    for name, overrides in cases(setup).items():
        errors[name], identified, refined = trial_errors(run_dir, overrides, work, _slug(name))
        identify_s += identified
        refine_s += refined
    started = time.perf_counter()
    identify([work / f"{_slug(next(iter(errors)))}-0.csv"], run_dir)
    identify_one_s = time.perf_counter() - started
    fits = fig09_fits(make_setup(load_scenario(FIG09_SCENARIO)))
    plot(errors, fits, Path(out_dir))
    fig09 = {}
    for name, (fit, theta1) in fits.items():
        key = _slug(name)
        fig09[f"{key}_theta1_at_2s_rad"] = theta1
        for quantity in ("sensor_bias_N", "residual_friction_N"):
            for wire, value, sd in zip(fit.wire_names, fit.value(quantity), fit.sd(quantity)):
                fig09[f"{key}_{quantity}_{wire}"] = float(value)
                fig09[f"{key}_{quantity}_{wire}_sd"] = float(sd)
    return {"error_by_trial_rad": errors,
            "timing_s": {"plan_and_verify": plan_s, "identify_command": identify_one_s, "fit_max": max(identify_s),
                         "refine_median": float(np.median(refine_s)), "refine_max": max(refine_s),
                         "refine_median_over_plan_and_verify": float(np.median(refine_s)) / plan_s},
            "fig09_identified": fig09}


if __name__ == "__main__":
    main("trials")
