"""What a Dask worker runs: a :class:`Job` in the worker thread's own sandbox.

This module is all a worker imports: it relays a job to its sandbox
(:mod:`planner.sweep.sandbox`) and the sandbox's pickled answer back, and never loads
the planner itself.  The task functions (:mod:`planner.sweep.work`) run in the
sandbox; what they return is a :class:`TaskResult`, or a :class:`Reference` (a plan and its
rig motor schedule, shared by the replays of a ``verify`` sweep).
"""

from __future__ import annotations

import atexit
import threading
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from planner.sweep.sandbox import Outcome, Sandbox

PLAN = "planner.sweep.work:plan_task"
REFERENCE = "planner.sweep.work:reference_task"
REPLAY = "planner.sweep.work:replay_task"

Cell = float | int | str
"""A value of a results column."""


@dataclass(frozen=True)
class TaskResult:
    """A task's answer: ``status`` (``ok``, ``infeasible``, ``failed``, ``error``), a one-line
    ``message``, its results by column, and the traceback of an error."""

    status: str
    message: str
    values: dict[str, Cell] = field(default_factory=dict)
    traceback: str = ""


@dataclass(frozen=True)
class Reference:
    """A verified plan's motor schedules, for its replays on drawn rigs.

    - result: the plan and verification as a TaskResult (solver, fidelity columns).
    - t: the 1 ms grid (K,) s; tau_plan, tau_rig: the planned and the rig's motor torques
      (K−1, n) N·m, held over each step; q0, v0: the start state (Pinocchio layout);
      q_space: the arm joints of the space replay (K, n) rad.
    """

    result: TaskResult
    t: np.ndarray
    tau_plan: np.ndarray
    tau_rig: np.ndarray
    q0: np.ndarray
    v0: np.ndarray
    q_space: np.ndarray


@dataclass(frozen=True)
class Job:
    """One call of a task function in a sandbox: ``key`` names it (``"task-17"``), ``target`` is
    ``"module:function"``, ``args`` its arguments, ``time_limit_s`` its limit in s."""

    key: str
    target: str
    args: tuple[Any, ...]
    time_limit_s: float


_local = threading.local()
_sandboxes: list[Sandbox] = []
_lock = threading.Lock()


def _sandbox() -> Sandbox:
    """This thread's sandbox, started on first use and closed when the process exits."""
    sandbox = getattr(_local, "sandbox", None)
    if sandbox is None:
        sandbox = _local.sandbox = Sandbox()
        with _lock:
            _sandboxes.append(sandbox)
    return sandbox


@atexit.register
def close_sandboxes() -> None:
    """Kill the sandboxes of this process (at exit, and when a local sweep ends)."""
    with _lock:
        for sandbox in _sandboxes:
            sandbox.close()


def prepare(module: str) -> Outcome:
    """Start this thread's sandbox and import ``module`` in it (a worker's first task then starts at once)."""
    return _sandbox().prepare(module)


def execute(job: Job, reference: Outcome | None = None) -> Outcome:
    """Run ``job`` in this thread's sandbox.  ``reference``: the outcome of the job whose value
    the task needs (appended to its arguments, still pickled); one that did not finish gives
    its own outcome, saying so."""
    if reference is not None and reference.status != "done":
        return Outcome(reference.status, b"", f"its reference plan: {reference.detail}", 0.0, 0)
    args = job.args if reference is None else (*job.args, reference.payload)
    return _sandbox().call(job.target, args, job.time_limit_s)
