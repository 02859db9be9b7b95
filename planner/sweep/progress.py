"""The sweep's progress line on stderr: done (and how many not ok), running, queued, ETA.

On a terminal the line is redrawn in place; otherwise (a log file, CI) a line is printed
at most every :data:`LOG_EVERY_S` seconds and at the end.  ``running`` is the number of
worker slots busy (the unfinished tasks, at most the cluster's threads); the ETA divides the
tasks left by the rate of this session's finished tasks.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO

LOG_EVERY_S = 10.0
"""Least interval between two progress lines when stderr is not a terminal, s."""

REDRAW_EVERY_S = 0.2
"""Least interval between two redraws on a terminal, s."""


def clock(seconds: float) -> str:
    """``h:mm:ss`` or ``m:ss``."""
    minutes, secs = divmod(int(round(seconds)), 60)
    hours, minutes = divmod(minutes, 60)
    return f"{hours}:{minutes:02d}:{secs:02d}" if hours else f"{minutes}:{secs:02d}"


class Progress:
    """Counts finished tasks and shows the line; ``done`` and ``not_ok`` start at what a resumed
    sweep already holds."""

    def __init__(self, total: int, done: int, not_ok: int, stream: TextIO | None = None) -> None:
        self.total, self.done, self.not_ok = total, done, not_ok
        self.slots = 0
        self._first_done = done
        self._stream = sys.stderr if stream is None else stream
        self._tty = bool(getattr(self._stream, "isatty", lambda: False)())
        self._started = time.monotonic()
        self._shown = -float("inf")
        self._shown_done = -1

    def line(self) -> str:
        """The progress line."""
        elapsed = time.monotonic() - self._started
        left = self.total - self.done
        running = min(self.slots, left)
        finished_here = self.done - self._first_done
        eta = clock(left * elapsed / finished_here) if finished_here and left else ("0:00" if not left else "?")
        return (f"sweep: {self.done}/{self.total} done ({self.not_ok} not ok), {running} running, "
                f"{left - running} queued, {clock(elapsed)} elapsed, ETA {eta}")

    def show(self, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self._shown < (REDRAW_EVERY_S if self._tty else LOG_EVERY_S):
            return
        self._shown, self._shown_done = now, self.done
        self._stream.write(("\r" + self.line() + "\x1b[K") if self._tty else self.line() + "\n")
        self._stream.flush()

    def task_done(self, status: str, slots: int) -> None:
        """Count a finished task of ``status``; ``slots``: the cluster's threads now."""
        self.done += 1
        self.not_ok += status != "ok"
        self.slots = slots
        self.show()

    def close(self) -> None:
        """The last line, unless already shown (and a newline on a terminal)."""
        if self._shown_done != self.done:
            self.show(force=True)
        if self._tty:
            self._stream.write("\n")
            self._stream.flush()
