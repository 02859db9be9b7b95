"""A child process that runs one task at a time, so that a task can be timed out and can crash.

A solver or a compiled kernel cannot be interrupted from Python, and a crash in C code takes
its process down; so every sweep task runs in a :class:`Sandbox`: a child interpreter
(``python -m planner.sweep.sandbox``) that imports the task's module once and then runs
task after task.  A task past its time limit is killed with its whole process group (a
compiler it started included) and the next task gets a fresh child.  A child that dies
while running a task is replaced and the task tried once more (:data:`CRASH_RETRIES`);
dying again, the task is reported as crashed.  The child exits on its own when its parent
goes (end of input, or the parent's process id changing).  Its BLAS and OpenMP thread pools
have one thread (:data:`THREAD_LIMITS`), whatever the worker's environment says.

Protocol on the child's stdin and stdout: each message is an 8-byte big-endian length and a
pickle.  Requests ``("import", module, ())`` and ``("call", "module:function", args)``; reply
``("done", pickle of the value)`` or ``("raised", traceback text)``.  The child's own prints go to its
stderr.  The parent never unpickles a value (:attr:`Outcome.payload`): a Dask worker relays
it untouched, and needs none of the task's modules.
"""

from __future__ import annotations

import importlib
import os
import pickle
import select
import signal
import struct
import subprocess
import sys
import threading
import time
import traceback
from dataclasses import dataclass, replace
from typing import Any

from planner.processes import PROCESSES_ENV

CRASH_RETRIES = 1
"""A task whose child died is run again this many times in a fresh child."""

PARENT_POLL_S = 1.0
"""How often a child checks that its parent is alive, s."""

THREAD_LIMITS = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", PROCESSES_ENV: "1"}
"""The child's environment: BLAS and OpenMP pools of one thread and verifications in one process
(:mod:`planner.lanes`), as every worker thread of a sweep has its own child (pools of one thread
per core in each would oversubscribe the cores)."""

HEADER = struct.Struct(">Q")


@dataclass(frozen=True)
class Outcome:
    """What running a task in a sandbox gave.

    - status: ``"done"`` (``payload`` is the pickled value), ``"raised"`` (the task raised:
      ``detail`` is the traceback), ``"timeout"`` or ``"crashed"`` (``detail`` says how).
    - elapsed_s: wall time of the task in its child, s (the child's start-up excluded).
    - attempts: children the task ran in (2 after a crash and its retry).
    """

    status: str
    payload: bytes
    detail: str
    elapsed_s: float
    attempts: int

    def value(self) -> Any:
        """The task's value (unpickled here, where its modules may be imported)."""
        return pickle.loads(self.payload)


def _write(fd: int, message: object) -> None:
    data = pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL)
    view = memoryview(HEADER.pack(len(data)) + data)
    while view:
        view = view[os.write(fd, view):]


def _read_exact(fd: int, size: int) -> bytes | None:
    """``size`` bytes from ``fd``; None at end of file."""
    chunks, left = [], size
    while left:
        chunk = os.read(fd, min(left, 1 << 20))
        if not chunk:
            return None
        chunks.append(chunk)
        left -= len(chunk)
    return b"".join(chunks)


def _read(fd: int) -> Any:
    """One message from ``fd``; None at end of file."""
    header = _read_exact(fd, HEADER.size)
    if header is None:
        return None
    body = _read_exact(fd, HEADER.unpack(header)[0])
    return None if body is None else pickle.loads(body)


