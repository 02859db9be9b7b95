"""The ``spacebed`` command line: its grammar, its exit codes and its handling of every error.

Subcommands: plan, verify, retime, view, sweep, trial, identify, refine, scenarios, study,
export-urdf, summary; their handlers are :mod:`planner.cli.commands`.

Exit codes: 0 ok, 1 infeasible plan or failed check, 2 bad input (named on stderr),
3 internal error (a one-line summary on stderr, the traceback saved to a file whose
path is printed), 130 interrupted (Ctrl-C), 141 output pipe closed, 143 terminated
(SIGTERM, in the ``spacebed`` executable); standard output that cannot be written (a full
disk or device) is exit 2 with one line on stderr.  Output locations
are checked before any work starts (:mod:`planner.output`).
"""

from __future__ import annotations

import argparse
import atexit
import contextlib
import errno
import os
import signal
import sys
import tempfile
import threading
import time
import traceback
import warnings
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import NoReturn, TextIO

from dynamics.errors import CompileError
from planner.cli import commands
from planner.cli.commands import (
    EXIT_BAD_INPUT,
    EXIT_BROKEN_PIPE,
    EXIT_FAILED,
    EXIT_INTERNAL,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_TERMINATED,
)
from planner.errors import InputError

__all__ = ["EXIT_BAD_INPUT", "EXIT_BROKEN_PIPE", "EXIT_FAILED", "EXIT_INTERNAL", "EXIT_INTERRUPTED", "EXIT_OK",
           "EXIT_TERMINATED", "StdoutError", "Terminated", "main",
           "run"]

DESCRIPTION = "Plan dual-arm space-robot motions for the wire-suspension test bed, and verify them by simulation."


