"""Where the jobs run: a Dask cluster (a local one of processes, or one at an address), or
Dask's synchronous scheduler in this process.

Every backend runs the same :func:`planner.sweep.jobs.execute` on the same jobs, so a sweep's
results do not depend on where it ran.  A job may name a reference job whose outcome it
needs (a ``verify`` sweep's plan); a reference runs once, before its first dependent, and is
dropped when its last dependent is done.  :meth:`Backend.run` yields each task's outcome as
it finishes.

- :class:`DaskCluster`: ``LocalCluster`` of ``workers`` processes of one thread each (on
  127.0.0.1, no dashboard, Dask's own periodic work made rare: :data:`LOCAL_CONFIG`), or the
  scheduler at ``address``.  Each worker present starts its sandbox and imports the task
  module at once.  On a local cluster the first job (and its
  reference) meanwhile runs in this process, so that the kernels it compiles are in the cache
  (``~/.cache/spacebed``) before the workers' tasks need them.  A worker that dies while
  running a job has its job retried once on another worker (Dask's ``allowed-failures`` = 1 on a
  local cluster; a cluster at an address keeps its scheduler's setting); dying again, the task is
  recorded as crashed.
- :class:`Synchronous`: ``dask.compute(..., scheduler="synchronous")``, one job at a time in
  this process (``--workers 0``: for debugging, and for comparing with a cluster).
"""

from __future__ import annotations

import logging
import time
from collections import Counter
from collections.abc import Iterator, Sequence
from typing import Any

import dask
from distributed import Client, Future, LocalCluster, as_completed
from distributed.scheduler import KilledWorker

from planner.errors import InputError
from planner.sweep.jobs import Job, close_sandboxes, execute, prepare
from planner.sweep.sandbox import Outcome

SLOTS_EVERY_S = 5.0
"""How long the cluster's thread count is taken as known before it is asked again, s."""

WORKERS_PER_CORE = 4
"""Most local worker processes per CPU core (each a Dask worker and its sandbox; the solvers are
single-threaded, so more than one per core only share it)."""

CONNECT_TIMEOUT_S = 20
"""How long to wait for the scheduler at an address, s."""

LOCAL_CONFIG = {
    "distributed.scheduler.allowed-failures": 1,
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.worker.memory.monitor-interval": "1s",
}
"""Dask settings of a local cluster: a job whose worker died is run once more; and Dask's own
periodic work made rare (by default its worker profiler samples every 10 ms, its event loops
tick every 20 ms, its system and memory monitors run every 0.5 s and 0.1 s; a sweep's workers
only wait on their sandboxes).  Measured on two cores, a cluster of two workers with its
scheduler and client: 0.14 to 0.19 cores with Dask's defaults while tasks ran, 0.02 to 0.05
with these, which the tasks get back."""

Planned = Sequence[tuple[Job, str | None]]
"""Jobs in submission order, each with the key of the reference job it needs (or None)."""


def _killed(error: BaseException) -> Outcome:
    if isinstance(error, KilledWorker):
        return Outcome("crashed", b"", "its worker died twice (Dask allowed-failures)", 0.0, 2)
    return Outcome("crashed", b"", f"the cluster lost it: {type(error).__name__}: {error}", 0.0, 1)


def local_cluster(workers: int | None) -> LocalCluster:
    """A ``LocalCluster`` of ``workers`` processes (None: one per CPU core) of one thread each, on
    127.0.0.1, without a dashboard, with :data:`LOCAL_CONFIG`."""
    with dask.config.set(LOCAL_CONFIG):
        return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                            dashboard_address=None, silence_logs=logging.ERROR)


