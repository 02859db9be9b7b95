"""Trials on the rig (planner.trial): the log format and its checks, identification of a rig that
differs from the model, and trial-to-trial refinement, with one value for every wire or each wire
its own; on the paper's 2-link arm."""

from __future__ import annotations

import json
import math
import re
import shutil
import tomllib
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from planner.cli import main
from planner.errors import InputError
from planner.problem import load_scenario, scenario_from_resolved
from planner.setup import Setup, make_setup
from planner.trial.identify import fit_rig, identify, write_fit
from planner.trial.log import read_log, write_log
from planner.trial.refine import refine
from planner.trial.rig_fit import FITTED, TOLERANCE_SD, RigFit
from planner.trial.rig_truth import parse_assignments, rig_with
from planner.trial.run_source import load_run
from planner.trial.simulated import TYPICAL_NOISE, SensorNoise, run_trial

SCENARIO = "two-link-point-to-point"

TRUTH = {"pulley_friction_N": 1.2, "effective_mass_kg": 0.3, "sensor_bias_N[gimbal_J2]": 0.3,
         "friction_velocity_m_s[1]": 0.008}
"""A rig unlike the model (friction +20 %, inertia +50 %, a 0.3 N bias on the joint-2 wire, a
smoother friction on the tip wire)."""

TRUE_VALUES = {"effective_mass_kg": (0.3, 0.3), "residual_friction_N": (0.06, 0.06),
               "friction_velocity_m_s": (0.005, 0.008), "sensor_bias_N": (0.3, 0.0)}
"""Those values per wire (gimbal_J2, gimbal_tip); the residual friction is 5 % of 1.2 N."""

INFORMATIVE_SD = {"effective_mass_kg": 0.03, "residual_friction_N": 0.005, "friction_velocity_m_s": 1e-3,
                  "sensor_bias_N": 0.01}
"""Standard deviations a typical-noise trial must reach, so that "within tolerance" says something."""


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("trial") / "run"
    assert main(["plan", SCENARIO, "--out", str(folder), "--no-plots"]) == 0
    return folder


@pytest.fixture(scope="module")
def setup(run_dir: Path) -> Setup:
    return load_run(run_dir).setup


