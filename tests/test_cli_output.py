"""The CLI never destroys data: output paths checked before any work, atomic writers, the run marker."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import planner.output as output
from planner.cli import main
from planner.errors import InputError
from planner.output import MARKER, check_out_dir, read_marker, remove_leftovers, write_file, write_folder

SCENARIO = "two-link-point-to-point"


class Reached(BaseException):
    """Raised by a stub where the real work would start: not an Exception, so main() lets it through."""


def reached(*_args: object, **_kwargs: object) -> None:
    raise Reached


@pytest.fixture
def sandbox(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """The current folder: a tmp folder with sentinel files that every test checks survive."""
    work = tmp_path / "work"
    (work / "notes").mkdir(parents=True)
    (work / "keep.txt").write_text("precious")
    (work / "notes" / "deep.txt").write_text("also precious")
    monkeypatch.chdir(work)
    kernels = os.environ.get("SPACEBED_CACHE") or str(Path.home() / ".cache" / "spacebed")
    monkeypatch.setenv("SPACEBED_CACHE", kernels)   # the warm kernel cache, though HOME moves
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    (tmp_path / "home").mkdir()
    return work


def sentinels_survive(work: Path) -> bool:
    return ((work / "keep.txt").read_text() == "precious"
            and (work / "notes" / "deep.txt").read_text() == "also precious")


def dead_pid() -> int:
    """The pid of a process that has exited."""
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


@pytest.mark.parametrize("out", [".", "", "..", "../..", "/", "~", "./.", "notes/.."])
@pytest.mark.parametrize("command", ["plan", "retime"])
def test_force_never_replaces_the_current_folder_its_ancestors_or_home(sandbox, capsys, monkeypatch, out, command):
    monkeypatch.setattr("planner.pipeline.build_ocp", reached)
    target = str(Path.home()) if out == "~" else out
    for folder in (sandbox, sandbox.parent, Path.home()):   # marked as run folders: only the protection refuses
        (folder / MARKER).write_text(json.dumps({"tool": "spacebed", "kind": "plan"}))
    argv = [command, SCENARIO if command == "plan" else "notes", "--out", target, "--force"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert f"--out {target}" in err or f"--out {target!r}" in err
    assert "spacebed never replaces it" in err or "an empty path" in err
    assert sentinels_survive(sandbox)
    assert sorted(p.name for p in sandbox.iterdir()) == [MARKER, "keep.txt", "notes"]


def test_destructive_force_in_a_subprocess_leaves_every_file(sandbox):
    for out in (".", ""):
        done = subprocess.run([sys.executable, "-m", "planner", "plan", SCENARIO, "--out", out, "--force",
                               "--no-plots"], capture_output=True, text=True, timeout=120)
        assert done.returncode == 2, done.stderr
        assert "--out" in done.stderr and "Traceback" not in done.stderr + done.stdout
    assert sentinels_survive(sandbox)


@pytest.mark.parametrize(("make", "words"), [
    (lambda p: p.write_text("data"), "is a file of 4 bytes, not a folder"),
    (lambda p: (p.mkdir(), (p / "mine.txt").write_text("x")), "spacebed did not write"),
    (lambda p: (p.mkdir(), (p / MARKER).write_text("not json")), "spacebed did not write"),
    (lambda p: p.symlink_to(p.parent / "notes"), "symbolic link"),
], ids=["file", "foreign-folder", "bad-marker", "symlink"])
def test_force_replaces_only_a_marked_run_folder(sandbox, capsys, monkeypatch, make, words):
    monkeypatch.setattr("planner.pipeline.build_ocp", reached)
    target = sandbox / "target"
    make(target)
    before = sorted(str(p) for p in sandbox.rglob("*"))
    assert main(["plan", SCENARIO, "--out", str(target), "--force"]) == 2
    err = capsys.readouterr().err
    assert f"--out {target}" in err and words in err
    assert sorted(str(p) for p in sandbox.rglob("*")) == before and sentinels_survive(sandbox)


@pytest.mark.parametrize(("out", "words"), [
    ("/proc/spacebed-run", "under /proc"),
    ("/sys/spacebed-run", "under /sys"),
    ("keep.txt/run", "keep.txt is a file of 8 bytes, not a folder"),
    ("x" * 300, "is 300 bytes long; at most 255"),
    ("deep/" + "y" * 256 + "/run", "is 256 bytes long"),
])
@pytest.mark.parametrize("command", ["plan", "retime", "study", "export-urdf"])
def test_bad_output_locations_fail_before_any_work(sandbox, capsys, monkeypatch, out, words, command):
    for stub in ("planner.problem.load_scenario", "planner.retime.run_retime", "studies.run_study",
                 "dynamics.robot.dual_arm_urdf"):
        monkeypatch.setattr(stub, reached)
    argv = {"plan": ["plan", SCENARIO], "retime": ["retime", "notes"], "study": ["study", "fig09"],
            "export-urdf": ["export-urdf"]}[command] + ["--out", out]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert f"--out {out}" in err and words in err
    assert sorted(p.name for p in sandbox.iterdir()) == ["keep.txt", "notes"]


def test_a_run_folder_carries_the_marker_and_is_replaced_only_with_force(sandbox, capsys):
    run = sandbox / "runs" / "first"
    assert main(["plan", SCENARIO, "--out", str(run), "--no-plots"]) == 0
    marker = json.loads((run / MARKER).read_text())
    assert marker["tool"] == "spacebed" and marker["kind"] == "plan" and marker["version"]
    assert oct(run.stat().st_mode & 0o777) != oct(0o700)   # not the private mode of a staging folder
    capsys.readouterr()
    assert main(["plan", SCENARIO, "--out", str(run), "--no-plots"]) == 2
    assert "holds a spacebed plan run; pass --force" in capsys.readouterr().err
    (run / "report.json").write_text("{}")
    assert main(["plan", SCENARIO, "--out", str(run), "--no-plots", "--force"]) == 0
    assert json.loads((run / "report.json").read_text())["status"] == "ok"
    assert sorted(p.name for p in run.parent.iterdir()) == ["first"]   # no staging left behind
    assert sentinels_survive(sandbox)


def test_an_empty_folder_needs_force(sandbox, capsys, monkeypatch):
    monkeypatch.setattr("planner.pipeline.build_ocp", reached)
    (sandbox / "empty").mkdir()
    assert main(["plan", SCENARIO, "--out", "empty"]) == 2
    assert "--out empty: is an empty folder; pass --force" in capsys.readouterr().err
    with pytest.raises(Reached):
        main(["plan", SCENARIO, "--out", "empty", "--force"])


def test_export_urdf_replaces_a_file_only_with_force_and_never_a_folder(sandbox, capsys):
    assert main(["export-urdf", "--out", "robot.urdf"]) == 0
    first = (sandbox / "robot.urdf").read_text()
    assert "<robot" in first
    capsys.readouterr()
    assert main(["export-urdf", "--out", "robot.urdf"]) == 2
    assert "--out robot.urdf: exists (a file of" in capsys.readouterr().err
    (sandbox / "robot.urdf").write_text("old")
    assert main(["export-urdf", "--out", "robot.urdf", "--force"]) == 0
    assert (sandbox / "robot.urdf").read_text() == first
    assert main(["export-urdf", "--out", "notes", "--force"]) == 2
    assert "--out notes: is a folder" in capsys.readouterr().err
    assert main(["export-urdf", "--out", "new/sub/robot.urdf"]) == 0
    assert sorted(p.name for p in sandbox.iterdir()) == ["keep.txt", "new", "notes", "robot.urdf"]
    assert sorted(p.name for p in (sandbox / "new" / "sub").iterdir()) == ["robot.urdf"]
    assert sentinels_survive(sandbox)


def test_a_failing_writer_leaves_the_old_folder_and_nothing_else(sandbox):
    out = sandbox / "run"
    write_folder(out, "test", lambda staging: (staging / "a.txt").write_text("old"), force=False)

    def broken(staging: Path) -> None:
        (staging / "a.txt").write_text("new")
        raise RuntimeError("disk on fire")

    with pytest.raises(RuntimeError, match="disk on fire"):
        write_folder(out, "test", broken, force=True)
    assert (out / "a.txt").read_text() == "old" and read_marker(out)["kind"] == "test"
    assert sorted(p.name for p in sandbox.iterdir()) == ["keep.txt", "notes", "run"]
    with pytest.raises(InputError, match="--out"):
        write_file(sandbox / "notes", "text", force=True)
    assert sorted(p.name for p in sandbox.iterdir()) == ["keep.txt", "notes", "run"]


def test_a_full_disk_is_an_input_error_naming_out(sandbox):
    def full(staging: Path) -> None:
        raise OSError(28, "No space left on device", str(staging / "plan.npz"))

    with pytest.raises(InputError, match=r"--out run: cannot write: No space left on device"):
        write_folder("run", "test", full, force=False)
    assert sorted(p.name for p in sandbox.iterdir()) == ["keep.txt", "notes"]


def test_the_swap_without_renameat2_renames_aside(sandbox, monkeypatch):
    monkeypatch.setattr(output, "_rename2", lambda source, target, flags: False)
    out = sandbox / "run"
    for generation in ("one", "two", "three"):
        write_folder(out, "test", lambda staging, g=generation: (staging / "g.txt").write_text(g), force=True)
        assert (out / "g.txt").read_text() == generation
        assert sorted(p.name for p in sandbox.iterdir()) == ["keep.txt", "notes", "run"]
    with pytest.raises(InputError, match="holds a spacebed test run"):
        write_folder(out, "test", lambda staging: None, force=False)


def test_check_out_dir_re_checks_before_the_swap(sandbox):
    out = sandbox / "run"
    write_folder(out, "test", lambda staging: None, force=False)

    def steal(staging: Path) -> None:   # while writing, somebody else's data appears there
        (out / MARKER).unlink()
        (out / "theirs.txt").write_text("theirs")

    with pytest.raises(InputError, match="spacebed did not write"):
        write_folder(out, "test", steal, force=True)
    assert (out / "theirs.txt").read_text() == "theirs"
    assert sorted(p.name for p in sandbox.iterdir()) == ["keep.txt", "notes", "run"]


def test_leftovers_are_removed_only_of_dead_writers_of_the_same_target_and_kind(sandbox):
    dead, alive = dead_pid(), os.getppid()
    names = {
        f".run.spacebed-run.{dead}.abc123de": False,       # removed: dead writer, same target, same kind
        f".run.spacebed-run.{dead}.abc123de-old": False,   # removed: the fallback's aside folder
        f".run.spacebed-run.{alive}.abc123de": True,       # a live writer's
        f".run.spacebed-file.{dead}.abc123de": True,       # another kind
        f".other.spacebed-run.{dead}.abc123de": True,      # another target
        ".run.abc123de": True,                             # not recognisably ours
        ".run.spacebed-run.notes": True,
    }
    for name in names:
        (sandbox / name).mkdir()
        (sandbox / name / "f.txt").write_text("x")
    removed = remove_leftovers(sandbox / "run", "run")
    assert sorted(p.name for p in removed) == sorted(n for n, keep in names.items() if not keep)
    assert {p.name for p in sandbox.iterdir()} == {"keep.txt", "notes"} | {n for n, keep in names.items() if keep}


def test_check_out_dir_returns_the_real_path(sandbox):
    assert check_out_dir("notes/../fresh", force=False) == sandbox.resolve() / "fresh"
    assert not (sandbox / "fresh").exists()   # checking creates nothing
