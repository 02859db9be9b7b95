"""OCP speed per built-in scenario, builds after a change, the grid chosen, and ``spacebed plan`` end to end.

For each scenario of ``planner.problem.builtin_scenarios()`` (each in its own process, so
``ru_maxrss`` is that scenario's peak):

- build: the first build in the process (kernels loaded from the disk cache
  ``$SPACEBED_CACHE`` or ``~/.cache/spacebed``, compiled on a miss), and a second build;
- cold solve from the minimum-jerk guess; warm re-solve of the same problem from the cold
  plan, and of the problem with the target shifted (1 cm along x for position goals, 0.01 rad
  on the first joint for joint goals) from the cold plan (after one first warm solve, timed apart:
  it also builds fatrop's warm-start instance); every solve timed ``REPEATS`` times,
  the median reported (wall time of ``OCP.solve``, screening rounds included);
- knots, variables, constraints (of the full NLP, and the rows the screened NLP solved with,
  ``planner.ocp.screen``), iterations, peak RSS.

For ``dual-arm-reach`` also, each in its own process:

- builds after a change (knots, duration, weights, limits, a rig parameter, the goal
  structure), with a warm kernel cache: their seconds and the libraries they compiled (none);
- ``knots = "auto"`` (``planner.knots.auto_knots``): the grid chosen, each grid's check, the
  seconds, and that grid's cold and warm-shifted solves;
- ``spacebed plan dual-arm-reach --no-plots``, wall time end to end (median of 3), the same
  with the plots (figures, snapshot, 3-D view; median of 3), and once with an empty kernel
  cache (everything compiled: what the first ``make demo`` waits for, less the venv).

Targets (issue 15; the Crocoddyl ratio is ``benchmarks.crocoddyl``): warm re-solve after the
shift ≤ 10 ms; a build after a change ≤ 1 s and compiling nothing; ``spacebed plan`` ≤ 1.5 s
(warm cache), ≤ 3 s with the plots, and ≤ 60 s (empty cache); peak memory ≤ 1 GiB.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from benchmarks._common import REPO, machine, peak_rss_mib, run_json

TARGET_SCENARIO = "dual-arm-reach"
TARGET_WARM_S = 0.010
TARGET_BUILD_S = 1.0
TARGET_CLI_S = 1.5
TARGET_CLI_PLOTS_S = 3.0
TARGET_FRESH_CLI_S = 60.0
TARGET_RSS_MIB = 1024.0
SHIFT_M = 0.01
SHIFT_RAD = 0.01
REPEATS = 5
CHANGES: tuple[tuple[str, list[str]], ...] = (
    ("knots", ["knots=24"]), ("duration", ["duration=4.5"]), ("weights", ["weights.effort=2.0"]),
    ("limits", ["limits.speed_scale=0.9"]), ("rig", ["rig.suspension_height_m=2.7"]),
    ("goal structure", ["waypoints=[[0.0, -0.2, 1.0, 0.0, -0.8, 0.0, 0.0, -0.2, 1.0, 0.0, -0.8, 0.0]]"]))
"""Changes of ``dual-arm-reach`` whose build is timed (the waypoint adds rows to one stage)."""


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
    return plan, float(statistics.median(times))


def _plan_row(plan: Any, wall: float) -> dict[str, Any]:
    return {"wall_s": wall, "solver": plan.solver.name, "solver_s": plan.solver.solve_time_s,
            "iterations": plan.solver.iterations,
            "status": plan.status.name, "return_status": plan.solver.return_status}


def _screen(ocp: Any) -> dict[str, Any]:
    t = ocp.transcription
    return {"screen": sorted(q.key for q in t.screen), "rows_solved": int(t.lbg.size)}


def bench_scenario(name: str) -> dict[str, Any]:
    """Every solve measurement of one scenario, in this process."""
    from planner.problem import load_scenario

    scenario = load_scenario(name)
    ocp, how, setup_s, ocp_first = build_ocp(scenario)
    _, _, second_build = _timed_build(scenario)
    cold, cold_wall = _solve(ocp)
    warm_same, warm_same_wall = _solve(ocp, cold)
    shifted, _, shifted_build = _timed_build(load_scenario(name, overrides=_shift_overrides(scenario)))
    started = time.perf_counter()
    shifted.solve(warm_start=cold)      # the first warm solve also builds fatrop's warm-start instance
    warm_first_wall = time.perf_counter() - started
    warm_shift, warm_shift_wall = _solve(shifted, cold)
    cold_shift, cold_shift_wall = _solve(shifted)
    return {"scenario": name, "built_by": how, "robot": scenario.robot, "base": scenario.base,
            "knots": scenario.knots, "variables": int(ocp.n_variables), "constraints": int(ocp.n_constraints),
            **_screen(ocp), "setup_s": setup_s, "ocp_build_first_s": ocp_first, "build_first_s": setup_s + ocp_first,
            "build_cached_s": second_build, "build_shifted_s": shifted_build,
            "ocp_build_time_s": float(ocp.build_time_s),
            "cold": _plan_row(cold, cold_wall), "warm_same": _plan_row(warm_same, warm_same_wall),
            "warm_shifted": _plan_row(warm_shift, warm_shift_wall), "warm_shifted_first_s": warm_first_wall,
            "cold_shifted": _plan_row(cold_shift, cold_shift_wall),
            "shift": _shift_overrides(scenario), "peak_rss_mib": peak_rss_mib()}


def _libraries() -> set[str]:
    from dynamics.codegen import _default_cache_dir

    folder = _default_cache_dir()
    return {path.name for path in folder.glob("*.so")} if folder.is_dir() else set()


def bench_changes(name: str) -> dict[str, Any]:
    """Build ``name``, then each change of :data:`CHANGES`: seconds (set-up + build) and the
    libraries compiled."""
    from planner.problem import load_scenario

    _timed_build(load_scenario(name))
    rows = []
    for label, overrides in CHANGES:
        before = _libraries()
        _, _, seconds = _timed_build(load_scenario(name, overrides=overrides))
        rows.append({"change": label, "overrides": overrides, "build_s": seconds,
                     "compiled": sorted(_libraries() - before)})
    return {"scenario": name, "changes": rows, "peak_rss_mib": peak_rss_mib()}


def bench_auto(name: str) -> dict[str, Any]:
    """``knots = "auto"`` for ``name``: the choice, its seconds, and the chosen grid's solves."""
    from planner import pipeline
    from planner.knots import auto_knots
    from planner.problem import load_scenario

    scenario = load_scenario(name)
    setup = pipeline.make_setup(scenario)
    started = time.perf_counter()
    choice = auto_knots(setup)
    seconds = time.perf_counter() - started
    cold, cold_wall = _solve(choice.ocp)
    shifted_setup = pipeline.make_setup(load_scenario(name, overrides=_shift_overrides(scenario)))
    shifted = pipeline.build_ocp(shifted_setup, replace(pipeline.ocp_settings(shifted_setup.scenario),
                                                        knots=choice.knots))
    shifted.solve(warm_start=cold)      # the first warm solve also builds fatrop's warm-start instance
    warm, warm_wall = _solve(shifted, cold)
    same_ocp_goal = pipeline.goal_of(shifted_setup, choice.knots)
    walls = []
    for _ in range(REPEATS):
        started = time.perf_counter()
        goal_plan = choice.ocp.solve(warm_start=cold, goal=same_ocp_goal)
        walls.append(time.perf_counter() - started)
    goal_wall = float(statistics.median(walls))
    return {"scenario": name, "auto": choice.to_dict(), "auto_s": seconds, "cold": _plan_row(cold, cold_wall),
            "warm_shifted": _plan_row(warm, warm_wall), "warm_shifted_same_ocp": _plan_row(goal_plan, goal_wall),
            "peak_rss_mib": peak_rss_mib()}


