"""Retiming speed: certified TOPP-RA retiming against bare TOPP-RA on the same 12-DOF path.

The path: the dual-arm robot on its free-floating base (12 arm joints) through two
waypoints (a spline in joint space, ``WAYPOINTS``).  For 100 and 500 gridpoints, in
the same process:

- bare: stock TOPP-RA, ``toppra.constraint.JointTorqueConstraint`` calling the
  zero-momentum inverse dynamics per gridpoint plus joint speeds, collocation,
  ``ParametrizeConstAccel`` (``planner.retime.bare_toppra``, TOPP-RA part only);
- ours: ``planner.retime.retime`` with every timed limit of the limits table
  (``planner.limits.LIMITS`` at ``Stage.RETIME``: torques, speeds, suspension-arm speeds,
  accelerations and forces, wire inclination and tension ripple) and the certification on
  the 1 ms grid included (all rounds).

The compiled path kernel is built once beforehand (C code cached on disk) and its build
time reported apart, as the bare side's Pinocchio model is.  Times are the median of
``REPEATS`` runs.  Target (issue): ours ≤ 2× bare.
"""

from __future__ import annotations

import json
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from benchmarks._common import machine

REPEATS = 5
GRIDPOINTS = (100, 500)
TARGET_FACTOR = 2.0
WAYPOINTS = """
description = "Benchmark path: 12 arm joints, free-floating base, two waypoints"
robot = "dual-arm"
base = "free-floating"
waypoints = [[0.2, -0.3, 1.1, 0.0, -0.7, 0.0, -0.2, -0.3, 1.1, 0.0, -0.7, 0.0],
             [0.3, -0.2, 1.2, 0.1, -0.9, 0.0, -0.3, -0.2, 1.2, -0.1, -0.9, 0.0]]
[start]
left = [0.0, -0.2, 1.0, 0.0, -0.8, 0.0]
right = [0.0, -0.2, 1.0, 0.0, -0.8, 0.0]
"""


def run() -> dict[str, Any]:
    """Measure; returns rows per gridpoint count and the machine."""
    from planner.retime import PathKernel, RetimeSettings, bare_toppra, load_source, retime

    with tempfile.TemporaryDirectory() as folder:
        source = Path(folder) / "waypoints.toml"
        source.write_text(WAYPOINTS)
        setup, path, _ = load_source(source)
    started = time.perf_counter()
    kernel = PathKernel(setup)
    kernel_s = time.perf_counter() - started
    rows = []
    for n in GRIDPOINTS:
        bare_times, our_times = [], []
        for _ in range(REPEATS):
            bare_plan, elapsed = bare_toppra(setup, path, n, kernel)
            bare_times.append(elapsed)
            tick = time.perf_counter()
            result = retime(setup, path, RetimeSettings(gridpoints=n), kernel)
            our_times.append(time.perf_counter() - tick)
        bare_s, ours_s = statistics.median(bare_times), statistics.median(our_times)
        rows.append({"gridpoints": n, "bare_toppra_s": bare_s, "retime_s": ours_s, "factor": ours_s / bare_s,
                     "target_factor": TARGET_FACTOR, "meets_target": ours_s <= TARGET_FACTOR * bare_s,
                     "bare_duration_s": bare_plan.duration_s, "retime_duration_s": result.plan.duration_s,
                     "rounds": result.rounds, "worst_limit_ratio": result.certificate.worst_ratio,
                     "toppra_s": result.toppra_time_s, "certify_s": result.certify_time_s,
                     "coefficients_s": result.build_time_s})
    return {"benchmark": "retiming", "dof": len(setup.robot.arm_joint_names), "floating_base": setup.robot.floating,
            "kernel_build_s": kernel_s, "repeats": REPEATS, "rows": rows, "machine": machine()}


if __name__ == "__main__":
    report = run()
    if "--json" in sys.argv:
        print(json.dumps(report))
    else:
        print(json.dumps(report, indent=2))