@pytest.fixture(scope="module")
def noisy_fit(run_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> RigFit:
    log = run_trial(run_dir, tmp_path_factory.mktemp("logs") / "truth.csv", TRUTH, TYPICAL_NOISE, seed=3).path
    return identify([log], run_dir)


@pytest.fixture(scope="module")
def clean_log(run_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return run_trial(run_dir, tmp_path_factory.mktemp("logs") / "clean.csv", TRUTH, SensorNoise(), seed=0).path


def test_identify_recovers_the_rig_within_its_tolerance(noisy_fit: RigFit) -> None:
    for name, truth in TRUE_VALUES.items():
        error = np.abs(noisy_fit.value(name) - np.array(truth))
        assert np.all(error <= TOLERANCE_SD * noisy_fit.sd(name)), (name, noisy_fit.value(name), noisy_fit.sd(name))
        assert np.all(noisy_fit.sd(name) < INFORMATIVE_SD[name]), (name, noisy_fit.sd(name))
    model = np.zeros(2)   # the model's bias: the fit must tell it from the truth
    assert np.any(np.abs(model - TRUE_VALUES["sensor_bias_N"]) > TOLERANCE_SD * noisy_fit.sd("sensor_bias_N"))
    assert noisy_fit.differing() == ("friction_velocity_m_s", "sensor_bias_N")
    assert np.all(np.abs(noisy_fit.tension_rms_N - TYPICAL_NOISE.tension_sd_N) < 0.1 * TYPICAL_NOISE.tension_sd_N)


EXACT_RTOL = {"effective_mass_kg": 2e-3, "residual_friction_N": 2e-3, "friction_velocity_m_s": 1e-2,
              "sensor_bias_N": 2e-3}
"""How near a noise-free fit comes: the friction's smoothing speed to 1 % (the fit filters tanh(ℓ'/v_ε)
of the sampled pay-out, first-order hold; the simulator integrates it within the step; where the
pay-out turns quickly they differ by that much: 0.6 % on two-link-point-to-point), well inside
:data:`INFORMATIVE_SD`."""


def test_identify_is_exact_without_noise(clean_log: Path, setup: Setup) -> None:
    fit = fit_rig([read_log(clean_log)], setup)
    for name, truth in TRUE_VALUES.items():
        scale = max(abs(t) for t in truth)
        assert np.allclose(fit.value(name), truth, rtol=EXACT_RTOL[name], atol=2e-4 * scale), (name, fit.value(name))


def test_rig_fit_file_holds_scenario_keys(noisy_fit: RigFit, setup: Setup, tmp_path: Path) -> None:
    """rig-fit.toml's [rig] and [rig.per_wire] are a scenario's keys: the wires differ in bias and
    smoothing speed, so each wire gets its own of those and one value of the others."""
    path = write_fit(tmp_path / "rig-fit.toml", noisy_fit, "RUN")
    content = tomllib.loads(path.read_text())
    keys = noisy_fit.refined_keys()
    assert content["rig_fit"]["per_wire"] == ["friction_velocity_m_s", "sensor_bias_N"]
    assert {key: value for key, value in content["rig"].items() if key != "per_wire"} == pytest.approx(keys.shared)
    assert set(content["rig"]["per_wire"]) == {"gimbal_J2", "gimbal_tip"}
    for w, wire in enumerate(("gimbal_J2", "gimbal_tip")):
        own = content["rig"]["per_wire"][wire]
        assert set(own) == {"friction_velocity_m_s", "sensor_bias_N"}
        for name in own:
            truth = TRUE_VALUES[name][w]
            sd = noisy_fit.refined_sd[FITTED.index(name), w]
            assert abs(own[name] - truth) <= TOLERANCE_SD * sd, (wire, name, own[name], sd)
    assert content["rig_fit"]["sensor_bias_N_per_wire_sd"] == pytest.approx(list(noisy_fit.sd("sensor_bias_N")))
    shared = np.array(content["rig_fit"]["effective_mass_kg_refined"])
    assert shared[0] == shared[1] and abs(shared[0] - 0.3) <= TOLERANCE_SD * content["rig_fit"][
        "effective_mass_kg_refined_sd"][0]
    overrides = [f"rig.{key}={value!r}" for key, value in keys.shared.items()] + [
        f"rig.per_wire.{wire}.{key}={value!r}" for wire, own in keys.per_wire.items() for key, value in own.items()]
    scenario = load_scenario(SCENARIO, overrides)
    values = noisy_fit.rig_values(setup.rig, len(setup.arms))
    loaded = make_setup(scenario).rig_values
    for name in FITTED:
        assert np.allclose(getattr(loaded.loops, name), getattr(values.loops, name)), name
    with pytest.raises(InputError, match="exists"):
        write_fit(path, noisy_fit, "RUN")


def test_log_round_trip(clean_log: Path, tmp_path: Path) -> None:
    log = read_log(clean_log)
    header = next(line for line in clean_log.read_text().splitlines() if not line.startswith("#"))
    assert header.split(",")[:2] == ["t [s]", "q:J1 [rad]"]
    assert "tension:gimbal_J2 [N]" in header and "suspension_q:left/d_sL1 [m]" in header
    assert dict(log.metadata)["simulated rig"].startswith("pulley_friction_N=1.2")
    again = read_log(write_log(tmp_path / "again.csv", log))
    for name in ("t", "q", "tau", "tension_N", "length_m", "suspension_q"):
        assert np.array_equal(getattr(again, name), getattr(log, name)), name
    assert np.allclose(np.diff(log.t), 1e-3) and log.rows == 3001


def _edit_cell(line: int, column: str, value: str) -> Callable[[list[str]], list[str]]:
    def edit(lines: list[str]) -> list[str]:
        header = next(i for i, text in enumerate(lines) if not text.startswith("#"))
        index = lines[header].split(",").index(column)
        cells = lines[line - 1].split(",")
        cells[index] = value
        return lines[:line - 1] + [",".join(cells)] + lines[line:]
    return edit


def _edit_header(old: str, new: str) -> Callable[[list[str]], list[str]]:
    return lambda lines: [line.replace(old, new) if not line.startswith("#") and line.startswith("t [s]") else line
                          for line in lines]


DAMAGE = {
    "not a number": (_edit_cell(20, "tension:gimbal_J2 [N]", "abc"),
                     ["line 20", "'tension:gimbal_J2 [N]'", "'abc'", "a number in [N]"]),
    "not finite": (_edit_cell(31, "q:J2 [rad]", "nan"), ["line 31", "'q:J2 [rad]'", "'nan'", "finite"]),
    "time off the grid": (_edit_cell(40, "t [s]", "0.0315"), ["line 40", "'t [s]'", "every 1 ms"]),
    "cells missing": (lambda lines: lines[:50] + [lines[50].rsplit(",", 1)[0]] + lines[51:],
                      ["line 51", "cells", "one per header column"]),
    "unknown quantity": (_edit_header("tau:J1 [N·m]", "torque:J1 [N·m]"), ["column", "unknown quantity 'torque'"]),
    "wrong unit": (_edit_header("q:J1 [rad]", "q:J1 [deg]"), ["'q:J1 [deg]'", "q is in [rad]"]),
    "duplicate": (_edit_header("q:J2 [rad]", "q:J1 [rad]"), ["the same column as column"]),
    "missing quantity": (_edit_header("length:", "lenght:"), ["unknown quantity 'lenght'"]),
    "empty line": (lambda lines: lines[:60] + [""] + lines[60:], ["line 61", "empty or comment line"]),
}


@pytest.mark.parametrize("case", list(DAMAGE))
def test_reader_names_bad_data(case: str, clean_log: Path, tmp_path: Path) -> None:
    damage, expected = DAMAGE[case]
    path = tmp_path / "damaged.csv"
    path.write_text("\n".join(damage(clean_log.read_text().splitlines())) + "\n")
    with pytest.raises(InputError) as error:
        read_log(path)
    assert str(path) in str(error.value)
    for text in expected:
        assert text in str(error.value), (text, str(error.value))


def test_log_of_another_rig_or_beyond_the_sensor_is_refused(clean_log: Path, setup: Setup, tmp_path: Path) -> None:
    lines = clean_log.read_text().splitlines()
    path = tmp_path / "beyond.csv"
    path.write_text("\n".join(_edit_cell(100, "tension:gimbal_tip [N]", "160")(lines)) + "\n")
    with pytest.raises(InputError, match=r"line 100, column 'tension:gimbal_tip \[N\]': value '160.0': inside "
                                         r"the tension sensor's range 0\.\.147\.1 N"):
        fit_rig([read_log(path)], setup)
    path.write_text("\n".join(_edit_header("gimbal_tip", "gimbal_J5")(lines)) + "\n")
    with pytest.raises(InputError, match=r"the log's wires are gimbal_J2, gimbal_J5; .* \(missing gimbal_tip\)"):
        fit_rig([read_log(path)], setup)


@pytest.mark.parametrize(("overrides", "message"), [
    ({"pulley_friction": 1.0}, "unknown key; allowed: pulley_friction_N"),
    ({"sensor_bias_N[gimbal_J9]": 0.1}, "wire 'gimbal_J9' unknown; allowed: 0 or gimbal_J2, 1 or gimbal_tip"),
    ({"pulley_friction_N[0]": 1.0}, "one value for every wire"),
    ({"effective_mass_kg": -0.1}, "pulley inertia reflected to the wire, kg: allowed >= 0"),
    ({"friction_compensation": 1.5}, "allowed >= 0 and <= 1"),
])
def test_rig_overrides_are_checked(overrides: dict[str, float], message: str, setup: Setup) -> None:
    with pytest.raises(InputError, match="--rig .*" + re.escape(message)):
        rig_with(setup, overrides)


def test_rig_overrides_change_one_wire(setup: Setup) -> None:
    rig, values = rig_with(setup, {"pulley_friction_N": 2.0, "sensor_bias_N[gimbal_tip]": 0.2})
    assert rig.tension_loop.pulley_friction_N == 2.0
    assert list(values.loops.residual_friction_N) == pytest.approx([0.1, 0.1])
    assert list(values.loops.sensor_bias_N) == [0.0, 0.2]
    own = replace(setup, scenario=replace(setup.scenario, wire_loops={"gimbal_J2": {"pulley_friction_N": 3.0,
                                                                                    "sensor_bias_N": 0.4}}))
    values = rig_with(own, {"pulley_friction_N": 2.0, "sensor_bias_N[gimbal_J2]": 0.2})[1]
    assert list(values.loops.residual_friction_N) == pytest.approx([0.15, 0.1])
    assert list(values.loops.sensor_bias_N) == [0.2, 0.0]
    assert parse_assignments("--rig", ["a=1", "a=2.5"]) == {"a": 2.5}
    with pytest.raises(InputError, match="--rig 'a=x': the value 'x' is not a number"):
        parse_assignments("--rig", ["a=x"])
    assert SensorNoise.parse(["typical", "tension_sd_N=0.1"]).joint_step_rad == TYPICAL_NOISE.joint_step_rad
    with pytest.raises(InputError, match="--noise tension_sd_N=-1.0: allowed a number in \\[0, 150\\] N"):
        SensorNoise.parse(["tension_sd_N=-1"])


def test_refine_converges_trial_to_trial(run_dir: Path, tmp_path: Path) -> None:
    truth = {"pulley_friction_N": 2.0}
    log0 = read_log(run_trial(run_dir, tmp_path / "0.csv", truth, TYPICAL_NOISE, seed=10).path)
    q_space = np.load(run_dir / "verification.npz")["q_space"]
    error0 = float(np.abs(log0.q - q_space).max())
    fit = identify([Path(log0.source)], run_dir)
    assert fit.differing() == () and "per_wire" not in tomllib.loads(fit.toml("RUN"))["rig"]
    assert refine(run_dir, Path(log0.source), tmp_path / "run1") == 0
    log1 = read_log(run_trial(tmp_path / "run1", tmp_path / "1.csv", truth, TYPICAL_NOISE, seed=11).path)
    error1 = float(np.abs(log1.q - q_space).max())
    assert error0 > 0.05 and error1 < min(error0 / 20.0, 6e-3), (error0, error1)
    assert refine(tmp_path / "run1", Path(log1.source), tmp_path / "run2") == 0
    report = json.loads((tmp_path / "run2" / "report.json").read_text())
    first, second = report["trials"]
    assert first["joint_error_vs_space_rad"] == pytest.approx(error0)
    assert second["joint_error_vs_space_rad"] == pytest.approx(error1)
    assert first["torque_vs_schedule_Nm"] < 1e-8
    name = "residual_friction_N"
    sd1, sd2 = first["fit"]["common_sd"][name], second["fit"]["common_sd"][name]
    assert second["fused"]["sd"][name] == pytest.approx([1.0 / math.sqrt(sd1**-2 + sd2**-2)] * 2)
    assert report["rig_model"]["per_wire"] == {} and report["scenario"]["rig"]["per_wire"] == {}
    assert report["rig_model"]["shared"][name] == pytest.approx(0.1, abs=TOLERANCE_SD * second["fused"]["sd"][name][0])
    assert report["scenario"]["rig"]["uncertainty"]["friction_rel"] < 0.2


PER_WIRE_TRUTH = {"residual_friction_N": 0.05, "effective_mass_kg": 0.2, "friction_velocity_m_s": 0.005,
                  "sensor_bias_N": 0.0, "residual_friction_N[gimbal_J2]": 0.1, "sensor_bias_N[gimbal_tip]": 0.3}
"""A rig whose wires differ: the joint-2 wire's residual friction twice the model's (0.05 N), a 0.3 N bias on
the tip wire's sensor; every fitted value given, so that each trial meets the same rig whatever its run's model."""


def test_refine_gives_each_wire_its_own_values(run_dir: Path, tmp_path: Path) -> None:
    """Wires that differ get their own values: the refined schedule reaches the fidelity limit in the
    second trial, and report.json says which wire got which value, as scenario keys that read back."""
    q_space = np.load(run_dir / "verification.npz")["q_space"]
    limit = load_run(run_dir).setup.scenario.limits.fidelity_rad
    log0 = run_trial(run_dir, tmp_path / "0.csv", PER_WIRE_TRUTH, TYPICAL_NOISE, seed=20).path
    assert refine(run_dir, log0, tmp_path / "run1") == 0
    log1 = run_trial(tmp_path / "run1", tmp_path / "1.csv", PER_WIRE_TRUTH, TYPICAL_NOISE, seed=21).path
    errors = [float(np.abs(read_log(log).q - q_space).max()) for log in (log0, log1)]
    assert errors[0] > 0.05 and errors[1] < limit, errors
    report = json.loads((tmp_path / "run1" / "report.json").read_text())
    assert report["status"] == "ok" and report["trials"][0]["fit"]["differing"] == ["residual_friction_N",
                                                                                    "sensor_bias_N"]
    model, sd = report["rig_model"], report["trials"][0]["fused"]["sd"]
    assert set(model["shared"]) == {"effective_mass_kg", "friction_velocity_m_s"}
    for w, (wire, friction, bias) in enumerate((("gimbal_J2", 0.1, 0.0), ("gimbal_tip", 0.05, 0.3))):
        own = model["per_wire"][wire]
        assert own["residual_friction_N"] == pytest.approx(friction, abs=TOLERANCE_SD * sd["residual_friction_N"][w])
        assert own["sensor_bias_N"] == pytest.approx(bias, abs=TOLERANCE_SD * sd["sensor_bias_N"][w])
        assert set(report["scenario"]["rig"]["per_wire"][wire]) == {"pulley_friction_N", "sensor_bias_N"}
    refined = load_run(tmp_path / "run1").setup
    assert scenario_from_resolved(report["scenario"], "report.json") == refined.scenario
    assert list(refined.rig_values.loops.residual_friction_N) == pytest.approx([0.1, 0.05], rel=0.1)
    assert refine(tmp_path / "run1", log1, tmp_path / "run2") == 0
    second = json.loads((tmp_path / "run2" / "report.json").read_text())["trials"]
    assert [trial["joint_error_vs_space_rad"] for trial in second] == pytest.approx(errors)
    first_sd, second_sd = (np.array(trial["fit"]["refined_sd"]["sensor_bias_N"]) for trial in second)
    assert second[1]["fused"]["sd"]["sensor_bias_N"] == pytest.approx(list((first_sd**-2 + second_sd**-2) ** -0.5))


def test_bad_per_wire_rig_keys_exit_2(run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A per-wire key is checked like every scenario key: on the command line, and in a run's report.json."""
    assert main(["plan", SCENARIO, "--set", "rig.per_wire.gimbal_J9.sensor_bias_N=0.1", "--out",
                 str(tmp_path / "plan"), "--no-plots"]) == 2
    assert "--set: rig.per_wire.gimbal_J9 = {'sensor_bias_N': 0.1}: unknown wire; allowed wires: gimbal_J2, " \
           "gimbal_tip" in capsys.readouterr().err
    damaged = tmp_path / "damaged"
    shutil.copytree(run_dir, damaged)
    report = json.loads((damaged / "report.json").read_text())
    report["scenario"]["rig"]["per_wire"] = {"gimbal_tip": {"sensor_bias_N": 25.0}}
    (damaged / "report.json").write_text(json.dumps(report))
    assert main(["trial", str(damaged), "--out", str(tmp_path / "log.csv")]) == 2
    assert (f"{damaged / 'report.json'}: rig.per_wire.gimbal_tip.sensor_bias_N = 25.0: out of range: allowed a "
            f"number (N) in [-20, 20]") in capsys.readouterr().err


@pytest.fixture(scope="module")
def short_log_lines(clean_log: Path) -> list[str]:
    lines = clean_log.read_text().splitlines()
    return lines[:260]


@given(line=st.integers(0, 259), cell=st.integers(0, 20), text=st.text(max_size=12))
def test_reader_never_fails_unnamed(short_log_lines: list[str], tmp_path_factory: pytest.TempPathFactory,
                                    line: int, cell: int, text: str) -> None:
    lines = list(short_log_lines)
    cells = lines[line].split(",")
    cells[cell % len(cells)] = text
    lines[line] = ",".join(cells)
    path = tmp_path_factory.mktemp("fuzz") / "log.csv"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8", errors="surrogatepass")
    try:
        log = read_log(path)
    except InputError as error:
        assert str(path) in str(error)
    else:
        assert log.rows >= 2 and np.all(np.isfinite(log.q))


def test_a_wire_the_logs_do_not_determine_adds_no_degree_of_freedom_to_the_agreement_test() -> None:
    """Three determined wires spread by 15 (χ²: 13.8 at 0.999 for 2 degrees of freedom, 16.3 for 3) disagree; a
    quantity only one wire determines has nothing to disagree with."""
    from planner.trial.rig_fit import differing, spread

    a = np.sqrt(7.5)
    values = np.array([[a, -a, 0.0, 99.0], [0.0] * 4, [0.0, 0.0, 0.0, 5.0], [0.0] * 4])
    sd = np.array([[1.0, 1.0, 1.0, np.inf], [1.0] * 4, [np.inf, np.inf, np.inf, 1.0], [1.0] * 4])
    covariance = np.stack([np.diag(np.where(np.isfinite(row), row, 0.0) ** 2) for row in sd])
    statistic, freedom = spread(values, sd, covariance)
    assert statistic[0] == pytest.approx(15.0) and list(freedom) == [2, 3, 0, 3]
    assert differing(values, sd, covariance) == (FITTED[0],)


def test_the_agreement_test_reads_the_wires_correlation() -> None:
    """Two wires whose estimates correlate at 0.9 (fitted together) and differ by 0.5 sd: independent, that is
    a spread of 0.125; with the correlation the difference's variance is 0.2 sd², a spread of 1.25."""
    from planner.trial.rig_fit import spread

    values = np.array([[0.25, -0.25]] + [[0.0, 0.0]] * 3)
    sd = np.ones((4, 2))
    covariance = np.stack([np.array([[1.0, 0.9], [0.9, 1.0]])] + [np.eye(2)] * 3)
    statistic, freedom = spread(values, sd, covariance)
    assert statistic[0] == pytest.approx(0.25 / 0.2) and freedom[0] == 1
    independent, _ = spread(values, sd, np.stack([np.eye(2)] * 4))
    assert independent[0] == pytest.approx(0.125)
