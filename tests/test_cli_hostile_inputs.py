"""Hostile values of the commands' arguments, files and environment: each is exit 2 with one line
on stderr naming what is wrong and what is allowed, before any work, leaving nothing behind and
changing nothing that was there (no internal error, no warning, no inf in a log)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from dynamics.robot import dual_arm_urdf
from planner.cli import main

TWO_LINK = ('description = "x"\nrobot = "two-link"\nbase = "fixed"\nduration = 2.0\nknots = 10\n'
            '[start]\narm = [0.1, 0.1]\n')


def _one_line(err: str, *parts: str) -> None:
    assert err.count("\n") == 1 and err.startswith("spacebed"), err
    assert all(part in err for part in parts), err
    assert "Traceback" not in err and "Warning" not in err


@pytest.fixture
def run_copy(two_link_run: Path, tmp_path: Path) -> Path:
    """A copy of the session's two-link run folder (verify --fault rewrites report.json)."""
    return Path(shutil.copytree(two_link_run, tmp_path / "run"))


@pytest.mark.parametrize("rigidity", ["1e308", "1e-300", "0.5", "2e8"])
def test_a_flexible_rigidity_outside_its_range_is_exit_2_before_the_faults_are_written(
        rigidity, run_copy, capsys):
    report = (run_copy / "report.json").read_bytes()
    assert main(["verify", str(run_copy), "--fault", "wire_break:gimbal_tip@1.0", "--flexible", rigidity]) == 2
    _one_line(capsys.readouterr().err, f"--flexible {float(rigidity)!r}", "allowed a number in [1, 1e+08]")
    assert (run_copy / "report.json").read_bytes() == report


def test_tables_nested_too_deep_are_exit_2_not_a_recursion_error(tmp_path, capsys):
    scenario = tmp_path / "deep.toml"
    scenario.write_text('description = "x"\n[' + ".".join(["a"] * 5000) + "]\n")
    assert main(["plan", str(scenario), "--out", str(tmp_path / "out")]) == 2
    _one_line(capsys.readouterr().err, str(scenario), "nested 5001 deep: allowed at most 32")
    assert main(["plan", "two-link-point-to-point", "--out", str(tmp_path / "out"),
                 "--set", "start.arm=" + "[" * 40 + "]" * 40]) == 2
    _one_line(capsys.readouterr().err, "--set: start.arm", "nested 40 deep")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(("cache", "why"), [
    ("file", "is not a folder"), ("file/sub", "is not a folder"), ("/dev/null", "under /dev"),
    ("/proc/spacebed", "under /proc"), ("a" * 300, "a name of 300 bytes"), ("a\tb", "control character"),
])
def test_a_kernel_cache_that_cannot_be_a_folder_is_exit_2(cache, why, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "file").write_text("mine")
    monkeypatch.setenv("SPACEBED_CACHE", cache)
    assert main(["scenarios"]) == 2
    _one_line(capsys.readouterr().err, "environment variable SPACEBED_CACHE", why, "allowed a folder")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"] and (tmp_path / "file").read_text() == "mine"


def test_a_kernel_cache_that_is_missing_or_empty_is_fine(tmp_path, capsys, monkeypatch):
    for cache in ("", str(tmp_path / "not" / "yet")):
        monkeypatch.setenv("SPACEBED_CACHE", cache)
        assert main(["scenarios"]) == 0
    assert not (tmp_path / "not").exists()


def _trial_log(run: Path, out: Path) -> list[str]:
    assert main(["trial", str(run), "--out", str(out)]) == 0
    return out.read_text().splitlines()


def test_refine_with_a_log_longer_than_the_run_is_exit_2(run_copy, tmp_path, capsys):
    lines = _trial_log(run_copy, tmp_path / "log.csv")
    last = lines[-1].split(",")
    end = round(float(last[0]) * 1000)
    longer = tmp_path / "longer.csv"
    longer.write_text("\n".join(lines + [",".join([f"{(end + k) / 1000:g}", *last[1:]]) for k in range(1, 6)])
                      + "\n")
    capsys.readouterr()
    assert main(["refine", str(run_copy), "--log", str(longer), "--out", str(tmp_path / "refined"),
                 "--no-plots"]) == 2
    _one_line(capsys.readouterr().err, str(longer), f"{len(lines) - 8 + 5} rows", "a log of another run")
    assert not (tmp_path / "refined").exists()


