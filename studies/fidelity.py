"""Ground fidelity of the default reach: uncompensated, compensated, and on a mis-modelled rig.

For ``dual-arm-reach`` planned at 2, 4 and 8 s, the plan's torques are replayed open loop in
space (0 g) and on the modelled rig (1 g, wires, tension servos with pulley inertia and
residual friction, suspension servos), and the rig's motor schedule
(:mod:`planner.compensation`: planned torques less the predicted rig disturbance) is
replayed on the rig model it was derived for and on a rig whose pulley friction is 20 %
above the model (the declared uncertainty's friction corner).  Reported: the largest
arm-joint difference from space in rad for each case and duration; the figure shows it
over time and as bars.  Without compensation the error grows about with the square of the
duration (slow tests are worse on this rig); with it, it is set by how well the rig is
known.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from dynamics.simulate import TorqueSeries, simulate_ground, simulate_space
from planner.compensation import rig_feedforward
from planner.pipeline import build_ocp, make_setup
from planner.problem import load_scenario
from planner.setup import fine_times
from planner.trajectory import sample_plan
from planner.verify import mid_steps
from studies._common import main, save_figure

SCENARIO = "dual-arm-reach"
DURATIONS_S = (2.0, 4.0, 8.0)
MISMODEL_FRICTION = 1.2
"""The mis-modelled rig's pulley friction over the model's (the +20 % corner)."""

CASES = ("uncompensated", "compensated", "mismodelled")


def errors_over_time(duration_s: float) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Time (K,) s and, per case, the largest arm-joint difference from space at each time (K,) rad."""
    setup = make_setup(load_scenario(SCENARIO, [f"duration={duration_s!r}"]))
    plan = build_ocp(setup).solve()
    if not plan.feasible:
        raise RuntimeError(f"{SCENARIO} at {duration_s} s did not plan: {plan.message}")
    robot, rig = setup.robot, setup.rig
    t = fine_times(plan)
    planned = sample_plan(plan, robot, t)
    middle = mid_steps(plan, setup, planned)
    tau_plan = TorqueSeries(t[:-1], middle.tau)
    q0, v0, span = planned.q[0], planned.v[0], (0.0, float(t[-1]))
    arm_q = robot.arm_q_indices
    space = simulate_space(robot, tau_plan, span, q0, v0)
    feedforward = rig_feedforward(setup, t, tau_plan.tau, middle.a[:, robot.arm_v_indices], q0, v0)
    mismodelled_rig = replace(rig, tension_loop=replace(
        rig.tension_loop, pulley_friction_N=rig.tension_loop.pulley_friction_N * MISMODEL_FRICTION))
    runs = {
        "uncompensated": simulate_ground(robot, rig, setup.arms, tau_plan, span, q0, v0,
                                         tensions_N=setup.nominal_tensions_N),
        "compensated": feedforward.ground,
        "mismodelled": simulate_ground(robot, mismodelled_rig, setup.arms, TorqueSeries(t[:-1], feedforward.tau_rig),
                                       span, q0, v0, tensions_N=setup.nominal_tensions_N),
    }
    return t, {case: np.abs(run.q[:, arm_q] - space.q[:run.q.shape[0], arm_q]).max(axis=1)
               for case, run in runs.items()}


def plot(series: dict[float, tuple[np.ndarray, dict[str, np.ndarray]]], out_dir: Path) -> Path:
    """Error over time (log scale) and the largest errors as bars."""
    fig, (over_time, bars) = plt.subplots(1, 2, figsize=(11, 4.2))
    fig.suptitle(f"{SCENARIO}: ground replay against space (largest arm-joint difference)")
    styles = {"uncompensated": "-", "compensated": "--", "mismodelled": ":"}
    for color, (duration, (t, errors)) in zip(("C0", "C1", "C2"), series.items()):
        for case, error in errors.items():
            over_time.semilogy(t[:error.size], np.maximum(error, 1e-12), styles[case], color=color,
                               label=f"{duration:g} s, {case}")
    over_time.axhline(6e-3, color="k", lw=0.8)
    over_time.set_xlabel("time (s)")
    over_time.set_ylabel("joint error (rad)")
    over_time.legend(fontsize=7, ncol=1)
    width = 0.25
    positions = np.arange(len(series))
    for i, case in enumerate(CASES):
        bars.bar(positions + (i - 1) * width, [errors[case].max() for _, errors in series.values()], width,
                 label=case)
    bars.set_yscale("log")
    bars.set_xticks(positions, [f"{d:g} s" for d in series])
    bars.axhline(6e-3, color="k", lw=0.8, label="limits.fidelity_rad")
    bars.set_ylabel("largest joint error (rad)")
    bars.legend(fontsize=8)
    return save_figure(fig, out_dir, "fidelity")


def study(out_dir: Path, durations_s: tuple[float, ...] = DURATIONS_S) -> dict[str, dict[str, float]]:
    """Plot, and return per case the largest joint error in rad keyed by duration ("2", "4", "8")."""
    series = {duration: errors_over_time(duration) for duration in durations_s}
    plot(series, out_dir)
    return {f"{case}_rad": {f"{duration:g}": float(errors[case].max()) for duration, (_, errors) in series.items()}
            for case in CASES}


if __name__ == "__main__":
    main("fidelity")
