"""planner.lanes: jobs in forked processes give their values in order and their errors with their own type
once every started job has ended; the verification with its replays beside it is the one in one process;
SPACEBED_PROCESSES checked as input."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path

import numpy as np
import pytest

from dynamics.errors import SuspensionReachError
from planner.certification import certify
from planner.cli import main
from planner.errors import InputError, ScenarioError
from planner.lanes import ahead, forked, in_processes
from planner.pipeline import build_ocp, make_setup
from planner.problem import load_scenario
from planner.processes import MAX_PROCESSES, PROCESSES_ENV, process_count


def _square(x: int) -> int:
    return x * x


def _raise(error: Exception, *_args: object) -> None:
    raise error


def _write_late(path: Path, delay_s: float) -> Path:
    time.sleep(delay_s)
    path.write_text("written")
    return path


@pytest.mark.parametrize("processes", [1, 2])
def test_results_come_back_in_order(processes: int) -> None:
    assert in_processes([partial(_square, x) for x in range(7)], processes) == [x * x for x in range(7)]


@pytest.mark.parametrize("processes", [1, 2])
@pytest.mark.parametrize("error", [InputError("bad run folder"), ValueError("not a suspension joint"),
                                   OSError(28, "No space left on device")])
def test_an_error_in_a_process_keeps_its_type_and_message(error: Exception, processes: int) -> None:
    with pytest.raises(type(error)) as raised:
        jobs: list[Callable[[], object]] = [partial(_square, 2), partial(_raise, error)]
        in_processes(jobs, processes)
    assert type(raised.value) is type(error) and str(raised.value) == str(error)


def test_an_input_error_with_attributes_comes_back_whole() -> None:
    """ScenarioError takes four arguments (its ``__reduce__`` gives them to pickle)."""
    error = ScenarioError("run/report.json", "limits.torque_scale", -1.0, "a number > 0")
    with pytest.raises(ScenarioError, match="limits.torque_scale = -1.0: a number > 0") as raised:
        in_processes([partial(_raise, error)], 2)
    assert (raised.value.key, raised.value.value) == ("limits.torque_scale", -1.0)


def test_nothing_is_written_after_an_error_is_raised(tmp_path: Path) -> None:
    """The job beside the failing one is already under way: the error waits for it to end."""
    late = tmp_path / "late.txt"
    with pytest.raises(InputError):
        jobs: list[Callable[[], object]] = [partial(_raise, InputError("first")), partial(_write_late, late, 0.5)]
        in_processes(jobs, 2)
    assert late.read_text() == "written"


def test_the_body_runs_beside_the_jobs_and_an_error_of_the_body_cancels_the_jobs_not_started(tmp_path: Path) -> None:
    """Two processes: one job at a time beside the body; the body's error leaves the third job unstarted."""
    marks = [tmp_path / f"job{i}.txt" for i in range(3)]
    with pytest.raises(KeyError):
        with forked([partial(_write_late, mark, 0.3) for mark in marks], 2) as futures:
            assert not any(future.done() for future in futures)   # the body starts at once
            raise KeyError("the body failed")
    assert marks[0].exists() and not marks[2].exists()
    assert futures[2].cancelled()


def _pid_and(value: int) -> tuple[int, int]:
    return os.getpid(), value


def _prepared() -> None:
    os.environ["SPACEBED_TEST_PREPARED"] = "yes"


def _is_prepared() -> str:
    return os.environ.get("SPACEBED_TEST_PREPARED", "")


@pytest.mark.parametrize("count", [1, 2])
def test_ahead_runs_the_call_after_prepare_in_a_forked_process(monkeypatch, count: int) -> None:
    monkeypatch.setenv(PROCESSES_ENV, str(count))
    monkeypatch.delenv("SPACEBED_TEST_PREPARED", raising=False)
    with ahead(_prepared) as call:
        pid, value = call(_pid_and, 7)
        assert call(_is_prepared) == "yes"
        with pytest.raises(ScenarioError, match="limits.torque_scale = -1.0") as raised:
            call(_raise, ScenarioError("run/report.json", "limits.torque_scale", -1.0, "a number > 0"))
        assert raised.value.key == "limits.torque_scale"
    assert value == 7 and (pid == os.getpid()) == (count == 1)


def _failing_preparation() -> None:
    raise ImportError("no module named matplotlib")


def test_an_error_of_prepare_is_raised_by_the_call_not_printed(monkeypatch, capfd) -> None:
    monkeypatch.setenv(PROCESSES_ENV, "2")
    with pytest.raises(ImportError, match="no module named matplotlib"), ahead(_failing_preparation) as call:
        call(_pid_and, 1)
    assert "Traceback" not in capfd.readouterr().err


class _KeywordOnlyError(ValueError):
    """Does not survive pickling: its __init__ takes keywords only (BaseException's pickling calls it
    with the message; with Dask imported, tblib's pickling skips __init__), and it holds a lock."""

    def __init__(self, *, where: str) -> None:
        super().__init__(f"failed at {where}")
        self.lock = threading.Lock()


