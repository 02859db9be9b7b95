"""Damaged run folders and random command lines: exit 0, 1 or 2 naming the file and the key or array,
never a traceback.  One small real run folder (two-link-point-to-point) is planned per session."""

from __future__ import annotations

import io
import json
import shutil
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager, redirect_stderr, redirect_stdout
from pathlib import Path

import numpy as np
import pytest
from hypothesis import event, given, settings
from hypothesis import strategies as st

from planner.cli import main
from planner.output import MARKER
from planner.problem import load_scenario

SCENARIO = "two-link-point-to-point"
ARRAYS = ("knot_t", "knot_q", "knot_v", "knot_a", "ocp_decision", "ocp_lam_x", "ocp_lam_g")
"""The arrays of plan.npz that loading a plan reads."""


class Reached(BaseException):
    """Raised by a stub where the real work would start (not an Exception: main() lets it through)."""


def reached(*_args: object, **_kwargs: object) -> None:
    raise Reached


@pytest.fixture(scope="session")
def real_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("real") / "run"
    assert main(["plan", SCENARIO, "--out", str(folder), "--no-plots"]) == 0
    return folder


def run_cli(argv: list[str]) -> tuple[int | str, str]:
    """main(argv) in-process: its exit code (or "reached" where a stub stopped it) and all it printed."""
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        try:
            code: int | str = main(argv)
        except Reached:
            code = "reached"
    return code, out.getvalue() + err.getvalue()


@contextmanager
def damaged_copy(real_run: Path) -> Iterator[Path]:
    with tempfile.TemporaryDirectory() as scratch:
        copy = Path(scratch) / "run"
        shutil.copytree(real_run, copy)
        yield copy


def rewrite_plan(folder: Path, change: Callable[[dict[str, np.ndarray]], object], pickle: bool = False) -> None:
    with np.load(folder / "plan.npz", allow_pickle=False) as data:
        arrays = {name: data[name] for name in data.files}
    change(arrays)
    np.savez(folder / "plan.npz", allow_pickle=pickle, **arrays)


def rewrite_report(folder: Path, change: Callable[[dict[str, object]], object]) -> None:
    report = json.loads((folder / "report.json").read_text())
    change(report)
    (folder / "report.json").write_text(json.dumps(report))


def commands(folder: Path, scratch: Path, warm_scenario: str | None = SCENARIO) -> list[list[str]]:
    """The three ways into planner.run.load_plan; no warm start where ``warm_scenario`` is None
    (damage to the scenario, which a warm start does not read)."""
    return [["verify", str(folder)],
            ["retime", str(folder), "--out", str(scratch / "retimed"), "--no-plots"],
            *([["plan", warm_scenario, "--out", str(scratch / "planned"), "--no-plots", "--warm-start", str(folder)]]
              if warm_scenario else [])]


def report_damage(key: str, value: object) -> Callable[[Path], object]:
    def damage(folder: Path) -> None:
        def change(report: dict[str, object]) -> None:
            *parents, leaf = key.split(".")
            node: dict[str, object] = report
            for parent in parents:
                node = node[parent]  # type: ignore[assignment]
            if value is DROP:
                del node[leaf]
            else:
                node[leaf] = value
        rewrite_report(folder, change)
    return damage


def plan_damage(change: Callable[[dict[str, np.ndarray]], object], pickle: bool = False) -> Callable[[Path], object]:
    return lambda folder: rewrite_plan(folder, change, pickle)


def write(name: str, content: bytes) -> Callable[[Path], object]:
    return lambda folder: (folder / name).write_bytes(content)


def truncate(fraction: float) -> Callable[[Path], object]:
    def damage(folder: Path) -> None:
        data = (folder / "plan.npz").read_bytes()
        (folder / "plan.npz").write_bytes(data[:int(len(data) * fraction)])
    return damage


def set_array(name: str, make: Callable[[np.ndarray], np.ndarray]) -> Callable[[dict[str, np.ndarray]], object]:
    def change(arrays: dict[str, np.ndarray]) -> None:
        arrays[name] = make(arrays[name])
    return change


def nan_at_end(array: np.ndarray, value: float = np.nan) -> np.ndarray:
    changed = array.astype(float)
    changed.flat[-1] = value
    return changed


DROP = object()

