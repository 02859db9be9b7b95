"""``spacebed sweep``: the sweep file's checks, the tasks it expands to, the drawn rigs (around each
wire's own tension servo), the task functions, and the plots and study of a sweep folder.  Sweeps
run on Dask are in ``test_sweep_cluster.py``."""

from __future__ import annotations

import csv
import json
from dataclasses import fields, replace
from pathlib import Path

import numpy as np
import pytest
from sweep_helpers import GOALS, TWO_LINK, VERIFY, rows_by_task, write_sweep

from dynamics.params import TensionLoopParams
from dynamics.simulate import TensionLoops
from planner.errors import ScenarioError
from planner.knots import CANDIDATES
from planner.pipeline import make_setup
from planner.problem import RigUncertainty, load_scenario
from planner.setup import Setup
from planner.sweep.jobs import Reference, TaskResult
from planner.sweep.results import FIDELITY_KEYS, columns
from planner.sweep.spec import load_sweep
from planner.sweep.tasks import expand
from planner.sweep.truth import TRUTH_KEYS, TruthDraw, TruthRange

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def two_link() -> Setup:
    """The set-up of the two-link scenario."""
    return make_setup(load_scenario("two-link-point-to-point", []))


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
    path = write_sweep(tmp_path, TWO_LINK + 'description = "bad"\n' + extra)
    with pytest.raises(ScenarioError) as caught:
        load_sweep(path)
    error = caught.value
    assert (error.file, error.key) == (str(path), key)
    if value is not None:
        assert error.value == value
    assert phrase in error.allowed


def test_malformed_toml_and_a_missing_scenario_are_named(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError) as caught:
        load_sweep(write_sweep(tmp_path, 'description = "x"\nscenario = [\n'))
    assert caught.value.key == "<toml>"
    with pytest.raises(ScenarioError) as caught:
        load_sweep(write_sweep(tmp_path, 'description = "x"\nscenario = "no-such-scenario"\n'))
    assert (caught.value.key, caught.value.value) == ("scenario", "no-such-scenario")
    assert "dual-arm-reach" in caught.value.allowed


