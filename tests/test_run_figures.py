"""studies/run_figures.py: every figure of a planned run at once is what the figures one by one are, and a
bad run folder or a failing figure is an error with nothing left behind (the forked jobs themselves:
tests/test_lanes.py)."""

from __future__ import annotations

import shutil
from functools import partial
from pathlib import Path

import pytest

from planner.cli import main as spacebed
from planner.errors import InputError
from studies.run_figures import write_run_figures
from studies.run_plots import FIGURE_NAMES, FIGURES
from studies.view import write_view

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _raise(error: Exception, *_args: object) -> None:
    raise error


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
