"""``spacebed sweep`` on Dask: the sandbox's time limit and crash retry, sweeps run on Dask
(synchronous, a local cluster of two processes, and a scheduler with two workers at an address)
giving the same rows, and resume after a killed sweep."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from sweep_helpers import GOALS, TWO_LINK, VERIFY, rows_by_task, write_sweep

from planner.errors import InputError
from planner.sweep.results import columns, read_rows
from planner.sweep.run import run_sweep
from planner.sweep.sandbox import Sandbox
from planner.sweep.spec import load_sweep

DASK = Path(sys.executable).with_name("dask")

MIXED = (TWO_LINK + 'description = "two goals x two limit settings, one of which the scenario refuses"\n'
         'task = "plan"\ntime_limit_s = 120\n' + GOALS +
         '[grid]\n"limits.torque_scale" = [1.0, 0.01]\n"limits.gravity_margin_Nm" = [0.5]\n')
"""Four plan tasks; torque_scale 0.01 with a 0.5 N·m gravity margin leaves no torque, which the
scenario refuses only for the combination: two rows ok, two rows error."""


# --- the sandbox ----------------------------------------------------------------------------

def test_the_sandbox_times_out_retries_a_crash_once_and_keeps_going(tmp_path: Path,
                                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "4")
    sandbox = Sandbox()
    try:
        started = time.monotonic()
        late = sandbox.call("sweep_helpers:sleep_for", (30.0,), 0.5)
        assert late.status == "timeout" and time.monotonic() - started < 10.0
        fine = sandbox.call("sweep_helpers:sleep_for", (0.01,), 10.0)
        assert (fine.status, fine.value(), fine.attempts) == ("done", 0.01, 1)
        assert sandbox.call("os:getenv", ("OPENBLAS_NUM_THREADS",), 10.0).value() == "1"
        once = sandbox.call("sweep_helpers:crash_first_time", (str(tmp_path / "marker"),), 10.0)
        assert (once.status, once.value(), once.attempts) == ("done", "ran", 2)
        dead = sandbox.call("sweep_helpers:always_crash", (), 10.0)
        assert (dead.status, dead.attempts) == ("crashed", 2) and "code 7" in dead.detail
        raised = sandbox.call("sweep_helpers:sleep_for", ("not a number",), 10.0)
        assert raised.status == "raised" and "TypeError" in raised.detail
    finally:
        sandbox.close()


# --- sweeps on Dask -------------------------------------------------------------------------

def _synchronous(folder: Path, text: str) -> tuple[Path, Path, int]:
    path = write_sweep(folder, text)
    out = folder / "out"
    return path, out, run_sweep(path, out, workers=0, scheduler=None, resume=False)


@pytest.fixture(scope="module")
def synchronous(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, int]:
    """The mixed plan sweep run on Dask's synchronous scheduler: (sweep file, out folder, exit code)."""
    return _synchronous(tmp_path_factory.mktemp("synchronous"), MIXED)


@pytest.fixture(scope="module")
def synchronous_verify(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, int]:
    """The verify sweep run on Dask's synchronous scheduler: (sweep file, out folder, exit code)."""
    return _synchronous(tmp_path_factory.mktemp("synchronous-verify"), VERIFY)


def test_a_failing_task_is_recorded_and_the_sweep_goes_on(synchronous: tuple[Path, Path, int]) -> None:
    path, out, code = synchronous
    rows = rows_by_task(out)
    assert code == 1 and sorted(rows) == ["0", "1", "2", "3"]
    status = {(row["goal.arm.joints"], row["limits.torque_scale"]): row["status"] for row in rows.values()}
    assert status == {("[-0.32, 0.78]", "1.0"): "ok", ("[-0.32, 0.78]", "0.01"): "error",
                      ("[-0.2, 0.6]", "1.0"): "ok", ("[-0.2, 0.6]", "0.01"): "error"}
    refused = [row for row in rows.values() if row["status"] == "error"]
    assert all("gravity_margin_Nm" in row["message"] for row in refused)
    assert "ScenarioError" in (out / "errors.log").read_text()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == {"ok": 2, "error": 2} and summary["feasible_fraction"] == 0.5
    assert summary["margins"]["margin.dd_torque"]["count"] == 2


def test_a_local_cluster_of_two_processes_gives_the_synchronous_rows(
        synchronous_verify: tuple[Path, Path, int], tmp_path: Path) -> None:
    """A verify sweep: the reference plan runs once (in the client, warming the kernels) and is
    shared with the replays on the workers."""
    path, out, code = synchronous_verify
    rows = rows_by_task(out)
    assert sorted(rows) == ["0", "1", "2"] and {row["status"] for row in rows.values()} <= {"ok", "failed"}
    assert len({row["truth.natural_frequency_hz"] for row in rows.values()}) == 3
    assert len({row["fidelity.max_joint_error_space_vs_ground_rad"] for row in rows.values()}) == 1
    assert run_sweep(path, tmp_path / "cluster", workers=2, scheduler=None, resume=False) == code
    assert rows_by_task(tmp_path / "cluster") == rows
    assert json.loads((tmp_path / "cluster" / "summary.json").read_text())["run"]["worker_slots"] == 2