def bench_cli(name: str, runs: int, env: dict[str, str] | None = None, plots: bool = False) -> dict[str, Any]:
    """``spacebed plan NAME --no-plots`` (``plots``: with the plots) wall times (s), ``runs`` times,
    and its exit codes."""
    walls, codes = [], []
    full_env = {**os.environ, **(env or {})}
    with tempfile.TemporaryDirectory(prefix="spacebed-bench-run-") as scratch:
        for i in range(runs):
            command = [str(Path(sys.executable).with_name("spacebed")), "plan", name,
                       *([] if plots else ["--no-plots"]), "--out", str(Path(scratch) / f"run{i}"), "--force"]
            started = time.perf_counter()
            done = subprocess.run(command, cwd=REPO, env=full_env, capture_output=True, text=True, check=False)
            walls.append(time.perf_counter() - started)
            codes.append(done.returncode)
    return {"scenario": name, "plots": plots, "wall_s": statistics.median(walls), "walls_s": walls,
            "exit_codes": codes}


def run(names: list[str] | None = None, fresh: str | None = TARGET_SCENARIO,
        timeout_s: float = 600.0) -> dict[str, Any]:
    """Every scenario in its own process, the target scenario's changes, grid choice and CLI runs,
    and the verdict."""
    from planner.problem import builtin_scenarios

    names = list(builtin_scenarios()) if names is None else names
    rows = [{"scenario": n, **run_json("benchmarks.planning", ["--scenario", n], timeout_s=timeout_s)}
            for n in names]
    changes = run_json("benchmarks.planning", ["--scenario", TARGET_SCENARIO, "--changes-only"], timeout_s=timeout_s)
    auto = run_json("benchmarks.planning", ["--scenario", TARGET_SCENARIO, "--auto-only"], timeout_s=timeout_s)
    cli, cli_plots = bench_cli(TARGET_SCENARIO, 3), bench_cli(TARGET_SCENARIO, 3, plots=True)
    fresh_cli = None
    if fresh:
        with tempfile.TemporaryDirectory(prefix="spacebed-bench-cache-") as cache:
            fresh_cli = bench_cli(fresh, 1, env={"SPACEBED_CACHE": cache})
    return {"benchmark": "planning", "machine": machine(), "rows": rows, "changes": changes, "auto": auto,
            "cli": cli, "cli_plots": cli_plots, "cli_fresh_cache": fresh_cli,
            "target": _verdict(rows, changes, auto, cli, cli_plots, fresh_cli)}


