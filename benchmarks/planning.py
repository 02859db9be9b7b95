"""OCP speed per built-in scenario: build, cold solve, warm re-solve, size, iterations, memory.

For each scenario of ``planner.problem.builtin_scenarios()`` (each in its own
process, so ``ru_maxrss`` is that scenario's peak):

- build: the first build in the process (generates the C kernels and loads them from
  the disk cache ``$SPACEBED_CACHE`` or ``~/.cache/spacebed``, compiling on a miss),
  and a second build of the same problem (kernels cached on disk, process warm);
- cold solve from the minimum-jerk guess;
- warm re-solve of the same problem from the cold plan, and of the problem with the
  target shifted (1 cm along x for position goals, 0.01 rad on the first joint for
  joint goals) from the cold plan;
- every solve timed ``REPEATS`` times, the median reported (wall time of ``OCP.solve``);
- knots, variables, constraints, iterations, peak RSS.

With ``--fresh-cache`` one scenario is also built once with ``SPACEBED_CACHE`` pointing
at an empty temporary folder: the first-ever build, C compilation included.

Target (issue), dual-arm-reach: cold solve < 1 s, warm < 0.1 s.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from typing import Any

import numpy as np

from benchmarks._common import machine, peak_rss_mib, run_json

TARGET_SCENARIO = "dual-arm-reach"
TARGET_COLD_S = 1.0
TARGET_WARM_S = 0.1
SHIFT_M = 0.01
SHIFT_RAD = 0.01
REPEATS = 5


def _shift_overrides(scenario: Any) -> list[str]:
    """Overrides moving every arm's goal: position +1 cm in x, else the first joint +0.01 rad."""
    overrides = []
    for arm, goal in scenario.goal.items():
        if goal.position_m is not None:
            p = list(goal.position_m)
            p[0] += SHIFT_M
            overrides.append(f"goal.{arm}.position=[{', '.join(f'{x:.6f}' for x in p)}]")
        elif goal.joints_rad is not None:
            j = list(goal.joints_rad)
            j[0] += SHIFT_RAD
            overrides.append(f"goal.{arm}.joints=[{', '.join(f'{x:.6f}' for x in j)}]")
    return overrides


def build_ocp(scenario: Any) -> tuple[Any, str, float, float]:
    """The scenario's OCP, how it was built, and the seconds spent on the set-up (models,
    target IK) and on the OCP build (kernels, NLP, solver instances)."""
    from planner import pipeline

    started = time.perf_counter()
    setup = pipeline.make_setup(scenario)
    built = time.perf_counter()
    ocp = pipeline.build_ocp(setup)
    return ocp, "planner.pipeline.build_ocp", built - started, time.perf_counter() - built


def _timed_build(scenario: Any) -> tuple[Any, str, float]:
    """OCP, how built, seconds of set-up + build."""
    ocp, how, setup_s, build_s = build_ocp(scenario)
    return ocp, how, setup_s + build_s


def _solve(ocp: Any, warm: Any = None) -> tuple[Any, float]:
    """The plan and the median wall time of ``REPEATS`` identical solves."""
    times = []
    for _ in range(REPEATS):
        started = time.perf_counter()
        plan = ocp.solve(warm_start=warm) if warm is not None else ocp.solve()
        times.append(time.perf_counter() - started)
    return plan, float(np.median(times))


def _plan_row(plan: Any, wall: float) -> dict[str, Any]:
    return {"wall_s": wall, "solver": plan.solver.name, "solver_s": plan.solver.solve_time_s,
            "iterations": plan.solver.iterations,
            "status": plan.status.name, "return_status": plan.solver.return_status}


def bench_scenario(name: str) -> dict[str, Any]:
    """Every measurement of one scenario, in this process."""
    from planner.problem import load_scenario

    scenario = load_scenario(name)
    ocp, how, setup_s, ocp_first = build_ocp(scenario)
    first_build = setup_s + ocp_first
    _, _, second_build = _timed_build(scenario)
    cold, cold_wall = _solve(ocp)
    warm_same, warm_same_wall = _solve(ocp, cold)
    shifted_scenario = load_scenario(name, overrides=_shift_overrides(scenario))
    shifted, _, shifted_build = _timed_build(shifted_scenario)
    warm_shift, warm_shift_wall = _solve(shifted, cold)
    cold_shift, cold_shift_wall = _solve(shifted)
    return {"scenario": name, "built_by": how, "robot": scenario.robot, "base": scenario.base,
            "knots": scenario.knots, "variables": int(ocp.n_variables), "constraints": int(ocp.n_constraints),
            "setup_s": setup_s, "ocp_build_first_s": ocp_first, "build_first_s": first_build,
            "build_cached_s": second_build, "build_shifted_s": shifted_build,
            "ocp_build_time_s": float(ocp.build_time_s),
            "cold": _plan_row(cold, cold_wall), "warm_same": _plan_row(warm_same, warm_same_wall),
            "warm_shifted": _plan_row(warm_shift, warm_shift_wall),
            "cold_shifted": _plan_row(cold_shift, cold_shift_wall),
            "shift": _shift_overrides(scenario), "peak_rss_mib": peak_rss_mib()}


def bench_fresh_build(name: str) -> dict[str, Any]:
    """Build ``name`` once with an empty kernel cache (C generation and compilation included)."""
    from planner.problem import load_scenario

    scenario = load_scenario(name)
    _, how, build = _timed_build(scenario)
    return {"scenario": name, "built_by": how, "build_fresh_cache_s": build, "peak_rss_mib": peak_rss_mib()}


