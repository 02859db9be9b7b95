"""Sweeps on Dask: scheduling overhead per task, the client's memory, and throughput per worker.

Cases:

- ``overhead``: ``--tasks`` no-op tasks (each answers a results row of typical width) through
  the same path as a sweep's (a job per task, its worker thread's sandbox, the row written to
  a CSV), on a local cluster of two worker processes; in a fresh process, so that its peak
  memory is the client's.  Reported: wall time per task, worker-slot time per task (wall ×
  slots / tasks, the overhead a task adds to its worker), and the client's peak RSS.
  Targets (issue 12): <= 50 ms a task; 1000 tasks keep the client under 1 GiB.
- ``throughput``: a sweep of :data:`THROUGHPUT_TASKS` certified plans (``plan+verify``) of
  ``dual-arm-reach`` (the left goal shifted by 1 cm steps: OCP parameters, no new kernels;
  about 5 s a task) run with one and with two workers.  Target: two workers >= 1.7 × one.  On a shared two-core machine
  the other load counts: the machine's load average is reported with the figures.

``python -m benchmarks.sweep [--case overhead|throughput] [--tasks N] [--json]``
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
import uuid
from pathlib import Path
from typing import Any

from benchmarks._common import machine, peak_rss_mib, run_json
from planner.sweep.jobs import Job, TaskResult
from planner.sweep.results import ResultsWriter, task_row
from planner.sweep.tasks import Task

THROUGHPUT_TASKS = 12
OVERHEAD_TASKS = 1000
TARGET_OVERHEAD_S = 0.05
TARGET_CLIENT_MIB = 1024.0
TARGET_SPEEDUP = 1.7
ROW_COLUMNS = 40
"""Numeric columns of a no-op task's row (a plan+verify row has about this many)."""


def noop(index: int) -> TaskResult:
    """A task that does nothing and answers a row of :data:`ROW_COLUMNS` numbers."""
    return TaskResult("ok", "no-op", {f"margin.column_{k}": float(index + k) for k in range(ROW_COLUMNS)})


def overhead(tasks: int) -> dict[str, Any]:
    """Run ``tasks`` no-op tasks on a local cluster of 2 workers, after one round to start the sandboxes."""
    from planner.sweep.backend import DaskCluster

    backend = DaskCluster(workers=2)
    try:
        slots = backend.slots
        tag = uuid.uuid4().hex[:8]
        warm = [(Job(f"warm-{tag}-{i}", "benchmarks.sweep:noop", (i,), 60.0), None) for i in range(4 * slots)]
        for _ in backend.run({}, warm):
            pass
        planned = [(Job(f"noop-{tag}-{i}", "benchmarks.sweep:noop", (i,), 60.0), None) for i in range(tasks)]
        by_key = {job.key: Task(i, i, 0, (), (), None) for i, (job, _) in enumerate(planned)}
        with tempfile.TemporaryDirectory() as folder:
            writer = ResultsWriter(Path(folder) / "results.csv",
                                   ["task", "status", "message", *noop(0).values, "attempts", "task_time_s"])
            started = time.perf_counter()
            for key, outcome in backend.run({}, planned):
                writer.write(task_row(by_key.pop(key), outcome)[0])
            wall = time.perf_counter() - started
            writer.close()
    finally:
        backend.close()
    return {"tasks": tasks, "worker_slots": slots, "wall_s": wall, "wall_per_task_ms": 1e3 * wall / tasks,
            "slot_time_per_task_ms": 1e3 * wall * slots / tasks, "client_peak_rss_mib": peak_rss_mib(),
            "target_overhead_ms": 1e3 * TARGET_OVERHEAD_S, "target_client_mib": TARGET_CLIENT_MIB}


SWEEP = """description = "Throughput benchmark: certified dual-arm-reach plans, left goal shifted in 1 cm steps."
scenario = "dual-arm-reach"
task = "plan+verify"
time_limit_s = 300
[list]
"goal.left.position" = [{goals}]
"""


def throughput() -> dict[str, Any]:
    """The same sweep with 1 and with 2 workers (the first task runs in the client, warming the kernels)."""
    from planner.sweep.run import run_sweep

    goals = ", ".join(f"[{1.60 + 0.01 * i:.2f}, 0.42, 0.90]" for i in range(THROUGHPUT_TASKS))
    result: dict[str, Any] = {"tasks": THROUGHPUT_TASKS, "scenario": "dual-arm-reach", "task": "plan+verify"}
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "throughput.toml"
        path.write_text(SWEEP.format(goals=goals), encoding="utf-8")
        for workers in (1, 2):
            out = Path(folder) / f"workers-{workers}"
            started = time.perf_counter()
            code = run_sweep(path, out, workers=workers, scheduler=None, resume=False)
            summary = json.loads((out / "summary.json").read_text())
            wall = time.perf_counter() - started
            times = summary["times_s"]["task_time_s"]
            result[f"workers_{workers}"] = {"wall_s": wall, "exit": code, "status": summary["status"],
                                           "task_time_p50_s": times["p50"],
                                           "busy_fraction": times["total"] / (wall * workers)}
    result["speedup"] = result["workers_1"]["wall_s"] / result["workers_2"]["wall_s"]
    result["target_speedup"] = TARGET_SPEEDUP
    return result


def run(tasks: int = OVERHEAD_TASKS) -> dict[str, Any]:
    """Both cases: the overhead in a fresh process (its own peak memory), then the throughput."""
    return {"machine": machine(), "overhead": run_json("benchmarks.sweep", ["--case", "overhead", "--tasks",
                                                                             str(tasks)]),
            "throughput": throughput(), "machine_after": machine()}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.sweep", description=__doc__.splitlines()[0])
    parser.add_argument("--case", choices=("overhead", "throughput"), help="run only this case")
    parser.add_argument("--tasks", type=int, default=OVERHEAD_TASKS, help="no-op tasks of the overhead case")
    parser.add_argument("--json", action="store_true", help="print one JSON line")
    args = parser.parse_args(argv)
    if args.case == "overhead":
        result = overhead(args.tasks)
    elif args.case == "throughput":
        result = throughput()
    else:
        result = run(args.tasks)
    print(json.dumps(result) if args.json else json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
