"""Paper Fig. 9: the 2-link arm under a bang-bang torque on joint 2, space against ground rig.

The fixed-base 2-link arm (paper Fig. 8) moves in the vertical x-z plane from
rest at θ = 0 (outstretched, horizontal).  Joint 1 is unactuated (τ1 = 0); joint
2 gets a bang-bang torque (:data:`studies._common.FIG09_TORQUE`).  The space
simulation (0 g) is compared with the ground-rig simulation (1 g, constant
tensions of Eq. 30 through the modelled tension servos, suspension arms
following the measured arm through their servos at the 10 ms sampling).

Angles are reported in the paper's convention, θ_paper = −θ_ours (our pitch
axes are mirrored, see studies/_common.py): the paper's θ1 = −0.32 rad,
θ2 = 0.78 rad is our θ1 = +0.32 rad, θ2 = −0.78 rad.

Calibration (paper Sec. IV gives no masses, lengths or torques):

- In 0 g with τ1 = 0 the generalised momentum of joint 1, ``M11 θ̇1 + M12 θ̇2``,
  stays zero, so ``dθ1 = −(M12/M11)(θ2) dθ2``: θ1 at the end depends only on
  θ2 at the end and on the inertia distribution, not on the torque profile.
  With the assumed masses (rods 4 kg and 4 kg, joint-2 motor 4 kg, tip 6 kg) the
  split l1 + l2 = 1.4 m of the paper's arm length was fitted (root finding on
  the space simulation) to θ1 = −0.32 rad at θ2 = 0.78 rad: l1 = 0.678 m,
  rounded to l1 = 0.68 m, l2 = 0.72 m (``TwoLinkParams`` defaults).  M12/M11
  goes from 0.43 at θ2 = 0 to 0.41 at θ2 = 0.78 rad.
- Torque profile: the end of the torque, 2.0 s, from the paper's "within 2.0 s".
  The reduced inertia of joint 2 (``M22 − M12²/M11``) grows from 0.63 to
  1.18 kg·m² over the motion, so rest-to-rest needs an early switch.  The switch
  time was scanned on the 1 ms torque grid for the smallest θ̇2 at 2.0 s and,
  for each, the amplitude solved for θ2(2.0 s) = 0.78 rad: switch 0.89 s,
  amplitude 0.640 N·m (0.64 N·m kept).  The arm is then at rest to within
  2e-3 rad/s (θ2) and 8e-4 rad/s (θ1), so "reached" holds after 2.0 s too.

Result (0..3 s, paper convention): space θ1(2.0 s) = −0.318 rad, θ2 = 0.779 rad; the
ground rig replaying the same open-loop torque (no motor feed-forward: this is the paper's
experiment, not a spacebed plan) θ1(2.0 s) = −0.294 rad, largest difference 0.118 rad.
The ground rig lags the space simulation: the uncompensated pulley friction and the
pulleys' inertia (``TensionLoopParams``) resist the gimbals' vertical motion, with
torques of the order of 0.1 N·m against the 0.64 N·m drive.  The paper's experiment
differed from its simulation by 0.06 rad in θ1 and in the other direction (θ1 went further,
−0.38 rad): friction and inertia only slow the arm, so they cannot explain it; a tension
bias can (issue "Trials on the rig").  The figure marks the paper's values: θ1 −0.32 rad
(simulation) and −0.38 rad (experiment) at 2.0 s, θ2 0.78 rad.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from studies._common import PAPER_SIGN, Fig9Run, fig09_run, main, panels, save_figure

REPORT_TIME_S = 2.0
"""The paper's "θ1 reaches −0.32 rad within 2.0 s", in s."""

PAPER_VALUES_RAD = {0: (("paper simulation", -0.32), ("paper experiment", -0.38)), 1: (("paper", 0.78),)}
"""The paper's Fig. 9 values at 2.0 s per joint (θ1, θ2), rad, paper convention (Sec. IV)."""


def paper_angles_rad(run: Fig9Run) -> tuple[np.ndarray, np.ndarray]:
    """Joint angles (θ1, θ2) in the paper's convention, space and ground, each shape (K, 2) rad."""
    return PAPER_SIGN * run.space.q, PAPER_SIGN * run.ground.q


def figures(run: Fig9Run) -> dict[str, float]:
    """Headline figures of Fig. 9 (rad, paper convention)."""
    space, ground = paper_angles_rad(run)
    k = int(np.argmin(np.abs(run.space.t - REPORT_TIME_S)))
    return {
        "theta1_at_2s_space_rad": float(space[k, 0]),
        "theta2_final_space_rad": float(space[-1, 1]),
        "theta1_at_2s_ground_rad": float(ground[k, 0]),
        "max_abs_diff_space_vs_ground_rad": float(np.max(np.abs(space - ground))),
    }


def plot(run: Fig9Run, out_dir: Path) -> Path:
    """θ1 and θ2 against time, space (dashed) and ground rig (solid)."""
    space, ground = paper_angles_rad(run)
    fig, axes = panels(2, "Fig. 9: 2-link arm, bang-bang torque on joint 2")
    for j, ax in enumerate(axes):
        ax.plot(run.space.t, space[:, j], "--", label="space simulation (0 g)")
        ax.plot(run.ground.t, ground[:, j], "-", label="ground rig (1 g, wires)")
        for (label, value), marker in zip(PAPER_VALUES_RAD[j], ("o", "s")):
            ax.plot([REPORT_TIME_S], [value], marker, color="k", fillstyle="none", label=f"{label}: {value:g} rad")
        ax.set_ylabel(f"θ{j + 1} (rad)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    return save_figure(fig, out_dir, "fig09_joint_angles")


def study(out_dir: Path) -> dict[str, float]:
    """Run the Fig. 9 study: write its PNG into ``out_dir`` and return its figures."""
    run = fig09_run()
    plot(run, out_dir)
    return figures(run)


if __name__ == "__main__":
    main("fig09")
