"""See the test: a 3-D replay of a run, in the browser and as a still.

:func:`write_view` writes ``RUN/view.html``: one self-contained page (no network request) that
replays the ground simulation of the robot with its suspension arms and wires, drawn as the
collision model's shapes (the capsules and boxes the collision limits measure; the wires coloured
by tension about the nominal), the space simulation as a translucent twin beside it, a time slider,
play/pause and speed, the time, the tightest limit of ``report.json``, and per collision family the
closest pair now and the report's worst.  :func:`snapshot` writes ``RUN/figures/snapshot.png``: the
same solids at the start, the middle and the end.
Both read a planning run or a retime output folder (``plan.npz``, ``verification.npz``,
``report.json``); bad input raises :class:`planner.errors.InputError`.  :func:`write_page` and
:func:`draw_snapshot` do the same from a run folder already read and its scene built.
Command line: ``python -m studies.view RUN_DIR [--out FILE.html]``.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from planner.errors import InputError
from studies.view.page import payload, render_page
from studies.view.run import RunFolder, read_run
from studies.view.scene import MAX_FRAMES, Scene, build_scene
from studies.view.still import draw_snapshot, snapshot

__all__ = ["draw_snapshot", "snapshot", "write_page", "write_view"]

VIEW_NAME = "view.html"


def _write_atomically(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same folder, then rename."""
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(handle, "w", encoding="utf-8") as stream:
            stream.write(text)
        os.chmod(temporary, 0o644)
        os.replace(temporary, path)
    except BaseException:
        os.unlink(temporary)
        raise


def write_view(run_dir: Path, out: Path | None = None, max_frames: int = MAX_FRAMES) -> Path:
    """Write the replay page of ``run_dir`` to ``out`` (default ``run_dir/view.html``); return its path.

    ``max_frames`` caps the samples kept (a longer run is subsampled evenly).  InputError for a bad run
    folder or an ``out`` that cannot be written."""
    run = read_run(Path(run_dir))
    return write_page(run, build_scene(run, max_frames), out)


def write_page(run: RunFolder, scene: Scene, out: Path | None = None) -> Path:
    """Write the replay page of ``scene`` (built from ``run``) to ``out`` (default ``run.path/view.html``);
    return its path.  InputError for an ``out`` that cannot be written."""
    path = run.path / VIEW_NAME if out is None else Path(out)
    page = render_page(payload(run, scene))
    try:
        _write_atomically(path, page)
    except OSError as error:
        raise InputError(f"{path}: the page cannot be written there ({error.strerror or error}); give a file in "
                         f"a writable folder") from error
    return path