def _wait_readable(fd: int, timeout_s: float) -> bool:
    """True once ``fd`` has data (or end of file) within ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while True:
        left = deadline - time.monotonic()
        if left <= 0.0:
            return False
        try:
            ready, _, _ = select.select([fd], [], [], left)
        except InterruptedError:
            continue
        if ready:
            return True


class Sandbox:
    """The parent's side: starts the child on first use, replaces it after a timeout or a crash."""

    def __init__(self) -> None:
        self._process: subprocess.Popen[bytes] | None = None
        self._imported: set[str] = set()

    def _start(self) -> subprocess.Popen[bytes]:
        if self._process is None:
            env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p), **THREAD_LIMITS)
            self._process = subprocess.Popen([sys.executable, "-m", "planner.sweep.sandbox"], stdin=subprocess.PIPE,
                                             stdout=subprocess.PIPE, env=env, start_new_session=True)
            self._imported = set()
        return self._process

    def close(self) -> None:
        """Kill the child (and what it started), if any."""
        process, self._process = self._process, None
        if process is None:
            return
        try:
            os.killpg(process.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        process.wait()
        for stream in (process.stdin, process.stdout):
            if stream is not None:
                stream.close()

    def _request(self, kind: str, target: str, args: tuple[Any, ...], timeout_s: float | None) -> tuple[str, object]:
        """Send one request and wait for its reply: ("done"|"raised", content), ("timeout", ""), ("crashed", how)."""
        process = self._start()
        if process.stdin is None or process.stdout is None:
            raise RuntimeError("sandbox child started without pipes")
        try:
            _write(process.stdin.fileno(), (kind, target, args))
        except BrokenPipeError:
            reply = None
        else:
            if timeout_s is not None and not _wait_readable(process.stdout.fileno(), timeout_s):
                self.close()
                return "timeout", ""
            reply = _read(process.stdout.fileno())
        if reply is None:
            code = process.wait()
            self.close()
            how = f"killed by signal {-code}" if code < 0 else f"exited with code {code}"
            return "crashed", f"the task's process {how}"
        status, content = reply
        return str(status), content

    def prepare(self, module: str) -> Outcome:
        """Import ``module`` in the child (starting it if needed), outside any time limit."""
        if module not in self._imported:
            status, content = self._request("import", module, (), None)
            if status != "done":
                return Outcome("raised" if status == "raised" else "crashed", b"", f"cannot import {module}: {content}",
                               0.0, 1)
            self._imported.add(module)
        return Outcome("done", b"", "", 0.0, 1)

    def call(self, target: str, args: tuple[Any, ...], time_limit_s: float) -> Outcome:
        """Run ``target`` (``"module:function"``) on ``args`` within ``time_limit_s`` (s).  The
        module is imported first, outside the limit; a crash is retried :data:`CRASH_RETRIES` times."""
        for attempt in range(1, CRASH_RETRIES + 2):
            prepared = self.prepare(target.partition(":")[0])
            if prepared.status != "done":
                return replace(prepared, attempts=attempt)
            started = time.monotonic()
            status, content = self._request("call", target, args, time_limit_s)
            elapsed = time.monotonic() - started
            if status == "timeout":
                return Outcome("timeout", b"", f"over the time limit of {time_limit_s:g} s", elapsed, attempt)
            if status != "crashed" or attempt > CRASH_RETRIES:
                payload = content if isinstance(content, bytes) else b""
                detail = "" if isinstance(content, bytes) else str(content)
                return Outcome(status, payload, detail, elapsed, attempt)
        raise RuntimeError("unreachable: the loop returns on its last attempt")


def _run(kind: str, target: str, args: tuple[Any, ...]) -> object:
    """What a request asks of the child: import a module, or call a function."""
    if kind == "import":
        importlib.import_module(target)
        return None
    module, _, name = target.partition(":")
    return getattr(importlib.import_module(module), name)(*args)


def _watch_parent(parent: int) -> None:
    while True:
        time.sleep(PARENT_POLL_S)
        if os.getppid() != parent:
            os._exit(1)


def child_main() -> None:
    """The child's loop: read a request, run it, reply; exit at end of input."""
    requests, replies = sys.stdin.fileno(), os.dup(sys.stdout.fileno())
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())
    threading.Thread(target=_watch_parent, args=(os.getppid(),), daemon=True).start()
    while True:
        request = _read(requests)
        if request is None:
            return
        kind, target, args = request
        try:
            value = _run(kind, target, args)
            reply: tuple[str, object] = ("done", pickle.dumps(value, protocol=pickle.HIGHEST_PROTOCOL))
        except Exception:
            reply = ("raised", traceback.format_exc())
        _write(replies, reply)


if __name__ == "__main__":
    child_main()