class _Parser(argparse.ArgumentParser):
    """The grammar's parser: a usage error is one line on stderr naming the command, exit 2."""

    def error(self, message: str) -> NoReturn:
        _say(f"{self.prog}: error: {' '.join(message.split())} (see {self.prog} --help)")
        raise SystemExit(EXIT_BAD_INPUT)


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="spacebed", description=DESCRIPTION)
    sub = parser.add_subparsers(dest="command", required=True)

    def command(name: str, help_text: str, handler: Callable[[argparse.Namespace], int]) -> argparse.ArgumentParser:
        p = sub.add_parser(name, help=help_text)
        p.set_defaults(handler=handler)
        return p

    p = command("plan", "plan a scenario, write its rig schedules, verify it by simulation", commands.plan_command)
    p.add_argument("scenario", nargs="?", default="dual-arm-reach", help="built-in name or FILE.toml")
    p.add_argument("--out", required=True, help="result folder (DESIGN.md §5)")
    p.add_argument("--force", action="store_true", help="replace an existing result folder")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a scenario key")
    p.add_argument("--tracking", action="store_true", help="verify with a joint tracking controller")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures and the 3-D view")
    p.add_argument("--warm-start", metavar="RUN_DIR", help="start the solver from the solution of an earlier run")
    p = command("verify", "re-run the verification of a result folder", commands.verify_command)
    p.add_argument("run_dir")
    p.add_argument("--tracking", action="store_true", help="verify with a joint tracking controller")
    p.add_argument("--fault", action="append", default=[], metavar="KIND:TARGET@TIME[:SIZE]",
                   help="inject a rig fault into the ground replay (repeatable; all in one run); the report gets "
                        "a faults section")
    p.add_argument("--flexible", type=float, metavar="EI_Nm2",
                   help="also replay on flexible links of this bending rigidity (N·m², the two-link arm)")
    p = command("retime", "retime a plan's path or waypoints with TOPP-RA, certified on a 1 ms grid",
                commands.retime_command)
    p.add_argument("source", help="a result folder (RUN_DIR) or a WAYPOINTS.toml scenario")
    p.add_argument("--out", required=True, help="result folder")
    p.add_argument("--force", action="store_true", help="replace an existing result folder")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures and the 3-D view")
    p = command("view", "write a 3-D replay of a result folder (plan or retime) as one HTML file",
                commands.view_command)
    p.add_argument("run_dir", metavar="RUN_DIR", help="a result folder: plan.npz, verification.npz, report.json")
    p.add_argument("--out", help="the HTML file (default RUN_DIR/view.html, always replaced)")
    p.add_argument("--force", action="store_true", help="replace an existing --out file")
    p = command("sweep", "run a campaign of plans, verifications or rig-truth replays on Dask", commands.sweep_command)
    p.add_argument("sweep", metavar="SWEEP.toml", help="the sweep: base scenario, swept keys, rig truth, task")
    p.add_argument("--out", required=True, help="result folder: results.csv (row by row), summary.json, figures")
    p.add_argument("--workers", type=int, help="local worker processes (0: in this process; default: the cores)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="a running Dask scheduler (tcp://HOST:PORT)")
    p.add_argument("--resume", action="store_true", help="run only the tasks without a row in --out")
    p = command("trial", "replay a run's rig motor schedule on a simulated rig and write its 1 ms trial log",
                commands.trial_command)
    p.add_argument("run_dir", metavar="RUN_DIR")
    p.add_argument("--out", required=True, metavar="LOG.csv", help="the trial log (CSV, units in the header)")
    p.add_argument("--rig", action="append", default=[], metavar="KEY=VALUE",
                   help="the simulated rig's value (all wires, or KEY[wire]=VALUE for one)")
    p.add_argument("--noise", action="append", default=[], metavar="typical|KEY=VALUE", help="sensor noise")
    p.add_argument("--seed", type=int, default=0, help="seed of the sensor noise")
    p.add_argument("--force", action="store_true", help="replace an existing log file")
    p = command("identify", "fit the rig's friction, pulley inertia and tension bias from trial logs",
                commands.identify_command)
    p.add_argument("logs", nargs="+", metavar="LOG.csv")
    p.add_argument("--run", required=True, metavar="RUN_DIR", help="the run the trials replayed")
    p.add_argument("--out", required=True, metavar="rig-fit.toml", help="the fitted [rig] keys and their deviations")
    p.add_argument("--force", action="store_true", help="replace an existing fit file")
    p = command("refine", "refine the rig's motor schedule from a trial log and re-verify", commands.refine_command)
    p.add_argument("run_dir", metavar="RUN_DIR")
    p.add_argument("--log", required=True, metavar="LOG.csv")
    p.add_argument("--out", required=True, metavar="RUN2", help="the refined run folder")
    p.add_argument("--force", action="store_true", help="replace an existing result folder")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures and the 3-D view")
    command("scenarios", "list the built-in scenarios", commands.scenarios_command)
    p = command("study", "run a study (paper figure or analysis)", commands.study_command)
    p.add_argument("name")
    p.add_argument("--out", default="runs/studies", help="folder for the PNGs and NAME.json")
    p = command("export-urdf", "write the default dual-arm robot as URDF", commands.export_urdf_command)
    p.add_argument("--out", required=True, help="URDF file to write")
    p.add_argument("--force", action="store_true", help="replace an existing file (never a folder)")
    command("summary", "print the default robot and rig", commands.summary_command)
    return parser


CACHE_ENV = "SPACEBED_CACHE"
"""Environment variable: the folder of the compiled kernels (and of the crash tracebacks)."""


def _crash_folder() -> Path:
    configured = os.environ.get(CACHE_ENV)
    return (Path(configured) if configured else Path.home() / ".cache" / "spacebed") / "crash"


def _cache_problem(given: str) -> str | None:
    """Why ``given`` cannot be the kernel cache folder, or None: an existing folder (read-only
    is allowed: its kernels are read), or a path that a folder can be created at."""
    from planner.errors import CONTROL_CHARACTERS
    from planner.output import nearest_existing, special_root
    if CONTROL_CHARACTERS.search(given):
        return "a path with a control character"
    real = Path(os.path.realpath(given))
    root = special_root(real)
    if root is not None:
        return f"under {root}, a kernel interface"
    anchor = nearest_existing(real)
    if not anchor.is_dir():
        return f"{anchor} is not a folder"
    longest = max((len(os.fsencode(part)) for part in real.relative_to(anchor).parts), default=0)
    if longest > os.pathconf(anchor, "PC_NAME_MAX"):
        return f"a name of {longest} bytes, longer than the file system allows"
    if len(os.fsencode(real)) + os.pathconf(anchor, "PC_NAME_MAX") >= os.pathconf(anchor, "PC_PATH_MAX"):
        return f"a path of {len(os.fsencode(real))} bytes leaves no room for the kernels' names"
    if anchor != real and not os.access(anchor, os.W_OK | os.X_OK):
        return f"missing, and {anchor} is not writable to create it"
    return None


def check_cache_env() -> None:
    """InputError unless ``$SPACEBED_CACHE`` is unset, empty or a usable folder (:func:`_cache_problem`)."""
    given = os.environ.get(CACHE_ENV, "")
    try:
        problem = _cache_problem(given) if given else None
    except (OSError, ValueError) as error:
        problem = f"cannot be used ({error})"
    if problem is not None:
        raise InputError(f"environment variable {CACHE_ENV} = {given[:80]!r}: {problem}; allowed a folder for the "
                         f"compiled kernels (created if missing), or unset")


def _save_traceback(error: BaseException, argv: Sequence[str]) -> str:
    """Write the traceback of ``error`` to a new file under the crash folder (the temp folder
    where that cannot be written); returns its path, or why it could not be saved."""
    from planner.output import version
    text = (f"spacebed {version()} on Python {sys.version.split()[0]}\nargv: {list(argv)}\n\n"
            + "".join(traceback.format_exception(error)))
    problems = []
    for folder in (_crash_folder, lambda: Path(tempfile.gettempdir())):
        try:
            where = folder()
            where.mkdir(parents=True, exist_ok=True)
            handle, name = tempfile.mkstemp(prefix=time.strftime("crash-%Y%m%d-%H%M%S-"), suffix=".txt", dir=where)
            with os.fdopen(handle, "w") as stream:
                stream.write(text)
            return name
        except (OSError, RuntimeError) as problem:
            problems.append(str(problem))
    return "(not saved: " + "; ".join(problems) + ")"


def _silence_stdout() -> None:
    """After a closed pipe: point stdout at /dev/null so that the exit flush is quiet."""
    with contextlib.suppress(OSError, ValueError, AttributeError):
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())


class Terminated(BaseException):
    """SIGTERM received (``kill``, ``timeout``, a job scheduler): unwinds like Ctrl-C, so that the
    forked processes are stopped and nothing half-written is left; exit 143."""


def _terminate(_signal: int, _frame: object) -> None:
    raise Terminated


class StdoutError(Exception):
    """Standard output could not be written (a full disk or device, an I/O error); not a closed
    pipe, which is exit 141.  Carries the OSError."""

    def __init__(self, error: OSError) -> None:
        super().__init__(f"cannot write standard output: {error.strerror or error} "
                         f"({errno.errorcode.get(error.errno or 0, error.errno)})")


class _GuardedStdout:
    """``sys.stdout`` while a command runs: a failed write or flush raises :class:`StdoutError`
    (a closed pipe stays BrokenPipeError), so that it is not taken for an internal error."""

    def __init__(self, stream: TextIO) -> None:
        self._stream = stream

    def write(self, text: str) -> int:
        with self._guard():
            return self._stream.write(text)

    def flush(self) -> None:
        with self._guard():
            self._stream.flush()

    @staticmethod
    @contextlib.contextmanager
    def _guard() -> Iterator[None]:
        try:
            yield
        except BrokenPipeError:
            raise
        except OSError as error:
            raise StdoutError(error) from error

    def __getattr__(self, name: str) -> object:
        return getattr(self._stream, name)


def _say(text: str) -> None:
    """``text`` on stderr; a stderr that cannot be written is given up on (the exit code still says)."""
    with contextlib.suppress(OSError, ValueError, AttributeError):
        print(text, file=sys.stderr, flush=True)


def _warn(message: Warning | str, category: type[Warning], filename: str, lineno: int, file: TextIO | None = None,
          line: str | None = None) -> None:
    """A warning as one line on stderr: ``spacebed: warning: MESSAGE`` (not Python's two-line form)."""
    _say(f"spacebed: warning: {' '.join(str(message).split())}")


def _handle(args: argparse.Namespace) -> int:
    """Run the command with stdout guarded, flushed before the exit code is returned."""
    from planner.processes import process_count
    process_count()   # SPACEBED_PROCESSES checked before any work
    check_cache_env()
    stdout = sys.stdout
    if stdout is None:
        return int(args.handler(args))
    sys.stdout = _GuardedStdout(stdout)
    try:
        code = int(args.handler(args))
        sys.stdout.flush()
        return code
    finally:
        sys.stdout = stdout


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code (module docstring)."""
    arguments = list(sys.argv[1:] if argv is None else argv)
    try:
        args = _parser().parse_args(arguments)
    except SystemExit as done:  # argparse: --help (0) or a usage error (2, already printed)
        return done.code if isinstance(done.code, int) else EXIT_BAD_INPUT
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _warn   # a warning of the physics layer (a slower fallback) is one line
            return _handle(args)
    except InputError as error:
        _say(f"spacebed: error: {error}")
        return EXIT_BAD_INPUT
    except StdoutError as error:
        _say(f"spacebed: error: {error}")
        _silence_stdout()   # what is still buffered must not fail again at exit
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        _say("spacebed: interrupted")
        return EXIT_INTERRUPTED
    except Terminated:
        _say("spacebed: terminated")
        return EXIT_TERMINATED
    except BrokenPipeError:
        _silence_stdout()
        return EXIT_BROKEN_PIPE
    except CompileError as error:
        _say(f"spacebed: internal error: compiling the dynamics kernels failed: {error}"
             + (f" (command: {error.command})" if error.command else "")
             + f"; traceback in {_save_traceback(error, arguments)}")
        return EXIT_INTERNAL
    except Exception as error:
        summary = str(error).strip().splitlines()[0][:300] if str(error).strip() else "(no message)"
        _say(f"spacebed: internal error: {type(error).__name__}: {summary}; traceback in "
             f"{_save_traceback(error, arguments)}")
        return EXIT_INTERNAL


def run() -> NoReturn:
    """The ``spacebed`` executable: :func:`main`, then exit without the interpreter's teardown.

    Freeing the loaded modules, kernels and models at exit took 0.1 s of every command (a
    tenth of ``spacebed plan``); nothing of it is needed after the output is flushed.  What
    an ordinary exit does that matters is done first: the remaining non-daemon threads are
    joined, the ``atexit`` handlers run (temporary folders, finalizers, forked processes
    joined) and the standard streams are flushed (a closed pipe then gives exit 141, as in
    :func:`main`).  Ctrl-C is ignored from the end of :func:`main` on (it has handled its own).
    """
    signal.signal(signal.SIGTERM, _terminate)
    code = main()
    for late in (signal.SIGINT, signal.SIGTERM):   # the command is over: a late signal must not break the exit
        signal.signal(late, signal.SIG_IGN)
    for thread in threading.enumerate():
        if thread is not threading.main_thread() and not thread.daemon:
            thread.join()
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        if stream is None:   # started with the stream closed
            continue
        try:
            stream.flush()
        except BrokenPipeError:
            _silence_stdout()
            code = EXIT_BROKEN_PIPE
        except OSError as error:
            if stream is sys.stdout and code == EXIT_OK:
                _say(f"spacebed: error: {StdoutError(error)}")
                _silence_stdout()
                code = EXIT_BAD_INPUT
        except ValueError:
            pass
    os._exit(code)
