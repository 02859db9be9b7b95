"""The study scripts against the paper's figures (Sec. IV, Figs. 9-14) and DESIGN.md §2.

The studies run once per test session (module fixture): fig11, fig12 and
fig13_14 reuse the one Fig. 9 ground simulation.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from studies import STUDIES, fidelity, run_study
from studies.fig11 import PAPER_MAX_PRISMATIC_ERROR_M, PAPER_MAX_ROTATIONAL_ERROR_RAD
from studies.fig13_14 import amplitude_spectrum_N

PAPER_THETA1_AT_2S_RAD = -0.32
PAPER_THETA2_FINAL_RAD = 0.78
PAPER_TENSION_PEAK_HZ = 7.8

MODEL_FIGURES = {
    "fig11": {"max_rotational_error_rad": 2.42e-6, "max_prismatic_error_m": 1.77e-5},
    "fig12": {"max_inclination_rad": 1.82e-5},
}
"""What the modelled rig gives (studies/fig11.py, fig12.py), within ``TOL["model_figure_rel"]``."""

TOL = {
    "fig09_angle_rad": 0.02,
    "tension_peak_hz": 0.3,
    "wire_residual_ratio": 1e-9,
    "spectrum_amplitude_N": 1e-3,
    "model_figure_rel": 0.02,
}

EXPECTED = {
    "fig09": ({"theta1_at_2s_space_rad", "theta2_final_space_rad", "theta1_at_2s_ground_rad",
               "max_abs_diff_space_vs_ground_rad"}, {"fig09_joint_angles"}),
    "fig11": ({"max_rotational_error_rad", "max_prismatic_error_m"}, {"fig11_following_errors"}),
    "fig12": ({"max_inclination_rad"}, {"fig12_wire_inclination"}),
    "fig13_14": ({"tension_peak_hz", "max_tension_variation_N"}, {"fig13_tension", "fig14_tension_spectrum"}),
    "dd_torque_budget": ({"max_gravity_torque_ratio_without_wires", "max_gravity_torque_ratio_with_wires"},
                         {"dd_torque_budget"}),
    "time_optimal": ({f"{path}/{method}/{key}" for path in ("two-link-point-to-point", "single-arm-reach",
                                                            "dual-arm-reach")
                      for method in ("bare_toppra", "retime", "min_time_ocp", "retime_of_min_time_path")
                      for key in ("duration_s", "worst_limit_ratio", "max_joint_error_space_vs_ground_rad")},
                     {"time_optimal"}),
    "fidelity": ({"uncompensated_rad", "compensated_rad", "mismodelled_rad"}, {"fidelity"}),
    "flexible_links": ({"max_joint_diff_rad", "max_motor_angle_diff_rad", "max_tip_deflection_diff_m", "static_sag_m",
                        "first_mode_hz", "stiffness_within_0_006_rad_Nm2"},
                       {"flexible_links_sweep", "flexible_links_histories"}),
    "faults": ({"delay_samples", "excursion_rad", "excursion_m", "drift_rad", "drift_m", "detected_fraction",
                "max_delay_samples", "within_target"}, {"faults_table", "faults_excursion"}),
    "fidelity_envelope": ({"p50_rad", "p95_rad", "max_rad", "samples", "uncompensated_p50_rad",
                           "uncompensated_p95_rad", "within_fidelity_limit_fraction"}, {"fidelity_envelope"}),
    "trials": ({"error_by_trial_rad", "timing_s", "fig09_identified"}, {"trials"}),
}
SLOW = {"fidelity", "flexible_links", "faults", "fidelity_envelope", "trials"}
"""Studies tested on their own (here on a shortened input, or in tests/test_flexible.py) rather than
in the shared fixture."""

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def results(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, dict[str, float | dict[str, float]]]]:
    out_dir = tmp_path_factory.mktemp("studies") / "out"
    return out_dir, {name: run_study(name, out_dir) for name in STUDIES if name not in SLOW}


def test_fig09_space_simulation_reproduces_the_papers_angles(results):
    figures = results[1]["fig09"]
    assert figures["theta1_at_2s_space_rad"] == pytest.approx(PAPER_THETA1_AT_2S_RAD, abs=TOL["fig09_angle_rad"])
    assert figures["theta2_final_space_rad"] == pytest.approx(PAPER_THETA2_FINAL_RAD, abs=TOL["fig09_angle_rad"])


def test_fig09_ground_rig_moves_less_far_than_space(results):
    """Pulley friction and inertia resist the motion: |θ1| on the rig stays below space."""
    figures = results[1]["fig09"]
    assert abs(figures["theta1_at_2s_ground_rad"]) < abs(figures["theta1_at_2s_space_rad"])


def test_fig13_14_tension_spectrum_peaks_at_the_suspension_resonance(results):
    peak = results[1]["fig13_14"]["tension_peak_hz"]
    assert peak == pytest.approx(PAPER_TENSION_PEAK_HZ, abs=TOL["tension_peak_hz"])


def test_fig11_suspension_arms_follow_within_the_papers_errors(results):
    figures = results[1]["fig11"]
    assert figures == pytest.approx(MODEL_FIGURES["fig11"], rel=TOL["model_figure_rel"])
    assert figures["max_rotational_error_rad"] < PAPER_MAX_ROTATIONAL_ERROR_RAD
    assert figures["max_prismatic_error_m"] < PAPER_MAX_PRISMATIC_ERROR_M


def test_fig12_wire_inclination_is_very_small(results):
    assert results[1]["fig12"] == pytest.approx(MODEL_FIGURES["fig12"], rel=TOL["model_figure_rel"])


def test_amplitude_spectrum_recovers_a_sinusoid():
    dt, frequency_hz, amplitude_N = 1e-3, 7.8, 0.25
    t = np.arange(0.0, 3.0, dt)
    frequency, spectrum = amplitude_spectrum_N(amplitude_N * np.sin(2 * np.pi * frequency_hz * t)[:, None], dt)
    k = int(np.argmax(spectrum[:, 0]))
    assert frequency[k] == pytest.approx(frequency_hz, abs=frequency[1])
    assert spectrum[k, 0] == pytest.approx(amplitude_N, abs=TOL["spectrum_amplitude_N"])


def test_dd_motors_cannot_hold_the_arm_but_the_wires_cancel_gravity(results):
    figures = results[1]["dd_torque_budget"]
    assert figures["max_gravity_torque_ratio_without_wires"] > 1.0
    assert figures["max_gravity_torque_ratio_with_wires"] < TOL["wire_residual_ratio"]


@pytest.mark.parametrize("name", sorted(set(EXPECTED) - SLOW))
def test_each_study_writes_its_pngs_and_a_json_with_exactly_its_keys(results, name):
    out_dir, figures = results
    keys, pngs = EXPECTED[name]
    written = json.loads((out_dir / f"{name}.json").read_text())
    assert set(written) == keys
    assert written == pytest.approx(figures[name])
    assert all(np.isfinite(value) for value in written.values())
    for png in pngs:
        assert (out_dir / f"{png}.png").read_bytes()[:8] == PNG_SIGNATURE


def test_the_motor_schedule_makes_the_ground_test_reproduce_space(tmp_path):
    """Study fidelity at 2 s: the compensated replay is far closer to space than the uncompensated
    one and within the default fidelity limit; a rig with 20 % more friction than the model spoils it."""
    figures = fidelity.study(tmp_path, durations_s=(2.0,))
    assert set(figures) == EXPECTED["fidelity"][0]
    uncompensated, compensated, mismodelled = (figures[key]["2"] for key in
                                               ("uncompensated_rad", "compensated_rad", "mismodelled_rad"))
    assert compensated <= 6e-3 and compensated < 1e-3 * uncompensated
    assert compensated < mismodelled < uncompensated
    assert (tmp_path / "fidelity.png").read_bytes()[:8] == PNG_SIGNATURE


def test_the_registry_holds_exactly_the_documented_studies():
    assert set(STUDIES) == set(EXPECTED)


def test_unknown_study_error_lists_the_valid_names(tmp_path):
    with pytest.raises(ValueError, match="unknown study 'fig10'") as error:
        run_study("fig10", tmp_path / "never")
    for name in STUDIES:
        assert name in str(error.value)
    assert not (tmp_path / "never").exists()
