"""Every figure of a run folder at once: the six run figures, the 3-D snapshot and the replay page, drawn on
two processes (``SPACEBED_THREADS``, :func:`planner.lanes.threads`; one: in this process).

:func:`write_run_figures` reads the run folder once (bad input raises
:class:`~planner.errors.InputError` there, before anything is drawn), builds the 3-D scene once for the
snapshot and the page, and draws the eight outputs as jobs of :func:`in_processes`: a pool of
processes forked after matplotlib is imported, so that each starts at once with the
run in memory.  An error of a job is raised in the caller with its own type (an InputError stays one: the
project's exceptions pickle with their attributes) once every job that started has ended: nothing is
written after the call returned or raised.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_EXCEPTION, ProcessPoolExecutor, wait
from functools import partial
from multiprocessing import get_context
from pathlib import Path
from typing import Any, TypeVar

from planner.lanes import threads
from studies.run_plots import FIGURES
from studies.view import draw_snapshot, write_page
from studies.view.run import read_run
from studies.view.scene import build_scene

T = TypeVar("T")

_jobs: Sequence[Callable[[], Any]] = ()
"""The jobs of the running :func:`in_processes`, which its forked processes inherit (a closure cannot be
pickled to a process, an index can)."""


def _run(index: int) -> Any:
    """Job ``index`` of :data:`_jobs`, in a forked process."""
    return _jobs[index]()


def in_processes(jobs: Sequence[Callable[[], T]], processes: int) -> list[T]:
    """The results of ``jobs`` (callables without arguments), in order, computed by ``processes`` forked
    processes (one: in this process, in order).  The first job in order that raised raises again here, with
    its type, after every started job has ended (the others are not started, nor after an interrupt); a
    process that dies raises BrokenProcessPool."""
    global _jobs
    if processes == 1:
        return [job() for job in jobs]
    _jobs = jobs
    try:
        with ProcessPoolExecutor(processes, mp_context=get_context("fork")) as pool:
            futures = [pool.submit(_run, index) for index in range(len(jobs))]
            try:
                wait(futures, return_when=FIRST_EXCEPTION)
            finally:   # after an error or an interrupt, the jobs not started are not (the pool waits for the rest)
                for future in futures:
                    future.cancel()
        for future in futures:
            error = None if future.cancelled() else future.exception()
            if error is not None:
                raise error
        results: list[T] = [future.result() for future in futures]
        return results
    finally:
        _jobs = ()


def write_run_figures(run_dir: Path) -> list[Path]:
    """Write the six PNGs of :data:`studies.run_plots.FIGURES` and ``snapshot.png`` into ``run_dir/figures/``
    and ``run_dir/view.html``; return their paths in that order.  InputError for a bad run folder."""
    run = read_run(Path(run_dir))
    scene = build_scene(run)
    out_dir = run.path / "figures"
    out_dir.mkdir(parents=True, exist_ok=True)
    jobs: list[Callable[[], Path]] = [partial(plot, run.plan, run.verification, out_dir) for plot in FIGURES.values()]
    jobs += [partial(draw_snapshot, run, scene), partial(write_page, run, scene)]
    return in_processes(jobs, threads())