def _verdict(rows: list[dict[str, Any]], changes: dict[str, Any], auto: dict[str, Any], cli: dict[str, Any],
             cli_plots: dict[str, Any], fresh_cli: dict[str, Any] | None) -> dict[str, Any]:
    target = next((r for r in rows if r["scenario"] == TARGET_SCENARIO and "error" not in r), None)
    verdict: dict[str, Any] = {"target": f"{TARGET_SCENARIO}: warm shifted <= {TARGET_WARM_S * 1e3:g} ms; build "
                                         f"after a change <= {TARGET_BUILD_S:g} s, nothing compiled; spacebed plan "
                                         f"<= {TARGET_CLI_S:g} s, with plots <= {TARGET_CLI_PLOTS_S:g} s (empty "
                                         f"cache <= {TARGET_FRESH_CLI_S:g} s); "
                                         f"peak RSS <= {TARGET_RSS_MIB:g} MiB"}
    if target is None or "error" in changes:
        return {**verdict, "met": False, "note": "a worker failed"}
    builds = changes["changes"]
    warm_auto = auto.get("warm_shifted", {}).get("wall_s", float("inf"))
    checks = {
        "warm_default_knots": target["warm_shifted"]["wall_s"] <= TARGET_WARM_S,
        "warm_auto_knots": warm_auto <= TARGET_WARM_S,
        "build_after_change": all(b["build_s"] <= TARGET_BUILD_S and not b["compiled"] for b in builds),
        "cli": cli["wall_s"] <= TARGET_CLI_S and set(cli["exit_codes"]) == {0},
        "cli_plots": cli_plots["wall_s"] <= TARGET_CLI_PLOTS_S and set(cli_plots["exit_codes"]) == {0},
        "cli_fresh_cache": fresh_cli is None or (fresh_cli["wall_s"] <= TARGET_FRESH_CLI_S
                                                 and fresh_cli["exit_codes"] == [0]),
        "peak_rss": max(r.get("peak_rss_mib", 0.0) for r in rows) <= TARGET_RSS_MIB,
    }
    return {**verdict, **checks, "met": all(checks.values())}


