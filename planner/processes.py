"""How many processes work at once on a run's independent jobs: ``SPACEBED_PROCESSES``.

Standard library only, so that every command checks it at start-up without importing
:mod:`planner.lanes` (which imports the process pools: 10-13 ms).
"""

from __future__ import annotations

import os

from planner.errors import InputError

__all__ = ["DEFAULT_PROCESSES", "MAX_PROCESSES", "PROCESSES_ENV", "process_count"]

PROCESSES_ENV = "SPACEBED_PROCESSES"
"""Environment variable: the processes working at once on independent jobs (≥ 1)."""

DEFAULT_PROCESSES = 2
"""Processes used where ``SPACEBED_PROCESSES`` is unset and this process may use that many CPUs."""

MAX_PROCESSES = 64
"""Most processes ``SPACEBED_PROCESSES`` may ask for."""


def process_count() -> int:
    """The processes working at once: ``SPACEBED_PROCESSES``, else min(2, the CPUs this process may
    run on); InputError for a value that is not an integer from 1 to MAX_PROCESSES."""
    given = os.environ.get(PROCESSES_ENV, "").strip()
    if not given:
        return min(DEFAULT_PROCESSES, len(os.sched_getaffinity(0)))
    try:
        count = int(given)
    except ValueError:
        count = 0
    if not 1 <= count <= MAX_PROCESSES:
        raise InputError(f"environment variable {PROCESSES_ENV} = {given[:80]!r}: allowed an integer from 1 to "
                         f"{MAX_PROCESSES} (the processes working at once on a run's replays and figures), or unset")
    return count
