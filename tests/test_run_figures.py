"""studies/run_figures.py: jobs drawn in forked processes give their results in order, and their errors
come back with their own type once every started job has ended; every figure of a planned run at once is
what the figures one by one are."""

from __future__ import annotations

import shutil
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path

import pytest

from planner.cli import main as spacebed
from planner.errors import InputError, ScenarioError
from studies.run_figures import in_processes, write_run_figures
from studies.run_plots import FIGURE_NAMES, FIGURES
from studies.view import write_view

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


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


@pytest.fixture(scope="module")
def two_link(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("figures") / "two-link"
    assert spacebed(["plan", "two-link-point-to-point", "--out", str(out), "--no-plots"]) == 0
    return out


def test_every_figure_of_a_run_at_once(two_link: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    shutil.copytree(two_link, run)
    paths = write_run_figures(run)
    assert paths == [run / "figures" / f"{name}.png" for name in (*FIGURE_NAMES, "snapshot")] + [run / "view.html"]
    for path in paths[:-1]:
        assert path.read_bytes().startswith(PNG_SIGNATURE), path
    page = paths[-1].read_bytes()
    assert write_view(run, tmp_path / "alone.html").read_bytes() == page, "the shared scene gives the same page"


def test_a_bad_run_folder_is_an_input_error_before_anything_is_drawn(two_link: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    shutil.copytree(two_link, run)
    (run / "verification.npz").unlink()
    with pytest.raises(InputError, match="no verification.npz"):
        write_run_figures(run)
    assert not (run / "figures").exists()


@pytest.mark.parametrize(("error", "code"), [(InputError("figures/torques.png: cannot be written"), 2),
                                             (ZeroDivisionError("injected fault"), 3)], ids=["input", "internal"])
def test_a_figure_that_fails_in_its_process_fails_the_command(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                              error: Exception, code: int) -> None:
    """The exit code is the error's (2 for an InputError, 3 otherwise) and no run folder is left."""
    monkeypatch.setenv("SPACEBED_CACHE", str(tmp_path / "cache"))
    monkeypatch.setitem(FIGURES, "torques", partial(_raise, error))
    assert spacebed(["plan", "two-link-point-to-point", "--out", str(tmp_path / "run")]) == code
    assert not (tmp_path / "run").exists()
