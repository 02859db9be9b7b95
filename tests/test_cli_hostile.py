"""Hostile inputs and environments at the command line: a goal the plan cannot start from, a full
disk, a full standard output.  Each is exit 2 with one line naming the input (or the location) and
why, nothing written, no NaN shown as a number, no CasADi warning."""

from __future__ import annotations

import errno
import io
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import planner.setup
from planner import output
from planner.cli import main
from planner.cli.commands import _table
from planner.errors import InputError
from planner.output import write_file, write_folder
from planner.plan import LimitReport

GOAL_ON_BASE = "goal.left.position=[0,0,1]"
"""0.54 m from the left shoulder (the IK reaches it), 0.1 m above the base's box: the end
effector's capsule (0.06 m) would be 0.04 m from the base, under the 0.05 m clearance."""


def test_a_goal_whose_end_effector_body_would_touch_the_base_is_exit_2_naming_it(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["plan", "dual-arm-reach", "--no-plots", "--out", str(out), "--set", GOAL_ON_BASE]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--set: goal.left.position = [0.0, 0.0, 1.0]" in err
    assert "0.04 m from base" in err and "limits.clearance_m = 0.05 m" in err
    assert "WARNING" not in err and "nan" not in err.lower()
    assert not out.exists()


def test_point_distances_of_the_base_check_are_signed():
    from dynamics.geometry import Box, Capsule
    from dynamics.geometry import point_distance as _point_distance
    box = Box((0.0, 0.0, 0.5), ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)), (0.4, 0.5, 0.4))
    assert _point_distance(box, np.array([0.0, 0.0, 1.0])) == pytest.approx(0.1)
    assert _point_distance(box, np.array([0.3, 0.0, 0.5])) == pytest.approx(-0.1)
    assert _point_distance(Capsule((0.0, 0.0, 0.0), (0.5, 0.0, 0.0), 0.06), np.array([0.4, 0.0, 0.0])) \
        == pytest.approx(-0.06)


def test_a_guess_through_postures_the_suspension_cannot_follow_is_refused_not_nan(tmp_path, capsys, monkeypatch):
    """Without the check against the base, the same goal's straight motion from the start passes
    postures where the left suspension arm's IK has no value: refused, naming the goal and the arm,
    before any solve (no CasADi NaN warnings, no NaN limit table)."""
    monkeypatch.setattr(planner.setup, "check_clear", lambda *args: None)
    out = tmp_path / "run"
    assert main(["plan", "dual-arm-reach", "--no-plots", "--out", str(out), "--set", GOAL_ON_BASE]) == 2
    captured = capsys.readouterr()
    assert captured.err.count("\n") == 1 and "goal.left.position = [0.0, 0.0, 1.0]" in captured.err
    assert "suspension arms cannot follow" in captured.err and "left suspension arm" in captured.err
    assert "nan" not in (captured.out + captured.err).lower()
    assert not out.exists()


def test_the_cli_gets_no_casadi_warning_from_the_refused_goal(tmp_path):
    """In a child process: CasADi writes its warnings to the C stderr, which capsys does not see."""
    result = subprocess.run([sys.executable, "-m", "planner", "plan", "dual-arm-reach", "--no-plots", "--out",
                             str(tmp_path / "run"), "--set", GOAL_ON_BASE], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 2 and "WARNING" not in result.stderr and "Traceback" not in result.stderr


def test_a_limit_without_a_value_is_shown_undefined_never_nan(capsys):
    _table([LimitReport("suspension_range", "rad|m", float("nan"), -2.6, float("-inf"), "left/phi_L2")], {})
    out = capsys.readouterr().out
    assert "undefined" in out and "nan" not in out.lower() and "inf" not in out.lower()


def test_a_full_disk_names_the_users_path_and_the_cause_never_the_staging_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)

    def full(staging: Path) -> None:
        raise OSError(errno.ENOSPC, "No space left on device", str(staging / "rig" / "left.csv"))

    with pytest.raises(InputError) as raised:
        write_folder("run", "test", full, force=False)
    message = str(raised.value)
    assert message == ("--out run: cannot write: No space left on device (ENOSPC) writing run/rig/left.csv; "
                       "free some space or give another location")
    assert ".spacebed-run" not in message and sorted(tmp_path.iterdir()) == []


def test_a_full_disk_on_a_file_names_the_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)

    def fsync(_fd: int) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(output.os, "fsync", fsync)
    with pytest.raises(InputError, match=r"^--out a\.urdf: cannot write: No space left on device \(ENOSPC\) "
                                         r"writing a\.urdf; free some space"):
        write_file("a.urdf", "text", force=False)
    assert sorted(tmp_path.iterdir()) == []


class FullDevice(io.StringIO):
    """A standard output on a full device: every write fails with ENOSPC."""

    def write(self, text: str) -> int:
        raise OSError(errno.ENOSPC, "No space left on device")


@pytest.mark.parametrize("command", [["scenarios"], ["summary"]])
def test_a_full_standard_output_is_exit_2_with_one_line(command, capsys, monkeypatch):
    capsys.readouterr()
    monkeypatch.setattr(sys, "stdout", FullDevice())
    assert main(command) == 2
    assert capsys.readouterr().err == ("spacebed: error: cannot write standard output: No space left on device "
                                       "(ENOSPC)\n")


def test_a_plan_with_a_full_standard_output_writes_nothing(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(sys, "stdout", FullDevice())
    assert main(["plan", "two-link-point-to-point", "--no-plots", "--out", str(tmp_path / "run")]) == 2
    assert "cannot write standard output" in capsys.readouterr().err
    assert sorted(tmp_path.iterdir()) == []


def test_dev_full_in_the_executable_is_exit_2(tmp_path):
    with open("/dev/full", "w") as full:
        result = subprocess.run([sys.executable, "-c", "from planner.cli import run; run()", "scenarios"],
                                stdout=full, stderr=subprocess.PIPE, text=True, timeout=60)
    assert result.returncode == 2
    assert result.stderr == "spacebed: error: cannot write standard output: No space left on device (ENOSPC)\n"


def test_a_nan_limit_goes_into_report_json_as_null():
    content = LimitReport("sigma", "rad", float("nan"), 2.6, float("-inf")).to_dict()
    assert content["worst"] is None and content["margin"] is None and content["ok"] is False
    assert "NaN" not in json.dumps(content) and np.isfinite(content["bound"])