def table(result: dict[str, Any]) -> str:
    """The rows as text tables with the verdict."""
    head = (f"{'scenario':<26} {'knots':>5} {'vars':>6} {'cons':>6} {'solved':>6} {'build1 s':>8} {'build2 s':>8} "
            f"{'cold s':>7} {'it':>4} {'warm= s':>7} {'it':>4} {'warm+ s':>7} {'it':>4} {'cold+ s':>7} {'it':>4} "
            f"{'RSS MiB':>7}  {'solver':<7} status")
    lines = [head, "-" * len(head)]
    for r in result["rows"]:
        if "error" in r:
            lines.append(f"{r['scenario']:<26} ERROR {r['error']}")
            continue
        statuses = {r[k]["status"] for k in ("cold", "warm_same", "warm_shifted", "cold_shifted")}
        status = "/".join(sorted(statuses)) + (f" ({r['cold']['return_status']})" if statuses != {"OK"} else "")
        lines.append(
            f"{r['scenario']:<26} {r['knots']:>5} {r['variables']:>6} {r['constraints']:>6} {r['rows_solved']:>6} "
            f"{r['build_first_s']:>8.2f} {r['build_cached_s']:>8.2f} "
            + " ".join(f"{r[k]['wall_s']:>7.3f} {r[k]['iterations']:>4}"
                       for k in ("cold", "warm_same", "warm_shifted", "cold_shifted"))
            + f" {r['peak_rss_mib']:>7.0f}  {r['cold'].get('solver', ''):<7} {status}")
    lines.append("build1: first build in a fresh process (disk-cached kernels); build2: same problem again; solved: "
                 "rows of the screened NLP; warm=: same problem from the cold plan; warm+/cold+: target shifted "
                 f"({SHIFT_M * 100:g} cm / {SHIFT_RAD:g} rad) from the cold plan / from the guess; "
                 f"solve times: median of {REPEATS} (warm+ after a first warm solve, which also builds fatrop's "
                 "warm-start instance: " + ", ".join(f"{r['scenario']} {r['warm_shifted_first_s'] * 1e3:.0f} ms"
                                                     for r in result["rows"] if "warm_shifted_first_s" in r) + ")")
    changes = result.get("changes", {})
    for b in changes.get("changes", []):
        lines.append(f"build after a change of {b['change']:<15} {b['build_s']:6.2f} s, compiled: "
                     f"{', '.join(b['compiled']) or 'nothing'}")
    auto = result.get("auto", {})
    if "auto" in auto:
        tried = ", ".join(f"{c['knots']} ({'ok' if c['certified'] else c['message'][:60]})"
                          for c in auto["auto"]["tried"])
        lines.append(f"knots = 'auto': {auto['auto']['knots']} knots in {auto['auto_s']:.2f} s (tried {tried}); "
                     f"cold {auto['cold']['wall_s'] * 1e3:.1f} ms ({auto['cold']['iterations']} it), warm shifted "
                     f"{auto['warm_shifted']['wall_s'] * 1e3:.1f} ms ({auto['warm_shifted']['iterations']} it)")
    fresh = result.get("cli_fresh_cache")
    for cli in (result.get("cli"), result.get("cli_plots")):
        if cli:
            lines.append(f"spacebed plan {cli['scenario']}{'' if cli['plots'] else ' --no-plots'}: "
                         f"{cli['wall_s']:.2f} s (median of {len(cli['walls_s'])}; exit {cli['exit_codes']})")
    if fresh:
        lines.append(f"  with an empty kernel cache: {fresh['wall_s']:.1f} s (exit {fresh['exit_codes']})")
    v = result["target"]
    flags = ", ".join(f"{k} {'met' if v[k] else 'NOT met'}" for k in
                      ("warm_default_knots", "warm_auto_knots", "build_after_change", "cli", "cli_plots",
                       "cli_fresh_cache", "peak_rss") if k in v)
    lines.append(f"target {v['target']}: {'MET' if v['met'] else 'NOT MET'} ({flags or v.get('note', '')})")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.planning", description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", action="append", help="scenario name (repeatable; default all built-in)")
    parser.add_argument("--changes-only", action="store_true", help="only the builds after a change")
    parser.add_argument("--auto-only", action="store_true", help="only knots = 'auto'")
    parser.add_argument("--no-fresh", action="store_true", help="skip the empty-cache run")
    parser.add_argument("--cli-only", action="store_true",
                        help="only spacebed plan end to end, without and with the plots (medians of 5)")
    parser.add_argument("--json", action="store_true", help="print the result as one JSON line")
    args = parser.parse_args(argv)
    if args.json and args.scenario and len(args.scenario) == 1:   # worker: one scenario, this process
        name = args.scenario[0]
        worker = bench_changes if args.changes_only else bench_auto if args.auto_only else bench_scenario
        print(json.dumps(worker(name)))
        return 0
    if args.cli_only:
        rows = [bench_cli(TARGET_SCENARIO, 5), bench_cli(TARGET_SCENARIO, 5, plots=True)]
        print(json.dumps(rows) if args.json else "\n".join(
            f"spacebed plan {TARGET_SCENARIO}{'' if r['plots'] else ' --no-plots'}: median {r['wall_s']:.2f} s "
            f"({', '.join(f'{w:.2f}' for w in r['walls_s'])}; exit {r['exit_codes']}) on {machine()}" for r in rows))
        return 0
    result = run(args.scenario, fresh=None if args.no_fresh else TARGET_SCENARIO)
    print(json.dumps(result) if args.json else table(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