DAMAGE: dict[str, tuple[Callable[[Path], object], str, str]] = {
    "report-not-json": (write("report.json", b'{"status": "ok",'), "report.json", "not JSON"),
    "report-binary": (write("report.json", bytes(range(256))), "report.json", "not JSON"),
    "report-a-list": (write("report.json", b"[1, 2]"), "report.json", "a JSON object expected, found a JSON list"),
    "report-no-status": (report_damage("status", DROP), "report.json", "status: one of failed, infeasible, ok"),
    "report-status-type": (report_damage("status", 3), "report.json", "status: one of"),
    "report-scenario-text": (report_damage("scenario", "x"), "report.json", "scenario: an object (the resolved"),
    "report-no-scenario-name": (report_damage("scenario.name", DROP), "report.json", "name = <missing>"),
    "report-overrides-numbers": (report_damage("scenario.overrides", [1]), "report.json", "KEY=VALUE strings"),
    "report-knots-of-scenario": (report_damage("scenario.knots", "many"), "report.json", "knots = 'many'"),
    "report-no-solver": (report_damage("solver", DROP), "report.json", "solver: an object"),
    "report-iterations-text": (report_damage("solver.iterations", "many"), "report.json",
                               "solver.iterations: a whole number >= 0 expected, found 'many'"),
    "report-knots-bool": (report_damage("knots", True), "report.json", "knots: a whole number >= 1"),
    "report-duration-text": (report_damage("duration_s", "3"), "report.json", "duration_s: a duration in s"),
    "report-duration-disagrees": (report_damage("duration_s", 4.0), "report.json",
                                  "the two files do not belong together"),
    "report-another-robot": (report_damage("scenario", load_scenario("single-arm-reach").to_dict()),
                             "plan.npz", "a plan of another robot"),
    "npz-empty": (write("plan.npz", b""), "plan.npz", "not a NumPy .npz archive"),
    "npz-text": (write("plan.npz", b"plan: yes\n"), "plan.npz", "not a NumPy .npz archive"),
    "npz-truncated": (truncate(0.5), "plan.npz", "not a NumPy .npz archive"),
    "npz-no-knot_q": (plan_damage(lambda a: a.pop("knot_q")), "plan.npz", "no array 'knot_q'"),
    "npz-knot_q-column": (plan_damage(set_array("knot_q", lambda x: x[:, :1])), "plan.npz",
                          "'knot_q' has 1 columns; the scenario's robot has 2 configuration coordinates"),
    "npz-knot_v-rows": (plan_damage(set_array("knot_v", lambda x: x[:-2])), "plan.npz",
                        "'knot_v' has shape (29, 2); (31, n) expected"),
    "npz-knot_a-3d": (plan_damage(set_array("knot_a", lambda x: x[None])), "plan.npz",
                      "'knot_a' has shape (1, 30, 2); 2 dimension(s) expected"),
    "npz-knot_t-nan": (plan_damage(set_array("knot_t", nan_at_end)), "plan.npz",
                       "'knot_t' holds NaN or inf (at index (30,)); finite values expected"),
    "npz-knot_q-inf": (plan_damage(set_array("knot_q", lambda x: nan_at_end(x, np.inf))), "plan.npz",
                       "'knot_q' holds NaN or inf (at index (30, 1))"),
    "npz-object-array": (plan_damage(set_array("knot_a", lambda x: x.astype(object)), pickle=True), "plan.npz",
                         "'knot_a' cannot be read"),
    "npz-text-array": (plan_damage(set_array("knot_t", lambda x: x.astype(str))), "plan.npz",
                       "'knot_t' holds <U"),
    "npz-time-backwards": (plan_damage(set_array("knot_t", lambda x: x[::-1].copy())), "plan.npz",
                           "increasing knot times"),
    "npz-lam_x-size": (plan_damage(set_array("ocp_lam_x", lambda x: x[:-1])), "plan.npz",
                       "'ocp_lam_x' has 245 values; one per decision variable (246) expected"),
    "npz-lam_g-alone": (plan_damage(lambda a: a.pop("ocp_lam_x")), "plan.npz", "come together"),
}


SCENARIO_DAMAGE = {"report-no-scenario-name", "report-overrides-numbers", "report-knots-of-scenario"}
"""Damage to the resolved scenario: verify and retime read it, a warm start does not."""