def test_rig_truth_keys_are_spelled_as_trial_spells_them(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from planner.cli import main
    from planner.trial.rig_truth import KEYS

    tension = {key for key, entry in TRUTH_KEYS.items() if entry.section == "tension_loop"}
    assert tension == {f.name for f in fields(TensionLoopParams)} <= set(KEYS)
    path = write_sweep(tmp_path, TWO_LINK + 'description = "x"\nseed = 1\n[rig_truth]\n'
                       '"tension_loop.sensor_bias_N" = 0.1\n')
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
    spec = load_sweep(write_sweep(tmp_path, text))
    tasks = expand(spec)
    assert [t.index for t in tasks] == list(range(12)) and spec.n_tasks == 12
    assert expand(load_sweep(write_sweep(tmp_path, text, "again.toml"))) == tasks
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
    other = expand(load_sweep(write_sweep(tmp_path, text.replace("seed = 5", "seed = 6"), "other.toml")))
    assert [t.truth for t in other] != [t.truth for t in tasks]


def test_a_drawn_rig_moves_only_its_parameters_within_their_ranges(two_link: Setup) -> None:
    ranges = (TruthRange("pulley_friction_N", "relative", 0.0, 0.0, declared="friction_rel"),
              TruthRange("suspension_servo_bandwidth_hz", "relative", -0.5, 0.5),
              TruthRange("sensor_bias_N", "absolute", -0.2, 0.2))
    setup = replace(two_link, scenario=replace(two_link.scenario, rig_uncertainty=RigUncertainty(friction_rel=0.1)))
    model = setup.rig
    drawn = TruthDraw(ranges, (1.0, 0.0, 0.75)).rig(setup)
    rig = drawn.rig
    assert rig.tension_loop.pulley_friction_N == pytest.approx(1.1 * model.tension_loop.pulley_friction_N)
    halved = [0.5 * b for b in model.suspension_arm.servo_bandwidth_hz]
    assert rig.suspension_arm.servo_bandwidth_hz == pytest.approx(halved)
    assert rig.tension_loop.sensor_bias_N == pytest.approx(0.1)
    assert drawn.columns["truth.sensor_bias_N"] == pytest.approx(0.1)
    assert list(drawn.values.loops.sensor_bias_N) == pytest.approx([0.1, 0.1])
    assert rig.tension_loop.effective_mass_kg == model.tension_loop.effective_mass_kg
    assert replace(rig, tension_loop=model.tension_loop, suspension_arm=model.suspension_arm) == model


def test_a_drawn_rig_starts_from_each_wires_own_tension_servo(two_link: Setup) -> None:
    """A wire's own ``[rig.per_wire]`` value is the model a draw moves: a relative draw of 1.0
    reproduces it (not ``[rig]``'s), a relative draw scales it, an absolute one offsets it."""
    own = {"gimbal_J2": {"pulley_friction_N": 3.0, "sensor_bias_N": 0.4}}
    setup = replace(two_link, scenario=replace(two_link.scenario, wire_loops=own))
    model = setup.rig_values.loops
    assert model.residual_friction_N[0] != model.residual_friction_N[1]
    exact = TruthDraw((TruthRange("pulley_friction_N", "relative", 0.0, 0.0),
                       TruthRange("sensor_bias_N", "absolute", 0.0, 0.0)), (0.5, 0.5))
    same = exact.rig(setup)
    for name in (f.name for f in fields(TensionLoops)):
        np.testing.assert_array_equal(getattr(same.values.loops, name), getattr(model, name), err_msg=name)
    assert same.columns == {"truth.pulley_friction_N": f"[3.0, {setup.rig.tension_loop.pulley_friction_N!r}]",
                            "truth.sensor_bias_N": f"[0.4, {setup.rig.tension_loop.sensor_bias_N!r}]"}
    moved = replace(exact, ranges=(replace(exact.ranges[0], low=0.1, high=0.1),
                                   replace(exact.ranges[1], low=0.1, high=0.1))).rig(setup).values.loops
    np.testing.assert_allclose(moved.residual_friction_N, 1.1 * model.residual_friction_N, rtol=1e-12)
    np.testing.assert_allclose(moved.sensor_bias_N, model.sensor_bias_N + 0.1, rtol=0.0, atol=1e-12)


# --- the task functions ---------------------------------------------------------------------

def test_a_replay_on_the_model_rig_reproduces_the_verification_and_a_worse_rig_is_worse() -> None:
    """The model rig with a wire's own tension servo: an exact draw replays the verification's."""
    from planner.sweep import work

    overrides = ("goal.arm.joints=[-0.32, 0.78]", "rig.per_wire.gimbal_J2.pulley_friction_N=3.0")
    reference = work.reference_task("two-link-point-to-point", overrides)
    assert isinstance(reference, Reference) and reference.result.status == "ok"
    assert reference.result.values["knots"] == load_scenario("two-link-point-to-point").knots
    chosen = work.reference_task("two-link-point-to-point", (*overrides, "knots=auto"))
    assert isinstance(chosen, Reference) and chosen.result.values["knots"] in CANDIDATES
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


# --- plots ----------------------------------------------------------------------------------

def test_the_plots_of_a_sweep_folder(tmp_path: Path) -> None:
    from studies.sweep_plots import plot_sweep

    text = (TWO_LINK + 'description = "x"\ntask = "plan+verify"\nseed = 1\ncount = 4\n[grid]\n'
            'duration = [2.0, 3.0]\n"limits.torque_scale" = [0.5, 1.0]\n[rig_truth]\ndeclared = true\n')
    spec = load_sweep(write_sweep(tmp_path, text))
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

    sweep = write_sweep(tmp_path, VERIFY.replace("count = 3", "count = 4"))
    figures = fidelity_envelope.study(tmp_path / "out", sweep=sweep, min_samples=4)
    rows = rows_by_task(tmp_path / "out" / fidelity_envelope.FOLDER)
    errors = np.array([float(row["truth.joint_error_rad"]) for row in rows.values()])
    assert figures["samples"] == 4 and figures["max_rad"] == errors.max()
    assert figures["p50_rad"] == pytest.approx(np.percentile(errors, 50))
    assert figures["p50_rad"] <= figures["p95_rad"] <= figures["max_rad"]
    assert figures["uncompensated_p95_rad"] >= figures["uncompensated_p50_rad"] > 0.0
    assert (tmp_path / "out" / "fidelity_envelope.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(RuntimeError, match="fewer than 5"):
        fidelity_envelope.study(tmp_path / "out", sweep=sweep, min_samples=5)
