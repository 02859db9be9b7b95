"""A run-folder writer SIGKILLed at random moments leaves the complete old folder or the complete new one.

Half the kills land at a random moment of the whole write, half in the last milliseconds:
a random delay after the writer says its staging folder is filled, when the swap and the
removal of the old tree happen.
"""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

from planner.output import MARKER, read_marker, remove_leftovers

FILES = 300
KILLS = 10
LATE_WINDOW_S = 0.015
"""Kills after the fill land this long at most after it, s (the swap and the removal take ~5 ms)."""
WRITER = """
import sys
from pathlib import Path
from planner.output import write_folder
out, generation, files = Path(sys.argv[1]), sys.argv[2], int(sys.argv[3])
def fill(staging):
    for i in range(files):
        (staging / f"f{i:04d}.txt").write_text(generation)
    print("filled", flush=True)
write_folder(out, "kill-test", fill, force=True)
"""


def write(out: Path, generation: str, kill_after_s: float | None = None, after_fill: bool = False) -> int:
    """Run the writer in a subprocess; SIGKILL it ``kill_after_s`` after its start (or after
    it has filled its staging folder); its exit status."""
    child = subprocess.Popen([sys.executable, "-c", WRITER, str(out), generation, str(FILES)],
                             stdout=subprocess.PIPE, text=True)
    if kill_after_s is None:
        child.communicate(timeout=60)
        return child.returncode
    if after_fill and child.stdout is not None:
        child.stdout.readline()
    time.sleep(kill_after_s)
    child.send_signal(signal.SIGKILL)
    child.communicate(timeout=60)
    return child.returncode


def generation_of(out: Path) -> str:
    """The one generation every file of ``out`` holds; fails unless the folder is complete."""
    marker = read_marker(out)
    assert marker is not None and marker["kind"] == "kill-test"
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted([MARKER] + [f"f{i:04d}.txt" for i in range(FILES)])
    contents = {(out / name).read_text() for name in names if name != MARKER}
    assert len(contents) == 1, f"a mixed folder: {sorted(contents)}"
    return contents.pop()


def test_a_killed_writer_leaves_the_old_or_the_new_folder(tmp_path: Path) -> None:
    out = tmp_path / "run"
    started = time.perf_counter()
    assert write(out, "g0") == 0
    duration_s = time.perf_counter() - started
    decoys = [tmp_path / ".run.user-notes", tmp_path / ".run.abcd1234",
              tmp_path / f".run.spacebed-file.{os.getpid()}.abcd1234"]
    for decoy in decoys:
        decoy.write_text("not a leftover of a run writer")
    rng = random.Random(7)
    current, outcomes = "g0", []
    for kill in range(1, KILLS + 1):
        late = kill % 2 == 0
        delay_s = rng.uniform(0.0, LATE_WINDOW_S if late else 1.2 * duration_s)
        returncode = write(out, f"g{kill}", kill_after_s=delay_s, after_fill=late)
        found = generation_of(out)
        assert found in (current, f"g{kill}"), f"kill {kill}: found {found}, expected {current} or g{kill}"
        outcomes.append((returncode, found == current))
        current = found
    leftovers = sorted(p.name for p in tmp_path.glob(".run.spacebed-run.*"))
    assert write(out, "final") == 0
    assert generation_of(out) == "final"
    assert not list(tmp_path.glob(".run.spacebed-run.*")), f"stale staging folders not removed: {leftovers}"
    assert all(decoy.read_text() == "not a leftover of a run writer" for decoy in decoys)
    assert remove_leftovers(out, "run") == []
    assert any(code == -signal.SIGKILL for code, _ in outcomes), f"no kill landed: {outcomes}"
