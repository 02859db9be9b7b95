"""Independent jobs on a second core: forked processes that run them while the caller works on.

A job is a callable without arguments (a closure over the caller's data: a replay on the rig, a
figure).  The jobs run in processes forked once they are known, so each child starts at once
with the models, kernels and data in memory and only the job's value travels back (pickled:
keep it small).  Threads would not do: the collision distances and the replays' Python between
kernel calls hold the GIL, and two threads took as long as one.  Values do not depend on where
a job ran: each is the same call.  A forked process ignores Ctrl-C (the caller stops it) and is
killed when the caller dies, so none outlives a command (interrupted twice, terminated, killed);
an error comes back with its type and message, its traceback as the cause.

``SPACEBED_PROCESSES`` (an integer from 1 to 64) sets the processes working at once, the caller
included; default: two where this process may run on two or more CPUs, else one (the jobs then
run in the caller, in order, when submitted).  A sweep's sandboxes set it to 1: their workers
already fill the cores.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import pickle
import signal
import threading
import traceback
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_EXCEPTION, Future, ProcessPoolExecutor, wait
from contextlib import contextmanager
from multiprocessing import get_context
from multiprocessing.connection import Connection
from multiprocessing.connection import wait as connection_wait
from typing import Any, TypeVar

from planner.processes import process_count

T = TypeVar("T")

_jobs: Sequence[Callable[[], Any]] = ()
"""The jobs of the running :func:`forked`, which its forked processes inherit (a closure cannot be
pickled to a process, an index can)."""


def _done(job: Callable[[], T]) -> Future[T]:
    """The future of ``job`` run now, here (its error kept for ``result()``, as a process's is)."""
    future: Future[T] = Future()
    try:
        future.set_result(job())
    except Exception as error:
        future.set_exception(error)
    return future


@contextmanager
def forked(jobs: Sequence[Callable[[], T]], processes: int | None = None) -> Iterator[list[Future[T]]]:
    """The futures of ``jobs``, in order, run by ``processes - 1`` forked processes (default
    :func:`process_count`; one: run here, in order, before the body) while the body of the ``with``
    runs.  On leaving, jobs not started are cancelled and the started ones awaited, so nothing a
    job writes comes after; a process that dies gives BrokenProcessPool from ``result()``."""
    global _jobs
    count = process_count() if processes is None else processes
    if count == 1 or not jobs:
        yield [_done(job) for job in jobs]
        return
    if _jobs:
        raise RuntimeError("planner.lanes.forked: already running jobs in this process")
    _jobs = jobs
    pool = ProcessPoolExecutor(min(count - 1, len(jobs)), mp_context=get_context("fork"), initializer=_child_of,
                               initargs=(os.getpid(),))
    futures: list[Future[T]] = []
    try:
        futures = [pool.submit(_run, index) for index in range(len(jobs))]
        yield futures
    finally:   # after an error or an interrupt, the jobs not started are not; the running ones are awaited
        with _interrupts_held():
            for future in futures:
                future.cancel()
            pool.shutdown(wait=True)
            _jobs = ()


@contextmanager
def _interrupts_held() -> Iterator[None]:
    """Ctrl-C held back while processes are stopped and awaited (a second Ctrl-C there left them
    waiting for work forever), and raised after; in the main thread only (where signals are handled)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda number, _frame: caught.append(number))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if caught:
        raise KeyboardInterrupt


_PR_SET_PDEATHSIG = 1
"""``prctl`` option: the signal a process gets when the thread that forked it dies."""


class RemoteTraceback(Exception):
    """The traceback text of an error raised in a forked process (the ``__cause__`` it is raised from)."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ""


def _child_of(parent: int) -> None:
    """In a forked process: Ctrl-C is the caller's to handle (it stops the jobs: no traceback here), and
    the process is killed when the caller dies (Linux ``PR_SET_PDEATHSIG``), so nothing outlives it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)   # not the caller's handler: terminated, a process just ends
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
    if os.getppid() != parent:   # the caller died before the prctl
        os._exit(1)


def _portable(error: Exception) -> Exception:
    """``error`` if it survives pickling both ways, else a RuntimeError naming its type and message."""
    try:
        pickle.loads(pickle.dumps(error))
        return error
    except Exception:
        return RuntimeError(f"{type(error).__name__}: {error}")


def _run(index: int) -> Any:
    """Job ``index`` of :data:`_jobs`, in a forked process."""
    try:
        return _jobs[index]()
    except Exception as error:
        portable = _portable(error)
        if portable is error:
            raise
        text = traceback.format_exc()
    # raised outside the handler: an implicit __context__ (the unpicklable error) would travel too
    # where exceptions pickle their chains (tblib, which Dask installs), and break the pool
    raise portable from RemoteTraceback(text)


def _stop(_signal: int, _frame: object) -> None:
    raise KeyboardInterrupt


def _serve(prepare: Callable[[], None], connection: Connection, callers: Connection, parent: int) -> None:
    """The process of :func:`ahead`: ``prepare``, then each ``(fn, args)`` received, answered with
    ``(ok, value or error, traceback text)`` (an error of ``prepare``: to every call), until the caller
    sends None, closes the pipe or stops the job (SIGUSR1).  ``callers``: the caller's end, inherited
    by the fork, closed here (else the pipe never ends)."""
    callers.close()
    _child_of(parent)
    signal.signal(signal.SIGUSR1, _stop)
    try:
        try:
            prepare()
            failed: tuple[bool, Any, str] | None = None
        except Exception as error:   # raised by each call instead
            failed = (False, _portable(error), traceback.format_exc())
        while (message := connection.recv()) is not None:
            fn, args = message
            try:
                answer = (True, fn(*args), "") if failed is None else failed
            except Exception as error:
                answer = (False, _portable(error), traceback.format_exc())
            try:
                connection.send(answer)
            except (pickle.PicklingError, TypeError, AttributeError) as error:   # a value that does not pickle
                connection.send((False, RuntimeError(f"{fn.__name__} gave a value that does not pickle: {error}"),
                                 ""))
    except (EOFError, OSError, KeyboardInterrupt):   # the caller is gone or stopped the job
        return


@contextmanager
def ahead(prepare: Callable[[], None]) -> Iterator[Callable[..., Any]]:
    """A process forked now that runs ``prepare`` (imports, say) on another core while the caller works
    on, and later runs what the caller hands it: yields ``call(fn, *args)``, which runs ``fn(*args)``
    there and returns its value or raises its error (``fn`` and its arguments and value pickled: a
    module-level function, paths).  An interrupt of the caller during a call stops the call there
    and waits for it (what it started ends first: nothing is written after); a process that dies
    gives a RuntimeError.  With one process (:func:`process_count`) ``call`` runs here, after ``prepare``.
    On leaving, the process ends."""
    if process_count() == 1:
        prepare()
        yield lambda fn, *args: fn(*args)
        return
    context = get_context("fork")
    mine, theirs = context.Pipe()
    process = context.Process(target=_serve, args=(prepare, theirs, mine, os.getpid()), name="spacebed-ahead")
    process.start()
    theirs.close()

    def died(fn: Callable[..., Any]) -> RuntimeError:
        process.join()
        return RuntimeError(f"the forked process running {fn.__name__} died (exit code {process.exitcode})")

    def call(fn: Callable[..., Any], *args: Any) -> Any:
        try:
            mine.send((fn, args))
            if mine not in connection_wait([mine, process.sentinel]) and not mine.poll():
                raise died(fn)
            ok, value, text = mine.recv()
        except (EOFError, OSError):   # the process is gone (its children hold no end of the pipe we wait on)
            raise died(fn) from None
        except BaseException:
            with _interrupts_held():
                if process.is_alive() and process.pid is not None:
                    os.kill(process.pid, signal.SIGUSR1)
                process.join()
            raise
        if not ok:
            raise value from (RemoteTraceback(text) if text else None)
        return value
    try:
        yield call
        with contextlib.suppress(OSError):
            mine.send(None)
    except BaseException:
        if process.is_alive():
            process.terminate()
        raise
    finally:
        with _interrupts_held():
            mine.close()
            process.join()


def in_processes(jobs: Sequence[Callable[[], T]], processes: int | None = None) -> list[T]:
    """The values of ``jobs``, in order, computed by :func:`forked` processes (``processes`` of them
    in all: the caller waits).  The first job in order that raised raises again here, with its type,
    after every started job has ended (the others are not started, nor after an interrupt)."""
    count = process_count() if processes is None else processes
    with forked(jobs, count + 1 if count > 1 else 1) as futures:
        wait(futures, return_when=FIRST_EXCEPTION)   # then leaving cancels the jobs not started
    for future in futures:
        error = None if future.cancelled() else future.exception()
        if error is not None:
            raise error
    return [future.result() for future in futures]
