"""What the sweep tests share: the sweep files they write and how they read a finished sweep's
rows; and functions ``test_sweep_cluster.py`` runs elsewhere, in a sandbox's child or a Dask
worker: importable there (the tests folder is on their path) and light, so that each fresh child
starts fast."""

from __future__ import annotations

import csv
import os
import signal
import time
from pathlib import Path
from typing import Any

TWO_LINK = 'scenario = "two-link-point-to-point"\n'
GOALS = '[list]\n"goal.arm.joints" = [[-0.32, 0.78], [-0.2, 0.6]]\n'

VERIFY = (TWO_LINK + 'description = "one plan replayed on three drawn rigs"\ntask = "verify"\nseed = 3\ncount = 3\n'
          '[rig_truth]\ndeclared = true\nnatural_frequency_hz = { relative = [-0.1, 0.1] }\n')

TIMING = ("build_time_s", "solve_time_s", "verify_time_s", "task_time_s")


def write_sweep(folder: Path, text: str, name: str = "sweep.toml") -> Path:
    """The sweep file ``folder/name`` holding ``text``."""
    path = folder / name
    path.write_text(text, encoding="utf-8")
    return path


def rows_by_task(out: Path) -> dict[str, dict[str, str]]:
    """The rows of a finished sweep by task, without the timing columns."""
    with (out / "results.csv").open(newline="") as handle:
        return {row["task"]: {k: v for k, v in row.items() if k not in TIMING} for row in csv.DictReader(handle)}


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
