"""``spacebed sweep SWEEP.toml --out DIR``: run a sweep's tasks, writing ``DIR`` as they finish.

``DIR`` holds ``sweep.json`` (the checked sweep, its digest and task count, written first),
``results.csv`` (a row per finished task, :mod:`planner.sweep.results`), ``errors.log`` (the
tracebacks of tasks that raised) and, at the end, ``summary.json``.  A new sweep needs a
``DIR`` that is missing or empty; ``--resume`` runs, in the same ``DIR``, only the tasks
without a row, and refuses a ``DIR`` whose sweep came from another SWEEP.toml (or whose file
or base scenario changed since).  Plots are drawn by the command
(``studies.sweep_plots.plot_sweep``), not here.
"""

from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path

from planner.errors import InputError
from planner.sweep.backend import Backend, Planned, check_arguments, open_backend
from planner.sweep.jobs import PLAN, REFERENCE, REPLAY, Job
from planner.sweep.progress import Progress
from planner.sweep.results import ResultsWriter, columns, read_rows, summarize, task_row, write_json
from planner.sweep.spec import SweepSpec, load_sweep
from planner.sweep.tasks import Task, expand

SWEEP_JSON, RESULTS_CSV, SUMMARY_JSON, ERRORS_LOG = "sweep.json", "results.csv", "summary.json", "errors.log"
EXIT_OK, EXIT_NOT_ALL_OK = 0, 1


def _check_out(out: Path, spec: SweepSpec, resume: bool) -> None:
    """``out`` is missing or empty for a new sweep, or holds this sweep to resume."""
    record = out / SWEEP_JSON
    if resume:
        if not record.is_file():
            raise InputError(f"--resume {out}: no {SWEEP_JSON} there, so no sweep to resume; run without --resume")
        try:
            digest = json.loads(record.read_text(encoding="utf-8")).get("digest")
        except (OSError, ValueError) as error:
            raise InputError(f"--resume {out}: {record} cannot be read: {error}") from error
        if digest != spec.digest:
            raise InputError(f"--resume {out}: its sweep came from another SWEEP.toml, or {spec.file} or its "
                             "scenario changed since; resume with the file that started it, or use a new --out")
        return
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise InputError(f"--out {out}: exists and is not an empty folder; give --resume to complete the sweep in "
                         "it, or another --out")


def _create_out(out: Path, spec: SweepSpec) -> None:
    """Create ``out`` and its ``sweep.json``."""
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise InputError(f"--out {out}: cannot be created: {error}") from error
    write_json(out / SWEEP_JSON, {"digest": spec.digest, "tasks": spec.n_tasks, "sweep": spec.to_dict()})


def _key(spec: SweepSpec, name: str) -> str:
    """A cluster-wide job key: the sweep's digest keeps two sweeps on one cluster apart."""
    return f"sweep-{spec.digest[:12]}-{name}"


def plan_jobs(spec: SweepSpec, tasks: list[Task]) -> tuple[dict[str, Job], Planned]:
    """The jobs of ``tasks``: one per task, and for a ``verify`` sweep one reference per distinct
    set of overrides."""
    references: dict[str, Job] = {}
    planned: list[tuple[Job, str | None]] = []
    limit = spec.time_limit_s
    for task in tasks:
        key = _key(spec, f"task-{task.index}")
        if spec.task == "verify":
            digest = hashlib.sha256("\n".join(task.overrides).encode()).hexdigest()[:16]
            needs = _key(spec, f"reference-{digest}")
            references.setdefault(needs, Job(needs, REFERENCE, (spec.scenario, task.overrides), limit))
            planned.append((Job(key, REPLAY, (spec.scenario, task.overrides, task.truth), limit), needs))
        else:
            planned.append((Job(key, PLAN, (spec.scenario, task.overrides, spec.task == "plan+verify", task.truth),
                                limit), None))
    return references, planned


def _run(backend: Backend, spec: SweepSpec, out: Path, tasks: list[Task], progress: Progress) -> None:
    references, planned = plan_jobs(spec, tasks)
    by_key = {job.key: task for (job, _), task in zip(planned, tasks)}
    writer = ResultsWriter(out / RESULTS_CSV, columns(spec))
    try:
        with (out / ERRORS_LOG).open("a", encoding="utf-8") as log:
            for key, outcome in backend.run(references, planned):
                task = by_key.pop(key)
                row, trace = task_row(task, outcome)
                writer.write(row)
                if trace:
                    log.write(f"task {task.index} ({row['status']}): {row['message']}\n{trace}\n")
                    log.flush()
                progress.task_done(str(row["status"]), backend.slots)
    finally:
        writer.close()


def run_sweep(path: Path, out: Path, workers: int | None, scheduler: str | None, resume: bool) -> int:
    """Run the sweep ``path`` into ``out``: 0 when every task's row says ok, 1 when some did not.

    ``workers``: processes of the local cluster (None: one per CPU core; 0: Dask's synchronous
    scheduler in this process); ``scheduler``: the address of a running cluster's scheduler
    instead.  Raises ScenarioError for a bad SWEEP.toml, InputError for bad arguments.
    """
    check_arguments(workers, scheduler)
    spec = load_sweep(path)
    out = Path(out)
    _check_out(out, spec, resume)
    names = columns(spec)
    tasks = expand(spec)
    rows = read_rows(out / RESULTS_CSV, names)
    done = {int(row["task"]) for row in rows}
    pending = [task for task in tasks if task.index not in done]
    progress = Progress(len(tasks), len(done), sum(row["status"] != "ok" for row in rows))
    started = time.monotonic()
    slots = 0
    if pending:
        backend = open_backend(workers, scheduler)
        try:
            if not resume:
                _create_out(out, spec)
            slots = backend.slots
            _run(backend, spec, out, pending, progress)
        finally:
            backend.close()
            progress.close()
    rows = read_rows(out / RESULTS_CSV, names)
    run = {"wall_time_s": time.monotonic() - started, "tasks_run": len(pending), "worker_slots": slots,
           "scheduler": scheduler or ("synchronous" if workers == 0 else "local")}
    write_json(out / SUMMARY_JSON, summarize(rows, spec, names, run))
    complete = {int(row["task"]) for row in rows} == {task.index for task in tasks}
    return EXIT_OK if complete and all(row["status"] == "ok" for row in rows) else EXIT_NOT_ALL_OK
