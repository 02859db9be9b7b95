"""Task functions for the sandbox tests of ``test_sweep.py``: importable in a sandbox's child
(the tests folder is on its path) and light, so that each fresh child starts fast."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path


def sleep_for(seconds: float) -> float:
    """Sleep, then answer the time slept (s)."""
    time.sleep(seconds)
    return seconds


def crash_first_time(marker: str) -> str:
    """Die by SIGKILL the first time (while the file ``marker`` is missing); then answer "ran"."""
    if not Path(marker).exists():
        Path(marker).write_text("crashed once")
        os.kill(os.getpid(), signal.SIGKILL)
    return "ran"


def always_crash() -> None:
    """Exit with code 7 at once."""
    os._exit(7)
