"""Sweeps on Dask: scheduling overhead per task, the client's memory, and throughput per worker.

Cases:

- ``overhead``: ``--tasks`` no-op tasks (each answers a results row of typical width) through
  the same path as a sweep's (a job per task, its worker thread's sandbox, the row written to
  a CSV), on a local cluster of two worker processes; in a fresh process, so that its peak
  memory is the client's.  Reported: wall time per task, worker-slot time per task (wall ×
  slots / tasks, the overhead a task adds to its worker), and the client's peak RSS.
  Targets (issue 12): <= 50 ms a task; 1000 tasks keep the client under 1 GiB.
- ``throughput``: a sweep of :data:`THROUGHPUT_TASKS` certified plans (``plan+verify``) of
  ``dual-arm-reach`` lasting :data:`THROUGHPUT_DURATION_S` (about 5 s a task), the left goal
  shifted in 2 mm steps (OCP parameters: no new kernels), with one and with two workers, each
  on a warmed cluster.  Timed per worker count:

  - ``cluster_start_s``: a local cluster with the sweep's own settings
    (:func:`planner.sweep.backend.local_cluster`) up, its workers connected;
  - ``warm_up_s``: a sweep of one task per worker on it (each worker's sandbox started, the
    planner imported, the kernels loaded, the first task's set-up built;
    ``warm_up_task_time_p50_s`` is that task).  A cold ``spacebed sweep`` pays about these two
    on top of its tasks (in ``warm_up_s`` less one task);
  - ``wall_s``: the timed sweep on the warm cluster, through ``spacebed sweep``'s own path
    (``run_sweep`` with the cluster's address: the file checked, the jobs submitted, every row
    written, the summary), from call to return; ``tasks_per_min`` from it.

  Also reported: ``task_time_p50_s`` (a task's wall time in its sandbox), ``task_cpu_s`` (the
  sandboxes' CPU seconds per task: below ``task_time_p50_s`` where tasks waited for a core),
  ``busy_fraction`` (task time over wall time × workers), ``dask_cpu_cores`` (the CPU of the
  client, the scheduler and the Dask worker processes over the wall time, in cores),
  ``sandboxes`` (one per worker when the warm-up reached every worker) and the load average
  before and after.  Speedup: tasks per minute with two workers over one.  Target (issue 12):
  >= 1.7 on two cores.  On a shared machine the other load counts: compare ``task_time_p50_s``
  with ``task_cpu_s``, and the load averages.  About two minutes with a warm kernel cache.

``python -m benchmarks.sweep [--case overhead|throughput] [--tasks N] [--duration S] [--json]``
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
import uuid
from pathlib import Path
from typing import Any

import psutil

from benchmarks._common import machine, peak_rss_mib, run_json
from planner.sweep.jobs import Job, TaskResult

THROUGHPUT_TASKS = 12
THROUGHPUT_DURATION_S = 20.0
"""The motion's duration, s (``--duration``): its verification simulates it on the 1 ms grid,
about 5 s a task."""
GOAL_STEP_M = 0.002
"""The left goal's step between tasks, m (OCP parameters: no new kernels)."""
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
    from planner.sweep.results import ResultsWriter, task_row
    from planner.sweep.tasks import Task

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


SWEEP = """description = "Throughput benchmark: certified dual-arm-reach plans, the left goal shifted in small steps."
scenario = "dual-arm-reach"
task = "plan+verify"
time_limit_s = 300
set = ["duration={duration}"]
[list]
"goal.left.position" = [{goals}]
"""


def _sweep_file(folder: Path, name: str, first: int, count: int, duration_s: float) -> Path:
    """A sweep of ``count`` tasks whose left goals are steps ``first`` .. ``first + count - 1``."""
    goals = ", ".join(f"[{1.60 + GOAL_STEP_M * i:.3f}, 0.42, 0.90]" for i in range(first, first + count))
    path = folder / f"{name}.toml"
    path.write_text(SWEEP.format(duration=duration_s, goals=goals), encoding="utf-8")
    return path


def _cpu_s() -> tuple[float, float, int]:
    """CPU seconds so far of the sandboxes below this process, and of this process with the rest
    of its descendants (the client, the scheduler, the Dask workers); the number of sandboxes."""
    sandboxes = others = 0.0
    count = 0
    for process in [psutil.Process(), *psutil.Process().children(recursive=True)]:
        try:
            times, command = process.cpu_times(), " ".join(process.cmdline())
        except psutil.Error:
            continue
        if "planner.sweep.sandbox" in command:
            sandboxes, count = sandboxes + times.user + times.system, count + 1
        else:
            others += times.user + times.system
    return sandboxes, others, count


