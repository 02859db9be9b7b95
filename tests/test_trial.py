"""Trials on the rig (planner.trial): the log format and its checks, identification of a rig that
differs from the model, and trial-to-trial refinement; on the paper's 2-link arm."""

from __future__ import annotations

import json
import math
import re
import tomllib
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from planner.cli import main
from planner.errors import InputError
from planner.setup import Setup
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
    log = run_trial(run_dir, tmp_path_factory.mktemp("logs") / "truth.csv", TRUTH, TYPICAL_NOISE, seed=3)
    return identify([log], run_dir)


@pytest.fixture(scope="module")
def clean_log(run_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return run_trial(run_dir, tmp_path_factory.mktemp("logs") / "clean.csv", TRUTH, SensorNoise(), seed=0)


def test_identify_recovers_the_rig_within_its_tolerance(noisy_fit: RigFit) -> None:
    for name, truth in TRUE_VALUES.items():
        error = np.abs(noisy_fit.value(name) - np.array(truth))
        assert np.all(error <= TOLERANCE_SD * noisy_fit.sd(name)), (name, noisy_fit.value(name), noisy_fit.sd(name))
        assert np.all(noisy_fit.sd(name) < INFORMATIVE_SD[name]), (name, noisy_fit.sd(name))
    model = np.zeros(2)   # the model's bias: the fit must tell it from the truth
    assert np.any(np.abs(model - TRUE_VALUES["sensor_bias_N"]) > TOLERANCE_SD * noisy_fit.sd("sensor_bias_N"))
    assert noisy_fit.differing() == ("friction_velocity_m_s", "sensor_bias_N")
    assert np.all(np.abs(noisy_fit.tension_rms_N - TYPICAL_NOISE.tension_sd_N) < 0.1 * TYPICAL_NOISE.tension_sd_N)


def test_identify_is_exact_without_noise(clean_log: Path, setup: Setup) -> None:
    fit = fit_rig([read_log(clean_log)], setup)
    for name, truth in TRUE_VALUES.items():
        scale = max(abs(t) for t in truth)
        assert np.allclose(fit.value(name), truth, rtol=2e-3, atol=2e-4 * scale), (name, fit.value(name))


def test_rig_fit_file_holds_scenario_keys(noisy_fit: RigFit, tmp_path: Path) -> None:
    path = write_fit(tmp_path / "rig-fit.toml", noisy_fit, "RUN")
    content = tomllib.loads(path.read_text())
    loop = noisy_fit.loop()
    for key in ("pulley_friction_N", "friction_compensation", "friction_velocity_m_s", "effective_mass_kg",
                "sensor_bias_N"):
        assert content["rig"][key] == pytest.approx(getattr(loop, key))
    assert content["rig"]["per_wire"]["sensor_bias_N"] == pytest.approx(list(noisy_fit.value("sensor_bias_N")))
    assert content["rig_fit"]["sensor_bias_N_per_wire_sd"] == pytest.approx(list(noisy_fit.sd("sensor_bias_N")))
    assert loop.residual_friction_N == pytest.approx(noisy_fit.common[FITTED.index("residual_friction_N")])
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
    assert parse_assignments("--rig", ["a=1", "a=2.5"]) == {"a": 2.5}
    with pytest.raises(InputError, match="--rig 'a=x': the value 'x' is not a number"):
        parse_assignments("--rig", ["a=x"])
    assert SensorNoise.parse(["typical", "tension_sd_N=0.1"]).joint_step_rad == TYPICAL_NOISE.joint_step_rad
    with pytest.raises(InputError, match="--noise tension_sd_N=-1.0: allowed a finite number >= 0"):
        SensorNoise.parse(["tension_sd_N=-1"])


def test_refine_converges_trial_to_trial(run_dir: Path, tmp_path: Path) -> None:
    truth = {"pulley_friction_N": 2.0}
    log0 = read_log(run_trial(run_dir, tmp_path / "0.csv", truth, TYPICAL_NOISE, seed=10))
    q_space = np.load(run_dir / "verification.npz")["q_space"]
    error0 = float(np.abs(log0.q - q_space).max())
    assert refine(run_dir, Path(log0.source), tmp_path / "run1") == 0
    log1 = read_log(run_trial(tmp_path / "run1", tmp_path / "1.csv", truth, TYPICAL_NOISE, seed=11))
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
    assert second["fused"]["sd"][name] == pytest.approx(1.0 / math.sqrt(sd1**-2 + sd2**-2))
    assert report["rig_model"][name] == pytest.approx(0.1, abs=TOLERANCE_SD * second["fused"]["sd"][name])
    assert report["scenario"]["rig"]["uncertainty"]["friction_rel"] < 0.2


def test_refine_refuses_one_model_for_wires_that_differ(run_dir: Path, tmp_path: Path) -> None:
    log = run_trial(run_dir, tmp_path / "biased.csv", TRUTH, TYPICAL_NOISE, seed=4)
    assert refine(run_dir, log, tmp_path / "refused") == 1
    report = json.loads((tmp_path / "refused" / "report.json").read_text())
    assert report["status"] == "failed" and "the wires differ in" in report["message"]
    assert report["trials"][-1]["fit"]["differing"] == ["friction_velocity_m_s", "sensor_bias_N"]
    assert report["trials"][-1]["fit"]["per_wire"]["sensor_bias_N"][0] == pytest.approx(0.3, abs=0.01)
    assert not (tmp_path / "refused" / "plan.npz").exists()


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