class DaskCluster:
    """A local cluster of ``workers`` processes, or the cluster whose scheduler is at ``address``."""

    def __init__(self, workers: int | None = None, address: str | None = None) -> None:
        self.local = address is None
        self._cluster: LocalCluster | None = None
        self._slots, self._slots_at = 0, -float("inf")
        if address is None:
            self._cluster = local_cluster(workers)
            self.client = Client(self._cluster)
        else:
            try:
                self.client = Client(address, timeout=CONNECT_TIMEOUT_S)
            except (OSError, TimeoutError, ValueError) as error:
                raise InputError(f"--scheduler {address}: cannot reach a Dask scheduler there: {error}") from error

    @property
    def slots(self) -> int:
        """Threads of the cluster's workers (asked of the scheduler at most every :data:`SLOTS_EVERY_S`)."""
        if time.monotonic() - self._slots_at > SLOTS_EVERY_S:
            self._slots, self._slots_at = sum(self.client.nthreads().values()), time.monotonic()
        return self._slots

    def run(self, references: dict[str, Job], planned: Planned) -> Iterator[tuple[str, Outcome]]:
        """Run the jobs; yield (job key, outcome) of each as it finishes (references are not yielded)."""
        known: dict[str, Any] = {}
        rest = list(planned)
        if not rest:
            return
        module = rest[0][0].target.partition(":")[0]
        started = [self.client.submit(prepare, module, workers=[worker], allow_other_workers=False, pure=False,
                                      key=f"{rest[0][0].key}-prepare-{worker}") for worker in self.client.nthreads()]
        if self.local:
            job, needs = rest.pop(0)
            reference = execute(references[needs]) if needs is not None else None
            if needs is not None:
                known[needs] = self.client.scatter(reference)
            yield job.key, execute(job, reference)
        users = Counter(needs for _, needs in rest if needs is not None)
        futures: list[Future] = []
        for job, needs in rest:
            if needs is not None and needs not in known:
                known[needs] = self.client.submit(execute, references[needs], key=references[needs].key, pure=False)
            futures.append(self.client.submit(execute, job, known[needs] if needs is not None else None,
                                              key=job.key, pure=False))
        needed_by = {job.key: needs for job, needs in rest}
        finished = as_completed(futures, with_results=True, raise_errors=False)
        del rest, futures
        for future, result in finished:
            key = str(future.key)
            future.release()
            needs = needed_by.pop(key)
            if needs is not None:
                users[needs] -= 1
                if not users[needs]:
                    del known[needs]
            yield key, result if isinstance(result, Outcome) else _killed(result)
        del started

    def close(self) -> None:
        self.client.close()
        if self._cluster is not None:
            self._cluster.close()
        close_sandboxes()


class Synchronous:
    """Dask's synchronous scheduler in this process, one job at a time."""

    slots = 1
    local = True

    def run(self, references: dict[str, Job], planned: Planned) -> Iterator[tuple[str, Outcome]]:
        users = Counter(needs for _, needs in planned if needs is not None)
        known: dict[str, Outcome] = {}
        for job, needs in planned:
            if needs is not None and needs not in known:
                known[needs] = dask.compute(dask.delayed(execute, pure=False)(references[needs]),
                                            scheduler="synchronous")[0]
            reference = known[needs] if needs is not None else None
            yield job.key, dask.compute(dask.delayed(execute, pure=False)(job, reference), scheduler="synchronous")[0]
            if needs is not None:
                users[needs] -= 1
                if not users[needs]:
                    del known[needs]

    def close(self) -> None:
        close_sandboxes()


Backend = DaskCluster | Synchronous


def check_arguments(workers: int | None, scheduler: str | None) -> None:
    """InputError for ``--workers`` and ``--scheduler`` together, workers outside 0 to
    :data:`WORKERS_PER_CORE` per core, or an empty address."""
    if scheduler is not None and workers is not None:
        raise InputError(f"--workers {workers} with --scheduler {scheduler}: the cluster's own workers run the "
                         "tasks; give one of them")
    most = WORKERS_PER_CORE * (dask.system.CPU_COUNT or 1)
    if workers is not None and not 0 <= workers <= most:
        raise InputError(f"--workers {workers}: allowed 0 (this process, Dask's synchronous scheduler) to {most} "
                         f"({WORKERS_PER_CORE} local worker processes per CPU core)")
    if scheduler is not None and not scheduler.strip():
        raise InputError("--scheduler '': an empty address; give the scheduler's, e.g. tcp://10.0.0.5:8786")


def open_backend(workers: int | None, scheduler: str | None) -> Backend:
    """``--workers 0``: synchronous; ``--scheduler ADDRESS``: that cluster; else a local cluster of
    ``workers`` processes (default: one per CPU core)."""
    check_arguments(workers, scheduler)
    if workers == 0:
        return Synchronous()
    return DaskCluster(workers=workers, address=scheduler)