@pytest.mark.parametrize("case", list(DAMAGE))
def test_a_damaged_run_folder_is_exit_2_naming_the_file_and_what_is_expected(real_run, tmp_path, case):
    damage, file_name, words = DAMAGE[case]
    warm = {"report-another-robot": "single-arm-reach"}.get(case, None if case in SCENARIO_DAMAGE else SCENARIO)
    with damaged_copy(real_run) as folder:
        damage(folder)
        for argv in commands(folder, tmp_path, warm):
            code, printed = run_cli(argv)
            assert code == 2, (argv[0], printed)
            assert f"{folder}/{file_name}" in printed and words in printed, (argv[0], printed)
            assert "Traceback" not in printed
    assert list(tmp_path.iterdir()) == []


def test_the_undamaged_copy_verifies(real_run):
    with damaged_copy(real_run) as folder:
        code, printed = run_cli(["verify", str(folder)])
    assert code == 0 and "every limit holds" in printed


@settings(max_examples=30)
@given(content=st.binary(max_size=600))
def test_random_bytes_as_report_json(real_run, content):
    with damaged_copy(real_run) as folder:
        (folder / "report.json").write_bytes(content)
        code, printed = run_cli(["verify", str(folder)])
    assert code == 2 and f"{folder}/report.json" in printed and "Traceback" not in printed


@settings(max_examples=30)
@given(content=st.binary(max_size=600) | st.binary(min_size=1).map(lambda b: b"PK\x03\x04" + b))
def test_random_bytes_as_plan_npz(real_run, content):
    with damaged_copy(real_run) as folder:
        (folder / "plan.npz").write_bytes(content)
        code, printed = run_cli(["verify", str(folder)])
    assert code == 2 and f"{folder}/plan.npz" in printed and "Traceback" not in printed


def _shape_change(array: np.ndarray, how: int) -> np.ndarray:
    if array.ndim == 1:
        return array.reshape((1, -1) if how % 2 else (-1, 1))
    return [array[:-1], array[:, :-1], array[None]][how % 3]


DAMAGE_KINDS = st.one_of(
    st.tuples(st.just("truncate"), st.floats(0.0, 0.999)),
    st.tuples(st.just("drop"), st.sampled_from(ARRAYS)),
    st.tuples(st.just("shape"), st.sampled_from(ARRAYS), st.integers(0, 5)),
    st.tuples(st.just("nan"), st.sampled_from(ARRAYS), st.integers(0, 10**6), st.sampled_from([np.nan, np.inf])),
)


@settings(max_examples=30)
@given(damage=DAMAGE_KINDS)
def test_random_damage_to_a_real_run_folder(real_run, damage):
    with damaged_copy(real_run) as folder:
        kind, *detail = damage
        if kind == "truncate":
            truncate(detail[0])(folder)
        elif kind == "drop":
            rewrite_plan(folder, lambda arrays: arrays.pop(detail[0]))
        elif kind == "shape":
            rewrite_plan(folder, set_array(detail[0], lambda x: _shape_change(x, detail[1])))
        else:
            def insert(x: np.ndarray) -> np.ndarray:
                changed = x.astype(float)
                changed.flat[detail[1] % changed.size] = detail[2]
                return changed
            rewrite_plan(folder, set_array(detail[0], insert))
        code, printed = run_cli(["verify", str(folder)])
    assert code == 2 and f"{folder}/plan.npz" in printed and "Traceback" not in printed


# --- random command lines ------------------------------------------------------------------------


