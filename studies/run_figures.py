"""Every figure of a run folder at once: the six run figures, the 3-D snapshot and the replay page, drawn by
forked processes (:func:`planner.lanes.in_processes`: two, or ``SPACEBED_PROCESSES``; one: in this process).

:func:`write_run_figures` reads the run folder once (bad input raises
:class:`~planner.errors.InputError` there, before anything is drawn), builds the 3-D scene once for the
snapshot and the page, and draws the eight outputs as jobs of :func:`~planner.lanes.in_processes`:
processes forked after matplotlib is imported, so that each starts at once with the
run in memory.  An error of a job is raised in the caller with its own type (an InputError stays one: the
project's exceptions pickle with their attributes) once every job that started has ended: nothing is
written after the call returned or raised.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from pathlib import Path

from planner.lanes import in_processes
from studies.run_plots import FIGURES
from studies.view import draw_snapshot, write_page
from studies.view.run import read_run
from studies.view.scene import build_scene


def write_run_figures(run_dir: Path) -> list[Path]:
    """Write the six PNGs of :data:`studies.run_plots.FIGURES` and ``snapshot.png`` into ``run_dir/figures/``
    and ``run_dir/view.html``; return their paths in that order.  InputError for a bad run folder."""
    run = read_run(Path(run_dir))
    scene = build_scene(run)
    out_dir = run.path / "figures"
    out_dir.mkdir(parents=True, exist_ok=True)
    jobs: list[Callable[[], Path]] = [partial(plot, run.plan, run.verification, out_dir) for plot in FIGURES.values()]
    jobs += [partial(draw_snapshot, run, scene), partial(write_page, run, scene)]
    return in_processes(jobs)
