"""Paper Fig. 11: following errors of the suspension arm over the Fig. 9 manoeuvre.

The error of a suspension joint is its actual position minus the inverse
kinematics of the actual gimbals (the position that would hold the wire
vertical), as the paper compares the encoders with the positions computed from
the measured arm.  Rotational joints φ_L1, φ_L2 in rad, prismatic joints d_sL1,
d_sL2 in m.  Paper: at most 5.5e-3 rad and 9.0e-3 m.

The modelled rig (joint servos of 8 Hz bandwidth with velocity and acceleration
feed-forward, references from the measured arm every 10 ms, advancing within the
sample) follows far better than the paper's rig: 2.4e-6 rad and 1.8e-5 m, three
orders of magnitude below the paper's 5.5e-3 rad and 9.0e-3 m.  What the model
leaves is the reference's own error inside a sample (its acceleration is a backward
difference, half a sample late, and jumps where the torque switches); a position
held over the sample instead would make the errors 20 times larger (5.0e-5 rad,
3.5e-4 m).  The model has no encoder quantisation, backlash, beam flexibility or
measurement noise, which likely dominate the real errors, so the comparison with
the paper bounds the model's servos, not the rig's: the figures are what the model
gives, not tuned to the paper.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from studies._common import Fig9Run, fig09_run, main, panels, save_figure

PAPER_MAX_ROTATIONAL_ERROR_RAD = 5.5e-3
PAPER_MAX_PRISMATIC_ERROR_M = 9.0e-3
ROTATIONAL = (0, 2)
"""Columns φ_L1, φ_L2 of the following error (K, 4)."""
PRISMATIC = (1, 3)
"""Columns d_sL1, d_sL2 of the following error (K, 4)."""


def following_error(run: Fig9Run) -> np.ndarray:
    """Suspension-arm following error, shape (K, 4): φ_L1 rad, d_sL1 m, φ_L2 rad, d_sL2 m."""
    return run.ground.following_error


def figures(run: Fig9Run) -> dict[str, float]:
    """Largest following errors of the rotational (rad) and prismatic (m) joints."""
    error = following_error(run)
    return {
        "max_rotational_error_rad": float(np.max(np.abs(error[:, ROTATIONAL]))),
        "max_prismatic_error_m": float(np.max(np.abs(error[:, PRISMATIC]))),
    }


def plot(run: Fig9Run, out_dir: Path) -> Path:
    """Two panels as paper Fig. 11: a) rotational, b) prismatic joint errors."""
    error = following_error(run)
    fig, axes = panels(2, "Fig. 11: suspension-arm following errors")
    for ax, columns, unit, paper, names in (
            (axes[0], ROTATIONAL, "rad", PAPER_MAX_ROTATIONAL_ERROR_RAD, ("φ_L1", "φ_L2")),
            (axes[1], PRISMATIC, "m", PAPER_MAX_PRISMATIC_ERROR_M, ("d_sL1", "d_sL2"))):
        for column, style, name in zip(columns, ("--", "-"), names):
            ax.plot(run.ground.t, error[:, column], style, label=name)
        ax.axhline(paper, color="grey", lw=0.8, ls=":", label=f"paper max {paper:g} {unit}")
        ax.axhline(-paper, color="grey", lw=0.8, ls=":")
        ax.set_ylabel(f"error ({unit})")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize="small")
    return save_figure(fig, out_dir, "fig11_following_errors")


def study(out_dir: Path) -> dict[str, float]:
    """Run the Fig. 11 study: write its PNG into ``out_dir`` and return its figures."""
    run = fig09_run()
    plot(run, out_dir)
    return figures(run)


if __name__ == "__main__":
    main("fig11")