@pytest.fixture(scope="module")
def cli_sandbox(real_run: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A current folder with sentinels, a copy of the real run, a foreign folder, a bad TOML."""
    work = tmp_path_factory.mktemp("sandbox")
    (work / "keep.txt").write_text("precious")
    (work / "notes").mkdir()
    (work / "notes" / "deep.txt").write_text("also precious")
    shutil.copytree(real_run, work / "run")
    (work / "bad.toml").write_text("duration = [")
    (work / "a-file.txt").write_text("a file that export-urdf --force may replace")
    return work


def _sentinels(work: Path) -> None:
    assert (work / "keep.txt").read_text() == "precious"
    assert (work / "notes" / "deep.txt").read_text() == "also precious"
    assert (work / "run" / MARKER).is_file() and (work / "run" / "plan.npz").is_file()


OUTS = [".", "", "..", "fresh", "fresh/deeper", "a-file.txt", "notes", "run", "/proc/x", "x" * 300, "robot.urdf"]
FRESH = ["fresh", "fresh/deeper", "new-run"]
RUNS = ["run", "notes", "a-file.txt", "missing", ".", "", "bad.toml"]
TEXT = st.text(alphabet=st.characters(codec="utf-8", exclude_characters="\0"), max_size=12)


def _words(words: list[str], likely: list[str] | None = None) -> st.SearchStrategy[str]:
    """Mostly one of ``words`` (``likely`` as often as all the others), sometimes random text."""
    known = st.sampled_from(words)
    return st.one_of(known, st.sampled_from(likely) if likely else known, known, TEXT)


def _command_line(positional: list[st.SearchStrategy[str]], options: dict[str, st.SearchStrategy[str] | None],
                  required: dict[str, st.SearchStrategy[str]] | None = None) -> st.SearchStrategy[list[str]]:
    """Positional words, the required options, then options (with a value where they take one)
    in random number and order, sometimes a stray word: mostly well-formed, so that most
    examples get past argparse."""

    def with_value(name: str, value: st.SearchStrategy[str] | None) -> st.SearchStrategy[list[str]]:
        return st.just([name]) if value is None else value.map(lambda v: [name, v])

    chosen = [with_value(name, value) for name, value in options.items()]
    musts = [with_value(name, value) for name, value in (required or {}).items()]
    stray: st.SearchStrategy[list[str]] = st.one_of(
        st.just([]), st.just([]), st.just([]), st.lists(_words(["--bogus", "-h", "extra"]), min_size=1, max_size=1))
    flags = st.lists(st.one_of(chosen), max_size=4) if chosen else st.just([])

    def join(parts: tuple[tuple[str, ...], tuple[list[str], ...], list[list[str]], list[str]]) -> list[str]:
        head, need, given, extra = parts
        return [*head, *(w for pair in need for w in pair), *(w for pair in given for w in pair), *extra]

    return st.tuples(st.tuples(*positional), st.tuples(*musts), flags, stray).map(join)


ARGUMENTS = {
    "plan": _command_line([_words(["single-arm-reach", "missing", "bad.toml", "run"], [SCENARIO])],
                          {"--force": None, "--tracking": None, "--no-plots": None,
                           "--set": _words(["knots=abc", "duration=5", "limits.torque_scale=2", "colour=red",
                                            "knots", "=1"]),
                           "--warm-start": _words(RUNS, ["run"])}, {"--out": _words(OUTS, FRESH)}),
    "verify": _command_line([_words(RUNS, ["run"])], {"--tracking": None}),
    "retime": _command_line([_words(RUNS, ["run"])], {"--force": None, "--no-plots": None},
                            {"--out": _words(OUTS, FRESH)}),
    "study": _command_line([_words(["fig09", "fig11", "nope"])], {"--out": _words(OUTS, FRESH)}),
    "export-urdf": _command_line([], {"--force": None}, {"--out": _words(OUTS, FRESH)}),
    "scenarios": _command_line([], {}),
    "summary": _command_line([], {}),
}


def _random_command_line(cli_sandbox: Path, argv: list[str]) -> None:
    with pytest.MonkeyPatch.context() as patch:
        patch.chdir(cli_sandbox)
        for stub in ("planner.pipeline.build_ocp", "planner.verify.verify", "studies.run_study"):
            patch.setattr(stub, reached)
        code, printed = run_cli(argv)
    event(f"exit {code}")
    assert code in (0, 1, 2, "reached"), (argv, printed)
    assert "Traceback" not in printed, (argv, printed)
    _sentinels(cli_sandbox)


@pytest.mark.parametrize("command", list(ARGUMENTS))
def test_random_command_lines_exit_0_1_or_2(cli_sandbox, command):
    @settings(max_examples=30)
    @given(rest=ARGUMENTS[command])
    def check(rest: list[str]) -> None:
        _random_command_line(cli_sandbox, [command, *rest])

    check()


@settings(max_examples=25)
@given(argv=st.lists(TEXT | st.sampled_from(list(ARGUMENTS) + ["--help", "-h", "--out"]), max_size=4))
def test_random_words_as_a_command_line(cli_sandbox, argv):
    _random_command_line(cli_sandbox, argv)