def test_a_sweep_runs_on_a_scheduler_and_two_workers_at_an_address(
        synchronous: tuple[Path, Path, int], tmp_path: Path) -> None:
    path, out, _ = synchronous
    started: list[subprocess.Popen[bytes]] = []
    log = (tmp_path / "dask.log").open("wb")

    def start(*args: str) -> None:
        started.append(subprocess.Popen([str(DASK), *args], stdout=log, stderr=log))

    try:
        record = tmp_path / "scheduler.json"
        start("scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard", "--scheduler-file", str(record))
        deadline = time.monotonic() + 30.0
        while not record.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        address = json.loads(record.read_text())["address"]
        for _ in range(2):
            start("worker", address, "--nthreads", "1", "--no-dashboard", "--host", "127.0.0.1")
        from distributed import Client
        with Client(address, timeout=30) as client:
            client.wait_for_workers(2, timeout=30)
        assert run_sweep(path, tmp_path / "remote", workers=None, scheduler=address, resume=False) == 1
        assert rows_by_task(tmp_path / "remote") == rows_by_task(out)
    finally:
        for process in reversed(started):
            process.terminate()
        for process in reversed(started):
            try:
                process.wait(timeout=15)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
        log.close()


def test_a_local_clusters_workers_have_dasks_periodic_work_made_rare() -> None:
    from distributed import Client
    from sweep_helpers import config_of

    from planner.sweep.backend import LOCAL_CONFIG, local_cluster

    with local_cluster(1) as cluster, Client(cluster) as client:
        assert list(client.run(config_of, list(LOCAL_CONFIG)).values()) == [LOCAL_CONFIG]


def test_unreachable_scheduler_and_bad_arguments_are_input_errors(tmp_path: Path) -> None:
    path = write_sweep(tmp_path, MIXED)
    with pytest.raises(InputError, match="--workers 2 with --scheduler"):
        run_sweep(path, tmp_path / "a", workers=2, scheduler="tcp://127.0.0.1:1", resume=False)
    with pytest.raises(InputError, match="--workers -1"):
        run_sweep(path, tmp_path / "b", workers=-1, scheduler=None, resume=False)
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


# --- resume ---------------------------------------------------------------------------------

SIX = (TWO_LINK + 'description = "six plans"\ntask = "plan"\n[list]\n"goal.arm.joints" = '
       '[[-0.32, 0.78], [-0.2, 0.6], [-0.3, 0.7], [-0.25, 0.65], [-0.35, 0.8], [-0.1, 0.4]]\n')


def _wait_for_rows(out: Path, count: int, process: subprocess.Popen[bytes], timeout_s: float) -> bool:
    """True once ``out/results.csv`` holds ``count`` rows while ``process`` still runs."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and process.poll() is None:
        path = out / "results.csv"
        if path.exists() and path.read_text().count("\n") >= count + 1:
            return True
        time.sleep(0.05)
    return False


def test_resume_after_a_killed_sweep_runs_only_the_missing_tasks(tmp_path: Path) -> None:
    path, out = write_sweep(tmp_path, SIX), tmp_path / "out"
    program = ("import sys; from pathlib import Path; from planner.sweep.run import run_sweep; "
               "run_sweep(Path(sys.argv[1]), Path(sys.argv[2]), 0, None, False)")
    process = subprocess.Popen([sys.executable, "-c", program, str(path), str(out)], start_new_session=True,
                               stderr=subprocess.DEVNULL)
    try:
        assert _wait_for_rows(out, 2, process, 90.0), "the sweep ended (or stalled) before it could be killed"
    finally:
        os.killpg(process.pid, signal.SIGKILL)
        process.wait()
    before = rows_by_task(out)
    assert 2 <= len(before) < 6
    with (out / "results.csv").open("a") as handle:
        handle.write('5,5,0,"[-0.1, 0.')          # a row cut by the kill
    with pytest.raises(InputError, match="not an empty folder"):
        run_sweep(path, out, workers=0, scheduler=None, resume=False)
    changed = write_sweep(tmp_path, SIX.replace("six plans", "six other plans"), "changed.toml")
    with pytest.raises(InputError, match="another SWEEP.toml"):
        run_sweep(changed, out, workers=0, scheduler=None, resume=True)
    assert run_sweep(path, out, workers=0, scheduler=None, resume=True) == 0
    after = rows_by_task(out)
    assert sorted(after, key=int) == [str(i) for i in range(6)]
    assert all(after[task] == row for task, row in before.items()), "a finished task ran again"
    assert len(read_rows(out / "results.csv", columns(load_sweep(path)))) == 6
    assert json.loads((out / "summary.json").read_text())["status"] == {"ok": 6}
