"""Exit codes: 2 names the bad input, 3 is an internal error with its traceback saved to a file, 130 an
interrupt; never a traceback on the terminal, never 1 for anything but an infeasible plan or failed check."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from dynamics.errors import CompileError, FrameNotFoundError, SuspensionReachError
from dynamics.robot import dual_arm_urdf
from planner.cli import main

SCENARIO = "two-link-point-to-point"
CRASH_LINE = re.compile(r"^spacebed: internal error: (.+); traceback in (\S+)\n$")


def boom(*_args: object, **_kwargs: object) -> None:
    raise ZeroDivisionError("injected fault\nsecond line")


def test_an_internal_fault_is_exit_3_with_one_line_and_a_saved_traceback(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("SPACEBED_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr("planner.problem.load_scenario", boom)
    assert main(["plan", SCENARIO, "--out", str(tmp_path / "run")]) == 3
    captured = capsys.readouterr()
    match = CRASH_LINE.match(captured.err)
    assert match, captured.err
    assert match.group(1) == "ZeroDivisionError: injected fault"
    saved = Path(match.group(2))
    assert saved.parent == tmp_path / "cache" / "crash"
    text = saved.read_text()
    assert "Traceback" in text and "injected fault" in text and "'--out'" in text
    assert "Traceback" not in captured.out + captured.err
    assert not (tmp_path / "run").exists()


def test_the_traceback_goes_to_the_temp_folder_when_the_cache_cannot_hold_it(tmp_path, capsys, monkeypatch):
    (tmp_path / "cache").mkdir()
    (tmp_path / "cache" / "crash").write_text("a file, not a folder")
    monkeypatch.setenv("SPACEBED_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    monkeypatch.setattr("planner.problem.builtin_scenarios", boom)
    assert main(["scenarios"]) == 3
    match = CRASH_LINE.match(capsys.readouterr().err)
    assert match and Path(match.group(2)).parent == tmp_path / "tmp"
    assert "injected fault" in Path(match.group(2)).read_text()


def test_ctrl_c_is_exit_130_without_a_traceback(capsys, monkeypatch, tmp_path):
    def interrupt(*_args: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr("planner.problem.load_scenario", interrupt)
    assert main(["plan", SCENARIO, "--out", str(tmp_path / "run")]) == 130
    assert capsys.readouterr().err == "spacebed: interrupted\n"


def test_a_compile_error_is_exit_3_with_its_message(capsys, monkeypatch, tmp_path):
    monkeypatch.setenv("SPACEBED_CACHE", str(tmp_path / "cache"))

    def no_gcc(*_args: object) -> None:
        raise CompileError("gcc not found on PATH", command="gcc -O1 -shared")

    import planner.knots  # noqa: F401  (imported here first, it would keep the patched build_ocp for good)
    monkeypatch.setattr("planner.pipeline.build_ocp", no_gcc)
    assert main(["plan", SCENARIO, "--out", str(tmp_path / "run"), "--no-plots"]) == 3
    err = capsys.readouterr().err
    assert "compiling the dynamics kernels failed: gcc not found on PATH (command: gcc -O1 -shared)" in err
    assert err.count("\n") == 1 and "Traceback" not in err


@pytest.mark.parametrize("error", [
    FrameNotFoundError("left/gimbal_J3", ["base", "left/J1"]),
    SuspensionReachError("suspension point 2 of left is 0.1 m beyond reach", arm="left", point=2,
                         joint="left/d_sL2", value=1.7, bound=1.6, excess=0.1),
], ids=["frame", "reach"])
def test_dynamics_errors_from_the_scenario_are_input_errors(capsys, monkeypatch, tmp_path, error):
    def fails(*_args: object) -> None:
        raise error

    monkeypatch.setattr("planner.pipeline.make_setup", fails)
    assert main(["plan", SCENARIO, "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"spacebed: error: scenario {SCENARIO} (") and str(error) in err


def test_a_user_urdf_without_the_gimbal_frames_is_exit_2(tmp_path, capsys):
    (tmp_path / "arm.urdf").write_text(dual_arm_urdf(arms=("left",)).replace("left/gimbal_J5", "left/other_J5"))
    scenario = tmp_path / "arm.toml"
    scenario.write_text('description = "x"\nrobot = "arm.urdf"\nbase = "fixed"\n'
                        '[goal.left]\njoints = [0.1, 0.1, 0.1, 0.1, 0.1, 0.1]\n')
    assert main(["plan", str(scenario), "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    assert str(scenario) in err and "robot" in err and "left/gimbal_J5" in err


@pytest.mark.parametrize(("argv", "code"), [
    ([], 2), (["bogus"], 2), (["plan"], 2), (["plan", "--force"], 2), (["verify"], 2),
    (["export-urdf"], 2), (["--help"], 0), (["summary", "extra"], 2), (["study", "nope", "--out", "x"], 2),
])
def test_usage_errors_are_exit_2(argv, code, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == code
    captured = capsys.readouterr()
    assert "Traceback" not in captured.out + captured.err
    assert code == 0 or captured.err.strip()
    assert list(tmp_path.iterdir()) == []


def test_real_exit_codes_and_stderr_of_the_console_command(tmp_path):
    injected = (f"import planner.cli as cli, planner.problem as problem\n"
                f"def boom(*a): raise RuntimeError('injected')\n"
                f"problem.load_scenario = boom\n"
                f"raise SystemExit(cli.main(['plan', {SCENARIO!r}, '--out', 'run']))\n")
    cases = [([sys.executable, "-m", "planner", "bogus"], 2, "invalid choice"),
             ([sys.executable, "-m", "planner", "verify", "missing"], 2, "missing: does not exist"),
             ([sys.executable, "-c", injected], 3, "internal error: RuntimeError: injected; traceback in ")]
    for argv, code, words in cases:
        done = subprocess.run(argv, capture_output=True, text=True, cwd=tmp_path, timeout=120,
                              env={"PATH": "/usr/bin:/bin", "SPACEBED_CACHE": str(tmp_path / "cache"),
                                   "HOME": str(tmp_path)})
        assert done.returncode == code, done.stderr
        assert words in done.stderr and "Traceback" not in done.stdout + done.stderr
    assert len(list((tmp_path / "cache" / "crash").iterdir())) == 1


def test_a_closed_output_pipe_is_not_a_traceback(tmp_path):
    child = subprocess.Popen([sys.executable, "-m", "planner", "scenarios"], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    assert child.stdout is not None and child.stderr is not None
    child.stdout.close()   # before the child writes: its first print meets a closed pipe
    err = child.stderr.read()
    assert child.wait(timeout=120) == 141
    assert "Traceback" not in err and "Exception ignored" not in err


@pytest.mark.parametrize(("sent", "code", "said"), [(signal.SIGINT, 130, "interrupted"),
                                                    (signal.SIGTERM, 143, "terminated")])
@pytest.mark.parametrize("plots", [False, True])
def test_a_real_ctrl_c_or_kill_stops_the_command_and_its_processes_and_leaves_nothing(tmp_path, sent, code, said,
                                                                                      plots):
    """During the verification (its replays in forked processes; with plots, the figures' process
    importing beside it): the exit code, one line on stderr, no folder and no process left."""
    child = subprocess.Popen([sys.executable, "-m", "planner", "plan", "dual-arm-reach", "--out", "run",
                              *([] if plots else ["--no-plots"])],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path,
                             start_new_session=True)
    assert child.stdout is not None
    while not child.stdout.readline().startswith("[3/5]"):   # planned: the verification starts now
        pass
    os.killpg(child.pid, sent)
    _, err = child.communicate(timeout=120)
    assert child.returncode == code and err == f"spacebed: {said}\n"
    assert list(tmp_path.iterdir()) == []
    time.sleep(0.5)
    left = subprocess.run(["ps", "-o", "stat=", "-g", str(child.pid)], capture_output=True, text=True).stdout.split()
    assert all(state.startswith("Z") for state in left)   # killed with their caller, at most not yet reaped
