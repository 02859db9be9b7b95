"""studies/run_plots.py on a small synthetic run folder (2 joints, 2 wires, 1 suspension)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from studies.run_plots import FIGURE_NAMES, plot_run

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
N_JOINTS, N_WIRES, N_SUSPENSIONS, K, M = 2, 2, 1, 50, 500


def plan_arrays() -> dict[str, np.ndarray]:
    """plan.npz contents on the 10 ms grid: smooth arbitrary signals of the documented shapes."""
    t = np.arange(K) * 0.01
    wave = np.sin(2.0 * np.pi * t)[:, None]
    ns4 = 4 * N_SUSPENSIONS
    return {
        "t": t,
        "q": wave * np.ones((1, N_JOINTS + 7)),
        "v": wave * np.ones((1, N_JOINTS + 6)),
        "tau": wave * np.array([[1.0, -2.0]]),
        "joint_names": np.array(["J1", "J2"]),
        "gimbal_xyz": np.zeros((K, N_WIRES, 3)),
        "suspension_point_xyz": np.ones((K, N_WIRES, 3)),
        "suspension_q": wave * np.array([[0.01, 0.02, 0.1, 0.2]]),
        "suspension_v": np.zeros((K, ns4)),
        "suspension_a": np.zeros((K, ns4)),
        "suspension_force": np.zeros((K, ns4)),
        "wire_tension": 10.0 + wave * np.ones((1, N_WIRES)),
        "wire_length": np.full((K, N_WIRES), 1.5),
        "wire_inclination": 1e-3 * np.abs(wave) * np.ones((1, N_WIRES)),
        "wire_names": np.array(["gimbal_J2", "gimbal_tip"]),
        "suspension_joint_names": np.array(["left/phi_L1", "left/phi_L2", "left/d_sL1", "left/d_sL2"]),
    }


def verification_arrays() -> dict[str, np.ndarray]:
    """verification.npz contents on the 1 ms grid."""
    t = np.arange(M) * 0.001
    wave = np.sin(2.0 * np.pi * t)[:, None] * np.ones((1, N_JOINTS))
    return {
        "t": t,
        "q_plan": wave,
        "q_space": 1.01 * wave,
        "q_ground": 0.99 * wave,
        "tau_limit": np.array([1.5, 2.5]),
        "speed_limit": np.array([3.0, 3.0]),
        "wire_tension_ground": 10.0 + wave,
        "wire_inclination_ground": 1e-3 * np.abs(wave),
        "tension_min_N": np.array(5.0),
        "tension_max_N": np.array(20.0),
        "inclination_limit_rad": np.array(2e-3),
        "base_attitude_space_rad": 0.01 * t,
    }


def write_run(run_dir: Path, drop: tuple[str, str] | None = None) -> Path:
    """Write plan.npz and verification.npz into ``run_dir``, leaving out key ``drop = (file, key)``."""
    run_dir.mkdir(parents=True, exist_ok=True)
    for name, arrays in (("plan.npz", plan_arrays()), ("verification.npz", verification_arrays())):
        if drop is not None and drop[0] == name:
            del arrays[drop[1]]
        np.savez(run_dir / name, allow_pickle=False, **arrays)
    return run_dir


def test_plot_run_writes_each_png(tmp_path: Path) -> None:
    run_dir = write_run(tmp_path / "run")
    paths = plot_run(run_dir)
    assert [path.name for path in paths] == [f"{name}.png" for name in FIGURE_NAMES]
    for path in paths:
        assert path.parent == run_dir / "figures"
        data = path.read_bytes()
        assert len(data) > len(PNG_SIGNATURE) and data.startswith(PNG_SIGNATURE), path


@pytest.mark.parametrize("drop", [("plan.npz", "suspension_joint_names"),
                                  ("verification.npz", "inclination_limit_rad")])
def test_missing_key_names_file_and_key(tmp_path: Path, drop: tuple[str, str]) -> None:
    run_dir = write_run(tmp_path / "run", drop)
    with pytest.raises(ValueError, match=rf"{drop[0]}.*'{drop[1]}'"):
        plot_run(run_dir)