def run(names: list[str] | None = None, fresh: str | None = TARGET_SCENARIO,
        timeout_s: float = 300.0) -> dict[str, Any]:
    """Every scenario in its own process, the fresh-cache build, and the verdict."""
    from planner.problem import builtin_scenarios

    names = list(builtin_scenarios()) if names is None else names
    rows = [{"scenario": n, **run_json("benchmarks.planning", ["--scenario", n], timeout_s=timeout_s)}
            for n in names]
    fresh_row = None
    if fresh:
        with tempfile.TemporaryDirectory(prefix="spacebed-bench-cache-") as cache:
            measured = run_json("benchmarks.planning", ["--scenario", fresh, "--fresh-only"],
                                env={"SPACEBED_CACHE": cache}, timeout_s=timeout_s)
            fresh_row = {"scenario": fresh, **measured}
    target = next((r for r in rows if r["scenario"] == TARGET_SCENARIO and "error" not in r), None)
    verdict: dict[str, Any] = {"target": f"{TARGET_SCENARIO}: cold solve < {TARGET_COLD_S:g} s, "
                                         f"warm < {TARGET_WARM_S:g} s"}
    if target is not None:
        cold_ok = target["cold"]["wall_s"] < TARGET_COLD_S and target["cold"]["status"] == "OK"
        warm = target["warm_shifted"]
        warm_ok = warm["wall_s"] < TARGET_WARM_S and warm["status"] == "OK"
        verdict.update(cold_s=target["cold"]["wall_s"], warm_shifted_s=target["warm_shifted"]["wall_s"],
                       warm_same_s=target["warm_same"]["wall_s"], cold_met=cold_ok, warm_met=warm_ok,
                       met=cold_ok and warm_ok)
    else:
        verdict.update(met=False, note=f"{TARGET_SCENARIO} did not run")
    return {"benchmark": "planning", "machine": machine(), "rows": rows, "fresh_cache_build": fresh_row,
            "target": verdict}


def table(result: dict[str, Any]) -> str:
    """The rows as text tables with the verdict."""
    head = (f"{'scenario':<26} {'knots':>5} {'vars':>6} {'cons':>6} {'build1 s':>8} {'build2 s':>8} "
            f"{'cold s':>7} {'it':>4} {'warm= s':>7} {'it':>4} {'warm+ s':>7} {'it':>4} "
            f"{'cold+ s':>7} {'it':>4} "
            f"{'RSS MiB':>7}  {'solver':<7} status")
    lines = [head, "-" * len(head)]
    for r in result["rows"]:
        if "error" in r:
            lines.append(f"{r['scenario']:<26} ERROR {r['error']}")
            continue
        statuses = {r[k]["status"] for k in ("cold", "warm_same", "warm_shifted", "cold_shifted")}
        status = "/".join(sorted(statuses))
        if statuses != {"OK"}:
            status += f" ({r['cold']['return_status']}, {r['warm_shifted']['return_status']})"
        lines.append(
            f"{r['scenario']:<26} {r['knots']:>5} {r['variables']:>6} {r['constraints']:>6} "
            f"{r['build_first_s']:>8.2f} {r['build_cached_s']:>8.2f} "
            f"{r['cold']['wall_s']:>7.2f} {r['cold']['iterations']:>4} "
            f"{r['warm_same']['wall_s']:>7.2f} {r['warm_same']['iterations']:>4} "
            f"{r['warm_shifted']['wall_s']:>7.2f} {r['warm_shifted']['iterations']:>4} "
            f"{r['cold_shifted']['wall_s']:>7.2f} {r['cold_shifted']['iterations']:>4} "
            f"{r['peak_rss_mib']:>7.0f}  {r['cold'].get('solver', ''):<7} {status}")
    lines.append("build1: first build in a fresh process (disk-cached C kernels); "
                 "build2: same problem again; "
                 "warm=: same problem from the cold plan; warm+/cold+: target shifted "
                 f"({SHIFT_M * 100:g} cm / {SHIFT_RAD:g} rad) from the cold plan / from the guess; "
                 f"solve times: median of {REPEATS}")
    built_by = {r.get("built_by") for r in result["rows"] if "built_by" in r}
    lines.append(f"OCP built by: {', '.join(sorted(built_by))}")
    fresh = result.get("fresh_cache_build")
    if fresh:
        if "error" in fresh:
            lines.append(f"first-ever build ({fresh['scenario']}, empty SPACEBED_CACHE): "
                         f"ERROR {fresh['error']}")
        else:
            lines.append(f"first-ever build ({fresh['scenario']}, empty SPACEBED_CACHE, gcc included): "
                         f"{fresh['build_fresh_cache_s']:.2f} s")
    v = result["target"]
    if "cold_s" in v:
        lines.append(f"target {v['target']}: {'MET' if v['met'] else 'NOT MET'} (cold {v['cold_s']:.2f} s "
                     f"{'met' if v['cold_met'] else 'not met'}; warm shifted {v['warm_shifted_s']:.2f} s "
                     f"{'met' if v['warm_met'] else 'not met'}; warm same {v['warm_same_s']:.2f} s)")
    else:
        lines.append(f"target {v['target']}: NOT MET ({v.get('note', '')})")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.planning",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", action="append",
                        help="scenario name (repeatable; default all built-in)")
    parser.add_argument("--fresh-only", action="store_true",
                        help="only the build (run with an empty SPACEBED_CACHE)")
    parser.add_argument("--no-fresh", action="store_true", help="skip the empty-cache build")
    parser.add_argument("--json", action="store_true", help="print the result as one JSON line")
    args = parser.parse_args(argv)
    if args.json and args.scenario and len(args.scenario) == 1:   # worker: one scenario, this process
        name = args.scenario[0]
        print(json.dumps(bench_fresh_build(name) if args.fresh_only else bench_scenario(name)))
        return 0
    result = run(args.scenario, fresh=None if args.no_fresh else TARGET_SCENARIO)
    print(json.dumps(result) if args.json else table(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