def _load() -> list[float]:
    return [round(x, 2) for x in os.getloadavg()]


def throughput_of(workers: int, folder: Path, duration_s: float) -> dict[str, Any]:
    """Start a local cluster of ``workers`` (the sweep's own settings), warm it with a sweep of one
    task per worker, then time the sweep of :data:`THROUGHPUT_TASKS` tasks on it."""
    from planner.sweep.backend import local_cluster
    from planner.sweep.run import run_sweep

    result: dict[str, Any] = {"loadavg_before": _load()}
    started = time.perf_counter()
    cluster = local_cluster(workers)
    try:
        result["cluster_start_s"] = time.perf_counter() - started
        address = cluster.scheduler_address
        started = time.perf_counter()
        run_sweep(_sweep_file(folder, f"warm-{workers}", -workers, workers, duration_s), folder / f"warm-{workers}",
                  workers=None, scheduler=address, resume=False)
        result["warm_up_s"] = time.perf_counter() - started
        warm = json.loads((folder / f"warm-{workers}" / "summary.json").read_text())
        sandbox_before, dask_before, _ = _cpu_s()
        out = folder / f"workers-{workers}"
        started = time.perf_counter()
        code = run_sweep(_sweep_file(folder, f"run-{workers}", 0, THROUGHPUT_TASKS, duration_s), out, workers=None,
                         scheduler=address, resume=False)
        wall = time.perf_counter() - started
        sandbox_after, dask_after, sandboxes = _cpu_s()
    finally:
        cluster.close()
    summary = json.loads((out / "summary.json").read_text())
    times = summary["times_s"]["task_time_s"]
    result.update({
        "wall_s": wall, "tasks_per_min": 60.0 * THROUGHPUT_TASKS / wall, "exit": code, "status": summary["status"],
        "task_time_p50_s": times["p50"], "task_cpu_s": (sandbox_after - sandbox_before) / THROUGHPUT_TASKS,
        "busy_fraction": times["total"] / (wall * workers), "dask_cpu_cores": (dask_after - dask_before) / wall,
        "sandboxes": sandboxes, "warm_up_task_time_p50_s": warm["times_s"]["task_time_s"]["p50"],
        "loadavg_after": _load()})
    return result


def throughput(duration_s: float = THROUGHPUT_DURATION_S) -> dict[str, Any]:
    """The throughput case with 1 and with 2 workers; speedup: the ratio of tasks per minute."""
    result: dict[str, Any] = {"tasks": THROUGHPUT_TASKS, "scenario": "dual-arm-reach", "task": "plan+verify",
                              "duration_s": duration_s}
    with tempfile.TemporaryDirectory() as folder:
        for workers in (1, 2):
            result[f"workers_{workers}"] = throughput_of(workers, Path(folder), duration_s)
    result["speedup"] = result["workers_2"]["tasks_per_min"] / result["workers_1"]["tasks_per_min"]
    result["target_speedup"] = TARGET_SPEEDUP
    return result


def run(tasks: int = OVERHEAD_TASKS, duration_s: float = THROUGHPUT_DURATION_S) -> dict[str, Any]:
    """Both cases: the overhead in a fresh process (its own peak memory), then the throughput."""
    return {"machine": machine(), "overhead": run_json("benchmarks.sweep", ["--case", "overhead", "--tasks",
                                                                             str(tasks)]),
            "throughput": throughput(duration_s), "machine_after": machine()}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.sweep", description=__doc__.splitlines()[0])
    parser.add_argument("--case", choices=("overhead", "throughput"), help="run only this case")
    parser.add_argument("--tasks", type=int, default=OVERHEAD_TASKS, help="no-op tasks of the overhead case")
    parser.add_argument("--duration", type=float, default=THROUGHPUT_DURATION_S,
                        help="motion duration of the throughput case's tasks, s")
    parser.add_argument("--json", action="store_true", help="print one JSON line")
    args = parser.parse_args(argv)
    if args.case == "overhead":
        result = overhead(args.tasks)
    elif args.case == "throughput":
        result = throughput(args.duration)
    else:
        result = run(args.tasks, args.duration)
    print(json.dumps(result) if args.json else json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