def test_a_log_with_a_header_and_no_rows_is_one_line(run_copy, tmp_path, capsys):
    lines = _trial_log(run_copy, tmp_path / "log.csv")
    header_only = tmp_path / "header.csv"
    header_only.write_text("\n".join(line for line in lines if line.startswith("#") or line.startswith("t ")) + "\n")
    capsys.readouterr()
    assert main(["identify", str(header_only), "--run", str(run_copy), "--out", str(tmp_path / "fit.toml")]) == 2
    _one_line(capsys.readouterr().err, str(header_only), "no data rows")
    assert not (tmp_path / "fit.toml").exists()


@pytest.mark.parametrize("noise", ["tension_sd_N=1e308", "joint_step_rad=7", "length_step_m=1e300"])
def test_sensor_noise_beyond_its_range_is_exit_2(noise, run_copy, tmp_path, capsys):
    assert main(["trial", str(run_copy), "--out", str(tmp_path / "log.csv"), "--noise", noise]) == 2
    _one_line(capsys.readouterr().err, f"--noise {noise.partition('=')[0]}", "allowed a number in [0, ")
    assert not (tmp_path / "log.csv").exists()


def test_more_sweep_workers_than_the_cores_take_is_exit_2(tmp_path, capsys):
    sweep = Path(__file__).resolve().parent.parent / "sweeps" / "smoke.toml"
    assert main(["sweep", str(sweep), "--out", str(tmp_path / "out"), "--workers", "1000000"]) == 2
    _one_line(capsys.readouterr().err, "--workers 1000000", "local worker processes per CPU core")
    assert not (tmp_path / "out").exists()


def test_a_urdf_the_parser_refuses_is_one_line_with_the_parsers_reason(tmp_path, capfd):
    (tmp_path / "arm.urdf").write_text(dual_arm_urdf().replace('link="left/ee"', 'link="left/nowhere"'))
    scenario = tmp_path / "arm.toml"
    scenario.write_text('description = "x"\nrobot = "arm.urdf"\n[goal.left]\njoints = [0, 0, 0, 0, 0, 0.1]\n')
    assert main(["plan", str(scenario), "--out", str(tmp_path / "out")]) == 2
    _one_line(capfd.readouterr().err, str(scenario), "robot = 'arm.urdf'", "the parser:", "left/nowhere")
    assert not (tmp_path / "out").exists()


def test_retime_waypoints_that_do_not_leave_the_start_name_the_file(tmp_path, capsys):
    waypoints = tmp_path / "still.toml"
    waypoints.write_text(TWO_LINK.replace("[start]", "waypoints = [[0.1, 0.1]]\n[start]"))
    assert main(["retime", str(waypoints), "--out", str(tmp_path / "out")]) == 2
    _one_line(capsys.readouterr().err, str(waypoints), "waypoints", "the path has no length", "allowed")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("argv", [["sweep", "s.toml", "--out", "o", "--workers", "abc"], ["summary", "extra"],
                                  ["trial", "run", "--out", "l.csv", "--seed", "1e3"], ["bogus"]])
def test_usage_errors_are_one_line_on_stderr(argv, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    _one_line(capsys.readouterr().err, "error:", "--help")
    assert list(tmp_path.iterdir()) == []


def test_a_trial_rig_beyond_what_a_scenario_allows_is_exit_2_and_a_stopped_trial_is_exit_1(run_copy, tmp_path,
                                                                                             capsys):
    """``--rig`` values keep to the ranges of a scenario's ``[rig]``; a rig the simulation cannot
    finish on writes its log up to the stop and says so (exit 1: the trial failed)."""
    run = run_copy
    assert main(["trial", str(run), "--out", str(tmp_path / "huge.csv"), "--rig", "pulley_friction_N=1e308"]) == 2
    err = capsys.readouterr().err
    assert "pulley_friction_N" in err and "<= 50" in err and not (tmp_path / "huge.csv").exists()
    assert main(["trial", str(run), "--out", str(tmp_path / "biased.csv"), "--rig", "sensor_bias_N=20"]) == 1
    out = capsys.readouterr().out   # 20 N too much on every wire: the arm drifts until a suspension arm cannot follow
    assert "the simulated rig did not finish the trial: t = " in out and "suspension" in out
    assert (tmp_path / "biased.csv").exists()


def test_a_warning_during_a_command_is_one_line(monkeypatch, capsys):
    """The physics layer warns where it falls back to a slower backend; the command line shows it as one line."""
    import warnings

    import planner.cli.commands as commands
    from planner.cli import main

    def warning_summary(args):
        warnings.warn("compiled simulation backend unavailable, running backend='numeric': test\nsecond line",
                      RuntimeWarning, stacklevel=2)
        return 0
    monkeypatch.setattr(commands, "summary_command", warning_summary)
    assert main(["summary"]) == 0
    assert capsys.readouterr().err == ("spacebed: warning: compiled simulation backend unavailable, running "
                                       "backend='numeric': test second line\n")
