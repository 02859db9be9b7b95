"""Time-optimal motions compared: bare TOPP-RA, our certified retiming, the minimum-time OCP.

For each built-in path (the arm path of the fixed-duration OCP plan of
``two-link-point-to-point``, ``single-arm-reach`` and ``dual-arm-reach``):

- (a) ``bare_toppra``: stock TOPP-RA (``toppra.constraint.JointTorqueConstraint`` with
  the zero-momentum inverse dynamics, joint speeds, 100 gridpoints, collocation,
  ParametrizeConstAccel), no rig limits, no certification;
- (b) ``retime``: :func:`planner.retime.retime` (every limit, certified on the 1 ms grid);
- (c) ``min_time_ocp``: the OCP with ``duration = "min"`` (its own path);
- ``retime_of_min_time_path``: (b) on the path of (c), the like-for-like comparison.

Per method: ``duration_s``, ``worst_limit_ratio`` (worst |value| / bound of every
timing-dependent limit on the 1 ms grid: DD torque, joint speed, suspension speed,
acceleration and force, predicted wire inclination and tension ripple) and
``max_joint_error_space_vs_ground_rad`` (verification by simulation).  A method that
fails (e.g. the OCP does not converge) is null in ``time_optimal_detail.json`` and NaN
in the flat ``time_optimal.json`` (``PATH/METHOD/KEY``).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from planner.pipeline import build_ocp, make_setup
from planner.plan import Plan
from planner.problem import load_scenario
from planner.retime import JointPath, PathKernel, RetimeSettings, bare_toppra, certify, path_limits, retime
from planner.rig import plan_rig_schedule
from planner.verify import verify
from studies._common import main, save_figure

PATHS = ("two-link-point-to-point", "single-arm-reach", "dual-arm-reach")
METHODS = ("bare_toppra", "retime", "min_time_ocp", "retime_of_min_time_path")
BARE_GRIDPOINTS = 100
KEYS = ("duration_s", "worst_limit_ratio", "max_joint_error_space_vs_ground_rad")


def _measure(setup, kernel: PathKernel, plan: Plan) -> dict[str, float | bool]:
    certificate = certify(setup, kernel, plan, path_limits(setup, RetimeSettings()))
    verification = verify(setup, plan, plan_rig_schedule(setup, plan))
    return {"duration_s": plan.duration_s, "worst_limit_ratio": certificate.worst_ratio,
            "max_joint_error_space_vs_ground_rad": verification.fidelity["max_joint_error_space_vs_ground_rad"],
            "verified": verification.ok}


def compare(name: str) -> dict[str, dict[str, float | bool] | None]:
    """The four methods (:data:`METHODS`) on one built-in path."""
    setup = make_setup(load_scenario(name))
    kernel = PathKernel(setup)
    fixed = build_ocp(setup).solve()
    result: dict[str, dict[str, float | bool] | None] = {"fixed_duration_plan_s": None}
    if not fixed.feasible:
        return {method: None for method in METHODS}
    result["fixed_duration_plan_s"] = {"duration_s": fixed.duration_s}
    path = JointPath.from_plan(fixed, setup.robot)
    bare, _ = bare_toppra(setup, path, BARE_GRIDPOINTS, kernel)
    result["bare_toppra"] = _measure(setup, kernel, bare)
    retimed = retime(setup, path, RetimeSettings(), kernel)
    result["retime"] = (_measure(setup, kernel, retimed.plan) | {"rounds": retimed.rounds,
                        "duration_given_up_s": retimed.duration_given_up_s}) if retimed.plan.feasible else None
    minimum_setup = make_setup(load_scenario(name, ["duration=min"]))
    minimum = build_ocp(minimum_setup).solve()
    result["min_time_ocp"] = _measure(minimum_setup, kernel, minimum) if minimum.feasible else None
    result["retime_of_min_time_path"] = None
    if minimum.feasible:
        again = retime(minimum_setup, JointPath.from_plan(minimum, setup.robot), RetimeSettings(), kernel)
        if again.plan.feasible:
            result["retime_of_min_time_path"] = _measure(minimum_setup, kernel, again.plan)
    return result


def plot(results: dict[str, dict], out_dir: Path) -> Path:
    fig, axes = plt.subplots(1, 2, figsize=(9.0, 3.6))
    width = 0.2
    for j, method in enumerate(METHODS):
        for ax, key in zip(axes, ("duration_s", "worst_limit_ratio")):
            values = [(results[p].get(method) or {}).get(key, math.nan) for p in PATHS]
            ax.bar(np.arange(len(PATHS)) + (j - 1.5) * width, values, width, label=method)
    axes[0].set_ylabel("duration (s)")
    axes[1].set_ylabel("worst |value| / bound, 1 ms grid")
    axes[1].axhline(1.0, color="k", lw=0.8)
    for ax in axes:
        ax.set_xticks(np.arange(len(PATHS)), [p.replace("-", "\n", 1) for p in PATHS], fontsize=7)
    axes[0].legend(fontsize=7)
    return save_figure(fig, out_dir, "time_optimal")


def study(out_dir: Path) -> dict[str, float]:
    """Run the comparison: PNG, ``time_optimal_detail.json`` (nested, nulls) and the flat figures."""
    results = {name: compare(name) for name in PATHS}
    out_dir = Path(out_dir)
    (out_dir / "time_optimal_detail.json").write_text(json.dumps(results, indent=2, default=float) + "\n")
    plot(results, out_dir)
    figures: dict[str, float] = {}
    for name, methods in results.items():
        for method in METHODS:
            entry = methods.get(method)
            for key in KEYS:
                figures[f"{name}/{method}/{key}"] = math.nan if entry is None else float(entry[key])
    return figures


if __name__ == "__main__":
    main("time_optimal")
