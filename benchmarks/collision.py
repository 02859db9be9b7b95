"""Planning time with the collision limits on, against the same planner with them checked only.

Two limit tables in one process, alternated ``REPEATS`` times: the table as it is (the collision
families ``self_collision``, ``wire_interference``, ``suspension_collision`` planned, retimed and
verified) and the table with those three at ``Stage.VERIFY`` only (how the planner was before
the OCP had collision rows).  For each scenario, a fresh set-up, build and cold solve each time
(kernels from the warm cache; the collision derivatives compiled once beforehand): the median of
build + solve, the iterations, and the least smooth distance of each family at the knots.

Target (issue 17): ``dual-arm-reach`` planning time with the collision limits on at most 1.3 ×
without; ``dual-arm-cross`` plans ok with them (and is certified clear by the exact 1 ms check:
``tests/test_collision_planning.py``).

``python -m benchmarks.collision [--json]``
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import sys
import time
from typing import Any

from benchmarks._common import machine

SCENARIOS = ("dual-arm-reach", "dual-arm-cross")
REPEATS = 5
TARGET_RATIO = 1.3
COLLISION_LIMITS = ("self_collision", "wire_interference", "suspension_collision")


def _table(with_collisions: bool) -> tuple[Any, ...]:
    import planner.limits as limits
    from planner.limits import LIMITS, Stage

    if with_collisions:
        return LIMITS
    return tuple(dataclasses.replace(entry, stages=frozenset({Stage.VERIFY})) if entry.name in COLLISION_LIMITS
                 else entry for entry in limits.LIMITS)


def _plan_once(name: str, table: tuple[Any, ...]) -> dict[str, Any]:
    import planner.limits as limits
    from planner.pipeline import build_ocp, make_setup
    from planner.problem import load_scenario

    saved = limits.LIMITS
    limits.LIMITS = table
    try:
        started = time.perf_counter()
        setup = make_setup(load_scenario(name))
        ocp = build_ocp(setup)
        plan = ocp.solve()
        elapsed = time.perf_counter() - started
    finally:
        limits.LIMITS = saved
    least = {entry.name: entry.worst for entry in plan.limits if entry.name in COLLISION_LIMITS}
    return {"seconds": elapsed, "iterations": plan.solver.iterations, "status": plan.status.value, "least_m": least}


def run(repeats: int = REPEATS) -> dict[str, Any]:
    """Alternate the two tables on every scenario; medians and the ratio."""
    tables = {"with": _table(True), "without": _table(False)}
    for name in SCENARIOS:          # warm: kernels loaded, collision derivatives compiled once
        for table in tables.values():
            _plan_once(name, table)
    rows: dict[str, Any] = {}
    for name in SCENARIOS:
        runs: dict[str, list[dict[str, Any]]] = {key: [] for key in tables}
        for _ in range(repeats):
            for key, table in tables.items():
                runs[key].append(_plan_once(name, table))
        row: dict[str, Any] = {}
        for key, results in runs.items():
            row[key] = {"median_s": statistics.median(r["seconds"] for r in results),
                        "iterations": results[-1]["iterations"], "status": results[-1]["status"],
                        "least_m": results[-1]["least_m"]}
        row["ratio"] = row["with"]["median_s"] / row["without"]["median_s"]
        rows[name] = row
    reach = rows["dual-arm-reach"]
    return {"machine": machine(), "repeats": repeats, "scenarios": rows, "target_ratio": TARGET_RATIO,
            "met": reach["ratio"] <= TARGET_RATIO and rows["dual-arm-cross"]["with"]["status"] == "ok"}


def table(result: dict[str, Any]) -> str:
    lines = [f"{'scenario':16} {'collision rows':15} {'build+solve s':>14} {'iter':>5}  status      least distance (m)"]
    for name, row in result["scenarios"].items():
        for key in ("with", "without"):
            r = row[key]
            least = ", ".join(f"{k} {v:.4f}" for k, v in r["least_m"].items())
            lines.append(f"{name:16} {key:15} {r['median_s']:14.3f} {r['iterations']:5d}  {r['status']:10}  {least}")
        lines.append(f"{name:16} ratio with/without: {row['ratio']:.2f}")
    lines.append(f"target: dual-arm-reach ratio <= {result['target_ratio']} and dual-arm-cross ok: "
                 f"{'met' if result['met'] else 'NOT met'}; load {result['machine']['loadavg_1_5_15']}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.collision", description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    parser.add_argument("--repeats", type=int, default=REPEATS)
    args = parser.parse_args(argv)
    result = run(args.repeats)
    print(json.dumps(result, indent=2) if args.json else table(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
