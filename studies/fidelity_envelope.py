"""Fidelity envelope: how far the ground test of the default reach may be from space on the
rigs its scenario's declared uncertainty allows.

``dual-arm-reach`` is planned and certified once; its rig motor schedule (planned torques
less the rig model's predicted disturbance, :mod:`planner.compensation`) and the planned
torques alone are replayed open loop on rigs drawn uniformly from ``[rig.uncertainty]``
(pulley friction and inertia, tension-sensor bias, suspension-servo bandwidth), by the sweep
``sweeps/fidelity-envelope.toml`` on Dask (a local cluster, one worker per core; a sweep
folder left by an earlier run is resumed).  Reported: percentiles of the largest arm-joint
difference from the space replay in rad, with the feed-forward (``p50_rad``, ``p95_rad``) and
without it (``uncompensated_*``), and the fraction of rigs within ``limits.fidelity_rad``.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from planner.problem import load_scenario
from planner.sweep.results import numbers
from planner.sweep.run import run_sweep
from planner.sweep.spec import load_sweep
from studies._common import main, save_figure
from studies.sweep_plots import histogram, plot_sweep, read_results

SWEEP = Path(__file__).resolve().parent.parent / "sweeps" / "fidelity-envelope.toml"
MIN_SAMPLES = 200
"""Fewest replays the envelope is computed from."""

FOLDER = "fidelity-envelope-sweep"
"""The sweep's folder inside the study's output folder."""


def plot(compensated: np.ndarray, uncompensated: np.ndarray, limit_rad: float, scenario: str, out_dir: Path) -> Path:
    """Histograms of both errors (rad) and their empirical distribution functions."""
    fig, (with_ff, without_ff, cdf) = plt.subplots(1, 3, figsize=(15, 4.2))
    fig.suptitle(f"{scenario} on {compensated.size} drawn rigs: ground replay against space")
    histogram(with_ff, compensated, "with the rig motor feed-forward")
    histogram(without_ff, uncompensated, "planned torques only (uncompensated)")
    for values, label in ((compensated, "with feed-forward"), (uncompensated, "uncompensated")):
        ordered = np.sort(values)
        cdf.semilogx(np.maximum(ordered, 1e-12), np.arange(1, ordered.size + 1) / ordered.size, label=label)
    cdf.axvline(limit_rad, color="k", lw=0.8, label=f"limits.fidelity_rad = {limit_rad:g}")
    cdf.set_xlabel("largest joint error (rad)")
    cdf.set_ylabel("fraction of rigs")
    cdf.legend(fontsize=8)
    return save_figure(fig, out_dir, "fidelity_envelope")


def study(out_dir: Path, sweep: Path = SWEEP, min_samples: int = MIN_SAMPLES) -> dict[str, float]:
    """Run (or resume) the ``verify`` sweep ``sweep``, plot, and return the envelope's percentiles
    in rad; RuntimeError where fewer than ``min_samples`` replays finished."""
    sweep_dir = Path(out_dir) / FOLDER
    run_sweep(sweep, sweep_dir, workers=None, scheduler=None, resume=(sweep_dir / "sweep.json").exists())
    rows = [row for row in read_results(sweep_dir) if row["status"] in ("ok", "failed")]
    compensated = numbers(rows, "truth.joint_error_rad")
    uncompensated = numbers(rows, "truth.joint_error_uncompensated_rad")
    if compensated.size < min_samples or uncompensated.size != compensated.size:
        raise RuntimeError(f"{sweep_dir}: {compensated.size} replays finished, fewer than {min_samples}; "
                           "see its results.csv and errors.log")
    scenario = load_scenario(load_sweep(sweep).scenario)
    limit = scenario.limits.fidelity_rad
    plot(compensated, uncompensated, limit, scenario.name, Path(out_dir))
    plot_sweep(sweep_dir)
    return {"p50_rad": float(np.percentile(compensated, 50)), "p95_rad": float(np.percentile(compensated, 95)),
            "max_rad": float(compensated.max()), "samples": float(compensated.size),
            "uncompensated_p50_rad": float(np.percentile(uncompensated, 50)),
            "uncompensated_p95_rad": float(np.percentile(uncompensated, 95)),
            "within_fidelity_limit_fraction": float(np.mean(compensated <= limit))}


if __name__ == "__main__":
    main("fidelity_envelope")
