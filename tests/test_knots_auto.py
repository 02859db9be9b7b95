"""``knots = "auto"``: the default of a scenario file; ``spacebed plan`` chooses the grid, certifies
it and names it in report.json; ``verify`` and ``retime`` read the run back; bad values exit 2
naming the file, the key, the value and what is allowed."""

from __future__ import annotations

import functools
import json
from pathlib import Path
from typing import Any

import pytest

from planner.cli import main
from planner.errors import ScenarioError
from planner.problem import KNOT_CANDIDATES, load_scenario
from planner.setup import make_setup

TWO_LINK = 'description = "two-link, grid chosen"\nrobot = "two-link"\nduration = 3.0\n'
GOAL = '[goal.arm]\njoints = [-0.32, 0.78]\n'
WAYPOINT = "[0.1, 0.2]"


def plan(tmp_path: Path, scenario: str, *options: str) -> tuple[int, dict[str, Any]]:
    """``spacebed plan SCENARIO --out tmp_path/run --no-plots OPTIONS``: its exit code and report.json."""
    run = tmp_path / "run"
    code = main(["plan", scenario, "--out", str(run), "--no-plots", *options])
    return code, json.loads((run / "report.json").read_text())


def test_a_scenario_without_knots_plans_on_the_grid_it_chooses(tmp_path: Path,
                                                                capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "two-link.toml"
    path.write_text(TWO_LINK + GOAL)
    code, report = plan(tmp_path, str(path))
    out = capsys.readouterr().out
    choice = report["knots_choice"]
    assert code == 0 and report["status"] == "ok" and report["scenario"]["knots"] == "auto"
    assert choice["certified"] and choice["knots"] == report["knots"] in KNOT_CANDIDATES
    assert choice["tried"][-1]["knots"] == choice["knots"] and choice["tried"][-1]["certified"]
    assert choice["end_tolerance_m"] == pytest.approx(0.1 * report["scenario"]["limits"]["fidelity_ee_m"])
    assert choice["end_tolerance_rad"] == pytest.approx(0.1 * report["scenario"]["limits"]["fidelity_rad"])
    assert (f"[2/5] grid chosen: {choice['knots']} knots (certified on the 1 ms grid; {len(choice['tried'])} "
            "grid(s) tried") in out


def test_set_knots_auto_runs_verify_and_retime_back(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, report = plan(tmp_path, "two-link-point-to-point", "--set", "knots=auto")
    assert code == 0 and report["scenario"]["knots"] == "auto" and report["scenario"]["overrides"] == ["knots=auto"]
    run = tmp_path / "run"
    assert main(["verify", str(run)]) == 0
    assert main(["retime", str(run), "--out", str(tmp_path / "retimed"), "--no-plots"]) == 0
    assert json.loads((tmp_path / "retimed" / "report.json").read_text())["scenario"]["knots"] == "auto"
    capsys.readouterr()
    assert main(["plan", "two-link-point-to-point", "--set", "knots=auto", "--warm-start", str(run),
                 "--out", str(tmp_path / "warm")]) == 2
    err = capsys.readouterr().err
    assert f"--warm-start {run}: " in err and f"--set knots={report['knots']}" in err
    assert not (tmp_path / "warm").exists()


def test_a_grid_that_does_not_certify_is_refined(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A 10 µm end tolerance: the coarsest grids end too far from the targets, a finer one is chosen."""
    code, report = plan(tmp_path, "dual-arm-reach", "--set", "knots=auto", "--set", "limits.fidelity_ee_m=0.0001")
    out = capsys.readouterr().out
    tried = report["knots_choice"]["tried"]
    assert code == 0 and len(tried) > 1 and report["knots"] == tried[-1]["knots"] > tried[0]["knots"]
    assert [entry["certified"] for entry in tried] == [False] * (len(tried) - 1) + [True]
    for entry in tried[:-1]:
        assert "end effector" in entry["message"]
        assert f"      {entry['knots']} knots not certified: {entry['message']}" in out


def test_when_no_grid_certifies_the_last_is_certified_as_usual(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    """An end tolerance no plan meets: the last grid's plan is certified and verified as for a given
    grid; its limits hold, so the run is ok, and report.json says that no grid certified."""
    import planner.knots
    strict = functools.partial(planner.knots.auto_knots, candidates=(4, 5), end_tolerance_rad=-1.0)
    monkeypatch.setattr(planner.knots, "auto_knots", strict)
    code, report = plan(tmp_path, "two-link-point-to-point", "--set", "knots=auto")
    choice = report["knots_choice"]
    assert not choice["certified"] and [entry["knots"] for entry in choice["tried"]] == [4, 5]
    assert all("from its target" in entry["message"] for entry in choice["tried"])
    assert report["knots"] == 5 and "certification" in report
    assert (code, report["status"]) == (0, "ok") and all(limit["ok"] for limit in report["limits"].values())
    assert "grid chosen: 5 knots (none certified, the last kept" in capsys.readouterr().out


@pytest.mark.parametrize(("line", "key", "shown", "allowed"), [
    ('knots = "fast"\n', "knots", "knots = 'fast'", "an integer in [4, 400] or the string 'auto'"),
    ("knots = 0\n", "knots", "knots = 0", "out of range: allowed an integer in [4, 400] or the string 'auto'"),
    ("duration = 0.03\n", "duration", "duration = 0.03",
     "too short for knots = 'auto' (its coarsest grid: 4 knots): allowed at least 0.04 s"),
], ids=["a word", "zero", "too short for every candidate"])
def test_bad_knots_exit_2_naming_file_key_value_and_allowed(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                            line: str, key: str, shown: str, allowed: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text('description = "x"\nrobot = "two-link"\n' + line + GOAL)
    assert main(["plan", str(path), "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    assert f"{path}: {shown}: " in err and allowed in err and key in shown
    assert not (tmp_path / "run").exists()


def test_auto_allows_as_many_waypoints_as_its_finest_grid_that_fits() -> None:
    """0.05 s allows the grids of 4 and 5 knots: five waypoints load, six do not."""
    loaded = load_scenario("two-link-point-to-point", ["knots=auto", "duration=0.05",
                                                       f"waypoints=[{', '.join([WAYPOINT] * 5)}]"])
    assert loaded.chooses_knots and len(loaded.waypoints) == 5
    with pytest.raises(ScenarioError) as info:
        load_scenario("two-link-point-to-point", ["knots=auto", "duration=0.05",
                                                  f"waypoints=[{', '.join([WAYPOINT] * 6)}]"])
    assert (info.value.file, info.value.key) == ("--set", "waypoints")
    assert "6 waypoints: allowed a non-empty list of at most 5 (the finest grid knots = 'auto' may choose" in str(
        info.value)


def test_an_ocp_of_an_auto_scenario_needs_its_grid() -> None:
    from planner.pipeline import build_ocp, ocp_settings
    setup = make_setup(load_scenario("two-link-point-to-point", ["knots=auto"]))
    with pytest.raises(ValueError, match="knots = 'auto': give the number of knots"):
        ocp_settings(setup.scenario)
    assert build_ocp(setup, ocp_settings(setup.scenario, 8)).transcription.layout.knots == 8
