"""``spacebed sweep``: the sweep file's checks, the tasks it expands to, the sandbox's time limit
and crash retry, the task functions, and sweeps run on Dask (synchronous, a local cluster of
two processes, and a scheduler with two workers at an address) giving the same rows; resume
after a killed sweep; the plots of a sweep folder."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import fields, replace
from pathlib import Path

import numpy as np
import pytest

from dynamics.params import TensionLoopParams
from planner.errors import InputError, ScenarioError
from planner.sweep.jobs import Reference, TaskResult
from planner.sweep.results import FIDELITY_KEYS, columns, read_rows
from planner.sweep.run import run_sweep
from planner.sweep.sandbox import Sandbox
from planner.sweep.spec import load_sweep
from planner.sweep.tasks import expand
from planner.sweep.truth import TRUTH_KEYS, TruthDraw, TruthRange

ROOT = Path(__file__).resolve().parent.parent
DASK = Path(sys.executable).with_name("dask")

TWO_LINK = 'scenario = "two-link-point-to-point"\n'
GOALS = '[list]\n"goal.arm.joints" = [[-0.32, 0.78], [-0.2, 0.6]]\n'

MIXED = (TWO_LINK + 'description = "two goals x two limit settings, one of which the scenario refuses"\n'
         'task = "plan"\ntime_limit_s = 120\n' + GOALS +
         '[grid]\n"limits.torque_scale" = [1.0, 0.01]\n"limits.gravity_margin_Nm" = [0.5]\n')
"""Four plan tasks; torque_scale 0.01 with a 0.5 N·m gravity margin leaves no torque, which the
scenario refuses only for the combination: two rows ok, two rows error."""

VERIFY = (TWO_LINK + 'description = "one plan replayed on three drawn rigs"\ntask = "verify"\nseed = 3\ncount = 3\n'
          '[rig_truth]\ndeclared = true\nnatural_frequency_hz = { relative = [-0.1, 0.1] }\n')

TIMING = ("build_time_s", "solve_time_s", "verify_time_s", "task_time_s")


def _sweep(tmp_path: Path, text: str, name: str = "sweep.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def _by_task(out: Path) -> dict[str, dict[str, str]]:
    """The rows of a finished sweep by task, without the timing columns."""
    with (out / "results.csv").open(newline="") as handle:
        return {row["task"]: {k: v for k, v in row.items() if k not in TIMING} for row in csv.DictReader(handle)}


# --- the sweep file -------------------------------------------------------------------------

BAD = [
    ('colour = 1\n', "colour", 1, "unknown key"),
    ('task = "fly"\n', "task", "fly", "allowed one of"),
    ('[grid]\nduration = 3.0\n', 'grid."duration"', 3.0, "non-empty list"),
    ('[grid]\n"limits.torque_scale" = [0.5, 2.0]\n', 'grid."limits.torque_scale"[1]', 2.0, "out of range"),
    ('[grid]\n"limits..x" = [1]\n', 'grid."limits..x"', "limits..x", "not a scenario key"),
    ('[list]\nduration = [3.0]\nknots = [30, 40]\n', "list", {"duration": 1, "knots": 2}, "one length"),
    ('seed = 1\n[random]\nduration = { low = 3.0, high = 2.0 }\n', 'random."duration".high', 2.0, ">= low"),
    ('[random]\nduration = { low = 2.0, high = 3.0 }\n', "seed", None, "required"),
    ('count = 3\n', "count", 3, "identical tasks"),
    ('task = "verify"\n', "task", "verify", "[rig_truth]"),
    ('seed = 1\n[rig_truth]\ncolour = { relative = 0.1 }\n', 'rig_truth."colour"', {"relative": 0.1},
     "unknown key; allowed declared and the rig parameters natural_frequency_hz, "),
    ('seed = 1\n[rig_truth]\n"suspension_arm.servo_bandwidth_hz" = { relative = 0.3 }\n',
     'rig_truth."suspension_arm.servo_bandwidth_hz"', {"relative": 0.3}, "write suspension_servo_bandwidth_hz"),
    ('seed = 1\n[rig_truth]\npulley_friction_N = { relative = [-1.5, 0.1] }\n',
     'rig_truth."pulley_friction_N".relative', [-1.5, 0.1], "above -1"),
    ('seed = 1\n[rig_truth]\nfriction_compensation = { absolute = 0.5 }\n',
     'rig_truth."friction_compensation".absolute', 0.5, "must be in [0, 1]"),
    ('set = ["duration=3.0"]\n[grid]\nduration = [2.0]\n', 'grid."duration"', "duration", "already set in set"),
    ('set = ["knots=1"]\n', "set", ["knots=1"], "knots = 1"),
    ('time_limit_s = 0\n', "time_limit_s", 0, "out of range"),
]


@pytest.mark.parametrize(("extra", "key", "value", "phrase"), BAD, ids=[case[1] + "-" + case[3] for case in BAD])
def test_a_bad_sweep_file_names_file_key_value_and_what_is_allowed(tmp_path: Path, extra: str, key: str,
                                                                   value: object, phrase: str) -> None:
    path = _sweep(tmp_path, TWO_LINK + 'description = "bad"\n' + extra)
    with pytest.raises(ScenarioError) as caught:
        load_sweep(path)
    error = caught.value
    assert (error.file, error.key) == (str(path), key)
    if value is not None:
        assert error.value == value
    assert phrase in error.allowed


def test_malformed_toml_and_a_missing_scenario_are_named(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError) as caught:
        load_sweep(_sweep(tmp_path, 'description = "x"\nscenario = [\n'))
    assert caught.value.key == "<toml>"
    with pytest.raises(ScenarioError) as caught:
        load_sweep(_sweep(tmp_path, 'description = "x"\nscenario = "no-such-scenario"\n'))
    assert (caught.value.key, caught.value.value) == ("scenario", "no-such-scenario")
    assert "dual-arm-reach" in caught.value.allowed


def test_rig_truth_keys_are_spelled_as_trial_spells_them(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from planner.cli import main
    from planner.trial.rig_truth import KEYS

    tension = {key for key, entry in TRUTH_KEYS.items() if entry.section == "tension_loop"}
    assert tension == {f.name for f in fields(TensionLoopParams)} <= set(KEYS)
    path = _sweep(tmp_path, TWO_LINK + 'description = "x"\nseed = 1\n[rig_truth]\n"tension_loop.sensor_bias_N" = 0.1\n')
    assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 2 and not (tmp_path / "out").exists()
    error = capsys.readouterr().err
    assert f'{path}: rig_truth."tension_loop.sensor_bias_N" = 0.1: write sensor_bias_N' in error
    assert ", ".join(TRUTH_KEYS) in error


def test_the_example_sweeps_are_valid() -> None:
    smoke = load_sweep(ROOT / "sweeps" / "smoke.toml")
    assert smoke.n_tasks == 4 and smoke.task == "plan+verify"
    envelope = load_sweep(ROOT / "sweeps" / "fidelity-envelope.toml")
    assert envelope.task == "verify" and envelope.n_tasks >= 200 and envelope.scenario == "dual-arm-reach"
    assert {r.declared for r in envelope.truth} == {"friction_rel", "pulley_inertia_rel", "tension_bias_N",
                                                    "servo_bandwidth_rel"}


# --- tasks ----------------------------------------------------------------------------------

def test_tasks_cross_the_grid_zip_the_lists_and_share_each_draw_across_cases(tmp_path: Path) -> None:
    text = (TWO_LINK + 'description = "x"\nseed = 5\ncount = 3\n' + GOALS +
            '[grid]\nduration = [3.0, 4.0]\n[random]\nknots = { low = 20, high = 30 }\n'
            '"weights.effort" = { low = 0.5, high = 1.5, step = 0.25 }\n'
            '[rig_truth]\nsensor_bias_N = { absolute = [-0.2, 0.1] }\n')
    spec = load_sweep(_sweep(tmp_path, text))
    tasks = expand(spec)
    assert [t.index for t in tasks] == list(range(12)) and spec.n_tasks == 12
    assert expand(load_sweep(_sweep(tmp_path, text, "again.toml"))) == tasks
    by_draw = {d: [t for t in tasks if t.draw == d] for d in range(3)}
    for draw in by_draw.values():
        assert len({(t.truth, t.inputs[-2:]) for t in draw}) == 1, "a draw differs between cases"
    assert len({t.inputs[-2:] for t in tasks}) > 1, "every draw is the same"
    assert {dict(t.inputs)["duration"] for t in tasks} == {"3.0", "4.0"}
    assert {dict(t.inputs)["goal.arm.joints"] for t in tasks} == {"[-0.32, 0.78]", "[-0.2, 0.6]"}
    for task in tasks:
        knots, effort = int(dict(task.inputs)["knots"]), float(dict(task.inputs)["weights.effort"])
        assert 20 <= knots <= 30 and effort in (0.5, 0.75, 1.0, 1.25, 1.5)
        assert task.overrides[-1] == f"weights.effort={dict(task.inputs)['weights.effort']}"
    other = expand(load_sweep(_sweep(tmp_path, text.replace("seed = 5", "seed = 6"), "other.toml")))
    assert [t.truth for t in other] != [t.truth for t in tasks]


def test_a_drawn_rig_moves_only_its_parameters_within_their_ranges() -> None:
    from dynamics.params import RigParams
    from planner.problem import RigUncertainty

    ranges = (TruthRange("pulley_friction_N", "relative", 0.0, 0.0, declared="friction_rel"),
              TruthRange("suspension_servo_bandwidth_hz", "relative", -0.5, 0.5),
              TruthRange("sensor_bias_N", "absolute", -0.2, 0.2))
    model = RigParams()
    rig, values = TruthDraw(ranges, (1.0, 0.0, 0.75)).rig(model, RigUncertainty(friction_rel=0.1))
    assert rig.tension_loop.pulley_friction_N == pytest.approx(1.1 * model.tension_loop.pulley_friction_N)
    halved = [0.5 * b for b in model.suspension_arm.servo_bandwidth_hz]
    assert rig.suspension_arm.servo_bandwidth_hz == pytest.approx(halved)
    assert rig.tension_loop.sensor_bias_N == pytest.approx(0.1)
    assert values["truth.sensor_bias_N"] == pytest.approx(0.1)
    assert rig.tension_loop.effective_mass_kg == model.tension_loop.effective_mass_kg
    assert replace(rig, tension_loop=model.tension_loop, suspension_arm=model.suspension_arm) == model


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


# --- the task functions ---------------------------------------------------------------------

def test_a_replay_on_the_model_rig_reproduces_the_verification_and_a_worse_rig_is_worse() -> None:
    from planner.sweep import work

    overrides = ("goal.arm.joints=[-0.32, 0.78]",)
    reference = work.reference_task("two-link-point-to-point", overrides)
    assert isinstance(reference, Reference) and reference.result.status == "ok"
    assert set(FIDELITY_KEYS) == {key[len("fidelity."):] for key in reference.result.values
                                  if key.startswith("fidelity.")}
    payload = __import__("pickle").dumps(reference)
    exact = TruthDraw((TruthRange("pulley_friction_N", "relative", 0.0, 0.0),), (0.5,))
    same = work.replay_task("two-link-point-to-point", overrides, exact, payload)
    nominal = reference.result.values["fidelity.max_joint_error_space_vs_ground_rad"]
    assert same.status == "ok"
    assert same.values["truth.joint_error_rad"] == pytest.approx(nominal, abs=1e-9)
    assert same.values["truth.joint_error_uncompensated_rad"] == pytest.approx(
        reference.result.values["fidelity.max_joint_error_space_vs_ground_uncompensated_rad"], rel=1e-6)
    worse = work.replay_task("two-link-point-to-point", overrides,
                             replace(exact, ranges=(replace(exact.ranges[0], high=0.4),), units=(1.0,)), payload)
    assert float(worse.values["truth.joint_error_rad"]) > 1e3 * max(float(nominal), 1e-9)
    assert "ground_fidelity" in str(worse.values["violated"]) and worse.status == "failed"
    refused = work.replay_task("two-link-point-to-point", overrides, exact,
                               __import__("pickle").dumps(TaskResult("infeasible", "no torque")))
    assert refused.status == "error" and "infeasible" in refused.message


# --- sweeps on Dask -------------------------------------------------------------------------

def _synchronous(folder: Path, text: str) -> tuple[Path, Path, int]:
    path = _sweep(folder, text)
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
    rows = _by_task(out)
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
    rows = _by_task(out)
    assert sorted(rows) == ["0", "1", "2"] and {row["status"] for row in rows.values()} <= {"ok", "failed"}
    assert len({row["truth.natural_frequency_hz"] for row in rows.values()}) == 3
    assert len({row["fidelity.max_joint_error_space_vs_ground_rad"] for row in rows.values()}) == 1
    assert run_sweep(path, tmp_path / "cluster", workers=2, scheduler=None, resume=False) == code
    assert _by_task(tmp_path / "cluster") == rows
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
        assert _by_task(tmp_path / "remote") == _by_task(out)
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
    path = _sweep(tmp_path, MIXED)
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
    path, out = _sweep(tmp_path, SIX), tmp_path / "out"
    program = ("import sys; from pathlib import Path; from planner.sweep.run import run_sweep; "
               "run_sweep(Path(sys.argv[1]), Path(sys.argv[2]), 0, None, False)")
    process = subprocess.Popen([sys.executable, "-c", program, str(path), str(out)], start_new_session=True,
                               stderr=subprocess.DEVNULL)
    try:
        assert _wait_for_rows(out, 2, process, 90.0), "the sweep ended (or stalled) before it could be killed"
    finally:
        os.killpg(process.pid, signal.SIGKILL)
        process.wait()
    before = _by_task(out)
    assert 2 <= len(before) < 6
    with (out / "results.csv").open("a") as handle:
        handle.write('5,5,0,"[-0.1, 0.')          # a row cut by the kill
    with pytest.raises(InputError, match="not an empty folder"):
        run_sweep(path, out, workers=0, scheduler=None, resume=False)
    changed = _sweep(tmp_path, SIX.replace("six plans", "six other plans"), "changed.toml")
    with pytest.raises(InputError, match="another SWEEP.toml"):
        run_sweep(changed, out, workers=0, scheduler=None, resume=True)
    assert run_sweep(path, out, workers=0, scheduler=None, resume=True) == 0
    after = _by_task(out)
    assert sorted(after, key=int) == [str(i) for i in range(6)]
    assert all(after[task] == row for task, row in before.items()), "a finished task ran again"
    assert len(read_rows(out / "results.csv", columns(load_sweep(path)))) == 6
    assert json.loads((out / "summary.json").read_text())["status"] == {"ok": 6}


# --- plots ----------------------------------------------------------------------------------

def test_the_plots_of_a_sweep_folder(tmp_path: Path) -> None:
    from studies.sweep_plots import plot_sweep

    text = (TWO_LINK + 'description = "x"\ntask = "plan+verify"\nseed = 1\ncount = 4\n[grid]\n'
            'duration = [2.0, 3.0]\n"limits.torque_scale" = [0.5, 1.0]\n[rig_truth]\ndeclared = true\n')
    spec = load_sweep(_sweep(tmp_path, text))
    out = tmp_path / "out"
    out.mkdir()
    (out / "sweep.json").write_text(json.dumps({"digest": spec.digest, "sweep": spec.to_dict()}))
    names = columns(spec)
    generator = np.random.default_rng(0)
    with (out / "results.csv").open("w", newline="") as handle:
        writer = csv.DictWriter(handle, names)
        writer.writeheader()
        for task in expand(spec):
            inputs = dict(task.inputs)
            feasible = not (inputs["duration"] == "2.0" and inputs["limits.torque_scale"] == "0.5")
            writer.writerow({"task": task.index, **inputs, "status": "ok" if feasible else "infeasible",
                             "binding": "wire_inclination" if feasible else "dd_torque;wire_inclination",
                             "violated": "" if feasible else "dd_torque",
                             "truth.joint_error_rad": float(generator.lognormal(-5, 1)),
                             "fidelity.max_joint_error_space_vs_ground_rad": 1e-8})
    paths = plot_sweep(out)
    assert sorted(p.name for p in paths) == ["binding.png", "feasibility.png", "fidelity.png"]
    assert all(p.stat().st_size > 10_000 for p in paths)


def test_the_fidelity_envelope_study_reads_its_percentiles_from_the_sweep(tmp_path: Path) -> None:
    """The study's plumbing on a small two-link sweep (the real one replays 240 rigs)."""
    from studies import fidelity_envelope

    sweep = _sweep(tmp_path, VERIFY.replace("count = 3", "count = 4"))
    figures = fidelity_envelope.study(tmp_path / "out", sweep=sweep, min_samples=4)
    rows = _by_task(tmp_path / "out" / fidelity_envelope.FOLDER)
    errors = np.array([float(row["truth.joint_error_rad"]) for row in rows.values()])
    assert figures["samples"] == 4 and figures["max_rad"] == errors.max()
    assert figures["p50_rad"] == pytest.approx(np.percentile(errors, 50))
    assert figures["p50_rad"] <= figures["p95_rad"] <= figures["max_rad"]
    assert figures["uncompensated_p95_rad"] >= figures["uncompensated_p50_rad"] > 0.0
    assert (tmp_path / "out" / "fidelity_envelope.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(RuntimeError, match="fewer than 5"):
        fidelity_envelope.study(tmp_path / "out", sweep=sweep, min_samples=5)