def _raise_keyword_only() -> None:
    raise _KeywordOnlyError(where="the third corner")


def _die() -> None:
    os._exit(7)


def test_an_error_that_does_not_pickle_comes_back_as_a_runtime_error_naming_it(monkeypatch) -> None:
    monkeypatch.setenv(PROCESSES_ENV, "2")
    with pytest.raises(RuntimeError, match="_KeywordOnlyError: failed at the third corner"):
        in_processes([_raise_keyword_only], 2)
    with pytest.raises(RuntimeError, match="_KeywordOnlyError: failed at the third corner"), \
            ahead(_prepared) as call:
        call(_raise_keyword_only)


def _raise_reach() -> None:
    raise SuspensionReachError("cannot reach", arm="left", point=2, joint="left/susp_J1", value=1.2, bound=1.0,
                               excess=0.2, sample=17)


def test_a_suspension_reach_error_comes_back_whole() -> None:
    with pytest.raises(SuspensionReachError, match="cannot reach") as raised:
        in_processes([_raise_reach], 2)
    assert (raised.value.arm, raised.value.joint, raised.value.excess, raised.value.sample) == \
        ("left", "left/susp_J1", 0.2, 17)


def test_a_forked_process_that_dies_is_an_error_not_a_hang(monkeypatch) -> None:
    monkeypatch.setenv(PROCESSES_ENV, "2")
    with pytest.raises(RuntimeError, match="died \\(exit code 7\\)"), ahead(_prepared) as call:
        call(_die)


CALLER = """
import os, sys, time
from functools import partial
from planner.lanes import forked
def job(path):
    open(path, "w").write(str(os.getpid()))
    time.sleep(30)
with forked([partial(job, sys.argv[1])], 2) as futures:
    time.sleep(30)
"""


def test_no_forked_process_outlives_a_killed_caller(tmp_path: Path) -> None:
    pid_file = tmp_path / "child.pid"
    caller = subprocess.Popen([sys.executable, "-c", CALLER, str(pid_file)])
    try:
        deadline = time.monotonic() + 30
        while not (pid_file.exists() and pid_file.read_text()) and time.monotonic() < deadline:
            time.sleep(0.05)
        child = int(pid_file.read_text())
    finally:
        caller.kill()
        caller.wait()
    deadline = time.monotonic() + 5
    while _alive(child) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _alive(child)


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as stat:
            return stat.read().split()[2] != "Z"
    except FileNotFoundError:
        return False


def test_an_interrupt_during_a_call_stops_it_there(monkeypatch, tmp_path: Path) -> None:
    """Ctrl-C while the forked process works: the call raises KeyboardInterrupt at once and the job,
    stopped, never writes."""
    monkeypatch.setenv(PROCESSES_ENV, "2")
    late = tmp_path / "late.txt"

    def interrupt(_signal: int, _frame: object) -> None:
        raise KeyboardInterrupt
    previous = signal.signal(signal.SIGALRM, interrupt)
    try:
        with pytest.raises(KeyboardInterrupt), ahead(_prepared) as call:
            signal.setitimer(signal.ITIMER_REAL, 0.3)
            call(_write_late, late, 1.0)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)
    time.sleep(1.0)
    assert not late.exists()


def _verification(monkeypatch, count):
    monkeypatch.setenv(PROCESSES_ENV, str(count))
    setup = make_setup(load_scenario("dual-arm-reach"))
    ocp = build_ocp(setup)
    return certify(setup, ocp, ocp.solve()).verification


def test_the_verification_with_its_replays_beside_it_is_the_one_in_one_process(monkeypatch):
    one, two = _verification(monkeypatch, 1), _verification(monkeypatch, 2)
    assert one.ok and two.ok
    assert one.fidelity == two.fidelity
    assert one.corner_errors == two.corner_errors and len(one.corner_errors) == 16   # 2^4 vertices
    assert [(r.name, r.worst, r.where) for r in one.limits] == [(r.name, r.worst, r.where) for r in two.limits]
    np.testing.assert_array_equal(one.q_ground, two.q_ground)
    np.testing.assert_array_equal(one.q_space, two.q_space)


@pytest.mark.parametrize("value", ["0", "two", "-1", str(MAX_PROCESSES + 1), "1.5"])
def test_a_bad_thread_count_is_bad_input_before_any_work(monkeypatch, tmp_path, capsys, value):
    monkeypatch.setenv(PROCESSES_ENV, value)
    code = main(["plan", "dual-arm-reach", "--no-plots", "--out", str(tmp_path / "run")])
    error = capsys.readouterr().err
    assert code == 2
    assert PROCESSES_ENV in error and repr(value) in error and f"1 to {MAX_PROCESSES}" in error
    assert not (tmp_path / "run").exists()


def test_the_thread_count_defaults_to_two_cpus_at_most(monkeypatch):
    monkeypatch.delenv(PROCESSES_ENV, raising=False)
    assert 1 <= process_count() <= 2
    monkeypatch.setenv(PROCESSES_ENV, " 3 ")
    assert process_count() == 3
