"""Functions ``test_sweep.py`` runs elsewhere, in a sandbox's child or a Dask worker: importable
there (the tests folder is on their path) and light, so that each fresh child starts fast."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path
from typing import Any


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


def config_of(keys: list[str]) -> dict[str, Any]:
    """This process's Dask settings of ``keys``."""
    import dask

    return {key: dask.config.get(key) for key in keys}
