"""Independent simulations side by side: a background thread that runs them while the caller works on.

The compiled simulation kernels run without the GIL (:mod:`dynamics.simulate.compiled_loop`),
so a replay on the rig in a second thread takes a second core while the first computes
something else (the verification's exact collision distances, the next replay).  Each
simulation binds its own buffers and models' data; the kernels are loaded once per process
under a lock.  Results do not depend on the number of threads: each task is the same call.

``SPACEBED_THREADS`` (an integer from 1 to 64) sets the threads a verification uses; default: two where
this process may run on two or more CPUs, else one (everything then runs in the caller's
thread, in the order submitted).  A sweep's sandboxes set it to 1: their workers already
fill the cores.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from contextlib import contextmanager
from typing import ParamSpec, Protocol, TypeVar

from planner.errors import InputError

THREADS_ENV = "SPACEBED_THREADS"
"""Environment variable: the threads a verification's simulations use (≥ 1)."""

DEFAULT_THREADS = 2
"""Threads used where ``SPACEBED_THREADS`` is unset and the process may use that many CPUs."""

MAX_THREADS = 64
"""Most threads ``SPACEBED_THREADS`` may ask for (a verification has at most ten replays to share out)."""

P = ParamSpec("P")
T = TypeVar("T")


class Lanes(Protocol):
    """Where tasks are submitted: ``submit(fn, *args, **kwargs)`` returns a future of its value."""

    def submit(self, fn: Callable[P, T], /, *args: P.args, **kwargs: P.kwargs) -> Future[T]: ...


class _InCaller:
    """Runs each task at once in the caller's thread (one thread)."""

    def submit(self, fn: Callable[P, T], /, *args: P.args, **kwargs: P.kwargs) -> Future[T]:
        future: Future[T] = Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except BaseException as error:  # re-raised by result(), in the caller, like a thread's error
            future.set_exception(error)
        return future


def threads() -> int:
    """The threads a verification uses: ``SPACEBED_THREADS``, else min(2, the CPUs this process
    may run on); InputError for a value that is not an integer from 1 to MAX_THREADS."""
    given = os.environ.get(THREADS_ENV, "").strip()
    if not given:
        return min(DEFAULT_THREADS, len(os.sched_getaffinity(0)))
    try:
        count = int(given)
    except ValueError:
        count = 0
    if not 1 <= count <= MAX_THREADS:
        raise InputError(f"environment variable {THREADS_ENV} = {given[:80]!r}: allowed an integer from 1 to "
                         f"{MAX_THREADS} (the threads a verification's simulations use), or unset")
    return count


@contextmanager
def lanes() -> Iterator[Lanes]:
    """Background threads (``threads() - 1``, the caller being one more) to submit independent
    simulations to; on leaving, tasks not yet started are cancelled and running ones awaited."""
    count = threads()
    if count == 1:
        yield _InCaller()
        return
    pool = ThreadPoolExecutor(max_workers=count - 1, thread_name_prefix="spacebed-simulation")
    try:
        yield pool
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
